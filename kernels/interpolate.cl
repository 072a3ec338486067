// Triangle interpolation of the deformed lattice onto the output grid.
// Each lattice quad (i, j)-(i+1, j+1) is split into two triangles along the
// diagonal whose ends differ less in colour.  Triangles first claim the pixel
// centres they cover (a watertight raster, claim_pixels); then every output
// pixel is written exactly once: from its owner if exactly one triangle
// claimed it (interpolate_owned), else by the search (interpolate_rest).  The search is the
// deterministic rule for fold-overs and gaps: the first triangle whose min
// barycentric weight is >= -1e-5 in the order rest cell, then rings outward,
// row-major within a ring, triangle 0 before 1; if none, the best-scoring
// triangle's weights, clamped to >= 0 and renormalised.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#ifndef RUN
#define RUN 8
#endif
#include "store.h"

// Where the quad's colours lie along d = (c00 + c11) - (c01 + c10), twice the
// gap between its two diagonals' mean colours, seen from their midpoint.
inline float pair_side(__global const float *colour, const int node, const float *mid,
                       const float *d)
{
    float side = 0.0f;
    for (int c = 0; c < CHANNELS; ++c)
        side += (4.0f * colour[node * CHANNELS + c] - mid[c]) * d[c];
    return side;
}

// 0: split along (i,j)-(i+1,j+1); 1: along (i,j+1)-(i+1,j).  The diagonal
// whose ends differ less is kept whole.  A saddle (both ends of each diagonal
// on its own side of the midpoint: a thin line crossing a thin line, or a
// 1-px line on a 45-degree step) is split along the diagonal of the colour
// that is rarer in the 4 x 4 pixels around the quad (Kopf and Lischinski's
// "sparse pixels"): the thin feature, which the other choice cut into dots
// on lines running one way only.  Equal counts keep the first rule.
__kernel void choose_diagonals(__global const float *colour,
                               __global uchar *diagonal,
                               const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows - 1 || col >= cols - 1) return;
    const int n00 = row * cols + col, n01 = n00 + 1, n10 = n00 + cols, n11 = n10 + 1;
    float main_diff = 0.0f, anti_diff = 0.0f;
    float mid[CHANNELS], d[CHANNELS];
    for (int c = 0; c < CHANNELS; ++c) {
        const float a = colour[n00 * CHANNELS + c], b = colour[n11 * CHANNELS + c];
        const float p = colour[n01 * CHANNELS + c], q = colour[n10 * CHANNELS + c];
        main_diff += FABS(a - b);
        anti_diff += FABS(p - q);
        mid[c] = (a + b) + (p + q);
        d[c] = (a + b) - (p + q);
    }
    int anti = anti_diff < main_diff ? 1 : 0;
    if (pair_side(colour, n00, mid, d) > 0.0f && pair_side(colour, n11, mid, d) > 0.0f
        && pair_side(colour, n01, mid, d) < 0.0f && pair_side(colour, n10, mid, d) < 0.0f) {
        int main_like = 0, anti_like = 0;
        for (int y = IMAX(row - 1, 0); y <= IMIN(row + 2, rows - 1); ++y)
            for (int x = IMAX(col - 1, 0); x <= IMIN(col + 2, cols - 1); ++x) {
                const float side = pair_side(colour, y * cols + x, mid, d);
                main_like += side > 0.0f;
                anti_like += side < 0.0f;
            }
        if (main_like != anti_like) anti = anti_like < main_like ? 1 : 0;
    }
    diagonal[row * (cols - 1) + col] = (uchar)anti;
}

inline float cross2(const float2 a, const float2 b) { return a.x * b.y - a.y * b.x; }

// Corner nodes of triangle t (0 or 1) of quad n00 under its diagonal choice.
inline int3 triangle_nodes(const int n00, const int cols, const int anti, const int t)
{
    const int n01 = n00 + 1, n10 = n00 + cols, n11 = n10 + 1;
    if (anti) return t ? (int3)(n01, n11, n10) : (int3)(n00, n01, n10);
    return t ? (int3)(n00, n11, n10) : (int3)(n00, n01, n11);
}

// Per triangle, the affine map from a point to its barycentric weights, so
// the per-pixel test is a few multiply-adds:
//   w_b = m.s2 (p.x - m.s0) + m.s3 (p.y - m.s1),  w_c = m.s4 (...) + m.s5 (...),
//   w_a = 1 - w_b - w_c;  m.s6 = 0 marks a degenerate triangle.
__kernel void triangle_maps(__global const float2 *position,
                            __global const uchar *diagonal,
                            __global float8 *maps,
                            const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows - 1 || col >= cols - 1) return;
    const int quad = row * (cols - 1) + col;
    for (int t = 0; t < 2; ++t) {
        const int3 n = triangle_nodes(row * cols + col, cols, diagonal[quad], t);
        const float2 a = position[n.x], ab = position[n.y] - a, ac = position[n.z] - a;
        const float area = cross2(ab, ac);
        float8 m = (float8)(0.0f);
        m.s0 = a.x; m.s1 = a.y;
        if (FABS(area) >= 1e-12f) {
            m.s2 = ac.y / area;  m.s3 = -ac.x / area;
            m.s4 = -ab.y / area; m.s5 = ab.x / area;
            m.s6 = 1.0f;
        }
        maps[2 * quad + t] = m;
    }
}


// Barycentric weights of p in triangle t of `quad`; returns min weight (the
// containment score), or -INFINITY for a degenerate triangle.
inline float weigh(__global const float8 *maps, const int quad, const int t,
                   const float px, const float py, float3 *w)
{
    const float8 m = maps[2 * quad + t];
    if (m.s6 == 0.0f) return -INFINITY;
    const float dx = px - m.s0, dy = py - m.s1;
    const float wb = m.s2 * dx + m.s3 * dy;
    const float wc = m.s4 * dx + m.s5 * dy;
    *w = (float3)(1.0f - wb - wc, wb, wc);
    return FMIN(w->x, FMIN(w->y, w->z));
}

#define INSIDE (-1e-5f)

// The full, ordered search for a pixel (see the header comment).
inline void search(__global const float8 *maps, const int rows, const int cols,
                   const int home_row, const int home_col, const int search_rings,
                   const float px, const float py, int *best_quad, int *best_t, float3 *best_w)
{
    float best_score = -INFINITY;
    *best_quad = home_row * (cols - 1) + home_col; *best_t = 0;
    *best_w = (float3)(1.0f, 0.0f, 0.0f);
    for (int ring = 0; ring <= search_rings; ++ring) {
        for (int dr = -ring; dr <= ring; ++dr) {
            const int r = home_row + dr;
            if (r < 0 || r >= rows - 1) continue;
            // Interior rows of a ring visit only its two side columns.
            const int dc_step = (dr == -ring || dr == ring) ? 1 : 2 * ring;
            for (int dc = -ring; dc <= ring; dc += dc_step) {
                const int c = home_col + dc;
                if (c < 0 || c >= cols - 1) continue;
                const int quad = r * (cols - 1) + c;
                for (int t = 0; t < 2; ++t) {
                    float3 w;
                    const float score = weigh(maps, quad, t, px, py, &w);
                    if (score > best_score) {
                        best_score = score; *best_w = w; *best_quad = quad; *best_t = t;
                        if (score >= INSIDE) return;
                    }
                }
            }
        }
    }
    // Nothing contains the pixel: the best triangle's weights, clamped.
    *best_w = fmax3(*best_w, (float3)(0.0f));
    *best_w /= best_w->x + best_w->y + best_w->z;
}

#define NO_OWNER (-1)
#define CONTESTED (-2)

// A lattice edge in canonical form (from the lower node index to the higher),
// so both triangles that share it evaluate bit-identical edge functions and
// agree on which side every pixel lies: the raster is watertight.
typedef struct { float ax, ay, dx, dy; } edge;

inline edge make_edge(__global const float2 *position, int i, int j)
{
    if (i > j) { const int k = i; i = j; j = k; }
    const float2 a = position[i], b = position[j];
    edge e = {a.x, a.y, b.x - a.x, b.y - a.y};
    return e;
}

// E(p) = dx (p.y - ay) - dy (p.x - ax); row_term is dx (p.y - ay).
inline float edge_at(const edge e, const float row_term, const float x)
{
    return row_term - e.dy * (x - e.ax);
}

inline int side_of(const float e) { return e > 0.0f ? 1 : (e < 0.0f ? -1 : 0); }

// Inside an edge: strictly on the triangle's side, or exactly on the edge when
// the triangle lies on its canonical positive side (the tie rule).
inline bool within(const float e, const int side)
{
    return side > 0 ? e >= 0.0f : e < 0.0f;
}

// Output windows: the claim and interpolation kernels write one window of
// the output, rows win_row0 .. win_row0 + win_rows - 1 and columns
// win_col0 .. win_col0 + win_cols - 1 (inside the out_rows x out_cols plane),
// into `owner` and `output` buffers of the window's size.  Every coordinate
// is computed on the whole plane, so a window holds exactly the pixels the
// whole output holds there.

// The farthest any node strays from home, in whole cells (rounded up), into
// farthest[0]: an integer maximum, the same whatever the order of the atomics.
// farthest[1] becomes 1 where the lattice leaves its frame, which fold_flags'
// argument needs: a border node off the line through its side's corner nodes,
// or any node outside the rectangle they span (or NaN).  relax_step keeps
// both exactly, and so does a lattice scaled to a sub-plane.
__kernel void max_displacement(__global const float2 *position, __global int *farthest,
                               const int rows, const int cols, const float spacing)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const float2 p = position[row * cols + col];
    const float2 first = position[0], last = position[rows * cols - 1];
    const bool framed = p.x >= first.x && p.x <= last.x && p.y >= first.y && p.y <= last.y
        && (col != 0 || p.x == first.x) && (col != cols - 1 || p.x == last.x)
        && (row != 0 || p.y == first.y) && (row != rows - 1 || p.y == last.y);
    if (!framed) atomic_max(farthest + 1, 1);
    const float origin = 0.5f * spacing - 0.5f;
    const float dx = FABS(p.x - (origin + (float)col * spacing));
    const float dy = FABS(p.y - (origin + (float)row * spacing));
    // NaN positions (none are made) would count as far as the lattice is wide.
    const float cells = FMAX(dx, dy) / spacing;
    const int whole = cells <= (float)(rows + cols) ? (int)CEIL(cells) : rows + cols;
    if (whole > 0) atomic_max(farthest, whole);
}

// Which quads the verify pass must visit.  Where every triangle keeps its rest
// orientation the lattice is an embedding: the signed count of triangles
// over a point is 1 inside the frame (the frame's border nodes keep their
// order, or a border triangle flips; max_displacement checks that they stay
// on the frame, and every quad is flagged where they do not), so a point
// covered twice is covered by a flipped triangle too.  Only triangles that can reach a flipped or nearly
// degenerate one (area below 0.01 px^2; at rest U^2 / 2) can claim a pixel
// another one claims: the quads within `reach` of it are flagged (2 d + 2,
// d = max_displacement: two triangles that share a point lie within that
// many cells).  All writes store 1, so the result does not depend on timing.
__kernel void fold_flags(__global const float2 *position,
                         __global const uchar *diagonal,
                         __global const int *farthest,
                         __global uchar *flags,
                         const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows - 1 || col >= cols - 1) return;
    const int quad = row * (cols - 1) + col;
    if (farthest[1]) {  // off the frame: the verify pass over every quad, as before
        flags[quad] = 1;
        return;
    }
    // Read here, not by the host: no round trip between the two kernels.
    const int reach = 2 * farthest[0] + 2;
    bool folded = false;
    for (int t = 0; t < 2; ++t) {
        const int3 n = triangle_nodes(row * cols + col, cols, diagonal[quad], t);
        const float2 a = position[n.x];
        folded |= !(cross2(position[n.y] - a, position[n.z] - a) >= 0.01f);
    }
    if (!folded) return;
    for (int r = IMAX(row - reach, 0); r <= IMIN(row + reach, rows - 2); ++r)
        for (int c = IMAX(col - reach, 0); c <= IMIN(col + reach, cols - 2); ++c)
            flags[r * (cols - 1) + c] = 1;
}

// Rasterise both triangles of a quad over the window's pixel centres they
// cover; the launch covers quads q_row0.. and q_col0.. only (the host
// passes those that can reach the window).  verify == 0: write the triangle id into owner (racy only where triangles
// overlap).  verify == 1: every triangle of a quad that fold_flags flagged
// re-reads the pixels it claims and marks those it does not own CONTESTED;
// all such writes store the same value, so the result does not depend on
// timing (and unflagged quads own their pixels alone: nothing to mark).
__kernel void claim_pixels(__global const float2 *position,
                           __global const uchar *diagonal,
                           __global int *owner,
                           const int rows, const int cols,
                           const int win_row0, const int win_col0,
                           const int win_rows, const int win_cols,
                           const int q_row0, const int q_col0, const int verify,
                           __global const uchar *flags)
{
    const int col = q_col0 + get_global_id(0);
    const int row = q_row0 + get_global_id(1);
    if (row >= rows - 1 || col >= cols - 1) return;
    const int quad = row * (cols - 1) + col;
    if (verify && !flags[quad]) return;
    for (int t = 0; t < 2; ++t) {
        const int3 n = triangle_nodes(row * cols + col, cols, diagonal[quad], t);
        const float2 a = position[n.x], b = position[n.y], c = position[n.z];
        const edge e0 = make_edge(position, n.y, n.z);
        const edge e1 = make_edge(position, n.z, n.x);
        const edge e2 = make_edge(position, n.x, n.y);
        // Which side of each canonical edge the opposite vertex is on.
        const int s0 = side_of(edge_at(e0, e0.dx * (a.y - e0.ay), a.x));
        const int s1 = side_of(edge_at(e1, e1.dx * (b.y - e1.ay), b.x));
        const int s2 = side_of(edge_at(e2, e2.dx * (c.y - e2.ay), c.x));
        if (s0 == 0 || s1 == 0 || s2 == 0) continue;  // degenerate
        const int x0 = IMAX((int)CEIL(FMIN(a.x, FMIN(b.x, c.x))), win_col0);
        const int x1 = IMIN((int)FLOOR(FMAX(a.x, FMAX(b.x, c.x))), win_col0 + win_cols - 1);
        const int y0 = IMAX((int)CEIL(FMIN(a.y, FMIN(b.y, c.y))), win_row0);
        const int y1 = IMIN((int)FLOOR(FMAX(a.y, FMAX(b.y, c.y))), win_row0 + win_rows - 1);
        const int id = 2 * quad + t;
        for (int y = y0; y <= y1; ++y) {
            const float fy = (float)y;
            const float r0 = e0.dx * (fy - e0.ay), r1 = e1.dx * (fy - e1.ay),
                        r2 = e2.dx * (fy - e2.ay);
            for (int x = x0; x <= x1; ++x) {
                const float fx = (float)x;
                if (!(within(edge_at(e0, r0, fx), s0) && within(edge_at(e1, r1, fx), s1)
                      && within(edge_at(e2, r2, fx), s2))) continue;
                const int pixel = (y - win_row0) * win_cols + (x - win_col0);
                if (!verify) owner[pixel] = id;
                else if (owner[pixel] != id) owner[pixel] = CONTESTED;
            }
        }
    }
}

inline float4 node_colour(__global const float *colour, const int node)
{
    float4 c = (float4)(0.0f);
    c.x = colour[node * CHANNELS];
#if CHANNELS > 1
    c.y = colour[node * CHANNELS + 1];
#endif
#if CHANNELS > 2
    c.z = colour[node * CHANNELS + 2];
#endif
#if CHANNELS > 3
    c.w = colour[node * CHANNELS + 3];
#endif
    return c;
}

// Output-level back-projection (issue 6, built with -DBACKPROJECT; the
// residual and ranges come from backproject.cl): the pixel at (x, y) of the
// whole plane adds the bilinear sample of the input-sized residual R at
// ((y + 0.5)/U - 0.5, (x + 0.5)/U - 0.5) (clamped to the input: edge
// replication; blended down the rows first, then across) and is clamped to
// [lo, hi] of its own input pixel.  The clamped column coordinate of every
// output column, (x + 0.5)/U - 0.5, comes from bp_table (one float per column
// of the whole plane, backproject.cl's residual_columns): a load instead of a
// division per pixel.
#ifdef BACKPROJECT
// -DBP_FOCUS (the focused back-projection, backproject.cl): R's sample is
// weighted by m, the bilinear sample of the focus weights, a plane of bp_sub
// x bp_sub per input pixel, at ((y + 0.5) bp_sub / U - 0.5, ...); its column
// coordinates come from bp_focus_table as R's from bp_table.
#ifdef BP_FOCUS
#define BP_FOCUS_PARAMS , __global const float *bp_focus, const int bp_sub, \
    __global const float *bp_focus_table
#define BP_FOCUS_ARGS , bp_focus, bp_sub, bp_focus_table
#else
#define BP_FOCUS_PARAMS
#define BP_FOCUS_ARGS
#endif
#define BP_PARAMS , __global const float *residual, __global const float *bp_lo, \
    __global const float *bp_hi, const int bp_rows, const int bp_cols, const int bp_spacing, \
    __global const float *bp_table BP_FOCUS_PARAMS

// The row part of a pixel's sample on a plane of `sub` rows per input pixel
// (1: R; the focus weights' S): plane rows i0, i1 and weight wy of output row
// y.  (A product by 1 is exact: R's rows are those of (y + 0.5) / U - 0.5.)
inline void bp_row(const int y, const int plane_rows, const int bp_spacing, const int sub,
                   int *i0, int *i1, float *wy)
{
    const float fy = CLAMPF(((float)y + 0.5f) * (float)sub / (float)bp_spacing - 0.5f, 0.0f,
                            (float)(plane_rows - 1));
    *i0 = (int)fy; *i1 = IMIN(*i0 + 1, plane_rows - 1); *wy = fy - (float)*i0;
}

// The column part of output column x, from its coordinate fx = bp_table[x].
inline void bp_col(const float fx, const int bp_cols, int *j0, int *j1, float *wx)
{
    *j0 = (int)fx; *j1 = IMIN(*j0 + 1, bp_cols - 1); *wx = fx - (float)*j0;
}

// Residual at column j blended down rows i0, i1.
inline float4 bp_column(__global const float *residual, const int bp_cols, const int i0,
                        const int i1, const float wy, const int j)
{
    const float4 top = node_colour(residual, i0 * bp_cols + j);
    const float4 bottom = node_colour(residual, i1 * bp_cols + j);
    return top + wy * (bottom - top);
}

inline float4 bp_apply(const float4 value, const float4 left, const float4 right,
                       const float wx, const float4 lo, const float4 hi, const float focus)
{
    return fmin4(fmax4(value + focus * (left + wx * (right - left)), lo), hi);
}

#ifdef BP_FOCUS
// The focus plane at column j blended down rows i0, i1.
inline float focus_column(__global const float *bp_focus, const int s_cols, const int i0,
                          const int i1, const float wy, const int j)
{
    const float top = bp_focus[i0 * s_cols + j];
    return top + wy * (bp_focus[i1 * s_cols + j] - top);
}

inline float bp_focus_at(__global const float *bp_focus, const int x, const int y,
                         const int bp_rows, const int bp_cols, const int bp_spacing,
                         const int bp_sub, __global const float *bp_focus_table)
{
    int i0, i1, j0, j1;
    float wy, wx;
    const int s_cols = bp_cols * bp_sub;
    bp_row(y, bp_rows * bp_sub, bp_spacing, bp_sub, &i0, &i1, &wy);
    bp_col(bp_focus_table[x], s_cols, &j0, &j1, &wx);
    const float left = focus_column(bp_focus, s_cols, i0, i1, wy, j0);
    return left + wx * (focus_column(bp_focus, s_cols, i0, i1, wy, j1) - left);
}
#define BP_FOCUS_AT(x, y) bp_focus_at(bp_focus, x, y, bp_rows, bp_cols, bp_spacing, bp_sub, \
                                      bp_focus_table)
#else
#define BP_FOCUS_AT(x, y) 1.0f  // a product by 1 is exact: the unfocused output as it was
#endif

// bp_apply at the plane's pixel (x, y), everything reloaded.
inline float4 bp_pixel(const float4 value, const int x, const int y,
                       __global const float *residual, __global const float *bp_lo,
                       __global const float *bp_hi, const int bp_rows, const int bp_cols,
                       const int bp_spacing, __global const float *bp_table BP_FOCUS_PARAMS)
{
    int i0, i1, j0, j1;
    float row_w, col_w;
    bp_row(y, bp_rows, bp_spacing, 1, &i0, &i1, &row_w);
    bp_col(bp_table[x], bp_cols, &j0, &j1, &col_w);
    const int home = (y / bp_spacing) * bp_cols + x / bp_spacing;
    return bp_apply(value, bp_column(residual, bp_cols, i0, i1, row_w, j0),
                    bp_column(residual, bp_cols, i0, i1, row_w, j1), col_w,
                    node_colour(bp_lo, home), node_colour(bp_hi, home), BP_FOCUS_AT(x, y));
}
#define BP_ARGS , residual, bp_lo, bp_hi, bp_rows, bp_cols, bp_spacing, bp_table BP_FOCUS_ARGS
#else
#define BP_PARAMS
#endif

inline void store_pixel(__global OUT_T *output, const int pixel, const float4 value)
{
    const int out_index = pixel * CHANNELS;
#if defined(OUT_UCHAR) || defined(OUT_USHORT)
    // Rounded in one vector; the same values as store_value lane by lane.
    const uint4 bits = store_bits4(value);
#define STORE_LANE(lane) ((OUT_T)bits.lane)
#else
#define STORE_LANE(lane) store_value(value.lane)
#endif
    output[out_index] = STORE_LANE(x);
#if CHANNELS > 1
    output[out_index + 1] = STORE_LANE(y);
#endif
#if CHANNELS > 2
    output[out_index + 2] = STORE_LANE(z);
#endif
#if CHANNELS > 3
    output[out_index + 3] = STORE_LANE(w);
#endif
#undef STORE_LANE
}

inline float4 blend(const float3 w, const float4 ca, const float4 cb, const float4 cc)
{
    return w.x * ca + w.y * cb + w.z * cc;
}

inline void colour_triangle(__global const float *colour, __global const uchar *diagonal,
                            const int cols, const int id,
                            float4 *ca, float4 *cb, float4 *cc)
{
    const int quad = id >> 1, quad_row = quad / (cols - 1);
    const int3 n = triangle_nodes(quad_row * cols + quad - quad_row * (cols - 1), cols,
                                  diagonal[quad], id & 1);
    *ca = node_colour(colour, n.x); *cb = node_colour(colour, n.y);
    *cc = node_colour(colour, n.z);
}

// Pixels with exactly one owner (all of them but fold-overs, gaps and the
// border band).  A work-item does a run of RUN pixels of a row: neighbours
// usually share a triangle, so its map and corner colours are loaded once.
__kernel void interpolate_owned(__global const float8 *maps,
                                __global const uchar *diagonal,
                                __global const int *owner,
                                __global const float *colour,
                                __global OUT_T *output, const int cols,
                                const int win_row0, const int win_col0,
                                const int win_rows, const int win_cols BP_PARAMS)
{
    const int wy = get_global_id(1);
    const int wx_first = get_global_id(0) * RUN;
    if (wy >= win_rows) return;
    const int y = win_row0 + wy;
    const int x_first = win_col0 + wx_first;
    const int x_stop = win_col0 + IMIN(wx_first + RUN, win_cols);
    int cached = -1;
    float8 m = (float8)(0.0f);
    float4 ca = (float4)(0.0f), cb = ca, cc = ca;
#ifdef BACKPROJECT
    // The row part is the run's; columns and ranges are reloaded when they change.
    int i0, i1, j0, j1, cached_j = -1, cached_home = -1;
    float row_w, col_w;
    bp_row(y, bp_rows, bp_spacing, 1, &i0, &i1, &row_w);
    const int home_row = y / bp_spacing;
    float4 left = (float4)(0.0f), right = left, lo = left, hi = left;
#ifdef BP_FOCUS
    // The focus's row part is the run's too; its columns are reloaded as R's are.
    int fi0, fi1, fj0, fj1, cached_fj = -1;
    float focus_row_w, focus_col_w, focus_left = 0.0f, focus_right = 0.0f;
    const int focus_cols = bp_cols * bp_sub;
    bp_row(y, bp_rows * bp_sub, bp_spacing, bp_sub, &fi0, &fi1, &focus_row_w);
#endif
#endif
    for (int x = x_first; x < x_stop; ++x) {
        const int pixel = wy * win_cols + (x - win_col0);
        const int id = owner[pixel];
        if (id < 0) continue;
        if (id != cached) {
            m = maps[id];
            colour_triangle(colour, diagonal, cols, id, &ca, &cb, &cc);
            cached = id;
        }
        const float dx = (float)x - m.s0, dy = (float)y - m.s1;
        const float wb = m.s2 * dx + m.s3 * dy, wc = m.s4 * dx + m.s5 * dy;
        float4 value = blend((float3)(1.0f - wb - wc, wb, wc), ca, cb, cc);
#ifdef BACKPROJECT
        bp_col(bp_table[x], bp_cols, &j0, &j1, &col_w);
        if (j0 != cached_j) {
            left = bp_column(residual, bp_cols, i0, i1, row_w, j0);
            right = bp_column(residual, bp_cols, i0, i1, row_w, j1);
            cached_j = j0;
        }
        const int home = home_row * bp_cols + x / bp_spacing;
        if (home != cached_home) {
            lo = node_colour(bp_lo, home); hi = node_colour(bp_hi, home);
            cached_home = home;
        }
#ifdef BP_FOCUS
        bp_col(bp_focus_table[x], focus_cols, &fj0, &fj1, &focus_col_w);
        if (fj0 != cached_fj) {
            focus_left = focus_column(bp_focus, focus_cols, fi0, fi1, focus_row_w, fj0);
            focus_right = focus_column(bp_focus, focus_cols, fi0, fi1, focus_row_w, fj1);
            cached_fj = fj0;
        }
        const float focus = focus_left + focus_col_w * (focus_right - focus_left);
#else
        const float focus = 1.0f;
#endif
        value = bp_apply(value, left, right, col_w, lo, hi, focus);
#endif
        store_pixel(output, pixel, value);
    }
}

// The rest (no owner or contested, which includes the border band): the
// search decides.
__kernel void interpolate_rest(__global const float8 *maps,
                               __global const uchar *diagonal,
                               __global const int *owner,
                               __global const float *colour,
                               __global OUT_T *output,
                               const int rows, const int cols,
                               const int win_row0, const int win_col0,
                               const int win_rows, const int win_cols,
                               const float spacing, const int search_rings BP_PARAMS)
{
    const int wx = get_global_id(0);
    const int wy = get_global_id(1);
    if (wy >= win_rows || wx >= win_cols) return;
    const int pixel = wy * win_cols + wx;
    const int x = win_col0 + wx, y = win_row0 + wy;
    if (owner[pixel] >= 0) return;
    // The lattice frame is fixed (border nodes slide along it); pixels in the
    // half-cell band outside it take the colour at the nearest frame point.
    const float origin = 0.5f * spacing - 0.5f;
    const float px = CLAMPF((float)x, origin, (cols - 0.5f) * spacing - 0.5f);
    const float py = CLAMPF((float)y, origin, (rows - 0.5f) * spacing - 0.5f);
    const int rest_col = ICLAMP((int)FLOOR((px - origin) / spacing), 0, cols - 2);
    const int rest_row = ICLAMP((int)FLOOR((py - origin) / spacing), 0, rows - 2);
    int quad, t;
    float3 w;
    search(maps, rows, cols, rest_row, rest_col, search_rings, px, py, &quad, &t, &w);
    float4 ca, cb, cc;
    colour_triangle(colour, diagonal, cols, 2 * quad + t, &ca, &cb, &cc);
    float4 value = blend(w, ca, cb, cc);
#ifdef BACKPROJECT
    value = bp_pixel(value, x, y BP_ARGS);
#endif
    store_pixel(output, pixel, value);
}

#ifdef BACKPROJECT
// A window of the plane from `render`, the lattice's plain float interpolation
// of the whole plane (made for the back-projection's estimate where its scale
// is U): the pixels interpolate_owned and interpolate_rest store, bit for bit,
// without interpolating a second time.
__kernel void backproject_window(__global const float *render, __global OUT_T *output,
                                 const int plane_cols, const int win_row0,
                                 const int win_col0, const int win_rows,
                                 const int win_cols BP_PARAMS)
{
    const int wx = get_global_id(0);
    const int wy = get_global_id(1);
    if (wy >= win_rows || wx >= win_cols) return;
    const int x = win_col0 + wx, y = win_row0 + wy;
    const float4 value = node_colour(render, y * plane_cols + x);
    store_pixel(output, wy * win_cols + wx, bp_pixel(value, x, y BP_ARGS));
}
#endif
