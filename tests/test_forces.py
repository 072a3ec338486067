"""kernels/forces.cl (the relaxation step) against the float64 reference, through stages.relax."""

from dataclasses import replace

import numpy as np
import pytest

from pixmig_cl import stages
from pixmig_cl.upsample import PRESETS, MigrateParams, _relax_settings, _spring_table

from .patterns import build_with_option, device_springs, random_image, structured, upload
from .reference import forces as ref


def velocity_of(before, after, settings):
    """The velocity state relax_step leaves: the move actually made / dt, in float32."""
    return ((after.astype(np.float32) - before.astype(np.float32))
            / np.float32(settings["time_step"]))


def run_steps(rt, springs, position, settings, iterations):
    """Positions after 0..iterations steps of stages.relax from `position` (velocity 0).

    stages.relax is deterministic (tested below), so the run of k steps
    passes through the states of the shorter runs; consecutive results give
    the velocity state between steps without reaching into the kernels.
    """
    rows, cols, _ = position.shape
    return [position.astype(np.float32)] + [
        run_relax(rt, springs, rows, cols, settings, k, position=position)
        for k in range(1, iterations + 1)]


def run_relax(rt, springs, rows, cols, settings, iterations, position=None):
    if position is not None:
        position = upload(rt, position.astype(np.float32))
    buf = stages.relax(rt, springs, rows, cols, settings, iterations, position=position)
    return stages.from_device(rt, buf, (rows, cols, 2), np.float32)


VARIANTS = {
    "default": MigrateParams(),
    "thesis": PRESETS["thesis"],
    "thesis-turning-pair": replace(PRESETS["thesis"], angular_along_gradient=False),
    "unpinned-mass": replace(MigrateParams(), pinned=0, mass_from_springs=True),
    "no-angular-small-step": replace(MigrateParams(), angular=0.0, max_step=0.25, pinned=1),
    "strong-angular-tight": replace(MigrateParams(), angular=2.0, pinned=0, tether_radius=0.5,
                                    max_offset=1.0, time_step=0.7),
}


def lattice_case(rt, rng, shape, channels, scale, image="random"):
    rows, cols = shape
    colour = (random_image(rng, rows, cols, channels) if image == "random"
              else structured(rows, cols, channels)[image])
    springs, host = device_springs(rt, colour, _spring_table(MigrateParams(), scale))
    return springs, host


# One float32 step: positions up to ~100 px (ulp ~1e-5) plus forces summed
# from <= 4 springs; 2e-4 px absolute covers the rounding with margin.
STEP_ATOL = 2e-4
# The kernel may evaluate the spring's angle delta approximately: forces.cl
# documents its atan as "within 0.0015 rad" (measured max 1.509e-3), so the
# angular force of each spring may be off by angular * ANGLE_ERR.
ANGLE_ERR = 1.6e-3


def step_tolerance(settings):
    """Position tolerance of one step: float32 rounding plus the documented
    angle approximation on <= 4 springs, moved by dt^2 / mass (every later
    constraint - step limit, max_offset, frame clamp - is 1-Lipschitz)."""
    dt = settings["time_step"]
    min_mass = 1.0
    if settings["mass_from_springs"]:
        min_mass = max(2 * MigrateParams().stiffness_weak, 1e-3)   # a corner: 2 weak springs
    return STEP_ATOL + 4 * settings["angular"] * ANGLE_ERR * dt * dt / min_mass



def check_two_steps(rt, springs, host, p0, settings, **extra):
    """Steps 1 and 2 of stages.relax from p0 with `extra` node terms (`anchor`,
    `home_pull`: host arrays) against the reference; returns step 1's positions."""
    rows, cols, _ = p0.shape
    p1, p2 = (stages.from_device(rt, stages.relax(
        rt, springs, rows, cols, settings, count, position=upload(rt, p0),
        **{k: upload(rt, v.astype(np.float32)) for k, v in extra.items()}),
        (rows, cols, 2), np.float32) for count in (1, 2))
    tol = step_tolerance(settings)
    for before, velocity, after in ((p0, np.zeros_like(p0), p1),
                                    (p1, velocity_of(p0, p1, settings), p2)):
        want, _ = ref.relax_step(before, velocity, host["params_h"], host["params_v"],
                                 host["tangent_h"], host["tangent_v"], settings,
                                 **{k: v.astype(np.float64) for k, v in extra.items()})
        keep = ref.angular_gate_margin(before, host["tangent_h"], host["tangent_v"],
                                       settings.get("angular_along_gradient", False)) > 1e-4
        np.testing.assert_allclose(after[keep], want[keep], rtol=0, atol=tol)
    return p1


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("shape,channels,scale", [
    ((2, 2), 1, 4), ((2, 7), 3, 3), ((7, 2), 1, 2), ((6, 9), 4, 4), ((16, 13), 3, 5),
    ((24, 24), 1, 4)])
def test_one_step_random_state(rt, rng, shape, channels, scale, variant):
    """Step 1 from a random state at rest velocity, and step 2 from the
    (non-zero) velocity step 1 left, each against one reference step."""
    rows, cols = shape
    settings = _relax_settings(VARIANTS[variant], scale)
    springs, host = lattice_case(rt, rng, shape, channels, scale)
    home = ref.homes(rows, cols, scale)
    # Displacements ~0.6 U (beyond tether radius / max_offset in some
    # variants, step limit active): every branch of the step is exercised.
    p0 = (home + rng.normal(scale=0.6 * scale, size=home.shape)).astype(np.float32)
    p0, p1, p2 = run_steps(rt, springs, p0, settings, 2)
    v0 = np.zeros_like(p0)
    v1 = velocity_of(p0, p1, settings)
    tol = step_tolerance(settings)
    for before, velocity, after, what in ((p0, v0, p1, "step 1"), (p1, v1, p2, "step 2")):
        want, _ = ref.relax_step(before, velocity, host["params_h"], host["params_v"],
                                 host["tangent_h"], host["tangent_v"], settings)
        # The angular term switches on at 45 degrees between spring and
        # tangent; nodes with a spring within 1e-4 (relative) of it are excluded.
        keep = ref.angular_gate_margin(before, host["tangent_h"], host["tangent_v"],
                                       settings.get("angular_along_gradient", False)) > 1e-4
        assert keep.mean() > 0.9
        np.testing.assert_allclose(after[keep], want[keep], rtol=0, atol=tol, err_msg=what)
    if variant not in ("thesis",) and rows > 2 * settings["pinned"] and cols > 2 * settings["pinned"]:
        assert np.abs(v1).max() > 0.1              # step 2 really starts with a velocity


@pytest.mark.parametrize("image", ["vstep", "disk", "checker", "diagstep"])
@pytest.mark.parametrize("channels", [1, 3])
def test_one_step_structured(rt, rng, image, channels):
    rows, cols, scale = 11, 14, 4
    settings = _relax_settings(replace(MigrateParams(), pinned=1), scale)
    springs, host = lattice_case(rt, rng, (rows, cols), channels, scale, image)
    home = ref.homes(rows, cols, scale)
    p0 = (home + rng.normal(scale=0.3 * scale, size=home.shape)).astype(np.float32)
    p0, p1, p2 = run_steps(rt, springs, p0, settings, 2)
    tol = step_tolerance(settings)
    for before, velocity, after in ((p0, np.zeros_like(p0), p1),
                                    (p1, velocity_of(p0, p1, settings), p2)):
        want, _ = ref.relax_step(before, velocity, host["params_h"], host["params_v"],
                                 host["tangent_h"], host["tangent_v"], settings)
        keep = ref.angular_gate_margin(before, host["tangent_h"], host["tangent_v"],
                                       settings.get("angular_along_gradient", False)) > 1e-4
        np.testing.assert_allclose(after[keep], want[keep], rtol=0, atol=tol)


@pytest.mark.parametrize("angular", [0.0, None])
@pytest.mark.parametrize("image,channels,shape,scale,iterations", [
    ("vstep", 1, (12, 12), 4, 50),
    ("disk", 3, (14, 11), 3, 30),
    ("checker", 4, (9, 16), 4, 20),
    ("diagstep", 4, (13, 10), 5, 25),
    ("random", 1, (20, 20), 4, 20),
])
def test_many_steps_from_rest(rt, rng, image, channels, shape, scale, iterations, angular):
    """stages.relax (N ping-pong steps) against N reference steps."""
    rows, cols = shape
    params = MigrateParams() if angular is None else replace(MigrateParams(), angular=angular)
    settings = _relax_settings(params, scale)
    springs, host = lattice_case(rt, rng, shape, channels, scale, image)
    got = run_relax(rt, springs, rows, cols, settings, iterations)
    want, _ = ref.relax(host["params_h"], host["params_v"], host["tangent_h"], host["tangent_v"],
                        settings, iterations)
    if settings["angular"] == 0:
        # float32 rounding only, damped over N steps (measured <= 2e-5 px): 1e-4 px.
        tol = 1e-4
    else:
        # The documented angle approximation (<= 1.6e-3 rad) perturbs every
        # step by up to 4 * angular * 1.6e-3 * dt^2 and the perturbation is
        # carried through N coupled steps and the step limit (measured <= 7.2e-4
        # px over these cases with atan_unit; 1e-5 with an exact atan): 3e-3 px.
        tol = 3e-3
    np.testing.assert_allclose(got, want, rtol=0, atol=tol)
    if image != "checker":   # a 2x2-block checker makes every spring equally strong: no motion
        assert np.abs(want - ref.homes(rows, cols, scale)).max() > 0.05


@pytest.mark.parametrize("scale", [1, 2, 3, 4, 8])
@pytest.mark.parametrize("shape", [(2, 2), (2, 7), (6, 6), (9, 13)])
@pytest.mark.parametrize("pinned", [0, 2])
def test_lattice_at_rest_stays_exactly_at_rest(rt, shape, scale, pinned):
    """Flat image: every spring weak at rest length U, no tangent: 50 steps change nothing."""
    rows, cols = shape
    colour = np.full((rows, cols, 1), 0.4, np.float32)
    springs, host = device_springs(rt, colour, _spring_table(MigrateParams(), scale))
    assert np.all(host["params_h"][..., 0] == scale) and np.all(host["params_v"][..., 0] == scale)
    assert not host["tangent_h"].any() and not host["tangent_v"].any()
    settings = _relax_settings(replace(MigrateParams(), pinned=pinned), scale)
    got = run_relax(rt, springs, rows, cols, settings, 50)
    np.testing.assert_array_equal(got, stages.rest_positions(rows, cols, scale))


def test_relax_is_deterministic(rt, rng):
    rows, cols, scale = 20, 17, 4
    springs, _ = lattice_case(rt, rng, (rows, cols), 3, scale)
    settings = _relax_settings(MigrateParams(), scale)
    first = run_relax(rt, springs, rows, cols, settings, 50)
    second = run_relax(rt, springs, rows, cols, settings, 50)
    assert first.tobytes() == second.tobytes()
    assert not np.array_equal(first, stages.rest_positions(rows, cols, scale))


@pytest.mark.parametrize("dt", [1.0, 0.5])
def test_single_node_hooke_by_hand(rt, dt):
    """2x3 lattice, unpinned, no damping, angular term or tether: Hooke's law by hand."""
    rows, cols, scale = 2, 3, 4
    colour = np.zeros((rows, cols, 1), np.float32)            # flat: all springs weak
    table = dict(_spring_table(MigrateParams(), scale), stiffness_weak=0.5, damping_weak=0.0)
    springs, host = device_springs(rt, colour, table)
    settings = dict(spacing=scale, angular=0.0, time_step=dt, max_step=100.0,
                    tether_radius=8.0, tether=0.0, max_offset=12.0, pinned=0,
                    mass_from_springs=0)
    home = stages.rest_positions(rows, cols, scale)
    position = home.copy()
    # Node (0, 1) sits on the top border (y fixed) and slides in x; move it
    # right by 1 px.  Left spring stretched by 1 -> -0.5; right spring
    # compressed by 1 -> -0.5; the spring to (1, 1), now of length sqrt(17),
    # pulls with 0.5 (sqrt(17) - 4) along (-1, 4) / sqrt(17).
    position[0, 1, 0] += 1.0
    _, got_p = run_steps(rt, springs, position, settings, 1)
    got_v = velocity_of(position, got_p, settings)
    length = np.sqrt(17.0)
    fx = -0.5 - 0.5 - 0.5 * (length - 4) / length
    # Semi-implicit Euler from rest, mass 1: v' = dt F, move = dt v'.
    # float32 of values ~10: 1e-5.
    np.testing.assert_allclose(got_p[0, 1], (position[0, 1, 0] + dt * dt * fx, home[0, 1, 1]),
                               atol=1e-5)
    np.testing.assert_allclose(got_v[0, 1], (dt * fx, 0.0), atol=1e-5)
    # Node (1, 1) (bottom border) feels the opposite of the vertical spring's force.
    np.testing.assert_allclose(got_v[1, 1, 0], dt * 0.5 * (length - 4) / length, atol=1e-6)


def test_a_node_without_stiffness_has_the_floor_mass(rt):
    """mass_from_springs with springs of stiffness 0: the mass is the 1e-3 floor,
    so a tether force of 5e-5 moves the node dt^2 F / 1e-3 in one step."""
    rows, cols, scale, dt = 3, 3, 4, 0.5
    colour = np.zeros((rows, cols, 1), np.float32)            # flat: all springs weak
    table = dict(_spring_table(MigrateParams(), scale), stiffness_weak=0.0, damping_weak=0.0)
    springs, host = device_springs(rt, colour, table)
    settings = dict(spacing=scale, angular=0.0, time_step=dt, max_step=100.0,
                    tether_radius=0.5, tether=1e-4, max_offset=12.0, pinned=0,
                    mass_from_springs=1)
    home = stages.rest_positions(rows, cols, scale)
    position = home.copy()
    position[1, 1, 0] += 1.0                                  # 0.5 px past the tether radius
    _, got = run_steps(rt, springs, position, settings, 1)
    move = dt * dt * (1e-4 * 0.5) / 1e-3                      # 0.0125 px back towards home
    np.testing.assert_allclose(got[1, 1], (position[1, 1, 0] - move, home[1, 1, 1]), atol=1e-6)
    want, _ = ref.relax_step(position.astype(np.float64), np.zeros_like(position, np.float64),
                             host["params_h"], host["params_v"], host["tangent_h"],
                             host["tangent_v"], settings)
    np.testing.assert_allclose(got, want, rtol=0, atol=STEP_ATOL)


@pytest.mark.parametrize("angle_deg", [-44.0, -30.0, -12.0, -1.0, 0.0, 3.0, 20.0, 37.0, 44.0,
                                       46.0, 60.0, 90.0, 130.0, 150.0, 170.0, -160.0, -90.0])
@pytest.mark.parametrize("along_gradient", [False, True])
def test_angular_force_of_one_spring(rt, angle_deg, along_gradient):
    """Eq. 4.6-4.7 as the kernel documents them, on one node of a 3x3 lattice.

    Unpinned, no damping or tether, every spring at its current length (no
    stretch force) and only the centre node's right spring has a tangent,
    (1, 0); that spring is turned by `angle_deg`.  The centre node must move
    by dt^2 * angular * delta * n (n the spring's left normal, delta the
    spring's angle from the tangent wrapped to [-90, 90) deg) when |delta| <
    45 deg, and not at all otherwise (the spring crosses the edge).  With
    `along_gradient` (Eq. 4.6 as written) it moves by dt^2 * angular * delta * G^
    at every angle, G^ = (0, +-1) the gradient's direction, signed as n.
    """
    rows, cols, scale = 3, 3, 4
    settings = dict(spacing=scale, angular=0.5, time_step=1.0, max_step=100.0,
                    tether_radius=100.0, tether=0.0, max_offset=100.0, pinned=0,
                    mass_from_springs=0, angular_along_gradient=along_gradient)
    pos = stages.rest_positions(rows, cols, scale).astype(np.float64)
    theta = np.deg2rad(angle_deg)
    # Node (1, 1) is end a of its right spring; put end b, node (1, 2), at
    # angle theta from the tangent (1, 0), length 4.
    pos[1, 2] = pos[1, 1] + 4 * np.array([np.cos(theta), np.sin(theta)])
    pos = pos.astype(np.float32)
    e = pos[1, 2].astype(np.float64) - pos[1, 1]
    length = np.hypot(*e)
    params_h = np.zeros((rows, cols - 1, 4), np.float32)
    params_v = np.zeros((rows - 1, cols, 4), np.float32)
    params_h[..., 0], params_v[..., 0] = scale, scale
    params_h[1, 1, 0] = length                     # no stretch force on the turned spring
    tangent_h = np.zeros((rows, cols - 1, 2), np.float32)
    tangent_v = np.zeros((rows - 1, cols, 2), np.float32)
    tangent_h[1, 1] = (1.0, 0.0)
    # Springs touching node (1, 2) moved with it: give them their current length.
    for (i, j), (a, b) in {(0, 2): ((0, 2), (1, 2)), (1, 2): ((1, 2), (2, 2))}.items():
        params_v[i, j, 0] = np.hypot(*(pos[b] - pos[a]).astype(np.float64))
    springs = stages.SpringBuffers(None, None, upload(rt, tangent_h), upload(rt, tangent_v),
                                   upload(rt, params_h), upload(rt, params_v))
    _, got_p = run_steps(rt, springs, pos, settings, 1)
    want_p, _ = ref.relax_step(pos, np.zeros_like(pos), params_h, params_v, tangent_h,
                               tangent_v, settings)
    move = got_p[1, 1].astype(np.float64) - pos[1, 1]
    d = e / length
    normal = np.array([-d[1], d[0]])
    wrapped = (angle_deg + 90.0) % 180.0 - 90.0      # the spring has no direction
    if along_gradient:
        if abs(wrapped) == 90.0:  # along the gradient (t.e = 0): delta = +-pi/2 pulls a to b
            force = settings["angular"] * (np.pi / 2) * d
        else:
            gradient = np.array([0.0, np.sign(normal[1])])  # (0, 1) signed as the normal
            force = settings["angular"] * np.deg2rad(wrapped) * gradient
        # atan2 in float32: a few ulps of delta.
        np.testing.assert_allclose(move, force, rtol=0, atol=1e-5)
        move_b = got_p[1, 2, 1].astype(np.float64) - pos[1, 2, 1]
        np.testing.assert_allclose(move_b, -force[1], rtol=0, atol=1e-5)
    elif abs(wrapped) < 45.0:
        delta = np.deg2rad(wrapped)
        # Exact: angular * delta * n; the kernel's angle is within 1.6e-3 rad.
        np.testing.assert_allclose(move, settings["angular"] * delta * normal, rtol=0,
                                   atol=settings["angular"] * ANGLE_ERR + 1e-5)
        # Equal and opposite at end b (node (1, 2) is on the border column, so
        # only its y may move): the pair turns the spring without moving its centre.
        move_b = got_p[1, 2, 1].astype(np.float64) - pos[1, 2, 1]
        np.testing.assert_allclose(move_b, -settings["angular"] * delta * normal[1], rtol=0,
                                   atol=settings["angular"] * ANGLE_ERR + 1e-5)
    else:
        np.testing.assert_allclose(move, 0.0, atol=1e-5)
    np.testing.assert_allclose(got_p[1, 1], want_p[1, 1], rtol=0,
                               atol=settings["angular"] * ANGLE_ERR + 1e-5)


def test_angular_along_gradient_reaches_the_lattice():
    import pixmig_cl

    image = np.zeros((10, 12), np.float32)
    image[:, 6:] = 1.0
    image[4:, :3] = 0.5
    plain = pixmig_cl.upsample(image, 4, preset="thesis", angular_along_gradient=False)
    literal = pixmig_cl.upsample(image, 4, preset="thesis")
    assert not np.array_equal(plain, literal)


def test_relax_refuses_a_lattice_under_two_by_two(rt):
    """spring_forces loads each node's right and down springs: a 1-row or 1-column
    lattice has none to load, so relax says so instead of reading past its buffers."""
    springs = stages.SpringBuffers(*(stages.empty(rt, 16) for _ in range(4)))
    with pytest.raises(ValueError, match="needs 2x2 nodes"):
        stages.relax(rt, springs, 1, 5, {"spacing": 4.0}, 1)


@pytest.mark.parametrize("variant", ["default", "thesis", "unpinned-mass"])
def test_the_constant_lane_build_relaxes_bit_for_bit_alike(rt, rng, monkeypatch, variant):
    """GPUs get y's lane as a constant (kernels/forces.cl LANE_OF), PoCL as a kernel
    argument so that it vectorises: -DPIXMIG_CONST_LANE builds the GPU form here,
    and both give the same positions bit for bit."""
    import pixmig_cl

    image = random_image(rng, 14, 17, 3)
    from dataclasses import asdict

    params = asdict(VARIANTS[variant])
    argument = pixmig_cl.migrate_lattice(image, 4, **params)
    build_with_option(monkeypatch, rt, "forces.cl", "-DPIXMIG_CONST_LANE")
    np.testing.assert_array_equal(pixmig_cl.migrate_lattice(image, 4, **params), argument)
