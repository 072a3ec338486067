"""Painterly warping (thesis ch. 5): kernels against references, and properties."""

import dataclasses
import logging
import re

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import stages
from pixmig_cl import warping as W

from .patterns import structured
from .reference import warp as ref


def _photo(rng, rows=48, cols=64, channels=3):
    """Blocks of colour with noise: regions SLIC can find."""
    yy, xx = np.mgrid[:rows, :cols]
    base = ((yy // 16 + xx // 16) % 3)[..., None] * np.array([0.3, 0.2, 0.25])[:channels]
    return np.clip(base + 0.3 + 0.03 * rng.standard_normal((rows, cols, channels)), 0, 1)


def test_region_parameters_follow_eq_5_2_and_5_3():
    labels = np.arange(200).reshape(10, 20)
    params = W.WarpParams(strength=2.5, alpha=0.5)
    rest, stiffness = W.region_parameters(labels, seed=7, params=params)
    want_rest, want_k = ref.region_parameters(labels, 7, 0.1, 0.9, 0.5, 2.5)
    np.testing.assert_allclose(rest, want_rest, rtol=1e-6)  # float32 of float64
    np.testing.assert_allclose(stiffness, want_k, rtol=1e-5, atol=1e-6)
    assert rest.min() >= 0.1 - 1e-6 and rest.max() <= 1.9 + 1e-6
    # alpha = 0.5 pushes values to the ends: fewer in the middle half than uniform.
    middle = np.mean(np.abs(rest - 1.0) < 0.45)
    assert middle < 0.4


def _region_maps(rng, rows, cols):
    """Random (rest, stiffness) maps, and structured ones: SLIC-like blocks and steps."""
    yield "random", rng.uniform(0.1, 2.0, (rows, cols, 2)).astype(np.float32)
    for name, grey in structured(rows, cols, 2).items():
        # rest in 0.1-1.9 and stiffness in 0-2.5 from the pattern's two channels
        yield name, np.dstack([0.1 + 1.8 * grey[..., 0], 2.5 * grey[..., 1]]).astype(np.float32)


@pytest.mark.parametrize("shape", [(2, 2), (1, 5), (6, 1), (9, 13)])
def test_region_springs_kernel(rt, rng, shape):
    rows, cols = shape
    for name, region_map in _region_maps(rng, rows, cols):
        springs = stages.region_springs(rt, stages.to_device(rt, region_map), rows, cols, 0.3)
        want_h, want_v = ref.region_springs(region_map.astype(np.float64), 0.3)
        got_h = stages.from_device(rt, springs.params_h, want_h.shape, np.float32)
        got_v = stages.from_device(rt, springs.params_v, want_v.shape, np.float32)
        # One float32 add and halving: within 1 ulp of values below 2.5.
        np.testing.assert_allclose(got_h, want_h, atol=3e-7, err_msg=name)
        np.testing.assert_allclose(got_v, want_v, atol=3e-7, err_msg=name)


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("stride", [1, 3])
def test_cross_bilateral_kernel(rt, rng, channels, stride):
    rows, cols = 14, 17
    random_guide = rng.random((rows, cols, channels)).astype(np.float32)
    random_guide[:, 8:] += 0.5  # an edge the smoothing must respect
    guides = {"random": random_guide, **structured(rows, cols, channels)}
    sigma_s, sigma_r = 3.0, 0.2
    radius = stride * int(np.ceil(2 * sigma_s / stride))
    for (name, guide), (_, values) in zip(guides.items(), _region_maps(rng, rows, cols)):
        got = stages.from_device(rt, stages.cross_bilateral(
            rt, stages.to_device(rt, values), stages.to_device(rt, guide), rows, cols,
            channels, sigma_spatial=sigma_s, sigma_range=sigma_r, stride=stride),
            (rows, cols, 2), np.float32)
        want = ref.cross_bilateral(values, guide, radius, stride, sigma_s, sigma_r)
        # The kernel's exp is a polynomial within 3e-4 relative; weights normalise.
        np.testing.assert_allclose(got, want, rtol=2e-3, atol=1e-4, err_msg=name)


def test_smoothing_keeps_dissimilar_regions_apart(rt):
    rows, cols = 8, 20
    guide = np.zeros((rows, cols, 1), np.float32)
    guide[:, 10:] = 1.0
    values = np.zeros((rows, cols, 2), np.float32)
    values[:, 10:] = 2.0
    got = stages.from_device(rt, stages.cross_bilateral(
        rt, stages.to_device(rt, values), stages.to_device(rt, guide), rows, cols, 1,
        sigma_spatial=4.0, sigma_range=0.1, stride=1), (rows, cols, 2), np.float32)
    assert np.all(got[:, :10] < 1e-3) and np.all(got[:, 10:] > 2.0 - 1e-3)


def test_same_seed_same_picture_and_other_seed_differs(rng):
    image = (_photo(rng) * 255).astype(np.uint8)
    a = pixmig_cl.warp(image, seed=5, segment_size=16)
    b = pixmig_cl.warp(image, seed=5, segment_size=16)
    c = pixmig_cl.warp(image, seed=6, segment_size=16)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_a_drawn_seed_is_logged_and_remakes_the_picture(rng, caplog):
    """warp(seed=None) says which seed it drew; that seed gives the same picture,
    the watercolor's paper and pigment noise included."""
    image = (_photo(rng) * 255).astype(np.uint8)
    with caplog.at_level(logging.INFO, logger="pixmig_cl"):
        drawn = pixmig_cl.warp(image, segment_size=16, style="watercolor-full")
    seeds = [int(m) for m in re.findall(r"drew seed (\d+)", caplog.text)]
    assert len(seeds) == 1, caplog.text
    assert np.array_equal(drawn, pixmig_cl.warp(image, seed=seeds[0], segment_size=16,
                                                style="watercolor-full"))


@pytest.mark.parametrize("style", ["none", "watercolor-full"])
def test_a_grey_picture_paints_as_its_rgb_copy(rng, style):
    """A grey photograph saved as grey and as RGB gave two paintings (44 % of pixels
    off, by up to 92 levels): grey colour distances were |d|, RGB's sqrt(3) |d|."""
    grey = (_photo(rng, 40, 56, 1)[..., 0] * 255).astype(np.uint8)
    rgb = np.dstack([grey] * 3)
    for backend in ("opencl", "scikit-image"):
        np.testing.assert_array_equal(pixmig_cl.segment(grey, segment_size=12, backend=backend),
                                      pixmig_cl.segment(rgb, segment_size=12, backend=backend))
    painted = pixmig_cl.warp(rgb, seed=3, segment_size=12, style=style)
    np.testing.assert_array_equal(pixmig_cl.warp(grey, seed=3, segment_size=12, style=style),
                                  painted[..., 0])
    alpha = (np.arange(56) * 4).astype(np.uint8)[None, :].repeat(40, 0)
    grey_alpha = pixmig_cl.warp(np.dstack([grey, alpha]), seed=3, segment_size=12, style=style)
    rgba = pixmig_cl.warp(np.dstack([rgb, alpha]), seed=3, segment_size=12, style=style)
    np.testing.assert_array_equal(grey_alpha, rgba[..., [0, 3]])


def test_strength_zero_leaves_the_image_unchanged(rng):
    image = (_photo(rng) * 65535).astype(np.uint16)
    out = pixmig_cl.warp(image, seed=1, segment_size=16, strength=0.0, style="none")
    assert np.array_equal(out, image)


def test_every_pixel_written_and_in_range(rng):
    image = _photo(rng).astype(np.float32)
    out = pixmig_cl.warp(image, seed=2, segment_size=12, strength=4.0, style="none")
    assert out.shape == image.shape and np.all(np.isfinite(out))
    assert out.min() >= image.min() - 1e-5 and out.max() <= image.max() + 1e-5


def test_regions_shrink_or_grow_with_the_sign_of_rest_minus_one(rt, rng):
    image = _photo(rng, 64, 64).astype(np.float32)
    labels = W.segment(image, segment_size=16)
    params = dataclasses.replace(W.WarpParams(segment_size=16, strength=3.0), smooth=False)
    rest, _ = W.region_parameters(labels, seed=3, params=params)
    colour = np.ascontiguousarray(image)
    buf = stages.to_device(rt, colour)
    position = stages.from_device(rt, W.warp_on_device(rt, buf, colour, labels, 3, params),
                                  (64, 64, 2), np.float32)
    home = stages.rest_positions(64, 64, 1)

    def spread(points):
        return np.sqrt(np.mean(np.sum((points - points.mean(0)) ** 2, axis=1)))

    grew = shrank = 0
    for region in range(labels.max() + 1):
        inside = labels == region
        if inside.sum() < 40 or abs(rest[region] - 1.0) < 0.5:
            continue
        ratio = spread(position[inside]) / spread(home[inside])
        if rest[region] > 1.0:
            grew += ratio > 1.0
        else:
            shrank += ratio < 1.0
        assert (ratio > 1.0) == (rest[region] > 1.0), (region, rest[region], ratio)
    assert grew and shrank


def test_alpha_grey_and_depth_are_kept(rng):
    rgba = (rng.random((24, 30, 4)) * 255).astype(np.uint8)
    assert pixmig_cl.warp(rgba, seed=1, segment_size=10).shape == rgba.shape
    grey = (rng.random((24, 30)) * 65535).astype(np.uint16)
    out = pixmig_cl.warp(grey, seed=1, segment_size=10, style="none")
    assert out.shape == grey.shape and out.dtype == np.uint16
    # On the 16-bit scale (not 0-1 values), the picture's own tones moved about.
    assert abs(out.mean() / grey.mean() - 1) < 0.05 and out.max() > 50000
    opaque = rgba.copy()
    opaque[..., 3] = 255
    out = pixmig_cl.warp(opaque, seed=1, segment_size=10)
    assert np.all(out[..., 3] == 255)  # an opaque picture stays opaque
    half = opaque.copy()
    half[..., 3] = rng.integers(100, 201, half.shape[:2])
    alpha = pixmig_cl.warp(half, seed=1, segment_size=10, style="none")[..., 3]
    assert 100 <= alpha.min() and alpha.max() <= 200 and alpha.std() > 5


def test_bad_arguments_say_how_to_fix():
    image = np.zeros((8, 8, 3), np.uint8)
    with pytest.raises(ValueError, match="style"):
        pixmig_cl.warp(image, style="oil")
    with pytest.raises(ValueError, match="alpha"):
        pixmig_cl.warp(image, alpha=2.0)
    with pytest.raises(ValueError, match="segment_size"):
        pixmig_cl.warp(image, segment_size=1)


def test_warp_writes_every_pixel_of_a_poisoned_buffer(rt, rng):
    import pyopencl as cl

    image = _photo(rng, 40, 56).astype(np.float32)
    rows, cols, channels = image.shape
    labels = W.segment(image, segment_size=12)
    params = W.WarpParams(segment_size=12, strength=4.0)
    buf = stages.to_device(rt, image)
    position = W.warp_on_device(rt, buf, image, labels, 9, params)
    output = stages.empty(rt, image.size * 4)
    cl.enqueue_fill_buffer(rt.queue, output, np.float32(np.nan), 0, image.size * 4)
    diagonal = stages.choose_diagonals(rt, buf, rows, cols, channels)
    stages.interpolate_lattice(rt, position, buf, diagonal, rows, cols, channels, 1, np.float32,
                               int(np.ceil(W._max_offset(params))) + 1, output=output)
    result = stages.from_device(rt, output, image.shape, np.float32)
    assert not np.isnan(result).any()


def test_a_warp_larger_than_the_device_is_refused_before_work(rt, rng, monkeypatch):
    import pixmig_cl

    monkeypatch.setattr(type(rt), "max_alloc", lambda self: 64 * 100)
    image = rng.integers(0, 256, (40, 40, 3), dtype=np.uint8)
    with pytest.raises(ValueError, match="downsample the image or use a device"):
        pixmig_cl.warp(image, seed=1)


@pytest.mark.parametrize("style", W.STYLES)
def test_warp_keeps_hidden_colour_hidden(style):
    """Premultiplied alpha in the warp: a transparent magenta half never tints the
    opaque black half it moves against."""
    image = np.zeros((48, 48, 4), np.uint8)
    image[..., :3] = (255, 0, 255)
    image[:, 24:] = (0, 0, 0, 255)
    result = pixmig_cl.warp(image, seed=3, style=style, segment_size=12)
    assert result[result[..., 3] >= 128][:, :3].max() == 0
    assert (result[..., 3] == 0).any() and (result[..., 3] == 255).any()


def test_picture_moves_exactly_as_the_image(rng):
    """`picture` is moved by the image's own lattice: the image as picture changes
    nothing, its channels permuted come out permuted, and outlines drawn on it do
    not change how it moves (they would, as the image: the smoothing follows it)."""
    image = (_photo(rng) * 255).astype(np.uint8)
    labels = W.segment(image, segment_size=16)
    settings = dict(seed=4, segment_size=16, style="none", labels=labels)
    plain = pixmig_cl.warp(image, **settings)
    np.testing.assert_array_equal(pixmig_cl.warp(image, picture=image, **settings), plain)
    permuted = pixmig_cl.warp(image, picture=image[..., ::-1], **settings)
    np.testing.assert_array_equal(permuted, plain[..., ::-1])
    grey = pixmig_cl.warp(image, picture=image[..., 1], **settings)
    np.testing.assert_array_equal(grey, plain[..., 1])
    with pytest.raises(ValueError, match="picture must have the image's 48 rows and 64"):
        pixmig_cl.warp(image, picture=image[:10], **settings)


def test_hidden_colour_does_not_shape_the_regions():
    """segment (and so warp) sees premultiplied colour: what lies under alpha 0 is
    not part of the picture."""
    rng = np.random.default_rng(8)
    base = rng.integers(0, 256, (32, 32, 4), dtype=np.uint8)
    base[..., 3] = 0
    base[8:24, 8:24, 3] = 255
    white, black = base.copy(), base.copy()
    white[base[..., 3] == 0, :3] = 255
    black[base[..., 3] == 0, :3] = 0
    np.testing.assert_array_equal(W.segment(white, segment_size=10),
                                  W.segment(black, segment_size=10))
    np.testing.assert_array_equal(pixmig_cl.warp(white, seed=3, style="none", segment_size=10),
                                  pixmig_cl.warp(black, seed=3, style="none", segment_size=10))


def test_a_stronger_warp_moves_further():
    """Past gamma ~4 the explicit steps went unstable and the warp moved *less*
    (chelsea, seed 7: 1.79 px at 3, 0.70 at 10, 0.48 at 100)."""
    from pixmig_cl import warping
    from skimage import data, transform

    image = np.rint(transform.resize(data.chelsea(), (60, 90), anti_aliasing=True) * 255)
    image = image.astype(np.uint8)
    rows, cols = np.mgrid[0:60, 0:90]
    where = np.dstack([rows / 60.0, cols / 90.0, np.zeros((60, 90))]).astype(np.float32)
    labels = pixmig_cl.segment(image, segment_size=20)
    moves = []
    for strength in (2, 5, 10):  # (it saturates later: regions of 20 px can only shrink so far)
        moved = pixmig_cl.warp(image, seed=7, strength=strength, style="none", picture=where,
                               labels=labels, segment_size=20)
        moves.append(np.hypot((moved[..., 0] - where[..., 0]) * 60,
                              (moved[..., 1] - where[..., 1]) * 90)[5:-5, 5:-5].mean())
    assert all(a < b for a, b in zip(moves, moves[1:])), moves
    assert warping._substeps(1.8, 0.5, 0.3) == 1  # the default gamma 2: unchanged
    assert warping._substeps(90.0, 0.5, 0.3) == 7
    with pytest.raises(ValueError, match="strength must be a finite number from 0 to 100"):
        pixmig_cl.warp(image, seed=1, strength=101)


def test_the_thesis_strengths_move_as_far_as_a_converged_relaxation():
    """gamma 3-4 is what the thesis recommends; the stability limit taken as
    dt sqrt(4k) < 2 let it run unstable from 2.1 to 3.6, and it moved less than
    gamma 2.5 (chelsea, seed 11: 2.14 px at 3, 1.92 at 3.5; converged 2.49, 2.73)."""
    from skimage import data, transform

    image = np.rint(transform.resize(data.chelsea(), (100, 150), anti_aliasing=True) * 255)
    image = image.astype(np.uint8)
    rows, cols = np.mgrid[0:100, 0:150]
    where = np.dstack([rows / 100.0, cols / 150.0, np.zeros((100, 150))]).astype(np.float32)
    labels = pixmig_cl.segment(image, segment_size=25)

    def mean_move(strength, **relaxation):
        moved = pixmig_cl.warp(image, seed=11, strength=strength, style="none", picture=where,
                               labels=labels, segment_size=25, **relaxation)
        return np.hypot((moved[..., 0] - where[..., 0]) * 100,
                        (moved[..., 1] - where[..., 1]) * 150)[5:-5, 5:-5].mean()

    moves = []
    for strength in (2, 2.5, 3, 3.5):
        moves.append(mean_move(strength))
        converged = mean_move(strength, time_step=0.1, iterations=250)  # the same time
        assert abs(moves[-1] - converged) < 0.03 * converged, (strength, moves[-1], converged)
    assert all(a < b for a, b in zip(moves, moves[1:])), moves


def test_one_region_warns_that_nothing_moves():
    image = (np.random.default_rng(0).random((40, 50, 3)) * 255).astype(np.uint8)
    with pytest.warns(UserWarning, match="one region, so nothing moves; use a segment size"):
        out = pixmig_cl.warp(image, seed=1, segment_size=400, style="none")
    assert np.array_equal(out, image)


# ---- unbuckling: the binomial filter over the relaxed displacements ----

def _smoothed(rt, position, passes, spacing=1.0):
    rows, cols, _ = position.shape
    buffer = stages.smooth_displacement(rt, stages.to_device(rt, position.astype(np.float32)),
                                        rows, cols, spacing, passes)
    return stages.from_device(rt, buffer, position.shape, np.float32)


@pytest.mark.parametrize("rows, cols, spacing, passes", [
    (17, 23, 1.0, 1), (9, 40, 1.0, 2), (2, 2, 1.0, 1), (31, 5, 4.0, 3), (1, 12, 1.0, 1)])
def test_smooth_displacement_matches_the_reference(rt, rng, rows, cols, spacing, passes):
    home = stages.rest_positions(rows, cols, spacing)
    position = home + rng.uniform(-2, 2, home.shape).astype(np.float32)
    got = _smoothed(rt, position, passes, spacing)
    want = ref.smooth_displacement(position, spacing, passes)
    # float32 sums of a few terms of size ~ the coordinates (<= 160 px): a few ulps
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-5)


@pytest.mark.parametrize("rows, cols, spacing", [(16, 21, 1.0), (9, 12, 3.0)])
def test_smooth_displacement_of_structured_fields_matches_the_reference(rt, rows, cols,
                                                                        spacing):
    """Displacements shaped as the structured images (steps, disk, checker, ramp):
    the jumps and corners where the filter's borders and frame rules matter."""
    home = stages.rest_positions(rows, cols, spacing)
    for name, field in structured(rows, cols, 2).items():
        position = home + (1.5 * field - 0.4).astype(np.float32) * np.float32([1.0, -0.7])
        got = _smoothed(rt, position, 2, spacing)
        want = ref.smooth_displacement(position, spacing, 2)
        np.testing.assert_allclose(got, want, rtol=0, atol=2e-5, err_msg=name)


def test_smoothing_removes_the_zigzag_and_keeps_linear_fields(rt):
    rows, cols = 12, 16
    home = stages.rest_positions(rows, cols, 1.0)
    yy, xx = np.mgrid[:rows, :cols]
    # A uniform swelling about the centre (linear in the node index) stays as it is inside.
    swell = home + 0.2 * np.dstack([xx - 7.5, yy - 5.5]).astype(np.float32)
    swell[:, [0, -1], 0] = home[:, [0, -1], 0]
    swell[[0, -1], :, 1] = home[[0, -1], :, 1]
    got = _smoothed(rt, swell, 2)  # the frame's kink reaches one node further per round
    np.testing.assert_allclose(got[3:-3, 3:-3], swell[3:-3, 3:-3], atol=1e-5)
    # Node-scale buckling, alternate columns pushed up and down: one pass removes it.
    zigzag = home.copy()
    zigzag[1:-1, :, 1] += np.where(xx[1:-1] % 2 == 0, 0.4, -0.4)
    got = _smoothed(rt, zigzag, 1)
    np.testing.assert_allclose(got[:, 1:-1], home[:, 1:-1], atol=1e-5)
    assert np.array_equal(_smoothed(rt, home, 3), home)  # rest stays exactly at rest
    assert stages.smooth_displacement(rt, "buffer", rows, cols, 1.0, 0) == "buffer"


def _folded_fraction(position):
    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    a, b = position[:-1, :-1], position[:-1, 1:]
    c, d = position[1:, :-1], position[1:, 1:]
    return float(((cross(b - a, c - a) < 0) | (cross(d - b, c - b) < 0)).mean())


def test_the_default_warp_does_not_fold_the_lattice(rt):
    """Swelling regions hemmed in by their neighbours buckled (about 15 % of chelsea's
    quads folded over, texture shredded); the default unbuckles them."""
    from skimage import data
    from skimage.transform import resize

    photo = resize(data.chelsea(), (150, 225), anti_aliasing=True).astype(np.float32)
    labels = W.segment(photo, segment_size=40)
    buf = stages.to_device(rt, photo)
    home = stages.rest_positions(150, 225, 1.0)
    moves = {}
    for unbuckle in (0, W.WarpParams().unbuckle):
        params = W.WarpParams(unbuckle=unbuckle)
        position = stages.from_device(rt, W.warp_on_device(rt, buf, photo, labels, 7, params),
                                      (150, 225, 2), np.float32)
        moves[unbuckle] = (_folded_fraction(position),
                           float(np.linalg.norm(position - home, axis=-1).mean()))
    (raw_folded, raw_move), (folded, move) = moves[0], moves[W.WarpParams().unbuckle]
    assert raw_folded > 0.05  # the thesis's lattice as relaxed: the defect is real
    assert folded < 0.002
    assert move > 0.75 * raw_move and move > 1.0  # and the warp is still a warp


@pytest.mark.parametrize("style", ["none", "watercolor"])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_warped_transparent_pixels_keep_no_colour(dtype, style):
    """Review finding: alphas just above the float divide's threshold that the
    output type rounds to 0 kept their colour (up to 226 of 255 in 8-bit)."""
    from skimage.data import astronaut

    rng = np.random.default_rng(3)
    top = np.iinfo(dtype).max
    rgb = astronaut()[100:196, 150:246].astype(np.float64) / 255
    alpha = np.zeros((96, 96))
    alpha[:, 30:] = 1
    alpha[:, 28:34] = rng.integers(0, 3, (96, 6)) / 255      # codes 0-2 of 255
    for image in (np.dstack([rgb, alpha]), np.dstack([rgb[..., 0], alpha])):
        image = np.round(image * top).astype(dtype)
        out = pixmig_cl.warp(image, seed=7, style=style, segment_size=12)
        transparent = out[..., -1] == 0
        assert transparent.any() and not out[..., :-1][transparent].any()


def test_one_region_moves_nothing_as_the_warning_says():
    """Review finding: "one region, so nothing moves" while 24 % of a line
    drawing's pixels moved by up to 255: the squeezed lattice grew the
    smoothing's float rounding of its one rest length into motion."""
    lines = np.full((128, 128), 255, np.uint8)
    lines[::8] = 0
    lines[:, ::8] = 0
    for seed in (4, 5, 7):
        with pytest.warns(UserWarning, match="is one region, so nothing moves"):
            out = pixmig_cl.warp(lines, seed=seed, style="none", segment_size=200)
        np.testing.assert_array_equal(out, lines)


def test_float_alpha_stays_within_its_range():
    """Review finding: a float RGBA warp stored alpha 1.0000001."""
    rng = np.random.default_rng(5)
    image = rng.random((48, 64, 4)).astype(np.float32)
    image[..., 3] = np.where(rng.random((48, 64)) < 0.5, 1.0, rng.random((48, 64)))
    for seed in (2, 3, 5, 7):
        out = pixmig_cl.warp(image, seed=seed, style="none", segment_size=10)
        assert out[..., 3].min() >= 0 and out[..., 3].max() <= 1


def test_the_docstring_gives_the_steps_of_the_strengths():
    """Rest lengths reach x_min + 2 x_d, so k_max is 0.9 gamma: 2 steps from 2.1 (the
    thesis's 3-4 included: the help once said "above about 4") to 8.5, 7 at 100."""
    steps = {g: W._substeps(0.9 * g, W.WarpParams().time_step, W.WarpParams().damping)
             for g in (2.0, 2.1, 3, 4, 8.5, 9, 100)}
    assert steps == {2.0: 1, 2.1: 2, 3: 2, 4: 2, 8.5: 2, 9: 3, 100: 7}
    assert ("2 steps an iteration from 2.1 to 8.5, the thesis's 3-4 included, 7 at 100"
            in " ".join(W.warp.__doc__.split()))
