"""Issue 6: sub-pixel edge placement (kernels/subpixel.cl and the anchor term of
kernels/forces.cl's relax_step) against the float64 references in
tests/reference/subpixel.py and tests/reference/forces.py; plus focused
quality guards.

Stated tolerances: edge_anchors agrees with the reference to 1e-6 in A (unit
normals from the same float32 tangents; measured 1.5e-7) and to 2e-5 px +
1e-6 relative in b (k times a float32 dot product of a unit normal with a
crossing point tens to hundreds of px from the origin: a few ulp; measured
1.6e-4 at |b| = 1070 on a 40x40 lattice at U = 16, 1.5e-7 relative), except at
nodes where a gate of the estimate (contrast floor, fraction range,
monotonicity) is within 1e-5 of its threshold in float64, which float32 may
decide either way.  One relaxation step with anchors agrees to the existing
step tolerance of tests/test_forces.py (the anchor force adds rounding of
b - A p, ~1e-5 px, times dt^2).
"""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl import stages
from pixmig_cl.upsample import PRESETS, MigrateParams, _relax_settings

from .patterns import structured, upload
from .reference import forces as ref_forces
from .reference import subpixel as ref
from .test_forces import check_two_steps, lattice_case, run_steps

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))

A_ATOL = 1e-6
B_ATOL, B_RTOL = 2e-5, 1e-6
GATE_MARGIN = 1e-5


def elected_springs(rt, colour, params):
    """The device colour buffer and its springs, elected as migrate elects them."""
    rows, cols, channels = colour.shape
    buf = upload(rt, colour)
    gradient = stages.sobel_gradient(rt, buf, rows, cols, channels)
    springs = stages.spring_strength(rt, gradient, rows, cols)
    stages.elect_springs(rt, buf, springs, rows, cols, channels, params.edge_floor,
                         params.edge_peak, params.edge_reach)
    return buf, springs


def device_anchors(rt, colour, scale, params):
    """Device anchors plus the inputs the reference needs (flags, tangents)."""
    colour = np.ascontiguousarray(colour, np.float32)
    rows, cols, channels = colour.shape
    buf, springs = elected_springs(rt, colour, params)
    anchor = stages.edge_anchors(rt, buf, springs, rows, cols, channels, scale,
                                 params.anchor_gap, params.anchor, params.edge_floor)
    host = dict(
        anchor=stages.from_device(rt, anchor, (rows, cols, 8), np.float32),
        elected_h=stages.from_device(rt, springs.elected_h, (rows, cols - 1), np.uint8),
        elected_v=stages.from_device(rt, springs.elected_v, (rows - 1, cols), np.uint8),
        tangent_h=stages.from_device(rt, springs.tangent_h, (rows, cols - 1, 2), np.float32),
        tangent_v=stages.from_device(rt, springs.tangent_v, (rows - 1, cols, 2), np.float32))
    return host


def check_anchors(rt, colour, scale, params, what):
    got = device_anchors(rt, colour, scale, params)
    want, margin = ref.edge_anchors(colour.astype(np.float32), got["elected_h"],
                                    got["elected_v"], got["tangent_h"], got["tangent_v"],
                                    scale, params.anchor_gap, params.anchor, params.edge_floor)
    keep = margin >= GATE_MARGIN
    assert keep.mean() > 0.8, what
    np.testing.assert_allclose(got["anchor"][keep][:, :3], want[keep][:, :3], rtol=0,
                               atol=A_ATOL, err_msg=f"{what}: A")
    np.testing.assert_allclose(got["anchor"][keep][:, 3:5], want[keep][:, 3:5], rtol=B_RTOL,
                               atol=B_ATOL, err_msg=f"{what}: b")
    assert not got["anchor"][..., 5:].any()
    return got, want


@pytest.mark.parametrize("scale", [2, 4, 8])
@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("shape", [(2, 2), (3, 5), (9, 6), (13, 17), (20, 18)])
def test_edge_anchors_reference_random(rt, rng, shape, channels, scale):
    params = replace(MigrateParams(), edge_floor=0.02, edge_peak=1.2, anchor=1.5,
                     anchor_gap=0.1)
    colour = rng.random(shape + (channels,), dtype=np.float32)
    # Smooth it a little so that some windows pass the estimate's gates.
    if min(shape) > 2:
        colour = (colour + np.roll(colour, 1, 0) + np.roll(colour, 1, 1)) / 3
    got, _ = check_anchors(rt, colour, scale, params, f"random {shape}x{channels} U={scale}")
    if min(shape) >= 6:  # the tiny lattices have no window that passes the gates
        assert np.any(got["anchor"][..., 0] != 0), "nothing anchored: the comparison is empty"


@pytest.mark.parametrize("channels", [1, 3])
@pytest.mark.parametrize("shape", [(9, 6), (13, 17), (16, 16)])
def test_edge_anchors_reference_structured(rt, shape, channels):
    params = PRESETS["default"]
    anchored = 0
    for name, colour in structured(*shape, channels).items():
        got, _ = check_anchors(rt, colour, 8, params, f"{name} {shape}")
        anchored += int(np.any(got["anchor"][..., 0] != 0))
    assert anchored >= 3          # the steps and the disk have anchored nodes


def test_a_gradient_across_the_spring_falls_back_to_its_axis(rt):
    """An elected spring whose gradient has no component along it (here every
    tangent set along its own spring) takes the spring's axis as the edge
    normal (kernels/subpixel.cl): compared with the reference, and the anchors
    differ from the ones the real tangents give."""
    params = PRESETS["default"]
    # A diagonal edge: its real normals are at 45 degrees, the fallback's on the axes.
    colour = np.ascontiguousarray(structured(12, 12, 1)["diagstep"] * 0.8 + 0.1, np.float32)
    rows, cols, channels = colour.shape
    buf, springs = elected_springs(rt, colour, params)
    real = stages.from_device(rt, stages.edge_anchors(rt, buf, springs, rows, cols, channels,
                                                      8, params.anchor_gap, params.anchor,
                                                      params.edge_floor),
                              (rows, cols, 8), np.float32)
    along_h = np.tile(np.float32([1, 0]), (rows, cols - 1, 1))      # along each spring
    along_v = np.tile(np.float32([0, 1]), (rows - 1, cols, 1))
    springs.tangent_h, springs.tangent_v = upload(rt, along_h), upload(rt, along_v)
    got = stages.from_device(rt, stages.edge_anchors(rt, buf, springs, rows, cols, channels,
                                                     8, params.anchor_gap, params.anchor,
                                                     params.edge_floor),
                             (rows, cols, 8), np.float32)
    elected_h = stages.from_device(rt, springs.elected_h, (rows, cols - 1), np.uint8)
    elected_v = stages.from_device(rt, springs.elected_v, (rows - 1, cols), np.uint8)
    assert elected_h.any()
    want, _ = ref.edge_anchors(colour, elected_h, elected_v, along_h, along_v, 8,
                               params.anchor_gap, params.anchor, params.edge_floor)
    np.testing.assert_allclose(got[..., :3], want[..., :3], rtol=0, atol=A_ATOL)
    np.testing.assert_allclose(got[..., 3:5], want[..., 3:5], rtol=B_RTOL, atol=B_ATOL)
    anchored = (got[..., 0] != 0) | (got[..., 2] != 0)
    assert anchored.any() and np.all(got[anchored][:, 1] == 0)     # axis normals: A.xy = 0
    assert np.any(real[anchored][:, 1] != 0)                        # the real ones are not


def test_anchor_places_an_edge_inside_a_pixel(rt):
    """A vertical step whose true position is 0.3 of the way into pixel 6: the
    crossing is 6 - 0.5 + 0.3 = 5.8 in node units, x_e = (5.8 + 0.5) U - 0.5 in
    output px (U = 8).  Springs 5-6 and 6-7 both cross it (both are elected), so
    node 5 is held at x_e - gap, node 7 at x_e + gap, and node 6 (the mixed
    pixel, the far end of one and the near end of the other) on x_e itself;
    no other node is anchored."""
    rows, cols, scale, low, high = 8, 12, 8, 0.2, 0.8
    row = np.full(cols, low)
    row[6] = low + (1 - 0.3) * (high - low)       # 70 % of pixel 6 is bright
    row[7:] = high
    colour = np.repeat(row[None, :, None], rows, 0).astype(np.float32)
    params = PRESETS["default"]
    got = device_anchors(rt, colour, scale, params)["anchor"]
    x_edge = (5.8 + 0.5) * scale - 0.5
    gap, k = params.anchor_gap, params.anchor
    for r in range(rows):
        assert sorted(np.nonzero(got[r, :, 0])[0]) == [5, 6, 7]
        for c, side in ((5, -1), (6, 0), (7, 1)):
            a = got[r, c]
            # A = k n n^T with n = (1, 0): the node's x is held at b.x / A.xx.
            assert a[0] == pytest.approx(k) and abs(a[1]) < 1e-6 and abs(a[2]) < 1e-6
            assert a[3] / a[0] == pytest.approx(x_edge + side * gap, abs=1e-4)


@pytest.mark.parametrize("channels,shape,scale", [(1, (11, 14), 4), (3, (16, 13), 8)])
def test_relax_step_with_anchors(rt, rng, channels, shape, scale):
    """One and two steps of stages.relax with random anchors against the reference."""
    rows, cols = shape
    settings = _relax_settings(replace(MigrateParams(), pinned=1), scale)
    springs, host = lattice_case(rt, rng, shape, channels, scale, "disk")
    n = rng.normal(size=(rows, cols, 2))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    k = rng.uniform(0.2, 2.0, size=(rows, cols))
    level = (ref_forces.homes(rows, cols, scale) * n).sum(-1) + rng.normal(
        scale=scale, size=(rows, cols))
    anchor = np.zeros((rows, cols, 8), np.float32)
    anchor[..., 0] = k * n[..., 0] ** 2
    anchor[..., 1] = k * n[..., 0] * n[..., 1]
    anchor[..., 2] = k * n[..., 1] ** 2
    anchor[..., 3] = k * n[..., 0] * level
    anchor[..., 4] = k * n[..., 1] * level
    anchor[rng.random((rows, cols)) < 0.3] = 0            # some nodes without anchor
    home = ref_forces.homes(rows, cols, scale)
    p0 = (home + rng.normal(scale=0.3 * scale, size=home.shape)).astype(np.float32)

    p1 = check_two_steps(rt, springs, host, p0, settings, anchor=anchor)
    # The anchors matter: without them the step differs.
    plain = run_steps(rt, springs, p0, settings, 1)[1]
    assert np.abs(plain - p1).max() > 1e-3


def test_thesis_preset_has_no_anchor():
    assert PRESETS["thesis"].anchor == 0.0
    assert PRESETS["default"].anchor > 0


def test_no_election_no_anchor(rt):
    """With the election off (edge_floor = edge_peak = 0) there are no elected
    springs to anchor: the result equals anchor = 0 exactly."""
    colour = structured(12, 12, 1)["disk"][..., 0]
    a = pixmig_cl.upsample(colour, 4, edge_floor=0.0, edge_peak=0.0)
    b = pixmig_cl.upsample(colour, 4, edge_floor=0.0, edge_peak=0.0, anchor=0.0)
    np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------ focused guards

@pytest.fixture(scope="module")
def scenes():
    import _scenes as sc

    # The goal scenes of tools/quality.py (64 px inputs).  On a 32 px disk (radius
    # about 10 input px) the home pull frees less of the curved edge: 16x width
    # 1.95 px there (docs/BENCHMARKS.md).
    return {(s.kind, s.scale): s for u in (8, 16)
            for s in (sc.disk_scene(64, u), sc.square_scene(64, u))}


def test_rotated_square_stays_straight_and_in_place(scenes):
    """A square rotated 20 deg at 8x: every side's 50 % contour straight within
    0.2 px RMS and within 0.3 px RMS of the true sides: 0.15 / 0.15 px.  Without
    the anchors 0.22 / 0.28 px (0.39 / 0.47 with the back-projection unfocused
    too: its focus straightens the edges it corrects)."""
    import quality

    s = scenes[("square", 8)]
    on = quality.square_extra(pixmig_cl.upsample(s.input, 8).astype(np.float64), s)
    assert max(on["crooked"]) <= 0.2 and on["disp_rms"] <= 0.3
    off = quality.square_extra(pixmig_cl.upsample(s.input, 8, anchor=0.0).astype(np.float64), s)
    assert max(off["crooked"]) > 0.2 and off["disp_rms"] > on["disp_rms"] + 0.08
    bare = quality.square_extra(pixmig_cl.upsample(s.input, 8, anchor=0.0,
                                                   backproject_focus=False).astype(np.float64), s)
    assert max(bare["crooked"]) > 0.3 and bare["disp_rms"] > 0.4


def test_disk_keeps_its_radius(scenes):
    """The disk's 50 % contour within 0.3 px RMS of the circle at 8x (the
    unanchored lattice shrinks it: -0.38 px, -0.53 px with the back-projection
    unfocused too)."""
    import _scenes as sc

    s = scenes[("disk", 8)]
    on = sc.disk_metrics(pixmig_cl.upsample(s.input, 8).astype(np.float64), s)
    assert on["contour_rms"] <= 0.3 and abs(on["displacement"]) <= 0.3
    off = sc.disk_metrics(pixmig_cl.upsample(s.input, 8, anchor=0.0).astype(np.float64), s)
    assert off["displacement"] < -0.3


def test_disk_edge_width_at_8x_on_the_issues_scale(scenes):
    """Median 10-90 % width over the disk's normals at most 1.6 px at 8x, the
    scale on which the truth reads the issue's "1.4" (1.36): measured 1.21
    (1.54 with the anchor at 1 and the back-projection's estimate at scale 2),
    with no long soft stretches: the 90th percentile 1.59 px (4.25 then)."""
    import _scenes as sc

    s = scenes[("disk", 8)]
    metrics = sc.disk_metrics(pixmig_cl.upsample(s.input, 8).astype(np.float64), s)
    assert metrics["width_median"] <= 1.6 and metrics["width_p90"] <= 2.0


def test_disk_edge_width_at_16x(scenes):
    """Median 10-90 % width over the disk's normals at most 1.8 px at 16x:
    measured 1.40 (2.09 with the anchor at 1 and the back-projection's
    estimate at scale 2; ARNet-HDN 1.84).  The 90th percentile is 2.29 px:
    the focus weights sit 4 output px apart at 16x (S = 4) and soften a
    tenth of the normals (1.65 px unfocused, 1.65 with backproject_scale 8)."""
    import _scenes as sc

    s = scenes[("disk", 16)]
    metrics = sc.disk_metrics(pixmig_cl.upsample(s.input, 16).astype(np.float64), s)
    assert metrics["width_median"] <= 1.5 and metrics["width_p90"] <= 2.4


def test_a_longer_time_step_is_cut_into_stable_steps(scenes):
    """With the anchors at 3, time_step 0.6 left 23 % of the nodes jumping by
    the whole max_step every step (the square's crookedness 0.28 px); the step
    is now cut where dt^2 (8k + anchor) reaches 4 - 2 mu dt, and the default
    (0.25 * 11 = 2.75 < 3) is one step as before."""
    import quality
    from pixmig_cl import stages

    assert stages.stable_substeps(1.0 + 3.0 / 8, 0.5, 1.0) == 1
    assert stages.stable_substeps(1.0 + 3.0 / 8, 0.6, 1.0) == 2
    s = scenes[("square", 8)]
    for time_step in (0.6, 0.8):
        settled = pixmig_cl.migrate_lattice(s.input, 8, time_step=time_step)
        later = pixmig_cl.migrate_lattice(s.input, 8, time_step=time_step, iterations=51)
        assert np.abs(later - settled).max() < 0.05
        result = pixmig_cl.upsample(s.input, 8, time_step=time_step).astype(np.float64)
        assert max(quality.square_extra(result, s)["crooked"]) <= 0.2


def test_the_anchors_hold_at_32x():
    """The anchors' stiffness grows with U (`upsample.anchor_at`): at a fixed
    3 the 20-degree square's 50 % contour lay 0.60 px from its sides at 32x
    and was as crooked; now 0.27 / 0.26 px."""
    import _scenes as sc
    import quality
    from pixmig_cl.upsample import anchor_at

    assert (anchor_at(3.0, 2), anchor_at(3.0, 8), anchor_at(3.0, 32)) == (0.75, 3.0, 12.0)
    s = sc.square_scene(32, 32)
    metrics = quality.square_extra(pixmig_cl.upsample(s.input, 32).astype(np.float64), s)
    assert metrics["disp_rms"] <= 0.3 and max(metrics["crooked"]) <= 0.3


def test_the_anchors_do_not_hold_too_hard_at_2x():
    """At 2x a stiffness of 3 bent the square's sides towards the pixel grid
    (0.19 / 0.20 px); in proportion to U it is 0.75 there (0.17 / 0.18 px)."""
    import _scenes as sc
    import quality

    s = sc.square_scene(64, 2)
    metrics = quality.square_extra(pixmig_cl.upsample(s.input, 2).astype(np.float64), s)
    assert metrics["disp_rms"] <= 0.18 and max(metrics["crooked"]) <= 0.185
