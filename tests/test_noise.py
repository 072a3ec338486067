"""The input's noise level (pixmig_cl/noise.py) and what migrate does with it:
the election's floor and the back-projection's soft threshold
(kernels/backproject.cl residual_target, MigrateParams.noise).

Stated tolerances: noise_sigma against the plain per-block float64 reference
tests/reference/noise.py 1e-5 relative (its second differences are float32); the estimate of white noise within 10 % of its sigma on 256x256 (the
2nd percentile of 2500 block means); residual_target with a threshold 2e-6
absolute, as without (tests/test_backproject.py).
"""

import re

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import noise, stages
from pixmig_cl.upsample import (MigrateParams, check_noise, effective_edge_floor,
                                parse_migrate_param, resolve_noise)

from .patterns import structured, upload
from .reference import backproject as bp_ref
from .reference import noise as ref


def grain(rng, shape, sigma, level=0.5):
    return (level + rng.normal(0, sigma, shape)).astype(np.float32)


# ------------------------------------------------------------------ estimator

@pytest.mark.parametrize("channels,alpha", [(1, False), (3, False), (2, True), (4, True)])
def test_noise_sigma_matches_the_plain_reference(rng, channels, alpha):
    colour = grain(rng, (63, 67, channels), 0.02)
    colour[5:20, 10:30] += np.linspace(0, 0.3, 20)[None, :, None]  # shading, detail
    colour[30:, :12] = 1.0                                          # clipped: left out
    if alpha:
        colour[..., -1] = 1.0
        colour[:9, 40:, -1] = 0.5                                   # not opaque: left out
    got = noise.noise_sigma(colour, alpha)
    want = ref.noise_sigma(colour, alpha)
    assert want > 0
    assert got == pytest.approx(want, rel=1e-5)


@pytest.mark.parametrize("sigma", [1 / 255, 2 / 255, 5 / 255, 0.05])
def test_white_noise_reads_its_sigma(rng, sigma):
    assert noise.noise_sigma(grain(rng, (256, 256, 1), sigma)) == pytest.approx(sigma, rel=0.1)


def test_ramps_constants_and_tiny_images_read_no_noise(rng):
    r, c = np.mgrid[0:80, 0:90].astype(np.float32)
    ramp = (0.1 + 0.004 * r + 0.003 * c)[..., None]
    assert noise.noise_sigma(ramp) == pytest.approx(0.0, abs=1e-7)   # linear: no 2nd difference
    assert noise.noise_sigma(np.full((80, 90, 3), 0.4, np.float32)) == 0.0
    tiny = grain(rng, (51, 52, 1), 0.05)                              # 99 blocks < MIN_BLOCKS
    assert noise.noise_sigma(tiny) == 0.0
    assert noise.noise_sigma(grain(rng, (52, 52, 1), 0.05)) > 0.04     # 100 blocks
    assert noise.noise_sigma(grain(rng, (2, 500, 1), 0.05)) == 0.0


def test_the_flattest_blocks_are_read_not_the_detail(rng):
    """Noise of 2/255 everywhere, strong texture on half the picture: the estimate
    is the noise's (the flattest 2 % of blocks are 4 % of the noise-only ones: a
    little high), while the mean of the second difference is the texture's."""
    image = grain(rng, (200, 200, 1), 2 / 255)
    image[:100] += 0.1 * np.sign(rng.normal(size=(100, 200, 1)))
    assert noise.noise_sigma(image) == pytest.approx(2 / 255, rel=0.15)
    assert noise.noise_sigma(image[:95]) > 10 / 255     # texture alone reads as noise


def test_a_letterbox_is_no_information_not_no_noise(rng):
    """Constant rows and columns at the borders (a letterbox, a pillarbox) are dropped,
    so the grain's level is read (it read 0 with 6 % of the picture letterboxed)."""
    image = grain(rng, (256, 256, 3), 5 / 255)
    image[:40] = 0.0                                   # black bars, clipped too
    image[-30:] = (0.3, 0.2, 0.1)
    image[:, :25] = 0.6
    assert noise.noise_sigma(image) == pytest.approx(5 / 255, rel=0.1)
    assert noise.noise_sigma(image) == pytest.approx(ref.noise_sigma(image), rel=1e-5)


def test_drawn_graphics_and_text_read_no_noise():
    """Plain grounds inside the picture are read: text and flat shapes read 0 (with
    the flat blocks left out, the text's own edges had read 21/255)."""
    from PIL import Image, ImageDraw

    picture = Image.new("RGB", (200, 120), (240, 240, 235))
    draw = ImageDraw.Draw(picture)
    for line in range(6):
        draw.text((5, 5 + 18 * line), "The quick brown fox jumps over", fill=(20, 20, 30))
    draw.ellipse((120, 60, 180, 110), fill=(230, 200, 40), outline=(20, 20, 20))
    assert pixmig_cl.estimate_noise(np.asarray(picture)) == 0.0


@pytest.mark.parametrize("base", [2.0, -0.5, 3.99])
def test_floats_beyond_0_1_are_read_not_taken_as_clipped(rng, base):
    """An HDR or offset float picture: only its own extremes count as clipped."""
    image = grain(rng, (128, 128, 3), 3 / 255, level=base)
    assert noise.noise_sigma(image) == pytest.approx(3 / 255, rel=0.1)


def test_a_level_under_one_16_bit_step_reads_0(rng):
    assert noise.noise_sigma(grain(rng, (128, 128, 1), 0.4 / 65535)) == 0.0
    assert noise.noise_sigma(grain(rng, (128, 128, 1), 3 / 65535)) > 0


def test_clipped_and_transparent_pixels_are_left_out(rng):
    sigma = 3 / 255
    image = grain(rng, (120, 120, 2), sigma)
    image[..., 1] = 1.0
    # A quarter black (clipped noise reads low), a quarter transparent with loud colour.
    image[:60, :60, 0] = 0.0
    image[60:, 60:, 0] = grain(rng, (60, 60), 0.2)
    image[60:, 60:, 1] = 0.0
    assert noise.noise_sigma(image, alpha=True) == pytest.approx(sigma, rel=0.15)
    opaque_none = image.copy()
    opaque_none[..., 1] = 0.5
    assert noise.noise_sigma(opaque_none, alpha=True) == 0.0


def test_large_images_are_read_on_bands_of_blocks(rng, monkeypatch):
    image = grain(rng, (300, 200, 1), 4 / 255)
    full = noise.noise_sigma(image)
    monkeypatch.setattr(noise, "MAX_PIXELS", 300 * 200 // 3)   # every 3rd row of blocks
    banded = noise.noise_sigma(image)
    assert banded != full
    assert banded == pytest.approx(ref.noise_sigma(image, stride=3), rel=1e-5)
    assert banded == pytest.approx(4 / 255, rel=0.15)


def test_estimate_noise_takes_any_image_type(rng):
    values = np.clip(0.5 + rng.normal(0, 3 / 255, (120, 130, 3)), 0, 1)
    as_uint8 = np.round(values * 255).astype(np.uint8)
    as_uint16 = np.round(values * 65535).astype(np.uint16)
    read8, read16 = pixmig_cl.estimate_noise(as_uint8), pixmig_cl.estimate_noise(as_uint16)
    assert read8 == pytest.approx(3 / 255, rel=0.15)
    assert read16 == pytest.approx(read8, rel=0.05)
    assert pixmig_cl.estimate_noise(values[..., 0]) == pytest.approx(3 / 255, rel=0.15)
    with pytest.raises(ValueError, match="shape"):
        pixmig_cl.estimate_noise(np.zeros((3, 4, 5, 6)))


# ---------------------------------------------------------- the soft threshold

@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("sub", [1, 4])
def test_residual_target_threshold_reference(rt, rng, channels, sub):
    rows, cols, shrink = 6, 9, 0.15
    source = rng.random((rows, cols, channels), dtype=np.float32)
    render = rng.random((rows * sub, cols * sub, channels), dtype=np.float32)
    out = stages.residual_target(rt, upload(rt, source), upload(rt, render), rows, cols,
                                 channels, sub, shrink)
    got = stages.from_device(rt, out, (rows, cols, channels), np.float32)
    colour = channels - 1 if channels in (2, 4) else channels   # alpha is not shrunk
    want = bp_ref.residual_target(source, render, sub, shrink, colour)
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-6)
    plain = bp_ref.residual_target(source, render, sub)
    inside = np.abs(plain[..., :colour]) < shrink - 1e-5
    assert inside.any() and (got[..., :colour][inside] == 0).all()
    if colour < channels:
        np.testing.assert_allclose(got[..., -1], plain[..., -1], rtol=0, atol=2e-6)


def test_residual_target_threshold_structured(rt):
    rows, cols, channels, sub = 6, 9, 3, 3
    fine, coarse = structured(rows * sub, cols * sub, channels), structured(rows, cols, channels)
    for name, render in fine.items():
        source = coarse[name][::-1].copy()
        out = stages.residual_target(rt, upload(rt, source), upload(rt, render), rows, cols,
                                     channels, sub, 0.25)
        got = stages.from_device(rt, out, (rows, cols, channels), np.float32)
        np.testing.assert_allclose(got, bp_ref.residual_target(source, render, sub, 0.25),
                                   rtol=0, atol=2e-6, err_msg=name)


# ---------------------------------------------------------------- parameters

def test_noise_parameter_values():
    assert check_noise("auto") == check_noise(" AUTO ") == "auto"
    assert check_noise("0.01") == 0.01 and check_noise(0) == 0.0
    for bad in ("loud", -0.1, 2.0, float("nan"), None):
        with pytest.raises(ValueError, match="noise"):
            check_noise(bad)
    assert parse_migrate_param("noise=0.02") == ("noise", "0.02")
    thesis = pixmig_cl.PRESETS["thesis"]
    assert parse_migrate_param("noise=auto", thesis) == ("noise", "auto")  # not typed as 0.0
    assert check_noise("-0") == 0.0 and str(check_noise(-0.0)) == "0.0"
    for bad in (True, b"auto", "1e3", "nan"):
        with pytest.raises(ValueError, match="noise must be 'auto' or a standard deviation"):
            check_noise(bad)
    assert MigrateParams(noise="0.02").check().noise == 0.02
    assert pixmig_cl.PRESETS["default"].noise == "auto"
    assert pixmig_cl.PRESETS["thesis"].noise == 0.0


def test_a_noise_nothing_reads_is_refused():
    """The thesis preset elects no edges and back-projects nothing: a noise level
    given there would do nothing, so it is an error ("auto" reads 0 there)."""
    with pytest.raises(ValueError, match="noise acts on the edge election"):
        MigrateParams(noise=0.01, edge_floor=0, edge_peak=0, backproject=0).check()
    image = np.full((8, 8), 0.5, np.float32)
    with pytest.raises(ValueError, match="leave noise out"):
        pixmig_cl.upsample(image, 2, preset="thesis", noise=0.01)
    pixmig_cl.upsample(image, 2, preset="thesis", noise="auto")
    MigrateParams(noise=0.01, edge_floor=0, edge_peak=0).check()      # the back-projection
    MigrateParams(noise=0.01, backproject=0).check()                  # the election
    assert resolve_noise(pixmig_cl.PRESETS["thesis"].__class__(
        **{**pixmig_cl.PRESETS["thesis"].__dict__, "noise": "auto"}), image, 2).noise == 0


def test_resolve_noise_reads_the_image_once(rng):
    image = grain(rng, (100, 100, 3), 5 / 255)
    settings = resolve_noise(MigrateParams().check(), image, 4)
    assert settings.noise == pytest.approx(noise.noise_sigma(image))
    assert resolve_noise(MigrateParams(noise=0.01).check(), image, 4).noise == 0.01
    assert resolve_noise(MigrateParams(noise_floor=0, noise_shrink=0).check(), image,
                         4).noise == 0
    assert resolve_noise(MigrateParams().check(), image, 1).noise == 0   # U = 1: the input
    assert resolve_noise(MigrateParams(noise=0.01).check(), image, 1).noise == 0.01
    assert effective_edge_floor(settings) == pytest.approx(4.0 * settings.noise)
    assert effective_edge_floor(replace_noise(settings, 0.0)) == settings.edge_floor


def replace_noise(settings, value):
    from dataclasses import replace

    return replace(settings, noise=value)


def test_cli_noise_option(tmp_path, capsys):
    from pixmig_cl import cli
    from pixmig_cl.imagefile import read_image, write_image

    rng = np.random.default_rng(3)
    source = tmp_path / "grain.png"
    write_image(source, np.round(np.clip(0.5 + rng.normal(0, 4 / 255, (60, 60)), 0, 1)
                                 * 255).astype(np.uint8))
    out = tmp_path / "out.png"
    assert cli.main(["upsample", str(source), str(out), "--scale", "2"]) == 0
    read = re.search(r", noise (\d+\.\d)/255 = --noise ([0-9.e-]+), ", capsys.readouterr().err)
    assert read and 3.0 <= float(read.group(1)) <= 5.0
    # The figure printed gives the same result again (0.8/255 typed back did not).
    again = tmp_path / "again.png"
    assert cli.main(["upsample", str(source), str(again), "--scale", "2", "--noise",
                     read.group(2)]) == 0
    np.testing.assert_array_equal(read_image(again), read_image(out))
    assert "= --noise" not in capsys.readouterr().err  # given, not read
    assert cli.main(["upsample", str(source), str(again), "--scale", "2", "--param",
                     "noise=0.01"]) == 0
    err = capsys.readouterr().err
    assert ", noise 2.6/255, " in err and "= --noise" not in err, err  # 0.01 x 255
    assert cli.main(["upsample", str(source), str(again), "--scale", "2", "--param",
                     "noise=Auto"]) == 0  # read, as "auto" is
    assert "= --noise " in capsys.readouterr().err
    for args, message in ((["--noise", "loud"], "--noise: noise must be 'auto'"),
                          (["--noise", "0.01", "--param", "noise=0.02"], "set noise twice"),
                          (["--noise", "0.01", "--method", "bicubic"], "migrate only"),
                          (["--noise", "0.01", "--preset", "thesis"], "leave noise out"),
                          (["--noise", "2"], "2 levels of 255 = 0.008), got '2'")):
        code = cli.main(["upsample", str(source), str(tmp_path / "x.png"), "--scale", "2"] + args)
        error = capsys.readouterr().err
        assert code == 2 and message in error and error.count("\n") == 1, error
    assert not (tmp_path / "x.png").exists()
    assert cli.main(["upsample", str(source), str(tmp_path / "y.png"), "--scale", "2",
                     "--noise", "0"]) == 0
    assert ", noise " not in capsys.readouterr().err


# ------------------------------------------------------------ focused guards

def noisy_field(size=64, scale=8, sigma=5 / 255, seed=11):
    """A smooth field (truth, at output size) and its block means plus white noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size * scale, 0:size * scale] / scale
    truth = 0.5 + 0.25 * np.sin(x / 7.0) * np.cos(y / 9.0)
    small = truth.reshape(size, scale, size, scale).mean(axis=(1, 3))
    return truth, np.clip(small + rng.normal(0, sigma, small.shape), 0, 1).astype(np.float32)


def false_texture(image):
    from scipy import ndimage

    blurred = ndimage.gaussian_filter(np.asarray(image, np.float64), 1.5)
    gy, gx = np.gradient(blurred)
    return np.percentile(np.hypot(gx, gy), 99.9)


def test_noise_is_not_sharpened_into_texture():
    """5/255 grain on a smooth field at 8x: with the noise read, migrate makes no
    more texture of it than bicubic (within 10 %) and is closer to the clean field;
    trusting every pixel (noise=0) made 1.7x bicubic's texture."""
    truth, noisy = noisy_field()
    bicubic = pixmig_cl.upsample(noisy, 8, method="bicubic")
    read = pixmig_cl.upsample(noisy, 8)
    exact = pixmig_cl.upsample(noisy, 8, noise=0)

    def rmse(image):
        return np.sqrt(np.mean((np.asarray(image, np.float64) - truth) ** 2))

    assert false_texture(read) <= 1.1 * false_texture(bicubic)
    assert rmse(read) <= rmse(bicubic)
    assert false_texture(exact) > 1.3 * false_texture(bicubic)   # what the guard is against
    assert rmse(exact) > rmse(bicubic)


def test_at_scale_1_a_grainy_picture_is_returned_as_it_is():
    _, noisy = noisy_field(size=24)
    image = np.round(noisy * 255).astype(np.uint8)
    np.testing.assert_array_equal(pixmig_cl.upsample(image, 1), image)


def test_clean_pictures_are_unchanged_by_the_noise_reading():
    """A noiseless anti-aliased disk reads 0: the default is noise=0 bit for bit."""
    size, scale = 40, 4
    y, x = np.mgrid[0:size * 8, 0:size * 8] / 8.0
    disk = (np.hypot(y - 19.7, x - 20.2) < 12.3).reshape(size, 8, size, 8).mean(axis=(1, 3))
    image = (0.2 + 0.6 * disk).astype(np.float32)
    assert pixmig_cl.estimate_noise(image) == 0.0
    np.testing.assert_array_equal(pixmig_cl.upsample(image, scale),
                                  pixmig_cl.upsample(image, scale, noise=0))


def test_strips_of_one_picture_share_its_noise_level(rng):
    """A lattice relaxed in strips reads one sigma, the whole picture's: grain only in the
    top half would otherwise give the strips different floors and thresholds."""
    from pixmig_cl.tiling import TiledUpsample

    image = np.full((120, 60, 3), 0.5, np.float32)
    image[:60] += rng.normal(0, 6 / 255, (60, 60, 3)).astype(np.float32)
    job = TiledUpsample(image, 2, lattice_rows=40)
    assert len(job.strips) == 3
    assert job.settings.noise == pytest.approx(pixmig_cl.estimate_noise(image))
    whole = pixmig_cl.upsample(image, 2)
    np.testing.assert_allclose(np.concatenate([band for _, band in job.bands()]), whole,
                               atol=2 / 255)


def test_drawn_pictures_of_few_colours_read_no_noise(rng):
    """Pixel art, dithering and a checkerboard are all detail: at most 64 colours
    read 0 (an ordered-dithered 4-level picture had read 26/255 and come out soft)."""
    levels = np.array([40, 100, 160, 220], np.uint8)
    bayer = np.array([[0, 2], [3, 1]])
    ramp = np.linspace(0, 3.99, 96)[None, :] + np.zeros((96, 1))
    dithered = levels[np.clip((ramp + bayer[np.arange(96) % 2][:, np.arange(96) % 2] / 4
                               ).astype(int), 0, 3)]
    checker = np.where((np.add.outer(np.arange(64), np.arange(64)) % 2) == 0, 30, 220)
    palette = rng.integers(0, 256, (64, 3)).astype(np.uint8)
    sprite = palette[rng.integers(0, 64, (80, 80))]
    for picture in (dithered, checker.astype(np.uint8), sprite):
        assert pixmig_cl.estimate_noise(picture) == 0.0
    many = rng.integers(0, 256, (65, 3)).astype(np.uint8)[rng.integers(0, 65, (80, 80))]
    assert pixmig_cl.estimate_noise(many) > 0.1          # 65 colours: read as it is


def test_estimate_noise_is_the_level_auto_uses_for_cut_outs(rng):
    """A cut-out is read premultiplied, as migrate reads it: the colour hidden under
    its transparent pixels does not count."""
    image = grain(rng, (90, 90, 4), 5 / 255)
    image[..., 3] = 1.0
    image[:20, :, 3] = 0.0                                 # transparent rows on top
    image[:20, :, :3] = rng.random((20, 90, 3))            # with loud hidden colour
    sigma = pixmig_cl.estimate_noise(image)
    assert sigma == pytest.approx(5 / 255, rel=0.15)
    np.testing.assert_array_equal(pixmig_cl.upsample(image, 2),
                                  pixmig_cl.upsample(image, 2, noise=sigma))


def test_a_compare_sheet_reads_the_whole_pictures_noise():
    """The sheet's migrate panel is what upsampling the whole picture gives, not the
    crop's own reading (a 16x crop is too small to read and had come out crisper)."""
    from pixmig_cl import compare

    _, noisy = noisy_field(size=128, sigma=8 / 255)
    image = np.round(noisy * 255).astype(np.uint8)
    _, crop = compare.compare_sheet(image, 8, methods=["migrate"], return_crop=True)
    row, col, height, width = crop
    panel = compare.upsample_crop(image, 8, crop, "migrate",
                                  noise=pixmig_cl.estimate_noise(image))
    whole = pixmig_cl.upsample(image, 8)[row * 8:(row + height) * 8, col * 8:(col + width) * 8]
    assert np.abs(panel.astype(int) - whole.astype(int)).max() <= 1
    alone = compare.upsample_crop(image, 8, crop, "migrate")   # the crop's own reading
    assert np.abs(alone.astype(int) - whole.astype(int)).max() > 1


@pytest.mark.parametrize("share", [0.02, 0.1, 0.2])
def test_a_plain_patch_inside_a_grainy_photo_is_left_out(rng, share):
    """A caption box: its constant blocks and those beside them are left out, since
    no colour is the picture's ground (it had read 0 from a patch of 2 %)."""
    image = grain(rng, (160, 160, 3), 5 / 255)
    image += np.linspace(-0.2, 0.2, 160)[None, :, None].astype(np.float32)   # not one colour
    side = int(round(np.sqrt(share) * 160))
    image[30:30 + side, 40:40 + side] = (0.2, 0.3, 0.8)
    assert noise.noise_sigma(image) == pytest.approx(5 / 255, rel=0.1)
    assert noise.noise_sigma(image) == pytest.approx(ref.noise_sigma(image), rel=1e-5)


def test_large_plain_patches_and_plain_grounds_are_read(rng):
    """Patches of 30 % of the picture (under half the blocks left), or one colour over
    a quarter of it (a ground): the constant blocks count, and the picture reads 0."""
    image = grain(rng, (160, 160, 3), 5 / 255)
    image[:88, :88] = 0.5                                   # 30 %, not at a border
    image[:88, :1] += 0.01
    assert noise.noise_sigma(image) == 0.0 == ref.noise_sigma(image)
    ground = np.full((160, 160, 3), 0.9, np.float32)        # shapes on a plain ground
    ground[20:60, 30:140] = grain(rng, (40, 110, 3), 5 / 255)
    ground[100:150, 10:80] = grain(rng, (50, 70, 3), 5 / 255, level=0.3)
    assert noise.noise_sigma(ground) == 0.0


def test_a_flat_colour_illustration_reads_next_to_nothing():
    """Many flat regions with anti-aliased edges (thousands of colours, no ground):
    what is left beside the patches is edges and reads under 0.5/255."""
    from PIL import Image, ImageDraw

    rng = np.random.default_rng(11)
    picture = Image.new("RGB", (800, 800), (120, 90, 200))
    draw = ImageDraw.Draw(picture)
    for _ in range(40):
        x, y = (int(v) for v in rng.integers(0, 700, 2))
        w, h = (int(v) for v in rng.integers(60, 300, 2))
        draw.ellipse((x, y, x + w, y + h), fill=tuple(int(v) for v in rng.integers(0, 256, 3)))
    small = np.asarray(picture.resize((200, 200), Image.LANCZOS))
    assert pixmig_cl.estimate_noise(small) < 0.5 / 255


def test_a_channel_clipped_alone_leaves_the_others_readable(rng):
    """A saturated colour (red at 1, blue at 0) with grain: green is read, blocks are
    left out only in the channels they clip in (it had read 0)."""
    image = grain(rng, (128, 128, 3), 4 / 255)
    image[..., 0] = np.minimum(image[..., 0] + 0.6, 1.0)    # red clips in places
    image[..., 2] = np.maximum(image[..., 2] - 0.6, 0.0)    # blue clips in places
    image[::7, :, 0], image[:, ::7, 2] = 1.0, 0.0           # in every block
    assert noise.noise_sigma(image) == pytest.approx(4 / 255, rel=0.15)
    assert noise.noise_sigma(image) == pytest.approx(ref.noise_sigma(image), rel=1e-5)


def test_a_compare_sheet_shows_migrate_trusting_every_pixel_beside_the_default():
    """``exact`` is migrate with noise=0, labelled so; ``migrate`` reads the grain."""
    from pixmig_cl import compare

    _, noisy = noisy_field(size=64, sigma=6 / 255)
    image = np.round(noisy * 255).astype(np.uint8)
    assert compare.parse_methods("bicubic,exact,migrate") == ("bicubic", "exact", "migrate")
    layout = compare.sheet_layout(image, 4, methods=["exact", "migrate"])
    assert list(layout.labels) == ["migrate (noise 0) 4x", "migrate 4x"]
    crop = layout.crop
    exact = compare.upsample_crop(image, 4, crop, "exact",
                                  noise=pixmig_cl.estimate_noise(image))
    row, col, height, width = crop
    top, left = max(row - 16, 0), max(col - 16, 0)
    context = image[top:row + height + 16, left:col + width + 16]
    want = pixmig_cl.upsample(context, 4, noise=0)[(row - top) * 4:(row - top + height) * 4,
                                                  (col - left) * 4:(col - left + width) * 4]
    np.testing.assert_array_equal(exact, want)
    read = compare.upsample_crop(image, 4, crop, "migrate", noise=pixmig_cl.estimate_noise(image))
    assert not np.array_equal(exact, read)
