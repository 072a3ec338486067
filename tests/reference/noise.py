"""Plain float64 reference of pixmig_cl.noise.noise_sigma: every 5x5 block
visited one by one (rows of blocks from the top, every `stride`-th)."""

import numpy as np

SECOND_DIFFERENCE = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], float) / 6.0


def noise_sigma(colour, alpha=False, block=5, percentile=2.0, min_blocks=36,
                correction=1.7906, stride=1, empty=2.0 ** -16 / 6, quantum=1 / 65535):
    colour = np.asarray(colour, np.float64)
    rows, cols, channels = colour.shape
    colour_channels = channels - 1 if alpha else channels
    # Clipped: at or beyond 0 / 1, or at the picture's own extremes (over its colour
    # channels) beyond them.
    low = [min(0.0, colour[..., :colour_channels].min())] * colour_channels
    high = [max(1.0, colour[..., :colour_channels].max())] * colour_channels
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
                total, zeros = 0.0, 0
                for i in range(block):
                    for j in range(block):
                        r = np.sum(window[i:i + 3, j:j + 3, c] * SECOND_DIFFERENCE)
                        total += r * r
                        zeros += abs(r) < empty
                if 2 * zeros <= block * block:   # mostly constant or linear: no information
                    means.append(total / block ** 2)
        if len(means) < min_blocks:
            sigmas.append(0.0)
        else:
            sigmas.append(np.sqrt(np.percentile(means, percentile)) * correction)
    sigma = float(np.median(sigmas)) if sigmas else 0.0
    return sigma if sigma >= quantum else 0.0
