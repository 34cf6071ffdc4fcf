"""Environment maps through Blender: RLE .hdr written by Blender, Poly Haven / Laval layouts rendered,
and a worker that keeps a map loaded renders the same pixels as one that reloads it."""

import copy
import json

import numpy as np
import OpenEXR
import pytest
from conftest import add_env_asset, copy_release, rehash, with_env_map
from PIL import Image

from parcel3d.core.io import hdr
from parcel3d.core.envmaps import panorama

pytestmark = pytest.mark.blender
bpy = pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")


def _blender_pixels(path):
    """(h, w, 3) float32 as Blender itself decodes the file, top row first."""
    img = bpy.data.images.load(str(path), check_existing=False)
    try:
        px = np.empty(img.size[0] * img.size[1] * 4, np.float32)
        img.pixels.foreach_get(px)
        return px.reshape(img.size[1], img.size[0], 4)[::-1, :, :3]
    finally:
        bpy.data.images.remove(img)


def _blender_hdr(path, rgb):
    """Blender writes (h, w, 3) float ``rgb`` (top row first) as a Radiance .hdr (its own RLE writer)."""
    h, w = rgb.shape[:2]
    img = bpy.data.images.new("write", w, h, float_buffer=True, alpha=False)
    rgba = np.concatenate([rgb[::-1], np.ones((h, w, 1), np.float32)], axis=-1)
    img.pixels.foreach_set(rgba.astype(np.float32).ravel())
    img.filepath_raw, img.file_format = str(path), "HDR"
    img.save()
    bpy.data.images.remove(img)
    return path


def test_blender_rle_hdr_reads_as_blender_reads_it(tmp_path):
    rng = np.random.default_rng(3)
    rgb = np.repeat(np.repeat(rng.uniform(0, 30, (8, 16, 3)), 4, axis=0), 5, axis=1)  # long runs ...
    rgb[::3] *= rng.uniform(0.5, 1.5, rgb[::3].shape)                                # ... and noisy rows
    path = _blender_hdr(tmp_path / "blender.hdr", rgb.astype(np.float32))
    data = path.read_bytes()
    head = hdr.read_header(data, path)
    assert (head.width, head.height, head.axes) == (80, 32, ("-Y", "+X"))
    assert data[head.data_offset:head.data_offset + 4] == bytes([2, 2, 0, 80])  # new-style RLE scanlines
    assert np.array_equal(hdr.read_hdr(path), _blender_pixels(path))


def test_a_real_polyhaven_file_reads_as_blender_reads_it(shared_dir):
    path = shared_dir / "hdri" / "venice_sunset_1k.hdr"
    ours = panorama.read_panorama(path)
    assert ours.shape == (512, 1024, 3)
    assert np.array_equal(ours, _blender_pixels(path))


def _env_spec(release, specs, path, name, strength=1.0):
    """specs[1], tiny and plain, lit by the map at ``path`` (put into ``release``'s registry as ``name``)."""
    spec = copy.deepcopy(specs[1])
    spec["render"].update(width=64, height=48, samples=2, denoise=False, adaptive_threshold=0.0)
    spec["distractors"], spec["decals"] = [], []
    spec["texture"] = {"kind": "original", "compose": False}  # no painting: the map is what is tested
    env_id, digest = add_env_asset(release, path, name)
    return with_env_map(rehash(spec), env_id, digest, strength)


def _srgb8(linear):
    c = np.clip(linear, 0, 1)
    return np.round(255 * np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055))


def test_polyhaven_and_laval_layouts_render(planned, specs, tmp_path):
    """A Poly Haven folder (RLE .hdr by Blender + half .exr of one asset) and a Laval folder (float .exr)."""
    from parcel3d.bl.render import render_spec

    ph, laval = tmp_path / "polyhaven", tmp_path / "laval" / "batch1"
    ph.mkdir()
    laval.mkdir(parents=True)
    _blender_hdr(ph / "warm_room_1k.hdr", np.full((32, 64, 3), [0.6, 0.3, 0.1], np.float32))
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {"RGB": np.full((32, 64, 3), [0.5, 0.25, 0.1], np.float16)}) as f:
        f.write(str(ph / "warm_room_2k.exr"))
    with OpenEXR.File({"compression": OpenEXR.PIZ_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {c: np.full((97, 194), v, np.float32) for c, v in zip("RGB", (0.05, 0.2, 0.45))}) as f:
        f.write(str(laval / "pano_0001.exr"))
    maps = panorama.list_panoramas([ph, tmp_path / "laval"])
    assert [p.rsplit("/", 1)[1] for p in maps] == ["pano_0001.exr", "warm_room_2k.exr"]
    release = copy_release(planned, tmp_path / "release")
    for n, path in enumerate(maps + [str(ph / "warm_room_1k.hdr")]):
        colour = panorama.read_panorama(path)[0, 0]
        folder = tmp_path / "out" / path.rsplit("/", 1)[1]
        render_spec(_env_spec(release, specs, path, f"map{n}"), release, folder=folder)
        rgb = np.asarray(Image.open(folder / "rgb.png"), float)
        background = np.asarray(Image.open(folder / "mask.png")) == 0
        assert background.mean() > 0.5
        got = np.median(rgb[background], axis=0)
        assert np.abs(got - _srgb8(colour)).max() <= 2, (path, got, _srgb8(colour))


def test_a_worker_keeps_a_map_loaded_and_renders_the_same_pixels(planned, specs, tmp_path):
    from parcel3d.bl import scene as bl_scene
    from parcel3d.bl.render import render_spec

    release = copy_release(planned, tmp_path / "release")
    source = tmp_path / "map.hdr"
    rng = np.random.default_rng(4)
    _blender_hdr(source, rng.uniform(0.0, 2.0, (64, 128, 3)).astype(np.float32))
    spec = _env_spec(release, specs, source, "noise")
    path = str((release / "assets" / "envmaps" / "noise.hdr").resolve())
    bl_scene._hard_reset()  # a fresh worker: nothing cached
    render_spec(spec, release, folder=tmp_path / "a")
    assert bl_scene.cached_envmaps() == [path]
    image = bpy.data.images[bl_scene._ENVMAPS[path]["image"]]
    render_spec(spec, release, folder=tmp_path / "b")  # soft reset: the map stays decoded
    assert bpy.data.images[bl_scene._ENVMAPS[path]["image"]] == image
    assert image.has_data  # still decoded after two renders: not read from the file again
    assert [s.name for s in bpy.data.scenes if not s.use_fake_user] == ["Scene"]
    for name in ("rgb.png", "mask.png", "depth.exr", "annotations.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    _blender_hdr(source, np.full((64, 128, 3), 0.1, np.float32))  # the map is replaced: it is read again
    dark_spec = _env_spec(release, specs, source, "noise")
    assert dark_spec["assets"] != spec["assets"]
    render_spec(dark_spec, release, folder=tmp_path / "c")
    dark = np.asarray(Image.open(tmp_path / "c" / "rgb.png"), float).mean()
    assert dark < np.asarray(Image.open(tmp_path / "a" / "rgb.png"), float).mean() - 20
    assert json.loads((tmp_path / "c" / "annotations.json").read_text())["spec"] == dark_spec
