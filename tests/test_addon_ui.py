"""The Parcel3D sidebar: every panel draws against a recording layout, every operator polls and runs."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import REPO

pytestmark = pytest.mark.blender
bpy = pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")

# Expected poll in an empty file / with a selected, active UV-mapped cube.
POLLS = {
    "import_gso": (True, True), "classify_selected": (False, True), "make_variants": (False, True),
    "simulate_damage": (False, True), "apply_damage": (False, False), "save_damage_preset": (True, True),
    "quantify_damage": (False, True),
    "import_preset": (True, True), "export_preset": (True, True),
    "apply_cardboard": (False, True), "add_decal": (False, True), "clear_decals": (False, False),
    "sample_scene": (True, True), "load_scene_spec": (False, False), "save_scene_spec": (False, False),
    "render_scene_spec": (False, False),
    "farm_job": (True, True), "cancel_job": (False, False), "open_release_folder": (True, True),
}
ICONS = set(bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items.keys())


class _OperatorProps:
    def __init__(self, rna, record):
        object.__setattr__(self, "_rna", rna)
        object.__setattr__(self, "_record", record)

    def __setattr__(self, name, value):
        assert name in self._rna.properties, f"operator {self._rna.identifier} has no property {name!r}"
        self._record.append(("operator property", name, value))


class RecordingLayout:
    """Stands in for UILayout: checks every property, operator and icon name a panel uses."""

    def __init__(self, record):
        self.record = record
        self.enabled = self.active = True
        self.alert, self.scale_y = False, 1.0

    def _icon(self, kw):
        assert kw.get("icon", "NONE") in ICONS, f"unknown icon {kw.get('icon')!r}"

    def row(self, **kw):
        return RecordingLayout(self.record)

    column = box = split = row

    def label(self, text="", **kw):
        self._icon(kw)
        self.record.append(("label", text))

    def separator(self, **kw):
        pass

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self._icon(kw)
        self.record.append(("prop", name))

    def operator(self, idname, **kw):
        module, name = idname.split(".")
        rna = getattr(getattr(bpy.ops, module), name).get_rna_type()  # KeyError when not registered
        self._icon(kw)
        self.record.append(("operator", idname))
        return _OperatorProps(rna, self.record)

    def progress(self, factor=0.0, type="BAR", text=""):
        assert 0.0 <= factor <= 1.0 and type in ("BAR", "RING")
        self.record.append(("progress", text))


def draw_all(context=None) -> list:
    record = []
    for panel in ("assets", "damage", "material", "scene", "farm"):
        cls = getattr(bpy.types, f"PARCEL3D_PT_{panel}")
        cls.draw(SimpleNamespace(layout=RecordingLayout(record)), context or bpy.context)
    return record


def _cube(bpy):
    bpy.ops.mesh.primitive_cube_add(size=1.0)  # UV-mapped, active and selected
    ob = bpy.context.active_object
    ob.scale = (0.4, 0.3, 0.2)
    bpy.ops.object.transform_apply(scale=True)
    return ob


@pytest.fixture
def output(tmp_path, monkeypatch):
    """The add-on's output folder (a preference) pointed at a temp folder."""
    from parcel3d.ui import preferences

    monkeypatch.setattr(preferences._DEFAULTS, "output_folder", str(tmp_path / "release"))
    return tmp_path / "release"


def test_panels_are_in_pipeline_order_in_the_parcel3d_tab(blender):
    panels = [getattr(bpy.types, f"PARCEL3D_PT_{p}") for p in ("assets", "damage", "material", "scene", "farm")]
    assert [p.bl_order for p in panels] == sorted(p.bl_order for p in panels)
    assert all(p.bl_category == "Parcel3D" and p.bl_region_type == "UI" for p in panels)


def test_every_panel_draws_with_existing_properties_and_operators(blender, output):
    empty = draw_all()
    ops = {r[1] for r in empty if r[0] == "operator"}
    assert {"parcel3d.import_gso", "parcel3d.simulate_damage", "parcel3d.apply_cardboard", "parcel3d.add_decal",
            "parcel3d.sample_scene", "parcel3d.load_scene_spec", "parcel3d.farm_job", "parcel3d.quantify_damage"} <= ops
    # the states that show more: a cardboard object's shader inputs, a loaded spec, a running job
    ob = _cube(bpy)
    assert bpy.ops.parcel3d.apply_cardboard() == {"FINISHED"}
    bpy.context.scene["parcel3d_spec"] = json.dumps({"scene_id": "train_000001", "category": "normal box",
                                                     "target": {"model": "M"}, "texture": {"kind": "cardboard"},
                                                     "decals": []})
    bpy.context.scene.parcel3d.job_running = True
    full = draw_all()
    props = [r[1] for r in full if r[0] == "prop"]
    assert "default_value" in props and props.count("default_value") == len(ob.active_material.node_tree.nodes[
        "Cardboard"].inputs) - 1  # every shader input but the coordinates
    assert ("operator", "parcel3d.render_scene_spec") in full and ("operator", "parcel3d.cancel_job") in full
    assert any(r[0] == "progress" for r in full)


def test_a_missing_property_fails_the_recording_layout(blender):
    layout = RecordingLayout([])
    with pytest.raises(AssertionError, match="no property 'no_such_setting'"):
        layout.prop(bpy.context.scene.parcel3d, "no_such_setting")
    with pytest.raises(KeyError):
        layout.operator("parcel3d.no_such_operator")
    with pytest.raises(AssertionError, match="unknown icon"):
        layout.label(text="x", icon="NOT_AN_ICON")


def test_every_operator_polls_as_documented(blender):
    registered = {cls.bl_idname.split(".")[1] for cls in __import__("parcel3d.ui", fromlist=["OPERATORS"]).OPERATORS}
    assert registered == set(POLLS), "an operator without a poll expectation (add it to POLLS and test it)"
    for name, (empty, _) in POLLS.items():
        assert getattr(bpy.ops.parcel3d, name).poll() is empty, name
    _cube(bpy)
    for name, (_, with_cube) in POLLS.items():
        assert getattr(bpy.ops.parcel3d, name).poll() is with_cube, name


def test_quantify_colours_a_dented_box_and_shows_its_numbers(blender):
    import sys

    from parcel3d.bl.mesh import new_mesh
    from parcel3d.core.damage.sim_mesh import box_template

    sys.path.insert(0, str(REPO / "tests"))
    from analysis_synth import dent

    ext = np.array([0.4, 0.3, 0.2])
    v, f = box_template(ext, 20)
    v = dent(v, 0, 1.0, ext, 0.03, 0.06)  # pressed into the +x face
    ob = bpy.data.objects.new("Box_damaged", new_mesh("Box_damaged", v, f))
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    ob["parcel3d_extents"] = ext.tolist()
    assert bpy.ops.parcel3d.quantify_damage() == {"FINISHED"}
    q = json.loads(ob["parcel3d_quantified"])
    assert len(q["regions"]) == 1 and q["regions"][0]["faces"] == ["+x"]
    assert q["regions"][0]["depth_cm"] == pytest.approx(3.0, rel=0.1) and q["volume_ratio"] < 1.0  # 2 cm cells
    attr = ob.data.color_attributes["Deformation"]
    assert attr.domain == "POINT" and ob.data.color_attributes.active_color.name == "Deformation"
    rgba = np.empty(len(v) * 4, np.float32)
    attr.data.foreach_get("color", rgba)
    rgba = rgba.reshape(-1, 4)
    on_x = (v[:, 0] > 0) & (np.abs(v[:, 1]) < 0.15 - 1e-6) & (np.abs(v[:, 2]) < 0.1 - 1e-6)  # the +x face inside
    deepest = int(np.argmin(np.where(on_x, v[:, 0], np.inf)))  # pressed in most
    assert rgba[deepest, 0] > 0.1 and rgba[deepest, 0] > 5 * max(rgba[deepest, 1], rgba[deepest, 2])  # deep red
    untouched = int(np.argmin(v[:, 0]))
    assert np.allclose(rgba[untouched, :3], rgba[untouched, 0], atol=0.02) and rgba[untouched, 0] > 0.8  # white
    labels = [r[1] for r in draw_all() if r[0] == "label"]
    assert any(t.startswith(f"Region 1: face +x, {q['regions'][0]['depth_cm']:.1f} cm deep") for t in labels), labels
    # without a recorded box the mesh's own bounds are the cuboid; a mesh without faces is refused
    del ob["parcel3d_extents"]
    assert bpy.ops.parcel3d.quantify_damage() == {"FINISHED"}
    bare = bpy.data.objects.new("Bare", new_mesh("Bare", np.eye(3), np.zeros((0, 3), int)))
    bpy.context.scene.collection.objects.link(bare)
    bpy.context.view_layer.objects.active = bare
    with pytest.raises(RuntimeError, match="Bare: mesh has no faces to quantify"):
        bpy.ops.parcel3d.quantify_damage()


def test_apply_cardboard_uses_the_presets_draw(blender):
    from parcel3d.core.look.cardboard import node_inputs, sample_parameters
    from parcel3d.ui.presets_store import load

    ob = _cube(bpy)
    settings = bpy.context.scene.parcel3d
    settings.cardboard_preset, settings.cardboard_index = "grey_recycled", 4
    assert bpy.ops.parcel3d.apply_cardboard() == {"FINISHED"}
    group = ob.active_material.node_tree.nodes["Cardboard"]
    want = node_inputs(sample_parameters([load("cardboard", "grey_recycled")], settings.seed, 4))
    assert group.inputs["Fibre Noise"].default_value == pytest.approx(want["Fibre Noise"], abs=1e-6)
    assert tuple(group.inputs["Base Tint"].default_value) == pytest.approx(want["Base Tint"], abs=1e-6)


def _face_island(ob, polygon: int, size: int) -> np.ndarray:
    """Texels of the polygon's UV island, rasterised independently with PIL."""
    from PIL import Image, ImageDraw

    me = ob.data
    poly = me.polygons[polygon]
    uv = [me.uv_layers.active.data[i].uv for i in poly.loop_indices]
    img = Image.new("L", (size, size))
    ImageDraw.Draw(img).polygon([(u * size - 0.5, (1 - v) * size - 0.5) for u, v in uv], fill=1)
    return np.asarray(img).astype(bool)


def _face_islands(ob, size: int) -> np.ndarray:
    out = np.zeros((size, size), bool)
    for k in range(len(ob.data.polygons)):
        out |= _face_island(ob, k, size)
    return out


def test_add_decal_paints_only_inside_the_active_face_over_the_live_shader(blender, tmp_path):
    from parcel3d.bl.look_gui import PAINTED_SIZE

    ob = _cube(bpy)
    assert bpy.ops.parcel3d.apply_cardboard() == {"FINISHED"}
    ob.active_material.node_tree.nodes["Cardboard"].inputs["Fibre Noise"].default_value = 0.9  # an artist's tweak
    top = max(range(len(ob.data.polygons)), key=lambda i: ob.data.polygons[i].normal.z)
    ob.data.polygons.active = top
    settings = bpy.context.scene.parcel3d
    settings.decal_kind, settings.decal_scale = "shipping", 0.5
    assert bpy.ops.parcel3d.clear_decals.poll() is False
    assert bpy.ops.parcel3d.add_decal() == {"FINISHED"}
    record = json.loads(ob["parcel3d_decals"])[0]
    assert record["face"] == "+z" and record["kind"] == "shipping"
    nodes = ob.active_material.node_tree.nodes
    assert nodes["Cardboard"].inputs["Fibre Noise"].default_value == pytest.approx(0.9)  # still live, tweak kept
    layer = nodes["Decals"].image
    w, h = layer.size
    assert (w, h) == (PAINTED_SIZE, PAINTED_SIZE)
    px = np.empty(w * h * 4, np.float32)
    layer.pixels.foreach_get(px)
    alpha = px.reshape(h, w, 4)[::-1, :, 3]
    island = _face_island(ob, top, w)
    grown = np.zeros_like(island)  # one texel of slack for the island's edge
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            grown |= np.roll(np.roll(island, dy, 0), dx, 1)
    covered = _face_islands(ob, w)
    painted = (alpha > 0.5) & covered  # outside every island the layer is only fill
    assert painted.sum() > 1000 and not (painted & ~grown).any()
    assert bpy.ops.parcel3d.clear_decals() == {"FINISHED"}
    assert "Decals" not in ob.active_material.node_tree.nodes
    # a decal that would cross the face's edge is refused with the reason
    settings.decal_scale, settings.decal_offset = 0.9, (0.45, 0.0)
    with pytest.raises(RuntimeError, match="cross the edge of face"):
        bpy.ops.parcel3d.add_decal()


def test_add_decal_needs_uvs(blender):
    from parcel3d.bl.mesh import new_mesh

    ob = bpy.data.objects.new("Bare", new_mesh("Bare", np.eye(3), np.array([[0, 1, 2]])))
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    assert bpy.ops.parcel3d.add_decal.poll() is False


def test_presets_export_and_import_round_trip(blender, tmp_path):
    from parcel3d.core.config.presets import load_preset
    from parcel3d.ui.presets_store import user_folder

    settings = bpy.context.scene.parcel3d
    settings.cardboard_preset = "white_mailer"
    path = tmp_path / "my_mailer.json"
    assert bpy.ops.parcel3d.export_preset(kind="cardboard", filepath=str(path)) == {"FINISHED"}
    assert bpy.ops.parcel3d.import_preset(kind="cardboard", filepath=str(path)) == {"FINISHED"}
    try:
        assert settings.cardboard_preset == "user:my_mailer"
        a, b = load_preset("cardboard", "white_mailer"), load_preset("cardboard", "user:my_mailer")
        assert {k: v for k, v in a.items() if k != "_name"} == {k: v for k, v in b.items() if k != "_name"}
        path.write_text(json.dumps({"sparkle": 1}))
        with pytest.raises(RuntimeError, match="unknown key 'sparkle'"):
            bpy.ops.parcel3d.import_preset(kind="cardboard", filepath=str(path))
    finally:
        (user_folder("cardboard") / "my_mailer.json").unlink(missing_ok=True)


def test_open_release_folder_and_cancel_without_a_job(blender, output):
    assert bpy.ops.parcel3d.open_release_folder() == {"FINISHED"}
    assert output.is_dir()
    assert bpy.ops.parcel3d.cancel_job.poll() is False


def test_job_progress_is_read_from_the_farms_progress_bar(tmp_path):
    import sys

    from parcel3d.ui.jobs import Job

    log = tmp_path / "job.log"
    job = Job("render", [sys.executable, "-c", "import time; time.sleep(30)"], log)
    job.start(tmp_path)
    log.write_text("render shard 0/1:  25%|##   | 3/12 [00:04<00:12,  1.1s/scene]\r"
                   "render shard 0/1:  42%|####  | 5/12 [00:06<00:09,  1.1s/scene]")
    done, fraction = job.poll()
    assert not done and fraction == pytest.approx(5 / 12)
    job.cancel()
    assert job.poll()[0] and job.returncode != 0


def test_farm_job_bakes_a_texture_set_in_the_background(blender, output):
    settings = bpy.context.scene.parcel3d
    settings.bake_count, settings.bake_size = 2, 16
    assert bpy.ops.parcel3d.farm_job(kind="textures") == {"FINISHED"}
    index = json.loads((output / "assets" / "textures" / "textures.json").read_text())
    assert [i["file"] for i in index["items"]] == ["board_0000.png", "board_0001.png"]
    assert settings.job_running is False and settings.job_progress == 1.0
    # rendering before planning fails, saying why
    with pytest.raises(RuntimeError, match="render stopped"):
        bpy.ops.parcel3d.farm_job(kind="render")


def test_sample_scene_is_the_farms_scene(blender, output, planned, specs):
    from conftest import copy_release

    copy_release(planned, output)  # the release folder alone: no checkout, manifest or asset roots needed
    settings = bpy.context.scene.parcel3d
    settings.scene_index, settings.seed = 3, 11
    assert bpy.ops.parcel3d.sample_scene() == {"FINISHED"}
    scene = bpy.context.window.scene
    assert json.loads(scene["parcel3d_spec"]) == specs[3]  # exactly the plan's scene 3
    assert scene.parcel3d.seed == 11  # the panels' values follow into the new scene
    target = [ob for ob in scene.objects if ob.get("parcel3d_role") == "target"]
    assert len(target) == 1 and target[0].pass_index == 1 and scene.camera is not None
    # a second scene of the same plan into the same file: its objects get other names, the roles still hold
    bpy.context.scene.parcel3d.scene_index = 4
    assert bpy.ops.parcel3d.sample_scene() == {"FINISHED"}
    second = bpy.context.window.scene
    assert second != scene and json.loads(second["parcel3d_spec"]) == specs[4]
    assert sum(ob.get("parcel3d_role") == "target" for ob in second.objects) == 1


def test_spec_round_trip_gives_the_farms_pixels(blender, release, output):
    from PIL import Image

    out, chosen = release
    bpy.ops.wm.read_factory_settings(use_empty=False)  # an artist's file: the default cube scene
    settings = bpy.context.scene.parcel3d
    settings.spec_path, settings.spec_line = str(out / "specs" / "scenes.jsonl"), 1
    assert bpy.ops.parcel3d.load_scene_spec() == {"FINISHED"}
    scene = bpy.context.window.scene
    assert scene.name == chosen[0]["scene_id"] and "Cube" in bpy.data.objects  # the artist's work is kept
    assert bpy.ops.parcel3d.render_scene_spec() == {"FINISHED"}
    rel = f"scenes/{chosen[0]['split']}/{chosen[0]['scene_id']}"
    gui = out / "gui" / f"{chosen[0]['scene_id']}-{chosen[0]['hash'][:10]}"
    farm_rgb = np.asarray(Image.open(out / rel / "rgb.png"))
    gui_rgb = np.asarray(Image.open(gui / "rgb.png"))
    assert np.array_equal(farm_rgb, gui_rgb)
    assert (out / rel / "mask.png").read_bytes() == (gui / "mask.png").read_bytes()


def test_save_scene_spec_records_what_the_artist_moved(blender, release, tmp_path):
    from parcel3d.core.scenes.spec import parse_spec_line, spec_hash

    out, chosen = release
    settings = bpy.context.scene.parcel3d
    settings.spec_path, settings.spec_line = str(out / "specs" / "scenes.jsonl"), 3
    assert bpy.ops.parcel3d.load_scene_spec() == {"FINISHED"}
    scene = bpy.context.window.scene
    target = next(ob for ob in scene.objects if ob.get("parcel3d_role") == "target")
    target.location.x += 0.1
    target.rotation_euler.z += math.radians(30)
    scene.render.resolution_x = 200
    path = tmp_path / "moved.jsonl"
    assert bpy.ops.parcel3d.save_scene_spec(filepath=str(path)) == {"FINISHED"}
    spec = parse_spec_line(path.read_text().strip(), str(path))
    assert spec["hash"] == spec_hash(spec) and spec["render"]["width"] == 200
    old, new = chosen[2]["target"], spec["target"]
    # the box follows the parcel: independent check with the object's own world matrix
    m = np.array(target.matrix_world)
    c_local = np.linalg.inv(np.asarray(old["matrix"])) @ np.append(old["box"]["center_world"], 1.0)
    assert np.allclose(new["box"]["center_world"], (m @ c_local)[:3], atol=1e-6)
    R_local = np.asarray(old["matrix"])[:3, :3].T @ np.asarray(old["box"]["R_world"])
    assert np.allclose(new["box"]["R_world"], m[:3, :3] @ R_local, atol=1e-6)
    target.scale = (2, 2, 2)
    with pytest.raises(RuntimeError, match="is scaled"):
        bpy.ops.parcel3d.save_scene_spec(filepath=str(path))


def test_addon_source_uses_relative_imports_only():
    import re

    offenders = []
    for path in (REPO / "blender_addon" / "parcel3d").rglob("*.py"):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if re.match(r"\s*(from|import) parcel3d\b", line):
                offenders.append(f"{path.relative_to(REPO)}:{n}")
    assert offenders == []
