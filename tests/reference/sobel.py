"""Float64 reference of kernels/sobel.cl (sobel_gradient).

Spec (kernel header and thesis Eq. 4.1-4.2):

* Borders replicate the edge pixel.
* Per channel, Gx = (right column) - (left column) with weights 1, 2, 1
  (top to bottom) and Gy = (bottom row) - (top row) with weights 1, 2, 1.
* One channel: the gradient is (Gx, Gy) itself.
* Several channels: Di Zenzo structure tensor S = sum_c g_c g_c^T.  The
  gradient is sqrt(lambda_max) * u, u the unit principal eigenvector, signed so
  that dot(u, sum_c g_c) >= 0.  Fallbacks: if the eigenvector is undefined
  (isotropic or empty tensor) u is the normalised summed response; if that is
  zero too, u = (1, 0).
"""

from __future__ import annotations

import numpy as np


def per_channel_sobel(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Gx, Gy) per channel, each of shape (rows, cols, channels), float64."""
    image = np.asarray(image, np.float64)
    if image.ndim == 2:
        image = image[:, :, None]
    rows, cols, _ = image.shape
    padded = np.pad(image, ((1, 1), (1, 1), (0, 0)), mode="edge")

    def at(dr, dc):
        # Pixel (row + dr, col + dc) for every (row, col), edge-replicated.
        return padded[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]

    weights = {-1: 1.0, 0: 2.0, 1: 1.0}
    gx = np.zeros(image.shape)
    gy = np.zeros(image.shape)
    for d, w in weights.items():
        gx += w * (at(d, 1) - at(d, -1))   # right column minus left column
        gy += w * (at(1, d) - at(-1, d))   # bottom row minus top row
    return gx, gy


def sobel_gradient(image: np.ndarray) -> np.ndarray:
    """Reference gradient, shape (rows, cols, 2) float64, (x, y) per pixel."""
    gx, gy = per_channel_sobel(image)
    rows, cols, channels = gx.shape
    out = np.zeros((rows, cols, 2))
    if channels == 1:
        out[..., 0] = gx[..., 0]
        out[..., 1] = gy[..., 0]
        return out
    for r in range(rows):
        for c in range(cols):
            g = np.stack([gx[r, c], gy[r, c]], axis=1)      # (channels, 2)
            tensor = g.T @ g
            summed = g.sum(axis=0)
            values, vectors = np.linalg.eigh(tensor)        # ascending
            lam = max(values[1], 0.0)
            if values[1] - values[0] > 1e-12 * max(1.0, abs(values[1])):
                u = vectors[:, 1]
            else:
                # Isotropic or empty: no principal direction.
                n = np.hypot(*summed)
                u = summed / n if n > 1e-20 else np.array([1.0, 0.0])
            if np.dot(u, summed) < 0:
                u = -u
            out[r, c] = np.sqrt(lam) * u
    return out


def sign_margin(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Conditioning of the multichannel answer, per pixel.

    Returns (sign_ratio, gap_ratio): sign_ratio = |dot(u, sum g)| / |sum g|
    (near 0: the sign of the eigenvector is ambiguous) and
    gap_ratio = (lambda_max - lambda_min) / lambda_max (near 0: the principal
    direction is ill defined).  Both are 1.0 where the tensor is 0.
    """
    gx, gy = per_channel_sobel(image)
    rows, cols, _ = gx.shape
    sign_ratio = np.ones((rows, cols))
    gap_ratio = np.ones((rows, cols))
    for r in range(rows):
        for c in range(cols):
            g = np.stack([gx[r, c], gy[r, c]], axis=1)
            tensor = g.T @ g
            summed = g.sum(axis=0)
            values, vectors = np.linalg.eigh(tensor)
            if values[1] <= 0:
                continue
            gap_ratio[r, c] = (values[1] - values[0]) / values[1]
            n = np.hypot(*summed)
            sign_ratio[r, c] = abs(np.dot(vectors[:, 1], summed)) / n if n > 0 else 0.0
    return sign_ratio, gap_ratio
