"""Reading and writing image files: formats, depth, and atomic writes."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np

FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG", ".tif": "TIFF", ".tiff": "TIFF",
           ".bmp": "BMP", ".webp": "WebP"}
# Depths each format stores; anything else is converted on writing.
_DEPTHS = {"PNG": (np.uint8, np.uint16), "TIFF": (np.uint8, np.uint16, np.float32),
           "JPEG": (np.uint8,), "BMP": (np.uint8,), "WebP": (np.uint8,)}
_ALPHA = {"PNG": True, "TIFF": True, "WebP": True, "BMP": False, "JPEG": False}


class ImageFileError(ValueError):
    """A file that cannot be read or written as an image; the message is one line."""


def image_format(path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ImageFileError(f"{path}: unsupported file type {suffix or '(none)'!r}; "
                             f"use one of {', '.join(sorted(FORMATS))}")
    return FORMATS[suffix]


def _png_header(path) -> tuple[int, int] | None:
    """(bit depth, colour type) of a PNG, or None if it is not one."""
    with open(path, "rb") as handle:
        head = handle.read(33)
    if len(head) < 33 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    return head[24], head[25]


def _read_png16(path) -> np.ndarray:
    import png

    width, height, rows, info = png.Reader(filename=str(path)).asDirect()
    planes = info["planes"]
    image = np.vstack([np.asarray(row, np.uint16) for row in rows])
    return image.reshape(height, width, planes) if planes > 1 else image.reshape(height, width)


def read_image(path) -> np.ndarray:
    """Read an image file as uint8, uint16 or float32, (rows, cols[, channels]).

    EXIF orientation is applied.  Raises `ImageFileError` with a one-line
    message for a missing, unreadable, truncated or empty file.
    """
    path = Path(path)
    if not path.exists():
        raise ImageFileError(f"{path}: no such file")
    if path.is_dir():
        raise ImageFileError(f"{path}: is a folder, not an image file")
    fmt = image_format(path)
    try:
        header = _png_header(path) if fmt == "PNG" else None
        if header is not None and header[0] == 16 and header[1] != 0:
            image = _read_png16(path)  # Pillow drops 16-bit colour PNGs to 8 bits
        else:
            import imageio.v3 as iio

            if fmt == "TIFF":
                image = iio.imread(path)
            else:
                image = iio.imread(path, plugin="pillow", rotate=True)
    except ImageFileError:
        raise
    except Exception as error:  # every decoder has its own exception types
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ImageFileError(f"{path}: cannot read image ({reason})") from None
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[0] == 1 and fmt == "TIFF" and image.shape[2] > 4:
        image = image[0]
    if image.ndim not in (2, 3) or image.size == 0 or (image.ndim == 3 and image.shape[2] > 4):
        raise ImageFileError(f"{path}: not a single 2-D image (shape {image.shape})")
    if image.dtype == np.bool_:
        image = image.astype(np.uint8) * 255
    elif image.dtype.kind == "f":
        image = image.astype(np.float32)
    elif image.dtype not in (np.uint8, np.uint16):
        if image.dtype.kind in "iu" and image.min() >= 0 and image.max() <= 65535:
            image = image.astype(np.uint16)
        else:
            raise ImageFileError(f"{path}: unsupported sample type {image.dtype}")
    return image


def _fit_to_format(image: np.ndarray, fmt: str, path) -> np.ndarray:
    channels = 1 if image.ndim == 2 else image.shape[2]
    if channels in (2, 4) and not _ALPHA[fmt]:
        raise ImageFileError(f"{path}: {fmt} cannot store alpha; write PNG, TIFF or WebP")
    if image.dtype.type not in _DEPTHS[fmt]:
        target = _DEPTHS[fmt][-1] if fmt != "TIFF" else np.float32
        print(f"pixmig: warning: {fmt} stores {np.dtype(target).name}; "
              f"converting from {image.dtype.name}", file=sys.stderr)
        image = convert_depth(image, target)
    if fmt == "WebP" and channels == 2:
        grey, alpha = image[..., 0], image[..., 1]
        image = np.dstack([grey, grey, grey, alpha])
    return image


def convert_depth(image: np.ndarray, dtype) -> np.ndarray:
    """Convert between uint8, uint16 and float32 (0-1) sample types."""
    dtype = np.dtype(dtype)
    if image.dtype == dtype:
        return image
    scale = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}
    value = image.astype(np.float64) / scale.get(image.dtype, 1.0)
    if dtype in scale:
        return np.clip(np.rint(value * scale[dtype]), 0, scale[dtype]).astype(dtype)
    return value.astype(dtype)


def _write_png16(handle, image: np.ndarray, compression: int):
    import png

    planes = 1 if image.ndim == 2 else image.shape[2]
    rows, cols = image.shape[:2]
    writer = png.Writer(cols, rows, greyscale=planes in (1, 2), alpha=planes in (2, 4),
                        bitdepth=16, compression=compression)
    writer.write(handle, image.reshape(rows, cols * planes))


def write_image(path, image: np.ndarray, *, quality: int = 95, compression: int = 3) -> Path:
    """Write `image` to `path` atomically: a temporary file, then a rename.

    A failure leaves no partial file behind.  Formats that cannot hold the
    image's depth get a converted copy (with a warning); alpha is never
    dropped silently.  `compression` (0-9) applies to PNG, `quality` to JPEG
    and WebP.
    """
    path = Path(path)
    fmt = image_format(path)
    if not path.parent.is_dir():
        raise ImageFileError(f"{path}: folder {path.parent} does not exist")
    image = _fit_to_format(np.asarray(image), fmt, path)
    fd, temp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix,
                                     dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            if fmt == "PNG" and image.dtype == np.uint16 and image.ndim == 3:
                _write_png16(handle, image, compression)
            else:
                import imageio.v3 as iio

                kwargs = {}
                if fmt == "PNG":
                    kwargs = {"compress_level": compression}
                elif fmt in ("JPEG", "WebP"):
                    kwargs = {"quality": quality}
                plugin = "tifffile" if fmt == "TIFF" else "pillow"
                handle.write(iio.imwrite("<bytes>", image, extension=path.suffix.lower(),
                                         plugin=plugin, **kwargs))
            handle.flush()
            os.fsync(handle.fileno())
        # mkstemp creates the file 0600; give it the mode a plain open() would.
        os.chmod(temp_name, 0o666 & ~_umask())
        os.replace(temp_name, path)
    except BaseException:
        try:
            os.unlink(temp_name)
        except OSError:
            pass
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def same_file(a, b) -> bool:
    """Whether two paths name the same file (existing or not)."""
    a, b = Path(a), Path(b)
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


__all__ = ["read_image", "write_image", "convert_depth", "ImageFileError", "FORMATS",
           "same_file"]
