"""Float64 reference of kernels/freedom.cl (the per-node pull towards home).

For node (i, j), over the (2 r + 1)^2 input pixels (i + di, j + dj), |di|,
|dj| <= r, with rows and columns clamped to the image:

* range = max over channels of (max - min) of the colour;
* J = sum of (gx^2, gx gy, gy^2), where gx and gy are central differences of
  the channel sum S at that window pixel, S read with clamped indices:
  gx = S(r, k + 1) - S(r, k - 1), gy = S(r + 1, k) - S(r - 1, k);
* coherence = ((Jxx - Jyy)^2 + 4 Jxy^2) / (Jxx + Jyy)^2, 0 where Jxx + Jyy = 0;
* freedom = min(1, range / full_contrast) * clamp((coherence - low) / (high - low), 0, 1);
* pull = strength * (1 - freedom).
"""

from __future__ import annotations

import numpy as np


def home_pull(colour, strength: float, radius: int, full_contrast: float,
              coherence_low: float, coherence_high: float, return_parts: bool = False):
    """Pull per node, float64 (rows, cols); with `return_parts`, also the
    window's range, coherence and tensor trace Jxx + Jyy per node."""
    colour = np.asarray(colour, np.float64)
    if colour.ndim == 2:
        colour = colour[:, :, None]
    rows, cols, channels = colour.shape
    total = colour.sum(axis=2)

    def s(r, k):
        return total[min(max(r, 0), rows - 1), min(max(k, 0), cols - 1)]

    pull = np.empty((rows, cols))
    contrast_map = np.empty((rows, cols))
    coherence_map = np.empty((rows, cols))
    trace_map = np.empty((rows, cols))
    for i in range(rows):
        for j in range(cols):
            lo = np.full(channels, np.inf)
            hi = np.full(channels, -np.inf)
            jxx = jxy = jyy = 0.0
            for di in range(-radius, radius + 1):
                for dj in range(-radius, radius + 1):
                    r = min(max(i + di, 0), rows - 1)
                    k = min(max(j + dj, 0), cols - 1)
                    lo = np.minimum(lo, colour[r, k])
                    hi = np.maximum(hi, colour[r, k])
                    gx = s(r, k + 1) - s(r, k - 1)
                    gy = s(r + 1, k) - s(r - 1, k)
                    jxx += gx * gx
                    jxy += gx * gy
                    jyy += gy * gy
            contrast = float((hi - lo).max())
            trace = jxx + jyy
            coherence = ((jxx - jyy) ** 2 + 4 * jxy * jxy) / trace ** 2 if trace > 0 else 0.0
            ramp = min(max((coherence - coherence_low) / (coherence_high - coherence_low), 0.0), 1.0)
            freedom = min(1.0, contrast / full_contrast) * ramp
            pull[i, j] = strength * (1.0 - freedom)
            contrast_map[i, j], coherence_map[i, j], trace_map[i, j] = contrast, coherence, trace
    if return_parts:
        return pull, contrast_map, coherence_map, trace_map
    return pull
