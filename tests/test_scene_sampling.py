"""Scene specs: deterministic, valid, paper rules respected, no interpenetration."""

import copy
import json

import manifold3d
import numpy as np
import pytest
from conftest import planner, resolved, tiny_manifest

from farm.stages.plan import plan_specs
from parcel3d.core.geometry.camera import intrinsics, project, world_to_omni
from parcel3d.core.geometry.cuboid_frame import corners_object
from parcel3d.core.errors import ConfigError
from parcel3d.core.io.objio import read_obj
from parcel3d.core.config.presets import load_preset
from parcel3d.core.assets.registry import Registry
from parcel3d.core.scenes.sampling import distractor_assets, sample_scene, target_assets
from parcel3d.core.scenes.spec import spec_hash, validate_spec


def _manifest(demo_recipe):
    m = tiny_manifest(demo_recipe)
    m = m.with_values({"scenes.per_group": 5, "scenes.damaged_fraction": 0.0})
    m = m.with_values({"textures.count": 3})
    return m


@pytest.fixture(scope="module")
def specs(planned, demo_recipe):
    return plan_specs(planner(planned, _manifest(demo_recipe)))


def test_specs_valid_hashed_and_deterministic(specs, planned, demo_recipe):
    assert len(specs) == 6 * 5
    for s in specs:
        validate_spec(s)
        assert s["hash"] == spec_hash(s)
    again = plan_specs(planner(planned, _manifest(demo_recipe)))
    assert [json.dumps(a, sort_keys=True) for a in again] == [json.dumps(a, sort_keys=True) for a in specs]


def test_scene_depends_only_on_seed_and_index(planned, demo_recipe):
    registry = Registry.load(planned)
    targets = [a for a in target_assets(registry) if a.split == "train"]
    kw = dict(seed=5, split="train", targets=targets, distractors=distractor_assets(registry), envmaps=[],
              preset=load_preset("scenes", "paper"), render=tiny_manifest(demo_recipe).render, settings=demo_recipe.scenes,
              hashes={i: a["sha256"] for i, a in registry.assets.items()})
    a = sample_scene(index=7, **kw)
    sample_scene(index=3, **kw)  # planning other scenes in between changes nothing
    assert sample_scene(index=7, **kw) == a
    assert sample_scene(index=8, **kw)["hash"] != a["hash"]


def test_paper_rules(specs, sample_catalog):
    classes = {m["name"]: m for m in sample_catalog[1]["models"]}
    preset = load_preset("scenes", "paper")
    for s in specs:
        c = s["camera"]
        assert 20 <= c["elevation_deg"] <= 60 and 25 <= c["focal_mm"] <= 55 and c["sensor_mm"] == 36
        assert 0 <= len(s["distractors"]) <= 3
        for d in s["distractors"]:
            assert classes[d["model"]]["class"] == "distractor" and classes[d["model"]]["split"] == s["split"]
        assert classes[s["target"]["model"]]["split"] == s["split"]
        assert s["occlusion"]["precheck_visibility"] >= 1 - preset["occlusion"]["max"]
        # the whole 3D box projects into the frame
        R, t = world_to_omni(np.asarray(c["matrix"]))
        box = s["target"]["box"]
        corners = corners_object(box["dimensions"]) @ np.asarray(box["R_world"]).T + box["center_world"]
        uv = project(intrinsics(c["focal_mm"], 160, 120), corners @ R.T + t)
        assert (uv >= 0).all() and (uv[:, 0] <= 160).all() and (uv[:, 1] <= 120).all()
    assert any(s["distractors"] for s in specs)


def _manifold(path, matrix):
    obj = read_obj(path)
    v = obj.vertices @ np.asarray(matrix)[:3, :3].T + np.asarray(matrix)[:3, 3]
    return manifold3d.Manifold(manifold3d.Mesh(vert_properties=v.astype(np.float32), tri_verts=obj.faces.astype(np.uint32)))


def test_no_interpenetration_by_manifold_intersection(specs, planned):
    checked = 0
    for s in specs:
        files = resolved(planned, s)
        solids = [_manifold(files.target_mesh, s["target"]["matrix"])]
        solids += [_manifold(mesh, d["matrix"]) for d, (mesh, _) in zip(s["distractors"], files.distractors)]
        for i in range(len(solids)):
            for j in range(i + 1, len(solids)):
                assert (solids[i] ^ solids[j]).volume() < 1e-9
                checked += 1
    assert checked > 0


def test_target_box_matches_its_mesh(specs, planned):
    for s in specs[:6]:
        obj = read_obj(resolved(planned, s).target_mesh)
        m = np.asarray(s["target"]["matrix"])
        world = obj.vertices @ m[:3, :3].T + m[:3, 3]
        box = s["target"]["box"]
        local = (world - box["center_world"]) @ np.asarray(box["R_world"])
        W, H, L = box["dimensions"]
        assert np.ptp(local, axis=0) == pytest.approx([L, H, W], rel=1e-3)
        assert world[:, 2].min() == pytest.approx(0.0, abs=1e-6)  # resting on the ground


def test_validation_names_the_key(specs):
    bad = copy.deepcopy(specs[0])
    del bad["camera"]["focal_mm"]
    with pytest.raises(ConfigError, match="camera.focal_mm is missing"):
        validate_spec(bad, "scenes.jsonl:1")
    bad = copy.deepcopy(specs[0])
    bad["render"]["samples"] = "many"
    with pytest.raises(ConfigError, match="render.samples"):
        validate_spec(bad)
    bad = copy.deepcopy(specs[0])
    bad["target"]["matrix"][0][0] = float("nan")
    with pytest.raises(ConfigError, match="target.matrix must be a 4x4 matrix of finite numbers"):
        validate_spec(bad)
    for where in ("render", "camera", "target", "environment", "effects", "occlusion", "texture"):
        bad = copy.deepcopy(specs[0])
        bad[where]["smaples"] = 3
        with pytest.raises(ConfigError, match=f"unknown key '{where}.smaples'"):
            validate_spec(bad)
    bad = copy.deepcopy(specs[0])
    bad["surprise"] = 1
    with pytest.raises(ConfigError, match="unknown key 'surprise'"):
        validate_spec(bad)


def test_grounded_preset_and_unknown_preset_key(tmp_path):
    grounded = load_preset("scenes", "grounded")
    assert grounded["effects"]["floor"] is True and grounded["camera"]["focal_mm"] == [25.0, 55.0]
    path = tmp_path / "mine.json"
    path.write_text('{"effects": {"flor": true}}')
    with pytest.raises(ConfigError) as err:
        load_preset("scenes", str(path), allow_file=True)
    assert "effects.flor" in str(err.value) and str(path) in str(err.value)
    with pytest.raises(ConfigError, match="must be letters, digits"):
        load_preset("scenes", str(path))  # a manifest names presets, never files
    with pytest.raises(ConfigError, match="unknown scenes preset 'nope'"):
        load_preset("scenes", "nope")
