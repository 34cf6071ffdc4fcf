"""The simulation mesh of a box: a watertight, uniformly tessellated template fitted to the model.

The damage stage simulates this template (fixed resolution, like the reference release's
2,168-vertex meshes) instead of the scanned mesh, and maps every template vertex back to the
original surface so that the original texture can follow the deformation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh


def box_template(extents, cells_longest: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Watertight box surface centred at the origin, ~square cells.

    Parameters
    ----------
    extents : (3,) float, edge lengths along x, y, z
    cells_longest : cells along the longest edge; the others get proportionally fewer (>= 1)

    Returns
    -------
    vertices : (n, 3) float, shared (no duplicates)
    faces : (m, 3) int, outward oriented
    """
    e = np.asarray(extents, float)
    cells = np.maximum(1, np.round(cells_longest * e / e.max()).astype(int))
    verts, faces = [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            b, c = (axis + 1) % 3, (axis + 2) % 3
            nb, nc = cells[b], cells[c]
            ub, uc = np.meshgrid(np.linspace(-0.5, 0.5, nb + 1), np.linspace(-0.5, 0.5, nc + 1), indexing="ij")
            p = np.zeros((ub.size, 3))
            p[:, axis] = 0.5 * sign
            p[:, b], p[:, c] = ub.ravel(), uc.ravel()
            base = sum(len(v) for v in verts)
            quads = []
            for i in range(nb):
                for j in range(nc):
                    a = base + i * (nc + 1) + j
                    quads += [(a, a + nc + 1, a + nc + 2), (a, a + nc + 2, a + 1)]
            f = np.asarray(quads)
            faces.append(f if sign > 0 else f[:, ::-1])
            verts.append(p * e)
    v = np.concatenate(verts)
    f = np.concatenate(faces)
    uniq, inverse = np.unique(np.round(v, 12), axis=0, return_inverse=True)
    return uniq, inverse.reshape(-1)[f]


@dataclass
class SurfaceMap:
    """Where each template vertex lands on the original surface."""

    face: np.ndarray         # (n,) int, original triangle index
    barycentric: np.ndarray  # (n, 3) float
    distance: np.ndarray     # (n,) float, template-to-surface gap (m)


def map_to_surface(template_vertices: np.ndarray, mesh: trimesh.Trimesh) -> SurfaceMap:
    """Closest point on ``mesh`` for every template vertex (same frame)."""
    points, distance, face = trimesh.proximity.closest_point(mesh, np.asarray(template_vertices, float))
    bary = trimesh.triangles.points_to_barycentric(mesh.triangles[face], points)
    return SurfaceMap(face=np.asarray(face), barycentric=np.asarray(bary), distance=np.asarray(distance))


def transfer_uvs(surface_map: SurfaceMap, uvs: np.ndarray, face_uvs: np.ndarray) -> np.ndarray:
    """(n, 2) UV of each template vertex, interpolated from the original's per-corner UVs."""
    corner_uv = np.asarray(uvs, float)[np.asarray(face_uvs)[surface_map.face]]  # (n, 3, 2)
    return np.einsum("nk,nkj->nj", surface_map.barycentric, corner_uv)


def laplacian_smooth(vertices: np.ndarray, faces: np.ndarray, iterations: int = 2, lam: float = 0.5,
                     taubin: bool = True) -> np.ndarray:
    """Uniform Laplacian smoothing, (n, 3) float. ``taubin`` adds the inflating mu-step after each
    lambda-step (mu = -(lam + 0.03)), so smoothing removes noise without shrinking the box."""
    v = np.asarray(vertices, float).copy()
    f = np.asarray(faces)
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    degree = np.bincount(edges.ravel(), minlength=len(v)).astype(float)
    steps = [lam, -(lam + 0.03)] if taubin else [lam]
    for _ in range(int(iterations)):
        for step in steps:
            acc = np.zeros_like(v)
            np.add.at(acc, edges[:, 0], v[edges[:, 1]])
            np.add.at(acc, edges[:, 1], v[edges[:, 0]])
            v += step * (acc / np.maximum(degree, 1)[:, None] - v)
    return v


FACE_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


def impact_side(original: np.ndarray, deformed: np.ndarray, top_fraction: float = 0.1) -> dict:
    """Where a box was hit: the mean position of its most displaced vertices, as a direction.

    ``original`` and ``deformed`` are (n, 3) in the same (box) frame after rigid alignment.
    Returns the unit direction from the centre, the nearest box face and residual statistics.
    """
    original, deformed = np.asarray(original, float), np.asarray(deformed, float)
    residual = np.linalg.norm(deformed - original, axis=1)
    k = max(1, int(round(top_fraction * len(residual))))
    top = np.argsort(-residual, kind="stable")[:k]
    centre = original.mean(axis=0)
    direction = (original[top] * residual[top, None]).sum(0) / residual[top].sum() - centre
    norm = np.linalg.norm(direction)
    direction = direction / norm if norm > 0 else np.array([0.0, 0.0, 1.0])
    half = np.ptp(original, axis=0) / 2
    scores = np.concatenate([direction / np.maximum(half, 1e-9), -direction / np.maximum(half, 1e-9)])
    index = int(np.argmax(scores))
    face = FACE_NAMES[(index % 3) * 2 + index // 3]
    return {"direction": direction.tolist(), "face": face, "max_residual_m": float(residual.max()),
            "mean_residual_m": float(residual.mean())}
