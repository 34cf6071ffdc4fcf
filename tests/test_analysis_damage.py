"""Damage quantification: a dent pressed into a box is found where it was pressed, with its depth;
exact distances; voxel differences; damage folders; the damage-report command; patterns."""

import json
import subprocess
import sys

import numpy as np
import pytest
from analysis_synth import dent
from conftest import REPO

from parcel3d.core.analysis import patterns
from parcel3d.core.analysis.deformation import deformed_threshold, quantify
from parcel3d.core.analysis.proximity import closest_points
from parcel3d.core.analysis.voxels import grid_around, normalised_difference, voxelize_box, voxelize_mesh
from parcel3d.core.io.objio import write_obj
from parcel3d.core.damage.sim_mesh import box_template

EXT = np.array([0.4, 0.3, 0.2])


@pytest.fixture(scope="module")
def box():
    return box_template(EXT, 40)


def test_a_box_against_its_own_cuboid_is_undamaged(box):
    v, f = box
    r = quantify(v, f, EXT).record
    assert r["voxel_difference"] == 0.0
    assert r["regions"] == [] and r["deformed_fraction"] == 0.0
    assert r["deformation_max_m"] < 1e-12 and r["volume_ratio"] == pytest.approx(1.0, abs=1e-6)


def test_a_dent_is_one_region_where_it_was_pressed_with_its_depth(box):
    v, f = box
    depth, radius = 0.02, 0.05
    q = quantify(dent(v, 0, 1.0, EXT, depth, radius), f, EXT)
    r = q.record
    assert len(r["regions"]) == 1
    reg = r["regions"][0]
    assert reg["faces"] == {"+x": 1.0} and reg["location"] == "face"
    assert np.allclose(reg["centre_m"], [0.2, 0.0, 0.0], atol=0.005)
    assert reg["depth_max_m"] == pytest.approx(depth, rel=0.05)
    # area where the paraboloid is deeper than the threshold: pi r^2 (1 - thr / depth)
    thr = deformed_threshold(EXT)
    assert reg["area_m2"] == pytest.approx(np.pi * radius ** 2 * (1 - thr / depth), rel=0.15)
    # volume: a paraboloid cap of volume pi r^2 d / 2 was removed (the mesh is a 1 cm tessellation)
    assert r["volume_ratio"] == pytest.approx(1 - np.pi * radius ** 2 * depth / 2 / np.prod(EXT), abs=2e-4)
    assert 0 < r["voxel_difference"] < 0.02 and r["inward_fraction_of_deformed"] == 1.0
    deformed = q.distance > thr
    assert (q.labels[deformed] == 0).all() and (q.labels[~deformed] == -1).all()


def test_two_dents_are_two_regions_on_their_faces(box):
    v, f = box
    v2 = dent(dent(v, 0, 1.0, EXT, 0.02, 0.05), 2, -1.0, EXT, 0.035, 0.06)
    regions = quantify(v2, f, EXT).record["regions"]
    assert [list(r["faces"]) for r in regions] == [["-z"], ["+x"]]  # deepest first
    assert [r["depth_max_m"] for r in regions] == pytest.approx([0.035, 0.02], rel=0.05)


def _point_triangle_distance(p, a, b, c):
    """Independent formulation: in-plane projection if it falls inside, else the nearest edge."""
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    q = p - ((p - a) @ n) * n
    inside = all(np.cross(y - x, q - x) @ n >= 0 for x, y in ((a, b), (b, c), (c, a)))
    if inside:
        return abs((p - a) @ n)

    def seg(x, y):
        t = np.clip((p - x) @ (y - x) / ((y - x) @ (y - x)), 0, 1)
        return np.linalg.norm(p - (x + t * (y - x)))

    return min(seg(a, b), seg(b, c), seg(c, a))


def test_closest_points_equal_a_brute_force_over_all_triangles():
    rng = np.random.default_rng(4)
    v, f = box_template(np.array([0.3, 0.2, 0.1]), 4)
    v = v + rng.normal(0, 0.004, v.shape)  # irregular, non-planar faces
    pts = rng.uniform(-0.25, 0.25, (60, 3))
    d, c, face = closest_points(pts, v, f)
    ref = np.array([min(_point_triangle_distance(p, *v[t]) for t in f) for p in pts])
    assert np.allclose(d, ref, atol=1e-12)
    assert np.allclose(np.linalg.norm(c - pts, axis=1), d, atol=1e-12)
    assert np.allclose([_point_triangle_distance(p, *v[f[k]]) for p, k in zip(pts, face)], d, atol=1e-12)


def test_parity_voxels_measure_volume_and_differences():
    import trimesh

    s = trimesh.creation.icosphere(4, radius=0.1)
    grid = grid_around([-0.1] * 3, [0.1] * 3, 0.2 / 64)
    occ = voxelize_mesh(s.vertices, s.faces, grid)
    assert occ.sum() * grid.pitch ** 3 == pytest.approx(s.volume, rel=0.01)
    v, f = box_template(np.array([0.3, 0.2, 0.1]), 7)
    assert np.array_equal(voxelize_mesh(v, f, grid), voxelize_box([0.3, 0.2, 0.1], grid))
    a = np.zeros((4, 4, 4), bool)
    b = a.copy()
    a[:2], b[1:3] = True, True  # 32 and 32 cells, 16 shared: (48 - 16) / 48
    assert normalised_difference(a, b) == pytest.approx(2 / 3)


def _damage_folder(root, name, k, vertices, faces, extents, transform):
    folder = root / name / f"{k:04d}"
    folder.mkdir(parents=True)
    write_obj(folder / "model.obj", vertices @ transform[:3, :3].T + transform[:3, 3], faces)
    (folder / "damage.json").write_text(json.dumps({"extents_m": list(extents), "volume_ratio": 0.9,
                                                    "obb": {"transform": transform.tolist(), "extents": list(extents)}}))
    return folder


def test_damage_report_on_a_damage_folder(tmp_path):
    from scipy.spatial.transform import Rotation

    from farm.analysis.release_io import load_damaged_model

    v, f = box_template(EXT, 20)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [20, -30, 75], degrees=True).as_matrix()
    T[:3, 3] = [0.1, -0.2, 0.3]
    root = tmp_path / "damaged"
    one = _damage_folder(root, "Box_A", 0, dent(v, 0, 1.0, EXT, 0.02, 0.05), f, EXT, T)
    _damage_folder(root, "Box_A", 1, dent(v, 1, -1.0, EXT, 0.03, 0.06), f, EXT, T)
    m = load_damaged_model(one)
    assert np.allclose(m.vertices, dent(v, 0, 1.0, EXT, 0.02, 0.05), atol=1e-6)  # back in the box frame
    broken = root / "Box_B" / "0000"
    broken.mkdir(parents=True)
    (broken / "damage.json").write_text(json.dumps({"extents_m": [0.1, 0.1, 0.1], "obb": {"transform": np.eye(4).tolist()}}))
    (broken / "model.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 3\n")
    proc = subprocess.run([sys.executable, "-m", "farm", "damage-report", "--damage", str(root), "--workers", "1"],
                          cwd=REPO, capture_output=True, text=True, env={**__import__("os").environ,
                                                                        "PARCEL3D_NO_PROGRESS": "1"})
    assert proc.returncode == 1, proc.stderr  # one model was broken ...
    assert "Box_B/0000/model.obj: line 3: vertex index 3 out of range" in proc.stdout
    assert "Traceback" not in proc.stderr + proc.stdout
    out = root / "analysis"
    report = json.loads((out / "damage_report.json").read_text())
    assert report["count"] == 2 and len(report["failed"]) == 1  # ... the others are reported
    faces = [list(p["regions"][0]["faces"]) for p in report["parcels"]]
    assert faces == [["+x"], ["-y"]] and all(len(p["regions"]) == 1 for p in report["parcels"])
    for name in ("damage_report.md", "summary.png", "patterns.png", "parcels/Box_A_0000.png"):
        assert (out / name).is_file(), name
    assert sorted(p.name for p in root.iterdir()) == ["Box_A", "Box_B", "analysis"]  # nothing written elsewhere
    # the diversity summary: a +x and a -y dent of other sizes are two patterns, so a spread above 0
    summary = report["summary"]
    assert summary["spread"] > 0.001 and all(len(p["signature"]) == 6 * patterns.SIGNATURE_GRID ** 2
                                            for p in report["parcels"])
    assert summary["mechanisms"] == {"drop": 2}  # records without damage_types are the paper's drops
    assert sum(summary["volume_ratio_histogram"]["counts"]) == 2
    assert "diversity: spread" in proc.stdout and "## Diversity" in (out / "damage_report.md").read_text()


def test_damage_patterns_separate_corner_crushes_from_face_dents():
    def rec(volume_ratio, depth, location, faces):
        return {"extents_m": [0.4, 0.3, 0.2], "volume_ratio": volume_ratio, "deformed_fraction": 1 - volume_ratio,
                "deformation_max_m": depth, "regions": [{"area_m2": 0.01, "location": location,
                                                         "faces": {f: 1 / len(faces) for f in faces}}]}
    records = [rec(0.76 + 0.01 * i, 0.08, "corner", ["+x", "-y", "+z"]) for i in range(3)] + \
              [rec(0.97 - 0.01 * i, 0.01, "face", ["+x"]) for i in range(3)]
    c = patterns.cluster(records)
    assert c["k"] == 2 and len(set(c["labels"][:3])) == 1 and len(set(c["labels"][3:])) == 1
    assert c["labels"][0] != c["labels"][3]
    names = {cl["id"]: cl["name"] for cl in c["clusters"]}
    assert "corner" in names[c["labels"][0]] and "face" in names[c["labels"][3]]
    assert patterns.cluster(records[:2])["k"] == 1  # too few parcels to cluster



def test_signature_spread_sees_one_pattern_in_mirrored_dents_and_two_in_different_ones(box):
    import trimesh

    v, f = box
    # a +x dent and its mirror image, the -x dent: one pattern (the box's mirror symmetry)
    plus, minus = dent(v, 0, 1.0, EXT, 0.03, 0.08), dent(v, 0, -1.0, EXT, 0.03, 0.08)
    other = dent(v, 2, 1.0, EXT, 0.05, 0.12)  # a deeper, wider dent on the top
    sigs = [patterns.signature(m, f, EXT) for m in (plus, minus, other)]
    # the signature is the distance from the grid on the intact box to the dented surface: check one
    # point by trimesh's own closest-point query, and that a +x dent reads on the +x face only
    grid = patterns.SIGNATURE_GRID ** 2
    centre_px = patterns._signature_points(EXT)[:grid]
    _, dist, _ = trimesh.proximity.closest_point(trimesh.Trimesh(plus, f, process=False), centre_px)
    assert np.allclose(sigs[0][:grid], dist / (EXT.mean() / 2), atol=1e-9)
    assert sigs[0][:grid].max() > 0.05 and np.allclose(sigs[0][grid:], 0.0, atol=1e-9)
    assert patterns.spread(sigs[:2]) < 1e-9  # mirrored: no spread
    assert patterns.spread([sigs[0], sigs[2]]) > 0.02
    assert patterns.spread(sigs[:1]) == 0.0
    # the pattern spread sees where and how, not how much: a deeper copy of one dent is the same pattern
    deeper = patterns.signature(dent(v, 0, 1.0, EXT, 0.06, 0.08), f, EXT)
    assert patterns.spread([sigs[0], deeper]) > 0.01 and patterns.pattern_spread([sigs[0], deeper])[0] < 0.2
    assert patterns.pattern_spread([sigs[0], sigs[2]])[0] > 0.5
    assert patterns.pattern_spread([sigs[0], np.zeros_like(sigs[0])]) == (0.0, 1)  # no shape damage: left out
