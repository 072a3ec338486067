// Cumulative range geodesic filter (thesis §3.2.1, Eq. 3.1; Mould 2013), one
// work-item per output pixel.
//
// Centre 0 is a pixel of the centre plane (`scale` times the sample plane)
// with colour I(0).  The seed is the sample nearest to its position
// X(0) = ((x + 0.5) / U - 0.5, (y + 0.5) / U - 0.5) in sample pixels (round
// half up, as in roundup.cl; U = 1: the pixel itself).  The mask grows over
// the sample plane's 4-neighbours by Dijkstra's algorithm: the seed costs 0,
// reaching h from a mask pixel g costs
//     cost(g) + (|I(h) - I(0)| + gamma |I(h) - I(g)|)
// (Euclidean over all channels), a candidate's cost is lowered whenever it is
// reached more cheaply before it is popped, and each step pops the candidate
// with the smallest (cost, row-major index) into the mask.  After `mask` pops
// (or when no candidate is left: an image of fewer pixels) the output is the
// mean colour of the mask, all channels alike.  The colour scale (0-1 here,
// 0-255 in the thesis) multiplies every cost alike, so it does not change the
// mask.
//
// Bound: none beyond the algorithm's own.  Every mask pixel joins through a
// 4-path of mask pixels, so a mask of n lies within Chebyshev (and Manhattan)
// radius n - 1 of the seed, its candidates within radius n; nothing clips it.
// State per work-item, in private arrays sized by MASK_CAP (a power of two
// >= mask, chosen by the host):
//   * a binary min-heap of (cost bits << 32 | index) with lazy deletion: a
//     lowered cost pushes a new entry and the stale one is skipped when
//     popped.  Only mask pixels push (<= 4 each), so 4 * MASK_CAP + 4 entries
//     always suffice.  Costs are >= 0, so their bits order like the values
//     and one 64-bit compare applies the (cost, index) tie rule.
//   * an open-addressing hash table (8 * MASK_CAP slots, linear probing) from
//     pixel index to best cost, -1 once popped.  At most 3 * mask + 2 pixels
//     are ever seen, so the table stays under 40% full.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#ifndef MASK_CAP
#error "build with -DMASK_CAP=power of two >= mask"
#endif
#ifndef TABLE_BITS
#error "build with -DTABLE_BITS=log2(8 * MASK_CAP)"
#endif
#include "store.h"

#define HEAP_CAP (4 * MASK_CAP + 4)
#define TABLE_SIZE (1 << TABLE_BITS)  // 8 * MASK_CAP
#define TABLE_MASK (TABLE_SIZE - 1)
#define DONE (-1.0f)

inline uint table_hash(const int index)
{
    // Fibonacci hashing: the top bits of the product mix rows and columns.
    return ((uint)index * 2654435769u) >> (32 - TABLE_BITS);
}

__kernel void geodesic(__global const float *samples,   // s_rows x s_cols x CHANNELS
                       __global const float *centres,   // c_rows x c_cols x CHANNELS
                       __global OUT_T *output,          // c_rows x c_cols x CHANNELS
                       const int s_rows, const int s_cols,
                       const int c_rows, const int c_cols,
                       const int scale, const int mask, const float gamma)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (y >= c_rows || x >= c_cols) return;

    float centre[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch)
        centre[ch] = centres[(y * c_cols + x) * CHANNELS + ch];
    const int nr = min((2 * y + 1) / (2 * scale), s_rows - 1);
    const int nc = min((2 * x + 1) / (2 * scale), s_cols - 1);
    const int seed = nr * s_cols + nc;

    int keys[TABLE_SIZE];
    float best[TABLE_SIZE];
    for (int k = 0; k < TABLE_SIZE; ++k) keys[k] = -1;
    ulong heap[HEAP_CAP];

    uint slot = table_hash(seed);
    keys[slot] = seed;
    best[slot] = 0.0f;
    heap[0] = (ulong)(uint)seed;  // cost 0
    int size = 1;

    float acc[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] = 0.0f;
    int taken = 0;

    while (size > 0) {
        const ulong top = heap[0];
        // Pop: sift the last entry down from the root.
        --size;
        if (size > 0) {
            const ulong item = heap[size];
            int i = 0;
            for (;;) {
                const int l = 2 * i + 1;
                if (l >= size) break;
                const int r = l + 1;
                const int m = (r < size && heap[r] < heap[l]) ? r : l;
                if (heap[m] >= item) break;
                heap[i] = heap[m];
                i = m;
            }
            heap[i] = item;
        }
        const int g = (int)(uint)top;
        const float cost = as_float((uint)(top >> 32));
        slot = table_hash(g);
        while (keys[slot] != g) slot = (slot + 1u) & TABLE_MASK;
        if (best[slot] != cost) continue;  // stale entry, or already in the mask
        best[slot] = DONE;

        float colour_g[CHANNELS];
        const int g_base = g * CHANNELS;
        for (int ch = 0; ch < CHANNELS; ++ch) {
            colour_g[ch] = samples[g_base + ch];
            acc[ch] += colour_g[ch];
        }
        if (++taken == mask) break;

        const int gr = g / s_cols;
        const int gc = g - gr * s_cols;
        for (int k = 0; k < 4; ++k) {
            // Up, left, right, down.
            const int hr = gr + (k == 0 ? -1 : (k == 3 ? 1 : 0));
            const int hc = gc + (k == 1 ? -1 : (k == 2 ? 1 : 0));
            if (hr < 0 || hr >= s_rows || hc < 0 || hc >= s_cols) continue;
            const int h = hr * s_cols + hc;
            slot = table_hash(h);
            int key;
            while ((key = keys[slot]) != h && key != -1) slot = (slot + 1u) & TABLE_MASK;
            if (key == h && best[slot] == DONE) continue;
            const int h_base = h * CHANNELS;
            float d0 = 0.0f, dg = 0.0f;
            for (int ch = 0; ch < CHANNELS; ++ch) {
                const float v = samples[h_base + ch];
                const float a = v - centre[ch];
                const float b = v - colour_g[ch];
                d0 += a * a;
                dg += b * b;
            }
            const float reach = cost + (SQRT(d0) + gamma * SQRT(dg));
            if (key == h && !(reach < best[slot])) continue;
            keys[slot] = h;
            best[slot] = reach;
            if (size >= HEAP_CAP) continue;  // cannot happen: see the header
            // Push: sift up.
            const ulong item = ((ulong)as_uint(reach) << 32) | (ulong)(uint)h;
            int i = size++;
            while (i > 0) {
                const int parent = (i - 1) >> 1;
                if (heap[parent] <= item) break;
                heap[i] = heap[parent];
                i = parent;
            }
            heap[i] = item;
        }
    }

    // The mean, correctly rounded in practice: OpenCL's float division may be
    // 2.5 ulp off, so one fma step corrects the quotient (a constant mask then
    // averages to exactly its colour).
    const int out_index = (y * c_cols + x) * CHANNELS;
    const float count = (float)taken;
    const float inv = 1.0f / count;
    for (int ch = 0; ch < CHANNELS; ++ch) {
        const float q = acc[ch] * inv;
        output[out_index + ch] = store_value(fma(fma(-q, count, acc[ch]), inv, q));
    }
}
