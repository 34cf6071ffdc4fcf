"""Tiny synthetic releases for the analysis tests: annotations JSON + OBJ + binvox, no rendering.

Every number here is written from first principles (poses, boxes, projections), independently of
the evaluator, so the tests can compute the expected AP by hand.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from parcel3d.core.geometry.cuboid_frame import CORNER_SIGNS
from parcel3d.core.io.objio import write_obj
from parcel3d.core.release import rle
from parcel3d.core.scenes.outputs import binvox_bytes
from parcel3d.core.damage.sim_mesh import box_template

WIDTH, HEIGHT, FOCAL = 320, 240, 300.0
K = np.array([[FOCAL, 0, WIDTH / 2], [0, FOCAL, HEIGHT / 2], [0, 0, 1.0]])


def box_corners(center, R, dims) -> np.ndarray:
    """(8, 3) Omni3D-order corners, written out from the corner signs (x = L, y = H, z = W)."""
    w, h, l = dims
    return np.asarray(center, float) + (CORNER_SIGNS * np.array([l, h, w]) / 2) @ np.asarray(R, float).T


def dent(vertices: np.ndarray, axis: int, sign: float, extents, depth: float, radius: float) -> np.ndarray:
    """Press a paraboloid dent of ``depth`` and ``radius`` into the centre of one box face."""
    v = vertices.copy()
    half = np.asarray(extents, float) / 2
    on = np.abs(v[:, axis] - sign * half[axis]) < 1e-9
    others = [a for a in range(3) if a != axis]
    rho = np.linalg.norm(v[:, others], axis=1)
    m = on & (rho < radius)
    v[m, axis] -= sign * depth * (1 - (rho[m] / radius) ** 2)
    return v


def projected_xyxy(corners: np.ndarray) -> list[float]:
    uv = corners @ K.T
    uv = uv[:, :2] / uv[:, 2:3]
    return [float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max())]


def box_mask(xyxy, width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """(height, width) bool: the pixels whose centres lie inside the box [x0, y0, x1, y1]."""
    u = np.arange(width) + 0.5
    v = np.arange(height) + 0.5
    x0, y0, x1, y1 = xyxy
    return ((v[:, None] >= y0) & (v[:, None] < y1)) & ((u[None, :] >= x0) & (u[None, :] < x1))


SCENES = [  # (category, centre, yaw deg, dims [W, H, L])
    ("normal box", (0.00, 0.02, 1.6), 20.0, (0.20, 0.15, 0.30)),
    ("normal box", (-0.05, 0.00, 1.8), -35.0, (0.25, 0.12, 0.35)),
    ("damaged box", (0.04, 0.01, 1.7), 60.0, (0.22, 0.18, 0.32)),
    ("damaged box", (0.00, -0.02, 1.5), 5.0, (0.18, 0.14, 0.28)),
]


def write_release(out: Path, split: str = "test", scenes=SCENES) -> dict:
    """Write ``out/Parcel3D_<split>.json`` with one parcel per image and its GT mesh + voxels."""
    images, anns = [], []
    for i, (cat, centre, yaw, dims) in enumerate(scenes):
        image_id = i + 1
        R = Rotation.from_euler("y", yaw, degrees=True).as_matrix() @ Rotation.from_euler("x", 8.0, degrees=True).as_matrix()
        corners = box_corners(centre, R, dims)
        ext = np.array([dims[2], dims[1], dims[0]])
        v, f = box_template(ext, 16)
        damage = None
        if cat == "damaged box":
            v = dent(v, 0, 1.0, ext, 0.3 * ext[0], 0.35 * min(ext[1], ext[2]))
            damage = {"id": f"synthetic/{i:04d}", "volume_ratio": None, "impact_face": "+x"}
        rel = f"scenes/{split}/{split}_{i:06d}/model"
        (out / rel).mkdir(parents=True, exist_ok=True)
        write_obj(out / rel / "model.obj", v, f)
        (out / rel / "model.binvox").write_bytes(binvox_bytes(v, f, ext, 32))
        box = projected_xyxy(corners)
        mask = box_mask(box)
        images.append({"id": image_id, "dataset_id": 20, "width": WIDTH, "height": HEIGHT, "K": K.tolist(),
                       "file_path": f"scenes/{split}/{split}_{i:06d}/rgb.png", "src_90_rotate": 0, "src_flagged": False})
        anns.append({"id": image_id, "image_id": image_id, "category_id": 0 if cat == "normal box" else 1,
                     "category_name": cat, "valid3D": True, "behind_camera": False, "bbox3D_cam": corners.tolist(),
                     "center_cam": list(centre), "R_cam": R.tolist(), "dimensions": list(dims),
                     "bbox2D_proj": box, "bbox2D_trunc": box, "bbox2D_tight": box,
                     "bbox": [box[0], box[1], box[2] - box[0], box[3] - box[1]],
                     "area": (box[2] - box[0]) * (box[3] - box[1]), "segmentation": rle.encode(mask),
                     "visibility": 1.0, "truncation": 0.0, "lidar_pts": 100, "segmentation_pts": 100,
                     "depth_error": 0.0, "model": f"{rel}/model.obj", "voxel": f"{rel}/model.binvox",
                     "scene_id": f"{split}_{i:06d}", "damage": damage, "iscrowd": 0})
    doc = {"info": {"split": split}, "images": images, "annotations": anns,
           "categories": [{"id": 0, "name": "normal box", "supercategory": "box"},
                          {"id": 1, "name": "damaged box", "supercategory": "box"}]}
    (out / f"Parcel3D_{split}.json").write_text(json.dumps(doc))
    return doc


def gt_predictions(doc: dict, score=lambda i: 1.0 - 0.1 * i) -> list[dict]:
    """Ground truth as detections with distinct scores (image order)."""
    out = []
    for i, a in enumerate(doc["annotations"]):
        x0, y0, x1, y1 = a["bbox2D_trunc"]
        out.append({"image_id": a["image_id"], "category_id": a["category_id"], "score": score(i),
                    "bbox": [x0, y0, x1 - x0, y1 - y0], "center_cam": a["center_cam"],
                    "dimensions": a["dimensions"], "R_cam": a["R_cam"]})
    return out


def write_gt_meshes(release: Path, doc: dict, folder: Path) -> None:
    """Each GT mesh in the Omni3D camera frame as ``<image_id>_0.obj``."""
    from parcel3d.core.io.objio import read_obj

    folder.mkdir(parents=True, exist_ok=True)
    for a in doc["annotations"]:
        obj = read_obj(release / a["model"])
        v = obj.vertices @ np.asarray(a["R_cam"]).T + np.asarray(a["center_cam"])
        write_obj(folder / f"{a['image_id']}_0.obj", v, obj.faces)


# --- many images with random masks, COCO style (for the pycocotools comparisons) --------------------------

COCO_CATEGORIES = ("normal box", "damaged box", "envelope")


def ellipse_mask(cx, cy, a, b, theta, width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """(height, width) bool: pixel centres inside the ellipse (centre, semi-axes a, b, rotation theta)."""
    u = np.arange(width) + 0.5 - cx
    v = np.arange(height) + 0.5 - cy
    c, s = np.cos(theta), np.sin(theta)
    x = c * u[None, :] + s * v[:, None]
    y = -s * u[None, :] + c * v[:, None]
    return (x / a) ** 2 + (y / b) ** 2 <= 1.0


def random_ellipse(rng) -> tuple:
    """(cx, cy, a, b, theta) with semi-axes from 3 to 110 px: masks small, medium and large in COCO's ranges."""
    return (float(rng.uniform(0, WIDTH)), float(rng.uniform(0, HEIGHT)), float(np.exp(rng.uniform(np.log(3), np.log(110)))),
            float(np.exp(rng.uniform(np.log(3), np.log(110)))), float(rng.uniform(0, np.pi)))


def tight_xywh(mask: np.ndarray) -> list[float]:
    ys, xs = np.nonzero(mask)
    return [float(xs.min()), float(ys.min()), float(xs.max() + 1 - xs.min()), float(ys.max() + 1 - ys.min())]


def write_coco_release(out: Path, rng, n_images: int = 40, categories=COCO_CATEGORIES, crowd: float = 0.0,
                       empty_images: float = 0.15, split: str = "test") -> dict:
    """``out/Parcel3D_<split>.json`` with ``n_images`` images of 0..5 random elliptical parcels each (a
    fraction ``empty_images`` has none), laid out as a release lays them: ``bbox`` the tight box of the
    mask, ``area`` its pixel count, ``segmentation`` its RLE, ``iscrowd`` 1 for a fraction ``crowd``;
    each annotation also carries a valid (not evaluated here) 3D box. ``ellipse`` (not a release key)
    keeps each mask's parameters for the test's predictions."""
    images, anns = [], []
    R = np.eye(3)
    for i in range(n_images):
        image_id = i + 1
        images.append({"id": image_id, "width": WIDTH, "height": HEIGHT, "K": K.tolist(),
                       "file_path": f"scenes/{split}/{split}_{i:06d}/rgb.png"})
        n = 0 if rng.random() < empty_images else int(rng.integers(1, 6))
        for _ in range(n):
            while True:
                ell = random_ellipse(rng)
                mask = ellipse_mask(*ell)
                if mask.any():
                    break
            box = tight_xywh(mask)
            cat = int(rng.integers(0, len(categories)))
            centre, dims = [0.0, 0.0, 2.0 + len(anns) * 0.01], [0.2, 0.15, 0.3]
            anns.append({"id": len(anns) + 1, "image_id": image_id, "category_id": cat, "category_name": categories[cat],
                         "valid3D": True, "behind_camera": False, "bbox3D_cam": box_corners(centre, R, dims).tolist(),
                         "center_cam": centre, "R_cam": R.tolist(), "dimensions": dims,
                         "bbox2D_trunc": [box[0], box[1], box[0] + box[2], box[1] + box[3]],
                         "bbox": box, "area": int(mask.sum()), "segmentation": rle.encode(mask),
                         "iscrowd": int(rng.random() < crowd), "visibility": 1.0, "truncation": 0.0,
                         "ellipse": list(ell)})
    doc = {"info": {"split": split}, "images": images, "annotations": anns,
           "categories": [{"id": k, "name": name, "supercategory": "box"} for k, name in enumerate(categories)]}
    out.mkdir(parents=True, exist_ok=True)
    (out / f"Parcel3D_{split}.json").write_text(json.dumps(doc))
    return doc
