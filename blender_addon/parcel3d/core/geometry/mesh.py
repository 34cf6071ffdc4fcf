"""Mesh sanity checks: turn raw arrays into a trimesh that is safe to measure."""

from __future__ import annotations

import os

import numpy as np
import trimesh

from .. import tolerances as tol
from ..errors import MeshError


def checked_trimesh(vertices: np.ndarray, faces: np.ndarray, path: os.PathLike | str | None = None) -> trimesh.Trimesh:
    """Validate and build a :class:`trimesh.Trimesh` without trimesh's silent repairs.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int, 0-based

    Raises
    ------
    MeshError
        No faces, non-finite coordinates, indices out of range, zero area or a flat mesh.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise MeshError(path, "mesh has no vertices")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise MeshError(path, "mesh has no faces")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise MeshError(path, f"{int(bad.sum())} of {len(vertices)} vertices are NaN or infinite (first: vertex {int(np.argmax(bad)) + 1})")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(path, "face indices out of range")
    far = np.abs(vertices).max()
    if far > tol.MAX_COORDINATE_M:  # GSO meshes are in metres, centred near the origin
        raise MeshError(path, f"coordinates reach {far:.3g}, beyond +-{tol.MAX_COORDINATE_M:g} m (not a product scan)")
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)
    areas = mesh.area_faces
    total = float(areas.sum())
    if total < tol.MIN_MESH_AREA:
        raise MeshError(path, f"zero-area mesh (total surface {total:.3g} m^2 over {len(faces)} faces)")
    keep = areas > tol.MIN_FACE_AREA
    if not keep.all():
        mesh = trimesh.Trimesh(vertices=vertices, faces=faces[keep], process=False, validate=False)
    extents = mesh.bounds[1] - mesh.bounds[0]
    if extents.min() < tol.MIN_EXTENT:
        raise MeshError(path, f"mesh is flat (extents {np.round(extents, 6).tolist()} m); no solid to score")
    return mesh
