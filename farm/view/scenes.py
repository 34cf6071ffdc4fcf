"""Choosing a release's scenes and reading what their records leave out (the spec), for ``view`` and ``export``.

Nothing here imports an optional package: both commands read the release through the loader
(:mod:`parcel3d.dataset.release`) and only their own module imports Rerun or FiftyOne.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.errors import Parcel3DError
from parcel3d.dataset.release import Release, ReleaseError, Sample


class SelectionError(Parcel3DError):
    """A command-line choice of scenes or splits names nothing in the release."""


@dataclass(frozen=True)
class Scene:
    """One image of a release: its split, its scene id and the loader's sample."""

    split: str
    sample: Sample

    @property
    def scene_id(self) -> str:
        return scene_id_of(self.sample)

    @property
    def folder(self) -> Path:
        """``scenes/<split>/<scene_id>`` (absolute)."""
        return (self.sample.release / self.sample.file).parent

    def spec(self) -> dict | None:
        """The scene's spec (its ``annotations.json``'s ``spec``), or None when that file is absent."""
        from parcel3d.core.io.jsonfile import read_json_object

        path = self.folder / layout.ANNOTATIONS
        if not path.is_file():
            return None
        spec = read_json_object(path, "scene annotations").get("spec")
        return spec if isinstance(spec, dict) else None


#: What reading one scene may raise (a missing or unreadable file, a record the loader cannot use): that
#: scene is skipped with one warning by ``view`` and ``export``, the others go on.
SCENE_ERRORS = (Parcel3DError, OSError, ValueError, TypeError, KeyError, IndexError, ArithmeticError)


def scene_problem(exc: BaseException, scene: Scene) -> str:
    """One line naming the file (or, when the error names none, the scene's folder) and the problem."""
    if isinstance(exc, Parcel3DError):
        return str(exc) if exc.path else f"{scene.folder}: {exc}"
    if isinstance(exc, OSError):
        from ..report import os_error_line

        return os_error_line(exc, scene.folder)
    return f"{scene.folder}: {' '.join(str(exc).split()) or type(exc).__name__}"


def scene_id_of(sample: Sample) -> str:
    """``<split>_<index>``: the name of the folder holding the sample's image."""
    for obj in sample.objects:
        if isinstance(obj.record.get("scene_id"), str):
            return obj.record["scene_id"]
    return Path(sample.file).parent.name


def open_release(path) -> Release:
    """The release at ``path``; a one-line ReleaseError naming it when there is none."""
    path = Path(path)
    if not path.exists():
        raise ReleaseError(path, "no such release folder (--release)")
    return Release(path)


def check_splits(release: Release, splits: list[str] | None) -> list[str]:
    """``splits`` (default: every split of the release, in train, validation, test order), each checked."""
    if not splits:
        return list(release.splits)
    for name in splits:
        if name not in release.splits:
            raise SelectionError(release.path / layout.dataset_name(name),
                                 f"--split {name}: no such split file (the release has {', '.join(release.splits)})")
    return list(dict.fromkeys(splits))


def select_scenes(release: Release, scene_ids: list[str] | None = None, splits: list[str] | None = None,
                  count: int | None = None) -> list[Scene]:
    """The chosen scenes: ``scene_ids`` (in that order; each must exist in one of ``splits``), else
    the first ``count`` images of ``splits`` in split order then image-id order (all when None)."""
    splits = check_splits(release, splits)
    if scene_ids:
        found: dict[str, Scene] = {}
        wanted = list(dict.fromkeys(scene_ids))
        for split in splits:
            for sample in release.split(split):
                sid = scene_id_of(sample)
                if sid in wanted:
                    found[sid] = Scene(split, sample)
        missing = [s for s in wanted if s not in found]
        if missing:
            raise SelectionError(release.path, f"--scene {' '.join(missing)}: no such scene in split(s) "
                                               f"{', '.join(splits)}")
        return [found[s] for s in wanted]
    chosen: list[Scene] = []
    for split in splits:
        for sample in release.split(split):
            if count is not None and len(chosen) >= count:
                return chosen
            chosen.append(Scene(split, sample))
    return chosen


def environment_name(spec: dict | None) -> str | None:
    """The spec's environment map (its registry id, e.g. ``env:venice_b``), or its kind when not a map."""
    env = (spec or {}).get("environment") or {}
    return env.get("asset") or env.get("kind")


def resting_face(spec: dict | None) -> str | None:
    """The target's face the parcel rests on (``+x`` ... ``-z``, model box frame), from the spec."""
    return (((spec or {}).get("target") or {}).get("resting") or {}).get("face")


def world_to_camera(spec: dict | None) -> np.ndarray | None:
    """(3, 3) world -> Omni3D camera rotation of the spec's camera, or None without a spec."""
    from parcel3d.core.geometry.camera import world_to_omni

    matrix = ((spec or {}).get("camera") or {}).get("matrix")
    if matrix is None:
        return None
    return world_to_omni(np.asarray(matrix, float))[0]


def impact_direction_cam(record: dict, spec: dict | None) -> np.ndarray | None:
    """(3,) unit vector from the box centre towards the impact side, in the camera frame; None for a
    normal box (or without the scene's spec, which holds the camera's orientation in the world)."""
    damage = record.get("damage")
    rot = world_to_camera(spec)
    if not damage or rot is None or damage.get("impact_direction_world") is None:
        return None
    d = rot @ np.asarray(damage["impact_direction_world"], float)
    n = float(np.linalg.norm(d))
    return d / n if n > 0 else None
