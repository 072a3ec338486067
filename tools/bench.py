#!/usr/bin/env python
"""Time pixmig_cl.upsample on a 512x512 RGB photo against Pillow's bicubic.

The photo is skimage.data.astronaut() resized to 512x512 (anti-aliased),
uint8.  For each scale and method the script reports

* first call: the first call of that (method, scale) in this process; the
  very first one ("cold") also pays for OpenCL platform discovery, context
  creation and the program builds;
* warm: median (and min) of --repeats calls after a warm-up;
* Pillow: median of --repeats ``Image.resize(BICUBIC)`` of the same image to
  the same size, and the ratio of our warm median to it.

Run it as a fresh process (``python tools/bench.py``) so that the cold time is
real.  PoCL and pyopencl keep compiled kernels on disk between processes;
--no-disk-cache turns those caches off to time a first-ever build.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402

DEFAULT_METHODS = ("migrate", "bicubic", "nearest")


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5, metavar="N",
                        help="timed repeats per measurement, after one warm-up (default 5)")
    parser.add_argument("--scales", type=int, nargs="+", default=[4, 8], metavar="U",
                        help="upsampling factors (default: 4 8)")
    parser.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS),
                        choices=["migrate", "roundup", "geodesic", "bicubic", "bilinear", "nearest"],
                        help="device methods (default: migrate bicubic nearest); migrate "
                             "uses the default preset")
    parser.add_argument("--device", default=None, help="OpenCL device index or name part")
    parser.add_argument("--size", type=int, default=512, help="photo side (default 512)")
    parser.add_argument("--markdown", action="store_true",
                        help="print markdown tables ready for docs/BENCHMARKS.md")
    parser.add_argument("--no-stages", action="store_true",
                        help="skip the per-stage timing of migrate")
    parser.add_argument("--warp", action="store_true",
                        help="also time the painterly warp on a half-megapixel photo")
    parser.add_argument("--learned", action="store_true",
                        help="also time Anime4KCPP's ARNet-HDN (the learned peer of issue 6; "
                             "needs the peers extra) on the same photo, beside migrate")
    parser.add_argument("--no-disk-cache", action="store_true",
                        help="disable PoCL's and pyopencl's on-disk kernel caches "
                             "(POCL_KERNEL_CACHE=0, PYOPENCL_NO_CACHE=1) so the cold call "
                             "compiles from source")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    return args


def median_time(function, repeats: int) -> tuple[float, float]:
    """(median, min) seconds of `repeats` calls."""
    times = [sc.timed(function)[0] for _ in range(repeats)]
    return statistics.median(times), min(times)


def pillow_resize(image, scale):
    from PIL import Image

    picture = Image.fromarray(image)
    size = (image.shape[1] * scale, image.shape[0] * scale)
    return lambda: picture.resize(size, Image.BICUBIC)


def stage_times(pixmig_cl, image, scale, device, repeats):
    """Median seconds per migrate stage, each followed by queue.finish().

    Rebuilds the pipeline of `pixmig_cl.upsample` from `pixmig_cl.stages`;
    returns (list of (stage, seconds), whether the result equals upsample's)."""
    import importlib

    import numpy as np

    stages = importlib.import_module("pixmig_cl.stages")
    api = importlib.import_module("pixmig_cl.upsample")   # the module, not the function
    get_runtime = importlib.import_module("pixmig_cl.runtime").get_runtime

    rt = get_runtime(device)
    colour, dtype, _ = api._as_float_image(image)
    rows, cols, channels = colour.shape
    out_dtype = api._device_dtype(dtype)
    samples: dict[str, list[float]] = {}
    result = None

    def step(name, function, *args):
        start = time.perf_counter()
        value = function(*args)
        rt.queue.finish()
        samples.setdefault(name, []).append(time.perf_counter() - start)
        return value

    for _ in range(repeats + 1):                      # the first pass is a warm-up
        params = step("noise level (host)", api.resolve_noise, api._params(None, {}), colour,
                      scale)
        edge_floor = api.effective_edge_floor(params)
        colour_buf = step("upload", stages.to_device, rt, colour)
        gradient = step("sobel", stages.sobel_gradient, rt, colour_buf, rows, cols, channels)
        springs = step("spring strength", stages.spring_strength, rt, gradient, rows, cols)
        if params.edge_floor > 0 or params.edge_peak > 0:
            step("edge election", stages.elect_springs, rt, colour_buf, springs, rows, cols,
                 channels, edge_floor, params.edge_peak, params.edge_reach)
        step("rank + assign springs", stages.assign_springs, rt, springs, rows, cols,
             api._spring_table(params, scale))
        anchor, anchor_stiffness = None, api.anchor_at(params.anchor, scale)
        if anchor_stiffness > 0 and springs.elected_h is not None:
            anchor = step("sub-pixel anchors", stages.edge_anchors, rt, colour_buf, springs,
                          rows, cols, channels, scale, params.anchor_gap, anchor_stiffness,
                          max(edge_floor, 1e-6))
        pull = None
        if params.home_pull > 0:
            pull = step("home pull", stages.home_pull, rt, colour_buf, rows, cols, channels,
                        params.home_pull, params.free_radius, params.free_contrast,
                        params.free_coherence_low, params.free_coherence_high)
        substeps = api.relax_substeps(params, anchor_stiffness if anchor is not None else 0.0)
        position = step(f"relax ({params.iterations} steps x {substeps})", stages.relax, rt,
                        springs, rows, cols, api._relax_settings(params, scale),
                        params.iterations, None, None, anchor, pull, substeps)
        if params.fidelity > 0:
            step(f"fidelity feedback ({params.fidelity} rounds)", stages.fidelity_colours, rt,
                 colour_buf, position, rows, cols, channels, scale, params.fidelity,
                 params.fidelity_scale, params.fidelity_gain, params.search_rings())
        diagonal = step("choose diagonals", stages.choose_diagonals, rt, colour_buf, rows,
                        cols, channels)
        backproject = render = None
        if params.backproject > 0:
            from pixmig_cl.upsample import channel_range

            source_buf = stages.to_device(rt, colour)
            residual, render, focus = step(
                f"back-projection residual ({params.backproject} steps)",
                stages.backprojection_residual, rt, position, colour_buf, source_buf, rows, cols,
                channels, scale, params.backproject_scale, params.backproject,
                params.search_rings(),
                params.backproject_focus_floor if params.backproject_focus else None,
                params.noise_shrink * params.noise)
            lo, hi = step("back-projection ranges", stages.backprojection_range, rt,
                          source_buf, rows, cols, channels, params.backproject_slack,
                          channel_range(colour))
            backproject = (residual, lo, hi, None, focus)
        if backproject and render is not None:  # the estimate's render is the output plane
            output = step("back-projection onto the estimate's render",
                          stages.backproject_window, rt, render, rows, cols, channels, scale,
                          out_dtype, (0, 0, rows * scale, cols * scale), backproject)
        else:
            output = step("interpolate lattice" + (" + back-projection" if backproject else ""),
                          stages.interpolate_lattice, rt, position, colour_buf, diagonal, rows,
                          cols, channels, scale, out_dtype, params.search_rings(), None,
                          backproject)
        result = step("download", stages.from_device, rt, output,
                      (rows * scale, cols * scale, channels), out_dtype)
    table = [(name, statistics.median(times[1:])) for name, times in samples.items()]
    reference = pixmig_cl.upsample(image, scale, method="migrate", device=device)
    return table, bool(np.array_equal(result, reference))


def warp_times(pixmig_cl, device, repeats):
    """Warm medians for the painterly warp of a ~0.5 MP photo, and its parts.

    Returns rows (part, seconds) and the peer: scipy.ndimage's closing then
    opening with the same 5 px disc on the same photo, the thesis's filter on
    the host."""
    import importlib

    import numpy as np
    from scipy import ndimage
    from skimage import data
    from skimage.transform import resize

    warping = importlib.import_module("pixmig_cl.warping")
    painterly = importlib.import_module("pixmig_cl.painterly")
    photo = np.rint(resize(data.chelsea(), (560, 896), anti_aliasing=True) * 255).astype(np.uint8)
    labels = warping.segment(photo, device=device)
    parts = [
        ("segmentation (pixmig's OpenCL SLIC)", lambda: warping.segment(photo, device=device)),
        ("segmentation (scikit-image SLIC, the old default)",
         lambda: warping.segment(photo, backend="scikit-image")),
        ("springs + relaxation + interpolation",
         lambda: warping.warp(photo, seed=1, style="none", labels=labels, device=device)),
        ("watercolor filter", lambda: painterly.watercolor(photo, device=device)),
        ("watercolor-full filter", lambda: painterly.watercolor(photo, full=True, device=device)),
        ("total: warp + watercolor", lambda: warping.warp(photo, seed=1, device=device)),
    ]
    rows = []
    for name, function in parts:
        function()
        rows.append((name, median_time(function, repeats)[0]))
    disc = painterly.footprint(5)[..., None]
    peer = median_time(lambda: ndimage.grey_opening(
        ndimage.grey_closing(photo, footprint=disc), footprint=disc), repeats)[0]
    return photo.shape, rows, peer


def learned_times(image, scales, results, repeats):
    """Rows (U, learned median s, migrate warm median s or None) for the learned peer."""
    upscale = sc.learned_upscaler("arnet-hdn")
    rows = []
    for scale in scales:
        upscale(image, scale)                                 # warm-up
        learned, _ = median_time(lambda: upscale(image, scale), repeats)
        migrate = next((r[3] for r in results if r[0] == "migrate" and r[1] == scale), None)
        rows.append((scale, learned, migrate))
    return rows


def main(argv=None):
    args = parse_args(argv)
    if args.no_disk_cache:
        os.environ["POCL_KERNEL_CACHE"] = "0"
        os.environ["PYOPENCL_NO_CACHE"] = "1"

    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    import_seconds, pixmig_cl = sc.timed(sc.import_pixmig)
    image = sc.bench_photo(args.size)
    rows, cols = image.shape[:2]

    # ---- timings; nothing before this touches OpenCL
    configs = [(u, m) for u in args.scales for m in args.methods]
    results = []
    cold = None
    for scale, method in configs:
        def call(scale=scale, method=method):
            return pixmig_cl.upsample(image, scale, method=method, device=args.device)

        first, output = sc.timed(call)
        if cold is None:
            cold = (method, scale, first)
        assert output.shape == (rows * scale, cols * scale, 3) and output.dtype == image.dtype
        call()                                                # warm-up
        warm, warm_min = median_time(call, args.repeats)
        resize = pillow_resize(image, scale)
        resize()
        pillow, _ = median_time(resize, args.repeats)
        results.append((method, scale, first, warm, warm_min, pillow))

    stages_table = []
    if not args.no_stages and "migrate" in args.methods:
        for scale in args.scales:
            try:
                stages_table.append((scale, *stage_times(pixmig_cl, image, scale, args.device,
                                                         min(args.repeats, 3))))
            except Exception as error:  # noqa: BLE001 - internal API may move
                stages_table.append((scale, f"{type(error).__name__}: {error}", None))

    warp_report = warp_times(pixmig_cl, args.device, args.repeats) if args.warp else None
    learned_table = learned_times(image, args.scales, results, args.repeats) \
        if args.learned else None

    # ---- report
    md = args.markdown
    print("## pixmig_cl benchmark\n" if md else "pixmig_cl benchmark")
    sc.print_system_info(sc.system_info(pixmig_cl, args.device), md)
    pillow_version = __import__("PIL").__version__
    cache = "off (--no-disk-cache)" if args.no_disk_cache else "on (PoCL/pyopencl defaults)"
    sc.print_system_info([
        ("Pillow", pillow_version),
        ("image", f"skimage astronaut resized to {cols}x{rows}, uint8 RGB"),
        ("repeats", f"{args.repeats} (median; one warm-up first)"),
        ("migrate preset", f"default = {pixmig_cl.PRESETS['default']}"),
        ("kernel disk cache", cache),
        ("import pixmig_cl", f"{import_seconds:.3f} s"),
        ("load average", f"{load_before:.2f} before, "
                         f"{os.getloadavg()[0] if hasattr(os, 'getloadavg') else float('nan'):.2f} "
                         f"after (1 min; other work on the CPUs skews the times)")], md)
    method, scale, first = cold
    warm_same = next(r[3] for r in results if r[0] == method and r[1] == scale)
    overhead = first - warm_same
    cold_line = (f"cold start: first upsample of the process ({method}, U={scale}) took "
                 f"{first:.3f} s, warm median {warm_same:.3f} s -> " + (
                     f"start-up overhead {overhead:.3f} s (OpenCL init, context, program "
                     f"builds)" if overhead > 0 else
                     "no measurable start-up overhead (within the timing noise)"))
    print(("\n" if md else "\n") + cold_line + ("\n" if md else ""))

    headers = ["method", "U", "output", "first call s", "warm median s", "warm min s",
               "Pillow bicubic s", "ours / Pillow"]
    table = []
    for method, scale, first, warm, warm_min, pillow in results:
        label = "migrate (default)" if method == "migrate" else method
        table.append([label, str(scale), f"{cols * scale}x{rows * scale}", sc.fmt(first, 3),
                      sc.fmt(warm, 3), sc.fmt(warm_min, 3), sc.fmt(pillow, 3),
                      f"{warm / pillow:.1f}x"])
    print(sc.format_table(headers, table, md))

    for scale, stage_rows, matches in stages_table:
        sc.print_title(f"migrate stages, U={scale} (median of {min(args.repeats, 3)}, "
                       f"each stage followed by queue.finish())", md)
        if isinstance(stage_rows, str):
            print(f"stage timing unavailable: {stage_rows}")
            continue
        total = sum(t for _, t in stage_rows)
        print(sc.format_table(["stage", "s", "share"],
                              [[name, sc.fmt(t, 4), f"{100 * t / total:.0f} %"]
                               for name, t in stage_rows]
                              + [["total", sc.fmt(total, 4), "100 %"]], md))
        print(("\n" if md else "") + "stage pipeline output equals upsample(): "
              + ("yes" if matches else "NO"))

    if learned_table:
        sc.print_title(f"learned peer: Anime4KCPP ARNet-HDN (pyanime4k "
                       f"{__import__('importlib.metadata').metadata.version('pyanime4k')}, "
                       f"CPU), same photo, median of {args.repeats}", md)
        print(sc.format_table(
            ["U", "output", "ARNet-HDN s", "migrate (default) s", "migrate / ARNet-HDN"],
            [[str(u), f"{cols * u}x{rows * u}", sc.fmt(learned, 3), sc.fmt(migrate, 3),
              "-" if migrate is None else f"{migrate / learned:.2f}x"]
             for u, learned, migrate in learned_table], md))

    if warp_report:
        shape, rows_, peer = warp_report
        sc.print_title(f"painterly warp, chelsea resized to {shape[1]}x{shape[0]} "
                       f"({shape[0] * shape[1] / 1e6:.2f} MP), warm median of {args.repeats}", md)
        print(sc.format_table(["part", "s"], [[name, sc.fmt(t, 3)] for name, t in rows_], md))
        filter_time = dict(rows_)["watercolor filter"]
        print(("\n" if md else "") + f"peer: scipy.ndimage closing + opening (disc 5) of the same "
              f"photo {peer:.3f} s; ours / peer {filter_time / peer:.2f}x")


if __name__ == "__main__":
    main()
