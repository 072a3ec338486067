"""imagefile.write_image_bands: images written band by band, read back whole."""

import numpy as np
import pytest

from pixmig_cl.imagefile import read_image, write_image, write_image_bands


def _bands(image, rows):
    return (image[r:r + rows] for r in range(0, len(image), rows))


def _image(rng, shape, dtype):
    if dtype == np.float32:
        return rng.random(shape, dtype=np.float32)
    top = np.iinfo(dtype).max
    return rng.integers(0, top + 1, shape).astype(dtype)


@pytest.mark.parametrize("suffix,dtype", [(".png", np.uint8), (".png", np.uint16),
                                          (".tif", np.uint8), (".tif", np.uint16),
                                          (".tif", np.float32)])
@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_round_trip(tmp_path, rng, suffix, dtype, channels):
    shape = (37, 23) if channels == 1 else (37, 23, channels)
    image = _image(rng, shape, dtype)
    path = write_image_bands(tmp_path / f"out{suffix}", shape, dtype, _bands(image, 5))
    back = read_image(path)
    assert back.dtype == dtype
    np.testing.assert_array_equal(back, image)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_png_matches_the_whole_image_writer(tmp_path, rng):
    image = _image(rng, (150, 30, 3), np.uint8)  # several pieces of 64 rows
    write_image(tmp_path / "whole.png", image)
    write_image_bands(tmp_path / "bands.png", image.shape, image.dtype, _bands(image, 7))
    assert (tmp_path / "whole.png").read_bytes() == (tmp_path / "bands.png").read_bytes()


def test_other_formats_are_assembled(tmp_path, rng):
    image = _image(rng, (16, 12, 3), np.uint8)
    path = write_image_bands(tmp_path / "out.bmp", image.shape, image.dtype, _bands(image, 4))
    np.testing.assert_array_equal(read_image(path), image)


def test_depth_is_converted_once_with_a_warning(tmp_path, rng, capsys):
    image = _image(rng, (12, 10, 3), np.float32)
    path = write_image_bands(tmp_path / "out.png", image.shape, image.dtype, _bands(image, 4))
    assert read_image(path).dtype == np.uint16
    assert capsys.readouterr().err.count("warning") == 1


def test_a_failing_band_leaves_nothing(tmp_path, rng):
    image = _image(rng, (12, 10, 3), np.uint8)

    def bands():
        yield image[:4]
        raise RuntimeError("device lost")

    (tmp_path / "out.png").write_bytes(b"old")
    for name in ("out.png", "new.tif"):
        with pytest.raises(RuntimeError):
            write_image_bands(tmp_path / name, image.shape, image.dtype, bands())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]
    assert (tmp_path / "out.png").read_bytes() == b"old"
