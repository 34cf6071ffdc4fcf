"""``make bench``: a persistent worker's time per scene outside Cycles, at the demo's size and the paper's.

Each size is planned from the demo recipe (its own folder, so its drops are simulated once) and
rendered by one ``farm worker`` process, as the farm runs it; the worker's own timings
(``logs/timings``) split each scene into build (reset, meshes, materials, painting the target's
texture), Cycles (sync and render), write (the passes) and annotate (everything after), and
``total`` is the worker's whole time on the scene. The first scene of each run is left out: it
pays for imports and caches once per worker.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.errors import Parcel3DError

from .common import _tiny_specs

#: (label, width, height, samples, scenes rendered); the paper's 128 samples at its 1080x720
SIZES = (("demo", 540, 360, 16, 9), ("paper", 1080, 720, 128, 3))
STAGES = ("build", "render", "write", "annotate")


def run(out: Path) -> list[dict]:
    from ...paths import REPO_ROOT

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "overhead"
    rows = []
    t_start = time.perf_counter()
    for label, width, height, samples, count in SIZES:
        plan = out / f"{label}_plan"
        specs = _tiny_specs(plan, 2, width, height, samples)
        lines = specs.read_text().splitlines()[:count + 1]  # + the warm-up scene
        chosen = out / f"{label}.jsonl"
        chosen.write_text("\n".join(lines) + "\n")
        scenes = out / f"{label}_scenes"
        shutil.rmtree(scenes, ignore_errors=True)
        shutil.rmtree(plan / layout.TIMINGS, ignore_errors=True)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "farm", "worker", "--specs", str(chosen), "--out", str(plan),
                               "--scenes", str(scenes)], cwd=REPO_ROOT, capture_output=True, text=True)
        if proc.returncode:
            raise Parcel3DError(chosen, f"bench overhead: the worker failed: {(proc.stdout + proc.stderr)[-2000:]}")
        wall = time.perf_counter() - t0
        ids = [json.loads(line)["scene_id"] for line in lines]
        timings = [json.loads((plan / layout.TIMINGS / f"{i}.json").read_text()) for i in ids[1:]]
        mean = {k: sum(t[k] for t in timings) / len(timings) for k in (*STAGES, "total")}
        rows.append({"label": label, "size": f"{width}x{height}", "samples": samples, "scenes": len(timings),
                     "mean": mean, "outside": 1 - mean["render"] / mean["total"], "process_wall": wall,
                     "scenes_with_warmup": len(lines)})
        print(f"  {label}: {len(lines)} scenes in {wall:.1f} s", flush=True)
    print()
    print(f"== bench: per-scene overhead of a persistent worker ({os.cpu_count() or 1} cores; demo recipe; "
          f"first scene of each run left out) ==")
    print(f"{'size':<16} {'samples':>7} {'scenes':>6} {'build s':>8} {'Cycles s':>9} {'write s':>8} {'annot. s':>9} "
          f"{'total s':>8} {'outside Cycles':>15}")
    for r in rows:
        m = r["mean"]
        print(f"{r['label'] + ' ' + r['size']:<16} {r['samples']:>7} {r['scenes']:>6} {m['build']:8.3f} {m['render']:9.3f} "
              f"{m['write']:8.3f} {m['annotate']:9.3f} {m['total']:8.3f} {100 * r['outside']:14.1f}%")
    print("goal: outside Cycles <= 10% at the demo's size (build is mostly painting the target's texture, "
          "pure numpy in the worker's main thread)")
    print(f"bench overhead took {(time.perf_counter() - t_start) / 60:.1f} min")
    return rows
