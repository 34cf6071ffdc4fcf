"""Environment map files (equirectangular ``.hdr`` / ``.exr``): checked when a plan takes them in,
so a broken map is one line at planning instead of a failure in every scene that uses it."""

from __future__ import annotations

import os
import re

from .errors import Parcel3DError
from .safeio import check_regular, open_regular

SUFFIXES = (".hdr", ".exr")
_RESOLUTION = re.compile(rb"^([-+])Y (\d+) ([-+])X (\d+)$")


def hdr_size(path: os.PathLike | str) -> tuple[int, int]:
    """(width, height) from a Radiance header; Parcel3DError naming the file when it is not one."""
    with open_regular(path, what="environment map") as fh:
        head = fh.read(65536)
    if not (head.startswith(b"#?RADIANCE") or head.startswith(b"#?RGBE")):
        raise Parcel3DError(path, "is not a Radiance HDR file (no '#?RADIANCE' header)")
    lines = head.split(b"\n")
    for i, line in enumerate(lines[1:], 1):
        if line == b"":  # the blank line ends the header; the resolution line follows
            m = _RESOLUTION.match(lines[i + 1]) if i + 1 < len(lines) else None
            if not m:
                raise Parcel3DError(path, "Radiance HDR header has no resolution line ('-Y h +X w')")
            return int(m.group(4)), int(m.group(2))
    raise Parcel3DError(path, "Radiance HDR header does not end")


def exr_size(path: os.PathLike | str) -> tuple[int, int]:
    """(width, height) of an EXR whose pixels all decode."""
    import OpenEXR

    check_regular(path, what="environment map")
    try:
        with OpenEXR.File(str(path)) as f:
            part = f.parts[0]
            channels = part.channels
            if not channels:
                raise Parcel3DError(path, "EXR has no channels")
            shape = next(iter(channels.values())).pixels.shape  # reading pixels decodes every tile
    except Parcel3DError:
        raise
    except Exception as exc:
        raise Parcel3DError(path, f"cannot read EXR: {' '.join(str(exc).split()) or type(exc).__name__}") from None
    return int(shape[1]), int(shape[0])


def env_size(path: os.PathLike | str) -> tuple[int, int]:
    """(width, height) of an environment map; 2:1 panoramas are expected but any size is taken."""
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix == ".hdr":
        w, h = hdr_size(path)
    elif suffix == ".exr":
        w, h = exr_size(path)
    else:
        raise Parcel3DError(path, f"environment maps must be {' or '.join(SUFFIXES)}")
    if w < 2 or h < 1:
        raise Parcel3DError(path, f"environment map is {w}x{h}")
    return w, h
