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
from parcel3d.core.geometry.cuboid_frame import CUBOID_EDGES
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
OUTSIDE_COLOUR = (0, 255, 255)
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


def heat_overlay(depth: np.ndarray, target: np.ndarray, corners_cam, K) -> tuple[bytes, dict] | None:
    """The damage heat map: on each visible target pixel, |scene depth - depth of the intact box|
    (the annotation's cuboid rasterised), black (0) .. yellow (the scale's top); pixels the box does
    not cover in cyan. (png, {"scale_m", "mean_m", "max_m", "outside"}) or None without target pixels."""
    depth = np.asarray(depth, np.float64)
    target = np.asarray(target, bool) & np.isfinite(depth) & (depth < 1e9)
    if not target.any():
        return None
    h, w = depth.shape
    box = box_depth(corners_cam, K, w, h).astype(np.float64)
    covered = target & np.isfinite(box)
    outside = target & ~np.isfinite(box)
    diff = np.abs(depth - np.where(np.isfinite(box), box, 0.0))
    values = diff[covered]
    scale = max(float(np.percentile(values, 99)) if values.size else 0.0, HEAT_MIN_SCALE_M)
    index = np.zeros(depth.shape, np.uint8)
    index[covered] = 1 + np.clip(np.round(diff[covered] / scale * 253), 0, 253).astype(np.uint8)
    index[outside] = 255
    palette = np.zeros((256, 3), np.uint8)
    palette[1:255] = lut(HEAT_MAP)[np.round(np.linspace(0, 255, 254)).astype(int)]
    palette[255] = OUTSIDE_COLOUR
    alpha = np.full(256, 230, np.uint8)
    alpha[0] = 0
    stats = {"scale_m": round(scale, 5), "mean_m": round(float(values.mean()), 5) if values.size else None,
             "max_m": round(float(values.max()), 5) if values.size else None, "outside": int(outside.sum()),
             "pixels": int(target.sum())}
    return _paletted(index, palette, alpha), stats


def projected_corners(annotation: dict, K) -> list[list[float]] | None:
    """The 8 corners of ``bbox3D_cam`` projected with K (pixels, pixel-edge convention), or None when
    the box is behind the camera."""
    corners = np.asarray(annotation.get("bbox3D_cam") or [], float)
    if corners.shape != (8, 3) or annotation.get("behind_camera") or (corners[:, 2] <= 0).any():
        return None
    uv = project(np.asarray(K, float).reshape(3, 3), corners)
    return [[round(float(u), 3), round(float(v), 3)] for u, v in uv]
