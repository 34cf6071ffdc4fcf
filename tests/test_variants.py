import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from parcel3d.core.geometry.cuboid import fit_obb
from parcel3d.core.io.objio import parse_obj, write_obj
from parcel3d.core.catalog.variants import VariantSettings, box_scale_matrix, scale_factors, transform_obj_text


def test_factors_seeded_bounded_and_triangular():
    a = scale_factors(3, "box", 0, VariantSettings())
    assert (a == scale_factors(3, "box", 0, VariantSettings())).all()
    assert not (a == scale_factors(3, "box", 1, VariantSettings())).all() and not (a == scale_factors(4, "box", 0, VariantSettings())).all()
    draws = np.concatenate([scale_factors(0, f"m{i}", k, VariantSettings()) for i in range(400) for k in range(10)])
    assert draws.min() >= 0.5 and draws.max() <= 2.0
    # triangular(0.5, 1, 2): mean 7/6, P(x < 1) = (1 - 0.5) / (2 - 0.5) = 1/3
    n = len(draws)
    assert draws.mean() == pytest.approx(7 / 6, abs=4 * 0.3118 / np.sqrt(n))
    assert (draws < 1).mean() == pytest.approx(1 / 3, abs=4 * np.sqrt(2 / 9 / n))


def test_scale_follows_the_box_axes_of_a_tilted_box():
    size = np.array([0.4, 0.25, 0.1])
    box = trimesh.creation.box(size).subdivide()
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("xyz", [30, -20, 50], degrees=True).as_matrix()
    t[:3, 3] = [1, 2, 3]
    box.apply_transform(t)
    obb = fit_obb(box)
    factors = np.array([0.6, 1.7, 1.2])
    scaled = box.copy()
    scaled.apply_transform(box_scale_matrix(obb.transform, factors))
    # independent check: the scaled box is still a box, with edges size * factors
    edges = fit_obb(scaled).extents
    assert np.sort(edges) == pytest.approx(np.sort(size * factors), rel=1e-6)
    assert scaled.volume == pytest.approx(box.volume * factors.prod(), rel=1e-9)
    assert scaled.centroid == pytest.approx(box.centroid, abs=1e-9)


def test_obj_rewrite_keeps_uvs_faces_and_renormalises_normals(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    write_obj(tmp_path / "a.obj", v, np.array([[0, 1, 2]]), uvs=np.array([[0, 0], [1, 0], [0, 1.0]]),
              face_uvs=np.array([[0, 1, 2]]), normals=np.array([[0, 0, 1.0]]), face_normals_idx=np.array([[0, 0, 0]]),
              mtllib="old.mtl")
    text = (tmp_path / "a.obj").read_text()
    m = np.diag([2.0, 3.0, 0.5, 1.0])
    out = parse_obj(transform_obj_text(text, m, mtllib="model.mtl"))
    assert out.vertices == pytest.approx(v * [2, 3, 0.5])
    assert out.mtllibs == ["model.mtl"]
    assert out.uvs.tolist() == [[0, 0], [1, 0], [0, 1]] and out.face_uvs.tolist() == [[0, 1, 2]]
    assert np.linalg.norm(out.normals, axis=1) == pytest.approx([1.0])


def test_params_validate_types():
    from parcel3d.core.config.recipe import Recipe

    p = Recipe().with_values({"variants.per_model": 3, "variants.scale_low": 1, "variants.scale_mode": 1,
                              "variants.scale_high": 1}).variants
    assert p.per_model == 3 and isinstance(p.scale_low, float)
