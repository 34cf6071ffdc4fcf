"""COCO's 2D protocol: pycocotools ``COCOeval`` with iouType ``'bbox'`` and ``'segm'``, on our matcher.

What pycocotools does, and so what this module gives :func:`.ap.evaluate` (which matches and
accumulates; only the mask IoU itself is pycocotools' ``mask.iou``):

- ground truth: the annotation's ``bbox`` ``[x, y, w, h]`` (in a release the tight box of the mask)
  or its ``segmentation`` (RLE or polygons, made an RLE as ``COCO.annToRLE`` does); the area ranges
  use its ``area`` field; ``iscrowd`` marks a crowd region, which is ignored and may take any number of
  detections, its IoU being intersection / detection area; no other ignore flag (``COCOeval._prepare``
  overwrites ``ignore`` with ``iscrowd``);
- detections: ``bbox`` as given, or the bounding box of the mask (``mask.toBbox``) when only a mask is
  given; the area ranges use ``w * h`` of the box the file gives, else the mask's area, in both
  evaluations (``COCO.loadRes`` sets ``area`` so; a detection with neither, only a 3D box, uses its
  projected box's ``w * h``);
- IoU 0.50:0.05:0.95, area ranges all / small < 32^2 < medium < 96^2 < large, maxDets 1 / 10 / 100,
  101 recall points, categories averaged where they have ground truth.

pycocotools is imported only where masks are converted or compared (it is no add-on dependency).
"""

from __future__ import annotations

import math

import numpy as np

from . import ap
from .. import tolerances as tol
from ..release import rle as rle_codec


def segmentation_problem(segm, height: int, width: int) -> str | None:
    """Why ``segm`` is no usable COCO segmentation of a ``height`` x ``width`` image (None when it is).

    Accepted: an RLE ``{"size": [h, w], "counts": str | list[int]}`` of the image's size, or a
    non-empty list of polygons, each a flat list of at least 6 (an even number of) finite numbers.
    """
    if isinstance(segm, dict):
        size, counts = segm.get("size"), segm.get("counts")
        if (not isinstance(size, list) or len(size) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in size)):
            return "'segmentation' RLE needs 'size' [height, width]"
        if list(size) != [int(height), int(width)]:
            return f"'segmentation' RLE has size {size}, the image is [{height}, {width}] (height, width)"
        if isinstance(counts, str):
            try:
                runs = rle_codec._from_string(counts)
            except (IndexError, ValueError):
                return "'segmentation' RLE 'counts' is not a COCO compressed string"
        elif isinstance(counts, list) and all(isinstance(c, int) and not isinstance(c, bool) for c in counts):
            runs = counts
        else:
            return "'segmentation' RLE 'counts' must be a string or a list of integers"
        if min(runs, default=0) < 0 or sum(runs) != height * width:
            return f"'segmentation' RLE counts cover {sum(runs)} pixels, not {height} x {width}"
        return None
    if isinstance(segm, list) and segm:
        limit = tol.POLYGON_COORD_LIMIT * max(int(height), int(width), 1)
        for poly in segm:
            if (not isinstance(poly, list) or len(poly) < 6 or len(poly) % 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                               for v in poly)):
                return "'segmentation' polygons must be lists of at least 3 finite (x, y) pairs"
            if max(abs(v) for v in poly) > limit:  # pycocotools' rasteriser crashes on huge coordinates
                return (f"'segmentation' polygon coordinates reach {max(abs(v) for v in poly):g}, beyond "
                        f"+-{limit:g} ({tol.POLYGON_COORD_LIMIT:g}x the image's size)")
        return None
    return "'segmentation' must be an RLE {size, counts} or a list of polygons"


def to_rle(segm, height: int, width: int) -> dict:
    """The compressed RLE of a checked segmentation, as ``COCO.annToRLE`` makes it."""
    from pycocotools import mask as mask_utils

    if isinstance(segm, list):
        return mask_utils.merge(mask_utils.frPyObjects(segm, height, width))
    if isinstance(segm["counts"], list):
        return mask_utils.frPyObjects(segm, height, width)
    return {"size": list(segm["size"]), "counts": segm["counts"].encode("ascii")}


def rles_with_area_and_box(segms: list, sizes: list[tuple[int, int]]) -> tuple[list[dict], np.ndarray, np.ndarray]:
    """RLEs of checked segmentations with their areas (n,) float and boxes (n, 4) float ``[x, y, w, h]``
    (``mask.area`` / ``mask.toBbox``; an empty mask has area 0 and box zeros)."""
    from pycocotools import mask as mask_utils

    rles = [to_rle(s, h, w) for s, (h, w) in zip(segms, sizes)]
    if not rles:
        return [], np.zeros(0), np.zeros((0, 4))
    # mask.area makes a uint8 array of the RLE count first: numpy 2 refuses more than 255 at once
    areas = np.concatenate([mask_utils.area(rles[i:i + 255]) for i in range(0, len(rles), 255)]).astype(float)
    return rles, areas, np.asarray(mask_utils.toBbox(rles), float).reshape(-1, 4)


def bbox_iou(dets: list[ap.Item], gts: list[ap.Item]) -> np.ndarray:
    """(d, g) float IoU of the items' ``[x, y, w, h]`` boxes as pycocotools' ``bbIou``: a crowd ground
    truth's union is the detection's area; no overlap (or a box of negative size) is 0."""
    d = np.array([i.box for i in dets], float).reshape(-1, 4)
    g = np.array([i.box for i in gts], float).reshape(-1, 4)
    crowd = np.array([i.crowd for i in gts], bool)
    w = np.minimum(d[:, None, 2] + d[:, None, 0], g[None, :, 2] + g[None, :, 0]) - np.maximum(d[:, None, 0], g[None, :, 0])
    h = np.minimum(d[:, None, 3] + d[:, None, 1], g[None, :, 3] + g[None, :, 1]) - np.maximum(d[:, None, 1], g[None, :, 1])
    inter = w * h
    da, ga = (d[:, 2] * d[:, 3])[:, None], (g[:, 2] * g[:, 3])[None, :]
    union = np.where(crowd[None, :], da, da + ga - inter)
    with np.errstate(divide="ignore", invalid="ignore"):
        iou = inter / union
    return np.where((w > 0) & (h > 0), iou, 0.0)


def mask_iou(dets: list[ap.Item], gts: list[ap.Item]) -> np.ndarray:
    """(d, g) float IoU of the items' RLE masks: pycocotools' ``mask.iou`` (crowd: intersection over
    the detection's area)."""
    from pycocotools import mask as mask_utils

    if not dets or not gts:
        return np.zeros((len(dets), len(gts)))
    out = mask_utils.iou([i.box for i in dets], [i.box for i in gts], [int(i.crowd) for i in gts])
    return np.asarray(out, float).reshape(len(dets), len(gts))


def items(gts, dets, kind: str) -> tuple[list[ap.Item], list[ap.Item]]:
    """COCO items of ground truths (:class:`.ground_truth.GroundTruth`, COCO fields checked) and
    detections (:class:`.predictions.Detection`; masks prepared for ``kind="segm"``).

    ``kind`` is ``"bbox"`` or ``"segm"``. Ground-truth ids are their positions in ``gts``, detection
    ids their ``index`` in the file.
    """
    g_items = [ap.Item(id=k, image_id=g.ann["image_id"], category_id=g.ann["category_id"],
                       box=g.coco_box if kind == "bbox" else g.rle, range_value=float(g.area),
                       ignore=g.crowd, crowd=g.crowd) for k, g in enumerate(gts)]
    d_items = []
    for d in dets:
        area = float(d.bbox[2] * d.bbox[3]) if d.bbox_given or d.rle is None else float(d.mask_area)
        d_items.append(ap.Item(id=d.index, image_id=d.image_id, category_id=d.category_id,
                               box=d.bbox if kind == "bbox" else d.rle, range_value=area, score=d.score))
    return g_items, d_items


def params(category_ids) -> ap.Params:
    """COCOeval's default detection parameters (``Params.setDetParams``) for these categories."""
    return ap.Params(iou_thresholds=tol.IOU_THRESHOLDS_2D.copy(), ranges=tol.AREA_RANGES,
                     category_ids=tuple(category_ids))
