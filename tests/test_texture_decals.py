import math

import numpy as np
import pytest

from parcel3d.core.look.decals import _inside_convex, decal_counts, place
from parcel3d.core.look.surface_texture import rasterize_uv
from parcel3d.core.look.texture_fill import extrapolate


def test_decals_stay_inside_the_face_for_1000_draws():
    face = np.array([[0.1, 0.2], [0.6, 0.25], [0.55, 0.7], [0.12, 0.65]])  # a skewed quad in UV space
    rng = np.random.default_rng(0)
    placed = 0
    for _ in range(1000):
        p = place(rng, face, aspect=1.5)
        assert p is not None
        corners = p.corners()
        # independent check: every corner and edge midpoint on the inner side of every face edge
        pts = np.concatenate([corners, (corners + np.roll(corners, -1, 0)) / 2])
        for a, b in zip(face, np.roll(face, -1, 0)):
            assert ((b[0] - a[0]) * (pts[:, 1] - a[1]) - (b[1] - a[1]) * (pts[:, 0] - a[0]) >= -1e-12).all()
        placed += 1
    assert placed == 1000
    assert not _inside_convex(np.array([[0.0, 0.0]]), face)


def test_decal_probabilities_match_the_paper_within_binomial_tolerance():
    rng = np.random.default_rng(1)
    n = 20_000
    draws = [decal_counts(rng) for _ in range(n)]
    ship = sum(d["shipping"] for d in draws) / n
    any_fragile_p = 0.4 * (2 / 3)  # p 0.4, then 0, 1 or 2 labels uniformly: P(count > 0) = 0.4 * 2/3
    fragile = sum(d["fragile"] > 0 for d in draws) / n
    assert abs(ship - 0.6) < 5 * math.sqrt(0.6 * 0.4 / n)
    assert abs(fragile - any_fragile_p) < 5 * math.sqrt(any_fragile_p * (1 - any_fragile_p) / n)
    logos = np.bincount([d["logo"] for d in draws], minlength=4) / n
    assert np.allclose(logos, 0.25, atol=5 * math.sqrt(0.25 * 0.75 / n))


def test_extrapolation_fills_everything_and_is_continuous_at_island_borders():
    size = 64
    uvs = np.array([[0.2, 0.2], [0.7, 0.25], [0.45, 0.8], [0.8, 0.8], [0.95, 0.5]])
    faces = np.array([[0, 1, 2], [1, 4, 3]])
    known = rasterize_uv(uvs, faces, (size, size))[0] >= 0
    assert 0.1 < known.mean() < 0.6
    yy, xx = np.mgrid[0:size, 0:size]
    image = np.stack([xx * 4, yy * 4, (xx + yy) * 2], axis=-1).astype(np.uint8)  # a smooth gradient
    image[~known] = 0  # black outside the islands, as a fresh bake leaves it
    filled = extrapolate(image, known)
    assert filled.shape == image.shape and filled.dtype == np.uint8
    assert (filled[known] == image[known]).all()  # inside the islands nothing changes
    assert (filled.sum(-1) > 0).all()  # no black texel left
    # across the island border, neighbouring texels differ by no more than the gradient does inside
    border = known & ~np.roll(known, 1, axis=1)
    ys, xs = np.nonzero(border)
    ok = xs > 0
    step = np.abs(filled[ys[ok], xs[ok]].astype(int) - filled[ys[ok], xs[ok] - 1].astype(int)).max()
    assert step <= 12


def test_extrapolation_needs_something_known():
    with pytest.raises(ValueError, match="no known texel"):
        extrapolate(np.zeros((4, 4, 3)), np.zeros((4, 4), bool))


def _averaged_by_convolution(image, known, rings):
    """Ring-by-ring neighbour averaging over the whole image with scipy's convolution: the oracle
    of :func:`extrapolate`, which visits only each ring."""
    from scipy import ndimage

    out, filled, kernel = image.astype(np.float64).copy(), known.copy(), np.ones((3, 3))
    for _ in range(rings):
        weights = ndimage.convolve(filled.astype(np.float64), kernel, mode="nearest")
        frontier = ~filled & (weights > 0)
        sums = np.stack([ndimage.convolve(out[..., c] * filled, kernel, mode="nearest")
                         for c in range(out.shape[-1])], axis=-1)
        out[frontier] = sums[frontier] / weights[frontier, None]
        filled |= frontier
    return out


def test_extrapolation_equals_whole_image_convolution_to_the_bit():
    from scipy import ndimage

    rng = np.random.default_rng(4)
    image = rng.random((96, 80, 3))
    known = ndimage.binary_opening(rng.random((96, 80)) > 0.5, iterations=2)
    known[0, :7] = known[:, -1] = True  # islands touching the border: clamped neighbours count twice
    for rings in (1, 3, 8):
        assert np.array_equal(extrapolate(image, known, max_rings=rings), _averaged_by_convolution(image, known, rings))
