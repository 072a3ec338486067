"""Float64 reference of kernels/subpixel.cl (edge_anchors) and of the anchor term
that kernels/forces.cl's relax_step adds.

* crossing of the spring from node (i, j) along axis (0, 1) (horizontal) or
  (1, 0) (vertical): L = c(node - axis), H = c(node + 2 axis), D = H - L;
  fa, fb = ((c_a - L) . D, (c_b - L) . D) / |D|^2.  No estimate when the
  window leaves the lattice, |D| < min_contrast (or 0), fa or fb outside
  [-0.25, 1.25], or fa > fb + 0.25.  Else t = 1.5 - clip(fa) - clip(fb)
  (clip to [0, 1]), in node units from node a.
* per node, over its incident elected springs with a crossing, in the order
  left, right, up, down: n = (tangent.y, -tangent.x), flipped so that its
  component along the axis is >= 0, or the axis itself where that component
  is 0; T = home_a + t U axis; level = n.T - gap (the node is the spring's
  first end a) or + gap (end b).  A = k/m sum n n^T, b = k/m sum n level
  (m the number of such springs); anchor = (A.xx, A.xy, A.yy, b.x, b.y, 0, 0, 0).
* anchor force on a node at p: b - A p.
"""

from __future__ import annotations

import numpy as np


def crossing(colour, i, j, vertical, min_contrast):
    """(t or None, margin): margin is the smallest distance of a gate from its
    threshold (to skip cases float32 may decide differently)."""
    colour = np.asarray(colour, np.float64)
    rows, cols = colour.shape[:2]
    di, dj = (1, 0) if vertical else (0, 1)
    i0, j0, i3, j3 = i - di, j - dj, i + 2 * di, j + 2 * dj
    if i0 < 0 or j0 < 0 or i3 >= rows or j3 >= cols:
        return None, np.inf
    low = colour[i0, j0]
    d = colour[i3, j3] - low
    dd = float(d @ d)
    margin = abs(dd - min_contrast ** 2)
    if dd < min_contrast ** 2 or dd <= 0:
        return None, margin
    fa = float((colour[i, j] - low) @ d) / dd
    fb = float((colour[i + di, j + dj] - low) @ d) / dd
    margin = min(margin, abs(fa + 0.25), abs(fa - 1.25), abs(fb + 0.25), abs(fb - 1.25),
                 abs(fa - fb - 0.25))
    if not (-0.25 <= fa <= 1.25 and -0.25 <= fb <= 1.25 and fa <= fb + 0.25):
        return None, margin
    return 1.5 - min(max(fa, 0.0), 1.0) - min(max(fb, 0.0), 1.0), margin


def edge_anchors(colour, elected_h, elected_v, tangent_h, tangent_v, spacing, gap,
                 stiffness, min_contrast):
    """(anchor (rows, cols, 8), margin (rows, cols)) in float64."""
    colour = np.asarray(colour, np.float64)
    rows, cols = colour.shape[:2]
    anchor = np.zeros((rows, cols, 8))
    margin = np.full((rows, cols), np.inf)
    for i in range(rows):
        for j in range(cols):
            # (first node of the spring, vertical, this node is end b)
            incident = [((i, j - 1), 0, True), ((i, j), 0, False),
                        ((i - 1, j), 1, True), ((i, j), 1, False)]
            a_sum = np.zeros((2, 2))
            b_sum = np.zeros(2)
            count = 0
            for (si, sj), vertical, second in incident:
                if si < 0 or sj < 0 or (si + 1 >= rows if vertical else sj + 1 >= cols):
                    continue
                elected = elected_v[si, sj] if vertical else elected_h[si, sj]
                if not elected:
                    continue
                t, m = crossing(colour, si, sj, vertical, min_contrast)
                margin[i, j] = min(margin[i, j], m)
                if t is None:
                    continue
                tangent = np.asarray(tangent_v[si, sj] if vertical else tangent_h[si, sj],
                                     np.float64)
                n = np.array([tangent[1], -tangent[0]])
                along = n[1] if vertical else n[0]
                if along < 0:
                    n = -n
                if along == 0:
                    n = np.array([0.0, 1.0]) if vertical else np.array([1.0, 0.0])
                home = np.array([(sj + 0.5) * spacing - 0.5, (si + 0.5) * spacing - 0.5])
                cross = home + t * spacing * (np.array([0.0, 1.0]) if vertical
                                              else np.array([1.0, 0.0]))
                level = float(n @ cross) + (gap if second else -gap)
                a_sum += np.outer(n, n)
                b_sum += n * level
                count += 1
            if count:
                w = stiffness / count
                anchor[i, j, :5] = (w * a_sum[0, 0], w * a_sum[0, 1], w * a_sum[1, 1],
                                    w * b_sum[0], w * b_sum[1])
    return anchor, margin


def anchor_force(anchor, position):
    """b - A p per node, (rows, cols, 2)."""
    anchor = np.asarray(anchor, np.float64)
    p = np.asarray(position, np.float64)
    return np.stack([anchor[..., 3] - (anchor[..., 0] * p[..., 0] + anchor[..., 1] * p[..., 1]),
                     anchor[..., 4] - (anchor[..., 1] * p[..., 0] + anchor[..., 2] * p[..., 1])],
                    axis=-1)
