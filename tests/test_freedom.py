"""Issue 6: the home pull (kernels/freedom.cl and its term in kernels/forces.cl's
relax_step) against the float64 references in tests/reference/freedom.py and
tests/reference/forces.py; plus analytic cases and a focused quality guard.

Stated tolerance: the pull agrees to 1e-4 (strength 1; coherence is a ratio of
float32 sums of <= 49 squared differences, ~1e-6 relative, over a ramp of
width 0.4), except at nodes whose window's tensor trace is below 1e-6 in
float64, where float32 may round a difference of equal-looking colour sums to
zero and flip the coherence between 0 and a finite value.
"""

from dataclasses import replace

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import stages
from pixmig_cl.upsample import PRESETS, MigrateParams, _relax_settings

from .patterns import SHAPES, structured, upload
from .reference import forces as ref_forces
from .reference import freedom as ref
from .test_forces import check_two_steps, lattice_case, run_steps

PULL_ATOL = 1e-4
SETTINGS = dict(strength=1.0, radius=3, full_contrast=0.5, coherence_low=0.3,
                coherence_high=0.7)


def device_pull(rt, colour, strength=1.0, radius=3, full_contrast=0.5, coherence_low=0.3,
                coherence_high=0.7):
    colour = np.asarray(colour, np.float32)
    if colour.ndim == 2:
        colour = colour[:, :, None]
    rows, cols, channels = colour.shape
    buf = stages.home_pull(rt, upload(rt, colour), rows, cols, channels, strength, radius,
                           full_contrast, coherence_low, coherence_high)
    return stages.from_device(rt, buf, (rows, cols), np.float32)


def check_against_reference(rt, colour, what, **settings):
    settings = {**SETTINGS, **settings}
    got = device_pull(rt, colour, **settings)
    want, _, _, trace = ref.home_pull(colour, return_parts=True, **settings)
    keep = (trace == 0) | (trace > 1e-6)
    np.testing.assert_allclose(got[keep], want[keep], rtol=0, atol=PULL_ATOL, err_msg=what)
    assert keep.mean() > 0.9, what


@pytest.mark.parametrize("shape", SHAPES + [(1, 7), (7, 1), (17, 23)])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_home_pull_random(rt, rng, shape, channels):
    colour = rng.random(shape + (channels,), dtype=np.float32)
    check_against_reference(rt, colour, f"random {shape}x{channels}")
    check_against_reference(rt, colour * 0.3, f"random low contrast {shape}x{channels}",
                            radius=1, strength=2.0)


@pytest.mark.parametrize("channels", [1, 3])
def test_home_pull_structured(rt, channels):
    for name, image in structured(15, 17, channels).items():
        for radius in (0, 2, 3):
            check_against_reference(rt, image, f"{name} r={radius}", radius=radius)


def test_flat_image_pulls_every_node_home(rt):
    got = device_pull(rt, np.full((9, 11, 3), 0.6, np.float32), strength=0.7)
    np.testing.assert_array_equal(got, np.float32(0.7))


def test_strong_straight_edge_frees_its_band(rt):
    """A vertical step of contrast 0.8 >= full_contrast between columns 9 and
    10: every window that holds both sides (node columns 7-12 at radius 3) sees
    only horizontal central differences, so coherence is exactly 1 and the
    node is free (pull 0); every other window is flat (contrast 0) and its
    node is pulled home at full strength."""
    colour = np.zeros((12, 20, 3), np.float32)
    colour[:, 10:] = 0.8
    got = device_pull(rt, colour, radius=3)
    band = (np.arange(20) >= 7) & (np.arange(20) <= 12)
    np.testing.assert_array_equal(got[:, band], 0.0)
    np.testing.assert_array_equal(got[:, ~band], 1.0)


def test_weak_edge_and_texture_stay_home(rt):
    """Half the full contrast frees half; a 1-px checkerboard has no central
    differences (coherence 0) and is pulled home fully."""
    colour = np.zeros((12, 20, 1), np.float32)
    colour[:, 10:] = 0.25
    got = device_pull(rt, colour, radius=3, full_contrast=0.5)
    np.testing.assert_allclose(got[:, 7:13], 0.5, atol=1e-6)
    checker = (np.indices((16, 16)).sum(axis=0) % 2).astype(np.float32)
    # Away from the border, where edge replication makes differences of its own.
    np.testing.assert_array_equal(device_pull(rt, checker)[4:-4, 4:-4], 1.0)


@pytest.mark.parametrize("channels,shape,scale", [(1, (11, 14), 4), (3, (16, 13), 8)])
def test_relax_step_with_home_pull(rt, rng, channels, shape, scale):
    """One and two steps of stages.relax with a random per-node pull against the reference."""
    rows, cols = shape
    settings = _relax_settings(replace(MigrateParams(), pinned=1), scale)
    springs, host = lattice_case(rt, rng, shape, channels, scale, "disk")
    pull = rng.uniform(0.0, 1.5, size=(rows, cols)).astype(np.float32)
    home = ref_forces.homes(rows, cols, scale)
    p0 = (home + rng.normal(scale=0.3 * scale, size=home.shape)).astype(np.float32)

    p1 = check_two_steps(rt, springs, host, p0, settings, home_pull=pull)
    plain = run_steps(rt, springs, p0, settings, 1)[1]
    assert np.abs(plain - p1).max() > 1e-3   # the pull matters


def test_lattice_at_rest_stays_at_rest_with_pull(rt):
    """At home the pull is zero: a flat image's lattice does not move."""
    rows, cols, scale = 9, 10, 4
    colour = np.full((rows, cols, 3), 0.3, np.float32)
    got = pixmig_cl.migrate_lattice(colour, scale, backproject=0)
    r, c = np.mgrid[0:rows, 0:cols]
    want = np.stack([(r + 0.5) * scale - 0.5, (c + 0.5) * scale - 0.5], axis=-1)
    np.testing.assert_array_equal(got, want.astype(np.float32))


def test_presets():
    assert PRESETS["thesis"].home_pull == 0.0
    assert PRESETS["default"].home_pull > 0


@pytest.mark.parametrize("bad", [dict(home_pull=-1), dict(free_radius=9), dict(free_radius=1.5),
                                 dict(free_contrast=0), dict(free_coherence_low=0.8),
                                 dict(free_coherence_high=1.5)])
def test_bad_settings_say_how_to_fix(bad):
    with pytest.raises(ValueError, match="free_|home_pull"):
        pixmig_cl.upsample(np.zeros((6, 6, 3), np.float32), 2, **bad)


def test_photo_keeps_bicubic_fidelity_thanks_to_home_pull():
    """chelsea, area-downsampled by 8 (56x37), back up by 8: the default migrate's
    PSNR is at least bicubic's, and without the home pull it is not (the pull
    is what keeps texture in place; measured +0.31 dB vs -0.21 dB)."""
    from skimage import data

    original = data.chelsea()[:296, :448].astype(np.float64) / 255
    small = original.reshape(37, 8, 56, 8, 3).mean(axis=(1, 3))
    source = np.round(small * 255).astype(np.uint8)

    def psnr(image):
        error = np.asarray(image, np.float64) / 255 - original
        return -10 * np.log10(np.mean(error ** 2))

    bicubic = psnr(pixmig_cl.upsample(source, 8, method="bicubic"))
    assert psnr(pixmig_cl.upsample(source, 8)) >= bicubic + 0.1
    assert psnr(pixmig_cl.upsample(source, 8, home_pull=0)) < bicubic
