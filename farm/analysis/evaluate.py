"""``python -m farm evaluate``: AP2D / AP3D (Omni3D protocol) and mesh metrics of predictions on a split."""

from __future__ import annotations

import json
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.analysis import ap, mesh_ap, omni3d_gt
from parcel3d.core import tolerances as tol
from parcel3d.core.analysis.box_iou import BOX_FACES, iou_2d_matrix, iou_3d_matrices, iou_3d_matrix
from parcel3d.core.analysis.mesh_metrics import compare_meshes
from parcel3d.core.analysis.predictions import Detection, load_predictions
from parcel3d.core.geometry.camera import OMNI_TO_PIX3D

from ..progress import bar
from .release_io import AnalysisError, load_split, mesh_arrays

MESH_FRAMES = ("omni3d", "pix3d", "object")
#: Two triangles per box face, outward (corner order of core.geometry.cuboid_frame).
_CUBOID_TRIANGLES = np.array([[f[0], f[1], f[2]] for f in BOX_FACES] + [[f[0], f[2], f[3]] for f in BOX_FACES])


@dataclass
class GroundTruth:
    ann: dict
    box2d: np.ndarray | None   # (4,) xywh
    corners: np.ndarray         # (8, 3) camera frame
    ignore: bool


def ground_truth(doc: dict, path: Path) -> tuple[dict[int, dict], list[GroundTruth], dict[str, int]]:
    try:
        images = {int(im["id"]): im for im in doc["images"]}
        categories = {c["name"]: int(c["id"]) for c in doc["categories"]}
    except (KeyError, TypeError, ValueError):
        raise AnalysisError(path, "images need an 'id', categories an 'id' and a 'name'") from None
    gts = []
    for n, ann in enumerate(doc["annotations"]):
        try:
            if ann["image_id"] not in images:
                raise AnalysisError(path, f"annotation {ann.get('id')} refers to unknown image {ann['image_id']}")
            corners = np.asarray(ann["bbox3D_cam"], float).reshape(8, 3)
            for key, shape in (("center_cam", (3,)), ("R_cam", (3, 3)), ("dimensions", (3,))):
                np.asarray(ann[key], float).reshape(shape)
            if ann["category_id"] not in categories.values():
                raise AnalysisError(path, f"annotation {ann.get('id')} has unknown category {ann['category_id']}")
            ignore = omni3d_gt.is_ignored(ann, images[ann["image_id"]]["height"])
        except (KeyError, TypeError, ValueError) as exc:
            raise AnalysisError(path, f"annotation {n} (id {ann.get('id') if isinstance(ann, dict) else '?'}) is "
                                      f"malformed: {type(exc).__name__} {exc}") from None
        gts.append(GroundTruth(ann=ann, box2d=omni3d_gt.gt_box_2d(ann), corners=corners, ignore=ignore))
    return images, gts, categories


def _items(gts: list[GroundTruth], dets: list[Detection], mode: str) -> tuple[list[ap.Item], list[ap.Item]]:
    g_items, d_items = [], []
    for k, g in enumerate(gts):
        box = g.box2d if g.box2d is not None else np.zeros(4)
        if mode == "2D":
            g_items.append(ap.Item(id=k, image_id=g.ann["image_id"], category_id=g.ann["category_id"], box=box,
                                   range_value=float(box[2] * box[3]), ignore=g.ignore))
        else:
            g_items.append(ap.Item(id=k, image_id=g.ann["image_id"], category_id=g.ann["category_id"], box=g.corners,
                                   range_value=float(g.ann["center_cam"][2]), ignore=g.ignore))
    for d in dets:
        if mode == "2D":
            d_items.append(ap.Item(id=d.index, image_id=d.image_id, category_id=d.category_id, box=d.bbox,
                                   range_value=float(d.bbox[2] * d.bbox[3]), score=d.score))
        else:
            d_items.append(ap.Item(id=d.index, image_id=d.image_id, category_id=d.category_id, box=d.corners,
                                   range_value=d.depth, score=d.score))
    return g_items, d_items


def summarise(result: ap.Result, mode: str, categories: dict[str, int]) -> dict:
    """Omni3D's summary numbers (percent) plus per-category APs."""
    pct = lambda x: float(100.0 * x) if np.isfinite(x) else float("nan")  # noqa: E731
    reported = tol.REPORTED_3D if mode == "3D" else tol.REPORTED_2D
    ranges = [r[0] for r in result.params.ranges[1:]]
    out = {"AP": pct(ap.average_precision(result))}
    for t in reported:
        out[f"AP{round(100 * t)}"] = pct(ap.average_precision(result, iou=t))
    for r in ranges:
        out[f"AP-{r}"] = pct(ap.average_precision(result, range_label=r))
    for m in result.params.max_dets:
        out[f"AR{m}"] = pct(ap.average_recall(result, max_det=m))
    out["per_category"] = {}
    for name, cid in categories.items():
        c = {"AP": pct(ap.average_precision(result, category=cid))}
        for t in reported:
            c[f"AP{round(100 * t)}"] = pct(ap.average_precision(result, iou=t, category=cid))
        c["AR100"] = pct(ap.average_recall(result, max_det=max(result.params.max_dets), category=cid))
        out["per_category"][name] = c
    out["iou_thresholds"] = [round(float(t), 2) for t in result.params.iou_thresholds]
    out["pr_curves"] = {f"{t:.2f}": {name: _nan_list(ap.pr_curve(result, t, cid)[1]) for name, cid in
                                      {**categories, "overall": None}.items()} for t in reported}
    return out


def _nan_list(a) -> list:
    return [None if not np.isfinite(v) else round(float(v), 6) for v in a]


def outward_cuboid_triangles(corners: np.ndarray) -> np.ndarray:
    """(12, 3) int triangles of a box's (8, 3) corners, each wound so its normal points outwards."""
    tris = _CUBOID_TRIANGLES.copy()
    t = corners[tris]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    flip = np.einsum("ij,ij->i", n, t.mean(axis=1) - corners.mean(axis=0)) < 0
    tris[flip] = tris[flip][:, ::-1]
    return tris


def _det_mesh(det: Detection, meshes: Path | None, frame: str) -> tuple[np.ndarray, np.ndarray]:
    """The detection's mesh in the Omni3D camera frame: its OBJ, or its predicted cuboid."""
    if meshes is None:
        return det.corners, outward_cuboid_triangles(det.corners)
    path = meshes / det.mesh if det.mesh else meshes / f"{det.image_id}_{det.rank}.obj"
    if not path.is_file():
        raise AnalysisError(path, f"missing mesh of detection {det.index} (image {det.image_id}); name it "
                                  f"<image_id>_<rank>.obj or give 'mesh' in the predictions")
    v, f = mesh_arrays(path)
    if frame == "pix3d":
        v = v @ OMNI_TO_PIX3D.T
    elif frame == "object":
        c = det.corners
        axes = np.stack([c[1] - c[0], c[3] - c[0], c[4] - c[0]], axis=1)
        norms = np.linalg.norm(axes, axis=0)
        R = axes / norms if (norms > 0).all() else np.eye(3)  # a degenerate box has no frame of its own
        v = v @ R.T + c.mean(axis=0)
    return v, f


def mesh_evaluation(release: Path, gts: list[GroundTruth], dets: list[Detection], categories: dict[str, int],
                    meshes: Path | None, frame: str, samples: int) -> dict:
    """Mesh R-CNN metrics of (detection, ground truth) pairs of one image and category whose 2D
    boxes overlap with IoU > 0.5: the per-category means over each ground truth's best-scoring such
    detection, and Mesh AP.

    Only the pairs whose metrics decide a number are compared (each comparison samples two surfaces):
    each ground truth's best-scoring pair (the means) and the pairs Mesh AP asks for (those whose
    ground truth is still uncovered when their detection's turn comes); a pair never compared would
    not have changed any number. ``per_detection`` lists the compared pairs."""
    by_image: dict[tuple, list[int]] = {}
    for k, g in enumerate(gts):
        if g.box2d is not None:
            by_image.setdefault((g.ann["image_id"], g.ann["category_id"]), []).append(k)
    det_groups: dict[tuple, list[Detection]] = {}
    for d in dets:
        if (d.image_id, d.category_id) in by_image:
            det_groups.setdefault((d.image_id, d.category_id), []).append(d)
    dets = mesh_detections(dets)
    top = {d.index for d in dets}
    det_groups = {key: [d for d in group if d.index in top] for key, group in det_groups.items()}
    pairs = []
    for key, group in det_groups.items():
        ks = by_image[key]
        ious = iou_2d_matrix(np.array([d.bbox for d in group]), np.array([gts[k].box2d for k in ks]))
        for di, gi in zip(*np.nonzero(ious > tol.MESH_AP_BOX_IOU)):
            pairs.append((group[di], ks[gi], float(ious[di, gi])))
    pairs.sort(key=lambda p: (p[0].index, p[1]))  # file order, as before
    by_index = {d.index: d for d in dets}
    gt_cache: dict[int, tuple] = {}
    results: dict[tuple[int, int], dict] = {}
    score = {d.index: d.score for d in dets}
    best: dict[int, int] = {}  # each ground truth's best-scoring overlapping detection (first in file order)
    iou_of = {}
    for d, k, iou in pairs:
        iou_of[(d.index, k)] = iou
        if k not in best or score[d.index] > score[best[k]]:
            best[k] = d.index
    progress = bar(len(best), "mesh metrics", unit="pair")

    def metrics(det_index: int, k: int) -> dict:
        if (det_index, k) not in results:
            d = by_index[det_index]
            if k not in gt_cache:
                ann = gts[k].ann
                v, f = mesh_arrays(release / ann["model"])
                R, c = np.asarray(ann["R_cam"], float), np.asarray(ann["center_cam"], float)
                gt_cache[k] = (v @ R.T + c, f, float(max(ann["dimensions"])))
            gv, gf, ref = gt_cache[k]
            pv, pf = _det_mesh(d, meshes, frame)
            seed = zlib.crc32(f"{d.image_id}:{d.index}:{k}".encode())
            results[(det_index, k)] = {**compare_meshes(pv, pf, gv, gf, ref, samples=samples, seed=seed),
                                       "box_iou": iou_of[(det_index, k)]}
            if progress.n >= progress.total:
                progress.total += 1
            progress.update(1)
        return results[(det_index, k)]

    f1_key = f"f1@{tol.MESH_AP_F1_THRESHOLD:g}"
    with progress:
        for k, di in best.items():
            metrics(di, k)
        cands = [mesh_ap.MeshCandidate(det=d.index, gt=k, box_iou=iou, f1=None) for d, k, iou in pairs]
        aps = mesh_ap.mesh_ap([(d.index, d.image_id, d.category_id, d.score) for d in dets],
                              [(k, g.ann["image_id"], g.ann["category_id"], g.ignore) for k, g in enumerate(gts)],
                              cands, list(categories.values()), f1_of=lambda c: metrics(c.det, c.gt)[f1_key])
    out = {"source": "predicted meshes" if meshes else "predicted 3D boxes (cuboid meshes)",
           "frame": frame if meshes else None, "samples": samples, "pairs": len(pairs),
           "compared_pairs": len(results), "per_category": {}}
    names = {cid: name for name, cid in categories.items()}
    for cid, name in names.items():
        rows = [results[(best[k], k)] for k in best if gts[k].ann["category_id"] == cid and not gts[k].ignore]
        n_gt = sum(1 for g in gts if g.ann["category_id"] == cid and not g.ignore)
        entry = {"ground_truths": n_gt, "matched": len(rows), "mesh_AP": _pct(aps[cid]["ap"]),
                 "mesh_AP_tp": aps[cid]["tp"], "mesh_AP_fp": aps[cid]["fp"]}
        if rows:
            for key in rows[0]:
                entry[key] = float(np.mean([r[key] for r in rows]))
        out["per_category"][name] = entry
    out["per_detection"] = [{"detection": d.index, "image_id": d.image_id, "ground_truth_annotation":
                             gts[k].ann.get("id"), **{kk: round(vv, 6) for kk, vv in results[(d.index, k)].items()}}
                            for d, k, _ in pairs if (d.index, k) in results]
    return out


def mesh_detections(dets: list[Detection]) -> list[Detection]:
    """The detections the mesh evaluation takes, in file order: per (image, category) the top
    ``maxDets`` (100) by score, ties in file order, as the box AP matches them (and as Mesh R-CNN /
    Cube R-CNN models output at most 100 per image)."""
    groups: dict[tuple, list[Detection]] = {}
    for d in dets:
        groups.setdefault((d.image_id, d.category_id), []).append(d)
    keep = set()
    for group in groups.values():
        order = np.argsort([-d.score for d in group], kind="mergesort")[:max(tol.MAX_DETS)]
        keep.update(group[i].index for i in order)
    return [d for d in dets if d.index in keep]


def _pct(x: float) -> float:
    return float(100.0 * x) if np.isfinite(x) else float("nan")


def box_metrics(gts: list[GroundTruth], dets: list[Detection], categories: dict[str, int]) -> dict:
    """``{"AP2D": ..., "AP3D": ...}``: the Omni3D box evaluation of :func:`run_evaluate` (a progress bar
    per mode over the (image, category) groups; only each group's top ``maxDets`` detections by score
    are matched, so only their IoUs are computed)."""
    out = {}
    cat_ids = tuple(categories.values())
    for mode, params, iou_fn in (("2D", ap.params_2d(cat_ids), iou_2d_matrix), ("3D", ap.params_3d(cat_ids), iou_3d_matrix)):
        g_items, d_items = _items(gts, dets, mode)
        keys = {(i.image_id, i.category_id) for i in g_items + d_items}
        with bar(len(keys), f"AP{mode}", unit="image") as progress:
            def counted(d, g, fn=iou_fn):
                progress.update(1)
                return fn(d, g)

            def batched(blocks, step=2048):  # 3D: vectorised over many (image, category) groups at once
                out = []
                for s in range(0, len(blocks), step):
                    out += iou_3d_matrices(blocks[s:s + step])
                    progress.update(min(step, len(blocks) - s))
                return out
            result = ap.evaluate(g_items, d_items, counted, params, iou_batch=batched if mode == "3D" else None)
            progress.update(len(keys) - progress.n)
        out[f"AP{mode}"] = summarise(result, mode, categories)
    return out


def run_evaluate(release: Path, split: str, predictions: Path, meshes: Path | None, frame: str, out: Path | None,
                 samples: int = tol.MESH_SAMPLES) -> dict:
    from .eval_report import write_outputs

    t0 = time.perf_counter()
    release = Path(release)
    doc = load_split(release, split)
    split_path = release / layout.dataset_name(split)
    images, gts, categories = ground_truth(doc, split_path)
    if meshes is not None and not Path(meshes).is_dir():
        raise AnalysisError(meshes, "meshes folder does not exist")
    dets = load_predictions(predictions, images, categories)
    metrics = {"release": str(release), "split": split, "predictions": str(predictions),
               "counts": {"images": len(images), "ground_truths": len(gts),
                          "ignored_ground_truths": sum(g.ignore for g in gts), "detections": len(dets),
                          "per_category": {name: sum(1 for g in gts if g.ann["category_id"] == cid)
                                           for name, cid in categories.items()}}}
    metrics.update(box_metrics(gts, dets, categories))
    metrics["mesh"] = mesh_evaluation(release, gts, dets, categories, Path(meshes) if meshes else None, frame, samples)
    metrics["protocol"] = protocol_notes()
    metrics["seconds"] = round(time.perf_counter() - t0, 3)
    out = Path(out) if out else release / "analysis" / "evaluate" / f"{split}-{Path(predictions).stem}"
    write_outputs(metrics, out)
    return metrics


def protocol_notes() -> dict:
    return {
        "AP3D": "Omni3D: IoU 0.05:0.05:0.50, 101 recall points, maxDets 100, depth ranges near [0, 10] m, "
                "medium [10, 35] m, far [35, 1e5] m; exact oriented-box IoU (convex polyhedron intersection)",
        "AP2D": "Omni3D 2D mode (COCO): IoU 0.50:0.05:0.95, area ranges small < 32^2 < medium < 96^2 < large; "
                "ground-truth box = bbox2D_trunc",
        "ignore": f"Cube R-CNN test filters: visibility <= {tol.IGNORE_VISIBILITY_MAX}, truncation >= "
                  f"{tol.IGNORE_TRUNCATION_MIN}, 2D height <= {tol.IGNORE_MIN_HEIGHT_FRAC} x image height, "
                  "behind camera / invalid 3D / depth_error > 0.5",
        "mesh": "Mesh R-CNN: 10,000 samples per surface, both meshes scaled so the GT box's longest edge is 10 "
                "(gt-10), Chamfer-L2, normal consistency, precision/recall/F1 at 0.1..0.5 (percent); Mesh AP: "
                "TP when 2D box IoU > 0.5 with an uncovered GT of the same category and F1@0.3 > 0.5, VOC AP; "
                "per image and category the top 100 detections by score (maxDets); a predicted mesh without "
                "area (degenerate box) is sampled at its vertices with zero normals",
    }


def gt_as_predictions(doc: dict) -> list[dict]:
    """The split's ground truth written as detections (score 1): the sanity check that scores 100."""
    return [{"image_id": a["image_id"], "category_id": a["category_id"], "score": 1.0,
             "bbox": omni3d_gt.gt_box_2d(a).tolist(), "center_cam": a["center_cam"], "dimensions": a["dimensions"],
             "R_cam": a["R_cam"], "bbox3D": a["bbox3D_cam"]} for a in doc["annotations"]]


def json_ready(obj):
    """NaN / infinity -> None (strict JSON), numpy scalars -> Python numbers, recursively."""
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def dump(obj, path: Path) -> None:
    from parcel3d.core.io.atomic import write_text_atomic

    write_text_atomic(path, json.dumps(json_ready(obj), indent=1) + "\n")

