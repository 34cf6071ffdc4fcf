"""One damage pipeline for the farm and the GUI: drops with derived-seed retries and quality gates,
frame selection, RANSAC tracking, smoothing, UV transfer, and the damaged model's files.

``python -m farm damage`` and the Damage panel both run :func:`damage_steps` on the same item
(a scaled variant's file, its box and an index), so for the same model, preset, recipe and seed
they write the same bytes. The steps are a generator that yields its progress after every
simulated frame: the farm drives it to the end, the GUI pumps it from a modal operator and can
stop it. The simulator is passed in (``simulate``: :func:`parcel3d.bl.damage.drop_frames`, which
runs Blender), so this loop is pure and testable with any frame source.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import layout
from ..assets.records import current_record, write_record
from ..config.recipe import DamageSettings
from ..geometry.cuboid import bulge
from ..geometry.mesh import checked_trimesh
from ..io.atomic import link_or_copy, write_json_atomic, write_text_atomic
from ..io.hashing import stable_int
from ..io.objio import read_obj, write_obj
from ..io.rounding import MEASURE, rounded
from .drop import (DamageError, analyse, crossed_between_frames, damage_key, select_frame, sim_scale, volume,
                   volume_ratios)
from .mechanisms import DAMAGE_TYPES, face_normal, hole_reach, mechanism_parameters, mechanism_window
from .puncture import PunctureError, puncture
from .sequence import draw_hits, hit_seed
from .surface import sample_marks, wet_board
from .sim_mesh import box_template, impact_side, map_to_surface, transfer_uvs


def item_folder(out, item: dict) -> Path:
    return Path(out) / item["model"] / f"{item['k']:04d}"


def damage_steps(item: dict, *, out, preset: dict, settings: DamageSettings, seed: int, simulate,
                 render_preview=None):
    """Simulate, select, track, smooth and write one damaged model into ``out/<model>/<kkkk>/``.

    ``settings`` is the recipe's ``damage`` section (volume window, retries, gates, frame rate);
    ``simulate(template, faces, params, rest_volume, fps)`` yields each simulated frame's vertices;
    ``render_preview(vertices, faces, path)``, when given, also writes ``preview.png``.
    A generator: yields ``(attempt, frame, frames)`` after each simulated frame, and returns
    (``StopIteration.value``) the record written to ``damage.json``, or the existing one with
    ``"skipped": True`` when that folder is already done for this key.
    """
    window, preview = mechanism_window(preset, settings), render_preview is not None
    mechanism = preset.get("mechanism", "drop")
    folder = item_folder(out, item)
    key = damage_key(item, preset, settings, seed)
    record_path = folder / layout.DAMAGE_RECORD
    old = current_record(record_path, key)
    if old is not None and (not preview or (folder / "preview.png").is_file()):
        return {**old, "skipped": True}
    extents = np.asarray(item["variant"]["extents_m"], float)
    obb = np.asarray(item["obb"]["transform"], float)
    template, faces = box_template(extents, int(preset["template"]["cells_longest"]))
    rest = volume(template, faces)
    scale = sim_scale(extents, settings.sim_size_m)
    item_seed = stable_int(f"{seed}:{item['model']}:{item['k']}")
    sequence = mechanism == "sequence"
    names = draw_hits(preset, item_seed) if sequence else [] if mechanism == "surface" else [preset["_name"]]
    variant_path = Path(item["folder"]) / item["variant"]["file"]
    start, hits, attempts = template, [], []
    marks = _surface_marks(preset, item_seed, extents)
    result = _unsimulated(template, faces, extents, marks) if mechanism == "surface" else None
    for h, name in enumerate(names):
        hit = preset["_hits"][name] if sequence else preset
        hit_window = mechanism_window(hit, settings)
        result, chosen, params, tries = yield from _one_hit(simulate, template, faces, start, hit, settings, hit_window,
                                                            hit_seed(item_seed, h), scale, extents, len(attempts))
        attempts += [{**t, "hit": h} for t in tries] if sequence else tries
        if result is None:
            reasons = "; ".join(a["rejected"] + (f" (min {a['min_ratio']:g}, final {a['final_ratio']:g})"
                                                 if "min_ratio" in a else "") for a in tries)
            what = f"hit {h + 1} of {len(names)} ({name}): " if sequence else ""
            raise DamageError(variant_path, f"{what}no usable {hit.get('mechanism', 'drop')} after {len(tries)} tries "
                                            f"({reasons}); volume window [{hit_window[0]}, {hit_window[1]}]")
        hits.append({"preset": name, "mechanism": hit.get("mechanism", "drop"), "params": params,
                     "frame": chosen["frame"] + 1, "window": list(hit_window),
                     # what this hit took from the volume it started with; volume_ratio: all hits so far
                     "volume_ratio_hit": rounded(chosen["ratio"], MEASURE), "volume_ratio": result["volume_ratio"],
                     "impact": _hit_side(start, result["vertices"]), "tries": len(tries)})
        start = result["vertices"]
    cells = {"vertices": len(template), "faces": len(faces)}
    holes = []
    for h in hits:
        if not h["params"].get("puncture"):
            continue
        if any(_overlap(h["params"], hole) for hole in holes):
            # a hole over an earlier one would push that pocket out again: the first tear stays
            h["puncture"] = "skipped: it overlaps an earlier hole"
            continue
        try:
            template, faces, result, hole = _tear(template, faces, rest, result, h["params"])
        except PunctureError as exc:
            raise DamageError(variant_path, f"{h['preset']}: cannot tear the hole: {exc}") from None
        h["puncture"] = f"torn (punctures[{len(holes)}])"
        holes.append(hole)
    variant_obj = read_obj(variant_path)
    if marks and variant_obj.face_uvs is None:
        raise DamageError(variant_path, "has no UVs to paint surface marks on (a surface preset needs a textured model)")
    if any(m["kind"] == "water" for m in marks):
        cell = float(extents.max()) / int(preset["template"]["cells_longest"])
        wet = wet_board(template, result["vertices"], extents, marks, cell)
        result = {**result, "vertices": wet, "volume_ratio": rounded(volume(wet, faces) / rest, MEASURE),
                  "max_bulge": round(bulge(wet, extents / 2), 6)}
    # back to the variant's file frame, where its OBB is the original cuboid
    verts_file = result["vertices"] @ obb[:3, :3].T + obb[:3, 3]
    uv = None
    if variant_obj.face_uvs is not None:
        mesh = checked_trimesh(variant_obj.vertices, variant_obj.faces, variant_path)
        uv = transfer_uvs(map_to_surface(template @ obb[:3, :3].T + obb[:3, 3], mesh), variant_obj.uvs,
                          variant_obj.face_uvs)
    folder.mkdir(parents=True, exist_ok=True)
    texture = item.get("texture")
    if texture:
        link_or_copy(Path(item["folder"]) / texture, folder / texture)
    write_text_atomic(folder / "model.mtl", "newmtl material_0\nKd 1.000000 1.000000 1.000000\n" +
                      (f"map_Kd {texture}\n" if texture else ""))
    write_obj(folder / "model.obj", verts_file, faces, uvs=uv, face_uvs=faces if uv is not None else None,
              mtllib="model.mtl", material="material_0",
              header="Parcel3D damaged parcel in the variant's frame; its original cuboid is the variant's box")
    if preview:
        render_preview(result["vertices"], faces, str(folder / "preview.png"))
    last = hits[-1] if hits else {"frame": 0, "volume_ratio_hit": 1.0, "params": {"mechanism": mechanism}}
    types = sorted({h["mechanism"] for h in hits} | ({"puncture"} if holes else set()) |
                   {m["kind"] for m in marks}, key=DAMAGE_TYPES.index)
    record = {"key": key, "model": item["model"], "variant": item["variant"]["index"], "k": item["k"], "seed": seed,
              "preset": preset["_name"], "mechanism": mechanism, "damage_types": types,
              "window": list(window) if hits and not sequence else None, "variant_file": item["variant"]["file"],
              # the Blender frame number (frame 1 is the first simulated frame; 0: nothing simulated);
              # of the last hit in a sequence
              "frame": last["frame"], "volume_ratio_frame": last["volume_ratio_hit"],
              "volume_ratio": result["volume_ratio"], "pose": result["pose"], "inlier_ratio": result["inlier_ratio"],
              "residual_m": result["residual_m"], "impact": result["impact"], "max_bulge": result["max_bulge"],
              "params": {"mechanism": "sequence", "hits": names} if sequence else last["params"],
              "attempts": attempts, "extents_m": extents.tolist(), "obb": item["obb"],
              # the drop ran with the longest edge at sim_size_m (scale), at fps frames per second
              "sim": {"scale": rounded(scale, MEASURE),
                      "fps": settings.sim_fps * (attempts[-1]["time_refine"] if attempts else 1)},
              # the simulated template, and the written mesh (refined around holes)
              "template": cells, "mesh": {"vertices": len(template), "faces": len(faces)},
              "punctures": holes, "hits": hits if sequence else None, "surface": marks}
    outputs = ["model.obj", "model.mtl"] + ([texture] if texture else [])
    return write_record(record_path, record, outputs)


def _surface_marks(preset: dict, item_seed: int, extents) -> list[dict]:
    """The model's water stains and scuffs (:func:`.surface.sample_marks`): at least one for a
    ``surface`` preset, by the ``surface`` section's odds for the others (none by default)."""
    section = preset["surface"]
    force = preset.get("mechanism") == "surface"
    if not force and section["water_p"] <= 0 and section["scuff_p"] <= 0 and section["torn_label_p"] <= 0:
        return []
    return sample_marks(np.random.default_rng([int(item_seed), 13]), section, extents, force=force)


def _unsimulated(template, faces, extents, marks) -> dict:
    """A ``surface`` preset's result: the intact box in its own pose (nothing is simulated), its
    impact side the face of its first mark (where a scene's camera is turned to)."""
    n = face_normal(marks[0]["face"])
    return {"vertices": np.asarray(template, float), "volume_ratio": 1.0,
            "pose": {"R": np.eye(3).tolist(), "t": [0.0, 0.0, 0.0], "rotation_deg": 0.0},
            "inlier_ratio": 1.0, "residual_m": 0.0, "max_bulge": round(bulge(template, np.asarray(extents) / 2), 6),
            "impact": {"direction": n.tolist(), "face": marks[0]["face"], "max_displacement_m": 0.0}}


def _hit_side(before: np.ndarray, after: np.ndarray) -> dict:
    """Where one hit moved the board most (box frame): its impact side, as ``analyse`` records it."""
    side = impact_side(before, after)
    return {"direction": [round(x, 6) for x in side["direction"]], "face": side["face"],
            "max_displacement_m": round(side["max_residual_m"], 6)}


def _one_hit(simulate, template, faces, start, preset, settings, window, item_seed, scale, extents, first_attempt):
    """One drop, crush or impact of ``start`` (the template, or the shape an earlier hit left), with
    derived-seed retries and the gates. A generator yielding progress; returns ``(result, chosen,
    params, tries)``, result and chosen None when no try passed."""
    start_volume = volume(start, faces)  # the window applies to what this hit takes from it
    tries, result, params, chosen = [], None, None, None
    for attempt in range(settings.max_retries + 1):
        params = mechanism_parameters(preset, item_seed, attempt, extents)
        frames, ratios, selection, refine = yield from _simulate_attempt(
            simulate, start, faces, start_volume, params, scale, settings, window, first_attempt + attempt)
        if selection is None:
            tries.append({"attempt": attempt, "rejected": "no frame in the volume window",
                          "min_ratio": round(min(ratios), 4), "final_ratio": round(ratios[-1], 4),
                          "time_refine": refine})
            continue
        result, chosen, reason = _first_frame_passing_gates(template, faces, start_volume, frames, selection, extents,
                                                            preset, settings, item_seed, params)
        if result is not None and params.get("puncture"):
            try:  # the hole is torn after the last hit; a dent with no room behind it for one is no use
                _tear(template, faces, volume(template, faces), result, params)
            except PunctureError as exc:
                result, chosen, reason = None, None, f"cannot tear the hole: {exc}"
        tries.append({"attempt": attempt, "rejected": reason, "time_refine": refine})
        if result is not None:
            break
    return result, chosen, params, tries


def _overlap(params: dict, hole: dict) -> bool:
    """An asked puncture would reach into a hole already torn (same face, reaches touching)."""
    p = params["puncture"]
    if params["face"] != hole["face"]:
        return False
    gap = np.linalg.norm(np.asarray(params["point_box_m"]) - np.asarray(hole["point_box_m"]))
    return bool(gap < hole_reach(p["radius_m"], p["aspect"]) + hole_reach(hole["radius_m"], hole["aspect"]))


def _tear(template, faces, rest, result, params):
    """The kept dent with its puncture torn in (:func:`.puncture.puncture`): the refined template
    and faces, the result with the punctured vertices and volume ratio, and the puncture's record
    (with ``volume_ratio_dent``, the mesh's ratio just before this tear)."""
    p = params["puncture"]
    torn = puncture(template, result["vertices"], faces, None, face=params["face"], point=params["point_box_m"],
                    radius=p["radius_m"], aspect=p["aspect"], angle=p["angle"], seed=p["seed"])
    ratio = rounded(volume(torn["vertices"], torn["faces"]) / rest, MEASURE)
    hole = {**torn["record"], "clipped": p["clipped"], "volume_ratio_dent": result["volume_ratio"],
            "pocket_volume_m3": rounded(volume(result["vertices"], faces) - volume(torn["vertices"], torn["faces"]), 9)}
    result = {**result, "vertices": torn["vertices"], "volume_ratio": ratio}
    return torn["rest"], torn["faces"], result, hole


#: How many of an attempt's in-window frames (calmest first) the gates may look at.
MAX_GATED_FRAMES = 6
#: The finest time step a drop is re-run at when it crossed the window between frames: sim_fps x this.
MAX_TIME_REFINE = 4


def _simulate_attempt(simulate, template, faces, rest, params, scale, settings, window, attempt):
    """One drop at ``scale`` (frames scaled back to the true size); re-run at 2x, then 4x the frame
    rate when its volume jumped over the whole window between two frames. A generator yielding
    progress; returns ``(frames, their volume ratios, selection or None, time_refine)``."""
    lo, hi = window
    refine = 1
    while True:
        run = {**params, "frames": params["frames"] * refine, "time_refine": refine}
        frames = []
        for vertices in simulate(template * scale, faces, run, rest * scale ** 3, settings.sim_fps * refine):
            frames.append(np.asarray(vertices, float) / scale)
            yield attempt, len(frames), run["frames"]
        ratios = volume_ratios(frames, faces, rest)
        # Blender frame numbers count from 1, frame indices from 0
        selection = select_frame(frames, faces, rest, lo, hi, first=(params.get("keep_from_frame", 2) - 1) * refine,
                                 ratios=ratios)
        if selection is not None or refine >= MAX_TIME_REFINE or not crossed_between_frames(ratios, lo, hi):
            return frames, ratios, selection, refine
        refine *= 2


def resting_face_vertices(template: np.ndarray, extents, params: dict) -> np.ndarray | None:
    """(n,) bool: the template vertices of the face a pressed box rests on (opposite the loaded or
    hit face), which tracking uses; None for a drop (tracked on every vertex)."""
    if params.get("mechanism", "drop") == "drop":
        return None
    down = -face_normal(params["face"])
    return np.isclose(template @ down, np.asarray(extents, float) @ np.abs(down) / 2)


def _first_frame_passing_gates(template, faces, rest, frames, selection, extents, preset, settings, item_seed,
                               params):
    """The calmest in-window frame whose tracked mesh passes the bulge and inlier gates.

    Returns ``(result, {"frame", "ratio"}, None)``, or ``(None, None, reason)`` naming the best
    frame's failure when none of the first :data:`MAX_GATED_FRAMES` passes.
    """
    failures = []
    anchor = resting_face_vertices(template, extents, params)
    for frame in selection.candidates[:MAX_GATED_FRAMES]:
        result = analyse(template, faces, frames[frame], extents, preset["tracking"], preset["smoothing"],
                         item_seed, anchor)
        if result["max_bulge"] > settings.max_bulge:
            failures.append((0, result["max_bulge"], f"bulges {result['max_bulge']:.2f}x out of its box"))
        elif result["inlier_ratio"] < preset["tracking"]["min_inlier_ratio"]:
            # too little of the box moved rigidly to trust the tracked pose (a crumpled shell)
            failures.append((1, -result["inlier_ratio"], f"inlier ratio {result['inlier_ratio']:.2f}"))
        else:
            return result, {"frame": frame, "ratio": float(volume(frames[frame], faces) / rest)}, None
    tried = min(len(selection.candidates), MAX_GATED_FRAMES)
    return None, None, f"{min(failures)[2]} (best of {tried} frame{'s' * (tried > 1)} in the window)"


def passed_first_try(record: dict) -> bool:
    """Every hit of a damage record passed at its first try (a sequence has one try per hit then;
    surface marks alone simulate nothing, so nothing failed)."""
    if record.get("mechanism") == "surface":
        return True
    return len(record["attempts"]) == len(record.get("hits") or [None])


def run_to_end(steps) -> dict:
    """Drive :func:`damage_steps` to the end; the record."""
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


def write_timing(folder: Path, seconds: float) -> None:
    """Seconds go to a sidecar, so model.obj and damage.json are byte-identical for the same input."""
    write_json_atomic(Path(folder) / layout.TIMING_RECORD, {"seconds": round(seconds, 3)})
