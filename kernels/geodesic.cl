// Cumulative range geodesic filter (thesis §3.2.1, Eq. 3.1; Mould 2013), one
// work-item per output pixel.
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
// State per work-item, in private arrays:
//   * cost[], direct-indexed by the position in the window plus a border of
//     one pixel (W = 2 RADIUS + 3 per side): UNSEEN (+inf), the best cost so
//     far, or DONE (-1) once popped.  The border and the pixels off the
//     image start DONE, so neighbours need no bounds tests, and one compare
//     reach < cost[h] decides a push.
//   * the frontier pool[]: one (cost bits << 32 | window index) entry per
//     candidate, unordered, with where[] giving each candidate's slot (a
//     lowered cost overwrites it in place).  A pop is a linear min scan, then
//     the last entry fills the hole; pushes are branch-free (a rejected one
//     writes a dummy slot).  Candidates number <= 3 mask + 2.  Costs are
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
#include "store.h"

#define W (2 * RADIUS + 3)            // window side, border included
#define CELLS (W * W)
#define DONE (-1.0f)
#define UNSEEN INFINITY
#define POOL_CAP (3 * MASK + 2)  // candidates: <= 4 + 3 (mask - 1)
#define IMIN(a, b) ((a) < (b) ? (a) : (b))
#define IMAX(a, b) ((a) > (b) ? (a) : (b))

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

    // Window cell (i, j) is pixel (sr - RADIUS - 1 + i, sc - RADIUS - 1 + j).
    const int top = sr - RADIUS - 1, left = sc - RADIUS - 1;
    const int j_lo = IMAX(1, -left), j_hi = IMIN(W - 2, s_cols - 1 - left);
    const int i_lo = IMAX(1, -top), i_hi = IMIN(W - 2, s_rows - 1 - top);
    float cost[CELLS];
    for (int i = 0; i < W; ++i) {
        const bool row_in = i >= i_lo && i <= i_hi;
        for (int j = 0; j < W; ++j)
            cost[i * W + j] = (row_in && j >= j_lo && j <= j_hi) ? UNSEEN : DONE;
    }
    const int origin = top * s_cols + left;  // pixel of cell 0 (may be off the image)

    // The frontier: one entry per candidate, in no order; where[] is the
    // position of a candidate's entry (read only for candidates).
    ulong pool[POOL_CAP + 1];  // + a dummy slot for branch-free writes
    int where[CELLS];
    const int seed_cell = (RADIUS + 1) * W + (RADIUS + 1);
    cost[seed_cell] = 0.0f;
    pool[0] = (ulong)(uint)seed_cell;  // cost 0
    where[seed_cell] = 0;
    int size = 1;

    float acc[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] = 0.0f;
    int taken = 0;

    while (size > 0) {
        ulong top_item = pool[0];
        for (int i = 1; i < size; ++i) top_item = pool[i] < top_item ? pool[i] : top_item;
        const int gi = (int)(uint)top_item;
        const float gcost = as_float((uint)(top_item >> 32));
        // Remove it: the last entry fills its place.
        const ulong last = pool[--size];
        const int hole = where[gi];
        pool[hole] = last;
        where[(int)(uint)last] = hole;
        cost[gi] = DONE;

        const int row = gi / W;
        const int g = origin + row * s_cols + (gi - row * W);
        for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] += samples[g * CHANNELS + ch];
        if (++taken == MASK) break;

        for (int k = 0; k < 4; ++k) {
            // Up, left, right, down.
            const int dcell = k == 0 ? -W : (k == 1 ? -1 : (k == 2 ? 1 : W));
            const int hi = gi + dcell;
            const float old = cost[hi];
            const int dpix = k == 0 ? -s_cols : (k == 1 ? -1 : (k == 2 ? 1 : s_cols));
            // Off the image h is a DONE cell: clamp the loads to a valid pixel.
            const int h = old == DONE ? g : g + dpix;
            const float step = k == 0 ? down[h] : (k == 1 ? right[h] : (k == 2 ? right[g] : down[g]));
            float s = 0.0f;
            for (int ch = 0; ch < CHANNELS; ++ch) {
                const float a = samples[h * CHANNELS + ch] - centre[ch];
                s += a * a;
            }
            const float reach = gcost + (SQRT(s) + step);
            // DONE (-1) is below every reach, UNSEEN (+inf) above.
            const bool push = reach < old;
            const bool fresh = old == UNSEEN;
            const int at = push ? (fresh ? size : where[hi]) : POOL_CAP;
            pool[at] = ((ulong)as_uint(reach) << 32) | (ulong)(uint)hi;
            where[hi] = push ? at : where[hi];
            cost[hi] = push ? reach : old;
            size += (push && fresh) ? 1 : 0;
        }
    }

    // The mean, correctly rounded in practice: OpenCL's float division may be
    // 2.5 ulp off, so one fma step corrects the quotient (a constant mask then
    // averages to exactly its colour).
    const int out_index = (y * c_cols + x) * CHANNELS;
    const float count = (float)taken;
    const float inv = 1.0f / count;
    for (int ch = 0; ch < CHANNELS; ++ch) {
        const float q = acc[ch] * inv;
        output[out_index + ch] = store_value(fma(fma(-q, count, acc[ch]), inv, q));
    }
}
