"""Alternate-able speed check of one checkout: migrate and bicubic at 8x on a
512x512 photo, min and median of 4 warm runs, beside Pillow's bicubic in the
same process.

    python tools/ab_speed.py /path/to/checkout     # e.g. a `git worktree` of an old commit

Run it for two checkouts in turn, a few times (these machines are noisy), with
a POCL_CACHE_DIR of its own for each so that neither rebuilds the other's kernels.
"""
import sys
import time

import numpy as np


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    checkout = argv[0] if argv else "."
    sys.path.insert(0, checkout)
    import pixmig_cl
    from PIL import Image
    from skimage import data, transform

    photo = transform.resize(data.astronaut(), (512, 512), anti_aliasing=True)
    image = np.rint(photo * 255).astype(np.uint8)
    for method in ("migrate", "bicubic"):
        pixmig_cl.upsample(image, 8, method=method)  # warm-up: builds, first allocations
        times = []
        for _ in range(4):
            start = time.perf_counter()
            pixmig_cl.upsample(image, 8, method=method)
            times.append(time.perf_counter() - start)
        peer = []
        for _ in range(3):
            start = time.perf_counter()
            Image.fromarray(image).resize((4096, 4096), Image.BICUBIC)
            peer.append(time.perf_counter() - start)
        print(f"{checkout} {method}: min {min(times):.3f} s, median {np.median(times):.3f} s; "
              f"Pillow bicubic min {min(peer):.3f} s")


if __name__ == "__main__":
    main()
