"""``python -m farm variants``: ten anisotropically scaled copies of every picked model."""

from __future__ import annotations

import functools
from pathlib import Path

from parcel3d.core.catalog.entry import picked, resolved_files
from parcel3d.core.assets.roots import Roots
from parcel3d.core.catalog.variants import build_model_variants
from parcel3d.core.config.recipe import Recipe, VariantSettings

from ..progress import parallel_map
from ..report import error_line, log_failure
from .catalog import load_catalog


def _one(entry: dict, *, out: str, seed: int, params: VariantSettings, roots: Roots):
    return build_model_variants(entry, resolved_files(entry, roots), out, seed, params)


def run_variants(catalog_path: Path, out: Path, recipe: Recipe, workers: int, logs: Path | None = None) -> dict:
    """Build variants for every picked model of the catalog; the GSO roots are the manifest's.

    Returns ``{"built", "reused", "failed": [one line each], "records": {model: record}}``.
    """
    catalog_path = Path(catalog_path)
    doc = load_catalog(catalog_path)
    models = picked(doc)
    params = recipe.variants
    roots = Roots(recipe.assets.gso, catalog_path.parent)
    fn = functools.partial(_one, out=str(out), seed=recipe.seed, params=params, roots=roots)
    built = reused = 0
    failed, records = [], {}
    for entry, result, err in parallel_map(fn, models, workers=workers, desc="variants"):
        if err is not None:
            line = error_line(entry["name"], err)
            log = log_failure(logs or catalog_path.parent, "variants", entry["name"], err)
            failed.append(f"{line} (log: {log})")
            continue
        record, was_skipped = result
        records[entry["name"]] = record
        reused += was_skipped
        built += not was_skipped
    print(f"variants: {built} models built, {reused} unchanged, {len(failed)} failed "
          f"({params.per_model} per model, factors ~ triangular({params.scale_low:g}, {params.scale_mode:g}, "
          f"{params.scale_high:g})) in {out}")
    for e in failed:
        print(f"  {e}")
    return {"built": built, "reused": reused, "failed": failed, "records": records, "total": len(models)}
