"""The evaluated split's ground truth as ``evaluate`` reads it, with one-line errors.

Two views of each annotation:

- Omni3D's (:mod:`.omni3d_gt`): the 3D box (``bbox3D_cam``, ``center_cam``, ``R_cam``, ``dimensions``),
  the 2D box ``bbox2D_trunc`` and Cube R-CNN's ignore filters;
- COCO's (:mod:`.coco2d`): ``bbox`` ``[x, y, w, h]`` (a release's tight box of the mask), ``area``,
  ``iscrowd`` and ``segmentation``. Read when present; :func:`check_coco` says what is missing before
  an evaluation needs it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import omni3d_gt
from .coco2d import segmentation_problem, to_rle
from ..errors import Parcel3DError


class GroundTruthError(Parcel3DError):
    """An annotations file lacks what the evaluation needs, or has it malformed."""


@dataclass
class GroundTruth:
    """One annotation.

    box2d : (4,) float xywh, Omni3D's 2D box (``bbox2D_trunc`` ...), None when it has none
    corners : (8, 3) float, camera frame
    ignore : Cube R-CNN's test-time filters say ignore it (AP3D, Omni3D-mode AP2D, mesh metrics)
    coco_box : (4,) float xywh, the annotation's ``bbox``, None when absent
    area : the ``area`` field (COCO's area ranges), None when absent
    crowd : ``iscrowd``
    rle : the ``segmentation`` as a compressed RLE, once :func:`check_coco` made it (masks only)
    """

    ann: dict
    box2d: np.ndarray | None
    corners: np.ndarray
    ignore: bool
    coco_box: np.ndarray | None = None
    area: float | None = None
    crowd: bool = False
    rle: dict | None = None

    def box_2d(self, mode: str) -> np.ndarray | None:
        """The 2D box the ``mode`` ("coco" or "omni3d") evaluates: ``bbox`` or ``bbox2D_trunc``."""
        return self.coco_box if mode == "coco" else self.box2d


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def parse_ground_truth(doc: dict, path) -> tuple[dict[int, dict], list[GroundTruth], dict[str, int]]:
    """(image id -> image record, the annotations in file order, category name -> id) of a split."""
    try:
        images = {int(im["id"]): im for im in doc["images"]}
        categories = {c["name"]: int(c["id"]) for c in doc["categories"]}
    except (KeyError, TypeError, ValueError):
        raise GroundTruthError(path, "images need an 'id', categories an 'id' and a 'name'") from None
    gts = []
    for n, ann in enumerate(doc["annotations"]):
        try:
            if ann["image_id"] not in images:
                raise GroundTruthError(path, f"annotation {ann.get('id')} refers to unknown image {ann['image_id']}")
            corners = np.asarray(ann["bbox3D_cam"], float).reshape(8, 3)
            for key, shape in (("center_cam", (3,)), ("R_cam", (3, 3)), ("dimensions", (3,))):
                np.asarray(ann[key], float).reshape(shape)
            if ann["category_id"] not in categories.values():
                raise GroundTruthError(path, f"annotation {ann.get('id')} has unknown category {ann['category_id']}")
            ignore = omni3d_gt.is_ignored(ann, images[ann["image_id"]]["height"])
        except (KeyError, TypeError, ValueError) as exc:
            raise GroundTruthError(path, f"annotation {n} (id {ann.get('id') if isinstance(ann, dict) else '?'}) is "
                                         f"malformed: {type(exc).__name__} {exc}") from None
        where = f"annotation {n} (id {ann.get('id')})"
        box = ann.get("bbox")
        if box is not None and not (isinstance(box, list) and len(box) == 4 and all(_number(v) for v in box)):
            raise GroundTruthError(path, f"{where}: 'bbox' is not [x, y, w, h]")
        area = ann.get("area")
        if area is not None and not _number(area):
            raise GroundTruthError(path, f"{where}: 'area' is not a number")
        crowd = ann.get("iscrowd", 0)
        if crowd not in (0, 1):
            raise GroundTruthError(path, f"{where}: 'iscrowd' must be 0 or 1")
        gts.append(GroundTruth(ann=ann, box2d=omni3d_gt.gt_box_2d(ann), corners=corners, ignore=ignore,
                               coco_box=None if box is None else np.asarray(box, float),
                               area=None if area is None else float(area), crowd=bool(crowd)))
    return images, gts, categories


def check_coco(gts: list[GroundTruth], images: dict[int, dict], path, boxes: bool, masks: bool) -> None:
    """Every annotation has what COCO's protocol reads (``area``; ``bbox`` when ``boxes``;
    ``segmentation`` when ``masks``), else :class:`GroundTruthError` naming the first that does not;
    makes the RLEs (``images``: id -> record, for the masks' sizes)."""
    for n, g in enumerate(gts):
        where = f"annotation {n} (id {g.ann.get('id')})"
        if boxes and g.coco_box is None:
            raise GroundTruthError(path, f"{where} has no 'bbox', which COCO's protocol needs "
                                         f"(--ap2d-mode omni3d evaluates bbox2D_trunc instead)")
        if g.area is None:
            raise GroundTruthError(path, f"{where} has no 'area', which COCO's protocol needs for its area "
                                         f"ranges" + (" (--ap2d-mode omni3d uses the box's)" if not masks else ""))
        if masks and g.rle is None:
            image = images[g.ann["image_id"]]
            h, w = int(image["height"]), int(image["width"])
            segm = g.ann.get("segmentation")
            problem = "no 'segmentation' (mask AP needs it)" if segm is None else segmentation_problem(segm, h, w)
            if problem:
                raise GroundTruthError(path, f"{where}: {problem}")
            g.rle = to_rle(segm, h, w)
