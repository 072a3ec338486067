"""float16 results stay finite where the device's float32 result is beyond float16 (review)."""

import numpy as np
import pytest

import pixmig_cl


@pytest.mark.filterwarnings("ignore:image holds floats that are whole numbers")
def test_float16_overshoot_saturates_instead_of_inf():
    board = (np.indices((8, 8)).sum(0) % 2).astype(np.float16) * np.float16(65504)
    big = pixmig_cl.upsample(board, 2, method="bicubic")  # rings past 65504: was inf
    assert big.dtype == np.float16 and np.isfinite(big).all()
    assert big.max() == np.finfo(np.float16).max  # saturated, as integer outputs are
