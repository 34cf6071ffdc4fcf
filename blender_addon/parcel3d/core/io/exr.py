"""Float images through OpenEXR: single-channel depth files and multilayer render outputs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import OpenEXR

from .atomic import WriteError
from ..errors import Parcel3DError

#: Cycles writes this for "no hit" in its depth pass; anything at or above it is background.
BACKGROUND_DEPTH = 1e9


def write_depth(path: os.PathLike | str, depth: np.ndarray) -> None:
    """Write (h, w) float32 z-depth as channel ``Z`` (+inf = background), atomically."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}.exr")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    try:
        with OpenEXR.File(header, {"Z": np.ascontiguousarray(depth, dtype=np.float32)}) as f:
            f.write(str(tmp))
        os.replace(tmp, path)
    except Exception as exc:  # OpenEXR raises RuntimeError/OSError with varying text (a full disk among them)
        raise WriteError(path, f"cannot write: {' '.join(str(exc).split()) or type(exc).__name__}") from None
    finally:
        if tmp.exists():
            tmp.unlink()


#: Header attributes a renderer adds that vary from run to run (Cycles' render and sync times):
#: dropped so the same render gives the same bytes, and so the same content hash.
VOLATILE_PREFIXES = ("cycles.",)


def strip_volatile_metadata(path: os.PathLike | str) -> None:
    """Rewrite a single-part EXR without the attributes of :data:`VOLATILE_PREFIXES`, pixels,
    channels and compression unchanged (in place, atomically)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}.exr")
    try:
        with OpenEXR.File(str(path)) as f:
            header = {k: v for k, v in f.header().items() if not k.startswith(VOLATILE_PREFIXES)}
            channels = {name: np.array(c.pixels) for name, c in f.channels().items()}
        with OpenEXR.File(header, channels) as out:
            out.write(str(tmp))
        os.replace(tmp, path)
    except Exception as exc:  # OpenEXR raises RuntimeError/OSError with varying text
        raise WriteError(path, f"cannot rewrite EXR: {' '.join(str(exc).split()) or type(exc).__name__}") from None
    finally:
        if tmp.exists():
            tmp.unlink()


def read_channels(path: os.PathLike | str) -> dict[str, np.ndarray]:
    """Every channel of every part of an EXR, by full name (``Layer.Pass.Channel``)."""
    try:
        with OpenEXR.File(str(path)) as f:
            out = {}
            for part in f.parts:
                for name, channel in part.channels.items():
                    out[name] = np.array(channel.pixels)
            return out
    except Exception as exc:  # OpenEXR raises RuntimeError/OSError with varying text
        raise Parcel3DError(path, f"cannot read EXR: {' '.join(str(exc).split())}") from None


def read_depth(path: os.PathLike | str) -> np.ndarray:
    channels = read_channels(path)
    if "Z" not in channels:
        raise Parcel3DError(path, f"no 'Z' channel (has {sorted(channels)})")
    return channels["Z"].astype(np.float32)
