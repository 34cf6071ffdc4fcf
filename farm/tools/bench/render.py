"""``make bench``: render time and quality of the paper's setting and the fast profile, at the paper's
1080x720 and the demo's 540x360."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.analysis.image_metrics import psnr_8bit


from .common import _bench_spec, SHARED_HDRI, REFERENCE_SEED_OFFSET, REFERENCE_MARGIN, _reference_crop, _bench_scenes


#: (width, height) of the bench: the paper's size, then the demo's
SIZES = ((1080, 720), (540, 360))


def bench_render(out: Path, sizes=SIZES, **kwargs) -> None:
    """:func:`bench_render_size` at every size of ``sizes``."""
    for width, height in sizes:
        bench_render_size(out, width=width, height=height, **kwargs)


def bench_render_size(out: Path, samples: int = 128, fast_samples: int = 32, fast_threshold: float = 0.05,
                      ref_samples: int = 1024, scenes: int = 2, width: int = 1080, height: int = 720) -> None:
    """Fast vs paper setting at one size on ``scenes`` scenes: wall time split, time ratio, and PSNR of
    both against an independent reference (``ref_samples`` samples, another Cycles seed, no denoiser)
    rendered over the target's region of the same frame."""
    from PIL import Image

    from parcel3d.bl.render import render_spec

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "render"  # the plan, shared by the sizes
    sized = out / f"{width}x{height}"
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
            folder = sized / key / base["scene_id"]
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
        ref = _reference_crop(ref_spec, out / "plan", region, sized / "reference" / base["scene_id"])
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
    print("goal: fast >= 4x faster than paper at a PSNR no lower, at every size; everything that is not Cycles' "
          "own render time <= 5% of the image's wall time at 1080x720")
    print(f"bench render took {total / 60:.1f} min")
