"""Every asset kind respects the train / validation / test split, for several seeds (no rendering).

The registry of a planned release is rebuilt for other seeds from its own stage records (as plan
would), with environment maps and damaged models added, and a few thousand scenes are sampled.
"""

from __future__ import annotations

import copy
import json
import os
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from conftest import copy_release, tiny_manifest

from farm.stages.imports import import_envmaps
from farm.stages.plan import plan_specs
from parcel3d.core.catalog import entry as cat
from parcel3d.core.assets import registry as reg
from parcel3d.core.errors import ConfigError
from parcel3d.core.io.hashing import sha256_file
from parcel3d.core.config.presets import load_preset
from parcel3d.core.scenes.plan import ScenePlanner

SEEDS = (23, 1, 7, 99, 2024)
PER_GROUP = 70  # 6 groups: 420 scenes a seed, 2,100 in all


def _envmaps(folder: Path, n: int) -> list[str]:
    import OpenEXR

    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        rgb = np.full((4, 8, 3), 0.5 + 0.01 * k, np.float32)
        with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION}, {"RGB": rgb}) as f:
            f.write(str(folder / f"map_{k:02d}.exr"))
    return [str(folder)]


def _read(path):
    return json.loads(Path(path).read_text())


@pytest.fixture(scope="module")
def stage_records(planned, tmp_path_factory):
    """A copy of the planned release with env maps and (stand-in) damaged models, and its records."""
    rel = copy_release(planned, tmp_path_factory.mktemp("leak") / "rel")
    envmaps, failed = import_envmaps(_envmaps(rel.parent / "maps", 12), rel / "assets" / "envmaps")
    assert not failed
    catalog = _read(rel / "catalog.json")
    variants = {m["name"]: _read(rel / "assets/scaled" / m["name"] / "variants.json") for m in cat.picked(catalog)}
    damaged = []
    for name, record in sorted(variants.items()):
        for k, v in enumerate(record["variants"][:2]):  # a stand-in dent: the variant itself, impact on +x
            folder = rel / "assets/damaged" / name / f"{k:04d}"
            folder.mkdir(parents=True)
            os.link(rel / "assets/scaled" / name / v["file"], folder / "model.obj")
            damaged.append({"model": name, "k": k, "variant": v["index"], "extents_m": v["extents_m"],
                            "obb": record["obb"], "volume_ratio": 0.8, "preset": "paper",
                            "impact": {"direction": [1.0, 0.0, 0.0], "face": "+x"},
                            "outputs": {"model.obj": sha256_file(folder / "model.obj")}})
    models = {m["name"]: _read(rel / "assets/models" / m["name"] / "model.json")
              for m in catalog["models"] if m["class"] == "distractor"}
    boards = _read(rel / "assets/textures/textures.json")["items"]
    labels = _read(rel / "assets/labels/labels.json")
    return rel, dict(catalog=catalog, variants=variants, damaged=damaged, models=models, boards=boards,
                     labels=labels, envmaps=envmaps)


def _registry(rel, records, seed, fractions, shared=()):
    catalog = copy.deepcopy(records["catalog"])
    cat.assign_groups_and_splits(catalog["models"], seed, fractions)  # the catalog's splits for this seed
    doc = reg.build(**{**records, "catalog": catalog}, seed=seed, fractions=fractions, shared=list(shared))
    return reg.Registry(rel, doc)


def _uses(spec) -> dict[str, set[str]]:
    """Asset kind -> ids a spec uses (the GSO models behind variants and damaged models count as 'model')."""
    out = defaultdict(set)
    for asset_id in spec["assets"]:
        out[asset_id.split(":")[0]].add(asset_id)
    out["group"].add(spec["target"]["model"])
    return out


@pytest.fixture(scope="module")
def sampled(stage_records, demo_recipe):
    """(seed, registry, specs) for every seed: a few thousand scenes of the paper preset."""
    rel, records = stage_records
    # 320x240: the occlusion pre-check (a quarter of the size) must resolve a few percent of the target
    manifest = tiny_manifest(demo_recipe, width=320, height=240)
    manifest = manifest.with_values({"scenes.per_group": PER_GROUP, "scenes.damaged_fraction": 0.5})
    manifest = manifest.with_values({"textures.count": 3})
    preset = load_preset("scenes", "paper")
    out = []
    for seed in SEEDS:
        manifest = manifest.with_values({"seed": seed})
        registry = _registry(rel, records, seed, manifest.catalog.splits.as_dict())
        out.append((seed, registry, plan_specs(ScenePlanner(registry, manifest, preset))))
    return out


def test_no_asset_of_a_validation_or_test_scene_is_used_by_a_train_scene(sampled):
    kinds_seen = set()
    total = 0
    for seed, registry, specs in sampled:
        total += len(specs)
        used = defaultdict(lambda: defaultdict(set))  # kind -> split -> ids
        for s in specs:
            for kind, ids in _uses(s).items():
                used[kind][s["split"]] |= ids
            for asset_id in s["assets"]:  # the stronger rule: every asset is of the scene's own split
                assert registry.get(asset_id)["split"] == s["split"], (seed, s["scene_id"], asset_id)
        for kind, by_split in used.items():
            for held_out in ("validation", "test"):
                assert not by_split["train"] & by_split[held_out], (seed, kind, held_out)
            assert not by_split["validation"] & by_split["test"], (seed, kind)
        kinds_seen |= {k for k, v in used.items() if all(v[s] for s in ("train", "validation", "test"))}
        assert sum(s["category"] == "damaged box" for s in specs) > 0.3 * len(specs)
    assert total >= 2000
    # every kind occurred in every split (the check above was not vacuous)
    assert {"variant", "damaged", "model", "env", "board", "label", "group"} <= kinds_seen, kinds_seen


def test_a_split_without_an_asset_of_a_kind_is_an_error_never_a_fallback(stage_records, demo_recipe):
    rel, records = stage_records
    manifest = tiny_manifest(demo_recipe, width=64, height=48)
    manifest = manifest.with_values({"textures.count": 3})
    fractions = manifest.catalog.splits.as_dict()
    two_maps = {**records, "envmaps": records["envmaps"][:2]}  # two maps cannot cover three splits
    registry = _registry(rel, two_maps, 23, fractions)
    with pytest.raises(ConfigError, match=r"no environment map in split '\w+' .*add maps to assets.hdri"):
        ScenePlanner(registry, manifest, load_preset("scenes", "paper"))
    # ... unless the user shares that kind on purpose (recorded in the datasheet)
    registry = _registry(rel, two_maps, 23, fractions, shared=("envmaps",))
    planner = ScenePlanner(registry, manifest, load_preset("scenes", "paper"))
    assert {registry.get(i)["split"] for i in registry.ids("env")} == {"shared"}
    assert len(plan_specs(planner)) == 12
    one_board = {**records, "boards": records["boards"][:1]}
    with pytest.raises(ConfigError, match="no cardboard board in split"):
        ScenePlanner(_registry(rel, one_board, 23, fractions), manifest,
                     load_preset("scenes", "paper"))


# --------------------------------------------------------------------------------------------
# the sampled distributions follow the preset (a sampling bug fails here, before any rendering)


def _all(sampled):
    return [s for _, _, specs in sampled for s in specs]


def _uniform(values, lo, hi):
    from scipy import stats

    return stats.kstest(np.asarray(values, float), "uniform", args=(lo, hi - lo)).pvalue


def _binomial_ok(k: int, n: int, p: float, z: float = 5.0) -> bool:
    return abs(k - n * p) <= z * np.sqrt(n * p * (1 - p)) + 1


def test_camera_draws_follow_the_preset(sampled):
    specs = _all(sampled)
    cam = load_preset("scenes", "paper")["camera"]
    intact = [s for s in specs if s["category"] == "normal box"]
    for key in ("elevation_deg", "focal_mm", "roll_deg"):
        values = [s["camera"][key] for s in specs]
        lo, hi = cam[key]
        assert min(values) >= lo and max(values) <= hi, key
        assert _uniform(values, lo, hi) > 1e-4, key  # Kolmogorov-Smirnov against the preset's uniform range
    assert _uniform([s["camera"]["azimuth_deg"] for s in intact], 0, 360) > 1e-4
    assert np.mean([abs(s["camera"]["roll_deg"]) > 1.0 for s in specs]) > 0.8  # rolled cameras, not level ones
    assert all(s["camera"]["truncation_target"] is None for s in specs)  # the paper preset never truncates


def test_damaged_parcels_show_their_impact(sampled):
    damaged = [s for s in _all(sampled) if s["category"] == "damaged box"]
    visible = [s for s in damaged if s["target"]["damage"]["impact_visible"]]
    assert len(visible) >= 0.95 * len(damaged)
    window = load_preset("scenes", "paper")["camera"]["damaged_azimuth_window_deg"]
    for s in visible:
        d = s["target"]["damage"]
        assert abs((s["camera"]["azimuth_deg"] - d["impact_azimuth_deg"] + 180) % 360 - 180) <= window + 1e-6
        assert np.hypot(*d["impact_direction_world"][:2]) > 0.3


def test_resting_faces_follow_the_weights(sampled):
    weights = load_preset("scenes", "paper")["target"]["resting"]
    intact = [s for s in _all(sampled) if s["category"] == "normal box"]
    total = sum(weights.values())
    for size, w in weights.items():
        k = sum(s["target"]["resting"]["size"] == size for s in intact)
        assert _binomial_ok(k, len(intact), w / total), (size, k, len(intact))


def test_occluders_hit_their_visibility_range_and_distractors_their_counts(sampled):
    occ = load_preset("scenes", "paper")["occlusion"]
    dist = load_preset("scenes", "paper")["distractors"]
    specs = _all(sampled)
    with_distractors = [s for s in specs if s["distractors"] or s["occlusion"]["distractors_dropped"]]
    occluded = [s for s in specs if s["occlusion"]["occluder"] is not None]
    for s in specs:
        assert s["occlusion"]["precheck_visibility"] >= 1 - occ["max"]  # the paper's limit, always
    for s in occluded:
        lo, hi = occ["visibility"]
        assert lo <= s["occlusion"]["target_visibility"] <= hi
        assert any(d["instance_id"] == s["occlusion"]["occluder"] for d in s["distractors"])
    # an occluder is tried in occlusion.share of the scenes with distractors; most tries succeed
    share = len(occluded) / len(with_distractors)
    assert 0.6 * occ["share"] <= share <= occ["share"] + 5 * np.sqrt(occ["share"] * (1 - occ["share"]) /
                                                                       len(with_distractors))
    visibilities = np.array([s["occlusion"]["precheck_visibility"] for s in occluded])
    assert visibilities.std() > 0.03  # spread over the range, not stuck at one value
    # requested counts (placed + left out) are uniform over min..max
    requested = [len(s["distractors"]) + s["occlusion"]["distractors_dropped"] for s in specs]
    n = len(requested)
    for c in range(dist["min"], dist["max"] + 1):
        assert _binomial_ok(requested.count(c), n, 1 / (dist["max"] - dist["min"] + 1)), c


def test_truncation_hits_its_target_in_the_grounded_preset(stage_records, demo_recipe):
    from parcel3d.core.geometry.camera import intrinsics
    from parcel3d.core.scenes.camera_sampling import box_truncation

    rel, records = stage_records
    manifest = tiny_manifest(demo_recipe, width=64, height=48)
    manifest = manifest.with_values({"scenes.per_group": 50, "scenes.damaged_fraction": 0.0})
    manifest = manifest.with_values({"textures.count": 3})
    preset = load_preset("scenes", "grounded")
    registry = _registry(rel, records, 23, manifest.catalog.splits.as_dict())
    specs = plan_specs(ScenePlanner(registry, manifest, preset))
    truncated = [s for s in specs if s["camera"]["truncation_target"] is not None]
    assert _binomial_ok(len(truncated), len(specs), preset["truncation"]["share"])
    lo, hi = preset["truncation"]["range"]
    for s in truncated:
        c = s["camera"]
        K = intrinsics(c["focal_mm"], 64, 48, c["sensor_mm"])
        got = box_truncation(np.asarray(c["matrix"]), K, s["target"]["box"], 64, 48)
        assert lo <= c["truncation_target"] <= hi and got == pytest.approx(c["truncation_target"], abs=2e-3)
