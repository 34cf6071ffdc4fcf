"""Catalog records: one model in (folder or zip), one scored, classified entry out.

The per-model function is pure and self-contained so the farm can run it in worker
processes; grouping and splitting happen afterwards over all entries.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import asdict

from . import grouping
from .cuboid import PICKED, REMOVED, DISTRACTOR, CuboidParams, classify, score_cuboid
from .gso import load_model, sha256_file
from .mesh import checked_trimesh
from .objio import read_obj
from .variants import stable_int

CATALOG_VERSION = 1
CLASSES = (PICKED, REMOVED, DISTRACTOR)


def _r(x: float) -> float:
    return float(round(float(x), 6))


def catalog_model(source: os.PathLike | str, *, extract_root: os.PathLike | str, params: CuboidParams,
                  seed: int) -> dict:
    """Score one model. Returns its catalog entry (``group`` and ``split`` still unset).

    Raises a :class:`~parcel3d.core.errors.Parcel3DError` naming the file on bad input.
    """
    model = load_model(source, extract_root)
    obj = read_obj(model.mesh)
    mesh = checked_trimesh(obj.vertices, obj.faces, model.mesh)
    score = score_cuboid(mesh, params, seed=stable_int(f"{seed}:{model.name}"))
    files = {role: {"path": path, "sha256": sha256_file(path)} for role, path in model.files().items()}
    return {
        "name": model.name,
        "class": classify(score.chamfer, score.normal_consistency, params),
        "chamfer": _r(score.chamfer),
        "normal_consistency": _r(score.normal_consistency),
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
            "area_m2": _r(mesh.area),
            "extents_m": [_r(e) for e in score.obb.extents],
        },
        "warnings": list(model.warnings),
    }


def assign_groups_and_splits(entries: list[dict], seed: int, fractions: dict[str, float]) -> None:
    """Set ``group`` (picked only: brand/category) and ``split`` on every entry, in place.

    Picked models are split per group, every other model per name, each by a stable hash of
    (seed, key): adding or removing a model never moves another one.
    """
    for e in entries:
        if e["class"] == PICKED:
            e["group"] = grouping.group_key(e["brand"], e["category"], e["name"])
            e["split"] = grouping.split_for(seed, "group:" + e["group"], fractions)
        else:
            e["group"] = None
            e["split"] = grouping.split_for(seed, "model:" + e["name"], fractions)


def summarise(entries: list[dict], skipped: list[dict]) -> dict:
    classes = Counter(e["class"] for e in entries)
    groups = {e["group"] for e in entries if e["group"]}
    per_split = {}
    for split in grouping.SPLITS:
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


def build_catalog_document(entries: list[dict], skipped: list[dict], *, seed: int, params: CuboidParams,
                           fractions: dict[str, float], roots: list[str]) -> dict:
    """The ``catalog.json`` document; deterministic (sorted, no timestamps)."""
    entries = sorted(entries, key=lambda e: e["name"])
    skipped = sorted(skipped, key=lambda s: s["source"])
    return {
        "version": CATALOG_VERSION,
        "seed": int(seed),
        "params": {"cuboid": asdict(params), "splits": dict(fractions)},
        "roots": list(roots),
        "summary": summarise(entries, skipped),
        "models": entries,
        "skipped": skipped,
    }


def picked(catalog: dict) -> list[dict]:
    return [m for m in catalog["models"] if m["class"] == PICKED]


