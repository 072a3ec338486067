"""Float64 references for the warp's kernels (springs.cl region_springs,
smoothing.cl cross_bilateral) and its parameter draw (Eq. 5.2-5.3)."""

import numpy as np


def region_parameters(labels, seed, rest_min, rest_spread, alpha, strength):
    """Eq. 5.2 and 5.3 per region, drawn in label order."""
    count = int(labels.max()) + 1
    r = np.random.default_rng(seed).uniform(-1.0, 1.0, count)
    rest = np.empty(count)
    stiffness = np.empty(count)
    for region in range(count):
        x0 = rest_min + rest_spread + rest_spread * abs(r[region]) ** alpha * np.sign(r[region])
        rest[region] = x0
        stiffness[region] = strength * abs(x0 - (rest_min + rest_spread))
    return rest, stiffness


def region_springs(region_map, damping):
    """(rest, stiffness, damping, 0) of every spring: the mean of its ends."""
    rows, cols, _ = region_map.shape
    params_h = np.zeros((rows, cols - 1, 4))
    params_v = np.zeros((rows - 1, cols, 4))
    for i in range(rows):
        for j in range(cols):
            if j + 1 < cols:
                params_h[i, j, :2] = 0.5 * (region_map[i, j] + region_map[i, j + 1])
                params_h[i, j, 2] = damping
            if i + 1 < rows:
                params_v[i, j, :2] = 0.5 * (region_map[i, j] + region_map[i + 1, j])
                params_v[i, j, 2] = damping
    return params_h, params_v


def cross_bilateral(values, guide, radius, stride, sigma_spatial, sigma_range):
    """Gaussian-weighted mean of `values` over taps on a `stride` grid."""
    rows, cols, _ = values.shape
    out = np.zeros_like(values, dtype=np.float64)
    offsets = range(-radius, radius + 1, stride)
    for i in range(rows):
        for j in range(cols):
            total, weight = np.zeros(2), 0.0
            for di in offsets:
                for dj in offsets:
                    r, c = i + di, j + dj
                    if not (0 <= r < rows and 0 <= c < cols):
                        continue
                    d2 = np.sum((guide[r, c].astype(np.float64) - guide[i, j]) ** 2)
                    w = np.exp(-(di * di + dj * dj) / (2 * sigma_spatial ** 2)
                               - d2 / (2 * sigma_range ** 2))
                    total += w * values[r, c]
                    weight += w
            out[i, j] = total / weight
    return out


def smooth_displacement(position, spacing, passes):
    """forces.cl smooth_displacement: per round, [1 2 1] / 4 along rows then columns
    over position - home (edge node repeated), frame nodes' normal coordinate at home."""
    position = np.asarray(position, np.float64)
    rows, cols, _ = position.shape
    home = np.empty_like(position)
    home[..., 0] = (np.arange(cols)[None, :] + 0.5) * spacing - 0.5
    home[..., 1] = (np.arange(rows)[:, None] + 0.5) * spacing - 0.5
    moved = position - home
    for _ in range(passes):
        for axis in (1, 0):
            n = moved.shape[axis]
            before = np.take(moved, np.maximum(np.arange(n) - 1, 0), axis=axis)
            after = np.take(moved, np.minimum(np.arange(n) + 1, n - 1), axis=axis)
            moved = 0.25 * before + 0.5 * moved + 0.25 * after
            moved[:, [0, -1], 0] = 0.0
            moved[[0, -1], :, 1] = 0.0
    return home + moved
