"""The `pixmig` command."""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np

from .compare import as_rgb8 as _as_rgb8, contact_sheet  # one sheet maker
from .progress import say
from .upsample import FILTER_OPTIONS  # the filters' options, in one place

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE = 0, 1, 2


DEPTHS = {"8": np.uint8, "16": np.uint16, "float": np.float32}


class UsageError(ValueError):
    """Bad arguments or input: reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line (and subcommands parsed alike)."""

    #: Positionals may sit among the options ("IN -s 4 OUT"), for commands whose
    #: positionals take a variable count, which plain argparse cuts at the first option.
    intermixed = False
    _inside = False

    def parse_known_args(self, args=None, namespace=None):
        if self._inside:   # parse_known_intermixed_args's own two passes
            return super().parse_known_args(args, namespace)
        self._arguments = list(sys.argv[1:] if args is None else args)
        parsed, extras = super().parse_known_args(args, namespace)
        # Only paths left over after an option ("IN -s 4 OUT") take the second,
        # intermixed parse: every other call, errors and "--" included, stays plain.
        # A "--" ends the options: what follows it is paths, dashes or not.
        cut = extras.index("--") if "--" in extras else len(extras)
        if not (self.intermixed and extras
                and not any(e.startswith("-") for e in extras[:cut])):
            return parsed, extras
        self._inside = True
        try:
            return super().parse_known_intermixed_args(args, namespace)
        finally:
            self._inside = False

    def parse_args(self, args=None, namespace=None):
        namespace, extras = self.parse_known_args(args, namespace)
        if extras:
            # Say it in the command's name, whose --help lists what it takes
            # (the top level's where the word stands before the command).
            commands = getattr(self, "commands", None)
            command = getattr(namespace, "command", None)
            words = self._arguments
            owner = self
            if commands and command in words and extras[0] in words \
                    and words.index(extras[0]) > words.index(command):
                owner = commands.choices.get(command, self)
            owner.error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace

    def error(self, message):
        # argparse reads "--crop -1,0,8,8" as a missing value followed by an option.
        missing = re.match(r"argument (\S+): expected one argument$", message)
        if missing:
            names = missing.group(1).split("/")
            given = getattr(self, "_arguments", [])
            following = [given[i + 1] for i, word in enumerate(given[:-1])
                         if word in names or (word.startswith("--") and len(word) > 2 and
                                              any(n.startswith(word) for n in names))]
            value = following[-1] if following else ""
            # "--tile --scale 2": the value is missing, not a negative one.
            is_option = any(o == value.split("=")[0] or (value.startswith("--") and
                                                        o.startswith(value))
                            for o in self._option_string_actions)
            if value.startswith("-") and not is_option:
                long_name = next((n for n in names if n.startswith("--")), names[0])
                message += (f"; a value that starts with '-' goes after '=': "
                            f"{long_name}={value}")
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _integer(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    return value  # the range is checked where the value is used, with a one-line error


def _ranged_int(text: str, low: int, high: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = low - 1
    if not low <= value <= high:
        raise argparse.ArgumentTypeError(f"{what} must be an integer from {low} to {high}, "
                                         f"got {text!r}")
    return value


def _compression(text: str) -> int:
    return _ranged_int(text, 0, 9, "PNG compression")


def _quality(text: str) -> int:
    return _ranged_int(text, 1, 100, "JPEG quality")


def _pixel_count(text: str) -> int:
    """A pixel count: 200000000, 200_000_000, 200M or 2G (decimal); 0 = no limit."""
    units = {"k": 10**3, "m": 10**6, "g": 10**9}
    number, unit = text.strip(), 1
    if number[-1:].lower() in units:
        number, unit = number[:-1], units[number[-1].lower()]
    try:
        value = float(number) * unit
    except ValueError:
        value = -1.0
    # "inf" and "1e400" are floats too, but no count: refused like "-1", not a traceback.
    if not (math.isfinite(value) and value >= 0 and value == int(value)):
        raise argparse.ArgumentTypeError(
            f"expected a pixel count such as 50000000, 50M or 2G (0 = no limit), got {text!r}")
    return int(value)


#: Commands whose output is larger than their input (they take --scale).
_SCALING_COMMANDS = ("upsample", "lattice", "warp")


def _add_limits(parser, command: str):
    """--max-pixels (and, for scaling commands, --max-output-pixels); main() applies them."""
    from .imagefile import DEFAULT_MAX_OUTPUT_PIXELS, DEFAULT_MAX_PIXELS

    group = parser.add_argument_group("limits")
    group.add_argument("--max-pixels", type=_pixel_count, metavar="N",
                       help=f"refuse inputs of more pixels, a guard against decompression "
                            f"bombs (default {DEFAULT_MAX_PIXELS // 10**6}M; 0 = no limit)")
    if command in _SCALING_COMMANDS:
        group.add_argument("--max-output-pixels", type=_pixel_count, metavar="N",
                           help=f"refuse outputs of more pixels before any work (default "
                                f"{DEFAULT_MAX_OUTPUT_PIXELS // 10**9}G; 0 = no limit)")


def _add_lattice_options(parser):
    """The regions and springs of the warp: `warp` and `segments` move pictures alike."""
    parser.add_argument("--segment-size", type=float, default=40.0,
                        help="superpixel diameter S in px of the picture warped, 4-4000 "
                             "(default 40; thesis 20-80 px of the photo: with --scale U, "
                             "U times that)")
    parser.add_argument("--segmenter", choices=["opencl", "scikit-image"], default="opencl",
                        help="SLIC on the OpenCL device (default), or scikit-image's, which "
                             "pixmig used before 2026-12-13: a seed then gives the picture "
                             "it gave then")
    parser.add_argument("--slic-distance", choices=["quadrature", "sum"], default="quadrature",
                        help="how SLIC combines colour and place: in quadrature as Achanta "
                             "et al. (default, compact regions), or added as the thesis's "
                             "Eq. 5.1 (boundaries follow texture more; opencl only)")
    parser.add_argument("--strength", type=float, default=2.0,
                        help="spring strength gamma, 0-100 (default 2; 0 = no warp; above "
                             "about 2.1 the relaxation takes 2 steps an iteration, above 8.5 "
                             "more: slower)")
    parser.add_argument("--alpha", type=float, default=0.5,
                        help="rest-length exponent in [0, 1] (default 0.5)")
    parser.add_argument("--iterations", type=_integer, default=50,
                        help="relaxation steps (default 50)")
    parser.add_argument("--no-smooth", action="store_true",
                        help="skip the cross-bilateral smoothing of the spring parameters")
    parser.add_argument("--unbuckle", type=_integer, default=2, metavar="N",
                        help="rounds of the filter that removes the lattice's node-scale "
                             "buckling (default 2; 0 = the thesis's lattice, which shreds "
                             "fine texture where regions swell)")


def _check_segmenter(args) -> None:
    if args.segmenter == "scikit-image" and args.slic_distance != "quadrature":
        raise UsageError(f"--slic-distance {args.slic_distance} needs --segmenter opencl "
                         f"(scikit-image's SLIC adds the terms in quadrature only)")


def _segment(image, args):
    """The regions of `warp` and `segments`.  One region is said here, in the
    options' names; the library's own warning (about "the labels") is then
    left out by `_one_region_said`."""
    from .warping import one_region_message, segment

    labels = segment(image, segment_size=args.segment_size, distance=args.slic_distance,
                     backend=args.segmenter, device=args.device)
    rows, cols = labels.shape
    if args.strength > 0 and min(rows, cols) >= 2 and labels.size and labels.max() == 0:
        say(f"pixmig: warning: {one_region_message(rows, cols, '--segment-size')}")
    return labels


def _one_region_said():
    """Leave out the library's one-region warning, which `_segment` gave already."""
    warnings.filterwarnings("ignore", r"the \d+x\d+ image is one region", UserWarning)


def _lattice_options(args) -> dict:
    """The warp's lattice options, checked (before any work: segmenting comes first)."""
    from .warping import WarpParams

    options = dict(segment_size=args.segment_size, strength=args.strength, alpha=args.alpha,
                   iterations=args.iterations, smooth=not args.no_smooth,
                   unbuckle=args.unbuckle)
    WarpParams(**options).check()
    return options


def _add_output_options(parser):
    """How the output file is encoded: every command that writes one takes these."""
    parser.add_argument("--png-compression", type=_compression, metavar="0-9",
                        help="zlib level of PNG outputs (default 3: fast, near level 6's "
                             "size)")
    parser.add_argument("--jpeg-quality", type=_quality, metavar="1-100",
                        help="quality of JPEG and WebP outputs (default 95)")
    parser.add_argument("--webp-lossless", action="store_true",
                        help="write WebP outputs lossless (default: lossy at --jpeg-quality)")


#: Each encoding option, its default, and the output formats it acts on.
_ENCODING_OPTIONS = {"png_compression": (3, ("PNG",)), "jpeg_quality": (95, ("JPEG", "WebP")),
                     "webp_lossless": (False, ("WebP",))}


def _settle_encoding_options(args):
    """Note which encoding options were given (`args.encoding_given`), then fill
    in the defaults of the others."""
    args.encoding_given = []
    for name, (default, _) in _ENCODING_OPTIONS.items():
        if not hasattr(args, name):  # a command that writes no file
            continue
        value = getattr(args, name)
        if value is None:
            setattr(args, name, default)
        elif value is not False:  # 0 is a level given; False, a flag left off
            args.encoding_given.append(name)


def _check_encoding_options(args, outputs, batch: bool = False):
    """Refuse an encoding option, or a --depth, that no output's format uses (it
    would do nothing: the format's own depth would be written, with a warning)."""
    from .imagefile import ImageFileError, formats_storing, image_format

    formats = set()
    for output in outputs:
        try:
            formats.add(image_format(output))
        except ImageFileError:  # an unknown type has its own error
            pass
    if not formats:
        return
    where = "this batch writes none" if batch else f"{outputs[0]} is a {sorted(formats)[0]}"
    depth = getattr(args, "depth", None)
    if depth:
        storing = formats_storing(DEPTHS[depth])
        if not formats & set(storing):
            raise UsageError(f"--depth {depth} applies to {' and '.join(storing)} outputs, "
                             f"and {where}: drop it"
                             + ("" if batch else f" or write {storing[0]}"))
    for name in getattr(args, "encoding_given", ()):
        wanted = _ENCODING_OPTIONS[name][1]
        lossless = name == "jpeg_quality" and args.webp_lossless
        if lossless:
            wanted = ("JPEG",)  # a lossless WebP has no quality
        if not formats & set(wanted):
            option = "--" + name.replace("_", "-")
            if lossless and formats == {"WebP"}:
                raise UsageError("--jpeg-quality does nothing with --webp-lossless (a lossless "
                                 "WebP has no quality): drop one of them")
            raise UsageError(f"{option} applies to {' and '.join(wanted)} outputs, and "
                             f"{where}: drop it")


def _add_device(parser):
    parser.add_argument("--device", help="OpenCL device: its index in `pixmig devices`, "
                        "pyopencl's P:D, gpu, cpu or part of its name; default: "
                        "PIXMIG_DEVICE, PYOPENCL_CTX, else the best GPU, else the CPU")


def _add_migrate_options(parser):
    parser.add_argument("--scale", "-s", type=_integer, required=True,
                        help="integer upsampling factor U (1-32)")
    parser.add_argument("--iterations", type=_integer,
                        help="mass-spring iterations (default 50)")
    parser.add_argument("--preset", choices=["default", "thesis"],
                        help="parameter set (default: default); thesis = thesis §4.2.3's "
                             "parameters and equations, without the additions beyond it")
    parser.add_argument("--noise", metavar="auto|SIGMA",
                        help="the input's noise, so grain is not sharpened into blotches: "
                             "auto (default; 0 under --preset thesis) reads it from the "
                             "picture; or its standard "
                             "deviation in 0-1 units (2 levels of 255 = 0.008); 0 trusts every "
                             "input pixel")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                        help="override one migrate parameter of the preset, repeatable, "
                             "e.g. --param home_pull=0 (names: pixmig_cl.MigrateParams)")
    _add_device(parser)
    parser.add_argument("--quiet", "-q", action="store_true",
                        help="no progress or report (errors, warnings and a batch's "
                             "summary stay)")


def _add_enrich_options(parser, flag, help_text):
    group = parser.add_argument_group("texture enrichment (thesis 3.2.3)")
    group.add_argument(flag, dest="textures", metavar="TEXTURES", help=help_text)
    # Defaults None, to tell "not given" (refused without --enrich) from 0.5 and 0.
    group.add_argument("--strength", dest="enrich_strength", type=float,
                       help="enrichment strength (default 0.5; 0 = off)")
    group.add_argument("--enrich-seed", dest="enrich_seed", type=int,
                       help="seed of the texture order and the generated textures (default 0)")


def _texture_list(spec: str) -> list[str]:
    """Comma-separated names or paths; `enrich` checks them (at least two)."""
    return [name.strip() for name in spec.split(",") if name.strip()]


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    from .upsample import METHODS

    parser = _Parser(
        prog="pixmig", description="Edge-preserving upsampling by pixel migration, on OpenCL.")
    parser.add_argument("--version", action="version", version=f"pixmig-cl {__version__}")
    commands = parser.commands = parser.add_subparsers(dest="command", metavar="COMMAND",
                                                       required=True)

    up = commands.add_parser(
        "upsample", help="upsample an image, or a batch with -o DIR",
        description="Upsample IN by --scale and write OUT; or, with -o DIR, every file "
                    "and every image in every folder given, into DIR.")
    up.intermixed = True
    up.add_argument("paths", metavar="PATH", nargs="+", help="IN OUT, or inputs with -o")
    up.add_argument("--output-dir", "-o", metavar="DIR",
                    help="batch mode: write each result to DIR/<input name>")
    up.add_argument("--overwrite", action="store_true",
                    help="batch mode: redo outputs that already exist (default: skip them)")
    up.add_argument("--recursive", "-r", action="store_true",
                    help="batch mode: take the images in subfolders too, and mirror the "
                         "folders in DIR")
    up.add_argument("--depth", choices=sorted(DEPTHS),
                    help="sample type of the output (default: the input's)")
    up.add_argument("--method", "-m", choices=METHODS, default="migrate",
                    help="migrate = pixel migration (default); roundup and geodesic = "
                         "stylized filtering; bicubic, bilinear, nearest = classic")
    up.add_argument("--tile", type=_integer, metavar="N",
                    help="tile side in input pixels (default: from the device's memory)")
    up.add_argument("--jobs", "-j", type=_integer, default=1, metavar="N",
                    help="batch mode: files processed in parallel, each in its own process "
                         "(default 1)")
    _add_output_options(up)
    _add_migrate_options(up)
    roundup = up.add_argument_group(
        "roundup and geodesic (thesis ch. 3; defaults: cross-filtered, roundup 2 passes)")
    roundup.add_argument("--mask", type=_integer, help="both: samples averaged per pixel (25)")
    roundup.add_argument("--gamma", type=float, help="geodesic: weight of the step term (1)")
    roundup.add_argument("--region", type=_integer,
                         help="roundup: side of the square sampling region (odd, at most 31; "
                              "default ~sqrt(9 mask))")
    roundup.add_argument("--alpha", type=float, help="roundup: weight of colour distance (0.15)")
    roundup.add_argument("--passes", type=_integer, help="roundup: passes in all (2)")
    roundup.add_argument("--cross", action=argparse.BooleanOptionalAction, default=None,
                         help="both: sample the original image in pass 1 (default: on)")
    roundup.add_argument("--prefilter", action="store_true",
                         help="roundup: filter the original (n = 6) before upsampling")
    roundup.add_argument("--edge-penalty", type=float, help="roundup: gamma of Eq. 3.6, the edge penalty (0)")
    _add_enrich_options(up, "--enrich", "add fine texture after upsampling: two or more "
                        "comma-separated names (noise, canvas, paper, brick, grass, gravel) "
                        "or image paths")

    lattice = commands.add_parser(
        "lattice", help="draw the migrated lattice nodes over the result",
        description="Upsample IN with migrate and mark where every input pixel went.")
    lattice.add_argument("input", metavar="IN")
    lattice.add_argument("output", metavar="OUT")
    _add_migrate_options(lattice)
    _add_output_options(lattice)

    warp = commands.add_parser(
        "warp", help="painterly warp: SLIC regions, random springs, watercolor",
        description="Warp IN with random per-region springs (thesis ch. 5), then apply "
                    "a painterly filter, and write OUT.")
    warp.add_argument("input", metavar="IN")
    warp.add_argument("output", metavar="OUT")
    warp.add_argument("--seed", type=int, help="random seed (default: a fresh one, printed)")
    _add_lattice_options(warp)
    warp.add_argument("--style", choices=("none", "watercolor", "watercolor-full"),
                      default="watercolor",
                      help="painterly filter after the warp (default watercolor; "
                           "watercolor-full adds paper, pigment and edge darkening)")
    warp.add_argument("--watercolor-size", type=_integer, default=None,
                      help="diameter in px of the watercolor filter's disc (default 5; "
                           "features narrower than the disc merge away, which is the size "
                           "wide, or 1 px less for an even size; 1 keeps them)")
    warp.add_argument("--variations", type=_integer, default=1,
                      help="write a contact sheet of this many seeds instead of one picture")
    warp.add_argument("--scale", "-s", type=_integer, default=1,
                      help="upsample with migrate by this factor first (default 1); the "
                           "segment and watercolor sizes are then in upsampled pixels")
    _add_device(warp)
    _add_output_options(warp)
    warp.add_argument("--quiet", "-q", action="store_true",
                      help="no progress or report; a fresh seed is still printed")

    water = commands.add_parser("watercolor", help="the watercolor filter on its own",
                                description="Apply the morphological watercolor filter.")
    water.add_argument("input", metavar="IN")
    water.add_argument("output", metavar="OUT")
    water.add_argument("--size", type=_integer, default=5,
                       help="diameter of the disc structuring element in px (default 5)")
    water.add_argument("--full", action="store_true",
                       help="add paper texture, pigment turbulence and edge darkening")
    water.add_argument("--seed", type=int, default=None,
                       help="with --full: seed of the paper and pigment noise (default 0)")
    _add_device(water)
    _add_output_options(water)
    water.add_argument("--quiet", "-q", action="store_true",
                       help="no progress or report (errors and warnings stay)")

    enrich = commands.add_parser("enrich", help="add fine texture to an image",
                                 description="Texture enrichment on its own (thesis 3.2.3).")
    enrich.add_argument("input", metavar="IN")
    enrich.add_argument("output", metavar="OUT")
    enrich.add_argument("--textures", default="noise,canvas,paper",
                        help="two or more comma-separated names (noise, canvas, paper, brick, "
                             "grass, gravel) or image paths (default noise,canvas,paper)")
    enrich.add_argument("--strength", type=float, default=0.5,
                        help="enrichment strength (default 0.5; 0 = off)")
    enrich.add_argument("--seed", type=int, default=0,
                        help="seed of the texture order and the generated textures (default 0)")
    _add_device(enrich)
    _add_output_options(enrich)
    enrich.add_argument("--quiet", "-q", action="store_true",
                        help="no progress or report (errors and warnings stay)")

    segments = commands.add_parser(
        "segments", help="draw the SLIC regions before and after the warp",
        description="Write a sheet: the regions on the input, and the same picture warped.")
    segments.add_argument("input", metavar="IN")
    segments.add_argument("output", metavar="OUT")
    segments.add_argument("--seed", type=int, default=1, help="warp seed (default 1)")
    _add_lattice_options(segments)
    _add_device(segments)
    _add_output_options(segments)
    segments.add_argument("--quiet", "-q", action="store_true",
                          help="no progress or report (errors and warnings stay)")

    devices = commands.add_parser(
        "devices", help="list OpenCL devices",
        description="List the OpenCL devices and mark with * the one the other commands "
                    "would use (with --device, the one it names).")
    _add_device(devices)

    compare = commands.add_parser(
        "compare", help="a labelled sheet of one crop upsampled by every method",
        description="Upsample one crop of IN by --scale with each method (default: "
                    "nearest, bilinear, bicubic, migrate, roundup, geodesic) and write "
                    "the panels side by side, labelled, to OUT.")
    compare.intermixed = True
    compare.add_argument("input", metavar="IN")
    compare.add_argument("sheet", metavar="OUT", nargs="?",
                         help="the sheet (PNG, JPEG, ...), right after IN or as -o OUT")
    compare.add_argument("--output", "-o", metavar="OUT", help="the sheet, as OUT")
    compare.add_argument("--scale", "-s", type=_integer, required=True,
                         help="integer upsampling factor U (1-32)")
    compare.add_argument("--crop", metavar="ROW,COL,HEIGHT,WIDTH",
                         help="the crop in input pixels (default: about 320/U pixels a "
                              "side at the strongest edges)")
    compare.add_argument("--methods", metavar="LIST",
                         help=f"comma-separated subset of {','.join(METHODS)}, or "
                              f"thesis (migrate with --preset thesis) or exact (migrate "
                              f"with --noise 0)")
    compare.add_argument("--columns", type=_integer,
                         help="panels per row (default: one row up to 4, else two rows)")
    _add_device(compare)
    _add_output_options(compare)
    compare.add_argument("--quiet", "-q", action="store_true",
                         help="no progress or report (errors and warnings stay)")

    demo = commands.add_parser(
        "demo", help="upsample a bundled photo 8x and write a side-by-side sheet",
        description="Shrink a crop of scikit-image's astronaut photo 4x, upsample it "
                    "back 8x with migrate and bicubic, paint its cat photo with the "
                    "warp, and write the results.")
    demo.add_argument("output_dir", metavar="DIR", nargs="?", default="pixmig-demo",
                      help="folder for the pictures (default pixmig-demo)")
    demo.add_argument("--scale", "-s", type=_integer, default=8,
                      help="upsampling factor (default 8)")
    _add_device(demo)
    demo.add_argument("--quiet", "-q", action="store_true",
                      help="no progress or report (errors and warnings stay)")
    for name, command in commands.choices.items():
        if name not in ("devices", "demo"):  # every command that reads images
            _add_limits(command, name)
        # main() names a bad value by its option rather than the Python keyword.
        command.set_defaults(option_names=frozenset(command._option_string_actions))
    return parser


def _Progress(label: str, quiet: bool, unit: str = "iterations", per: int = 1):
    """Progress on stderr (`pixmig_cl.progress.Progress`) for work over a second."""
    from .progress import Progress

    return Progress(label, unit, quiet=quiet, per=per)


def _while_showing_time(label: str, quiet: bool, work):
    """`work()`, with a bar of its elapsed time on a terminal once it passes a second.

    For steps that report no progress of their own (scikit-image's SLIC takes
    20 s on 16 MP): the work runs in a thread while this one ticks the bar.
    """
    from .progress import Progress

    progress = Progress(label, "step", quiet=quiet)
    if quiet or not progress.interactive:
        return work()
    outcome = {}

    def run():
        try:
            outcome["value"] = work()
        except BaseException as error:  # noqa: BLE001 - raised again in the caller's thread
            outcome["error"] = error

    thread = threading.Thread(target=run, daemon=True)  # Ctrl-C still ends the process
    thread.start()
    progress(0, 1)  # the bar keeps its own clock running (`Progress`)
    while thread.is_alive():
        thread.join(0.25)  # in short waits: Ctrl-C is taken between them
    progress(1, 1)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def _write_output(args, image, sheet: bool = False):
    """`args.output` written atomically, with the ICC colour profile of `args.input`, and
    its EXIF (camera, date...) and print resolution unless the output is a
    `sheet` of several pictures."""
    from .imagefile import read_exif, read_icc_profile, read_resolution, write_image

    if not sheet:
        _note_metadata_left_out(args.input)
    write_image(args.output, image, icc_profile=read_icc_profile(args.input),
                exif=None if sheet else read_exif(args.input), quality=args.jpeg_quality,
                compression=args.png_compression, lossless=args.webp_lossless,
                dpi=None if sheet else read_resolution(args.input))


def _note_metadata_left_out(input_path):
    """A note where the input holds metadata that the result does not carry."""
    from .imagefile import metadata_left_out

    kinds = metadata_left_out(input_path)
    if kinds:
        say(f"pixmig: note: {input_path}: its {' and '.join(kinds)} metadata (ratings, "
            f"keywords, captions, credit) is not carried to the result (the colour profile, "
            f"EXIF and print resolution are, where its format holds them)")


def _read_input(input_path, output_path, depth=None):
    """`read_image(input_path)` for a result written to `output_path`, before any work.

    An alpha channel the output format cannot store is refused, unless it is
    fully opaque: then it is dropped, with a note, since nothing is lost.  Float
    samples beyond 0-1 (an HDR picture's highlights) that the output's integer
    format, or `depth`, clips get a warning.
    """
    from .imagefile import check_format_holds, read_image, stores_floats

    image = read_image(input_path)
    channels = 1 if image.ndim == 2 else image.shape[2]
    if channels in (2, 4):
        try:
            check_format_holds(output_path, channels)
        except ValueError:
            alpha = image[..., -1]
            opaque = 1.0 if alpha.dtype.kind == "f" else np.iinfo(alpha.dtype).max
            if not np.all(alpha == opaque):
                raise
            image = image[..., 0] if channels == 2 else image[..., :3]
            say(f"pixmig: note: {input_path}: its alpha is fully opaque, so it is dropped for "
                f"{output_path}, whose format cannot store alpha")
    integer = depth in ("8", "16") or (depth is None and not stores_floats(output_path))
    if integer and image.dtype.kind == "f" and np.any((image < 0) | (image > 1)):
        say(f"pixmig: warning: {input_path}: float samples beyond 0-1 will be clipped to 0-1 "
            f"in {output_path}; write a float TIFF to keep them")
    return image


def _check_paths(input_path, output_path, textures=None, args=None):
    """Refuse, before any work, an output that would replace the input, or one of
    the texture files (`textures`, a --textures/--enrich list) the command reads;
    with the command's `args`, an encoding option the output's format ignores."""
    from .imagefile import check_output_path, image_format, same_file

    if not Path(input_path).exists() and not Path(input_path).is_symlink():  # before the output
        raise UsageError(f"{input_path}: no such file or folder")
    if Path(input_path).is_file():
        image_format(input_path)  # a batch's x.gif -> DIR/x.gif: the input is what to blame
    if str(output_path).endswith(("/", os.sep)) and not Path(output_path).is_dir():
        raise UsageError(f"{output_path}: names a folder that does not exist; give the output "
                         f"a file name, such as {Path(output_path) / 'result.png'}")
    try:
        overwrites = same_file(input_path, output_path)
    except OSError:  # a name too long to look up: check_output_path says so
        overwrites = False
    if overwrites:
        raise UsageError(f"{output_path}: output would overwrite the input; choose another name")
    from .enrichment import KNOWN

    for texture in _texture_list(textures) if textures else ():
        if texture not in KNOWN and Path(texture).exists() and same_file(texture, output_path):
            raise UsageError(f"{output_path}: output would overwrite the texture {texture}; "
                             f"choose another name")
    check_output_path(output_path)  # a name that fits, a known type, not a folder, writable
    if args is not None:
        _check_encoding_options(args, [output_path])


def _check_output_size(input_path, output_path, scale: int, labels=None, columns=None,
                       sheet: str = "fewer --variations make it smaller", limit=None):
    """Refuse, from the input's header and before any work, an output over the limit.

    With `labels`, the output is the `contact_sheet` of one picture per label
    (the input's size times `scale`) in `columns`; `sheet` ends the message
    then.  `limit` is `check_output_size`'s (0: the format's largest sides only)."""
    from .imagefile import check_output_size, image_size

    rows, cols = image_size(input_path)
    if labels is not None:  # a contact sheet: its own size, label strips and gaps included
        from .compare import sheet_shape

        rows, cols = sheet_shape((rows * scale, cols * scale), labels, columns)
        scale = 1
    try:
        check_output_size(rows, cols, scale, limit, path=output_path)
    except ValueError as error:
        if labels is not None:  # fewer pictures is the likelier fix than a smaller scale
            raise UsageError(f"{error} (a sheet of {len(labels)} pictures: {sheet})") from None
        raise


def _migrate_params(args) -> dict:
    from .upsample import PRESETS, check_migrate_field, parse_migrate_param

    base = PRESETS[args.preset or "default"]
    params, given = {}, {}
    for text in args.param:
        try:
            key, value = parse_migrate_param(text, base)
        except ValueError as error:
            raise UsageError(f"--param: {error}") from None
        if key in given and given[key] != text:
            raise UsageError(f"--param {given[key]} and --param {text} set {key} twice; "
                             f"give it once")
        given[key] = text
        try:  # the value's own range, named as the user typed it
            params[key] = check_migrate_field(key, value)  # "Auto" as "auto"
        except ValueError as error:
            raise UsageError(f"--param {text}: {error}") from None
    for name in ("iterations", "noise"):
        value = getattr(args, name, None)
        if value is None:
            continue
        if name in params:
            raise UsageError(f"--{name} {value} and --param {given[name]} set {name} twice; "
                             f"give it once")
        try:
            params[name] = check_migrate_field(name, value)
        except ValueError as error:
            raise UsageError(f"--{name}: {error}") from None
    return params




def _upsample_params(args) -> dict:
    filter_options = {"mask": args.mask, "region": args.region, "alpha": args.alpha,
                      "passes": args.passes, "cross": args.cross, "gamma": args.gamma,
                      "edge_penalty": args.edge_penalty, "prefilter": args.prefilter or None}
    filter_options = {k: v for k, v in filter_options.items() if v is not None}
    accepted = FILTER_OPTIONS.get(args.method, set())
    for name in filter_options:
        if name not in accepted:
            owners = " or ".join(m for m, names in FILTER_OPTIONS.items() if name in names)
            raise UsageError(f"--{name.replace('_', '-')} applies to --method {owners} only")
    if args.method != "migrate" and (args.iterations is not None or args.preset or args.param
                                     or args.noise is not None):
        raise UsageError("--iterations, --noise, --preset and --param apply to --method "
                         "migrate only")
    if not args.textures and (args.enrich_strength is not None or args.enrich_seed is not None):
        raise UsageError("--strength and --enrich-seed apply to --enrich only")
    if (args.method == "roundup" and (args.edge_penalty or 0) > 0 and args.passes == 1
            and args.cross is not False):  # filtering.check_settings, in the options' names
        raise UsageError("--edge-penalty acts on the passes over the upsampled image, and "
                         "--passes 1 cross-filtered samples only the original: use --passes 2 "
                         "or more, or --no-cross")
    if args.method == "geodesic" and args.gamma is not None and args.mask == 1:
        raise UsageError("--gamma weighs the steps of a growing mask, and --mask 1 is the seed "
                         "pixel alone: leave --gamma out, or use --mask 2 or more")
    params = _migrate_params(args) if args.method == "migrate" else filter_options
    # Checked once here: in a batch, a bad value is one error, not one per file.
    if args.textures:
        from .checks import check_float, check_seed
        from .enrichment import _check_names

        _check_names(_texture_list(args.textures))
        if args.enrich_strength is not None:
            check_float("strength", args.enrich_strength, low=0)
        if args.enrich_seed is not None:
            check_seed(args.enrich_seed, "enrich_seed")
    if args.method == "migrate":
        from .upsample import _params

        _params(args.preset, params)
    elif args.method in FILTER_OPTIONS:
        from .tiling import TiledUpsample

        TiledUpsample._check_filter(args.method, params)
    return params


def _upsample_file(args, params, input_path, output_path, bars: bool = True) -> str:
    """Upsample one file, streamed band by band to `output_path`; returns the report line.

    On a GPU that fails to build or allocate, the file is redone on the CPU
    (`runtime.with_cpu_fallback`).  `bars` False keeps the progress quiet
    (parallel jobs).
    """
    from .imagefile import (check_format_holds, convert_depth, read_exif, read_icc_profile,
                            read_resolution, write_image_bands)
    from .runtime import with_cpu_fallback
    from .tiling import TiledUpsample

    # A batch checks its encoding options once, against all its outputs.
    _check_paths(input_path, output_path, args.textures,
                 args=args if args.output_dir is None else None)
    _check_output_size(input_path, output_path, args.scale)
    start = time.perf_counter()  # the report's time includes reading (a slow decode shows)
    image = _read_input(input_path, output_path, args.depth)
    check_format_holds(output_path, 1 if image.ndim == 2 else image.shape[2])
    profile, exif = read_icc_profile(input_path), read_exif(input_path)
    _note_metadata_left_out(input_path)
    dpi = read_resolution(input_path)  # kept: the result prints U times larger
    quiet = args.quiet or not bars

    def run(device):
        job = TiledUpsample(image, args.scale, method=args.method, preset=args.preset,
                            device=device, tile=args.tile, **params)
        # migrate reports its relaxation; roundup and geodesic their kernels in
        # sixteenths of a pass (stages.PROGRESS_BANDS), where the job is one run.
        # With more filter tiles the tiles' bar says enough; with more lattice
        # strips each strip's relaxation (in thousandths) is a long wait that the
        # tiles' bar would sit through unmoved, so a bar of strips shows it.
        progress = None
        if job.progress_parts == 1:
            progress = _Progress(str(input_path), quiet,
                                 "iterations" if args.method == "migrate" else "steps")
        elif args.method == "migrate":
            from .tiling import PROGRESS_UNITS

            progress = _Progress(f"{input_path} lattice", quiet, "strips", PROGRESS_UNITS)
        bands = job.bands(progress=progress,
                          tile_progress=_Progress(str(input_path), quiet, "tiles"))
        if args.textures:
            from .enrichment import colour_range, enrich

            names = _texture_list(args.textures)
            strength = 0.5 if args.enrich_strength is None else args.enrich_strength
            seed = 0 if args.enrich_seed is None else args.enrich_seed
            # One clamp range for every band (the input's, widened to 0-1): no seams.
            value_range = (colour_range(np.asarray(image, np.float32)) if image.dtype.kind == "f"
                           else (0.0, 1.0))
            def enriched(band, row):
                from .upsample import ScaledFloatWarning

                with warnings.catch_warnings():  # said of the whole input, not per band
                    warnings.filterwarnings("ignore", category=ScaledFloatWarning)
                    return enrich(band, textures=names, strength=strength, seed=seed,
                                  device=device, row_offset=row, value_range=value_range)

            bands = ((row, enriched(band, row)) for row, band in bands)
        dtype = job.dtype
        if args.depth:
            dtype = np.dtype(DEPTHS[args.depth])
            bands = ((row, convert_depth(band, dtype)) for row, band in bands)
        write_image_bands(output_path, job.out_shape, dtype, (band for _, band in bands),
                          quality=args.jpeg_quality, compression=args.png_compression,
                          icc_profile=profile, lossless=args.webp_lossless, exif=exif,
                          dpi=dpi)
        return job

    job = with_cpu_fallback(run, args.device)
    elapsed = time.perf_counter() - start
    tiles = f", {job.tiles} tiles" if job.tiles > 1 else ""
    # The noise level migrate worked to: read ("auto") or given.
    noise = ""
    if job.settings is not None and job.settings.noise > 0:
        levels = job.settings.noise * 255
        noise = f", noise {levels:.1f}/255" if levels >= 0.1 else f", noise {levels:.2g}/255"
        if params.get("noise", "auto") == "auto":  # read: the option that gives it again
            noise += f" = --noise {job.settings.noise!r}"
    line = (f"wrote {output_path} ({job.out_shape[1]}x{job.out_shape[0]}, {args.method}, "
            f"{args.scale}x{tiles}{noise}, {elapsed:.2f} s)")
    if not args.quiet and bars:
        say(line)
    return line


def _upsample_job(args, params, input_path, output_path, bars=False):
    """One file of a batch, here or in a worker process: (report line, error or None).

    Internal errors are reported like bad input, so that the batch goes on.
    """
    from .imagefile import ImageFileError, limits

    in_worker = _batch_stopped is not None  # set by `_worker_setup` only
    if in_worker and _batch_stopped.is_set():
        return None, NOT_STARTED
    if in_worker:
        _on_stop_signals()  # stoppable while it works: its temporary file is removed
        warnings.showwarning = _show_warning
    global _warning_prefix
    _warning_prefix = f"{input_path}: "  # which file of the batch a warning is about
    try:
        with limits(max_pixels=args.max_pixels, max_output_pixels=args.max_output_pixels):
            return _upsample_file(args, params, input_path, output_path, bars=bars), None
    except (Terminated, KeyboardInterrupt) as stopped:
        if not in_worker:
            raise  # the whole command was stopped
        # A worker is only signalled when everything stops (Ctrl-C, `timeout`, or its
        # parent's death): its temporary file is gone, and so is it.  Returning to
        # the executor's queue could wait forever on a parent that no longer exists.
        os._exit(_stop_code(stopped))
    except (UsageError, ImageFileError, ValueError, OSError) as error:
        return None, _one_line(error)
    except Exception as error:  # noqa: BLE001 - reported per file, the batch goes on
        return None, f"internal error: {type(error).__name__}: {_one_line(error)}"
    finally:
        _warning_prefix = ""
        if in_worker:  # idle, a signal just ends the worker (the parent sees to the rest)
            _signals_end_the_process()


#: In a --jobs worker, the parent's "stop" event: files queued to the worker
#: before the batch was stopped are then skipped (the executor cannot cancel them).
_batch_stopped = None

#: `_upsample_job`'s error for such a file: the batch's stop line names it.
NOT_STARTED = "not started: the batch was stopped"

#: While a batch runs: a callable giving its "stopped: ... not done: ..." line,
#: which `_stop` prints before it ends the process.
_batch_stop_line = None


def _stopped_batch_line(written: int, not_done: list, overwrite: bool) -> str:
    """'pixmig: stopped: 2 written, 6 not done: a.png, ...' and how to finish them."""
    shown = ", ".join(map(str, not_done[:20]))
    if len(not_done) > 20:
        shown += f" and {len(not_done) - 20} more"
    again = "" if overwrite or not not_done else (
        "; the same command again does them (it skips the outputs already there)")
    return (f"pixmig: stopped: {written} written, {len(not_done)} not done"
            + (f": {shown}" if not_done else "") + again)

#: Ctrl-C, SIGTERM, and SIGHUP (the terminal closed, ssh lost): each removes the
#: temporary file being written and ends with 128 + its number.
_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM} | (
    {signal.SIGHUP} if hasattr(signal, "SIGHUP") else set())


def _worker_setup(stopped):
    """A --jobs worker's start: it dies with its parent, then takes signals again
    (the parent blocked them while it started the workers)."""
    global _batch_stopped
    _batch_stopped = stopped
    _die_with_parent()
    _signals_end_the_process()
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)


def _signals_end_the_process():
    for sig in _STOP_SIGNALS:  # quietly: no traceback from an idle worker
        if signal.getsignal(sig) is not signal.SIG_IGN:  # nohup's SIGHUP stays ignored
            signal.signal(sig, signal.SIG_DFL)


def _die_with_parent():
    """Linux: SIGTERM this process when its parent dies, so a killed `pixmig` leaves
    no worker behind (one in the middle of a file removes its temporary file
    first).  Elsewhere nothing: the executor's pipes end the workers."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class _StopRequest:
    """A signal handler for a --jobs batch: notes the signal and sets `event` for the
    workers, once.  `timeout` sends SIGTERM to the process and then to its group:
    the second may land while the first handler holds the event's lock, which a
    second set() would wait for forever."""

    def __init__(self, event):
        self.event, self.signals = event, []

    def __call__(self, signum, frame):
        first = not self.signals  # decided before the append a nested handler would see
        self.signals.append(signum)
        if first:
            self.event.set()


def _run_in_workers(args, params, todo, report):
    """Upsample `todo`'s (input, output) pairs in `args.jobs` spawned processes.

    ``report(input, line, error)`` is called as each file ends.  Ctrl-C or
    SIGTERM only set a flag here: raised inside the executor's bookkeeping,
    they could leave it waiting forever.  Then the files not started are
    dropped, the running ones end (whole, unless the signal reached the
    workers too, which then stop and remove their temporary files), and the
    signal is raised again once the pool is shut down, unless every file was
    already done.  A worker that dies
    (killed, out of memory) fails the files not done, whose temporary files
    are removed.
    """
    import concurrent.futures
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    _start_resource_tracker()
    stopped = context.Event()
    request_stop = _StopRequest(stopped)
    stop = request_stop.signals

    main_thread = threading.current_thread() is threading.main_thread()
    previous = {}
    if main_thread:
        for sig in _STOP_SIGNALS:
            if signal.getsignal(sig) is not signal.SIG_IGN:  # nohup, `cmd &` in a script
                previous[sig] = signal.signal(sig, request_stop)
    outputs = dict(todo)
    started = time.time()
    lost = []  # (input, exception name) of files whose worker died
    unstarted = []  # files a worker had queued when the stop came: not done either
    try:
        # Spawned workers: each gets a fresh OpenCL runtime of its own.  They start
        # with the stop signals blocked, so a Ctrl-C then does not break their start.
        signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        try:
            pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=min(args.jobs, len(todo)), mp_context=context,
                initializer=_worker_setup, initargs=(stopped,))
            pending = {pool.submit(_upsample_job, args, params, *pair): pair[0]
                       for pair in todo}
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)
        def collect(finished):
            for future in finished:
                input_path = pending.pop(future)
                try:
                    line, error = future.result()
                except Exception as error:  # noqa: BLE001 - a worker that died
                    lost.append((input_path, type(error).__name__))
                    continue
                if error == NOT_STARTED:
                    unstarted.append(input_path)
                report(input_path, line, error)

        with pool:
            while pending and not stop:
                collect(concurrent.futures.wait(
                    pending, timeout=0.2, return_when=concurrent.futures.FIRST_COMPLETED)[0])
            if stop:
                pool.shutdown(wait=True, cancel_futures=True)
                # The files that were running when the signal came (`kill PID`) ended
                # whole: say so, as for any other.
                collect([f for f in pending if f.done() and not f.cancelled()])
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if stop and (pending or lost or unstarted):  # all done (the pool shutting down): nothing
        raise KeyboardInterrupt if stop[0] == signal.SIGINT else Terminated(stop[0])
    # The pool is down and its workers gone: what did the files of a broken pool become?
    # Which of them a dying worker held is not known, so they are told in input order
    # and alike: not done, because the batch stopped.
    order = {pair[0]: index for index, pair in enumerate(todo)}
    for input_path, kind in sorted(lost, key=lambda item: order[item[0]]):
        output = outputs[input_path]
        _remove_temporaries(output)
        if output.exists() and output.stat().st_mtime >= started:
            report(input_path, f"wrote {output}", None)  # renamed into place, whole
        else:
            report(input_path, None, f"{input_path}: not done: a worker process died ({kind}), "
                                     f"which stops a --jobs batch")


def _start_resource_tracker():
    """Start multiprocessing's resource tracker (the pool's semaphores) with SIGHUP
    blocked, as it ignores SIGINT and SIGTERM itself: a closed terminal killed it
    with the batch, and its stand-in printed a traceback for every semaphore."""
    from multiprocessing import resource_tracker

    hangup = getattr(signal, "SIGHUP", None)
    if hangup is None:
        return
    # Blocked, not ignored: the block passes through the tracker's exec (it unblocks
    # only SIGINT and SIGTERM), and a hangup meanwhile reaches this process after it.
    signal.pthread_sigmask(signal.SIG_BLOCK, {hangup})
    try:
        resource_tracker.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {hangup})


def _remove_temporaries(output_path: Path):
    """Remove the temporary files a worker killed while writing `output_path` left."""
    from .imagefile import leftover_temporaries

    for leftover in leftover_temporaries(output_path):
        leftover.unlink(missing_ok=True)


def batch_outputs(inputs, out_dir: Path) -> list[tuple[Path, Path]]:
    """(input, out_dir / its relative name) for every distinct input of `batch_inputs`;
    UsageError if two share an output.

    The same file named twice is done once, under its own name rather than a
    link's (a link sorted first took the name, and DIR/<the file's name> was
    never written).  Two different files with one name (a/x.png and b/x.png)
    are refused before any work: one result would silently replace the other.
    """
    from .imagefile import same_file

    chosen = {}  # resolved file -> (position, path, name): the first, or its first non-link
    for position, (input_path, name) in enumerate(inputs):
        try:
            source = os.path.normcase(str(input_path.resolve()))
        except (RuntimeError, OSError):  # a link that loops: its own job says so
            source = os.path.normcase(str(input_path.absolute()))
        if source not in chosen or (chosen[source][1].is_symlink()
                                    and not input_path.is_symlink()):
            chosen[source] = (position, input_path, name)
    seen = set(chosen)
    pairs, owner = [], {}
    for _, input_path, name in sorted(chosen.values(), key=lambda entry: entry[0]):
        output_path = out_dir / name
        if same_file(input_path, output_path):
            raise UsageError(f"{input_path}: its output {output_path} would be the input "
                             f"itself; choose another -o folder")
        key = _name_key(output_path)
        if key in owner:
            if same_file(owner[key], input_path):
                continue
            raise UsageError(f"{owner[key]} and {input_path} would both be written to "
                             f"{output_path}; rename one, or run them into different folders")
        owner[key] = input_path
        pairs.append((input_path, output_path))
    for input_path, output_path in pairs:  # a link among the outputs must not reach an input
        try:
            target = os.path.normcase(str(output_path.resolve()))
        except (RuntimeError, OSError):  # a loop: reported when it is written
            continue
        if target in seen and not same_file(input_path, output_path):
            raise UsageError(f"{output_path}: is a link to the input {output_path.resolve()}, "
                             f"which writing {input_path} would replace; remove the link or "
                             f"choose another -o folder")
    return pairs


def _name_key(path: Path) -> str:
    """How the file system compares names: macOS and Windows ignore case."""
    name = os.path.normcase(str(path.resolve()))
    return name.lower() if sys.platform == "darwin" else name


def batch_inputs(paths, recursive: bool = False, skip: Path | None = None,
                 other_files: list | None = None):
    """(file, output name) for the files named and the image files in the folders named.

    A folder gives the images directly inside it, named as they are; with
    `recursive`, every image below it, named by its path relative to the
    folder, so the results mirror the tree.  Hidden files and folders are left
    out, and so is `skip` (the output folder) where it lies inside a folder
    named: its results are not inputs.  A folder named that lies inside `skip`
    (``pixmig upsample small -o .``) is read as any other.  The folders' other
    files (not of a format pixmig reads) are added to `other_files`.
    """
    from .imagefile import FORMATS

    skip = skip.resolve() if skip is not None else None

    def wanted(file: Path, top: Path, skipped: Path | None) -> bool:
        hidden = any(part.startswith(".") for part in file.relative_to(top).parts)
        inside_skip = skipped is not None and file.resolve().is_relative_to(skipped)
        if hidden or inside_skip or not file.is_file():
            return False
        if file.suffix.lower() in FORMATS:
            return True
        if other_files is not None:
            other_files.append(file)
        return False

    found = []
    for path in map(Path, paths):
        if path.is_dir():
            top = path.resolve()
            skipped = skip if skip is not None and skip != top and skip.is_relative_to(top) \
                else None
            files = path.rglob("*") if recursive else path.iterdir()
            found += sorted((file, file.relative_to(path)) for file in files
                            if wanted(file, path, skipped))
        else:
            found.append((path, Path(path.name)))
    return found


def _link_refused(output_path: Path, out_dir: Path) -> str:
    return (f"its output {output_path} is a symbolic link (to {os.readlink(output_path)}); "
            f"a batch does not write through links, which may lead out of -o {out_dir}: "
            f"remove the link, or write through it with IN OUT")


def _not_this_result(input_path: Path, output_path: Path, scale: int) -> str | None:
    """Why the existing `output_path` is not an earlier result of `input_path` at
    `scale`, so that a batch must not skip it; None where it may be one.

    Sizes only (headers): cameras reuse IMG_0001 on every card, and a re-run at
    another --scale found every name taken and did nothing, with exit 0."""
    from .imagefile import ImageFileError, image_size

    try:
        rows, cols = image_size(input_path)
    except ImageFileError as error:  # the input's own fault, as without the output
        return _one_line(error)
    try:
        have = image_size(output_path, max_pixels=0)
    except ImageFileError as error:
        return (f"{output_path} is already there but cannot be read ({_one_line(error)}); "
                f"--overwrite replaces it")
    if have == (rows * scale, cols * scale):
        return None
    return (f"{output_path} is already there at {have[1]}x{have[0]}, not {cols * scale}x"
            f"{rows * scale} as this input at {scale}x (another picture or scale): "
            f"--overwrite replaces it, or choose another -o")


def _check_output_folder_inside_inputs(args, out_dir: Path, pairs):
    """With -r, an output folder inside an input folder is not read: say so when it holds
    images, and refuse --overwrite where a result would replace one of them, since they
    may be originals, not earlier results.  `pairs` are the batch's (input, output)."""
    if not args.recursive or not out_dir.is_dir():
        return
    inside = [Path(p) for p in args.paths if Path(p).is_dir()
              and out_dir.resolve() != Path(p).resolve()
              and out_dir.resolve().is_relative_to(Path(p).resolve())]
    held = [file for file, _ in batch_inputs([out_dir], recursive=True)] if inside else []
    if not held:
        return
    outputs = {output.resolve() for _, output in pairs}
    replaced = [file for file in held if file.resolve() in outputs]
    if args.overwrite and replaced:
        raise UsageError(f"-o {out_dir} lies inside {inside[0]}, so -r does not read the "
                         f"images in it, and --overwrite would replace {len(replaced)} of "
                         f"them (such as {replaced[0]}), originals or not; choose an output "
                         f"folder outside {inside[0]}, or remove the old results first")
    verb = "is" if len(held) == 1 else "are"
    say(f"pixmig: note: -o {out_dir} lies inside {inside[0]}: the {_count(len(held), 'image')} "
        f"in it {verb} not read as inputs")


def _cmd_upsample(args) -> int:
    from .runtime import choose_device

    params = _upsample_params(args)
    if args.jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {args.jobs}")
    if args.output_dir is None:
        if len(args.paths) != 2:
            raise UsageError("give IN and OUT, or several inputs with -o DIR")
        if args.recursive or args.jobs > 1 or args.overwrite:
            raise UsageError("-r, --jobs and --overwrite apply to batches (-o DIR); with IN OUT, "
                             "OUT is simply replaced")
        if Path(args.paths[0]).is_dir():
            raise UsageError(f"{args.paths[0]}: is a folder; to upsample the images in it, "
                             f"give the results' folder with -o: pixmig upsample "
                             f"{args.paths[0]} -o DIR")
        _upsample_file(args, params, *args.paths)
        return EXIT_OK
    choose_device(args.device)  # a bad --device is one error, not one per file
    from .upsample import _check_scale

    _check_scale(args.scale)  # and so is a bad --scale
    out_dir = Path(args.output_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"-o {out_dir}: is a file; -o takes the folder the results go to")
    from .imagefile import FORMATS

    if not out_dir.exists() and out_dir.suffix.lower() in FORMATS:
        # "-o big.png" (as compare -o takes a file) would make a folder named big.png.
        import shlex

        single = (f"; for one result give the output as the second path in place of -o, "
                  f"with your other options: pixmig upsample {shlex.quote(args.paths[0])} "
                  f"{shlex.quote(str(out_dir))} ..."
                  if len(args.paths) == 1 and Path(args.paths[0]).is_file() else "")
        raise UsageError(f"-o {out_dir}: -o takes the folder the results go to, and this is "
                         f"an image file's name{single} (or make the folder first)")
    other_files = []
    inputs = batch_inputs(args.paths, recursive=args.recursive, skip=out_dir,
                          other_files=other_files)
    if not inputs:
        raise UsageError(f"no image files in {' '.join(args.paths)}"
                         + ("" if args.recursive else " (-r looks into subfolders)"))
    if other_files:  # a folder of JPEGs and HEICs would lose the HEICs without a word
        shown = ", ".join(str(f) for f in other_files[:5]) + (", ..." if len(other_files) > 5
                                                               else "")
        say(f"pixmig: note: left out {_count(len(other_files), 'file')} of formats pixmig "
            f"does not read ({shown}); it reads {' '.join(sorted(FORMATS))}")
    pairs = batch_outputs(inputs, out_dir)
    _check_encoding_options(args, [output for _, output in pairs], batch=True)
    _check_output_folder_inside_inputs(args, out_dir, pairs)
    if not out_dir.exists():
        try:  # once, before any file: a bad -o is one error, not one per file
            out_dir.mkdir(parents=True)
        except OSError as error:
            raise UsageError(f"-o {out_dir}: cannot create this folder "
                             f"({error.strerror or error})") from None
    written = skipped = 0
    failed = []
    todo = []
    for input_path, output_path in pairs:
        problem = None
        if output_path.is_dir():  # not a result already there
            problem = f"its output {output_path} is a folder; move it"
        elif not output_path.parent.resolve().is_relative_to(out_dir.resolve()):
            problem = (f"its output's folder {output_path.parent} is a symbolic link out of "
                       f"-o {out_dir} (to {output_path.parent.resolve()}); a batch writes "
                       f"only inside -o: remove the link, or choose another -o")
        elif output_path.is_symlink() and (args.overwrite or not output_path.exists()):
            problem = _link_refused(output_path, out_dir)
        elif output_path.exists() and not args.overwrite:
            problem = _not_this_result(input_path, output_path, args.scale)
            if problem is None:
                skipped += 1
                continue
            if output_path.is_symlink():  # --overwrite would not write through it either
                problem = _link_refused(output_path, out_dir)
        if problem is not None:
            say(f"pixmig: error: {input_path}: {problem}")
            failed.append(input_path)
        else:
            try:
                output_path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as error:  # this file's subfolder: the others may go on
                say(f"pixmig: error: {input_path}: cannot create folder "
                    f"{output_path.parent} for its output ({error.strerror or error})")
                failed.append(input_path)
                continue
            todo.append((input_path, output_path))
    from .imagefile import folder_write_problem

    why = folder_write_problem(out_dir) if todo and out_dir.is_dir() else None
    if why:  # one error, not one per file; with nothing to do, the skips are the answer
        raise UsageError(f"-o {out_dir}: cannot write in this folder ({why})")
    files = _Progress("batch", args.quiet or len(todo) < 2, "files")
    done = set()

    def stop_line():
        return _stopped_batch_line(written, [i for i, _ in todo if i not in done],
                                   args.overwrite)

    global _batch_stop_line
    _batch_stop_line = stop_line
    def record(input_path, line, error, echo):
        """One file ended: counted, and a bad one reported (the batch goes on)."""
        nonlocal written
        if error is None:
            written += 1
            if echo:
                say(line)
        else:
            say(f"pixmig: error: {error}")
            failed.append(input_path)
        done.add(input_path)
        files(len(done), len(todo))

    try:
        if args.jobs > 1 and len(todo) > 1:
            def report(input_path, line, error):
                if error != NOT_STARTED:  # those are named by the stop line
                    record(input_path, line, error, echo=not args.quiet)

            _run_in_workers(args, params, todo, report)
            order = [input_path for input_path, _ in pairs]
            failed.sort(key=order.index)
        else:
            for input_path, output_path in todo:  # the file's own bars say its line
                record(input_path, *_upsample_job(args, params, input_path, output_path,
                                                  bars=True), echo=False)
    except (KeyboardInterrupt, Terminated):
        say(stop_line())
        raise
    finally:
        _batch_stop_line = None
    hint = " (already there; --overwrite redoes them)" if skipped else ""
    say(f"{written} written, {skipped} skipped{hint}, "
        f"{len(failed)} failed" + (f": {', '.join(map(str, failed))}" if failed else ""))
    return EXIT_USAGE if failed else EXIT_OK


def draw_nodes(picture: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """RGB uint8 copy of `picture` (`compare.as_rgb8`: alpha over a checkerboard)
    with a red dot at every (row, col) in `positions`."""
    rgb = _as_rgb8(picture)
    rows = np.clip(np.rint(positions[..., 0]).astype(int), 0, rgb.shape[0] - 1).ravel()
    cols = np.clip(np.rint(positions[..., 1]).astype(int), 0, rgb.shape[1] - 1).ravel()
    rgb[rows, cols] = (255, 0, 0)
    return rgb


def _cmd_lattice(args) -> int:
    from .imagefile import read_image
    from .upsample import _upsample

    _check_paths(args.input, args.output, args=args)
    _check_output_size(args.input, args.output, args.scale)
    image = read_image(args.input)
    result, xy = _upsample(image, args.scale, "migrate", args.preset, args.device,
                           _Progress(args.input, args.quiet), _migrate_params(args),
                           with_positions=True)
    positions = xy[..., ::-1]  # (row, col)
    _write_output(args, draw_nodes(result, positions))
    if not args.quiet:
        nodes = _count(positions.shape[0] * positions.shape[1], "node")
        print(f"wrote {args.output}: {nodes} marked red", file=sys.stderr)
    return EXIT_OK


def _cmd_devices(args) -> int:
    from .runtime import choose_device, list_devices, no_device_message

    entries = list_devices()
    if not entries:
        print(f"pixmig: error: {no_device_message()}", file=sys.stderr)
        return EXIT_INTERNAL
    from .runtime import DeviceNotFound

    try:
        chosen, problem = choose_device(args.device), None
    except DeviceNotFound as error:  # the list is what the user needs to fix it: list, then fail
        chosen, problem = None, error
    for entry in entries:
        mark = "*" if entry == chosen else " "
        print(f"{mark} {entry.index}: [{entry.kind}] {entry.label}  "
              f"({entry.compute_units} compute units, {entry.global_mem / 2**30:.1f} GiB, "
              f"largest buffer {entry.max_alloc / 2**20:.0f} MiB)"
              + (f"  unusable: {entry.unusable}" if entry.unusable else ""))
    print("(* = the device used; choose another with --device, PIXMIG_DEVICE or PYOPENCL_CTX)")
    if problem is not None:
        print(f"pixmig: error: {problem}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_OK


#: The file that marks a folder as the demo's own, whose pictures it may replace.
DEMO_MARK = ".pixmig-demo"


def _cmd_demo(args) -> int:
    from skimage import data
    from skimage.transform import downscale_local_mean

    from .checks import check_int
    from .imagefile import write_image
    from .runtime import choose_device
    from .upsample import MAX_SCALE, upsample

    check_int("--scale", args.scale, low=1, high=MAX_SCALE)  # before anything is written
    choose_device(args.device)  # and a bad --device, or no OpenCL at all
    out_dir = Path(args.output_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"{out_dir}: is a file; the demo writes its pictures into a folder")
    names = ["input.png", f"migrate-{args.scale}x.png", f"bicubic-{args.scale}x.png",
             "side-by-side.png", "warp-before-after.png"]
    # Before any work: a folder in a picture's place, or a picture of the user's
    # that the demo would replace (an earlier demo's folder holds DEMO_MARK).
    for name in names:
        if (out_dir / name).is_dir():
            raise UsageError(f"{out_dir / name}: is a folder, where the demo writes a "
                             f"picture; give the demo another folder")
    if not (out_dir / DEMO_MARK).exists():
        taken = [name for name in names if (out_dir / name).exists()]
        if taken:
            raise UsageError(f"{out_dir}: holds {', '.join(taken)}, which the demo would "
                             f"replace; give the demo a new folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / DEMO_MARK).write_text("pictures written by `pixmig demo`; it may replace "
                                     "them\n")
    photo = data.astronaut()[0:400, 100:400]  # the face and the helmet's rim
    small = np.rint(downscale_local_mean(photo, (4, 4, 1))).astype(np.uint8)
    write_image(out_dir / "input.png", small)
    start = time.perf_counter()
    migrated = upsample(small, args.scale, device=args.device,
                        progress=_Progress("demo", args.quiet))
    elapsed = time.perf_counter() - start
    bicubic = upsample(small, args.scale, method="bicubic", device=args.device)
    write_image(out_dir / f"migrate-{args.scale}x.png", migrated)
    write_image(out_dir / f"bicubic-{args.scale}x.png", bicubic)
    gap = np.full((migrated.shape[0], 8, 3), 255, np.uint8)
    write_image(out_dir / "side-by-side.png", np.hstack([bicubic, gap, migrated]))
    from .warping import warp

    cat = data.chelsea()
    start = time.perf_counter()
    painting = warp(cat, seed=7, device=args.device)
    warp_seconds = time.perf_counter() - start
    write_image(out_dir / "warp-before-after.png",
                contact_sheet([cat, painting], ["photograph", "warp + watercolor, seed 7"], 2))
    if not args.quiet:  # a report, like every command's: on stderr
        print(f"upsampled a {small.shape[1]}x{small.shape[0]} photo {args.scale}x with pixel "
              f"migration in {elapsed:.2f} s and painted a {cat.shape[1]}x{cat.shape[0]} "
              f"photo in {warp_seconds:.2f} s; results in {out_dir.resolve()}/ "
              f"(side-by-side.png: bicubic left, migrate right; warp-before-after.png)",
              file=sys.stderr)
    return EXIT_OK


def _cmd_compare(args) -> int:
    from .compare import compare_sheet, parse_crop, parse_methods, sheet_layout
    from .imagefile import check_output_size, read_image

    if (args.sheet is None) == (args.output is None):
        raise UsageError("give the sheet's file once: compare IN OUT, or compare IN -o OUT")
    if args.columns is not None and args.columns < 1:
        raise UsageError(f"--columns must be at least 1, got {args.columns}")
    args.output = args.output or args.sheet
    _check_paths(args.input, args.output, args=args)
    methods = parse_methods(args.methods) if args.methods is not None else None
    crop = parse_crop(args.crop) if args.crop else None
    image = read_image(args.input)
    layout = sheet_layout(image, args.scale, methods=methods, crop=crop, columns=args.columns)
    try:   # before any upsampling: the sheet's own size, labels and gaps included
        check_output_size(*layout.shape, 1, 0, path=args.output)
    except ValueError as error:
        raise UsageError(f"{error} (a sheet of {len(layout.methods)} panels: fewer "
                         f"--methods, a smaller --crop or --scale, or other --columns)") \
            from None
    start = time.perf_counter()
    sheet, used = compare_sheet(image, layout.scale, methods=layout.methods, crop=layout.crop,
                                columns=layout.columns, device=args.device, return_crop=True)
    _write_output(args, sheet, sheet=True)
    if not args.quiet:
        print(f"wrote {args.output} ({sheet.shape[1]}x{sheet.shape[0]}; crop "
              f"{','.join(map(str, used))} of the {image.shape[1]}x{image.shape[0]} input; "
              f"{time.perf_counter() - start:.2f} s)", file=sys.stderr)
    return EXIT_OK


#: Pictures on one `warp --variations` sheet.
MAX_VARIATIONS = 64


def _cmd_warp(args) -> int:
    from .checks import check_seed
    from .imagefile import read_image
    from .upsample import upsample
    from .warping import new_seed, warp

    _check_segmenter(args)
    lattice = _lattice_options(args)
    if args.watercolor_size is not None and args.style == "none":
        raise UsageError("--watercolor-size applies to --style watercolor and watercolor-full "
                         "only; leave it out with --style none")
    if args.watercolor_size is not None:
        from .painterly import check_size

        check_size(args.watercolor_size, "--watercolor-size")  # before segmenting
    args.watercolor_size = 5 if args.watercolor_size is None else args.watercolor_size
    if not 1 <= args.variations <= MAX_VARIATIONS:
        raise UsageError(f"--variations must be from 1 to {MAX_VARIATIONS}, got {args.variations}")
    if args.seed is not None:
        check_seed(args.seed, "--seed")
        check_seed(args.seed + args.variations - 1, "--seed plus --variations - 1")
    _check_paths(args.input, args.output, args=args)
    seed = new_seed() if args.seed is None else args.seed
    seeds = [seed + k for k in range(args.variations)]
    sheet_labels = [f"seed {s}" for s in seeds]
    _check_output_size(args.input, args.output, args.scale,
                       labels=sheet_labels if args.variations > 1 else None)
    _check_warp_fits(args, args.scale)
    image = _read_input(args.input, args.output) if args.variations == 1 \
        else read_image(args.input)  # a sheet is 8-bit RGB anyway
    if args.scale > 1:
        image = upsample(image, args.scale, device=args.device,
                         progress=_Progress(args.input, args.quiet))
    labels = _while_showing_time(f"{args.input}: segments", args.quiet,
                                 lambda: _segment(image, args))
    options = dict(lattice, style=args.style,
                   watercolor_size=args.watercolor_size, labels=labels, device=args.device)
    variations = _Progress("variations", args.quiet or len(seeds) < 2, "pictures")
    variations(0, len(seeds))  # the clock starts now
    pictures = []
    with warnings.catch_warnings():
        # Every seed warns alike: each warning once, whatever its figures.
        warnings.simplefilter("always")
        _one_region_said()
        warnings.showwarning = _once_per_text(warnings.showwarning)
        for s in seeds:  # each warp may be too short for its own bar; the sheet is not
            pictures.append(warp(image, seed=s, progress=_Progress(f"seed {s}", args.quiet),
                                 **options))
            variations(len(pictures), len(seeds))
    if args.variations > 1:
        _write_output(args, contact_sheet(pictures, sheet_labels), sheet=True)
    else:
        _write_output(args, pictures[0])
    which = f"seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"seed {seed}"
    if not args.quiet:
        print(f"wrote {args.output} ({which}; --seed {seed} reproduces it)", file=sys.stderr)
    elif args.seed is None:  # even quiet: a fresh seed is the only way to make it again
        print(f"{args.output}: --seed {seed}", file=sys.stderr)
    return EXIT_OK


def _once_per_text(show):
    """`show` (a warnings.showwarning) for the first warning of each text, numbers aside."""
    shown = set()

    def once(message, category, filename, lineno, file=None, line=None):
        key = (category, re.sub(r"\d+(?:\.\d+)?", "#", str(message)))
        if key not in shown:
            shown.add(key)
            show(message, category, filename, lineno, file, line)
    return once


def _cmd_watercolor(args) -> int:
    from .painterly import watercolor

    if args.seed is not None and not args.full:
        raise UsageError("--seed applies to --full only: the plain filter has no noise")
    _check_paths(args.input, args.output, args=args)
    _check_output_size(args.input, args.output, 1, limit=0)  # the format's sides only
    result = watercolor(_read_input(args.input, args.output), size=args.size, full=args.full,
                        seed=args.seed or 0, device=args.device)
    _write_output(args, result)
    if not args.quiet:
        print(f"wrote {args.output}", file=sys.stderr)
    return EXIT_OK


def _cmd_enrich(args) -> int:
    from .enrichment import enrich

    _check_paths(args.input, args.output, args.textures, args=args)
    _check_output_size(args.input, args.output, 1, limit=0)  # the format's sides only
    result = enrich(_read_input(args.input, args.output), textures=_texture_list(args.textures),
                    strength=args.strength, seed=args.seed, device=args.device)
    _write_output(args, result)
    if not args.quiet:
        print(f"wrote {args.output}", file=sys.stderr)
    return EXIT_OK


def _check_warp_fits(args, scale: int):
    """Refuse, from the input's header, a warp whose lattice (the input's size times
    `scale`) the device cannot hold: before reading, upsampling and segmenting,
    which took 50 s on a 10000 x 8000 photo before the warp refused it."""
    from .imagefile import image_size
    from .runtime import get_runtime
    from .tiling import check_lattice_fits

    rows, cols = image_size(args.input)
    advice = (f"use a smaller --scale than {scale}, or a device with more memory" if scale > 1
              else "downsample the image or use a device with more memory")
    check_lattice_fits(get_runtime(args.device), rows * scale, cols * scale, "the warp",
                       advice=advice)


def _cmd_segments(args) -> int:
    from skimage.segmentation import find_boundaries

    from .imagefile import read_image
    from .warping import warp

    _check_segmenter(args)
    lattice = _lattice_options(args)
    _check_paths(args.input, args.output, args=args)
    sheet_labels = ["SLIC regions", f"warped (seed {args.seed})"]
    _check_output_size(args.input, args.output, 1, labels=sheet_labels, columns=2, limit=0,
                       sheet="the regions and the warp side by side")
    _check_warp_fits(args, 1)
    image = read_image(args.input)
    labels = _while_showing_time(f"{args.input}: segments", args.quiet,
                                 lambda: _segment(image, args))
    marked = _as_rgb8(image)
    marked[find_boundaries(labels, mode="inner")] = (255, 0, 0)
    # The outlines moved exactly as the photo moves shows where the regions went.
    with warnings.catch_warnings():
        _one_region_said()
        warped = warp(image, picture=marked, seed=args.seed, style="none", labels=labels,
                      device=args.device, **lattice)
    _write_output(args, contact_sheet([marked, warped], sheet_labels, 2), sheet=True)
    if not args.quiet:
        print(f"wrote {args.output}: {_count(labels.max() + 1, 'region')}", file=sys.stderr)
    return EXIT_OK


COMMANDS = {"upsample": _cmd_upsample, "lattice": _cmd_lattice, "devices": _cmd_devices,
            "demo": _cmd_demo, "warp": _cmd_warp, "watercolor": _cmd_watercolor,
            "segments": _cmd_segments, "enrich": _cmd_enrich, "compare": _cmd_compare}


class Terminated(BaseException):
    """SIGTERM (``kill``, ``timeout``) or SIGHUP, raised so that temporary files are
    removed; `signum` says which."""

    def __init__(self, signum=signal.SIGTERM):
        super().__init__(signum)
        self.signum = int(signum)


def _stop_code(stopped: BaseException) -> int:
    """The exit status of a stop: 130 for Ctrl-C, 128 + the signal's number else."""
    return 130 if isinstance(stopped, KeyboardInterrupt) else 128 + stopped.signum


def _stop_words(signum: int) -> str:
    return {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}.get(signum, "hung up")


def _stop(signum, frame):
    """SIGINT, SIGTERM or SIGHUP: stop the command.

    Once a kernel has been made, the process ends right here, its unfinished
    outputs removed first: raising would unwind the stack, and that frees the
    device buffers that kernels still running on the device's threads write
    into (a crash at exit in half the stops of a roundup, exit 139).  Before
    that, `KeyboardInterrupt` or `Terminated` is raised as usual."""
    from .runtime import building, kernels_used

    interrupted = signum == signal.SIGINT
    # Unwinding too inside a program build: pyopencl's cache lock is released then.
    # Never into pyopencl's import: an exception in its native module's set-up
    # aborts the process ("Critical nanobind error").
    if (not kernels_used() or building()) and not _loading("pyopencl"):
        raise KeyboardInterrupt if interrupted else Terminated(signum)
    from .imagefile import remove_unfinished

    remove_unfinished()
    if _batch_stopped is None:  # a --jobs worker ends quietly; its parent speaks
        tqdm = sys.modules.get("tqdm")
        bars = tqdm is not None and getattr(tqdm.tqdm, "_instances", None)
        batch = _batch_stop_line() + "\n" if _batch_stop_line is not None else ""
        sys.stderr.write(("\n" if bars else "") + batch + f"pixmig: {_stop_words(signum)}\n")
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(130 if interrupted else 128 + signum)


def _loading(package: str) -> bool:
    """Whether `package` or one of its modules is being imported right now."""
    return any(getattr(getattr(module, "__spec__", None), "_initializing", False)
               for name, module in list(sys.modules.items())
               if name == package or name.startswith(package + "."))


def _on_stop_signals():
    """Make SIGINT and SIGTERM call `_stop` in the main thread; returns the previous
    handlers."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    # A signal ignored when the process started (bash's `cmd &` in a script
    # ignores SIGINT) stays ignored.
    return {sig: signal.signal(sig, _stop) for sig in _STOP_SIGNALS
            if signal.getsignal(sig) is not signal.SIG_IGN}


def _count(number: int, noun: str) -> str:
    """'1 node', '2 nodes'."""
    return f"{number} {noun}{'' if number == 1 else 's'}"


#: "<input>: " while a batch works on that file, so its warnings say which.
_warning_prefix = ""


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Library warnings on one line, like the command's own (a file's own warning
    names its file already)."""
    from .imagefile import ImageFileWarning

    prefix = "" if issubclass(category, ImageFileWarning) else _warning_prefix
    say(f"pixmig: warning: {prefix}{message}", file)


def _restore_stop_signals(previous):
    for sig, handler in previous.items():
        if handler is not None:
            signal.signal(sig, handler)


def _as_option(message: str, args) -> str:
    """'segment_size must ...' as '--segment-size must ...' where the command has that option."""
    match = re.match(r"([a-z_]+)(?= (?:\([^)]*\) )?must )", message)
    if match:
        option = "--" + match.group(1).replace("_", "-")
        if option in getattr(args, "option_names", ()):
            return option + message[len(match.group(1)):]
    return message


def _one_line(error: BaseException) -> str:
    """The error's message as one line (its first), for `pixmig: error: ...`."""
    if isinstance(error, OSError) and error.strerror and not str(error).strip().count("\n"):
        if error.filename is not None:  # not "[Errno 13] Permission denied: 'x'"
            return f"{error.filename}: {error.strerror}"
        return error.strerror
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[0] if lines else type(error).__name__


def main(argv=None) -> int:
    from .imagefile import ImageFileError, limits
    from .runtime import DeviceNotFound, KernelBuildError, OpenCLUnavailable

    args = build_parser().parse_args(argv)
    _settle_encoding_options(args)
    main_thread = threading.current_thread() is threading.main_thread()
    previous_stop = _on_stop_signals()
    previous_showwarning = warnings.showwarning
    if main_thread:  # process-wide, like the signal handler: not from other threads
        warnings.showwarning = _show_warning
    try:
        with limits(max_pixels=getattr(args, "max_pixels", None),
                    max_output_pixels=getattr(args, "max_output_pixels", None)):
            return COMMANDS[args.command](args)
    except (UsageError, ImageFileError, ValueError) as error:
        print(f"pixmig: error: {_as_option(_one_line(error), args)}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as error:  # permission, disk full, a folder where a file should be...
        print(f"pixmig: error: {_one_line(error)}", file=sys.stderr)
        return EXIT_USAGE
    except OpenCLUnavailable as error:
        print(f"pixmig: error: {error}", file=sys.stderr)
        return EXIT_USAGE if isinstance(error, DeviceNotFound) else EXIT_INTERNAL
    except KeyboardInterrupt:
        print("pixmig: interrupted", file=sys.stderr)
        return 130
    except Terminated as stopped:
        print(f"pixmig: {_stop_words(stopped.signum)}", file=sys.stderr)
        return _stop_code(stopped)
    except (KernelBuildError, Exception) as error:  # noqa: BLE001 - last-resort report
        if os.environ.get("PIXMIG_DEBUG"):
            raise
        first = str(error).splitlines()[0] if str(error) else ""
        print(f"pixmig: internal error: {type(error).__name__}: {first} "
              f"(set PIXMIG_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        _restore_stop_signals(previous_stop)
        if main_thread:
            warnings.showwarning = previous_showwarning


EXIT_STOPPED = tuple(sorted(128 + int(sig) if sig != signal.SIGINT else 130
                            for sig in _STOP_SIGNALS))


def console_main() -> None:
    """The `pixmig` command: `main`, then the exit.

    A stop (Ctrl-C, SIGTERM) returns while kernels may still run on the
    device's threads (`Runtime.finish` does not wait them out).  A normal
    interpreter shutdown then frees their buffers under them, which crashed
    the process at exit (abort or segfault, exit 134 or 139).  After a stop the
    temporary files are gone already, so the process ends at once instead,
    if it made any kernel.
    """
    from .runtime import kernels_used

    code = main()
    # Only where kernels ran here: a --jobs parent leaves normally, so that
    # multiprocessing's resource tracker cleans up after its workers.
    if code in EXIT_STOPPED and kernels_used():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    console_main()
