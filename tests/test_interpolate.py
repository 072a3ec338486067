"""kernels/interpolate.cl (choose_diagonals, interpolate_lattice) against the float64 reference."""

import numpy as np
import pytest

from pixmig_cl import stages
from pixmig_cl.runtime import _cl
from pixmig_cl.upsample import MigrateParams

from .patterns import SHAPES, random_image, structured, upload
from .reference import interpolate as ref
from .reference import resample as ref_resample

SEARCH_RINGS = MigrateParams().search_rings()


def run_diagonals(rt, colour):
    rows, cols, channels = colour.shape
    buf = stages.choose_diagonals(rt, upload(rt, colour), rows, cols, channels)
    return stages.from_device(rt, buf, (rows - 1, cols - 1), np.uint8)


def run_interpolate(rt, position, colour, diagonal, scale, out_dtype=np.float32,
                    search_rings=SEARCH_RINGS, output=None):
    rows, cols, channels = colour.shape
    out = stages.interpolate_lattice(
        rt, upload(rt, position.astype(np.float32)), upload(rt, colour),
        upload(rt, np.ascontiguousarray(diagonal, np.uint8)), rows, cols, channels, scale,
        out_dtype, search_rings, output=output)
    return stages.from_device(rt, out, (rows * scale, cols * scale, channels), out_dtype)


# ---------------------------------------------------------------- diagonals

@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("shape", SHAPES + [(24, 24)])
def test_diagonals_random(rt, rng, shape, channels):
    colour = random_image(rng, *shape, channels)
    got = run_diagonals(rt, colour)
    want, keep = ref.choose_diagonals(colour, return_reliable=True)
    # Exact, except quads with a decision within float32 rounding of going the
    # other way; random colours make a third of the quads saddles.
    assert keep.mean() > 0.9
    np.testing.assert_array_equal(got[keep], want[keep])


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("shape", SHAPES)
def test_diagonals_structured(rt, shape, channels):
    for name, colour in structured(*shape, channels).items():
        # Exact: structured values are exact in float32, ties go to the main diagonal.
        np.testing.assert_array_equal(run_diagonals(rt, colour), ref.choose_diagonals(colour),
                                      err_msg=name)


def test_diagonal_follows_the_edge(rt):
    # A diagonal step edge: the quad it crosses is split along the edge.
    colour = np.array([[0, 0], [1, 0]], np.float32)[:, :, None]      # n10 differs
    assert run_diagonals(rt, colour)[0, 0] == 0                       # main n00-n11 joins the 0s
    colour = np.array([[1, 0], [0, 0]], np.float32)[:, :, None]      # n00 differs
    assert run_diagonals(rt, colour)[0, 0] == 1                       # anti n01-n10 joins the 0s


@pytest.mark.parametrize("ink, paper", [(0.0, 1.0), (1.0, 0.0), (0.2, 0.7)])
@pytest.mark.parametrize("channels", [1, 3])
def test_a_one_pixel_line_is_kept_whole_in_both_directions(rt, ink, paper, channels):
    # Every quad on a 1-px 45-degree line is a saddle (ink on one diagonal,
    # paper on the other): the tie went to the main diagonal, so a "/" line was
    # cut into dots and only a "\\" line kept.  The rarer colour is the line.
    n = 9
    slash = np.full((n, n, channels), paper, np.float32)
    for r in range(n):
        slash[r, n - 1 - r] = ink
    backslash = slash[:, ::-1].copy()
    for colour, along in ((slash, 1), (backslash, 0)):
        got = run_diagonals(rt, colour)
        np.testing.assert_array_equal(got, ref.choose_diagonals(colour))
        # The quads the line crosses diagonally: their corner pair on the line is joined.
        on_line = [(r, n - 2 - r) if along else (r, r) for r in range(n - 1)]
        assert [int(got[q]) for q in on_line] == [along] * (n - 1)


def test_a_checkerboard_keeps_the_first_rule(rt):
    # Both colours equally common in the 4 x 4 window of every inner quad: no
    # side is rarer.  (At the border the window is clipped, and one is.)
    colour = (np.indices((8, 8)).sum(axis=0) % 2).astype(np.float32)[:, :, None]
    got = run_diagonals(rt, colour)
    np.testing.assert_array_equal(got, ref.choose_diagonals(colour))
    np.testing.assert_array_equal(got[1:-1, 1:-1], np.zeros((5, 5), np.uint8))


@pytest.mark.parametrize("scale", [1, 3, 4])
def test_claim_gives_every_pixel_of_a_rest_lattice_one_owner(rt, rng, scale):
    # At odd U the rest lattice's nodes, edges and diagonals pass through pixel
    # centres: the watertight rule (an edge's pixels belong to one side) must
    # give each exactly one triangle, the one that holds it, never none (which
    # left them to the search) and never two (contested).
    rows, cols = 6, 7
    position = stages.rest_positions(rows, cols, scale).astype(np.float32)
    diagonal = rng.integers(0, 2, (rows - 1, cols - 1)).astype(np.uint8)
    out_rows, out_cols = rows * scale, cols * scale
    got = _owners(rt, position, diagonal, scale,
                  upload(rt, np.ones((rows - 1, cols - 1), np.uint8)))  # verify every quad
    # Strictly inside the frame: a centre on its outer edge has no triangle
    # beyond it, and the rule may give it to that side (the search's pixels).
    ys, xs = np.mgrid[0:out_rows, 0:out_cols]
    lo = 0.5 * scale - 0.5
    inside = ((ys > lo) & (ys < (rows - 0.5) * scale - 0.5)
              & (xs > lo) & (xs < (cols - 0.5) * scale - 0.5))
    assert inside.sum() >= (rows - 1) * (cols - 1) * (scale - 1) ** 2
    assert (got[inside] >= 0).all(), np.argwhere(inside & (got < 0))[:5]
    for y, x in np.argwhere(inside):
        quad, t = divmod(int(got[y, x]), 2)
        i, j = divmod(quad, cols - 1)
        corners = np.array([position[r, c] for r, c in ref.triangle_corners(diagonal, i, j, t)],
                           np.float64)
        (ax, ay), (bx, by), (cx, cy) = corners
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        w1 = ((x - ax) * (cy - ay) - (y - ay) * (cx - ax)) / area
        w2 = ((bx - ax) * (y - ay) - (by - ay) * (x - ax)) / area
        assert min(w1, w2, 1 - w1 - w2) >= -1e-9, (y, x, quad, t)


def _owners(rt, position, diagonal, scale, flags):
    import pyopencl as cl

    rows, cols = position.shape[:2]
    out_rows, out_cols = rows * scale, cols * scale
    owner = stages.empty(rt, out_rows * out_cols * 4)
    cl.enqueue_fill_buffer(rt.queue, owner, np.int32(-1), 0, out_rows * out_cols * 4)
    claim = rt.kernel("interpolate.cl", "claim_pixels", ("-DCHANNELS=1",))
    for verify in (0, 1):
        claim(rt.queue, (cols - 1, rows - 1), None, upload(rt, position), upload(rt, diagonal),
              owner, np.int32(rows), np.int32(cols), np.int32(0), np.int32(0),
              np.int32(out_rows), np.int32(out_cols), np.int32(0), np.int32(0),
              np.int32(verify), flags)
    return stages.from_device(rt, owner, (out_rows, out_cols), np.int32)


@pytest.mark.parametrize("amount", [0.0, 0.3, 1.5, 3.0])
@pytest.mark.parametrize("shape, scale", [((9, 11), 4), ((16, 20), 2), ((6, 7), 1)])
def test_fold_flags_reference(rt, rng, amount, shape, scale):
    """fold_flags against the float64 reference, exactly (random positions put
    no area within float32 rounding of 0.01 px^2 nor a displacement within it
    of a whole cell)."""
    rows, cols = shape
    position = deformed(rng, rows, cols, scale, amount)
    diagonal = rng.integers(0, 2, (rows - 1, cols - 1)).astype(np.uint8)
    got = stages.from_device(rt, stages.fold_flags(rt, upload(rt, position), upload(rt, diagonal),
                                                   rows, cols, 1, scale),
                             (rows - 1, cols - 1), np.uint8)
    want = ref.fold_flags(position, diagonal, scale)
    np.testing.assert_array_equal(got, want)
    if amount == 0.0:
        assert not got.any()  # a lattice at rest has no fold: the verify pass is skipped


@pytest.mark.parametrize("amount", [0.6, 1.5, 3.0])
@pytest.mark.parametrize("scale", [1, 3, 4])
def test_verifying_only_near_folds_finds_every_contested_pixel(rt, rng, amount, scale):
    """The claim's verify pass skips quads far from any flipped triangle (where
    no two triangles can claim one pixel): its owner map equals that of the
    verify pass over every quad, contested pixels included, on folded lattices."""
    rows, cols = 14, 13
    contested = 0
    for _ in range(4):
        position = deformed(rng, rows, cols, scale, amount)
        diagonal = rng.integers(0, 2, (rows - 1, cols - 1)).astype(np.uint8)
        flags = stages.fold_flags(rt, upload(rt, position), upload(rt, diagonal), rows, cols, 1,
                                  scale)
        every = upload(rt, np.ones((rows - 1, cols - 1), np.uint8))
        near = _owners(rt, position, diagonal, scale, flags)
        np.testing.assert_array_equal(near, _owners(rt, position, diagonal, scale, every))
        contested += int((near == -2).sum())
    assert contested > 0 or scale == 1  # overlaps were there to find (U = 1 has few centres)


def test_a_lattice_off_its_frame_is_verified_everywhere(rt):
    """The embedding argument of fold_flags holds for a lattice whose border
    nodes stay on the frame (relax_step keeps them there).  A strip wound 1.25
    turns round a point keeps every triangle's orientation, yet its ends
    overlap: with no fold to flag, pass 0's racing writes decided those pixels
    (35 here, which the full verify marks contested).  Off the frame, every
    quad is verified."""
    rows, cols, scale = 2, 16, 8
    position = np.zeros((rows, cols, 2), np.float32)
    for j in range(cols):
        angle = 2 * np.pi * 1.25 * j / (cols - 1)
        for i, radius in enumerate((7.5, 3.0)):
            position[i, j] = (64 + radius * np.cos(angle), 8 + radius * np.sin(angle))
    diagonal = np.zeros((rows - 1, cols - 1), np.uint8)
    flags = stages.fold_flags(rt, upload(rt, position), upload(rt, diagonal), rows, cols, 1,
                              scale)
    every = _owners(rt, position, diagonal, scale,
                    upload(rt, np.ones((rows - 1, cols - 1), np.uint8)))
    assert (every == -2).sum() > 20  # the overlap is there
    np.testing.assert_array_equal(_owners(rt, position, diagonal, scale, flags), every)
    np.testing.assert_array_equal(
        stages.from_device(rt, flags, (rows - 1, cols - 1), np.uint8),
        ref.fold_flags(position, diagonal, scale))


# ---------------------------------------------------------------- interpolation
# ---------------------------------------------------------------- interpolation

def deformed(rng, rows, cols, scale, amount):
    """Rest positions plus uniform random displacements of +-amount*U, inside the frame."""
    home = stages.rest_positions(rows, cols, scale).astype(np.float64)
    pos = home + rng.uniform(-amount * scale, amount * scale, size=home.shape)
    lo, hi = home[0, 0], home[-1, -1]
    pos = np.clip(pos, lo, hi)
    pos[:, 0, 0], pos[:, -1, 0] = home[:, 0, 0], home[:, -1, 0]      # frame columns
    pos[0, :, 1], pos[-1, :, 1] = home[0, :, 1], home[-1, :, 1]      # frame rows
    return pos.astype(np.float32)


def _target(values, out_dtype):
    """The unrounded value a kernel output of `out_dtype` approximates, and its tolerance."""
    if np.dtype(out_dtype) == np.float32:
        # float32 barycentric weights of coordinates <= 100 px (measured
        # <= 6e-6; OpenCL allows 2.5-ulp division on GPUs): 1e-4.
        return values, 1e-4
    top = np.iinfo(out_dtype).max
    # Rounding to nearest: within 0.5 code of v * max (saturated), plus the
    # float32 error of v (2e-5, measured <= 6e-6) times max.
    return np.clip(values * top, 0, top), 0.5 + 2e-5 * top


def compare(got, want, details, out_dtype, what):
    """Kernel output against the reference, allowing float32-noise decisions.

    Where the kernel differs from the reference's value, it must equal one of
    the reference's plausible alternatives: a triangle whose containment of
    the pixel centre is within 1e-4 of flipping (ownership), a search
    candidate whose score is within 1e-4 of the -FOUND_EPS threshold, or a
    near-tie of the fallback.  At most 5% of the pixels may need this.
    """
    target, tol = _target(details["values"], out_dtype)
    got64 = got.astype(np.float64)
    suspects = np.argwhere((np.abs(got64 - target) > tol).any(axis=2))
    unexplained = []
    for y, x in suspects:
        alternatives, _ = _target(ref.plausible_values(details, y, x), out_dtype)
        if not (np.abs(alternatives - got64[y, x]) <= tol).all(axis=1).any():
            unexplained.append((y, x))
    assert not unexplained, (
        f"{what}: {len(unexplained)} pixels differ (of {got.shape[0] * got.shape[1]}); first "
        f"{unexplained[0]}: got {got[unexplained[0]]}, want {want[unexplained[0]]}")
    # The escape hatch must stay rare, or the comparison says little.
    assert len(suspects) <= 0.05 * got.shape[0] * got.shape[1], f"{what}: {len(suspects)} near-ties"


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("shape,scale", [((2, 2), 4), ((2, 7), 3), ((7, 2), 5), ((9, 6), 4),
                                         ((16, 20), 4), ((11, 10), 2), ((12, 9), 1)])
@pytest.mark.parametrize("amount", [0.0, 0.3, 1.5])
def test_interpolate_random(rt, rng, shape, scale, channels, amount):
    """Random colours on rest (0), mildly (0.3 U) and strongly (1.5 U, fold-overs) deformed lattices."""
    rows, cols = shape
    colour = random_image(rng, rows, cols, channels)
    position = deformed(rng, rows, cols, scale, amount)
    diagonal = ref.choose_diagonals(colour)
    got = run_interpolate(rt, position, colour, diagonal, scale, np.float32)
    want, details = ref.interpolate_lattice(position, colour, diagonal, scale, SEARCH_RINGS,
                                            np.float32, return_details=True)
    compare(got, want, details, np.float32, f"{shape} U={scale} c={channels} amount={amount}")


@pytest.mark.parametrize("out_dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("channels", [1, 4])
@pytest.mark.parametrize("amount", [0.3, 1.5])
def test_interpolate_random_integer_output(rt, rng, out_dtype, channels, amount):
    rows, cols, scale = 9, 7, 4
    # Values slightly outside 0-1 check saturation too.
    colour = (rng.random((rows, cols, channels), dtype=np.float32) * 1.2 - 0.1).astype(np.float32)
    position = deformed(rng, rows, cols, scale, amount)
    diagonal = ref.choose_diagonals(colour)
    got = run_interpolate(rt, position, colour, diagonal, scale, out_dtype)
    want, details = ref.interpolate_lattice(position, colour, diagonal, scale, SEARCH_RINGS,
                                            out_dtype, return_details=True)
    assert got.dtype == out_dtype
    compare(got, want, details, out_dtype, f"{np.dtype(out_dtype)} c={channels} amount={amount}")
    assert (got == 0).any() and (got == np.iinfo(out_dtype).max).any()     # saturated both ways


@pytest.mark.parametrize("rings", [0, 1])
def test_interpolate_few_rings_uses_fallback(rt, rng, rings):
    """Too few rings: pixels with a unique owner still take it (the raster
    does not depend on the rings); the others - gaps and overlaps of the
    folded lattice - often find no triangle in the search, so the clamped
    fallback is compared."""
    rows, cols, scale = 10, 11, 4
    colour = random_image(rng, rows, cols, 3)
    position = deformed(rng, rows, cols, scale, 3.0)
    diagonal = ref.choose_diagonals(colour)
    got = run_interpolate(rt, position, colour, diagonal, scale, np.float32, search_rings=rings)
    want, details = ref.interpolate_lattice(position, colour, diagonal, scale, rings,
                                            np.float32, return_details=True)
    assert (~details["found"] & ~details["owned"]).sum() >= 5     # the fallback is exercised
    compare(got, want, details, np.float32, f"rings={rings}")


@pytest.mark.parametrize("channels", [1, 3])
@pytest.mark.parametrize("image", ["vstep", "disk", "checker", "diagstep"])
def test_interpolate_structured(rt, rng, image, channels):
    rows, cols, scale = 12, 9, 4
    colour = structured(rows, cols, channels)[image]
    diagonal = run_diagonals(rt, colour)
    for amount in (0.0, 0.4, 1.2):
        position = deformed(rng, rows, cols, scale, amount)
        for out_dtype in (np.float32, np.uint8):
            got = run_interpolate(rt, position, colour, diagonal, scale, out_dtype)
            want, details = ref.interpolate_lattice(position, colour, diagonal, scale,
                                                    SEARCH_RINGS, out_dtype, return_details=True)
            compare(got, want, details, out_dtype, f"{image} amount={amount}")


def piecewise_linear(colour, diagonal, scale):
    """Independent expectation for the undeformed lattice: locate each output
    pixel's quad and triangle by its coordinates and interpolate linearly."""
    rows, cols, channels = colour.shape
    out = np.zeros((rows * scale, cols * scale, channels))
    c64 = colour.astype(np.float64)
    for y in range(rows * scale):
        for x in range(cols * scale):
            # Node coordinates of the pixel, clamped to the lattice.
            u = min(max((x + 0.5) / scale - 0.5, 0.0), cols - 1.0)
            v = min(max((y + 0.5) / scale - 0.5, 0.0), rows - 1.0)
            j, i = min(int(np.floor(u)), cols - 2), min(int(np.floor(v)), rows - 2)
            fx, fy = u - j, v - i
            c00, c01, c10, c11 = c64[i, j], c64[i, j + 1], c64[i + 1, j], c64[i + 1, j + 1]
            if diagonal[i, j] == 0:              # main diagonal n00-n11
                if fx >= fy:                     # upper-right triangle (n00, n01, n11)
                    out[y, x] = c00 + fx * (c01 - c00) + fy * (c11 - c01)
                else:                            # lower-left (n00, n11, n10)
                    out[y, x] = c00 + fy * (c10 - c00) + fx * (c11 - c10)
            else:                                # anti-diagonal n01-n10
                if fx + fy <= 1:                 # upper-left (n00, n01, n10)
                    out[y, x] = c00 + fx * (c01 - c00) + fy * (c10 - c00)
                else:                            # lower-right (n01, n11, n10)
                    out[y, x] = c11 + (1 - fx) * (c10 - c11) + (1 - fy) * (c01 - c11)
    return out


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("shape,scale", [((2, 2), 3), ((2, 7), 4), ((6, 5), 4), ((10, 12), 5),
                                         ((4, 9), 8), ((5, 6), 1), ((6, 4), 2)])
def test_undeformed_is_piecewise_linear(rt, rng, shape, scale, channels):
    rows, cols = shape
    colour = random_image(rng, rows, cols, channels)
    diagonal = run_diagonals(rt, colour)
    got = run_interpolate(rt, stages.rest_positions(rows, cols, scale), colour, diagonal, scale)
    # float32 barycentrics of exact half-integer coordinates: 1e-5.
    np.testing.assert_allclose(got, piecewise_linear(colour, diagonal, scale), rtol=0, atol=1e-5)


@pytest.mark.parametrize("direction", ["horizontal", "vertical"])
@pytest.mark.parametrize("shape,scale", [((2, 2), 4), ((2, 7), 3), ((7, 5), 4), ((9, 12), 6)])
def test_undeformed_ramp_equals_bilinear(rt, shape, scale, direction):
    rows, cols = shape
    r, c = np.mgrid[0:rows, 0:cols]
    ramp = (0.05 * c + 0.1) if direction == "horizontal" else (0.07 * r + 0.2)
    colour = np.stack([ramp, 1 - ramp, 0.5 * ramp], axis=2).astype(np.float32)
    diagonal = run_diagonals(rt, colour)
    got = run_interpolate(rt, stages.rest_positions(rows, cols, scale), colour, diagonal, scale)
    # float32 barycentrics and bilinear weights: 1e-5.
    np.testing.assert_allclose(got, ref_resample.resample_float(colour, scale, "bilinear"),
                               rtol=0, atol=1e-5)
    out = stages.resample(rt, upload(rt, colour), rows, cols, 3, scale, "bilinear", np.float32)
    device_bilinear = stages.from_device(rt, out, got.shape, np.float32)
    np.testing.assert_allclose(got, device_bilinear, rtol=0, atol=1e-5)


@pytest.mark.parametrize("seed", range(4))
def test_no_pixel_left_unwritten(rt, seed):
    """NaN-filled float output, strongly folded lattice: every pixel must be written."""
    cl = _cl()
    rng = np.random.default_rng(seed)
    rows, cols, scale, channels = 14, 11, 5, 3
    colour = random_image(rng, rows, cols, channels)
    home = stages.rest_positions(rows, cols, scale).astype(np.float64)
    # Large displacements (up to 3 U, the default max_offset), anywhere in the
    # frame: triangles fold over and leave holes in the plane.
    pos = home + rng.uniform(-3 * scale, 3 * scale, size=home.shape)
    pos = np.clip(pos, home[0, 0], home[-1, -1]).astype(np.float32)
    nbytes = rows * scale * cols * scale * channels * 4
    output = stages.empty(rt, nbytes)
    cl.enqueue_fill_buffer(rt.queue, output, np.float32(np.nan), 0, nbytes)
    diagonal = run_diagonals(rt, colour)
    got = run_interpolate(rt, pos, colour, diagonal, scale, output=output)
    assert not np.isnan(got).any(), f"{np.isnan(got).any(axis=2).sum()} pixels left unwritten"
    # ... and the fill really was NaN (the check is not vacuous).
    probe = stages.empty(rt, 16)
    cl.enqueue_fill_buffer(rt.queue, probe, np.float32(np.nan), 0, 16)
    assert np.isnan(stages.from_device(rt, probe, (4,), np.float32)).all()
    # Values stay within the colour range: weights are convex (clamped in the fallback).
    assert got.min() >= colour.min() - 1e-5 and got.max() <= colour.max() + 1e-5


def test_fold_over_first_triangle_wins(rt):
    """Hand-made fold-over: pixels lie in two triangles; the first in search order wins."""
    rows, cols, scale = 4, 4, 4
    rng = np.random.default_rng(5)
    colour = rng.random((rows, cols, 1), dtype=np.float32)
    diagonal = np.zeros((rows - 1, cols - 1), np.uint8)
    pos = stages.rest_positions(rows, cols, scale).astype(np.float32)
    # Node (1, 1) (rest (5.5, 5.5)) is pushed past node (1, 2) (rest (9.5, 5.5)):
    # the triangles of quads (0, 1) and (1, 1) fold over those of (0, 0), (1, 0).
    pos[1, 1] = (13.0, 6.1)
    got = run_interpolate(rt, pos, colour, diagonal, scale, search_rings=2)
    want, details = ref.interpolate_lattice(pos, colour, diagonal, scale, 2, np.float32,
                                            return_details=True)
    compare(got, want, details, np.float32, "hand-made fold-over")
    # Independent check of the rule on the doubly covered pixels: the value is
    # that of the first covering triangle in the pixel's own search order.
    px, py, home_r, home_c = ref.frame_points(rows, cols, rows * scale, cols * scale, scale)
    order = [(dr, dc, t) for dr, dc in ref.ring_offsets(2) for t in (0, 1)]
    doubly = 0
    for y in range(rows * scale):
        for x in range(cols * scale):
            covering, borderline = [], False
            for dr, dc, t in order:
                i, j = home_r[y, x] + dr, home_c[y, x] + dc
                if not (0 <= i < rows - 1 and 0 <= j < cols - 1):
                    continue
                (a, b, c) = (pos[i + di, j + dj].astype(np.float64)
                             for di, dj in ref.quad_triangles(0)[t])
                m = np.array([[b[0] - a[0], c[0] - a[0]], [b[1] - a[1], c[1] - a[1]]])
                wb, wc = np.linalg.solve(m, np.array([px[y, x] - a[0], py[y, x] - a[1]]))
                w = np.array([1 - wb - wc, wb, wc])
                if w.min() >= 1e-3:                      # robustly inside
                    covering.append(sum(w[v] * colour[i + di, j + dj, 0] for v, (di, dj)
                                        in enumerate(ref.quad_triangles(0)[t])))
                elif w.min() > -1e-3 and not covering:   # on an edge, before any robust cover
                    borderline = True
            if len(covering) >= 2 and not borderline:
                doubly += 1
                np.testing.assert_allclose(got[y, x, 0], covering[0], atol=1e-4)
    assert doubly >= 5, "the fold-over should cover some pixels twice"


@pytest.mark.parametrize("out_dtype", [np.uint8, np.uint16])
def test_integer_rounding_on_rest_lattice(rt, rng, out_dtype):
    """store_value rounds to nearest (rte) and saturates, checked where the float error is tiny."""
    rows, cols, scale, channels = 7, 9, 4, 2
    colour = (rng.random((rows, cols, channels), dtype=np.float32) * 1.2 - 0.1).astype(np.float32)
    diagonal = run_diagonals(rt, colour)
    got = run_interpolate(rt, stages.rest_positions(rows, cols, scale), colour, diagonal, scale,
                          out_dtype).astype(np.float64)
    top = np.iinfo(out_dtype).max
    target = np.clip(piecewise_linear(colour, diagonal, scale) * top, 0, top)
    # Round to nearest: within 0.5 code, plus float32 error at rest (< 1e-6) times max.
    assert np.abs(got - target).max() <= 0.5 + 2e-6 * top
    assert (got == 0).any() and (got == top).any()


def test_degenerate_triangles(rt, rng):
    """Coincident nodes (collapsed springs) make zero-area triangles: they are skipped."""
    rows, cols, scale, channels = 8, 9, 4, 3
    colour = random_image(rng, rows, cols, channels)
    pos = stages.rest_positions(rows, cols, scale).astype(np.float32)
    pos[2:6, 4] = pos[2:6, 5]          # column 4 collapses onto column 5 (rest length 0)
    pos[3, 2] = pos[4, 2]              # and one vertical spring collapses
    diagonal = run_diagonals(rt, colour)
    got = run_interpolate(rt, pos, colour, diagonal, scale)
    want, details = ref.interpolate_lattice(pos, colour, diagonal, scale, SEARCH_RINGS,
                                            np.float32, return_details=True)
    assert np.isfinite(got).all()
    compare(got, want, details, np.float32, "degenerate")
    # Precondition: the triangulation the device chose holds zero-area triangles.
    p = pos.astype(np.float64)
    flat = 0
    for i in range(rows - 1):
        for j in range(cols - 1):
            for t in range(2):
                a, b, c = (p[n] for n in ref.triangle_corners(diagonal, i, j, t))
                flat += (b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0] == 0
    assert flat >= 4


def _scaled_to(code: float, top: int) -> np.float32:
    """The float32 v whose float32 product with `top` is exactly `code`."""
    v = np.float32(code / top)
    for _ in range(16):
        product = np.float32(v) * np.float32(top)
        if product == np.float32(code):
            return v
        v = np.nextafter(v, np.float32(2) if product < code else np.float32(-1),
                         dtype=np.float32)
    raise AssertionError(f"no float32 gives {code} times {top}")


@pytest.mark.parametrize("out_dtype", [np.uint8, np.uint16])
def test_the_four_lane_store_gives_the_scalar_stores_codes(rt, out_dtype):
    """interpolate's store (four lanes at once, kernels/store.h store_bits4) and the
    resampler's (store_value, one sample) give the same codes on ties of both
    parities, their float32 neighbours, saturation, and the one value where both
    keep the earlier rounding's quirk: v * top = 0.5 + 2^-24 stores 0, not 1."""
    top = int(np.iinfo(out_dtype).max)
    ties = [2.5, 3.5, 126.5, 127.5] if top == 255 else [2.5, 3.5, 32766.5, 32767.5]
    codes = [float.fromhex("0x1.000002p-1")] + ties + [top - 0.5]
    values = [_scaled_to(c, top) for c in codes]
    values += [np.nextafter(v, np.float32(d), dtype=np.float32) for v in values[1:]
               for d in (-1, 2)]
    values += [np.float32(-0.25), np.float32(0.0), np.float32(1.0), np.float32(1.5)]
    colour = np.array(values, np.float32).reshape(1, -1, 1)
    colour = np.concatenate([colour, colour], axis=0)  # a lattice needs 2 rows
    rows, cols, _ = colour.shape
    diagonal = np.zeros((rows - 1, cols - 1), np.uint8)
    lanes = run_interpolate(rt, stages.rest_positions(rows, cols, 1), colour, diagonal, 1,
                            out_dtype)[0, :, 0]
    single = stages.from_device(rt, stages.resample(rt, upload(rt, colour), rows, cols, 1, 1,
                                                    "nearest", out_dtype),
                                (rows, cols, 1), out_dtype)[0, :, 0]
    np.testing.assert_array_equal(lanes, single)
    # The pinned codes: the quirk, then ties to even, then top - 0.5 to even.
    even = [int(c) + (int(c) % 2) if c % 1 == 0.5 else round(c) for c in codes[1:]]
    np.testing.assert_array_equal(lanes[:len(codes)], [0] + even)
    np.testing.assert_array_equal(lanes[-4:], [0, 0, top, top])
