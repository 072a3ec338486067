"""A channels-first array is refused with the call that turns it (review)."""

import numpy as np
import pytest

import pixmig_cl


@pytest.mark.parametrize("call", [lambda a: pixmig_cl.upsample(a, 2),
                                  lambda a: pixmig_cl.watercolor(a),
                                  lambda a: pixmig_cl.segment(a)])
def test_channels_first_names_moveaxis(call):
    with pytest.raises(ValueError, match=r"numpy\.moveaxis\(image, 0, -1\)") as error:
        call(np.zeros((3, 16, 16), np.float32))
    assert "\n" not in str(error.value)


def test_five_channels_are_not_taken_for_channels_first():
    with pytest.raises(ValueError) as error:
        pixmig_cl.upsample(np.zeros((16, 16, 5), np.float32), 2)
    assert "moveaxis" not in str(error.value)
