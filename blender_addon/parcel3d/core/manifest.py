"""The release recipe (``manifest.json``): defaults, one strict validation pass, ``--set`` overrides.

Every parameter of the pipeline lives here (or in a preset the manifest names), never in code
paths: the defaults below are the paper's, and a manifest only states what it changes. Each
key has a type and a range in :data:`SCHEMA`; a value outside it is a one-line error naming the
key and where it came from (the manifest file, or ``--set key``), before any stage runs.
"""

from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .jsonfile import loads_strict, read_json_object
from .names import check_component, check_preset_name

DEFAULTS: dict[str, Any] = {
    "name": "parcel3d",
    "seed": 0,
    # gso: GSO roots (folders of model folders and zips); hdri: env map files or folders.
    # shared_across_splits: asset kinds every split may use (default: none; all kinds are split).
    "assets": {"gso": [], "hdri": [], "shared_across_splits": []},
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
    # A stage (variants, damage) may fail for at most this fraction of its items before plan stops.
    "plan": {"max_failed_fraction": 0.0},
}

#: Asset kinds that ``assets.shared_across_splits`` may name.
SHAREABLE = ("envmaps", "boards", "labels", "distractors")
#: Render devices (``render.device``): see bl/devices.py.
DEVICES = ("cpu", "gpu", "auto")


# ---------------------------------------------------------------------------------------------
# value types


@dataclass(frozen=True)
class Int:
    lo: int
    hi: int

    def check(self, v):
        if isinstance(v, bool) or not isinstance(v, int):
            return None, f"must be an integer, got {_show(v)}"
        if not self.lo <= v <= self.hi:
            return None, f"must be within [{self.lo}, {self.hi}], got {v}"
        return v, None


@dataclass(frozen=True)
class Num:
    lo: float
    hi: float
    lo_open: bool = False

    def check(self, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return None, f"must be a number, got {_show(v)}"
        if not math.isfinite(v):
            return None, f"must be a finite number, got {v}"
        if v < self.lo or v > self.hi or (self.lo_open and v == self.lo):
            bracket = "(" if self.lo_open else "["
            return None, f"must be within {bracket}{self.lo:g}, {self.hi:g}], got {v:g}"
        return float(v), None


PROB = Num(0.0, 1.0)


@dataclass(frozen=True)
class Bool:
    def check(self, v):
        return (v, None) if isinstance(v, bool) else (None, f"must be true or false, got {_show(v)}")


@dataclass(frozen=True)
class Str:
    kind: str = "text"  # text | component | preset | choice
    choices: tuple = ()

    def check(self, v):
        if not isinstance(v, str):
            return None, f"must be a string, got {_show(v)}"
        try:
            if self.kind == "component":
                check_component(v, "value")
            elif self.kind == "preset":
                check_preset_ref(v)
        except ConfigError as exc:
            return None, exc.problem
        if self.choices and v not in self.choices:
            return None, f"must be one of {', '.join(self.choices)}, got {v!r}"
        return v, None


@dataclass(frozen=True)
class Range:
    """``[low, high]`` with ``lo <= low <= high <= hi``."""

    item: Int | Num

    def check(self, v):
        if not isinstance(v, list) or len(v) != 2:
            return None, f"must be [low, high], got {_show(v)}"
        out = []
        for x in v:
            x, err = self.item.check(x)
            if err:
                return None, err
            out.append(x)
        if out[0] > out[1]:
            return None, f"must have low <= high, got {_show(v)}"
        return out, None


@dataclass(frozen=True)
class StrList:
    kind: str = "text"  # text | path | preset
    choices: tuple = ()

    def check(self, v):
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            return None, f"must be a list of strings, got {_show(v)}"
        for x in v:
            if self.choices and x not in self.choices:
                return None, f"may only name {', '.join(self.choices)}, got {x!r}"
            if self.kind == "preset":
                try:
                    check_preset_ref(x)
                except ConfigError as exc:
                    return None, exc.problem
            if self.kind == "path" and not x.strip():
                return None, "must not contain empty paths"
        if len(set(v)) != len(v):
            return None, f"names an entry twice: {_show(v)}"
        return list(v), None


def _show(v) -> str:
    try:
        text = json.dumps(v)
    except (TypeError, ValueError):
        text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def check_preset_ref(value: str) -> str:
    """A preset as a manifest names it: a shipped name or ``user:NAME`` (never a path)."""
    name = value[len("user:"):] if value.startswith("user:") else value
    check_preset_name(name, "preset")
    return value


#: Type and range of every manifest key. Upper bounds guard against typos that would run for days.
SCHEMA: dict[str, Any] = {
    "name": Str("component"),
    "seed": Int(0, 2**32 - 1),
    "assets.gso": StrList("path"),
    "assets.hdri": StrList("path"),
    "assets.shared_across_splits": StrList(choices=SHAREABLE),
    "catalog.cuboid.samples": Int(100, 1_000_000),
    "catalog.cuboid.longest_edge": Num(0.0, 1000.0, lo_open=True),
    "catalog.cuboid.picked_chamfer_max": Num(0.0, 100.0),
    "catalog.cuboid.picked_nc_min": PROB,
    "catalog.cuboid.removed_chamfer_max": Num(0.0, 100.0),
    "catalog.cuboid.removed_nc_min": PROB,
    "catalog.splits.train": PROB,
    "catalog.splits.validation": PROB,
    "catalog.splits.test": PROB,
    "variants.per_model": Int(1, 1000),
    "variants.scale_low": Num(0.0, 100.0, lo_open=True),
    "variants.scale_mode": Num(0.0, 100.0, lo_open=True),
    "variants.scale_high": Num(0.0, 100.0, lo_open=True),
    "scenes.per_group": Int(1, 1_000_000),
    "scenes.damaged_fraction": PROB,
    "scenes.preset": Str("preset"),
    "damage.preset": Str("preset"),
    "damage.per_model": Int(0, 1000),
    "damage.volume_min": Num(0.0, 1.0, lo_open=True),
    "damage.volume_max": Num(0.0, 1.0, lo_open=True),
    "damage.max_retries": Int(0, 50),
    "textures.count": Int(0, 100_000),
    "textures.size": Int(16, 8192),
    "textures.samples": Int(1, 4096),
    "textures.cardboard_p": PROB,
    "textures.composite_size": Int(16, 8192),
    "textures.presets": StrList("preset"),
    "decals.logos": Range(Int(0, 20)),
    "decals.shipping_p": PROB,
    "decals.fragile": Range(Int(0, 20)),
    "decals.fragile_p": PROB,
    "render.width": Int(16, 16384),
    "render.height": Int(16, 16384),
    "render.samples": Int(1, 65536),
    "render.adaptive_threshold": Num(0.0, 1.0),
    "render.denoise": Bool(),
    "render.threads": Int(0, 1024),
    "render.device": Str("text", DEVICES),
    "plan.max_failed_fraction": PROB,
}

#: Keys whose values are paths (resolved against the manifest's folder, or the working directory for --set).
PATH_LIST_KEYS = ("assets.gso", "assets.hdri")


def _leaves(d: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else k
        out += _leaves(v, key) if isinstance(v, dict) else [key]
    return out


assert sorted(_leaves(DEFAULTS)) == sorted(SCHEMA), "every manifest key needs a schema entry"


# ---------------------------------------------------------------------------------------------
# merging and checking


def merge_checked(base: dict, update: dict, source: str | None, schema: dict | None = None,
                  origins: dict | None = None, prefix: str = "") -> None:
    """Update ``base`` in place with ``update``: every key must exist in ``base`` and every value
    must fit ``schema`` (dotted key -> type; without a schema, the default's type)."""
    for key, value in update.items():
        path = f"{prefix}.{key}" if prefix else key
        if key not in base:
            known = ", ".join(sorted(k for k in base if not k.startswith("_")))
            raise ConfigError(source, f"unknown key {path!r} (known here: {known})")
        default = base[key]
        if isinstance(default, dict):
            if not isinstance(value, dict):
                raise ConfigError(source, f"{path!r} must be an object, got {_show(value)}")
            merge_checked(default, value, source, schema, origins, path)
            continue
        field = (schema or {}).get(path) or _field_like(default)
        checked, err = field.check(value)
        if err:
            raise ConfigError(source, f"{path!r} {err}")
        base[key] = checked
        if origins is not None:
            origins[path] = source


def _field_like(default):
    """A type check for keys without a schema entry (presets): the default's type, any finite range."""
    if isinstance(default, bool):
        return Bool()
    if isinstance(default, int):
        return Int(-2**63, 2**63 - 1)
    if isinstance(default, float):
        return Num(-math.inf, math.inf)
    if isinstance(default, list):
        if default and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in default):
            if len(default) == 2:
                return Range(Num(-math.inf, math.inf)) if any(isinstance(x, float) for x in default) \
                    else Range(Int(-2**63, 2**63 - 1))
        return StrList()
    return Str()


def get(manifest: dict, dotted: str) -> Any:
    node = manifest
    for part in dotted.split("."):
        node = node[part]
    return node


def parse_override(item: str) -> tuple[str, Any]:
    """``key.path=value``: the value as JSON; a plain word only for text keys (and single paths)."""
    if "=" not in item:
        raise ConfigError("--set", f"{item!r}: expected key=value")
    key, raw = item.split("=", 1)
    key = key.strip()
    source = f"--set {key}"
    if key not in SCHEMA:
        raise ConfigError(source, f"unknown key {key!r} (known: {', '.join(sorted(SCHEMA))})")
    try:
        return key, loads_strict(raw, source, "value")
    except ConfigError as exc:
        if isinstance(SCHEMA[key], Str) or key in PATH_LIST_KEYS:
            return key, raw  # text keys (and a single path) may be written without JSON quotes
        raise ConfigError(source, f"{raw!r} is not a valid JSON value ({exc.problem}); quote strings as JSON, "
                                  "e.g. --set 'assets.gso=[\"/data/gso\"]'") from None


def _nest(key: str, value: Any) -> dict:
    out: dict = {}
    node = out
    parts = key.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return out


def _cross_checks(m: dict, origins: dict) -> None:
    """Constraints between keys; the error names where the last of them was set."""

    def fail(keys: tuple[str, ...], problem: str):
        source = next((origins[k] for k in reversed(keys) if k in origins), "the defaults")
        raise ConfigError(source, problem)

    splits = m["catalog"]["splits"]
    if abs(sum(splits.values()) - 1.0) > 1e-6:
        fail(tuple(f"catalog.splits.{s}" for s in splits),
             f"'catalog.splits' must add up to 1, got {sum(splits.values()):g}")
    v = m["variants"]
    if not v["scale_low"] <= v["scale_mode"] <= v["scale_high"]:
        fail(("variants.scale_low", "variants.scale_mode", "variants.scale_high"),
             "'variants' needs scale_low <= scale_mode <= scale_high")
    d = m["damage"]
    if not d["volume_min"] < d["volume_max"]:
        fail(("damage.volume_min", "damage.volume_max"), "'damage' needs volume_min < volume_max")
    c = m["catalog"]["cuboid"]
    if c["picked_chamfer_max"] > c["removed_chamfer_max"] or c["picked_nc_min"] < c["removed_nc_min"]:
        fail(("catalog.cuboid.picked_chamfer_max", "catalog.cuboid.removed_chamfer_max"),
             "'catalog.cuboid': picked thresholds must be at least as strict as removed ones")
    if m["textures"]["count"] > 0 and m["textures"]["cardboard_p"] > 0 and not m["textures"]["presets"]:
        fail(("textures.presets",), "'textures.presets' must name at least one cardboard preset")


def load_manifest(path: os.PathLike | str | None = None, overrides: list[str] = ()) -> dict:
    """Defaults <- manifest file <- ``--set`` overrides, validated in one pass.

    Path lists from the file resolve against the file's folder; from ``--set``, against the
    working directory. The result carries ``_source`` (the file, or None).
    """
    manifest = copy.deepcopy(DEFAULTS)
    origins: dict[str, str] = {}
    source = None if path is None else os.fspath(path)
    if path is not None:
        doc = read_json_object(path, "manifest")
        merge_checked(manifest, doc, source, SCHEMA, origins)
        base = Path(path).resolve().parent
        for key in PATH_LIST_KEYS:
            section, leaf = key.split(".")
            manifest[section][leaf] = [str((base / p).resolve()) for p in manifest[section][leaf]]
    for item in overrides:
        key, value = parse_override(item)
        if key in PATH_LIST_KEYS:
            value = [value] if isinstance(value, str) else value
            if isinstance(value, list):
                value = [str(Path(p).resolve()) if isinstance(p, str) and p.strip() else p for p in value]
        merge_checked(manifest, _nest(key, value), f"--set {key}", SCHEMA, origins)
    _cross_checks(manifest, origins)
    manifest["_source"] = source
    return manifest


def release_manifest(manifest: dict) -> dict:
    """The manifest as a release stores it: no machine paths (asset roots are not part of a
    release; its assets are, by content), no private keys."""
    out = copy.deepcopy({k: v for k, v in manifest.items() if not k.startswith("_")})
    for key in PATH_LIST_KEYS:
        section, leaf = key.split(".")
        out[section][leaf] = []
    return out
