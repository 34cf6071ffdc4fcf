"""``validate``'s check of a scene's damage mask, against a ray cast of the GT mesh (not the
z-buffer the mask was made from): the mask lies on the target, its count is the record's, an intact
box's is empty, and sampled pixels agree on which side of 3 mm from the cuboid the surface lies.
"""

from __future__ import annotations

import numpy as np
import trimesh
from PIL import Image

from ..errors import Parcel3DError
from ..geometry.cuboid import surface_distance
from ..names import inside
from ..scenes.damage_mask import DAMAGED, box_half_extents
from ..tolerances import DAMAGE_MASK_M, DAMAGE_MASK_MAX_WRONG, DAMAGE_MASK_SAMPLES, DAMAGE_MASK_SLACK_M


def ray_cast_distances(vertices, faces, K, R_cam, center_cam, dimensions, ys, xs) -> np.ndarray:
    """(n,) distance from the cuboid of the GT mesh's first hit along each pixel centre's ray (NaN: no hit).

    The mesh is in its object frame; rays start at the camera centre, -R^T c in that frame."""
    K = np.asarray(K, float)
    R = np.asarray(R_cam, float)
    rays = np.stack([(xs + 0.5 - K[0, 2]) / K[0, 0], (ys + 0.5 - K[1, 2]) / K[1, 1], np.ones(len(xs))], axis=1) @ R
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    origin = -R.T @ np.asarray(center_cam, float)
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    out = np.full(len(xs), np.nan)
    if len(xs):
        hits, ray_index, _ = mesh.ray.intersects_location(np.tile(origin, (len(xs), 1)), rays, multiple_hits=False)
        out[ray_index] = surface_distance(hits, box_half_extents(dimensions))
    return out


def check_damage_mask(release, ann: dict, target: np.ndarray, vertices, faces, K, R_cam, center_cam,
                      where: str) -> list[str]:
    """Problems of ``ann``'s damage mask; ``target`` is mask.png's target pixels ((h, w) bool)."""
    rel = ann.get("damage_mask_path")
    if rel is None:
        return []
    try:
        path = inside(release, rel, "damage_mask_path", where)
        if not path.is_file():
            return [f"{rel}: damage mask missing"]
        with Image.open(path) as im:
            mask = np.asarray(im)
    except Parcel3DError as exc:
        return [str(exc)]
    except (OSError, ValueError) as exc:
        return [f"{rel}: damage mask unreadable ({exc})"]
    if mask.shape != target.shape:
        return [f"{rel}: damage mask is {mask.shape[1]}x{mask.shape[0]}, mask.png {target.shape[1]}x{target.shape[0]}"]
    out = []
    values = sorted(set(np.unique(mask).tolist()) - {0, DAMAGED})
    if values:
        out.append(f"{rel}: damage mask holds values {values} (only 0 and {DAMAGED})")
    damaged = mask == DAMAGED
    if (damaged & ~target).any():
        out.append(f"{rel}: {int((damaged & ~target).sum())} damaged pixels lie off the target's pixels of mask.png")
    if ann.get("damaged_pixels") != int(damaged.sum()):
        out.append(f"{where}: damaged_pixels {ann.get('damaged_pixels')} != the {int(damaged.sum())} of {rel}")
    if ann["category_name"] == "normal box":
        return out + ([f"{rel}: a normal box with {int(damaged.sum())} damaged pixels"] if damaged.any() else [])
    rng = np.random.default_rng(0)
    picked = []  # up to DAMAGE_MASK_SAMPLES damaged pixels, then as many undamaged target pixels
    for sel in (damaged & target, target & ~damaged):
        ys, xs = np.nonzero(sel)
        keep = rng.choice(len(ys), min(len(ys), DAMAGE_MASK_SAMPLES), replace=False)
        picked.append((ys[keep], xs[keep]))
    ys, xs = (np.concatenate([picked[0][i], picked[1][i]]) for i in (0, 1))
    labelled = np.arange(len(ys)) < len(picked[0][0])
    dist = ray_cast_distances(vertices, faces, K, R_cam, center_cam, ann["dimensions"], ys, xs)
    usable = np.isfinite(dist) & (np.abs(dist - DAMAGE_MASK_M) > DAMAGE_MASK_SLACK_M)
    wrong = usable & ((dist > DAMAGE_MASK_M) != labelled)
    if usable.any() and wrong.sum() > DAMAGE_MASK_MAX_WRONG * usable.sum():
        out.append(f"{rel}: {int(wrong.sum())} of {int(usable.sum())} sampled pixels disagree with a ray cast of the "
                   f"GT mesh on whether the surface lies more than {DAMAGE_MASK_M * 1000:g} mm from the cuboid")
    return out
