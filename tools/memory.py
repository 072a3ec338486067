#!/usr/bin/env python
"""Peak memory of `pixmig upsample` on a large job, measured in a child process.

Makes a photo of --megapixels (skimage's astronaut, resized to a 16:9 frame),
runs ``pixmig upsample IN OUT --scale U`` as a subprocess and reports its wall
time and peak resident memory (``resource.getrusage(RUSAGE_CHILDREN)``,
``ru_maxrss``), the output size, and the file size.  The default is the
issue's case: a 2-megapixel photo at 16x, a 512-megapixel PNG.

    python tools/memory.py                       # 2 MP, 16x, migrate, PNG
    python tools/memory.py --megapixels 0.5 --scale 8 --method roundup --format tif
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--megapixels", type=float, default=2.0)
    parser.add_argument("--scale", type=int, default=16)
    parser.add_argument("--method", default="migrate")
    parser.add_argument("--format", default="png", choices=("png", "tif"))
    parser.add_argument("--keep", metavar="DIR", help="write the files here and keep them")
    parser.add_argument("--extra", default="", help="extra pixmig options, one string")
    return parser.parse_args(argv)


def make_photo(megapixels: float):
    import numpy as np
    from skimage import data, transform

    rows = int(round((megapixels * 1e6 * 9 / 16) ** 0.5))
    cols = int(round(rows * 16 / 9))
    photo = transform.resize(data.astronaut(), (rows, cols), anti_aliasing=True)
    return (photo * 255).round().astype(np.uint8)


def main(argv=None) -> int:
    args = parse_args(argv)
    import imageio.v3 as iio

    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="pixmig-mem-"))
    folder.mkdir(parents=True, exist_ok=True)
    photo = make_photo(args.megapixels)
    source = folder / "photo.png"
    iio.imwrite(source, photo)
    target = folder / f"photo-{args.method}-{args.scale}x.{args.format}"
    command = [sys.executable, "-m", "pixmig_cl.cli", "upsample", str(source), str(target),
               "--scale", str(args.scale), "--method", args.method,
               *args.extra.split()]
    start = time.perf_counter()
    done = subprocess.run(command)
    wall = time.perf_counter() - start
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    rows, cols = photo.shape[:2]
    print(f"input {cols}x{rows} ({rows * cols / 1e6:.2f} MP), {args.method} {args.scale}x -> "
          f"{cols * args.scale}x{rows * args.scale} "
          f"({rows * cols * args.scale ** 2 / 1e6:.0f} MP), exit {done.returncode}")
    print(f"wall {wall:.1f} s, peak RSS {peak_kib / 2**20:.2f} GiB")
    if target.exists():
        print(f"output {target.stat().st_size / 2**20:.0f} MiB")
        if not args.keep:
            target.unlink()
    if not args.keep:
        source.unlink()
        os.rmdir(folder)
    return done.returncode


if __name__ == "__main__":
    sys.exit(main())
