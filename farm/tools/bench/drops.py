"""``farm bench drops``: every shipped damage preset on the sample pack's boxes and variants.

Per preset and size class (the variant's longest edge), how many drops pass the volume window
and the gates on the first try and within the recipe's tries. The sample pack's variants span
5 cm to 72 cm edges; a preset that only works on mid-sized boxes shows here.
"""

from __future__ import annotations

import functools
import os
import shutil
import time
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.config.manifest import load_recipe
from parcel3d.core.config.presets import load_preset, shipped
from parcel3d.core.damage.drop import check_preset, damage_item
from parcel3d.core.damage.steps import passed_first_try
from parcel3d.core.io.jsonfile import read_json_object

from ...paths import DEMO_RECIPE

#: Size classes by the longest edge in metres: (name, upper bound).
SIZE_CLASSES = (("small <0.2 m", 0.2), ("medium 0.2-0.45 m", 0.45), ("large >=0.45 m", float("inf")))


def size_class(extents) -> str:
    longest = float(np.max(extents))
    return next(name for name, top in SIZE_CLASSES if longest < top)


def drop_items(catalog: dict, variants_dir: Path, per_model: int) -> list[dict]:
    """Per picked model its smallest, largest and flattest variants, then others in index order, up to
    ``per_model`` (0: every variant); ``k`` numbers the items."""
    from parcel3d.core.catalog.entry import picked

    items = []
    for m in sorted(picked(catalog), key=lambda m: m["name"]):
        record = read_json_object(Path(variants_dir) / m["name"] / layout.VARIANTS_RECORD, "variants record")
        vs = record["variants"]
        longest = [max(v["extents_m"]) for v in vs]
        flat = [min(v["extents_m"]) / max(v["extents_m"]) for v in vs]
        order = [vs[int(np.argmin(longest))], vs[int(np.argmax(longest))], vs[int(np.argmin(flat))]] + vs
        chosen = []
        for v in order:
            if v["index"] not in [c["index"] for c in chosen]:
                chosen.append(v)
        for v in chosen[:per_model or len(chosen)]:
            items.append(damage_item(m["name"], len(items), m["obb"], record, Path(variants_dir) / m["name"],
                                     v["index"]))
    return items


def bench_drops(out: Path, per_model: int = 3, presets: list[str] | None = None, workers: int = 2,
                fresh: bool = True, sheet: Path | None = None) -> dict:
    """Run every preset on ``per_model`` variants of every sample-pack model; print the rates (from
    each result's recorded tries, so ``fresh=False`` reuses finished results). ``sheet``: also write
    a picture of every preset's results on four boxes there (:mod:`.drops_sheet`)."""
    from ...progress import parallel_map
    from ...stages.catalog import run_catalog
    from ...stages.damage import damage_one
    from ...stages.variants import run_variants

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "drops"
    recipe = load_recipe(DEMO_RECIPE, [])
    catalog_path, variants = out / layout.CATALOG, out / "scaled"
    if not catalog_path.is_file():
        run_catalog(recipe.assets.gso, catalog_path, recipe, workers)
    run_variants(catalog_path, variants, recipe, workers)
    catalog = read_json_object(catalog_path, "catalog")
    items = drop_items(catalog, variants, per_model)
    table = {}
    for name in presets or shipped("damage"):
        preset = check_preset(load_preset("damage", name), name)
        results = out / "damaged" / name
        if fresh:
            shutil.rmtree(results, ignore_errors=True)
        fn = functools.partial(damage_one, out=str(results), preset=preset, settings=recipe.damage,
                               seed=int(recipe.seed), preview=False)
        t0 = time.perf_counter()
        rows = {}
        for item, record, err in parallel_map(fn, items, workers=workers, desc=f"drops {name}"):
            row = rows.setdefault(size_class(item["variant"]["extents_m"]), {"n": 0, "first": 0, "within": 0,
                                                                            "tries": [], "failed": []})
            row["n"] += 1
            if err is None:
                row["within"] += 1
                row["first"] += passed_first_try(record)
                row["tries"].append(len(record["attempts"]))
            else:
                row["failed"].append(f"{item['model']} variant {item['variant']['index']} "
                                     f"{[round(x, 3) for x in item['variant']['extents_m']]}")
        table[name] = {"rows": rows, "wall_s": time.perf_counter() - t0}
    _print(table, len(items), recipe.damage.max_retries + 1, recipe.damage.sim_size_m)
    if sheet is not None:
        from .drops_sheet import write_sheet

        print(f"sheet: {write_sheet(out / 'damaged', items, list(presets or shipped('damage')), sheet, workers=workers)}")
    if presets is None:
        table["diversity"] = _diversity(out / "damaged", items, int(recipe.seed), workers)
    return table


def _signature(folder: str) -> list[float]:
    from parcel3d.core.analysis.patterns import signature

    from ...analysis.release_io import load_damaged_model

    model = load_damaged_model(Path(folder))
    return signature(model.vertices, model.faces, model.extents).tolist()


def _diversity(results: Path, items: list[dict], seed: int, workers: int) -> dict:
    """The spread of drops alone (``paper``) against the shipped mix (``recipes/damage_mix.json``) on
    the same items: each item's preset drawn by the mix's weights, its result taken from that preset's
    run above."""
    from parcel3d.core.analysis.patterns import pattern_spread, spread
    from parcel3d.core.damage.mechanisms import pick_preset
    from parcel3d.core.damage.steps import item_folder

    from ...paths import RECIPES_DIR
    from ...progress import parallel_map

    weights = dict(load_recipe(RECIPES_DIR / "damage_mix.json", []).damage.mechanisms)
    sets = {"drops only (paper)": ["paper"] * len(items),
            "mix (recipes/damage_mix.json)": [pick_preset(weights, "paper", seed, i["model"], i["k"]) for i in items]}
    folders = {}
    for names in sets.values():
        for item, name in zip(items, names):
            folder = item_folder(results / name, item)
            if (folder / layout.DAMAGE_RECORD).is_file():
                folders[(name, item["k"])] = str(folder)
    quantified = {}
    for key, rec, err in parallel_map(_signature, sorted(set(folders.values())), workers=workers, desc="diversity"):
        if err is None:
            quantified[key] = rec
    out = {}
    print()
    print(f"== bench: damage diversity (the same {len(items)} sample-pack variants; spread = mean pairwise distance "
          "of deformation signatures, pattern spread = the same of unit-size signatures, as farm damage-report) ==")
    for label, names in sets.items():
        records = [quantified[folders[(n, i["k"])]] for i, n in zip(items, names)
                   if (n, i["k"]) in folders and folders[(n, i["k"])] in quantified]
        out[label] = {"parcels": len(records), "spread": spread(records), "pattern_spread": pattern_spread(records)[0],
                      "presets": {n: names.count(n) for n in sorted(set(names))}}
        print(f"{label:<32} {len(records):>3} parcels  spread {out[label]['spread']:.3f}  pattern spread "
              f"{out[label]['pattern_spread']:.3f}  "
              f"({', '.join(f'{n} {c}' for n, c in out[label]['presets'].items())})")
    return out


def _print(table: dict, count: int, tries: int, size_m: float) -> None:
    print()
    print(f"== bench: drops ({os.cpu_count()} cores; {count} sample-pack variants per preset, up to {tries} tries; "
          f"simulated at a {size_m:g} m longest edge) ==")
    print(f"{'preset':<14} {'size class':<18} {'drops':>5} {'first try':>10} {'within tries':>13} {'mean tries':>10}")
    for name, t in table.items():
        for cls, _ in SIZE_CLASSES:
            r = t["rows"].get(cls)
            if not r:
                continue
            mean = f"{np.mean(r['tries']):.2f}" if r["tries"] else "-"
            print(f"{name:<14} {cls:<18} {r['n']:>5} {100 * r['first'] / r['n']:>9.0f}% {100 * r['within'] / r['n']:>12.0f}%"
                  f" {mean:>10}")
        n = sum(r["n"] for r in t["rows"].values())
        first = sum(r["first"] for r in t["rows"].values())
        within = sum(r["within"] for r in t["rows"].values())
        print(f"{name:<14} {'all':<18} {n:>5} {100 * first / n:>9.0f}% {100 * within / n:>12.0f}%"
              f"   ({t['wall_s']:.0f} s)")
        for r in t["rows"].values():
            for f in r["failed"]:
                print(f"  failed: {f}")
    print("goal: 100% within tries, >= 90% first try, for every preset and size class")
