// Sobel gradient (thesis Eq. 4.1-4.3) of an interleaved float image.
// Colour-aware: per-channel Sobel responses are combined through the Di Zenzo
// structure tensor, so iso-luminant edges (red against green) are still found.
// For one channel this is exactly the textbook Sobel (Gx, Gy).
// Borders replicate the edge pixel.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif

inline float pixel_at(__global const float *colour, int row, int col,
                      int rows, int cols, int channel)
{
    row = ICLAMP(row, 0, rows - 1);
    col = ICLAMP(col, 0, cols - 1);
    return colour[(row * cols + col) * CHANNELS + channel];
}

__kernel void sobel_gradient(__global const float *colour,
                             __global float2 *gradient,
                             const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;

    float sxx = 0.0f, syy = 0.0f, sxy = 0.0f, sum_x = 0.0f, sum_y = 0.0f;
    float gx = 0.0f, gy = 0.0f;
    for (int c = 0; c < CHANNELS; ++c) {
        const float nw = pixel_at(colour, row - 1, col - 1, rows, cols, c);
        const float n  = pixel_at(colour, row - 1, col,     rows, cols, c);
        const float ne = pixel_at(colour, row - 1, col + 1, rows, cols, c);
        const float w  = pixel_at(colour, row,     col - 1, rows, cols, c);
        const float e  = pixel_at(colour, row,     col + 1, rows, cols, c);
        const float sw = pixel_at(colour, row + 1, col - 1, rows, cols, c);
        const float s  = pixel_at(colour, row + 1, col,     rows, cols, c);
        const float se = pixel_at(colour, row + 1, col + 1, rows, cols, c);
        gx = (ne + 2.0f * e + se) - (nw + 2.0f * w + sw);
        gy = (sw + 2.0f * s + se) - (nw + 2.0f * n + ne);
        sxx += gx * gx;
        syy += gy * gy;
        sxy += gx * gy;
        sum_x += gx;
        sum_y += gy;
    }
#if CHANNELS == 1
    gradient[row * cols + col] = (float2)(gx, gy);
#else
    // Largest eigenvalue and its eigenvector of [[sxx, sxy], [sxy, syy]].
    const float half_diff = 0.5f * (sxx - syy);
    const float lambda = 0.5f * (sxx + syy) + SQRT(half_diff * half_diff + sxy * sxy);
    float2 u = (float2)(sxy, lambda - sxx);
    const float2 v = (float2)(lambda - syy, sxy);
    // Squared lengths spelled out: dot() may be fused into FMAs on some devices.
    if (v.x * v.x + v.y * v.y > u.x * u.x + u.y * u.y) u = v;
    float norm = SQRT(u.x * u.x + u.y * u.y);
    if (norm <= 1e-20f) {
        // Isotropic or empty tensor: fall back to the summed response.
        u = (float2)(sum_x, sum_y);
        norm = SQRT(u.x * u.x + u.y * u.y);
        if (norm <= 1e-20f) { u = (float2)(1.0f, 0.0f); norm = 1.0f; }
    }
    u = u / norm;
    // The eigenvector has no sign; take the one the channels agree with.
    if (u.x * sum_x + u.y * sum_y < 0.0f) u = -u;
    gradient[row * cols + col] = SQRT(lambda) * u;
#endif
}
