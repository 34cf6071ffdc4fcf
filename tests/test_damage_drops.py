"""Drops that work on every box: simulated at one reference size, finer time steps when the volume
jumps over the window between frames, and the gates tried on every calm frame in the window.

The damage loop (core/damage/steps.py) takes its simulator as an argument; these tests drive it
with scripted frame sources to pin down the selection logic. The real Blender drop on the sample
pack's smallest box is in the last test, and the rates per preset and size class in
``farm bench drops``.
"""

import json

import numpy as np
import pytest

from parcel3d.core.config.presets import load_preset
from parcel3d.core.config.recipe import Recipe
from parcel3d.core.damage.drop import DamageError, check_preset, crossed_between_frames, sim_scale
from parcel3d.core.damage.sim_mesh import box_template
from parcel3d.core.damage.steps import damage_steps, run_to_end
from parcel3d.core.geometry.volume import manifold_volume
from parcel3d.core.io.objio import write_obj

EXTENTS = [0.09, 0.074, 0.059]  # the sample pack's smallest tea-box variant (it collapsed at its true size)


def _item(tmp_path, extents=EXTENTS) -> dict:
    v, f = box_template(extents, 4)
    folder = tmp_path / "variants" / "Tea"
    folder.mkdir(parents=True)
    write_obj(folder / "model_00.obj", v, f)
    return {"k": 0, "model": "Tea", "obb": {"transform": np.eye(4).tolist(), "extents": list(extents)},
            "variant": {"index": 0, "file": "model_00.obj", "extents_m": list(extents)}, "folder": str(folder),
            "texture": None, "variant_sha256": "0" * 64, "texture_sha256": None}


def _preset():
    preset = check_preset(load_preset("damage", "paper"))
    preset["template"]["cells_longest"] = 6
    preset["drop"]["frames"] = 10
    return preset


def _squash(template, s):
    """The template flattened along z by ``s`` (volume ratio s), resting on z = 0."""
    v = template * [1.0, 1.0, s]
    return v - [0.0, 0.0, v[:, 2].min()]


def test_the_drop_is_simulated_with_the_longest_edge_at_the_reference_size_and_scaled_back(tmp_path):
    seen = {}

    def simulate(template, faces, params, rest, fps):
        seen.update(longest=float(np.ptp(template, axis=0).max()), rest=rest, fps=fps, frames=params["frames"])
        seen["volume"] = manifold_volume(template, faces)
        for s in np.linspace(1.0, 0.8, params["frames"]):
            yield _squash(template, s)

    settings = Recipe().damage
    record = run_to_end(damage_steps(_item(tmp_path), out=tmp_path / "d", preset=_preset(), settings=settings,
                                     seed=1, simulate=simulate))
    assert seen["longest"] == pytest.approx(settings.sim_size_m)
    assert seen["rest"] == pytest.approx(seen["volume"])  # the rest volume at the simulated size
    assert record["sim"] == {"scale": pytest.approx(settings.sim_size_m / max(EXTENTS), rel=1e-6), "fps": 24}
    # the kept mesh is back at the true size: its x extent is the variant's
    from parcel3d.core.io.objio import read_obj
    out = read_obj(tmp_path / "d" / "Tea" / "0000" / "model.obj")
    assert np.ptp(out.vertices[:, 0]) == pytest.approx(EXTENTS[0], rel=0.05)  # not 3.9x: scaled back
    assert 0.75 <= record["volume_ratio"] <= 0.9


def test_size_zero_simulates_at_the_true_size():
    assert sim_scale([0.2, 0.5, 0.1], 0.0) == 1.0
    assert sim_scale([0.2, 0.5, 0.1], 0.35) == pytest.approx(0.7)


def test_crossing_the_window_between_frames_is_detected():
    assert crossed_between_frames([1.0, 0.95, 0.5], 0.75, 0.9)
    assert not crossed_between_frames([1.0, 0.85, 0.5], 0.75, 0.9)   # a frame is inside
    assert not crossed_between_frames([1.0, 0.95, 0.92], 0.75, 0.9)  # never reaches it


def test_a_drop_that_jumps_over_the_window_is_rerun_at_a_finer_time_step(tmp_path):
    calls = []

    def simulate(template, faces, params, rest, fps):
        calls.append((fps, params["frames"]))
        n = params["frames"]
        # the volume falls from 1.0 to 0.5 between 0.506 and 0.516 s: at 24 and 48 fps no frame is in
        # [0.75, 0.9] (0.5 s -> 1.0, the next frame -> 0.5); at 96 fps the frame at 0.5104 s is (0.78)
        times = np.arange(1, n + 1) / fps
        for t in times:
            s = 1.0 if t < 0.506 else 0.5 if t > 0.516 else 1.0 - 0.5 * (t - 0.506) / 0.01
            yield _squash(template, s)

    record = run_to_end(damage_steps(_item(tmp_path), out=tmp_path / "d", preset=_preset() | {
        "drop": {**_preset()["drop"], "frames": 24}}, settings=Recipe().damage, seed=1, simulate=simulate))
    assert calls == [(24, 24), (48, 48), (96, 96)]
    assert record["sim"]["fps"] == 96 and record["attempts"] == [{"attempt": 0, "rejected": None, "time_refine": 4}]
    assert 0.75 <= record["volume_ratio_frame"] <= 0.9


def test_the_gates_take_the_next_calm_frame_when_the_calmest_bulges(tmp_path):
    def simulate(template, faces, params, rest, fps):
        # settling frames in the window; the calmest (the last, motionless) one has a spike that
        # bulges 1.8x out of the box, the one before it is clean
        for i, s in enumerate([1.0, 0.95, 0.86, 0.85, 0.85, 0.85]):
            v = _squash(template, s)
            if i >= 4:
                v = v.copy()
                top = np.argmax(v[:, 2])
                if i == 5:
                    v[top, 2] += 0.8 * np.ptp(template[:, 2]) / 2
            yield v

    preset = _preset()
    record = run_to_end(damage_steps(_item(tmp_path, [0.3, 0.25, 0.2]), out=tmp_path / "d", preset=preset,
                                     settings=Recipe().damage.__class__(sim_size_m=0.0), seed=1, simulate=simulate))
    assert record["frame"] == 5  # Blender frame numbers start at 1: index 4, not the spiky 5
    assert record["max_bulge"] <= 1.3


def test_no_calm_frame_passing_the_gates_is_one_error_naming_the_best(tmp_path):
    def simulate(template, faces, params, rest, fps):
        for s in [1.0, 0.85, 0.85]:
            v = _squash(template, s).copy()
            v[np.argmax(v[:, 2]), 2] += 0.8 * np.ptp(template[:, 2])
            yield v

    settings = Recipe().damage.__class__(max_retries=1, sim_size_m=0.0)
    with pytest.raises(DamageError, match=r"no usable drop after 2 tries \(bulges \d\.\d\dx out of its box \(best of "
                                          r"2 frames in the window\); bulges") as err:
        run_to_end(damage_steps(_item(tmp_path, [0.3, 0.25, 0.2]), out=tmp_path / "d", preset=_preset(),
                                settings=settings, seed=1, simulate=simulate))
    assert "model_00.obj" in str(err.value)
    assert not (tmp_path / "d").exists()  # nothing half-written


@pytest.mark.blender
def test_the_smallest_sample_box_drops_into_the_window(tmp_path):
    """The 9 x 7.4 x 5.9 cm tea box: at its true size every one of its 5 demo tries collapsed to
    3-46% of its volume within a frame; simulated at the reference size it lands in the window."""
    pytest.importorskip("bpy", reason="bpy is not installed")
    from parcel3d.bl.damage import drop_frames

    preset = check_preset(load_preset("damage", "paper"))
    preset["template"]["cells_longest"] = 12  # test resolution
    record = run_to_end(damage_steps(_item(tmp_path), out=tmp_path / "d", preset=preset, settings=Recipe().damage,
                                     seed=23, simulate=drop_frames))
    assert 0.75 <= record["volume_ratio"] <= 0.9 and record["max_bulge"] <= 1.3
    written = json.loads((tmp_path / "d" / "Tea" / "0000" / "damage.json").read_text())
    assert written["sim"]["scale"] == pytest.approx(0.35 / 0.09, rel=1e-6)


# --- mechanisms beyond the drop --------------------------------------------------------------------------------

SHOEBOX = [0.33, 0.21, 0.12]  # a sample-pack shoe box variant's size class


def _run_mechanism(tmp_path, name, seed, extents=SHOEBOX, cells=14):
    from parcel3d.bl.damage import drop_frames
    from parcel3d.core.io.objio import read_obj

    preset = check_preset(load_preset("damage", name))
    preset["template"]["cells_longest"] = cells
    record = run_to_end(damage_steps(_item(tmp_path, extents), out=tmp_path / "d", preset=preset,
                                     settings=Recipe().damage, seed=seed, simulate=drop_frames))
    template, _ = box_template(extents, cells)
    deformed = read_obj(tmp_path / "d" / "Tea" / "0000" / "model.obj").vertices  # the box frame (identity OBB)
    return record, template, deformed


def _inward(template, deformed, extents, face):
    """Per vertex of ``face``, how far it moved into the box (metres), by our own reading of the mesh."""
    axis, sign = "xyz".index(face[1]), 1.0 if face[0] == "+" else -1.0
    on = np.isclose(template[:, axis] * sign, np.asarray(extents)[axis] / 2)
    return on, -(deformed[:, axis] - template[:, axis]) * sign


@pytest.mark.blender
@pytest.mark.parametrize("name", ["crush_stack", "crush_weight"])
def test_a_crush_sags_the_loaded_face_most(tmp_path, name):
    pytest.importorskip("bpy", reason="bpy is not installed")
    record, template, deformed = _run_mechanism(tmp_path, name, seed=3)
    assert record["mechanism"] == "crush" and record["damage_types"] == ["crush"]
    assert 0.75 <= record["volume_ratio_frame"] <= 0.9
    sag = {}
    for face in ("+x", "-x", "+y", "-y", "+z", "-z"):
        on, inward = _inward(template, deformed, SHOEBOX, face)
        sag[face] = float(inward[on].mean())
    loaded = record["params"]["face"]
    assert max(sag, key=sag.get) == loaded, json.dumps(sag)
    # it sagged by a real amount: more than 3% of the box's height across that face on average
    assert sag[loaded] > 0.03 * SHOEBOX["xyz".index(loaded[1])], sag


@pytest.mark.blender
@pytest.mark.parametrize("name", ["impact_rod", "fork_tine", "box_corner"])
def test_an_impact_dents_where_it_was_asked(tmp_path, name):
    pytest.importorskip("bpy", reason="bpy is not installed")
    # the shipped resolution: at coarser cells a thin tool slips between the cloth's vertices
    record, template, deformed = _run_mechanism(tmp_path, name, seed=5, cells=20)
    p = record["params"]
    assert record["mechanism"] == "impact" and p["tool"] == load_preset("damage", name)["impact"]["tool"]
    window = load_preset("damage", name)["impact"]
    assert window["volume_min"] <= record["volume_ratio_frame"] <= window["volume_max"]
    on, inward = _inward(template, deformed, SHOEBOX, p["face"])
    idx = np.flatnonzero(on)
    deepest = idx[np.argmax(inward[idx])]
    asked = np.asarray(p["point_box_m"])
    # the dent is where it was asked: at the face's vertex nearest the asked point the face went in by
    # at least half its deepest, and the dent's centre (vertices in by over half the deepest, weighted)
    # is within the tool's reach of it
    nearest = idx[np.argmin(np.linalg.norm(template[idx] - asked, axis=1))]
    assert inward[nearest] >= 0.5 * inward[deepest], (inward[nearest], inward[deepest])
    dent = idx[inward[idx] > 0.5 * inward[deepest]]
    centre = (template[dent] * inward[dent, None]).sum(0) / inward[dent].sum()
    reach = max(3 * p["size_rel"] * max(SHOEBOX), 0.1 * max(SHOEBOX))
    assert np.linalg.norm(centre - asked) <= reach, (centre, asked)
    # a dent of real depth, and the hit face is the one dented most
    assert inward[deepest] > 0.1 * min(SHOEBOX)
    others = {f: float(inward[_inward(template, deformed, SHOEBOX, f)[0] & ~on].max())  # the rim is both faces'
              for f in ("+x", "-x", "+y", "-y", "+z", "-z") if f != p["face"]}
    assert max(others.values()) < inward[deepest], (p["face"], float(inward[deepest]), others)


def test_mechanism_presets_and_weights_fail_in_one_line(tmp_path, monkeypatch):
    from parcel3d.core.config.manifest import recipe_from_dict
    from parcel3d.core.errors import ConfigError

    users = tmp_path / "presets"
    (users / "damage").mkdir(parents=True)
    monkeypatch.setenv("PARCEL3D_USER_PRESETS", str(users))
    bad = users / "damage" / "melt.json"
    bad.write_text(json.dumps({"mechanism": "melt"}))
    with pytest.raises(ConfigError, match=r"melt\.json: 'mechanism' must be one of drop, crush, impact, sequence, surface, got 'melt'"):
        load_preset("damage", "user:melt")
    bad.write_text(json.dumps({"mechanism": "impact", "impact": {"volume_min": 0.99, "volume_max": 0.95}}))
    with pytest.raises(ConfigError, match=r"'impact.volume_min' \(0.99\) is above 'impact.volume_max'"):
        load_preset("damage", "user:melt")
    with pytest.raises(ConfigError, match=r"m\.json: 'damage\.mechanisms' weights must add up to 1, got 0\.8"):
        recipe_from_dict({"damage": {"mechanisms": {"paper": 0.5, "crush_stack": 0.3}}}, "m.json")
    from farm.stages.plan import check_presets

    recipe = recipe_from_dict({"damage": {"mechanisms": {"paper": 0.5, "no_such_preset": 0.5}}}, "m.json")
    with pytest.raises(ConfigError, match=r"m\.json: 'damage\.mechanisms' names 'no_such_preset': unknown damage "
                                          r"preset 'no_such_preset'"):
        check_presets(recipe)
    bad.write_text(json.dumps({"mechanism": "impact", "impact": {"approach_frames": 36, "frames": 36}}))
    with pytest.raises(ConfigError, match=r"melt: 'impact\.approach_frames' \(36\) must be below 'impact\.frames'"):
        check_preset(load_preset("damage", "user:melt"))


def test_mechanism_weights_draw_each_preset_in_its_share():
    from parcel3d.core.damage.mechanisms import pick_preset

    weights = {"paper": 0.5, "crush_stack": 0.25, "impact_rod": 0.25}
    picks = [pick_preset(weights, "paper", 7, f"model_{i % 13}", i) for i in range(4000)]
    shares = {n: picks.count(n) / len(picks) for n in weights}
    assert all(abs(shares[n] - w) < 0.03 for n, w in weights.items()), shares
    assert picks == [pick_preset(weights, "paper", 7, f"model_{i % 13}", i) for i in range(4000)]  # seeded
    assert pick_preset({}, "corner_drop", 7, "m", 0) == "corner_drop"
