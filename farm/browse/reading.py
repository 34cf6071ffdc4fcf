"""Reading a release for the browse page: one entry per image of every merged split."""

from __future__ import annotations

from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.names import SPLITS, inside

from .files import _SAFE_ID, _warn, finite_problem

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


def _dict(value) -> dict:
    return value if isinstance(value, dict) else {}


def _spec_summary(spec: dict | None) -> dict:
    """What the page shows of a scene's spec (not in the merged record): env map, resting face, camera."""
    if not isinstance(spec, dict):
        return {}
    env = _dict(spec.get("environment"))
    kind = env.get("kind")
    if kind == "map":
        env_name = str(env.get("asset", "?")).split(":", 1)[-1]
    elif kind:
        env_name = f"{kind} sky" if kind == "procedural" else str(kind)
    else:
        env_name = "?"
    target = _dict(spec.get("target"))
    camera = _dict(spec.get("camera"))
    resting = target.get("resting")
    out = {"env": env_name, "environment": env, "resting": resting if isinstance(resting, dict) else None,
           "preset": spec.get("preset"),
           "camera": {k: camera[k] for k in ("elevation_deg", "azimuth_deg", "distance_m", "focal_mm", "roll_deg")
                      if k in camera},
           "effects": spec.get("effects")}
    return {k: v for k, v in out.items() if v is not None}


def record_problem(obj, kind: str, where: str) -> str | None:
    """The first problem of a merged record (``kind``: image or annotation) against the release schema
    (a missing key, a wrong type or shape, a number that is not finite), also a non-finite number
    under an unknown key; None when the page can use it. One line naming ``where``."""
    from parcel3d.core.release.schema_check import check_record, malformed

    if malformed(obj, kind):
        return next(p for p in check_record(obj, kind, where) if not p.startswith(f"{where}: unknown key "))
    problem = finite_problem(obj)
    return f"{where}: {problem}" if problem else None


def read_scenes(release: Path, skipped: list[str] | None = None) -> list[dict]:
    """Every image of the release's merged datasets, in image-id order: its record, target annotation,
    scene folder and spec summary. A split file that cannot be read, or a record that is malformed
    (:func:`record_problem`), is one warning and is left out; what was left out is added to
    ``skipped`` (one line each). ConfigError when no split file could be read."""
    release = Path(release)
    skipped = [] if skipped is None else skipped
    found = [s for s in SPLITS if (release / layout.dataset_name(s)).is_file()]
    if not found:
        raise ConfigError(release, f"no {layout.DATASET_GLOB} here (run 'python -m farm merge' or "
                                   "'python -m farm release' first)")
    from parcel3d.core.io.jsonfile import read_json_object

    def leave_out(text: str) -> None:
        _warn(text)
        skipped.append(text)

    scenes, unreadable = [], []
    for split in found:
        path = release / layout.dataset_name(split)
        try:
            doc = read_json_object(inside(release, path.name, "annotations file", release), "annotations file")
            images, annotations = doc.get("images"), doc.get("annotations")
            if not isinstance(images, list) or not isinstance(annotations, list):
                raise ConfigError(path, "needs 'images' and 'annotations' lists")
        except Parcel3DError as exc:
            unreadable.append(exc)
            leave_out(f"{exc}; split {split} left out")
            continue
        by_image: dict = {}
        for k, ann in enumerate(annotations):
            if not isinstance(ann, dict):
                leave_out(f"{path}: annotations[{k}] is not an object; left out")
                continue
            image_id = ann.get("image_id")
            by_image.setdefault(image_id if isinstance(image_id, int) else None, []).append((k, ann))
        for k, ann in by_image.pop(None, []):
            leave_out(f"{path}: annotation {ann.get('id', f'[{k}]')!r} has no integer image_id; left out")
        for k, image in enumerate(images):
            rid = image.get("id") if isinstance(image, dict) and isinstance(image.get("id"), int) else f"[{k}]"
            problem = record_problem(image, "image", f"{path} image {rid}")
            anns = by_image.get(rid, []) if isinstance(rid, int) else []
            for j, ann in anns:
                if problem:
                    break
                problem = record_problem(ann, "annotation", f"{path} annotation {ann.get('id', f'[{j}]')}")
            if problem:
                leave_out(f"{problem}; scene left out")
                continue
            ann, target_id = _target(image, sorted((a for _, a in anns), key=lambda a: a["id"]))
            rel = str(image.get("file_path", ""))
            scene_id = str((ann or {}).get("scene_id") or Path(rel).parent.name)
            if not _SAFE_ID.match(scene_id):
                leave_out(f"{path}: image {image.get('id')}: scene id {scene_id!r} is not a plain name; left out")
                continue
            try:
                folder = inside(release, Path(rel).parent.as_posix(), "file_path", path) if rel else None
            except Parcel3DError as exc:
                _warn(f"{exc}; scene {scene_id} is shown as missing")
                folder = None
            scenes.append({"scene_id": scene_id, "split": split, "image": image, "annotation": ann,
                           "target_id": target_id, "folder": folder})
    if len(unreadable) == len(found):
        raise unreadable[0]
    scenes.sort(key=lambda s: (s["image"].get("id", 0), SPLITS.index(s["split"]), s["scene_id"]))
    seen: set[str] = set()
    unique = []
    for s in scenes:
        if s["scene_id"] in seen:
            leave_out(f"scene id {s['scene_id']!r} appears more than once; the later record is left out")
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


