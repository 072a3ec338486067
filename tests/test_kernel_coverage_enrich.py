"""kernels/enrich.cl texture_weights on structured images and analytic cases, against
a float64 reference written plainly (tests/test_enrich.py compares it on random
images with two hand-set rows only).

Spec (thesis Eq. 3.4-3.5, kernel header): I = 255 clip(lum, 0, 1), lum channel 0
for 1-2 channels, 0.2125 R + 0.7154 G + 0.0721 B for 3-4; L_i = 255 i / (m - 1);
R = 2 * 256 / (m - 1); phi_i = 1 - |L_i - I| / R where |L_i - I| < R, else 0;
weights phi_i / sum phi.

Tolerance: 1e-6 absolute (one float32 division of values <= 1 per weight; the
weights of 1-channel dyadic inputs below are exact).
"""

import numpy as np
import pytest

from pixmig_cl import enrichment as en
from pixmig_cl import stages

from .patterns import structured, upload

TOL = 1e-6


def plain_weights(colour, m):
    colour = np.asarray(colour, np.float64)
    if colour.shape[2] >= 3:
        lum = 0.2125 * colour[..., 0] + 0.7154 * colour[..., 1] + 0.0721 * colour[..., 2]
    else:
        lum = colour[..., 0]
    level = 255.0 * np.clip(lum, 0.0, 1.0)
    reach = 2 * 256.0 / (m - 1)
    phi = []
    for i in range(m):
        distance = np.abs(255.0 * i / (m - 1) - level)
        phi.append(np.where(distance < reach, 1 - distance / reach, 0.0))
    phi = np.stack(phi, axis=-1)
    return phi / phi.sum(axis=-1, keepdims=True)


def device_weights(rt, colour, m):
    rows, cols, channels = colour.shape
    buf = en.texture_weights(rt, upload(rt, colour.astype(np.float32)), rows, cols, channels, m)
    return stages.from_device(rt, buf, (rows, cols, m), np.float32)


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_weights_of_structured_images(rt, channels):
    for m, shape in [(2, (7, 2)), (3, (3, 5)), (5, (13, 17)), (8, (16, 16))]:
        for name, colour in structured(*shape, channels).items():
            # Spread the patterns over 0-1 and past both ends (clamped intensities).
            for gain, offset in ((1.0, 0.0), (1.4, -0.2), (0.3, 0.35)):
                image = (gain * colour + offset).astype(np.float32)
                got = device_weights(rt, image, m)
                np.testing.assert_allclose(got, plain_weights(image, m), rtol=0, atol=TOL,
                                           err_msg=f"{name} {shape} m={m} {gain} {offset}")


def test_weights_at_the_lookup_intensities_by_hand(rt):
    """m = 5: L = 0, 63.75, 127.5, 191.25, 255 and R = 128.  At I = 127.5 the distances
    are 127.5, 63.75, 0, 63.75, 127.5: phi = 1/256, 0.501953125, 1, 0.501953125, 1/256
    (sum 2.01171875).  At I = 0: phi = 1, 0.501953125, 1/256, 0, 0.  All exact in float32."""
    colour = np.array([0.5, 0.0, 1.0, -0.3, 1.7], np.float32).reshape(1, 5, 1)
    got = device_weights(rt, colour, 5)[0]
    middle = np.array([1 / 256, 0.501953125, 1.0, 0.501953125, 1 / 256]) / 2.01171875
    low = np.array([1.0, 0.501953125, 1 / 256, 0, 0]) / 1.505859375
    np.testing.assert_allclose(got[0], middle, rtol=0, atol=TOL)
    np.testing.assert_allclose(got[1], low, rtol=0, atol=TOL)
    np.testing.assert_allclose(got[2], low[::-1], rtol=0, atol=TOL)
    np.testing.assert_allclose(got[3], low, rtol=0, atol=TOL)        # clamped to I = 0
    np.testing.assert_allclose(got[4], low[::-1], rtol=0, atol=TOL)  # clamped to I = 255
    # m = 2: R = 512 covers everything; weights are linear in I: (1 - I/512, 1 - (255-I)/512).
    ramp = np.linspace(0, 1, 9, dtype=np.float32).reshape(1, 9, 1)
    two = device_weights(rt, ramp, 2)[0]
    level = 255.0 * ramp[0, :, 0].astype(np.float64)
    phi = np.stack([1 - level / 512, 1 - (255 - level) / 512], axis=1)
    np.testing.assert_allclose(two, phi / phi.sum(axis=1, keepdims=True), rtol=0, atol=TOL)


def test_luminance_weights_by_hand(rt):
    """A pure red, green and blue pixel of value 1 have I = 255 * 0.2125, 0.7154, 0.0721;
    grey + alpha reads channel 0 only (alpha does not count)."""
    colour = np.zeros((1, 3, 3), np.float32)
    colour[0, 0, 0] = colour[0, 1, 1] = colour[0, 2, 2] = 1.0
    got = device_weights(rt, colour, 3)[0]             # L = 0, 127.5, 255; R = 256
    for k, lum in enumerate((0.2125, 0.7154, 0.0721)):
        level = 255.0 * lum
        phi = np.array([1 - level / 256, 1 - abs(127.5 - level) / 256, 1 - (255 - level) / 256])
        np.testing.assert_allclose(got[k], phi / phi.sum(), rtol=0, atol=TOL)
    grey_alpha = np.array([[[0.5, 0.0], [0.5, 1.0]]], np.float32)
    both = device_weights(rt, grey_alpha, 3)[0]
    np.testing.assert_array_equal(both[0], both[1])
