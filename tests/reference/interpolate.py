"""Float64 reference of kernels/interpolate.cl (choose_diagonals, interpolate_lattice).

choose_diagonals: quad (i, j) has corners n00 = (i, j), n01 = (i, j+1),
n10 = (i+1, j), n11 = (i+1, j+1).  It is split along the anti-diagonal
n01-n10 (value 1) when sum_c |c01 - c10| < sum_c |c00 - c11|, else along the
main diagonal n00-n11 (value 0).  Triangles, in order:
  main (0): t0 = (n00, n01, n11), t1 = (n00, n11, n10);
  anti (1): t0 = (n00, n01, n10), t1 = (n01, n11, n10).

interpolate_lattice, per output pixel (x, y):
* p = (x, y) clamped to the lattice frame [origin, (cols-0.5) U - 0.5] x
  [origin, (rows-0.5) U - 0.5], origin = 0.5 U - 0.5;
* home cell = floor((p - origin) / U), clamped to the quads;
* search order: the home quad, then rings 1..search_rings around it (ring r =
  quads at Chebyshev distance r), row-major within a ring; quads outside the
  lattice are skipped; triangle 0 before triangle 1;
* weights = barycentric coordinates of p; triangles with |area| < 1e-12 are
  skipped; score = min weight;
* the first triangle with score >= -1e-6 wins; if none, the best-scoring one
  (first of equals) with its weights clamped at 0 and renormalised; if every
  triangle was degenerate, the home quad's n00 colour;
* value = sum of weights * corner colours, stored like store_value: uint8
  round-half-even(v * 255) saturated, uint16 likewise with 65535, float as is.
"""

from __future__ import annotations

import numpy as np

FOUND_EPS = 1e-6


def choose_diagonals(colour: np.ndarray) -> np.ndarray:
    colour = np.asarray(colour, np.float64)
    if colour.ndim == 2:
        colour = colour[:, :, None]
    rows, cols, _ = colour.shape
    out = np.zeros((rows - 1, cols - 1), np.uint8)
    for i in range(rows - 1):
        for j in range(cols - 1):
            main = np.abs(colour[i, j] - colour[i + 1, j + 1]).sum()
            anti = np.abs(colour[i, j + 1] - colour[i + 1, j]).sum()
            out[i, j] = 1 if anti < main else 0
    return out


def quad_triangles(diagonal: int):
    """Corner offsets ((di, dj) x 3) of triangles 0 and 1 of a quad."""
    if diagonal:
        return (((0, 0), (0, 1), (1, 0)), ((0, 1), (1, 1), (1, 0)))
    return (((0, 0), (0, 1), (1, 1)), ((0, 0), (1, 1), (1, 0)))


def ring_offsets(search_rings: int):
    """(dr, dc) of the quads in search order, rings 0..search_rings."""
    out = []
    for ring in range(search_rings + 1):
        for dr in range(-ring, ring + 1):
            for dc in range(-ring, ring + 1):
                if max(abs(dr), abs(dc)) == ring:
                    out.append((dr, dc))
    return out


def store(values: np.ndarray, out_dtype) -> np.ndarray:
    out_dtype = np.dtype(out_dtype)
    if out_dtype == np.uint8:
        return np.clip(np.rint(values * 255.0), 0, 255).astype(np.uint8)
    if out_dtype == np.uint16:
        return np.clip(np.rint(values * 65535.0), 0, 65535).astype(np.uint16)
    return values.astype(out_dtype)


def frame_points(rows, cols, out_rows, out_cols, spacing):
    """Clamped sample point p and home cell of every output pixel."""
    origin = 0.5 * spacing - 0.5
    x = np.clip(np.arange(out_cols, dtype=np.float64), origin, (cols - 0.5) * spacing - 0.5)
    y = np.clip(np.arange(out_rows, dtype=np.float64), origin, (rows - 0.5) * spacing - 0.5)
    px, py = np.meshgrid(x, y)
    home_c = np.clip(np.floor((px - origin) / spacing).astype(int), 0, cols - 2)
    home_r = np.clip(np.floor((py - origin) / spacing).astype(int), 0, rows - 2)
    return px, py, home_r, home_c


def interpolate_lattice(position, colour, diagonal, spacing, search_rings,
                        out_dtype=np.float32, return_details=False):
    """Reference output (rows*U, cols*U, channels) in `out_dtype`.

    With return_details, also a dict holding the float64 `values`, the
    `chosen` candidate and `found` per pixel, and what `plausible_values`
    needs to list the other triangles a float32 kernel may legitimately pick
    where a decision sits within float32 noise of a threshold.
    """
    position = np.asarray(position, np.float64)
    colour = np.asarray(colour, np.float64)
    if colour.ndim == 2:
        colour = colour[:, :, None]
    rows, cols, channels = colour.shape
    diagonal = np.asarray(diagonal).reshape(rows - 1, cols - 1)
    out_rows, out_cols = rows * spacing, cols * spacing
    px, py, home_r, home_c = frame_points(rows, cols, out_rows, out_cols, spacing)
    px, py, home_r, home_c = (a.ravel() for a in (px, py, home_r, home_c))
    npix = px.size

    # Candidates in search order: (quad offset, triangle index).
    cands = [(dr, dc, t) for dr, dc in ring_offsets(search_rings) for t in (0, 1)]
    k = len(cands)
    score = np.full((npix, k), -np.inf)
    valid = np.zeros((npix, k), bool)
    area_abs = np.full((npix, k), np.inf)
    weights = np.zeros((npix, k, 3))
    nodes = np.zeros((npix, k, 3, 2), int)       # (row, col) of each corner
    for n, (dr, dc, t) in enumerate(cands):
        r = home_r + dr
        c = home_c + dc
        inside = (r >= 0) & (r < rows - 1) & (c >= 0) & (c < cols - 1)
        rr, cc = np.where(inside, r, 0), np.where(inside, c, 0)
        diag = diagonal[rr, cc]
        corners = np.zeros((npix, 3, 2), int)
        for d in (0, 1):
            sel = diag == d
            for v, (di, dj) in enumerate(quad_triangles(d)[t]):
                corners[sel, v, 0] = rr[sel] + di
                corners[sel, v, 1] = cc[sel] + dj
        nodes[:, n] = corners
        a = position[corners[:, 0, 0], corners[:, 0, 1]]
        b = position[corners[:, 1, 0], corners[:, 1, 1]]
        cpos = position[corners[:, 2, 0], corners[:, 2, 1]]
        ab, ac = b - a, cpos - a
        ap = np.stack([px, py], axis=1) - a
        area = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
        ok = inside & (np.abs(area) >= 1e-12)
        safe = np.where(ok, area, 1.0)
        wb = (ap[:, 0] * ac[:, 1] - ap[:, 1] * ac[:, 0]) / safe
        wc = (ab[:, 0] * ap[:, 1] - ab[:, 1] * ap[:, 0]) / safe
        w = np.stack([1.0 - wb - wc, wb, wc], axis=1)
        weights[:, n] = w
        valid[:, n] = ok
        score[:, n] = np.where(ok, w.min(axis=1), -np.inf)
        area_abs[:, n] = np.where(inside, np.abs(area), np.inf)

    contains = valid & (score >= -FOUND_EPS)
    found = contains.any(axis=1)
    first = np.argmax(contains, axis=1)
    best = np.argmax(score, axis=1)                      # first of equals
    any_valid = valid.any(axis=1)
    chosen = np.where(found, first, best)
    idx = np.arange(npix)
    w = weights[idx, chosen].copy()
    fallback = ~found & any_valid
    if fallback.any():
        wf = np.maximum(w[fallback], 0.0)
        w[fallback] = wf / wf.sum(axis=1, keepdims=True)
    corner = nodes[idx, chosen]                          # (npix, 3, 2)
    degenerate = ~any_valid
    w[degenerate] = (1.0, 0.0, 0.0)
    corner[degenerate] = np.stack([home_r, home_c], axis=1)[degenerate][:, None, :]
    vals = np.zeros((npix, channels))
    for v in range(3):
        vals += w[:, v:v + 1] * colour[corner[:, v, 0], corner[:, v, 1]]
    values = vals.reshape(out_rows, out_cols, channels)
    result = store(values, out_dtype)
    if not return_details:
        return result

    # Decisions within float32 noise of a threshold.  A score within NOISE of
    # -1e-6 may fall on either side in float32, so every such candidate up to
    # the first robustly containing one is a plausible winner; with no robust
    # container, the fallback (best score, or any score within NOISE of it) is
    # plausible too.
    noise = 1e-4
    near = valid & (np.abs(score + FOUND_EPS) < noise)
    robust = valid & (score >= -FOUND_EPS + noise)
    has_robust = robust.any(axis=1)
    first_robust = np.where(has_robust, np.argmax(robust, axis=1), k)
    order = np.arange(k)[None, :]
    plausible = (near & (order <= first_robust[:, None])) | (order == first_robust[:, None])
    fallback_plausible = ~has_robust & any_valid
    plausible_fallback = fallback_plausible[:, None] & valid & (
        score >= score[idx, best][:, None] - noise)
    details = dict(
        values=values, found=found.reshape(out_rows, out_cols),
        chosen=chosen.reshape(out_rows, out_cols),
        plausible=plausible.reshape(out_rows, out_cols, k),
        plausible_fallback=plausible_fallback.reshape(out_rows, out_cols, k),
        weights=weights.reshape(out_rows, out_cols, k, 3),
        nodes=nodes.reshape(out_rows, out_cols, k, 3, 2),
        colour=colour)
    return result, details


def plausible_values(details, y, x) -> np.ndarray:
    """Every float64 value pixel (y, x) may take under float32 noise, (m, channels)."""
    colour = details["colour"]
    out = [details["values"][y, x]]
    for mask, clamp in ((details["plausible"][y, x], False),
                        (details["plausible_fallback"][y, x], True)):
        for n in np.flatnonzero(mask):
            w = details["weights"][y, x, n]
            if clamp:
                w = np.maximum(w, 0.0)
                w = w / w.sum()
            corners = details["nodes"][y, x, n]
            out.append(sum(w[v] * colour[corners[v, 0], corners[v, 1]] for v in range(3)))
    return np.array(out)
