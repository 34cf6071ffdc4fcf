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


def iou_3d_matrix(dets: np.ndarray, gts: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """(d, g) float IoU of (d, 8, 3) detections against (g, 8, 3) ground truths.

    The same numbers as :func:`iou_3d` pair by pair (the tests hold them to 1e-12), computed so it
    scales: per box once, vectorised, its validity, hull volume and half-spaces; pairs whose bounding
    spheres (the rule of :func:`intersection_volume`) or axis-aligned bounding boxes are disjoint are
    exactly 0 and skipped; for the remaining pairs the vertices of the intersection polytope (corners of
    one box inside the other, edges of one crossing the faces of the other) are found in numpy and only
    their convex hull's volume is a per-pair call. A box whose half-spaces do not meet in a box-shaped
    polytope (almost-planar faces far from their corners) takes the per-pair path.
    """
    return iou_3d_matrices([(dets, gts)], chunk)[0]


def iou_3d_matrices(blocks: list[tuple[np.ndarray, np.ndarray]], chunk: int = 2048) -> list[np.ndarray]:
    """:func:`iou_3d_matrix` of many (detections, ground truths) blocks (e.g. one per image and
    category) in one vectorised pass: the per-box work is done once for all blocks."""
    blocks = [(np.asarray(d, float).reshape(-1, 8, 3), np.asarray(g, float).reshape(-1, 8, 3)) for d, g in blocks]
    outs = [np.zeros((len(d), len(g))) for d, g in blocks]
    nd = np.array([len(d) for d, _ in blocks], int)
    ng = np.array([len(g) for _, g in blocks], int)
    if not len(blocks) or not (nd * ng).any():
        return outs
    dets = np.concatenate([d for d, _ in blocks])
    gts = np.concatenate([g for _, g in blocks])
    od, og = np.concatenate([[0], np.cumsum(nd)]), np.concatenate([[0], np.cumsum(ng)])
    # every (detection, ground truth) pair within a block, as global indices
    di_parts, gi_parts, blk_parts = [], [], []
    for k in np.nonzero(nd * ng)[0]:
        ii, jj = np.meshgrid(np.arange(nd[k]), np.arange(ng[k]), indexing="ij")
        di_parts.append(od[k] + ii.ravel())
        gi_parts.append(og[k] + jj.ravel())
        blk_parts.append(np.full(ii.size, k))
    di, gi, blk = np.concatenate(di_parts), np.concatenate(gi_parts), np.concatenate(blk_parts)
    values = _pair_ious(dets, gts, di, gi, chunk)
    for k, i, j, v in zip(blk[values > 0], di[values > 0], gi[values > 0], values[values > 0]):
        outs[k][i - od[k], j - og[k]] = v
    return outs


def _pair_ious(dets: np.ndarray, gts: np.ndarray, di: np.ndarray, gi: np.ndarray, chunk: int) -> np.ndarray:
    """IoU of the pairs (dets[di[n]], gts[gi[n]])."""
    values = np.zeros(len(di))
    bd, bg = _BoxBatch(dets), _BoxBatch(gts)
    idx = np.arange(len(di))
    keep = bd.valid[di] & bg.valid[gi]
    # exact pruning: disjoint bounding spheres (as intersection_volume) or disjoint AABBs of the polytopes
    dist = np.linalg.norm(bd.centre[di] - bg.centre[gi], axis=1)
    keep &= dist < bd.radius[di] + bg.radius[gi]
    keep &= (np.minimum(bd.hi[di], bg.hi[gi]) > np.maximum(bd.lo[di], bg.lo[gi])).all(axis=1)
    idx, di, gi = idx[keep], di[keep], gi[keep]
    fast = bd.fast[di] & bg.fast[gi]
    for n, i, j in zip(idx[~fast], di[~fast], gi[~fast]):
        inter = intersection_volume(dets[i], gts[j])
        union = bd.volume[i] + bg.volume[j] - inter
        values[n] = min(1.0, inter / union) if union > 0 else 0.0
    idx, di, gi = idx[fast], di[fast], gi[fast]
    for s in range(0, len(di), chunk):
        i, j = di[s:s + chunk], gi[s:s + chunk]
        pts, ok = _intersection_vertices(bd, i, bg, j)
        for n in range(len(i)):
            p = pts[n][ok[n]]
            inter = _hull_volume(p) if len(p) >= 4 else 0.0
            if inter < 0:  # qhull refused an awkward point set: the per-pair path decides
                inter = intersection_volume(dets[i[n]], gts[j[n]])
            union = bd.volume[i[n]] + bg.volume[j[n]] - inter
            values[idx[s + n]] = min(1.0, inter / union) if union > 0 else 0.0
    return values


def _corner_faces() -> tuple[np.ndarray, np.ndarray]:
    """(8, 3) the three faces meeting at each corner, (12, 2) the corners of each edge."""
    faces = [sorted(f for f in range(6) if c in BOX_FACES[f]) for c in range(8)]
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if len(set(faces[a]) & set(faces[b])) == 2]
    return np.array(faces), np.array(edges)


_CORNER_FACES, _EDGES = _corner_faces()
#: Signed distance (relative to the larger box's size) up to which a point counts as inside a box.
_INSIDE_REL_TOL = 1e-10


def _hull_volume(points: np.ndarray) -> float:
    """Convex hull volume; 0 for a flat or empty intersection, -1 when qhull fails otherwise."""
    if (np.ptp(points, axis=0) <= 0).any():
        return 0.0
    try:
        return float(ConvexHull(points).volume)
    except QhullError as exc:
        return 0.0 if "initial simplex is flat" in str(exc) or "QH6154" in str(exc) else -1.0


class _BoxBatch:
    """Per-box quantities of (n, 8, 3) corners for :func:`iou_3d_matrix` (vectorised where possible).

    valid : :func:`is_valid_box` of each; volume : :func:`box_volume`; planes : (n, 6, 4) the
    half-spaces of :func:`box_halfspaces`; vertices : (n, 8, 3) their polytope's corners (the three
    planes of each corner meeting); fast : the polytope is that box (its corners satisfy every
    half-space and lie near the given corners); lo / hi : the polytope's AABB; centre / radius : the
    corners' bounding sphere as :func:`intersection_volume` takes it.
    """

    def __init__(self, c: np.ndarray):
        n = len(c)
        finite = np.isfinite(c).all(axis=(1, 2))
        c = np.where(finite[:, None, None], c, 0.0)
        self.size = np.ptp(c, axis=1).max(axis=1)
        p = c[:, BOX_FACES]                                      # (n, 6, 4, 3)
        nrm = np.cross(p[:, :, 1] - p[:, :, 0], p[:, :, 2] - p[:, :, 0])
        norm = np.linalg.norm(nrm, axis=2)
        with np.errstate(invalid="ignore", divide="ignore"):
            off = np.abs(np.einsum("nfk,nfk->nf", p[:, :, 3] - p[:, :, 0], nrm / norm[:, :, None]))
        planar = (norm > 0).all(axis=1) & (np.nan_to_num(off, nan=np.inf) <= tol.COPLANAR_REL_TOL *
                                           self.size[:, None]).all(axis=1)
        cand = finite & (self.size > 0) & planar
        self.volume = np.zeros(n)
        for k in np.nonzero(cand)[0]:
            self.volume[k] = box_volume(c[k])
        self.valid = cand & (self.volume > tol.MIN_BOX_VOLUME)
        # half-spaces exactly as box_halfspaces (diagonal normals, planes through the face centroids)
        nd = np.cross(p[:, :, 2] - p[:, :, 0], p[:, :, 3] - p[:, :, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            nd = nd / np.linalg.norm(nd, axis=2, keepdims=True)
        d = -np.einsum("nfk,nfk->nf", nd, p.mean(axis=2))
        centre = c.mean(axis=1)
        flip = np.einsum("nfk,nk->nf", nd, centre) + d > 0
        sign = np.where(flip, -1.0, 1.0)
        self.normals, self.offsets = nd * sign[:, :, None], d * sign
        self.centre = centre
        self.radius = np.linalg.norm(c - centre[:, None], axis=2).max(axis=1)
        # the polytope's corners: the three planes of each corner
        A = self.normals[:, _CORNER_FACES]                        # (n, 8, 3, 3)
        b = -self.offsets[:, _CORNER_FACES]                       # (n, 8, 3)
        det = np.linalg.det(np.where(self.valid[:, None, None, None], A, np.eye(3)))
        solvable = self.valid & (np.abs(det) > 1e-12).all(axis=1)
        A = np.where(solvable[:, None, None, None], A, np.eye(3))
        v = np.linalg.solve(A, b[..., None])[..., 0]
        self.vertices = np.where(solvable[:, None, None], v, c)
        inside = np.einsum("nvk,nfk->nvf", self.vertices, self.normals) + self.offsets[:, None, :]
        tol_abs = _INSIDE_REL_TOL * np.maximum(self.size, 1e-300)
        near = np.linalg.norm(self.vertices - c, axis=2).max(axis=1) <= 1e-3 * self.size
        self.fast = solvable & (inside <= tol_abs[:, None, None]).all(axis=(1, 2)) & near
        self.lo, self.hi = self.vertices.min(axis=1), self.vertices.max(axis=1)
        self.lo = np.where(self.fast[:, None], self.lo, c.min(axis=1) - self.size[:, None])  # loose if slow
        self.hi = np.where(self.fast[:, None], self.hi, c.max(axis=1) + self.size[:, None])


def _intersection_vertices(a: _BoxBatch, i: np.ndarray, b: _BoxBatch, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Candidate vertices (P, 160, 3) of the intersections of boxes ``a[i]`` and ``b[j]`` and which of
    them are vertices (P, 160) bool: corners of one inside the other, edges of one crossing a face
    plane of the other at a point inside the other."""
    tol_abs = _INSIDE_REL_TOL * np.maximum(a.size[i], b.size[j])[:, None, None]
    parts, masks = [], []
    for (x, xi), (y, yi) in (((a, i), (b, j)), ((b, j), (a, i))):
        vx = x.vertices[xi]                                       # (P, 8, 3)
        ny, oy = y.normals[yi], y.offsets[yi]                     # (P, 6, 3), (P, 6)
        s = np.einsum("pvk,pfk->pvf", vx, ny) + oy[:, None, :]    # (P, 8, 6) signed distances to y's planes
        parts.append(vx)
        masks.append((s <= tol_abs).all(axis=2))
        s0, s1 = s[:, _EDGES[:, 0]], s[:, _EDGES[:, 1]]           # (P, 12, 6)
        cross = (s0 * s1 <= 0) & (s0 != s1)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(cross, s0 / np.where(cross, s0 - s1, 1.0), 0.0)
        p0, p1 = vx[:, _EDGES[:, 0]], vx[:, _EDGES[:, 1]]         # (P, 12, 3)
        q = p0[:, :, None] + t[..., None] * (p1 - p0)[:, :, None]  # (P, 12, 6, 3)
        sq = np.einsum("pefk,pgk->pefg", q, ny) + oy[:, None, None, :]
        parts.append(q.reshape(len(xi), -1, 3))
        masks.append((cross & (sq <= tol_abs[..., None]).all(axis=3)).reshape(len(xi), -1))
    return np.concatenate(parts, axis=1), np.concatenate(masks, axis=1)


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
