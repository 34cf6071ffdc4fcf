"""The add-on as an artist's tool: work survives save and reopen, several scenes live in one file,
imports are laid out side by side, and refusals say why (issue "The add-on as an artist's tool")."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

pytestmark = pytest.mark.blender
bpy = pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")

# Renders the open file's scene small and writes its pixels; used before saving and after reopening.
RENDER = r'''
import sys, bpy, numpy as np
def render(path):
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 4
    scene.cycles.seed = 1
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 96, 72, 100
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
'''

BUILD = RENDER + r'''
sys.path.insert(0, sys.argv[1]); import farm, parcel3d
from mathutils import Matrix
pack, blend, png, data = sys.argv[2:6]
bpy.ops.wm.read_factory_settings(use_empty=True)
parcel3d.register()
s = bpy.context.scene.parcel3d
bpy.ops.parcel3d.import_gso(directory=pack + "/Polar_Fizz_Cola_12_Pack")
bpy.ops.parcel3d.import_gso(directory=pack + "/Dr_Gruen_Mint_Tea")
box, tea = bpy.data.objects["Polar_Fizz_Cola_12_Pack"], bpy.data.objects["Dr_Gruen_Mint_Tea"]
for ob in bpy.context.selected_objects: ob.select_set(False)
box.select_set(True); bpy.context.view_layer.objects.active = box
assert bpy.ops.parcel3d.apply_cardboard() == {"FINISHED"}
polys = box.data.polygons
polys.active = max(range(len(polys)), key=lambda i: polys[i].area)  # the decal goes on that box face
assert bpy.ops.parcel3d.add_decal() == {"FINISHED"}
for ob in bpy.context.selected_objects: ob.select_set(False)
tea.select_set(True); bpy.context.view_layer.objects.active = tea
from parcel3d.core.config.presets import load_preset
from parcel3d.ui.presets_store import save
p = load_preset("damage", "paper"); p["template"]["cells_longest"] = 14  # coarser is stiffer: no dent in 5 tries
save("damage", "quick_reopen", p)
s.damage_preset = "user:quick_reopen"
assert bpy.ops.parcel3d.simulate_damage() == {"FINISHED"}
assert bpy.ops.parcel3d.apply_damage() == {"FINISHED"}
cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam")); bpy.context.scene.collection.objects.link(cam)
from parcel3d.core.geometry.camera import look_at
mid = (np.array(box.matrix_world.translation) + np.array(tea.matrix_world.translation)) / 2 + [0.2, 0, 0.1]
cam.matrix_world = Matrix(look_at(mid + [0.0, -1.6, 0.9], mid).tolist()); bpy.context.scene.camera = cam
sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN")); bpy.context.scene.collection.objects.link(sun)
sun.rotation_euler = (0.7, 0.2, 0.5)
render(png)
bpy.ops.wm.save_as_mainfile(filepath=blend)
print("BUILT", [im.name for im in bpy.data.images if im.packed_file])
'''

REOPEN = RENDER + r'''
blend, png = sys.argv[1:3]
bpy.ops.wm.open_mainfile(filepath=blend)
render(png)
print("REOPENED")
'''


def _run(script: str, *args, env=None) -> str:
    proc = subprocess.run([sys.executable, "-c", script, *map(str, args)], capture_output=True, text=True, timeout=900,
                          cwd=REPO, env={**os.environ, **(env or {})})
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc.stdout


def test_save_and_reopen_renders_the_same_pixels(sample_pack, tmp_path):
    from PIL import Image

    data = tmp_path / "data"
    out = _run(BUILD, REPO, sample_pack, tmp_path / "work.blend", tmp_path / "before.png", data,
               env={"PARCEL3D_DATA": str(data)})
    assert "Polar_Fizz_Cola_12_Pack decals" in out  # the decal layer is packed into the file
    # a fresh session, and the data the add-on keeps elsewhere moved away: the file carries what it needs
    _run(REOPEN, tmp_path / "work.blend", tmp_path / "after.png")
    before = np.asarray(Image.open(tmp_path / "before.png").convert("RGB"))
    after = np.asarray(Image.open(tmp_path / "after.png").convert("RGB"))
    assert before.std() > 5  # a real picture: parcels, cardboard, a label
    assert np.array_equal(before, after)


def test_two_spec_lines_in_one_file_render_and_save(blender, release, tmp_path, monkeypatch):
    from parcel3d.core.scenes.spec import parse_spec_line
    from parcel3d.ui import preferences

    out, chosen = release
    monkeypatch.setattr(preferences._DEFAULTS, "output_folder", str(out))
    settings = bpy.context.scene.parcel3d
    settings.spec_path = str(out / "specs" / "scenes.jsonl")
    scenes = []
    for line in (1, 2):
        bpy.context.window.scene.parcel3d.spec_path = settings.spec_path
        bpy.context.window.scene.parcel3d.spec_line = line
        assert bpy.ops.parcel3d.load_scene_spec() == {"FINISHED"}
        scenes.append(bpy.context.window.scene)
    assert scenes[0] != scenes[1] and len({ob.name for s in scenes for ob in s.objects}) > len(scenes[0].objects)
    for k, scene in enumerate(scenes):
        bpy.context.window.scene = scene
        assert bpy.ops.parcel3d.render_scene_spec() == {"FINISHED"}
        rgb = out / "gui" / f"{chosen[k]['scene_id']}-{chosen[k]['hash'][:10]}" / "rgb.png"
        farm = out / "scenes" / chosen[k]["split"] / chosen[k]["scene_id"] / "rgb.png"
        assert rgb.read_bytes() == farm.read_bytes()
        path = tmp_path / f"scene_{k}.jsonl"
        assert bpy.ops.parcel3d.save_scene_spec(filepath=str(path)) == {"FINISHED"}
        assert parse_spec_line(path.read_text().strip(), str(path)) == chosen[k]  # untouched: the same spec


def test_imports_are_laid_out_side_by_side(blender, sample_pack):
    for name in ("Polar_Fizz_Cola_12_Pack", "Dr_Gruen_Mint_Tea", "Kornblume_Oat_Rings_375g"):
        assert bpy.ops.parcel3d.import_gso(directory=str(sample_pack / name)) == {"FINISHED"}
    boxes = []
    for ob in bpy.context.scene.objects:
        xs = [(np.array(ob.matrix_world) @ np.append(c[:], 1.0))[0] for c in ob.bound_box]
        boxes.append((min(xs), max(xs)))
    boxes.sort()
    assert all(a[1] < b[0] for a, b in zip(boxes, boxes[1:]))  # no two overlap along X


def test_a_decal_on_a_scaled_object_is_refused(blender, sample_pack):
    bpy.ops.parcel3d.import_gso(directory=str(sample_pack / "Polar_Fizz_Cola_12_Pack"))
    ob = bpy.data.objects["Polar_Fizz_Cola_12_Pack"]
    bpy.context.view_layer.objects.active = ob
    ob.scale = (2.0, 1.0, 1.0)
    with pytest.raises(RuntimeError, match="unapplied scale .* apply the scale first"):
        bpy.ops.parcel3d.add_decal()


def test_damage_preset_limits_hold_for_imported_presets(blender, tmp_path):
    path = tmp_path / "huge.json"
    path.write_text(json.dumps({"drop": {"frames": 100000}}))
    with pytest.raises(RuntimeError, match=r"'drop\.frames' must be within \[10, 500\]"):
        bpy.ops.parcel3d.import_preset(kind="damage", filepath=str(path))
    prop = bpy.context.scene.parcel3d.bl_rna.properties["damage_frames"]
    assert (prop.hard_min, prop.hard_max) == (10, 500)  # the panel's limits are the loader's


def test_a_stopped_simulation_leaves_the_file_as_it_was(blender, sample_pack, tmp_path, monkeypatch):
    """What Esc does in the modal Simulate Impact: the pipeline's generator is closed mid-drop."""
    from parcel3d.bl.damage_gui import damage_input
    from parcel3d.bl.damage import damage_steps
    from parcel3d.core.config.recipe import Recipe
    from parcel3d.core.config.presets import load_preset
    from parcel3d.ui import preferences

    monkeypatch.setattr(preferences._DEFAULTS, "output_folder", str(tmp_path / "rel"))
    bpy.ops.parcel3d.import_gso(directory=str(sample_pack / "Polar_Fizz_Cola_12_Pack"))
    ob = bpy.data.objects["Polar_Fizz_Cola_12_Pack"]
    before = (sorted(o.name for o in bpy.data.objects), [s.name for s in bpy.data.scenes], len(bpy.data.meshes))
    preset = load_preset("damage", "paper")
    preset["template"]["cells_longest"] = 8
    recipe = Recipe().with_values({"damage.max_retries": 0, "seed": 1})
    steps = damage_steps(damage_input(ob, tmp_path / "rel", recipe), out=tmp_path / "rel" / "assets" / "damaged",
                         preset=preset, settings=recipe.damage, seed=recipe.seed)
    progress = [next(steps) for _ in range(5)]
    assert progress[-1][1] == 5 and progress[-1][2] == preset["drop"]["frames"]  # (attempt, frame, frames)
    assert len(bpy.data.scenes) == 2  # the drop's own scene, while it runs
    steps.close()
    after = (sorted(o.name for o in bpy.data.objects), [s.name for s in bpy.data.scenes], len(bpy.data.meshes))
    assert after == before
    assert not list((tmp_path / "rel" / "assets" / "damaged").rglob("damage.json"))  # nothing half-written
