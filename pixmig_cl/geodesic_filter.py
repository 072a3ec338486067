"""Cumulative range geodesic filtering (thesis §3.2.1, Eq. 3.1; Mould 2013).

For every output pixel 0 (colour I(0)) a mask grows from a seed pixel by
Dijkstra's algorithm over 4-neighbours: the seed costs 0, reaching h from a
mask pixel g costs

    cost(g) + |I(h) - I(0)| + gamma |I(h) - I(g)|

(Euclidean colour distance over all channels), a candidate's cost drops if it
is reached more cheaply before it is popped, and the cheapest candidate
(ties: lower row-major index) joins the mask.  After ``mask`` pixels the
output is their mean colour.  Scaling the colours (0-1 or 0-255) scales every
cost alike, so the masks do not depend on it.

Bound: a mask grows only inside the window of Chebyshev radius
`radius(mask)` = min(n - 1, max(4, ceil(1.5 sqrt(n))) + 2) around its seed (10
for n = 25, 17 for 100, 26 for 256); pixels beyond it are never candidates.
Masks of up to 7 pixels are never clipped (a mask of n lies within n - 1);
larger ones only where they would run that far out along a thin path.  The
window clipped to the image holds at least min(rows, r + 1) * min(cols, r + 1)
pixels (r = radius), >= n on images at least r + 1 pixels high and wide; on
thinner ones a mask may end early, with the pixels its window holds.  See
kernels/geodesic.cl.

`geodesic` upsamples by U with Keys bicubic interpolation, then filters either
cross-filtered against the original (``cross=True``, the default: I(0) is the
bicubic colour of the output pixel, the seed the original pixel nearest to its
position ((x + 0.5) / U - 0.5, (y + 0.5) / U - 0.5), the mask grows over the
original's pixels) or on the bicubic image itself (centres, seed and mask all
on the bicubic plane).
"""

from __future__ import annotations

import math

import numpy as np

from . import stages
from .checks import ParameterError, check_float, check_int, keyword_checked
from .runtime import Runtime

MAX_MASK = 256
# Work-group shape: explicit, fixed (the kernel is built for it) and small,
# because every work-item holds up to ~30 KiB of private state (mask 256), and
# PoCL, left to choose, makes groups of thousands whose private arrays
# overflow its thread stacks (a segfault).
_LOCAL = (8, 8)
# One seed per work-group: PoCL then keeps the private arrays at fixed stack
# offsets instead of one copy per work-item of the group (7.1 s against 8.0 s
# with 8 x 8 at 512^2, 8x; the per-pixel kernel gains nothing from it).
_BLOCK_LOCAL = (1, 1)
# Private bytes the per-pixel kernel holds at mask 256 (cost and where arrays).
_BLOCK_STATE_LIMIT = 32 * 1024


def radius(mask: int) -> int:
    """Chebyshev radius of the window around the seed that a mask may grow in.

    min(mask - 1, max(4, ceil(1.5 sqrt(mask))) + 2): 4 for mask 5, 10 for 25,
    17 for 100, 26 for 256.  A mask of n always lies within n - 1 of its seed,
    so up to 7 pixels nothing is clipped; see kernels/geodesic.cl.
    """
    mask = int(mask)
    return max(0, min(mask - 1, max(4, math.ceil(1.5 * math.sqrt(mask))) + 2))


def _block_state_bytes(mask: int, channels: int) -> int:
    """Private bytes per work-item of kernels/geodesic.cl's geodesic_block."""
    side = 2 * radius(mask) + 3
    pool = 3 * mask + 2
    pool_bytes = (pool + 4) // 4 * 32  # POOL_CAP + 1 entries in whole ulong4s
    return side * side * 4 * (channels + 5) + pool_bytes + (mask + pool + 1) * 4


def _node_band(mask: int) -> int:
    """Window rows either side of the seed whose node costs geodesic_block makes up front.

    isqrt(mask) // 2 + 2 (4 for mask 25), where nearly every mask stays; the
    other rows get theirs when a mask first reaches next to them: 6.5-6.8 s
    instead of 7.2 s for 512^2 at 8x (bands of 2, 3 and 5 rows: 6.8-7.1 s).
    """
    return min(radius(mask), math.isqrt(mask) // 2 + 2)


def _use_block_kernel(rt: Runtime, scale: int, mask: int, channels: int) -> bool:
    """Whether to grow the masks one seed (scale x scale output pixels) per work-item.

    Both kernels give the same output bit for bit.  The block kernel shares
    one window load among the pixels of a seed, which pays on CPUs from
    scale 2 on; its private state (cost, colours, steps and node costs of the
    window) must stay within _BLOCK_STATE_LIMIT, the per-pixel kernel's worst
    case, which PoCL's thread stacks are known to hold.  GPUs keep one pixel
    per work-item: 64x more of them and a quarter of the private memory.
    """
    return (scale >= 2 and rt.entry.kind != "GPU"
            and _block_state_bytes(mask, channels) <= _BLOCK_STATE_LIMIT)


def check_settings(mask, gamma) -> tuple[int, float]:
    """Validated (mask, gamma); a gamma other than 1 with mask 1 (nothing grows,
    so it would do nothing) is refused."""
    mask, gamma = check_int("mask", mask, low=1, high=MAX_MASK), check_float("gamma", gamma, low=0)
    if mask == 1 and gamma != 1.0:
        raise ParameterError("gamma weighs the steps of a growing mask, and mask=1 is the "
                             "seed pixel alone: leave gamma out, or use mask=2 or more")
    return mask, gamma


def geodesic_pass(rt: Runtime, samples, s_rows: int, s_cols: int, channels: int, centres,
                  scale: int, mask: int, gamma: float, out_dtype=np.float32, output=None,
                  progress=None):
    """One geodesic filter pass on device buffers.

    `samples` is the (s_rows, s_cols) plane the masks grow over, `centres` the
    centre plane of (s_rows*scale, s_cols*scale) pixels (scale 1 and the same
    buffer for a plain pass).  Returns the output buffer (centre-plane shape,
    `out_dtype`).  Arguments are not validated here; see `check_settings`.
    `progress(done, total)` reports the kernel's bands (`stages.enqueue_in_bands`).
    """
    c_rows, c_cols = s_rows * scale, s_cols * scale
    if output is None:
        output = stages.empty(rt, c_rows * c_cols * channels * np.dtype(out_dtype).itemsize)
    options = stages._channel_options(channels, out_dtype) + (
        f"-DMASK={int(mask)}", f"-DRADIUS={radius(mask)}")
    # Work per item for launch banding: a mask's growth costs about 16 x mask.
    if _use_block_kernel(rt, scale, mask, channels):
        name, local, work = "geodesic_block", _BLOCK_LOCAL, (s_cols, s_rows)
        options += (f"-DNODE_BAND={_node_band(mask)}",)
        item_work = 16 * mask * scale * scale
    else:
        # (8, 8) where the device takes it; a row of 64 on one whose groups are 1-D
        # in practice (CL_DEVICE_MAX_WORK_ITEM_SIZES, e.g. 1024 x 1 x 1).
        local = _LOCAL if stages.fits_items(rt, _LOCAL) else (64, 1)
        name, work = "geodesic", (c_cols, c_rows)
        item_work = 16 * mask
    options += (f"-DLOCAL_X={local[0]}", f"-DLOCAL_Y={local[1]}")
    # gamma |I(h) - I(g)| for every right and down neighbour pair.
    edges = stages.empty(rt, 2 * s_rows * s_cols * 4)
    rt.kernel("geodesic.cl", "geodesic_edges", options)(
        rt.queue, *stages.launch(rt, s_cols, s_rows), samples, edges,
        np.int32(s_rows), np.int32(s_cols), np.float32(gamma))
    kernel = rt.kernel("geodesic.cl", name, options)
    grid = tuple(-(-n // l) * l for n, l in zip(work, local))
    args = (samples, edges, centres, output, np.int32(s_rows), np.int32(s_cols),
            np.int32(c_rows), np.int32(c_cols), np.int32(scale))
    stages.enqueue_in_bands(rt, kernel, grid, local, args, work_per_item=item_work,
                            progress=progress)
    return output


def geodesic_on_device(rt: Runtime, colour, rows: int, cols: int, channels: int, scale: int, *,
                       mask: int = 25, gamma: float = 1.0, cross: bool = True,
                       out_dtype=np.float32, output=None, progress=None):
    """Bicubic upsampling then the geodesic filter, on a float32 device buffer.

    Returns the output buffer ((rows*scale, cols*scale, channels), `out_dtype`);
    `progress(done, total)` reports the filter's kernel as it is done.
    """
    mask, gamma = check_settings(mask, gamma)
    big = stages.resample(rt, colour, rows, cols, channels, scale, "bicubic", np.float32)
    if cross:
        return geodesic_pass(rt, colour, rows, cols, channels, big, scale, mask, gamma,
                             out_dtype, output, progress)
    return geodesic_pass(rt, big, rows * scale, cols * scale, channels, big, 1, mask, gamma,
                         out_dtype, output, progress)


def _misplaced(unknown) -> str:
    """Where a name geodesic does not take belongs (`upsample.elsewhere`)."""
    from .upsample import elsewhere

    return elsewhere(unknown, (), "geodesic")


@keyword_checked(advice=_misplaced)
def geodesic(image, scale, *, mask=25, gamma=1.0, cross=True, device=None, tile=None):
    """Upsample by `scale` with bicubic interpolation and cumulative range geodesic filtering.

    Parameters
    ----------
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        uint8, uint16, bool or float (taken as 0-1 for the colour steps).
    scale : int
        Upsampling factor U, 1-32 (1 filters without upsampling).
    mask : int, default 25
        n, the number of pixels grown and averaged per output pixel (1-256).
        Growth is bounded to a window of Chebyshev radius `radius(mask)`
        around the seed (10 for 25, 17 for 100, 26 for 256).
    gamma : float, default 1.0
        Weight of the step distance |I(h) - I(g)| against the distance to the
        centre colour |I(h) - I(0)| (Eq. 3.1); finite, >= 0.  With ``mask=1``
        nothing grows, and a gamma other than 1 is refused.
    cross : bool, default True
        Grow the masks over the original's pixels, seeded at the original
        pixel nearest each output pixel, with the bicubic colour as I(0)
        (default); else filter the bicubic image itself.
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
        As `roundup`'s: an image too small for the mask's window (here the
        window the mask may grow in, `radius`).

    Examples
    --------
    >>> import numpy as np
    >>> from pixmig_cl import geodesic
    >>> image = np.zeros((24, 24, 3), np.float32)
    >>> image[12:] = (0.2, 0.4, 0.8)                 # a horizontal edge
    >>> big = geodesic(image, 2)
    >>> big.shape, big.dtype, float(big[:20].max()), round(float(big[28:, :, 2].min()), 6)
    ((48, 48, 3), dtype('float32'), 0.0, 0.8)
    """
    from .tiling import TiledUpsample

    return TiledUpsample(image, scale, method="geodesic", device=device, tile=tile, mask=mask,
                         gamma=gamma, cross=cross).run()
