"""Occupancy grids: parity voxelisation of closed triangle meshes, and of boxes analytically.

A voxel is occupied when its centre is inside the solid: rays along +z through every column of
voxel centres cross the surface; the parity of the crossings below a centre decides. The grid is
offset by a fraction of a cell (``tolerances.VOXEL_GRID_JITTER``) so that centres never lie on
axis-aligned planes such as a box's faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import tolerances as tol

#: (triangle, column) pairs evaluated per vectorised batch (bounds memory).
BATCH_PAIRS = 500_000


@dataclass(frozen=True)
class Grid:
    """Voxel centres ``origin + (index + 0.5) * pitch``; ``shape`` cells along x, y, z."""

    origin: np.ndarray
    pitch: float
    shape: tuple

    def centres(self, axis: int) -> np.ndarray:
        return self.origin[axis] + (np.arange(self.shape[axis]) + 0.5) * self.pitch


def grid_around(lo: np.ndarray, hi: np.ndarray, pitch: float) -> Grid:
    """A grid of cubic cells covering [lo, hi] ((3,) float each) with a one-cell margin."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    origin = lo - pitch * (1.0 + np.asarray(tol.VOXEL_GRID_JITTER))
    shape = tuple(int(n) for n in np.ceil((hi - origin) / pitch + 1.0))
    return Grid(origin=origin, pitch=float(pitch), shape=shape)


def voxelize_box(extents, grid: Grid) -> np.ndarray:
    """(nx, ny, nz) bool: centres inside the origin-centred box of ``extents`` ((3,) float)."""
    half = np.asarray(extents, float) / 2
    inside = [np.abs(grid.centres(a)) < half[a] for a in range(3)]
    return inside[0][:, None, None] & inside[1][None, :, None] & inside[2][None, None, :]


def voxelize_mesh(vertices: np.ndarray, faces: np.ndarray, grid: Grid) -> np.ndarray:
    """(nx, ny, nz) bool occupancy of a closed mesh ((n, 3) float vertices, (m, 3) int faces)."""
    tri = np.asarray(vertices, float)[np.asarray(faces)]
    nx, ny, nz = grid.shape
    xs, ys = grid.centres(0), grid.centres(1)
    counts = np.zeros((nx, ny, nz + 1), np.int32)
    p = grid.pitch
    ox, oy = grid.origin[0], grid.origin[1]
    i0 = np.clip(np.ceil((tri[:, :, 0].min(1) - ox) / p - 0.5).astype(int), 0, nx)
    i1 = np.clip(np.floor((tri[:, :, 0].max(1) - ox) / p - 0.5).astype(int) + 1, 0, nx)
    j0 = np.clip(np.ceil((tri[:, :, 1].min(1) - oy) / p - 0.5).astype(int), 0, ny)
    j1 = np.clip(np.floor((tri[:, :, 1].max(1) - oy) / p - 0.5).astype(int) + 1, 0, ny)
    n_cols = np.where((i1 > i0) & (j1 > j0), (i1 - i0) * (j1 - j0), 0)
    todo = np.nonzero(n_cols)[0]
    ends = np.cumsum(n_cols[todo])
    begin = 0
    while begin < len(todo):  # (triangle, column) pairs, whole triangles per vectorised batch
        done = int(ends[begin - 1]) if begin else 0
        stop = max(begin + 1, int(np.searchsorted(ends, done + BATCH_PAIRS, side="right")))
        ks = todo[begin:stop]
        per = n_cols[ks]
        k = np.repeat(ks, per)
        local = np.arange(len(k)) - np.repeat(np.cumsum(per) - per, per)
        width = (j1 - j0)[k]
        ii, jj = i0[k] + local // width, j0[k] + local % width
        px, py = xs[ii], ys[jj]
        a, b, c = tri[k, 0], tri[k, 1], tri[k, 2]
        det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        ok = det != 0  # vertical triangles: the rays graze them
        det = np.where(ok, det, 1.0)
        w1 = ((px - a[:, 0]) * (c[:, 1] - a[:, 1]) - (py - a[:, 1]) * (c[:, 0] - a[:, 0])) / det
        w2 = ((b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (b[:, 1] - a[:, 1]) * (px - a[:, 0])) / det
        w0 = 1.0 - w1 - w2
        hit = ok & (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        z = w0 * a[:, 2] + w1 * b[:, 2] + w2 * c[:, 2]
        first_above = np.clip(np.floor((z - grid.origin[2]) / p - 0.5).astype(int) + 1, 0, nz)
        np.add.at(counts, (ii[hit], jj[hit], first_above[hit]), 1)
        begin = stop
    return (np.cumsum(counts, axis=2)[:, :, :nz] % 2) == 1


def normalised_difference(a: np.ndarray, b: np.ndarray) -> float:
    """(|a or b| - |a and b|) / |a or b| of two bool grids of the same shape (0 when both empty)."""
    union = np.count_nonzero(a | b)
    return float((union - np.count_nonzero(a & b)) / union) if union else 0.0
