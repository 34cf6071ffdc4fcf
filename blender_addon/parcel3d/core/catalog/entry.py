"""Catalog records: one model in (folder or zip), one scored, classified entry out.

A model is identified by the content of its files: its key is the sha256 of (its files' hashes,
the cuboid parameters, the seed, the stage version), so a catalog is re-scored only for models
that are new or changed, and a model that moved to another root keeps its entry. Paths in
entries are stored by :class:`roots.Roots` (``gso:...`` or relative to the catalog's folder).
The per-model functions are pure and self-contained so the farm can run them in workers;
grouping and splitting happen afterwards over all entries.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import asdict

from . import grouping
from ..assets import splits
from ..geometry.cuboid import PICKED, REMOVED, DISTRACTOR, CuboidSettings, classify, score_cuboid
from .gso import load_model
from ..io.hashing import content_key, sha256_file, stable_int
from ..geometry.mesh import checked_trimesh
from ..names import SPLITS, check_component
from ..io.objio import read_obj
from ..io.rounding import MEASURE, rounded
from ..assets.roots import Roots

CATALOG_VERSION = 2
#: Bump when scoring or the entry's content changes: every model is then scored again.
CATALOG_STAGE = 3  # 3: box axes signed canonically (cuboid.canonical_signs)
CLASSES = (PICKED, REMOVED, DISTRACTOR)


def identify(source: os.PathLike | str, extract_root: os.PathLike | str) -> dict:
    """Find a model's files and hash them (no scoring): ``{"name", "files": {role: (path, sha256)}}``."""
    model = load_model(source, extract_root, check_texture=False)
    check_component(model.name, "model name", model.source)
    return {"name": model.name, "source": str(model.source),
            "files": {role: (path, sha256_file(path)) for role, path in model.files().items()}}


def model_key(ident: dict, params: CuboidSettings, seed: int) -> str:
    """What a model's scores depend on: its files' content, the sampling parameters, the seed.

    The class thresholds are not part of it: changing them re-classifies from the stored scores
    (:func:`reclassify`) instead of scoring every model again.
    """
    sampling = {"samples": params.samples, "longest_edge": params.longest_edge}
    return content_key({"stage": CATALOG_STAGE, "name": ident["name"], "params": sampling, "seed": int(seed),
                        "files": {role: sha for role, (_, sha) in sorted(ident["files"].items())}})


def reclassify(entry: dict, params: CuboidSettings) -> dict:
    """An entry's class under ``params``' thresholds, from its stored scores."""
    return {**entry, "class": classify(entry["chamfer"], entry["normal_consistency"], params)}


def catalog_model(source: os.PathLike | str, *, extract_root: os.PathLike | str, params: CuboidSettings,
                  seed: int) -> dict:
    """Score one model. Returns its entry with absolute paths (``group`` and ``split`` unset).

    Raises a :class:`~parcel3d.core.errors.Parcel3DError` naming the file on bad input.
    """
    model = load_model(source, extract_root)
    check_component(model.name, "model name", model.source)
    obj = read_obj(model.mesh)
    mesh = checked_trimesh(obj.vertices, obj.faces, model.mesh)
    score = score_cuboid(mesh, params, seed=stable_int(f"{seed}:{model.name}"))
    files = {role: {"path": path, "sha256": sha256_file(path)} for role, path in model.files().items()}
    return {
        "name": model.name,
        "class": classify(score.chamfer, score.normal_consistency, params),
        "chamfer": rounded(score.chamfer, MEASURE),
        "normal_consistency": rounded(score.normal_consistency, MEASURE),
        "brand": model.brand,
        "category": model.category,
        "description": model.description,
        "license": model.license,
        "copyright": model.copyright,
        "group": None,
        "split": None,
        "files": files,
        "source": str(model.source),
        "obb": score.obb.to_dict(),
        "mesh": {
            "vertices": int(len(obj.vertices)),
            "faces": int(len(obj.faces)),
            "has_uvs": obj.face_uvs is not None,
            "area_m2": rounded(mesh.area, MEASURE),
            "extents_m": rounded(score.obb.extents, MEASURE),
        },
        "warnings": list(model.warnings),
    }


def store_paths(entry: dict, roots: Roots) -> dict:
    """The entry as the catalog stores it: absolute paths replaced by root references."""
    return {**entry, "source": roots.ref(entry["source"]),
            "files": {role: {"path": roots.ref(f["path"]), "sha256": f["sha256"]} for role, f in entry["files"].items()}}


def resolved_files(entry: dict, roots: Roots) -> dict[str, str]:
    """role -> absolute path of a stored entry's files, each checked against its sha256."""
    return {role: str(roots.resolve(f["path"], f["sha256"], entry["name"])) for role, f in entry["files"].items()}


def assign_groups_and_splits(entries: list[dict], seed: int, fractions: dict[str, float]) -> None:
    """Set ``group`` (picked only: brand/category) and ``split`` on every entry, in place.

    Picked models are split per group (near-duplicates never straddle splits), the others per
    model; removed models (never used) get a split too, for the record.
    """
    for e in entries:
        e["group"] = grouping.group_key(e["brand"], e["category"], e["name"]) if e["class"] == PICKED else None
    by_group = splits.assign([e["group"] for e in entries if e["group"]], seed, "group", fractions)
    for cls in (DISTRACTOR, REMOVED):
        by_name = splits.assign([e["name"] for e in entries if e["class"] == cls], seed, cls, fractions)
        for e in entries:
            if e["class"] == cls:
                e["split"] = by_name[e["name"]]
    for e in entries:
        if e["group"]:
            e["split"] = by_group[e["group"]]


def summarise(entries: list[dict], skipped: list[dict]) -> dict:
    classes = Counter(e["class"] for e in entries)
    groups = {e["group"] for e in entries if e["group"]}
    per_split = {}
    for split in SPLITS:
        in_split = [e for e in entries if e["split"] == split]
        per_split[split] = {
            "picked": sum(e["class"] == PICKED for e in in_split),
            "groups": len({e["group"] for e in in_split if e["group"]}),
            "distractor": sum(e["class"] == DISTRACTOR for e in in_split),
        }
    return {
        "models": len(entries),
        "classes": {c: classes.get(c, 0) for c in CLASSES},
        "groups": len(groups),
        "splits": per_split,
        "skipped": len(skipped),
        "warnings": sum(len(e["warnings"]) for e in entries),
    }


def format_table(summary: dict) -> str:
    """The human summary the catalog command prints."""
    c = summary["classes"]
    lines = [
        f"models catalogued: {summary['models']}   skipped: {summary['skipped']}   warnings: {summary['warnings']}",
        "",
        "  class        models",
        f"  picked       {c[PICKED]:6d}   in {summary['groups']} groups",
        f"  removed      {c[REMOVED]:6d}   (near-boxes; never used as distractors)",
        f"  distractor   {c[DISTRACTOR]:6d}",
        "",
        "  split        groups   picked   distractors",
    ]
    for split, s in summary["splits"].items():
        lines.append(f"  {split:<12} {s['groups']:6d}   {s['picked']:6d}   {s['distractor']:11d}")
    return "\n".join(lines)


def class_scores_table(entries: list[dict]) -> str:
    """Per-model scores, sorted by class then chamfer, for ``--verbose`` output."""
    rows = sorted(entries, key=lambda e: (CLASSES.index(e["class"]), e["chamfer"]))
    width = max([len(e["name"]) for e in rows] + [5])
    out = [f"  {'model':<{width}}  class       chamfer   normal-cons.  group / split"]
    for e in rows:
        out.append(f"  {e['name']:<{width}}  {e['class']:<10} {e['chamfer']:8.4f}   {e['normal_consistency']:8.4f}"
                   f"      {e['group'] or '-'} / {e['split']}")
    return "\n".join(out)


def build_catalog_document(entries: list[dict], skipped: list[dict], *, seed: int, params: CuboidSettings,
                           fractions: dict[str, float]) -> dict:
    """The ``catalog.json`` document; deterministic (sorted, no timestamps, no machine paths)."""
    entries = sorted(entries, key=lambda e: e["name"])
    skipped = sorted(skipped, key=lambda s: (s["source"], s["error"]))
    return {
        "version": CATALOG_VERSION,
        "seed": int(seed),
        "params": {"cuboid": asdict(params), "splits": dict(fractions)},
        "summary": summarise(entries, skipped),
        "models": entries,
        "skipped": skipped,
    }


def picked(catalog: dict) -> list[dict]:
    return [m for m in catalog["models"] if m["class"] == PICKED]
