// Classic resampling by an integer factor: nearest, bilinear and bicubic
// (Keys, a = -0.5).  Output pixel x samples the input at (x + 0.5) / U - 0.5;
// samples outside the image replicate the edge.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#include "store.h"


inline float keys_weight(float t)
{
    const float a = -0.5f;
    t = FABS(t);
    if (t <= 1.0f) return ((a + 2.0f) * t - (a + 3.0f)) * t * t + 1.0f;
    if (t < 2.0f) return ((a * t - 5.0f * a) * t + 8.0f * a) * t - 4.0f * a;
    return 0.0f;
}

// method: 0 nearest, 1 bilinear, 2 bicubic.
__kernel void resample(__global const float *colour, __global OUT_T *output,
                       const int rows, const int cols,
                       const int out_rows, const int out_cols,
                       const int scale, const int method)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (y >= out_rows || x >= out_cols) return;
    const int out_index = (y * out_cols + x) * CHANNELS;
    if (method == 0) {
        const int r = min(y / scale, rows - 1), c = min(x / scale, cols - 1);
        for (int ch = 0; ch < CHANNELS; ++ch)
            output[out_index + ch] = store_value(colour[(r * cols + c) * CHANNELS + ch]);
        return;
    }
    const float sy = (y + 0.5f) / scale - 0.5f;
    const float sx = (x + 0.5f) / scale - 0.5f;
    const int r0 = (int)FLOOR(sy), c0 = (int)FLOOR(sx);
    const float fy = sy - r0, fx = sx - c0;
    float wy[4], wx[4];
    int lo, hi;
    if (method == 1) {
        wy[0] = 1.0f - fy; wy[1] = fy; wx[0] = 1.0f - fx; wx[1] = fx;
        lo = 0; hi = 1;
    } else {
        for (int k = 0; k < 4; ++k) {
            wy[k] = keys_weight(fy - (k - 1));
            wx[k] = keys_weight(fx - (k - 1));
        }
        lo = -1; hi = 2;
    }
    float acc[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] = 0.0f;
    for (int i = lo; i <= hi; ++i) {
        const int r = clamp(r0 + i, 0, rows - 1);
        for (int j = lo; j <= hi; ++j) {
            const int c = clamp(c0 + j, 0, cols - 1);
            const float w = wy[i - lo] * wx[j - lo];
            for (int ch = 0; ch < CHANNELS; ++ch)
                acc[ch] += w * colour[(r * cols + c) * CHANNELS + ch];
        }
    }
    for (int ch = 0; ch < CHANNELS; ++ch) output[out_index + ch] = store_value(acc[ch]);
}
