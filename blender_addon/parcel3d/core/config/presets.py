"""Shipped JSON presets (read-only) and user presets, strictly validated against the defaults.

A preset file states only what it changes from the paper preset of its kind; unknown keys and
wrong types are errors naming the key and the file (the manifest's rules, shared code).
"""

from __future__ import annotations

import copy
import os
from pathlib import Path

from ..errors import ConfigError
from ..io.jsonfile import read_json_object
from .manifest import merge_checked
from ..names import check_preset_name, inside

PRESETS_DIR = Path(__file__).resolve().parents[2] / "presets"
#: Preset kinds and the base preset every file of that kind updates.
BASES = {"scenes": "paper", "damage": "paper", "cardboard": "brown_corrugated"}
KINDS = tuple(BASES)


BASE_CACHE: dict[str, dict] = {}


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


def preset_path(kind: str, name_or_path: str, allow_file: bool = False) -> Path:
    """The file of a preset: a shipped name, ``user:NAME``, or (``allow_file``: a path the user gave
    on the command line) a ``.json`` file. Names can never lead outside their preset folder."""
    if name_or_path.startswith(USER_PREFIX):
        folder = user_preset_dir(kind)
        if folder is None:
            raise ConfigError(None, f"{kind} preset {name_or_path!r}: set {USER_PRESETS_ENV} to the folder of user "
                                    "presets (the add-on's preferences show it)")
        name = check_preset_name(name_or_path[len(USER_PREFIX):], f"user {kind} preset name")
        path = inside(folder, f"{name}.json", f"user {kind} preset")
        if not path.is_file():
            raise ConfigError(path, f"no such user {kind} preset")
        return path
    candidate = Path(name_or_path)
    if allow_file and (candidate.suffix == ".json" or os.sep in name_or_path or "/" in name_or_path):
        return candidate
    check_preset_name(name_or_path, f"{kind} preset name")
    path = PRESETS_DIR / kind / f"{name_or_path}.json"
    if not path.is_file():
        raise ConfigError(None, f"unknown {kind} preset {name_or_path!r} (shipped: {', '.join(shipped(kind))})")
    return path


def load_preset(kind: str, name_or_path: str, allow_file: bool = False) -> dict:
    """The base preset of ``kind`` (the paper's) updated by the named (or given) preset file,
    every value checked against :mod:`preset_limits`."""
    from .preset_limits import BY_KIND, check_pairs

    if kind not in KINDS:
        raise ConfigError(None, f"unknown preset kind {kind!r}")
    base_path = PRESETS_DIR / kind / f"{BASES[kind]}.json"
    if kind not in BASE_CACHE:
        BASE_CACHE[kind] = _read(base_path)
    base = copy.deepcopy(BASE_CACHE[kind])
    path = preset_path(kind, name_or_path, allow_file)
    if path.resolve() != base_path.resolve():
        merge_checked(base, _read(path), str(path), BY_KIND[kind])
        check_pairs(kind, base, str(path))
    base["_name"] = path.stem
    return base
