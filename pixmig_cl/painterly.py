"""Watercolor filter (thesis ch. 5, after Bousseau et al. 2006).

image -> device buffers -> kernels (kernels/watercolor.cl) -> image.  The
device-level functions take and return float32 interleaved buffers, like
`stages`, so another stage can chain them without a host round trip.
"""

from __future__ import annotations

import numpy as np

from . import stages
from .checks import (ParameterError, check_bool, check_float, check_int, check_seed,
                     keyword_checked, warn_caller)
from .runtime import Runtime, _cl, check_device_spec, get_runtime
from .upsample import _as_float_image, _as_input_dtype, _check_fits, _device_dtype, has_alpha

MAX_SIZE = 63
_SOURCE = "watercolor.cl"
#: A filter that moves more of the pixels than this by over half the picture's
#: contrast has erased line art or text: 0.33 % at most on the photographs
#: measured, 2-11 % on scanned text and line drawings (docs/DESIGN.md).
ERASED_WARNING_FRACTION = 0.01
#: The contrast below which pictures count as this contrasty (0-1 units): a
#: nearly flat picture's small changes are not erased lines.
MIN_CONTRAST = 0.2
_MOVED_BLOCK = 64  # columns per count of kernels/watercolor.cl's count_moved


def check_size(size, name: str = "size") -> int:
    """The structuring element's diameter: an int from 1 to MAX_SIZE."""
    return check_int(name, size, low=1, high=MAX_SIZE)


def footprint(size: int) -> np.ndarray:
    """The disc structuring element of diameter `size`: bool array (size, size).

    Pixel (i, j) belongs when its offset (i - c, j - c) from the centre pixel
    c = size // 2 has dy^2 + dx^2 <= floor((size - 1)^2 / 4).  Odd sizes give
    scikit-image's ``disk((size - 1) // 2)`` (3 is a plus, 5 rows of 1, 3, 5,
    3, 1 pixels).  An even size is the disc between its odd neighbours, 1 px
    narrower than its size (its first row and column stay empty): 4 is the
    3x3 square, 6 has 21 pixels and 8 has 37, between 5, 13, 29 and 49.  So
    each size from 4 up holds the one below and filters at least as much:
    until 2026-12-14 4 was size 2's block, which kept 2-px lines that 3
    erased, and then a 12-pixel disc that erased dots 5 keeps.  Size 2 is
    the central 2x2 block (scipy.ndimage's origin convention places it, see
    `spans`), which no pixel-centred disc between 1 and the plus can be.

    The filter and the tests' scipy reference both use this array.
    """
    size = check_size(size)
    if size == 2:
        return np.ones((2, 2), bool)
    d = np.arange(size) - size // 2
    return d[:, None] ** 2 + d[None, :] ** 2 <= (size - 1) ** 2 // 4


def spans(size: int) -> tuple[int, np.ndarray]:
    """The erosion offsets of `footprint(size)` as horizontal runs.

    Returns (first_dy, runs): row k of `runs` (int32, shape (n, 2)) holds the
    run dx_lo .. dx_hi of offsets at dy = first_dy + k.  scipy.ndimage's
    convention, so that the passes match ``grey_erosion(footprint=F)``:
    footprint element (i, j) is the offset (i - size // 2, j - size // 2);
    dilation uses the reflected offsets (-dy, -dx), which differ only for even
    sizes.  The empty first row of even sizes is left out, so no run is
    empty, and every run holds dx = 0.
    """
    disc = footprint(size)
    rows_in = np.flatnonzero(disc.any(axis=1))
    runs = []
    for i in rows_in:
        cols_in = np.flatnonzero(disc[i])
        assert cols_in[-1] - cols_in[0] + 1 == len(cols_in), "a disc row is one run"
        runs.append((cols_in[0] - size // 2, cols_in[-1] - size // 2))
    assert disc[size // 2, size // 2], "the pass starts from offset (0, 0)"
    return int(rows_in[0] - size // 2), np.array(runs, np.int32).reshape(-1, 2)


_MORPH_WIDTH = 16  # floats per work-item of the passes (MORPH_WIDTH in the kernel)
# What writing the block minima costs, in reads of the pass; measured with
# PoCL on a 2-core Xeon (a block pass over a 600 x 880 RGB image took as long
# as ~10 reads per pixel in the main pass, which hit the cache).
_BLOCK_COST = 10


def block_width(size: int) -> int:
    """The block width the passes use for `footprint(size)`; 1 means none.

    The cheapest by a simple count of reads per pixel: the block pass's
    `block` reads and its write, then ceil(w / block) reads for each run of
    w >= block pixels and w for the others.
    """
    _, runs = spans(size)
    widths = runs[:, 1] - runs[:, 0] + 1

    def cost(block):
        return (block > 1) * (_BLOCK_COST + block) + _run_reads(widths, block)

    return min(range(1, int(widths.max()) + 1), key=cost)


def _run_reads(widths: np.ndarray, block: int) -> int:
    """Reads the main pass makes per value: ceil(w / block) for each run of
    w >= block pixels (its whole blocks), w for the others."""
    return int(np.where(widths >= block, -(-widths // block), widths).sum())


# Work-group shape of the passes.  Fixed, so that PoCL compiles each pass once
# instead of once for every work-group size it picks for an image shape (that
# tripled the test suite's cold time); 8 x 8 ran as fast as any.
_MORPH_GROUP = (8, 8)


class _Runs:
    """`spans(size)` on the device, with the passes' other run arguments."""

    def __init__(self, rt: Runtime, size: int, block=None):
        first_dy, runs = spans(size)
        self.buffer = stages.to_device(rt, runs)
        self.args = (np.int32(len(runs)), np.int32(first_dy), np.int32(runs[:, 0].min()),
                     np.int32(runs[:, 1].max()))
        self.block = block_width(size) if block is None else int(block)
        self.lookups = _run_reads(runs[:, 1] - runs[:, 0] + 1, self.block)  # launch banding


def _pass(rt: Runtime, source, target, rows, cols, channels, runs: _Runs, blocks,
          take_max):
    """One erosion or dilation; `blocks` is a scratch buffer the size of the
    image, or None when `runs.block` is 1."""
    options = stages._channel_options(channels)
    kernel = rt.kernel(_SOURCE, "dilate_pass" if take_max else "erode_pass", options)
    block_kernel = rt.kernel(_SOURCE, "max_blocks" if take_max else "min_blocks", options) \
        if runs.block > 1 else None
    # After the kernels: their group limits count.
    grid, group = stages.launch(rt, -(-cols * channels // _MORPH_WIDTH), rows, _MORPH_GROUP)
    block = np.int32(runs.block)
    # In bands of rows on a GPU, as roundup's and geodesic's launches: a large
    # disc over a large picture would hold one launch past a display watchdog.
    if block_kernel is not None:
        stages.enqueue_in_bands(rt, block_kernel, grid, group,
                                (source, blocks, np.int32(rows), np.int32(cols), block),
                                work_per_item=_MORPH_WIDTH * runs.block)
    else:
        blocks = source
    stages.enqueue_in_bands(rt, kernel, grid, group,
                            (source, blocks, target, np.int32(rows), np.int32(cols),
                             runs.buffer, *runs.args, block),
                            work_per_item=_MORPH_WIDTH * runs.lookups)


def _blocks_buffer(rt: Runtime, runs: _Runs, nbytes: int):
    return stages.empty(rt, nbytes) if runs.block > 1 else None


def grey_filter(rt: Runtime, colour, rows: int, cols: int, channels: int, size: int,
                take_max: bool, block=None):
    """Grey-level erosion (min) or dilation (max) over `footprint(size)`; a new buffer.

    `block` forces the block width of the pass (any width >= 1 gives the same
    result); None picks `block_width(size)`.
    """
    nbytes = rows * cols * channels * 4
    runs = _Runs(rt, check_size(size), block)
    output = stages.empty(rt, nbytes)
    _pass(rt, colour, output, rows, cols, channels, runs, _blocks_buffer(rt, runs, nbytes),
          take_max)
    return output


def hidden_sources(image: np.ndarray):
    """For an image with alpha last, the flat index (int32, rows x cols) of the
    pixel of alpha > 0 nearest each pixel (its own where visible); None where no
    pixel, or every pixel, has alpha <= 0."""
    from scipy.ndimage import distance_transform_edt

    hidden = np.asarray(image)[..., -1] <= 0
    if hidden.all() or not hidden.any():
        return None
    _, (r, c) = distance_transform_edt(hidden, return_indices=True)
    return (r * hidden.shape[1] + c).astype(np.int32)


def fill_hidden(rt: Runtime, colour, rows: int, cols: int, channels: int, sources):
    """Colour of every hidden pixel from its `hidden_sources` device buffer, in place."""
    kernel = rt.kernel(_SOURCE, "fill_hidden", stages._channel_options(channels))
    kernel(rt.queue, *stages.launch(rt, rows * cols), colour, sources, np.int32(rows * cols))


def close_open(rt: Runtime, colour, rows: int, cols: int, channels: int, size: int,
               sources=None):
    """Closing (dilation, erosion) then opening (erosion, dilation) over
    `footprint(size)`; a new buffer.

    With `sources` (`hidden_sources` on the device), the pixels hidden under
    alpha 0 are refilled from the nearest visible ones after every pass, so a
    transparent area acts as the image's edge does (`colour` should be
    refilled already).

    Four passes.  The two middle erosions could merge into one over the
    disc's sum with itself, as the square's did, but that footprint has
    twice the rows (and three times the pixels), so it saves nothing.
    """
    nbytes = rows * cols * channels * 4
    first, second = stages.empty(rt, nbytes), stages.empty(rt, nbytes)
    if size == 1:  # a 1x1 footprint is the identity
        _copy(rt, colour, first, nbytes)
        return first
    runs = _Runs(rt, size)
    blocks = _blocks_buffer(rt, runs, nbytes)
    source, target = colour, first
    for take_max in (True, False, False, True):
        _pass(rt, source, target, rows, cols, channels, runs, blocks, take_max)
        if sources is not None:
            fill_hidden(rt, target, rows, cols, channels, sources)
        source, target = target, (second if target is first else first)
    return source


def _copy(rt: Runtime, source, target, nbytes: int):
    _cl().enqueue_copy(rt.queue, target, source, byte_count=nbytes)


def erased_fraction(rt: Runtime, before, after, rows: int, cols: int, channels: int,
                    threshold: float = 0.5, hidden=None) -> float:
    """Fraction of the pixels whose value the filter moved by more than `threshold` in some
    channel.

    Counted on the device per row and block of `_MOVED_BLOCK` columns
    (kernels/watercolor.cl, ``count_moved``); only the counts come back.
    `hidden` = (device buffer of `hidden_sources`, the number of visible
    pixels): only the visible pixels count, so a transparent margin does not
    change the fraction.
    """
    visible = rows * cols if hidden is None else hidden[1]
    if visible == 0:
        return 0.0
    blocks = -(-cols // _MOVED_BLOCK)
    counts = stages.empty(rt, rows * blocks * 4)
    options = stages._channel_options(channels) + ("-DVISIBLE_ONLY",) * (hidden is not None)
    kernel = rt.kernel(_SOURCE, "count_moved", options)
    kernel(rt.queue, *stages.launch(rt, blocks, rows), before, after, counts, np.int32(rows),
           np.int32(cols), np.int32(blocks), np.float32(threshold),
           *(() if hidden is None else (hidden[0],)))
    moved = stages.from_device(rt, counts, (rows * blocks,), np.int32)
    return int(moved.sum(dtype=np.int64)) / visible


def picture_contrast(colour: np.ndarray) -> float:
    """The 1st to 99th percentile of the colour channels' mean over the visible
    pixels (alpha > 0), in the image's units: how far apart its ink and paper
    are (a pencil drawing's 0.45 where the type's range is 1), sampled on at
    most about a million pixels."""
    colour = np.asarray(colour)
    channels = colour.shape[2]
    step = max(1, int(np.sqrt(colour.shape[0] * colour.shape[1] / 1e6)))
    sample = colour[::step, ::step]
    level = sample[..., :channels - has_alpha(channels)].mean(axis=2)
    if has_alpha(channels):
        level = level[sample[..., -1] > 0]
    if level.size == 0:
        return 0.0
    low, high = np.percentile(level, [1, 99])
    return float(high - low)


def _warn_if_erased(rt: Runtime, before, after, rows, cols, channels, size, advice,
                    contrast, hidden=None):
    # Half the picture's own contrast: a pencil drawing's lines move by all of it.
    fraction = erased_fraction(rt, before, after, rows, cols, channels,
                               0.5 * max(MIN_CONTRAST, contrast), hidden)
    if fraction > ERASED_WARNING_FRACTION:
        who, what = advice
        what_filter = "filter" if who == "watercolor" else "watercolor filter"
        warn_caller(f"{who}: the size-{size} {what_filter} erased thin features "
                    f"({100 * fraction:.1f} % of the pixels moved by over half the "
                    f"picture's contrast: line art or text?); {what}")


def warn_if_full_clips(colour: np.ndarray, who: str):
    """The pigment model works on 0-1: say so where a float picture holds more."""
    colour = np.asarray(colour)
    shown = colour[..., :colour.shape[2] - has_alpha(colour.shape[2])]
    low, high = float(shown.min()), float(shown.max())
    if low < 0 or high > 1:
        warn_caller(f"{who}: the full watercolor's pigment model clips colours to 0-1, and "
                    f"this float picture holds {low:.3g} to {high:.3g}; scale it into 0-1 "
                    f"first, or use the plain filter, which keeps the range")


def noise_fields(rt: Runtime, rows: int, cols: int, seed: int):
    """Device buffers (paper, turbulence), float32 (rows, cols), values in [0, 1]."""
    seed = check_seed(seed)
    paper, turbulence = stages.empty(rt, rows * cols * 4), stages.empty(rt, rows * cols * 4)
    kernel = rt.kernel(_SOURCE, "noise_fields", stages._channel_options(1))
    kernel(rt.queue, *stages.launch(rt, cols, rows), paper, turbulence, np.int32(rows),
           np.int32(cols), np.uint32(seed))
    return paper, turbulence


def pigment_density(rt: Runtime, colour, rows: int, cols: int, channels: int, *,
                    paper: float, turbulence: float, edges: float, seed: int, output=None):
    """Bousseau's density modification of every colour channel; alpha is copied."""
    if output is None:
        output = stages.empty(rt, rows * cols * channels * 4)
    kernel = rt.kernel(_SOURCE, "pigment_density", stages._channel_options(channels))
    kernel(rt.queue, *stages.launch(rt, cols, rows), colour, output, np.int32(rows),
           np.int32(cols), np.uint32(check_seed(seed)),
           np.float32(check_float("paper", paper, low=0)),
           np.float32(check_float("turbulence", turbulence, low=0)),
           np.float32(check_float("edges", edges, low=0)))
    return output


def watercolor_on_device(rt: Runtime, colour_buffer, rows: int, cols: int, channels: int, *,
                         size: int = 5, full: bool = False, paper: float = 0.25,
                         turbulence: float = 0.35, edges: float = 0.6, seed: int = 0,
                         erased_advice: tuple[str, str] | None = None,
                         contrast: float = 1.0, sources=None):
    """`watercolor` on a float32 interleaved device buffer; returns a new one.

    `colour_buffer` is only read.  See `watercolor` for the options.  `sources`
    (`hidden_sources` of the image, a host array) makes transparent areas act as
    the image's edge: with the colour 0 they hold, the opening darkened a
    cut-out's rim (by up to 101/255 on chelsea).  With
    `erased_advice` ((who, what to do)), a filter that erases thin features
    warns, as `erased_fraction` measures it against half of `contrast`
    (`picture_contrast`; at least `MIN_CONTRAST`).
    """
    size = check_size(size)
    strengths = dict(paper=check_float("paper", paper, low=0),
                     turbulence=check_float("turbulence", turbulence, low=0),
                     edges=check_float("edges", edges, low=0))
    seed = check_seed(seed)
    hidden = None
    if sources is not None:
        visible = int(np.count_nonzero(sources.ravel() == np.arange(sources.size)))
        sources = stages.to_device(rt, sources)
        hidden = (sources, visible)
        nbytes = rows * cols * channels * 4
        refilled = stages.empty(rt, nbytes)
        _copy(rt, colour_buffer, refilled, nbytes)
        fill_hidden(rt, refilled, rows, cols, channels, sources)
        colour_buffer = refilled
    filtered = close_open(rt, colour_buffer, rows, cols, channels, size, sources)
    if erased_advice is not None and size > 1:
        _warn_if_erased(rt, colour_buffer, filtered, rows, cols, channels, size, erased_advice,
                        contrast, hidden)
    if not full or not any(strengths.values()):
        return filtered
    return pigment_density(rt, filtered, rows, cols, channels, seed=seed, **strengths)


@keyword_checked
def watercolor(image, *, size=5, full=False, paper=0.25, turbulence=0.35, edges=0.6, seed=0,
               device=None):
    """Watercolor rendering of an image (thesis ch. 5, after Bousseau et al. 2006).

    The thesis's filter is a morphological closing then opening, which
    merges small features into flat pigment-like patches; here over a disc
    (`footprint`), as a square leaves visibly square blocks.
    ``full=True`` adds Bousseau's pigment-density effects: paper grain,
    pigment turbulence and darkened edges.

    Parameters
    ----------
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        Grey, grey+alpha, RGB or RGBA; uint8, uint16, bool or float.  Floats are
        taken as 0-1: with ``full`` the paper and pigment layers clip to
        0-1.  Every channel, alpha included, goes through the morphology;
        alpha is not darkened.  A transparent area (alpha 0) acts as the
        image's edge does, the nearest visible colour repeated, as in
        `warp`'s filter: it does not darken a cut-out's rim, and what is
        hidden cannot change what shows.
    size : int, default 5
        Diameter of the disc structuring element in pixels, 1-63; 1 leaves
        the image unchanged (float64 is rounded to the device's float32 and
        back, and colour under alpha 0 becomes 0).  The result equals scipy.ndimage's
        ``grey_closing`` then ``grey_opening`` with ``footprint=footprint(size)``
        and ``mode='nearest'``, per channel, even sizes included.
    full : bool, default False
        Also modulate the pigment density.  False is the thesis's filter;
        True with all three strengths 0 gives exactly the same result.
    paper : float, default 0.25
        Strength (>= 0) of the paper grain; 0 turns it off.  Used only with
        ``full=True``, like `turbulence`, `edges` and `seed`: without it, a
        value other than the default is refused.
    turbulence : float, default 0.35
        Strength (>= 0) of the low-frequency pigment turbulence; 0 turns it off.
    edges : float, default 0.6
        Strength (>= 0) of the edge darkening; 0 turns it off.
    seed : int, default 0
        Seed (0 to 2**32 - 1) of the paper and turbulence noise; the same
        seed gives the same texture on every run and device.
    device : str or int, optional
        Device index or name substring; see `pixmig devices`.

    Returns
    -------
    ndarray
        Same shape and dtype as `image`.  With ``full=False`` float values
        are not clipped; with ``full=True`` colours are clipped to [0, 1].
        Integer outputs round half to even and saturate (kernels/store.h).

    Raises
    ------
    ParameterError, ValueError
        As `upsample`'s: a bad keyword, named, before any work; an unsupported
        image.

    Warns
    -----
    UserWarning
        When the filter moved more than 1 % of the pixels by over half the
        picture's contrast (`picture_contrast`, at least 0.2): it merges away
        features narrower than its disc (`size` px, or `size` - 1 for an
        even size), so it erases line art and text, pencil
        and scans included.  Photographs measured stay below 0.4 %.  With
        ``full=True``, also when a float picture holds colours outside 0-1,
        which the pigment model clips.

    Notes
    -----
    The density modification is Bousseau et al.'s ``C' = C - (C - C^2)(d -
    1)`` with ``d = 1 + paper (P - 0.5) + turbulence (T - 0.357) + edges E``:
    P and T are value-noise fields hashed from `seed` on the device, each
    centred at its mean (T, a sum of absolute values, averages 0.357), so
    that paper and turbulence darken as much as they lighten and keep the
    mean brightness; E is the Sobel gradient magnitude of the filtered
    luminance over 4, clipped to [0, 1], and only darkens.  ``d > 1`` darkens
    a colour and ``d < 1`` lightens it; black and white are left as they are.

    Examples
    --------
    >>> import numpy as np
    >>> from pixmig_cl import watercolor
    >>> image = np.zeros((32, 32, 3), np.uint8)
    >>> watercolor(image, size=5).shape
    (32, 32, 3)
    """
    size = check_size(size)
    strengths = dict(paper=check_float("paper", paper, low=0),
                     turbulence=check_float("turbulence", turbulence, low=0),
                     edges=check_float("edges", edges, low=0))
    seed = check_seed(seed)
    full = check_bool("full", full)
    if not full:  # the plain filter has no pigment layers: a setting of theirs does nothing
        given = [name for name, value, default in (
            ("paper", strengths["paper"], 0.25), ("turbulence", strengths["turbulence"], 0.35),
            ("edges", strengths["edges"], 0.6), ("seed", seed, 0))
            if np.float32(value) != np.float32(default)]  # the device's float32 decides
        if given:
            raise ParameterError(f"{', '.join(given)} appl{'ies' if len(given) == 1 else 'y'} "
                                 "to full=True only: the plain filter has no paper or "
                                 "pigment; pass full=True or leave "
                                 f"{'it' if len(given) == 1 else 'them'} out")
    check_device_spec(device)
    colour, dtype, grey = _as_float_image(image)
    rows, cols, channels = colour.shape
    if full and np.issubdtype(dtype, np.floating):
        warn_if_full_clips(colour, "watercolor")
    # What alpha 0 hides must not shape what shows, nor darken its rim.
    sources = hidden_sources(colour) if has_alpha(channels) else None
    if has_alpha(channels):  # nor the erased warning (contrast; all hidden: no sources)
        colour[..., :-1][colour[..., -1] <= 0] = 0
    rt = get_runtime(device)
    _check_fits(rt, rows, cols, channels, 1, np.float32)
    result_buf = watercolor_on_device(rt, stages.to_device(rt, colour), rows, cols, channels,
                                      size=size, full=full, seed=seed, **strengths,
                                      erased_advice=("watercolor", "a smaller size keeps them"),
                                      contrast=picture_contrast(colour), sources=sources)
    result = stages.read_result(rt, result_buf, (rows, cols, channels), _device_dtype(dtype),
                                alpha=has_alpha(channels))
    if grey:
        result = result[:, :, 0]
    return _as_input_dtype(result, dtype)
