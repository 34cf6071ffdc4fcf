"""Reading a release for the browse page: one entry per image of every merged split."""

from __future__ import annotations

from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.names import SPLITS, inside

from .files import _SAFE_ID, _warn

# --- reading the release ------------------------------------------------------------------------

def _target(image: dict, annotations: list[dict]) -> tuple[dict | None, int]:
    """The target's annotation of an image and its instance id in mask.png."""
    instances = image.get("mask_instances") or []
    target = next((m for m in instances if m.get("kind") == "target"), None)
    target_id = int(target["instance_id"]) if target else 1
    ann = None
    if target and target.get("annotation_id") is not None:
        ann = next((a for a in annotations if a.get("id") == target["annotation_id"]), None)
    return ann or (annotations[0] if annotations else None), target_id


def _spec_summary(spec: dict | None) -> dict:
    """What the page shows of a scene's spec (not in the merged record): env map, resting face, camera."""
    if not isinstance(spec, dict):
        return {}
    env = spec.get("environment") or {}
    if env.get("kind") == "map":
        env_name = str(env.get("asset", "?")).split(":", 1)[-1]
    elif env.get("kind"):
        env_name = f"{env['kind']} sky" if env["kind"] == "procedural" else str(env["kind"])
    else:
        env_name = "?"
    target = spec.get("target") or {}
    camera = spec.get("camera") or {}
    out = {"env": env_name, "environment": env, "resting": target.get("resting"), "preset": spec.get("preset"),
           "camera": {k: camera[k] for k in ("elevation_deg", "azimuth_deg", "distance_m", "focal_mm", "roll_deg")
                      if k in camera},
           "effects": spec.get("effects")}
    return {k: v for k, v in out.items() if v is not None}


def read_scenes(release: Path) -> list[dict]:
    """Every image of the release's merged datasets, in image-id order: its record, target annotation,
    scene folder and spec summary."""
    release = Path(release)
    found = [s for s in SPLITS if (release / layout.dataset_name(s)).is_file()]
    if not found:
        raise ConfigError(release, f"no {layout.DATASET_GLOB} here (run 'python -m farm merge' or "
                                   "'python -m farm release' first)")
    from parcel3d.core.io.jsonfile import read_json_object

    scenes = []
    for split in found:
        path = release / layout.dataset_name(split)
        doc = read_json_object(path, "annotations file")
        images, annotations = doc.get("images"), doc.get("annotations")
        if not isinstance(images, list) or not isinstance(annotations, list):
            raise ConfigError(path, "needs 'images' and 'annotations' lists")
        by_image: dict = {}
        for ann in annotations:
            by_image.setdefault(ann.get("image_id"), []).append(ann)
        for image in images:
            anns = sorted(by_image.get(image.get("id"), []), key=lambda a: a.get("id", 0))
            ann, target_id = _target(image, anns)
            rel = str(image.get("file_path", ""))
            scene_id = str((ann or {}).get("scene_id") or Path(rel).parent.name)
            if not _SAFE_ID.match(scene_id):
                _warn(f"{path}: image {image.get('id')}: scene id {scene_id!r} is not a plain name; left out")
                continue
            try:
                folder = inside(release, Path(rel).parent.as_posix(), "file_path", path) if rel else None
            except Parcel3DError as exc:
                _warn(f"{exc}; scene {scene_id} is shown as missing")
                folder = None
            scenes.append({"scene_id": scene_id, "split": split, "image": image, "annotation": ann,
                           "target_id": target_id, "folder": folder})
    scenes.sort(key=lambda s: (s["image"].get("id", 0), SPLITS.index(s["split"]), s["scene_id"]))
    seen: set[str] = set()
    unique = []
    for s in scenes:
        if s["scene_id"] in seen:
            _warn(f"scene id {s['scene_id']!r} appears more than once; the later record is left out")
            continue
        seen.add(s["scene_id"])
        unique.append(s)
    return unique


def _file(release: Path, image: dict, key: str, fallback: str, folder: Path | None) -> Path | None:
    rel = image.get(key)
    try:
        if rel:
            return inside(release, str(rel), key, release)
    except Parcel3DError:
        return None
    return folder / fallback if folder is not None else None


