"""Watercolor filter (thesis ch. 5, after Bousseau et al. 2006).

image -> device buffers -> kernels (kernels/watercolor.cl) -> image.  The
device-level functions take and return float32 interleaved buffers, like
`stages`, so another stage can chain them without a host round trip.
"""

from __future__ import annotations

import numbers

import numpy as np

from . import stages
from .runtime import Runtime, _cl, get_runtime
from .upsample import _as_float_image, _device_dtype

MAX_SIZE = 63
_SOURCE = "watercolor.cl"


def _check_size(size) -> int:
    if isinstance(size, (bool, np.bool_)) or not isinstance(size, numbers.Integral) \
            or not 1 <= size <= MAX_SIZE:
        raise ValueError(f"size must be an integer between 1 and {MAX_SIZE}, got {size!r}")
    return int(size)


def _check_strength(name: str, value) -> float:
    if isinstance(value, numbers.Real) and np.isfinite(value) and value >= 0:
        return float(value)
    raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def _check_seed(seed) -> int:
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral) \
            or not 0 <= seed < 2**32:
        raise ValueError(f"seed must be an integer between 0 and 2**32 - 1, got {seed!r}")
    return int(seed)


def window(size: int, take_max: bool) -> tuple[int, int]:
    """Offsets (lo, hi) of a `size`-wide window: it covers -lo .. hi.

    scipy.ndimage's convention, so that closing and opening match
    ``grey_closing``/``grey_opening(size=(n, n))``: erosion covers
    -(n // 2) .. (n - 1) // 2 and dilation the reflected window; the two
    differ only for even n.
    """
    if take_max:
        return (size - 1) // 2, size // 2
    return size // 2, (size - 1) // 2


def _pass(rt: Runtime, source, target, rows, cols, channels, lo, hi, axis, take_max):
    kernel = rt.kernel(_SOURCE, "min_max_pass", stages._channel_options(channels))
    kernel(rt.queue, stages._grid(cols, rows), None, source, target, np.int32(rows),
           np.int32(cols), np.int32(lo), np.int32(hi), np.int32(axis), np.int32(take_max))


def grey_filter(rt: Runtime, colour, rows: int, cols: int, channels: int, size: int,
                take_max: bool):
    """Grey-level erosion (min) or dilation (max) over a size x size square."""
    lo, hi = window(size, take_max)
    nbytes = rows * cols * channels * 4
    scratch, output = stages.empty(rt, nbytes), stages.empty(rt, nbytes)
    _pass(rt, colour, scratch, rows, cols, channels, lo, hi, 1, take_max)
    _pass(rt, scratch, output, rows, cols, channels, lo, hi, 0, take_max)
    return output


def close_open(rt: Runtime, colour, rows: int, cols: int, channels: int, size: int):
    """Closing (dilation, erosion) then opening (erosion, dilation); a new buffer.

    The two erosions in the middle compose into one with twice the offsets:
    the windows add, and clamping to the image commutes with that (the result
    is the same, one pass per axis cheaper).
    """
    nbytes = rows * cols * channels * 4
    first, second = stages.empty(rt, nbytes), stages.empty(rt, nbytes)
    if size == 1:  # a 1x1 window is the identity
        _copy(rt, colour, first, nbytes)
        return first
    d_lo, d_hi = window(size, True)
    e_lo, e_hi = window(size, False)
    steps = [(d_lo, d_hi, True), (2 * e_lo, 2 * e_hi, False), (d_lo, d_hi, True)]
    source, target = colour, first
    for lo, hi, take_max in steps:
        for axis in (1, 0):
            _pass(rt, source, target, rows, cols, channels, lo, hi, axis, take_max)
            source, target = target, (second if target is first else first)
    return source


def _copy(rt: Runtime, source, target, nbytes: int):
    _cl().enqueue_copy(rt.queue, target, source, byte_count=nbytes)


def noise_fields(rt: Runtime, rows: int, cols: int, seed: int):
    """Device buffers (paper, turbulence), float32 (rows, cols), values in [0, 1]."""
    seed = _check_seed(seed)
    paper, turbulence = stages.empty(rt, rows * cols * 4), stages.empty(rt, rows * cols * 4)
    kernel = rt.kernel(_SOURCE, "noise_fields", stages._channel_options(1))
    kernel(rt.queue, stages._grid(cols, rows), None, paper, turbulence, np.int32(rows),
           np.int32(cols), np.uint32(seed))
    return paper, turbulence


def pigment_density(rt: Runtime, colour, rows: int, cols: int, channels: int, *,
                    paper: float, turbulence: float, edges: float, seed: int, output=None):
    """Bousseau's density modification of every colour channel; alpha is copied."""
    if output is None:
        output = stages.empty(rt, rows * cols * channels * 4)
    kernel = rt.kernel(_SOURCE, "pigment_density", stages._channel_options(channels))
    kernel(rt.queue, stages._grid(cols, rows), None, colour, output, np.int32(rows),
           np.int32(cols), np.uint32(_check_seed(seed)),
           np.float32(_check_strength("paper", paper)),
           np.float32(_check_strength("turbulence", turbulence)),
           np.float32(_check_strength("edges", edges)))
    return output


def watercolor_on_device(rt: Runtime, colour_buffer, rows: int, cols: int, channels: int, *,
                         size: int = 5, full: bool = False, paper: float = 0.25,
                         turbulence: float = 0.35, edges: float = 0.6, seed: int = 0):
    """`watercolor` on a float32 interleaved device buffer; returns a new one.

    `colour_buffer` is only read.  See `watercolor` for the options.
    """
    size = _check_size(size)
    strengths = dict(paper=_check_strength("paper", paper),
                     turbulence=_check_strength("turbulence", turbulence),
                     edges=_check_strength("edges", edges))
    seed = _check_seed(seed)
    filtered = close_open(rt, colour_buffer, rows, cols, channels, size)
    if not full or not any(strengths.values()):
        return filtered
    return pigment_density(rt, filtered, rows, cols, channels, seed=seed, **strengths)


def watercolor(image, *, size=5, full=False, paper=0.25, turbulence=0.35, edges=0.6, seed=0,
               device=None):
    """Watercolor rendering of an image (thesis ch. 5, after Bousseau et al. 2006).

    The thesis's filter is a morphological closing then opening over a
    square, which merges small features into flat pigment-like patches.
    ``full=True`` adds Bousseau's pigment-density effects: paper grain,
    pigment turbulence and darkened edges.

    Parameters
    ----------
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        Grey, grey+alpha, RGB or RGBA; uint8, uint16 or float.  Every
        channel, alpha included, goes through the morphology; alpha is not
        darkened.
    size : int, optional
        Side of the square structuring element in pixels, 1-63; 1 leaves the
        image unchanged.  Even sides follow scipy.ndimage's window origin.
    full : bool, optional
        Also modulate the pigment density.  False is the thesis's filter;
        True with all three strengths 0 gives exactly the same result.
    paper : float, optional
        Strength (>= 0) of the paper grain; 0 turns it off.  Used only with
        ``full=True``, like `turbulence` and `edges`.
    turbulence : float, optional
        Strength (>= 0) of the low-frequency pigment turbulence; 0 turns it off.
    edges : float, optional
        Strength (>= 0) of the edge darkening; 0 turns it off.
    seed : int, optional
        Seed (0 to 2**32 - 1) of the paper and turbulence noise; the same
        seed gives the same texture on every run and device.
    device : str, optional
        Device index or name substring; see `pixmig devices`.

    Returns
    -------
    ndarray
        Same shape and dtype as `image`.  With ``full=False`` float values
        are not clipped; with ``full=True`` colours are clipped to [0, 1].
        Integer outputs round half to even and saturate (kernels/store.h).

    Notes
    -----
    The density modification is Bousseau et al.'s ``C' = C - (C - C^2)(d -
    1)`` with ``d = 1 + paper (P - 1/2) + turbulence (T - 1/2) + edges E``:
    P and T are value-noise fields hashed from `seed` on the device, E is
    the Sobel gradient magnitude of the filtered luminance over 4, clipped
    to [0, 1].  ``d > 1`` darkens a colour and ``d < 1`` lightens it; black
    and white are left as they are.

    Examples
    --------
    >>> import numpy as np
    >>> from pixmig_cl import watercolor
    >>> image = np.zeros((32, 32, 3), np.uint8)
    >>> watercolor(image, size=5).shape
    (32, 32, 3)
    """
    size = _check_size(size)
    strengths = dict(paper=_check_strength("paper", paper),
                     turbulence=_check_strength("turbulence", turbulence),
                     edges=_check_strength("edges", edges))
    seed = _check_seed(seed)
    colour, dtype, grey = _as_float_image(image)
    rows, cols, channels = colour.shape
    rt = get_runtime(device)
    if colour.nbytes > rt.max_alloc():
        raise ValueError(
            f"the {cols}x{rows} image needs {colour.nbytes / 2**20:.0f} MiB as float32, more "
            f"than the largest buffer {rt.entry.name} allows "
            f"({rt.max_alloc() / 2**20:.0f} MiB); use a smaller image")
    result_buf = watercolor_on_device(rt, stages.to_device(rt, colour), rows, cols, channels,
                                      size=size, full=bool(full), seed=seed, **strengths)
    out_dtype = _device_dtype(dtype)
    shape = (rows, cols, channels)
    if out_dtype == np.float32:
        result = stages.from_device(rt, result_buf, shape, np.float32)
    else:
        result, output = stages.host_output(rt, shape, out_dtype)
        store = rt.kernel(_SOURCE, "store_image", stages._channel_options(1, out_dtype))
        count = rows * cols * channels
        store(rt.queue, (count,), None, result_buf, output, np.int32(count))
        stages.finish_host_output(rt, output, result)
    if grey:
        result = result[:, :, 0]
    return result if result.dtype == dtype else result.astype(dtype)
