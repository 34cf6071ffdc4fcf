import numpy as np
import pytest
import trimesh

from parcel3d.core.io.objio import read_obj
from parcel3d.core.damage.sim_mesh import (box_template, impact_side, laplacian_smooth, map_to_surface, transfer_uvs)
from parcel3d.core.geometry.volume import manifold_volume


def test_template_is_watertight_uniform_and_exact():
    v, f = box_template([0.4, 0.2, 0.1], cells_longest=12)
    mesh = trimesh.Trimesh(v, f, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert manifold_volume(v, f) == pytest.approx(0.4 * 0.2 * 0.1, rel=1e-6)
    assert np.ptp(v, axis=0) == pytest.approx([0.4, 0.2, 0.1])
    edges = mesh.edges_unique_length
    axis_edges = edges[edges < 0.04]  # drop the cell diagonals
    assert axis_edges.max() / axis_edges.min() < 1.5  # roughly square cells


def test_uvs_follow_the_original_surface(sample_pack):
    obj = read_obj(sample_pack / "Polar_Fizz_Cola_12_Pack/meshes/model.obj")
    mesh = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    lo, hi = mesh.bounds
    v, f = box_template(hi - lo, 10)
    v = v + (hi + lo) / 2
    surface = map_to_surface(v, mesh)
    assert surface.distance.max() < 0.005  # the rounded edges of the product are within 5 mm
    uv = transfer_uvs(surface, obj.uvs, obj.face_uvs)
    assert uv.shape == (len(v), 2) and (uv >= 0).all() and (uv <= 1).all()
    # a template vertex at the centre of the top face gets the UV of the top face's centre
    top = np.argmin(np.linalg.norm(v - [(hi[0] + lo[0]) / 2, (hi[1] + lo[1]) / 2, hi[2]], axis=1))
    ray = mesh.ray.intersects_location([v[top] + [0, 0, 0.1]], [[0, 0, -1]], multiple_hits=False)[0][0]
    tri = mesh.nearest.on_surface([ray])[2][0]
    bary = trimesh.triangles.points_to_barycentric(mesh.triangles[[tri]], [ray])[0]
    expected = bary @ obj.uvs[obj.face_uvs[tri]]
    assert uv[top] == pytest.approx(expected, abs=0.01)


def test_impact_side_finds_a_dent():
    v, f = box_template([0.3, 0.2, 0.2], 12)
    dented = v.copy()
    near = (v[:, 0] > 0.1) & (np.abs(v[:, 1]) < 0.06) & (np.abs(v[:, 2]) < 0.06)
    dented[near, 0] -= 0.03  # pushed in on the +x face
    side = impact_side(v, dented)
    assert side["face"] == "+x" and side["direction"][0] > 0.9
    assert side["max_residual_m"] == pytest.approx(0.03)


def test_smoothing_removes_noise_and_keeps_volume():
    v, f = box_template([0.3, 0.2, 0.2], 12)
    noisy = v + np.random.default_rng(0).normal(scale=0.003, size=v.shape)
    smooth = laplacian_smooth(noisy, f, iterations=5, lam=0.5)
    clean = trimesh.Trimesh(v, f, process=False)
    half = np.array([0.15, 0.1, 0.1])
    interior = (np.sort(np.abs(v) / half, axis=1)[:, 1] < 0.75)  # face interiors, away from edges and corners
    error = lambda x: trimesh.proximity.closest_point(clean, x[interior])[1].mean()  # off the clean surface
    assert error(smooth) < 0.8 * error(noisy)  # Taubin is a gentle low-pass: measured ~0.69
    assert manifold_volume(smooth, f) == pytest.approx(manifold_volume(v, f), rel=0.05)
