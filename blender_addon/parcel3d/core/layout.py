"""The release folder's layout: every name a stage reads or writes, defined once.

All paths stored in a release are relative to its root (POSIX separators), so a release can be
moved, or rendered on nodes that mount it elsewhere.
"""

from __future__ import annotations

from pathlib import Path

# --- release files and folders (relative to the release root) ---
CATALOG = "catalog.json"
EXTRACTED = "extracted"          # zipped GSO models, extracted beside the catalog
ASSETS = "assets"
MODELS = "assets/models"         # catalogued models used as distractors (linked or copied in)
SCALED = "assets/scaled"         # scaled variants of picked models
DAMAGED = "assets/damaged"       # damaged variants
TEXTURES = "assets/textures"     # baked cardboard boards
LABELS = "assets/labels"         # decal artwork
ENVMAPS = "assets/envmaps"       # environment maps (linked or copied in)
REGISTRY = "assets/registry.json"
SPECS = "specs"
SCENES_JSONL = "specs/scenes.jsonl"
RESOLVED_MANIFEST = "specs/manifest.json"
SCENE_PRESET = "specs/scene_preset.json"
PLAN_STAMP = "specs/plan_stamp.json"
SCENES = "scenes"
LOGS = "logs"
LOCKS = "logs/locks"
TIMINGS = "logs/timings"         # one ``<scene_id>.json`` per rendered scene (the worker's timings)
SHA256SUMS = "SHA256SUMS"
DATASHEET = "DATASHEET.md"
PREVIEW = "preview.jpg"
#: On-demand sheets beside the release's files, never in SHA256SUMS: the most occluded scenes, and
#: ``preview --count N`` on a released folder (see :func:`preview_name`).
PREVIEW_OCCLUDED = "preview_occluded.jpg"
STATS = "stats"                  # distribution plots (``stats/<name>.png``)
#: The browse page (``browse/index.html``, by ``release`` and ``browse``): a view, never in SHA256SUMS.
BROWSE = "browse"
#: The merged Omni3D datasets, one per split: see :func:`dataset_name`.
DATASET_PREFIX = "Parcel3D_"
DATASET_GLOB = "Parcel3D_*.json"

# --- stage records: written beside a stage's outputs, keyed so a re-run can reuse them ---
MODEL_RECORD = "model.json"          # assets/models/<name>/model.json (one imported model)
VARIANTS_RECORD = "variants.json"    # assets/scaled/<name>/variants.json
DAMAGE_RECORD = "damage.json"        # assets/damaged/<model>/<k>/damage.json
TIMING_RECORD = "timing.json"        # assets/damaged/<model>/<k>/timing.json (left out of compat digests)
TEXTURES_INDEX = "textures.json"     # assets/textures/textures.json
LABELS_INDEX = "labels.json"         # assets/labels/labels.json
ENVMAPS_INDEX = "envmaps.json"       # assets/envmaps/envmaps.json

# --- per-scene files (in scenes/<split>/<scene_id>/) ---
#: ``_complete.json`` is written last and marks a finished scene.
COMPLETE = "_complete.json"
ANNOTATIONS = "annotations.json"
RGB = "rgb.png"
DEPTH = "depth.exr"
MASK = "mask.png"
#: The target's damaged pixels, two bits (1 off its cuboid, 2 stained, scuffed or a torn label); 0 the
#: rest. Written when the spec's ``render.damage_mask`` is on.
DAMAGE_MASK = "damage_mask.png"


def scene_dir_rel(spec: dict) -> str:
    """``scenes/<split>/<scene_id>`` (both validated against strict patterns by the spec schema)."""
    return f"{SCENES}/{spec['split']}/{spec['scene_id']}"


def dataset_name(split: str) -> str:
    return f"{DATASET_PREFIX}{split}.json"


def shard_name(k: int, n: int) -> str:
    return f"{SPECS}/shard-{k:05d}-of-{n:05d}.jsonl"


def find_release(path) -> Path | None:
    """The release folder holding ``path`` (a spec file, an annotations.json, any file inside)."""

    p = Path(path).resolve()
    for folder in [p] + list(p.parents):
        if (folder / REGISTRY).is_file():
            return folder
    return None


def preview_name(count: int) -> str:
    """The sheet ``preview --count N`` writes beside a released folder's checksummed ``preview.jpg``."""
    return f"preview_{int(count)}.jpg"
