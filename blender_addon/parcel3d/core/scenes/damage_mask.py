"""The damage mask of a scene: the target's pixels where its surface is damaged (pure numpy).

A pixel of the visible target has the :data:`SHAPE` bit when the GT mesh's surface seen there lies
farther than :data:`~parcel3d.core.tolerances.DAMAGE_MASK_M` (3 mm) from the target's cuboid: dents,
crushed walls, bulges and the pockets of punctures; the :data:`SURFACE` bit when that surface point
carries a water stain or a scuff (:mod:`parcel3d.core.damage.surface`, the same function the texture
is painted with), or a torn label corner. An intact box has none (its scanned surface's own
deviations from the box, rounded edges and seams, are not damage). The surface point of each pixel
is the GT mesh's z-buffer at the pixel centre, the same the depth check uses, so the mask follows
the GT mesh exactly; ``validate`` checks it by ray-casting the mesh on its own (``mask_png`` of
:mod:`.outputs` writes it).
"""

from __future__ import annotations

import numpy as np

from ..geometry.cuboid import surface_distance
from ..tolerances import DAMAGE_MASK_M

#: The bits of ``damage_mask.png``: the surface is off its cuboid (shape), or shows a water stain, a
#: scuff or a torn label corner (surface); 3 is both, 0 neither.
SHAPE = 1
SURFACE = 2


def box_half_extents(dimensions) -> np.ndarray:
    """(3,) half-edges of the GT mesh's frame (x = L, y = H, z = W) from Omni3D ``dimensions`` [W, H, L]."""
    d = np.asarray(dimensions, float)
    return np.array([d[2], d[1], d[0]]) / 2


def pixel_points(K: np.ndarray, ys: np.ndarray, xs: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(n, 3) camera-frame points at z-depth ``z`` on the rays through pixel centres (xs, ys)."""
    x = (xs + 0.5 - K[0, 2]) / K[0, 0]
    y = (ys + 0.5 - K[1, 2]) / K[1, 1]
    return np.stack([x * z, y * z, z], axis=1)


def object_to_model_box(spec: dict) -> np.ndarray:
    """(4, 4) the GT mesh's object frame (the annotation's box) -> the damaged model's own box frame
    (its OBB, ``texture.box_to_file``), where punctures and surface marks are recorded."""
    box = spec["target"]["box"]
    obj_to_world = np.eye(4)
    obj_to_world[:3, :3], obj_to_world[:3, 3] = np.asarray(box["R_world"], float), np.asarray(box["center_world"], float)
    model_box_to_world = np.asarray(spec["target"]["matrix"], float) @ np.asarray(spec["texture"]["box_to_file"], float)
    return np.linalg.inv(model_box_to_world) @ obj_to_world


def surface_marked(points_obj: np.ndarray, spec: dict) -> np.ndarray:
    """(n,) bool: object-frame surface points that show one of the target's water stains or scuffs,
    or the board or torn edge where a label's corner was torn off."""
    from ..damage.surface import marked
    from ..look.surface_texture import nearest_face

    marks = (spec["target"]["damage"] or {}).get("surface", [])
    if not marks or len(points_obj) == 0 or "box_to_file" not in spec["texture"]:  # unpainted: nothing shows
        return np.zeros(len(points_obj), bool)
    m = object_to_model_box(spec)
    q = np.asarray(points_obj, float) @ m[:3, :3].T + m[:3, 3]
    faces = nearest_face(q, spec["texture"]["extents"])
    return marked(q, faces, marks) | torn_label_marked(q, faces, spec["decals"])


def torn_label_marked(q: np.ndarray, faces: np.ndarray, decals: list[dict]) -> np.ndarray:
    """(n,) bool: box-frame points where a decal's torn-off corner or torn edge lies (as painted)."""
    from ..look.decals import torn_corner
    from ..look.surface_texture import FACES, face_coordinates

    out = np.zeros(len(q), bool)
    for d in (d for d in decals if d["torn"] is not None):
        sel = np.flatnonzero(faces == list(FACES).index(d["face"]))
        if not len(sel):
            continue
        uv = face_coordinates(q[sel], d["face"]) - np.asarray(d["centre"])
        c, s = np.cos(np.radians(d["angle_deg"])), np.sin(np.radians(d["angle_deg"]))
        local = uv @ np.array([[c, -s], [s, c]])  # undo the decal's rotation, as the painter does
        fx, fy = local[:, 0] / d["size"][0] + 0.5, 0.5 - local[:, 1] / d["size"][1]
        inside = (fx >= 0) & (fx <= 1) & (fy >= 0) & (fy <= 1)
        missing, fibres = torn_corner(fx, fy, d["torn"])
        out[sel[inside & (missing | fibres)]] = True
    return out


def damage_mask(visible: np.ndarray, gt_depth: np.ndarray, K: np.ndarray, R_cam: np.ndarray,
                center_cam: np.ndarray, spec: dict) -> np.ndarray:
    """(h, w) uint8 of :data:`SHAPE` and :data:`SURFACE` bits where the visible target is damaged.

    Parameters
    ----------
    visible : (h, w) bool, the target's pixels in the render (mask.png)
    gt_depth : (h, w) float, z-depth of the GT mesh alone at pixel centres, +inf off it
    K : (3, 3); R_cam : (3, 3) object -> camera; center_cam : (3,)
    spec : the scene's spec (the target's box dimensions, its damage; an intact box has an empty mask)
    """
    out = np.zeros(visible.shape, np.uint8)
    if spec["target"]["damage"] is None:
        return out
    ys, xs = np.nonzero(visible & np.isfinite(gt_depth))
    points = pixel_points(np.asarray(K, float), ys, xs, gt_depth[ys, xs].astype(float))
    local = (points - np.asarray(center_cam, float)) @ np.asarray(R_cam, float)  # R^T (p - c)
    far = surface_distance(local, box_half_extents(spec["target"]["box"]["dimensions"])) > DAMAGE_MASK_M
    out[ys, xs] = np.where(far, SHAPE, 0) | np.where(surface_marked(local, spec), SURFACE, 0)
    return out

