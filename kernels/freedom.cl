// How freely each lattice node may leave home (issue 6): the stiffness of a
// pull towards home, strength * (1 - freedom), that keeps pixels in place
// unless a strong, coherent edge is near.  Migration sharpens such edges; in
// texture and weak shading it only moves content off its place (photo PSNR
// drops below bicubic's, measured in docs/BENCHMARKS.md).
//   freedom = min(1, range / full_contrast) * ramp(coherence; low, high)
// over the (2 RADIUS + 1)^2 input pixels around the node (edge-replicated):
// range is the largest per-channel max - min, coherence
// ((Jxx - Jyy)^2 + 4 Jxy^2) / (Jxx + Jyy)^2 of the structure tensor J summed
// from the channel-sum's central differences (edge-replicated; 0 where
// J = 0), ramp(c) = clamp((c - low) / (high - low), 0, 1).
// Three passes keep it cheap: the tensor per pixel, then the window's
// min, max and tensor sums along rows, then along columns.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#ifndef RADIUS
#error "build with -DRADIUS=window radius"
#endif
#define FEATURES (2 * CHANNELS + 3)  // per-channel min, max; Jxx, Jxy, Jyy

inline float channel_sum(__global const float *colour, const int rows, const int cols,
                         const int row, const int col)
{
    const int r = ICLAMP(row, 0, rows - 1), k = ICLAMP(col, 0, cols - 1);
    float sum = 0.0f;
    for (int c = 0; c < CHANNELS; ++c) sum += colour[(r * cols + k) * CHANNELS + c];
    return sum;
}

// tensor[p] = (gx^2, gx gy, gy^2) of the channel sum at pixel p.
__kernel void pixel_tensor(__global const float *colour, __global float *tensor,
                           const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const float gx = channel_sum(colour, rows, cols, row, col + 1)
                     - channel_sum(colour, rows, cols, row, col - 1);
    const float gy = channel_sum(colour, rows, cols, row + 1, col)
                     - channel_sum(colour, rows, cols, row - 1, col);
    const int p = (row * cols + col) * 3;
    tensor[p] = gx * gx;
    tensor[p + 1] = gx * gy;
    tensor[p + 2] = gy * gy;
}

// Along the row: per-channel min and max of the colour and the tensor sums
// over columns col - RADIUS .. col + RADIUS (clamped).
__kernel void window_rows(__global const float *colour, __global const float *tensor,
                          __global float *features, const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    float lo[CHANNELS], hi[CHANNELS], j[3] = {0.0f, 0.0f, 0.0f};
    for (int c = 0; c < CHANNELS; ++c) { lo[c] = INFINITY; hi[c] = -INFINITY; }
    for (int dc = -RADIUS; dc <= RADIUS; ++dc) {
        const int p = row * cols + ICLAMP(col + dc, 0, cols - 1);
        for (int c = 0; c < CHANNELS; ++c) {
            const float v = colour[p * CHANNELS + c];
            lo[c] = FMIN(lo[c], v);
            hi[c] = FMAX(hi[c], v);
        }
        for (int t = 0; t < 3; ++t) j[t] += tensor[p * 3 + t];
    }
    __global float *out = features + (row * cols + col) * FEATURES;
    for (int c = 0; c < CHANNELS; ++c) { out[c] = lo[c]; out[CHANNELS + c] = hi[c]; }
    for (int t = 0; t < 3; ++t) out[2 * CHANNELS + t] = j[t];
}

// Along the column, then the node's pull.
__kernel void home_pull(__global const float *features, __global float *pull,
                        const int rows, const int cols, const float strength,
                        const float full_contrast, const float coherence_low,
                        const float coherence_high)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    float lo[CHANNELS], hi[CHANNELS], j[3] = {0.0f, 0.0f, 0.0f};
    for (int c = 0; c < CHANNELS; ++c) { lo[c] = INFINITY; hi[c] = -INFINITY; }
    for (int dr = -RADIUS; dr <= RADIUS; ++dr) {
        __global const float *in = features
            + (ICLAMP(row + dr, 0, rows - 1) * cols + col) * FEATURES;
        for (int c = 0; c < CHANNELS; ++c) {
            lo[c] = FMIN(lo[c], in[c]);
            hi[c] = FMAX(hi[c], in[CHANNELS + c]);
        }
        for (int t = 0; t < 3; ++t) j[t] += in[2 * CHANNELS + t];
    }
    float contrast = 0.0f;
    for (int c = 0; c < CHANNELS; ++c) contrast = FMAX(contrast, hi[c] - lo[c]);
    const float trace = j[0] + j[2];
    const float coherence = trace > 0.0f
        ? ((j[0] - j[2]) * (j[0] - j[2]) + 4.0f * j[1] * j[1]) / (trace * trace) : 0.0f;
    const float ramp = CLAMPF((coherence - coherence_low) / (coherence_high - coherence_low),
                              0.0f, 1.0f);
    const float freedom = FMIN(1.0f, contrast / full_contrast) * ramp;
    pull[row * cols + col] = strength * (1.0f - freedom);
}
