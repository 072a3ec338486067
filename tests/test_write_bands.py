"""imagefile.write_image_bands: images written band by band, read back whole."""

import re

import numpy as np
import pytest

from pixmig_cl.imagefile import ImageFileError, read_image, write_image, write_image_bands


def _bands(image, rows):
    return (image[r:r + rows] for r in range(0, len(image), rows))


def _image(rng, shape, dtype):
    if dtype == np.float32:
        return rng.random(shape, dtype=np.float32)
    top = np.iinfo(dtype).max
    return rng.integers(0, top + 1, shape).astype(dtype)


@pytest.mark.parametrize("suffix,dtype", [(".png", np.uint8), (".png", np.uint16),
                                          (".tif", np.uint8), (".tif", np.uint16),
                                          (".tif", np.float32)])
@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_round_trip(tmp_path, rng, suffix, dtype, channels):
    shape = (37, 23) if channels == 1 else (37, 23, channels)
    image = _image(rng, shape, dtype)
    path = write_image_bands(tmp_path / f"out{suffix}", shape, dtype, _bands(image, 5))
    back = read_image(path)
    assert back.dtype == dtype
    np.testing.assert_array_equal(back, image)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_png_matches_the_whole_image_writer(tmp_path, rng):
    image = _image(rng, (150, 30, 3), np.uint8)  # several pieces of 64 rows
    write_image(tmp_path / "whole.png", image)
    write_image_bands(tmp_path / "bands.png", image.shape, image.dtype, _bands(image, 7))
    assert (tmp_path / "whole.png").read_bytes() == (tmp_path / "bands.png").read_bytes()


def test_other_formats_are_assembled(tmp_path, rng):
    image = _image(rng, (16, 12, 3), np.uint8)
    path = write_image_bands(tmp_path / "out.bmp", image.shape, image.dtype, _bands(image, 4))
    np.testing.assert_array_equal(read_image(path), image)


def test_depth_is_converted_once_with_a_warning(tmp_path, rng):
    import warnings

    image = _image(rng, (12, 10, 3), np.float32)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        path = write_image_bands(tmp_path / "out.png", image.shape, image.dtype,
                                 _bands(image, 4))
    assert read_image(path).dtype == np.uint16
    assert [str(w.message).count("PNG stores uint16; converting from float32")
            for w in caught] == [1], caught


def test_a_failing_band_leaves_nothing(tmp_path, rng):
    image = _image(rng, (12, 10, 3), np.uint8)

    def bands():
        yield image[:4]
        raise RuntimeError("device lost")

    (tmp_path / "out.png").write_bytes(b"old")
    for name in ("out.png", "new.tif"):
        with pytest.raises(RuntimeError):
            write_image_bands(tmp_path / name, image.shape, image.dtype, bands())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]
    assert (tmp_path / "out.png").read_bytes() == b"old"


def _profile(space: bytes) -> bytes:
    """A minimal ICC-like blob: a 128-byte header with the colour space at bytes 16-20."""
    header = bytearray(128)
    header[0:4] = (132).to_bytes(4, "big")
    header[12:16] = b"mntr"
    header[16:20] = space
    header[36:40] = b"acsp"
    return bytes(header) + b"\0" * 4


@pytest.mark.parametrize("suffix", [".png", ".tif", ".jpg", ".webp"])
def test_icc_profile_is_carried_through_the_cli(tmp_path, rng, capsys, suffix):
    from PIL import Image

    from pixmig_cl import cli
    from pixmig_cl.imagefile import read_icc_profile

    image = rng.integers(0, 256, (10, 12, 3), dtype=np.uint8)
    source = tmp_path / "in.png"
    Image.fromarray(image).save(source, icc_profile=_profile(b"RGB "))
    assert read_icc_profile(source) == _profile(b"RGB ")
    out = tmp_path / f"out{suffix}"
    assert cli.main(["upsample", str(source), str(out), "-s", "2", "-q"]) == 0
    assert read_icc_profile(out) == _profile(b"RGB ")


def test_a_profile_of_another_colour_space_is_dropped(tmp_path, rng):
    from pixmig_cl.imagefile import read_icc_profile

    image = rng.integers(0, 256, (10, 12), dtype=np.uint8)  # grey
    for name, profile in (("grey.png", _profile(b"GRAY")), ("rgb.png", _profile(b"RGB "))):
        write_image(tmp_path / name, image, icc_profile=profile)
    assert read_icc_profile(tmp_path / "grey.png") == _profile(b"GRAY")
    assert read_icc_profile(tmp_path / "rgb.png") is None


@pytest.mark.parametrize("command", [
    ["warp", "--seed", "1", "--iterations", "2", "--segment-size", "6"],
    ["watercolor"], ["enrich", "--strength", "0.2"], ["lattice", "-s", "2"],
    ["compare", "-s", "2", "--methods", "nearest,bicubic"],
    ["segments", "--segment-size", "6"]])
def test_every_command_carries_the_icc_profile(tmp_path, rng, capsys, command):
    from PIL import Image

    from pixmig_cl import cli
    from pixmig_cl.imagefile import read_icc_profile

    source = tmp_path / "in.png"
    Image.fromarray(rng.integers(0, 256, (16, 18, 3), dtype=np.uint8)).save(
        source, icc_profile=_profile(b"RGB "))
    out = tmp_path / "out.png"
    name, options = command[0], command[1:]
    assert cli.main([name, str(source), str(out), "-q", *options]) == 0, capsys.readouterr().err
    assert read_icc_profile(out) == _profile(b"RGB ")


def test_bmp_says_it_leaves_the_profile_out(tmp_path, rng, capsys):
    from PIL import Image

    from pixmig_cl import cli

    source = tmp_path / "in.png"
    Image.fromarray(rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)).save(
        source, icc_profile=_profile(b"RGB "))
    assert cli.main(["upsample", str(source), str(tmp_path / "out.bmp"), "-s", "2", "-q"]) == 0
    err = capsys.readouterr().err
    assert "BMP cannot hold the input's colour profile" in err, err
    assert cli.main(["upsample", str(source), str(tmp_path / "out.png"), "-s", "2", "-q"]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("channels", [1, 2])
def test_webp_gets_a_grey_profiles_rgb_equivalent(tmp_path, rng, capsys, channels):
    """WebP stores grey as RGB: a GRAY profile there is one colour managers refuse,
    so it goes in as its RGB equivalent, or (no kTRC to build one from) not at all."""
    from pixmig_cl.iccprofile import grey_as_rgb, profile_for_png
    from pixmig_cl.imagefile import read_icc_profile

    shape = (10, 12) if channels == 1 else (10, 12, 2)
    image = rng.integers(0, 256, shape, dtype=np.uint8)
    write_image(tmp_path / "grey.webp", image, icc_profile=_profile(b"GRAY"), lossless=True)
    assert read_icc_profile(tmp_path / "grey.webp") is None
    assert "grey colour profile cannot be turned into one for this RGB" in capsys.readouterr().err
    linear = profile_for_png(1.0, grey=True)
    write_image(tmp_path / "grey.webp", image, icc_profile=linear, lossless=True)
    assert read_icc_profile(tmp_path / "grey.webp") == grey_as_rgb(linear) is not None
    assert capsys.readouterr().err == ""
    for suffix in (".png", ".tif") + ((".jpg",) if channels == 1 else ()):  # these keep it
        write_image(tmp_path / f"grey{suffix}", image, icc_profile=_profile(b"GRAY"))
        assert read_icc_profile(tmp_path / f"grey{suffix}") == _profile(b"GRAY"), suffix
    assert capsys.readouterr().err == ""


def test_webp_lossless_keeps_every_pixel(tmp_path, rng, capsys):
    from pixmig_cl import cli
    from pixmig_cl.imagefile import read_image, write_image

    drawing = rng.integers(0, 256, (24, 20, 4), dtype=np.uint8)
    drawing[..., 3] |= 1  # colour under alpha 0 is made 0 (premultiplied), even at scale 1
    source = tmp_path / "in.png"
    write_image(source, drawing)
    for flags, exact in ((["--jpeg-quality", "100"], False), (["--webp-lossless"], True)):
        out = tmp_path / f"out{len(flags)}.webp"
        assert cli.main(["upsample", str(source), str(out), "-s", "1", "-m", "nearest", "-q",
                         *flags]) == 0
        assert np.array_equal(read_image(out), drawing) == exact  # quality 100 is still lossy


def _photo_with_exif(path, rng, orientation=6):
    from PIL import Image

    exif = Image.Exif()
    exif[0x010F], exif[0x0110], exif[0x0132] = "Canon", "EOS R5", "2026:12:13 10:00:00"
    exif[0x0112] = orientation
    details = exif.get_ifd(0x8769)
    details[0xA002], details[0xA003], details[0x829A] = 30, 20, (1, 250)
    photo = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    Image.fromarray(photo).save(path, exif=exif.tobytes(), quality=95)


@pytest.mark.parametrize("suffix", [".jpg", ".png", ".webp"])
def test_exif_is_carried_without_its_orientation(tmp_path, rng, suffix):
    """Camera, date and exposure stay; the Orientation goes, or a viewer would turn the
    already upright pixels again; the old pixel dimensions go too."""
    from PIL import Image

    from pixmig_cl import cli
    from pixmig_cl.imagefile import read_image

    source = tmp_path / "shot.jpg"
    _photo_with_exif(source, rng)
    out = tmp_path / f"big{suffix}"
    assert cli.main(["upsample", str(source), str(out), "-s", "2", "-q"]) == 0
    exif = Image.open(out).getexif()
    assert (exif.get(0x010F), exif.get(0x0110), exif.get(0x0132)) == (
        "Canon", "EOS R5", "2026:12:13 10:00:00")
    assert 0x0112 not in exif
    details = exif.get_ifd(0x8769)
    assert details.get(0x829A) == (1, 250) and 0xA002 not in details and 0xA003 not in details
    assert read_image(out).shape == (60, 40, 3)  # turned once, on reading the source


def test_exif_follows_single_pictures_not_sheets(tmp_path, rng):
    from PIL import Image

    from pixmig_cl import cli

    source = tmp_path / "shot.jpg"
    _photo_with_exif(source, rng, orientation=1)
    commands = {"wash.jpg": ["watercolor"], "painted.jpg": ["warp", "--seed", "1"],
                "sheet.png": ["compare", "-s", "2", "--methods", "nearest,bicubic"],
                "nodes.jpg": ["lattice", "-s", "2"], "regions.png": ["segments"]}
    for name, command in commands.items():
        assert cli.main([command[0], str(source), str(tmp_path / name), "-q", *command[1:]]) == 0
    assert Image.open(tmp_path / "wash.jpg").getexif().get(0x010F) == "Canon"
    assert Image.open(tmp_path / "painted.jpg").getexif().get(0x010F) == "Canon"
    assert Image.open(tmp_path / "nodes.jpg").getexif().get(0x010F) == "Canon"  # one picture
    assert not Image.open(tmp_path / "sheet.png").getexif()
    assert not Image.open(tmp_path / "regions.png").getexif()


def test_a_tiffs_layout_tags_are_not_exif(tmp_path, rng):
    """Pillow reports a TIFF's own tags (sizes, strips) as EXIF; only the camera's pass."""
    import tifffile
    from PIL import Image

    from pixmig_cl import cli

    photo = rng.integers(0, 256, (16, 24, 3), dtype=np.uint8)
    tifffile.imwrite(tmp_path / "scan.tif", photo, photometric="rgb",
                     extratags=[(0x010F, "s", 0, "Nikon", True)])
    assert cli.main(["upsample", str(tmp_path / "scan.tif"), str(tmp_path / "big.jpg"),
                     "-s", "2", "-q"]) == 0
    exif = Image.open(tmp_path / "big.jpg").getexif()
    assert exif.get(0x010F) == "Nikon"
    assert not set(exif) & {0x0100, 0x0101, 0x0111, 0x0117}  # width, height, strips


@pytest.mark.parametrize("command", [["watercolor", "--size", "1"], ["enrich", "--strength", "0"],
                                     ["warp", "--seed", "1", "--strength", "0", "--style", "none"]])
def test_every_command_writes_webp_lossless_when_asked(tmp_path, rng, command):
    """Encoding options were upsample's only: the others wrote lossy WebP at quality 95."""
    from pixmig_cl import cli
    from pixmig_cl.imagefile import read_image, write_image

    image = rng.integers(0, 256, (16, 20, 3), dtype=np.uint8)
    source = tmp_path / "in.png"
    write_image(source, image)
    name, options = command[0], command[1:]
    for flags, exact in (([], False), (["--webp-lossless"], True)):
        out = tmp_path / f"out{len(flags)}.webp"
        assert cli.main([name, str(source), str(out), "-q", *options, *flags]) == 0
        assert np.array_equal(read_image(out), image) == exact
    sizes = []
    for quality in ("5", "95"):
        out = tmp_path / f"q{quality}.jpg"
        assert cli.main([name, str(source), str(out), "-q", *options,
                         "--jpeg-quality", quality]) == 0
        sizes.append(out.stat().st_size)
    assert sizes[0] < sizes[1]  # --jpeg-quality reached the encoder


def test_exif_too_large_for_jpeg_is_left_out_with_a_warning(tmp_path, rng, capsys):
    from PIL import Image

    from pixmig_cl import cli

    exif = Image.Exif()
    exif[0x010F] = "Canon"
    exif.get_ifd(0x8769)[0x9286] = b"ASCII\0\0\0" + b"x" * 100_000  # a long UserComment
    source = tmp_path / "big-exif.png"
    Image.fromarray(rng.integers(0, 256, (12, 10, 3), dtype=np.uint8)).save(
        source, exif=exif.tobytes())
    for name in ("out.jpg", "out.png"):
        assert cli.main(["upsample", str(source), str(tmp_path / name), "-s", "1", "-q"]) == 0
    err = capsys.readouterr().err
    assert err.count("so its maker notes and user comment are left out") == 1, err
    kept = Image.open(tmp_path / "out.jpg").getexif()
    assert kept.get(0x010F) == "Canon" and 0x9286 not in kept.get_ifd(0x8769)
    png = Image.open(tmp_path / "out.png").getexif()
    assert png.get(0x010F) == "Canon" and len(png.get_ifd(0x8769)[0x9286]) > 100_000
    # Bulk elsewhere (a huge artist name) cannot be slimmed: the block is left out.
    exif[0x013B] = "A" * 70_000
    del exif.get_ifd(0x8769)[0x9286]
    Image.fromarray(rng.integers(0, 256, (12, 10, 3), dtype=np.uint8)).save(
        source, exif=exif.tobytes())
    assert cli.main(["upsample", str(source), str(tmp_path / "out2.jpg"), "-s", "1",
                     "-q"]) == 0
    err = capsys.readouterr().err
    assert err.count("is larger than JPEG can hold (65533), so it is left out") == 1, err
    assert not Image.open(tmp_path / "out2.jpg").getexif()


def test_machine_descriptions_and_empty_directories_are_not_carried(tmp_path, rng):
    """pixmig's own TIFF (tifffile's shape JSON, 'tifffile.py') must not leave the old
    dimensions in a later result; a person's description stays."""
    import tifffile
    from PIL import Image

    from pixmig_cl import cli
    from pixmig_cl.imagefile import read_exif

    photo = rng.integers(0, 256, (16, 24, 3), dtype=np.uint8)
    tifffile.imwrite(tmp_path / "mid.tif", photo, photometric="rgb")  # shape JSON, Software
    assert read_exif(tmp_path / "mid.tif") is None
    tifffile.imwrite(tmp_path / "ome.tif", photo, photometric="rgb",
                     description='<?xml version="1.0"?><OME><Pixels SizeX="24"/></OME>')
    assert read_exif(tmp_path / "ome.tif") is None
    Image.fromarray(photo).save(tmp_path / "caption.tif",
                                tiffinfo={0x010E: "Harbour at dawn", 0x010F: "Nikon"})
    assert cli.main(["upsample", str(tmp_path / "caption.tif"), str(tmp_path / "out.png"),
                     "-s", "2", "-q"]) == 0
    exif = Image.open(tmp_path / "out.png").getexif()
    assert exif.get(0x010E) == "Harbour at dawn" and exif.get(0x010F) == "Nikon"
    assert 0x8769 not in exif and 0x0131 not in exif  # no empty Exif directory, no Software


@pytest.mark.parametrize("suffix", [".png", ".tif", ".jpg"])
@pytest.mark.parametrize("band_shape,message", [
    ((2, 5), "the bands hold 4 rows, but the image has 6"),
    ((4, 5), "more than the image's 6 rows"),
    ((3, 6), "does not fit an image of shape (6, 5)")])
def test_bands_that_do_not_make_the_image_are_refused(tmp_path, suffix, band_shape, message):
    # A PNG used to take too few or too many rows silently, and a JPEG kept
    # uninitialised memory in the missing rows.
    bands = (np.zeros(band_shape, np.uint8) for _ in range(2))
    with pytest.raises(ImageFileError, match=re.escape(message)):
        write_image_bands(tmp_path / f"out{suffix}", (6, 5), np.uint8, bands)
    assert list(tmp_path.iterdir()) == []


def test_a_profile_left_out_for_its_colour_space_is_named(tmp_path, rng, capsys):
    """A grey JPEG carrying an sRGB profile: its result cannot keep the profile,
    and says so rather than dropping it without a word."""
    from PIL import Image

    from pixmig_cl import cli

    source = tmp_path / "grey.jpg"
    Image.fromarray(rng.integers(0, 256, (10, 12), dtype=np.uint8)).save(
        source, icc_profile=_profile(b"RGB "))
    out = tmp_path / "out.png"
    assert cli.main(["upsample", str(source), str(out), "-s", "2", "-m", "nearest"]) == 0
    err = capsys.readouterr().err
    assert "the input's colour profile is for RGB images, not for this grey result" in err
    assert Image.open(out).info.get("icc_profile") is None


def test_a_damaged_or_cmyk_profile_left_out_is_named_plainly(tmp_path, rng, capsys):
    """A profile without an ICC header read "is for rbag images" (bytes 16-20 of
    garbage); a CMYK file's profile went without a word."""
    from PIL import Image

    from pixmig_cl import cli

    source = tmp_path / "bad.jpg"
    garbage = bytes(rng.integers(97, 123, 200, dtype=np.uint8))  # lowercase letters
    Image.fromarray(rng.integers(0, 256, (10, 12, 3), dtype=np.uint8)).save(
        source, icc_profile=garbage)
    assert cli.main(["upsample", str(source), str(tmp_path / "o.png"), "-s", "2",
                     "-m", "nearest"]) == 0
    err = capsys.readouterr().err
    assert "the input's colour profile is damaged (no ICC header), so it is left out" in err, err
    cmyk = tmp_path / "cmyk.jpg"
    Image.fromarray(rng.integers(0, 256, (10, 12, 4), dtype=np.uint8), "CMYK").save(
        cmyk, icc_profile=_profile(b"CMYK"))
    assert cli.main(["upsample", str(cmyk), str(tmp_path / "c.png"), "-s", "2",
                     "-m", "nearest"]) == 0
    assert "its CMYK colour profile is left out" in capsys.readouterr().err


def test_xmp_and_iptc_left_out_are_named(tmp_path, rng, capsys):
    """Ratings, keywords and IPTC credit disappeared without a word."""
    from PIL import Image

    from pixmig_cl import cli
    from pixmig_cl.imagefile import metadata_left_out

    picture = Image.fromarray(rng.integers(0, 256, (10, 12, 3), dtype=np.uint8))
    rated = tmp_path / "rated.jpg"
    picture.save(rated, xmp=b'<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF/></x:xmpmeta>')
    plain = tmp_path / "plain.jpg"
    picture.save(plain)
    tiff = tmp_path / "credit.tif"
    picture.save(tiff, tiffinfo={33723: b"\x1c\x02\x74\x00\x03abc"})
    assert metadata_left_out(rated) == ["XMP"]
    assert metadata_left_out(plain) == []
    assert metadata_left_out(tiff) == ["IPTC"]

    def with_app13(resource):  # a Photoshop APP13 holding one 8BIM resource
        block = b"8BIM" + resource.to_bytes(2, "big") + b"\0\0" + (6).to_bytes(4, "big")
        segment = b"Photoshop 3.0\0" + block + b"\x1c\x02\x74\0\x01a"
        data = plain.read_bytes()
        path = tmp_path / f"ps{resource:04x}.jpg"
        path.write_bytes(data[:2] + b"\xff\xed" + (len(segment) + 2).to_bytes(2, "big")
                         + segment + data[2:])
        return path

    assert metadata_left_out(with_app13(0x0404)) == ["IPTC"]
    assert metadata_left_out(with_app13(0x03ED)) == []  # Photoshop's resolution: no IPTC
    assert cli.main(["upsample", str(rated), str(tmp_path / "o.jpg"), "-s", "2",
                     "-m", "nearest"]) == 0
    assert "rated.jpg: its XMP metadata (ratings, keywords" in capsys.readouterr().err
    assert cli.main(["watercolor", str(tiff), str(tmp_path / "w.tif")]) == 0
    assert "credit.tif: its IPTC metadata" in capsys.readouterr().err
    assert cli.main(["upsample", str(plain), str(tmp_path / "p.jpg"), "-s", "2",
                     "-m", "nearest"]) == 0
    assert "metadata" not in capsys.readouterr().err


def test_banded_writes_count_the_floats_they_clip(tmp_path, rng):
    """The banded writer (the CLI's) checked the depth on a 1x1 probe of zeros, so
    its message could never say how many samples were clipped."""
    image = rng.random((12, 10), dtype=np.float32) * 1.5 - 0.25
    outside = int(np.count_nonzero((image < 0) | (image > 1)))
    with pytest.warns(UserWarning) as caught:
        write_image_bands(tmp_path / "out.png", image.shape, image.dtype, _bands(image, 4))
    said = [str(w.message) for w in caught]
    assert any(f"{outside} samples" in m and "were clipped" in m for m in said), said


def test_the_clip_count_follows_the_bands_own_type(tmp_path):
    """Bands of uint8 declared float32 were counted as clipped (48 samples, "1e+02 %")
    though nothing was."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        write_image_bands(tmp_path / "o.png", (4, 4, 3), np.float32,
                          [np.full((4, 4, 3), 200, np.uint8)])
    assert not [w for w in caught if "clipped" in str(w.message)], [str(w.message)
                                                                    for w in caught]
