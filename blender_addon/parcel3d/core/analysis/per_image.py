"""The per-image table of ``evaluate`` (``per_image.csv``): what each image's detections hit and miss.

Read from the AP matching itself (:attr:`.ap.Result.matches`, range "all", the top ``maxDets``
detections per image and category by score) at one IoU threshold: 0.5 for 2D boxes, 0.25 for 3D boxes.
"""

from __future__ import annotations

import csv
import io

import numpy as np

from . import ap

#: (column, meaning) of per_image.csv, in order; "_2d" columns at 2D IoU 0.5, "_3d" at 3D IoU 0.25
#: (empty when the predictions carry no 3D box).
COLUMNS = (
    ("image_id", "the image's id"),
    ("file", "the image's file_path in the split"),
    ("gt", "ground truths (annotations) in the image"),
    ("gt_ignored_2d", "of them ignored by the AP2D protocol (COCO: crowd; omni3d mode: Cube R-CNN's filters)"),
    ("detections", "detections evaluated: the top 100 per category by score (maxDets)"),
    ("tp_2d", "detections matched to a ground truth that counts"),
    ("fp_2d", "detections matched to none (false positives)"),
    ("dt_ignored_2d", "detections matched to an ignored ground truth (neither true nor false positive)"),
    ("missed_2d", "ground truths that count and that no detection matched"),
    ("gt_ids", "the ground truths' annotation ids, ';'-separated, in file order"),
    ("best_iou_2d", "per ground truth (gt_ids order) its highest 2D IoU with an evaluated detection of its "
                    "category (0 without one)"),
    ("gt_ignored_3d", "ground truths ignored by AP3D (Cube R-CNN's filters)"),
    ("tp_3d", "as tp_2d, 3D IoU 0.25"),
    ("fp_3d", "as fp_2d, 3D IoU 0.25"),
    ("dt_ignored_3d", "as dt_ignored_2d, 3D IoU 0.25"),
    ("missed_3d", "as missed_2d, 3D IoU 0.25"),
    ("best_iou_3d", "as best_iou_2d, 3D IoU"),
)
IOU_2D = 0.5
IOU_3D = 0.25


def _counts(result: ap.Result, iou: float) -> tuple[dict[int, dict], dict[int, float]]:
    """Per image id: {gt_ignored, detections, tp, fp, dt_ignored, missed}; per ground-truth item id:
    its best IoU."""
    t = np.where(np.isclose(result.params.iou_thresholds, iou))[0]
    if not len(t):
        raise ValueError(f"IoU {iou} is not one of the evaluated thresholds")
    ti = int(t[0])
    per: dict[int, dict] = {}
    best: dict[int, float] = {}
    for (img, _cat), e in result.matches.items():
        c = per.setdefault(img, dict.fromkeys(("gt_ignored", "detections", "tp", "fp", "dt_ignored", "missed"), 0))
        matched, ign = e["matched"][ti], e["dt_ignore"][ti]
        g_ign = e["gt_ignore"]
        c["gt_ignored"] += int(g_ign.sum())
        c["detections"] += len(e["dt_ids"])
        c["tp"] += int((matched & ~ign).sum())
        c["fp"] += int((~matched & ~ign).sum())
        c["dt_ignored"] += int(ign.sum())
        c["missed"] += int((~e["gt_matched"][ti] & ~g_ign).sum())
        ious = e["ious"]
        for j, gid in enumerate(e["gt_ids"]):
            best[gid] = float(ious[:, j].max()) if len(ious) else 0.0
    return per, best


def table(images: dict[int, dict], gts: list[tuple[int, int | None]], result_2d: ap.Result,
          result_3d: ap.Result | None = None) -> list[dict]:
    """One row (dict keyed by :data:`COLUMNS`) per image, in image-id order.

    Parameters
    ----------
    images : image id -> image record (``file_path``)
    gts : per ground truth, in file order, (image id, annotation id); its position is the ground-truth
        item id the results were evaluated with
    result_2d, result_3d : the AP2D and (optional) AP3D evaluations
    """
    per_gt: dict[int, list[int]] = {}
    for k, (img, _) in enumerate(gts):
        per_gt.setdefault(img, []).append(k)
    c2, b2 = _counts(result_2d, IOU_2D)
    c3, b3 = _counts(result_3d, IOU_3D) if result_3d is not None else ({}, {})
    zero = dict.fromkeys(("gt_ignored", "detections", "tp", "fp", "dt_ignored", "missed"), 0)
    rows = []
    for img in sorted(images):
        ks = per_gt.get(img, [])
        a, b = c2.get(img, zero), c3.get(img, zero)
        row = {"image_id": img, "file": images[img].get("file_path", images[img].get("file_name", "")),
               "gt": len(ks), "gt_ignored_2d": a["gt_ignored"], "detections": a["detections"], "tp_2d": a["tp"],
               "fp_2d": a["fp"], "dt_ignored_2d": a["dt_ignored"], "missed_2d": a["missed"],
               "gt_ids": ";".join(str(gts[k][1]) for k in ks),
               "best_iou_2d": ";".join(f"{b2.get(k, 0.0):.4f}" for k in ks)}
        if result_3d is not None:
            row.update({"gt_ignored_3d": b["gt_ignored"], "tp_3d": b["tp"], "fp_3d": b["fp"],
                        "dt_ignored_3d": b["dt_ignored"], "missed_3d": b["missed"],
                        "best_iou_3d": ";".join(f"{b3.get(k, 0.0):.4f}" for k in ks)})
        else:
            row.update(dict.fromkeys(("gt_ignored_3d", "tp_3d", "fp_3d", "dt_ignored_3d", "missed_3d", "best_iou_3d"), ""))
        rows.append(row)
    return rows


def csv_text(rows: list[dict]) -> str:
    """The rows as CSV text with a header line (:data:`COLUMNS`)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=[c for c, _ in COLUMNS], lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def summary(rows: list[dict], worst: int = 10) -> dict:
    """Image counts (without ground truth; every ground truth found and no false positive; with misses;
    with false positives, at 2D IoU 0.5) and the ``worst`` images by misses + false positives."""
    bad = sorted((r for r in rows if r["missed_2d"] or r["fp_2d"]),
                 key=lambda r: (-(r["missed_2d"] + r["fp_2d"]), r["image_id"]))
    return {"images": len(rows), "without_ground_truth": sum(1 for r in rows if r["gt"] == 0),
            "clean": sum(1 for r in rows if not r["missed_2d"] and not r["fp_2d"]),
            "with_misses": sum(1 for r in rows if r["missed_2d"]),
            "with_false_positives": sum(1 for r in rows if r["fp_2d"]),
            "worst": [{k: r[k] for k in ("image_id", "file", "gt", "detections", "tp_2d", "fp_2d", "missed_2d",
                                         "best_iou_2d")} for r in bad[:worst]]}
