"""Rounding for files: the one place that decides how floats are written.

Values are rounded so that the same computation gives the same bytes on every machine
(the last bits of float math differ between BLAS builds and CPUs) and ``-0.0`` becomes ``0.0``.
"""

from __future__ import annotations

import numpy as np

#: Decimals for coordinates and matrices (nanometres in metres).
GEOMETRY = 9
#: Decimals for scores, ratios and measurements.
MEASURE = 6


def rounded(value, nd: int = GEOMETRY):
    """A float (for a scalar) or nested lists (for an array) rounded to ``nd`` decimals."""
    arr = np.round(np.asarray(value, float), nd) + 0.0
    return float(arr) if arr.ndim == 0 else arr.tolist()
