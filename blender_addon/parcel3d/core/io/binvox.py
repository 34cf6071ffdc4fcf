"""binvox occupancy grids (https://www.patrickmin.com/binvox/binvox.html), read and written in numpy.

File layout: an ASCII header ``#binvox 1``, ``dim D0 D1 D2``, ``translate tx ty tz``,
``scale s``, ``data``, then run-length pairs of bytes ``(value, count)`` with count 1..255.
The voxels are stored with x slowest, then z, then y fastest (binvox's "xzy" order), and voxel
``(i, j, k)`` (x, y, z) has its centre at ``translate + scale * ((i, j, k) + 0.5) / dim``: the
grid spans the cube ``[translate, translate + scale]``. Grids are cubic (``dim D D D``), as the
binvox tool writes them. This is what ``binvox`` itself,
``binvox_rw.py`` and Mesh R-CNN's readers assume.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import Parcel3DError

MAX_RUN = 255


@dataclass(frozen=True)
class Voxels:
    """A binvox grid.

    Attributes
    ----------
    grid : (D0, D1, D2) bool, indexed [x, y, z]
    translate : (3,) float, the grid's minimum corner
    scale : float, the cube's edge length (all axes)
    """

    grid: np.ndarray
    translate: np.ndarray
    scale: float

    @property
    def dims(self) -> tuple[int, int, int]:
        return tuple(int(d) for d in self.grid.shape)

    def centres(self, axis: int) -> np.ndarray:
        """(D_axis,) float: voxel centre coordinates along one axis."""
        n = self.grid.shape[axis]
        return self.translate[axis] + self.scale * (np.arange(n) + 0.5) / n


def encode(grid: np.ndarray, translate, scale: float) -> bytes:
    """binvox bytes of a (D0, D1, D2) bool grid indexed [x, y, z]."""
    grid = np.asarray(grid, bool)
    if grid.ndim != 3 or len(set(grid.shape)) != 1:
        raise ValueError(f"binvox grids are cubic, got shape {grid.shape}")
    flat = np.transpose(grid, (0, 2, 1)).ravel().astype(np.uint8)  # x slowest, z, y fastest
    change = np.flatnonzero(np.diff(flat)) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [flat.size]]))
    values = flat[starts]
    pairs = []
    for value, length in zip(values.tolist(), lengths.tolist()):
        while length > 0:
            run = min(MAX_RUN, length)
            pairs += (value, run)
            length -= run
    t = [float(x) for x in translate]
    header = (f"#binvox 1\ndim {grid.shape[0]} {grid.shape[1]} {grid.shape[2]}\n"
              f"translate {t[0]:.9g} {t[1]:.9g} {t[2]:.9g}\nscale {float(scale):.9g}\ndata\n")
    return header.encode("ascii") + bytes(pairs)


def decode(data: bytes, path: os.PathLike | str = "binvox") -> Voxels:
    """Parse binvox bytes; a malformed file raises a one-line :class:`Parcel3DError` naming ``path``."""
    fields: dict[str, list[str]] = {}
    pos = 0
    for expected in ("#binvox", "dim", "translate", "scale", "data"):
        while True:
            end = data.find(b"\n", pos)
            if end < 0:
                raise Parcel3DError(path, f"binvox header ends before its '{expected}' line")
            line = data[pos:end].decode("ascii", "replace").strip()
            pos = end + 1
            if line and not (line.startswith("#") and expected != "#binvox"):
                break  # comment lines (e.g. trimesh's "# generated in ...") are skipped
        key, *values = line.split()
        if key != expected:
            raise Parcel3DError(path, f"binvox header has {key!r} where {expected!r} belongs")
        fields[key] = values
    try:
        dims = tuple(int(v) for v in fields["dim"])
        translate = np.array([float(v) for v in fields["translate"]])
        scale = float(fields["scale"][0])
    except (ValueError, IndexError):
        raise Parcel3DError(path, "binvox header has a malformed dim, translate or scale line") from None
    if len(dims) != 3 or min(dims) < 1 or len(set(dims)) != 1 or translate.shape != (3,) or not np.isfinite(translate).all() \
            or not np.isfinite(scale) or scale <= 0:
        raise Parcel3DError(path, f"binvox header is out of range (dim {dims}, translate {translate.tolist()}, "
                                  f"scale {scale})")
    raw = np.frombuffer(data, dtype=np.uint8, offset=pos)
    if raw.size % 2:
        raise Parcel3DError(path, "binvox data is truncated (odd number of run-length bytes)")
    values, counts = raw[0::2], raw[1::2]
    if (values > 1).any() or (counts == 0).any():
        raise Parcel3DError(path, "binvox data is corrupt (run value not 0/1 or a zero-length run)")
    total = int(counts.sum(dtype=np.int64))
    if total != int(np.prod(dims)):
        raise Parcel3DError(path, f"binvox data holds {total} voxels, the header says {int(np.prod(dims))}")
    flat = np.repeat(values.astype(bool), counts)
    grid = flat.reshape(dims).transpose(0, 2, 1)  # stored x, z, y -> [x, y, z] (cubic: dims are equal)
    return Voxels(np.ascontiguousarray(grid), translate, scale)


def read(path: os.PathLike | str) -> Voxels:
    """Read a binvox file (one-line :class:`Parcel3DError` naming the file when unreadable or malformed)."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise Parcel3DError(path, f"cannot read binvox: {exc.strerror or exc}") from None
    return decode(data, path)
