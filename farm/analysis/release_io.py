"""Reading what the analysis commands need from a release or a damage stage folder.

Damage folders are read through :func:`load_damaged_model` only, so that a change of the damage
stage's bookkeeping is a one-place fix here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.errors import Parcel3DError
from parcel3d.core.io.objio import read_obj
from parcel3d.core.analysis.rectify import extents_xyz


class AnalysisError(Parcel3DError):
    """An input of an analysis command is missing or malformed."""


def read_json(path: Path, what: str):
    """The strict JSON reader (:func:`parcel3d.core.io.jsonfile.read_json`: regular files only, size
    limit, UTF-8, depth), its one-line error raised as an :class:`AnalysisError`."""
    from parcel3d.core.errors import ConfigError
    from parcel3d.core.io.jsonfile import read_json as read_json_strict

    try:
        return read_json_strict(path, what)
    except ConfigError as exc:
        raise AnalysisError(exc.path, exc.problem) from None


def read_image(path: Path, what: str = "image"):
    """A decoded PIL image of a regular file within the size and pixel limits (a FIFO, a device or a
    decompression bomb is refused before decoding); AnalysisError naming the file otherwise."""
    from PIL import Image

    from parcel3d.core.io.safeio import open_regular
    from parcel3d.core.tolerances import MAX_IMAGE_PIXELS

    Image.MAX_IMAGE_PIXELS = MAX_IMAGE_PIXELS
    try:
        with open_regular(path, what=what) as fh, Image.open(fh) as im:
            im.load()
            return im.copy()
    except Parcel3DError as exc:
        raise AnalysisError(exc.path, exc.problem) from None
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        raise AnalysisError(path, f"{what} does not decode: {' '.join(str(exc).split()) or type(exc).__name__}") \
            from None


def release_splits(release: Path) -> list[str]:
    return sorted(p.stem.split("_", 1)[1] for p in Path(release).glob(layout.DATASET_GLOB))


def load_split(release: Path, split: str) -> dict:
    """The merged Omni3D dataset ``Parcel3D_<split>.json`` of a release, checked for its keys."""
    path = Path(release) / layout.dataset_name(split)
    if not path.is_file():
        have = release_splits(release)
        raise AnalysisError(path, f"no such split file (release has: {', '.join(have) or 'none; run release'})")
    doc = read_json(path, "annotations file")
    if not isinstance(doc, dict) or not all(isinstance(doc.get(k), list) for k in ("images", "annotations",
                                                                                   "categories")):
        raise AnalysisError(path, "not an Omni3D dataset (needs 'images', 'annotations', 'categories' lists)")
    return doc


def mesh_arrays(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) float, faces (m, 3) int) of an OBJ; MeshError naming the file otherwise."""
    obj = read_obj(path)
    if len(obj.faces) == 0:
        raise AnalysisError(path, "mesh has no faces")
    if not np.isfinite(obj.vertices).all():
        raise AnalysisError(path, "mesh has NaN or infinite vertices")
    return obj.vertices, obj.faces


@dataclass
class DamagedModel:
    """A damaged parcel in its original box's frame.

    vertices : (n, 3) float, box frame (origin at the box centre, axes along its edges)
    faces : (m, 3) int
    extents : (3,) float, the original cuboid's edges along the frame's x, y, z
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    extents: np.ndarray
    record: dict
    frame: str  # "release object frame (x=L, y=H down, z=W)" or "damage-stage box frame (OBB axes)"
    up: tuple   # the frame's world-up direction where known, for pictures


def load_damaged_model(folder: Path) -> DamagedModel:
    """A damage stage result ``<model>/<k>/`` (``model.obj`` in the variant's file frame + ``damage.json``).

    The box frame is the variant's OBB: ``obb.transform`` maps it to the file frame and ``extents_m``
    gives its edges (the damage stage's bookkeeping; keep this the only place that reads it).
    """
    folder = Path(folder)
    record = read_json(folder / layout.DAMAGE_RECORD, "damage record")
    try:
        extents = np.asarray(record["extents_m"], float).reshape(3)
        transform = np.asarray(record["obb"]["transform"], float).reshape(4, 4)
    except (KeyError, TypeError, ValueError):
        raise AnalysisError(folder / layout.DAMAGE_RECORD, "needs 'extents_m' (3 numbers) and 'obb.transform' (4x4)") from None
    if not np.isfinite(extents).all() or (extents <= 0).any() or not np.isfinite(transform).all():
        raise AnalysisError(folder / layout.DAMAGE_RECORD, "'extents_m' / 'obb.transform' are not finite and positive")
    v_file, faces = mesh_arrays(folder / "model.obj")
    R, t = transform[:3, :3], transform[:3, 3]
    R = R / np.linalg.norm(R, axis=0)
    vertices = (v_file - t) @ R  # R^T (p - t)
    name = f"{folder.parent.name}/{folder.name}"
    return DamagedModel(name=name, vertices=vertices, faces=faces, extents=extents, record=record,
                        frame="damage-stage box frame (the variant's OBB axes, x longest)", up=(0.0, 0.0, 1.0))


def damage_folders(root: Path) -> list[Path]:
    """Every ``<model>/<k>/`` with a ``damage.json`` under a damage stage folder."""
    found = sorted(p.parent for p in Path(root).glob(f"*/*/{layout.DAMAGE_RECORD}"))
    if not found:
        raise AnalysisError(root, "no damaged models here (expected <model>/<k>/damage.json)")
    return found


def release_damaged_models(release: Path, splits: list[str]) -> list[DamagedModel]:
    """One entry per damaged model id of the release's annotations (first scene showing it), with
    the GT mesh in the annotation's object frame and the box ``dimensions`` as the cuboid."""
    seen: dict[str, DamagedModel] = {}
    for split in splits:
        doc = load_split(release, split)
        for ann in doc["annotations"]:
            dmg = ann.get("damage")
            if not dmg:
                continue
            key = str(ann.get("target_asset") or dmg.get("id") or ann.get("scene_id") or ann["id"])
            scene = {"split": split, "scene_id": ann.get("scene_id"), "image_id": ann["image_id"]}
            if key in seen:
                seen[key].record["scenes"].append(scene)
                continue
            vertices, faces = mesh_arrays(Path(release) / ann["model"])
            seen[key] = DamagedModel(name=key, vertices=vertices, faces=faces,
                                     extents=extents_xyz(ann["dimensions"]),
                                     record={**dmg, "scenes": [scene], "model": ann["model"]},
                                     frame="release object frame (x = L, y = H pointing down, z = W)",
                                     up=(0.0, -1.0, 0.0))
    return list(seen.values())
