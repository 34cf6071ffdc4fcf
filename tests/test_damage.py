"""Damage: presets, deterministic drops, a real Blender simulation in the volume window."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from parcel3d.core.config.recipe import Recipe
from parcel3d.core.damage.drop import check_preset, drop_parameters, select_frame
from parcel3d.core.errors import ConfigError
from parcel3d.core.io.objio import read_obj
from parcel3d.core.config.presets import load_preset, shipped
from parcel3d.core.damage.sim_mesh import box_template
from parcel3d.core.geometry.volume import manifold_volume


def test_shipped_presets_validate_and_differ():
    names = shipped("damage")
    assert {"paper", "corner_drop", "flat_crush", "soft_mailer"} <= set(names)
    presets = {n: check_preset(load_preset("damage", n), n) for n in names}
    assert presets["corner_drop"]["drop"]["orientation"] == "corner"
    assert presets["flat_crush"]["drop"]["orientation"] == "face"
    assert presets["soft_mailer"]["material"]["bending_stiffness"] != presets["paper"]["material"]["bending_stiffness"]


def test_preset_errors_name_the_key(tmp_path):
    bad = tmp_path / "bad.json"
    load = lambda: load_preset("damage", str(bad), allow_file=True)
    bad.write_text('{"material": {"stifness": [1, 2]}}')
    with pytest.raises(ConfigError) as err:
        load()
    assert "material.stifness" in str(err.value) and str(bad) in str(err.value)
    for text, key in (('{"drop": {"orientation": "sideways"}}', "drop.orientation"),
                      ('{"drop": {"height_m": [2.0, 1.0]}}', "drop.height_m"),
                      ('{"material": {"mass": "heavy"}}', "material.mass"),
                      ('{"drop": {"frames": 100000}}', "drop.frames"),  # the panel's limit (500) holds for files
                      ('{"template": {"cells_longest": 500}}', "template.cells_longest")):
        bad.write_text(text)
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as err:
            load()
        assert str(bad) in str(err.value)


def test_drop_parameters_are_seeded_and_orient_the_box():
    preset = load_preset("damage", "corner_drop")
    a, b = drop_parameters(preset, 7), drop_parameters(preset, 7)
    assert a == b and drop_parameters(preset, 7, attempt=1) != a and drop_parameters(preset, 8) != a
    R = np.asarray(a["rotation"])
    assert np.linalg.det(R) == pytest.approx(1.0)
    # a corner points (nearly) straight down: the lowest template vertex is a box corner
    v, _ = box_template([0.3, 0.2, 0.1], 6)
    lowest = v[np.argmin((v @ R.T)[:, 2])]
    assert np.allclose(np.abs(lowest), [0.15, 0.1, 0.05])
    assert 1.2 <= a["height_m"] <= 1.8


def test_frame_selection_takes_the_calmest_frame_in_the_window():
    v, f = box_template([0.2, 0.2, 0.2], 4)
    rest = manifold_volume(v, f)
    scale = [1.0, 0.95, 0.9, 0.88, 0.80, 0.801, 0.7]  # volume ~ s^3 when scaling one axis
    frames = [v * [1, 1, s] for s in scale]
    sel = select_frame(frames, f, rest, 0.75, 0.9)
    assert sel.frame == 5 and sel.ratio == pytest.approx(0.801)
    assert select_frame(frames[:2], f, rest, 0.75, 0.9) is None


@pytest.mark.blender
def test_real_drop_lands_in_the_window_and_repeats_bytewise(sample_catalog, sample_variants, demo_recipe, tmp_path):
    pytest.importorskip("bpy", reason="bpy is not installed")
    from farm.stages.damage import damage_one, plan_items

    preset = check_preset(load_preset("damage", "paper"))
    preset["template"]["cells_longest"] = 10  # test resolution
    items = plan_items(sample_catalog[1], sample_variants, 1, seed=5)
    kw = dict(preset=preset, settings=Recipe().damage, seed=5, preview=False)  # window [0.75, 0.9], 4 retries
    record = damage_one(items[0], out=str(tmp_path / "a"), **kw)
    damage_one(items[0], out=str(tmp_path / "b"), **kw)
    folder_a = tmp_path / "a" / items[0]["model"] / "0000"
    folder_b = tmp_path / "b" / items[0]["model"] / "0000"
    for name in ("model.obj", "damage.json"):
        assert (folder_a / name).read_bytes() == (folder_b / name).read_bytes(), name
    assert 0.75 <= record["volume_ratio_frame"] <= 0.9
    obj = read_obj(folder_a / "model.obj")
    assert manifold_volume(obj.vertices, obj.faces) / np.prod(record["extents_m"]) == pytest.approx(
        record["volume_ratio"], rel=1e-3)
    # the deformed mesh sits in its original cuboid's frame: inside the variant's box, loosely
    obb = np.asarray(items[0]["obb"]["transform"])
    local = (obj.vertices - obb[:3, 3]) @ obb[:3, :3]
    half = np.asarray(record["extents_m"]) / 2
    # crushed board bulges a little past its original box: at most 30% of the half-edge, a thin
    # axis's overshoot measured against the mean half-edge, at most twice its own
    overshoot = (np.abs(local) - half).max(axis=0) / np.clip(half.mean(), half, 2 * half)
    assert (overshoot <= 0.3).all(), overshoot
    assert record["inlier_ratio"] >= preset["tracking"]["min_inlier_ratio"]
    assert obj.face_uvs is not None and (obj.uvs >= -1e-6).all() and (obj.uvs <= 1 + 1e-6).all()
    assert record["impact"]["face"] in ("+x", "-x", "+y", "-y", "+z", "-z") and record["inlier_ratio"] > 0.1
    again = damage_one(items[0], out=str(tmp_path / "a"), **kw)
    assert again.get("skipped") is True  # resumable


@pytest.mark.blender
def test_damage_command_isolates_failures(sample_catalog, sample_variants, tmp_path):
    pytest.importorskip("bpy", reason="bpy is not installed")
    catalog = tmp_path / "catalog.json"
    catalog.write_bytes(sample_catalog[0].read_bytes())
    preset = tmp_path / "quick.json"
    preset.write_text(json.dumps({"template": {"cells_longest": 6}, "drop": {"frames": 20}}))
    proc = subprocess.run([sys.executable, "-m", "farm", "damage", "--catalog", str(catalog), "--variants",
                           str(sample_variants), "--preset", str(preset), "--count", "2", "--out", str(tmp_path / "d"),
                           "--set", "damage.volume_min=0.1", "--set", "damage.volume_max=0.2",
                           "--set", "damage.max_retries=0", "--workers", "2"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1
    assert "0 built, 0 already done, 2 failed" in proc.stdout
    assert re.search(r"no usable drop after 1 tries \(no frame in the volume window \(min \d+(\.\d+)?, final \d+(\.\d+)?\)\); "
                     r"volume window \[0\.1, 0\.2\]", proc.stdout), proc.stdout
    assert not list((tmp_path / "d").glob("*/*/damage.json"))


@pytest.fixture(scope="module")
def damaged_release(demo_recipe, tmp_path_factory):
    """A planned release whose scenes are all damaged (one quick drop per picked model)."""
    pytest.importorskip("bpy", reason="bpy is not installed")
    from conftest import plan_release, tiny_manifest

    users = tmp_path_factory.mktemp("user_presets")
    (users / "damage").mkdir()
    # coarse for speed, but not coarser: at 10 cells a long thin variant (0.42 x 0.12 x 0.12 m) is too
    # stiff to buckle into the volume window in any of its tries
    (users / "damage" / "quick.json").write_text(json.dumps({"template": {"cells_longest": 12}}))
    m = tiny_manifest(demo_recipe, samples=2)
    m = m.with_values({"scenes.damaged_fraction": 1.0, "scenes.per_group": 2})
    m = m.with_values({"damage.per_model": 1, "damage.preset": 'user:quick', "damage.max_retries": 6})
    m = m.with_values({"textures.count": 3, "textures.size": 32})
    return plan_release(tmp_path_factory.mktemp("damaged") / "rel", m, env={"PARCEL3D_USER_PRESETS": str(users)})


@pytest.mark.blender
def test_damaged_scenes_face_the_impact_and_validate(damaged_release):
    from conftest import read_plan

    from parcel3d.bl.render import render_spec
    from parcel3d.core.assets.registry import Registry
    from parcel3d.core.release.validate import check_record

    specs = read_plan(damaged_release)
    registry = Registry.load(damaged_release)
    damaged = [s for s in specs if s["category"] == "damaged box"]
    assert len(damaged) == len(specs) == 12
    for s in damaged:
        d = s["target"]["damage"]
        asset = registry.get(s["target"]["asset"])
        assert asset["kind"] == "damaged" and asset["model"] == s["target"]["model"]
        assert registry.get(asset["rest"])["group"] == asset["group"]  # painted on its own variant
        if d["impact_visible"]:
            diff = (s["camera"]["azimuth_deg"] - d["impact_azimuth_deg"] + 180) % 360 - 180
            assert abs(diff) <= 30 + 1e-9
        assert 0.75 - 0.02 <= d["volume_ratio"] <= 0.9 + 0.02  # selected in the window; smoothing moves it a little
    rec, _ = render_spec(damaged[0], damaged_release)
    assert rec["annotations"][0]["category_name"] == "damaged box" and rec["annotations"][0]["category_id"] == 1
    assert check_record(damaged_release, rec["image"], rec["annotations"][0]) == []
