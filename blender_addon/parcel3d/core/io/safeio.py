"""Reading files defensively: regular files only, size limits before reading, one-line errors.

A FIFO named ``model.obj`` would block a reader forever and a link to ``/dev/zero`` would grow
memory without bound, so every reader of user-supplied files checks what it opens first.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from ..errors import Parcel3DError
from ..tolerances import MAX_FILE_BYTES


def check_regular(path: os.PathLike | str, *, max_bytes: int | None = None, what: str = "file") -> int:
    """The size of ``path`` if it is a regular file within ``max_bytes``; Parcel3DError otherwise."""
    try:
        st = os.stat(path)  # follows links: a link to a device is a device
    except OSError as exc:
        raise Parcel3DError(path, f"cannot read {what}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode) else \
            "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "not a regular file"
        raise Parcel3DError(path, f"{what} is {kind}, not a regular file")
    limit = MAX_FILE_BYTES if max_bytes is None else max_bytes
    if st.st_size > limit:
        raise Parcel3DError(path, f"{what} is {st.st_size / 2**20:.0f} MiB, over the {limit / 2**20:.0f} MiB limit")
    return st.st_size


def open_regular(path: os.PathLike | str, *, max_bytes: int | None = None, what: str = "file"):
    """A binary file handle of a checked regular file. ``O_NONBLOCK`` keeps a FIFO swapped in
    between the check and the open from blocking."""
    check_regular(path, max_bytes=max_bytes, what=what)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError as exc:
        raise Parcel3DError(path, f"cannot read {what}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise Parcel3DError(path, f"{what} is not a regular file")
    return os.fdopen(fd, "rb")


def read_bytes(path: os.PathLike | str, *, max_bytes: int | None = None, what: str = "file") -> bytes:
    with open_regular(path, max_bytes=max_bytes, what=what) as fh:
        return fh.read()


def read_text(path: os.PathLike | str, *, max_bytes: int | None = None, what: str = "file") -> str:
    """UTF-8 text; a byte that is not UTF-8 is a one-line error naming its offset."""
    data = read_bytes(path, max_bytes=max_bytes, what=what)
    return decode_utf8(data, path, what)


def decode_utf8(data: bytes, path, what: str = "file") -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise Parcel3DError(path, f"{what} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                                  f"{exc.start})") from None


def is_inside(path: os.PathLike | str, root: os.PathLike | str) -> bool:
    """Whether ``path`` (links resolved) lies inside ``root``."""
    try:
        Path(path).resolve().relative_to(Path(root).resolve())
    except ValueError:
        return False
    return True


def picture_problem(exc: Exception) -> str:
    """What Pillow's failure to read a picture means, in words (not its repr of a file handle)."""
    text = " ".join(str(exc).split())
    if "cannot identify image file" in text:
        return "cannot read the image: not a picture Pillow can decode"
    return f"cannot read the image: {text or type(exc).__name__}"
