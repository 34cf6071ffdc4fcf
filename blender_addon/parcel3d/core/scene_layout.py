"""Distractors on the ground around the target: never interpenetrating, sometimes in front of it.

Every distractor rests on the ground with a footprint (a vertical cylinder around its box) that
overlaps no other footprint; one that cannot be placed after a bounded number of draws is left
out (recorded), never put down overlapping. In an occlusion scene (the preset's ``occlusion.share``)
the first distractor is set between the camera and the target so that the target's visible
fraction, measured by a z-buffer pre-check, lands in the preset's ``occlusion.visibility`` range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Gap kept between footprints (m).
FOOTPRINT_GAP_M = 0.01
#: Draws per distractor before it is left out.
PLACE_TRIES = 50
#: Positions tried for the occluder.
OCCLUDER_TRIES = 60


def _u(rng, lo_hi) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


@dataclass
class Layout:
    """Placed distractors: (asset, (4, 4) matrix) in placement order, and what happened."""

    placed: list = field(default_factory=list)
    occluder: int | None = None  # index into ``placed`` of the distractor set in front of the target
    target_visibility: float | None = None


def _free(p, r, footprints) -> bool:
    return all(np.linalg.norm(p - q) >= r + rq + FOOTPRINT_GAP_M for q, rq in footprints)


def place_around(rng, chosen, centre_xy, target_radius: float, gap_m, place, radius_of,
                 footprints: list) -> tuple[list, int]:
    """Distractors on a ring around the target, each footprint free; returns (placed, dropped)."""
    placed, dropped = [], 0
    for d in chosen:
        r = radius_of(d)
        for _ in range(PLACE_TRIES):  # rejection sampling on the ground plane
            gap = _u(rng, gap_m)
            angle = rng.uniform(0, 2 * np.pi)
            dist = target_radius + r + gap + rng.uniform(0, 2 * r)
            p = np.asarray(centre_xy) + dist * np.array([np.cos(angle), np.sin(angle)])
            if _free(p, r, footprints):
                footprints.append((p, r))
                placed.append((d, place(d, p, float(rng.uniform(0, 2 * np.pi)))))
                break
        else:
            dropped += 1  # left out: a distractor is never put down overlapping another
    return placed, dropped


def place_occluder(rng, d, centre_xy, target_radius: float, eye, visibility_range, place, radius_of,
                   visible, footprints: list):
    """``d`` on the ground between the camera and the target, its position chosen among random
    candidates so the pre-check visibility is closest to a value drawn from ``visibility_range``.
    Returns (matrix, visibility) or None when no candidate reaches the range."""
    r = radius_of(d)
    want = _u(rng, visibility_range)
    to_camera = np.asarray(eye, float)[:2] - np.asarray(centre_xy, float)
    reach = float(np.linalg.norm(to_camera))
    if reach <= target_radius + 2 * r:
        return None
    ahead = to_camera / reach
    side = np.array([-ahead[1], ahead[0]])
    best = None
    for _ in range(OCCLUDER_TRIES):
        along = target_radius + r + FOOTPRINT_GAP_M + rng.uniform(0.0, 0.6) * (reach - target_radius - 2 * r)
        across = rng.uniform(-1.0, 1.0) * (target_radius + r)
        p = np.asarray(centre_xy) + along * ahead + across * side
        if not _free(p, r, footprints):
            continue
        m = place(d, p, float(rng.uniform(0, 2 * np.pi)))
        v = visible([(d, m)])
        if visibility_range[0] <= v <= visibility_range[1] and (best is None or abs(v - want) < abs(best[2] - want)):
            best = (p, m, v)
    if best is None:
        return None
    footprints.append((best[0], r))
    return best[1], best[2]
