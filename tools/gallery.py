#!/usr/bin/env python
"""Regenerate the README's figures in docs/images/ with pixmig's own commands.

Every figure starts from a photograph bundled with scikit-image, area-
downsampled (block mean) to make a small input, and is made by running the
`pixmig` command line in this process (``pixmig_cl.cli.main``), so each
figure is exactly what the command shown in the README writes:

* ``compare``: ``compare-astronaut.jpg``, ``compare-chelsea.jpg``,
  ``compare-coffee.jpg`` -- the photo downsampled 4x, then
  ``pixmig compare small.png --scale 8 -o compare-NAME.jpg`` (every method,
  crop chosen automatically at the strongest edges);
* ``enrich``: ``enrich-sheet.jpg`` -- ``astronaut()[20:276, 130:386]``
  downsampled 4x to 64x64, then ``pixmig upsample --scale 8`` with
  ``--method bicubic``, ``--method roundup`` and ``--method roundup --enrich
  gravel,grass,brick --strength 0.25``, on one contact sheet;
* ``grain``: ``grain-coffee.jpg`` -- ``coffee()`` downsampled 2x with luma
  noise of 6 levels (seed 6), then ``pixmig upsample --scale 4`` with
  ``--method bicubic``, ``--noise 0`` and the default, a crop of each;
* ``warp``: ``warp-before-after.png`` -- the one ``pixmig demo`` writes
  (``chelsea``, ``warp(seed=7)``, default watercolor);
* ``thesis``: ``thesis-vs-default-NAME.jpg`` -- the photo downsampled 4x, then
  ``pixmig compare small.png --scale 8 --methods bicubic,thesis,migrate``
  (the thesis's method, ``--preset thesis``, beside the default);
* ``segments``: ``slic-chelsea.jpg`` -- ``pixmig segments chelsea.png
  --segment-size 30 --seed 7`` of ``chelsea()[40:240, 90:390]`` with ``--segmenter scikit-image``, the default
  and ``--slic-distance sum``, one sheet a row.
* ``learned`` (not in the default set: it needs the ``peers`` extra):
  ``learned-vs-migrate.jpg`` -- tools/quality.py's photo protocol (the photo
  area-downsampled 8x, then 8x back) for astronaut, chelsea and coffee:
  the original, ``pixmig upsample --method bicubic``, ``pixmig upsample``
  (migrate, default) and Anime4KCPP's ARNet-HDN, a 160x160 crop of each at the
  original's strongest edges, labelled with PSNR and the gradient p99 ratio.

    python tools/gallery.py                       # every figure into docs/images/
    python tools/gallery.py --only compare        # just the comparison sheets
    python tools/gallery.py --out /tmp/figures --device cpu

Figures over 300 KB are reported (keep the repository small).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402

pixmig_cl = sc.import_pixmig()
from pixmig_cl import cli  # noqa: E402
from pixmig_cl.compare import contact_sheet  # noqa: E402
from pixmig_cl.imagefile import read_image, write_image  # noqa: E402

DOWNSAMPLE = 4          # photo -> small input
SCALE = 8               # small input -> figure
COMPARE_PHOTOS = ("astronaut", "chelsea", "coffee")
THESIS_PHOTOS = ("astronaut", "chelsea")
ENRICH_CROP = np.s_[20:276, 130:386]  # astronaut's face; 256x256 -> 64x64
SEGMENT_SIZE = 30     # the segments figure's superpixel diameter
SEGMENTS_CROP = np.s_[40:240, 90:390]  # chelsea's face, 300x200
MAX_BYTES = 300_000
GRAIN_DOWNSAMPLE, GRAIN_SCALE = 2, 4      # the grain figure: coffee 200x300, at 4x
GRAIN_SIGMA, GRAIN_SEED = 6.0, 6         # luma grain of 6 levels, the same on R, G, B
GRAIN_CROP = (slice(85, 145), slice(95, 165))  # the cup's rim and the dark coffee
LEARNED_SCALE = 8     # the learned figure follows tools/quality.py's photo protocol
LEARNED_CROP = 160


def small_photo(photo: np.ndarray, factor: int = DOWNSAMPLE) -> np.ndarray:
    """uint8 block mean of `photo` over factor x factor (cut to multiples of it)."""
    rows, cols = (n - n % factor for n in photo.shape[:2])
    return np.rint(sc.area_downsample(photo[:rows, :cols], factor)).astype(np.uint8)


def pixmig(*argv) -> None:
    """Run one `pixmig` command; stop the script if it fails."""
    argv = [str(a) for a in argv]
    code = cli.main(argv)
    if code != 0:
        raise SystemExit(f"pixmig {' '.join(argv)} failed with exit code {code}")


def _compare_sheets(out_dir: Path, work: Path, device, photos, stem: str,
                    options=()) -> list[Path]:
    """`pixmig compare` of each photo downsampled DOWNSAMPLE x, as `stem`-NAME.jpg."""
    from skimage import data

    written = []
    for name in photos:
        source = work / f"{name}-small.png"
        write_image(source, small_photo(getattr(data, name)()))
        target = out_dir / f"{stem}-{name}.jpg"
        pixmig("compare", source, "--scale", SCALE, *options, "-o", target, *device)
        written.append(target)
    return written


def make_compare(out_dir: Path, work: Path, device) -> list[Path]:
    return _compare_sheets(out_dir, work, device, COMPARE_PHOTOS, "compare")


def make_enrich(out_dir: Path, work: Path, device) -> list[Path]:
    from skimage import data

    source = work / "astronaut-face.png"
    write_image(source, small_photo(data.astronaut()[ENRICH_CROP]))
    variants = [("bicubic", ["--method", "bicubic"], f"bicubic {SCALE}x"),
                ("roundup", ["--method", "roundup"], f"roundup {SCALE}x"),
                ("enriched", ["--method", "roundup", "--enrich", "gravel,grass,brick",
                              "--strength", "0.25"],
                 f"roundup {SCALE}x + enrich gravel,grass,brick (0.25)")]
    pictures, labels = [], []
    for stem, options, label in variants:
        result = work / f"face-{stem}.png"
        pixmig("upsample", source, result, "--scale", SCALE, "-q", *options, *device)
        pictures.append(read_image(result))
        labels.append(label)
    target = out_dir / "enrich-sheet.jpg"
    write_image(target, contact_sheet(pictures, labels, len(pictures)))
    return [target]


def make_grain(out_dir: Path, work: Path, device) -> list[Path]:
    """A grainy photo at 4x: bicubic, migrate trusting every pixel (`--noise 0`,
    the behaviour before the noise reading) and migrate's default (`auto`)."""
    from skimage import data

    photo = data.coffee()
    small = small_photo(photo, GRAIN_DOWNSAMPLE).astype(np.float64)
    grain = np.random.default_rng(GRAIN_SEED).normal(0, GRAIN_SIGMA, small.shape[:2])
    source = work / "coffee-grain.png"
    write_image(source, np.clip(np.round(small + grain[..., None]), 0, 255).astype(np.uint8))
    variants = [("bicubic", ["--method", "bicubic"], f"bicubic {GRAIN_SCALE}x"),
                ("exact", ["--noise", "0"], f"migrate {GRAIN_SCALE}x, --noise 0"),
                ("auto", [], f"migrate {GRAIN_SCALE}x (noise auto)")]
    pictures, labels = [], []
    rows, cols = (slice(r.start * GRAIN_SCALE, r.stop * GRAIN_SCALE) for r in GRAIN_CROP)
    for stem, options, label in variants:
        result = work / f"grain-{stem}.png"
        pixmig("upsample", source, result, "--scale", GRAIN_SCALE, "-q", *options, *device)
        pictures.append(read_image(result)[rows, cols])
        labels.append(label)
    target = out_dir / "grain-coffee.jpg"
    write_image(target, contact_sheet(pictures, labels, len(pictures)))
    return [target]


def make_warp(out_dir: Path, work: Path, device) -> list[Path]:
    demo = work / "demo"
    pixmig("demo", demo, "-q", *device)
    target = out_dir / "warp-before-after.png"
    shutil.copyfile(demo / "warp-before-after.png", target)
    return [target]


def make_segments(out_dir: Path, work: Path, device) -> list[Path]:
    from skimage import data

    source = work / "chelsea.png"
    write_image(source, data.chelsea()[SEGMENTS_CROP])
    rows = []
    for stem, options in (("scikit-image", ["--segmenter", "scikit-image"]),
                          ("quadrature", []), ("sum", ["--slic-distance", "sum"])):
        sheet = work / f"segments-{stem}.png"
        pixmig("segments", source, sheet, "--segment-size", SEGMENT_SIZE, "--seed", 7, "-q",
               *options, *device)
        rows.append(read_image(sheet))
    target = out_dir / "slic-chelsea.jpg"
    write_image(target, contact_sheet(
        rows, ["--segmenter scikit-image (before 2026-12-13)",
               "--segmenter opencl (default): quadrature, as Achanta et al.",
               "--slic-distance sum: Eq. 5.1 as written"], 1))
    return [target]


def make_learned(out_dir: Path, work: Path, device) -> list[Path]:
    from pixmig_cl.compare import auto_crop

    learned = sc.learned_upscaler("arnet-hdn")
    pictures, labels = [], []
    for name in COMPARE_PHOTOS:
        original = sc.photo(name, LEARNED_SCALE)
        source = sc.to_uint8(sc.area_downsample(original, LEARNED_SCALE))
        write_image(work / f"{name}-8x-small.png", source)
        results = {}
        for label, options in (("bicubic", ["--method", "bicubic"]), ("migrate", [])):
            path = work / f"{name}-{label}.png"
            pixmig("upsample", work / f"{name}-8x-small.png", path, "--scale", LEARNED_SCALE,
                   "-q", *options, *device)
            results[label] = sc.as_unit_float(read_image(path))
        results["ARNet-HDN"] = sc.as_unit_float(learned(source, LEARNED_SCALE))
        row, col, height, width = auto_crop(sc.to_uint8(original), (LEARNED_CROP,) * 2)
        window = np.s_[row:row + height, col:col + width]
        pictures.append(original[window])
        labels.append(f"{name} original")
        for label, result in results.items():
            pictures.append(result[window])
            labels.append(f"{label} {sc.psnr(result, original):.2f} dB, grad "
                          f"{sc.gradient_percentile_ratio(result, original, 99):.2f}")
    target = out_dir / "learned-vs-migrate.jpg"
    write_image(target, contact_sheet(pictures, labels, 4))
    return [target]


def make_thesis(out_dir: Path, work: Path, device) -> list[Path]:
    return _compare_sheets(out_dir, work, device, THESIS_PHOTOS, "thesis-vs-default",
                           ("--methods", "bicubic,thesis,migrate"))


FIGURES = {"compare": make_compare, "enrich": make_enrich, "grain": make_grain,
           "warp": make_warp,
           "thesis": make_thesis, "segments": make_segments, "learned": make_learned}
DEFAULT_FIGURES = [name for name in FIGURES if name != "learned"]   # pixmig alone


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=sc.REPO_ROOT / "docs" / "images",
                        help="folder of the figures (default: docs/images of this checkout)")
    parser.add_argument("--only", nargs="+", choices=sorted(FIGURES), default=DEFAULT_FIGURES,
                        help="figures to make (default: all but learned, which needs "
                             "the peers extra)")
    parser.add_argument("--device", help="OpenCL device, as for pixmig --device")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    device = ["--device", args.device] if args.device else []
    print(f"pixmig-cl {pixmig_cl.__version__} {sc.checkout_state(pixmig_cl)}".rstrip())
    too_big = []
    with tempfile.TemporaryDirectory(prefix="pixmig-gallery-") as work:
        for name in args.only:
            for path in FIGURES[name](args.out, Path(work), device):
                size = path.stat().st_size
                shape = read_image(path).shape
                print(f"{path}  {shape[1]}x{shape[0]}  {size / 1000:.0f} KB")
                if size > MAX_BYTES:
                    too_big.append(path)
    for path in too_big:
        print(f"warning: {path} is over {MAX_BYTES // 1000} KB", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
