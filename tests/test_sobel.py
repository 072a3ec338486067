"""kernels/sobel.cl (sobel_gradient) against the float64 reference."""

import numpy as np
import pytest

from pixmig_cl import stages

from .patterns import SHAPES, random_image, structured, upload
from .reference import sobel as ref


def run_sobel(rt, colour):
    rows, cols, channels = colour.shape
    buf = stages.sobel_gradient(rt, upload(rt, colour), rows, cols, channels)
    return stages.from_device(rt, buf, (rows, cols, 2), np.float32).astype(np.float64)


def well_conditioned(colour, min_ratio=1e-2):
    """Pixels where the multichannel answer is numerically well defined.

    Excluded: the eigenvector's sign is ambiguous (|dot(u, sum g)| < 1% of
    |sum g|) or lambda_max ~ lambda_min (gap < 1% of lambda_max), where a
    float32 kernel may legitimately pick the other sign or another direction.
    """
    sign_ratio, gap_ratio = ref.sign_margin(colour)
    return (sign_ratio > min_ratio) & (gap_ratio > min_ratio)


# 1 channel: a few float32 adds of values <= 1 (sums <= 4): float32 rounding < 1e-6.
TOL_GREY = 2e-6


@pytest.mark.parametrize("shape", SHAPES + [(24, 19), (1, 1), (1, 6), (5, 1)])
def test_single_channel_random(rt, rng, shape):
    colour = random_image(rng, *shape, 1)
    np.testing.assert_allclose(run_sobel(rt, colour), ref.sobel_gradient(colour),
                               rtol=0, atol=TOL_GREY)


@pytest.mark.parametrize("shape", SHAPES)
def test_single_channel_structured(rt, shape):
    for name, colour in structured(*shape, 1).items():
        np.testing.assert_allclose(run_sobel(rt, colour), ref.sobel_gradient(colour),
                                   rtol=0, atol=TOL_GREY, err_msg=name)


def _compare_multichannel(got, want, mask, what):
    # Eigen-decomposition in float32: error ~ eps * lambda / (lambda1 - lambda2),
    # i.e. <= ~1e-5 relative with the 1% gap kept; 1e-4 * |g| + 1e-5 leaves margin.
    scale = np.linalg.norm(want, axis=2, keepdims=True)
    err = np.abs(got - want)
    bad = mask[..., None] & (err > 1e-4 * scale + 1e-5)
    assert not bad.any(), (
        f"{what}: {bad.any(axis=2).sum()} pixels differ; first at "
        f"{np.argwhere(bad)[0][:2]}: got {got[tuple(np.argwhere(bad)[0][:2])]}, "
        f"want {want[tuple(np.argwhere(bad)[0][:2])]}")


@pytest.mark.parametrize("channels", [3, 4])
@pytest.mark.parametrize("shape", SHAPES + [(20, 23), (1, 6), (5, 1)])
def test_multichannel_random(rt, rng, shape, channels):
    colour = random_image(rng, *shape, channels)
    mask = well_conditioned(colour)
    assert mask.mean() > 0.8, "too few well-conditioned pixels for a meaningful test"
    _compare_multichannel(run_sobel(rt, colour), ref.sobel_gradient(colour), mask,
                          f"{shape}x{channels}")


@pytest.mark.parametrize("channels", [3, 4])
@pytest.mark.parametrize("shape", SHAPES)
def test_multichannel_structured(rt, shape, channels):
    for name, colour in structured(*shape, channels).items():
        got, want = run_sobel(rt, colour), ref.sobel_gradient(colour)
        # Structured images are exact in float32 wherever the tensor is rank 1
        # or empty; only ill-conditioned pixels (see well_conditioned) are skipped.
        _compare_multichannel(got, want, well_conditioned(colour), f"{name} {shape}x{channels}")
        # Magnitude sqrt(lambda_max) is well defined everywhere (sign-free).
        np.testing.assert_allclose(np.linalg.norm(got, axis=2), np.linalg.norm(want, axis=2),
                                   rtol=1e-5, atol=1e-5, err_msg=name)


@pytest.mark.parametrize("shape", [(5, 5), (6, 11), (12, 7)])
def test_linear_ramp_is_exactly_8a_8b(rt, shape):
    rows, cols = shape
    a, b = 0.03125, -0.015625            # dyadic: every sum is exact in float32
    r, c = np.mgrid[0:rows, 0:cols]
    colour = (a * c + b * r + 0.5).astype(np.float32)[:, :, None]
    got = run_sobel(rt, colour)
    interior = got[1:-1, 1:-1]
    assert np.array_equal(interior[..., 0], np.full(interior.shape[:2], 8 * a))
    assert np.array_equal(interior[..., 1], np.full(interior.shape[:2], 8 * b))
    # Edge replication halves the response across the border: 4a on the
    # first/last column (one-sided difference), 8b still along it.
    np.testing.assert_array_equal(got[1:-1, 0, 0], 4 * a)
    np.testing.assert_array_equal(got[1:-1, -1, 0], 4 * a)
    # ... and 4b on the first/last row, 8a still along it.
    np.testing.assert_array_equal(got[0, 1:-1, 1], 4 * b)
    np.testing.assert_array_equal(got[-1, 1:-1, 1], 4 * b)
    np.testing.assert_array_equal(got[0, 1:-1, 0], 8 * a)


def test_isotropic_tensor_falls_back_to_the_summed_response(rt):
    """Two channels ramp along columns (slopes 3, 4), one along rows (slope 5):
    sxx = syy and sxy = 0, so every direction is an eigenvector and the kernel
    takes the channels' summed response, (3 + 4, 5), at magnitude 8 * 5."""
    rows, cols = 6, 7
    unit = 1 / 64                        # dyadic: every sum is exact in float32
    r, c = np.mgrid[0:rows, 0:cols]
    colour = np.dstack([3 * unit * c, 4 * unit * c, 5 * unit * r]).astype(np.float32)
    got = run_sobel(rt, colour)[1:-1, 1:-1]
    want = 8 * 5 * unit * np.array([7.0, 5.0]) / np.hypot(7.0, 5.0)
    np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), rtol=1e-6)
    np.testing.assert_allclose(got, ref.sobel_gradient(colour)[1:-1, 1:-1], rtol=1e-6)


def test_colour_ramp_magnitude_and_sign(rt):
    # Channel c is k_c * (a col + b row): the tensor is rank one with
    # lambda = sum k_c^2 |8(a, b)|^2, direction along (a, b) (all k_c > 0).
    rows, cols = 7, 9
    a, b = 0.03125, 0.0625
    k = np.array([1.0, 0.5, 0.25])
    r, c = np.mgrid[0:rows, 0:cols]
    colour = ((a * c + b * r)[:, :, None] * k).astype(np.float32)
    got = run_sobel(rt, colour)[1:-1, 1:-1]
    want = np.sqrt((k ** 2).sum()) * 8 * np.array([a, b])
    # float32 tensor and sqrt: ~1e-7 relative.
    np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), rtol=1e-5)


def test_isoluminant_edge_is_found(rt):
    # Red rises where green falls: the summed response is 0, yet the Di Zenzo
    # magnitude is sqrt(4^2 + 4^2) on the two columns beside the edge.
    rows, cols = 6, 8
    step = (np.arange(cols) >= 4).astype(np.float32)
    colour = np.zeros((rows, cols, 3), np.float32)
    colour[..., 0] = step
    colour[..., 1] = 1 - step
    got = run_sobel(rt, colour)
    mag = np.linalg.norm(got, axis=2)
    np.testing.assert_allclose(mag[:, 3:5], np.sqrt(32.0), rtol=1e-6)
    np.testing.assert_allclose(np.abs(got[:, 3:5, 0]), np.sqrt(32.0), rtol=1e-6)
    np.testing.assert_array_equal(mag[:, [0, 1, 2, 5, 6, 7]], 0.0)
