#!/usr/bin/env python
"""Robustness of pixmig_cl's migrate to JPEG seams and to grain, against bicubic.

Photographs (scikit-image's astronaut, coffee, rocket, cropped to a multiple of
16 px and block-meaned by 2, so that their inputs lie on whole 8x8 JPEG blocks)
are damaged in two ways and upsampled by bicubic, default migrate, migrate with
noise=0 and migrate with noise=4/255 (plus a row of --param overrides):

* JPEG seams: the input is JPEG-encoded by Pillow (4:2:0) at quality 40, 60
  and 85 and decoded.  B_px is the mean |luma step| across the output's rows
  and columns on the 8-input-px JPEG grid (multiples of 8U output px) over the
  mean |luma step| at the other input-pixel boundaries (multiples of U): 1 when
  the grid's boundaries look like any other, > 1 when the block seams show.
  The inputs' own B (U = 1) and `estimate_noise`'s reading of them are given.
* Grain: the input gets luma Gaussian noise of sigma 3 and 6 levels (one draw,
  the same on R, G and B, of a fixed seed; quantised to uint8).  oob is the RMS
  luma of out(noisy) - out(clean) above the input's Nyquist frequency (detail
  the upsampler made of the grain), over the whole picture and over the clean
  input's flat areas only; the tables give it over bicubic's.  The inputs'
  true sigma and `estimate_noise`'s reading of it are given.

Luma is Rec. 601 (0.299 R + 0.587 G + 0.114 B) in 0-255 levels.

    python tools/robustness.py                  # full run (~40 s on 2 CPU cores)
    python tools/robustness.py --quick          # rocket 256 px, q60, sigma 6, 4x (~2 s)
    python tools/robustness.py --scales 8 --markdown
    python tools/robustness.py --param noise_floor=6 --param noise_shrink=2
"""

from __future__ import annotations

import argparse
import io
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402

pixmig_cl = sc.import_pixmig()
from pixmig_cl.upsample import parse_migrate_param  # noqa: E402

PHOTOS = ("astronaut", "coffee", "rocket")
QUALITIES = (40, 60, 85)                 # Pillow JPEG quality, default 4:2:0 subsampling
SIGMAS = (3, 6)                          # luma grain sigma, 0-255 levels
SCALES = (4, 8)
DOWNSAMPLE = 2                           # block mean of the photo that makes the input
JPEG_PERIOD = 8                          # JPEG block side, input px
FLAT_STD = 2.0                           # flat: clean input's 5x5 luma std below, levels
FLAT_WINDOW = 8                          # flat-area oob windows, input px a side
GRAIN_SEED = 6000                        # default_rng(GRAIN_SEED + 1000 photo + 10 sigma)
# --quick: rocket (a flat sky, for the flat-area oob), centre crop 256 px (input 128)
QUICK = dict(photos=("rocket",), qualities=(60,), sigmas=(6,), scales=(4,))
QUICK_SIDE = 256


# --------------------------------------------------------------------- inputs

def load_photo(name: str, max_side: int | None = None) -> np.ndarray:
    """skimage photo `name`, uint8 RGB, cropped to a multiple of 16 px a side
    (top-left); with `max_side`, a centred crop at most that side whose offset
    is a multiple of 16, so the JPEG grid stays put."""
    from skimage import data

    image = getattr(data, name)()
    rows, cols = image.shape[:2]
    keep_r, keep_c = (min(n, max_side) if max_side else n for n in (rows, cols))
    keep_r, keep_c = keep_r // 16 * 16, keep_c // 16 * 16
    top, left = (rows - keep_r) // 2 // 16 * 16, (cols - keep_c) // 2 // 16 * 16
    return image[top:top + keep_r, left:left + keep_c]


def to_u8(levels) -> np.ndarray:
    """Float 0-255 levels -> uint8, rounded and clipped."""
    return np.clip(np.round(levels), 0, 255).astype(np.uint8)


def jpeg_roundtrip(image_u8, quality: int) -> np.ndarray:
    """`image_u8` encoded as JPEG by Pillow at `quality` (its default 4:2:0) and decoded."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(image_u8).save(buffer, "JPEG", quality=quality)
    buffer.seek(0)
    return np.asarray(Image.open(buffer).convert("RGB"))


def add_luma_grain(clean_levels, sigma: float, seed: int) -> np.ndarray:
    """uint8 of float 0-255 `clean_levels` plus Gaussian noise of `sigma` levels,
    one draw from default_rng(`seed`) added to R, G and B alike."""
    z = np.random.default_rng(seed).standard_normal(clean_levels.shape[:2])
    return to_u8(clean_levels + sigma * z[..., None])


def grain_seed(photo_index: int, sigma: float) -> int:
    """The grain's seed for the `photo_index`-th photo at `sigma` levels."""
    return GRAIN_SEED + 1000 * photo_index + round(10 * sigma)


# -------------------------------------------------------------------- metrics

def luma(image) -> np.ndarray:
    """Rec. 601 luma, same units as `image` (grey passes through)."""
    image = np.asarray(image, np.float64)
    if image.ndim == 2:
        return image
    return 0.299 * image[..., 0] + 0.587 * image[..., 1] + 0.114 * image[..., 2]


def seam_ratio(image, scale: int, period: int = JPEG_PERIOD) -> float:
    """B_px: mean |luma step| across the output rows and columns on the JPEG grid
    (boundary between input pixels period*m - 1 and period*m, output index
    period*m*scale) over the mean |luma step| at the other input-pixel
    boundaries (output index a multiple of `scale`, off the grid).  Rows and
    columns averaged; at scale 1 the "other" boundaries are every other step."""
    y = luma(image)
    on_grid, off_grid = [], []
    for a in (y, y.T):
        step = np.abs(np.diff(a, axis=1)).mean(axis=0)    # step[i]: boundary at i + 1
        index = np.arange(1, a.shape[1])
        grid = index % (period * scale) == 0
        other = (index % scale == 0) & ~grid
        on_grid.append(step[grid].mean())
        off_grid.append(step[other].mean())
    below = float(np.mean(off_grid))
    return float(np.mean(on_grid)) / below if below > 0 else float("inf")


def out_of_band_mask(shape, scale: int) -> np.ndarray:
    """Frequencies above the input's Nyquist (|f| > 1 / (2 scale) cycles/px on either axis)."""
    fy = np.abs(np.fft.fftfreq(shape[0]))[:, None]
    fx = np.abs(np.fft.fftfreq(shape[1]))[None, :]
    return (fy > 0.5 / scale) | (fx > 0.5 / scale)


def out_of_band_rms(d, scale: int) -> float:
    """RMS (in d's units) of the part of 2-D `d` above the input's Nyquist (Parseval)."""
    d = np.asarray(d, np.float64)
    spectrum = np.fft.fft2(d - d.mean())
    energy = np.sum(np.abs(spectrum[out_of_band_mask(d.shape, scale)]) ** 2) / d.size ** 2
    return float(np.sqrt(energy))


def flat_mask(clean_input, scale: int, threshold: float = FLAT_STD) -> np.ndarray:
    """Output-sized mask of the input pixels whose 5x5 luma std (0-255 levels) in
    `clean_input` is below `threshold`, eroded by 2 input px."""
    from scipy import ndimage as ndi

    y = luma(clean_input)
    mean = ndi.uniform_filter(y, 5)
    var = ndi.uniform_filter(y * y, 5) - mean * mean
    flat = ndi.binary_erosion(np.sqrt(np.maximum(var, 0)) < threshold, iterations=2)
    return np.kron(flat, np.ones((scale, scale), bool))


def flat_out_of_band_rms(d, scale: int, mask, window: int = FLAT_WINDOW) -> tuple[float, int]:
    """(out-of-band RMS of `d`, number of windows) over the non-overlapping windows of
    `window` input px (window*scale output px) lying wholly in `mask`, each
    mean-removed and Hann-tapered (taper normalised to unit RMS); NaN if none."""
    w = window * scale
    d = np.asarray(d, np.float64)
    ny, nx = d.shape[0] // w, d.shape[1] // w
    tiles = d[:ny * w, :nx * w].reshape(ny, w, nx, w).swapaxes(1, 2).reshape(-1, w, w)
    inside = mask[:ny * w, :nx * w].reshape(ny, w, nx, w).all(axis=(1, 3)).ravel()
    tiles = tiles[inside]
    if not len(tiles):
        return float("nan"), 0
    hann = np.outer(np.hanning(w), np.hanning(w))
    hann /= np.sqrt(np.mean(hann ** 2))
    tiles = (tiles - tiles.mean(axis=(1, 2), keepdims=True)) * hann
    power = np.abs(np.fft.fft2(tiles)) ** 2 / w ** 4
    energy = power[:, out_of_band_mask((w, w), scale)].sum(axis=1)
    return float(np.sqrt(energy.mean())), int(len(tiles))


# -------------------------------------------------------------------- methods

def method_rows(params: dict) -> list[tuple[str, dict]]:
    rows = [("bicubic", dict(method="bicubic")),
            ("migrate", dict(method="migrate")),
            ("migrate, noise=0", dict(method="migrate", noise=0)),
            ("migrate, noise=4/255", dict(method="migrate", noise=4 / 255))]
    if params:
        label = ", ".join(f"{k}={v}" for k, v in params.items())
        rows.append((f"migrate, {label}", dict(method="migrate", **params)))
    return rows


def upsample(image, scale, config, device=None) -> np.ndarray:
    return np.asarray(pixmig_cl.upsample(image, scale, device=device, **config), np.float64)


# --------------------------------------------------------------------- tables

def jpeg_section(photos, qualities, scales, rows, device, markdown, max_side):
    inputs = {}
    for name in photos:
        clean = to_u8(sc.area_downsample(load_photo(name, max_side), DOWNSAMPLE))
        for q in qualities:
            inputs[name, q] = jpeg_roundtrip(clean, q)
    sc.print_title(f"JPEG inputs: block mean {DOWNSAMPLE} of the photo, Pillow JPEG (4:2:0), "
                   "decoded",
                   markdown)
    print(sc.format_table(
        ["photo", "input px", "quality", "estimate_noise x255", "B (input, U=1)"],
        [[name, f"{image.shape[1]}x{image.shape[0]}", str(q),
          sc.fmt(255 * pixmig_cl.estimate_noise(image), 2), sc.fmt(seam_ratio(image, 1), 3)]
         for (name, q), image in inputs.items()], markdown))
    columns = [f"{name} q{q}" for name, q in inputs]
    for scale in scales:
        table = []
        for label, config in rows:
            values = [seam_ratio(upsample(image, scale, config, device), scale)
                      for image in inputs.values()]
            table.append([label] + [sc.fmt(v, 3) for v in values] + [sc.fmt(np.mean(values), 3)])
        sc.print_title(f"JPEG seams at {scale}x: B_px (1: no seams)", markdown)
        print(sc.format_table(["method"] + columns + ["mean"], table, markdown))
    print(("\n" if markdown else "") +
          "B_px: mean |luma step| across output rows/cols on the 8-input-px JPEG grid "
          "(multiples of 8U output px) / mean |luma step| at the other input-pixel "
          "boundaries (multiples of U); B (input, U=1): the same of the decoded JPEG, "
          "over all its other steps")


def pair_cells(pairs) -> list[str]:
    """'whole / flat' cells of (whole, flat) pairs, then their means (flat: of the finite)."""
    def mean(values):
        values = [v for v in values if np.isfinite(v)]
        return float(np.mean(values)) if values else float("nan")

    pairs = list(pairs) + [(mean([p[0] for p in pairs]), mean([p[1] for p in pairs]))]
    return [f"{sc.fmt(whole, 2)} / {sc.fmt(flat, 2)}" for whole, flat in pairs]


def grain_section(photos, sigmas, scales, rows, device, markdown, max_side):
    cases = []        # (name, sigma, clean uint8, noisy uint8)
    for p, name in enumerate(photos):
        levels = sc.area_downsample(load_photo(name, max_side), DOWNSAMPLE)
        clean = to_u8(levels)
        for sigma in sigmas:
            cases.append((name, sigma, clean,
                          add_luma_grain(levels, sigma, grain_seed(p, sigma))))
    windows = {}      # case index -> flat windows (the same at every scale)
    results = {}      # (scale, label, case index) -> (whole oob, flat oob)
    for scale in scales:
        clean_out = {}
        for i, (name, sigma, clean, noisy) in enumerate(cases):
            mask = flat_mask(clean, scale)
            for label, config in rows:
                if (name, label) not in clean_out:
                    clean_out[name, label] = luma(upsample(clean, scale, config, device))
                d = luma(upsample(noisy, scale, config, device)) - clean_out[name, label]
                flat, windows[i] = flat_out_of_band_rms(d, scale, mask)
                results[scale, label, i] = (out_of_band_rms(d, scale), flat)
    sc.print_title(f"grain inputs: block mean {DOWNSAMPLE} of the photo + luma Gaussian noise "
                   f"(seed {GRAIN_SEED} + 1000 photo + 10 sigma), uint8", markdown)
    print(sc.format_table(
        ["photo", "input px", "sigma levels", "estimate_noise x255", "flat windows"],
        [[name, f"{noisy.shape[1]}x{noisy.shape[0]}", sc.fmt(float(sigma), 1),
          sc.fmt(255 * pixmig_cl.estimate_noise(noisy), 2), str(windows[i])]
         for i, (name, sigma, _, noisy) in enumerate(cases)], markdown))
    columns = [f"{name} s{sigma:g}" for name, sigma, _, _ in cases]
    bicubic = rows[0][0]
    for scale in scales:
        base = [results[scale, bicubic, i] for i in range(len(cases))]
        table = [[f"{bicubic} (levels)"] + pair_cells(base)]
        for label, _ in rows[1:]:
            table.append([label] + pair_cells(
                [(results[scale, label, i][0] / base[i][0], results[scale, label, i][1]
                  / base[i][1]) for i in range(len(cases))]))
        sc.print_title(f"grain at {scale}x: oob whole picture / flat areas, over bicubic's "
                       "(bicubic's row: levels)", markdown)
        print(sc.format_table(["method"] + columns + ["mean"], table, markdown))
    print(("\n" if markdown else "") +
          "oob: RMS luma (levels) of out(noisy) - out(clean), same method, above the "
          "input's Nyquist (|f| > 1/(2U) cycles/px on either axis): the grain the upsampler "
          "sharpened into new detail; flat: over windows of "
          f"{FLAT_WINDOW}x{FLAT_WINDOW} input px (Hann-tapered) lying wholly where the clean "
          f"input's 5x5 luma std < {FLAT_STD:g} levels (eroded 2 px); n/a: no such window")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scales", type=int, nargs="+", default=None, metavar="U",
                        help=f"upsampling factors (default: {' '.join(map(str, SCALES))})")
    parser.add_argument("--photos", nargs="+", default=None, metavar="NAME",
                        help=f"skimage photos (default: {' '.join(PHOTOS)})")
    parser.add_argument("--qualities", type=int, nargs="+", default=None, metavar="Q",
                        help=f"JPEG qualities (default: {' '.join(map(str, QUALITIES))})")
    parser.add_argument("--sigmas", type=float, nargs="+", default=None, metavar="LEVELS",
                        help=f"grain sigmas, 0-255 levels (default: "
                             f"{' '.join(map(str, SIGMAS))})")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                        help="migrate parameter override, repeatable; adds one row "
                             "'migrate, overrides' after the fixed rows")
    parser.add_argument("--device", default=None, help="OpenCL device index or name part")
    parser.add_argument("--no-jpeg", action="store_true", help="skip the JPEG seams")
    parser.add_argument("--no-grain", action="store_true", help="skip the grain")
    parser.add_argument("--quick", action="store_true",
                        help=f"smoke run: {QUICK['photos'][0]} cropped to {QUICK_SIDE} px, "
                             f"quality {QUICK['qualities'][0]}, sigma {QUICK['sigmas'][0]}, "
                             f"{QUICK['scales'][0]}x (unless given)")
    parser.add_argument("--markdown", action="store_true", help="markdown tables")
    args = parser.parse_args(argv)

    try:
        params = dict(parse_migrate_param(p, pixmig_cl.PRESETS["default"]) for p in args.param)
    except ValueError as error:
        parser.error(str(error))
    defaults = QUICK if args.quick else dict(photos=PHOTOS, qualities=QUALITIES,
                                            sigmas=SIGMAS, scales=SCALES)
    photos = args.photos or defaults["photos"]
    qualities = args.qualities or defaults["qualities"]
    sigmas = args.sigmas or defaults["sigmas"]
    scales = args.scales or defaults["scales"]
    if any(not 1 <= u <= 32 for u in scales):
        parser.error("scales must be between 1 and 32")
    if any(not 1 <= q <= 95 for q in qualities):
        parser.error("JPEG qualities must be between 1 and 95")
    if any(s <= 0 for s in sigmas):
        parser.error("grain sigmas must be positive")
    max_side = QUICK_SIDE if args.quick else None

    start = time.perf_counter()
    rows = method_rows(params)
    print("pixmig_cl robustness report" if not args.markdown
          else "## pixmig_cl robustness report\n")
    sc.print_system_info(sc.system_info(pixmig_cl, args.device), args.markdown)
    print(("- " if args.markdown else "") +
          f"photos: {' '.join(photos)}{f' (cropped to {max_side} px)' if max_side else ''}, "
          f"block mean {DOWNSAMPLE}; scales: {' '.join(map(str, scales))}; JPEG qualities: "
          f"{' '.join(map(str, qualities))}; grain sigmas: {' '.join(f'{s:g}' for s in sigmas)} "
          f"levels; migrate default: {pixmig_cl.PRESETS['default']}")
    if not args.no_jpeg:
        jpeg_section(photos, qualities, scales, rows, args.device, args.markdown, max_side)
    if not args.no_grain:
        grain_section(photos, sigmas, scales, rows, args.device, args.markdown, max_side)
    print(("\n" if args.markdown else "\n") + f"total {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
