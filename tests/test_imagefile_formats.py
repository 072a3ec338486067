"""imagefile: what files mean, kept on reading and writing.

A TIFF that does not fit on the disk fails like a PNG (exit 2, no file); a
TIFF's premultiplied (associated) alpha is undone; a PNG's tRNS colour key
becomes an alpha channel; EXIF orientation is applied on every reading path
(Pillow, pypng for 16-bit colour PNGs, tifffile), and `image_size` agrees with
the image `read_image` returns.  Pillow, or pypng where Pillow cannot read the
file right, is the reference.
"""

import errno
import re
import io
import os
import struct
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path

import numpy as np
import pytest

from pixmig_cl import cli, imagefile
from pixmig_cl.imagefile import (ImageWriteError, image_size, read_image, write_image,
                                 write_image_bands)

from .patterns import FullDisk as _FullDisk

ROOT = Path(__file__).resolve().parents[1]


def run(argv, capsys):
    code = cli.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_error_line(err, notes=False):
    """The one error line in `err` (with `notes`, after any ``pixmig: note:`` lines)."""
    lines = [line for line in err.splitlines() if line.strip()
             and not (notes and line.startswith("pixmig: note: "))]
    assert len(lines) == 1 and lines[0].startswith("pixmig: error: "), err
    return lines[0]


def files(folder: Path) -> dict:
    """Every file under `folder`, hidden ones too, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


# --- 1. a TIFF on a full disk ----------------------------------------------------------

def _fill_up_at(monkeypatch, room):
    real_open = open

    def opener(name, mode="r", *args, **kwargs):
        handle = real_open(name, mode, *args, **kwargs)
        return _FullDisk(handle, room) if "w" in mode else handle

    monkeypatch.setattr(imagefile, "open", opener, raising=False)


@pytest.mark.parametrize("dtype, channels", [(np.uint8, 3), (np.uint8, 1), (np.uint16, 4),
                                             (np.float32, 2)])
def test_tiff_bands_on_a_full_disk_raise_and_leave_nothing(tmp_path, rng, monkeypatch, dtype,
                                                           channels):
    shape = (640, 640) if channels == 1 else (640, 640, channels)
    image = rng.integers(0, 256, shape).astype(dtype)
    out = tmp_path / "out.tif"
    out.write_bytes(b"the previous result, which must survive")
    _fill_up_at(monkeypatch, 64 << 10)  # the tester's 64 KiB tmpfs
    with pytest.raises(ImageWriteError) as info:
        write_image_bands(out, shape, dtype, (image[r:r + 100] for r in range(0, 640, 100)))
    assert info.value.errno == errno.ENOSPC
    assert "No space left on device; free some space" in str(info.value)
    assert files(tmp_path) == {"out.tif": b"the previous result, which must survive"}


def test_cli_tiff_on_a_full_disk_exits_2_and_writes_nothing(tmp_path, rng, monkeypatch,
                                                            capsys):
    source = tmp_path / "in.png"
    imagefile.write_image(source, rng.integers(0, 256, (80, 80, 3), dtype=np.uint8))
    before = files(tmp_path)
    _fill_up_at(monkeypatch, 64 << 10)
    code, _, err = run(["upsample", source, tmp_path / "out.tif", "-s", "8", "-m", "nearest"],
                       capsys)
    assert code == 2, err
    assert "out.tif: cannot write (No space left on device" in one_error_line(err)
    assert files(tmp_path) == before  # no output, no temporary file


class _LosesData(_FullDisk):
    """A file that takes everything, but stores only the first `room` bytes: no error."""

    def write(self, data):
        data = bytes(data)
        kept, self.room = data[:self.room], max(0, self.room - len(data))
        self.handle.write(kept)
        return len(data)


def test_a_tiff_shorter_than_its_pixels_is_not_reported_written(tmp_path, rng, monkeypatch):
    """The size check behind the writes: a file that came out short is an error too."""
    real_open = open
    monkeypatch.setattr(imagefile, "open", lambda name, mode="r", *a, **k: (
        _LosesData(real_open(name, mode, *a, **k), 4096) if "w" in mode
        else real_open(name, mode, *a, **k)), raising=False)
    image = rng.integers(0, 256, (200, 200, 3), dtype=np.uint8)
    with pytest.raises(ImageWriteError, match="shorter than its 120000 bytes of pixels"):
        write_image_bands(tmp_path / "out.tif", image.shape, image.dtype, [image])
    assert list(tmp_path.iterdir()) == []


_LIMITED_WRITE = textwrap.dedent("""
    import resource, signal, sys
    import numpy as np
    from pixmig_cl.imagefile import ImageWriteError, write_image_bands

    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG)
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 << 10, 64 << 10))
    image = np.random.default_rng(1).integers(0, 256, (640, 640, 3)).astype(np.uint8)
    try:
        write_image_bands(sys.argv[1], image.shape, image.dtype,
                          (image[r:r + 64] for r in range(0, 640, 64)))
    except ImageWriteError as error:
        print("refused:", error)
        sys.exit(2)
    print("written")
""")


@pytest.mark.skipif(not hasattr(os, "fork"), reason="RLIMIT_FSIZE is POSIX")
def test_tiff_write_failing_in_the_kernel_is_reported(tmp_path):
    """A real write(2) failure, no simulation: a process whose files may not pass 64 KiB."""
    out = tmp_path / "out.tif"
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE="1")
    done = subprocess.run([sys.executable, "-c", _LIMITED_WRITE, str(out)], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "out.tif: cannot write (File too large" in done.stdout
    assert list(tmp_path.iterdir()) == []


# --- 2. premultiplied (associated) alpha in TIFFs --------------------------------------

def _unpremultiplied(data, top):
    """The reference: colour * top / alpha, rounded (floats: not) and clipped; 0 at alpha 0."""
    data = data.astype(np.float64)
    colour, alpha = data[..., :-1], data[..., -1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        value = np.where(alpha > 0, colour * top / alpha, 0.0)
    if top > 1:
        value = np.clip(np.rint(value), 0, top)
    return np.concatenate([value, alpha], axis=-1)


def test_associated_alpha_uint8_is_undone_like_pillow(tmp_path):
    import tifffile
    from PIL import Image

    colour, alpha = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
    rgba = np.dstack([colour, colour // 2, 255 - colour, alpha]).astype(np.uint8)
    path = tmp_path / "premultiplied.tif"
    tifffile.imwrite(path, rgba, photometric="rgb", extrasamples=["assocalpha"])
    result = read_image(path)
    assert result.dtype == np.uint8 and result.shape == rgba.shape
    assert np.array_equal(result, _unpremultiplied(rgba, 255))
    assert tuple(result[100, 128]) == (199, 100, 255, 128)  # the tester's 100 -> 199
    assert not result[alpha == 0][:, :3].any() and np.array_equal(result[..., 3], alpha)
    pillow = np.asarray(Image.open(path)).astype(int)  # Pillow truncates, we round
    assert np.abs(result.astype(int) - pillow).max() <= 1

    grey = np.dstack([colour, alpha]).astype(np.uint8)
    tifffile.imwrite(path, grey, photometric="minisblack", planarconfig="contig",
                     extrasamples=["assocalpha"])
    result = read_image(path)
    assert np.array_equal(result, _unpremultiplied(grey, 255))
    pillow = np.asarray(Image.open(path).convert("LA")).astype(int)
    seen = alpha > 0  # where alpha is 0, Pillow's La -> LA keeps the colour; we store 0
    assert np.abs(result.astype(int) - pillow)[seen].max() <= 1

    tifffile.imwrite(path, rgba, photometric="rgb", extrasamples=["unassalpha"])
    assert np.array_equal(read_image(path), rgba)  # straight alpha stays as it is


@pytest.mark.parametrize("dtype, channels, planar", [(np.uint16, 4, False), (np.uint16, 2, False),
                                                     (np.uint16, 4, True), (np.float32, 4, False),
                                                     (np.float32, 2, False)])
def test_associated_alpha_16bit_and_float_is_undone(tmp_path, rng, dtype, channels, planar):
    import tifffile

    shape = (9, 11, channels)
    if dtype == np.float32:
        top = 1.0
        data = rng.random(shape, dtype=np.float32)
        data[..., -1] = rng.choice([0.0, 0.25, 0.5, 1.0], shape[:2])
        data[..., :-1] *= data[..., -1:]  # premultiplied: colour <= alpha
    else:
        top = 65535
        alpha = rng.integers(0, 65536, shape[:2])
        alpha[0, :4] = (0, 1, 2, 65535)
        colour = (rng.random(shape[:2] + (channels - 1,)) * alpha[..., None]).astype(np.int64)
        data = np.dstack([colour, alpha]).astype(np.uint16)
        data[0, 0, 0] = 7  # colour under alpha 0: invalid, and read as 0
    path = tmp_path / "premultiplied.tif"
    stored = np.moveaxis(data, -1, 0) if planar else data
    tifffile.imwrite(path, stored, photometric="rgb" if channels == 4 else "minisblack",
                     planarconfig="separate" if planar else "contig",
                     extrasamples=["assocalpha"])
    result = read_image(path)
    assert result.dtype == dtype and result.shape == shape
    want = _unpremultiplied(data, top)
    if dtype == np.float32:
        np.testing.assert_allclose(result, want, rtol=1e-6, atol=1e-7)
    else:
        assert np.array_equal(result, want)
        assert tuple(result[0, 0, :-1]) == (0,) * (channels - 1)
    assert not result[result[..., -1] == 0][:, :-1].any()


# --- 3. PNG colour-key transparency (tRNS) ---------------------------------------------

def _png_with_key(path, rng, greyscale, bitdepth):
    import png

    top = (1 << bitdepth) - 1
    planes = 1 if greyscale else 3
    values = rng.integers(0, top + 1, (10, 12, planes))
    key = tuple(int(v) for v in values[3, 4])  # a colour that is in the image
    values[:2, :3] = key
    kwargs = {"transparent": key[0] if greyscale else key}
    with open(path, "wb") as handle:
        png.Writer(12, 10, greyscale=greyscale, bitdepth=bitdepth, **kwargs).write(
            handle, values.reshape(10, -1).astype(np.uint16 if bitdepth > 8 else np.uint8))
    clear = np.all(values == np.array(key), axis=-1)
    return values, clear


@pytest.mark.parametrize("greyscale, bitdepth", [(False, 8), (True, 8), (True, 16), (False, 16),
                                                 (True, 1), (True, 2), (True, 4)])
def test_png_colour_key_becomes_alpha(tmp_path, rng, capsys, greyscale, bitdepth):
    import png
    from PIL import Image

    path = tmp_path / "key.png"
    values, clear = _png_with_key(path, rng, greyscale, bitdepth)
    result = read_image(path)
    dtype = np.uint16 if bitdepth == 16 else np.uint8
    top = np.iinfo(dtype).max
    assert result.dtype == dtype and result.shape == (10, 12, 2 if greyscale else 4)
    assert clear.sum() >= 6 and not clear.all()
    assert np.array_equal(result[..., -1], np.where(clear, 0, top))
    scale = 255 // ((1 << bitdepth) - 1) if bitdepth < 8 else 1
    assert np.array_equal(result[..., :-1], values * scale)  # the colour as it was
    # pypng applies tRNS too (in the file's bit depth): the same alpha
    _, _, rows, info = png.Reader(filename=str(path)).asDirect()
    direct = np.vstack([np.asarray(row, np.uint16) for row in rows]).reshape(10, 12, -1)
    assert info["alpha"] and np.array_equal(direct[..., -1] != 0, ~clear)
    if bitdepth == 8:  # and Pillow, converting to an alpha mode
        pillow = np.asarray(Image.open(path).convert("LA" if greyscale else "RGBA"))
        assert np.array_equal(result, pillow)
    assert "colour-key transparency (tRNS) read as an alpha channel" in capsys.readouterr().err


@pytest.mark.parametrize("greyscale, bitdepth", [(False, 8), (True, 8), (False, 16), (True, 16)])
def test_a_colour_key_no_pixel_has_adds_no_alpha(tmp_path, capsys, greyscale, bitdepth):
    """Nothing is transparent, so nothing is to keep: JPEG output stays possible."""
    import png

    planes = 1 if greyscale else 3
    values = np.full((6, 7, planes), 90, np.uint16 if bitdepth == 16 else np.uint8)
    path = tmp_path / "opaque-key.png"
    with open(path, "wb") as handle:
        png.Writer(7, 6, greyscale=greyscale, bitdepth=bitdepth,
                   transparent=7 if greyscale else (7, 7, 7)).write(handle, values.reshape(6, -1))
    result = read_image(path)
    assert result.shape == ((6, 7) if greyscale else (6, 7, 3))
    assert "tRNS" not in capsys.readouterr().err
    code, _, err = run(["upsample", path, tmp_path / "out.jpg", "-s", "2", "-m", "nearest"],
                       capsys)
    assert code == 0, err


def test_cli_keeps_colour_key_transparency(tmp_path, rng, capsys):
    path = tmp_path / "key.png"
    _, clear = _png_with_key(path, rng, greyscale=False, bitdepth=8)
    out = tmp_path / "out.png"
    code, _, err = run(["upsample", path, out, "-s", "2", "-m", "nearest", "-q"], capsys)
    assert code == 0, err
    result = read_image(out)
    assert result.shape == (20, 24, 4)
    assert np.array_equal(result[::2, ::2, 3] == 0, clear)
    code, _, err = run(["upsample", path, tmp_path / "out.jpg", "-s", "2", "-m", "nearest"],
                       capsys)  # the alpha is not dropped silently
    assert code == 2 and "JPEG cannot store alpha" in one_error_line(err, notes=True)
    assert not (tmp_path / "out.jpg").exists()
    for already in ("rgb16", "palette"):  # these kept their transparency before, still do
        source = tmp_path / f"{already}.png"
        if already == "rgb16":
            _png_with_key(source, rng, greyscale=False, bitdepth=16)
        else:
            from PIL import Image

            image = Image.fromarray(rng.integers(0, 4, (6, 6), dtype=np.uint8), "P")
            image.putpalette([255, 0, 0, 0, 255, 0, 0, 0, 255, 9, 9, 9])
            image.save(source, transparency=3)
        assert read_image(source).shape[2] == 4


# --- 4. EXIF orientation on every path, and image_size agrees ---------------------------

def _exif(orientation: int) -> bytes:
    from PIL import Image

    exif = Image.Exif()
    exif[0x0112] = orientation
    data = exif.tobytes()
    return data[6:] if data.startswith(b"Exif\0\0") else data


def _chunk(tag: bytes, data: bytes) -> bytes:
    return (struct.pack(">I", len(data)) + tag + data
            + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))


def _with_orientation(png_bytes: bytes, orientation: int, where: str) -> bytes:
    """The PNG with its orientation in an eXIf chunk before or after the pixels, or in
    ImageMagick's "Raw profile type exif" text chunk (Pillow reads all three)."""
    if where == "text":
        data = b"Exif\0\0" + _exif(orientation)
        text = f"\nexif\n{len(data):8}\n{data.hex()}\n".encode()
        chunk = _chunk(b"tEXt", b"Raw profile type exif\0" + text)
    else:
        chunk = _chunk(b"eXIf", _exif(orientation))
    at = 33 if where != "after" else png_bytes.rindex(b"IEND") - 4
    return png_bytes[:at] + chunk + png_bytes[at:]


def _picture(rng, rows=5, cols=8, channels=3):
    """Small, wider than tall, and with no symmetry: every orientation differs."""
    return rng.integers(0, 256, (rows, cols, channels), dtype=np.uint8)


def _pillow_turned(path):
    from PIL import Image, ImageOps

    with Image.open(path) as image:
        return np.asarray(ImageOps.exif_transpose(image))


@pytest.mark.parametrize("where", ["before", "after", "text"])
@pytest.mark.parametrize("orientation", range(2, 9))
def test_16bit_colour_png_orientation_like_pillow(tmp_path, rng, orientation, where):
    import png

    picture = _picture(rng)
    eight, deep = tmp_path / "eight.png", tmp_path / "deep.png"
    buffer = io.BytesIO()
    png.Writer(8, 5, greyscale=False, bitdepth=8).write(buffer, picture.reshape(5, -1))
    eight.write_bytes(_with_orientation(buffer.getvalue(), orientation, where))
    buffer = io.BytesIO()
    png.Writer(8, 5, greyscale=False, bitdepth=16).write(
        buffer, (picture.astype(np.uint16) * 257).reshape(5, -1))
    deep.write_bytes(_with_orientation(buffer.getvalue(), orientation, where))
    want = _pillow_turned(eight)
    assert want.shape != picture.shape or not np.array_equal(want, picture)
    assert np.array_equal(read_image(eight), want)
    result = read_image(deep)
    assert result.dtype == np.uint16 and np.array_equal(result, want.astype(np.uint16) * 257)
    assert image_size(deep) == result.shape[:2] == image_size(eight)


@pytest.mark.parametrize("orientation", range(2, 9))
@pytest.mark.parametrize("kind", ["rgb8", "grey16", "rgba8"])
def test_tiff_orientation_like_pillow(tmp_path, rng, orientation, kind):
    """tifffile's reading turned like Pillow's (libtiff) reading of the same picture.

    The reference is an LZW copy that Pillow writes and reads through libtiff:
    Pillow 13 reading an uncompressed grey or RGBA TIFF with orientation 5-8
    swaps the size but not the pixels.
    """
    import tifffile
    from PIL import Image

    picture = _picture(rng, channels=4 if kind == "rgba8" else 3)
    if kind == "grey16":
        picture = picture[..., 0].astype(np.uint16) * 257 + 3
    path, copy = tmp_path / "turned.tif", tmp_path / "pillow.tif"
    tifffile.imwrite(path, picture, photometric="minisblack" if kind == "grey16" else "rgb",
                     extrasamples=["unassalpha"] if kind == "rgba8" else None,
                     extratags=[(274, "H", 1, orientation, True)])
    Image.fromarray(picture).save(copy, compression="tiff_lzw", exif=b"Exif\0\0" + _exif(orientation))
    want = _pillow_turned(copy)
    assert want.shape[:2] == ((8, 5) if orientation >= 5 else (5, 8))
    result = read_image(path)
    assert result.dtype == picture.dtype and np.array_equal(result, want)
    assert image_size(path) == result.shape[:2]


def test_tiff_xmp_orientation_like_pillow(tmp_path, rng):
    import tifffile

    picture = _picture(rng)
    path = tmp_path / "xmp.tif"
    xmp = b'<x:xmpmeta><rdf:Description tiff:Orientation="6"/></x:xmpmeta>'
    tifffile.imwrite(path, picture, photometric="rgb", extratags=[(700, "B", len(xmp), xmp, True)])
    want = _pillow_turned(path)
    assert want.shape == (8, 5, 3)
    assert np.array_equal(read_image(path), want) and image_size(path) == (8, 5)


def _every_path(tmp_path, rng, orientation):
    """A file for each reading path, the same picture turned by `orientation`."""
    import png
    import tifffile
    from PIL import Image

    picture = _picture(rng, rows=16, cols=24)
    exif = b"Exif\0\0" + _exif(orientation)
    made = {}

    def pillow(name, image, **save):
        made[name] = tmp_path / name
        image.save(made[name], exif=exif, **save)

    pillow("photo.jpg", Image.fromarray(picture), quality=95)
    pillow("photo.webp", Image.fromarray(picture), lossless=True)
    pillow("rgb8.png", Image.fromarray(picture))
    pillow("grey16.png", Image.fromarray(picture[..., 0].astype(np.uint16) * 257))
    pillow("pillow.tif", Image.fromarray(picture))  # orientation in the TIFF's own tags
    pillow("ycbcr.tif", Image.fromarray(picture).convert("YCbCr"))  # read by Pillow's libtiff
    buffer = io.BytesIO()
    png.Writer(24, 16, greyscale=False, bitdepth=16).write(
        buffer, (picture.astype(np.uint16) * 257).reshape(16, -1))
    made["rgb16.png"] = tmp_path / "rgb16.png"  # read by pypng
    made["rgb16.png"].write_bytes(_with_orientation(buffer.getvalue(), orientation, "before"))
    made["tifffile.tif"] = tmp_path / "tifffile.tif"  # read by tifffile
    tifffile.imwrite(made["tifffile.tif"], picture.astype(np.float32) / 255, photometric="rgb",
                     extratags=[(274, "H", 1, orientation, True)])
    return made


@pytest.mark.parametrize("orientation", [5, 6, 7, 8])  # the ones that swap the sides
def test_image_size_agrees_with_read_image_on_every_path(tmp_path, rng, orientation):
    for name, path in _every_path(tmp_path, rng, orientation).items():
        shape = read_image(path).shape
        assert shape[:2] == (24, 16), name
        assert image_size(path) == shape[:2], name
        if name not in ("rgb16.png", "tifffile.tif"):  # Pillow reads these right
            assert _pillow_turned(path).shape[:2] == shape[:2], name


# ---- TIFF extra samples and previews, palettes, gamma, output links ----

def test_an_unspecified_tiff_sample_is_not_read_as_alpha(tmp_path, rng, capsys):
    import tifffile

    colour = rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)
    mask = np.zeros((12, 16, 1), np.uint8)
    mask[:, :5] = 255  # a saved selection: 0 must not make colour vanish
    tifffile.imwrite(tmp_path / "sel.tif", np.concatenate([colour, mask], 2),
                     photometric="rgb", extrasamples=["unspecified"])
    image = read_image(tmp_path / "sel.tif")
    assert np.array_equal(image, colour)
    assert "1 extra TIFF sample dropped: an unspecified sample" in capsys.readouterr().err
    # Alpha, then a mask: the alpha stays, the mask goes.
    tifffile.imwrite(tmp_path / "both.tif", np.concatenate([colour, 255 - mask, mask], 2),
                     photometric="rgb", extrasamples=["unassalpha", "unspecified"])
    assert np.array_equal(read_image(tmp_path / "both.tif"),
                          np.concatenate([colour, 255 - mask], 2))
    assert "only the colour and the first alpha are read" in capsys.readouterr().err
    # Grey and a mask; and a plain RGBA TIFF keeps its alpha with nothing said.
    tifffile.imwrite(tmp_path / "grey.tif", np.dstack([colour[..., 0], mask[..., 0]]),
                     photometric="minisblack", extrasamples=["unspecified"])
    assert np.array_equal(read_image(tmp_path / "grey.tif"), colour[..., 0])
    capsys.readouterr()
    tifffile.imwrite(tmp_path / "rgba.tif", np.concatenate([colour, mask], 2), photometric="rgb")
    assert np.array_equal(read_image(tmp_path / "rgba.tif"), np.concatenate([colour, mask], 2))
    assert capsys.readouterr().err == ""


def test_a_tiff_preview_page_is_skipped(tmp_path, rng, capsys):
    import tifffile

    photo = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    with tifffile.TiffWriter(tmp_path / "thumb.tif") as tif:
        tif.write(photo[::4, ::4], subfiletype=1, photometric="rgb")  # reduced resolution
        tif.write(photo, photometric="rgb", iccprofile=b"x" * 16,
                  extratags=[(274, "H", 1, 6, False)])  # Orientation 6: turned
    image = read_image(tmp_path / "thumb.tif")
    assert np.array_equal(image, np.rot90(photo, -1))
    assert image.shape[:2] == image_size(tmp_path / "thumb.tif")
    assert imagefile.read_icc_profile(tmp_path / "thumb.tif") == b"x" * 16
    assert "page 2 is read, the first at full resolution" in capsys.readouterr().err


def test_a_palette_transparency_no_pixel_uses_adds_no_alpha(tmp_path, rng, capsys):
    from PIL import Image

    palette = Image.fromarray(rng.integers(0, 256, (10, 12, 3), dtype=np.uint8)).quantize(100)
    used = int(np.asarray(palette)[0, 0])
    palette.save(tmp_path / "unused.png", transparency=200)  # index 200: no pixel has it
    palette.save(tmp_path / "used.png", transparency=used)
    unused = read_image(tmp_path / "unused.png")
    assert unused.shape == (10, 12, 3)
    assert np.array_equal(unused, np.asarray(palette.convert("RGB")))
    used_image = read_image(tmp_path / "used.png")
    assert used_image.shape == (10, 12, 4) and used_image[0, 0, 3] == 0
    code, _, err = run(["upsample", tmp_path / "unused.png", tmp_path / "out.jpg", "-s", "2"],
                       capsys)
    assert code == 0, err


def _png_chunk(tag, data):
    return (struct.pack(">I", len(data)) + tag + data
            + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))


def _png_with_gamma(path, gamma_chunk: int | None, extra: bytes = b"", *, grey=False,
                    chromaticities=None):
    """A 4x4 8-bit PNG (RGB, or grey) with a gAMA chunk and optional cHRM ((x, y) x4)."""
    samples = 1 if grey else 3
    rows = b"".join(b"\0" + bytes([0, 64, 128, 255] * samples) for _ in range(4))
    body = _png_chunk(b"IHDR", struct.pack(">IIBBBBB", 4, 4, 8, 0 if grey else 2, 0, 0, 0))
    body += extra
    if gamma_chunk is not None:
        body += _png_chunk(b"gAMA", struct.pack(">I", gamma_chunk))
    if chromaticities is not None:
        body += _png_chunk(b"cHRM", b"".join(struct.pack(">I", round(v * 100000))
                                              for xy in chromaticities for v in xy))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + body + _png_chunk(b"IDAT", zlib.compress(rows))
                     + _png_chunk(b"IEND", b""))


def _to_srgb(profile: bytes, values, grey=False) -> np.ndarray:
    """8-bit `values` of a picture in `profile`, converted to sRGB by LittleCMS."""
    from PIL import Image, ImageCms

    source = ImageCms.ImageCmsProfile(io.BytesIO(profile))
    transform = ImageCms.buildTransform(source, ImageCms.createProfile("sRGB"),
                                        "L" if grey else "RGB", "RGB")
    picture = np.array([values], np.uint8)
    return np.asarray(ImageCms.applyTransform(Image.fromarray(picture), transform))[0]


@pytest.mark.parametrize("gamma", [100000, 45455, None])
def test_a_gamma_that_is_not_srgb_is_carried_not_noted(tmp_path, capsys, gamma):
    """Only a gamma that is not sRGB's gets a profile; none gets a note."""
    _png_with_gamma(tmp_path / "g.png", gamma)
    assert read_image(tmp_path / "g.png").shape == (4, 4, 3)
    assert capsys.readouterr().err == ""
    assert (imagefile.read_icc_profile(tmp_path / "g.png") is not None) == (gamma == 100000)


@pytest.mark.parametrize("grey", [False, True])
def test_a_linear_png_becomes_a_gamma_1_profile(tmp_path, grey):
    """gAMA 1.0 (a linear render): linear 0.5 is sRGB 0.7354 (188) and 64/255 is
    0.5370 (137), as LittleCMS converts the profile the PNG gets."""
    _png_with_gamma(tmp_path / "g.png", 100000, grey=grey)
    profile = imagefile.read_icc_profile(tmp_path / "g.png")
    assert profile[16:20] == (b"GRAY" if grey else b"RGB ")
    values = [128, 64, 255, 0] if grey else [[128] * 3, [64] * 3, [255, 0, 0], [0, 0, 255]]
    srgb = _to_srgb(profile, values, grey)
    assert np.array_equal(srgb[:2], [[188] * 3, [137] * 3]), srgb
    if not grey:  # sRGB's own primaries: saturated colours stay where they were
        assert np.abs(srgb[2:].astype(int) - [[255, 0, 0], [0, 0, 255]]).max() <= 1, srgb


def test_chromaticities_give_the_colorants_of_the_published_profile():
    """cHRM with Adobe RGB (1998)'s primaries and D65 gives its ICC profile's
    D50 colorants (rXYZ 0.6097559 0.3111145 0.0194702 ...) within 1e-3; sRGB's
    give sRGB's (0.4360747 0.2225045 0.0139322 ...)."""
    from pixmig_cl.iccprofile import SRGB_CHROMATICITIES, colorants

    adobe = ((0.3127, 0.3290), (0.64, 0.33), (0.21, 0.71), (0.15, 0.06))
    published = {adobe: [[0.6097559, 0.2052401, 0.1492240], [0.3111145, 0.6256561, 0.0632314],
                         [0.0194702, 0.0608902, 0.7448387]],
                 SRGB_CHROMATICITIES: [[0.4360747, 0.3850649, 0.1430804],
                                       [0.2225045, 0.7168786, 0.0606169],
                                       [0.0139322, 0.0971045, 0.7141733]]}
    for chromaticities, matrix in published.items():
        white, found = colorants(chromaticities)
        np.testing.assert_allclose(found, matrix, atol=1e-3)
        np.testing.assert_allclose(found.sum(axis=1), [0.9642, 1.0, 0.8249], atol=1e-6)
        np.testing.assert_allclose(white, [0.9505, 1.0, 1.0890], atol=1e-3)


def test_a_wide_gamut_png_keeps_its_primaries(tmp_path):
    """Adobe RGB's primaries at gamma 1/2.2: LittleCMS converts colours as the
    published D65 matrices do (Adobe RGB to XYZ, XYZ to linear sRGB; both
    whites are D65), within 2 levels; with sRGB's primaries they would stay."""
    adobe = ((0.3127, 0.3290), (0.64, 0.33), (0.21, 0.71), (0.15, 0.06))
    _png_with_gamma(tmp_path / "g.png", 45455, chromaticities=adobe)
    profile = imagefile.read_icc_profile(tmp_path / "g.png")
    assert b"cHRM" in profile
    colours = np.array([[128, 64, 32], [40, 160, 90], [128, 128, 128]])
    adobe_to_xyz = np.array([[0.5767309, 0.1855540, 0.1881852], [0.2973769, 0.6273491, 0.0752741],
                             [0.0270343, 0.0706872, 0.9911085]])
    xyz_to_srgb = np.array([[3.2404542, -1.5371385, -0.4985314],
                            [-0.9692660, 1.8760108, 0.0415560],
                            [0.0556434, -0.2040259, 1.0572252]])
    linear = np.clip((xyz_to_srgb @ adobe_to_xyz @ ((colours / 255.0) ** (563 / 256)).T).T, 0, 1)
    encoded = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    expected = np.round(encoded * 255)
    found = _to_srgb(profile, colours.tolist()).astype(int)
    assert np.abs(found - expected).max() <= 2, (found, expected)
    assert np.abs(found[:2] - colours[:2]).max() >= 10  # the primaries matter here


@pytest.mark.parametrize("extra", [b"sRGB", b"iCCP"])
def test_a_gamma_beside_srgb_or_a_profile_gives_no_made_profile(tmp_path, extra):
    from PIL import ImageCms

    if extra == b"sRGB":
        chunk = _png_chunk(b"sRGB", b"\0")
    else:
        embedded = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
        chunk = _png_chunk(b"iCCP", b"x\0\0" + zlib.compress(embedded))
    _png_with_gamma(tmp_path / "g.png", 100000, extra=chunk)
    profile = imagefile.read_icc_profile(tmp_path / "g.png")
    assert profile is None if extra == b"sRGB" else profile == embedded


def test_unusable_chromaticities_leave_the_gamma_noted(tmp_path, capsys):
    """Primaries on one line span no colour space: no profile, and the old note."""
    flat = ((0.3127, 0.3290), (0.6, 0.3), (0.4, 0.3), (0.2, 0.3))
    _png_with_gamma(tmp_path / "g.png", 100000, chromaticities=flat)
    assert imagefile.read_icc_profile(tmp_path / "g.png") is None
    read_image(tmp_path / "g.png")
    assert "gAMA chunk (gamma 1, not sRGB's 0.4545) is not carried" in capsys.readouterr().err


@pytest.mark.parametrize("gamma", [1.0, 1 / 1.8])
def test_a_grey_profile_as_rgb_shows_grey_pixels_the_same(gamma):
    """LittleCMS converts (g, g, g) in the RGB equivalent as g in the grey
    profile, within 1 level; the RGB one's curves are the grey one's kTRC."""
    from pixmig_cl.iccprofile import _tags, grey_as_rgb, profile_for_png

    grey = profile_for_png(gamma, grey=True)
    rgb = grey_as_rgb(grey)
    assert rgb[16:20] == b"RGB " and _tags(rgb)[b"gTRC"] == _tags(grey)[b"kTRC"]
    values = list(range(0, 256, 15))
    as_grey = _to_srgb(grey, values, grey=True).astype(int)
    as_rgb = _to_srgb(rgb, [[v] * 3 for v in values]).astype(int)
    assert np.abs(as_grey - as_rgb).max() <= 1, (as_grey, as_rgb)
    assert grey_as_rgb(profile_for_png(1.0, grey=False)) is None  # not a grey profile
    assert grey_as_rgb(grey[:140]) is None  # its tag table cut short


@pytest.mark.parametrize("command", [["compare", "-s", "2", "--methods", "bicubic", "-o"],
                                     ["lattice", "-s", "2"]])
def test_a_linear_grey_pngs_profile_reaches_an_rgb_sheet(tmp_path, capsys, command):
    """A sheet of a grey input is RGB: it gets the grey profile's RGB equivalent
    (it had been dropped without a word)."""
    from pixmig_cl.iccprofile import grey_as_rgb

    _png_with_gamma(tmp_path / "g.png", 100000, grey=True)
    argv = [command[0], tmp_path / "g.png"] + command[1:] + [tmp_path / "sheet.png", "-q"]
    if command[0] == "lattice":
        argv = [command[0], tmp_path / "g.png", tmp_path / "sheet.png"] + command[1:] + ["-q"]
    code, _, err = run(argv, capsys)
    assert code == 0, err
    assert read_image(tmp_path / "sheet.png").shape[-1] == 3
    assert imagefile.read_icc_profile(tmp_path / "sheet.png") == \
        grey_as_rgb(imagefile.read_icc_profile(tmp_path / "g.png"))


@pytest.mark.parametrize("chrm, gamma, expect", [
    ([0.00094, 0.00002, 0.0001, 0.00001, 19903.38866, 4.58999, 0.10081, 0.03869], 100000, "note"),
    ([0.3127, 0.329, 0.64, 0.33, 0.21, 0.71, 0.15, 0.06], None, "profile"),
    (None, 0, None)])
def test_odd_gamma_and_chromaticity_chunks(tmp_path, capsys, chrm, gamma, expect):
    """Out-of-range cHRM values (once a 'damaged PNG' error) leave the gamma noted;
    a cHRM without gAMA is taken with sRGB's gamma; a gAMA of 0 is invalid, ignored."""
    pairs = None if chrm is None else tuple(zip(chrm[::2], chrm[1::2]))
    _png_with_gamma(tmp_path / "g.png", gamma, chromaticities=pairs)
    assert read_image(tmp_path / "g.png").shape == (4, 4, 3)
    err = capsys.readouterr().err
    assert ("is not carried" in err) == (expect == "note"), err
    profile = imagefile.read_icc_profile(tmp_path / "g.png")
    assert (profile is not None) == (expect == "profile")
    if expect == "profile":  # Adobe RGB's primaries at gamma 1/2.2, not sRGB's
        shown = _to_srgb(profile, [[128, 64, 32]])[0].astype(int)
        assert np.abs(shown - [128, 64, 32]).max() >= 10, shown


@pytest.mark.parametrize("suffix", [".png", ".tif", ".jpg", ".webp"])
def test_a_linear_pngs_profile_reaches_every_output(tmp_path, capsys, suffix):
    _png_with_gamma(tmp_path / "g.png", 100000)
    code, _, err = run(["upsample", tmp_path / "g.png", tmp_path / f"out{suffix}", "-s", "2",
                        "-q"], capsys)
    assert code == 0, err
    assert imagefile.read_icc_profile(tmp_path / f"out{suffix}") == \
        imagefile.read_icc_profile(tmp_path / "g.png")


def test_a_gamma_beside_an_srgb_chunk_is_not_noted(tmp_path, capsys):
    srgb = struct.pack(">I", 1) + b"sRGB" + b"\0"
    srgb += struct.pack(">I", zlib.crc32(b"sRGB\0") & 0xFFFFFFFF)
    _png_with_gamma(tmp_path / "g.png", 100000, extra=srgb)
    read_image(tmp_path / "g.png")
    assert capsys.readouterr().err == ""


def test_an_output_link_is_written_through(tmp_path, rng, capsys):
    source = tmp_path / "in.png"
    imagefile.write_image(source, rng.integers(0, 256, (6, 5, 3), dtype=np.uint8))
    (tmp_path / "target.png").write_bytes(b"old")
    (tmp_path / "out.png").symlink_to("target.png")
    (tmp_path / "dangling.png").symlink_to("new.png")
    for link in ("out.png", "dangling.png"):
        code, _, err = run(["upsample", source, tmp_path / link, "-s", "2", "-q"], capsys)
        assert code == 0, err
        assert (tmp_path / link).is_symlink()  # as cp: the link stays, its target is written
    assert read_image(tmp_path / "target.png").shape == (12, 10, 3)
    assert read_image(tmp_path / "new.png").shape == (12, 10, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "dangling.png", "in.png", "new.png", "out.png", "target.png"]


def test_signed_samples_are_refused_with_what_is_read(tmp_path, capsys):
    import tifffile

    tifffile.imwrite(tmp_path / "i8.tif", np.array([[-3, 5]], np.int8))
    code, _, err = run(["upsample", tmp_path / "i8.tif", tmp_path / "o.png", "-s", "2"], capsys)
    assert code == 2 and "pixmig reads unsigned 8- and 16-bit integers and floats" in err, err


def test_a_compressed_tiff_preview_is_skipped_by_pillow_too(tmp_path, rng, capsys):
    """LZW (no imagecodecs): Pillow's libtiff decodes it and must read the same page."""
    from PIL import Image

    photo = rng.integers(0, 256, (32, 48, 3), dtype=np.uint8)
    full = Image.fromarray(photo)
    full.encoderinfo = {"tiffinfo": {254: 0}, "compression": "tiff_lzw"}
    Image.fromarray(np.ascontiguousarray(photo[::4, ::4])).save(
        tmp_path / "lzw.tif", save_all=True, append_images=[full], compression="tiff_lzw",
        tiffinfo={254: 1})
    image = read_image(tmp_path / "lzw.tif")
    assert np.array_equal(image, photo) and image_size(tmp_path / "lzw.tif") == (32, 48)
    assert "page 2 is read, the first at full resolution" in capsys.readouterr().err


def test_when_every_page_is_a_preview_the_largest_is_read(tmp_path, rng, capsys):
    import tifffile

    photo = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    with tifffile.TiffWriter(tmp_path / "previews.tif") as tif:
        tif.write(photo[::4, ::4], subfiletype=1, photometric="rgb")
        tif.write(photo, subfiletype=1, photometric="rgb")
        tif.write(photo[::2, ::2], subfiletype=1, photometric="rgb")
    assert np.array_equal(read_image(tmp_path / "previews.tif"), photo)
    assert image_size(tmp_path / "previews.tif") == (20, 30)
    assert "all reduced-resolution previews; page 2, the largest, is read" in \
        capsys.readouterr().err


def test_output_links_that_loop_or_dangle_fail_before_work(tmp_path, rng, capsys):
    source = tmp_path / "in.png"
    imagefile.write_image(source, rng.integers(0, 256, (6, 5, 3), dtype=np.uint8))
    (tmp_path / "loop.png").symlink_to("loop.png")
    (tmp_path / "dangle.png").symlink_to("nowhere/out.png")
    code, _, err = run(["upsample", source, tmp_path / "loop.png", "-s", "2"], capsys)
    assert code == 2 and "is a symbolic link that loops" in one_error_line(err), err
    code, _, err = run(["upsample", source, tmp_path / "dangle.png", "-s", "2"], capsys)
    assert code == 2 and f"{tmp_path / 'nowhere'} does not exist" in one_error_line(err), err


def test_a_batch_output_that_links_to_another_input_is_refused(tmp_path, rng, capsys):
    inputs, out = tmp_path / "in", tmp_path / "out"
    inputs.mkdir()
    out.mkdir()
    imagefile.write_image(inputs / "a.png", np.zeros((10, 10, 3), np.uint8))
    imagefile.write_image(inputs / "b.png", np.full((12, 14, 3), 200, np.uint8))
    (out / "a.png").symlink_to(inputs / "b.png")
    before = (inputs / "b.png").read_bytes()
    code, _, err = run(["upsample", inputs / "a.png", inputs / "b.png", "-o", out, "-s", "2",
                        "--overwrite"], capsys)
    assert code == 2 and "is a link to the input" in err, err
    assert (inputs / "b.png").read_bytes() == before and not (out / "b.png").exists()


def test_wide_integer_tiffs_say_they_are_read_on_the_16_bit_scale(tmp_path, rng, capsys):
    """32-bit samples within 0-65535 are read as 16-bit, and a note says so (values
    0-250 then read nearly black); negative or larger ones are refused."""
    import tifffile

    small = rng.integers(0, 251, (6, 7, 3)).astype(np.uint32)
    tifffile.imwrite(tmp_path / "u32.tif", small, photometric="rgb")
    image = read_image(tmp_path / "u32.tif")
    assert image.dtype == np.uint16
    np.testing.assert_array_equal(image, small)
    err = capsys.readouterr().err
    assert (f"32-bit integer samples ({small.min()} to {small.max()}) read on the 16-bit "
            f"scale") in err, err
    assert "convert the file to unsigned 8- or 16-bit" in err
    tifffile.imwrite(tmp_path / "i32.tif", small.astype(np.int32) - 5, photometric="rgb")
    with pytest.raises(imagefile.ImageFileError, match="unsupported sample type int32"):
        read_image(tmp_path / "i32.tif")


def _png_with_a_flipped_byte(path: Path, chunk: bytes, rng) -> Path:
    """A good PNG (with a tEXt comment) whose `chunk` has one data byte flipped."""
    from PIL import Image, PngImagePlugin

    info = PngImagePlugin.PngInfo()
    info.add_text("Comment", "hello")
    buffer = io.BytesIO()
    Image.fromarray(rng.integers(0, 256, (9, 11, 3), dtype=np.uint8)).save(
        buffer, "PNG", pnginfo=info)
    data, at = bytearray(buffer.getvalue()), 8
    while data[at + 4:at + 8] != chunk:
        at += 12 + int.from_bytes(data[at:at + 4], "big")
    data[at + 8] ^= 1
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize("chunk, what", [(b"IDAT", "pixel data (IDAT)"),
                                         (b"tEXt", "a chunk (tEXt)")])
def test_a_png_chunk_with_a_bad_crc_is_named(tmp_path, rng, capsys, chunk, what):
    """Review finding: a damaged IDAT was read silently (zlib's check passed) and a
    damaged comment gave 'not a valid PNG file'.  Both now name the chunk."""
    path = _png_with_a_flipped_byte(tmp_path / "bad.png", chunk, rng)
    for read in (read_image, image_size):
        with pytest.raises(imagefile.ImageFileError, match=rf"damaged PNG: the CRC of "
                                                          rf"{re.escape(what)} does not match"):
            read(path)
    code, _, err = run(["upsample", path, tmp_path / "o.png", "-s", "2"], capsys)
    assert code == 2 and "damaged PNG" in one_error_line(err)
    assert not (tmp_path / "o.png").exists()


def test_a_png_chunk_longer_than_the_file_is_not_read_into_memory(tmp_path, rng):
    """Review finding: the CRC check allocated a chunk's declared length (2 GiB for
    a 1 KB file).  A length past the file's end is left to the decoder."""
    import tracemalloc

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(rng.integers(0, 256, (9, 11, 3), dtype=np.uint8)).save(buffer, "PNG")
    good = buffer.getvalue()
    at = good.index(b"IEND") - 4
    path = tmp_path / "huge.png"
    path.write_bytes(good[:at] + (2**31 - 2).to_bytes(4, "big") + b"zzZz" + good[at:])
    tracemalloc.start()
    try:
        assert imagefile._png_damaged_chunk(path) is None
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20


@pytest.mark.filterwarnings("ignore:.*stores uint8; converting from uint16")
@pytest.mark.parametrize("suffix", [".png", ".tif", ".jpg", ".webp", ".bmp"])
def test_big_endian_samples_are_written_as_their_values(tmp_path, suffix):
    """Review finding: '>u2' failed the encoders' uint16 tests: PNG got its low
    bytes as 8-bit, and the conversion to 8-bit saturated to 255."""
    from pixmig_cl.imagefile import convert_depth

    image = np.full((4, 6, 3), 40000, ">u2")
    path = write_image(tmp_path / f"a{suffix}", image)
    got = read_image(path)
    want = 40000 if got.dtype == np.uint16 else round(40000 / 257)
    assert np.all(np.abs(got.astype(int) - want) <= (2 if suffix in (".jpg", ".webp") else 0))
    np.testing.assert_array_equal(convert_depth(image, np.uint8), np.full((4, 6, 3), 156))
    bands = write_image_bands(tmp_path / f"b{suffix}", image.shape, image.dtype,
                              [image[:2], image[2:]])
    np.testing.assert_array_equal(read_image(bands), got)


@pytest.mark.parametrize("suffix", [".png", ".tif", ".jpg", ".bmp"])
@pytest.mark.parametrize("shape", [(4, 9, 1), (3, 1, 1), (7, 5, 1)])
def test_one_channel_arrays_are_written_as_grey(tmp_path, suffix, shape):
    """Review finding: a (4, 9, 1) TIFF read back as (9, 1, 4); JPEG and BMP refused
    one channel."""
    image = (np.arange(np.prod(shape)) * 7 % 250).astype(np.uint8).reshape(shape)
    got = read_image(write_image(tmp_path / f"g{suffix}", image))
    assert got.shape == shape[:2]
    if suffix != ".jpg":
        np.testing.assert_array_equal(got, image[..., 0])


@pytest.mark.parametrize("keywords, needle", [
    (dict(quality=500), "quality"), (dict(quality=-3), "quality"),
    (dict(quality=float("nan")), "quality"), (dict(compression=2.7), "compression"),
    (dict(compression=15), "compression"), (dict(lossless="no"), "lossless")])
def test_encoder_options_are_checked(tmp_path, keywords, needle):
    """API review: quality=500 was accepted, lossless='no' wrote lossless,
    compression=2.7 was cut to 2."""
    from pixmig_cl.checks import ParameterError

    for write in (lambda: write_image(tmp_path / "a.webp", np.zeros((4, 4, 3), np.uint8),
                                      **keywords),
                  lambda: write_image_bands(tmp_path / "b.png", (4, 4), np.uint8,
                                            [np.zeros((4, 4), np.uint8)], **keywords)):
        with pytest.raises(ParameterError, match=needle):
            write()
    assert list(tmp_path.iterdir()) == []


def _lzw_tiff(path, picture):
    import tifffile

    tifffile.imwrite(path, picture, compression="lzw",
                     photometric="rgb" if picture.ndim == 3 else "minisblack")


@pytest.mark.parametrize("dtype, channels", [(np.uint16, 3), (np.uint16, 4), (np.float32, 3),
                                             (np.uint16, 1)])
def test_an_lzw_tiff_keeps_its_depth(tmp_path, rng, dtype, channels):
    # Lightroom's and Photoshop's usual 16-bit export: without imagecodecs, Pillow
    # read 16-bit colour as 8-bit without a word, and called float colour damaged.
    # This guards the dependency (pyproject.toml); the refusal below guards the code.
    shape = (9, 11) if channels == 1 else (9, 11, channels)
    picture = (rng.random(shape).astype(np.float32) if dtype == np.float32
               else rng.integers(0, 65536, shape).astype(dtype))
    _lzw_tiff(tmp_path / "lzw.tif", picture)
    image = read_image(tmp_path / "lzw.tif")
    assert image.dtype == dtype and np.array_equal(image, picture)


@pytest.mark.parametrize("dtype, channels, kind", [(np.uint16, 3, "16-bit"),
                                                   (np.uint16, 4, "16-bit"),
                                                   (np.float32, 3, "float")])
@pytest.mark.parametrize("missing", [
    ValueError("<COMPRESSION.LZW: 5> requires the 'imagecodecs' package"),  # tifffile's words
    ModuleNotFoundError("No module named 'compression'")])  # a codec of its own, missing
def test_without_imagecodecs_a_deep_colour_tiff_is_refused_not_cut(tmp_path, rng, monkeypatch,
                                                                   dtype, channels, kind,
                                                                   missing):
    picture = (rng.random((6, 7, channels)).astype(np.float32) if dtype == np.float32
               else rng.integers(0, 65536, (6, 7, channels)).astype(dtype))
    _lzw_tiff(tmp_path / "lzw.tif", picture)

    def no_imagecodecs(path, limit, notes):
        raise missing

    monkeypatch.setattr(imagefile, "_read_tiff", no_imagecodecs)
    with pytest.raises(imagefile.ImageFileError) as info:
        read_image(tmp_path / "lzw.tif")
    assert str(info.value).endswith(f"lzw.tif: a {kind} colour TIFF with LZW compression needs "
                                    f"the imagecodecs package to keep its depth: pip install "
                                    f"imagecodecs")
    # 8-bit colour and 16-bit grey lose nothing through Pillow: still read.
    for picture in (rng.integers(0, 256, (6, 7, 3)).astype(np.uint8),
                    rng.integers(0, 65536, (6, 7)).astype(np.uint16)):
        _lzw_tiff(tmp_path / "ok.tif", picture)
        assert np.array_equal(read_image(tmp_path / "ok.tif"), picture)


def test_exif_comes_from_the_page_that_is_read(tmp_path, rng):
    import tifffile
    from PIL import Image

    photo = rng.integers(0, 256, (20, 24, 3), dtype=np.uint8)
    with tifffile.TiffWriter(tmp_path / "preview.tif") as tif:
        tif.write(photo[::4, ::4], subfiletype=1, photometric="rgb",
                  extratags=[(271, "s", 0, "PreviewCam", True)])
        tif.write(photo, photometric="rgb", extratags=[(271, "s", 0, "RealCam", True)])
    exif = Image.Exif()
    exif.load(imagefile.read_exif(tmp_path / "preview.tif"))
    assert exif.get(271) == "RealCam"
    # A camera that describes the photo in IFD0 (the preview) only: that is kept.
    with tifffile.TiffWriter(tmp_path / "ifd0.tif") as tif:
        tif.write(photo[::4, ::4], subfiletype=1, photometric="rgb",
                  extratags=[(271, "s", 0, "Nikon", True), (272, "s", 0, "D850", True)])
        tif.write(photo, photometric="rgb")
    exif = Image.Exif()
    exif.load(imagefile.read_exif(tmp_path / "ifd0.tif"))
    assert (exif.get(271), exif.get(272)) == ("Nikon", "D850")


def test_non_negative_int8_samples_are_read_on_the_8_bit_scale(tmp_path, capsys):
    import tifffile

    tifffile.imwrite(tmp_path / "i8.tif", np.array([[0, 50, 127]], np.int8))
    image = read_image(tmp_path / "i8.tif")
    assert image.dtype == np.uint8 and image.tolist() == [[0, 50, 127]]
    assert "8-bit signed integer samples (0 to 127) read as unsigned 8-bit" in \
        capsys.readouterr().err


@pytest.mark.parametrize("channels", [2, 3, 4])
def test_png16_sbit_chunk_keeps_the_16_bit_scale(tmp_path, rng, channels):
    """An sBIT chunk (12 significant bits, as scanners write) does not shift the samples:
    pypng's asDirect did, reading the picture 16 times darker as uint16."""
    import png

    values = (rng.integers(0, 4096, (6, 7, channels)) << 4).astype(np.uint16)
    buffer = io.BytesIO()
    png.Writer(7, 6, greyscale=channels < 3, alpha=channels in (2, 4), bitdepth=16).write(
        buffer, values.reshape(6, -1))
    data = buffer.getvalue()
    body = b"sBIT" + bytes([12] * channels)
    chunk = struct.pack(">I", channels) + body + struct.pack(">I", zlib.crc32(body))
    path = tmp_path / "sbit.png"
    path.write_bytes(data[:33] + chunk + data[33:])  # after IHDR
    result = read_image(path)
    assert result.dtype == np.uint16 and np.array_equal(result, values)


@pytest.mark.parametrize("bits, photometric", [(2, "minisblack"), (4, "minisblack"),
                                               (4, "miniswhite"), (12, "minisblack"),
                                               (12, "rgb"), (14, "minisblack")])
def test_tiff_of_fewer_bits_is_read_on_its_own_scale(tmp_path, rng, capsys, bits, photometric):
    """2-, 4-, 12- and 14-bit TIFF samples fill their container's range: tifffile
    unpacks them as stored (0-15 in uint8, 0-4095 in uint16), which read as black."""
    import tifffile

    top = (1 << bits) - 1
    container = np.uint8 if bits < 8 else np.uint16
    values = rng.integers(0, top + 1, (6, 7, 3) if photometric == "rgb" else (6, 7))
    values[0, 0] = top
    path = tmp_path / "few-bits.tif"
    tifffile.imwrite(path, values.astype(container), bitspersample=bits, photometric=photometric)
    result = read_image(path)
    full = np.iinfo(container).max
    stored = top - values if photometric == "miniswhite" else values
    assert result.dtype == container
    assert np.array_equal(result, np.rint(stored * (full / top)).astype(container))
    assert f"{bits}-bit samples scaled to" in capsys.readouterr().err
    if bits < 8 and photometric == "minisblack":  # as Pillow reads them
        from PIL import Image

        assert np.array_equal(result, np.asarray(Image.open(path)))


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("interlace", [False, True])
def test_png16_is_read_exactly_by_libpng_or_pypng(tmp_path, rng, channels, interlace,
                                                  monkeypatch):
    """16-bit colour PNGs are decoded by libpng (imagecodecs): pypng's
    pure-Python unfiltering took about 4 s a megapixel on Paeth-filtered files.
    Interlaced ones still go through pypng; both read the samples exactly."""
    import png
    import pixmig_cl.imagefile as imagefile

    values = rng.integers(0, 65536, (9, 11, channels)).astype(np.uint16)
    buffer = io.BytesIO()
    png.Writer(11, 9, greyscale=channels < 3, alpha=channels in (2, 4), bitdepth=16,
               interlace=interlace).write(buffer, values.reshape(9, -1))
    path = tmp_path / "sixteen.png"
    path.write_bytes(buffer.getvalue())
    calls = []
    real = png.Reader
    monkeypatch.setattr(png, "Reader", lambda *a, **k: calls.append(1) or real(*a, **k))
    result = imagefile.read_image(path)
    assert result.dtype == np.uint16
    assert np.array_equal(result, values[..., 0] if channels == 1 else values)
    # pypng only where libpng's plain read differs; 16-bit grey is Pillow's
    assert bool(calls) == (interlace and channels > 1)


@pytest.mark.parametrize("suffix", [".jfif", ".jpe"])
def test_browser_saved_jpeg_extensions_are_read_written_and_found_in_folders(tmp_path, rng,
                                                                             suffix, capsys):
    image = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    (tmp_path / "in").mkdir()
    path = write_image(tmp_path / "in" / f"photo{suffix}", image)
    assert path.read_bytes()[:3] == b"\xff\xd8\xff"           # a JPEG, by its name
    assert read_image(path).shape == (8, 8, 3)
    assert cli.main(["upsample", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "-s", "2",
                     "-q"]) == 0                              # a batch folder finds it
    assert read_image(tmp_path / "out" / f"photo{suffix}").shape == (16, 16, 3)


@pytest.mark.parametrize("suffix", [".png", ".jpg", ".tif", ".bmp"])
def test_print_resolution_is_read_and_written(tmp_path, rng, suffix):
    from pixmig_cl.imagefile import read_resolution, write_image_bands

    image = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    whole = write_image(tmp_path / f"whole{suffix}", image, dpi=(300, 150))
    bands = write_image_bands(tmp_path / f"bands{suffix}", image.shape, np.uint8,
                              [image[:3], image[3:]], dpi=(300, 150))
    for path in (whole, bands):
        assert read_resolution(path) == pytest.approx((300, 150), abs=0.02), path
    if suffix != ".bmp":  # Pillow's BMP header always holds one (96 dpi by default)
        assert read_resolution(write_image(tmp_path / f"none{suffix}", image)) is None


def test_print_resolution_in_centimetres_and_bad_values(tmp_path, rng):
    import tifffile
    from pixmig_cl.checks import ParameterError
    from pixmig_cl.imagefile import read_resolution

    tifffile.imwrite(tmp_path / "cm.tif", np.zeros((4, 4), np.uint8), resolution=(100, 100),
                     resolutionunit="CENTIMETER")
    assert read_resolution(tmp_path / "cm.tif") == pytest.approx((254, 254), abs=0.01)
    assert read_resolution(write_image(tmp_path / "w.webp", np.zeros((4, 4, 3), np.uint8),
                                       dpi=(300, 300))) is None      # WebP has no field
    for bad in ((0, 300), (300,), "300", (float("nan"), 1)):
        with pytest.raises(ParameterError, match="dpi must be"):
            write_image(tmp_path / "b.png", np.zeros((4, 4), np.uint8), dpi=bad)


def test_results_keep_the_inputs_print_resolution_but_sheets_do_not(tmp_path, rng, capsys):
    from PIL import Image
    from pixmig_cl.imagefile import read_resolution

    source = tmp_path / "in.jpg"
    Image.fromarray(rng.integers(0, 256, (16, 16, 3), dtype=np.uint8)).save(source,
                                                                           dpi=(300, 300))
    assert cli.main(["upsample", str(source), str(tmp_path / "up.png"), "-s", "2", "-q"]) == 0
    assert read_resolution(tmp_path / "up.png") == (300, 300)   # prints twice as large
    assert cli.main(["compare", str(source), "-s", "2", "-o", str(tmp_path / "sheet.png"),
                     "--methods", "nearest,bicubic", "-q"]) == 0
    assert read_resolution(tmp_path / "sheet.png") is None


def _png_with(data: bytes, *chunks: bytes) -> bytes:
    """`data` (a PNG) with `chunks` (tag + body pairs, joined) inserted after IHDR."""
    extra = b""
    for chunk in chunks:
        tag, body = chunk[:4], chunk[4:]
        extra += struct.pack(">I", len(body)) + tag + body + struct.pack(
            ">I", zlib.crc32(tag + body) & 0xFFFFFFFF)
    return data[:33] + extra + data[33:]


def test_png16_via_libpng_stays_quiet_and_falls_back_where_libpng_fails(tmp_path, rng, capfd):
    values = rng.integers(0, 65536, (5, 6, 3)).astype(np.uint16)
    data = write_image(tmp_path / "a.png", values).read_bytes()
    gamma = b"gAMA" + struct.pack(">I", 45455)
    (tmp_path / "dup.png").write_bytes(_png_with(data, gamma, gamma))   # libpng warns
    (tmp_path / "crit.png").write_bytes(_png_with(data, b"XXXXabc"))   # libpng refuses
    for name in ("dup.png", "crit.png"):
        assert np.array_equal(read_image(tmp_path / name), values), name
    assert capfd.readouterr().err == ""                          # no "PNG warning: ..."
    wide = np.full((2, 1_000_001, 3), 1234, np.uint16)           # past libpng's side limit
    assert np.array_equal(read_image(write_image(tmp_path / "wide.png", wide)), wide)


def test_print_resolution_reads_only_what_the_file_states(tmp_path):
    import tifffile
    from PIL import Image
    from pixmig_cl.imagefile import read_resolution

    grey = np.zeros((8, 16), np.uint8)
    Image.fromarray(grey).save(tmp_path / "pillow.tif")           # no resolution tags
    Image.fromarray(grey).save(tmp_path / "plain.jpg")            # JFIF unit 0
    assert read_resolution(tmp_path / "pillow.tif") is None
    assert read_resolution(tmp_path / "plain.jpg") is None        # Pillow says 72
    write_image(tmp_path / "f.tif", np.zeros((4, 4, 3), np.float32), dpi=(300, 300))
    assert read_resolution(tmp_path / "f.tif") == (300, 300)      # Pillow cannot open it
    with tifffile.TiffWriter(tmp_path / "preview.tif") as tif:    # the page read_image reads
        tif.write(grey[:4, :4], subfiletype=1, resolution=(72, 72), resolutionunit="INCH")
        tif.write(grey, resolution=(300, 300), resolutionunit="INCH")
    assert read_resolution(tmp_path / "preview.tif") == (300, 300)
    for value in (0.004, 2e6):                                    # absurd: left out
        tifffile.imwrite(tmp_path / "odd.tif", grey, resolution=(value, value),
                         resolutionunit="INCH")
        assert read_resolution(tmp_path / "odd.tif") is None
    picture = Image.fromarray(np.zeros((8, 16, 3), np.uint8))
    exif = picture.getexif()
    exif[0x0112] = 6                                              # turned a quarter
    picture.save(tmp_path / "turned.jpg", dpi=(300, 150), exif=exif.tobytes())
    assert read_image(tmp_path / "turned.jpg").shape == (16, 8, 3)
    assert read_resolution(tmp_path / "turned.jpg") == (150, 300)
    picture.save(tmp_path / "xy.jpg", dpi=(300, 200))
    assert read_resolution(tmp_path / "xy.jpg") == (300, 200)


def test_a_resolution_jpeg_cannot_hold_is_left_out_with_a_note(tmp_path, capsys):
    from pixmig_cl.imagefile import read_resolution

    path = write_image(tmp_path / "fine.jpg", np.zeros((4, 4, 3), np.uint8),
                       dpi=(254000, 254000))
    assert read_resolution(path) is None
    assert "more than JPEG's JFIF header holds (65535), so it is left out" in \
        capsys.readouterr().err


def test_libpng_is_muted_in_its_own_thread_only_and_stderr_is_restored(tmp_path, rng):
    import sys
    import threading

    values = rng.integers(0, 65536, (60, 80, 3)).astype(np.uint16)
    data = write_image(tmp_path / "a.png", values).read_bytes()
    gamma = b"gAMA" + struct.pack(">I", 45455)
    (tmp_path / "dup.png").write_bytes(_png_with(data, gamma, gamma))
    original, heard, results = sys.stderr, io.StringIO(), []
    sys.stderr = heard
    try:
        def read():
            for _ in range(5):
                results.append(np.array_equal(read_image(tmp_path / "dup.png"), values))
                print("tick", file=sys.stderr)       # another reader's output is kept

        threads = [threading.Thread(target=read) for _ in range(4)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        restored = sys.stderr
    finally:
        sys.stderr = original
    assert restored is heard and all(results) and len(results) == 20
    assert heard.getvalue() == "tick\n" * 20                   # and libpng's warnings are not


def test_a_damaged_16_bit_png_is_one_line_from_libpng_not_a_slow_pypng_retry(tmp_path, rng):
    import time

    values = rng.integers(0, 65536, (400, 500, 3)).astype(np.uint16)
    data = write_image(tmp_path / "a.png", values).read_bytes()
    (tmp_path / "cut.png").write_bytes(data[:len(data) // 2])
    start = time.perf_counter()
    with pytest.raises(imagefile.ImageFileError, match=r"cut\.png: cannot read image") as caught:
        read_image(tmp_path / "cut.png")
    assert "\n" not in str(caught.value) and time.perf_counter() - start < 2.0


def test_resolution_ends_round_trip_and_a_bad_tiff_unit_is_quiet(tmp_path, capfd):
    import tifffile
    from pixmig_cl.imagefile import read_resolution

    for suffix in (".png", ".bmp", ".tif"):
        for dpi in ((1, 1), (1e6, 1e6)):
            path = write_image(tmp_path / f"end{suffix}", np.zeros((4, 4, 3), np.uint8), dpi=dpi)
            assert read_resolution(path) == dpi, (suffix, dpi)
    tifffile.imwrite(tmp_path / "unit7.tif", np.zeros((4, 4), np.uint8), resolution=(300, 300),
                     resolutionunit="INCH")
    data = (tmp_path / "unit7.tif").read_bytes()
    entry = struct.pack("<HHIH", 296, 3, 1, 2)                  # ResolutionUnit = inch
    assert data.count(entry) == 1
    (tmp_path / "unit7.tif").write_bytes(data.replace(entry, struct.pack("<HHIH", 296, 3, 1, 7)))
    capfd.readouterr()
    assert read_resolution(tmp_path / "unit7.tif") is None
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("quality, sampling", [(95, 0), (90, 0), (89, 2), (50, 2)])
def test_jpeg_keeps_full_colour_resolution_at_high_quality(tmp_path, rng, quality, sampling):
    from PIL import Image, JpegImagePlugin

    image = rng.integers(0, 256, (16, 16, 3), dtype=np.uint8)
    path = write_image(tmp_path / "q.jpg", image, quality=quality)
    with Image.open(path) as written:
        assert JpegImagePlugin.get_sampling(written) == sampling   # 0: 4:4:4, 2: 4:2:0


@pytest.mark.parametrize("banded", [False, True])
def test_tiffs_carry_no_machine_caption(tmp_path, rng, banded):
    """tifffile wrote '{"shape": [302, 200, 3]}' as the ImageDescription, which
    Lightroom, Bridge and exiftool show as the photo's caption."""
    import tifffile

    from pixmig_cl.imagefile import write_image, write_image_bands

    from pixmig_cl.imagefile import read_image

    for channels in (4, 1):  # (rows, cols, 1) read back as rows pages of (cols, 1)
        image = rng.integers(0, 65536, (6, 5, channels), dtype=np.uint16)
        path = tmp_path / f"out{channels}.tif"
        if banded:
            write_image_bands(path, image.shape, image.dtype, [image[:3], image[3:]])
        else:
            write_image(path, image)
        with tifffile.TiffFile(path) as tif:
            tags = {tag.name: tag.value for tag in tif.pages[0].tags.values()}
            assert len(tif.pages) == 1
        assert "ImageDescription" not in tags, tags.get("ImageDescription")
        assert tags["Software"] == "pixmig-cl"
        got = read_image(path)
        np.testing.assert_array_equal(got.reshape(image.shape), image)
        assert got.shape[:2] == (6, 5)
