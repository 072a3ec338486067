// Bilateral roundup filter (thesis §3.2.2-3.2.3), one work-item per output pixel.
//
// Centre c (a pixel of the centre plane, `scale` times the sample plane) has
// colour I(c) and position X(c) = ((x + 0.5) / U - 0.5, (y + 0.5) / U - 0.5)
// in sample-plane pixels (U = 1: the pixel itself).  The sampling region is
// the REGION x REGION square of sample pixels centred on the sample nearest
// to X(c) (round half up), clipped to the image.  Every sample p gets
//     W(p) = alpha * 255 |I(p) - I(c)| + |X(p) - X(c)| (+ gamma * 255 |G(p)|)
// (Euclidean over all channels; G the Sobel gradient of the sample plane);
// the n samples with the smallest W (ties: lower row-major index first) are
// averaged, all channels alike.  With fewer than n samples in the clipped
// region, all of them are averaged.
//
// Exact selection without sorting: W >= 0, so its bit pattern orders like the
// value.  Bisection on the bits finds T, the n-th smallest W; the output sums
// the samples below T plus the first ties at T in index order.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#ifndef REGION
#error "build with -DREGION=odd side of the sampling region"
#endif
#include "store.h"

#define HALF (REGION / 2)

__kernel void roundup(__global const float *samples,   // s_rows x s_cols x CHANNELS
                      __global const float *centres,   // c_rows x c_cols x CHANNELS
#ifdef EDGE_PENALTY
                      __global const float2 *gradient, // s_rows x s_cols
#endif
                      __global OUT_T *output,          // c_rows x c_cols x CHANNELS
                      const int s_rows, const int s_cols,
                      const int c_rows, const int c_cols,
                      const int scale, const int mask,
                      const float alpha255, const float gamma255)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (y >= c_rows || x >= c_cols) return;

    float centre[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch)
        centre[ch] = centres[(y * c_cols + x) * CHANNELS + ch];
    const float cx = (x + 0.5f) / scale - 0.5f;
    const float cy = (y + 0.5f) / scale - 0.5f;
    // Nearest sample, round half up: floor(X + 0.5) = floor((2x + 1) / 2U).
    const int nr = min((2 * y + 1) / (2 * scale), s_rows - 1);
    const int nc = min((2 * x + 1) / (2 * scale), s_cols - 1);
    const int r_lo = max(nr - HALF, 0), r_hi = min(nr + HALF, s_rows - 1);
    const int c_lo = max(nc - HALF, 0), c_hi = min(nc + HALF, s_cols - 1);

    uint w[REGION * REGION];
    int m = 0;
    uint w_min = 0xffffffffu, w_max = 0u;
    for (int r = r_lo; r <= r_hi; ++r) {
        const float dy = (float)r - cy;
        for (int c = c_lo; c <= c_hi; ++c) {
            const float dx = (float)c - cx;
            const int base = (r * s_cols + c) * CHANNELS;
            float d2 = 0.0f;
            for (int ch = 0; ch < CHANNELS; ++ch) {
                const float d = samples[base + ch] - centre[ch];
                d2 += d * d;
            }
            float weight = alpha255 * SQRT(d2) + SQRT(dx * dx + dy * dy);
#ifdef EDGE_PENALTY
            const float2 g = gradient[r * s_cols + c];
            weight += gamma255 * SQRT(g.x * g.x + g.y * g.y);
#endif
            const uint bits = as_uint(weight);
            w[m++] = bits;
            w_min = min(w_min, bits);
            w_max = max(w_max, bits);
        }
    }
    const int n = min(mask, m);

    // Smallest t with #{w <= t} >= n.  `inclusive` short-cuts the search when
    // some t has exactly n weights at or below it: then those are the mask.
    uint lo = w_min, hi = w_max;
    int inclusive = (n == m);
    if (inclusive) lo = w_max;
    while (lo < hi) {
        const uint mid = lo + (hi - lo) / 2u;
        int count = 0;
        for (int k = 0; k < m; ++k) count += (w[k] <= mid);
        if (count == n) { lo = mid; inclusive = 1; break; }
        if (count > n) hi = mid; else lo = mid + 1u;
    }
    const uint threshold = lo;
    int ties = 0;  // ties at the threshold still to take, in index order
    if (!inclusive) {
        int below = 0;
        for (int k = 0; k < m; ++k) below += (w[k] < threshold);
        ties = n - below;
    }

    float acc[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] = 0.0f;
    int k = 0;
    for (int r = r_lo; r <= r_hi; ++r) {
        for (int c = c_lo; c <= c_hi; ++c, ++k) {
            const uint bits = w[k];
            int take = inclusive ? (bits <= threshold) : (bits < threshold);
            if (!take && bits == threshold && ties > 0) { take = 1; --ties; }
            if (take) {
                const int base = (r * s_cols + c) * CHANNELS;
                for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] += samples[base + ch];
            }
        }
    }
    const int out_index = (y * c_cols + x) * CHANNELS;
    for (int ch = 0; ch < CHANNELS; ++ch)
        output[out_index + ch] = store_value(acc[ch] / (float)n);
}
