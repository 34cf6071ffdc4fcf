"""Image comparisons shared by the benchmarks and the engine-compatibility check (pure numpy)."""

from __future__ import annotations

import numpy as np


def psnr_8bit(a: np.ndarray, b: np.ndarray) -> float:
    """Peak signal-to-noise ratio (dB) of two 8-bit images of one shape; inf when they are equal."""
    mse = float(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)
