"""The farm's argument parser: every command, its options and their help (``python -m farm --help``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from parcel3d.core.config.presets import shipped as shipped_presets
from parcel3d.core.config.recipe import RenderSettings
from parcel3d.core.look.labels import SET_COUNTS

from ..analysis import commands as analysis_commands
from ..browse import cli as browse_cli
from ..export import cli as export_cli
from ..view import cli as view_cli
from ..progress import default_render_workers, default_workers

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
  init        a commented recipe to edit (templates: paper, demo, quick, damage_mix)
  keys        every recipe key (manifest / --set): default, type and range, help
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
  browse         a static page to browse a release (OUT/browse/index.html; release writes it too)
  view           a 3D Rerun recording of scenes: camera, image, depth, masks, boxes, GT meshes (extra: view)
  export         a release as a FiftyOne dataset, exported to OUT/analysis/fiftyone/ (extra: fiftyone)

examples:
  python -m farm samplepack --out out/sample_pack
  python -m farm catalog --gso ~/datasets/gso --out out/release/catalog.json
  python -m farm variants --catalog out/release/catalog.json --out out/release/assets/scaled
  python -m farm init out/mine --from quick && python -m farm plan --manifest out/mine/recipe.json \
      --gso ~/datasets/gso --hdri ~/hdris --set scenes.count=10 --out out/mine
  python -m farm render --out out/mine --shard 0 --num-shards 4 && python -m farm release --out out/mine
  python -m farm evaluate --release out/demo --split test --predictions preds.json [--meshes DIR]
  python -m farm damage-report --release out/demo      python -m farm sides --release out/demo
"""


def _times_to_arg(p) -> None:
    p.add_argument("--times-to", type=Path, default=None, metavar="RELEASE",
                   help="also record this command's wall time in RELEASE/logs/stage_times.json, the stage-cost "
                        "table 'release' prints at the end (make demo passes its release folder, before plan has "
                        "made it; give a release folder, nothing else)")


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
    p.add_argument("--manifest", type=Path, default=None,
                   help="release recipe JSON (default: the paper's defaults; 'init DIR' writes a recipe to edit)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a manifest key, e.g. --set seed=7 --set 'assets.gso=[\"/data/gso\"]' (repeatable)")


def _asset_args(p: argparse.ArgumentParser, hdri: bool = True) -> None:
    """``--gso DIR`` (and ``--hdri PATH``): the same as ``--set assets.gso=[...]`` / ``assets.hdri``."""
    p.add_argument("--gso", action="append", default=[], metavar="DIR",
                   help="your GSO models: a folder of model folders and/or zips, or one model (repeatable; "
                        "replaces the recipe's assets.gso)")
    if hdri:
        p.add_argument("--hdri", action="append", default=[], metavar="PATH",
                       help="your environment maps: .hdr / .exr files or folders of them, at least one per split "
                            "(repeatable; replaces assets.hdri; 'make envmaps' renders twelve of the project's own)")


def _workers_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=_int_in(1, 1024), default=default_workers(),
                   help="parallel worker processes (default: all %(default)s cores)")


def _prog() -> str:
    """``parcel3d`` when run as the console script, else ``python -m farm``."""
    import os
    import sys

    return "parcel3d" if os.path.basename(sys.argv[0]) == "parcel3d" else "python -m farm"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=_prog(), description="Parcel3D dataset factory.",
                                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="command")

    p = sub.add_parser("samplepack", help="build the project's sample pack (GSO layout)")
    p.add_argument("--out", type=Path, default=Path("out/sample_pack"), help="target folder (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="rebuild even if an identical pack is there")
    _times_to_arg(p)

    p = sub.add_parser("catalog", help="classify GSO models by cuboid similarity; groups and splits",
                       description="Score every model (folder or .zip) under the GSO roots against its oriented "
                                   "bounding box (Chamfer-L2 and normal consistency after gt-10 scaling), classify "
                                   "it picked / removed / distractor, group picked models by brand and category "
                                   "and assign hash-stable splits. Broken models are reported and skipped.")
    p.add_argument("--out", type=Path, required=True, help="catalog JSON to write")
    _asset_args(p, hdri=False)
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

    p = sub.add_parser("damage", help="damaged variants by simulated drops, crushes and impacts",
                       description="Drop scaled variants onto rigid ground, or crush them under a load, or dent them "
                                   "with a tool (Blender cloth with a pressure-volume constraint; the preset's "
                                   "'mechanism'), keep a calm frame in the volume window (damage.volume_min / "
                                   "volume_max; an impact preset's own), track the pose with RANSAC, find the impact "
                                   "side, smooth, and write DIR/<model>/<id>/model.obj + damage.json. Without "
                                   "--preset, damage.mechanisms (weights over presets) draws each model's preset. "
                                   "Resumable.")
    p.add_argument("--catalog", type=Path, required=True, help="catalog.json")
    p.add_argument("--variants", type=Path, help="scaled variants (default: <catalog dir>/assets/scaled)")
    p.add_argument("--preset", default=None, help="damage preset name or JSON file (default: damage.mechanisms, else "
                                                   "damage.preset: paper; shipped: " +
                                                   ", ".join(shipped_presets("damage")) + ")")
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
    p.add_argument("--seed", type=SEED, default=0, help="seed of the set (default: %(default)s)")
    p.add_argument("--shipping", type=_int_in(0, 1000), default=SET_COUNTS["shipping"],
                   help="shipping labels (default: %(default)s)")
    p.add_argument("--fragile", type=_int_in(0, 1000), default=SET_COUNTS["fragile"],
                   help="fragile labels (default: %(default)s)")
    p.add_argument("--logos", type=_int_in(0, 1000), default=SET_COUNTS["logos"], help="logos (default: %(default)s)")

    p = sub.add_parser("envmaps", help="authored HDR environment maps: procedural rooms rendered as panoramas",
                       description="Render the recipes of core/envmaps/rooms.py as equirectangular EXRs. A map is "
                                   "re-rendered exactly when its recipe, size, samples or the builder's code changed "
                                   "(key in NAME.json) or its EXR is not the one recorded there.")
    p.add_argument("--out", type=Path, default=Path("out/envmaps"), help="folder (default: %(default)s)")
    p.add_argument("--size", type=_int_in(16, 16384), nargs=2, default=[2048, 1024], metavar=("W", "H"),
                   help="panorama size, 2:1 (default: %(default)s)")
    p.add_argument("--samples", type=_int_in(1, 4096), default=4, help="Cycles samples, OIDN-denoised (default: %(default)s)")
    p.add_argument("--sheet", action="store_true", help="also write OUT/contact_sheet.png (all maps, tone-mapped)")
    _times_to_arg(p)
    p.add_argument("--workers", type=_int_in(1, 1024), default=1,
                   help="Blender processes, each with its share of the cores (default: %(default)s, with every core: "
                        "Cycles is threaded, and one process was faster here than two)")

    p = sub.add_parser("init", help="write a commented recipe to edit (DIR/recipe.json)",
                       description="Write DIR/recipe.json: every recipe key with its value from a template and, "
                                   "beside it as \"$key\", its help, type and range. Templates: paper (the paper's "
                                   "defaults: 1080x720 at 128 samples, 230 boards at 1024 px), demo (the demo's sizes), "
                                   "quick (a first look at your own data in minutes). Asset roots are left empty: "
                                   "give them as --gso / --hdri to plan, or edit assets.gso / assets.hdri.")
    p.add_argument("dir", type=Path, help="folder for recipe.json (made if need be)")
    p.add_argument("--from", dest="template", choices=["paper", "demo", "quick", "damage_mix"], default="quick",
                   help="template (default: %(default)s)")
    p.add_argument("--name", default=None, help="release name (default: the folder's name)")
    p.add_argument("--force", action="store_true", help="overwrite an existing DIR/recipe.json")

    sub.add_parser("keys", help="every recipe key: default, type and range, help (a Markdown table)",
                   description="Print every key a manifest or --set may change, with its default, type, range "
                               "and one line of help: the table of docs/commands.md, from core/config/recipe.py.")

    p = sub.add_parser("plan", help="asset stages that are missing, then every scene spec",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="1. check everything that needs no work (paths, presets, split coverage of\n"
                                   "   env maps and boards, counts) and report every problem at once;\n"
                                   "2. run the asset stages that are missing (catalog, variants, damage, boards,\n"
                                   "   artwork, imports), each keyed by content;\n"
                                   "3. sample the scene specs into OUT/specs/scenes.jsonl: scenes.count in all\n"
                                   "   (split by catalog.splits), or scenes.per_group per group of similar models.\n"
                                   "Scene i depends only on (seed, i) and the assets.",
                       epilog="your own data, 10 scenes:\n"
                              "  python -m farm init my_release --from quick      # a commented recipe to edit\n"
                              "  python -m farm plan --manifest my_release/recipe.json --gso ~/gso --hdri ~/hdris \\\n"
                              "      --set scenes.count=10 --out my_release\n"
                              "  python -m farm render --out my_release && python -m farm release --out my_release\n"
                              "without --manifest the paper's defaults apply (230 boards at 1024 px, 1080x720 at "
                              "128 samples).")
    p.add_argument("--out", type=Path, required=True, help="release folder")
    _asset_args(p)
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
                        f"with a GPU render.device, else one per render.cores_per_worker (8) cores, here "
                        f"{default_render_workers(RenderSettings().cores_per_worker)}: Cycles "
                        "itself scales well over threads, see make bench)")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local processes, or Ray actors: one per render.cores_per_worker CPUs of each node, or one "
                        "per GPU (docs/cluster.md)")
    p.add_argument("--address", help="Ray cluster: 'auto' (the cluster this machine joined), HOST:PORT or "
                                     "ray://HOST:10001 (default: start a local Ray instance)")
    p.add_argument("--retries", type=_int_in(0, 100), default=2,
                   help="retries of a scene whose worker died (default: 2)")
    p.add_argument("--blender", metavar="PATH", help="run workers in this Blender binary instead of the bpy wheel")
    p.add_argument("--verify", action="store_true",
                   help="re-hash every finished scene's files against its marker and render again those that "
                        "differ (what validate flagged); default: a scene is done when its marker and files are there")
    p.add_argument("--wait", action="store_true", help="wait while another run renders this shard (default: exit)")
    p.add_argument("--force-unlock", action="store_true",
                   help="take the shard's lock even if it names a live run on another host")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="a run-time key for this run: render.device=cpu|gpu|auto, render.envmap_cache_mib=MIB, "
                        "render.cores_per_worker=N (default: the plan's recipe, OUT/specs/manifest.json); "
                        "the other keys are fixed by the plan")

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
    browse_cli.add_parser(sub)
    view_cli.add_parser(sub)
    export_cli.add_parser(sub)

    p = sub.add_parser("bench", help="benchmarks (figures, not pass/fail)")
    p.add_argument("what", choices=["catalog", "render", "farm", "damage", "drops", "look", "envmap", "rooms", "evaluate",
                                     "browse", "scale", "overhead"],
                   help="which benchmark")
    p.add_argument("--per-model", type=_int_in(0, 1000), default=3,
                   help="bench drops: variants per sample-pack model (smallest, largest, flattest first; "
                        "0: all; default: %(default)s)")
    p.add_argument("--preset", action="append", default=None,
                   help="bench drops: a shipped damage preset (repeatable; default: every one)")
    p.add_argument("--sheet", type=Path, default=None, metavar="JPG",
                   help="bench drops: also write a picture of every preset's results on four sample-pack boxes "
                        "(each turned with its damaged face up; e.g. docs/damage_mechanisms.jpg)")
    p.add_argument("--reuse", action="store_true",
                   help="bench drops: keep finished results (rates from their recorded tries; wall times then "
                        "count only what was simulated again)")
    p.add_argument("--scenes", type=_int_in(10, 1_000_000), nargs="+", default=None, metavar="N",
                   help="bench scale: release sizes (default: 1300 13000)")
    p.add_argument("--plan-only", action="store_true", help="bench scale: time plan only (no fabricated release)")
    p.add_argument("--models", type=_int_in(1, 1_000_000), default=1030,
                   help="synthetic catalog size (default: %(default)s)")
    p.add_argument("--out", type=Path, default=Path("out/bench"), help="scratch folder (default: %(default)s)")
    _workers_arg(p)
    return parser
