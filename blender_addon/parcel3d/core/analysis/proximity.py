"""Exact closest points of many query points on a triangle mesh (numpy + scipy k-d trees).

For each point an upper bound of its distance is the distance to the nearest vertex; only triangles
whose bounding sphere comes within that bound can hold the closest point. Those (point, triangle)
pairs are evaluated exactly and vectorised with Ericson's region test (Real-Time Collision
Detection, 5.1.5).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: (point, triangle) pairs evaluated per vectorised batch (bounds memory).
BATCH_PAIRS = 400_000


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(n, 3) float closest points on triangles (a, b, c) to points p, all (n, 3) float."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    out = np.empty_like(p)
    done = np.zeros(len(p), bool)

    def take(mask, value):
        m = mask & ~done
        out[m] = value[m] if value.ndim == 2 else value
        done[m] = True

    with np.errstate(divide="ignore", invalid="ignore"):
        take((d1 <= 0) & (d2 <= 0), a)                                          # vertex a
        take((d3 >= 0) & (d4 <= d3), b)                                         # vertex b
        take((d6 >= 0) & (d5 <= d6), c)                                         # vertex c
        take((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + (d1 / (d1 - d3))[:, None] * ab)       # edge ab
        take((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + (d2 / (d2 - d6))[:, None] * ac)       # edge ac
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        take((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + w[:, None] * (c - b))  # edge bc
        denom = 1.0 / (va + vb + vc)
        inner = a + (vb * denom)[:, None] * ab + (vc * denom)[:, None] * ac
    take(np.ones(len(p), bool), inner)                                          # face interior
    bad = ~np.isfinite(out).all(axis=1)  # degenerate triangles: fall back to the nearest vertex
    if bad.any():
        verts = np.stack([a[bad], b[bad], c[bad]], axis=1)
        k = np.argmin(((verts - p[bad, None]) ** 2).sum(-1), axis=1)
        out[bad] = verts[np.arange(len(k)), k]
    return out


def closest_points(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact closest points on a mesh.

    Parameters
    ----------
    points : (n, 3) float; vertices : (v, 3) float; faces : (m, 3) int

    Returns
    -------
    distance : (n,) float; closest : (n, 3) float; face : (n,) int
    """
    pts = np.asarray(points, float)
    tri = np.asarray(vertices, float)[np.asarray(faces)]
    centroid = tri.mean(axis=1)
    radius = np.sqrt(((tri - centroid[:, None]) ** 2).sum(-1)).max(axis=1)
    bound, _ = cKDTree(np.asarray(vertices, float)).query(pts, k=1)
    candidates = cKDTree(centroid).query_ball_point(pts, bound + radius.max() + 1e-12)
    best = np.full(len(pts), np.inf)
    closest = np.zeros_like(pts)
    face = np.full(len(pts), -1, int)
    counts = np.fromiter((len(c) for c in candidates), int, len(pts))
    pi = np.repeat(np.arange(len(pts)), counts)
    ti = np.fromiter((t for c in candidates for t in c), int, int(counts.sum()))
    keep = np.linalg.norm(pts[pi] - centroid[ti], axis=1) - radius[ti] <= bound[pi] + 1e-12
    pi, ti = pi[keep], ti[keep]
    for s in range(0, len(pi), BATCH_PAIRS):
        p_, t_ = pi[s:s + BATCH_PAIRS], ti[s:s + BATCH_PAIRS]
        q = closest_on_triangles(pts[p_], tri[t_, 0], tri[t_, 1], tri[t_, 2])
        d = np.linalg.norm(q - pts[p_], axis=1)
        order = np.lexsort((d, p_))  # per point, nearest first
        first = np.ones(len(order), bool)
        first[1:] = p_[order][1:] != p_[order][:-1]
        sel = order[first]
        better = d[sel] < best[p_[sel]]
        upd = p_[sel][better]
        best[upd], closest[upd], face[upd] = d[sel][better], q[sel][better], t_[sel][better]
    return best, closest, face
