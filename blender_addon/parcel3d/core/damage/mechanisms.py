"""Damage mechanisms beyond the drop, pure part: what a crush under load and a local impact ask
for, sampled from a preset and a seed. The Blender part (:mod:`parcel3d.bl.damage`) simulates them
with the same cloth as the drop: the box rests on the ground, and an animated rigid collider (a
plate, a weight, a rod, a fork tine or another box's corner) presses into it.

Every length a mechanism asks for is relative to the box (a fraction of an edge), because the
simulation runs at the reference size (``damage.sim_size_m``) and is scaled back: the same preset
asks the same of a tea box and of a shoe box.

Faces are named in the box frame as the impact side is: ``+x``, ``-x``, ``+y``, ``-y``, ``+z``, ``-z``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .drop import drop_parameters

MECHANISMS = ("drop", "crush", "impact")
#: What a damaged model's ``damage_types`` may name: its mechanisms, ``puncture`` when an impact tore
#: through, and its surface marks (:mod:`.surface`).
DAMAGE_TYPES = MECHANISMS + ("puncture", "water", "scuff", "torn_label")
FACES = ("+x", "-x", "+y", "-y", "+z", "-z")
LOADS = ("plate", "weight")
TOOLS = ("rod", "tine", "corner")
#: A pressed box starts this high and settles onto the ground first (above the ground collider's
#: 2 cm collision shell, which would otherwise throw it up).
REST_DROP_M = 0.03
#: Frames a pressed box rests before the load or tool moves.
SETTLE_FRAMES = 8
#: A tool's size (a rod's radius) is at least this many template cells.
MIN_TOOL_CELLS = 1.0


def face_normal(face: str) -> np.ndarray:
    """The outward unit normal of ``face`` in the box frame."""
    n = np.zeros(3)
    n["xyz".index(face[1])] = 1.0 if face[0] == "+" else -1.0
    return n


def _u(rng, lo_hi) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def _pick_face(rng, choice: str, extents) -> str:
    """``any`` (one of six), ``largest`` (one of the two largest faces, as a box rests) or a face name."""
    if choice in FACES:
        return choice
    if choice == "largest":
        axis = int(np.argmin(extents))  # the largest faces are across the shortest edge
        return ("+" if rng.uniform() < 0.5 else "-") + "xyz"[axis]
    return FACES[int(rng.integers(6))]


def face_up_rotation(face: str, spin: float) -> np.ndarray:
    """(3, 3) box frame -> world, turning ``face`` to point up (+Z), then spun by ``spin`` radians."""
    align, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [face_normal(face)])
    return (Rotation.from_euler("z", spin) * align).as_matrix()


def face_point(face: str, u: float, v: float, extents) -> np.ndarray:
    """The point of ``face`` at (u, v), each in [-0.5, 0.5] along its two other axes (box frame, metres)."""
    e = np.asarray(extents, float)
    axis = "xyz".index(face[1])
    b, c = (axis + 1) % 3, (axis + 2) % 3
    p = face_normal(face) * e / 2
    p[b], p[c] = u * e[b], v * e[c]
    return p


def mechanism_parameters(preset: dict, seed: int, attempt: int, extents) -> dict:
    """What one try of ``preset``'s mechanism asks for (the drop's :func:`drop_parameters` for drops)."""
    mechanism = preset.get("mechanism", "drop")
    base = drop_parameters(preset, seed, attempt, extents)
    base["mechanism"] = mechanism
    if mechanism == "drop":
        return base
    rng = np.random.default_rng([int(seed), int(attempt), MECHANISMS.index(mechanism)])
    spin = float(rng.uniform(0, 2 * np.pi))
    if mechanism == "crush":
        c = preset["crush"]
        face = _pick_face(rng, c["face"], extents)
        footprint = 1.25 if c["load"] == "plate" else _u(rng, c["footprint"])
        room = max(0.0, (1.0 - footprint) / 2)  # a weight stays on the face
        u, v = (float(rng.uniform(-room, room)), float(rng.uniform(-room, room))) if room else (0.0, 0.0)
        extra = {"face": face, "load": c["load"], "footprint": round(footprint, 6),
                 "offset": [round(u, 6), round(v, 6)],
                 "compression": _u(rng, c["compression"]), "settle_frames": SETTLE_FRAMES,
                 "approach_frames": int(c["approach_frames"]), "frames": SETTLE_FRAMES + int(c["frames"]),
                 # a crushed frame may come from the approach: loading is slow, every step a state
                 "keep_from_frame": SETTLE_FRAMES + 1}
    else:
        i = preset["impact"]
        face = _pick_face(rng, i["face"], extents)
        reach = float(i["point_rel"])
        u, v = float(rng.uniform(-reach, reach)), float(rng.uniform(-reach, reach))
        # a tool narrower than the cloth's cells pokes between its vertices without denting it
        size = max(_u(rng, i["size_rel"]), MIN_TOOL_CELLS / int(preset["template"]["cells_longest"]))
        extra = {"face": face, "tool": i["tool"], "size_rel": round(size, 9), "depth_rel": _u(rng, i["depth_rel"]),
                 "cells_longest": int(preset["template"]["cells_longest"]),
                 "settle_frames": SETTLE_FRAMES, "approach_frames": int(i["approach_frames"]),
                 "offset": [round(u, 6), round(v, 6)],
                 "point_box_m": [round(x, 9) + 0.0 for x in face_point(face, u, v, extents)],
                 "frames": SETTLE_FRAMES + int(i["frames"]),
                 # a dent is kept from the frames the tool holds at its depth, never on its way
                 "keep_from_frame": SETTLE_FRAMES + int(i["approach_frames"]) + 1}
    rotation = face_up_rotation(face, spin)
    if mechanism == "impact" and float(i.get("puncture_p", 0.0)) > 0:  # drawn last: other draws stay as they were
        cells = int(preset["template"]["cells_longest"])
        extra["puncture"] = _puncture(rng, i, face, (u, v), rotation, extents, cells) \
            if rng.uniform() < float(i["puncture_p"]) else None
    base.update(extra, rotation=(np.round(rotation, 12) + 0.0).tolist(), height_m=REST_DROP_M, orientation=None)
    return base


#: A hole's radius is at least this many template cells.
MIN_HOLE_CELLS = 1.0
#: A tine tears a slot this many times longer than wide; a rod or a corner a round hole.
SLOT_ASPECT = {"rod": 1.0, "tine": 3.0, "corner": 1.0}
#: A hole's reach (outline, ragged edge and folded flaps) stays this far inside its face's edges,
#: as a fraction of the face's shorter edge.
FACE_MARGIN_REL = 0.05


def hole_reach(radius_rel: float, aspect: float = 1.0) -> float:
    """How far a hole of ``radius_rel`` (of the face's shorter edge) reaches from its centre, ragged
    edge and folded flaps included, in the same unit."""
    from .puncture import FLAP_REACH, RAGGED_AMPLITUDE

    return float(radius_rel) * aspect * (1.0 + RAGGED_AMPLITUDE) * FLAP_REACH


def _puncture(rng, section: dict, face: str, offset, rotation: np.ndarray, extents, cells_longest: int) -> dict:
    """A puncture's outline: radius (m), aspect, angle of its long axis in the face's plane (the
    tine's blade, which lies along world X) and the seed of its ragged edge. The radius is at least
    :data:`MIN_HOLE_CELLS` template cells (a hole needs board around it to tear), then clipped so the
    hole's reach stays on its face (``clipped`` says so)."""
    e = np.asarray(extents, float)
    axis = "xyz".index(face[1])
    b, c = (axis + 1) % 3, (axis + 2) % 3
    short = float(min(e[b], e[c]))
    aspect = SLOT_ASPECT[section["tool"]]
    radius_rel = max(_u(rng, section["puncture_radius_rel"]), MIN_HOLE_CELLS * float(e.max()) / cells_longest / short)
    blade = np.asarray(rotation).T @ np.array([1.0, 0.0, 0.0])  # world X in the box frame
    angle = float(np.arctan2(blade[c], blade[b])) if aspect > 1 else 0.0
    # room from the hole's centre to the nearest edge of the face, in units of the shorter edge
    room = min((0.5 - abs(offset[0])) * e[b], (0.5 - abs(offset[1])) * e[c]) / short - FACE_MARGIN_REL
    fit = room / hole_reach(1.0, aspect)
    return {"radius_m": round(min(radius_rel, fit) * short, 9), "aspect": aspect, "angle": round(angle, 9),
            "seed": int(rng.integers(2 ** 31)), "clipped": bool(fit < radius_rel)}


def pick_preset(weights: dict[str, float], fallback: str, seed: int, model: str, k: int) -> str:
    """The damage preset of damaged model ``k`` of ``model``: drawn by ``weights`` ({preset: weight},
    ``damage.mechanisms``) with a seed from (seed, model, k); ``fallback`` when there are none."""
    from ..io.hashing import stable_int

    names = [n for n in sorted(weights) if weights[n] > 0]
    if not names:
        return fallback
    u = (stable_int(f"{seed}:{model}:{k}:mechanism") % 1_000_000) / 1_000_000
    edges = np.cumsum([weights[n] for n in names])
    return names[min(int(np.searchsorted(edges, u * edges[-1], side="right")), len(names) - 1)]


def mechanism_window(preset: dict, settings) -> tuple[float, float]:
    """The volume window a kept frame must be in: a local impact's own (a dent loses a few percent,
    not 10-25%), else the recipe's ``damage.volume_min`` / ``volume_max``."""
    if preset.get("mechanism") == "impact":
        return (float(preset["impact"]["volume_min"]), float(preset["impact"]["volume_max"]))
    return settings.window

