"""Exact 3D box IoU against analytic values and Monte Carlo; 2D IoU against pycocotools."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from parcel3d.core.analysis.box_iou import box_volume, iou_2d_matrix, iou_3d, iou_3d_matrix, is_valid_box
from parcel3d.core.geometry.cuboid_frame import corners_object


def box(center=(0, 0, 0), dims=(1.0, 1.0, 1.0), R=np.eye(3)):
    return np.asarray(center, float) + corners_object(dims) @ np.asarray(R).T


def test_identical_boxes_have_iou_one_and_disjoint_zero():
    a = box((0.3, -0.2, 2.0), (0.2, 0.3, 0.5), Rotation.from_euler("xyz", [10, 40, -20], degrees=True).as_matrix())
    assert iou_3d(a, a) == pytest.approx(1.0, abs=1e-9)
    assert iou_3d(a, a + [2.0, 0, 0]) == 0.0
    assert iou_3d(box(), box((1.0, 0, 0))) == pytest.approx(0.0, abs=1e-12)  # touching faces


def test_unit_cube_shifted_by_half_its_edge_is_one_third():
    for axis in range(3):
        shift = np.zeros(3)
        shift[axis] = 0.5
        assert iou_3d(box(), box(shift)) == pytest.approx(1 / 3, abs=1e-9)


def test_square_box_turned_45_degrees_about_its_vertical_axis():
    # footprint: a square and its 45-degree turn meet in a regular octagon of area 2 (sqrt 2 - 1) a^2,
    # so IoU = (sqrt 2 - 1) / (2 - sqrt 2) = 1 / sqrt 2 whatever the height
    R = Rotation.from_euler("y", 45, degrees=True).as_matrix()  # y is the box's vertical (H) axis
    a = box(dims=(0.4, 0.25, 0.4))
    assert iou_3d(a, box(dims=(0.4, 0.25, 0.4), R=R)) == pytest.approx(1 / np.sqrt(2), abs=1e-9)


def _monte_carlo_iou(a, b, n, rng):
    lo = np.minimum(a.min(0), b.min(0))
    hi = np.maximum(a.max(0), b.max(0))
    p = lo + rng.random((n, 3)) * (hi - lo)

    def inside(c, pts):
        o = c[0]
        axes = np.stack([c[1] - o, c[3] - o, c[4] - o])  # x, y, z edges from corner 0
        t = (pts - o) @ axes.T / np.einsum("ij,ij->i", axes, axes)
        return ((t >= 0) & (t <= 1)).all(axis=1)

    ia, ib = inside(a, p), inside(b, p)
    union = np.count_nonzero(ia | ib)
    est = np.count_nonzero(ia & ib) / union
    return est, np.sqrt(est * (1 - est) / union)


def test_random_rotated_pairs_agree_with_monte_carlo():
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(8):
        a = box(rng.normal(0, 0.05, 3), rng.uniform(0.1, 0.5, 3), Rotation.random(random_state=rng).as_matrix())
        b = box(rng.normal(0, 0.05, 3), rng.uniform(0.1, 0.5, 3), Rotation.random(random_state=rng).as_matrix())
        exact = iou_3d(a, b)
        est, sigma = _monte_carlo_iou(a, b, 400_000, rng)
        assert abs(exact - est) < 4 * sigma + 1e-4, (exact, est, sigma)
        checked += exact > 0.05
    assert checked >= 4  # most pairs really overlap


def test_iou_matrix_and_invalid_boxes():
    a, b = box(), box((0.5, 0, 0))
    bent = a.copy()
    bent[6] += [0.0, 0.0, 0.3]  # a face that is not planar
    assert not is_valid_box(bent) and is_valid_box(a)
    m = iou_3d_matrix(np.stack([a, b, bent]), np.stack([a, b]))
    assert m.shape == (3, 2)
    assert np.allclose(m[:2], [[1, 1 / 3], [1 / 3, 1]]) and (m[2] == 0).all()
    assert box_volume(box(dims=(0.2, 0.3, 0.5))) == pytest.approx(0.03)


def test_2d_iou_matches_pycocotools():
    from pycocotools import mask as mask_utils

    rng = np.random.default_rng(3)
    d = np.column_stack([rng.uniform(0, 100, (20, 2)), rng.uniform(1, 60, (20, 2))])
    g = np.column_stack([rng.uniform(0, 100, (7, 2)), rng.uniform(1, 60, (7, 2))])
    ref = mask_utils.iou(d.tolist(), g.tolist(), [0] * len(g))
    assert np.allclose(iou_2d_matrix(d, g), ref, atol=1e-12)
