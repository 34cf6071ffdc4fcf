"""``make bench``: ``farm evaluate`` at scale, on a fabricated Omni3D-style split and predictions.

Nothing is rendered: the ground truth (boxes, projections, one cuboid mesh per annotation) and the
predictions (jittered copies of the ground truth plus false positives, random scores) are made in
numpy, written as a release split file and a predictions file, and then read and scored by the
functions ``python -m farm evaluate`` runs (``load_split``, ``ground_truth``, ``load_predictions``,
``box_metrics``, ``mesh_evaluation``), each timed. The report files (``write_outputs``) are not timed.

a  one image with 100,000 detections around its 2 parcels
b  1,300 and 13,000 images with 2 parcels and 2 detections each (the growth over 10x the images)
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from parcel3d.core import layout

WIDTH, HEIGHT, FOCAL = 640, 480, 500.0
K = np.array([[FOCAL, 0, WIDTH / 2], [0, FOCAL, HEIGHT / 2], [0, 0, 1.0]])


def _rotations(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros((len(yaw), 3, 3))
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1.0, -s, c
    return R


def _corners(center: np.ndarray, R: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """(n, 8, 3) Omni3D-order corners of (n, 3) centres, (n, 3, 3) rotations, (n, 3) [W, H, L]."""
    from parcel3d.core.geometry.cuboid_frame import CORNER_SIGNS

    half = dims[:, [2, 1, 0]] / 2  # x = L, y = H, z = W
    return center[:, None] + np.einsum("vk,nk,njk->nvj", CORNER_SIGNS, half, R)


def _xyxy(corners: np.ndarray) -> np.ndarray:
    uv = corners @ K.T
    uv = uv[..., :2] / uv[..., 2:3]
    lo = np.clip(uv.min(axis=1), 0, [WIDTH, HEIGHT])
    hi = np.clip(uv.max(axis=1), 0, [WIDTH, HEIGHT])
    return np.concatenate([lo, hi], axis=1)


def fabricate_release(out: Path, n_images: int, per_image: int, rng) -> dict:
    """``out/Parcel3D_test.json`` with ``per_image`` boxes per image at 2 .. 30 m and their cuboid meshes
    (one OBJ per distinct size bucket, shared). Returns the dataset."""
    from parcel3d.core.damage.sim_mesh import box_template
    from parcel3d.core.io.objio import write_obj

    n = n_images * per_image
    image_id = np.repeat(np.arange(1, n_images + 1), per_image)
    z = rng.uniform(2.0, 30.0, n)
    center = np.column_stack([rng.uniform(-0.25, 0.25, n) * z, rng.uniform(-0.15, 0.15, n) * z, z])
    dims = rng.uniform(0.3, 0.9, (n, 3))
    R = _rotations(rng.uniform(-np.pi, np.pi, n))
    corners = _corners(center, R, dims)
    boxes = _xyxy(corners)
    mesh = "scenes/test/mesh/model.obj"  # one unit-dims cuboid: the GT meshes are not what is timed
    v, f = box_template(np.ones(3), 4)
    write_obj(out / mesh, v, f)
    anns = []
    for k in range(n):
        b = boxes[k].tolist()
        anns.append({"id": k + 1, "image_id": int(image_id[k]), "category_id": int(k % 2),
                     "category_name": "normal box" if k % 2 == 0 else "damaged box", "valid3D": True,
                     "behind_camera": False, "bbox3D_cam": corners[k].tolist(), "center_cam": center[k].tolist(),
                     "R_cam": R[k].tolist(), "dimensions": dims[k].tolist(), "bbox2D_proj": b, "bbox2D_trunc": b,
                     "bbox2D_tight": b, "bbox": [b[0], b[1], b[2] - b[0], b[3] - b[1]],
                     "area": (b[2] - b[0]) * (b[3] - b[1]), "visibility": 1.0,
                     "truncation": 0.0, "lidar_pts": 100, "segmentation_pts": 100, "depth_error": 0.0,
                     "model": mesh, "scene_id": f"test_{image_id[k]:06d}", "damage": None, "iscrowd": 0})
    images = [{"id": i, "dataset_id": 20, "width": WIDTH, "height": HEIGHT, "K": K.tolist(),
               "file_path": f"scenes/test/test_{i:06d}/rgb.png"} for i in range(1, n_images + 1)]
    doc = {"info": {"split": "test", "fabricated": "numpy, farm/tools/bench/evaluate.py"}, "images": images,
           "annotations": anns, "categories": [{"id": 0, "name": "normal box", "supercategory": "box"},
                                               {"id": 1, "name": "damaged box", "supercategory": "box"}]}
    out.mkdir(parents=True, exist_ok=True)
    (out / layout.dataset_name("test")).write_text(json.dumps(doc))
    return doc


def fabricate_predictions(doc: dict, per_gt: int, false_positives: int, rng) -> list[dict]:
    """``per_gt`` jittered copies of every ground truth (centre, size, yaw; score ~ closeness) and
    ``false_positives`` random boxes per image, all with a 2D box."""
    anns = doc["annotations"]
    n = len(anns) * per_gt
    src = np.repeat(np.arange(len(anns)), per_gt)
    center = np.array([anns[i]["center_cam"] for i in src])
    dims = np.array([anns[i]["dimensions"] for i in src])
    R0 = np.array([anns[i]["R_cam"] for i in src])
    noise = rng.normal(0, 1, (n, 5))
    center = center + noise[:, :3] * 0.05 * dims.max(axis=1, keepdims=True)
    dims = dims * np.exp(0.1 * noise[:, 3:4])
    R = R0 @ _rotations(0.15 * noise[:, 4])
    score = np.clip(1.0 - 0.2 * np.linalg.norm(noise, axis=1) / 3 + rng.normal(0, 0.05, n), 0.01, 1.0)
    image_ids = [anns[i]["image_id"] for i in src]
    cats = [anns[i]["category_id"] for i in src]
    n_img = len(doc["images"])
    m = n_img * false_positives
    if m:
        z = rng.uniform(2.0, 30.0, m)
        center = np.vstack([center, np.column_stack([rng.uniform(-0.25, 0.25, m) * z,
                                                     rng.uniform(-0.15, 0.15, m) * z, z])])
        dims = np.vstack([dims, rng.uniform(0.3, 0.9, (m, 3))])
        R = np.concatenate([R, _rotations(rng.uniform(-np.pi, np.pi, m))])
        score = np.concatenate([score, rng.uniform(0.01, 0.6, m)])
        image_ids += list(np.repeat(np.arange(1, n_img + 1), false_positives))
        cats += list(rng.integers(0, 2, m))
    boxes = _xyxy(_corners(center, R, dims))
    return [{"image_id": int(image_ids[k]), "category_id": int(cats[k]), "score": float(score[k]),
             "bbox": [boxes[k, 0], boxes[k, 1], boxes[k, 2] - boxes[k, 0], boxes[k, 3] - boxes[k, 1]],
             "center_cam": center[k].tolist(), "dimensions": dims[k].tolist(), "R_cam": R[k].tolist()}
            for k in range(len(score))]


def _case(out: Path, label: str, n_images: int, per_image: int, per_gt: int, false_positives: int,
          meshes: bool, samples: int) -> None:
    from parcel3d.core import layout

    from ...analysis.evaluate import box_metrics, ground_truth, mesh_evaluation
    from ...analysis.release_io import load_split
    from parcel3d.core.analysis.predictions import load_predictions

    rng = np.random.default_rng(0)
    t = time.perf_counter()
    release = out / label
    doc = fabricate_release(release, n_images, per_image, rng)
    preds = fabricate_predictions(doc, per_gt, false_positives, rng)
    pred_path = release / "predictions.json"
    pred_path.write_text(json.dumps(preds))
    fab = time.perf_counter() - t
    print(f"{label}: {n_images} image(s), {len(doc['annotations'])} ground truths, {len(preds)} detections "
          f"(fabricated in numpy in {fab:.1f} s; {pred_path.stat().st_size / 2**20:.1f} MiB of predictions)")
    times = {}

    def timed(label, fn):
        t, c = time.perf_counter(), time.process_time()
        value = fn()
        times[label() if callable(label) else label] = (time.perf_counter() - t, time.process_time() - c)
        return value

    def read_split():
        return ground_truth(load_split(release, "test"), release / layout.dataset_name("test"))

    images, gts, categories = timed("read split", read_split)
    dets = timed("read + check predictions", lambda: load_predictions(pred_path, images, categories))
    m = timed("AP2D + AP3D", lambda: box_metrics(gts, dets, categories))
    if meshes:
        me = {}
        timed(lambda: f"mesh metrics ({me['compared_pairs']} of {me['pairs']} pairs compared, {samples} samples)",
              lambda: me.update(mesh_evaluation(release, gts, dets, categories, None, "omni3d", samples)))
    for k, (w, c) in times.items():
        print(f"  {k:<62} {w:8.2f} s wall {c:8.2f} s CPU")
    print(f"  {'total timed':<62} {sum(w for w, _ in times.values()):8.2f} s wall "
          f"{sum(c for _, c in times.values()):8.2f} s CPU   (AP3D {m['AP3D']['AP']:.1f}, AP2D {m['AP2D']['AP']:.1f})")


def bench_evaluate(out: Path, samples: int | None = None) -> None:
    """Wall time of the evaluation on (a) one image with 100,000 detections, (b) 1,300 and 13,000 images with 2."""
    from parcel3d.core import tolerances as tol

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "evaluate"
    samples = samples or tol.MESH_SAMPLES
    print()
    print(f"== bench: evaluate ({os.cpu_count()} cores; fabricated data, see farm/tools/bench/evaluate.py) ==")
    print("timed: the functions farm evaluate runs, without writing report.md / metrics.json / pr_curves.png")
    _case(out, "a-one-image", 1, 2, 49_990, 20, meshes=True, samples=samples)
    _case(out, "b-1300-images", 1_300, 2, 1, 0, meshes=False, samples=samples)  # (b) at a tenth: how it grows
    _case(out, "b-13000-images", 13_000, 2, 1, 0, meshes=False, samples=samples)
    print("  (b) mesh metrics not timed: each compared pair samples two surfaces (Mesh R-CNN's 10,000 "
          "points); see (a) for the per-pair cost")
