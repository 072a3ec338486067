"""Float64 reference of kernels/watercolor.cl.

Spec (kernel header and thesis ch. 5, after Bousseau et al. 2006):

* Filter: per channel, ``scipy.ndimage.grey_closing`` then ``grey_opening``
  with the disc of diameter n as footprint (pixel centres within
  r = (n - 1) / 2 of the array's centre; for n = 2, the 2x2 block) and
  ``mode='nearest'``.
* Hash: ``mix`` is lowbias32 on uint32; the key of an octave is
  ``mix(mix(seed) + 0x9e3779b9 * (octave + 1))`` and the lattice value at
  integer (i, j) is ``(mix(mix(key ^ i) + j) >> 8) / 2**24``.
* Value noise at integer (u, v) with cells pu x pv: bilinear interpolation
  of the four surrounding lattice values with smoothstep weights.
* paper = 0.75 * fbm + 0.25 * fibre; fbm = octaves 0-3 with periods 4, 8,
  16, 32 px and weights 1, 1/2, 1/4, 1/8 (normalised); fibre = octave 4 at
  (u, v) = (x + y, x - y) with cells 32 x 4.
* turbulence = octaves 8-11 with periods 64, 32, 16, 8 px and weights 1,
  1/2, 1/4, 1/8 of |2 n - 1|, normalised.
* edge = |Sobel(luminance)| / 4 clipped to [0, 1]; luminance is channel 0
  for 1-2 channels, 0.2125 R + 0.7154 G + 0.0721 B for 3-4; borders
  replicate the edge pixel.
* density: every colour channel C' = clip(C - (C - C^2)(d - 1), 0, 1) with
  d - 1 = paper_s (paper - PAPER_MEAN) + turbulence_s (turbulence -
  TURBULENCE_MEAN) + edge_s edge, each noise field centred at its mean (the
  kernel's constants, measured there); alpha (the last of 2 or 4 channels)
  is copied.
"""

from __future__ import annotations

import numpy as np

from .hash import _u32, mix  # the hash of kernels/hash.h
from scipy import ndimage as ndi

PAPER_MEAN = 0.5         # kernels/watercolor.cl
TURBULENCE_MEAN = 0.357  # kernels/watercolor.cl (measured; see there)


def footprint(size: int) -> np.ndarray:
    """The disc of diameter `size`, written out here rather than taken from the package."""
    if size == 2:
        return np.ones((2, 2), bool)  # the central 2x2 block
    i, j = np.mgrid[0:size, 0:size] - size // 2
    return i ** 2 + j ** 2 <= (size - 1) ** 2 // 4


def close_open(image: np.ndarray, size: int) -> np.ndarray:
    image = np.asarray(image)
    disc = footprint(size)
    out = np.empty_like(image)
    for c in range(image.shape[2]):
        closed = ndi.grey_closing(image[..., c], footprint=disc, mode="nearest")
        out[..., c] = ndi.grey_opening(closed, footprint=disc, mode="nearest")
    return out


def grey_filter(image: np.ndarray, size: int, take_max: bool) -> np.ndarray:
    op = ndi.grey_dilation if take_max else ndi.grey_erosion
    disc = footprint(size)
    return np.stack([op(image[..., c], footprint=disc, mode="nearest")
                     for c in range(image.shape[2])], axis=2)


def octave_key(seed: int, octave: int) -> np.ndarray:
    return mix(mix(seed) + _u32(0x9E3779B9 * (octave + 1)))


def lattice_value(key, i, j) -> np.ndarray:
    h = mix(mix(key ^ _u32(i)) + _u32(j))
    return (h >> np.uint32(8)).astype(np.float64) / 2.0**24


def value_noise(key, u, v, pu: int, pv: int) -> np.ndarray:
    iu, iv = np.floor_divide(u, pu), np.floor_divide(v, pv)
    su, sv = (u - iu * pu) / pu, (v - iv * pv) / pv
    su, sv = su * su * (3 - 2 * su), sv * sv * (3 - 2 * sv)
    a, b = lattice_value(key, iu, iv), lattice_value(key, iu + 1, iv)
    c, d = lattice_value(key, iu, iv + 1), lattice_value(key, iu + 1, iv + 1)
    top = a + (b - a) * su
    bottom = c + (d - c) * su
    return top + (bottom - top) * sv


def _coords(rows: int, cols: int):
    y, x = np.mgrid[0:rows, 0:cols]
    return x.astype(np.int64), y.astype(np.int64)


def paper(rows: int, cols: int, seed: int) -> np.ndarray:
    x, y = _coords(rows, cols)
    fbm = np.zeros((rows, cols))
    weights = [1.0, 0.5, 0.25, 0.125]
    for octave, (weight, period) in enumerate(zip(weights, (4, 8, 16, 32))):
        fbm += weight * value_noise(octave_key(seed, octave), x, y, period, period)
    fbm /= sum(weights)
    fibre = value_noise(octave_key(seed, 4), x + y, x - y, 32, 4)
    return 0.75 * fbm + 0.25 * fibre


def turbulence(rows: int, cols: int, seed: int) -> np.ndarray:
    x, y = _coords(rows, cols)
    total = np.zeros((rows, cols))
    weights = [1.0, 0.5, 0.25, 0.125]
    for k, (weight, period) in enumerate(zip(weights, (64, 32, 16, 8))):
        n = value_noise(octave_key(seed, 8 + k), x, y, period, period)
        total += weight * np.abs(2 * n - 1)
    return total / sum(weights)


def luminance(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image, np.float64)
    if image.shape[2] >= 3:
        return 0.2125 * image[..., 0] + 0.7154 * image[..., 1] + 0.0721 * image[..., 2]
    return image[..., 0]


def edge(image: np.ndarray) -> np.ndarray:
    lum = luminance(image)
    rows, cols = lum.shape
    p = np.pad(lum, 1, mode="edge")

    def at(dr, dc):
        return p[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]

    gx = (at(-1, 1) + 2 * at(0, 1) + at(1, 1)) - (at(-1, -1) + 2 * at(0, -1) + at(1, -1))
    gy = (at(1, -1) + 2 * at(1, 0) + at(1, 1)) - (at(-1, -1) + 2 * at(-1, 0) + at(-1, 1))
    return np.clip(np.hypot(gx, gy) / 4, 0, 1)


def density(image: np.ndarray, paper_s: float, turbulence_s: float, edge_s: float,
            seed: int) -> np.ndarray:
    image = np.asarray(image, np.float64)
    rows, cols, channels = image.shape
    excess = (paper_s * (paper(rows, cols, seed) - PAPER_MEAN)
              + turbulence_s * (turbulence(rows, cols, seed) - TURBULENCE_MEAN)
              + edge_s * edge(image))
    colours = channels - 1 if channels in (2, 4) else channels
    out = image.copy()
    c = image[..., :colours]
    out[..., :colours] = np.clip(c - (c - c * c) * excess[..., None], 0, 1)
    return out


def watercolor(image: np.ndarray, size: int, full: bool = False, paper_s: float = 0.25,
               turbulence_s: float = 0.35, edge_s: float = 0.6, seed: int = 0) -> np.ndarray:
    filtered = close_open(np.asarray(image, np.float64), size)
    if not full:
        return filtered
    return density(filtered, paper_s, turbulence_s, edge_s, seed)
