"""The pixmig command: exit codes, messages, formats and atomic writes."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pixmig_cl import cli
from pixmig_cl.imagefile import read_image, write_image


def run(argv, capsys):
    code = cli.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def photo(tmp_path, rng):
    path = tmp_path / "in.png"
    image = rng.integers(0, 256, (12, 10, 3), dtype=np.uint8)
    write_image(path, image)
    return path, image


def test_upsample_writes_result_with_same_channels(tmp_path, photo, capsys):
    path, image = photo
    out = tmp_path / "out.png"
    code, _, err = run(["upsample", path, out, "--scale", "3"], capsys)
    assert code == 0, err
    result = read_image(out)
    assert result.shape == (36, 30, 3) and result.dtype == np.uint8
    assert f"wrote {out}" in err


@pytest.mark.parametrize("shape", [(9, 8), (9, 8, 2), (9, 8, 3), (9, 8, 4)])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_png_keeps_depth_and_channels(tmp_path, rng, shape, dtype, capsys):
    image = rng.integers(0, np.iinfo(dtype).max, shape, dtype=dtype, endpoint=True)
    src, out = tmp_path / "in.png", tmp_path / "out.png"
    write_image(src, image)
    code, _, err = run(["upsample", src, out, "-s", "2", "-q"], capsys)
    assert code == 0, err
    result = read_image(out)
    assert result.dtype == dtype and result.shape == (18, 16) + shape[2:]


def test_float_tiff_round_trip(tmp_path, rng, capsys):
    image = rng.random((6, 7, 3), dtype=np.float32)
    src, out = tmp_path / "in.tif", tmp_path / "out.tif"
    write_image(src, image)
    assert run(["upsample", src, out, "-s", "2", "-q"], capsys)[0] == 0
    result = read_image(out)
    assert result.dtype == np.float32 and result.shape == (12, 14, 3)


def _assert_usage_error(code, err, *needles):
    assert code == 2
    lines = [line for line in err.strip().splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("pixmig: error:"), err
    for needle in needles:
        assert needle in lines[0]


def test_missing_file(tmp_path, capsys):
    code, _, err = run(["upsample", tmp_path / "nope.png", tmp_path / "o.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, "no such file")


def test_truncated_file(tmp_path, photo, capsys):
    path, _ = photo
    truncated = tmp_path / "cut.png"
    truncated.write_bytes(path.read_bytes()[:60])
    code, _, err = run(["upsample", truncated, tmp_path / "o.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, "cannot read image")
    assert not (tmp_path / "o.png").exists()


def test_empty_file(tmp_path, capsys):
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    code, _, err = run(["upsample", empty, tmp_path / "o.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, "empty.png")


def test_zero_size_image(tmp_path, capsys):
    import tifffile

    zero = tmp_path / "zero.tif"
    with pytest.warns(UserWarning):  # tifffile calls such a file nonconformant
        tifffile.imwrite(zero, np.zeros((0, 5), np.uint8))
    code, _, err = run(["upsample", zero, tmp_path / "o.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, "zero.tif")


@pytest.mark.parametrize("scale", ["0", "1000", "-3"])
def test_bad_scale(tmp_path, photo, scale, capsys):
    path, _ = photo
    code, _, err = run(["upsample", path, tmp_path / "o.png", "--scale", scale], capsys)
    _assert_usage_error(code, err, "scale")


def test_refuses_to_overwrite_input(photo, capsys):
    path, _ = photo
    before = path.read_bytes()
    code, _, err = run(["upsample", path, path, "-s", "2"], capsys)
    _assert_usage_error(code, err, "overwrite the input")
    assert path.read_bytes() == before


def test_unsupported_output_type(tmp_path, photo, capsys):
    path, _ = photo
    code, _, err = run(["upsample", path, tmp_path / "o.gifx", "-s", "2"], capsys)
    _assert_usage_error(code, err, "unsupported file type")


def test_alpha_is_not_dropped_silently(tmp_path, rng, capsys):
    src = tmp_path / "rgba.png"
    write_image(src, rng.integers(0, 256, (5, 5, 4), dtype=np.uint8))
    code, _, err = run(["upsample", src, tmp_path / "o.jpg", "-s", "2"], capsys)
    _assert_usage_error(code, err, "alpha")


@pytest.mark.parametrize("name", ["x.png", "x.tif", "x.jpg"])
def test_failed_write_leaves_nothing_behind(tmp_path, monkeypatch, name):
    import errno
    import os

    def broken(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", broken)
    with pytest.raises(OSError, match="No space left"):
        write_image(tmp_path / name, np.zeros((4, 4, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []


def test_existing_output_is_replaced_whole(tmp_path, photo, capsys):
    path, _ = photo
    out = tmp_path / "o.png"
    out.write_bytes(b"old")
    assert run(["upsample", path, out, "-s", "2", "-q"], capsys)[0] == 0
    assert read_image(out).shape == (24, 20, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.png", "o.png"]


def test_lattice_draws_nodes(tmp_path, photo, capsys):
    path, image = photo
    out = tmp_path / "lattice.png"
    assert run(["lattice", path, out, "-s", "4", "-q"], capsys)[0] == 0
    drawn = read_image(out)
    assert drawn.shape == (48, 40, 3)
    red = np.all(drawn == (255, 0, 0), axis=2)
    assert red.sum() >= 0.9 * image.shape[0] * image.shape[1]


def test_devices_marks_the_chosen_one(capsys):
    code, out, _ = run(["devices"], capsys)
    assert code == 0
    assert sum(line.startswith("* ") for line in out.splitlines()) == 1


def test_unknown_device_is_a_usage_error(tmp_path, photo, capsys):
    path, _ = photo
    code, _, err = run(["upsample", path, tmp_path / "o.png", "-s", "2",
                        "--device", "no-such-device-xyz"], capsys)
    _assert_usage_error(code, err, "no OpenCL device matches")


def test_console_script_exit_code(tmp_path):
    """The real process: a missing file exits 2 with one line on stderr."""
    proc = subprocess.run([sys.executable, "-m", "pixmig_cl.cli", "upsample",
                           str(tmp_path / "missing.png"), str(tmp_path / "o.png"), "-s", "2"],
                          capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parent.parent,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "no such file" in proc.stderr


@pytest.fixture
def blocks(tmp_path, rng):
    """An RGB picture of coloured blocks, big enough for a few superpixels."""
    yy, xx = np.mgrid[:60, :80]
    image = np.stack([(yy // 20) * 90, (xx // 20) * 60, ((yy + xx) // 25) * 40], -1) + 20
    image = np.clip(image + rng.integers(0, 8, image.shape), 0, 255).astype(np.uint8)
    path = tmp_path / "blocks.png"
    write_image(path, image)
    return path, image


def test_warp_is_reproducible_from_the_printed_seed(tmp_path, blocks, capsys):
    path, image = blocks
    code, _, err = run(["warp", path, tmp_path / "a.png", "--segment-size", "20"], capsys)
    assert code == 0, err
    seed = int(err.split("--seed ")[1].split()[0])
    assert run(["warp", path, tmp_path / "b.png", "--segment-size", "20", "--seed", seed,
                "-q"], capsys)[0] == 0
    assert np.array_equal(read_image(tmp_path / "a.png"), read_image(tmp_path / "b.png"))
    assert read_image(tmp_path / "a.png").shape == image.shape


def test_warp_segmenter_scikit_image_gives_the_old_regions(tmp_path, capsys):
    """--segmenter scikit-image warps with scikit-image's SLIC, as pixmig did before;
    the default is the OpenCL SLIC (the same as the API's)."""
    from skimage.data import chelsea

    import pixmig_cl

    image = np.ascontiguousarray(chelsea()[100:160, 150:230])
    path = tmp_path / "fur.png"
    write_image(path, image)
    assert not np.array_equal(pixmig_cl.segment(image, segment_size=20),
                              pixmig_cl.segment(image, segment_size=20, backend="scikit-image"))
    pictures = {}
    for segmenter in ("opencl", "scikit-image"):
        out = tmp_path / f"{segmenter}.png"
        assert run(["warp", path, out, "--segment-size", "20", "--seed", "3", "--style", "none",
                    "--segmenter", segmenter, "-q"], capsys)[0] == 0
        pictures[segmenter] = read_image(out)
        labels = pixmig_cl.segment(image, segment_size=20, backend=segmenter)
        want = pixmig_cl.warp(image, seed=3, segment_size=20, style="none", labels=labels)
        np.testing.assert_array_equal(pictures[segmenter], want)
    assert not np.array_equal(pictures["opencl"], pictures["scikit-image"])
    out = tmp_path / "sum.png"
    assert run(["warp", path, out, "--segment-size", "20", "--seed", "3", "--style", "none",
                "--slic-distance", "sum", "-q"], capsys)[0] == 0
    labels = pixmig_cl.segment(image, segment_size=20, distance="sum")
    np.testing.assert_array_equal(read_image(out), pixmig_cl.warp(
        image, seed=3, segment_size=20, style="none", labels=labels))


def test_warp_variations_make_a_labelled_sheet(tmp_path, blocks, capsys):
    path, image = blocks
    out = tmp_path / "sheet.png"
    code, _, err = run(["warp", path, out, "--segment-size", "20", "--seed", "4",
                        "--variations", "4", "--style", "none"], capsys)
    assert code == 0, err
    sheet = read_image(out)
    assert sheet.shape[0] > 2 * image.shape[0] and sheet.shape[1] > 2 * image.shape[1]
    assert "seeds 4-7" in err


def test_warp_after_upsampling_in_one_call(tmp_path, blocks, capsys):
    path, image = blocks
    out = tmp_path / "big.png"
    assert run(["warp", path, out, "--scale", "2", "--segment-size", "30", "--seed", "1",
                "-q"], capsys)[0] == 0
    assert read_image(out).shape == (120, 160, 3)


def test_watercolor_and_segments_commands(tmp_path, blocks, capsys):
    path, image = blocks
    assert run(["watercolor", path, tmp_path / "w.png", "--size", "3", "-q"], capsys)[0] == 0
    assert read_image(tmp_path / "w.png").shape == image.shape
    code, _, err = run(["segments", path, tmp_path / "s.png", "--segment-size", "20"], capsys)
    assert code == 0 and "regions" in err, err
    assert read_image(tmp_path / "s.png").shape[1] > 2 * image.shape[1]


def test_warp_unknown_style_is_a_usage_error(tmp_path, blocks, capsys):
    path, _ = blocks
    with pytest.raises(SystemExit) as info:
        cli.main(["warp", str(path), str(tmp_path / "o.png"), "--style", "oil"])
    assert info.value.code == 2 and "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize("argv, needle", [
    (["warp", "{in}", "{out}", "--alpha", "3"], "alpha"),
    (["warp", "{in}", "{out}", "--segment-size", "1"], "--segment-size must"),
    (["watercolor", "{in}", "{out}", "--size", "99"], "size"),
    (["warp", "{in}", "{out}", "--variations", "0"], "--variations must be from 1"),
    (["warp", "{in}", "{out}", "--segment-size", "0"], "--segment-size must"),
    (["warp", "{in}", "{out}", "--seed", "-1"], "--seed must be an integer between 0"),
    (["warp", "{in}", "{out}", "--seed", str(2**32 - 1), "--variations", "2"], "--variations"),
    (["warp", "{in}", "{out}", "--slic-distance", "sum", "--segmenter", "scikit-image"],
     "--slic-distance sum needs --segmenter opencl"),
    (["segments", "{in}", "{out}", "--slic-distance", "sum", "--segmenter", "scikit-image"],
     "--slic-distance sum needs --segmenter opencl"),
])
def test_warp_bad_values_exit_2(tmp_path, blocks, capsys, argv, needle):
    path, _ = blocks
    argv = [a.format(**{"in": path, "out": tmp_path / "o.png"}) for a in argv]
    code, _, err = run(argv, capsys)
    _assert_usage_error(code, err, needle)
    assert not (tmp_path / "o.png").exists()


def test_roundup_method_from_the_command_line(tmp_path, photo, capsys):
    path, image = photo
    out = tmp_path / "r.png"
    code, _, err = run(["upsample", path, out, "-s", "2", "--method", "roundup", "--mask", "9",
                        "--passes", "1", "-q"], capsys)
    assert code == 0, err
    assert read_image(out).shape == (24, 20, 3)
    code, _, err = run(["upsample", path, out, "-s", "2", "--mask", "9"], capsys)
    _assert_usage_error(code, err, "--method roundup or geodesic")
    code, _, err = run(["upsample", path, out, "-s", "2", "--method", "geodesic",
                        "--passes", "2"], capsys)
    _assert_usage_error(code, err, "--method roundup only")
    code, _, err = run(["upsample", path, out, "-s", "2", "--method", "geodesic", "--mask", "9",
                        "--gamma", "0.5", "-q"], capsys)
    assert code == 0, err
    assert read_image(out).shape == (24, 20, 3)
    code, _, err = run(["upsample", path, out, "-s", "2", "--method", "roundup",
                        "--mask", "99", "--region", "3"], capsys)
    _assert_usage_error(code, err, "mask")


def test_written_files_get_the_usual_permissions(tmp_path):
    out = write_image(tmp_path / "p.png", np.zeros((3, 3), np.uint8))
    mask = os.umask(0)
    os.umask(mask)
    assert (out.stat().st_mode & 0o777) == (0o666 & ~mask)


@pytest.mark.parametrize("mode", [0o600, 0o640, 0o755, 0o4755, 0o2775, 0o1777])
def test_a_replaced_output_keeps_its_permissions(tmp_path, mode):
    """As cp does: a private result stays private when it is written again; the
    setuid, setgid and sticky bits are dropped, as cp drops them."""
    out = write_image(tmp_path / "p.png", np.zeros((3, 3), np.uint8))
    out.chmod(mode)
    write_image(out, np.full((3, 3), 9, np.uint8))
    assert (out.stat().st_mode & 0o7777) == mode & 0o777
    assert read_image(out)[0, 0] == 9


def test_enrich_command_and_option(tmp_path, photo, capsys):
    path, image = photo
    assert run(["enrich", path, tmp_path / "e.png", "--textures", "noise,canvas,paper",
                "--strength", "0.8", "-q"], capsys)[0] == 0
    enriched = read_image(tmp_path / "e.png")
    assert enriched.shape == image.shape and not np.array_equal(enriched, image)
    assert run(["upsample", path, tmp_path / "u.png", "-s", "2", "--method", "bicubic",
                "--enrich", "noise,paper", "-q"], capsys)[0] == 0
    assert read_image(tmp_path / "u.png").shape == (24, 20, 3)
    code, _, err = run(["enrich", path, tmp_path / "x.png", "--textures", "noise,velvet"],
                       capsys)
    _assert_usage_error(code, err, "unknown texture")
    code, _, err = run(["enrich", path, tmp_path / "x.png", "--textures", "noise"], capsys)
    _assert_usage_error(code, err, "at least 2 textures")


def test_batch_mode_files_and_folders(tmp_path, rng, capsys):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("a.png", "b.tif"):
        write_image(src / name, rng.integers(0, 256, (6, 5, 3), dtype=np.uint8))
    (src / "notes.txt").write_text("not an image")
    single = tmp_path / "c.png"
    write_image(single, rng.integers(0, 256, (4, 4), dtype=np.uint8))
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    out = tmp_path / "out"
    code, _, err = run(["upsample", src, single, bad, "-o", out, "-s", "2", "-q"], capsys)
    assert code == 2  # one input was bad
    assert sorted(p.name for p in out.iterdir()) == ["a.png", "b.tif", "c.png"]
    assert read_image(out / "b.tif").shape == (12, 10, 3)
    assert "broken.png: cannot read image" in err
    assert "3 written, 0 skipped" in err and "1 failed" in err
    # Existing outputs are skipped unless --overwrite.
    before = (out / "a.png").stat().st_mtime_ns
    code, _, err = run(["upsample", src, "-o", out, "-s", "2", "-q"], capsys)
    assert code == 0 and "0 written, 2 skipped" in err
    assert (out / "a.png").stat().st_mtime_ns == before
    code, _, err = run(["upsample", src, "-o", out, "-s", "2", "-q", "--overwrite"], capsys)
    assert code == 0 and "2 written" in err
    assert "left out 1 file of formats pixmig does not read" in err and "notes.txt" in err


def test_a_batch_skips_only_what_may_be_its_own_earlier_result(tmp_path, rng, capsys):
    """Cameras reuse IMG_0001 on every card, and a re-run at another --scale found
    every name taken: "0 written, 1 skipped", exit 0, nothing done."""
    card1, card2, out = tmp_path / "card1", tmp_path / "card2", tmp_path / "big"
    for card, shape in ((card1, (10, 15, 3)), (card2, (12, 8, 3))):
        card.mkdir()
        write_image(card / "IMG_0001.png", rng.integers(0, 256, shape, dtype=np.uint8))
    assert run(["upsample", card1, "-o", out, "-s", "2", "-q", "-m", "bicubic"], capsys)[0] == 0
    code, _, err = run(["upsample", card1, "-o", out, "-s", "2", "-q", "-m", "bicubic"], capsys)
    assert code == 0 and "0 written, 1 skipped" in err, err  # the same run again: resumed
    for argv in ([card2, "-s", "2"], [card1, "-s", "3"]):
        code, _, err = run(["upsample", *argv, "-o", out, "-q", "-m", "bicubic"], capsys)
        assert code == 2 and "0 written, 0 skipped, 1 failed" in err, err
        assert "already there at 30x20, not" in err and "--overwrite replaces it" in err
    assert read_image(out / "IMG_0001.png").shape == (20, 30, 3)  # untouched
    (out / "IMG_0001.png").write_bytes(b"not a picture")
    code, _, err = run(["upsample", card1, "-o", out, "-s", "2", "-q", "-m", "bicubic"], capsys)
    assert code == 2 and "already there but cannot be read" in err, err


def test_a_batch_does_not_write_through_a_link_in_its_folder(tmp_path, rng, capsys):
    """--overwrite replaced a master outside DIR through a link DIR held."""
    masters, selection, out = tmp_path / "masters", tmp_path / "sel", tmp_path / "out"
    for folder in (masters, selection, out):
        folder.mkdir()
    master = rng.integers(0, 256, (6, 6, 3), dtype=np.uint8)
    write_image(masters / "la.png", master)
    write_image(selection / "la.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    (out / "la.png").symlink_to(masters / "la.png")
    (out / "gone.png").symlink_to(masters / "nothing-yet.png")
    write_image(selection / "gone.png", rng.integers(0, 256, (3, 3, 3), dtype=np.uint8))
    code, _, err = run(["upsample", selection, "-o", out, "-s", "2", "--overwrite", "-q"],
                       capsys)
    assert code == 2 and "0 written, 0 skipped, 2 failed" in err, err
    assert err.count("a batch does not write through links") == 2, err
    np.testing.assert_array_equal(read_image(masters / "la.png"), master)
    assert not (masters / "nothing-yet.png").exists()
    # Without --overwrite a link of another size is refused as a link: --overwrite
    # would not write through it either.
    code, _, err = run(["upsample", selection, "-o", out, "-s", "2", "-q"], capsys)
    assert code == 2 and "la.png is a symbolic link" in err and "--overwrite" not in err, err
    # -r: a subfolder of DIR that links out of it.
    (selection / "sub").mkdir()
    write_image(selection / "sub" / "a.png", rng.integers(0, 256, (3, 3, 3), dtype=np.uint8))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "sub").symlink_to(elsewhere)
    code, _, err = run(["upsample", selection, "-r", "-o", out, "-s", "2", "--overwrite",
                        "-q"], capsys)
    assert code == 2 and "is a symbolic link out of -o" in err, err
    assert list(elsewhere.iterdir()) == []


def test_without_output_dir_exactly_in_and_out(tmp_path, photo, capsys):
    path, _ = photo
    code, _, err = run(["upsample", path, tmp_path / "a.png", tmp_path / "b.png", "-s", "2"],
                       capsys)
    _assert_usage_error(code, err, "-o DIR")


@pytest.mark.parametrize("depth, dtype, ext", [("16", np.uint16, "png"), ("8", np.uint8, "png"),
                                               ("float", np.float32, "tif")])
def test_depth_option(tmp_path, photo, capsys, depth, dtype, ext):
    path, image = photo
    out = tmp_path / f"d.{ext}"
    assert run(["upsample", path, out, "-s", "2", "--depth", depth, "-q"], capsys)[0] == 0
    result = read_image(out)
    assert result.dtype == dtype and result.shape == (24, 20, 3)


@pytest.mark.parametrize("depth, ext, hint", [("16", "jpg", "PNG"), ("float", "png", "TIFF"),
                                              ("16", "webp", "PNG"), ("float", "bmp", "TIFF")])
def test_a_depth_the_output_cannot_store_is_refused(tmp_path, photo, capsys, depth, ext, hint):
    """An explicit --depth that the format would replace by its own does nothing: one
    line, exit 2, nothing written; a batch refuses it only when no output stores it."""
    path, _ = photo
    out = tmp_path / f"d.{ext}"
    code, _, err = run(["upsample", path, out, "-s", "2", "--depth", depth], capsys)
    _assert_usage_error(code, err, f"--depth {depth} applies to")
    assert f"{out} is a " in err and err.strip().endswith(f"drop it or write {hint}"), err
    assert not out.exists()
    batch = tmp_path / "in"
    batch.mkdir()
    write_image(batch / f"a.{ext}", read_image(path)[..., :3])
    code, _, err = run(["upsample", batch, "-o", tmp_path / "out", "-s", "2", "--depth", depth],
                       capsys)
    _assert_usage_error(code, err, "this batch writes none: drop it")
    assert not (tmp_path / "out").exists()


def test_param_overrides_one_migrate_parameter(tmp_path, photo, capsys):
    """--param home_pull=0 gives exactly the API's result with that override."""
    import pixmig_cl

    path, image = photo
    out = tmp_path / "out.png"
    code, _, err = run(["upsample", path, out, "-s", "4", "--param", "home_pull=0",
                        "--param", "iterations=20"], capsys)
    assert code == 0, err
    np.testing.assert_array_equal(read_image(out),
                                  pixmig_cl.upsample(image, 4, home_pull=0, iterations=20))
    assert not np.array_equal(read_image(out), pixmig_cl.upsample(image, 4, iterations=20))


@pytest.mark.parametrize("args,needles", [
    (["--param", "nope=1"], ["unknown migrate parameter(s) nope;", "home_pull"]),
    (["--param", "home_pull"], ["key=value"]),
    (["--param", "free_radius=two"], ["free_radius", "not an integer"]),
    (["--param", "home_pull=-1"], ["home_pull must be a finite number >= 0"]),
    (["--method", "bicubic", "--param", "home_pull=0"], ["apply to --method migrate only"]),
])
def test_bad_param_is_one_clear_line(tmp_path, photo, capsys, args, needles):
    path, _ = photo
    out = tmp_path / "out.png"
    code, _, err = run(["upsample", path, out, "-s", "2"] + args, capsys)
    _assert_usage_error(code, err, *needles)
    assert not out.exists()


def test_batch_refuses_two_inputs_with_one_output_name(tmp_path, rng, capsys):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        write_image(tmp_path / folder / "x.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    out = tmp_path / "out"
    code, _, err = run(["upsample", tmp_path / "a", tmp_path / "b", "-o", out, "-s", "2"],
                       capsys)
    _assert_usage_error(code, err, "would both be written to", "x.png")
    assert not out.exists() or not any(out.iterdir())
    # The same file named twice is done once.
    same = tmp_path / "a" / "x.png"
    code, _, err = run(["upsample", same, same, "-o", out, "-s", "2", "-q"], capsys)
    assert code == 0 and "1 written, 0 skipped, 0 failed" in err, err


def test_batch_names_a_linked_file_by_its_own_name(tmp_path, rng, capsys):
    # a_link.png -> x.png sorted first and took the name: out/x.png was never
    # written, and c/x.png then went to out/x.png without the collision check.
    folder = tmp_path / "a"
    folder.mkdir()
    write_image(folder / "x.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    (folder / "a_link.png").symlink_to("x.png")
    out = tmp_path / "out"
    code, _, err = run(["upsample", folder, "-o", out, "-s", "2", "-q"], capsys)
    assert code == 0 and "1 written, 0 skipped, 0 failed" in err, err
    assert sorted(p.name for p in out.iterdir()) == ["x.png"]
    other = tmp_path / "c"
    other.mkdir()
    write_image(other / "x.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    code, _, err = run(["upsample", folder, other, "-o", tmp_path / "out2", "-s", "2"],
                       capsys)
    _assert_usage_error(code, err, "would both be written to", "x.png")
    # A link to a file outside the inputs keeps the link's name.
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "mine.png").symlink_to(folder / "x.png")
    code, _, err = run(["upsample", lone, "-o", tmp_path / "out3", "-s", "2", "-q"], capsys)
    assert code == 0 and [p.name for p in (tmp_path / "out3").iterdir()] == ["mine.png"]


def test_batch_output_dir_that_is_a_file(tmp_path, photo, capsys):
    path, _ = photo
    code, _, err = run(["upsample", path, "-o", path, "-s", "2"], capsys)
    _assert_usage_error(code, err, "is a file; -o takes the folder")


def test_an_output_folder_named_like_an_image_is_refused_not_made(tmp_path, photo, capsys):
    # "-o big.png" (compare's -o takes a file) once made a folder named big.png.
    path, _ = photo
    code, _, err = run(["upsample", path, "-o", tmp_path / "big.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, "-o takes the folder the results go to, and this is an "
                        "image file's name; for one result give the output as the second "
                        "path in place of -o, with your other options: pixmig upsample")
    assert f"{tmp_path / 'big.png'} ... (or make" in err
    assert not (tmp_path / "big.png").exists()
    code, _, err = run(["upsample", path.parent, "-o", tmp_path / "big.png", "-s", "2"], capsys)
    assert code == 2 and "second path" not in err                 # a folder has no one result
    (tmp_path / "made.png").mkdir()                   # a folder made on purpose still works
    code, _, err = run(["upsample", path, "-o", tmp_path / "made.png", "-s", "2", "-q"], capsys)
    assert code == 0 and (tmp_path / "made.png" / path.name).is_file()


def test_a_double_dash_ends_the_options_after_an_option_too(tmp_path, photo, capsys):
    path, image = photo
    out = tmp_path / "-dash.png"
    code, _, err = run(["upsample", path, "-s", "2", "-q", "--", out], capsys)
    assert code == 0, err
    assert read_image(out).shape == (24, 20, 3)


def test_batch_goes_on_after_an_internal_error(tmp_path, rng, capsys, monkeypatch):
    for name in ("a.png", "b.png", "c.png"):
        write_image(tmp_path / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    real = cli._upsample_file

    def flaky(args, params, input_path, output_path, bars=True):
        if Path(input_path).name == "b.png":
            raise RuntimeError("device lost")
        return real(args, params, input_path, output_path, bars)

    monkeypatch.setattr(cli, "_upsample_file", flaky)
    out = tmp_path / "out"
    code, _, err = run(["upsample", *(tmp_path / n for n in ("a.png", "b.png", "c.png")),
                        "-o", out, "-s", "2", "-q"], capsys)
    assert code == 2
    assert "internal error: RuntimeError: device lost" in err
    assert "2 written, 0 skipped, 1 failed" in err and "(already there" not in err
    assert sorted(p.name for p in out.iterdir()) == ["a.png", "c.png"]


@pytest.mark.parametrize("extra", [["--scale", "2.5"], ["--png-compression", "10"], []])
def test_argument_errors_are_one_line(tmp_path, photo, capsys, extra):
    path, _ = photo
    argv = ["upsample", str(path), str(tmp_path / "o.png")] + (extra or [])
    if extra and extra[0] != "--scale":
        argv += ["-s", "2"]
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert info.value.code == 2 and err.count("\n") == 0, err
    assert err.startswith("pixmig upsample: error:") and "pixmig upsample --help" in err


def test_bad_pyopencl_ctx_is_a_usage_error(tmp_path, photo, capsys, monkeypatch):
    path, _ = photo
    monkeypatch.delenv("PIXMIG_DEVICE", raising=False)
    monkeypatch.setenv("PYOPENCL_CTX", "97")
    code, _, err = run(["upsample", path, tmp_path / "o.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, "PYOPENCL_CTX='97'")


@pytest.mark.parametrize("stop", ["SIGTERM", "SIGHUP"])
def test_a_stop_mid_write_leaves_nothing_behind(tmp_path, rng, stop):
    """`kill` or `timeout` while the output streams: exit 143, no temporary file.
    A closed terminal or a lost ssh session (SIGHUP) left the partial file: 129 now."""
    import signal
    import time

    stop = getattr(signal, stop)

    write_image(tmp_path / "in.png", rng.integers(0, 256, (96, 96, 3), dtype=np.uint8))
    proc = subprocess.Popen([sys.executable, "-m", "pixmig_cl", "upsample", "in.png", "out.png",
                             "-s", "8", "--tile", "1", "-q"], cwd=tmp_path,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".out.*")) and proc.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "finished before its output started: make the job longer"
    proc.send_signal(stop)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + stop, err
    assert ("pixmig: terminated" if stop == signal.SIGTERM else "pixmig: hung up") in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.png"]


def test_a_stop_while_kernels_run_never_crashes(tmp_path):
    """A README walkthrough: SIGTERM or Ctrl-C in a one-tile roundup crashed at
    exit (139) in half the stops, as unwinding freed buffers that running
    kernels wrote into.  The stop handler now ends the process at once, its
    unfinished output removed: 130 or 143 every time, nothing left behind."""
    import signal
    import time

    from skimage.data import astronaut

    write_image(tmp_path / "in.png", astronaut()[::4, ::4])   # about 2 s in all
    # After the imports, which a loaded runner makes slow: a SIGTERM before the
    # command's handler exists ends it as the signal's default does (-15).
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import pixmig_cl"], check=True,
                   env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    loaded = time.perf_counter() - start
    for after, sig in ((0.1, signal.SIGTERM), (0.3, signal.SIGINT), (0.5, signal.SIGTERM),
                       (0.7, signal.SIGINT), (0.2, signal.SIGTERM), (0.4, signal.SIGTERM)):
        delay = loaded + after
        proc = subprocess.Popen([sys.executable, "-m", "pixmig_cl", "upsample", "in.png",
                                 "out.png", "-s", "8", "-m", "roundup", "--mask", "36",
                                 "--passes", "3"], cwd=tmp_path, stderr=subprocess.PIPE,
                                text=True,
                                env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
        time.sleep(delay)
        assert proc.poll() is None, "finished before the signal: make the job longer"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        interrupted = sig == signal.SIGINT
        assert proc.returncode == (130 if interrupted else 143), (delay, err)
        assert err.strip().splitlines()[-1] == ("pixmig: interrupted" if interrupted
                                                else "pixmig: terminated"), err
        assert sorted(p.name for p in tmp_path.iterdir()) == ["in.png"]


@pytest.mark.parametrize("code, used, hard", [(130, True, True), (143, True, True),
                                             (143, False, False), (0, True, False),
                                             (2, True, False)])
def test_the_command_ends_at_once_after_a_stop(monkeypatch, code, used, hard):
    """After Ctrl-C or SIGTERM kernels may still run; an ordinary interpreter exit
    then freed memory under them (exit 134 or 139 in a README walkthrough), so
    `console_main` leaves with os._exit after a stop where kernels were made, and
    normally otherwise (a --jobs parent: multiprocessing then cleans up)."""
    from pixmig_cl import runtime

    exits = []
    monkeypatch.setattr(runtime, "_KERNELS_USED", used)
    monkeypatch.setattr(cli, "main", lambda argv=None: code)
    monkeypatch.setattr(cli.os, "_exit", lambda status: exits.append(("hard", status)))
    try:
        cli.console_main()
    except SystemExit as stop:
        exits.append(("normal", stop.code))
    assert exits[0] == ("hard" if hard else "normal", code)


def test_a_stop_during_pyopencls_import_ends_the_process(monkeypatch):
    """SIGTERM while pyopencl loaded: the raised `Terminated` went into its native
    module's set-up, which aborted ("Critical nanobind error").  It ends at once."""
    import signal
    import types

    from pixmig_cl import runtime

    monkeypatch.setattr(runtime, "_KERNELS_USED", False)
    loading = types.ModuleType("pyopencl._fake")
    loading.__spec__ = types.SimpleNamespace(_initializing=True)
    exits = []
    monkeypatch.setattr(cli.os, "_exit", lambda status: exits.append(status))
    monkeypatch.setitem(sys.modules, "pyopencl._fake", loading)
    cli._stop(signal.SIGTERM, None)
    assert exits == [143]
    monkeypatch.delitem(sys.modules, "pyopencl._fake")
    with pytest.raises(cli.Terminated):  # once loaded, it unwinds as before
        cli._stop(signal.SIGTERM, None)


def test_library_warnings_are_one_line(tmp_path, capsys):
    tiny = tmp_path / "tiny.png"
    write_image(tiny, np.zeros((5, 5, 3), np.uint8))
    code, _, err = run(["upsample", tiny, tmp_path / "o.png", "-s", "2", "-m", "roundup", "-q"],
                       capsys)
    assert code == 0
    assert err.strip().count("\n") == 0 and err.startswith("pixmig: warning: roundup: a 5x5")


def test_demo_checks_its_scale_before_writing(tmp_path, capsys):
    code, _, err = run(["demo", tmp_path / "d", "-s", "0"], capsys)
    _assert_usage_error(code, err, "--scale must be a whole number from 1 to 32")
    assert not (tmp_path / "d").exists()


def test_demo_checks_its_device_before_writing(tmp_path, capsys):
    """Review finding: a bad --device failed after the folder, its mark and
    input.png were written."""
    code, _, err = run(["demo", tmp_path / "d", "--device", "nosuchdevice"], capsys)
    _assert_usage_error(code, err, "no OpenCL device matches 'nosuchdevice'")
    assert not (tmp_path / "d").exists()


def test_every_option_of_every_command_says_what_it_does():
    """Review finding: --quiet of five commands had no help text."""
    for name, command in cli.build_parser().commands.choices.items():
        for action in command._actions:
            if action.option_strings:
                assert action.help, (name, action.option_strings)


def test_one_texture_is_refused_with_the_way_out(tmp_path, photo, capsys):
    path, _ = photo
    code, _, err = run(["enrich", path, tmp_path / "e.png", "--textures", "nosuch"], capsys)
    _assert_usage_error(code, err, "unknown texture 'nosuch'")
    code, _, err = run(["enrich", path, tmp_path / "e.png", "--textures", "paper"], capsys)
    _assert_usage_error(code, err, "at least 2 textures", "give it twice")


def test_enrich_options_without_enrich_are_refused(tmp_path, photo, capsys):
    path, _ = photo
    code, _, err = run(["upsample", path, tmp_path / "o.png", "-s", "2", "--strength", "3"],
                       capsys)
    _assert_usage_error(code, err, "--strength and --enrich-seed apply to --enrich only")


def test_main_from_another_thread_leaves_process_state_alone(tmp_path, photo):
    import signal
    import threading
    import warnings

    path, _ = photo
    before = (warnings.showwarning, signal.getsignal(signal.SIGTERM))
    codes = []
    worker = threading.Thread(target=lambda: codes.append(cli.main(
        ["upsample", str(path), str(tmp_path / "t.png"), "-s", "2", "-q"])))
    worker.start()
    worker.join()
    assert codes == [0]
    assert (warnings.showwarning, signal.getsignal(signal.SIGTERM)) == before


def test_compare_takes_out_as_argument_or_option(tmp_path, photo, capsys):
    path, _ = photo
    assert run(["compare", path, tmp_path / "a.png", "-s", "2", "-q"], capsys)[0] == 0
    assert run(["compare", path, "-o", tmp_path / "b.png", "-s", "2", "-q"], capsys)[0] == 0
    assert read_image(tmp_path / "a.png").shape == read_image(tmp_path / "b.png").shape
    code, _, err = run(["compare", path, tmp_path / "c.png", "-o", tmp_path / "d.png", "-s",
                        "2"], capsys)
    _assert_usage_error(code, err, "give the sheet's file once")


def test_bad_values_are_named_by_their_option(tmp_path, photo, capsys):
    path, _ = photo
    code, _, err = run(["warp", path, tmp_path / "o.png", "--alpha", "3"], capsys)
    _assert_usage_error(code, err, "--alpha must be a finite number from 0 to 1")


def test_recursive_batch_mirrors_the_folders(tmp_path, rng, capsys):
    shots = tmp_path / "shots"
    for name in ("a.png", "trip/b.png", "trip/day2/c.tif", "trip/.cache/d.png", ".e.png"):
        (shots / name).parent.mkdir(parents=True, exist_ok=True)
        write_image(shots / name, rng.integers(0, 256, (4, 5, 3), dtype=np.uint8))
    (shots / "trip" / "notes.txt").write_text("not an image")
    out = shots / "big"  # inside the input folder: never taken as input
    code, _, err = run(["upsample", shots, "-o", out, "-s", "2", "-r", "-q"], capsys)
    assert code == 0 and "3 written, 0 skipped, 0 failed" in err, err
    made = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert made == ["a.png", "trip/b.png", "trip/day2/c.tif"]
    assert read_image(out / "trip" / "day2" / "c.tif").shape == (8, 10, 3)
    # Run again: everything is there (the outputs are not inputs), nothing is redone.
    code, _, err = run(["upsample", shots, "-o", out, "-s", "2", "-r", "-q"], capsys)
    assert code == 0 and "0 written, 3 skipped" in err, err
    # Without -r only the top level; hidden files never.
    code, _, err = run(["upsample", shots, "-o", tmp_path / "flat", "-s", "2", "-q"], capsys)
    assert code == 0 and sorted(p.name for p in (tmp_path / "flat").iterdir()) == ["a.png"]


def _start_batch(tmp_path, rng, jobs=2, files=4, quiet=True, nohup=False):
    import signal
    import time

    src = tmp_path / "src"
    src.mkdir()
    for k in range(files):
        write_image(src / f"p{k}.png", rng.integers(0, 256, (64, 64, 3), dtype=np.uint8))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "pixmig_cl", "upsample", str(src), "-o",
                             str(out), "-s", "8", "--tile", "1", "--jobs", str(jobs)]
                            + ["-q"] * quiet,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])},
                            preexec_fn=(lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
                            if nohup else None)
    deadline = time.monotonic() + 90
    while not list(out.glob(".p*")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the batch ended before a file started: make it longer"
    return proc, out


@pytest.mark.parametrize("group, stop, files", [(True, "SIGTERM", 4), (False, "SIGTERM", 4),
                                                (False, "SIGTERM", 3), (True, "SIGHUP", 4)])
def test_stopping_a_parallel_batch(tmp_path, rng, group, stop, files):
    """SIGTERM to the process group (Ctrl-C, `timeout`) stops the workers too; to the
    main process alone, the running files finish whole and the queued ones are
    skipped.  Either way: exit 143, no temporary file, no worker left behind.  A
    closed terminal (SIGHUP to the group) left partial files: now as SIGTERM, 129.
    With 3 files for 2 workers the third sat in a worker's queue, could not be
    cancelled and came back "not started": the batch exited 0 without it."""
    import signal

    stop = getattr(signal, stop)
    proc, out = _start_batch(tmp_path, rng, quiet=False, files=files)
    if group:
        os.killpg(proc.pid, stop)
    else:
        proc.send_signal(stop)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 128 + stop, err
    assert err.strip().splitlines()[-1] == ("pixmig: terminated" if stop == signal.SIGTERM
                                            else "pixmig: hung up")
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.startswith(".")], names
    for name in names:  # whatever was written is whole
        assert read_image(out / name).shape == (512, 512, 3)
    assert len(names) <= (0 if group else 2), (names, err)
    for name in names:  # and said so: the files running at the signal ended whole
        assert f"wrote {out / name}" in err, (name, err)
    assert _session_gone(proc.pid) == ""  # workers and the resource tracker follow it
    _assert_stop_line_names_the_rest(err, out, names, files=files)


def test_nohup_keeps_a_parallel_batch_going(tmp_path, rng):
    """Under nohup (SIGHUP ignored) a hangup must not stop the batch: the --jobs
    parent once took SIGHUP over anyway and ended with a file missing, exit 0."""
    import signal

    proc, out = _start_batch(tmp_path, rng, quiet=False, files=2, nohup=True)
    os.killpg(proc.pid, signal.SIGHUP)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err
    assert "2 written, 0 skipped, 0 failed" in err, err
    assert sorted(p.name for p in out.iterdir()) == ["p0.png", "p1.png"]


def _assert_stop_line_names_the_rest(err, out, written, files):
    """The batch's last words before "terminated": what was written, and every input
    that was not, so the user knows what to redo."""
    lines = [line for line in err.splitlines() if line.startswith("pixmig: stopped: ")]
    assert len(lines) == 1, err
    not_done = [f"p{k}.png" for k in range(files) if f"p{k}.png" not in written]
    assert lines[0].startswith(f"pixmig: stopped: {len(written)} written, "
                               f"{len(not_done)} not done: "), lines[0]
    named = lines[0].split(" not done: ")[1].split(";")[0].split(", ")
    assert [Path(n).name for n in named] == not_done, (lines[0], not_done)
    assert "the same command again does them" in lines[0]
    assert "not started" not in err, err


def test_stopping_a_batch_file_by_file_names_the_files_not_done(tmp_path, rng):
    """Ctrl-C in a --jobs 1 batch: the file in work leaves no trace, and one line says
    which files are left."""
    import signal

    proc, out = _start_batch(tmp_path, rng, jobs=1, files=3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "pixmig: interrupted", err
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.startswith(".")], names
    _assert_stop_line_names_the_rest(err, out, names, files=3)


def test_the_stop_line_shortens_a_long_list():
    from pixmig_cl.cli import _stopped_batch_line

    line = _stopped_batch_line(3, [f"f{k}.png" for k in range(25)], overwrite=True)
    assert line == ("pixmig: stopped: 3 written, 25 not done: "
                    + ", ".join(f"f{k}.png" for k in range(20)) + " and 5 more")
    assert _stopped_batch_line(2, [], overwrite=False) == "pixmig: stopped: 2 written, 0 not done"


def test_batch_refuses_writing_over_its_inputs_and_dedupes(tmp_path, rng, capsys):
    folder = tmp_path / "in"
    (folder / "sub").mkdir(parents=True)
    write_image(folder / "a.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    write_image(folder / "sub" / "b.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    code, _, err = run(["upsample", folder / "a.png", "-o", folder, "-s", "2"], capsys)
    _assert_usage_error(code, err, "would be the input itself")
    # b.png is found through both folders: done once.
    out = tmp_path / "out"
    code, _, err = run(["upsample", folder, folder / "sub", "-o", out, "-s", "2", "-r", "-q"],
                       capsys)
    assert code == 0 and "2 written, 0 skipped, 0 failed" in err, err


@pytest.mark.parametrize("flag", [["-r"], ["--jobs", "2"], ["--overwrite"]])
def test_batch_flags_with_in_out_are_refused(tmp_path, photo, capsys, flag):
    path, _ = photo
    code, _, err = run(["upsample", path, tmp_path / "o.png", "-s", "2"] + flag, capsys)
    _assert_usage_error(code, err, "apply to batches (-o DIR)")


def test_pocl_does_not_take_over_sigterm():
    """PoCL's own SIGTERM handler (SA_RESETHAND) made a second SIGTERM fatal."""
    code = ("import os, signal, time, numpy as np, pixmig_cl\n"
            "hits = []\n"
            "signal.signal(signal.SIGTERM, lambda *a: hits.append(1))\n"
            "pixmig_cl.upsample(np.zeros((4, 4), np.uint8), 2)\n"
            "for _ in range(3):\n"
            "    os.kill(os.getpid(), signal.SIGTERM); time.sleep(0.05)\n"
            "print(len(hits))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    assert proc.returncode == 0 and proc.stdout.strip() == "3", (proc.returncode, proc.stderr)


def test_pocl_does_not_take_over_an_ignored_sigint():
    """`pixmig ... &` in a script ignores SIGINT; PoCL's own handler replaced that, so a
    SIGINT then broke a kernel build ("1 error generated.") instead of being ignored."""
    code = ("import ctypes, signal, numpy as np\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "import pixmig_cl\n"
            "pixmig_cl.upsample(np.zeros((4, 4), np.uint8), 2)\n"
            "action = ctypes.create_string_buffer(256)\n"
            "ctypes.CDLL(None).sigaction(signal.SIGINT, None, action)\n"
            "print(int.from_bytes(action.raw[:8], 'little'))\n")  # sa_handler comes first
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    import signal

    assert proc.returncode == 0 and proc.stdout.strip() == str(int(signal.SIG_IGN)), proc.stderr


def _session_gone(pid, seconds=60):  # generous: a loaded machine is slow to reap
    import time

    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        left = subprocess.run(["pgrep", "-a", "-s", str(pid)], capture_output=True,
                              text=True).stdout.strip()
        if not left:
            return ""
        time.sleep(0.1)
    return left


def test_killed_batch_leaves_no_worker_and_no_temporary(tmp_path, rng):
    """SIGKILL of `pixmig` itself: its workers follow it (PR_SET_PDEATHSIG) and remove
    their temporary files."""
    proc, out = _start_batch(tmp_path, rng)
    proc.kill()
    proc.communicate(timeout=60)
    assert _session_gone(proc.pid) == ""
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]


def test_a_dead_worker_fails_only_what_it_lost(tmp_path, rng):
    """A worker killed mid-file (out of memory, say): the batch ends with a true summary,
    no temporary file, and every file it reports written is whole."""
    import re
    import signal

    proc, out = _start_batch(tmp_path, rng)
    workers = subprocess.run(["pgrep", "-P", str(proc.pid), "-f", "spawn_main"],
                             capture_output=True, text=True).stdout.split()
    assert workers, "no worker process found"
    os.kill(int(workers[0]), signal.SIGKILL)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 2, err
    written, failed = map(int, re.search(r"(\d+) written, 0 skipped, (\d+) failed", err).groups())
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.startswith(".")], names
    assert written + failed == 4 and failed >= 1 and len(names) == written, (names, err)
    for name in names:
        assert read_image(out / name).shape == (512, 512, 3)
    # Told alike and in input order: which file the dead worker held is not known.
    lost = re.findall(r"(\S+): not done: a worker process died \(\w+\), which stops a --jobs "
                      r"batch", err)
    assert len(lost) == failed and lost == sorted(lost), err
    assert _session_gone(proc.pid) == ""


def test_a_bad_value_in_a_batch_is_one_error(tmp_path, rng, capsys):
    for name in ("a.png", "b.png", "c.png"):
        write_image(tmp_path / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    code, _, err = run(["upsample", tmp_path, "-o", tmp_path / "out", "-s", "2", "-m", "roundup",
                        "--mask", "0"], capsys)
    _assert_usage_error(code, err, "--mask must be a whole number from 1 to")


def test_depth_conversion_keeps_transparent_pixels_colourless(tmp_path, capsys):
    image = np.zeros((6, 6, 4), np.uint16)
    image[..., :3] = 40000
    image[..., 3] = np.where(np.arange(6) < 3, 100, 65535)[None, :]  # 100 rounds to 0 in 8 bits
    src = tmp_path / "in.png"
    write_image(src, image)
    code, _, err = run(["upsample", src, tmp_path / "o.png", "-s", "2", "--depth", "8", "-q"],
                       capsys)
    assert code == 0, err
    result = read_image(tmp_path / "o.png")
    assert result.dtype == np.uint8 and (result[..., 3] == 0).any()
    assert result[result[..., 3] == 0][:, :3].max() == 0


def test_option_names_with_a_note_in_brackets(tmp_path, photo, capsys):
    path, _ = photo
    code, _, err = run(["upsample", path, tmp_path / "o.png", "-s", "2", "--tile", "0"], capsys)
    _assert_usage_error(code, err, "--tile (input pixels) must be a whole number >= 1")


def test_a_signal_once_every_file_is_done_stops_nothing(tmp_path, rng, capsys, monkeypatch):
    """Ctrl-C while the --jobs pool shuts down, after the last file was written: the
    batch ends as done, with its summary, not as stopped."""
    import concurrent.futures
    import signal

    for name in ("a.png", "b.png"):
        write_image(tmp_path / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    real_shutdown = concurrent.futures.ProcessPoolExecutor.shutdown

    def interrupted_shutdown(self, *args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # caught by the batch's flag-only handler
        return real_shutdown(self, *args, **kwargs)

    monkeypatch.setattr(concurrent.futures.ProcessPoolExecutor, "shutdown", interrupted_shutdown)
    code, _, err = run(["upsample", tmp_path / "a.png", tmp_path / "b.png", "-o",
                        tmp_path / "out", "-s", "2", "--jobs", "2", "-q"], capsys)
    assert code == 0 and "2 written, 0 skipped, 0 failed" in err, (code, err)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.png", "b.png"]


@pytest.mark.parametrize("option, message", [
    (["--enrich-seed", "-1"], "--enrich-seed must be an integer between 0 and 2**32 - 1"),
    (["--strength", "-2"], "--strength must be a finite number >= 0"),
    (["--enrich", "noise,nosuch"], "unknown texture 'nosuch'"),
])
def test_bad_enrichment_values_are_one_error_named_by_option(tmp_path, rng, capsys, option,
                                                             message):
    for name in ("a.png", "b.png"):
        write_image(tmp_path / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    if option[0] != "--enrich":
        option = ["--enrich", "noise,canvas"] + option
    code, _, err = run(["upsample", tmp_path, "-o", tmp_path / "out", "-s", "2", "-m", "roundup"]
                       + option, capsys)
    _assert_usage_error(code, err, message)
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_dead_workers_temporaries_are_found_whatever_the_name(tmp_path):
    from pixmig_cl.cli import _remove_temporaries

    for name in (".img[1].pixmig-abcd1234.png", ".img1.pixmig-abcd1234.png",
                 ".a*b.pixmig-abcd1234.tif", ".img[1].20240101.png"):
        (tmp_path / name).write_bytes(b"partial")
    _remove_temporaries(tmp_path / "img[1].png")
    _remove_temporaries(tmp_path / "a*b.tif")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".img1.pixmig-abcd1234.png",
                                                          ".img[1].20240101.png"]


def test_names_near_the_file_systems_limit_are_written(tmp_path, rng, capsys, monkeypatch):
    """A 250-byte name the file system takes: its temporary name was 10 bytes
    longer and failed after all the work; one too long is refused before it."""
    import pixmig_cl.imagefile as imagefile

    source = tmp_path / "in.png"
    write_image(source, rng.integers(0, 256, (4, 5, 3), dtype=np.uint8))
    long_name = tmp_path / ("y" * 246 + ".png")
    assert run(["upsample", source, long_name, "-s", "2", "-m", "bicubic"], capsys)[0] == 0
    assert read_image(long_name).shape == (8, 10, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["in.png", long_name.name])
    # A worker killed mid-write leaves a temporary of the cut prefix: it is found.
    leftover = tmp_path / (imagefile._temporary_prefix(long_name) + "abcd1234.png")
    assert len(leftover.name.encode()) <= 255
    leftover.write_bytes(b"partial")
    assert imagefile.leftover_temporaries(long_name) == [leftover]
    calls = []
    monkeypatch.setattr("pixmig_cl.cli._cmd_upsample", lambda *a: calls.append(a))
    code, _, err = run(["upsample", source, tmp_path / ("z" * 252 + ".png"), "-s", "2"], capsys)
    assert code == 2 and "the file name is 256 bytes" in err and "give a shorter name" in err
    assert len(err.strip().splitlines()) == 1 and not calls


@pytest.mark.parametrize("command", [["watercolor"], ["enrich"], ["segments"]])
@pytest.mark.parametrize("shape, suffix, side", [((2, 17000, 3), ".webp", 16383),
                                                 ((1, 66000, 3), ".jpg", 65500)])
def test_every_command_refuses_a_format_too_small_before_any_work(tmp_path, rng, capsys,
                                                                  monkeypatch, command,
                                                                  shape, suffix, side):
    """watercolor, enrich and segments ran, then failed in the encoder with its own words."""
    source = tmp_path / "wide.png"
    write_image(source, rng.integers(0, 256, shape, dtype=np.uint8))
    monkeypatch.setattr("pixmig_cl.imagefile.read_image", lambda *a, **k: pytest.fail("read"))
    code, _, err = run([*command, source, tmp_path / f"out{suffix}"], capsys)
    assert code == 2 and f"stores at most {side} pixels a side; write TIFF or PNG" in err, err
    assert len(err.strip().splitlines()) == 1 and "smaller scale" not in err
    assert not (tmp_path / f"out{suffix}").exists()


def test_write_image_refuses_a_side_the_format_cannot_hold(tmp_path):
    from pixmig_cl.imagefile import ImageFileError

    with pytest.raises(ImageFileError, match=r"17000x2, but WebP stores at most 16383"):
        write_image(tmp_path / "wide.webp", np.zeros((2, 17000, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []


def test_an_output_folder_inside_the_inputs_keeps_its_images(tmp_path, rng, capsys):
    """`upsample ph -r -o ph/sub` once skipped the original ph/sub/a.png as a result
    already there without a word, and with --overwrite replaced it."""
    (tmp_path / "ph" / "sub").mkdir(parents=True)
    for name in ("a.png", "sub/a.png", "sub/b.png"):
        write_image(tmp_path / "ph" / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    original = (tmp_path / "ph" / "sub" / "a.png").read_bytes()
    base = ["upsample", tmp_path / "ph", "-r", "-o", tmp_path / "ph" / "sub", "-s", "2",
            "-m", "bicubic"]
    code, _, err = run(base + ["--overwrite"], capsys)
    _assert_usage_error(code, err, "--overwrite would replace 1 of them", "sub/a.png")
    assert "choose an output folder outside" in err
    code, _, err = run(base, capsys)
    assert "the 2 images in it are not read as inputs" in err, err
    # Not skipped as a result already there either: it is not one (4x4, not 8x8).
    assert code == 2 and "sub/a.png is already there at 4x4, not 8x8" in err, err
    assert (tmp_path / "ph" / "sub" / "a.png").read_bytes() == original
    # A re-run whose results replace none of the folder's images may overwrite.
    (tmp_path / "ph" / "sub" / "a.png").rename(tmp_path / "ph" / "sub" / "c.png")
    code, _, err = run(base + ["--overwrite"], capsys)
    assert code == 0 and "1 written" in err, err
    code, _, err = run(base + ["--overwrite"], capsys)  # now a.png there is a result
    _assert_usage_error(code, err, "--overwrite would replace 1 of them")
    # An output folder outside the inputs, or one without images, says nothing.
    code, _, err = run(["upsample", tmp_path / "ph", "-r", "-o", tmp_path / "out", "-s", "2",
                        "-m", "bicubic", "--overwrite"], capsys)
    assert code == 0 and "not read as inputs" not in err


def test_a_name_with_undecodable_bytes_is_written(tmp_path, rng, capsys):
    """Linux hands such a name over with surrogates; counting its bytes as UTF-8 raised."""
    import pixmig_cl.imagefile as imagefile

    source = tmp_path / "in.png"
    write_image(source, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    out = tmp_path / os.fsdecode(b"caf\xe9.png")
    # -q: capsys's stream, unlike sys.stderr, cannot print the surrogates
    assert run(["upsample", source, out, "-s", "2", "-m", "bicubic", "-q"], capsys)[0] == 0
    assert read_image(out).shape == (8, 8, 3)
    assert imagefile.leftover_temporaries(out) == []
    long_out = tmp_path / os.fsdecode(b"\xe9" * 250 + b".png")  # 254 bytes
    assert run(["upsample", source, long_out, "-s", "2", "-m", "bicubic", "-q"],
               capsys)[0] == 0
    assert len(os.fsencode(imagefile._temporary_prefix(long_out))) + 8 + 4 <= 255
    assert imagefile._temporary_prefix(long_out).endswith(".pixmig-")


def test_scale_one_commands_check_only_the_formats_sides(tmp_path, monkeypatch):
    """watercolor, enrich and segments have no --max-output-pixels: the output limit,
    meant for upsampling, must not refuse them (their --max-pixels covers the input)."""
    monkeypatch.setattr("pixmig_cl.imagefile.image_size", lambda path: (50000, 50000))
    cli._check_output_size("in.png", tmp_path / "out.png", 1, limit=0)
    cli._check_output_size("in.png", tmp_path / "out.png", 1, labels=["a", "b"], columns=2,
                           limit=0)
    with pytest.raises(ValueError, match="over the limit"):
        cli._check_output_size("in.png", tmp_path / "out.png", 1)
    with pytest.raises(ValueError, match="WebP stores at most 16383"):
        cli._check_output_size("in.png", tmp_path / "out.webp", 1, limit=0)


def test_messages_blame_the_right_path(tmp_path, rng, capsys):
    """A batch's x.gif is the input's fault, not DIR/x.gif's; a folder as IN points
    at -o; OUT ending in / names a folder, not a file type."""
    source = tmp_path / "in.png"
    write_image(source, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    (tmp_path / "anim.gif").write_bytes(b"GIF89a")
    code, _, err = run(["upsample", tmp_path / "anim.gif", source, "-o", tmp_path / "out",
                        "-s", "2", "-m", "bicubic"], capsys)
    assert code == 2 and f"{tmp_path / 'anim.gif'}: unsupported file type '.gif'" in err, err
    assert "1 written" in err
    code, _, err = run(["upsample", tmp_path, tmp_path / "x.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, "is a folder; to upsample the images in it", "-o DIR")
    code, _, err = run(["upsample", source, f"{tmp_path / 'newdir'}/", "-s", "2"], capsys)
    _assert_usage_error(code, err, "names a folder that does not exist", "result.png")


def test_an_output_folder_that_cannot_be_made_fails_the_batch_clearly(tmp_path, rng, capsys,
                                                                  monkeypatch):
    import errno

    source = tmp_path / "in.png"
    write_image(source, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))

    def refused(self, *args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", str(self))

    monkeypatch.setattr(Path, "mkdir", refused)
    code, _, err = run(["upsample", source, "-o", tmp_path / "ro" / "sub", "-s", "2"], capsys)
    _assert_usage_error(code, err, f"-o {tmp_path / 'ro' / 'sub'}: cannot create this folder "
                                   "(Read-only file system)")


def test_a_subfolder_that_cannot_be_made_fails_its_files_only(tmp_path, rng, capsys):
    """-r into DIR where a file already has a subfolder's name: that file fails, the
    rest of the batch goes on."""
    (tmp_path / "in" / "sub").mkdir(parents=True)
    for name in ("a.png", "sub/b.png"):
        write_image(tmp_path / "in" / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "sub").write_bytes(b"not a folder")
    code, _, err = run(["upsample", tmp_path / "in", "-r", "-o", tmp_path / "out", "-s", "2",
                        "-m", "bicubic"], capsys)
    assert code == 2 and "cannot create folder" in err and "1 written" in err, err
    assert (tmp_path / "out" / "a.png").is_file()


@pytest.mark.parametrize("command", [["upsample", "-s", "2"], ["warp", "--seed", "1"],
                                     ["watercolor"], ["enrich"]])
def test_opaque_alpha_is_dropped_for_jpeg_and_real_alpha_refused_first(tmp_path, rng, capsys,
                                                                        monkeypatch, command):
    image = rng.integers(0, 256, (20, 24, 4), dtype=np.uint8)
    image[..., 3] = 255
    write_image(tmp_path / "opaque.png", image)
    code, _, err = run([command[0], tmp_path / "opaque.png", tmp_path / "o.jpg", "-q",
                        *command[1:]], capsys)
    assert code == 0 and "its alpha is fully opaque, so it is dropped" in err, err
    assert read_image(tmp_path / "o.jpg").shape[2] == 3
    image[3, 4, 3] = 254
    write_image(tmp_path / "alpha.png", image)
    import importlib

    for module, name in (("tiling", "TiledUpsample"), ("warping", "warp"),
                         ("painterly", "watercolor"), ("enrichment", "enrich")):
        monkeypatch.setattr(importlib.import_module(f"pixmig_cl.{module}"), name,
                            lambda *a, **k: pytest.fail("work"))
    code, _, err = run([command[0], tmp_path / "alpha.png", tmp_path / "a.jpg", *command[1:]],
                       capsys)
    _assert_usage_error(code, err, "JPEG cannot store alpha")


def test_clipped_float_samples_are_named(tmp_path, capsys):
    """An HDR float TIFF written as PNG, or with --depth 8, loses its highlights: say so."""
    image = np.full((4, 5, 3), 0.5, np.float32)
    image[0, 0] = 3.0
    source = tmp_path / "hdr.tif"
    write_image(source, image)
    for out, extra in (("a.png", []), ("b.tif", ["--depth", "8"])):
        code, _, err = run(["upsample", source, tmp_path / out, "-s", "2", "-m", "nearest",
                            *extra], capsys)
        assert code == 0 and err.count("float samples beyond 0-1 will be clipped") == 1, err
    code, _, err = run(["upsample", source, tmp_path / "c.tif", "-s", "2", "-m", "nearest"],
                       capsys)
    assert code == 0 and "be clipped" not in err and read_image(tmp_path / "c.tif").max() == 3.0
    # A 0-1 input whose bicubic result rings past 0 and 1 is not an HDR picture.
    step = np.zeros((6, 8, 1), np.float32)
    step[:, 4:] = 1.0
    write_image(tmp_path / "step.tif", step)
    code, _, err = run(["upsample", tmp_path / "step.tif", tmp_path / "d.png", "-s", "2",
                        "-m", "bicubic"], capsys)
    assert code == 0 and "be clipped" not in err, err


def test_a_folder_inside_the_output_folder_is_read(tmp_path, rng, capsys, monkeypatch):
    """`pixmig upsample small -o .` once found "no image files in small"."""
    (tmp_path / "small").mkdir()
    for name in ("a.png", "b.png"):
        write_image(tmp_path / "small" / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["upsample", "small", "-o", ".", "-s", "2", "-q"], capsys)
    assert code == 0 and "2 written" in err, err
    # The output folder inside a folder walked is still left out.
    code, _, err = run(["upsample", ".", "-o", "out", "-s", "2", "-r", "-q"], capsys)
    assert code == 0 and "4 written" in err, err
    code, _, err = run(["upsample", ".", "-o", "out", "-s", "2", "-r", "-q"], capsys)
    assert code == 0 and "0 written, 4 skipped" in err, err


def test_a_missing_input_in_a_batch_is_named_as_missing(tmp_path, capsys):
    code, _, err = run(["upsample", tmp_path / "shot", "-o", tmp_path / "out", "-s", "2"], capsys)
    assert code == 2 and f"{tmp_path / 'shot'}: no such file or folder" in err, err


def test_quiet_warp_still_prints_a_fresh_seed(tmp_path, rng, capsys):
    src = tmp_path / "in.png"
    # Smooth, so that the watercolor filter erases nothing and has nothing to warn about.
    ramp = np.linspace(0, 1, 24)
    write_image(src, np.rint(255 * np.dstack([np.outer(ramp, ramp), np.tile(ramp, (24, 1)),
                                              rng.uniform(0.4, 0.6) * np.ones((24, 24))]))
                .astype(np.uint8))
    code, _, err = run(["warp", src, tmp_path / "a.png", "-q", "--iterations", "2",
                        "--segment-size", "8"], capsys)
    assert code == 0
    seed = int(re.search(r"--seed (\d+)$", err.strip()).group(1))
    code, _, err = run(["warp", src, tmp_path / "b.png", "-q", "--iterations", "2",
                        "--segment-size", "8", "--seed", str(seed)], capsys)
    assert code == 0 and err == ""  # a seed given is known: quiet is quiet
    assert np.array_equal(read_image(tmp_path / "a.png"), read_image(tmp_path / "b.png"))


def test_devices_lists_even_when_the_environment_names_none(capsys, monkeypatch):
    """`pixmig devices` is what the error suggests: it must not fail the same way."""
    monkeypatch.setenv("PIXMIG_DEVICE", "no-such-device")
    code, out, err = run(["devices"], capsys)
    # The list, to fix it from; then the one-line error and exit 2, as everywhere.
    assert code == 2 and "0: [" in out and "*" not in out.split("(* =")[0], out
    assert err.startswith("pixmig: error: PIXMIG_DEVICE='no-such-device'"), err
    assert len(err.strip().splitlines()) == 1


def test_batch_warnings_name_their_file_and_a_folder_in_the_way_fails(tmp_path, rng, capsys):
    for name in ("a.jpg", "b.png"):
        write_image(tmp_path / name, rng.integers(0, 256, (8, 8, 3), dtype=np.uint8))
    out = tmp_path / "out"
    (out / "b.png").mkdir(parents=True)  # not a result: must not count as skipped
    code, _, err = run(["upsample", tmp_path / "a.jpg", tmp_path / "b.png", "-o", out, "-s", "2",
                        "--depth", "16", "-q"], capsys)
    assert code == 2, err
    warning = [line for line in err.splitlines() if line.startswith("pixmig: warning:")]
    assert warning and warning[0].startswith(f"pixmig: warning: {out / 'a.jpg'}: "), err
    assert f"its output {out / 'b.png'} is a folder" in err
    assert "1 written, 0 skipped, 1 failed" in err, err


def test_demo_into_a_file_is_one_clear_error(tmp_path, capsys):
    target = tmp_path / "afile"
    target.write_text("x")
    code, _, err = run(["demo", target], capsys)
    _assert_usage_error(code, err, "is a file; the demo writes its pictures into a folder")


def test_a_broken_link_is_named_as_one(tmp_path, capsys):
    link = tmp_path / "broken.png"
    link.symlink_to(tmp_path / "gone.png")
    code, _, err = run(["upsample", link, tmp_path / "o.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, "broken symbolic link")


def test_an_output_that_is_a_pipe_is_refused(tmp_path, rng, capsys):
    """Review finding: a FIFO named out.png was replaced by a regular file."""
    source = write_image(tmp_path / "in.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    fifo = tmp_path / "out.png"
    os.mkfifo(fifo)
    code, _, err = run(["upsample", source, fifo, "-s", "2"], capsys)
    _assert_usage_error(code, err, "is not a regular file")
    assert fifo.is_fifo()


def test_an_output_link_to_another_format_is_refused(tmp_path, rng, capsys):
    """Review finding: out.jpg -> kept.png wrote JPEG bytes into kept.png."""
    source = write_image(tmp_path / "in.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    kept = write_image(tmp_path / "kept.png", np.zeros((2, 2), np.uint8))
    before = kept.read_bytes()
    link = tmp_path / "out.jpg"
    link.symlink_to(kept)
    code, _, err = run(["upsample", source, link, "-s", "2"], capsys)
    _assert_usage_error(code, err, "is a link to")
    assert "a PNG name, and JPEG would be written into it" in err
    assert kept.read_bytes() == before
    same = tmp_path / "same.png"  # a link of the same format is written through
    same.symlink_to(kept)
    assert run(["upsample", source, same, "-s", "2", "-q"], capsys)[0] == 0
    assert read_image(kept).shape == (8, 8, 3) and same.is_symlink()


def test_a_bad_scale_in_a_batch_is_one_error_named_by_option(tmp_path, rng, capsys):
    for name in ("a.png", "b.png"):
        write_image(tmp_path / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    code, _, err = run(["upsample", tmp_path, "-o", tmp_path / "out", "-s", "0"], capsys)
    _assert_usage_error(code, err, "--scale must be a whole number from 1 to 32, got 0")


def test_a_sheet_too_wide_for_its_format_suggests_fewer_variations(tmp_path, capsys):
    src = tmp_path / "strip.png"
    write_image(src, np.zeros((10, 3000, 3), np.uint8))
    code, _, err = run(["warp", src, tmp_path / "sheet.webp", "--variations", "64"], capsys)
    _assert_usage_error(code, err, "WebP stores at most 16383 pixels a side",
                        "fewer --variations make it smaller")


def _line_drawing(size=96):
    """Black 1-2 px lines on white: what the watercolor filter erases."""
    drawing = np.full((size, size), 255, np.uint8)
    for k in range(6, size, 12):
        drawing[k, :] = 0
        drawing[:, k:k + 2] = 0
    return drawing


@pytest.mark.filterwarnings("default::UserWarning")
def test_warp_warns_when_its_watercolor_erases_line_art(tmp_path, capsys):
    src = tmp_path / "drawing.png"
    write_image(src, _line_drawing())
    code, _, err = run(["warp", src, tmp_path / "a.png", "--seed", "1", "--iterations", "2",
                        "-q"], capsys)
    assert code == 0
    assert ("pixmig: warning: warp: the size-5 watercolor filter erased thin features" in err
            and "a smaller watercolor size, or style none, keeps them" in err), err
    # The advice works: a 1 px disc keeps the lines, and nothing is said.
    code, _, err = run(["warp", src, tmp_path / "b.png", "--seed", "1", "--iterations", "2",
                        "-q", "--watercolor-size", "1"], capsys)
    assert code == 0 and err == "", err
    assert (read_image(tmp_path / "b.png") < 128).mean() > 0.1  # the lines are still there
    code, _, err = run(["warp", src, tmp_path / "v.png", "--seed", "1", "--iterations", "2",
                        "-q", "--variations", "3", "--segment-size", "20"], capsys)
    assert code == 0 and err.count("erased thin features") == 1, err  # not once per seed
    code, _, err = run(["warp", src, tmp_path / "c.png", "--watercolor-size", "0"], capsys)
    _assert_usage_error(code, err, "--watercolor-size must be")


@pytest.mark.filterwarnings("default::UserWarning")
def test_watercolor_command_warns_when_it_erases_line_art(tmp_path, capsys):
    src = tmp_path / "drawing.png"
    write_image(src, _line_drawing())
    code, _, err = run(["watercolor", src, tmp_path / "a.png", "-q"], capsys)
    assert code == 0 and "watercolor: the size-5 filter erased thin features" in err, err
    assert "a smaller size keeps them" in err


def test_demo_writes_its_pictures_and_quiet_is_quiet(tmp_path, capsys):
    out = tmp_path / "demo"
    code, stdout, err = run(["demo", out, "-s", "2", "-q"], capsys)
    assert code == 0 and stdout == "" and err == "", (stdout, err)
    small = read_image(out / "input.png")
    assert small.shape == (100, 75, 3)
    for name in ("migrate-2x.png", "bicubic-2x.png"):
        assert read_image(out / name).shape == (200, 150, 3)
    assert read_image(out / "side-by-side.png").shape == (200, 2 * 150 + 8, 3)
    assert read_image(out / "warp-before-after.png").ndim == 3
    code, stdout, err = run(["demo", out, "-s", "2"], capsys)
    assert code == 0 and stdout == "" and "upsampled a 75x100 photo 2x" in err, err


def test_warp_unbuckle_reaches_the_api(tmp_path, rng, capsys):
    import pixmig_cl

    image = (np.kron(rng.integers(0, 256, (6, 8, 3)), np.ones((8, 8, 1)))
             + rng.integers(0, 20, (48, 64, 3))).astype(np.uint8)
    src = tmp_path / "in.png"
    write_image(src, image)
    for rounds in ("0", "3"):
        code, _, err = run(["warp", src, tmp_path / f"u{rounds}.png", "--seed", "5", "-q",
                            "--segment-size", "12", "--style", "none", "--unbuckle", rounds],
                           capsys)
        assert code == 0, err
        want = pixmig_cl.warp(image, seed=5, segment_size=12, style="none",
                              unbuckle=int(rounds))
        assert np.array_equal(read_image(tmp_path / f"u{rounds}.png"), want)
    assert not np.array_equal(read_image(tmp_path / "u0.png"), read_image(tmp_path / "u3.png"))


@pytest.mark.parametrize("command, scale", [("warp", 4), ("warp", 1), ("segments", 1)])
def test_a_warp_too_large_is_refused_before_any_work(tmp_path, rng, capsys, monkeypatch,
                                                     command, scale):
    """Refused from the header, before upsampling (--scale) or segmenting: at scale 1
    the CLI segmented the whole picture first, 52 s on a 10000 x 8000 photo."""
    import importlib

    from pixmig_cl import cli, tiling

    upsample_module = importlib.import_module("pixmig_cl.upsample")  # not the function
    src = tmp_path / "in.png"
    write_image(src, rng.integers(0, 256, (30, 40, 3), dtype=np.uint8))
    # At 4x the 40x30 input fits and its 160x120 upsample does not; at 1x it does not fit.
    side = 50 if scale > 1 else 20
    monkeypatch.setattr(tiling, "lattice_budget",
                        lambda rt: side * side * tiling.LATTICE_BYTES_PER_NODE)
    calls = []
    monkeypatch.setattr(upsample_module, "upsample", lambda *a, **k: calls.append("upsample"))
    monkeypatch.setattr(cli, "_segment", lambda *a, **k: calls.append("segment"))
    argv = [command, src, tmp_path / "out.png", "--seed", "1"]
    code, _, err = run(argv + (["--scale", str(scale)] if scale > 1 else []), capsys)
    _assert_usage_error(code, err, f"the warp of a {40 * scale}x{30 * scale} image needs about")
    assert ("use a smaller --scale than 4, or a device with more memory" if scale > 1
            else "downsample the image or use a device with more memory") in err
    assert calls == [] and not (tmp_path / "out.png").exists()


def test_segments_takes_the_warps_lattice_options(tmp_path, rng, capsys):
    image = (np.kron(rng.integers(0, 256, (5, 6, 3)), np.ones((10, 10, 1)))
             + rng.integers(0, 20, (50, 60, 3))).astype(np.uint8)
    src = tmp_path / "in.png"
    write_image(src, image)
    sheets = []
    for extra in ([], ["--alpha", "0", "--iterations", "5", "--no-smooth", "--unbuckle", "0"]):
        out = tmp_path / f"s{len(extra)}.png"
        code, _, err = run(["segments", src, out, "--segment-size", "12", "-q", *extra], capsys)
        assert code == 0, err
        sheets.append(read_image(out))
    assert sheets[0].shape == sheets[1].shape and not np.array_equal(*sheets)


def test_variations_show_each_warning_once(tmp_path, capsys):
    src = tmp_path / "flat.png"
    write_image(src, np.full((30, 30, 3), 90, np.uint8))  # one region: nothing moves
    code, _, err = run(["warp", src, tmp_path / "v.png", "--variations", "4", "--seed", "3",
                        "-q"], capsys)
    assert code == 0 and err.count("is one region, so nothing moves") == 1, err
    assert "use a --segment-size well below 30" in err and "labels" not in err


def test_a_second_stop_signal_inside_the_first_handler_does_not_hang():
    """`timeout` signals the process, then its group: the second SIGTERM came while
    the first handler held the workers' event lock, and the batch hung for good."""
    import signal
    import threading

    class Event:  # a lock that cannot be taken twice, like multiprocessing's
        def __init__(self):
            self.lock, self.sets = threading.Lock(), 0

        def set(self):
            assert self.lock.acquire(timeout=2), "deadlock: the event's lock taken twice"
            try:
                self.sets += 1
                handler(signal.SIGTERM, None)  # the second signal, inside the first
            finally:
                self.lock.release()

    event = Event()
    handler = cli._StopRequest(event)
    handler(signal.SIGTERM, None)
    assert handler.signals == [signal.SIGTERM, signal.SIGTERM] and event.sets == 1


@pytest.mark.filterwarnings("default::UserWarning")
def test_segments_warning_does_not_name_the_warp(tmp_path, capsys):
    """`segments` on a one-region image says so without calling itself "warp"."""
    src = tmp_path / "flat.png"
    write_image(src, np.full((30, 30, 3), 90, np.uint8))
    code, _, err = run(["segments", src, tmp_path / "s.png", "-q"], capsys)
    assert code == 0 and "pixmig: warning: the 30x30 image is one region" in err, err
    assert "warp:" not in err


def test_paths_may_sit_among_the_options(tmp_path, capsys):
    """Review finding: "upsample IN -s 4 OUT" was refused ("unrecognized arguments:
    OUT"); warp always took it.  Batches and compare alike."""
    src = tmp_path / "in.png"
    write_image(src, np.full((6, 7, 3), 100, np.uint8))
    code, _, err = run(["upsample", src, "-s", "2", tmp_path / "out.png", "-q"], capsys)
    assert code == 0 and read_image(tmp_path / "out.png").shape == (12, 14, 3), err
    code, _, err = run(["upsample", "-o", tmp_path / "big", src, "-s", "2", "-q"], capsys)
    assert code == 0 and (tmp_path / "big" / "in.png").exists(), err
    code, _, err = run(["compare", "-s", "2", src, "--methods", "nearest",
                        tmp_path / "sheet.png", "-q"], capsys)
    assert code == 0 and (tmp_path / "sheet.png").exists(), err


def test_an_unknown_option_is_named_with_its_commands_help(tmp_path, capsys):
    src = tmp_path / "in.png"
    write_image(src, np.full((6, 7, 3), 100, np.uint8))
    with pytest.raises(SystemExit) as stop:
        cli.main(["upsample", str(src), str(tmp_path / "o.png"), "-s", "2", "--bogus"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err == ("pixmig upsample: error: unrecognized arguments: "
                                            "--bogus (see pixmig upsample --help)\n")
    assert not (tmp_path / "o.png").exists()


@pytest.mark.parametrize("command", [["segments"], ["warp", "--variations", "2", "--seed", "1"]])
def test_a_sheet_just_over_webps_side_is_refused_before_any_work(tmp_path, capsys,
                                                                 monkeypatch, command):
    """Review finding: two 8188-px pictures passed the early estimate (16376 px)
    and failed after the work: the sheet's gaps make it 16394."""
    src = tmp_path / "wide.png"
    write_image(src, np.full((6, 8188, 3), 90, np.uint8))

    def no_work(*args, **kwargs):
        raise AssertionError("segmented before refusing")

    monkeypatch.setattr(cli, "_segment", no_work)
    out = tmp_path / "sheet.webp"
    code, _, err = run([command[0], src, out, "-q", *command[1:]], capsys)
    assert code == 2 and "output would be 16394x" in err and "WebP" in err, err
    assert not out.exists()


@pytest.mark.parametrize("argv, needle", [
    (["upsample", "{src}", "{out}", "-s", "2", "--iterations", "5", "--param", "iterations=7"],
     "--iterations 5 and --param iterations=7 set iterations twice; give it once"),
    (["upsample", "{src}", "{out}", "-s", "2", "--param", "tether=0.1", "--param", "tether=0.2"],
     "--param tether=0.1 and --param tether=0.2 set tether twice"),
    (["upsample", "{src}", "{out}", "-s", "2", "--param", "iterations=-5"],
     "--param iterations=-5: iterations must be a whole number >= 0"),
    (["warp", "{src}", "{out}", "--style", "none", "--watercolor-size", "3"],
     "--watercolor-size applies to --style watercolor and watercolor-full only"),
    (["watercolor", "{src}", "{out}", "--seed", "4"], "--seed applies to --full only"),
])
def test_options_that_conflict_or_do_nothing_are_refused(tmp_path, capsys, argv, needle):
    """Review findings: a second value was silently dropped, or an option had no
    effect; an out-of-range --param was named as the option the user did not type."""
    src, out = tmp_path / "in.png", tmp_path / "out.png"
    write_image(src, np.full((12, 12, 3), 90, np.uint8))
    code, _, err = run([a.format(src=src, out=out) for a in argv], capsys)
    assert code == 2 and err.count("\n") == 1 and needle in err, err
    assert not out.exists()


def test_cooperating_params_are_checked_together(tmp_path, capsys):
    """rank_top 0.7 alone exceeds the preset's rank_mid 0.6; with rank_mid 0.8 it is fine."""
    src = tmp_path / "in.png"
    write_image(src, np.full((6, 6, 3), 90, np.uint8))
    code, _, err = run(["upsample", src, tmp_path / "o.png", "-s", "2", "--param",
                        "rank_top=0.7", "--param", "rank_mid=0.8", "-q"], capsys)
    assert code == 0, err


@pytest.mark.parametrize("command", [["enrich", "--textures"], ["upsample", "-s", "2", "--enrich"]])
def test_an_output_never_replaces_a_texture_it_reads(tmp_path, capsys, command):
    """Review finding: `enrich in.png tex.png --textures tex.png,noise` replaced tex.png."""
    src, texture = tmp_path / "in.png", tmp_path / "tex.png"
    write_image(src, np.full((6, 6, 3), 90, np.uint8))
    write_image(texture, np.full((8, 8, 3), 200, np.uint8))
    before = texture.read_bytes()
    code, _, err = run([command[0], src, texture, *command[1:], f"{texture},noise"], capsys)
    assert code == 2 and "output would overwrite the texture" in err, err
    assert texture.read_bytes() == before


def test_devices_without_a_platform_is_an_error_line(capsys, monkeypatch):
    monkeypatch.setattr("pixmig_cl.runtime.list_devices", lambda: [])
    monkeypatch.setattr("pixmig_cl.runtime._platforms", lambda: [])
    code, out, err = run(["devices"], capsys)
    assert code == 1 and out == ""
    assert err == ('pixmig: error: no OpenCL platform found: install one with pip install '
                   '"pixmig-cl[pocl]"\n'), err


def test_a_double_dash_still_ends_the_options(tmp_path, capsys, monkeypatch):
    """Review finding: with the intermixed parse, `upsample -s 2 -- -a.png out.png`
    lost its first path; plain argparse is kept for everything but paths
    left over after an option."""
    monkeypatch.chdir(tmp_path)
    write_image(tmp_path / "-a.png", np.full((5, 6, 3), 90, np.uint8))
    code, _, err = run(["upsample", "-s", "2", "-q", "--", "-a.png", "out.png"], capsys)
    assert code == 0 and read_image(tmp_path / "out.png").shape == (10, 12, 3), err
    code, _, err = run(["compare", "-s", "2", "--methods", "nearest", "-q", "--", "-a.png",
                        "sheet.png"], capsys)
    assert code == 0 and (tmp_path / "sheet.png").exists(), err


@pytest.mark.parametrize("argv, want", [
    (["upsample", "in.png", "--tile", "--scale", "2", "o.png"],
     "argument --tile: expected one argument (see"),                 # missing, not negative
    (["compare", "in.png", "--cro", "-1,0,8,8", "-s", "2", "o.png"],
     "'=': --crop=-1,0,8,8"),                                         # an abbreviation
    (["upsample"], "required: PATH, --scale/-s"),                     # all of them at once
    (["--bogus", "devices"], "pixmig: error: unrecognized arguments: --bogus (see pixmig "
                             "--help)"),                              # before the command
])
def test_parse_errors_say_what_is_wrong(capsys, argv, want):
    with pytest.raises(SystemExit) as stop:
        cli.main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and want in err and err.count("\n") == 1, err


def test_demo_never_replaces_the_users_pictures(tmp_path, capsys):
    """Review finding: demo replaced a folder's own input.png and side-by-side.png
    without a word, and found a folder in a picture's place only after the work."""
    users = tmp_path / "mine"
    users.mkdir()
    (users / "input.png").write_bytes(b"my picture")
    code, _, err = run(["demo", users, "-q"], capsys)
    assert code == 2 and "holds input.png, which the demo would replace" in err, err
    assert (users / "input.png").read_bytes() == b"my picture"
    blocked = tmp_path / "blocked"
    (blocked / "side-by-side.png").mkdir(parents=True)
    code, _, err = run(["demo", blocked, "-q"], capsys)
    assert code == 2 and "is a folder, where the demo writes a picture" in err, err
    assert sorted(p.name for p in blocked.iterdir()) == ["side-by-side.png"]
    # An earlier demo's folder is the demo's own: a second run replaces its pictures.
    fresh = tmp_path / "fresh"
    assert run(["demo", fresh, "-q", "-s", "2"], capsys)[0] == 0
    assert run(["demo", fresh, "-q", "-s", "2"], capsys)[0] == 0
    assert (fresh / cli.DEMO_MARK).exists() and (fresh / "migrate-2x.png").exists()


def test_a_damaged_texture_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    """Review finding: a truncated texture failed only after the upsample, and a
    batch reported it once per file."""
    from pixmig_cl import tiling

    good = tmp_path / "good.png"
    write_image(good, np.full((16, 16, 3), 90, np.uint8))
    damaged = tmp_path / "trunc.png"
    damaged.write_bytes(good.read_bytes()[:60])
    folder = tmp_path / "in"
    folder.mkdir()
    for name in ("a.png", "b.png"):
        write_image(folder / name, np.full((6, 6, 3), 90, np.uint8))

    def no_work(*args, **kwargs):
        raise AssertionError("upsampled before refusing")

    monkeypatch.setattr(tiling.TiledUpsample, "__init__", no_work)
    for argv in (["upsample", good, tmp_path / "o.png", "-s", "2"],
                 ["upsample", folder, "-o", tmp_path / "out", "-s", "2"]):
        code, _, err = run(argv + ["--enrich", f"noise,{damaged}"], capsys)
        assert code == 2 and err.count("\n") == 1 and "trunc.png" in err, err


def test_a_sheet_over_the_pixel_limit_blames_no_scale(tmp_path, capsys):
    src = tmp_path / "in.png"
    write_image(src, np.full((20, 20, 3), 90, np.uint8))
    code, _, err = run(["warp", src, tmp_path / "o.png", "--variations", "4",
                        "--max-output-pixels", "1000"], capsys)
    assert code == 2 and "over the limit" in err and "scale" not in err, err
    assert "at 1x" not in err and "fewer --variations" in err


@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("argv0, command", [("/home/me/.venv/bin/pixmig", True),
                                            ("-m pixmig_cl", True), ("my_script.py", False),
                                            ("pixmig.py", False), ("-m other", False)])
def test_a_stop_while_the_package_loads(argv0, command, signal_name):
    """Ctrl-C or SIGTERM before the command's handlers exist (numpy and the rest
    still loading): the command's line and exit code, no traceback; a user's
    program that imports pixmig_cl keeps Python's own behaviour."""
    if argv0.startswith("-m "):  # as `python -m MODULE` records it
        argv0 = f"sys.orig_argv[1:1] = {argv0.split()!r}; sys.argv[0] = '-m'"
    else:
        argv0 = f"sys.argv[0] = {argv0!r}"
    code = ("import os, signal, sys\n"
            f"{argv0}\n"
            "class Stop:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name == 'pixmig_cl.runtime':\n"
            f"            os.kill(os.getpid(), signal.{signal_name})\n"
            "sys.meta_path.insert(0, Stop())\n"
            "import pixmig_cl\n"
            "print('imported')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    interrupted = signal_name == "SIGINT"
    if command:
        assert (proc.returncode, proc.stdout, proc.stderr) == (
            130 if interrupted else 143, "",
            "pixmig: interrupted\n" if interrupted else "pixmig: terminated\n")
    elif interrupted:
        assert proc.returncode == -2 and proc.stderr.rstrip().endswith("KeyboardInterrupt")
    else:
        assert proc.returncode == -15 and proc.stdout == ""


def test_an_ignored_sigint_stays_ignored(tmp_path):
    """bash's `cmd &` in a script ignores SIGINT; pixmig must not take it back."""
    import signal
    import time

    from skimage.data import astronaut

    write_image(tmp_path / "in.png", astronaut()[::4, ::4])
    proc = subprocess.Popen([sys.executable, "-m", "pixmig_cl", "upsample", "in.png", "out.png",
                             "-s", "8", "-m", "roundup", "--mask", "36", "--passes", "3",
                             "-q"], cwd=tmp_path, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
                            env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    time.sleep(1.0)
    assert proc.poll() is None, "finished before the signal: make the job longer"
    proc.send_signal(signal.SIGINT)
    # The whole job must finish: a generous limit, as a loaded 2-core runner can take minutes.
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert read_image(tmp_path / "out.png").shape == (1024, 1024, 3)


@pytest.mark.parametrize("command, output, option, message", [
    (["upsample", "-s", "2"], "o.png", ["--webp-lossless"],
     "--webp-lossless applies to WebP outputs, and {out} is a PNG: drop it"),
    (["upsample", "-s", "2"], "o.tif", ["--jpeg-quality", "50"],
     "--jpeg-quality applies to JPEG and WebP outputs, and {out} is a TIFF: drop it"),
    (["upsample", "-s", "2"], "o.webp", ["--jpeg-quality", "50", "--webp-lossless"],
     "--jpeg-quality does nothing with --webp-lossless"),
    (["warp", "--seed", "1"], "o.jpg", ["--png-compression", "9"],
     "--png-compression applies to PNG outputs, and {out} is a JPEG: drop it"),
    (["watercolor"], "o.bmp", ["--jpeg-quality", "80"], "--jpeg-quality applies to JPEG"),
])
def test_an_encoding_option_the_output_ignores_is_refused(tmp_path, photo, capsys, command,
                                                         output, option, message):
    path, _ = photo
    out = tmp_path / output
    code, _, err = run([command[0], path, out] + command[1:] + option, capsys)
    _assert_usage_error(code, err, message.format(out=out))
    assert not out.exists()


def test_encoding_options_the_outputs_use_are_taken(tmp_path, photo, capsys):
    path, _ = photo
    for output, option in (("o.png", ["--png-compression", "9"]),
                           ("o.jpg", ["--jpeg-quality", "50"]),
                           ("o.webp", ["--jpeg-quality", "50"]), ("l.webp", ["--webp-lossless"])):
        code, _, err = run(["upsample", path, tmp_path / output, "-s", "2", "-q"] + option,
                           capsys)
        assert code == 0, err
    assert read_image(tmp_path / "l.webp").shape == read_image(tmp_path / "o.png").shape


def test_a_batch_refuses_an_encoding_option_none_of_its_outputs_uses(tmp_path, rng, capsys):
    for name in ("a.jpg", "b.png"):
        write_image(tmp_path / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    code, _, err = run(["upsample", tmp_path / "a.jpg", "-o", tmp_path / "o1", "-s", "2",
                        "--png-compression", "9"], capsys)
    _assert_usage_error(code, err, "--png-compression applies to PNG outputs, and this batch "
                                   "writes none: drop it")
    # One PNG among them: the option is used there, and the batch goes on.
    code, _, err = run(["upsample", tmp_path / "a.jpg", tmp_path / "b.png", "-o",
                        tmp_path / "o2", "-s", "2", "--png-compression", "9", "-q"], capsys)
    assert code == 0 and "2 written" in err, err


def test_a_batch_into_a_folder_it_cannot_write_is_one_error(tmp_path, rng, capsys, monkeypatch):
    from pixmig_cl import imagefile

    for name in ("a.png", "b.png", "c.png"):
        write_image(tmp_path / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    out = tmp_path / "out"
    out.mkdir()
    real = imagefile.folder_write_problem
    monkeypatch.setattr(imagefile, "folder_write_problem",
                        lambda folder: "a read-only file system" if Path(folder) == out
                        else real(folder))
    code, _, err = run(["upsample", tmp_path / "a.png", tmp_path / "b.png", tmp_path / "c.png",
                        "-o", out, "-s", "2"], capsys)
    _assert_usage_error(code, err, f"-o {out}: cannot write in this folder "
                                   "(a read-only file system)")
    assert not list(out.iterdir())


@pytest.mark.parametrize("content, named", [
    (b"GIF89a\x01\x00\x01\x00", "holds a GIF image, whatever its name says"),
    (b"%PDF-1.7\n", "holds a PDF document"),
    (b"\x00\x00\x00\x18ftypheic\x00\x00\x00\x00", "holds a HEIF or AVIF image"),
    (b"8BPS\x00\x01", "holds a Photoshop document"),
])
def test_a_known_format_under_another_name_is_named(tmp_path, capsys, content, named):
    path = tmp_path / "in.png"
    path.write_bytes(content + bytes(32))
    code, _, err = run(["upsample", path, tmp_path / "o.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, named, "convert it to PNG or TIFF first")


def test_an_input_link_that_loops_is_called_so(tmp_path, capsys):
    (tmp_path / "one.png").symlink_to(tmp_path / "two.png")
    (tmp_path / "two.png").symlink_to(tmp_path / "one.png")
    (tmp_path / "gone.png").symlink_to(tmp_path / "nothing.png")
    code, _, err = run(["upsample", tmp_path / "one.png", tmp_path / "o.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, "one.png: is a link that loops")
    code, _, err = run(["upsample", tmp_path / "gone.png", tmp_path / "o.png", "-s", "2"], capsys)
    _assert_usage_error(code, err, "gone.png: broken symbolic link")


def test_png_compression_0_counts_as_given(tmp_path, photo, capsys):
    """Level 0 is a level: refused with a JPEG output like any other."""
    path, _ = photo
    code, _, err = run(["upsample", path, tmp_path / "o.jpg", "-s", "2",
                        "--png-compression", "0"], capsys)
    _assert_usage_error(code, err, "--png-compression applies to PNG outputs")


def test_a_done_batch_into_a_folder_it_cannot_write_just_skips(tmp_path, rng, capsys,
                                                                monkeypatch):
    from pixmig_cl import imagefile

    write_image(tmp_path / "a.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    out = tmp_path / "out"
    code, _, err = run(["upsample", tmp_path / "a.png", "-o", out, "-s", "2", "-q"], capsys)
    assert code == 0, err
    monkeypatch.setattr(imagefile, "folder_write_problem", lambda folder: "permission denied")
    code, _, err = run(["upsample", tmp_path / "a.png", "-o", out, "-s", "2", "-q"], capsys)
    assert code == 0 and "0 written, 1 skipped" in err, err


def test_a_batch_output_folder_that_cannot_be_made_is_one_error(tmp_path, rng, capsys):
    for name in ("a.png", "b.png"):
        write_image(tmp_path / name, rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    (tmp_path / "afile").write_text("not a folder")
    code, _, err = run(["upsample", tmp_path / "a.png", tmp_path / "b.png", "-o",
                        tmp_path / "afile" / "sub", "-s", "2"], capsys)
    _assert_usage_error(code, err, f"-o {tmp_path / 'afile' / 'sub'}: cannot create this folder")


def test_a_looping_link_in_a_batch_fails_that_file_only(tmp_path, rng, capsys):
    (tmp_path / "one.png").symlink_to(tmp_path / "two.png")
    (tmp_path / "two.png").symlink_to(tmp_path / "one.png")
    write_image(tmp_path / "good.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    code, _, err = run(["upsample", tmp_path / "one.png", tmp_path / "good.png", "-o",
                        tmp_path / "out", "-s", "2", "-q"], capsys)
    assert code == 2, err
    assert "one.png: is a link that loops" in err and "1 written, 0 skipped, 1 failed" in err
    assert "internal error" not in err


def test_an_edge_penalty_that_no_pass_would_use_is_refused(tmp_path, photo, capsys):
    """--edge-penalty acts on the passes over the upsampled image: with --passes 1,
    cross-filtered, there is none, so the option would do nothing."""
    path, _ = photo
    out = tmp_path / "e.png"
    base = ["upsample", path, out, "-s", "2", "--method", "roundup", "--edge-penalty", "0.1",
            "--mask", "5"]
    code, _, err = run(base + ["--passes", "1"], capsys)
    _assert_usage_error(code, err, "--edge-penalty", "use --passes 2 or more, or --no-cross")
    assert not out.exists()
    assert run(base + ["--passes", "1", "--no-cross", "-q"], capsys)[0] == 0
    assert run(base + ["--passes", "2", "-q"], capsys)[0] == 0


def test_a_geodesic_gamma_with_a_mask_of_one_is_refused(tmp_path, photo, capsys):
    """A mask of 1 is the seed alone, which no step term weighs: --gamma would do nothing."""
    path, _ = photo
    out = tmp_path / "g.png"
    base = ["upsample", path, out, "-s", "2", "--method", "geodesic", "--gamma", "3"]
    code, _, err = run(base + ["--mask", "1"], capsys)
    _assert_usage_error(code, err, "--gamma", "--mask 1")
    assert not out.exists()
    assert run(base + ["--mask", "2", "-q"], capsys)[0] == 0


@pytest.mark.parametrize("argv", [["enrich"], ["upsample"]])
def test_the_enrichment_seed_says_it_makes_the_generated_textures(argv, capsys):
    """The seed keys noise, canvas and paper as well as the order (enrichment.texture_key)."""
    with pytest.raises(SystemExit):
        cli.main(argv + ["--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "seed of the texture order and the generated textures (default 0)" in help_text
