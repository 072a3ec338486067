// Honest edge election (issue 6): before the rank (springs.cl), a spring keeps
// its strength only if the colour step across it is an edge, else its
// strength becomes 0, so that flat and gently shaded areas elect no springs.
//
// The step across a horizontal spring (i, j) -> (i, j+1) is, per channel,
//   d_c = (1 2 1)/4 over rows i-1, i, i+1 of (c(., j+1) - c(., j)),
// with edge replication, and D = sqrt(sum_c d_c^2); vertical springs are the
// transpose.  The spring is elected when
//   D >= floor                              (contrast floor), and
//   D >= peak * max(D(j-2), D(j+2))         (a peak along the spring's own
//                                            direction: a ramp has D(j) ~ D(j+-2),
//                                            an edge has D(j+-2) ~ 0),
// where D(j+-2) are the steps across the springs two nodes before and after
// (0 beyond the lattice).  An edge that falls inside a pixel gives two
// neighbouring steps; neither suppresses the other.
//
// elect_springs writes the elected flag per spring; gate_springs then keeps a
// spring's (Sobel) strength where an elected spring of either orientation
// has its midpoint within Chebyshev distance `reach` (node units) of this
// spring's midpoint, and negates it elsewhere: the rank (springs.cl) makes a
// negative spring weak but still counts its magnitude in its neighbours'
// windows.  With reach 0 only elected springs can be strong; with reach >= 1
// the rank of the thesis still shapes each edge (its Sobel neighbours keep
// their partial collapse), but an area with no elected spring nearby is all
// weak springs.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif

inline float px(__global const float *colour, int row, int col, const int rows,
                const int cols, const int c)
{
    row = ICLAMP(row, 0, rows - 1);
    col = ICLAMP(col, 0, cols - 1);
    return colour[(row * cols + col) * CHANNELS + c];
}

// Step across the spring from node (row, col) to (row, col) + (dr, dc), where
// (dr, dc) is (0, 1) or (1, 0); 0 when either end is outside the lattice.
inline float step_across(__global const float *colour, const int rows, const int cols,
                         const int row, const int col, const int vertical)
{
    const int r1 = row + vertical, c1 = col + 1 - vertical;
    if (row < 0 || col < 0 || r1 >= rows || c1 >= cols) return 0.0f;
    const int pr = 1 - vertical, pc = vertical;   // perpendicular offset
    float sum = 0.0f;
    for (int c = 0; c < CHANNELS; ++c) {
        const float d = (px(colour, r1 - pr, c1 - pc, rows, cols, c)
                         - px(colour, row - pr, col - pc, rows, cols, c))
                      + 2.0f * (px(colour, r1, c1, rows, cols, c)
                                - px(colour, row, col, rows, cols, c))
                      + (px(colour, r1 + pr, c1 + pc, rows, cols, c)
                         - px(colour, row + pr, col + pc, rows, cols, c));
        const float q = 0.25f * d;
        sum += q * q;
    }
    return SQRT(sum);
}

__kernel void elect_springs(__global const float *colour,
                            __global uchar *elected_h,
                            __global uchar *elected_v,
                            const int rows, const int cols,
                            const float floor_, const float peak)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    for (int vertical = 0; vertical < 2; ++vertical) {
        if (vertical ? (row + 1 >= rows) : (col + 1 >= cols)) continue;
        const int dr = vertical ? 2 : 0, dc = vertical ? 0 : 2;
        const float own = step_across(colour, rows, cols, row, col, vertical);
        const float before = step_across(colour, rows, cols, row - dr, col - dc, vertical);
        const float after = step_across(colour, rows, cols, row + dr, col + dc, vertical);
        const int keep = own >= floor_ && own >= peak * FMAX(before, after);
        if (vertical) elected_v[row * cols + col] = (uchar)keep;
        else elected_h[row * (cols - 1) + col] = (uchar)keep;
    }
}

// Midpoints, in doubled node units: horizontal (2i, 2j + 1), vertical (2i + 1, 2j).
__kernel void gate_springs(__global const uchar *elected_h,
                           __global const uchar *elected_v,
                           __global const float *strength_h,
                           __global const float *strength_v,
                           __global float *gated_h,
                           __global float *gated_v,
                           const int rows, const int cols, const int reach)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    for (int vertical = 0; vertical < 2; ++vertical) {
        if (vertical ? (row + 1 >= rows) : (col + 1 >= cols)) continue;
        const int my = 2 * row + vertical, mx = 2 * col + 1 - vertical;
        int near = 0;
        // Horizontal springs (r, c): |2r - my| <= 2 reach, |2c + 1 - mx| <= 2 reach.
        for (int r = (my - 2 * reach + 1) >> 1; !near && 2 * r <= my + 2 * reach; ++r) {
            if (r < 0 || r >= rows) continue;
            for (int c = (mx - 2 * reach - 1 + 1) >> 1; 2 * c + 1 <= mx + 2 * reach; ++c) {
                if (c < 0 || c >= cols - 1 || 2 * c + 1 < mx - 2 * reach) continue;
                if (elected_h[r * (cols - 1) + c]) { near = 1; break; }
            }
        }
        // Vertical springs (r, c): |2r + 1 - my| <= 2 reach, |2c - mx| <= 2 reach.
        for (int r = (my - 2 * reach) >> 1; !near && 2 * r + 1 <= my + 2 * reach; ++r) {
            if (r < 0 || r >= rows - 1 || 2 * r + 1 < my - 2 * reach) continue;
            for (int c = (mx - 2 * reach + 1) >> 1; 2 * c <= mx + 2 * reach; ++c) {
                if (c < 0 || c >= cols) continue;
                if (elected_v[r * cols + c]) { near = 1; break; }
            }
        }
        if (vertical) {
            const int s = row * cols + col;
            gated_v[s] = near ? strength_v[s] : -strength_v[s];
        } else {
            const int s = row * (cols - 1) + col;
            gated_h[s] = near ? strength_h[s] : -strength_h[s];
        }
    }
}
