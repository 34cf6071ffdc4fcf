"""Average precision: COCO's protocol (pycocotools ``COCOeval``), and Omni3D's (the same with 3D boxes
and depth ranges).

Our own implementation of the semantics of ``COCOeval`` and of ``Omni3Deval``
(cubercnn/evaluation/omni3d_evaluation.py), which wraps it; the IoU (2D boxes, masks, 3D boxes) is
the caller's:

- per (image, category): detections sorted by score (at most ``maxDets``), each greedily matched to
  the best still-unmatched ground truth with IoU >= t; ground truths flagged *ignore*, or whose range
  value (2D: box area, 3D: centre depth) is outside the range, are matched last and make their
  detection *ignored* instead of a true positive; unmatched detections outside the range are ignored;
  a *crowd* ground truth (COCO ``iscrowd``; the caller flags it ignored too) stays available after a
  match, so any number of detections can land on it;
- per category and range: detections of all images sorted by score, cumulative TP / FP, precision made
  monotone from the right, sampled at 101 recall points (``searchsorted(..., side='left')``);
- AP = mean of those precisions over IoU thresholds and recall points (and categories for the
  overall number), ignoring entries of categories without ground truth (-1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import tolerances as tol


@dataclass
class Params:
    """What to evaluate. ``ranges`` are ``(label, low, high)``, the first one being "all"."""

    iou_thresholds: np.ndarray
    ranges: tuple
    recall_points: np.ndarray = field(default_factory=lambda: tol.RECALL_POINTS.copy())
    max_dets: tuple = tol.MAX_DETS
    category_ids: tuple = (0, 1)


def params_3d(category_ids=(0, 1)) -> Params:
    return Params(iou_thresholds=tol.IOU_THRESHOLDS_3D.copy(), ranges=tol.DEPTH_RANGES, category_ids=tuple(category_ids))


def params_2d(category_ids=(0, 1)) -> Params:
    return Params(iou_thresholds=tol.IOU_THRESHOLDS_2D.copy(), ranges=tol.AREA_RANGES, category_ids=tuple(category_ids))


@dataclass
class Item:
    """One ground truth or detection of one image.

    ``box`` is whatever the IoU function takes ((4,) xywh, (8, 3) corners or a COCO RLE dict);
    ``range_value`` the area (2D) or centre depth (3D); ``score`` is 1 for ground truths; ``crowd``
    marks a COCO crowd region (ground truths only).
    """

    id: int
    image_id: int
    category_id: int
    box: np.ndarray
    range_value: float
    score: float = 1.0
    ignore: bool = False
    crowd: bool = False


@dataclass
class Result:
    """Accumulated evaluation.

    precision : (T, R, K, A, M) float, -1 where a category has no ground truth
    recall : (T, K, A, M) float
    scores : (T, R, K, A, M) float, the score at which each precision point is reached
    """

    params: Params
    precision: np.ndarray
    recall: np.ndarray
    scores: np.ndarray
    matches: dict  # (image_id, category_id) -> per-image matching at the "all" range (for reports)
    #: each matches entry: scores (D,), matched / dt_ignore (T, D) bool, gt_ignore (G,) bool,
    #: gt_matched (T, G) bool, ious (D, G) float, dt_ids / gt_ids, dt_match_gt (T lists of D ids or None);
    #: detections in score order (the top maxDets), ground truths regular first (COCO's order)


def _evaluate_image(gts: list[Item], dts: list[Item], ious: np.ndarray, lo: float, hi: float, max_det: int,
                    thresholds: np.ndarray) -> dict | None:
    """COCO's evaluateImg for one (image, category, range). ``ious`` is (len(dts), len(gts)) in
    the score-sorted detection order and the original ground-truth order."""
    if not gts and not dts:
        return None
    g_ignore = np.array([g.ignore or g.range_value < lo or g.range_value > hi for g in gts], bool)
    g_order = np.argsort(g_ignore, kind="mergesort")  # regular ground truths first
    gts = [gts[i] for i in g_order]
    g_ignore = g_ignore[g_order]
    crowd = [g.crowd for g in gts]
    dts = dts[:max_det]
    iou = ious[:len(dts)][:, g_order] if len(ious) else np.zeros((len(dts), len(gts)))
    T, G, D = len(thresholds), len(gts), len(dts)
    gt_matched = np.zeros((T, G), bool)
    dt_match = np.full((T, D), -1, int)   # index into the sorted gts
    dt_ignore = np.zeros((T, D), bool)
    if G and D:
        for ti, t in enumerate(thresholds):
            for di in range(D):
                best = min(t, 1 - tol.MATCH_IOU_CAP_EPS)
                m = -1
                for gi in range(G):
                    if gt_matched[ti, gi] and not crowd[gi]:
                        continue
                    if m > -1 and not g_ignore[m] and g_ignore[gi]:
                        break  # already matched a regular gt; only ignored ones remain
                    if iou[di, gi] < best:
                        continue
                    best, m = iou[di, gi], gi
                if m == -1:
                    continue
                dt_ignore[ti, di] = g_ignore[m]
                dt_match[ti, di] = m
                gt_matched[ti, m] = True
    outside = np.array([d.range_value < lo or d.range_value > hi for d in dts], bool)
    dt_ignore |= (dt_match < 0) & outside[None, :]
    return {"scores": np.array([d.score for d in dts], float), "matched": dt_match >= 0, "dt_ignore": dt_ignore,
            "gt_ignore": g_ignore, "gt_matched": gt_matched, "ious": iou,
            "dt_ids": [d.id for d in dts], "gt_ids": [g.id for g in gts],
            "dt_match_gt": [[gts[m].id if m >= 0 else None for m in row] for row in dt_match]}


def evaluate(gts: list[Item], dts: list[Item], iou_fn, params: Params, iou_batch=None, iou_items=None) -> Result:
    """Match and accumulate.

    Parameters
    ----------
    gts, dts : every ground truth / detection of the evaluated images
    iou_fn : callable ``(det_boxes, gt_boxes) -> (d, g) float`` IoU matrix
    iou_batch : optional callable ``[(det_boxes, gt_boxes), ...] -> [(d, g) float, ...]``, the same
        matrices for every (image, category) at once (used instead of ``iou_fn`` when given)
    iou_items : optional callable ``(det_items, gt_items) -> (d, g) float``, given the items
        themselves (crowd flags, RLE masks; used instead of both when given)

    Only each (image, category)'s top ``max(max_dets)`` detections by score are matched (COCO), so
    only their IoUs are computed.
    """
    by_key: dict[tuple, tuple[list, list]] = {}
    for g in gts:
        by_key.setdefault((g.image_id, g.category_id), ([], []))[0].append(g)
    for d in dts:
        by_key.setdefault((d.image_id, d.category_id), ([], []))[1].append(d)
    max_det = max(params.max_dets)
    per_key = {}
    for key, (g_list, d_list) in by_key.items():
        order = np.argsort([-d.score for d in d_list], kind="mergesort")
        d_sorted = [d_list[i] for i in order][:max_det]
        per_key[key] = (g_list, d_sorted)
    need = [key for key, (g_list, d_sorted) in per_key.items() if d_sorted and g_list]
    if iou_items is not None:
        matrices = [iou_items(per_key[k][1], per_key[k][0]) for k in need]
    else:
        boxes = [(np.array([d.box for d in per_key[k][1]]), np.array([g.box for g in per_key[k][0]])) for k in need]
        matrices = iou_batch(boxes) if iou_batch is not None else [iou_fn(d, g) for d, g in boxes]
    computed = dict(zip(need, matrices))
    for key, (g_list, d_sorted) in per_key.items():
        ious = computed.get(key)
        per_key[key] = (g_list, d_sorted, np.asarray(ious, float) if ious is not None else
                        np.zeros((len(d_sorted), len(g_list))))
    T, R = len(params.iou_thresholds), len(params.recall_points)
    K, A, M = len(params.category_ids), len(params.ranges), len(params.max_dets)
    precision = -np.ones((T, R, K, A, M))
    recall = -np.ones((T, K, A, M))
    scores = -np.ones((T, R, K, A, M))
    matches = {}
    images = sorted({k[0] for k in per_key})
    for ki, cat in enumerate(params.category_ids):
        for ai, (_, lo, hi) in enumerate(params.ranges):
            evals = []
            for img in images:
                if (img, cat) not in per_key:
                    continue
                g_list, d_sorted, ious = per_key[(img, cat)]
                e = _evaluate_image(g_list, d_sorted, ious, lo, hi, max_det, params.iou_thresholds)
                if e is not None:
                    evals.append(e)
                    if ai == 0:
                        matches[(img, cat)] = e
            if not evals:
                continue
            n_pos = int(sum(np.count_nonzero(~e["gt_ignore"]) for e in evals))
            if n_pos == 0:
                continue
            for mi, md in enumerate(params.max_dets):
                s = np.concatenate([e["scores"][:md] for e in evals])
                order = np.argsort(-s, kind="mergesort")
                s_sorted = s[order]
                tp_m = np.concatenate([e["matched"][:, :md] for e in evals], axis=1)[:, order]
                ig = np.concatenate([e["dt_ignore"][:, :md] for e in evals], axis=1)[:, order]
                tps = np.cumsum(tp_m & ~ig, axis=1).astype(float)
                fps = np.cumsum(~tp_m & ~ig, axis=1).astype(float)
                for ti in range(T):
                    tp, fp = tps[ti], fps[ti]
                    rc = tp / n_pos
                    pr = tp / (tp + fp + np.spacing(1))
                    recall[ti, ki, ai, mi] = rc[-1] if len(tp) else 0.0
                    pr = np.maximum.accumulate(pr[::-1])[::-1] if len(pr) else pr  # monotone from the right
                    idx = np.searchsorted(rc, params.recall_points, side="left")
                    ok = idx < len(pr)
                    q = np.zeros(R)
                    ss = np.zeros(R)
                    q[ok] = pr[idx[ok]]
                    ss[ok] = s_sorted[idx[ok]]
                    precision[ti, :, ki, ai, mi] = q
                    scores[ti, :, ki, ai, mi] = ss
    return Result(params=params, precision=precision, recall=recall, scores=scores, matches=matches)


def _mean_valid(a: np.ndarray) -> float:
    valid = a[a > -1]
    return float(np.mean(valid)) if valid.size else float("nan")


def average_precision(result: Result, *, iou: float | None = None, range_label: str = "all",
                      category: int | None = None, max_det: int | None = None) -> float:
    """AP in [0, 1] (NaN when nothing has ground truth): over all thresholds, or at ``iou``."""
    p = result.params
    s = result.precision
    if iou is not None:
        t = np.where(np.isclose(p.iou_thresholds, iou))[0]
        if not len(t):
            raise ValueError(f"IoU {iou} is not one of the evaluated thresholds")
        s = s[t]
    a = [i for i, r in enumerate(p.ranges) if r[0] == range_label]
    m = p.max_dets.index(max_det if max_det is not None else max(p.max_dets))
    s = s[:, :, :, a, m]
    if category is not None:
        s = s[:, :, [list(p.category_ids).index(category)]]
    return _mean_valid(s)


def average_recall(result: Result, *, max_det: int, range_label: str = "all", category: int | None = None) -> float:
    p = result.params
    s = result.recall[:, :, [i for i, r in enumerate(p.ranges) if r[0] == range_label], p.max_dets.index(max_det)]
    if category is not None:
        s = s[:, [list(p.category_ids).index(category)]]
    return _mean_valid(s)


def pr_curve(result: Result, iou: float, category: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(recall points (R,), precision (R,)) at one threshold, range "all", maxDets 100; the mean
    over categories with ground truth when ``category`` is None (NaN where none has any)."""
    p = result.params
    t = int(np.where(np.isclose(p.iou_thresholds, iou))[0][0])
    s = result.precision[t, :, :, 0, -1]  # (R, K)
    if category is not None:
        s = s[:, [list(p.category_ids).index(category)]]
    s = np.where(s > -1, s, np.nan)
    with np.errstate(invalid="ignore"):
        curve = np.nanmean(s, axis=1) if np.isfinite(s).any() else np.full(len(p.recall_points), np.nan)
    return p.recall_points.copy(), curve
