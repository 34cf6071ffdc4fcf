"""The planned look reaches the render: cardboard replaces the texture, decals show, bad artwork names itself."""

import colorsys
import copy
import json

import numpy as np
import pytest
from conftest import rehash
from PIL import Image

from parcel3d.core.parcel_look import compose, load_pools

pytestmark = pytest.mark.blender
pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")

BROWN = (150, 100, 55)


@pytest.fixture(scope="module")
def look_dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("look")
    boards, labels = root / "textures", root / "labels"
    boards.mkdir()
    (labels / "shipping").mkdir(parents=True)
    Image.new("RGB", (64, 64), BROWN).save(boards / "board_0000.png")
    (boards / "textures.json").write_text(json.dumps({"items": [{"file": "board_0000.png", "params": {"tile_m": 0.5}}]}))
    Image.new("RGBA", (60, 90), (20, 40, 230, 255)).save(labels / "shipping" / "000.png")  # a blue label
    (labels / "labels.json").write_text(json.dumps({"items": [{"kind": "shipping", "file": "shipping/000.png",
                                                              "size": [60, 90]}]}))
    return boards, labels


def _look_spec(specs, look_dirs, demo_manifest, sample_catalog, sample_variants):
    from farm.stages.plan import plan_specs
    from conftest import tiny_manifest

    m = tiny_manifest(demo_manifest, samples=4)
    m["scenes"]["per_group"] = 1
    m["textures"]["cardboard_p"] = 1.0
    decals = {"logos": [0, 0], "shipping_p": 1.0, "fragile": [0, 0], "fragile_p": 0.0}
    pools = load_pools(*look_dirs, m["textures"], decals)
    planned = plan_specs(sample_catalog[1], sample_variants, m, look=pools)
    spec = next(s for s in planned if s["decals"])
    return rehash({**copy.deepcopy(spec), "distractors": []})


def test_cardboard_and_a_label_show_on_the_rendered_parcel(specs, look_dirs, demo_manifest, sample_catalog,
                                                          sample_variants, tmp_path):
    from parcel3d.bl.render import render_spec

    spec = _look_spec(specs, look_dirs, demo_manifest, sample_catalog, sample_variants)
    assert spec["texture"]["kind"] == "cardboard" and spec["decals"][0]["kind"] == "shipping"
    texture = compose(spec)
    h, w = spec["texture"]["size"][1], spec["texture"]["size"][0]
    assert texture.shape == (h, w, 3) and texture.dtype == np.uint8
    blue = (texture[..., 2] > 200) & (texture[..., 0] < 60)
    assert 0 < blue.mean() < 0.2  # the label covers part of one face, not the parcel
    assert (np.abs(texture[~blue].astype(int) - BROWN).max(-1) <= 2).mean() > 0.95  # the rest is the board
    render_spec(spec, tmp_path)
    folder = tmp_path / "scenes" / spec["split"] / spec["scene_id"]
    rgb = np.asarray(Image.open(folder / "rgb.png")).astype(float) / 255
    mask = np.asarray(Image.open(folder / "mask.png")) == 1
    hsv = np.array([colorsys.rgb_to_hsv(*p) for p in rgb[mask]])
    brownish = (hsv[:, 0] > 0.03) & (hsv[:, 0] < 0.15) & (hsv[:, 1] > 0.2)
    assert brownish.mean() > 0.4  # the parcel reads as cardboard, not as its product print


def test_missing_decal_artwork_fails_the_scene_naming_the_file(specs, look_dirs, demo_manifest, sample_catalog,
                                                               sample_variants, tmp_path):
    from farm.render.worker import render_line

    spec = _look_spec(specs, look_dirs, demo_manifest, sample_catalog, sample_variants)
    spec["decals"][0]["artwork"] = str(tmp_path / "gone.png")
    result = render_line(tmp_path, "scenes.jsonl:1", json.dumps(rehash(spec)))
    assert result["status"] == "failed"
    assert "gone.png" in result["error"] and "cannot read image" in result["error"]
    assert not list((tmp_path / "scenes").glob("*/.*partial*"))
