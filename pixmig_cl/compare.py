"""Comparison sheets: the same crop upsampled by every method, side by side.

`compare_sheet` is what ``pixmig compare`` writes; `contact_sheet` is the one
sheet maker of the package (``pixmig demo``, ``pixmig warp --variations`` and
``pixmig segments`` use it too).  See "Comparison sheets" in docs/DESIGN.md.
"""

from __future__ import annotations

import numbers
import warnings
from typing import NamedTuple

import numpy as np

from .checks import ParameterError, check_bool, check_int, keyword_checked

#: The classic filters, shown first so the eye has a reference.
CLASSIC = ("nearest", "bilinear", "bicubic")
#: Panels that are a method with other settings: name -> (method, label, keywords).
VARIANTS = {"thesis": ("migrate", "migrate (thesis)", {"preset": "thesis"}),
            "exact": ("migrate", "migrate (noise 0)", {"noise": 0.0})}
#: Panel side aimed at, in output pixels: the crop is about PANEL_PX / scale input pixels.
PANEL_PX = 320
#: Input pixels of context upsampled around the crop and then cut away, so that
#: the image borders each method treats specially never reach the panel.
MARGIN = 16
LABEL_FONT_SIZE = 16
#: White pixels between and around the cells of a sheet.
GAP = 6


def default_methods() -> tuple[str, ...]:
    """Every method of `pixmig_cl.METHODS`, the classic filters first."""
    from .upsample import METHODS

    return tuple(m for m in CLASSIC if m in METHODS) + tuple(
        m for m in METHODS if m not in CLASSIC)


def panel_names() -> tuple[str, ...]:
    """What a sheet can show: `pixmig_cl.METHODS`, then `VARIANTS` (``thesis``:
    migrate with ``preset="thesis"``; ``exact``: migrate with ``noise=0``,
    every input pixel trusted)."""
    from .upsample import METHODS

    return tuple(METHODS) + tuple(VARIANTS)


def parse_methods(spec: str) -> tuple[str, ...]:
    """``"nearest,migrate"`` -> ``("nearest", "migrate")``, checked against `panel_names`."""
    names = [name.strip() for name in spec.split(",") if name.strip()]
    return _check_methods(names, panel_names())


def _check_methods(methods, known) -> tuple[str, ...]:
    if isinstance(methods, str):
        methods = [methods]
    methods = list(dict.fromkeys(methods))  # keep order, drop repeats
    if not methods:
        raise ParameterError(f"no methods given; choose from {', '.join(known)}")
    unknown = [m for m in methods if m not in known]
    if unknown:
        raise ParameterError(f"unknown method(s) {', '.join(map(str, unknown))}; "
                         f"choose from {', '.join(known)}")
    return tuple(methods)


def parse_crop(text: str) -> tuple[int, int, int, int]:
    """``"ROW,COL,HEIGHT,WIDTH"`` -> four integers (not yet checked against an image)."""
    parts = [part.strip() for part in str(text).split(",")]
    try:
        values = tuple(int(part) for part in parts)
    except ValueError:
        values = ()
    if len(values) != 4:
        raise ParameterError(f"--crop wants ROW,COL,HEIGHT,WIDTH in input pixels "
                         f"(four integers), got {text!r}")
    return values


def _whole_number(value) -> bool:
    """An int of any size or type, or a float that is one (8.0); not a bool."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return False
    if isinstance(value, numbers.Integral):
        return True
    try:
        return float(value).is_integer()  # False for inf and NaN
    except (OverflowError, TypeError, ValueError):
        return False


def check_crop(crop, shape) -> tuple[int, int, int, int]:
    """`crop` (row, col, height, width) as ints, or ValueError if it leaves the image."""
    rows, cols = shape[:2]
    try:
        values = tuple(crop)
    except TypeError:
        values = ()
    # Whole numbers only (8.0 is one): int(1.5) would move a crop of 1.5 rows to row 1.
    if len(values) != 4 or not all(_whole_number(v) for v in values):
        raise ParameterError(f"crop must be (row, col, height, width), four whole numbers "
                             f"of input pixels, got {crop!r}")
    row, col, height, width = (int(v) for v in values)
    if height < 1 or width < 1:
        raise ParameterError(f"crop {row},{col},{height},{width}: height and width must be "
                         f"at least 1")
    if row < 0 or col < 0 or row + height > rows or col + width > cols:
        raise ParameterError(f"crop {row},{col},{height},{width} reaches outside the "
                         f"{cols}x{rows} image: rows 0-{rows - 1} and columns 0-{cols - 1} "
                         f"exist (ROW + HEIGHT <= {rows}, COL + WIDTH <= {cols})")
    return row, col, height, width


def crop_size(scale: int, shape, panel_px: int = PANEL_PX) -> tuple[int, int]:
    """(height, width) of the automatic crop: about `panel_px` / `scale` input
    pixels a side (at least 8), no larger than the image."""
    side = max(8, int(round(panel_px / max(int(scale), 1))))
    return min(side, shape[0]), min(side, shape[1])


def gradient_magnitude(image) -> np.ndarray:
    """|grad I| per pixel (float64, 0-1 scale), over all channels; with alpha, of the
    colour premultiplied by it (colour under transparent pixels is not seen) and of
    alpha itself (a cutout's outline is an edge)."""
    from .imagefile import convert_depth
    from .upsample import has_alpha

    data = np.asarray(image)
    if data.dtype == np.bool_:
        data = data.astype(np.float64)
    data = convert_depth(data, np.float64) if data.dtype != np.float64 else data
    if data.ndim == 2:
        data = data[:, :, None]
    if has_alpha(data.shape[2]):
        alpha = np.clip(data[..., -1:], 0, 1)
        data = np.concatenate([data[..., :-1] * alpha, alpha], axis=2)
    total = np.zeros(data.shape[:2])
    for channel in np.moveaxis(data, 2, 0):
        for axis in (0, 1):
            if channel.shape[axis] > 1:
                total += np.gradient(channel, axis=axis) ** 2
    return np.sqrt(total)


def _tent_sums(values: np.ndarray, length: int, axis: int) -> np.ndarray:
    """Sums of `values` over every window of `length` along `axis`, weighted by a
    tent (two box sums in a row), so edges near the window's middle count most."""
    first = (length + 1) // 2
    second = length - first + 1
    for box in (first, second):
        csum = np.cumsum(values, axis=axis)
        pad = [(0, 0)] * values.ndim
        pad[axis] = (1, 0)
        csum = np.pad(csum, pad)
        head = np.take(csum, np.arange(box, csum.shape[axis]), axis=axis)
        tail = np.take(csum, np.arange(0, csum.shape[axis] - box), axis=axis)
        values = head - tail
    return values


def auto_crop(image, size) -> tuple[int, int, int, int]:
    """The (row, col, height, width) window of `size` = (height, width) holding the
    strongest edges.

    The score of a window is the gradient magnitude summed over it with tent
    weights (largest in the middle), so the strongest edge lands near the
    crop's centre.  Among windows within 1e-6 of the best score, relative to
    it (a straight edge scores the same all along its length), the one
    nearest the image's centre wins; a flat image gives the centred window.
    """
    image = np.asarray(image)
    rows, cols = image.shape[:2]
    height, width = min(int(size[0]), rows), min(int(size[1]), cols)
    score = _tent_sums(_tent_sums(gradient_magnitude(image), height, 0), width, 1)
    best = score.max()
    candidates = np.argwhere(score >= best - 1e-6 * best)
    centre = np.array([(rows - height) / 2.0, (cols - width) / 2.0])
    row, col = candidates[np.argmin(((candidates - centre) ** 2).sum(axis=1))]
    return int(row), int(col), height, width


def upsample_crop(image, scale, crop, method, *, margin=MARGIN, device=None,
                  noise=None) -> np.ndarray:
    """`method`'s upsampling (a name of `panel_names`) of the `crop` of `image`,
    computed on the crop plus `margin` input pixels of context on each side
    (less at the image border), then cut to the crop: shape (height*scale,
    width*scale[, channels]).  `noise` (the whole image's level) is given to
    the default migrate, so that it reads what upsampling the whole image reads."""
    from .upsample import upsample

    # Checked here too: a crop outside the image came back empty or cut short.
    row, col, height, width = check_crop(crop, np.shape(image))
    if not isinstance(method, str):
        raise ParameterError(f"method must be one name of {', '.join(panel_names())}, "
                             f"got {method!r}")
    _check_methods(method, panel_names())
    method, _, settings = VARIANTS.get(method, (method, method, {}))
    if method == "migrate" and noise is not None and not settings:
        settings = {"noise": noise}
    rows, cols = image.shape[:2]
    top, left = max(row - margin, 0), max(col - margin, 0)
    bottom, right = min(row + height + margin, rows), min(col + width + margin, cols)
    big = upsample(image[top:bottom, left:right], scale, method=method, device=device,
                   **settings)
    r0, c0 = (row - top) * scale, (col - left) * scale
    return big[r0:r0 + height * scale, c0:c0 + width * scale]


@keyword_checked
def compare_sheet(image, scale, *, methods=None, crop=None, columns=None, device=None,
                  margin=MARGIN, panel_px=PANEL_PX, return_crop=False):
    """A labelled sheet of one crop of `image` upsampled by each method.

    Parameters
    ----------
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        Grey, grey+alpha, RGB or RGBA; uint8, uint16 or float.
    scale : int
        Upsampling factor U, 1-32.
    methods : sequence of str, optional
        Methods of `pixmig_cl.METHODS`, or a variant of migrate: ``"thesis"``
        (``preset="thesis"``) or ``"exact"`` (``noise=0``); one panel each, in
        this order (`panel_names`); default
        `default_methods()`: nearest, bilinear, bicubic, then migrate, roundup
        and geodesic, each with its default parameters.
    crop : (row, col, height, width), optional
        The crop in input pixels.  Default: `auto_crop` with `crop_size` (about
        `panel_px` / U input pixels a side) at the strongest edges.
    columns : int, optional
        Panels per row (at most one per method); default all in one row up to
        4 panels, else two rows.
    device : str or int, optional
        Device index or name substring; see `pixmig devices`.
    margin : int
        Input pixels of context upsampled around the crop and then cut away.
    panel_px : int
        Panel side aimed at by the automatic crop, in output pixels.
    return_crop : bool
        Also return the crop used.

    Returns
    -------
    sheet : ndarray of uint8, shape (sheet rows, sheet cols, 3)
        Panels of (height*U, width*U) pixels, each under a label strip with the
        method's name and the scale; alpha is shown over a light grey
        checkerboard (`as_rgb8`), as in the other sheets.
    crop : (row, col, height, width)
        Only with `return_crop`: the crop shown, in input pixels.

    Raises
    ------
    ParameterError, ValueError
        An unknown method, a crop that reaches outside the image, or another
        bad keyword (ParameterError is a ValueError); an unsupported image.
    """
    from .tiling import _warn_if_mask_flattens, halo

    from .runtime import check_device_spec

    check_device_spec(device)
    image = np.asarray(image)
    margin = check_int("margin", margin, low=0)
    return_crop = check_bool("return_crop", return_crop)
    layout = sheet_layout(image, scale, methods=methods, crop=crop, columns=columns,
                          panel_px=panel_px)
    scale, methods, crop = layout.scale, layout.methods, layout.crop

    filters = list(dict.fromkeys(m for m in methods if m in ("roundup", "geodesic")))
    # With context as wide as the filters reach, a crop flattens only where the
    # whole image would: warn once with the image's size, not the crop's.
    whole = all(margin >= halo(m, scale, {}) for m in filters)
    from .upsample import ScaledFloatWarning

    with warnings.catch_warnings():
        if whole:
            warnings.filterwarnings("ignore", r".* image clips the \d+x\d+ sampling window")
        # Said of the whole image above: a crop of a bright sky would look like 0-255 data.
        warnings.filterwarnings("ignore", category=ScaledFloatWarning)
        # The whole image's noise level (upsample reads it so): not the crop's.
        noise = None
        if "migrate" in methods:
            from .noise import estimate_noise

            noise = estimate_noise(image) if scale > 1 else 0.0
        panels = [as_rgb8(upsample_crop(image, scale, crop, method, margin=margin,
                                          device=device, noise=noise)) for method in methods]
    for method in filters if whole else ():
        # The sheet's panels take the default mask: the fix is an upsample of its own.
        _warn_if_mask_flattens(method, {}, *image.shape[:2], scale,
                               fix=f"upsampled alone with a mask of {{}} or less, {method} "
                                   f"keeps its detail")
    sheet = contact_sheet(panels, layout.labels, layout.columns, font_size=LABEL_FONT_SIZE)
    return (sheet, crop) if return_crop else sheet


class SheetLayout(NamedTuple):
    """What `compare_sheet` will draw, known before any upsampling."""
    scale: int
    methods: tuple
    crop: tuple
    columns: int
    labels: list
    shape: tuple    # the sheet's (rows, cols)


def sheet_layout(image, scale, *, methods=None, crop=None, columns=None,
                 panel_px=PANEL_PX) -> SheetLayout:
    """`compare_sheet`'s checked arguments and the sheet's size, without the work:
    callers refuse a sheet too large for its file first.  Parameters as there."""
    from .upsample import _as_float_image, _check_scale

    scale = _check_scale(scale)
    _as_float_image(image)  # the same shape, dtype and NaN checks as upsample
    image = np.asarray(image)
    methods = tuple(default_methods() if methods is None
                    else _check_methods(methods, panel_names()))
    if columns is not None:
        columns = check_int("columns", columns, low=1)
    panel_px = check_int("panel_px", panel_px, low=1)
    if crop is None:
        crop = auto_crop(image, crop_size(scale, image.shape, panel_px))
    else:
        crop = check_crop(crop, image.shape)
    if columns is None:
        columns = len(methods) if len(methods) <= 4 else -(-len(methods) // 2)
    columns = min(int(columns), len(methods))  # no empty columns
    labels = [f"{VARIANTS.get(method, (None, method))[1]} {scale}x" for method in methods]
    shape = sheet_shape((crop[2] * scale, crop[3] * scale), labels, columns,
                        font_size=LABEL_FONT_SIZE)
    return SheetLayout(scale, methods, tuple(crop), columns, labels, tuple(shape))


def as_rgb8(image: np.ndarray) -> np.ndarray:
    """RGB uint8 copy (always a new, writable array) of any supported image, for
    sheets; alpha is composited over a light grey checkerboard of 8 px squares,
    so transparency shows as it does in image editors."""
    from .imagefile import convert_depth

    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] in (2, 4):
        colour = convert_depth(image, np.float32).astype(np.float64)
        alpha = np.clip(colour[..., -1:], 0, 1)
        rows, cols = np.indices(image.shape[:2])
        board = np.where((rows // 8 + cols // 8) % 2 == 0, 1.0, 0.8)[..., None]
        flat = colour[..., :-1] * alpha + board * (1 - alpha)
        image = np.clip(np.rint(flat * 255), 0, 255).astype(np.uint8)
    rgb = convert_depth(image, np.uint8)
    if rgb.ndim == 2:
        rgb = rgb[:, :, None]
    if rgb.shape[2] == 1:
        rgb = np.repeat(rgb, 3, axis=2)
    return np.array(rgb[:, :, :3], order="C")  # always a writable copy


def label_height(font_size=None) -> int:
    """Height in pixels of the label strip above each picture of `contact_sheet`."""
    return 16 if font_size is None else int(font_size) + 8


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)  # Pillow >= 10.1, with FreeType
    except (TypeError, ImportError, OSError):
        return ImageFont.load_default()  # older Pillow: the small bitmap font


def _grid(picture_shape, labels, columns, font_size):
    """(columns, cell width, sheet rows, sheet cols) of `contact_sheet`'s grid."""
    from PIL import Image, ImageDraw

    rows_px, cols_px = int(picture_shape[0]), int(picture_shape[1])
    columns = columns or int(np.ceil(np.sqrt(len(labels))))
    grid_rows = int(np.ceil(len(labels) / columns))
    font = None if font_size is None else _font(font_size)
    measure = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    cell_px = max([cols_px] + [int(np.ceil(measure.textlength(label, font=font))) + 4
                               for label in labels])
    return (columns, cell_px, grid_rows * (rows_px + label_height(font_size) + GAP) + GAP,
            columns * (cell_px + GAP) + GAP)


def sheet_shape(picture_shape, labels, columns=None, *, font_size=None) -> tuple[int, int]:
    """(rows, cols) of the `contact_sheet` of pictures of `picture_shape` under
    `labels`, one picture each, without drawing it (to refuse a sheet too large
    for its file before the work that makes the pictures)."""
    return _grid(picture_shape, labels, columns, font_size)[2:]


def contact_sheet(pictures, labels, columns=None, *, font_size=None) -> np.ndarray:
    """Pictures side by side in a grid, each under a text label (RGB uint8).

    Every cell is the size of the first picture, plus a label strip of
    `label_height(font_size)` pixels above it, with `GAP` px of white around
    cells; pictures sit at their cell's top-left corner, below the label.
    `font_size` None is Pillow's default font at its default size; a number is
    the same font (Aileron, bundled with Pillow >= 10.1) at that size in pixels.
    Cells are widened where a label is wider than the pictures, so that no
    label is cut or runs into the next (small pictures, long labels).

    Parameters
    ----------
    pictures : sequence of ndarray
        Grey, grey+alpha, RGB or RGBA pictures, uint8, uint16 or float, all
        the size of the first (alpha shown over a light grey checkerboard,
        see `as_rgb8`).
    labels : sequence of str
        One label per picture.
    columns : int, optional
        Cells per row; default ceil(sqrt(len(pictures))), a near-square grid.
    font_size : int, optional
        Label text height in pixels; default Pillow's default font.

    Returns
    -------
    sheet : ndarray of uint8, shape `sheet_shape(pictures[0].shape, labels, columns)` + (3,)

    Raises
    ------
    ParameterError
        No pictures, a label count that differs from the picture count, a
        label that is not a string, pictures of different sizes, or columns
        or a font size below 1.
    ValueError
        A picture of an unsupported shape or dtype, or holding NaN or Inf
        (as `pixmig_cl.upsample` refuses them).

    Examples
    --------
    >>> import numpy as np
    >>> from pixmig_cl.compare import contact_sheet, sheet_shape
    >>> pictures = [np.zeros((30, 40), np.uint8), np.ones((30, 40, 3))]
    >>> sheet = contact_sheet(pictures, ["black", "white"])
    >>> sheet.shape[:2] == sheet_shape((30, 40), ["black", "white"]), sheet.dtype
    (True, dtype('uint8'))
    """
    from PIL import Image, ImageDraw

    from .checks import ParameterError

    from .upsample import _as_float_image

    if isinstance(pictures, np.ndarray):  # list() would make its rows the pictures
        raise ParameterError(f"pictures must be a sequence of images, got one array of shape "
                             f"{pictures.shape}; pass [picture] for a sheet of one")
    pictures, labels = list(pictures), list(labels)
    if not pictures or len(labels) != len(pictures):
        raise ParameterError(f"contact_sheet needs one label per picture and at least one "
                             f"picture, got {len(pictures)} pictures and {len(labels)} labels")
    for index, label in enumerate(labels):
        if not isinstance(label, str):
            raise ParameterError(f"labels must be strings, got {label!r} at {index}")
    from .upsample import ScaledFloatWarning

    with warnings.catch_warnings():
        # Its 0-255 floats warning is the caller's upsample's or warp's to give.
        warnings.filterwarnings("ignore", category=ScaledFloatWarning)
        for index, picture in enumerate(pictures):
            # upsample's shape, dtype and NaN checks: else a 5-channel or channels-first
            # array lost channels, NaN drew noise and int32 saturated, without a word.
            _as_float_image(picture, f"pictures[{index}]")
    if columns is not None:
        columns = check_int("columns", columns, low=1)
    if font_size is not None:
        font_size = check_int("font_size", font_size, low=1)
    tiles = [as_rgb8(p) for p in pictures]
    rows_px = tiles[0].shape[0]
    for index, tile in enumerate(tiles[1:], 1):
        if tile.shape != tiles[0].shape:  # else cut or overlapping, without a word
            raise ParameterError(f"contact_sheet needs pictures of one size, got "
                                 f"{tiles[0].shape[1]}x{tiles[0].shape[0]} first and "
                                 f"{tile.shape[1]}x{tile.shape[0]} at {index}; resize or "
                                 f"crop them alike")
    columns, cell_px, sheet_rows, sheet_cols = _grid(tiles[0].shape, labels, columns,
                                                     font_size)
    label_px, gap = label_height(font_size), GAP
    font = None if font_size is None else _font(font_size)
    sheet = Image.new("RGB", (sheet_cols, sheet_rows), "white")
    draw = ImageDraw.Draw(sheet)
    for index, (tile, label) in enumerate(zip(tiles, labels)):
        x = gap + (index % columns) * (cell_px + gap)
        y = gap + (index // columns) * (rows_px + label_px + gap)
        draw.text((x + 2, y + 2), label, fill="black", font=font)
        sheet.paste(Image.fromarray(tile), (x, y + label_px))
    return np.asarray(sheet)
