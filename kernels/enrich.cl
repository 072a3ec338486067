// Post-filtering texture enrichment (thesis section 3.2.3, Eq. 3.3-3.5).
//
// m grey textures T_i (0-255 scale) are stored as tiles, one after another,
// in one float buffer; texture i is looked up at (y mod rows_i, x mod cols_i),
// so every tile repeats over the image from its top-left corner.  For each
// pixel with intensity I (0-255):
//     L_i     = 255 i / (m - 1)                      lookup intensities
//     R       = 256 / (m - 1) * k                    Eq. 3.5
//     phi_i   = 1 - |L_i - I| / R if |L_i - I| < R, else 0      Eq. 3.4
//     Delta I = sum_i (T_i - mean_i) phi_i / sum_i phi_i        Eq. 3.3
// and every colour channel (not alpha) gets strength * Delta I / 255 (the
// image is 0-1 on the device).  Textures are centred at their means so the
// enrichment adds detail without shifting the brightness.  Interleaved float
// images, CHANNELS per pixel.  Generated textures are periodic tiles hashed
// from an integer key on the device, so nothing has to be downloaded.
#pragma OPENCL FP_CONTRACT OFF
#include "hash.h"
#include "builtins.h"

#ifndef CHANNELS
#error "build with -DCHANNELS=n"
#endif
#include "store.h"

// ---- Weights (Eq. 3.4 and 3.5) ---------------------------------------------

// Intensity on the 0-255 scale: scikit-image's rgb2gray weights for 3-4
// channels, channel 0 for grey (+alpha); clamped to [0, 255] so that the
// weights never all vanish (floats may lie outside 0-1).
inline float intensity_at(__global const float *colour, const int base)
{
#if CHANNELS >= 3
    const float lum = 0.2125f * colour[base] + 0.7154f * colour[base + 1]
                      + 0.0721f * colour[base + 2];
#else
    const float lum = colour[base];
#endif
    return CLAMPF(lum * 255.0f, 0.0f, 255.0f);
}

// phi_i before normalisation; 0 at and beyond the range (continuous there).
inline float texture_weight(const float intensity, const int i, const int m, const float range)
{
    const float lookup = (float)(255 * i) / (float)(m - 1);
    const float distance = FABS(lookup - intensity);
    return distance < range ? 1.0f - distance / range : 0.0f;
}

// The normalised weights of every texture at every pixel, m floats a pixel
// (for tests and inspection).
__kernel void texture_weights(__global const float *colour, __global float *weights,
                              const int rows, const int cols, const int m, const float range)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int pixel = row * cols + col;
    const float intensity = intensity_at(colour, pixel * CHANNELS);
    float total = 0.0f;
    for (int i = 0; i < m; ++i)
        total += texture_weight(intensity, i, m, range);
    for (int i = 0; i < m; ++i)
        weights[pixel * m + i] = texture_weight(intensity, i, m, range) / total;
}

// ---- Enrichment (Eq. 3.3) ----------------------------------------------------
// layout[i] = (offset into tiles, tile rows, tile cols, mirrored) of the texture
// with lookup intensity L_i; means[i] its mean.  scale = strength / 255.
// A mirrored tile (a photograph, not one of the periodic generated tiles)
// repeats reflected, period 2 x its size, so its edges meet without a seam.
inline int tile_index(const int at, const int size, const int mirrored)
{
    const int period = mirrored ? 2 * size : size;
    const int t = at % period;
    return t < size ? t : period - 1 - t;
}

// row0: the image's first row in the whole picture (bands of one picture).
// Colours are clamped to [low, high]: the picture's own range, widened to 0-1,
// so the texture cannot push an in-range float image out of 0-1 (integer
// outputs saturate there anyway).
__kernel void enrich(__global const float *colour, __global float *output,
                     __global const float *tiles, __global const int4 *layout,
                     __global const float *means, const int rows, const int cols,
                     const int m, const float range, const float scale, const int row0,
                     const float low, const float high)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int base = (row * cols + col) * CHANNELS;
    const float intensity = intensity_at(colour, base);

    float total = 0.0f, sum = 0.0f;
    for (int i = 0; i < m; ++i) {
        const float phi = texture_weight(intensity, i, m, range);
        if (phi > 0.0f) {
            const int4 tile = layout[i];
            // row0 reduced first: row0 + row could pass INT_MAX.
            const int period_y = tile.w ? 2 * tile.y : tile.y;
            const int y = tile_index(row0 % period_y + row, tile.y, tile.w);
            const float t = tiles[tile.x + y * tile.z + tile_index(col, tile.z, tile.w)];
            sum += phi * (t - means[i]);
            total += phi;
        }
    }
    const float change = scale * (sum / total);

#if CHANNELS == 2 || CHANNELS == 4
    const int colours = CHANNELS - 1;
    const float alpha = colour[base + colours];
    output[base + colours] = alpha;
    if (alpha <= 0.0f) {  // fully transparent: no texture, colour 0 (as every output stores it)
        for (int c = 0; c < colours; ++c) output[base + c] = 0.0f;
        return;
    }
#else
    const int colours = CHANNELS;
#endif
    for (int c = 0; c < colours; ++c)
        output[base + c] = CLAMPF(colour[base + c] + change, low, high);
}

// ---- Generated textures --------------------------------------------------------
// Integer hash: Wellons' lowbias32 (as kernels/watercolor.cl).  A texture's
// key comes from the seed and its place in the list; sub_key gives each
// octave or layer its own key.


inline uint sub_key(const uint key, const uint layer)
{
    return mix(key + 0x9e3779b9u * (layer + 1u));
}

// Lattice value in [0, 1 - 2^-24] at non-negative integer (i, j).
inline float lattice_value(const uint key, const int i, const int j)
{
    return (float)(mix(mix(key ^ (uint)i) + (uint)j) >> 8) * (1.0f / 16777216.0f);
}

inline float fade(const float t)
{
    return t * t * (3.0f - 2.0f * t);
}

// Periodic value noise at non-negative integer (u, v), cells pu x pv pixels,
// the lattice wrapping after nu x nv cells: smoothstep-weighted bilinear
// interpolation of the four lattice values around the point.
inline float value_noise(const uint key, const int u, const int v, const int pu, const int pv,
                         const int nu, const int nv)
{
    const int iu = u / pu, iv = v / pv;
    const float su = fade((float)(u - iu * pu) / (float)pu);
    const float sv = fade((float)(v - iv * pv) / (float)pv);
    const int i0 = iu % nu, i1 = (iu + 1) % nu, j0 = iv % nv, j1 = (iv + 1) % nv;
    const float a = lattice_value(key, i0, j0), b = lattice_value(key, i1, j0);
    const float c = lattice_value(key, i0, j1), d = lattice_value(key, i1, j1);
    const float top = a + (b - a) * su;
    const float bottom = c + (d - c) * su;
    return top + (bottom - top) * sv;
}

#define NOISE_OCTAVES 6       // periods 64, 32, 16, 8, 4, 2 px, weights 1, 1/2, ...
#define NOISE_PERIOD 64
#define CANVAS_PITCH 8        // thread spacing in pixels
#define PAPER_FIBRE_ALONG 32  // fibre cells: long along the fibre,
#define PAPER_FIBRE_ACROSS 2  // thin across it
#define PAPER_FIBRE_POWER 8   // sharpens the ridges into thin fibres

// "noise": fractal (fBm) value noise, coarse octaves strongest.  In [0, 1).
inline float noise_at(const uint key, const int x, const int y, const int size)
{
    float sum = 0.0f, weight = 1.0f, total = 0.0f;
    int period = NOISE_PERIOD;
    for (int o = 0; o < NOISE_OCTAVES; ++o) {
        sum += weight * value_noise(sub_key(key, (uint)o), x, y, period, period,
                                    size / period, size / period);
        total += weight;
        weight *= 0.5f;
        period /= 2;
    }
    return sum / total;
}

// "canvas": a plain weave.  Threads CANVAS_PITCH px apart; in cell (cx, cy)
// the vertical thread lies on top when cx + cy is odd, else the horizontal
// one.  The top thread is a parabolic bump across (4 f (1 - f)), shaded
// along its length (0.6 + 0.4 * 4 g (1 - g), dipping where it passes under),
// with a per-thread tone (0.85-1) and 15% per-pixel grain.  In [0, 1).
inline float canvas_at(const uint key, const int x, const int y, const int size)
{
    const int cx = x / CANVAS_PITCH, cy = y / CANVAS_PITCH;
    const float fx = ((float)(x - cx * CANVAS_PITCH) + 0.5f) / (float)CANVAS_PITCH;
    const float fy = ((float)(y - cy * CANVAS_PITCH) + 0.5f) / (float)CANVAS_PITCH;
    const int vertical = (cx + cy) & 1;
    const float across = vertical ? fx : fy;
    const float along = vertical ? fy : fx;
    const int thread = vertical ? cx : cy;
    const float bump = 4.0f * across * (1.0f - across);
    const float shade = 0.6f + 0.4f * (4.0f * along * (1.0f - along));
    const float tone = 0.85f + 0.15f * lattice_value(sub_key(key, 0u), thread, vertical);
    const float grain = lattice_value(sub_key(key, 1u), x, y);
    return 0.85f * (bump * shade * tone) + 0.15f * grain;
}

// One layer of fibres: ridges (1 - |2n - 1|)^8 of value noise with cells
// long along the fibre direction, in coordinates (u, v) wrapping after
// nu x nv cells.
inline float fibres(const uint key, const int u, const int v, const int nu, const int nv)
{
    const float n = value_noise(key, u, v, PAPER_FIBRE_ALONG, PAPER_FIBRE_ACROSS, nu, nv);
    float r = 1.0f - FABS(2.0f * n - 1.0f);
    r = r * r;  // ^2
    r = r * r;  // ^4
    return r * r;  // ^8
}

// "paper": fine grain (mean of value noise at periods 8, 4, 2 px) and fibres
// in four directions (along x, y and both diagonals; the brightest wins):
// 0.6 grain + 0.4 fibres.  In [0, 1).  The diagonal coordinates x + y and
// x - y + size stay periodic because the lattice wraps after size / period
// cells in each of them.
inline float paper_at(const uint key, const int x, const int y, const int size)
{
    float grain = 0.0f;
    for (int o = 0, period = 8; o < 3; ++o, period /= 2)
        grain += value_noise(sub_key(key, (uint)o), x, y, period, period,
                             size / period, size / period);
    grain /= 3.0f;
    const int na = size / PAPER_FIBRE_ALONG, nc = size / PAPER_FIBRE_ACROSS;
    const int u = x + y, v = x - y + size;
    float fibre = fibres(sub_key(key, 3u), x, y, na, nc);
    fibre = FMAX(fibre, fibres(sub_key(key, 4u), y, x, na, nc));
    fibre = FMAX(fibre, fibres(sub_key(key, 5u), u, v, na, nc));
    fibre = FMAX(fibre, fibres(sub_key(key, 6u), v, u, na, nc));
    return 0.6f * grain + 0.4f * fibre;
}

// A size x size periodic tile of generated texture `kind` (0 noise, 1
// canvas, 2 paper) on the 0-255 scale, written at tiles + offset.  size is
// a multiple of 64.
__kernel void generate_texture(__global float *tiles, const int offset, const int size,
                               const int kind, const uint key)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (x >= size || y >= size) return;
    float value;
    if (kind == 0)
        value = noise_at(key, x, y, size);
    else if (kind == 1)
        value = canvas_at(key, x, y, size);
    else
        value = paper_at(key, x, y, size);
    tiles[offset + y * size + x] = 255.0f * value;
}

