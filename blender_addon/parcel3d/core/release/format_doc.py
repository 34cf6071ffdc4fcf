"""``docs/format.md``, generated from the release format (:mod:`.schema`)::

    PYTHONPATH=blender_addon python -m parcel3d.core.release.format_doc > docs/format.md
"""

from __future__ import annotations

from .. import layout
from ..geometry.cuboid_frame import CORNER_SIGNS
from .omni3d import CATEGORIES
from .schema import RECORDS, RELEASE_FILES, SCENE_DIR, SCENE_FILES, Key, Record

NAV = ("[README](../README.md) · [Commands](commands.md) · [Assets](assets.md) · [Damage](damage.md) · "
       "[Look](look.md) · [Env maps](envmaps.md) · [Cluster](cluster.md) · [Annotations](annotations.md) · "
       "[Format](format.md) · [Browse](browse.md) · [View](view.md) · [Add-on](addon.md) · [Analysis](analysis.md) · [Compat](compat.md) · "
       "[Benchmarks](benchmarks.md)")

#: Reading one scene's depth map and mask: docs/format.md shows it, tests/test_format_doc.py runs it.
READING = """\
import json, numpy as np, OpenEXR
from PIL import Image
root, split = "path/to/release", "train"
data = json.load(open(f"{root}/<DATASET>"))
image = data["images"][0]
with OpenEXR.File(f"{root}/{image['depth_file']}") as exr:
    depth = np.array(exr.channels()["Z"].pixels)           # (h, w) float32, metres, inf: no surface
ids = np.asarray(Image.open(f"{root}/{image['mask_file']}"))  # (h, w) uint8 instance ids
target = ids == next(m["instance_id"] for m in image["mask_instances"] if m["kind"] == "target")
""".replace("<DATASET>", layout.dataset_name("{split}"))

#: Decoding a segmentation with pycocotools (same pixels as ``target`` above).
READING_RLE = """\
from pycocotools import mask as coco_mask
ann = next(a for a in data["annotations"] if a["image_id"] == image["id"])
seg = ann["segmentation"]
visible = coco_mask.decode({"size": seg["size"], "counts": seg["counts"].encode()}).astype(bool)
"""


def _cell(text: str) -> str:
    return str(text).replace("\n", " ").replace("|", "\\|")


def type_text(key: Key) -> str:
    """``array[8][3] of number``, ``object ([texture](#texture))``, ``integer or null``."""
    parts = []
    for t in key.type_list:
        if t == "array":
            dims = "".join(f"[{n}]" if n is not None else "[]" for n in key.shape)
            of = f"[{key.items}](#{key.items})" if key.items in RECORDS else key.items
            parts.append(f"array{dims}" + (f" of {of}" if of else ""))
        elif t == "object" and key.items in RECORDS:
            parts.append(f"object ([{key.items}](#{key.items}))")
        else:
            parts.append(t)
    return " or ".join(parts)


def _files_table(files) -> list[str]:
    rows = ["| file | format | content |", "| --- | --- | --- |"]
    return rows + [f"| `{_cell(f.path)}` | {_cell(f.format)} | {_cell(f.meaning)} |" for f in files]


def _record_table(record: Record) -> list[str]:
    rows = ["| key | type | unit / frame | required | meaning |", "| --- | --- | --- | --- | --- |"]
    return rows + [f"| `{k.name}` | {_cell(type_text(k))} | {_cell(k.unit)} | {'yes' if k.required else 'no'} | "
                   f"{_cell(k.meaning)} |" for k in record.keys]


def _corner_table() -> list[str]:
    rows = ["| corner | x (L) | y (H) | z (W) |", "| --- | --- | --- | --- |"]
    half = {-1.0: "-", 1.0: "+"}
    return rows + [f"| {i} | {half[s[0]]}L/2 | {half[s[1]]}H/2 | {half[s[2]]}W/2 |" for i, s in enumerate(CORNER_SIGNS)]


def markdown() -> str:
    """docs/format.md: the files, every record's keys, the conventions and how to read the files."""
    ds = layout.dataset_name("<split>")
    lines = [
        "# Release format", "", NAV, "",
        "Module paths such as `core/scenes/plan.py`, `bl/render.py` and `ui/panels.py` are under "
        "`blender_addon/parcel3d/`; `farm/...` is at the repository root. The stage map on the "
        "[front page](../README.md#stage-map) says which module does what.", "",
        "What a release contains and what every key of its JSON means. This page is generated from "
        "`core/release/schema.py`, which `validate` checks every merged record against (a missing "
        "required key, an unknown key or a wrong JSON type is one line naming the file, the record and the "
        "key): regenerate it with "
        "`PYTHONPATH=blender_addon python -m parcel3d.core.release.format_doc > docs/format.md`. "
        "How the values are measured and checked: [Annotations](annotations.md).", "",
        "All paths in records are relative to the release folder, with `/` separators. All lengths are "
        "metres, all pixel coordinates follow the [pixel convention](#pixels). JSON files are written with "
        "sorted keys; a key's order means nothing.", "",
        "## Files of a release", "",
        *_files_table(RELEASE_FILES), "",
        "`SHA256SUMS` lists the merged datasets, the datasheet, the preview, the plots, the catalog, the "
        "registry and the asset files it lists, `specs/`, and every file of every finished scene of the plan.", "",
        "## Files of a scene folder", "",
        f"In `{SCENE_DIR}/` (`<scene_id>` is `<split>_<index, 6 digits>`):", "",
        *_files_table(SCENE_FILES), "",
        "## Records", "",
        f"A merged `{ds}` is one JSON object. Its records, and the objects nested in them, hold exactly the "
        "keys below (required: present in every record; the others as the meaning says).", "",
    ]
    for record in RECORDS.values():
        lines += [f"### {record.kind}", "", record.about, "", *_record_table(record), ""]
    lines += [
        "## Conventions", "",
        "Defined once in code: `core/geometry/camera.py` (frames, pixels, K) and "
        "`core/geometry/cuboid_frame.py` (the box frame and its corner order); "
        "[Annotations](annotations.md#conventions) has the same in prose.", "",
        "### Frames", "",
        "| frame | axes | used by |", "| --- | --- | --- |",
        "| Omni3D camera | +x right, +y down, +z forward (the optical axis) | `bbox3D_cam`, `center_cam`, `R_cam`; "
        "Cube R-CNN |",
        "| Pix3D camera | +x left, +y up, +z forward: diag(-1, -1, 1) of the Omni3D camera | `model_R`, `model_t`, "
        "`keypoints3d_unordered`; Mesh R-CNN |",
        "| object (box) frame | origin at the box centre; x along the length L, y along the height H (pointing "
        "down), z along the width W; H is the box axis closest to world vertical, L the longer horizontal edge | "
        "`dimensions` = [W, H, L], `model/model.obj`, `model/model.binvox` |",
        "| world | Blender's: Z up, metres | the spec, `damage.impact_direction_world` |",
        "| model box frame | the source model's oriented box (OBB), `texture.box_to_file` | `texture`, `decals`, "
        "`damage.impact_face` |", "",
        "A box corner in the camera is `center_cam + R_cam @ corner_object`.", "",
        "### Box corners", "",
        "The 8 corners of `bbox3D_cam`, `keypoints` and `keypoints3d_unordered` follow Omni3D's "
        "`get_cuboid_verts_faces` (`CORNER_SIGNS` in `core/geometry/cuboid_frame.py`), in the object frame:", "",
        *_corner_table(), "",
        "Corners 1, 2, 5, 6 are the +L/2 face (drawn in red in the previews).", "",
        "### Pixels", "",
        "Pixel coordinates put (0, 0) on the top-left corner of the first pixel: pixel (i, j) (column i, row j) "
        "has its centre at (i + 0.5, j + 0.5), and the principal point of a W x H image is (W / 2, H / 2). "
        "Box edges are pixel edges: a box around pixel columns 10..19 has x0 = 10, x1 = 20.", "",
        "### 2D boxes", "",
        "- `bbox` is **[x, y, w, h]** (`bbox_mode` 1, detectron2's `XYWH_ABS`), from the visible pixels.",
        "- `bbox2D_tight`, `bbox2D_proj` and `bbox2D_trunc` are **[x0, y0, x1, y1]**: the visible pixels' "
        "extent, the projected 3D box's extent, and that clipped to the image.",
        "- [-1, -1, -1, -1] means no box (nothing visible, or the box is behind the camera).", "",
        "### Categories", "",
        ", ".join(f"`{c['id']}` {c['name']}" for c in CATEGORIES) + ": ids are 0-based, as Omni3D and detectron2 "
        "use them. A torchvision detector reserves 0 for the background: use `category_id + 1` there.", "",
        "### Run-length encoding", "",
        "`segmentation` is COCO's compressed RLE, as pycocotools writes it: `size` is [height, width], `counts` "
        "the run lengths of the mask read column by column (column-major, Fortran order), starting with a "
        "run of background (possibly empty), coded as pycocotools' `maskApi.c` strings. pycocotools decodes "
        "it (pass `counts` as bytes); so does `core/release/rle.py`, which needs no compiled wheel.", "",
        "### Depth", "",
        f"`{layout.DEPTH}` holds the z-depth of the whole scene: the distance along the camera's +z axis "
        "(the optical axis) in metres, not the length of the ray; float32, one channel `Z`; +inf where the "
        "ray hit nothing (background). With a floor (`effects.floor` in the spec) the floor has depth but "
        f"instance id 0 in `{layout.MASK}`. Back-project pixel (i, j) with depth z as x = (i + 0.5 - px) z / f, "
        "y = (j + 0.5 - py) z / f in the Omni3D camera.", "",
        "### Mask", "",
        f"`{layout.MASK}` holds one instance id per pixel: 0 background, 1 the target, 2.. distractors, as the "
        "image's `mask_instances` lists them. It is 8-bit while every id is below 256 (always in practice). "
        "`mask == 1` is the target's `segmentation`.", "",
        "## Reading a scene", "",
        "Depth with OpenEXR, mask with PIL:", "",
        "```python", *READING.rstrip("\n").split("\n"), "```", "",
        "The target's `segmentation` with pycocotools (the same pixels as `target`):", "",
        "```python", *READING_RLE.rstrip("\n").split("\n"), "```", "",
    ]
    return "\n".join(lines).rstrip("\n") + "\n"


if __name__ == "__main__":
    import sys

    sys.stdout.write(markdown())
