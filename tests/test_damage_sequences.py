"""Several impacts on one parcel (a ``sequence`` preset): each hit on the shape the one before left,
each recorded, every dent still there at the end; and the preset's one-line errors."""

import numpy as np
import pytest

from parcel3d.core.config.presets import load_preset
from parcel3d.core.config.recipe import Recipe
from parcel3d.core.damage.drop import check_preset, damage_key
from parcel3d.core.damage.mechanisms import face_normal
from parcel3d.core.damage.sequence import draw_hits
from parcel3d.core.errors import ConfigError


def test_a_sequence_draws_two_to_four_hits_from_its_presets_by_seed():
    preset = check_preset(load_preset("damage", "several_hits"))
    assert set(preset["_hits"]) == set(preset["sequence"]["presets"])
    assert all(p["template"] == preset["template"] for p in preset["_hits"].values())  # one board for every hit
    drawn = [draw_hits(preset, seed) for seed in range(200)]
    assert {len(d) for d in drawn} == {2, 3, 4}
    assert {n for d in drawn for n in d} == set(preset["sequence"]["presets"])
    assert drawn == [draw_hits(preset, seed) for seed in range(200)]  # seeded


def test_a_sequence_key_follows_its_hit_presets(tmp_path, monkeypatch):
    """Editing a preset a sequence draws from rebuilds the sequence's models, though its own file is unchanged."""
    item = {"model": "Tea", "k": 0, "variant": {"file": "a.obj"}, "variant_sha256": "0", "texture_sha256": None,
            "obb": {}}
    users = tmp_path / "damage"
    users.mkdir()
    monkeypatch.setenv("PARCEL3D_USER_PRESETS", str(tmp_path))
    (users / "rod.json").write_text('{"mechanism": "impact", "impact": {"depth_rel": [0.2, 0.3]}}')
    (users / "hits.json").write_text('{"mechanism": "sequence", "sequence": {"presets": ["user:rod"]}}')
    before = damage_key(item, check_preset(load_preset("damage", "user:hits")), Recipe().damage, 1)
    (users / "rod.json").write_text('{"mechanism": "impact", "impact": {"depth_rel": [0.2, 0.4]}}')
    after = damage_key(item, check_preset(load_preset("damage", "user:hits")), Recipe().damage, 1)
    assert before != after


def test_a_damaged_model_key_ignores_the_sections_its_mechanism_does_not_read():
    item = {"model": "Tea", "k": 0, "variant": {"file": "a.obj"}, "variant_sha256": "0", "texture_sha256": None,
            "obb": {}}
    paper = check_preset(load_preset("damage", "paper"))
    key = damage_key(item, paper, Recipe().damage, 1)
    crush = {**paper, "crush": {**paper["crush"], "compression": [0.1, 0.2]}}
    assert damage_key(item, crush, Recipe().damage, 1) == key  # a drop reads no crush section
    taller = {**paper, "drop": {**paper["drop"], "height_m": [0.5, 0.6]}}
    assert damage_key(item, taller, Recipe().damage, 1) != key


@pytest.mark.parametrize("sequence, key, words", [
    ({"presets": ["no_such_preset"]}, "'sequence.presets'", "no_such_preset"),
    ({"presets": ["several_hits"]}, "'sequence.presets'", "a sequence preset"),
    ({"presets": ["wet_scuffed"]}, "'sequence.presets'", "a surface preset"),
    ({"presets": []}, "'sequence.presets'", "names no preset"),
    ({"hits": [0, 2]}, "sequence.hits", ""),
])
def test_bad_sequences_are_one_line_errors_naming_the_preset_and_key(sequence, key, words):
    preset = load_preset("damage", "several_hits")
    preset["sequence"] = {**preset["sequence"], **sequence}
    with pytest.raises(ConfigError) as err:
        from parcel3d.core.config.preset_limits import check as check_limits

        check_limits("damage", preset, "several_hits")
        check_preset(preset)
    msg = str(err.value)
    assert key in msg and words in msg and "several_hits" in msg and "\n" not in msg


@pytest.mark.blender
def test_several_hits_on_a_real_size_box_each_dent_where_asked(sample_catalog, sample_variants, tmp_path):
    pytest.importorskip("bpy", reason="bpy is not installed")
    from farm.stages.damage import damage_one, plan_items

    from parcel3d.core.damage.sim_mesh import box_template
    from parcel3d.core.geometry.volume import manifold_volume
    from parcel3d.core.io.objio import read_obj

    preset = check_preset(load_preset("damage", "several_hits"))
    preset["sequence"]["presets"] = ["impact_rod", "box_corner"]  # point hits, each checked at its point
    preset["_hits"] = {n: preset["_hits"][n] for n in preset["sequence"]["presets"]}
    items = plan_items(sample_catalog[1], sample_variants, 1, seed=4)
    item = max(items, key=lambda i: min(i["variant"]["extents_m"]))  # a box with room for several dents
    record = damage_one(item, out=str(tmp_path), preset=preset, settings=Recipe().damage, seed=4, preview=False)
    hits = record["hits"]
    assert record["mechanism"] == "sequence" and 2 <= len(hits) <= 4 and record["damage_types"] == ["impact"]
    assert [h["preset"] for h in hits] == record["params"]["hits"]
    assert sorted({a["hit"] for a in record["attempts"]}) == list(range(len(hits)))
    for h in hits:  # each hit in its own window, of the volume it started with
        assert h["window"][0] <= h["volume_ratio_hit"] <= h["window"][1]
    # the cumulative ratio is the mesh's (our own volume) and about the product of the hits' (smoothing moves it)
    obj = read_obj(tmp_path / item["model"] / f"{item['k']:04d}" / "model.obj")
    obb = np.asarray(item["obb"]["transform"])
    local = (obj.vertices - obb[:3, 3]) @ obb[:3, :3]
    extents = np.asarray(record["extents_m"])
    assert manifold_volume(local, obj.faces) / np.prod(extents) == pytest.approx(record["volume_ratio"], rel=1e-3)
    assert record["volume_ratio"] == pytest.approx(np.prod([h["volume_ratio_hit"] for h in hits]), abs=0.03)
    # every dent is still there at the end: the board at each asked point moved in, by our own reading
    template, _ = box_template(extents, preset["template"]["cells_longest"])
    assert len(template) == len(local)
    for h in hits:
        p, n = np.asarray(h["params"]["point_box_m"]), face_normal(h["params"]["face"])
        near = np.linalg.norm(template - p, axis=1) < 1.5 * extents.max() / preset["template"]["cells_longest"]
        inward = float(((template[near] - local[near]) @ n).max())
        assert inward >= 0.2 * h["params"]["depth_rel"] * extents.min(), (h["preset"], inward)
