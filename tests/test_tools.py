"""The benchmark's own migrate pipeline must stay the package's: it rebuilds it
stage by stage (to time each), so a change in the package can leave it behind."""
import sys
from pathlib import Path

import numpy as np
import pytest

import pixmig_cl

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))

import bench  # noqa: E402


@pytest.mark.parametrize("scale", [2, 16])  # 16x: the anchor at 6, the steps cut in two
def test_bench_stage_pipeline_equals_upsample(rng, scale):
    # Grain on a ramp, large enough to be read (100 blocks): noise="auto" takes part.
    ramp = np.linspace(60, 190, 52)[None, :, None] + rng.normal(0, 5, (52, 52, 3))
    image = np.clip(np.round(ramp), 0, 255).astype(np.uint8)
    assert pixmig_cl.estimate_noise(image) > 3 / 255
    table, identical = bench.stage_times(pixmig_cl, image, scale, None, 2)
    assert identical
    names = [name for name, _ in table]
    assert any(name.startswith("relax") for name in names) and "download" in names
    assert all(seconds >= 0 for _, seconds in table)


def test_the_memory_tool_runs_its_job():
    """README cites tools/memory.py; it had passed an option the command refuses."""
    import subprocess

    tools = Path(__file__).resolve().parent.parent / "tools"
    done = subprocess.run([sys.executable, str(tools / "memory.py"), "--megapixels", "0.01",
                           "--scale", "2", "--method", "bicubic"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert ", exit 0" in done.stdout and "peak RSS" in done.stdout, done.stdout


def test_the_self_examples_prototype_invents_nothing_on_flat_input_and_back_projects(rng):
    """tools/self_examples_tradeoff.py (issue 6's figures): a flat picture stays flat
    (no pasted detail), its bicubic reproduces a ramp, and back-projection makes a
    textured result area-downsample to its source."""
    import self_examples_tradeoff as ff

    flat = np.full((9, 11, 3), 77, np.uint8)
    np.testing.assert_allclose(ff.ff(flat, (72, 88), "RGB", 1.0, n_steps=3), 77 / 255, atol=1e-9)
    ramp = np.broadcast_to(np.arange(11.0)[None, :, None], (9, 11, 1))
    up = ff.bicubic(ramp, (36, 44))[:, 8:-8, 0]  # Keys' cubic reproduces a ramp exactly
    np.testing.assert_allclose(up, np.broadcast_to((np.arange(8, 36) + 0.5) / 4 - 0.5, up.shape),
                               atol=1e-12)
    source = rng.integers(0, 256, (9, 11, 3), dtype=np.uint8)
    invented = ff.ff(source, (72, 88), "Y", 1.0, n_steps=3)
    for rounds, bound in ((0, 0.02), (20, 1e-4)):  # off by ~0.07 before, ~1e-6 after
        down = ff.back_project(invented, source, rounds=rounds).reshape(9, 8, 11, 8, 3)
        gap = np.abs(down.mean(axis=(1, 3)) - source / 255.0).max()
        assert (gap > bound) if rounds == 0 else (gap < bound), (rounds, gap)


def test_migrate_plus_examples_pastes_ff_detail_onto_its_base(rng):
    """tools/migrate_plus_examples.py: with FF's own low band as the base, a step is
    FF's step; with another base, the base moves by exactly the pasted detail."""
    import migrate_plus_examples as mff
    import self_examples_tradeoff as ff

    image = rng.random((9, 10, 1))
    plain = ff.ff_step(image, 12, 13)
    low = ff.resize(image, 12, 13)
    np.testing.assert_allclose(mff.ff_step_base(image, 12, 13, low), plain, atol=1e-12)
    other = rng.random((12, 13, 1))
    np.testing.assert_allclose(mff.ff_step_base(image, 12, 13, other, gain=0.5) - other,
                               0.5 * (plain - low), atol=1e-12)


def test_prior_tradeoff_projects_exactly_onto_the_data_and_keeps_flat_flat(rng):
    """tools/prior_tradeoff.py (issue 6's TV / hyper-Laplacian figures): its projection
    makes any picture area-downsample to the source, grad and div are adjoint, and
    neither prior invents anything on a flat input."""
    import _scenes as sc
    import prior_tradeoff as pt

    source = rng.random((5, 6, 3))
    x = rng.random((40, 48, 3))
    np.testing.assert_allclose(sc.area_downsample(pt.project(x, source), 8), source, atol=1e-9)
    np.testing.assert_allclose(pt.area_down(pt.null_part(x)), 0, atol=1e-12)
    py, px = rng.random((2, 40, 48, 3))
    gy, gx = pt.grad(x)
    assert abs((gy * py + gx * px).sum() + (x * pt.div(py, px)).sum()) < 1e-9
    tv = pt.tv_chambolle_pock(x, source, 50)[50]
    np.testing.assert_allclose(sc.area_downsample(tv, 8), source, atol=1e-9)
    assert pt.tv(tv) < pt.tv(pt.project(x, source))
    hl = pt.hyper_laplacian(x, source, 0.5, outer=3, inner=10)[3]
    np.testing.assert_allclose(sc.area_downsample(hl, 8), source, atol=1e-9)
    assert pt.hl_energy(hl, 0.5) < pt.hl_energy(pt.project(x, source), 0.5)
    flat = np.full((5, 6, 3), 0.3)
    noisy = 0.3 + pt.null_part(0.01 * rng.standard_normal((40, 48, 3)))
    for result in (pt.tv_chambolle_pock(np.full((40, 48, 3), 0.3), flat, 20)[20],
                   pt.hyper_laplacian(np.full((40, 48, 3), 0.3), flat, 0.8, outer=2)[2],
                   pt.gradient_profile(np.full((40, 48, 3), 0.3), flat, 1.0)):
        np.testing.assert_allclose(result, 0.3, atol=1e-9)
    assert np.abs(pt.tv_chambolle_pock(noisy, flat, 2000)[2000] - 0.3).max() < 1e-3


def test_quality_runs_a_peer_upscaler_in_place_of_pixmig(rng):
    """A row whose config holds an "upscaler" times that function (second call) and
    measures its result, so a learned peer sits in the same tables as migrate."""
    import quality

    calls = []

    def peer(image, scale):
        calls.append(scale)
        return np.kron(image, np.ones((scale, scale), image.dtype))

    image = rng.random((6, 5)).astype(np.float32)
    seconds, result, error = quality.run_method(image, 3, dict(upscaler=peer), None)
    assert error is None and calls == [3, 3] and seconds >= 0
    np.testing.assert_array_equal(result, np.kron(image, np.ones((3, 3), np.float32)))


def test_learned_peer_says_what_to_install_when_pyanime4k_is_missing(monkeypatch):
    import _scenes as sc

    monkeypatch.setitem(sys.modules, "pyanime4k", None)      # import now fails
    monkeypatch.setitem(sys.modules, "pyanime4k.pyac", None)
    with pytest.raises(SystemExit, match=r"pip install -e '\.\[peers\]'"):
        sc.learned_upscaler("arnet-hdn")


def test_learned_peer_keeps_grey_float_and_scales_when_installed():
    pytest.importorskip("pyanime4k")
    import _scenes as sc

    ramp = np.tile(np.linspace(0, 1, 12, dtype=np.float32), (10, 1))
    out = sc.learned_upscaler("arnet-hdn")(ramp, 8)
    assert out.shape == (80, 96) and out.dtype == np.float32
    # A ramp stays a ramp: columns rise left to right.
    assert np.all(np.diff(out.mean(axis=0)[8:-8]) > 0)


def test_quality_cascade_row_is_migrate_applied_in_steps(rng):
    import quality

    image = rng.random((9, 7)).astype(np.float32)
    upscale = quality.cascade_upscaler(2, None)
    twice = pixmig_cl.upsample(pixmig_cl.upsample(image, 2), 2)
    np.testing.assert_array_equal(upscale(image, 4), twice)
    with pytest.raises(ValueError, match="not a power of the 2x"):
        upscale(image, 6)


@pytest.mark.parametrize("dtype", [np.float32, np.uint8])
def test_quality_back_projection_pulls_the_result_to_the_input(rng, dtype):
    import _scenes as sc
    import quality

    image = rng.random((6, 5))
    image = (image * 255).round().astype(dtype) if dtype == np.uint8 else image.astype(dtype)
    top = 255.0 if dtype == np.uint8 else 1.0
    start = np.kron(np.asarray(image, np.float64), np.ones((4, 4))) * 0.5  # half as bright
    start = start.astype(dtype) if dtype != np.uint8 else start.round().astype(dtype)
    error = [np.abs(sc.area_downsample(r.astype(np.float64), 4) - image).max() / top
             for r in (start, quality.back_project(start, image, 4, 10))]
    assert error[0] > 0.1 and error[1] < 0.02, error
    assert quality.back_project(start, image, 4, 10).dtype == dtype
    assert quality.cascade_upscaler(2, None, 3).label == "migrate (2x steps, back-projected)"


def test_per_normal_disk_width_reads_the_issue_scale():
    # Issue 6 puts the ground truth's 10-90 % width at 1.4 px; the pooled radial
    # profile reads 0.84 for it, the median of per-normal profiles 1.36.
    import _scenes as sc

    scene = sc.disk_scene(32, 8)
    truth = sc.disk_metrics(scene.truth, scene)
    assert abs(truth["width_median"] - 1.36) < 0.05 and abs(truth["width"] - 0.84) < 0.05
    assert truth["width_p90"] < 1.7
    bicubic = sc.disk_metrics(pixmig_cl.upsample(scene.input, 8, method="bicubic"), scene)
    assert 7.5 < bicubic["width_median"] < 9.5
    # A stretch of soft edge shows in the 90th percentile, not in the pooled profile.
    soft = scene.truth.astype(np.float64).copy()
    cy, cx = scene.geometry["centre"]
    top = slice(int(cy - scene.geometry["radius"]) - 20, int(cy - scene.geometry["radius"]) + 20)
    from scipy.ndimage import gaussian_filter
    soft[top] = gaussian_filter(scene.truth.astype(np.float64), 3)[top]
    blurred = sc.disk_metrics(soft, scene)
    assert blurred["width_p90"] > 3 and blurred["width_median"] < 1.6


def test_quality_scenes_can_be_quantised_like_the_photos(capsys):
    # The issue's smooth-field reference ("bicubic about 1.3") is nearer an
    # 8-bit input's; --uint8-scenes rounds the synthetic inputs as the photos'
    # are, and reads the 8-bit results as 0-1.
    import quality

    scene = quality.make_scenes(16, 4)[-1]   # the smooth field
    seen = []
    peer = dict(upscaler=lambda image, scale: seen.append(image.dtype) or
                np.kron(image, np.ones((scale, scale), image.dtype)))
    quality.scene_table(scene, [("peer", peer)], None, False, {}, quantise=True)
    quality.scene_table(scene, [("peer", peer)], None, False, {})
    assert seen == [np.uint8, np.uint8, np.float32, np.float32]  # twice each: run_method
    tables = capsys.readouterr().out.split("smooth field")
    assert len(tables) == 3
    # Nearest-neighbour blocks, read as 0-1 either way: PSNRs within 0.1 dB.
    psnr = [float(t.split("peer")[1].split()[1]) for t in tables[1:]]
    assert 30 < psnr[0] < 40 and abs(psnr[0] - psnr[1]) < 0.1, psnr


def test_per_normal_width_counts_a_missing_crossing_as_the_widest():
    # The median was NaN when one normal of 1024 had no crossing, and the 90th
    # percentile NaN (inf * 0 in the interpolation) past 10 % of them.
    import _scenes as sc

    scene = sc.disk_scene(32, 8)
    faint = scene.truth.astype(np.float64).copy()
    cy, cx = scene.geometry["centre"]
    y, x = np.mgrid[0:scene.size, 0:scene.size] + 0.5
    angle = np.arctan2(y - cy, x - cx)
    # 15 % of the circle at 85 % contrast: those normals never reach 90 %.
    wedge = (angle > 0) & (angle < 0.3 * np.pi)
    faint[wedge] = sc.BACKGROUND + 0.85 * (faint[wedge] - sc.BACKGROUND)
    metrics = sc.disk_metrics(faint, scene)
    assert np.isfinite(metrics["width_median"]) and metrics["width_median"] < 1.6
    assert metrics["width_p90"] == np.inf


def test_gradient_where_reads_the_gap_at_the_originals_strongest_pixels(monkeypatch, capsys):
    import _scenes as sc
    import gradient_where

    monkeypatch.setattr(sc, "PHOTOS", ("coffee",))
    gradient_where.main(["--scale", "8"])
    row = capsys.readouterr().out.splitlines()[1].split()
    assert row[:2] == ["coffee", "migrate"]
    original_p99, ours_p99, near = float(row[2]), float(row[3]), float(row[-1])
    assert 0 < ours_p99 < original_p99 and 0.1 < near < 0.6


def test_core_ratio_times_every_variant_and_turns_the_additions_off(rng):
    import core_ratio
    from pixmig_cl.upsample import MigrateParams

    image = (rng.random((12, 14, 3)) * 255).astype(np.uint8)
    times = core_ratio.measure(image, 2, 2)
    assert list(times) == list(core_ratio.VARIANTS)
    assert all(len(values) == 2 and min(values) > 0 for values in times.values())
    # Every field it sets exists, and the core really differs from the default.
    assert set(core_ratio.CORE) <= set(vars(MigrateParams()))
    core = pixmig_cl.upsample(image, 2, **core_ratio.CORE)
    assert (core != pixmig_cl.upsample(image, 2)).any()


def test_quality_noisy_scenes_are_seeded_have_their_sigma_and_bicubic_is_the_reference(capsys):
    """The noisy scenes (robustness, not issue 6): the same seed gives the same input,
    the noise before clipping has the stated sigma, the truth stays clean, and the
    false texture of bicubic against itself is exactly 1."""
    import _scenes as sc
    import quality

    scenes = quality.make_noisy_scenes(32, 4)
    again = quality.make_noisy_scenes(32, 4)
    assert [(s.kind, s.levels) for s in scenes] == [("noisy_smooth", 2), ("noisy_smooth", 5),
                                                    ("noisy_disk", 5)]
    clean = {"noisy_smooth": sc.smooth_scene(32, 4), "noisy_disk": sc.disk_scene(32, 4)}
    for scene, same in zip(scenes, again):
        np.testing.assert_array_equal(scene.input, same.input)
        assert scene.input.dtype == np.float32 and scene.input.shape == (32, 32)
        assert abs(scene.noise.std() / (scene.levels / 255) - 1) < 0.1
        np.testing.assert_array_equal(scene.truth, clean[scene.kind].truth)
        np.testing.assert_allclose(scene.input, np.clip(clean[scene.kind].input + scene.noise,
                                                        0, 1), atol=1e-6)
    assert not np.allclose(scenes[0].noise / 2, scenes[1].noise / 5)   # a seed per sigma

    scene = scenes[1]
    bicubic = pixmig_cl.upsample(scene.input, 4, method="bicubic")
    metrics = quality.measure_scene(bicubic, scene, bicubic)
    assert metrics["false_texture"] == 1.0 and metrics["rmse_ratio"] == 1.0
    assert 2 < metrics["rmse"] < 6                  # levels: about the noise's 5, smoothed
    figures = {}
    peer = dict(upscaler=lambda image, scale: np.kron(image, np.ones((scale, scale),
                                                                     image.dtype)))
    quality.scene_table(scene, [("bicubic", dict(method="bicubic")), ("blocks", peer)], None,
                        False, figures)
    out = capsys.readouterr().out
    assert "smooth field + noise sigma 5 levels: U=4" in out
    row = next(line for line in out.splitlines() if line.startswith("bicubic"))
    assert row.split()[-2:] == ["1.000", "1.000"]             # RMSE and texture / bicubic's
    assert figures[("bicubic", "noise 5 texture")] == 1.0
    assert figures[("blocks", "noise 5 texture")] > 1         # blocks: steps, more texture


def test_robustness_metrics_read_seams_and_out_of_band_grain_and_quick_runs():
    """tools/robustness.py: B_px is 1 on a ramp and > 1 with steps on the 8-input-px
    JPEG grid, oob is 0 for identical outputs and only counts what lies above the
    input's Nyquist, the grain is seeded and grey, and --quick runs end to end."""
    import subprocess

    import robustness as rb

    x = np.arange(64.0)
    ramp = 0.5 * x                                   # 2x output of a 32 px input
    stepped = ramp + 10 * (x // 16)                  # + a step every 8 input px
    for row, expected in ((ramp, 1.0), (stepped, 21.0)):   # (0.5 + 10) / 0.5
        image = np.repeat((row[None, :] + row[:, None])[..., None], 3, axis=2)
        assert rb.seam_ratio(image, 2) == pytest.approx(expected)
    blocks = np.kron(np.arange(16.0).reshape(4, 4), np.ones((8, 8))) + x[:32] / 100
    assert rb.seam_ratio(blocks, 1) > 50             # U=1: steps only on the grid

    out = np.random.default_rng(3).random((64, 48)) * 255
    assert rb.out_of_band_rms(out - out, 4) == 0
    assert rb.out_of_band_rms(np.full((64, 48), 7.0), 4) == 0
    assert rb.out_of_band_rms(np.sin(2 * np.pi * x / 32)[None, :] * np.ones((64, 1)), 4) < 1e-9
    checker = (-1.0) ** (x[:, None] + x[None, :48])  # at Nyquist of the output, RMS 1
    assert rb.out_of_band_rms(checker, 4) == pytest.approx(1.0)
    mask = np.ones((64, 48), bool)
    assert rb.flat_out_of_band_rms(out - out, 2, mask) == (0.0, 12)
    assert np.isnan(rb.flat_out_of_band_rms(out, 2, ~mask)[0])

    grey = np.full((40, 40, 3), 120.0)
    noisy = rb.add_luma_grain(grey, 6, seed=1)
    np.testing.assert_array_equal(noisy, rb.add_luma_grain(grey, 6, seed=1))
    assert (noisy[..., 0] == noisy[..., 2]).all() and 5 < noisy[..., 0].std() < 7

    tools = Path(__file__).resolve().parent.parent / "tools"
    done = subprocess.run([sys.executable, str(tools / "robustness.py"), "--quick"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    for title in ("JPEG inputs", "JPEG seams at 4x: B_px", "grain inputs", "grain at 4x: oob"):
        assert title in done.stdout, done.stdout
    assert "migrate, noise=4/255" in done.stdout and "estimate_noise x255" in done.stdout


def test_corner_cut_reads_little_for_a_sharp_corner_and_0_41_r_for_a_rounded_one():
    # A corner rounded with radius r has its boundary r (sqrt 2 - 1) inside the
    # vertex along the bisector; the true square's anti-aliasing alone reads little.
    import _scenes as sc
    import quality

    scene = sc.square_scene(32, 8)
    sharp = quality.corner_cuts(scene.truth, scene)
    assert np.all(np.abs(sharp) < 0.7), sharp
    geometry, radius = scene.geometry, 12.0

    def rounded(y, x):
        signed, _ = sc.square_distances(y, x, geometry)
        inner = np.clip(signed + radius, 0, None)          # beyond the inset square's sides
        outside = np.hypot(*np.sort(inner, axis=0)[-2:]) > radius
        return np.where(outside, sc.BACKGROUND, sc.FOREGROUND)

    cuts = quality.corner_cuts(sc.render(rounded, scene.size), scene)
    assert np.allclose(cuts, radius * (np.sqrt(2) - 1), atol=0.35), cuts
    flat = np.full_like(scene.truth, sc.BACKGROUND)         # no square: never crossed
    assert np.all(np.isnan(quality.corner_cuts(flat, scene)))


def test_contour_distance_of_two_concentric_circles_is_their_gap():
    import _scenes as sc
    import quality

    size, centre = 160, (80.3, 79.6)

    def disk(radius):
        return sc.render(lambda y, x: np.where(np.hypot(y - centre[0], x - centre[1]) < radius,
                                               0.2, 0.8), size)

    distances = quality.contour_distances(disk(50), disk(51.5), 0.5)
    assert abs(np.sqrt(np.mean(distances ** 2)) - 1.5) < 0.1
    assert np.all(np.abs(distances - 1.5) < 0.25)
    assert np.all(quality.contour_distances(disk(50), disk(50), 0.5) < 1e-9)
    # A picture with no contour at all is infinitely far from the truth's.
    assert np.isinf(quality.contour_distances(np.full((size, size), 0.8), disk(50), 0.5)).all()


def test_text_scene_is_ink_on_paper_and_its_own_truth_reads_exact(monkeypatch):
    import quality
    from PIL import ImageFont

    scene = quality.text_scene(4)
    if scene is None:
        pytest.skip("Pillow cannot scale its built-in font here")
    truth = scene.truth
    assert truth.shape[0] % 4 == 0 and truth.shape[1] % 4 == 0
    assert truth.min() < quality.TEXT_INK + 0.05 and truth.max() == pytest.approx(
        quality.TEXT_PAPER, abs=1e-6)
    assert 0.05 < np.mean(truth < 0.5) < 0.4                 # ink covers part of it
    exact = quality.text_metrics(truth, scene)
    assert exact["contour_rms"] == 0 and exact["psnr"] == np.inf
    blurred = quality.text_metrics(np.kron(scene.input, np.ones((4, 4), np.float32)), scene)
    assert 0.5 < blurred["contour_rms"] < 4 and 10 < blurred["psnr"] < 30
    # Pillow < 10.1 takes no size: the scene is left out, not drawn in a bitmap font.
    def old_load_default():
        raise AssertionError("not reached")
    monkeypatch.setattr(ImageFont, "load_default", lambda: old_load_default())
    assert quality.text_scene(4) is None


def test_quality_prints_the_corner_and_text_figures(capsys):
    import quality

    quality.main(["--quick", "--scales", "4", "--scenes", "square", "text", "--no-photos",
                  "--methods", "bicubic", "migrate"])
    out = capsys.readouterr().out
    assert "corner cut px (4 corners)" in out
    shapes = out.split("extra shape figures at U=4")[1]
    for row in ("corner cut, unsigned, mean of 4 corners", "50 % contour distance RMS", "PSNR dB"):
        line = next(line for line in shapes.splitlines() if row in line)
        assert line.count("*") >= 1, line                    # bicubic is its own reference


def test_twocolour_snap_is_identity_at_k_1_keeps_flat_flat_and_back_projects(rng):
    import _scenes as sc
    import twocolour_tradeoff as tc

    image = rng.random((12, 10)).astype(np.float32)
    result = sc.as_unit_float(pixmig_cl.upsample(image, 4, method="bicubic"))
    result = np.clip(result, 0, 1)
    assert np.allclose(tc.snap(result, image, 4, k=1.0, rounds=0), result, atol=1e-6)
    flat = np.full((12, 10), 0.3, np.float32)
    assert np.allclose(tc.snap(np.full((48, 40), 0.3), flat, 4, k=3.0), 0.3, atol=1e-6)
    # Rounds pull the block means onto the input.
    before = np.abs(sc.area_downsample(result, 4) - image).max()
    after = np.abs(sc.area_downsample(tc.snap(result, image, 4, k=1.0), 4) - image).max()
    assert after < 0.5 * before
    # Snapping steepens a soft two-colour step where the window spans the contrast.
    step = np.where(np.arange(10) < 5, 0.1, 0.9).astype(np.float32)[None].repeat(12, 0)
    soft = np.clip(sc.as_unit_float(pixmig_cl.upsample(step, 4, method="bicubic")), 0, 1)
    snapped = tc.snap(soft, step, 4, k=3.0, low=0.3, high=0.5, rounds=0)
    assert np.abs(np.diff(snapped, axis=1)).max() > 1.5 * np.abs(np.diff(soft, axis=1)).max()
