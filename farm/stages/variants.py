"""``python -m farm variants``: ten anisotropically scaled copies of every picked model."""

from __future__ import annotations

import functools
from pathlib import Path

from parcel3d.core.catalog import picked
from parcel3d.core.errors import ConfigError
from parcel3d.core.jsonfile import read_json_object
from parcel3d.core.variants import VariantParams, build_model_variants

from ..progress import parallel_map
from ..report import error_line


def _one(entry: dict, *, out: str, seed: int, params: VariantParams):
    return build_model_variants(entry, out, seed, params)


def load_catalog(path: Path) -> dict:
    doc = read_json_object(path, "catalog")
    if not isinstance(doc.get("models"), list):
        raise ConfigError(path, "not a catalog (no 'models' list)")
    return doc


def run_variants(catalog_path: Path, out: Path, manifest: dict, workers: int) -> tuple[int, int, list[str]]:
    """Build variants for every picked model. Returns (built, skipped_as_done, errors)."""
    doc = load_catalog(catalog_path)
    params = VariantParams.from_dict(manifest["variants"])
    fn = functools.partial(_one, out=str(out), seed=int(manifest["seed"]), params=params)
    built = done = 0
    errors = []
    for entry, result, err in parallel_map(fn, picked(doc), workers=workers, desc="variants"):
        if err is not None:
            errors.append(error_line(entry["name"], err))
        elif result[1]:
            done += 1
        else:
            built += 1
    print(f"variants: {built} models built, {done} already done, {len(errors)} failed "
          f"({params.per_model} per model, factors ~ triangular({params.scale_low:g}, {params.scale_mode:g}, "
          f"{params.scale_high:g})) in {out}")
    for e in errors:
        print(f"  {e}")
    return built, done, errors
