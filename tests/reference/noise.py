"""Plain float64 reference of pixmig_cl.noise.noise_sigma: constant border rows
and columns dropped, then every 5x5 block visited one by one (rows of blocks
from the top, every `stride`-th)."""

import numpy as np

SECOND_DIFFERENCE = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], float) / 6.0


def noise_sigma(colour, alpha=False, block=5, percentile=2.0, min_blocks=36,
                correction=1.7906, stride=1, quantum=1 / 65535):
    colour = np.asarray(colour, np.float64)
    # Rows and columns of one colour at the borders are dropped, until none is left.
    changed = True
    while changed and min(colour.shape[:2]) > 0:
        changed = False
        for side in ("top", "bottom", "left", "right"):
            while min(colour.shape[:2]) > 0:
                line = {"top": colour[0], "bottom": colour[-1],
                        "left": colour[:, 0], "right": colour[:, -1]}[side]
                if not (line == line[0]).all():
                    break
                colour = {"top": colour[1:], "bottom": colour[:-1],
                          "left": colour[:, 1:], "right": colour[:, :-1]}[side]
                changed = True
    rows, cols, channels = colour.shape
    if rows < 3 or cols < 3:
        return 0.0
    colour_channels = channels - 1 if alpha else channels
    # Clipped: at or beyond 0 / 1, or at the picture's own extremes (over its colour
    # channels) beyond them.
    # Clip levels from the opaque pixels the blocks cover.
    covered = colour[:(rows - 2) // block * block + 2, :(cols - 2) // block * block + 2]
    opaque = covered[..., -1] >= 1 if alpha else np.ones(covered.shape[:2], bool)
    if not opaque.any():
        return 0.0
    low = [min(0.0, covered[opaque][:, :colour_channels].min())] * colour_channels
    high = [max(1.0, covered[opaque][:, :colour_channels].max())] * colour_channels
    sigmas = []
    for c in range(colour_channels):
        means = []
        for block_row in range(0, (rows - 2) // block, stride):
            for block_col in range((cols - 2) // block):
                r0, c0 = block_row * block, block_col * block
                window = colour[r0:r0 + block + 2, c0:c0 + block + 2]
                if alpha and (window[..., -1] < 1).any():
                    continue
                if any(((window[..., k] <= low[k]) | (window[..., k] >= high[k])).any()
                       for k in range(colour_channels)):
                    continue
                total = 0.0
                for i in range(block):
                    for j in range(block):
                        r = np.sum(window[i:i + 3, j:j + 3, c] * SECOND_DIFFERENCE)
                        total += r * r
                means.append(total / block ** 2)
        if len(means) < min_blocks:
            sigmas.append(0.0)
        else:
            sigmas.append(np.sqrt(np.percentile(means, percentile)) * correction)
    sigma = float(np.median(sigmas)) if sigmas else 0.0
    return sigma if sigma >= quantum else 0.0
