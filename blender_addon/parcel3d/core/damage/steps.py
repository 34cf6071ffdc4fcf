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
from ..geometry.mesh import checked_trimesh
from ..geometry.volume import signed_volume
from ..io.atomic import link_or_copy, write_json_atomic, write_text_atomic
from ..io.hashing import stable_int
from ..io.objio import read_obj, write_obj
from ..io.rounding import MEASURE, rounded
from .drop import DamageError, analyse, damage_key, drop_parameters, select_frame, volume
from .sim_mesh import box_template, map_to_surface, transfer_uvs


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
    window, preview = settings.window, render_preview is not None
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
    item_seed = stable_int(f"{seed}:{item['model']}:{item['k']}")
    attempts, result, params, selection = [], None, None, None
    for attempt in range(settings.max_retries + 1):
        params = drop_parameters(preset, item_seed, attempt)
        frames = []
        for vertices in simulate(template, faces, params, rest, settings.sim_fps):
            frames.append(vertices)
            yield attempt, len(frames), params["frames"]
        selection = select_frame(frames, faces, rest, *window)
        if selection is None:
            ratios = [abs(signed_volume(f, faces)) / rest for f in frames]
            attempts.append({"attempt": attempt, "rejected": "no frame in the volume window",
                             "min_ratio": round(min(ratios), 4), "final_ratio": round(ratios[-1], 4)})
            continue
        result = analyse(template, faces, frames[selection.frame], extents, preset["tracking"], preset["smoothing"],
                         item_seed)
        if result["max_bulge"] > settings.max_bulge:
            attempts.append({"attempt": attempt, "rejected": f"bulges {result['max_bulge']:.2f}x out of its box"})
            result = None
            continue
        if result["inlier_ratio"] < preset["tracking"]["min_inlier_ratio"]:
            # too little of the box moved rigidly to trust the tracked pose (a crumpled shell)
            attempts.append({"attempt": attempt, "rejected": f"inlier ratio {result['inlier_ratio']:.2f}"})
            result = None
            continue
        attempts.append({"attempt": attempt, "rejected": None})
        break
    variant_path = Path(item["folder"]) / item["variant"]["file"]
    if result is None:
        reasons = "; ".join(a["rejected"] + (f" (min {a['min_ratio']:g}, final {a['final_ratio']:g})"
                                             if "min_ratio" in a else "") for a in attempts)
        raise DamageError(variant_path, f"no usable drop after {len(attempts)} tries ({reasons}); volume window "
                                        f"[{window[0]}, {window[1]}]")
    # back to the variant's file frame, where its OBB is the original cuboid
    verts_file = result["vertices"] @ obb[:3, :3].T + obb[:3, 3]
    variant_obj = read_obj(variant_path)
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
    record = {"key": key, "model": item["model"], "variant": item["variant"]["index"], "k": item["k"], "seed": seed,
              "preset": preset["_name"], "window": list(window), "variant_file": item["variant"]["file"],
              # the Blender frame number (frame 1 is the first simulated frame)
              "frame": selection.frame + 1, "volume_ratio_frame": rounded(selection.ratio, MEASURE),
              "volume_ratio": result["volume_ratio"], "pose": result["pose"], "inlier_ratio": result["inlier_ratio"],
              "residual_m": result["residual_m"], "impact": result["impact"], "max_bulge": result["max_bulge"],
              "params": params, "attempts": attempts, "extents_m": extents.tolist(), "obb": item["obb"],
              "template": {"vertices": len(template), "faces": len(faces)}}
    outputs = ["model.obj", "model.mtl"] + ([texture] if texture else [])
    return write_record(record_path, record, outputs)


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
