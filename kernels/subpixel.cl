// Sub-pixel edge placement (issue 6): where inside the input pixels an edge
// passes, and an anchor per node that pulls the collapsing gap there rather
// than to wherever the lattice's forces balance.
//
// Crossing of an elected horizontal spring (i, j)-(i, j+1), in node units
// from node j along the row: with the levels L = c(i, j-1) and H = c(i, j+2)
// at the two ends of a 4-pixel window, each pixel's bright fraction is
//   f_k = ((c_k - L) . (H - L)) / |H - L|^2       (colour: projected on H - L)
// and for a straight edge the row's area moment gives its position at the
// row's centre line exactly (an area-downsampled input holds those fractions):
//   t = 1.5 - f_j - f_{j+1},   t in [-0.5, 1.5]   (f clamped to [0, 1]).
// The estimate is used only when the window lies in the lattice, the contrast
// |H - L| is at least `min_contrast`, the raw fractions of the spring's own
// ends lie in [-0.25, 1.25] and rise (f_j <= f_{j+1} + 0.25): a thin line
// (L ~ H), a second edge in the window or texture fail these.  Vertical
// springs are the transpose.
//
// edge_anchors: per node, over its (at most 4) incident elected springs with a
// crossing, the edge line through T = home_a + t U axis with normal n (the
// spring's gradient direction, oriented along the spring's axis; the axis
// itself where the gradient is 0) gives the constraint n.p = n.T - gap for the
// spring's first end a and n.T + gap for its second end b.  The node's anchor
// is the mean of those constraints' quadratic forms times `stiffness`:
//   A = k/m sum n n^T,  b = k/m sum n (n.T -+ gap),   force = b - A p,
// stored as (A.xx, A.xy, A.yy, b.x, b.y, 0, 0, 0); all zero for a node with
// none.  A node slides freely along its edge: only its distance from the line
// is held.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif

inline float node_colour(__global const float *colour, const int cols, const int row,
                         const int col, const int c)
{
    return colour[(row * cols + col) * CHANNELS + c];
}

// Crossing t of the spring from node (row, col) to (row, col) + axis, in node
// units from its first end; returns 0 when there is no reliable estimate.
inline int edge_crossing(__global const float *colour, const int rows, const int cols,
                         const int row, const int col, const int vertical,
                         const float min_contrast, float *t)
{
    const int dr = vertical, dc = 1 - vertical;
    const int r0 = row - dr, c0 = col - dc;             // L
    const int r3 = row + 2 * dr, c3 = col + 2 * dc;     // H
    if (r0 < 0 || c0 < 0 || r3 >= rows || c3 >= cols) return 0;
    float dd = 0.0f, pa = 0.0f, pb = 0.0f;
    for (int c = 0; c < CHANNELS; ++c) {
        const float low = node_colour(colour, cols, r0, c0, c);
        const float d = node_colour(colour, cols, r3, c3, c) - low;
        dd += d * d;
        pa += (node_colour(colour, cols, row, col, c) - low) * d;
        pb += (node_colour(colour, cols, row + dr, col + dc, c) - low) * d;
    }
    if (dd < min_contrast * min_contrast || dd <= 0.0f) return 0;
    const float fa = pa / dd, fb = pb / dd;
    if (fa < -0.25f || fa > 1.25f || fb < -0.25f || fb > 1.25f || fa > fb + 0.25f) return 0;
    *t = 1.5f - CLAMPF(fa, 0.0f, 1.0f) - CLAMPF(fb, 0.0f, 1.0f);
    return 1;
}

__kernel void edge_anchors(__global const float *colour,
                           __global const uchar *elected_h,
                           __global const uchar *elected_v,
                           __global const float2 *tangent_h,
                           __global const float2 *tangent_v,
                           __global float8 *anchor,
                           const int rows, const int cols, const float spacing,
                           const float gap, const float stiffness, const float min_contrast)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    float axx = 0.0f, axy = 0.0f, ayy = 0.0f, bx = 0.0f, by = 0.0f;
    int count = 0;
    // Fixed order: left, right, up, down.  (sr, sc): the spring's first node.
    for (int k = 0; k < 4; ++k) {
        const int vertical = k >> 1;
        const int second = (k & 1) == 0;        // this node is the spring's end b
        const int sr = vertical && second ? row - 1 : row;
        const int sc = !vertical && second ? col - 1 : col;
        if (sr < 0 || sc < 0) continue;
        if (vertical ? sr + 1 >= rows : sc + 1 >= cols) continue;
        const int s = vertical ? sr * cols + sc : sr * (cols - 1) + sc;
        if (!(vertical ? elected_v[s] : elected_h[s])) continue;
        float t;
        if (!edge_crossing(colour, rows, cols, sr, sc, vertical, min_contrast, &t)) continue;
        const float2 tangent = vertical ? tangent_v[s] : tangent_h[s];
        // Gradient direction (tangent.y, -tangent.x), oriented along the axis.
        float2 n = (float2)(tangent.y, -tangent.x);
        const float along = vertical ? n.y : n.x;
        if (along < 0.0f) n = -n;
        if (along == 0.0f) n = vertical ? (float2)(0.0f, 1.0f) : (float2)(1.0f, 0.0f);
        const float2 home_a = (float2)((sc + 0.5f) * spacing - 0.5f,
                                       (sr + 0.5f) * spacing - 0.5f);
        const float2 cross = vertical ? (float2)(home_a.x, home_a.y + t * spacing)
                                      : (float2)(home_a.x + t * spacing, home_a.y);
        const float level = n.x * cross.x + n.y * cross.y + (second ? gap : -gap);
        axx += n.x * n.x; axy += n.x * n.y; ayy += n.y * n.y;
        bx += n.x * level; by += n.y * level;
        ++count;
    }
    const float w = count > 0 ? stiffness / (float)count : 0.0f;
    anchor[row * cols + col] = (float8)(w * axx, w * axy, w * ayy, w * bx, w * by,
                                        0.0f, 0.0f, 0.0f);
}
