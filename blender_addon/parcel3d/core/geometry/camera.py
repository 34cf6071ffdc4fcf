"""Pinhole camera math and the frame conventions (pure numpy).

Frames
------
world          Blender's: Z up, metres.
Blender camera looks down -Z, +Y up, +X right.
Omni3D camera  +x right, +y down, +z forward (what Cube R-CNN reads).
Pix3D camera   +x left, +y up, +z forward (Mesh R-CNN / CubeRefine R-CNN ``model_R``/``model_t``).

Pixel coordinates put (0, 0) on the top-left corner of the first pixel, so pixel (i, j) has its
centre at (i + 0.5, j + 0.5) and the principal point of a W x H image is (W / 2, H / 2).
"""

from __future__ import annotations

import numpy as np

SENSOR_WIDTH_MM = 36.0
#: Blender camera coordinates -> Omni3D camera coordinates.
BLENDER_TO_OMNI = np.diag([1.0, -1.0, -1.0])
#: Omni3D camera coordinates <-> Pix3D camera coordinates (its own inverse).
OMNI_TO_PIX3D = np.diag([-1.0, -1.0, 1.0])


def focal_pixels(focal_mm: float, width: int, sensor_mm: float = SENSOR_WIDTH_MM) -> float:
    """Focal length in pixels for a horizontally fitted sensor."""
    return float(focal_mm) / float(sensor_mm) * float(width)


def intrinsics(focal_mm: float, width: int, height: int, sensor_mm: float = SENSOR_WIDTH_MM) -> np.ndarray:
    """(3, 3) float K of a Blender camera with horizontal sensor fit and no lens shift."""
    f = focal_pixels(focal_mm, width, sensor_mm)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def orbit_position(target, elevation_deg: float, azimuth_deg: float, distance: float) -> np.ndarray:
    """Camera position on a sphere around ``target``: azimuth from +X towards +Y, elevation up from XY."""
    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return np.asarray(target, float) + distance * direction


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) camera -> world matrix of a Blender camera at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(a, float) for a in (eye, target, up))
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight up or down
        right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, cam_up, -forward, eye
    return m


def world_to_omni(cam_to_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) with ``p_omni = R @ p_world + t`` for a Blender camera pose."""
    inv = np.linalg.inv(np.asarray(cam_to_world, float))
    return BLENDER_TO_OMNI @ inv[:3, :3], BLENDER_TO_OMNI @ inv[:3, 3]


def project(K: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """(n, 2) float pixel coordinates of (n, 3) Omni3D camera points (z > 0)."""
    p = np.asarray(points_cam, float) @ np.asarray(K, float).T
    return p[:, :2] / p[:, 2:3]
