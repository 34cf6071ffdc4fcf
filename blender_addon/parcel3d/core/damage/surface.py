"""Surface damage with little or no change of shape: water stains, scuffs, torn labels (pure numpy).

A damaged model may carry surface marks, each on one face of its box (box frame, the damaged
model's OBB, as punctures are): a **water stain** is a darker blotch with a darker tide line at its
ragged edge, and the board under it is wavy (1 mm ripples) and swollen towards the box's edges
(1.5 mm), below the damage mask's 3 mm; a **scuff** is a pale, fibrous streak where the print is
rubbed off; a **torn label** mark tears a corner off each shipping and handling label a scene sticks
on the parcel (:func:`parcel3d.core.look.parcel.tear_labels`). The marks are painted into the
scene's texture, and the damage mask marks the pixels that show them; both read :func:`marks_at`
on the same box-frame points, so they agree.
"""

from __future__ import annotations

import numpy as np

from .mechanisms import FACES, face_normal

SURFACE_KINDS = ("water", "scuff", "torn_label")
#: A torn label's torn-off corner, as a fraction of the label's edges (drawn per label, per scene).
TORN_FRACTION = (0.15, 0.4)
#: A stain's outline harmonics, weighted 1/k, and their total amplitude: a blotch, not a circle or a flower.
STAIN_HARMONICS = (2, 3, 4, 5, 7, 9, 11)
STAIN_RAGGED = 0.3
#: The tide line: the outer part of the stain (in units of its radius) where the water dried darkest.
TIDE_BAND = 0.08
#: How much darker a stain makes the board (multiplied), and its tide line.
STAIN_DARKEN = (0.55, 0.75)
TIDE_DARKEN = 0.8
#: Wavy wet board: ripple amplitude (m), shortest wavelength (m); swollen edges: outward (m) at the box's edges.
RIPPLE_M = 0.001
RIPPLE_WAVELENGTH_M = 0.025
SWELL_M = 0.0015
SWELL_REACH_M = 0.02
#: A scuff: streak length and width as fractions of the face's shorter edge; how far it pales the board.
SCUFF_PALE_RGB = (0.86, 0.82, 0.75)  # the board's fibres under the rubbed-off print
SCUFF_STRENGTH = (0.35, 0.6)


def _axes(face: str) -> tuple[int, int, int]:
    axis = "xyz".index(face[1])
    return axis, (axis + 1) % 3, (axis + 2) % 3


def sample_marks(rng: np.random.Generator, section: dict, extents, force: bool = False) -> list[dict]:
    """The surface marks of one damaged model from a preset's ``surface`` section: a water stain with
    probability ``water_p``, ``scuffs`` scuffs with probability ``scuff_p``; ``force``: at least one
    mark (a ``surface`` preset's model is damaged by nothing else)."""
    e = np.asarray(extents, float)
    marks = []
    water = rng.uniform() < float(section["water_p"])
    scuff = rng.uniform() < float(section["scuff_p"])  # (torn labels are drawn last: these draws stay)
    if force and not (water or scuff):
        water = rng.uniform() < 0.5
        scuff = not water
    if water:
        face = FACES[int(rng.integers(6))]
        axis, b, c = _axes(face)
        short = float(min(e[b], e[c]))
        lo, hi = section["water_radius_rel"]
        radius = float(rng.uniform(lo, hi)) * short
        # the stain's centre anywhere on the face; it may run over the face's edge (clipped there)
        centre = [float(rng.uniform(-0.4, 0.4)) * e[b], float(rng.uniform(-0.4, 0.4)) * e[c]]
        marks.append({"kind": "water", "face": face, "centre_m": [round(x, 9) + 0.0 for x in centre],
                      "radius_m": round(radius, 9), "darken": round(float(rng.uniform(*STAIN_DARKEN)), 6),
                      "seed": int(rng.integers(2 ** 31))})
    if scuff:
        lo, hi = section["scuffs"]
        for _ in range(int(rng.integers(lo, hi + 1))):
            face = FACES[int(rng.integers(6))]
            axis, b, c = _axes(face)
            short = float(min(e[b], e[c]))
            # scuffs come from sliding against edges: near a face edge, along it (give or take 25 deg)
            along = int(rng.integers(2))
            centre = [float(rng.uniform(-0.45, 0.45)) * e[b], float(rng.uniform(-0.45, 0.45)) * e[c]]
            side = 1.0 if rng.uniform() < 0.5 else -1.0
            centre[1 - along] = side * float(rng.uniform(0.3, 0.45)) * (e[c] if along == 0 else e[b])
            angle = (0.0 if along == 0 else np.pi / 2) + float(rng.uniform(-0.45, 0.45))
            marks.append({"kind": "scuff", "face": face, "centre_m": [round(x, 9) + 0.0 for x in centre],
                          "length_m": round(float(rng.uniform(0.3, 0.8)) * short, 9),
                          "width_m": round(float(rng.uniform(0.03, 0.1)) * short, 9),
                          "angle_deg": round(float(np.degrees(angle)), 6),
                          "strength": round(float(rng.uniform(*SCUFF_STRENGTH)), 6),
                          "seed": int(rng.integers(2 ** 31))})
    if rng.uniform() < float(section["torn_label_p"]):
        # where a label sits is the scene's choice: the mark says its labels are torn, each scene tears them
        marks.append({"kind": "torn_label", "fraction": list(TORN_FRACTION), "seed": int(rng.integers(2 ** 31))})
    return marks


def _stain_t(plane: np.ndarray, mark: dict) -> np.ndarray:
    """(n,) 0 at a stain's centre, 1 on its ragged outline (in-face offsets ``plane``, metres)."""
    q = (plane - np.asarray(mark["centre_m"])) / mark["radius_m"]
    theta = np.arctan2(q[:, 1], q[:, 0])
    rng = np.random.default_rng([int(mark["seed"]), 3])
    phases = rng.uniform(0, 2 * np.pi, len(STAIN_HARMONICS))
    weights = rng.dirichlet(np.ones(len(STAIN_HARMONICS))) / np.asarray(STAIN_HARMONICS)
    weights /= weights.sum()
    edge = 1.0 + STAIN_RAGGED * sum(w * np.cos(k * theta + p) for k, w, p in zip(STAIN_HARMONICS, weights, phases))
    return np.linalg.norm(q, axis=1) / edge


def _scuff_strength(plane: np.ndarray, mark: dict) -> np.ndarray:
    """(n,) how much a scuff pales each point (0 outside): strongest along its middle, in fibres."""
    a = np.radians(mark["angle_deg"])
    d = plane - np.asarray(mark["centre_m"])
    along = d @ np.array([np.cos(a), np.sin(a)])
    across = d @ np.array([-np.sin(a), np.cos(a)])
    s = 1.0 - (2 * along / mark["length_m"]) ** 2 - (2 * across / mark["width_m"]) ** 2
    rng = np.random.default_rng([int(mark["seed"]), 5])
    freq, phase = rng.uniform(1500, 3000), rng.uniform(0, 2 * np.pi, 2)  # fibres 2-4 mm apart
    fibres = 0.6 + 0.4 * np.sin(across * freq + phase[0]) * np.sin(across * freq * 0.37 + along * 40 + phase[1])
    return np.where(s > 0, np.clip(s * 2, 0, 1) * fibres * mark["strength"], 0.0)


def marks_at(points: np.ndarray, face_index: np.ndarray, marks: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """What the marks do at box-frame surface points.

    Parameters
    ----------
    points : (n, 3) float, box frame (metres)
    face_index : (n,) int, the box face each point lies on (index into :data:`FACES`, -1 for none)
    marks : surface marks (:func:`sample_marks`)

    Returns
    -------
    darken : (n,) float, the factor the board's colour is multiplied by (1: untouched)
    pale : (n,) float, how far it is blended towards :data:`SCUFF_PALE_RGB` (0: untouched)
    """
    points = np.asarray(points, float)
    darken, pale = np.ones(len(points)), np.zeros(len(points))
    for mark in (m for m in marks if m["kind"] != "torn_label"):  # torn labels: the scene's decals
        sel = np.flatnonzero(np.asarray(face_index) == FACES.index(mark["face"]))
        if not len(sel):
            continue
        _, b, c = _axes(mark["face"])
        plane = points[sel][:, [b, c]]
        if mark["kind"] == "water":
            t = _stain_t(plane, mark)
            inside = t < 1.0
            factor = np.where(inside, mark["darken"], 1.0) * np.where(inside & (t > 1.0 - TIDE_BAND), TIDE_DARKEN, 1.0)
            darken[sel] *= factor
        else:
            pale[sel] = np.maximum(pale[sel], _scuff_strength(plane, mark))
    return darken, pale


def marked(points: np.ndarray, face_index: np.ndarray, marks: list[dict]) -> np.ndarray:
    """(n,) bool: the points a mark changes (the damage mask's surface damage)."""
    darken, pale = marks_at(points, face_index, marks)
    return (darken < 1.0) | (pale > 0.02)


def wet_board(rest: np.ndarray, vertices: np.ndarray, extents, marks: list[dict], cell: float) -> np.ndarray:
    """(n, 3) the damaged vertices with the water stains' board made wavy and swollen at the box's
    edges (all under :data:`RIPPLE_M` + :data:`SWELL_M`, so below the damage mask's 3 mm); the ripples
    are at least 3 template cells (``cell``, metres) long, so the mesh can show them."""
    out = np.asarray(vertices, float).copy()
    rest = np.asarray(rest, float)
    half = np.asarray(extents, float) / 2
    wavelength = max(RIPPLE_WAVELENGTH_M, 3.0 * float(cell))
    for mark in (m for m in marks if m["kind"] == "water"):
        axis, b, c = _axes(mark["face"])
        n = face_normal(mark["face"])
        on = np.isclose(rest[:, axis] * n[axis], half[axis])
        t = _stain_t(rest[on][:, [b, c]], mark)
        wet = np.clip((1.0 - t) / 0.2, 0.0, 1.0)  # fades in over the outer fifth of the stain
        plane = rest[on][:, [b, c]]
        ripple = RIPPLE_M * np.sin(2 * np.pi * plane[:, 0] / wavelength) * \
            np.sin(2 * np.pi * plane[:, 1] / (1.3 * wavelength))
        to_edge = np.min(np.stack([half[b] - np.abs(plane[:, 0]), half[c] - np.abs(plane[:, 1])]), axis=0)
        swell = SWELL_M * np.clip(1.0 - to_edge / SWELL_REACH_M, 0.0, 1.0)
        out[np.flatnonzero(on), axis] += n[axis] * wet * (ripple + swell)
    return out
