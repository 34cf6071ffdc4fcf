"""The deformation colour ramp shared by the pictures and the add-on's vertex colours (no matplotlib).

A diverging blue - white - red ramp (ColorBrewer RdBu, reversed): blue = bulge (outwards), white =
no deformation, red = dent (inwards).
"""

from __future__ import annotations

import numpy as np

#: ColorBrewer RdBu (11 classes), reversed: from deep blue to deep red, white in the middle.
RAMP = np.array([
    [5, 48, 97], [33, 102, 172], [67, 147, 195], [146, 197, 222], [209, 229, 240], [247, 247, 247],
    [253, 219, 199], [244, 165, 130], [214, 96, 77], [178, 24, 43], [103, 0, 31]], float) / 255.0


def deformation_colours(values: np.ndarray, vmax: float) -> np.ndarray:
    """(n, 3) float sRGB in [0, 1] of (n,) values mapped from [-vmax, vmax] onto the ramp."""
    t = np.clip(0.5 + 0.5 * np.asarray(values, float) / vmax, 0.0, 1.0) if vmax > 0 else \
        np.full(np.shape(values), 0.5)
    x = t * (len(RAMP) - 1)
    i = np.minimum(np.floor(x).astype(int), len(RAMP) - 2)
    f = (x - i)[..., None]
    return (1 - f) * RAMP[i] + f * RAMP[i + 1]


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB [0, 1] -> linear (for Blender's float colour attributes)."""
    c = np.asarray(c, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
