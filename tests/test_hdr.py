"""Radiance .hdr and EXR panoramas: our reader against files written by independent writers.

The flat RGBE files are written here by a straightforward encoder (Radiance's float -> RGBE rule);
the run-length encoded ones by Blender (tests marked ``blender``); EXRs by the OpenEXR package.
Poly Haven and Laval layouts are small synthetic files with those names, formats and aspect.
"""

import math
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

from parcel3d.core.io import hdr
from parcel3d.core.envmaps import panorama
from parcel3d.core.errors import Parcel3DError


def float_to_rgbe(rgb: np.ndarray) -> np.ndarray:
    """(h, w, 3) float -> (h, w, 4) uint8, Radiance's rule: mantissas m = floor(c * 256 * f / v), v = f * 2**e."""
    out = np.zeros(rgb.shape[:2] + (4,), np.uint8)
    for (y, x), v in np.ndenumerate(rgb.max(axis=2)):
        if v < 1e-32:
            continue
        f, e = math.frexp(float(v))
        scale = f * 256.0 / float(v)
        out[y, x] = [int(c * scale) for c in rgb[y, x]] + [e + 128]
    return out


def write_flat_hdr(path, rgb, resolution=None, header=b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n", order=None):
    """A flat (uncompressed) .hdr; ``order`` rearranges the top-down (h, w, 4) pixels to match ``resolution``."""
    h, w = rgb.shape[:2]
    rgbe = float_to_rgbe(rgb)
    if order is not None:
        rgbe = order(rgbe)
    path.write_bytes(header + (resolution or f"-Y {h} +X {w}").encode() + b"\n" + rgbe.tobytes())
    return path


def decoded(rgb):
    """What an RGBE file holds for ``rgb``, decoded as Blender does (m * 2**(e - 136))."""
    rgbe = float_to_rgbe(rgb)
    return rgbe[..., :3] * np.ldexp(1.0, rgbe[..., 3].astype(int) - 136)[..., None] * (rgbe[..., 3:] > 0)


def _image(h=6, w=12, seed=0):
    rng = np.random.default_rng(seed)
    rgb = rng.uniform(0.0, 1.0, (h, w, 3)) * rng.choice([0.01, 1.0, 40.0], (h, w, 1))
    rgb[0, 0] = [0.0, 0.0, 0.0]  # black: exponent 0
    rgb[:, 0, 0] = 1.0           # never a (2, 2, x) new-RLE marker at a scanline's start
    return rgb.astype(np.float32)


def test_flat_rgbe_decodes_to_what_was_encoded(tmp_path):
    rgb = _image(6, 12)
    got = hdr.read_hdr(write_flat_hdr(tmp_path / "flat.hdr", rgb))
    assert got.shape == (6, 12, 3) and got.dtype == np.float32
    assert np.array_equal(got, decoded(rgb).astype(np.float32))
    # and within RGBE precision of the floats themselves: one mantissa step of the brightest channel
    assert (np.abs(got - rgb) <= rgb.max(axis=2, keepdims=True) / 128 + 1e-30).all()


@pytest.mark.parametrize("resolution, order", [
    ("+Y {h} +X {w}", lambda p: p[::-1]),                    # bottom row first
    ("-Y {h} -X {w}", lambda p: p[:, ::-1]),                 # right to left
    ("+X {w} -Y {h}", lambda p: p.transpose(1, 0, 2)),       # column by column, top down
    ("-X {w} +Y {h}", lambda p: p[::-1, ::-1].transpose(1, 0, 2)),
])
def test_every_orientation_reads_top_row_first(tmp_path, resolution, order):
    rgb = _image(5, 9, seed=1)
    path = write_flat_hdr(tmp_path / "o.hdr", rgb, resolution.format(h=5, w=9), order=order)
    assert np.array_equal(hdr.read_hdr(path), decoded(rgb).astype(np.float32))


def test_old_style_runs_repeat_the_previous_pixel(tmp_path):
    pixel = bytes([100, 50, 25, 129])
    body = pixel + bytes([1, 1, 1, 5]) + pixel + bytes([1, 1, 1, 1]) + bytes([1, 1, 1, 1])  # 1 + 5 + 1 + (1 + 256)
    (tmp_path / "old.hdr").write_bytes(b"#?RADIANCE\n\n-Y 1 +X 264\n" + body)
    got = hdr.read_hdr(tmp_path / "old.hdr")
    assert got.shape == (1, 264, 3) and np.allclose(got, np.array([100, 50, 25]) * 2.0 ** (129 - 136))


def _rle_file(width=16, run=None):
    """A one-scanline new-style RLE file written by hand: each plane a run of ``width`` bytes."""
    run = run or [bytes([128 + width, 64])] * 3 + [bytes([128 + width, 130])]
    return b"#?RGBE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X %d\n" % width + bytes([2, 2, 0, width]) + b"".join(run)


def test_new_style_runs_and_literals(tmp_path):
    literal = bytes([16]) + bytes(range(16))
    path = tmp_path / "rle.hdr"
    path.write_bytes(_rle_file(16, [literal, bytes([136, 7, 8]) + bytes(range(8)), bytes([144, 3]),
                                    bytes([144, 130])]))
    got = hdr.read_hdr(path)
    expect = np.stack([np.arange(16), [7] * 8 + list(range(8)), [3] * 16], -1) * 2.0 ** (130 - 136)
    assert np.array_equal(got[0], expect.astype(np.float32))


def test_vectorised_and_sequential_decoders_agree_even_with_markers_inside_literals():
    """Scanline starts are found by their 2 2 0 16 marker; the same bytes inside literal data must be skipped."""
    decoy = bytes([16, 2, 2, 0, 16] + list(range(12)))  # a literal plane that contains a marker
    planes = [decoy, bytes([144, 9]), bytes([136, 1, 8]) + bytes(range(8)), bytes([144, 131])]
    line = bytes([2, 2, 0, 16]) + b"".join(planes)
    data = b"#?RADIANCE\n\n-Y 3 +X 16\n" + line * 3
    head = hdr.read_header(data)
    fast = hdr._decode_rle_fast(data, head.data_offset, 3, 16)
    slow = hdr._decode_sequential(data, head.data_offset, 3, 16, "x.hdr")
    assert fast is not None and np.array_equal(fast, slow)
    assert list(fast[0, :5, 0]) == [2, 2, 0, 16, 0] and (fast[..., 3] == 131).all()
    assert hdr._decode_rle_fast(data[:-1], head.data_offset, 3, 16) is None  # truncated: the sequential path reports it


@pytest.mark.parametrize("data, problem", [
    (b"P6\n2 2\n", "not a Radiance HDR file"),
    (b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 2\n", "unsupported Radiance pixel format"),
    (b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n", "header is truncated"),
    (b"#?RADIANCE\n\nY 2 X 4\n" + bytes(32), "resolution line"),
    (b"#?RADIANCE\n\n-Y 2 +X 4\n" + bytes(20), "truncated at scanline 2 of 2"),
    (_rle_file(16)[:-3], "truncated at scanline 1 of 1"),
    (_rle_file(16, [bytes([128 + 17, 1])] * 4), "corrupt at scanline 1 of 1"),
    (_rle_file(16, [bytes([0])] * 4), "corrupt at scanline 1 of 1"),
])
def test_broken_files_are_one_line_errors_naming_the_file(tmp_path, data, problem):
    path = tmp_path / "broken.hdr"
    path.write_bytes(data)
    with pytest.raises(Parcel3DError) as err:
        hdr.read_hdr(path)
    assert str(err.value).startswith(f"{path}: ") and problem in str(err.value) and "\n" not in str(err.value)


def _write_exr(path, channels, compression=OpenEXR.ZIP_COMPRESSION):
    channels = {k: np.ascontiguousarray(v) for k, v in channels.items()}  # the binding ignores strides
    with OpenEXR.File({"compression": compression, "type": OpenEXR.scanlineimage}, channels) as f:
        f.write(str(path))
    return path


def test_polyhaven_and_laval_exr_layouts_read(tmp_path):
    rgb = _image(97, 194, seed=2)  # Laval's 7768x3884 aspect, small
    laval = _write_exr(tmp_path / "laval_pano_0001.exr", {c: np.ascontiguousarray(rgb[..., i]) for i, c in enumerate("RGB")},
                       OpenEXR.PIZ_COMPRESSION)  # float32 R, G, B channels
    assert np.array_equal(panorama.read_panorama(laval), rgb)
    half = rgb[:32, :64].astype(np.float16)  # Poly Haven ships half-float RGB EXRs
    ph = _write_exr(tmp_path / "studio_small_2k.exr", {"RGB": half})
    assert np.array_equal(panorama.read_panorama(ph), half.astype(np.float32))
    with pytest.raises(Parcel3DError, match="is not an equirectangular panorama"):
        panorama.read_panorama(_write_exr(tmp_path / "square.exr", {"RGB": rgb[:32, :32]}))
    nan = rgb[:32, :64].copy()
    nan[3, 4, 1] = np.nan
    with pytest.raises(Parcel3DError, match="1 pixel values are NaN"):
        panorama.read_panorama(_write_exr(tmp_path / "nan.exr", {"RGB": nan}))
    (tmp_path / "cut.exr").write_bytes(ph.read_bytes()[:300])
    with pytest.raises(Parcel3DError) as err:
        panorama.read_panorama(tmp_path / "cut.exr")
    assert str(err.value).startswith(str(tmp_path / "cut.exr"))


def test_list_panoramas_keeps_one_file_per_polyhaven_asset_and_every_laval_file(tmp_path):
    for name in ("garage_1k.hdr", "garage_4k.hdr", "garage_4k.exr", "studio_2k.hdr", "notes.txt", ".hidden_8k.hdr"):
        (tmp_path / "polyhaven" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "polyhaven" / name).write_bytes(b"")
    for name in ("a.exr", "sub/b.exr", "sub/c.EXR"):
        (tmp_path / "laval" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "laval" / name).write_bytes(b"")
    got = panorama.list_panoramas([tmp_path / "polyhaven", tmp_path / "laval"])
    rel = [Path(p).relative_to(tmp_path).as_posix() for p in got]
    assert rel == ["laval/a.exr", "laval/sub/b.exr", "laval/sub/c.EXR", "polyhaven/garage_4k.exr",
                   "polyhaven/studio_2k.hdr"]
    with pytest.raises(Parcel3DError, match="does not exist"):
        panorama.list_panoramas([tmp_path / "missing"])


def test_mean_luminance_weighs_rows_by_solid_angle():
    assert panorama.mean_luminance(np.full((8, 16, 3), 2.0, np.float32)) == pytest.approx(2.0)
    sky = np.zeros((100, 200, 3), np.float32)
    sky[:50] = 1.0  # the upper hemisphere: half the sphere
    assert panorama.mean_luminance(sky) == pytest.approx(0.5, abs=1e-6)
    pole = np.zeros((100, 200, 3), np.float32)
    pole[0] = 1.0  # the top row covers a sliver of the sphere, not 1% of it
    assert panorama.mean_luminance(pole) < 0.0005


def test_background_p95_sees_the_floor_not_the_sun():
    from parcel3d.core.envmaps.files import background_p95

    h, w = 64, 128
    sky = np.full((h, w, 3), 0.1, np.float32)
    sky[2:6, 10:20] = 5000.0  # a sun high up: dominates the mean, never behind a parcel
    assert background_p95(sky) == pytest.approx(0.1, rel=1e-5)
    assert panorama.mean_luminance(sky) > 10 * background_p95(sky)
    sunlit = np.full((h, w, 3), 0.1, np.float32)
    sunlit[h // 2:, : w // 4] = 2.0  # a quarter of the floor in sunlight: the brightest 5% of the band
    assert background_p95(sunlit) == pytest.approx(2.0, rel=1e-5)


def test_env_scale_normalises_the_mean_unless_the_background_would_clip():
    from parcel3d.core.scenes.sampling import BACKGROUND_WHITE, env_scale

    environment = {"luminance": 0.5, "strength": [0.6, 1.6]}
    assert env_scale(0.25, 0.1, environment) == pytest.approx(2.0)  # 0.1 * 2.0 * 1.6 = 0.32: far from clipping
    bright = env_scale(0.15, 0.4, environment)  # the doorstep map: dim mean, sunlit pavement
    assert bright == pytest.approx(BACKGROUND_WHITE / (0.4 * 1.6)) and bright < 0.5 / 0.15
    assert env_scale(0.2, None, environment) == pytest.approx(2.5)  # nothing known of the background
