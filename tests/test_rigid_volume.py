import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from parcel3d.core.geometry.rigid import kabsch, ransac_rigid, rotation_angle_deg
from parcel3d.core.geometry.volume import manifold_volume, signed_volume


def _pose(seed):
    R = Rotation.random(random_state=seed).as_matrix()
    t = np.random.default_rng(seed).uniform(-1, 1, 3)
    return R, t


def test_kabsch_is_exact_on_clean_data():
    pts = np.random.default_rng(1).normal(size=(50, 3))
    R, t = _pose(2)
    Rf, tf = kabsch(pts, pts @ R.T + t)
    assert np.abs(Rf - R).max() < 1e-12 and np.abs(tf - t).max() < 1e-12
    assert np.linalg.det(Rf) == pytest.approx(1.0)


@pytest.mark.parametrize("seed", range(3))
def test_ransac_recovers_pose_with_40_percent_gross_outliers(seed):
    rng = np.random.default_rng(seed)
    box = trimesh.creation.box((0.3, 0.2, 0.1)).subdivide().subdivide()
    src = box.vertices
    R, t = _pose(seed + 10)
    dst = src @ R.T + t + rng.normal(scale=1e-4, size=src.shape)
    bad = rng.random(len(src)) < 0.4
    dst[bad] += rng.normal(scale=0.05, size=(bad.sum(), 3))  # dents: 5 cm gross errors
    fit = ransac_rigid(src, dst, threshold=0.003, seed=seed)
    assert rotation_angle_deg(fit.R.T @ R) < 0.1
    assert np.abs(fit.t - t).max() < 1e-3
    assert fit.inlier_ratio == pytest.approx(1 - bad.mean(), abs=0.03)
    assert fit.residual < 5e-4


def test_volumes_of_known_shapes_are_exact():
    box = trimesh.creation.box((0.3, 0.2, 0.1))
    assert manifold_volume(box.vertices, box.faces) == pytest.approx(0.006, rel=1e-6)
    assert signed_volume(box.vertices, box.faces) == pytest.approx(0.006, rel=1e-12)
    tet_v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    tet_f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    assert manifold_volume(tet_v, tet_f) == pytest.approx(1 / 6, rel=1e-6)
    sphere = trimesh.creation.icosphere(5, radius=0.5)
    assert manifold_volume(sphere.vertices, sphere.faces) == pytest.approx(4 / 3 * np.pi * 0.125, rel=2e-3)


def test_open_mesh_is_not_a_volume():
    box = trimesh.creation.box((1, 1, 1))
    with pytest.raises(ValueError, match="not a closed manifold"):
        manifold_volume(box.vertices, box.faces[:-1])
