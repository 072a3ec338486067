"""Tiled upsampling against untiled: pixmig_cl.tiling.

Stated tolerance: migrate and the resamplers are bit-identical at every
scale, in every dtype; roundup and geodesic are bit-identical at power-of-two scales and, at
other scales, differ in at most 0.1 % of the samples, by at most 16/255.
"""

import math
import warnings

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import runtime, stages, tiling
from pixmig_cl.tiling import TiledUpsample, plan_bands



def _image(rng, shape, dtype=np.uint8):
    """Edges, smooth gradients and some noise: every kind of neighbourhood."""
    rows, cols = shape[:2]
    channels = shape[2] if len(shape) == 3 else 1
    r, c = np.mgrid[0:rows, 0:cols] / max(rows, cols)
    disk = ((r - 0.45) ** 2 + (c - 0.55) ** 2 < 0.09).astype(float)
    planes = [np.clip(0.6 * disk + 0.3 * np.sin(7 * r + 3 * k) * c + 0.2
                      + 0.05 * rng.random((rows, cols)), 0, 1) for k in range(channels)]
    picture = np.stack(planes, axis=2)
    if dtype == np.uint8:
        picture = np.rint(picture * 255).astype(np.uint8)
    elif dtype == np.uint16:
        picture = np.rint(picture * 65535).astype(np.uint16)
    else:
        picture = picture.astype(dtype)
    return picture if len(shape) == 3 else picture[..., 0]


CASES = [
    ("migrate", {}), ("migrate", {"preset": "thesis"}), ("nearest", {}), ("bilinear", {}),
    ("bicubic", {}), ("roundup", {}), ("roundup", {"cross": False, "passes": 1}),
    ("roundup", {"prefilter": True, "edge_penalty": 0.5, "passes": 3}),
    ("geodesic", {}), ("geodesic", {"cross": False, "mask": 12}),
]


@pytest.mark.parametrize("method,params", CASES)
@pytest.mark.parametrize("scale", [2, 3, 4])
def test_tiled_equals_untiled(rng, method, params, scale):
    image = _image(rng, (37, 42, 3))
    whole = pixmig_cl.upsample(image, scale, method=method, tile=10**6, **params)
    job = TiledUpsample(image, scale, method=method, tile=16, **params)
    assert job.tiles == 9
    tiled = job.run()
    assert tiled.shape == whole.shape and tiled.dtype == whole.dtype
    diff = np.abs(tiled.astype(int) - whole.astype(int))
    if method in ("roundup", "geodesic") and scale & (scale - 1):
        assert np.mean(diff > 0) <= 1e-3 and diff.max() <= 16
    else:
        np.testing.assert_array_equal(tiled, whole)


@pytest.mark.parametrize("method", ["nearest", "bilinear", "bicubic"])
@pytest.mark.parametrize("dtype", [np.float32, np.uint16])
def test_resampler_tiles_are_exact_at_every_scale(rng, method, dtype):
    """The sample positions were once tile-local floats: at scale 3, 57 % of float
    samples moved by up to 3.5e-6 when tiled (uint8 rounding hid it)."""
    image = _image(rng, (29, 34, 3), dtype)
    for scale in (3, 5, 6, 7):
        whole = pixmig_cl.upsample(image, scale, method=method, tile=10**6)
        tiled = pixmig_cl.upsample(image, scale, method=method, tile=8)
        np.testing.assert_array_equal(tiled, whole)


def test_tiles_stay_within_the_kernels_int_indices():
    """A 32x tile of 700000 input columns had 2.15e9 output samples: out-of-bounds
    writes and a crash.  User and automatic tiles are capped."""
    image = np.zeros((1, 700000, 3), np.uint8)
    image[..., 0] = 1          # colour: all three channels are worked on
    job = TiledUpsample(image, 32, method="nearest", tile=700000)
    assert job.tile_side == tiling.max_tile_side(32, 3)
    assert (job.tile_side * 32) ** 2 * 4 <= tiling.INDEX_LIMIT
    assert tiling.max_tile_side(1, 1) ** 2 * 2 <= tiling.INDEX_LIMIT


@pytest.mark.filterwarnings("ignore:roundup. a 1000000x1 image clips")  # one row, not run
@pytest.mark.parametrize("scale, channels, params", [
    (2, 3, dict(edge_penalty=0.5, prefilter=True)), (1, 4, dict(mask=256)), (8, 1, {})])
def test_a_roundup_tile_with_its_halo_and_padding_stays_within_int_indices(scale, channels,
                                                                         params):
    """roundup indexes ch * plane + at over channels + 2 padded planes of the tile *with*
    its halo: the cap counts them (RGB at 2x with the edge penalty reached 2.16e9)."""
    reach = tiling.halo("roundup", scale, params)
    side = tiling.max_tile_side(scale, channels, reach)
    out_side = (side + 2 * reach) * scale
    pitch = out_side + 64  # row padding: up to ROW_BITS (32) and a rounding to 16
    assert (channels + 2) * pitch * out_side <= tiling.INDEX_LIMIT
    image = np.zeros((1, 10**6, channels), np.uint8)
    image[..., 0] = 1          # colour and a transparent alpha: every channel is worked on
    job = TiledUpsample(image, scale, method="roundup", tile=10**6, **params)
    assert job.tile_side == side


def test_whole_image_buffers_stay_within_int_indices(rt):
    from pixmig_cl.upsample import _check_fits

    _check_fits(rt, 8000, 8000, 4, 1, np.uint8)
    with pytest.raises(ValueError, match="more than one device buffer can index"):
        _check_fits(rt, 26000, 26000, 3, 1, np.uint8)


def test_lattice_strips_leave_room_for_the_back_projection_render(rt, rng, monkeypatch):
    """The back-projection renders the lattice at S = min(backproject_scale, U)
    per node, and its focus keeps S^2 weights and 10 floats a node."""
    image = rng.integers(0, 256, (300, 200, 3), dtype=np.uint8)
    monkeypatch.setattr(tiling, "lattice_budget", lambda rt: 200 * 300 * 700)
    # The default: 4 * 4 * 3 floats a node, and 4 * 4 + 10 for the focus.
    assert len(TiledUpsample(image, 8).strips) == 1
    job = TiledUpsample(image, 8, backproject_scale=8)  # 8 * 8 * 3 + 8 * 8 + 10
    assert len(job.strips) > 1
    need = tiling.LATTICE_BYTES_PER_NODE + 4 * (64 * 3 + 64 + 10)
    assert job.strip_rows * 200 * need <= 200 * 300 * 700
    monkeypatch.setattr(tiling, "lattice_budget", lambda rt: 200 * 300 * 600)
    # 320 + 4 * 48 bytes fit 600 a node; with the focus's 4 * 26 more they do not.
    assert len(TiledUpsample(image, 8, backproject_focus=False).strips) == 1
    assert len(TiledUpsample(image, 8).strips) > 1


def test_a_picture_too_wide_for_one_strip_is_refused_before_any_work(rng, monkeypatch):
    # Strips are full-width and had a floor of 64 rows whether or not it fitted: a
    # panorama that wide ran into the device's allocation failure.  Now a strip is
    # as many rows as fit with its halo, and a picture too wide for one is refused.
    image = rng.integers(0, 256, (300, 2000, 3), dtype=np.uint8)
    per_node = tiling.LATTICE_BYTES_PER_NODE + 4 * (4 * 4 * 3 + 4 * 4 + 10)
    monkeypatch.setattr(tiling, "lattice_budget", lambda rt: 65 * 2000 * per_node - 1)
    with pytest.raises(ValueError, match=r"migrate of a 2000x300 image: even a lattice strip "
                                         r"of one row .* the picture is too wide"):
        TiledUpsample(image, 8)
    for rows, strip in ((65, 1), (100, 36)):
        monkeypatch.setattr(tiling, "lattice_budget", lambda rt, n=rows: n * 2000 * per_node)
        assert TiledUpsample(image, 8).strip_rows == strip


def test_migrate_lattice_refuses_a_lattice_the_device_cannot_hold(rng, monkeypatch):
    """It relaxes one lattice of the whole image, as the warp does, but ran on
    into the device's allocation failure where the warp refuses up front;
    upsample relaxes the same image in strips."""
    image = rng.integers(0, 256, (40, 30, 3), dtype=np.uint8)
    monkeypatch.setattr(tiling, "lattice_budget",
                        lambda rt: 40 * 30 * tiling.LATTICE_BYTES_PER_NODE - 1)
    with pytest.raises(ValueError, match="migrate_lattice of a 30x40 image needs about .* "
                                         "GiB on .*; downsample the image"):
        pixmig_cl.migrate_lattice(image, 2)
    monkeypatch.setattr(tiling, "lattice_budget",
                        lambda rt: 40 * 30 * tiling.LATTICE_BYTES_PER_NODE)
    assert pixmig_cl.migrate_lattice(image, 2, iterations=1).shape == (40, 30, 2)


def test_migrate_lattice_counts_the_fidelity_render(rt, rng, monkeypatch):
    """With fidelity > 0 the lattice is rendered at min(fidelity_scale, U) per node, as
    `_strip_rows` counts it: a budget the bare lattice fits but the render does not is
    refused, and so is a render larger than one buffer (its kernels index it in int)."""
    image = rng.integers(0, 256, (40, 30, 3), dtype=np.uint8)
    bare = 40 * 30 * tiling.LATTICE_BYTES_PER_NODE
    monkeypatch.setattr(tiling, "lattice_budget", lambda rt: bare)
    assert pixmig_cl.migrate_lattice(image, 2, iterations=1).shape == (40, 30, 2)
    with pytest.raises(ValueError, match="migrate_lattice of a 30x40 image needs about"):
        pixmig_cl.migrate_lattice(image, 2, iterations=1, fidelity=1)
    monkeypatch.setattr(tiling, "lattice_budget", lambda rt: bare + 40 * 30 * 4 * 4 * 3)
    assert pixmig_cl.migrate_lattice(image, 2, iterations=1, fidelity=1).shape == (40, 30, 2)
    monkeypatch.setattr(tiling, "lattice_budget", lambda rt: 1 << 60)
    monkeypatch.setattr(tiling, "INDEX_LIMIT", 40 * 30 * 4 * 3 - 1)
    with pytest.raises(ValueError, match="more than one buffer .* can hold; lower "
                                         "fidelity_scale"):
        pixmig_cl.migrate_lattice(image, 2, iterations=1, fidelity=1)


@pytest.mark.parametrize("shape,dtype", [((30, 33), np.uint16), ((30, 33, 4), np.uint8),
                                         ((30, 33, 2), np.float32)])
def test_tiled_keeps_channels_and_depth(rng, shape, dtype):
    image = _image(rng, shape, dtype)
    for method in ("migrate", "roundup"):
        whole = pixmig_cl.upsample(image, 4, method=method, tile=10**6)
        tiled = pixmig_cl.upsample(image, 4, method=method, tile=8)
        assert tiled.dtype == image.dtype and tiled.shape == whole.shape
        np.testing.assert_array_equal(tiled, whole)


def test_bands_stream_the_untiled_result(rng):
    image = _image(rng, (41, 23, 3))
    whole = pixmig_cl.upsample(image, 2)
    job = TiledUpsample(image, 2, tile=8, band_budget=23 * 2 * 2 * 3 * 5)  # 5-row bands
    rows = []
    for row0, band in job.bands():
        assert row0 == sum(len(b) for b in rows)
        rows.append(band)
    assert len(rows) == 9  # ceil(41 / 5)
    np.testing.assert_array_equal(np.concatenate(rows), whole)


def test_tile_progress_counts_every_tile(rng):
    image = _image(rng, (20, 20, 3))
    seen = []
    TiledUpsample(image, 2, method="bicubic", tile=8).run(
        tile_progress=lambda done, total: seen.append((done, total)))
    assert seen == [(i, 9) for i in range(0, 10)]  # 0 first: the clock starts


@pytest.mark.parametrize("method, kwargs, parts", [
    ("roundup", dict(tile=8), 9), ("geodesic", dict(tile=8), 9),
    ("migrate", dict(lattice_rows=8, tile=8), 3), ("migrate", {}, 1), ("roundup", {}, 1)])
def test_progress_only_rises_over_tiles_and_strips(rng, method, kwargs, parts):
    # A tiled roundup restarted its count on every tile: done fell back to 1
    # and reached total nine times; strips of a lattice did the same.
    image = _image(rng, (24, 24, 3))
    job = TiledUpsample(image, 2, method=method, **kwargs)
    assert job.progress_parts == parts
    seen = []
    job.run(progress=lambda done, total: seen.append((done, total)))
    done = [d for d, _ in seen]
    assert len(seen) > parts and all(b > a for a, b in zip(done, done[1:]))
    assert len({t for _, t in seen}) == 1 and seen[-1][0] == seen[-1][1]
    assert sum(d == t for d, t in seen) == 1
    if parts > 1:
        assert seen[-1][1] == 1000 * parts
        # Every part is reported as it ends: k thousandths, k = 1..parts.
        assert {1000 * k for k in range(1, parts + 1)} <= set(done)


@pytest.mark.parametrize("call", [
    lambda image, progress: pixmig_cl.upsample(image, 2, method="bicubic", progress=progress),
    lambda image, progress: pixmig_cl.upsample(image, 2, method="nearest", progress=progress),
    lambda image, progress: pixmig_cl.upsample(image, 2, iterations=0, progress=progress),
    lambda image, progress: pixmig_cl.upsample(image[:1], 2, progress=progress),
    lambda image, progress: pixmig_cl.migrate_lattice(image, 2, iterations=0,
                                                      progress=progress),
    lambda image, progress: pixmig_cl.migrate_lattice(image[:, :1], 2, progress=progress),
    lambda image, progress: pixmig_cl.warp(image, seed=1, style="none", progress=progress,
                                           labels=np.zeros(image.shape[:2], np.int32)),
    lambda image, progress: pixmig_cl.upsample(image, 2, progress=progress),
], ids=["bicubic", "nearest", "no-iterations", "one-row", "lattice-no-iterations",
        "lattice-one-column", "warp-one-region", "migrate"])
def test_progress_reaches_its_total_once_where_nothing_is_counted(rng, call):
    # A caller's bar waited forever where nothing relaxed (bicubic, 0 steps, 1 x N,
    # one region): done now reaches total once, and only rises.
    seen = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # one region, one pixel high
        call(_image(rng, (12, 12, 3)), lambda done, total: seen.append((done, total)))
    assert seen and seen[-1][0] == seen[-1][1]
    assert sum(d >= t for d, t in seen) == 1
    assert all(b[0] > a[0] for a, b in zip(seen, seen[1:]))


def test_the_tiles_clock_starts_before_the_first_strip_relaxes(rng):
    # The CLI shows only the tiles' bar for a picture in strips: started after
    # the first strip had relaxed, it left that wait out (and showed nothing).
    events = []
    job = TiledUpsample(_image(rng, (24, 24, 3)), 2, lattice_rows=8, tile=8)
    job.run(progress=lambda done, total: events.append("relax"),
            tile_progress=lambda done, total: events.append(("tiles", done)))
    assert events[0] == ("tiles", 0) and events.count(("tiles", 0)) == 1
    assert events.index("relax") == 1


def test_plan_covers_the_image_once():
    bands = plan_bands(37, 42, 16, 10)
    covered = np.zeros((37, 42), int)
    for band in bands:
        assert len({(t.row0, t.row1) for t in band}) == 1
        for t in band:
            covered[t.row0:t.row1, t.col0:t.col1] += 1
    np.testing.assert_array_equal(covered, 1)


def test_automatic_tile_follows_the_device_memory(rt, monkeypatch):
    big = tiling.tile_side(rt, "migrate", 8, 3, 1)
    monkeypatch.setattr(type(rt), "max_alloc", lambda self: 2**20)
    small = tiling.tile_side(rt, "migrate", 8, 3, 1)
    assert small < big
    # One float32 plane of the tile fits the largest buffer.
    assert (small * 8) ** 2 * 16 <= 2**20 or small == tiling.MIN_TILE


@pytest.mark.parametrize("method, params, scale", [
    ("geodesic", {"mask": 256}, 4), ("roundup", {"region": 31, "passes": 4}, 2),
    ("bicubic", {}, 8)])
def test_automatic_tile_budgets_for_its_halo(rt, monkeypatch, method, params, scale):
    """The budget covers a tile's crop with its halo: a halo once took
    (side + 2 halo)^2 / side^2 times the budget."""
    monkeypatch.setattr(tiling, "TILE_BUDGET_CPU", 64 << 20)
    monkeypatch.setattr(tiling, "TILE_BUDGET_GPU", 64 << 20)
    side = tiling.tile_side(rt, method, scale, 3, 1, params)
    reach = tiling.halo(method, scale, params)
    per_pixel = tiling._bytes_per_output_pixel(method, 3, 1, params, scale)
    crop_bytes = ((side + 2 * reach) * scale) ** 2 * per_pixel
    assert side > tiling.MIN_TILE and crop_bytes <= 64 << 20
    assert crop_bytes > 0.8 * (64 << 20)  # and still uses most of it


def test_halo_grows_with_the_filter_reach():
    assert tiling.halo("nearest", 4, {}) == 0
    assert tiling.halo("roundup", 4, {"mask": 25}) < tiling.halo("roundup", 4, {"mask": 100})
    assert tiling.halo("roundup", 2, {"passes": 3}) > tiling.halo("roundup", 2, {"passes": 2})
    assert tiling.halo("geodesic", 4, {"mask": 100}) > tiling.halo("geodesic", 4, {"mask": 25})


@pytest.mark.parametrize("tile", [0, -3, 2.5, True, "8"])
def test_bad_tile(rng, tile):
    with pytest.raises(ValueError, match="tile"):
        pixmig_cl.upsample(_image(rng, (8, 8)), 2, tile=tile)


def test_lattice_strips_match_the_whole_lattice(rng):
    """Strips of the lattice with their halo: nearly all pixels equal.

    Float32 positions round differently at different absolute coordinates (a
    strip's nodes sit U * its first row closer to the origin), and at rare
    nodes where the step limit and the angular gate meet, the relaxation
    amplifies that: measured 6/255 on 0.045 % of pixels, nodes 0.25 px (2/255
    and 0.002 px without the home pull)."""
    from skimage import data, transform

    photo = transform.resize(data.astronaut(), (150, 90), anti_aliasing=True)
    image = np.rint(photo * 255).astype(np.uint8)
    whole = TiledUpsample(image, 4)
    striped = TiledUpsample(image, 4, lattice_rows=40, tile=32)
    assert len(striped.strips) == 4 and len(whole.strips) == 1
    want, got = whole.run(), striped.run()
    diff = np.abs(got.astype(int) - want.astype(int))
    assert diff.max() <= 16 and np.mean(diff > 0) < 0.002
    moved = np.abs(striped.positions() - whole.positions()).max(axis=2)
    assert moved.max() < 0.5 and np.mean(moved > 0.01) < 0.002


def test_lattice_strips_when_the_device_is_small(rt, rng, monkeypatch):
    image = rng.integers(0, 256, (300, 200, 3), dtype=np.uint8)
    # The render at 2x: 2 * 2 * 3 floats a node and 2 * 2 + 10 for the focus, one
    # buffer: 160 rows of 200 fit, so strips of 96 rows and their 64 of halo.
    monkeypatch.setattr(type(rt), "max_alloc", lambda self: 200 * 160 * 4 * 26)
    job = TiledUpsample(image, 2)
    assert job.strip_rows == 96
    assert len(job.strips) > 1
    assert all(r1 - r0 <= job.strip_rows for r0, r1, _ in job.strips)
    assert job.run().shape == (600, 400, 3)


def test_lattice_strips_keep_the_render_under_the_largest_buffer(rt, rng, monkeypatch):
    image = rng.integers(0, 256, (300, 200, 3), dtype=np.uint8)
    render_bytes = 300 * 200 * 8 * 8 * 3 * 4  # backproject_scale 8 at 8x
    monkeypatch.setattr(type(rt), "max_alloc", lambda self: render_bytes // 2)
    job = TiledUpsample(image, 8, backproject_scale=8)
    assert len(job.strips) > 1
    assert (job.strip_rows + 2 * tiling.LATTICE_HALO) * 200 * 8 * 8 * 3 * 4 <= render_bytes // 2


@pytest.mark.filterwarnings("ignore:roundup. a 4x4 image")  # small on purpose
def test_a_halo_too_wide_to_tile_is_an_error_not_a_clamp():
    """roundup region 31 with 1000 passes at 32x reaches 487 px: a 1-px tile would still
    index about 3.9e9 samples, so it is refused instead of clamped to 1."""
    from pixmig_cl.checks import ParameterError

    with pytest.raises(ParameterError, match="too far for tiles at scale 32"):
        TiledUpsample(np.zeros((4, 4, 3), np.uint8), 32, method="roundup", region=31,
                      passes=1000)


@pytest.fixture
def device_bytes(monkeypatch):
    """{"now", "peak"}: bytes of the OpenCL buffers alive, and their peak."""
    import weakref

    import pyopencl as cl

    live = {"now": 0, "peak": 0}

    class Counted(cl.Buffer):  # a subclass takes weak references; pyopencl's Buffer does not
        def __init__(self, context, flags, size=0, hostbuf=None):
            if hostbuf is None:
                super().__init__(context, flags, size)
            else:
                super().__init__(context, flags, size, hostbuf)
            nbytes = int(size or np.asarray(hostbuf).nbytes)
            live["now"] += nbytes
            live["peak"] = max(live["peak"], live["now"])
            weakref.finalize(self, _released, live, nbytes)

    monkeypatch.setattr(cl, "Buffer", Counted)
    return live


def _tile_cases(rng):
    """(colour, out_dtype, alpha bounds buffer, itemsize) over channels and depths."""
    from pixmig_cl.upsample import _as_float_image, _device_dtype, has_alpha, premultiply

    rt = runtime.get_runtime("cpu")
    for channels in (1, 3, 4):
        for dtype in (np.uint8, np.float32):
            image = rng.random((60, 64, channels)).astype(np.float32)
            if dtype == np.uint8:
                image = (image * 255).astype(np.uint8)
            colour, given, _ = _as_float_image(image)
            out_dtype = _device_dtype(given)
            bounds = stages.to_device(rt, premultiply(colour)) if has_alpha(channels) else None
            yield colour, out_dtype, bounds, np.dtype(out_dtype).itemsize + 4 * (bounds is not None)


@pytest.mark.parametrize("method, params", [
    ("nearest", {}), ("bicubic", {}), ("roundup", {}),
    ("roundup", {"cross": False, "edge_penalty": 0.5}), ("roundup", {"prefilter": True, "passes": 3}),
    ("geodesic", {}), ("geodesic", {"cross": False, "mask": 64})])
def test_a_tiles_device_buffers_fit_the_budgets_bytes_per_pixel(device_bytes, rng, method,
                                                                 params):
    """The peak of the device buffers alive while a tile renders stays within what
    `tile_side` budgets for it (`_bytes_per_output_pixel` times the output pixels of the
    tile and its halo); the model once left out the resampler's row pass, the crop and
    roundup's Sobel and edge planes, and went over by up to 9x at scale 1."""
    rt = runtime.get_runtime("cpu")
    worst = 0.0
    for colour, out_dtype, bounds, itemsize in _tile_cases(rng):
        channels = colour.shape[2]
        for scale in (1, 2, 4):
            renderer = tiling._CropRenderer(rt, colour, scale, out_dtype, method, params, bounds)
            h = renderer.halo
            rows = min(45 + h, 60) - max(15 - h, 0)
            cols = min(49 + h, 64) - max(15 - h, 0)
            dest = np.empty((30 * scale, 34 * scale, channels), out_dtype)
            before = device_bytes["now"]
            device_bytes["peak"] = before
            renderer.render(tiling.Tile(15, 45, 15, 49), dest)
            budgeted = tiling._bytes_per_output_pixel(method, channels, itemsize, params, scale)
            used = (device_bytes["peak"] - before) / (rows * cols * scale * scale)
            assert used <= budgeted, (channels, out_dtype, scale, used, budgeted)
            worst = max(worst, used / budgeted)
    assert worst > 0.75  # an upper bound, not a loose one


def test_a_migrate_tiles_device_buffers_fit_the_budget(device_bytes, rng):
    """A migrate tile: the owner map and the output (the lattice, made before, has a
    budget of its own).  Left out of the model once, tiles took up to 5x the budget.
    Where the back-projection's estimate was rendered at U (2x here) the tile is
    made from that render, with no owner map: the output alone."""
    from pixmig_cl.upsample import _params

    rt = runtime.get_runtime("cpu")
    for colour, out_dtype, bounds, itemsize in _tile_cases(rng):
        channels = colour.shape[2]
        for scale in (2, 8):
            renderer = tiling._MigrateRenderer(rt, colour, scale, out_dtype, _params(None, {}),
                                               None, alpha_bounds=bounds)
            assert (renderer.render_buf is not None) == (scale == 2)
            dest = np.empty((30 * scale, 34 * scale, channels), out_dtype)
            before = device_bytes["now"]
            device_bytes["peak"] = before
            renderer.render(tiling.Tile(15, 45, 15, 49), dest)
            budgeted = tiling._bytes_per_output_pixel("migrate", channels, itemsize, {}, scale)
            used = (device_bytes["peak"] - before) / (30 * 34 * scale * scale)
            tight = budgeted - (4 if scale == 2 else 0)  # no owner map
            assert 0.75 * tight < used <= tight, (channels, out_dtype, scale, used)


def _released(live, nbytes):
    live["now"] -= nbytes


@pytest.mark.parametrize("passes", [2, 20, 40, 60, 100, 130])
def test_a_halo_past_the_budget_does_not_shrink_tiles_to_nothing(rt, monkeypatch, passes):
    """Where no tile's crop fits the budget, tiles stay at least twice their halo
    (crops at most 4x the output) or the budgeted side: roundup with 130 passes
    at scale 1 once got 16 px tiles, each filtering the whole image."""
    monkeypatch.setattr(tiling, "TILE_BUDGET_CPU", 256 << 20)
    monkeypatch.setattr(tiling, "TILE_BUDGET_GPU", 256 << 20)
    params = {"region": 31, "passes": passes}
    side = tiling.tile_side(rt, "roundup", 1, 3, 1, params)
    reach = tiling.halo("roundup", 1, params)
    per_pixel = tiling._bytes_per_output_pixel("roundup", 3, 1, params, 1)
    budgeted = math.isqrt(int((256 << 20) // per_pixel))
    if 4 * reach <= budgeted:  # a tile fits: the budget holds
        assert (side + 2 * reach) ** 2 * per_pixel <= 256 << 20
    else:
        assert side >= min(budgeted, 2 * reach) - 8 and side > tiling.MIN_TILE


@pytest.mark.parametrize("method, params", [("roundup", {}),
                                            ("roundup", dict(passes=3, prefilter=True)),
                                            ("geodesic", {}), ("geodesic", dict(cross=False))])
def test_filters_report_their_kernels_bit_for_bit(method, params):
    """Review finding: a one-tile roundup (5 s) showed no progress.  The filter's
    kernel now runs in PROGRESS_BANDS bands per pass when progress is asked for,
    reported as each is done; the result is the one launch's, bit for bit."""
    from pixmig_cl import stages

    image = np.random.default_rng(5).integers(0, 256, (40, 52, 3), dtype=np.uint8)
    seen = []
    job = TiledUpsample(image, 4, method=method, **params)
    result = job.run(progress=lambda done, total: seen.append((done, total)))
    np.testing.assert_array_equal(result, pixmig_cl.upsample(image, 4, method=method, **params))
    passes = params.get("passes", 2) if method == "roundup" else 1
    total = seen[-1][1]  # bands are whole work-group rows: up to PROGRESS_BANDS a pass
    assert seen == [(k, total) for k in range(1, total + 1)]
    assert total % passes == 0 and 2 * passes <= total <= passes * stages.PROGRESS_BANDS
