"""Public upsampling API: image -> device buffers -> kernels -> image."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, fields, replace
from typing import NamedTuple

import numpy as np

from . import stages
from .checks import (FLOAT_PARAMETER_LIMIT, ParameterError, _finite, _is_number, check_bool,
                     check_callback, check_float, check_int, unknown_names, warn_caller)
from .runtime import check_device_spec, get_runtime

METHODS = ("migrate", "roundup", "geodesic", "bicubic", "bilinear", "nearest")
MAX_SCALE = 32


@dataclass(frozen=True)
class MigrateParams:
    """Parameters of pixel migration (thesis ch. 4); lengths in output pixels.

    The defaults follow the author's published experimental code where it
    differs from the thesis text (it is stable); ``PRESETS["thesis"]`` holds
    the thesis's own values.  ``tether_radius`` and ``max_offset`` are in
    units of the scale U.  Any field can be given to `upsample` or
    `migrate_lattice` as a keyword, or to the CLI as ``--param NAME=VALUE``;
    docs/DESIGN.md explains the stages they belong to.

    Attributes
    ----------
    iterations, time_step, max_step : int, float, float
        Relaxation steps, the semi-implicit Euler step, and the most a node
        moves in one step (px, > 0; the thesis preset sets no limit).
    rank_top, rank_mid, rest_min, min_strength : float
        The rank thresholds of Table 4.1 (rank <= rank_top: rest length
        rest_min, in output px; up to rank_mid a ramp to U), and an absolute
        strength below which a spring is weak whatever its rank (0 = off).
    stiffness, stiffness_weak, damping, damping_weak, angular : float
        K and mu of strong and weak springs, and alpha of the angular springs.
    tether_radius, tether, max_offset, pinned : float, float, float, int
        The pull home past tether_radius * U, the hard limit max_offset * U,
        and how many border rings of nodes stay put.
    mass_from_springs, spring_magnitude, angular_along_gradient : bool
        Node mass from its springs; the thesis's literal Eq. 4.3 and Eq. 4.6
        (on in the thesis preset).
    edge_floor, edge_peak, edge_reach : float, float, int
        The honest edge election: contrast floor (0-1), peak ratio, and the
        reach of an elected spring (0 and 0: the rank alone).
    anchor, anchor_gap : float
        Sub-pixel edge anchors: stiffness at 8x (0 = off) and the gap either
        side of the edge line, px.
    backproject, backproject_scale, backproject_slack : int, int, float
        Output-level back-projection: Jacobi steps (0 = off), the estimate's
        scale, and the clamp's widening of each pixel's 3x3 range.
    backproject_focus, backproject_focus_floor : bool, float
        Weighting the correction by the output's gradient, and its floor.
    fidelity, fidelity_scale, fidelity_gain : int, int, float
        Lattice-level colour feedback (0 = off, the default).
    home_pull, free_radius, free_contrast, free_coherence_low, free_coherence_high : float
        (free_radius an int) The pull home away from strong coherent edges (0 = off) and the
        window, contrast and coherence ramp that free a node.
    noise, noise_floor, noise_shrink : float or "auto", float, float
        The input's noise sigma (0-1; "auto" reads it, 0 = exact), and how
        much it raises the election's floor and shrinks the
        back-projection's target.
    """
    iterations: int = 50
    min_strength: float = 0.0
    rank_top: float = 0.15
    rank_mid: float = 0.6
    rest_min: float = 0.1
    stiffness: float = 1.0
    stiffness_weak: float = 0.3
    damping: float = 1.0
    damping_weak: float = 0.3
    angular: float = 0.1
    time_step: float = 0.5
    max_step: float = 1.0
    tether_radius: float = 2.0
    tether: float = 0.3
    max_offset: float = 3.0
    pinned: int = 2
    mass_from_springs: bool = False
    # M(s) as the gradient magnitude, Eq. 4.3 literally, instead of the gradient
    # component along the spring (docs/DESIGN.md: springs along an edge then
    # collapse too).  On in the thesis preset.
    spring_magnitude: bool = False
    # The angular force of Eq. 4.6 as written: along the gradient direction, on
    # every spring, instead of a turning pair on the springs within 45 degrees of
    # the edge tangent only.  On in the thesis preset.
    angular_along_gradient: bool = False
    # Honest edge election (issue 6, kernels/election.cl): a spring is elected
    # where the colour step across it is at least `edge_floor` (0-1 units) and
    # at least `edge_peak` times the steps two nodes before and after it; a
    # spring with no elected spring within `edge_reach` nodes is weak whatever
    # its rank.  edge_floor = edge_peak = 0 turns the election off (the rank alone).
    edge_floor: float = 0.02
    edge_peak: float = 3.0
    edge_reach: int = 1
    # Fidelity feedback (issue 6, kernels/fidelity.cl): node colours corrected
    # `fidelity` times so the output area-downsamples back to the input,
    # estimated on the lattice interpolated at scale min(U, fidelity_scale).
    # Off by default since the output-level back-projection below does it
    # better (2 rounds before).
    fidelity: int = 0
    fidelity_scale: int = 2
    fidelity_gain: float = 1.0
    # Sub-pixel edge placement (issue 6, kernels/subpixel.cl): the ends of every
    # elected spring are pulled, with stiffness `anchor` at 8x (times U / 8:
    # the springs' forces grow with U, the pull's distance does not), onto the edge line
    # through the crossing its input pixels' fractions imply, `anchor_gap` output
    # px either side.  0 = off.  Needs the election (edge_floor or edge_peak > 0).
    anchor: float = 3.0
    anchor_gap: float = 0.05
    # Output-level back-projection (issue 6, kernels/backproject.cl): a residual
    # solved in `backproject` Jacobi steps from the output's block means
    # (estimated on the lattice at scale min(U, backproject_scale)) is
    # upsampled bilinearly onto the output, clamped to each pixel's 3x3 input
    # range widened by `backproject_slack` of its width.  0 = off.  With
    # `backproject_focus`, each pixel's share of the residual is weighted by the
    # plain output's gradient there, (g + floor) / (G + floor), G the bilinear
    # sample of g's block means (both on the estimate's plane, floor
    # `backproject_focus_floor` per input pixel), and the residual solved for
    # that weighting: the correction lands on the edges, not in blobs on their
    # flat side.
    backproject: int = 6
    backproject_scale: int = 4
    backproject_slack: float = 0.1
    backproject_focus: bool = True
    backproject_focus_floor: float = 0.012
    # Home pull (issue 6, kernels/freedom.cl): every node is pulled towards home
    # with stiffness home_pull * (1 - freedom), freedom = min(1, range /
    # free_contrast) * ramp(coherence; free_coherence_low, free_coherence_high)
    # over its (2 free_radius + 1)^2 input window.  Nodes move freely only near
    # strong coherent edges; texture and shading stay in place.  0 = off.
    home_pull: float = 1.0
    free_radius: int = 3
    free_contrast: float = 0.5
    free_coherence_low: float = 0.3
    free_coherence_high: float = 0.7
    # The input's noise (docs/DESIGN.md, "Noise"): its standard deviation in
    # 0-1 units, or "auto" to read it from the image (`estimate_noise`).  The
    # election's floor is at least `noise_floor` times it, and the
    # back-projection leaves alone a block-mean difference within
    # `noise_shrink` times it (soft threshold), so grain is neither elected
    # as edges nor sharpened into blotches.  0 = the input is exact.
    noise: float | str = "auto"
    noise_floor: float = 4.0
    noise_shrink: float = 1.0

    def check(self) -> "MigrateParams":
        """A copy with every field checked and typed; ParameterError names a bad one."""
        params = replace(self, **{name: check_migrate_field(name, getattr(self, name))
                                  for name in _FIELD_RANGES})
        if params.rank_top > params.rank_mid:
            raise ParameterError(f"rank_top must not exceed rank_mid, got {params.rank_top:g} "
                                 f"and {params.rank_mid:g}")
        if params.noise not in ("auto", 0.0) and not noise_used(params):
            raise ParameterError("noise acts on the edge election (with noise_floor > 0) and "
                                 "the back-projection (with noise_shrink > 0), and these "
                                 "settings use neither (the thesis preset, or those at 0): "
                                 "leave noise out")
        if params.free_coherence_low >= params.free_coherence_high:
            raise ParameterError("free_coherence_low must be below free_coherence_high, got "
                                 f"{params.free_coherence_low:g} and {params.free_coherence_high:g}")
        return params

    def search_rings(self) -> int:
        # A node strays at most max_offset*U from home, so the quad holding a
        # pixel lies within ceil(max_offset) + 1 cells of its rest cell.
        return int(np.ceil(self.max_offset)) + 1


def check_migrate_field(name: str, value):
    """One `MigrateParams` field checked and typed alone (its own range; the
    relations between fields are `MigrateParams.check`'s)."""
    if name == "noise":
        return check_noise(value)
    kind, low, high, above = _FIELD_RANGES[name]
    if kind is bool:
        return check_bool(name, value)
    if kind is int:
        return check_int(name, value, low=low, high=high)
    return check_float(name, value, low=low, high=high, above=above)


def check_noise(value):
    """"auto", or a standard deviation in 0-1 units (a number, or its text as
    `--param noise=0.01` gives it)."""
    shown = value
    if isinstance(value, str):
        if value.strip().lower() == "auto":
            return "auto"
        try:
            value = float(value)
        except ValueError:
            value = None
    if not (_is_number(value) and _finite(value)) or not 0 <= value <= 1:
        raise ParameterError(f"noise must be 'auto' or a standard deviation in 0-1 units "
                             f"(2 levels of 255 = 0.008), got {shown!r}")
    return abs(float(value))  # -0.0 is 0


def noise_used(settings: MigrateParams) -> bool:
    """Whether anything reads the noise level: the election or the back-projection."""
    return ((settings.edge_floor > 0 or settings.edge_peak > 0) and settings.noise_floor > 0
            or settings.backproject > 0 and settings.noise_shrink > 0)


def resolve_noise(settings: MigrateParams, colour: np.ndarray, scale: int) -> MigrateParams:
    """`settings` with noise="auto" replaced by the level read from `colour`
    (float (rows, cols, channels), alpha last with 2 or 4 channels): the
    whole image's, so strips and tiles of one picture share it.  At U = 1 it
    is 0: no new pixel can sharpen the grain, and the output is the input."""
    if settings.noise != "auto":
        return settings
    from .noise import noise_sigma

    read = scale > 1 and noise_used(settings)
    return replace(settings, noise=noise_sigma(colour, has_alpha(colour.shape[2]))
                   if read else 0.0)


def effective_edge_floor(settings: MigrateParams) -> float:
    """The election's colour-step floor: `edge_floor`, raised to `noise_floor`
    times the input's noise (`settings.noise` resolved)."""
    if settings.noise == "auto":
        raise ValueError("noise='auto' is read from the host image: resolve_noise first")
    return max(settings.edge_floor, settings.noise_floor * float(settings.noise))


#: Input px a node may stray from home; the interpolation searches
#: (ceil(max_offset) + 1)^2 cells around each pixel, so it bounds the cost.
MAX_OFFSET = 16.0
# field: (type, low, high, strictly above); None = unbounded.  noise is
# check_noise's ("auto" or a number), listed so that check() checks it.
_FIELD_RANGES = dict(
    iterations=(int, 0, None, None), min_strength=(float, 0, None, None),
    rank_top=(float, 0, 1, None), rank_mid=(float, 0, 1, None),
    rest_min=(float, 0, None, None), stiffness=(float, 0, None, None),
    stiffness_weak=(float, 0, None, None), damping=(float, 0, None, None),
    damping_weak=(float, 0, None, None), angular=(float, 0, None, None),
    time_step=(float, None, None, 0), max_step=(float, None, None, 0),
    tether_radius=(float, 0, None, None), tether=(float, 0, None, None),
    max_offset=(float, None, MAX_OFFSET, 0), pinned=(int, 0, None, None),
    mass_from_springs=(bool, None, None, None), spring_magnitude=(bool, None, None, None),
    angular_along_gradient=(bool, None, None, None),
    edge_floor=(float, 0, None, None), edge_peak=(float, 0, None, None),
    edge_reach=(int, 0, 4, None),
    fidelity=(int, 0, None, None), fidelity_scale=(int, 1, MAX_SCALE, None),
    fidelity_gain=(float, 0, None, None),
    anchor=(float, 0, None, None), anchor_gap=(float, 0, None, None),
    backproject=(int, 0, None, None), backproject_scale=(int, 1, MAX_SCALE, None),
    backproject_slack=(float, 0, None, None), backproject_focus=(bool, None, None, None),
    backproject_focus_floor=(float, None, None, 0),
    home_pull=(float, 0, None, None), free_radius=(int, 0, 8, None),
    free_contrast=(float, None, None, 0),
    free_coherence_low=(float, 0, 1, None), free_coherence_high=(float, 0, 1, None),
    noise=(str, None, None, None), noise_floor=(float, 0, None, None),
    noise_shrink=(float, 0, None, None),
)

PRESETS = {
    "default": MigrateParams(),
    # Thesis §4.2.3's parameters and Eq. 4.3 / 4.6 as written: no step limit,
    # tether or pinned rings, and none of issue 6's additions (edge election,
    # fidelity feedback, sub-pixel anchors, output-level back-projection, home pull).
    # max_step at the largest a parameter may be: no step of a lattice clamped to
    # MAX_OFFSET comes near it, so it limits nothing (it was 1e30).
    "thesis": MigrateParams(rank_top=0.2, rank_mid=0.5, max_step=FLOAT_PARAMETER_LIMIT,
                            tether=0.0, pinned=0, edge_floor=0.0, edge_peak=0.0, fidelity=0,
                            anchor=0.0, backproject=0, home_pull=0.0, noise=0.0,
                            spring_magnitude=True, angular_along_gradient=True),
}


def parse_migrate_param(text: str, base: MigrateParams | None = None) -> tuple[str, object]:
    """'key=value' -> (key, value typed like `base`'s field); ValueError says how to fix it."""
    base = PRESETS["default"] if base is None else base
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key:
        raise ValueError(f"a migrate parameter is key=value, e.g. home_pull=0; got {text!r}")
    if not hasattr(base, key):
        raise ValueError(unknown_names("migrate parameter", [key], vars(base)))
    default = getattr(base, key)
    if key == "noise":  # "auto" or a number, whatever the preset holds
        return key, raw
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
        kind = {"int": "an integer", "float": "a number", "bool": "true or false"}.get(
            type(default).__name__, type(default).__name__)
        raise ValueError(f"migrate parameter {key}: {raw!r} is not {kind}") from None
    return key, value


#: `upsample`'s own keywords, offered where a parameter name is close to one.
UPSAMPLE_OPTIONS = ("method", "preset", "device", "progress", "tile")
# The stylized filters' options (upsample(method=...), roundup, geodesic).
FILTER_OPTIONS = {"roundup": frozenset({"mask", "region", "alpha", "passes", "cross",
                                        "prefilter", "edge_penalty"}),
                  "geodesic": frozenset({"mask", "gamma", "cross"})}


def elsewhere(unknown, others, method: str = "migrate") -> str:
    """Where names unknown to `method` do belong, as advice ("" if nowhere known)."""
    hints = []
    migrate_fields = {f.name for f in fields(MigrateParams)}
    for name in sorted(unknown):
        methods = [m for m, names in FILTER_OPTIONS.items() if name in names and m != method]
        if method != "migrate" and name in migrate_fields:
            hints.append(f"{name} is a parameter of upsample(method='migrate')")
        elif methods:
            hints.append(f"{name} is an option of upsample(method="
                         f"{' or '.join(map(repr, methods))})")
    if method == "migrate" and "method" in unknown and "method" not in others:
        hints.append("this function is pixel migration only: leave method out")
    return "; " + "; ".join(hints) if hints else ""


def _params(preset: str | None, overrides: dict, others=UPSAMPLE_OPTIONS) -> MigrateParams:
    if preset is None:
        preset = "default"
    if isinstance(preset, MigrateParams):  # a natural guess: say how to pass one
        raise ParameterError("preset takes a name, one of " + ", ".join(PRESETS) + "; to use "
                             "a MigrateParams, pass its fields: upsample(image, scale, "
                             "**dataclasses.asdict(params))")
    if not isinstance(preset, str) or preset not in PRESETS:
        raise ParameterError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    base = PRESETS[preset]
    known = set(asdict(base))
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ParameterError(unknown_names("migrate parameter", unknown, known, others=others,
                                           advice=elsewhere(unknown, others)))
    return replace(base, **{k: v for k, v in overrides.items() if v is not None}).check()


def _as_float_image(image, name: str = "image") -> tuple[np.ndarray, np.dtype, bool]:
    """Normalise to float32 (rows, cols, channels) in 0-1 (integers) or as is (floats);
    `name` is the argument's, for the messages."""
    if isinstance(image, np.ma.MaskedArray):
        raise ValueError("masked arrays are not supported: fill the masked pixels first "
                         "(image.filled(value)) or pass the mask as an alpha channel")
    if isinstance(image, (str, bytes, os.PathLike)):
        raise ValueError(f"{name} must be an array of pixels, got the path {image!r}; read "
                         f"the file first, e.g. pixmig_cl.imagefile.read_image(path)")
    image = np.asarray(image)
    if image.ndim not in (2, 3) or (image.ndim == 3 and not 1 <= image.shape[2] <= 4):
        # (3, rows, cols), as torch and some readers give it: say how to turn it.
        first = image.ndim == 3 and 1 <= image.shape[0] <= 4 < image.shape[2]
        raise ValueError(f"{name} must have shape (rows, cols) or (rows, cols, 1-4 channels); "
                         f"got {image.shape}"
                         + ("; for channels first, pass numpy.moveaxis(image, 0, -1)"
                            if first else ""))
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"{name} is empty: shape {image.shape}")
    dtype = image.dtype  # the result's; the work is on native byte order
    if not dtype.isnative:
        image = image.astype(dtype.newbyteorder("="))
    if image.dtype == np.uint8:
        data = image.astype(np.float32) / np.float32(255)
    elif image.dtype == np.uint16:
        data = image.astype(np.float32) / np.float32(65535)
    elif image.dtype == np.bool_:
        data = image.astype(np.float32)
    elif np.issubdtype(image.dtype, np.floating):
        with np.errstate(over="ignore"):  # float64 beyond float32's range: told apart below
            data = image.astype(np.float32)
        if not np.isfinite(data).all():  # one pass over float32; the rest only on failure
            bad = np.count_nonzero(~np.isfinite(image))
            if bad:
                raise ValueError(f"{name} holds {bad} NaN or infinite values; replace them "
                                 f"first (e.g. numpy.nan_to_num)")
            largest = max(abs(float(np.min(image))), abs(float(np.max(image))))
            raise ValueError(f"{name} holds values up to {largest:.3g}, beyond float32's "
                             f"{np.finfo(np.float32).max:.3g}; scale it into [0, 1] first")
        _warn_if_integer_scaled(data, name)
    else:
        raise ValueError(f"unsupported {name} dtype {dtype}; use uint8, uint16, bool or float: "
                         f"convert it first, e.g. {name}.astype(numpy.uint16) for values "
                         f"0-65535, or a float scaled into [0, 1]")
    grey = data.ndim == 2
    if grey:
        data = data[:, :, None]
    return np.ascontiguousarray(data), dtype, grey


#: A float picture whose median is above this is taken for 0-255 or 0-65535 data.
_SCALED_MEDIAN = 4.0


class ScaledFloatWarning(UserWarning):
    """A float picture that looks like 8- or 16-bit data: floats are taken as 0-1."""


def _warn_if_integer_scaled(data: np.ndarray, name: str):
    """Floats are 0-1; whole numbers from 16 up to 255 or 65535 are 8- or 16-bit data,
    and so is a picture whose median is above `_SCALED_MEDIAN`, whole or not (skimage's
    ``resize(..., preserve_range=True)``; a cubic zoom overshoots below 0 and past 255).

    Outputs are then clipped to 0-1 where a filter clips, and thresholds meant
    for 0-1 (the watercolor's erased-lines check) misfire.  A class map (0-4)
    or a mask (0 and 1) is left alone, and so is HDR radiance in 0-1 units,
    most of whose pixels lie below 1; a sample of 4096 values rules out most
    real-valued images before the whole array is compared.  Check the whole
    picture, once: a band or a crop of an HDR sky would look like 0-255 data.
    """
    if not data.size:
        return
    top = float(data.max())
    flat = data.reshape(-1)
    # Whole pixels, every channel: a step of whole samples read only red (or alpha)
    # where it was a multiple of the channel count (1920 x 1080 RGB).
    pixels = data.reshape(-1, data.shape[-1]) if data.ndim == 3 else flat[:, None]
    sample = pixels[::max(1, len(pixels) // 4096)].reshape(-1)
    whole = np.array_equal(sample, np.floor(sample)) and np.array_equal(flat, np.floor(flat))
    if whole and 16 <= top <= 65535 and float(data.min()) >= 0:
        full, bits = (255, 8) if top <= 255 else (65535, 16)
        warn_caller(f"{name} holds floats that are whole numbers up to {top:g}: floats are "
                    f"taken as 0-1, so it looks like {bits}-bit data; scale it by 1/{full} "
                    f"first, or store it as {bits}-bit (uint{bits})", ScaledFloatWarning)
        return
    if whole and top < 16:
        return  # a label or class map (0-9), not a picture
    finite = sample[np.isfinite(sample)]
    if not finite.size or float(np.median(finite)) <= _SCALED_MEDIAN:
        return
    # Which scale: from the bulk, not the extremes that resampling overshoots.
    high = float(np.percentile(finite, 99))
    full = 255 if high <= 1.25 * 255 else 65535
    if high > 1.25 * 65535:
        return  # neither: radiance in other units, say nothing
    warn_caller(f"{name} holds floats up to {top:g}, half of them above {_SCALED_MEDIAN:g}: "
                f"floats are taken as 0-1 (HDR highlights above 1), so it looks like data "
                f"on a 0-{full} scale; scale it by 1/{full} first", ScaledFloatWarning)


def _device_dtype(dtype: np.dtype) -> np.dtype:
    """The type the kernels store: the input's integer type (native order), else float32."""
    native = np.dtype(dtype).newbyteorder("=")
    if native in (np.uint8, np.uint16):
        return native
    return np.dtype(np.float32)


def _as_input_dtype(result: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """A device result (`_device_dtype`) in the input's dtype: bool thresholds at
    0.5, floats and byte orders are cast."""
    dtype = np.dtype(dtype)
    if result.dtype == dtype:
        return result
    if dtype == np.bool_:
        result = result >= 0.5
        if result.ndim == 3 and has_alpha(result.shape[2]):
            result[..., :-1] &= result[..., -1:]  # transparent (False) keeps no colour
        return result
    if dtype.kind == "f" and np.finfo(dtype).max < np.finfo(result.dtype).max:
        # float16: a bicubic overshoot of a finite 65504 was inf; it saturates instead.
        top = np.finfo(dtype).max
        result = np.clip(result, -top, top)
    return result.astype(dtype)


def has_alpha(channels: int) -> bool:
    """Grey+alpha and RGBA: the last channel is alpha."""
    return channels in (2, 4)


class ChannelPlan(NamedTuple):
    """How `fewer_channels` reduced an image: its own channel count, and what
    `restore_channels` puts back."""
    channels: int        # the image's
    grey_colour: bool    # RGB(A) whose three colour channels are equal: done as grey
    opaque: bool         # an alpha of 1 everywhere: left out, put back as the opaque value


def fewer_channels(colour: np.ndarray) -> tuple[np.ndarray, ChannelPlan | None]:
    """The channels a float32 (rows, cols, channels) image needs for the work.

    A grey picture stored as RGB(A) is worked on as grey, and an alpha that is
    1 everywhere is left out, so that the same picture gives the same result
    whichever way it was saved (the colour gradient and distances of three
    equal channels differ from one's; an opaque alpha adds rounding).  Returns the reduced image and the plan for
    `restore_channels`, or (colour, None) when every channel is needed."""
    channels = colour.shape[2]
    opaque = has_alpha(channels) and bool(np.all(colour[..., -1] == 1))
    hues = colour[..., :3] if channels >= 3 else None
    grey_colour = hues is not None and np.array_equal(hues[..., 0], hues[..., 1]) \
        and np.array_equal(hues[..., 1], hues[..., 2])
    if not (opaque or grey_colour):
        return colour, None
    keep = [0] if grey_colour else list(range(channels - has_alpha(channels)))
    if has_alpha(channels) and not opaque:
        keep.append(channels - 1)
    return np.ascontiguousarray(colour[..., keep]), ChannelPlan(channels, grey_colour, opaque)


def restore_channels(result: np.ndarray, plan: ChannelPlan, out=None) -> np.ndarray:
    """A result of `fewer_channels`'s image with the image's own channels again
    (into `out` if given): grey copied to R, G and B, the opaque alpha put back
    as the dtype's 1 (255, 65535, 1.0 or True)."""
    if out is None:
        out = np.empty(result.shape[:2] + (plan.channels,), result.dtype)
    colours = plan.channels - has_alpha(plan.channels)
    done = result[..., :1] if plan.grey_colour else result[..., :colours]
    out[..., :colours] = done
    if has_alpha(plan.channels):
        if plan.opaque:
            kind = result.dtype
            out[..., -1] = np.iinfo(kind).max if np.issubdtype(kind, np.integer) else 1
        else:
            out[..., -1] = result[..., -1]
    return out


def colour_channels(colour: np.ndarray) -> np.ndarray:
    """The channels of a (rows, cols, channels) image that carry colour (alpha left out)."""
    return colour[..., :-1] if has_alpha(colour.shape[2]) else colour


def premultiply(colour: np.ndarray) -> np.ndarray:
    """Colour channels times alpha, in place on float32 (rows, cols, 2 or 4).

    Interpolating premultiplied colour keeps the colour hidden under
    transparent pixels out of the visible ones, as Pillow and GPUs do; the
    device divides it out again as it stores the result
    (`stages.store_unpremultiplied`).  Returns the range, shape (2, channels),
    that the straight colour is kept in then: per channel the nominal 0-1
    joined with the image's own minimum and maximum.  Without it, ringing (or
    migrate's back-projection) that leaves a premultiplied colour above its
    small alpha would divide out to a glaring fringe.
    """
    bounds = channel_range(colour)
    multiply_alpha(colour)
    return bounds


def multiply_alpha(colour: np.ndarray) -> None:
    """Colour channels times alpha, in place (`premultiply` without the range)."""
    # Negative alpha (a float input's) is taken as 0: it must weigh nothing, in
    # the colour and in the alpha the colour is divided by.
    np.maximum(colour[..., -1:], 0, out=colour[..., -1:])
    colour[..., :-1] *= colour[..., -1:]


def channel_range(colour: np.ndarray) -> np.ndarray:
    """Per channel the nominal [0, 1] joined with the image's own minimum and
    maximum, float32 (2, channels): the range the back-projection and the
    alpha store keep the output in."""
    flat = np.asarray(colour, np.float32).reshape(-1, colour.shape[-1])
    return np.stack([np.minimum(flat.min(axis=0), 0), np.maximum(flat.max(axis=0), 1)])


def _check_scale(scale) -> int:
    return check_int("scale", scale, low=1, high=MAX_SCALE)


def _check_fits(rt, rows, cols, channels, scale, dtype):
    """Refuse an image whose (rows*U, cols*U, channels) buffer the device cannot hold,
    or the kernels' int indices cannot reach."""
    from .tiling import INDEX_LIMIT

    samples = rows * scale * cols * scale * channels
    if samples + rows * scale * cols * scale > INDEX_LIMIT:  # and a plane beside it
        raise ValueError(
            f"the {cols * scale}x{rows * scale} result has {samples / 1e9:.1f} billion samples, "
            f"more than one device buffer can index (2**31 with a plane beside it); "
            f"use a smaller scale or image")
    nbytes = samples * np.dtype(dtype).itemsize
    if nbytes > rt.max_alloc():
        raise ValueError(
            f"the {cols * scale}x{rows * scale} output needs {nbytes / 2**20:.0f} MiB, more than "
            f"the largest buffer {rt.entry.name} allows ({rt.max_alloc() / 2**20:.0f} MiB); "
            f"use a smaller scale or image")


def _spring_table(params: MigrateParams, scale: int) -> dict:
    return dict(rank_top=params.rank_top, rank_mid=params.rank_mid,
                rest_min=params.rest_min, spacing=scale, stiffness=params.stiffness,
                stiffness_weak=params.stiffness_weak, damping=params.damping,
                damping_weak=params.damping_weak, min_strength=params.min_strength)


def _relax_settings(params: MigrateParams, scale: int) -> dict:
    return dict(spacing=scale, angular=params.angular, time_step=params.time_step,
                max_step=params.max_step, tether_radius=params.tether_radius * scale,
                tether=params.tether, max_offset=params.max_offset * scale,
                pinned=params.pinned, mass_from_springs=int(params.mass_from_springs),
                angular_along_gradient=params.angular_along_gradient)


def anchor_at(anchor: float, scale: int) -> float:
    """The anchors' stiffness at `scale`: `anchor` at 8x, in proportion to U.

    A lattice's spring forces grow with U (their lengths do), while an
    anchor pulls over a sub-pixel distance: a fixed stiffness lost hold at
    the largest factors (at 32x the 20-degree square's displacement was 0.60
    px with 3, 0.27 with 12) and held too hard at the smallest (2x: 0.19
    against 0.17 px with 0.75; docs/DESIGN.md).  The relaxation cuts its
    steps to stay stable (`stages.stable_substeps`): two at 16x and 32x.
    """
    return anchor * scale / 8.0


def relax_substeps(params: MigrateParams, anchor_stiffness: float) -> int:
    """Steps each relaxation step is cut into (`stages.stable_substeps`): the
    stiffest springs' nodes are damped by `damping`, and an anchor pulls on
    one axis (k = anchor / 8)."""
    return stages.stable_substeps(max(params.stiffness, params.stiffness_weak)
                                  + anchor_stiffness / 8.0, params.time_step,
                                  max(params.damping, params.damping_weak))


def _migrate_on_device(rt, colour_buf, rows, cols, channels, scale, params, progress):
    gradient = stages.sobel_gradient(rt, colour_buf, rows, cols, channels)
    springs = stages.spring_strength(rt, gradient, rows, cols, params.spring_magnitude)
    edge_floor = effective_edge_floor(params)
    if params.edge_floor > 0 or params.edge_peak > 0:
        stages.elect_springs(rt, colour_buf, springs, rows, cols, channels,
                             edge_floor, params.edge_peak, params.edge_reach)
    stages.assign_springs(rt, springs, rows, cols, _spring_table(params, scale))
    anchor, anchor_stiffness = None, anchor_at(params.anchor, scale)
    if anchor_stiffness > 0 and springs.elected_h is not None:
        anchor = stages.edge_anchors(rt, colour_buf, springs, rows, cols, channels, scale,
                                     params.anchor_gap, anchor_stiffness,
                                     max(edge_floor, 1e-6))
    pull = None
    if params.home_pull > 0:
        pull = stages.home_pull(rt, colour_buf, rows, cols, channels, params.home_pull,
                                params.free_radius, params.free_contrast,
                                params.free_coherence_low, params.free_coherence_high)
    substeps = relax_substeps(params, anchor_stiffness if anchor is not None else 0.0)
    position = stages.relax(rt, springs, rows, cols, _relax_settings(params, scale),
                            params.iterations, progress=progress, anchor=anchor, home_pull=pull,
                            substeps=substeps)
    del anchor, pull  # 36 bytes a node, not needed by the fidelity feedback
    if params.fidelity > 0:
        # The renderer interpolates from colour_buf: the corrected colours go there.
        stages.fidelity_colours(rt, colour_buf, position, rows, cols, channels, scale,
                                params.fidelity, params.fidelity_scale, params.fidelity_gain,
                                params.search_rings())
    return position


def migrate_lattice(image, scale, *, preset=None, device=None, progress=None, **params):
    """Node positions of the migrated lattice.

    Parameters
    ----------
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        Input image, uint8, uint16, bool or float (taken as 0-1).
    scale : int
        Upsampling factor U (1-32).
    preset : {"default", "thesis"}, optional
        Base parameter set; keyword `params` (see `MigrateParams`) override it.
    device : str or int, optional
        Device index or name substring (see `pixmig devices`).
    progress : callable, optional
        Called as ``progress(done, total)`` every 10 relaxation steps and after
        the last; ``done`` reaches ``total`` once, also where nothing relaxes.
    **params
        Overrides of `MigrateParams` fields, e.g. ``iterations=30``; None keeps
        a field's default.

    Returns
    -------
    positions : ndarray of float32, shape (rows, cols, 2)
        (row, column) of every input pixel on the upsampled plane, in output
        pixels; pixel (i, j) starts at ((i + 0.5) U - 0.5, (j + 0.5) U - 0.5).

    Raises
    ------
    ParameterError
        A bad keyword, named, before any work.
    ValueError
        An image of an unsupported shape or dtype, or holding NaN or Inf; or
        one whose lattice is larger than the device can hold, before any work
        (`pixmig_cl.tiling.check_lattice_fits`).

    Examples
    --------
    >>> import numpy as np
    >>> from pixmig_cl import migrate_lattice
    >>> flat = np.full((4, 5), 0.5, np.float32)     # no edge: the lattice stays at rest
    >>> positions = migrate_lattice(flat, 4)
    >>> positions.shape, positions[0, 0].tolist(), positions[3, 4].tolist()
    ((4, 5, 2), [1.5, 1.5], [13.5, 17.5])
    """
    scale = _check_scale(scale)
    check_callback("progress", progress)
    settings = _params(preset, params, others=("preset", "device", "progress"))
    check_device_spec(device)
    colour, _, _ = _as_float_image(image)
    colour, _ = fewer_channels(colour)  # the channels `upsample` works on
    rows, cols, channels = colour.shape
    if has_alpha(channels):
        premultiply(colour)  # the lattice `upsample` builds (bounds: not stored here)
    settings = resolve_noise(settings, colour, scale)
    rt = get_runtime(device)
    from .tiling import check_lattice_fits, lattice_render_samples

    # One lattice of the whole image (upsample relaxes a larger one in strips);
    # no back-projection here, only the fidelity feedback renders.
    check_lattice_fits(rt, rows, cols, "migrate_lattice",
                       "downsample the image or use a device with more memory",
                       lattice_render_samples(settings, scale, channels, backproject=False))
    ending = None if progress is None else stages.ProgressToEnd(progress)
    if rows < 2 or cols < 2:
        xy = stages.rest_positions(rows, cols, scale)
    else:
        position = _migrate_on_device(rt, stages.to_device(rt, colour), rows, cols, channels,
                                      scale, settings, ending)
        xy = stages.from_device(rt, position, (rows, cols, 2), np.float32)
    if ending is not None:
        ending.finish()
    return np.ascontiguousarray(xy[..., ::-1])


def upsample(image, scale, *, method="migrate", preset=None, device=None, progress=None,
             tile=None, **params):
    """Upsample an image by an integer factor.

    Parameters
    ----------
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        Grey, grey+alpha, RGB or RGBA; uint8, uint16, bool or float (floats
        are taken as 0-1: the edge and colour weights assume that scale).
        Every channel, alpha included, goes through the same lattice or
        filter, on colour premultiplied by alpha.
    scale : int
        Upsampling factor U, 1-32.
    method : {"migrate", "roundup", "geodesic", "bicubic", "bilinear", "nearest"}, default "migrate"
        ``migrate`` is pixel migration (thesis ch. 4); ``roundup`` and
        ``geodesic`` are bicubic plus bilateral roundup or cumulative range
        geodesic filtering (thesis ch. 3; parameters in
        `pixmig_cl.roundup` and `pixmig_cl.geodesic`); the
        others are the classic filters, run on the same device.
    preset : {"default", "thesis"}, optional
        Parameter set for ``migrate``; ``thesis`` is thesis §4.2.3's parameters
        with Eq. 4.3 and 4.6 as written (docs/DESIGN.md lists where it still
        departs from the text).
    device : str or int, optional
        Device index or name substring; see `pixmig devices`.
    progress : callable, optional
        ``progress(done, total)`` as the work proceeds: migrate every 10
        relaxation steps and after the last, roundup and geodesic in
        sixteenths of a pass.  Where a large picture is relaxed in strips or
        filtered in tiles, in thousandths of one strip or tile; ``done`` only
        rises and reaches ``total`` once, for every method (bicubic: one
        call, ``progress(1, 1)``).
    tile : int, optional
        Tile side in input pixels; by default it follows the device's memory
        (`pixmig_cl.tiling.tile_side`).  Tiles give the untiled result bit
        for bit, except in the rare cases `pixmig_cl.tiling` lists.
    **params
        Overrides of `MigrateParams` fields, e.g. ``iterations=30``, or the
        filter options of ``roundup`` and ``geodesic``; None keeps a
        field's default.

    Returns
    -------
    ndarray
        Shape (rows*U, cols*U[, channels]), the input's dtype.  Floats are not
        clipped (but float16 saturates at its largest value, not inf); integer
        outputs saturate.

    Raises
    ------
    ParameterError
        A bad keyword (`pixmig_cl.checks.ParameterError`, both a ValueError
        and a TypeError), named, before any work.
    ValueError
        An image of an unsupported shape or dtype, or holding NaN or Inf.

    Warns
    -----
    UserWarning
        With ``method="roundup"`` or ``"geodesic"``, when the image is too
        small for their sampling window (see `roundup`).

    Examples
    --------
    >>> import numpy as np
    >>> from pixmig_cl import upsample
    >>> image = np.zeros((16, 16, 3), np.uint8)
    >>> image[:, 8:] = 200                          # a vertical edge
    >>> big = upsample(image, 4)
    >>> big.shape, big.dtype
    ((64, 64, 3), dtype('uint8'))
    >>> int(big[:, :28].max()), int(big[:, 36:].min())   # flat on both sides
    (0, 200)
    >>> upsample(image, 4, method="bicubic").shape
    (64, 64, 3)
    """
    from .tiling import TiledUpsample

    check_callback("progress", progress)
    job = TiledUpsample(image, scale, method=method, preset=preset, device=device, tile=tile,
                        **params)
    return job.run(progress=progress)


def _upsample(image, scale, method, preset, device, progress, params, with_positions=False):
    """`upsample`, optionally also returning the lattice's (x, y) node positions."""
    from .tiling import TiledUpsample

    job = TiledUpsample(image, scale, method=method, preset=preset, device=device, **params)
    result = job.run(progress=progress)
    return result, (job.positions() if with_positions else None)
