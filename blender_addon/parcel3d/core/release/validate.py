"""Checks every annotation record of a release against its files and against geometry.

Each check recomputes its quantity independently of how the record was produced: corners from
centre/rotation/dimensions, projections from K, truncation from the projected box and the image
size, visibility from mask.png, depth and depth_error from the GT mesh's own z-buffer, voxels by
ray-casting the GT mesh. Every problem is one line ``file: field ...`` naming the file that holds
the faulty value (the merged JSON's annotation, or a scene file) and the field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from PIL import Image
from scipy import ndimage

from .. import layout
from ..errors import Parcel3DError
from ..geometry import raster
from ..geometry.camera import OMNI_TO_PIX3D, project, world_to_omni
from ..damage.mechanisms import DAMAGE_TYPES
from ..geometry.cuboid import bulge
from ..geometry.cuboid_frame import corners_object
from ..io import binvox, exr
from ..io.jsonfile import read_json_object
from ..io.objio import read_obj
from ..names import inside
from ..tolerances import (CORNER_BLOCK, CORNER_TOL_M, DAMAGED_INSIDE_TOL, DEPTH_ERROR_ABS_TOL, DEPTH_ERROR_REL_TOL,
                          DEPTH_REL_TOL, FRACTION_TOL, INTACT_FILL_TOL, K_TOL, OFF_AXIS_MIN_PIXELS,
                          OFF_AXIS_MIN_STRETCH, OFF_AXIS_QUANTILE, PROJ_TOL_PX, RECORD_ROTATION_TOL,
                          UNOCCLUDED_PERIMETER_PX, UNOCCLUDED_REL_TOL, VOXEL_IOU_MIN, VOXEL_SUBRAYS)
from . import rle, schema_check
from .damage_mask_check import check_damage_mask

EDGE_NAMES = ("x0", "y0", "x1", "y1")


def check_record(release: Path, image: dict, ann: dict, where: str | None = None) -> list[str]:
    """Problems found with one annotation (empty list when it is sound).

    ``where`` names the annotation in messages (default: ``annotation ID (scene folder)``).
    """
    release = Path(release)
    scene = Path(image["file_path"]).parent
    where = where or f"annotation {ann.get('id')} ({scene.as_posix()})"
    problems = []

    def bad(field_msg: str, file: str | None = None) -> None:
        problems.append(f"{file or where}: {field_msg}")

    K = np.asarray(image["K"], float)
    R = np.asarray(ann["R_cam"], float)
    c = np.asarray(ann["center_cam"], float)
    corners = np.asarray(ann["bbox3D_cam"], float)
    w, h = int(image["width"]), int(image["height"])
    _check_K(K, ann, bad)
    types = list((ann.get("damage") or {}).get("types", []))
    if ann.get("damage_types") != types or bool(types) != (ann["category_name"] == "damaged box") or \
            not set(types) <= set(DAMAGE_TYPES):
        bad(f"damage_types {ann.get('damage_types')} disagree with the category {ann['category_name']!r} and "
            f"damage.types {types}")
    if abs(np.linalg.det(R) - 1) > RECORD_ROTATION_TOL or np.abs(R.T @ R - np.eye(3)).max() > RECORD_ROTATION_TOL:
        bad(f"R_cam is not a proper rotation (det {np.linalg.det(R):.6f})")
    expect = c + corners_object(ann["dimensions"]) @ R.T
    if np.abs(expect - corners).max() > CORNER_TOL_M:
        bad("bbox3D_cam does not match center_cam, R_cam and dimensions in Omni3D corner order")
    if np.abs(OMNI_TO_PIX3D @ np.asarray(ann["model_R"]) - R).max() > RECORD_ROTATION_TOL or \
            np.abs(OMNI_TO_PIX3D @ np.asarray(ann["model_t"]) - c).max() > CORNER_TOL_M:
        bad("model_R / model_t disagree with R_cam / center_cam")
    if not ann["behind_camera"] and (corners[:, 2] > 0).all():
        _check_projection(K, corners, ann, w, h, bad)
    mask = rle.decode(ann["segmentation"])
    if int(mask.sum()) != ann["area"]:
        bad(f"area {ann['area']} differs from the segmentation's pixel count {int(mask.sum())}")
    mask_file = scene / layout.MASK
    ids = np.asarray(Image.open(release / mask_file))
    if ids.shape != (h, w):
        bad(f"mask.png is {ids.shape[1]}x{ids.shape[0]}, the image record says {w}x{h}", mask_file.as_posix())
        return problems
    with Image.open(release / image["file_path"]) as rgb:
        if rgb.size != (w, h):
            bad(f"rgb.png is {rgb.size[0]}x{rgb.size[1]}, the image record says width {w} height {h}",
                image["file_path"])
    if mask.shape != ids.shape or not np.array_equal(ids == 1, mask):
        bad("segmentation differs from mask.png's target pixels")
        mask = ids == 1
    if mask.any():
        ys, xs = np.nonzero(mask)
        extent = [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
        if [float(v) for v in extent] != [float(v) for v in ann["bbox2D_tight"]]:
            bad(f"bbox2D_tight {ann['bbox2D_tight']} is not the mask's extent {[int(v) for v in extent]}")
    problems += _check_mesh_depth_voxels(release, image, ann, ids, K, R, c, where)
    return problems


def _check_K(K: np.ndarray, ann: dict, bad) -> None:
    if K.shape != (3, 3) or abs(K[0, 1]) > 0 or abs(K[1, 0]) > 0 or not np.allclose(K[2], [0, 0, 1]) \
            or abs(K[0, 0] - K[1, 1]) > K_TOL * abs(K[0, 0]):
        bad(f"image K {K.tolist()} is not a pinhole [[f, 0, px], [0, f, py], [0, 0, 1]]")
        return
    expect = np.array([K[0, 0], K[0, 2], K[1, 2]])
    got = np.asarray(ann["K"], float)
    if got.shape != (3,) or (np.abs(got - expect) > K_TOL * np.maximum(1.0, np.abs(expect))).any():
        bad(f"K {ann['K']} != the image's K as [f, px, py] {np.round(expect, 6).tolist()}")


def _check_projection(K, corners, ann, w, h, bad) -> None:
    uv = project(K, corners)
    proj = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
    got = np.asarray(ann["bbox2D_proj"], float)
    for i, name in enumerate(EDGE_NAMES):
        if abs(got[i] - proj[i]) > PROJ_TOL_PX:
            bad(f"bbox2D_proj {name} = {got[i]:.2f}, the projected bbox3D_cam gives {proj[i]:.2f}")
    kp = np.asarray(ann["keypoints"], float).reshape(8, 3)[:, :2]
    if np.abs(kp - uv).max() > PROJ_TOL_PX:
        bad("keypoints are not the projected corners")
    trunc = np.clip(proj, 0, [w, h, w, h])
    got_t = np.asarray(ann["bbox2D_trunc"], float)
    for i, name in enumerate(EDGE_NAMES):
        if abs(got_t[i] - trunc[i]) > PROJ_TOL_PX:
            bad(f"bbox2D_trunc {name} = {got_t[i]:.2f}, the projected box clipped to {w}x{h} gives {trunc[i]:.2f}")
    area = (proj[2] - proj[0]) * (proj[3] - proj[1])
    inside = max(0.0, trunc[2] - trunc[0]) * max(0.0, trunc[3] - trunc[1])
    truncation = 1.0 - inside / area if area > 0 else 1.0
    if abs(float(ann["truncation"]) - truncation) > FRACTION_TOL:
        bad(f"truncation {ann['truncation']} != {truncation:.6f}, the projected box's fraction outside the "
            f"{w}x{h} image")


def _check_mesh_depth_voxels(release, image, ann, ids, K, R, c, where) -> list[str]:
    problems = []
    scene = Path(image["file_path"]).parent
    model_path = release / ann["model"]
    if not model_path.is_file():
        return [f"{ann['model']}: model: GT mesh missing"]
    obj = read_obj(model_path)
    v, faces = obj.vertices, obj.faces
    half = np.asarray([ann["dimensions"][2], ann["dimensions"][1], ann["dimensions"][0]]) / 2
    lo, hi = v.min(0), v.max(0)
    if ann["category_name"] == "normal box":
        if np.abs((hi - lo) / (2 * half) - 1).max() > INTACT_FILL_TOL:
            problems.append(f"{ann['model']}: model: intact GT mesh extents {np.round(hi - lo, 4).tolist()} do not "
                            f"fill the box {np.round(2 * half, 4).tolist()}")
    if bulge(v, half, slack_m=1e-4) > 1 + DAMAGED_INSIDE_TOL:
        problems.append(f"{ann['model']}: model: GT mesh pokes out of its box")
    mask = ids == 1
    ref = _gt_zbuffer(v, faces, K, R, c, int(image["width"]), int(image["height"]))
    problems += _check_visibility(ann, mask, ref, where)
    problems += _check_depth(release, scene, image, ann, mask, ids, ref, K, where)
    problems += _check_voxels(release, ann, v, faces)
    problems += check_damage_mask(release, ann, mask, v, faces, K, R, c, where)
    return problems


def _gt_zbuffer(v, faces, K, R, c, w, h) -> np.ndarray:
    """(h, w) float32 z-depth of the GT mesh alone, +inf where it is absent."""
    tris = raster.mesh_triangles_cam(v, faces, R, c)
    depth, _ = raster.rasterize(tris, np.ones(len(tris), int), K, w, h)
    return depth


def _check_visibility(ann, mask, ref, where) -> list[str]:
    out = []
    area = int(mask.sum())
    unoccluded = ann.get("visible_pixels_unoccluded")
    if unoccluded is None:
        return [f"{where}: visible_pixels_unoccluded missing (visibility cannot be recomputed)"]
    unoccluded = int(unoccluded)
    if unoccluded < area:
        out.append(f"{where}: visible_pixels_unoccluded {unoccluded} is smaller than the {area} target pixels of "
                   f"mask.png")
    visibility = area / unoccluded if unoccluded > 0 else 0.0
    if abs(float(ann["visibility"]) - visibility) > FRACTION_TOL:
        out.append(f"{where}: visibility {ann['visibility']} != {visibility:.6f} = mask.png target pixels {area} / "
                   f"visible_pixels_unoccluded {unoccluded}")
    silhouette = np.isfinite(ref)
    boundary = int((silhouette & ~ndimage.binary_erosion(silhouette)).sum())
    expected = int(silhouette.sum())
    if abs(unoccluded - expected) > UNOCCLUDED_REL_TOL * expected + UNOCCLUDED_PERIMETER_PX * boundary:
        out.append(f"{where}: visible_pixels_unoccluded {unoccluded} is far from the GT mesh's silhouette of "
                   f"{expected} pixels")
    return out


def _pixel_rays(K, ys, xs) -> np.ndarray:
    """(n,) float: ray length / z at pixel centres (x, y): sqrt(1 + r^2) in normalised coordinates."""
    r2 = ((xs + 0.5 - K[0, 2]) / K[0, 0]) ** 2 + ((ys + 0.5 - K[1, 2]) / K[1, 1]) ** 2
    return np.sqrt(1.0 + r2)


def _z_or_ray(ratio: np.ndarray, stretch: np.ndarray) -> tuple[float, float]:
    """(median |depth/z - 1|, median |depth/ray - 1|) for depth/z ratios and ray/z stretches."""
    return float(np.median(np.abs(ratio - 1))), float(np.median(np.abs(ratio / stretch - 1)))


def _check_depth(release, scene, image, ann, mask, ids, ref, K, where) -> list[str]:
    out = []
    depth_file = (scene / layout.DEPTH).as_posix()
    depth = exr.read_depth(release / depth_file)
    w, h = int(image["width"]), int(image["height"])
    if depth.shape != (h, w):
        return [f"{depth_file}: Z is {depth.shape[1]}x{depth.shape[0]}, the image is {w}x{h}"]
    both = mask & np.isfinite(ref) & np.isfinite(depth)
    if both.sum() < 0.5 * max(1, mask.sum()):
        out.append(f"{depth_file}: Z has no depth over most of the target mask")
    elif np.median(np.abs(depth[both] - ref[both]) / ref[both]) > DEPTH_REL_TOL:
        out.append(f"{depth_file}: Z disagrees with the GT mesh's z-buffer over the mask (median "
                   f"{100 * np.median(np.abs(depth[both] - ref[both]) / ref[both]):.1f}% > {100 * DEPTH_REL_TOL:g}%)")
    measured = float(np.mean(np.abs(depth[both] - ref[both]))) if both.any() else -1.0
    recorded = float(ann["depth_error"])
    if abs(recorded - measured) > DEPTH_ERROR_ABS_TOL + DEPTH_ERROR_REL_TOL * abs(measured):
        out.append(f"{where}: depth_error {recorded:.6g} != {measured:.6g} m, the mean |depth.exr - GT z-buffer| over "
                   f"the visible mask")
    # z, not ray length: on the target's most off-axis interior pixels the two differ most
    inner = ndimage.binary_erosion(mask) & np.isfinite(ref) & np.isfinite(depth)
    ys, xs = np.nonzero(inner)
    if len(xs) >= OFF_AXIS_MIN_PIXELS:
        stretch = _pixel_rays(K, ys, xs)
        far = stretch >= np.quantile(stretch, OFF_AXIS_QUANTILE)
        if far.sum() >= OFF_AXIS_MIN_PIXELS and np.median(stretch[far]) - 1 > OFF_AXIS_MIN_STRETCH:
            e_z, e_ray = _z_or_ray(depth[ys[far], xs[far]] / ref[ys[far], xs[far]], stretch[far])
            if e_ray < e_z and e_z > (np.median(stretch[far]) - 1) / 2:
                out.append(f"{depth_file}: Z is ray length, not z-depth, on off-axis target pixels (median |depth/z - 1| "
                           f"{e_z:.4f}, |depth/ray - 1| {e_ray:.4f})")
    out += _check_floor_depth(release, scene, depth_file, depth, ids, K)
    return out


def _check_floor_depth(release, scene, depth_file, depth, ids, K) -> list[str]:
    """With a floor (z = 0 in the world), its depth at the image corners, where ray and z differ most."""
    try:
        spec = read_json_object(release / scene / layout.ANNOTATIONS, "scene annotations")["spec"]
    except (Parcel3DError, KeyError):
        return []
    if not spec.get("effects", {}).get("floor"):
        return []
    h, w = depth.shape
    Rw, t = world_to_omni(np.asarray(spec["camera"]["matrix"], float))
    eye = -Rw.T @ t
    b = max(2, int(round(CORNER_BLOCK * w)))
    yy, xx = np.mgrid[0:h, 0:w]
    block = ((xx < b) | (xx >= w - b)) & ((yy < b) | (yy >= h - b))
    sel = block & (ids == 0) & np.isfinite(depth)
    ys, xs = np.nonzero(sel)
    if len(xs) < OFF_AXIS_MIN_PIXELS:
        return []
    dirs = np.stack([(xs + 0.5 - K[0, 2]) / K[0, 0], (ys + 0.5 - K[1, 2]) / K[1, 1], np.ones(len(xs))], 1)
    down = dirs @ Rw  # world directions of rays with omni z = 1 (rows: R^T d)
    hits = down[:, 2] < -1e-9
    if hits.sum() < OFF_AXIS_MIN_PIXELS:
        return []
    z_floor = -eye[2] / down[hits, 2]  # omni z of the hit, as the ray's z component is 1
    stretch = _pixel_rays(K, ys[hits], xs[hits])
    e_z, e_ray = _z_or_ray(depth[ys[hits], xs[hits]] / z_floor, stretch)
    if e_z > DEPTH_REL_TOL:
        kind = "ray length, not z-depth" if e_ray < e_z else "not the floor's z-depth"
        return [f"{depth_file}: Z is {kind}, at the image corners on the floor (median |depth/z - 1| {e_z:.4f}, "
                f"|depth/ray - 1| {e_ray:.4f})"]
    return []


def voxelize(vertices: np.ndarray, faces: np.ndarray, vox: binvox.Voxels) -> np.ndarray:
    """Our own occupancy of a closed mesh on ``vox``'s grid, by casting rays along +z.

    Parameters
    ----------
    vertices : (n, 3) float, faces : (m, 3) int, the mesh in the grid's frame

    Returns
    -------
    (D, D, D) bool, indexed [x, y, z]: a voxel is occupied when a ray through its column (3 x 3 rays
    per column) spends part of the voxel's z range inside the mesh (inside = between an odd and the
    next even crossing).
    """
    n = vox.dims[0]
    pitch = vox.scale / n
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    lo, hi = vertices.min(0), vertices.max(0)
    cx, cy = vox.centres(0), vox.centres(1)
    offsets = np.asarray(VOXEL_SUBRAYS) * pitch
    ix, iy, ox, oy = np.meshgrid(np.arange(n), np.arange(n), offsets, offsets, indexing="ij")
    px, py = cx[ix] + ox, cy[iy] + oy
    keep = ((px >= lo[0]) & (px <= hi[0]) & (py >= lo[1]) & (py <= hi[1])).ravel()
    ix, iy, px, py = (a.ravel()[keep] for a in (ix, iy, px, py))
    grid = np.zeros((n, n, n), dtype=bool)
    if not len(px):
        return grid
    z0 = lo[2] - 1.0
    origins = np.stack([px, py, np.full(len(px), z0)], 1)
    directions = np.tile([0.0, 0.0, 1.0], (len(px), 1))
    loc, ray, _ = mesh.ray.intersects_location(origins, directions, multiple_hits=True)
    order = np.lexsort((loc[:, 2], ray))
    ray, zs = ray[order], loc[order, 2]
    tz = vox.translate[2]
    for r in np.unique(ray):
        z = zs[ray == r]
        z = z[np.concatenate([[True], np.diff(z) > 1e-9])]  # a ray through a shared edge hits twice
        if len(z) % 2:
            continue  # grazing ray: parity unknown, its column's other rays decide
        for a, b in z.reshape(-1, 2):
            k0 = max(0, int(np.floor((a - tz) / pitch)))
            k1 = min(n, int(np.ceil((b - tz) / pitch)))
            grid[ix[r], iy[r], k0:k1] = True
    return grid


def _check_voxels(release, ann, v, faces) -> list[str]:
    rel = ann.get("voxel")
    if not rel:
        return []
    path = release / rel
    if not path.is_file():
        return [f"{rel}: voxel: binvox file missing"]
    try:
        vox = binvox.read(path)
    except Parcel3DError as exc:
        return [f"{rel}: voxel: {exc.problem}"]
    lo, hi = v.min(0), v.max(0)
    pitch = vox.scale / vox.dims[0]
    if (lo < vox.translate - pitch).any() or (hi > vox.translate + vox.scale + pitch).any():
        return [f"{rel}: voxel: the GT mesh (bounds {np.round(lo, 4).tolist()} .. {np.round(hi, 4).tolist()}) extends "
                f"outside the grid (translate {np.round(vox.translate, 4).tolist()}, scale {vox.scale:.4f})"]
    mesh = trimesh.Trimesh(vertices=v, faces=faces, process=False)
    ours = voxelize(v, faces, vox) if mesh.is_watertight else None
    if ours is None or not ours.any():  # an open mesh: its surface's voxels must all be there
        pts, _ = trimesh.sample.sample_surface(mesh, 20_000, seed=1)
        idx = np.floor((pts - vox.translate) / (vox.scale / vox.dims[0])).astype(int)
        ok = ((idx >= 0) & (idx < vox.dims[0])).all(1)
        ours = np.zeros(vox.grid.shape, bool)
        ours[tuple(idx[ok].T)] = True
        recall = (ours & vox.grid).sum() / max(1, ours.sum())
        if recall < VOXEL_IOU_MIN or ok.mean() < VOXEL_IOU_MIN:
            return [f"{rel}: voxel: holds {100 * recall:.0f}% of the open GT mesh's surface voxels "
                    f"(< {100 * VOXEL_IOU_MIN:.0f}%): wrong axis order, translate or scale?"]
        return []
    iou = (ours & vox.grid).sum() / max(1, (ours | vox.grid).sum())
    if iou >= VOXEL_IOU_MIN:
        return []
    # Voxels the surface passes through are in or out depending on the voxeliser's rule (binvox marks
    # them, a centre test may not): a thin box 6 voxels thick differs by up to a third. So the grid
    # passes when it matches either rule.
    pts, _ = trimesh.sample.sample_surface(mesh, 50_000, seed=2)
    idx = np.clip(np.floor((pts - vox.translate) / pitch).astype(int), 0, vox.dims[0] - 1)
    marked = ours.copy()
    marked[tuple(idx.T)] = True  # the conservative rule: every voxel the surface passes through
    iou_marked = (marked & vox.grid).sum() / max(1, (marked | vox.grid).sum())
    if iou_marked >= VOXEL_IOU_MIN:
        return []
    return [f"{rel}: voxel: IoU {iou:.3f} with our voxelisation of the GT mesh ({iou_marked:.3f} counting every "
            f"voxel its surface passes through; < {VOXEL_IOU_MIN}): wrong axis "
            f"order, translate or scale? (dim {vox.dims[0]}, translate {np.round(vox.translate, 5).tolist()}, "
            f"scale {vox.scale:.5f})"]


def _check_image_files(release: Path, image: dict, ann_ids: set, name: str) -> list[str]:
    """``depth_file`` / ``mask_file`` are the scene's files, ``mask_instances`` name this image's annotations
    and every pixel value of mask.png but 0 (an unreadable or missing mask is :func:`check_record`'s finding)."""
    scene, where = Path(image["file_path"]).parent, f"{name} image {image['id']}"
    out = [f"{where}: {key} {image[key]!r} is not {(scene / file).as_posix()}" for key, file in
           (("depth_file", layout.DEPTH), ("mask_file", layout.MASK)) if image[key] != (scene / file).as_posix()]
    out += [f"{where}: mask_instances: annotation_id {m['annotation_id']} is not an annotation of this image"
            for m in image["mask_instances"] if m["annotation_id"] is not None and m["annotation_id"] not in ann_ids]
    try:
        with Image.open(inside(release, image["mask_file"], "image mask_file", name)) as im:
            values = set(np.unique(np.asarray(im)).tolist()) - {0}
    except (Parcel3DError, OSError, ValueError):
        return out
    unlisted = sorted(values - {m["instance_id"] for m in image["mask_instances"]})
    return out + ([f"{image['mask_file']}: holds instance ids {unlisted} that {where} mask_instances does not list"]
                  if unlisted else [])


def _check_one(job: tuple) -> list[str]:
    """The checks of one annotation (``job`` = (release, image, annotation, where)); a broken file is a
    finding, not a crash. Module-level, so a process pool can run it."""
    release, image, ann, where = job
    try:
        return check_record(release, image, ann, where)
    except Parcel3DError as exc:
        return [exc.one_line()]
    except Exception as exc:
        return [f"{where}: {type(exc).__name__}: {' '.join(str(exc).split())}"]


def validate_dataset(release: Path, dataset: dict, name: str = "dataset", mapper=map) -> list[str]:
    """Problems across one merged Omni3D file (``name``, e.g. ``Parcel3D_train.json``): one line each.

    Every record is checked against :mod:`.schema` (missing, unknown, wrongly typed keys); the other checks
    run on the well-formed records, each through ``mapper`` (``map``, or a process pool's ordered map:
    the records are independent, and the problems come back in record order either way)."""
    release = Path(release)
    if shape := schema_check.outline_problem(dataset, name):
        return [shape]
    images = {im["id"]: im for im in dataset["images"]}
    out = schema_check.check_dataset(dataset, name)
    ann_ids: dict = {}
    for ann in dataset["annotations"]:
        ann_ids.setdefault(ann["image_id"], set()).add(ann["id"])
    for image in images.values():
        if not schema_check.malformed(image, "image"):
            out += _check_image_files(release, image, ann_ids.get(image["id"], set()), name)
    jobs = []
    for ann in dataset["annotations"]:
        image = images.get(ann["image_id"])
        if image is None:
            out.append(f"{name}: annotation {ann['id']}: image_id {ann['image_id']} has no image record")
            continue
        if schema_check.malformed(ann, "annotation") or schema_check.malformed(image, "image"):
            continue  # named by the schema check above
        try:
            rgb = inside(release, image["file_path"], "image file_path", name)
        except Parcel3DError as exc:
            out.append(exc.one_line())
            continue
        if not rgb.is_file():
            out.append(f"{image['file_path']}: image missing")
            continue
        jobs.append((release, image, ann, f"{name} annotation {ann['id']} ({Path(image['file_path']).parent.as_posix()})"))
    for found in mapper(_check_one, jobs):
        out += found
    return out


def validate_release(release: Path, datasets: Path | None = None, mapper=map) -> tuple[int, list[str]]:
    """(records checked, problems) over every ``Parcel3D_<split>.json`` of a release (found in
    ``datasets``, by default the release folder itself); ``mapper`` as in :func:`validate_dataset`."""
    release = Path(release)
    files = sorted(Path(datasets or release).glob(layout.DATASET_GLOB))
    if not files:
        return 0, [f"{release}: no Parcel3D_<split>.json (run merge first)"]
    checked, problems = 0, []
    for f in files:
        try:
            data = read_json_object(f, "annotations file")
        except Parcel3DError as exc:
            problems.append(str(exc))
            continue
        checked += len(data["annotations"]) if isinstance(data.get("annotations"), list) else 0
        problems += validate_dataset(release, data, f.name, mapper)
    return checked, problems
