"""Rigid alignment: Kabsch on correspondences, and RANSAC around it for dented meshes.

Used to track the pose of a dropped box: the deformed mesh shares the template's vertices, so
correspondences are by index; the dented part is the outlier set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def kabsch(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) minimising sum w |R @ src_i + t - dst_i|^2, with det R = +1.

    Parameters
    ----------
    src, dst : (n, 3) float, n >= 3 corresponding points
    weights : (n,) float, optional
    """
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, float)
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    H = (src - cs).T @ ((dst - cd) * w[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cd - R @ cs


@dataclass
class RigidFit:
    R: np.ndarray          # (3, 3)
    t: np.ndarray          # (3,)
    inliers: np.ndarray    # (n,) bool
    residual: float        # RMS distance of the inliers after the final fit (same units as input)

    @property
    def inlier_ratio(self) -> float:
        return float(self.inliers.mean())


def ransac_rigid(src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int = 500,
                 seed: int = 0) -> RigidFit:
    """Robust rigid fit: Kabsch on random triples, best consensus, then Kabsch on all inliers.

    ``threshold`` is the inlier distance. Deterministic for a seed.
    """
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    n = len(src)
    rng = np.random.default_rng(seed)
    best = np.zeros(n, bool)
    for _ in range(iterations):
        idx = rng.choice(n, size=3, replace=False)
        a = src[idx]
        if np.linalg.norm(np.cross(a[1] - a[0], a[2] - a[0])) < 1e-12:
            continue  # collinear sample
        R, t = kabsch(a, dst[idx])
        inliers = np.linalg.norm(src @ R.T + t - dst, axis=1) < threshold
        if inliers.sum() > best.sum():
            best = inliers
    if best.sum() < 3:
        best = np.ones(n, bool)
    for _ in range(3):  # refine: refit on the consensus, re-select
        R, t = kabsch(src[best], dst[best])
        err = np.linalg.norm(src @ R.T + t - dst, axis=1)
        new = err < threshold
        if new.sum() < 3 or np.array_equal(new, best):
            break
        best = new
    residual = float(np.sqrt(np.mean(err[best] ** 2)))
    return RigidFit(R=R, t=t, inliers=best, residual=residual)


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle of a rotation matrix, degrees."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))
