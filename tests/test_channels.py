"""One picture, one result, however it was saved: a grey picture stored as RGB(A)
is worked on as grey, and an opaque alpha is left out and put back
(upsample.fewer_channels / restore_channels; review finding: RGB copies of a
grey picture differed from it by up to 196 of 255 under migrate, an opaque
grey+alpha by 19)."""

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl.tiling import TiledUpsample
from pixmig_cl.upsample import fewer_channels, restore_channels

METHODS = ["nearest", "bilinear", "bicubic", "migrate", "roundup", "geodesic"]


def _grey(dtype):
    from skimage.data import camera

    grey = camera()[::8, ::8][:40, :48].astype(np.float64) / 255
    if dtype == np.float32:
        return grey.astype(np.float32)
    return np.round(grey * np.iinfo(dtype).max).astype(dtype)


def _opaque(dtype):
    return np.iinfo(dtype).max if np.issubdtype(dtype, np.integer) else 1.0


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("method", METHODS)
def test_a_grey_picture_gives_one_result_in_every_layout(method, dtype):
    grey = _grey(dtype)
    alpha = np.full_like(grey, _opaque(dtype))
    scale = 3 if method in ("roundup", "geodesic") else 4
    want = pixmig_cl.upsample(grey, scale, method=method)
    for layout in (np.dstack([grey] * 3), np.dstack([grey, alpha]),
                   np.dstack([grey] * 3 + [alpha])):
        got = pixmig_cl.upsample(layout, scale, method=method)
        assert got.shape == want.shape + (layout.shape[2],) and got.dtype == dtype
        colours = layout.shape[2] - (layout.shape[2] in (2, 4))
        for channel in range(colours):
            np.testing.assert_array_equal(got[..., channel], want)
        if layout.shape[2] in (2, 4):
            assert np.all(got[..., -1] == _opaque(dtype))


def test_a_grey_rgba_with_real_alpha_is_the_grey_alpha_result(rng):
    grey = _grey(np.uint8)
    alpha = rng.integers(0, 256, grey.shape).astype(np.uint8)
    alpha[:, :10] = 0
    la = pixmig_cl.upsample(np.dstack([grey, alpha]), 4)
    rgba = pixmig_cl.upsample(np.dstack([grey] * 3 + [alpha]), 4)
    np.testing.assert_array_equal(rgba, np.dstack([la[..., :1]] * 3 + [la[..., 1:]]))
    assert not rgba[..., :3][rgba[..., 3] == 0].any()


@pytest.mark.parametrize("tile", [7, None])
def test_bands_and_tiles_restore_the_channels(tile):
    grey = _grey(np.uint16)
    rgba = np.dstack([grey] * 3 + [np.full_like(grey, 65535)])
    job = TiledUpsample(rgba, 4, method="migrate", tile=tile)
    assert job.colour.shape[2] == 1 and job.out_shape == (160, 192, 4)
    streamed = np.concatenate([band for _, band in job.bands()])
    np.testing.assert_array_equal(streamed, pixmig_cl.upsample(rgba, 4, tile=tile))
    np.testing.assert_array_equal(streamed[..., 0], pixmig_cl.upsample(grey, 4))


def test_colour_and_real_alpha_keep_every_channel(rng):
    colour = rng.random((5, 6, 3), dtype=np.float32)
    assert fewer_channels(colour)[1] is None
    almost = colour.copy()
    almost[..., 1] = almost[..., 0]
    almost[2, 3, 2] += 1e-6                            # one sample not grey
    assert fewer_channels(almost)[1] is None
    rgba = np.dstack([colour, np.ones((5, 6), np.float32)])
    rgba[0, 0, 3] = np.float32(1 - 2**-24)             # not quite opaque
    assert fewer_channels(rgba)[1] is None
    reduced, plan = fewer_channels(rgba[..., [0, 0, 0, 3]] * np.float32([1, 1, 1, 1]))
    assert reduced.shape[2] == 2 and plan.grey_colour and not plan.opaque


def test_restore_channels_puts_back_the_dtypes_opaque_value():
    grey = np.arange(12, dtype=np.uint16).reshape(3, 4, 1)
    _, plan = fewer_channels(np.dstack([grey[..., 0] / 65535.0] * 3
                                       + [np.ones((3, 4))]).astype(np.float32))
    out = restore_channels(grey, plan)
    assert out.shape == (3, 4, 4) and np.all(out[..., 3] == 65535)
    np.testing.assert_array_equal(out[..., 1], grey[..., 0])
    assert np.all(restore_channels(grey.astype(bool), plan)[..., 3])


def test_migrate_lattice_is_upsamples_lattice_for_every_layout():
    """Review finding: migrate_lattice kept every channel while upsample dropped
    them: grey-as-RGB lattices 5 px apart."""
    from pixmig_cl.upsample import _upsample

    grey = _grey(np.uint8)[:24, :30]
    for layout in (np.dstack([grey] * 3), np.dstack([grey] * 3 + [np.full_like(grey, 255)])):
        positions = _upsample(layout, 4, "migrate", None, None, None, {}, True)[1]
        np.testing.assert_array_equal(pixmig_cl.migrate_lattice(layout, 4),
                                      pixmig_cl.migrate_lattice(grey, 4))
        np.testing.assert_array_equal(pixmig_cl.migrate_lattice(layout, 4),
                                      positions[..., ::-1])


def test_bands_keep_their_budget_in_the_images_own_channels():
    """Review finding: bands were sized by the reduced channels and came back with
    all of them, 2.7x over the budget."""
    grey = np.tile(_grey(np.uint8)[:8, :8], (8, 8))
    rgba = np.dstack([grey] * 3 + [np.full_like(grey, 255)])
    job = TiledUpsample(rgba, 4, method="nearest", band_budget=100_000)
    assert max(band.nbytes for _, band in job.bands()) <= 100_000


def test_bool_rgba_keeps_no_colour_where_it_is_transparent(rng):
    image = rng.random((12, 14, 4)) > 0.5
    for out in (pixmig_cl.upsample(image, 2), pixmig_cl.warp(image, seed=2, segment_size=5)):
        assert out.dtype == np.bool_ and not out[..., :3][~out[..., 3]].any()
