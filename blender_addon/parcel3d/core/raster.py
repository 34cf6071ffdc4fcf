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
    for k in np.nonzero((x1 > x0) & (y1 > y0))[0]:
        (ax, ay), (bx, by), (cx, cy) = uv[k]
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if abs(area) < 1e-12:
            continue
        xs = np.arange(x0[k], x1[k]) + 0.5
        ys = np.arange(y0[k], y1[k]) + 0.5
        px, py = np.meshgrid(xs, ys)
        w0 = ((bx - px) * (cy - py) - (by - py) * (cx - px)) / area
        w1 = ((cx - px) * (ay - py) - (cy - py) * (ax - px)) / area
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        if not inside.any():
            continue
        z = 1.0 / (w0 * inv_z[k, 0] + w1 * inv_z[k, 1] + w2 * inv_z[k, 2])
        region = depth[y0[k]:y1[k], x0[k]:x1[k]]
        closer = inside & (z < region)
        region[closer] = z[closer]
        instance[y0[k]:y1[k], x0[k]:x1[k]][closer] = ids[k]
    return depth.astype(np.float32), instance


def mesh_triangles_cam(vertices: np.ndarray, faces: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(m, 3, 3) camera-frame triangles of a mesh placed by ``p_cam = R @ v + t``."""
    v = np.asarray(vertices, float) @ np.asarray(R, float).T + np.asarray(t, float)
    return v[np.asarray(faces)]
