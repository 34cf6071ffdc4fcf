"""Environment map files (equirectangular ``.hdr`` / ``.exr``) checked when a plan takes them in: a
broken map is one line at planning instead of a failure in every scene that uses it.

Decoding is :mod:`.panorama`'s (our Radiance reader, OpenEXR); this module adds the file checks
(a regular file within the size limit) and the measurements the planner keeps per map.
"""

from __future__ import annotations

import os

import numpy as np

from . import panorama
from ..io.safeio import check_regular

SUFFIXES = panorama.SUFFIXES
#: Rows and columns a map is reduced to before its luminance is averaged (a mean needs no more).
LUMINANCE_SIZE = (256, 512)


def measure_envmap(path: os.PathLike | str) -> tuple[tuple[int, int], float, float]:
    """((width, height), solid-angle weighted mean luminance, :func:`background_p95`) of a map whose
    every pixel decodes.

    Raises a one-line :class:`Parcel3DError` naming the file when it is not a regular file, is
    truncated or corrupt, is not 2:1, or holds NaN / infinite values.
    """
    check_regular(path, what="environment map")
    rgb = panorama.read_panorama(path)  # refuses other suffixes, truncation, non-2:1, NaN
    h, w = rgb.shape[:2]
    small = _subsample(rgb)
    return (w, h), mean_luminance(small), background_p95(small)


def _subsample(rgb: np.ndarray) -> np.ndarray:
    """A regular subsample of at most :data:`LUMINANCE_SIZE` pixels, negatives clipped (a mean or a
    percentile needs no more)."""
    step_y = max(1, rgb.shape[0] // LUMINANCE_SIZE[0])
    step_x = max(1, rgb.shape[1] // LUMINANCE_SIZE[1])
    return np.maximum(rgb[::step_y, ::step_x], 0.0)


#: The band of a panorama a parcel camera sees behind its target: from the nadir up to this many
#: degrees above the horizon (cameras look down on parcels from 15-60 degrees of elevation).
BACKGROUND_UP_TO_DEG = 22.5


def background_p95(rgb: np.ndarray) -> float:
    """95th percentile of the luminance of the background band (:data:`BACKGROUND_UP_TO_DEG`) of an
    equirectangular (h, w, 3) image: how bright the brightest part of what the camera sees is, which
    a map's mean (dominated by a sun or lamps) does not tell."""
    small = _subsample(rgb)
    h = small.shape[0]
    top = int(round(h * (0.5 - BACKGROUND_UP_TO_DEG / 180.0)))
    return float(np.percentile(small[top:] @ panorama.LUMINANCE, 95))


def mean_luminance(rgb: np.ndarray) -> float:
    """Solid-angle weighted mean luminance of an equirectangular (h, w, 3) float image, measured on a
    regular subsample of at most :data:`LUMINANCE_SIZE` pixels (rows weigh by the sphere they cover)."""
    return panorama.mean_luminance(_subsample(rgb))
