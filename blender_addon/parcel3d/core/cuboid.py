"""Cuboid similarity: how box-like is a mesh? (Parcel3D paper, Sec. 3.1)

The template cuboid is the mesh's oriented bounding box (OBB). Both are scaled so that the
cuboid's longest edge is ``longest_edge`` (Mesh R-CNN's "gt-10"), ``samples`` points are drawn
on each surface, and two scores compare them:

- Chamfer-L2: mean squared nearest-neighbour distance, both ways, summed;
- normal consistency: mean absolute cosine between the normals of nearest neighbours, both
  ways, averaged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

PICKED, REMOVED, DISTRACTOR = "picked", "removed", "distractor"

#: Relative volume margin within which the axis-aligned box is preferred to the hull-search OBB.
AABB_PREFERENCE = 0.01


@dataclass(frozen=True)
class CuboidParams:
    """Scoring and class thresholds; the manifest's ``catalog.cuboid`` block."""

    samples: int = 10_000
    longest_edge: float = 10.0
    picked_chamfer_max: float = 0.1
    picked_nc_min: float = 0.9
    removed_chamfer_max: float = 0.5
    removed_nc_min: float = 0.8

    @classmethod
    def from_dict(cls, d: dict) -> "CuboidParams":
        return cls(**{k: type(getattr(cls, k))(v) for k, v in d.items()})


@dataclass
class Obb:
    """Oriented bounding box.

    Attributes
    ----------
    transform : (4, 4) float, box frame -> mesh frame (box centred at the origin)
    extents : (3,) float, edge lengths along the box frame's x, y, z, descending
    """

    transform: np.ndarray
    extents: np.ndarray

    def to_dict(self) -> dict:
        # "+ 0.0" turns -0.0 into 0.0 so equal boxes serialise to equal bytes
        return {"transform": (np.round(self.transform, 9) + 0.0).tolist(), "extents": (np.round(self.extents, 9) + 0.0).tolist()}


@dataclass
class CuboidScore:
    chamfer: float
    normal_consistency: float
    obb: Obb
    scale: float  # factor applied to reach ``longest_edge``


def fit_obb(mesh: trimesh.Trimesh) -> Obb:
    """Minimum-volume-style OBB (trimesh's hull-based search), axes sorted by extent.

    The axis order is canonical (longest first) and the frame is kept right-handed, so the
    same mesh in any rigid pose gets the same box.
    """
    to_origin, extents = trimesh.bounds.oriented_bounds(mesh)
    lo, hi = mesh.bounds
    if np.prod(hi - lo) <= np.prod(extents) * (1.0 + AABB_PREFERENCE):
        # The axis-aligned box is as tight: take it. For shapes with a free rotation (balls, upright
        # cylinders, tori) the hull search would otherwise pick among equal boxes by rounding noise,
        # which differs between processes (SIMD alignment) and broke worker-count independence.
        to_origin, extents = np.eye(4), hi - lo
        to_origin[:3, 3] = -(hi + lo) / 2
    box_to_mesh = np.linalg.inv(to_origin)
    order = np.argsort(-np.asarray(extents), kind="stable")
    rot = box_to_mesh[:3, :3][:, order]
    if np.linalg.det(rot) < 0:
        rot[:, 2] = -rot[:, 2]
    transform = np.eye(4)
    transform[:3, :3] = rot
    transform[:3, 3] = box_to_mesh[:3, 3]
    return Obb(transform=transform, extents=np.asarray(extents, float)[order])


def _nn_terms(a_pts, a_nrm, b_pts, b_nrm):
    dist, idx = cKDTree(b_pts).query(a_pts, k=1)
    cos = np.abs(np.einsum("ij,ij->i", a_nrm, b_nrm[idx]))
    return float(np.mean(dist ** 2)), float(np.mean(cos))


def surface_samples(mesh: trimesh.Trimesh, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted surface samples and their face normals: ((count, 3), (count, 3)) float."""
    points, face_index = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.asarray(points), mesh.face_normals[face_index]


def chamfer_and_normals(mesh_a: trimesh.Trimesh, mesh_b: trimesh.Trimesh, samples: int, seed: int) -> tuple[float, float]:
    """Symmetric Chamfer-L2 (summed) and normal consistency (averaged) between two surfaces."""
    pa, na = surface_samples(mesh_a, samples, seed)
    pb, nb = surface_samples(mesh_b, samples, seed + 1)
    ab_d, ab_c = _nn_terms(pa, na, pb, nb)
    ba_d, ba_c = _nn_terms(pb, nb, pa, na)
    return ab_d + ba_d, 0.5 * (ab_c + ba_c)


def score_cuboid(mesh: trimesh.Trimesh, params: CuboidParams = CuboidParams(), seed: int = 0) -> CuboidScore:
    """Compare ``mesh`` with its OBB after gt-10 scaling; deterministic for a given seed."""
    obb = fit_obb(mesh)
    scale = params.longest_edge / float(obb.extents.max())
    to_box = np.linalg.inv(obb.transform)
    canonical = trimesh.Trimesh(
        vertices=trimesh.transform_points(mesh.vertices, to_box) * scale, faces=mesh.faces, process=False, validate=False
    )
    box = trimesh.creation.box(extents=obb.extents * scale)
    chamfer, nc = chamfer_and_normals(canonical, box, params.samples, seed)
    return CuboidScore(chamfer=chamfer, normal_consistency=nc, obb=obb, scale=scale)


def classify(chamfer: float, normal_consistency: float, params: CuboidParams = CuboidParams()) -> str:
    """Paper thresholds: picked, removed (near-boxes, never distractors) or distractor."""
    if chamfer <= params.picked_chamfer_max and normal_consistency >= params.picked_nc_min:
        return PICKED
    if chamfer <= params.removed_chamfer_max and normal_consistency >= params.removed_nc_min:
        return REMOVED
    return DISTRACTOR
