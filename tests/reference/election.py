"""Float64 references of kernels/election.cl and kernels/fidelity.cl.

* step across a horizontal spring (i, j)-(i, j+1): per channel
  d_c = (1, 2, 1)/4 over rows i-1, i, i+1 (edge replication) of
  c(., j+1) - c(., j); D = sqrt(sum_c d_c^2); 0 for a spring outside the
  lattice.  Vertical springs are the transpose.
* elected: D >= floor and D >= peak * max(D(j-2), D(j+2)) (the springs two
  nodes before and after along the spring's direction).
* gate: a spring keeps its strength when an elected spring of either
  orientation has its midpoint within Chebyshev distance `reach` of its own
  (midpoints (i, j + 0.5) horizontal, (i + 0.5, j) vertical), else its
  strength is negated.
* fidelity_update: E = mean of the node's sub x sub block of `render`;
  next = clip(current + gain (source - E), min, max of the source's 3x3
  neighbourhood), per channel.
"""

from __future__ import annotations

import numpy as np


def _pixel(colour, r, c):
    rows, cols = colour.shape[:2]
    return colour[min(max(r, 0), rows - 1), min(max(c, 0), cols - 1)]


def step_across(colour, i, j, vertical):
    colour = np.asarray(colour, np.float64)
    rows, cols = colour.shape[:2]
    i1, j1 = i + vertical, j + 1 - vertical
    if i < 0 or j < 0 or i1 >= rows or j1 >= cols:
        return 0.0
    pr, pc = 1 - vertical, vertical
    d = np.zeros(colour.shape[2])
    for k, w in ((-1, 0.25), (0, 0.5), (1, 0.25)):
        d += w * (_pixel(colour, i1 + k * pr, j1 + k * pc) - _pixel(colour, i + k * pr, j + k * pc))
    return float(np.sqrt(np.sum(d ** 2)))


def elect(colour, floor, peak, tolerance=1e-5):
    """(flags_h, flags_v, unsure_h, unsure_v): the election's bool flags, and where
    float32 rounding could flip them: a test within `tolerance` of its threshold
    that the other test does not already settle as false (a peak test between
    equal steps is exact in float32 as well, so it is settled)."""
    colour = np.asarray(colour, np.float64)
    rows, cols = colour.shape[:2]
    out = []
    for vertical, shape in ((0, (rows, cols - 1)), (1, (rows - 1, cols))):
        flags = np.zeros(shape, bool)
        unsure = np.zeros(shape, bool)
        dr, dc = (2, 0) if vertical else (0, 2)
        for i in range(shape[0]):
            for j in range(shape[1]):
                own = step_across(colour, i, j, vertical)
                around = max(step_across(colour, i - dr, j - dc, vertical),
                             step_across(colour, i + dr, j + dc, vertical))
                tests = [(own - floor, own >= floor), (own - peak * around, own >= peak * around)]
                flags[i, j] = all(passed for _, passed in tests)
                close = [abs(gap) < tolerance for gap, _ in tests]
                # Equal steps (flat areas, checkers) compare equal in float32 too.
                close[1] &= not (own == around and (peak == 1 or own == 0))
                settled_false = any(not passed and not near for (_, passed), near
                                    in zip(tests, close))
                unsure[i, j] = any(close) and not settled_false
        out.append((flags, unsure))
    return out[0][0], out[1][0], out[0][1], out[1][1]


def gate(flags_h, flags_v, strength_h, strength_v, reach):
    mids = [((i, j + 0.5), f) for (i, j), f in np.ndenumerate(flags_h)]
    mids += [((i + 0.5, j), f) for (i, j), f in np.ndenumerate(flags_v)]
    elected = np.array([m for m, f in mids if f], np.float64).reshape(-1, 2)

    def near(point):
        if not len(elected):
            return False
        return bool(np.any(np.max(np.abs(elected - np.array(point)), axis=1) <= reach))

    gated_h = np.array(strength_h, np.float64)
    gated_v = np.array(strength_v, np.float64)
    for (i, j), _ in np.ndenumerate(gated_h):
        if not near((i, j + 0.5)):
            gated_h[i, j] = -gated_h[i, j]
    for (i, j), _ in np.ndenumerate(gated_v):
        if not near((i + 0.5, j)):
            gated_v[i, j] = -gated_v[i, j]
    return gated_h, gated_v


def fidelity_update(source, current, render, sub, gain):
    source = np.asarray(source, np.float64)
    current = np.asarray(current, np.float64)
    render = np.asarray(render, np.float64)
    rows, cols, channels = source.shape
    means = render.reshape(rows, sub, cols, sub, channels).mean(axis=(1, 3))
    padded = np.pad(source, ((1, 1), (1, 1), (0, 0)), mode="edge")
    windows = np.stack([padded[r:r + rows, c:c + cols] for r in range(3) for c in range(3)])
    return np.clip(current + gain * (source - means), windows.min(axis=0), windows.max(axis=0))
