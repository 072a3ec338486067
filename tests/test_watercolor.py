"""kernels/watercolor.cl and pixmig_cl.painterly against the float64 reference."""

import warnings

import numpy as np
import pytest
from scipy import ndimage as ndi

from pixmig_cl import stages
from pixmig_cl import painterly as wc

from .patterns import SHAPES, random_image, structured, upload
from .reference import watercolor as ref

# Morphology only moves values around (min and max are exact): equality.
# Noise: float32 lerps of 24-bit lattice values, errors ~1e-7; 1e-5 is margin.
TOL_NOISE = 1e-5
# Density: one float32 Sobel, sqrt and a few products of values <= ~2.
TOL_DENSITY = 1e-5

# Wide shapes run the kernels' vector path (16 floats a work-item) between
# the scalar edge paths; narrow ones are scalar only.
MORPH_SHAPES = [(1, 1), (2, 7), (7, 2), (1, 6), (5, 1), (3, 5), (13, 17), (24, 19), (6, 45),
                (3, 100)]
SIZES = [1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 15]


def download(rt, buf, shape):
    return stages.from_device(rt, buf, shape, np.float32)


def device_close_open(rt, colour, size):
    rows, cols, channels = colour.shape
    buf = wc.close_open(rt, upload(rt, colour), rows, cols, channels, size)
    return download(rt, buf, colour.shape)


def device_density(rt, colour, **options):
    rows, cols, channels = colour.shape
    buf = wc.pigment_density(rt, upload(rt, colour), rows, cols, channels, **options)
    return download(rt, buf, colour.shape).astype(np.float64)


@pytest.mark.parametrize("size", range(1, wc.MAX_SIZE + 1))
def test_footprint_is_the_disc(size):
    disc = wc.footprint(size)
    assert disc.shape == (size, size) and disc.dtype == bool
    np.testing.assert_array_equal(disc, ref.footprint(size))  # size 2: the 2x2 block
    # A disc: symmetric about its centre pixel (even sizes from 4: row and column 0
    # stay empty), and each row one run (what the kernels' spans need).
    core = disc if size % 2 or size == 2 else disc[1:, 1:]
    assert core.sum() == disc.sum()
    for view in (core[::-1], core[:, ::-1], core.T):
        np.testing.assert_array_equal(view, core)
    for line in disc[disc.any(axis=1)]:
        assert np.all(np.diff(np.flatnonzero(line)) == 1)


def test_footprint_small_sizes():
    def rows(size):
        return list(wc.footprint(size).sum(axis=1))

    assert rows(1) == [1]
    assert rows(3) == [1, 3, 1]
    assert rows(5) == [1, 3, 5, 3, 1]
    assert rows(7) == [1, 5, 5, 7, 5, 5, 1]
    assert rows(2) == [2, 2]
    assert rows(4) == [0, 3, 3, 3]  # the 3x3 square
    assert rows(6) == [0, 3, 5, 5, 5, 3]
    assert rows(8) == [0, 3, 5, 7, 7, 7, 5, 3]
    counts = [int(wc.footprint(size).sum()) for size in range(1, 10)]
    assert counts == [1, 4, 5, 9, 13, 21, 29, 37, 49]


def _offsets(size):
    disc = wc.footprint(size)
    return {(i - size // 2, j - size // 2) for i, j in np.argwhere(disc)}


def test_each_size_holds_the_one_below_and_filters_at_least_as_much():
    """Size 4 once kept 2-px lines that 3 erased (it was size 2's block), and then
    erased 5-px dots that 5 keeps (a 12-px disc not inside size 5's): the discs
    must nest, and so must what they erase."""
    for size in range(4, wc.MAX_SIZE + 1):
        assert _offsets(size - 1) <= _offsets(size), size
    field = np.zeros((40, 40, 1))
    kept = {}
    for width in range(1, 10):
        dot = field.copy()
        dot[20 - width // 2:20 - width // 2 + width, 20 - width // 2:20 - width // 2 + width] \
            = ref.footprint(width)[..., None] if width != 2 else 1.0
        line = field.copy()
        line[:, 20:20 + width] = 1.0
        for name, feature in ((f"dot {width}", dot), (f"line {width}", line)):
            kept[name] = [bool(ref.close_open(feature, size).max() > 0.5)
                          for size in range(3, 10)]
    for name, by_size in kept.items():  # kept by a size: kept by every smaller one
        assert by_size == sorted(by_size, reverse=True), (name, by_size)


@pytest.mark.parametrize("size", list(range(1, 10)) + [16, 31, wc.MAX_SIZE])
def test_spans_are_scipys_offsets(size):
    # Output p sees input c exactly when c - p is an offset of the erosion,
    # and when p - c is one for the dilation (the reflected footprint).
    n = 2 * size + 1
    c = (size, size)
    impulse = np.zeros((n, n))
    impulse[c] = 1
    disc = wc.footprint(size)
    eroded = np.argwhere(ndi.grey_erosion(1 - impulse, footprint=disc, mode="nearest") == 0)
    dilated = np.argwhere(ndi.grey_dilation(impulse, footprint=disc, mode="nearest") == 1)
    first_dy, runs = wc.spans(size)
    offsets = {(first_dy + k, dx) for k, (lo, hi) in enumerate(runs) for dx in range(lo, hi + 1)}
    assert (0, 0) in offsets and len(offsets) == disc.sum()
    assert {(c[0] - p, c[1] - q) for p, q in eroded} == offsets
    assert {(p - c[0], q - c[1]) for p, q in dilated} == offsets


def test_block_width():
    # No block pass for small discs; blocks for large ones, never wider than a run.
    assert [wc.block_width(size) for size in range(1, 7)] == [1] * 6
    for size in range(7, wc.MAX_SIZE + 1):
        _, runs = wc.spans(size)
        assert 2 <= wc.block_width(size) <= (runs[:, 1] - runs[:, 0]).max() + 1, size


@pytest.mark.parametrize("channels", [1, 3])
def test_erosion_dilation_exact(rt, rng, channels):
    # Every block width gives the same result; each is checked against scipy.
    for rows, cols in [(1, 1), (2, 7), (13, 17), (9, 60)]:
        colour = random_image(rng, rows, cols, channels)
        for size in (2, 3, 4, 7, 8, 15):
            for take_max in (False, True):
                want = ref.grey_filter(colour, size, take_max)
                for block in sorted({1, 2, 3, size}) + [None]:
                    buf = wc.grey_filter(rt, upload(rt, colour), rows, cols, channels, size,
                                         take_max, block=block)
                    np.testing.assert_array_equal(
                        download(rt, buf, colour.shape), want,
                        err_msg=f"{(rows, cols)} size {size} max {take_max} block {block}")


def test_banded_passes_give_the_same_output(rt, rng, monkeypatch):
    """On a GPU the passes launch in bands of rows (display watchdogs): bit for bit
    one launch, the block pass's included."""
    colour = random_image(rng, 37, 70, 3)
    for size in (5, 15):  # no block pass, then one
        whole = device_close_open(rt, colour, size)
        with monkeypatch.context() as patch:
            patch.setattr(stages, "band_work", lambda rt: 1)  # one work-group row a launch
            launches = []
            real = stages.enqueue_in_bands
            patch.setattr(stages, "enqueue_in_bands",
                          lambda rt, kernel, grid, *rest, **kw: launches.append(grid) or
                          real(rt, kernel, grid, *rest, **kw))
            banded = device_close_open(rt, colour, size)
        assert launches, "the passes did not go through enqueue_in_bands"
        np.testing.assert_array_equal(banded, whole)
        np.testing.assert_array_equal(banded, ref.close_open(colour, size))


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_close_open_random_exact(rt, rng, channels):
    for shape in MORPH_SHAPES:
        colour = random_image(rng, *shape, channels)
        for size in SIZES:
            np.testing.assert_array_equal(device_close_open(rt, colour, size),
                                          ref.close_open(colour, size),
                                          err_msg=f"{shape} size {size}")


@pytest.mark.parametrize("channels", [1, 3])
def test_close_open_structured_exact(rt, channels):
    for shape in SHAPES + [(16, 16), (20, 41)]:
        for name, colour in structured(*shape, channels).items():
            for size in (2, 3, 4, 5, 8):
                np.testing.assert_array_equal(device_close_open(rt, colour, size),
                                              ref.close_open(colour, size),
                                              err_msg=f"{name} {shape} size {size}")


@pytest.mark.parametrize("channels", [1, 3])
def test_close_open_large_discs_exact(rt, rng, channels):
    colour = random_image(rng, 40, 150, channels)
    for size in (21, 32, wc.MAX_SIZE):
        np.testing.assert_array_equal(device_close_open(rt, colour, size),
                                      ref.close_open(colour, size), err_msg=f"size {size}")


def test_close_open_window_larger_than_image(rt, rng):
    colour = random_image(rng, 5, 9, 2)
    for size in (wc.MAX_SIZE, wc.MAX_SIZE - 1):
        np.testing.assert_array_equal(device_close_open(rt, colour, size),
                                      ref.close_open(colour, size))


def test_disc_is_not_a_square(rt):
    # Opening a bright 5x5 block with the size-5 disc leaves the disc: the
    # corners go, where the old 5x5 square kept the block whole.
    colour = np.zeros((15, 15, 1), np.float32)
    colour[5:10, 5:10] = 1.0
    got = device_close_open(rt, colour, 5)[..., 0]
    np.testing.assert_array_equal(got, ref.close_open(colour, 5)[..., 0])
    assert got[7, 7] == 1 and got[5, 5] == 0 and got[5, 7] == 1


def test_close_open_reads_only_its_input(rt, rng):
    colour = random_image(rng, 9, 6, 3)
    buf = upload(rt, colour)
    wc.watercolor_on_device(rt, buf, 9, 6, 3, size=4, full=True)
    np.testing.assert_array_equal(download(rt, buf, colour.shape), colour)


def device_noise(rt, rows, cols, seed):
    paper, turbulence = wc.noise_fields(rt, rows, cols, seed)
    return download(rt, paper, (rows, cols)), download(rt, turbulence, (rows, cols))


@pytest.mark.parametrize("seed", [0, 1, 2**32 - 1])
def test_noise_matches_reference(rt, seed):
    rows, cols = 70, 131   # crosses the 64-px turbulence cells, odd width
    paper, turbulence = device_noise(rt, rows, cols, seed)
    np.testing.assert_allclose(paper, ref.paper(rows, cols, seed), rtol=0, atol=TOL_NOISE)
    np.testing.assert_allclose(turbulence, ref.turbulence(rows, cols, seed), rtol=0,
                               atol=TOL_NOISE)


def test_noise_centres_are_the_fields_means(rt):
    # The density term subtracts these; 4 Mpx of each field lands within 0.01
    # (the 64-px turbulence cells make the mean of one field vary by ~0.005).
    fields = [device_noise(rt, 1024, 1024, seed) for seed in range(4)]
    assert abs(np.mean([p.mean() for p, _ in fields]) - ref.PAPER_MEAN) < 0.005
    assert abs(np.mean([t.mean() for _, t in fields]) - ref.TURBULENCE_MEAN) < 0.01


def test_noise_deterministic_and_seeded(rt):
    first = device_noise(rt, 48, 80, 7)
    again = device_noise(rt, 48, 80, 7)
    other = device_noise(rt, 48, 80, 8)
    for field, same, different in zip(first, again, other):
        assert np.array_equal(field, same)               # bit-identical
        assert np.mean(np.abs(field - different)) > 0.02
        assert field.min() >= 0 and field.max() <= 1
        assert field.std() > 0.02                        # a texture, not a constant
    # The field at a pixel does not depend on the image size.
    small = device_noise(rt, 20, 33, 7)
    for field, part in zip(first, small):
        assert np.array_equal(field[:20, :33], part)


DENSITY_OPTIONS = [
    dict(paper=0.25, turbulence=0.35, edges=0.6, seed=0),
    dict(paper=1.5, turbulence=0.0, edges=2.0, seed=12345),
    dict(paper=0.0, turbulence=1.0, edges=0.0, seed=2**32 - 1),
]


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_density_matches_reference(rt, rng, channels):
    images = [random_image(rng, 37, 70, channels), random_image(rng, 1, 1, channels),
              random_image(rng, 2, 7, channels)]
    images += list(structured(16, 21, channels).values())
    for options in DENSITY_OPTIONS:
        for colour in images:
            want = ref.density(colour, options["paper"], options["turbulence"],
                               options["edges"], options["seed"])
            np.testing.assert_allclose(device_density(rt, colour, **options), want,
                                       rtol=0, atol=TOL_DENSITY,
                                       err_msg=f"{colour.shape} {options}")


@pytest.mark.parametrize("channels", [2, 4])
def test_density_leaves_alpha(rt, rng, channels):
    colour = random_image(rng, 19, 23, channels)
    got = device_density(rt, colour, paper=2.0, turbulence=2.0, edges=2.0, seed=3)
    np.testing.assert_array_equal(got[..., -1], colour[..., -1])
    assert not np.array_equal(got[..., 0], colour[..., 0])


def test_density_with_zero_strengths_is_identity(rt, rng):
    colour = random_image(rng, 17, 29, 3)
    got = device_density(rt, colour, paper=0.0, turbulence=0.0, edges=0.0, seed=5)
    np.testing.assert_array_equal(got, colour)


def test_edge_term_of_a_full_step_is_one(rt):
    # Mid grey on the left, black/white step on the right: only the edge darkens.
    colour = np.zeros((6, 8, 1), np.float32)
    colour[:, 4:] = 1.0
    colour[:, :2] = 0.5
    np.testing.assert_allclose(ref.edge(colour)[:, 3:5], 1.0)
    got = device_density(rt, colour, paper=0.0, turbulence=0.0, edges=1.0, seed=0)
    np.testing.assert_allclose(got, ref.density(colour, 0, 0, 1, 0), atol=TOL_DENSITY)


@pytest.mark.parametrize("channels", [1, 4])
def test_full_pipeline_matches_reference(rt, rng, channels):
    colour = random_image(rng, 40, 53, channels)
    rows, cols, _ = colour.shape
    for size in (3, 4):
        buf = wc.watercolor_on_device(rt, upload(rt, colour), rows, cols, channels,
                                      size=size, full=True, seed=11)
        np.testing.assert_allclose(download(rt, buf, colour.shape),
                                   ref.watercolor(colour, size, True, seed=11),
                                   rtol=0, atol=TOL_DENSITY)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_full_keeps_the_mean_of_mid_grey(seed):
    # Paper and turbulence, centred at their means, darken as much as they
    # lighten: a flat mid grey (no edges) keeps its mean within 1% (seeds
    # 0-3 move it by 0.1-0.2%; centring turbulence at 1/2 lightened 2.3-2.7%).
    image = np.full((512, 512, 3), 128, np.uint8)
    out = wc.watercolor(image, full=True, edges=0, seed=seed)
    assert out.std() > 0.5                                # the noise is there
    assert abs(out.mean() / image.mean() - 1) < 0.01
    grey = np.full((512, 512), 0.5, np.float32)
    assert abs(wc.watercolor(grey, full=True, edges=0, seed=seed).mean() / 0.5 - 1) < 0.01


def test_zero_strengths_equal_the_plain_filter(rng):
    image = (rng.random((21, 30, 3)) * 255).astype(np.uint8)
    plain = wc.watercolor(image, size=4)
    assert np.array_equal(wc.watercolor(image, size=4, full=True, paper=0, turbulence=0,
                                        edges=0), plain)
    assert not np.array_equal(wc.watercolor(image, size=4, full=True), plain)


@pytest.mark.parametrize("channels", [None, 2, 3, 4])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
def test_public_api_keeps_dtype_and_shape(rng, channels, dtype):
    shape = (23, 31) if channels is None else (23, 31, channels)
    if np.issubdtype(dtype, np.integer):
        image = rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)
    else:
        image = rng.random(shape).astype(dtype)
    if channels in (2, 4):  # nothing hidden: transparency has its own test below
        image[..., -1] = np.maximum(image[..., -1], np.finfo(np.float32).tiny
                                    if dtype in (np.float32, np.float64) else 1)
    out = wc.watercolor(image, size=5)
    assert out.shape == image.shape and out.dtype == image.dtype
    # Min and max pick existing samples, so images round-trip exactly (float64
    # goes through float32 on the device).
    planes = image if channels else image[:, :, None]
    if dtype == np.float64:
        planes = planes.astype(np.float32).astype(np.float64)
    want = ref.close_open(planes, 5)
    np.testing.assert_array_equal(out if channels else out[:, :, None], want)
    full = wc.watercolor(image, size=5, full=True, seed=2)
    assert full.shape == image.shape and full.dtype == image.dtype
    if np.issubdtype(dtype, np.integer):
        top = np.iinfo(dtype).max
        want_full = ref.watercolor(planes / top, 5, True, seed=2)
        # Float32 on the device vs float64 here may round a half the other way.
        got = (full if channels else full[:, :, None]).astype(np.int64)
        assert np.abs(got - np.rint(want_full * top)).max() <= 1


def test_size_one_is_identity(rng):
    image = rng.random((9, 11, 3)).astype(np.float32)
    np.testing.assert_array_equal(wc.watercolor(image, size=1), image)


def test_floats_outside_unit_range_are_not_clipped_by_the_filter(rng):
    image = (rng.random((12, 14)) * 3 - 1).astype(np.float32)
    np.testing.assert_array_equal(wc.watercolor(image, size=3),
                                  ref.close_open(image[:, :, None], 3)[:, :, 0])


@pytest.mark.parametrize("kwargs, match", [
    (dict(size=0), "size must be a whole number from 1 to 63"),
    (dict(size=64), "size must be a whole number from 1 to 63"),
    (dict(size=2.5), "size must be a whole number"),
    (dict(size=True), "size must be a whole number"),
    (dict(paper=-0.1), "paper must be a finite number >= 0"),
    (dict(turbulence=float("nan")), "turbulence must be a finite number >= 0"),
    (dict(edges=float("inf")), "edges must be a finite number >= 0"),
    (dict(seed=-1), "seed must be an integer between 0 and 2\\*\\*32 - 1"),
    (dict(seed=2**32), "seed must be an integer"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        wc.watercolor(np.zeros((4, 4), np.uint8), **kwargs)


def test_bad_image():
    with pytest.raises(ValueError, match="image must have shape"):
        wc.watercolor(np.zeros((4, 4, 5), np.uint8))


@pytest.mark.parametrize("full", [False, True])
def test_hidden_colour_does_not_show(rng, full):
    """The same opaque picture over transparent black or white: `--full` once
    differed in 232 opaque pixels, by up to 11/255."""
    rows, cols = np.mgrid[0:40, 0:48]
    shape = ((rows - 20) ** 2 + (cols - 24) ** 2 < 12 ** 2) | ((cols - 5) % 9 < 2) & (rows > 30)
    image = np.zeros((40, 48, 4), np.uint8)
    image[shape] = (200, 30, 40, 255)
    white = image.copy()
    white[~shape, :3] = 255
    seed = {"seed": 4} if full else {}  # the plain filter has no seed (refused)
    np.testing.assert_array_equal(wc.watercolor(image, full=full, **seed),
                                  wc.watercolor(white, full=full, **seed))


@pytest.mark.parametrize("full", [False, True])
def test_a_transparent_area_acts_as_the_image_edge(rng, full):
    """A picture beside a transparent area is filtered as if the area were not
    there: colour 0 under alpha 0 once darkened the visible rim (by up to
    101/255 on chelsea), in `watercolor` and in the warp's filter."""
    picture = rng.integers(0, 256, (20, 24, 3), dtype=np.uint8)
    image = np.zeros((20, 40, 4), np.uint8)
    image[:, :24, :3], image[:, :24, 3] = picture, 255
    seed = {"seed": 3} if full else {}
    want = wc.watercolor(picture, size=5, full=full, **seed)
    got = wc.watercolor(image, size=5, full=full, **seed)
    np.testing.assert_array_equal(got[:, :24, :3], want)
    assert (got[:, :24, 3] == 255).all() and (got[:, 24:] == 0).all()
    style = "watercolor-full" if full else "watercolor"
    from pixmig_cl import warp

    warped = warp(image, seed=3, strength=0, style=style, segment_size=10)
    np.testing.assert_array_equal(warped[:, :24, :3], want)


def test_erasing_line_art_warns_and_photographs_do_not():
    from skimage import data

    drawing = np.full((80, 80), 1.0, np.float32)
    drawing[::10, :] = 0  # 1 px lines: a closing with any disc wider than 1 px fills them
    with pytest.warns(UserWarning, match=r"size-3 filter erased thin features \(1[0-9]\.\d %"):
        result = wc.watercolor(drawing, size=3)
    assert result.min() == 1.0  # erased indeed
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wc.watercolor(drawing, size=1)  # the identity erases nothing
        wc.watercolor(data.chelsea(), size=5)  # a photograph: 0.00 % moved by over 0.5
        # The threshold is 1 % of the pixels moved by over half the picture's
        # contrast (1st to 99th percentile); one line of 80 is 1.25 %.
        ramp = np.tile(np.linspace(0, 1, 80, dtype=np.float32), (80, 1))
        ramp[40, :] = np.maximum(ramp[40, :] - 0.4, 0)  # moved by 0.4 of a contrast of 1
        wc.watercolor(ramp, size=3)
    one_line = np.ones((80, 80), np.float32)
    one_line[40, :] = 0.6  # a faint line is all of its picture's contrast: erased
    with pytest.warns(UserWarning, match=r"\(1\.2 % of the pixels moved by over half the "
                                         r"picture's contrast"):
        wc.watercolor(one_line, size=3)
    pencil = np.full((256, 256), 255, np.uint8)       # mid-grey lines on white
    pencil[:, 10::16], pencil[10::16, :] = 140, 140
    with pytest.warns(UserWarning, match=r"erased thin features \(1[0-9]\.\d %"):
        wc.watercolor(pencil)


@pytest.mark.parametrize("shape, threshold", [
    ((37, 29, 3), 0.5), ((5, 200, 4), 0.5), ((1, 1, 1), 0.5), ((64, 128, 2), 0.5),
    ((20, 70, 3), 2.0)])
def test_erased_fraction_matches_a_host_count(rt, rng, shape, threshold):
    # Column blocks of 64: one partial, several whole and partial, exactly two.
    before = rng.uniform(0, 1, shape).astype(np.float32)
    steps = np.array([0, 0.3, 0.5, 0.51, -0.7]) * (threshold / 0.5)
    after = before + rng.choice(steps, size=shape).astype(np.float32)
    # The device's difference is float32, correctly rounded: so is this one, since
    # the threshold decides exact ties (a step of 0.5 rounds to 0.5 or just past it).
    moved = np.abs(after - before) > np.float32(threshold)
    expected = np.mean(moved.any(axis=2))
    measured = wc.erased_fraction(rt, stages.to_device(rt, before), stages.to_device(rt, after),
                                  *shape, threshold)
    assert measured == pytest.approx(expected, abs=1e-12)
    if shape[0] * shape[1] > 1:
        assert 0.2 < measured < 0.95  # a test with something to count


@pytest.mark.parametrize("channels", [1, 3])
def test_erased_fraction_of_structured_images_matches_a_host_count(rt, channels):
    """Steps, a disk, a checker and thin lines, closed then opened as the
    filter does: the device counts what a host count of the same planes does."""
    rows, cols = 40, 70
    images = structured(rows, cols, channels)
    lines = np.ones((rows, cols, channels), np.float32)
    lines[::6] = 0.0                                   # one-pixel dark lines
    images["lines"] = lines
    for name, before in images.items():
        after = ndi.grey_opening(ndi.grey_closing(before, size=(3, 3, 1)), size=(3, 3, 1))
        moved = np.abs(after - before) > np.float32(0.5)
        measured = wc.erased_fraction(rt, stages.to_device(rt, before),
                                      stages.to_device(rt, after), rows, cols, channels, 0.5)
        assert measured == pytest.approx(np.mean(moved.any(axis=2)), abs=1e-12), name
        if name in ("lines", "checker"):
            assert measured > 0.1, name  # the filter erases these: a count that can fail


def test_floats_beyond_0_1_are_measured_against_their_own_range():
    """An HDR photo (0-4) is not line art: the threshold is half its range."""
    from skimage import data

    hdr = data.chelsea().astype(np.float32) / 64.0  # 0-4, a photograph
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wc.watercolor(hdr)
    drawing = np.full((80, 80), 4.0, np.float32)
    drawing[::10, :] = 0  # line art on the same scale still warns
    with pytest.warns(UserWarning, match="erased thin features"):
        wc.watercolor(drawing, size=3)


def test_the_erased_lines_warning_points_at_the_callers_line():
    import pixmig_cl

    drawing = np.full((40, 40), 1.0, np.float32)
    drawing[::8, :] = 0
    for call in (lambda: wc.watercolor(drawing, size=3),
                 lambda: pixmig_cl.warp(drawing, seed=1, segment_size=10, iterations=2)):
        with pytest.warns(UserWarning, match="erased thin features") as got:
            call()
        assert [w.filename for w in got if "erased" in str(w.message)] == [__file__]


def test_hidden_colour_does_not_change_the_erased_warning():
    """Line art under alpha 0 everywhere once warned (no sources: it went through
    the filter as is), and hidden float colour 3 once widened `value_range` so
    that visible line art no longer warned."""
    hidden = np.zeros((40, 40, 4), np.uint8)
    hidden[::4, :, :3] = 255
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wc.watercolor(hidden, size=5)
    image = np.zeros((40, 40, 4), np.float32)
    image[:, :20, 3] = 1
    image[::4, :20, :3] = 1
    bright = image.copy()
    bright[:, 20:, :3] = 3
    for picture in (image, bright):
        with pytest.warns(UserWarning, match="erased thin features"):
            wc.watercolor(picture, size=5)


def test_a_transparent_margin_does_not_change_the_erased_fraction():
    """The erased-lines fraction counts the visible pixels only: line art alone and on
    a wide transparent canvas give the same figure (the canvas's hidden pixels, copies
    of visible ones, once took it from 54 % to 4.5 %)."""
    import re
    import warnings

    art = np.zeros((40, 40, 4), np.uint8)
    art[..., 3] = 255
    art[::4, :, :3] = 255                       # white lines every 4 rows
    canvas = np.zeros((120, 120, 4), np.uint8)
    canvas[40:80, 40:80] = art

    def percent(image):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            wc.watercolor(image, size=5)
        found = [re.search(r"\(([0-9.]+) % of the pixels", str(w.message)) for w in caught]
        return [float(m.group(1)) for m in found if m]

    alone, framed = percent(art), percent(canvas)
    assert alone and alone[0] > 10 and len(framed) == 1
    # Within a point: only the rectangle's corners differ, whose alpha the opening
    # rounds off (the alpha goes through the morphology too).
    assert abs(framed[0] - alone[0]) < 1.0, (framed, alone)


@pytest.mark.parametrize("channels", [1, 3])
def test_the_edge_term_saturates_at_one(rt, channels):
    """edge = min(|Sobel(luminance)| / 4, 1): at a mid-grey pixel on the inner corner of
    a bright quadrant the Sobel response is (3, 3), |G| / 4 = 3 sqrt(2) / 4 ~ 1.06, so
    the edge term is clipped to 1 and, with edge strength 1 alone, v = 0.5 becomes
    0.5 - (0.5 - 0.25) * 1 = 0.25 (1.06 unclipped would give ~0.235).  Bright and dark
    pixels (v = 0 or 1) never change, whatever the excess."""
    rows, cols, k = 8, 9, 4
    grey = np.zeros((rows, cols), np.float32)
    grey[k:, k:] = 1.0
    grey[k, k] = 0.5          # the Sobel stencil does not read the centre pixel
    colour = np.repeat(grey[..., None], channels, axis=2)   # grey: luminance = value
    got = device_density(rt, colour, paper=0.0, turbulence=0.0, edges=1.0, seed=0)
    want = ref.density(colour, 0.0, 0.0, 1.0, 0)
    assert ref.edge(colour)[k, k] == 1.0            # the reference clips it
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL_DENSITY)
    np.testing.assert_allclose(got[k, k], 0.25, rtol=0, atol=TOL_DENSITY)
    binary = grey != 0.5
    np.testing.assert_array_equal(got[binary], colour[binary])


def test_the_full_filter_says_it_clips_a_float_picture_beyond_0_1():
    from pixmig_cl import warp

    hdr = np.linspace(-0.5, 2.8, 48 * 48 * 3, dtype=np.float32).reshape(48, 48, 3)
    with pytest.warns(UserWarning, match=r"watercolor: the full watercolor's pigment model "
                                         r"clips colours to 0-1, and this float picture "
                                         r"holds -0\.5 to 2\.8"):
        clipped = wc.watercolor(hdr, full=True)
    assert clipped.min() >= 0 and clipped.max() <= 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kept = wc.watercolor(hdr)                        # the plain filter keeps the range
        wc.watercolor(np.clip(hdr, 0, 1), full=True)     # within 0-1: nothing to say
    assert kept.max() > 2
    with pytest.warns(UserWarning, match=r"warp: the full watercolor's pigment model clips"):
        warp(hdr, seed=1, segment_size=12, style="watercolor-full")


def test_picture_contrast_reads_ink_against_paper_on_the_visible_pixels():
    pencil = np.full((64, 64, 1), 1.0)
    pencil[::8] = 0.55                                   # 12.5 % of the rows: ink
    assert wc.picture_contrast(pencil) == pytest.approx(0.45)
    cut_out = np.zeros((64, 64, 4))
    cut_out[:32, :, :3], cut_out[:32, :, 3] = 0.5, 1.0   # grey, half of it hidden
    cut_out[32:, :, :3] = 1.0                            # white, but transparent
    assert wc.picture_contrast(cut_out) == 0
