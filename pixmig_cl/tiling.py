"""Tiled upsampling: any output size with bounded device and host memory.

The output is made in row bands, each band in tiles, so that no device
buffer is larger than one tile and the host holds one band at a time when the
caller streams the bands to a file (`imagefile.write_image_bands`).

How each method stays exact across tiles:

* ``migrate`` relaxes the whole lattice once (its buffers scale with the
  input, not the output), then interpolates one output window per tile.  The
  window kernels compute every coordinate on the whole plane, so tiles are
  bit-identical to the untiled result at every scale.  Only an input whose
  lattice does not fit the device (`LATTICE_BYTES_PER_NODE` per pixel) is
  relaxed in strips of rows, each with `LATTICE_HALO` rows above and below;
  those results differ from one whole lattice by at most 16/255 on rare
  pixels (`tests/test_tiling.py` states what was measured).
* The classic resamplers and the filters (``roundup``, ``geodesic``) run on
  the tile's input crop plus a halo wide enough that no output pixel of the
  tile can see past the crop (`halo`).  Crops start on input pixels.  The
  resamplers compute each sample position's fraction in integers, so they
  are bit-identical at every scale and in every dtype.  The filters are
  bit-identical at power-of-two scales; at other scales their sample
  positions are rounded from different float32 expressions and may differ in
  the last bit, which can move a value by one step at 8 or 16 bits.
* No tile is larger than the kernels' 32-bit indices can reach
  (`max_tile_side`), whatever ``tile`` asks for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from . import stages
from .checks import (ParameterError, check_bool, check_int, unknown_names, warn_caller,
                     with_hints)
from .runtime import check_device_spec, get_runtime
from .upsample import _as_input_dtype, channel_range

# Device memory one tile may use (also capped at a quarter of the device's
# memory): CPU devices' buffers are host memory, so they get less.
TILE_BUDGET_GPU = 2 << 30
TILE_BUDGET_CPU = 1 << 30
# Host memory of one output band (full width) when streaming.
BAND_BUDGET = 512 << 20
MIN_TILE = 16
# Device bytes per lattice node of migrate (positions, velocities, forces, the
# packed springs and their parameters, maps, fold flags; measured buffers
# rounded up).
LATTICE_BYTES_PER_NODE = 320
# The kernels index buffers with (32-bit) int: no buffer may hold more samples.
INDEX_LIMIT = 2**31 - 1
# Input rows above and below a lattice strip: measured on a photo at 8x, 24
# rows already give the whole lattice's result within 1/255 (0.03 px).
LATTICE_HALO = 32


def halo(method: str, scale: int, params: dict) -> int:
    """Input pixels around a tile that its output pixels can depend on (filters, resamplers)."""
    bicubic = 2
    if method == "nearest":
        return 0
    if method == "bilinear":
        return 1
    if method == "bicubic":
        return bicubic
    if method == "geodesic":
        from .geodesic_filter import check_settings, radius

        mask, _ = check_settings(params.get("mask", 25), params.get("gamma", 1.0))
        reach = radius(mask)
        if not params.get("cross", True):
            reach = -(-reach // scale)
        return reach + bicubic + 1
    if method == "roundup":
        from .filtering import PREFILTER_REGION, check_settings

        mask, region, _, passes, edge_penalty = check_settings(
            params.get("mask", 25), params.get("region"), params.get("alpha", 0.15),
            params.get("passes", 2), params.get("edge_penalty", 0.0), params.get("cross", True))
        half = (region - 1) // 2
        cross = params.get("cross", True)
        plain_passes = passes - 1 if cross else passes
        reach = (half if cross else 0) + -(-half * plain_passes // scale)
        if params.get("prefilter"):
            reach += (PREFILTER_REGION - 1) // 2
        if edge_penalty > 0:
            reach += passes  # the Sobel gradient of each pass's samples (not the pre-filter's)
        return reach + bicubic + 1
    raise ValueError(f"no halo rule for method {method!r}")


def lattice_budget(rt) -> int:
    """Device bytes one lattice may take: half the device memory, maps under max_alloc."""
    return min(int(rt.device.global_mem_size) // 2,
               rt.max_alloc() // 64 * LATTICE_BYTES_PER_NODE)  # maps: 64 B a quad


def lattice_render_samples(settings, scale: int, channels: int,
                           backproject: bool = True) -> int:
    """float32 samples per node of the largest render made with a migrate lattice:
    the fidelity feedback's and (with `backproject`) the back-projection's, each
    at min(its scale, U) = S, the latter with its focus's planes (its weights,
    S^2, and 10 floats a node); 0 when neither runs."""
    samples = [min(settings.fidelity_scale, scale) ** 2 * channels] if settings.fidelity else []
    if backproject and settings.backproject:
        sub = min(settings.backproject_scale, scale)
        focus = sub ** 2 + 10 if settings.backproject_focus else 0
        samples.append(sub ** 2 * channels + focus)
    return max(samples, default=0)


def check_lattice_fits(rt, rows: int, cols: int, what: str,
                       advice: str = "downsample the image or use a device with more memory",
                       render_samples: int = 0):
    """Refuse, before any work, a whole-image lattice larger than `lattice_budget`.

    `render_samples`: float32 samples per node of a render made with the lattice
    (`lattice_render_samples`), one buffer, as `TiledUpsample._strip_rows`
    counts it."""
    need = rows * cols * (LATTICE_BYTES_PER_NODE + 4 * render_samples)
    samples = rows * cols * render_samples
    if samples > min(INDEX_LIMIT, rt.max_alloc() // 4):
        raise ValueError(
            f"{what} of a {cols}x{rows} image renders {samples} samples, more than one "
            f"buffer on {rt.entry.name} can hold; lower fidelity_scale, or {advice}")
    if need > lattice_budget(rt):
        raise ValueError(
            f"{what} of a {cols}x{rows} image needs about {need / 2**30:.1f} GiB on "
            f"{rt.entry.name}, more than the {lattice_budget(rt) / 2**30:.1f} GiB it can "
            f"give one lattice; {advice}")


def _bytes_per_output_pixel(method: str, channels: int, itemsize: int, params: dict,
                            scale: int) -> float:
    """Device bytes one output pixel of a tile may need at the peak, by method.

    Float32 planes on the output plane count in full, those on the input
    plane (the tile's crop, roundup's cross pass and pre-filter) over U^2 and
    the resampler's row pass over U; `itemsize` is the output sample's (plus
    the float32 staging of a premultiplied tile).  An upper bound:
    tests/test_tiling.py measures the peak of the buffers alive.
    """
    u2, plane = float(scale * scale), 4.0 * channels
    out = channels * itemsize
    if method == "migrate":
        # The owner map: counted also where the tile comes from the back-projection's
        # render and needs none (a loose bound; the lattice and that render have a
        # budget of their own).
        return out + 4.0
    crop = plane / u2
    if method == "nearest":
        return out + crop
    resampled = plane / scale + plane  # the row pass, then the bicubic plane kept
    if method in ("bilinear", "bicubic"):
        return out + crop + plane / scale
    if method == "roundup":
        edge = 1 if params.get("edge_penalty", 0) > 0 else 0
        prefilter = 2 * plane / u2 if params.get("prefilter") else 0.0  # its output and planes
        # The previous pass and the next, the padded sample planes (+ the edge
        # term's) and the Sobel gradient, on the output plane.
        passes = 2 * plane + 1.3 * 4 * (channels + edge) + 8 * edge
        return out + crop + prefilter + resampled + passes
    if method == "geodesic":
        steps = 8.0 if not params.get("cross", True) else 8.0 / u2  # right and down steps
        return out + crop + resampled + steps
    return out + crop


def tile_side(rt, method: str, scale: int, channels: int, itemsize: int,
              params: dict | None = None) -> int:
    """Automatic tile side in input pixels, from the device's memory limits."""
    gpu = rt.entry.kind == "GPU"
    budget = min(TILE_BUDGET_GPU if gpu else TILE_BUDGET_CPU,
                 int(rt.device.global_mem_size) // 4)
    per_pixel = _bytes_per_output_pixel(method, channels, itemsize, params or {}, scale)
    pixels = int(budget // per_pixel)
    # No single buffer (a float32 plane of the tile) may pass max_mem_alloc_size.
    pixels = min(pixels, rt.max_alloc() // (4 * channels + 4))
    reach = halo(method, scale, params or {}) if method != "migrate" else 0
    # The budget covers the tile's crop with its halo, not the tile alone.  Past
    # a halo of a quarter of the budgeted side no tile fits; then a tile is at
    # least twice its halo wide (its crop at most 4x its output), since smaller
    # tiles save no memory and only multiply the halos' work.
    budgeted = int(math.isqrt(max(pixels, 1)) // scale)
    side = max(budgeted - 2 * reach, min(budgeted, 2 * reach))
    return min(max(MIN_TILE, side - side % 8), max_tile_side(scale, channels, reach))


def max_tile_side(scale: int, channels: int, halo_px: int = 0) -> int:
    """The largest tile side whose output planes the kernels can index (INDEX_LIMIT).

    The kernels index a tile with its halo (`halo_px` input px a side) as
    channels + 2 planes at most (the colour planes, an output or a previous
    pass, roundup's Sobel plane), each row padded by up to 64 samples.
    """
    out_side = math.isqrt(INDEX_LIMIT // (channels + 2)) - 64
    side = out_side // scale - 2 * halo_px
    if side < 1:  # even a 1-px tile's halo reaches past the kernels' indices
        raise ParameterError(f"these settings reach {halo_px} input px around each pixel, too "
                             f"far for tiles at scale {scale}; use fewer passes, a smaller "
                             f"region or mask, or a smaller scale")
    return side


@dataclass(frozen=True)
class Tile:
    """Input rows row0:row1 and columns col0:col1; output is U times each."""
    row0: int
    row1: int
    col0: int
    col1: int


def plan_bands(rows: int, cols: int, side: int, band_rows: int) -> list[list[Tile]]:
    """Row bands of tiles covering the image; `side` and `band_rows` in input pixels."""
    height = max(1, min(side, band_rows))
    bands = []
    for row0 in range(0, rows, height):
        row1 = min(row0 + height, rows)
        bands.append([Tile(row0, row1, col0, min(col0 + side, cols))
                      for col0 in range(0, cols, side)])
    return bands


class _MigrateRenderer:
    """One lattice (the image, or a strip of it) relaxed once; output windows per tile.

    `colour` is the lattice's input, whose first row is row `origin` of the image.
    """

    def __init__(self, rt, colour, scale, out_dtype, settings, progress, origin=0,
                 bounds=None, alpha_bounds=None):
        rows, cols, channels = colour.shape
        self.rt, self.scale, self.out_dtype, self.origin = rt, scale, out_dtype, origin
        self.alpha_bounds = alpha_bounds
        self.shape, self.rings = colour.shape, settings.search_rings()
        self.colour_buf = stages.to_device(rt, colour)
        if rows >= 2 and cols >= 2:
            from .upsample import _migrate_on_device, resolve_noise

            # TiledUpsample reads the whole picture's; alone, a renderer reads its own.
            settings = resolve_noise(settings, colour, scale)

            self.position = _migrate_on_device(rt, self.colour_buf, rows, cols, channels,
                                               scale, settings, progress)
            self.diagonal = stages.choose_diagonals(rt, self.colour_buf, rows, cols, channels)
            self.maps = stages.triangle_maps(rt, self.position, self.diagonal, rows, cols,
                                             channels)
            self.residual = self.render_buf = None
            if settings.backproject > 0:
                # Output-level back-projection (kernels/backproject.cl): an input-sized
                # residual computed once from the whole lattice, added per tile.
                self.source_buf = stages.to_device(rt, colour)
                # Where its estimate is rendered at U (U <= backproject_scale), that
                # render is the plain output: kept, the tiles are made from it.
                residual, self.render_buf, focus = stages.backprojection_residual(
                    rt, self.position, self.colour_buf, self.source_buf, rows, cols, channels,
                    scale, settings.backproject_scale, settings.backproject, self.rings,
                    settings.backproject_focus_floor if settings.backproject_focus else None,
                    settings.noise_shrink * float(settings.noise))
                if bounds is None:  # the whole image's range (a strip gets it passed)
                    bounds = channel_range(colour)
                lo, hi = stages.backprojection_range(rt, self.source_buf, rows, cols, channels,
                                                     settings.backproject_slack, bounds)
                if focus is not None:  # its column table, made once like R's
                    focus = focus + (stages.backprojection_columns(rt, cols, channels, scale,
                                                                   focus[1]),)
                self.residual = (residual, lo, hi,
                                 stages.backprojection_columns(rt, cols, channels, scale), focus)
                if self.render_buf is not None:  # tiles need no triangles any more
                    self.maps = self.diagonal = None
            if self.maps is not None:  # made once for all the tiles' claims
                self.flags = stages.fold_flags(rt, self.position, self.diagonal, rows, cols,
                                               channels, scale)
        else:
            self.position = None  # a lattice needs 2x2 nodes: piecewise linear instead
            self.fallback = _CropRenderer(rt, colour, scale, out_dtype, "bilinear", {},
                                          alpha_bounds)

    def render(self, tile: Tile, dest: np.ndarray):
        """Write the tile's output into `dest`, an array (or view) of its shape."""
        tile = Tile(tile.row0 - self.origin, tile.row1 - self.origin, tile.col0, tile.col1)
        if self.position is None:
            return self.fallback.render(tile, dest)
        rows, cols, channels = self.shape
        u = self.scale
        window = (tile.row0 * u, tile.col0 * u, (tile.row1 - tile.row0) * u,
                  (tile.col1 - tile.col0) * u)
        direct = dest.flags.c_contiguous
        host, buffer = stages.host_output(self.rt, dest.shape, dest.dtype,
                                          host=dest if direct else None)

        def interpolate(dtype, output):
            if self.render_buf is not None:
                stages.backproject_window(self.rt, self.render_buf, rows, cols, channels, u,
                                          dtype, window, self.residual, output=output)
                return
            stages.interpolate_window(self.rt, self.position, self.colour_buf, self.diagonal,
                                      self.maps, rows, cols, channels, u, dtype, self.rings,
                                      window, output=output, backproject=self.residual,
                                      flags=self.flags)

        _render_into(self.rt, interpolate, buffer, self.out_dtype, host.shape,
                     self.alpha_bounds)
        stages.finish_host_output(self.rt, buffer, host)
        if not direct:
            dest[...] = host


def _window_seen(method: str, mask: int, region, rows: int, cols: int) -> tuple[int, int]:
    """(side, samples) of the first pass's square window on a rows x cols plane:
    the roundup region (`region`, else the mask's default) or the geodesic mask's
    reach, and how many of its samples the plane holds (clipped per side)."""
    if method == "roundup":
        from .filtering import default_region

        side = int(region or default_region(mask))  # region=15.0 is said as 15
    else:
        from .geodesic_filter import radius

        side = 2 * radius(mask) + 1
    return side, min(side, rows) * min(side, cols)


def _warn_if_mask_flattens(method: str, params: dict, rows: int, cols: int, scale: int = 1,
                           fix: str = "a mask of {} or less keeps its detail"):
    """Warn when the image is so small that a pixel's mask takes most of what it sees.

    The first pass samples a plane in a square window (the roundup region,
    or the geodesic mask's reach) in that plane's pixels: the input when
    cross-filtered (the default), else the bicubic image of rows*U x cols*U
    pixels.  When that plane clips the window to fewer than twice the mask's
    samples, the mean of most of them flattens the picture (a 1 x N strip or
    a 5 x 5 icon becomes a ramp or one colour).  The clipping is per side, so
    a thin strip warns however many pixels the plane holds.  The mask the
    message names (at most a quarter of the samples seen) and every smaller
    one pass this test themselves: the window shrinks with the mask, so a
    quarter of this window's samples alone could warn again.
    """
    if rows * cols <= 1:  # one pixel (any U: a constant plane): nothing to flatten
        return
    mask = int(params.get("mask", 25))
    region = params.get("region")
    upsampled = not params.get("cross", True) and scale > 1
    if upsampled:  # the window lies on the bicubic plane
        rows, cols = rows * scale, cols * scale

    def flattens(n):
        side, seen = _window_seen(method, n, region, rows, cols)
        return seen < side * side and seen < 2 * n  # clipped by the plane, not chosen so

    side, seen = _window_seen(method, mask, region, rows, cols)
    if flattens(mask):
        keeps = 1
        while keeps < max(1, seen // 4) and not flattens(keeps + 1):
            keeps += 1
        plane = f"{cols}x{rows}{' upsampled' * upsampled}"  # width x height, as elsewhere
        advice = fix.format(keeps)
        if keeps == 1:  # no mask is smaller than 1
            advice = advice.replace("of 1 or less", "of 1")
        if keeps == 1 and method == "geodesic" and params.get("gamma", 1.0) not in (None, 1.0):
            advice += " (without gamma: a mask of 1 grows nothing for it to weigh)"
        warn_caller(f"{method}: a {plane} image clips the {side}x{side} sampling window "
                    f"to {seen} sample{'s' * (seen != 1)}, so the mask of {mask} averages "
                    f"{min(mask, seen)} of them and flattens the picture; " + advice)


def _render_into(rt, run, output, out_dtype, shape, alpha_bounds):
    """``run(dtype, buffer)`` renders a tile of `shape` into `output`.

    With premultiplied alpha (`alpha_bounds`, the device buffer of
    `upsample.premultiply`'s range) it renders float32 into a device buffer
    first, which kernels/store.cl divides by alpha and stores into `output`.
    """
    if alpha_bounds is None:
        return run(out_dtype, output)
    floats = stages.empty(rt, int(np.prod(shape)) * 4)
    run(np.dtype(np.float32), floats)
    stages.store_unpremultiplied(rt, floats, output, shape, out_dtype, alpha_bounds)


#: Where a job's relaxation or filter runs more than once, its progress counts
#: this many units per run (`_PartsProgress`).
PROGRESS_UNITS = 1000


class _PartsProgress:
    """One `progress(done, total)` over runs that each count from the start.

    With one run its counts pass through unchanged; with n, run k's
    (done, total) is reported as k * 1000 + 1000 * done // total out of
    n * 1000, and only when that rises (a tiled roundup restarted its count on
    every tile, and reached done == total many times).
    """

    def __init__(self, progress, parts: int):
        self.progress, self.parts, self.reported = progress, parts, -1

    def part(self, index: int):
        if self.progress is None or self.parts <= 1:
            return self.progress

        def report(done, total):
            value = index * PROGRESS_UNITS + min(done, total) * PROGRESS_UNITS // max(total, 1)
            if value > self.reported:
                self.reported = value
                self.progress(value, self.parts * PROGRESS_UNITS)

        return report


class _CropRenderer:
    """The method run on the tile's input crop plus its halo; the halo's output is cut."""

    def __init__(self, rt, colour, scale, out_dtype, method, params, alpha_bounds=None,
                 progress=None):
        self.rt, self.colour, self.scale, self.out_dtype = rt, colour, scale, out_dtype
        self.method, self.params, self.alpha_bounds = method, params, alpha_bounds
        self.halo = halo(method, scale, params)
        self.progress = progress  # the filters' kernels, tile by tile

    def _run(self, crop_buf, rows, cols, channels, out_dtype, output):
        rt, u = self.rt, self.scale
        if self.method == "roundup":
            from .filtering import roundup_on_device

            roundup_on_device(rt, crop_buf, rows, cols, channels, u, out_dtype=out_dtype,
                              output=output, progress=self.progress, **self.params)
        elif self.method == "geodesic":
            from .geodesic_filter import geodesic_on_device

            geodesic_on_device(rt, crop_buf, rows, cols, channels, u, out_dtype=out_dtype,
                               output=output, progress=self.progress, **self.params)
        else:
            stages.resample(rt, crop_buf, rows, cols, channels, u, self.method, out_dtype,
                            output=output)

    def render(self, tile: Tile, dest: np.ndarray):
        """Write the tile's output into `dest`, an array (or view) of its shape."""
        rows, cols, channels = self.colour.shape
        h, u = self.halo, self.scale
        r0, r1 = max(tile.row0 - h, 0), min(tile.row1 + h, rows)
        c0, c1 = max(tile.col0 - h, 0), min(tile.col1 + h, cols)
        crop_buf = stages.to_device(self.rt, self.colour[r0:r1, c0:c1])
        whole = ((r0, r1, c0, c1) == (tile.row0, tile.row1, tile.col0, tile.col1)
                 and dest.flags.c_contiguous)
        crop_shape = ((r1 - r0) * u, (c1 - c0) * u, channels)
        host, buffer = stages.host_output(self.rt, crop_shape, self.out_dtype,
                                          host=dest if whole else None)
        _render_into(self.rt,
                     lambda dtype, output: self._run(crop_buf, r1 - r0, c1 - c0, channels,
                                                     dtype, output),
                     buffer, self.out_dtype, crop_shape, self.alpha_bounds)
        stages.finish_host_output(self.rt, buffer, host)
        if not whole:  # cut the halo's output away
            y0, x0 = (tile.row0 - r0) * u, (tile.col0 - c0) * u
            dest[...] = host[y0:y0 + dest.shape[0], x0:x0 + dest.shape[1]]


class TiledUpsample:
    """An upsampling job split into tiles; iterate `bands` for the output.

    Parameters are those of `pixmig_cl.upsample`; `tile` is the tile side in
    input pixels (None: from the device's memory, see `tile_side`).
    """

    def __init__(self, image, scale, *, method="migrate", preset=None, device=None,
                 tile=None, band_budget=BAND_BUDGET, lattice_rows=None, **params):
        from .upsample import (METHODS, _as_float_image, _check_scale, _device_dtype,
                               _params, fewer_channels, has_alpha, premultiply, resolve_noise)

        if not isinstance(method, str) or method not in METHODS:
            raise ParameterError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        self.scale = _check_scale(scale)
        self.method = method
        if method == "migrate":
            self.settings = _params(preset, params)
        else:
            if preset is not None:
                raise ParameterError("preset applies to method 'migrate' only")
            params = {k: v for k, v in params.items() if v is not None}  # None: the default
            self.settings = None
            if method in ("roundup", "geodesic"):
                self._check_filter(method, params)
            elif params:
                from .upsample import UPSAMPLE_OPTIONS

                raise ParameterError(f"method {method!r} takes no parameters; got "
                                     f"{with_hints(params, UPSAMPLE_OPTIONS)}")
        self.params = params
        check_device_spec(device)
        if tile is not None:  # before the image is converted: a bad one fails at once
            tile = check_int("tile (input pixels)", tile, low=1)
        band_budget = check_int("band_budget (bytes)", band_budget, low=1)
        if lattice_rows is not None:
            if method != "migrate":
                raise ParameterError(f"lattice_rows applies to method 'migrate' only, not "
                                     f"{method!r}")
            lattice_rows = check_int("lattice_rows", lattice_rows, low=1)
        colour, self.dtype, self.grey = _as_float_image(image)
        out_channels = colour.shape[2]
        # A grey picture saved as RGB, or an opaque alpha: the work is on fewer channels.
        self.colour, self.channel_plan = fewer_channels(colour)
        if method in ("roundup", "geodesic"):
            _warn_if_mask_flattens(method, params, *self.colour.shape[:2], self.scale)
        self._bounds = None
        rows, cols, channels = self.colour.shape
        self.out_dtype = _device_dtype(self.dtype)
        self.rt = get_runtime(device)
        # With alpha the work is on premultiplied colour (docs/DESIGN.md); the
        # renderers get the device buffer of the straight colour's range.
        self.alpha_bounds = None
        if has_alpha(channels):
            self.alpha_bounds = stages.to_device(self.rt, premultiply(self.colour))
        if self.settings is not None:  # read once from the whole image, for every strip
            self.settings = resolve_noise(self.settings, self.colour, self.scale)
        itemsize = np.dtype(self.out_dtype).itemsize
        if tile is None:
            # A premultiplied tile is rendered as float32 before it is stored.
            side = tile_side(self.rt, method, self.scale, channels,
                             itemsize + 4 * (self.alpha_bounds is not None), params)
        else:
            # Any side gives the same picture; larger than the kernels' int indices can
            # reach (a 32x output tile of 1400^2 input px) would write out of bounds.
            reach = halo(method, self.scale, params) if method != "migrate" else 0
            side = min(tile, max_tile_side(self.scale, channels, reach))
        # Output bytes of one input row (in the image's own channels, which the
        # bands come back in); a band holds at most band_budget of them.
        input_row_bytes = cols * self.scale ** 2 * out_channels * itemsize
        band_rows = max(1, band_budget // input_row_bytes)
        self.tile_side = side
        self.strip_rows = self._strip_rows(lattice_rows)
        self.strips = []  # (first row, end row, bands) per lattice strip
        for row0 in range(0, rows, self.strip_rows):
            row1 = min(row0 + self.strip_rows, rows)
            bands = plan_bands(row1 - row0, cols, side, band_rows)
            self.strips.append((row0, row1, [[Tile(t.row0 + row0, t.row1 + row0, t.col0, t.col1)
                                              for t in band] for band in bands]))
        self.bands_plan = [band for _, _, bands in self.strips for band in bands]
        u = self.scale
        self.out_shape = (rows * u, cols * u) + (() if self.grey else (out_channels,))

    def _strip_rows(self, lattice_rows) -> int:
        """Input rows per migrate lattice: all of them if the lattice fits the device."""
        rows, cols, _ = self.colour.shape
        if lattice_rows is not None:
            return lattice_rows
        if self.method != "migrate":
            return rows  # the filters' tiles carry their own halos
        budget = lattice_budget(self.rt)
        render = lattice_render_samples(self.settings, self.scale, self.colour.shape[2])
        per_node = LATTICE_BYTES_PER_NODE + 4 * render
        samples_per_node = max(8, render)  # maps: one float8 a triangle
        # The render is one buffer: it must also pass max_mem_alloc_size.
        nodes = min(budget // per_node, INDEX_LIMIT // samples_per_node,
                    self.rt.max_alloc() // (4 * samples_per_node))
        if rows * cols <= nodes:
            return rows
        fit = nodes // cols - 2 * LATTICE_HALO
        if fit < 1:  # strips are full-width: not even one row and its halo fits
            raise ValueError(
                f"migrate of a {cols}x{rows} image: even a lattice strip of one row (and "
                f"{2 * LATTICE_HALO} rows of halo) across its {cols} columns needs more than "
                f"{self.rt.entry.name} can give one lattice; the picture is too wide for "
                f"this device: cut it into narrower pieces, downsample it, or use a device "
                f"with more memory")
        return fit  # thin strips only where the picture is very wide: slower, not worse

    @staticmethod
    def _check_filter(method, params):
        from .upsample import FILTER_OPTIONS

        allowed = FILTER_OPTIONS[method]
        # Names first: a misspelt cross= must not read as cross left at its default
        # (passes=1 with an edge_penalty would then advise the very cross=False given).
        unknown = sorted(set(params) - allowed)
        if unknown:
            from .upsample import UPSAMPLE_OPTIONS, elsewhere

            raise ParameterError(unknown_names(
                f"{method} parameter", unknown, allowed, others=UPSAMPLE_OPTIONS,
                advice=elsewhere(unknown, UPSAMPLE_OPTIONS, method)))
        if method == "roundup":
            from .filtering import check_settings

            check_settings(params.get("mask", 25), params.get("region"),
                           params.get("alpha", 0.15), params.get("passes", 2),
                           params.get("edge_penalty", 0.0), params.get("cross", True))
        else:
            from .geodesic_filter import check_settings

            check_settings(params.get("mask", 25), params.get("gamma", 1.0))
        for name in ("cross", "prefilter"):
            if name in params:
                check_bool(name, params[name])

    @property
    def tiles(self) -> int:
        return sum(len(band) for band in self.bands_plan)

    @property
    def progress_parts(self) -> int:
        """Runs that each count `progress` from the start: lattice strips (migrate)
        or tiles (the filters); 1 for most pictures."""
        return len(self.strips) if self.method == "migrate" else self.tiles

    def _renderer(self, progress, row0, row1):
        """The renderer of the strip of input rows row0:row1."""
        if self.method != "migrate":
            return _CropRenderer(self.rt, self.colour, self.scale, self.out_dtype, self.method,
                                 self.params, self.alpha_bounds, progress)
        rows = self.colour.shape[0]
        first, end = max(row0 - LATTICE_HALO, 0), min(row1 + LATTICE_HALO, rows)
        if self._bounds is None:
            self._bounds = channel_range(self.colour)
        renderer = _MigrateRenderer(self.rt, self.colour[first:end], self.scale, self.out_dtype,
                                    self.settings, progress, origin=first, bounds=self._bounds,
                                    alpha_bounds=self.alpha_bounds)
        # Keep the strip's own nodes: `positions` returns them.
        if renderer.position is not None:
            cols = self.colour.shape[1]
            nodes = stages.from_device(self.rt, renderer.position, (end - first, cols, 2),
                                       np.float32)[row0 - first:row1 - first]
            nodes[..., 1] += first * self.scale
            if self._positions is None:
                self._positions = stages.rest_positions(rows, cols, self.scale)
            self._positions[row0:row1] = nodes
        return renderer

    _positions = None

    def positions(self) -> np.ndarray:
        """(x, y) of every lattice node after a migrate run, (rows, cols, 2) float32."""
        rows, cols, _ = self.colour.shape
        if self._positions is None:
            return stages.rest_positions(rows, cols, self.scale)
        return self._positions

    def bands(self, *, progress: Callable | None = None, tile_progress: Callable | None = None,
              out: np.ndarray | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Yield (output row, band) pairs from top to bottom.

        A band is (band rows, cols*U[, channels]) in the input's dtype.  With
        `out` (an array of `out_shape`) the bands are views into it.
        `progress(done, total)` reports the relaxation (migrate) or the
        filter's kernels (roundup, geodesic); where those run more than once
        (`progress_parts` strips or tiles), in thousandths of one, so that
        `done` only rises and reaches `total` once.  `tile_progress(done,
        total)` reports the tiles.
        """
        ending = None if progress is None else stages.ProgressToEnd(progress)
        overall = _PartsProgress(ending, self.progress_parts)
        if tile_progress is not None:
            # The clock starts before the first lattice relaxes: a large picture's
            # first strip is most of a long wait, and the bar then counts it.
            tile_progress(0, self.tiles)
        done = 0
        for strip, (strip_row0, strip_row1, strip_bands) in enumerate(self.strips):
            renderer = self._renderer(overall.part(strip), strip_row0, strip_row1)
            for band in strip_bands:
                yield from self._band(renderer, band, out, tile_progress, done, overall)
                done += len(band)
            renderer = None  # free this strip's lattice before the next one is built
        if ending is not None:
            ending.finish()

    def _band(self, renderer, band, out, tile_progress, done, overall):
        """Render one band of tiles and yield (output row, band)."""
        from .upsample import restore_channels

        u, channels = self.scale, self.colour.shape[2]
        first = band[0]
        band_rows = (first.row1 - first.row0) * u
        shape = (band_rows, self.out_shape[1], channels)
        if out is not None:
            target = out[first.row0 * u:first.row0 * u + band_rows]
            target = target.reshape(shape) if self.grey else target  # grey: one channel
        else:
            target = None
        direct = self.out_dtype == self.dtype and self.channel_plan is None
        host = target if target is not None and direct else None
        if host is None:
            host = np.empty(shape, self.out_dtype)
        for index, tile in enumerate(band, done):
            if self.method != "migrate":
                renderer.progress = overall.part(index)
            width = (tile.col1 - tile.col0) * u
            renderer.render(tile, host[:, tile.col0 * u:tile.col0 * u + width])
            done += 1
            if tile_progress is not None:
                tile_progress(done, self.tiles)
        band_out = _as_input_dtype(host, self.dtype)
        if self.channel_plan is not None:
            band_out = restore_channels(band_out, self.channel_plan, out=target)
        elif target is not None and band_out is not target:
            target[...] = band_out
            band_out = target
        if self.grey:
            band_out = band_out.reshape(shape[:2])
        yield first.row0 * u, band_out

    def run(self, *, progress=None, tile_progress=None) -> np.ndarray:
        """The whole output as one array."""
        out = np.empty(self.out_shape, self.dtype)
        for _ in self.bands(progress=progress, tile_progress=tile_progress, out=out):
            pass
        return out
