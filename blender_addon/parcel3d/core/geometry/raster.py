"""A small z-buffer rasteriser (numpy): silhouettes, instance ids and z-depth of triangle meshes.

Used for the occlusion pre-check while sampling scenes and for measuring ``depth_error``
against the GT mesh. Pixels are sampled at their centres, like a renderer's first sample
without filter jitter; depth is perspective-correct z along the optical axis.
"""

from __future__ import annotations

import numpy as np

NEAR_Z = 1e-4


def rasterize(triangles: np.ndarray, ids: np.ndarray, K: np.ndarray, width: int, height: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """Rasterise triangles given in Omni3D camera coordinates.

    Parameters
    ----------
    triangles : (m, 3, 3) float, camera-frame vertices of each triangle
    ids : (m,) int, the instance id written where a triangle is nearest
    K : (3, 3) float intrinsics

    Returns
    -------
    depth : (height, width) float32, z-depth, +inf where nothing was hit
    instance : (height, width) int32, id of the nearest triangle, 0 where nothing was hit
    """
    depth = np.full((height, width), np.inf, dtype=np.float64)
    instance = np.zeros((height, width), dtype=np.int32)
    tris = np.asarray(triangles, float)
    ids = np.asarray(ids)
    keep = (tris[:, :, 2] > NEAR_Z).all(axis=1)  # our scenes keep everything in front of the camera
    tris, ids = tris[keep], ids[keep]
    if len(tris) == 0:
        return depth.astype(np.float32), instance
    proj = tris @ np.asarray(K, float).T
    uv = proj[:, :, :2] / proj[:, :, 2:3]
    inv_z = 1.0 / tris[:, :, 2]
    x0 = np.clip(np.floor(uv[:, :, 0].min(1) - 0.5).astype(int), 0, width)
    x1 = np.clip(np.ceil(uv[:, :, 0].max(1) - 0.5).astype(int) + 1, 0, width)
    y0 = np.clip(np.floor(uv[:, :, 1].min(1) - 0.5).astype(int), 0, height)
    y1 = np.clip(np.ceil(uv[:, :, 1].max(1) - 0.5).astype(int) + 1, 0, height)
    ax, ay = uv[:, 0, 0], uv[:, 0, 1]
    bx, by = uv[:, 1, 0], uv[:, 1, 1]
    cx, cy = uv[:, 2, 0], uv[:, 2, 1]
    area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    live = np.nonzero((x1 > x0) & (y1 > y0) & (np.abs(area) >= 1e-12))[0]
    # every (triangle, pixel of its bounding box) pair, in chunks of about CHUNK pairs
    counts = (x1[live] - x0[live]) * (y1[live] - y0[live])
    flat_depth = depth.ravel()
    flat_ids = instance.ravel()
    start = 0
    while start < len(live):
        stop = start + max(1, int(np.searchsorted(np.cumsum(counts[start:]), CHUNK)))
        k, n = live[start:stop], counts[start:stop]
        tri = np.repeat(k, n)
        local = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)  # index inside each box
        w = np.repeat(x1[k] - x0[k], n)
        px = np.repeat(x0[k], n) + local % w + 0.5
        py = np.repeat(y0[k], n) + local // w + 0.5
        w0 = ((bx[tri] - px) * (cy[tri] - py) - (by[tri] - py) * (cx[tri] - px)) / area[tri]
        w1 = ((cx[tri] - px) * (ay[tri] - py) - (cy[tri] - py) * (ax[tri] - px)) / area[tri]
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        tri, px, py, w0, w1, w2 = tri[inside], px[inside], py[inside], w0[inside], w1[inside], w2[inside]
        z = 1.0 / (w0 * inv_z[tri, 0] + w1 * inv_z[tri, 1] + w2 * inv_z[tri, 2])
        pixel = (py - 0.5).astype(np.int64) * width + (px - 0.5).astype(np.int64)
        # nearest first, and among equal depths the triangle drawn first (as a sequential z-buffer would)
        order = np.lexsort((tri, z, pixel))
        pixel, z, tri = pixel[order], z[order], tri[order]
        first = np.ones(len(pixel), bool)
        first[1:] = pixel[1:] != pixel[:-1]
        pixel, z, tri = pixel[first], z[first], tri[first]
        closer = z < flat_depth[pixel]
        flat_depth[pixel[closer]] = z[closer]
        flat_ids[pixel[closer]] = ids[tri[closer]]
        start = stop
    return depth.astype(np.float32), instance


#: (triangle, pixel) pairs evaluated at once: bounds the rasteriser's memory (~100 MB).
CHUNK = 2_000_000


def mesh_triangles_cam(vertices: np.ndarray, faces: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(m, 3, 3) camera-frame triangles of a mesh placed by ``p_cam = R @ v + t``."""
    v = np.asarray(vertices, float) @ np.asarray(R, float).T + np.asarray(t, float)
    return v[np.asarray(faces)]
