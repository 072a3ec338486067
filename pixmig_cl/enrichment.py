"""Post-filtering texture enrichment (thesis section 3.2.3, Eq. 3.3-3.5).

image -> device buffers -> kernels (kernels/enrich.cl) -> image.  Like
`painterly`, the device-level function takes and returns float32
interleaved buffers, so it can follow any upsampler or filter on the device.
"""

from __future__ import annotations

import functools
import numbers
import os
from pathlib import Path

import numpy as np

from . import stages
from .checks import ParameterError, check_float, check_int, check_seed, keyword_checked
from .imagefile import read_image
from .runtime import Runtime, _cl, check_device_spec, choose_device, get_runtime
from .upsample import (_as_float_image, _as_input_dtype, _check_fits, _device_dtype,
                       colour_channels, has_alpha)

_SOURCE = "enrich.cl"
RANGE_SEGMENTS = 2        # k of Eq. 3.5: each texture reaches k segments either side
GENERATED_SIZE = 1024     # side of the periodic tiles the device generates
GENERATED = {"noise": 0, "canvas": 1, "paper": 2}   # kind codes in the kernel
BUNDLED = ("brick", "grass", "gravel")              # scikit-image's skimage.data
KNOWN = tuple(GENERATED) + BUNDLED
DEFAULT_TEXTURES = ("noise", "canvas", "paper")
_LUMA = (0.2125, 0.7154, 0.0721)                    # skimage.color.rgb2gray


def _check_names(textures) -> tuple:
    if isinstance(textures, (str, Path)):
        textures = (textures,)
    try:
        names = tuple(textures)
    except TypeError:
        raise ParameterError(f"textures must be a list of names or paths, got {textures!r}") from None
    for name in names:
        if not isinstance(name, (str, Path)):
            raise ParameterError(f"a texture is a name or a path, got {name!r}")
        if isinstance(name, str) and name in KNOWN:
            continue
        if not str(name).strip():
            raise ParameterError(f"a texture name is empty; use one of {', '.join(KNOWN)} "
                                 f"or the path of an existing image file")
        if Path(name).exists():
            _file_texture(name)  # damaged or not an image: said now, before any work
            continue
        if isinstance(name, Path) or Path(name).suffix or "/" in name or "\\" in name:
            raise ParameterError(f"texture file {str(name)!r} does not exist; give an existing "
                                 f"image file or one of {', '.join(KNOWN)}")
        raise ParameterError(f"unknown texture {str(name)!r}: use one of "
                             f"{', '.join(KNOWN)} or the path of an existing image file")
    if len(names) < 2:
        raise ParameterError(f"enrichment needs at least 2 textures, got {len(names)} "
                         f"({', '.join(map(str, names)) or 'none'}): the thesis blends them by "
                         f"brightness; to use one texture everywhere, give it twice")
    return names


def lookup_intensities(m: int) -> np.ndarray:
    """L_i = 255 i / (m - 1), i = 0 .. m-1 (0, 63.75, 127.5, 191.25, 255 for m = 5)."""
    return 255.0 * np.arange(m) / (m - 1)


def effective_range(m: int, k: int = RANGE_SEGMENTS) -> float:
    """R(m) = 256 / (m - 1) * k, Eq. 3.5 (128 for m = 5, k = 2)."""
    return 256.0 / (m - 1) * k


def texture_order(m: int, seed: int) -> np.ndarray:
    """Which texture gets which lookup intensity: L_i goes to texture order[i].

    A random permutation of range(m) from NumPy's PCG64 seeded with `seed`
    (the thesis orders its textures randomly); the same on every platform.
    """
    return np.random.default_rng(check_seed(seed)).permutation(m)


def _grey_0_255(image: np.ndarray) -> np.ndarray:
    """A grey float64 texture on the 0-255 scale from a read_image result.

    Integers are scaled by 255 / their maximum, floats by 255 (0-1 images);
    colour uses rgb2gray's weights and any alpha channel is ignored.
    """
    image = np.asarray(image)
    if image.dtype == np.uint8:
        data = image.astype(np.float64)
    elif image.dtype == np.uint16:
        data = image.astype(np.float64) * (255.0 / 65535.0)
    else:
        data = image.astype(np.float64) * 255.0
    if data.ndim == 3:
        data = data[..., :3] @ np.array(_LUMA) if data.shape[2] >= 3 else data[..., 0]
    return np.ascontiguousarray(data)


@functools.lru_cache(maxsize=None)
def _bundled(name: str) -> np.ndarray:
    from skimage import data

    tile = _grey_0_255(getattr(data, name)())
    tile.setflags(write=False)
    return tile


def _file_texture(path) -> np.ndarray:
    """The texture of an image file, read once while the file stays as it is
    (`_check_names` reads it before any work, `Textures` uses it then)."""
    info = os.stat(path)
    # The file as it is now: a file replaced under the same name and mtime (cp -p)
    # has another inode or change time.
    return _read_texture(os.path.abspath(path), info.st_dev, info.st_ino, info.st_size,
                         info.st_mtime_ns, info.st_ctime_ns)


@functools.lru_cache(maxsize=4)
def _read_texture(path: str, *identity) -> np.ndarray:
    from .imagefile import ImageFileError

    try:
        image = read_image(path)
    except ImageFileError as error:  # said to be the texture, not the picture
        raise ImageFileError(f"texture {error}") from None
    tile = _grey_0_255(image)
    tile.setflags(write=False)
    return tile


def texture_key(seed: int, slot: int) -> int:
    """The hash key of a generated texture: from the seed and its place in the list,
    so that two "noise" entries give two different noises."""
    def mix(h):
        h &= 0xFFFFFFFF
        h ^= h >> 16
        h = (h * 0x7FEB352D) & 0xFFFFFFFF
        h ^= h >> 15
        h = (h * 0x846CA68B) & 0xFFFFFFFF
        return h ^ (h >> 16)

    return mix(mix(check_seed(seed)) + 0x632BE5AB * (slot + 1))


@functools.lru_cache(maxsize=12)
def _generated_tile(rt: Runtime, kind: int, key: int) -> np.ndarray:
    """A generated GENERATED_SIZE-square tile (float32, 0-255), made on `rt`'s
    device once per (kind, key) and kept on the host (4 MiB each, 12 at most)."""
    size = GENERATED_SIZE
    buffer = stages.empty(rt, size * size * 4)
    rt.kernel(_SOURCE, "generate_texture", stages._channel_options(1))(
        rt.queue, (size, size), None, buffer, np.int32(0), np.int32(size), np.int32(kind),
        np.uint32(key))
    tile = stages.from_device(rt, buffer, (size, size), np.float32)
    tile.setflags(write=False)
    return tile


class Textures:
    """The tiles of a texture list on the device, in lookup order.

    `tiles` is one float32 buffer holding every tile (0-255 scale), `layout`
    an int4 (offset, rows, cols, mirrored) a tile and `means` their float64 means
    (as float32 on the device); `order` is `texture_order`, `names` the list.
    """

    def __init__(self, rt: Runtime, names, seed: int):
        cl = _cl()
        names = _check_names(names)
        seed = check_seed(seed)
        m = len(names)
        hosts = [None if (isinstance(n, str) and n in GENERATED)
                 else (_bundled(n) if isinstance(n, str) and n in BUNDLED else _file_texture(n))
                 for n in names]
        shapes = [(GENERATED_SIZE, GENERATED_SIZE) if h is None else h.shape for h in hosts]
        offsets = np.concatenate([[0], np.cumsum([r * c for r, c in shapes])]).astype(np.int64)
        if offsets[-1] >= 2**31:
            raise ValueError("the textures hold more than 2**31 pixels; use smaller files")
        self.tiles = stages.empty(rt, int(offsets[-1]) * 4)
        means = np.empty(m)
        for slot, (name, host) in enumerate(zip(names, hosts)):
            if host is None:
                host = _generated_tile(rt, GENERATED[name], texture_key(seed, slot))
            tile = np.ascontiguousarray(host, np.float32)
            cl.enqueue_copy(rt.queue, self.tiles, tile, dst_offset=int(offsets[slot]) * 4)
            means[slot] = tile.mean(dtype=np.float64)
        self.names, self.order, self.shapes = names, texture_order(m, seed), shapes
        self.offsets, self.host_means = offsets[:-1], means
        # Photographs and files are not periodic: they repeat mirrored (no seam).
        self.mirrored = [host is not None for host in hosts]
        layout = np.zeros((m, 4), np.int32)
        for i, slot in enumerate(self.order):
            layout[i] = (offsets[slot], *shapes[slot], self.mirrored[slot])
        self.layout = stages.to_device(rt, layout)
        self.means = stages.to_device(rt, means[self.order].astype(np.float32))
        self._rt = rt

    def tile(self, slot: int) -> np.ndarray:
        """Texture `slot` (in the list's order) as a float32 host array, 0-255."""
        tile = np.empty(self.shapes[slot], np.float32)
        _cl().enqueue_copy(self._rt.queue, tile, self.tiles,
                           src_offset=int(self.offsets[slot]) * 4)
        return tile


def load_textures(names, rows: int, cols: int, *, seed: int = 0, device=None) -> np.ndarray:
    """The textures T_i as the enrichment sees them over a rows x cols image.

    Returns float32 (m, rows, cols) on the 0-255 scale, in the order of
    `names` (not the lookup order; see `texture_order`): each tile repeated
    from the top-left corner, photographs and files mirrored at every other
    repeat (so that their edges meet without a seam).  See `enrich` for the
    names.
    """
    rt = get_runtime(device)
    textures = Textures(rt, names, seed)
    y, x = np.mgrid[0:rows, 0:cols]
    return np.stack([textures.tile(slot)[_repeat(y, r, mirrored), _repeat(x, c, mirrored)]
                     for slot, ((r, c), mirrored)
                     in enumerate(zip(textures.shapes, textures.mirrored))])


def _repeat(at: np.ndarray, size: int, mirrored: bool) -> np.ndarray:
    """kernels/enrich.cl's tile_index: `at` wrapped onto a tile of `size`."""
    period = 2 * size if mirrored else size
    t = at % period
    return np.where(t < size, t, period - 1 - t)


def texture_weights(rt: Runtime, colour_buffer, rows: int, cols: int, channels: int, m: int):
    """The normalised phi_i (Eq. 3.4) of every pixel: float32 buffer (rows, cols, m)."""
    if isinstance(m, (bool, np.bool_)) or not isinstance(m, numbers.Integral) or m < 2:
        raise ValueError(f"enrichment needs at least 2 textures, got {m!r}")
    weights = stages.empty(rt, rows * cols * m * 4)
    rt.kernel(_SOURCE, "texture_weights", stages._channel_options(channels))(
        rt.queue, *stages.launch(rt, cols, rows), colour_buffer, weights, np.int32(rows),
        np.int32(cols), np.int32(m), np.float32(effective_range(m)))
    return weights


def enrich_on_device(rt: Runtime, colour_buffer, rows: int, cols: int, channels: int, *,
                     textures=DEFAULT_TEXTURES, strength: float = 0.5, seed: int = 0,
                     output=None, row_offset: int = 0, value_range=(0.0, 1.0)):
    """`enrich` on a float32 interleaved device buffer (0-1 scale); returns a new one.

    `colour_buffer` is only read.  `textures` may also be a `Textures` built
    for this runtime (to reuse its tiles).  Colours are clamped to
    `value_range` (low, high).
    """
    strength = check_float("strength", strength, low=0)
    if not isinstance(textures, Textures):
        textures = Textures(rt, textures, seed)
    m = len(textures.names)
    if output is None:
        output = stages.empty(rt, rows * cols * channels * 4)
    rt.kernel(_SOURCE, "enrich", stages._channel_options(channels))(
        rt.queue, *stages.launch(rt, cols, rows), colour_buffer, output, textures.tiles,
        textures.layout, textures.means, np.int32(rows), np.int32(cols), np.int32(m),
        np.float32(effective_range(m)), np.float32(strength / 255.0), np.int32(row_offset),
        np.float32(value_range[0]), np.float32(value_range[1]))
    return output


@keyword_checked
def enrich(image, *, textures=DEFAULT_TEXTURES, strength=0.5, seed=0, device=None,
           row_offset=0, value_range=None):
    """Add arbitrary fine texture to an image (thesis section 3.2.3).

    A post-filter for the output of any upsampler: each pixel borrows
    detail from the textures whose lookup intensity is near its own, so
    regions of different brightness get different textures and regions of
    one brightness a consistent one.

    Parameters
    ----------
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        Grey, grey+alpha, RGB or RGBA; uint8, uint16, bool or float (0-1).
    textures : sequence of str or path, default ("noise", "canvas", "paper")
        At least 2 texture sources, in any mix: ``"noise"`` (fractal value
        noise), ``"canvas"`` (a woven canvas) and ``"paper"`` (paper grain
        and fibres), generated on the device from `seed`; ``"brick"``,
        ``"grass"`` and ``"gravel"``, scikit-image's bundled photographs;
        or the path of any image file `pixmig_cl.imagefile.read_image`
        reads.  Photographs and files are converted to grey and repeated
        over the image from its top-left corner; generated textures are
        1024 x 1024 periodic tiles.  A name that is none of these must be
        an existing file.
    strength : float, default 0.5
        Scale (>= 0) of the intensity change: 1 adds Delta I as is (0-255
        scale); 0 returns a copy of the image, unchanged (texture files
        are still read and checked: a missing or damaged one is an error).
    seed : int, default 0
        Seed (0 to 2**32 - 1) of the texture order (which texture gets which
        lookup intensity, `texture_order`) and of the generated textures.
    device : str or int, optional
        Device index or name substring; see `pixmig devices`.
    row_offset : int, default 0
        Row of `image` in a larger picture enriched band by band: the
        textures continue across bands without a seam (default 0).
    value_range : (float, float), optional
        The range colours are clamped to, on the 0-1 scale.  Default: the
        image's own colour range widened to 0-1, so an in-range float image
        stays in 0-1 and values beyond it (HDR) are kept.  Bands of one
        picture should pass the whole picture's, as the CLI does.

    Returns
    -------
    ndarray
        Same shape and dtype as `image`; alpha is untouched, and fully
        transparent pixels get colour 0, no texture (at strength 0 the image
        comes back as it was).  Integer
        outputs round half to even and saturate; floats are clamped to
        `value_range` (float64 is computed in float32 on the device).

    Notes
    -----
    With m textures, lookup intensities L_i = 255 i / (m - 1) and range
    R = 256 k / (m - 1), k = 2 (Eq. 3.5), the pixel's intensity I (0-255,
    rgb2gray weights, clamped) gives weights phi_i = 1 - |L_i - I| / R
    inside the range and 0 outside (Eq. 3.4), and

        Delta I = sum_i phi_i (T_i(x, y) - mean T_i) / sum_i phi_i   (Eq. 3.3)

    is added, times ``strength / 255``, to every colour channel.  The
    thesis adds T_i itself; each texture is centred at its mean here so the
    enrichment adds detail without brightening the image by ~half the range.

    Raises
    ------
    ParameterError, ValueError
        As `upsample`'s: a bad keyword, named, before any work; an unsupported
        image; a texture file that cannot be read.

    Examples
    --------
    >>> import numpy as np
    >>> from pixmig_cl import enrich
    >>> image = np.full((32, 32, 3), 128, np.uint8)
    >>> enrich(image, strength=0.5).shape
    (32, 32, 3)
    """
    strength = check_float("strength", strength, low=0)
    seed = check_seed(seed)
    names = _check_names(textures)
    row_offset = check_int("row_offset", row_offset, low=0, high=2**31 - 1)
    check_device_spec(device)
    if value_range is not None:
        value_range = _check_range(value_range)
    colour, dtype, grey = _as_float_image(image)
    if strength == 0:  # exactly the input, float64 included (the device is float32)
        if device is not None:  # a device that does not exist is an error here too
            choose_device(device)
        return np.array(image, order="C", copy=True)  # C order, as every other path
    rows, cols, channels = colour.shape
    value_range = colour_range(colour) if value_range is None else _check_range(value_range)
    rt = get_runtime(device)
    _check_fits(rt, rows, cols, channels, 1, np.float32)
    result_buf = enrich_on_device(rt, stages.to_device(rt, colour), rows, cols, channels,
                                  textures=Textures(rt, names, seed), strength=strength,
                                  row_offset=row_offset, value_range=value_range)
    result = stages.read_result(rt, result_buf, (rows, cols, channels), _device_dtype(dtype),
                                alpha=has_alpha(channels))
    if grey:
        result = result[:, :, 0]
    if result.dtype == dtype:
        return result
    result = _as_input_dtype(result, dtype)
    if channels in (2, 4):  # alpha bit-exact for float64 too, not rounded to float32
        result[..., -1] = np.asarray(image)[..., -1]
    return result


def colour_range(colour: np.ndarray) -> tuple[float, float]:
    """(low, high) of a float image's colour channels (alpha left out), widened to 0-1."""
    colours = colour_channels(colour) if colour.ndim == 3 else colour
    if colours.size == 0:
        return 0.0, 1.0
    return min(0.0, float(colours.min())), max(1.0, float(colours.max()))


def _check_range(value_range) -> tuple[float, float]:
    """(low, high) as finite floats in order; any size (an HDR picture's own range)."""
    try:
        if isinstance(value_range, (str, bytes)):  # "01" is two characters, not a range
            raise TypeError(value_range)
        low, high = (float(v) for v in value_range)
    except (TypeError, ValueError):
        raise ParameterError(f"value_range must be a pair of numbers (low, high), got "
                             f"{value_range!r}") from None
    if not (np.isfinite(low) and np.isfinite(high) and low <= high):
        raise ParameterError(f"value_range must be finite with low <= high, got {value_range!r}")
    return low, high


__all__ = ["enrich", "enrich_on_device", "load_textures", "texture_order", "texture_weights",
           "lookup_intensities", "effective_range", "Textures", "KNOWN"]
