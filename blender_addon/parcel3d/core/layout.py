"""The release folder's layout: every name a stage reads or writes, defined once.

All paths stored in a release are relative to its root (POSIX separators), so a release can be
moved, or rendered on nodes that mount it elsewhere.
"""

from __future__ import annotations

from pathlib import Path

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
SHA256SUMS = "SHA256SUMS"
DATASHEET = "DATASHEET.md"
PREVIEW = "preview.jpg"
STATS = "stats"
#: Per-scene files; ``_complete.json`` is written last and marks a finished scene.
COMPLETE = "_complete.json"
ANNOTATIONS = "annotations.json"


def scene_dir_rel(spec: dict) -> str:
    """``scenes/<split>/<scene_id>`` (both validated against strict patterns by the spec schema)."""
    return f"{SCENES}/{spec['split']}/{spec['scene_id']}"


def dataset_name(split: str) -> str:
    return f"Parcel3D_{split}.json"


def shard_name(k: int, n: int) -> str:
    return f"{SPECS}/shard-{k:05d}-of-{n:05d}.jsonl"


def find_release(path) -> Path | None:
    """The release folder holding ``path`` (a spec file, an annotations.json, any file inside)."""

    p = Path(path).resolve()
    for folder in [p] + list(p.parents):
        if (folder / REGISTRY).is_file():
            return folder
    return None
