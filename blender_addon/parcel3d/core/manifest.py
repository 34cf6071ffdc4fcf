"""The release recipe (``manifest.json``): defaults, strict validation, ``--set`` overrides.

Every parameter of the pipeline lives here (or in a preset the manifest names), never in code
paths: the defaults below are the paper's, and a manifest only states what it changes.
Unknown keys and wrong types are errors that name the key and the file.
"""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path
from typing import Any

from .devices import check_kind
from .errors import ConfigError
from .jsonfile import read_json_object

DEFAULTS: dict[str, Any] = {
    "name": "parcel3d",
    "seed": 0,
    "assets": {"gso": [], "hdri": []},
    "catalog": {
        "cuboid": {
            "samples": 10_000,
            "longest_edge": 10.0,
            "picked_chamfer_max": 0.1,
            "picked_nc_min": 0.9,
            "removed_chamfer_max": 0.5,
            "removed_nc_min": 0.8,
        },
        "splits": {"train": 0.7, "validation": 0.15, "test": 0.15},
    },
    "variants": {"per_model": 10, "scale_low": 0.5, "scale_mode": 1.0, "scale_high": 2.0},
    "scenes": {"per_group": 200, "damaged_fraction": 0.5, "preset": "paper"},
    "damage": {"preset": "paper", "per_model": 2, "volume_min": 0.75, "volume_max": 0.9, "max_retries": 4},
    # Cardboard look: a baked set of boards replaces a target's own texture with p = 0.6.
    "textures": {"count": 230, "size": 1024, "samples": 4, "cardboard_p": 0.6, "composite_size": 1024,
                 "presets": ["brown_corrugated", "white_mailer", "grey_recycled"]},
    # Decals per target: 0-3 logos; one shipping label with p = 0.6; 0-2 fragile labels with p = 0.4.
    "decals": {"logos": [0, 3], "shipping_p": 0.6, "fragile": [0, 2], "fragile_p": 0.4},
    # device: cpu | gpu | auto (core/devices.py); cpu by default, so a release is reproducible on any node.
    "render": {"width": 1080, "height": 720, "samples": 128, "adaptive_threshold": 0.0, "denoise": False,
               "threads": 0, "device": "cpu"},
}

#: Keys whose values are paths (resolved against the manifest's folder).
PATH_LIST_KEYS = ("assets.gso", "assets.hdri")


def _type_ok(default: Any, value: Any) -> bool:
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, list):
        if not isinstance(value, list):
            return False
        if default and isinstance(default[0], (int, float)):  # a numeric range like [low, high]
            return len(value) == len(default) and all(_type_ok(1.0, v) for v in value)
        return all(isinstance(v, str) for v in value)
    return isinstance(value, type(default))


def _type_name(default: Any) -> str:
    if isinstance(default, list) and default and isinstance(default[0], (int, float)):
        return f"a list of {len(default)} numbers"
    return {bool: "true/false", int: "an integer", float: "a number", list: "a list of strings",
            str: "a string", dict: "an object"}[type(default)]


def merge_checked(base: dict, update: dict, source: str | None) -> None:
    """Update ``base`` in place with ``update``; every key and type must already exist in ``base``."""
    _merge(base, update, "", source)


def _merge(base: dict, update: dict, where: str, source: str | None) -> None:
    for key, value in update.items():
        path = f"{where}.{key}" if where else key
        if key not in base:
            known = ", ".join(sorted(base))
            raise ConfigError(source, f"unknown key {path!r} (known here: {known})")
        default = base[key]
        if isinstance(default, dict):
            if not isinstance(value, dict):
                raise ConfigError(source, f"{path!r} must be an object")
            _merge(default, value, path, source)
        else:
            if not _type_ok(default, value):
                raise ConfigError(source, f"{path!r} must be {_type_name(default)}, got {json.dumps(value)}")
            if isinstance(default, float):
                value = float(value)
            elif isinstance(default, list) and default and isinstance(default[0], (int, float)):
                value = [float(v) for v in value]
            base[key] = value


def get(manifest: dict, dotted: str) -> Any:
    node = manifest
    for part in dotted.split("."):
        node = node[part]
    return node


def parse_override(item: str) -> tuple[str, Any]:
    """``key.path=value``: value as JSON when it parses, else as a plain string."""
    if "=" not in item:
        raise ConfigError(None, f"--set {item!r}: expected key=value")
    key, raw = item.split("=", 1)
    key = key.strip()
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key, value


def _nest(key: str, value: Any) -> dict:
    out: dict = {}
    node = out
    parts = key.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return out


def _check_values(m: dict, source: str | None) -> None:
    cub = m["catalog"]["cuboid"]
    if cub["samples"] < 100:
        raise ConfigError(source, "'catalog.cuboid.samples' must be >= 100")
    if cub["longest_edge"] <= 0:
        raise ConfigError(source, "'catalog.cuboid.longest_edge' must be > 0")
    splits = m["catalog"]["splits"]
    if any(v < 0 for v in splits.values()) or sum(splits.values()) <= 0:
        raise ConfigError(source, "'catalog.splits' must be non-negative fractions with a positive sum")
    v = m["variants"]
    if not 0 < v["scale_low"] <= v["scale_mode"] <= v["scale_high"]:
        raise ConfigError(source, "'variants' needs 0 < scale_low <= scale_mode <= scale_high")
    if v["per_model"] < 0:
        raise ConfigError(source, "'variants.per_model' must be >= 0")
    d = m["damage"]
    if not 0 < d["volume_min"] < d["volume_max"] <= 1.0:
        raise ConfigError(source, "'damage' needs 0 < volume_min < volume_max <= 1")
    if not 0.0 <= m["scenes"]["damaged_fraction"] <= 1.0:
        raise ConfigError(source, "'scenes.damaged_fraction' must be within [0, 1]")
    if m["render"]["adaptive_threshold"] < 0 or m["render"]["threads"] < 0:
        raise ConfigError(source, "'render.adaptive_threshold' and 'render.threads' must be >= 0")
    for key in ("width", "height", "samples"):
        if m["render"][key] < 1:
            raise ConfigError(source, f"'render.{key}' must be >= 1")
    check_kind(m["render"]["device"], source)


def load_manifest(path: os.PathLike | str | None = None, overrides: list[str] = ()) -> dict:
    """Defaults <- manifest file <- ``--set`` overrides, validated.

    Path lists from the file resolve against the file's folder; from ``--set``, against the
    working directory. The result carries ``_source`` (the file, or None).
    """
    manifest = copy.deepcopy(DEFAULTS)
    source = None if path is None else os.fspath(path)
    if path is not None:
        _merge(manifest, read_json_object(path, "manifest"), "", source)
        base = Path(path).resolve().parent
        for key in PATH_LIST_KEYS:
            section, leaf = key.split(".")
            manifest[section][leaf] = [str((base / p).resolve()) for p in manifest[section][leaf]]
    for item in overrides:
        key, value = parse_override(item)
        if key in PATH_LIST_KEYS:
            value = [value] if isinstance(value, str) else value
            if isinstance(value, list):
                value = [str(Path(p).resolve()) if isinstance(p, str) else p for p in value]
        _merge(manifest, _nest(key, value), "", f"--set {key}")
    _check_values(manifest, source)
    manifest["_source"] = source
    return manifest
