"""Float64 reference of kernels/interpolate.cl (choose_diagonals, interpolate_lattice).

choose_diagonals: quad (i, j) has corners n00 = (i, j), n01 = (i, j+1),
n10 = (i+1, j), n11 = (i+1, j+1).  It is split along the anti-diagonal
n01-n10 (value 1) when sum_c |c01 - c10| < sum_c |c00 - c11|, else along the
main diagonal n00-n11 (value 0), except at a saddle.  With
d = (c00 + c11) - (c01 + c10) and mid = c00 + c11 + c01 + c10, a colour p
lies on the main side when (4 p - mid) . d > 0 and on the anti side when it
is < 0.  The quad is a saddle when c00 and c11 lie on the main side and c01
and c10 on the anti side; then the pixels of the 4 x 4 window rows i-1..i+2,
cols j-1..j+2 (clipped to the image) on each side are counted, and the
diagonal of the side with fewer pixels is kept whole (equal counts: the
first rule).  Triangles, in order:
  main (0): t0 = (n00, n01, n11), t1 = (n00, n11, n10);
  anti (1): t0 = (n00, n01, n10), t1 = (n01, n11, n10).

interpolate_lattice, per output pixel (x, y) (the kernel header's rule):
* Ownership: a pixel centre (x, y) inside the lattice frame that lies in
  exactly one (non-degenerate) triangle of the whole lattice takes that
  triangle's barycentric colour.  (The kernel rasterises watertight, so a
  centre exactly on a shared edge belongs to one of its two triangles; both
  give the same colour there.)
* Every other pixel (no owner, contested by overlapping triangles, or in the
  half-cell band outside the frame) takes the search:
  - p = (x, y) clamped to the frame [origin, (cols-0.5) U - 0.5] x
    [origin, (rows-0.5) U - 0.5], origin = 0.5 U - 0.5;
  - home cell = floor((p - origin) / U), clamped to the quads;
  - order: the home quad, then rings 1..search_rings around it (ring r =
    quads at Chebyshev distance r), row-major within a ring; quads outside
    the lattice are skipped; triangle 0 before triangle 1;
  - weights = barycentric coordinates of p; triangles with |area| < 1e-12
    are skipped; score = min weight;
  - the first triangle with score >= -FOUND_EPS wins; if none, the
    best-scoring one (first of equals) with its weights clamped at 0 and
    renormalised; if every triangle was degenerate, the home quad's n00 colour.
* value = sum of weights * corner colours, stored like store_value: uint8
  round-half-even(v * 255) saturated, uint16 likewise with 65535, float as is.

FOUND_EPS is 1e-5, the threshold the kernel header documents.  (An earlier
kernel used 1e-6; the difference is below float32 noise at these coordinates
and the comparisons in tests/test_interpolate.py cannot tell them apart.)
"""

from __future__ import annotations

import numpy as np

FOUND_EPS = 1e-5
# Decisions whose float64 score is within NOISE of a threshold may go either
# way in float32 (weights of coordinates <= ~100 px carry ~1e-5 of error).
NOISE = 1e-4


def choose_diagonals(colour: np.ndarray, return_reliable: bool = False):
    """The diagonal of every quad; with `return_reliable`, also a mask of the
    quads none of whose decisions is within float32 rounding (1e-5 of the
    colour differences, 1e-4 of the sides) of going the other way."""
    colour = np.asarray(colour, np.float64)
    if colour.ndim == 2:
        colour = colour[:, :, None]
    rows, cols, _ = colour.shape
    out = np.zeros((rows - 1, cols - 1), np.uint8)
    reliable = np.ones((rows - 1, cols - 1), bool)
    for i in range(rows - 1):
        for j in range(cols - 1):
            c00, c01 = colour[i, j], colour[i, j + 1]
            c10, c11 = colour[i + 1, j], colour[i + 1, j + 1]
            main = np.abs(c00 - c11).sum()
            anti = np.abs(c01 - c10).sum()
            out[i, j] = 1 if anti < main else 0
            first_rule_close = abs(anti - main) <= 1e-5
            d = (c00 + c11) - (c01 + c10)
            mid = c00 + c11 + c01 + c10

            def side(p):
                return ((4 * p - mid) * d).sum()

            corners = [side(c00), side(c11), -side(c01), -side(c10)]
            saddle = all(value > 0 for value in corners)
            close = min(abs(value) for value in corners) <= 1e-4
            if saddle:
                window = colour[max(i - 1, 0):i + 3, max(j - 1, 0):j + 3].reshape(-1, len(d))
                sides = [side(p) for p in window]
                main_like = sum(value > 0 for value in sides)
                anti_like = sum(value < 0 for value in sides)
                close = close or min(abs(value) for value in sides) <= 1e-4
                if main_like != anti_like:
                    out[i, j] = 1 if anti_like < main_like else 0
                    first_rule_close = False
            reliable[i, j] = not (close or first_rule_close)
    return (out, reliable) if return_reliable else out


def fold_flags(position, diagonal, spacing):
    """Per quad, 1 within 2 d + 2 quads of a triangle whose signed area is below
    0.01 px^2 (flipped or nearly degenerate), d the farthest a node strays from
    home in cells, ceil(max(|dx|, |dy|) / spacing); all of them where a node
    leaves the frame (kernels/interpolate.cl)."""
    position = np.asarray(position, np.float64)
    rows, cols = position.shape[:2]
    home = np.stack(np.meshgrid((np.arange(cols) + 0.5) * spacing - 0.5,
                                (np.arange(rows) + 0.5) * spacing - 0.5), axis=-1)
    farthest = int(np.ceil(np.abs(position - home).max() / spacing))
    reach = 2 * farthest + 2
    (x0, y0), (x1, y1) = position[0, 0], position[-1, -1]
    x, y = position[..., 0], position[..., 1]
    framed = ((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)).all() and \
        (x[:, 0] == x0).all() and (x[:, -1] == x1).all() and \
        (y[0] == y0).all() and (y[-1] == y1).all()
    if not framed:  # off the frame (or NaN): every quad
        return np.ones((rows - 1, cols - 1), np.uint8)
    flags = np.zeros((rows - 1, cols - 1), np.uint8)
    for i in range(rows - 1):
        for j in range(cols - 1):
            for t in (0, 1):
                (ar, ac), (br, bc), (cr, cc) = triangle_corners(diagonal, i, j, t)
                a, b, c = position[ar, ac], position[br, bc], position[cr, cc]
                area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
                if area < 0.01:
                    flags[max(i - reach, 0):i + reach + 1, max(j - reach, 0):j + reach + 1] = 1
    return flags


def quad_triangles(diagonal: int):
    """Corner offsets ((di, dj) x 3) of triangles 0 and 1 of a quad."""
    if diagonal:
        return (((0, 0), (0, 1), (1, 0)), ((0, 1), (1, 1), (1, 0)))
    return (((0, 0), (0, 1), (1, 1)), ((0, 0), (1, 1), (1, 0)))


def triangle_corners(diagonal: np.ndarray, i: int, j: int, t: int):
    """(row, col) of the three corners of triangle t of quad (i, j)."""
    return [(i + di, j + dj) for di, dj in quad_triangles(int(diagonal[i, j]))[t]]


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


def barycentric(a, b, c, px, py):
    """Weights (n, 3) of points (px, py) in triangle abc, and the signed area."""
    ab, ac = b - a, c - a
    area = ab[..., 0] * ac[..., 1] - ab[..., 1] * ac[..., 0]
    safe = np.where(np.abs(area) >= 1e-12, area, 1.0)
    dx, dy = px - a[..., 0], py - a[..., 1]
    wb = (dx * ac[..., 1] - dy * ac[..., 0]) / safe
    wc = (ab[..., 0] * dy - ab[..., 1] * dx) / safe
    return np.stack([1.0 - wb - wc, wb, wc], axis=-1), area


def _ownership(position, diagonal, out_rows, out_cols):
    """Raster pass: per pixel centre, the number of triangles strictly
    containing it, the (last) owner id 2*quad+t, whether some triangle has it
    exactly on an edge, and (pixel, triangle) pairs whose containment is within
    NOISE of changing."""
    rows, cols, _ = position.shape
    count = np.zeros((out_rows, out_cols), int)
    owner = np.full((out_rows, out_cols), -1)
    on_edge = np.zeros((out_rows, out_cols), bool)
    near_pixels, near_tris = [], []
    for i in range(rows - 1):
        for j in range(cols - 1):
            for t in (0, 1):
                a, b, c = (position[r, q] for r, q in triangle_corners(diagonal, i, j, t))
                corners = np.stack([a, b, c])
                ab, ac = b - a, c - a
                if abs(ab[0] * ac[1] - ab[1] * ac[0]) < 1e-12:
                    continue
                x0 = max(int(np.floor(corners[:, 0].min())), 0)
                x1 = min(int(np.ceil(corners[:, 0].max())), out_cols - 1)
                y0 = max(int(np.floor(corners[:, 1].min())), 0)
                y1 = min(int(np.ceil(corners[:, 1].max())), out_rows - 1)
                if x1 < x0 or y1 < y0:
                    continue
                yy, xx = np.mgrid[y0:y1 + 1, x0:x1 + 1]
                w, _ = barycentric(a, b, c, xx.astype(np.float64), yy.astype(np.float64))
                s = w.min(axis=-1)
                inside = s > 1e-12
                edge = np.abs(s) <= 1e-12
                count[yy[inside], xx[inside]] += 1
                owner[yy[inside], xx[inside]] = 2 * (i * (cols - 1) + j) + t
                on_edge[yy[edge], xx[edge]] = True
                near = np.abs(s) < NOISE
                near_pixels.append(yy[near] * out_cols + xx[near])
                near_tris.append(np.full(int(near.sum()), 2 * (i * (cols - 1) + j) + t))
    near_pixels = np.concatenate(near_pixels) if near_pixels else np.zeros(0, int)
    near_tris = np.concatenate(near_tris) if near_tris else np.zeros(0, int)
    return count, owner, on_edge, near_pixels, near_tris


def _triangle_value(position, colour, diagonal, tri, px, py, clamp=False):
    cols = position.shape[1]
    quad, t = divmod(int(tri), 2)
    i, j = divmod(quad, cols - 1)
    corners = triangle_corners(diagonal, i, j, t)
    a, b, c = (position[r, q] for r, q in corners)
    w, _ = barycentric(a, b, c, np.float64(px), np.float64(py))
    if clamp:
        w = np.maximum(w, 0.0)
        w = w / w.sum()
    return sum(w[v] * colour[r, q] for v, (r, q) in enumerate(corners))


def interpolate_lattice(position, colour, diagonal, spacing, search_rings,
                        out_dtype=np.float32, return_details=False):
    """Reference output (rows*U, cols*U, channels) in `out_dtype`.

    With return_details, also a dict holding the float64 `values`, whether
    the pixel was `owned`, the search's `found` and `chosen` candidate, and
    what `plausible_values` needs to list the other outcomes a float32 kernel
    may legitimately produce where a decision sits within float32 noise of a
    threshold.
    """
    position = np.asarray(position, np.float64)
    colour = np.asarray(colour, np.float64)
    if colour.ndim == 2:
        colour = colour[:, :, None]
    rows, cols, channels = colour.shape
    diagonal = np.asarray(diagonal).reshape(rows - 1, cols - 1)
    out_rows, out_cols = rows * spacing, cols * spacing
    px, py, home_r, home_c = frame_points(rows, cols, out_rows, out_cols, spacing)
    in_frame = (px == np.arange(out_cols)[None, :]) & (py == np.arange(out_rows)[:, None])

    # ---- ownership (raster) --------------------------------------------
    count, owner, on_edge, near_pixels, near_tris = _ownership(position, diagonal,
                                                               out_rows, out_cols)
    owned = in_frame & (count == 1) & ~on_edge

    # ---- search ----------------------------------------------------------
    px, py, home_r, home_c = (a.ravel() for a in (px, py, home_r, home_c))
    npix = px.size
    cands = [(dr, dc, t) for dr, dc in ring_offsets(search_rings) for t in (0, 1)]
    k = len(cands)
    score = np.full((npix, k), -np.inf)
    valid = np.zeros((npix, k), bool)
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
        w, area = barycentric(a, b, cpos, px, py)
        ok = inside & (np.abs(area) >= 1e-12)
        weights[:, n] = w
        valid[:, n] = ok
        score[:, n] = np.where(ok, w.min(axis=1), -np.inf)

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
    search_vals = np.zeros((npix, channels))
    for v in range(3):
        search_vals += w[:, v:v + 1] * colour[corner[:, v, 0], corner[:, v, 1]]
    search_vals = search_vals.reshape(out_rows, out_cols, channels)

    # ---- combine -----------------------------------------------------------
    values = search_vals.copy()
    ys, xs = np.nonzero(owned)
    if ys.size:
        table = np.array([triangle_corners(diagonal, i, j, t) for i in range(rows - 1)
                          for j in range(cols - 1) for t in (0, 1)])     # (2 * quads, 3, 2)
        corners = table[owner[ys, xs]]                                   # (n, 3, 2)
        a, b, c = (position[corners[:, v, 0], corners[:, v, 1]] for v in range(3))
        w, _ = barycentric(a, b, c, xs.astype(np.float64), ys.astype(np.float64))
        values[ys, xs] = sum(w[:, v:v + 1] * colour[corners[:, v, 0], corners[:, v, 1]]
                             for v in range(3))
    result = store(values, out_dtype)
    if not return_details:
        return result

    # Plausible search outcomes: every candidate whose score is within NOISE
    # of -FOUND_EPS, up to the first robustly containing one; with no robust
    # container, the fallback (best score, or any score within NOISE of it).
    near = valid & (np.abs(score + FOUND_EPS) < NOISE)
    robust = valid & (score >= -FOUND_EPS + NOISE)
    has_robust = robust.any(axis=1)
    first_robust = np.where(has_robust, np.argmax(robust, axis=1), k)
    order = np.arange(k)[None, :]
    plausible = (near & (order <= first_robust[:, None])) | (order == first_robust[:, None])
    plausible_fallback = (~has_robust & any_valid)[:, None] & valid & (
        score >= score[idx, best][:, None] - NOISE)
    # Plausible ownership outcomes: where some triangle's containment of the
    # pixel centre is within NOISE of flipping, the pixel may be owned by any
    # such triangle or by a strict container, or go to the search.
    uncertain = {}
    for pix, tri in zip(near_pixels.tolist(), near_tris.tolist()):
        y, x = divmod(pix, out_cols)
        if in_frame[y, x]:
            uncertain.setdefault((y, x), set()).add(tri)
    for (y, x), tris in uncertain.items():
        if owner[y, x] >= 0:
            tris.add(int(owner[y, x]))
    details = dict(
        values=values, search_values=search_vals, owned=owned,
        found=found.reshape(out_rows, out_cols), chosen=chosen.reshape(out_rows, out_cols),
        plausible=plausible.reshape(out_rows, out_cols, k),
        plausible_fallback=plausible_fallback.reshape(out_rows, out_cols, k),
        weights=weights.reshape(out_rows, out_cols, k, 3),
        nodes=nodes.reshape(out_rows, out_cols, k, 3, 2),
        uncertain_owner=uncertain, position=position, colour=colour, diagonal=diagonal)
    return result, details


def plausible_values(details, y, x) -> np.ndarray:
    """Every float64 value pixel (y, x) may take under float32 noise, (m, channels)."""
    colour = details["colour"]
    out = [details["values"][y, x]]
    uncertain = details["uncertain_owner"].get((y, x), ())
    if details["owned"][y, x] and not uncertain:
        return np.array(out)                 # certainly owned: one answer
    # The search is (or may be) reached: its value and its own near-ties.
    out.append(details["search_values"][y, x])
    for mask, clamp in ((details["plausible"][y, x], False),
                        (details["plausible_fallback"][y, x], True)):
        for n in np.flatnonzero(mask):
            w = details["weights"][y, x, n]
            if clamp:
                w = np.maximum(w, 0.0)
                w = w / w.sum()
            corners = details["nodes"][y, x, n]
            out.append(sum(w[v] * colour[corners[v, 0], corners[v, 1]] for v in range(3)))
    # Ownership near a flip: any triangle that may own the centre.
    for tri in uncertain:
        out.append(_triangle_value(details["position"], colour, details["diagonal"], tri, x, y))
    return np.array(out)
