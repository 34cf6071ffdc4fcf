"""Scene specs: the complete, deterministic description of one scene; strict validation and hash.

A spec is plain JSON. Rendering a spec involves no randomness beyond seeded re-samples that
the annotation records, so the same spec always gives the same scene.
"""

from __future__ import annotations

import hashlib
import json
import math

from .errors import ConfigError

SPEC_VERSION = 1

_NUM = (int, float)
_POSE = {"model": str, "mesh": str, "texture": (str, type(None)), "matrix": list, "instance_id": int}
SCHEMA = {
    "version": int, "index": int, "scene_id": str, "split": str, "seed": int, "preset": str, "category": str,
    "target": dict, "distractors": list, "environment": dict, "camera": dict, "effects": dict, "render": dict,
    "occlusion": dict, "texture": dict, "decals": list,
}
TARGET = {**_POSE, "variant": (int, type(None)), "box": dict, "damage": (dict, type(None))}
BOX = {"R_world": list, "center_world": list, "dimensions": list}
CAMERA = {"elevation_deg": _NUM, "azimuth_deg": _NUM, "distance_m": _NUM, "focal_mm": _NUM, "sensor_mm": _NUM,
          "look_at": list, "matrix": list}
RENDER = {"width": int, "height": int, "samples": int, "seed": int, "adaptive_threshold": _NUM, "denoise": bool,
          "threads": int}
ENVIRONMENT = {"kind": str, "strength": _NUM, "rotation_deg": _NUM}
TEXTURE = {"kind": str, "compose": bool}
COMPOSED = {"uv_mesh": str, "box_to_file": list, "extents": list, "size": list}
DECAL = {"kind": str, "artwork": str, "face": str, "centre": list, "size": list, "angle_deg": _NUM}
EFFECTS = {"floor": bool, "dof": (dict, type(None)), "motion": (list, type(None)), "exposure": _NUM,
           "noise_sigma": _NUM}


def _check(obj, schema: dict, where: str, source, allow_extra: bool = False) -> None:
    if not isinstance(obj, dict):
        raise ConfigError(source, f"{where or 'spec'} must be an object")
    for key, typ in schema.items():
        if key not in obj:
            raise ConfigError(source, f"{where + '.' if where else ''}{key} is missing")
        value = obj[key]
        if isinstance(value, bool) and typ in (_NUM, int):
            raise ConfigError(source, f"{where + '.' if where else ''}{key} must be a number, got {json.dumps(value)}")
        if not isinstance(value, typ):
            raise ConfigError(source, f"{where + '.' if where else ''}{key} has the wrong type ({type(value).__name__})")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(source, f"{where + '.' if where else ''}{key} is not finite")
    if not allow_extra:
        extra = sorted(set(obj) - set(schema))
        if extra:
            raise ConfigError(source, f"unknown key {(where + '.' if where else '') + extra[0]!r} in spec")


def _matrix(m, rows: int, cols: int, where: str, source) -> None:
    ok = isinstance(m, list) and len(m) == rows and all(
        isinstance(r, list) and len(r) == cols and all(isinstance(v, _NUM) and not isinstance(v, bool)
                                                       and math.isfinite(v) for v in r) for r in m)
    if not ok:
        raise ConfigError(source, f"{where} must be a {rows}x{cols} matrix of finite numbers")


def validate_spec(spec: dict, source=None) -> dict:
    """Raise :class:`ConfigError` (naming the key) unless ``spec`` is a well-formed scene spec."""
    _check(spec, SCHEMA, "", source, allow_extra=True)
    if spec["version"] != SPEC_VERSION:
        raise ConfigError(source, f"spec version {spec['version']} is not {SPEC_VERSION}")
    _check(spec["target"], TARGET, "target", source)
    _matrix(spec["target"]["matrix"], 4, 4, "target.matrix", source)
    _check(spec["target"]["box"], BOX, "target.box", source)
    _matrix(spec["target"]["box"]["R_world"], 3, 3, "target.box.R_world", source)
    for i, d in enumerate(spec["distractors"]):
        _check(d, _POSE, f"distractors[{i}]", source)
        _matrix(d["matrix"], 4, 4, f"distractors[{i}].matrix", source)
    _check(spec["camera"], CAMERA, "camera", source, allow_extra=True)
    _matrix(spec["camera"]["matrix"], 4, 4, "camera.matrix", source)
    _check(spec["render"], RENDER, "render", source)
    _check(spec["environment"], ENVIRONMENT, "environment", source, allow_extra=True)
    _check(spec["effects"], EFFECTS, "effects", source)
    _check(spec["texture"], TEXTURE, "texture", source, allow_extra=True)
    look = spec["texture"]
    if look["kind"] not in ("original", "cardboard"):
        raise ConfigError(source, f"texture.kind {look['kind']!r} is not 'original' or 'cardboard'")
    if look["compose"]:
        _check(look, {**TEXTURE, **COMPOSED}, "texture", source, allow_extra=True)
        _matrix(look["box_to_file"], 4, 4, "texture.box_to_file", source)
    if look["kind"] == "cardboard":
        _check(look.get("cardboard"), {"path": str, "tile_m": _NUM}, "texture.cardboard", source)
    for i, d in enumerate(spec["decals"]):
        _check(d, DECAL, f"decals[{i}]", source)
        if d["face"] not in ("+x", "-x", "+y", "-y", "+z", "-z"):
            raise ConfigError(source, f"decals[{i}].face {d['face']!r} is not one of +x -x +y -y +z -z")
    if spec["decals"] and not look["compose"]:
        raise ConfigError(source, "decals need texture.compose = true")
    r = spec["render"]
    if r["width"] < 1 or r["height"] < 1 or r["samples"] < 1:
        raise ConfigError(source, "render.width, render.height and render.samples must be >= 1")
    if spec["category"] not in ("normal box", "damaged box"):
        raise ConfigError(source, f"category {spec['category']!r} is not 'normal box' or 'damaged box'")
    return spec


def canonical_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def spec_hash(spec: dict) -> str:
    """sha256 of the spec's canonical JSON (without any ``hash`` key)."""
    body = {k: v for k, v in spec.items() if k != "hash"}
    return hashlib.sha256(canonical_json(body).encode("utf-8")).hexdigest()


def parse_spec_line(line: str, source=None) -> dict:
    try:
        spec = json.loads(line)
    except json.JSONDecodeError as exc:
        raise ConfigError(source, f"spec is not valid JSON: {exc.msg} at column {exc.colno}") from None
    return validate_spec(spec, source)
