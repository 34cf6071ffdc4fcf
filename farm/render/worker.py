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

from parcel3d.core.io.atomic import write_json_atomic
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.io.hashing import sha256_file
from parcel3d.core.io.jsonfile import read_json_object
from parcel3d.core.layout import ANNOTATIONS, COMPLETE, SCENES_JSONL, TIMINGS, scene_dir_rel
from parcel3d.core.names import inside
from parcel3d.core.tolerances import MAX_SPECS_BYTES
from parcel3d.core.io.safeio import read_bytes
from parcel3d.core.scenes.spec import parse_spec_line

from ..progress import bar, install_stop_handler, stop_requested
from ..report import error_line, log_failure

#: ``worker --probe-devices`` prints one line: this prefix, then the JSON of ``bl.devices.probe()``.
PROBE_PREFIX = "PARCEL3D_DEVICES "


def read_specs(path: Path, shard: int = 0, num_shards: int = 1) -> list[tuple[int, str]]:
    """(line number, text) of this shard's spec lines: scene line i goes to shard i % num_shards.

    Lines are decoded one by one: a line that is not UTF-8 comes back as text that fails to
    parse (naming its line), and the other lines render.
    """
    raw = read_bytes(path, max_bytes=MAX_SPECS_BYTES, what="spec file")
    out = []
    for i, line in enumerate(raw.split(b"\n")):
        if i % num_shards != shard or not line.strip():
            continue
        out.append((i + 1, line.decode("utf-8", errors="replace") if _utf8(line) else _NOT_UTF8))
    return out


_NOT_UTF8 = "\x00not-utf-8"


def _utf8(line: bytes) -> bool:
    try:
        line.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def parse_line(where: str, line: str) -> dict:
    if line == _NOT_UTF8:
        raise ConfigError(where, "spec line is not UTF-8 text")
    return parse_spec_line(line, where)


#: Set (to 1) by ``render --verify``: every output is re-hashed against its marker (workers inherit it).
VERIFY_ENV = "PARCEL3D_VERIFY_OUTPUTS"


def is_complete(release: Path, spec: dict, verify: bool | None = None) -> bool:
    """Finished: the marker exists, records this spec's hash, every file it lists is there and the
    annotations are intact. By default the images are not re-hashed (on each resume of a 13k release
    that would cost more than it protects: ``validate`` checks them all against the marker); with
    ``verify`` (``render --verify``, or :data:`VERIFY_ENV`) every file must match its recorded sha256,
    so a scene ``validate`` flagged (a truncated depth.exr, an edited mask) is rendered again.

    (The spec's own hash was recomputed when it was parsed.)"""
    verify = os.environ.get(VERIFY_ENV) == "1" if verify is None else verify
    folder = Path(release) / scene_dir_rel(spec)
    try:
        marker = read_json_object(folder / COMPLETE, "scene marker")
        if marker.get("spec_hash") != spec["hash"]:
            return False
        files = {rel: inside(folder, rel, "scene file", folder / COMPLETE) for rel in marker["sha256"]}
        if not all(path.is_file() for path in files.values()):
            return False  # an output was deleted since (or the marker names a file elsewhere): render again
        names = marker["sha256"] if verify else [ANNOTATIONS]
        return all(sha256_file(files[rel]) == marker["sha256"][rel] for rel in names)
    except (Parcel3DError, KeyError, TypeError, OSError):
        return False


def duplicates(todo: list[tuple[str, str]]) -> dict[str, str]:
    """where -> one-line error for every spec line whose scene id an earlier line already has."""
    seen, out = {}, {}
    for where, line in todo:
        try:
            sid = parse_line(where, line)["scene_id"]
        except Parcel3DError:
            continue  # reported when it is rendered
        if sid in seen:
            out[where] = f"{where}: duplicate scene_id {sid!r} (first at {seen[sid]}); nothing rendered for it"
        else:
            seen[sid] = where
    return out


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


def render_line(release: Path, where: str, line: str, scenes: Path | None = None) -> dict:
    """Render one spec line (unless finished). Never raises for a bad scene: the result says.

    Failures keep their full traceback in ``OUT/logs/render-failures.log`` (named in the error).
    ``scenes``: a folder to write scene folders to instead of the release (the lookbook's).
    """
    from parcel3d.bl.render import render_spec

    result = {"where": where, "status": "failed", "error": None, "timings": None, "scene": None}
    start = time.perf_counter()
    try:
        spec = parse_line(where, line)
        result["scene"] = scene_dir_rel(spec)
        root = Path(scenes or release)
        if is_complete(root, spec):
            result["status"] = "skipped"
        else:
            _, result["timings"] = render_spec(spec, Path(release), source=where,
                                               folder=root / scene_dir_rel(spec) if scenes else None)
            result["timings"]["total"] = round(time.perf_counter() - start, 4)  # the worker's whole time on it
            result["status"] = "rendered"
            write_json_atomic(Path(release) / TIMINGS / f"{spec['scene_id']}.json", result["timings"])
    except Parcel3DError as exc:
        result["error"] = str(exc) if str(exc).startswith(where) else f"{where}: {exc}"
        log_failure(release, "render", where, exc)
    except Exception as exc:  # one bad scene never stops the worker
        log = log_failure(release, "render", where, exc)
        result["error"] = f"{where}: {error_line(result['scene'] or where, exc)} (traceback: {log})"
    result["rss_mib"] = round(rss_mib(), 1)
    return result


def failed_result(where: str, why: str) -> dict:
    """The record of a scene no worker could finish (every backend reports it the same way)."""
    return {"where": where, "status": "failed", "timings": None, "scene": None, "error": f"{where}: {why}"}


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


def shard_todo(specs_path: Path, shard: int, num_shards: int) -> tuple[list[tuple[str, str]], list[dict]]:
    """This shard's (where, spec line) pairs to render, and the failed results of duplicate lines."""
    todo = [(f"{specs_path}:{n}", line) for n, line in read_specs(specs_path, shard, num_shards)]
    dupes = duplicates(todo)
    failed = [{**failed_result(w, ""), "error": e} for w, e in dupes.items()]
    return [(w, line) for w, line in todo if w not in dupes], failed


def run_worker(specs_path: Path, release: Path, shard: int = 0, num_shards: int = 1,
               scenes: Path | None = None) -> dict:
    """Render this shard's specs in this process; returns the summary."""
    todo, results = shard_todo(specs_path, shard, num_shards)
    start = time.perf_counter()
    with bar(len(todo), f"render shard {shard}/{num_shards}", unit="scene") as progress:
        for where, line in todo:
            results.append(render_line(Path(release), where, line, scenes))
            progress.update(1)
            done = sum(r["status"] == "rendered" for r in results)
            if done:
                progress.set_postfix_str(f"{60 * done / (time.perf_counter() - start):.1f} img/min")
    summary = summarise(results, time.perf_counter() - start)
    print_summary(summary)
    return summary


def serve(release: Path, reply_to: str, scenes: Path | None = None) -> int:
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
            reply.write(json.dumps(render_line(release, request["where"], request["line"], scenes)) + "\n")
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
    p.add_argument("--scenes", type=Path, help="write scene folders here instead of into OUT (assets still from OUT)")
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
        return serve(args.out, args.serve, args.scenes)
    specs = args.specs or args.out / SCENES_JSONL
    if not specs.is_file():
        print(f"error: {specs}: no such spec file (run 'python -m farm plan' first)", file=sys.stderr)
        return 2
    try:
        summary = run_worker(specs, args.out, args.shard, args.num_shards, args.scenes)
    except Parcel3DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted; finished scenes are kept and the next run resumes", file=sys.stderr)
        return 130
    return 1 if summary["failed"] else 0
