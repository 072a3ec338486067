#!/usr/bin/env python
"""Issue 6 prototype: two-colour snapping and an exact back-projection on top of migrate.

    python tools/twocolour_tradeoff.py            # the table in docs/BENCHMARKS.md (~25 s)
    python tools/twocolour_tradeoff.py --sweep    # every k and contrast band

Each row post-processes the default migrate output at 8x in NumPy (not in
the package):
1. snapping: where the input's 3x3 window spans a contrast of at least
   `low` (fully from `high`), each output pixel's grey level t, read between
   the window's min and max (bilinearly upsampled), is pushed to
   0.5 + k (t - 0.5), clipped, the colour moved by the same amount;
2. then `rounds` Irani-Peleg rounds on the output itself (quality.back_project:
   the residual of the block means, upsampled bilinearly, added; clipped to 0-1).

k = 1 is step 2 alone (no snap, not even its clip).  Printed: the text scene's PSNR and contour distance,
the 20 deg square's corner cut and displacement, and the photos' PSNR dB /
gradient p99 ratio (tools/quality.py's definitions).
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402
import quality  # noqa: E402

pixmig_cl = sc.import_pixmig()

SCALE = 8
ROWS = (("migrate (default)", None), ("+ 6 back-projection rounds (k = 1)", dict(k=1.0)),
        ("+ snap k 1.5, contrast 0.4-0.6, 6 rounds", dict(k=1.5, low=0.4, high=0.6)),
        ("+ snap k 2, contrast 0.3-0.5, 6 rounds", dict(k=2.0, low=0.3, high=0.5)),
        ("+ snap k 3, contrast 0.3-0.5, 6 rounds", dict(k=3.0, low=0.3, high=0.5)),
        ("+ snap k 2, contrast 0.15-0.3, 6 rounds", dict(k=2.0, low=0.15, high=0.3)))


def snap(result, image, scale: int, *, k: float = 2.0, low: float = 0.3, high: float = 0.5,
         rounds: int = 6) -> np.ndarray:
    """`result` (0-1 float, the upsampling of `image`) snapped towards its local
    two colours by `k`, then back-projected `rounds` times onto `image`."""
    from scipy.ndimage import maximum_filter, minimum_filter
    from skimage.transform import resize

    image = np.asarray(image, np.float64)
    result = np.asarray(result, np.float64)
    if k == 1:                              # no snap (it would clip to the window's range)
        out = result.astype(np.float32)
        return quality.back_project(out, image.astype(np.float32), scale, rounds) \
            if rounds else out
    grey = image if image.ndim == 2 else image.mean(axis=2)
    darkest, lightest = minimum_filter(grey, 3, mode="nearest"), maximum_filter(grey, 3,
                                                                                mode="nearest")
    weight = np.clip((lightest - darkest - low) / (high - low), 0, 1)

    def up(plane):
        return resize(plane, result.shape[:2], order=1, mode="edge")

    dark, light, weight = up(darkest), up(lightest), up(weight)
    level = result if result.ndim == 2 else result.mean(axis=2)
    t = (level - dark) / np.maximum(light - dark, 1e-6)
    moved = weight * (dark + (light - dark) * np.clip((t - 0.5) * k + 0.5, 0, 1) - level)
    out = np.clip(result + (moved if result.ndim == 2 else moved[..., None]), 0, 1)
    out = out.astype(np.float32)
    return quality.back_project(out, image.astype(np.float32), scale, rounds) if rounds else out


def measure(label, settings):
    cells = [label]
    text, square = quality.text_scene(SCALE), sc.square_scene(quality.FULL_INPUT, SCALE)
    for scene in (text, square):
        if scene is None:
            cells += ["-", "-"]
            continue
        base = pixmig_cl.upsample(scene.input, SCALE)
        out = base if settings is None else snap(base, scene.input, SCALE, **settings)
        if scene.kind == "text":
            m = quality.text_metrics(np.clip(out, 0, 1), scene)
            cells += [sc.fmt(m["psnr"], 2), sc.fmt(m["contour_rms"], 2)]
        else:
            cells += [sc.fmt(float(np.mean(np.abs(quality.corner_cuts(out, scene)))), 2),
                      sc.fmt(quality.square_extra(out, scene)["disp_rms"], 2)]
    for name in sc.PHOTOS:
        original = sc.photo(name, SCALE)
        source = sc.to_uint8(sc.area_downsample(original, SCALE))
        base = sc.as_unit_float(pixmig_cl.upsample(source, SCALE))
        out = base if settings is None else snap(base, sc.as_unit_float(source), SCALE,
                                                 **settings)
        cells.append(f"{sc.psnr(out, original):.2f} / "
                     f"{sc.gradient_percentile_ratio(out, original, 99):.3f}")
    return cells


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", action="store_true", help="k 1.5 2 3 4 x three bands")
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args(argv)
    rows = ROWS if not args.sweep else [
        (f"+ snap k {k:g}, contrast {a:g}-{b:g}, 6 rounds", dict(k=k, low=a, high=b))
        for k, (a, b) in itertools.product((1.5, 2, 3, 4), ((0.3, 0.5), (0.4, 0.6),
                                                            (0.5, 0.7)))]
    headers = ["at 8x", f"text {quality.TEXT_SIZE} px PSNR dB", "text contour RMS px",
               "corner cut px", "square disp px"] + [f"{n} PSNR / grad p99" for n in sc.PHOTOS]
    table = [measure(label, settings) for label, settings in rows]
    print(sc.format_table(headers, table, args.markdown))


if __name__ == "__main__":
    main()
