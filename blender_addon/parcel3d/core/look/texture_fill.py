"""UV-space texture tools: extrapolation beyond the UV islands (their mask: ``surface_texture.rasterize_uv``).

A damaged parcel keeps its original texture through transferred UVs; texels outside the original
UV islands would show as black seams once mip-mapping or the new triangles sample them, so they
are filled outward, ring by ring, with the average of their already-filled neighbours
(pixel-wise nearest-neighbour averaging).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def extrapolate(image: np.ndarray, known: np.ndarray, max_rings: int | None = None) -> np.ndarray:
    """Fill every texel outside ``known`` from its known 8-neighbours, one ring at a time.

    Parameters
    ----------
    image : (h, w, c) float or uint8
    known : (h, w) bool, the texels inside the UV islands

    Each ring's texels are averaged from their 3x3 neighbourhood, coordinates clamped at the
    border (``ndimage.convolve(mode="nearest")``'s sums, added in the same order, so the values are
    the same to the bit), but only the ring's texels are averaged, not the whole image's.
    """
    out, _ = _fill_rings(image, known, max_rings)
    result = out if np.asarray(image).ndim == 3 else out[..., 0]
    return result.astype(np.asarray(image).dtype) if np.issubdtype(np.asarray(image).dtype, np.integer) else result


def _fill_rings(image: np.ndarray, known: np.ndarray, max_rings: int | None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`extrapolate`'s work: ((h, w, c) float64 image, (h, w) bool texels filled so far)."""
    out = np.asarray(image, dtype=np.float64).copy()
    if out.ndim == 2:
        out = out[..., None]
    filled = np.asarray(known, bool).copy()
    if not filled.any():
        raise ValueError("no known texel to extrapolate from")
    h, w = filled.shape
    rings = 0
    while not filled.all() and (max_rings is None or rings < max_rings):
        ring_y, ring_x = np.nonzero(ndimage.binary_dilation(filled, structure=_NEIGHBOURHOOD) & ~filled)
        weights = np.zeros(len(ring_y))
        sums = np.zeros((len(ring_y), out.shape[-1]))
        for dy, dx in _OFFSETS:
            ny, nx = np.clip(ring_y + dy, 0, h - 1), np.clip(ring_x + dx, 0, w - 1)
            known_here = filled[ny, nx]
            weights += known_here
            sums += out[ny, nx] * known_here[:, None]
        out[ring_y, ring_x] = sums / weights[:, None]
        filled[ring_y, ring_x] = True
        rings += 1
    return out, filled


_NEIGHBOURHOOD = np.ones((3, 3), bool)
#: the 3x3 neighbourhood in row-major order: the order scipy's correlation adds it in
_OFFSETS = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]


#: Rings filled by neighbour averaging before the rest is copied from the nearest filled texel;
#: beyond a few rings nothing samples the fill at a visible mip level, and averaging costs a
#: full-image pass per ring.
AVERAGED_RINGS = 8


def fill_outside(image: np.ndarray, known: np.ndarray, rings: int = AVERAGED_RINGS) -> np.ndarray:
    """Every texel filled: ``rings`` rings by :func:`extrapolate`, the rest by the nearest filled texel.

    Parameters
    ----------
    image : (h, w, c) float
    known : (h, w) bool
    """
    near, filled = _fill_rings(image, known, rings)
    near = near if np.asarray(image).ndim == 3 else near[..., 0]
    if filled.all():
        return near
    _, (iy, ix) = ndimage.distance_transform_edt(~filled, return_indices=True)
    return near[iy, ix]
