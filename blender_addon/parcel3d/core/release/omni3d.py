"""Omni3D records: per-scene image + annotation, and merged per-split datasets.

Key for key a superset of the real Parcel3D release (``../shared/reference/parcel3d``), with
measured values where the reference wrote constants: ``bbox2D_tight`` from the mask,
``visibility`` and ``truncation`` as fractions, ``depth_error`` from the depth map, and
``segmentation`` as COCO RLE.
"""

from __future__ import annotations

import numpy as np

from . import rle
from .. import layout
from ..geometry.camera import OMNI_TO_PIX3D, project
from ..geometry.cuboid_frame import corners_object

DATASET_ID = 20
CATEGORIES = [
    {"id": 0, "name": "normal box", "supercategory": "box"},
    {"id": 1, "name": "damaged box", "supercategory": "box"},
]
CATEGORY_IDS = {c["name"]: c["id"] for c in CATEGORIES}
BBOX_MODE_XYWH_ABS = 1  # detectron2 BoxMode.XYWH_ABS


def _f(x, nd=6):
    return float(round(float(x), nd)) + 0.0


def _lst(a, nd=6):
    return (np.round(np.asarray(a, float), nd) + 0.0).tolist()


def tight_box(mask: np.ndarray) -> list[float]:
    """[x0, y0, x1, y1] pixel-edge box of a (h, w) bool mask; [-1, -1, -1, -1] when empty."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return [-1.0, -1.0, -1.0, -1.0]
    return [float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)]


def box_area(b) -> float:
    return max(0.0, b[2] - b[0]) * max(0.0, b[3] - b[1])


def projected_box(uv: np.ndarray) -> list[float]:
    """[x0, y0, x1, y1] around (n, 2) projected points."""
    return [float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max())]


def clipped_box(proj, width: int, height: int) -> list[float]:
    return [min(max(proj[0], 0.0), width), min(max(proj[1], 0.0), height),
            min(max(proj[2], 0.0), width), min(max(proj[3], 0.0), height)]


def truncation_of(uv: np.ndarray, width: int, height: int) -> float:
    """The fraction of the projected box (of the (8, 2) projected corners) outside the image."""
    proj = projected_box(uv)
    return 1.0 - box_area(clipped_box(proj, width, height)) / box_area(proj) if box_area(proj) > 0 else 1.0


def image_record(image_id: int, file_path: str, width: int, height: int, K: np.ndarray) -> dict:
    return {
        "id": int(image_id),
        "dataset_id": DATASET_ID,
        "width": int(width),
        "height": int(height),
        "file_path": file_path,
        "file_name": file_path,
        "K": _lst(K, 9),
        "src_90_rotate": 0,
        "src_flagged": False,
    }


def annotation_record(*, ann_id: int, image_id: int, category: str, K: np.ndarray, width: int, height: int,
                      R_cam: np.ndarray, center_cam: np.ndarray, dimensions, visible_mask: np.ndarray,
                      unoccluded_pixels: int, depth_error: float, lidar_pts: int, model_path: str,
                      voxel_path: str, extra: dict | None = None) -> dict:
    """The Omni3D annotation of one parcel.

    Parameters
    ----------
    R_cam : (3, 3) float, object -> Omni3D camera
    center_cam : (3,) float, box centre in the Omni3D camera frame (metres)
    dimensions : [W, H, L] metres
    visible_mask : (height, width) bool, the target's visible pixels
    unoccluded_pixels : pixels of the target's silhouette with nothing in front of it
    """
    R_cam = np.asarray(R_cam, float)
    center_cam = np.asarray(center_cam, float)
    corners = center_cam + corners_object(dimensions) @ R_cam.T
    behind = bool((corners[:, 2] <= 0).any())
    uv = project(K, corners) if not behind else np.full((8, 2), -1.0)
    proj = projected_box(uv)
    trunc = clipped_box(proj, width, height)
    truncation = truncation_of(uv, width, height)
    tight = tight_box(visible_mask)
    area = int(visible_mask.sum())
    visibility = area / unoccluded_pixels if unoccluded_pixels else 0.0
    model_R = OMNI_TO_PIX3D @ R_cam
    model_t = OMNI_TO_PIX3D @ center_cam
    bbox = [tight[0], tight[1], tight[2] - tight[0], tight[3] - tight[1]] if area else [-1.0, -1.0, -1.0, -1.0]
    record = {
        "id": int(ann_id),
        "image_id": int(image_id),
        "category_id": CATEGORY_IDS[category],
        "category_name": category,
        "dataset_id": DATASET_ID,
        "valid3D": not behind,
        "bbox2D_tight": tight,
        "bbox2D_proj": _lst(proj),
        "bbox2D_trunc": _lst(trunc),
        "bbox3D_cam": _lst(corners, 9),
        "center_cam": _lst(center_cam, 9),
        "R_cam": _lst(R_cam, 9),
        "dimensions": _lst(dimensions, 9),
        "model": model_path,
        "voxel": voxel_path,
        "K": [_f(K[0, 0], 9), _f(K[0, 2], 9), _f(K[1, 2], 9)],
        "model_R": _lst(model_R, 9),
        "model_t": _lst(model_t, 9),
        "behind_camera": behind,
        "visibility": _f(visibility),
        "truncation": _f(truncation),
        "segmentation_pts": area,
        "lidar_pts": int(lidar_pts),
        "depth_error": _f(depth_error, 9),
        "bbox_mode": BBOX_MODE_XYWH_ABS,
        "iscrowd": 0,
        "bbox": bbox,
        "keypoints": [v for u in uv for v in (_f(u[0], 4), _f(u[1], 4), 2.0)],
        "num_keypoints": 8,
        "keypoints3d_unordered": _lst((corners @ OMNI_TO_PIX3D.T).ravel(), 6),
        "area": area,
        "segmentation": rle.encode(visible_mask),
    }
    if extra:
        record.update(extra)
    return record


def info_record(split: str, version: str) -> dict:
    return {
        "id": DATASET_ID,
        "source": "Parcel3D",
        "name": f"Parcel3D {split}",
        "split": split,
        "version": version,
        "url": "https://a-nau.github.io/parcel3d",
        "units": "metres",
        "generator": "Parcel3D factory",
    }


def mask_instances(spec: dict, annotations: list[dict]) -> list[dict]:
    """Which pixel value of a scene's mask is which object: the target (instance 1, its annotation's id)
    and the distractors (2.., not annotated) that are in the render, by instance id. A distractor an
    occlusion re-render removed (``occlusion_resamples[].removed_instance``) has no pixel and is left out."""
    removed = {r["removed_instance"] for a in annotations for r in a.get("occlusion_resamples", [])}
    target = spec["target"]
    items = [{"instance_id": target["instance_id"], "kind": "target", "asset": target["asset"],
              "model": target["model"], "annotation_id": annotations[0]["id"] if annotations else None}]
    items += [{"instance_id": d["instance_id"], "kind": "distractor", "asset": d["asset"], "model": d["model"],
               "annotation_id": None} for d in spec["distractors"] if d["instance_id"] not in removed]
    return sorted(items, key=lambda m: m["instance_id"])


def merged_image(record: dict) -> dict:
    """A scene's image record with the release-relative paths of its depth map and mask, and what the
    mask's ids are (from the scene record's spec; the scene's own annotations.json stays as rendered)."""
    spec = record["spec"]
    folder = layout.scene_dir_rel(spec)
    return {**record["image"], "depth_file": f"{folder}/{layout.DEPTH}", "mask_file": f"{folder}/{layout.MASK}",
            "mask_instances": mask_instances(spec, record["annotations"])}


def merge(scene_records: list[dict], split: str, version: str) -> dict:
    """One Omni3D dataset from per-scene ``{"image": ..., "annotations": [...], "spec": ...}`` records.

    Ids come from the records (derived from scene indices), so the result does not depend on
    the order scenes finished in: records are sorted by image id. Every key is documented in
    :mod:`.schema` (and docs/format.md).
    """
    ordered = sorted(scene_records, key=lambda r: r["image"]["id"])
    return {
        "info": info_record(split, version),
        "images": [merged_image(r) for r in ordered],
        "categories": CATEGORIES,
        "annotations": [a for r in ordered for a in r["annotations"]],
    }
