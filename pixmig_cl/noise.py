"""The input's noise level, which migrate's election and back-projection respect.

An upsampler that keeps every input pixel exactly (migrate's back-projection)
keeps its noise exactly too, and sharpens it: grain became crisp blotches at
8x.  `noise_sigma` reads the noise's standard deviation from the image
itself, and `MigrateParams.noise = "auto"` uses it (docs/DESIGN.md, "Noise").
"""

from __future__ import annotations

import numpy as np

from .checks import keyword_checked

#: Side of the blocks whose mean squared second difference is one sample.
BLOCK = 5
#: The percentile of those samples read: the flattest blocks, which hold noise only.
PERCENTILE = 2.0
#: A channel with fewer usable blocks reads 0: too few to tell noise from detail.
#: With 16, white noise read 16 % high; with 36 (32x32 px), thumbnails read their
#: texture (a 37x48 photo of coins 10/255); 100 is about 52x52 px.
MIN_BLOCKS = 100
#: A picture of at most this many colours, sparse in their range, is drawn (pixel
#: art, a dithered or posterised picture, a chart): its detail is not noise, and
#: it reads 0.
MAX_DRAWN_COLOURS = 64
#: Pixels whose colours are counted at most (evenly spaced).
COUNTED_PIXELS = 1 << 18
#: A colour covering more than this share of the picture is a plain ground (text,
#: a drawing): its constant blocks are read, and read 0.  Under it, constant
#: blocks are patches in a photo (a caption box): they and the blocks beside them
#: are left out, if at least half the blocks are left.
PLAIN_GROUND = 0.25
#: Second differences (RMS, 0-1 units) under this are none: a constant or linear block.
NO_DIFFERENCE = 2.0 ** -16 / 6
#: A level below one 16-bit step is no noise worth respecting: it reads 0.
NOISE_QUANTUM = 1 / 65535
#: sigma / sqrt(that percentile) for white Gaussian noise (calibrated on 4 x 1024^2
#: samples; tests/test_noise.py checks it on fresh noise).
CORRECTION = 1.7906
#: Pixels examined at most; larger images are read on evenly spaced bands of blocks.
MAX_PIXELS = 1 << 20


def noise_sigma(colour: np.ndarray, alpha: bool = False) -> float:
    """Standard deviation of white noise in `colour`, float (rows, cols,
    channels) in 0-1 units: the median over the colour channels read (alpha,
    the last channel where `alpha`, is not read).

    Per channel, the 3x3 second difference r = (1 -2 1; -2 4 -2; 1 -2 1) / 6
    (variance sigma^2 for white noise, 0 on any linear ramp; float32) is averaged as r^2
    over 5x5 blocks; the 2nd percentile of those means is the flattest part of
    the picture, where only noise is left, and its root times CORRECTION is the
    estimate.  Left out: constant rows and columns at the borders (letterboxes,
    padding: no information, not no noise), in each channel the blocks touching
    a pixel clipped in it (at or beyond 0 or 1, or the picture's own extremes
    beyond them, where the noise is clipped too) and, with alpha, those
    touching a pixel not fully opaque.  Constant blocks
    inside the picture are read where one colour covers more than PLAIN_GROUND
    of it (text and drawings on a plain ground read 0); otherwise they are
    patches in a photo (a caption box) and are left out with the blocks
    beside them, if half the blocks are left.  A picture of at most
    MAX_DRAWN_COLOURS colours that leave most levels of their range unused
    reads 0 (pixel art, dithering: detail, not noise).
    A channel with fewer than MIN_BLOCKS blocks left is not read (none read:
    0), and a level under one 16-bit step is 0.
    """
    colour = _without_constant_borders(np.asarray(colour, np.float32))
    if colour.size == 0 or _drawn(colour, channels=colour.shape[2] - alpha):
        return 0.0
    rows, cols, channels = colour.shape
    block_rows, block_cols = (rows - 2) // BLOCK, (cols - 2) // BLOCK
    if block_rows < 1 or block_cols < 1:
        return 0.0
    # Bands of BLOCK + 2 input rows, each giving one row of blocks.
    stride = max(1, int(np.ceil(rows * cols / MAX_PIXELS)))
    starts = np.arange(0, block_rows, stride) * BLOCK
    band = starts[:, None] + np.arange(BLOCK + 2)[None, :]
    width = block_cols * BLOCK + 2
    # Channel planes of the bands, contiguous: (channels, bands, BLOCK + 2, width).
    planes = np.ascontiguousarray(np.moveaxis(colour[band, :width], -1, 0))
    colour_channels = channels - 1 if alpha else channels
    # Clipped: at the nominal 0 or 1, or at the picture's own minimum or maximum
    # (over its opaque colour) where a float picture passes them: the noise is
    # clipped there too, in that channel (a saturated red leaves green readable).
    transparent = planes[-1] < 1 if alpha else np.zeros(planes.shape[1:], bool)
    read = planes[:colour_channels, ~transparent] if alpha else planes[:colour_channels]
    if read.size == 0:  # the opaque pixels read: none
        return 0.0
    low, high = min(0.0, float(read.min())), max(1.0, float(read.max()))

    def blocks_touching(pixels):
        # A block touches a pixel of its (BLOCK + 2)^2 window: the 3x3 ORs of
        # its second differences, taken along rows, then columns.
        if not pixels.any():
            return np.zeros((len(starts), block_cols), bool)
        rows_or = pixels[:, :-2] | pixels[:, 1:-1] | pixels[:, 2:]
        near = rows_or[..., :-2] | rows_or[..., 1:-1] | rows_or[..., 2:]
        return near.reshape(len(starts), BLOCK, block_cols, BLOCK).any(axis=(1, 3))

    bad = np.stack([blocks_touching(transparent | (planes[c] <= low) | (planes[c] >= high))
                    for c in range(colour_channels)])
    # Separable: (1 -2 1) along the rows of (1 -2 1) down the columns, every channel.
    v = planes[:colour_channels]
    down = v[:, :, :-2] - 2 * v[:, :, 1:-1] + v[:, :, 2:]
    r = (down[..., :-2] - 2 * down[..., 1:-1] + down[..., 2:]) / np.float32(6)
    shape = (colour_channels, len(starts), BLOCK, block_cols, BLOCK)
    means = (r * r).reshape(shape).mean(axis=(2, 4))
    constant = (means < NO_DIFFERENCE ** 2).all(axis=0) & ~bad.all(axis=0)
    if constant.any() and not _plain_ground(colour, colour_channels):
        near_patch = _dilated(constant)
        if (~bad & ~near_patch).sum() * 2 >= (~bad).sum():
            bad = bad | near_patch
    sigmas = []
    for c in range(colour_channels):
        usable = means[c][~bad[c]]
        if usable.size >= MIN_BLOCKS:  # a channel clipped nearly everywhere is not read
            sigmas.append(float(np.sqrt(np.percentile(usable, PERCENTILE))) * CORRECTION)
    sigma = float(np.median(sigmas)) if sigmas else 0.0
    return sigma if sigma >= NOISE_QUANTUM else 0.0


def _colour_counts(colour: np.ndarray, channels: int, pixels: int):
    """(How often each colour of the first `channels` occurs, the pixels
    counted): up to `pixels` evenly spaced pixels, colours exactly as stored."""
    flat = colour.reshape(-1, colour.shape[2])
    sample = np.ascontiguousarray(flat[::max(1, flat.shape[0] // pixels), :channels])
    bits = sample.view(np.int32).astype(np.int64)
    packed = bits[:, 0]
    for c in range(1, channels):  # a hash of the float32 bit patterns (wraps, by design)
        packed = packed * np.int64(1000003) + bits[:, c]
    return np.unique(packed, return_counts=True)[1], sample


def _drawn(colour: np.ndarray, channels: int) -> bool:
    """Whether the first `channels` of `colour` hold few colours, sparse in the
    range they span: at most MAX_DRAWN_COLOURS, and fewer than half the 8-bit
    levels of the widest channel's span (counted on up to COUNTED_PIXELS
    pixels).  Grain on a plain grey also has few colours, but every level of
    its span."""
    if _colour_counts(colour, channels, 4096)[0].size > MAX_DRAWN_COLOURS:
        return False  # a photo: told apart on a few pixels
    counts, sample = _colour_counts(colour, channels, COUNTED_PIXELS)
    span = float((sample.max(axis=0) - sample.min(axis=0)).max()) * 255
    return counts.size <= MAX_DRAWN_COLOURS and counts.size < span / 2


def _plain_ground(colour: np.ndarray, channels: int) -> bool:
    """Whether one colour covers more than PLAIN_GROUND of the picture."""
    counts, sample = _colour_counts(colour, channels, COUNTED_PIXELS)
    return counts.max() > PLAIN_GROUND * len(sample)


def _dilated(mask: np.ndarray) -> np.ndarray:
    """`mask` grown by one block in all eight directions."""
    padded = np.pad(mask, 1)
    grown = np.zeros_like(mask)
    for dr in range(3):
        for dc in range(3):
            grown |= padded[dr:dr + mask.shape[0], dc:dc + mask.shape[1]]
    return grown


def _without_constant_borders(colour: np.ndarray) -> np.ndarray:
    """`colour` without the rows and columns at its borders that are one
    colour throughout (a view; each border line is looked at once)."""
    top, bottom, left, right = 0, colour.shape[0], 0, colour.shape[1]

    def constant(line):
        return bool((line == line[0]).all())

    changed = True
    while changed and top < bottom and left < right:  # bars of two colours: two rounds
        changed = False
        while top < bottom and constant(colour[top, left:right]):
            top, changed = top + 1, True
        while top < bottom and constant(colour[bottom - 1, left:right]):
            bottom, changed = bottom - 1, True
        while left < right and top < bottom and constant(colour[top:bottom, left]):
            left, changed = left + 1, True
        while left < right and top < bottom and constant(colour[top:bottom, right - 1]):
            right, changed = right - 1, True
    return colour[top:bottom, left:right]


@keyword_checked
def estimate_noise(image) -> float:
    """Standard deviation of the image's noise, as migrate's ``noise="auto"`` reads it.

    Parameters
    ----------
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        uint8, uint16, bool or float (taken as 0-1); with 2 or 4 channels the
        last is alpha, and only fully opaque pixels are read.

    Returns
    -------
    sigma : float
        In 0-1 units (times 255 for 8-bit levels); 0 for a noiseless picture,
        and for one too small (fewer than 100 usable 5x5 blocks, about 52x52
        px) to tell noise from detail.

    Notes
    -----
    The flattest 2 % of the picture's 5x5 blocks are read (`noise_sigma`):
    fine texture covering the whole picture reads as noise, noise that is
    weaker in the shadows reads as the shadows' level, a JPEG whose
    compression smoothed its flat areas reads the little grain left there, a
    grainy photo whose plain patches cover more than a quarter of it reads 0,
    and so does a drawn picture: at most 64 colours that leave most levels of
    their range unused (pixel art, dithering), or text on a plain ground.

    Examples
    --------
    >>> import numpy as np
    >>> from pixmig_cl import estimate_noise
    >>> rng = np.random.default_rng(0)
    >>> grain = np.clip(0.5 + rng.normal(0, 3 / 255, (200, 200)), 0, 1)
    >>> round(estimate_noise(grain) * 255)
    3
    """
    from .upsample import _as_float_image, fewer_channels, has_alpha, multiply_alpha

    # The colour migrate reads: its channels, premultiplied where there is alpha.
    colour, _ = fewer_channels(_as_float_image(image)[0])
    if has_alpha(colour.shape[2]):
        multiply_alpha(colour)
    return noise_sigma(colour, has_alpha(colour.shape[2]))
