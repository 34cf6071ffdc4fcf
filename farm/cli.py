"""Command line of the Parcel3D farm. Run ``python -m farm <command> --help`` for details."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from parcel3d.core.errors import Parcel3DError
from parcel3d.core.manifest import load_manifest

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
  merge       per-scene annotations -> Parcel3D_<split>.json (Omni3D)
  validate    geometric and file checks of every record; non-zero exit on problems
  preview     contact sheet of rendered scenes with their projected 3D boxes
  release     merge + validate + SHA256SUMS, DATASHEET.md, preview.jpg, stats/ plots
  stats       distribution plots (elevation, azimuth, focal, dimensions, visibility, ...)
  addon       the installable Blender extension zip (make addon)
  bench       benchmarks that print figures (make bench)

examples:
  python -m farm samplepack --out out/sample_pack
  python -m farm catalog --gso ~/datasets/gso --out out/release/catalog.json
  python -m farm variants --catalog out/release/catalog.json --out out/release/assets/scaled
  python -m farm plan --out out/demo && python -m farm render --out out/demo --shard 0 --num-shards 4
"""


def _manifest_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--manifest", type=Path, default=DEFAULT_MANIFEST if DEFAULT_MANIFEST.is_file() else None,
                   help="release recipe (default: the repository's manifest.json)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a manifest key, e.g. --set seed=7 --set 'assets.gso=[\"/data/gso\"]' (repeatable)")


def _workers_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, default=default_workers(),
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
    p.add_argument("--count", type=int, required=True, help="damaged models to make")
    p.add_argument("--seed", type=int, default=None, help="seed (default: the manifest's)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--preview", action="store_true", help="also render each result small and write DIR/preview.png")
    _manifest_args(p)
    _workers_arg(p)

    p = sub.add_parser("textures", help="bake the cardboard texture set (PNG + params JSON per board)",
                       description="Bake COUNT boards of the Parcel3D cardboard shader with seeded parameters "
                                   "(board i depends on (seed, i) only) into DIR/board_NNNN.png + .json, and list "
                                   "them in DIR/textures.json. Parallel and resumable: finished boards are kept.")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--count", type=int, default=None, help="boards to bake (default: textures.count, 230)")
    p.add_argument("--seed", type=int, default=None, help="seed (default: the manifest's)")
    p.add_argument("--size", type=int, default=None, help="pixels per side (default: textures.size, 1024)")
    p.add_argument("--samples", type=int, default=None, help="bake samples per texel (default: textures.samples)")
    p.add_argument("--preset", action="append", default=None, metavar="NAME",
                   help="cardboard preset(s) to draw from, by weight (default: textures.presets; shipped: "
                        "brown_corrugated, white_mailer, grey_recycled); repeatable")
    p.add_argument("--sheet", action="store_true", help="also write DIR/sheet.png, a contact sheet of the boards")
    _manifest_args(p)
    _workers_arg(p)

    p = sub.add_parser("lookbook", help="contact sheet: 12 baked boards and 6 decorated parcels under two env maps",
                       description="Render 6 parcels of a planned release (3 intact, 3 damaged; cardboard and "
                                   "their own textures; every decal kind) close up under two environment maps and "
                                   "write OUT/lookbook.png with the first 12 baked boards above them.")
    p.add_argument("--release", type=Path, required=True, help="a planned release folder (catalog + assets)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: RELEASE/lookbook)")
    p.add_argument("--envmaps", nargs="+", default=["out/envmaps"], help="env map files or folders (first two used)")
    p.add_argument("--samples", type=int, default=32, help="Cycles samples (default: %(default)s)")
    _manifest_args(p)
    _workers_arg(p)

    p = sub.add_parser("labels", help="shipping labels (Code 128 / GS1-128), handling labels and logos (RGBA PNG)")
    p.add_argument("--out", type=Path, default=Path("out/labels"), help="folder (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--shipping", type=int, default=30)
    p.add_argument("--fragile", type=int, default=16)
    p.add_argument("--logos", type=int, default=50)

    p = sub.add_parser("envmaps", help="authored HDR environment maps: procedural rooms rendered as panoramas",
                       description="Render the recipes of core/envmap_rooms.py as equirectangular EXRs. A map is "
                                   "re-rendered exactly when its recipe, size, samples or the builder's code changed "
                                   "(key in NAME.json) or its EXR is not the one recorded there.")
    p.add_argument("--out", type=Path, default=Path("out/envmaps"), help="folder (default: %(default)s)")
    p.add_argument("--size", type=int, nargs=2, default=[2048, 1024], metavar=("W", "H"),
                   help="panorama size, 2:1 (default: %(default)s)")
    p.add_argument("--samples", type=int, default=4, help="Cycles samples, OIDN-denoised (default: %(default)s)")
    p.add_argument("--sheet", action="store_true", help="also write OUT/contact_sheet.png (all maps, tone-mapped)")
    _workers_arg(p)

    p = sub.add_parser("plan", help="asset stages that are missing, then every scene spec",
                       description="Run catalog and variants where missing, then sample scenes.per_group scenes per "
                                   "group with the scene preset (scenes.preset) into OUT/specs/scenes.jsonl. "
                                   "Scene i depends only on (seed, i) and the assets.")
    p.add_argument("--out", type=Path, required=True, help="release folder")
    p.add_argument("--num-shards", type=int, default=1,
                   help="also write specs/shard-KKKKK-of-NNNNN.jsonl, scene i in shard i %% N (default: 1)")
    _manifest_args(p)
    _workers_arg(p)

    p = sub.add_parser("render", help="render a shard of the planned scenes",
                       description="Render the specs of one shard (scene line i belongs to shard i %% N) in one "
                                   "persistent Blender session; finished scenes are skipped, failures reported.")
    p.add_argument("--out", type=Path, required=True, help="release folder (with specs/ from 'plan')")
    p.add_argument("--specs", type=Path, help="spec file (default: OUT/specs/scenes.jsonl)")
    p.add_argument("--shard", type=int, default=None,
                   help="shard index (default: $SLURM_ARRAY_TASK_ID, $JOB_COMPLETION_INDEX, else 0)")
    p.add_argument("--num-shards", type=int, default=1)
    p.add_argument("--workers", type=int, default=default_render_workers(),
                   help="persistent Blender worker processes; cores are split between them (default: one per 8 "
                        "cores, here %(default)s: Cycles itself scales well over threads, see make bench)")
    p.add_argument("--backend", choices=["local", "ray"], default="local", help="local processes or Ray actors")
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    p.add_argument("--retries", type=int, default=2, help="retries of a scene whose worker died (default: 2)")
    p.add_argument("--blender", metavar="PATH", help="run workers in this Blender binary instead of the bpy wheel")

    for name, text in (("merge", "per-scene annotations -> Parcel3D_<split>.json"),
                       ("validate", "check every record of a release"),
                       ("release", "merge, validate, SHA256SUMS, DATASHEET.md, preview.jpg, stats/"),
                       ("stats", "distribution plots of a release into OUT/stats/"),
                       ("preview", "contact sheet of scenes with projected 3D boxes")):
        p = sub.add_parser(name, help=text)
        p.add_argument("--out", type=Path, required=True, help="release folder")

    p = sub.add_parser("addon", help="build the installable Blender extension zip",
                       description="Stage blender_addon/parcel3d with the wheels of the packages Blender does not "
                                   "ship, and build OUT/parcel3d-<version>.zip with Blender's own extension builder "
                                   "(which validates blender_manifest.toml).")
    p.add_argument("--out", type=Path, default=Path("out/addon"), help="folder (default: %(default)s)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--download", action="store_true", help="pip-download the pinned wheels for Blender's "
                                                               "platform (linux-x64, Python 3.11) into OUT/wheels")
    group.add_argument("--wheels", type=Path, default=None, help="use the .whl files of this folder")

    p = sub.add_parser("bench", help="benchmarks (figures, not pass/fail)")
    p.add_argument("what", choices=["catalog", "render", "farm", "damage", "look", "envmap"], help="which benchmark")
    p.add_argument("--models", type=int, default=1030, help="synthetic catalog size (default: %(default)s)")
    p.add_argument("--out", type=Path, default=Path("out/bench"), help="scratch folder (default: %(default)s)")
    _workers_arg(p)
    return parser


def _render(args) -> int:
    from .render.worker import read_specs

    shard = args.shard if args.shard is not None else shard_from_env()
    if not 0 <= shard < args.num_shards:
        print(f"error: shard {shard} is not in [0, {args.num_shards})", file=sys.stderr)
        return 2
    specs = args.specs or args.out / "specs" / "scenes.jsonl"
    if not specs.is_file():
        print(f"error: {specs}: no such spec file (run 'python -m farm plan' first)", file=sys.stderr)
        return 2
    try:
        args.out.joinpath("logs").mkdir(parents=True, exist_ok=True)
        probe = args.out / "logs" / f".write-test-{os.getpid()}"
        probe.write_bytes(b"ok")
        probe.unlink()
    except OSError as exc:
        print(f"error: {args.out}: output folder is not writable: {exc.strerror or exc}", file=sys.stderr)
        return 1
    todo = [(f"{specs}:{n}", line) for n, line in read_specs(specs, shard, args.num_shards)]
    desc = f"render shard {shard}/{args.num_shards}"
    if args.backend == "ray":
        from .render.ray_backend import run_ray

        summary = run_ray(todo, args.out, args.workers, args.address, args.retries, desc)
    else:
        from .render.pool import run_local

        summary = run_local(todo, args.out, args.workers, args.retries, desc, args.blender)
    return 1 if summary["failed"] else 0


def shard_from_env() -> int:
    """SHARD from a cluster scheduler: Slurm arrays, then Kubernetes indexed jobs; else 0."""
    for var in ("SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"):
        if os.environ.get(var, "").strip().isdigit():
            return int(os.environ[var])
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
    try:
        return _dispatch(args)
    except Parcel3DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted; finished items are kept and the next run resumes", file=sys.stderr)
        return 130


def _dispatch(args) -> int:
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

        build_addon(args.out, args.wheels, args.download)
        return 0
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
        release_cmds.run_preview(args.out)
        return 0
    if args.command == "render":
        return _render(args)
    manifest = load_manifest(args.manifest, args.overrides)
    if args.command == "catalog":
        from .stages.catalog import run_catalog

        roots = args.gso or manifest["assets"]["gso"]
        if not roots:
            print("error: no GSO roots: pass --gso DIR or set assets.gso in the manifest", file=sys.stderr)
            return 2
        doc = run_catalog(roots, args.out, manifest, args.workers, args.verbose)
        if args.variants:
            from .stages.variants import run_variants

            _, _, errors = run_variants(args.out, args.variants, manifest, args.workers)
            if errors:
                return 1
        if not doc["models"] or (args.strict and doc["skipped"]):
            return 1
        return 0
    if args.command == "damage":
        from .stages.damage import run_damage

        variants = args.variants or args.catalog.parent / "assets" / "scaled"
        summary = run_damage(args.catalog, variants, args.out, args.preset or manifest["damage"]["preset"],
                             args.count, manifest["seed"] if args.seed is None else args.seed, manifest,
                             args.workers, args.preview)
        return 1 if summary["failed"] else 0
    if args.command == "lookbook":
        from .tools.lookbook import run_lookbook

        run_lookbook(args.release, args.out or args.release / "lookbook", manifest, args.workers, args.envmaps,
                     samples=args.samples)
        return 0
    if args.command == "textures":
        from .stages.textures import run_textures, write_sheet

        t = manifest["textures"]
        summary = run_textures(args.out, t["count"] if args.count is None else args.count,
                               manifest["seed"] if args.seed is None else args.seed,
                               args.size or t["size"], args.samples or t["samples"], args.preset or t["presets"],
                               args.workers)
        if args.sheet:
            print(f"sheet: {write_sheet(args.out)}")
        return 1 if summary["failed"] else 0
    if args.command == "plan":
        from .stages.plan import run_plan

        run_plan(manifest, args.out, args.workers, max(1, args.num_shards))
        return 0
    if args.command == "variants":
        from .stages.variants import run_variants

        _, _, errors = run_variants(args.catalog, args.out, manifest, args.workers)
        return 1 if errors else 0
    raise AssertionError(args.command)
