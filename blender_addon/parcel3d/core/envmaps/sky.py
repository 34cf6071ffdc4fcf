"""The procedural studio sky (used when a release has no env maps): its definition and its exposure.

The Blender side (``bl/scene.py``) builds the sky from these constants; the planner uses the same
ones to bound how bright the sky and sun can make a parcel, so an image without env maps is
exposed as carefully as one with (``exposure_scale``).
"""

from __future__ import annotations

import functools

import numpy as np

#: Colour ramp over the view direction's z: (position, linear RGB); constant beyond the ends.
SKY_RAMP = ((0.45, (0.28, 0.26, 0.24)), (0.75, (0.62, 0.72, 0.85)))

#: Sun irradiance (W/m^2 in Blender's units) per unit environment strength; angular diameter (deg).
SUN_IRRADIANCE = 3.0
SUN_ANGLE_DEG = 3.0

#: Albedo of the whitest parcel surface we expect (a white mailer, a white label) and the linear
#: radiance it may reach facing the sun at the preset's strongest strength (1.0 = white under the
#: Standard view transform; below it, so sensor noise and specular highlights keep some room).
WHITE_ALBEDO = 0.9
SURFACE_WHITE = 0.9

#: Directions of the numerical sky integral (a fixed Fibonacci sphere: deterministic).
_SAMPLES = 4096


def sky_radiance(z: np.ndarray) -> np.ndarray:
    """Linear RGB radiance per unit strength of the sky for view directions with height ``z``
    ((n,) float in [-1, 1]) -> (n, 3) float."""
    (p0, c0), (p1, c1) = SKY_RAMP
    t = np.clip((np.asarray(z, float) - p0) / (p1 - p0), 0.0, 1.0)[:, None]
    return (1.0 - t) * np.asarray(c0) + t * np.asarray(c1)


@functools.cache
def _directions() -> np.ndarray:
    """(_SAMPLES, 3) float unit vectors, computed once (every planned studio-sky scene uses them)."""
    i = np.arange(_SAMPLES) + 0.5
    z = 1.0 - 2.0 * i / _SAMPLES
    phi = np.pi * (1.0 + 5.0 ** 0.5) * i
    r = np.sqrt(1.0 - z * z)
    d = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    d.flags.writeable = False
    return d


def white_radiance(sun_elevation_deg: float) -> float:
    """Brightest channel of the radiance (per unit strength) of a white Lambertian patch (albedo 1)
    facing the sun: sun plus the sky it sees, the worst case of any surface in the scene."""
    el = np.radians(float(sun_elevation_deg))
    normal = np.array([np.cos(el), 0.0, np.sin(el)])  # the sky is symmetric about z: azimuth is free
    d = _directions()
    cos = np.clip(d @ normal, 0.0, None)
    sky = (sky_radiance(d[:, 2]) * cos[:, None]).sum(axis=0) * (4.0 * np.pi / _SAMPLES)  # irradiance (3,)
    return float(np.max((sky + SUN_IRRADIANCE) / np.pi))


def exposure_scale(sun_elevation_deg: float, strongest: float) -> float:
    """The factor (<= 1) on the sampled strength that keeps a :data:`WHITE_ALBEDO` surface facing the
    sun at or below :data:`SURFACE_WHITE` at the preset's strongest strength ``strongest``."""
    worst = WHITE_ALBEDO * white_radiance(sun_elevation_deg) * float(strongest)
    return min(1.0, SURFACE_WHITE / worst)
