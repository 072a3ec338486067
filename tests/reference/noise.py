"""Plain float64 reference of pixmig_cl.noise.noise_sigma, rule by rule:
constant border rows and columns dropped; a drawn picture (few colours, sparse
in their range) reads 0; every 5x5 block visited one by one (rows of blocks
from the top, every `stride`-th); per channel, blocks clipped in it and
non-opaque ones left out;
constant blocks and the blocks beside them left out where no colour is a
plain ground and half the blocks are left; the 2nd percentile, per channel."""

from collections import Counter

import numpy as np

SECOND_DIFFERENCE = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], float) / 6.0


def _sample(colour, channels, pixels):
    flat = colour.reshape(-1, colour.shape[2])
    return flat[::max(1, flat.shape[0] // pixels), :channels]


def noise_sigma(colour, alpha=False, block=5, percentile=2.0, min_blocks=100,
                correction=1.7906, stride=1, quantum=1 / 65535, drawn_colours=64,
                counted=1 << 18, plain_ground=0.25, no_difference=2.0 ** -16 / 6):
    colour = np.asarray(colour, np.float32).astype(np.float64)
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
    # Drawn: few colours, fewer than half the 8-bit levels of the widest span.
    small = Counter(map(tuple, _sample(colour, colour_channels, 4096)))
    if len(small) <= drawn_colours:
        sample = _sample(colour, colour_channels, counted)
        count = len(Counter(map(tuple, sample)))
        span = (sample.max(axis=0) - sample.min(axis=0)).max() * 255
        if count <= drawn_colours and count < span / 2:
            return 0.0
    block_rows, block_cols = (rows - 2) // block, (cols - 2) // block
    if block_rows < 1 or block_cols < 1:
        return 0.0
    read_rows = list(range(0, block_rows, stride))
    # Clip levels from the opaque pixels of the blocks read.
    pixels = [colour[r * block + i, :block_cols * block + 2]
              for r in read_rows for i in range(block + 2)]
    pixels = np.concatenate(pixels)
    opaque = pixels[:, -1] >= 1 if alpha else np.ones(len(pixels), bool)
    if not opaque.any():
        return 0.0
    low = min(0.0, pixels[opaque][:, :colour_channels].min())
    high = max(1.0, pixels[opaque][:, :colour_channels].max())
    # Per block and colour channel: usable (no pixel clipped in that channel, none
    # transparent), and the mean of r^2.
    usable = np.zeros((colour_channels, len(read_rows), block_cols), bool)
    means = np.zeros((colour_channels, len(read_rows), block_cols))
    for n, block_row in enumerate(read_rows):
        for block_col in range(block_cols):
            r0, c0 = block_row * block, block_col * block
            window = colour[r0:r0 + block + 2, c0:c0 + block + 2]
            for c in range(colour_channels):
                usable[c, n, block_col] = not (
                    (alpha and (window[..., -1] < 1).any())
                    or ((window[..., c] <= low) | (window[..., c] >= high)).any())
                total = 0.0
                for i in range(block):
                    for j in range(block):
                        r = np.sum(window[i:i + 3, j:j + 3, c] * SECOND_DIFFERENCE)
                        total += r * r
                means[c, n, block_col] = total / block ** 2
    constant = (means < no_difference ** 2).all(axis=0) & usable.any(axis=0)
    counts = Counter(map(tuple, _sample(colour, colour_channels, counted)))
    ground = max(counts.values()) > plain_ground * sum(counts.values())
    if constant.any() and not ground:
        beside = np.zeros_like(constant)
        for n in range(constant.shape[0]):
            for m in range(constant.shape[1]):
                beside[n, m] = constant[max(n - 1, 0):n + 2, max(m - 1, 0):m + 2].any()
        if 2 * (usable & ~beside).sum() >= usable.sum():
            usable &= ~beside
    sigmas = []
    for c in range(colour_channels):
        values = means[c][usable[c]]
        if len(values) >= min_blocks:   # too few: the channel is not read
            sigmas.append(np.sqrt(np.percentile(values, percentile)) * correction)
    sigma = float(np.median(sigmas)) if sigmas else 0.0
    return sigma if sigma >= quantum else 0.0
