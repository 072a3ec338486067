"""kernels/springs.cl (spring_strength, assign_springs) against the float64 reference."""

import numpy as np
import pytest

from pixmig_cl import stages
from pixmig_cl.upsample import MigrateParams, _spring_table

from .patterns import SHAPES, device_springs, structured, upload
from .reference import sobel as ref_sobel
from .reference import springs as ref


def run_strength(rt, gradient, magnitude=False):
    rows, cols, _ = gradient.shape
    s = stages.spring_strength(rt, upload(rt, gradient.astype(np.float32)), rows, cols,
                               magnitude)
    return s, (
        stages.from_device(rt, s.strength_h, (rows, cols - 1), np.float32).astype(np.float64),
        stages.from_device(rt, s.strength_v, (rows - 1, cols), np.float32).astype(np.float64),
        stages.from_device(rt, s.tangent_h, (rows, cols - 1, 2), np.float32).astype(np.float64),
        stages.from_device(rt, s.tangent_v, (rows - 1, cols, 2), np.float32).astype(np.float64),
    )


def run_assign(rt, strength_h, strength_v, table):
    rows, cols = strength_h.shape[0], strength_v.shape[1]
    springs = stages.SpringBuffers(upload(rt, strength_h.astype(np.float32)),
                                   upload(rt, strength_v.astype(np.float32)), None, None)
    stages.assign_springs(rt, springs, rows, cols, table)
    return (stages.from_device(rt, springs.params_h, (rows, cols - 1, 4), np.float32)
            .astype(np.float64),
            stages.from_device(rt, springs.params_v, (rows - 1, cols, 4), np.float32)
            .astype(np.float64))


def sign_ambiguous(gradient, vertical):
    """Springs whose ends' gradients are nearly orthogonal: float32 may pick ga-gb vs ga+gb."""
    ga = gradient[:-1, :] if vertical else gradient[:, :-1]
    gb = gradient[1:, :] if vertical else gradient[:, 1:]
    dot = (ga * gb).sum(axis=2)
    norms = np.linalg.norm(ga, axis=2) * np.linalg.norm(gb, axis=2)
    return np.abs(dot) < 1e-4 * norms


def check_strength(rt, gradient, what, magnitude=False):
    gradient = gradient.astype(np.float32).astype(np.float64)
    _, got = run_strength(rt, gradient, magnitude)
    want = ref.spring_strength(gradient, magnitude)
    # strength: one float32 add and an exact halving: correctly rounded, rtol 1e-6
    # (with `magnitude`, two float32 hypotenuses as well: 1e-6 still, measured ~2e-7).
    for g, w, name in zip(got[:2], want[:2], ("strength_h", "strength_v")):
        np.testing.assert_allclose(g, w, rtol=1e-6, atol=1e-12, err_msg=f"{what} {name}")
    # tangent: unit vector from a float32 sum and sqrt: atol 1e-6 per component;
    # springs whose end gradients are within 1e-4 of orthogonal are excluded.
    for g, w, vertical, name in ((got[2], want[2], 0, "tangent_h"), (got[3], want[3], 1, "tangent_v")):
        keep = ~sign_ambiguous(gradient, vertical)
        np.testing.assert_allclose(g[keep], w[keep], rtol=0, atol=1e-6, err_msg=f"{what} {name}")


@pytest.mark.parametrize("shape", SHAPES + [(24, 21), (1, 5), (6, 1)])
@pytest.mark.parametrize("magnitude", [False, True])
def test_strength_random_gradient(rt, rng, shape, magnitude):
    gradient = rng.normal(size=shape + (2,)) * 3
    gradient[rng.random(shape) < 0.1] = 0.0          # some zero gradients: tangent 0
    check_strength(rt, gradient, str(shape), magnitude)


@pytest.mark.parametrize("magnitude", [False, True])
@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("shape", SHAPES)
def test_strength_structured(rt, shape, channels, magnitude):
    for name, colour in structured(*shape, channels).items():
        check_strength(rt, ref_sobel.sobel_gradient(colour), f"{name} {shape}x{channels}",
                       magnitude)


def test_the_magnitude_rule_scores_springs_along_an_edge_too(rt):
    """An edge two columns wide, gradient (3, 4): the component along the spring
    gives horizontal springs 3 and vertical ones 4; Eq. 4.3's magnitude gives
    every spring on the edge 5 and half that to one with an end on it (exact)."""
    gradient = np.zeros((5, 6, 2))
    gradient[:, 2:4] = (3.0, 4.0)                    # |G| = 5 on the edge's two columns
    _, (sh, sv, _, _) = run_strength(rt, gradient)
    _, (mh, mv, _, _) = run_strength(rt, gradient, magnitude=True)
    assert sh[0, 2] == 3.0 and sv[0, 2] == 4.0       # the components along each spring
    assert mh[0, 2] == 5.0 and mv[0, 2] == 5.0 and mh[0, 1] == 2.5  # the mean magnitude


def test_spring_magnitude_reaches_the_lattice():
    import pixmig_cl

    image = np.zeros((10, 12), np.float32)
    image[:, 6:] = 1.0
    plain = pixmig_cl.upsample(image, 4, preset="thesis", spring_magnitude=False)
    literal = pixmig_cl.upsample(image, 4, preset="thesis")
    assert not np.array_equal(plain, literal)


def test_tangent_zero_when_gradient_cancels(rt):
    # Opposite gradients align to ga - gb (not ga + gb = 0); exactly zero ones give 0.
    gradient = np.zeros((2, 3, 2))
    gradient[0, 0] = (1.0, 0.0)
    gradient[0, 1] = (-1.0, 0.0)
    _, (sh, sv, th, tv) = run_strength(rt, gradient)
    np.testing.assert_allclose(th[0, 0], (0.0, 1.0), atol=1e-7)     # perpendicular to x
    np.testing.assert_array_equal(th[1], 0.0)                        # flat: no tangent
    np.testing.assert_array_equal(sh[0], (1.0, 0.5))


def check_assign(rt, strength_h, strength_v, table, what):
    strength_h = strength_h.astype(np.float32).astype(np.float64)
    strength_v = strength_v.astype(np.float32).astype(np.float64)
    got_h, got_v = run_assign(rt, strength_h, strength_v, table)
    # The reference uses the nominal table: a rank equal to a threshold in exact
    # arithmetic (e.g. 24/40 == rank_mid 0.6) must fall on the side Table 4.1 says.
    want_h, want_v = ref.assign_springs(strength_h, strength_v, table)
    # rank = small-integer ratio (exact up to float32 rounding), stiffness and
    # damping are copied table entries; the rest-length ramp is one float32
    # multiply-add of values <= U: atol 1e-5 * max(1, U).
    atol = np.array([1e-5 * max(1.0, table["spacing"]), 1e-6, 1e-6, 1e-6])
    for g, w, name in ((got_h, want_h, "params_h"), (got_v, want_v, "params_v")):
        bad = np.abs(g - w) > atol
        assert not bad.any(), (f"{what} {name}: {bad.any(axis=-1).sum()} springs differ, first "
                               f"{np.argwhere(bad.any(axis=-1))[0]}: got {g[bad.any(axis=-1)][0]}, "
                               f"want {w[bad.any(axis=-1)][0]}")


TABLES = {
    "default-U4": _spring_table(MigrateParams(), 4),
    "thesis-U3": _spring_table(MigrateParams(rank_top=0.2, rank_mid=0.5), 3),
    "wide-ramp-U8": dict(rank_top=0.05, rank_mid=0.95, rest_min=0.5, spacing=8,
                         stiffness=2.0, stiffness_weak=0.5, damping=0.9, damping_weak=0.2),
    "floor-U4": _spring_table(MigrateParams(min_strength=1.5), 4),
}


@pytest.mark.parametrize("table", list(TABLES))
@pytest.mark.parametrize("shape", SHAPES + [(24, 24), (1, 5), (6, 1)])
def test_assign_random_strengths(rt, rng, shape, table):
    rows, cols = shape
    # Continuous strengths, and quantised ones (many ties: ">=" counts them).
    for quantised in (False, True):
        sh = rng.random((rows, cols - 1)) * 4
        sv = rng.random((rows - 1, cols)) * 4
        if quantised:
            sh, sv = np.floor(sh), np.floor(sv)
        check_assign(rt, sh, sv, TABLES[table], f"{shape} {table} quantised={quantised}")


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("shape", SHAPES)
def test_pipeline_structured(rt, shape, channels):
    """sobel -> spring_strength -> assign_springs on structured images."""
    table = TABLES["default-U4"]
    rows, cols = shape
    for name, colour in structured(*shape, channels).items():
        gradient = stages.sobel_gradient(rt, upload(rt, colour), rows, cols, channels)
        springs = stages.spring_strength(rt, gradient, rows, cols)
        sh = stages.from_device(rt, springs.strength_h, (rows, cols - 1), np.float32)
        sv = stages.from_device(rt, springs.strength_v, (rows - 1, cols), np.float32)
        want_sh, want_sv, _, _ = ref.spring_strength(ref_sobel.sobel_gradient(colour))
        # Sobel + averaging in float32 of values <= 8: 1e-5 absolute.
        np.testing.assert_allclose(sh, want_sh, atol=1e-5, err_msg=name)
        np.testing.assert_allclose(sv, want_sv, atol=1e-5, err_msg=name)
        check_assign(rt, sh, sv, table, f"{name} {shape}x{channels}")


def test_rank_window_counts(rt):
    # All strengths equal: every rank is 1 (ties count as ">="), so every
    # spring is weak; one strong horizontal spring in the middle of a 9x9
    # lattice has rank 0 and its neighbours see exactly one stronger spring
    # among the 40 others of an interior window.
    rows, cols = 9, 9
    table = TABLES["default-U4"]
    sh, sv = np.ones((rows, cols - 1)), np.ones((rows - 1, cols))
    ph, pv = run_assign(rt, sh, sv, table)
    np.testing.assert_array_equal(ph[..., 3], 1.0)
    np.testing.assert_array_equal(pv[..., 3], 1.0)
    sh[4, 3] = 5.0
    ph, pv = run_assign(rt, sh, sv, table)
    assert ph[4, 3, 3] == 0.0 and ph[4, 3, 0] == np.float32(table["rest_min"])
    # A horizontal neighbour (4, 4) in the interior: 24 same + 16 other = 40 others, all >= 1.
    np.testing.assert_allclose(ph[4, 4, 3], 1.0)
    # Vertical spring (4, 4): midpoint (4.5, 4); spring h(4, 3) midpoint (4, 3.5) is in its window.
    np.testing.assert_allclose(pv[4, 4, 3], 1.0)
    # Now make every other spring 2 and the centre 1: ranks of others = 39/40
    # in the interior (they do not count the centre's 1 as >= 2).
    sh, sv = np.full((rows, cols - 1), 2.0), np.full((rows - 1, cols), 2.0)
    sh[4, 3] = 1.0
    ph, pv = run_assign(rt, sh, sv, table)
    np.testing.assert_allclose(ph[4, 4, 3], 39 / 40, rtol=1e-6)
    np.testing.assert_allclose(pv[4, 4, 3], 39 / 40, rtol=1e-6)    # h(4,3) in v(4,4)'s window
    np.testing.assert_allclose(pv[4, 6, 3], 1.0)                    # (4, 3.5) vs (4.5, 6): too far
    np.testing.assert_allclose(ph[4, 3, 3], 1.0)                    # all 40 others >= 1


@pytest.mark.parametrize("scale", [2, 4, 7])
@pytest.mark.parametrize("channels", [1, 3])
@pytest.mark.parametrize("shape", [(8, 12), (5, 9), (12, 16)])
def test_vertical_step_edge_rest_lengths(rt, shape, channels, scale):
    """Crossing springs get rest_min; springs in flat areas get the spacing U."""
    rows, cols = shape
    edge = cols // 2                                   # columns >= edge are bright
    colour = structured(rows, cols, channels)["vstep"]
    assert np.all(colour[:, edge - 1] != colour[:, edge])
    params = MigrateParams()
    table = _spring_table(params, scale)
    _, host = device_springs(rt, colour, table)
    ph, pv = host["params_h"], host["params_v"]
    # Horizontal springs (i, edge-1) cross the edge: strongest in their window
    # (rank 4/40 in the interior, 2/22 at the top/bottom row) -> rest_min.
    np.testing.assert_array_equal(ph[:, edge - 1, 0], np.float32(params.rest_min))
    np.testing.assert_array_equal(ph[:, edge - 1, 1], np.float32(params.stiffness))
    assert np.all(ph[:, edge - 1, 3] <= params.rank_top)
    # Springs with no gradient component along them (flat areas and every
    # vertical spring) rank 1.0 -> rest U, weak stiffness and damping.
    flat_h = np.ones(cols - 1, bool)
    flat_h[edge - 2:edge + 1] = False                 # the crossing spring and its half-strength neighbours
    np.testing.assert_array_equal(ph[:, flat_h, 0], np.float32(scale))
    np.testing.assert_array_equal(ph[:, flat_h, 1], np.float32(params.stiffness_weak))
    np.testing.assert_array_equal(pv[..., 0], np.float32(scale))
    np.testing.assert_array_equal(pv[..., 2], np.float32(params.damping_weak))


def test_horizontal_step_edge_rest_lengths(rt):
    rows, cols, scale = 10, 7, 4
    colour = structured(rows, cols, 1)["hstep"]
    params = MigrateParams()
    _, host = device_springs(rt, colour, _spring_table(params, scale))
    np.testing.assert_array_equal(host["params_v"][rows // 2 - 1, :, 0], np.float32(params.rest_min))
    np.testing.assert_array_equal(host["params_h"][..., 0], np.float32(scale))


def test_contrast_floor(rt):
    """Springs weaker than min_strength are weak (rank 1) even when locally strongest."""
    rows, cols = 7, 8
    sh = np.full((rows, cols - 1), 0.1)
    sv = np.full((rows - 1, cols), 0.1)
    sh[3, 3] = 1.0                     # locally strongest, but below the floor of 1.5
    sh[3, 5] = 2.0                     # above the floor
    sh[0, 0] = 1.5                     # at the floor exactly: not below it, so ranked
    table = _spring_table(MigrateParams(min_strength=1.5), 4)
    ph, pv = run_assign(rt, sh, sv, table)
    assert ph[0, 0, 3] == 0.0          # the strongest in its window
    assert ph[3, 3, 3] == 1.0 and ph[3, 3, 0] == 4.0 and ph[3, 3, 1] == np.float32(0.3)
    assert ph[3, 5, 3] == 0.0 and ph[3, 5, 0] == np.float32(0.1)
    # The floored spring still counts in its neighbours' windows: h(3, 4)
    # (0.1) sees 1.0 and 2.0 among its 40 others, all >= 0.1 anyway -> 1.0;
    # a 0.1 spring is below the floor too.
    assert np.all(ph[sh < 1.5][..., 3] == 1.0) and np.all(pv[..., 3] == 1.0)
    # Without the floor the 1.0 spring ranks near the top: 1/40 others is stronger.
    ph0, _ = run_assign(rt, sh, sv, _spring_table(MigrateParams(), 4))
    np.testing.assert_allclose(ph0[3, 3, 3], 1 / 40, rtol=1e-6)


@pytest.mark.parametrize("shape", [(1, 2), (2, 1)])
def test_a_lone_spring_has_rank_one(rt, shape):
    """A 1x2 (2x1) lattice has one spring and no others in its window: its rank is
    1.0 by definition (nothing to be stronger than), so it is weak: rest U, weak
    stiffness and damping (Table 4.1), however strong it is."""
    rows, cols = shape
    table = TABLES["default-U4"]
    sh = np.full((rows, cols - 1), 3.0)
    sv = np.full((rows - 1, cols), 3.0)
    check_assign(rt, sh, sv, table, f"lone spring {shape}")
    ph, pv = run_assign(rt, sh, sv, table)
    params = (ph if cols == 2 else pv).reshape(4)
    np.testing.assert_array_equal(params, np.float32([table["spacing"], table["stiffness_weak"],
                                                      table["damping_weak"], 1.0]))
