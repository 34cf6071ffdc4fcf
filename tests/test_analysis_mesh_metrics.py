"""Mesh R-CNN metrics against a brute-force computation; uniform sampling; the sampling floor."""

import numpy as np
import pytest

from parcel3d.core.analysis.mesh_metrics import compare_meshes, gt_scale, sample_surface, sampling_metrics
from parcel3d.core.analysis.mesh_ap import voc_ap
from parcel3d.core.damage.sim_mesh import box_template


def _brute(pp, pn, gp, gn, thresholds=(0.1, 0.2, 0.3, 0.4, 0.5)):
    d = np.sqrt(((pp[:, None, :] - gp[None, :, :]) ** 2).sum(-1))  # every pair
    i_pg, i_gp = d.argmin(1), d.argmin(0)
    d_pg, d_gp = d.min(1), d.min(0)
    cos_pg = (pn * gn[i_pg]).sum(1)
    cos_gp = (gn * pn[i_gp]).sum(1)
    out = {"chamfer_l2": (d_pg ** 2).mean() + (d_gp ** 2).mean(),
           "normal_consistency": (cos_pg.mean() + cos_gp.mean()) / 2,
           "abs_normal_consistency": (np.abs(cos_pg).mean() + np.abs(cos_gp).mean()) / 2}
    for t in thresholds:
        p, r = 100 * (d_pg < t).mean(), 100 * (d_gp < t).mean()
        out[f"f1@{t:g}"] = 2 * p * r / (p + r) if p + r else 0.0
        out[f"precision@{t:g}"], out[f"recall@{t:g}"] = p, r
    return out


def test_sampling_metrics_equal_brute_force():
    rng = np.random.default_rng(5)
    pp, gp = rng.normal(0, 0.4, (300, 3)), rng.normal(0.05, 0.4, (250, 3))
    pn = rng.normal(size=(300, 3))
    gn = rng.normal(size=(250, 3))
    pn /= np.linalg.norm(pn, axis=1, keepdims=True)
    gn /= np.linalg.norm(gn, axis=1, keepdims=True)
    ours, ref = sampling_metrics(pp, pn, gp, gn), _brute(pp, pn, gp, gn)
    assert set(ref) <= set(ours)
    for k, v in ref.items():
        assert ours[k] == pytest.approx(v, rel=1e-6, abs=1e-6), k
    assert 0 < ours["f1@0.1"] < ours["f1@0.5"] < 100  # thresholds that discriminate


def test_compare_meshes_is_brute_force_on_its_own_samples_at_gt10_scale():
    v, f = box_template(np.array([0.3, 0.2, 0.1]), 3)
    bent = v.copy()
    bent[bent[:, 0] > 0.1, 2] *= 0.5  # squash one end
    m = compare_meshes(bent, f, v, f, reference_length=0.3, samples=400, seed=9)
    rng = np.random.default_rng(9)
    s = gt_scale(0.3)
    pp, pn = sample_surface(bent * s, f, 400, rng)
    gp, gn = sample_surface(v * s, f, 400, rng)
    ref = _brute(pp, pn, gp, gn)
    for k, val in ref.items():
        assert m[k] == pytest.approx(val, rel=1e-6, abs=1e-6), k
    assert s == pytest.approx(10 / 0.3) and m["chamfer_l2"] > 0.1


def test_samples_are_area_uniform_on_the_surface_with_unit_normals():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [3, 0, 0], [3, 0, 1], [3, 3, 0.0]])
    f = np.array([[0, 1, 2], [3, 5, 4]])  # areas 0.5 and 1.5 * sqrt(2)... both computed below
    areas = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    p, n = sample_surface(v, f, 20_000, np.random.default_rng(1))
    first = p[:, 0] < 2
    expect = areas[0] / areas.sum()
    assert abs(first.mean() - expect) < 4 * np.sqrt(expect * (1 - expect) / len(p))
    q = p[first]  # inside triangle 0: x, y >= 0, x + y <= 1, z = 0; uniform: mean at the centroid
    assert (q[:, :2] >= 0).all() and (q[:, :2].sum(1) <= 1 + 1e-12).all() and np.allclose(q[:, 2], 0)
    assert np.allclose(q[:, :2].mean(0), [1 / 3, 1 / 3], atol=0.01)
    assert np.allclose(np.linalg.norm(n, axis=1), 1) and np.allclose(n[first], [0, 0, 1])


@pytest.mark.parametrize("extents, chamfer, f1_01, f1_03", [
    ((0.3, 0.2, 0.1), (0.014, 0.017), (70, 76), (99.9, 100.0)),
    ((0.3, 0.3, 0.3), (0.035, 0.040), (38, 45), (98.8, 99.6)),
])
def test_an_exact_cuboid_against_itself_gives_the_sampling_floor(extents, chamfer, f1_01, f1_03):
    """Two independent 10,000-point samplings of one cuboid at gt-10 scale (documented in the README)."""
    v, f = box_template(np.array(extents), 4)
    m = compare_meshes(v, f, v, f, reference_length=max(extents), seed=0)
    assert chamfer[0] < m["chamfer_l2"] < chamfer[1]
    assert f1_01[0] < m["f1@0.1"] < f1_01[1]
    assert f1_03[0] <= m["f1@0.3"] <= f1_03[1]
    assert 0.975 < m["normal_consistency"] < 0.985  # nearest samples across an edge disagree


def test_voc_ap_by_hand():
    # TP, FP, TP with 3 positives: precision 1, 1/2, 2/3 at recall 1/3, 1/3, 2/3 -> 1/3 * 1 + 1/3 * 2/3
    assert voc_ap(np.array([0.9, 0.8, 0.7]), np.array([True, False, True]), 3) == pytest.approx(1 / 3 + 2 / 9)
    assert voc_ap(np.array([]), np.array([], bool), 2) == 0.0
    assert np.isnan(voc_ap(np.array([0.5]), np.array([False]), 0))
