"""Decal placement in UV space: a rotated rectangle that stays inside one planar face's UV region.

Counts and probabilities follow the manifest (paper: 0-3 logos; one shipping label with p 0.6;
0-2 fragile labels with p 0.4); positions, rotations and scales are seeded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Placement:
    centre: tuple[float, float]   # UV
    size: tuple[float, float]     # UV width, height of the decal rectangle
    angle_deg: float

    def corners(self) -> np.ndarray:
        """(4, 2) UV corners."""
        c, s = np.cos(np.radians(self.angle_deg)), np.sin(np.radians(self.angle_deg))
        w, h = self.size[0] / 2, self.size[1] / 2
        local = np.array([[-w, -h], [w, -h], [w, h], [-w, h]])
        return local @ np.array([[c, s], [-s, c]]) + np.asarray(self.centre)


def _inside_convex(points: np.ndarray, polygon: np.ndarray) -> bool:
    """All ``points`` inside the convex ``polygon`` (either winding)."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    rel = points[:, None, :] - polygon[None, :, :]
    cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]
    return bool((cross >= 0).all() or (cross <= 0).all())


def place(rng: np.random.Generator, face_uv: np.ndarray, aspect: float, scale_range=(0.25, 0.6),
          max_angle_deg: float = 25.0, tries: int = 200, base_angle_deg: float = 0.0) -> Placement | None:
    """A seeded placement inside the convex UV polygon ``face_uv`` (k, 2); None if none fits.

    ``aspect`` is the decal's width / height; its width is a fraction (``scale_range``) of the
    face's shorter UV extent, and it is turned by ``base_angle_deg`` plus up to ``max_angle_deg``.
    """
    face_uv = np.asarray(face_uv, float)
    lo, hi = face_uv.min(0), face_uv.max(0)
    short = float(min(hi - lo))
    for _ in range(tries):
        width = rng.uniform(*scale_range) * short
        p = Placement(centre=tuple(rng.uniform(lo, hi)), size=(width, width / aspect),
                      angle_deg=float(base_angle_deg + rng.uniform(-max_angle_deg, max_angle_deg)))
        if _inside_convex(p.corners(), face_uv):
            return p
    return None


def decal_counts(rng: np.random.Generator, logos=(0, 3), shipping_p=0.6, fragile=(0, 2), fragile_p=0.4) -> dict:
    """How many decals of each kind one parcel gets (the paper's rules by default)."""
    return {"logo": int(rng.integers(logos[0], logos[1] + 1)),
            "shipping": int(rng.uniform() < shipping_p),
            "fragile": int(rng.integers(fragile[0], fragile[1] + 1)) if rng.uniform() < fragile_p else 0}


#: A torn label corner: the tear line's wobble (fraction of the torn size) and the band of white
#: paper fibres along it (same unit).
TEAR_WOBBLE = 0.15
TEAR_FIBRES = 0.08
CORNERS = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))


def torn_corner(fx: np.ndarray, fy: np.ndarray, torn: dict) -> tuple[np.ndarray, np.ndarray]:
    """Where a label's corner is torn off, at decal coordinates ``fx``, ``fy`` in [0, 1] (x along its
    width, y down its height).

    ``torn``: ``{"corner": 0-3, "fraction": size of the torn piece along each edge, "seed"}``.
    Returns ``(missing, fibres)``, (n,) bool each: the label is gone there (the board shows), or its
    torn edge shows white paper fibres.
    """
    cx, cy = CORNERS[int(torn["corner"])]
    dx, dy = np.abs(np.asarray(fx, float) - cx), np.abs(np.asarray(fy, float) - cy)
    rng = np.random.default_rng([int(torn["seed"]), 17])
    k, phase = rng.integers(5, 9), rng.uniform(0, 2 * np.pi)
    along = (dx - dy) * k * np.pi  # a wobbly tear line across the corner
    reach = float(torn["fraction"]) * (1.0 + TEAR_WOBBLE * np.sin(along + phase))
    line = dx + dy  # the tear runs across the corner, a straight cut would be dx + dy = reach
    missing = line < reach
    return missing, ~missing & (line < reach * (1.0 + TEAR_FIBRES))
