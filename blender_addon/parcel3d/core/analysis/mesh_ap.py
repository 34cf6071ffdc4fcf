"""Mesh AP as in Mesh R-CNN (``meshrcnn/evaluation/pix3d_evaluation.py``, ``utils/VOCap.py``).

A detection is a true positive when its category is the ground truth's, its 2D box overlaps the
ground truth's with IoU > 0.5, the ground truth is not covered yet, and the mesh scores F1@0.3 > 0.5
against it; otherwise it is a false positive. AP is VOC's all-point interpolated area under the
precision/recall curve (``xVOCap``), per category. Mesh R-CNN had one ground truth per image and
dropped detections with box IoU <= ``filter_iou`` (Pix3D is not exhaustively annotated); here an
image may hold several ground truths (the best box IoU among the eligible ones is taken) and no
detection is dropped, because every parcel of a Parcel3D image is annotated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import tolerances as tol


def voc_ap(scores: np.ndarray, is_tp: np.ndarray, n_pos: int) -> float:
    """All-point interpolated AP in [0, 1] of (n,) scores and (n,) bool true-positive labels."""
    if n_pos <= 0:
        return float("nan")
    if len(scores) == 0:
        return 0.0
    order = np.argsort(-np.asarray(scores, float), kind="mergesort")
    tp = np.cumsum(np.asarray(is_tp, bool)[order]).astype(float)
    fp = np.cumsum(~np.asarray(is_tp, bool)[order]).astype(float)
    rec = tp / n_pos
    prec = tp / (tp + fp)
    mrec = np.concatenate([[0.0], rec, [1.0]])
    mpre = np.concatenate([[0.0], prec, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    steps = np.nonzero(mrec[1:] != mrec[:-1])[0] + 1
    return float(np.sum((mrec[steps] - mrec[steps - 1]) * mpre[steps]))


@dataclass
class MeshCandidate:
    """A (detection, ground truth) pair of one image and category whose 2D boxes overlap."""

    det: int        # detection key
    gt: int         # ground-truth key
    box_iou: float
    f1: float | None  # F1@0.3 in percent (Mesh R-CNN's units); None: ask ``f1_of`` when needed


def mesh_ap(dets: list[tuple[int, int, int, float]], gts: list[tuple[int, int, int, bool]],
            candidates: list[MeshCandidate], category_ids, f1_of=None) -> dict:
    """Per-category Mesh AP.

    Parameters
    ----------
    dets : (det key, image id, category id, score)
    gts : (gt key, image id, category id, ignore)
    candidates : pairs with their 2D box IoU and F1@0.3 (pairs of other categories are not used)
    f1_of : callable ``(candidate) -> F1@0.3`` for candidates whose ``f1`` is None, called only for
        pairs whose ground truth is still uncovered when their detection's turn comes (the only ones
        whose F1 decides anything): the mesh comparison of the others is never needed

    Returns
    -------
    ``{category id: {"ap": float, "n_pos": int, "tp": int, "fp": int}}`` (AP NaN without ground truth)
    """
    gt_info = {g[0]: g for g in gts}
    by_det: dict[int, list[MeshCandidate]] = {}
    for c in candidates:
        by_det.setdefault(c.det, []).append(c)
    out = {}
    for cat in category_ids:
        n_pos = sum(1 for g in gts if g[2] == cat and not g[3])
        covered: set[int] = set()
        scores, labels = [], []
        for key, _, dcat, score in sorted((d for d in dets if d[2] == cat), key=lambda d: -d[3]):
            cands = [c for c in by_det.get(key, []) if gt_info[c.gt][2] == cat and c.box_iou > tol.MESH_AP_BOX_IOU]
            good = [c for c in cands if c.gt not in covered and _f1(c, f1_of) / 100.0 > tol.MESH_AP_F1_MIN]
            if good:
                best = max(good, key=lambda c: c.box_iou)
                if gt_info[best.gt][3]:
                    continue  # matched an ignored ground truth: neither TP nor FP
                covered.add(best.gt)
                scores.append(score)
                labels.append(True)
            else:
                scores.append(score)
                labels.append(False)
        out[cat] = {"ap": voc_ap(np.array(scores), np.array(labels, bool), n_pos), "n_pos": n_pos,
                    "tp": int(sum(labels)), "fp": int(len(labels) - sum(labels))}
    return out


def _f1(c: MeshCandidate, f1_of) -> float:
    if c.f1 is None:
        c.f1 = float(f1_of(c))
    return c.f1
