"""Distractors on the ground around the target: never interpenetrating, sometimes in front of it.

Every object rests on the ground; its footprint is the convex outline of its box seen from above,
and no two footprints come closer than a small gap (a separating-axis test), so nothing
interpenetrates. A distractor that cannot be placed after a bounded number of draws is left out
(recorded), never put down overlapping. In an occlusion scene (the preset's ``occlusion.share``)
the first distractor is set between the camera and the target so that the target's visible
fraction, measured by a z-buffer pre-check, lands in the preset's ``occlusion.visibility`` range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# How many draws and how large a gap are recipe keys (``scenes.place_tries``, ``scenes.occluder_tries``,
# ``scenes.footprint_gap_m``: :class:`~parcel3d.core.config.recipe.SceneSettings`), passed in as ``settings``.

#: How close to the drawn visibility an occluder's is close enough (stops the search early).
OCCLUDER_TOL = 0.02


def _u(rng, lo_hi) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


@dataclass
class Layout:
    """Placed distractors: (asset, (4, 4) matrix) in placement order, and what happened."""

    placed: list = field(default_factory=list)
    occluder: int | None = None  # index into ``placed`` of the distractor set in front of the target
    target_visibility: float | None = None


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    """z of the cross product of two 2D vectors (numpy 2 no longer takes 2D vectors in ``np.cross``)."""
    return float(a[0] * b[1] - a[1] * b[0])


def outline(corners_world: np.ndarray) -> np.ndarray:
    """(k, 2) convex outline (counter-clockwise) of (n, 3) box corners seen from above."""
    pts = np.unique(np.round(np.asarray(corners_world, float)[:, :2], 12), axis=0)
    if len(pts) < 3:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def half(points):
        out = []
        for p in points:
            while len(out) >= 2 and _cross2(out[-1] - out[-2], p - out[-2]) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def apart(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """Whether two convex outlines are at least ``gap`` apart along one of their edge normals
    (a separating axis; conservative: some placements that are far enough are refused)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        lengths = np.linalg.norm(normals, axis=1)
        for n in normals[lengths > 0] / lengths[lengths > 0, None]:
            pa, pb = a @ n, b @ n
            if pa.max() + gap <= pb.min() or pb.max() + gap <= pa.min():
                return True
    return False


def _free(poly, outlines, gap: float) -> bool:
    return all(apart(poly, other, gap) for other in outlines)


def place_around(rng, chosen, centre_xy, target_radius: float, gap_m, place, footprint, radius_of,
                 outlines: list, settings) -> tuple[list, int]:
    """Distractors on a ring around the target, each footprint free; returns (placed, dropped).

    ``settings``: the recipe's ``scenes`` (``place_tries``, ``footprint_gap_m``)."""
    placed, dropped = [], 0
    for d in chosen:
        r = radius_of(d)
        for _ in range(settings.place_tries):  # rejection sampling on the ground plane
            gap = _u(rng, gap_m)
            angle = rng.uniform(0, 2 * np.pi)
            dist = target_radius + r + gap + rng.uniform(0, 2 * r)
            p = np.asarray(centre_xy) + dist * np.array([np.cos(angle), np.sin(angle)])
            m = place(d, p, float(rng.uniform(0, 2 * np.pi)))
            poly = footprint(d, m)
            if _free(poly, outlines, settings.footprint_gap_m):
                outlines.append(poly)
                placed.append((d, m))
                break
        else:
            dropped += 1  # left out: a distractor is never put down overlapping another
    return placed, dropped


def place_occluder(rng, d, centre_xy, target_outline: np.ndarray, eye, visibility_range, place, footprint,
                   radius_of, visible, outlines: list, height: float, settings):
    """``d`` (``height`` tall) on the ground between the camera and the target, its position chosen
    among random candidates so the pre-check visibility is closest to a value drawn from
    ``visibility_range``. Returns (matrix, visibility) or None when no candidate reaches the range.

    A ground object hides the target only when it stands close in front of it: from a camera at
    elevation e, one of height h a distance x in front hides the target up to height h - x tan(e);
    candidates are drawn within that reach of the target's front. ``settings``: the recipe's ``scenes``
    (``occluder_tries``, ``footprint_gap_m``)."""
    gap_m = settings.footprint_gap_m
    r = radius_of(d)
    want = _u(rng, visibility_range)
    eye = np.asarray(eye, float)
    centre_xy = np.asarray(centre_xy, float)
    to_camera = eye[:2] - centre_xy
    reach = float(np.linalg.norm(to_camera))
    ahead = to_camera / max(reach, 1e-9)
    side = np.array([-ahead[1], ahead[0]])
    front = float(((target_outline - centre_xy) @ ahead).max())  # the target's near edge towards the camera
    width = float(np.abs((target_outline - centre_xy) @ side).max())
    tan_elevation = max(1e-3, eye[2] / max(reach, 1e-9))
    spread = max(0.02, height / tan_elevation)
    if reach <= front + 2 * r + gap_m:
        return None
    best = None
    for _ in range(settings.occluder_tries):
        along = front + 0.5 * r + gap_m + rng.uniform(0.0, 1.0) * min(spread, reach - front - 2 * r)
        # lateral offsets concentrate on the camera-target line: small occluders only reach the low
        # end of the visibility range there (uniform offsets gave a median of 0.94 on the sample pack)
        across = rng.uniform(-1.0, 1.0) * rng.uniform(0.0, 1.0) * (width + r)
        p = centre_xy + along * ahead + across * side
        m = place(d, p, float(rng.uniform(0, 2 * np.pi)))
        poly = footprint(d, m)
        if not _free(poly, outlines, gap_m):
            continue
        v = visible([(d, m)])
        if visibility_range[0] <= v <= visibility_range[1] and (best is None or abs(v - want) < abs(best[2] - want)):
            best = (poly, m, v)
            if abs(v - want) < OCCLUDER_TOL:
                break
    if best is None:
        return None
    outlines.append(best[0])
    return best[1], best[2]
