// Output-level back-projection for migrate (issue 6; docs/DESIGN.md).
// Float colours 0-1, CHANNELS per pixel, all on the input grid:
//
// residual_target: t = x - E, with E the mean of the node's sub x sub block
//   of `render` (the lattice interpolated at the reduced scale sub), shrunk
//   towards 0 by `shrink` (soft threshold) in the first `shrunk` channels:
//   a difference within the input's noise is left alone (alpha is not shrunk).
// residual_step: one Jacobi step on K R = t, next = R + t - K R, where K is
//   the separable 3-tap filter (w, 1 - 2w, w) with edge replication (the
//   block means of the bilinear upsample of R), first along rows, then along
//   columns.
// local_range: lo, hi = min, max of the 3x3 neighbourhood (edge
//   replication), widened by slack (hi - lo) on both sides but not past
//   `bounds` (CHANNELS minima, then maxima: per channel the nominal 0-1
//   joined with the whole input's range, upsample.channel_range), so an
//   output may pass the input's own minimum or maximum by the slack.
//
// residual_columns: the clamped residual column coordinate
//   (x + 0.5) sub/U - 0.5 of every output column x on a plane of sub
//   columns per input pixel (1: R; the focus's F), read by the interpolation.
//
// The output pixels then take clamp(out + bilinear(R), lo, hi) of their
// own input pixel as they are interpolated (interpolate.cl, -DBACKPROJECT).
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#include "blocks.h"

__kernel void residual_target(__global const float *source,
                              __global const float *render,
                              __global float *target,
                              const int rows, const int cols, const int sub,
                              const float shrink, const int shrunk)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    for (int c = 0; c < CHANNELS; ++c) {
        const int i = (row * cols + col) * CHANNELS + c;
        const float t = source[i] - block_mean(render, row, col, cols, sub, c);
        target[i] = c >= shrunk ? t
                    : t > 0.0f ? FMAX(t - shrink, 0.0f) : FMIN(t + shrink, 0.0f);
    }
}

__kernel void residual_step(__global const float *target,
                            __global const float *current,
                            __global float *next,
                            const int rows, const int cols, const float w)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const float centre = 1.0f - 2.0f * w;
    // Rows above, at and below (edge replication), as offsets of their first sample.
    const int up = IMAX(row - 1, 0) * cols * CHANNELS, mid = row * cols * CHANNELS,
              down = IMIN(row + 1, rows - 1) * cols * CHANNELS;
    const int kl = IMAX(col - 1, 0) * CHANNELS, kc = col * CHANNELS,
              kr = IMIN(col + 1, cols - 1) * CHANNELS;
    for (int c = 0; c < CHANNELS; ++c) {
        const float a0 = centre * current[up + kc + c] + w * (current[up + kl + c] + current[up + kr + c]);
        const float a1 = centre * current[mid + kc + c] + w * (current[mid + kl + c] + current[mid + kr + c]);
        const float a2 = centre * current[down + kc + c] + w * (current[down + kl + c] + current[down + kr + c]);
        const float filtered = centre * a1 + w * (a0 + a2);
        const int i = mid + kc + c;
        next[i] = current[i] + (target[i] - filtered);
    }
}

__kernel void local_range(__global const float *source,
                          __global const float *bounds,
                          __global float *lo, __global float *hi,
                          const int rows, const int cols, const float slack)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    for (int c = 0; c < CHANNELS; ++c) {
        float l, h;
        range_3x3(source, row, col, rows, cols, c, &l, &h);
        const float widen = slack * (h - l);
        const int i = (row * cols + col) * CHANNELS + c;
        lo[i] = FMAX(l - widen, bounds[c]);
        hi[i] = FMIN(h + widen, bounds[CHANNELS + c]);
    }
}

__kernel void residual_columns(__global float *table, const int out_cols, const int cols,
                               const int spacing, const int sub)
{
    const int x = get_global_id(0);
    if (x >= out_cols) return;
    // sub columns per input pixel (1: R's; a product by 1 is exact).
    table[x] = CLAMPF(((float)x + 0.5f) * (float)sub / (float)spacing - 0.5f, 0.0f,
                      (float)(cols * sub - 1));
}

// Focused back-projection (the tenth 2026-12-13 session; docs/DESIGN.md).
// The bilinear spread of R tinted the flat side of a sharp edge with one blob
// per input pixel.  Each output pixel's share of R is therefore weighted by
// the plain output's gradient there, m = (g + floor) / (G + floor), on the
// sub x sub `render` plane: g the |gradient| of the channels' mean there
// (central differences, edge replication), G the bilinear sample at the
// pixel of g's block means, `floor` per sub-plane pixel (a 3 x 3 mean of g,
// tried in NumPy, spread m over 6 x 6 output px at 8x and kept more blobs).
// The Jacobi steps solve A R = t, A's own 3 x 3 stencil per input pixel
// a_ij = mean over the block's sub-pixels s of m(s) b_j(s), b_j the bilinear
// weight of input pixel j at s (clamped to the image: edge replication); with
// m = 1 it is K.  The output then adds m R at each pixel, m and R both
// sampled bilinearly (interpolate.cl, -DBP_FOCUS).

// The focus kernels are built with -DSUB=S (loops of known length).
#ifdef SUB
// |gradient| of the channels' mean at pixel (y, x) of the sub-plane.
inline float plane_gradient(__global const float *render, const int y, const int x,
                            const int s_rows, const int s_cols)
{
    const int left = y * s_cols + IMAX(x - 1, 0), right = y * s_cols + IMIN(x + 1, s_cols - 1);
    const int up = IMAX(y - 1, 0) * s_cols + x, down = IMIN(y + 1, s_rows - 1) * s_cols + x;
    float gx = 0.0f, gy = 0.0f;
    for (int c = 0; c < CHANNELS; ++c) {
        gx += render[right * CHANNELS + c] - render[left * CHANNELS + c];
        gy += render[down * CHANNELS + c] - render[up * CHANNELS + c];
    }
    const float scale = 0.5f / (float)CHANNELS;
    gx *= scale; gy *= scale;
    return SQRT(gx * gx + gy * gy);
}

// Bilinear weights of the input pixels at offsets -1, 0, +1 (d = 0, 1, 2)
// from a block, at its sub-pixel k along one axis: the sub-pixel's input
// coordinate is (k + 0.5) / SUB - 0.5 from the block's centre.  (At the
// image's border the neighbour beyond is read clamped, which is edge
// replication: the same value as clamping the coordinate.)
inline float sub_weight(const int d, const int k)
{
    const float f = ((float)k + 0.5f) / (float)SUB - 0.5f;
    if (d == 0) return f < 0.0f ? -f : 0.0f;
    if (d == 1) return f < 0.0f ? 1.0f + f : 1.0f - f;
    return f < 0.0f ? 0.0f : f;
}

// g at every pixel of the sub-plane (the plane `gradient`), and G: its mean
// over each input pixel's SUB x SUB block.  A work-item per input pixel.
__kernel void focus_blocks(__global const float *render, __global float *gradient,
                           __global float *blocks, const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int s_rows = rows * SUB, s_cols = cols * SUB;
    float sum = 0.0f;
    for (int ky = 0; ky < SUB; ++ky)
        for (int kx = 0; kx < SUB; ++kx) {
            const int y = row * SUB + ky, x = col * SUB + kx;
            const float g = plane_gradient(render, y, x, s_rows, s_cols);
            gradient[y * s_cols + x] = g;
            sum += g;
        }
    blocks[row * cols + col] = sum * (1.0f / (float)(SUB * SUB));
}

// m at every sub-pixel of each input pixel's block (overwriting `gradient`
// there: the plane of weights), with G sampled bilinearly (clamped reads),
// and A's stencil: 9 coefficients per input pixel, (dy + 1) * 3 + (dx + 1)
// for the neighbour at (row + dy, col + dx) (clamped when R is read):
// a = sum over sub-pixels of m w_y(dy) w_x(dx) / SUB^2.
__kernel void focus_stencil(__global float *gradient, __global const float *blocks,
                            __global float *stencil, const int rows, const int cols,
                            const float floor_)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int s_cols = cols * SUB;
    float near[9];
    for (int dy = 0; dy < 3; ++dy)
        for (int dx = 0; dx < 3; ++dx)
            near[dy * 3 + dx] = blocks[ICLAMP(row + dy - 1, 0, rows - 1) * cols
                                       + ICLAMP(col + dx - 1, 0, cols - 1)];
    float a[9];
    for (int k = 0; k < 9; ++k) a[k] = 0.0f;
    for (int ky = 0; ky < SUB; ++ky) {
        const float wy0 = sub_weight(0, ky), wy1 = sub_weight(1, ky), wy2 = sub_weight(2, ky);
        float row_sum[3] = {0.0f, 0.0f, 0.0f};  // sum over kx of m w_x(dx)
        for (int kx = 0; kx < SUB; ++kx) {
            const float wx0 = sub_weight(0, kx), wx1 = sub_weight(1, kx), wx2 = sub_weight(2, kx);
            const float mean = wy0 * (wx0 * near[0] + wx1 * near[1] + wx2 * near[2])
                             + wy1 * (wx0 * near[3] + wx1 * near[4] + wx2 * near[5])
                             + wy2 * (wx0 * near[6] + wx1 * near[7] + wx2 * near[8]);
            const int at = (row * SUB + ky) * s_cols + col * SUB + kx;
            // floor_ > 0, but it may round to 0 (or a device may flush it):
            // then g = G = 0 here, and m is 1 as with any other floor.
            const float below = mean + floor_;
            const float m = below > 0.0f ? (gradient[at] + floor_) / below : 1.0f;
            gradient[at] = m;
            row_sum[0] += m * wx0; row_sum[1] += m * wx1; row_sum[2] += m * wx2;
        }
        for (int dx = 0; dx < 3; ++dx) {
            a[dx] += wy0 * row_sum[dx];
            a[3 + dx] += wy1 * row_sum[dx];
            a[6 + dx] += wy2 * row_sum[dx];
        }
    }
    const float share = 1.0f / (float)(SUB * SUB);
    for (int k = 0; k < 9; ++k) stencil[(row * cols + col) * 9 + k] = a[k] * share;
}

#endif

// One Jacobi step on A R = t: next = R + t - A R.
__kernel void focus_step(__global const float *target, __global const float *stencil,
                         __global const float *current, __global float *next,
                         const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int at = row * cols + col;
    float applied[CHANNELS];
    for (int c = 0; c < CHANNELS; ++c) applied[c] = 0.0f;
    for (int dy = -1; dy <= 1; ++dy) {
        const int r = ICLAMP(row + dy, 0, rows - 1);
        for (int dx = -1; dx <= 1; ++dx) {
            const float a = stencil[at * 9 + (dy + 1) * 3 + dx + 1];
            const int j = r * cols + ICLAMP(col + dx, 0, cols - 1);
            for (int c = 0; c < CHANNELS; ++c) applied[c] += a * current[j * CHANNELS + c];
        }
    }
    for (int c = 0; c < CHANNELS; ++c) {
        const int i = at * CHANNELS + c;
        next[i] = current[i] + (target[i] - applied[c]);
    }
}

