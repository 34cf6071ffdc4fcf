"""Cardboard presets, seeded parameters, the node group and deterministic bakes."""

import colorsys
import json
import math

import numpy as np
import pytest

from parcel3d.core.look.cardboard import check_preset, node_inputs, sample_parameters
from parcel3d.core.errors import ConfigError
from parcel3d.core.config.presets import load_preset, shipped

BOARDS = ("brown_corrugated", "white_mailer", "grey_recycled")


def _presets(names=BOARDS):
    return [check_preset(load_preset("cardboard", n), n) for n in names]


def test_shipped_cardboard_presets_load_and_validate():
    assert set(BOARDS) <= set(shipped("cardboard"))
    for p in _presets():
        assert p["_name"] in BOARDS and p["weight"] > 0


def test_bad_cardboard_presets_name_the_key_and_file(tmp_path):
    path = tmp_path / "shiny.json"
    path.write_text(json.dumps({"glitter": 0.5}))
    with pytest.raises(ConfigError, match="shiny.json.*unknown key 'glitter'"):
        load_preset("cardboard", str(path), allow_file=True)
    path.write_text(json.dumps({"dirt": [0.8, 0.2]}))
    with pytest.raises(ConfigError, match="shiny.json: 'dirt' must have low <= high"):
        check_preset(load_preset("cardboard", str(path), allow_file=True), str(path))
    path.write_text(json.dumps({"roughness": [0.5, 1.5]}))
    with pytest.raises(ConfigError, match="shiny.json: 'roughness' must be within \\[0, 1\\]"):
        check_preset(load_preset("cardboard", str(path), allow_file=True), str(path))


def test_parameters_are_seeded_per_index_and_follow_the_preset_weights():
    presets = _presets()
    assert sample_parameters(presets, 4, 17) == sample_parameters(presets, 4, 17)
    assert sample_parameters(presets, 4, 17) != sample_parameters(presets, 4, 18)
    n = 3000
    names = [sample_parameters(presets, 1, i)["preset"] for i in range(n)]
    total = sum(p["weight"] for p in presets)
    for p in presets:
        share = p["weight"] / total
        assert abs(names.count(p["_name"]) / n - share) < 5 * math.sqrt(share * (1 - share) / n)
    for i in range(200):  # every drawn value inside its preset's range
        params = sample_parameters(presets, 2, i)
        preset = next(p for p in presets if p["_name"] == params["preset"])
        for key in ("fibre_noise", "flute_depth", "dirt", "scuffs", "roughness", "flute_spacing_mm"):
            lo, hi = preset[key]
            assert lo - 1e-6 <= params[key] <= hi + 1e-6
        h, s, v = colorsys.rgb_to_hsv(*params["base_tint"])
        assert preset["tint_value"][0] - 1e-3 <= v <= preset["tint_value"][1] + 1e-3


def test_node_inputs_are_linear_colours_and_metres():
    params = sample_parameters(_presets(), 0, 0)
    values = node_inputs(params)
    assert values["Flute Spacing"] == pytest.approx(params["flute_spacing_mm"] / 1000)
    assert all(0 <= c <= 1 for c in values["Base Tint"])
    assert values["Base Tint"][0] < params["base_tint"][0] or params["base_tint"][0] in (0.0, 1.0)


@pytest.mark.blender
def test_node_group_has_every_input_and_feeds_a_principled_material(blender):
    from parcel3d.bl.cardboard import GROUP_NAME, INPUTS, cardboard_material, node_group

    tree = node_group()
    inputs = [s.name for s in tree.interface.items_tree if s.in_out == "INPUT"]
    assert inputs == [name for name, *_ in INPUTS]
    assert node_group() is tree  # built once per file
    mat = cardboard_material("Board", node_inputs(sample_parameters(_presets(), 0, 3)))
    group = mat.node_tree.nodes["Cardboard"]
    assert group.node_tree.name == GROUP_NAME
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    assert bsdf.inputs["Base Color"].is_linked and bsdf.inputs["Normal"].is_linked


@pytest.mark.blender
def test_bakes_are_deterministic_and_the_presets_read_as_their_board(blender):
    from parcel3d.bl.bake import bake_pixels

    looks = {}
    for name in BOARDS:
        params = sample_parameters(_presets([name]), 5, 0)
        params["tape"] = 0.0  # judge the board itself
        first = bake_pixels(params, 32, samples=2)
        assert (first == bake_pixels(params, 32, samples=2)).all()
        assert first.std() > 0  # fibres, flutes and blotches: not a flat colour
        looks[name] = colorsys.rgb_to_hsv(*first[..., :3].reshape(-1, 3).mean(0))
    h, s, v = looks["brown_corrugated"]
    assert 0.04 < h < 0.14 and s > 0.35 and 0.3 < v < 0.75  # kraft brown
    h, s, v = looks["white_mailer"]
    assert s < 0.12 and v > 0.75  # white
    h, s, v = looks["grey_recycled"]
    assert s < 0.18 and 0.3 < v < 0.65  # grey


@pytest.mark.blender
def test_texture_set_bakes_resumes_and_repeats_bytes(blender, tmp_path):
    from farm.stages.textures import run_textures, write_sheet

    a = run_textures(tmp_path / "a", 3, 9, 32, 1, list(BOARDS), workers=1)
    assert a["baked"] == 3 and not a["failed"]
    again = run_textures(tmp_path / "a", 3, 9, 32, 1, list(BOARDS), workers=1)
    assert again["baked"] == 0 and again["done"] == 3
    run_textures(tmp_path / "b", 3, 9, 32, 1, list(BOARDS), workers=1)
    for i in range(3):
        name = f"board_{i:04d}.png"
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
        record = json.loads((tmp_path / "a" / f"board_{i:04d}.json").read_text())
        assert record["params"] == sample_parameters(_presets(), 9, i)
    index = json.loads((tmp_path / "a" / "textures.json").read_text())
    assert [r["file"] for r in index["items"]] == [f"board_{i:04d}.png" for i in range(3)]
    assert write_sheet(tmp_path / "a").is_file()
    # a board whose PNG went missing is baked again, the others are kept
    (tmp_path / "a" / "board_0001.png").unlink()
    assert run_textures(tmp_path / "a", 3, 9, 32, 1, list(BOARDS), workers=1)["baked"] == 1
    assert np.array_equal(np.frombuffer((tmp_path / "a" / "board_0001.png").read_bytes(), np.uint8),
                          np.frombuffer((tmp_path / "b" / "board_0001.png").read_bytes(), np.uint8))
