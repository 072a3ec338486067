"""Bilateral roundup filtering (thesis §3.2.2-3.2.3): image in, image out.

One roundup pass: every output pixel c (colour I(c), position X(c) on the
sample plane) looks at the ``region`` x ``region`` square of sample pixels
around the sample nearest to X(c), weighs each sample p by

    W(p) = alpha |I(p) - I(c)| + |X(p) - X(c)| + edge_penalty |G(p)|

(colours and the Sobel gradient G on the 0-255 scale, positions in sample
pixels), keeps the ``mask`` samples with the smallest W (ties: row-major
order) and outputs their mean colour.  See kernels/roundup.cl.

`roundup` runs the thesis's upsampling pipeline: optional pre-filter of the
original (mask 6, region 7), bicubic upsampling, a first pass that is either
cross-filtered against the original (``cross=True``) or on the bicubic image,
then ``passes - 1`` further passes on the previous result.

The pre-filter is plain bilateral roundup, Eq. 3.2 (the thesis's "relatively
small mask size (in the range of 5-7 pixels)" on the original, §3.2.3), with
the caller's alpha, which the thesis gives no separate value for, and never
the edge term: Eq. 3.6 penalises the blurry band that upsampling interpolates
along edges, which the original does not have, and the thesis notes that it
removes thin features (§3.3).  ``edge_penalty`` applies only to the passes
that sample the upsampled image: every pass with ``cross=False``, the second
and later with ``cross=True``.  The cross pass samples the original too, so
it gets the term no more than the pre-filter does (with it, a 2-pixel line of
the original, all of whose pixels have a high gradient, vanished at
edge_penalty 0.05); with ``cross=True`` and ``passes=1`` the term does nothing.
"""

from __future__ import annotations

import math

import numpy as np

from . import stages
from .checks import ParameterError, _is_number, check_bool, check_float, check_int, keyword_checked
from .runtime import Runtime

MAX_REGION = 31
MAX_MASK = 256
PREFILTER_MASK = 6
PREFILTER_REGION = 7
MAX_TABLE = 1 << 22  # floats in the position-distance table of one pass
LOCAL_SIZE = (16, 1)  # work-group of the roundup kernel


def default_region(mask: int) -> int:
    """The odd side nearest to sqrt(9 * mask), at least 3 and at most 31."""
    side = math.sqrt(9.0 * mask)
    odd = 2 * int(math.floor((side - 1.0) / 2.0 + 0.5)) + 1
    return int(min(max(odd, 3), MAX_REGION))


def check_settings(mask, region, alpha, passes, edge_penalty,
                   cross=True) -> tuple[int, int, float, int, float]:
    """Validated (mask, region, alpha, passes, edge_penalty); region None -> default.

    An edge penalty where no pass samples the upsampled image (cross, one
    pass) would do nothing, and is refused."""
    mask = check_int("mask", mask, low=1, high=MAX_MASK)
    if region is None:
        region = default_region(mask)
    if not _is_number(region) or region != region // 1 or region < 1 or region % 2 == 0 \
            or region > MAX_REGION:
        raise ParameterError(f"region must be an odd whole number from 1 to {MAX_REGION}, got "
                             f"{region!r}; leave it out for the default")
    region = int(region)
    if region * region < mask:
        raise ParameterError(f"mask larger than region: a {region}x{region} region holds "
                         f"{region * region} samples, fewer than the mask's {mask}; "
                         f"use a larger region or a smaller mask")
    alpha = check_float("alpha", alpha, low=0)
    passes = check_int("passes", passes, low=1)
    edge_penalty = check_float("edge_penalty", edge_penalty, low=0)
    if edge_penalty > 0 and passes == 1 and check_bool("cross", cross):
        raise ParameterError("edge_penalty acts on the passes that sample the upsampled image, "
                             "and a cross-filtered single pass samples only the original: "
                             "use passes=2 or more, or cross=False")
    return mask, region, alpha, passes, edge_penalty


def _row_lanes(region: int) -> int:
    """ROW_BITS of kernels/roundup.cl: the vector lanes (NV * VW) of a region row."""
    lanes = 4 if region <= 4 else 8 if region <= 8 else 16
    return -(-region // lanes) * lanes


def _plane_pitch(s_cols: int, region: int) -> int:
    """Row pitch of roundup_planes: s_cols plus the kernel's vector padding (ROW_BITS),
    rounded up to 16 floats."""
    return -(-(s_cols + _row_lanes(region)) // 16) * 16


def _search_bounds(mask: int) -> tuple[float, int]:
    """Where kernels/roundup.cl starts its search for the mask-th smallest weight.

    lower: k / 2 (k = isqrt(mask - 1)), less 0.1 %: the open disk of radius
    k / 2 around any centre lies in an open square of side k, which holds at most
    k^2 < mask sample positions, and every weight is at least its position
    distance, so fewer than `mask` weights lie below it (the 0.1 % covers the
    float rounding of the distances).  Exactness needs only that the bounds hold
    the mask-th smallest weight: any such bounds select the same samples.
    block_half: the smallest b with (2b + 1)^2 >= mask; the block of that side
    around the nearest sample bounds the mask-th smallest weight from above
    where it lies on the image (and in the region).
    """
    mask = int(mask)
    lower = math.isqrt(max(mask - 1, 0)) / 2.0 * 0.999
    block_half = 0
    while (2 * block_half + 1) ** 2 < mask:
        block_half += 1
    return lower, block_half


def roundup_pass(rt: Runtime, samples, s_rows: int, s_cols: int, channels: int, centres,
                 scale: int, mask: int, region: int, alpha: float, edge_penalty: float = 0.0,
                 out_dtype=np.float32, output=None, progress=None):
    """One roundup pass on device buffers.

    `samples` is the (s_rows, s_cols) sample plane, `centres` the centre
    plane of (s_rows*scale, s_cols*scale) pixels (scale 1 and the same buffer
    for a plain, non-cross pass).  Returns the output buffer (centre-plane
    shape, `out_dtype`).  Arguments are not validated here; see `check_settings`.
    `progress(done, total)` reports the kernel's bands (`stages.enqueue_in_bands`).
    """
    c_rows, c_cols = s_rows * scale, s_cols * scale
    if output is None:
        output = stages.empty(rt, c_rows * c_cols * channels * np.dtype(out_dtype).itemsize)
    region = int(region)
    options = stages._channel_options(channels, out_dtype) + (f"-DREGION={region}",)
    plane_args = [samples]
    if edge_penalty > 0:
        options += ("-DEDGE_PENALTY",)
        plane_args.append(stages.sobel_gradient(rt, samples, s_rows, s_cols, channels))
    # One padded plane per channel (+ the edge term); see kernels/roundup.cl.
    pitch = _plane_pitch(s_cols, region)
    n_planes = channels + (1 if edge_penalty > 0 else 0)
    planes = stages.empty(rt, n_planes * s_rows * pitch * 4)
    rt.kernel("roundup.cl", "roundup_planes", options)(
        rt.queue, *stages.launch(rt, pitch, s_rows), *plane_args, planes,
        np.int32(s_rows), np.int32(s_cols), np.int32(pitch), np.float32(edge_penalty * 255.0))
    # Position distances as a table where they are exact (power-of-two scales).
    phases, distances = 0, planes
    row_bits = _row_lanes(region)
    if scale & (scale - 1) == 0 and scale * scale * region * row_bits <= MAX_TABLE:
        phases = scale
        distances = stages.empty(rt, phases * phases * region * row_bits * 4)
        rt.kernel("roundup.cl", "roundup_distances", options)(
            rt.queue, (row_bits, region, phases * phases), None, distances,
            np.int32(scale), np.int32(phases))
    lower, block_half = _search_bounds(mask)
    kernel = rt.kernel("roundup.cl", "roundup", options)
    # A small, fixed work-group: PoCL keeps each work-item's private arrays
    # (4 KiB with region 31) for the whole group on a thread's stack, which
    # larger groups of its own choosing overflowed.
    args = (samples, planes, centres, output, np.int32(s_rows), np.int32(s_cols),
            np.int32(c_rows), np.int32(c_cols), np.int32(pitch), np.int32(scale), np.int32(mask),
            np.float32(alpha * 255.0), distances, np.int32(phases), np.float32(lower),
            np.int32(block_half))
    stages.enqueue_in_bands(rt, kernel, *stages.launch(rt, c_cols, c_rows, LOCAL_SIZE), args,
                            work_per_item=region * region, progress=progress)
    return output


def roundup_on_device(rt: Runtime, colour, rows: int, cols: int, channels: int, scale: int, *,
                      mask: int = 25, region: int | None = None, alpha: float = 0.15,
                      passes: int = 2, cross: bool = True, prefilter: bool = False,
                      edge_penalty: float = 0.0, out_dtype=np.float32, output=None,
                      progress=None):
    """The whole `roundup` pipeline on a float32 device buffer; returns the output buffer.

    `progress(done, total)` reports the passes' kernels as they are done (the
    pre-filter, on the small original, is not counted)."""
    mask, region, alpha, passes, edge_penalty = check_settings(
        mask, region, alpha, passes, edge_penalty, cross)
    if prefilter:
        # Eq. 3.2 only: the edge term is for the upsampled image's blurry band (module doc).
        colour = roundup_pass(rt, colour, rows, cols, channels, colour, 1, PREFILTER_MASK,
                              PREFILTER_REGION, alpha)
    big = stages.resample(rt, colour, rows, cols, channels, scale, "bicubic", np.float32)
    out_rows, out_cols = rows * scale, cols * scale
    current = None
    for index in range(passes):
        last = index == passes - 1
        dtype, target = (out_dtype, output) if last else (np.float32, None)
        part = stages.progress_part(progress, index, passes)
        if index == 0 and cross:
            # Samples from the original: no interpolated band, no edge term (module doc).
            current = roundup_pass(rt, colour, rows, cols, channels, big, scale, mask, region,
                                   alpha, 0.0, dtype, target, part)
        else:
            source = big if index == 0 else current
            current = roundup_pass(rt, source, out_rows, out_cols, channels, source, 1, mask,
                                   region, alpha, edge_penalty, dtype, target, part)
    return current


def _misplaced(unknown) -> str:
    """Where a name roundup does not take belongs (`upsample.elsewhere`)."""
    from .upsample import elsewhere

    return elsewhere(unknown, (), "roundup")


@keyword_checked(advice=_misplaced)
def roundup(image, scale, *, mask=25, region=None, alpha=0.15, passes=2, cross=True,
            prefilter=False, edge_penalty=0.0, device=None, tile=None):
    """Upsample by `scale` with bicubic interpolation and bilateral roundup filtering.

    Parameters
    ----------
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        uint8, uint16, bool or float (floats taken as 0-1 for the colour weight).
    scale : int
        Upsampling factor U, 1-32 (1 filters without upsampling).
    mask : int, default 25
        n, the number of samples averaged per pixel (1-256).
    region : int, optional
        Odd side of the square sampling region (<= 31); default the odd
        integer nearest sqrt(9 * mask), e.g. 15 for mask 25.
    alpha : float, default 0.15
        Weight of the colour distance (0-255 scale) against the distance in
        pixels; 0 makes a disk mean, the thesis uses 0.1-0.2.
    passes : int, default 2
        Roundup passes; the second and later run on the previous result.
    cross : bool, default True
        First pass samples the original image at the bicubic pixels'
        fractional positions (thesis "cross-filtering"); else it filters the
        bicubic image itself.
    prefilter : bool, default False
        First filter the original with mask 6, region 7 and the same alpha:
        plain roundup (Eq. 3.2), without the edge penalty.
    edge_penalty : float, default 0.0
        gamma, the weight of the sample's Sobel gradient magnitude (0-255;
        Eq. 3.6) in the passes that sample the upsampled image; the
        pre-filter and the cross pass, which sample the original, do not
        use it (so with ``cross=True`` it acts from the second pass on).
    device : str or int, optional
        Device index or name substring; see `pixmig devices`.
    tile : int, optional
        Tile side in input pixels (default: from the device's memory); see
        `pixmig_cl.tiling`.

    Returns
    -------
    ndarray
        Shape (rows*U, cols*U[, channels]) in the input's dtype; integer
        outputs saturate, floats are not clipped.

    Raises
    ------
    ParameterError, ValueError
        As `upsample`'s: a bad keyword, named, before any work; an unsupported
        image.

    Warns
    -----
    UserWarning
        When the image is so small that it clips the sampling window to
        fewer than twice the mask's samples (a 1 x N strip, an icon): the
        mean then flattens the picture, and the message names a mask that
        keeps the detail.

    Examples
    --------
    >>> import numpy as np
    >>> from pixmig_cl import roundup
    >>> image = np.zeros((24, 24), np.uint8)
    >>> image[:, 12:] = 255                          # a step edge
    >>> big = roundup(image, 2)
    >>> big.shape, int(big[:, :20].max()), int(big[:, 28:].min())   # no halo either side
    ((48, 48), 0, 255)
    """
    from .tiling import TiledUpsample

    settings = dict(mask=mask, region=region, alpha=alpha, passes=passes,
                    edge_penalty=edge_penalty, cross=cross, prefilter=prefilter)
    return TiledUpsample(image, scale, method="roundup", device=device, tile=tile,
                         **settings).run()
