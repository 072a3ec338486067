// Bilateral roundup filter (thesis §3.2.2-3.2.3), one work-item per output pixel.
//
// Centre c (a pixel of the centre plane, `scale` times the sample plane) has
// colour I(c) and position X(c) = ((x + 0.5) / U - 0.5, (y + 0.5) / U - 0.5)
// in sample-plane pixels (U = 1: the pixel itself).  The sampling region is
// the REGION x REGION square of sample pixels centred on the sample nearest
// to X(c) (round half up), clipped to the image.  Every sample p gets
//     W(p) = alpha * 255 |I(p) - I(c)| + |X(p) - X(c)| (+ gamma * 255 |G(p)|)
// (Euclidean over all channels; G the Sobel gradient of the sample plane);
// the n samples with the smallest W (ties: lower row-major index first) are
// averaged, all channels alike.  With fewer than n samples in the clipped
// region, all of them are averaged.
//
// Exact selection without sorting: W >= 0, so its bit pattern orders like the
// value.  Bisection on the bits finds T, the n-th smallest W; the output sums
// the samples below T plus the first ties at T in index order.
//
// Speed (PoCL on CPUs): `roundup_planes` first copies the sample plane into
// one padded plane per channel (plus, with EDGE_PENALTY, a plane of the edge
// term gamma * 255 |G|), so that `roundup` loads a row of the region as
// vectors of VW consecutive samples (NV vectors per row).  For power-of-two
// scales `roundup_distances` tabulates |X(p) - X(c)| (exact there, see it).
// The weights of the whole region stay in private vectors; the bisection
// counts them vector-wise; the chosen samples become a bit mask and are
// summed one by one in row-major order.  Every weight, the selection and the
// float sum are the same operations, in the same order, as in the plain
// one-sample-at-a-time loop, so the output is the same bit for bit.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#ifndef REGION
#error "build with -DREGION=odd side of the sampling region"
#endif
#include "store.h"

#define HALF (REGION / 2)

#if REGION <= 4
#define VW 4
#elif REGION <= 8
#define VW 8
#else
#define VW 16
#endif
#define NV ((REGION + VW - 1) / VW)
#define ROW_BITS (NV * VW)  // 4, 8, 16 or 32
#define ROWS_PER_WORD (64 / ROW_BITS)
#define WORDS ((REGION + ROWS_PER_WORD - 1) / ROWS_PER_WORD)

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define floatV CAT(float, VW)
#define uintV CAT(uint, VW)
#define intV CAT(int, VW)
#define VLOAD CAT(vload, VW)
#define AS_UINTV CAT(as_uint, VW)
#define CONVERT_FLOATV CAT(convert_float, VW)

// PoCL's min, max, select and vloadn are library calls that its compiler
// does not inline; these spell them out (clang: an unaligned vector type).
// (The ternary works lane-wise on vectors.)
#if defined(__clang__) && defined(PIXMIG_POCL)  // (builtins.h)
#define CTZ64(u) __builtin_ctzl(u)
typedef float floatV_unaligned __attribute__((ext_vector_type(VW), aligned(4)));
#define LOADV(p) (*(const __global floatV_unaligned *)(p))
#else
#define CTZ64(u) (63 - (int)clz((u) & (0ul - (u))))
#define LOADV(p) VLOAD(0, p)
#endif

// Lane-wise correctly rounded square root (SQRT on every lane; clang turns
// the lanes back into one vector instruction).
#if VW == 4
inline floatV vsqrt(const floatV v)
{
    return (floatV)(SQRT(v.s0), SQRT(v.s1), SQRT(v.s2), SQRT(v.s3));
}
inline int hsum(const intV v) { const int2 a = v.lo + v.hi; return a.x + a.y; }
inline uint hmin(const uintV v) { const uint2 a = IMIN(v.lo, v.hi); return IMIN(a.x, a.y); }
inline uint hmax(const uintV v) { const uint2 a = IMAX(v.lo, v.hi); return IMAX(a.x, a.y); }
inline uint hor(const uintV v) { const uint2 a = v.lo | v.hi; return a.x | a.y; }
#define LANES ((intV)(0, 1, 2, 3))
#define LANE_BITS ((uintV)(1, 2, 4, 8))
#elif VW == 8
inline floatV vsqrt(const floatV v)
{
    return (floatV)(SQRT(v.s0), SQRT(v.s1), SQRT(v.s2), SQRT(v.s3),
                    SQRT(v.s4), SQRT(v.s5), SQRT(v.s6), SQRT(v.s7));
}
inline int hsum(const intV v)
{
    const int4 a = v.lo + v.hi; const int2 b = a.lo + a.hi; return b.x + b.y;
}
inline uint hmin(const uintV v)
{
    const uint4 a = IMIN(v.lo, v.hi); const uint2 b = IMIN(a.lo, a.hi); return IMIN(b.x, b.y);
}
inline uint hmax(const uintV v)
{
    const uint4 a = IMAX(v.lo, v.hi); const uint2 b = IMAX(a.lo, a.hi); return IMAX(b.x, b.y);
}
inline uint hor(const uintV v)
{
    const uint4 a = v.lo | v.hi; const uint2 b = a.lo | a.hi; return b.x | b.y;
}
#define LANES ((intV)(0, 1, 2, 3, 4, 5, 6, 7))
#define LANE_BITS ((uintV)(1, 2, 4, 8, 16, 32, 64, 128))
#else
inline floatV vsqrt(const floatV v)
{
    return (floatV)(SQRT(v.s0), SQRT(v.s1), SQRT(v.s2), SQRT(v.s3),
                    SQRT(v.s4), SQRT(v.s5), SQRT(v.s6), SQRT(v.s7),
                    SQRT(v.s8), SQRT(v.s9), SQRT(v.sa), SQRT(v.sb),
                    SQRT(v.sc), SQRT(v.sd), SQRT(v.se), SQRT(v.sf));
}
inline int hsum(const intV v)
{
    const int8 a = v.lo + v.hi; const int4 b = a.lo + a.hi; const int2 c = b.lo + b.hi;
    return c.x + c.y;
}
inline uint hmin(const uintV v)
{
    const uint8 a = IMIN(v.lo, v.hi); const uint4 b = IMIN(a.lo, a.hi);
    const uint2 c = IMIN(b.lo, b.hi); return IMIN(c.x, c.y);
}
inline uint hmax(const uintV v)
{
    const uint8 a = IMAX(v.lo, v.hi); const uint4 b = IMAX(a.lo, a.hi);
    const uint2 c = IMAX(b.lo, b.hi); return IMAX(c.x, c.y);
}
inline uint hor(const uintV v)
{
    const uint8 a = v.lo | v.hi; const uint4 b = a.lo | a.hi; const uint2 c = b.lo | b.hi;
    return c.x | c.y;
}
#define LANES ((intV)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#define LANE_BITS ((uintV)(1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048, 4096, 8192, \
                           16384, 32768))
#endif

// Bit j set where lane j of the comparison result `c` (-1 or 0) is true.
inline uint lane_bits(const intV c)
{
    return hor(AS_UINTV(c) & LANE_BITS);
}

// Lane comparisons as bit masks (bit j: lane j of a <= t, a < t, a == t).
// On PoCL with AVX-512 they are one compare into a mask register each
// (clang's x86 builtins; predicates 2, 1, 0: LE, LT, EQ), and the bisection
// counts with popcounts of them; elsewhere lane_bits of the vector compare
// (-DPIXMIG_NO_KMASK forces that; tests/test_roundup.py compares the two).
#if defined(__clang__) && defined(PIXMIG_POCL) && defined(__AVX512F__) \
    && defined(__AVX512VL__) && !defined(PIXMIG_NO_KMASK)
#define KMASK 1
#if VW == 4
typedef int kmask_vec __attribute__((vector_size(16)));
#define KCMP(a, t, p) ((uint)__builtin_ia32_ucmpd128_mask((kmask_vec)(a), (kmask_vec)(uintV)(t), \
                                                          p, (unsigned char)0xf))
#elif VW == 8
typedef int kmask_vec __attribute__((vector_size(32)));
#define KCMP(a, t, p) ((uint)__builtin_ia32_ucmpd256_mask((kmask_vec)(a), (kmask_vec)(uintV)(t), \
                                                          p, (unsigned char)0xff))
#else
typedef int kmask_vec __attribute__((vector_size(64)));
#define KCMP(a, t, p) ((uint)__builtin_ia32_ucmpd512_mask((kmask_vec)(a), (kmask_vec)(uintV)(t), \
                                                          p, (unsigned short)0xffff))
#endif
#define LE_BITS(a, t) KCMP(a, t, 2)
#define LT_BITS(a, t) KCMP(a, t, 1)
#define EQ_BITS(a, t) KCMP(a, t, 0)
#define POPCOUNT(u) __builtin_popcount(u)
#else
#define LE_BITS(a, t) lane_bits((a) <= (uintV)(t))
#define LT_BITS(a, t) lane_bits((a) < (uintV)(t))
#define EQ_BITS(a, t) lane_bits((a) == (uintV)(t))
#endif

// The sample plane as padded planes: plane ch (0 <= ch < CHANNELS) holds
// channel ch, plane CHANNELS (EDGE_PENALTY only) gamma255 * |G|; each plane
// is s_rows x pitch, pitch >= s_cols + ROW_BITS (a row's vector loads stay in it), the
// padding zero.
// Global size (pitch, s_rows).
__kernel void roundup_planes(__global const float *samples,   // s_rows x s_cols x CHANNELS
#ifdef EDGE_PENALTY
                             __global const float2 *gradient, // s_rows x s_cols
#endif
                             __global float *planes,
                             const int s_rows, const int s_cols, const int pitch,
                             const float gamma255)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (y >= s_rows || x >= pitch) return;
    const int plane = s_rows * pitch;
    const int at = y * pitch + x;
    const int inside = x < s_cols;
    const int from = (y * s_cols + (inside ? x : 0)) * CHANNELS;
    for (int ch = 0; ch < CHANNELS; ++ch)
        planes[ch * plane + at] = inside ? samples[from + ch] : 0.0f;
#ifdef EDGE_PENALTY
    const float2 g = gradient[y * s_cols + (inside ? x : 0)];
    planes[CHANNELS * plane + at] = inside ? gamma255 * SQRT(g.x * g.x + g.y * g.y) : 0.0f;
#endif
}

// |X(p) - X(c)| for power-of-two scales U, where X(c) is exact in float, so
// that the float X(p) - X(c) depends only on the offsets: entry ((py *
// phases + px) * REGION + i) * ROW_BITS + j (phases = U) is the distance
// from the centre pixel (x, y) = (U nc + px, U nr + py) to the sample
// (nr - HALF + i, nc - HALF + j), computed as `roundup` does, so bit for bit
// the same.
// Global size (ROW_BITS, REGION, phases * phases).
__kernel void roundup_distances(__global float *distances, const int scale, const int phases)
{
    const int j = get_global_id(0), i = get_global_id(1), p = get_global_id(2);
    const int px = p % phases, py = p / phases;
    // X(c) - (nc, nr), exact like X(c) itself.
    const float cx = ((float)px + 0.5f) / scale - 0.5f;
    const float cy = ((float)py + 0.5f) / scale - 0.5f;
    const float dx = (float)(j - HALF) - cx, dy = (float)(i - HALF) - cy;
    const float dx2 = dx * dx, dy2 = dy * dy;
    distances[(p * REGION + i) * ROW_BITS + j] = SQRT(dx2 + dy2);
}

__kernel void roundup(__global const float *samples,   // s_rows x s_cols x CHANNELS
                      __global const float *planes,    // from roundup_planes
                      __global const float *centres,   // c_rows x c_cols x CHANNELS
                      __global OUT_T *output,          // c_rows x c_cols x CHANNELS
                      const int s_rows, const int s_cols,
                      const int c_rows, const int c_cols, const int pitch,
                      const int scale, const int mask, const float alpha255,
                      __global const float *distances, // from roundup_distances
                      const int phases,                // 0: no table
                      const float lower,               // a lower bound of the n-th smallest W
                      const int block_half)            // (side - 1) / 2 of the bounding block
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (y >= c_rows || x >= c_cols) return;

    float centre[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch)
        centre[ch] = centres[(y * c_cols + x) * CHANNELS + ch];
    const float cx = (x + 0.5f) / scale - 0.5f;
    const float cy = (y + 0.5f) / scale - 0.5f;
    // Nearest sample, round half up: floor(X + 0.5) = floor((2x + 1) / 2U).
    const int nr = IMIN((2 * y + 1) / (2 * scale), s_rows - 1);
    const int nc = IMIN((2 * x + 1) / (2 * scale), s_cols - 1);
    const int r_lo = IMAX(nr - HALF, 0), r_hi = IMIN(nr + HALF, s_rows - 1);
    const int c_lo = IMAX(nc - HALF, 0), c_hi = IMIN(nc + HALF, s_cols - 1);
    const int width = c_hi - c_lo + 1, height = r_hi - r_lo + 1;
    const int m = width * height;
    const int plane = s_rows * pitch;

    intV valid[NV], in_block[NV];
    floatV dx2[NV];
    for (int v = 0; v < NV; ++v) {
        const intV column = LANES + (c_lo + v * VW);
        valid[v] = column <= (intV)c_hi;
        in_block[v] = (column >= (intV)(nc - block_half)) & (column <= (intV)(nc + block_half));
        const floatV dx = CONVERT_FLOATV(column) - (floatV)cx;
        dx2[v] = dx * dx;
    }
    // The block of (2 block_half + 1)^2 >= mask samples around the nearest one,
    // where it lies in the region and on the image: the n-th smallest W is at
    // most the block's largest.
    const int block_on_image = block_half <= HALF && nr >= block_half
                               && nr + block_half < s_rows && nc >= block_half
                               && nc + block_half < s_cols;

    // Unclipped on the top and left, with a table: |X(p) - X(c)| from it.
    __global const float *table = 0;
    const int px = x - scale * nc, py = y - scale * nr;  // 0 <= px, py < scale
    if (phases > 0 && c_lo == nc - HALF && r_lo == nr - HALF && px < phases && py < phases)
        table = distances + (py * phases + px) * (REGION * ROW_BITS);

    // Weight bits of the region's rows i0..i1 (rows outside them are never
    // read).  Every W is at least its position distance, so at least |dy|
    // (less float rounding: the 1e-5 margin); where the block bounds the
    // n-th smallest W from above (on the image, n < m), rows with |dy| beyond
    // the block's largest W hold no weight at or below the threshold and are
    // neither computed nor counted: the block's rows come first, then the rows
    // next to them while they may hold one.  The same samples are chosen.
    const int n = IMIN(mask, m);
    const int bounded = block_on_image && n < m;
    uintV w[REGION][NV];
    uintV vmin = (uintV)0xffffffffu, vmax = (uintV)0u, bmax = (uintV)0u;
#define WEIGHT_ROW(i_)                                                              \
    {                                                                               \
        const int ri = (i_);                                                         \
        const int r = r_lo + ri;                                                     \
        const int row_in_block = r >= nr - block_half && r <= nr + block_half;      \
        const float dy = (float)r - cy;                                             \
        const floatV dy2 = (floatV)(dy * dy);                                       \
        for (int v = 0; v < NV; ++v) {                                              \
            const int at = r * pitch + c_lo + v * VW;                               \
            floatV d2 = (floatV)0.0f;                                               \
            _Pragma("unroll")                                                       \
            for (int ch = 0; ch < CHANNELS; ++ch) {                                 \
                const floatV d = LOADV(planes + ch * plane + at) - (floatV)centre[ch]; \
                d2 += d * d;                                                        \
            }                                                                       \
            const floatV position = table ? LOADV(table + ri * ROW_BITS + v * VW)    \
                                          : vsqrt(dx2[v] + dy2);                    \
            floatV weight = (floatV)alpha255 * vsqrt(d2) + position;                \
            WEIGHT_EDGE                                                             \
            const uintV bits = AS_UINTV(weight);                                    \
            const uintV keep = AS_UINTV(valid[v]);                                  \
            w[ri][v] = bits | ~keep;                                                 \
            vmin = IMIN(vmin, w[ri][v]);                                             \
            vmax = IMAX(vmax, bits & keep);                                         \
            const intV block = row_in_block ? in_block[v] : (intV)0;                \
            bmax = IMAX(bmax, bits & AS_UINTV(block));                              \
        }                                                                           \
    }
#ifdef EDGE_PENALTY
#define WEIGHT_EDGE weight += LOADV(planes + CHANNELS * plane + at);
#else
#define WEIGHT_EDGE
#endif
    int i0 = bounded ? nr - block_half - r_lo : 0;
    int i1 = bounded ? nr + block_half - r_lo : height - 1;
    for (int i = i0; i <= i1; ++i) WEIGHT_ROW(i);
    if (bounded) {
        const float reach = as_float(hmax(bmax));  // the block's largest W
        while (i0 > 0 && FABS((float)(r_lo + i0 - 1) - cy) * 0.99999f <= reach) {
            --i0;
            WEIGHT_ROW(i0);
        }
        while (i1 < height - 1 && FABS((float)(r_lo + i1 + 1) - cy) * 0.99999f <= reach) {
            ++i1;
            WEIGHT_ROW(i1);
        }
    }
#undef WEIGHT_ROW
#undef WEIGHT_EDGE
    const uint w_min = hmin(vmin), w_max = hmax(vmax);
    const uint w_block = block_on_image ? hmax(bmax) : 0xffffffffu;

    // Smallest t with #{w <= t} >= n.  `inclusive` short-cuts the search when
    // some t has exactly n weights at or below it: then those are the mask.
    // The search starts from [max(w_min, lower), min(w_max, w_block)].  On a
    // plain pass (scale 1) the block is often exactly the mask, so the first
    // probe is w_block itself rather than a bound that no probe would reach.
    const uint lower_bits = as_uint(lower);
    uint lo = IMAX(w_min, lower_bits), hi = w_max;
    int probe = scale == 1 && w_block < hi;
    hi = probe ? hi : IMIN(hi, w_block);
    int inclusive = (n == m);
    if (inclusive) lo = hi = w_max;
    // Branch-free updates: the bounds jump unpredictably.
    while (lo < hi) {
        const uint mid = probe ? w_block : lo + (hi - lo) / 2u;
        probe = 0;
#ifdef KMASK
        int count = 0;
        for (int i = i0; i <= i1; ++i)
            for (int v = 0; v < NV; ++v) count += POPCOUNT(LE_BITS(w[i][v], mid));
#else
        intV counts = (intV)0;
        for (int i = i0; i <= i1; ++i)
            for (int v = 0; v < NV; ++v) counts -= w[i][v] <= (uintV)mid;
        const int count = hsum(counts);
#endif
        const int hit = count == n, above = count > n;
        inclusive |= hit;
        lo = hit ? mid : above ? lo : mid + 1u;
        hi = (hit | above) ? mid : hi;
    }
    const uint threshold = lo;
    int ties = 0;  // ties at the threshold still to take, in index order
    if (!inclusive) {
        intV below = (intV)0;
        for (int i = i0; i <= i1; ++i)
            for (int v = 0; v < NV; ++v) below -= w[i][v] < (uintV)threshold;
        ties = n - hsum(below);
    }

    // The chosen samples as bits, row-major: bit j of row i is the sample
    // (r_lo + i, c_lo + j); ROW_BITS bits a row, ROWS_PER_WORD rows a ulong.
    ulong chosen[WORDS];
    for (int q = 0; q < WORDS; ++q) chosen[q] = 0ul;
    POCL_UNROLL  // the chosen-row loop (REGION rows)
    for (int i = 0; i < REGION; ++i) {
        if (i < i0 || i > i1) continue;  // not computed: above the threshold
        ulong row = 0ul;
        for (int v = 0; v < NV; ++v) {
            const uint valid_bits = lane_bits(valid[v]);
            uint bits = (inclusive ? LE_BITS(w[i][v], threshold) : LT_BITS(w[i][v], threshold))
                        & valid_bits;
            if (ties > 0) {
                uint tied = EQ_BITS(w[i][v], threshold) & valid_bits;
                while (ties > 0 && tied) {
                    const uint low = tied & (0u - tied);
                    bits |= low;
                    tied ^= low;
                    --ties;
                }
            }
            row |= (ulong)bits << (v * VW);
        }
        chosen[i / ROWS_PER_WORD] |= row << ((i % ROWS_PER_WORD) * ROW_BITS);
    }

    // Sum them in row-major order: exactly n bits are set.
    float acc[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] = 0.0f;
    int q = 0;
    ulong word = chosen[0];
    for (int k = 0; k < n; ++k) {
        while (word == 0ul && q < WORDS - 1) word = chosen[++q];
        const int bit = q * 64 + CTZ64(word);
        word &= word - 1ul;
        const int r = r_lo + (int)((uint)bit / ROW_BITS), c = c_lo + (int)((uint)bit % ROW_BITS);
        const int base = (r * s_cols + c) * CHANNELS;
        for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] += samples[base + ch];
    }
    const int out_index = (y * c_cols + x) * CHANNELS;
    for (int ch = 0; ch < CHANNELS; ++ch)
        output[out_index + ch] = store_value(acc[ch] / (float)n);
}
