"""kernels/roundup.cl and pixmig_cl.filtering against the float64 reference.

Tolerance: a pixel matches when every channel is within 1e-5 of the float64
reference (float32 sums of <= 49 values in 0-1; measured ~2e-7), and every
pixel must match.  The kernel ranks float32 weights, so a near-tie in W could
pick another sample than float64 does; the fixed-seed inputs here hold none
(structured inputs' exact ties are computed identically in both), so no
mismatch is excused.  A failure on another device is worth reading for a
near-tie before blaming the kernel.
"""

import re
import warnings

import numpy as np
import pytest

from pixmig_cl import filtering, stages

from .patterns import (build_with_option, premultiplied_reference, random_image, structured,
                       upload)
from .reference import roundup as ref

ATOL = 1e-5


def mismatch(got, want):
    got = np.asarray(got, np.float64)
    if got.ndim == 2:
        got = got[:, :, None]
    return np.mean(np.abs(got - want).max(axis=2) > ATOL)


def run_pass(rt, samples, centres, scale, mask, region, alpha, gamma=0.0):
    s_rows, s_cols, channels = samples.shape
    s_buf = upload(rt, samples)
    c_buf = s_buf if centres is samples else upload(rt, centres)
    out = filtering.roundup_pass(rt, s_buf, s_rows, s_cols, channels, c_buf, scale, mask,
                                 region, alpha, gamma)
    return stages.from_device(rt, out, centres.shape, np.float32)


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("scale,mask,region", [(1, 5, 3), (2, 7, 5), (3, 9, 7), (2, 5, 7),
                                               (3, 9, 3)])
@pytest.mark.parametrize("cross", [True, False])
def test_single_pass_random(rng, channels, scale, mask, region, cross):
    image = random_image(rng, 9, 11, channels)
    got = filtering.roundup(image, scale, mask=mask, region=region, passes=1, cross=cross)
    want = premultiplied_reference(ref.roundup, image, scale, mask=mask, region=region,
                                   passes=1, cross=cross)
    assert got.shape == want.shape and got.dtype == np.float32
    assert mismatch(got, want) == 0


@pytest.mark.parametrize("channels", [1, 3])
def test_structured_pass(rt, channels):
    for name, image in structured(9, 11, channels).items():
        for alpha in (0.0, 0.15):
            got = run_pass(rt, image, image, 1, 7, 5, alpha)
            want = ref.roundup_pass(image, image, 1, 7, 5, alpha)
            assert mismatch(got, want) == 0, (name, alpha)


@pytest.mark.parametrize("region", [17, 25, 31])
def test_wide_regions_two_vectors_a_row(rt, rng, region):
    """Regions over 16 columns take two vectors per row in the kernel (ROW_BITS)."""
    image = random_image(rng, 12, 13, 3)
    image[:, 6:] += 0.5  # an edge inside the region as well
    image = np.clip(image, 0, 1).astype(np.float32)
    got = run_pass(rt, image, image, 1, 40, region, 0.15)
    want = ref.roundup_pass(image, image, 1, 40, region, 0.15)
    assert mismatch(got, want) == 0


def test_pipeline_options(rng):
    image = random_image(rng, 8, 7, 3)
    for kwargs in (dict(), dict(cross=False), dict(prefilter=True, passes=3),
                   dict(edge_penalty=0.05, alpha=0.2)):
        settings = dict(mask=7, region=5, **kwargs)
        got = filtering.roundup(image, 2, **settings)
        want = ref.roundup(image, 2, **settings)
        assert mismatch(got, want) == 0, kwargs


@pytest.mark.parametrize("cross", [True, False])
def test_prefilter_is_plain_roundup(rng, cross):
    """The pre-filter is Eq. 3.2 on the original (thesis §3.2.3): edge_penalty (Eq. 3.6,
    meant for the upsampled image's interpolated band) only reaches the later passes.
    It once reached the pre-filter too, which the last assertion tells apart."""
    image = random_image(rng, 8, 7, 3)
    settings = dict(mask=7, region=5, alpha=0.2, edge_penalty=0.3, cross=cross)
    got = filtering.roundup(image, 2, prefilter=True, **settings)
    plain = ref.roundup_pass(image, image, 1, filtering.PREFILTER_MASK,
                             filtering.PREFILTER_REGION, 0.2)      # no gamma
    want = ref.roundup(plain, 2, **settings)
    assert mismatch(got, want) == 0
    # The same on the device alone: the pre-filter is a plain scale-1 pass.
    prefiltered = filtering.roundup(image, 1, mask=filtering.PREFILTER_MASK,
                                    region=filtering.PREFILTER_REGION, alpha=0.2, passes=1,
                                    cross=False)
    np.testing.assert_array_equal(got, filtering.roundup(prefiltered, 2, **settings))
    penalised = ref.roundup_pass(image, image, 1, filtering.PREFILTER_MASK,
                                 filtering.PREFILTER_REGION, 0.2, 0.3)
    assert mismatch(got, ref.roundup(penalised, 2, **settings)) > 0.5


def test_a_misspelt_cross_is_named_before_the_single_pass_edge_penalty(rng):
    """upsample(..., passes=1, edge_penalty=..., crosss=False): the misspelt name is the
    error, not the advice to give the cross=False that was meant."""
    import pixmig_cl

    image = random_image(rng, 8, 7, 1)
    with pytest.raises(filtering.ParameterError, match="crosss") as caught:
        pixmig_cl.upsample(image, 2, method="roundup", passes=1, edge_penalty=0.3,
                           crosss=False)
    assert "use passes=2" not in str(caught.value)


def test_cross_pass_gets_no_edge_penalty(rng):
    """Eq. 3.6 penalises the blurry band that upsampling interpolates (thesis §3.3); the
    cross pass samples the original, which has none, as the pre-filter does.  There the
    term only removed the original's thin features: every pixel of a 2-pixel line has a
    high gradient, and the line vanished.  With cross=True it acts from the second pass."""
    image = random_image(rng, 8, 7, 3)
    settings = dict(mask=7, region=5, alpha=0.2, cross=True)
    # One pass, the cross pass: the term would change nothing, so it is refused.
    with pytest.raises(filtering.ParameterError, match="use passes=2 or more, or cross=False"):
        filtering.roundup(image, 2, passes=1, edge_penalty=0.3, **settings)
    filtering.roundup(image, 2, passes=1, edge_penalty=0.3, cross=False, mask=7, region=5)
    # Two passes: only the second, on the upsampled plane, is penalised.
    got = filtering.roundup(image, 2, passes=2, edge_penalty=0.3, **settings)
    cross = ref.roundup_pass(image, ref.resample_ref.resample_float(image, 2, "bicubic"), 2,
                             7, 5, 0.2)
    assert mismatch(got, ref.roundup_pass(cross, cross, 1, 7, 5, 0.2, 0.3)) == 0
    # A 2-pixel line of the original survives the edge penalty.
    line = np.full((32, 32, 1), 0.2, np.float32)
    line[:, 15:17] = 0.8
    out = filtering.roundup(line, 4, mask=25, edge_penalty=0.05)
    np.testing.assert_allclose(out[32:96, 60:68, 0], 0.8, atol=1e-6)  # (the ends: clipped)


def test_default_region_and_uint8(rng):
    assert [filtering.default_region(n) for n in (1, 5, 6, 9, 25, 100, 256)] == \
        [3, 7, 7, 9, 15, 31, 31]
    image = (rng.random((7, 6, 3)) * 255).astype(np.uint8)
    got = filtering.roundup(image, 2, mask=9, passes=1)          # region 9
    want = ref.roundup(image.astype(np.float64) / 255, 2, mask=9, region=9, passes=1)
    assert got.dtype == np.uint8 and got.shape == (14, 12, 3)
    # uint8 rounds half to even: within one code, mostly exact.
    err = np.abs(got - want * 255)
    assert np.mean(err.max(axis=2) > 0.5 + 1e-3) <= 0.01
    assert err.max() <= 1.0                      # and never more than one code


def test_dtype_and_shape_kept(rng):
    grey = (rng.random((5, 6)) * 65535).astype(np.uint16)
    out = filtering.roundup(grey, 3, mask=5, region=3)
    assert out.dtype == np.uint16 and out.shape == (15, 18)
    rgba = rng.random((4, 5, 4)).astype(np.float64)
    out = filtering.roundup(rgba, 2, mask=5, region=3)
    assert out.dtype == np.float64 and out.shape == (8, 10, 4)


def test_constant_stays_constant():
    for value, dtype in ((0.375, np.float32), (200, np.uint8)):
        image = np.full((6, 7, 3), value, dtype)
        out = filtering.roundup(image, 3, mask=9, region=5, prefilter=True, edge_penalty=0.1)
        np.testing.assert_array_equal(out, np.full((18, 21, 3), value, dtype))


def test_alpha_zero_is_disk_mean(rt, rng):
    # n = 13 nearest samples of an interior pixel: distance 0, 1 (x4), sqrt 2 (x4),
    # 2 (x4); the 14th is at sqrt 5, so there are no ties at the cut.
    image = random_image(rng, 12, 13, 2)
    got = run_pass(rt, image, image, 1, 13, 9, 0.0)
    offsets = [(dr, dc) for dr in range(-2, 3) for dc in range(-2, 3) if dr * dr + dc * dc <= 4]
    assert len(offsets) == 13
    disk = sum(np.roll(image.astype(np.float64), (-dr, -dc), axis=(0, 1))
               for dr, dc in offsets) / 13
    np.testing.assert_allclose(got[2:-2, 2:-2], disk[2:-2, 2:-2], rtol=0, atol=ATOL)


def test_ties_break_in_row_major_order(rt):
    # alpha 0, mask 3, region 3: the centre, then the first two of the four
    # neighbours at distance 1 in row-major order: the one above, the one left.
    image = (np.arange(30, dtype=np.float32).reshape(5, 6, 1) % 7) / 8
    got = run_pass(rt, image, image, 1, 3, 3, 0.0)[1:-1, 1:-1, 0]
    want = (image[1:-1, 1:-1, 0] + image[:-2, 1:-1, 0] + image[1:-1, :-2, 0]) / 3
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)


def test_step_plateaus_untouched():
    # Step 0.25 | 0.75 at input column 6; U = 3 so the edge is at output column 18.
    # Bicubic is exact >= 2 input pixels (6 output) from the edge, so pass 1 keeps
    # those pixels and pass 2 (region 7, radius 3) keeps pixels >= 9 from the edge:
    # the other side is 0.5 * 255 * 0.15 * sqrt 3 = 33 "pixels" away in W.
    image = np.full((8, 12, 3), 0.25, np.float32)
    image[:, 6:] = 0.75
    out = filtering.roundup(image, 3, mask=9, region=7, alpha=0.15, passes=2)
    np.testing.assert_array_equal(out[:, :9], 0.25)
    np.testing.assert_array_equal(out[:, 27:], 0.75)
    # And the edge is no blurrier than bicubic's: every output is one plateau or the other
    # except within the 2-pixel band around the edge.
    assert np.all((out[:, :16] == 0.25) | (out[:, :16] == 0.75))


@pytest.mark.parametrize("kwargs,match", [
    (dict(mask=0), "mask must be"), (dict(mask=257), "mask must be"),
    (dict(mask=2.5), "mask must be"), (dict(region=4), "odd"), (dict(region=33), "odd"),
    (dict(mask=10, region=3), "mask larger than region"), (dict(alpha=-0.1), "alpha"),
    (dict(alpha=float("nan")), "alpha"), (dict(passes=0), "passes"),
    (dict(edge_penalty=-1.0), "edge_penalty"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        filtering.roundup(np.zeros((4, 4, 3), np.float32), 2, **kwargs)


def test_bad_scale():
    with pytest.raises(ValueError, match="scale"):
        filtering.roundup(np.zeros((4, 4), np.float32), 0)


def test_deterministic(rng):
    image = random_image(rng, 10, 9, 3)
    first = filtering.roundup(image, 3, mask=9, region=5, edge_penalty=0.02)
    for _ in range(2):
        np.testing.assert_array_equal(filtering.roundup(image, 3, mask=9, region=5,
                                                        edge_penalty=0.02), first)


@pytest.mark.parametrize("scale,region", [(1, 7), (2, 5), (4, 9), (8, 15)])
def test_distance_table_is_exact(rt, rng, monkeypatch, scale, region):
    # Power-of-two scales read |X(p) - X(c)| from a table: bit for bit what the
    # kernel computes without it (MAX_TABLE = 0 turns the table off).
    image = random_image(rng, 20, 23, 3)
    centres = np.ascontiguousarray(
        np.repeat(np.repeat(image, scale, axis=0), scale, axis=1)[::-1, ::-1])
    centres = image if scale == 1 else centres
    with_table = run_pass(rt, image, centres, scale, 9, region, 0.15)
    monkeypatch.setattr(filtering, "MAX_TABLE", 0)
    without = run_pass(rt, image, centres, scale, 9, region, 0.15)
    np.testing.assert_array_equal(with_table, without)
    if scale <= 2:
        want = ref.roundup_pass(image, centres, scale, 9, region, 0.15)
        assert mismatch(with_table, want) == 0


@pytest.mark.parametrize("method, shape, kwargs", [
    ("roundup", (5, 5, 3), {}), ("roundup", (1, 40), {}), ("geodesic", (1, 40), {}),
    ("geodesic", (6, 6), {}),
])
def test_images_smaller_than_the_window_get_a_warning(method, shape, kwargs):
    import pixmig_cl

    with pytest.warns(UserWarning, match=f"{method}: a .* image clips the .* a mask of \\d+( or less)? keeps"):
        pixmig_cl.upsample(np.zeros(shape, np.uint8), 2, method=method, **kwargs)


@pytest.mark.parametrize("method, shape, kwargs", [
    ("roundup", (40, 40), {}), ("roundup", (5, 5, 3), dict(mask=6)),
    ("geodesic", (3, 40), dict(cross=False)), ("geodesic", (12, 12), {}),
    ("geodesic", (1, 1), {}), ("roundup", (1, 1, 4), {}),  # one pixel: nothing to flatten
    ("roundup", (1, 1, 4), dict(cross=False)), ("geodesic", (1, 1), dict(cross=False)),
])
def test_no_warning_where_the_mask_fits(method, shape, kwargs):
    import warnings

    import pixmig_cl

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pixmig_cl.upsample(np.zeros(shape, np.uint8), 2, method=method, **kwargs)


def _flattening_warnings(method, image, scale, **kwargs):
    import warnings

    from pixmig_cl import geodesic

    run = filtering.roundup if method == "roundup" else geodesic
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run(image, scale, **kwargs)
    return [str(w.message) for w in caught if "flattens the picture" in str(w.message)]


RAMP = np.linspace(0, 255, 9).astype(np.uint8)[None, :, None].repeat(3, 2)  # 1 x 9 RGB


@pytest.mark.parametrize("method", ["roundup", "geodesic"])
@pytest.mark.filterwarnings("ignore:roundup. a 9x1 image")  # the outputs compared below
def test_the_warning_does_not_depend_on_cross_at_scale_1(method):
    """At U = 1 both modes sample the image itself and give the same picture (roundup: the
    same output); cross=False once returned before looking."""
    # geodesic's mask of 2 grows in a 3x3 window, which the 1-row image clips to 3 < 2 x 2.
    side, keeps = (15, 2) if method == "roundup" else (21, 1)
    crossed = _flattening_warnings(method, RAMP, 1)
    assert crossed == [f"{method}: a 9x1 image clips the {side}x{side} sampling window to 9 "
                       f"samples, so the mask of 25 averages 9 of them and flattens the "
                       f"picture; a mask of {keeps}{' or less' * (keeps > 1)} keeps its "
                       f"detail"]
    assert _flattening_warnings(method, RAMP, 1, cross=False) == crossed
    if method == "roundup":
        np.testing.assert_array_equal(filtering.roundup(RAMP, 1, cross=False),
                                      filtering.roundup(RAMP, 1))


@pytest.mark.parametrize("method, shape, scale, plane, seen", [
    # The bicubic plane is U times the image per side; clipped per side, so a strip
    # warns however many pixels it has (400 x 2 = 800 >> 2 * 25).
    ("roundup", (1, 9), 2, "18x2", 30), ("roundup", (1, 200), 2, "400x2", 30),
    ("geodesic", (1, 9), 2, "18x2", 36), ("geodesic", (1, 40), 2, "80x2", 42),
])
def test_cross_false_warns_on_the_upsampled_plane(method, shape, scale, plane, seen):
    image = np.zeros(shape + (3,), np.uint8)
    got = _flattening_warnings(method, image, scale, cross=False)
    assert len(got) == 1 and got[0].startswith(f"{method}: a {plane} upsampled image clips")
    assert f" to {seen} samples, " in got[0] and f"a mask of {seen // 4} or less" in got[0]


@pytest.mark.parametrize("method", ["roundup", "geodesic"])
@pytest.mark.parametrize("shape, cross, mask", [
    ((1, 30), True, 25), ((1, 30), True, 5), ((2, 40), True, 60), ((5, 5), True, 25),
    ((3, 7), True, 100), ((1, 9), False, 25), ((1, 3), False, 256)])
def test_the_mask_the_warning_names_does_not_warn_again(method, shape, cross, mask):
    """The window shrinks with the mask: on a 30 x 1 strip roundup's mask of 25 named 3, whose
    5 x 5 region sees 5 samples and warned again; geodesic's named 5 (then 2, then 1)."""
    from pixmig_cl.tiling import _warn_if_mask_flattens

    def said(n):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _warn_if_mask_flattens(method, {"mask": n, "cross": cross}, *shape, 2)
        return [str(w.message) for w in caught]

    first = said(mask)
    assert len(first) == 1
    keeps = int(re.search(r"a mask of (\d+)( or less)? keeps", first[0]).group(1))
    assert all(said(n) == [] for n in range(1, keeps + 1))


def test_the_warning_says_a_whole_region_as_a_whole_number():
    got = _flattening_warnings("roundup", np.zeros((3, 3), np.uint8), 2, region=15.0)
    assert len(got) == 1 and " the 15x15 sampling window " in got[0]


@pytest.mark.parametrize("method, shape", [("roundup", (1, 9)), ("geodesic", (1, 40))])
def test_cross_false_no_warning_where_the_upsampled_plane_is_large_enough(method, shape):
    """At U = 8 the 1-row image is an 8-row plane: the window keeps >= 2 * 25 samples
    (8 x 15 = 120, 8 x 21 = 168), while the cross-filtered first pass, on the 1-row
    original, still flattens."""
    image = np.zeros(shape + (3,), np.uint8)
    assert _flattening_warnings(method, image, 8, cross=False) == []
    assert len(_flattening_warnings(method, image, 8)) == 1


def test_banded_launches_give_the_same_output(rt, rng, monkeypatch):
    """A launch split into bands (for GPU watchdogs) is bit for bit one launch."""
    samples = random_image(rng, 13, 11, 3)
    centres = random_image(rng, 26, 22, 3)
    whole = run_pass(rt, samples, centres, 2, 7, 5, 0.3)
    monkeypatch.setattr(stages, "band_work", lambda rt: 1)  # one work-group row a launch
    banded = run_pass(rt, samples, centres, 2, 7, 5, 0.3)
    np.testing.assert_array_equal(banded, whole)
    assert mismatch(banded, ref.roundup_pass(samples, centres, 2, 7, 5, 0.3)) == 0


@pytest.mark.parametrize("mask", [1, 2, 4, 5, 9, 10, 25, 26, 100, 256])
def test_search_bounds_hold_the_mask_th_smallest_distance(rng, mask):
    """kernels/roundup.cl starts its search between `lower` and the largest weight
    of a (2 block_half + 1)^2 block: fewer than `mask` lattice samples lie closer than
    `lower` to any centre, and the block is the smallest square of at least `mask`."""
    lower, block_half = filtering._search_bounds(mask)
    assert (2 * block_half + 1) ** 2 >= mask > (2 * block_half - 1) ** 2 or block_half == 0
    rows, cols = np.mgrid[-20:21, -20:21]
    for cy, cx in rng.random((200, 2)):
        distance = np.sqrt((rows - cy) ** 2 + (cols - cx) ** 2)
        assert np.count_nonzero(distance < lower) < mask
        assert np.sort(distance.ravel())[mask - 1] >= lower  # the mask-th smallest


@pytest.mark.parametrize("region, mask", [(3, 5), (7, 25), (15, 100), (31, 256)])
@pytest.mark.parametrize("scale", [1, 3])
def test_mask_register_counting_equals_the_vector_compare(rt, rng, monkeypatch, region, mask,
                                                          scale):
    """The AVX-512 mask-register counts (PoCL on such CPUs) select the same samples
    as the portable vector compares (-DPIXMIG_NO_KMASK), bit for bit.  Where the CPU
    has no AVX-512 both builds are the portable one."""
    samples = random_image(rng, 40, 44, 3)
    centres = samples if scale == 1 else stages.from_device(
        rt, stages.resample(rt, upload(rt, samples), 40, 44, 3, scale, "bicubic", np.float32),
        (40 * scale, 44 * scale, 3), np.float32)
    masked = run_pass(rt, samples, centres, scale, mask, region, 0.15, 0.5)
    build_with_option(monkeypatch, rt, "roundup.cl", "-DPIXMIG_NO_KMASK")
    np.testing.assert_array_equal(run_pass(rt, samples, centres, scale, mask, region, 0.15, 0.5),
                                  masked)


@pytest.mark.parametrize("scale, mask, region, alpha, gamma", [
    (1, 25, 15, 0.15, 0.0), (1, 100, 15, 0.0, 0.0), (2, 49, 11, 0.15, 0.5), (3, 10, 7, 2.0, 0.0),
    (1, 26, 9, 0.15, 0.0)])
def test_narrow_search_brackets_select_the_references_samples(rt, rng, scale, mask, region,
                                                              alpha, gamma):
    """Masks whose bounding block lies on the image in the interior (block_half 2-5),
    on random, structured and flat (all ties) samples: the reference's selection."""
    base = random_image(rng, 22, 23, 3)
    flat = np.full_like(base, 0.4)
    step = base.copy()
    step[:, 11:] = np.clip(step[:, 11:] + 0.5, 0, 1)
    for name, samples in {"random": base, "flat": flat, "step": step}.items():
        samples = samples.astype(np.float32)
        centres = samples if scale == 1 else np.clip(
            np.repeat(np.repeat(samples, scale, 0), scale, 1)
            + 0.05 * rng.random((22 * scale, 23 * scale, 3)), 0, 1).astype(np.float32)
        got = run_pass(rt, samples, centres, scale, mask, region, alpha, gamma)
        want = ref.roundup_pass(samples, centres, scale, mask, region, alpha, gamma)
        assert mismatch(got, want) == 0, name
