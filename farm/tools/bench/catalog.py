"""``make bench``: the catalog stage over a synthetic GSO root of many models."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path


from parcel3d.core import layout
from parcel3d.core.config.manifest import load_recipe

from ..samplepack import build_sample_pack


from .common import _synthetic_gso, _peak_rss_mib


def bench_catalog(models: int, out: Path, workers: int) -> None:
    from ...stages.catalog import run_catalog

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    pack = build_sample_pack(out / "sample_pack", quiet=True)
    root = _synthetic_gso(pack, out / "gso_synthetic", models)
    recipe = load_recipe(None)
    catalog = out / layout.CATALOG
    extracted = out / "extracted"
    shutil.rmtree(extracted, ignore_errors=True)
    t0 = time.perf_counter()
    doc = run_catalog([str(root)], catalog, recipe, workers)
    wall = time.perf_counter() - t0
    faces = sum(m["mesh"]["faces"] for m in doc["models"]) / max(1, len(doc["models"]))
    rss_self, rss_child = _peak_rss_mib()
    print()
    print("== bench: catalog ==")
    print(f"models             {len(doc['models'])} (+{len(doc['skipped'])} skipped), mean {faces:.0f} faces, "
          f"{recipe.catalog.cuboid.samples} samples per surface")
    print(f"workers            {workers} on {os.cpu_count()} cores")
    print(f"wall time          {wall:.1f} s  ({len(doc['models']) / wall:.1f} models/s)   goal: <= 60 s for 1,030 models")
    print(f"per model          {1000 * wall * workers / max(1, len(doc['models'])):.1f} ms of worker time")
    print(f"peak RSS           {rss_self:.0f} MiB main process, {rss_child:.0f} MiB largest worker")
