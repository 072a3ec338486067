// Input-grid helpers shared by the feedback kernels (fidelity.cl,
// backproject.cl): a node's block mean in a render at sub x sub pixels per
// input pixel, and the range of its 3x3 input neighbourhood (edge replication).
#ifndef PIXMIG_BLOCKS_H
#define PIXMIG_BLOCKS_H
#include "builtins.h"

inline float block_mean(__global const float *render, const int row, const int col,
                        const int cols, const int sub, const int c)
{
    const int out_cols = cols * sub;
    float sum = 0.0f;
    for (int y = 0; y < sub; ++y)
        for (int x = 0; x < sub; ++x)
            sum += render[((row * sub + y) * out_cols + col * sub + x) * CHANNELS + c];
    return sum * (1.0f / (float)(sub * sub));
}

inline void range_3x3(__global const float *source, const int row, const int col,
                      const int rows, const int cols, const int c, float *lo, float *hi)
{
    float l = INFINITY, h = -INFINITY;
    for (int dr = -1; dr <= 1; ++dr)
        for (int dc = -1; dc <= 1; ++dc) {
            const int r = ICLAMP(row + dr, 0, rows - 1), k = ICLAMP(col + dc, 0, cols - 1);
            const float v = source[(r * cols + k) * CHANNELS + c];
            l = FMIN(l, v); h = FMAX(h, v);
        }
    *lo = l; *hi = h;
}
#endif
