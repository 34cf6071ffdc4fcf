"""Equirectangular environment maps (.hdr / .exr) outside Blender: find, read and measure them.

Layouts seen in the wild, both read as they come:

- **Poly Haven** (polyhaven.com, CC0): flat folders of ``<asset>_<N>k.hdr`` and/or ``<asset>_<N>k.exr``
  (N = 1, 2, 4, 8, 16; 2:1, e.g. 8192x4096 for 8k); the .hdr are RLE RGBE, the .exr half-float RGB.
  The same asset at several resolutions or in both formats is one panorama: :func:`list_panoramas`
  keeps the largest (the .exr when both have it), so one asset never lands in two splits.
- **Laval Indoor HDR** (indoor.hdrdb.com, research licence): one float EXR per panorama (RGB,
  7768x3884 as captured, or 2048x1024 in the warped/cropped training variants), sometimes in
  sub-folders; every file is its own panorama.

Anything else of that kind works too: any folder (searched recursively) of 2:1 ``.hdr``/``.exr``
files at any resolution.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from ..io import exr, hdr
from ..errors import Parcel3DError

SUFFIXES = (".hdr", ".exr")
#: An equirectangular panorama is twice as wide as high (allowing one pixel of rounding).
ASPECT_TOL_PX = 1
_POLYHAVEN = re.compile(r"^(?P<asset>.+)_(?P<k>\d+)k$", re.IGNORECASE)
#: Rec. 709 luminance weights of linear RGB.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722], np.float32)


def asset_name(path: os.PathLike | str) -> tuple[str, int]:
    """(asset, resolution in k or 0) of a file: ``abandoned_garage_4k.exr`` -> ``('abandoned_garage', 4)``."""
    stem = Path(path).stem
    m = _POLYHAVEN.match(stem)
    return (m["asset"], int(m["k"])) if m else (stem, 0)


def list_panoramas(paths, recursive: bool = True) -> list[str]:
    """Panorama files under ``paths`` (files or folders), one per asset, sorted.

    Folders are searched recursively (hidden entries skipped); of Poly Haven's resolutions and
    formats of one asset (same folder) the largest is kept, ``.exr`` before ``.hdr``. A path that
    does not exist raises :class:`Parcel3DError`.
    """
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            walk = p.rglob("*") if recursive else p.iterdir()
            found += [f for f in walk if f.is_file() and f.suffix.lower() in SUFFIXES
                      and not any(part.startswith(".") for part in f.relative_to(p).parts)]
        elif p.is_file():
            if p.suffix.lower() not in SUFFIXES:
                raise Parcel3DError(p, f"is not an environment map ({' or '.join(sorted(SUFFIXES))} file)")
            found.append(p)
        elif p.exists():
            raise Parcel3DError(p, "environment map path is neither a file nor a folder (a FIFO or a device?)")
        else:
            raise Parcel3DError(p, "environment map path does not exist")
    best: dict[tuple[str, str], Path] = {}
    for f in found:
        asset, k = asset_name(f)
        key = (str(f.parent), asset.lower())
        rank = (k, f.suffix.lower() == ".exr")
        if key not in best or rank > (asset_name(best[key])[1], best[key].suffix.lower() == ".exr"):
            best[key] = f
    return sorted(str(f) for f in best.values())


def _exr_rgb(path: Path) -> np.ndarray:
    channels = exr.read_channels(path)
    for prefix in [""] + sorted({k.rsplit(".", 1)[0] + "." for k in channels if "." in k}):
        for name in ("RGBA", "RGB"):
            if prefix + name in channels:
                a = channels[prefix + name]
                return np.asarray(a[..., :3], np.float32)
        if all(prefix + c in channels for c in "RGB"):
            return np.stack([np.asarray(channels[prefix + c], np.float32) for c in "RGB"], axis=-1)
        if prefix + "Y" in channels:
            return np.repeat(np.asarray(channels[prefix + "Y"], np.float32)[..., None], 3, axis=-1)
    raise Parcel3DError(path, f"EXR has no RGB (or Y) channels (has {sorted(channels)})")


def read_panorama(path: os.PathLike | str, equirect: bool = True) -> np.ndarray:
    """A panorama as (h, w, 3) float32 linear RGB, top row first.

    ``.hdr`` through :mod:`.hdr`, ``.exr`` through OpenEXR (RGB, RGBA, a layer's RGB, or Y). With
    ``equirect`` the image must be 2:1. Unreadable, truncated, corrupt or non-finite files raise a
    one-line :class:`Parcel3DError` naming the file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".hdr":
        img = hdr.read_hdr(path)
    elif suffix == ".exr":
        img = _exr_rgb(path)
    else:
        raise Parcel3DError(path, f"not an environment map (suffix {suffix or 'none'}, expected .hdr or .exr)")
    if img.ndim != 3 or img.shape[2] != 3 or min(img.shape[:2]) < 1:
        raise Parcel3DError(path, f"not an RGB image (shape {img.shape})")
    h, w = img.shape[:2]
    if equirect and abs(w - 2 * h) > ASPECT_TOL_PX:
        raise Parcel3DError(path, f"{w}x{h} is not an equirectangular panorama (width must be twice the height)")
    if not np.isfinite(img).all():
        raise Parcel3DError(path, f"{int((~np.isfinite(img)).sum())} pixel values are NaN or infinite")
    return img


def mean_luminance(img: np.ndarray) -> float:
    """Solid-angle weighted mean Rec. 709 luminance of an equirectangular (h, w, 3) map.

    Row ``i`` covers polar angles around ``theta = pi * (i + 0.5) / h``; its pixels' solid angle is
    proportional to ``sin(theta)``, so a map that is 1 everywhere gives 1.
    """
    h = img.shape[0]
    weights = np.sin(np.pi * (np.arange(h) + 0.5) / h)
    rows = (np.asarray(img, np.float32) @ LUMINANCE).mean(axis=1)
    return float((rows * weights).sum() / weights.sum())
