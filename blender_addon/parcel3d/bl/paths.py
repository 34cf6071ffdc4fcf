"""Where the add-on may write: the extension's user folder, never beside the add-on."""

from __future__ import annotations

import tempfile
from pathlib import Path

import bpy


def user_dir(*parts: str) -> Path:
    """``extension_path_user(...)/parts``; a temp folder when not running as an extension."""
    package = __package__.rpartition(".")[0]  # ".../parcel3d.bl" -> ".../parcel3d"
    try:
        base = Path(bpy.utils.extension_path_user(package, create=True))
    except (ValueError, RuntimeError, AttributeError):
        base = Path(tempfile.gettempdir()) / "parcel3d"
    path = base.joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path
