"""``python -m farm view``: the Rerun recording of a release, read back with the SDK (``rerun.chunk.RrdReader``).

rerun-sdk 0.47 has no ``rerun.dataframe`` module any more (its ``load_recording`` / views were replaced
by the chunk API): a recording is read as chunks, one entity path each, whose columns are Arrow arrays.
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from parcel3d.core import layout

pytestmark = pytest.mark.blender

REPO = Path(__file__).resolve().parents[1]


def _args(*argv: str):
    from farm.view import cli

    parser = argparse.ArgumentParser(prog="python -m farm")
    cli.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["view", *argv])


def _run(*argv: str) -> int:
    from farm.view import cli

    return cli.run(_args(*argv))


@pytest.fixture(scope="module")
def rerun_sdk():
    return pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install -c requirements.txt "
                                               "-r requirements-view.txt)")


def read_entities(path: Path) -> dict[str, dict[str, list]]:
    """entity path -> component column ('Archetype:field') -> its last row as Python values: the list of
    the row's instances (one for a mono component such as a Pinhole's matrix)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    assert len(reader.recordings()) == 1
    entities: dict[str, dict[str, list]] = {}
    for chunk in reader.stream().to_chunks():
        batch = chunk.to_record_batch()
        row = entities.setdefault(chunk.entity_path.lstrip("/"), {})
        for name in batch.schema.names:
            if ":" in name and batch.num_rows:
                row[name] = batch.column(name).to_pylist()[-1]
    return entities


def quat_matrix(q) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(np.asarray(q, float)).as_matrix()


def split_docs(release: Path) -> dict[str, dict]:
    return {p.stem.split("_", 1)[1]: json.loads(p.read_text()) for p in sorted(release.glob(layout.DATASET_GLOB))}


def test_every_scene_is_recorded_with_its_camera_images_boxes_and_meshes(release, rerun_sdk, tmp_path):
    from parcel3d.core.geometry.cuboid_frame import CORNER_SIGNS
    from parcel3d.core.io.exr import read_depth
    from parcel3d.core.io.objio import read_obj
    from PIL import Image

    root, _ = release
    out = tmp_path / "view.rrd"
    assert _run("--release", str(root), "--out", str(out), "--max-points", "5000") == 0
    ent = read_entities(out)
    docs = split_docs(root)
    images = [(split, im) for split, doc in docs.items() for im in doc["images"]]
    assert len(images) == 3
    scene_ids = {Path(im["file_path"]).parent.name for _, im in images}
    assert {e.split("/")[1] for e in ent if e.startswith("scenes/")} == scene_ids
    for split, im in images:
        sid = Path(im["file_path"]).parent.name
        base = f"scenes/{sid}"
        w, h = im["width"], im["height"]
        # the camera: K and the image size; the scene frame is the camera's (RDF)
        pin = ent[f"{base}/camera"]
        np.testing.assert_allclose(np.asarray(pin["Pinhole:image_from_camera"]).reshape(3, 3).T, im["K"], rtol=1e-6)
        assert pin["Pinhole:resolution"] == [[w, h]]
        assert ent[base]["ViewCoordinates:xyz"] == ent[f"{base}/camera"]["Pinhole:camera_xyz"] == [[3, 2, 5]]  # R, D, F
        # the images: rgb bytes, depth in metres (0: no surface), the mask with a label per listed instance
        rgb = np.asarray(Image.open(root / im["file_path"]).convert("RGB"))
        assert bytes(ent[f"{base}/camera/rgb"]["Image:buffer"][0]) == rgb.tobytes()
        depth = read_depth(root / im["depth_file"])
        got = np.frombuffer(bytes(ent[f"{base}/camera/depth"]["DepthImage:buffer"][0]), np.float32).reshape(h, w)
        np.testing.assert_array_equal(got, np.where(np.isfinite(depth), depth, 0))
        assert ent[f"{base}/camera/depth"]["DepthImage:meter"] == [1.0]
        mask = np.asarray(Image.open(root / im["mask_file"]))
        assert bytes(ent[f"{base}/camera/mask"]["SegmentationImage:buffer"][0]) == mask.astype(np.uint8).tobytes()
        context = ent[base]["AnnotationContext:context"][0]
        labelled = {c["class_id"] for c in context}
        assert labelled == {0} | {m["instance_id"] for m in im["mask_instances"]}
        # the point cloud: finite, in front of the camera
        points = np.asarray(ent[f"{base}/points"]["Points3D:positions"])
        assert 0 < len(points) <= 5000 and (points[:, 2] > 0).all()
        anns = [a for a in docs[split]["annotations"] if a["image_id"] == im["id"]]
        assert anns
        for ann in anns:
            box = ent[f"{base}/objects/{ann['id']}/box"]
            centre = np.asarray(box["Boxes3D:centers"][0])
            half = np.asarray(box["Boxes3D:half_sizes"][0])
            R = quat_matrix(box["Boxes3D:quaternions"][0])
            corners = centre + (CORNER_SIGNS * half) @ R.T
            np.testing.assert_allclose(corners, ann["bbox3D_cam"], atol=1e-5)
            mesh = ent[f"{base}/objects/{ann['id']}/mesh"]
            obj = read_obj(root / ann["model"])
            assert len(mesh["Mesh3D:vertex_positions"]) == len(obj.vertices)
            assert len(mesh["Mesh3D:triangle_indices"]) == len(obj.faces)
            expected = obj.vertices @ np.asarray(ann["R_cam"]).T + np.asarray(ann["center_cam"])
            np.testing.assert_allclose(mesh["Mesh3D:vertex_positions"], expected, atol=1e-5)
            assert (f"{base}/objects/{ann['id']}/impact" in ent) == (ann["damage"] is not None)


def test_the_impact_arrow_points_at_the_damaged_side(release, rerun_sdk, tmp_path):
    """The fixture has no damaged box: a copy whose first record says one, its impact side in the world."""
    from parcel3d.core.geometry.camera import world_to_omni

    src, _ = release
    root = tmp_path / "rel"
    shutil.copytree(src, root, ignore=shutil.ignore_patterns("assets", "extracted", "logs", "specs"))
    docs = split_docs(root)
    split = next(iter(docs))
    doc = copy.deepcopy(docs[split])
    ann = doc["annotations"][0]
    direction = np.array([0.6, -0.8, 0.0])
    ann["damage"] = {"volume_ratio": 0.9, "impact_face": "+x", "preset": "paper", "impact_visible": True,
                     "impact_direction_world": direction.tolist(), "impact_azimuth_deg": 306.87, "types": ["drop"],
                     "punctures": [], "hits": 1, "surface": []}
    ann["damage_types"] = ["drop"]
    (root / layout.dataset_name(split)).write_text(json.dumps(doc))
    sid = ann["scene_id"]
    out = tmp_path / "one.rrd"
    assert _run("--release", str(root), "--scene", sid, "--out", str(out)) == 0
    ent = read_entities(out)
    assert {e.split("/")[1] for e in ent if e.startswith("scenes/")} == {sid}
    arrow = ent[f"scenes/{sid}/objects/{ann['id']}/impact"]
    spec = json.loads((root / Path(ann["model"]).parent.parent / layout.ANNOTATIONS).read_text())["spec"]
    rot = world_to_omni(np.asarray(spec["camera"]["matrix"]))[0]
    vector = np.asarray(arrow["Arrows3D:vectors"][0])
    np.testing.assert_allclose(vector / np.linalg.norm(vector), rot @ direction, atol=1e-6)
    np.testing.assert_allclose(arrow["Arrows3D:origins"][0], ann["center_cam"], atol=1e-6)
    assert arrow["Arrows3D:labels"] == ["impact +x"]


def test_choosing_scenes_and_one_line_errors(release, rerun_sdk, tmp_path, capsys):
    root, _ = release
    docs = split_docs(root)
    split = next(s for s, d in docs.items() if d["images"])
    out = tmp_path / "first.rrd"
    assert _run("--release", str(root), "--split", split, "--count", "1", "--out", str(out)) == 0
    first = Path(docs[split]["images"][0]["file_path"]).parent.name
    assert {e.split("/")[1] for e in read_entities(out) if e.startswith("scenes/")} == {first}
    capsys.readouterr()
    cases = [(["--release", str(tmp_path / "nowhere")], "nowhere"),
             (["--release", str(root), "--split", "nosuch"], layout.dataset_name("nosuch")),
             (["--release", str(root), "--scene", "train_999999"], "--scene train_999999")]
    for argv, named in cases:
        assert _run(*argv, "--out", str(tmp_path / "x.rrd")) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: ") and named in err[0], err
    assert not (tmp_path / "x.rrd").exists()
    # the default output: OUT/analysis/view.rrd
    copy_root = tmp_path / "rel"
    shutil.copytree(root, copy_root, ignore=shutil.ignore_patterns("assets", "extracted", "logs", "specs"))
    assert _run("--release", str(copy_root), "--count", "1") == 0
    assert (copy_root / "analysis" / "view.rrd").is_file()
    assert not list((copy_root / "analysis").glob("*.partial"))


def test_without_rerun_the_command_says_what_to_install_and_nothing_else_imports_it(release, tmp_path):
    root, _ = release
    code = ("import sys; sys.modules['rerun'] = None\n"  # makes `import rerun` fail as if it were not installed
            "sys.path.insert(0, sys.argv[1]); import farm, argparse\n"
            "import farm.cli.parser, farm.cli.dispatch, farm.view.cli, farm.view.scenes, farm.export.cli\n"
            "from farm.view import cli\n"
            "p = argparse.ArgumentParser(); cli.add_parser(p.add_subparsers(dest='command'))\n"
            "rc = cli.run(p.parse_args(['view', '--release', sys.argv[2], '--out', sys.argv[3]]))\n"
            "assert not {'fiftyone', 'rerun.chunk'} & set(sys.modules), 'an optional package was imported'\n"
            "sys.exit(rc)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(REPO), str(root), str(tmp_path / "v.rrd")],
                          capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install" in lines[0] and "requirements-view.txt" in lines[0], proc.stderr
    assert not (tmp_path / "v.rrd").exists()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_headless_viewer_shows_every_view_without_errors(release, rerun_sdk, tmp_path):
    """The recording in Rerun's own viewer, headless (needs a Vulkan adapter, e.g. Mesa's lavapipe:
    apt-get install mesa-vulkan-drivers): each view of the default blueprint reports no error, and the
    image view shows the target's box in its category colour."""
    from PIL import Image

    from farm.view.rerun_view import CATEGORY_COLOURS, viewer_executable

    root, _ = release
    docs = split_docs(root)
    split, doc = next((s, d) for s, d in docs.items() if d["annotations"])
    ann = doc["annotations"][0]
    out = tmp_path / "one.rrd"
    assert _run("--release", str(root), "--scene", ann["scene_id"], "--out", str(out)) == 0
    try:
        viewer = rerun_sdk.Viewer.spawn(headless=True, port=_free_port(), executable_path=viewer_executable())
    except Exception as exc:  # no viewer binary, or it died at start
        pytest.skip(f"the Rerun viewer cannot start here: {exc}")
    try:
        try:
            viewer.open(str(out))
        except Exception as exc:
            pytest.skip(f"the Rerun viewer cannot run here (no Vulkan adapter? apt-get install "
                        f"mesa-vulkan-drivers): {' '.join(str(exc).split())[:200]}")
        import time

        deadline = time.monotonic() + 60
        while True:  # until the default blueprint's views are there
            views = {v.name: v for v in viewer.get_state().views}
            if {"image + mask", "depth (m)", "info", f"{ann['scene_id']} 3D"} <= set(views) or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        assert {"image + mask", "depth (m)", "info", f"{ann['scene_id']} 3D"} <= set(views), sorted(views)
        # while the recording streams in, a view may report a passing error (an image before its pinhole):
        # wait until every view is clean, up to a minute on a loaded machine; an error that stays fails
        deadline = time.monotonic() + 60
        while True:
            views = {v.name: v for v in viewer.get_state().views}
            reports = {name: view.reports for name, view in views.items() if view.reports}
            if not reports or time.monotonic() > deadline:
                break
            time.sleep(1)
        assert not reports, reports
        time.sleep(2)  # let it paint what it loaded
        shot = tmp_path / "image.png"
        viewer.save_screenshot(str(shot), view_id=views["image + mask"].view_id)
        pixels = np.asarray(Image.open(shot).convert("RGB")).astype(int)
        colour = np.array(CATEGORY_COLOURS[ann["category_id"]])
        near = (np.abs(pixels - colour).max(axis=2) < 40).sum()
        assert near > 50, f"the {ann['category_name']} box is not drawn ({near} pixels of its colour)"
        shot3d = tmp_path / "scene.png"
        viewer.save_screenshot(str(shot3d), view_id=views[f"{ann['scene_id']} 3D"].view_id)
        assert np.asarray(Image.open(shot3d).convert("L")).std() > 5  # not a blank view
    finally:
        viewer.quit()


# --- bad input -----------------------------------------------------------------------------------

def _small_copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("assets", "extracted", "logs", "specs"))
    return dst


def _one_error(capsys, named: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and named in err[0], err
    return err[0]


def test_out_never_overwrites_a_release_file_or_a_folder(release, tmp_path, capsys):
    """--out must end in .rrd and must not be a published file, a folder or '/': one line, nothing written."""
    root = _small_copy(release[0], tmp_path / "rel")
    published = root / "analysis" / "pub.rrd"
    published.parent.mkdir(parents=True, exist_ok=True)
    published.write_bytes(b"published")
    (root / layout.SHA256SUMS).write_text(f"{'0' * 64}  analysis/pub.rrd\n")
    (root / "a.rrd").mkdir()
    split_file = root / layout.dataset_name(next(iter(split_docs(root))))
    before = {p: p.read_bytes() for p in (split_file, published)}
    capsys.readouterr()
    for out, named in ((split_file, ".rrd"), (Path("/"), ".rrd"), (root, ".rrd"), (published, "SHA256SUMS"),
                       (root / "a.rrd", "folder"), (split_file / "x.rrd", "not a folder")):
        assert _run("--release", str(root), "--out", str(out)) == 1
        _one_error(capsys, named)
    assert {p: p.read_bytes() for p in before} == before
    assert not [p for p in [*tmp_path.iterdir(), *root.rglob("*")] if "partial" in p.name]


def test_a_bad_scene_is_skipped_and_the_rest_recorded(release, rerun_sdk, tmp_path, capsys):
    root = _small_copy(release[0], tmp_path / "rel")
    docs = split_docs(root)
    images = sorted((im for d in docs.values() for im in d["images"]), key=lambda im: im["file_path"])
    model = next(a["model"] for d in docs.values() for a in d["annotations"]
                 if a["scene_id"] == Path(images[1]["file_path"]).parent.name)
    gone = [root / images[0]["depth_file"], root / model]
    for p in gone:
        p.unlink()
    out = tmp_path / "v.rrd"
    capsys.readouterr()
    assert _run("--release", str(root), "--out", str(out)) == 0
    captured = capsys.readouterr()
    warnings = [ln for ln in captured.err.splitlines() if "warning" in ln]
    assert len(warnings) == 2 and all(any(str(p) in w for w in warnings) for p in gone), captured.err
    assert "1 scene(s)" in captured.out and "2 of 3 skipped" in captured.out, captured.out
    kept = Path(images[2]["file_path"]).parent.name
    assert {e.split("/")[1] for e in read_entities(out) if e.startswith("scenes/")} == {kept}
    # nothing recordable: exit 1, no file, no partial
    (root / images[2]["file_path"]).unlink()
    assert _run("--release", str(root), "--out", str(tmp_path / "none.rrd")) == 1
    assert "none of the 3" in capsys.readouterr().err
    assert not (tmp_path / "none.rrd").exists() and not [p for p in tmp_path.iterdir() if "partial" in p.name]


def test_a_failure_part_way_leaves_no_partial_and_the_earlier_recording(release, rerun_sdk, tmp_path, capsys,
                                                                        monkeypatch):
    from farm.view import rerun_view

    root, _ = release
    out = tmp_path / "analysis" / "view.rrd"
    assert _run("--release", str(root), "--out", str(out), "--count", "1") == 0
    earlier = out.read_bytes()
    calls = []
    real = rerun_view.info_text

    def second_fails(scene, spec):
        calls.append(scene.scene_id)
        if len(calls) == 2:
            raise RuntimeError("the SDK failed")  # not a bad scene: the whole run fails
        return real(scene, spec)

    monkeypatch.setattr(rerun_view, "info_text", second_fails)
    capsys.readouterr()
    assert _run("--release", str(root), "--out", str(out)) == 1
    _one_error(capsys, str(out))
    assert out.read_bytes() == earlier
    assert sorted(p.name for p in out.parent.iterdir()) == ["view.rrd"]


def test_fifos_never_block_the_recording(release, rerun_sdk, tmp_path):
    """A FIFO where a scene file should be is one skipped scene, and one at the old partial name is left
    alone (the recording goes to a new file of its own): the command ends."""
    import os

    root = _small_copy(release[0], tmp_path / "rel")
    docs = split_docs(root)
    images = sorted((im for d in docs.values() for im in d["images"]), key=lambda im: im["file_path"])
    rgb = root / images[0]["file_path"]
    rgb.unlink()
    os.mkfifo(rgb)
    spec = root / Path(images[1]["file_path"]).parent / layout.ANNOTATIONS
    spec.unlink()
    os.mkfifo(spec)
    out = tmp_path / "v.rrd"
    os.mkfifo(tmp_path / "v.rrd.partial")
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import farm, argparse\n"
            "from farm.view import cli\n"
            "p = argparse.ArgumentParser(); cli.add_parser(p.add_subparsers(dest='command'))\n"
            "sys.exit(cli.run(p.parse_args(['view', '--release', sys.argv[2], '--out', sys.argv[3]])))\n")
    proc = subprocess.run([sys.executable, "-c", code, str(REPO), str(root), str(out)], capture_output=True,
                          text=True, timeout=120, cwd=REPO, env={**os.environ, "PARCEL3D_NO_PROGRESS": "1"})
    assert proc.returncode == 0, proc.stderr
    warnings = [ln for ln in proc.stderr.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and str(rgb) in warnings[0] and "skipped" in warnings[0], proc.stderr
    assert "2 scene(s)" in proc.stdout and "1 of 3 skipped" in proc.stdout
    assert out.is_file()
