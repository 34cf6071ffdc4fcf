"""``make bench``: the authored env maps' samples against quality (what ``make demo``'s 2 samples cost).

For a day and a night room at 1024x512 (the demo's size): seconds per map and PSNR against a
64-sample render with another noise seed, both tone-mapped to 8 bits, at 1, 2 and 4 samples + OIDN;
and the high-frequency energy (mean |Laplacian|) of the floor the parcels stand before, relative to
the reference: above 1 is residual noise, below 1 the denoiser's blur.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from parcel3d.core.analysis.image_metrics import psnr_8bit
from parcel3d.core.io import exr

ROOMS = ("loading_dock", "living_room_night")
SAMPLES = (1, 2, 4)
REFERENCE_SAMPLES = 64


def _tone_mapped(path: Path) -> np.ndarray:
    ch = exr.read_channels(path)
    rgb = (ch["RGBA"][..., :3] if "RGBA" in ch else np.dstack([ch[c] for c in ("R", "G", "B")])).astype(np.float64)
    return np.rint(255 * np.clip(rgb / (1 + rgb), 0, 1) ** (1 / 2.2))


def _high_frequency(img: np.ndarray) -> float:
    g = img.mean(axis=2)
    g = g[int(0.6 * len(g)):]  # the floor below the horizon: what a parcel seen from above stands before
    return float(np.abs(4 * g[1:-1, 1:-1] - g[:-2, 1:-1] - g[2:, 1:-1] - g[1:-1, :-2] - g[1:-1, 2:]).mean())


def bench_rooms(out: Path, size=(1024, 512)) -> list[dict]:
    from parcel3d.bl.envmaps import render_envmap

    folder = Path(out) / "rooms"
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    print(f"bench rooms: authored env maps at {size[0]}x{size[1]}, OIDN; reference {REFERENCE_SAMPLES} samples "
          "with another noise seed")
    print(f"  {'room':<20} {'samples':>7} {'s/map':>7} {'PSNR dB':>8} {'floor HF':>9}")
    for room in ROOMS:
        ref_path = folder / f"{room}_ref_{size[0]}x{size[1]}.exr"
        if not ref_path.is_file():  # the slow part, made once per scratch folder
            render_envmap(room, ref_path, size=size, samples=REFERENCE_SAMPLES, noise_seed=7)
        ref = _tone_mapped(ref_path)
        for samples in SAMPLES:
            t0 = time.perf_counter()
            path = render_envmap(room, folder / f"{room}_{samples}.exr", size=size, samples=samples)
            seconds = time.perf_counter() - t0
            img = _tone_mapped(path)
            row = {"room": room, "samples": samples, "seconds": round(seconds, 2), "psnr": round(psnr_8bit(img, ref), 2),
                   "floor_hf": round(_high_frequency(img) / _high_frequency(ref), 3)}
            rows.append(row)
            print(f"  {room:<20} {samples:>7} {seconds:>7.1f} {row['psnr']:>8.2f} {row['floor_hf']:>9.3f}")
    return rows
