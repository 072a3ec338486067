"""Migrate against bicubic on scikit-image pictures the issue-6 defaults were not tuned on.

    python tools/holdout.py [--scale 8]

Each picture is area-downsampled by U and upsampled back; prints PSNR dB /
gradient p99 ratio (tools/_scenes.py's definitions) for bicubic, the default
migrate and the default with home_pull=0.
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402

pixmig_cl = sc.import_pixmig()
from skimage import data  # noqa: E402

PICTURES = ("camera", "text", "rocket", "coins", "page")

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--scale", type=int, default=8, help="upsampling factor U (default 8)")
U = parser.parse_args().scale
for name in PICTURES:
    img = sc.as_unit_float(getattr(data, name)())
    r, c = img.shape[:2]; img = img[:r - r % U, :c - c % U]
    src = sc.to_uint8(sc.area_downsample(img, U))
    out = []
    for lab, kw in (("bicubic", dict(method="bicubic")), ("migrate", {}), ("pull0", dict(home_pull=0))):
        res = sc.as_unit_float(pixmig_cl.upsample(src, U, **kw))
        out.append(f"{lab} {sc.psnr(res, img):.2f}/{sc.gradient_percentile_ratio(res, img, 99):.2f}")
    print(name, img.shape, "  ".join(out))
