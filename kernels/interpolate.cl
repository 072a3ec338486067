// Triangle interpolation of the deformed lattice onto the output grid.
// Each lattice quad (i, j)-(i+1, j+1) is split into two triangles along the
// diagonal whose ends differ less in colour.  The kernel gathers: each output
// pixel searches the quads near its rest cell, so every pixel is written
// exactly once and none is left as a hole.  Under fold-over the first
// containing triangle in the pixel's search order wins (rest cell, then
// rings outward, row-major within a ring, then triangle 0 before 1); a pixel
// no triangle contains takes the nearest one's clamped barycentric colour.
#pragma OPENCL FP_CONTRACT OFF

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#ifndef OUT_T
#define OUT_T float
#endif

// 0: split along (i,j)-(i+1,j+1); 1: along (i,j+1)-(i+1,j).
__kernel void choose_diagonals(__global const float *colour,
                               __global uchar *diagonal,
                               const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows - 1 || col >= cols - 1) return;
    const int n00 = row * cols + col;
    float main_diff = 0.0f, anti_diff = 0.0f;
    for (int c = 0; c < CHANNELS; ++c) {
        main_diff += fabs(colour[n00 * CHANNELS + c] - colour[(n00 + cols + 1) * CHANNELS + c]);
        anti_diff += fabs(colour[(n00 + 1) * CHANNELS + c] - colour[(n00 + cols) * CHANNELS + c]);
    }
    diagonal[row * (cols - 1) + col] = anti_diff < main_diff ? 1 : 0;
}

inline float cross2(const float2 a, const float2 b) { return a.x * b.y - a.y * b.x; }

// Corner nodes of triangle t (0 or 1) of quad n00 under its diagonal choice.
inline int3 triangle_nodes(const int n00, const int cols, const int anti, const int t)
{
    const int n01 = n00 + 1, n10 = n00 + cols, n11 = n10 + 1;
    if (anti) return t ? (int3)(n01, n11, n10) : (int3)(n00, n01, n10);
    return t ? (int3)(n00, n11, n10) : (int3)(n00, n01, n11);
}

// Per triangle, the affine map from a point to its barycentric weights, so
// the per-pixel test is a few multiply-adds:
//   w_b = m.s2 (p.x - m.s0) + m.s3 (p.y - m.s1),  w_c = m.s4 (...) + m.s5 (...),
//   w_a = 1 - w_b - w_c;  m.s6 = 0 marks a degenerate triangle.
__kernel void triangle_maps(__global const float2 *position,
                            __global const uchar *diagonal,
                            __global float8 *maps,
                            const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows - 1 || col >= cols - 1) return;
    const int quad = row * (cols - 1) + col;
    for (int t = 0; t < 2; ++t) {
        const int3 n = triangle_nodes(row * cols + col, cols, diagonal[quad], t);
        const float2 a = position[n.x], ab = position[n.y] - a, ac = position[n.z] - a;
        const float area = cross2(ab, ac);
        float8 m = (float8)(0.0f);
        m.s0 = a.x; m.s1 = a.y;
        if (fabs(area) >= 1e-12f) {
            m.s2 = ac.y / area;  m.s3 = -ac.x / area;
            m.s4 = -ab.y / area; m.s5 = ab.x / area;
            m.s6 = 1.0f;
        }
        maps[2 * quad + t] = m;
    }
}

inline OUT_T store_value(const float v)
{
#if defined(OUT_UCHAR)
    return convert_uchar_sat_rte(v * 255.0f);
#elif defined(OUT_USHORT)
    return convert_ushort_sat_rte(v * 65535.0f);
#else
    return v;
#endif
}

__kernel void interpolate_lattice(__global const float8 *maps,
                                  __global const uchar *diagonal,
                                  __global const float *colour,
                                  __global OUT_T *output,
                                  const int rows, const int cols,
                                  const int out_rows, const int out_cols,
                                  const float spacing, const int search_rings)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (y >= out_rows || x >= out_cols) return;

    // The lattice frame is fixed (border nodes slide along it); pixels in the
    // half-cell band outside it take the colour at the nearest frame point.
    const float origin = 0.5f * spacing - 0.5f;
    const float px = clamp((float)x, origin, (cols - 0.5f) * spacing - 0.5f);
    const float py = clamp((float)y, origin, (rows - 0.5f) * spacing - 0.5f);
    const int home_col = clamp((int)floor((px - origin) / spacing), 0, cols - 2);
    const int home_row = clamp((int)floor((py - origin) / spacing), 0, rows - 2);

    int best_quad = home_row * (cols - 1) + home_col, best_t = 0;
    float3 best_w = (float3)(1.0f, 0.0f, 0.0f);
    float best_score = -INFINITY;
    bool found = false;
    for (int ring = 0; ring <= search_rings && !found; ++ring) {
        for (int dr = -ring; dr <= ring && !found; ++dr) {
            const int r = home_row + dr;
            if (r < 0 || r >= rows - 1) continue;
            // Interior rows of a ring visit only its two side columns.
            const int dc_step = (dr == -ring || dr == ring) ? 1 : 2 * ring;
            for (int dc = -ring; dc <= ring && !found; dc += dc_step) {
                const int c = home_col + dc;
                if (c < 0 || c >= cols - 1) continue;
                const int quad = r * (cols - 1) + c;
                for (int t = 0; t < 2 && !found; ++t) {
                    const float8 m = maps[2 * quad + t];
                    if (m.s6 == 0.0f) continue;
                    const float dx = px - m.s0, dy = py - m.s1;
                    const float wb = m.s2 * dx + m.s3 * dy;
                    const float wc = m.s4 * dx + m.s5 * dy;
                    const float3 w = (float3)(1.0f - wb - wc, wb, wc);
                    const float score = fmin(w.x, fmin(w.y, w.z));
                    if (score > best_score) {
                        best_score = score; best_w = w; best_quad = quad; best_t = t;
                        found = score >= -1e-5f;
                    }
                }
            }
        }
    }
    if (!found) {
        best_w = fmax(best_w, (float3)(0.0f));
        best_w /= best_w.x + best_w.y + best_w.z;
    }
    const int quad_row = best_quad / (cols - 1), quad_col = best_quad - quad_row * (cols - 1);
    const int3 n = triangle_nodes(quad_row * cols + quad_col, cols, diagonal[best_quad], best_t);
    const int out_index = (y * out_cols + x) * CHANNELS;
    for (int ch = 0; ch < CHANNELS; ++ch) {
        const float value = best_w.x * colour[n.x * CHANNELS + ch]
                          + best_w.y * colour[n.y * CHANNELS + ch]
                          + best_w.z * colour[n.z * CHANNELS + ch];
        output[out_index + ch] = store_value(value);
    }
}
