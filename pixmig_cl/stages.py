"""Device stages of the pipeline, one function per kernel.

Each function takes and returns device buffers, so a pipeline can chain them
without bringing data back to the host.  Images on the device are float32,
interleaved (row, column, channel), normalised to 0-1 for integer inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .runtime import Runtime, _cl

SPRING_TABLE = np.dtype([(name, np.float32) for name in (
    "rank_top", "rank_mid", "rest_min", "spacing",
    "stiffness", "stiffness_weak", "damping", "damping_weak", "min_strength")])

RELAX_SETTINGS = np.dtype(
    [(name, np.float32) for name in (
        "spacing", "angular", "time_step", "max_step",
        "tether_radius", "tether", "max_offset")]
    + [(name, np.int32) for name in ("pinned", "mass_from_springs", "anchored", "pulled", "pad2")])

OUTPUT_TYPES = {
    np.dtype(np.uint8): ("uchar", "-DOUT_UCHAR"),
    np.dtype(np.uint16): ("ushort", "-DOUT_USHORT"),
    np.dtype(np.float32): ("float", "-DOUT_FLOAT"),
}

_RUN = 8  # pixels per work-item of interpolate_owned

RESAMPLE_METHODS = {"nearest": 0, "bilinear": 1, "bicubic": 2}


def to_device(rt: Runtime, array: np.ndarray):
    """A read-write device buffer holding a copy of `array`."""
    cl = _cl()
    array = np.ascontiguousarray(array)
    if array.size == 0:
        return empty(rt, 0)
    return cl.Buffer(rt.context, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
                     hostbuf=array)


def empty(rt: Runtime, nbytes: int):
    cl = _cl()
    return cl.Buffer(rt.context, cl.mem_flags.READ_WRITE, size=max(int(nbytes), 1))


def from_device(rt: Runtime, buffer, shape, dtype) -> np.ndarray:
    """Copy a device buffer into a new host array of `shape` and `dtype`."""
    cl = _cl()
    host = np.empty(shape, dtype)
    if host.size:
        rt.finish()  # stoppable: the copy below then waits for nothing but itself
        cl.enqueue_copy(rt.queue, host, buffer)
    return host


def host_output(rt: Runtime, shape, dtype, host=None):
    """A host array and a device buffer that shares its memory where the device can.

    On CPU devices the kernels then write straight into the array, which saves
    a copy of the (large) output; call `finish_host_output` before reading.
    `host`, if given, is the array to use (C-contiguous, of `shape` and `dtype`).
    """
    cl = _cl()
    if host is None:
        host = np.empty(shape, dtype)
    elif host.shape != tuple(shape) or host.dtype != dtype or not host.flags.c_contiguous:
        raise ValueError("host must be a C-contiguous array of the given shape and dtype")
    if host.size == 0:
        return host, empty(rt, 1)
    buffer = cl.Buffer(rt.context, cl.mem_flags.WRITE_ONLY | cl.mem_flags.USE_HOST_PTR,
                       hostbuf=host)
    rt.hold_until_finished(host, buffer)
    return host, buffer


def finish_host_output(rt: Runtime, buffer, host: np.ndarray) -> np.ndarray:
    """Make the device's writes to a `host_output` buffer visible in `host`."""
    cl = _cl()
    if host.size:
        rt.finish()  # stoppable, see Runtime.finish
        mapped, _ = cl.enqueue_map_buffer(rt.queue, buffer, cl.map_flags.READ, 0, host.shape,
                                          host.dtype, is_blocking=True)
        mapped.base.release()
    return host


def read_result(rt: Runtime, buffer, shape, dtype, alpha: bool = False) -> np.ndarray:
    """A float32 device image as a host array of `dtype` (uint8, uint16 or float32).

    Integers go through the quantising store of kernels/store.h on the device
    (round half to even, saturate) straight into host memory.  With `alpha`
    (straight colour, alpha last), colour is 0 wherever alpha stores as 0
    (kernels/store.cl's store_with_alpha), floats included.
    """
    if np.dtype(dtype) == np.float32 and not alpha:
        return from_device(rt, buffer, shape, np.float32)
    result, output = host_output(rt, shape, dtype)
    count = int(np.prod(shape))
    if count and alpha:
        pixels = count // int(shape[-1])
        rt.kernel("store.cl", "store_with_alpha", _channel_options(shape[-1], dtype))(
            rt.queue, *launch(rt, pixels), buffer, output, np.int32(pixels))
    elif count:
        rt.kernel("store.cl", "store_image", _channel_options(1, dtype))(
            rt.queue, *launch(rt, count), buffer, output, np.int32(count))
    return finish_host_output(rt, output, result)


def store_unpremultiplied(rt: Runtime, floats, output, shape, dtype, bounds):
    """Premultiplied float32 `floats` of `shape` (..., 2 or 4 channels, alpha last)
    stored into `output` as straight colour of `dtype`, each channel clamped to
    `bounds` (a device buffer of `upsample.premultiply`'s (2, channels) range;
    kernels/store.cl)."""
    channels = int(shape[-1])
    pixels = int(np.prod(shape[:-1]))
    if pixels:
        rt.kernel("store.cl", "store_unpremultiplied", _channel_options(channels, dtype))(
            rt.queue, *launch(rt, pixels), floats, output, np.int32(pixels), bounds)
    return output


#: Work-group shape of the launches.  Fixed, so that PoCL compiles each kernel
#: once instead of once for every work-group size it would pick for a new image
#: or tile size (an upsample of a size not seen before spent 1.8 s compiling);
#: a GPU wants groups of 64 or more.  The kernels bounds-check the padding.
LAUNCH_GROUP = 64


def launch(rt: Runtime, cols: int, rows: int | None = None, group=None):
    """(global, local) sizes for cols (x rows) work-items, padded to the work-group.

    One-dimensional without `rows`.  `group` is the work-group shape
    (default LAUNCH_GROUP x 1); left to the device (local None) where it, or
    a kernel built on it, cannot take a group that large.
    """
    if group is None:
        group = (LAUNCH_GROUP,) if rows is None else (LAUNCH_GROUP, 1)
    sizes = (cols,) if rows is None else (cols, rows)
    if rt.group_limit < int(np.prod(group)) or not fits_items(rt, group):
        return tuple(max(int(n), 1) for n in sizes), None
    return tuple(-(-max(int(n), 1) // g) * g for n, g in zip(sizes, group)), tuple(group)


def fits_items(rt: Runtime, group) -> bool:
    """Whether every side of `group` is within the device's CL_DEVICE_MAX_WORK_ITEM_SIZES."""
    limits = getattr(rt, "item_limits", None) or ()
    return all(int(g) <= int(n) for g, n in zip(group, limits))


#: Work one launch of a heavy kernel may hold, in the units of the callers'
#: `work_per_item` (about 0.5 s on a 2-core CPU, tens of ms on a GPU), so that
#: however large the tile, no launch runs into a display GPU's watchdog (2 s
#: on Windows).
BAND_WORK = 1 << 28


def band_work(rt: Runtime) -> int | None:
    """The work one launch may hold on `rt`'s device: BAND_WORK on a GPU, else None
    (one launch).  A CPU has no watchdog, and bands cost it 8 % (geodesic, mask
    256, 1 MP: the cores idle at the end of each band)."""
    return BAND_WORK if rt.entry.kind == "GPU" else None


#: Bands a launch is cut into when its progress is reported (`enqueue_in_bands`):
#: 16 cost nothing measurable on PoCL (roundup 512^2 at 8x: 4.44-4.78 s against
#: 4.58-5.00 s in one launch).
PROGRESS_BANDS = 16


def enqueue_in_bands(rt: Runtime, kernel, grid, local, args, work_per_item: int,
                     progress=None):
    """Enqueue `kernel` over the 2-D `grid` in bands of rows of at most `band_work(rt)`.

    Bands are whole work-group rows (the kernels read their global ids, which
    include the band's offset), so the result is the same as one launch.  With
    `progress`, the launch is cut into PROGRESS_BANDS bands at least, and
    ``progress(done, total)`` is called as each band is done on the device.
    """
    budget = band_work(rt)
    cols, rows = int(grid[0]), int(grid[1])
    if budget is None and progress is None:
        kernel(rt.queue, (cols, rows), local, *args)
        return
    step = 1 if local is None else int(local[1])
    band = rows
    if budget is not None:
        per_row = max(1, int(work_per_item)) * cols
        band = max(step, budget // per_row // step * step)
    if progress is not None:
        band = min(band, max(step, -(-rows // PROGRESS_BANDS // step) * step))
    total = -(-rows // band)
    for index, first in enumerate(range(0, rows, band)):
        kernel(rt.queue, (cols, min(band, rows - first)), local, *args, global_offset=(0, first))
        if progress is not None:
            rt.finish()
            progress(index + 1, total)
        elif band < rows:
            rt.queue.flush()  # each band reaches the device as it is queued


class ProgressToEnd:
    """`progress(done, total)` that a job ends with `finish`, so that ``done``
    reaches ``total`` even where nothing was counted (bicubic, ``iterations=0``,
    a one-region warp): a caller's bar then always completes."""

    def __init__(self, progress):
        self.progress, self.done, self.total = progress, 0, None

    def __call__(self, done: int, total: int):
        self.done, self.total = done, total
        self.progress(done, total)

    def finish(self):
        if self.total is None:
            self.progress(1, 1)
        elif self.done < self.total:
            self.progress(self.total, self.total)


def progress_part(progress, index: int, parts: int):
    """`progress` for part `index` of `parts` equal parts of a job (None stays None)."""
    if progress is None:
        return None
    return lambda done, total: progress(index * total + done, parts * total)


def _channel_options(channels: int, out_dtype=None) -> tuple[str, ...]:
    options = (f"-DCHANNELS={int(channels)}",)
    if out_dtype is not None:
        ctype, flag = OUTPUT_TYPES[np.dtype(out_dtype)]
        options += (f"-DOUT_T={ctype}", flag)
    return options


def sobel_gradient(rt: Runtime, colour, rows: int, cols: int, channels: int):
    """Per-pixel gradient (Gx, Gy) as float2; see kernels/sobel.cl."""
    gradient = empty(rt, rows * cols * 8)
    kernel = rt.kernel("sobel.cl", "sobel_gradient", _channel_options(channels))
    kernel(rt.queue, *launch(rt, cols, rows), colour, gradient, np.int32(rows), np.int32(cols))
    return gradient


@dataclass
class SpringBuffers:
    """Per-spring device buffers; horizontal is rows x (cols-1), vertical (rows-1) x cols."""
    strength_h: object
    strength_v: object
    tangent_h: object
    tangent_v: object
    params_h: object = None
    params_v: object = None
    elected_h: object = None     # uchar flags of the edge election, when it ran
    elected_v: object = None


def spring_strength(rt: Runtime, gradient, rows: int, cols: int,
                    magnitude: bool = False) -> SpringBuffers:
    """Spring strength M(s) and edge tangent for every spring; M(s) is the gradient
    component along the spring, or with `magnitude` its magnitude (Eq. 4.3)."""
    n_h, n_v = rows * (cols - 1), (rows - 1) * cols
    springs = SpringBuffers(empty(rt, n_h * 4), empty(rt, n_v * 4),
                            empty(rt, n_h * 8), empty(rt, n_v * 8))
    kernel = rt.kernel("springs.cl", "spring_strength",
                       ("-DSPRING_MAGNITUDE",) if magnitude else ())
    kernel(rt.queue, *launch(rt, cols, rows), gradient, springs.strength_h, springs.strength_v,
           springs.tangent_h, springs.tangent_v, np.int32(rows), np.int32(cols))
    return springs


def assign_springs(rt: Runtime, springs: SpringBuffers, rows: int, cols: int,
                   table: dict) -> SpringBuffers:
    """Rank the springs and fill their (rest, stiffness, damping, rank) parameters."""
    springs.params_h = empty(rt, rows * (cols - 1) * 16)
    springs.params_v = empty(rt, (rows - 1) * cols * 16)
    packed = np.zeros((), SPRING_TABLE)
    for name in SPRING_TABLE.names:
        packed[name] = table.get(name, 0.0)
    kernel = rt.kernel("springs.cl", "assign_springs")
    kernel(rt.queue, *launch(rt, cols, rows), springs.strength_h, springs.strength_v,
           springs.params_h, springs.params_v, np.int32(rows), np.int32(cols), packed)
    return springs


def region_springs(rt: Runtime, region_map, rows: int, cols: int,
                   damping: float) -> SpringBuffers:
    """Springs from a per-pixel (rest, stiffness) map (the warp), with no angular term."""
    cl = _cl()
    n_h, n_v = rows * (cols - 1), (rows - 1) * cols
    springs = SpringBuffers(None, None, empty(rt, n_h * 8), empty(rt, n_v * 8),
                            empty(rt, n_h * 16), empty(rt, n_v * 16))
    for buffer, count in ((springs.tangent_h, n_h), (springs.tangent_v, n_v)):
        if count:
            cl.enqueue_fill_buffer(rt.queue, buffer, np.float32(0), 0, count * 8)
    rt.kernel("springs.cl", "region_springs")(
        rt.queue, *launch(rt, cols, rows), region_map, springs.params_h, springs.params_v,
        np.int32(rows), np.int32(cols), np.float32(damping))
    return springs


def cross_bilateral(rt: Runtime, values, guide, rows: int, cols: int, channels: int,
                    sigma_spatial: float, sigma_range: float, stride: int):
    """Cross-bilateral smoothing of a float2 map against `guide` (see kernels/smoothing.cl)."""
    stride = max(int(stride), 1)
    radius = stride * max(int(np.ceil(2.0 * sigma_spatial / stride)), 1)
    smoothed = empty(rt, rows * cols * 8)
    rt.kernel("smoothing.cl", "cross_bilateral", _channel_options(channels))(
        rt.queue, *launch(rt, cols, rows), values, guide, smoothed, np.int32(rows),
        np.int32(cols), np.int32(radius), np.int32(stride),
        np.float32(1.0 / (2.0 * sigma_spatial ** 2)), np.float32(1.0 / (2.0 * sigma_range ** 2)))
    return smoothed


def _slic_options(channels: int, colours: int, summed: bool = False) -> tuple[str, ...]:
    return (_channel_options(channels) + (f"-DCOLOURS={int(colours)}",)
            + (("-DSLIC_SUM",) if summed else ()))


def slic_assign(rt: Runtime, colour, centres, cell_index, labels, rows: int, cols: int,
                channels: int,
                colours: int, cells: tuple[int, int], colour_weight: float,
                spatial_weight: float, summed: bool = False):
    """Label every pixel with its nearest centre (kernels/slic.cl); `cell_index` holds
    the grid row of each row, then the grid column of each column; `summed` adds
    the colour and spatial terms (Eq. 5.1) where the default adds them in quadrature."""
    rt.kernel("slic.cl", "slic_assign", _slic_options(channels, colours, summed))(
        rt.queue, *launch(rt, cols, rows), colour, centres, cell_index, labels, np.int32(rows),
        np.int32(cols), np.int32(cells[0]), np.int32(cells[1]), np.float32(colour_weight),
        np.float32(spatial_weight))
    return labels


def slic_update(rt: Runtime, colour, labels, windows, centres, partials, cols: int,
                channels: int, colours: int, centre_count: int, strips: int, strip: int):
    """Move every centre to the centroid of its members, in place; `windows` are the
    (first row, end row, first column, end column) that hold each centre's members,
    summed in `strips` strips of `strip` rows into `partials`."""
    options = _slic_options(channels, colours)
    rt.kernel("slic.cl", "slic_strip_sums", options)(
        rt.queue, *launch(rt, strips * centre_count), colour, labels, windows, partials,
        np.int32(cols), np.int32(centre_count), np.int32(strips), np.int32(strip))
    rt.kernel("slic.cl", "slic_update", options)(
        rt.queue, *launch(rt, centre_count), partials, windows, centres, np.int32(centre_count),
        np.int32(strips))
    return centres


def rest_positions(rows: int, cols: int, spacing: float) -> np.ndarray:
    """Rest position (x, y) of every node, in output pixels, shape (rows, cols, 2)."""
    x = (np.arange(cols, dtype=np.float32) + 0.5) * spacing - 0.5
    y = (np.arange(rows, dtype=np.float32) + 0.5) * spacing - 0.5
    grid = np.empty((rows, cols, 2), np.float32)
    grid[..., 0] = x[None, :]
    grid[..., 1] = y[:, None]
    return grid


#: The most steps one relaxation step is cut into (`stable_substeps`): the cost stays bounded.
MAX_SUBSTEPS = 16


def stable_substeps(stiffness: float, time_step: float, damping: float) -> int:
    """Steps each of `time_step` is cut into so that the explicit relaxation stays stable.

    The stiffest mode of a lattice is the node-scale checkerboard: stretched
    springs resist sideways motion too, so a node of unit mass on four
    springs of stiffness k oscillates at up to w = sqrt(8k) (a pull of
    stiffness a on one axis, as the edge anchors are, counts as k = a / 8).
    The damped symplectic Euler step of `relax_step` (v += dt (F - mu v),
    x += dt v) is stable for dt^2 w^2 < 4 - 2 mu dt.  Past it nodes overshoot
    and the max_step clamp leaves them jittering.  The smallest n with
    (dt / n)^2 8k < 4 - 2 mu dt / n, at most MAX_SUBSTEPS; `relax` then runs
    n steps of dt / n with max_step / n for each one asked: the same time at
    the same top speed.
    """
    stiffness = max(stiffness, 0.0)
    steps = 1
    while steps < MAX_SUBSTEPS and \
            (time_step / steps) ** 2 * 8.0 * stiffness >= 4.0 - 2.0 * damping * time_step / steps:
        steps += 1
    return steps


def relax(rt: Runtime, springs: SpringBuffers, rows: int, cols: int, settings: dict,
          iterations: int, position=None, progress=None, anchor=None, home_pull=None,
          substeps: int = 1):
    """Run `iterations` relaxation steps from rest (or from `position`); returns positions.

    A given `position` buffer is used as one of the ping-pong buffers, so its
    contents are overwritten.  `anchor` (float8 per node, `edge_anchors`) adds
    the sub-pixel edge anchors to every step, `home_pull` (float per node,
    `home_pull`) a pull of that stiffness towards each node's home.  With
    `substeps` n (`stable_substeps`), each step is n of time_step / n and
    max_step / n; `progress` still counts the `iterations` asked for.
    """
    if substeps > 1:
        settings = dict(settings, time_step=settings["time_step"] / substeps,
                        max_step=settings["max_step"] / substeps)
        iterations = int(iterations) * substeps
        if progress is not None:
            report = progress
            progress = lambda done, total: report(done // substeps, total // substeps)  # noqa: E731
    cl = _cl()
    if rows < 2 or cols < 2:  # spring_forces loads a node's right and down springs
        raise ValueError(f"a lattice to relax needs 2x2 nodes or more, got {cols}x{rows}")
    nbytes = rows * cols * 8
    if position is None:
        position = to_device(rt, rest_positions(rows, cols, settings["spacing"]))
    velocity = empty(rt, nbytes)
    cl.enqueue_fill_buffer(rt.queue, velocity, np.float32(0), 0, nbytes)
    position_next, velocity_next = empty(rt, nbytes), empty(rt, nbytes)
    force_h, force_v = empty(rt, rows * (cols - 1) * 8), empty(rt, (rows - 1) * cols * 8)
    constants_struct = np.zeros((), RELAX_SETTINGS)
    for name in RELAX_SETTINGS.names:
        constants_struct[name] = settings.get(name, 0)
    constants_struct["anchored"] = int(anchor is not None)
    constants_struct["pulled"] = int(home_pull is not None)
    # relax_step reads these for every node and drops the values unless they are
    # on: zeros, so that no uninitialised memory is read.
    if anchor is None:
        anchor = to_device(rt, np.zeros(8, np.float32))
    if home_pull is None:
        home_pull = to_device(rt, np.zeros(1, np.float32))
    # Eq. 4.6 as written (upsample.MigrateParams.angular_along_gradient): a build option.
    options = ("-DANGULAR_ALONG_GRADIENT",) if settings.get("angular_along_gradient") else ()
    pack, forces, node_constants, step_kernel = (rt.kernel("forces.cl", name, options)
                                                 for name in ("pack_springs", "spring_forces",
                                                              "node_constants", "relax_step"))
    grid = launch(rt, cols, rows)  # after the kernels: their group limits count
    packed_h, packed_v = empty(rt, rows * (cols - 1) * 16), empty(rt, (rows - 1) * cols * 16)
    pack(rt.queue, *grid, springs.params_h, springs.params_v, springs.tangent_h,
         springs.tangent_v, packed_h, packed_v, np.int32(rows), np.int32(cols))
    # y_lane = 1: where y lies in a float2, a kernel argument (kernels/forces.cl).
    forces.set_args(position, packed_h, packed_v, force_h, force_v,
                    np.int32(rows), np.int32(cols), np.float32(settings["angular"]), np.int32(1))
    constants = empty(rt, nbytes)
    node_constants(rt.queue, *grid, springs.params_h, springs.params_v, constants,
                   np.int32(rows), np.int32(cols),
                   np.int32(bool(settings.get("mass_from_springs"))))
    step_kernel.set_args(position, velocity, position_next, velocity_next, constants,
                         force_h, force_v, anchor, home_pull, np.int32(rows), np.int32(cols),
                         constants_struct, np.int32(1))
    for step in range(iterations):
        cl.enqueue_nd_range_kernel(rt.queue, forces, *grid)
        cl.enqueue_nd_range_kernel(rt.queue, step_kernel, *grid)
        position, position_next = position_next, position
        velocity, velocity_next = velocity_next, velocity
        forces.set_arg(0, position)
        for index, buffer in enumerate((position, velocity, position_next, velocity_next)):
            step_kernel.set_arg(index, buffer)
        # Report progress as the device gets there, not as steps are queued.
        if progress is not None and ((step + 1) % 10 == 0 or step + 1 == iterations):
            rt.finish()
            progress(step + 1, iterations)
    return position


def smooth_displacement(rt: Runtime, position, rows: int, cols: int, spacing: float,
                        passes: int):
    """`passes` rounds of the [1 2 1]^2 / 16 filter over the nodes' displacements.

    Rows then columns each round (kernels/forces.cl, ``smooth_displacement``);
    returns a new buffer, or `position` itself for 0 passes.
    """
    if passes <= 0:
        return position
    kernel = rt.kernel("forces.cl", "smooth_displacement")
    grid = launch(rt, cols, rows)
    source, spare = position, empty(rt, rows * cols * 8)
    target, other = spare, empty(rt, rows * cols * 8)
    for _ in range(passes):
        for along_rows in (1, 0):
            kernel(rt.queue, *grid, source, target, np.int32(rows), np.int32(cols),
                   np.float32(spacing), np.int32(along_rows))
            source, target = target, (other if target is spare else spare)
    return source


def choose_diagonals(rt: Runtime, colour, rows: int, cols: int, channels: int):
    """Per-quad diagonal choice (uchar): 1 splits along the anti-diagonal."""
    diagonal = empty(rt, (rows - 1) * (cols - 1))
    kernel = rt.kernel("interpolate.cl", "choose_diagonals", _channel_options(channels))
    kernel(rt.queue, *launch(rt, cols - 1, rows - 1), colour, diagonal,
           np.int32(rows), np.int32(cols))
    return diagonal


def fold_flags(rt: Runtime, position, diagonal, rows: int, cols: int, channels: int,
               spacing: float):
    """Per quad (uchar), 1 where the claim's verify pass must look: within
    2 d + 2 quads of a flipped or nearly degenerate triangle, d the farthest
    any node strays from home in cells; every quad where the lattice leaves
    its frame, which the argument needs (kernels/interpolate.cl)."""
    options = _channel_options(channels)
    farthest = to_device(rt, np.zeros(2, np.int32))  # the reach's d, and 1 if off the frame
    rt.kernel("interpolate.cl", "max_displacement", options)(
        rt.queue, *launch(rt, cols, rows), position, farthest, np.int32(rows),
        np.int32(cols), np.float32(spacing))
    quads = (rows - 1) * (cols - 1)
    flags = empty(rt, quads)
    _cl().enqueue_fill_buffer(rt.queue, flags, np.uint8(0), 0, quads)
    rt.kernel("interpolate.cl", "fold_flags", options)(
        rt.queue, *launch(rt, cols - 1, rows - 1), position, diagonal, farthest, flags,
        np.int32(rows), np.int32(cols))
    return flags


def triangle_maps(rt: Runtime, position, diagonal, rows: int, cols: int, channels: int):
    """Per-triangle barycentric maps of the deformed lattice (float8 per triangle)."""
    maps = empty(rt, (rows - 1) * (cols - 1) * 2 * 32)
    rt.kernel("interpolate.cl", "triangle_maps", _channel_options(channels))(
        rt.queue, *launch(rt, cols - 1, rows - 1), position, diagonal, maps, np.int32(rows),
        np.int32(cols))
    return maps


def interpolate_window(rt: Runtime, position, colour, diagonal, maps, rows: int, cols: int,
                       channels: int, spacing: int, out_dtype, search_rings: int, window,
                       output=None, backproject=None, flags=None):
    """Barycentric interpolation of the deformed lattice onto one output window.

    `window` is (row0, col0, win_rows, win_cols) in output pixels, inside the
    (rows*U, cols*U) plane; the result buffer holds that window only, and its
    pixels equal the whole output's there (kernels/interpolate.cl).
    `backproject` = (residual, lo, hi) input-sized buffers
    (`backprojection_residual`, `backprojection_range`) adds the bilinear
    residual to every pixel, clamped to [lo, hi] of its input pixel; a fourth
    buffer, `backprojection_columns` of the lattice, saves making it per window,
    and a fifth item, the focus of `backprojection_residual` (None: off),
    weights each pixel's residual.  `flags`: the lattice's `fold_flags`, made
    here where not given.
    """
    cl = _cl()
    row0, col0, win_rows, win_cols = (int(v) for v in window)
    pixels = win_rows * win_cols
    if output is None:
        output = empty(rt, pixels * channels * np.dtype(out_dtype).itemsize)
    owner = empty(rt, pixels * 4)
    cl.enqueue_fill_buffer(rt.queue, owner, np.int32(-1), 0, pixels * 4)
    # Only quads whose nodes can reach the window: a node stays within
    # search_rings - 1 cells of home.
    margin = int(search_rings) + 1
    q_row0 = max(row0 // spacing - margin, 0)
    q_col0 = max(col0 // spacing - margin, 0)
    q_row1 = min((row0 + win_rows - 1) // spacing + margin, rows - 2)
    q_col1 = min((col0 + win_cols - 1) // spacing + margin, cols - 2)
    window_args = (np.int32(row0), np.int32(col0), np.int32(win_rows), np.int32(win_cols))
    if flags is None:
        flags = fold_flags(rt, position, diagonal, rows, cols, channels, spacing)
    claim = rt.kernel("interpolate.cl", "claim_pixels", _channel_options(channels))
    quads = launch(rt, q_col1 - q_col0 + 1, q_row1 - q_row0 + 1)
    for verify in (0, 1):
        claim(rt.queue, *quads, position, diagonal, owner, np.int32(rows), np.int32(cols),
              *window_args, np.int32(q_row0), np.int32(q_col0), np.int32(verify), flags)
    options = _channel_options(channels, out_dtype)
    extra = ()
    if backproject is not None:
        bp_options, extra = _backproject_args(rt, backproject, rows, cols, channels, spacing)
        options += bp_options
    rt.kernel("interpolate.cl", "interpolate_owned", options + (f"-DRUN={_RUN}",))(
        rt.queue, *launch(rt, -(-win_cols // _RUN), win_rows), maps, diagonal, owner, colour,
        output, np.int32(cols), *window_args, *extra)
    rt.kernel("interpolate.cl", "interpolate_rest", options)(
        rt.queue, *launch(rt, win_cols, win_rows), maps, diagonal, owner, colour, output,
        np.int32(rows), np.int32(cols), *window_args, np.float32(spacing),
        np.int32(search_rings), *extra)
    return output


def _backproject_args(rt: Runtime, backproject, rows: int, cols: int, channels: int,
                      spacing: int):
    """(build options, arguments) of the interpolation kernels' BP_PARAMS for
    `backproject` = (residual, lo, hi[, columns[, focus]]), focus None or the
    (weights, sub[, columns]) of `backprojection_residual`."""
    residual, lo, hi, *more = backproject
    columns = more[0] if more and more[0] is not None else \
        backprojection_columns(rt, cols, channels, spacing)
    focus = more[1] if len(more) > 1 else None
    args = (residual, lo, hi, np.int32(rows), np.int32(cols), np.int32(spacing), columns)
    if focus is None:
        return ("-DBACKPROJECT",), args
    weights, sub, *focus_columns = focus
    focus_columns = focus_columns[0] if focus_columns else \
        backprojection_columns(rt, cols, channels, spacing, sub)
    return ("-DBACKPROJECT", "-DBP_FOCUS"), args + (weights, np.int32(sub), focus_columns)


def interpolate_lattice(rt: Runtime, position, colour, diagonal, rows: int, cols: int,
                        channels: int, spacing: int, out_dtype, search_rings: int,
                        output=None, backproject=None):
    """Barycentric interpolation of the deformed lattice onto (rows*U, cols*U)."""
    maps = triangle_maps(rt, position, diagonal, rows, cols, channels)
    return interpolate_window(rt, position, colour, diagonal, maps, rows, cols, channels,
                              spacing, out_dtype, search_rings,
                              (0, 0, rows * spacing, cols * spacing), output, backproject)


def resample(rt: Runtime, colour, rows: int, cols: int, channels: int, scale: int,
             method: str, out_dtype, output=None):
    """Nearest, bilinear or bicubic upsampling by the integer `scale`."""
    out_rows, out_cols = rows * scale, cols * scale
    if output is None:
        output = empty(rt, out_rows * out_cols * channels * np.dtype(out_dtype).itemsize)
    code = np.int32(RESAMPLE_METHODS[method])
    options = _channel_options(channels, out_dtype)
    if method == "nearest":
        rt.kernel("resample.cl", "resample_nearest", options)(
            rt.queue, *launch(rt, out_cols, out_rows), colour, output, np.int32(rows),
            np.int32(cols), np.int32(out_rows), np.int32(out_cols), np.int32(scale))
        return output
    # Separable: along rows into a float plane, then along columns.
    plane = empty(rt, rows * out_cols * channels * 4)
    rt.kernel("resample.cl", "resample_rows", options)(
        rt.queue, *launch(rt, out_cols, rows), colour, plane, np.int32(rows), np.int32(cols),
        np.int32(out_cols), np.int32(scale), code)
    rt.kernel("resample.cl", "resample_columns", options)(
        rt.queue, *launch(rt, out_cols, out_rows), plane, output, np.int32(rows),
        np.int32(out_rows), np.int32(out_cols), np.int32(scale), code)
    return output


def elect_springs(rt: Runtime, colour, springs: SpringBuffers, rows: int, cols: int,
                  channels: int, floor: float, peak: float, reach: int = 1) -> SpringBuffers:
    """Honest edge election (kernels/election.cl): springs with no elected edge
    spring within `reach` get their strength negated, so the rank makes them
    weak; returns `springs` with the new strength buffers and the election's
    flags (`elected_h`, `elected_v`, for `edge_anchors`)."""
    n_h, n_v = rows * (cols - 1), (rows - 1) * cols
    flags_h, flags_v = empty(rt, n_h), empty(rt, n_v)
    elect, gate = (rt.kernel("election.cl", name, _channel_options(channels))
                   for name in ("elect_springs", "gate_springs"))
    grid = launch(rt, cols, rows)  # after the kernels: their group limits count
    elect(rt.queue, *grid, colour, flags_h, flags_v, np.int32(rows), np.int32(cols),
          np.float32(floor), np.float32(peak))
    gated_h, gated_v = empty(rt, n_h * 4), empty(rt, n_v * 4)
    gate(rt.queue, *grid, flags_h, flags_v, springs.strength_h, springs.strength_v,
         gated_h, gated_v, np.int32(rows), np.int32(cols), np.int32(reach))
    springs.strength_h, springs.strength_v = gated_h, gated_v
    springs.elected_h, springs.elected_v = flags_h, flags_v
    return springs


def edge_anchors(rt: Runtime, colour, springs: SpringBuffers, rows: int, cols: int,
                 channels: int, spacing: float, gap: float, stiffness: float,
                 min_contrast: float):
    """Sub-pixel edge anchors (kernels/subpixel.cl) of the elected springs: a float8
    per node, (A.xx, A.xy, A.yy, b.x, b.y, 0, 0, 0), force = b - A p."""
    anchor = empty(rt, rows * cols * 32)
    rt.kernel("subpixel.cl", "edge_anchors", _channel_options(channels))(
        rt.queue, *launch(rt, cols, rows), colour, springs.elected_h, springs.elected_v,
        springs.tangent_h, springs.tangent_v, anchor, np.int32(rows), np.int32(cols),
        np.float32(spacing), np.float32(gap), np.float32(stiffness), np.float32(min_contrast))
    return anchor


def home_pull(rt: Runtime, colour, rows: int, cols: int, channels: int, strength: float,
              radius: int, full_contrast: float, coherence_low: float, coherence_high: float):
    """Per-node stiffness of the pull towards home (kernels/freedom.cl): float per node."""
    options = _channel_options(channels) + (f"-DRADIUS={int(radius)}",)
    tensor_kernel, window_kernel, pull_kernel = (rt.kernel("freedom.cl", name, options) for name
                                                 in ("pixel_tensor", "window_rows", "home_pull"))
    grid = launch(rt, cols, rows)  # after the kernels: their group limits count
    tensor = empty(rt, rows * cols * 3 * 4)
    tensor_kernel(rt.queue, *grid, colour, tensor, np.int32(rows), np.int32(cols))
    features = empty(rt, rows * cols * (2 * channels + 3) * 4)
    window_kernel(rt.queue, *grid, colour, tensor, features, np.int32(rows), np.int32(cols))
    del tensor
    pull = empty(rt, rows * cols * 4)
    pull_kernel(
        rt.queue, *grid, features, pull, np.int32(rows), np.int32(cols),
        np.float32(strength), np.float32(full_contrast), np.float32(coherence_low),
        np.float32(coherence_high))
    return pull


def fidelity_update(rt: Runtime, source, current, render, rows: int, cols: int,
                    channels: int, sub: int, gain: float, next_colour=None):
    """One back-projection step on node colours (kernels/fidelity.cl); returns `next_colour`."""
    if next_colour is None:
        next_colour = empty(rt, rows * cols * channels * 4)
    rt.kernel("fidelity.cl", "fidelity_update", _channel_options(channels))(
        rt.queue, *launch(rt, cols, rows), source, current, render, next_colour,
        np.int32(rows), np.int32(cols), np.int32(sub), np.float32(gain))
    return next_colour


def _scaled_lattice(rt: Runtime, position, rows: int, cols: int, spacing: int, sub: int):
    """(sub clamped to 1..U, the lattice's positions on a plane of sub px per input pixel)."""
    sub = int(min(max(sub, 1), spacing))
    if sub == spacing:  # the plane itself: the very positions the output is made from
        return sub, position
    xy = from_device(rt, position, (rows, cols, 2), np.float32)
    ratio = np.float32(sub) / np.float32(spacing)
    return sub, to_device(rt, ((xy + np.float32(0.5)) * ratio - np.float32(0.5))
                          .astype(np.float32))


def _render_lattice(rt: Runtime, scaled, colour, rows: int, cols: int, channels: int,
                    sub: int, search_rings: int, output):
    """The lattice `scaled` with node colours `colour`, interpolated onto (rows*sub, cols*sub)."""
    diagonal = choose_diagonals(rt, colour, rows, cols, channels)
    maps = triangle_maps(rt, scaled, diagonal, rows, cols, channels)
    return interpolate_window(rt, scaled, colour, diagonal, maps, rows, cols, channels, sub,
                              np.float32, search_rings, (0, 0, rows * sub, cols * sub),
                              output=output)


def fidelity_colours(rt: Runtime, colour, position, rows: int, cols: int, channels: int,
                     spacing: int, iterations: int, sub: int, gain: float,
                     search_rings: int):
    """Node colours such that the migrated output area-downsamples back to the input.

    Lattice-level feedback: the relaxed lattice is interpolated at the reduced
    scale `sub` (positions scaled by sub/spacing, so the same triangles), each
    node's block mean is compared with its input pixel and the node colour is
    corrected (`fidelity_update`), `iterations` times.  The result is written
    into `colour` (the buffer the output is then interpolated from), so tiles
    of the output still see one set of colours.
    """
    cl = _cl()
    sub, scaled = _scaled_lattice(rt, position, rows, cols, spacing, sub)
    nbytes = rows * cols * channels * 4
    source = empty(rt, nbytes)
    cl.enqueue_copy(rt.queue, source, colour)
    current, spare = empty(rt, nbytes), empty(rt, nbytes)
    cl.enqueue_copy(rt.queue, current, colour)
    render = empty(rt, rows * sub * cols * sub * channels * 4)
    for _ in range(int(iterations)):
        _render_lattice(rt, scaled, current, rows, cols, channels, sub, search_rings, render)
        fidelity_update(rt, source, current, render, rows, cols, channels, sub, gain, spare)
        current, spare = spare, current
    cl.enqueue_copy(rt.queue, colour, current)
    return colour


def side_weight(spacing: int) -> float:
    """w of the back-projection's 3-tap filter (w, 1 - 2w, w): a neighbour's share
    of a block mean of the bilinear upsample by U (1/8 at U = 8)."""
    u = int(spacing)
    t = (np.arange(u) + 0.5) / u - 0.5
    return float(np.mean(np.maximum(0.0, -t)))


def backprojection_residual(rt: Runtime, position, colour, source, rows: int, cols: int,
                            channels: int, spacing: int, sub: int, rounds: int,
                            search_rings: int, focus_floor: float | None = None,
                            shrink: float = 0.0):
    """(R, render, focus): the input-sized residual R (float per node and
    channel) of the output-level back-projection (kernels/backproject.cl), the
    render it was estimated on where that is the output plane itself, else
    None, and with `focus_floor` (per input pixel) the focus (weights, S), else None.
    A block-mean difference within `shrink` (the input's noise) is left alone.

    The output's block means E are estimated on the lattice (`position`, node
    colours `colour`) interpolated at scale S = min(sub, U), and `rounds`
    Jacobi steps solve K R = source - E, K the block means of the bilinear
    upsample (eigenvalues in [(1 - 4w)^2, 1], >= 1/4: the steps converge).
    Focused, each output pixel's share of R is weighted by m = (g + floor /
    S) / (bilinear G + floor / S) on the S-plane, g the render's |gradient|,
    G its block means, and the steps solve A R = source - E, A the block
    means of that weighted upsample (`focus_stencil`).  Where S = U the
    render is the plain output, float: `backproject_window` then makes the
    output from it instead of interpolating again."""
    sub, scaled = _scaled_lattice(rt, position, rows, cols, spacing, sub)
    render = _render_lattice(rt, scaled, colour, rows, cols, channels, sub, search_rings,
                             empty(rt, rows * sub * cols * sub * channels * 4))
    del scaled
    target = residual_target(rt, source, render, rows, cols, channels, sub, shrink)
    kept = render if sub == spacing else None
    if focus_floor is None:
        return residual_steps(rt, target, rows, cols, channels, spacing, rounds), kept, None
    weights, stencil = focus_stencil(rt, render, rows, cols, channels, sub, focus_floor)
    residual = residual_steps(rt, target, rows, cols, channels, spacing, rounds, stencil)
    return residual, kept, (weights, sub)


def focus_stencil(rt: Runtime, render, rows: int, cols: int, channels: int, sub: int,
                  floor: float):
    """(m, A's stencil): the focus weights on the (rows*sub, cols*sub) plane of
    `render` and 9 floats per input pixel (`floor` per input pixel);
    kernels/backproject.cl."""
    options = _channel_options(channels) + (f"-DSUB={int(sub)}",)
    weights, blocks = empty(rt, rows * sub * cols * sub * 4), empty(rt, rows * cols * 4)
    rt.kernel("backproject.cl", "focus_blocks", options)(
        rt.queue, *launch(rt, cols, rows), render, weights, blocks, np.int32(rows),
        np.int32(cols))
    stencil = empty(rt, rows * cols * 9 * 4)
    rt.kernel("backproject.cl", "focus_stencil", options)(
        rt.queue, *launch(rt, cols, rows), weights, blocks, stencil, np.int32(rows),
        np.int32(cols), np.float32(floor / sub))
    return weights, stencil


def backproject_window(rt: Runtime, render, rows: int, cols: int, channels: int,
                       spacing: int, out_dtype, window, backproject, output=None):
    """`interpolate_window(..., window, backproject=backproject)`'s pixels, bit for
    bit, from `render`, the lattice's plain float32 interpolation of the whole
    (rows*U, cols*U) plane (`backprojection_residual`): the back-projection
    applied and stored as `out_dtype` (kernels/interpolate.cl)."""
    row0, col0, win_rows, win_cols = (int(v) for v in window)
    if output is None:
        output = empty(rt, win_rows * win_cols * channels * np.dtype(out_dtype).itemsize)
    bp_options, extra = _backproject_args(rt, backproject, rows, cols, channels, spacing)
    rt.kernel("interpolate.cl", "backproject_window",
              _channel_options(channels, out_dtype) + bp_options)(
        rt.queue, *launch(rt, win_cols, win_rows), render, output, np.int32(cols * spacing),
        np.int32(row0), np.int32(col0), np.int32(win_rows), np.int32(win_cols), *extra)
    return output


def residual_target(rt: Runtime, source, render, rows: int, cols: int, channels: int,
                    sub: int, shrink: float = 0.0):
    """source - (mean of each node's sub x sub block of `render`), soft-thresholded by
    `shrink` in the colour channels (not alpha); kernels/backproject.cl."""
    from .upsample import has_alpha

    target = empty(rt, rows * cols * channels * 4)
    shrunk = channels - has_alpha(channels)
    rt.kernel("backproject.cl", "residual_target", _channel_options(channels))(
        rt.queue, *launch(rt, cols, rows), source, render, target, np.int32(rows),
        np.int32(cols), np.int32(sub), np.float32(shrink), np.int32(shrunk))
    return target


def residual_steps(rt: Runtime, target, rows: int, cols: int, channels: int, spacing: int,
                   rounds: int, stencil=None):
    """R after `rounds` Jacobi steps R <- R + target - K R from R = 0, or with
    `stencil` (`focus_stencil`) R <- R + target - A R (kernels/backproject.cl)."""
    nbytes = rows * cols * channels * 4
    current, spare = empty(rt, nbytes), empty(rt, nbytes)
    _cl().enqueue_fill_buffer(rt.queue, current, np.float32(0), 0, nbytes)
    if stencil is None:  # K: the separable 3-tap filter
        step = rt.kernel("backproject.cl", "residual_step", _channel_options(channels))
        inputs, sizes = (target,), (np.int32(rows), np.int32(cols),
                                    np.float32(side_weight(spacing)))
    else:  # A: its 3x3 stencil per input pixel
        step = rt.kernel("backproject.cl", "focus_step", _channel_options(channels))
        inputs, sizes = (target, stencil), (np.int32(rows), np.int32(cols))
    for _ in range(int(rounds)):
        step(rt.queue, *launch(rt, cols, rows), *inputs, current, spare, *sizes)
        current, spare = spare, current
    return current


def backprojection_columns(rt: Runtime, cols: int, channels: int, spacing: int,
                           sub: int = 1):
    """The residual plane's clamped column coordinate (x + 0.5) sub/U - 0.5 of
    every output column x of the (cols * U)-wide plane, the plane `sub`
    columns per input pixel (float each; kernels/backproject.cl)."""
    out_cols = int(cols) * int(spacing)
    table = empty(rt, out_cols * 4)
    rt.kernel("backproject.cl", "residual_columns", _channel_options(channels))(
        rt.queue, *launch(rt, out_cols), table, np.int32(out_cols), np.int32(cols),
        np.int32(spacing), np.int32(sub))
    return table


def backprojection_range(rt: Runtime, source, rows: int, cols: int, channels: int,
                         slack: float, bounds: np.ndarray):
    """(lo, hi): each input pixel's 3x3 range (edge replication) widened by
    `slack` times its width on both sides, within `bounds` (per channel the
    whole input's minimum and maximum, shape (2, channels)); kernels/backproject.cl."""
    nbytes = rows * cols * channels * 4
    lo, hi = empty(rt, nbytes), empty(rt, nbytes)
    bounds_buf = to_device(rt, np.asarray(bounds, np.float32).reshape(2, channels))
    rt.kernel("backproject.cl", "local_range", _channel_options(channels))(
        rt.queue, *launch(rt, cols, rows), source, bounds_buf, lo, hi, np.int32(rows),
        np.int32(cols), np.float32(slack))
    return lo, hi
