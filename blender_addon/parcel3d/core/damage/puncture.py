"""A puncture: where an impact tore through the board, a hole whose torn rim folds inwards.

Why a pocket and not a cut: the GT mesh must stay one closed surface, so that its volume, its
voxels and every metric on them stay defined. The hole is therefore modelled the way a torn box
looks from outside: the board inside the torn outline is pushed into the box as a deep, narrow
pocket (its walls nearly vertical, its bottom following the dent deeper down), and the ring just
outside the outline bends inwards like torn flaps. Seen from outside the pocket is the dark opening
of the hole (its inside is painted dark in the scene's texture); the surface
keeps its topology (the area around the hole is refined, red-green, so no vertex sits on another
triangle's edge), so it stays watertight and consistently oriented.

All positions are in the box frame (metres); the outline is an ellipse (a rod's round hole, a
tine's slot) with a seeded ragged edge.
"""

from __future__ import annotations

import numpy as np

from ..geometry.refine import refine
from .mechanisms import face_normal

#: Outline harmonics (3rd to 7th) and their total amplitude: a torn, petalled edge, not a drilled one.
RAGGED_HARMONICS = (3, 4, 5, 6, 7)
RAGGED_AMPLITUDE = 0.22
#: Inside the outline: the wall takes the outer part (1 - BOTTOM_FRACTION of the radius), the
#: bottom the rest; the wall widens to WALL_TAPER of the outline going down (an undercut: seen through
#: the opening, the pocket shows its dark inside rather than a lit wall).
BOTTOM_FRACTION = 0.45
WALL_TAPER = 1.3
#: The torn flaps: the ring out to FLAP_REACH outlines bends in by up to FLAP_DEPTH_REL radii.
FLAP_REACH = 1.35
FLAP_DEPTH_REL = 0.3
#: The pocket's depth: POCKET_DEPTH_REL radii, leaving at least KEEP_CLEAR_REL of the box's depth behind it.
POCKET_DEPTH_REL = 2.5
KEEP_CLEAR_REL = 0.35
#: Cells across the hole's radius after refinement (the outline's petals need a few cells each).
CELLS_PER_RADIUS = 8
MAX_REFINE_LEVELS = 4


def _face_axes(face: str) -> tuple[int, int, int]:
    axis = "xyz".index(face[1])
    return axis, (axis + 1) % 3, (axis + 2) % 3


class PunctureError(ValueError):
    """A hole the surface cannot show (no vertex inside its outline, or no room behind the face)."""


def ellipse_coordinates(points: np.ndarray, face: str, point, radius: float, aspect: float,
                        angle: float) -> np.ndarray:
    """(n, 2) in-face offsets from the hole's centre in the outline's own units (1 = the smooth ellipse)."""
    _, b, c = _face_axes(face)
    plane = np.asarray(points, float)[:, [b, c]] - np.asarray(point, float)[[b, c]]
    ca, sa = np.cos(angle), np.sin(angle)
    return (plane @ np.array([[ca, -sa], [sa, ca]])) / np.array([radius * aspect, radius])  # along / across


def outline_coordinates(rest: np.ndarray, face: str, point, radius: float, aspect: float, angle: float,
                        seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each rest vertex lies relative to the hole's ragged outline.

    Returns
    -------
    t : (n,) float, 1 on the outline, 0 at the centre (in the ellipse's metric, over the ragged radius)
    plane : (n, 2) float, the vertex's in-face offset from the hole's centre (metres)
    on_face : (n,) bool, the vertex lies on the punctured face (in its rest position)
    """
    axis, b, c = _face_axes(face)
    rest = np.asarray(rest, float)
    plane = rest[:, [b, c]] - np.asarray(point, float)[[b, c]]
    q = ellipse_coordinates(rest, face, point, radius, aspect, angle)
    theta = np.arctan2(q[:, 1], q[:, 0])
    rng = np.random.default_rng([int(seed), 7])
    phases = rng.uniform(0, 2 * np.pi, len(RAGGED_HARMONICS))
    weights = rng.dirichlet(np.ones(len(RAGGED_HARMONICS)))
    edge = 1.0 + RAGGED_AMPLITUDE * sum(w * np.cos(k * theta + p) for k, w, p in zip(RAGGED_HARMONICS, weights, phases))
    extent = np.abs(rest[:, axis]).max()
    on_face = np.isclose(rest[:, axis] * face_normal(face)[axis], extent, atol=1e-9 * max(extent, 1.0))
    return np.linalg.norm(q, axis=1) / edge, plane, on_face


def puncture(rest: np.ndarray, vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray | None, *, face: str,
             point, radius: float, aspect: float = 1.0, angle: float = 0.0, seed: int = 0) -> dict:
    """Tear a hole into ``face`` of a damaged box at ``point``.

    Parameters
    ----------
    rest : (n, 3) float, the template's rest vertices (the undamaged box surface, box frame)
    vertices : (n, 3) float, the damaged vertices (box frame), same topology
    faces : (m, 3) int, outward oriented, closed
    uvs : (n, 2) float or None, per-vertex UVs, refined along
    face : the punctured face (``+x`` ...); point : (3,) the hole's centre on that face (rest)
    radius : the hole's radius across (m); aspect : its length / width; angle : its long axis in the
        face's plane (radians, from the face's first in-plane axis)

    Returns
    -------
    dict with ``rest``, ``vertices``, ``faces``, ``uvs`` (the refined, punctured mesh) and ``record``
    (what ``damage.json`` keeps of the puncture)
    """
    rest, vertices = np.asarray(rest, float), np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    attrs = [rest, vertices] + ([np.asarray(uvs, float)] if uvs is not None else [])
    cell = float(np.median(np.linalg.norm(rest[faces[:, 0]] - rest[faces[:, 1]], axis=1)))
    levels = int(np.clip(np.ceil(np.log2(max(cell * CELLS_PER_RADIUS / radius, 1.0))), 0, MAX_REFINE_LEVELS))
    reach = FLAP_REACH * (1.0 + RAGGED_AMPLITUDE)  # the flaps' outer edge at its farthest, outline units
    for _ in range(levels):
        _, _, on_face = outline_coordinates(attrs[0], face, point, radius, aspect, angle, seed)
        # every triangle of the face that reaches the hole: its centroid within reach, give or take its own
        # size (a hole smaller than a cell lies inside a triangle, away from all three corners)
        q = ellipse_coordinates(attrs[0], face, point, radius, aspect, angle)[faces]  # (m, 3, 2)
        centroid = q.mean(axis=1)
        size = np.linalg.norm(q - centroid[:, None], axis=2).max(axis=1)
        near = on_face[faces].all(axis=1) & (np.linalg.norm(centroid, axis=1) - size < reach + 0.25)
        faces, *attrs = refine(faces, near, *attrs)
    rest, vertices = attrs[0], attrs[1].copy()
    t, plane, on_face = outline_coordinates(rest, face, point, radius, aspect, angle, seed)
    axis, b, c = _face_axes(face)
    sign = face_normal(face)[axis]
    height = vertices[:, axis] * sign  # how far out along the face's normal
    inside = on_face & (t < 1.0)
    flap = on_face & (t >= 1.0) & (t < FLAP_REACH)
    flap_depth = FLAP_DEPTH_REL * radius
    box_depth = 2.0 * np.abs(rest[:, axis]).max()
    if not inside.any():
        raise PunctureError(f"no vertex of the surface lies inside a hole of radius {radius * 1000:.1f} mm")
    room = float(height[inside].min() + box_depth * (0.5 - KEEP_CLEAR_REL))  # down to KEEP_CLEAR_REL of the box
    depth = float(min(POCKET_DEPTH_REL * radius, room))
    if depth < 1.5 * flap_depth:  # the wall would not reach below the flaps (or the pocket would bulge out)
        raise PunctureError(f"no room behind the face for a pocket ({room * 1000:.1f} mm)")
    # the flaps bend in, smoothly to nothing at FLAP_REACH
    s = (FLAP_REACH - t[flap]) / (FLAP_REACH - 1.0)
    vertices[flap, axis] -= sign * flap_depth * s ** 2
    # inside: the wall from the flaps' depth down to the pocket's, widening; then the bottom, which keeps
    # the dent's heights ``depth`` lower
    ti = t[inside]
    wall = ti >= BOTTOM_FRACTION
    down = np.where(wall, flap_depth + (depth - flap_depth) * (1.0 - ti) / (1.0 - BOTTOM_FRACTION), depth)
    shrink = np.where(wall, (1.0 - (1.0 - WALL_TAPER) * (1.0 - ti) / (1.0 - BOTTOM_FRACTION)) / np.maximum(ti, 1e-12),
                      WALL_TAPER / BOTTOM_FRACTION)
    # the rest offset from the centre, scaled onto the pocket; the damaged board's own drift is kept as it
    # is (scaling the damaged offset would shear the pocket by its drift)
    offset = rest[inside][:, [b, c]] - np.asarray(point, float)[[b, c]]
    vertices[np.flatnonzero(inside)[:, None], [b, c]] = vertices[inside][:, [b, c]] + offset * (shrink[:, None] - 1.0)
    vertices[inside, axis] = sign * (height[inside] - down)
    record = {"face": face, "point_box_m": [round(float(x), 9) + 0.0 for x in point],
              "radius_m": round(float(radius), 9), "aspect": round(float(aspect), 6),
              "angle_deg": round(float(np.degrees(angle)), 6), "seed": int(seed), "depth_m": round(depth, 9),
              "refine_levels": levels}
    return {"rest": rest, "vertices": vertices, "faces": faces, "uvs": attrs[2] if uvs is not None else None,
            "record": record}
