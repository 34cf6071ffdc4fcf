"""Presets in the GUI: shipped ones (read-only) plus the user's, validated exactly as the farm does.

User presets are files in the extension's user folder, ``presets/<kind>/NAME.json``; their key
``user:NAME`` is also what a manifest may name (the farm finds them through
``$PARCEL3D_USER_PRESETS``, which the add-on sets).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from ..core.errors import Parcel3DError
from ..core.names import check_preset_name
from ..core.config.presets import USER_PREFIX, USER_PRESETS_ENV, load_preset, shipped

KINDS = ("damage", "cardboard", "scenes")


def _checker(kind: str):
    if kind == "damage":
        from ..core.damage.drop import check_preset
    elif kind == "cardboard":
        from ..core.look.cardboard import check_preset
    else:
        return lambda preset, source=None: preset
    return check_preset


def user_root() -> Path:
    from .preferences import data_folder

    root = data_folder("presets")
    os.environ[USER_PRESETS_ENV] = str(root)  # farm jobs started from here resolve user:NAME the same way
    return root


def user_folder(kind: str) -> Path:
    folder = user_root() / kind
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def available(kind: str) -> list[tuple[str, str]]:
    """(key, label) of every preset of ``kind``: shipped first, then the user's."""
    from ..core.config.presets import BASES

    # the base preset (the paper's) first: it is what a new scene's panel fields show
    names = sorted(shipped(kind), key=lambda n: (n != BASES[kind], n))
    items = [(name, name.replace("_", " ").title()) for name in names]
    try:
        users = sorted(user_folder(kind).glob("*.json"))
    except Parcel3DError:  # an unusable data folder: the shipped presets still work (saving reports it)
        users = []
    items += [(USER_PREFIX + p.stem, p.stem + " (user)") for p in users if _valid_name(p.stem)]
    return items


def _valid_name(name: str) -> bool:
    try:
        check_preset_name(name)
    except Exception:
        return False
    return True


def load(kind: str, key: str) -> dict:
    """The preset for ``key`` (a shipped name or ``user:NAME``), validated as the farm validates it."""
    user_root()
    return _checker(kind)(load_preset(kind, key), key)


def body(preset: dict) -> dict:
    """What a preset file holds: everything but the loader's private keys."""
    return {k: v for k, v in preset.items() if not k.startswith("_")}


def save(kind: str, name: str, preset: dict) -> Path:
    """Write ``user:name``; never touches the shipped presets."""
    from ..core.io.atomic import write_text_atomic

    check_preset_name(name, f"{kind} preset name")
    path = user_folder(kind) / f"{name}.json"
    write_text_atomic(path, json.dumps(body(preset), indent=1, sort_keys=True) + "\n")
    return path


def import_file(kind: str, path: str | Path) -> str:
    """Validate a preset file and copy it into the user presets; returns its ``user:`` key."""
    path = Path(path)
    preset = _checker(kind)(load_preset(kind, str(path), allow_file=True), str(path))
    name = re.sub(r"[^A-Za-z0-9_\-]", "_", path.stem)[:64].lstrip("_-") or "imported"
    save(kind, name, preset)
    return USER_PREFIX + name


def export_file(kind: str, key: str, path: str | Path) -> Path:
    from ..core.io.atomic import write_text_atomic

    path = Path(path)
    write_text_atomic(path, json.dumps(body(load(kind, key)), indent=1, sort_keys=True) + "\n")
    return path
