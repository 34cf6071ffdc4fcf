"""Atomic writes: readers (and a resumed run) never see half a file or half a folder.

Every file is written to a temp name in its own folder and renamed into place. Failures such
as a full disk become one-line :class:`WriteError` naming the file.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from ..errors import Parcel3DError
from .procs import host


class WriteError(Parcel3DError):
    """A file could not be written (full disk, read-only folder, file too large)."""


def temp_suffix() -> str:
    """``<host>-<pid>``: unique among concurrent writers, even on a shared file system."""
    return f"{host()}-{os.getpid()}"


def clear_stale_temps(folder: os.PathLike | str, prefix: str) -> int:
    """Remove ``folder/<prefix><host>-<pid>*`` left by killed processes of this host (never a live
    one's, nor another host's: its pid means nothing here). Returns how many were removed."""
    import shutil

    from .procs import pid_alive

    me, removed = host(), 0
    for stale in Path(folder).glob(f"{prefix}*") if Path(folder).is_dir() else []:
        owner, _, pid = stale.name[len(prefix):].rpartition("-")
        pid = pid.split(".", 1)[0]
        if owner == me and pid.isdigit() and not pid_alive(int(pid)):
            shutil.rmtree(stale, ignore_errors=True) if stale.is_dir() else stale.unlink(missing_ok=True)
            removed += 1
    return removed


def write_bytes_atomic(path: os.PathLike | str, data: bytes) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{temp_suffix()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except OSError as exc:
        _unlink_quietly(tmp)
        raise WriteError(path, f"cannot write: {exc.strerror or exc}") from None
    except BaseException:
        _unlink_quietly(tmp)
        raise


def write_text_atomic(path: os.PathLike | str, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: os.PathLike | str, doc, *, indent: int | None = 1) -> None:
    """JSON with sorted keys and a final newline; NaN and infinities are refused."""
    write_text_atomic(path, json.dumps(doc, indent=indent, sort_keys=True, ensure_ascii=False, allow_nan=False)
                      + "\n")


def link_or_copy(src: os.PathLike | str, dst: os.PathLike | str) -> None:
    """Hard-link ``src`` to ``dst`` (same disk), else copy; atomic either way."""
    dst = Path(dst)
    tmp = dst.with_name(f".{dst.name}.tmp-{temp_suffix()}")
    try:
        dst.parent.mkdir(parents=True, exist_ok=True)
        _unlink_quietly(tmp)
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copyfile(src, tmp)
        os.replace(tmp, dst)
    except OSError as exc:
        _unlink_quietly(tmp)
        raise WriteError(dst, f"cannot write: {exc.strerror or exc}") from None


def replace_dir(tmp: Path, final: Path) -> None:
    """Move a finished temp folder into place (replacing an older one)."""
    try:
        if final.exists():
            old = final.with_name(f".{final.name}.old-{temp_suffix()}")
            os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
    except OSError as exc:
        raise WriteError(final, f"cannot write: {exc.strerror or exc}") from None


def _unlink_quietly(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass
