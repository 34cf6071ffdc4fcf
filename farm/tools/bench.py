"""``make bench``: figures, not pass/fail. Goals are printed next to what was measured."""

from __future__ import annotations

import os
import resource
import shutil
import time
import zipfile
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.config.manifest import load_recipe
from parcel3d.core.analysis.image_metrics import psnr_8bit

from ..paths import DEFAULT_MANIFEST
from .samplepack import build_sample_pack


def _synthetic_gso(pack: Path, root: Path, count: int) -> Path:
    """``count`` models copied round-robin from the sample pack (hard links, renamed)."""
    marker = root / f".complete-{count}"
    if marker.is_file():
        return root
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir(parents=True)
    sources = sorted(p for p in pack.iterdir() if not p.name.startswith(".") and (p.is_dir() or p.suffix == ".zip"))
    for i in range(count):
        src = sources[i % len(sources)]
        stem = src.name[:-4] if src.suffix == ".zip" else src.name
        name = f"{stem}_copy{i:04d}"
        if src.suffix == ".zip":
            with zipfile.ZipFile(src) as zin, zipfile.ZipFile(root / f"{name}.zip", "w", zipfile.ZIP_DEFLATED) as zout:
                for info in zin.infolist():
                    data = zin.read(info)
                    if info.filename == "metadata.pbtxt":
                        data = data.replace(f'name: "{stem}"'.encode(), f'name: "{name}"'.encode())
                    zout.writestr(info, data)
            continue
        shutil.copytree(src, root / name, copy_function=os.link)
        meta = root / name / "metadata.pbtxt"
        text = meta.read_text().replace(f'name: "{stem}"', f'name: "{name}"')
        meta.unlink()  # break the hard link before rewriting
        meta.write_text(text)
    marker.touch()
    return root


def _peak_rss_mib() -> tuple[float, float]:
    self_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return self_kib / 1024, child_kib / 1024


def bench_catalog(models: int, out: Path, workers: int) -> None:
    from ..stages.catalog import run_catalog

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    pack = build_sample_pack(out / "sample_pack", quiet=True)
    root = _synthetic_gso(pack, out / "gso_synthetic", models)
    recipe = load_recipe(None)
    catalog = out / layout.CATALOG
    extracted = out / "extracted"
    shutil.rmtree(extracted, ignore_errors=True)
    t0 = time.perf_counter()
    doc = run_catalog([str(root)], catalog, recipe, workers)
    wall = time.perf_counter() - t0
    faces = sum(m["mesh"]["faces"] for m in doc["models"]) / max(1, len(doc["models"]))
    rss_self, rss_child = _peak_rss_mib()
    print()
    print("== bench: catalog ==")
    print(f"models             {len(doc['models'])} (+{len(doc['skipped'])} skipped), mean {faces:.0f} faces, "
          f"{recipe.catalog.cuboid.samples} samples per surface")
    print(f"workers            {workers} on {os.cpu_count()} cores")
    print(f"wall time          {wall:.1f} s  ({len(doc['models']) / wall:.1f} models/s)   goal: <= 60 s for 1,030 models")
    print(f"per model          {1000 * wall * workers / max(1, len(doc['models'])):.1f} ms of worker time")
    print(f"peak RSS           {rss_self:.0f} MiB main process, {rss_child:.0f} MiB largest worker")



def _bench_plan(out: Path) -> list[dict]:
    """The grounded-preset demo plan (2 scenes per group) with the shared HDRI when present."""
    import json as _json

    from ..stages.plan import run_plan

    overrides = ["scenes.per_group=2", "scenes.preset=grounded"]
    if SHARED_HDRI.is_file():  # a real environment makes the benchmark scene realistic (one map: shared)
        overrides += [f'assets.hdri=["{SHARED_HDRI}"]', 'assets.shared_across_splits=["envmaps"]']
    recipe = load_recipe(DEFAULT_MANIFEST, overrides)
    specs_path = out / "plan" / layout.SCENES_JSONL
    if not specs_path.is_file() or not specs_path.read_text().strip():
        build_sample_pack(DEFAULT_MANIFEST.parent / "out" / "sample_pack", quiet=True)
        run_plan(recipe, out / "plan", 2)
    return [_json.loads(line) for line in specs_path.read_text().splitlines()]


def _bench_spec(out: Path, width: int, height: int, samples: int, threshold: float, denoise: bool,
                spec: dict | None = None, seed: int | None = None) -> dict:
    """A plan scene (default: the first with distractors) at the given render settings, sensor noise off."""
    from parcel3d.core.scenes.spec import spec_hash

    if spec is None:
        specs = _bench_plan(out)
        spec = next((s for s in specs if s["distractors"]), specs[0])
    scale_spec = dict(spec)
    scale_spec["render"] = {**spec["render"], "width": width, "height": height, "samples": samples,
                            "adaptive_threshold": threshold, "denoise": denoise}
    if seed is not None:
        scale_spec["render"]["seed"] = int(seed)
    scale_spec["effects"] = {**spec["effects"], "noise_sigma": 0.0}  # seeded sensor noise would cap every PSNR
    scale_spec["hash"] = spec_hash(scale_spec)
    return scale_spec


SHARED_HDRI = DEFAULT_MANIFEST.parent.parent / "shared" / "hdri" / "venice_sunset_1k.hdr"
#: The reference render's Cycles seed differs from the measured renders' by this much (an independent estimate).
REFERENCE_SEED_OFFSET = 7919
#: Margin around the target's projected box of the region the reference renders (fraction of its size).
REFERENCE_MARGIN = 0.15


def _reference_crop(spec: dict, release: Path, region, folder: Path) -> np.ndarray:
    """Render only ``region`` = (x0, y0, x1, y1) pixels of ``spec``'s frame (Cycles border, same pixel grid)."""
    import bpy
    from PIL import Image

    from parcel3d.bl.compat import set_output_format
    from parcel3d.bl.scene import build_scene
    from parcel3d.core.assets.registry import Registry
    from parcel3d.core.assets.spec_files import resolve

    build_scene(spec, resolve(spec, Registry.load(release)))
    scene = bpy.context.scene
    w, h = spec["render"]["width"], spec["render"]["height"]
    x0, y0, x1, y1 = region
    scene.render.use_border, scene.render.use_crop_to_border = True, True
    scene.render.border_min_x, scene.render.border_max_x = x0 / w, x1 / w
    scene.render.border_min_y, scene.render.border_max_y = (h - y1) / h, (h - y0) / h  # Blender's y is up
    scene.view_layers["Target"].use = False  # the reference needs the picture only
    bpy.ops.render.render(write_still=False, scene=scene.name)
    settings = scene.render.image_settings
    set_output_format(settings, "PNG", "IMAGE")
    settings.color_mode, settings.color_depth = "RGB", "8"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "reference.png"
    bpy.data.images["Render Result"].save_render(str(path), scene=scene)
    img = np.asarray(Image.open(path).convert("RGB"))
    if img.shape[:2] != (y1 - y0, x1 - x0):
        raise RuntimeError(f"{path}: reference crop is {img.shape[1]}x{img.shape[0]}, expected {x1 - x0}x{y1 - y0}")
    return img


def _bench_scenes(out: Path, count: int) -> list[dict]:
    """``count`` different plan scenes: the first with distractors, then damaged ones, then any."""
    specs = _bench_plan(out)
    chosen = [next((s for s in specs if s["distractors"]), specs[0])]
    for s in [s for s in specs if s["target"]["damage"]] + specs:
        if len(chosen) < count and all(s["index"] != c["index"] for c in chosen):
            chosen.append(s)
    return chosen


def bench_render(out: Path, samples: int = 128, fast_samples: int = 32, fast_threshold: float = 0.05,
                 ref_samples: int = 1024, scenes: int = 2, width: int = 1080, height: int = 720) -> None:
    """Fast vs paper setting at 1080x720 on ``scenes`` scenes: wall time split, time ratio, and PSNR of
    both against an independent reference (``ref_samples`` samples, another Cycles seed, no denoiser)
    rendered over the target's region of the same frame."""
    from PIL import Image

    from parcel3d.bl.render import render_spec

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "render"
    t_start = time.perf_counter()
    settings = (("paper", f"paper: {samples} samples", samples, 0.0, False),
                ("fast", f"fast: adaptive {fast_threshold:g}, <= {fast_samples} samples, OIDN", fast_samples,
                 fast_threshold, True))
    results = []
    for base in _bench_scenes(out, scenes):
        row = {"scene": base["scene_id"], "model": base["target"]["model"], "damaged": bool(base["target"]["damage"]),
               "env": base["environment"].get("asset", "procedural sky"), "settings": {}}
        images = {}
        for key, label, n, thr, dn in settings:
            spec = _bench_spec(out, width, height, n, thr, dn, spec=base)
            t0 = time.perf_counter()
            folder = out / key / base["scene_id"]
            rec, timings = render_spec(spec, out / "plan", folder=folder)
            wall = time.perf_counter() - t0
            images[key] = np.asarray(Image.open(folder / layout.RGB).convert("RGB"))
            row["settings"][key] = {"label": label, "wall": wall, "timings": timings}
            print(f"  {base['scene_id']} {label}: {wall:.1f} s", flush=True)
            if key == "paper":
                x0, y0, x1, y1 = rec["annotations"][0]["bbox2D_tight"]
        mx, my = REFERENCE_MARGIN * (x1 - x0), REFERENCE_MARGIN * (y1 - y0)
        region = (max(0, int(x0 - mx)), max(0, int(y0 - my)), min(width, int(np.ceil(x1 + mx))),
                  min(height, int(np.ceil(y1 + my))))
        ref_spec = _bench_spec(out, width, height, ref_samples, 0.0, False, spec=base,
                               seed=int(base["render"]["seed"]) + REFERENCE_SEED_OFFSET)
        t0 = time.perf_counter()
        ref = _reference_crop(ref_spec, out / "plan", region, out / "reference" / base["scene_id"])
        row["ref_wall"] = time.perf_counter() - t0
        row["region"] = region
        crop = lambda img: img[region[1]:region[3], region[0]:region[2]]  # noqa: E731
        for key in images:
            row["settings"][key]["psnr"] = psnr_8bit(crop(images[key]), ref)
        # the reference's own noise: paper and reference are independent unbiased estimates, so
        # MSE(paper, ref) = v/samples + v/ref_samples and the reference alone holds v/ref_samples of it
        share = (1 / ref_samples) / (1 / samples + 1 / ref_samples)
        row["ref_floor"] = row["settings"]["paper"]["psnr"] - 10 * np.log10(share)
        results.append(row)
    total = time.perf_counter() - t_start
    print()
    env = SHARED_HDRI.name if SHARED_HDRI.is_file() else "procedural sky (no ../shared/hdri)"
    print(f"== bench: render ({width}x{height}, Cycles CPU, {os.cpu_count() or 1} cores; grounded preset, {env}; "
          f"sensor noise off) ==")
    print(f"{'scene':<14} {'setting':<42} {'wall s':>7} {'build':>6} {'render':>7} {'write':>6} {'annot.':>6} "
          f"{'not Cycles':>10} {'PSNR dB':>8}")
    for row in results:
        for key, s_ in row["settings"].items():
            t = s_["timings"]
            print(f"{row['scene']:<14} {s_['label']:<42} {s_['wall']:7.1f} {t['build']:6.2f} {t['render']:7.1f} "
                  f"{t['write']:6.2f} {t['annotate']:6.2f} {100 * (s_['wall'] - t['render']) / s_['wall']:9.1f}% "
                  f"{s_['psnr']:8.2f}")
    for row in results:
        paper, fast = row["settings"]["paper"], row["settings"]["fast"]
        x0, y0, x1, y1 = row["region"]
        print(f"{row['scene']} ({row['model']}{', damaged' if row['damaged'] else ''}; {row['env']}): fast is "
              f"{paper['wall'] / fast['wall']:.2f}x faster; PSNR over the target's region {x1 - x0}x{y1 - y0} vs "
              f"{ref_samples} samples (seed +{REFERENCE_SEED_OFFSET}, {row['ref_wall']:.0f} s): fast "
              f"{fast['psnr']:.2f} dB, paper {paper['psnr']:.2f} dB; the reference's own noise ~{row['ref_floor']:.1f} dB")
    print("goal: everything that is not Cycles' own render time <= 5% of the image's wall time")
    print(f"bench render took {total / 60:.1f} min")


def _tiny_specs(out: Path, per_group: int, width: int, height: int, samples: int) -> Path:
    """The spec file of a plan of the demo recipe at another size (renders read its assets)."""
    from parcel3d.core.layout import SCENES_JSONL

    from ..stages.plan import run_plan

    recipe = load_recipe(DEFAULT_MANIFEST, [f"scenes.per_group={per_group}", f"render.width={width}",
                                                f"render.height={height}", f"render.samples={samples}"])
    run_plan(recipe, out, 2)
    return out / SCENES_JSONL


def bench_farm(out: Path) -> None:
    """(a) 2 workers vs 1 at equal total threads, (b) persistent vs one process per scene, (c) RSS growth."""
    import subprocess
    import sys

    from ..paths import REPO_ROOT
    from ..render.pool import run_local

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "farm"
    shutil.rmtree(out, ignore_errors=True)
    # (a) throughput at equal total threads
    specs_a = _tiny_specs(out / "a_plan", 2, 540, 360, 16)
    todo = [(f"{specs_a}:{i + 1}", l) for i, l in enumerate(specs_a.read_text().splitlines())]
    scenes_a = len(todo)
    release_a = out / "a_plan"
    one = run_local(todo, release_a, workers=1, scenes=out / "a1")
    two = run_local(todo, release_a, workers=2, scenes=out / "a2")
    ratio = one["elapsed_s"] / two["elapsed_s"]
    # (b) per-scene overhead: persistent worker vs a fresh process per scene (tiny renders)
    specs_b = _tiny_specs(out / "b_plan", 2, 64, 48, 1)
    lines = specs_b.read_text().splitlines()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "farm", "worker", "--specs", str(specs_b), "--out", str(out / "b_plan"),
                    "--scenes", str(out / "b1")], cwd=REPO_ROOT, capture_output=True, check=True)
    persistent = (time.perf_counter() - t0) / len(lines)
    t0 = time.perf_counter()
    for i, line in enumerate(lines):
        single = out / "b2_specs" / f"{i}.jsonl"
        single.parent.mkdir(parents=True, exist_ok=True)
        single.write_text(line + "\n")
        subprocess.run([sys.executable, "-m", "farm", "worker", "--specs", str(single), "--out", str(out / "b_plan"),
                        "--scenes", str(out / "b2")], cwd=REPO_ROOT, capture_output=True, check=True)
    naive = (time.perf_counter() - t0) / len(lines)
    # (c) memory over 200 consecutive scenes in one worker
    specs_c = _tiny_specs(out / "c_plan", 34, 64, 48, 1)
    todo = [(f"{specs_c}:{i + 1}", l) for i, l in enumerate(specs_c.read_text().splitlines())][:200]
    many = run_local(todo, out / "c_plan", workers=1, scenes=out / "c")
    rss = [r for r in many["rss_mib"] if r]
    base = rss[min(9, len(rss) - 1)]
    growth = 100 * (rss[-1] - base) / base
    print()
    print(f"== bench: farm ({os.cpu_count()} cores) ==")
    print(f"(a) 2 workers x {two['threads_per_worker']} threads vs 1 worker x {one['threads_per_worker']} threads, "
          f"{scenes_a} scenes at 540x360, 16 samples: "
          f"{one['elapsed_s']:.1f} s vs {two['elapsed_s']:.1f} s -> throughput ratio {ratio:.2f} (goal >= 1.8)")
    print(f"(b) per scene at 64x48, 1 sample: persistent worker {persistent:.2f} s, one process per scene "
          f"{naive:.2f} s -> {naive / persistent:.1f}x")
    print(f"(c) worker RSS over {len(rss)} consecutive scenes: {base:.0f} MiB after 10, {rss[-1]:.0f} MiB at the end "
          f"-> growth {growth:+.1f}% (goal <= 5%)")


def bench_damage(out: Path, count: int = 24) -> None:
    """Seconds per damaged model at the default resolution and the first-try success rate."""
    from ..stages.damage import run_damage
    from ..stages.plan import run_plan

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "damage"
    recipe = load_recipe(DEFAULT_MANIFEST, ["scenes.per_group=1", "scenes.damaged_fraction=0"])
    plan = out / "plan"
    if not (plan / layout.CATALOG).is_file():
        run_plan(recipe, plan, 2)
    results = out / "damaged"
    shutil.rmtree(results, ignore_errors=True)
    t0 = time.perf_counter()
    summary = run_damage(plan / layout.CATALOG, plan / layout.SCALED, results, "paper", count,
                         int(recipe.seed), recipe, workers=2)
    wall = time.perf_counter() - t0
    built = summary["built"]
    print()
    print(f"== bench: damage ({os.cpu_count()} cores, preset paper, default resolution) ==")
    print(f"drops          {count} models, {built} built, {len(summary['failed'])} failed")
    if built:
        secs = np.asarray(summary["seconds"])
        print(f"per model      {secs.mean():.2f} s mean, {secs.max():.2f} s max (all tries, one process)  goal: <= 10 s")
        print(f"throughput     {wall / built:.2f} s wall per model with 2 workers")
    print(f"first try      {summary['first_try']} of {count} = {100 * summary['first_try'] / count:.0f}%  goal: >= 80%")


def bench_look(out: Path, boards: int = 3, decals: int = 8) -> None:
    """Seconds per baked 1024x1024 board and per decal composited into a real parcel's texture."""
    from parcel3d.core.look.decals import place
    from parcel3d.core.io.objio import read_obj
    from parcel3d.core.look.parcel import read_rgba
    from parcel3d.core.scenes.sampling import target_assets
    from parcel3d.core.look.surface_texture import Decal, face_extents, paint

    from ..stages.plan import run_plan
    from ..stages.textures import run_textures

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "look"
    recipe = load_recipe(DEFAULT_MANIFEST, ["scenes.per_group=1", "scenes.damaged_fraction=0",
                                                "textures.count=0", "decals.shipping_p=0", "decals.logos=[0,0]",
                                                "decals.fragile_p=0"])
    plan = out / "plan"
    run_plan(recipe, plan, 2)
    from parcel3d.core.assets.registry import Registry

    asset = target_assets(Registry.load(plan))[0]
    mesh = read_obj(asset.mesh)
    label_dir = out / "labels"
    from parcel3d.core.look.labels import write_label_set

    write_label_set(label_dir, 0)
    art = read_rgba(str(label_dir / "shipping" / "000.png"))
    shutil.rmtree(out / "boards", ignore_errors=True)
    # one process, all cores: the figure a single board costs
    summary = run_textures(out / "boards", boards, 0, 1024, int(recipe.textures.samples),
                           recipe.textures.presets, workers=1)
    board = read_rgba(str(out / "boards" / "board_0000.png"))[..., :3]
    rng = np.random.default_rng(0)
    placed = []
    while len(placed) < decals:
        w, h = face_extents(asset.extents, "+x")
        rect = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
        p = place(rng, rect, 2 / 3, scale_range=(0.3, 0.6))
        if p is not None:
            placed.append(Decal("+x", p, art))
    args = (mesh.vertices, mesh.faces, mesh.uvs, mesh.face_uvs, asset.obb, asset.extents, (1024, 1024))
    timings = {}
    for label, kw in (("cardboard, no decal", {"decals": []}), (f"cardboard, {decals} decals", {"decals": placed})):
        runs = []
        for _ in range(3):  # the fastest of three: decals cost little next to the paint itself
            t0 = time.perf_counter()
            paint(*args, cardboard=board, tile_m=0.6, **kw)
            runs.append(time.perf_counter() - t0)
        timings[label] = min(runs)
    base, with_decals = timings.values()
    print()
    print(f"== bench: cardboard look ({os.cpu_count()} cores) ==")
    secs = np.asarray(summary["seconds"])
    print(f"bake 1024x1024   {secs.mean():.2f} s per board (mean of {len(secs)}, {recipe.textures.samples} "
          f"samples, one process); 230 boards ~ {230 * secs.mean() / 60:.1f} min")
    print(f"paint 1024x1024  {base:.2f} s for {asset.model} ({len(mesh.faces)} faces): cardboard + fill")
    print(f"per decal        {(with_decals - base) / decals * 1000:.0f} ms ({decals} shipping labels on one face)")


def _write_8k_map(path: Path, width: int = 8192, height: int = 4096) -> Path:
    """A synthetic HDR panorama (Blender's RLE .hdr writer): sky gradient, a sun, stripes; made once."""
    import bpy

    if path.is_file():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    y = np.linspace(0.0, 1.0, height, dtype=np.float32)[:, None]   # 0 = top row
    x = np.linspace(0.0, 1.0, width, dtype=np.float32)[None, :]
    rgba = np.empty((height, width, 4), np.float32)
    rgba[..., 0] = 0.3 + 0.5 * y + 0.1 * np.sin(x * 200.0)
    rgba[..., 1] = 0.4 + 0.3 * y + 0.1 * np.sin(x * 131.0 + y * 50.0)
    rgba[..., 2] = 0.9 - 0.6 * y
    rgba[..., 3] = 1.0
    sun = (np.hypot((x - 0.3) * 2, y - 0.25) < 0.01)
    rgba[..., :3] += 500.0 * sun[..., None]
    img = bpy.data.images.new("bench_8k", width, height, float_buffer=True, alpha=False)
    img.pixels.foreach_set(rgba[::-1].ravel())  # Blender rows go bottom-up
    del rgba
    tmp = path.with_name(f".{path.name}.partial.hdr")
    img.filepath_raw, img.file_format = str(tmp), "HDR"
    img.save()
    bpy.data.images.remove(img)
    tmp.replace(path)
    return path


def bench_envmap(out: Path, width: int = 8192) -> None:
    """Memory and time of an 8k environment map in one worker: first scene (decode) vs later ones (cached)."""
    import gc
    import json as _json

    from parcel3d.bl import scene as bl_scene
    from parcel3d.bl.render import render_spec
    from parcel3d.core.envmaps.panorama import read_panorama
    from parcel3d.core.scenes.spec import with_hash

    from ..render.worker import rss_mib
    from ..stages.plan import run_plan

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "envmap"
    path = _write_8k_map(out / f"synthetic_{width // 1024}k.hdr", width, width // 2)
    recipe = load_recipe(DEFAULT_MANIFEST, ["scenes.per_group=1", "scenes.damaged_fraction=0", "textures.count=0",
                                                "decals.shipping_p=0", "decals.logos=[0,0]", "decals.fragile_p=0",
                                                "render.width=160", "render.height=120", "render.samples=1",
                                                f'assets.hdri=["{path}"]', 'assets.shared_across_splits=["envmaps"]'])
    specs_path = out / "plan" / layout.SCENES_JSONL
    if not specs_path.is_file() or not specs_path.read_text().strip():
        build_sample_pack(DEFAULT_MANIFEST.parent / "out" / "sample_pack", quiet=True)  # the manifest's GSO root
        run_plan(recipe, out / "plan", 2)
    base = _json.loads(specs_path.read_text().splitlines()[0])
    mapped = with_hash({**base, "render": {**base["render"], "denoise": False, "adaptive_threshold": 0.0}})
    env_id = mapped["environment"]["asset"]
    sky = with_hash({**mapped, "assets": {k: v for k, v in mapped["assets"].items() if k != env_id},
                     "environment": {"kind": "procedural", "sun_elevation_deg": 45.0, "sun_azimuth_deg": 30.0,
                                     "strength": 1.0, "rotation_deg": 0.0}})
    release = out / "plan"
    scenes = out / "scenes"
    rows = []
    render_spec(sky, release, folder=scenes / "warm-up")  # warm-up: a worker that has rendered a scene
    gc.collect()
    before = rss_mib()
    for n, (label, spec) in enumerate((("1st scene with the map (decodes it)", mapped),
                                       ("2nd scene, same map (cached)", mapped), ("3rd scene, same map (cached)", mapped),
                                       ("procedural sky (map stays cached)", sky))):
        t0 = time.perf_counter()
        _, timings = render_spec(spec, release, folder=scenes / str(n))
        rows.append((label, time.perf_counter() - t0, timings["build"], timings["render"], rss_mib()))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    cached = bl_scene.cached_envmaps()
    bl_scene._hard_reset()
    gc.collect()
    after_reset = rss_mib()
    t0 = time.perf_counter()
    pixels = read_panorama(path)
    read_s = time.perf_counter() - t0
    with_array = rss_mib()
    del pixels
    print()
    print(f"== bench: environment map {width}x{width // 2} ({path.stat().st_size / 2**20:.0f} MiB RLE .hdr) in one "
          f"worker, scenes at 160x120, 1 sample ({os.cpu_count()} cores) ==")
    print(f"worker RSS after a warm-up scene: {before:.0f} MiB")
    print(f"{'scene':<38} {'wall s':>7} {'build s':>8} {'render s':>9} {'RSS MiB':>8} {'vs before':>10}")
    for label, wall, build, render, rss in rows:
        print(f"{label:<38} {wall:7.2f} {build:8.2f} {render:9.2f} {rss:8.0f} {rss - before:+10.0f}")
    print(f"peak RSS {peak:.0f} MiB; maps kept loaded: {len(cached)} (budget PARCEL3D_ENVMAP_CACHE_MIB = "
          f"{bl_scene.envmap_cache_mib():.0f} MiB); after a factory reset {after_reset:.0f} MiB")
    print(f"core.envmaps.panorama.read_panorama (pure numpy, outside Blender): {read_s:.1f} s, "
          f"+{with_array - after_reset:.0f} MiB for the (h, w, 3) float32 array")
