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

from ..config.recipe import CuboidSettings

PICKED, REMOVED, DISTRACTOR = "picked", "removed", "distractor"

#: Relative volume margin within which the axis-aligned box is preferred to the hull-search OBB.
AABB_PREFERENCE = 0.01

#: Generic directions that decide each box axis's sign (the first one the axis is not nearly
#: perpendicular to; three independent ones, so one always decides). Generic, so no box a person
#: would author (axis-aligned, 45 degrees) is near a tie.
SIGN_REFERENCES = np.array([[0.5773, 0.4082, 0.7071], [-0.3162, 0.8944, 0.3162], [0.8165, -0.2673, -0.5121]])
SIGN_REFERENCES = SIGN_REFERENCES / np.linalg.norm(SIGN_REFERENCES, axis=1, keepdims=True)
SIGN_TIE = 1e-3

#: Decimals (m) at which two box edges count as equal when ordering the axes.
EXTENT_DIGITS = 7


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

    The axis order is canonical (longest first), each axis's sign too (``canonical_signs``) and
    the frame is kept right-handed, so the same mesh in any rigid pose gets the same box.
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
    axes = box_to_mesh[:3, :3]
    # Longest first; edges equal to rounding noise (a cube) are ordered by direction, not by noise.
    ties = np.abs(SIGN_REFERENCES[0] @ axes)
    order = np.lexsort((-ties, -np.round(np.asarray(extents, float), EXTENT_DIGITS)))
    rot = canonical_signs(axes[:, order])
    transform = np.eye(4)
    transform[:3, :3] = rot
    transform[:3, 3] = box_to_mesh[:3, 3]
    return Obb(transform=transform, extents=np.asarray(extents, float)[order])


def canonical_signs(rot: np.ndarray) -> np.ndarray:
    """The rotation ``rot`` (3, 3) float (box axes as columns) with x and y signed canonically and
    z = x cross y.

    A box's axes are defined only up to sign, and the hull search returns either sign by rounding
    noise that differs between processes; this makes the box a function of the mesh alone.
    """
    rot = np.array(rot, float)
    for axis in (0, 1):
        dots = SIGN_REFERENCES @ rot[:, axis]
        pick = dots[np.argmax(np.abs(dots) > SIGN_TIE)]
        if pick < 0:
            rot[:, axis] = -rot[:, axis]
    rot[:, 2] = np.cross(rot[:, 0], rot[:, 1])
    return rot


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


def score_cuboid(mesh: trimesh.Trimesh, params: CuboidSettings, seed: int = 0) -> CuboidScore:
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


def classify(chamfer: float, normal_consistency: float, params: CuboidSettings) -> str:
    """Paper thresholds: picked, removed (near-boxes, never distractors) or distractor."""
    if chamfer <= params.picked_chamfer_max and normal_consistency >= params.picked_nc_min:
        return PICKED
    if chamfer <= params.removed_chamfer_max and normal_consistency >= params.removed_nc_min:
        return REMOVED
    return DISTRACTOR


def bulge(vertices: np.ndarray, half_extents, slack_m: float = 0.0) -> float:
    """How far a mesh reaches out of its box centred at the origin, as ``1 + overshoot``; 1.0 means
    inside.

    Per axis the overshoot ``|v| - h - slack_m`` is measured against ``clip(mean(h), h, 2 h)``: a
    wall bowing out by 2 cm is the same damage on a flat box as on a cube (against a 3 cm
    half-thickness alone it read as 1.6x), but a thin axis's allowance is at most twice its own, so
    the mesh stays near its 3D box. For a cube this is ``max(|v| / h)``.

    Parameters
    ----------
    vertices : (n, 3) float, in the box's frame
    half_extents : (3,) float
    slack_m : float, metres of numerical slack before anything counts as outside
    """
    h = np.asarray(half_extents, float)
    scale = np.clip(h.mean(), h, 2 * h)
    over = (np.abs(np.asarray(vertices, float)) - h - slack_m) / scale
    return float(1.0 + max(0.0, over.max())) if len(over) else 1.0


def surface_distance(points: np.ndarray, half_extents) -> np.ndarray:
    """Distance of each point to the surface of the box ``[-h, h]`` centred at the origin.

    Parameters
    ----------
    points : (n, 3) float, in the box's frame
    half_extents : (3,) float

    Returns
    -------
    (n,) float, metres: to the nearest face from inside, to the nearest surface point from outside
    """
    q = np.abs(np.asarray(points, float)) - np.asarray(half_extents, float)  # > 0 past a face
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    return np.where((q > 0).any(axis=1), outside, -q.max(axis=1))
