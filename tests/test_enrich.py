"""kernels/enrich.cl and pixmig_cl.enrichment against the float64 reference."""

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import enrichment as en
from pixmig_cl.checks import ParameterError
from pixmig_cl import stages
from pixmig_cl.imagefile import write_image

from .patterns import random_image, structured, upload
from .reference import enrich as ref

# Generated tiles, 0-255 scale: float32 lerps of 24-bit lattice values
# times 255 (errors ~1e-4 measured); 1e-3 is margin.
TOL_TILE = 1e-3
# Weights: one float32 division each, values <= 1.
TOL_WEIGHT = 1e-6
# Enriched colour, 0-1 scale: a float32 weighted sum of (T - mean) <= 255
# times strength / 255 (<= 2 here); errors ~1e-6.
TOL_ENRICH = 2e-5

N = en.GENERATED_SIZE
ALL = ("noise", "canvas", "paper", "brick", "grass", "gravel")


def device_tiles(rt, names, seed):
    textures = en.Textures(rt, names, seed)
    return textures, [textures.tile(slot) for slot in range(len(names))]


def device_enrich(rt, colour, textures, strength, value_range=(0.0, 1.0)):
    rows, cols, channels = colour.shape
    buf = en.enrich_on_device(rt, upload(rt, colour), rows, cols, channels,
                              textures=textures, strength=strength, value_range=value_range)
    return stages.from_device(rt, buf, colour.shape, np.float32).astype(np.float64)


@pytest.mark.parametrize("seed", [0, 2**32 - 1])
def test_generated_tiles_match_reference(rt, rng, seed):
    # Crops at the corners, across the seam, of every generated texture; a
    # block in the middle; and 4000 points anywhere in the tile.
    _, tiles = device_tiles(rt, ("noise", "canvas", "paper"), seed)
    ys = np.r_[0:24, N - 16:N, N // 2 - 20:N // 2 + 20][:, None]
    xs = np.r_[0:40, N - 24:N, N // 2 - 32:N // 2 + 32][None, :]
    py, px = rng.integers(0, N, 4000), rng.integers(0, N, 4000)
    for slot, (name, tile) in enumerate(zip(("noise", "canvas", "paper"), tiles)):
        assert tile.shape == (N, N)
        want = ref.generated(name, seed, slot, xs, ys)
        np.testing.assert_allclose(tile[ys, xs], want, rtol=0, atol=TOL_TILE, err_msg=name)
        np.testing.assert_allclose(tile[py, px], ref.generated(name, seed, slot, px, py),
                                   rtol=0, atol=TOL_TILE, err_msg=name)
        assert 0 <= tile.min() and tile.max() < 255 and tile.std() > 10, name


def test_generated_tiles_are_periodic():
    # The definitions repeat after N in x and y, so the tiles are seamless.
    y, x = np.mgrid[0:24, 0:40]
    for name in ref.GENERATORS:
        here = ref.generated(name, 5, 0, x, y)
        for dx, dy in ((N, 0), (0, N), (N, N)):
            np.testing.assert_array_equal(ref.generated(name, 5, 0, x + dx, y + dy), here)


def test_generated_textures_depend_on_seed_and_slot(rt):
    _, first = device_tiles(rt, ("noise", "noise"), 1)
    _, again = device_tiles(rt, ("noise", "noise"), 1)
    _, other = device_tiles(rt, ("noise", "noise"), 2)
    assert all(np.array_equal(a, b) for a, b in zip(first, again))   # bit-identical
    assert np.mean(np.abs(first[0] - first[1])) > 5                  # two noises
    assert np.mean(np.abs(first[0] - other[0])) > 5


def test_lookups_and_range_follow_the_thesis():
    # Eq. 3.5 with m = 5, k = 2: R = 128 ("each texture covers +-128").
    np.testing.assert_allclose(en.lookup_intensities(5), [0, 63.75, 127.5, 191.25, 255])
    assert en.effective_range(5) == 128.0
    assert en.effective_range(3) == 256.0


@pytest.mark.parametrize("m", [2, 3, 5, 8])
@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_weights_match_reference_and_sum_to_one(rt, rng, m, channels):
    colour = random_image(rng, 13, 17, channels)
    colour[0, :, :] = np.linspace(-0.2, 1.2, 17, dtype=np.float32)[:, None]  # clamped ends
    colour[1, :m, :] = (en.lookup_intensities(m) / 255)[:, None]             # at each L_i
    rows, cols, _ = colour.shape
    buf = en.texture_weights(rt, upload(rt, colour), rows, cols, channels, m)
    got = stages.from_device(rt, buf, (rows, cols, m), np.float32)
    want = ref.weights(colour, m)
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL_WEIGHT)
    np.testing.assert_allclose(got.sum(axis=2), 1, rtol=0, atol=TOL_WEIGHT)
    np.testing.assert_allclose(want.sum(axis=2), 1, rtol=0, atol=1e-12)
    assert (got >= 0).all()
    if channels < 3:   # at I = L_i, texture i weighs most
        assert (np.argmax(got[1, :m], axis=1) == np.arange(m)).all()


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_enrich_matches_reference(rt, rng, tmp_path, channels):
    # The tiles are the device's (checked against the reference above); this
    # checks the weighting, the lookups (odd tile sizes) and the addition.
    path = tmp_path / "stripes.png"
    write_image(path, (rng.random((37, 23, 3)) * 255).astype(np.uint8))
    names = ("noise", "brick", str(path), "canvas", "paper")
    colour = random_image(rng, 45, 70, channels)
    colour[:5] = np.linspace(0, 1, 70, dtype=np.float32)[None, :, None]
    if channels in (2, 4):  # fully transparent pixels get no texture: colour 0
        colour[10:14, 20:30, -1] = 0
    for seed, strength in ((0, 0.5), (7, 2.0)):
        textures, tiles = device_tiles(rt, names, seed)
        want = ref.enrich(colour, tiles, strength, seed, textures.mirrored)
        np.testing.assert_allclose(device_enrich(rt, colour, textures, strength), want,
                                   rtol=0, atol=TOL_ENRICH, err_msg=f"seed {seed}")


@pytest.mark.parametrize("channels", [1, 4])
def test_enrich_clamps_to_the_value_range(rt, rng, channels):
    """Colours clamp to the range given: 0-1 for an in-range picture, a wider one
    for HDR (the kernel against the reference, strength 8 so that many clamp)."""
    textures, tiles = device_tiles(rt, ("noise", "canvas"), 3)
    colour = random_image(rng, 30, 40, channels)
    for value_range in ((0.0, 1.0), (-0.25, 1.5)):
        hdr = colour.copy()
        colours = channels - 1 if channels in (2, 4) else channels
        hdr[..., :colours] = colour[..., :colours] * 1.6 - 0.2
        want = ref.enrich(hdr, tiles, 8.0, 3, textures.mirrored, value_range)
        got = device_enrich(rt, hdr, textures, 8.0, value_range)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL_ENRICH)
        assert got[..., :colours].min() >= value_range[0]
        assert got[..., :colours].max() <= value_range[1]


def test_public_enrich_keeps_a_float_picture_in_its_range(rng):
    """Review finding: texture pushed an in-range float image to -0.16 .. 1.05.
    Now a 0-1 picture stays in 0-1, and an HDR one keeps its own highs."""
    image = rng.random((40, 50, 3)).astype(np.float32)
    result = pixmig_cl.enrich(image, textures=("canvas", "paper"), strength=4.0)
    assert result.min() >= 0.0 and result.max() <= 1.0
    assert np.abs(result - image).max() > 0.01  # texture was added
    bright = image * 2.0
    result = pixmig_cl.enrich(bright, textures=("canvas", "paper"), strength=4.0)
    assert result.min() >= 0.0 and result.max() <= bright.max() + 1e-6
    assert result.max() > 1.5
    with pytest.raises(ParameterError, match="value_range must be a pair"):
        pixmig_cl.enrich(image, value_range=3)
    with pytest.raises(ParameterError, match="value_range must be finite with low <= high"):
        pixmig_cl.enrich(image, value_range=(1.0, 0.0))
    # Any finite range: an HDR picture's own (review finding: 3e6 was refused).
    huge = image * 3e6
    result = pixmig_cl.enrich(huge, textures=("canvas", "paper"),
                              value_range=(0.0, float(huge.max())))
    assert result.max() <= huge.max() and result.dtype == np.float32


@pytest.mark.parametrize("channels", [1, 3, 4])
def test_enrich_of_structured_images_matches_reference(rt, channels):
    """Steps, a disk, a checker and flat colour: the weights' jumps between
    texture levels, and (4 channels) a step in alpha down to 0."""
    names = ("noise", "brick", "canvas")
    textures, tiles = device_tiles(rt, names, 5)
    for name, colour in structured(33, 41, channels).items():
        want = ref.enrich(colour, tiles, 1.0, 5, textures.mirrored)
        np.testing.assert_allclose(device_enrich(rt, colour, textures, 1.0), want,
                                   rtol=0, atol=TOL_ENRICH, err_msg=name)


def test_public_api_matches_reference_on_a_large_image(rt, rng):
    # Crosses the 512 px photographs' and 1024 px generated tiles' seams.
    image = (rng.random((1100, 1030, 3)) * 255).astype(np.uint8)
    names = ("gravel", "noise", "grass")
    out = en.enrich(image, textures=names, strength=1.0, seed=3)
    textures, tiles = device_tiles(rt, names, 3)
    want = ref.enrich(image / 255.0, tiles, 1.0, 3, textures.mirrored)
    assert np.abs(out.astype(np.int64) - np.rint(np.clip(want, 0, 1) * 255)).max() <= 1
    assert np.mean(out != image) > 0.5


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
@pytest.mark.parametrize("channels", [None, 2, 3, 4])
def test_strength_zero_changes_nothing(rng, dtype, channels):
    shape = (19, 26) if channels is None else (19, 26, channels)
    if np.issubdtype(dtype, np.integer):
        image = rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)
    else:
        image = rng.random(shape).astype(dtype)
    out = en.enrich(image, strength=0)
    assert out.dtype == image.dtype
    np.testing.assert_array_equal(out, image)
    # A Fortran-order input comes back C-contiguous, as from every other path.
    out = en.enrich(np.asfortranarray(image), strength=0)
    assert out.flags.c_contiguous
    np.testing.assert_array_equal(out, image)


def test_strength_zero_still_refuses_a_damaged_texture_file(tmp_path):
    """As the docstring says: texture files are read and checked at strength 0 too."""
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(ValueError, match="cannot read image"):
        en.enrich(np.zeros((4, 4), np.uint8), textures=(bad, "noise"), strength=0)
    assert "are still read and checked" in en.enrich.__doc__


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
@pytest.mark.parametrize("channels", [None, 2, 3, 4])
def test_dtype_channels_kept_and_alpha_untouched(rt, rng, dtype, channels):
    shape = (21, 33) if channels is None else (21, 33, channels)
    if np.issubdtype(dtype, np.integer):
        top = np.iinfo(dtype).max
        image = rng.integers(0, top, shape, endpoint=True).astype(dtype)
    else:
        top = 1
        image = rng.random(shape).astype(dtype)
    names = ("grass", "noise", "paper")
    out = en.enrich(image, textures=names, strength=1.5, seed=4)
    assert out.shape == image.shape and out.dtype == image.dtype
    planes = (image if channels else image[:, :, None]).astype(np.float64) / top
    textures, tiles = device_tiles(rt, names, 4)
    want = ref.enrich(planes, tiles, 1.5, 4, textures.mirrored)
    got = (out if channels else out[:, :, None]).astype(np.float64)
    if np.issubdtype(dtype, np.integer):
        # Float32 on the device vs float64 here may round a half the other way.
        assert np.abs(got - np.rint(np.clip(want, 0, 1) * top)).max() <= 1
    else:
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL_ENRICH)
    if channels in (2, 4):
        np.testing.assert_array_equal(out[..., -1], image[..., -1])
        assert not np.array_equal(out[..., 0], image[..., 0])


def test_integers_saturate_floats_clamp_to_their_range():
    image = np.zeros((40, 40, 3), np.uint8)
    image[:, 20:] = 255
    out = en.enrich(image, strength=4)
    assert out[:, :20].min() == 0 and out[:, 20:].max() == 255
    assert out[:, :20].max() > 0 and out[:, 20:].min() < 255
    floats = en.enrich(image / 255.0, strength=4)
    assert floats.min() == 0 and floats.max() == 1
    np.testing.assert_allclose(floats, out / 255.0, atol=0.5 / 255 + 1e-6)  # as 8-bit saturates
    wide = en.enrich(image / 255.0, strength=4, value_range=(-1.0, 2.0))
    assert wide.min() < 0 and wide.max() > 1


def test_same_seed_same_output_other_seed_other_order(tmp_path, rng):
    # File textures do not depend on the seed: only their order does.
    paths = []
    for k in range(3):
        paths.append(tmp_path / f"t{k}.png")
        write_image(paths[-1], (rng.random((9 + k, 11)) * 255).astype(np.uint8))
    image = (rng.random((30, 50, 3)) * 255).astype(np.uint8)
    assert list(en.texture_order(3, 0)) != list(en.texture_order(3, 1))
    np.testing.assert_array_equal(en.texture_order(3, 0), ref.order(3, 0))
    a = en.enrich(image, textures=paths, strength=1, seed=0)
    assert np.array_equal(a, en.enrich(image, textures=paths, strength=1, seed=0))
    b = en.enrich(image, textures=paths, strength=1, seed=1)
    assert not np.array_equal(a, b)
    tiles = [ref.tiled(np.asarray(en._file_texture(p)), 9 + k, 11) for k, p in enumerate(paths)]
    for seed, out in ((0, a), (1, b)):
        want = ref.enrich(image / 255.0, tiles, 1, seed, [True] * 3)  # files: mirrored
        assert np.abs(out - np.rint(np.clip(want, 0, 1) * 255)).max() <= 1
    # Generated textures: the same seed gives the same output too.
    c = en.enrich(image, seed=9)
    assert np.array_equal(c, en.enrich(image, seed=9))
    assert not np.array_equal(c, en.enrich(image, seed=10))


def test_user_files_are_grey_and_tiled(tmp_path, rng):
    rgb = (rng.random((5, 7, 3)) * 255).astype(np.uint8)
    grey16 = rng.integers(0, 65535, (4, 6), endpoint=True).astype(np.uint16)
    rgba = np.dstack([rgb, np.zeros((5, 7), np.uint8)])   # alpha is ignored
    write_image(tmp_path / "rgb.png", rgb)
    write_image(tmp_path / "grey16.png", grey16)
    write_image(tmp_path / "rgba.png", rgba)
    names = [tmp_path / "rgb.png", str(tmp_path / "grey16.png"), tmp_path / "rgba.png"]
    got = en.load_textures(names, 13, 20)
    assert got.shape == (3, 13, 20) and got.dtype == np.float32
    lum = rgb.astype(np.float64) @ np.array(ref.LUMA)
    np.testing.assert_allclose(got[0], ref.tiled(lum, 13, 20, True), atol=1e-4)
    np.testing.assert_allclose(got[1], ref.tiled(grey16 * (255 / 65535), 13, 20, True),
                               atol=1e-4)
    np.testing.assert_array_equal(got[2], got[0])
    np.testing.assert_array_equal(got[0][5:10, :7], got[0][4::-1, :7])  # repeats, mirrored
    np.testing.assert_array_equal(got[0][10:13, :7], got[0][:3, :7])


def test_skimage_textures_load():
    from skimage import data

    got = en.load_textures(("brick", "grass", "gravel"), 600, 530)
    assert got.shape == (3, 600, 530)
    for texture, name in zip(got, ("brick", "grass", "gravel")):
        source = getattr(data, name)()
        np.testing.assert_array_equal(texture, ref.tiled(source, 600, 530, True))


def test_works_after_an_upsampler(rng):
    from pixmig_cl import upsample

    image = (rng.random((12, 16, 3)) * 255).astype(np.uint8)
    big = upsample(image, 3, method="bicubic")
    out = en.enrich(big, textures=("canvas", "gravel"))
    assert out.shape == big.shape and out.dtype == big.dtype and not np.array_equal(out, big)


def test_reads_only_its_input(rt, rng):
    colour = random_image(rng, 9, 6, 3)
    buf = upload(rt, colour)
    en.enrich_on_device(rt, buf, 9, 6, 3, strength=1)
    np.testing.assert_array_equal(stages.from_device(rt, buf, colour.shape, np.float32), colour)


def _error(**kwargs) -> str:
    with pytest.raises(ValueError) as info:
        en.enrich(np.zeros((4, 4, 3), np.uint8), **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_bad_texture_names_and_files(tmp_path):
    message = _error(textures=("noise", "marble"))
    assert "unknown texture 'marble'" in message and "existing image file" in message
    for name in en.KNOWN:
        assert name in message
    missing = tmp_path / "nope.png"
    assert f"texture file {str(missing)!r} does not exist" in _error(textures=("noise", missing))
    garbage = tmp_path / "broken.png"
    garbage.write_bytes(b"not a png at all")
    assert f"{garbage}: cannot read image" in _error(textures=("noise", garbage))
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    assert "unsupported file type '.txt'" in _error(textures=(text, "paper"))
    assert "is a folder" in _error(textures=(tmp_path, "paper"))


@pytest.mark.parametrize("kwargs, match", [
    (dict(strength=-0.1), "strength must be a finite number >= 0"),
    (dict(strength=float("nan")), "strength must be a finite number >= 0"),
    (dict(strength=float("inf")), "strength must be a finite number >= 0"),
    (dict(strength=True), "strength must be a finite number"),
    (dict(textures=("noise",)), "at least 2 textures, got 1"),
    (dict(textures=()), "at least 2 textures, got 0"),
    (dict(textures="noise"), "at least 2 textures, got 1"),
    (dict(textures=("noise", 3)), "a texture is a name or a path"),
    (dict(seed=-1), "seed must be an integer between 0 and 2\\*\\*32 - 1"),
    (dict(seed=1.5), "seed must be an integer"),
])
def test_bad_arguments(kwargs, match):
    assert "\n" not in _error(**kwargs)
    with pytest.raises(ValueError, match=match):
        en.enrich(np.zeros((4, 4), np.uint8), **kwargs)


def test_bad_image():
    with pytest.raises(ValueError, match="image must have shape"):
        en.enrich(np.zeros((4, 4, 5), np.uint8))


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_device_strength_zero_is_exact(rt, rng, channels):
    # The public function returns a copy at strength 0; the kernel's
    # colour + 0 * change is exact as well.
    colour = random_image(rng, 11, 19, channels)
    textures = en.Textures(rt, ("noise", "gravel"), 0)
    np.testing.assert_array_equal(device_enrich(rt, colour, textures, 0.0), colour)


def test_bands_with_row_offsets_join_without_a_seam(rng):
    image = rng.integers(0, 256, (70, 40, 3), dtype=np.uint8)
    whole = en.enrich(image, textures=("noise", "canvas", "brick"), strength=1.0, seed=3)
    bands = [en.enrich(image[r:r + 25], textures=("noise", "canvas", "brick"), strength=1.0,
                    seed=3, row_offset=r) for r in range(0, 70, 25)]
    np.testing.assert_array_equal(np.concatenate(bands), whole)



def test_row_offsets_near_the_int_limit_keep_the_texture_phase():
    """(row0 + row) % tile rows overflowed int: 2**31 - 1 is 1023 modulo the
    generated tiles' 1024 rows, and must give the same rows."""
    image = np.full((4, 8, 3), 0.5, np.float32)
    near = en.enrich(image, textures=("noise", "canvas"), strength=1.0, row_offset=1023)
    far = en.enrich(image, textures=("noise", "canvas"), strength=1.0, row_offset=2**31 - 1)
    np.testing.assert_array_equal(far, near)
    assert not np.array_equal(near[0], near[1])  # the rows do differ: the phase matters


def test_photograph_textures_repeat_without_a_seam():
    """Brick, grass and gravel (512 px photographs) showed a seam every 512 px: the
    last row met the first.  Mirrored, neighbours across a repeat are equal."""
    got = en.load_textures(("brick", "noise"), 1100, 1100)
    brick, noise = got
    np.testing.assert_array_equal(brick[511], brick[512])
    np.testing.assert_array_equal(brick[:, 511], brick[:, 512])
    np.testing.assert_array_equal(noise[1024], noise[0])  # the generated tiles are periodic


def test_a_texture_file_replaced_under_the_same_name_is_read_again(tmp_path, rng):
    """API review: the read-once cache keyed on name, size and mtime kept a file
    replaced by `cp -p` (same size and mtime)."""
    import os

    path = tmp_path / "tex.png"
    write_image(path, rng.integers(0, 256, (16, 16), dtype=np.uint8))
    first = en._file_texture(path).copy()
    stamp = os.stat(path)
    replacement = tmp_path / "new.png"
    write_image(replacement, 255 - rng.integers(0, 256, (16, 16), dtype=np.uint8))
    os.replace(replacement, path)
    os.utime(path, ns=(stamp.st_atime_ns, stamp.st_mtime_ns))
    assert not np.array_equal(en._file_texture(path), first)


def test_an_empty_texture_name_is_a_parameter_error():
    with pytest.raises(ParameterError, match="a texture name is empty"):
        pixmig_cl.enrich(np.zeros((4, 4, 3), np.uint8), textures=["", "noise"])


def test_an_unreadable_texture_file_is_named_as_the_texture(tmp_path, capsys):
    from pixmig_cl import cli
    from pixmig_cl.imagefile import write_image

    picture = write_image(tmp_path / "in.png", np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "bad.png").write_bytes(b"not an image")
    code = cli.main(["upsample", str(picture), str(tmp_path / "o.png"), "-s", "2", "-m",
                     "bicubic", "--enrich", f"{tmp_path / 'bad.png'},noise"])
    err = capsys.readouterr().err
    assert code == 2 and f"texture {tmp_path / 'bad.png'}: cannot read image" in err, err
    assert not (tmp_path / "o.png").exists()
