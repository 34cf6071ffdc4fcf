"""``make bench``: the browse page at scale: page weight and load time at 1,300 and 13,000 scenes.

Nothing is rendered: the scenes' records (split, category, damage, visibility, env map, resting face,
model) are fabricated in numpy with a fixed seed and turned into the page's data by the functions
``farm browse`` uses (``_row``, the index dictionaries, ``write_page``); one synthetic thumbnail is
hard-linked for every scene. The page is then opened from ``file://`` in the system's headless
Chromium (Playwright) and timed until the grid is interactive (app.js's ``P3D_READY_MS``: scripts
parsed, rows decoded, filters built, first screen of tiles laid out), median of a few loads; also
how long one filter change takes over all scenes.
"""

from __future__ import annotations

import os
import shutil
import statistics
import time
from pathlib import Path

import numpy as np

SIZES = (1_300, 13_000)
LOADS = 5
#: Goals printed beside the figures.
GOAL_LOAD_MS = 1000.0
GOAL_WEIGHT_MB = 5.0

_FACES = ("+x", "-x", "+y", "-y", "+z", "-z")
_PRESETS = ("paper", "corner_drop", "flat_crush", "soft_mailer")
_ENVS = tuple(f"room_{k:02d}_{t}" for k in range(6) for t in ("day", "night"))


def fabricate(n: int, seed: int = 0) -> list[dict]:
    """``n`` fabricated scenes in the shape ``farm.browse.reading.read_scenes`` gives (plus a spec summary)."""
    rng = np.random.default_rng(seed)
    splits = rng.choice(["train", "validation", "test"], size=n, p=[0.8, 0.1, 0.1])
    damaged = rng.random(n) < 0.3
    vis = np.where(rng.random(n) < 0.6, 1.0, rng.uniform(0.3, 1.0, n))
    faces, presets = rng.integers(0, 6, n), rng.integers(0, 4, n)
    envs, rests, models = rng.integers(0, len(_ENVS), n), rng.integers(0, 6, n), rng.integers(0, 300, n)
    scenes = []
    for i in range(n):
        split = str(splits[i])
        ann = {"scene_id": f"{split}_{i:06d}", "category_id": int(damaged[i]), "visibility": float(vis[i]),
               "source_model": f"Model_{models[i]:03d}_Box",
               "damage": {"impact_face": _FACES[faces[i]], "preset": _PRESETS[presets[i]]} if damaged[i] else None}
        scenes.append({"scene_id": ann["scene_id"], "split": split, "annotation": ann,
                       "image": {"id": i + 1, "width": 1080, "height": 720},
                       "spec": {"env": _ENVS[envs[i]], "resting": {"face": _FACES[rests[i]], "size": "largest"}}})
    return scenes


def _synthetic_page(folder: Path, n: int) -> tuple[Path, dict[str, int]]:
    """A browse folder of ``n`` fabricated scenes; (index.html, bytes by part)."""
    from PIL import Image

    from ...browse import files, overlays, page_data

    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    y, x = np.mgrid[0:720, 0:1080]
    picture = np.stack([(x * 255 // 1080), (y * 255 // 720), np.full_like(x, 120)], -1).astype(np.uint8)
    thumb, (tw, th) = overlays.thumbnail(Image.fromarray(picture), files.THUMB_WIDTH)
    source = folder / "thumb-source.jpg"
    source.write_bytes(thumb)
    (folder / files.THUMBS_DIR).mkdir()
    scenes = fabricate(n)
    dicts, rows = page_data._Dicts(), []
    for s in scenes:
        os.link(source, folder / files.THUMBS_DIR / f"{s['scene_id']}.jpg")
        rows.append(page_data._row(s, {"missing": [], "thumb": [tw, th]}, dicts))
    values, rows = dicts.sorted(rows)
    index = page_data._index_doc(folder, folder, values, rows, [], {"1080x720": n})
    names = page_data.write_page(folder, index, rows)
    weight = {"data": sum((folder / f).stat().st_size for f in names if f.startswith(files.DATA_DIR + "/")),
              "page": sum((folder / f).stat().st_size for f in files.STATIC_FILES)}
    weight["thumbnail"] = len(thumb)
    return folder / files.INDEX_HTML, weight


def _measure(index: Path) -> dict[str, float]:
    """Median load-to-interactive (ms) over LOADS loads, a filter change (ms), tiles in the DOM."""
    from playwright.sync_api import sync_playwright

    from ...browse import headless

    with sync_playwright() as pw:
        browser = headless.launch(pw)
        try:
            loads, walls, errors = [], [], []
            for _ in range(LOADS):
                page = browser.new_page(viewport={"width": 1400, "height": 900})
                page.on("pageerror", lambda e: errors.append(str(e)))
                t0 = time.perf_counter()
                page.goto(index.resolve().as_uri())
                page.wait_for_selector("body[data-ready=grid]")
                walls.append((time.perf_counter() - t0) * 1000)
                loads.append(page.evaluate("window.P3D_READY_MS"))
                tiles = page.locator("#grid .tile").count()
                filter_ms = page.evaluate("""() => {
                    const t0 = performance.now();
                    const s = document.getElementById('f-cat');
                    s.value = '1';
                    s.dispatchEvent(new Event('change', {bubbles: true}));
                    return performance.now() - t0;
                }""")
                count = int(page.get_attribute("#count", "data-count"))
                page.close()
        finally:
            browser.close()
    if errors:
        raise RuntimeError(f"the page raised: {errors[0]}")
    return {"load_ms": statistics.median(loads), "wall_ms": statistics.median(walls), "filter_ms": filter_ms,
            "tiles": tiles, "damaged": count}


def bench_browse(out: Path) -> dict[int, dict]:
    """Print the browse page's weight and load time at 1,300 and 13,000 fabricated scenes."""
    from ...browse import headless

    out = Path(out) / "browse"
    why = headless.missing()
    print("browse bench: fabricated records (numpy, fixed seed; nothing rendered), one thumbnail hard-linked "
          "for every scene;\n  load = file:// in headless Chromium until the grid is interactive "
          f"(median of {LOADS}); weight = data/*.js + index.html + app.js + style.css")
    if why:
        print(f"  load times not measured: {why}")
    results = {}
    for n in SIZES:
        index, weight = _synthetic_page(out / f"n{n}", n)
        total = weight["data"] + weight["page"]
        row = {"scenes": n, "weight_bytes": total, "data_bytes": weight["data"], "page_bytes": weight["page"],
               "thumbnail_bytes": weight["thumbnail"]}
        if not why:
            row.update(_measure(index))
        results[n] = row
        line = (f"  {n:>6} scenes  page weight {total / 1e6:6.2f} MB (data {weight['data'] / 1e6:.2f} MB, "
                f"page {weight['page'] / 1e3:.1f} kB; + {weight['thumbnail'] / 1e3:.1f} kB per thumbnail shown)")
        if not why:
            line += (f"  interactive {row['load_ms']:6.0f} ms (goto..ready {row['wall_ms']:.0f} ms)  "
                     f"filter {row['filter_ms']:.1f} ms  tiles in the DOM {row['tiles']}")
        print(line)
    small, big = results[SIZES[0]], results[SIZES[-1]]
    growth = f"  growth x{SIZES[-1] // SIZES[0]}: weight x{big['weight_bytes'] / small['weight_bytes']:.1f}"
    if not why:
        growth += f", interactive x{big['load_ms'] / max(small['load_ms'], 1e-9):.1f}"
    print(growth)
    goal = f"  goals at {SIZES[-1]:,}: weight < {GOAL_WEIGHT_MB:g} MB ({big['weight_bytes'] / 1e6:.2f})"
    if not why:
        goal += f", interactive < {GOAL_LOAD_MS:.0f} ms ({big['load_ms']:.0f})"
    print(goal)
    return results
