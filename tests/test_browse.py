"""``farm browse``: the static page of a release, built over the tiny rendered release and driven in a
real headless Chromium (Playwright for Python with the system's /usr/bin/chromium).

The browser tests skip, saying what to install, when Chromium or Playwright is absent; the build tests
(determinism, reuse, a missing image) need neither.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

pytestmark = pytest.mark.blender

REPO = Path(__file__).resolve().parents[1]
SCREENSHOTS = REPO / "out" / "screenshots"


def _copy(release: Path, dst: Path) -> Path:
    """What the page reads of a release: the merged datasets, the plan, the scene folders."""
    from parcel3d.core import layout

    dst.mkdir(parents=True)
    for p in release.glob(layout.DATASET_GLOB):
        shutil.copy2(p, dst / p.name)
    for name in (layout.SPECS, layout.SCENES):
        shutil.copytree(release / name, dst / name)
    return dst


def _datasets(release: Path) -> list[dict]:
    """Every (image, annotation) of the release, read straight from the JSON files."""
    from parcel3d.core import layout

    out = []
    for path in sorted(release.glob(layout.DATASET_GLOB)):
        doc = json.loads(path.read_text())
        anns = {a["image_id"]: a for a in doc["annotations"]}
        out += [{"split": doc["info"]["split"], "image": im, "ann": anns[im["id"]]} for im in doc["images"]]
    return sorted(out, key=lambda r: r["image"]["id"])


def _hashes(folder: Path) -> dict[str, str]:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="session")
def chromium():
    """Skip (naming what to install) unless the system Chromium and Playwright are there."""
    from farm.browse import headless

    why = headless.missing()
    if why:
        pytest.skip(why)
    return headless


@pytest.fixture(scope="module")
def built(release, tmp_path_factory):
    """A copy of the tiny release with its browse page: (release copy, index.html)."""
    from farm.browse.build import build_browser

    rel = _copy(release[0], tmp_path_factory.mktemp("browse") / "rel")
    return rel, build_browser(rel)


@pytest.fixture(scope="module")
def page(chromium, built):
    """A headless Chromium page with every console message, page error and request recorded."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = chromium.launch(pw)
        pg = browser.new_page(viewport={"width": 1280, "height": 860})
        pg.log = {"console": [], "errors": [], "failed": [], "requests": []}
        pg.on("console", lambda m: pg.log["console"].append((m.type, m.text)))
        pg.on("pageerror", lambda e: pg.log["errors"].append(str(e)))
        pg.on("requestfailed", lambda r: pg.log["failed"].append((r.url, r.failure)))
        pg.on("request", lambda r: pg.log["requests"].append(r.url))
        pg.goto(built[1].resolve().as_uri())
        pg.wait_for_selector("body[data-ready=grid]", timeout=20000)
        yield pg
        browser.close()


def _off(a, b) -> float:
    """The largest difference between two coordinate lists (pixels)."""
    return max(abs(x - y) for x, y in zip(a, b, strict=True))


def _clean_log(pg) -> None:
    errors = [t for kind, t in pg.log["console"] if kind in ("error", "warning")]
    assert not errors and not pg.log["errors"], (errors, pg.log["errors"])
    assert not pg.log["failed"], pg.log["failed"]
    assert all(u.startswith("file://") for u in pg.log["requests"]), [u for u in pg.log["requests"]
                                                                     if not u.startswith("file://")]


# --- the build ---------------------------------------------------------------------------------

def test_build_is_deterministic_and_reuses_finished_pictures(release, tmp_path, capsys):
    from parcel3d.core import layout

    from farm.browse.build import build_browser

    rel = _copy(release[0], tmp_path / "rel")
    index = build_browser(rel)
    assert index == rel / "browse" / "index.html" and index.is_file()
    first = _hashes(rel / "browse")
    thumbs = sorted((rel / "browse" / "thumbs").glob("*.jpg"))
    assert len(thumbs) == len(_datasets(rel)) == 3
    stamps = {p.name: p.stat().st_mtime_ns for p in thumbs}
    capsys.readouterr()
    build_browser(rel)  # nothing changed: every picture reused, no file rewritten
    assert "0 drawn, 3 reused" in capsys.readouterr().out
    assert {p.name: p.stat().st_mtime_ns for p in thumbs} == stamps
    assert _hashes(rel / "browse") == first
    shutil.rmtree(rel / "browse")  # from scratch: the same bytes
    build_browser(rel)
    assert _hashes(rel / "browse") == first
    # a scene finished again (its _complete.json changed): only its pictures are redrawn
    scene = _datasets(rel)[1]
    folder = rel / Path(scene["image"]["file_path"]).parent
    complete = folder / layout.COMPLETE
    complete.write_text(complete.read_text() + " ")
    stamps = {p.name: p.stat().st_mtime_ns for p in thumbs}
    capsys.readouterr()
    build_browser(rel)
    assert "1 drawn, 2 reused" in capsys.readouterr().out
    changed = {p.name for p in thumbs if p.stat().st_mtime_ns != stamps[p.name]}
    assert changed == {f"{scene['ann']['scene_id']}.jpg"}


def test_a_missing_image_is_one_warning_and_a_missing_scene(release, tmp_path, capsys):
    from parcel3d.core import layout

    from farm.browse.build import build_browser

    rel = _copy(release[0], tmp_path / "rel")
    scenes = _datasets(rel)
    gone = rel / scenes[0]["image"]["file_path"]
    build_browser(rel)  # cached first: the missing file must be noticed all the same
    gone.unlink()
    capsys.readouterr()
    build_browser(rel)
    out = capsys.readouterr()
    warnings = [line for line in out.err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and str(gone) in warnings[0] and "missing" in warnings[0], out.err
    assert "1 shown as missing" in out.out
    sid = scenes[0]["ann"]["scene_id"]
    assert not (rel / "browse" / "thumbs" / f"{sid}.jpg").exists()
    for s in scenes[1:]:
        assert (rel / "browse" / "thumbs" / f"{s['ann']['scene_id']}.jpg").is_file()
    record = (rel / "browse" / "scene" / sid / "record.js").read_text()
    view = json.loads(record[record.index("(") + 1:record.rindex(")")])
    assert view["files"]["rgb"] is None and view["missing"]["rgb"] == gone.relative_to(rel).as_posix()
    assert view["files"]["mask"] and view["files"]["depth"]  # the rest of the scene is still drawn
    assert layout.RGB in view["missing"]["rgb"]
    from farm.browse import headless

    if headless.missing():
        return
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:  # shown as missing, and nothing asks for the missing file
        browser = headless.launch(pw)
        pg = browser.new_page()
        failed, errors = [], []
        pg.on("requestfailed", lambda r: failed.append(r.url))
        pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        pg.goto((rel / "browse" / "index.html").as_uri() + "#scene=" + sid)
        pg.wait_for_selector(f"body[data-ready=scene][data-scene={sid}]")
        assert pg.is_visible("#scene-missing") and gone.relative_to(rel).as_posix() in pg.inner_text("#scene-missing")
        pg.keyboard.press("Escape")
        pg.wait_for_selector("body[data-ready=grid]")
        assert pg.get_attribute(f".tile[data-scene={sid}]", "class") == "tile missing"
        assert pg.locator("#grid img").count() == len(scenes) - 1
        browser.close()
    assert not failed and not errors, (failed, errors)


def test_cli_help_and_run(release, tmp_path, capsys):
    import argparse

    from farm.browse import cli

    parser = argparse.ArgumentParser(prog="farm")
    cli.add_parser(parser.add_subparsers(dest="command"))
    with pytest.raises(SystemExit):
        parser.parse_args(["browse", "--help"])
    text = capsys.readouterr().out
    assert "--release" in text and "index.html" in text and "Escape" in text
    rel = _copy(release[0], tmp_path / "rel")
    out = tmp_path / "elsewhere"
    assert cli.run(parser.parse_args(["browse", "--release", str(rel), "--out", str(out), "--workers", "1"])) == 0
    assert (out / "index.html").is_file() and "file://" in capsys.readouterr().out
    index = (out / "data" / "index.js").read_text()
    assert '"root":"../rel/"' in index  # the release's images through a relative path


def test_heat_map_is_the_depth_below_the_intact_box():
    """A box seen from the front, its face pushed in by 1 cm in the middle: the heat map says 1 cm there, 0 elsewhere."""
    import io

    import numpy as np
    from PIL import Image

    from farm.browse import overlays
    from parcel3d.core.geometry.cuboid_frame import corners_object

    K = np.array([[200.0, 0, 80], [0, 200.0, 60], [0, 0, 1]])
    corners = corners_object([0.2, 0.2, 0.2]) + [0.0, 0.0, 1.0]  # a 20 cm cube 1 m in front of the camera
    box = overlays.box_depth(corners, K, 160, 120)
    target = np.isfinite(box)
    assert target.sum() > 1000 and np.allclose(box[target], 0.9, atol=1e-6)  # the near face, z = 0.9
    depth = np.where(target, box, np.inf)
    dent = np.zeros_like(target)
    dent[50:70, 70:90] = True
    depth[dent] += 0.01
    png, stats = overlays.heat_overlay(depth, target, corners, K)
    assert abs(stats["max_m"] - 0.01) < 1e-5 and abs(stats["scale_m"] - 0.01) < 1e-5 and stats["outside"] == 0
    index = np.asarray(Image.open(io.BytesIO(png)))
    assert (index[dent] == 255).all() and (index[target & ~dent] == 1).all() and (index[~target] == 0).all()
    assert overlays.heat_overlay(depth, np.zeros_like(target), corners, K) is None  # no target pixel


# --- in the browser ----------------------------------------------------------------------------

def test_grid_loads_every_thumbnail_and_filters_count(page, built):
    rel, _ = built
    scenes = _datasets(rel)
    page.wait_for_function("[...document.querySelectorAll('#grid img')].every(i => i.complete)")
    thumbs = page.eval_on_selector_all("#grid img", "els => els.map(i => [i.getAttribute('src'), i.naturalWidth])")
    assert len(thumbs) == len(scenes) and all(w > 0 for _, w in thumbs), thumbs
    assert page.get_attribute("#count", "data-count") == str(len(scenes))
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / "browse_grid.png"))

    def count() -> int:
        n = int(page.get_attribute("#count", "data-count"))
        assert page.locator("#grid .tile").count() == n  # every match drawn (a small release fits)
        return n

    split = scenes[0]["split"]
    page.select_option("#f-split", split)
    expected = sum(s["split"] == split for s in scenes)
    assert 0 < expected < len(scenes)  # the tiny release has two splits: this filter changes the count
    assert count() == expected
    page.select_option("#f-split", "")
    vis = sorted(s["ann"]["visibility"] for s in scenes)
    page.fill("#f-vmin", str(vis[1]))
    assert count() == sum(s["ann"]["visibility"] >= vis[1] for s in scenes)
    page.fill("#f-vmin", "0")
    page.fill("#f-vmax", "0.5")
    assert count() == sum(s["ann"]["visibility"] <= 0.5 for s in scenes)
    page.fill("#f-vmax", "1")
    page.check("#f-occ")
    assert count() == sum(s["ann"]["visibility"] < 1 for s in scenes)
    page.uncheck("#f-occ")
    page.select_option("#f-cat", "0")
    assert count() == sum(s["ann"]["category_id"] == 0 for s in scenes)
    page.select_option("#f-cat", "1")
    assert count() == sum(s["ann"]["category_id"] == 1 for s in scenes)
    page.click("#f-reset")
    assert count() == len(scenes)
    _clean_log(page)


def test_scene_page_draws_the_record_and_keys_move(page, built):
    rel, index = built
    scenes = _datasets(rel)
    first, second = scenes[0], scenes[1]
    page.goto(index.resolve().as_uri() + "#scene=" + first["ann"]["scene_id"])
    page.wait_for_selector(f"body[data-ready=scene][data-scene={first['ann']['scene_id']}]")
    page.check("#t-proj")
    drawn = page.evaluate("window.P3D_DRAWN")
    ann = first["ann"]
    assert drawn["scene"] == ann["scene_id"]
    assert _off(drawn["proj"], ann["bbox2D_proj"]) <= 1.0, (drawn["proj"], ann["bbox2D_proj"])
    assert _off(drawn["tight"], ann["bbox2D_tight"]) <= 1.0
    corners = drawn["corners"]  # the 12 drawn edges' ends: the projected corners, around bbox2D_proj
    xs, ys = [c[0] for c in corners], [c[1] for c in corners]
    box = [min(xs), min(ys), max(xs), max(ys)]
    assert _off(box, ann["bbox2D_proj"]) <= 1.0, (box, ann["bbox2D_proj"])
    kp = [ann["keypoints"][3 * k:3 * k + 2] for k in range(8)]
    assert max(abs(c[j] - k[j]) for c, k in zip(corners, kp) for j in (0, 1)) <= 1.0
    assert len(drawn["edges"]) == 12
    assert {(e["a"], e["b"]) for e in drawn["edges"] if e["front"]} == {(1, 2), (5, 6), (1, 5), (2, 6)}  # the +x end
    # where it is on screen: the drawn rectangle, mapped back to image pixels
    on_screen = page.evaluate("""() => {
        const s = document.getElementById('stage').getBoundingClientRect();
        const r = document.getElementById('r-proj').getBoundingClientRect();
        return {s: [s.left, s.top, s.width, s.height], r: [r.left, r.top, r.right, r.bottom]};
    }""")
    sx = on_screen["s"][2] / first["image"]["width"]
    sy = on_screen["s"][3] / first["image"]["height"]
    shown = [(on_screen["r"][0] - on_screen["s"][0]) / sx, (on_screen["r"][1] - on_screen["s"][1]) / sy,
             (on_screen["r"][2] - on_screen["s"][0]) / sx, (on_screen["r"][3] - on_screen["s"][1]) / sy]
    assert _off(shown, ann["bbox2D_proj"]) <= 1.0, (shown, ann["bbox2D_proj"])
    # the image and the raster overlays load
    page.check("#t-mask")
    page.check("#t-depth")
    page.wait_for_function("['scene-img', 'ov-mask', 'ov-depth'].every(id => document.getElementById(id).complete)")
    widths = page.evaluate("['scene-img', 'ov-mask', 'ov-depth'].map(id => document.getElementById(id).naturalWidth)")
    assert widths == [first["image"]["width"]] * 3
    assert page.is_disabled("#t-heat") == (ann["category_id"] == 0)  # a heat map for damaged targets only
    fields = page.inner_text("#fields")
    assert "bbox2D_proj" in fields and ann["scene_id"] in fields and "resting.face" in fields
    page.uncheck("#t-mask")
    page.uncheck("#t-depth")
    page.screenshot(path=str(SCREENSHOTS / "browse_scene.png"))
    # keys: next, previous, back to the grid
    page.keyboard.press("ArrowRight")
    page.wait_for_selector(f"body[data-ready=scene][data-scene={second['ann']['scene_id']}]")
    assert page.evaluate("window.P3D_DRAWN.scene") == second["ann"]["scene_id"]
    page.keyboard.press("ArrowLeft")
    page.wait_for_selector(f"body[data-ready=scene][data-scene={first['ann']['scene_id']}]")
    page.keyboard.press("ArrowLeft")  # the first scene: nothing before it
    page.wait_for_timeout(100)
    assert page.get_attribute("body", "data-scene") == first["ann"]["scene_id"]
    page.keyboard.press("Escape")
    page.wait_for_selector("body[data-view=grid][data-ready=grid]")
    _clean_log(page)


# --- bad input -----------------------------------------------------------------------------------

def test_out_must_be_new_empty_or_an_earlier_browse_folder(release, tmp_path, capsys):
    """A folder of someone else's files is never cleaned or overwritten; nor is the release itself."""
    from parcel3d.core.errors import ConfigError

    from farm.browse.build import build_browser

    rel = _copy(release[0], tmp_path / "rel")
    theirs = tmp_path / "theirs"
    for name in ("thumbs/holiday.jpg", "scene/notes/todo.txt", "data/rows-007.js", "index.html", "app.js"):
        (theirs / name).parent.mkdir(parents=True, exist_ok=True)
        (theirs / name).write_text(f"mine: {name}")
    before = _hashes(theirs)
    sums = _hashes(rel)
    for out in (theirs, rel, tmp_path, theirs / "index.html", theirs / "index.html" / "sub"):
        with pytest.raises(ConfigError) as err:
            build_browser(rel, out)
        assert len(str(err.value).splitlines()) == 1 and str(err.value).startswith(str(out)), err.value
    assert _hashes(theirs) == before and _hashes(rel) == sums  # nothing written, nothing removed
    empty = tmp_path / "empty"
    empty.mkdir()
    assert build_browser(rel, empty) == empty / "index.html"
    assert json.loads((empty / "data" / "cache.json").read_text())["format"] == "parcel3d-browse"
    capsys.readouterr()
    build_browser(rel, empty)  # an earlier browse folder of ours: rebuilt
    assert "0 drawn, 3 reused" in capsys.readouterr().out
    (empty / "data" / "cache.json").unlink()  # a folder written before the marker: known by its data/index.js
    build_browser(rel, empty)
    assert json.loads((empty / "data" / "cache.json").read_text())["format"] == "parcel3d-browse"


def test_a_source_file_changed_after_the_build_is_drawn_again(release, tmp_path, capsys):
    """The cache key holds each source file's size and mtime: a truncated rgb.png is noticed and reported."""
    from farm.browse.build import build_browser

    rel = _copy(release[0], tmp_path / "rel")
    scenes = _datasets(rel)
    build_browser(rel)
    rgb = rel / scenes[1]["image"]["file_path"]
    rgb.write_bytes(rgb.read_bytes()[:200])  # truncated; _complete.json unchanged
    capsys.readouterr()
    build_browser(rel)
    out = capsys.readouterr()
    warnings = [line for line in out.err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and str(rgb) in warnings[0] and "cannot read" in warnings[0], out.err
    assert "1 drawn, 2 reused, 1 shown as missing" in out.out
    assert not (rel / "browse" / "thumbs" / f"{scenes[1]['ann']['scene_id']}.jpg").exists()


def test_malformed_records_and_cache_are_warnings_not_tracebacks(release, tmp_path, capsys):
    """Each malformed record leaves its scene out with one warning naming the file; the rest is built.
    A damaged cache.json is ignored."""
    from parcel3d.core import layout

    from farm.browse.build import build_browser

    rel = _copy(release[0], tmp_path / "rel")
    split = _datasets(rel)[0]["split"]
    path = rel / layout.dataset_name(split)
    original = json.loads(path.read_text())
    build_browser(rel)
    a = next(k for k, ann in enumerate(original["annotations"]) if ann["image_id"] == original["images"][0]["id"])
    sid = original["annotations"][a]["scene_id"]  # the scene of images[0] and annotations[a]

    def annotation(key, value):
        return lambda d: d["annotations"][a].__setitem__(key, value)

    def image(key, value):
        return lambda d: d["images"][0].__setitem__(key, value)

    def corner(value):
        return lambda d: d["annotations"][a]["bbox3D_cam"][0].__setitem__(0, value)

    cases = {"visibility": annotation("visibility", float("inf")), "bbox3D_cam[0][0]": corner(float("-inf")),
             "K": image("K", [1, 2, 3]), "bbox3D_cam": annotation("bbox3D_cam", [["a", "b", "c"]] * 8),
             "width": image("width", "wide"), "not an object": lambda d: d["images"].append(7),
             "extra": annotation("extra", float("inf"))}
    for what, change in cases.items():
        doc = json.loads(json.dumps(original))
        change(doc)
        path.write_text(json.dumps(doc).replace("Infinity", "1e400"))  # 1e400: JSON that reads as inf
        capsys.readouterr()
        build_browser(rel)
        out = capsys.readouterr()
        warnings = [line for line in out.err.splitlines() if "warning" in line]
        assert len(warnings) == 1 and warnings[0].startswith(f"browse: warning: {path}"), (what, out.err)
        assert what.split("[")[0].split()[0] in warnings[0] and "left out" in warnings[0], (what, warnings)
        if what != "not an object":
            assert "2 scenes" in out.out and "1 left out" in out.out, (what, out.out)
            assert not (rel / "browse" / "thumbs" / f"{sid}.jpg").exists()
    path.write_text(json.dumps(original))
    for cache in ('{"version": 3, "scenes": []}', '{"format": "parcel3d-browse", "version": 3, "scenes": '
                  f'{{"{sid}": {{"key": "k", "meta": "m"}}}}}}', "[]", "{"):
        (rel / "browse" / "data" / "cache.json").write_text(cache)
        capsys.readouterr()
        build_browser(rel)
        out = capsys.readouterr()
        assert "3 scenes" in out.out and "warning" not in out.err, (cache, out)
