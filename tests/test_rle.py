"""COCO RLE in numpy: the same strings as pycocotools, byte for byte, and a lossless round trip."""

import numpy as np
import pytest

from parcel3d.core.release import rle


def _masks():
    rng = np.random.default_rng(7)
    out = [np.zeros((5, 7), bool), np.ones((5, 7), bool), np.eye(6, dtype=bool), np.zeros((1, 1), bool),
           np.ones((1, 1), bool)]
    for _ in range(200):
        h, w = (int(v) for v in rng.integers(1, 80, 2))
        if rng.random() < 0.5:
            m = rng.random((h, w)) < rng.random()  # noisy: long count lists, negative deltas
        else:
            m = np.zeros((h, w), bool)
            y, x = rng.integers(0, h), rng.integers(0, w)
            m[y:y + rng.integers(1, 40), x:x + rng.integers(1, 40)] = True
        out.append(m)
    big = np.zeros((720, 1080), bool)
    big[100:600, 200:900] = True
    big[300:320, :] = False
    out.append(big)
    return out


def test_round_trip_is_lossless_and_bad_counts_are_refused():
    for m in _masks():
        encoded = rle.encode(m)
        assert encoded["size"] == list(m.shape) and encoded["counts"].isascii()
        assert np.array_equal(rle.decode(encoded), m)
    with pytest.raises(ValueError, match="cover"):
        rle.decode({"size": [4, 4], "counts": rle.encode(np.ones((3, 3), bool))["counts"]})


def test_strings_equal_pycocotools():
    mask_utils = pytest.importorskip("pycocotools.mask")
    for m in _masks():
        ref = mask_utils.encode(np.asfortranarray(m.astype(np.uint8)))
        assert rle.encode(m) == {"size": [int(s) for s in ref["size"]], "counts": ref["counts"].decode("ascii")}
