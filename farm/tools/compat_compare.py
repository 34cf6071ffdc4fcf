"""What ``make compat`` compares between two engines' releases of the same plan: specs, derived assets
(byte for byte), and the annotations and images of the same scenes (geometry exactly, masks and pixels
by IoU and PSNR)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.analysis.image_metrics import psnr_8bit
from parcel3d.core.io.jsonfile import read_json_object

#: Annotation keys two engines must write identically (geometry), and the boxes that come from masks.
GEOMETRIC = ("bbox3D_cam", "R_cam", "K", "model_R", "model_t", "dimensions", "center_cam")
MASK_BOXES = ("bbox2D_tight", "bbox")


def same_plan(ref: Path, other: Path) -> bool:
    """The two releases' scene specs are equal once each release's own folder is written the same (the
    spec hash covers the paths, so it is left out)."""
    plans = []
    for release in (ref, other):
        path = release / layout.SCENES_JSONL
        if not path.is_file():
            return False
        specs = [json.loads(line.replace(str(release), "<OUT>")) for line in path.read_text().splitlines()]
        plans.append([{k: v for k, v in spec.items() if k != "hash"} for spec in specs])
    return plans[0] == plans[1]


def _digest(folder: Path, skip=(layout.TIMING_RECORD,)) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name not in skip:
            h.update(str(p.relative_to(folder)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def same_assets(ref: Path, other: Path) -> str:
    """Which derived assets (variants, damaged models, boards, label art) are byte-identical to the reference's."""
    from PIL import Image

    kinds = {"scaled": "variants", "damaged": "damage", "textures": "boards", "labels": "labels"}
    same, differ = [], []
    for folder, name in kinds.items():
        a, b = ref / layout.ASSETS / folder, other / layout.ASSETS / folder
        if not a.is_dir() and not b.is_dir():
            continue
        if a.is_dir() and b.is_dir() and _digest(a) == _digest(b):
            same.append(name)
            continue
        if folder == "textures" and a.is_dir() and b.is_dir():
            psnrs = [psnr_8bit(np.asarray(Image.open(p)), np.asarray(Image.open(b / p.name)))
                     for p in sorted(a.glob("board_*.png")) if (b / p.name).is_file()]
            finite = [v for v in psnrs if np.isfinite(v)]
            name += f" (pixels, PSNR >= {min(finite):.0f} dB)" if finite else ""
        differ.append(name)
    return (" ".join(same) + " identical" if same else "") + ("; differ: " + ", ".join(differ) if differ else "")



def compare(ref: Path, other: Path) -> dict:
    """Annotations and images of the same specs rendered by two engines."""
    from PIL import Image

    from parcel3d.core.release import rle

    result = {"scenes": 0, "geometric_differs": [], "mask_box_px": 0.0, "mask_iou_min": 1.0, "psnr": [],
              "missing": []}
    for marker in sorted(ref.glob(f"{layout.SCENES}/*/*/{layout.COMPLETE}")):
        rel = marker.parent.relative_to(ref)
        if not (other / rel / layout.COMPLETE).is_file():
            result["missing"].append(str(rel))
            continue
        a = read_json_object(ref / rel / layout.ANNOTATIONS, "scene annotations")
        b = read_json_object(other / rel / layout.ANNOTATIONS, "scene annotations")
        result["scenes"] += 1
        for x, y in zip(a["annotations"], b["annotations"]):
            for key in GEOMETRIC:
                if x[key] != y[key]:
                    result["geometric_differs"].append(f"{rel}: {key}")
            for key in MASK_BOXES:
                result["mask_box_px"] = max(result["mask_box_px"],
                                            float(np.max(np.abs(np.subtract(x[key], y[key])))))
            ma, mb = rle.decode(x["segmentation"]), rle.decode(y["segmentation"])
            union = (ma | mb).sum()
            result["mask_iou_min"] = min(result["mask_iou_min"], float((ma & mb).sum() / union) if union else 1.0)
        ia = np.asarray(Image.open(ref / rel / layout.RGB))
        ib = np.asarray(Image.open(other / rel / layout.RGB))
        result["psnr"].append(psnr_8bit(ia, ib))
    return result
