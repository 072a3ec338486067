"""Does sharpening migrate's output buy the issue-6 gradient goal without losing PSNR?

    python tools/sharpen_tradeoff.py [--scale 8]

For scikit-image's astronaut, chelsea and coffee (area-downsampled by U, as in
tools/quality.py), sharpens the default migrate result with an unsharp mask
(amount a, Gaussian sigma s in output pixels) or by min/max snapping
(Kramer-Bruckner: each pixel moves by a fraction a towards whichever of its
(2r+1)^2 window's minimum or maximum is nearer, k rounds), restores its
consistency with the input by six rounds of back-projection (bilinear spread
of the area-downsampled residual), clips to 0-1 and prints the PSNR against
the original and the 99th-percentile gradient ratio (the issue's goal: >= 0.8
with PSNR >= bicubic's).

The "contrast q" rows snap only where the result's own (2r+1)^2 luminance
range is in its top (100 - q) %: sharpening the strongest edges the input
implies, which a method could do.

The "oracle" rows snap only within 2 px of the pixels where the *original*'s
gradient is at least 0.8 times its 99th percentile: sharpening exactly where
the truth is sharp, which no method can know.  If even that loses PSNR, the
edges the input implies are not where, or not as simple as, the truth's.
A measurement for docs/BENCHMARKS.md, not a method.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy import ndimage

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402

AMOUNTS = (0.5, 1.0, 2.0, 4.0)
SIGMAS = (0.7, 1.5, 3.0)
# (radius r, rounds k, amount a) of min/max snapping.
SNAPS = ((1, 1, 0.5), (1, 1, 1.0), (1, 2, 1.0), (2, 1, 1.0))
# (percentile q, radius, rounds, amount) of snapping gated by the result's local contrast.
GATED_SNAPS = ((97, 2, 1, 0.7), (97, 2, 1, 1.0), (94, 2, 1, 0.7))


def back_project(result, source, scale, rounds=6):
    for _ in range(rounds):
        residual = source - sc.area_downsample(result, scale)
        result = result + ndimage.zoom(residual, (scale, scale, 1), order=1, mode="nearest",
                                       grid_mode=True)
    return result


def snap(image, radius, rounds, amount):
    """Kramer-Bruckner snapping per channel: towards the nearer of the window's min and max."""
    size = (2 * radius + 1, 2 * radius + 1) + (1,) * (image.ndim - 2)
    for _ in range(rounds):
        low = ndimage.minimum_filter(image, size)
        high = ndimage.maximum_filter(image, size)
        nearer = np.where(image - low < high - image, low, high)
        image = image + amount * (nearer - image)
    return image


def contrast_mask(image, radius, percentile):
    """Pixels whose (2r+1)^2 window spans a luminance range in the image's top (100 - q) %."""
    size = (2 * radius + 1, 2 * radius + 1) + (1,) * (image.ndim - 2)
    spread = (sc.luminance(ndimage.maximum_filter(image, size))
              - sc.luminance(ndimage.minimum_filter(image, size)))
    return (spread >= np.percentile(spread, percentile))[..., None]


def oracle_mask(original, dilation=2):
    """Pixels within `dilation` px of the original's strongest gradients (>= 0.8 x p99)."""
    magnitude = sc.gradient_magnitude(original)
    strong = magnitude >= 0.8 * np.percentile(magnitude, 99)
    return ndimage.binary_dilation(strong, iterations=dilation)[..., None]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scale", type=int, default=8)
    args = parser.parse_args(argv)
    pixmig_cl = sc.import_pixmig()

    scale = args.scale
    for name in sc.PHOTOS:
        original = sc.photo(name, scale)
        source8 = sc.to_uint8(sc.area_downsample(original, scale))
        source = sc.as_unit_float(source8)
        migrate = sc.as_unit_float(pixmig_cl.upsample(source8, scale, method="migrate"))
        bicubic = sc.as_unit_float(pixmig_cl.upsample(source8, scale, method="bicubic"))
        print(f"{name}: bicubic PSNR {sc.psnr(bicubic, original):.2f}; migrate PSNR "
              f"{sc.psnr(migrate, original):.2f}, grad "
              f"{sc.gradient_percentile_ratio(migrate, original, 99):.3f}")
        for amount in AMOUNTS:
            for sigma in SIGMAS:
                blurred = ndimage.gaussian_filter(migrate, (sigma, sigma, 0))
                sharpened = migrate + amount * (migrate - blurred)
                result = np.clip(back_project(sharpened, source, scale), 0, 1)
                report(f"unsharp a={amount:g} s={sigma:g}", result, original)
        oracle = oracle_mask(original)
        for radius, rounds, amount in SNAPS:
            snapped = snap(migrate, radius, rounds, amount)
            for where, sharpened in (("everywhere", snapped),
                                     ("oracle", np.where(oracle, snapped, migrate))):
                result = np.clip(back_project(sharpened, source, scale), 0, 1)
                report(f"snap r={radius} k={rounds} a={amount:g} {where}", result, original)
        for percentile, radius, rounds, amount in GATED_SNAPS:
            gate = contrast_mask(migrate, radius, percentile)
            sharpened = np.where(gate, snap(migrate, radius, rounds, amount), migrate)
            result = np.clip(back_project(sharpened, source, scale), 0, 1)
            report(f"snap r={radius} k={rounds} a={amount:g} contrast q{percentile}", result,
                   original)
        print(f"  (oracle mask: {100 * oracle.mean():.1f} % of the pixels)")


def report(label, result, original):
    print(f"  {label}: PSNR {sc.psnr(result, original):.2f} "
          f"grad {sc.gradient_percentile_ratio(result, original, 99):.3f}", flush=True)


if __name__ == "__main__":
    main()
