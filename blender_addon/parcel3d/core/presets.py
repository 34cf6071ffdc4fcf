"""Shipped JSON presets (read-only) and user presets, strictly validated against the defaults.

A preset file states only what it changes from the paper preset of its kind; unknown keys and
wrong types are errors naming the key and the file (the manifest's rules, shared code).
"""

from __future__ import annotations

import copy
import os
from pathlib import Path

from .errors import ConfigError
from .jsonfile import read_json_object
from .manifest import merge_checked

PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"
#: Preset kinds and the base preset every file of that kind updates.
BASES = {"scenes": "paper", "damage": "paper", "cardboard": "brown_corrugated"}
KINDS = tuple(BASES)


def _read(path: Path) -> dict:
    return read_json_object(path, "preset")


def shipped(kind: str) -> list[str]:
    return sorted(p.stem for p in (PRESETS_DIR / kind).glob("*.json"))


#: User presets are named ``user:NAME``; they live in ``$PARCEL3D_USER_PRESETS/<kind>/NAME.json``
#: (the add-on's user folder, which the GUI passes to the farm jobs it starts).
USER_PREFIX = "user:"
USER_PRESETS_ENV = "PARCEL3D_USER_PRESETS"


def user_preset_dir(kind: str) -> Path | None:
    root = os.environ.get(USER_PRESETS_ENV)
    return Path(root) / kind if root else None


def preset_path(kind: str, name_or_path: str) -> Path:
    if name_or_path.startswith(USER_PREFIX):
        folder = user_preset_dir(kind)
        if folder is None:
            raise ConfigError(None, f"{kind} preset {name_or_path!r}: set {USER_PRESETS_ENV} to the folder of user "
                                    "presets (the add-on's preferences show it)")
        path = folder / f"{name_or_path[len(USER_PREFIX):]}.json"
        if not path.is_file():
            raise ConfigError(path, f"no such user {kind} preset")
        return path
    candidate = Path(name_or_path)
    if candidate.suffix == ".json" or os.sep in name_or_path:
        return candidate
    path = PRESETS_DIR / kind / f"{name_or_path}.json"
    if not path.is_file():
        raise ConfigError(None, f"unknown {kind} preset {name_or_path!r} (shipped: {', '.join(shipped(kind))})")
    return path


def load_preset(kind: str, name_or_path: str) -> dict:
    """The base preset of ``kind`` (the paper's) updated by the named (or given) preset file."""
    if kind not in KINDS:
        raise ConfigError(None, f"unknown preset kind {kind!r}")
    base_path = PRESETS_DIR / kind / f"{BASES[kind]}.json"
    base = _read(base_path)
    path = preset_path(kind, name_or_path)
    if path.resolve() != base_path.resolve():
        merged = copy.deepcopy(base)
        merge_checked(merged, _read(path), str(path))
        base = merged
    base["_name"] = path.stem
    return base
