"""Shared helpers of tools/bench.py and tools/quality.py.

* importing `pixmig_cl` from an installed copy or from this checkout;
* describing the machine (device, CPU, versions);
* test images: the benchmark photo, the photographs, and synthetic scenes
  with known geometry rendered by supersampling;
* measurements: PSNR, area downsampling, binned edge profiles and their
  10/50/90 % crossings, iso-contour deviations, gradient percentiles;
* plain-text and markdown tables.

Coordinates: a pixel with index (i, j) covers the square [i, i+1) x [j, j+1)
of the continuous plane, so its centre is (i + 0.5, j + 0.5).  Input pixel
(k, l) of an image downsampled by U covers output pixels kU..kU+U-1, which is
what `skimage.transform.downscale_local_mean` computes.
"""

from __future__ import annotations

import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------- import

def import_pixmig():
    """`pixmig_cl`, installed or from the checkout this file lives in."""
    try:
        import pixmig_cl
    except ImportError:
        sys.path.insert(0, str(REPO_ROOT))
        import pixmig_cl
    return pixmig_cl


LEARNED_MODELS = ("arnet-hdn", "acnet-gan", "acnet-hdn0")


def learned_upscaler(model: str = "arnet-hdn", processor: str = "cpu"):
    """`upscale(image, scale)` by Anime4KCPP's network `model` (pyanime4k), the
    learned peer issue 6 compares with.  Not a dependency of pixmig_cl: the
    `peers` extra installs it (``pip install -e .[peers]``).

    The network takes uint8, uint16 or float32 grey, RGB or RGBA as they are;
    other floats go in as float32.  8x is its 2x network three times."""
    try:
        from pyanime4k.pyac import pyac
    except ImportError:
        raise SystemExit("the learned peer needs pyanime4k: pip install -e '.[peers]'") from None
    if model not in LEARNED_MODELS:
        raise SystemExit(f"unknown learned model {model!r}; choose from "
                         f"{', '.join(LEARNED_MODELS)}")
    network = pyac.core.Processor(processor, 0, model)
    if not network.ok():
        raise SystemExit(f"Anime4KCPP could not start {model}: {network.error()}")

    def upscale(image, scale):
        image = np.asarray(image)
        if image.dtype not in (np.uint8, np.uint16, np.float32):
            image = image.astype(np.float32)
        return network(np.ascontiguousarray(image), float(scale))

    upscale.label = f"learned ({model})"
    return upscale


# ------------------------------------------------------------------- machine

def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def core_count() -> str:
    logical = os.cpu_count() or 0
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = logical
    return f"{usable}" if usable == logical else f"{usable} usable of {logical}"


def checkout_state(pixmig_cl) -> str:
    """Commit of the checkout the package was imported from, and whether its
    pixmig_cl/ or kernels/ hold uncommitted changes ('' if not a checkout)."""
    import subprocess

    root = Path(pixmig_cl.__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return ""
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--",
                                "pixmig_cl", "kernels"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return f"{head}{' + uncommitted changes in pixmig_cl/ or kernels/' if dirty else ''}"


def system_info(pixmig_cl, device=None) -> list[tuple[str, str]]:
    """(label, value) pairs describing device, CPU and software versions.

    Touches OpenCL (device discovery); call it after anything that must be
    the process's first OpenCL work.
    """
    import pyopencl

    try:
        entry = pixmig_cl.choose_device(device)
        device_label = f"{entry.label} ({entry.kind}, {entry.compute_units} compute units)"
    except Exception as error:  # noqa: BLE001 - reported, not fatal
        device_label = f"unavailable: {error}"
    cl_version = "?"
    try:
        from pixmig_cl.runtime import get_runtime

        rt = get_runtime(device)
        cl_version = (f"{rt.device.platform.version.strip()}; "
                      f"driver {rt.device.driver_version.strip()}")
    except Exception:  # noqa: BLE001
        pass
    return [
        ("device", device_label),
        ("OpenCL platform", cl_version),
        ("CPU", cpu_model()),
        ("cores", core_count()),
        ("Python", platform.python_version()),
        ("numpy", np.__version__),
        ("pyopencl", pyopencl.VERSION_TEXT),
        ("pixmig_cl", f"{getattr(pixmig_cl, '__version__', '?')} "
                      f"({Path(pixmig_cl.__file__).resolve().parent})"),
    ] + ([("checkout", state)] if (state := checkout_state(pixmig_cl)) else [])


def print_system_info(info, markdown: bool) -> None:
    for label, value in info:
        print(f"- {label}: {value}" if markdown else f"{label + ':':19s}{value}")


# -------------------------------------------------------------------- tables

def fmt(value, digits: int = 3) -> str:
    """A table cell: floats with `digits` significant decimals, NaN as 'n/a'."""
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    value = float(value)
    if np.isnan(value):
        return "n/a"
    if np.isinf(value):
        return "inf" if value > 0 else "-inf"
    return f"{value:.{digits}f}"


def format_table(headers, rows, markdown: bool = False) -> str:
    cells = [[str(h) for h in headers]] + [[str(c) for c in row] for row in rows]
    if markdown:
        lines = ["| " + " | ".join(cells[0]) + " |",
                 "|" + "|".join("---" if i == 0 else "---:" for i in range(len(headers))) + "|"]
        lines += ["| " + " | ".join(row) + " |" for row in cells[1:]]
        return "\n".join(lines)
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    def line(row):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(row, widths)))
    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(cells[0]), rule] + [line(row) for row in cells[1:]])


def print_title(title: str, markdown: bool) -> None:
    print(f"\n### {title}\n" if markdown else f"\n== {title}")


# -------------------------------------------------------------------- timing

def timed(function, *args, **kwargs):
    """(seconds, result) of one call, by the monotonic high-resolution clock."""
    start = time.perf_counter()
    result = function(*args, **kwargs)
    return time.perf_counter() - start, result


# -------------------------------------------------------------------- images

def to_uint8(image: np.ndarray) -> np.ndarray:
    return np.clip(np.round(np.asarray(image, np.float64) * 255), 0, 255).astype(np.uint8)


def as_unit_float(image: np.ndarray) -> np.ndarray:
    """Float64 in 0-1 from uint8/uint16/float."""
    image = np.asarray(image)
    if image.dtype == np.uint8:
        return image.astype(np.float64) / 255
    if image.dtype == np.uint16:
        return image.astype(np.float64) / 65535
    return image.astype(np.float64)


def bench_photo(size: int = 512) -> np.ndarray:
    """skimage's astronaut, anti-aliased resize to size x size, uint8 RGB."""
    from skimage import data, transform

    image = transform.resize(data.astronaut(), (size, size), anti_aliasing=True,
                             preserve_range=False)
    return to_uint8(image)


PHOTOS = ("astronaut", "chelsea", "coffee")


def photo(name: str, scale: int, max_side: int | None = None) -> np.ndarray:
    """A skimage photograph as float 0-1, centre-cropped to a multiple of `scale`
    (and to at most `max_side` pixels a side)."""
    from skimage import data

    image = as_unit_float(getattr(data, name)())
    rows, cols = image.shape[:2]
    if max_side:
        rows, cols = min(rows, max_side), min(cols, max_side)
    rows, cols = rows - rows % scale, cols - cols % scale
    top = (image.shape[0] - rows) // 2
    left = (image.shape[1] - cols) // 2
    return image[top:top + rows, left:left + cols]


def area_downsample(image: np.ndarray, scale: int) -> np.ndarray:
    """Block mean over scale x scale (the image's sides must be multiples)."""
    from skimage.transform import downscale_local_mean

    factors = (scale, scale) + (1,) * (image.ndim - 2)
    return downscale_local_mean(np.asarray(image, np.float64), factors)


def luminance(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image, np.float64)
    return image if image.ndim == 2 else image[..., :3].mean(axis=2)


# ----------------------------------------------------------------- metrics

def psnr(result, reference, data_range: float = 1.0) -> float:
    """10 log10(range^2 / MSE); inf when equal up to float rounding (MSE < 1e-12)."""
    result = np.asarray(result, np.float64)
    reference = np.asarray(reference, np.float64)
    finite = np.isfinite(result)
    if not finite.all():
        return float("nan")
    mse = float(np.mean((result - reference) ** 2))
    return float("inf") if mse < 1e-12 else 10 * np.log10(data_range ** 2 / mse)


def gradient_magnitude(image) -> np.ndarray:
    """|grad| of the luminance by central differences, per output pixel."""
    gy, gx = np.gradient(luminance(image))
    return np.hypot(gx, gy)


def gradient_percentile_ratio(result, reference, percentile: float) -> float:
    ours = np.percentile(gradient_magnitude(result), percentile)
    truth = np.percentile(gradient_magnitude(reference), percentile)
    return float(ours / truth) if truth > 0 else float("nan")


def overshoot_fraction(result, low: float, high: float, tolerance: float = 1e-3) -> float:
    """Fraction of finite pixels outside [low - tol, high + tol]."""
    result = np.asarray(result, np.float64)
    finite = result[np.isfinite(result)]
    if finite.size == 0:
        return float("nan")
    return float(np.mean((finite < low - tolerance) | (finite > high + tolerance)))


def binned_profile(distance, values, low, high, bin_width: float = 0.25):
    """Mean of `values` in bins of `distance` over [low, high); empty bins dropped.

    Returns (bin centres, means)."""
    distance = np.asarray(distance, np.float64).ravel()
    values = np.asarray(values, np.float64).ravel()
    keep = (distance >= low) & (distance < high) & np.isfinite(values)
    edges = np.arange(low, high + bin_width / 2, bin_width)
    index = np.clip(np.digitize(distance[keep], edges) - 1, 0, len(edges) - 2)
    sums = np.bincount(index, values[keep], minlength=len(edges) - 1)
    counts = np.bincount(index, minlength=len(edges) - 1)
    centres = (edges[:-1] + edges[1:]) / 2
    filled = counts > 0
    return centres[filled], sums[filled] / counts[filled]


def _crossing(x, p, i, level):
    """Where p crosses `level` between samples i and i+1 (linear)."""
    p0, p1 = p[i], p[i + 1]
    if p1 == p0:
        return (x[i] + x[i + 1]) / 2
    return x[i] + (level - p0) / (p1 - p0) * (x[i + 1] - x[i])


def edge_crossings(x, p, expected: float):
    """10/50/90 % crossings of a profile p rising from 0 (at small x) to 1.

    r50 is the 0.5 crossing closest to `expected`; r10 the first 0.1 crossing
    met walking inwards from it, r90 the first 0.9 crossing walking outwards.
    Returns (r10, r50, r90), NaN where a crossing is missing.
    """
    nan = float("nan")
    if len(x) < 2:
        return nan, nan, nan
    above = p >= 0.5
    candidates = np.nonzero(above[:-1] != above[1:])[0]
    if candidates.size == 0:
        return nan, nan, nan
    r50s = np.array([_crossing(x, p, i, 0.5) for i in candidates])
    best = int(np.argmin(np.abs(r50s - expected)))
    i50, r50 = int(candidates[best]), float(r50s[best])
    r10 = nan
    for i in range(i50, -1, -1):                 # inwards: p falls below 0.1
        if p[i] < 0.1 <= p[i + 1]:
            r10 = float(_crossing(x, p, i, 0.1))
            break
    r90 = nan
    for i in range(i50, len(x) - 1):             # outwards: p rises above 0.9
        if p[i] < 0.9 <= p[i + 1]:
            r90 = float(_crossing(x, p, i, 0.9))
            break
    return r10, r50, r90


def contour_points(image, level: float) -> np.ndarray:
    """All `level` iso-contour points as continuous (y, x), shape (n, 2)."""
    from skimage.measure import find_contours

    image = np.asarray(image, np.float64)
    if not np.isfinite(image).all():
        image = np.nan_to_num(image, nan=level)
    contours = find_contours(image, level)
    if not contours:
        return np.zeros((0, 2))
    return np.concatenate(contours) + 0.5


# ------------------------------------------------------- synthetic scenes

BACKGROUND, FOREGROUND = 0.8, 0.2       # bright background, dark shapes


def render(field, size: int, supersample: int = 8) -> np.ndarray:
    """Box-filtered rendering of `field(y, x)` onto size x size pixels.

    `field` maps continuous coordinates (arrays) to intensities; each output
    pixel is the mean of supersample**2 evenly spread point samples."""
    centres = np.arange(size, dtype=np.float64)
    accumulator = np.zeros((size, size))
    for a in range(supersample):
        y = (centres + (a + 0.5) / supersample)[:, None]
        for b in range(supersample):
            x = (centres + (b + 0.5) / supersample)[None, :]
            accumulator += field(np.broadcast_to(y, (size, size)),
                                 np.broadcast_to(x, (size, size)))
    return (accumulator / supersample ** 2).astype(np.float32)


def pixel_centres(size: int):
    c = np.arange(size, dtype=np.float64) + 0.5
    return np.broadcast_to(c[:, None], (size, size)), np.broadcast_to(c[None, :], (size, size))


@dataclass
class Scene:
    """A synthetic scene at output size `size` = input size * `scale`."""
    name: str
    kind: str
    scale: int
    size: int
    truth: np.ndarray                  # float32, size x size
    geometry: dict

    @property
    def input(self) -> np.ndarray:
        return area_downsample(self.truth, self.scale).astype(np.float32)


def disk_scene(input_size: int, scale: int, supersample: int = 8) -> Scene:
    size = input_size * scale
    cy, cx = (input_size / 2 + 0.37) * scale, (input_size / 2 - 0.21) * scale
    radius = 0.3 * size

    def field(y, x):
        return np.where(np.hypot(y - cy, x - cx) < radius, FOREGROUND, BACKGROUND)

    return Scene("disk", "disk", scale, size, render(field, size, supersample),
                 dict(centre=(cy, cx), radius=radius))


def _square_frame(angle_deg: float):
    theta = np.deg2rad(angle_deg)
    normals, tangents = [], []
    for k in range(4):
        a = theta + k * np.pi / 2
        normals.append((np.sin(a), np.cos(a)))        # (y, x)
        tangents.append((np.cos(a), -np.sin(a)))
    return np.array(normals), np.array(tangents)


def square_distances(y, x, geometry):
    """Per-side signed distances (outside > 0) and along-side coordinates,
    each of shape (4,) + y.shape."""
    cy, cx = geometry["centre"]
    normals, tangents = _square_frame(geometry["angle"])
    dy, dx = np.asarray(y) - cy, np.asarray(x) - cx
    signed = np.stack([n[0] * dy + n[1] * dx - geometry["half_side"] for n in normals])
    along = np.stack([t[0] * dy + t[1] * dx for t in tangents])
    return signed, along


def square_scene(input_size: int, scale: int, angle: float = 20.0,
                 supersample: int = 8) -> Scene:
    size = input_size * scale
    geometry = dict(centre=((input_size / 2 + 0.13) * scale, (input_size / 2 - 0.29) * scale),
                    half_side=0.25 * size, angle=angle)

    def field(y, x):
        signed, _ = square_distances(y, x, geometry)
        return np.where(signed.max(axis=0) < 0, FOREGROUND, BACKGROUND)

    return Scene(f"square rotated {angle:g} deg", "square", scale, size,
                 render(field, size, supersample), geometry)


def line_frame(y, x, geometry):
    """(perpendicular signed distance, along-line coordinate) of points."""
    cy, cx = geometry["centre"]
    a = np.deg2rad(geometry["angle"])
    dy, dx = np.asarray(y) - cy, np.asarray(x) - cx
    # direction (y, x) = (-sin a, cos a): rising to the right by `angle`
    return dy * np.cos(a) + dx * np.sin(a), -dy * np.sin(a) + dx * np.cos(a)


def line_scene(input_size: int, scale: int, angle: float = 10.0,
               supersample: int = 8) -> Scene:
    size = input_size * scale
    geometry = dict(centre=(size / 2 + 0.31 * scale, size / 2), width=float(scale), angle=angle)

    def field(y, x):
        across, _ = line_frame(y, x, geometry)
        return np.where(np.abs(across) < geometry["width"] / 2, FOREGROUND, BACKGROUND)

    return Scene(f"line 1 input px wide, rotated {angle:g} deg", "line", scale, size,
                 render(field, size, supersample), geometry)


# (centre y, centre x, sigma, amplitude), lengths as fractions of the size
_GAUSSIANS = ((0.30, 0.35, 0.18, 0.60), (0.70, 0.60, 0.22, -0.50), (0.45, 0.80, 0.15, 0.40),
              (0.80, 0.20, 0.20, 0.35), (0.20, 0.75, 0.25, -0.30))


def smooth_scene(input_size: int, scale: int, supersample: int = 2) -> Scene:
    size = input_size * scale

    def field(y, x):
        total = np.full(np.shape(y), 0.5)
        for cy, cx, sigma, amplitude in _GAUSSIANS:
            total = total + amplitude * np.exp(
                -((y - cy * size) ** 2 + (x - cx * size) ** 2) / (2 * (sigma * size) ** 2))
        return total

    truth = render(field, size, supersample).astype(np.float64)
    truth = 0.15 + 0.7 * (truth - truth.min()) / (truth.max() - truth.min())
    return Scene("smooth field (sum of wide Gaussians)", "smooth", scale, size,
                 truth.astype(np.float32), {})


def make_scenes(input_size: int, scale: int) -> list[Scene]:
    return [disk_scene(input_size, scale), square_scene(input_size, scale),
            line_scene(input_size, scale), smooth_scene(input_size, scale)]


# ----------------------------------------------------- per-scene metrics

def normal_widths(image, centre, radius: float, reach: float, count: int = 1024,
                  step: float = 0.05) -> np.ndarray:
    """10-90 % width of each of `count` profiles along the disk's normals.

    Each profile is sampled every `step` px from radius - reach to radius +
    reach, bilinearly between pixel centres, and normalised from FOREGROUND
    (0) to BACKGROUND (1); NaN where a crossing is missing.  Unlike the pooled
    radial profile, a stretch of the edge that is soft shows here, and the
    truth reads as the issue's "1.4" (1.36 px: a one-pixel box-filtered step,
    sampled bilinearly), not 0.84.
    """
    from scipy.ndimage import map_coordinates

    cy, cx = centre
    angles = (np.arange(count) + 0.5) * 2 * np.pi / count
    offsets = np.arange(-reach, reach + step / 2, step)
    r = radius + offsets
    y = cy + np.sin(angles)[:, None] * r[None, :] - 0.5   # pixel i's centre is at i + 0.5
    x = cx + np.cos(angles)[:, None] * r[None, :] - 0.5
    values = map_coordinates(np.asarray(image, np.float64), [y.ravel(), x.ravel()], order=1,
                             mode="nearest").reshape(count, len(r))
    profiles = (values - FOREGROUND) / (BACKGROUND - FOREGROUND)
    widths = np.empty(count)
    for k, profile in enumerate(profiles):
        r10, _, r90 = edge_crossings(r, profile, radius)
        widths[k] = r90 - r10
    return widths


def disk_metrics(image, scene: Scene) -> dict:
    """Radial 10-90 % width (pooled over the whole circle, and the median and
    90th percentile of per-normal widths), r50 - R, and the 50 % contour's
    radial RMS error."""
    image = np.asarray(image, np.float64)
    cy, cx = scene.geometry["centre"]
    radius, scale = scene.geometry["radius"], scene.scale
    y, x = pixel_centres(scene.size)
    r = np.hypot(y - cy, x - cx)
    centres, means = binned_profile(r, image, radius - 4 * scale, radius + 4 * scale)
    profile = (means - FOREGROUND) / (BACKGROUND - FOREGROUND)
    r10, r50, r90 = edge_crossings(centres, profile, radius)
    points = contour_points(image, (FOREGROUND + BACKGROUND) / 2)
    contour_rms = float("nan")
    if len(points):
        radial = np.hypot(points[:, 0] - cy, points[:, 1] - cx) - radius
        radial = radial[np.abs(radial) < 4 * scale]       # the disk's own contour
        if radial.size:
            contour_rms = float(np.sqrt(np.mean(radial ** 2)))
    # A missing crossing is an edge that never reaches 10 or 90 % within 4 U:
    # the widest of all, for the median as for the 90th percentile ("higher":
    # a sample, not an interpolation, which inf would make NaN).
    widths = normal_widths(image, (cy, cx), radius, 4 * scale)
    widths = np.where(np.isfinite(widths), widths, np.inf)
    median = float(np.percentile(widths, 50, method="higher"))
    p90 = float(np.percentile(widths, 90, method="higher"))
    return dict(width=r90 - r10, displacement=r50 - radius, contour_rms=contour_rms,
                width_median=median, width_p90=p90)


def square_metrics(image, scene: Scene, corner_keep: float = 0.75) -> dict:
    """Edge width and displacement from the signed-distance profile, and the
    50 % contour's RMS deviation from each true side, all away from corners
    (|along-side coordinate| <= corner_keep * half side)."""
    image = np.asarray(image, np.float64)
    geometry, scale = scene.geometry, scene.scale
    half = geometry["half_side"]
    y, x = pixel_centres(scene.size)
    signed, along = square_distances(y, x, geometry)
    side = signed.argmax(axis=0)
    distance = np.take_along_axis(signed, side[None], 0)[0]
    position = np.take_along_axis(along, side[None], 0)[0]
    usable = np.abs(position) <= corner_keep * half
    centres, means = binned_profile(distance[usable], image[usable], -4 * scale, 4 * scale)
    profile = (means - FOREGROUND) / (BACKGROUND - FOREGROUND)
    r10, r50, r90 = edge_crossings(centres, profile, 0.0)

    points = contour_points(image, (FOREGROUND + BACKGROUND) / 2)
    per_side, wobble = [], []
    if len(points):
        signed_p, along_p = square_distances(points[:, 0], points[:, 1], geometry)
        side_p = signed_p.argmax(axis=0)
        d_p = signed_p[side_p, np.arange(len(points))]
        t_p = along_p[side_p, np.arange(len(points))]
        keep = (np.abs(t_p) <= corner_keep * half) & (np.abs(d_p) < 4 * scale)
        for k in range(4):
            sel = keep & (side_p == k)
            if sel.sum() < 3:
                per_side.append(float("nan"))
                wobble.append(float("nan"))
                continue
            d, t = d_p[sel], t_p[sel]
            per_side.append(float(np.sqrt(np.mean(d ** 2))))
            fit = np.polyval(np.polyfit(t, d, 1), t)      # remove offset and tilt
            wobble.append(float(np.sqrt(np.mean((d - fit) ** 2))))
    else:
        per_side = wobble = [float("nan")] * 4
    return dict(width=r90 - r10, displacement=r50, straight_sides=per_side,
                wobble=float(np.mean(wobble)))


def line_metrics(image, scene: Scene, length_keep: float = 0.35) -> dict:
    """Peak contrast (normalised darkness at the line minus the local
    background level), FWHM and centre offset of the cross-line profile,
    over |along| <= length_keep * size."""
    image = np.asarray(image, np.float64)
    scale = scene.scale
    y, x = pixel_centres(scene.size)
    across, along = line_frame(y, x, scene.geometry)
    usable = np.abs(along) <= length_keep * scene.size
    centres, means = binned_profile(across[usable], image[usable], -4 * scale, 4 * scale)
    p = (BACKGROUND - means) / (BACKGROUND - FOREGROUND)      # 1 on the line, 0 off
    nan = float("nan")
    if len(p) < 3:
        return dict(contrast=nan, fwhm=nan, offset=nan)
    core = np.abs(centres) <= scale
    outer = np.abs(centres) >= 2 * scale
    base = float(p[outer].mean())
    peak_index = int(np.nonzero(core)[0][np.argmax(p[core])])
    peak = float(p[peak_index])
    contrast = peak - base
    half = base + contrast / 2
    left = right = nan
    for i in range(peak_index, 0, -1):
        if p[i - 1] < half <= p[i]:
            left = float(_crossing(centres, p, i - 1, half))
            break
    for i in range(peak_index, len(p) - 1):
        if p[i] >= half > p[i + 1]:
            right = float(_crossing(centres, p, i, half))
            break
    return dict(contrast=contrast, fwhm=right - left, offset=(left + right) / 2)
