"""Issue 6: honest edge election (kernels/election.cl), the rank's handling of
non-elected springs, and fidelity feedback (kernels/fidelity.cl), against the
float64 references in tests/reference/election.py; plus focused quality guards.

Stated tolerances: election flags are exact except for springs whose test is
within 1e-5 of its threshold in float64 (float32 rounding may go either way:
those are tried both ways and the gated strengths compared where both agree);
gated strengths are exact (a copy or a negation); fidelity_update agrees to
2e-6 absolute (a float32 sum of at most 64 values in 0-1 and one multiply-add).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import stages
from pixmig_cl.upsample import PRESETS, MigrateParams, _spring_table

from .patterns import SHAPES, structured, upload
from .reference import election as ref
from .reference import springs as ref_springs

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))


def device_election(rt, colour, floor, peak, reach, strength_h, strength_v):
    rows, cols, channels = colour.shape
    springs = stages.SpringBuffers(upload(rt, strength_h.astype(np.float32)),
                                   upload(rt, strength_v.astype(np.float32)), None, None)
    stages.elect_springs(rt, upload(rt, colour.astype(np.float32)), springs, rows, cols,
                         channels, floor, peak, reach)
    return (stages.from_device(rt, springs.strength_h, (rows, cols - 1), np.float32),
            stages.from_device(rt, springs.strength_v, (rows - 1, cols), np.float32))


def check_election(rt, colour, floor, peak, reach, rng, what):
    """Compare with the reference wherever float32 rounding cannot change the result.

    A spring whose election is unsure (ref.elect) is tried both ways; the
    gated strengths are compared where both give the same answer, which must
    be most of the springs.  Returns the fraction compared.
    """
    rows, cols = colour.shape[:2]
    # Distinct positive strengths, so a negation is visible.
    sh = 1.0 + rng.random((rows, cols - 1)).astype(np.float32)
    sv = 1.0 + rng.random((rows - 1, cols)).astype(np.float32)
    got_h, got_v = device_election(rt, colour, floor, peak, reach, sh, sv)
    fh, fv, uh, uv = ref.elect(colour, floor, peak)
    low_h, low_v = ref.gate(fh & ~uh, fv & ~uv, sh, sv, reach)
    high_h, high_v = ref.gate(fh | uh, fv | uv, sh, sv, reach)
    sure_h, sure_v = low_h == high_h, low_v == high_v
    compared = (sure_h.sum() + sure_v.sum()) / max(sure_h.size + sure_v.size, 1)
    assert compared >= 0.5, f"{what}: only {compared:.0%} of the springs are decided"
    np.testing.assert_array_equal(got_h[sure_h], low_h[sure_h].astype(np.float32),
                                  err_msg=f"{what} h")
    np.testing.assert_array_equal(got_v[sure_v], low_v[sure_v].astype(np.float32),
                                  err_msg=f"{what} v")
    return compared


@pytest.mark.parametrize("reach", [0, 1, 2])
@pytest.mark.parametrize("shape", SHAPES + [(1, 6), (6, 1), (16, 15)])
def test_election_random(rt, rng, shape, reach):
    for channels in (1, 3):
        colour = rng.random(shape + (channels,), dtype=np.float32)
        check_election(rt, colour, 0.05, 1.5, reach, rng, f"random {shape}x{channels}")


@pytest.mark.parametrize("channels", [1, 3])
@pytest.mark.parametrize("shape", [(9, 6), (13, 17), (16, 16)])
def test_election_structured(rt, rng, shape, channels):
    images = structured(*shape, channels)
    fully = 0
    for name, colour in images.items():
        for floor, peak in ((0.02, 3.0), (0.3, 1.0)):
            fully += check_election(rt, colour, floor, peak, 1, rng, f"{name} {shape}") == 1.0
    # Most structured cases have no float32-ambiguous spring at all.
    assert fully >= len(images), f"only {fully} of {2 * len(images)} cases fully compared"


def test_rank_negative_strengths(rt, rng):
    """A negated (not elected) spring is weak but counts by magnitude for the others."""
    from .test_springs import run_assign

    rows, cols = 11, 9
    sh = rng.random((rows, cols - 1)) * 4
    sv = rng.random((rows - 1, cols)) * 4
    sh[rng.random(sh.shape) < 0.4] *= -1
    sv[rng.random(sv.shape) < 0.4] *= -1
    table = _spring_table(MigrateParams(), 4)
    got_h, got_v = run_assign(rt, sh, sv, table)
    want_h, want_v = ref_springs.assign_springs(sh.astype(np.float32), sv.astype(np.float32), table)
    np.testing.assert_allclose(got_h, want_h, atol=1e-5)
    np.testing.assert_allclose(got_v, want_v, atol=1e-5)
    assert np.all(got_h[sh < 0][:, 3] == 1.0) and np.all(got_v[sv < 0][:, 3] == 1.0)


@pytest.mark.parametrize("sub", [1, 2, 4])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_fidelity_update_reference(rt, rng, sub, channels):
    rows, cols = 7, 10
    source = rng.random((rows, cols, channels), dtype=np.float32)
    current = rng.random((rows, cols, channels), dtype=np.float32)
    render = rng.random((rows * sub, cols * sub, channels), dtype=np.float32)
    for src in (source, structured(rows, cols, channels)["disk"]):
        out = stages.fidelity_update(rt, upload(rt, src), upload(rt, current),
                                     upload(rt, render), rows, cols, channels, sub, 0.75)
        got = stages.from_device(rt, out, (rows, cols, channels), np.float32)
        want = ref.fidelity_update(src, current, render, sub, 0.75)
        np.testing.assert_allclose(got, want, rtol=0, atol=2e-6)


# ------------------------------------------------------------ focused guards

def _device_params(rt, colour, params, scale):
    rows, cols, channels = colour.shape
    buf = upload(rt, colour.astype(np.float32))
    gradient = stages.sobel_gradient(rt, buf, rows, cols, channels)
    springs = stages.spring_strength(rt, gradient, rows, cols)
    stages.elect_springs(rt, buf, springs, rows, cols, channels, params.edge_floor,
                         params.edge_peak, params.edge_reach)
    stages.assign_springs(rt, springs, rows, cols, _spring_table(params, scale))
    return (stages.from_device(rt, springs.params_h, (rows, cols - 1, 4), np.float32),
            stages.from_device(rt, springs.params_v, (rows - 1, cols, 4), np.float32))


def test_gently_shaded_field_elects_no_top_springs(rt):
    """A smooth shaded field (steps far below the floor, no peaks) has every spring weak."""
    r, c = np.mgrid[0:24, 0:24] / 24.0
    field = 0.3 + 0.4 * np.exp(-((r - 0.4) ** 2 + (c - 0.6) ** 2) / 0.08)
    params = PRESETS["default"]
    ph, pv = _device_params(rt, field[:, :, None], params, 8)
    assert np.all(ph[..., 0] == 8) and np.all(pv[..., 0] == 8)
    # Without the election the rank elects its top springs there (the false texture).
    off = MigrateParams(edge_floor=0.0, edge_peak=0.0)
    from .patterns import device_springs
    _, host = device_springs(rt, field[:, :, None].astype(np.float32), _spring_table(off, 8))
    assert np.any(host["params_h"][..., 0] < 1)


def test_step_edge_still_elected(rt):
    c = np.arange(16)[None, :].repeat(12, 0)
    step = np.where(c >= 8, 0.8, 0.2)[:, :, None]
    ph, _ = _device_params(rt, step, PRESETS["default"], 8)
    assert np.all(ph[2:-2, 7, 0] == pytest.approx(0.1))      # the crossing springs collapse
    assert np.all(ph[:, :5, 0] == 8) and np.all(ph[:, 10:, 0] == 8)


def test_thesis_preset_has_no_issue6_additions():
    thesis = PRESETS["thesis"]
    assert (thesis.edge_floor, thesis.edge_peak, thesis.fidelity) == (0.0, 0.0, 0)
    assert (thesis.rank_top, thesis.rank_mid, thesis.tether, thesis.pinned) == (0.2, 0.5, 0.0, 0)
    assert thesis.spring_magnitude and thesis.angular_along_gradient  # Eq. 4.3 and 4.6 as written


@pytest.fixture(scope="module")
def scenes():
    import quality

    return {s.kind: s for s in quality.make_scenes(32, 8)}


def test_smooth_field_gradient_ratio(scenes):
    """No false Voronoi texture: blurred p99.9 gradient within 1.35x of the truth's at 8x."""
    import quality

    s = scenes["smooth"]
    out = pixmig_cl.upsample(s.input, 8)
    assert quality.blurred_gradient_ratio(out, s.truth) <= 1.35
    thesis = pixmig_cl.upsample(s.input, 8, preset="thesis")
    assert quality.blurred_gradient_ratio(thesis, s.truth) > 1.5


def test_fidelity_improves_back_projection(scenes):
    """Node-colour feedback: the output area-downsamples closer to the input, in range."""
    import _scenes as sc

    s = scenes["disk"]
    # Without the sub-pixel anchors (test_subpixel.py), whose placement alone
    # already brings this disk's back-projection to 48 dB.
    # The output-level back-projection (off here) is tested in test_backproject.py.
    on = pixmig_cl.upsample(s.input, 8, anchor=0.0, fidelity=2,
                            backproject=0).astype(np.float64)
    off = pixmig_cl.upsample(s.input, 8, fidelity=0, anchor=0.0,
                             backproject=0).astype(np.float64)
    bp = lambda out: sc.psnr(sc.area_downsample(out, 8), s.input)  # noqa: E731
    assert bp(on) >= bp(off) + 1.0
    assert on.min() >= s.input.min() - 1e-6 and on.max() <= s.input.max() + 1e-6


def test_bright_line_keeps_contrast(scenes):
    """A bright line one input pixel wide at 15 deg keeps >= 85 % of its contrast at 8x
    (0.70 without the fidelity feedback)."""
    import quality

    s = scenes["bright_line"]
    m = quality.bright_line_metrics(pixmig_cl.upsample(s.input, 8), s)
    truth = quality.bright_line_metrics(s.truth, s)
    assert m["contrast"] / truth["contrast"] >= 0.85
