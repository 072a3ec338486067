"""Float64 reference of kernels/geodesic.cl and of pixmig_cl.geodesic.

One pass (thesis §3.2.1, Eq. 3.1): for each centre pixel 0 of the centre plane
(U times the sample plane; U = 1 and the same image for a plain pass), the
seed is the sample nearest to X(0) = ((x + 0.5) / U - 0.5, (y + 0.5) / U - 0.5)
(round half up).  Dijkstra over the sample plane's 4-neighbours: the seed
costs 0, reaching h from mask pixel g costs

    cost(g) + (||I(h) - I(0)|| + gamma ||I(h) - I(g)||)

(Euclidean over channels), a candidate's cost is lowered when reached more
cheaply (strictly) before it is popped, and heapq pops the smallest
(cost, row-major index) into the mask.  After `mask` pops, or when no
candidate is left, the output is the mask's mean colour.

Bound (as the kernel): only pixels within Chebyshev radius
radius(mask) = min(mask - 1, max(4, ceil(1.5 sqrt(mask))) + 2) of the seed
are ever candidates.

Pipeline: Keys bicubic upsampling, then the pass cross (samples are the
original) or plain on the bicubic image.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from . import resample as resample_ref


def radius(mask):
    return max(0, min(mask - 1, max(4, math.ceil(1.5 * math.sqrt(mask))) + 2))


def geodesic_pass(samples, centres, scale, mask, gamma=1.0, return_masks=False):
    samples = np.asarray(samples, np.float64)
    centres = np.asarray(centres, np.float64)
    s_rows, s_cols, channels = samples.shape
    c_rows, c_cols = centres.shape[:2]
    assert (c_rows, c_cols) == (s_rows * scale, s_cols * scale)
    flat = samples.reshape(-1, channels)
    out = np.empty((c_rows, c_cols, channels))
    masks = {}
    rad = radius(mask)
    for y in range(c_rows):
        nr = min(int(np.floor((y + 0.5) / scale)), s_rows - 1)
        for x in range(c_cols):
            nc = min(int(np.floor((x + 0.5) / scale)), s_cols - 1)
            centre = centres[y, x]
            seed = nr * s_cols + nc
            best = {seed: 0.0}
            done = []
            done_set = set()
            heap = [(0.0, seed)]
            while heap and len(done) < mask:
                cost, g = heapq.heappop(heap)
                if g in done_set or cost != best[g]:
                    continue
                done.append(g)
                done_set.add(g)
                gr, gc = divmod(g, s_cols)
                for hr, hc in ((gr - 1, gc), (gr, gc - 1), (gr, gc + 1), (gr + 1, gc)):
                    if not (0 <= hr < s_rows and 0 <= hc < s_cols):
                        continue
                    if abs(hr - nr) > rad or abs(hc - nc) > rad:
                        continue
                    h = hr * s_cols + hc
                    if h in done_set:
                        continue
                    d0 = np.sqrt(((flat[h] - centre) ** 2).sum())
                    dg = np.sqrt(((flat[h] - flat[g]) ** 2).sum())
                    reach = cost + (d0 + gamma * dg)
                    if h not in best or reach < best[h]:
                        best[h] = reach
                        heapq.heappush(heap, (reach, h))
            out[y, x] = flat[done].mean(axis=0)
            if return_masks:
                masks[y, x] = done
    return (out, masks) if return_masks else out


def geodesic(image, scale, *, mask=25, gamma=1.0, cross=True):
    """The pipeline on a float image (rows, cols, channels); float64 result."""
    colour = np.asarray(image, np.float64)
    big = resample_ref.resample_float(colour, scale, "bicubic")
    if cross:
        return geodesic_pass(colour, big, scale, mask, gamma)
    return geodesic_pass(big, big, 1, mask, gamma)
