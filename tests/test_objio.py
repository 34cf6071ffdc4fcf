import numpy as np
import pytest

from parcel3d.core.errors import MeshError
from parcel3d.core.geometry.mesh import checked_trimesh
from parcel3d.core.io.objio import parse_obj, read_obj, write_obj

QUAD = """mtllib model.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
usemtl material_0
f 1/1 2/2 3/3 4/4
f -4/-4 -2/-2 -1/-1
"""


def test_polygons_are_fan_triangulated_and_negative_indices_resolve():
    m = parse_obj(QUAD)
    assert m.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 2, 3]]
    assert m.face_uvs.tolist() == [[0, 1, 2], [0, 2, 3], [0, 2, 3]]
    assert m.mtllibs == ["model.mtl"] and m.material_names == ["material_0"]


def test_write_read_roundtrip(tmp_path):
    rng = np.random.default_rng(0)
    v = rng.random((10, 3))
    f = rng.integers(0, 10, size=(7, 3))
    uv = rng.random((10, 2))
    write_obj(tmp_path / "m.obj", v, f, uvs=uv, face_uvs=f, mtllib="m.mtl", material="mat")
    back = read_obj(tmp_path / "m.obj")
    assert np.allclose(back.vertices, v, atol=1e-6) and (back.faces == f).all()
    assert np.allclose(back.uvs, uv, atol=1e-6) and (back.face_uvs == f).all()
    assert [p.name for p in tmp_path.iterdir()] == ["m.obj"]  # no temp file left


@pytest.mark.parametrize("text, fragment", [
    ("v 0 0 0\nv 1 0 0\nv 1 1", "line 3: vertex has 2 of 3 numbers"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 4", "vertex index 4 out of range"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2", "face has 2 corners"),
    ("v 0 0 x\n", "non-number"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1/a 2 3", "bad texture coordinate index"),
])
def test_truncated_or_broken_obj_names_file_and_line(tmp_path, text, fragment):
    path = tmp_path / "model.obj"
    path.write_text(text)
    with pytest.raises(MeshError) as err:
        read_obj(path)
    assert str(path) in str(err.value) and fragment in str(err.value)


def test_truncated_real_obj(tmp_path, shared_dir):
    src = (shared_dir / "gso_sample/Vans_Cereal_Honey_Nut_Crunch_11_oz_box/meshes/model.obj").read_bytes()
    path = tmp_path / "model.obj"
    path.write_bytes(src[: len(src) // 2])  # cut inside the vertex/face data
    with pytest.raises(MeshError, match="truncated"):
        obj = read_obj(path)
        checked_trimesh(obj.vertices, obj.faces, path)


def test_nan_vertices_and_zero_area_are_rejected(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0], [0, 0, 1.0]])
    f = np.array([[0, 1, 2], [0, 1, 3]])
    with pytest.raises(MeshError, match="NaN or infinite"):
        checked_trimesh(v, f, "nan.obj")
    flat = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]])
    with pytest.raises(MeshError, match="zero-area") as err:
        checked_trimesh(flat, np.array([[0, 1, 2]]), "flat.obj")
    assert "flat.obj" in str(err.value)
    with pytest.raises(MeshError, match="no faces"):
        checked_trimesh(flat, np.zeros((0, 3), int), "empty.obj")
    for huge in (1e200, 1e308):  # finite, but hulls and areas overflow: a clear line, not trimesh's error
        far = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, huge]])
        with pytest.raises(MeshError, match=r"far\.obj: coordinates reach 1e\+(200|308), beyond \+-100 m"):
            checked_trimesh(far, np.array([[0, 1, 2], [0, 1, 3], [1, 2, 3], [0, 2, 3]]), "far.obj")


def test_empty_file(tmp_path):
    (tmp_path / "e.obj").write_text("  \n")
    with pytest.raises(MeshError, match="empty"):
        read_obj(tmp_path / "e.obj")


def test_errors_survive_pickling_between_processes():
    import pickle

    err = pickle.loads(pickle.dumps(MeshError("/x/model.obj", "bad\nthing")))
    assert isinstance(err, MeshError) and str(err) == "/x/model.obj: bad thing" and err.path == "/x/model.obj"


def test_fast_path_gives_the_careful_parsers_arrays(sample_pack):
    """The vectorised common case and the line-by-line parser agree on real and odd files."""
    from parcel3d.core.io import objio

    texts = [p.read_text() for p in sorted(sample_pack.glob("*/meshes/model.obj"))]
    texts += ["v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
              "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl a\nf 1/1 2/2 3/3\nusemtl b\n"
              "f 3/3 2/2 1/1\n",
              "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n",
              "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 4 3\n",       # a quad: the careful parser
              "v\t0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",                 # a tab: the careful parser
              "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n"]               # relative indices: the careful parser
    fast_taken = 0
    for text in texts:
        fast = objio._parse_fast(text)
        original = objio._parse_fast
        objio._parse_fast = lambda t: None
        try:
            careful = objio.parse_obj(text)
        finally:
            objio._parse_fast = original
        if fast is None:
            continue
        fast_taken += 1
        for key in ("vertices", "faces", "uvs", "face_uvs", "normals", "face_normals_idx", "face_material"):
            a, b = getattr(fast, key), getattr(careful, key)
            assert (a is None) == (b is None) and (a is None or (a.dtype == b.dtype and np.array_equal(a, b))), key
        assert fast.material_names == careful.material_names and fast.mtllibs == careful.mtllibs
    assert fast_taken >= len(texts) - 3  # every regular file took the fast path
