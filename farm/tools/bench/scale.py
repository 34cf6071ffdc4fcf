"""``make bench``: plan, merge, validate and release at release scale (1,300 and 13,000 scenes), and how
each grows.

- **plan**: ``farm plan`` of the demo recipe at the demo's render size with ``scenes.per_group`` set
  for N scenes, in one release folder (its asset stages are content-keyed, so after a warm-up run only
  the scene specs are planned again): the run's wall time, its ``specs`` stage and its peak RSS.
- **merge, validate, release** over N finished scenes **fabricated** cheaply: a few tiny scenes (160x120,
  1 sample) are rendered once, then copied under new ids (files hard-linked; each copy's spec, annotations
  and marker rewritten for its index, so every check runs on it as on a rendered scene). Each command
  runs as the CLI does, timed as a whole.

Figures only, no pass/fail; the growth column is the 13,000 figure over the 1,300 one (10 = linear).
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
from parcel3d.core.io.atomic import write_json_atomic, write_text_atomic
from parcel3d.core.io.hashing import sha256_file
from parcel3d.core.names import scene_id
from parcel3d.core.scenes.spec import spec_line, with_hash

from ...paths import DEMO_RECIPE, REPO_ROOT
from ...stage_times import recorded

SIZES = (1300, 13000)
SOURCE_SCENES = 4


def _farm(args: list, log: Path) -> tuple[float, float]:
    """Run ``python -m farm ARGS``; (wall s, peak RSS MiB of that process). A failure stops the bench."""
    start = time.perf_counter()
    with open(log, "ab") as out:
        proc = subprocess.Popen([sys.executable, "-m", "farm", *map(str, args)], cwd=REPO_ROOT, stdout=out,
                                stderr=subprocess.STDOUT, env={**os.environ, "PARCEL3D_NO_PROGRESS": "1"})
        _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status):
        raise SystemExit(f"error: farm {' '.join(map(str, args[:1]))} failed (see {log})")
    return wall, usage.ru_maxrss / 1024


def _groups(release: Path) -> int:
    catalog = json.loads((release / layout.CATALOG).read_text())
    return len({m["group"] for m in catalog["models"] if m.get("class") == "picked" and m.get("group")})


def bench_plan(root: Path, sizes=SIZES) -> list[dict]:
    out = root / "plan"
    log = root / "plan.log"
    _farm(["plan", "--manifest", DEMO_RECIPE, "--set", "scenes.per_group=1", "--out", out], log)  # assets once
    groups = _groups(out)
    rows = []
    for n in sizes:
        per_group = -(-n // groups)
        wall, rss = _farm(["plan", "--manifest", DEMO_RECIPE, "--set", f"scenes.per_group={per_group}", "--out", out],
                          log)
        count = sum(1 for _ in open(out / layout.SCENES_JSONL, encoding="utf-8"))
        rows.append({"scenes": count, "wall_s": wall, "specs_s": recorded(out, "plan").get("scene specs"), "rss_mib": rss})
        print(f"  plan {count:>6} scenes: {wall:7.1f} s (specs {rows[-1]['specs_s'] or float('nan'):.1f} s), "
              f"peak RSS {rss:.0f} MiB", flush=True)
    return rows


def _source_release(root: Path) -> tuple[Path, list[dict]]:
    """A tiny planned release with :data:`SOURCE_SCENES` rendered scenes (made once)."""
    base = root / "source"
    log = root / "source.log"
    specs_path = base / layout.SCENES_JSONL
    if not (base / ".rendered").is_file():
        _farm(["plan", "--manifest", DEMO_RECIPE, "--set", "scenes.per_group=1", "--set", "render.width=160",
               "--set", "render.height=120", "--set", "render.samples=1", "--out", base], log)
        lines = specs_path.read_text(encoding="utf-8").splitlines()[:SOURCE_SCENES]
        few = root / "source_specs.jsonl"
        few.write_text("\n".join(lines) + "\n", encoding="utf-8")
        _farm(["render", "--out", base, "--specs", few], log)
        (base / ".rendered").touch()
    specs = [json.loads(l) for l in specs_path.read_text(encoding="utf-8").splitlines()[:SOURCE_SCENES]]
    return base, specs


def fabricate(base: Path, sources: list[dict], n: int, out: Path) -> None:
    """``out``: ``base``'s assets and ``n`` finished scenes, copies of ``sources`` under new indices."""
    shutil.rmtree(out, ignore_errors=True)
    top = {layout.SCENES, "specs", layout.LOGS, ".rendered"}
    shutil.copytree(base, out, copy_function=os.link, ignore=lambda d, names: top & set(names) if d == str(base) else ())
    (out / "specs").mkdir(parents=True, exist_ok=True)
    for path in (base / "specs").iterdir():  # the recipe and presets the plan recorded; not its scene lines
        if path.is_file() and path.suffix != ".jsonl":
            os.link(path, out / "specs" / path.name)
    lines = []
    for i in range(n):
        src = sources[i % len(sources)]
        spec = with_hash({**src, "index": i, "scene_id": scene_id(src["split"], i)})
        lines.append(spec_line(spec))
        src_dir, dst_dir = base / layout.scene_dir_rel(src), out / layout.scene_dir_rel(spec)
        old_rel, new_rel = layout.scene_dir_rel(src), layout.scene_dir_rel(spec)
        marker = json.loads((src_dir / layout.COMPLETE).read_text())
        for rel in marker["sha256"]:
            if rel != layout.ANNOTATIONS:
                (dst_dir / rel).parent.mkdir(parents=True, exist_ok=True)
                os.link(src_dir / rel, dst_dir / rel)
        doc = json.loads((src_dir / layout.ANNOTATIONS).read_text())
        text = json.dumps(doc).replace(old_rel, new_rel).replace(src["scene_id"], spec["scene_id"]) \
            .replace(src["hash"], spec["hash"])
        doc = json.loads(text)
        doc["spec"] = spec
        doc["image"]["id"] = i + 1
        for k, ann in enumerate(doc["annotations"]):
            ann["image_id"] = i + 1
            ann["id"] = (i + 1) if len(doc["annotations"]) == 1 else (i + 1) * 100 + k
        write_json_atomic(dst_dir / layout.ANNOTATIONS, doc)
        marker["sha256"][layout.ANNOTATIONS] = sha256_file(dst_dir / layout.ANNOTATIONS)
        marker["spec_hash"] = spec["hash"]
        write_json_atomic(dst_dir / layout.COMPLETE, marker)
    write_text_atomic(out / layout.SCENES_JSONL, "".join(lines))


def bench_release(root: Path, sizes=SIZES) -> list[dict]:
    base, sources = _source_release(root)
    rows = []
    for n in sizes:
        out = root / f"fabricated-{n}"
        t0 = time.perf_counter()
        fabricate(base, sources, n, out)
        made = time.perf_counter() - t0
        log = root / f"fabricated-{n}.log"
        log.unlink(missing_ok=True)
        row = {"scenes": n, "fabricate_s": made}
        for command in ("merge", "validate", "release"):
            row[f"{command}_s"], row[f"{command}_rss_mib"] = _farm([command, "--out", out], log)
        rows.append(row)
        print(f"  {n:>6} fabricated scenes ({made:.0f} s to make): merge {row['merge_s']:.1f} s, validate "
              f"{row['validate_s']:.1f} s, release {row['release_s']:.1f} s (peak RSS {row['release_rss_mib']:.0f} MiB)",
              flush=True)
        shutil.rmtree(out, ignore_errors=True)  # hard links: cheap to make, but 13,000 folders of inodes
    return rows


def run(out: Path, sizes=SIZES, plan_only: bool = False) -> dict:
    root = Path(out) / "scale"
    root.mkdir(parents=True, exist_ok=True)
    what = "plan" if plan_only else "plan, merge, validate and release"
    print(f"bench scale: {what} at {' and '.join(f'{n:,}' for n in sizes)} scenes ({os.cpu_count()} cores)", flush=True)
    plan_rows = bench_plan(root, sizes)
    release_rows = [] if plan_only else bench_release(root, sizes)
    table = [("plan (wall)", [r["wall_s"] for r in plan_rows]), ("plan: specs stage", [r["specs_s"] for r in plan_rows]),
             ("plan: peak RSS MiB", [r["rss_mib"] for r in plan_rows])]
    if release_rows:
        table += [("merge", [r["merge_s"] for r in release_rows]), ("validate", [r["validate_s"] for r in release_rows]),
                  ("release (merge, validate, checksums, preview, stats, datasheet, browse)",
                   [r["release_s"] for r in release_rows]),
                  ("release: peak RSS MiB", [r["release_rss_mib"] for r in release_rows])]
    print(f"\n| stage | {' | '.join(f'{n:,} scenes' for n in sizes)} | growth |")
    print("| --- |" + " --- |" * (len(sizes) + 1))
    for name, values in table:
        cells = " | ".join("-" if v is None else f"{v:.1f}" for v in values)
        growth = f"{values[-1] / values[0]:.1f}x" if len(values) > 1 and values[0] and values[-1] else "-"
        print(f"| {name} | {cells} | {growth} |")
    result = {"sizes": list(sizes), "plan": plan_rows, "release": release_rows}
    write_json_atomic(root / "scale.json", result)
    return result
