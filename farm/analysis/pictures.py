"""Pictures of the analysis commands: deformation heat maps (our z-buffer rasteriser), colour bars,
side-view sheets and change maps."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from parcel3d.core.geometry import raster
from parcel3d.core.analysis.colors import deformation_colours
from parcel3d.core.analysis.deformation import surface_depth
from parcel3d.core.geometry.camera import look_at, world_to_omni
from parcel3d.core.geometry.cuboid_frame import CUBOID_EDGES, corners_object
from parcel3d.core.io.atomic import write_bytes_atomic

BACKGROUND = (30, 30, 34)


def colormap(values: np.ndarray, vmax: float) -> np.ndarray:
    """(n, 3) float RGB in [0, 1]: red = dent (inwards), blue = bulge (outwards), white = none; the
    add-on's Quantify colours use the same ramp."""
    return deformation_colours(values, vmax)


def _camera(direction, up, extents, size: int):
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    radius = 0.5 * float(np.linalg.norm(extents)) * 1.15
    f = 0.5 * size / np.tan(np.radians(20))
    eye = d * radius / np.sin(np.radians(20))
    R, t = world_to_omni(look_at(eye, np.zeros(3), up))
    K = np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1.0]])
    return K, R, t, d


def render_heat(vertices: np.ndarray, faces: np.ndarray, face_values: np.ndarray, vmax: float, extents,
                direction, up, size: int = 256) -> Image.Image:
    """The mesh seen from ``direction`` (box frame), each face coloured by its value, headlight shading,
    with the original cuboid's edges in white."""
    K, R, t, d = _camera(direction, up, extents, size)
    tris = raster.mesh_triangles_cam(vertices, faces, R, t)
    _, ids = raster.rasterize(tris, np.arange(1, len(faces) + 1), K, size, size)
    world_tris = np.asarray(vertices, float)[faces]
    n = np.cross(world_tris[:, 1] - world_tris[:, 0], world_tris[:, 2] - world_tris[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)
    shade = 0.35 + 0.65 * np.abs(n @ d)
    rgb = colormap(face_values, vmax) * shade[:, None]
    img = np.full((size, size, 3), BACKGROUND, np.uint8)
    hit = ids > 0
    img[hit] = np.round(255 * rgb[ids[hit] - 1]).astype(np.uint8)
    out = Image.fromarray(img)
    draw = ImageDraw.Draw(out)
    c = corners_object([extents[2], extents[1], extents[0]]) @ R.T + t  # dims [W, H, L] = extents z, y, x
    uv = c @ K.T
    uv = uv[:, :2] / uv[:, 2:3]
    for a, b in CUBOID_EDGES:
        draw.line([tuple(uv[a]), tuple(uv[b])], fill=(235, 235, 235), width=1)
    return out


def render_samples(points: np.ndarray, values: np.ndarray, labels: np.ndarray, vmax: float, extents, direction, up,
                   size: int = 256) -> Image.Image:
    """Cuboid surface samples seen from ``direction``: deformed ones coloured by distance, regions numbered."""
    K, R, t, d = _camera(direction, up, extents, size)
    cam = points @ R.T + t
    front = (points @ d) > -1e-9  # the half of the cuboid facing the viewer (roughly)
    uv = cam @ K.T
    uv = uv[:, :2] / uv[:, 2:3]
    col = np.round(255 * colormap(values, vmax)).astype(np.uint8)
    col[labels == -1] = (110, 110, 110)
    arr = np.full((size, size, 3), BACKGROUND, np.uint8)
    order = [i for i in np.argsort(cam[:, 2])[::-1] if front[i]]  # far first, near ones overwrite
    px = np.round(uv[order] - 0.5).astype(int)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            x, y = px[:, 0] + dx, px[:, 1] + dy
            ok = (x >= 0) & (x < size) & (y >= 0) & (y < size)
            arr[y[ok], x[ok]] = col[order][ok]
    img = Image.fromarray(arr)
    draw = ImageDraw.Draw(img)
    for lab in sorted(set(labels[labels >= 0].tolist())):
        p = uv[labels == lab].mean(axis=0)
        draw.text((p[0] + 4, p[1] - 6), f"R{lab}", fill=(255, 255, 80))
    return img


def colour_bar(vmax: float, width: int, height: int = 34) -> Image.Image:
    img = Image.new("RGB", (width, height), BACKGROUND)
    ramp = colormap(np.linspace(-vmax, vmax, width - 20), vmax)
    arr = np.asarray(img).copy()
    arr[4:16, 10:width - 10] = np.round(255 * ramp[None]).astype(np.uint8)
    img = Image.fromarray(arr)
    draw = ImageDraw.Draw(img)
    cm = 100 * vmax
    draw.text((10, 18), f"bulge {cm:.1f} cm", fill=(200, 200, 200))
    draw.text((width // 2 - 4, 18), "0", fill=(200, 200, 200))
    draw.text((width - 90, 18), f"dent {cm:.1f} cm", fill=(200, 200, 200))
    return img


def heatmap_picture(model, quantified, size: int = 256) -> Image.Image:
    """Deformation heat map of one damaged parcel: two views of the mesh (from its deepest region and
    from the opposite side), the cuboid samples with their regions, a colour bar and the numbers."""
    rec = quantified.record
    v, f, e = model.vertices, model.faces, np.asarray(model.extents, float)
    depth = surface_depth(v, e)
    face_values = depth[f].mean(axis=1)
    vmax = max(float(np.abs(depth).max()), float(quantified.distance.max()), 1e-3)
    if rec["regions"]:
        view = np.asarray(rec["regions"][0]["centre_m"], float) / e
    else:
        view = np.array([1.0, -0.6, 0.8])
    view = view / np.linalg.norm(view) + np.array([0.15, -0.35, 0.1])  # a little from above and aside
    views = [render_heat(v, f, face_values, vmax, e, view, model.up, size),
             render_heat(v, f, face_values, vmax, e, -view, model.up, size),
             render_samples(quantified.points, quantified.distance, quantified.labels, vmax, e, view, model.up, size)]
    width = 3 * size
    text_h = 58
    sheet = Image.new("RGB", (width, size + 34 + text_h), BACKGROUND)
    for i, im in enumerate(views):
        sheet.paste(im, (i * size, 0))
    sheet.paste(colour_bar(vmax, width), (0, size))
    draw = ImageDraw.Draw(sheet)
    regions = ", ".join(f"R{r['id']} {r['location']} {100 * r['depth_max_m']:.1f} cm deep {1e4 * r['area_m2']:.0f} cm2"
                        for r in rec["regions"][:4])
    lines = [f"{model.name}   volume ratio {rec['volume_ratio']:.3f}   voxel difference {rec['voxel_difference']:.3f}"
             f"   deformed {100 * rec['deformed_fraction']:.1f}% of the surface",
             f"{len(rec['regions'])} region(s): {regions or 'none'}",
             "left: mesh from the deepest region; middle: opposite side; right: cuboid samples (grey = undeformed)"]
    for k, line in enumerate(lines):
        draw.text((6, size + 36 + 17 * k), line[:140], fill=(230, 230, 230))
    return sheet


def save_png(img: Image.Image, path: Path) -> Path:
    buf = io.BytesIO()
    img.save(buf, format="PNG", compress_level=6)
    write_bytes_atomic(path, buf.getvalue())
    return path


def face_tile(image: np.ndarray, valid: np.ndarray) -> Image.Image:
    """A rectified face as RGB with invalid pixels hatched dark (for sheets)."""
    rgb = np.round(255 * np.clip(image, 0, 1)).astype(np.uint8)
    yy, xx = np.mgrid[:valid.shape[0], :valid.shape[1]]
    hatch = np.where(((xx + yy) // 4) % 2 == 0, 45, 25).astype(np.uint8)
    rgb[~valid] = hatch[~valid][:, None]
    return Image.fromarray(rgb)


def change_tile(change: np.ndarray, common: np.ndarray, vmax: float = 3.0) -> Image.Image:
    import matplotlib

    cmap = matplotlib.colormaps["magma"]
    rgb = np.round(255 * np.asarray(cmap(np.clip(change / vmax, 0, 1)))[..., :3]).astype(np.uint8)
    rgb[~common] = (40, 60, 40)
    return Image.fromarray(rgb)


def labelled_row(tiles: list[tuple[str, Image.Image]], height: int = 160) -> Image.Image:
    """Tiles scaled to one height, side by side with captions."""
    scaled = []
    for label, t in tiles:
        w = max(1, round(t.width * height / t.height))
        scaled.append((label, t.resize((w, height), Image.NEAREST)))
    width = sum(t.width for _, t in scaled) + 6 * (len(scaled) + 1)
    row = Image.new("RGB", (width, height + 18), BACKGROUND)
    draw = ImageDraw.Draw(row)
    x = 6
    for label, t in scaled:
        row.paste(t, (x, 0))
        draw.text((x + 2, height + 3), label[: max(4, t.width // 6)], fill=(230, 230, 230))
        x += t.width + 6
    return row


def stack(rows: list[Image.Image]) -> Image.Image:
    width = max(r.width for r in rows)
    sheet = Image.new("RGB", (width, sum(r.height for r in rows)), BACKGROUND)
    y = 0
    for r in rows:
        sheet.paste(r, (0, y))
        y += r.height
    return sheet
