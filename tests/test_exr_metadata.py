"""Renderer timings in an EXR header must not make the same pixels two different files."""

import hashlib

import numpy as np
import OpenEXR

from parcel3d.core.io.exr import strip_volatile_metadata


def _write(path, render_time: str, pixels):
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "cycles.ViewLayer.render_time": render_time, "cycles.ViewLayer.samples": "4",
              "owner": "parcel3d"}
    with OpenEXR.File(header, {"RGBA": pixels}) as f:
        f.write(str(path))


def test_the_same_pixels_rendered_twice_give_the_same_bytes(tmp_path):
    pixels = np.random.default_rng(3).random((16, 32, 4), dtype=np.float32)
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    _write(a, "01:14.76", pixels)
    _write(b, "00:52.57", pixels)
    assert a.read_bytes() != b.read_bytes()  # as Cycles leaves them
    for p in (a, b):
        strip_volatile_metadata(p)
    assert hashlib.sha256(a.read_bytes()).digest() == hashlib.sha256(b.read_bytes()).digest()
    with OpenEXR.File(str(a)) as f:
        header = f.header()
        assert not any(k.startswith("cycles.") for k in header)
        assert header["owner"] == "parcel3d"  # what is not volatile stays
        assert header["compression"] == OpenEXR.ZIP_COMPRESSION
        assert np.array_equal(np.array(f.channels()["RGBA"].pixels), pixels)
