"""Punctures: a torn hole whose rim folds inwards, the GT mesh still closed; and the damage mask.

Geometry is checked by our own reading of the mesh: trimesh's ray casts (not the puncture's own
coordinates), manifold3d's volumes, and the projection of the asked point. The last test renders
a punctured parcel and finds the dark hole in the image where the damage mask says.
"""

import json

import numpy as np
import pytest
import trimesh

from parcel3d.core.config.presets import load_preset
from parcel3d.core.config.recipe import Recipe
from parcel3d.core.damage.drop import check_preset
from parcel3d.core.damage.mechanisms import face_normal, hole_reach, mechanism_parameters
from parcel3d.core.damage.puncture import puncture
from parcel3d.core.damage.sim_mesh import box_template
from parcel3d.core.errors import ConfigError
from parcel3d.core.geometry.refine import refine
from parcel3d.core.geometry.volume import manifold_volume

BOX = np.array([0.3, 0.2, 0.15])


def _closed(vertices, faces) -> trimesh.Trimesh:
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.is_volume
    return mesh


def test_red_green_refinement_keeps_a_closed_surface_closed():
    v, f = box_template(BOX, 6)
    rng = np.random.default_rng(0)
    chosen = rng.uniform(size=len(f)) < 0.3
    faces, out = refine(f, chosen, v)
    mesh = _closed(out, faces)
    assert len(faces) > len(f) + 3 * chosen.sum() - 1  # every chosen face split in four at least
    assert mesh.euler_number == 2  # still one sphere-like surface
    assert manifold_volume(out, faces) == pytest.approx(float(np.prod(BOX)), rel=1e-6)  # flat faces: same solid
    # every new vertex is the midpoint of two old ones on the box surface
    assert np.abs(np.abs(out[len(v):]) - BOX / 2).min(axis=1).max() < 1e-12


@pytest.mark.parametrize("face, point, aspect", [("+z", [0.03, -0.02, 0.075], 1.0), ("-x", [-0.15, 0.01, 0.0], 3.0)])
def test_a_puncture_is_a_deep_pocket_at_the_asked_point_and_the_mesh_stays_closed(face, point, aspect):
    v, f = box_template(BOX, 20)
    radius = 0.012
    out = puncture(v, v.copy(), f, None, face=face, point=point, radius=radius, aspect=aspect, angle=0.4, seed=5)
    mesh = _closed(out["vertices"], out["faces"])
    rec = out["record"]
    n = face_normal(face)
    # our own measure: cast rays from outside straight into the face
    origin = np.asarray(point) + n * 0.05
    centre_hit = mesh.ray.intersects_location([origin], [-n], multiple_hits=False)[0]
    assert len(centre_hit) == 1
    sink = float((np.asarray(point) - centre_hit[0]) @ n)  # how far below the face the ray first meets board
    assert sink >= 0.9 * rec["depth_m"] and rec["depth_m"] >= 2 * radius
    # beyond the hole's reach the face is untouched
    axis = "xyz".index(face[1])
    side = np.roll(np.eye(3)[axis], 1)
    far = np.asarray(point) + side * (hole_reach(radius / radius, aspect) * radius + 0.01)
    far_hit = mesh.ray.intersects_location([far + n * 0.05], [-n], multiple_hits=False)[0]
    assert abs(float((far - far_hit[0]) @ n)) < 1e-9
    # the pocket's bottom (vertices sunk 90% of the way, not the far face) sits around the asked point
    rel = out["vertices"] - np.asarray(point)
    depth = -(rel @ n)
    in_plane = np.linalg.norm(rel - np.outer(rel @ n, n), axis=1)
    bottom = (depth > 0.9 * rec["depth_m"]) & (depth < 1.1 * rec["depth_m"]) & (in_plane < 2 * aspect * radius)
    assert bottom.sum() >= 10
    offset = rel[bottom].mean(axis=0)
    assert np.linalg.norm(offset - n * (offset @ n)) < radius / 4
    # the pocket takes volume from the box, and no more than a cylinder of the hole's reach could
    lost = float(np.prod(BOX)) - manifold_volume(out["vertices"], out["faces"])
    reach = hole_reach(1.0, aspect) * radius
    assert 0 < lost < np.pi * reach * reach * rec["depth_m"]


def test_a_hole_smaller_than_a_cell_is_still_cut_and_one_with_no_room_is_an_error():
    from parcel3d.core.damage.puncture import PunctureError

    v, f = box_template([0.3, 0.2, 0.05], 20)  # 1.5 cm cells; holes of 3 mm on a side face
    for face, point in (("+x", [0.15, 0.01, 0.004]), ("+y", [0.02, 0.1, -0.003])):
        out = puncture(v, v.copy(), f, None, face=face, point=point, radius=0.003, seed=1)
        mesh = _closed(out["vertices"], out["faces"])
        n = face_normal(face)
        hit = mesh.ray.intersects_location([np.asarray(point) + n * 0.05], [-n], multiple_hits=False)[0]
        assert (np.asarray(point) - hit[0]) @ n >= 0.9 * out["record"]["depth_m"] > 0
    thin, tf = box_template([0.3, 0.2, 0.004], 20)  # a 4 mm board: no room for a 2 cm hole's pocket
    with pytest.raises(PunctureError, match="no room behind the face"):
        puncture(thin, thin.copy(), tf, None, face="+z", point=[0.0, 0.0, 0.002], radius=0.02, seed=1)


def test_a_puncture_preset_draws_a_hole_that_fits_its_face():
    preset = check_preset(load_preset("damage", "puncture"))
    for seed in range(20):
        p = mechanism_parameters(preset, seed, 0, BOX)
        hole = p["puncture"]
        axis = "xyz".index(p["face"][1])
        b, c = (axis + 1) % 3, (axis + 2) % 3
        short = min(BOX[b], BOX[c])
        reach = hole_reach(hole["radius_m"] / short, hole["aspect"]) * short
        # the hole's reach from its centre stays inside the face on both in-face axes
        assert reach <= BOX[b] / 2 - abs(p["point_box_m"][b]) + 1e-9
        assert reach <= BOX[c] / 2 - abs(p["point_box_m"][c]) + 1e-9
    tine = check_preset({**preset, "impact": {**preset["impact"], "tool": "tine", "point_rel": 0.1,
                                              "puncture_radius_rel": [0.02, 0.03]}})
    assert mechanism_parameters(tine, 1, 0, BOX)["puncture"]["aspect"] > 1  # a tine tears a slot


def test_a_puncture_larger_than_its_face_is_a_one_line_error_naming_the_preset_and_key():
    preset = load_preset("damage", "puncture")
    with pytest.raises(ConfigError) as err:
        check_preset({**preset, "impact": {**preset["impact"], "puncture_radius_rel": [0.1, 0.3]}})
    msg = str(err.value)
    assert "puncture" in msg and "'impact.puncture_radius_rel'" in msg and "reach past its face" in msg
    assert "\n" not in msg
    with pytest.raises(ConfigError, match="impact.puncture_radius_rel"):
        check_preset({**preset, "impact": {**preset["impact"], "puncture_radius_rel": [0.1, 0.9]}})
    with pytest.raises(ConfigError, match="impact.puncture_p"):
        check_preset({**preset, "impact": {**preset["impact"], "puncture_p": 1.5}})
    # a tine's slot reaches three times as far along its blade
    with pytest.raises(ConfigError, match="and a tine: the hole"):
        check_preset({**preset, "impact": {**preset["impact"], "tool": "tine", "puncture_radius_rel": [0.06, 0.08]}})
    # surface marks are for the surface mechanism only
    with pytest.raises(ConfigError, match="'surface.water_p' is for the surface mechanism only"):
        check_preset({**preset, "surface": {**preset["surface"], "water_p": 0.5}})


@pytest.mark.blender
def test_the_puncture_preset_on_a_real_size_box_tears_where_asked(sample_catalog, sample_variants, tmp_path):
    pytest.importorskip("bpy", reason="bpy is not installed")
    from farm.stages.damage import damage_one, plan_items

    from parcel3d.core.io.objio import read_obj

    preset = check_preset(load_preset("damage", "puncture"))
    items = plan_items(sample_catalog[1], sample_variants, 1, seed=2)
    record = damage_one(items[0], out=str(tmp_path), preset=preset, settings=Recipe().damage, seed=2, preview=False)
    assert record["damage_types"] == ["impact", "puncture"]
    hole = record["punctures"][0]
    window = preset["impact"]["volume_min"], preset["impact"]["volume_max"]
    assert window[0] <= hole["volume_ratio_dent"] + 0.02 and hole["volume_ratio_dent"] <= window[1] + 0.02
    obj = read_obj(tmp_path / items[0]["model"] / "0000" / "model.obj")
    obb = np.asarray(items[0]["obb"]["transform"])
    local = (obj.vertices - obb[:3, 3]) @ obb[:3, :3]  # back in the box frame
    mesh = _closed(local, obj.faces)
    assert manifold_volume(local, obj.faces) / np.prod(record["extents_m"]) == pytest.approx(record["volume_ratio"],
                                                                                            rel=1e-3)
    n = face_normal(hole["face"])
    point = np.asarray(hole["point_box_m"])
    hit = mesh.ray.intersects_location([point + n * 0.2], [-n], multiple_hits=False)[0]
    assert (point - hit[0]) @ n >= 0.8 * hole["depth_m"]  # the ray into the asked point falls into the hole
    assert obj.face_uvs is not None and len(obj.vertices) > record["template"]["vertices"]  # refined around it
    json.dumps(record)  # a plain record


@pytest.fixture(scope="module")
def punctured_release(demo_recipe, tmp_path_factory):
    """A planned release whose damaged models are punctured or wet and scuffed (the ``puncture`` and
    ``wet_scuffed`` presets by weight, two damaged models per picked model)."""
    pytest.importorskip("bpy", reason="bpy is not installed")
    from conftest import plan_release, tiny_manifest

    m = tiny_manifest(demo_recipe, width=320, height=240, samples=16)
    m = m.with_values({"scenes.damaged_fraction": 1.0, "scenes.per_group": 2, "damage.per_model": 2,
                       "damage.mechanisms": {"puncture": 0.5, "wet_scuffed": 0.5}, "textures.count": 3,
                       "textures.size": 32})
    return plan_release(tmp_path_factory.mktemp("punctured") / "rel", m)


def _on_face_world(spec: dict, point_box, face: str) -> tuple[np.ndarray, np.ndarray]:
    """A point of the damaged model's box frame (``texture.box_to_file``: its OBB, where punctures and
    marks are recorded) and that face's outward normal, in the world (placed by the target's matrix)."""
    to_world = np.asarray(spec["target"]["matrix"], float) @ np.asarray(spec["texture"]["box_to_file"], float)
    centre = to_world[:3, :3] @ np.asarray(point_box, float) + to_world[:3, 3]
    normal = to_world[:3, :3] @ face_normal(face)
    return centre, normal / np.linalg.norm(normal)


def _hole_world(spec: dict) -> tuple[np.ndarray, np.ndarray]:
    """The first puncture's centre and its face's outward normal in the world."""
    hole = spec["target"]["damage"]["punctures"][0]
    return _on_face_world(spec, hole["point_box_m"], hole["face"])


def _mark_world(spec: dict) -> tuple[np.ndarray, np.ndarray]:
    """The first surface mark's centre and its face's outward normal in the world."""
    mark = spec["target"]["damage"]["surface"][0]
    axis = "xyz".index(mark["face"][1])
    point = face_normal(mark["face"]) * np.asarray(spec["texture"]["extents"]) / 2
    point[(axis + 1) % 3], point[(axis + 2) % 3] = mark["centre_m"]
    return _on_face_world(spec, point, mark["face"])


def _looking_at(spec: dict, centre: np.ndarray, normal: np.ndarray, distance: float = 0.45) -> dict:
    """``spec`` without distractors, its camera ``distance`` out along ``normal``, 8 degrees off axis,
    looking at ``centre`` (the planner aims at the whole parcel, rarely into a hole or at a stain)."""
    from conftest import rehash

    from parcel3d.core.geometry.camera import look_at

    side = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
    view = normal * np.cos(np.radians(8)) + side / np.linalg.norm(side) * np.sin(np.radians(8))
    camera = {**spec["camera"], "matrix": look_at(centre + distance * view, centre).tolist()}
    return rehash({**spec, "camera": camera, "distractors": []})


def _pixels(points_obj, R_cam, center_cam, K):
    """(n, 2) int pixel and (n,) z of object-frame points."""
    cam = points_obj @ np.asarray(R_cam).T + np.asarray(center_cam)
    uv = cam @ np.asarray(K).T
    return np.floor(uv[:, :2] / uv[:, 2:3]).astype(int), cam[:, 2]


@pytest.mark.blender
def test_a_puncture_is_a_dark_hole_in_the_render_where_the_damage_mask_says(punctured_release, tmp_path):
    from conftest import read_plan
    from PIL import Image

    from parcel3d.bl.render import render_spec
    from parcel3d.core.io import exr
    from parcel3d.core.io.objio import read_obj
    from parcel3d.core.layout import DEPTH, MASK, scene_dir_rel
    from parcel3d.core.release.validate import check_record

    specs = [s for s in read_plan(punctured_release) if s["target"]["damage"]["punctures"]]
    assert specs and all("puncture" in s["target"]["damage"]["types"] for s in specs)

    def up(s):  # how far the torn face looks up (a hole in the bottom face lies on the floor)
        return float(_hole_world(s)[1][2])

    spec = _looking_at(max(specs, key=up), *_hole_world(max(specs, key=up)))
    assert up(spec) > -0.2
    rec, _ = render_spec(spec, punctured_release)
    ann = rec["annotations"][0]
    assert ann["damage_types"] == ["impact", "puncture"]
    assert check_record(punctured_release, rec["image"], ann) == []  # the mask agrees with a ray cast of the mesh
    folder = punctured_release / scene_dir_rel(spec)
    rgb = np.asarray(Image.open(folder / "rgb.png").convert("L"), float)
    target = np.asarray(Image.open(folder / MASK)) == 1
    damaged = np.asarray(Image.open(punctured_release / ann["damage_mask_path"])) == 1
    depth = exr.read_depth(folder / DEPTH)
    # our own look at the GT mesh: straight rays into the face, at the hole and around it
    obj = read_obj(folder / "model" / "model.obj")
    mesh = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    hole = spec["target"]["damage"]["punctures"][0]
    # the hole in the GT mesh's object frame (the annotation's box, whose axes are ordered L, H, W)
    box = spec["target"]["box"]
    R_box, c_box = np.asarray(box["R_world"], float), np.asarray(box["center_world"], float)
    centre, normal = _hole_world(spec)
    point, n, r = R_box.T @ (centre - c_box), R_box.T @ normal, hole["radius_m"]
    b = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    b /= np.linalg.norm(b)
    c = np.cross(n, b)
    R_cam, center_cam = np.asarray(ann["R_cam"]), np.asarray(ann["center_cam"])
    K = np.asarray(rec["image"]["K"])

    def seen(offsets):
        """Pixels of the first hits of rays along -n at in-face offsets, where the render sees that hit."""
        starts = point + n * 0.2 + offsets[:, :1] * b + offsets[:, 1:] * c
        hits, index, _ = mesh.ray.intersects_location(starts, np.tile(-n, (len(starts), 1)), multiple_hits=False)
        px, z = _pixels(hits, R_cam, center_cam, K)
        h, w = rgb.shape
        ok = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
        px, z, hits = px[ok], z[ok], hits[ok]
        visible = np.abs(depth[px[:, 1], px[:, 0]] - z) < 0.003
        return px[visible], ((point - hits) @ n)[visible]

    grid = np.stack(np.meshgrid(np.linspace(-0.35, 0.35, 7), np.linspace(-0.35, 0.35, 7)), -1).reshape(-1, 2) * r
    floor, sunk = seen(grid)
    assert len(floor) >= 10 and (sunk >= 0.8 * hole["depth_m"]).all()  # the rays fall into a deep pocket
    angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    ring, _ = seen(np.stack([np.cos(angles), np.sin(angles)], 1) * 2.2 * hole_reach(1.0) * r)
    assert len(ring) >= 8
    inside, around = rgb[floor[:, 1], floor[:, 0]], rgb[ring[:, 1], ring[:, 0]]
    assert inside.mean() < 0.5 * np.median(around), (inside.mean(), np.median(around))  # a dark hole
    assert damaged[floor[:, 1], floor[:, 0]].all() and target[floor[:, 1], floor[:, 0]].all()  # where the mask says
    assert ann["damaged_pixels"] == int(damaged.sum()) > len(floor)
    # the datasheet sums up the damage: what made it, and the diversity of the damaged models
    from farm.release.datasheet import write_datasheet

    sheet = write_datasheet(punctured_release, [rec], into=tmp_path).read_text()
    damage = sheet[sheet.index("## Damage"):sheet.index("## Software")]
    assert "| made by `puncture` | 1 |" in damage and "| made by `impact` | 1 |" in damage
    assert "| 1 hit | 1 |" in damage and "1 damaged models used, spread 0.000" in damage and "pattern spread" in damage
    # validate's ray cast catches a mask that lies: the damaged pixels cleared, the count made to match
    Image.fromarray(np.zeros_like(damaged, np.uint8)).save(punctured_release / ann["damage_mask_path"])
    problems = check_record(punctured_release, rec["image"], {**ann, "damaged_pixels": 0})
    assert len(problems) == 1 and "disagree with a ray cast of the GT mesh" in problems[0], problems
    Image.fromarray(target.astype(np.uint8) * 4).save(punctured_release / ann["damage_mask_path"])
    problems = check_record(punctured_release, rec["image"], ann)
    assert any("holds values [4]" in p for p in problems) and any("damaged_pixels" in p for p in problems)
    Image.fromarray(damaged.astype(np.uint8) * 2).save(punctured_release / ann["damage_mask_path"])
    problems = check_record(punctured_release, rec["image"], ann)
    assert any("surface-damage pixels on a target with no surface marks" in p for p in problems), problems


def test_surface_marks_are_seeded_on_the_box_and_the_wet_board_stays_within_3_mm():
    from parcel3d.core.damage.surface import sample_marks, wet_board
    from parcel3d.core.geometry.cuboid import surface_distance

    preset = check_preset(load_preset("damage", "wet_scuffed"))
    drawn = [sample_marks(np.random.default_rng(s), preset["surface"], BOX, force=True) for s in range(60)]
    assert all(drawn) and drawn == [sample_marks(np.random.default_rng(s), preset["surface"], BOX, force=True)
                                    for s in range(60)]
    kinds = {m["kind"] for d in drawn for m in d}
    assert kinds == {"water", "scuff", "torn_label"}
    assert sample_marks(np.random.default_rng(0), {**preset["surface"], "water_p": 0.0, "scuff_p": 0.0,
                                                   "torn_label_p": 0.0}, BOX) == []
    water = next(m for d in drawn for m in d if m["kind"] == "water")
    v, f = box_template(BOX, 40)
    wet = wet_board(v, v, BOX, [water], cell=float(BOX.max()) / 40)
    moved = np.linalg.norm(wet - v, axis=1)
    assert moved.max() > 5e-4  # the board is wavy and swollen under the stain ...
    assert surface_distance(wet, BOX / 2).max() < 0.003  # ... by less than the damage mask's 3 mm
    axis = "xyz".index(water["face"][1])
    assert np.allclose(moved[~np.isclose(np.abs(v[:, axis]), BOX[axis] / 2)], 0.0)  # only its own face moves
    _closed(wet, f)


@pytest.mark.blender
def test_water_stains_and_scuffs_render_where_the_damage_mask_says(punctured_release):
    from conftest import read_plan
    from PIL import Image

    from parcel3d.bl.render import render_spec
    from parcel3d.core.damage.surface import marks_at
    from parcel3d.core.geometry.cuboid import surface_distance
    from parcel3d.core.io.objio import read_obj
    from parcel3d.core.layout import MASK, scene_dir_rel
    from parcel3d.core.look.surface_texture import nearest_face
    from parcel3d.core.release.damage_mask_check import ray_cast
    from parcel3d.core.release.validate import check_record
    from parcel3d.core.scenes.damage_mask import SHAPE, SURFACE, object_to_model_box

    specs = [s for s in read_plan(punctured_release) if s["target"]["damage"]["surface"]
             and s["target"]["damage"]["surface"][0]["kind"] == "water"]
    assert specs, "no planned scene has a water stain"
    base = max(specs, key=lambda s: float(_mark_world(s)[1][2]))
    spec = _looking_at(base, *_mark_world(base), distance=0.6)
    rec, _ = render_spec(spec, punctured_release)
    ann = rec["annotations"][0]
    assert "water" in ann["damage_types"] and ann["damage"]["hits"] == 0
    assert check_record(punctured_release, rec["image"], ann) == []
    folder = punctured_release / scene_dir_rel(spec)
    obj = read_obj(folder / "model" / "model.obj")
    dims = np.asarray(ann["dimensions"])
    # the GT mesh keeps its shape: wavy board and swollen edges stay within 3 mm of the cuboid
    assert surface_distance(obj.vertices, np.array([dims[2], dims[1], dims[0]]) / 2).max() < 0.003
    rgb = np.asarray(Image.open(folder / "rgb.png").convert("L"), float)
    target = np.asarray(Image.open(folder / MASK)) == 1
    dmask = np.asarray(Image.open(punctured_release / ann["damage_mask_path"]))
    assert not (dmask & SHAPE).any() and (dmask & SURFACE).any()
    # our own reading: cast the pixels' rays on the GT mesh, and ask the marks what lies where they hit
    ys, xs = np.nonzero(target)
    index, hits = ray_cast(trimesh.Trimesh(obj.vertices, obj.faces, process=False), rec["image"]["K"], ann["R_cam"],
                           ann["center_cam"], ys, xs)
    m = object_to_model_box(spec)
    q = hits @ m[:3, :3].T + m[:3, 3]
    faces = nearest_face(q, spec["texture"]["extents"])
    darken, pale = marks_at(q, faces, spec["target"]["damage"]["surface"])
    stained = darken < 0.9
    face = faces[stained][0] if stained.any() else -1
    dry = (darken == 1.0) & (pale == 0.0) & (faces == face)
    assert stained.sum() >= 30 and dry.sum() >= 30, (stained.sum(), dry.sum())
    yi, xi = ys[index], xs[index]
    lum_wet, lum_dry = rgb[yi[stained], xi[stained]].mean(), rgb[yi[dry], xi[dry]].mean()
    assert lum_wet < 0.9 * lum_dry, (lum_wet, lum_dry)  # a stain is darker than the dry board beside it
    assert (dmask[yi[stained], xi[stained]] & SURFACE).mean() > 0.97  # where the mask says
    # an ML user reads the same mask and types through the release loader
    from parcel3d.core.release.omni3d import merge
    from parcel3d.dataset.release import SplitView

    sample = SplitView(punctured_release, spec["split"], merge([rec], spec["split"], "test"))[0]
    assert np.array_equal(sample.objects[0].damage_mask(), dmask) and "water" in sample.objects[0].damage_types
    # validate catches a mask that lost its surface bits
    Image.fromarray((dmask & SHAPE).astype(np.uint8)).save(punctured_release / ann["damage_mask_path"])
    problems = check_record(punctured_release, rec["image"], {**ann, "damaged_pixels": int((dmask & SHAPE > 0).sum())})
    assert any("water stain, a scuff or a torn label corner" in p for p in problems), problems
    # a scene spec whose mark lost a key is one line, not a traceback; the loader refuses a mask of another kind
    import json

    from parcel3d.dataset.release import ReleaseError

    doc = json.loads((folder / "annotations.json").read_text())
    del doc["spec"]["target"]["damage"]["surface"][0]["radius_m"]
    (folder / "annotations.json").write_text(json.dumps(doc))
    problems = check_record(punctured_release, rec["image"], ann)
    assert any("annotations.json" in p and "radius_m" in p for p in problems), problems
    Image.fromarray(np.zeros(dmask.shape + (3,), np.uint8)).save(punctured_release / ann["damage_mask_path"])
    with pytest.raises(ReleaseError, match="not 8-bit grey"):
        sample.objects[0].damage_mask()
