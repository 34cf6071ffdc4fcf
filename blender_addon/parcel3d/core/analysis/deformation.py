"""Damage quantification: how far a damaged parcel is from its original cuboid (paper, Sec. 6).

Everything is in the box frame: the original cuboid is centred at the origin with edges ``extents``
along x, y, z, and the deformed mesh is expressed in that frame (the tracked pose of the intact box).

- per-point deformation: samples of the cuboid's surface, each with its distance to the deformed mesh
  (exact closest point on the triangles, :mod:`proximity`);
- deformed regions: DBSCAN over the deformed samples in the 4-D space (x, y, z, distance), each region
  with its sample count, area (samples x area per sample), depth (max and mean distance), centre,
  the faces it touches and whether it sits on a face, an edge or a corner;
- normalised voxel difference: (|union| - |intersection|) / |union| of the cuboid's and the mesh's
  voxelisations on one grid;
- the volume ratio of the deformed mesh to the cuboid.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from ..damage.drop import volume
from .. import tolerances as tol
from .proximity import closest_points
from .voxels import grid_around, normalised_difference, voxelize_box, voxelize_mesh

#: Faces of a box in its own frame, in this order everywhere (index = position).
FACE_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


@dataclass(frozen=True)
class DamageParams:
    samples: int = tol.CUBOID_SAMPLES
    deformed_min_rel: float = tol.DEFORMED_MIN_REL
    deformed_min_abs: float = tol.DEFORMED_MIN_ABS
    eps_spacings: float = tol.DBSCAN_EPS_SPACINGS
    min_samples: int = tol.DBSCAN_MIN_SAMPLES
    region_min_samples: int = tol.REGION_MIN_SAMPLES
    voxel_resolution: int = tol.VOXEL_RESOLUTION
    seed: int = 0


def cuboid_samples(extents, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted uniform samples on the surface of the origin-centred box.

    Returns
    -------
    points : (count, 3) float
    face : (count,) int, index into :data:`FACE_NAMES`
    """
    e = np.asarray(extents, float)
    areas = np.array([e[1] * e[2], e[1] * e[2], e[0] * e[2], e[0] * e[2], e[0] * e[1], e[0] * e[1]])
    face = rng.choice(6, size=count, p=areas / areas.sum())
    points = (rng.random((count, 3)) - 0.5) * e
    axis, sign = face // 2, np.where(face % 2 == 0, 1.0, -1.0)
    points[np.arange(count), axis] = sign * e[axis] / 2
    return points, face


def surface_depth(points: np.ndarray, extents) -> np.ndarray:
    """(n,) float signed distance of (n, 3) points to the box surface: > 0 inside (a dent), < 0 outside."""
    half = np.asarray(extents, float) / 2
    q = np.abs(np.asarray(points, float)) - half
    outside = np.linalg.norm(np.clip(q, 0, None), axis=1)
    inside = np.clip(-q.max(axis=1), 0, None)
    return np.where(outside > 0, -outside, inside)


def distance_to_mesh(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance of (n, 3) points to a triangle mesh: ((n,) float, (n, 3) closest points)."""
    dist, closest, _ = closest_points(points, vertices, faces)
    return dist, closest


def deformed_threshold(extents, params: DamageParams = DamageParams()) -> float:
    return max(params.deformed_min_abs, params.deformed_min_rel * float(np.max(extents)))


def find_regions(points: np.ndarray, distance: np.ndarray, face: np.ndarray, extents,
                 params: DamageParams = DamageParams()) -> tuple[np.ndarray, list[dict]]:
    """Deformed regions by DBSCAN in (x, y, z, distance).

    Parameters
    ----------
    points : (n, 3) float cuboid samples; distance : (n,) float; face : (n,) int

    Returns
    -------
    labels : (n,) int, region index, -1 undeformed, -2 deformed but in no region (noise)
    regions : one dict per region, deepest first
    """
    from sklearn.cluster import DBSCAN

    e = np.asarray(extents, float)
    area = 2 * (e[0] * e[1] + e[1] * e[2] + e[0] * e[2])
    per_sample = area / len(points)
    spacing = np.sqrt(per_sample)
    labels = np.full(len(points), -1, int)
    deformed = np.nonzero(distance > deformed_threshold(e, params))[0]
    if len(deformed) == 0:
        return labels, []
    features = np.column_stack([points[deformed], distance[deformed]])
    raw = DBSCAN(eps=params.eps_spacings * spacing, min_samples=params.min_samples).fit(features).labels_
    regions = []
    for lab in sorted(set(raw) - {-1}):
        idx = deformed[raw == lab]
        if len(idx) < params.region_min_samples:
            continue
        regions.append(_region(idx, points, distance, face, e, per_sample))
    regions.sort(key=lambda r: -r["depth_max_m"])
    labels[deformed] = -2
    for k, r in enumerate(regions):
        labels[r.pop("_idx")] = k
        r["id"] = k
    return labels, regions


def _region(idx, points, distance, face, extents, per_sample) -> dict:
    shares = np.bincount(face[idx], minlength=6) / len(idx)
    touched = [FACE_NAMES[f] for f in np.argsort(-shares) if shares[f] >= 0.1]
    location = {1: "face", 2: "edge"}.get(len(touched), "corner")
    deepest = idx[np.argmax(distance[idx])]
    return {
        "_idx": idx,
        "samples": int(len(idx)),
        "area_m2": float(len(idx) * per_sample),
        "depth_max_m": float(distance[idx].max()),
        "depth_mean_m": float(distance[idx].mean()),
        "centre_m": points[idx].mean(axis=0).tolist(),
        "deepest_point_m": points[deepest].tolist(),
        "faces": {FACE_NAMES[f]: round(float(shares[f]), 4) for f in np.argsort(-shares) if shares[f] > 0},
        "location": location,
    }


def voxel_difference(vertices: np.ndarray, faces: np.ndarray, extents, resolution: int) -> float:
    """Normalised voxel difference of the cuboid and the mesh on a grid of ``resolution`` cells
    along the cuboid's longest edge, covering both."""
    e = np.asarray(extents, float)
    v = np.asarray(vertices, float)
    lo, hi = np.minimum(-e / 2, v.min(axis=0)), np.maximum(e / 2, v.max(axis=0))
    grid = grid_around(lo, hi, float(e.max()) / resolution)
    return normalised_difference(voxelize_box(e, grid), voxelize_mesh(v, faces, grid))


@dataclass
class Quantified:
    """Per-sample arrays besides the JSON-ready ``record``.

    points : (n, 3) float cuboid samples; face : (n,) int; distance : (n,) float; labels : (n,) int
    """

    record: dict
    points: np.ndarray
    face: np.ndarray
    distance: np.ndarray
    labels: np.ndarray


def quantify(vertices: np.ndarray, faces: np.ndarray, extents, params: DamageParams = DamageParams()) -> Quantified:
    """Everything above for one damaged mesh ((n, 3) float vertices in the box frame, (m, 3) int faces)."""
    e = np.asarray(extents, float)
    v = np.asarray(vertices, float)
    rng = np.random.default_rng(params.seed)
    points, face = cuboid_samples(e, params.samples, rng)
    dist, closest = distance_to_mesh(points, v, faces)
    labels, regions = find_regions(points, dist, face, e, params)
    threshold = deformed_threshold(e, params)
    per_sample = 2 * (e[0] * e[1] + e[1] * e[2] + e[0] * e[2]) / len(points)
    inward = surface_depth(closest, e) >= 0
    record = {
        "extents_m": e.tolist(),
        "volume_ratio": float(volume(v, np.asarray(faces)) / np.prod(e)),
        "samples": int(len(points)),
        "threshold_m": threshold,
        "deformation_mean_m": float(dist.mean()),
        "deformation_p95_m": float(np.percentile(dist, 95)),
        "deformation_max_m": float(dist.max()),
        "deformed_fraction": float(np.mean(dist > threshold)),
        "deformed_area_m2": float(np.count_nonzero(dist > threshold) * per_sample),
        "inward_fraction_of_deformed": float(np.mean(inward[dist > threshold])) if (dist > threshold).any() else 0.0,
        "regions": regions,
        "noise_samples": int(np.count_nonzero(labels == -2)),
        "voxel_difference": voxel_difference(v, faces, e, params.voxel_resolution),
        "voxel_resolution": params.voxel_resolution,
        "params": asdict(params),
    }
    return Quantified(record=record, points=points, face=face, distance=dist, labels=labels)
