// Cumulative range geodesic filter (thesis §3.2.1, Eq. 3.1; Mould 2013).
// Two kernels grow the same masks (geodesic_grow.h) bit for bit:
//   * geodesic: one work-item per output pixel, reading the sample plane
//     from global memory;
//   * geodesic_block: one work-item per seed, for the scale x scale output
//     pixels that share it (cross-filtering at scale >= 2).  It loads the
//     seed's window once into private arrays, and per output pixel computes
//     the window pixels' |I(h) - I(0)| in vectorisable row loops (the rows
//     within NODE_BAND of the seed up front, the others once a mask reaches
//     next to them) instead of once per push (up to four times a pixel);
//     only the cells a mask touched are reset between pixels, and a pixel
//     with the same I(0) as the one before copies its output (same costs,
//     same mask).  About 1.8x faster on PoCL CPUs; the host picks it where
//     its private state fits (pixmig_cl.geodesic).
//
// Centre 0 is a pixel of the centre plane (`scale` times the sample plane)
// with colour I(0).  The seed is the sample nearest to its position
// X(0) = ((x + 0.5) / U - 0.5, (y + 0.5) / U - 0.5) in sample pixels (round
// half up, as in roundup.cl; U = 1: the pixel itself).  The mask grows over
// the sample plane's 4-neighbours by Dijkstra's algorithm: the seed costs 0,
// reaching h from a mask pixel g costs
//     cost(g) + (|I(h) - I(0)| + gamma |I(h) - I(g)|)
// (Euclidean over all channels), a candidate's cost is lowered whenever it is
// reached more cheaply before it is popped, and each step pops the candidate
// with the smallest (cost, row-major index) into the mask.  After `mask` pops
// (or when no candidate is left) the output is the mean colour of the mask,
// all channels alike.  The colour scale (0-1 here, 0-255 in the thesis)
// multiplies every cost alike, so it does not change the mask.
//
// Bound: the mask grows only inside the window of Chebyshev radius RADIUS
// around the seed (clipped to the image); pixels outside it are never
// candidates.  The host sets RADIUS = min(mask - 1, max(4, ceil(1.5
// sqrt(mask))) + 2) (pixmig_cl.geodesic.radius: 10 for mask 25, 26 for 256).
// A mask of n lies within radius n - 1 of the seed, so masks up to 7 pixels
// are never clipped; larger ones only where they would run that far out along
// a thin path.  The clipped window holds >= min(rows, RADIUS + 1) *
// min(cols, RADIUS + 1) >= n pixels on images at least RADIUS + 1 pixels each
// way; on thinner ones a mask may stop early with all its window's pixels.
//
// State per mask, in private arrays:
//   * cost[], direct-indexed by the position in the window plus a border of
//     one pixel (W = 2 RADIUS + 3 per side): UNSEEN (+inf), the best cost so
//     far, or DONE (-1) once popped.  The border and the pixels off the
//     image start DONE, so neighbours need no bounds tests, and one compare
//     reach < cost[h] decides a push.
//   * the frontier pool[]: one (cost bits << 32 | window index) entry per
//     candidate, unordered, with where[] giving each candidate's slot (a
//     lowered cost overwrites it in place).  A linear scan finds the two
//     smallest entries: the first is popped, and the next pop takes the
//     second or a push below it with no scan (every lowered cost is a push).
//     The last entry fills a popped one's hole; pushes are branch-free (a
//     rejected one writes a dummy slot).  Candidates number <= 3 mask + 2.  Costs are
//     >= 0, so their bits order like the values, and the window index orders
//     like the row-major pixel index, so one 64-bit compare applies the
//     (cost, index) tie rule.
// gamma |I(h) - I(g)| comes precomputed per 4-neighbour pair from
// `geodesic_edges` (right and down planes), the same operations as inline,
// so costs are the same float32 values as computed one pixel at a time.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#ifndef MASK
#error "build with -DMASK=mask size"
#endif
#ifndef RADIUS
#error "build with -DRADIUS=window radius"
#endif
#ifndef NODE_BAND
#define NODE_BAND RADIUS  // geodesic_block: rows of node costs made up front
#endif
#include "store.h"

#define W (2 * RADIUS + 3)            // window side, border included
#define CELLS (W * W)
#define DONE (-1.0f)
#define UNSEEN INFINITY
#define POOL_CAP (3 * MASK + 2)  // candidates: <= 4 + 3 (mask - 1)
// POOL_CAP + 1 entries (the last a dummy slot for branch-free writes), 32-byte
// aligned so that the scan reads them as ulong4.
#define POOL_DECLARE ulong4 pool4[(POOL_CAP + 4) / 4]; ulong *pool = (ulong *)pool4

// gamma |I(p) - I(p + 1)| (right) and gamma |I(p) - I(p + s_cols)| (down);
// 0 where the neighbour is off the image.
__kernel void geodesic_edges(__global const float *samples, __global float *edges,
                             const int s_rows, const int s_cols, const float gamma)
{
    const int c = get_global_id(0);
    const int r = get_global_id(1);
    if (r >= s_rows || c >= s_cols) return;
    const int p = r * s_cols + c;
    const int n = s_rows * s_cols;
    float right = 0.0f, down = 0.0f;
    if (c + 1 < s_cols) {
        float d = 0.0f;
        for (int ch = 0; ch < CHANNELS; ++ch) {
            const float b = samples[(p + 1) * CHANNELS + ch] - samples[p * CHANNELS + ch];
            d += b * b;
        }
        right = gamma * SQRT(d);
    }
    if (r + 1 < s_rows) {
        float d = 0.0f;
        for (int ch = 0; ch < CHANNELS; ++ch) {
            const float b = samples[(p + s_cols) * CHANNELS + ch] - samples[p * CHANNELS + ch];
            d += b * b;
        }
        down = gamma * SQRT(d);
    }
    edges[p] = right;
    edges[n + p] = down;
}

// The per-pixel kernel's cost of reaching window cell hi (pixel g + dpix) from
// the popped cell gi (pixel g) in direction k (up, left, right, down):
// |I(h) - I(0)| + gamma |I(h) - I(g)|.  Off the image h is a DONE cell
// (`old`), so the loads are clamped to g and the value is never used.
inline float pixel_reach(__global const float *samples, __global const float *right,
                         __global const float *down, const float *centre,
                         const int g, const int k, const int s_cols, const float old)
{
    const int dpix = k == 0 ? -s_cols : (k == 1 ? -1 : (k == 2 ? 1 : s_cols));
    const int h = old == DONE ? g : g + dpix;
    const float step = k == 0 ? down[h] : (k == 1 ? right[h] : (k == 2 ? right[g] : down[g]));
    float s = 0.0f;
    for (int ch = 0; ch < CHANNELS; ++ch) {
        const float a = samples[h * CHANNELS + ch] - centre[ch];
        s += a * a;
    }
    return SQRT(s) + step;
}

// The window's extent on the image: cell (i, j) is pixel (top + i, left + j),
// cells outside [i_lo, i_hi] x [j_lo, j_hi] (and the one-cell border) are off it.
#define WINDOW_BOUNDS(sr, sc)                                                   \
    const int top = (sr) - RADIUS - 1, left = (sc) - RADIUS - 1;                \
    const int j_lo = IMAX(1, -left), j_hi = IMIN(W - 2, s_cols - 1 - left);     \
    const int i_lo = IMAX(1, -top), i_hi = IMIN(W - 2, s_rows - 1 - top)
#define SEED_CELL ((RADIUS + 1) * W + (RADIUS + 1))

// The mean, correctly rounded in practice: OpenCL's float division may be
// 2.5 ulp off, so one fma step corrects the quotient (a constant mask then
// averages to exactly its colour).
inline void store_mean(__global OUT_T *output, const int out_index, const float *acc,
                       const int taken)
{
    const float count = (float)taken;
    const float inv = 1.0f / count;
    for (int ch = 0; ch < CHANNELS; ++ch) {
        const float q = acc[ch] * inv;
        output[out_index + ch] = store_value(FMA(FMA(-q, count, acc[ch]), inv, q));
    }
}

__kernel __attribute__((reqd_work_group_size(LOCAL_X, LOCAL_Y, 1)))
void geodesic(__global const float *samples,   // s_rows x s_cols x CHANNELS
              __global const float *edges,     // 2 x s_rows x s_cols (right, down)
              __global const float *centres,   // c_rows x c_cols x CHANNELS
              __global OUT_T *output,          // c_rows x c_cols x CHANNELS
              const int s_rows, const int s_cols,
              const int c_rows, const int c_cols, const int scale)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (y >= c_rows || x >= c_cols) return;

    float centre[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch)
        centre[ch] = centres[(y * c_cols + x) * CHANNELS + ch];
    const int sr = IMIN((2 * y + 1) / (2 * scale), s_rows - 1);
    const int sc = IMIN((2 * x + 1) / (2 * scale), s_cols - 1);
    __global const float *right = edges;
    __global const float *down = edges + s_rows * s_cols;
    WINDOW_BOUNDS(sr, sc);
    float cost[CELLS];
    int where[CELLS];  // set before any read, so no lane reads an undefined value
    for (int i = 0; i < W; ++i) {
        const bool row_in = i >= i_lo && i <= i_hi;
        for (int j = 0; j < W; ++j) {
            cost[i * W + j] = (row_in && j >= j_lo && j <= j_hi) ? UNSEEN : DONE;
            where[i * W + j] = 0;
        }
    }
    const int origin = top * s_cols + left;  // pixel of cell 0 (may be off the image)
    POOL_DECLARE;
    float acc[CHANNELS];

#define PIXEL_OF(cell) (origin + ((cell) / W) * s_cols + (cell) % W)
#define ADD_COLOUR(gi)                                                          \
    for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] += samples[PIXEL_OF(gi) * CHANNELS + ch]
#define REACH(k, gi, hi, old) pixel_reach(samples, right, down, centre, PIXEL_OF(gi), k, s_cols, old)
#define TOUCH(hi, fresh)
#define BEFORE_PUSHES(gi)
#include "geodesic_grow.h"
#undef ADD_COLOUR
#undef REACH
#undef TOUCH
#undef BEFORE_PUSHES
    store_mean(output, (y * c_cols + x) * CHANNELS, acc, taken);
}

__kernel __attribute__((reqd_work_group_size(LOCAL_X, LOCAL_Y, 1)))
void geodesic_block(__global const float *samples,   // s_rows x s_cols x CHANNELS
                    __global const float *edges,     // 2 x s_rows x s_cols (right, down)
                    __global const float *centres,   // c_rows x c_cols x CHANNELS
                    __global OUT_T *output,          // c_rows x c_cols x CHANNELS
                    const int s_rows, const int s_cols,
                    const int c_rows, const int c_cols, const int scale)
{
    // The output pixels seeded at (sr, sc): rows sr U .. sr U + U - 1 (the
    // nearest sample to (y + 0.5) / U - 0.5 is floor((2 y + 1) / (2 U))).
    const int sc = get_global_id(0);
    const int sr = get_global_id(1);
    if (sr >= s_rows || sc >= s_cols) return;
    __global const float *right = edges;
    __global const float *down = edges + s_rows * s_cols;
    WINDOW_BOUNDS(sr, sc);
    float cost[CELLS];
    int where[CELLS];  // set before any read, so no lane reads an undefined value
    float colour[CHANNELS][CELLS];  // planar, so the node-cost loop vectorises
    float step_right[CELLS], step_down[CELLS];
    for (int i = 0; i < W; ++i) {
        const bool row_in = i >= i_lo && i <= i_hi;
        for (int j = 0; j < W; ++j) {
            const int cell = i * W + j;
            const bool in = row_in && j >= j_lo && j <= j_hi;
            const int p = in ? (top + i) * s_cols + left + j : 0;
            cost[cell] = in ? UNSEEN : DONE;
            where[cell] = 0;
            for (int ch = 0; ch < CHANNELS; ++ch)
                colour[ch][cell] = in ? samples[p * CHANNELS + ch] : 0.0f;
            step_right[cell] = in ? right[p] : 0.0f;
            step_down[cell] = in ? down[p] : 0.0f;
        }
    }
    float node[CELLS];  // |I(h) - I(0)| of every window cell for the current pixel
    POOL_DECLARE;
    int touched[MASK + POOL_CAP + 1];  // the cells to reset to UNSEEN (+ a dummy)
    float acc[CHANNELS];

// |I(h) - I(0)| for the window rows r0..r1 (whole rows: one contiguous loop).
#define NODE_ROWS(r0, r1)                                                       \
    for (int cell = (r0) * W; cell < ((r1) + 1) * W; ++cell) {                  \
        float s = 0.0f;                                                         \
        _Pragma("unroll")                                                       \
        for (int ch = 0; ch < CHANNELS; ++ch) {                                 \
            const float a = colour[ch][cell] - centre[ch];                      \
            s += a * a;                                                         \
        }                                                                       \
        node[cell] = SQRT(s);                                                   \
    }
#define ADD_COLOUR(gi) for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] += colour[ch][gi]
// Before gi's neighbours are pushed, the rows next to it must have node costs.
#define BEFORE_PUSHES(gi)                                                       \
    {                                                                           \
        const int row = (gi) / W;                                               \
        if (row - 1 < band_lo) { NODE_ROWS(row - 1, band_lo - 1); band_lo = row - 1; } \
        if (row + 1 > band_hi) { NODE_ROWS(band_hi + 1, row + 1); band_hi = row + 1; } \
    }
#define REACH(k, gi, hi, old) (node[hi] + ((k) == 0 ? step_down[hi] : ((k) == 1 ? step_right[hi] \
                               : ((k) == 2 ? step_right[gi] : step_down[gi]))))
#define TOUCH(hi, fresh) touched[n_touched] = (hi); n_touched += (fresh) ? 1 : 0
    float previous[CHANNELS];  // the last grown pixel's I(0)
    bool have_previous = false;
    int taken_previous = 0;
    for (int y = sr * scale; y < IMIN((sr + 1) * scale, c_rows); ++y)
        for (int x = sc * scale; x < IMIN((sc + 1) * scale, c_cols); ++x) {
            float centre[CHANNELS];
            bool repeat = have_previous;
            for (int ch = 0; ch < CHANNELS; ++ch) {
                centre[ch] = centres[(y * c_cols + x) * CHANNELS + ch];
                repeat = repeat && centre[ch] == previous[ch];
            }
            if (repeat) {  // the same I(0) grows the same mask: same output
                store_mean(output, (y * c_cols + x) * CHANNELS, acc, taken_previous);
                continue;
            }
            for (int ch = 0; ch < CHANNELS; ++ch) previous[ch] = centre[ch];
            have_previous = true;
            // Node costs for the rows within NODE_BAND of the seed now, the
            // others when a mask first reaches next to them (rarely).
            int band_lo = RADIUS + 1 - NODE_BAND, band_hi = RADIUS + 1 + NODE_BAND;
            NODE_ROWS(band_lo, band_hi);
            touched[0] = SEED_CELL;
            int n_touched = 1;
#include "geodesic_grow.h"
            for (int t = 0; t < n_touched; ++t) cost[touched[t]] = UNSEEN;
            store_mean(output, (y * c_cols + x) * CHANNELS, acc, taken);
            taken_previous = taken;
        }
#undef ADD_COLOUR
#undef REACH
#undef TOUCH
#undef BEFORE_PUSHES
#undef NODE_ROWS
}
