"""``make bench``: the damage stage: seconds per damaged model and first-try success."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.config.manifest import load_recipe

from ...paths import DEMO_RECIPE


def bench_damage(out: Path, count: int = 24) -> None:
    """Seconds per damaged model at the default resolution and the first-try success rate."""
    from ...stages.damage import run_damage
    from ...stages.plan import run_plan

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "damage"
    recipe = load_recipe(DEMO_RECIPE, ["scenes.per_group=1", "scenes.damaged_fraction=0"])
    plan = out / "plan"
    if not (plan / layout.CATALOG).is_file():
        run_plan(recipe, plan, 2)
    results = out / "damaged"
    shutil.rmtree(results, ignore_errors=True)
    t0 = time.perf_counter()
    summary = run_damage(plan / layout.CATALOG, plan / layout.SCALED, results, "paper", count,
                         int(recipe.seed), recipe, workers=2)
    wall = time.perf_counter() - t0
    built = summary["built"]
    print()
    print(f"== bench: damage ({os.cpu_count()} cores, preset paper, default resolution) ==")
    print(f"drops          {count} models, {built} built, {len(summary['failed'])} failed")
    if built:
        secs = np.asarray(summary["seconds"])
        print(f"per model      {secs.mean():.2f} s mean, {secs.max():.2f} s max (all tries, one process)  goal: <= 10 s")
        print(f"throughput     {wall / built:.2f} s wall per model with 2 workers")
    print(f"first try      {summary['first_try']} of {count} = {100 * summary['first_try'] / count:.0f}%  goal: >= 80%")
