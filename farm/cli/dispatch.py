"""What each farm command does: the parsed arguments to the stage, render, release or tool they run."""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from pathlib import Path

from parcel3d.core.config.manifest import load_recipe
from parcel3d.core.errors import ConfigError

from ..analysis import commands as analysis_commands
from .policy import render_settings, shard_from_env


def dispatch(args) -> int:
    handled = analysis_commands.dispatch(args)
    if handled is not None:
        return handled
    if args.command in ("browse", "view", "export"):  # each imports its optional package itself
        from ..browse import cli as browse_cli
        from ..export import cli as export_cli
        from ..view import cli as view_cli

        return {"browse": browse_cli, "view": view_cli, "export": export_cli}[args.command].run(args)
    if args.command == "samplepack":
        from ..tools.samplepack import build_sample_pack

        with _timed(args.times_to, "samplepack", "build the sample pack"):
            build_sample_pack(args.out, force=args.force)
        return 0
    if args.command == "envmaps":
        from ..stages.envmaps import run_envmaps

        from parcel3d.core.envmaps.rooms import ROOMS

        if args.size[0] != 2 * args.size[1]:
            print(f"error: --size {args.size[0]} {args.size[1]}: an equirectangular map is twice as wide as high",
                  file=sys.stderr)
            return 2
        with _timed(args.times_to, "envmaps", f"render {args.size[0]}x{args.size[1]} maps"):
            made = run_envmaps(args.out, args.workers, size=tuple(args.size), samples=args.samples, sheet=args.sheet)
        return 0 if len(made) == len(ROOMS) else 1
    if args.command == "labels":
        from ..stages.labels import run_labels

        run_labels(args.out, args.seed, args.shipping, args.fragile, args.logos)
        return 0
    if args.command == "addon":
        from ..tools.addon import build_addon

        build_addon(args.out, args.wheels, args.download, args.platform, args.python)
        return 0
    if args.command == "compat":
        from ..tools.compat import run_compat

        try:
            size = tuple(int(v) for v in args.bench_size.lower().split("x"))
            assert len(size) == 3 and min(size) > 0
        except (ValueError, AssertionError):
            raise ConfigError(None, f"--bench-size {args.bench_size!r}: expected WIDTHxHEIGHTxSAMPLES") from None
        if args.bench_only:
            from ..tools.compat import run_bench_only

            return run_bench_only(args.out, size, args.bench_rounds)
        return run_compat(args.out, args.engine, args.bench, size, args.bench_rounds)
    if args.command == "bench":
        from ..tools import bench

        if args.what == "catalog":
            bench.bench_catalog(args.models, args.out, args.workers)
        elif args.what == "farm":
            bench.bench_farm(args.out)
        elif args.what == "damage":
            bench.bench_damage(args.out)
        elif args.what == "drops":
            from ..tools.bench.drops import bench_drops

            bench_drops(args.out, args.per_model, args.preset, args.workers, fresh=not args.reuse, sheet=args.sheet)
        elif args.what == "look":
            bench.bench_look(args.out)
        elif args.what == "envmap":
            bench.bench_envmap(args.out)
        elif args.what == "rooms":
            from ..tools.bench.rooms import bench_rooms

            bench_rooms(args.out)
        elif args.what == "evaluate":
            bench.bench_evaluate(args.out)
        elif args.what == "browse":
            from ..tools.bench.browse import bench_browse

            bench_browse(args.out)
        elif args.what == "overhead":
            from ..tools.bench.overhead import run as bench_overhead

            bench_overhead(args.out)
        elif args.what == "scale":
            from ..tools.bench.scale import SIZES, run as bench_scale

            bench_scale(args.out, tuple(args.scenes or SIZES), plan_only=args.plan_only)
        else:
            bench.bench_render(args.out)
        return 0
    if args.command in ("merge", "validate", "preview", "release", "stats"):
        from ..release import commands as release_cmds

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
            release_cmds.run_preview_command(args.out, args.count)
        return 0
    if args.command == "init":
        from ..tools.init_recipe import write_recipe

        path = write_recipe(args.dir, args.template, args.name, args.force)
        import shlex

        print(f"init: {path} (from {args.template!r}); next:\n  python -m farm plan --manifest {shlex.quote(str(path))} "
              f"--gso YOUR_GSO_DIR --hdri YOUR_HDRI_DIR --set scenes.count=10 --out {shlex.quote(str(args.dir))}")
        return 0
    if args.command == "keys":
        from parcel3d.core.config.manifest import keys_table

        print(keys_table(), end="")
        return 0
    if args.command == "render":
        return _render(args)
    if args.command == "devices":
        return _devices(args)
    recipe = load_recipe(args.manifest, args.overrides)
    for key, given in (("assets.gso", getattr(args, "gso", None)), ("assets.hdri", getattr(args, "hdri", None))):
        if given:  # --gso / --hdri: the same as --set assets.gso=[...], paths from the working directory
            flag = f"--{key.split('.')[1]}"
            if any(not r.strip() for r in given):  # '' would mean the working directory
                raise ConfigError(flag, "an empty path (give a folder or a file)")
            recipe = recipe.with_values({key: [str(Path(r).resolve()) for r in given]}, flag)
    if args.manifest is None and args.command == "plan":
        print("plan: no --manifest: the paper's defaults (python -m farm init DIR writes a recipe to edit)")
    if args.command == "catalog":
        from ..stages.catalog import run_catalog

        roots = list(recipe.assets.gso)
        doc = run_catalog(roots, args.out, recipe, args.workers, args.verbose)
        if not doc["models"]:
            print(f"error: no usable model under {', '.join(roots)}", file=sys.stderr)
            return 1
        if args.variants:
            from ..stages.variants import run_variants

            if run_variants(args.out, args.variants, recipe, args.workers)["failed"]:
                return 1
        return 1 if args.strict and doc["skipped"] else 0
    if args.command == "damage":
        from ..stages.damage import run_damage

        from parcel3d.core.layout import SCALED

        variants = args.variants or args.catalog.parent / SCALED
        if not variants.is_dir():
            print(f"error: {variants}: no scaled variants (run 'python -m farm variants' or pass --variants DIR)",
                  file=sys.stderr)
            return 1
        summary = run_damage(args.catalog, variants, args.out, args.preset or recipe.damage.preset,
                             args.count, recipe.seed if args.seed is None else args.seed, recipe,
                             args.workers, args.preview, allow_file=bool(args.preset),
                             mechanisms=None if args.preset else dict(recipe.damage.mechanisms))
        return 1 if summary["failed"] else 0
    if args.command == "lookbook":
        from ..tools.lookbook import run_lookbook

        run_lookbook(args.release, args.out or args.release / "lookbook", recipe, args.workers,
                     samples=args.samples)
        return 0
    if args.command == "textures":
        from ..stages.textures import run_textures, write_sheet

        t = recipe.textures
        summary = run_textures(args.out, t.count if args.count is None else args.count,
                               recipe.seed if args.seed is None else args.seed,
                               t.size if args.size is None else args.size,
                               t.samples if args.samples is None else args.samples, args.preset or list(t.presets),
                               args.workers, allow_file=bool(args.preset))
        if args.sheet:
            print(f"sheet: {write_sheet(args.out)}")
        return 1 if summary["failed"] else 0
    if args.command == "plan":
        from ..stages.plan import run_plan

        run_plan(recipe, args.out, args.workers, args.num_shards)
        return 0
    if args.command == "variants":
        from ..stages.variants import run_variants

        summary = run_variants(args.catalog, args.out, recipe, args.workers)
        if not summary["total"]:
            print(f"error: {args.catalog}: no picked models to make variants of", file=sys.stderr)
            return 1
        return 1 if summary["failed"] else 0
    raise AssertionError(args.command)


def _render(args) -> int:
    from parcel3d.core.layout import LOGS, SCENES_JSONL

    from ..locks import exclusive, held_by_other
    from ..render.worker import shard_todo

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
    settings = render_settings(args.out, args.overrides)
    if args.verify:
        from ..render.worker import VERIFY_ENV

        os.environ[VERIFY_ENV] = "1"  # the workers inherit it
    device = settings.device
    # decoded env maps a worker keeps: the workers read it from their environment (bl/scene.py)
    os.environ["PARCEL3D_ENVMAP_CACHE_MIB"] = f"{settings.envmap_cache_mib:g}"
    name = f"render-shard-{shard:05d}-of-{args.num_shards:05d}"
    with exclusive(args.out, name, f"render of shard {shard}/{args.num_shards} in {args.out}", wait=args.wait,
                   force=args.force_unlock):
        todo, refused = shard_todo(specs, shard, args.num_shards)
        desc = f"render shard {shard}/{args.num_shards}"
        from ..render.backends import run_backend

        summary = run_backend(args.backend, todo, args.out, workers=args.workers, retries=args.retries, desc=desc,
                              device=device, pre_failed=refused, cores_per_worker=settings.cores_per_worker,
                              blender=args.blender, address=args.address)
    from ..stage_times import StageClock, recorded

    clock = StageClock(args.out, "render")  # one entry per shard: each shard's latest run
    clock.stages = [[k, v] for k, v in sorted(recorded(args.out, "render").items()) if k != desc]
    clock.stages.append([desc, round(summary["elapsed_s"], 2)])
    clock.save()
    if summary["failed"]:
        print(f"full tracebacks: {args.out / LOGS / 'render-failures.log'}")
    return 1 if summary["failed"] else 0


@contextmanager
def _timed(release, command: str, stage: str):
    """Record the block's wall time as ``command``'s one stage in ``release``'s stage-cost table (if given)."""
    if release is None:
        yield
        return
    from ..stage_times import StageClock

    clock = StageClock(release, command)
    with clock.stage(stage):
        yield
    clock.save()


def _devices(args) -> int:
    from parcel3d.core.config import devices

    from ..render.pool import probe_devices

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
