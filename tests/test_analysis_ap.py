"""The Omni3D AP protocol: our matching/accumulation against pycocotools' COCOeval, and AP values
computed by hand on a tiny synthetic release (ground truth as predictions, perturbations)."""

import contextlib
import io
import json

import numpy as np
import pytest
from analysis_synth import gt_predictions, write_gt_meshes, write_release

from parcel3d.core.analysis import ap
from parcel3d.core.analysis.box_iou import iou_2d_matrix


def _random_coco(rng, n_images=12):
    gts, dts = [], []
    for img in range(1, n_images + 1):
        for _ in range(rng.integers(0, 4)):
            cat = int(rng.integers(0, 2))
            g = [*rng.uniform(0, 200, 2), *rng.uniform(5, 120, 2)]
            gts.append((img, cat, g))
            if rng.random() < 0.8:  # a detection near it, sometimes with the wrong category
                jitter = rng.normal(0, 0.06, 4) * [g[2], g[3], g[2], g[3]]
                dts.append((img, cat if rng.random() < 0.9 else 1 - cat, list(np.maximum(np.add(g, jitter), 1)),
                            float(rng.random())))
        for _ in range(rng.integers(0, 3)):  # false positives
            dts.append((img, int(rng.integers(0, 2)), [*rng.uniform(0, 200, 2), *rng.uniform(5, 120, 2)],
                        float(rng.random())))
    return gts, dts


def test_2d_ap_equals_pycocotools_cocoeval():
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    rng = np.random.default_rng(11)
    gts, dts = _random_coco(rng)
    coco = COCO()
    coco.dataset = {"images": [{"id": i} for i in range(1, 13)],
                    "categories": [{"id": 0, "name": "normal box"}, {"id": 1, "name": "damaged box"}],
                    "annotations": [{"id": k + 1, "image_id": i, "category_id": c, "bbox": b, "area": b[2] * b[3],
                                     "iscrowd": 0} for k, (i, c, b) in enumerate(gts)]}
    with contextlib.redirect_stdout(io.StringIO()):
        coco.createIndex()
        res = coco.loadRes([{"image_id": i, "category_id": c, "bbox": b, "score": s} for i, c, b, s in dts])
        ev = COCOeval(coco, res, "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    g_items = [ap.Item(id=k, image_id=i, category_id=c, box=np.array(b), range_value=b[2] * b[3])
               for k, (i, c, b) in enumerate(gts)]
    d_items = [ap.Item(id=k, image_id=i, category_id=c, box=np.array(b), range_value=b[2] * b[3], score=s)
               for k, (i, c, b, s) in enumerate(dts)]
    ours = ap.evaluate(g_items, d_items, iou_2d_matrix, ap.params_2d())
    assert np.allclose(ours.precision, ev.eval["precision"], atol=1e-12)
    assert ap.average_precision(ours) == pytest.approx(ev.stats[0], abs=1e-12)
    assert ap.average_precision(ours, iou=0.5) == pytest.approx(ev.stats[1], abs=1e-12)
    assert ap.average_precision(ours, range_label="large") == pytest.approx(ev.stats[5], abs=1e-12)
    assert ap.average_recall(ours, max_det=100) == pytest.approx(ev.stats[8], abs=1e-12)
    assert 0.2 < ev.stats[0] < 0.95  # a test set with real misses and false positives


def test_an_ignored_ground_truth_neither_counts_nor_penalises():
    box = np.array([0, 0, 10, 10.0])
    g = [ap.Item(id=0, image_id=1, category_id=0, box=box, range_value=100),
         ap.Item(id=1, image_id=2, category_id=0, box=box, range_value=100, ignore=True)]
    d = [ap.Item(id=0, image_id=1, category_id=0, box=box, range_value=100, score=0.5),
         ap.Item(id=1, image_id=2, category_id=0, box=box, range_value=100, score=0.9)]
    r = ap.evaluate(g, d, iou_2d_matrix, ap.params_2d((0,)))
    assert ap.average_precision(r) == pytest.approx(1.0)  # the 0.9 detection hits the ignored gt: ignored


# --- hand-computed AP on a tiny release: 2 normal + 2 damaged boxes, one per image ------------------------

def _evaluate(tmp_path, preds, meshes=None, name="p", samples=2000):
    from farm.analysis.evaluate import run_evaluate

    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(preds))
    return run_evaluate(tmp_path / "rel", "test", path, meshes, "omni3d", tmp_path / f"out-{name}", samples=samples)


@pytest.fixture
def tiny(tmp_path):
    doc = write_release(tmp_path / "rel")
    return tmp_path, doc


def test_ground_truth_as_predictions_scores_100_everywhere(tiny):
    tmp_path, doc = tiny
    write_gt_meshes(tmp_path / "rel", doc, tmp_path / "meshes")
    m = _evaluate(tmp_path, gt_predictions(doc), tmp_path / "meshes", samples=10_000)
    for mode in ("AP2D", "AP3D"):
        assert m[mode]["AP"] == pytest.approx(100.0)
        for cat in ("normal box", "damaged box"):
            assert m[mode]["per_category"][cat]["AP"] == pytest.approx(100.0)
    assert m["AP3D"]["AP15"] == m["AP3D"]["AP25"] == pytest.approx(100.0)
    assert m["AP3D"]["AP50"] == pytest.approx(100.0) and m["AP3D"]["AP-near"] == pytest.approx(100.0)
    for cat in ("normal box", "damaged box"):
        e = m["mesh"]["per_category"][cat]
        assert e["f1@0.3"] == pytest.approx(100.0, abs=0.05) and e["mesh_AP"] == pytest.approx(100.0)  # sampling floor: 99.99
    out = tmp_path / "out-p"
    assert {p.name for p in out.iterdir()} == {"metrics.json", "report.md", "pr_curves.png", "per_image.csv"}
    assert json.loads((out / "metrics.json").read_text())["AP3D"]["AP"] == pytest.approx(100.0)


def test_a_missed_detection_and_a_confident_false_positive(tiny):
    tmp_path, doc = tiny
    preds = gt_predictions(doc)
    # drop image 1's normal box: normal recall tops at 1/2 -> precision 1 on 51 of 101 recall points
    m = _evaluate(tmp_path, preds[1:], name="missed")
    normal = 100 * 51 / 101
    for mode in ("AP2D", "AP3D"):
        assert m[mode]["per_category"]["normal box"]["AP"] == pytest.approx(normal)
        assert m[mode]["per_category"]["damaged box"]["AP"] == pytest.approx(100.0)
        assert m[mode]["AP"] == pytest.approx((normal + 100) / 2)
    # a damaged-box false positive above everything: FP, TP, TP -> precisions 0, 1/2, 2/3; made monotone
    # from the right every recall point gets 2/3
    fp = {**preds[0], "category_id": 1, "score": 5.0, "center_cam": [0.6, 0.3, 3.0], "bbox": [1, 1, 20, 20]}
    m = _evaluate(tmp_path, preds + [fp], name="fp")
    assert m["AP3D"]["per_category"]["damaged box"]["AP"] == pytest.approx(100 * 2 / 3)
    assert m["AP2D"]["per_category"]["damaged box"]["AP"] == pytest.approx(100 * 2 / 3)
    assert m["AP3D"]["per_category"]["normal box"]["AP"] == pytest.approx(100.0)


def test_scaled_dimensions_and_a_shifted_centre(tiny):
    tmp_path, doc = tiny
    preds = gt_predictions(doc)
    # every box 1.5x larger about its centre: IoU = 1 / 1.5^3 = 0.296 -> passes 0.05 .. 0.25 only
    scaled = [{**p, "dimensions": [1.5 * d for d in p["dimensions"]]} for p in preds]
    m = _evaluate(tmp_path, scaled, name="scaled")
    assert m["AP3D"]["AP"] == pytest.approx(50.0)
    assert (m["AP3D"]["AP15"], m["AP3D"]["AP25"], m["AP3D"]["AP50"]) == pytest.approx((100.0, 100.0, 0.0))
    assert m["AP2D"]["AP"] == pytest.approx(100.0)  # the 2D boxes were kept
    # the lowest-scored damaged box shifted along its length L by d: IoU = (L - d) / (L + d) = 0.42,
    # a match at 0.05 .. 0.40 (8 thresholds); above, damaged recall stops at 1/2 (51 of 101 points)
    a = doc["annotations"][3]
    L = a["dimensions"][2]
    d = L * (1 - 0.42) / 1.42
    shifted = [dict(p) for p in preds]
    shifted[3]["center_cam"] = list(np.add(a["center_cam"], d * np.asarray(a["R_cam"])[:, 0]))
    m = _evaluate(tmp_path, shifted, name="shifted")
    damaged = (8 * 100 + 2 * 100 * 51 / 101) / 10
    assert m["AP3D"]["per_category"]["damaged box"]["AP"] == pytest.approx(damaged)
    assert m["AP3D"]["AP"] == pytest.approx((100 + damaged) / 2)
    assert m["AP3D"]["AP50"] == pytest.approx((100 + 100 * 51 / 101) / 2)


def test_mesh_ap_counts_a_wrong_mesh_as_a_false_positive(tiny):
    from parcel3d.core.io.objio import read_obj, write_obj

    tmp_path, doc = tiny
    write_gt_meshes(tmp_path / "rel", doc, tmp_path / "meshes")
    wrong = read_obj(tmp_path / "meshes" / "4_0.obj")  # image 4 (damaged, lowest score): a half-size shape
    c = wrong.vertices.mean(axis=0)
    write_obj(tmp_path / "meshes" / "4_0.obj", c + 0.5 * (wrong.vertices - c), wrong.faces)
    m = _evaluate(tmp_path, gt_predictions(doc), tmp_path / "meshes", name="wrong")
    e = m["mesh"]["per_category"]["damaged box"]
    assert (e["mesh_AP_tp"], e["mesh_AP_fp"]) == (1, 1)
    assert e["mesh_AP"] == pytest.approx(50.0)  # TP then FP over 2 positives: VOC AP = 1/2
    assert m["mesh"]["per_category"]["normal box"]["mesh_AP"] == pytest.approx(100.0)
    assert m["AP3D"]["AP"] == pytest.approx(100.0)  # boxes untouched


@pytest.mark.parametrize("case, problem", [
    ("malformed", "not valid JSON: Expecting property name enclosed in double quotes at line 1 column 3"),
    ("unknown image", "detection 0 (image 99): unknown image id 99"),
    ("nan", "detection 1 (image 2): 'center_cam' contains NaN or infinite values"),
    ("not a rotation", "detection 0 (image 1): 'R_cam' is not a rotation matrix"),
    ("missing mesh", "missing mesh of detection 0 (image 1)"),
])
def test_bad_predictions_are_one_line_errors(tiny, capsys, case, problem):
    from farm.cli import main

    tmp_path, doc = tiny
    preds = gt_predictions(doc)
    path = tmp_path / "bad.json"
    args = ["evaluate", "--release", str(tmp_path / "rel"), "--predictions", str(path), "--out", str(tmp_path / "o")]
    if case == "malformed":
        path.write_text("[{")
    else:
        if case == "unknown image":
            preds[0]["image_id"] = 99
        elif case == "nan":
            preds[1]["center_cam"] = [0.0, float("nan"), 1.0]
        elif case == "not a rotation":
            preds[0]["R_cam"] = (2 * np.eye(3)).tolist()
        else:
            (tmp_path / "meshes").mkdir()
            args += ["--meshes", str(tmp_path / "meshes")]
        path.write_text(json.dumps(preds))
    assert main(args) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and problem in err and len(err.splitlines()) == 1, err
    expected_file = tmp_path / "meshes" / "1_0.obj" if case == "missing mesh" else path
    assert str(expected_file) in err
