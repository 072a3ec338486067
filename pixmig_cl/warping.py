"""Painterly warping (thesis ch. 5): SLIC regions, random per-region springs,
mass-spring relaxation on the original plane, then a painterly filter."""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, fields, replace

import numpy as np

from . import stages
from .checks import (ParameterError, check_bool, check_callback, check_float, check_int,
                     check_seed, keyword_checked, unknown_names)
from .runtime import check_device_spec, choose_device, get_runtime
from .tiling import check_lattice_fits
from .upsample import (_as_float_image, _as_input_dtype, _check_fits, _device_dtype,
                       colour_channels, has_alpha, premultiply)

STYLES = ("none", "watercolor", "watercolor-full")

#: Says which seed `warp` drew when it was given none, so the picture can be made again.
log = logging.getLogger("pixmig_cl")


#: Beyond it the stable steps (`_substeps`) would take too long: 100 needs 7 a step.
MAX_STRENGTH = 100.0
MAX_SUBSTEPS = stages.MAX_SUBSTEPS
MAX_UNBUCKLE = 64  # rounds of the unbuckling filter
#: Thesis-sized regions (S = 20-80 input px) of `warp --scale U` are U times larger;
#: the time does not grow with S (2048^2: 8.8 s at S 80, 7.5 s at 640).
MAX_SEGMENT_SIZE = 4000.0


@dataclass(frozen=True)
class WarpParams:
    """Parameters of the warp; lengths in pixels of the image being warped.

    ``rest_min`` and ``rest_spread`` are x_min and x_d of Eq. 5.2 (rest lengths
    range over rest_min .. rest_min + 2 rest_spread), ``alpha`` its exponent,
    ``strength`` the gamma of Eq. 5.3.
    """
    segment_size: float = 40.0
    compactness: float = 150.0
    rest_min: float = 0.1
    rest_spread: float = 0.9
    alpha: float = 0.5
    strength: float = 2.0
    iterations: int = 50
    smooth: bool = True
    smooth_range: float = 20.0 / 255.0  # sigma_r of the smoothing, colour 0-1
    # Lighter than ch. 4's mu = 1: regions move as wholes, a slow mode that a
    # heavily damped lattice does not finish in 50 steps (mean move 0.8 px
    # at mu = 1 against 1.65 px at 0.3, S = 40, gamma = 2; docs/DESIGN.md).
    damping: float = 0.3
    time_step: float = 0.5
    max_step: float = 0.5
    # Four-neighbour springs give the lattice no shear stiffness: a region
    # hemmed in by its neighbours buckles at the node scale (15 % of the
    # triangles folded on chelsea, the texture shredded).  Rounds of a
    # binomial filter over the relaxed displacements remove it; 0 = the
    # thesis's lattice as relaxed (docs/DESIGN.md).
    unbuckle: int = 2

    def check(self) -> "WarpParams":
        """A copy with every field checked and typed; ParameterError names a bad one."""
        params = replace(
            self,
            segment_size=check_float("segment_size", self.segment_size, low=4,
                                     high=MAX_SEGMENT_SIZE),
            compactness=check_float("compactness", self.compactness, above=0),
            rest_min=check_float("rest_min", self.rest_min, above=0),
            rest_spread=check_float("rest_spread", self.rest_spread, low=0),
            alpha=check_float("alpha", self.alpha, low=0, high=1),
            strength=check_float("strength", self.strength, low=0, high=MAX_STRENGTH),
            iterations=check_int("iterations", self.iterations, low=0),
            smooth_range=check_float("smooth_range", self.smooth_range, above=0),
            damping=check_float("damping", self.damping, low=0),
            time_step=check_float("time_step", self.time_step, above=0),
            max_step=check_float("max_step", self.max_step, above=0),
            unbuckle=check_int("unbuckle", self.unbuckle, low=0, high=MAX_UNBUCKLE),
            smooth=check_bool("smooth", self.smooth))
        return params


SEGMENT_BACKENDS = ("opencl", "scikit-image")
SEGMENT_DISTANCES = ("quadrature", "sum")
SLIC_ITERATIONS = 10
#: Pieces of a region smaller than this share of a grid cell's area join a
#: neighbour (scikit-image's min_size_factor).
MIN_REGION_SHARE = 0.5


@keyword_checked
def segment(image, *, segment_size=40.0, compactness=150.0, distance="quadrature",
            backend="opencl", device=None):
    """SLIC superpixels with the thesis's weights (Eq. 5.1).

    Parameters
    ----------
    image : ndarray, shape (rows, cols[, channels])
        Grey, grey+alpha, RGB or RGBA; uint8, uint16, bool or float (taken
        as 0-1).  Alpha is not a channel of the distance, but the colour is
        premultiplied by it first: colour hidden under alpha 0 cannot shape
        the regions, and half-transparent colour counts half.
    segment_size : float, default 40.0
        Approximate superpixel diameter S in pixels, 4 to 4000 (the thesis
        uses 20-80).
    compactness : float, default 150.0
        m of Eq. 5.1, for colours on the 0-255 scale.
    distance : {"quadrature", "sum"}, default "quadrature"
        How the colour distance (0-255) and (m/S) times the distance in pixels
        combine: "quadrature" (default) as Achanta et al. 2012, sqrt(a^2 + b^2),
        which gives compact regions; "sum", a + b, as Eq. 5.1 writes it, whose
        boundaries follow texture more (docs/DESIGN.md).
    backend : {"opencl", "scikit-image"}, default "opencl"
        "opencl" (default) runs pixmig's SLIC kernels on the device;
        "scikit-image" runs ``skimage.segmentation.slic`` (quadrature only), as
        pixmig did before 2026-12-13: the same seed then gives the same
        picture of a colour image as it did (a grey one is seen as its RGB
        copy since 2026-12-14, `seen_as_rgb`).
    device : str or int, optional
        The OpenCL device, as in `upsample`; only for the "opencl" backend.

    Returns
    -------
    labels : ndarray of int32, shape (rows, cols)
        Region index of every pixel, from 0, numbered in the raster order of
        the regions' first pixels; every region is 4-connected.

    Raises
    ------
    ParameterError, ValueError
        As `upsample`'s: a bad keyword, named, before any work; an unsupported
        image.

    Notes
    -----
    Centres start on a grid of about S px; 10 rounds assign every pixel to
    the nearest of the 9 centres of the grid cells around its own (gSLIC's
    gather form) and move every centre to its members' centroid.  Then every
    4-connected piece of a label is a region, and one smaller than half a grid
    cell (about S^2 / 2) joins its largest neighbour.  See docs/DESIGN.md.

    Examples
    --------
    >>> import numpy as np
    >>> from pixmig_cl import segment
    >>> flat = np.full((40, 60, 3), 128, np.uint8)   # a flat picture: the grid cells
    >>> labels = segment(flat, segment_size=20)
    >>> labels.shape, int(labels.max()) + 1
    ((40, 60), 6)
    """
    segment_size = check_float("segment_size", segment_size, low=4, high=MAX_SEGMENT_SIZE)
    compactness = check_float("compactness", compactness, above=0)
    if not isinstance(backend, str) or backend not in SEGMENT_BACKENDS:
        raise ParameterError(f"backend must be one of {', '.join(SEGMENT_BACKENDS)}, "
                             f"got {backend!r}")
    if not isinstance(distance, str) or distance not in SEGMENT_DISTANCES:
        raise ParameterError(f"distance must be one of {', '.join(SEGMENT_DISTANCES)}, "
                             f"got {distance!r}")
    if backend == "scikit-image" and distance != "quadrature":
        raise ParameterError("the scikit-image backend adds the terms in quadrature only; "
                             "use backend='opencl' for distance='sum'")
    check_device_spec(device)
    colour, _, _ = _as_float_image(image)
    if has_alpha(colour.shape[2]):
        premultiply(colour)  # hidden colour under alpha 0 must not shape the regions
    colour = seen_as_rgb(colour)  # either backend: a grey picture segments as its RGB copy
    if backend == "scikit-image":
        if device is not None:  # unused, but one that does not exist is an error here too
            choose_device(device)
        return _segment_with_skimage(colour, segment_size, compactness)
    rt = get_runtime(device)
    _check_fits(rt, *colour.shape[:2], colour.shape[2], 1, np.float32)
    return segment_on_device(rt, stages.to_device(rt, colour), colour, segment_size,
                             compactness, summed=distance == "sum")


#: The channels a grey (+alpha) picture is seen with by the warp's analysis.
_RGB_CHANNELS = {1: (0, 0, 0), 2: (0, 0, 0, 1)}


def seen_as_rgb(colour: np.ndarray) -> np.ndarray:
    """A grey or grey+alpha float picture as RGB(A) with equal colour channels;
    others as they are.

    The colour distances of SLIC (Eq. 5.1) and of the springs' smoothing are
    RGB distances, sqrt(3) |d| for a grey step: seen as grey (|d|), a grey
    photograph saved as grey and as RGB gave two different paintings."""
    channels = _RGB_CHANNELS.get(colour.shape[2])
    return colour if channels is None else np.ascontiguousarray(colour[:, :, channels])


def _segment_with_skimage(colour: np.ndarray, segment_size: float,
                          compactness: float) -> np.ndarray:
    from skimage.segmentation import slic

    rows, cols, _ = colour.shape
    rgb = colour_channels(colour).astype(np.float64) * 255.0
    n_segments = max(int(round(rows * cols / float(segment_size) ** 2)), 1)
    # scikit-image rescales the image to 0-1 and divides colour distances by
    # its compactness, spatial ones by the grid step; this makes its ratio of
    # the two terms the thesis's m/S for colours on 0-255.
    span = max(float(rgb.max() - rgb.min()), 1e-6)
    labels = slic(rgb, n_segments=n_segments, compactness=float(compactness) / span,
                  convert2lab=False, start_label=0, channel_axis=-1, max_num_iter=10,
                  enforce_connectivity=True)
    return labels.astype(np.int32)


@dataclass(frozen=True)
class SlicGrid:
    """The starting grid of SLIC centres over an image of `rows` x `cols`.

    Cell i of `cells[0]` holds the rows ``row_edges[i] .. row_edges[i+1] - 1``
    (the rows with ``row * cells[0] // rows == i``, as the kernels compute),
    likewise for columns.  ``windows[k]`` = (first row, end row, first
    column, end column) of the 3 x 3 cells around centre k's cell, where all
    its members lie.
    """
    cells: tuple
    row_edges: np.ndarray
    col_edges: np.ndarray
    windows: np.ndarray

    @classmethod
    def over(cls, rows: int, cols: int, segment_size: float) -> "SlicGrid":
        cells = (max(int(round(rows / segment_size)), 1), max(int(round(cols / segment_size)), 1))
        row_edges = -(-np.arange(cells[0] + 1) * rows // cells[0])
        col_edges = -(-np.arange(cells[1] + 1) * cols // cells[1])
        i, j = np.meshgrid(np.arange(cells[0]), np.arange(cells[1]), indexing="ij")
        windows = np.stack([row_edges[np.maximum(i - 1, 0)], row_edges[np.minimum(i + 2, cells[0])],
                            col_edges[np.maximum(j - 1, 0)], col_edges[np.minimum(j + 2, cells[1])]],
                           axis=-1).reshape(-1, 4).astype(np.int32)
        return cls(cells, row_edges, col_edges, windows)

    def cell_index(self) -> np.ndarray:
        """The grid row of every image row, then the grid column of every column."""
        return np.concatenate([np.repeat(np.arange(self.cells[0]), np.diff(self.row_edges)),
                               np.repeat(np.arange(self.cells[1]), np.diff(self.col_edges))]
                              ).astype(np.int32)

    def centres(self, colour: np.ndarray, colours: int) -> np.ndarray:
        """Starting centres (y, x, colours...): each cell's middle and its colour there."""
        y = (self.row_edges[:-1] + self.row_edges[1:] - 1) / 2.0
        x = (self.col_edges[:-1] + self.col_edges[1:] - 1) / 2.0
        yy, xx = np.meshgrid(y, x, indexing="ij")
        sampled = colour[np.floor(yy).astype(int), np.floor(xx).astype(int), :colours]
        return np.concatenate([yy[..., None], xx[..., None], sampled], axis=-1).reshape(
            -1, 2 + colours).astype(np.float32)

    def strips(self, pixels: int) -> tuple[int, int]:
        """(strips a window, rows a strip): enough work-items to fill a device, and
        partial sums a small share of the image (an eighth of a float per pixel)."""
        window_rows = int((self.windows[:, 1] - self.windows[:, 0]).max())
        count = len(self.windows)
        strips = int(np.clip(pixels // (8 * count), 1, window_rows))
        strip = -(-window_rows // strips)
        return -(-window_rows // strip), strip


def segment_on_device(rt, colour_buf, colour: np.ndarray, segment_size: float,
                      compactness: float, iterations: int = SLIC_ITERATIONS,
                      summed: bool = False) -> np.ndarray:
    """`segment` of the image `colour` (float, premultiplied) already in `colour_buf`."""
    rows, cols, channels = colour.shape
    colours = 3 if channels >= 3 else 1
    grid = SlicGrid.over(rows, cols, segment_size)
    count = len(grid.windows)
    strips, strip = grid.strips(rows * cols)
    centres = stages.to_device(rt, grid.centres(colour, colours))
    windows = stages.to_device(rt, grid.windows)
    cell_index = stages.to_device(rt, grid.cell_index())
    partials = stages.empty(rt, count * strips * (3 + colours) * 4)
    labels = stages.empty(rt, rows * cols * 4)
    weights = (255.0, float(compactness) / float(segment_size))
    for _ in range(int(iterations)):
        stages.slic_assign(rt, colour_buf, centres, cell_index, labels, rows, cols, channels,
                           colours, grid.cells, *weights, summed)
        stages.slic_update(rt, colour_buf, labels, windows, centres, partials, cols, channels,
                           colours, count, strips, strip)
    stages.slic_assign(rt, colour_buf, centres, cell_index, labels, rows, cols, channels,
                       colours, grid.cells, *weights, summed)
    labels = stages.from_device(rt, labels, (rows, cols), np.int32)
    # Half a cell, as scikit-image: S^2 / 2 would make every cell of an image
    # thinner than S / 2 "small", and ties then chain them all into one region.
    return connected_regions(labels, MIN_REGION_SHARE * rows * cols / count)


def connected_regions(labels: np.ndarray, min_size: float) -> np.ndarray:
    """Labels with every region 4-connected and, where it has a neighbour, at least
    `min_size` px: each piece is its own region, and one below `min_size` joins
    its largest neighbour (of equal sizes, the one whose first pixel comes first
    in raster order) where that is larger, or as large and first.  Numbered from
    0 in the raster order of their first pixels."""
    from skimage.measure import label as connected

    pieces = _raster_numbered(connected(labels, background=-1, connectivity=1))
    while True:
        count = int(pieces.max()) + 1
        piece, other = _touching(pieces, count)
        size = np.bincount(pieces.ravel(), minlength=count)
        # A strict order, size then raster order, on which a piece joins only a
        # greater one: merges never form a cycle.
        rank = size.astype(np.int64) * (count + 1) + (count - np.arange(count))
        small = size[piece] < min_size
        piece, other = piece[small], other[small]
        order = np.lexsort((rank[other], piece))
        piece, other = piece[order], other[order]
        last = np.r_[piece[1:] != piece[:-1], True] if piece.size else piece.astype(bool)
        piece, target = piece[last], other[last]
        joins = rank[target] > rank[piece]
        if not joins.any():
            return pieces
        parent = np.arange(count)
        parent[piece[joins]] = target[joins]
        while True:  # follow chains of joins to their ends
            grand = parent[parent]
            if np.array_equal(grand, parent):
                break
            parent = grand
        pieces = _raster_numbered(parent[pieces])


def _touching(pieces: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(piece, other): every ordered pair of 4-neighbouring pieces, once."""
    across = pieces[:, :-1] != pieces[:, 1:]
    down = pieces[:-1, :] != pieces[1:, :]
    a = np.concatenate([pieces[:, :-1][across], pieces[:-1, :][down]]).astype(np.int64)
    b = np.concatenate([pieces[:, 1:][across], pieces[1:, :][down]]).astype(np.int64)
    # One int64 a * count + b a pair: np.unique is many times faster on 1-D.
    pairs = np.unique(np.concatenate([a * count + b, b * count + a]))
    return pairs // count, pairs % count


def _raster_numbered(labels: np.ndarray) -> np.ndarray:
    """`labels` renumbered 0, 1, ... in the raster order of each label's first pixel.

    A label's first pixel differs from its left and upper neighbours (both come
    before it), so only such pixels are searched."""
    first_candidate = np.ones(labels.shape, bool)
    first_candidate[:, 1:] = labels[:, 1:] != labels[:, :-1]
    first_candidate[1:, :] &= labels[1:, :] != labels[:-1, :]
    at = np.flatnonzero(first_candidate)
    values, first = np.unique(labels.ravel()[at], return_index=True)
    renumber = np.zeros(int(values.max()) + 1 if values.size else 1, np.int32)
    renumber[values[np.argsort(first, kind="stable")]] = np.arange(len(values), dtype=np.int32)
    return renumber[labels]


def region_parameters(labels, *, seed, params: WarpParams = WarpParams()):
    """Rest length and stiffness of every region (Eq. 5.2 and 5.3).

    Returns ``(rest, stiffness)``, float32 arrays indexed by label. The draw
    order is the label order, so a seed always gives the same values.
    """
    count = int(labels.max()) + 1
    r = np.random.default_rng(seed).uniform(-1.0, 1.0, count)
    mean = params.rest_min + params.rest_spread
    rest = mean + params.rest_spread * np.abs(r) ** params.alpha * np.sign(r)
    stiffness = params.strength * np.abs(rest - mean)
    return rest.astype(np.float32), stiffness.astype(np.float32)


def new_seed() -> int:
    """A fresh random seed that can be printed and passed back to reproduce a warp.

    Below 2**31, so that `pixmig warp --variations` can count up from it.
    """
    return int(np.random.SeedSequence().entropy % (2 ** 31))


def _relax_settings(params: WarpParams, max_offset: float) -> dict:
    return dict(spacing=1.0, angular=0.0, time_step=params.time_step,
                max_step=params.max_step, tether_radius=1e30, tether=0.0,
                max_offset=max_offset, pinned=0, mass_from_springs=0)


def warp_on_device(rt, colour_buf, colour: np.ndarray, labels: np.ndarray, seed,
                   params: WarpParams, progress=None):
    """Relax the region springs; returns the device buffer of node positions."""
    rows, cols, channels = colour.shape
    rest, stiffness = region_parameters(labels, seed=seed, params=params)
    region_map = stages.to_device(rt, np.dstack([rest[labels], stiffness[labels]]))
    if params.smooth:
        region_map = stages.cross_bilateral(
            rt, region_map, colour_buf, rows, cols, channels,
            sigma_spatial=params.segment_size / 4.0, sigma_range=params.smooth_range,
            stride=max(int(params.segment_size) // 8, 1))
    springs = stages.region_springs(rt, region_map, rows, cols, params.damping)
    settings = _relax_settings(params, _max_offset(params))
    steps = _substeps(float(stiffness.max()) if stiffness.size else 0.0, params.time_step,
                      params.damping)
    position = stages.relax(rt, springs, rows, cols, settings, int(params.iterations),
                            progress=progress, substeps=steps)
    return stages.smooth_displacement(rt, position, rows, cols, 1.0, params.unbuckle)


def _substeps(max_stiffness: float, time_step: float, damping: float) -> int:
    """`stages.stable_substeps` for the region springs (at most MAX_SUBSTEPS).

    With the limit taken as dt sqrt(4k) < 2, the warp ran unstable from
    gamma 2.1 to 3.6 (what the thesis recommends, 3 or 4): chelsea (100 x 150,
    S 25, seed 11) moved 2.14 px at gamma 3 and 1.92 at 3.5 against 2.17 at
    2.5 (2.49 and 2.73 converged).  1 at the default gamma 2 (k at most 1.8:
    3.6 < 3.7), where nothing changes.
    """
    return stages.stable_substeps(max_stiffness, time_step, damping)


def _check_labels(labels, rows: int, cols: int) -> np.ndarray:
    labels = np.asarray(labels)
    if labels.shape != (rows, cols):
        raise ParameterError(f"labels must have shape {(rows, cols)} (the image's rows and "
                             f"columns), got {labels.shape}")
    if not np.issubdtype(labels.dtype, np.integer):
        raise ParameterError("labels must be non-negative integers, as `segment` returns, got "
                             f"dtype {labels.dtype}")
    if labels.size and labels.min() < 0:
        raise ParameterError("labels must be non-negative integers, as `segment` returns, got "
                             f"a minimum of {int(labels.min())}")
    if labels.size and int(labels.max()) >= labels.size:
        # Numbered 0 .. n-1 in their order (the draw order): the per-region tables
        # then have one entry a region, not one a possible number (2**63 of them).
        labels = np.unique(labels, return_inverse=True)[1].reshape(rows, cols)
    return labels


def _max_offset(params: WarpParams) -> float:
    # A region of diameter S that shrinks to rest_min moves its rim by S/2.
    return max(float(params.segment_size), 2.0)


def one_region_message(rows: int, cols: int, size: str = "segment size") -> str:
    """What the warp says of a picture that is one region: `size` names the segment
    size as the caller knows it (the CLI: ``--segment-size``)."""
    advice = (f"use a {size} well below {min(rows, cols)}" if min(rows, cols) > 8
              else "the image is too small for two regions")
    return f"the {cols}x{rows} image is one region, so nothing moves; {advice}"


#: `warp`'s own keywords, offered where a parameter name is close to one.
WARP_OPTIONS = ("seed", "style", "watercolor_size", "labels", "picture", "device", "progress")


def warp(image, *, seed=None, segment_size=40.0, strength=2.0, alpha=0.5, iterations=50,
         style="watercolor", smooth=True, watercolor_size=5, labels=None, picture=None,
         device=None, progress=None, **params):
    """Painterly warp of an image (thesis ch. 5).

    Parameters
    ----------
    image : ndarray, shape (rows, cols[, channels])
        Grey, grey+alpha, RGB or RGBA; uint8, uint16, bool or float (taken as
        0-1: the smoothing's colour range assumes that scale). Alpha is warped
        with the colour, which is premultiplied by it.
    seed : int, optional
        Seed of the per-region random rest lengths; the same seed gives the
        same picture. None draws a fresh one (`new_seed`) and logs it at INFO
        level on the ``"pixmig_cl"`` logger, so that the picture can be made
        again: ``logging.basicConfig(level=logging.INFO)`` shows it.
    segment_size : float, default 40.0
        Approximate superpixel diameter S in pixels, 4 to 4000 (20-80 in the
        thesis; a picture upsampled U times needs U times that).
    strength : float, default 2.0
        gamma of Eq. 5.3, 0 to 100; larger warps more (above about 2.1 the
        relaxation takes more, smaller steps to stay stable, so it is slower:
        2 steps an iteration from 2.1 to 8.5, the thesis's 3-4 included, 7 at
        100).  0 does not move the image (with
        ``style="none"`` it comes back unchanged, except that fully
        transparent pixels come back with colour 0, float colour under
        partial alpha may move by one float32 step (premultiplying), and
        float64 is rounded to the device's float32).
    alpha : float, default 0.5
        Exponent of Eq. 5.2 in [0, 1]: lower values push rest lengths to the
        extremes.
    iterations : int, default 50
        Relaxation steps.
    style : {"watercolor", "watercolor-full", "none"}, default "watercolor"
        The painterly filter after the warp: the thesis's morphological
        watercolor, the same with paper, pigment turbulence and edge
        darkening, or none.
    smooth : bool, default True
        Cross-bilateral smoothing of the spring parameters against the image.
    watercolor_size : int, default 5
        Diameter of the watercolor filter's disc structuring element, in px
        (an even size's disc is 1 px narrower, `painterly.footprint`);
        features narrower than the disc merge away, and 1 keeps them.  Refused with
        ``style="none"`` unless left at 5.
    labels : ndarray of int, optional
        Precomputed regions (from `segment`), to skip the segmentation.  Any
        non-negative integers; numbers as large as the pixel count or larger
        are renumbered 0, 1, ... in increasing order first.
    picture : ndarray, optional
        Another image with `image`'s rows and columns to move instead of it:
        the regions, springs and smoothing still come from `image`, so the
        picture moves exactly as `image` would (``pixmig segments`` moves
        the region outlines this way).  The result has its shape and dtype.
    device : str or int, optional
        Device index or name substring; see `pixmig devices`.
    progress : callable, optional
        ``progress(done, total)`` during the relaxation; ``done`` reaches
        ``total`` once, also where nothing relaxes (one region).
    **params
        Other `WarpParams` fields.

    Returns
    -------
    ndarray
        The warped, filtered image: same shape and dtype as the input.

    Raises
    ------
    ParameterError, ValueError
        As `upsample`'s: a bad keyword, named, before any work; an unsupported
        image; labels or a picture of another size.

    Warns
    -----
    UserWarning
        When the image is one region or one pixel high or wide (nothing
        moves), and when the watercolor filter erases thin features such as
        line art or text (see `watercolor`).

    Examples
    --------
    >>> import numpy as np
    >>> from skimage.data import chelsea
    >>> from pixmig_cl import warp
    >>> cat = chelsea()[::4, ::4]
    >>> painting = warp(cat, seed=7)
    >>> painting.shape == cat.shape, painting.dtype
    (True, dtype('uint8'))
    >>> bool(np.array_equal(painting, warp(cat, seed=7)))   # a seed gives one picture
    True
    """
    if not isinstance(style, str) or style not in STYLES:
        raise ParameterError(f"unknown style {style!r}; choose one of {', '.join(STYLES)}")
    known = {f.name for f in fields(WarpParams)}
    unknown = sorted(set(params) - known)
    if unknown:
        segmenter = sorted({"backend", "distance"} & set(unknown))
        # segment's, as the CLI's --segmenter and --slic-distance are
        advice = (f"; {' and '.join(segmenter)} belong{'s' * (len(segmenter) == 1)} to the "
                  f"segmentation: pass labels=segment(image, "
                  f"{', '.join(n + '=...' for n in segmenter)})") if segmenter else ""
        raise ParameterError(unknown_names("warp parameter", unknown, known, others=WARP_OPTIONS,
                                           advice=advice))
    settings = WarpParams(segment_size=segment_size, strength=strength, alpha=alpha,
                          iterations=iterations, smooth=smooth, **params).check()
    if seed is not None:
        seed = check_seed(seed)
    check_callback("progress", progress)
    from .painterly import check_size

    # Checked whatever the style: a bad value is a mistake even where unused.
    watercolor_size = check_size(watercolor_size, "watercolor_size")
    if style == "none" and watercolor_size != 5:
        raise ParameterError("watercolor_size applies to style 'watercolor' and "
                             "'watercolor-full' only; leave it out with style='none'")
    check_device_spec(device)
    colour, dtype, grey = _as_float_image(image)
    rows, cols, _ = colour.shape
    if picture is not None:
        moved, dtype, grey = _as_float_image(picture, "picture")
        if moved.shape[:2] != (rows, cols):
            raise ParameterError(f"picture must have the image's {rows} rows and {cols} "
                                 f"columns, got shape {np.shape(picture)}")
    rt = get_runtime(device)
    # The warp relaxes one lattice of the whole image (its output is the input's size).
    check_lattice_fits(rt, rows, cols, "the warp")
    # Grey (+alpha) is analysed as RGB(A), `seen_as_rgb`: two more channels.
    _check_fits(rt, rows, cols, colour.shape[2] + 2 * (colour.shape[2] < 3), 1, np.float32)
    if seed is None:
        # Drawn once the call is known to be good, and used for every random part
        # (the rest lengths and the watercolor's noise), so this seed remakes the picture.
        seed = new_seed()
        log.info("warp: drew seed %d; pass seed=%d to make this picture again", seed, seed)
    given_labels = labels is not None
    if given_labels:
        labels = _check_labels(labels, rows, cols)
    # Premultiplied alpha, see docs/DESIGN.md; `bounds` is the straight colour's range.
    bounds = premultiply(colour) if has_alpha(colour.shape[2]) else None
    # The regions, springs and diagonals come from the picture seen as RGB(A).
    guide = seen_as_rgb(colour)
    guide_buf = stages.to_device(rt, guide)
    if not given_labels:
        labels = segment_on_device(rt, guide_buf, guide, settings.segment_size,
                                   settings.compactness)
    one_region = bool(labels.size) and labels.min() == labels.max()
    if settings.strength > 0 and labels.size and min(rows, cols) < 2:
        # A lattice needs 2 x 2 nodes to draw (as in upsample): the picture is kept.
        warnings.warn(f"a {cols}x{rows} image is one pixel high or wide, so nothing "
                      f"moves", UserWarning, stacklevel=2)
    elif settings.strength > 0 and one_region:
        # One rest length everywhere: the lattice shrinks evenly and nothing moves.
        if given_labels and min(rows, cols) > 8:  # from `segment` too, as the CLI's are
            message = (f"the {cols}x{rows} image is one region, so nothing moves; the labels "
                       f"name one region; a segment size well below {min(rows, cols)} gives "
                       f"more")
        elif given_labels:
            message = (f"the {cols}x{rows} image is one region, so nothing moves; the labels "
                       f"name one region")
        else:
            message = one_region_message(rows, cols)
        warnings.warn(message, UserWarning, stacklevel=2)
    if picture is None:
        moved = colour
        moved_buf = guide_buf if guide is colour else stages.to_device(rt, colour)
    else:
        bounds = premultiply(moved) if has_alpha(moved.shape[2]) else None
        moved_buf = stages.to_device(rt, moved)
    channels = moved.shape[2]
    result = stages.empty(rt, moved.nbytes)
    # One region: one rest length everywhere, so nothing moves; not relaxed at all,
    # since a squeezed lattice grows the smoothing's float rounding into motion.
    ending = None if progress is None else stages.ProgressToEnd(progress)
    if rows >= 2 and cols >= 2 and not one_region:
        position = warp_on_device(rt, guide_buf, guide, labels, seed, settings,
                                  ending)
        diagonal = stages.choose_diagonals(rt, guide_buf, rows, cols, guide.shape[2])
        stages.interpolate_lattice(rt, position, moved_buf, diagonal, rows, cols, channels, 1,
                                   np.float32, int(np.ceil(_max_offset(settings))) + 1,
                                   output=result)
    else:
        result = moved_buf
    if ending is not None:
        ending.finish()
    if bounds is not None:
        # Straight colour again for the painterly filter and the store.
        result = stages.store_unpremultiplied(rt, result, stages.empty(rt, moved.nbytes),
                                              moved.shape, np.float32,
                                              stages.to_device(rt, bounds))
    if style != "none":
        from .painterly import (hidden_sources, picture_contrast, warn_if_full_clips,
                                watercolor_on_device)

        if style == "watercolor-full" and np.issubdtype(dtype, np.floating):
            warn_if_full_clips(moved, "warp")
        # Transparent areas act as the image's edge (`painterly.hidden_sources`).
        sources = hidden_sources(stages.from_device(rt, result, moved.shape, np.float32)) \
            if has_alpha(channels) else None
        result = watercolor_on_device(rt, result, rows, cols, channels, sources=sources,
                                      size=watercolor_size, full=style == "watercolor-full",
                                      seed=seed,
                                      erased_advice=("warp", "a smaller watercolor size, "
                                                             "or style none, keeps them"),
                                      contrast=picture_contrast(moved))
    out = stages.read_result(rt, result, (rows, cols, channels), _device_dtype(dtype),
                             alpha=has_alpha(channels))
    if grey:
        out = out[:, :, 0]
    return _as_input_dtype(out, dtype)
