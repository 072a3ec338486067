"""Issue 6's in-process speed proxy: migrate's default against the same pipeline
with the issue-6 additions off, and with the back-projection's focus off, in one
process, alternating, on a 512x512 photo.

    python tools/core_ratio.py [--rounds 8] [--scale 8]

The additions off: edge_floor = edge_peak = anchor = home_pull = 0 and
backproject = 0 (election, sub-pixel anchors, home pull, output-level
back-projection).  The issue's own bar is the core issue's code: run
`tools/ab_speed.py` on a worktree of 002b76e (the last commit before issue 6)
and on this checkout in turn for that.
"""
import argparse
import sys
import time

import numpy as np

#: The issue-6 additions, all off: the core pipeline as the current code runs it.
CORE = dict(edge_floor=0.0, edge_peak=0.0, anchor=0.0, backproject=0, home_pull=0.0)
VARIANTS = {"core (issue-6 additions off)": CORE,
            "default, focus off": dict(backproject_focus=False),
            "default": {}}


def measure(image, scale: int, rounds: int, variants=VARIANTS) -> dict:
    """{variant: [seconds per round]}, the variants alternating, one warm-up each."""
    import pixmig_cl

    times = {name: [] for name in variants}
    for params in variants.values():
        pixmig_cl.upsample(image, scale, **params)  # builds, allocations
    for _ in range(rounds):
        for name, params in variants.items():
            start = time.perf_counter()
            pixmig_cl.upsample(image, scale, **params)
            times[name].append(time.perf_counter() - start)
    return times


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=8, help="alternating rounds (default 8)")
    parser.add_argument("--scale", type=int, default=8, help="upsampling factor (default 8)")
    parser.add_argument("--size", type=int, default=512, help="photo side (default 512)")
    args = parser.parse_args(argv)
    sys.path.insert(0, __file__.rsplit("/", 1)[0])
    import _scenes as sc

    image = sc.bench_photo(args.size)
    times = measure(image, args.scale, args.rounds)
    core = list(times.values())[0]
    for name, values in times.items():
        print(f"{name}: min {min(values):.3f} s, median {np.median(values):.3f} s; "
              f"ratio to the core {min(values) / min(core):.2f} (min) / "
              f"{np.median(values) / np.median(core):.2f} (median)")


if __name__ == "__main__":
    main()
