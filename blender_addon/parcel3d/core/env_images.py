"""Environment map files (equirectangular ``.hdr`` / ``.exr``): checked when a plan takes them in,
so a broken map is one line at planning instead of a failure in every scene that uses it."""

from __future__ import annotations

import os
import re

import numpy as np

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


#: Rows and columns a map is reduced to before its luminance is averaged (a mean needs no more).
LUMINANCE_SIZE = (256, 512)


def mean_luminance(rgb: np.ndarray) -> float:
    """Solid-angle weighted mean luminance of an equirectangular (h, w, 3) float image: each row
    weighs by cos(latitude), as the sphere it covers."""
    rgb = np.asarray(rgb, dtype=np.float64)[..., :3]
    h = rgb.shape[0]
    lat = (0.5 - (np.arange(h) + 0.5) / h) * np.pi
    y = rgb @ np.array([0.2126, 0.7152, 0.0722])
    y = np.where(np.isfinite(y), np.maximum(y, 0.0), 0.0)
    w = np.cos(lat)[:, None] * np.ones_like(y)
    return float((y * w).sum() / w.sum())


def _exr_rgb(path) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        channels = {name: np.asarray(c.pixels) for name, c in f.parts[0].channels.items()}
    for name in ("RGBA", "RGB"):
        if name in channels and channels[name].ndim == 3:
            return channels[name][..., :3]
    if all(c in channels for c in "RGB"):
        return np.stack([channels[c] for c in "RGB"], axis=-1)
    if len(channels) == 1:  # a grey map
        (only,) = channels.values()
        return np.repeat(np.asarray(only)[..., None], 3, axis=-1)
    raise Parcel3DError(path, f"EXR has no RGB channels ({', '.join(sorted(channels))})")


def env_luminance(path: os.PathLike | str) -> float | None:
    """The map's solid-angle weighted mean luminance (None when it cannot be decoded here)."""
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix == ".exr":
        try:
            rgb = _exr_rgb(path)
        except Parcel3DError:
            raise
        except Exception as exc:
            raise Parcel3DError(path, f"cannot read EXR: {' '.join(str(exc).split()) or type(exc).__name__}") \
                from None
    else:
        return None
    step_y = max(1, rgb.shape[0] // LUMINANCE_SIZE[0])
    step_x = max(1, rgb.shape[1] // LUMINANCE_SIZE[1])
    return mean_luminance(rgb[::step_y, ::step_x])
