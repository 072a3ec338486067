"""Analytic cases for the feedback kernels: backproject.cl (residual_target,
residual_step, local_range) and fidelity.cl (fidelity_update).

tests/test_backproject.py and tests/test_quality_election.py compare these
kernels with float64 references on random and structured inputs; this file adds
cases whose answer is worked out by hand, so a reference and a kernel that
share a mistake cannot agree on them.  All values are dyadic, so float32
computes them exactly, except where a tolerance is stated.
"""

import numpy as np
import pytest

from pixmig_cl import stages

from .patterns import upload


def run_target(rt, source, render, sub):
    rows, cols, channels = source.shape
    out = stages.residual_target(rt, upload(rt, source), upload(rt, render), rows, cols,
                                 channels, sub)
    return stages.from_device(rt, out, source.shape, np.float32)


def run_steps(rt, target, spacing, rounds):
    rows, cols, channels = target.shape
    out = stages.residual_steps(rt, upload(rt, target), rows, cols, channels, spacing, rounds)
    return stages.from_device(rt, out, target.shape, np.float32)


def run_range(rt, source, slack, bounds):
    rows, cols, channels = source.shape
    lo, hi = stages.backprojection_range(rt, upload(rt, source), rows, cols, channels, slack,
                                         bounds)
    return (stages.from_device(rt, lo, source.shape, np.float32),
            stages.from_device(rt, hi, source.shape, np.float32))


def run_fidelity(rt, source, current, render, sub, gain):
    rows, cols, channels = source.shape
    out = stages.fidelity_update(rt, upload(rt, source), upload(rt, current),
                                 upload(rt, render), rows, cols, channels, sub, gain)
    return stages.from_device(rt, out, source.shape, np.float32)


def blocks_of(source, sub):
    """Each input pixel repeated as a sub x sub block (the render of a perfect output)."""
    return np.repeat(np.repeat(source, sub, axis=0), sub, axis=1)


@pytest.mark.parametrize("sub", [1, 2, 4])
def test_residual_target_of_block_renders(rt, sub):
    """A render whose blocks average to the source leaves no residual; one offset by a
    constant k everywhere leaves -k; a zero-mean checker inside each block changes nothing."""
    rows, cols = 5, 6
    r, c = np.mgrid[0:rows, 0:cols]
    source = np.dstack([(r + c) / 16, r / 8, c / 32]).astype(np.float32)
    render = blocks_of(source, sub)
    np.testing.assert_array_equal(run_target(rt, source, render, sub), 0.0)
    np.testing.assert_array_equal(run_target(rt, source, render + np.float32(0.125), sub),
                                  -0.125)
    if sub % 2 == 0:
        y, x = np.mgrid[0:rows * sub, 0:cols * sub]
        checker = np.where((y + x) % 2 == 0, 0.0625, -0.0625).astype(np.float32)
        np.testing.assert_array_equal(
            run_target(rt, source, render + checker[..., None], sub), 0.0)


def test_residual_steps_by_hand(rt):
    """K is the separable (w, 1 - 2w, w) filter, w = 1/8 at U = 8.  From R0 = 0:
    R1 = t; R2 = 2t - K t.  A constant t is a fixed point from R1 on (K keeps
    constants); for a unit impulse t in the interior, K t is (1 - 2w)^2 = 0.5625 at
    the impulse, (1 - 2w) w = 0.09375 at its four neighbours and w^2 = 0.015625 at
    the diagonal ones, so R2 = 1.4375 there, -0.09375 and -0.015625 around it."""
    rows, cols = 7, 9
    constant = np.full((rows, cols, 1), 0.375, np.float32)
    for rounds in (1, 2, 5):
        np.testing.assert_array_equal(run_steps(rt, constant, 8, rounds), constant)
    impulse = np.zeros((rows, cols, 1), np.float32)
    impulse[3, 4] = 1.0
    np.testing.assert_array_equal(run_steps(rt, impulse, 8, 1), impulse)
    want = np.zeros((rows, cols))
    want[3, 4] = 1.4375
    want[[2, 4], 4] = want[3, [3, 5]] = -0.09375
    want[[2, 2, 4, 4], [3, 5, 3, 5]] = -0.015625
    np.testing.assert_array_equal(run_steps(rt, impulse, 8, 2)[..., 0], want)


def test_local_range_of_a_step_by_hand(rt):
    """A vertical step 0.25 | 0.75 between columns 3 and 4: pixels of columns 3 and 4
    see both sides, range [0.25, 0.75] widened by slack * 0.5 each side (slack 0.25:
    [0.125, 0.875]), cut at the bounds; every other pixel sees one value, width 0."""
    rows, cols = 5, 8
    source = np.full((rows, cols, 2), 0.25, np.float32)
    source[:, 4:] = 0.75
    wide = np.array([[-1.0, -1.0], [2.0, 2.0]])
    lo, hi = run_range(rt, source, 0.25, wide)
    edge = np.zeros((rows, cols, 2), bool)
    edge[:, 3:5] = True
    np.testing.assert_array_equal(lo[edge], 0.125)
    np.testing.assert_array_equal(hi[edge], 0.875)
    np.testing.assert_array_equal(lo[~edge], source[~edge])
    np.testing.assert_array_equal(hi[~edge], source[~edge])
    # Bounds per channel: channel 0 kept in [0.2, 0.8], channel 1 in [0.25, 0.75].
    tight = np.array([[0.2, 0.25], [0.8, 0.75]])
    lo, hi = run_range(rt, source, 0.25, tight)
    np.testing.assert_allclose(lo[:, 3, :], [[0.2, 0.25]] * rows, rtol=0, atol=1e-7)
    np.testing.assert_allclose(hi[:, 4, :], [[0.8, 0.75]] * rows, rtol=0, atol=1e-7)


def test_fidelity_update_by_hand(rt):
    """E = block mean of the render; next = clip(current + gain (source - E), 3x3 range
    of the source).  A render that already averages to the source leaves every node
    colour inside the range as it is; a render of 0 with gain 0.5 moves each node by
    half its source value, clipped to the range: on a flat source the range is one
    value, so every node lands on it whatever it was."""
    rows, cols, channels, sub = 6, 7, 1, 2
    r, c = np.mgrid[0:rows, 0:cols]
    source = ((r + c) / 32 + 0.25).astype(np.float32)[..., None]
    # Node colours inside each node's 3x3 range: the source itself and neighbours' means.
    current = source.copy()
    current[1:-1, 1:-1] += np.float32(1 / 64)
    got = run_fidelity(rt, source, current, blocks_of(source, sub), sub, 0.75)
    np.testing.assert_array_equal(got, current)
    flat = np.full((rows, cols, channels), 0.5, np.float32)
    anything = np.linspace(-1, 2, rows * cols, dtype=np.float32).reshape(rows, cols, 1)
    zero = np.zeros((rows * sub, cols * sub, channels), np.float32)
    np.testing.assert_array_equal(run_fidelity(rt, flat, anything, zero, sub, 0.5), 0.5)
    # On the ramp: interior node (2, 3) has source 0.40625 and range [0.34375, 0.46875];
    # from current = source, a render of 0 adds 0.5 * 0.40625: clipped to 0.46875; a
    # render of 1 subtracts 0.5 * 0.59375 = 0.296875: clipped to 0.34375.
    one = np.ones_like(zero)
    assert run_fidelity(rt, source, source, zero, sub, 0.5)[2, 3, 0] == 0.46875
    assert run_fidelity(rt, source, source, one, sub, 0.5)[2, 3, 0] == 0.34375
    # With a gain small enough to stay in range: exactly current + gain (source - E).
    assert run_fidelity(rt, source, source, zero, sub, 0.125)[2, 3, 0] == \
        np.float32(0.40625 + 0.125 * 0.40625)
