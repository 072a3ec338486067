"""kernels/resample.cl (nearest; separable bilinear and bicubic) against the float64 reference."""

import numpy as np
import pytest

from pixmig_cl import stages

from .patterns import (SHAPES, alpha_epsilon, random_image, structured,
                       unpremultiply_reference, upload)
from .reference import resample as ref

METHODS = ["nearest", "bilinear", "bicubic"]


def run_resample(rt, colour, scale, method, out_dtype=np.float32):
    rows, cols, channels = colour.shape
    out = stages.resample(rt, upload(rt, colour), rows, cols, channels, scale, method, out_dtype)
    return stages.from_device(rt, out, (rows * scale, cols * scale, channels), out_dtype)


def check(got, want_float, out_dtype, what):
    if np.dtype(out_dtype) == np.float32:
        # <= 16 float32 products of weights <= 1.2 with values <= 1.3
        # (measured <= 1.2e-6): 1e-5 absolute.
        np.testing.assert_allclose(got, want_float, rtol=0, atol=1e-5, err_msg=what)
        return
    top = np.iinfo(out_dtype).max
    # Round to nearest, saturated: within 0.5 code of v * max, plus the float32
    # error of v (5e-6) times max; truncation or an off-by-one fails this.
    target = np.clip(want_float * top, 0, top)
    err = np.abs(got.astype(np.float64) - target)
    assert err.max(initial=0) <= 0.5 + 5e-6 * top, (what, err.max())
    # And mostly exact against the float64 rounding.
    assert np.mean(got == ref.store(want_float, out_dtype)) > 0.99, what


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("scale", [1, 3, 4, 7])
@pytest.mark.parametrize("shape", [(1, 1), (1, 5), (2, 7), (9, 6), (13, 17)])
def test_random_float(rt, rng, shape, scale, channels, method):
    colour = random_image(rng, *shape, channels)
    check(run_resample(rt, colour, scale, method), ref.resample_float(colour, scale, method),
          np.float32, f"{method} {shape} U={scale} c={channels}")


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("out_dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("channels", [1, 4])
def test_random_integer_output(rt, rng, method, out_dtype, channels):
    # Values a little outside 0-1 (bicubic overshoot, too) exercise saturation.
    colour = (rng.random((11, 8, channels), dtype=np.float32) * 1.3 - 0.15).astype(np.float32)
    got = run_resample(rt, colour, 4, method, out_dtype)
    assert got.dtype == out_dtype
    check(got, ref.resample_float(colour, 4, method), out_dtype, f"{method} {out_dtype}")


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("channels", [1, 3])
@pytest.mark.parametrize("shape", SHAPES)
def test_structured(rt, shape, channels, method):
    for name, colour in structured(*shape, channels).items():
        for scale in (2, 5):
            check(run_resample(rt, colour, scale, method),
                  ref.resample_float(colour, scale, method), np.float32, f"{name} U={scale}")


@pytest.mark.parametrize("method", METHODS)
def test_scale_one_is_identity(rt, rng, method):
    colour = random_image(rng, 6, 9, 3)
    # At integer sample positions every kernel weight is exactly 0 or 1.
    np.testing.assert_array_equal(run_resample(rt, colour, 1, method), colour)


def test_nearest_replicates_blocks(rt, rng):
    colour = random_image(rng, 5, 4, 2)
    got = run_resample(rt, colour, 3, "nearest")
    np.testing.assert_array_equal(got, np.repeat(np.repeat(colour, 3, axis=0), 3, axis=1))


@pytest.mark.parametrize("method", ["bilinear", "bicubic"])
def test_linear_ramp_is_reproduced(rt, method):
    # Both bilinear and Keys (a = -0.5) reproduce linear functions exactly
    # away from the edges (replication bends them within a pixel of the border).
    rows, cols, scale = 9, 11, 4
    r, c = np.mgrid[0:rows, 0:cols]
    colour = (0.05 * c + 0.03 * r + 0.1).astype(np.float32)[:, :, None]
    got = run_resample(rt, colour, scale, method)[..., 0]
    y, x = np.mgrid[0:rows * scale, 0:cols * scale]
    sx, sy = (x + 0.5) / scale - 0.5, (y + 0.5) / scale - 0.5
    want = 0.05 * sx + 0.03 * sy + 0.1
    margin = 2 * scale
    # float32 sums of a few terms: 2e-6.
    np.testing.assert_allclose(got[margin:-margin, margin:-margin],
                               want[margin:-margin, margin:-margin], rtol=0, atol=2e-6)


def test_keys_weights():
    # The reference's own kernel: partition of unity and interpolation property.
    t = np.linspace(0, 1, 17)
    total = sum(ref.keys(t - k) for k in (-1, 0, 1, 2))
    np.testing.assert_allclose(total, 1.0, atol=1e-12)
    np.testing.assert_allclose(ref.keys(np.array([0.0, 1.0, 2.0, 0.5])),
                               [1.0, 0.0, 0.0, 0.5625], atol=1e-12)


def test_store_rounds_half_to_even_and_saturates(rt):
    # 0.5 * 255 = 127.5 is exact in float32: rte gives 128; saturation at both ends.
    colour = np.array([[0.5, -0.2, 1.7, 0.25]], np.float32).reshape(1, 4, 1)
    got8 = run_resample(rt, colour, 1, "nearest", np.uint8)[0, :, 0]
    np.testing.assert_array_equal(got8, [128, 0, 255, 64])     # 63.75 -> 64
    got16 = run_resample(rt, colour, 1, "nearest", np.uint16)[0, :, 0]
    np.testing.assert_array_equal(got16, [32768, 0, 65535, 16384])   # 32767.5 -> 32768 (even)
    np.testing.assert_array_equal(ref.store(colour[0, :, 0].astype(np.float64), np.uint8), got8)
    np.testing.assert_array_equal(ref.store(colour[0, :, 0].astype(np.float64), np.uint16), got16)


@pytest.mark.parametrize("out_dtype, top, ties, want", [
    # float32 values whose float32 product with the top is exactly the tie
    (np.uint8, 255, [126.5, 2.5, 127.5, 3.5], [126, 2, 128, 4]),
    (np.uint16, 65535, [32766.5, 1000.5, 32767.5], [32766, 1000, 32768]),
])
def test_store_ties_go_to_the_even_code(rt, out_dtype, top, ties, want):
    """Half-way values with an even floor round down, with an odd floor up:
    round half up would give one more on the even ones."""
    values = np.array([np.float32(k / top) for k in ties], np.float32)
    for k, v in zip(ties, values):  # nudge to the float32 whose product is the exact tie
        for _ in range(8):
            if np.float32(v) * np.float32(top) == np.float32(k):
                break
            v = np.nextafter(v, np.float32(2) if np.float32(v) * np.float32(top) < k
                             else np.float32(-1), dtype=np.float32)
        assert np.float32(v) * np.float32(top) == np.float32(k)
        values[ties.index(k)] = v
    got = run_resample(rt, values.reshape(1, -1, 1), 1, "nearest", out_dtype)[0, :, 0]
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("out_dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("count", [1, 7, 1001])
def test_store_image_kernel_reference(rt, rng, out_dtype, count):
    """kernels/store.cl through stages.read_result against the float64 store.

    Tolerance: exact, except where v * max lies within max * 2^-23 of a
    half-integer in float64 (the kernel's float32 product, off by at most half
    an ulp, may round to the other side: one code); NaN stores as 0 (float
    outputs keep it)."""
    from .reference.interpolate import store as ref_store

    top = {np.uint8: 255.0, np.uint16: 65535.0}.get(out_dtype)
    inputs = {
        "random": (rng.random(count) * 1.4 - 0.2).astype(np.float32),
        # every code's centre and half-way point, cycled to `count` values
        "codes": (np.resize(np.arange(0, 2 * (top or 255) + 1) / 2.0, count)
                  / (top or 255)).astype(np.float32),
        "edges": np.resize(np.array([0, 1, -0.0, -1e-9, 1 + 1e-7, 2, -3, np.nan, np.inf,
                                     -np.inf], np.float32), count),
    }
    for name, values in inputs.items():
        buffer = upload(rt, values)
        got = stages.read_result(rt, buffer, values.shape, out_dtype)
        assert got.dtype == out_dtype
        finite = np.isfinite(values)
        if top is None:
            np.testing.assert_array_equal(got, values, err_msg=name)
            continue
        safe = np.where(finite, values, 0).astype(np.float64)
        want = ref_store(safe, out_dtype).astype(np.int64)
        want[np.isposinf(values)] = top
        want[np.isneginf(values) | np.isnan(values)] = 0
        product = safe * top
        ambiguous = finite & (np.abs(product - np.floor(product) - 0.5) < top * 2.0**-23)
        ambiguous &= (product > 0) & (product < top)
        diff = np.abs(got.astype(np.int64) - want)
        assert diff[~ambiguous].max(initial=0) == 0, name
        assert diff.max(initial=0) <= 1, name
        # The ambiguous ones exactly: the float32 product (one correctly rounded
        # multiply), rounded half to even, with store.h's one kept quirk.
        np.testing.assert_array_equal(got, float32_store_model(values, out_dtype),
                                      err_msg=name)


def float32_store_model(values, out_dtype):
    """store.h's rounding in NumPy float32: saturate v * top, round half to even;
    0.5 + 2^-24 (store.h's STORE_QUIRK) stores 0; NaN stores 0."""
    top = np.float32(np.iinfo(out_dtype).max)
    with np.errstate(invalid="ignore", over="ignore"):
        product = np.asarray(values, np.float32) * top
    product = np.where(np.isnan(product), np.float32(0), product)
    product = np.clip(product, np.float32(0), top)
    codes = np.rint(product).astype(np.int64)
    codes[product == np.float32(0.5 + 2.0**-24)] = 0
    return codes.astype(out_dtype)


@pytest.mark.parametrize("out_dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("channels", [2, 4])
def test_store_with_alpha_kernel_reference(rt, rng, out_dtype, channels):
    """kernels/store.cl's store_with_alpha (stages.read_result with alpha): every
    channel as store_image stores it, except colour 0 where the alpha stores as
    0: at most `alpha_epsilon` for integer outputs, including alphas that round
    to 0 only there (review finding: the warp kept colour under them), and at
    most 0 for floats, whose tiny alphas keep their colour.  Exact for floats;
    integers as store_image's test (the float32 rounding model)."""
    from .reference.interpolate import store as ref_store

    images = {"random": rng.random((9, 11, channels), dtype=np.float32)}
    images["random"][0, :6, -1] = (0.0, 0.1 / 65535, 0.3 / 65535, 0.4 / 255, 0.6 / 255, -0.1)
    images.update(structured(9, 11, channels))
    hidden_seen = 0
    for name, floats in images.items():
        floats = np.ascontiguousarray(floats, np.float32)
        got = stages.read_result(rt, upload(rt, floats), floats.shape, out_dtype, alpha=True)
        # Where the alpha stores as 0: a float output stores alpha as it is.
        hidden = floats[..., -1] <= (0 if out_dtype == np.float32 else alpha_epsilon(out_dtype))
        hidden_seen += int(hidden.sum())
        want = floats.astype(np.float64)
        want[..., :-1][hidden] = 0
        if out_dtype == np.float32:
            np.testing.assert_array_equal(got, want.astype(np.float32), err_msg=name)
        else:
            np.testing.assert_array_equal(got, float32_store_model(want.astype(np.float32),
                                                                   out_dtype), err_msg=name)
            assert np.abs(got.astype(np.int64) - ref_store(np.clip(want, 0, 1), out_dtype)
                          .astype(np.int64)).max() <= 1, name
        assert not got[..., :-1][got[..., -1] == 0].any(), name
    assert hidden_seen >= 3


@pytest.mark.parametrize("out_dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("channels", [2, 4])
def test_store_unpremultiplied_kernel_reference(rt, rng, out_dtype, channels):
    """kernels/store.cl's store_unpremultiplied against a float64 division and clamp
    (tests/patterns.unpremultiply_reference).

    Tolerance: float outputs within 2 ulp of the float64 quotient (one float32
    division); integer outputs exact except within max * 2^-21 of a half-code
    (one code); colour 0 wherever the stored alpha is 0 (`alpha_epsilon`)."""
    from .reference.interpolate import store as ref_store

    premultiplied = {"random": rng.random((7, 9, channels), dtype=np.float32)}
    premultiplied["random"][..., :-1] *= premultiplied["random"][..., -1:]
    premultiplied["random"][0, :5, -1] = (0.0, 0.1 / 65535, 0.3 / 65535, 0.4 / 255,
                                          0.6 / 255)  # about transparent, each side
    # Ringing: colour above its small alpha, and below 0.
    premultiplied["random"][1, :3, 0] = (0.05, -0.02, 0.9)
    premultiplied["random"][1, :3, -1] = (0.01, 0.01, 0.3)
    premultiplied.update(structured(7, 9, channels))
    bounds_sets = [np.array([[0.0] * channels, [1.0] * channels]),
                   np.array([[-0.5] * channels, [1.25] * channels])]
    for name, floats in premultiplied.items():
        floats = np.ascontiguousarray(floats, np.float32)
        for bounds in bounds_sets:
            out = stages.empty(rt, floats.size * np.dtype(out_dtype).itemsize)
            stages.store_unpremultiplied(rt, upload(rt, floats), out, floats.shape, out_dtype,
                                         upload(rt, bounds.astype(np.float32)))
            got = stages.from_device(rt, out, floats.shape, out_dtype)
            want = unpremultiply_reference(floats, bounds, out_dtype)
            if out_dtype == np.float32:
                np.testing.assert_allclose(got, want, rtol=2.4e-7, atol=0, err_msg=name)
                continue
            top = np.iinfo(out_dtype).max
            product = want * top
            near_half = np.abs(product - np.floor(product) - 0.5) < top * 2.0**-21
            diff = np.abs(got.astype(np.int64) - ref_store(want, out_dtype).astype(np.int64))
            assert diff[~near_half].max(initial=0) == 0 and diff.max(initial=0) <= 1, name
            invisible = floats[..., -1] <= alpha_epsilon(out_dtype)
            assert np.all(got[..., :-1][invisible] == 0), name


def test_store_unpremultiplied_clamps_alpha_to_its_lower_bound(rt):
    """Alpha is clamped to its own bounds as well: an alpha rung below 0 (-0.25, -0.75)
    is kept at -0.25 and raised to the lower bound -0.5 on a float output, and is
    transparent (colour 0) since it is below alpha_epsilon; 0.5 stays 0.5."""
    floats = np.array([[[0.1, -0.25], [0.2, -0.75], [0.25, 0.5]]], np.float32)
    bounds = np.array([[-0.5, -0.5], [1.25, 1.25]])
    out = stages.empty(rt, floats.nbytes)
    stages.store_unpremultiplied(rt, upload(rt, floats), out, floats.shape, np.float32,
                                 upload(rt, bounds.astype(np.float32)))
    got = stages.from_device(rt, out, floats.shape, np.float32)
    np.testing.assert_array_equal(got, unpremultiply_reference(floats, bounds, np.float32))
    np.testing.assert_array_equal(got[0, :, 1], [-0.25, -0.5, 0.5])
    np.testing.assert_array_equal(got[0, :, 0], [0.0, 0.0, 0.5])
