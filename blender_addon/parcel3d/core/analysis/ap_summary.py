"""The numbers ``evaluate`` reports from an accumulated :class:`.ap.Result`."""

from __future__ import annotations

import numpy as np

from . import ap
from .. import tolerances as tol


def pct(x: float) -> float:
    """A fraction as percent; NaN stays NaN."""
    return float(100.0 * x) if np.isfinite(x) else float("nan")


def _nan_list(a) -> list:
    return [None if not np.isfinite(v) else round(float(v), 6) for v in a]


def summarise(result: ap.Result, mode: str, categories: dict[str, int]) -> dict:
    """Summary numbers (percent) plus per-category APs and the PR curves.

    ``mode`` "3D" reports AP@15/25/50 and the depth ranges, "2D" AP@50/75/95 and the area ranges.
    Keys: ``AP``, ``AP<t>``, ``AP-<range>``, ``AR<maxDets>``, ``AR-<range>`` (at the largest maxDets),
    ``per_category``, ``iou_thresholds``, ``pr_curves``; for "2D" also ``coco_stats``.
    """
    reported = tol.REPORTED_3D if mode == "3D" else tol.REPORTED_2D
    ranges = [r[0] for r in result.params.ranges[1:]]
    out = {"AP": pct(ap.average_precision(result))}
    for t in reported:
        out[f"AP{round(100 * t)}"] = pct(ap.average_precision(result, iou=t))
    for r in ranges:
        out[f"AP-{r}"] = pct(ap.average_precision(result, range_label=r))
    for m in result.params.max_dets:
        out[f"AR{m}"] = pct(ap.average_recall(result, max_det=m))
    for r in ranges:
        out[f"AR-{r}"] = pct(ap.average_recall(result, max_det=max(result.params.max_dets), range_label=r))
    out["per_category"] = {}
    for name, cid in categories.items():
        c = {"AP": pct(ap.average_precision(result, category=cid))}
        for t in reported:
            c[f"AP{round(100 * t)}"] = pct(ap.average_precision(result, iou=t, category=cid))
        c["AR100"] = pct(ap.average_recall(result, max_det=max(result.params.max_dets), category=cid))
        out["per_category"][name] = c
    out["iou_thresholds"] = [round(float(t), 2) for t in result.params.iou_thresholds]
    if mode == "2D":
        out["coco_stats"] = coco_stats(result)
    out["pr_curves"] = {f"{t:.2f}": {name: _nan_list(ap.pr_curve(result, t, cid)[1]) for name, cid in
                                      {**categories, "overall": None}.items()} for t in reported}
    return out


def coco_stats(result: ap.Result) -> list[float]:
    """The 12 numbers of ``COCOeval.summarize`` (fractions, -1 where nothing has ground truth), in its
    order: AP, AP50, AP75, AP small / medium / large, AR1, AR10, AR100, AR small / medium / large."""
    md = max(result.params.max_dets)
    labels = [r[0] for r in result.params.ranges]
    vals = [ap.average_precision(result), ap.average_precision(result, iou=0.5), ap.average_precision(result, iou=0.75)]
    vals += [ap.average_precision(result, range_label=r) for r in labels[1:4]]
    vals += [ap.average_recall(result, max_det=m) for m in result.params.max_dets]
    vals += [ap.average_recall(result, max_det=md, range_label=r) for r in labels[1:4]]
    return [float(v) if np.isfinite(v) else -1.0 for v in vals]
