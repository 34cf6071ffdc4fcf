"""Bringing outside assets into a release: distractor models and environment maps.

A release must render on nodes that do not see the GSO roots or the HDRI folders, so the files
its scenes use are hard-linked (same disk) or copied under ``OUT/assets``. Keyed by content:
a file is copied again only when the source's sha256 changed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.io.atomic import link_or_copy, write_text_atomic
from parcel3d.core.catalog.entry import resolved_files
from parcel3d.core.envmaps.files import measure_envmap
from parcel3d.core.envmaps.panorama import list_panoramas
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.io.hashing import content_key
from parcel3d.core.io.jsonfile import read_json_object
from parcel3d.core.names import check_component
from parcel3d.core.assets.records import current_record, write_record
from parcel3d.core.assets.roots import Roots, cached_sha256
from parcel3d.core.catalog.variants import rewrite_mtl

#: Bump when the imported files' layout changes.
IMPORT_STAGE = 2


def import_models(catalog: dict, roots: Roots, out: Path, classes=("distractor",)) -> tuple[dict, list[str]]:
    """Link every model of ``classes`` into ``out/<name>/``. Returns (name -> record, failures)."""
    out = Path(out)
    records, failed, copied = {}, [], 0
    for entry in catalog["models"]:
        if entry["class"] not in classes:
            continue
        folder = out / entry["name"]
        key = content_key({"stage": IMPORT_STAGE, "files": {r: f["sha256"] for r, f in sorted(entry["files"].items())
                                                            if r in ("mesh", "texture", "mtl")}})
        done = current_record(folder / layout.MODEL_RECORD, key)
        if done is not None:
            records[entry["name"]] = done
            continue
        try:
            files = resolved_files(entry, roots)
            link_or_copy(files["mesh"], folder / "model.obj")
            outputs = {"mesh": "model.obj"}
            texture = None
            if "texture" in files:
                texture = "texture" + Path(files["texture"]).suffix.lower()
                link_or_copy(files["texture"], folder / texture)
                outputs["texture"] = texture
            write_text_atomic(folder / "model.mtl", rewrite_mtl("newmtl material_0\nKd 1 1 1\n", texture))
            record = {"key": key, "name": entry["name"], "files": outputs}
            records[entry["name"]] = write_record(folder / layout.MODEL_RECORD, record, list(outputs.values()))
            copied += 1
        except Parcel3DError as exc:
            failed.append(str(exc))
    _prune(out, set(records), layout.MODEL_RECORD)
    print(f"imports: {len(records)} distractor models ({copied} linked in, {len(records) - copied} unchanged, "
          f"{len(failed)} failed) in {out}")
    return records, failed


def envmap_files(paths: list[str]) -> list[Path]:
    """Environment map files from manifest entries (files or folders, searched recursively), sorted;
    one file per asset (of Poly Haven's resolutions and formats the largest); a missing entry is an error."""
    for p in map(Path, paths):
        if not p.exists():
            raise ConfigError(p, "environment map path (assets.hdri) does not exist")
    return [Path(f) for f in list_panoramas(paths)]


def import_envmaps(paths: list[str], out: Path) -> tuple[list[dict], list[str]]:
    """Check and link every environment map into ``out``. Returns (items, failures).

    Each item: ``{"name", "file", "size", "sha256"}``; a broken map is a failure naming the file.
    """
    out = Path(out)
    items, failed, names, copied = [], [], {}, 0
    index = out / layout.ENVMAPS_INDEX
    known = {}  # sha256 -> (size, luminance, background), from the previous import (an 8k map decodes in seconds)
    if index.is_file():
        try:
            known = {i["sha256"]: (i["size"], i["luminance"], i["background_p95"])
                     for i in read_json_object(index, "env map index")["items"]}
        except (Parcel3DError, KeyError, TypeError):
            known = {}
    for src in envmap_files(paths):
        name = src.stem
        try:
            check_component(name, "environment map name", src)
            if name in names:
                raise ConfigError(src, f"two environment maps are named {name!r} (also {names[name]})")
            names[name] = src
            sha = cached_sha256(src)
            target = out / f"{name}{src.suffix.lower()}"
            if sha in known:
                (width, height), luminance, background = known[sha]
            else:  # decodes every pixel: a broken map stops here, naming itself
                (width, height), luminance, background = measure_envmap(src)
            if not (target.is_file() and cached_sha256(target) == sha):
                link_or_copy(src, target)
                copied += 1
            items.append({"name": name, "file": target.name, "size": [width, height], "sha256": sha,
                          "luminance": round(luminance, 6), "background_p95": round(background, 6)})
        except Parcel3DError as exc:
            failed.append(str(exc))
    key = content_key({"stage": IMPORT_STAGE, "items": items})
    if current_record(index, key) is None:
        write_record(index, {"key": key, "items": items}, [i["file"] for i in items])
    if items or failed:
        print(f"imports: {len(items)} environment maps ({copied} linked in, {len(items) - copied} unchanged, "
              f"{len(failed)} failed) in {out}")
    keep = {i["file"] for i in items} | {layout.ENVMAPS_INDEX}
    for f in out.glob("*") if out.is_dir() else []:
        if f.is_file() and f.name not in keep and not f.name.startswith("."):
            f.unlink()
    return items, failed


def _prune(out: Path, keep: set[str], marker: str) -> None:
    """Remove imported folders no longer in the catalog (they are copies; the sources stay)."""
    for folder in out.glob("*") if out.is_dir() else []:
        if folder.is_dir() and folder.name not in keep and (folder / marker).is_file():
            shutil.rmtree(folder, ignore_errors=True)
