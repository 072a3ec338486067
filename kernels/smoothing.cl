// Cross-bilateral smoothing of a two-valued map (the warp's per-pixel rest
// length and stiffness) against a guide image (thesis §5.2): similar
// neighbouring regions blend their parameters, dissimilar ones keep theirs.
// Taps lie on a grid of `stride` px within `radius` px: the map is piecewise
// constant over superpixels, so a sparse grid loses nothing visible.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif

// exp(-x) for x >= 0, relative error below 3e-4: a polynomial for the
// fractional power of two and the exponent written into the float's bits.
// exp() is a library call on PoCL that costs most of this kernel's time.
inline float exp_neg(const float x)
{
    const float t = FMIN(x, 80.0f) * 1.44269504f;  // -log2 of the result
    const float n = FLOOR(t);
    const float u = n - t;                           // in (-1, 0]
    const float p = 1.0f + u * (0.6931472f + u * (0.2402265f + u * (0.0555041f
                  + u * (0.0096181f + u * 0.0013333f))));
    return p * as_float((127 - (int)n) << 23);
}

__kernel void cross_bilateral(__global const float2 *values,
                              __global const float *guide,
                              __global float2 *smoothed,
                              const int rows, const int cols,
                              const int radius, const int stride,
                              const float spatial_falloff,   // 1 / (2 sigma_s^2), per px^2
                              const float range_falloff)     // 1 / (2 sigma_r^2), guide units
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int centre = row * cols + col;
    float2 sum = (float2)(0.0f, 0.0f);
    float weight_sum = 0.0f;
    for (int dr = -radius; dr <= radius; dr += stride) {
        const int r = row + dr;
        if (r < 0 || r >= rows) continue;
        for (int dc = -radius; dc <= radius; dc += stride) {
            const int c = col + dc;
            if (c < 0 || c >= cols) continue;
            const int tap = r * cols + c;
            float colour_dist2 = 0.0f;
            for (int ch = 0; ch < CHANNELS; ++ch) {
                const float d = guide[tap * CHANNELS + ch] - guide[centre * CHANNELS + ch];
                colour_dist2 += d * d;
            }
            const float w = exp_neg((float)(dr * dr + dc * dc) * spatial_falloff
                                    + colour_dist2 * range_falloff);
            sum += w * values[tap];
            weight_sum += w;
        }
    }
    // The centre tap (dr = dc = 0) is always on the grid, so weight_sum >= 1.
    smoothed[centre] = sum / weight_sum;
}
