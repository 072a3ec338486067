#!/usr/bin/env python
"""Quality of pixmig_cl's upsampling methods on scenes with known geometry
and on photographs.

Synthetic scenes are rendered at the output size with 8x8 supersampling (the
ground truth), area-downsampled by U (block mean) to make the input, and
upsampled back by each method.  Photographs are area-downsampled by U and
upsampled back.  One table per scene, one row per method; see
`python tools/quality.py --help` and the legend printed under each table.

    python tools/quality.py                     # U = 8, full size (~1 min)
    python tools/quality.py --quick             # smaller scenes, smoke run
    python tools/quality.py --scales 4 8 --markdown
    python tools/quality.py --param rank_top=0.25 --param iterations=80
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402

pixmig_cl = sc.import_pixmig()

FULL_INPUT, QUICK_INPUT = 64, 32          # synthetic input side, input pixels
QUICK_PHOTO_SIDE = 256                    # --quick crops photos to this side


def parse_param(text: str, base) -> tuple[str, object]:
    """'key=value' -> (key, value typed like the preset's field)."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"--param wants key=value, got {text!r}")
    if not hasattr(base, key):
        raise argparse.ArgumentTypeError(
            f"unknown migrate parameter {key!r}; known: {', '.join(sorted(vars(base)))}")
    default = getattr(base, key)
    try:
        if isinstance(default, bool):
            if raw.lower() not in ("1", "0", "true", "false", "yes", "no", "on", "off"):
                raise ValueError(raw)
            value = raw.lower() in ("1", "true", "yes", "on")
        elif isinstance(default, int):
            value = int(raw)
        elif isinstance(default, float):
            value = float(raw)
        else:
            value = raw
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--param {key}: {raw!r} is not a {type(default).__name__}") from None
    return key, value


def method_rows(preset: str, params: dict) -> list[tuple[str, dict]]:
    rows = [("nearest", dict(method="nearest")), ("bicubic", dict(method="bicubic")),
            (f"migrate ({preset})", dict(method="migrate", preset=preset))]
    if params:
        label = ", ".join(f"{k}={v}" for k, v in params.items())
        rows.append((f"migrate ({preset}; {label})", dict(method="migrate", preset=preset,
                                                          **params)))
    if preset != "thesis":
        rows.append(("migrate (thesis)", dict(method="migrate", preset="thesis")))
    rows += [("roundup (cross, 1 pass)", dict(method="roundup", passes=1)),
             ("roundup (cross, 2 passes)", dict(method="roundup", passes=2)),
             ("geodesic (cross)", dict(method="geodesic"))]
    return rows


def run_method(image, scale, config, device):
    """(seconds, result or None, error text or None).

    The method runs twice on the same image and the second call is timed: the
    first builds the programs and lets PoCL specialise the kernels for the
    work sizes, which would otherwise dominate these small images' times."""
    try:
        pixmig_cl.upsample(image, scale, device=device, **config)
        seconds, result = sc.timed(pixmig_cl.upsample, image, scale, device=device, **config)
        return seconds, result, None
    except Exception as error:  # noqa: BLE001 - reported in the table
        return float("nan"), None, f"{type(error).__name__}: {error}"


# ----------------------------------------------------------------- tables

SCENE_COLUMNS = {
    "disk": ["width 10-90 px", "r50-R px", "contour RMS px"],
    "square": ["width 10-90 px", "d50 px", "side RMS px (4 sides)", "wobble px"],
    "line": ["contrast", "FWHM px", "offset px"],
    "smooth": ["grad p99.9 ratio"],
}

SCENE_LEGEND = {
    "disk": "width: 10-90 % rise of the radial profile (0.25 px bins); r50-R: 50 % crossing "
            "minus true radius (>0: disk grew); contour RMS: radial RMS error of the 50 % "
            "iso-contour; overshoot: pixels outside the input's [min, max] (+-1e-3)",
    "square": "profile over signed distance to the nearest side (>0 outside), corners "
              "excluded; d50: 50 % crossing (>0: square grew); side RMS: RMS distance of the "
              "50 % iso-contour from each true side line; wobble: mean over sides of the RMS "
              "about the best-fit line (offset and tilt removed)",
    "line": "cross-line profile (0.25 px bins), 1 = line level, 0 = background; contrast: "
            "peak minus local background (truth ~1); FWHM at half contrast (true width = U); "
            "offset: FWHM centre minus true centre",
    "smooth": "grad p99.9 ratio: 99.9th percentile of |gradient| over the truth's "
              "(>1: spurious edges or steps)",
}


def scene_cells(kind, metrics):
    if kind == "disk":
        return [sc.fmt(metrics["width"], 2), sc.fmt(metrics["displacement"], 2),
                sc.fmt(metrics["contour_rms"], 2)]
    if kind == "square":
        return [sc.fmt(metrics["width"], 2), sc.fmt(metrics["displacement"], 2),
                "/".join(sc.fmt(v, 2) for v in metrics["straight_sides"]),
                sc.fmt(metrics["wobble"], 2)]
    if kind == "line":
        return [sc.fmt(metrics["contrast"], 3), sc.fmt(metrics["fwhm"], 2),
                sc.fmt(metrics["offset"], 2)]
    return [sc.fmt(metrics["grad_ratio"], 2)]


def measure_scene(image, scene):
    if scene.kind == "disk":
        return sc.disk_metrics(image, scene)
    if scene.kind == "square":
        return sc.square_metrics(image, scene)
    if scene.kind == "line":
        return sc.line_metrics(image, scene)
    return dict(grad_ratio=sc.gradient_percentile_ratio(image, scene.truth, 99.9))


def scene_table(scene, rows, device, markdown):
    source = scene.input
    low, high = float(source.min()), float(source.max())
    headers = ["method", "time s", "PSNR dB", "non-finite", "overshoot %"] \
        + SCENE_COLUMNS[scene.kind]
    table = [["truth", "-", "inf", "0", sc.fmt(100 * sc.overshoot_fraction(scene.truth, low,
                                                                           high), 2)]
             + scene_cells(scene.kind, measure_scene(scene.truth, scene))]
    errors = []
    for label, config in rows:
        seconds, result, error = run_method(source, scene.scale, config, device)
        if error:
            errors.append(f"{label}: {error}")
            table.append([label, "error"] + ["-"] * (len(headers) - 2))
            continue
        result = np.asarray(result, np.float64)
        if result.shape != scene.truth.shape:
            errors.append(f"{label}: output shape {result.shape}, expected {scene.truth.shape}")
            table.append([label, sc.fmt(seconds, 3)] + ["shape!"] * (len(headers) - 2))
            continue
        table.append([label, sc.fmt(seconds, 3), sc.fmt(sc.psnr(result, scene.truth), 2),
                      str(int(np.sum(~np.isfinite(result)))),
                      sc.fmt(100 * sc.overshoot_fraction(result, low, high), 2)]
                     + scene_cells(scene.kind, measure_scene(result, scene)))
    n = source.shape[0]
    sc.print_title(f"{scene.name}: U={scene.scale}, input {n}x{n} -> {scene.size}x{scene.size}",
                   markdown)
    print(sc.format_table(headers, table, markdown))
    print(("\n" if markdown else "") + SCENE_LEGEND[scene.kind])
    for line in errors:
        print(f"  ERROR {line}")


def photo_table(name, scale, rows, device, markdown, max_side):
    original = sc.photo(name, scale, max_side)
    source = sc.to_uint8(sc.area_downsample(original, scale))
    source_float = sc.as_unit_float(source)
    headers = ["method", "time s", "PSNR dB", "back-proj PSNR dB", "grad p99 ratio"]
    table, errors = [], []
    for label, config in rows:
        seconds, result, error = run_method(source, scale, config, device)
        if error or result.shape != original.shape:
            errors.append(f"{label}: {error or f'output shape {result.shape}'}")
            table.append([label, "error"] + ["-"] * (len(headers) - 2))
            continue
        result = sc.as_unit_float(result)
        table.append([label, sc.fmt(seconds, 3), sc.fmt(sc.psnr(result, original), 2),
                      sc.fmt(sc.psnr(sc.area_downsample(result, scale), source_float), 2),
                      sc.fmt(sc.gradient_percentile_ratio(result, original, 99), 2)])
    rows_in, cols_in = source.shape[:2]
    sc.print_title(f"photo {name}: U={scale}, input {cols_in}x{rows_in} (uint8 RGB) -> "
                   f"{original.shape[1]}x{original.shape[0]}", markdown)
    print(sc.format_table(headers, table, markdown))
    for line in errors:
        print(f"  ERROR {line}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scales", type=int, nargs="+", default=[8], metavar="U",
                        help="upsampling factors (default: 8)")
    parser.add_argument("--preset", default="default", choices=sorted(pixmig_cl.PRESETS),
                        help="preset of the main migrate row (default: default); a "
                             "'migrate (thesis)' row is always added")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                        help="migrate parameter override, repeatable; adds a row "
                             "'migrate (preset; overrides)' next to the untouched preset")
    parser.add_argument("--device", default=None, help="OpenCL device index or name part")
    parser.add_argument("--quick", action="store_true",
                        help=f"smoke run: {QUICK_INPUT}x{QUICK_INPUT} synthetic inputs "
                             f"(else {FULL_INPUT}x{FULL_INPUT}), photos cropped to "
                             f"{QUICK_PHOTO_SIDE} px")
    parser.add_argument("--no-photos", action="store_true", help="synthetic scenes only")
    parser.add_argument("--markdown", action="store_true", help="markdown tables")
    args = parser.parse_args(argv)

    base = pixmig_cl.PRESETS[args.preset]
    try:
        params = dict(parse_param(p, base) for p in args.param)
    except argparse.ArgumentTypeError as error:
        parser.error(str(error))
    if any(not 1 <= u <= 32 for u in args.scales):
        parser.error("scales must be between 1 and 32")

    start = time.perf_counter()
    rows = method_rows(args.preset, params)
    print("pixmig_cl quality report" if not args.markdown else "## pixmig_cl quality report\n")
    sc.print_system_info(sc.system_info(pixmig_cl, args.device), args.markdown)
    print(("- " if args.markdown else "") +
          f"scales: {' '.join(map(str, args.scales))}; synthetic input "
          f"{QUICK_INPUT if args.quick else FULL_INPUT} px, truth 8x8 supersampled "
          f"(smooth field 2x2), float32; photos uint8 RGB; "
          f"migrate {args.preset}: {pixmig_cl.PRESETS[args.preset]}"
          + ("" if args.preset == "thesis" else f"; thesis: {pixmig_cl.PRESETS['thesis']}"))

    input_size = QUICK_INPUT if args.quick else FULL_INPUT
    for scale in args.scales:
        for scene in sc.make_scenes(input_size, scale):
            scene_table(scene, rows, args.device, args.markdown)
        if not args.no_photos:
            for name in sc.PHOTOS:
                photo_table(name, scale, rows, args.device, args.markdown,
                            QUICK_PHOTO_SIDE if args.quick else None)
    print(("\n" if args.markdown else "\n") +
          f"total {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
