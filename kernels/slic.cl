// SLIC superpixels (Achanta et al. 2012) with the thesis's weights, colours
// on 0-255 against (m / S) times the distance in px.  The terms are combined
// as Achanta et al. do, D = sqrt(d_rgb^2 + ((m / S) d_xy)^2), or with
// -DSLIC_SUM added as the thesis's Eq. 5.1 writes them.
// Gather form, as in gSLIC (Ren and Reid 2011): a pixel compares itself with
// the centres of the 3 x 3 grid cells around its own cell, so the assignment
// needs no atomics, and every centre's members lie in the 3 x 3 cells around
// its cell, which bounds the window its sums scan.  Sums run in a fixed order:
// the labels are the same from run to run.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n (the colour buffer's channels)"
#endif
#if !defined(COLOURS) || (COLOURS != 1 && COLOURS != 3)
#error "build with -DCOLOURS=1 or 3 (the channels that take part)"
#endif

// A centre is y, x, then COLOURS colour values (the buffer's 0-1 scale).
#define CENTRE (2 + COLOURS)
// A strip's partial sums: member count, sums of y and x relative to the
// window's first row and column (small, so float keeps them exact), colours.
#define PARTIAL (3 + COLOURS)

// colour_weight = 255 (d_rgb on 0-255 from 0-1 colours); spatial_weight = m / S.
// cell_index: the grid row of every image row, then the grid column of every
// image column (a table: integer division does not vectorise on PoCL).
__kernel void slic_assign(__global const float *colour,
                          __global const float *centres,
                          __global const int *cell_index,
                          __global int *labels,
                          const int rows, const int cols,
                          const int cell_rows, const int cell_cols,
                          const float colour_weight, const float spatial_weight)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int pixel = row * cols + col;
    const int home_r = cell_index[row];
    const int home_c = cell_index[rows + col];
    // The pixel's colour in scalars: private arrays keep PoCL from vectorising.
    const float c0 = colour[pixel * CHANNELS];
#if COLOURS == 3
    const float c1 = colour[pixel * CHANNELS + 1];
    const float c2 = colour[pixel * CHANNELS + 2];
#endif
    float best = INFINITY;
    int label = 0;
    // A fixed 3 x 3 loop with the cells clamped to the grid: the same control
    // flow in every work-item; a clamped duplicate has the same distance, so
    // it never displaces the first.
    POCL_UNROLL
    for (int dr = -1; dr <= 1; ++dr) {
        const int cr = ICLAMP(home_r + dr, 0, cell_rows - 1);
        POCL_UNROLL
        for (int dc = -1; dc <= 1; ++dc) {
            const int cc = ICLAMP(home_c + dc, 0, cell_cols - 1);
            const int k = cr * cell_cols + cc;
            __global const float *centre = centres + k * CENTRE;
            const float d0 = c0 - centre[2];
#if COLOURS == 3
            const float d1 = c1 - centre[3];
            const float d2 = c2 - centre[4];
            const float colour2 = d0 * d0 + d1 * d1 + d2 * d2;
#else
            const float colour2 = d0 * d0;
#endif
            const float dy = (float)row - centre[0];
            const float dx = (float)col - centre[1];
#ifdef SLIC_SUM
            const float distance = colour_weight * SQRT(colour2)
                                 + spatial_weight * SQRT(dy * dy + dx * dx);
#else
            // The square of Achanta et al.'s D: the same order, one root fewer.
            const float distance = colour_weight * colour_weight * colour2
                                 + spatial_weight * spatial_weight * (dy * dy + dx * dx);
#endif
            // Strict: of equal distances the first in this fixed order wins.
            const int nearer = distance < best;
            best = nearer ? distance : best;
            label = nearer ? k : label;
        }
    }
    labels[pixel] = label;
}

// One work-item per strip of a centre's window: the sums over `strip` rows of the
// centre's window.  window = first row, end row, first column, end column.
__kernel void slic_strip_sums(__global const float *colour,
                              __global const int *labels,
                              __global const int4 *windows,
                              __global float *partials,
                              const int cols, const int centre_count,
                              const int strips, const int strip)
{
    const int item = get_global_id(0);
    if (item >= strips * centre_count) return;
    const int k = item / strips;
    const int s = item - k * strips;
    const int4 window = windows[k];
    float count = 0.0f;
    float sum_y = 0.0f;
    float sum_x = 0.0f;
    float sum_colour[COLOURS];
    for (int ch = 0; ch < COLOURS; ++ch) sum_colour[ch] = 0.0f;
    const int end = IMIN(window.x + (s + 1) * strip, window.y);
    for (int row = window.x + s * strip; row < end; ++row) {
        for (int col = window.z; col < window.w; ++col) {
            const int pixel = row * cols + col;
            const float member = labels[pixel] == k ? 1.0f : 0.0f;
            count += member;
            sum_y += member * (float)(row - window.x);
            sum_x += member * (float)(col - window.z);
            for (int ch = 0; ch < COLOURS; ++ch)
                sum_colour[ch] += member * colour[pixel * CHANNELS + ch];
        }
    }
    __global float *out = partials + ((long)k * strips + s) * PARTIAL;
    out[0] = count;
    out[1] = sum_y;
    out[2] = sum_x;
    for (int ch = 0; ch < COLOURS; ++ch) out[3 + ch] = sum_colour[ch];
}

// One work-item per centre: the centroid of its members; a centre with none
// keeps its place and colour.
__kernel void slic_update(__global const float *partials,
                          __global const int4 *windows,
                          __global float *centres,
                          const int centre_count, const int strips)
{
    const int k = get_global_id(0);
    if (k >= centre_count) return;
    __global const float *part = partials + (long)k * strips * PARTIAL;
    float count = 0.0f;
    float sum_y = 0.0f;
    float sum_x = 0.0f;
    float sum_colour[COLOURS];
    for (int ch = 0; ch < COLOURS; ++ch) sum_colour[ch] = 0.0f;
    for (int s = 0; s < strips; ++s) {
        count += part[s * PARTIAL];
        sum_y += part[s * PARTIAL + 1];
        sum_x += part[s * PARTIAL + 2];
        for (int ch = 0; ch < COLOURS; ++ch) sum_colour[ch] += part[s * PARTIAL + 3 + ch];
    }
    if (count == 0.0f) return;
    const int4 window = windows[k];
    __global float *centre = centres + k * CENTRE;
    centre[0] = (float)window.x + sum_y / count;
    centre[1] = (float)window.z + sum_x / count;
    for (int ch = 0; ch < COLOURS; ++ch) centre[2 + ch] = sum_colour[ch] / count;
}
