"""``python -m farm envmaps``: the project's authored environment maps (procedural rooms, Cycles).

Each map ``NAME.exr`` gets a sidecar ``NAME.json`` holding its key: the sha256 of its recipe
(:data:`parcel3d.core.envmaps.rooms.ROOMS`), render size and samples, the builder's source code and
the bpy version. A map is skipped only when the sidecar's key matches *and* the EXR's sha256 is
the one the sidecar recorded; anything else (no sidecar, another recipe, an edited or truncated
EXR) renders it again. Maps of ours (with a sidecar) whose name left ``ROOMS`` are removed.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import time
from importlib import metadata
from pathlib import Path

from parcel3d.core.io.hashing import sha256_file
from parcel3d.core.errors import Parcel3DError
from parcel3d.core.io.jsonfile import read_json

from ..progress import parallel_map
from ..report import error_line

DEFAULT_SIZE = (2048, 1024)
DEFAULT_SAMPLES = 4
SIDECAR_VERSION = 1


def _rooms() -> dict:
    # pure data: the parent must not import bpy before forking its render workers (they would hang)
    from parcel3d.core.envmaps.rooms import ROOMS

    return ROOMS


def code_version() -> str:
    """sha256 of the builder's source: any change to how rooms are built re-renders every map."""
    import parcel3d

    root = Path(parcel3d.__file__).parent
    h = hashlib.sha256()
    for rel in ("bl/envmaps.py", "bl/envmap_geometry.py", "bl/envmap_materials.py", "bl/compat.py", "bl/mesh.py",
                "core/envmaps/rooms.py"):
        h.update(rel.encode() + b"\0" + (root / rel).read_bytes())
    return h.hexdigest()


def _bpy_version() -> str:
    try:
        return metadata.version("bpy")
    except metadata.PackageNotFoundError:  # a real Blender runs the farm: its version is in the renders
        return "unknown"


def recipe_key(name: str, size, samples: int, code: str | None = None) -> tuple[str, dict]:
    """(sha256 key, the recipe it hashes) of map ``name``."""
    recipe = {"version": SIDECAR_VERSION, "name": name, "room": _rooms()[name], "size": list(size),
              "samples": int(samples), "code": code or code_version(), "bpy": _bpy_version()}
    return hashlib.sha256(json.dumps(recipe, sort_keys=True).encode()).hexdigest(), recipe


def is_current(out: Path, name: str, key: str) -> bool:
    """The map exists, its sidecar has ``key`` and the EXR's bytes are those the sidecar recorded."""
    exr, sidecar = out / f"{name}.exr", out / f"{name}.json"
    if not exr.is_file() or not sidecar.is_file():
        return False
    try:
        record = read_json(sidecar, "env map sidecar")
    except Parcel3DError:
        return False
    return isinstance(record, dict) and record.get("key") == key and record.get("exr_sha256") == sha256_file(exr)


def _one(name: str, *, out: str, size: tuple[int, int], samples: int, code: str, threads: int = 0) -> dict:
    from parcel3d.bl.envmaps import render_envmap
    from parcel3d.core.io.objio import write_text_atomic

    out_dir = Path(out)
    key, recipe = recipe_key(name, size, samples, code)
    if is_current(out_dir, name, key):
        return {"name": name, "status": "skipped", "seconds": 0.0}
    t0 = time.perf_counter()
    path = render_envmap(name, out_dir / f"{name}.exr", size=size, samples=samples, threads=threads)
    seconds = time.perf_counter() - t0
    record = {"key": key, "exr_sha256": sha256_file(path), "recipe": recipe, "render_seconds": round(seconds, 1)}
    write_text_atomic(out_dir / f"{name}.json", json.dumps(record, indent=1, sort_keys=True) + "\n")
    return {"name": name, "status": "rendered", "seconds": seconds}


def remove_stale(out: Path) -> list[str]:
    """Delete our maps (EXR with a sidecar of ours) whose name is no longer a recipe."""
    removed = []
    for sidecar in sorted(Path(out).glob("*.json")):
        try:
            record = read_json(sidecar, "env map sidecar")
        except Parcel3DError:
            continue
        if not isinstance(record, dict) or "key" not in record or "exr_sha256" not in record:
            continue  # not ours
        name = sidecar.stem
        if name not in _rooms():
            (out / f"{name}.exr").unlink(missing_ok=True)
            sidecar.unlink()
            removed.append(name)
    return removed


def run_envmaps(out: Path, workers: int = 1, size=DEFAULT_SIZE, samples: int = DEFAULT_SAMPLES,
                sheet: bool = False) -> list[str]:
    """Render every map of ``ROOMS`` that is not current into ``out``; return the paths of all maps.

    Each of the ``workers`` Blender processes renders with its share of the cores (one process with
    every core is the default: 12 maps at 1024x512 took 97 s so, 109 s as two processes of one thread)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    removed = remove_stale(out)
    threads = max(1, (os.cpu_count() or 1) // max(1, int(workers)))
    fn = functools.partial(_one, out=str(out), size=tuple(size), samples=samples, code=code_version(), threads=threads)
    made, errors, rendered, skipped = [], [], [], 0
    t0 = time.perf_counter()
    for name, result, err in parallel_map(fn, sorted(_rooms()), workers=workers, desc="envmaps", unit="map"):
        if err:
            errors.append(error_line(name, err))
            continue
        made.append(str(out / f"{name}.exr"))
        if result["status"] == "rendered":
            rendered.append(result["seconds"])
        else:
            skipped += 1
    wall = time.perf_counter() - t0
    per = f", {sum(rendered) / len(rendered):.0f} s per map" if rendered else ""
    print(f"envmaps: {len(made)} equirectangular EXR maps ({size[0]}x{size[1]}, {samples} samples + OIDN) in {out}: "
          f"{len(rendered)} rendered, {skipped} up to date, {wall:.0f} s{per}"
          + (f"; removed stale {', '.join(removed)}" if removed else ""))
    for e in errors:
        print(f"  {e}")
    if sheet and made:
        print(f"envmaps: contact sheet {write_contact_sheet(made, out / 'contact_sheet.png')}")
    return made


def write_contact_sheet(paths: list[str], dest: Path, width: int = 1024, columns: int = 2) -> Path:
    """The maps side by side, tone-mapped for the eye (exposure to a mid-grey mean, then sRGB), labelled."""
    import numpy as np
    from PIL import Image, ImageDraw

    from parcel3d.core.io.objio import write_bytes_atomic
    from parcel3d.core.envmaps.panorama import mean_luminance, read_panorama

    tiles = []
    for p in paths:
        img = read_panorama(p)
        step = max(1, img.shape[1] // width)
        small = img[::step, ::step]
        scale = 0.18 / max(1e-6, mean_luminance(small))
        ldr = np.clip(small * scale, 0, 1)
        srgb = np.where(ldr <= 0.0031308, 12.92 * ldr, 1.055 * ldr ** (1 / 2.4) - 0.055)
        tile = Image.fromarray((srgb * 255 + 0.5).astype(np.uint8))
        ImageDraw.Draw(tile).text((8, 6), f"{Path(p).stem}  {img.shape[1]}x{img.shape[0]}", fill=(255, 255, 0))
        tiles.append(tile)
    w, h = tiles[0].size
    rows = (len(tiles) + columns - 1) // columns
    sheet = Image.new("RGB", (columns * w, rows * h), (20, 20, 20))
    for i, tile in enumerate(tiles):
        sheet.paste(tile, ((i % columns) * w, (i // columns) * h))
    import io

    buf = io.BytesIO()
    sheet.save(buf, format="PNG")
    write_bytes_atomic(dest, buf.getvalue())
    return dest
