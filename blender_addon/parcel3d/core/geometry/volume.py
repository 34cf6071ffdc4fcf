"""Watertight volumes with manifold3d (robust), and the signed-volume formula as a cross-check."""

from __future__ import annotations

import manifold3d
import numpy as np


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Divergence-theorem volume of a closed, outward-oriented triangle mesh."""
    v = np.asarray(vertices, float)[np.asarray(faces)]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def manifold_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Volume via manifold3d; raises ValueError when the mesh is not a closed 2-manifold."""
    mesh = manifold3d.Mesh(vert_properties=np.asarray(vertices, np.float32),
                           tri_verts=np.asarray(faces, np.uint32))
    solid = manifold3d.Manifold(mesh)
    if solid.status() != manifold3d.Error.NoError:
        raise ValueError(f"not a closed manifold: {solid.status()}")
    return float(solid.volume())
