"""Float64 reference of kernels/resample.cl (resample_nearest, resample_rows + resample_columns).

Output pixel (x, y) of an integer upscale U samples the input at
src = ((x + 0.5) / U - 0.5, (y + 0.5) / U - 0.5); samples outside the image
replicate the edge pixel.
* nearest: the input pixel containing the output pixel's centre, (y // U, x // U);
* bilinear: tensor-product linear interpolation of the 2x2 neighbours;
* bicubic: tensor-product Keys cubic convolution (a = -0.5) of the 4x4 neighbours.
Stored like store_value: uint8 round-half-even(v * 255) saturated, uint16 with
65535, float as is.
"""

from __future__ import annotations

import numpy as np

from .interpolate import store


def keys(t: np.ndarray, a: float = -0.5) -> np.ndarray:
    t = np.abs(np.asarray(t, np.float64))
    near = (a + 2) * t**3 - (a + 3) * t**2 + 1
    far = a * t**3 - 5 * a * t**2 + 8 * a * t - 4 * a
    return np.where(t <= 1, near, np.where(t < 2, far, 0.0))


def _axis_weights(n_in: int, n_out: int, scale: int, method: str) -> np.ndarray:
    """Matrix W (n_out, n_in) with out = W @ in along one axis, edges replicated."""
    w = np.zeros((n_out, n_in))
    for x in range(n_out):
        if method == "nearest":
            w[x, min(x // scale, n_in - 1)] = 1.0
            continue
        src = (x + 0.5) / scale - 0.5
        base = int(np.floor(src))
        taps = range(base, base + 2) if method == "bilinear" else range(base - 1, base + 3)
        for k in taps:
            if method == "bilinear":
                weight = 1.0 - abs(src - k)
            else:
                weight = float(keys(src - k))
            w[x, min(max(k, 0), n_in - 1)] += weight
    return w


def resample_float(colour: np.ndarray, scale: int, method: str) -> np.ndarray:
    """Resampled image in float64, (rows*U, cols*U, channels)."""
    colour = np.asarray(colour, np.float64)
    if colour.ndim == 2:
        colour = colour[:, :, None]
    rows, cols, _ = colour.shape
    wy = _axis_weights(rows, rows * scale, scale, method)
    wx = _axis_weights(cols, cols * scale, scale, method)
    return np.einsum("yr,rcn,xc->yxn", wy, colour, wx)


def resample(colour: np.ndarray, scale: int, method: str, out_dtype=np.float32) -> np.ndarray:
    return store(resample_float(colour, scale, method), out_dtype)
