"""Guards found by mutation testing: each test fails under a small change of the
product code and passes on the code as it is; the docstrings name the change.
The rest of the suite let those changes through, except the two roundup halo
terms, which only test_host_rules' arithmetic check of `tiling.halo` caught:
the tests here check the tiles themselves."""

import warnings

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import stages
from pixmig_cl.upsample import MigrateParams, _relax_settings, _spring_table

from .patterns import device_springs, structured, upload


def test_substeps_are_shorter_steps_at_the_same_top_speed(rt):
    """`stages.relax` with `substeps` n is n steps of time_step / n with max_step / n
    for each step asked (its docstring).  Guards: max_step not divided by n (the
    lattice then moved up to n times as far a step as the clamp allows)."""
    rows, cols, scale = 8, 10, 8
    colour = structured(rows, cols, 1)["vstep"]
    springs, _ = device_springs(rt, colour, _spring_table(MigrateParams(), scale))
    settings = _relax_settings(MigrateParams(pinned=0, max_step=0.05, tether=0.0), scale)
    rest = stages.rest_positions(rows, cols, scale)

    def run(settings, iterations, substeps):
        buf = stages.relax(rt, springs, rows, cols, settings, iterations,
                           position=upload(rt, rest), substeps=substeps)
        return stages.from_device(rt, buf, (rows, cols, 2), np.float32)

    cut = run(settings, 1, 4)
    by_hand = run(dict(settings, time_step=settings["time_step"] / 4,
                       max_step=settings["max_step"] / 4), 4, 1)
    np.testing.assert_array_equal(cut, by_hand)
    moved = np.hypot(*(cut - rest).reshape(-1, 2).T)
    # The clamp is what holds (float32 positions near 80 px: a few ulp over).
    assert 0.04 < moved.max() <= settings["max_step"] + 1e-4


def _tiles_equal_whole(image, scale, **params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # small pictures: the mask warning is not the point
        whole = pixmig_cl.upsample(image, scale, method="roundup", tile=10**6, **params)
        tiled = pixmig_cl.upsample(image, scale, method="roundup", tile=8, **params)
    np.testing.assert_array_equal(tiled, whole)


@pytest.fixture
def noise():
    return np.random.default_rng(1).integers(0, 256, (40, 44, 3), dtype=np.uint8)


def test_roundup_tiles_with_the_edge_penalty_over_many_passes(noise):
    """Each plain pass's Sobel gradient reaches one more sample pixel: the halo counts
    `passes` for it.  Guards: that term dropped from `tiling.halo` (8 pixels of the
    seams then differed by up to 4/255 here).  test_host_rules checks the halo's
    arithmetic; test_tiling's roundup case has slack enough to hide the term, so this
    checks the tiles themselves (scale 1: the filters tile bit for bit)."""
    _tiles_equal_whole(noise, 1, cross=False, passes=4, mask=9, region=5, edge_penalty=2.0)


def test_roundup_tiles_with_the_prefilter_on_the_bicubic_plane(noise):
    """The pre-filter's 7x7 region reaches 3 input pixels past the crop.  Guards: that
    term dropped from `tiling.halo` (629 pixels along the seams differed, by up to 13)."""
    _tiles_equal_whole(noise, 2, cross=False, passes=1, prefilter=True, mask=9, region=5)


@pytest.mark.parametrize("method", ["nearest", "migrate"])
def test_uint16_values_come_back_on_the_16_bit_scale(method):
    """16-bit pictures are stored by the kernels as ushort (`_device_dtype`).  Guards:
    uint16 worked as float32 and cast back (every sample became 0 or 1), which the
    dtype-and-shape checks elsewhere let through."""
    image = np.zeros((12, 14, 3), np.uint16)
    image[:, 7:] = (40000, 20000, 65535)
    image[:, :7] = (1000, 300, 12345)
    big = pixmig_cl.upsample(image, 2, method=method)
    assert big.dtype == np.uint16
    if method == "nearest":
        np.testing.assert_array_equal(big, image.repeat(2, axis=0).repeat(2, axis=1))
    else:  # flat both sides of the edge: the colours are kept there
        left, right = big[:, :10], big[:, 18:]
        np.testing.assert_array_equal(left, np.broadcast_to(image[0, 0], left.shape))
        np.testing.assert_array_equal(right, np.broadcast_to(image[0, -1], right.shape))


def test_a_picture_with_alpha_moved_by_a_warp_of_an_opaque_image_keeps_its_colour():
    """`warp(picture=...)` premultiplies the picture by its own alpha and must divide
    it out with the picture's range.  Guards: the image's bounds (None here: the image
    has no alpha) kept, so the picture came back premultiplied (its colour times its
    alpha).  Strength 0 and style none: the picture comes back as it was."""
    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, (24, 30, 3), dtype=np.uint8)
    picture = rng.integers(0, 256, (24, 30, 4), dtype=np.uint8)
    picture[..., 3] = np.where(rng.random((24, 30)) < 0.5, 128, 255)
    got = pixmig_cl.warp(image, picture=picture, seed=3, strength=0.0, style="none",
                         segment_size=8)
    assert got.shape == picture.shape and got.dtype == picture.dtype
    np.testing.assert_allclose(got.astype(int), picture.astype(int), atol=1)


def test_a_blank_pixmig_device_leaves_pyopencl_ctx_in_charge(monkeypatch):
    """A blank PIXMIG_DEVICE counts as unset, so PYOPENCL_CTX (next in precedence)
    decides.  tests/test_runtime.py's own check of that removes PYOPENCL_CTX, where a
    blank spec that matched every device gave the same answer.  Guards: a blank
    variable taken as a spec (it then shadowed PYOPENCL_CTX)."""
    from pixmig_cl import runtime

    monkeypatch.setenv("PIXMIG_DEVICE", "  ")
    monkeypatch.setenv("PYOPENCL_CTX", "no-such-platform:0")
    with pytest.raises(runtime.DeviceNotFound, match="PYOPENCL_CTX='no-such-platform:0'"):
        runtime.choose_device()


def test_of_equal_devices_the_first_listed_is_chosen(monkeypatch):
    """Two identical GPUs: the default is index 0, as `pixmig devices` marks it.
    Guards: the index tie-break reversed (`_score`), which picked the last one."""
    from pixmig_cl import runtime

    entries = [runtime.DeviceEntry(index, "Fake", "Twin GPU", "GPU", 40, 8 << 30, 2 << 30)
               for index in range(3)]
    monkeypatch.setattr(runtime, "list_devices", lambda: entries)
    monkeypatch.delenv("PIXMIG_DEVICE", raising=False)
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    assert runtime.choose_device().index == 0
    assert runtime.choose_device("gpu").index == 0

