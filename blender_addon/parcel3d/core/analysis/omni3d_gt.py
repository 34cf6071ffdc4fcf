"""Ground truth as Omni3D's evaluator sees it (cubercnn/data/datasets.py: ``Omni3D``, ``is_ignore``).

- 2D box: ``bbox2D_trunc`` (the projected 3D box clipped to the image; Cube R-CNN's default
  ``TRUNC_2D_BOXES``), else ``bbox2D_proj``, else ``bbox2D_tight``; its ``w * h`` is the area used for
  the area ranges.
- depth: ``center_cam[2]``.
- ignore: behind the camera, not valid3D, a non-positive dimension, too deep, no lidar or segmentation
  points, depth_error > 0.5, a 2D box too low or too tall for the image, truncation >= 0.5 or
  visibility <= 0.5 (Cube R-CNN's test-time filter settings).
"""

from __future__ import annotations

import numpy as np

from .. import tolerances as tol


def _xyxy_to_xywh(b) -> np.ndarray:
    x0, y0, x1, y1 = (float(v) for v in b)
    return np.array([x0, y0, x1 - x0, y1 - y0])


def gt_box_2d(ann: dict) -> np.ndarray | None:
    """(4,) float [x, y, w, h] of an annotation as Omni3D evaluates it; None when it has none."""
    for key in ("bbox2D_trunc", "bbox2D_proj", "bbox2D_tight"):
        b = ann.get(key)
        if b is not None and len(b) == 4 and not all(v == -1 for v in b):
            return _xyxy_to_xywh(b)
    return None


def is_ignored(ann: dict, image_height: int) -> bool:
    """Omni3D's ``is_ignore`` with Cube R-CNN's test-time thresholds (see ``core.tolerances``)."""
    if ann.get("behind_camera", False) or not bool(ann.get("valid3D", True)):
        return True
    dims = ann["dimensions"]
    if any(d <= 0 for d in dims) or ann["center_cam"][2] > tol.IGNORE_MAX_DEPTH:
        return True
    if ann.get("lidar_pts", 1) == 0 or ann.get("segmentation_pts", 1) == 0:
        return True
    if ann.get("depth_error", 0.0) > tol.IGNORE_MAX_DEPTH_ERROR:
        return True
    box = gt_box_2d(ann)
    if box is None:
        return True
    if box[3] <= tol.IGNORE_MIN_HEIGHT_FRAC * image_height or box[3] >= tol.IGNORE_MAX_HEIGHT_FRAC * image_height:
        return True
    trunc, vis = ann.get("truncation", -1), ann.get("visibility", -1)
    if 0 <= trunc and trunc >= tol.IGNORE_TRUNCATION_MIN:
        return True
    if 0 <= vis <= tol.IGNORE_VISIBILITY_MAX:
        return True
    return False
