"""Float64 reference of kernels/springs.cl (spring_strength, assign_springs).

Spring layout: horizontal spring (i, j) joins nodes (i, j) and (i, j+1), array
shape (rows, cols-1); vertical spring (i, j) joins (i, j) and (i+1, j), shape
(rows-1, cols).

* strength: mean over the two ends of |gx| (horizontal) or |gy| (vertical).
* tangent: g = ga + gb, or ga - gb when dot(ga, gb) < 0; tangent =
  (-g.y, g.x) / |g|, or (0, 0) when |g| <= 1e-12.
* rank: (number of *other* springs in the window with strength >= own) /
  (number of other springs in the window), 1.0 without others; a spring
  weaker than the table's contrast floor `min_strength` (default 0) has rank
  1.0 whatever its neighbours (it still counts in their windows).  A
  negative strength (a spring the edge election did not keep) has rank 1.0
  and counts with its magnitude in its neighbours' windows: every comparison
  is on |strength|.  The window is
  every spring, of either orientation, whose midpoint lies within Chebyshev
  distance 2 of this spring's midpoint; midpoints are (i, j + 0.5) for
  horizontal and (i + 0.5, j) for vertical springs, in (row, col) node units.
* parameters (rest, stiffness, damping, rank), thesis Table 4.1:
  rank <= rank_top: (rest_min, stiffness, damping);
  rank_top < rank < rank_mid: rest ramps linearly rest_min -> spacing;
  rank >= rank_mid: (spacing, stiffness_weak, damping_weak).
"""

from __future__ import annotations

import numpy as np


def _tangent(ga, gb) -> np.ndarray:
    ga = np.asarray(ga, np.float64)
    gb = np.asarray(gb, np.float64)
    g = ga - gb if np.dot(ga, gb) < 0 else ga + gb
    n = np.hypot(g[0], g[1])
    if n <= 1e-12:
        return np.zeros(2)
    return np.array([-g[1], g[0]]) / n


def spring_strength(gradient: np.ndarray, magnitude: bool = False):
    """(strength_h, strength_v, tangent_h, tangent_v) from a (rows, cols, 2) gradient;
    the strength is the mean of the ends' gradient component along the spring, or with
    `magnitude` of their gradient magnitudes (Eq. 4.3)."""
    gradient = np.asarray(gradient, np.float64)
    rows, cols, _ = gradient.shape
    strength_h = np.zeros((rows, cols - 1))
    strength_v = np.zeros((rows - 1, cols))
    tangent_h = np.zeros((rows, cols - 1, 2))
    tangent_v = np.zeros((rows - 1, cols, 2))
    for i in range(rows):
        for j in range(cols):
            ga = gradient[i, j]
            if j + 1 < cols:
                gb = gradient[i, j + 1]
                strength_h[i, j] = (0.5 * (np.hypot(*ga) + np.hypot(*gb)) if magnitude
                                    else 0.5 * (abs(ga[0]) + abs(gb[0])))
                tangent_h[i, j] = _tangent(ga, gb)
            if i + 1 < rows:
                gb = gradient[i + 1, j]
                strength_v[i, j] = (0.5 * (np.hypot(*ga) + np.hypot(*gb)) if magnitude
                                    else 0.5 * (abs(ga[1]) + abs(gb[1])))
                tangent_v[i, j] = _tangent(ga, gb)
    return strength_h, strength_v, tangent_h, tangent_v


def spring_ranks(strength_h: np.ndarray, strength_v: np.ndarray, min_strength: float = 0.0):
    """Rank of every spring; (rank_h, rank_v)."""
    strength_h = np.asarray(strength_h, np.float64)
    strength_v = np.asarray(strength_v, np.float64)
    # All springs with their midpoints (row, col) and strengths.
    mids, values, kinds = [], [], []
    for (i, j), s in np.ndenumerate(strength_h):
        mids.append((i, j + 0.5)); values.append(s); kinds.append((0, i, j))
    for (i, j), s in np.ndenumerate(strength_v):
        mids.append((i + 0.5, j)); values.append(s); kinds.append((1, i, j))
    mids = np.array(mids, np.float64).reshape(-1, 2)
    raw = np.array(values, np.float64)
    values = np.abs(raw)
    rank_h = np.zeros(strength_h.shape)
    rank_v = np.zeros(strength_v.shape)
    for k, (kind, i, j) in enumerate(kinds):
        cheb = np.max(np.abs(mids - mids[k]), axis=1)
        window = cheb <= 2.0
        window[k] = False
        others = int(window.sum())
        rank = (np.count_nonzero(values[window] >= values[k]) / others) if others else 1.0
        if raw[k] < 0 or values[k] < min_strength:
            rank = 1.0
        (rank_v if kind else rank_h)[i, j] = rank
    return rank_h, rank_v


def spring_parameters(rank: float, table: dict) -> np.ndarray:
    """(rest, stiffness, damping, rank) for one rank, thesis Table 4.1."""
    if rank <= table["rank_top"]:
        return np.array([table["rest_min"], table["stiffness"], table["damping"], rank])
    if rank < table["rank_mid"]:
        t = (rank - table["rank_top"]) / (table["rank_mid"] - table["rank_top"])
        rest = table["rest_min"] + (table["spacing"] - table["rest_min"]) * t
        return np.array([rest, table["stiffness"], table["damping"], rank])
    return np.array([table["spacing"], table["stiffness_weak"], table["damping_weak"], rank])


def assign_springs(strength_h: np.ndarray, strength_v: np.ndarray, table: dict):
    """(params_h, params_v), shapes (rows, cols-1, 4) and (rows-1, cols, 4)."""
    rank_h, rank_v = spring_ranks(strength_h, strength_v, table.get("min_strength", 0.0))
    params_h = np.zeros(rank_h.shape + (4,))
    params_v = np.zeros(rank_v.shape + (4,))
    for idx, r in np.ndenumerate(rank_h):
        params_h[idx] = spring_parameters(r, table)
    for idx, r in np.ndenumerate(rank_v):
        params_v[idx] = spring_parameters(r, table)
    return params_h, params_v
