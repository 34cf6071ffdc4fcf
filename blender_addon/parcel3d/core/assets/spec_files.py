"""A spec's asset ids -> the files of one release, checked against the hashes the spec recorded.

This is the only place a scene turns into paths, at render time, from the release root: a spec
planned on one machine renders unchanged on a node that mounts the release elsewhere, and a
spec whose assets were rebuilt since planning fails with one line instead of rendering stale.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from . import splits
from ..errors import ConfigError
from .registry import Registry


@dataclass(frozen=True)
class SceneFiles:
    """Every file a scene renders from (absolute paths inside the release)."""

    target_mesh: Path
    target_texture: Path | None
    distractors: tuple[tuple[Path, Path | None], ...]
    envmap: Path | None
    board: Path | None
    uv_mesh: Path | None
    decals: tuple[Path, ...]


def check_assets(spec: dict, registry: Registry, source=None) -> None:
    """Every asset ``spec`` records: in the registry with the hash the spec recorded, a record
    whose hash its files and metadata still give, of the scene's split, and no file of it listed
    by an asset of another split (a hand-edited spec or registry must not leak across splits)."""
    for asset_id, digest in spec["assets"].items():
        registry.get(asset_id, source)  # an unknown id names the spec line
        asset = registry.check_record(asset_id)  # a well-formed record whose hash its files give
        if asset.get("sha256") != digest:
            raise ConfigError(source, f"asset {asset_id!r} changed since this spec was planned (re-run plan)")
        if not splits.uses(asset["split"], spec["split"]):
            raise ConfigError(source, f"asset {asset_id!r} belongs to the {asset['split']} split, not to this "
                                      f"{spec['split']} scene")
        for rel in asset["files"].values():
            other = next((i for i, s in registry.file_splits(rel).items()
                          if not splits.uses(s, spec["split"])), None)
            if other is not None:
                raise ConfigError(registry.source, f"asset {asset_id!r} lists {rel!r}, a file of asset {other!r} "
                                                   f"of another split (a split leak; re-run plan)")


def resolve(spec: dict, registry: Registry, source=None) -> SceneFiles:
    """The files of ``spec`` (a validated spec) in ``registry``'s release."""
    check_assets(spec, registry, source)

    def file(asset_id: str, role: str) -> Path:
        return registry.verified_path(asset_id, role, source)

    def optional(asset_id: str, role: str) -> Path | None:
        return file(asset_id, role) if role in registry.get(asset_id, source)["files"] else None

    t = spec["target"]["asset"]
    look = spec["texture"]
    env = spec["environment"]
    return SceneFiles(
        target_mesh=file(t, "mesh"),
        target_texture=optional(t, "texture"),
        distractors=tuple((file(d["asset"], "mesh"), optional(d["asset"], "texture")) for d in spec["distractors"]),
        envmap=file(env["asset"], "image") if env["kind"] == "map" else None,
        board=file(look["cardboard"]["asset"], "image") if look["kind"] == "cardboard" else None,
        uv_mesh=file(look["uv_mesh"], "mesh") if look["compose"] else None,
        decals=tuple(file(d["artwork"], "image") for d in spec["decals"]),
    )
