"""A persistent render worker: one Blender session renders many scene specs.

Runs under the ``bpy`` wheel (``python -m farm worker``) and inside a real Blender
(``blender -b --factory-startup --python-exit-code 1 --python farm/blender_worker.py -- ...``).
Finished scenes (``_complete.json`` present, same spec hash) are skipped; a failing spec is
reported on one line and the others go on.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from parcel3d.core.errors import Parcel3DError
from parcel3d.core.scene_outputs import scene_dir_rel
from parcel3d.core.spec import parse_spec_line

from .progress import bar
from .report import error_line


def read_specs(path: Path, shard: int = 0, num_shards: int = 1) -> list[tuple[int, str]]:
    """(line number, text) of this shard's spec lines: scene line i goes to shard i % num_shards."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    return [(i + 1, line) for i, line in enumerate(lines) if line.strip() and i % num_shards == shard]


def is_complete(release: Path, spec: dict) -> bool:
    folder = release / scene_dir_rel(spec)
    marker = folder / "_complete.json"
    if not marker.is_file():
        return False
    try:
        record = json.loads((folder / "annotations.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return record.get("spec", {}).get("hash") == spec.get("hash")


def run_worker(specs_path: Path, release: Path, shard: int = 0, num_shards: int = 1) -> dict:
    """Render this shard's specs; returns a summary {rendered, skipped, failed: [...], timings}."""
    from parcel3d.bl.render import render_spec

    release = Path(release)
    todo = read_specs(specs_path, shard, num_shards)
    summary = {"rendered": 0, "skipped": 0, "failed": [], "timings": []}
    start = time.perf_counter()
    with bar(len(todo), f"render shard {shard}/{num_shards}", unit="scene") as progress:
        for lineno, line in todo:
            where = f"{specs_path}:{lineno}"
            try:
                spec = parse_spec_line(line, where)
                if is_complete(release, spec):
                    summary["skipped"] += 1
                else:
                    _, timings = render_spec(spec, release)
                    summary["rendered"] += 1
                    summary["timings"].append(timings)
            except Parcel3DError as exc:
                summary["failed"].append(str(exc) if str(exc).startswith(where) else f"{where}: {exc}")
            except Exception as exc:  # one bad scene never stops the shard
                summary["failed"].append(f"{where}: {error_line(where, exc)}")
            progress.update(1)
            done = summary["rendered"]
            if done:
                progress.set_postfix_str(f"{60 * done / (time.perf_counter() - start):.1f} img/min")
    print(f"render: {summary['rendered']} rendered, {summary['skipped']} already done, "
          f"{len(summary['failed'])} failed")
    for f in summary["failed"]:
        print(f"  {f}")
    return summary


def main(argv: list[str]) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="farm worker", description="Render scene specs in this Blender session.")
    p.add_argument("--specs", type=Path, help="JSONL of scene specs (default: OUT/specs/scenes.jsonl)")
    p.add_argument("--out", type=Path, required=True, help="release folder")
    p.add_argument("--shard", type=int, default=0)
    p.add_argument("--num-shards", type=int, default=1)
    args = p.parse_args(argv)
    specs = args.specs or args.out / "specs" / "scenes.jsonl"
    if not specs.is_file():
        print(f"error: {specs}: no such spec file (run 'python -m farm plan' first)", file=sys.stderr)
        return 2
    summary = run_worker(specs, args.out, args.shard, args.num_shards)
    return 1 if summary["failed"] else 0
