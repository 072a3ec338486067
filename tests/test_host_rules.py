"""Host rules a mutation audit found unpinned: each test fails if its rule is dropped.

Depth rounding, format limits at their boundaries, file-format details, the
temporary-file filter, parameter boundaries, the CLI's options and exit codes,
the warp's premultiplied picture and its seeded watercolor noise.
"""

import importlib
import os
import struct
from pathlib import Path

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import cli
from pixmig_cl.checks import ParameterError
from pixmig_cl.imagefile import (ImageFileError, check_format_holds, check_output_size,
                                 convert_depth, leftover_temporaries, read_icc_profile,
                                 read_image, set_limits, write_image, write_image_bands)


def run(argv, capsys):
    code = cli.main([str(a) for a in argv])
    return code, capsys.readouterr().err


# ---- depth and formats ----

def test_depth_conversion_rounds_to_nearest():
    assert convert_depth(np.array([200, 129, 128], np.uint16), np.uint8).tolist() == [1, 1, 0]
    assert convert_depth(np.array([0.999 / 255, 254.5001 / 255], np.float32),
                         np.uint8).tolist() == [1, 255]
    assert convert_depth(np.array([1], np.uint8), np.uint16).tolist() == [257]


@pytest.mark.parametrize("suffix, side", [(".jpg", 65500), (".webp", 16383)])
def test_the_largest_side_is_allowed_and_one_more_refused(tmp_path, suffix, side):
    check_output_size(1, side, 1, 0, path=tmp_path / f"x{suffix}")
    with pytest.raises(ImageFileError, match=f"stores at most {side} pixels a side"):
        check_output_size(1, side + 1, 1, 0, path=tmp_path / f"x{suffix}")


def test_bmp_files_of_4_gib_are_refused_before_the_work(tmp_path):
    with pytest.raises(ImageFileError, match="over BMP's 4 GiB file size"):
        check_output_size(40000, 40000, 1, 0, path=tmp_path / "x.bmp")
    check_output_size(4000, 4000, 1, 0, path=tmp_path / "x.bmp")


@pytest.mark.parametrize("channels", [2, 4])
@pytest.mark.parametrize("suffix", [".jpg", ".bmp"])
def test_alpha_of_either_layout_is_refused_for_formats_without_it(tmp_path, channels, suffix):
    with pytest.raises(ImageFileError, match="cannot store alpha"):
        check_format_holds(tmp_path / f"x{suffix}", channels)
    check_format_holds(tmp_path / "x.png", channels)


def test_png_exif_chunk_holds_the_tiff_block_without_the_jpeg_prefix(tmp_path, rng):
    from PIL import Image

    exif = Image.Exif()
    exif[0x010F] = "Canon"
    write_image(tmp_path / "x.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8),
                exif=exif.tobytes())
    data = (tmp_path / "x.png").read_bytes()
    at = data.index(b"eXIf")
    length = struct.unpack(">I", data[at - 4:at])[0]
    assert data[at + 4:at + 6] in (b"MM", b"II") and length > 8  # the PNG 1.5 rule


def test_banded_writes_drop_a_profile_of_another_colour_space(tmp_path, rng):
    profile = bytearray(132)
    profile[16:20], profile[36:40] = b"RGB ", b"acsp"
    grey = rng.integers(0, 256, (6, 5), dtype=np.uint8)
    for suffix in (".png", ".tif"):
        path = write_image_bands(tmp_path / f"g{suffix}", grey.shape, grey.dtype, [grey],
                                 icc_profile=bytes(profile))
        assert read_icc_profile(path) is None, suffix


def test_lossless_webp_keeps_colour_under_zero_alpha(tmp_path):
    image = np.zeros((4, 4, 4), np.uint8)
    image[..., :3] = (10, 200, 30)
    image[0, 0, 3] = 255
    write_image(tmp_path / "x.webp", image, lossless=True)
    assert read_image(tmp_path / "x.webp")[2, 2].tolist() == [10, 200, 30, 0]


def test_limits_refuse_booleans():
    with pytest.raises(ValueError):
        set_limits(max_pixels=True)


# ---- temporary files ----

def test_only_the_writers_own_temporaries_are_leftovers(tmp_path):
    target = tmp_path / "x.png"
    ours = tmp_path / ".x.pixmig-abcd1234.png"
    for name in (ours.name, ".x.bak.png", ".x.backup.png", ".x.pixmig-abcd12345.png",
                 ".x.original.png", ".x.backup_1.png", ".x.pixmig-ABCD1234.png",
                 ".x.20240101.png", ".x.abcd1234.png"):  # the user's own, a dated backup too
        (tmp_path / name).write_bytes(b"")
    assert leftover_temporaries(target) == [ours]


@pytest.mark.skipif(os.name == "nt", reason="no advisory locks: stale files are kept")
def test_a_killed_writes_temporary_goes_with_the_next_write(tmp_path):
    """A SIGKILL (the out-of-memory killer) mid-write left a hidden partial file
    (27 MB in a review), which no later run removed.  The next write to that
    name removes one that is old and unlocked; a live writer's, locked, stays,
    and so does a young one (a writer between its bands)."""
    import fcntl
    import time

    from pixmig_cl import imagefile

    target = tmp_path / "x.png"
    killed, live, young = (tmp_path / f".x.pixmig-{tag}.png"
                           for tag in ("dead0000", "0123abcd", "beef0000"))
    own = tmp_path / ".x.20240101.png"  # the user's dated hidden backup, not a temporary
    for leftover in (killed, live, young, own):
        leftover.write_bytes(b"partial")
    old = time.time() - 2 * imagefile.STALE_S
    for leftover in (killed, live, own):
        os.utime(leftover, (old, old))
    holder = os.open(live, os.O_RDONLY)  # a writer in another process holds its file
    fcntl.flock(holder, fcntl.LOCK_EX)
    try:
        write_image(target, np.zeros((2, 2), np.uint8))
    finally:
        os.close(holder)
    assert sorted(leftover_temporaries(target)) == sorted([live, young])
    assert own.exists() and read_image(target).shape == (2, 2)


# ---- parameters ----

def test_migrate_parameter_boundaries():
    from pixmig_cl.upsample import MigrateParams

    MigrateParams(rank_top=0.4, rank_mid=0.4).check()  # "must not exceed": equal is fine
    with pytest.raises(ParameterError, match="free_coherence_low must be below"):
        MigrateParams(free_coherence_low=0.5, free_coherence_high=0.5).check()


@pytest.mark.parametrize("text", ["on", "yes", "true", "1"])
def test_migrate_booleans_take_every_spelling(text):
    from pixmig_cl.upsample import parse_migrate_param

    assert parse_migrate_param(f"mass_from_springs={text}") == ("mass_from_springs", True)


def test_unbuckle_has_an_upper_bound():
    from pixmig_cl.warping import MAX_UNBUCKLE, WarpParams

    WarpParams(unbuckle=MAX_UNBUCKLE).check()
    with pytest.raises(ParameterError, match="unbuckle"):
        WarpParams(unbuckle=MAX_UNBUCKLE + 1).check()


# ---- the command line ----

def test_upsample_iterations_reach_the_lattice(tmp_path, rng, capsys):
    image = rng.integers(0, 256, (12, 14, 3), dtype=np.uint8)
    write_image(tmp_path / "in.png", image)
    assert run(["upsample", tmp_path / "in.png", tmp_path / "o.png", "-s", "2",
                "--iterations", "3", "-q"], capsys)[0] == 0
    got = read_image(tmp_path / "o.png")
    assert np.array_equal(got, pixmig_cl.upsample(image, 2, iterations=3))
    assert not np.array_equal(got, pixmig_cl.upsample(image, 2))


def test_ctrl_c_exits_130(tmp_path, rng, capsys, monkeypatch):
    write_image(tmp_path / "in.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib.import_module("pixmig_cl.painterly"), "watercolor",
                        interrupted)
    code, _ = run(["watercolor", tmp_path / "in.png", tmp_path / "o.png"], capsys)
    assert code == 130 and not (tmp_path / "o.png").exists()


def test_an_os_error_reaching_main_is_exit_2_in_one_line(tmp_path, rng, capsys, monkeypatch):
    write_image(tmp_path / "in.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied", "some/file")

    monkeypatch.setattr(importlib.import_module("pixmig_cl.painterly"), "watercolor", refused)
    code, err = run(["watercolor", tmp_path / "in.png", tmp_path / "o.png"], capsys)
    assert code == 2 and err.strip() == "pixmig: error: some/file: Permission denied", err


def test_variations_stop_at_64(tmp_path, rng, capsys):
    write_image(tmp_path / "in.png", rng.integers(0, 256, (8, 8, 3), dtype=np.uint8))
    code, err = run(["warp", tmp_path / "in.png", tmp_path / "o.png", "--variations", "65"],
                    capsys)
    assert code == 2 and "--variations must be from 1 to 64" in err


def test_a_sheet_of_three_counts_two_rows(tmp_path, monkeypatch):
    """3 pictures: 2 columns, 2 rows; counted as 1 row the limit check was too lax."""
    monkeypatch.setattr("pixmig_cl.imagefile.image_size", lambda path: (100, 100))
    from pixmig_cl.compare import sheet_shape

    labels = ["seed 1", "seed 2", "seed 3"]
    rows, cols = sheet_shape((100, 100), labels)
    assert rows > 200 and cols > 200        # 2 x 2 cells, label strips and gaps
    cli._check_output_size("in.png", tmp_path / "o.png", 1, labels=labels, limit=rows * cols)
    with pytest.raises(ValueError, match="a sheet of 3 pictures"):
        cli._check_output_size("in.png", tmp_path / "o.png", 1, labels=labels,
                               limit=rows * cols - 1)


# ---- the warp ----

def test_a_transparent_picture_is_warped_premultiplied(rng):
    """At rest, warp(picture=p) gives p back, alpha and all: the picture's colour
    must be premultiplied by its own alpha, as the image's is."""
    image = rng.integers(0, 256, (16, 18, 4), dtype=np.uint8)
    picture = np.zeros((16, 18, 4), np.uint8)
    picture[..., :3] = (200, 100, 50)
    picture[..., 3] = 128
    out = pixmig_cl.warp(image, picture=picture, seed=1, strength=0, iterations=0,
                         style="none", unbuckle=0)
    assert np.abs(out.astype(int) - picture).max() <= 1


def test_full_watercolor_noise_follows_the_seed(rng):
    image = np.full((24, 24, 3), 128, np.uint8)
    a, b = (pixmig_cl.warp(image, seed=s, strength=0, iterations=0, style="watercolor-full")
            for s in (1, 2))
    assert not np.array_equal(a, b)


def test_a_warped_picture_does_not_bleed_the_colour_under_its_zero_alpha(rng):
    """Opaque red beside transparent green: premultiplied, the moved pixels between
    them are red of partial alpha; straight, they would turn green-brown."""
    image = rng.integers(0, 256, (24, 28, 3), dtype=np.uint8)
    picture = np.zeros((24, 28, 4), np.uint8)
    picture[:, :14] = (255, 0, 0, 255)
    picture[:, 14:] = (0, 255, 0, 0)
    out = pixmig_cl.warp(image, picture=picture, seed=3, segment_size=6, style="none")
    partial = (out[..., 3] > 0) & (out[..., 3] < 255)
    assert partial.sum() >= 10                        # the edge moved and blended
    assert out[..., 1][out[..., 3] > 0].max() <= 1   # and no green came through


# ---- tile halos: each term of the rule (tiles are compared whole in test_tiling;
# the rule keeps a margin, so a dropped term would go unseen there) ----

def test_roundup_halo_terms():
    from pixmig_cl.filtering import PREFILTER_REGION
    from pixmig_cl.tiling import halo

    base = dict(mask=9, region=7, passes=2)
    plain = halo("roundup", 4, base)
    assert halo("roundup", 4, {**base, "prefilter": True}) - plain == (PREFILTER_REGION - 1) // 2
    assert halo("roundup", 4, {**base, "edge_penalty": 0.5}) - plain == 2  # one per pass
    assert plain == 3 + -(-3 * 1 // 4) + 2 + 1   # cross: half + the plain pass / U, bicubic, 1
    assert halo("roundup", 4, {**base, "cross": False}) == -(-3 * 2 // 4) + 2 + 1


def test_geodesic_halo_rounds_the_sample_plane_reach_up():
    from pixmig_cl.geodesic_filter import radius
    from pixmig_cl.tiling import halo

    reach = radius(12)
    assert halo("geodesic", 3, dict(mask=12)) == reach + 3
    assert halo("geodesic", 3, dict(mask=12, cross=False)) == -(-reach // 3) + 3
    assert reach % 3 != 0  # so floor and ceiling differ


def test_remove_unfinished_removes_the_writes_in_progress(tmp_path):
    """What the stop handler calls before it ends the process: the temporary file
    of a write in progress goes, and a finished write is no longer tracked."""
    from pixmig_cl import imagefile

    seen = []

    def write(handle):
        handle.write(b"partial")
        seen.extend(imagefile._WRITING)
        imagefile.remove_unfinished()
        raise KeyboardInterrupt          # as a stop would, here os._exit follows

    with pytest.raises(KeyboardInterrupt):
        imagefile._atomic_write(tmp_path / "out.png", write)
    assert len(seen) == 1 and not Path(seen[0]).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    imagefile._atomic_write(tmp_path / "done.png", lambda handle: handle.write(b"x"))
    assert not imagefile._WRITING and (tmp_path / "done.png").read_bytes() == b"x"


def test_a_stop_inside_a_program_build_unwinds(monkeypatch):
    """pyopencl holds its cache's lock file while it builds: a stop there unwinds
    (its `finally` removes the lock) instead of ending the process at once."""
    import signal

    from pixmig_cl import runtime

    exits = []
    monkeypatch.setattr(cli.os, "_exit", lambda code: exits.append(code))
    monkeypatch.setattr(runtime, "_KERNELS_USED", True)
    monkeypatch.setattr(runtime, "_BUILDING", 1)
    with pytest.raises(KeyboardInterrupt):
        cli._stop(signal.SIGINT, None)
    monkeypatch.setattr(runtime, "_BUILDING", 0)
    cli._stop(signal.SIGTERM, None)
    assert exits == [143]


def test_a_stop_right_after_the_temporary_file_is_made_leaves_nothing(tmp_path,
                                                                     monkeypatch):
    """A signal the moment the temporary file exists: it is registered already, so
    the stop handler finds it and removes it.  (Masking the signals in this
    thread did not hold them off: they reached OpenBLAS's thread instead.)"""
    import os
    import signal
    import threading

    from pixmig_cl import imagefile

    real = imagefile._create_exclusive
    seen = []

    def create(name):
        made = real(name)
        # From another thread, as the kernel delivers to any thread that takes it.
        sender = threading.Thread(target=os.kill, args=(os.getpid(), signal.SIGINT))
        sender.start()
        sender.join()
        return made

    def handler(signum, frame):
        seen.append(sorted(imagefile._WRITING))
        imagefile.remove_unfinished()
        raise KeyboardInterrupt

    monkeypatch.setattr(imagefile, "_create_exclusive", create)
    previous = signal.signal(signal.SIGINT, handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            imagefile.write_image(tmp_path / "out.png", np.zeros((4, 4), np.uint8))
    finally:
        signal.signal(signal.SIGINT, previous)
    assert len(seen) == 1 and len(seen[0]) == 1
    assert list(tmp_path.iterdir()) == []
    assert imagefile._WRITING == set()


def test_a_temporary_name_taken_by_another_file_is_left_alone(tmp_path, monkeypatch):
    """A name collision (another writer's temporary file): that file stays, and the
    write takes another name."""
    from pixmig_cl import imagefile

    taken = tmp_path / ".out.pixmig-00000000.png"
    taken.write_bytes(b"someone else's")
    names = iter(["00000000", "11111111"])
    monkeypatch.setattr(imagefile.secrets, "token_hex", lambda n: next(names))
    imagefile.write_image(tmp_path / "out.png", np.zeros((4, 4), np.uint8))
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.pixmig-00000000.png",
                                                          "out.png"]
    assert taken.read_bytes() == b"someone else's"
