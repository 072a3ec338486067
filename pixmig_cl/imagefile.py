"""Reading and writing image files: formats, depth, and atomic writes."""

from __future__ import annotations

import contextlib
import errno
import glob
import io
import logging
import os
import re
import secrets
import stat
import struct
import threading
import time
import warnings
import zlib
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows: no advisory locks, so no stale temporary is removed
    fcntl = None

import numpy as np

FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG", ".jpe": "JPEG", ".jfif": "JPEG",
           ".tif": "TIFF", ".tiff": "TIFF",
           ".bmp": "BMP", ".webp": "WebP"}
# Depths each format stores; anything else is converted on writing.
_DEPTHS = {"PNG": (np.uint8, np.uint16), "TIFF": (np.uint8, np.uint16, np.float32),
           "JPEG": (np.uint8,), "BMP": (np.uint8,), "WebP": (np.uint8,)}
_ALPHA = {"PNG": True, "TIFF": True, "WebP": True, "BMP": False, "JPEG": False}


class ImageFileError(ValueError):
    """A file that cannot be read or written as an image; the message is one line."""


class ImageWriteError(ImageFileError, OSError):
    """Writing failed (disk full, permission, ...); nothing was left behind.

    Both an `ImageFileError` (one-line message, exit code 2) and an `OSError`
    (``errno`` is the system's code, e.g. ``errno.ENOSPC``).
    """


# --- limits -------------------------------------------------------------------------------

#: Pixels (rows x cols, all channels together) an input may have: 200 megapixels.
DEFAULT_MAX_PIXELS = 200_000_000
#: Pixels an output may have: 2 gigapixels.
DEFAULT_MAX_OUTPUT_PIXELS = 2_000_000_000
_LIMITS = {"max_pixels": DEFAULT_MAX_PIXELS, "max_output_pixels": DEFAULT_MAX_OUTPUT_PIXELS}
_PILLOW_LOCK = threading.Lock()


def _limit_value(name, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be a whole number >= 0 (0 = no limit), got {value!r}")
    return int(value)


def get_limits() -> dict:
    """The limits in effect: ``{"max_pixels": ..., "max_output_pixels": ...}`` (0 = none)."""
    return dict(_LIMITS)


def set_limits(*, max_pixels=None, max_output_pixels=None) -> dict:
    """Set the limits on input and output pixel counts; return the previous ones.

    None leaves a limit as it is, 0 turns it off.  Pillow's own
    ``Image.MAX_IMAGE_PIXELS`` follows ``max_pixels``, so its decompression-bomb
    check agrees with pixmig's.
    """
    previous = get_limits()
    if max_pixels is not None:
        _LIMITS["max_pixels"] = _limit_value("max_pixels", max_pixels)
    if max_output_pixels is not None:
        _LIMITS["max_output_pixels"] = _limit_value("max_output_pixels", max_output_pixels)
    from PIL import Image

    Image.MAX_IMAGE_PIXELS = _LIMITS["max_pixels"] or None
    return previous


@contextlib.contextmanager
def limits(*, max_pixels=None, max_output_pixels=None):
    """`set_limits` for the duration of a ``with`` block, then the previous limits again."""
    previous = set_limits(max_pixels=max_pixels, max_output_pixels=max_output_pixels)
    try:
        yield get_limits()
    finally:
        set_limits(**previous)


def _megapixels(pixels: int) -> str:
    return f"{pixels / 1e6:.4g} megapixels" if pixels < 1e9 else f"{pixels / 1e9:.4g} gigapixels"


def _check_input_pixels(path, rows: int, cols: int, limit: int, pages: int = 1):
    pixels = rows * cols * pages
    if limit and pixels > limit:
        size = f"{cols}x{rows}" + (f"x{pages} pages" if pages > 1 else "")
        raise ImageFileError(
            f"{path}: image is {size} = {_megapixels(pixels)}, over the limit of "
            f"{_megapixels(limit)} (a guard against decompression bombs); raise it with "
            f"--max-pixels N (max_pixels= in Python; 0 = no limit)")


#: Largest width and height each output format can store.
_MAX_SIDE = {"JPEG": 65500, "WebP": 16383, "PNG": 2**31 - 1, "BMP": 2**31 - 1,
             "TIFF": 2**32 - 1}


def check_output_size(rows: int, cols: int, scale: int, limit: int | None = None, *,
                      path=None) -> tuple[int, int]:
    """Check that upsampling a rows x cols image by `scale` gives an output within limits.

    `limit` is the most output pixels allowed (None: the module's limit, see
    `set_limits`; 0: none).  With `path`, the output format's own largest
    width and height are checked too (JPEG 65500, WebP 16383, BMP 4 GiB).
    Returns the output's (rows, cols); raises `ImageFileError` (one line)
    before any work is done, or `ParameterError` for a scale outside 1-32.
    """
    from .upsample import _check_scale  # the one rule, with its range

    scale = _check_scale(scale)
    limit = _LIMITS["max_output_pixels"] if limit is None else _limit_value("limit", limit)
    out_rows, out_cols = int(rows) * int(scale), int(cols) * int(scale)
    pixels = out_rows * out_cols
    where = f"{path}: " if path is not None else ""
    if limit and pixels > limit:
        # At 1x (a filter, a sheet) there is no scale to blame or to lower.
        source = f" ({cols}x{rows} at {scale}x)" if scale > 1 else ""
        smaller = "use a smaller scale or " if scale > 1 else ""
        raise ImageFileError(
            f"{where}output would be {out_cols}x{out_rows} = {_megapixels(pixels)}{source}, "
            f"over the limit of {_megapixels(limit)}; {smaller}raise the limit with "
            f"--max-output-pixels N (pixmig_cl.imagefile.set_limits(max_output_pixels=N) in "
            f"Python; 0 = no limit)")
    if path is not None:
        fmt = image_format(path)
        side = _MAX_SIDE[fmt]
        if max(out_rows, out_cols) > side:
            raise ImageFileError(
                f"{where}output would be {out_cols}x{out_rows}, but {fmt} stores at most "
                f"{side} pixels a side; write TIFF or PNG"
                + (", or use a smaller scale" if scale > 1 else ""))
        if fmt == "BMP" and out_rows * ((out_cols * 3 + 3) // 4 * 4) >= 2**32 - 1024:
            raise ImageFileError(f"{where}output would be {out_cols}x{out_rows}, over BMP's "
                                 f"4 GiB file size; write TIFF or PNG")
    return out_rows, out_cols


def stores_floats(path) -> bool:
    """Whether `path`'s format keeps float samples (TIFF); the others store integers."""
    return np.float32 in _DEPTHS[image_format(path)]


def image_format(path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ImageFileError(f"{path}: unsupported file type {suffix or '(none)'!r}; "
                             f"use one of {', '.join(sorted(FORMATS))}")
    return FORMATS[suffix]


# --- reading ------------------------------------------------------------------------------

#: What a file's first bytes say it is (the extension is not trusted).
_SIGNATURES = ((b"\x89PNG\r\n\x1a\n", "PNG"), (b"\xff\xd8\xff", "JPEG"), (b"II*\x00", "TIFF"),
               (b"MM\x00*", "TIFF"), (b"II+\x00", "TIFF"), (b"MM\x00+", "TIFF"),
               (b"BM", "BMP"))
#: Formats pixmig does not read, named when a file holds one under another name.
_OTHER_SIGNATURES = ((b"GIF87a", "a GIF image"), (b"GIF89a", "a GIF image"),
                     (b"8BPS", "a Photoshop document"), (b"%PDF", "a PDF document"),
                     (b"\x00\x00\x00\x0cjP  ", "a JPEG 2000 image"),
                     (b"\xff\x4f\xff\x51", "a JPEG 2000 image"))
_HEIF_BRANDS = (b"heic", b"heix", b"mif1", b"msf1", b"avif")
#: The Pillow decoders pixmig lets run (no EPS, no Ghostscript, no fonts...).
_PILLOW_FORMATS = ("PNG", "JPEG", "BMP", "DIB", "WEBP", "TIFF")  # JPEG covers MPO
_HOW_TO_FIX_FLOATS = ("replace them with finite values first, e.g. numpy.nan_to_num(image, "
                      "nan=0.0, posinf=1.0, neginf=0.0)")


def _one_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def _reason(error: Exception, fmt: str) -> str:
    """Why a decoder failed, in words a user can act on."""
    from PIL import UnidentifiedImageError

    if isinstance(error, UnidentifiedImageError):  # its message repeats the path
        return f"not a valid {fmt} file, or damaged beyond reading"
    if isinstance(error, (TypeError, ZeroDivisionError, IndexError, KeyError, AttributeError,
                          OverflowError, struct.error)):  # a decoder tripped over nonsense
        return f"damaged {fmt} file: {type(error).__name__}: {_one_line(error)}"
    return _one_line(error)


def _sniff(path: Path) -> str:
    """The file's real format from its first bytes, after checking it can be read at all."""
    if not path.exists():
        if not path.is_symlink():
            raise ImageFileError(f"{path}: no such file")
        try:
            os.stat(path)
        except OSError as error:
            if error.errno == errno.ELOOP:
                raise ImageFileError(f"{path}: is a link that loops (it leads back to "
                                     f"itself); give the file it should point to") from None
        raise ImageFileError(f"{path}: broken symbolic link")
    if path.is_dir():
        raise ImageFileError(f"{path}: is a folder, not an image file")
    if not path.is_file():
        raise ImageFileError(f"{path}: not a regular file (a device, pipe or socket)")
    image_format(path)  # a known extension, as for writing
    if not os.access(path, os.R_OK):
        raise ImageFileError(f"{path}: cannot read the file (permission denied)")
    try:
        with open(path, "rb") as handle:
            head = handle.read(16)
    except OSError as error:
        raise ImageFileError(f"{path}: cannot read the file ({error.strerror or error})") from None
    if not head:
        raise ImageFileError(f"{path}: empty file (0 bytes), not an image")
    for signature, fmt in _SIGNATURES:
        if head.startswith(signature):
            return fmt
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "WebP"
    other = next((name for signature, name in _OTHER_SIGNATURES if head.startswith(signature)),
                 "a HEIF or AVIF image" if head[4:8] == b"ftyp" and head[8:12] in _HEIF_BRANDS
                 else None)
    if other:
        raise ImageFileError(f"{path}: holds {other}, whatever its name says, and pixmig "
                             f"does not read those; convert it to PNG or TIFF first")
    shown = head[:8].decode("latin-1")
    shown = shown if shown.isprintable() else head[:8].hex(" ")
    raise ImageFileError(f"{path}: cannot read image (not an image file: its content is not "
                         f"PNG, JPEG, TIFF, BMP or WebP; it starts with {shown!r})")


@contextlib.contextmanager
def _quiet_decoders():
    """Decoders' warnings and tifffile's log lines would break the one-line messages."""
    logger = logging.getLogger("tifffile")
    disabled = logger.disabled
    logger.disabled = True
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        logger.disabled = disabled


def _png_ihdr(path) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from a PNG's header."""
    with open(path, "rb") as handle:
        head = handle.read(33)
    if len(head) < 33 or head[12:16] != b"IHDR":
        raise ImageFileError(f"{path}: cannot read image (PNG header cut short or damaged)")
    return (int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big"),
            head[24], head[25])


def _read_png16(path) -> np.ndarray:
    # libpng through imagecodecs (a dependency) where pypng's pure-Python
    # unfiltering would take seconds a megapixel (Paeth: ~4 s/MP).  pypng
    # stays for what libpng's plain read does not do alike: a tRNS colour key,
    # Adam7 interlacing (libpng warns on stderr there), a side over 1,000,000
    # px (libpng's user limit; PNG allows it and this package writes it), and
    # an unknown critical chunk (libpng's message then came out as garbage
    # bytes).  Other libpng errors (a damaged file) are reported as they are.
    width, height, _, _ = _png_ihdr(path)
    with open(path, "rb") as handle:
        head = handle.read(33)
    interlaced = len(head) >= 33 and head[28] != 0
    types = _png_scan(path, until=b"IDAT")[0]
    unknown_critical = any(tag[:1].isupper() and tag not in (b"IHDR", b"PLTE", b"IDAT")
                           for tag in types)
    if (not interlaced and max(width, height) <= 1_000_000 and b"tRNS" not in types
            and not unknown_critical):
        image = None
        try:
            import imagecodecs

            with open(path, "rb") as handle, _libpng_quiet():
                image = imagecodecs.png_decode(handle.read())
        except ImportError:
            pass
        except UnicodeDecodeError:  # a libpng message of garbage bytes: pypng says it
            pass
        if image is not None and image.dtype == np.uint16:
            return np.ascontiguousarray(image)
    import png

    reader = png.Reader(filename=str(path))
    reader.preamble()
    # asDirect would shift the samples down to an sBIT chunk's significant bits
    # (12 of 16: 16 times darker) and keep them in uint16; the sBIT only says how
    # many bits the writer trusted, as Pillow and libpng read it.
    reader.sbit = None
    width, height, rows, info = reader.asDirect()
    planes = info["planes"]
    rows = [np.asarray(row, np.uint16) for row in rows]
    if len(rows) != height:
        raise ValueError(f"not enough image data: {len(rows)} of {height} rows")
    image = np.vstack(rows)
    return image.reshape(height, width, planes) if planes > 1 else image.reshape(height, width)


class _MutedStderr:
    """sys.stderr's stand-in while libpng decodes: writes from a decoding thread
    are dropped (libpng's warnings reach Python's sys.stderr), every other
    thread's go to the stream it replaced."""

    def __init__(self, stream):
        self.stream, self.muted = stream, set()

    def write(self, text):
        if threading.get_ident() in self.muted:
            return len(text)
        return self.stream.write(text)

    def __getattr__(self, name):
        return getattr(self.stream, name)


_MUTE_LOCK = threading.Lock()


@contextlib.contextmanager
def _libpng_quiet():
    """libpng's warnings kept off stderr in this thread only; thread-safe."""
    import sys

    me = threading.get_ident()
    with _MUTE_LOCK:
        stand_in = sys.stderr if isinstance(sys.stderr, _MutedStderr) else None
        if stand_in is None:
            stand_in = sys.stderr = _MutedStderr(sys.stderr)
        stand_in.muted.add(me)
    try:
        yield
    finally:
        with _MUTE_LOCK:
            stand_in.muted.discard(me)
            if not stand_in.muted and sys.stderr is stand_in:
                sys.stderr = stand_in.stream


#: Chunks that may carry an EXIF orientation as Pillow reads it (eXIf; ImageMagick's
#: "Raw profile type exif" text; XMP's tiff:Orientation in iTXt).
_PNG_METADATA = frozenset((b"eXIf", b"tEXt", b"zTXt", b"iTXt"))


def _png_scan(path, wanted=(), until=b"IEND"):
    """(chunk types, {type: data of its first chunk for types in `wanted`}, complete).

    Walks the chunk headers (seeking over the data) up to the first `until`
    chunk; `complete` is False where the file ends or is damaged before it.
    """
    types, found = set(), {}
    with open(path, "rb") as handle:
        handle.seek(8)
        while True:
            head = handle.read(8)
            if len(head) < 8:
                return types, found, False
            length, tag = int.from_bytes(head[:4], "big"), bytes(head[4:])
            if length > 2**31 - 1:
                return types, found, False
            types.add(tag)
            if tag == until:
                return types, found, True
            if tag in wanted and tag not in found:
                data = handle.read(length)
                if len(data) < length:
                    return types, found, False
                found[tag] = data
                handle.seek(4, os.SEEK_CUR)
            else:
                handle.seek(length + 4, os.SEEK_CUR)


def _png_damaged_chunk(path) -> str | None:
    """The type of the first chunk whose CRC does not match its data, or None.

    Decoders differ: Pillow refused a file for a damaged comment (tEXt) and
    took damaged pixel data (IDAT) silently, as zlib's own check can pass.
    A file cut short, or a length beyond the file's end, is left to the
    decoder, which says so.  Chunks are read in pieces: a 1 KB file may claim
    a 2 GiB chunk.
    """
    with open(path, "rb") as handle:
        size = os.fstat(handle.fileno()).st_size
        handle.seek(8)
        while True:
            head = handle.read(8)
            if len(head) < 8:
                return None
            length = int.from_bytes(head[:4], "big")
            if length > 2**31 - 1 or handle.tell() + length + 4 > size:
                return None
            crc = zlib.crc32(head[4:])
            left = length
            while left:
                piece = handle.read(min(left, 1 << 20))
                if not piece:
                    return None
                crc, left = zlib.crc32(piece, crc), left - len(piece)
            stored = handle.read(4)
            if len(stored) < 4:
                return None
            if crc != int.from_bytes(stored, "big"):
                return head[4:].decode("latin-1")
            if head[4:] == b"IEND":
                return None


def _check_png_chunks(path) -> None:
    damaged = _png_damaged_chunk(path)
    if damaged is not None:
        what = "pixel data" if damaged == "IDAT" else "a chunk"
        raise ImageFileError(f"{path}: damaged PNG: the CRC of {what} ({damaged}) does not "
                             f"match; re-save it from a good copy")


def _png_gamma_profile(path) -> tuple[bytes | None, float | None]:
    """(ICC profile equivalent to the PNG's gAMA and cHRM chunks, gAMA's gamma).

    Both are None where an iCCP or sRGB chunk says more, or neither chunk is
    valid; a cHRM alone is taken with sRGB's gamma (1/2.2), and a gAMA of 0
    (invalid) as none.  The profile alone is None where the chunks describe sRGB or
    chromaticities that span no colour space (see `iccprofile`).
    """
    from .iccprofile import profile_for_png

    types, found, _ = _png_scan(path, wanted=(b"gAMA", b"cHRM"), until=b"IDAT")
    if b"iCCP" in types or b"sRGB" in types:
        return None, None
    data, chrm = found.get(b"gAMA", b""), found.get(b"cHRM", b"")
    gamma = int.from_bytes(data, "big") / 100000 if len(data) == 4 else 0.0
    values = [int.from_bytes(chrm[i:i + 4], "big") / 100000 for i in range(0, 32, 4)]
    chromaticities = tuple(zip(values[::2], values[1::2])) if len(chrm) == 32 else None
    if gamma <= 0 and chromaticities is None:
        return None, None
    grey = _png_ihdr(path)[3] in (0, 4)
    profile = profile_for_png(gamma if gamma > 0 else 1 / 2.2, chromaticities, grey=grey)
    return profile, (gamma if gamma > 0 else None)


def _note_png_gamma(path, notes):
    """A note when the PNG's gAMA chunk is not sRGB's and no profile can carry it."""
    profile, gamma = _png_gamma_profile(path)
    if profile is None and gamma is not None and abs(gamma * 2.2 - 1) > 0.02:
        notes.append(f"its gAMA chunk (gamma {gamma:.4g}, not sRGB's 0.4545) is not carried to "
                     f"the output, which viewers will show as sRGB")


def _png_orientation(path, image=None, limit: int = 0, notes=None) -> int:
    """A PNG's EXIF orientation as Pillow reads it (from `image`, or opened here).

    Pillow loads (decodes) a PNG to look for an eXIf chunk after the pixels;
    a file without any chunk that could hold one is answered without Pillow.
    """
    types, _, complete = _png_scan(path)
    if complete and not types & _PNG_METADATA:
        return 1
    if image is not None:
        return _pillow_orientation(image, notes)
    try:
        with _open_pillow(path, limit) as opened:
            return _pillow_orientation(opened, notes)
    except ImageFileError:
        raise
    except Exception:  # noqa: BLE001 - Pillow cannot open it: the pixels' reader decides
        if notes is not None:
            notes.append("EXIF orientation unreadable; not applied")
        return 1


def _png_colour_key(path, image: np.ndarray, depth: int, colour: int, notes) -> np.ndarray:
    """A grey or RGB PNG's tRNS colour key as an alpha channel (0 at the key, max elsewhere).

    The key is read from the file in the file's own bit depth; grey below 8
    bits is decoded scaled to 0-255 (by Pillow), so the key is scaled alike.
    """
    if colour not in (0, 2):
        return image
    found = _png_scan(path, wanted=(b"tRNS",), until=b"IDAT")[1]
    if b"tRNS" not in found:
        return image
    data, samples = found[b"tRNS"], 1 if colour == 0 else 3
    if len(data) < 2 * samples or image.ndim != (2 if colour == 0 else 3):
        notes.append("tRNS (colour-key transparency) chunk damaged; transparency not applied")
        return image
    key = np.frombuffer(data[:2 * samples], ">u2").astype(np.int64)
    if depth < 8:
        key = np.where(key <= (1 << depth) - 1, key * (255 // ((1 << depth) - 1)), -1)
    clear = image == key[0] if colour == 0 else np.all(image == key, axis=-1)
    if not clear.any():  # nothing is transparent: no alpha to keep (JPEG stays possible)
        return image
    if image.dtype.kind == "i":  # Pillow's mode I holding 16-bit grey
        image = image.astype(np.uint16)
    alpha = np.where(clear, 0, np.iinfo(image.dtype).max).astype(image.dtype)
    notes.append(f"colour-key transparency (tRNS) read as an alpha channel "
                 f"({'grey+alpha' if colour == 0 else 'RGBA'})")
    return np.dstack([image, alpha])


def _pillow_orientation(image, notes=None) -> int:
    """EXIF orientation (1-8) as `PIL.ImageOps.exif_transpose` reads it; 1 if none.

    Unreadable EXIF gives 1, with a note in `notes` (damaged EXIF must not
    lose the picture).
    """
    try:
        value = image.getexif().get(0x0112, 1)
    except Exception:  # noqa: BLE001 - any damage in the EXIF block
        if notes is not None:
            notes.append("EXIF orientation unreadable; not applied")
        return 1
    return value if isinstance(value, int) and 1 <= value <= 8 else 1


def _tiff_orientation(page) -> int:
    """A TIFF page's orientation (tag 274; else XMP's tiff:Orientation, as Pillow reads it)."""
    try:
        value = page.tags.valueof(274)
        if value is None:
            xmp = page.tags.valueof(700)
            xmp = xmp.encode("latin-1") if isinstance(xmp, str) else bytes(xmp or b"")
            found = re.search(rb'tiff:Orientation(="|>)([0-9])', xmp)
            value = int(found[2]) if found else 1
        value = int(getattr(value, "value", value))
    except Exception:  # noqa: BLE001 - a damaged tag is ignored, like damaged EXIF
        return 1
    return value if 1 <= value <= 8 else 1


def _orient(image: np.ndarray, orientation: int) -> np.ndarray:
    """`image` turned as EXIF `orientation` says, as `PIL.ImageOps.exif_transpose` does."""
    if orientation == 2:  # mirrored left to right
        return image[:, ::-1]
    if orientation == 3:  # upside down
        return image[::-1, ::-1]
    if orientation == 4:  # mirrored top to bottom
        return image[::-1]
    if orientation == 5:  # transposed
        return image.swapaxes(0, 1)
    if orientation == 6:  # turned a quarter anticlockwise: turn it clockwise
        return np.rot90(image, -1)
    if orientation == 7:  # transversed
        return image[::-1, ::-1].swapaxes(0, 1)
    if orientation == 8:
        return np.rot90(image, 1)
    return image


def _unpremultiply(path, data: np.ndarray, colours: int) -> np.ndarray:
    """Associated (premultiplied) alpha undone: colour / alpha, rounded and clipped.

    The alpha is the sample after the `colours` colour samples; colour is 0
    where alpha is 0 (or below, in floats).  Done in pieces of rows so that the
    float64 arithmetic stays small.
    """
    if data.ndim != 3 or data.shape[2] <= colours:
        return data
    data = np.array(data, copy=True) if not data.flags.writeable else data
    if data.dtype.kind == "u":
        top, low, high = float(np.iinfo(data.dtype).max), 0.0, float(np.iinfo(data.dtype).max)
    elif data.dtype.kind == "f":
        top, high = 1.0, float(np.finfo(data.dtype).max)
        low = -high
    else:
        raise ImageFileError(f"{path}: premultiplied alpha with {data.dtype} samples is not "
                             f"supported; convert the file to 8- or 16-bit first")
    step = max(1, (1 << 20) // max(1, data.shape[1] * data.shape[2]))
    for start in range(0, data.shape[0], step):
        piece = data[start:start + step]
        alpha = piece[..., colours:colours + 1].astype(np.float64)
        colour = piece[..., :colours].astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            value = np.where(alpha > 0, colour * top / alpha, 0.0)
        if data.dtype.kind == "u":
            value = np.rint(value)
        piece[..., :colours] = np.clip(value, low, high)
    return data


def _open_pillow(path, limit: int, formats=_PILLOW_FORMATS):
    """Image.open (lazy: the header only), with Pillow's bomb check at `limit`."""
    from PIL import Image

    Image.init()  # register every plugin, or `formats` names some Pillow has not loaded
    with _PILLOW_LOCK:
        Image.MAX_IMAGE_PIXELS = limit or None
        try:
            return Image.open(path, formats=formats)
        except Image.DecompressionBombError as error:
            found = re.search(r"\((\d+) pixels\)", str(error))
            pixels = f"{_megapixels(int(found.group(1)))}, " if found else ""
            raise ImageFileError(
                f"{path}: image is {pixels}over the limit of {_megapixels(limit)} (a guard "
                f"against decompression bombs); raise it with --max-pixels N (max_pixels= "
                f"in Python; 0 = no limit)") from None
        finally:
            Image.MAX_IMAGE_PIXELS = _LIMITS["max_pixels"] or None


def _cmyk_to_rgb(cmyk: np.ndarray) -> np.ndarray:
    """Naive CMYK -> RGB, R = (1 - C)(1 - K): no ICC profile, so only approximate."""
    top = 255.0 if cmyk.dtype == np.uint8 else 65535.0 if cmyk.dtype == np.uint16 else 1.0
    ink = cmyk[..., :4].astype(np.float64) / top
    rgb = (1.0 - ink[..., :3]) * (1.0 - ink[..., 3:4]) * top
    rgb = np.rint(rgb).astype(cmyk.dtype) if top > 1 else rgb.astype(cmyk.dtype)
    return np.concatenate([rgb, cmyk[..., 4:5]], axis=-1) if cmyk.shape[-1] > 4 else rgb


_CMYK_NOTE = ("CMYK converted to RGB by the simple formula R = (1 - C)(1 - K), without "
              "colour management (approximate; convert it yourself for exact colours)")


def _cmyk_note(profiled: bool) -> str:
    """`_CMYK_NOTE`, and where the file has one, that its (CMYK) profile is not kept:
    it describes the file's inks, not the RGB result."""
    return _CMYK_NOTE + ("; its CMYK colour profile is left out" if profiled else "")


def _read_pillow(path, limit, notes, formats=_PILLOW_FORMATS, page: int = 0) -> np.ndarray:
    image = _open_pillow(path, limit, formats)
    with image:
        if page:
            image.seek(page)  # a TIFF's full-resolution page (`_tiff_page_index`)
        cols, rows = image.size
        _check_input_pixels(path, rows, cols, limit)
        if rows == 0 or cols == 0:
            raise ImageFileError(f"{path}: image has zero size ({cols}x{rows})")
        if getattr(image, "n_frames", 1) > 1 and image.format not in ("MPO", "TIFF"):
            # MPO: previews; TIFF: noted by `_note_tiff_page`, as tifffile counts pages
            notes.append(f"{image.n_frames} frames; only the first is read")
        mode = image.mode
        profiled = bool(image.info.get("icc_profile"))
        image.load()
        orientation = _pillow_orientation(image, notes)  # as ImageOps.exif_transpose
        if mode == "P" or mode == "PA":
            alpha = mode == "PA" or image.has_transparency_data
            image = image.convert("RGBA" if alpha else "RGB")
            if mode == "P" and alpha and image.getextrema()[3][0] == 255:
                # Transparency entries that no pixel uses add no alpha (JPEG stays
                # possible), as for a colour key.
                image = image.convert("RGB")
            notes.append(f"palette image read as {image.mode}")
        elif mode == "1":
            image = image.convert("L")
            notes.append("1-bit image read as 8-bit grey (0 and 255)")
        elif mode in ("RGBX", "YCbCr"):
            image = image.convert("RGB")
        elif mode == "RGBa":
            image = image.convert("RGBA")
        elif mode == "La":
            image = image.convert("LA")
        elif mode not in ("L", "LA", "RGB", "RGBA", "CMYK", "I", "F") and not mode.startswith("I;16"):
            raise ImageFileError(f"{path}: unsupported colour mode {mode}; convert the file to "
                                 f"RGB, RGBA, grey or grey+alpha first")
        array = np.asarray(image)
    if mode == "CMYK":
        array = _cmyk_to_rgb(array)
        notes.append(_cmyk_note(profiled))
    return _orient(array, orientation)


#: TIFF colour spaces read as they are; PALETTE, MINISWHITE and SEPARATED (CMYK) are converted.
_TIFF_PLAIN = ("MINISBLACK", "RGB")


def _read_tiff(path, limit, notes) -> np.ndarray:
    import tifffile

    with tifffile.TiffFile(path) as tif:
        page, rows, cols, stacked = _tiff_layout(path, tif)
        _check_input_pixels(path, rows, cols, limit)
        if rows == 0 or cols == 0:
            raise ImageFileError(f"{path}: image has zero size ({cols}x{rows})")
        if stacked:
            return tif.series[0].asarray()
        _note_tiff_page(tif, _tiff_page_index(tif), notes)
        photometric = getattr(page.photometric, "name", str(page.photometric))
        if photometric == "YCBCR":  # subsampled and packed: libtiff (through Pillow) reads it
            raise _UsePillow(photometric)
        if photometric not in _TIFF_PLAIN + ("PALETTE", "MINISWHITE", "SEPARATED"):
            raise ImageFileError(f"{path}: TIFF colour space {photometric} is not supported; "
                                 f"convert the file to RGB or grey first")
        if photometric == "SEPARATED" and (page.tags.valueof(332, 1) != 1
                                           or page.samplesperpixel < 4):
            raise ImageFileError(f"{path}: TIFF separated (ink) colour with other inks than "
                                 f"CMYK is not supported; convert it to RGB first")
        data = page.asarray()
        axes = page.axes
        if axes == "SYX":
            data, axes = np.moveaxis(data, 0, -1), "YXS"
        if axes not in ("YX", "YXS"):
            raise ImageFileError(f"{path}: TIFF page has axes {axes}; expected a 2-D image")
        if photometric != "PALETTE":  # palette indices are no intensities
            data = _full_scale(data, int(page.bitspersample), notes)
        extras = tuple(int(kind) for kind in (page.extrasamples or ()))
        colours = int(page.samplesperpixel) - len(extras)
        if extras and data.ndim == 3 and data.shape[2] == colours + len(extras):
            # Only an alpha is kept (the first, like Pillow): an "unspecified" extra
            # sample is a mask or a selection, and must not turn into transparency.
            alphas = [colours + k for k, kind in enumerate(extras) if kind in (1, 2)][:1]
            dropped = len(extras) - len(alphas)
            if dropped:
                data = data[..., list(range(colours)) + alphas]
                what = (f"{dropped} extra TIFF sample{'s' if dropped > 1 else ''} dropped: ")
                notes.append(what + ("only the colour and the first alpha are read" if alphas
                                     else "an unspecified sample (a mask or selection) is not "
                                          "transparency, so the image is read without it"))
            extras = tuple(extras[k - colours] for k in alphas)
        if extras and extras[0] == 1 and photometric in ("MINISBLACK", "RGB", "SEPARATED"):
            # associated alpha: the colour is stored multiplied by it
            data = _unpremultiply(path, data, colours)
        if photometric == "PALETTE":
            data = _apply_palette(path, data, page.colormap)
            notes.append(f"palette TIFF read as {'RGBA' if data.shape[-1] == 4 else 'RGB'}")
        elif photometric == "MINISWHITE":
            data = _invert(data)
            notes.append("min-is-white TIFF inverted to ordinary grey (black = 0)")
        elif photometric == "SEPARATED":
            data = _cmyk_to_rgb(data)
            notes.append(_cmyk_note(page.tags.valueof(34675) is not None))  # InterColorProfile
        elif data.dtype == np.bool_:
            notes.append("1-bit image read as 8-bit grey (0 and 255)")
        return _orient(data, _tiff_orientation(page))


def _full_scale(data: np.ndarray, bits: int, notes) -> np.ndarray:
    """Samples of `bits` bits (2, 4, 12, 14...) in a wider container, scaled to its range.

    tifffile unpacks a 4-bit TIFF into uint8 and a 12-bit one into uint16 as
    they are stored, 0-15 and 0-4095: read on the container's scale, white
    came out nearly black (Pillow scales 2- and 4-bit grey to 0-255 too).
    """
    container = data.dtype.itemsize * 8
    if data.dtype.kind != "u" or container > 16 or not 1 < bits < container:
        return data  # wider integers: `_normalise` reads them on the 16-bit scale
    top = float(np.iinfo(data.dtype).max)
    scaled = np.empty_like(data)
    step = max(1, (1 << 20) // max(1, data[0].size))
    for start in range(0, len(data), step):  # float64 in pieces of rows
        piece = data[start:start + step].astype(np.float64)
        scaled[start:start + step] = np.rint(np.minimum(piece * (top / ((1 << bits) - 1)), top))
    notes.append(f"{bits}-bit samples scaled to {container}-bit "
                 f"(0-{(1 << bits) - 1} = black to white)")
    return scaled


class _UsePillow(Exception):
    """A TIFF that Pillow's libtiff reads better than tifffile."""


def _tiff_layout(path, tif):
    """(first page, rows, cols, stacked): stacked is an older pixmig grey+alpha file.

    Those were written by tifffile as rows pages of cols x 2 pixels, with the
    shape in the description; they are read whole.
    """
    if not tif.pages:
        raise ImageFileError(f"{path}: TIFF file holds no image")
    page = tif.pages[_tiff_page_index(tif)]
    if not hasattr(page, "imagelength"):  # a TiffFrame: read it as a page
        page = page.aspage()
    rows, cols = int(page.imagelength), int(page.imagewidth)
    if tif.is_shaped and tif.series and len(tif.pages) > 1 and page.axes == "YX":
        shape = tuple(tif.series[0].shape)
        if len(shape) == 3 and shape[2] == 2 and shape[1:] == (rows, cols) \
                and shape[0] == len(tif.pages) and page.photometric == 1:
            return page, shape[0], shape[1], True
    return page, rows, cols, False


def _tiff_page_index(tif) -> int:
    """The first page that is not a reduced-resolution preview (NewSubfileType bit 0).

    Cameras and scanners put a thumbnail first in some files; when every page
    is one, the largest.
    """
    sizes = []
    for index, page in enumerate(tif.pages):
        if not hasattr(page, "subfiletype"):  # a TiffFrame: as its first page
            page = page.aspage()
        if not int(page.subfiletype or 0) & 1:
            return index
        sizes.append(int(page.imagelength) * int(page.imagewidth))
    return int(np.argmax(sizes)) if sizes else 0  # all previews: the largest


def _note_tiff_page(tif, index: int, notes):
    pages = len(tif.pages)
    if pages < 2:
        return
    page = tif.pages[index]
    if int(getattr(page, "subfiletype", 0) or 0) & 1:
        notes.append(f"{pages} pages, all reduced-resolution previews; page {index + 1}, the "
                     f"largest, is read")
    elif index:
        notes.append(f"{pages} pages; page {index + 1} is read, the first at full resolution "
                     f"(before it: reduced-resolution previews)")
    else:
        notes.append(f"{pages} pages; only the first is read")


def _invert(data: np.ndarray) -> np.ndarray:
    if data.dtype == np.bool_:
        return ~data
    if data.dtype.kind == "u":
        return np.iinfo(data.dtype).max - data
    return (1.0 - data).astype(data.dtype)


def _apply_palette(path, data: np.ndarray, colormap) -> np.ndarray:
    if colormap is None:
        raise ImageFileError(f"{path}: palette TIFF without a colour map")
    colormap = np.asarray(colormap)
    index = data[..., 0] if data.ndim == 3 else data
    if index.dtype.kind not in "bu" or int(index.max()) >= colormap.shape[-1]:
        raise ImageFileError(f"{path}: palette index beyond the colour map (damaged file)")
    if int(colormap.max()) < 256:  # some writers store 8-bit values
        colormap = colormap.astype(np.uint8)
    elif not np.any(colormap % 257):  # v * 257: 8-bit colours scaled exactly
        colormap = (colormap // 257).astype(np.uint8)
    elif not np.any(colormap % 256):  # v << 8 (Pillow and others)
        colormap = (colormap // 256).astype(np.uint8)
    rgb = np.moveaxis(colormap[:, index.astype(np.intp)], 0, -1)
    if data.ndim == 3 and data.shape[2] > 1:  # an extra sample: alpha
        alpha = convert_depth(data[..., 1], rgb.dtype)
        rgb = np.dstack([rgb, alpha])
    return rgb


def _header(path: Path, fmt: str, limit: int) -> tuple[int, int]:
    """(rows, cols) from the header alone, without decoding the pixels."""
    if fmt == "TIFF":
        import tifffile

        try:
            with tifffile.TiffFile(path) as tif:
                page, rows, cols, stacked = _tiff_layout(path, tif)
                turned = not stacked and _tiff_orientation(page) in (5, 6, 7, 8)
        except ImageFileError:
            raise
        except Exception as error:  # noqa: BLE001 - a damaged header of any kind
            if "imagecodecs" not in str(error) and not isinstance(error, ImportError):
                raise
        else:
            _check_input_pixels(path, rows, cols, limit)
            return (cols, rows) if turned else (rows, cols)  # as _read_tiff turns it
    if fmt == "PNG":
        width, height = _png_ihdr(path)[:2]
        _check_input_pixels(path, height, width, limit)
        _check_png_chunks(path)
    image = _open_pillow(path, limit)
    with image:
        cols, rows = image.size
        _check_input_pixels(path, rows, cols, limit)
        # As reading turns it (damaged EXIF is ignored there too): both use these helpers.
        orientation = (_png_orientation(path, image) if fmt == "PNG"
                       else _pillow_orientation(image))
        if orientation in (5, 6, 7, 8):  # EXIF turns it a quarter
            rows, cols = cols, rows
    return rows, cols


def image_size(path, *, max_pixels=None) -> tuple[int, int]:
    """(rows, cols) of an image file as `read_image` would return it, from the header only.

    Checks what `read_image` checks before decoding (the file exists, can be
    read, is an image, within `max_pixels`); a damaged file may still fail in
    `read_image`.  Use it with `check_output_size` before any work.

    Parameters
    ----------
    path : str or path-like
        An image file with one of the extensions of `FORMATS`.
    max_pixels : int, optional
        Largest rows x cols accepted; default the module's limit
        (`get_limits`), 0 = no limit.

    Returns
    -------
    (rows, cols) : tuple of int
        After the EXIF orientation is applied, as `read_image` returns it.

    Raises
    ------
    ImageFileError
        A missing, unreadable, oversized or non-image file (one line).

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from pixmig_cl.imagefile import image_size, write_image
    >>> scratch = tempfile.TemporaryDirectory()
    >>> path = pathlib.Path(scratch.name) / "wide.png"
    >>> _ = write_image(path, np.zeros((20, 30, 3), np.uint8))
    >>> image_size(path)
    (20, 30)
    >>> scratch.cleanup()
    """
    path = Path(path)
    limit = _LIMITS["max_pixels"] if max_pixels is None else _limit_value("max_pixels", max_pixels)
    fmt = _sniff(path)
    with _quiet_decoders():
        try:
            return _header(path, fmt, limit)
        except ImageFileError:
            raise
        except Exception as error:  # noqa: BLE001 - every decoder has its own exceptions
            raise ImageFileError(f"{path}: cannot read image ({_reason(error, fmt)})") from None


def read_image(path, *, max_pixels=None) -> np.ndarray:
    """Read an image file as uint8, uint16 or float32, (rows, cols[, channels]).

    The extension must be one of `FORMATS`, but the file's content decides
    how it is decoded (PNG, JPEG, TIFF, BMP or WebP).  EXIF orientation is
    applied.  Palette, 1-bit, CMYK and min-is-white images are converted to
    RGB(A) or grey, with a note on stderr.

    Parameters
    ----------
    path : str or path-like
        An image file with one of the extensions of `FORMATS`.
    max_pixels : int, optional
        Largest rows x cols accepted, checked from the header before
        decoding; default the module's limit (200 megapixels, see
        `set_limits`), 0 = no limit.

    Returns
    -------
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        uint8, uint16 or float32 as stored; 2 channels are grey + alpha,
        3 RGB, 4 RGBA.

    Raises
    ------
    ImageFileError
        With a one-line message, for a missing, unreadable, truncated, empty,
        oversized or non-image file, an unsupported colour mode, or NaN/Inf
        samples.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from pixmig_cl.imagefile import read_image, write_image
    >>> scratch = tempfile.TemporaryDirectory()
    >>> path = pathlib.Path(scratch.name) / "deep.png"
    >>> _ = write_image(path, np.full((4, 6, 4), 40000, np.uint16))   # 16-bit RGBA
    >>> image = read_image(path)
    >>> image.shape, image.dtype, int(image.max())
    ((4, 6, 4), dtype('uint16'), 40000)
    >>> scratch.cleanup()
    """
    path = Path(path)
    limit = _LIMITS["max_pixels"] if max_pixels is None else _limit_value("max_pixels", max_pixels)
    fmt = _sniff(path)
    notes: list[str] = []
    with _quiet_decoders():
        try:
            image = _decode(path, fmt, limit, notes)
        except ImageFileError:
            raise
        except MemoryError:
            raise ImageFileError(f"{path}: not enough memory to decode the image") from None
        except Exception as error:  # noqa: BLE001 - every decoder has its own exception types
            raise ImageFileError(f"{path}: cannot read image ({_reason(error, fmt)})") from None
    image = _normalise(path, np.asarray(image), notes)
    from .progress import say  # above any progress bar

    for note in notes:
        say(f"pixmig: note: {path}: {note}")
    return image


def read_icc_profile(path) -> bytes | None:
    """The file's embedded ICC colour profile, or None (also for unreadable files).

    A PNG without one whose gAMA or cHRM chunks are not sRGB's gives the
    equivalent profile (`iccprofile.profile_for_png`).  Only the header is
    read.  CMYK files give None: they are read as RGB, which their profile
    does not describe.

    Parameters
    ----------
    path : str or path-like
        An image file.

    Returns
    -------
    profile : bytes or None
        To pass to `write_image` as ``icc_profile``, so that the result
        shows the colours the input shows.
    """
    path = Path(path)
    try:
        fmt = _sniff(path)
        with _quiet_decoders():
            if fmt == "TIFF":
                import tifffile

                with tifffile.TiffFile(path) as tif:
                    page = tif.pages[_tiff_page_index(tif)]
                    profile = page.tags.valueof(34675)  # InterColorProfile
                    if getattr(page.photometric, "name", "") == "SEPARATED":
                        profile = None
            else:
                with _open_pillow(path, 0) as image:
                    profile = None if image.mode == "CMYK" else image.info.get("icc_profile")
                if fmt == "PNG" and not profile:
                    profile = _png_gamma_profile(path)[0]
    except Exception:  # noqa: BLE001 - no profile is the safe answer; read_image reports errors
        return None
    return bytes(profile) if profile else None


#: EXIF tags of the main directory that a result keeps: what describes the
#: photo (description, camera, date, artist, copyright) and the
#: pointers to the Exif and GPS directories.  Not the Orientation (the pixels
#: are turned already: a viewer would turn them again), nor a TIFF's own
#: layout tags (sizes, strips, sample format), which Pillow reports as EXIF.
_EXIF_KEPT = (0x010E, 0x010F, 0x0110, 0x0132, 0x013B, 0x8298, 0x8769, 0x8825)
#: ImageDescription written by a program, not a person: tifffile's shape JSON,
#: OME-XML, ImageJ's header (they hold the old dimensions).
_MACHINE_DESCRIPTIONS = ('{"shape"', "<?xml", "<OME", "ImageJ=")
#: JPEG quality from which the colour is kept at full resolution (4:4:4).
_FULL_CHROMA_QUALITY = 90
#: JPEG's APP1 segment holds at most 65533 bytes, "Exif\0\0" included.
_JPEG_EXIF_LIMIT = 65533
#: ... and of the Exif directory, all but the old pixel dimensions.
_EXIF_STALE = (0xA002, 0xA003)


def read_exif(path) -> bytes | None:
    """The file's EXIF block for the result (camera, date, exposure...), or None.

    Read through Pillow's header only, for JPEG, PNG, WebP and TIFF (from
    the page `read_image` reads where that page has such tags, else the
    first); only the tags that describe the photo are kept (`_EXIF_KEPT`):
    not the Orientation, which reading applies, nor the pixel dimensions.

    Parameters
    ----------
    path : str or path-like
        An image file.

    Returns
    -------
    exif : bytes or None
        To pass to `write_image` as ``exif``; None for no EXIF and for
        unreadable EXIF.
    """
    path = Path(path)
    try:
        with _quiet_decoders(), _open_pillow(path, 0) as image:
            exif = image.getexif()
            if image.format == "TIFF":
                exif = _tiff_page_exif(path, image, exif)
            if 0x8769 in exif:  # the Exif directory: where the dimensions are
                details = exif.get_ifd(0x8769)
                for tag in _EXIF_STALE:
                    details.pop(tag, None)
            for tag in list(exif):
                if tag not in _EXIF_KEPT:
                    del exif[tag]
            description = exif.get(0x010E)
            if isinstance(description, str) and description.lstrip().startswith(
                    _MACHINE_DESCRIPTIONS):
                del exif[0x010E]
            if not exif:
                return None
            data = exif.tobytes()
    except Exception:  # noqa: BLE001 - no EXIF is the safe answer; read_image reports errors
        return None
    return data if len(data) > 8 else None


def metadata_left_out(path) -> list[str]:
    """The kinds of the file's metadata that results do not carry: "XMP" and "IPTC"
    (ratings, keywords, captions, credit) where the file holds them.

    Only the header is read; an unreadable file gives [].  What is carried:
    the colour profile (`read_icc_profile`), the EXIF that describes the photo
    (`read_exif`) and the print resolution (`read_resolution`).  XMP would
    need its own copies of the orientation and sizes mended first, which a
    viewer may otherwise apply again.
    """
    try:
        with _quiet_decoders(), _open_pillow(Path(path), 0) as image:
            if image.format == "TIFF":
                tags = image.tag_v2
                xmp, iptc = 700 in tags, 33723 in tags  # XMLPacket, IPTC-NAA
            else:
                xmp = bool(image.info.get("xmp"))
                # Photoshop's APP13 holds IPTC only in its resource 0x0404; its other
                # resources (the resolution, 0x03ED, in every Photoshop JPEG) are not.
                iptc = 0x0404 in (image.info.get("photoshop") or {}) or any(
                    marker == "APP13" and b"8BIM\x04\x04" in data
                    for marker, data in getattr(image, "applist", ()))
    except Exception:  # noqa: BLE001 - read_image reports unreadable files
        return []
    return [kind for kind, held in (("XMP", xmp), ("IPTC", iptc)) if held]


def read_resolution(path) -> tuple[float, float] | None:
    """The file's print resolution, (x, y) in pixels per inch, or None.

    From a PNG's pHYs (pixels per metre), a JPEG's JFIF density (else its
    EXIF resolution tags), the resolution tags of the TIFF page `read_image`
    reads, or a BMP's header; x and y are swapped where the EXIF orientation
    turns the picture a quarter.  None where the file says nothing, gives
    only an aspect ratio, or a value that `write_image` would refuse
    (outside 1 to 1e6 dpi).  Results keep it as it is: an image upsampled
    by U then prints U times larger at the same density (`write_image`'s
    ``dpi``).

    Parameters
    ----------
    path : str or path-like
        An image file.

    Returns
    -------
    dpi : (float, float) or None
        Pixels per inch across (x) and down (y), rounded to 2 decimals (a
        PNG stores whole pixels per metre, 0.0254 dpi apart).
    """
    path = Path(path)
    try:
        found = _file_resolution(path)
    except Exception:  # noqa: BLE001 - no resolution is the safe answer; read_image reports errors
        return None
    if found is None:
        return None
    x, y = found
    # PNG and BMP store whole pixels per metre (0.0254 dpi apart): the ends of
    # the range written come back a step outside it.
    x, y = (min(max(round(float(v), 2), _MIN_DPI), _MAX_DPI)
            if _MIN_DPI - 0.03 <= v <= _MAX_DPI + 0.03 else float("nan") for v in (x, y))
    if not all(np.isfinite(v) for v in (x, y)):
        return None
    try:  # only where it matters: a PNG's orientation may need Pillow to decode it
        turned = x != y and _quarter_turned(path)
    except Exception:  # noqa: BLE001 - an unreadable orientation is not applied on reading
        turned = False
    return (y, x) if turned else (x, y)


#: The print resolutions read and written, dpi (a PNG holds up to 2**32 - 1 px per
#: metre; JPEG's JFIF whole numbers up to 65535, beyond which it is left out).
_MIN_DPI, _MAX_DPI = 1.0, 1e6


def _quarter_turned(path: Path) -> bool:
    """Whether reading turns the picture a quarter (orientation 5-8), as `_header`
    decides it."""
    fmt = image_format(path)
    with _quiet_decoders():
        if fmt == "TIFF":
            import tifffile

            with tifffile.TiffFile(path) as tif:
                page, _, _, stacked = _tiff_layout(path, tif)
                return not stacked and _tiff_orientation(page) in (5, 6, 7, 8)
        with _open_pillow(path, 0) as image:
            orientation = (_png_orientation(path, image) if fmt == "PNG"
                           else _pillow_orientation(image))
    return orientation in (5, 6, 7, 8)


def _file_resolution(path: Path):
    """(x, y) dpi as the file states it, before any orientation, or None."""
    fmt = image_format(path)
    if fmt == "PNG":
        found = _png_scan(path, wanted=(b"pHYs",), until=b"IDAT")[1].get(b"pHYs")
        if found is None or len(found) != 9 or found[8] != 1:  # unit 1: metre; 0: aspect only
            return None
        x, y = struct.unpack(">II", found[:8])
        return x * 0.0254, y * 0.0254
    if fmt == "TIFF":
        import tifffile

        with _quiet_decoders(), tifffile.TiffFile(path) as tif:
            tags = _tiff_layout(path, tif)[0].tags  # the page read_image reads
            if tags.get(282) is None or tags.get(283) is None:
                return None
            unit = tags.get(296)  # absent: inch, TIFF's default; 1: no absolute unit
            unit = 2 if unit is None else int(getattr(unit.value, "value", unit.value))
            per_inch = {2: 1.0, 3: 2.54}.get(unit)
            if per_inch is None:
                return None
            return tuple(_rational(tags.valueof(tag)) * per_inch for tag in (282, 283))
    with _quiet_decoders(), _open_pillow(path, 0) as image:
        if fmt == "JPEG":
            unit, density = image.info.get("jfif_unit"), image.info.get("jfif_density")
            if unit in (1, 2) and density:
                per_inch = 1.0 if unit == 1 else 2.54
                return tuple(float(v) * per_inch for v in density)
            exif = image.getexif()
            unit = exif.get(296, 2)
            if exif.get(282) is None or exif.get(283) is None or unit not in (2, 3):
                return None
            per_inch = 1.0 if unit == 2 else 2.54
            return float(exif[282]) * per_inch, float(exif[283]) * per_inch
        if fmt == "BMP":
            dpi = image.info.get("dpi")
            return tuple(dpi) if dpi else None
    return None  # WebP: no field


def _rational(value) -> float:
    """A TIFF RATIONAL (a (numerator, denominator) pair, or a number) as a float."""
    if isinstance(value, (tuple, list)) and len(value) == 2:
        return value[0] / value[1] if value[1] else float("nan")
    return float(value)


def _tiff_page_exif(path, image, first):
    """The EXIF of the TIFF page `read_image` reads, where it is not the first
    and has tags of its own that describe the photo; else `first` (the first
    page's: a camera may describe the photo in IFD0, its preview)."""
    try:
        import tifffile

        with tifffile.TiffFile(path) as tif:
            page = _tiff_page_index(tif)
    except Exception:  # noqa: BLE001 - Pillow opened it: its first page, as before
        return first
    if not page:
        return first
    first = {tag: first[tag] for tag in _describing(first) if tag != 0x8769}
    image.seek(page)
    exif = image.getexif()
    if not _describing(exif):
        for tag, value in first.items():  # the preview's description, not its layout
            exif[tag] = value
    return exif


def _describing(exif) -> list:
    """The tags of `exif` that describe the photo: `_EXIF_KEPT`, less an
    ImageDescription that a program wrote (tifffile's shape, OME-XML...)."""
    tags = [tag for tag in _EXIF_KEPT if tag in exif]
    description = exif.get(0x010E)
    if isinstance(description, str) and description.lstrip().startswith(_MACHINE_DESCRIPTIONS):
        tags.remove(0x010E)
    return tags


_EXIF_BULKY = (0x927C, 0x9286)  # MakerNote, UserComment: the usual bulk, the least wanted


def _without_bulky_exif(data: bytes) -> bytes | None:
    """`data` (from `read_exif`) without its maker notes and user comment, or None."""
    try:
        from PIL import Image

        exif = Image.Exif()
        exif.load(data)
        details = exif.get_ifd(0x8769)
        for tag in _EXIF_BULKY:
            details.pop(tag, None)
        return exif.tobytes()
    except Exception:  # noqa: BLE001 - then the block is left out whole
        return None


def _profile_whole(profile: bytes | None) -> bool:
    """Whether `profile` has an ICC header: 128 bytes, "acsp" at bytes 36-40."""
    return bool(profile) and len(profile) >= 128 and profile[36:40] == b"acsp"


def _profile_fits(profile: bytes | None, channels: int) -> bool:
    """Whether an ICC profile describes images of `channels` (its colour space, bytes 16-20)."""
    if not _profile_whole(profile):
        return False
    space = profile[16:20]
    return space == (b"GRAY" if channels <= 2 else b"RGB ")


def _output_profile(path, fmt: str, icc_profile: bytes | None, stored: int) -> bytes | None:
    """The profile to embed in a result of `stored` channels (WebP stores grey as
    RGB), with a warning or note where it cannot go in.  A grey profile becomes
    its RGB equivalent for RGB results (sheets, WebP); an RGB profile does not
    describe a grey result."""
    from .progress import say

    if not icc_profile:
        return None
    profile = icc_profile if _profile_fits(icc_profile, stored) else None
    if profile is None and stored >= 3 and _profile_fits(icc_profile, 1):
        from .iccprofile import grey_as_rgb

        profile = grey_as_rgb(icc_profile)
        if profile is None:
            say(f"pixmig: note: {path}: the input's grey colour profile cannot be turned into "
                f"one for this RGB result, so it is left out")
    elif profile is None:
        # A grey JPEG with an sRGB profile (some editors embed one), a Lab or CMYK
        # profile: it describes no result of these channels, so it is left out, and
        # said so (it had gone without a word).
        space = icc_profile[16:20].decode("latin-1").strip()
        kind = "grey" if stored <= 2 else "RGB"
        say(f"pixmig: note: {path}: the input's colour profile "
            + (f"is for {space} images, not for this {kind} result"
               if _profile_whole(icc_profile) and space.isprintable() and space
               else "is damaged (no ICC header)")
            + ", so it is left out")
    if profile is not None and fmt == "BMP":
        _warn(f"{path}: BMP cannot hold the input's colour profile (ICC, or a PNG's "
              f"gAMA/cHRM), so it is left out; write PNG, TIFF, JPEG or WebP to keep it")
        return None
    return profile


def _decode(path: Path, fmt: str, limit: int, notes: list) -> np.ndarray:
    if fmt == "PNG":
        width, height, depth, colour = _png_ihdr(path)
        _check_input_pixels(path, height, width, limit)
        _check_png_chunks(path)
        _note_png_gamma(path, notes)
        if depth == 16 and colour != 0:  # Pillow drops 16-bit colour PNGs to 8 bits
            if width == 0 or height == 0:
                raise ImageFileError(f"{path}: image has zero size ({width}x{height})")
            orientation = _png_orientation(path, limit=limit, notes=notes)  # pypng: no EXIF
            image = _read_png16(path)  # pypng applies tRNS itself
            if colour == 2 and image.ndim == 3 and image.shape[2] == 4:
                if np.all(image[..., 3] == 65535):
                    image = image[..., :3]  # a colour key no pixel has: nothing to keep
                else:  # as _png_colour_key says for the other depths
                    notes.append("colour-key transparency (tRNS) read as an alpha channel "
                                 "(RGBA)")
            return _orient(image, orientation)
        return _png_colour_key(path, _read_pillow(path, limit, notes), depth, colour, notes)
    if fmt == "TIFF":
        try:
            return _read_tiff(path, limit, notes)
        except ImageFileError:
            raise
        except Exception as error:  # noqa: BLE001
            missing_codec = "imagecodecs" in str(error) or isinstance(error, ImportError)
            if not isinstance(error, _UsePillow) and not missing_codec:
                raise
            notes.clear()  # a compression tifffile cannot decode alone: Pillow's libtiff can
            import tifffile

            with tifffile.TiffFile(path) as tif:
                page = _tiff_page_index(tif)
                _note_tiff_page(tif, page, notes)
                if missing_codec:
                    _check_pillow_keeps_depth(path, tif.pages[page], error)
            return _read_pillow(path, limit, notes, formats=("TIFF",), page=page)
    return _read_pillow(path, limit, notes)


def _check_pillow_keeps_depth(path, page, error):
    """Refuse a TIFF whose compression only imagecodecs decodes where Pillow,
    the fallback, would lose its depth: Pillow reads 16-bit colour as 8-bit
    without a word, and float colour not at all."""
    if not hasattr(page, "bitspersample"):  # a TiffFrame: as its page
        page = page.aspage()
    bits, samples = int(page.bitspersample), int(page.samplesperpixel)
    floats = getattr(page.sampleformat, "name", "") == "IEEEFP"
    if samples > 1 and (bits > 8 or floats):
        compression = getattr(page.compression, "name", str(page.compression))
        kind = "float" if floats else f"{bits}-bit"
        layout = "grey+alpha" if samples == 2 else "colour"
        raise ImageFileError(f"{path}: a {kind} {layout} TIFF with {compression} compression "
                             f"needs the imagecodecs package to keep its depth: pip install "
                             f"imagecodecs") from error


def _normalise(path, image: np.ndarray, notes=None) -> np.ndarray:
    if image.ndim not in (2, 3) or (image.ndim == 3 and not 1 <= image.shape[2] <= 4):
        raise ImageFileError(f"{path}: not a single 2-D image (shape {image.shape})")
    if image.size == 0:
        raise ImageFileError(f"{path}: image has zero size ({image.shape[1]}x{image.shape[0]})")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.dtype == np.bool_:
        image = image.astype(np.uint8) * 255
    elif image.dtype.kind == "f":
        image = _finite_floats(path, image)
    elif image.dtype not in (np.uint8, np.uint16):
        if image.dtype == np.int8 and image.min() >= 0:
            # An 8-bit container is on the 8-bit scale: on the 16-bit one, 0-127 is black.
            if notes is not None:
                notes.append(f"8-bit signed integer samples ({image.min()} to {image.max()}) "
                             f"read as unsigned 8-bit (0-255 = black to white)")
            image = image.astype(np.uint8)
        elif image.dtype.kind in "iu" and image.min() >= 0 and image.max() <= 65535:
            # 16-bit samples in a wider container (some scientific writers): read
            # on the 16-bit scale, and said so, since 0-250 then reads nearly black.
            if notes is not None:
                signed = "signed " if image.dtype.kind == "i" else ""
                notes.append(f"{image.dtype.itemsize * 8}-bit {signed}integer samples "
                             f"({image.min()} to {image.max()}) read on the 16-bit scale "
                             f"(0-65535 = black to white); convert the file to unsigned "
                             f"8- or 16-bit if that is not its scale")
            image = image.astype(np.uint16)
        else:
            raise ImageFileError(f"{path}: unsupported sample type {image.dtype} (values "
                                 f"{image.min()} to {image.max()}); pixmig reads unsigned 8- "
                                 f"and 16-bit integers and floats")
    return np.ascontiguousarray(image)


def _finite_floats(path, image: np.ndarray) -> np.ndarray:
    """A float `image` as float32, or ImageFileError if it holds NaN or Inf (or
    values beyond float32), which no file may hold: reading refuses them."""
    with np.errstate(over="ignore"):  # float64 beyond float32 -> inf, reported below
        image = image.astype(np.float32)
    finite = np.isfinite(image)
    if not finite.all():
        nan = int(np.isnan(image).sum())
        inf = int(image.size - finite.sum()) - nan
        what = " and ".join(part for part in (f"{nan} NaN" if nan else "",
                                              f"{inf} infinite" if inf else "") if part)
        noun = "sample" if nan + inf == 1 else "samples"
        raise ImageFileError(f"{path}: float image has {what} {noun} (or values beyond "
                             f"float32); {_HOW_TO_FIX_FLOATS}")
    return image


class ImageFileWarning(UserWarning):
    """A conversion or a loss on writing a file, whose message names the file first."""


def _warn(message: str):
    """An `ImageFileWarning` at the caller's line (`checks.warn_caller`): catchable and
    filterable in Python, one ``pixmig: warning:`` line in the CLI."""
    from .checks import warn_caller

    warn_caller(message, ImageFileWarning)


def _check_writable(path, image: np.ndarray, fmt: str):
    """Refuse, before anything is written, an array that is no image `write_image`
    can store: the encoders wrote a channels-first or 5-channel array as a
    picture of other rows (TIFF) or failed with a KeyError (PNG), NaN became
    noise in integer samples and int32 saturated.  A float TIFF keeps NaN and
    Inf as they are."""
    if image.ndim not in (2, 3) or (image.ndim == 3 and not 1 <= image.shape[2] <= 4):
        raise ImageFileError(f"{path}: an image is (rows, cols) or (rows, cols, 1-4 "
                             f"channels), got shape {image.shape}")
    if image.size == 0:
        raise ImageFileError(f"{path}: image has zero size (shape {image.shape})")
    if image.dtype.kind == "f":
        if np.float32 not in _DEPTHS[fmt]:  # converted to integers: NaN has no value
            _finite_floats(path, image)
    elif image.dtype.type not in (np.bool_, np.uint8, np.uint16):
        raise ImageFileError(f"{path}: cannot write {image.dtype} samples; give bool, uint8, "
                             f"uint16 or float (0-1) samples, e.g. image.astype(numpy.uint16)")


def formats_storing(dtype) -> tuple[str, ...]:
    """The output formats that store samples of `dtype` as they are."""
    return tuple(fmt for fmt, kinds in _DEPTHS.items() if np.dtype(dtype).type in kinds)


def check_format_holds(path, channels: int):
    """Refuse, before any work, an output format that would drop the alpha channel."""
    fmt = image_format(path)
    if channels in (2, 4) and not _ALPHA[fmt]:
        raise ImageFileError(f"{path}: {fmt} cannot store alpha; write PNG, TIFF or WebP")


def _fit_to_format(image: np.ndarray, fmt: str, path) -> np.ndarray:
    channels = 1 if image.ndim == 2 else image.shape[2]
    check_format_holds(path, channels)
    if image.dtype.type not in _DEPTHS[fmt]:
        target = _DEPTHS[fmt][-1] if fmt != "TIFF" else np.float32
        if image.dtype == np.bool_:  # two levels: 8 bits hold them (0 and 255)
            target = np.uint8
        clipped = ""
        if image.dtype.kind == "f" and np.dtype(target).kind in "ui":
            outside = int(np.count_nonzero((image < 0) | (image > 1)))
            if outside:
                clipped = (f"; {outside} samples ({100 * outside / image.size:.3g} %) lie "
                           f"outside 0-1 and are clipped")
        _warn(f"{path}: {fmt} stores {np.dtype(target).name}; converting from "
              f"{image.dtype.name}{clipped}")
        image = convert_depth(image, target)
    if fmt == "WebP" and channels == 2:
        grey, alpha = image[..., 0], image[..., 1]
        image = np.dstack([grey, grey, grey, alpha])
    return image


def _check_encoding(quality, compression, lossless):
    """The encoder options, checked: quality 1-100, compression 0-9, lossless a bool."""
    from .checks import check_bool, check_int

    return (check_int("quality", quality, low=1, high=100),
            check_int("compression", compression, low=0, high=9),
            check_bool("lossless", lossless))


def _native(image: np.ndarray) -> np.ndarray:
    """`image` in the machine's byte order (a copy only where it is not)."""
    return image if image.dtype.isnative else image.astype(image.dtype.newbyteorder("="))


def convert_depth(image: np.ndarray, dtype) -> np.ndarray:
    """Convert between uint8, uint16 and float32 (0-1) sample types.

    With alpha (2 or 4 channels), a pixel whose alpha converts to 0 in an
    integer type gets colour 0, as `upsample` stores it.
    """
    dtype = np.dtype(dtype)
    image = np.asarray(image)
    if image.dtype == dtype:
        return image
    # The scales by native type: a big-endian '>u2' is uint16 too (it saturated).
    source, dtype = image.dtype.newbyteorder("="), dtype.newbyteorder("=")
    scale = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}
    value = image.astype(np.float64) / scale.get(source, 1.0)
    if dtype in scale:
        out = np.clip(np.rint(value * scale[dtype]), 0, scale[dtype]).astype(dtype)
        if out.ndim == 3 and out.shape[2] in (2, 4):
            out[..., :-1] *= (out[..., -1:] != 0).astype(dtype)
        return out
    return value.astype(dtype)


def _atomic_write(path: Path, write) -> Path:
    """``write(handle)`` into a temporary file in `path`'s folder, then rename it onto `path`.

    A failure (disk full included) removes the temporary file and leaves any
    existing `path` as it was.  A symbolic link is written through, as ``cp``
    does: its target is replaced and the link stays.
    """
    path = _written_path(path)
    _remove_stale_temporaries(path)
    prefix = _temporary_prefix(path)
    temp_name = lock = None
    try:
        while temp_name is None:
            # Registered before it exists, so that a stop at any moment finds it:
            # masking this thread's signals would not hold them off, as they may
            # reach another thread (OpenBLAS's, PoCL's) and run here anyway.
            temp_name = str(path.parent / f"{prefix}{secrets.token_hex(_RANDOM_PART // 2)}"
                                          f"{path.suffix}")
            _WRITING.add(temp_name)
            try:
                lock = _create_exclusive(temp_name)
            except FileExistsError:  # another's file: not ours to remove
                _WRITING.discard(temp_name)
                temp_name = None
        _hold(lock)
        with open(temp_name, "wb") as handle:  # named: tifffile asks for the name
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        # The file was made 0600: give it the replaced file's mode, as cp keeps
        # it (a private 0600 result stays private), else a plain open()'s.
        os.chmod(temp_name, _kept_mode(path))
        os.replace(temp_name, path)
    except BaseException as error:
        if temp_name is not None:
            try:
                os.unlink(temp_name)
            except OSError:
                pass
        if isinstance(error, OSError) and not isinstance(error, ImageFileError):
            raise _write_error(path, error) from None
        raise
    finally:
        if temp_name is not None:
            _WRITING.discard(temp_name)
        if lock is not None:
            os.close(lock)
    return path


#: A temporary file unchanged this long, and not locked by its writer, was left
#: by a write that was killed (SIGKILL, the out-of-memory killer, a power cut).
STALE_S = 60.0


def _hold(descriptor: int) -> None:
    """Lock a temporary file for as long as it is written, so that no other
    pixmig takes it for a killed write's (`_remove_stale_temporaries`)."""
    if fcntl is not None:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # a file system without locks: such files are then kept
            pass


def _remove_stale_temporaries(path: Path) -> None:
    """Remove the temporary files that killed writes to `path` left behind: hidden,
    possibly gigabytes, and never otherwise found again (a batch skips hidden
    files).  Only one that no writer holds locked and that is `STALE_S` old."""
    if fcntl is None:
        return
    now = time.time()
    for leftover in leftover_temporaries(path):
        if str(leftover) in _WRITING:
            continue
        try:
            descriptor = os.open(leftover, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))
        except OSError:  # gone, or another user's
            continue
        try:
            if now - os.fstat(descriptor).st_mtime >= STALE_S:
                fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)  # OSError: held
                os.unlink(leftover)
        except OSError:
            pass
        finally:
            os.close(descriptor)


def _create_exclusive(name: str) -> int:
    """A new file `name`, private (0600), as a descriptor; FileExistsError if it exists."""
    return os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0),
                   0o600)


#: The temporary files `_atomic_write` is writing now, for `remove_unfinished`.
_WRITING: set[str] = set()


def remove_unfinished() -> None:
    """Remove the temporary files of the writes in progress: for a process that
    must end at once (`pixmig` stopped while kernels run), which cannot unwind
    to `_atomic_write`'s own cleanup."""
    for name in list(_WRITING):
        try:
            os.unlink(name)
        except OSError:
            pass


def _kept_mode(path: Path) -> int:
    """The permission bits of the file `path` replaces, or those a new file gets."""
    try:
        existing = os.stat(path)
    except OSError:
        return 0o666 & ~_umask()
    # The permission bits only: cp drops setuid, setgid and sticky on a write too.
    return existing.st_mode & 0o777 if stat.S_ISREG(existing.st_mode) else 0o666 & ~_umask()


_NAME_MAX = 255  # bytes in a file name on the common file systems
_RANDOM_PART = 8  # characters between a temporary name's prefix and its suffix


def _name_bytes(name: str) -> int:
    """Bytes of a file name as the file system sees it (undecodable bytes included)."""
    return len(os.fsencode(name))


def _name_max(folder: Path) -> int:
    """The longest file name, in bytes, that `folder` takes (255 where it cannot say)."""
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):  # no such folder (said elsewhere), no pathconf
        return _NAME_MAX


#: Marks pixmig's temporary names: ".photo.20240101.png" is the user's own backup.
_TEMPORARY_MARK = "pixmig-"


def _temporary_prefix(path: Path) -> str:
    """"." + `path`'s stem + ".pixmig-", the stem cut where a temporary name
    (prefix, 8 random hex digits, suffix) would be longer than the folder takes."""
    stem = path.stem
    room = (_name_max(path.parent) - _name_bytes(path.suffix) - 2 - len(_TEMPORARY_MARK)
            - _RANDOM_PART)
    while stem and _name_bytes(stem) > room:
        stem = stem[:-1]  # a whole character, or one undecodable byte
    return f".{stem}.{_TEMPORARY_MARK}"


def leftover_temporaries(path) -> list[Path]:
    """The temporary files a killed `_atomic_write` to `path` may have left."""
    path = Path(path)
    prefix = _temporary_prefix(path)
    length = len(prefix) + _RANDOM_PART + len(path.suffix)
    pattern = glob.escape(prefix) + "*" + glob.escape(path.suffix)  # a name may hold [ ] * ?
    # The mark and `secrets.token_hex`'s 8 hex digits only: others are the user's files.
    return [p for p in path.parent.glob(pattern) if len(p.name) == length
            and re.fullmatch(r"[0-9a-f]+", p.name[len(prefix):len(prefix) + _RANDOM_PART])]


def write_image(path, image: np.ndarray, *, quality: int = 95, compression: int = 3,
                icc_profile: bytes | None = None, lossless: bool = False,
                exif: bytes | None = None, dpi: tuple[float, float] | None = None) -> Path:
    """Write `image` to `path` atomically: a temporary file, then a rename.

    A failure leaves no partial file behind.  Formats that cannot hold the
    image's depth get a converted copy (with a warning); alpha is never
    dropped silently.

    Parameters
    ----------
    path : str or path-like
        The output; its extension (one of `FORMATS`) chooses the format.
    image : ndarray, shape (rows, cols) or (rows, cols, channels)
        bool, uint8, uint16 or float (0-1); 1 channel is grey, 2 grey +
        alpha, 3 RGB, 4 RGBA.
    quality : int, optional
        JPEG and lossy WebP quality, 1-100.  From 90 up, JPEG keeps the
        colour at full resolution (4:4:4); below, it halves it both ways
        (4:2:0, Pillow's default).
    compression : int, optional
        PNG compression level, 0-9.
    icc_profile : bytes, optional
        Embedded in PNG, JPEG, WebP and TIFF files when it describes the
        image's colour space (RGB or grey); else dropped, with a warning
        where the format cannot hold one (BMP).
    lossless : bool, optional
        Lossless WebP (every format but JPEG is lossless anyway).
    exif : bytes, optional
        From `read_exif`; goes into PNG, JPEG and WebP files.
    dpi : (float, float), optional
        Print resolution (x, y) in pixels per inch, from `read_resolution`;
        goes into PNG (pHYs), JPEG (JFIF: whole numbers, left out with a note
        above 65535), TIFF and BMP files. WebP has no field for it. From 1
        to 1e6.

    Returns
    -------
    path : Path
        The file written.

    Raises
    ------
    ImageFileError
        One line, before anything is written, for an unknown extension, a
        missing or read-only folder, alpha in a format without it (JPEG,
        BMP), a picture larger than the format holds, or an array that is no
        picture: not (rows, cols[, 1-4 channels]), samples other than bool,
        uint8, uint16 or float, or NaN or Inf where the format stores
        integers (a float TIFF keeps them).
    ParameterError
        A bad `quality`, `compression` or `lossless`.
    ImageWriteError
        Writing failed (disk full, permission...); nothing is left behind.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from pixmig_cl.imagefile import write_image
    >>> scratch = tempfile.TemporaryDirectory()
    >>> folder = pathlib.Path(scratch.name)
    >>> write_image(folder / "ramp.png", np.tile(np.arange(8, dtype=np.uint8), (4, 1))).name
    'ramp.png'
    >>> write_image(folder / "ramp.jpg", np.zeros((4, 8, 4), np.uint8))
    Traceback (most recent call last):
    ...
    pixmig_cl.imagefile.ImageFileError: .../ramp.jpg: JPEG cannot store alpha; write PNG, TIFF or WebP
    >>> scratch.cleanup()
    """
    quality, compression, lossless = _check_encoding(quality, compression, lossless)
    dpi = _check_dpi(dpi)
    path = Path(path)
    fmt = image_format(path)
    check_output_path(path)
    image = _native(np.asarray(image))
    _check_writable(path, image, fmt)
    if image.ndim == 3 and image.shape[2] == 1:
        # One channel is grey: tifffile read (4, 9, 1) as 4 planes of 9 x 1, and
        # Pillow refuses one channel for JPEG, BMP and WebP.
        image = image[..., 0]
    if image.ndim >= 2:  # the encoders' own errors are cryptic, or two lines
        check_output_size(image.shape[0], image.shape[1], 1, 0, path=path)
    image = _fit_to_format(image, fmt, path)
    channels = 1 if image.ndim == 2 else image.shape[2]
    profile = _output_profile(path, fmt, icc_profile, 3 if fmt == "WebP" else channels)
    if exif and fmt == "JPEG" and len(exif) > _JPEG_EXIF_LIMIT:
        slim = _without_bulky_exif(exif)
        if slim is not None and len(slim) <= _JPEG_EXIF_LIMIT:
            _warn(f"{path}: the input's EXIF ({len(exif)} bytes) is larger than JPEG can "
                  f"hold ({_JPEG_EXIF_LIMIT}), so its maker notes and user comment are left "
                  f"out and the rest is kept; write PNG or WebP to keep all")
            exif = slim
        else:
            _warn(f"{path}: the input's EXIF ({len(exif)} bytes) is larger than JPEG can "
                  f"hold ({_JPEG_EXIF_LIMIT}), so it is left out; write PNG or WebP to keep it")
            exif = None

    def write(handle):
        if fmt == "PNG":
            _write_png_rows(handle, image.shape, image.dtype, [image], compression, profile,
                            exif, dpi)
            return
        import imageio.v3 as iio

        kwargs = {}
        if fmt == "WebP" and lossless:
            kwargs = {"lossless": True, "exact": True}  # keep colour under alpha 0 too
        elif fmt in ("JPEG", "WebP"):
            kwargs = {"quality": quality}
            if fmt == "JPEG" and quality >= _FULL_CHROMA_QUALITY:
                # An upsampler's colour edges are its point: 4:2:0 blurs them
                # (an astronaut at 4x: 41.6 dB from the result against 44.6).
                kwargs["subsampling"] = 0
        elif image.ndim == 3 and image.shape[2] == 2:  # grey + alpha, not 2-px pages
            kwargs = {"photometric": "minisblack", "planarconfig": "contig",
                      "extrasamples": ["unassalpha"]}
        if profile is not None and fmt in ("JPEG", "WebP"):
            kwargs["icc_profile"] = profile
        if exif and fmt in ("JPEG", "WebP"):
            kwargs["exif"] = exif
        elif profile is not None and fmt == "TIFF":
            kwargs["iccprofile"] = profile
        if dpi and fmt == "JPEG" and max(dpi) > 65535:
            from .progress import say

            say(f"pixmig: note: {path}: a print resolution of {max(dpi):g} dpi is more than "
                f"JPEG's JFIF header holds (65535), so it is left out")
        elif dpi and fmt in ("JPEG", "BMP"):
            kwargs["dpi"] = dpi
        elif dpi and fmt == "TIFF":
            kwargs.update(resolution=dpi, resolutionunit="INCH")
        if fmt == "TIFF":
            kwargs.update(_TIFF_TAGS)
        plugin = "tifffile" if fmt == "TIFF" else "pillow"
        handle.write(iio.imwrite("<bytes>", image, extension=path.suffix.lower(),
                                 plugin=plugin, **kwargs))

    return _atomic_write(path, write)


#: No tifffile description ('{"shape": [...]}', which photo tools show as the
#: caption) and pixmig as the Software tag, not "tifffile.py".
_TIFF_TAGS = {"metadata": None, "software": "pixmig-cl"}


def write_image_bands(path, shape, dtype, bands, *, quality: int = 95,
                      compression: int = 3, icc_profile: bytes | None = None,
                      lossless: bool = False, exif: bytes | None = None,
                      dpi: tuple[float, float] | None = None) -> Path:
    """Write an image that arrives as row bands, top to bottom, atomically.

    PNG and TIFF are written band by band, so the whole image is never in
    memory; the other formats are assembled first.

    Parameters
    ----------
    path : str or path-like
        The output; its extension chooses the format.
    shape : tuple of int
        The whole image's (rows, cols) or (rows, cols, channels).
    dtype : dtype
        The whole image's sample type.
    bands : iterable of ndarray
        Arrays of ``(band rows,) + shape[1:]``, top to bottom, rows adding
        up to ``shape[0]``.
    quality, compression, icc_profile, lossless, exif, dpi
        As for `write_image`, as are the depth conversion and the alpha rule.

    Returns
    -------
    path : Path
        The file written.

    Raises
    ------
    ImageFileError, ImageWriteError, ParameterError
        As for `write_image`; ImageFileError also when the bands do not make
        an image of `shape`.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from pixmig_cl.imagefile import read_image, write_image_bands
    >>> scratch = tempfile.TemporaryDirectory()
    >>> path = pathlib.Path(scratch.name) / "bands.png"
    >>> bands = (np.full((2, 5), 60 * k, np.uint8) for k in range(3))
    >>> _ = write_image_bands(path, (6, 5), np.uint8, bands)
    >>> read_image(path)[:, 0].tolist()
    [0, 0, 60, 60, 120, 120]
    >>> scratch.cleanup()
    """
    quality, compression, lossless = _check_encoding(quality, compression, lossless)
    dpi = _check_dpi(dpi)
    path = Path(path)
    fmt = image_format(path)
    check_output_path(path)
    shape = tuple(int(n) for n in shape)
    dtype = np.dtype(dtype).newbyteorder("=")  # the encoders test native types
    bands = _checked_bands(bands, shape, path)
    if fmt not in ("PNG", "TIFF"):
        whole = np.empty(shape, dtype)
        row = 0
        for band in bands:
            whole[row:row + len(band)] = band
            row += len(band)
        return write_image(path, whole, quality=quality, compression=compression,
                           icc_profile=icc_profile, lossless=lossless, exif=exif, dpi=dpi)
    # The target depth (and the alpha check) as write_image decides them, warned once.
    target = _fit_to_format(np.zeros((1, 1) + shape[2:], dtype), fmt, path).dtype
    clipped = [0]

    def converted():
        for band in bands:
            band = np.asarray(band)
            if band.dtype.kind == "f" and target.kind in "ui":  # as convert_depth sees it
                clipped[0] += int(np.count_nonzero((band < 0) | (band > 1)))
            yield convert_depth(band, target)

    channels = 1 if len(shape) == 2 else shape[2]
    profile = _output_profile(path, fmt, icc_profile, channels)

    def write(handle):
        if fmt == "PNG":
            _write_png_rows(handle, shape, target, converted(), compression, profile, exif, dpi)
        else:
            _write_tiff_rows(handle, shape, target, converted(), profile, dpi)

    written = _atomic_write(path, write)
    if clipped[0]:
        _warn(f"{path}: {clipped[0]} samples ({100 * clipped[0] / max(np.prod(shape), 1):.3g} "
              f"%) lay outside 0-1 and were clipped")
    return written


def _checked_bands(bands, shape, path):
    """`bands` in native byte order, each checked against `shape` as it comes.

    Without the check a PNG took bands adding up to too few or too many rows
    without a word, and JPEG kept np.empty's garbage in the missing rows.
    """
    row = 0
    for band in bands:
        band = _native(np.asarray(band))
        if band.ndim != len(shape) or band.shape[1:] != shape[1:]:
            raise ImageFileError(f"{path}: a band of shape {band.shape} does not fit an image "
                                 f"of shape {shape}; each band must be (rows,) + {shape[1:]}")
        row += band.shape[0]
        if row > shape[0]:
            raise ImageFileError(f"{path}: the bands hold more than the image's {shape[0]} "
                                 f"rows")
        yield band
    if row != shape[0]:
        raise ImageFileError(f"{path}: the bands hold {row} rows, but the image has "
                             f"{shape[0]}")


_PNG_COLOUR_TYPES = {1: 0, 2: 4, 3: 2, 4: 6}  # channels -> PNG colour type
_IDAT_BYTES = 1 << 20
_PNG_CHUNK_ROWS = 64


def _png_chunk(handle, tag: bytes, data: bytes):
    handle.write(struct.pack(">I", len(data)))
    handle.write(tag)
    handle.write(data)
    handle.write(struct.pack(">I", zlib.crc32(data, zlib.crc32(tag)) & 0xFFFFFFFF))


def _deflate_piece(data, level: int) -> bytes:
    """Raw deflate of one piece, ended on a byte boundary so that pieces concatenate."""
    packer = zlib.compressobj(level, zlib.DEFLATED, -15)
    return packer.compress(data) + packer.flush(zlib.Z_SYNC_FLUSH)


def _row_pieces(bands, rows: int):
    """The rows of `bands` regrouped into pieces of `rows` rows (the last may be shorter)."""
    held, count = [], 0
    for band in bands:
        start = 0
        while start < len(band):
            take = min(rows - count, len(band) - start)
            held.append(band[start:start + take])
            count += take
            start += take
            if count == rows:
                yield held[0] if len(held) == 1 else np.concatenate(held)
                held, count = [], 0
    if held:
        yield np.concatenate(held)


def _png_pieces(shape, dtype, bands):
    """The filtered PNG scanlines, `_PNG_CHUNK_ROWS` rows at a time, however banded.

    Every row uses the Up filter (the byte difference to the row above):
    upsampled images change slowly from row to row, so it compresses well at
    low zlib levels, and NumPy computes it fast.
    """
    cols = shape[1]
    channels = 1 if len(shape) == 2 else shape[2]
    wide = np.dtype(dtype) == np.uint16
    previous = np.zeros(cols * channels * (2 if wide else 1), np.uint8)
    for rows in _row_pieces(bands, _PNG_CHUNK_ROWS):
        raw = np.ascontiguousarray(rows, ">u2" if wide else np.uint8)
        raw = raw.reshape(len(raw), -1).view(np.uint8)
        filtered = np.empty((len(raw), raw.shape[1] + 1), np.uint8)
        filtered[:, 0] = 2  # Up
        np.subtract(raw[:1], previous[None], out=filtered[:1, 1:])
        np.subtract(raw[1:], raw[:-1], out=filtered[1:, 1:])
        previous = raw[-1].copy()
        yield filtered


def _write_png_rows(handle, shape, dtype, bands, compression: int, icc_profile=None,
                    exif=None, dpi=None):
    """PNG written band by band: 8 or 16 bits, grey, grey+alpha, RGB or RGBA.

    The zlib stream is made like pigz makes it: pieces of rows are deflated
    independently, in parallel threads (zlib releases the GIL, and the
    device keeps computing the next band meanwhile), each ended with a sync
    flush so that they join into one valid stream; the checksum is computed
    in order.  A piece starts without the previous piece's history, which
    costs well under 1 % of the size.
    """
    import concurrent.futures
    from collections import deque

    rows, cols = shape[:2]
    channels = 1 if len(shape) == 2 else shape[2]
    depth = 16 if np.dtype(dtype) == np.uint16 else 8
    handle.write(b"\x89PNG\r\n\x1a\n")
    _png_chunk(handle, b"IHDR", struct.pack(">IIBBBBB", cols, rows, depth,
                                            _PNG_COLOUR_TYPES[channels], 0, 0, 0))
    if icc_profile:
        _png_chunk(handle, b"iCCP", b"ICC profile\0\0" + zlib.compress(icc_profile))
    if exif:  # eXIf holds the TIFF-format block, without JPEG's "Exif\0\0" prefix
        _png_chunk(handle, b"eXIf", exif[6:] if exif.startswith(b"Exif\0\0") else exif)
    if dpi:  # pixels per metre, unit 1
        _png_chunk(handle, b"pHYs", struct.pack(">IIB", *(round(v / 0.0254) for v in dpi), 1))
    level = int(compression)
    workers = max(1, min(os.cpu_count() or 1, 8))
    checksum = 1
    pending, size = [b"\x78\x01" if level < 2 else b"\x78\x9c"], 2

    def emit(data: bytes):
        nonlocal pending, size
        pending.append(data)
        size += len(data)
        if size >= _IDAT_BYTES:
            _png_chunk(handle, b"IDAT", b"".join(pending))
            pending, size = [], 0

    with concurrent.futures.ThreadPoolExecutor(workers) as pool:
        queue = deque()
        for piece in _png_pieces(shape, dtype, bands):
            checksum = zlib.adler32(piece, checksum)
            queue.append(pool.submit(_deflate_piece, piece, level))
            while len(queue) > 2 * workers:  # bounded memory, output in order
                emit(queue.popleft().result())
        while queue:
            emit(queue.popleft().result())
    ending = zlib.compressobj(level, zlib.DEFLATED, -15).flush(zlib.Z_FINISH)
    emit(ending + struct.pack(">I", checksum & 0xFFFFFFFF))
    _png_chunk(handle, b"IDAT", b"".join(pending))
    _png_chunk(handle, b"IEND", b"")


_TIFF_PIECE_BYTES = 4 << 20


def _write_tiff_rows(handle, shape, dtype, bands, icc_profile=None, dpi=None):
    """Uncompressed TIFF (BigTIFF past 4 GB) written band by band with tifffile.

    The pixels reach tifffile as bytes, pieces of at most `_TIFF_PIECE_BYTES`,
    so that it writes them with ``handle.write``: given arrays, it writes
    them with ``ndarray.tofile``, which loses a full disk's error (the
    file came out truncated and was reported written).  The file's size is
    checked against the pixel data as well.
    """
    import tifffile

    shape = tuple(shape)
    if len(shape) == 3 and shape[2] == 1:
        # One grey page: without tifffile's description a (rows, cols, 1) shape
        # reads back as `rows` pages of (cols, 1).
        shape = shape[:2]
        bands = (np.asarray(band).reshape(np.shape(band)[:2]) for band in bands)
    channels = 1 if len(shape) == 2 else shape[2]
    wire = np.dtype(dtype).newbyteorder("<")
    nbytes = int(np.prod(shape)) * wire.itemsize
    row_bytes = max(1, nbytes // max(1, shape[0]))
    step = max(1, _TIFF_PIECE_BYTES // row_bytes)
    extra = dict(_TIFF_TAGS)
    if channels in (2, 4):
        extra["extrasamples"] = ("unassalpha",)
    if icc_profile:
        extra["iccprofile"] = icc_profile
    if dpi:
        extra.update(resolution=dpi, resolutionunit="INCH")

    def pieces():
        for band in bands:
            band = np.asarray(band)
            if band.dtype.newbyteorder("<") != wire or band.shape[1:] != tuple(shape[1:]):
                raise ValueError(f"a band of {band.dtype} {band.shape[1:]} does not fit an "
                                 f"image of {np.dtype(dtype)} {tuple(shape)}")
            for start in range(0, len(band), step):
                yield np.ascontiguousarray(band[start:start + step], wire).tobytes()

    with tifffile.TiffWriter(handle, bigtiff=nbytes > 2**32 - 2**25, byteorder="<") as tif:
        tif.write(pieces(), shape=tuple(shape), dtype=wire,
                  photometric="rgb" if channels >= 3 else "minisblack",
                  planarconfig="contig" if channels > 1 else None, **extra)
    handle.flush()
    try:
        size = os.fstat(handle.fileno()).st_size
    except (AttributeError, ValueError, io.UnsupportedOperation):  # not a real file
        return
    if size < nbytes:
        raise OSError(errno.EIO, f"the file came out {size} bytes long, shorter than its "
                                 f"{nbytes} bytes of pixels (is the disk full?)")


def _check_dpi(dpi):
    """`dpi` as (x, y) floats, or None; a ParameterError unless two numbers
    from `_MIN_DPI` to `_MAX_DPI`."""
    if dpi is None:
        return None
    from .checks import ParameterError, _is_number

    try:
        x, y = dpi
    except (TypeError, ValueError):
        raise ParameterError(f"dpi must be (x, y) pixels per inch, got {dpi!r}") from None
    if not all(_is_number(v) and np.isfinite(v) and _MIN_DPI <= v <= _MAX_DPI
               for v in (x, y)):
        raise ParameterError(f"dpi must be two numbers from {_MIN_DPI:g} to {_MAX_DPI:g}, "
                             f"got {dpi!r}")
    return float(x), float(y)


def _write_error(path, error: OSError) -> ImageWriteError:
    """One line for a failed write (disk full, permission, ...); keeps the errno."""
    reason = error.strerror or _one_line(error)
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        reason += "; free some space and try again"
    failure = ImageWriteError(f"{path}: cannot write ({reason}); nothing was written")
    failure.errno = error.errno
    return failure


def check_output_path(path) -> Path:
    """Check, before any work, that an image can be written at `path`.

    Raises `ImageFileError` (one line) for a name longer than the folder
    takes, an unknown extension, a path that is a folder, a missing folder,
    or a folder without write permission.
    """
    path = Path(path)
    name_max, length = _name_max(path.parent), _name_bytes(path.name)
    if length > name_max:
        raise ImageFileError(f"{path.name[:24]}...{path.suffix}: the file name is {length} "
                             f"bytes, but folder {path.parent} takes at most {name_max}; "
                             f"give a shorter name")
    if path.is_dir():
        raise ImageFileError(f"{path}: is a folder; give the output a file name, such as "
                             f"{path / 'result.png'}")
    if path.exists() and not path.is_file():
        # A pipe or device would be replaced by a regular file (the rename).
        raise ImageFileError(f"{path}: is not a regular file (a pipe, socket or device); "
                             f"give the output a file name")
    fmt = image_format(path)
    target = _written_path(path)
    if target != path and FORMATS.get(target.suffix.lower(), fmt) != fmt:
        # Written through, as cp does, the link's name would put one format's
        # bytes into a file whose name says another.
        raise ImageFileError(f"{path}: is a link to {target}, a {FORMATS[target.suffix.lower()]} "
                             f"name, and {fmt} would be written into it; give {target} or "
                             f"another output")
    parent = target.parent
    if not parent.is_dir():
        # The nearest part of the folder that exists: a file there (a.png/sub/out.png)
        # is what to blame, and no mkdir -p can make the folder.
        blocker = next((p for p in (parent, *parent.parents) if p.exists()), None)
        if blocker is not None and not blocker.is_dir():
            raise ImageFileError(f"{path}: {blocker} is a file, not a folder; give the output "
                                 f"another folder")
        raise ImageFileError(f"{path}: {parent} does not exist; make it first (mkdir -p) or "
                             f"give an existing folder")
    why = folder_write_problem(parent)
    if why:
        raise ImageFileError(f"{path}: cannot write in folder {parent} ({why})")
    return path


def folder_write_problem(folder) -> str | None:
    """Why no file can be made in the existing `folder`, or None if one can."""
    if os.access(folder, os.W_OK | os.X_OK):
        return None
    try:
        read_only = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):
        read_only = False
    return "a read-only file system" if read_only else "permission denied"


def _written_path(path: Path) -> Path:
    """The file a write to `path` replaces: a symbolic link's target, as ``cp`` writes."""
    if not path.is_symlink():
        return path
    try:
        return path.resolve(strict=True)
    except FileNotFoundError:  # a dangling link: its target is created
        return Path(os.path.realpath(path))
    except (RuntimeError, OSError):  # a loop (RuntimeError before Python 3.13)
        raise ImageFileError(f"{path}: is a symbolic link that loops; remove it or give "
                             f"another output") from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def same_file(a, b) -> bool:
    """Whether two paths name the same file (existing or not)."""
    a, b = Path(a), Path(b)
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    try:
        return a.resolve() == b.resolve()
    except (RuntimeError, OSError):  # a symbolic link loop names no file
        return False


__all__ = ["check_format_holds", "stores_floats", "read_icc_profile", "read_exif",
           "read_resolution", "read_image", "write_image", "write_image_bands",
           "convert_depth", "ImageFileError", "FORMATS", "same_file", "ImageWriteError", "image_size", "check_output_size",
           "check_output_path", "set_limits", "get_limits", "limits", "DEFAULT_MAX_PIXELS",
           "DEFAULT_MAX_OUTPUT_PIXELS"]
