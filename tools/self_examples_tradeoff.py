"""Freedman & Fattal 2011 ("Image and Video Upscaling from Local Self-Examples",
ACM TOG 30(2)) re-implemented in NumPy, measured with pixmig-cl's own photo
metrics (tools/_scenes.py, as tools/quality.py photo_table uses them).

Pipeline per photo (U = 8):
  original = sc.photo(name, 8, None); source = sc.to_uint8(sc.area_downsample(original, 8))
  result   = method(source)  -> float in [0, 1], original's shape
  PSNR(result, original), PSNR(area_downsample(result, 8), source), grad p99 ratio.

FF: n_steps small steps (ratio 8**(1/n_steps) per step, sizes rounded, last
step lands exactly on the original's shape).  Each step, on the current image
I (h x w) going to H x W:
  L  = U(I)                       Keys cubic (a = -0.5) interpolation to H x W
  L0 = U(D(I))                    D: antialiased cubic down by the same ratio,
                                  U back up to h x w (so L0 has L's band)
  H0 = I - L0                     high band of the current image
  for every output pixel p: centre c(p) = nearest input pixel of p's position;
  search the (2r+1)^2 window around c(p) for the q minimising the 5x5 SSD
  between L's patch at p and L0's patch at q; paste H0's 5x5 patch at q onto
  p's 5x5 neighbourhood; overlapping pastes are averaged.
  I' = L + gain * pasted high band
Channel mode 'Y': BT.601 YCbCr, FF on Y, Cb/Cr Keys-cubic straight from the
source to the output size.  Mode 'RGB': FF on each channel, the match shared
(SSD summed over R, G, B).
Optional back-projection: rounds of
  result += cubic_upsample_8(source - area_downsample(result, 8))
then clip to [0, 1].

Run:  python tools/self_examples_tradeoff.py [--crop CROP.png]   (about 2 min on 2 cores;
      the figures are in docs/BENCHMARKS.md, issue 6)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402

SCALE = 8


# ------------------------------------------------------------ resampling

def keys(x, a=-0.5):
    x = np.abs(x)
    return np.where(x <= 1, (a + 2) * x ** 3 - (a + 3) * x ** 2 + 1,
                    np.where(x < 2, a * x ** 3 - 5 * a * x ** 2 + 8 * a * x - 4 * a, 0.0))


_MATRICES: dict = {}


def resample_matrix(n_in: int, n_out: int, antialias: bool = True) -> np.ndarray:
    """(n_out, n_in) Keys-cubic resampling matrix, pixel-centre aligned
    (x_in = (x_out + 0.5) * n_in / n_out - 0.5), edge samples clamped, rows
    normalised; when shrinking and `antialias`, the kernel is stretched by
    n_in / n_out (as Pillow does)."""
    key = (n_in, n_out, antialias)
    if key in _MATRICES:
        return _MATRICES[key]
    ratio = n_in / n_out
    stretch = max(1.0, ratio) if antialias else 1.0
    x = (np.arange(n_out) + 0.5) * ratio - 0.5
    reach = int(np.ceil(2 * stretch)) + 1
    j = np.floor(x)[:, None] + np.arange(-reach, reach + 1)[None, :]
    w = keys((j - x[:, None]) / stretch)
    jc = np.clip(j, 0, n_in - 1).astype(int)
    m = np.zeros((n_out, n_in))
    np.add.at(m, (np.repeat(np.arange(n_out), j.shape[1]), jc.ravel()), w.ravel())
    m /= m.sum(axis=1, keepdims=True)
    _MATRICES[key] = m
    return m


def resize(image: np.ndarray, rows: int, cols: int, antialias: bool = True) -> np.ndarray:
    """Separable Keys-cubic resize of a 2-D or (h, w, c) float image."""
    mr = resample_matrix(image.shape[0], rows, antialias)
    mc = resample_matrix(image.shape[1], cols, antialias)
    if image.ndim == 2:
        return mr @ image @ mc.T
    return np.einsum("ij,jkc,lk->ilc", mr, image, mc, optimize=True)


def bicubic(source_float: np.ndarray, shape) -> np.ndarray:
    return resize(source_float, shape[0], shape[1])


def pillow_bicubic(source_u8: np.ndarray, shape) -> np.ndarray:
    from PIL import Image
    return np.asarray(Image.fromarray(source_u8).resize((shape[1], shape[0]), Image.BICUBIC),
                      np.float64) / 255


# ------------------------------------------------------------ colour

def rgb_to_ycc(rgb):
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    y = 0.299 * r + 0.587 * g + 0.114 * b
    return np.stack([y, (b - y) * 0.564, (r - y) * 0.713], axis=-1)


def ycc_to_rgb(ycc):
    y, cb, cr = ycc[..., 0], ycc[..., 1], ycc[..., 2]
    r = y + cr / 0.713
    b = y + cb / 0.564
    g = (y - 0.299 * r - 0.114 * b) / 0.587
    return np.stack([r, g, b], axis=-1)


# ------------------------------------------------------------ FF step

def ff_step(image: np.ndarray, rows: int, cols: int, gain: float = 1.0,
            radius: int = 2, patch: int = 5) -> np.ndarray:
    """One Freedman-Fattal step of an (h, w, c) float image to (rows, cols, c)."""
    h, w, c = image.shape
    big_l = resize(image, rows, cols)                          # L
    small_h = max(2, int(round(h * h / rows)))
    small_w = max(2, int(round(w * w / cols)))
    low0 = resize(resize(image, small_h, small_w), h, w)       # L0 = U(D(I))
    high0 = image - low0                                       # H0

    half = patch // 2
    pad = half + radius
    lp = np.pad(big_l, ((half, half), (half, half), (0, 0)), mode="reflect")
    l0p = np.pad(low0, ((pad, pad), (pad, pad), (0, 0)), mode="reflect")
    h0p = np.pad(high0, ((pad, pad), (pad, pad), (0, 0)), mode="reflect")

    cy = np.clip(np.round((np.arange(rows) + 0.5) * h / rows - 0.5), 0, h - 1).astype(int)
    cx = np.clip(np.round((np.arange(cols) + 0.5) * w / cols - 0.5), 0, w - 1).astype(int)

    # patches of L, views: lpatch[u][v] is L shifted by (u - half, v - half)
    offsets = [(dy, dx) for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1)]
    best = np.full((rows, cols), np.inf)
    best_dy = np.zeros((rows, cols), int)
    best_dx = np.zeros((rows, cols), int)
    for dy, dx in offsets:
        qy = cy + dy + radius          # index of q's patch top-left in l0p (row of u = 0)
        qx = cx + dx + radius
        ssd = np.zeros((rows, cols))
        for u in range(patch):
            l0_rows = l0p[qy + u]                              # (rows, w+2pad, c)
            for v in range(patch):
                diff = lp[u:u + rows, v:v + cols] - l0_rows[:, qx + v]
                ssd += np.einsum("ijc,ijc->ij", diff, diff)
        # tiny bias towards the centre so flat areas pick q = c(p)
        ssd += 1e-12 * (dy * dy + dx * dx)
        better = ssd < best
        best[better] = ssd[better]
        best_dy[better] = dy
        best_dx[better] = dx

    qy = cy[:, None] + best_dy + radius        # (rows, cols) top-left of q's patch in h0p
    qx = cx[None, :] + best_dx + radius
    acc = np.zeros((rows + 2 * half, cols + 2 * half, c))
    cnt = np.zeros((rows + 2 * half, cols + 2 * half, 1))
    for u in range(patch):
        for v in range(patch):
            acc[u:u + rows, v:v + cols] += h0p[qy + u, qx + v]
            cnt[u:u + rows, v:v + cols] += 1
    pasted = (acc / cnt)[half:half + rows, half:half + cols]
    return big_l + gain * pasted


def step_sizes(h0: int, w0: int, shape, n_steps: int):
    """(rows, cols) after each of `n_steps` equal-ratio steps from h0 x w0 to `shape`."""
    rows_t, cols_t = shape
    for k in range(1, n_steps + 1):
        if k == n_steps:
            yield rows_t, cols_t
        else:
            yield (int(round(h0 * (rows_t / h0) ** (k / n_steps))),
                   int(round(w0 * (cols_t / w0) ** (k / n_steps))))


def ff_upscale(channels: np.ndarray, shape, n_steps: int = 9, gain: float = 1.0,
               radius: int = 2, patch: int = 5) -> np.ndarray:
    current = channels
    for rows, cols in step_sizes(*channels.shape[:2], shape, n_steps):
        current = ff_step(current, rows, cols, gain=gain, radius=radius, patch=patch)
    return current


def ff(source_u8: np.ndarray, shape, mode: str = "Y", gain: float = 1.0,
       n_steps: int = 9, radius: int = 2, patch: int = 5) -> np.ndarray:
    src = sc.as_unit_float(source_u8)
    if mode == "Y":
        ycc = rgb_to_ycc(src)
        y = ff_upscale(ycc[..., :1], shape, n_steps, gain, radius, patch)
        chroma = resize(ycc[..., 1:], *shape)
        return ycc_to_rgb(np.concatenate([y, chroma], axis=-1))
    return ff_upscale(src, shape, n_steps, gain, radius, patch)


def back_project(result: np.ndarray, source_u8: np.ndarray, rounds: int = 6) -> np.ndarray:
    src = sc.as_unit_float(source_u8)
    out = result.copy()
    for _ in range(rounds):
        residual = src - sc.area_downsample(out, SCALE)
        out = out + resize(residual, *out.shape[:2])
    return out


# ------------------------------------------------------------ driver

def measure(result, original, source_u8):
    result = np.clip(result, 0, 1)
    return (sc.psnr(result, original),
            sc.psnr(sc.area_downsample(result, SCALE), sc.as_unit_float(source_u8)),
            sc.gradient_percentile_ratio(result, original, 99))


# (label, mode, n_steps, gain, patch, back-projection)
FF_ROWS = [
    ("FF Y 9 steps g1 p5", "Y", 9, 1.0, 5, False),          # closest to the paper
    ("FF Y 9 steps g1 p5 + BP6", "Y", 9, 1.0, 5, True),
    ("FF Y 9 steps g0.5 p5", "Y", 9, 0.5, 5, False),
    ("FF Y 9 steps g0.5 p5 + BP6", "Y", 9, 0.5, 5, True),
    ("FF Y 9 steps g0.8 p5 + BP6", "Y", 9, 0.8, 5, True),
    ("FF Y 9 steps g1.5 p5", "Y", 9, 1.5, 5, False),
    ("FF Y 9 steps g1.5 p5 + BP6", "Y", 9, 1.5, 5, True),
    ("FF RGB 9 steps g1 p5 + BP6", "RGB", 9, 1.0, 5, True),
    ("FF Y 6 steps g1 p5 + BP6", "Y", 6, 1.0, 5, True),
    ("FF Y 4 steps g1.1 p5 + BP6", "Y", 4, 1.1, 5, True),
    ("FF Y 4 steps g1.06 p3 + BP6", "Y", 4, 1.06, 3, True),
    ("FF RGB 4 steps g1 p3 + BP6", "RGB", 4, 1.0, 3, True),
    ("FF RGB 4 steps g1.03 p3 + BP6", "RGB", 4, 1.03, 3, True),
]
CROP_ROWS = ("FF Y 9 steps g1 p5 + BP6", "FF RGB 4 steps g1.03 p3 + BP6")


def methods():
    """(label, function(source_u8, shape) -> float image)."""
    rows = [
        ("bicubic (Keys a=-0.5, ours)", lambda s, sh: bicubic(sc.as_unit_float(s), sh)),
        ("bicubic (Pillow)", pillow_bicubic),
        ("bicubic + BP6", lambda s, sh: back_project(bicubic(sc.as_unit_float(s), sh), s)),
    ]
    for label, mode, steps, gain, patch, bp in FF_ROWS:
        def run(s, sh, mode=mode, steps=steps, gain=gain, patch=patch, bp=bp):
            r = ff(s, sh, mode, gain, n_steps=steps, patch=patch)
            return back_project(r, s) if bp else r
        rows.append((label, run))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--crop", metavar="PNG", help="also write an astronaut crop: original | "
                        "bicubic | the two FF rows of CROP_ROWS")
    args = parser.parse_args(argv)
    table = {}
    cache = {}
    names = sc.PHOTOS
    for name in names:
        original = sc.photo(name, SCALE, None)
        source = sc.to_uint8(sc.area_downsample(original, SCALE))
        for label, fn in methods():
            t0 = time.perf_counter()
            result = fn(source, original.shape[:2])
            seconds = time.perf_counter() - t0
            cache[(name, label)] = (result, seconds)
            assert result.shape == original.shape, (label, result.shape)
            table[(label, name)] = measure(result, original, source) + (seconds,)
            print(f"{name:10s} {label:30s} " + " ".join(f"{v:7.3f}" for v in table[(label, name)]),
                  flush=True)
        if name == "astronaut" and args.crop:
            save_crop(args.crop, original, cache[(name, "bicubic (Keys a=-0.5, ours)")][0],
                      cache[(name, CROP_ROWS[0])][0], cache[(name, CROP_ROWS[1])][0])

    labels = [label for label, _ in methods()]
    lines = ["| method | " + " | ".join(f"{n} PSNR / BP PSNR / grad p99" for n in names)
             + " | time s (a/ch/co) |",
             "|---|" + "---:|" * (len(names) + 1)]
    for label in labels:
        cells = [" / ".join(f"{v:.2f}" if i < 2 else f"{v:.3f}"
                            for i, v in enumerate(table[(label, n)][:3])) for n in names]
        times = "/".join(f"{table[(label, n)][3]:.1f}" for n in names)
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {times} |")
    md = "\n".join(lines)
    print(md)


def save_crop(path, original, bic, ff_a, ff_b, top=40, left=150, size=200):
    """original | bicubic | FF (CROP_ROWS[0]) | FF (CROP_ROWS[1]), 4 px white gaps."""
    from PIL import Image
    sl = (slice(top, top + size), slice(left, left + size))
    gap = np.ones((size, 4, 3))
    strip = np.hstack([original[sl], gap, np.clip(bic[sl], 0, 1), gap,
                       np.clip(ff_a[sl], 0, 1), gap, np.clip(ff_b[sl], 0, 1)])
    Image.fromarray(sc.to_uint8(strip)).save(path)


if __name__ == "__main__":
    main()
