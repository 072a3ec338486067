// A float32 result in the output type, through the shared quantising store
// (kernels/store.h): the last stage of filters that work in float32.
#pragma OPENCL FP_CONTRACT OFF
#include "store.h"

__kernel void store_image(__global const float *input, __global OUT_T *output, const int count)
{
    const int i = get_global_id(0);
    if (i < count) output[i] = store_value(input[i]);
}

// Premultiplied colour (CHANNELS 2 or 4, alpha last) back to straight colour,
// then stored: the colour channels are divided by the pixel's alpha (0 where
// alpha is at most ALPHA_EPSILON: where an integer alpha stores as 0, else a
// fifth of a 16-bit step) and clamped to bounds[ch] .. bounds[CHANNELS + ch],
// the input's range joined with 0-1: ringing can leave a premultiplied colour
// above a small alpha.  Alpha is clamped to its own range likewise.
#if defined(OUT_UCHAR)
#define ALPHA_EPSILON (0.5f / 255.0f)
#elif defined(OUT_USHORT)
#define ALPHA_EPSILON (0.5f / 65535.0f)
#else
#define ALPHA_EPSILON (0.2f / 65535.0f)
#endif

__kernel void store_unpremultiplied(__global const float *input, __global OUT_T *output,
                                    const int pixels, __global const float *bounds)
{
    const int i = get_global_id(0);
    if (i >= pixels) return;
    const int base = i * CHANNELS;
    const float alpha = input[base + CHANNELS - 1];
    const int visible = alpha > ALPHA_EPSILON;
    const float divisor = visible ? alpha : 1.0f;
    for (int ch = 0; ch < CHANNELS - 1; ++ch) {
        const float straight = visible ? input[base + ch] / divisor : 0.0f;
        output[base + ch] = store_value(FMIN(FMAX(straight, bounds[ch]), bounds[CHANNELS + ch]));
    }
    // Alpha too stays in its range: interpolation can round it just past 1.
    output[base + CHANNELS - 1] = store_value(FMIN(FMAX(alpha, bounds[CHANNELS - 1]),
                                                   bounds[2 * CHANNELS - 1]));
}

// Straight colour with alpha last (CHANNELS 2 or 4) stored as it is, except that
// colour is 0 where the alpha stores as 0: at most ALPHA_EPSILON for integer
// outputs (an alpha that only the output type rounds to 0), at most 0 for float
// ones, which store alpha as it is.  So a pixel stored transparent keeps no
// colour, as store_unpremultiplied's do (filters after the divide, the warp).
__kernel void store_with_alpha(__global const float *input, __global OUT_T *output,
                               const int pixels)
{
    const int i = get_global_id(0);
    if (i >= pixels) return;
    const int base = i * CHANNELS;
    const float alpha = input[base + CHANNELS - 1];
#if defined(OUT_UCHAR) || defined(OUT_USHORT)
    const int visible = alpha > ALPHA_EPSILON;
#else
    const int visible = alpha > 0.0f;
#endif
    for (int ch = 0; ch < CHANNELS - 1; ++ch)
        output[base + ch] = store_value(visible ? input[base + ch] : 0.0f);
    output[base + CHANNELS - 1] = store_value(alpha);
}
