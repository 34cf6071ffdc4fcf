"""Scene specs: the complete, deterministic description of one scene; strict validation and hash.

A spec is plain JSON. It names assets by registry id (never by path) and records the content
hash of each (``assets``), so its own hash changes whenever anything it renders from does.
Rendering a spec involves no randomness beyond seeded re-samples that the annotation records,
so the same spec always gives the same scene. Validation is strict at every level: a key that
is unknown, missing, of the wrong type or out of range is a one-line error naming it.
"""

from __future__ import annotations

import json
import math

from ..errors import ConfigError
from ..io.hashing import canonical_json, content_key
from ..io.jsonfile import loads_strict
from ..names import SPLITS, check_scene_id

SPEC_VERSION = 5  # 3: render.voxel_res; 4: target.damage.types; 5: target.damage punctures, hits and surface, render.damage_mask, decals[].torn

_NUM = (int, float)
_ID = str
_OPT_NUM = (int, float, type(None))
SCHEMA = {
    "version": int, "index": int, "scene_id": str, "split": str, "seed": int, "preset": str, "category": str,
    "assets": dict, "target": dict, "distractors": list, "environment": dict, "camera": dict, "effects": dict,
    "render": dict, "occlusion": dict, "texture": dict, "decals": list, "hash": str,
}
TARGET = {"asset": _ID, "model": str, "variant": (int, type(None)), "matrix": list, "instance_id": int,
          "box": dict, "damage": (dict, type(None)), "resting": dict}
RESTING = {"face": str, "size": str}
DISTRACTOR = {"asset": _ID, "model": str, "matrix": list, "instance_id": int}
BOX = {"R_world": list, "center_world": list, "dimensions": list}
DAMAGE = {"volume_ratio": _NUM, "impact_face": str, "preset": str, "impact_direction_world": list,
          "impact_azimuth_deg": _NUM, "impact_visible": bool, "types": list, "punctures": list,
          "hits": int, "surface": list}
CAMERA = {"elevation_deg": _NUM, "azimuth_deg": _NUM, "distance_m": _NUM, "focal_mm": _NUM, "sensor_mm": _NUM,
          "fill": _NUM, "roll_deg": _NUM, "truncation_target": _OPT_NUM, "look_at": list, "jitter_m": list,
          "matrix": list}
RENDER = {"width": int, "height": int, "samples": int, "seed": int, "adaptive_threshold": _NUM, "denoise": bool,
          "threads": int, "voxel_res": int, "damage_mask": bool}
ENV_MAP = {"kind": str, "asset": _ID, "strength": _NUM, "rotation_deg": _NUM, "normalised_from": _OPT_NUM}
ENV_SKY = {"kind": str, "sun_elevation_deg": _NUM, "sun_azimuth_deg": _NUM, "strength": _NUM, "rotation_deg": _NUM}
OCCLUSION = {"max": _NUM, "precheck_visibility": _NUM, "precheck_attempts": int, "distractors_dropped": int,
             "render_resamples": int, "occluder": (int, type(None)), "target_visibility": _OPT_NUM}
TEXTURE_PLAIN = {"kind": str, "compose": bool}
TEXTURE_COMPOSED = {**TEXTURE_PLAIN, "uv_mesh": _ID, "box_to_file": list, "extents": list, "size": list}
CARDBOARD = {"asset": _ID, "tile_m": _NUM}
DECAL = {"kind": str, "artwork": _ID, "face": str, "centre": list, "size": list, "angle_deg": _NUM,
         "torn": (dict, type(None))}
TORN = {"corner": int, "fraction": _NUM, "seed": int}
#: What painting and the damage mask read of a damage record's punctures and surface marks (the records
#: hold more, for people).
PUNCTURE = {"face": str, "point_box_m": list, "radius_m": _NUM, "aspect": _NUM, "angle_deg": _NUM, "seed": int,
            "depth_m": _NUM, "refine_levels": int, "clipped": bool, "volume_ratio_dent": _NUM,
            "pocket_volume_m3": _NUM}
MARKS = {"water": {"kind": str, "face": str, "centre_m": list, "radius_m": _NUM, "darken": _NUM, "seed": int},
         "scuff": {"kind": str, "face": str, "centre_m": list, "length_m": _NUM, "width_m": _NUM, "angle_deg": _NUM,
                   "strength": _NUM, "seed": int},
         "torn_label": {"kind": str, "fraction": list, "seed": int}}
EFFECTS = {"floor": bool, "dof": (dict, type(None)), "motion": (list, type(None)), "exposure": _NUM,
           "noise_sigma": _NUM}
DOF = {"fstop": _NUM, "focus_m": _NUM}
FACES = ("+x", "-x", "+y", "-y", "+z", "-z")
#: Sane upper bounds of a spec's render settings (the manifest's, see core/config/manifest.SCHEMA).
MAX_SIZE, MAX_SAMPLES = 16384, 65536
#: Metres: nothing in a parcel scene is this large or this far away (keeps float maths finite).
MAX_EXTENT_M = 1000.0


def _check(obj, schema: dict, where: str, source) -> None:
    """Exactly the keys of ``schema``, each of its type, every number finite."""
    name = where or "spec"
    if not isinstance(obj, dict):
        raise ConfigError(source, f"{name} must be an object")
    for key, typ in schema.items():
        full = f"{where}.{key}" if where else key
        if key not in obj:
            raise ConfigError(source, f"{full} is missing")
        value = obj[key]
        if isinstance(value, bool) and typ in (_NUM, int, _OPT_NUM):
            raise ConfigError(source, f"{full} must be a number, got {json.dumps(value)}")
        if not isinstance(value, typ):
            raise ConfigError(source, f"{full} has the wrong type ({type(value).__name__})")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(source, f"{full} is not finite")
    extra = sorted(set(obj) - set(schema))
    if extra:
        raise ConfigError(source, f"unknown key {(where + '.' if where else '') + extra[0]!r} in spec")


def _check_damage_items(damage: dict, source) -> None:
    """Each puncture and surface mark of ``target.damage``: its keys and types, faces and vectors."""
    for i, hole in enumerate(damage["punctures"]):
        where = f"target.damage.punctures[{i}]"
        _check(hole, PUNCTURE, where, source)
        _numbers(hole["point_box_m"], 3, f"{where}.point_box_m", source)
        if hole["face"] not in FACES or hole["radius_m"] <= 0 or hole["aspect"] <= 0:
            raise ConfigError(source, f"{where} needs a box face and a positive radius and aspect")
    for i, mark in enumerate(damage["surface"]):
        where = f"target.damage.surface[{i}]"
        kind = mark.get("kind") if isinstance(mark, dict) else None
        if kind not in MARKS:
            raise ConfigError(source, f"{where}.kind must be one of {', '.join(MARKS)}, got {kind!r}")
        _check(mark, MARKS[kind], where, source)
        if "face" in mark and mark["face"] not in FACES:
            raise ConfigError(source, f"{where}.face {mark['face']!r} is not one of {' '.join(FACES)}")
        _numbers(mark.get("centre_m", mark.get("fraction")), 2, f"{where}.{'centre_m' if 'face' in mark else 'fraction'}",
                 source)


def _numbers(v, n: int, where: str, source) -> None:
    ok = isinstance(v, list) and len(v) == n and all(isinstance(x, _NUM) and not isinstance(x, bool)
                                                     and math.isfinite(x) for x in v)
    if not ok:
        raise ConfigError(source, f"{where} must be {n} finite numbers")


def _matrix(m, rows: int, cols: int, where: str, source) -> None:
    ok = isinstance(m, list) and len(m) == rows and all(
        isinstance(r, list) and len(r) == cols and all(isinstance(v, _NUM) and not isinstance(v, bool)
                                                       and math.isfinite(v) for v in r) for r in m)
    if not ok:
        raise ConfigError(source, f"{where} must be a {rows}x{cols} matrix of finite numbers")


def _range(value, lo, hi, where: str, source) -> None:
    if not lo <= value <= hi:
        raise ConfigError(source, f"{where} must be within [{lo}, {hi}], got {value}")


def referenced_assets(spec: dict) -> set[str]:
    """Every asset id a spec uses."""
    ids = {spec["target"]["asset"]} | {d["asset"] for d in spec["distractors"]} | {d["artwork"] for d in spec["decals"]}
    if spec["environment"]["kind"] == "map":
        ids.add(spec["environment"]["asset"])
    look = spec["texture"]
    if look["compose"]:
        ids.add(look["uv_mesh"])
    if look["kind"] == "cardboard":
        ids.add(look["cardboard"]["asset"])
    return ids


def validate_spec(spec: dict, source=None) -> dict:
    """Raise :class:`ConfigError` (naming the key) unless ``spec`` is a well-formed scene spec."""
    if not isinstance(spec, dict):
        raise ConfigError(source, "a spec must be a JSON object")
    if spec.get("version") != SPEC_VERSION:
        raise ConfigError(source, f"spec version {spec.get('version')!r} is not {SPEC_VERSION} (re-run plan)")
    _check(spec, SCHEMA, "", source)
    if spec["index"] < 0:
        raise ConfigError(source, f"index must be >= 0, got {spec['index']}")
    if spec["split"] not in SPLITS:
        raise ConfigError(source, f"split {spec['split']!r} is not one of {', '.join(SPLITS)}")
    check_scene_id(spec["scene_id"], spec["split"], spec["index"], source)
    if spec["category"] not in ("normal box", "damaged box"):
        raise ConfigError(source, f"category {spec['category']!r} is not 'normal box' or 'damaged box'")
    t = spec["target"]
    _check(t, TARGET, "target", source)
    _matrix(t["matrix"], 4, 4, "target.matrix", source)
    _check(t["box"], BOX, "target.box", source)
    _matrix(t["box"]["R_world"], 3, 3, "target.box.R_world", source)
    _numbers(t["box"]["center_world"], 3, "target.box.center_world", source)
    _numbers(t["box"]["dimensions"], 3, "target.box.dimensions", source)
    for i, v in enumerate(t["box"]["dimensions"]):
        _range(v, 1e-4, MAX_EXTENT_M, f"target.box.dimensions[{i}]", source)
    if max(abs(float(x)) for row in t["matrix"] for x in row) > MAX_EXTENT_M:
        raise ConfigError(source, f"target.matrix holds values beyond {MAX_EXTENT_M:g}")
    _check(t["resting"], RESTING, "target.resting", source)
    if t["resting"]["face"] not in FACES or t["resting"]["size"] not in ("largest", "middle", "smallest"):
        raise ConfigError(source, "target.resting must name a face (+x ... -z) and a size (largest, middle, smallest)")
    if t["damage"] is not None:
        _check(t["damage"], DAMAGE, "target.damage", source)
        _numbers(t["damage"]["impact_direction_world"], 3, "target.damage.impact_direction_world", source)
        _check_damage_items(t["damage"], source)
    if (t["damage"] is not None) != (spec["category"] == "damaged box"):
        raise ConfigError(source, "target.damage must be set exactly for a 'damaged box'")
    ids = {t["instance_id"]}
    for i, d in enumerate(spec["distractors"]):
        _check(d, DISTRACTOR, f"distractors[{i}]", source)
        _matrix(d["matrix"], 4, 4, f"distractors[{i}].matrix", source)
        ids.add(d["instance_id"])
    if t["instance_id"] != 1 or ids != set(range(1, len(spec["distractors"]) + 2)):
        raise ConfigError(source, "instance ids must be 1 (target) and 2.. (distractors), each once")
    env = spec["environment"]
    if not isinstance(env, dict) or env.get("kind") not in ("map", "procedural"):
        raise ConfigError(source, "environment.kind must be 'map' or 'procedural'")
    _check(env, ENV_MAP if env["kind"] == "map" else ENV_SKY, "environment", source)
    _range(env["strength"], 0, 1000, "environment.strength", source)
    c = spec["camera"]
    _check(c, CAMERA, "camera", source)
    _matrix(c["matrix"], 4, 4, "camera.matrix", source)
    _numbers(c["look_at"], 3, "camera.look_at", source)
    _numbers(c["jitter_m"], 3, "camera.jitter_m", source)
    _range(c["focal_mm"], 1, 1000, "camera.focal_mm", source)
    _range(c["sensor_mm"], 1, 100, "camera.sensor_mm", source)
    r = spec["render"]
    _check(r, RENDER, "render", source)
    _range(r["width"], 16, MAX_SIZE, "render.width", source)
    _range(r["height"], 16, MAX_SIZE, "render.height", source)
    _range(r["samples"], 1, MAX_SAMPLES, "render.samples", source)
    _range(r["adaptive_threshold"], 0, 1, "render.adaptive_threshold", source)
    _range(r["threads"], 0, 1024, "render.threads", source)
    _range(r["voxel_res"], 8, 256, "render.voxel_res", source)
    _range(r["seed"], 0, 2**31 - 1, "render.seed", source)  # Cycles' seed is a 32-bit int
    fx = spec["effects"]
    _check(fx, EFFECTS, "effects", source)
    _range(fx["noise_sigma"], 0, 1, "effects.noise_sigma", source)
    _range(fx["exposure"], -10, 10, "effects.exposure", source)
    if fx["dof"] is not None:
        _check(fx["dof"], DOF, "effects.dof", source)
        _range(fx["dof"]["fstop"], 0.1, 128, "effects.dof.fstop", source)
        _range(fx["dof"]["focus_m"], 0.01, MAX_EXTENT_M, "effects.dof.focus_m", source)
    if fx["motion"] is not None:
        _numbers(fx["motion"], 3, "effects.motion", source)
    _check(spec["occlusion"], OCCLUSION, "occlusion", source)
    _range(spec["occlusion"]["render_resamples"], 0, 20, "occlusion.render_resamples", source)
    look = spec["texture"]
    if not isinstance(look, dict) or look.get("kind") not in ("original", "cardboard"):
        raise ConfigError(source, "texture.kind must be 'original' or 'cardboard'")
    schema = TEXTURE_COMPOSED if look.get("compose") is True else TEXTURE_PLAIN
    if look["kind"] == "cardboard":
        schema = {**schema, "cardboard": dict}
    _check(look, schema, "texture", source)
    if look["kind"] == "cardboard":
        if not look["compose"]:
            raise ConfigError(source, "texture.kind 'cardboard' needs texture.compose = true")
        _check(look["cardboard"], CARDBOARD, "texture.cardboard", source)
    if look["compose"]:
        _matrix(look["box_to_file"], 4, 4, "texture.box_to_file", source)
        _numbers(look["extents"], 3, "texture.extents", source)
        if not (isinstance(look["size"], list) and len(look["size"]) == 2
                and all(isinstance(v, int) and 1 <= v <= MAX_SIZE for v in look["size"])):
            raise ConfigError(source, f"texture.size must be two integers in [1, {MAX_SIZE}]")
    for i, d in enumerate(spec["decals"]):
        _check(d, DECAL, f"decals[{i}]", source)
        if d["face"] not in FACES:
            raise ConfigError(source, f"decals[{i}].face {d['face']!r} is not one of {' '.join(FACES)}")
        _numbers(d["centre"], 2, f"decals[{i}].centre", source)
        _numbers(d["size"], 2, f"decals[{i}].size", source)
        if d["torn"] is not None:
            _check(d["torn"], TORN, f"decals[{i}].torn", source)
            if d["torn"]["corner"] not in range(4) or not 0 < d["torn"]["fraction"] < 1:
                raise ConfigError(source, f"decals[{i}].torn needs a corner 0-3 and a fraction in (0, 1)")
    if spec["decals"] and not look["compose"]:
        raise ConfigError(source, "decals need texture.compose = true")
    assets = spec["assets"]
    if not all(isinstance(k, str) and isinstance(v, str) and len(v) == 64 for k, v in assets.items()):
        raise ConfigError(source, "assets must map asset ids to sha256 hex digests")
    used = referenced_assets(spec)
    if set(assets) != used:
        odd = sorted(set(assets) ^ used)[0]
        raise ConfigError(source, f"assets must list exactly the assets the spec uses (differs at {odd!r})")
    if spec_hash(spec) != spec["hash"]:
        raise ConfigError(source, "spec hash does not match its content (edited by hand? re-plan, or save it "
                                  "from the add-on's Scene panel, which rehashes)")
    return spec


def spec_hash(spec: dict) -> str:
    """sha256 of the spec's canonical JSON (without its ``hash`` key)."""
    return content_key({k: v for k, v in spec.items() if k != "hash"})


def with_hash(spec: dict) -> dict:
    """``spec`` with its ``hash`` (re)computed."""
    return {**{k: v for k, v in spec.items() if k != "hash"}, "hash": spec_hash(spec)}


def spec_line(spec: dict) -> str:
    """A spec as one line of a ``.jsonl`` file."""
    return json.dumps(spec, sort_keys=True, allow_nan=False) + "\n"


def parse_spec_line(line: str, source=None) -> dict:
    return validate_spec(loads_strict(line, source, "spec"), source)


__all__ = ["SPEC_VERSION", "validate_spec", "spec_hash", "with_hash", "spec_line", "parse_spec_line",
           "canonical_json", "referenced_assets"]
