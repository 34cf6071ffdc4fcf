"""Bad input to the ML user's commands and the loader, found by an adversarial run: one line each, never a
crash, a hang or a read outside the roots; a damaged SHA256SUMS never makes a release look unpublished."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from analysis_synth import gt_predictions, write_release
from conftest import REPO

from parcel3d.core.errors import Parcel3DError


def farm(*args, cwd=REPO, timeout=300, env=None):
    return subprocess.run([sys.executable, "-m", "farm", *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


def one_line(proc) -> str:
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


# --- evaluate ------------------------------------------------------------------------------------------------

def test_a_polygon_with_huge_coordinates_is_refused_not_a_crash(tmp_path):
    doc = write_release(tmp_path / "rel")
    preds = gt_predictions(doc)
    for p in preds:
        p.pop("center_cam"), p.pop("dimensions"), p.pop("R_cam")
        p["segmentation"] = [[0, 0, 1e4, 0, 1e4, 1e4]]
    preds[1]["segmentation"] = [[0, 0, 1e15, 0, 1e15, 1e15]]  # crashed pycocotools' rasteriser (SIGSEGV)
    (tmp_path / "p.json").write_text(json.dumps(preds))
    proc = farm("evaluate", "--release", tmp_path / "rel", "--split", "test", "--predictions", tmp_path / "p.json",
                "--out", tmp_path / "ev")
    assert proc.returncode == 1, proc.stdout[-1000:]
    assert "polygon coordinates reach 1e+15" in one_line(proc)
    preds[1]["segmentation"] = [[0, 0, 1e4, 0, 1e4, 1e4]]  # 1e4 on a small image: within the limit
    (tmp_path / "p.json").write_text(json.dumps(preds))
    ok = farm("evaluate", "--release", tmp_path / "rel", "--split", "test", "--predictions", tmp_path / "p.json",
              "--out", tmp_path / "ev")
    assert ok.returncode == 0, ok.stderr[-1000:]


@pytest.mark.parametrize("mesh", ["/etc/passwd", "../../../../etc/passwd"])
def test_a_detections_mesh_key_cannot_name_a_file_outside_the_meshes_folder(mesh, tmp_path):
    doc = write_release(tmp_path / "rel")
    preds = gt_predictions(doc)
    preds[0]["mesh"] = mesh
    (tmp_path / "p.json").write_text(json.dumps(preds))
    (tmp_path / "meshes").mkdir()
    proc = farm("evaluate", "--release", tmp_path / "rel", "--split", "test", "--predictions", tmp_path / "p.json",
                "--meshes", tmp_path / "meshes", "--out", tmp_path / "ev")
    assert proc.returncode == 1
    line = one_line(proc)
    assert "must be a relative path inside its root" in line or "leads outside" in line, line
    assert "has no faces" not in line  # it was never opened


# --- the command line ----------------------------------------------------------------------------------------

def test_empty_asset_paths_and_files_that_are_not_maps_are_refused_before_work(tmp_path):
    proc = farm("plan", "--gso", "", "--out", tmp_path / "rel", cwd=tmp_path)
    assert one_line(proc) == "error: --gso: an empty path (give a folder or a file)"
    text = tmp_path / "notes.txt"
    text.write_text("not a map")
    proc = farm("plan", "--gso", tmp_path, "--hdri", text, "--out", tmp_path / "rel")
    assert f"{text}: is not an environment map (.exr or .hdr file)" in proc.stderr
    fifo = tmp_path / "pipe.hdr"
    os.mkfifo(fifo)
    proc = farm("plan", "--gso", tmp_path, "--hdri", fifo, "--out", tmp_path / "rel", timeout=60)
    assert f"{fifo}: environment map path is neither a file nor a folder" in proc.stderr
    assert not (tmp_path / "rel").exists()


def test_init_errors_are_one_line(tmp_path):
    (tmp_path / "afile").write_text("x")
    assert one_line(farm("init", tmp_path / "afile" / "sub")) == \
        f"error: {tmp_path / 'afile' / 'sub'}: cannot create the folder: Not a directory"
    line = one_line(farm("init", tmp_path / ".hidden"))
    assert "(the release name is the folder's name; pass --name)" in line and "--name:" not in line


def test_an_unforeseen_failure_is_one_line_with_the_traceback_kept(tmp_path, monkeypatch):
    """The last-resort handler of the command line: no traceback on the terminal, one in a file."""
    from farm import cli

    def broken(args):
        raise ValueError("something no check foresaw")

    monkeypatch.setattr("farm.cli.dispatch.dispatch", broken)
    import io
    from contextlib import redirect_stderr

    err = io.StringIO()
    with redirect_stderr(err):
        rc = cli.main(["keys"])
    assert rc == 1
    (line,) = err.getvalue().strip().splitlines()
    assert line.startswith("error: unexpected ValueError: something no check foresaw") and "traceback: " in line
    saved = Path(line.rsplit("traceback: ", 1)[1].rstrip(")"))
    assert "Traceback" in saved.read_text() and "something no check foresaw" in saved.read_text()


# --- the loader ----------------------------------------------------------------------------------------------

def _release_copy(release, tmp_path) -> Path:
    from conftest import _link_or_copy

    out = tmp_path / "rel"
    shutil.copytree(release[0], out, copy_function=_link_or_copy, symlinks=True)
    return out


@pytest.mark.blender
def test_the_loader_refuses_a_fifo_instead_of_hanging(release, tmp_path):
    from parcel3d.dataset import Release

    out = _release_copy(release, tmp_path)
    split = Release(out).splits[0]
    sample = Release(out).split(split)[0]
    for name, read in (("rgb.png", sample.image), ("depth.exr", sample.depth), ("mask.png", sample.instance_ids)):
        path = out / Path(sample.file).parent / name
        path.unlink()
        os.mkfifo(path)
        with pytest.raises(Parcel3DError, match="is a FIFO, not a regular file"):
            read()


@pytest.mark.blender
@pytest.mark.parametrize("change, says", [
    (lambda d: d["images"][0].update(K=[1, 2, 3]), "image 1: K"),
    (lambda d: d["annotations"][0].pop("bbox2D_tight"), "annotation 1: bbox2D_tight is missing"),
    (lambda d: d["annotations"][0].update(category_id="x"), "annotation 1: category_id has the wrong type"),
    (lambda d: d["annotations"][0].update(image_id=999), "annotation 1: image_id 999 has no image record"),
    (lambda d: d.update(images="nope"), "'images' must be a list of objects"),
])
def test_a_malformed_record_is_one_line_naming_the_file(release, tmp_path, change, says):
    from parcel3d.dataset import Release

    out = _release_copy(release, tmp_path)
    name = next(p.name for p in out.glob("Parcel3D_*.json") if json.loads(p.read_text())["images"][0]["id"] == 1)
    doc = json.loads((out / name).read_text())
    change(doc)
    (out / name).unlink()
    (out / name).write_text(json.dumps(doc))
    with pytest.raises(Parcel3DError) as err:
        Release(out).split(name.removeprefix("Parcel3D_").removesuffix(".json"))
    assert str(err.value).startswith(f"{out / name}: ") and says in str(err.value), str(err.value)


@pytest.mark.blender
def test_an_image_of_another_size_than_its_record_is_refused(release, tmp_path):
    from PIL import Image

    from parcel3d.dataset import Release

    out = _release_copy(release, tmp_path)
    split = Release(out).splits[0]
    sample = Release(out).split(split)[0]
    path = out / sample.file
    path.unlink()
    Image.new("RGB", (10, 10)).save(path)
    with pytest.raises(Parcel3DError, match=r"the image is 10x10, its image record says \d+x\d+"):
        sample.image()


# --- a published release ---------------------------------------------------------------------------------------

@pytest.mark.blender
@pytest.mark.parametrize("damage", ["garbage", "fifo", "folder"])
def test_a_damaged_sha256sums_keeps_the_release_published(release, tmp_path, damage):
    out = _release_copy(release, tmp_path)
    assert farm("release", "--out", out).returncode == 0
    published = (out / "Parcel3D_train.json").read_bytes()
    sums = out / "SHA256SUMS"
    sums.unlink()
    if damage == "garbage":
        sums.write_text("garbage\n")
    elif damage == "fifo":
        os.mkfifo(sums)
    else:
        sums.mkdir()
    specs = out / "specs" / "scenes.jsonl"
    lines = specs.read_text().splitlines(keepends=True)
    specs.unlink()
    specs.write_text("".join(lines[:-1]))  # merge would now write other files
    merge = farm("merge", "--out", out, timeout=120)
    assert merge.returncode == 1 and "merge refused" in one_line(merge) and "run 'release'" in merge.stderr
    assert (out / "Parcel3D_train.json").read_bytes() == published
    validate = farm("validate", "--out", out, timeout=300)
    assert validate.returncode == 1 and "SHA256SUMS" in validate.stdout
    assert not (out / ".release").exists()
