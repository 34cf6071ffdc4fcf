"""The release validator catches each injected fault, naming the file and the field, and passes a clean copy.

Every test copies the rendered ``release`` fixture, breaks exactly one field (in the merged JSON or in
a scene file) and runs ``validate_release`` on the copy.
"""

import json
import shutil

import numpy as np
import pytest

from parcel3d.core.io import binvox, exr

pytestmark = pytest.mark.blender
pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")


@pytest.fixture
def copy(release, tmp_path):
    out, _ = release
    dst = tmp_path / "release"
    shutil.copytree(out, dst)
    return dst


def _first(copy):
    """(merged JSON path, its data, first annotation, its image record)."""
    path = sorted(copy.glob("Parcel3D_*.json"))[0]
    data = json.loads(path.read_text())
    ann = data["annotations"][0]
    image = next(im for im in data["images"] if im["id"] == ann["image_id"])
    return path, data, ann, image


def _problems(copy):
    from parcel3d.core.release.validate import validate_release

    checked, problems = validate_release(copy)
    assert checked == 3
    assert all("\n" not in p for p in problems)
    return problems


def _break_json(copy, change):
    path, data, ann, image = _first(copy)
    change(ann, image)
    path.write_text(json.dumps(data))
    return f"{path.name} annotation {ann['id']} ({image['file_path'].rsplit('/', 1)[0]}): "


def test_a_clean_copy_passes(copy):
    assert _problems(copy) == []


@pytest.mark.parametrize("edge", range(4))
def test_each_edge_of_bbox2D_proj_is_checked(copy, edge):
    def change(ann, _):
        ann["bbox2D_proj"][edge] += 2.0

    where = _break_json(copy, change)
    name = ("x0", "y0", "x1", "y1")[edge]
    problems = _problems(copy)
    assert len(problems) == 1 and problems[0].startswith(f"{where}bbox2D_proj {name} = "), problems


@pytest.mark.parametrize("field, value, expect", [
    ("bbox2D_trunc", lambda a: [a["bbox2D_trunc"][0], a["bbox2D_trunc"][1], a["bbox2D_trunc"][2] - 5,
                                a["bbox2D_trunc"][3]], "bbox2D_trunc x1 = "),
    ("truncation", lambda a: 0.25, "truncation 0.25 != "),
    ("visibility", lambda a: 0.8, "visibility 0.8 != "),
    ("depth_error", lambda a: a["depth_error"] + 0.005, "depth_error "),
    ("K", lambda a: [a["K"][0], a["K"][1] + 3.0, a["K"][2]], "K ["),
])
def test_each_recomputed_field_is_checked(copy, field, value, expect):
    def change(ann, _):
        ann[field] = value(ann)

    where = _break_json(copy, change)
    problems = _problems(copy)
    assert len(problems) == 1 and problems[0].startswith(where + expect), problems


def test_unoccluded_pixels_are_checked_against_the_gt_silhouette(copy):
    def change(ann, _):  # a consistent lie: visibility 0.8 with an invented unoccluded count
        ann["visible_pixels_unoccluded"] = int(round(ann["area"] / 0.8))
        ann["visibility"] = round(ann["area"] / ann["visible_pixels_unoccluded"], 6)

    where = _break_json(copy, change)
    problems = _problems(copy)
    assert len(problems) == 1 and problems[0].startswith(where + "visible_pixels_unoccluded "), problems
    assert "silhouette" in problems[0]


def _scene_file(copy, name):
    _, _, ann, image = _first(copy)
    return image["file_path"].rsplit("/", 1)[0] + "/" + name, ann


@pytest.mark.parametrize("fault", ["axis_order", "translate", "scale", "cropped"])
def test_binvox_geometry_is_checked(copy, fault):
    rel, ann = _scene_file(copy, "model/model.binvox")
    vox = binvox.read(copy / rel)
    grid, translate, scale = vox.grid, vox.translate.copy(), vox.scale
    if fault == "axis_order":  # stored as x, y, z instead of binvox's x, z, y
        grid = grid.transpose(0, 2, 1)
    elif fault == "translate":  # along the box's shortest axis, where the grid leaves room: still around the mesh
        w, h, l = ann["dimensions"]
        translate[int(np.argmin([l, h, w]))] += 0.25 * scale
    elif fault == "scale":
        scale *= 1.5
    else:  # a grid around the box's middle only: both voxelisations would agree inside it
        translate, scale = translate / 2, scale / 2
    (copy / rel).write_bytes(binvox.encode(grid, translate, scale))
    problems = _problems(copy)
    expect = "extends outside the grid" if fault == "cropped" else "IoU "
    assert len(problems) == 1 and problems[0].startswith(f"{rel}: voxel: ") and expect in problems[0], problems


def test_a_truncated_binvox_is_one_line_naming_it(copy):
    rel, _ = _scene_file(copy, "model/model.binvox")
    data = (copy / rel).read_bytes()
    (copy / rel).write_bytes(data[:-3])
    problems = _problems(copy)
    assert len(problems) == 1 and problems[0].startswith(f"{rel}: voxel: binvox data"), problems


def test_depth_as_ray_length_is_caught_off_axis(copy):
    rel, ann = _scene_file(copy, "depth.exr")
    depth = exr.read_depth(copy / rel)
    f, px, py = ann["K"]
    ys, xs = np.mgrid[0:depth.shape[0], 0:depth.shape[1]]
    stretch = np.sqrt(1 + ((xs + 0.5 - px) / f) ** 2 + ((ys + 0.5 - py) / f) ** 2)
    exr.write_depth(copy / rel, (depth * stretch).astype(np.float32))
    problems = _problems(copy)
    assert any(p.startswith(f"{rel}: Z is ray length, not z-depth, on off-axis") for p in problems), problems
    assert all(p.startswith(rel) or "depth_error" in p for p in problems), problems


def test_voxelize_is_an_independent_occupancy():
    """Our ray-cast voxels of an axis-aligned box are exactly the voxels the box overlaps."""
    import trimesh

    from parcel3d.core.release.validate import voxelize

    box = trimesh.creation.box(extents=(0.4, 0.2, 0.1))
    vox = binvox.Voxels(np.zeros((16, 16, 16), bool), np.array([-0.2, -0.2, -0.2]) * 1.0001, 0.4 * 1.0001)
    grid = voxelize(box.vertices, box.faces, vox)
    c = [vox.centres(a) for a in range(3)]
    half_pitch = vox.scale / 32
    expect = np.ones((16, 16, 16), bool)
    for a, e in enumerate((0.4, 0.2, 0.1)):
        inside = np.abs(c[a]) - half_pitch < e / 2
        shape = [1, 1, 1]
        shape[a] = 16
        expect &= inside.reshape(shape)
    assert grid.sum() == expect.sum() == 16 * 8 * 4 and np.array_equal(grid, expect)


def test_floor_depth_at_the_image_corners_is_z(planned, specs, tmp_path):
    """With a floor, the corners (where ray length exceeds z by ~30%) must hold the floor plane's z."""
    import copy as _copy

    from conftest import copy_release, rehash

    from parcel3d.bl.render import render_spec
    from parcel3d.core.release.validate import check_record

    spec = _copy.deepcopy(specs[4])
    spec["effects"] = {**spec["effects"], "floor": True}
    spec["camera"]["focal_mm"] = 25.0  # wide: the corners are far off-axis
    root = copy_release(planned, tmp_path / "release")
    rec, _ = render_spec(rehash(spec), root)
    image, ann = rec["image"], rec["annotations"][0]
    assert check_record(root, image, ann) == []
    rel = image["file_path"].rsplit("/", 1)[0] + "/depth.exr"
    depth = exr.read_depth(root / rel)
    f, px, py = ann["K"]
    ys, xs = np.mgrid[0:depth.shape[0], 0:depth.shape[1]]
    stretch = np.sqrt(1 + ((xs + 0.5 - px) / f) ** 2 + ((ys + 0.5 - py) / f) ** 2)
    exr.write_depth(root / rel, (depth * stretch).astype(np.float32))
    problems = check_record(root, image, ann)
    assert any(p.startswith(f"{rel}: Z is ray length, not z-depth, at the image corners on the floor") for p in problems), \
        problems


def test_a_thin_box_passes_where_voxelisers_differ_only_at_the_surface(tmp_path):
    """Found on a 72-scene demo: a 0.12 m thin box is 6 voxels thick, binvox-style surface voxels and
    a centre test then differ by a third (IoU 0.81); a real fault still fails."""
    import trimesh

    from parcel3d.core.scenes.outputs import binvox_bytes
    from parcel3d.core.release.validate import _check_voxels

    box = trimesh.creation.box((0.626, 0.118, 0.394))  # Polar Fizz's variant, x = L, y = H, z = W
    (tmp_path / "model.binvox").write_bytes(binvox_bytes(box.vertices, box.faces, [0.394, 0.118, 0.626], 32))
    assert _check_voxels(tmp_path, {"voxel": "model.binvox"}, box.vertices, box.faces) == []
    vox = binvox.read(tmp_path / "model.binvox")
    (tmp_path / "model.binvox").write_bytes(binvox.encode(vox.grid.transpose(0, 2, 1), vox.translate, vox.scale))
    (problem,) = _check_voxels(tmp_path, {"voxel": "model.binvox"}, box.vertices, box.faces)
    assert problem.startswith("model.binvox: voxel: IoU ") and "counting every voxel its surface passes" in problem


def test_validating_on_every_core_finds_the_same_problems_in_the_same_order(copy):
    """``validate`` and ``release`` check records in a process pool: same lines, same order as serially."""
    from farm.progress import ordered_mapper
    from parcel3d.core.release.validate import validate_release

    _break_json(copy, lambda ann, _: ann["bbox2D_proj"].__setitem__(0, ann["bbox2D_proj"][0] + 2.0))
    last = sorted(copy.glob("Parcel3D_*.json"))[-1]
    data = json.loads(last.read_text())
    data["annotations"][-1]["depth_error"] = 0.5
    last.write_text(json.dumps(data))
    serial = validate_release(copy)
    pooled = validate_release(copy, mapper=ordered_mapper(2, "validate", min_parallel=2))
    assert serial[0] == pooled[0] == 3
    assert len(serial[1]) >= 2 and pooled[1] == serial[1]
