"""The pictures of the browse page drawn in Python: thumbnails, overlays, projected boxes.

Every overlay is a paletted PNG of the image's size (index 0 transparent), so it lies exactly on the
image in the page and stays small (one byte a pixel before compression); the page only stacks them.
The same arrays always give the same bytes (no metadata, fixed encoder settings).
"""

from __future__ import annotations

import io
from functools import lru_cache

import numpy as np
from PIL import Image

from parcel3d.core.geometry.camera import project
from parcel3d.core.geometry.cuboid_frame import CORNER_SIGNS, CUBOID_EDGES
from parcel3d.core.geometry.raster import rasterize

#: The +x end of the box (x = +L/2: corners 1, 2, 5, 6), drawn in red like core/release/preview.py.
FRONT_CORNERS = (1, 2, 5, 6)
FRONT_EDGES = [list(e) for e in CUBOID_EDGES if e[0] in FRONT_CORNERS and e[1] in FRONT_CORNERS]
#: The 6 faces of a cuboid as corner quads (Omni3D corner order), for rasterising the intact box.
CUBOID_FACES = ((0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (3, 2, 6, 7), (0, 3, 7, 4), (1, 2, 6, 5))

#: Mask overlay colours: the target, then distractors in turn (RGB), and the overlay's alpha.
TARGET_COLOUR = (40, 230, 120)
DISTRACTOR_COLOURS = ((255, 150, 40), (80, 150, 255), (220, 80, 230), (250, 230, 60), (60, 220, 230),
                      (240, 90, 90), (170, 120, 255), (150, 200, 90))
MASK_ALPHA = 150
DEPTH_MAP, HEAT_MAP = "turbo", "inferno"
#: Heat overlay: a target pixel the intact box does not cover (the dented mesh bulges out of it).
#: A surface point this far (metres) past a box face still lies on it (depth and K are rounded).
SURFACE_TOL_M = 1e-4
#: Heat scale floor (metres): an intact-looking target is not stretched to full colour by noise.
HEAT_MIN_SCALE_M = 0.002


def _png(img: Image.Image, transparency: bytes | None = None) -> bytes:
    buf = io.BytesIO()
    kwargs = {"transparency": transparency} if transparency is not None else {}
    img.save(buf, format="PNG", compress_level=6, **kwargs)
    return buf.getvalue()


@lru_cache(maxsize=None)
def lut(name: str) -> np.ndarray:
    """(256, 3) uint8 RGB of a matplotlib colour map."""
    from matplotlib import colormaps

    return np.round(colormaps[name](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)


def gradient(name: str, stops: int = 11) -> list[str]:
    """``stops`` hex colours along a colour map (the page's legends)."""
    table = lut(name)
    return ["#%02x%02x%02x" % tuple(int(c) for c in table[round(k * 255 / (stops - 1))]) for k in range(stops)]


def _paletted(index: np.ndarray, palette: np.ndarray, alpha: np.ndarray) -> bytes:
    """A P-mode PNG: ``index`` (h, w) uint8 into ``palette`` (256, 3) with per-entry ``alpha``."""
    img = Image.fromarray(np.ascontiguousarray(index, dtype=np.uint8), mode="P")
    img.putpalette(np.asarray(palette, np.uint8).ravel().tolist())
    return _png(img, transparency=bytes(np.asarray(alpha, np.uint8).tolist()))


def thumbnail(rgb: Image.Image, width: int, quality: int = 82) -> tuple[bytes, tuple[int, int]]:
    """A small JPEG of the image, ``width`` pixels wide; (bytes, (w, h))."""
    im = rgb.convert("RGB")
    height = max(1, round(im.height * width / im.width))
    small = im.resize((width, height), Image.LANCZOS)
    buf = io.BytesIO()
    small.save(buf, format="JPEG", quality=quality, optimize=True)
    return buf.getvalue(), (width, height)


def mask_overlay(ids: np.ndarray, target_id: int = 1) -> bytes:
    """Instance ids -> colours: the target green, each distractor its own colour, background clear."""
    ids = np.asarray(ids).astype(np.int64)
    palette = np.zeros((256, 3), np.uint8)
    alpha = np.zeros(256, np.uint8)
    palette[1], alpha[1] = TARGET_COLOUR, MASK_ALPHA
    for k, colour in enumerate(DISTRACTOR_COLOURS):
        palette[2 + k], alpha[2 + k] = colour, MASK_ALPHA
    index = np.zeros(ids.shape, np.uint8)
    index[ids == target_id] = 1
    others = (ids != 0) & (ids != target_id)
    index[others] = 2 + (ids[others] - 2) % len(DISTRACTOR_COLOURS)
    return _paletted(index, palette, alpha)


def depth_overlay(depth: np.ndarray) -> tuple[bytes, list[float]] | None:
    """Z-depth as a colour map (near blue .. far red, turbo), background clear; (png, [near, far])
    in metres, or None when no pixel has a depth."""
    depth = np.asarray(depth, np.float64)
    finite = np.isfinite(depth) & (depth < 1e9)
    if not finite.any():
        return None
    lo, hi = float(depth[finite].min()), float(depth[finite].max())
    scale = (depth - lo) / (hi - lo) if hi > lo else np.zeros_like(depth)
    index = np.zeros(depth.shape, np.uint8)
    index[finite] = 1 + np.clip(np.round(scale[finite] * 254), 0, 254).astype(np.uint8)
    palette = np.zeros((256, 3), np.uint8)
    palette[1:] = lut(DEPTH_MAP)[np.round(np.linspace(0, 255, 255)).astype(int)]
    alpha = np.full(256, 255, np.uint8)
    alpha[0] = 0
    return _paletted(index, palette, alpha), [round(lo, 4), round(hi, 4)]


def box_depth(corners_cam: np.ndarray, K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(h, w) float32 z-depth of the intact cuboid (its nearest faces), +inf off the box."""
    c = np.asarray(corners_cam, float).reshape(8, 3)
    tris = []
    for a, b, cc, d in CUBOID_FACES:
        tris += [(a, b, cc), (a, cc, d)]
    triangles = c[np.asarray(tris)]
    depth, _ = rasterize(triangles, np.ones(len(triangles), np.int32), K, width, height)
    return depth


def surface_distance(depth: np.ndarray, pixels: np.ndarray, corners_cam, K) -> tuple[np.ndarray, np.ndarray]:
    """How far each pixel's surface point lies from the intact cuboid's surface, in metres.

    Each pixel's depth is back-projected through its centre (x = (i + 0.5 - px) z / f); the point is
    taken into the box frame recovered from the 8 corners (centre, axes, half extents) and measured
    to the box's surface: a view-independent measure (a dent seen at a grazing angle reads its depth,
    not the length of the ray through it). Returns ((n,) distances, (n,) bool: the point is outside the box).

    Parameters
    ----------
    depth : (h, w) float, z-depth (metres)
    pixels : (h, w) bool, the pixels to measure (finite depth)
    corners_cam : (8, 3) float, the box corners in the camera frame, Omni3D order
    K : (3, 3) float
    """
    c = np.asarray(corners_cam, float).reshape(8, 3)
    K = np.asarray(K, float).reshape(3, 3)
    centre = c.mean(axis=0)
    M = np.linalg.lstsq(CORNER_SIGNS.astype(float), c - centre, rcond=None)[0].T  # columns: half-edge vectors
    half = np.linalg.norm(M, axis=0)
    R = M / np.where(half > 0, half, 1.0)
    ys, xs = np.nonzero(pixels)
    z = depth[ys, xs]
    points = np.stack([(xs + 0.5 - K[0, 2]) * z / K[0, 0], (ys + 0.5 - K[1, 2]) * z / K[1, 1], z], axis=1)
    local = np.abs((points - centre) @ R)
    beyond = np.maximum(local - half, 0.0)
    outside = (beyond > SURFACE_TOL_M).any(axis=1)  # on a face, up to rounding, counts as on it
    distance = np.where(outside, np.linalg.norm(beyond, axis=1), np.maximum((half - local).min(axis=1), 0.0))
    return distance, outside


def heat_overlay(depth: np.ndarray, target: np.ndarray, corners_cam, K) -> tuple[bytes, dict] | None:
    """The damage heat map: on each visible target pixel, the distance of its surface point from the
    intact box's surface (:func:`surface_distance`; dented in or bulging out), black (0) .. yellow
    (the scale's top, the 99th percentile). (png, {"scale_m", "mean_m", "max_m", "outside", "pixels"};
    ``outside``: points bulging out of the box) or None without target pixels."""
    depth = np.asarray(depth, np.float64)
    target = np.asarray(target, bool) & np.isfinite(depth) & (depth < 1e9)
    if not target.any():
        return None
    values, out_of_box = surface_distance(depth, target, corners_cam, K)
    if not np.isfinite(values).all():
        raise ValueError("the box and K give distances that are not finite")
    scale = max(float(np.percentile(values, 99)), HEAT_MIN_SCALE_M)
    index = np.zeros(depth.shape, np.uint8)
    index[target] = 1 + np.clip(np.round(values / scale * 254), 0, 254).astype(np.uint8)
    palette = np.zeros((256, 3), np.uint8)
    palette[1:] = lut(HEAT_MAP)[np.round(np.linspace(0, 255, 255)).astype(int)]
    alpha = np.full(256, 230, np.uint8)
    alpha[0] = 0
    stats = {"scale_m": round(scale, 5), "mean_m": round(float(values.mean()), 5),
             "max_m": round(float(values.max()), 5), "outside": int(out_of_box.sum()), "pixels": int(target.sum())}
    return _paletted(index, palette, alpha), stats


def projected_corners(annotation: dict, K) -> list[list[float]] | None:
    """The 8 corners of ``bbox3D_cam`` projected with K (pixels, pixel-edge convention), or None when
    the box is behind the camera."""
    corners = np.asarray(annotation.get("bbox3D_cam") or [], float)
    if corners.shape != (8, 3) or annotation.get("behind_camera") or (corners[:, 2] <= 0).any():
        return None
    with np.errstate(all="ignore"):
        uv = project(np.asarray(K, float).reshape(3, 3), corners)
    if not np.isfinite(uv).all():  # finite but huge numbers in the record: nothing sensible to draw
        return None
    return [[round(float(u), 3), round(float(v), 3)] for u, v in uv]
