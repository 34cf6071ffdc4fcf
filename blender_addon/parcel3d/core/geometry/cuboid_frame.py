"""The box frame of a parcel and its eight corners in Omni3D's order.

Object (box) frame: origin at the box centre, x along the length L, y along the height H,
z along the width W, ``dimensions = [W, H, L]``. H is the box axis closest to world vertical,
and +y points down (Omni3D's gravity-aligned convention); L is the longer horizontal edge.
"""

from __future__ import annotations

import numpy as np

#: Corner signs of Omni3D's ``get_cuboid_verts_faces`` (x uses L, y uses H, z uses W).
CORNER_SIGNS = np.array([
    [-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
    [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1],
], dtype=float)

#: The 12 edges between CORNER_SIGNS indices (for drawing).
CUBOID_EDGES = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]


def corners_object(dimensions) -> np.ndarray:
    """(8, 3) float corners in the object frame for ``dimensions = [W, H, L]``."""
    w, h, l = (float(d) for d in dimensions)
    return CORNER_SIGNS * np.array([l, h, w]) / 2.0


def box_frame(box_to_world: np.ndarray, extents) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """Object frame of a posed box.

    Parameters
    ----------
    box_to_world : (4, 4) float, any box-aligned frame (e.g. an OBB) -> world
    extents : (3,) float, edge lengths along that frame's x, y, z

    Returns
    -------
    R : (3, 3) float, object -> world rotation (det +1), columns x=L, y=H (down), z=W
    center : (3,) float, box centre in world
    dimensions : [W, H, L]
    """
    m = np.asarray(box_to_world, float)
    axes = m[:3, :3] / np.linalg.norm(m[:3, :3], axis=0)
    extents = np.asarray(extents, float)
    up = int(np.argmax(np.abs(axes[2])))
    others = [i for i in range(3) if i != up]
    length_i, width_i = sorted(others, key=lambda i: (-extents[i], i))
    y = -axes[:, up] * np.sign(axes[2, up])  # +y points down
    x = axes[:, length_i]
    z = np.cross(x, y)
    R = np.stack([x, y, z], axis=1)
    dims = [float(extents[width_i]), float(extents[up]), float(extents[length_i])]
    return R, m[:3, 3].copy(), dims
