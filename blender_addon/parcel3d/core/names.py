"""Names that become path components, and paths that must stay inside their root.

Model names, preset names, scene ids and asset files all come from files a user (or an attacker)
can edit; none of them may point outside the folder it belongs to.
"""

from __future__ import annotations

import os
import re
from pathlib import Path, PurePosixPath

from .errors import ConfigError

SPLITS = ("train", "validation", "test")
#: One path component: no separators, no control or Windows-reserved characters, no leading dot.
_COMPONENT = re.compile(r"^(?!\.)[^/\\\x00-\x1f:*?\"<>|]{1,200}$")
#: Preset names (shipped and user presets).
_PRESET = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")
_SCENE_ID = re.compile(r"^(train|validation|test)_[0-9]{6,9}$")


def check_component(name: str, what: str, source=None) -> str:
    if not isinstance(name, str) or not _COMPONENT.match(name) or name.strip() != name:
        raise ConfigError(source, f"{what} {name!r} cannot be a file name (no '/', '\\', leading '.', control "
                                  "characters or :*?\"<>|)")
    return name


def check_preset_name(name: str, what: str = "preset name", source=None) -> str:
    if not isinstance(name, str) or not _PRESET.match(name):
        raise ConfigError(source, f"{what} {name!r} must be letters, digits, '_' or '-' (at most 64)")
    return name


def scene_id(split: str, index: int) -> str:
    return f"{split}_{index:06d}"


def check_scene_id(value: str, split: str, index: int, source=None) -> None:
    if split not in SPLITS:
        raise ConfigError(source, f"split {split!r} is not one of {', '.join(SPLITS)}")
    if not isinstance(value, str) or not _SCENE_ID.match(value) or value != scene_id(split, index):
        raise ConfigError(source, f"scene_id {value!r} must be {scene_id(split, index)!r} (split and index)")


def check_relative(rel: str, what: str, source=None) -> PurePosixPath:
    """A relative POSIX path without '..', absolute parts or drive letters."""
    p = PurePosixPath(rel) if isinstance(rel, str) else None
    if p is None or not rel or "\\" in rel or p.is_absolute() or ".." in p.parts or ":" in rel \
            or any(part.startswith(".") and part not in (".",) for part in p.parts):
        raise ConfigError(source, f"{what} {rel!r} must be a relative path inside its root")
    if any(ord(ch) < 32 or ord(ch) == 127 for ch in rel):  # a newline would break SHA256SUMS' lines
        raise ConfigError(source, f"{what} {rel!r} contains a control character")
    return p


def inside(root: os.PathLike | str, rel: str, what: str, source=None) -> Path:
    """``root / rel``, refusing anything that resolves (links included) outside ``root``."""
    p = check_relative(rel, what, source)
    root = Path(root)
    full = root.joinpath(*p.parts)
    try:
        full.resolve().relative_to(root.resolve())
    except ValueError:
        raise ConfigError(source, f"{what} {rel!r} leads outside {root}") from None
    return full
