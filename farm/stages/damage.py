"""``python -m farm damage``: damaged versions of scaled variants by simulated drops."""

from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import numpy as np

from parcel3d.core.atomic import link_or_copy, write_json_atomic, write_text_atomic
from parcel3d.core.catalog import picked
from parcel3d.core.damage import analyse, check_preset, drop_parameters, select_frame, volume
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.hashing import content_key, stable_int
from parcel3d.core.jsonfile import read_json_object
from parcel3d.core.mesh import checked_trimesh
from parcel3d.core.objio import read_obj, write_obj
from parcel3d.core.presets import load_preset
from parcel3d.core.preview import contact_sheet
from parcel3d.core.records import current_record, write_record
from parcel3d.core.sim_mesh import box_template, map_to_surface, transfer_uvs
from parcel3d.core.spec import spec_hash
from parcel3d.core.validate import DAMAGED_INSIDE_TOL
from parcel3d.core.volume import signed_volume

from ..progress import parallel_map
from ..report import error_line, log_failure


class DamageError(Parcel3DError):
    """No simulated frame reached the volume window."""


#: Bump when a damaged model's files change for the same inputs.
DAMAGE_STAGE = 2


def plan_items(catalog: dict, variants_dir: Path, count: int, seed: int) -> list[dict]:
    """``count`` (model, variant) pairs: models round-robin, the variant by a stable hash.

    Every picked model must have its finished variants (``variants.json``): a missing one is a
    one-line error, never a silently shorter list.
    """
    models = sorted(picked(catalog), key=lambda m: m["name"])
    if count and not models:
        raise ConfigError(None, "the catalog has no picked models to damage")
    items = []
    records = {}
    for k in range(count):
        m = models[k % len(models)]
        if m["name"] not in records:
            record_path = Path(variants_dir) / m["name"] / "variants.json"
            if not record_path.is_file():
                raise ConfigError(record_path, "missing: run 'python -m farm variants' first (or plan)")
            records[m["name"]] = read_json_object(record_path, "variants record")
        record = records[m["name"]]
        variant = record["variants"][stable_int(f"{seed}:{m['name']}:{k}") % len(record["variants"])]
        folder = Path(variants_dir) / m["name"]
        items.append({"k": k, "model": m["name"], "entry": m, "variant": variant, "folder": str(folder),
                      "texture": record.get("texture"),
                      "variant_sha256": record["outputs"][variant["file"]],
                      "texture_sha256": record["outputs"].get(record.get("texture") or "", None)})
    return items


def damage_key(item: dict, preset: dict, window: tuple, seed: int) -> str:
    """What a damaged model depends on: its variant's content, the preset, the window, the seed."""
    return content_key({"stage": DAMAGE_STAGE, "model": item["model"], "k": item["k"], "seed": int(seed),
                        "variant": item["variant"]["file"], "variant_sha256": item["variant_sha256"],
                        "texture_sha256": item["texture_sha256"], "preset": spec_hash(preset),
                        "window": list(window)})


def damage_one(item: dict, *, out: str, preset: dict, window: tuple, max_retries: int, seed: int,
               preview: bool) -> dict:
    """Simulate, select, track, smooth and write one damaged model; resumable."""
    from parcel3d.bl.damage import render_preview, simulate_drop

    folder = Path(out) / item["model"] / f"{item['k']:04d}"
    key = damage_key(item, preset, window, seed)
    record_path = folder / "damage.json"
    old = current_record(record_path, key)
    if old is not None and (not preview or (folder / "preview.png").is_file()):
        return {**old, "skipped": True}
    t0 = time.perf_counter()
    extents = np.asarray(item["variant"]["extents_m"], float)
    obb = np.asarray(item["entry"]["obb"]["transform"], float)
    template, faces = box_template(extents, int(preset["template"]["cells_longest"]))
    rest = volume(template, faces)
    item_seed = stable_int(f"{seed}:{item['model']}:{item['k']}")
    attempts, result, params, selection = [], None, None, None
    for attempt in range(max_retries + 1):
        params = drop_parameters(preset, item_seed, attempt)
        frames = simulate_drop(template, faces, params, rest)
        selection = select_frame(frames, faces, rest, *window)
        if selection is None:
            ratios = [volume_ratio for volume_ratio in
                      (abs(signed_volume(f, faces)) / rest for f in frames)]
            attempts.append({"attempt": attempt, "rejected": "no frame in the volume window",
                             "min_ratio": round(min(ratios), 4), "final_ratio": round(ratios[-1], 4)})
            continue
        result = analyse(template, faces, frames[selection.frame], extents, preset["tracking"], preset["smoothing"],
                         item_seed)
        if result["max_bulge"] > 1.0 + DAMAGED_INSIDE_TOL:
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
    if result is None:
        reasons = "; ".join(a["rejected"] for a in attempts)
        raise DamageError(Path(item["folder"]) / item["variant"]["file"],
                          f"no usable drop after {len(attempts)} tries ({reasons}); volume window "
                          f"[{window[0]}, {window[1]}]")
    # back to the variant's file frame, where its OBB is the original cuboid
    verts_file = result["vertices"] @ obb[:3, :3].T + obb[:3, 3]
    variant_obj = read_obj(Path(item["folder"]) / item["variant"]["file"])
    uv = None
    if variant_obj.face_uvs is not None:
        mesh = checked_trimesh(variant_obj.vertices, variant_obj.faces, item["variant"]["file"])
        uv = transfer_uvs(map_to_surface(template @ obb[:3, :3].T + obb[:3, 3], mesh), variant_obj.uvs,
                          variant_obj.face_uvs)
    folder.mkdir(parents=True, exist_ok=True)
    texture = None
    if item["texture"]:
        texture = item["texture"]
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
              "frame": selection.frame,
              "volume_ratio_frame": round(selection.ratio, 6), "volume_ratio": result["volume_ratio"],
              "pose": result["pose"], "inlier_ratio": result["inlier_ratio"], "residual_m": result["residual_m"],
              "impact": result["impact"], "max_bulge": result["max_bulge"], "params": params, "attempts": attempts, "extents_m": extents.tolist(),
              "obb": item["entry"]["obb"], "template": {"vertices": len(template), "faces": len(faces)}}
    # seconds go to a sidecar: model.obj and damage.json are byte-identical for the same input and seed
    seconds = round(time.perf_counter() - t0, 3)
    write_json_atomic(folder / "timing.json", {"seconds": seconds})
    outputs = ["model.obj", "model.mtl"] + ([texture] if texture else [])
    record = write_record(record_path, record, outputs)
    return {**record, "timing_s": seconds}


def run_damage(catalog_path: Path, variants_dir: Path, out: Path, preset_name: str, count: int, seed: int,
               manifest: dict, workers: int, preview: bool = False, allow_file: bool = False,
               logs: Path | None = None) -> dict:
    """Make ``count`` damaged models. Returns ``{"built", "skipped", "failed", "records", ...}``;
    ``records`` lists the finished items' records in item order."""
    from .catalog import load_catalog

    catalog = load_catalog(catalog_path)
    preset = check_preset(load_preset("damage", preset_name, allow_file=allow_file), preset_name)
    d = manifest["damage"]
    items = plan_items(catalog, variants_dir, count, seed)
    fn = functools.partial(damage_one, out=str(out), preset=preset, window=(d["volume_min"], d["volume_max"]),
                           max_retries=int(d["max_retries"]), seed=int(seed), preview=preview)
    done, failed, first_try, times = [], [], 0, []
    for item, record, err in parallel_map(fn, items, workers=workers, desc="damage"):
        if err is not None:
            log = log_failure(logs or out, "damage", f"{item['model']}/{item['k']:04d}", err)
            failed.append(f"{error_line(item['model'], err)} (log: {log})")
            continue
        done.append(record)
        if not record.get("skipped"):
            times.append(record["timing_s"])
            first_try += len(record["attempts"]) == 1
    summary = {"built": len(times), "skipped": len(done) - len(times), "failed": failed,
               "first_try": first_try, "seconds": times, "total": len(items),
               "records": sorted(done, key=lambda r: r["k"])}
    print(f"damage: {summary['built']} built, {summary['skipped']} already done, {len(failed)} failed "
          f"(preset {preset['_name']}, volume window [{d['volume_min']}, {d['volume_max']}]) in {out}")
    for f in failed:
        print(f"  {f}")
    if preview:
        from PIL import Image

        shots = sorted(Path(out).glob("*/*/preview.png"))
        if shots:
            labels = [f"{p.parent.parent.name[:22]} {json.loads((p.parent / 'damage.json').read_text())['volume_ratio']:.2f}"
                      for p in shots]
            sheet = contact_sheet([Image.open(p) for p in shots], columns=4, cell_width=256, labels=labels)
            sheet.save(Path(out) / "preview.png")
            print(f"preview: {Path(out) / 'preview.png'}")
    return summary
