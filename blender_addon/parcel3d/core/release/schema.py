"""The release format, defined once: the files of a release and of a scene folder, and every key of
every record a merged dataset file holds (JSON types, unit or frame, meaning, whether required).

``validate`` checks each merged record against it (:mod:`.schema_check`), and ``docs/format.md`` is
generated from it (:mod:`.format_doc`), so the document and the checks cannot drift apart::

    PYTHONPATH=blender_addon python -m parcel3d.core.release.format_doc > docs/format.md
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import layout
from ..names import SPLITS
from .omni3d import BBOX_MODE_XYWH_ABS, CATEGORIES, DATASET_ID

#: JSON types, by the names JSON Schema gives them.
JSON_TYPES = ("object", "array", "string", "integer", "number", "boolean", "null")


@dataclass(frozen=True)
class Key:
    """One key of a record.

    ``types``: its JSON types (``"integer|null"``); ``shape``: for arrays, the length at each nesting
    level (None: any length); ``items``: the JSON type of an array's innermost elements, or the
    record kind of an array's elements or of an object (see :data:`RECORDS`).
    """

    name: str
    types: str
    unit: str
    meaning: str
    required: bool = True
    shape: tuple = ()
    items: str = ""

    @property
    def type_list(self) -> tuple[str, ...]:
        return tuple(self.types.split("|"))


@dataclass(frozen=True)
class Record:
    kind: str
    about: str
    keys: tuple[Key, ...]

    def key(self, name: str) -> Key | None:
        return next((k for k in self.keys if k.name == name), None)


def _k(name, types, unit, meaning, *, optional=False, shape=(), items=""):
    return Key(name, types, unit, meaning, not optional, tuple(shape), items)


_PX_EDGES = "pixels, [x0, y0, x1, y1], pixel edges"
_CAM = "metres, Omni3D camera"
_PIX3D = "Pix3D camera"
_BOX = "model box frame (`texture.box_to_file`)"

RECORDS: dict[str, Record] = {r.kind: r for r in (
    Record("dataset", "The top level of a merged dataset file (one per split).", (
        _k("info", "object", "", "what the file is", items="info"),
        _k("images", "array", "", "one record per scene (rendered image), sorted by id", items="image"),
        _k("categories", "array", "", "the two categories", items="category"),
        _k("annotations", "array", "", "one record per annotated parcel (one per scene), sorted by image",
           items="annotation"),
    )),
    Record("info", "The dataset's description (Omni3D's `info`).", (
        _k("id", "integer", "", f"the dataset id, {DATASET_ID} (Parcel3D's in Omni3D); every record's `dataset_id`"),
        _k("source", "string", "", "`Parcel3D`"),
        _k("name", "string", "", "`Parcel3D <split>`"),
        _k("split", "string", "", f"the split: {', '.join(SPLITS)}"),
        _k("version", "string", "", "the version of the factory that merged the file"),
        _k("url", "string", "", "the Parcel3D project page"),
        _k("units", "string", "", "`metres`: the unit of every length in the file"),
        _k("generator", "string", "", "`Parcel3D factory`"),
    )),
    Record("image", "One rendered scene (Omni3D's image record, plus the paths of its depth map and mask).", (
        _k("id", "integer", "", "the scene's index in the plan + 1; the annotations' `image_id`"),
        _k("dataset_id", "integer", "", f"{DATASET_ID}"),
        _k("width", "integer", "pixels", "image width"),
        _k("height", "integer", "pixels", "image height"),
        _k("file_path", "string", "release-relative POSIX path", f"the scene's `{layout.RGB}`"),
        _k("file_name", "string", "release-relative POSIX path",
           "the same as `file_path` (the COCO / detectron2 name)"),
        _k("K", "array", "pixels, pixel-edge convention", "intrinsics [[f, 0, px], [0, f, py], [0, 0, 1]]: "
           "square pixels, principal point at the image centre (width / 2, height / 2)", shape=(3, 3), items="number"),
        _k("src_90_rotate", "integer", "", "Omni3D's count of 90-degree rotations of the source image: always 0"),
        _k("src_flagged", "boolean", "", "Omni3D's flag for source images with doubtful labels: always false"),
        _k("depth_file", "string", "release-relative POSIX path", f"the scene's `{layout.DEPTH}` (z-depth, see "
           "[depth](#depth))"),
        _k("mask_file", "string", "release-relative POSIX path", f"the scene's `{layout.MASK}` (instance ids)"),
        _k("mask_instances", "array", "", f"which pixel value of `{layout.MASK}` is which object, by instance id "
           "(0, the background, is not listed)", items="mask_instance"),
    )),
    Record("mask_instance", f"One object of a scene's `{layout.MASK}` (an item of an image's `mask_instances`). "
           "Instance ids are 1 for the target and 2, 3, .. for the distractors in the spec's order; a distractor "
           "removed by an occlusion re-render (`occlusion_resamples[].removed_instance`) is not in the render and "
           "not listed. A listed object may still have no pixel (hidden or out of the frame).", (
        _k("instance_id", "integer", f"pixel value of `{layout.MASK}`", "1: the target, 2..: distractors"),
        _k("kind", "string", "", "`target` or `distractor`"),
        _k("asset", "string", "", f"its registry id (`{layout.REGISTRY}`)"),
        _k("model", "string", "", "the name of the model it was made from (GSO name)"),
        _k("annotation_id", "integer|null", "", "the `id` of its annotation (the target's); null for distractors, "
           "which are not annotated"),
    )),
    Record("category", "A category (Omni3D's `categories`).", (
        _k("id", "integer", "", "0 or 1 (0-based: a torchvision detector, with 0 for the background, needs id + 1)"),
        _k("name", "string", "", ", ".join(f"{c['id']}: `{c['name']}`" for c in CATEGORIES)),
        _k("supercategory", "string", "", "`box`"),
    )),
    Record("annotation", "The target parcel of one scene: Omni3D's annotation keys (as in the real Parcel3D "
           "release, with measured values where it wrote constants), then the factory's own.", (
        _k("id", "integer", "", "annotation id (the scene's index + 1)"),
        _k("image_id", "integer", "", "the `id` of its image"),
        _k("category_id", "integer", "", "0 normal box, 1 damaged box ([categories](#category))"),
        _k("category_name", "string", "", "`normal box` or `damaged box`"),
        _k("dataset_id", "integer", "", f"{DATASET_ID}"),
        _k("valid3D", "boolean", "", "Omni3D's flag for a usable 3D box: false exactly when `behind_camera`"),
        _k("bbox2D_tight", "array", _PX_EDGES, "extent of the target's visible pixels in the mask; "
           "[-1, -1, -1, -1] when none is visible", shape=(4,), items="number"),
        _k("bbox2D_proj", "array", _PX_EDGES, "box around the 8 projected corners of `bbox3D_cam`, not clipped; "
           "[-1, -1, -1, -1] when `behind_camera`", shape=(4,), items="number"),
        _k("bbox2D_trunc", "array", _PX_EDGES, "`bbox2D_proj` clipped to [0, width] x [0, height]",
           shape=(4,), items="number"),
        _k("bbox3D_cam", "array", _CAM, "the 8 corners of the 3D box, [[x, y, z], ...] in "
           "[corner order](#box-corners)", shape=(8, 3), items="number"),
        _k("center_cam", "array", _CAM, "centre of the 3D box [x, y, z]", shape=(3,), items="number"),
        _k("R_cam", "array", "Omni3D camera", "rotation object frame -> camera (p_cam = R_cam p_obj + center_cam); "
           "its columns are the box's x (L), y (H, down), z (W) axes", shape=(3, 3), items="number"),
        _k("dimensions", "array", "metres", "[W, H, L]: the box's extents along its z, y, x axes",
           shape=(3,), items="number"),
        _k("model", "string", "release-relative POSIX path", "the GT mesh `model/model.obj` (object frame)"),
        _k("voxel", "string", "release-relative POSIX path", "the GT voxels `model/model.binvox`"),
        _k("K", "array", "pixels", "[f, px, py] of the image's K", shape=(3,), items="number"),
        _k("model_R", "array", _PIX3D, "`R_cam` in the Pix3D camera: diag(-1, -1, 1) R_cam",
           shape=(3, 3), items="number"),
        _k("model_t", "array", f"metres, {_PIX3D}", "`center_cam` in the Pix3D camera: (-x, -y, z)",
           shape=(3,), items="number"),
        _k("behind_camera", "boolean", "", "some corner of the box has z <= 0 (then nothing is projected)"),
        _k("visibility", "number", "fraction [0, 1]", "visible target pixels / `visible_pixels_unoccluded` "
           "(1: nothing in front of it); 0 when it has no pixel"),
        _k("truncation", "number", "fraction [0, 1]", "the share of `bbox2D_proj`'s area outside the image "
           "(1 when behind the camera)"),
        _k("segmentation_pts", "integer", "pixels", "Omni3D's segmentation point count: here the visible target "
           "pixels (= `area`)"),
        _k("lidar_pts", "integer", "pixels", "Omni3D's LiDAR point count: here the visible target pixels with a "
           "finite depth in the depth map"),
        _k("depth_error", "number", "metres", "mean |depth map - z-buffer of the GT mesh| over the visible "
           "target pixels; -1 when not measurable"),
        _k("bbox_mode", "integer", "", f"{BBOX_MODE_XYWH_ABS}: detectron2's `BoxMode.XYWH_ABS`, the format of `bbox`"),
        _k("iscrowd", "integer", "", "COCO's crowd flag: always 0"),
        _k("bbox", "array", "pixels, [x, y, w, h], pixel edges", "`bbox2D_tight` as x0, y0, x1 - x0, y1 - y0; "
           "[-1, -1, -1, -1] when no pixel is visible", shape=(4,), items="number"),
        _k("keypoints", "array", "pixels, pixel-edge convention", "[u, v, 2] per projected corner of `bbox3D_cam`, "
           "in corner order, flattened (24 numbers); the COCO flag is always 2; u = v = -1 when `behind_camera`",
           shape=(24,), items="number"),
        _k("num_keypoints", "integer", "", "8"),
        _k("keypoints3d_unordered", "array", f"metres, {_PIX3D}", "the corners of `bbox3D_cam` in the Pix3D camera, "
           "flattened [x0, y0, z0, x1, ...] (24 numbers), in the same corner order despite the name",
           shape=(24,), items="number"),
        _k("area", "integer", "pixels", "visible target pixels (those of `segmentation`)"),
        _k("segmentation", "object", "", "the visible target pixels as COCO RLE ([rle](#rle))", items="rle"),
        _k("scene_id", "string", "", "`<split>_<index, 6 digits>`: the scene folder's name"),
        _k("spec_hash", "string", "sha256 hex", f"the scene spec's `hash` (its line of `{layout.SCENES_JSONL}`; also "
           f"in `{layout.COMPLETE}`)"),
        _k("seed", "integer", "", "the scene's seed (drawn from the plan's seed and the scene index)"),
        _k("target_asset", "string", "", "registry id of the target (`variant:<model>/<k>` or "
           "`damaged:<model>/<k>`)"),
        _k("source_model", "string", "", "the GSO model the target was made from"),
        _k("variant", "integer|null", "", "index of the scaled variant (of a damaged target: the variant it was "
           "dropped as)"),
        _k("distractors", "array", "", "model names of the spec's distractors in instance-id order (2, 3, ..), "
           "removed ones included", items="string"),
        _k("damage", "object|null", "", "the damage of a damaged box; null for a normal box", items="damage"),
        _k("damage_types", "array", "", "the damage types of the target: `drop`, `crush`, `impact`, `puncture`, "
           "`water`, `scuff`, `torn_label`; empty for a "
           "normal box", items="string"),
        _k("damage_mask_path", "string|null", "release-relative POSIX path", f"the scene's `{layout.DAMAGE_MASK}`: "
           "bit 1 where the visible target's surface lies more than 3 mm from its cuboid (dents, bulges, punctures), "
           "bit 2 where it shows a water stain, a scuff or a torn label corner, 0 elsewhere; all 0 for a normal "
           "box. null when the recipe's `render.damage_mask` is off"),
        _k("damaged_pixels", "integer|null", "pixels", "the damage mask's non-zero pixels; null without a mask"),
        _k("texture", "object", "", "the target's look", items="texture"),
        _k("decals", "array", "", "labels and logos painted on the target", items="decal"),
        _k("occlusion_resamples", "array", "", "the renders redone because the target was too hidden, in order "
           "(empty: the first render was kept)", items="occlusion_resample"),
        _k("depth_unit", "string", "", "`metres`: the unit of the depth map"),
        _k("visible_pixels_unoccluded", "integer", "pixels", "the target's pixels in a render of the target alone "
           "(its silhouette with nothing in front)"),
        _k("render_device", "object", "", "what rendered the image", items="render_device"),
        _k("clipped_fraction", "number|null", "fraction [0, 1]", "share of the image's pixels with a saturated "
           "(255) channel; null when not measured"),
    )),
    Record("rle", "COCO run-length encoding of a binary mask (an annotation's `segmentation`): see "
           "[run-length encoding](#run-length-encoding).", (
        _k("size", "array", "pixels", "[height, width]", shape=(2,), items="integer"),
        _k("counts", "string", "", "pycocotools' compressed run lengths (column-major, first run background)"),
    )),
    Record("damage", "How a damaged target was dented (an annotation's `damage`).", (
        _k("volume_ratio", "number", "fraction", "watertight volume of the dented mesh / the intact box's"),
        _k("impact_face", "string", _BOX, "the box face nearest the impact: `+x`, `-x`, `+y`, `-y`, `+z` or `-z`"),
        _k("preset", "string", "", "the damage preset (`presets/damage/`)"),
        _k("types", "array", "", "what made the damage: the mechanisms (`drop`, `crush`, `impact`), `puncture` "
           "when an impact tore through the board, `water`, `scuff` and `torn_label` for surface marks",
           items="string"),
        _k("punctures", "array", "", "the holes torn into the box, empty for none", items="puncture"),
        _k("hits", "integer", "", "how many drops, crushes or impacts made the damage one after the other (a "
           "`sequence` preset: 2-4; 0 for surface damage alone; else 1)"),
        _k("surface", "array", "", "water stains and scuffs on the box, empty for none", items="surface_mark"),
        _k("impact_direction_world", "array", "unit vector, world (Z up)", "direction from the box centre to the "
           "impact side", shape=(3,), items="number"),
        _k("impact_azimuth_deg", "number", "degrees [0, 360), world", "azimuth of that direction (from +X towards "
           "+Y)"),
        _k("impact_visible", "boolean", "", "the impact side faces sideways, so the camera was turned within "
           "+-30 degrees of it"),
    )),
    Record("puncture", "A hole torn into the target (a `damage.punctures` item). The GT mesh stays closed: the "
           "board inside the torn outline is a pocket pushed into the box, and the ring around it folds in "
           "([damage](damage.md#punctures)).", (
        _k("face", "string", _BOX, "the torn face: `+x`, `-x`, `+y`, `-y`, `+z` or `-z`"),
        _k("point_box_m", "array", "metres, " + _BOX, "the hole's centre on that face (undamaged position)",
           shape=(3,), items="number"),
        _k("radius_m", "number", "metres", "the outline's radius across (before its ragged edge)"),
        _k("aspect", "number", "", "the outline's length / width (a tine's slot is longer)"),
        _k("angle_deg", "number", "degrees", "the outline's long axis in the face's plane, from its first other "
           "box axis (x -> y -> z -> x)"),
        _k("seed", "integer", "", "the seed of the outline's ragged edge"),
        _k("depth_m", "number", "metres", "how deep the pocket goes into the box"),
        _k("refine_levels", "integer", "", "times the surface around the hole was refined (red-green)"),
        _k("clipped", "boolean", "", "the asked radius was reduced so the hole stays on its face"),
        _k("volume_ratio_dent", "number", "fraction", "the damaged mesh's volume ratio just before this tear (for "
           "a single impact, what its volume window was applied to)"),
        _k("pocket_volume_m3", "number", "cubic metres", "the volume the pocket takes from the box"),
    )),
    Record("surface_mark", "A water stain, a scuff or torn labels on the target (a `damage.surface` item), "
           "painted into its texture ([damage](damage.md#surface-damage)).", (
        _k("kind", "string", "", "`water` (a darker blotch with a tide line; the board under it wavy and swollen "
           "towards the edges by under 3 mm), `scuff` (a pale, fibrous streak) or `torn_label` (each shipping and "
           "handling label a scene sticks on loses a corner: the decal's `torn`)"),
        _k("face", "string", _BOX, "the face it is on: `+x`, `-x`, `+y`, `-y`, `+z` or `-z` (not for `torn_label`)",
           optional=True),
        _k("centre_m", "array", "metres, in the face's plane", "its centre along the face's two other box axes "
           "(x -> y -> z -> x order)", shape=(2,), items="number", optional=True),
        _k("fraction", "array", "fraction", "a torn label's range of torn-off sizes, of the label's edges",
           shape=(2,), items="number", optional=True),
        _k("radius_m", "number", "metres", "a stain's radius (before its ragged edge)", optional=True),
        _k("darken", "number", "factor", "how much a stain darkens the board (its colour is multiplied by this)",
           optional=True),
        _k("length_m", "number", "metres", "a scuff's length", optional=True),
        _k("width_m", "number", "metres", "a scuff's width", optional=True),
        _k("angle_deg", "number", "degrees", "a scuff's direction in the face's plane", optional=True),
        _k("strength", "number", "fraction", "how far a scuff pales the board at its middle", optional=True),
        _k("seed", "integer", "", "the seed of its ragged edge or fibres"),
    )),
    Record("texture", "The target's look (an annotation's `texture`).", (
        _k("kind", "string", "", "`original` (the model's own texture) or `cardboard` (a baked board)"),
        _k("compose", "boolean", "", "the texture was painted (a board, decals, or a damaged parcel's fill)"),
        _k("uv_mesh", "string", "", "registry id of the mesh whose UV atlas was painted; with `compose`",
           optional=True),
        _k("box_to_file", "array", "4x4 matrix, metres", "the model's box (OBB) frame -> its mesh file's frame; "
           "with `compose`", optional=True, shape=(4, 4), items="number"),
        _k("extents", "array", "metres", "the box's edge lengths along its x, y, z; with `compose`", optional=True,
           shape=(3,), items="number"),
        _k("size", "array", "pixels", "[width, height] of the painted texture; with `compose`", optional=True,
           shape=(2,), items="integer"),
        _k("cardboard", "object", "", "the board; with kind `cardboard`", optional=True, items="cardboard"),
    )),
    Record("cardboard", "The baked board of a cardboard look (`texture.cardboard`).", (
        _k("asset", "string", "", "registry id of the board (`board:<NNNN>`)"),
        _k("tile_m", "number", "metres", "physical size of the board image when mapped onto the box"),
    )),
    Record("decal", "One label or logo on the target (an item of an annotation's `decals`).", (
        _k("kind", "string", "", "`shipping`, `fragile` or `logo`"),
        _k("artwork", "string", "", "registry id of its artwork"),
        _k("face", "string", _BOX, "the box face it is on: `+x`, `-x`, `+y`, `-y`, `+z` or `-z`"),
        _k("centre", "array", "metres, face coordinates", "[u, v] of its centre; (0, 0) is the face centre",
           shape=(2,), items="number"),
        _k("size", "array", "metres", "[width, height] of its rectangle", shape=(2,), items="number"),
        _k("angle_deg", "number", "degrees", "rotation in the face plane, from +u towards +v"),
        _k("torn", "object|null", "", "a corner torn off (a damaged target with a `torn_label` mark): `corner` 0-3 "
           "(top left, top right, bottom right, bottom left of the artwork), `fraction` of its edges, `seed` of "
           "the tear line; null for none"),
    )),
    Record("occlusion_resample", "One render redone because the target was too hidden (an item of "
           "`occlusion_resamples`).", (
        _k("visibility", "number", "fraction [0, 1]", "the target's visibility in the render that was redone"),
        _k("removed_instance", "integer", "instance id", "the distractor removed before rendering again (absent "
           "from the final render and from `mask_instances`)"),
    )),
    Record("render_device", "What rendered the image (an annotation's `render_device`).", (
        _k("kind", "string", "", "`cpu` or `gpu`"),
        _k("backend", "string", "", "Cycles' GPU backend (`CUDA`, `OPTIX`, `HIP`, `METAL`, `ONEAPI`); gpu only",
           optional=True),
        _k("name", "string", "", "the GPU's name; gpu only", optional=True),
    )),
)}


@dataclass(frozen=True)
class File:
    path: str
    format: str
    meaning: str


SCENE_DIR = f"{layout.SCENES}/<split>/<scene_id>"

RELEASE_FILES = (
    File(layout.dataset_name("<split>"), "JSON", f"the merged Omni3D dataset of one split ({', '.join(SPLITS)}): "
         "[records](#records) below"),
    File(layout.SHA256SUMS, "text (`sha256sum` format)", "sha256 of every released file; `sha256sum -c` checks "
         "them; written last"),
    File(layout.DATASHEET, "Markdown", "the datasheet: counts, sources, and each distribution against the "
         "recipe's target range"),
    File(layout.PREVIEW, "JPEG", "contact sheet of the first scenes with their projected boxes"),
    File(f"{layout.STATS}/", "PNG files", "distribution plots (`stats/<name>.png`)"),
    File(f"{layout.BROWSE}/", "HTML, JS, JPEG, PNG", "the browse page (`browse/index.html`, open from the file "
         "system): thumbnails, filters, per-scene overlays; written by `release` and `farm browse`, not in the "
         "checksums ([Browse](browse.md))"),
    File(layout.PREVIEW_OCCLUDED, "JPEG", "on demand (`farm preview --occluded`), like the `preview_<N>.jpg` of "
         "`farm preview --count N` after a release: not in the checksums"),
    File(layout.CATALOG, "JSON", "the catalogued GSO models: class (picked / distractor), box, group, split"),
    File(layout.REGISTRY, "JSON", "every asset by registry id: its files, their sha256, its split"),
    File(f"{layout.MODELS}/", "folders", "the distractor models"),
    File(f"{layout.SCALED}/", "folders", "scaled variants of the picked models (intact targets)"),
    File(f"{layout.DAMAGED}/", "folders", "damaged variants (dropped in a cloth simulation)"),
    File(f"{layout.TEXTURES}/", "PNG + JSON", "the baked cardboard boards"),
    File(f"{layout.LABELS}/", "PNG + JSON", "decal artwork (shipping labels, handling labels, logos)"),
    File(f"{layout.ENVMAPS}/", "EXR / HDR + JSON", "environment maps"),
    File(layout.SCENES_JSONL, "JSON lines", "the plan: one scene spec per line (what each scene was rendered from)"),
    File(layout.RESOLVED_MANIFEST, "JSON", "the recipe the plan was made with, every key resolved"),
    File(layout.SCENE_PRESET, "JSON", "the scene preset the plan was made with"),
    File(layout.PLAN_STAMP, "JSON", "what the plan was made from (manifest, preset, registry, code)"),
    File(f"{SCENE_DIR}/", "folder", "one finished scene: [its files](#files-of-a-scene-folder)"),
    File(f"{layout.LOGS}/", "folder", "locks and per-scene timings: not part of a release"),
)

SCENE_FILES = (
    File(layout.RGB, "PNG, 8-bit RGB", "the image: sRGB (Blender's Standard view transform), no metadata; "
         "optional sensor noise"),
    File(layout.DEPTH, "OpenEXR, one float32 channel `Z`", "z-depth in metres along the camera's +z axis (not "
         "ray length), +inf where no surface was hit; single part, scanlines, ZIP compression ([depth](#depth))"),
    File(layout.MASK, "PNG, 8-bit grey (16-bit if an id reached 256)", "instance ids: 0 background (and the floor), "
         "1 the target, 2.. distractors: the image's `mask_instances`"),
    File(layout.DAMAGE_MASK, "PNG, 8-bit grey", "bits: 1 where the visible target's surface lies more than 3 mm "
         "from its cuboid, 2 where it shows a water stain, a scuff or a torn label corner (3 both), 0 elsewhere "
         "(all 0 for a normal box); written when the recipe's `render.damage_mask` is on ([damage masks](damage.md#damage-masks))"),
    File("model/model.obj", "Wavefront OBJ (+ `model.mtl`, `texture.<ext>`)", "the GT mesh in the object (box) "
         "frame, metres, with UVs"),
    File("model/model.binvox", "binvox", "GT voxels of the mesh on a `render.voxel_res`^3 grid around the box "
         "(translate = the grid's minimum corner, scale = its edge)"),
    File(layout.ANNOTATIONS, "JSON", "`{\"image\", \"annotations\", \"spec\"}`: this scene's records as rendered "
         "(the merged image record adds `depth_file`, `mask_file`, `mask_instances`) and its spec"),
    File(layout.COMPLETE, "JSON", "sha256 of every file above, the spec hash, Blender version and device; "
         "written last: the scene is finished"),
)
