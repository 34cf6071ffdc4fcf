"""Exact intersection over union of oriented 3D boxes, and of axis-aligned 2D boxes.

A 3D box is given by its 8 corners in Omni3D's order (``core.geometry.cuboid_frame.CORNER_SIGNS``), any
pose and size. The intersection of two boxes is a convex polyhedron: the intersection of their 12
half-spaces, found with scipy's ``HalfspaceIntersection`` around a strictly interior point (the
Chebyshev centre, a small linear programme), and measured with ``ConvexHull``. No PyTorch3D.

As in Omni3D's ``box3d_overlap``, a box whose faces are not planar or whose volume is zero gets IoU 0.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from .. import tolerances as tol

#: The six faces as corner indices (Omni3D's ``_box_planes``), each a closed loop.
BOX_FACES = np.array([[0, 1, 2, 3], [3, 2, 6, 7], [0, 1, 5, 4], [0, 3, 7, 4], [1, 2, 6, 5], [4, 5, 6, 7]])


def box_halfspaces(corners: np.ndarray) -> np.ndarray:
    """Outward half-spaces of a box, ``A x + b <= 0`` inside.

    Parameters
    ----------
    corners : (8, 3) float, Omni3D corner order

    Returns
    -------
    (6, 4) float rows ``[a_x, a_y, a_z, b]`` with unit ``a`` pointing out of the box.
    """
    c = np.asarray(corners, float)
    centre = c.mean(axis=0)
    rows = []
    for face in BOX_FACES:
        p = c[face]
        n = np.cross(p[2] - p[0], p[3] - p[1])  # diagonals: robust for any corner winding
        n = n / np.linalg.norm(n)
        d = -float(n @ p.mean(axis=0))
        if n @ centre + d > 0:  # make it point outwards
            n, d = -n, -d
        rows.append([*n, d])
    return np.asarray(rows)


def box_volume(corners: np.ndarray) -> float:
    """Volume of the convex hull of the 8 corners ((8, 3) float); 0 when degenerate."""
    try:
        return float(ConvexHull(np.asarray(corners, float)).volume)
    except QhullError:
        return 0.0


def is_valid_box(corners: np.ndarray) -> bool:
    """Planar faces (fourth corner on the plane of the other three) and a non-zero volume."""
    c = np.asarray(corners, float)
    if c.shape != (8, 3) or not np.isfinite(c).all():
        return False
    size = float(np.ptp(c, axis=0).max())
    if size <= 0:
        return False
    for face in BOX_FACES:
        p = c[face]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        norm = np.linalg.norm(n)
        if norm <= 0:
            return False
        if abs((p[3] - p[0]) @ (n / norm)) > tol.COPLANAR_REL_TOL * size:
            return False
    return box_volume(c) > tol.MIN_BOX_VOLUME


def _interior_point(halfspaces: np.ndarray) -> tuple[np.ndarray, float]:
    """Chebyshev centre and radius of ``{x : A x + b <= 0}`` (radius <= 0 when empty)."""
    A, b = halfspaces[:, :3], halfspaces[:, 3]
    norms = np.linalg.norm(A, axis=1)
    # maximise r  s.t.  A x + r |a| <= -b
    res = linprog(c=[0, 0, 0, -1], A_ub=np.hstack([A, norms[:, None]]), b_ub=-b,
                  bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if not res.success:
        return np.zeros(3), 0.0
    return res.x[:3], float(res.x[3])


def intersection_volume(corners_a: np.ndarray, corners_b: np.ndarray) -> float:
    """Volume of the intersection of two convex boxes ((8, 3) float each)."""
    a, b = np.asarray(corners_a, float), np.asarray(corners_b, float)
    # quick rejection by bounding spheres
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    ra = np.linalg.norm(a - ca, axis=1).max()
    rb = np.linalg.norm(b - cb, axis=1).max()
    if np.linalg.norm(ca - cb) >= ra + rb:
        return 0.0
    hs = np.vstack([box_halfspaces(a), box_halfspaces(b)])
    point, radius = _interior_point(hs)
    shortest = min(_shortest_edge(a), _shortest_edge(b))
    if radius <= tol.EMPTY_INTERSECTION_REL * shortest:
        return 0.0  # empty, or touching along a face / edge
    try:
        verts = HalfspaceIntersection(hs, point).intersections
        return float(ConvexHull(verts).volume)
    except QhullError:
        return 0.0


def _shortest_edge(c: np.ndarray) -> float:
    return float(min(np.linalg.norm(c[1] - c[0]), np.linalg.norm(c[3] - c[0]), np.linalg.norm(c[4] - c[0])))


def iou_3d(corners_a: np.ndarray, corners_b: np.ndarray) -> float:
    """IoU of two oriented boxes ((8, 3) float each, Omni3D corner order); 0 if either is invalid."""
    if not (is_valid_box(corners_a) and is_valid_box(corners_b)):
        return 0.0
    inter = intersection_volume(corners_a, corners_b)
    union = box_volume(corners_a) + box_volume(corners_b) - inter
    return float(min(1.0, inter / union)) if union > 0 else 0.0


def iou_3d_matrix(dets: np.ndarray, gts: np.ndarray) -> np.ndarray:
    """(d, g) float IoU of (d, 8, 3) detections against (g, 8, 3) ground truths."""
    dets, gts = np.asarray(dets, float).reshape(-1, 8, 3), np.asarray(gts, float).reshape(-1, 8, 3)
    out = np.zeros((len(dets), len(gts)))
    valid_g = [is_valid_box(g) for g in gts]
    vol_g = [box_volume(g) for g in gts]
    for i, d in enumerate(dets):
        if not is_valid_box(d):
            continue
        vol_d = box_volume(d)
        for j, g in enumerate(gts):
            if valid_g[j]:
                inter = intersection_volume(d, g)
                union = vol_d + vol_g[j] - inter
                out[i, j] = min(1.0, inter / union) if union > 0 else 0.0
    return out


def iou_2d_matrix(dets_xywh: np.ndarray, gts_xywh: np.ndarray) -> np.ndarray:
    """(d, g) float IoU of (d, 4) against (g, 4) boxes ``[x, y, w, h]`` (COCO, non-crowd)."""
    d = np.asarray(dets_xywh, float).reshape(-1, 4)
    g = np.asarray(gts_xywh, float).reshape(-1, 4)
    x0 = np.maximum(d[:, None, 0], g[None, :, 0])
    y0 = np.maximum(d[:, None, 1], g[None, :, 1])
    x1 = np.minimum(d[:, None, 0] + d[:, None, 2], g[None, :, 0] + g[None, :, 2])
    y1 = np.minimum(d[:, None, 1] + d[:, None, 3], g[None, :, 1] + g[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    union = (d[:, 2] * d[:, 3])[:, None] + (g[:, 2] * g[:, 3])[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
