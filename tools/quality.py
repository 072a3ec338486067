#!/usr/bin/env python
"""Quality of pixmig_cl's upsampling methods on scenes with known geometry
and on photographs.

Synthetic scenes are rendered at the output size with 8x8 supersampling (the
ground truth), area-downsampled by U (block mean) to make the input, and
upsampled back by each method.  Noisy scenes add Gaussian noise of a fixed seed
to the smooth field's and the disk's inputs (the truth stays clean), to see
whether a method turns input noise into false texture.  Photographs are
area-downsampled by U and upsampled back.  One table per scene, one row per method; see
`python tools/quality.py --help` and the legend printed under each table.

    python tools/quality.py                     # U = 8, full size (~1 min)
    python tools/quality.py --quick             # smaller scenes, smoke run
    python tools/quality.py --scales 4 8 --markdown
    python tools/quality.py --param rank_top=0.25 --param iterations=80
    python tools/quality.py --learned            # + Anime4KCPP's ARNet-HDN (peers extra)
    python tools/quality.py --cascade 2          # + migrate in 2x steps (8x = 2x 2x 2x)
    python tools/quality.py --cascade 2 --cascade-backproject 10   # + those pulled to the input
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402

pixmig_cl = sc.import_pixmig()
from pixmig_cl.upsample import parse_migrate_param  # noqa: E402

FULL_INPUT, QUICK_INPUT = 64, 32          # synthetic input side, input pixels
QUICK_PHOTO_SIDE = 256                    # --quick crops photos to this side
SMOOTH_SIGMA = 1.5                        # blur before the smooth field's gradient (issue 6)
LINE_LOW, LINE_HIGH = 0.2, 0.8            # bright line on a dark ground (issue 6)
# Noisy scenes (not from issue 6): (kind, noise sigma in 0-255 levels, seed of default_rng)
NOISY_SCENES = (("noisy_smooth", 2, 6002), ("noisy_smooth", 5, 6005), ("noisy_disk", 5, 7005))
# Text (not an issue-6 goal; its "Why" says the thesis's method warps text):
# two lines in Pillow's built-in Aileron, dark on light, font size in input px.
TEXT_LINES = ("Hamburgefonstiv", "quick brown fox 0123")
TEXT_SIZE, TEXT_INK, TEXT_PAPER = 10, 30 / 255, 230 / 255


# ------------------------------------------------ scenes and metrics of issue 6

def bright_line_scene(input_size: int, scale: int, angle: float = 15.0,
                      supersample: int = 8) -> sc.Scene:
    """A bright line one input pixel wide (U output px) at `angle` on a dark ground."""
    size = input_size * scale
    geometry = dict(centre=(size / 2 + 0.31 * scale, size / 2), width=float(scale), angle=angle)

    def field(y, x):
        across, _ = sc.line_frame(y, x, geometry)
        return np.where(np.abs(across) < geometry["width"] / 2, LINE_HIGH, LINE_LOW)

    return sc.Scene(f"bright line 1 input px wide, rotated {angle:g} deg", "bright_line",
                    scale, size, sc.render(field, size, supersample), geometry)


def bright_line_metrics(image, scene, length_keep: float = 0.35, slice_px: float = 2.0) -> dict:
    """Peak contrast, FWHM and offset of the cross-line profile (as `line_metrics`, with the
    line bright), and the centreline's crookedness: the across-line centroid of the line's
    excess brightness in slices `slice_px` output px long, RMS about a fitted straight line."""
    image = np.asarray(image, np.float64)
    scale = scene.scale
    y, x = sc.pixel_centres(scene.size)
    across, along = sc.line_frame(y, x, scene.geometry)
    usable = np.abs(along) <= length_keep * scene.size
    centres, means = sc.binned_profile(across[usable], image[usable], -4 * scale, 4 * scale)
    p = (means - LINE_LOW) / (LINE_HIGH - LINE_LOW)          # 1 on the line, 0 off
    nan = float("nan")
    out = dict(contrast=nan, fwhm=nan, offset=nan, crooked=nan)
    if len(p) < 3:
        return out
    core = np.abs(centres) <= scale
    outer = np.abs(centres) >= 2 * scale
    base = float(p[outer].mean())
    peak_index = int(np.nonzero(core)[0][np.argmax(p[core])])
    contrast = float(p[peak_index]) - base
    half = base + contrast / 2
    left = right = nan
    for i in range(peak_index, 0, -1):
        if p[i - 1] < half <= p[i]:
            left = float(sc._crossing(centres, p, i - 1, half))
            break
    for i in range(peak_index, len(p) - 1):
        if p[i] >= half > p[i + 1]:
            right = float(sc._crossing(centres, p, i, half))
            break
    # Centreline: excess over the ground level, within 2U of the true centre.
    level = (image - LINE_LOW) / (LINE_HIGH - LINE_LOW) - base
    near = usable & (np.abs(across) <= 2 * scale)
    weight = np.clip(level[near], 0, None)
    a, t = across[near], along[near]
    index = np.floor(t / slice_px).astype(np.int64)
    index -= index.min()
    wsum = np.bincount(index, weight)
    asum = np.bincount(index, weight * a)
    tsum = np.bincount(index, weight * t)
    filled = wsum > 1e-9
    if filled.sum() >= 3:
        ca, ct = asum[filled] / wsum[filled], tsum[filled] / wsum[filled]
        fit = np.polyval(np.polyfit(ct, ca, 1), ct)
        out["crooked"] = float(np.sqrt(np.mean((ca - fit) ** 2)))
    out.update(contrast=contrast, fwhm=right - left, offset=(left + right) / 2)
    return out


def square_extra(image, scene, corner_keep: float = 0.75) -> dict:
    """Per-side crookedness (RMS of the 50 % contour about its fitted line) and the
    displacement RMS over all four sides (distance of the 50 % contour from the true side)."""
    geometry, scale = scene.geometry, scene.scale
    half = geometry["half_side"]
    points = sc.contour_points(np.asarray(image, np.float64), (sc.FOREGROUND + sc.BACKGROUND) / 2)
    nan = float("nan")
    if not len(points):
        return dict(crooked=[nan] * 4, disp_rms=nan)
    signed_p, along_p = sc.square_distances(points[:, 0], points[:, 1], geometry)
    side_p = signed_p.argmax(axis=0)
    d_p = signed_p[side_p, np.arange(len(points))]
    t_p = along_p[side_p, np.arange(len(points))]
    keep = (np.abs(t_p) <= corner_keep * half) & (np.abs(d_p) < 4 * scale)
    crooked = []
    for k in range(4):
        sel = keep & (side_p == k)
        if sel.sum() < 3:
            crooked.append(nan)
            continue
        d, t = d_p[sel], t_p[sel]
        fit = np.polyval(np.polyfit(t, d, 1), t)
        crooked.append(float(np.sqrt(np.mean((d - fit) ** 2))))
    disp = float(np.sqrt(np.mean(d_p[keep] ** 2))) if keep.any() else nan
    return dict(crooked=crooked, disp_rms=disp, corner_cut=corner_cuts(image, scene))


def corner_cuts(image, scene) -> list:
    """Per corner of the square, how far inside its true vertex the 50 % level
    is first crossed along the inward bisector (sampled bilinearly every 0.05
    px from 3 U outside), in output px: r (sqrt 2 - 1) for a corner rounded
    with radius r, negative where the shape reaches past its vertex, and
    about 0.4 for the exact square itself (its anti-aliasing and the bilinear
    sampling across the kink); nan if never crossed."""
    from scipy.ndimage import map_coordinates

    geometry, scale = scene.geometry, scene.scale
    cy, cx = geometry["centre"]
    normals, _ = sc._square_frame(geometry["angle"])
    level = (sc.FOREGROUND + sc.BACKGROUND) / 2
    steps = np.arange(-3 * scale, 6 * scale, 0.05)
    cuts = []
    for k in range(4):
        outward = normals[k] + normals[(k + 1) % 4]          # vertex = centre + half * this
        inward = -outward / np.linalg.norm(outward)
        ys = cy + geometry["half_side"] * outward[0] + steps * inward[0]
        xs = cx + geometry["half_side"] * outward[1] + steps * inward[1]
        # pixel centres sit at +0.5 (sc.pixel_centres)
        profile = map_coordinates(np.asarray(image, np.float64), [ys - 0.5, xs - 0.5],
                                  order=1, mode="nearest")
        inside = (profile - level) * np.sign(sc.FOREGROUND - sc.BACKGROUND) > 0
        first = int(np.argmax(inside))
        if not inside[first] or first == 0:
            cuts.append(float("nan"))
            continue
        a, b = profile[first - 1], profile[first]
        cuts.append(float(steps[first - 1] + (level - a) / (b - a) * 0.05))
    return cuts


# ------------------------------------------- text (not an issue-6 goal)

def text_scene(scale: int, size: int = TEXT_SIZE) -> sc.Scene | None:
    """TEXT_LINES set in Pillow's built-in Aileron at `size` input px, rendered
    anti-aliased at U with 4x4 supersampling (2x2 from 16x), as a Scene of kind "text"
    (rectangular: `size` is its width); None where Pillow cannot scale its
    built-in font (no FreeType, or Pillow < 10.1)."""
    from PIL import Image, ImageDraw, ImageFont

    supersample = 4 if scale < 16 else 2
    fine = scale * supersample
    try:
        font = ImageFont.load_default(size=size * fine)
    except TypeError:                       # Pillow < 10.1: no size
        return None
    if not isinstance(font, ImageFont.FreeTypeFont):
        return None
    width = max(font.getbbox(line)[2] for line in TEXT_LINES) // fine + 2 * size
    rows, cols = (2 * len(TEXT_LINES) + 1) * size, width
    # "L", not "F": Pillow anti-aliases glyphs on 8-bit images only.
    canvas = Image.new("L", (cols * fine, rows * fine), round(TEXT_PAPER * 255))
    draw = ImageDraw.Draw(canvas)
    for k, line in enumerate(TEXT_LINES):
        draw.text((size * fine, (size // 2 + 2 * k * size) * fine), line,
                  fill=round(TEXT_INK * 255), font=font)
    truth = sc.area_downsample(np.asarray(canvas, np.float64) / 255, supersample)
    return sc.Scene(f"text {size} px", "text", scale, cols * scale, truth.astype(np.float32),
                    dict(size=size))


def contour_distances(image, truth, level: float, step: float = 0.1) -> np.ndarray:
    """Distances, in px, from every point of `image`'s `level` contour to the
    truth's and from every point of the truth's to `image`'s (both polylines
    resampled every `step` px): a missing stroke counts as much as a spurious one."""
    from scipy.spatial import cKDTree
    from skimage import measure

    def points(picture):
        lines = measure.find_contours(np.asarray(picture, np.float64), level)
        dense = []
        for line in lines:
            for a, b in zip(line[:-1], line[1:]):
                n = max(1, int(np.ceil(np.hypot(*(b - a)) / step)))
                dense.append(a + (b - a) * (np.arange(n)[:, None] / n))
            dense.append(line[-1:])
        return np.concatenate(dense) if dense else np.zeros((0, 2))

    ours, theirs = points(image), points(truth)
    if not len(ours) or not len(theirs):
        return np.array([np.inf])
    return np.concatenate([cKDTree(theirs).query(ours)[0], cKDTree(ours).query(theirs)[0]])


def text_metrics(image, scene) -> dict:
    distances = contour_distances(image, scene.truth, (TEXT_INK + TEXT_PAPER) / 2)
    rms = float(np.sqrt(np.mean(distances ** 2)))
    return dict(contour_rms=rms, contour_p95=float(np.percentile(distances, 95)),
                contour_rms_input=rms / scene.scale, psnr=sc.psnr(image, scene.truth))


def blurred_gradient_ratio(result, truth, percentile: float = 99.9,
                           sigma: float = SMOOTH_SIGMA) -> float:
    """p-th percentile of |gradient| after a Gaussian of `sigma` px, over the truth's."""
    from scipy.ndimage import gaussian_filter

    blur = lambda im: gaussian_filter(sc.luminance(im), sigma, mode="nearest")  # noqa: E731
    return sc.gradient_percentile_ratio(blur(result), blur(truth), percentile)


def make_scenes(input_size: int, scale: int) -> list:
    return [sc.disk_scene(input_size, scale), sc.square_scene(input_size, scale),
            bright_line_scene(input_size, scale), sc.line_scene(input_size, scale),
            sc.smooth_scene(input_size, scale)]


# ---------------------------------------------- noisy scenes (robustness, not issue 6)

@dataclass
class NoisyScene(sc.Scene):
    """A clean scene whose input carries additive Gaussian `noise` (input-sized,
    before clipping): input = clip(area-downsampled truth + noise, 0, 1)."""
    levels: float = 0.0                # noise sigma in 0-255 levels
    seed: int = 0
    noise: np.ndarray | None = None    # float64, input-sized, unclipped

    @property
    def input(self) -> np.ndarray:
        clean = sc.area_downsample(self.truth, self.scale)
        return np.clip(clean + self.noise, 0, 1).astype(np.float32)


def add_noise(scene: sc.Scene, kind: str, levels: float, seed: int) -> NoisyScene:
    """`scene` with Gaussian noise of sigma `levels` / 255 from default_rng(`seed`)
    on its input; the same truth, geometry and size."""
    side = scene.size // scene.scale
    noise = np.random.default_rng(seed).normal(0.0, levels / 255, (side, side))
    base = "smooth field" if scene.kind == "smooth" else scene.kind
    return NoisyScene(f"{base} + noise sigma {levels:g} levels", kind, scene.scale, scene.size,
                      scene.truth, scene.geometry, levels=levels, seed=seed, noise=noise)


def make_noisy_scenes(input_size: int, scale: int) -> list:
    clean = {}
    scenes = []
    for kind, levels, seed in NOISY_SCENES:
        if kind not in clean:
            clean[kind] = (sc.smooth_scene if kind == "noisy_smooth" else sc.disk_scene)(
                input_size, scale)
        scenes.append(add_noise(clean[kind], kind, levels, seed))
    return scenes


def noisy_smooth_metrics(result, scene, bicubic) -> dict:
    """RMSE against the clean truth in 0-255 levels, and over bicubic's on the same
    noisy input; false texture: the blurred (sigma SMOOTH_SIGMA) |gradient| p99.9
    over bicubic's."""
    rmse = lambda im: 255 * float(np.sqrt(np.mean(  # noqa: E731
        (np.asarray(im, np.float64) - scene.truth) ** 2)))
    ours, theirs = rmse(result), rmse(bicubic)
    return dict(rmse=ours, rmse_ratio=ours / theirs if theirs > 0 else float("nan"),
                false_texture=blurred_gradient_ratio(result, bicubic))


# (key, description, target text, test(value, figures) -> bool or None)
def _goal_rows(scale):
    rows = [
        (f"disk width {scale}x", f"disk edge width 10-90 % at {scale}x, median of normals, px",
         "<= 1.6" if scale == 8 else "<= 1.8" if scale == 16 else "-",
         (lambda v, f: v <= 1.6) if scale == 8 else (lambda v, f: v <= 1.8) if scale == 16
         else None),
    ]
    if scale != 8:
        return rows
    return rows + [
        ("disk disp", "disk displacement RMS (50 % contour to circle), px", "<= 0.3",
         lambda v, f: v <= 0.3),
        ("square disp", "square 20 deg displacement RMS (50 % contour to sides), px", "<= 0.3",
         lambda v, f: v <= 0.3),
        ("square crooked", "square 20 deg crookedness, worst side, px", "<= 0.2",
         lambda v, f: v <= 0.2),
        ("line contrast", "bright line 15 deg: peak contrast / truth's", ">= 0.95",
         lambda v, f: v >= 0.95),
        ("line crooked", "bright line 15 deg: centreline crookedness, px", "<= 0.3",
         lambda v, f: v <= 0.3),
        ("smooth ratio", f"smooth field grad p99.9 after sigma {SMOOTH_SIGMA:g} / truth's",
         "<= 1.35", lambda v, f: v <= 1.35),
    ] + [item for name in sc.PHOTOS for item in (
        (f"{name} psnr", f"{name}: PSNR dB", ">= bicubic",
         lambda v, f, n=name: v >= f.get(("bicubic", f"{n} psnr"), np.inf) - 1e-9),
        (f"{name} bp", f"{name}: back-projection PSNR dB", ">= 34", lambda v, f: v >= 34),
        (f"{name} grad", f"{name}: grad p99 / original's", ">= 0.8", lambda v, f: v >= 0.8),
    )]


# Corners and text, which issue 6's "Why" names among the thesis's weaknesses but
# its goals do not measure: "* " here means no worse than bicubic.
def _shape_rows(scale):
    def no_worse(key, sign):
        return lambda v, f: sign * (v - f.get(("bicubic", key), np.nan)) <= 1e-9
    return [
        ("square corner", "square 20 deg: corner cut, unsigned, mean of 4 corners, px", "<= bicubic",
         no_worse("square corner", 1)),
        ("text contour", f"text {TEXT_SIZE} px: 50 % contour distance RMS, px",
         "<= bicubic", no_worse("text contour", 1)),
        ("text psnr", f"text {TEXT_SIZE} px: PSNR dB", ">= bicubic", no_worse("text psnr", -1)),
    ]


# Extra robustness goals: noisy inputs, NOT from issue 6; for methods other than bicubic.
def _robustness_goal_rows(scale):
    if scale != 8:
        return []
    return [item for levels in (5, 2) for item in (
        (f"noise {levels} texture",
         f"smooth field + noise sigma {levels}: false texture / bicubic's", "<= 1.1",
         lambda v, f: v <= 1.1),
        (f"noise {levels} rmse", f"smooth field + noise sigma {levels}: RMSE / bicubic's",
         "<= 1", lambda v, f: v <= 1 + 1e-9),
    )] + [
        ("noisy disk width", "disk + noise sigma 5: edge width 10-90 %, median of normals, px",
         "<= 1.6", lambda v, f: v <= 1.6),
    ]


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


def cascade_upscaler(step: int, device, backproject: int = 0):
    """`upscale(image, scale)` by default migrate in `step`x stages (scale a power of step).

    With `backproject` > 0, that many Irani-Peleg rounds then pull the result
    towards the original input: the residual of its area-downsampling,
    upsampled bilinearly, is added (what each stage's own back-projection does
    against that stage's input only)."""
    def upscale(image, scale):
        stages = round(np.log(scale) / np.log(step))
        if step ** stages != scale:
            raise ValueError(f"{scale}x is not a power of the {step}x cascade step")
        result = image
        for _ in range(stages):
            result = pixmig_cl.upsample(result, step, method="migrate", device=device)
        if backproject:
            result = back_project(result, image, scale, backproject)
        return result

    upscale.label = f"migrate ({step}x steps{', back-projected' if backproject else ''})"
    return upscale


def back_project(result, image, scale: int, rounds: int):
    """`result` corrected `rounds` times towards area_downsample(result) == image."""
    from skimage.transform import resize

    dtype = np.asarray(image).dtype
    top = float(np.iinfo(dtype).max) if np.issubdtype(dtype, np.integer) else 1.0
    target = np.asarray(image, np.float64) / top
    corrected = np.asarray(result, np.float64) / top
    for _ in range(rounds):
        residual = target - sc.area_downsample(corrected, scale)
        corrected = np.clip(corrected + resize(residual, corrected.shape, order=1,
                                               mode="edge"), 0, 1)
    if np.issubdtype(dtype, np.integer):
        return np.round(corrected * top).astype(dtype)
    return corrected.astype(dtype)


def run_method(image, scale, config, device):
    """(seconds, result or None, error text or None).

    The method runs twice on the same image and the second call is timed: the
    first builds the programs and lets PoCL specialise the kernels for the
    work sizes, which would otherwise dominate these small images' times.
    A config with an "upscaler" runs that function (a peer) instead."""
    upscale = config.get("upscaler")
    if upscale is None:
        upscale = lambda im, u: pixmig_cl.upsample(im, u, device=device, **config)  # noqa: E731
    try:
        upscale(image, scale)
        seconds, result = sc.timed(upscale, image, scale)
        return seconds, result, None
    except Exception as error:  # noqa: BLE001 - reported in the table
        return float("nan"), None, f"{type(error).__name__}: {error}"


# ----------------------------------------------------------------- tables

SCENE_COLUMNS = {
    "disk": ["width pooled px", "width median px", "width p90 px", "r50-R px",
             "contour RMS px"],
    "square": ["width 10-90 px", "d50 px", "disp RMS px", "side RMS px (4 sides)",
               "crooked px (4 sides)", "corner cut px (4 corners)"],
    "text": ["contour RMS px", "contour p95 px", "contour RMS input px"],
    "line": ["contrast", "FWHM px", "offset px"],
    "bright_line": ["contrast", "contrast / truth", "FWHM px", "offset px",
                    "centreline crooked px"],
    "smooth": ["grad p99.9 ratio", f"blurred (sigma {SMOOTH_SIGMA:g}) p99.9 ratio"],
    "noisy_smooth": ["RMSE levels", "RMSE / bicubic's", "false texture / bicubic's"],
    "noisy_disk": ["width median px", "width p90 px", "r50-R px", "contour RMS px"],
}

SCENE_LEGEND = {
    "disk": "width pooled: 10-90 % rise of the radial profile of the whole circle (0.25 px "
            "bins); width median / p90: of the 10-90 % widths along 1024 normals, sampled "
            "bilinearly (the issue's scale: the truth reads 1.36, as its '1.4'); r50-R: 50 % "
            "crossing "
            "minus true radius (>0: disk grew); contour RMS: radial RMS error of the 50 % "
            "iso-contour; overshoot: pixels outside the input's [min, max] (+-1e-3)",
    "square": "profile over signed distance to the nearest side (>0 outside), corners "
              "excluded; d50: 50 % crossing (>0: square grew); side RMS: RMS distance of the "
              "50 % iso-contour from each true side line; disp RMS: the same over all four "
              "sides; crooked: per side, the RMS "
              "about its best-fit line (offset and tilt removed); corner cut: per corner, how "
              "far inside the true vertex the 50 % level is first crossed along the bisector "
              "(radius r rounding reads 0.41 r, the truth about 0.4; < 0: past the vertex)",
    "text": "dark text on a light ground (Pillow's built-in Aileron, font size in input "
            "px, anti-aliased and 4x4 supersampled, 2x2 from 16x); contour RMS / p95: distances between the result's 50 % "
            "contour and the truth's, both ways (a lost stroke counts like a spurious one); "
            "input px: the RMS over U",
    "line": "cross-line profile (0.25 px bins), 1 = line level, 0 = background; contrast: "
            "peak minus local background (truth ~1); FWHM at half contrast (true width = U); "
            "offset: FWHM centre minus true centre",
    "bright_line": "cross-line profile (0.25 px bins), 1 = line level, 0 = ground; contrast: "
                   "peak minus local ground; contrast / truth: over the truth's own contrast; "
                   "centreline crooked: RMS about a fitted line of the across-line centroid of "
                   "the line's excess brightness in 2 px slices along it",
    "smooth": "grad p99.9 ratio: 99.9th percentile of |gradient| over the truth's "
              "(>1: spurious edges or steps); blurred: the same after a Gaussian of "
              f"sigma {SMOOTH_SIGMA:g} px on both",
    "noisy_smooth": "input: the smooth field's plus Gaussian noise (sigma in 0-255 levels, "
                    "fixed seed), clipped to 0-1; truth: the clean field; RMSE: against the "
                    "clean truth, in levels; RMSE / bicubic's and false texture / bicubic's: "
                    "over bicubic's on the same noisy input (false texture: 99.9th percentile "
                    f"of |gradient| after a Gaussian of sigma {SMOOTH_SIGMA:g} px; >1: the "
                    "noise grown into more texture than bicubic makes of it)",
    "noisy_disk": "input: the disk's plus Gaussian noise (sigma in 0-255 levels, fixed seed), "
                  "clipped to 0-1; measured against the clean disk: width median / p90 of "
                  "the 10-90 % widths along 1024 normals; r50-R: 50 % crossing minus true "
                  "radius; contour RMS: radial RMS error of the 50 % iso-contour",
}


def scene_cells(kind, metrics):
    if kind == "disk":
        return [sc.fmt(metrics["width"], 2), sc.fmt(metrics["width_median"], 2),
                sc.fmt(metrics["width_p90"], 2), sc.fmt(metrics["displacement"], 2),
                sc.fmt(metrics["contour_rms"], 2)]
    if kind == "square":
        return [sc.fmt(metrics["width"], 2), sc.fmt(metrics["displacement"], 2),
                sc.fmt(metrics["disp_rms"], 2),
                "/".join(sc.fmt(v, 2) for v in metrics["straight_sides"]),
                "/".join(sc.fmt(v, 2) for v in metrics["crooked"]),
                "/".join(sc.fmt(v, 2) for v in metrics["corner_cut"])]
    if kind == "text":
        return [sc.fmt(metrics["contour_rms"], 2), sc.fmt(metrics["contour_p95"], 2),
                sc.fmt(metrics["contour_rms_input"], 3)]
    if kind == "line":
        return [sc.fmt(metrics["contrast"], 3), sc.fmt(metrics["fwhm"], 2),
                sc.fmt(metrics["offset"], 2)]
    if kind == "bright_line":
        return [sc.fmt(metrics["contrast"], 3), sc.fmt(metrics["contrast_ratio"], 3),
                sc.fmt(metrics["fwhm"], 2), sc.fmt(metrics["offset"], 2),
                sc.fmt(metrics["crooked"], 2)]
    if kind == "noisy_smooth":
        return [sc.fmt(metrics["rmse"], 2), sc.fmt(metrics["rmse_ratio"], 3),
                sc.fmt(metrics["false_texture"], 3)]
    if kind == "noisy_disk":
        return [sc.fmt(metrics["width_median"], 2), sc.fmt(metrics["width_p90"], 2),
                sc.fmt(metrics["displacement"], 2), sc.fmt(metrics["contour_rms"], 2)]
    return [sc.fmt(metrics["grad_ratio"], 2), sc.fmt(metrics["blurred_ratio"], 2)]


def measure_scene(image, scene, bicubic=None):
    """`scene`'s metrics of `image`; a noisy smooth field's need `bicubic`, the
    bicubic upsampling of the same (noisy) input."""
    if scene.kind in ("disk", "noisy_disk"):
        return sc.disk_metrics(image, scene)
    if scene.kind == "noisy_smooth":
        return noisy_smooth_metrics(image, scene, bicubic)
    if scene.kind == "square":
        return {**sc.square_metrics(image, scene), **square_extra(image, scene)}
    if scene.kind == "line":
        return sc.line_metrics(image, scene)
    if scene.kind == "text":
        return text_metrics(image, scene)
    if scene.kind == "bright_line":
        metrics = bright_line_metrics(image, scene)
        truth = bright_line_metrics(scene.truth, scene)["contrast"]
        metrics["contrast_ratio"] = metrics["contrast"] / truth
        return metrics
    return dict(grad_ratio=sc.gradient_percentile_ratio(image, scene.truth, 99.9),
                blurred_ratio=blurred_gradient_ratio(image, scene.truth))


def goal_figures(scene, metrics) -> dict:
    """The issue-6 figures one scene gives, keyed as in `_goal_rows`."""
    u = scene.scale
    if scene.kind == "disk":
        return {f"disk width {u}x": metrics["width_median"],
                "disk disp": metrics["contour_rms"]}
    if scene.kind == "square":
        return {"square disp": metrics["disp_rms"],
                "square crooked": float(np.nanmax(metrics["crooked"])),
                # |cut|: a corner reaching past its vertex must not offset a cut one
                "square corner": float(np.mean(np.abs(metrics["corner_cut"])))}
    if scene.kind == "text":
        return {"text contour": metrics["contour_rms"], "text psnr": metrics["psnr"]}
    if scene.kind == "bright_line":
        return {"line contrast": metrics["contrast_ratio"], "line crooked": metrics["crooked"]}
    if scene.kind == "smooth":
        return {"smooth ratio": metrics["blurred_ratio"]}
    if scene.kind == "noisy_smooth":
        return {f"noise {scene.levels:g} texture": metrics["false_texture"],
                f"noise {scene.levels:g} rmse": metrics["rmse_ratio"]}
    if scene.kind == "noisy_disk":
        return {"noisy disk width": metrics["width_median"]}
    return {}


def scene_table(scene, rows, device, markdown, figures=None, quantise=False):
    """One scene's table.  With `quantise` the input is rounded to uint8, as
    the photos' (and users' pictures) are, and the results are read as 0-1."""
    source = sc.to_uint8(scene.input) if quantise else scene.input
    # The noisy smooth field's reference: bicubic on the same input, whatever --methods says.
    bicubic = (sc.as_unit_float(pixmig_cl.upsample(source, scene.scale, method="bicubic",
                                                   device=device))
               if scene.kind == "noisy_smooth" else None)
    low, high = (float(v) for v in sc.as_unit_float(np.array([source.min(), source.max()],
                                                              source.dtype)))
    headers = ["method", "time s", "PSNR dB", "non-finite", "overshoot %"] \
        + SCENE_COLUMNS[scene.kind]
    table = [["truth", "-", "inf", "0", sc.fmt(100 * sc.overshoot_fraction(scene.truth, low,
                                                                           high), 2)]
             + scene_cells(scene.kind, measure_scene(scene.truth, scene, bicubic))]
    errors = []
    for label, config in rows:
        seconds, result, error = run_method(source, scene.scale, config, device)
        if error:
            errors.append(f"{label}: {error}")
            table.append([label, "error"] + ["-"] * (len(headers) - 2))
            continue
        result = sc.as_unit_float(result)
        if result.shape != scene.truth.shape:
            errors.append(f"{label}: output shape {result.shape}, expected {scene.truth.shape}")
            table.append([label, sc.fmt(seconds, 3)] + ["shape!"] * (len(headers) - 2))
            continue
        metrics = measure_scene(result, scene, bicubic)
        if figures is not None:
            for key, value in goal_figures(scene, metrics).items():
                figures[(label, key)] = value
        table.append([label, sc.fmt(seconds, 3), sc.fmt(sc.psnr(result, scene.truth), 2),
                      str(int(np.sum(~np.isfinite(result)))),
                      sc.fmt(100 * sc.overshoot_fraction(result, low, high), 2)]
                     + scene_cells(scene.kind, metrics))
    (rows_in, cols_in), (rows_out, cols_out) = source.shape[:2], scene.truth.shape[:2]
    sc.print_title(f"{scene.name}: U={scene.scale}, input {cols_in}x{rows_in} -> "
                   f"{cols_out}x{rows_out}", markdown)
    print(sc.format_table(headers, table, markdown))
    print(("\n" if markdown else "") + SCENE_LEGEND[scene.kind])
    for line in errors:
        print(f"  ERROR {line}")


def photo_table(name, scale, rows, device, markdown, max_side, figures=None):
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
        values = (sc.psnr(result, original),
                  sc.psnr(sc.area_downsample(result, scale), source_float),
                  sc.gradient_percentile_ratio(result, original, 99))
        if figures is not None:
            for suffix, value in zip(("psnr", "bp", "grad"), values):
                figures[(label, f"{name} {suffix}")] = value
        table.append([label, sc.fmt(seconds, 3)] + [sc.fmt(v, 2) for v in values])
    rows_in, cols_in = source.shape[:2]
    sc.print_title(f"photo {name}: U={scale}, input {cols_in}x{rows_in} (uint8 RGB) -> "
                   f"{original.shape[1]}x{original.shape[0]}", markdown)
    print(sc.format_table(headers, table, markdown))
    for line in errors:
        print(f"  ERROR {line}")


def goal_table(scale, labels, figures, markdown):
    """Issue 6's goal figures at `scale`, one column per method row, '*' where met;
    then the extra robustness goals (noisy inputs, not from issue 6), bicubic left out."""
    _print_goals(f"issue 6 goals at U={scale} (* = met)", _goal_rows(scale), labels, figures,
                 markdown)
    _print_goals(f"extra shape figures at U={scale}: corners and text, which issue 6's "
                 "'Why' names but its goals do not measure (* = no worse than bicubic)",
                 _shape_rows(scale), labels, figures, markdown)
    _print_goals(f"extra robustness goals at U={scale}: noisy inputs, NOT from issue 6 "
                 "(* = met)", _robustness_goal_rows(scale),
                 [label for label in labels if not label.startswith("bicubic")], figures,
                 markdown)


def _print_goals(title, goal_rows, labels, figures, markdown):
    headers = ["goal", "target"] + list(labels)
    table = []
    for key, text, target, test in goal_rows:
        if not any((label, key) in figures for label in labels):
            continue
        cells = [text, target]
        for label in labels:
            value = figures.get((label, key))
            if value is None:
                cells.append("-")
                continue
            met = test(value, figures) if test is not None and np.isfinite(value) else None
            cells.append(sc.fmt(value, 3 if "contrast" in key or "/" in text else 2)
                         + (" *" if met else ""))
        table.append(cells)
    if not table or not labels:
        return
    sc.print_title(title, markdown)
    print(sc.format_table(headers, table, markdown))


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
    parser.add_argument("--uint8-scenes", action="store_true",
                        help="round the synthetic scenes' inputs to uint8, as the photos' are "
                             "(default: float32, unquantised)")
    parser.add_argument("--quick", action="store_true",
                        help=f"smoke run: {QUICK_INPUT}x{QUICK_INPUT} synthetic inputs "
                             f"(else {FULL_INPUT}x{FULL_INPUT}), photos cropped to "
                             f"{QUICK_PHOTO_SIDE} px")
    parser.add_argument("--no-photos", action="store_true", help="synthetic scenes only")
    parser.add_argument("--photo-scales", type=int, nargs="+", default=[8], metavar="U",
                        help="scales at which the photographs run (default: 8)")
    parser.add_argument("--methods", nargs="+", default=None, metavar="NAME",
                        help="only the method rows whose label starts with one of these "
                             "(e.g. bicubic migrate)")
    parser.add_argument("--scenes", nargs="+", default=None, metavar="KIND",
                        choices=("disk", "square", "bright_line", "line", "smooth", "text",
                                 "noisy", "noisy_smooth", "noisy_disk"),
                        help="only these synthetic scenes: disk square bright_line line smooth "
                             "text noisy_smooth noisy_disk ('noisy': both noisy ones)")
    parser.add_argument("--learned", nargs="*", default=None, metavar="MODEL",
                        choices=sc.LEARNED_MODELS,
                        help="add rows for Anime4KCPP's learned networks (default arnet-hdn; "
                             f"{', '.join(sc.LEARNED_MODELS)}); needs the peers extra")
    parser.add_argument("--cascade", type=int, nargs="+", default=[], metavar="F",
                        help="add a row of default migrate in F x stages (U a power of F)")
    parser.add_argument("--cascade-backproject", type=int, default=0, metavar="ROUNDS",
                        help="with --cascade, also a row of it pulled towards the original "
                             "input by ROUNDS back-projection rounds")
    parser.add_argument("--markdown", action="store_true", help="markdown tables")
    args = parser.parse_args(argv)

    base = pixmig_cl.PRESETS[args.preset]
    try:
        params = dict(parse_migrate_param(p, base) for p in args.param)
    except ValueError as error:
        parser.error(str(error))
    if any(not 1 <= u <= 32 for u in args.scales):
        parser.error("scales must be between 1 and 32")

    start = time.perf_counter()
    rows = method_rows(args.preset, params)
    if args.learned is not None:
        for model in args.learned or ["arnet-hdn"]:
            upscale = sc.learned_upscaler(model)
            rows.append((upscale.label, dict(upscaler=upscale)))
    if args.cascade_backproject < 0:
        parser.error("--cascade-backproject takes rounds >= 0")
    if args.cascade_backproject and not args.cascade:
        parser.error("--cascade-backproject needs --cascade F")
    for step in args.cascade:
        if step < 2:
            parser.error("--cascade steps must be at least 2")
        upscale = cascade_upscaler(step, args.device)
        rows.append((upscale.label, dict(upscaler=upscale)))
        if args.cascade_backproject > 0:
            upscale = cascade_upscaler(step, args.device, args.cascade_backproject)
            rows.append((upscale.label, dict(upscaler=upscale)))
    if args.methods:
        rows = [r for r in rows if any(r[0].startswith(m) for m in args.methods)]
    print("pixmig_cl quality report" if not args.markdown else "## pixmig_cl quality report\n")
    sc.print_system_info(sc.system_info(pixmig_cl, args.device), args.markdown)
    print(("- " if args.markdown else "") +
          f"scales: {' '.join(map(str, args.scales))}; synthetic input "
          f"{QUICK_INPUT if args.quick else FULL_INPUT} px, truth 8x8 supersampled "
          f"(smooth field 2x2; text {TEXT_SIZE} px, 4x4, 2x2 from 16x, full size even with "
          f"--quick), {'uint8' if args.uint8_scenes else 'float32'}; noisy scenes: "
          + ", ".join(f"{k.split('_')[1]} sigma {n} levels seed {s}" for k, n, s in NOISY_SCENES)
          + "; photos uint8 RGB; "
          f"migrate {args.preset}: {pixmig_cl.PRESETS[args.preset]}"
          + ("" if args.preset == "thesis" else f"; thesis: {pixmig_cl.PRESETS['thesis']}"))

    input_size = QUICK_INPUT if args.quick else FULL_INPUT
    for scale in args.scales:
        figures = {}
        for scene in make_scenes(input_size, scale):
            if args.scenes and scene.kind not in args.scenes:
                continue
            scene_table(scene, rows, args.device, args.markdown, figures, args.uint8_scenes)
        if not args.scenes or "text" in args.scenes:
            scene = text_scene(scale)
            if scene is None:
                print("text scene skipped: Pillow cannot scale its built-in font here "
                      "(needs Pillow >= 10.1 with FreeType)")
            else:
                scene_table(scene, rows, args.device, args.markdown, figures,
                            args.uint8_scenes)
        if not args.scenes or {"noisy", "noisy_smooth", "noisy_disk"} & set(args.scenes):
            for scene in make_noisy_scenes(input_size, scale):
                if args.scenes and not {"noisy", scene.kind} & set(args.scenes):
                    continue
                scene_table(scene, rows, args.device, args.markdown, figures,
                            args.uint8_scenes)
        if not args.no_photos and scale in args.photo_scales:
            for name in sc.PHOTOS:
                photo_table(name, scale, rows, args.device, args.markdown,
                            QUICK_PHOTO_SIDE if args.quick else None, figures)
        goal_table(scale, [label for label, _ in rows if not label.startswith("nearest")],
                   figures, args.markdown)
    print(("\n" if args.markdown else "\n") +
          f"total {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
