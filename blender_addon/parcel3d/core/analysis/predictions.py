"""Reading detections in the Cube R-CNN / Omni3D (or plain COCO) results format, with one-line errors.

Accepted layouts (JSON):

- a list of instances (Omni3D's ``omni_instances_results.json``, a COCO results file);
- a list of per-image records ``{"image_id", "instances": [...]}`` (Cube R-CNN's
  ``instances_predictions``, saved as JSON);
- an object with such a list under ``"instances"`` or ``"predictions"``.

An instance has ``image_id``, ``category_id`` (0 normal box, 1 damaged box; or ``category_name``),
``score``, and a 2D box, a mask or a 3D box:

- ``bbox`` ``[x, y, w, h]`` (COCO results format);
- ``segmentation``: a COCO RLE ``{"size": [h, w], "counts": str | list}`` of the image's size, or
  polygons; a detection with a mask and no ``bbox`` gets the mask's bounding box;
- a 3D box: ``bbox3D`` (8 x 3 corners in Omni3D order, what Omni3D's IoU uses) or ``center_cam`` +
  ``dimensions`` ``[W, H, L]`` + ``R_cam`` (or Cube R-CNN's ``pose``); a detection with only a 3D box
  gets the projected 3D box clipped to the image as its ``bbox``. A detection with none of these keys
  is 2D only (``corners`` None); one with some but not all of them is an error.

Optional: ``depth`` (default: mean z of the corners, as Cube R-CNN writes it) and ``mesh`` (an OBJ
path relative to the meshes folder).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..geometry.camera import project
from ..geometry.cuboid_frame import corners_object
from ..errors import Parcel3DError
from .. import tolerances as tol
from .coco2d import rles_with_area_and_box, segmentation_problem

#: Keys of a 3D box given by pose (``bbox3D`` is the other way).
_3D_KEYS = ("center_cam", "dimensions", "R_cam", "pose")


class PredictionError(Parcel3DError):
    """A predictions file is missing, malformed or refers to unknown images or categories."""


@dataclass
class Detection:
    """One predicted box.

    corners : (8, 3) float, Omni3D camera frame, Omni3D corner order; None for a 2D-only detection
    bbox : (4,) float, [x, y, w, h] pixels (given, else the mask's box, else the projected 3D box)
    segmentation : the checked COCO segmentation as given (RLE or polygons), or None
    rle : the mask as a compressed COCO RLE (``coco2d.to_rle``) when it has a segmentation
    """

    index: int            # position in the file (0-based), for messages and mesh names
    image_id: int
    category_id: int
    score: float
    bbox: np.ndarray
    corners: np.ndarray | None
    depth: float | None
    rank: int = 0         # position among the detections of its image, in file order
    mesh: str | None = None
    bbox_given: bool = True       # the file gave 'bbox' (its w * h is the area COCO's ranges use)
    segmentation: object = None
    rle: dict | None = None
    mask_area: float | None = None

    @property
    def has_3d(self) -> bool:
        return self.corners is not None


def _finite_array(value, shape, what: str, where: str, path) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PredictionError(path, f"{where}: '{what}' is not numeric") from None
    if a.shape != shape:
        raise PredictionError(path, f"{where}: '{what}' has shape {list(a.shape)}, expected {list(shape)}")
    if not np.isfinite(a).all():
        raise PredictionError(path, f"{where}: '{what}' contains NaN or infinite values")
    return a


def _is_rotation(R: np.ndarray) -> bool:
    return (np.abs(R.T @ R - np.eye(3)).max() < tol.PREDICTION_ROTATION_TOL and abs(np.linalg.det(R) - 1) < tol.PREDICTION_ROTATION_TOL)


def _instances(doc, path) -> list[dict]:
    if isinstance(doc, dict):
        for key in ("instances", "predictions"):
            if isinstance(doc.get(key), list):
                doc = doc[key]
                break
        else:
            raise PredictionError(path, "expected a list of detections (or an object with 'instances')")
    if not isinstance(doc, list):
        raise PredictionError(path, "expected a list of detections")
    out = []
    for n, item in enumerate(doc):
        if not isinstance(item, dict):
            raise PredictionError(path, f"entry {n} is not an object")
        if "instances" in item:  # per-image record
            if not isinstance(item["instances"], list):
                raise PredictionError(path, f"entry {n}: 'instances' is not a list")
            for inst in item["instances"]:
                if not isinstance(inst, dict):
                    raise PredictionError(path, f"entry {n}: an instance is not an object")
                out.append({"image_id": item.get("image_id"), **inst})
        else:
            out.append(item)
    return out


def parse_predictions(doc, images: dict[int, dict], categories: dict[str, int], path=None) -> list[Detection]:
    """Validated detections.

    Parameters
    ----------
    doc : the parsed JSON
    images : image id -> Omni3D image record (``K``, ``width``, ``height``) of the evaluated split
    categories : category name -> id
    """
    ids = set(categories.values())
    dets: list[Detection] = []
    per_image: dict[int, int] = {}
    for n, inst in enumerate(_instances(doc, path)):
        where = f"detection {n}"
        image_id = inst.get("image_id")
        if isinstance(image_id, bool) or not isinstance(image_id, (int, float)) or image_id != int(image_id):
            raise PredictionError(path, f"{where}: 'image_id' is missing or not an integer")
        image_id = int(image_id)
        where = f"detection {n} (image {image_id})"
        if image_id not in images:
            raise PredictionError(path, f"{where}: unknown image id {image_id} (not in this split's annotations)")
        if "category_id" in inst:
            cat = inst["category_id"]
            if isinstance(cat, bool) or not isinstance(cat, (int, float)) or cat != int(cat) or int(cat) not in ids:
                raise PredictionError(path, f"{where}: unknown category_id {cat!r} (known: {sorted(ids)})")
            cat = int(cat)
        elif isinstance(inst.get("category_name", inst.get("category")), str):
            name = inst.get("category_name", inst.get("category"))
            if name not in categories:
                raise PredictionError(path, f"{where}: unknown category {name!r} (known: {', '.join(categories)})")
            cat = categories[name]
        else:
            raise PredictionError(path, f"{where}: no 'category_id'")
        score = inst.get("score")
        if isinstance(score, bool) or not isinstance(score, (int, float)) or not math.isfinite(score):
            raise PredictionError(path, f"{where}: 'score' is missing, NaN or not a number")
        image = images[image_id]
        segm = inst.get("segmentation")
        if segm is not None:
            problem = segmentation_problem(segm, int(image["height"]), int(image["width"]))
            if problem:
                raise PredictionError(path, f"{where}: {problem}")
        corners = None
        if inst.get("bbox3D") is not None:
            corners = _finite_array(inst["bbox3D"], (8, 3), "bbox3D", where, path)
        elif any(inst.get(k) is not None for k in _3D_KEYS):
            missing = [k for k in ("center_cam", "dimensions") if inst.get(k) is None]
            rot_key = "R_cam" if inst.get("R_cam") is not None else "pose" if inst.get("pose") is not None else None
            if missing or rot_key is None:
                raise PredictionError(path, f"{where}: incomplete 3D box: give 'bbox3D' or 'center_cam', 'dimensions' "
                                            f"and 'R_cam' (or 'pose'), or none of them (a 2D-only detection)")
            center = _finite_array(inst["center_cam"], (3,), "center_cam", where, path)
            dims = _finite_array(inst["dimensions"], (3,), "dimensions", where, path)
            R = _finite_array(inst[rot_key], (3, 3), rot_key, where, path)
            if (dims <= 0).any():
                raise PredictionError(path, f"{where}: 'dimensions' must be positive, got {dims.tolist()}")
            if not _is_rotation(R):
                raise PredictionError(path, f"{where}: '{rot_key}' is not a rotation matrix")
            corners = center + corners_object(dims) @ R.T
        if inst.get("bbox") is not None:
            bbox = _finite_array(inst["bbox"], (4,), "bbox", where, path)
            if bbox[2] < 0 or bbox[3] < 0:
                raise PredictionError(path, f"{where}: 'bbox' [x, y, w, h] has a negative size")
        elif segm is not None:
            bbox = None  # the mask's box, below
        elif corners is not None:
            bbox = projected_box(corners, np.asarray(image["K"], float), image["width"], image["height"])
        else:
            raise PredictionError(path, f"{where}: no box: give 'bbox' [x, y, w, h], a 'segmentation' or a 3D box "
                                        f"('bbox3D', or 'center_cam' + 'dimensions' + 'R_cam')")
        depth = inst.get("depth")
        if corners is None:
            depth = None
        elif depth is None:
            depth = float(corners[:, 2].mean())
        elif isinstance(depth, bool) or not isinstance(depth, (int, float)) or not math.isfinite(depth):
            raise PredictionError(path, f"{where}: 'depth' is NaN or not a number")
        mesh = inst.get("mesh")
        if mesh is not None and not isinstance(mesh, str):
            raise PredictionError(path, f"{where}: 'mesh' must be a path string")
        rank = per_image.get(image_id, 0)
        per_image[image_id] = rank + 1
        dets.append(Detection(index=n, image_id=image_id, category_id=cat, score=float(score), bbox=bbox,
                              corners=corners, depth=None if depth is None else float(depth), rank=rank, mesh=mesh,
                              bbox_given=inst.get("bbox") is not None, segmentation=segm))
    _prepare_masks(dets, images)
    return dets


def _prepare_masks(dets: list[Detection], images: dict[int, dict]) -> None:
    """RLE, area and (where no 'bbox' was given) box of every detection with a mask."""
    with_mask = [d for d in dets if d.segmentation is not None]
    if not with_mask:
        return
    sizes = [(int(images[d.image_id]["height"]), int(images[d.image_id]["width"])) for d in with_mask]
    rles, areas, boxes = rles_with_area_and_box([d.segmentation for d in with_mask], sizes)
    for d, r, a, b in zip(with_mask, rles, areas, boxes):
        d.rle, d.mask_area = r, float(a)
        if d.bbox is None:
            d.bbox = b


def projected_box(corners: np.ndarray, K: np.ndarray, width: int, height: int) -> np.ndarray:
    """[x, y, w, h] of the projected corners ((8, 3) float) clipped to the image; zeros if behind."""
    if (corners[:, 2] <= 0).any():
        return np.zeros(4)
    uv = project(K, corners)
    x0, y0 = np.clip(uv.min(axis=0), 0, [width, height])
    x1, y1 = np.clip(uv.max(axis=0), 0, [width, height])
    return np.array([x0, y0, x1 - x0, y1 - y0])


def load_predictions(path: os.PathLike | str, images: dict[int, dict], categories: dict[str, int]) -> list[Detection]:
    """Read and validate a predictions file; :class:`PredictionError` (one line) otherwise.

    Read as the strict JSON reader reads (:mod:`..io.jsonfile`): a regular file only (a FIFO or a
    device is refused before it is opened, so it cannot block or fill memory), within
    ``MAX_JSON_BYTES``, UTF-8, not nested too deeply, no key twice. Unlike a manifest, ``NaN`` /
    ``Infinity`` literals parse (Python's ``json.dump`` writes them): the per-field checks above refuse
    them naming the detection and the field.
    """
    from ..errors import ConfigError
    from ..io.jsonfile import loads_strict
    from ..io.safeio import decode_utf8, read_bytes

    path = Path(path)
    try:
        text = decode_utf8(read_bytes(path, max_bytes=tol.MAX_JSON_BYTES, what="predictions file"), path,
                           "predictions file")
    except Parcel3DError as exc:
        raise PredictionError(exc.path, exc.problem) from None
    try:
        doc = loads_strict(text, path, "a detection", allow_nan=True)  # NaN fields: named by parse_predictions
    except ConfigError as exc:
        raise PredictionError(exc.path, exc.problem) from None
    return parse_predictions(doc, images, categories, path)
