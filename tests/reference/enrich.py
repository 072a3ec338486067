"""Float64 reference of kernels/enrich.cl (thesis section 3.2.3, Eq. 3.3-3.5).

Spec:

* Intensity I = 255 * clip(lum, 0, 1); lum is channel 0 for 1-2 channels,
  0.2125 R + 0.7154 G + 0.0721 B for 3-4.
* L_i = 255 i / (m - 1); R = 256 / (m - 1) * 2; phi_i = 1 - |L_i - I| / R
  when |L_i - I| < R, else 0; weights phi_i / sum phi.
* Texture with lookup L_i: tiles[order[i]] (order = numpy PCG64 permutation
  of range(m) seeded with seed), read at (y mod rows_i, x mod cols_i).
* Delta I = sum_i w_i (T_i - mean T_i); every colour channel gets
  strength * Delta I / 255; alpha (last of 2 or 4 channels) is copied, and
  where it is 0 (or below) the colour is 0.
* Generated tiles (size N = 1024, periodic): lowbias32 `mix`; texture key
  mix(mix(seed) + 0x632be5ab * (slot + 1)); sub key mix(key + 0x9e3779b9 *
  (layer + 1)); lattice (mix(mix(key ^ i) + j) >> 8) / 2**24 with the
  lattice wrapped after N / period cells; value noise = smoothstep bilinear.
  noise: periods 64 .. 2 weights 1, 1/2, .. normalised, layers 0-5.
  canvas: pitch 8, vertical thread on top when cx + cy is odd; 0.85 bump *
  shade * tone + 0.15 grain (see the kernel).  paper: 0.6 * mean of value
  noise at periods 8, 4, 2 (layers 0-2) + 0.4 * max of four fibre layers
  (layers 3-6), each (1 - |2n - 1|)^8 of cells 32 x 2 in (x, y), (y, x),
  (x + y, x - y + N), (x - y + N, x + y).  All times 255.
"""

from __future__ import annotations

import numpy as np

from .hash import _u32, mix  # the hash of kernels/hash.h

LUMA = (0.2125, 0.7154, 0.0721)
K = 2


def texture_key(seed: int, slot: int) -> int:
    return int(mix(int(mix(seed)[0]) + 0x632BE5AB * (slot + 1))[0])


def sub_key(key: int, layer: int) -> int:
    return int(mix(key + 0x9E3779B9 * (layer + 1))[0])


def lattice_value(key: int, i, j) -> np.ndarray:
    h = mix(mix(np.uint32(key) ^ _u32(i)).astype(np.int64) + np.asarray(j, np.int64))
    return (h >> np.uint32(8)).astype(np.float64) / 2.0**24


def value_noise(key, u, v, pu, pv, nu, nv) -> np.ndarray:
    iu, iv = u // pu, v // pv
    su, sv = (u - iu * pu) / pu, (v - iv * pv) / pv
    su, sv = su * su * (3 - 2 * su), sv * sv * (3 - 2 * sv)
    i0, i1, j0, j1 = iu % nu, (iu + 1) % nu, iv % nv, (iv + 1) % nv
    a, b = lattice_value(key, i0, j0), lattice_value(key, i1, j0)
    c, d = lattice_value(key, i0, j1), lattice_value(key, i1, j1)
    top = a + (b - a) * su
    bottom = c + (d - c) * su
    return top + (bottom - top) * sv


def noise(key: int, x, y, n: int) -> np.ndarray:
    total, weights = 0.0, 0.0
    for layer, period in enumerate((64, 32, 16, 8, 4, 2)):
        w = 0.5 ** layer
        total = total + w * value_noise(sub_key(key, layer), x, y, period, period,
                                        n // period, n // period)
        weights += w
    return total / weights


def canvas(key: int, x, y, n: int) -> np.ndarray:
    p = 8
    cx, cy = x // p, y // p
    fx, fy = (x - cx * p + 0.5) / p, (y - cy * p + 0.5) / p
    vertical = (cx + cy) & 1
    across = np.where(vertical, fx, fy)
    along = np.where(vertical, fy, fx)
    thread = np.where(vertical, cx, cy)
    bump = 4 * across * (1 - across)
    shade = 0.6 + 0.4 * (4 * along * (1 - along))
    # The kernel evaluates x, y < n only; the wraps make this periodic too.
    tone = 0.85 + 0.15 * lattice_value(sub_key(key, 0), thread % (n // p), vertical)
    grain = lattice_value(sub_key(key, 1), x % n, y % n)
    return 0.85 * (bump * shade * tone) + 0.15 * grain


def paper(key: int, x, y, n: int) -> np.ndarray:
    grain = sum(value_noise(sub_key(key, layer), x, y, p, p, n // p, n // p)
                for layer, p in enumerate((8, 4, 2))) / 3
    na, nc = n // 32, n // 2
    u, v = x + y, x - y + n

    def fibres(layer, a, b):
        r = 1 - np.abs(2 * value_noise(sub_key(key, layer), a, b, 32, 2, na, nc) - 1)
        return r ** 8

    fibre = np.maximum.reduce([fibres(3, x, y), fibres(4, y, x), fibres(5, u, v),
                               fibres(6, v, u)])
    return 0.6 * grain + 0.4 * fibre


GENERATORS = {"noise": noise, "canvas": canvas, "paper": paper}


def generated(name: str, seed: int, slot: int, x, y, n: int = 1024) -> np.ndarray:
    """Generated texture `name` at integer tile coordinates (x, y), 0-255 scale."""
    x, y = np.asarray(x, np.int64), np.asarray(y, np.int64)
    return 255.0 * GENERATORS[name](texture_key(seed, slot), x, y, n)


def order(m: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).permutation(m)


def intensity(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image, np.float64)
    lum = image[..., 0] if image.shape[2] < 3 else image[..., :3] @ np.array(LUMA)
    return 255.0 * np.clip(lum, 0, 1)


def weights(image: np.ndarray, m: int) -> np.ndarray:
    """Normalised phi_i, shape (rows, cols, m)."""
    level = intensity(image)[..., None]
    lookup = 255.0 * np.arange(m) / (m - 1)
    reach = 256.0 / (m - 1) * K
    distance = np.abs(lookup - level)
    phi = np.where(distance < reach, 1 - distance / reach, 0.0)
    return phi / phi.sum(axis=2, keepdims=True)


def tiled(tile: np.ndarray, rows: int, cols: int, mirrored: bool = False) -> np.ndarray:
    """`tile` repeated over rows x cols; `mirrored`: every other repeat reflected."""
    y, x = np.mgrid[0:rows, 0:cols]
    r, c = tile.shape
    if mirrored:
        y, x = y % (2 * r), x % (2 * c)
        y = np.where(y < r, y, 2 * r - 1 - y)
        x = np.where(x < c, x, 2 * c - 1 - x)
    return np.asarray(tile, np.float64)[y % r, x % c]


def enrich(image: np.ndarray, tiles, strength: float, seed: int, mirrored=None,
           value_range=(0.0, 1.0)) -> np.ndarray:
    """Eq. 3.3 on a float (rows, cols, channels) image; `tiles` in list order,
    `mirrored[k]` whether tile k repeats reflected (photographs and files);
    colours clamped to `value_range`."""
    image = np.asarray(image, np.float64)
    rows, cols, channels = image.shape
    m = len(tiles)
    w = weights(image, m)
    perm = order(m, seed)
    change = np.zeros((rows, cols))
    for i, slot in enumerate(perm):
        tile = np.asarray(tiles[slot], np.float64)
        flip = bool(mirrored[slot]) if mirrored is not None else False
        change += w[..., i] * (tiled(tile, rows, cols, flip) - tile.mean())
    out = image.copy()
    colours = channels - 1 if channels in (2, 4) else channels
    out[..., :colours] += strength * change[..., None] / 255.0
    out[..., :colours] = np.clip(out[..., :colours], *value_range)
    if colours < channels:  # fully transparent pixels: colour 0, no texture
        out[..., :colours][image[..., -1] <= 0] = 0.0
    return out
