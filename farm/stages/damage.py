"""``python -m farm damage``: damaged versions of scaled variants by simulated drops."""

from __future__ import annotations

import functools
import time
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.catalog.entry import picked
from parcel3d.core.config.recipe import DamageSettings, Recipe
from parcel3d.core.damage.drop import check_preset, damage_item
from parcel3d.core.damage.steps import passed_first_try
from parcel3d.core.errors import ConfigError
from parcel3d.core.io.hashing import stable_int
from parcel3d.core.io.jsonfile import read_json_object
from parcel3d.core.config.presets import load_preset
from parcel3d.core.release.preview import contact_sheet

from ..progress import parallel_map
from ..report import error_line, log_failure


def plan_items(catalog: dict, variants_dir: Path, count: int, seed: int) -> list[dict]:
    """``count`` (model, variant) pairs: models round-robin, the variant by a stable hash.

    Every picked model must have its finished variants (``variants.json``): a missing one is a
    one-line error, never a silently shorter list.
    """
    models = sorted(picked(catalog), key=lambda m: m["name"])
    if count and not models:
        raise ConfigError(None, "the catalog has no picked models to damage")
    items = []
    records = {}
    for k in range(count):
        m = models[k % len(models)]
        if m["name"] not in records:
            record_path = Path(variants_dir) / m["name"] / layout.VARIANTS_RECORD
            if not record_path.is_file():
                raise ConfigError(record_path, "missing: run 'python -m farm variants' first (or plan)")
            records[m["name"]] = read_json_object(record_path, "variants record")
        record = records[m["name"]]
        index = record["variants"][stable_int(f"{seed}:{m['name']}:{k}") % len(record["variants"])]["index"]
        items.append(damage_item(m["name"], k, m["obb"], record, Path(variants_dir) / m["name"], index))
    return items


def damage_one(item: dict, *, out: str, preset: dict, settings: DamageSettings, seed: int,
               preview: bool) -> dict:
    """The shared damage pipeline (core/damage/steps.py with Blender's drop) for one item, timed; resumable."""
    from parcel3d.bl.damage import make_damaged
    from parcel3d.core.damage.steps import item_folder, write_timing

    t0 = time.perf_counter()
    record = make_damaged(item, out=out, preset=preset, settings=settings, seed=seed, preview=preview)
    if record.get("skipped"):
        return record
    seconds = time.perf_counter() - t0
    write_timing(item_folder(out, item), seconds)
    return {**record, "timing_s": round(seconds, 3)}


def _damage_item(pair: tuple, **kw) -> dict:
    item, preset = pair
    return damage_one(item, preset=preset, **kw)


def run_damage(catalog_path: Path, variants_dir: Path, out: Path, preset_name: str, count: int, seed: int,
               recipe: Recipe, workers: int, preview: bool = False, allow_file: bool = False,
               logs: Path | None = None, mechanisms: dict[str, float] | None = None) -> dict:
    """Make ``count`` damaged models. Returns ``{"built", "skipped", "failed", "records", ...}``;
    ``records`` lists the finished items' records in item order.

    ``mechanisms`` ({preset: weight}, the recipe's ``damage.mechanisms``) draws each item's preset;
    without it every item uses ``preset_name``."""
    from parcel3d.core.damage.mechanisms import pick_preset

    from .catalog import load_catalog

    catalog = load_catalog(catalog_path)
    mechanisms = dict(mechanisms or {})
    presets = {name: check_preset(load_preset("damage", name, allow_file=allow_file and not mechanisms), name)
               for name in (sorted(mechanisms) if mechanisms else [preset_name])}
    d = recipe.damage
    items = plan_items(catalog, variants_dir, count, seed)
    pairs = [(item, presets[pick_preset(mechanisms, preset_name, seed, item["model"], item["k"])]) for item in items]
    fn = functools.partial(_damage_item, out=str(out), settings=d, seed=int(seed), preview=preview)
    done, failed, first_try, times = [], [], 0, []
    for (item, _), record, err in parallel_map(fn, pairs, workers=workers, desc="damage"):
        if err is not None:
            log = log_failure(logs or out, "damage", f"{item['model']}/{item['k']:04d}", err)
            failed.append(f"{error_line(item['model'], err)} (log: {log})")
            continue
        done.append(record)
        if not record.get("skipped"):
            times.append(record["timing_s"])
            first_try += passed_first_try(record)
    summary = {"built": len(times), "skipped": len(done) - len(times), "failed": failed,
               "first_try": first_try, "seconds": times, "total": len(items),
               "records": sorted(done, key=lambda r: r["k"])}
    used = ", ".join(f"{n} x{sum(p is presets[n] for _, p in pairs)}" for n in presets)
    print(f"damage: {summary['built']} built, {summary['skipped']} already done, {len(failed)} failed "
          f"(preset {used}; volume window [{d.volume_min}, {d.volume_max}] for drops and crushes) in {out}")
    for f in failed:
        print(f"  {f}")
    if preview:
        from PIL import Image

        shots = sorted(Path(out).glob("*/*/preview.png"))
        if shots:
            ratios = [read_json_object(p.parent / layout.DAMAGE_RECORD, "damage record")["volume_ratio"] for p in shots]
            labels = [f"{p.parent.parent.name[:22]} {r:.2f}" for p, r in zip(shots, ratios)]
            sheet = contact_sheet([Image.open(p) for p in shots], columns=4, cell_width=256, labels=labels)
            sheet.save(Path(out) / "preview.png")
            print(f"preview: {Path(out) / 'preview.png'}")
    return summary
