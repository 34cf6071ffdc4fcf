"""Sampling a scene's camera (pure numpy): orbit, focal length, fill, look-at jitter, roll, truncation.

Orbit around the parcel (elevation, azimuth; a damaged parcel's within a window of its impact
side), distance from the focal length and the share of the frame the parcel fills, a small
look-at jitter and a roll about the viewing axis (the paper's "small random rotations to the
lookat"); optionally the frame is shifted so a chosen fraction of the projected box falls outside.
"""

from __future__ import annotations

import numpy as np

from ..geometry.camera import focal_pixels, intrinsics, look_at, orbit_position, project, world_to_omni
from ..geometry.cuboid_frame import corners_object
from ..release.omni3d import truncation_of
from ..io.rounding import rounded

UP = np.array([0.0, 0.0, 1.0])


def _u(rng, lo_hi) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def roll_matrix(cam: np.ndarray, roll_deg: float) -> np.ndarray:
    """A Blender camera -> world matrix turned by ``roll_deg`` about its own viewing axis."""
    r = np.radians(roll_deg)
    c, s = np.cos(r), np.sin(r)
    turn = np.eye(4)
    turn[:2, :2] = [[c, -s], [s, c]]
    return np.asarray(cam, float) @ turn


def box_truncation(cam: np.ndarray, K: np.ndarray, box: dict, width: int, height: int) -> float:
    """The fraction of the target box's projection outside the frame (Omni3D's ``truncation``)."""
    R, t = world_to_omni(cam)
    corners = corners_object(box["dimensions"]) @ np.asarray(box["R_world"]).T + np.asarray(box["center_world"])
    cam_pts = corners @ R.T + t
    if (cam_pts[:, 2] <= 0).any():
        return 1.0
    return truncation_of(project(K, cam_pts), width, height)


def sample_camera(rng: np.random.Generator, params: dict, box: dict, width: int, height: int,
                  impact_azimuth: float | None, truncation: dict) -> dict:
    """The spec's ``camera`` record (with its Blender camera -> world ``matrix``)."""
    elevation = _u(rng, params["elevation_deg"])
    azimuth = _u(rng, params["azimuth_deg"]) % 360.0
    if impact_azimuth is not None:  # look at the dent: within +-window of the impact side
        window = float(params["damaged_azimuth_window_deg"])
        azimuth = (impact_azimuth + float(rng.uniform(-window, window))) % 360.0
    focal = _u(rng, params["focal_mm"])
    fill = _u(rng, params["fill"])
    radius = 0.5 * float(np.linalg.norm(box["dimensions"]))
    f_px = focal_pixels(focal, width, params["sensor_mm"])
    half_fov = np.arctan(min(width, height) / 2 / f_px)
    distance = radius / np.sin(fill * half_fov)
    centre = np.asarray(box["center_world"], float)
    jitter = rng.uniform(-1, 1, 3) * params["jitter"] * radius
    roll = _u(rng, params["roll_deg"])
    look = centre + jitter
    eye = orbit_position(look, elevation, azimuth, distance)
    cam = roll_matrix(look_at(eye, look, UP), roll)
    target = None
    if truncation["share"] > 0 and rng.uniform() < truncation["share"]:
        target = _u(rng, truncation["range"])
        K = intrinsics(focal, width, height, params["sensor_mm"])
        cam, look = _truncate(cam, look, eye, K, box, width, height, target, float(rng.uniform(0, 2 * np.pi)))
    return {"elevation_deg": elevation, "azimuth_deg": azimuth, "distance_m": float(distance), "focal_mm": focal,
            "sensor_mm": float(params["sensor_mm"]), "fill": fill, "roll_deg": roll,
            "truncation_target": target, "look_at": rounded(look), "jitter_m": rounded(jitter), "matrix": rounded(cam)}


def _truncate(cam, look, eye, K, box, width, height, target: float, angle: float):
    """Shift the camera sideways (in its image plane, along ``angle``) until the box's truncation
    is ``target``: bisection on the shift (truncation grows with it)."""
    direction = np.cos(angle) * cam[:3, 0] + np.sin(angle) * cam[:3, 1]
    size = float(np.linalg.norm(box["dimensions"]))

    def moved(shift):
        m = np.asarray(cam, float).copy()
        m[:3, 3] = eye + shift * direction
        return m

    lo, hi = 0.0, 2.0 * size
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if box_truncation(moved(mid), K, box, width, height) < target:
            lo = mid
        else:
            hi = mid
    shift = 0.5 * (lo + hi)
    return moved(shift), np.asarray(look, float) + shift * direction
