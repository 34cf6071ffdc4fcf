"""The add-on's Assets operators in a real bpy session: same results as the farm."""

import json

import numpy as np
import pytest

from conftest import REPO

pytestmark = pytest.mark.blender


def _select_only(bpy, ob):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    ob.select_set(True)
    bpy.context.view_layer.objects.active = ob


def test_register_unregister_leaves_nothing(blender):
    bpy = blender
    assert hasattr(bpy.types, "PARCEL3D_PT_assets") and hasattr(bpy.types.Scene, "parcel3d")
    import parcel3d

    parcel3d.unregister()
    try:
        assert not hasattr(bpy.types, "PARCEL3D_PT_assets") and not hasattr(bpy.types.Scene, "parcel3d")
        assert not hasattr(bpy.ops.parcel3d, "import_gso") or "parcel3d.import_gso" not in dir(bpy.ops.parcel3d)
    finally:
        parcel3d.register()


def test_import_gso_folder_with_zips_and_texture(blender, sample_pack):
    bpy = blender
    assert bpy.ops.parcel3d.import_gso(directory=str(sample_pack)) == {"FINISHED"}
    names = {ob.name for ob in bpy.data.objects}
    assert "Bounce_Rubber_Ball" in names and "Trailrunner_Shoebox_42" in names and len(names) == 24
    ob = bpy.data.objects["Polar_Fizz_Cola_12_Pack"]
    image_nodes = [n for n in ob.active_material.node_tree.nodes if n.type == "TEX_IMAGE"]
    assert image_nodes and image_nodes[0].image.size[0] == 512
    assert ob.data.uv_layers.active is not None
    assert bpy.context.view_layer.objects.active is not None


def test_import_reports_errors_and_cancels_when_nothing_imports(blender, tmp_path):
    bpy = blender
    (tmp_path / "Broken/meshes").mkdir(parents=True)
    (tmp_path / "Broken/meshes/model.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 3\n")
    with pytest.raises(RuntimeError, match="vertex index 3 out of range"):
        bpy.ops.parcel3d.import_gso(directory=str(tmp_path))
    assert len(bpy.data.objects) == 0


def test_missing_texture_is_a_warning(blender, shared_dir):
    bpy = blender
    src = shared_dir / "gso_sample" / "Vans_Cereal_Honey_Nut_Crunch_11_oz_box"
    assert bpy.ops.parcel3d.import_gso(directory=str(src)) == {"FINISHED"}
    ob = bpy.data.objects["Vans_Cereal_Honey_Nut_Crunch_11_oz_box"]
    assert not [n for n in ob.active_material.node_tree.nodes if n.type == "TEX_IMAGE"]
    assert bpy.ops.parcel3d.classify_selected() == {"FINISHED"} and ob["parcel3d_class"] == "picked"


def test_classify_matches_the_catalog(blender, sample_pack, sample_catalog, demo_recipe):
    bpy = blender
    bpy.context.scene.parcel3d.seed = demo_recipe.seed
    assert bpy.ops.parcel3d.classify_selected.poll() is False  # nothing selected yet
    bpy.ops.parcel3d.import_gso(directory=str(sample_pack))
    for ob in bpy.data.objects:
        ob.select_set(True)
    assert bpy.ops.parcel3d.classify_selected() == {"FINISHED"}
    _, doc = sample_catalog
    for m in doc["models"]:
        ob = bpy.data.objects[m["name"]]
        assert ob["parcel3d_class"] == m["class"]
        # Blender stores float32 coordinates, which shifts the area-weighted samples slightly:
        # the scores agree to within sampling noise, the classes exactly
        assert ob["parcel3d_chamfer"] == pytest.approx(m["chamfer"], rel=0.05, abs=2e-3)
        assert ob["parcel3d_normal_consistency"] == pytest.approx(m["normal_consistency"], abs=5e-3)


def test_make_variants_uses_the_farms_factors(blender, sample_pack, sample_catalog, demo_recipe, tmp_path):
    from farm.stages.variants import run_variants
    from parcel3d.core.io.objio import read_obj

    bpy = blender
    bpy.context.scene.parcel3d.seed = demo_recipe.seed
    name = "Brightwave_Router_AX3000"
    bpy.ops.parcel3d.import_gso(directory=str(sample_pack / name))
    ob = bpy.data.objects[name]
    _select_only(bpy, ob)
    assert bpy.ops.parcel3d.make_variants() == {"FINISHED"}
    variants = sorted(bpy.data.collections["Parcel3D variants"].objects, key=lambda o: o.name)
    assert len(variants) == 10
    catalog_path, _ = sample_catalog
    out = tmp_path / "scaled"
    run_variants(catalog_path, out, demo_recipe, workers=1)
    record = json.loads((out / name / "variants.json").read_text())
    for gui, farm_v in zip(variants, record["variants"]):
        assert list(gui["parcel3d_factors"]) == pytest.approx(farm_v["factors"], abs=1e-9)
        farm_mesh = read_obj(out / name / farm_v["file"])
        co = np.empty(len(gui.data.vertices) * 3)
        gui.data.vertices.foreach_get("co", co)
        # the GUI copy is shifted along +X for display; its shape equals the farm's file
        offset = np.array(gui.matrix_world.translation)
        assert co.reshape(-1, 3) == pytest.approx(farm_mesh.vertices, abs=2e-6)
        assert offset[1:] == pytest.approx([0, 0]) and offset[0] > 0


def test_panel_is_in_the_parcel3d_tab(blender):
    bpy = blender
    panel = bpy.types.PARCEL3D_PT_assets
    assert panel.bl_category == "Parcel3D" and panel.bl_space_type == "VIEW_3D" and panel.bl_region_type == "UI"


@pytest.fixture
def gui_release(demo_recipe, tmp_path, monkeypatch):
    """The add-on's output folder, holding the recipe (a planned release's specs/manifest.json)."""
    from parcel3d.core.config.manifest import release_manifest
    from parcel3d.ui import preferences

    out = tmp_path / "gui_release"
    (out / "specs").mkdir(parents=True)
    # presets at test resolution need more tries now and then
    recipe = release_manifest(demo_recipe.with_values({"damage.max_retries": 12}))
    (out / "specs" / "manifest.json").write_text(json.dumps(recipe))
    monkeypatch.setattr(preferences._DEFAULTS, "output_folder", str(out))
    return out


def _quick_preset(base: str = "paper") -> str:
    """A shipped damage preset at test resolution, saved as the user's (the GUI and the farm read it
    by the same key)."""
    from parcel3d.core.config.presets import load_preset
    from parcel3d.ui.presets_store import save

    preset = load_preset("damage", base)
    # coarse for speed, not coarser: at 10 cells the board is too stiff for corner_drop to dent the
    # cola 12-pack into the window in 13 tries (at the shipped 20 cells it lands within its tries on
    # every variant `farm bench drops` runs)
    preset["template"]["cells_longest"] = 12
    save("damage", f"quick_{base}", preset)
    return f"user:quick_{base}"


def test_gui_damage_is_the_farms_byte_for_byte(blender, sample_pack, sample_catalog, sample_variants, demo_recipe,
                                               gui_release, tmp_path):
    from farm.stages.damage import damage_one, plan_items
    from parcel3d.core.damage.drop import check_preset
    from parcel3d.core.config.presets import load_preset
    from parcel3d.ui.presets_store import user_folder

    bpy = blender
    key = _quick_preset()
    try:
        settings = demo_recipe.with_values({"damage.max_retries": 12}).damage
        item = plan_items(sample_catalog[1], sample_variants, 1, seed=demo_recipe.seed)[0]  # k = 0
        farm = damage_one(item, out=str(tmp_path / "farm"), preset=check_preset(load_preset("damage", key)),
                          settings=settings, seed=demo_recipe.seed, preview=False)
        # the same model, variant, preset and seed through the Damage panel
        bpy.ops.parcel3d.import_gso(directory=str(sample_pack / item["model"]))
        source = bpy.data.objects[item["model"]]
        _select_only(bpy, source)
        assert bpy.ops.parcel3d.make_variants() == {"FINISHED"}
        variant = next(o for o in bpy.data.collections["Parcel3D variants"].objects
                       if o["parcel3d_variant"] == item["variant"]["index"])
        _select_only(bpy, variant)
        bpy.context.scene.parcel3d.damage_preset = key
        assert bpy.ops.parcel3d.simulate_damage() == {"FINISHED"}
        gui = gui_release / "assets" / "damaged" / item["model"] / "0000"
        ours = tmp_path / "farm" / item["model"] / "0000"
        for name in ("model.obj", "damage.json"):
            assert (gui / name).read_bytes() == (ours / name).read_bytes(), name
        drop = bpy.context.view_layer.objects.active
        assert drop["parcel3d_frame"] == farm["frame"] and drop["parcel3d_volume_ratio"] == farm["volume_ratio"]
        assert drop.data.uv_layers and drop.data.materials[0] == variant.data.materials[0]  # textured, as the farm
    finally:
        (user_folder("damage") / "quick_paper.json").unlink(missing_ok=True)


@pytest.mark.parametrize("preset", ["paper", "corner_drop", "flat_crush", "soft_mailer", "crush_stack"])
def test_what_simulate_reports_is_what_apply_keeps(blender, sample_pack, gui_release, preset):
    from parcel3d.core.geometry.volume import manifold_volume

    bpy = blender
    bpy.ops.parcel3d.import_gso(directory=str(sample_pack / "Polar_Fizz_Cola_12_Pack"))
    ob = bpy.data.objects["Polar_Fizz_Cola_12_Pack"]
    _select_only(bpy, ob)
    settings = bpy.context.scene.parcel3d
    assert bpy.ops.parcel3d.apply_damage.poll() is False
    from parcel3d.ui.presets_store import user_folder

    settings.damage_preset = _quick_preset(preset)  # the shipped preset at test resolution
    try:
        assert bpy.ops.parcel3d.simulate_damage() == {"FINISHED"}
    finally:
        (user_folder("damage") / f"quick_{preset}.json").unlink(missing_ok=True)
    drop = bpy.context.view_layer.objects.active
    reported = (drop["parcel3d_frame"], drop["parcel3d_volume_ratio"], drop["parcel3d_impact_face"])
    assert drop.name == "Polar_Fizz_Cola_12_Pack_drop" and 0.75 <= reported[1] <= 0.9 + 0.02
    scene_state = (bpy.context.scene.frame_start, bpy.context.scene.frame_end, bpy.context.scene.frame_current)
    assert bpy.ops.parcel3d.apply_damage() == {"FINISHED"}
    damaged = bpy.data.objects["Polar_Fizz_Cola_12_Pack_damaged"]
    assert (damaged["parcel3d_frame"], damaged["parcel3d_volume_ratio"], damaged["parcel3d_impact_face"]) == reported
    # measured again, independently: the applied mesh's volume against the original cuboid's
    co = np.empty(len(damaged.data.vertices) * 3)
    damaged.data.vertices.foreach_get("co", co)
    faces = np.array([p.vertices[:] for p in damaged.data.polygons])
    ratio = manifold_volume(co.reshape(-1, 3), faces) / np.prod(damaged["parcel3d_extents"])
    assert ratio == pytest.approx(reported[1], abs=2e-3)
    # nothing of the simulation is left in the artist's file, and its timeline is as it was
    assert not [o.name for o in bpy.data.objects if "ground" in o.name.lower() or o.name.endswith("_drop")]
    assert [s.name for s in bpy.data.scenes] == [bpy.context.scene.name]
    assert (bpy.context.scene.frame_start, bpy.context.scene.frame_end, bpy.context.scene.frame_current) == scene_state


def test_damage_panel_saves_a_preset(blender, sample_pack):
    bpy = blender
    settings = bpy.context.scene.parcel3d
    settings.damage_preset = "flat_crush"
    assert settings.damage_height == pytest.approx(1.7)  # the preset's values fill the fields
    settings.damage_override = True
    settings.damage_height = 0.9
    settings.damage_orientation = "edge"
    settings.damage_cells = 9
    assert bpy.ops.parcel3d.save_damage_preset(name="gentle") == {"FINISHED"}
    from parcel3d.ui.damage_presets import load
    from parcel3d.ui.presets_store import user_folder

    saved = load("user:gentle")
    assert saved["drop"]["height_m"] == [pytest.approx(0.9)] * 2 and saved["drop"]["orientation"] == "edge"
    assert saved["template"]["cells_longest"] == 9
    assert (user_folder("damage") / "gentle.json").is_file()
    assert not (REPO / "blender_addon/parcel3d/presets/damage/gentle.json").exists()
    # the farm reads the very same file by the same key
    from parcel3d.core.damage.drop import check_preset
    from parcel3d.core.config.presets import load_preset

    assert check_preset(load_preset("damage", "user:gentle")) == saved
    (user_folder("damage") / "gentle.json").unlink()
    # an impact preset shows and saves its own values
    settings.damage_preset = "fork_tine"
    assert settings.damage_mechanism == "impact" and settings.damage_tool == "tine"
    settings.damage_depth, settings.damage_face = 0.25, "+z"
    assert bpy.ops.parcel3d.save_damage_preset(name="tine_top") == {"FINISHED"}
    saved = load("user:tine_top")
    assert saved["mechanism"] == "impact" and saved["impact"]["depth_rel"] == [pytest.approx(0.25)] * 2
    assert saved["impact"]["face"] == "+z" and saved["impact"]["tool"] == "tine"
    (user_folder("damage") / "tine_top.json").unlink()
    # a puncture's chance to tear through, and a sequence's number of hits
    settings.damage_preset = "puncture"
    assert settings.damage_mechanism == "impact" and settings.damage_puncture == pytest.approx(1.0)
    settings.damage_puncture = 0.5
    assert bpy.ops.parcel3d.save_damage_preset(name="half_torn") == {"FINISHED"}
    assert load("user:half_torn")["impact"]["puncture_p"] == pytest.approx(0.5)
    (user_folder("damage") / "half_torn.json").unlink()
    settings.damage_preset = "several_hits"
    assert settings.damage_mechanism == "sequence" and settings.damage_hits == 3
    settings.damage_hits = 2
    assert bpy.ops.parcel3d.save_damage_preset(name="two_hits") == {"FINISHED"}
    saved = load("user:two_hits")
    assert saved["sequence"]["hits"] == [2, 2] and "_hits" not in json.loads(
        (user_folder("damage") / "two_hits.json").read_text())
    (user_folder("damage") / "two_hits.json").unlink()
    # surface marks on any preset
    settings.damage_preset = "wet_scuffed"
    assert settings.damage_mechanism == "surface" and settings.damage_water == pytest.approx(0.6)
    settings.damage_scuff = 0.0
    assert bpy.ops.parcel3d.save_damage_preset(name="wet_only") == {"FINISHED"}
    saved = load("user:wet_only")["surface"]
    assert saved["scuff_p"] == 0.0 and saved["water_p"] == pytest.approx(0.6) and saved["scuffs"] == [1, 3]
    (user_folder("damage") / "wet_only.json").unlink()
