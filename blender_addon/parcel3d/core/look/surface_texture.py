"""Paint a parcel's texture in its own UV space: cardboard base, decals on box faces, fill.

Every texel covered by the mesh's UV triangles is traced back to its point on the rest
surface (barycentric interpolation), expressed in the box frame and in the 2D coordinates of
the box face it lies on. Cardboard is then sampled at that physical position, and decals are
placed in face coordinates, so they never cross a face edge, whatever the UV atlas looks like.
A damaged parcel samples this texture through UVs transferred from the rest surface, so its
decals deform with the dent. Texels outside the islands are filled last (texture_fill).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .decals import Placement, torn_corner
from .texture_fill import fill_outside

#: Box faces as (axis, sign); the face's 2D frame (u, v) satisfies u x v = outward normal.
FACES = {"+x": (0, 1), "-x": (0, -1), "+y": (1, 1), "-y": (1, -1), "+z": (2, 1), "-z": (2, -1)}
_FACE_UV = {"+x": ((1, 1), (2, 1)), "-x": ((1, -1), (2, 1)), "+y": ((0, -1), (2, 1)), "-y": ((0, 1), (2, 1)),
            "+z": ((0, 1), (1, 1)), "-z": ((0, 1), (1, -1))}
#: Cardboard sampling offset per face (metres) so neighbouring faces do not repeat each other.
_FACE_OFFSET = {f: (0.37 * k, 0.23 * k) for k, f in enumerate(FACES)}
#: A triangle belongs to a face when its normal is within ~25 deg of the face normal and it
#: lies within this fraction of the box's smallest extent of the face plane.
FACE_NORMAL_MIN_COS = 0.9
FACE_PLANE_TOL = 0.08


@dataclass(frozen=True)
class Decal:
    face: str
    placement: Placement          # in face coordinates, metres
    image: np.ndarray             # (h, w, 4) float RGBA in [0, 1]
    torn: dict | None = None      # a torn-off corner (:func:`.decals.torn_corner`), or none

#: The white paper fibres along a label's tear.
PAPER_FIBRE_RGB = (0.94, 0.93, 0.9)


def face_extents(extents, face: str) -> tuple[float, float]:
    """(width along u, height along v) of a box face, metres."""
    (ua, _), (va, _) = _FACE_UV[face]
    return float(extents[ua]), float(extents[va])


def face_coordinates(points_box: np.ndarray, face: str) -> np.ndarray:
    """(n, 2) face coordinates of (n, 3) box-frame points."""
    (ua, us), (va, vs) = _FACE_UV[face]
    return np.stack([us * points_box[:, ua], vs * points_box[:, va]], axis=1)


def rasterize_uv(uvs: np.ndarray, face_uvs: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Which triangle covers each texel centre, and where.

    Returns
    -------
    triangle : (h, w) int, triangle index or -1
    bary : (h, w, 3) float, barycentric coordinates in that triangle
    """
    w, h = size
    tri_uv = np.asarray(uvs, float)[np.asarray(face_uvs)]
    px = np.stack([tri_uv[..., 0] * w, (1.0 - tri_uv[..., 1]) * h], axis=-1)  # texel units, row 0 on top
    triangle = np.full(h * w, -1, dtype=np.int64)
    bary = np.zeros((h * w, 3))
    x0 = np.clip(np.floor(px[..., 0].min(1) - 0.5).astype(int), 0, w)
    x1 = np.clip(np.ceil(px[..., 0].max(1) - 0.5).astype(int) + 1, 0, w)
    y0 = np.clip(np.floor(px[..., 1].min(1) - 0.5).astype(int), 0, h)
    y1 = np.clip(np.ceil(px[..., 1].max(1) - 0.5).astype(int) + 1, 0, h)
    ax, ay, bx, by, cx, cy = px[:, 0, 0], px[:, 0, 1], px[:, 1, 0], px[:, 1, 1], px[:, 2, 0], px[:, 2, 1]
    area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    live = np.nonzero((x1 > x0) & (y1 > y0) & ~(np.abs(area) < 1e-12))[0]
    counts = (x1[live] - x0[live]) * (y1[live] - y0[live])
    # every (triangle, texel of its bounding box) pair at once, in chunks; where triangles share a
    # texel (an edge), the highest index wins, as drawing them in order would
    start = 0
    while start < len(live):
        stop = start + max(1, int(np.searchsorted(np.cumsum(counts[start:]), _UV_CHUNK)))
        k, n = live[start:stop], counts[start:stop]
        t = np.repeat(k, n)
        local = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        span = np.repeat(x1[k] - x0[k], n)
        col, row = np.repeat(x0[k], n) + local % span, np.repeat(y0[k], n) + local // span
        gx, gy = col + 0.5, row + 0.5
        w0 = ((bx[t] - gx) * (cy[t] - gy) - (by[t] - gy) * (cx[t] - gx)) / area[t]
        w1 = ((cx[t] - gx) * (ay[t] - gy) - (cy[t] - gy) * (ax[t] - gx)) / area[t]
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        texel = row[inside] * w + col[inside]
        t, w0, w1, w2 = t[inside], w0[inside], w1[inside], w2[inside]
        np.maximum.at(triangle, texel, t)
        won = triangle[texel] == t
        bary[texel[won]] = np.stack([w0[won], w1[won], w2[won]], axis=-1)
        start = stop
    return triangle.reshape(h, w), bary.reshape(h, w, 3)


#: (triangle, texel) pairs evaluated at once by :func:`rasterize_uv` (bounds its memory, ~200 MB)
_UV_CHUNK = 2_000_000


def sample_bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray, mirror: bool = False) -> np.ndarray:
    """Sample (h, w, c) ``image`` at fractional texel coordinates (texel centres at +0.5).

    ``mirror`` repeats the image mirrored beyond its borders (a seamless tiling of any image).
    """
    h, w = image.shape[:2]
    fx, fy = np.asarray(x, float) - 0.5, np.asarray(y, float) - 0.5
    if mirror:
        fx = np.abs((fx + w) % (2 * w) - w)
        fy = np.abs((fy + h) % (2 * h) - h)
        fx, fy = np.minimum(fx, w - 1), np.minimum(fy, h - 1)
    fx, fy = np.clip(fx, 0, w - 1), np.clip(fy, 0, h - 1)
    ix, iy = np.minimum(fx.astype(int), w - 2 if w > 1 else 0), np.minimum(fy.astype(int), h - 2 if h > 1 else 0)
    tx, ty = (fx - ix)[..., None], (fy - iy)[..., None]
    jx, jy = np.minimum(ix + 1, w - 1), np.minimum(iy + 1, h - 1)
    top = image[iy, ix] * (1 - tx) + image[iy, jx] * tx
    bottom = image[jy, ix] * (1 - tx) + image[jy, jx] * tx
    return top * (1 - ty) + bottom * ty


def nearest_face(points: np.ndarray, extents) -> np.ndarray:
    """(n,) index into ``list(FACES)`` of the box face each box-frame point lies nearest to (in units of
    the half-edges, so on a flat box the large faces do not win every point)."""
    points = np.asarray(points, float)
    nearest = np.argmax(np.abs(points) / (np.asarray(extents, float) / 2), axis=1)
    negative = points[np.arange(len(points)), nearest] < 0
    return 2 * nearest + negative  # FACES order: +x -x +y -y +z -z


def triangle_faces(vertices_box: np.ndarray, faces: np.ndarray, extents) -> np.ndarray:
    """(m,) face name index into ``list(FACES)`` per triangle, -1 when it lies on no box face."""
    tri = vertices_box[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normal, axis=1)
    normal = normal / np.where(length > 0, length, 1.0)[:, None]
    centre = tri.mean(1)
    out = np.full(len(faces), -1, dtype=np.int64)
    tol = FACE_PLANE_TOL * float(min(extents))
    for k, (axis, sign) in enumerate(FACES.values()):
        aligned = normal[:, axis] * sign >= FACE_NORMAL_MIN_COS
        on_plane = np.abs(centre[:, axis] * sign - extents[axis] / 2) <= tol
        out[aligned & on_plane & (out < 0)] = k
    return out


#: A torn hole's colours: the box's inside seen through it, and the raw board of its torn rim (the
#: outline's outer TORN_BAND, in units of its radius).
HOLE_INSIDE_RGB = (0.06, 0.045, 0.03)
TORN_BOARD_RGB = (0.72, 0.6, 0.43)
TORN_BAND = 0.12


def _paint_holes(values: np.ndarray, points: np.ndarray, face_index: np.ndarray, holes) -> None:
    """In place: texels of ``values`` ((k, 3)) whose rest point ((k, 3), box frame) lies inside a hole."""
    from ..damage.puncture import outline_coordinates

    names = list(FACES)
    for hole in holes:
        sel = np.flatnonzero(face_index == names.index(hole["face"]))
        if not len(sel):
            continue
        t, _, _ = outline_coordinates(points[sel], hole["face"], hole["point_box_m"], hole["radius_m"],
                                      hole["aspect"], np.radians(hole["angle_deg"]), hole["seed"])
        values[sel[t < 1.0]] = TORN_BOARD_RGB
        values[sel[t < 1.0 - TORN_BAND]] = HOLE_INSIDE_RGB


def paint(vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray, face_uvs: np.ndarray, box_to_file: np.ndarray,
          extents, size: tuple[int, int], base: np.ndarray | None = None, cardboard: np.ndarray | None = None,
          tile_m: float = 0.6, decals: list[Decal] = (), fill: bool = True, transparent: bool = False,
          holes: list[dict] = (), marks: list[dict] = ()) -> tuple[np.ndarray, np.ndarray]:
    """The parcel's texture.

    Parameters
    ----------
    vertices : (n, 3) float rest-surface vertices in the mesh file's frame
    faces, face_uvs : (m, 3) int; uvs : (k, 2) float
    box_to_file : (4, 4) float, the OBB frame -> file frame; extents : (3,) float OBB edges (m)
    size : (width, height) of the texture
    base : (h, w, 3) float original texture in [0, 1] (resampled to ``size``) or None
    cardboard : (H, W, 3) float baked board covering ``tile_m`` metres, or None
    transparent : no base at all: return the decals alone, as RGBA (a layer over a live material)
    holes : punctures (``damage.punctures`` records): the texels inside each torn outline become the
        box's dark inside, with a light band of torn board at the rim
    marks : water stains and scuffs (``damage.surface`` records, :mod:`parcel3d.core.damage.surface`)

    Returns
    -------
    texture : (h, w, 3) float in [0, 1], or (h, w, 4) RGBA (straight alpha) when ``transparent``
    covered : (h, w) bool, texels inside the UV islands
    """
    w, h = size
    extents = np.asarray(extents, float)
    obb = np.asarray(box_to_file, float)
    v_box = (np.asarray(vertices, float) - obb[:3, 3]) @ obb[:3, :3]
    triangle, bary = rasterize_uv(uvs, face_uvs, size)
    covered = triangle >= 0
    tri = triangle[covered]
    points = np.einsum("nk,nkd->nd", bary[covered], v_box[np.asarray(faces)[tri]])
    tri_face = triangle_faces(v_box, np.asarray(faces), extents)[tri]
    if base is not None:
        base = np.asarray(base, float)
        if base.shape[:2] != (h, w):
            ys, xs = np.mgrid[0:h, 0:w]
            base = sample_bilinear(base, (xs + 0.5) * base.shape[1] / w, (ys + 0.5) * base.shape[0] / h)
        texture = base[..., :3].copy()
    else:
        texture = np.full((h, w, 3), 0.5)
    values = texture[covered]
    opacity = np.full(len(values), 0.0 if transparent else 1.0)
    names = list(FACES)
    if cardboard is not None:
        # texels on no box face (rounded edges, GSO noise) use the face they lie nearest to
        which = np.where(tri_face >= 0, tri_face, nearest_face(points, extents))
        cw, ch = cardboard.shape[1], cardboard.shape[0]
        for k, name in enumerate(names):
            sel = which == k
            if sel.any():
                uv = face_coordinates(points[sel], name) + _FACE_OFFSET[name]
                values[sel] = sample_bilinear(cardboard, uv[:, 0] / tile_m * cw, (1 - uv[:, 1] / tile_m) * ch,
                                              mirror=True)[:, :3]
    for decal in decals:
        sel = tri_face == names.index(decal.face)
        if not sel.any():
            continue
        uv = face_coordinates(points[sel], decal.face) - np.asarray(decal.placement.centre)
        c, s = np.cos(np.radians(decal.placement.angle_deg)), np.sin(np.radians(decal.placement.angle_deg))
        local = uv @ np.array([[c, -s], [s, c]])  # undo the decal's rotation
        dw, dh = decal.placement.size
        fx, fy = local[:, 0] / dw + 0.5, 0.5 - local[:, 1] / dh
        inside = (fx >= 0) & (fx <= 1) & (fy >= 0) & (fy <= 1)
        if not inside.any():
            continue
        ih, iw = decal.image.shape[:2]
        rgba = sample_bilinear(decal.image, fx[inside] * iw, fy[inside] * ih)
        if decal.torn is not None:  # the torn-off corner shows the board, its edge paper fibres
            missing, fibres = torn_corner(fx[inside], fy[inside], decal.torn)
            rgba[missing, 3] = 0.0
            rgba[fibres] = PAPER_FIBRE_RGB + (1.0,)
        alpha = rgba[:, 3]
        idx = np.nonzero(sel)[0][inside]
        over = alpha + opacity[idx] * (1 - alpha)  # "over" with straight alpha; 1 on an opaque base
        values[idx] = (rgba[:, :3] * alpha[:, None] + values[idx] * (opacity[idx] * (1 - alpha))[:, None]) / \
            np.maximum(over, 1e-12)[:, None]
        opacity[idx] = over
    if marks or holes:
        on_face = which if cardboard is not None else np.where(tri_face >= 0, tri_face, nearest_face(points, extents))
    if marks:
        from ..damage.surface import SCUFF_PALE_RGB, marks_at

        darken, pale = marks_at(points, on_face, marks)
        values[:] = values * darken[:, None] * (1 - pale[:, None]) + np.asarray(SCUFF_PALE_RGB) * pale[:, None]
    if holes:
        _paint_holes(values, points, on_face, holes)
    texture[covered] = values
    if transparent:
        layer = np.zeros((h, w, 4))
        layer[..., :3] = texture
        layer[covered, 3] = opacity
        texture = layer
    if fill and covered.any():
        texture = fill_outside(texture, covered)
    return np.clip(texture, 0.0, 1.0), covered
