"""Hostile input to the analysis commands (evaluate, damage-report), case by case: a one-line error
naming the file and the problem, exit 1, no hang (FIFO) or memory blow-up (/dev/zero), nothing
written into the release outside the analysis output; degenerate predicted boxes score IoU 0; the
pruned, vectorised 3D IoU matrix equals the per-pair IoU."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from analysis_synth import gt_predictions, write_release
from conftest import REPO

TIMEOUT = 60  # a hang fails the test instead of blocking the run


def farm(*args):
    return subprocess.run([sys.executable, "-m", "farm", *map(str, args)], cwd=REPO, capture_output=True, text=True,
                          timeout=TIMEOUT, env={**os.environ, "PARCEL3D_NO_PROGRESS": "1"})


def one_error_line(proc) -> str:
    text = proc.stdout + proc.stderr
    assert "Traceback" not in text, text[-2000:]
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr[-2000:]
    return lines[0]


def listing(folder: Path, skip: str = "analysis") -> dict:
    """Every path under ``folder`` but its analysis output: (relative path -> (size, mtime))."""
    out = {}
    for p in folder.rglob("*"):
        rel = p.relative_to(folder)
        if rel.parts[0] == skip:
            continue
        st = p.lstat()
        out[rel.as_posix()] = (st.st_size, st.st_mtime_ns)
    return out


@pytest.fixture
def rel(tmp_path):
    release = tmp_path / "rel"
    doc = write_release(release)
    return release, doc


def _fifo(path: Path) -> None:
    os.mkfifo(path)


def _deep(path: Path) -> None:
    path.write_text("[" * 100_000 + "]" * 100_000)


EVALUATE_CASES = [  # (name, make the predictions file (or None: use /dev/zero), expected problem)
    ("fifo", _fifo, "predictions file is a FIFO, not a regular file"),
    ("dev-zero", None, "predictions file is a device, not a regular file"),
    ("non-utf8", lambda p: p.write_bytes(b'[{"image_id": 1, "category_name": "\xff\xfe"}]'),
     "predictions file is not UTF-8 text (byte 0xff at offset 35)"),
    ("deep", _deep, "not valid JSON: nested too deeply"),
    ("folder", lambda p: p.mkdir(), "predictions file is a folder, not a regular file"),
    ("nan corners", lambda p: p.write_text(json.dumps([{"image_id": 1, "category_id": 0, "score": 0.5,
                                                        "bbox": [0, 0, 5, 5], "bbox3D": [[float("nan"), 0, 1]] * 8}])),
     "detection 0 (image 1): 'bbox3D' contains NaN or infinite values"),
]


@pytest.mark.parametrize("name, make, problem", EVALUATE_CASES, ids=[c[0] for c in EVALUATE_CASES])
def test_bad_predictions_files_are_one_line_errors(name, make, problem, rel, tmp_path):
    release, _ = rel
    path = Path("/dev/zero") if make is None else tmp_path / "preds.json"
    if make is not None:
        make(path)
    before = listing(release)
    proc = farm("evaluate", "--release", release, "--predictions", path)
    assert proc.returncode == 1, proc.stderr
    assert one_error_line(proc) == f"error: {path}: {problem}"
    assert listing(release) == before
    assert not (release / "analysis").exists()  # failed before any output


def test_a_degenerate_predicted_box_scores_zero(rel, tmp_path):
    """8 identical corners: IoU 0 (a false positive, as Omni3D's box3d_overlap scores invalid boxes),
    its cuboid mesh sampled at its one point; the run finishes."""
    release, doc = rel
    preds = gt_predictions(doc)
    a = doc["annotations"][0]
    point = [a["center_cam"]] * 8
    x0, y0, x1, y1 = a["bbox2D_trunc"]
    preds.append({"image_id": 1, "category_id": 0, "score": 5.0, "bbox": [x0, y0, x1 - x0, y1 - y0], "bbox3D": point})
    flat = [list(c) for c in np.asarray(a["bbox3D_cam"])]
    for i in (4, 5, 6, 7):  # zero volume: the far face pressed onto the near one
        flat[i] = flat[i - 4]
    preds.append({"image_id": 2, "category_id": 0, "score": 4.0, "bbox": [1, 1, 2, 2], "bbox3D": flat})
    path = tmp_path / "degenerate.json"
    path.write_text(json.dumps(preds))
    before = listing(release)
    proc = farm("evaluate", "--release", release, "--predictions", path, "--samples", 500,
                "--out", tmp_path / "out")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    # normal boxes: the two degenerate FPs on top, then two TPs -> precision 0, 0, 1/3, 1/2 -> 1/2 everywhere
    assert m["AP3D"]["per_category"]["normal box"]["AP"] == pytest.approx(50.0)
    assert m["AP3D"]["per_category"]["damaged box"]["AP"] == pytest.approx(100.0)
    assert listing(release) == before

    from parcel3d.core.analysis.box_iou import iou_3d_matrix

    gt = np.asarray(a["bbox3D_cam"])
    assert (iou_3d_matrix(np.array([point, flat, gt]), gt[None]) == [[0.0], [0.0], [pytest.approx(1.0)]]).all()


def test_a_fifo_damage_record_in_the_release_fails_alone(rel, tmp_path):
    """damage-report --damage OUT/assets/damaged with a FIFO as a damage.json: no hang, one error line."""
    release, _ = rel
    folder = release / "assets" / "damaged" / "Box_A" / "0000"
    folder.mkdir(parents=True)
    (folder / "model.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    _fifo(folder / "damage.json")
    out = tmp_path / "damage-out"
    before = listing(release)
    proc = farm("damage-report", "--damage", release / "assets" / "damaged", "--out", out, "--workers", "1")
    assert proc.returncode == 1
    assert one_error_line(proc) == f"error: {folder / 'damage.json'}: damage record is a FIFO, not a regular file"
    assert listing(release) == before


# --------------------------------------------------------------------------------------------
# the pruned, vectorised 3D IoU matrix is the per-pair IoU


def test_iou_matrix_equals_the_per_pair_iou_on_random_boxes():
    from scipy.spatial.transform import Rotation

    from parcel3d.core.analysis.box_iou import iou_3d, iou_3d_matrix
    from parcel3d.core.geometry.cuboid_frame import corners_object

    rng = np.random.default_rng(5)

    def boxes(n):
        return np.stack([rng.normal(0, 0.2, 3) + corners_object(rng.uniform(0.05, 0.5, 3)) @
                         Rotation.random(random_state=rng).as_matrix().T for _ in range(n)])

    d, g = boxes(30), boxes(20)
    g[:3] = d[:3]                       # identical pairs
    g[3] = d[4] + [0.1, 0.0, 0.0]       # a shifted copy
    g[4] = np.round(d[5], 4)            # rounded corners: planar faces only within the tolerance
    d[6] = d[6][[0] * 8]                # 8 identical corners
    d[7] = d[7] + [5.0, 0.0, 0.0]       # far away: pruned
    ref = np.array([[iou_3d(a, b) for b in g] for a in d])
    new = iou_3d_matrix(d, g)
    assert (ref > 0).sum() > 100 and (ref == 0).sum() > 50  # really overlapping, and really pruned
    assert np.abs(new - ref).max() <= 1e-12
    assert (new[6] == 0).all() and (new[7] == 0).all()
