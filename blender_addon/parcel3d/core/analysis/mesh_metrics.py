"""Mesh metrics as in Mesh R-CNN (``meshrcnn/utils/metrics.py: compare_meshes``), in numpy/scipy.

Both meshes are scaled by the same factor so that the ground truth's reference length becomes 10
("gt-10"; we use the longest edge of the ground-truth 3D box, the cuboid the paper scales by), then
10,000 points are sampled uniformly (area-weighted) on each surface with their face normals, and

- Chamfer-L2 = mean squared distance pred -> nearest gt + mean squared distance gt -> nearest pred;
- normal consistency = 0.5 (mean cos pred -> gt + mean cos gt -> pred) of the nearest neighbours'
  normals (signed, Mesh R-CNN's ``NormalConsistency``) and with |cos| (``AbsNormalConsistency``,
  the variant the catalog's cuboid similarity uses);
- precision@t = % of pred points within t of the gt samples, recall@t the other way round,
  F1@t = 2PR / (P + R + eps), for t in 0.1 .. 0.5.

Sampling floor: two independent samplings of the same surface do not score perfectly (measured in
the tests and the README); differences below that floor are noise.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .. import tolerances as tol


def sample_surface(vertices: np.ndarray, faces: np.ndarray, count: int, rng: np.random.Generator,
                   degenerate: str = "raise") -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted uniform samples of a triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    points : (count, 3) float
    normals : (count, 3) float, unit face normals (right-hand rule on the face's vertex order)
    """
    tri = np.asarray(vertices, float)[np.asarray(faces)]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    total = area.sum()
    if not total > 0:
        if degenerate != "vertices":
            raise ValueError("mesh has no area to sample")
        # no surface (a predicted box with all corners in one point or on a line): the limit of
        # sampling a vanishing surface, its used vertices, without normals
        used = np.asarray(vertices, float)[np.unique(np.asarray(faces))]
        return used[rng.integers(0, len(used), count)], np.zeros((count, 3))
    face = rng.choice(len(tri), size=count, p=area / total)
    u, v = rng.random(count), rng.random(count)
    su = np.sqrt(u)
    w0, w1, w2 = 1 - su, su * (1 - v), su * v  # uniform barycentric (PyTorch3D's sampling)
    t = tri[face]
    points = w0[:, None] * t[:, 0] + w1[:, None] * t[:, 1] + w2[:, None] * t[:, 2]
    n = cross[face]
    lengths = np.linalg.norm(n, axis=1, keepdims=True)
    return points, n / np.where(lengths > 0, lengths, 1.0)


def sampling_metrics(pred_pts: np.ndarray, pred_nrm: np.ndarray, gt_pts: np.ndarray, gt_nrm: np.ndarray,
                     thresholds=tol.F1_THRESHOLDS) -> dict:
    """Metrics between two point samples with normals ((p, 3) and (g, 3) float each).

    Returns a dict: ``chamfer_l2``, ``normal_consistency``, ``abs_normal_consistency`` and, per
    threshold t, ``precision@t``, ``recall@t``, ``f1@t`` in percent.
    """
    d_pg, i_pg = cKDTree(gt_pts).query(pred_pts, k=1)
    if not np.any(pred_nrm):  # a surface-less prediction: few distinct points, and a k-d tree of
        # thousands of copies of one point is slow; its unique points give the same distances
        uniq, first = np.unique(pred_pts, axis=0, return_index=True)
        d_gp, i_u = cKDTree(uniq).query(gt_pts, k=1)
        i_gp = first[i_u]
    else:
        d_gp, i_gp = cKDTree(pred_pts).query(gt_pts, k=1)
    cos_pg = np.einsum("ij,ij->i", pred_nrm, gt_nrm[i_pg])
    cos_gp = np.einsum("ij,ij->i", gt_nrm, pred_nrm[i_gp])
    out = {
        "chamfer_l2": float(np.mean(d_pg ** 2) + np.mean(d_gp ** 2)),
        "normal_consistency": float(0.5 * (cos_pg.mean() + cos_gp.mean())),
        "abs_normal_consistency": float(0.5 * (np.abs(cos_pg).mean() + np.abs(cos_gp).mean())),
    }
    for t in thresholds:
        p = 100.0 * float(np.mean(d_pg < t))
        r = 100.0 * float(np.mean(d_gp < t))
        out[f"precision@{t:g}"] = p
        out[f"recall@{t:g}"] = r
        out[f"f1@{t:g}"] = 2.0 * p * r / (p + r + tol.F1_EPS)
    return out


def gt_scale(reference_length: float) -> float:
    """The gt-10 factor: ``GT_SCALE_LONGEST_EDGE / reference_length``."""
    if not reference_length > 0:
        raise ValueError("the ground truth's reference length must be positive")
    return tol.GT_SCALE_LONGEST_EDGE / float(reference_length)


def compare_meshes(pred_vertices: np.ndarray, pred_faces: np.ndarray, gt_vertices: np.ndarray, gt_faces: np.ndarray,
                   reference_length: float, samples: int = tol.MESH_SAMPLES, seed: int = 0,
                   thresholds=tol.F1_THRESHOLDS) -> dict:
    """Mesh R-CNN metrics of a predicted mesh against the ground truth, both in the same frame.

    Parameters
    ----------
    pred_vertices, gt_vertices : (n, 3) float, same frame and units
    pred_faces, gt_faces : (m, 3) int
    reference_length : the ground truth's longest box edge (same units): scaled to 10

    A predicted mesh without surface area (a degenerate predicted box) is sampled at its vertices
    with zero normals (normal consistency 0) instead of failing.
    """
    s = gt_scale(reference_length)
    rng = np.random.default_rng(seed)
    pp, pn = sample_surface(np.asarray(pred_vertices, float) * s, pred_faces, samples, rng, degenerate="vertices")
    gp, gn = sample_surface(np.asarray(gt_vertices, float) * s, gt_faces, samples, rng)
    return sampling_metrics(pp, pn, gp, gn, thresholds)
