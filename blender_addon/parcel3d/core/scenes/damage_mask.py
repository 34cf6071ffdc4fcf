"""The damage mask of a scene: the target's pixels where its surface is damaged (pure numpy).

A pixel of the visible target is damaged when the GT mesh's surface seen there lies farther than
:data:`~parcel3d.core.tolerances.DAMAGE_MASK_M` (3 mm) from the target's cuboid: dents, crushed
walls, bulges and the pockets of punctures. An intact box has none (its scanned surface's own
deviations from the box, rounded edges and seams, are not damage). The surface point of each pixel
is the GT mesh's z-buffer at the pixel centre, the same the depth check uses, so the mask follows
the GT mesh exactly; ``validate`` checks it by ray-casting the mesh on its own.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from ..geometry.cuboid import surface_distance
from ..tolerances import DAMAGE_MASK_M

#: The value of a damaged pixel in ``damage_mask.png`` (0 elsewhere).
DAMAGED = 1


def box_half_extents(dimensions) -> np.ndarray:
    """(3,) half-edges of the GT mesh's frame (x = L, y = H, z = W) from Omni3D ``dimensions`` [W, H, L]."""
    d = np.asarray(dimensions, float)
    return np.array([d[2], d[1], d[0]]) / 2


def pixel_points(K: np.ndarray, ys: np.ndarray, xs: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(n, 3) camera-frame points at z-depth ``z`` on the rays through pixel centres (xs, ys)."""
    x = (xs + 0.5 - K[0, 2]) / K[0, 0]
    y = (ys + 0.5 - K[1, 2]) / K[1, 1]
    return np.stack([x * z, y * z, z], axis=1)


def damage_mask(visible: np.ndarray, gt_depth: np.ndarray, K: np.ndarray, R_cam: np.ndarray,
                center_cam: np.ndarray, dimensions, damaged: bool) -> np.ndarray:
    """(h, w) uint8: :data:`DAMAGED` where the visible target's surface is damaged, else 0.

    Parameters
    ----------
    visible : (h, w) bool, the target's pixels in the render (mask.png)
    gt_depth : (h, w) float, z-depth of the GT mesh alone at pixel centres, +inf off it
    K : (3, 3); R_cam : (3, 3) object -> camera; center_cam : (3,); dimensions : [W, H, L]
    damaged : the target is a damaged box (an intact one has an empty mask)
    """
    out = np.zeros(visible.shape, np.uint8)
    if not damaged:
        return out
    ys, xs = np.nonzero(visible & np.isfinite(gt_depth))
    points = pixel_points(np.asarray(K, float), ys, xs, gt_depth[ys, xs].astype(float))
    local = (points - np.asarray(center_cam, float)) @ np.asarray(R_cam, float)  # R^T (p - c)
    far = surface_distance(local, box_half_extents(dimensions)) > DAMAGE_MASK_M
    out[ys[far], xs[far]] = DAMAGED
    return out


def mask_png(mask: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.asarray(mask, np.uint8), mode="L").save(buf, format="PNG", compress_level=6)
    return buf.getvalue()
