"""Whole-pipeline behaviour through the public API."""

import numpy as np
import pytest
from skimage.transform import downscale_local_mean

import pixmig_cl


def _disk_scene(scale, size=40, supersample=4):
    side = size * scale * supersample
    yy, xx = (np.mgrid[:side, :side] + 0.5) / supersample
    centre, radius = size * scale / 2 + 0.3 * scale, 0.3 * size * scale
    fine = ((yy - centre) ** 2 + (xx - centre) ** 2 > radius ** 2).astype(np.float64)
    truth = downscale_local_mean(fine, (supersample, supersample))
    image = np.rint(downscale_local_mean(truth, (scale, scale)) * 200 + 30).astype(np.uint8)
    return image, centre, radius


def edge_width(result, centre, radius, lo=30.0, hi=230.0):
    """10-90 % width (output px) of the radial profile across the disk's edge."""
    value = (result.astype(np.float64) - lo) / (hi - lo)
    yy, xx = np.mgrid[:result.shape[0], :result.shape[1]] + 0.5
    r = np.hypot(yy - centre, xx - centre).ravel()
    near = np.abs(r - radius) < 12
    order = np.argsort(r[near])
    r_sorted, v_sorted = r[near][order], value.ravel()[near][order]
    bins = np.arange(radius - 12, radius + 12, 0.1)
    profile = np.interp(bins, r_sorted, np.maximum.accumulate(
        np.convolve(v_sorted, np.ones(51) / 51, mode="same")))
    return bins[np.argmax(profile >= 0.9)] - bins[np.argmax(profile >= 0.1)]


def test_migrate_edge_far_sharper_than_bicubic():
    image, centre, radius = _disk_scene(8)
    migrated = pixmig_cl.upsample(image, 8)
    bicubic = pixmig_cl.upsample(image, 8, method="bicubic")
    w_mig, w_bic = edge_width(migrated, centre, radius), edge_width(bicubic, centre, radius)
    assert w_bic > 5.0, w_bic
    assert w_mig < 0.5 * w_bic, (w_mig, w_bic)
    assert migrated.dtype == np.uint8 and migrated.shape == (320, 320)


@pytest.mark.parametrize("preset", [None, "thesis"])
@pytest.mark.parametrize("ink, paper", [(0, 255), (255, 0)])
def test_a_one_pixel_diagonal_line_stays_whole_both_ways_at_8x(preset, ink, paper):
    # A "/" line came out as a row of dots (its lightest point 52 of 255 for
    # default, 191 for thesis) while a "\\" line stayed at 0: the triangulation
    # cut every saddle quad the same way (kernels/interpolate.cl).
    from scipy.ndimage import maximum_filter, minimum_filter

    n, u = 24, 8
    image = np.full((n, n), paper, np.uint8)
    for r in range(n):
        image[r, n - 1 - r] = ink
    for picture in (image, image[:, ::-1]):
        out = pixmig_cl.upsample(picture, u, preset=preset).astype(float)
        darkest = (minimum_filter if ink < paper else maximum_filter)(out, size=3)
        along = np.linspace(3, n - 4, 300)
        rows = np.rint((along + 0.5) * u - 0.5).astype(int)
        cols = np.rint((n - 1 - along + 0.5) * u - 0.5).astype(int)
        if picture is not image:
            cols = out.shape[1] - 1 - cols
        weakest = np.abs(darkest[rows, cols] - ink).max()
        assert weakest <= 26, (preset, ink, weakest)  # a tenth of the contrast


@pytest.mark.parametrize("scale", range(2, 33))
def test_every_scale_is_finite_and_in_range(scale, rng):
    image = rng.random((9, 11, 3)).astype(np.float32)
    result = pixmig_cl.upsample(image, scale)
    assert result.shape == (9 * scale, 11 * scale, 3) and result.dtype == np.float32
    assert np.all(np.isfinite(result))
    # Barycentric weights are convex, so the result stays inside the input's range;
    # the output-level back-projection may pass each pixel's 3x3 input range by
    # backproject_slack = 0.1 of its width, never 0-1.
    assert result.min() >= 0.0 and result.max() <= 1.0
    span = image.max() - image.min()
    assert result.min() >= image.min() - 0.1 * span - 1e-5
    assert result.max() <= image.max() + 0.1 * span + 1e-5
    plain = pixmig_cl.upsample(image, scale, backproject=0)
    assert plain.min() >= image.min() - 1e-5 and plain.max() <= image.max() + 1e-5


@pytest.mark.parametrize("shape", [(1, 1), (1, 6), (5, 1), (2, 2), (7, 5, 2), (6, 4, 4)])
def test_shapes_and_channels_are_kept(shape, rng):
    image = rng.integers(0, 65536, shape, dtype=np.uint16)
    result = pixmig_cl.upsample(image, 3)
    assert result.dtype == np.uint16
    assert result.shape == (shape[0] * 3, shape[1] * 3) + shape[2:]


def test_flat_image_stays_flat():
    image = np.full((8, 9, 3), 77, np.uint8)
    assert np.all(pixmig_cl.upsample(image, 4) == 77)
    nodes = pixmig_cl.migrate_lattice(image, 4)
    rows, cols = np.mgrid[:8, :9]
    assert np.allclose(nodes[..., 0], (rows + 0.5) * 4 - 0.5)
    assert np.allclose(nodes[..., 1], (cols + 0.5) * 4 - 0.5)


def test_results_are_deterministic(rng):
    image = rng.integers(0, 256, (20, 24, 3), dtype=np.uint8)
    assert np.array_equal(pixmig_cl.upsample(image, 4), pixmig_cl.upsample(image, 4))


def test_thesis_preset_runs_and_differs(rng):
    image, _, _ = _disk_scene(4, size=20)
    default = pixmig_cl.upsample(image, 4)
    thesis = pixmig_cl.upsample(image, 4, preset="thesis")
    assert thesis.shape == default.shape and not np.array_equal(thesis, default)


def test_api_errors_say_how_to_fix():
    image = np.zeros((4, 4), np.uint8)
    with pytest.raises(ValueError, match="from 1 to 32"):
        pixmig_cl.upsample(image, 0)
    with pytest.raises(ValueError, match="whole number"):
        pixmig_cl.upsample(image, 2.5)
    with pytest.raises(ValueError, match="unknown method"):
        pixmig_cl.upsample(image, 2, method="lanczos")
    with pytest.raises(TypeError, match="unknown migrate parameter"):
        pixmig_cl.upsample(image, 2, stiffnes=2)
    with pytest.raises(ValueError, match="holds 9 NaN or infinite values"):
        pixmig_cl.upsample(np.full((3, 3), np.nan, np.float32), 2)
    huge = np.full((3, 3), 0.5)
    huge[1, 1] = 1e39  # finite in float64, not in the device's float32
    with pytest.raises(ValueError, match="up to 1e\\+39, beyond float32's"):
        pixmig_cl.upsample(huge, 2)
    with pytest.raises(ValueError, match="dtype"):
        pixmig_cl.upsample(np.zeros((3, 3), np.int64), 2)


def test_output_beyond_the_largest_buffer_is_tiled(rt, rng, monkeypatch):
    # At 8x the lattice's render (4 x 4 samples a node, 3 channels, and 26 floats of
    # focus: 296 bytes) fits a buffer of 600 KB for these 1760 nodes, the output
    # (64 floats a node and channel: 1.35 MB) does not.  At U <= 4 the render is the
    # output plane, so a buffer too small for one is too small for the other.
    image = rng.integers(0, 256, (40, 44, 3), dtype=np.uint8)
    whole = pixmig_cl.upsample(image, 8)
    monkeypatch.setattr(type(rt), "max_alloc", lambda self: 600 * 1024)
    from pixmig_cl.tiling import TiledUpsample

    job = TiledUpsample(image, 8)
    assert job.tiles > 1 and len(job.strips) == 1
    np.testing.assert_array_equal(job.run(), whole)


def _cutout(rng, hidden):
    """RGBA: an opaque textured disk on a transparent background of colour `hidden`."""
    yy, xx = np.mgrid[:14, :12]
    inside = (yy - 7) ** 2 + (xx - 6) ** 2 < 20
    image = np.zeros((14, 12, 4), np.uint8)
    image[..., :3] = hidden
    image[inside, :3] = rng.integers(0, 256, (int(inside.sum()), 3))
    image[..., 3] = np.where(inside, 255, 0)
    half = ~inside & (np.abs(yy - 7) <= 1)  # some half-transparent pixels, coloured
    image[half] = (200, 100, 50, 128)
    return image


@pytest.mark.parametrize("method", pixmig_cl.METHODS)
def test_colour_under_transparent_pixels_does_not_show(method):
    """Premultiplied alpha: the colour hidden under alpha 0 changes nothing, and an
    opaque black half next to a transparent magenta one stays black."""
    magenta = _cutout(np.random.default_rng(5), (255, 0, 255))
    green = _cutout(np.random.default_rng(5), (0, 255, 0))
    np.testing.assert_array_equal(pixmig_cl.upsample(magenta, 4, method=method),
                                  pixmig_cl.upsample(green, 4, method=method))
    half = np.zeros((16, 16, 4), np.uint8)
    half[..., :3] = (255, 0, 255)
    half[:, 8:] = (0, 0, 0, 255)
    result = pixmig_cl.upsample(half, 4, method=method)
    assert result[result[..., 3] >= 128][:, :3].max() == 0


@pytest.mark.parametrize("method", pixmig_cl.METHODS)
def test_opaque_alpha_changes_no_colour(method, rng):
    """RGB with alpha 255 everywhere gives the RGB result (within the one code that
    rounding on the host instead of the device may move) and alpha 255."""
    rgb = rng.integers(0, 256, (14, 12, 3), dtype=np.uint8)
    rgba = np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])
    want = pixmig_cl.upsample(rgb, 4, method=method).astype(int)
    got = pixmig_cl.upsample(rgba, 4, method=method).astype(int)
    assert np.all(got[..., 3] == 255)
    assert np.abs(got[..., :3] - want).max() <= 1
    assert np.mean(got[..., :3] != want) < 1e-3


@pytest.mark.parametrize("method", ["bicubic", "bilinear", "nearest"])
def test_alpha_is_resampled_like_a_grey_image(method, rng):
    image = _cutout(rng, (10, 20, 30))
    alpha = pixmig_cl.upsample(image[..., 3], 4, method=method)
    np.testing.assert_array_equal(pixmig_cl.upsample(image, 4, method=method)[..., 3], alpha)


@pytest.mark.parametrize("method", ["migrate", "bicubic", "bilinear"])
def test_bool_images_threshold_at_one_half(method):
    square = np.zeros((16, 16), bool)
    square[4:12, 4:12] = True
    result = pixmig_cl.upsample(square, 4, method=method)
    assert result.dtype == bool
    assert abs(result.mean() - square.mean()) < 0.02  # not grown by every nonzero sample


@pytest.mark.parametrize("dtype", [">u2", ">f4", "<u2"])
def test_byte_order_is_kept_and_values_too(dtype, rng):
    native = rng.integers(0, 65535, (9, 8, 3)).astype(np.dtype(dtype).newbyteorder("="))
    if native.dtype.kind == "f":
        native = native / np.float32(65535)
    result = pixmig_cl.upsample(native.astype(dtype), 2)
    assert result.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(result, pixmig_cl.upsample(native, 2))


def test_masked_arrays_are_refused_with_a_way_out():
    image = np.ma.masked_array(np.zeros((4, 4)), mask=np.eye(4, dtype=bool))
    with pytest.raises(ValueError, match="masked arrays are not supported.*filled"):
        pixmig_cl.upsample(image, 2)


@pytest.mark.parametrize("call", [
    lambda path: pixmig_cl.upsample(path, 2),
    lambda path: pixmig_cl.enrich(path),
    lambda path: pixmig_cl.segment(path),
    lambda path: pixmig_cl.warp(np.zeros((4, 4)), picture=path)])
def test_a_path_for_the_image_says_to_read_the_file(call):
    """A file name passed as the image was "must have shape (rows, cols) ...; got ()"."""
    from pathlib import Path

    for path in ("photo.png", Path("photo.png")):
        with pytest.raises(ValueError, match=r"must be an array of pixels, got the path "
                                             r".*photo\.png.*read_image\(path\)"):
            call(path)


@pytest.mark.parametrize("method", ["bicubic", "migrate", "roundup"])
def test_small_alpha_keeps_colour_in_range(method):
    """Ringing that leaves a premultiplied colour above its small alpha is clamped,
    not divided out into a glaring fringe (float image, colours 0-1, alpha 0/1)."""
    rng = np.random.default_rng(11)
    image = rng.random((32, 32, 4)).astype(np.float32)
    image[..., 3] = rng.random((32, 32)) < 0.5
    result = pixmig_cl.upsample(image, 4, method=method)
    assert result[..., :3].min() >= 0 and result[..., :3].max() <= 1


def test_float_alpha_outside_0_1_keeps_the_colour():
    image = np.zeros((4, 4, 4), np.float32)
    image[..., :3] = 0.5
    image[..., 3] = 2.0
    result = pixmig_cl.upsample(image, 2, method="nearest")
    np.testing.assert_allclose(result[..., :3], 0.5, rtol=1e-6)
    np.testing.assert_array_equal(result[..., 3], 2.0)


def test_negative_float_alpha_is_transparent():
    image = np.zeros((2, 2, 2), np.float32)
    image[:, 0] = (0.2, 1.0)
    for hidden in (0.0, 1.0):
        image[:, 1] = (hidden, -0.5)
        result = pixmig_cl.upsample(image, 4, method="bilinear")
        assert result[..., 1].min() == 0  # negative alpha counts as 0
        visible = result[..., 1] > 0.05
        np.testing.assert_allclose(result[..., 0][visible], 0.2, atol=1e-6)


@pytest.mark.parametrize("method", ["migrate", "roundup", "bicubic"])
def test_uint8_pixels_stored_transparent_have_no_colour(method):
    rng = np.random.default_rng(2)
    image = rng.integers(0, 256, (16, 16, 4), dtype=np.uint8)
    image[..., 3] = np.where(rng.random((16, 16)) < 0.5, 0, 255)
    result = pixmig_cl.upsample(image, 4, method=method)
    assert result[result[..., 3] == 0][:, :3].max(initial=0) == 0


def test_device_given_as_an_int_is_an_index(rt):
    image = np.zeros((4, 4), np.uint8)
    np.testing.assert_array_equal(pixmig_cl.upsample(image, 2, device=0),
                                  pixmig_cl.upsample(image, 2, device="0"))
