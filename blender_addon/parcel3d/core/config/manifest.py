"""The release recipe's file (``manifest.json``): one strict validation pass, ``--set`` overrides.

The keys, their defaults (the paper's), types and ranges are declared once, in
:mod:`.recipe`; a manifest only states what it changes. A value outside its range is a one-line
error naming the key and where it came from (the manifest file, or ``--set key``), before any stage
runs. :func:`load_recipe` returns the frozen :class:`~.recipe.Recipe` every stage and operator takes.
"""

from __future__ import annotations

import copy
import json
import math
import os
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..io.jsonfile import loads_strict, read_json_object
from .recipe import Recipe, build, declared
from .values import Bool, Int, Num, Range, Str, StrList, Weights, show_value

#: The defaults as plain JSON (``Recipe().to_dict()``).
DEFAULTS: dict[str, Any] = Recipe().to_dict()
#: Type and range of every key (dotted key -> value type), from the recipe's declarations.
SCHEMA: dict[str, Any] = {key: f.metadata["check"] for key, f in declared().items()}
#: One line of help per key.
HELP: dict[str, str] = {key: f.metadata["help"] for key, f in declared().items()}

#: Keys whose values are paths (resolved against the manifest's folder, or the working directory for --set).
PATH_LIST_KEYS = ("assets.gso", "assets.hdri")


# ---------------------------------------------------------------------------------------------
# merging and checking


def merge_checked(base: dict, update: dict, source: str | None, schema: dict | None = None,
                  origins: dict | None = None, prefix: str = "") -> None:
    """Update ``base`` in place with ``update``: every key must exist in ``base`` and every value
    must fit ``schema`` (dotted key -> type; without a schema, the default's type)."""
    for key, value in update.items():
        if key.startswith("$"):  # "$comment", "$width": comments (python -m farm init writes one per key)
            continue
        path = f"{prefix}.{key}" if prefix else key
        if key not in base:
            known = ", ".join(sorted(k for k in base if not k.startswith("_")))
            raise ConfigError(source, f"unknown key {path!r} (known here: {known})")
        default = base[key]
        if isinstance(default, dict) and not isinstance((schema or {}).get(path), Weights):
            if not isinstance(value, dict):
                raise ConfigError(source, f"{path!r} must be an object, got {show_value(value)}")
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


def load_recipe(path: os.PathLike | str | None = None, overrides: list[str] = ()) -> Recipe:
    """Defaults <- manifest file <- ``--set`` overrides, validated in one pass.

    Path lists from the file resolve against the file's folder; from ``--set``, against the
    working directory. ``recipe.source`` names the file (None: the defaults).
    """
    doc = copy.deepcopy(DEFAULTS)
    origins: dict[str, str] = {}
    source = None if path is None else os.fspath(path)
    if path is not None:
        merge_checked(doc, read_json_object(path, "manifest"), source, SCHEMA, origins)
        base = Path(path).resolve().parent
        for key in PATH_LIST_KEYS:
            section, leaf = key.split(".")
            doc[section][leaf] = [str((base / p).resolve()) for p in doc[section][leaf]]
    for item in overrides:
        key, value = parse_override(item)
        if key in PATH_LIST_KEYS:
            value = [value] if isinstance(value, str) else value
            if isinstance(value, list):
                value = [str(Path(p).resolve()) if isinstance(p, str) and p.strip() else p for p in value]
        merge_checked(doc, _nest(key, value), f"--set {key}", SCHEMA, origins)
    _cross_checks(doc, origins)
    return build(Recipe, doc, source)


def recipe_from_dict(update: dict, source: str | None) -> Recipe:
    """A recipe from a (partial) dict over the defaults, checked like a manifest file: the resolved
    manifest a release stores, or the panels' changes."""
    doc = copy.deepcopy(DEFAULTS)
    origins: dict[str, str] = {}
    merge_checked(doc, update, source, SCHEMA, origins)
    _cross_checks(doc, origins)
    return build(Recipe, doc, source)


def load_resolved(path: os.PathLike | str) -> Recipe:
    """The recipe a release was planned with (its resolved manifest, ``layout.RESOLVED_MANIFEST``)."""
    return recipe_from_dict(read_json_object(path, "resolved manifest"), os.fspath(path))


def release_manifest(recipe: Recipe) -> dict:
    """The recipe as a release stores it: no machine paths (asset roots are not part of a
    release; its assets are, by content)."""
    out = recipe.to_dict()
    for key in PATH_LIST_KEYS:
        section, leaf = key.split(".")
        out[section][leaf] = []
    return out


def keys_table() -> str:
    """Every recipe key as a Markdown table (key, default, type and range, help): the reference in
    docs/commands.md is this table (a test keeps them equal)."""
    rows = ["| key | default | type and range | what it does |", "| --- | --- | --- | --- |"]
    for key, f in declared().items():
        default = Recipe().get(key)
        shown = "`" + json.dumps(default) + "`"
        rows.append(f"| `{key}` | {shown} | {f.metadata['check'].describe()} | {f.metadata['help']} |")
    return "\n".join(rows) + "\n"
