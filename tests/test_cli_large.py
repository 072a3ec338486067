"""The CLI's large-image path: tiles, streamed writing, parallel batches, output options."""

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import cli
from pixmig_cl import enrich
from pixmig_cl.imagefile import read_image, write_image


def run(argv, capsys):
    code = cli.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.err


@pytest.fixture
def picture(tmp_path, rng):
    yy, xx = np.mgrid[:45, :38]
    image = np.stack([(yy > 20) * 200, (xx > 15) * 150, (xx + yy) * 2], -1) + 20
    image = np.clip(image + rng.integers(0, 10, image.shape), 0, 255).astype(np.uint8)
    path = tmp_path / "in.png"
    write_image(path, image)
    return path, image


@pytest.mark.parametrize("method", ["migrate", "roundup"])
@pytest.mark.parametrize("suffix", [".png", ".tif"])
def test_tiled_streamed_output_equals_the_api(tmp_path, picture, capsys, method, suffix):
    path, image = picture
    out = tmp_path / f"out{suffix}"
    code, err = run(["upsample", path, out, "-s", "4", "-m", method, "--tile", "16"], capsys)
    assert code == 0 and "9 tiles" in err
    np.testing.assert_array_equal(read_image(out), pixmig_cl.upsample(image, 4, method=method))


def test_enrich_and_depth_are_applied_band_by_band(tmp_path, picture, capsys):
    path, image = picture
    out = tmp_path / "out.tif"
    code, _ = run(["upsample", path, out, "-s", "3", "-m", "bicubic", "--tile", "10",
                   "--enrich", "noise,canvas", "--depth", "16", "-q"], capsys)
    assert code == 0
    want = enrich(pixmig_cl.upsample(image, 3, method="bicubic"), textures=["noise", "canvas"],
                  strength=0.5, seed=0)
    got = read_image(out)
    assert got.dtype == np.uint16
    np.testing.assert_array_equal(got, (want.astype(np.uint32) * 257).astype(np.uint16))


def test_parallel_batch_with_a_bad_file(tmp_path, picture, capsys):
    path, image = picture
    folder = tmp_path / "in"
    folder.mkdir()
    for name in ("a.png", "b.png", "c.png"):
        write_image(folder / name, image[: 20 + len(name)])
    (folder / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    out = tmp_path / "out"
    code, err = run(["upsample", folder, "-o", out, "-s", "2", "-m", "nearest", "--jobs", "2"],
                    capsys)
    assert code == 2
    assert "3 written, 0 skipped" in err and "1 failed" in err and "broken.png" in err
    assert sorted(p.name for p in out.iterdir()) == ["a.png", "b.png", "c.png"]
    np.testing.assert_array_equal(read_image(out / "a.png"),
                                  np.repeat(np.repeat(image[:25], 2, 0), 2, 1))


def test_jpeg_quality_and_png_compression(tmp_path, picture, capsys):
    path, _ = picture
    sizes = {}
    for quality in (30, 95):
        out = tmp_path / f"q{quality}.jpg"
        assert run(["upsample", path, out, "-s", "2", "-q", "--jpeg-quality", quality],
                   capsys)[0] == 0
        sizes[quality] = out.stat().st_size
    assert sizes[30] < sizes[95]
    for level in (0, 9):
        out = tmp_path / f"c{level}.png"
        assert run(["upsample", path, out, "-s", "2", "-q", "--png-compression", level],
                   capsys)[0] == 0
        sizes[level] = out.stat().st_size
    assert sizes[9] < sizes[0]
    np.testing.assert_array_equal(read_image(tmp_path / "c0.png"), read_image(tmp_path / "c9.png"))


@pytest.mark.parametrize("option,value", [("--png-compression", "10"), ("--jpeg-quality", "0")])
def test_bad_output_options(tmp_path, picture, option, value):
    path, _ = picture
    with pytest.raises(SystemExit) as exit_info:  # argparse's own check
        cli.main(["upsample", str(path), str(tmp_path / "o.png"), "-s", "2", option, value])
    assert exit_info.value.code == 2
    assert not (tmp_path / "o.png").exists()


@pytest.mark.parametrize("option,value,message", [("--tile", "0", "tile (input pixels) must be"),
                                                  ("--jobs", "0", "--jobs must be")])
def test_bad_tile_and_jobs(tmp_path, picture, capsys, option, value, message):
    path, _ = picture
    code, err = run(["upsample", path, tmp_path / "o.png", "-s", "2", option, value], capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o.png").exists()


@pytest.mark.parametrize("scale", [2, 5, 16, 32])
def test_scales_up_to_32(tmp_path, rng, capsys, scale):
    image = rng.integers(0, 256, (6, 5, 3), dtype=np.uint8)
    path = tmp_path / "small.png"
    write_image(path, image)
    out = tmp_path / f"x{scale}.png"
    assert run(["upsample", path, out, "-s", scale, "-q"], capsys)[0] == 0
    result = read_image(out)
    assert result.shape == (6 * scale, 5 * scale, 3)
    np.testing.assert_array_equal(result, pixmig_cl.upsample(image, scale))
