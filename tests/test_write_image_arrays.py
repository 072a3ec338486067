"""write_image refuses arrays that are no picture (review: written wrong, or a KeyError)."""

import numpy as np
import pytest

from pixmig_cl.imagefile import ImageFileError, read_image, write_image

BAD = [
    (np.zeros((8, 8, 5), np.float32), "1-4 channels"),         # PNG: KeyError: 5
    (np.zeros((3, 8, 8), np.float32), "1-4 channels"),         # TIFF: 3 rows of 8 channels
    (np.full((8, 8), 200, np.int32), "cannot write int32"),    # saturated to 65535
    (np.zeros(8, np.uint8), "shape"),
    (np.zeros((0, 8), np.uint8), "zero size"),
]


@pytest.mark.parametrize("suffix", [".png", ".tif"])
@pytest.mark.parametrize("image, needle", BAD)
def test_write_image_refuses_arrays_that_are_no_picture(tmp_path, image, needle, suffix):
    path = tmp_path / f"out{suffix}"
    with pytest.raises(ImageFileError, match=needle) as error:
        write_image(path, image)
    assert "\n" not in str(error.value)
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("image, needle", [
    (np.where(np.eye(8) > 0, np.nan, 0.5).astype(np.float32), "NaN"),   # noise in the PNG
    (np.full((8, 8), np.inf, np.float32), "infinite"),
    (np.full((8, 8), 1e300), "beyond float32"),
])
def test_write_image_refuses_nan_where_the_format_stores_integers(tmp_path, image, needle):
    with pytest.raises(ImageFileError, match=needle):
        write_image(tmp_path / "out.png", image)
    assert not list(tmp_path.iterdir())
    if image.dtype == np.float32:
        write_image(tmp_path / "out.tif", image)  # a float TIFF holds them as they are


def test_write_image_still_writes_every_supported_array(tmp_path):
    for k, image in enumerate([np.zeros((4, 5), bool), np.zeros((4, 5, 3), np.float16),
                               np.ones((4, 5, 4)), np.zeros((4, 5, 2), ">u2"),
                               np.zeros((4, 5, 1), np.uint8)]):
        path = write_image(tmp_path / f"{k}.tif", image)
        assert read_image(path).shape[:2] == (4, 5)
