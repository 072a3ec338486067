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

// Nearest: output pixel (y, x) copies input pixel (y / U, x / U).
__kernel void resample_nearest(__global const float *colour, __global OUT_T *output,
                               const int rows, const int cols,
                               const int out_rows, const int out_cols, const int scale)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (y >= out_rows || x >= out_cols) return;
    const int out_index = (y * out_cols + x) * CHANNELS;
    const int r = IMIN(y / scale, rows - 1), c = IMIN(x / scale, cols - 1);
    for (int ch = 0; ch < CHANNELS; ++ch)
        output[out_index + ch] = store_value(colour[(r * cols + c) * CHANNELS + ch]);
}

// ---- Bilinear and bicubic, separable ------------------------------------------
// Pass 1 (resample_rows): every input row is resampled along x into a float
// plane of rows x out_cols; pass 2 (resample_columns) resamples that plane
// along y into the output: 2 x 4 taps per output pixel instead of 4 x 4.
// method: 1 bilinear, 2 bicubic.
// The sample position (x + 0.5) / U - 0.5 = i0 + f is split in integers:
// f = rem / 2U exactly, the same for x and x + kU, so a tile cropped at
// any input pixel gets the whole image's weights bit for bit.
inline int taps(const int x, const int scale, const int method, float *w)
{
    const int twice = 2 * scale, num = 2 * x + 1 - scale;
    // floor(num / twice) in floats, which vectorise where int division does not
    // (bicubic ran 1.4x slower): exact, as num and twice are integers below 2^24
    // and a quotient that is not whole lies >= 1/twice from the next integer.
    const int i0 = (int)FLOOR((float)num / (float)twice);
    const float f = (float)(num - i0 * twice) / (float)twice;
    if (method == 1) {
        w[0] = 1.0f - f; w[1] = f; w[2] = 0.0f; w[3] = 0.0f;
        return i0;
    }
    for (int k = 0; k < 4; ++k) w[k] = keys_weight(f - (k - 1));
    return i0 - 1;
}

__kernel void resample_rows(__global const float *colour, __global float *plane,
                            const int rows, const int cols, const int out_cols,
                            const int scale, const int method)
{
    const int x = get_global_id(0);
    const int r = get_global_id(1);
    if (r >= rows || x >= out_cols) return;
    float w[4];
    const int first = taps(x, scale, method, w);
    const int n = method == 1 ? 2 : 4;
    float acc[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] = 0.0f;
    for (int k = 0; k < n; ++k) {
        const int c = ICLAMP(first + k, 0, cols - 1);
        for (int ch = 0; ch < CHANNELS; ++ch)
            acc[ch] += w[k] * colour[(r * cols + c) * CHANNELS + ch];
    }
    for (int ch = 0; ch < CHANNELS; ++ch) plane[(r * out_cols + x) * CHANNELS + ch] = acc[ch];
}

__kernel void resample_columns(__global const float *plane, __global OUT_T *output,
                               const int rows, const int out_rows, const int out_cols,
                               const int scale, const int method)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (y >= out_rows || x >= out_cols) return;
    float w[4];
    const int first = taps(y, scale, method, w);
    const int n = method == 1 ? 2 : 4;
    float acc[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] = 0.0f;
    for (int k = 0; k < n; ++k) {
        const int r = ICLAMP(first + k, 0, rows - 1);
        for (int ch = 0; ch < CHANNELS; ++ch)
            acc[ch] += w[k] * plane[(r * out_cols + x) * CHANNELS + ch];
    }
    const int out_index = (y * out_cols + x) * CHANNELS;
    for (int ch = 0; ch < CHANNELS; ++ch) output[out_index + ch] = store_value(acc[ch]);
}
