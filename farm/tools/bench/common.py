"""What the benchmarks share: synthetic inputs, planned bench scenes, peak memory."""

from __future__ import annotations

import os
import resource
import shutil
import zipfile
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.config.manifest import load_recipe

from ...paths import DEMO_RECIPE, REPO_ROOT
from ..samplepack import build_sample_pack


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


def _bench_plan(out: Path) -> list[dict]:
    """The grounded-preset demo plan (2 scenes per group) with the shared HDRI when present."""
    import json as _json

    from ...stages.plan import run_plan

    overrides = ["scenes.per_group=2", "scenes.preset=grounded"]
    if SHARED_HDRI.is_file():  # a real environment makes the benchmark scene realistic (one map: shared)
        overrides += [f'assets.hdri=["{SHARED_HDRI}"]', 'assets.shared_across_splits=["envmaps"]']
    recipe = load_recipe(DEMO_RECIPE, overrides)
    specs_path = out / "plan" / layout.SCENES_JSONL
    if not specs_path.is_file() or not specs_path.read_text().strip():
        build_sample_pack(REPO_ROOT / "out" / "sample_pack", quiet=True)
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


SHARED_HDRI = REPO_ROOT.parent / "shared" / "hdri" / "venice_sunset_1k.hdr"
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


def _tiny_specs(out: Path, per_group: int, width: int, height: int, samples: int) -> Path:
    """The spec file of a plan of the demo recipe at another size (renders read its assets)."""
    from parcel3d.core.layout import SCENES_JSONL

    from ...stages.plan import run_plan

    recipe = load_recipe(DEMO_RECIPE, [f"scenes.per_group={per_group}", f"render.width={width}",
                                                f"render.height={height}", f"render.samples={samples}"])
    run_plan(recipe, out, 2)
    return out / SCENES_JSONL
