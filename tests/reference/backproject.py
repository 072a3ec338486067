"""Float64 references of kernels/backproject.cl and of interpolate.cl's
-DBACKPROJECT store (the output-level back-projection, issue 6).

* residual_target: t = source - mean of the node's sub x sub block of `render`,
  soft-thresholded by `shrink` in the first `shrunk` channels.
* residual_steps: R = 0, then `rounds` times R <- R + t - K R, K the separable
  3-tap filter (w, 1 - 2w, w) with edge replication, along rows then columns,
  w = mean over k = 0..U-1 of max(0, 1/2 - (k + 1/2)/U).
* local_range: per channel min and max of the 3x3 neighbourhood (edge
  replication), widened by slack (hi - lo) each side, kept within bounds
  (per channel the image's minimum and maximum).
* back_project: out(Y, X) = clip(plain(Y, X) + bilinear(R)(y, x), lo, hi of
  input pixel (Y // U, X // U)), (y, x) = ((Y + 0.5)/U - 0.5, (X + 0.5)/U -
  0.5) clamped to [0, rows - 1] x [0, cols - 1]; focused, plus times
  m(Y, X), the bilinear sample of the focus weights (a plane of S x S per
  input pixel) at ((Y + 0.5) S/U - 0.5, (X + 0.5) S/U - 0.5), clamped.

The focus (S = sub pixels per input pixel of the render):
* focus_weights: v = the render's channel mean; g = |(v(x+1) - v(x-1)) / 2,
  (v(y+1) - v(y-1)) / 2| (edge replication); G = g's S x S block means;
  m = (g + floor / S) / (bilinear(G) + floor / S), bilinear(G) sampled at
  ((y + 0.5)/S - 0.5, (x + 0.5)/S - 0.5) clamped to the input.
* focus_operator: (A R)_i = mean over block i's sub-pixels s of m(s)
  bilinear(R)(s), bilinear(R) sampled as G is.
* focus_steps: R = 0, then `rounds` times R <- R + t - A R.
"""

from __future__ import annotations

import numpy as np


def side_weight(spacing: int) -> float:
    t = (np.arange(spacing) + 0.5) / spacing - 0.5
    return float(np.mean(np.maximum(0.0, -t)))


def residual_target(source, render, sub, shrink=0.0, shrunk=None):
    source = np.asarray(source, np.float64)
    rows, cols, channels = source.shape
    blocks = np.asarray(render, np.float64).reshape(rows, sub, cols, sub, channels)
    target = source - blocks.mean(axis=(1, 3))
    shrunk = channels if shrunk is None else shrunk
    for c in range(shrunk):
        t = target[..., c]
        target[..., c] = np.sign(t) * np.maximum(np.abs(t) - shrink, 0.0)
    return target


def block_operator(values, spacing):
    w = side_weight(spacing)
    values = np.asarray(values, np.float64)
    out = values
    for axis in (1, 0):
        padded = np.concatenate([np.take(out, [0], axis), out, np.take(out, [-1], axis)], axis)
        n = out.shape[axis]
        before = np.take(padded, np.arange(n), axis)
        after = np.take(padded, np.arange(2, n + 2), axis)
        out = (1.0 - 2.0 * w) * out + w * (before + after)
    return out


def residual_steps(target, spacing, rounds):
    target = np.asarray(target, np.float64)
    r = np.zeros_like(target)
    for _ in range(rounds):
        r = r + (target - block_operator(r, spacing))
    return r


def local_range(source, slack, bounds):
    source = np.asarray(source, np.float64)
    rows, cols = source.shape[:2]
    padded = np.pad(source, ((1, 1), (1, 1), (0, 0)), mode="edge")
    windows = [padded[a:a + rows, b:b + cols] for a in range(3) for b in range(3)]
    lo, hi = np.min(windows, axis=0), np.max(windows, axis=0)
    widen = slack * (hi - lo)
    bounds = np.asarray(bounds, np.float64)
    return np.maximum(lo - widen, bounds[0]), np.minimum(hi + widen, bounds[1])


def bilinear(values, fy, fx):
    """`values` (rows, cols[, channels]) sampled at the clamped coordinates fy x fx."""
    values = np.asarray(values, np.float64)
    rows, cols = values.shape[:2]
    fy, fx = np.clip(fy, 0, rows - 1), np.clip(fx, 0, cols - 1)
    i0, j0 = fy.astype(int), fx.astype(int)
    i1, j1 = np.minimum(i0 + 1, rows - 1), np.minimum(j0 + 1, cols - 1)
    extra = (None,) * (values.ndim - 2)
    wy, wx = (fy - i0)[(slice(None), None) + extra], (fx - j0)[(None, slice(None)) + extra]
    top = values[i0][:, j0] * (1 - wx) + values[i0][:, j1] * wx
    bottom = values[i1][:, j0] * (1 - wx) + values[i1][:, j1] * wx
    return top * (1 - wy) + bottom * wy


def plane_coordinates(n, per_input):
    """Input coordinates of the n pixels of a plane of `per_input` per input pixel."""
    return (np.arange(n) + 0.5) / per_input - 0.5


def focus_weights(render, rows, cols, sub, floor):
    v = np.asarray(render, np.float64).mean(axis=2)
    padded = np.pad(v, 1, mode="edge")
    gx = (padded[1:-1, 2:] - padded[1:-1, :-2]) / 2
    gy = (padded[2:, 1:-1] - padded[:-2, 1:-1]) / 2
    g = np.hypot(gx, gy)
    blocks = g.reshape(rows, sub, cols, sub).mean(axis=(1, 3))
    mean = bilinear(blocks, plane_coordinates(rows * sub, sub), plane_coordinates(cols * sub, sub))
    return (g + floor / sub) / (mean + floor / sub)


def focus_operator(values, weights, sub):
    values = np.asarray(values, np.float64)
    rows, cols, channels = values.shape
    spread = bilinear(values, plane_coordinates(rows * sub, sub),
                      plane_coordinates(cols * sub, sub)) * np.asarray(weights)[:, :, None]
    return spread.reshape(rows, sub, cols, sub, channels).mean(axis=(1, 3))


def focus_steps(target, weights, sub, rounds):
    target = np.asarray(target, np.float64)
    r = np.zeros_like(target)
    for _ in range(rounds):
        r = r + (target - focus_operator(r, weights, sub))
    return r


def back_project(plain, residual, lo, hi, spacing, focus=None):
    plain = np.asarray(plain, np.float64)
    residual = np.asarray(residual, np.float64)
    rows, cols = residual.shape[:2]
    out_rows, out_cols = plain.shape[:2]
    fy = np.clip((np.arange(out_rows) + 0.5) / spacing - 0.5, 0, rows - 1)
    fx = np.clip((np.arange(out_cols) + 0.5) / spacing - 0.5, 0, cols - 1)
    i0, j0 = fy.astype(int), fx.astype(int)
    i1, j1 = np.minimum(i0 + 1, rows - 1), np.minimum(j0 + 1, cols - 1)
    wy, wx = (fy - i0)[:, None, None], (fx - j0)[None, :, None]
    top = residual[i0][:, j0] * (1 - wx) + residual[i0][:, j1] * wx
    bottom = residual[i1][:, j0] * (1 - wx) + residual[i1][:, j1] * wx
    r = top * (1 - wy) + bottom * wy
    if focus is not None:  # (weights, S)
        weights, sub = focus
        r = r * bilinear(weights, plane_coordinates(out_rows, spacing / sub),
                         plane_coordinates(out_cols, spacing / sub))[:, :, None]
    home_r, home_c = np.arange(out_rows) // spacing, np.arange(out_cols) // spacing
    low = np.asarray(lo, np.float64)[home_r][:, home_c]
    high = np.asarray(hi, np.float64)[home_r][:, home_c]
    return np.clip(plain + r, low, high)
