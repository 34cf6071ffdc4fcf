"""Render a scene spec with Cycles and write every per-scene output (via core.scenes.outputs)."""

from __future__ import annotations

import functools
import shutil
import time
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path

import bpy
import numpy as np

from ..core.io import exr
from ..core.io.atomic import clear_stale_temps, replace_dir, temp_suffix
from ..core.errors import Parcel3DError
from ..core.layout import RGB, scene_dir_rel
from ..core.assets.registry import Registry
from ..core.scenes.outputs import finalize_rgb, finish_scene, write_complete_marker
from ..core.assets.spec_files import resolve
from . import devices
from .compat import OBJECT_INDEX_PASS, pass_channel, set_output_format
from .scene import FULL_LAYER, TARGET_LAYER, build_scene, new_scene, remove_scene


#: The render's 8-bit pixels before rgb.png is encoded from them (:func:`finalize_rgb`): uncompressed,
#: so neither side spends time on a compression nobody keeps.
RAW_RGB = ".rgb.bmp"
INCOMPLETE = "incomplete or missing (no space left on the disk, or larger than the system lets a file be?)"


def _save_passes(folder: Path, scene: bpy.types.Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Write the render's display pixels to ``RAW_RGB``; return (full ids, target-alone ids, depth), top row first."""
    result = bpy.data.images["Render Result"]
    settings = scene.render.image_settings
    set_output_format(settings, "BMP", "IMAGE")
    settings.color_mode = "RGB"
    raw = folder / RAW_RGB
    raw.unlink(missing_ok=True)  # an occlusion re-render's: never read the last render's pixels
    result.save_render(str(raw), scene=scene)
    set_output_format(settings, "OPEN_EXR_MULTILAYER", "MULTI_LAYER_IMAGE")
    settings.color_depth = "32"
    settings.exr_codec = "NONE"  # read back at once and deleted: compressing it costs more than it saves
    passes = folder / ".passes.exr"
    result.save_render(str(passes), scene=scene)
    try:
        ch = exr.read_channels(passes)
    finally:
        passes.unlink(missing_ok=True)
    # Blender does not say when a write fails: a full disk truncates its files
    width, height = scene.render.resolution_x, scene.render.resolution_y
    if not ch:
        raise Parcel3DError(passes, f"Blender's output is {INCOMPLETE}")
    if not raw.is_file() or raw.stat().st_size < 3 * width * height:
        raise Parcel3DError(raw, f"Blender's output is {INCOMPLETE}")
    full = np.rint(pass_channel(ch, FULL_LAYER, OBJECT_INDEX_PASS, "X")).astype(np.int32)
    alone = np.rint(pass_channel(ch, TARGET_LAYER, OBJECT_INDEX_PASS, "X")).astype(np.int32)
    return full, alone, pass_channel(ch, FULL_LAYER, ("Depth",), "Z").astype(np.float32)


def render_spec(spec: dict, release_root: Path, in_file: bool = False, source=None, folder: Path | None = None
                ) -> tuple[dict, dict]:
    """Render ``spec`` into ``release_root/scenes/<split>/<scene_id>/``; return (record, timings).

    Output goes to a hidden temp folder renamed into place at the end, so a killed render never
    leaves a folder that looks finished. When the measured visibility is below the spec's
    limit, the distractor hiding most of the target is removed and the scene rendered again
    (recorded in the annotation), up to ``occlusion.render_resamples`` times.

    ``in_file``: build into a scene of its own beside the open file's (the GUI) instead of
    resetting the session (the farm); the pixels are the same. ``folder``: write there instead of
    the release's scene folder (the GUI's previews); the assets still come from the release.
    """
    files = resolve(spec, Registry.load(release_root), source)
    final = Path(folder) if folder is not None else Path(release_root) / scene_dir_rel(spec)
    final.parent.mkdir(parents=True, exist_ok=True)
    clear_stale_temps(final.parent, f".{final.name}.partial-")  # of killed renders of this scene, never a live one's
    tmp = final.with_name(f".{final.name}.partial-{temp_suffix()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    timings = {"build": 0.0, "render": 0.0, "write": 0.0, "annotate": 0.0}
    excluded: list[int] = []
    resamples: list[dict] = []
    target_id = spec["target"]["instance_id"]
    rgb = None  # the PNG's encoding, on a side thread: it may still write into tmp
    try:
        while True:
            t0 = time.perf_counter()
            scene = new_scene(f"{spec['scene_id']} (render)") if in_file else None
            try:
                build_scene(spec, files, exclude_distractors=tuple(excluded), scene=scene)
                scene = scene or bpy.context.scene
                t1 = time.perf_counter()
                if "FINISHED" not in bpy.ops.render.render(write_still=False, scene=scene.name):
                    raise Parcel3DError(None, f"{spec['scene_id']}: Cycles did not finish the render (cancelled)")
                t2 = time.perf_counter()
                full, alone, depth = _save_passes(tmp, scene)
            finally:
                if in_file and scene is not None:
                    remove_scene(scene)
            t3 = time.perf_counter()
            timings["build"] += t1 - t0
            timings["render"] += t2 - t1
            timings["write"] += t3 - t2
            unoccluded = int((alone == target_id).sum())
            visibility = (full == target_id).sum() / unoccluded if unoccluded else 0.0
            remaining = [d["instance_id"] for d in spec["distractors"] if d["instance_id"] not in excluded]
            if visibility >= 1.0 - spec["occlusion"]["max"] or not remaining \
                    or len(resamples) >= spec["occlusion"]["render_resamples"]:
                break
            hidden = {i: int(((alone == target_id) & (full == i)).sum()) for i in remaining}
            worst = max(sorted(hidden), key=lambda i: hidden[i])
            excluded.append(worst)
            resamples.append({"visibility": round(float(visibility), 6), "removed_instance": worst})
        t4 = time.perf_counter()
        rgb = side_work().submit(finalize_rgb, tmp / RAW_RGB, tmp / RGB, spec["effects"]["noise_sigma"],
                                 spec["seed"])
        record = finish_scene(spec, files, tmp, full, alone, depth, resamples, device=devices.current(),
                              clipped=rgb.result)
        (tmp / RAW_RGB).unlink()
        timings["annotate"] = time.perf_counter() - t4
        write_complete_marker(tmp, spec, bpy.app.version_string, devices.current())
        replace_dir(tmp, final)
    except BaseException:
        if rgb is not None:
            wait([rgb])
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return record, {k: round(v, 4) for k, v in timings.items()}


@functools.cache
def side_work() -> ThreadPoolExecutor:
    """A thread that encodes rgb.png while the main thread writes the rest of the scene's outputs:
    that part of a scene is single-threaded and the other core would idle. (Painting the texture or
    making the GT model on it while Blender builds or Cycles renders was measured too: Blender holds
    the GIL while it builds, Cycles uses every core, and the scene took as long.)"""
    return ThreadPoolExecutor(max_workers=1, thread_name_prefix="parcel3d-png")
