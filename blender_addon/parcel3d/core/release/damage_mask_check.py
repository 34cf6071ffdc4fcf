"""``validate``'s check of a scene's damage mask, against a ray cast of the GT mesh (not the
z-buffer the mask was made from): the mask lies on the target, its count is the record's, an intact
box's is empty, and sampled pixels agree on which side of 3 mm from the cuboid the surface lies and
on whether that surface point shows a water stain, a scuff or a torn label corner.
"""

from __future__ import annotations

import numpy as np
import trimesh
from PIL import Image

from ..errors import Parcel3DError
from ..geometry.cuboid import surface_distance
from ..names import inside
from ..io.jsonfile import read_json_object
from ..layout import ANNOTATIONS
from ..scenes.damage_mask import SHAPE, SURFACE, box_half_extents, object_to_model_box, surface_marked
from ..scenes.spec import validate_spec
from ..tolerances import DAMAGE_MASK_M, DAMAGE_MASK_MAX_WRONG, DAMAGE_MASK_SAMPLES, DAMAGE_MASK_SLACK_M


def ray_cast(mesh: trimesh.Trimesh, K, R_cam, center_cam, ys, xs) -> tuple[np.ndarray, np.ndarray]:
    """The GT mesh's (object frame) first hits along the rays through pixel centres (xs, ys): ((k,)
    indices of the pixels with a hit, (k, 3) hit points). Rays start at the camera centre, -R^T c."""
    K = np.asarray(K, float)
    R = np.asarray(R_cam, float)
    rays = np.stack([(xs + 0.5 - K[0, 2]) / K[0, 0], (ys + 0.5 - K[1, 2]) / K[1, 1], np.ones(len(xs))], axis=1) @ R
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    origin = -R.T @ np.asarray(center_cam, float)
    if not len(xs):
        return np.zeros(0, int), np.zeros((0, 3))
    hits, ray_index, _ = mesh.ray.intersects_location(np.tile(origin, (len(xs), 1)), rays, multiple_hits=False)
    return np.asarray(ray_index), np.asarray(hits)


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
    values = sorted(set(np.unique(mask).tolist()) - {0, SHAPE, SURFACE, SHAPE | SURFACE})
    if values:
        out.append(f"{rel}: damage mask holds values {values} (only 0, {SHAPE} shape, {SURFACE} surface, "
                   f"{SHAPE | SURFACE} both)")
    damaged = mask > 0
    if (damaged & ~target).any():
        out.append(f"{rel}: {int((damaged & ~target).sum())} damaged pixels lie off the target's pixels of mask.png")
    if ann.get("damaged_pixels") != int(damaged.sum()):
        out.append(f"{where}: damaged_pixels {ann.get('damaged_pixels')} != the {int(damaged.sum())} of {rel}")
    if ann["category_name"] == "normal box":
        return out + ([f"{rel}: a normal box with {int(damaged.sum())} damaged pixels"] if damaged.any() else [])
    damage = ann.get("damage")
    marks = isinstance(damage, dict) and bool(damage.get("surface"))
    spec = None
    if marks:  # the marks are placed by the scene's spec: a well-formed one, or one line
        spec_path = path.parent / ANNOTATIONS
        try:
            doc = read_json_object(spec_path, "scene annotations")
            spec = validate_spec(doc.get("spec"), spec_path.as_posix())
            if "box_to_file" in spec["texture"]:
                np.linalg.inv(object_to_model_box(spec))
        except Parcel3DError as exc:
            return out + [str(exc)]
        except np.linalg.LinAlgError:
            return out + [f"{spec_path.as_posix()}: the target's placement is singular (its surface marks cannot be "
                          f"placed)"]
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)  # one ray intersector for both bits
    for bit, what in ((SHAPE, "the surface lies more than "
                              f"{DAMAGE_MASK_M * 1000:g} mm from the cuboid"),
                      (SURFACE, "the surface shows a water stain, a scuff or a torn label corner")):
        if bit == SURFACE and not marks:
            if (mask & SURFACE).any():
                out.append(f"{rel}: {int((mask & SURFACE).astype(bool).sum())} surface-damage pixels on a target "
                           f"with no surface marks")
            continue
        labelled = (mask & bit).astype(bool)
        ys, xs, truth = _sampled(labelled & target, target & ~labelled)
        index, hits = ray_cast(mesh, K, R_cam, center_cam, ys, xs)
        if bit == SHAPE:
            dist = surface_distance(hits, box_half_extents(ann["dimensions"]))
            usable = np.abs(dist - DAMAGE_MASK_M) > DAMAGE_MASK_SLACK_M
            found = dist > DAMAGE_MASK_M
        else:
            found = surface_marked(hits, spec)
            usable = np.ones(len(hits), bool)
        wrong = usable & (found != truth[index])
        if usable.any() and wrong.sum() > DAMAGE_MASK_MAX_WRONG * usable.sum():
            out.append(f"{rel}: {int(wrong.sum())} of {int(usable.sum())} sampled pixels disagree with a ray cast of "
                       f"the GT mesh on whether {what}")
    return out


def _sampled(yes: np.ndarray, no: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Up to DAMAGE_MASK_SAMPLES pixels of ``yes`` and as many of ``no`` (seeded): (ys, xs, in yes)."""
    rng = np.random.default_rng(0)
    picked = []
    for sel in (yes, no):
        ys, xs = np.nonzero(sel)
        keep = rng.choice(len(ys), min(len(ys), DAMAGE_MASK_SAMPLES), replace=False)
        picked.append((ys[keep], xs[keep]))
    ys, xs = (np.concatenate([picked[0][i], picked[1][i]]) for i in (0, 1))
    return ys, xs, np.arange(len(ys)) < len(picked[0][0])
