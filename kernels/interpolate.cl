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

// Barycentric weights of p in (a, b, c); false for a degenerate triangle.
inline bool barycentric(const float2 p, const float2 a, const float2 b,
                        const float2 c, float3 *w)
{
    const float area = cross2(b - a, c - a);
    if (fabs(area) < 1e-12f) return false;
    const float wb = cross2(p - a, c - a) / area;
    const float wc = cross2(b - a, p - a) / area;
    *w = (float3)(1.0f - wb - wc, wb, wc);
    return true;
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

__kernel void interpolate_lattice(__global const float2 *position,
                                  __global const float *colour,
                                  __global const uchar *diagonal,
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
    const float2 p = (float2)(
        clamp((float)x, origin, (cols - 0.5f) * spacing - 0.5f),
        clamp((float)y, origin, (rows - 0.5f) * spacing - 0.5f));
    const int home_col = clamp((int)floor((p.x - origin) / spacing), 0, cols - 2);
    const int home_row = clamp((int)floor((p.y - origin) / spacing), 0, rows - 2);

    const int home_node = home_row * cols + home_col;
    int best_node[3] = {home_node, home_node, home_node};
    float3 best_w = (float3)(1.0f, 0.0f, 0.0f);
    float best_score = -INFINITY;
    bool found = false;
    for (int ring = 0; ring <= search_rings && !found; ++ring) {
        for (int dr = -ring; dr <= ring && !found; ++dr) {
            const int r = home_row + dr;
            if (r < 0 || r >= rows - 1) continue;
            // Interior rows of a ring visit only its two side columns.
            const int dc_step = (dr == -ring || dr == ring) ? 1 : max(2 * ring, 1);
            for (int dc = -ring; dc <= ring && !found; dc += dc_step) {
                const int c = home_col + dc;
                if (c < 0 || c >= cols - 1) continue;
                const int n00 = r * cols + c;
                const int n01 = n00 + 1, n10 = n00 + cols, n11 = n10 + 1;
                int tri[2][3];
                if (diagonal[r * (cols - 1) + c]) {
                    tri[0][0] = n00; tri[0][1] = n01; tri[0][2] = n10;
                    tri[1][0] = n01; tri[1][1] = n11; tri[1][2] = n10;
                } else {
                    tri[0][0] = n00; tri[0][1] = n01; tri[0][2] = n11;
                    tri[1][0] = n00; tri[1][1] = n11; tri[1][2] = n10;
                }
                for (int t = 0; t < 2 && !found; ++t) {
                    float3 w;
                    if (!barycentric(p, position[tri[t][0]], position[tri[t][1]],
                                     position[tri[t][2]], &w)) continue;
                    const float score = fmin(w.x, fmin(w.y, w.z));
                    if (score > best_score) {
                        best_score = score; best_w = w;
                        best_node[0] = tri[t][0]; best_node[1] = tri[t][1]; best_node[2] = tri[t][2];
                        found = score >= -1e-6f;
                    }
                }
            }
        }
    }
    if (!found) {
        best_w = fmax(best_w, (float3)(0.0f));
        best_w /= best_w.x + best_w.y + best_w.z;
    }
    const int out_index = (y * out_cols + x) * CHANNELS;
    for (int ch = 0; ch < CHANNELS; ++ch) {
        const float value = best_w.x * colour[best_node[0] * CHANNELS + ch]
                          + best_w.y * colour[best_node[1] * CHANNELS + ch]
                          + best_w.z * colour[best_node[2] * CHANNELS + ch];
        output[out_index + ch] = store_value(value);
    }
}
