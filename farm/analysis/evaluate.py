"""``python -m farm evaluate``: AP2D (COCO's protocol, or Omni3D's 2D mode), mask AP, AP3D (Omni3D)
and mesh metrics of predictions on a split, and the per-image table."""

from __future__ import annotations

import json
import time
import zlib
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core import tolerances as tol
from parcel3d.core.analysis import ap, coco2d, mesh_ap, omni3d_gt, per_image
from parcel3d.core.analysis.ap_summary import pct as _pct, summarise
from parcel3d.core.analysis.box_iou import BOX_FACES, iou_2d_matrix, iou_3d_matrices, iou_3d_matrix
from parcel3d.core.analysis.ground_truth import GroundTruth, check_coco, parse_ground_truth
from parcel3d.core.analysis.mesh_metrics import compare_meshes
from parcel3d.core.analysis.predictions import Detection, load_predictions
from parcel3d.core.geometry.camera import OMNI_TO_PIX3D

from ..progress import bar
from .release_io import AnalysisError, load_split, mesh_arrays

MESH_FRAMES = ("omni3d", "pix3d", "object")
#: --ap2d-mode: COCO's protocol on the annotations' ``bbox`` (default), or Omni3D's 2D mode.
AP2D_MODES = ("coco", "omni3d")
NO_3D = "not computed: predictions carry no 3D box"
#: Two triangles per box face, outward (corner order of core.geometry.cuboid_frame).
_CUBOID_TRIANGLES = np.array([[f[0], f[1], f[2]] for f in BOX_FACES] + [[f[0], f[2], f[3]] for f in BOX_FACES])


def ground_truth(doc: dict, path: Path) -> tuple[dict[int, dict], list[GroundTruth], dict[str, int]]:
    """(images, annotations, categories) of a split: :func:`parcel3d.core.analysis.ground_truth.parse_ground_truth`."""
    return parse_ground_truth(doc, path)


def _items(gts: list[GroundTruth], dets: list[Detection], mode: str) -> tuple[list[ap.Item], list[ap.Item]]:
    """Omni3D items: ``mode`` "2D" (``bbox2D_trunc``, box area ranges) or "3D" (corners, depth ranges)."""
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


def lacking(dets: list[Detection], has, what: str) -> str | None:
    """Why a metric that needs ``what`` on every detection is not computed (None when all have it)."""
    without = [d for d in dets if not has(d)]
    if not without:
        return None
    if len(without) == len(dets):
        return f"not computed: predictions carry no {what}"
    return (f"not computed: {len(without)} of {len(dets)} detections carry no {what} (first: detection "
            f"{without[0].index}); it needs one on every detection")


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
    from parcel3d.core.names import inside

    # a 'mesh' key names a file inside --meshes, never elsewhere on the machine
    path = inside(meshes, det.mesh, "detection's 'mesh'", meshes) if det.mesh else meshes / f"{det.image_id}_{det.rank}.obj"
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
                    meshes: Path | None, frame: str, samples: int, box_mode: str = "omni3d") -> dict:
    """Mesh R-CNN metrics of (detection, ground truth) pairs of one image and category whose 2D
    boxes overlap with IoU > 0.5: the per-category means over each ground truth's best-scoring such
    detection, and Mesh AP. The ground truth's 2D box is the one of ``box_mode`` (the AP2D mode:
    "coco" ``bbox``, "omni3d" ``bbox2D_trunc``).

    Only the pairs whose metrics decide a number are compared (each comparison samples two surfaces):
    each ground truth's best-scoring pair (the means) and the pairs Mesh AP asks for (those whose
    ground truth is still uncovered when their detection's turn comes); a pair never compared would
    not have changed any number. ``per_detection`` lists the compared pairs."""
    by_image: dict[tuple, list[int]] = {}
    for k, g in enumerate(gts):
        if g.box_2d(box_mode) is not None:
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
        ious = iou_2d_matrix(np.array([d.bbox for d in group]), np.array([gts[k].box_2d(box_mode) for k in ks]))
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


def box_metrics(gts: list[GroundTruth], dets: list[Detection], categories: dict[str, int], ap2d_mode: str = "coco",
                results: dict | None = None, images: dict | None = None, path=None) -> dict:
    """``{"AP2D": ..., "APmask": ..., "AP3D": ...}``: the box and mask evaluations of :func:`run_evaluate`
    (a progress bar per evaluation over the (image, category) groups; only each group's top
    ``maxDets`` detections by score are matched, so only their IoUs are computed).

    AP2D follows ``ap2d_mode``; mask AP (COCO's protocol) is computed when every detection has a
    ``segmentation``, AP3D when every detection has a 3D box; otherwise the entry is
    ``{"computed": False, "reason": ...}``. ``results`` (optional) receives the :class:`ap.Result`
    per key "2D", "mask", "3D". ``images`` (id -> record) is needed for masks."""
    if ap2d_mode not in AP2D_MODES:
        raise ValueError(f"ap2d_mode must be one of {AP2D_MODES}, not {ap2d_mode!r}")
    out = {}
    cat_ids = tuple(categories.values())
    mask_reason = lacking(dets, lambda d: d.rle is not None, "segmentation") if dets else \
        "not computed: predictions carry no segmentation"
    if ap2d_mode == "coco" or mask_reason is None:
        check_coco(gts, images or {}, path, boxes=ap2d_mode == "coco", masks=mask_reason is None)
    runs = []
    if ap2d_mode == "coco":
        runs.append(("AP2D", "2D", coco2d.params(cat_ids), *coco2d.items(gts, dets, "bbox"), coco2d.bbox_iou))
    else:
        runs.append(("AP2D", "2D", ap.params_2d(cat_ids), *_items(gts, dets, "2D"), None))
    if mask_reason is None:
        runs.append(("APmask", "mask", coco2d.params(cat_ids), *coco2d.items(gts, dets, "segm"), coco2d.mask_iou))
    else:
        out["APmask"] = {"computed": False, "reason": mask_reason}
    reason_3d = lacking(dets, lambda d: d.has_3d, "3D box")
    if reason_3d is None:
        runs.append(("AP3D", "3D", ap.params_3d(cat_ids), *_items(gts, dets, "3D"), None))
    else:
        out["AP3D"] = {"computed": False, "reason": reason_3d}
    for name, key, params, g_items, d_items, iou_items in runs:
        keys = {(i.image_id, i.category_id) for i in g_items + d_items}
        with bar(len(keys), name, unit="image") as progress:
            def counted(d, g, fn=iou_3d_matrix if key == "3D" else iou_2d_matrix):
                progress.update(1)
                return fn(d, g)

            def counted_items(d, g, fn=iou_items):
                progress.update(1)
                return fn(d, g)

            def batched(blocks, step=2048):  # 3D: vectorised over many (image, category) groups at once
                res = []
                for s in range(0, len(blocks), step):
                    res += iou_3d_matrices(blocks[s:s + step])
                    progress.update(min(step, len(blocks) - s))
                return res
            result = ap.evaluate(g_items, d_items, counted, params, iou_batch=batched if key == "3D" else None,
                                 iou_items=counted_items if iou_items is not None else None)
            progress.update(len(keys) - progress.n)
        out[name] = {"computed": True, **summarise(result, "3D" if key == "3D" else "2D", categories)}
        if results is not None:
            results[key] = result
    out["AP2D"].update(mode=ap2d_mode, gt_box="bbox" if ap2d_mode == "coco" else "bbox2D_trunc")
    return {k: out[k] for k in ("AP2D", "APmask", "AP3D")}


def small_split_warnings(gts: list[GroundTruth], categories: dict[str, int], ap2d_mode: str) -> list[str]:
    """One line per category with fewer than ``MIN_GT_PER_CATEGORY`` ground truths that AP2D counts
    (COCO: not crowd; omni3d mode: not ignored)."""
    out = []
    for name, cid in categories.items():
        n = sum(1 for g in gts if g.ann["category_id"] == cid and not (g.crowd if ap2d_mode == "coco" else g.ignore))
        if n == 0:
            out.append(f"AP for '{name}' is not defined: the split has no ground truth of it")
        elif n < tol.MIN_GT_PER_CATEGORY:
            out.append(f"AP for '{name}' rests on {n} ground truth{'' if n == 1 else 's'}: it means little")
    return out


def run_evaluate(release: Path, split: str, predictions: Path, meshes: Path | None, frame: str, out: Path | None,
                 samples: int = tol.MESH_SAMPLES, ap2d_mode: str = "coco") -> dict:
    from .eval_report import write_outputs

    t0 = time.perf_counter()
    if ap2d_mode not in AP2D_MODES:
        raise AnalysisError(None, f"--ap2d-mode must be one of {', '.join(AP2D_MODES)}, not {ap2d_mode!r}")
    release = Path(release)
    doc = load_split(release, split)
    split_path = release / layout.dataset_name(split)
    images, gts, categories = ground_truth(doc, split_path)
    if meshes is not None and not Path(meshes).is_dir():
        raise AnalysisError(meshes, "meshes folder does not exist")
    dets = load_predictions(predictions, images, categories)
    metrics = {"release": str(release), "split": split, "predictions": str(predictions), "ap2d_mode": ap2d_mode,
               "counts": {"images": len(images), "ground_truths": len(gts),
                          "ignored_ground_truths": sum(g.ignore for g in gts),
                          "crowd_ground_truths": sum(g.crowd for g in gts), "detections": len(dets),
                          "detections_with_3d_box": sum(d.has_3d for d in dets),
                          "detections_with_mask": sum(d.rle is not None for d in dets),
                          "per_category": {name: sum(1 for g in gts if g.ann["category_id"] == cid)
                                           for name, cid in categories.items()}}}
    results: dict = {}
    metrics.update(box_metrics(gts, dets, categories, ap2d_mode, results=results, images=images, path=split_path))
    mesh_reason = lacking(dets, lambda d: d.has_3d, "3D box") if meshes is None or frame == "object" else None
    if mesh_reason is None:
        metrics["mesh"] = {"computed": True, **mesh_evaluation(release, gts, dets, categories,
                                                               Path(meshes) if meshes else None, frame, samples,
                                                               box_mode=ap2d_mode)}
    else:
        hint = " (and no --meshes)" if meshes is None else " (--mesh-frame object places meshes in it)"
        metrics["mesh"] = {"computed": False, "reason": mesh_reason + hint}
    rows = per_image.table(images, [(g.ann["image_id"], g.ann.get("id")) for g in gts], results["2D"],
                           results.get("3D"))
    metrics["per_image"] = {"file": "per_image.csv", "iou_2d": per_image.IOU_2D,
                            "iou_3d": per_image.IOU_3D if "3D" in results else None, **per_image.summary(rows)}
    # what was skipped (a box-only file lacking masks is no news; some with and some without is)
    metrics["notes"] = [f"{k}: {metrics[k]['reason']}" for k in ("APmask", "AP3D", "mesh") if not metrics[k]["computed"]
                        and (k != "APmask" or metrics["counts"]["detections_with_mask"])]
    metrics["warnings"] = small_split_warnings(gts, categories, ap2d_mode)
    for line in metrics["notes"]:
        print(f"evaluate: {line}")
    for line in metrics["warnings"]:
        print(f"evaluate: warning: {line}")
    metrics["protocol"] = protocol_notes(ap2d_mode)
    metrics["seconds"] = round(time.perf_counter() - t0, 3)
    out = Path(out) if out else release / "analysis" / "evaluate" / f"{split}-{Path(predictions).stem}"
    write_outputs(metrics, out, rows)
    return metrics


def protocol_notes(ap2d_mode: str = "coco") -> dict:
    coco = ("COCO (pycocotools COCOeval, iouType 'bbox'): IoU 0.50:0.05:0.95, 101 recall points, maxDets "
            "1/10/100, area ranges small < 32^2 < medium < 96^2 < large from the annotations' 'area' "
            "(detections: w x h of the bbox the file gives, else the mask's area, as COCO.loadRes); "
            "ground-truth box = 'bbox' (tight box of the mask); only iscrowd ground truths are ignored")
    omni = ("Omni3D 2D mode (--ap2d-mode omni3d): COCO's IoU 0.50:0.95 and area ranges (of the box's w x h); "
            "ground-truth box = bbox2D_trunc; Cube R-CNN's ignore filters")
    ap2d = coco if ap2d_mode == "coco" else omni
    return {
        "AP2D": ap2d,
        "APmask": "COCO (COCOeval, iouType 'segm'), when every detection has a 'segmentation': ground-truth "
                  "masks = the annotations' 'segmentation' RLE, area ranges and detection areas as AP2D in COCO "
                  "mode, whatever --ap2d-mode; mask IoU by pycocotools' mask.iou, matching ours",
        "AP3D": "Omni3D: IoU 0.05:0.05:0.50, 101 recall points, maxDets 100, depth ranges near [0, 10] m, "
                "medium [10, 35] m, far [35, 1e5] m; exact oriented-box IoU (convex polyhedron intersection); "
                "computed when every detection has a 3D box",
        "ignore": f"Cube R-CNN test filters (AP3D, mesh metrics{', AP2D' if ap2d_mode == 'omni3d' else ''}): "
                  f"visibility <= {tol.IGNORE_VISIBILITY_MAX}, truncation >= "
                  f"{tol.IGNORE_TRUNCATION_MIN}, 2D height <= {tol.IGNORE_MIN_HEIGHT_FRAC} x image height, "
                  "behind camera / invalid 3D / depth_error > 0.5",
        "mesh": "Mesh R-CNN: 10,000 samples per surface, both meshes scaled so the GT box's longest edge is 10 "
                "(gt-10), Chamfer-L2, normal consistency, precision/recall/F1 at 0.1..0.5 (percent); Mesh AP: "
                "TP when 2D box IoU > 0.5 with an uncovered GT of the same category (GT box of the AP2D mode) "
                "and F1@0.3 > 0.5, VOC AP; per image and category the top 100 detections by score (maxDets); "
                "a predicted mesh without area (degenerate box) is sampled at its vertices with zero normals",
        "per_image": f"per_image.csv: COCO matching at 2D IoU {per_image.IOU_2D} (and 3D IoU {per_image.IOU_3D}), "
                     "range all, top 100 detections per image and category",
        "small_split": f"a category with fewer than {tol.MIN_GT_PER_CATEGORY} ground truths gets a warning",
    }


def gt_as_predictions(doc: dict, ap2d_mode: str = "coco") -> list[dict]:
    """The split's ground truth written as detections (score 1): the sanity check that scores 100.

    The 2D box is the one ``ap2d_mode`` evaluates (``bbox`` or ``bbox2D_trunc``; left out when the
    annotation has none, so the projected 3D box stands in), the mask the annotation's ``segmentation``."""
    out = []
    for a in doc["annotations"]:
        box = a.get("bbox") if ap2d_mode == "coco" else omni3d_gt.gt_box_2d(a)
        box = None if box is None else [float(v) for v in box]
        p = {"image_id": a["image_id"], "category_id": a["category_id"], "score": 1.0}
        if box is not None and box[2] >= 0 and box[3] >= 0:
            p["bbox"] = box
        if a.get("segmentation") is not None:
            p["segmentation"] = a["segmentation"]
        out.append({**p, "center_cam": a["center_cam"], "dimensions": a["dimensions"], "R_cam": a["R_cam"],
                    "bbox3D": a["bbox3D_cam"]})
    return out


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

