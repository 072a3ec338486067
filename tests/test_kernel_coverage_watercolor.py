"""kernels/watercolor.cl morphology (min_blocks, max_blocks, erode_pass, dilate_pass)
against a plain NumPy float64 reference.

The existing tests (tests/test_watercolor.py) take scipy.ndimage as the
reference; this file adds one written out here, so a change in scipy's
conventions cannot hide a kernel change, plus structured inputs for the single
erosion and dilation passes (before, only random ones) and analytic cases.

Spec (pixmig_cl.painterly.footprint / spans): the footprint of diameter n holds
pixel (i, j) when (i - n // 2)^2 + (j - n // 2)^2 <= floor((n - 1)^2 / 4), but
n = 2 is the 2x2 block (and 4 is the 3x3 square in a 4x4 array); element (i, j) is the
offset o = (i - n // 2, j - n // 2).  Erosion: out(p) = min over o of in(p + o);
dilation: out(p) = max over o of in(p - o); indices outside the image are
clamped (edge replication).  closing = erosion(dilation), opening =
dilation(erosion); the filter is opening(closing(x)).

Tolerance: exact.  Min and max pick one of the input values, so float32
kernel output and the float64 reference of float32 data agree bit for bit.
"""

import numpy as np
import pytest

from pixmig_cl import painterly as wc
from pixmig_cl import stages

from .patterns import random_image, structured, upload

SHAPES = [(1, 1), (7, 2), (13, 17), (5, 60)]
SIZES = [2, 3, 4, 8, 15]      # 8 and up use the block passes (min/max_blocks)
PATTERNS = ("vstep", "diagstep", "disk", "checker", "ramp")


def plain_offsets(size):
    offsets = []
    for i in range(size):
        for j in range(size):
            dy, dx = i - size // 2, j - size // 2
            if size == 2 or dy * dy + dx * dx <= (size - 1) ** 2 // 4:
                offsets.append((i - size // 2, j - size // 2))
    return offsets


def plain_morph(image, size, take_max):
    """Erosion (take_max False) or dilation of a (rows, cols, channels) image, float64."""
    image = np.asarray(image, np.float64)
    rows, cols, _ = image.shape
    sign = -1 if take_max else 1
    out = np.full(image.shape, -np.inf if take_max else np.inf)
    for dy, dx in plain_offsets(size):
        r = np.clip(np.arange(rows) + sign * dy, 0, rows - 1)
        c = np.clip(np.arange(cols) + sign * dx, 0, cols - 1)
        shifted = image[r][:, c]
        out = np.maximum(out, shifted) if take_max else np.minimum(out, shifted)
    return out


def plain_close_open(image, size):
    closed = plain_morph(plain_morph(image, size, True), size, False)
    return plain_morph(plain_morph(closed, size, False), size, True)


def device_filter(rt, colour, size, take_max, block=None):
    rows, cols, channels = colour.shape
    buf = wc.grey_filter(rt, upload(rt, colour), rows, cols, channels, size, take_max,
                         block=block)
    return stages.from_device(rt, buf, colour.shape, np.float32)


def device_close_open(rt, colour, size):
    rows, cols, channels = colour.shape
    buf = wc.close_open(rt, upload(rt, colour), rows, cols, channels, size)
    return stages.from_device(rt, buf, colour.shape, np.float32)


def test_plain_offsets_are_the_documented_footprint():
    # Hand-written: 3 is a plus, 2 the 2x2 block at offsets -1..0.
    assert sorted(plain_offsets(3)) == [(-1, 0), (0, -1), (0, 0), (0, 1), (1, 0)]
    assert sorted(plain_offsets(2)) == [(-1, -1), (-1, 0), (0, -1), (0, 0)]
    assert len(plain_offsets(5)) == 1 + 3 + 5 + 3 + 1
    assert sorted(plain_offsets(4)) == [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
    for size in SIZES:
        disc = wc.footprint(size)
        assert len(plain_offsets(size)) == int(disc.sum())


@pytest.mark.parametrize("channels", [1, 3])
def test_erode_dilate_random_and_structured(rt, rng, channels):
    """Single passes, every block width the passes support, against the plain reference."""
    for shape in SHAPES:
        patterns = structured(*shape, channels)
        images = {"random": random_image(rng, *shape, channels),
                  **{name: patterns[name] for name in PATTERNS}}
        for name, colour in images.items():
            for size in SIZES:
                for take_max in (False, True):
                    want = plain_morph(colour, size, take_max)
                    blocks = [None] if name != "random" else [None, 2]
                    for block in blocks:
                        got = device_filter(rt, colour, size, take_max, block)
                        np.testing.assert_array_equal(
                            got, want, err_msg=f"{name} {shape} size {size} "
                                               f"max {take_max} block {block}")


@pytest.mark.parametrize("channels", [1, 4])
def test_close_open_random_and_structured(rt, rng, channels):
    for shape in [(13, 17), (6, 45)]:
        images = {"random": random_image(rng, *shape, channels),
                  **structured(*shape, channels)}
        for name, colour in images.items():
            for size in (2, 3, 4, 8):
                np.testing.assert_array_equal(device_close_open(rt, colour, size),
                                              plain_close_open(colour, size),
                                              err_msg=f"{name} {shape} size {size}")


def test_impulse_responses_by_hand(rt):
    """Dilating a bright impulse draws the reflected footprint, eroding a dark one the
    footprint itself; for the even 2x2 element the two land on opposite sides."""
    rows, cols = 9, 11
    bright = np.zeros((rows, cols, 1), np.float32)
    bright[4, 5] = 1.0
    dark = 1.0 - bright
    # Size 3: a plus centred on the impulse, either way.
    plus = np.zeros((rows, cols), bool)
    plus[4, 4:7] = True
    plus[3:6, 5] = True
    np.testing.assert_array_equal(device_filter(rt, bright, 3, True)[..., 0] == 1, plus)
    np.testing.assert_array_equal(device_filter(rt, dark, 3, False)[..., 0] == 0, plus)
    # Size 2, offsets o in {-1, 0}^2.  Dilation out(p) = max in(p - o) sees the
    # impulse c where p = c + o: rows 3-4, cols 4-5; erosion out(p) = min in(p + o)
    # where p = c - o: rows 4-5, cols 5-6.
    grown = np.zeros((rows, cols), bool)
    grown[3:5, 4:6] = True
    shrunk = np.zeros((rows, cols), bool)
    shrunk[4:6, 5:7] = True
    np.testing.assert_array_equal(device_filter(rt, bright, 2, True)[..., 0] == 1, grown)
    np.testing.assert_array_equal(device_filter(rt, dark, 2, False)[..., 0] == 0, shrunk)


def test_ramp_erosion_is_a_shift(rt):
    """A ramp rising along x: erosion by the disc of radius k takes the value k columns
    to the left (clamped at the border), dilation the one k to the right."""
    rows, cols, size = 6, 70, 9          # radius 4; wide: the vector path runs too
    k = (size - 1) // 2
    ramp = np.tile((np.arange(cols, dtype=np.float32) / 64)[None, :, None], (rows, 1, 1))
    left = ramp[:, np.clip(np.arange(cols) - k, 0, cols - 1)]
    right = ramp[:, np.clip(np.arange(cols) + k, 0, cols - 1)]
    np.testing.assert_array_equal(device_filter(rt, ramp, size, False), left)
    np.testing.assert_array_equal(device_filter(rt, ramp, size, True), right)


# ------------------------------------------------------------ count_moved

def plain_counts(before, after, threshold, block=64):
    """Per row and block of `block` columns, the pixels whose value moved by more than
    `threshold` in some channel; float64 differences."""
    moved = (np.abs(np.asarray(after, np.float64) - np.asarray(before, np.float64))
             > threshold).any(axis=2)
    rows, cols = moved.shape
    blocks = -(-cols // block)
    counts = np.zeros((rows, blocks), np.int64)
    for r in range(rows):
        for b in range(blocks):
            counts[r, b] = moved[r, b * block:(b + 1) * block].sum()
    return counts


def device_counts(rt, before, after, threshold):
    rows, cols, channels = before.shape
    blocks = -(-cols // 64)
    counts = stages.empty(rt, rows * blocks * 4)
    kernel = rt.kernel("watercolor.cl", "count_moved", stages._channel_options(channels))
    kernel(rt.queue, *stages.launch(rt, blocks, rows), upload(rt, before), upload(rt, after),
           counts, np.int32(rows), np.int32(cols), np.int32(blocks), np.float32(threshold))
    return stages.from_device(rt, counts, (rows, blocks), np.int32)


@pytest.mark.parametrize("channels", [1, 3])
def test_count_moved_per_block_random_and_structured(rt, rng, channels):
    """The per-block counts against a float64 count.  The moves are kept at least 1e-3
    from the threshold, so float32 differences decide every pixel as float64 does
    (tests/test_watercolor.py counts exact ties with a float32 model instead)."""
    threshold = 0.5
    for shape in [(1, 1), (3, 64), (4, 65), (5, 200)]:
        before = rng.random(shape + (channels,), dtype=np.float32)
        steps = np.float32([0.0, 0.2, -0.45, 0.55, -0.9])
        pictures = {"random": before + rng.choice(steps, shape + (channels,))}
        for name, pattern in structured(*shape, channels).items():
            pictures[name] = before + np.float32(0.75) * pattern   # moves 0, or >= 0.75 * 0.25
        for name, after in pictures.items():
            after = after.astype(np.float32)
            delta = np.abs(after.astype(np.float64) - before)
            assert np.all(np.abs(delta - threshold) > 1e-3), name
            np.testing.assert_array_equal(device_counts(rt, before, after, threshold),
                                          plain_counts(before, after, threshold),
                                          err_msg=f"{name} {shape}")


def test_count_moved_block_edges_by_hand(rt):
    """One moved pixel at each block's first and last column (0, 63, 64, 127, 128) and
    one in the last, partial block (col 149): counts 2, 2, 2 in row 1; a pixel moved
    in one channel only counts once; rows without moves count 0."""
    rows, cols = 3, 150
    before = np.zeros((rows, cols, 3), np.float32)
    after = before.copy()
    after[1, [0, 63, 64, 127, 128, 149], 2] = 1.0
    after[2, 5, :] = 1.0                         # all three channels: still one pixel
    want = np.array([[0, 0, 0], [2, 2, 2], [1, 0, 0]])
    np.testing.assert_array_equal(device_counts(rt, before, after, 0.5), want)
    np.testing.assert_array_equal(plain_counts(before, after, 0.5), want)


def fill_hidden_reference(image, sources):
    """Every pixel takes its source's colour channels (alpha kept); float64."""
    flat = np.asarray(image, np.float64).reshape(-1, image.shape[-1]).copy()
    index = np.asarray(sources).reshape(-1)
    flat[:, :-1] = flat[index, :-1]
    return flat.reshape(image.shape)


@pytest.mark.parametrize("channels", [2, 4])
@pytest.mark.parametrize("mask", ["random", "disk", "vstep", "one visible"])
def test_fill_hidden_matches_reference(rt, rng, channels, mask):
    """fill_hidden against the NumPy reference, with hidden_sources checked by brute
    force: each hidden pixel's source is a visible pixel at the least distance."""
    rows, cols = 13, 17
    image = random_image(rng, rows, cols, channels)
    if mask == "random":
        hidden = rng.random((rows, cols)) < 0.4
    elif mask == "one visible":
        hidden = np.ones((rows, cols), bool)
        hidden[6, 9] = False
    else:
        hidden = structured(rows, cols, 1)[mask][..., 0] < 0.5
    image[..., -1] = np.where(hidden, 0.0, np.maximum(image[..., -1], 0.01))
    sources = wc.hidden_sources(image)
    visible = np.argwhere(~hidden)
    for r, c in np.argwhere(hidden):
        sr, sc = divmod(int(sources[r, c]), cols)
        assert not hidden[sr, sc]
        assert (sr - r) ** 2 + (sc - c) ** 2 == ((visible - (r, c)) ** 2).sum(1).min()
    assert all(sources[r, c] == r * cols + c for r, c in visible)
    buffer = upload(rt, image)
    wc.fill_hidden(rt, buffer, rows, cols, channels, upload(rt, sources))
    got = stages.from_device(rt, buffer, image.shape, np.float32)
    np.testing.assert_array_equal(got, fill_hidden_reference(image, sources))


def test_hidden_sources_none_when_nothing_or_everything_is_hidden(rng):
    image = random_image(rng, 5, 6, 4)
    image[..., -1] = 1.0
    assert wc.hidden_sources(image) is None
    image[..., -1] = 0.0
    assert wc.hidden_sources(image) is None


@pytest.mark.parametrize("channels", [2, 4])
def test_count_moved_visible_only_skips_hidden_pixels(rt, rng, channels):
    """With -DVISIBLE_ONLY, count_moved counts only the pixels that are their own
    source (visible), against the float64 count masked the same way."""
    rows, cols, threshold = 5, 130, 0.5
    before = rng.random((rows, cols, channels), dtype=np.float32)
    after = (before + rng.choice(np.float32([0.0, 0.2, 0.7, -0.8]), before.shape)
             ).astype(np.float32)
    hidden = rng.random((rows, cols)) < 0.5
    before[..., -1] = np.where(hidden, 0.0, 1.0)
    sources = wc.hidden_sources(before)
    blocks = -(-cols // 64)
    counts = stages.empty(rt, rows * blocks * 4)
    options = stages._channel_options(channels) + ("-DVISIBLE_ONLY",)
    rt.kernel("watercolor.cl", "count_moved", options)(
        rt.queue, *stages.launch(rt, blocks, rows), upload(rt, before), upload(rt, after),
        counts, np.int32(rows), np.int32(cols), np.int32(blocks), np.float32(threshold),
        upload(rt, sources))
    masked = np.where(hidden[..., None], before, after)  # hidden pixels: no move
    np.testing.assert_array_equal(stages.from_device(rt, counts, (rows, blocks), np.int32),
                                  plain_counts(before, masked, threshold))
