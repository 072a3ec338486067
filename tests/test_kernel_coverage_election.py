"""kernels/election.cl: gate_springs on its own, and elect_springs' flags, against
float64 references written plainly, with analytic cases.

tests/test_quality_election.py checks the two kernels together, through the
gated strengths, and only with the flags elect_springs itself produces; here
gate_springs gets arbitrary flag patterns (random, structured, a single
elected spring whose reach is counted by hand), and the flags elect_springs
writes are compared directly, including at the contrast floor, where the
step D's scale decides.

Tolerances: gate_springs is exact (each strength is copied or negated).
elect_springs' flags are exact, except for springs whose float64 test lies
within 1e-5 of its threshold (tests/reference/election.elect's `unsure`),
which float32 may decide either way; the analytic cases keep 0.01 from every
threshold.
"""

import numpy as np
import pytest

from pixmig_cl import stages

from .patterns import SHAPES, structured, upload
from .reference import election as ref


def plain_gate(flags_h, flags_v, strength_h, strength_v, reach):
    """Keep a spring's strength when an elected spring of either orientation has its
    midpoint within Chebyshev distance `reach` of its own, else negate it.  Midpoints
    in doubled node units: horizontal (2i, 2j + 1), vertical (2i + 1, 2j)."""
    elected = [(2 * i, 2 * j + 1) for (i, j), f in np.ndenumerate(flags_h) if f]
    elected += [(2 * i + 1, 2 * j) for (i, j), f in np.ndenumerate(flags_v) if f]

    def near(y, x):
        for ey, ex in elected:
            if max(abs(ey - y), abs(ex - x)) <= 2 * reach:
                return True
        return False

    gated_h = np.array(strength_h, np.float64)
    gated_v = np.array(strength_v, np.float64)
    for (i, j), s in np.ndenumerate(gated_h):
        gated_h[i, j] = s if near(2 * i, 2 * j + 1) else -s
    for (i, j), s in np.ndenumerate(gated_v):
        gated_v[i, j] = s if near(2 * i + 1, 2 * j) else -s
    return gated_h, gated_v


def device_gate(rt, flags_h, flags_v, strength_h, strength_v, reach):
    rows, cols = flags_h.shape[0], flags_h.shape[1] + 1
    n_h, n_v = rows * (cols - 1), (rows - 1) * cols
    kernel = rt.kernel("election.cl", "gate_springs", stages._channel_options(1))
    gated_h, gated_v = stages.empty(rt, n_h * 4), stages.empty(rt, n_v * 4)
    kernel(rt.queue, *stages.launch(rt, cols, rows),
           upload(rt, flags_h.astype(np.uint8)), upload(rt, flags_v.astype(np.uint8)),
           upload(rt, strength_h.astype(np.float32)), upload(rt, strength_v.astype(np.float32)),
           gated_h, gated_v, np.int32(rows), np.int32(cols), np.int32(reach))
    return (stages.from_device(rt, gated_h, (rows, cols - 1), np.float32),
            stages.from_device(rt, gated_v, (rows - 1, cols), np.float32))


def strengths(rng, rows, cols):
    """Distinct positive strengths, so a negation is always visible."""
    return (1.0 + rng.random((rows, cols - 1)).astype(np.float32),
            1.0 + rng.random((rows - 1, cols)).astype(np.float32))


def check_gate(rt, flags_h, flags_v, sh, sv, reach, what):
    got_h, got_v = device_gate(rt, flags_h, flags_v, sh, sv, reach)
    want_h, want_v = plain_gate(flags_h, flags_v, sh, sv, reach)
    np.testing.assert_array_equal(got_h, want_h.astype(np.float32), err_msg=f"{what} h")
    np.testing.assert_array_equal(got_v, want_v.astype(np.float32), err_msg=f"{what} v")
    return got_h, got_v


@pytest.mark.parametrize("reach", [0, 1, 2, 3])
def test_gate_random_flags(rt, rng, reach):
    for shape in SHAPES + [(1, 6), (6, 1), (16, 15)]:
        rows, cols = shape
        for density in (0.03, 0.15, 0.5):
            flags_h = rng.random((rows, cols - 1)) < density
            flags_v = rng.random((rows - 1, cols)) < density
            sh, sv = strengths(rng, rows, cols)
            check_gate(rt, flags_h, flags_v, sh, sv, reach, f"{shape} p={density}")


def _structured_flags(rows, cols):
    """Flag patterns: none, all, an edge line of each orientation, corners, a diagonal."""
    none_h, none_v = np.zeros((rows, cols - 1), bool), np.zeros((rows - 1, cols), bool)
    line_h = none_h.copy()
    line_h[:, (cols - 1) // 2] = True                  # springs crossing a vertical edge
    line_v = none_v.copy()
    line_v[(rows - 1) // 2, :] = True                  # ... a horizontal edge
    corner_h, corner_v = none_h.copy(), none_v.copy()
    corner_h[0, 0] = corner_h[-1, -1] = True
    corner_v[-1, 0] = corner_v[0, -1] = True
    diag_h = np.eye(rows, cols - 1, dtype=bool)
    diag_v = np.eye(rows - 1, cols, k=1, dtype=bool)
    return {"none": (none_h, none_v), "all": (~none_h, ~none_v),
            "vertical edge": (line_h, none_v), "horizontal edge": (none_h, line_v),
            "corners": (corner_h, corner_v), "diagonal": (diag_h, diag_v)}


@pytest.mark.parametrize("reach", [0, 1, 2])
def test_gate_structured_flags(rt, rng, reach):
    for rows, cols in [(2, 2), (3, 5), (9, 6), (13, 17)]:
        sh, sv = strengths(rng, rows, cols)
        for name, (fh, fv) in _structured_flags(rows, cols).items():
            got_h, got_v = check_gate(rt, fh, fv, sh, sv, reach, f"{name} {(rows, cols)}")
            if name == "none":      # nothing elected: every strength negated
                np.testing.assert_array_equal(got_h, -sh)
                np.testing.assert_array_equal(got_v, -sv)
            if name == "all":       # everything elected: every strength kept
                np.testing.assert_array_equal(got_h, sh)
                np.testing.assert_array_equal(got_v, sv)


@pytest.mark.parametrize("vertical", [False, True])
@pytest.mark.parametrize("reach", [0, 1, 2, 3])
def test_gate_single_spring_by_hand(rt, rng, reach, vertical):
    """One elected spring in the middle of a 15 x 15 lattice.  Horizontal spring
    (i0, j0), midpoint (i0, j0 + 1/2): kept are the horizontal springs with
    |i - i0| <= r and |j - j0| <= r, a (2r + 1)^2 block, and the vertical ones with
    |i + 1/2 - i0| <= r and |j - j0 - 1/2| <= r: rows i0 - r .. i0 + r - 1 and
    columns j0 - r + 1 .. j0 + r, a (2r)^2 block.  A vertical spring is the transpose."""
    rows = cols = 15
    i0, j0, r = 7, 6, reach
    fh, fv = np.zeros((rows, cols - 1), bool), np.zeros((rows - 1, cols), bool)
    (fv if vertical else fh)[i0, j0] = True
    sh, sv = strengths(rng, rows, cols)
    got_h, got_v = check_gate(rt, fh, fv, sh, sv, reach, "single")
    kept_h, kept_v = np.zeros(fh.shape, bool), np.zeros(fv.shape, bool)
    if not vertical:
        kept_h[i0 - r:i0 + r + 1, j0 - r:j0 + r + 1] = True
        kept_v[i0 - r:i0 + r, j0 - r + 1:j0 + r + 1] = True
    else:
        kept_v[i0 - r:i0 + r + 1, j0 - r:j0 + r + 1] = True
        kept_h[i0 - r + 1:i0 + r + 1, j0 - r:j0 + r] = True
    np.testing.assert_array_equal(got_h > 0, kept_h)
    np.testing.assert_array_equal(got_v > 0, kept_v)
    assert kept_h.sum() + kept_v.sum() == (2 * r + 1) ** 2 + (2 * r) ** 2


# ------------------------------------------------------------ elect_springs' flags

def device_flags(rt, colour, floor, peak):
    rows, cols, channels = colour.shape
    sh, sv = np.ones((rows, cols - 1), np.float32), np.ones((rows - 1, cols), np.float32)
    springs = stages.SpringBuffers(upload(rt, sh), upload(rt, sv), None, None)
    stages.elect_springs(rt, upload(rt, colour.astype(np.float32)), springs, rows, cols,
                         channels, floor, peak, 0)
    return (stages.from_device(rt, springs.elected_h, (rows, cols - 1), np.uint8).astype(bool),
            stages.from_device(rt, springs.elected_v, (rows - 1, cols), np.uint8).astype(bool))


def plain_steps_h(colour):
    """D of every horizontal spring (rows, cols - 1): per channel (1, 2, 1) / 4 over
    rows i - 1, i, i + 1 (clamped) of c(., j + 1) - c(., j); D = sqrt(sum_c d_c^2)."""
    colour = np.asarray(colour, np.float64)
    rows = colour.shape[0]
    diff = colour[:, 1:] - colour[:, :-1]
    up = diff[np.maximum(np.arange(rows) - 1, 0)]
    down = diff[np.minimum(np.arange(rows) + 1, rows - 1)]
    d = 0.25 * up + 0.5 * diff + 0.25 * down
    return np.sqrt((d ** 2).sum(axis=2))


def plain_elect_h(colour, floor, peak, tolerance=1e-5):
    """(flags, unsure) of the horizontal springs: D >= floor and D >= peak * max(D(j - 2),
    D(j + 2)) (0 past the lattice); unsure where a test is within `tolerance` of its
    threshold (equal steps compare equal in float32 too, so those are sure)."""
    own = plain_steps_h(colour)
    n = own.shape[1]
    padded = np.pad(own, ((0, 0), (2, 2)))
    around = np.maximum(padded[:, :n], padded[:, 4:])
    flags = (own >= floor) & (own >= peak * around)
    exact_tie = (own == around) & ((peak == 1) | (own == 0))
    unsure = (np.abs(own - floor) < tolerance) | (
        (np.abs(own - peak * around) < tolerance) & ~exact_tie)
    return flags, unsure


def plain_elect(colour, floor, peak):
    """Flags and unsure masks of both orientations; vertical springs are the
    horizontal springs of the transposed image."""
    fh, uh = plain_elect_h(colour, floor, peak)
    fv, uv = plain_elect_h(np.transpose(colour, (1, 0, 2)), floor, peak)
    return fh, fv.T, uh, uv.T


def check_flags(rt, colour, floor, peak, what):
    got_h, got_v = device_flags(rt, colour, floor, peak)
    want_h, want_v, unsure_h, unsure_v = plain_elect(colour, floor, peak)
    np.testing.assert_array_equal(got_h[~unsure_h], want_h[~unsure_h], err_msg=f"{what} h")
    np.testing.assert_array_equal(got_v[~unsure_v], want_v[~unsure_v], err_msg=f"{what} v")
    return got_h, got_v, int((~unsure_h).sum() + (~unsure_v).sum()), unsure_h.size + unsure_v.size


def test_plain_election_agrees_with_the_suites_reference(rng):
    """The vectorised reference above against tests/reference/election.elect's loops."""
    for colour in (rng.random((6, 7, 3)), structured(6, 7, 1)["disk"]):
        for floor, peak in ((0.05, 1.5), (0.3, 1.0)):
            mine = plain_elect(colour, floor, peak)
            theirs = ref.elect(colour, floor, peak)
            np.testing.assert_array_equal(mine[0], theirs[0])
            np.testing.assert_array_equal(mine[1], theirs[1])


@pytest.mark.parametrize("channels", [1, 3])
def test_elect_flags_random_and_structured(rt, rng, channels):
    compared = springs = 0
    for shape in [(2, 2), (1, 6), (6, 1), (9, 6), (13, 17)]:
        images = {"random": rng.random(shape + (channels,), dtype=np.float32),
                  **structured(*shape, channels)}
        for name, colour in images.items():
            for floor, peak in ((0.05, 1.5), (0.3, 1.0), (0.01, 0.5), (0.5, 3.0)):
                _, _, sure, total = check_flags(rt, colour, floor, peak,
                                                f"{name} {shape} {floor} {peak}")
                compared += sure
                springs += total
    # The float32-unsure springs excused above must stay rare.
    assert compared >= 0.9 * springs, (compared, springs)


@pytest.mark.parametrize("channels", [1, 3])
def test_elect_step_heights_by_hand(rt, channels):
    """A vertical step of height h between columns 4 and 5: D = h across springs
    (i, 4) (weights 1/4 + 1/2 + 1/4, every row alike), 0 elsewhere.  With three
    channels the step is (0.3, 0.4, 0) h: D = 0.5 h.  A floor 0.01 below D elects
    exactly column 4, a floor 0.01 above elects nothing.  A step in one row only
    (row 3) gives D = h / 2 there and h / 4 in rows 2 and 4."""
    rows, cols, h = 8, 10, 0.6
    unit = np.array([1.0]) if channels == 1 else np.array([0.3, 0.4, 0.0])
    d = h * np.linalg.norm(unit)
    colour = np.zeros((rows, cols, channels), np.float32)
    colour[:, 5:] = h * unit
    column = np.zeros((rows, cols - 1), bool)
    column[:, 4] = True
    for floor, want in ((d - 0.01, column), (d + 0.01, np.zeros_like(column))):
        got_h, got_v, _, _ = check_flags(rt, colour, floor, 1.5, f"step floor {floor}")
        np.testing.assert_array_equal(got_h, want)
        assert not got_v.any()
    single = np.zeros((rows, cols, channels), np.float32)
    single[3, 5:] = h * unit
    for floor, rows_in in ((d / 2 - 0.01, [3]), (d / 4 - 0.01, [2, 3, 4]),
                           (d / 2 + 0.01, [])):
        got_h, _, _, _ = check_flags(rt, single, floor, 1.5, f"one-row step floor {floor}")
        want = np.zeros((rows, cols - 1), bool)
        want[rows_in, 4] = True
        np.testing.assert_array_equal(got_h, want, err_msg=f"floor {floor}")


def test_elect_ramp_is_no_peak(rt):
    """A ramp along x: every D equals its neighbours' (0 only past the lattice), so a
    peak factor above 1 elects nothing and a factor of 1 elects every crossing spring."""
    rows, cols = 7, 12
    colour = np.tile((np.arange(cols, dtype=np.float32) / 16)[None, :, None], (rows, 1, 1))
    got_h, got_v, _, _ = check_flags(rt, colour, 0.01, 1.5, "ramp peak 1.5")
    assert not got_h.any() and not got_v.any()
    got_h, got_v, _, _ = check_flags(rt, colour, 0.01, 1.0, "ramp peak 1")
    assert got_h.all() and not got_v.any()


def test_a_step_exactly_at_the_floor_is_elected(rt):
    """The floor test is D >= floor.  A grey step of 0.5 between columns 4 and 5 gives
    D = (0.5 + 2 * 0.5 + 0.5) / 4 = 0.5 exactly (dyadic: exact in float32 too), so a
    floor of 0.5 elects column 4 and the next float above 0.5 elects nothing."""
    rows, cols = 6, 10
    colour = np.zeros((rows, cols, 1), np.float32)
    colour[:, 5:] = 0.5
    column = np.zeros((rows, cols - 1), bool)
    column[:, 4] = True
    got_h, got_v = device_flags(rt, colour, 0.5, 1.5)
    np.testing.assert_array_equal(got_h, column)
    assert not got_v.any()
    above = float(np.nextafter(np.float32(0.5), np.float32(1)))
    got_h, got_v = device_flags(rt, colour, above, 1.5)
    assert not got_h.any() and not got_v.any()
