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


@pytest.mark.filterwarnings("ignore:.*converting from:UserWarning")
def test_write_image_still_writes_every_supported_array(tmp_path):
    for k, image in enumerate([np.zeros((4, 5), bool), np.zeros((4, 5, 3), np.float16),
                               np.ones((4, 5, 4)), np.zeros((4, 5, 2), ">u2"),
                               np.zeros((4, 5, 1), np.uint8)]):
        path = write_image(tmp_path / f"{k}.tif", image)
        assert read_image(path).shape[:2] == (4, 5)


def test_conversions_on_writing_are_python_warnings_that_name_clipping(tmp_path):
    """They were printed to stderr, so `-W error` and warnings filters could not
    catch them; out-of-range floats were clipped without a word; bool arrays
    became 16-bit PNGs or float TIFFs."""
    import warnings

    from pixmig_cl.imagefile import read_image, write_image

    wide = np.linspace(-0.5, 1.5, 16, dtype=np.float32).reshape(4, 4)
    with pytest.warns(UserWarning, match=r"PNG stores uint16; converting from float32; 8 "
                                         r"samples \(50 %\) lie outside 0-1 and are clipped"):
        write_image(tmp_path / "f.png", wide)
    mask = np.zeros((4, 4), bool)
    mask[1:3, 1:3] = True
    for name in ("b.png", "b.tif"):
        with pytest.warns(UserWarning, match="stores uint8; converting from bool"):
            write_image(tmp_path / name, mask)
        back = read_image(tmp_path / name)
        assert back.dtype == np.uint8 and back.max() == 255 and (back > 0).sum() == 4
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(UserWarning):
            write_image(tmp_path / "g.png", wide)
