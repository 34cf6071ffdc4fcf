"""The release loader: splits, samples (one per image) and objects (one per annotation)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from ..core import layout
from ..core.errors import Parcel3DError
from ..core.io.jsonfile import read_json_object
from ..core.names import SPLITS, inside


class ReleaseError(Parcel3DError):
    """A release file is missing, malformed or points outside the release."""


@dataclass(frozen=True)
class ParcelObject:
    """One annotated parcel of an image (one Omni3D annotation record)."""

    record: dict
    release: Path = field(repr=False)

    @property
    def id(self) -> int:
        return int(self.record["id"])

    @property
    def category_id(self) -> int:
        """0 normal box, 1 damaged box (the Omni3D / Parcel3D ids)."""
        return int(self.record["category_id"])

    @property
    def label(self) -> int:
        """``category_id + 1``: torchvision's detection models keep 0 for the background."""
        return self.category_id + 1

    @property
    def category_name(self) -> str:
        return str(self.record["category_name"])

    @property
    def box_xyxy(self) -> np.ndarray:
        """(4,) float: the tight 2D box of the visible pixels, ``[x0, y0, x1, y1]`` pixel edges."""
        return np.asarray(self.record["bbox2D_tight"], float)

    @property
    def box_xywh(self) -> np.ndarray:
        """(4,) float: COCO's ``bbox``, ``[x, y, w, h]`` (the same box as :attr:`box_xyxy`)."""
        return np.asarray(self.record["bbox"], float)

    @property
    def corners_cam(self) -> np.ndarray:
        """(8, 3) float: the 3D box corners in the camera frame (metres; x right, y down, z forward),
        Omni3D's corner order."""
        return np.asarray(self.record["bbox3D_cam"], float).reshape(8, 3)

    @property
    def center_cam(self) -> np.ndarray:
        """(3,) float: the box centre in the camera frame (metres)."""
        return np.asarray(self.record["center_cam"], float)

    @property
    def R_cam(self) -> np.ndarray:
        """(3, 3) float: object -> camera rotation."""
        return np.asarray(self.record["R_cam"], float).reshape(3, 3)

    @property
    def dimensions(self) -> np.ndarray:
        """(3,) float: ``[W, H, L]`` metres."""
        return np.asarray(self.record["dimensions"], float)

    @property
    def visibility(self) -> float:
        return float(self.record["visibility"])

    def mask(self) -> np.ndarray:
        """(h, w) bool: the parcel's visible pixels (its COCO RLE ``segmentation``)."""
        from ..core.release import rle

        try:
            return rle.decode(self.record["segmentation"]).astype(bool)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ReleaseError(self.release, f"annotation {self.id}: unreadable segmentation ({exc})") from None

    @property
    def damage_types(self) -> list[str]:
        """What damaged the parcel (``drop``, ``crush``, ``impact``, ``puncture``, ``water``, ...); [] if intact."""
        return list(self.record.get("damage_types") or [])

    def damage_mask(self) -> np.ndarray | None:
        """(h, w) uint8 bits of the parcel's damaged pixels: 1 where its surface lies more than 3 mm
        from its cuboid, 2 where it shows a water stain, a scuff or a torn label; None when the release
        was made without damage masks (``render.damage_mask`` off)."""
        from PIL import Image

        from ..core.io.safeio import open_regular, picture_problem

        rel = self.record.get("damage_mask_path")
        if rel is None:
            return None
        path = inside(self.release, rel, "damage_mask_path", self.release)
        with open_regular(path, what="damage mask") as fh:
            try:
                with Image.open(fh) as im:
                    mode, mask = im.mode, np.asarray(im)
            except (OSError, ValueError, Image.DecompressionBombError) as exc:
                raise ReleaseError(path, picture_problem(exc).replace("the image", "the damage mask")) from None
        size = list((self.record.get("segmentation") or {}).get("size") or [])
        if mode != "L" or mask.ndim != 2 or (size and list(mask.shape) != size):
            raise ReleaseError(path, f"the damage mask is a {mode} {'x'.join(map(str, mask.shape[::-1]))} picture, "
                                     f"not 8-bit grey of the image's size")
        return mask

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The GT mesh in the camera frame: ((V, 3) float metres, (F, 3) int faces)."""
        from ..core.io.objio import read_obj

        path = inside(self.release, self.record["model"], "model", self.release)
        mesh = read_obj(path)
        vertices = np.asarray(mesh.vertices, float) @ self.R_cam.T + self.center_cam
        return vertices, np.asarray(mesh.faces, int)


@dataclass(frozen=True)
class Sample:
    """One image of a split, its camera and its objects; files are read on demand."""

    image_record: dict
    objects: tuple[ParcelObject, ...]
    release: Path = field(repr=False)

    @property
    def image_id(self) -> int:
        return int(self.image_record["id"])

    @property
    def file(self) -> str:
        """The RGB image, relative to the release."""
        return str(self.image_record["file_path"])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) pixels."""
        return int(self.image_record["width"]), int(self.image_record["height"])

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float: the pinhole intrinsics (pixels; principal point in pixel-edge coordinates)."""
        return np.asarray(self.image_record["K"], float).reshape(3, 3)

    def _path(self, key: str, fallback: str) -> Path:
        rel = self.image_record.get(key)
        if rel is None:  # merged before the record named its files: the scene folder's own names
            rel = f"{Path(self.file).parent.as_posix()}/{fallback}"
        return inside(self.release, rel, key, self.release)

    def image(self) -> np.ndarray:
        """(h, w, 3) uint8 RGB."""
        return np.asarray(self._picture(self._path("file_path", layout.RGB), "image").convert("RGB"))

    def depth(self) -> np.ndarray:
        """(h, w) float32: z-depth in metres along the camera's axis, ``inf`` where no surface."""
        from ..core.io.exr import read_depth
        from ..core.io.safeio import check_regular

        path = self._path("depth_file", layout.DEPTH)
        check_regular(path, what="depth map")  # a FIFO would block OpenEXR forever
        depth = read_depth(path)
        self._check_size(depth.shape, path, "depth map")
        return depth

    def instance_ids(self) -> np.ndarray:
        """(h, w) int: mask.png's instance ids (0 background; :attr:`instances` says which is which)."""
        return np.asarray(self._picture(self._path("mask_file", layout.MASK), "mask")).astype(np.int64)

    def _picture(self, path: Path, what: str):
        """A PNG of the scene, read from a checked regular file, of the record's size."""
        from PIL import Image

        from ..core.io.safeio import open_regular, picture_problem

        with open_regular(path, what=what) as fh:
            try:
                with Image.open(fh) as im:
                    im.load()
                    picture = im.copy()
            except (OSError, ValueError, Image.DecompressionBombError) as exc:
                raise ReleaseError(path, picture_problem(exc).replace("the image", f"the {what}")) from None
        self._check_size((picture.height, picture.width), path, what)
        return picture

    def _check_size(self, shape: tuple, path: Path, what: str) -> None:
        """ReleaseError unless ``shape`` (height, width, ...) is the image record's size."""
        width, height = self.size
        if tuple(shape[:2]) != (height, width):
            raise ReleaseError(path, f"the {what} is {shape[1]}x{shape[0]}, its image record says {width}x{height}")

    @property
    def instances(self) -> list[dict]:
        """Which mask id is which object: ``{"instance_id", "kind", "model", "annotation_id"}`` each
        (empty for releases merged before records listed them)."""
        return list(self.image_record.get("mask_instances") or [])


class SplitView:
    """The samples of one split, in image-id order: ``len``, indexing and iteration."""

    def __init__(self, release: Path, split: str, dataset: dict):
        self.release, self.name = release, split
        source = release / layout.dataset_name(split)
        _check_records(dataset, source)  # the release format's own checks: a bad record is one line here
        images, annotations = dataset["images"], dataset["annotations"]
        by_image: dict[int, list[ParcelObject]] = {}
        for ann in annotations:
            by_image.setdefault(ann.get("image_id"), []).append(ParcelObject(ann, release))
        self._images = sorted(images, key=lambda im: im["id"])
        self._objects = by_image
        self.categories = list(dataset.get("categories") or [])

    def __len__(self) -> int:
        return len(self._images)

    def __getitem__(self, index: int) -> Sample:
        image = self._images[index]
        return Sample(image, tuple(sorted(self._objects.get(image["id"], []), key=lambda o: o.id)), self.release)

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def __repr__(self) -> str:
        return f"SplitView({self.name!r}, {len(self)} images)"


def _check_records(dataset, source: Path) -> None:
    """Every image and annotation record against the release schema (core/release/schema.py):
    ReleaseError naming the file and the first problem, so that no malformed record reaches a reader."""
    from ..core.release import schema_check

    shape = schema_check.outline_problem(dataset, source.name)
    if shape:
        raise ReleaseError(source, shape.removeprefix(f"{source.name}: "))
    for kind, key in (("image", "images"), ("annotation", "annotations")):
        for record in dataset[key]:
            if schema_check.malformed(record, kind):
                first = next(p for p in schema_check.check_record(record, kind, f"{kind} {record.get('id')}")
                             if "unknown key" not in p)
                raise ReleaseError(source, first)
    ids = {im["id"] for im in dataset["images"]}
    orphan = next((a for a in dataset["annotations"] if a["image_id"] not in ids), None)
    if orphan is not None:
        raise ReleaseError(source, f"annotation {orphan['id']}: image_id {orphan['image_id']} has no image record")


class Release:
    """A released (or merged) Parcel3D folder: ``Parcel3D_<split>.json`` and the scenes they name."""

    def __init__(self, path: os.PathLike | str):
        self.path = Path(path)
        if not self.path.is_dir():
            raise ReleaseError(self.path, "is not a release folder")
        if not self.splits:
            raise ReleaseError(self.path, f"no {layout.DATASET_GLOB} here (run 'python -m farm release' first)")

    @cached_property
    def splits(self) -> list[str]:
        """The splits this release has, in train, validation, test order."""
        return [s for s in SPLITS if (self.path / layout.dataset_name(s)).is_file()]

    def split(self, name: str) -> SplitView:
        if name not in self.splits:
            raise ReleaseError(self.path, f"no split {name!r} (has {', '.join(self.splits)})")
        path = inside(self.path, layout.dataset_name(name), "annotations file", self.path)  # no link out of it
        return SplitView(self.path, name, read_json_object(path, "annotations file"))

    def __repr__(self) -> str:
        return f"Release({os.fspath(self.path)!r}, splits={self.splits})"
