"""Comparison sheets (`pixmig compare`): layout, panel contents, crop choice, CLI."""

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import cli, compare
from pixmig_cl.compare import (GAP, LABEL_FONT_SIZE, auto_crop, compare_sheet, contact_sheet,
                               crop_size, label_height, sheet_layout, sheet_shape)
from pixmig_cl.imagefile import read_image, write_image

LABEL = label_height(LABEL_FONT_SIZE)


def run(argv, capsys):
    code = cli.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def panel(sheet, index, columns, shape):
    """Panel `index` of a sheet whose cells are exactly `shape` (rows, cols) wide."""
    rows, cols = shape
    x = GAP + (index % columns) * (cols + GAP)
    y = GAP + (index // columns) * (rows + LABEL + GAP) + LABEL
    return sheet[y:y + rows, x:x + cols]


@pytest.fixture
def photo(rng):
    # Smooth blobs plus noise: texture for every method, cheap at scale 2.
    rows, cols = np.mgrid[0:70, 0:100]
    base = 120 + 80 * np.sin(rows / 6.0)[..., None] * np.cos(cols / 9.0)[..., None]
    noise = rng.normal(0, 12, (70, 100, 3))
    return np.clip(base + noise, 0, 255).astype(np.uint8)


def test_default_methods_are_every_method_classic_first():
    methods = compare.default_methods()
    assert sorted(methods) == sorted(pixmig_cl.METHODS)
    assert methods[:3] == ("nearest", "bilinear", "bicubic")


def test_sheet_layout_and_panels_equal_the_method_outputs(photo):
    scale, crop = 2, (30, 20, 8, 60)  # 120 px panels: wider than every label
    row, col, height, width = crop
    methods = compare.default_methods()
    sheet, used = compare_sheet(photo, scale, crop=crop, return_crop=True)
    assert used == crop
    shape = (height * scale, width * scale)
    assert sheet.dtype == np.uint8
    assert sheet.shape == (2 * (shape[0] + LABEL + GAP) + GAP, 3 * (shape[1] + GAP) + GAP, 3)
    cut = np.s_[row * scale:(row + height) * scale, col * scale:(col + width) * scale]
    crop_pixels = photo[row:row + height, col:col + width]
    # The margin: 16 input pixels each side, clipped by the image border.
    top, left, bottom, right = row - 16, col - 16, row + height + 16, col + width + 16
    context = photo[max(top, 0):bottom, max(left, 0):right]
    inner = np.s_[(row - max(top, 0)) * scale:(row - max(top, 0) + height) * scale,
                  (col - max(left, 0)) * scale:(col - max(left, 0) + width) * scale]
    for index, method in enumerate(methods):
        shown = panel(sheet, index, 3, shape)
        if method == "nearest":
            expected = np.repeat(np.repeat(crop_pixels, scale, 0), scale, 1)
        elif method in ("bilinear", "bicubic"):
            # Local filters: the crop with its margin gives the full image's result.
            expected = pixmig_cl.upsample(photo, scale, method=method)[cut]
        elif method == "migrate":  # the whole photo's noise level, not the context's
            expected = pixmig_cl.upsample(context, scale, method=method,
                                          noise=pixmig_cl.estimate_noise(photo))[inner]
        else:
            expected = pixmig_cl.upsample(context, scale, method=method)[inner]
        assert np.array_equal(shown, expected), method
        strip = sheet[GAP + (index // 3) * (shape[0] + LABEL + GAP):][:LABEL]
        strip = strip[:, GAP + (index % 3) * (shape[1] + GAP):][:, :shape[1]]
        assert (strip < 100).any(), f"no label text above {method}"


def test_methods_subset_in_the_given_order_and_one_row(photo):
    crop = (0, 0, 10, 50)
    sheet = compare_sheet(photo, 3, methods=["migrate", "nearest"], crop=crop)
    assert sheet.shape == (30 + LABEL + 2 * GAP, 2 * (150 + GAP) + GAP, 3)
    assert np.array_equal(panel(sheet, 1, 2, (30, 150)),
                          np.repeat(np.repeat(photo[:10, :50], 3, 0), 3, 1))


def test_narrow_panels_get_cells_wide_enough_for_their_labels(photo):
    sheet = compare_sheet(photo, 2, methods=["nearest", "geodesic"], crop=(0, 0, 3, 3))
    assert sheet.shape[1] > 2 * (6 + GAP)  # not cut to the 6 px panels
    assert sheet.shape[0] == 6 + LABEL + 2 * GAP


def test_grey_sixteen_bit_and_alpha_inputs_give_rgb8_sheets(rng):
    grey = rng.integers(0, 65536, (12, 12), dtype=np.uint16)
    sheet = compare_sheet(grey, 2, methods=["nearest"], crop=(0, 0, 12, 12))
    assert sheet.dtype == np.uint8 and sheet.shape[2] == 3
    expected = np.rint(np.repeat(np.repeat(grey, 2, 0), 2, 1) / 257.0).astype(np.uint8)
    assert np.array_equal(panel(sheet, 0, 1, (24, 24))[..., 1], expected)
    clear = np.zeros((12, 12, 4), np.uint8)  # fully transparent: the sheets' checkerboard
    sheet = compare_sheet(clear, 2, methods=["nearest"], crop=(0, 0, 12, 12))
    shown = panel(sheet, 0, 1, (24, 24))
    np.testing.assert_array_equal(shown, compare.as_rgb8(np.zeros((24, 24, 4), np.uint8)))
    assert set(np.unique(shown)) == {204, 255}


def test_crop_size_rule():
    assert crop_size(8, (500, 500)) == (40, 40)
    assert crop_size(2, (500, 500)) == (160, 160)
    assert crop_size(32, (500, 500)) == (10, 10)
    assert crop_size(2, (50, 500)) == (50, 160)  # never larger than the image


def test_auto_crop_centres_an_off_centre_step_edge():
    image = np.zeros((60, 100), np.uint8)
    image[:, 75:] = 200  # vertical step edge far right of centre
    row, col, height, width = auto_crop(image, crop_size(8, image.shape))
    assert (height, width) == (40, 40)
    assert col < 75 <= col + width and abs(col + width / 2 - 75) <= 1
    assert row == 10  # the edge is the same all along: the window nearest the centre


def test_auto_crop_finds_a_small_corner_blob_and_a_horizontal_edge():
    image = np.full((80, 90, 3), 90, np.uint8)
    image[60:66, 8:14] = (250, 10, 10)
    row, col, height, width = auto_crop(image, (20, 20))
    assert abs(row + 10 - 63) <= 1 and abs(col + 10 - 11) <= 1
    edge = np.zeros((90, 50), np.float32)
    edge[20:] = 1.0
    row, col, _, _ = auto_crop(edge, (30, 30))
    assert abs(row + 15 - 20) <= 1 and col == 10


def test_auto_crop_ignores_colour_hidden_under_transparency(rng):
    """Review finding: busy colour under alpha 0 drew the crop to nothing visible.
    The crop follows premultiplied colour: here the one visible edge."""
    image = np.zeros((60, 120, 4), np.uint8)
    image[:, :60, :3] = rng.integers(0, 256, (60, 60, 3))   # noise, fully transparent
    image[:, 60:, 3] = 255
    image[:, 90:, :3] = 200                                  # a visible step at column 90
    row, col, height, width = auto_crop(image, (20, 20))
    assert col >= 60 and abs(col + width / 2 - 90) <= 1
    # A cutout's outline is an edge too: opaque grey on transparent.
    cutout = np.zeros((60, 120, 2), np.uint8)
    cutout[20:40, 80:100] = (128, 255)
    row, col, height, width = auto_crop(cutout, (10, 10))
    assert 70 <= col and col + width <= 110 and 10 <= row and row + height <= 50


def test_auto_crop_of_a_flat_image_is_centred():
    assert auto_crop(np.full((50, 70), 7, np.uint8), (20, 30)) == (15, 20, 20, 30)


def test_compare_sheet_chooses_the_crop_at_the_edge():
    image = np.zeros((60, 100, 3), np.uint8)
    image[:, 20:] = 255
    _, (row, col, height, width) = compare_sheet(image, 8, methods=["nearest"],
                                                 return_crop=True)
    assert (height, width) == (40, 40) and col <= 20 < col + width


@pytest.mark.parametrize("crop", [(0, 0, 0, 5), (-1, 0, 3, 3), (60, 0, 11, 5), (0, 95, 5, 6)])
def test_crop_outside_the_image_is_a_value_error(photo, crop):
    with pytest.raises(ValueError, match="crop"):
        compare_sheet(photo, 2, crop=crop, methods=["nearest"])


def test_a_thesis_panel_is_migrate_with_the_thesis_preset(photo, monkeypatch):
    """``thesis`` beside ``migrate``: the preset's own output, labelled as such."""
    labels = []
    make_sheet = compare.contact_sheet
    monkeypatch.setattr(compare, "contact_sheet",
                        lambda pictures, names, *a, **k: labels.extend(names)
                        or make_sheet(pictures, names, *a, **k))
    scale, crop = 2, (30, 5, 8, 90)  # 180 px panels: wider than the labels
    row, col, height, width = crop
    sheet = compare_sheet(photo, scale, methods=compare.parse_methods("migrate,thesis"),
                          crop=crop)
    assert labels == ["migrate 2x", "migrate (thesis) 2x"]
    context = photo[row - 16:row + height + 16, :]
    inner = np.s_[16 * scale:(16 + height) * scale, col * scale:(col + width) * scale]
    shape = (height * scale, width * scale)
    assert sheet.shape[1] == 2 * (shape[1] + GAP) + GAP
    thesis = pixmig_cl.upsample(context, scale, preset="thesis")[inner]
    assert np.array_equal(panel(sheet, 1, 2, shape), thesis)
    default = pixmig_cl.upsample(context, scale, noise=pixmig_cl.estimate_noise(photo))[inner]
    assert np.array_equal(panel(sheet, 0, 2, shape), default)
    assert not np.array_equal(panel(sheet, 0, 2, shape), thesis)


def test_unknown_method_is_a_value_error(photo):
    with pytest.raises(ValueError, match="unknown method"):
        compare_sheet(photo, 2, methods=["nearest", "lanczos"])


def test_contact_sheet_keeps_its_layout_for_the_other_commands(rng):
    tiles = [rng.integers(0, 256, (20, 60, 3), dtype=np.uint8) for _ in range(5)]
    sheet = contact_sheet(tiles, [f"seed {k}" for k in range(5)])
    assert sheet.shape == (2 * (20 + 16 + 6) + 6, 3 * (60 + 6) + 6, 3)
    assert np.array_equal(sheet[6 + 16:6 + 16 + 20, 6:66], tiles[0])
    assert cli.contact_sheet is contact_sheet


def test_labels_wider_than_small_pictures_widen_their_cells(rng):
    """`warp --variations` of a sprite once ran its labels together: "seed 1seed 2"."""
    tiles = [rng.integers(0, 256, (12, 10, 3), dtype=np.uint8) for _ in range(2)]
    sheet = contact_sheet(tiles, ["seed 1", "seed 2"], 2)
    cell = (sheet.shape[1] - 6) // 2 - 6
    assert cell > 10  # wider than the pictures
    label_strip = sheet[6:6 + 16]
    blank = np.all(label_strip == 255, axis=(0, 2))
    assert blank[6 + cell - 2:6 + cell + 6].all()  # white between the two labels


# ------------------------------------------------------------------------ CLI

@pytest.fixture
def photo_file(tmp_path, photo):
    path = tmp_path / "in.png"
    write_image(path, photo)
    return path


def test_cli_writes_a_sheet_of_every_method(tmp_path, photo_file, photo, capsys):
    out = tmp_path / "sheet.png"
    code, _, err = run(["compare", photo_file, "--scale", "4", "-o", out], capsys)
    assert code == 0, err
    sheet = read_image(out)
    # Automatic crop: 80 input px wanted, the image has 70 rows and 100 columns.
    assert sheet.shape == (2 * (280 + LABEL + GAP) + GAP, 3 * (320 + GAP) + GAP, 3)
    assert f"wrote {out}" in err and "crop" in err


def test_cli_crop_and_methods(tmp_path, photo_file, photo, capsys):
    out = tmp_path / "sheet.jpg"
    code, _, err = run(["compare", photo_file, "-s", "2", "-o", out, "--crop", "5,6,20,60",
                        "--methods", "nearest,bicubic", "-q"], capsys)
    assert code == 0 and err == ""
    assert read_image(out).shape == (40 + LABEL + 2 * GAP, 2 * (120 + GAP) + GAP, 3)


@pytest.mark.parametrize("crop, needle", [
    ("60,0,20,20", "reaches outside the 100x70 image"),
    ("0,90,5,20", "reaches outside"),
    ("1,2,3", "ROW,COL,HEIGHT,WIDTH"),
    ("a,b,c,d", "four integers"),
    ("0,0,0,4", "at least 1"),
])
def test_cli_bad_crop_is_exit_2_with_one_line(tmp_path, photo_file, capsys, crop, needle):
    out = tmp_path / "sheet.png"
    code, _, err = run(["compare", photo_file, "-s", "2", "-o", out, "--crop", crop], capsys)
    assert code == 2
    lines = [line for line in err.strip().splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("pixmig: error:") and needle in lines[0], err
    assert not out.exists()


def test_cli_negative_crop_says_to_use_the_equals_form(tmp_path, photo_file, capsys):
    """argparse takes "-1,0,8,8" for an option; the one line says how to pass it."""
    out = tmp_path / "sheet.png"
    with pytest.raises(SystemExit) as stop:
        cli.main(["compare", str(photo_file), "-s", "2", "-o", str(out), "--crop", "-1,0,8,8"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1
    assert "--crop=-1,0,8,8" in err and not out.exists()
    with pytest.raises(SystemExit):            # no value at all: no '=' hint
        cli.main(["compare", str(photo_file), "-s", "2", "--crop"])
    err = capsys.readouterr().err
    assert "expected one argument" in err and "'='" not in err


def test_cli_unknown_method_and_same_file(tmp_path, photo_file, capsys):
    code, _, err = run(["compare", photo_file, "-s", "2", "-o", tmp_path / "s.png",
                        "--methods", "nearest,sinc"], capsys)
    assert code == 2 and "unknown method(s) sinc" in err and "nearest, thesis" in err
    for empty in ("", ","):  # an empty list is an error, not the default sheet
        code, _, err = run(["compare", photo_file, "-s", "2", "-o", tmp_path / "e.png",
                            "--methods", empty], capsys)
        assert code == 2 and "no methods given" in err and not (tmp_path / "e.png").exists()
    code, _, err = run(["compare", photo_file, "-s", "2", "-o", tmp_path / "t.png",
                        "--methods", "thesis", "--crop", "0,0,8,8", "-q"], capsys)
    assert code == 0 and read_image(tmp_path / "t.png").shape[0] == 16 + LABEL + 2 * GAP, err
    code, _, err = run(["compare", photo_file, "-s", "2", "-o", photo_file], capsys)
    assert code == 2 and "overwrite the input" in err


def test_as_rgb8_is_always_a_writable_copy(rng):
    image = rng.integers(0, 256, (5, 6, 3), dtype=np.uint8)
    image.flags.writeable = False  # as an image read from a file may be
    rgb = compare.as_rgb8(image)
    rgb[0, 0] = (1, 2, 3)  # `pixmig segments` draws on it
    assert rgb.flags.writeable and not np.shares_memory(rgb, image)


def test_as_rgb8_shows_alpha_over_a_checkerboard():
    image = np.zeros((16, 16, 4), np.uint8)
    image[..., :3] = (255, 0, 255)           # hidden under alpha 0 on the left
    image[:, 8:] = (10, 20, 30, 255)         # opaque on the right
    image[4, 12, 3] = 128                    # and one half-transparent pixel
    rgb = compare.as_rgb8(image)
    np.testing.assert_array_equal(rgb[0, 0], (255, 255, 255))   # light square
    np.testing.assert_array_equal(rgb[8, 0], (204, 204, 204))   # dark square
    np.testing.assert_array_equal(rgb[0, 9], (10, 20, 30))
    np.testing.assert_array_equal(rgb[4, 12], np.rint(np.array([10, 20, 30]) * 128 / 255
                                                       + 204 * (1 - 128 / 255)))
    grey_alpha = np.dstack([np.full((4, 4), 50, np.uint16), np.full((4, 4), 65535, np.uint16)])
    np.testing.assert_array_equal(compare.as_rgb8(grey_alpha), np.full((4, 4, 3), 50 / 257).round())


def test_more_columns_than_panels_leave_no_empty_columns(rng):
    image = rng.integers(0, 256, (12, 12, 3), dtype=np.uint8)
    wide = compare_sheet(image, 2, methods=["nearest", "bilinear"], crop=(0, 0, 12, 12),
                         columns=10)
    two = compare_sheet(image, 2, methods=["nearest", "bilinear"], crop=(0, 0, 12, 12),
                        columns=2)
    np.testing.assert_array_equal(wide, two)


def test_the_flattening_warning_names_the_input_not_the_crop():
    """compare upsamples a crop with context: the warning gave that region's size."""
    import warnings

    image = (np.random.default_rng(0).random((2, 256, 3)) * 255).astype(np.uint8)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        compare_sheet(image, 2, methods=["bicubic", "roundup", "geodesic"])
    texts = [str(w.message) for w in caught if "clips the" in str(w.message)]
    assert len(texts) == 2 and all("a 256x2 image" in text for text in texts), texts
    assert all(w.filename == __file__ for w in caught if "clips the" in str(w.message))
    # The sheet has no mask to set: the advice is an upsample of its own.
    assert "upsampled alone with a mask of 7 or less, roundup keeps its detail" in texts[0]


def test_a_narrow_margin_keeps_the_crops_own_flattening_warning():
    import warnings

    image = (np.random.default_rng(1).random((64, 64, 3)) * 255).astype(np.uint8)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        compare_sheet(image, 2, methods=["roundup"], crop=(30, 30, 4, 4), margin=0)
    assert any("a 4x4 image clips the" in str(w.message) for w in caught), caught


@pytest.mark.parametrize("shape, labels, columns, font", [
    ((5, 7), ["a", "b", "c"], None, None), ((40, 30), ["seed 1", "seed 2"], 2, None),
    ((3, 4), ["a long label that is wider than the picture"] * 5, 2, LABEL_FONT_SIZE),
    ((64, 80, 3), ["x"], 1, 12)])
def test_sheet_shape_is_the_drawn_sheets(shape, labels, columns, font):
    pictures = [np.zeros(shape, np.uint8)] * len(labels)
    sheet = contact_sheet(pictures, labels, columns, font_size=font)
    assert sheet.shape[:2] == sheet_shape(shape, labels, columns, font_size=font)


@pytest.mark.parametrize("kwargs", [dict(), dict(methods=["nearest", "thesis"], columns=1),
                                    dict(crop=(3, 4, 9, 30), columns=5)])
def test_sheet_layout_knows_the_sheets_size_before_the_work(photo, kwargs):
    layout = sheet_layout(photo, 2, **kwargs)
    sheet, crop = compare_sheet(photo, 2, return_crop=True, **kwargs)
    assert sheet.shape[:2] == layout.shape and crop == layout.crop


@pytest.mark.parametrize("kwargs, needle", [
    (dict(columns=0), "columns must be a whole number"), (dict(margin=-1), "margin"),
    (dict(panel_px=0), "panel_px")])
def test_compare_sheet_checks_its_keywords(photo, kwargs, needle):
    from pixmig_cl.checks import ParameterError

    with pytest.raises(ParameterError, match=needle):
        compare_sheet(photo, 2, **kwargs)


def test_cli_refuses_a_sheet_too_big_for_its_format_before_any_work(tmp_path, photo_file,
                                                                    capsys, monkeypatch):
    """Review finding: a sheet over WebP's 16383 px was refused after 9 s of
    upsampling; now from its layout (labels and gaps included), before."""
    from pixmig_cl import compare

    def no_work(*args, **kwargs):
        raise AssertionError("upsampled before refusing")

    monkeypatch.setattr(compare, "upsample_crop", no_work)
    out = tmp_path / "sheet.webp"
    code, _, err = run(["compare", photo_file, "-s", "32", "--crop", "0,0,10,100",
                        "--columns", "6", "-o", out], capsys)   # 6 x 3200 px wide
    assert code == 2 and "WebP stores at most 16383" in err and "6 panels" in err, err
    assert err.count("\n") == 1 and not out.exists()
    code, _, err = run(["compare", photo_file, "-s", "2", "--columns", "0", "-o", out],
                       capsys)
    assert code == 2 and "--columns must be at least 1" in err


@pytest.mark.parametrize("pictures, labels, columns, needle", [
    (3, ["a"], None, "one label per picture"), (0, [], None, "at least one picture"),
    (2, ["a", "b"], -1, "columns"), (2, ["a", "b"], 1.5, "columns")])
def test_contact_sheet_checks_its_arguments(pictures, labels, columns, needle):
    from pixmig_cl.checks import ParameterError

    with pytest.raises(ParameterError, match=needle):
        contact_sheet([np.zeros((4, 4), np.uint8)] * pictures, labels, columns)


def test_contact_sheet_refuses_pictures_of_different_sizes():
    # The sheet is laid out from the first picture: a larger one was cut off.
    from pixmig_cl.checks import ParameterError

    grey, colour = np.zeros((10, 10), np.uint8), np.zeros((10, 10, 4), np.float32)
    assert contact_sheet([grey, colour], ["a", "b"]).dtype == np.uint8  # layouts may differ
    with pytest.raises(ParameterError, match="pictures of one size, got 10x10 first and "
                                             "80x50 at 1"):
        contact_sheet([grey, np.zeros((50, 80), np.uint8)], ["a", "b"])


def test_contact_sheet_default_columns_are_a_near_square_grid():
    """The docstring once said all in one row; six pictures make 3 x 2."""
    from pixmig_cl.compare import GAP, contact_sheet, label_height

    sheet = contact_sheet([np.zeros((10, 60), np.uint8)] * 6, [str(k) for k in range(6)])
    assert sheet.shape[:2] == (2 * (10 + label_height(None) + GAP) + GAP, 3 * (60 + GAP) + GAP)
    assert "ceil(sqrt(len(pictures)))" in contact_sheet.__doc__


def test_upsample_crop_checks_its_crop_and_method(rng):
    """A crop reaching past the image came back (20, 20, 3) instead of (40, 40, 3),
    one above it (0, 20, 3), and a float crop 1.5 was cut to 1 without a word."""
    from pixmig_cl.checks import ParameterError

    image = rng.integers(0, 256, (40, 40, 3), dtype=np.uint8)
    assert compare.upsample_crop(image, 2, (30, 30, 10, 10), "nearest").shape == (20, 20, 3)
    for crop, message in (((30, 30, 20, 20), "reaches outside the 40x40 image"),
                          ((-5, 0, 10, 10), "reaches outside"),
                          ((100, 100, 5, 5), "reaches outside"),
                          ((1.5, 0, 8, 8), "four whole numbers"),
                          ((0, 0, 8), "four whole numbers")):
        with pytest.raises(ParameterError, match=message):
            compare.upsample_crop(image, 2, crop, "nearest")
    with pytest.raises(ParameterError, match="four whole numbers"):
        compare.compare_sheet(image, 2, crop=(1.5, 0, 8, 8), methods=["nearest"])
    with pytest.raises(ParameterError, match="unknown method"):
        compare.upsample_crop(image, 2, (0, 0, 8, 8), "lanczos")
    # Whole numbers of any type are whole numbers (8.0 worked before the check).
    assert compare.upsample_crop(image, 2, (8.0, np.int64(0), np.float32(8), 8),
                                 "nearest").shape == (16, 16, 3)


def test_a_crop_of_huge_or_odd_numbers_is_refused_in_one_line():
    from fractions import Fraction

    from pixmig_cl.checks import ParameterError

    with pytest.raises(ParameterError, match="reaches outside"):
        compare.check_crop((0, 0, 10**400, 8), (32, 32, 3))
    assert compare.check_crop((Fraction(8), 0, 8, 8), (32, 32, 3)) == (8, 0, 8, 8)
    for bad in (Fraction(3, 2), float("nan"), float("inf"), np.True_, True):
        with pytest.raises(ParameterError, match="four whole numbers"):
            compare.check_crop((bad, 0, 8, 8), (32, 32, 3))
