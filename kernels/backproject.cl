// Output-level back-projection for migrate (issue 6; docs/DESIGN.md).
// Float colours 0-1, CHANNELS per pixel, all on the input grid:
//
// residual_target: t = x - E, with E the mean of the node's sub x sub block
//   of `render` (the lattice interpolated at the reduced scale sub).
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
//   (x + 0.5)/U - 0.5 of every output column x, read by the interpolation.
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
                              const int rows, const int cols, const int sub)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    for (int c = 0; c < CHANNELS; ++c) {
        const int i = (row * cols + col) * CHANNELS + c;
        target[i] = source[i] - block_mean(render, row, col, cols, sub, c);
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
                               const int spacing)
{
    const int x = get_global_id(0);
    if (x >= out_cols) return;
    table[x] = CLAMPF(((float)x + 0.5f) / (float)spacing - 0.5f, 0.0f, (float)(cols - 1));
}
