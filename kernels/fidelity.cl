// Fidelity feedback on the lattice's node colours (issue 6): one step of
// iterative back-projection.  `render` is the deformed lattice interpolated
// at a reduced scale S (S x S output pixels per input pixel, the same lattice
// with positions scaled by S/U), so its block means estimate what each input
// pixel's U x U block of the real output averages to.  Per node:
//   E = mean of render over the node's S x S block,
//   c' = clamp(c + gain (x - E), lo, hi),
// with x the input pixel and [lo, hi] the range of the input's 3x3
// neighbourhood (edge replication), per channel, so the colours never leave
// the input's local range (no ringing, no overshoot).
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#include "blocks.h"

__kernel void fidelity_update(__global const float *source,
                              __global const float *current,
                              __global const float *render,
                              __global float *next,
                              const int rows, const int cols, const int sub,
                              const float gain)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    for (int c = 0; c < CHANNELS; ++c) {
        const float mean = block_mean(render, row, col, cols, sub, c);
        float lo, hi;
        range_3x3(source, row, col, rows, cols, c, &lo, &hi);
        const int i = (row * cols + col) * CHANNELS + c;
        const float corrected = current[i] + gain * (source[i] - mean);
        next[i] = CLAMPF(corrected, lo, hi);
    }
}
