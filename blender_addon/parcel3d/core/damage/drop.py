"""Damage stage, pure part: drop parameters from a preset and a seed, and everything after the
simulation (frame selection by volume, RANSAC pose tracking, impact side, smoothing, records).

The Blender part (:mod:`parcel3d.bl.damage`) only runs the drop and returns the frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError, Parcel3DError
from ..geometry.cuboid import bulge
from ..geometry.rigid import ransac_rigid, rotation_angle_deg
from .sim_mesh import impact_side, laplacian_smooth
from ..geometry.volume import manifold_volume, signed_volume

ORIENTATIONS = ("corner", "edge", "face", "any")
_FIRST = {"corner": np.array([1.0, 1.0, 1.0]), "edge": np.array([1.0, 1.0, 0.0]), "face": np.array([0.0, 0.0, 1.0])}


def _u(rng, lo_hi) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


class DamageError(Parcel3DError):
    """No simulated frame passed the volume window and the quality gates.

    Defined here (no bpy): a worker's failure unpickled in the farm's parent must not import Blender.
    """


#: Bump when a damaged model's files change for the same inputs.
DAMAGE_STAGE = 4


#: The preset sections a mechanism does not read: editing them leaves its damaged models as they are.
UNREAD_SECTIONS = {"drop": ("crush", "impact", "sequence"), "crush": ("impact", "sequence"),
                   "impact": ("crush", "sequence"),
                   "sequence": ("drop", "material", "crush", "impact", "tracking", "smoothing"),
                   "surface": ("drop", "material", "crush", "impact", "sequence", "tracking", "smoothing")}


def damage_key(item: dict, preset: dict, settings, seed: int) -> str:
    """What a damaged model depends on: its variant's content, the preset, the recipe's damage
    settings that shape a drop (window, gate, frame rate), the seed."""
    from ..io.hashing import content_key

    unread = UNREAD_SECTIONS.get(preset.get("mechanism", "drop"), ())
    body = {k: v for k, v in preset.items() if not k.startswith("_") and k not in unread}
    if preset.get("_hits"):  # a sequence: what its hits' presets say, not only their names
        body["hits"] = {n: {k: v for k, v in p.items() if not k.startswith("_")} for n, p in preset["_hits"].items()}
    return content_key({"stage": DAMAGE_STAGE, "model": item["model"], "k": item["k"], "seed": int(seed),
                        "variant": item["variant"]["file"], "variant_sha256": item["variant_sha256"],
                        "texture_sha256": item["texture_sha256"], "obb": item["obb"], "preset": body,
                        "window": [float(w) for w in settings.window], "max_bulge": settings.max_bulge,
                        "sim_fps": settings.sim_fps, "sim_size_m": settings.sim_size_m})


def damage_item(model: str, k: int, obb: dict, record: dict, folder, variant_index: int) -> dict:
    """The input of one damaged model: variant ``variant_index`` of a variants record (``variants.json``)
    in ``folder``, and the model's box ``obb`` (the catalog's)."""
    variant = next(v for v in record["variants"] if v["index"] == variant_index)
    texture = record.get("texture")
    return {"k": int(k), "model": model, "obb": obb, "variant": variant, "folder": str(folder), "texture": texture,
            "variant_sha256": record["outputs"][variant["file"]],
            "texture_sha256": record["outputs"].get(texture) if texture else None}


def check_preset(preset: dict, source=None) -> dict:
    """Every value within its limits (:data:`preset_limits.DAMAGE`, the panel's limits too)."""
    from ..config.preset_limits import check

    checked = check("damage", preset, source or preset.get("_name"))
    for section in ("crush", "impact"):
        if checked[section]["approach_frames"] >= checked[section]["frames"]:
            raise ConfigError(source or preset.get("_name"), f"'{section}.approach_frames' "
                                f"({checked[section]['approach_frames']}) must be below '{section}.frames' "
                                f"({checked[section]['frames']}): the kept frames come after the approach")
    from .mechanisms import FACE_MARGIN_REL, SLOT_ASPECT, hole_reach
    from .sequence import hit_presets

    where = source or preset.get("_name")
    if checked["mechanism"] == "sequence":
        checked["_hits"] = hit_presets(checked, source)
    i = checked["impact"]
    reach = hole_reach(i["puncture_radius_rel"][1], SLOT_ASPECT[i["tool"]])
    if i["puncture_p"] > 0 and i["point_rel"] + reach > 0.5 - FACE_MARGIN_REL:
        raise ConfigError(where, f"'impact.puncture_radius_rel' ({i['puncture_radius_rel'][1]}) with "
                                 f"'impact.point_rel' ({i['point_rel']}) and a {i['tool']}: the hole, its ragged edge and flaps "
                                 f"({reach:.2f} of the face) reach past its face")
    s = checked["surface"]
    marks = [k for k in ("water_p", "scuff_p", "torn_label_p") if s[k] > 0]
    if marks and checked["mechanism"] != "surface":
        # a mark is placed on the rest surface: on a dented board it would not lie where the damage mask looks
        raise ConfigError(where, f"'surface.{marks[0]}' is for the surface mechanism only (marks on a dented "
                                 f"board are not supported yet); set it in a preset with \"mechanism\": \"surface\"")
    return checked


def flat_stiffening(extents, exponent: float) -> float:
    """The bending-stiffness factor of a flat box: (longest edge / shortest edge) ** exponent.

    Why: a flat box's walls are short, so its slab bends and twists as a whole under the same
    per-edge bending stiffness that only dents a cube; its board must be stiffer for the drop to
    dent it rather than fold it (which bulged 1.5-3.6x out of its box on the thin axis).
    """
    e = np.asarray(extents, float)
    return float((e.max() / e.min()) ** float(exponent))


#: The template resolution the presets' bending stiffness is stated for (the shipped presets' cells).
REFERENCE_CELLS = 20


def resolution_factor(preset: dict) -> float:
    """cells_longest / :data:`REFERENCE_CELLS`: the bending stiffness per hinge that keeps a board as
    stiff at another resolution. A bent shell's energy over its hinges grows with the hinge spacing
    (n hinges of angle kappa * h: n * k * (kappa * h)^2 ~ k * h), so at 10 cells the same stiffness made
    the board twice as stiff and a small box would not dent in five tries."""
    return int(preset["template"]["cells_longest"]) / REFERENCE_CELLS


def drop_parameters(preset: dict, seed: int, attempt: int = 0, extents=None) -> dict:
    """The sampled drop: start rotation (box frame -> world), height, cloth parameters
    (bending stiffness times :func:`flat_stiffening` of ``extents`` when given)."""
    rng = np.random.default_rng([int(seed), int(attempt)])
    drop = preset["drop"]
    orientation = drop["orientation"]
    if orientation == "any":
        orientation = ORIENTATIONS[int(rng.integers(3))]
    first = _FIRST[orientation] * rng.choice([-1.0, 1.0], size=3)
    first = first / np.linalg.norm(first)
    # turn the chosen corner / edge / face normal to point down, then tilt and spin at random
    align, _ = Rotation.align_vectors([[0.0, 0.0, -1.0]], [first])
    tilt = Rotation.from_rotvec(np.radians(drop["tilt_jitter_deg"]) * rng.uniform(-1, 1, 3) / np.sqrt(3))
    spin = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi))
    rotation = (spin * tilt * align).as_matrix()
    m = preset["material"]
    return {
        "orientation": orientation,
        "rotation": (np.round(rotation, 12) + 0.0).tolist(),
        "height_m": _u(rng, drop["height_m"]),
        "frames": int(drop["frames"]),
        "mass": _u(rng, m["mass"]),
        "pressure_factor": _u(rng, m["pressure_factor"]),
        "bending_stiffness": _u(rng, m["bending_stiffness"]) * resolution_factor(preset) * (
            1.0 if extents is None else flat_stiffening(extents, m.get("flat_stiffening", 0.0))),
        "stiffness": _u(rng, m["stiffness"]),
        "quality": int(m["quality"]),
        "ground_friction": float(m["ground_friction"]),
        "attempt": int(attempt),
    }


def volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Watertight volume (manifold3d); the signed-volume formula if the shell self-intersects."""
    try:
        return manifold_volume(vertices, faces)
    except ValueError:
        return abs(signed_volume(vertices, faces))


@dataclass
class Selection:
    frame: int
    ratio: float
    ratios: list[float]
    #: every frame in the window, calmest first (``frame`` is the first)
    candidates: list[int]


def volume_ratios(frames: list[np.ndarray], faces: np.ndarray, rest_volume: float) -> list[float]:
    """Each frame's enclosed volume over the rest volume (the signed-volume formula: fast, per frame)."""
    return [abs(signed_volume(f, faces)) / rest_volume for f in frames]


def select_frame(frames: list[np.ndarray], faces: np.ndarray, rest_volume: float, lo: float, hi: float,
                 first: int = 1, ratios: list[float] | None = None) -> Selection | None:
    """Among frames from index ``first`` on with volume ratio in [lo, hi], the calmest one (least
    vertex motion): a settled dent rather than a mid-bounce shape. None when no frame is in the window.
    ``ratios``: the frames' :func:`volume_ratios`, when the caller has them already."""
    ratios = volume_ratios(frames, faces, rest_volume) if ratios is None else ratios
    window = [i for i in range(max(1, first), len(frames)) if lo <= ratios[i] <= hi]
    if not window:
        return None
    speed = {i: float(np.linalg.norm(frames[i] - frames[i - 1], axis=1).mean()) for i in window}
    order = sorted(window, key=lambda i: (speed[i], i))
    best = order[0]
    return Selection(frame=best, ratio=float(volume(frames[best], faces) / rest_volume), ratios=ratios,
                     candidates=order)


def crossed_between_frames(ratios: list[float], lo: float, hi: float) -> bool:
    """True when the volume ratio jumps over the whole window [lo, hi] between two frames: the
    dent happened faster than one frame, so a finer time step can find frames inside it."""
    return any(a > hi and b < lo for a, b in zip(ratios, ratios[1:]))


def sim_scale(extents, size_m: float) -> float:
    """The factor that makes the box's longest edge ``size_m`` for the simulation (1.0 when
    ``size_m`` is 0: simulate at the true size).

    Why: the cloth's per-vertex mass, stiffness and pressure are absolute numbers, so the same
    preset crushes a 7 cm tea box flat (pressure force ~ area falls with size², mass does not)
    and balloons a 70 cm one. A drop simulated at one reference size and scaled back gives every
    box the dent a reference box gets from the preset's heights, and the template's cells (a fixed
    count along the longest edge) keep the size the collision distance was tuned for.
    """
    return 1.0 if not size_m else float(size_m) / float(np.max(np.asarray(extents, float)))


def analyse(template: np.ndarray, faces: np.ndarray, deformed_world: np.ndarray, extents, tracking: dict,
            smoothing: dict, seed: int, anchor: np.ndarray | None = None) -> dict:
    """Pose tracking (template in box frame -> deformed in world), the deformed mesh back in the
    original box's frame, impact side, smoothing and volumes.

    ``anchor`` ((n,) bool), when given, limits the tracking to those template vertices: a box
    pressed on the ground is tracked by the face it rests on, since its top may move as a whole
    under a load (tracked on every vertex, a crushed box could read as crushed from below).
    """
    size = float(np.max(extents))
    src, dst = (template, deformed_world) if anchor is None else (template[anchor], deformed_world[anchor])
    fit = ransac_rigid(src, dst, threshold=tracking["inlier_threshold_rel"] * size,
                       iterations=int(tracking["iterations"]), seed=seed)
    in_box = (deformed_world - fit.t) @ fit.R  # R^T (p - t)
    side = impact_side(template, in_box)
    smooth = laplacian_smooth(in_box, faces, int(smoothing["iterations"]), float(smoothing["lam"]))
    rest = volume(template, faces)
    half = np.asarray(extents, float) / 2
    return {
        "max_bulge": round(bulge(smooth, half), 6),  # 1.0 = stays inside its original box
        "vertices": smooth,
        "pose": {"R": (np.round(fit.R, 9) + 0.0).tolist(), "t": (np.round(fit.t, 9) + 0.0).tolist(),
                 "rotation_deg": round(rotation_angle_deg(fit.R), 6)},
        "inlier_ratio": round(fit.inlier_ratio, 6),
        "residual_m": round(fit.residual, 9),
        "impact": {"direction": [round(x, 6) for x in side["direction"]], "face": side["face"],
                   "max_displacement_m": round(side["max_residual_m"], 6)},
        "volume_ratio_raw": round(volume(in_box, faces) / rest, 6),
        "volume_ratio": round(volume(smooth, faces) / rest, 6),
    }
