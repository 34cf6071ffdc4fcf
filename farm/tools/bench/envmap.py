"""``make bench``: a large environment map in one worker (decode once, keep it loaded)."""

from __future__ import annotations

import os
import resource
import time
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.config.manifest import load_recipe

from ...paths import DEMO_RECIPE, REPO_ROOT
from ..samplepack import build_sample_pack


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

    from ...render.worker import rss_mib
    from ...stages.plan import run_plan

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "envmap"
    path = _write_8k_map(out / f"synthetic_{width // 1024}k.hdr", width, width // 2)
    recipe = load_recipe(DEMO_RECIPE, ["scenes.per_group=1", "scenes.damaged_fraction=0", "textures.count=0",
                                                "decals.shipping_p=0", "decals.logos=[0,0]", "decals.fragile_p=0",
                                                "render.width=160", "render.height=120", "render.samples=1",
                                                f'assets.hdri=["{path}"]', 'assets.shared_across_splits=["envmaps"]'])
    specs_path = out / "plan" / layout.SCENES_JSONL
    if not specs_path.is_file() or not specs_path.read_text().strip():
        build_sample_pack(REPO_ROOT / "out" / "sample_pack", quiet=True)  # the manifest's GSO root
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
