"""``python -m farm export --format fiftyone``: export the fixture release, load the exported folder back
with ``fo.Dataset.from_dir`` into a fresh dataset and compare it with the release's records.

FiftyOne runs in a child process whose HOME, database folder (FIFTYONE_DATABASE_DIR) and config are
this test's temporary folders: the user's ~/.fiftyone is never read or written, and the MongoDB that
FiftyOne starts for the child ends with it.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from parcel3d.core import layout

pytestmark = pytest.mark.blender

REPO = Path(__file__).resolve().parents[1]
NO_FIFTYONE, NO_DATABASE = 10, 11  # the child's exit codes for a skip

CHILD = r"""
import json, sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import farm, argparse
release, export_dir, result, damaged = Path(sys.argv[2]), Path(sys.argv[3]), Path(sys.argv[4]), Path(sys.argv[5])
try:
    import fiftyone as fo
except Exception as exc:
    print(f"fiftyone cannot be imported: {exc}", file=sys.stderr); sys.exit(10)
from farm.export import cli, fiftyone_export as fx
from parcel3d.core.errors import Parcel3DError
try:
    fx.connect()
except Parcel3DError as exc:
    print(f"FiftyOne's database cannot start: {exc}", file=sys.stderr); sys.exit(11)
parser = argparse.ArgumentParser(); cli.add_parser(parser.add_subparsers(dest="command"))
def run(*argv):
    return cli.run(parser.parse_args(["export", "--format", "fiftyone", *argv]))
out = {"errors": {}}
# one-line errors (checked by the test from stderr, in this order)
out["errors"]["missing"] = run("--release", str(release.parent / "nowhere"))
out["errors"]["split"] = run("--release", str(release), "--split", "nosuch")
out["errors"]["dir"] = run("--release", str(release), "--dir", str(release))
print("---", file=sys.stderr, flush=True)
assert run("--release", str(release), "--dir", str(export_dir), "--name", "t-export") == 0
live = fo.load_dataset("t-export")
out["live_filepaths"] = sorted(live.values("filepath"))
assert run("--release", str(release), "--dir", str(export_dir), "--name", "t-export") == 0  # again: replaced
fresh = fo.Dataset.from_dir(dataset_dir=str(export_dir), dataset_type=fo.types.FiftyOneDataset,
                            rel_dir=str(release), name="t-loaded")
helper = fx.load_export(export_dir, release, name="t-helper")
out["datasets"] = sorted(fo.list_datasets())
out["count"] = len(fresh)
out["helper_count"] = len(helper)
out["tag_counts"] = fresh.count_sample_tags()
out["skeleton_edges"] = fresh.skeletons["box3d"].edges
out["mask_targets"] = {k: {str(i): v for i, v in t.items()} for k, t in fresh.mask_targets.items()}
out["samples"] = []
for s in fresh.iter_samples():
    dets = []
    for d in s.ground_truth.detections:
        dets.append({"label": d.label, "box": d.bounding_box, "mask_pixels": None if d.mask is None else int(d.mask.sum()),
                     "mask_shape": None if d.mask is None else list(d.mask.shape),
                     **{k: d[k] for k in ("annotation_id", "bbox3D_cam", "center_cam", "R_cam", "dimensions",
                                          "visibility", "truncation", "depth_error", "damage_impact_face", "damaged")}})
    out["samples"].append({"filepath": s.filepath, "tags": s.tags, "scene_id": s.scene_id, "K": s.K,
                           "depth_file": s.depth_file, "mask_file": s.mask_file, "env_map": s.env_map,
                           "resting_face": s.resting_face, "width": s.metadata.width, "height": s.metadata.height,
                           "detections": dets, "instances": s.instances.mask.tolist(),
                           "box3d": [k.points for k in s.box3d.keypoints]})
# --- guards (stderr sections after the second '---': foreign, dir, midway, damaged) ---
import hashlib
def digest(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}
g = out["guards"] = {}
foreign = fo.Dataset("t-foreign", persistent=True)
foreign.add_sample(fo.Sample(filepath=str(release / "nothing.png")))
print("---", file=sys.stderr, flush=True)
g["foreign"] = run("--release", str(release), "--dir", str(export_dir.parent / "f"), "--name", "t-foreign")
g["foreign_kept"] = len(fo.load_dataset("t-foreign"))
g["foreign_dir"] = (export_dir.parent / "f").exists()
g["foreign_replaced"] = run("--release", str(release), "--dir", str(export_dir.parent / "f"), "--name", "t-foreign",
                            "--replace")
g["foreign_after"] = [len(fo.load_dataset("t-foreign")), fo.load_dataset("t-foreign").info.get(fx.MARKER)]
print("---", file=sys.stderr, flush=True)
(export_dir.parent / "afile").write_text("a file")
listed = sorted(fo.list_datasets())
g["dir"] = run("--release", str(release), "--dir", str(export_dir.parent / "afile" / "sub"), "--name", "t-new")
g["dir_db_unchanged"] = sorted(fo.list_datasets()) == listed
print("---", file=sys.stderr, flush=True)
before = digest(export_dir)
real, calls = fx.make_sample, []
def second_fails(scene):
    calls.append(scene)
    if len(calls) == 2:
        raise RuntimeError("the database went away")
    return real(scene)
fx.make_sample = second_fails
g["midway"] = run("--release", str(release), "--dir", str(export_dir), "--name", "t-export")
fx.make_sample = real
g["midway_db"] = [sorted(fo.list_datasets()) == listed, len(fo.load_dataset("t-export")),
                  fo.load_dataset("t-export").persistent]
g["midway_dir_unchanged"] = digest(export_dir) == before
g["leftovers"] = sorted(p.name for p in export_dir.parent.iterdir() if "partial" in p.name or ".old-" in p.name)
print("---", file=sys.stderr, flush=True)
g["damaged"] = run("--release", str(damaged), "--dir", str(export_dir.parent / "d"), "--name", "t-damaged")
g["damaged_count"] = len(fo.load_dataset("t-damaged"))
result.write_text(json.dumps(out))
"""


@pytest.fixture(scope="module")
def exported(release, tmp_path_factory):
    if importlib.util.find_spec("fiftyone") is None:
        pytest.skip("fiftyone cannot be imported (pip install -c requirements.txt -r requirements-fiftyone.txt)")
    root, _ = release
    tmp = tmp_path_factory.mktemp("fiftyone")
    home = tmp / "home"
    home.mkdir()
    env = {**os.environ, "HOME": str(home), "FIFTYONE_DATABASE_DIR": str(tmp / "db"),
           "FIFTYONE_DO_NOT_TRACK": "true", "PARCEL3D_NO_PROGRESS": "1"}
    env = {k: v for k, v in env.items() if not k.startswith("FIFTYONE_") or k in
           ("FIFTYONE_DATABASE_DIR", "FIFTYONE_DO_NOT_TRACK")}  # no database_uri etc. of the caller
    user_config = Path.home() / ".fiftyone"
    def listing():
        return sorted((str(p), p.stat().st_mtime_ns) for p in user_config.rglob("*")) if user_config.is_dir() else None

    before = listing()
    result = tmp / "result.json"
    damaged = tmp / "damaged"  # a copy of the release without one scene's mask.png
    shutil.copytree(root, damaged, ignore=shutil.ignore_patterns("assets", "extracted", "logs", "specs"))
    first = min(json.loads(p.read_text())["images"][0]["mask_file"] for p in damaged.glob(layout.DATASET_GLOB))
    (damaged / first).unlink()
    proc = subprocess.run([sys.executable, "-c", CHILD, str(REPO), str(root.resolve()), str(tmp / "export"),
                           str(result), str(damaged)], capture_output=True, text=True, timeout=600, cwd=REPO,
                          env=env)
    if proc.returncode == NO_FIFTYONE:
        pytest.skip(proc.stderr.strip().splitlines()[-1])
    if proc.returncode == NO_DATABASE:
        pytest.skip(proc.stderr.strip().splitlines()[-1])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    assert listing() == before, "the test touched ~/.fiftyone"
    assert any((tmp / "db").iterdir()), "FiftyOne's database was not in FIFTYONE_DATABASE_DIR"
    return root, json.loads(result.read_text()), proc.stderr, tmp / "export", damaged / first, proc.stdout


def _docs(root: Path) -> dict[str, dict]:
    """split -> its merged dataset, in train, validation, test order."""
    from parcel3d.core.names import SPLITS

    return {s: json.loads((root / layout.dataset_name(s)).read_text()) for s in SPLITS
            if (root / layout.dataset_name(s)).is_file()}


def test_the_exported_folder_loads_back_as_the_release(exported):
    root, out, _, export_dir, _, _ = exported
    docs = _docs(root)
    images = {Path(im["file_path"]).parent.name: (split, im) for split, d in docs.items()
              for im in sorted(d["images"], key=lambda im: im["id"])}
    anns = {a["id"]: a for d in docs.values() for a in d["annotations"]}
    assert out["count"] == out["helper_count"] == len(images) == 3
    assert out["tag_counts"] == {split: len(d["images"]) for split, d in docs.items() if d["images"]}
    assert {"t-export", "t-loaded", "t-helper"} <= set(out["datasets"])
    assert sorted(out["live_filepaths"]) == sorted(str((root / im["file_path"]).resolve())
                                                   for _, im in images.values())
    # the folder holds release-relative paths (it moves with the release), not absolute ones
    stored = json.loads((export_dir / "samples.json").read_text())["samples"]
    assert sorted(s["filepath"] for s in stored) == sorted(im["file_path"] for _, im in images.values())
    assert sum(len(s["detections"]) for s in out["samples"]) == len(anns)
    assert [s["scene_id"] for s in out["samples"]] == list(images)  # split order, then image id
    for s in out["samples"]:
        split, im = images[s["scene_id"]]
        spec = json.loads((root / Path(im["file_path"]).parent / layout.ANNOTATIONS).read_text())["spec"]
        assert s["filepath"] == str((root / im["file_path"]).resolve())
        assert s["tags"] == [split]
        assert (s["width"], s["height"]) == (im["width"], im["height"])
        assert s["K"] == im["K"]
        assert (s["depth_file"], s["mask_file"]) == (im["depth_file"], im["mask_file"])
        assert s["env_map"] == spec["environment"].get("asset", spec["environment"]["kind"])
        assert s["resting_face"] == spec["target"]["resting"]["face"]
        from PIL import Image

        np.testing.assert_array_equal(np.asarray(s["instances"]), np.asarray(Image.open(root / im["mask_file"])))
        w, h = im["width"], im["height"]
        for det, corners in zip(s["detections"], s["box3d"]):
            ann = anns[det["annotation_id"]]
            assert ann["image_id"] == im["id"]
            assert det["label"] == ann["category_name"]
            x, y, bw, bh = ann["bbox"]
            np.testing.assert_allclose(det["box"], [x / w, y / h, bw / w, bh / h], rtol=0, atol=1e-12)
            assert det["mask_pixels"] == ann["area"] and det["mask_shape"] == [bh, bw]
            np.testing.assert_allclose(det["bbox3D_cam"], ann["bbox3D_cam"], rtol=0, atol=1e-12)
            for key in ("center_cam", "R_cam", "dimensions", "visibility", "truncation", "depth_error"):
                np.testing.assert_allclose(det[key], ann[key], rtol=0, atol=1e-12)
            assert det["damaged"] == (ann["damage"] is not None)
            assert det["damage_impact_face"] == (ann["damage"] or {}).get("impact_face")
            kp = np.asarray(ann["keypoints"], float).reshape(8, 3)[:, :2] / [w, h]
            np.testing.assert_allclose(corners, kp, atol=1e-12)
    assert out["skeleton_edges"] == [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                                     [0, 4], [1, 5], [2, 6], [3, 7]]
    assert out["mask_targets"]["instances"]["1"] == "target"


def test_bad_arguments_are_one_line_errors(exported):
    root, out, stderr, _, _, _ = exported
    assert out["errors"] == {"missing": 1, "split": 1, "dir": 1}
    lines = [ln for ln in stderr.split("---")[0].splitlines() if ln.startswith("error: ")]
    assert len(lines) == 3, stderr
    assert "nowhere" in lines[0]
    assert layout.dataset_name("nosuch") in lines[1] and "--split nosuch" in lines[1]
    assert "--dir" in lines[2] and str(root.resolve()) in lines[2]
    assert (root / layout.dataset_name(next(iter(_docs(root))))).is_file()  # the release is intact


def test_without_fiftyone_the_command_says_what_to_install(release, tmp_path):
    root, _ = release
    code = ("import sys; sys.modules['fiftyone'] = None\n"  # makes `import fiftyone` fail as if it were not installed
            "sys.path.insert(0, sys.argv[1]); import farm, argparse\n"
            "from farm.export import cli\n"
            "p = argparse.ArgumentParser(); cli.add_parser(p.add_subparsers(dest='command'))\n"
            "sys.exit(cli.run(p.parse_args(['export', '--format', 'fiftyone', '--release', sys.argv[2], "
            "'--dir', sys.argv[3]])))\n")
    proc = subprocess.run([sys.executable, "-c", code, str(REPO), str(root), str(tmp_path / "fo")],
                          capture_output=True, text=True, timeout=300, cwd=REPO,
                          env={**os.environ, "HOME": str(tmp_path)})
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install" in lines[0] and "requirements-fiftyone.txt" in lines[0], proc.stderr
    assert not (tmp_path / "fo").exists()


def _section(stderr: str, k: int) -> list[str]:
    """The ``error:`` / ``warning`` lines of the k-th stderr section of the child."""
    return [ln for ln in stderr.split("---")[k].splitlines() if ln.startswith(("error: ", "export: warning"))]


def test_a_dataset_not_made_by_the_command_is_replaced_only_with_replace(exported):
    _, out, stderr, *_ = exported
    g = out["guards"]
    assert g["foreign"] == 1 and g["foreign_kept"] == 1 and not g["foreign_dir"]
    lines = _section(stderr, 2)
    assert len(lines) == 1 and "t-foreign" in lines[0] and "--replace" in lines[0], lines
    assert g["foreign_replaced"] == 0 and g["foreign_after"] == [3, 1]


def test_a_bad_dir_is_refused_before_the_database_is_touched(exported):
    _, out, stderr, *_ = exported
    assert out["guards"]["dir"] == 1 and out["guards"]["dir_db_unchanged"]
    lines = _section(stderr, 3)
    assert len(lines) == 1 and "afile" in lines[0] and "--dir" in lines[0], lines


def test_a_failure_part_way_leaves_the_database_and_the_folder_as_they_were(exported):
    _, out, stderr, *_ = exported
    g = out["guards"]
    assert g["midway"] == 1 and g["midway_db"] == [True, 3, True] and g["midway_dir_unchanged"]
    assert g["leftovers"] == []
    lines = _section(stderr, 4)
    assert len(lines) == 1 and "t-export" in lines[0] and "left as they were" in lines[0], lines


def test_a_bad_scene_is_skipped_and_the_rest_exported(exported):
    _, out, stderr, _, gone, stdout = exported
    assert out["guards"]["damaged"] == 0 and out["guards"]["damaged_count"] == 2
    lines = _section(stderr, 5)
    assert len(lines) == 1 and str(gone) in lines[0] and "skipped" in lines[0], lines
    assert "2 images" in stdout and "1 of 3 images skipped" in stdout, stdout
