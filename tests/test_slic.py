"""OpenCL SLIC (kernels/slic.cl) against its float64 reference, and the regions' rules."""

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import stages
from pixmig_cl import warping as W
from pixmig_cl.checks import ParameterError

from .patterns import structured
from .reference import slic as ref

# Eq. 5.1's weights for colours on 0-1: 255 per unit of colour, m / S per px.
COLOUR_WEIGHT = 255.0


def _pictures(rng, rows, cols, channels):
    yield "random", rng.random((rows, cols, channels)).astype(np.float32)
    for name, grey in structured(rows, cols, channels).items():
        yield name, np.ascontiguousarray(grey, np.float32).reshape(rows, cols, channels)


def _device_assign(rt, colour, centres, grid, spatial_weight, summed):
    rows, cols, channels = colour.shape
    colours = centres.shape[1] - 2
    labels = stages.empty(rt, rows * cols * 4)
    stages.slic_assign(rt, stages.to_device(rt, colour),
                       stages.to_device(rt, np.ascontiguousarray(centres, np.float32)),
                       stages.to_device(rt, grid.cell_index()), labels, rows, cols, channels,
                       colours, grid.cells, COLOUR_WEIGHT, spatial_weight, summed)
    return stages.from_device(rt, labels, (rows, cols), np.int32)


def _assert_nearest_within(colour, centres, cells, got, want, spatial_weight, summed,
                           tolerance):
    """Labels agree, or differ only where the two centres' float64 distances tie
    within `tolerance` (float32 rounding may pick either of a near-tie)."""
    rows, cols = got.shape
    for row, col in zip(*np.nonzero(got != want)):
        assert got[row, col] in ref.candidates(row, col, rows, cols, cells)
        d_got = ref.distance(colour[row, col], centres[got[row, col]], row, col, COLOUR_WEIGHT,
                             spatial_weight, summed)
        d_want = ref.distance(colour[row, col], centres[want[row, col]], row, col,
                              COLOUR_WEIGHT, spatial_weight, summed)
        assert d_got - d_want <= tolerance * max(d_want, 1.0), (row, col, d_got, d_want)


@pytest.mark.parametrize("summed", [False, True], ids=["quadrature", "sum"])
@pytest.mark.parametrize("channels,colours", [(1, 1), (2, 1), (3, 3), (4, 3)])
def test_assign_matches_reference(rt, rng, channels, colours, summed):
    """Random and structured pictures, random centres near their cells; grey+alpha
    and RGBA leave alpha out.  Tolerance: a label may differ only at a tie of the
    float64 distances within 1e-5 relative."""
    rows, cols, segment = 23, 37, 7.0
    grid = W.SlicGrid.over(rows, cols, segment)
    for name, colour in _pictures(rng, rows, cols, channels):
        centres = grid.centres(colour, colours).astype(np.float64)
        centres[:, :2] += rng.uniform(-3, 3, (len(centres), 2))
        centres[:, 2:] = rng.random((len(centres), colours))
        for spatial_weight in (150.0 / segment, 5.0):
            got = _device_assign(rt, colour, centres, grid, spatial_weight, summed)
            want = ref.assign(colour, centres, grid.cells, COLOUR_WEIGHT, spatial_weight,
                              summed)
            assert np.mean(got == want) > 0.99, name
            _assert_nearest_within(colour, centres, grid.cells, got, want, spatial_weight,
                                   summed, 1e-5)


@pytest.mark.parametrize("summed", [False, True], ids=["quadrature", "sum"])
def test_an_exact_tie_goes_to_the_first_centre_in_order(rt, summed):
    """Two equal-colour centres exactly 2 px above and below pixel (6, 6): the
    earlier of the kernel's 3 x 3 order wins (kernels/slic.cl, strict '<'),
    whichever of the two sits above."""
    rows = cols = 12
    grid = W.SlicGrid.over(rows, cols, 4.0)
    assert grid.cells == (3, 3)
    colour = np.full((rows, cols, 1), 0.5, np.float32)
    order = ref.candidates(6, 6, rows, cols, grid.cells)
    first, later = order[1], order[7]                    # cells (0, 1) and (2, 1)
    for above, below in ((first, later), (later, first)):
        centres = np.tile([-1000.0, -1000.0, 0.5], (9, 1))
        centres[above, :2] = (4.0, 6.0)
        centres[below, :2] = (8.0, 6.0)
        got = _device_assign(rt, colour, centres, grid, 150.0 / 4.0, summed)
        assert got[6, 6] == first
        np.testing.assert_array_equal(got, ref.assign(colour, centres, grid.cells,
                                                      COLOUR_WEIGHT, 150.0 / 4.0, summed))


@pytest.mark.parametrize("channels,colours", [(1, 1), (3, 3), (4, 3)])
def test_update_moves_centres_to_the_reference_centroids(rt, rng, channels, colours):
    """Members from the reference assignment; centroids within 1e-4 px and 1e-5 in
    colour (float32 sums of at most a window); a centre with no members stays."""
    rows, cols, segment = 41, 29, 6.0
    grid = W.SlicGrid.over(rows, cols, segment)
    for name, colour in _pictures(rng, rows, cols, channels):
        centres = grid.centres(colour, colours).astype(np.float64)
        centres[:, :2] += rng.uniform(-2, 2, (len(centres), 2))
        labels = ref.assign(colour, centres, grid.cells, COLOUR_WEIGHT, 150.0 / segment)
        labels[labels == 5] = 6  # centre 5 has no members now: it must stay put
        want = ref.update(colour, labels, centres)
        count = len(grid.windows)
        for pixels in (rows * cols, 8 * count * 3):  # one row a strip, then several
            strips, strip = grid.strips(pixels)
            centres_buf = stages.to_device(rt, centres.astype(np.float32))
            stages.slic_update(rt, stages.to_device(rt, colour),
                               stages.to_device(rt, labels.astype(np.int32)),
                               stages.to_device(rt, grid.windows), centres_buf,
                               stages.empty(rt, count * strips * (3 + colours) * 4), cols,
                               channels, colours, count, strips, strip)
            got = stages.from_device(rt, centres_buf, centres.shape, np.float32)
            np.testing.assert_allclose(got[:, :2], want[:, :2], atol=1e-4, err_msg=name)
            np.testing.assert_allclose(got[:, 2:], want[:, 2:], atol=1e-5, err_msg=name)
            np.testing.assert_array_equal(got[5], centres[5].astype(np.float32))


def test_strips_cover_every_window_row():
    for rows, cols, segment in [(560, 896, 40), (100, 100, 4), (7, 300, 9), (5, 5, 40)]:
        grid = W.SlicGrid.over(rows, cols, segment)
        window_rows = int((grid.windows[:, 1] - grid.windows[:, 0]).max())
        for pixels in (rows * cols, 1, 10 ** 9):
            strips, strip = grid.strips(pixels)
            assert strips * strip >= window_rows and (strips - 1) * strip < window_rows


def test_windows_hold_every_candidate_member():
    """A pixel's candidates are the 3 x 3 cells around its own: each centre's
    window (the 3 x 3 cells around its cell) must hold every pixel that can join it."""
    rows, cols = 37, 50
    grid = W.SlicGrid.over(rows, cols, 8.0)
    for row in range(rows):
        for col in range(cols):
            for k in ref.candidates(row, col, rows, cols, grid.cells):
                r0, r1, c0, c1 = grid.windows[k]
                assert r0 <= row < r1 and c0 <= col < c1
    # the kernels' table of cells against the reference's row * cells // rows
    index = grid.cell_index()
    for row in range(rows):
        i = ref.cell_of(row, grid.cells[0], rows)
        assert index[row] == i and grid.row_edges[i] <= row < grid.row_edges[i + 1]
    for col in range(cols):
        j = ref.cell_of(col, grid.cells[1], cols)
        assert index[rows + col] == j and grid.col_edges[j] <= col < grid.col_edges[j + 1]


@pytest.mark.parametrize("summed", [False, True], ids=["quadrature", "sum"])
def test_slic_iterations_match_the_reference(rt, rng, summed):
    """Ten rounds on a picture of noisy colour blocks and a ramp: the labels before
    the connectivity step agree with the float64 reference on 99.5 % of pixels
    (near-ties may flip, and a flip can move a centre)."""
    rows, cols, segment, m = 36, 48, 9.0, 150.0
    yy, xx = np.mgrid[:rows, :cols]
    colour = np.dstack([(yy // 12 + xx // 16) % 3 * 0.3, xx / cols, 0.5 + 0 * yy])
    colour = np.clip(colour + 0.02 * rng.standard_normal(colour.shape), 0, 1).astype(np.float32)
    grid = W.SlicGrid.over(rows, cols, segment)
    raw = {}
    original = W.connected_regions
    try:
        W.connected_regions = lambda labels, min_size: raw.setdefault("labels", labels)
        W.segment_on_device(rt, stages.to_device(rt, colour), colour, segment, m, summed=summed)
    finally:
        W.connected_regions = original
    want = ref.slic(colour, grid.centres(colour, 3), grid.cells, COLOUR_WEIGHT, m / segment,
                    W.SLIC_ITERATIONS, summed)
    assert np.mean(raw["labels"] == want) >= 0.995


def test_flat_picture_gives_the_grid_cells(rt):
    """No colour: the nearest centre is the nearest cell middle, so the regions are
    the grid's cells exactly, and they stay so through the rounds."""
    labels = pixmig_cl.segment(np.full((64, 48, 3), 0.4), segment_size=16)
    cells = (np.arange(64)[:, None] // 16) * 3 + np.arange(48)[None, :] // 16
    np.testing.assert_array_equal(labels, cells)


@pytest.mark.parametrize("distance", ["quadrature", "sum"])
def test_regions_follow_a_colour_edge(rt, distance):
    """Two flat halves, the edge off the grid lines: no region crosses it."""
    image = np.zeros((60, 80, 3))
    image[:, 37:] = (0.9, 0.2, 0.1)
    labels = pixmig_cl.segment(image, segment_size=20, distance=distance)
    left, right = set(labels[:, :37].ravel()), set(labels[:, 37:].ravel())
    assert not left & right


def test_connected_regions_matches_reference(rng):
    """Split pieces become regions, small ones join their largest neighbour,
    numbering follows the raster order of first pixels."""
    for trial in range(30):
        rows, cols = rng.integers(3, 14, 2)
        labels = rng.integers(0, 4, (rows, cols))
        if trial % 3 == 0:
            labels = np.kron(rng.integers(0, 3, (4, 4)), np.ones((3, 3), int))
        min_size = float(rng.integers(1, 12))
        np.testing.assert_array_equal(W.connected_regions(labels, min_size),
                                      ref.connected_regions(labels, min_size))


def test_connected_regions_by_hand():
    labels = np.array([[0, 0, 1, 1, 0],
                       [0, 0, 1, 1, 0],
                       [2, 2, 2, 2, 2]])
    # The right-hand 0s are a second piece; with min_size 3 it joins its largest
    # neighbour, the row of 2s (5 px) rather than the 1s (4 px).
    np.testing.assert_array_equal(W.connected_regions(labels, 1),
                                  [[0, 0, 1, 1, 2], [0, 0, 1, 1, 2], [3, 3, 3, 3, 3]])
    np.testing.assert_array_equal(W.connected_regions(labels, 3),
                                  [[0, 0, 1, 1, 2], [0, 0, 1, 1, 2], [2, 2, 2, 2, 2]])


def test_segment_regions_are_connected_and_large_enough(rt, rng):
    from skimage.measure import label

    image = rng.random((90, 120, 3))
    labels = pixmig_cl.segment(image, segment_size=15)
    count = labels.max() + 1
    assert set(np.unique(labels)) == set(range(count))
    assert label(labels, background=-1, connectivity=1).max() == count
    assert np.bincount(labels.ravel()).min() >= W.MIN_REGION_SHARE * 15 ** 2
    first = [np.flatnonzero(labels.ravel() == k)[0] for k in range(count)]
    assert first == sorted(first)
    np.testing.assert_array_equal(labels, pixmig_cl.segment(image, segment_size=15))


def test_segment_backends_and_bad_backend(rt, rng):
    image = rng.random((40, 50, 3))
    old = pixmig_cl.segment(image, segment_size=10, backend="scikit-image")
    assert old.dtype == np.int32 and old.shape == (40, 50)
    with pytest.raises(ParameterError, match="backend must be one of opencl, scikit-image"):
        pixmig_cl.segment(image, backend="gpu")
    with pytest.raises(ParameterError, match="distance must be one of quadrature, sum"):
        pixmig_cl.segment(image, distance="euclid")
    with pytest.raises(ParameterError, match="in quadrature only"):
        pixmig_cl.segment(image, distance="sum", backend="scikit-image")


def test_sum_distance_follows_texture_more(rt):
    """Eq. 5.1's sum weighs small colour differences more than the quadrature
    does (sqrt(a^2 + b^2) hides a when a << b): in fur, its regions are less
    compact, with longer boundaries (0.136 of the pixels against 0.116)."""
    from skimage.data import chelsea
    from skimage.segmentation import find_boundaries

    edges = {d: find_boundaries(pixmig_cl.segment(chelsea(), segment_size=30, distance=d)).mean()
             for d in ("quadrature", "sum")}
    assert edges["sum"] > 1.1 * edges["quadrature"]


def test_segment_ignores_colour_under_alpha_0(rt, rng):
    """Hidden colour must not shape the regions (colour is premultiplied)."""
    image = rng.random((40, 40, 4))
    image[..., 3] = 1.0
    image[:, 20:, 3] = 0.0
    other = image.copy()
    other[:, 20:, :3] = rng.random((40, 20, 3))
    np.testing.assert_array_equal(pixmig_cl.segment(image, segment_size=10),
                                  pixmig_cl.segment(other, segment_size=10))


@pytest.mark.parametrize("shape, segment_size", [((19, 1000, 3), 40.0), ((1, 400, 3), 4.0),
                                                 ((4000, 19), 40.0)])
def test_a_thin_image_keeps_its_regions(rt, shape, segment_size):
    """Review finding: a picture thinner than S / 2 had every cell under S^2 / 2 px,
    and ties chained them all into one region (the warp then moved nothing).
    Small now means under half a cell's real area, as in scikit-image."""
    rows, cols = shape[:2]
    ramp = np.add.outer(np.linspace(0, 0.5, rows), np.linspace(0, 0.5, cols))
    image = np.dstack([ramp] * shape[2]) if len(shape) == 3 else ramp
    labels = pixmig_cl.segment(image, segment_size=segment_size)
    cells = W.SlicGrid.over(rows, cols, segment_size).cells
    assert labels.max() + 1 >= 0.8 * cells[0] * cells[1]


def test_the_standard_function_spelling_gives_the_same_labels(rt, monkeypatch):
    """GPUs build kernels/slic.cl without PIXMIG_POCL (standard sqrt, no unroll
    pragma); on PoCL that spelling must compile and label alike, both
    distances."""
    from skimage.data import chelsea

    image = np.ascontiguousarray(chelsea()[60:160, 100:240], np.float32) / 255.0
    want = {summed: W.segment_on_device(rt, stages.to_device(rt, image), image, 16.0, 150.0,
                                        summed=summed) for summed in (False, True)}
    monkeypatch.setattr(rt, "base_options",
                        tuple(o for o in rt.base_options if o != "-DPIXMIG_POCL"))
    for summed, labels in want.items():
        got = W.segment_on_device(rt, stages.to_device(rt, image), image, 16.0, 150.0,
                                  summed=summed)
        np.testing.assert_array_equal(got, labels)


def test_update_a_centre_with_one_member_moves_onto_it(rt):
    """A centre whose only member is pixel (r, c) moves exactly there and takes its
    colour (one member: the sums are the pixel itself, count 1); one with none stays."""
    rows, cols, segment, colours = 24, 18, 6.0, 3
    grid = W.SlicGrid.over(rows, cols, segment)
    y, x = np.mgrid[0:rows, 0:cols]
    colour = np.dstack([y / 32, x / 32, (y + x) / 64]).astype(np.float32)
    centres = grid.centres(colour, colours).astype(np.float64)
    labels = ref.assign(colour, centres, grid.cells, COLOUR_WEIGHT, 150.0 / segment)
    k = 4
    members = np.argwhere(labels == k)
    r, c = members[len(members) // 2]
    other = 3 if k != 3 else 5
    labels[labels == k] = other
    labels[r, c] = k                       # centre k keeps a single member
    want = ref.update(colour, labels, centres)
    np.testing.assert_allclose(want[k], [r, c, *colour[r, c]], rtol=0, atol=1e-12)
    count = len(grid.windows)
    strips, strip = grid.strips(rows * cols)
    centres_buf = stages.to_device(rt, centres.astype(np.float32))
    stages.slic_update(rt, stages.to_device(rt, colour),
                       stages.to_device(rt, labels.astype(np.int32)),
                       stages.to_device(rt, grid.windows), centres_buf,
                       stages.empty(rt, count * strips * (3 + colours) * 4), cols,
                       3, colours, count, strips, strip)
    got = stages.from_device(rt, centres_buf, centres.shape, np.float32)
    # One member: integer offsets and a colour divided by 1, exact in float32.
    np.testing.assert_array_equal(got[k], np.array([r, c, *colour[r, c]], np.float32))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-4)
