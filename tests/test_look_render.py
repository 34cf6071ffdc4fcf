"""The planned look reaches the render: cardboard replaces the texture, decals show, bad artwork names itself."""

import colorsys
import copy
import json

import numpy as np
import pytest
from conftest import rehash
from PIL import Image

from parcel3d.core.look.parcel import compose

pytestmark = pytest.mark.blender
pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")

BROWN = (150, 100, 55)


@pytest.fixture(scope="module")
def look_release(planned, tmp_path_factory):
    """A copy of the planned release whose only board is plain brown and only label plain blue."""
    from conftest import copy_release

    from parcel3d.core.io.hashing import sha256_file
    from parcel3d.core.assets.registry import _asset

    rel = copy_release(planned, tmp_path_factory.mktemp("look") / "rel")
    board = rel / "assets" / "textures" / "board_brown.png"
    label = rel / "assets" / "labels" / "shipping" / "blue.png"
    Image.new("RGB", (64, 64), BROWN).save(board)
    Image.new("RGBA", (60, 90), (20, 40, 230, 255)).save(label)  # a blue label
    path = rel / "assets" / "registry.json"
    doc = json.loads(path.read_text())
    doc["assets"] = {k: v for k, v in doc["assets"].items() if not k.startswith(("board:", "label:"))}
    doc["assets"]["board:brown"] = _asset("board", "shared", {"image": (board.relative_to(rel).as_posix(),
                                                                        sha256_file(board))},
                                          tile_m=0.5, preset="brown")
    doc["assets"]["label:shipping/blue"] = _asset("label", "shared", {"image": (label.relative_to(rel).as_posix(),
                                                                                sha256_file(label))},
                                                  label_kind="shipping", aspect=60 / 90)
    path.unlink()  # the copy's registry is a hard link to the planned release's: replace, never edit in place
    path.write_text(json.dumps(doc))
    return rel


def _look_spec(look_release, demo_recipe):
    from conftest import planner, tiny_manifest

    from farm.stages.plan import plan_specs

    m = tiny_manifest(demo_recipe, samples=4)
    m = m.with_values({"scenes.per_group": 1, "scenes.damaged_fraction": 0.0})
    m = m.with_values({"textures.cardboard_p": 1.0, "textures.count": 1})
    m = m.with_values({"decals.logos": [0, 0], "decals.shipping_p": 1.0, "decals.fragile": [0, 0], "decals.fragile_p": 0.0})
    spec = next(s for s in plan_specs(planner(look_release, m)) if s["decals"])
    return rehash({**copy.deepcopy(spec), "distractors": []})


def test_cardboard_and_a_label_show_on_the_rendered_parcel(look_release, demo_recipe):
    from conftest import resolved

    from parcel3d.bl.render import render_spec

    spec = _look_spec(look_release, demo_recipe)
    assert spec["texture"]["kind"] == "cardboard" and spec["decals"][0]["kind"] == "shipping"
    texture = compose(spec, resolved(look_release, spec))
    h, w = spec["texture"]["size"][1], spec["texture"]["size"][0]
    assert texture.shape == (h, w, 3) and texture.dtype == np.uint8
    blue = (texture[..., 2] > 200) & (texture[..., 0] < 60)
    assert 0 < blue.mean() < 0.2  # the label covers part of one face, not the parcel
    assert (np.abs(texture[~blue].astype(int) - BROWN).max(-1) <= 2).mean() > 0.95  # the rest is the board
    render_spec(spec, look_release)
    folder = look_release / "scenes" / spec["split"] / spec["scene_id"]
    rgb = np.asarray(Image.open(folder / "rgb.png")).astype(float) / 255
    mask = np.asarray(Image.open(folder / "mask.png")) == 1
    hsv = np.array([colorsys.rgb_to_hsv(*p) for p in rgb[mask]])
    brownish = (hsv[:, 0] > 0.03) & (hsv[:, 0] < 0.15) & (hsv[:, 1] > 0.2)
    assert brownish.mean() > 0.4  # the parcel reads as cardboard, not as its product print


def test_missing_decal_artwork_fails_the_scene_naming_the_file(look_release, demo_recipe, tmp_path):
    from conftest import copy_release

    from farm.render.worker import render_line

    rel = copy_release(look_release, tmp_path / "rel")
    spec = _look_spec(rel, demo_recipe)
    (rel / "assets" / "labels" / "shipping" / "blue.png").unlink()
    result = render_line(rel, "scenes.jsonl:1", json.dumps(spec))
    assert result["status"] == "failed"
    assert "assets/labels/shipping/blue.png" in result["error"] and "missing" in result["error"]
    assert not list((rel / "scenes").glob("*/.*partial*"))
