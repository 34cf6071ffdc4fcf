"""The one recipe object: declared once, changed the same way by --set and the panels, frozen."""

import dataclasses
import json

import numpy as np
import pytest

from parcel3d.core import tolerances as tol
from parcel3d.core.config import manifest
from parcel3d.core.config.recipe import MAX_BULGE_LIMIT, Recipe, SceneSettings, declared
from parcel3d.core.errors import ConfigError


def test_every_key_is_declared_once_with_a_type_and_help():
    keys = declared()
    assert set(keys) == set(manifest.SCHEMA) == set(manifest.HELP)
    for key, f in keys.items():
        assert f.metadata["help"].strip(), key
        value = Recipe().get(key)
        checked, err = f.metadata["check"].check(value)
        assert err is None, f"{key}: its default {value!r} fails its own check: {err}"


def test_the_defaults_are_the_papers():
    r = Recipe()
    assert (r.catalog.cuboid.picked_chamfer_max, r.catalog.cuboid.picked_nc_min) == (0.1, 0.9)
    assert (r.catalog.cuboid.removed_chamfer_max, r.catalog.cuboid.removed_nc_min) == (0.5, 0.8)
    assert r.catalog.splits.as_dict() == {"train": 0.7, "validation": 0.15, "test": 0.15}
    assert (r.variants.per_model, r.variants.scale_low, r.variants.scale_mode, r.variants.scale_high) == (10, 0.5, 1, 2)
    assert r.damage.window == (0.75, 0.9) and r.scenes.per_group == 200 and r.scenes.damaged_fraction == 0.5
    assert r.textures.cardboard_p == 0.6 and r.textures.count == 230
    assert r.decals.logos == (0, 3) and r.decals.shipping_p == 0.6 and r.decals.fragile == (0, 2)
    assert (r.render.width, r.render.height, r.render.samples) == (1080, 720, 128)


def test_set_and_the_panels_change_a_recipe_the_same_way():
    by_set = manifest.load_recipe(None, ["seed=7", "render.width=640", "decals.logos=[1, 2]",
                                         "scenes.place_tries=5"])
    by_panel = Recipe().with_values({"seed": 7, "render.width": 640, "decals.logos": [1, 2],
                                     "scenes.place_tries": 5})
    assert by_set == by_panel and by_set.to_dict() == by_panel.to_dict()
    assert by_panel.decals.logos == (1, 2) and by_panel.render.height == 720  # the rest stays


@pytest.mark.parametrize("values, says", [
    ({"render.width": 8}, "'render.width' must be within [16, 16384], got 8"),
    ({"damage.max_bulge": 1.5}, "'damage.max_bulge' must be within [1, 1.3], got 1.5"),
    ({"scenes.place_tries": 0}, "'scenes.place_tries' must be within [1, 10000], got 0"),
    ({"damage.volume_min": 0.95}, "'damage' needs volume_min < volume_max"),
])
def test_changes_are_checked_like_a_manifest(values, says):
    with pytest.raises(ConfigError, match=f"^the panels: {says.replace('[', '.').replace(']', '.')}"):
        Recipe().with_values(values)


def test_a_recipe_is_frozen_and_round_trips_through_json(tmp_path):
    r = Recipe().with_values({"seed": 3, "textures.presets": ["white_mailer"]})
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.seed = 4
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.render.width = 4
    path = tmp_path / "resolved.json"
    path.write_text(json.dumps(manifest.release_manifest(r)))
    back = manifest.load_resolved(path)
    assert back == r and back.source == str(path)
    assert json.loads(json.dumps(r.to_dict())) == r.to_dict()  # plain JSON values only


def test_the_damage_gate_never_passes_what_validate_refuses():
    assert MAX_BULGE_LIMIT == pytest.approx(1.0 + tol.DAMAGED_INSIDE_TOL)
    assert manifest.SCHEMA["damage.max_bulge"].hi == MAX_BULGE_LIMIT


def test_placement_tunables_reach_the_placement():
    """Fewer tries leave more distractors out of a crowded ring; a wider gap keeps footprints apart."""
    from parcel3d.core.scenes.placement import apart, place_around

    square = lambda c, r: np.array([[c[0] - r, c[1] - r], [c[0] + r, c[1] - r], [c[0] + r, c[1] + r],
                                     [c[0] - r, c[1] + r]])
    place = lambda d, p, yaw: np.asarray(p, float)
    footprint = lambda d, m: square(m, 0.1)

    def placed(settings):
        outlines = [square((0.0, 0.0), 0.3)]
        rng = np.random.default_rng(4)
        got, dropped = place_around(rng, list(range(30)), (0.0, 0.0), 0.3, [0.0, 0.01], place, footprint,
                                    lambda d: 0.1, outlines, settings)
        return got, outlines

    many, _ = placed(SceneSettings())
    few, _ = placed(dataclasses.replace(SceneSettings(), place_tries=1))
    assert len(few) < len(many)
    wide = dataclasses.replace(SceneSettings(), footprint_gap_m=0.15)
    _, outlines = placed(wide)
    for i in range(len(outlines)):
        for j in range(i + 1, len(outlines)):
            assert apart(outlines[i], outlines[j], 0.15 - 1e-9)


def test_voxel_resolution_is_a_recipe_key_recorded_in_the_spec():
    from parcel3d.core.io import binvox
    from parcel3d.core.scenes.outputs import binvox_bytes

    import trimesh

    box = trimesh.creation.box((0.4, 0.2, 0.3))
    for res in (16, 48):
        vox = binvox.decode(binvox_bytes(box.vertices, box.faces, [0.3, 0.2, 0.4], res))
        assert vox.dims == (res, res, res)
        # the box fills its share of the grid (an independent count: cells whose centres are inside)
        pitch = vox.scale / res
        centres = vox.translate[0] + (np.arange(res) + 0.5) * pitch
        inside = [np.abs(centres) < h for h in (0.2, 0.1, 0.15)]
        expected = inside[0][:, None, None] & inside[1][None, :, None] & inside[2][None, None, :]
        assert (vox.grid & expected).sum() == expected.sum()


def test_the_documented_keys_are_the_recipes():
    """docs/commands.md lists every key as `python -m farm keys` prints it: the doc cannot drift."""
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parent.parent
    printed = subprocess.run([sys.executable, "-m", "farm", "keys"], cwd=repo, capture_output=True, text=True,
                             timeout=120)
    assert printed.returncode == 0, printed.stderr
    assert printed.stdout == manifest.keys_table()
    assert len(printed.stdout.splitlines()) == len(declared()) + 2
    assert manifest.keys_table() in (repo / "docs" / "commands.md").read_text(encoding="utf-8")
