"""How a parcel rests on the ground: which box face is down, and its yaw (pure numpy).

A box lies on one of its three face pairs; the preset weights them by size (``largest``: lying
flat, the most stable; ``smallest``: standing on its end), the sign (which face of the pair)
is even, the yaw free. A damaged parcel whose impact would point up or down is rolled onto a
face that turns the dent sideways, towards a camera that looks at it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

#: Face-pair names by size, as the preset's ``target.resting`` weights name them.
SIZES = ("largest", "middle", "smallest")
#: An impact is visible when this much of its direction is horizontal.
VISIBLE_HORIZONTAL = 0.5


def face_name(axis: int, sign: float) -> str:
    """The OBB-frame face (``+x`` ...) pointing along ``sign`` on ``axis``."""
    return ("+" if sign > 0 else "-") + "xyz"[axis]


def axes_by_size(extents) -> list[int]:
    """OBB axes ordered by the area of the faces normal to them, largest face first."""
    e = np.asarray(extents, float)
    area = {a: float(np.prod(np.delete(e, a))) for a in range(3)}
    return sorted(range(3), key=lambda a: (-area[a], a))


def choose_rest(rng: np.random.Generator, extents, weights: dict) -> tuple[int, float]:
    """(OBB axis, sign) of the face that is down, drawn by the preset's size weights."""
    order = axes_by_size(extents)
    w = np.array([float(weights[s]) for s in SIZES])
    axis = order[int(rng.choice(3, p=w / w.sum()))]
    return axis, float(rng.choice([-1.0, 1.0]))


def rest_for_impact(rng: np.random.Generator, impact_box) -> tuple[int, float]:
    """The face to rest on so the impact direction (OBB frame) is as horizontal as it can be."""
    d = np.abs(np.asarray(impact_box, float))
    return int(np.argmin(d)), float(rng.choice([-1.0, 1.0]))


def rest_rotation(obb_rotation: np.ndarray, axis: int, sign: float, yaw_deg: float) -> np.ndarray:
    """(3, 3) rotation of the mesh file frame into the world that puts the OBB face (axis, sign)
    down, then turns the parcel by ``yaw_deg`` about world up."""
    down = np.asarray(obb_rotation, float) @ (sign * np.eye(3)[axis])  # that face's normal, file frame
    align, _ = Rotation.align_vectors([[0.0, 0.0, -1.0]], [down])
    # align_vectors picks some twist about the down axis; the yaw makes every twist equally likely
    return Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix() @ align.as_matrix()


def horizontal(direction_world) -> float:
    d = np.asarray(direction_world, float)
    return float(np.hypot(d[0], d[1]))
