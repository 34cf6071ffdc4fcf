"""``make compat`` / ``python -m farm compat``: the add-on and the farm on every supported Blender.

For each engine of :data:`ENGINES` (the ``bpy`` module of Blender 4.5 LTS, 5.0 and 5.3), a venv of
its own under ``OUT/<version>/venv`` (pinned packages: requirements.txt with that bpy, or
requirements-py313.txt for Python 3.13; pip runs only when the pins change), then

(a) **addon**: the built linux-x64 zip installed into a fresh user folder of an isolated session
    (no venv site-packages: only bpy and what a Blender binary bundles): enabled, every operator
    registered, 5 panels, the bundled wheels import from the extension, one operator per panel
    runs, a user preset lands in the user folder, disabling leaves no Parcel3D type, property
    or operator;
(b) **release**: a tiny plan, render and release (merge + validate) on that engine;
(c) **vs 5.0.1**: the pinned engine's tiny plan rendered by this engine, compared with the pinned
    engine's renders: geometric fields identical (corners, R_cam, K, model_R/t, dimensions,
    center), mask-derived boxes within 1 px, mask IoU and image PSNR printed;

and optionally (``--bench``) the render bench scene on 5.0.1 and 5.3.1, alternating, same spec.
One table (engine x check) at the end; exit 1 when a check fails.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.io.atomic import link_or_copy
from parcel3d.core.errors import Parcel3DError

from ..paths import REPO_ROOT
from .compat_compare import compare, same_assets, same_plan

#: (bpy version, Python) of the supported engines; the first listed 3.11 one matches requirements.txt.
ENGINES = (("4.5.17", "3.11"), ("5.0.1", "3.11"), ("5.3.1", "3.13"))
PINNED = "5.0.1"
#: The engines the farm's default is chosen between (the render bench runs on these, alternating).
BENCH_ENGINES = ("5.0.1", "5.3.1")
TINY = ["scenes.per_group=1", "variants.per_model=2", "damage.per_model=1", "textures.count=4", "textures.size=64",
        "textures.composite_size=256", "render.width=160", "render.height=120", "render.samples=8"]


def interpreter(python: str) -> str:
    """``pythonX.Y``: $PYTHONXY, else on PATH, else a pyenv install."""
    env = os.environ.get("PYTHON" + python.replace(".", ""))
    candidates = [env] if env else []
    candidates += [shutil.which(f"python{python}")]
    candidates += sorted(str(p) for p in Path.home().glob(f".pyenv/versions/{python}.*/bin/python{python}"))
    for c in candidates:
        if c and Path(c).is_file() and _runs_as(c, python):  # a pyenv shim of an unselected version does not
            return c
    raise Parcel3DError(None, f"python{python} not found (needed for bpy on Python {python}): put it on PATH "
                              f"or set PYTHON{python.replace('.', '')}=/path/to/python{python}")


def _runs_as(path: str, python: str) -> bool:
    try:
        proc = subprocess.run([path, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"], capture_output=True,
                              text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return proc.returncode == 0 and proc.stdout.strip() == python


def requirements(engine: str, python: str) -> str:
    """The pinned requirements of an engine's venv (no Ray: compat never runs the Ray backend)."""
    source = REPO_ROOT / ("requirements-py313.txt" if python == "3.13" else "requirements.txt")
    if not source.is_file():
        raise Parcel3DError(source, "missing: it pins the packages of the Python 3.13 engine")
    lines = []
    for line in source.read_text().splitlines():
        if re.match(r"\s*ray\s*==", line):
            continue
        if re.match(r"\s*bpy\s*==", line):
            line = f"bpy=={engine}"
        lines.append(line)
    text = "\n".join(lines) + "\n"
    if f"bpy=={engine}" not in text:
        raise Parcel3DError(source, f"pins no bpy (expected bpy=={engine})")
    return text


def ensure_venv(root: Path, engine: str, python: str) -> tuple[Path, str]:
    """``(venv python, 'created'|'cached')`` for the engine; pip runs only when its pins change."""
    venv = root / engine / "venv"
    py = venv / "bin" / "python"
    wanted = requirements(engine, python)
    stamp = venv / ".installed"
    digest = hashlib.sha256(wanted.encode()).hexdigest()
    if py.is_file() and stamp.is_file() and stamp.read_text().strip() == digest:
        return py, "cached"
    if not py.is_file():
        subprocess.run([interpreter(python), "-m", "venv", str(venv)], check=True)
    req = root / engine / "requirements.txt"
    req.write_text(wanted)
    proc = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "-r", str(req)],
                          capture_output=True, text=True)
    if proc.returncode:
        raise Parcel3DError(req, f"pip install failed: {(proc.stderr or proc.stdout).strip().splitlines()[-1:]}")
    stamp.write_text(digest + "\n")
    return py, "created"


def _run(py: Path, args: list[str], log: Path, timeout: int = 1800, env: dict | None = None,
         cwd: Path = REPO_ROOT) -> subprocess.CompletedProcess:
    log.parent.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([str(py), *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=env or {**os.environ, "PARCEL3D_NO_PROGRESS": "1"})
    log.write_text(f"$ {py} {' '.join(args)}\n{proc.stdout}\n{proc.stderr}")
    return proc


def _farm(py: Path, args: list[str], log: Path, **kw) -> subprocess.CompletedProcess:
    return _run(py, ["-m", "farm", *args], log, **kw)


def _fail_line(proc: subprocess.CompletedProcess) -> str:
    lines = [l for l in (proc.stderr + "\n" + proc.stdout).splitlines() if l.strip() and not l.startswith("Fra:")]
    return lines[-1][:160] if lines else f"exit {proc.returncode}"


# --- (a) the zip in an isolated session -----------------------------------------------------------------------


def build_zip(root: Path) -> Path:
    """The linux-x64 extension zip (cp311 + cp313 wheels, pip-downloaded once into ROOT/wheels)."""
    from .addon import build_addon, download_wheels, targets

    wanted = targets(["linux-x64"])
    download_wheels(root / "wheels", wanted)
    (zip_path,) = build_addon(root / "addon", wheels_dir=root / "wheels", only_platforms=["linux-x64"])
    return zip_path


def check_addon(py: Path, engine: str, root: Path, zip_path: Path, model: Path, spec_file: Path) -> tuple[bool, str]:
    work = root / engine / "addon"
    shutil.rmtree(work, ignore_errors=True)
    session = REPO_ROOT / "farm" / "tools" / "compat_session.py"
    proc = _run(py, [str(session), "site", str(work / "site-packages")], work / "site.log")
    if proc.returncode:
        return False, f"site: {_fail_line(proc)}"
    home = work / "home"
    env = {"BLENDER_USER_RESOURCES": str(home), "PATH": "/usr/bin:/bin", "HOME": str(work),
           "PYTHONPATH": str(work / "site-packages"), "PARCEL3D_NO_PROGRESS": "1", "PARCEL3D_DATA": str(work / "data")}
    proc = _run(py, ["-S", str(session), "addon", str(zip_path), str(model), str(spec_file), str(home)],
                work / "session.log", env=env, cwd=work, timeout=900)
    line = next((l for l in proc.stdout.splitlines() if l.startswith("REPORT ")), None)
    if line is None:
        return False, f"session: {_fail_line(proc)}"
    r = json.loads(line[len("REPORT "):])
    (work / "report.json").write_text(json.dumps(r, indent=1) + "\n")
    problems = []
    if r["install"] != ["FINISHED"] or not r["enabled"]:
        problems.append("not installed/enabled")
    if r["operators"][0] != r["operators"][1] or r["operators"][1] == 0:
        problems.append(f"operators {r['operators'][0]}/{r['operators'][1]}")
    if len(r["panels"]) != 5:
        problems.append(f"{len(r['panels'])} panels")
    bad_wheels = [k for k, v in r["wheels"].items() if v is not True]
    if bad_wheels:
        problems.append("wheels " + ", ".join(f"{k}: {r['wheels'][k]}" for k in bad_wheels))
    bad_ops = {k: v for k, v in r["ops"].items() if v != ["FINISHED"]}
    if bad_ops:
        problems.append("ops " + "; ".join(f"{k}: {v}" for k, v in bad_ops.items()))
    if not r["user_preset"]:
        problems.append("user preset not in the user folder")
    if r["left"]:
        problems.append("left after disable: " + ", ".join(r["left"][:4]))
    if problems:
        return False, "; ".join(problems)
    return True, f"ok: {r['operators'][1]} ops, 5 panels, {len(r['wheels'])} wheels, clean disable"


# --- (b) tiny plan, render, release ---------------------------------------------------------------------------


def tiny_release(py: Path, engine: str, root: Path, pack: Path) -> tuple[bool, str, Path]:
    out = root / engine / "release"
    shutil.rmtree(out, ignore_errors=True)
    sets = [a for kv in TINY + [f'assets.gso=["{pack}"]'] for a in ("--set", kv)]
    steps = (("plan", ["plan", "--out", str(out), "--workers", "2", *sets]),
             ("render", ["render", "--out", str(out), "--workers", "1"]),
             ("release", ["release", "--out", str(out)]))
    for name, args in steps:
        proc = _farm(py, args, root / engine / "logs" / f"{name}.log")
        if proc.returncode:
            return False, f"{name}: {_fail_line(proc)}", out
    checked = re.search(r"validate: (\d+) records checked, (\d+) problems", proc.stdout)
    scenes = len(list(out.glob(f"{layout.SCENES}/*/*/{layout.COMPLETE}")))
    return True, f"ok: {scenes} scenes, validate {checked.group(1)} records, {checked.group(2)} problems", out


# --- (c) the pinned engine's plan on this engine ----------------------------------------------------------------


def render_plan(py: Path, engine: str, root: Path, plan: Path) -> tuple[bool, str, Path]:
    out = _planned_copy(plan.parent.parent, root / engine / "same-plan")
    proc = _farm(py, ["render", "--out", str(out), "--specs", str(plan), "--workers", "1"],
                 root / engine / "logs" / "same-plan.log")
    return proc.returncode == 0, _fail_line(proc), out


# --- engine timing ----------------------------------------------------------------------------------------------


def bench_engines(pythons: dict[str, Path], root: Path, width: int, height: int, samples: int,
                  rounds: int = 2) -> dict[str, list[float]]:
    """Cycles seconds of the render bench scene per engine: the same spec, engines alternating."""
    bench = root / "bench"
    spec_file = bench / "scene.jsonl"
    ref = pythons[PINNED]
    code = ("import json, sys\nfrom pathlib import Path\nimport farm\nfrom farm.tools.bench import _bench_spec\n"
            f"spec = _bench_spec(Path({str(bench)!r}), {width}, {height}, {samples}, 0.0, False)\n"
            f"Path({str(spec_file)!r}).write_text(json.dumps(spec) + '\\n')\n")
    bench.mkdir(parents=True, exist_ok=True)
    proc = _run(ref, ["-c", code], bench / "spec.log")
    if proc.returncode:
        raise Parcel3DError(spec_file, f"bench spec: {_fail_line(proc)}")
    import resource

    times: dict[str, list[tuple[float, float]]] = {e: [] for e in pythons}
    for k in range(rounds):
        for engine, py in pythons.items():
            out = _planned_copy(bench / "plan", bench / engine / f"round{k}")
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            proc = _farm(py, ["render", "--out", str(out), "--specs", str(spec_file), "--workers", "1"],
                         bench / engine / f"round{k}.log")
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            marker = next(out.glob(f"{layout.SCENES}/*/*/{layout.COMPLETE}"), None)
            if proc.returncode or marker is None:
                raise Parcel3DError(out, f"bench render on {engine}: {_fail_line(proc)}")
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)  # farm + its worker
            timing = out / layout.TIMINGS / f"{marker.parent.name}.json"  # the worker's, beside the release
            times[engine].append((json.loads(timing.read_text())["render"], cpu))
    return times


def _planned_copy(release: Path, out: Path) -> Path:
    """``release`` without its scenes, hard-linked into a fresh ``out``: specs name their assets by id,
    so they render only in (a copy of) the release they were planned in."""
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(release, out, copy_function=link_or_copy,
                    ignore=shutil.ignore_patterns(layout.SCENES, layout.LOGS, ".*", layout.DATASET_GLOB, layout.SHA256SUMS))
    return out


# --- the table --------------------------------------------------------------------------------------------------


def _table(rows: list[list[str]], head: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(len(head))]
    fmt = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip()
    return "\n".join([fmt(head), fmt(["-" * w for w in widths]), *map(fmt, rows)])


def run_bench_only(root: Path, size: tuple[int, int, int], rounds: int) -> int:
    """Only the engine timing (venvs as compat makes them)."""
    root = Path(root).resolve()
    pythons = {e: ensure_venv(root, e, p)[0] for e, p in ENGINES if e in BENCH_ENGINES}
    _print_timing(bench_engines(pythons, root, *size, rounds=rounds), size)
    return 0


def run_compat(root: Path, engines: list[str] | None = None, bench: bool = False,
               bench_size: tuple[int, int, int] = (270, 180, 32), rounds: int = 2) -> int:
    from .samplepack import build_sample_pack

    t_start = time.perf_counter()
    root = Path(root).resolve()
    chosen = [(e, p) for e, p in ENGINES if not engines or e in engines]
    if PINNED not in [e for e, _ in chosen]:
        raise Parcel3DError(None, f"compat compares against {PINNED}: include it")
    pack = build_sample_pack(root / "sample_pack", quiet=True)
    print(f"compat: building the linux-x64 extension zip (wheels into {root / 'wheels'})", flush=True)
    zip_path = build_zip(root)
    model = pack / "Polar_Fizz_Cola_12_Pack"
    pythons, results = {}, {}
    for engine, python in chosen:
        t0 = time.perf_counter()
        print(f"compat: {engine} (Python {python}) ...", flush=True)
        py, venv_state = ensure_venv(root, engine, python)
        pythons[engine] = py
        numpy_version = subprocess.run([str(py), "-c", "import numpy; print(numpy.__version__)"],
                                       capture_output=True, text=True).stdout.strip()
        rel_ok, rel_msg, rel = tiny_release(py, engine, root, pack)
        # the Scene panel loads spec lines from a planned release (its assets live there)
        add_ok, add_msg = check_addon(py, engine, root, zip_path, model, rel / layout.SCENES_JSONL)
        results[engine] = {"python": python, "numpy": numpy_version, "venv": venv_state, "addon": (add_ok, add_msg),
                           "release": (rel_ok, rel_msg), "release_dir": rel, "seconds": time.perf_counter() - t0}
        print(f"  addon: {add_msg}\n  release: {rel_msg}", flush=True)
    reference = results[PINNED]["release_dir"]
    ref_plan = reference / layout.SCENES_JSONL
    for engine, r in results.items():
        if engine == PINNED:
            r["same_plan"], r["compare"] = "reference", None
            continue
        t0 = time.perf_counter()
        r["same_plan"] = ("identical" if same_plan(reference, r["release_dir"]) else "differs") + \
            "; " + same_assets(reference, r["release_dir"])
        ok, msg, out = render_plan(pythons[engine], engine, root, ref_plan)
        r["compare"] = compare(reference, out) if ok else {"error": msg}
        r["seconds"] += time.perf_counter() - t0
    head = ["engine", "python", "numpy", "venv", "(a) addon in isolated session", "(b) plan+render+release",
            f"plan, assets = {PINNED}'s", "(c) geometry", "mask boxes", "mask IoU", "PSNR dB min/mean", "time"]
    rows, failed = [], False
    for engine, r in results.items():
        c = r["compare"]
        if c is None:
            geo = box = iou = psnr = "reference"
        elif "error" in c:
            geo, box, iou, psnr = f"FAIL: {c['error']}", "-", "-", "-"
            failed = True
        else:
            geo_ok = not c["geometric_differs"] and not c["missing"]
            geo = f"identical ({c['scenes']} scenes)" if geo_ok else \
                f"FAIL: {(c['geometric_differs'] + c['missing'])[0]} (+{len(c['geometric_differs']) - 1})"
            box = f"{'ok' if c['mask_box_px'] <= 1 else 'FAIL'}: max {c['mask_box_px']:g} px"
            iou = f"{c['mask_iou_min']:.4f}"
            finite = [p for p in c["psnr"] if np.isfinite(p)]
            psnr = "identical" if not finite else f"{min(finite):.1f} / {np.mean(finite):.1f}" + \
                (f" ({len(c['psnr']) - len(finite)} identical)" if len(finite) < len(c["psnr"]) else "")
            failed |= not geo_ok or c["mask_box_px"] > 1
        failed |= not r["addon"][0] or not r["release"][0]
        rows.append([engine, r["python"], r["numpy"], r["venv"],
                     r["addon"][1] if r["addon"][0] else f"FAIL: {r['addon'][1]}",
                     r["release"][1] if r["release"][0] else f"FAIL: {r['release'][1]}",
                     r["same_plan"], geo, box, iou, psnr, f"{r['seconds']:.0f} s"])
    timing = None
    if bench:
        w, h, n = bench_size
        print(f"compat: render bench scene at {w}x{h}, {n} samples on {', '.join(BENCH_ENGINES)}, alternating ...",
              flush=True)
        timing = bench_engines({e: p for e, p in pythons.items() if e in BENCH_ENGINES}, root, w, h, n,
                               rounds=rounds)
    print()
    print(f"== compat: {len(results)} engines, linux-x64 zip {zip_path.name} "
          f"({zip_path.stat().st_size / 2**20:.1f} MiB), {time.perf_counter() - t_start:.0f} s ==")
    print(_table(rows, head))
    if timing:
        _print_timing(timing, bench_size)
    return 1 if failed else 0


def _print_timing(timing: dict, bench_size: tuple[int, int, int]) -> None:
    w, h, n = bench_size
    print()
    print(f"render bench scene (grounded preset, {w}x{h}, {n} samples, Cycles CPU, {os.cpu_count()} cores; "
          f"per round, engines alternating: Cycles wall s / CPU s of the whole render process):")
    base_wall = min(t for t, _ in timing[PINNED])
    base_cpu = min(c for _, c in timing[PINNED])
    for engine, ts in timing.items():
        wall, cpu = min(t for t, _ in ts), min(c for _, c in ts)
        print(f"  {engine:<8} " + "  ".join(f"{t:6.1f} / {c:6.1f}" for t, c in ts) +
              f"   best {wall:6.1f} / {cpu:6.1f} s   speed vs {PINNED}: wall {base_wall / wall:4.2f}x, "
              f"CPU {base_cpu / cpu:4.2f}x")
