"""Damage presets for the GUI: the shipped ones (read-only) plus the user's saved ones."""

from __future__ import annotations

import json
from pathlib import Path

from ..core.damage import check_preset
from ..core.presets import load_preset, shipped

USER_PREFIX = "user:"


def user_folder() -> Path:
    from ..bl.paths import user_dir

    return user_dir("presets", "damage")


def available() -> list[tuple[str, str]]:
    items = [(name, name.replace("_", " ").title()) for name in shipped("damage")]
    items += [(USER_PREFIX + p.stem, p.stem + " (user)") for p in sorted(user_folder().glob("*.json"))]
    return items


def load(key: str) -> dict:
    """The preset for an enum key, validated exactly as the farm validates it."""
    if key.startswith(USER_PREFIX):
        path = user_folder() / f"{key[len(USER_PREFIX):]}.json"
        return check_preset(load_preset("damage", str(path)), str(path))
    return check_preset(load_preset("damage", key), key)


def with_overrides(preset: dict, settings) -> dict:
    """The preset with the panel's edited values as fixed (zero-width) ranges."""
    if not settings.damage_override:
        return preset
    out = json.loads(json.dumps(preset))
    out["drop"]["height_m"] = [settings.damage_height] * 2
    out["material"]["mass"] = [settings.damage_mass] * 2
    out["material"]["pressure_factor"] = [settings.damage_pressure] * 2
    out["material"]["bending_stiffness"] = [settings.damage_bending] * 2
    out["material"]["stiffness"] = [settings.damage_stiffness] * 2
    out["drop"]["orientation"] = settings.damage_orientation
    out["drop"]["frames"] = settings.damage_frames
    out["template"]["cells_longest"] = settings.damage_cells
    out["smoothing"]["iterations"] = settings.damage_smoothing
    return check_preset(out, "the Damage panel")


def save(name: str, preset: dict) -> Path:
    """Write a user preset (only the keys a preset file may hold); never touches shipped presets."""
    from ..core.objio import write_text_atomic

    body = {k: v for k, v in preset.items() if not k.startswith("_")}
    path = user_folder() / f"{name}.json"
    write_text_atomic(path, json.dumps(body, indent=1, sort_keys=True) + "\n")
    return path
