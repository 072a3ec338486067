"""Output-level back-projection of migrate (issue 6): kernels/backproject.cl and
interpolate.cl's -DBACKPROJECT store against the float64 references in
tests/reference/backproject.py, and focused guards of what it improves.

Stated tolerances: residual_target 2e-6 absolute (a float32 sum of at most 64
values in 0-1); residual_steps 1e-5 absolute (float32 rounding over 8 steps of
a 9-tap filter on values below 2); local_range exact up to one float32
rounding of the widening (1e-6); the fused store 1e-5 absolute on float
output (the reference applied to the device's own plain float32 render, so
only the bilinear sample and one add are compared).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import stages
from pixmig_cl.tiling import TiledUpsample
from pixmig_cl.upsample import MigrateParams, _migrate_on_device

from .patterns import structured, upload
from .reference import backproject as ref

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))


@pytest.mark.parametrize("spacing", [2, 3, 8, 16])
def test_side_weight(spacing):
    assert stages.side_weight(spacing) == pytest.approx(ref.side_weight(spacing), abs=1e-15)
    if spacing == 8:
        assert stages.side_weight(8) == 0.125


@pytest.mark.parametrize("sub", [1, 2, 4])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_residual_target_reference(rt, rng, sub, channels):
    rows, cols = 7, 10
    source = rng.random((rows, cols, channels), dtype=np.float32)
    render = rng.random((rows * sub, cols * sub, channels), dtype=np.float32)
    out = stages.residual_target(rt, upload(rt, source), upload(rt, render), rows, cols,
                                 channels, sub)
    got = stages.from_device(rt, out, (rows, cols, channels), np.float32)
    np.testing.assert_allclose(got, ref.residual_target(source, render, sub), rtol=0, atol=2e-6)


@pytest.mark.parametrize("sub", [1, 3, 8])
def test_residual_target_structured(rt, sub):
    """Steps, ramps, a disk and a checkerboard as the render, the same picture shifted
    by half as the source: block means of sharp edges and exact ties."""
    rows, cols, channels = 6, 9, 3
    fine = structured(rows * sub, cols * sub, channels)
    coarse = structured(rows, cols, channels)
    for name, render in fine.items():
        source = coarse[name][::-1].copy()  # a different picture: residuals of both signs
        out = stages.residual_target(rt, upload(rt, source), upload(rt, render), rows, cols,
                                     channels, sub)
        got = stages.from_device(rt, out, (rows, cols, channels), np.float32)
        np.testing.assert_allclose(got, ref.residual_target(source, render, sub), rtol=0,
                                   atol=2e-6, err_msg=name)


@pytest.mark.parametrize("spacing,rounds", [(8, 1), (8, 6), (3, 8), (2, 4)])
@pytest.mark.parametrize("shape", [(7, 10, 3), (1, 5, 1), (6, 1, 2), (9, 9, 4)])
def test_residual_steps_reference(rt, rng, spacing, rounds, shape):
    rows, cols, channels = shape
    targets = {"random": (rng.random(shape, dtype=np.float32) - 0.5).astype(np.float32)}
    targets.update((name, (image - 0.5).astype(np.float32))  # residuals of both signs
                   for name, image in structured(rows, cols, channels).items())
    for name, target in targets.items():
        out = stages.residual_steps(rt, upload(rt, target), rows, cols, channels, spacing,
                                    rounds)
        got = stages.from_device(rt, out, shape, np.float32)
        np.testing.assert_allclose(got, ref.residual_steps(target, spacing, rounds), rtol=0,
                                   atol=1e-5, err_msg=name)


def test_residual_steps_converge(rt, rng):
    """K's eigenvalues lie in [1/4, 1]: the Jacobi steps solve K R = t, on the
    device as in the reference."""
    target = (rng.random((12, 9, 1)) - 0.5).astype(np.float32)
    r = ref.residual_steps(target, 8, 60)
    np.testing.assert_allclose(ref.block_operator(r, 8), target, atol=1e-6)
    out = stages.residual_steps(rt, upload(rt, target), 12, 9, 1, 8, 60)
    got = stages.from_device(rt, out, target.shape, np.float32).astype(np.float64)
    np.testing.assert_allclose(ref.block_operator(got, 8), target, atol=1e-5)


@pytest.mark.parametrize("slack", [0.0, 0.1, 1.0])
@pytest.mark.parametrize("channels", [1, 3])
def test_local_range_reference(rt, rng, slack, channels):
    rows, cols = 8, 11
    sources = {"random": rng.random((rows, cols, channels), dtype=np.float32),
               **structured(rows, cols, channels)}
    for name, source in sources.items():
        flat = source.reshape(-1, channels)
        bounds = np.stack([flat.min(0), flat.max(0)])
        lo, hi = stages.backprojection_range(rt, upload(rt, source), rows, cols, channels,
                                             slack, bounds)
        want_lo, want_hi = ref.local_range(source, slack, bounds)
        got_lo = stages.from_device(rt, lo, source.shape, np.float32)
        got_hi = stages.from_device(rt, hi, source.shape, np.float32)
        np.testing.assert_allclose(got_lo, want_lo, rtol=0, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(got_hi, want_hi, rtol=0, atol=1e-6, err_msg=name)


def _relaxed_disk(rt, rng, rows, cols, channels, scale):
    """A noisy disk, on the device, and its lattice relaxed without back-projection."""
    colour = structured(rows, cols, channels)["disk"].astype(np.float32)
    colour = np.clip(colour + 0.05 * rng.random(colour.shape), 0, 1).astype(np.float32)
    params = MigrateParams(backproject=0, noise=0.0)
    colour_buf = upload(rt, colour)
    position = _migrate_on_device(rt, colour_buf, rows, cols, channels, scale, params, None)
    return colour, colour_buf, position, params


def _store_case(rt, rng, rows, cols, channels, scale):
    """A relaxed disk's lattice, a random residual, the ranges and the plain render."""
    colour, colour_buf, position, params = _relaxed_disk(rt, rng, rows, cols, channels, scale)
    diagonal = stages.choose_diagonals(rt, colour_buf, rows, cols, channels)
    maps = stages.triangle_maps(rt, position, diagonal, rows, cols, channels)
    residual = (0.2 * (rng.random((rows, cols, channels)) - 0.5)).astype(np.float32)
    flat = colour.reshape(-1, channels)
    bounds = np.stack([flat.min(0), flat.max(0)])
    lo, hi = stages.backprojection_range(rt, colour_buf, rows, cols, channels, 0.1, bounds)
    rings = params.search_rings()
    whole = (0, 0, rows * scale, cols * scale)
    out_shape = (rows * scale, cols * scale, channels)
    plain = stages.from_device(rt, stages.interpolate_window(
        rt, position, colour_buf, diagonal, maps, rows, cols, channels, scale, np.float32,
        rings, whole), out_shape, np.float32)
    return (colour, colour_buf, position, diagonal, maps, residual, bounds, lo, hi, rings,
            whole, out_shape, plain)


@pytest.mark.parametrize("scale", [3, 8])
@pytest.mark.parametrize("channels", [1, 3])
def test_fused_store_reference(rt, rng, scale, channels):
    """interpolate_window(backproject=...) equals the reference applied to the plain render,
    on a whole plane and on a window of it."""
    rows, cols = 9, 12
    (colour, colour_buf, position, diagonal, maps, residual, bounds, lo, hi, rings, whole,
     out_shape, plain) = _store_case(rt, rng, rows, cols, channels, scale)
    fused = stages.from_device(rt, stages.interpolate_window(
        rt, position, colour_buf, diagonal, maps, rows, cols, channels, scale, np.float32,
        rings, whole, backproject=(upload(rt, residual), lo, hi)), out_shape, np.float32)
    want_lo, want_hi = ref.local_range(colour, 0.1, bounds)
    want = ref.back_project(plain, residual, want_lo, want_hi, scale)
    np.testing.assert_allclose(fused, want, rtol=0, atol=1e-5)
    window = (2 * scale, 3 * scale, 4 * scale, 5 * scale)
    part = stages.from_device(rt, stages.interpolate_window(
        rt, position, colour_buf, diagonal, maps, rows, cols, channels, scale, np.float32,
        rings, window, backproject=(upload(rt, residual), lo, hi)),
        (4 * scale, 5 * scale, channels), np.float32)
    np.testing.assert_array_equal(part, fused[2 * scale:6 * scale, 3 * scale:8 * scale])
    # The lattice's own column table (tiling passes it) gives the same pixels.
    table = stages.backprojection_columns(rt, cols, channels, scale)
    given = stages.from_device(rt, stages.interpolate_window(
        rt, position, colour_buf, diagonal, maps, rows, cols, channels, scale, np.float32,
        rings, window, backproject=(upload(rt, residual), lo, hi, table)),
        (4 * scale, 5 * scale, channels), np.float32)
    np.testing.assert_array_equal(given, part)


@pytest.mark.parametrize("focused", [False, True])
@pytest.mark.parametrize("out_dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("scale, channels", [(2, 4), (3, 1), (4, 3)])
def test_window_from_the_estimates_render_equals_the_fused_interpolation(rt, rng, scale,
                                                                         channels, out_dtype,
                                                                         focused):
    """Where the estimate is rendered at U, the output is made from that render
    (`backproject_window`): bit for bit the fused interpolation's pixels, on the
    whole plane and on a window, in every output type, focused or not."""
    rows, cols = 9, 12
    colour, colour_buf, position, params = _relaxed_disk(rt, rng, rows, cols, channels, scale)
    rings = params.search_rings()
    residual, render, focus = stages.backprojection_residual(
        rt, position, colour_buf, colour_buf, rows, cols, channels, scale, 4, 3, rings,
        0.012 if focused else None)
    assert render is not None  # 4 >= U: the render is the output plane
    assert (focus is not None) == focused and (not focused or focus[1] == scale)
    flat = colour.reshape(-1, channels)
    lo, hi = stages.backprojection_range(rt, colour_buf, rows, cols, channels, 0.1,
                                         np.stack([flat.min(0), flat.max(0)]))
    backproject = (residual, lo, hi, None, focus)
    diagonal = stages.choose_diagonals(rt, colour_buf, rows, cols, channels)
    maps = stages.triangle_maps(rt, position, diagonal, rows, cols, channels)
    plain = stages.from_device(rt, render, (rows * scale, cols * scale, channels), np.float32)
    if out_dtype == np.float32:  # against the float64 reference too, as the fused store is
        got = stages.from_device(rt, stages.backproject_window(
            rt, render, rows, cols, channels, scale, np.float32,
            (0, 0, rows * scale, cols * scale), backproject), plain.shape, np.float32)
        shape = (rows, cols, channels)
        weights = None if focus is None else (stages.from_device(
            rt, focus[0], (rows * scale, cols * scale), np.float32), scale)
        want = ref.back_project(plain, stages.from_device(rt, residual, shape, np.float32),
                                stages.from_device(rt, lo, shape, np.float32),
                                stages.from_device(rt, hi, shape, np.float32), scale,
                                focus=weights)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)
    want_plain = stages.from_device(rt, stages.interpolate_window(
        rt, position, colour_buf, diagonal, maps, rows, cols, channels, scale, np.float32,
        rings, (0, 0, rows * scale, cols * scale)), plain.shape, np.float32)
    np.testing.assert_array_equal(plain, want_plain)  # the render is the plain output
    for window in ((0, 0, rows * scale, cols * scale), (scale + 1, 2 * scale, 3 * scale + 2, 7)):
        shape = (window[2], window[3], channels)
        want = stages.from_device(rt, stages.interpolate_window(
            rt, position, colour_buf, diagonal, maps, rows, cols, channels, scale, out_dtype,
            rings, window, backproject=backproject), shape, out_dtype)
        got = stages.from_device(rt, stages.backproject_window(
            rt, render, rows, cols, channels, scale, out_dtype, window, backproject),
            shape, out_dtype)
        np.testing.assert_array_equal(got, want)
    # Below U the estimate is coarser than the output: nothing to reuse.
    assert stages.backprojection_residual(rt, position, colour_buf, colour_buf, rows, cols,
                                          channels, scale, scale - 1, 3, rings)[1] is None


@pytest.mark.parametrize("cols, scale", [(1, 4), (12, 3), (37, 8), (5, 32)])
def test_residual_columns_reference(rt, cols, scale):
    """The column table: (x + 0.5)/U - 0.5 clamped to the input, per output column
    (float64 reference; exact in float32 for these sizes up to one rounding)."""
    table = stages.from_device(rt, stages.backprojection_columns(rt, cols, 3, scale),
                               (cols * scale,), np.float32)
    x = np.arange(cols * scale, dtype=np.float64)
    want = np.clip((x + 0.5) / scale - 0.5, 0, cols - 1)
    np.testing.assert_allclose(table, want, rtol=0, atol=1e-6)
    assert table[0] == 0 and table[-1] == cols - 1  # the clamped ends


# ------------------------------------------------------------ focused guards

@pytest.fixture(scope="module")
def photo():
    import _scenes as sc

    original = sc.photo("astronaut", 8)
    return original, sc.as_unit_float(sc.to_uint8(sc.area_downsample(original, 8)))


def test_back_projection_restores_block_means(photo):
    """astronaut (64x64 input) at 8x: back-projection PSNR >= 34 dB (about 24
    without), PSNR against the original at least bicubic's, within 0-1."""
    import _scenes as sc

    original, source = photo
    on = pixmig_cl.upsample(source.astype(np.float32), 8).astype(np.float64)
    off = pixmig_cl.upsample(source.astype(np.float32), 8, backproject=0).astype(np.float64)
    bicubic = pixmig_cl.upsample(source.astype(np.float32), 8, method="bicubic")
    bp = lambda out: sc.psnr(sc.area_downsample(out, 8), source)  # noqa: E731
    assert bp(on) >= 34.0 and bp(on) >= bp(off) + 6.0
    assert sc.psnr(on, original) >= sc.psnr(np.clip(bicubic, 0, 1), original)
    assert on.min() >= 0.0 and on.max() <= 1.0


def test_back_projection_keeps_the_bright_line():
    """The bright line one input pixel wide at 15 deg: >= 95 % of the truth's contrast
    (0.89 without), centreline still straight (<= 0.3 px)."""
    import quality

    s = quality.bright_line_scene(32, 8)
    m = quality.bright_line_metrics(pixmig_cl.upsample(s.input, 8), s)
    truth = quality.bright_line_metrics(s.truth, s)
    assert m["contrast"] / truth["contrast"] >= 0.95
    assert m["crooked"] <= 0.3


def test_back_projection_tiles_bit_for_bit(rng):
    """The residual is computed once for the whole lattice: tiles of any size agree."""
    image = (rng.random((29, 34, 3)) * 255).astype(np.uint8)
    whole = pixmig_cl.upsample(image, 8, tile=10**6)
    tiled = TiledUpsample(image, 8, tile=7).run()
    np.testing.assert_array_equal(tiled, whole)


# ------------------------------------------------------------ the focus

def _device_focus(rt, render, rows, cols, channels, sub, floor):
    weights, stencil = stages.focus_stencil(rt, upload(rt, render), rows, cols, channels, sub,
                                            floor)
    return weights, stencil, stages.from_device(rt, weights, (rows * sub, cols * sub),
                                                np.float32)


@pytest.mark.parametrize("sub", [1, 2, 3, 4])
@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("shape", [(7, 9), (1, 5), (4, 1)])
def test_focus_weights_reference(rt, rng, sub, channels, shape):
    """m = (g + floor/S) / (bilinear G + floor/S) against the float64 reference,
    on a random render and on one with a sharp step (2e-5 relative: a float32
    gradient, block sum and division)."""
    rows, cols = shape
    noise = rng.random((rows * sub, cols * sub, channels)).astype(np.float32)
    step = np.zeros_like(noise)
    step[:, step.shape[1] // 2:] = 1.0
    for render in (noise, step):
        _, _, got = _device_focus(rt, render, rows, cols, channels, sub, 0.012)
        want = ref.focus_weights(render, rows, cols, sub, 0.012)
        np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-6)


def test_focus_weights_are_one_on_a_flat_render_and_gather_on_an_edge(rt):
    """Analytic: no gradient anywhere gives m = 1 exactly; a vertical step puts
    the weight on the two sub-plane columns beside it, and the flat sides get
    floor / (G + floor) < 1."""
    rows, cols, sub = 4, 6, 4
    flat = np.full((rows * sub, cols * sub, 3), 0.3, np.float32)
    _, _, weights = _device_focus(rt, flat, rows, cols, 3, sub, 0.012)
    np.testing.assert_array_equal(weights, np.ones_like(weights))
    step = flat.copy()
    step[:, 12:] = 0.9
    _, _, weights = _device_focus(rt, step, rows, cols, 3, sub, 0.012)
    # Beside the step g = 0.6 / 2; each of its blocks holds one such column, G =
    # 0.3 / 4, and the floor is 0.012 / 4 a sub-plane pixel.
    np.testing.assert_allclose(weights[:, 11:13], (0.3 + 0.003) / (0.075 + 0.003), rtol=1e-5)
    assert (weights[:, 9] < 0.1).all() and (weights[:, 0] == 1).all()


def test_focus_weights_stay_finite_where_the_floor_underflows(rt):
    """Any floor > 0 is accepted, but floor / S can round to 0 in float32 (or
    be flushed, where a device flushes denormals): a flat area then gave m =
    0 / 0 = NaN, which spread through R, and the clamp turned it into lo
    (255 levels off on 9 % of an astronaut's pixels at floor 1e-45).  g = G =
    0 there: m = 1, as with any other floor."""
    rows, cols, sub = 4, 6, 4
    render = np.full((rows * sub, cols * sub, 3), 0.3, np.float32)
    render[:, 12:] = 0.9
    _, stencil, weights = _device_focus(rt, render, rows, cols, 3, sub, 1e-46)
    assert np.isfinite(weights).all()
    np.testing.assert_array_equal(weights[:, 0], 1.0)
    a = stages.from_device(rt, stencil, (rows, cols, 9), np.float32)
    assert np.isfinite(a).all()


@pytest.mark.parametrize("sub, rounds", [(4, 1), (4, 2), (4, 6), (2, 6), (3, 4), (1, 3)])
@pytest.mark.parametrize("shape", [(7, 10, 3), (1, 5, 1), (6, 1, 2), (9, 9, 4)])
def test_focus_steps_reference(rt, rng, sub, rounds, shape):
    """The focused Jacobi steps (A's stencil, focus_step) against the reference
    operator applied directly, 2e-5 absolute (float32 over 6 steps of a
    9-tap stencil whose weights sum to the block's mean m, about 1)."""
    rows, cols, channels = shape
    render = rng.random((rows * sub, cols * sub, channels)).astype(np.float32)
    target = (rng.random((rows, cols, channels)) - 0.5).astype(np.float32)
    _, stencil, weights = _device_focus(rt, render, rows, cols, channels, sub, 0.012)
    got = stages.from_device(rt, stages.residual_steps(
        rt, upload(rt, target), rows, cols, channels, 8, rounds, stencil), shape, np.float32)
    want = ref.focus_steps(target, weights, sub, rounds)
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-5)


def test_focus_on_a_flat_render_is_the_unfocused_operator(rt, rng):
    """With m = 1 the stencil is K's: the focused steps give R of the unfocused
    ones (to float32 rounding), S = U = 4 as at 4x."""
    rows, cols, channels, sub = 8, 11, 3, 4
    flat = np.full((rows * sub, cols * sub, channels), 0.5, np.float32)
    target = upload(rt, (rng.random((rows, cols, channels)) - 0.5).astype(np.float32))
    _, stencil, _ = _device_focus(rt, flat, rows, cols, channels, sub, 0.012)
    shape = (rows, cols, channels)
    focused = stages.from_device(rt, stages.residual_steps(rt, target, rows, cols, channels, sub,
                                                           6, stencil), shape, np.float32)
    plain = stages.from_device(rt, stages.residual_steps(rt, target, rows, cols, channels, sub, 6),
                               shape, np.float32)
    np.testing.assert_allclose(focused, plain, rtol=0, atol=2e-6)


@pytest.mark.parametrize("scale, sub", [(8, 4), (3, 3), (16, 4)])
@pytest.mark.parametrize("channels", [1, 3])
def test_focused_store_reference(rt, rng, scale, sub, channels):
    """interpolate_window with the focus adds m R: the reference applied to the
    plain render, 1e-5 absolute; a window equals the whole plane's pixels, and
    the lattice's own focus column table gives the same pixels."""
    rows, cols = 9, 12
    (colour, colour_buf, position, diagonal, maps, residual, bounds, lo, hi, rings, whole,
     out_shape, plain) = _store_case(rt, rng, rows, cols, channels, scale)
    weights = (rng.random((rows * sub, cols * sub)) * 3).astype(np.float32)
    backproject = (upload(rt, residual), lo, hi, None, (upload(rt, weights), sub))
    fused = stages.from_device(rt, stages.interpolate_window(
        rt, position, colour_buf, diagonal, maps, rows, cols, channels, scale, np.float32,
        rings, whole, backproject=backproject), out_shape, np.float32)
    want_lo, want_hi = ref.local_range(colour, 0.1, bounds)
    want = ref.back_project(plain, residual, want_lo, want_hi, scale, focus=(weights, sub))
    np.testing.assert_allclose(fused, want, rtol=0, atol=1e-5)
    assert np.abs(fused - ref.back_project(plain, residual, want_lo, want_hi, scale)).max() > 1e-3
    window = (2 * scale, 3 * scale, 4 * scale, 5 * scale)
    table = stages.backprojection_columns(rt, cols, channels, scale, sub)
    for focus in ((upload(rt, weights), sub), (upload(rt, weights), sub, table)):
        part = stages.from_device(rt, stages.interpolate_window(
            rt, position, colour_buf, diagonal, maps, rows, cols, channels, scale, np.float32,
            rings, window, backproject=(upload(rt, residual), lo, hi, None, focus)),
            (4 * scale, 5 * scale, channels), np.float32)
        np.testing.assert_array_equal(part, fused[2 * scale:6 * scale, 3 * scale:8 * scale])


def _lines(size=64):
    """Aliased 1-px black lines at several angles on white (line art)."""
    from skimage.draw import line

    image = np.full((size, size), 255, np.uint8)
    for r0, c0, r1, c1 in ((2, 5, 60, 30), (10, 60, 50, 3), (30, 2, 33, 61), (3, 40, 61, 44),
                           (45, 8, 62, 58)):
        image[line(r0, c0, r1, c1)] = 0
    return image


def test_focus_leaves_no_blobs_beside_sharp_strokes():
    """The bilinear spread of the residual put grey blobs, one per input pixel,
    on the flat side of sharp edges (line art at 8x: specks down to 207 of 255
    more than 5 px from any line); focused, the flat ground stays flat."""
    from scipy.ndimage import binary_dilation

    image = _lines()
    u = 8
    ink = np.kron(image < 128, np.ones((u, u), bool))
    far = ~binary_dilation(ink, iterations=u + 4)  # more than an input pixel + 4 px away
    paper = 255

    def specks(**params):
        out = pixmig_cl.upsample(image, u, **params).astype(np.float64)
        return int((np.abs(out - paper)[far] > 6).sum())

    unfocused, focused = specks(backproject_focus=False), specks()
    assert unfocused > 300, unfocused
    assert focused <= unfocused // 10, (focused, unfocused)
