// Watercolor filter (thesis ch. 5, after Bousseau et al. 2006): a
// morphological closing then opening flattens the image into pigment-like
// patches; optionally paper grain, pigment turbulence and edge darkening then
// modulate the pigment density.  Interleaved float images, CHANNELS per pixel;
// borders replicate the edge pixel.  Everything is a pure function of its
// inputs and the integer seed, so results are deterministic.
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#include "store.h"

// One axis of a square grey-level erosion (take_max 0) or dilation (1):
// output(i) = min or max of input(clamp(i + k)), k in [-radius_lo, radius_hi].
// A square window separates exactly into a row pass and a column pass, and
// clamping each axis is scipy's mode='nearest'.  Even sizes are asymmetric:
// the caller picks radius_lo/radius_hi to match scipy's origin convention.
__kernel void min_max_pass(__global const float *input, __global float *output,
                           const int rows, const int cols,
                           const int radius_lo, const int radius_hi,
                           const int axis, const int take_max)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;

    // Pixel step along the axis and the range of in-image offsets: clamping
    // the window to the image equals replicating the edge for min and max.
    const int along = axis == 0 ? row : col;
    const int extent = axis == 0 ? rows : cols;
    const int step = axis == 0 ? cols * CHANNELS : CHANNELS;
    const int first = max(along - radius_lo, 0) - along;
    const int last = min(along + radius_hi, extent - 1) - along;
    const int base = (row * cols + col) * CHANNELS;

    float acc[CHANNELS];
    for (int c = 0; c < CHANNELS; ++c) acc[c] = input[base + first * step + c];
    if (take_max) {
        for (int k = first + 1; k <= last; ++k)
            for (int c = 0; c < CHANNELS; ++c)
                acc[c] = FMAX(acc[c], input[base + k * step + c]);
    } else {
        for (int k = first + 1; k <= last; ++k)
            for (int c = 0; c < CHANNELS; ++c)
                acc[c] = FMIN(acc[c], input[base + k * step + c]);
    }
    for (int c = 0; c < CHANNELS; ++c) output[base + c] = acc[c];
}

// ---- Value noise -----------------------------------------------------------
// Lattice values come from an integer hash of (x, y, octave, seed), so the
// fields need no host data and no shared state.  mix is Wellons' "lowbias32",
// a bijection of uint: distinct seeds give distinct octave keys.

inline uint mix(uint h)
{
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return h;
}

inline uint octave_key(const uint seed, const uint octave)
{
    return mix(mix(seed) + 0x9e3779b9u * (octave + 1u));
}

// Lattice value in [0, 1 - 2^-24]: the top 24 bits are exact in a float.
inline float lattice_value(const uint key, const int ix, const int iy)
{
    return (float)(mix(mix(key ^ (uint)ix) + (uint)iy) >> 8) * (1.0f / 16777216.0f);
}

// Floor division by a positive period, and the position inside the cell as a
// fraction (exact: periods are small powers of two).
inline int cell_of(const int a, const int period)
{
    return (a >= 0 ? a : a - period + 1) / period;
}

inline float fade(const float t)
{
    return t * t * (3.0f - 2.0f * t);  // smoothstep; exact for t = k / 2^n, n <= 6
}

// Bilinear interpolation, smoothstep-weighted, of the lattice around the
// integer point (u, v) with cells of pu x pv pixels.
inline float value_noise(const uint key, const int u, const int v, const int pu, const int pv)
{
    const int iu = cell_of(u, pu), iv = cell_of(v, pv);
    const float su = fade((float)(u - iu * pu) / (float)pu);
    const float sv = fade((float)(v - iv * pv) / (float)pv);
    const float a = lattice_value(key, iu, iv), b = lattice_value(key, iu + 1, iv);
    const float c = lattice_value(key, iu, iv + 1), d = lattice_value(key, iu + 1, iv + 1);
    const float top = a + (b - a) * su;
    const float bottom = c + (d - c) * su;
    return top + (bottom - top) * sv;
}

#define PAPER_OCTAVES 4
#define PAPER_PERIOD 4       // finest period in pixels; each octave doubles it
#define FIBRE_OCTAVE 4u
#define FIBRE_ALONG 32       // fibres run diagonally: long in x + y,
#define FIBRE_ACROSS 4       // thin in x - y
#define FIBRE_WEIGHT 0.25f
#define TURBULENCE_OCTAVE0 8u
#define TURBULENCE_OCTAVES 4
#define TURBULENCE_PERIOD 64 // coarsest period; each octave halves it

// Paper grain: fBm dominated by its finest octave (weights 1, 1/2, 1/4, 1/8
// for periods 4, 8, 16, 32 px), blended with diagonal fibres.  In [0, 1).
inline float paper_at(const uint seed, const int x, const int y)
{
    float sum = 0.0f, weight = 1.0f, total = 0.0f;
    int period = PAPER_PERIOD;
    for (int o = 0; o < PAPER_OCTAVES; ++o) {
        sum += weight * value_noise(octave_key(seed, (uint)o), x, y, period, period);
        total += weight;
        weight *= 0.5f;
        period *= 2;
    }
    const float fibre = value_noise(octave_key(seed, FIBRE_OCTAVE), x + y, x - y,
                                    FIBRE_ALONG, FIBRE_ACROSS);
    return (1.0f - FIBRE_WEIGHT) * (sum / total) + FIBRE_WEIGHT * fibre;
}

// Perlin's turbulence: sum of |noise| in [-1, 1] over octaves of periods 64,
// 32, 16, 8 px with weights 1, 1/2, 1/4, 1/8, normalised.  In [0, 1].
inline float turbulence_at(const uint seed, const int x, const int y)
{
    float sum = 0.0f, weight = 1.0f, total = 0.0f;
    int period = TURBULENCE_PERIOD;
    for (int o = 0; o < TURBULENCE_OCTAVES; ++o) {
        const float n = value_noise(octave_key(seed, TURBULENCE_OCTAVE0 + (uint)o), x, y,
                                    period, period);
        sum += weight * FABS(2.0f * n - 1.0f);
        total += weight;
        weight *= 0.5f;
        period /= 2;
    }
    return sum / total;
}

// Both fields, one float each per pixel (for tests and other stages).
__kernel void noise_fields(__global float *paper, __global float *turbulence,
                           const int rows, const int cols, const uint seed)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    paper[row * cols + col] = paper_at(seed, col, row);
    turbulence[row * cols + col] = turbulence_at(seed, col, row);
}

// ---- Pigment density -------------------------------------------------------

// Luminance with scikit-image's rgb2gray weights; grey (+alpha) is channel 0.
inline float luminance_at(__global const float *colour, int row, int col,
                          const int rows, const int cols)
{
    row = clamp(row, 0, rows - 1);
    col = clamp(col, 0, cols - 1);
    const int i = (row * cols + col) * CHANNELS;
#if CHANNELS >= 3
    return 0.2125f * colour[i] + 0.7154f * colour[i + 1] + 0.0721f * colour[i + 2];
#else
    return colour[i];
#endif
}

// Edge darkening term: Sobel gradient magnitude of the luminance over 4, so
// a full black/white step gives 1; clamped to [0, 1].
inline float edge_at(__global const float *colour, const int row, const int col,
                     const int rows, const int cols)
{
    const float nw = luminance_at(colour, row - 1, col - 1, rows, cols);
    const float n  = luminance_at(colour, row - 1, col,     rows, cols);
    const float ne = luminance_at(colour, row - 1, col + 1, rows, cols);
    const float w  = luminance_at(colour, row,     col - 1, rows, cols);
    const float e  = luminance_at(colour, row,     col + 1, rows, cols);
    const float sw = luminance_at(colour, row + 1, col - 1, rows, cols);
    const float s  = luminance_at(colour, row + 1, col,     rows, cols);
    const float se = luminance_at(colour, row + 1, col + 1, rows, cols);
    const float gx = (ne + 2.0f * e + se) - (nw + 2.0f * w + sw);
    const float gy = (sw + 2.0f * s + se) - (nw + 2.0f * n + ne);
    return CLAMPF(SQRT(gx * gx + gy * gy) * 0.25f, 0.0f, 1.0f);
}

// Bousseau's density modification C' = C - (C - C^2)(d - 1), clamped to
// [0, 1], with d - 1 = paper_strength (paper - 1/2) + turbulence_strength
// (turbulence - 1/2) + edge_strength * edge.  Alpha (the last of 2 or 4
// channels) is copied: pigment density does not change coverage.  A zero
// strength skips its field, which leaves d - 1 unchanged (0 * x is +-0).
__kernel void pigment_density(__global const float *colour, __global float *output,
                              const int rows, const int cols, const uint seed,
                              const float paper_strength, const float turbulence_strength,
                              const float edge_strength)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;

    float excess = 0.0f;  // d - 1
    if (paper_strength != 0.0f)
        excess += paper_strength * (paper_at(seed, col, row) - 0.5f);
    if (turbulence_strength != 0.0f)
        excess += turbulence_strength * (turbulence_at(seed, col, row) - 0.5f);
    if (edge_strength != 0.0f)
        excess += edge_strength * edge_at(colour, row, col, rows, cols);

    const int base = (row * cols + col) * CHANNELS;
#if CHANNELS == 2 || CHANNELS == 4
    const int colours = CHANNELS - 1;
    output[base + colours] = colour[base + colours];
#else
    const int colours = CHANNELS;
#endif
    for (int c = 0; c < colours; ++c) {
        const float v = colour[base + c];
        output[base + c] = CLAMPF(v - (v - v * v) * excess, 0.0f, 1.0f);
    }
}

// The float result in the output type, through the shared quantising store.
__kernel void store_image(__global const float *input, __global OUT_T *output, const int count)
{
    const int i = get_global_id(0);
    if (i < count) output[i] = store_value(input[i]);
}
