"""Where ``view`` may write its recording, and one-line messages for OS errors (``view`` and ``export``).

Nothing here imports an optional package: ``--out`` is checked before Rerun is imported, so a bad
path is one line whether or not the SDK is installed.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from parcel3d.core.errors import Parcel3DError

SUFFIX = ".rrd"


class OutputError(Parcel3DError):
    """``--out`` names something the command must not write."""


def nearest_existing(path: Path) -> Path:
    """The nearest of ``path``'s parents that exists (``path`` itself excluded)."""
    parent = Path(os.path.abspath(path)).parent
    while not os.path.lexists(parent) and parent != parent.parent:
        parent = parent.parent
    return parent


def check_parent(path: Path, what: str) -> None:
    """``path``'s folder exists or can be made: its nearest existing parent is a writable folder."""
    parent = nearest_existing(path)
    if not parent.is_dir():
        raise OutputError(path, f"{what} cannot be made: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(path, f"{what} cannot be made: {parent} is not writable")


def published_files(release: Path) -> set[Path]:
    """The resolved paths of the files the release's ``SHA256SUMS`` lists (empty when unpublished)."""
    from ..release.verify import read_sha256sums

    listed, _ = read_sha256sums(release)
    root = Path(release)
    out = set()
    for rel in listed:
        try:
            out.add((root / rel).resolve())
        except (OSError, RuntimeError, ValueError):
            continue
    return out


def check_recording(out, release: Path) -> Path:
    """``--out`` of ``view``: a file name ending in ``.rrd`` that is not a folder, not an existing link,
    FIFO or device, not a file the release publishes (listed in its SHA256SUMS) and whose folder can be
    made. OutputError (one line naming ``out``) otherwise; returns ``out`` as a Path."""
    out = Path(out)
    if not out.name or out.suffix.lower() != SUFFIX:
        raise OutputError(out, f"--out must name a recording file ending in {SUFFIX} (e.g. view.rrd)")
    if os.path.lexists(out):
        st = os.lstat(out)
        if stat.S_ISDIR(st.st_mode) or out.is_dir():
            raise OutputError(out, f"--out is a folder: name a file in it, e.g. {out / 'view.rrd'}")
        if not stat.S_ISREG(st.st_mode):
            raise OutputError(out, "--out exists and is not a regular file (a link, FIFO or device): "
                                   "choose another name")
    if out.resolve() in published_files(release):
        raise OutputError(out, "--out is a published file of the release (listed in its SHA256SUMS): "
                               "choose another name")
    check_parent(out, "--out")
    return out
