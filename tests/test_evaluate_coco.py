"""``farm evaluate`` on what detectors output: 2D-only and mixed predictions, COCO's AP2D and mask AP
against pycocotools' COCOeval (built here from the same files, independently of our code), the
per-image table on a hand-made case, the small-split warning, and the Omni3D 2D mode."""

from __future__ import annotations

import contextlib
import copy
import io
import json

import numpy as np
import pytest
from analysis_synth import (HEIGHT, SCENES, WIDTH, ellipse_mask, gt_predictions, random_ellipse, write_coco_release,
                            write_release)

from parcel3d.core import tolerances as tol

STAT_KEYS = ("AP", "AP50", "AP75", "AP-small", "AP-medium", "AP-large", "AR1", "AR10", "AR100",
             "AR-small", "AR-medium", "AR-large")  # COCOeval.stats order


# --- predictions as a 2D detector writes them, made here from the ellipses ---------------------------------

def _uncompressed_counts(mask: np.ndarray) -> list[int]:
    """COCO's uncompressed RLE counts: runs over the column-major pixels, starting with zeros."""
    flat = mask.T.ravel().astype(np.int8)
    change = np.flatnonzero(np.diff(flat)) + 1
    runs = np.diff(np.concatenate([[0], change, [flat.size]])).tolist()
    return ([0] + runs) if flat[0] else runs


def _segmentation(ell, fmt: str):
    from pycocotools import mask as mask_utils

    if fmt == "polygon":
        cx, cy, a, b, th = ell
        t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        x = cx + a * np.cos(t) * np.cos(th) - b * np.sin(t) * np.sin(th)
        y = cy + a * np.cos(t) * np.sin(th) + b * np.sin(t) * np.cos(th)
        return [np.column_stack([x, y]).ravel().round(3).tolist()]
    mask = ellipse_mask(*ell)
    if fmt == "counts":
        return {"size": [HEIGHT, WIDTH], "counts": _uncompressed_counts(mask)}
    r = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(v) for v in r["size"]], "counts": r["counts"].decode("ascii")}


def _box_of(ell, rng, jitter=0.08) -> list[float]:
    cx, cy, a, b, th = ell
    hw = np.hypot(a * np.cos(th), b * np.sin(th))
    hh = np.hypot(a * np.sin(th), b * np.cos(th))
    x0, y0, x1, y1 = cx - hw, cy - hh, cx + hw, cy + hh
    x0, x1 = np.add([x0, x1], rng.normal(0, jitter * hw, 2))
    y0, y1 = np.add([y0, y1], rng.normal(0, jitter * hh, 2))
    x0, x1 = np.clip(sorted([x0, x1]), 0, WIDTH)
    y0, y1 = np.clip(sorted([y0, y1]), 0, HEIGHT)
    return [float(x0), float(y0), float(x1 - x0), float(y1 - y0)]


def random_predictions(doc: dict, rng, *, masks: str | None = "mixed", bbox: bool = True) -> list[dict]:
    """2D-only detections: near most ground truths (some twice, some with the wrong category), false
    positives in every image, 110 detections in image 2 (past maxDets), scores rounded to 2 decimals
    (ties across images). ``masks``: None, "mixed" (compressed RLE, uncompressed RLE, polygons) or "rle"."""
    n_cat = len(doc["categories"])
    dets = []

    def add(image_id, cat, ell):
        d = {"image_id": image_id, "category_id": cat, "score": round(float(rng.random()), 2)}
        if bbox:
            d["bbox"] = _box_of(ell, rng)
        if masks:
            d["segmentation"] = _segmentation(ell, ("rle", "counts", "polygon")[len(dets) % 3] if masks == "mixed" else "rle")
        dets.append(d)

    for a in doc["annotations"]:
        for _ in range(int(rng.choice([0, 1, 1, 1, 2]))):
            cx, cy, A, B, th = a["ellipse"]
            ell = (cx + rng.normal(0, 0.1 * A), cy + rng.normal(0, 0.1 * B), A * np.exp(rng.normal(0, 0.12)),
                   B * np.exp(rng.normal(0, 0.12)), th + rng.normal(0, 0.1))
            cat = a["category_id"] if rng.random() < 0.9 else int((a["category_id"] + 1) % n_cat)
            add(a["image_id"], cat, ell)
    for im in doc["images"]:
        for _ in range(110 if im["id"] == 2 else int(rng.integers(0, 4))):
            add(im["id"], int(rng.integers(0, n_cat)), random_ellipse(rng))
    order = rng.permutation(len(dets))  # file order is no image order
    return [dets[i] for i in order]


def cocoeval(gt_path, preds: list[dict], iou_type: str):
    """pycocotools' own evaluation of the files (its stdout swallowed)."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(gt_path))
        ev = COCOeval(gt, gt.loadRes(copy.deepcopy(preds)), iou_type)
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return ev


def _run(tmp_path, preds, name="p", release="rel", **kw):
    from farm.analysis.evaluate import run_evaluate

    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(preds))
    return run_evaluate(tmp_path / release, "test", path, kw.pop("meshes", None), "omni3d", tmp_path / f"out-{name}",
                        samples=kw.pop("samples", 500), **kw)


def _compare(ours: dict, ev) -> float:
    """max |ours - COCOeval| over the 12 stats (our percent and our coco_stats) and the per-category APs."""
    stats = np.asarray(ev.stats)
    assert (stats > 0).all(), stats  # every stat defined and not trivially zero: a real test set
    diffs = [np.abs(np.asarray(ours["coco_stats"]) - stats).max()]
    diffs.append(max(abs(ours[k] / 100 - s) for k, s in zip(STAT_KEYS, stats)))
    prec = ev.eval["precision"][:, :, :, 0, -1]  # (T, R, K) at area all, maxDets 100
    for k, cat in enumerate(ev.params.catIds):
        name = ev.cocoGt.cats[cat]["name"]
        p = prec[:, :, k]
        diffs.append(abs(ours["per_category"][name]["AP"] / 100 - p[p > -1].mean()))
    return float(max(diffs))


@pytest.fixture(scope="module")
def coco_release(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("coco")
    rng = np.random.default_rng(2024)
    doc = write_coco_release(tmp / "rel", rng, n_images=40)
    return tmp, doc, rng


def test_2d_only_predictions_ap2d_and_mask_ap_equal_cocoeval(coco_release, capsys):
    tmp, doc, _ = coco_release
    preds = random_predictions(doc, np.random.default_rng(7), masks="mixed")
    assert sum(1 for im in doc["images"] if not any(a["image_id"] == im["id"] for a in doc["annotations"])) >= 2
    m = _run(tmp, preds, "mixed-masks")
    gt_path = tmp / "rel" / "Parcel3D_test.json"
    d_box = _compare(m["AP2D"], cocoeval(gt_path, preds, "bbox"))
    d_segm = _compare(m["APmask"], cocoeval(gt_path, preds, "segm"))
    assert d_box <= 1e-9 and d_segm <= 1e-9, (d_box, d_segm)
    assert m["AP2D"]["mode"] == "coco" and m["ap2d_mode"] == "coco"
    assert m["AP3D"] == {"computed": False, "reason": "not computed: predictions carry no 3D box"}
    assert not m["mesh"]["computed"] and m["mesh"]["reason"].startswith("not computed: predictions carry no 3D box")
    assert 0.1 < m["AP2D"]["AP"] / 100 < 0.9 and 0.1 < m["APmask"]["AP"] / 100 < 0.9
    out = capsys.readouterr().out
    assert "evaluate: AP3D: not computed: predictions carry no 3D box" in out
    report = (tmp / "out-mixed-masks" / "report.md").read_text()
    assert "AP2D mode: **coco**" in report and "AP3D not computed: predictions carry no 3D box." in report
    saved = json.loads((tmp / "out-mixed-masks" / "metrics.json").read_text())
    assert saved["AP2D"]["mode"] == "coco" and saved["AP3D"]["computed"] is False


@pytest.mark.parametrize("variant", ["masks only (no bbox)", "crowd ground truths"])
def test_more_coco_cases_equal_cocoeval(tmp_path, variant):
    """Detections with a mask and no box (COCO.loadRes: box = the mask's, area = the mask's), and crowd
    ground truths (ignored, matched any number of times, IoU over the detection's area)."""
    rng = np.random.default_rng(31)
    crowd = variant.startswith("crowd")
    doc = write_coco_release(tmp_path / "rel", rng, n_images=40, crowd=0.2 if crowd else 0.0)
    assert crowd == any(a["iscrowd"] for a in doc["annotations"])
    preds = random_predictions(doc, rng, masks="rle", bbox=crowd)
    m = _run(tmp_path, preds)
    gt_path = tmp_path / "rel" / "Parcel3D_test.json"
    assert _compare(m["AP2D"], cocoeval(gt_path, preds, "bbox")) <= 1e-9
    assert _compare(m["APmask"], cocoeval(gt_path, preds, "segm")) <= 1e-9


def test_precision_arrays_equal_cocoeval(coco_release):
    """Below the summaries: every entry of our (T, R, K, A, M) precision and (T, K, A, M) recall."""
    from farm.analysis.evaluate import box_metrics, ground_truth
    from parcel3d.core.analysis.predictions import parse_predictions

    tmp, doc, _ = coco_release
    preds = random_predictions(doc, np.random.default_rng(8), masks="rle")
    images, gts, cats = ground_truth(copy.deepcopy(doc), None)
    results = {}
    box_metrics(gts, parse_predictions(copy.deepcopy(preds), images, cats), cats, "coco", results=results, images=images)
    gt_path = tmp / "rel" / "Parcel3D_test.json"
    for key, iou_type in (("2D", "bbox"), ("mask", "segm")):
        ev = cocoeval(gt_path, preds, iou_type)
        assert np.abs(results[key].precision - ev.eval["precision"]).max() <= 1e-12
        assert np.abs(results[key].recall - ev.eval["recall"]).max() <= 1e-12
        assert (ev.eval["precision"][..., 0, :] > -1).all()  # every category has ground truth


def test_mixed_3d_and_2d_predictions_skip_3d_with_one_line(tmp_path, capsys):
    doc = write_release(tmp_path / "rel")
    preds = gt_predictions(doc)
    for k in ("center_cam", "dimensions", "R_cam"):
        del preds[2][k]
    m = _run(tmp_path, preds)
    assert m["AP2D"]["AP"] == pytest.approx(100.0)
    reason = "not computed: 1 of 4 detections carry no 3D box (first: detection 2); it needs one on every detection"
    assert m["AP3D"] == {"computed": False, "reason": reason}
    out = capsys.readouterr().out
    assert f"evaluate: AP3D: {reason}" in out.splitlines()
    rows = (tmp_path / "out-p" / "per_image.csv").read_text().splitlines()
    assert rows[1].split(",")[-6:] == [""] * 6  # no 3D columns without AP3D


def test_an_incomplete_3d_box_is_an_error(tmp_path, capsys):
    from farm.cli import main

    doc = write_release(tmp_path / "rel")
    preds = gt_predictions(doc)
    del preds[1]["R_cam"]
    path = tmp_path / "p.json"
    path.write_text(json.dumps(preds))
    assert main(["evaluate", "--release", str(tmp_path / "rel"), "--predictions", str(path), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"error: {path}: detection 1 (image 2): incomplete 3D box: give 'bbox3D' or 'center_cam', " \
                  "'dimensions' and 'R_cam' (or 'pose'), or none of them (a 2D-only detection)"


@pytest.mark.parametrize("segm, problem", [
    ({"size": [10, 10], "counts": "PPYo0"}, f"'segmentation' RLE has size [10, 10], the image is [{HEIGHT}, {WIDTH}]"),
    ({"size": [HEIGHT, WIDTH], "counts": [5, 7]}, f"'segmentation' RLE counts cover 12 pixels, not {HEIGHT} x {WIDTH}"),
    ([[1, 2, 3, 4]], "'segmentation' polygons must be lists of at least 3 finite (x, y) pairs"),
])
def test_a_bad_mask_is_a_one_line_error(tmp_path, capsys, segm, problem):
    from farm.cli import main

    write_release(tmp_path / "rel")
    path = tmp_path / "p.json"
    path.write_text(json.dumps([{"image_id": 1, "category_id": 0, "score": 0.5, "segmentation": segm}]))
    assert main(["evaluate", "--release", str(tmp_path / "rel"), "--predictions", str(path), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {path}: detection 0 (image 1): {problem}") and len(err.splitlines()) == 1, err


# --- per-image table ------------------------------------------------------------------------------------------

def test_per_image_table_on_a_hand_made_case(tmp_path):
    """Image 1: a perfect hit; image 2: its parcel missed; image 3 (no parcel): one false positive."""
    doc = write_release(tmp_path / "rel", scenes=SCENES[:2])
    doc["images"].append({**doc["images"][0], "id": 3, "file_path": "scenes/test/empty/rgb.png"})
    (tmp_path / "rel" / "Parcel3D_test.json").write_text(json.dumps(doc))
    hit = gt_predictions(doc)[0]
    a = doc["annotations"][0]
    x, y, w, h = a["bbox"]
    # the false positive: the same 2D box shifted right by half its width (IoU 1/3 with image 1's parcel
    # had it been there) and a 3D box 1 m to the side
    fp = {**hit, "image_id": 3, "score": 0.7, "bbox": [x + w / 2, y, w, h],
          "center_cam": list(np.add(a["center_cam"], [1.0, 0, 0]))}
    m = _run(tmp_path, [hit, fp])
    lines = (tmp_path / "out-p" / "per_image.csv").read_text().splitlines()
    from parcel3d.core.analysis.per_image import COLUMNS

    assert lines[0].split(",") == [c for c, _ in COLUMNS]
    rows = {int(r.split(",")[0]): dict(zip(lines[0].split(","), r.split(","))) for r in lines[1:]}
    assert len(rows) == 3
    expect = {  # gt, gt_ignored, detections, tp, fp, dt_ignored, missed (2D at 0.5 and 3D at 0.25 alike)
        1: ("1", "0", "1", "1", "0", "0", "0"), 2: ("1", "0", "0", "0", "0", "0", "1"), 3: ("0", "0", "1", "0", "1", "0", "0")}
    for img, (gt, ig, det, tp, fp_, dig, miss) in expect.items():
        r = rows[img]
        assert (r["gt"], r["gt_ignored_2d"], r["detections"], r["tp_2d"], r["fp_2d"], r["dt_ignored_2d"],
                r["missed_2d"]) == (gt, ig, det, tp, fp_, dig, miss)
        assert (r["gt_ignored_3d"], r["tp_3d"], r["fp_3d"], r["dt_ignored_3d"], r["missed_3d"]) == (ig, tp, fp_, dig, miss)
    assert rows[1]["gt_ids"] == "1" and rows[1]["best_iou_2d"] == "1.0000" and rows[1]["best_iou_3d"] == "1.0000"
    assert rows[2]["gt_ids"] == "2" and rows[2]["best_iou_2d"] == "0.0000" and rows[2]["best_iou_3d"] == "0.0000"
    assert rows[3]["gt_ids"] == "" and rows[3]["best_iou_2d"] == ""
    assert rows[3]["file"] == "scenes/test/empty/rgb.png"
    s = m["per_image"]
    assert (s["images"], s["clean"], s["with_misses"], s["with_false_positives"], s["without_ground_truth"]) == (3, 1, 1, 1, 1)
    assert [r["image_id"] for r in s["worst"]] == [2, 3]
    report = (tmp_path / "out-p" / "report.md").read_text()
    assert "3 images: 1 with every ground truth found and no false positive, 1 with misses, 1 with false " \
           "positives, 1 without ground truth." in report


def test_per_image_best_iou_is_the_2d_iou(tmp_path):
    """A detection shifted right by a quarter of its box's width: IoU (3/4) / (5/4) = 0.6, a hit at 0.5."""
    doc = write_release(tmp_path / "rel", scenes=SCENES[:1])
    p = {k: v for k, v in gt_predictions(doc)[0].items() if k in ("image_id", "category_id", "score", "bbox")}
    p["bbox"] = [p["bbox"][0] + p["bbox"][2] / 4, *p["bbox"][1:]]
    _run(tmp_path, [p])
    header, row = (tmp_path / "out-p" / "per_image.csv").read_text().splitlines()
    r = dict(zip(header.split(","), row.split(",")))
    assert float(r["best_iou_2d"]) == pytest.approx(0.6, abs=5e-5) and (r["tp_2d"], r["missed_2d"]) == ("1", "0")


# --- small split warning ---------------------------------------------------------------------------------------

def test_a_category_with_few_ground_truths_gets_a_warning(tmp_path, capsys):
    n = tol.MIN_GT_PER_CATEGORY
    normal, damaged = SCENES[0], SCENES[2]
    write_release(tmp_path / "rel", scenes=[normal] * n + [damaged])
    write_release(tmp_path / "rel2", scenes=[normal] * (n - 1) + [damaged] * n)
    doc = json.loads((tmp_path / "rel" / "Parcel3D_test.json").read_text())
    m = _run(tmp_path, gt_predictions(doc))
    line = "AP for 'damaged box' rests on 1 ground truth: it means little"
    assert m["warnings"] == [line]
    assert f"evaluate: warning: {line}" in capsys.readouterr().out.splitlines()
    assert f"- {line}" in (tmp_path / "out-p" / "report.md").read_text()
    doc2 = json.loads((tmp_path / "rel2" / "Parcel3D_test.json").read_text())
    m2 = _run(tmp_path, gt_predictions(doc2), name="q", release="rel2")
    assert m2["warnings"] == [f"AP for 'normal box' rests on {n - 1} ground truths: it means little"]


# --- the Omni3D 2D mode, --write-gt with masks, --help ---------------------------------------------------------

def test_omni3d_mode_applies_cube_rcnn_filters_coco_mode_does_not(tmp_path):
    """Image 1's parcel made 30 % visible (ignored by Cube R-CNN's filters) and not predicted: COCO mode
    counts it as a miss (normal recall 1/2: 51 of 101 recall points), the Omni3D mode ignores it."""
    doc = write_release(tmp_path / "rel")
    doc["annotations"][0]["visibility"] = 0.3
    (tmp_path / "rel" / "Parcel3D_test.json").write_text(json.dumps(doc))
    preds = gt_predictions(doc)[1:]
    coco = _run(tmp_path, preds, "c")
    omni = _run(tmp_path, preds, "o", ap2d_mode="omni3d")
    assert coco["AP2D"]["per_category"]["normal box"]["AP"] == pytest.approx(100 * 51 / 101)
    assert omni["AP2D"]["per_category"]["normal box"]["AP"] == pytest.approx(100.0)
    assert omni["AP2D"]["mode"] == "omni3d" and omni["AP2D"]["gt_box"] == "bbox2D_trunc"
    assert "AP2D mode: **omni3d**" in (tmp_path / "out-o" / "report.md").read_text()
    assert json.loads((tmp_path / "out-o" / "metrics.json").read_text())["ap2d_mode"] == "omni3d"
    assert omni["AP3D"]["AP"] == coco["AP3D"]["AP"] == pytest.approx(100.0)  # AP3D ignores it either way


def test_write_gt_with_masks_scores_100(tmp_path, capsys):
    from farm.cli import main

    write_release(tmp_path / "rel")
    rel = str(tmp_path / "rel")
    assert main(["evaluate", "--release", rel, "--write-gt", str(tmp_path / "gt")]) == 0
    preds = json.loads((tmp_path / "gt" / "predictions.json").read_text())
    assert all("segmentation" in p and "bbox" in p and "bbox3D" in p for p in preds)
    assert main(["evaluate", "--release", rel, "--predictions", str(tmp_path / "gt" / "predictions.json"),
                 "--meshes", str(tmp_path / "gt" / "meshes"), "--samples", "300", "--out", str(tmp_path / "o")]) == 0
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    for key in ("AP2D", "APmask", "AP3D"):
        assert m[key]["computed"] and m[key]["AP"] == pytest.approx(100.0), key
    assert m["mesh"]["computed"] and m["mesh"]["pairs"] == 4
    assert "mask AP 100.0" in capsys.readouterr().out


def test_help_explains_modes_masks_and_outputs():
    import subprocess
    import sys

    from conftest import REPO

    out = subprocess.run([sys.executable, "-m", "farm", "evaluate", "--help"], cwd=REPO, capture_output=True,
                         text=True, timeout=60).stdout
    for phrase in ("--ap2d-mode {coco,omni3d}", "segmentation", "mask AP", "not computed", "per_image.csv",
                   "iscrowd", "bbox2D_trunc", f"fewer than {tol.MIN_GT_PER_CATEGORY} ground truths"):
        assert phrase in out, phrase


def test_coco_mode_needs_bbox_and_area_omni3d_mode_does_not(tmp_path, capsys):
    from farm.cli import main

    doc = write_release(tmp_path / "rel")
    del doc["annotations"][2]["area"]
    (tmp_path / "rel" / "Parcel3D_test.json").write_text(json.dumps(doc))
    path = tmp_path / "p.json"
    path.write_text(json.dumps(gt_predictions(doc)))
    args = ["evaluate", "--release", str(tmp_path / "rel"), "--predictions", str(path), "--out", str(tmp_path / "o"),
            "--samples", "200"]
    assert main(args) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"error: {tmp_path / 'rel' / 'Parcel3D_test.json'}: annotation 2 (id 3) has no 'area', which " \
                  "COCO's protocol needs for its area ranges (--ap2d-mode omni3d uses the box's)"
    assert main(args + ["--ap2d-mode", "omni3d"]) == 0
    assert "evaluate: AP2D (omni3d) 100.0" in capsys.readouterr().out
