// Rank-based spring assignment (thesis Table 4.1).
// Horizontal spring (row i, col j) joins nodes (i, j) and (i, j+1): there are
// rows x (cols-1) of them.  Vertical spring (i, j) joins (i, j) and (i+1, j):
// (rows-1) x cols.  A spring's strength is the gradient component along the
// spring, averaged over its two ends: it measures the edge the spring crosses,
// so springs that run along an edge are not elected.  Built with
// -DSPRING_MAGNITUDE it is the gradient magnitude instead (Eq. 4.3 literally).
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

// Strength M(s) and target tangent (unit edge direction, or 0 without gradient).
__kernel void spring_strength(__global const float2 *gradient,
                              __global float *strength_h,
                              __global float *strength_v,
                              __global float2 *tangent_h,
                              __global float2 *tangent_v,
                              const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const float2 ga = gradient[row * cols + col];
    for (int vertical = 0; vertical < 2; ++vertical) {
        if (vertical ? (row + 1 >= rows) : (col + 1 >= cols)) continue;
        const float2 gb = vertical ? gradient[(row + 1) * cols + col]
                                   : gradient[row * cols + col + 1];
#ifdef SPRING_MAGNITUDE
        const float along = 0.5f * (SQRT(ga.x * ga.x + ga.y * ga.y)
                                    + SQRT(gb.x * gb.x + gb.y * gb.y));
#else
        const float along = vertical ? 0.5f * (FABS(ga.y) + FABS(gb.y))
                                     : 0.5f * (FABS(ga.x) + FABS(gb.x));
#endif
        // Gradients have an arbitrary sign in colour: align before summing.
        const float2 g = (ga.x * gb.x + ga.y * gb.y < 0.0f) ? ga - gb : ga + gb;
        const float norm = SQRT(g.x * g.x + g.y * g.y);
        const float2 tangent = norm > 1e-12f ? (float2)(-g.y, g.x) / norm
                                             : (float2)(0.0f, 0.0f);
        if (vertical) {
            strength_v[row * cols + col] = along;
            tangent_v[row * cols + col] = tangent;
        } else {
            strength_h[row * (cols - 1) + col] = along;
            tangent_h[row * (cols - 1) + col] = tangent;
        }
    }
}

typedef struct {
    float rank_top, rank_mid, rest_min, spacing;
    float stiffness, stiffness_weak, damping, damping_weak;
    float min_strength;  // contrast floor: weaker springs are weak whatever their rank
} spring_table;

// Rank = fraction of the other springs in the window that are at least as
// strong (0 = strongest); ties therefore share the weaker rank, so a flat
// area is all weak.  The window holds the springs whose midpoints are within
// 2 nodes (Chebyshev) of this spring's midpoint: 25 of its own orientation and
// 16 of the other in the interior.  A negative strength marks a spring the
// edge election (election.cl) did not keep: it is weak (rank 1) and counts
// with its magnitude in its neighbours' windows, so the rank of the others is
// what it would be without the election.
inline float spring_rank(__global const float *strength_h,
                         __global const float *strength_v,
                         const int rows, const int cols,
                         const int row, const int col, const int vertical,
                         const float min_strength)
{
    const float raw = vertical ? strength_v[row * cols + col]
                               : strength_h[row * (cols - 1) + col];
    const float own = FABS(raw);
    if (raw < 0.0f || own < min_strength) return 1.0f;
    int others = 0, at_least = 0;
    // Same orientation: rows/cols within +-2.
    // Other orientation: for a horizontal spring, vertical springs in rows
    // row-2..row+1 and cols col-1..col+2; for a vertical one, horizontal
    // springs in rows row-1..row+2 and cols col-2..col+1.
    for (int dr = -2; dr <= 2; ++dr) {
        for (int dc = -2; dc <= 2; ++dc) {
            const int r = row + dr, c = col + dc;
            if (dr == 0 && dc == 0) continue;
            if (vertical) {
                if (r < 0 || r >= rows - 1 || c < 0 || c >= cols) continue;
                ++others;
                at_least += FABS(strength_v[r * cols + c]) >= own;
            } else {
                if (r < 0 || r >= rows || c < 0 || c >= cols - 1) continue;
                ++others;
                at_least += FABS(strength_h[r * (cols - 1) + c]) >= own;
            }
        }
    }
    for (int dr = -2; dr <= 1; ++dr) {
        for (int dc = -1; dc <= 2; ++dc) {
            if (vertical) {
                const int r = row + dr + 1, c = col + dc - 1;
                if (r < 0 || r >= rows || c < 0 || c >= cols - 1) continue;
                ++others;
                at_least += FABS(strength_h[r * (cols - 1) + c]) >= own;
            } else {
                const int r = row + dr, c = col + dc;
                if (r < 0 || r >= rows - 1 || c < 0 || c >= cols) continue;
                ++others;
                at_least += FABS(strength_v[r * cols + c]) >= own;
            }
        }
    }
    return others > 0 ? (float)at_least / (float)others : 1.0f;
}

inline float4 spring_parameters(const float rank, const spring_table t)
{
    if (rank <= t.rank_top)
        return (float4)(t.rest_min, t.stiffness, t.damping, rank);
    if (rank < t.rank_mid) {
        const float ramp = (rank - t.rank_top) / (t.rank_mid - t.rank_top);
        return (float4)(t.rest_min + (t.spacing - t.rest_min) * ramp,
                        t.stiffness, t.damping, rank);
    }
    return (float4)(t.spacing, t.stiffness_weak, t.damping_weak, rank);
}

// Spring parameters (rest length, stiffness, damping, rank), per spring.
__kernel void assign_springs(__global const float *strength_h,
                             __global const float *strength_v,
                             __global float4 *params_h,
                             __global float4 *params_v,
                             const int rows, const int cols,
                             const spring_table table)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    if (col + 1 < cols)
        params_h[row * (cols - 1) + col] = spring_parameters(
            spring_rank(strength_h, strength_v, rows, cols, row, col, 0, table.min_strength), table);
    if (row + 1 < rows)
        params_v[row * cols + col] = spring_parameters(
            spring_rank(strength_h, strength_v, rows, cols, row, col, 1, table.min_strength), table);
}

// Painterly warping (thesis ch. 5): springs from a per-pixel (rest length,
// stiffness) map.  A spring takes the mean of its two end pixels' values, so
// a spring inside a region takes the region's values and one that joins two
// regions takes their average.  params = (rest, stiffness, damping, 0).
__kernel void region_springs(__global const float2 *region_map,
                             __global float4 *params_h,
                             __global float4 *params_v,
                             const int rows, const int cols, const float damping)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const float2 here = region_map[row * cols + col];
    if (col + 1 < cols) {
        const float2 m = 0.5f * (here + region_map[row * cols + col + 1]);
        params_h[row * (cols - 1) + col] = (float4)(m.x, m.y, damping, 0.0f);
    }
    if (row + 1 < rows) {
        const float2 m = 0.5f * (here + region_map[(row + 1) * cols + col]);
        params_v[row * cols + col] = (float4)(m.x, m.y, damping, 0.0f);
    }
}
