#!/usr/bin/env python
"""Where issue 6's photo gradient p99 is lost: at the original's strongest pixels.

For each of tools/quality.py's photos (area-downsampled by U, then upsampled
back with default migrate), prints the original's and the result's 99th
percentile of |gradient|, how much of the result reaches the original's
p99, and, at the original's top 1 % pixels, the result's strongest gradient
within `--reach` px over the original's there (median). A ratio well below
1 there means those pixels are detail the U x U block means do not hold, not
edges left soft.

    python tools/gradient_where.py [--scale 8] [--reach 4] [--learned]

With --learned (the peers extra), Anime4KCPP's ARNet-HDN's row follows each
photo's. With --nearest, nearest-neighbour's row too: a perfect step at every
block boundary, i.e. what steps between the input's own block means can give.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402

pixmig_cl = sc.import_pixmig()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=int, default=8, help="upsampling factor U (default 8)")
    parser.add_argument("--reach", type=int, default=4, help="search radius in output px")
    parser.add_argument("--learned", action="store_true", help="also ARNet-HDN (peers extra)")
    parser.add_argument("--nearest", action="store_true",
                        help="also nearest-neighbour: a step at every block boundary")
    args = parser.parse_args(argv)
    methods = [("migrate", lambda image, scale: pixmig_cl.upsample(image, scale))]
    if args.learned:
        methods.append(("ARNet-HDN", sc.learned_upscaler("arnet-hdn")))
    if args.nearest:
        methods.append(("nearest", lambda image, scale: pixmig_cl.upsample(
            image, scale, method="nearest")))
    from scipy.ndimage import maximum_filter

    print("photo      method     orig p99  its p99  its >= orig p99  its near orig top 1 % / orig")
    for name in sc.PHOTOS:
        original = sc.photo(name, args.scale)
        small = sc.to_uint8(sc.area_downsample(original, args.scale))
        g_orig = sc.gradient_magnitude(original)
        p99 = np.percentile(g_orig, 99)
        top = g_orig >= p99
        for label, upscale in methods:
            g_its = sc.gradient_magnitude(sc.as_unit_float(upscale(small, args.scale)))
            near = maximum_filter(g_its, size=2 * args.reach + 1)
            print(f"{name:10s} {label:10s} {p99:8.3f}  {np.percentile(g_its, 99):7.3f}  "
                  f"{100 * np.mean(g_its >= p99):13.2f} %  "
                  f"{np.median(near[top] / g_orig[top]):10.2f}")


if __name__ == "__main__":
    main()
