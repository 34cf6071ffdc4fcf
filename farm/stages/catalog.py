"""``python -m farm catalog``: score, classify, group and split every model of some GSO roots."""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path

from parcel3d.core import catalog as cat
from parcel3d.core.cuboid import CuboidParams
from parcel3d.core.errors import Parcel3DError
from parcel3d.core.gso import discover
from parcel3d.core.objio import write_text_atomic

from ..progress import parallel_map
from ..report import error_line


def _score(source: Path, *, extract_root: str, params: CuboidParams, seed: int) -> dict:
    return cat.catalog_model(source, extract_root=extract_root, params=params, seed=seed)


def run_catalog(roots: list[str], out: Path, manifest: dict, workers: int, verbose: bool = False) -> dict:
    """Catalog ``roots`` into ``out`` (JSON). Returns the document; prints a summary table."""
    params = CuboidParams.from_dict(manifest["catalog"]["cuboid"])
    seed = int(manifest["seed"])
    fractions = manifest["catalog"]["splits"]
    sources: list[Path] = []
    skipped: list[dict] = []
    for root in roots:
        try:
            sources += discover(root)
        except Parcel3DError as exc:
            skipped.append({"source": str(root), "error": str(exc)})
    extract_root = out.parent / "extracted"
    fn = functools.partial(_score, extract_root=str(extract_root), params=params, seed=seed)
    entries: list[dict] = []
    for source, entry, err in parallel_map(fn, sources, workers=workers, desc="catalog"):
        if err is not None:
            skipped.append({"source": str(source), "error": error_line(source, err)})
        else:
            entries.append(entry)
    entries, dupes = _drop_duplicate_names(entries)
    skipped += dupes
    cat.assign_groups_and_splits(entries, seed, fractions)
    doc = cat.build_catalog_document(entries, skipped, seed=seed, params=params, fractions=fractions,
                                     roots=[str(Path(r).resolve()) for r in roots])
    write_text_atomic(out, json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
    print(cat.format_table(doc["summary"]))
    if verbose:
        print()
        print(cat.class_scores_table(doc["models"]))
    if doc["skipped"]:
        print(f"\nskipped {len(doc['skipped'])}:")
        for s in doc["skipped"]:
            print(f"  {s['error']}")
    warnings = [w for e in doc["models"] for w in e["warnings"]]
    if warnings:
        print(f"\nwarnings ({len(warnings)}):")
        for w in warnings[:20]:
            print(f"  {w}")
        if len(warnings) > 20:
            print(f"  ... and {len(warnings) - 20} more (see {out})")
    print(f"\ncatalog written to {out}")
    sys.stdout.flush()
    return doc


def _drop_duplicate_names(entries: list[dict]) -> tuple[list[dict], list[dict]]:
    """Keep the first model (by source path) of each name; report the others."""
    kept: dict[str, dict] = {}
    dupes = []
    for e in sorted(entries, key=lambda e: e["source"]):
        if e["name"] in kept:
            dupes.append({"source": e["source"],
                          "error": f"{e['source']}: duplicate model name {e['name']!r} (also at {kept[e['name']]['source']})"})
        else:
            kept[e["name"]] = e
    return list(kept.values()), dupes
