"""``make bench``: the render pool: workers vs threads, persistent workers, RSS over many scenes."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path


from .common import _tiny_specs


def bench_farm(out: Path) -> None:
    """(a) 2 workers vs 1 at equal total threads, (b) persistent vs one process per scene, (c) RSS growth."""
    import subprocess
    import sys

    from ...paths import REPO_ROOT
    from ...render.pool import run_local

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "farm"
    shutil.rmtree(out, ignore_errors=True)
    # (a) throughput at equal total threads
    specs_a = _tiny_specs(out / "a_plan", 2, 540, 360, 16)
    todo = [(f"{specs_a}:{i + 1}", l) for i, l in enumerate(specs_a.read_text().splitlines())]
    scenes_a = len(todo)
    release_a = out / "a_plan"
    one = run_local(todo, release_a, workers=1, scenes=out / "a1")
    two = run_local(todo, release_a, workers=2, scenes=out / "a2")
    ratio = one["elapsed_s"] / two["elapsed_s"]
    # (b) per-scene overhead: persistent worker vs a fresh process per scene (tiny renders)
    specs_b = _tiny_specs(out / "b_plan", 2, 64, 48, 1)
    lines = specs_b.read_text().splitlines()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "farm", "worker", "--specs", str(specs_b), "--out", str(out / "b_plan"),
                    "--scenes", str(out / "b1")], cwd=REPO_ROOT, capture_output=True, check=True)
    persistent = (time.perf_counter() - t0) / len(lines)
    t0 = time.perf_counter()
    for i, line in enumerate(lines):
        single = out / "b2_specs" / f"{i}.jsonl"
        single.parent.mkdir(parents=True, exist_ok=True)
        single.write_text(line + "\n")
        subprocess.run([sys.executable, "-m", "farm", "worker", "--specs", str(single), "--out", str(out / "b_plan"),
                        "--scenes", str(out / "b2")], cwd=REPO_ROOT, capture_output=True, check=True)
    naive = (time.perf_counter() - t0) / len(lines)
    # (c) memory over 200 consecutive scenes in one worker
    specs_c = _tiny_specs(out / "c_plan", 34, 64, 48, 1)
    todo = [(f"{specs_c}:{i + 1}", l) for i, l in enumerate(specs_c.read_text().splitlines())][:200]
    many = run_local(todo, out / "c_plan", workers=1, scenes=out / "c")
    rss = [r for r in many["rss_mib"] if r]
    base = rss[min(9, len(rss) - 1)]
    growth = 100 * (rss[-1] - base) / base
    print()
    print(f"== bench: farm ({os.cpu_count()} cores) ==")
    print(f"(a) 2 workers x {two['threads_per_worker']} threads vs 1 worker x {one['threads_per_worker']} threads, "
          f"{scenes_a} scenes at 540x360, 16 samples: "
          f"{one['elapsed_s']:.1f} s vs {two['elapsed_s']:.1f} s -> throughput ratio {ratio:.2f} (goal >= 1.8)")
    print(f"(b) per scene at 64x48, 1 sample: persistent worker {persistent:.2f} s, one process per scene "
          f"{naive:.2f} s -> {naive / persistent:.1f}x")
    print(f"(c) worker RSS over {len(rss)} consecutive scenes: {base:.0f} MiB after 10, {rss[-1]:.0f} MiB at the end "
          f"-> growth {growth:+.1f}% (goal <= 5%)")
