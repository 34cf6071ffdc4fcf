import json

import pytest

from parcel3d.core.errors import ConfigError
from parcel3d.core.config.manifest import DEFAULTS, load_recipe


def write(tmp_path, data):
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps(data))
    return path


def test_defaults_are_the_papers():
    m = load_recipe(None)
    assert m.catalog.cuboid.picked_chamfer_max == 0.1 and m.variants.per_model == 10
    assert m.scenes.per_group == 200 and m.render.width == 1080


def test_unknown_key_names_key_and_file(tmp_path):
    path = write(tmp_path, {"catalog": {"cuboid": {"smaples": 5}}})
    with pytest.raises(ConfigError) as err:
        load_recipe(path)
    assert "catalog.cuboid.smaples" in str(err.value) and str(path) in str(err.value)


def test_wrong_type_and_range(tmp_path):
    with pytest.raises(ConfigError, match="'seed' must be an integer"):
        load_recipe(write(tmp_path, {"seed": "seven"}))
    with pytest.raises(ConfigError, match="scale_low <= scale_mode"):
        load_recipe(write(tmp_path, {"variants": {"scale_low": 3.0}}))
    bad = tmp_path / "broken.json"
    bad.write_text("{ nope")
    with pytest.raises(ConfigError, match="not valid JSON"):
        load_recipe(bad)


def test_overrides_and_relative_paths(tmp_path):
    path = write(tmp_path, {"seed": 1, "assets": {"gso": ["gso_here"]}})
    m = load_recipe(path, ["seed=9", "render.width=64", "scenes.damaged_fraction=0.25", "assets.gso=/data/gso"])
    assert m.seed == 9 and m.render.width == 64 and m.scenes.damaged_fraction == 0.25
    assert m.get("assets.gso") == ["/data/gso"]
    assert load_recipe(path).get("assets.gso") == [str((tmp_path / "gso_here").resolve())]
    with pytest.raises(ConfigError, match="unknown key 'render.widht'"):
        load_recipe(path, ["render.widht=5"])
    assert DEFAULTS["seed"] == 0  # overrides never leak into the defaults
