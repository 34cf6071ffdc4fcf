"""Command line of the Parcel3D farm. Run ``python -m farm <command> --help`` for details."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.manifest import load_manifest

from .analysis import commands as analysis_commands
from .paths import DEFAULT_MANIFEST
from .progress import default_render_workers, default_workers

EPILOG = """\
stages (each idempotent and resumable):
  samplepack  build the project's own sample pack (GSO layout) into a folder
  catalog     score every GSO model against its cuboid; classes, groups, splits -> catalog.json
  variants    ten anisotropically scaled copies of every picked model
  damage      damaged variants by simulated drops (presets: paper, corner_drop, flat_crush, soft_mailer)
  textures    bake the cardboard texture set (brown corrugated, white mailer, grey recycled boards)
  lookbook    contact sheet of baked boards and decorated parcels under two env maps
  labels      decal artwork: shipping labels with scannable barcodes, fragile labels, logos
  envmaps     twelve authored environment maps (six rooms by day and by night; 2048x1024 EXR)
  plan        missing asset stages, then every scene spec -> OUT/specs/scenes.jsonl
  render      render a shard of the specs (one persistent Blender session)
  devices     the GPUs Blender sees and what render.device = cpu | gpu | auto would render on
  merge       per-scene annotations -> Parcel3D_<split>.json (Omni3D)
  validate    geometric and file checks of every record; non-zero exit on problems
  preview     contact sheet of rendered scenes with their projected 3D boxes
  release     merge + validate + SHA256SUMS, DATASHEET.md, preview.jpg, stats/ plots
  stats       distribution plots (elevation, azimuth, focal, dimensions, visibility, ...)
  addon       the installable Blender extension zips, one per platform (make addon)
  compat      the add-on and the farm on Blender 4.5, 5.0 and 5.3 (make compat)
  bench       benchmarks that print figures (make bench)

analysis (outputs under OUT/analysis/ unless --out):
  evaluate       AP2D / AP3D (Omni3D protocol) and Mesh R-CNN mesh metrics of predictions on a split
  damage-report  quantify damaged parcels: deformation, DBSCAN regions, voxel difference, damage patterns
  sides          rectified fixed-scale side views of each parcel's box faces; --compare A B: change maps

examples:
  python -m farm samplepack --out out/sample_pack
  python -m farm catalog --gso ~/datasets/gso --out out/release/catalog.json
  python -m farm variants --catalog out/release/catalog.json --out out/release/assets/scaled
  python -m farm plan --out out/demo && python -m farm render --out out/demo --shard 0 --num-shards 4
  python -m farm evaluate --release out/demo --split test --predictions preds.json [--meshes DIR]
  python -m farm damage-report --release out/demo      python -m farm sides --release out/demo
"""


def _int_in(lo: int, hi: int | None = None):
    """An argparse type: an integer within [lo, hi]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"{value} is not within [{lo}, {hi if hi is not None else 'inf'}]")
        return value

    parse.__name__ = "integer"
    return parse


COUNT, POSITIVE, SEED = _int_in(0, 1_000_000), _int_in(1, 100_000), _int_in(0, 2**32 - 1)


def _manifest_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--manifest", type=Path, default=DEFAULT_MANIFEST if DEFAULT_MANIFEST.is_file() else None,
                   help="release recipe (default: the repository's manifest.json)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a manifest key, e.g. --set seed=7 --set 'assets.gso=[\"/data/gso\"]' (repeatable)")


def _workers_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=_int_in(1, 1024), default=default_workers(),
                   help="parallel worker processes (default: all %(default)s cores)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m farm", description="Parcel3D dataset factory.",
                                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="command")

    p = sub.add_parser("samplepack", help="build the project's sample pack (GSO layout)")
    p.add_argument("--out", type=Path, default=Path("out/sample_pack"), help="target folder (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="rebuild even if an identical pack is there")

    p = sub.add_parser("catalog", help="classify GSO models by cuboid similarity; groups and splits",
                       description="Score every model (folder or .zip) under the GSO roots against its oriented "
                                   "bounding box (Chamfer-L2 and normal consistency after gt-10 scaling), classify "
                                   "it picked / removed / distractor, group picked models by brand and category "
                                   "and assign hash-stable splits. Broken models are reported and skipped.")
    p.add_argument("--gso", action="append", default=[], metavar="DIR",
                   help="GSO root: a folder of model folders and/or zips, or one model (repeatable; "
                        "default: the manifest's assets.gso)")
    p.add_argument("--out", type=Path, required=True, help="catalog JSON to write")
    p.add_argument("--verbose", "-v", action="store_true", help="also print every model's scores")
    p.add_argument("--strict", action="store_true", help="exit 1 if any model was skipped")
    p.add_argument("--variants", type=Path, metavar="DIR", help="also build scaled variants into DIR")
    _manifest_args(p)
    _workers_arg(p)

    p = sub.add_parser("variants", help="scaled variants of every picked model",
                       description="Write variants.per_model copies of every picked model, scaled per box axis by "
                                   "factors ~ triangular(scale_low, scale_mode, scale_high), seeded by "
                                   "(seed, model, index). Finished models are skipped.")
    p.add_argument("--catalog", type=Path, required=True, help="catalog.json from 'catalog'")
    p.add_argument("--out", type=Path, required=True, help="folder for <model>/model_NN.obj")
    _manifest_args(p)
    _workers_arg(p)

    p = sub.add_parser("damage", help="damaged variants by simulated drops",
                       description="Drop scaled variants onto rigid ground (Blender cloth with a pressure-volume "
                                   "constraint), keep a frame whose volume ratio is in [damage.volume_min, "
                                   "damage.volume_max], track the pose with RANSAC, find the impact side, smooth, "
                                   "and write DIR/<model>/<id>/model.obj + damage.json. Resumable.")
    p.add_argument("--catalog", type=Path, required=True, help="catalog.json")
    p.add_argument("--variants", type=Path, help="scaled variants (default: <catalog dir>/assets/scaled)")
    p.add_argument("--preset", default=None, help="damage preset name or JSON file (default: damage.preset: paper; "
                                                   "shipped: paper, corner_drop, flat_crush, soft_mailer)")
    p.add_argument("--count", type=COUNT, required=True, help="damaged models to make")
    p.add_argument("--seed", type=SEED, default=None, help="seed (default: the manifest's)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--preview", action="store_true", help="also render each result small and write DIR/preview.png")
    _manifest_args(p)
    _workers_arg(p)

    p = sub.add_parser("textures", help="bake the cardboard texture set (PNG + params JSON per board)",
                       description="Bake COUNT boards of the Parcel3D cardboard shader with seeded parameters "
                                   "(board i depends on (seed, i) only) into DIR/board_NNNN.png + .json, and list "
                                   "them in DIR/textures.json. Parallel and resumable: finished boards are kept.")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--count", type=COUNT, default=None, help="boards to bake (default: textures.count, 230)")
    p.add_argument("--seed", type=SEED, default=None, help="seed (default: the manifest's)")
    p.add_argument("--size", type=_int_in(16, 8192), default=None,
                   help="pixels per side, 16-8192 (default: textures.size, 1024)")
    p.add_argument("--samples", type=_int_in(1, 4096), default=None,
                   help="bake samples per texel (default: textures.samples)")
    p.add_argument("--preset", action="append", default=None, metavar="NAME",
                   help="cardboard preset(s) to draw from, by weight (default: textures.presets; shipped: "
                        "brown_corrugated, white_mailer, grey_recycled); repeatable")
    p.add_argument("--sheet", action="store_true", help="also write DIR/sheet.png, a contact sheet of the boards")
    _manifest_args(p)
    _workers_arg(p)

    p = sub.add_parser("lookbook", help="contact sheet: 12 baked boards and 6 decorated parcels under two env maps",
                       description="Render 6 parcels of a planned release (3 intact, 3 damaged; cardboard and "
                                   "their own textures; every decal kind) close up under the release's first two "
                                   "environment maps and "
                                   "write OUT/lookbook.png with the first 12 baked boards above them.")
    p.add_argument("--release", type=Path, required=True, help="a planned release folder (catalog + assets)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: RELEASE/lookbook)")
    p.add_argument("--samples", type=_int_in(1, 4096), default=32, help="Cycles samples (default: %(default)s)")
    _manifest_args(p)
    _workers_arg(p)

    p = sub.add_parser("labels", help="shipping labels (Code 128 / GS1-128), handling labels and logos (RGBA PNG)")
    p.add_argument("--out", type=Path, default=Path("out/labels"), help="folder (default: %(default)s)")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--shipping", type=_int_in(0, 1000), default=30)
    p.add_argument("--fragile", type=_int_in(0, 1000), default=16)
    p.add_argument("--logos", type=_int_in(0, 1000), default=50)

    p = sub.add_parser("envmaps", help="authored HDR environment maps: procedural rooms rendered as panoramas",
                       description="Render the recipes of core/envmap_rooms.py as equirectangular EXRs. A map is "
                                   "re-rendered exactly when its recipe, size, samples or the builder's code changed "
                                   "(key in NAME.json) or its EXR is not the one recorded there.")
    p.add_argument("--out", type=Path, default=Path("out/envmaps"), help="folder (default: %(default)s)")
    p.add_argument("--size", type=_int_in(16, 16384), nargs=2, default=[2048, 1024], metavar=("W", "H"),
                   help="panorama size, 2:1 (default: %(default)s)")
    p.add_argument("--samples", type=_int_in(1, 4096), default=4, help="Cycles samples, OIDN-denoised (default: %(default)s)")
    p.add_argument("--sheet", action="store_true", help="also write OUT/contact_sheet.png (all maps, tone-mapped)")
    _workers_arg(p)

    p = sub.add_parser("plan", help="asset stages that are missing, then every scene spec",
                       description="Run catalog and variants where missing, then sample scenes.per_group scenes per "
                                   "group with the scene preset (scenes.preset) into OUT/specs/scenes.jsonl. "
                                   "Scene i depends only on (seed, i) and the assets.")
    p.add_argument("--out", type=Path, required=True, help="release folder")
    p.add_argument("--num-shards", type=POSITIVE, default=1,
                   help="also write specs/shard-KKKKK-of-NNNNN.jsonl, scene i in shard i %% N (default: 1)")
    _manifest_args(p)
    _workers_arg(p)

    p = sub.add_parser("render", help="render a shard of the planned scenes",
                       description="Render the specs of one shard (scene line i belongs to shard i %% N) in one "
                                   "persistent Blender session; finished scenes are skipped, failures reported.")
    p.add_argument("--out", type=Path, required=True, help="release folder (with specs/ from 'plan')")
    p.add_argument("--specs", type=Path, help="spec file (default: OUT/specs/scenes.jsonl)")
    p.add_argument("--shard", type=_int_in(0, 100_000), default=None,
                   help="shard index (default: $SLURM_ARRAY_TASK_ID, $JOB_COMPLETION_INDEX, else 0)")
    p.add_argument("--num-shards", type=POSITIVE, default=1, help="shards the plan is split into (default: 1)")
    p.add_argument("--workers", type=_int_in(1, 1024), default=None,
                   help="persistent Blender worker processes; cores are split between them (default: one per GPU "
                        f"with a GPU render.device, else one per 8 cores, here {default_render_workers()}: Cycles "
                        "itself scales well over threads, see make bench)")
    p.add_argument("--backend", choices=["local", "ray"], default="local", help="local processes or Ray actors")
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    p.add_argument("--retries", type=_int_in(0, 100), default=2,
                   help="retries of a scene whose worker died (default: 2)")
    p.add_argument("--blender", metavar="PATH", help="run workers in this Blender binary instead of the bpy wheel")
    p.add_argument("--wait", action="store_true", help="wait while another run renders this shard (default: exit)")
    p.add_argument("--force-unlock", action="store_true",
                   help="take the shard's lock even if it names a live run on another host")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="render.device=cpu|gpu|auto",
                   help="render.device for this run (default: the plan's manifest, OUT/specs/manifest.json; else cpu)")

    p = sub.add_parser("devices", help="the render devices Blender sees and what each render.device would use")
    p.add_argument("--blender", metavar="PATH", help="ask this Blender binary instead of the bpy wheel")

    for name, text in (("merge", "per-scene annotations -> Parcel3D_<split>.json"),
                       ("validate", "check every record of a release"),
                       ("release", "merge, validate, SHA256SUMS, DATASHEET.md, preview.jpg, stats/"),
                       ("stats", "distribution plots of a release into OUT/stats/"),
                       ("preview", "contact sheet of scenes with projected 3D boxes")):
        p = sub.add_parser(name, help=text)
        p.add_argument("--out", type=Path, required=True, help="release folder")
        if name == "preview":
            p.add_argument("--occluded", action="store_true",
                           help="instead: the most occluded scenes (visibility < 1, lowest first) -> "
                                "OUT/preview_occluded.jpg (not part of the release's checksummed set)")
            p.add_argument("--count", type=_int_in(1, 60), default=6, help="scenes on the sheet (default: 6)")

    p = sub.add_parser("addon", help="build the installable Blender extension zips (one per platform)",
                       description="Stage blender_addon/parcel3d with the farm's orchestration and the wheels of the "
                                   "packages Blender does not ship, and build OUT/parcel3d-<version>-<platform>.zip "
                                   "(linux_x64, windows_x64, macos_arm64, macos_x64) with Blender's own extension "
                                   "builder (which validates blender_manifest.toml); without platform-specific "
                                   "wheels, one OUT/parcel3d-<version>.zip.")
    p.add_argument("--out", type=Path, default=Path("out/addon"), help="folder (default: %(default)s)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--download", action="store_true", help="pip-download the pinned wheels for every platform "
                                                               "and Python (3.11, 3.13) into OUT/wheels")
    group.add_argument("--wheels", type=Path, default=None, help="use the .whl files of this folder")
    p.add_argument("--platform", action="append", default=None, metavar="NAME",
                   help="only this Blender platform (linux-x64, windows-x64, macos-arm64, macos-x64); repeatable")
    p.add_argument("--python", action="append", default=None, metavar="X.Y",
                   help="only this Python (3.11, 3.13); repeatable")

    p = sub.add_parser("compat", help="the add-on and the farm on every supported Blender (make compat)",
                       description="For bpy 4.5.17, 5.0.1 and 5.3.1, a venv of its own under OUT/<version>/venv, then "
                                   "(a) the built zip in an isolated session, (b) a tiny plan, render and release, "
                                   "(c) the 5.0.1 plan rendered and compared with 5.0.1's renders; one table at the "
                                   "end, exit 1 if a check fails.")
    p.add_argument("--out", type=Path, default=Path("out/compat"), help="folder (default: %(default)s)")
    p.add_argument("--engine", action="append", default=None, metavar="VERSION",
                   help="only this bpy version (repeatable; 5.0.1 is always needed as the reference)")
    p.add_argument("--bench", action="store_true", help="also time the render bench scene on 5.0.1 and 5.3.1")
    p.add_argument("--bench-size", default="270x180x32", metavar="WxHxSAMPLES",
                   help="bench render size and samples (default: %(default)s)")
    p.add_argument("--bench-rounds", type=int, default=2, help="bench rounds, engines alternating (default: 2)")
    p.add_argument("--bench-only", action="store_true", help="only the engine timing")

    analysis_commands.add_parsers(sub)

    p = sub.add_parser("bench", help="benchmarks (figures, not pass/fail)")
    p.add_argument("what", choices=["catalog", "render", "farm", "damage", "look", "envmap"], help="which benchmark")
    p.add_argument("--models", type=_int_in(1, 1_000_000), default=1030,
                   help="synthetic catalog size (default: %(default)s)")
    p.add_argument("--out", type=Path, default=Path("out/bench"), help="scratch folder (default: %(default)s)")
    _workers_arg(p)
    return parser


def _render(args) -> int:
    from parcel3d.core.layout import LOGS, SCENES_JSONL

    from .locks import exclusive, held_by_other
    from .render.worker import shard_todo

    shard = args.shard if args.shard is not None else shard_from_env()
    if not 0 <= shard < args.num_shards:
        print(f"error: shard {shard} is not in [0, {args.num_shards})", file=sys.stderr)
        return 2
    specs = args.specs or args.out / SCENES_JSONL
    if not specs.is_file():
        print(f"error: {specs}: no such spec file (run 'python -m farm plan' first)", file=sys.stderr)
        return 2
    try:
        args.out.joinpath(LOGS).mkdir(parents=True, exist_ok=True)
        probe = args.out / LOGS / f".write-test-{os.getpid()}"
        probe.write_bytes(b"ok")
        probe.unlink()
    except OSError as exc:
        print(f"error: {args.out}: output folder is not writable: {exc.strerror or exc}", file=sys.stderr)
        return 1
    planner = held_by_other(args.out, "plan")
    if planner:
        print(f"error: {args.out}: a plan is running (pid {planner.get('pid')} on {planner.get('host')}); render "
              "after it finishes", file=sys.stderr)
        return 1
    device = render_device(args.out, args.overrides)
    name = f"render-shard-{shard:05d}-of-{args.num_shards:05d}"
    with exclusive(args.out, name, f"render of shard {shard}/{args.num_shards} in {args.out}", wait=args.wait,
                   force=args.force_unlock):
        todo, refused = shard_todo(specs, shard, args.num_shards)
        desc = f"render shard {shard}/{args.num_shards}"
        if args.backend == "ray":
            from .render.ray_backend import run_ray

            if device != "cpu":
                raise ConfigError(None, f"render.device = {device}: the ray backend renders on the CPU; "
                                        "use the local backend (one worker per GPU) for GPUs")
            summary = run_ray(todo, args.out, args.workers or default_render_workers(), args.address, args.retries,
                              desc, pre_failed=refused)
        else:
            from .render.pool import run_local

            summary = run_local(todo, args.out, args.workers, args.retries, desc, args.blender, device,
                                pre_failed=refused)
    if summary["failed"]:
        print(f"full tracebacks: {args.out / LOGS / 'render-failures.log'}")
    return 1 if summary["failed"] else 0


def _devices(args) -> int:
    from parcel3d.core import devices

    from .render.pool import probe_devices

    found = probe_devices(args.blender)
    for backend in devices.BACKENDS:
        if backend not in found:
            print(f"{backend:<7} not built into this Blender")
            continue
        names = ", ".join(f"[{k}] {d['name']}" for k, d in enumerate(found[backend])) or "no device"
        print(f"{backend:<7} {names}")
    for kind in devices.KINDS:
        try:
            choice = devices.choose(kind, found)
            what = choice.note or (f"{len(choice.devices)} x {choice.backend}, one worker per device"
                                   if choice.kind == "gpu" else "CPU")
        except devices.DeviceError as exc:
            what = f"error: {exc}"
        print(f"render.device={kind:<5} -> {what}")
    return 0


def render_device(release: Path, overrides: list[str]) -> str:
    """``render.device`` of a render run: ``--set render.device=...``, else the plan's manifest, else cpu."""
    from parcel3d.core.devices import check_kind
    from parcel3d.core.manifest import parse_override

    device, source = "cpu", None
    planned = Path(release) / "specs" / "manifest.json"
    if planned.is_file():
        try:
            device = json.loads(planned.read_text(encoding="utf-8")).get("render", {}).get("device", "cpu")
        except (OSError, ValueError) as exc:
            raise ConfigError(planned, f"unreadable plan manifest: {exc}") from None
        source = str(planned)
    for item in overrides:
        key, value = parse_override(item)
        if key != "render.device":
            raise ConfigError(None, f"--set {key}: render takes only render.device; the other keys are fixed "
                                    "by the plan (set them on 'plan')")
        device, source = value, "--set render.device"
    return check_kind(device, source)


def shard_from_env() -> int:
    """SHARD from a cluster scheduler: Slurm arrays, then Kubernetes indexed jobs; else 0."""
    for var in ("SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"):
        value = os.environ.get(var, "").strip()
        if value.isdigit():
            return int(value)
        if value:  # set but not an index: rendering shard 0 instead would duplicate another task's work
            raise ConfigError(var, f"is {value!r}, not a shard index (pass --shard to override)")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["worker"]:  # the bare worker, also what farm/render/blender_worker.py runs
        from .render.worker import main as worker_main

        return worker_main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 2
    from .progress import install_stop_handler

    install_stop_handler()
    try:
        return _dispatch(args)
    except Parcel3DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted; finished items are kept and the next run resumes", file=sys.stderr)
        return 130


def _dispatch(args) -> int:
    handled = analysis_commands.dispatch(args)
    if handled is not None:
        return handled
    if args.command == "samplepack":
        from .tools.samplepack import build_sample_pack

        build_sample_pack(args.out, force=args.force)
        return 0
    if args.command == "envmaps":
        from .stages.envmaps import run_envmaps

        from parcel3d.core.envmap_rooms import ROOMS

        if args.size[0] != 2 * args.size[1]:
            print(f"error: --size {args.size[0]} {args.size[1]}: an equirectangular map is twice as wide as high",
                  file=sys.stderr)
            return 2
        made = run_envmaps(args.out, args.workers, size=tuple(args.size), samples=args.samples, sheet=args.sheet)
        return 0 if len(made) == len(ROOMS) else 1
    if args.command == "labels":
        from parcel3d.core.labels import write_label_set

        index = write_label_set(args.out, args.seed, args.shipping, args.fragile, args.logos)
        print(f"labels: {len(index['items'])} images in {args.out} (index: {args.out / 'labels.json'})")
        return 0
    if args.command == "addon":
        from .tools.addon import build_addon

        build_addon(args.out, args.wheels, args.download, args.platform, args.python)
        return 0
    if args.command == "compat":
        from .tools.compat import run_compat

        try:
            size = tuple(int(v) for v in args.bench_size.lower().split("x"))
            assert len(size) == 3 and min(size) > 0
        except (ValueError, AssertionError):
            raise ConfigError(None, f"--bench-size {args.bench_size!r}: expected WIDTHxHEIGHTxSAMPLES") from None
        if args.bench_only:
            from .tools.compat import run_bench_only

            return run_bench_only(args.out, size, args.bench_rounds)
        return run_compat(args.out, args.engine, args.bench, size, args.bench_rounds)
    if args.command == "bench":
        from .tools import bench

        if args.what == "catalog":
            bench.bench_catalog(args.models, args.out, args.workers)
        elif args.what == "farm":
            bench.bench_farm(args.out)
        elif args.what == "damage":
            bench.bench_damage(args.out)
        elif args.what == "look":
            bench.bench_look(args.out)
        elif args.what == "envmap":
            bench.bench_envmap(args.out)
        else:
            bench.bench_render(args.out)
        return 0
    if args.command in ("merge", "validate", "preview", "release", "stats"):
        from .release import commands as release_cmds

        if args.command == "merge":
            return 0 if release_cmds.run_merge(args.out) else 1
        if args.command == "validate":
            return release_cmds.run_validate(args.out)
        if args.command == "release":
            return release_cmds.run_release(args.out)
        if args.command == "stats":
            release_cmds.run_stats(args.out)
            return 0
        if args.occluded:
            release_cmds.run_preview_occluded(args.out, args.count)
        else:
            release_cmds.run_preview(args.out, args.count)
        return 0
    if args.command == "render":
        return _render(args)
    if args.command == "devices":
        return _devices(args)
    manifest = load_manifest(args.manifest, args.overrides)
    if args.command == "catalog":
        from .stages.catalog import run_catalog

        roots = [str(Path(r).resolve()) for r in args.gso] or manifest["assets"]["gso"]
        doc = run_catalog(roots, args.out, manifest, args.workers, args.verbose)
        if not doc["models"]:
            print(f"error: no usable model under {', '.join(roots)}", file=sys.stderr)
            return 1
        if args.variants:
            from .stages.variants import run_variants

            if run_variants(args.out, args.variants, {**manifest, "assets": {**manifest["assets"], "gso": roots}},
                            args.workers)["failed"]:
                return 1
        return 1 if args.strict and doc["skipped"] else 0
    if args.command == "damage":
        from .stages.damage import run_damage

        from parcel3d.core.layout import SCALED

        variants = args.variants or args.catalog.parent / SCALED
        if not variants.is_dir():
            print(f"error: {variants}: no scaled variants (run 'python -m farm variants' or pass --variants DIR)",
                  file=sys.stderr)
            return 1
        summary = run_damage(args.catalog, variants, args.out, args.preset or manifest["damage"]["preset"],
                             args.count, manifest["seed"] if args.seed is None else args.seed, manifest,
                             args.workers, args.preview, allow_file=bool(args.preset))
        return 1 if summary["failed"] else 0
    if args.command == "lookbook":
        from .tools.lookbook import run_lookbook

        run_lookbook(args.release, args.out or args.release / "lookbook", manifest, args.workers,
                     samples=args.samples)
        return 0
    if args.command == "textures":
        from .stages.textures import run_textures, write_sheet

        t = manifest["textures"]
        summary = run_textures(args.out, t["count"] if args.count is None else args.count,
                               manifest["seed"] if args.seed is None else args.seed,
                               t["size"] if args.size is None else args.size,
                               t["samples"] if args.samples is None else args.samples, args.preset or t["presets"],
                               args.workers, allow_file=bool(args.preset))
        if args.sheet:
            print(f"sheet: {write_sheet(args.out)}")
        return 1 if summary["failed"] else 0
    if args.command == "plan":
        from .stages.plan import run_plan

        run_plan(manifest, args.out, args.workers, args.num_shards)
        return 0
    if args.command == "variants":
        from .stages.variants import run_variants

        summary = run_variants(args.catalog, args.out, manifest, args.workers)
        if not summary["total"]:
            print(f"error: {args.catalog}: no picked models to make variants of", file=sys.stderr)
            return 1
        return 1 if summary["failed"] else 0
    raise AssertionError(args.command)
