"""Cuboid similarity against independent computations (brute-force distances, known boxes)."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from parcel3d.core.geometry.cuboid import (CuboidSettings, DISTRACTOR, PICKED, chamfer_and_normals, classify, fit_obb, score_cuboid, surface_samples)
from parcel3d.core.geometry.mesh import checked_trimesh
from parcel3d.core.io.objio import read_obj

PARAMS = CuboidSettings()


def brute_force_scores(a, b, samples, seed):
    """Chamfer-L2 and normal consistency by full pairwise distances (no KD-tree)."""
    pa, na = surface_samples(a, samples, seed)
    pb, nb = surface_samples(b, samples, seed + 1)
    d = ((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1)
    ab, ba = d.argmin(1), d.argmin(0)
    chamfer = d.min(1).mean() + d.min(0).mean()
    nc = 0.5 * (np.abs((na * nb[ab]).sum(1)).mean() + np.abs((nb * na[ba]).sum(1)).mean())
    return chamfer, nc


def test_kdtree_scores_equal_brute_force():
    a = trimesh.creation.icosphere(2)
    b = trimesh.creation.box((1.5, 1.0, 0.5))
    ours = chamfer_and_normals(a, b, 1500, seed=3)
    ref = brute_force_scores(a, b, 1500, seed=3)
    assert ours == pytest.approx(ref, rel=1e-12)


def test_exact_cuboid_scores_at_the_sampling_floor():
    # Two independent 10k-point samplings of the same surface are ~0.016 apart in Chamfer-L2
    # at gt-10 scale; that is the metric's floor, an order of magnitude below the 0.1 threshold.
    s = score_cuboid(trimesh.creation.box((0.3, 0.2, 0.1)), PARAMS)
    assert s.chamfer < 0.02 and s.normal_consistency > 0.97
    assert classify(s.chamfer, s.normal_consistency, PARAMS) == PICKED
    assert np.allclose(s.obb.extents, [0.3, 0.2, 0.1], atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_any_pose_and_anisotropic_scale_stays_picked(seed):
    rng = np.random.default_rng(seed)
    size = rng.uniform(0.05, 0.5, 3)
    box = trimesh.creation.box(size)
    # subdivide so vertices do not coincide with the OBB's corners only
    box = box.subdivide().subdivide()
    t = np.eye(4)
    t[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    t[:3, 3] = rng.uniform(-5, 5, 3)
    box.apply_transform(t)
    s = score_cuboid(box, PARAMS)
    assert classify(s.chamfer, s.normal_consistency, PARAMS) == PICKED
    assert np.allclose(s.obb.extents, np.sort(size)[::-1], rtol=1e-6)
    # the OBB maps the box frame back onto the posed box: its corners are the mesh's corners
    corners = trimesh.transform_points(trimesh.creation.box(s.obb.extents).vertices, s.obb.transform)
    assert np.abs(corners[:, None, :] - box.vertices[None]).sum(-1).min(1).max() < 1e-6
    assert np.linalg.det(s.obb.transform[:3, :3]) == pytest.approx(1.0)


@pytest.mark.parametrize("mesh", [
    trimesh.creation.icosphere(3, radius=0.1),
    trimesh.creation.cylinder(radius=0.05, height=0.1, sections=64),
    trimesh.creation.torus(0.1, 0.03),
], ids=["sphere", "cylinder", "torus"])
def test_round_shapes_are_distractors(mesh):
    s = score_cuboid(mesh, PARAMS)
    assert classify(s.chamfer, s.normal_consistency, PARAMS) == DISTRACTOR


def test_deterministic_for_a_seed_and_seed_matters():
    mesh = trimesh.creation.cylinder(radius=0.05, height=0.2, sections=32)
    a, b = score_cuboid(mesh, PARAMS, seed=11), score_cuboid(mesh, PARAMS, seed=11)
    c = score_cuboid(mesh, PARAMS, seed=12)
    assert (a.chamfer, a.normal_consistency) == (b.chamfer, b.normal_consistency)
    assert a.chamfer != c.chamfer


def test_thresholds_come_from_params():
    assert classify(0.2, 0.95, PARAMS) == "removed"
    assert classify(0.2, 0.95, CuboidSettings(picked_chamfer_max=0.3)) == PICKED
    assert classify(0.6, 0.95, PARAMS) == DISTRACTOR and classify(0.3, 0.7, PARAMS) == DISTRACTOR


def test_obb_axes_sorted_and_right_handed():
    obb = fit_obb(trimesh.creation.box((0.1, 0.4, 0.2)))
    assert obb.extents.tolist() == pytest.approx([0.4, 0.2, 0.1])
    assert np.linalg.det(obb.transform[:3, :3]) == pytest.approx(1.0)


def _real(shared_dir, name):
    path = shared_dir / "gso_sample" / name / "meshes/model.obj"
    obj = read_obj(path)
    return checked_trimesh(obj.vertices, obj.faces, path)


def test_real_cereal_box_picked_and_mug_distractor(shared_dir):
    box = score_cuboid(_real(shared_dir, "Vans_Cereal_Honey_Nut_Crunch_11_oz_box"), PARAMS)
    mug = score_cuboid(_real(shared_dir, "Room_Essentials_Mug_White_Yellow"), PARAMS)
    assert classify(box.chamfer, box.normal_consistency, PARAMS) == PICKED
    assert classify(mug.chamfer, mug.normal_consistency, PARAMS) == DISTRACTOR
    # an 11 oz cereal box is roughly 28 x 20 x 5.6 cm
    assert box.obb.extents == pytest.approx([0.281, 0.199, 0.0556], abs=0.005)


def test_obb_of_a_ball_is_axis_aligned_and_stable():
    ball = trimesh.creation.icosphere(4, radius=0.05)
    obb = fit_obb(ball)
    assert np.allclose(np.abs(obb.transform[:3, :3]) @ np.ones(3), 1.0)  # a signed permutation: axis aligned
    jittered = trimesh.Trimesh(ball.vertices + 1e-12 * np.random.default_rng(0).normal(size=ball.vertices.shape),
                               ball.faces, process=False)
    assert np.allclose(fit_obb(jittered).transform, obb.transform, atol=1e-9)


def _posed_box(rotation: Rotation, edges=(0.26, 0.17, 0.15)) -> trimesh.Trimesh:
    box = trimesh.creation.box(edges)
    m = np.eye(4)
    m[:3, :3] = rotation.as_matrix()
    m[:3, 3] = [0.01, 0.02, 0.09]
    box.apply_transform(m)
    return box


def test_box_axes_do_not_flip_with_rounding_noise():
    """A box axis lying on the hull search's hemisphere boundary (z ~ 0) tilted by +-1e-9 degrees:
    the same box to any precision, so the same signed frame (the search alone flips it)."""
    for yaw_deg in range(10, 290, 7):
        yaw = Rotation.from_euler("z", yaw_deg, degrees=True)
        frames = [fit_obb(_posed_box(yaw * Rotation.from_euler("x", 90 + eps, degrees=True)
                                     * Rotation.from_euler("y", 90, degrees=True))).transform
                  for eps in (1e-9, -1e-9)]
        assert np.abs(frames[0] - frames[1]).max() < 1e-6, yaw_deg


def test_canonical_signs_ignore_the_axes_signs():
    from parcel3d.core.geometry.cuboid import canonical_signs

    for rot in Rotation.random(200, random_state=4).as_matrix():
        want = canonical_signs(rot)
        assert np.allclose(np.abs(want), np.abs(rot), atol=1e-12)  # the same axes, up to sign
        assert np.linalg.det(want) == pytest.approx(1.0)
        for flips in ([-1, -1, 1], [-1, 1, -1], [1, -1, -1]):
            assert np.array_equal(canonical_signs(rot * flips), want)


def test_equal_edges_are_ordered_by_direction_not_by_noise():
    rng = np.random.default_rng(1)
    for rot in Rotation.random(20, random_state=5):
        cube = _posed_box(rot, (0.2, 0.2, 0.1))
        ref = fit_obb(cube).transform
        noisy = trimesh.Trimesh(cube.vertices + 1e-12 * rng.normal(size=cube.vertices.shape), cube.faces,
                                process=False)
        assert np.abs(fit_obb(noisy).transform - ref).max() < 1e-6


def test_same_box_in_processes_with_different_memory_layouts(sample_pack, tmp_path):
    """Rounding noise differs between processes (SIMD alignment): the catalog's box must not."""
    import json
    import subprocess
    import sys

    from conftest import REPO

    code = ("import sys, json, numpy as np\n"
            "pad = np.zeros(int(sys.argv[1]), np.uint8)\n"
            "import farm  # puts the add-on on sys.path\n"
            "from parcel3d.core.catalog.entry import catalog_model\n"
            "from parcel3d.core.geometry.cuboid import CuboidSettings\n"
            "out = {p: catalog_model(p, extract_root=sys.argv[2], params=CuboidSettings(samples=500), seed=5)['obb']\n"
            "       for p in sys.argv[3:]}\n"
            "print(json.dumps(out))\n")
    models = [str(sample_pack / name) for name in ("Brightwave_Speaker_Box", "Kornblume_Muesli_750g")]
    results = {subprocess.run([sys.executable, "-c", code, str(pad), str(tmp_path), *models], capture_output=True,
                              text=True, check=True, cwd=REPO).stdout for pad in (1, 7, 13, 100, 333, 5001)}
    assert len(results) == 1, results
    assert len(json.loads(results.pop())) == 2
