"""A persistent render worker: one Blender session renders many scene specs.

Runs under the ``bpy`` wheel (``python -m farm worker``) and inside a real Blender
(``blender -b --factory-startup --python-exit-code 1 --python farm/render/blender_worker.py -- ...``).
Finished scenes (``_complete.json`` present, same spec hash) are skipped; a failing spec is
reported on one line and the others go on. ``--serve`` turns it into a pool member that takes
spec lines on stdin and answers on a pipe (see :mod:`farm.pool`).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from parcel3d.core.errors import Parcel3DError
from parcel3d.core.scene_outputs import scene_dir_rel
from parcel3d.core.spec import parse_spec_line

from ..progress import bar, install_stop_handler, stop_requested
from ..report import error_line

#: ``worker --probe-devices`` prints one line: this prefix, then the JSON of ``bl.devices.probe()``.
PROBE_PREFIX = "PARCEL3D_DEVICES "


def read_specs(path: Path, shard: int = 0, num_shards: int = 1) -> list[tuple[int, str]]:
    """(line number, text) of this shard's spec lines: scene line i goes to shard i % num_shards."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    return [(i + 1, line) for i, line in enumerate(lines) if line.strip() and i % num_shards == shard]


def is_complete(release: Path, spec: dict) -> bool:
    folder = Path(release) / scene_dir_rel(spec)
    if not (folder / "_complete.json").is_file():
        return False
    try:
        record = json.loads((folder / "annotations.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return record.get("spec", {}).get("hash") == spec.get("hash")


def rss_mib() -> float:
    """Current resident set size of this process."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError):
        try:
            import resource
        except ImportError:  # Windows
            return 0.0
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
        return peak / 2**20 if sys.platform == "darwin" else peak / 1024


def render_line(release: Path, where: str, line: str) -> dict:
    """Render one spec line (unless finished). Never raises for a bad scene: the result says."""
    from parcel3d.bl.render import render_spec

    result = {"where": where, "status": "failed", "error": None, "timings": None, "scene": None}
    try:
        spec = parse_spec_line(line, where)
        result["scene"] = scene_dir_rel(spec)
        if is_complete(release, spec):
            result["status"] = "skipped"
        else:
            _, result["timings"] = render_spec(spec, Path(release))
            result["status"] = "rendered"
    except Parcel3DError as exc:
        result["error"] = str(exc) if str(exc).startswith(where) else f"{where}: {exc}"
    except Exception as exc:  # one bad scene never stops the worker
        result["error"] = f"{where}: {error_line(result['scene'] or where, exc)}"
    result["rss_mib"] = round(rss_mib(), 1)
    return result


def summarise(results: list[dict], elapsed: float) -> dict:
    out = {"rendered": 0, "skipped": 0, "failed": [], "timings": [], "elapsed_s": round(elapsed, 3)}
    for r in results:
        if r["status"] == "failed":
            out["failed"].append(r["error"])
        else:
            out[r["status"]] += 1
            if r["timings"]:
                out["timings"].append(r["timings"])
    return out


def print_summary(summary: dict) -> None:
    print(f"render: {summary['rendered']} rendered, {summary['skipped']} already done, "
          f"{len(summary['failed'])} failed")
    for f in summary["failed"]:
        print(f"  {f}")


def run_worker(specs_path: Path, release: Path, shard: int = 0, num_shards: int = 1) -> dict:
    """Render this shard's specs in this process; returns the summary."""
    todo = read_specs(specs_path, shard, num_shards)
    results = []
    start = time.perf_counter()
    with bar(len(todo), f"render shard {shard}/{num_shards}", unit="scene") as progress:
        for lineno, line in todo:
            results.append(render_line(Path(release), f"{specs_path}:{lineno}", line))
            progress.update(1)
            done = sum(r["status"] == "rendered" for r in results)
            if done:
                progress.set_postfix_str(f"{60 * done / (time.perf_counter() - start):.1f} img/min")
    summary = summarise(results, time.perf_counter() - start)
    print_summary(summary)
    return summary


def serve(release: Path, reply_to: str) -> int:
    """Pool member: one JSON request per stdin line, one JSON answer per line on ``reply_to`` (a file
    descriptor, or ``handle:N``, an inherited Windows handle)."""
    if reply_to.startswith("handle:"):
        import msvcrt

        reply_fd = msvcrt.open_osfhandle(int(reply_to[len("handle:"):]), os.O_WRONLY)
    else:
        reply_fd = int(reply_to)
    with os.fdopen(reply_fd, "w", buffering=1) as reply:
        reply.write(json.dumps({"ready": True, "pid": os.getpid(), "rss_mib": round(rss_mib(), 1)}) + "\n")
        for raw in sys.stdin:
            if not raw.strip():
                continue
            request = json.loads(raw)
            reply.write(json.dumps(render_line(release, request["where"], request["line"])) + "\n")
            if stop_requested():  # Ctrl-C / cancel reached the worker too: that scene was its last
                break
    return 0


def main(argv: list[str]) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="farm worker", description="Render scene specs in this Blender session.")
    p.add_argument("--specs", type=Path, help="JSONL of scene specs (default: OUT/specs/scenes.jsonl)")
    p.add_argument("--out", type=Path, help="release folder (required unless --probe-devices)")
    p.add_argument("--shard", type=int, default=0)
    p.add_argument("--num-shards", type=int, default=1)
    p.add_argument("--serve", metavar="FD", help="pool mode: answer on this file descriptor (or handle:N on Windows)")
    p.add_argument("--probe-devices", action="store_true", help="print the GPU devices this Blender sees and exit")
    args = p.parse_args(argv)
    install_stop_handler()
    from parcel3d.bl import devices

    if args.probe_devices:
        print(PROBE_PREFIX + json.dumps(devices.probe(), sort_keys=True), flush=True)
        return 0
    try:
        devices.configure()  # the device pin from the environment (PARCEL3D_DEVICE, ...): checked before any scene
    except Parcel3DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.out is None:
        p.error("--out is required")
    if args.serve is not None:
        return serve(args.out, args.serve)
    specs = args.specs or args.out / "specs" / "scenes.jsonl"
    if not specs.is_file():
        print(f"error: {specs}: no such spec file (run 'python -m farm plan' first)", file=sys.stderr)
        return 2
    try:
        summary = run_worker(specs, args.out, args.shard, args.num_shards)
    except KeyboardInterrupt:
        print("interrupted; finished scenes are kept and the next run resumes", file=sys.stderr)
        return 130
    return 1 if summary["failed"] else 0
