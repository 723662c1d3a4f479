"""The 3-D model (paper Sec. II): its planar reduction, conservation laws, attitude
kinematics and gradients.

The planar reduction is checked against the planar model, an independent implementation
(polar orbit coordinates, modal integrals, a closed-form 3x3 solve) of the same physics
in the plane; conservation and the gradients hold against closed forms and finite
differences."""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj
from csid_jax._solve._simulate import solve
from csid_jax._spatial._closed_loop import _quat_of_near_identity, circular_orbit, orbital_frame
from csid_jax._spatial._rotation import (
    euler321,
    quat_from_euler321,
    rotation_matrix,
    rotation_vector,
)

from .helpers import free_tumble

# One static configuration for every 3-D scenario here, so the jitted J, gradient and
# trajectory compile once for the whole module (the 3-D model's gravity is always exact).
EXACT = dict(gravity="exact")
TIGHT = dict(rtol=1e-11, atol=1e-11, **EXACT)


def _designs():
    rng = np.random.default_rng(22)
    random = np.concatenate(
        [
            rng.uniform(0.6, 1.4, 10),
            np.asarray(cj.initial_design("uniform"))[10:] * rng.uniform(0.7, 1.4, 4),
        ]
    )
    return {
        "uniform": np.asarray(cj.initial_design("uniform")),
        "tailored": np.asarray(cj.initial_design("tailored")),
        "random": random,
    }


_J = jax.jit(cj.performance_index)
_GRAD = jax.jit(jax.grad(cj.performance_index))


@jax.jit
def _states(gamma, scenario):
    """The states at 61 times over [0, t_final], `(61, state)`."""
    field = cj.closed_loop(gamma, scenario)
    ts = jnp.linspace(0.0, 1.0, 61) * scenario.t_final
    return solve(field, scenario, diffrax.SaveAt(ts=ts)).ys


@pytest.mark.parametrize("name", ["uniform", "tailored", "random"])
def test_planar_motion_in_the_3d_model_gives_the_planar_J(name):
    """Planar initial conditions and a slew about a3: the 3-D model's J equals the planar
    model's to 1e-8 (both at rtol 1e-11)."""
    gamma = jnp.asarray(_designs()[name])
    planar = float(_J(gamma, cj.Scenario(**TIGHT)))
    spatial = float(_J(gamma, cj.SpatialScenario(**TIGHT)))
    assert abs(spatial - planar) <= 1e-8 * abs(planar), (spatial, planar)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["uniform", "tailored", "random"])
def test_planar_motion_in_the_3d_model_gives_the_planar_gradient(name):
    """All 14 components of dJ/dgamma (reverse mode, the discrete adjoint) of the planar
    and 3-D models agree to 1e-7 of the gradient's norm."""
    gamma = jnp.asarray(_designs()[name])
    planar = np.asarray(_GRAD(gamma, cj.Scenario(**TIGHT)))
    spatial = np.asarray(_GRAD(gamma, cj.SpatialScenario(**TIGHT)))
    scale = np.abs(planar)
    np.testing.assert_array_less(
        np.abs(spatial - planar), 1e-7 * np.maximum(scale, 1e-3 * np.linalg.norm(planar))
    )


def test_planar_motion_keeps_the_out_of_plane_states_at_zero():
    """The planar subspace is invariant: roll, pitch, out-of-plane modes and the
    translation normal to the orbit stay zero to round-off through the slew."""
    scenario = cj.SpatialScenario(**EXACT)
    gamma = cj.initial_design("uniform")
    field = cj.closed_loop(gamma, scenario)
    nu = scenario.n_modes
    flexible, reference, _ = field.layout.split(_states(gamma, scenario).T)
    delta, q, eta, delta_dot, omega, eta_dot = flexible
    assert np.max(np.abs(delta[2])) < 1e-12 and np.max(np.abs(delta_dot[2])) < 1e-12
    assert np.max(np.abs(q[1:3])) < 1e-14  # q = (cos, 0, 0, sin): a rotation about a3 only
    assert np.max(np.abs(omega[:2])) < 1e-14
    assert np.max(np.abs(eta[nu:])) < 1e-14 and np.max(np.abs(eta_dot[nu:])) < 1e-14
    assert np.max(np.abs(eta[:nu])) > 1e-4  # while the in-plane modes do move


def _free_tumble():
    """`helpers.free_tumble` over 60 s with no control (zero gains)."""
    scenario = free_tumble(60.0, **TIGHT)
    gamma = cj.initial_design("tailored").at[10:].set(0.0)
    return scenario, gamma, cj.closed_loop(gamma, scenario)


def test_free_flight_conserves_energy_and_angular_momentum():
    """With mu = 0 and no control nothing dissipates or acts from outside: the energy and
    the angular-momentum vector are constant to 1e-9 relative."""
    scenario, gamma, field = _free_tumble()
    ys = _states(gamma, scenario)
    sc = field.flexible

    def invariants(y):
        (delta, q, eta, delta_dot, omega, eta_dot), _, _ = field.layout.split(y)
        return sc.energy_and_momentum(
            jnp.array([1.0, 0.0, 0.0]) + delta, delta_dot, rotation_matrix(q), omega, eta, eta_dot
        )

    energy, momentum = jax.vmap(invariants)(ys)
    energy, momentum = np.asarray(energy), np.asarray(momentum)
    assert np.max(np.abs(energy - energy[0])) <= 1e-9 * abs(energy[0])
    norm = np.linalg.norm(momentum[0])
    assert np.max(np.linalg.norm(momentum - momentum[0], axis=1)) <= 1e-9 * norm
    # The tumble is genuinely 3-D: the momentum has a component on every inertial axis.
    assert np.min(np.abs(momentum[0])) > 1e-2 * norm


def _three_axis_slew(**values):
    axis = np.array([0.3, -0.5, 1.0])
    return cj.SpatialScenario(
        slew_axis=axis, slew_angle=-np.pi / 4, roll0=0.05, pitch0=-0.03, **EXACT, **values
    )


def test_the_quaternion_keeps_its_norm_through_a_three_axis_slew():
    """|q| - 1 stays within 1e-10 over a nominal 3-axis manoeuvre (default tolerances),
    for the spacecraft and its reference."""
    scenario = _three_axis_slew()
    gamma = cj.initial_design("uniform")
    field = cj.closed_loop(gamma, scenario)
    flexible, reference, _ = field.layout.split(_states(gamma, scenario).T)
    for q in (flexible[1], reference[1]):
        assert np.max(np.abs(np.linalg.norm(np.asarray(q), axis=0) - 1)) <= 1e-10
    # and the slew happened: relative to its orbital frame, the reference turned about k
    # by the commanded angle, up to the gravity-gradient drift in the 120 s after t_m.
    delta, q, _, delta_dot = (part[:, -1] for part in reference)
    r_c, _ = circular_orbit(scenario.mu, scenario.orbit_radius, scenario.t_final)
    c_eb = orbital_frame(r_c + delta).T @ rotation_matrix(q)
    c_eb0 = rotation_matrix(cj.initial_state(scenario)[field.layout.reference][3:7])
    turned = np.asarray(rotation_vector(_quat_of_near_identity(c_eb0.T @ c_eb)))
    k = np.asarray(scenario.slew_unit_axis)
    assert abs(np.linalg.norm(turned) - np.pi / 4) < 0.1 * np.pi / 4
    assert -turned @ k > 0.95 * np.linalg.norm(turned)


def test_rotation_vector_is_exact_for_a_rotation_about_one_axis():
    """phi of the quaternion of a rotation by a about k is a k, for small and large a."""
    k = np.array([1.0, 2.0, -2.0]) / 3.0
    for a in (1e-9, 0.3, 2.5, -3.0):
        q = jnp.concatenate([jnp.array([np.cos(a / 2)]), np.sin(a / 2) * k])
        np.testing.assert_allclose(np.asarray(rotation_vector(q)), a * k, rtol=1e-13, atol=1e-22)


def test_euler_321_round_trip():
    q = quat_from_euler321(0.3, -0.4, 1.1)
    np.testing.assert_allclose(np.asarray(euler321(q)), [0.3, -0.4, 1.1], rtol=1e-14)


@pytest.mark.slow
def test_three_axis_slew_gradient_against_central_differences_and_forward_mode():
    """dJ/dgamma of a 3-axis slew: reverse mode (the discrete adjoint) against central
    differences to 1e-5 and, along a direction, against forward mode to 1e-9 (relative to
    the gradient's norm)."""
    scenario = _three_axis_slew(rtol=1e-10, atol=1e-10)
    gamma = jnp.asarray(_designs()["tailored"])
    reverse = np.asarray(_GRAD(gamma, scenario))
    norm = np.linalg.norm(reverse)
    direction = jnp.asarray(np.random.default_rng(3).normal(size=gamma.shape)) * gamma
    _, forward = jax.jvp(
        lambda g: cj.performance_index(g, scenario, adjoint=diffrax.ForwardMode()),
        (gamma,),
        (direction,),
    )
    assert abs(float(forward) - reverse @ np.asarray(direction)) <= 1e-9 * norm * np.linalg.norm(
        direction
    )
    for i in (0, 9, 10, 13):
        h = 1e-5 * abs(float(gamma[i]))
        central = (
            float(_J(gamma.at[i].add(h), scenario)) - float(_J(gamma.at[i].add(-h), scenario))
        ) / (2 * h)
        assert abs(central - reverse[i]) <= 1e-5 * norm, (i, central, reverse[i])


def test_the_out_of_plane_slew_bends_the_beam_out_of_plane():
    """A slew about a2 turns the beam out of the orbit plane: the out-of-plane modes carry
    the vibration, and J differs from the in-plane slew's."""
    gamma = cj.initial_design("uniform")
    in_plane = float(_J(gamma, cj.SpatialScenario(**EXACT)))
    out = cj.SpatialScenario(slew_axis=np.array([0.0, 1.0, 0.0]), **EXACT)
    field = cj.closed_loop(gamma, out)
    (_, _, eta, _, _, _), _, _ = field.layout.split(_states(gamma, out).T)
    nu = out.n_modes
    assert np.max(np.abs(eta[nu:])) > 1e-3
    # The in-plane family moves too (1.3 % measured): the orbit's rate about a3 couples
    # the planes gyroscopically while the beam turns about a2, as does gravity gradient.
    assert np.max(np.abs(eta[:nu])) < 5e-2 * np.max(np.abs(eta[nu:]))
    assert abs(float(_J(gamma, out)) - in_plane) > 1e-3


def test_spatial_scenario_refuses_bad_3d_fields():
    with pytest.raises(ValueError, match="slew_axis"):
        cj.SpatialScenario(slew_axis=np.zeros(3))
    with pytest.raises(ValueError, match="hub_inertia_1"):
        cj.SpatialScenario(hub_inertia_1=-1.0)
    with pytest.raises(ValueError, match="eta0_out"):
        cj.SpatialScenario(n_modes_out=2, eta0_out=np.zeros(3))
    for bad in (-1, 0):
        with pytest.raises(ValueError, match="n_modes_out"):
            cj.SpatialScenario(n_modes_out=bad)
    with pytest.raises(TypeError, match="unknown"):
        cj.SpatialScenario(yaw0=1.0)


def test_spatial_trajectory_of_the_planar_motion_is_the_planar_trajectory():
    """simulate() of the in-plane slew in both models: yaw = Theta, the in-plane tip
    deflection and the hub torque agree, and the out-of-plane ones are zero."""
    gamma = cj.initial_design("tailored")
    ts = jnp.linspace(0.0, 180.0, 61)
    planar = cj.simulate(gamma, cj.Scenario(**TIGHT), ts)
    spatial = cj.simulate(gamma, cj.SpatialScenario(**TIGHT), ts)
    assert isinstance(spatial, cj.SpatialTrajectory)
    np.testing.assert_allclose(spatial.attitude[:, 2], planar.theta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(spatial.attitude_ref[:, 2], planar.theta_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        spatial.tip_deflection[:, 0], planar.tip_deflection, rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(spatial.torque[:, 2], planar.torque, rtol=0, atol=1e-9)
    assert np.max(np.abs(spatial.tip_deflection[:, 1])) < 1e-14
    assert np.max(np.abs(spatial.attitude[:, :2])) < 1e-12


def test_slew_check_of_the_planar_motion_is_the_planar_check():
    gamma = cj.initial_design("tailored")
    planar = cj.slew_check(gamma, cj.Scenario(**TIGHT))
    spatial = cj.slew_check(gamma, cj.SpatialScenario(**TIGHT))
    assert abs(float(spatial.miss) - float(planar.miss)) < 1e-8
    assert float(spatial.off_axis) < 1e-12


def test_three_axis_reference_turns_about_its_axis():
    """The reference torque alpha I* k + dtheta^2 k x (I* k) turns the rigid reference
    about the non-principal axis k: the miss at t_m, about the axis and off it, is within
    2 % of the slew (1.4 % measured, 0.64 deg off the axis: the orbit's own rate about a3
    couples gyroscopically with the slew rate, and gravity gradient acts, neither of
    which T_rb compensates)."""
    scenario = _three_axis_slew()
    check = cj.slew_check(cj.initial_design("uniform"), scenario)
    assert bool(check.ok), str(check)
    assert float(check.off_axis) < 0.02 * np.pi / 4


def test_mirror_symmetry_of_the_two_bending_planes():
    """With mu = 0 and J2 = J3 the spacecraft is symmetric under the mirror that swaps a2
    and a3: the slew about a3 (bending in the plane) and the slew about -a2 (bending out
    of it) have the same J to round-off. It holds only if both bending families, both tip
    forces and the attitude loop on both axes are the same physics."""
    gamma = jnp.asarray(_designs()["random"])
    base = dict(mu=0.0, theta0=0.0, hub_inertia_2=130.0, hub_inertia=130.0, **EXACT)
    about_a3 = float(_J(gamma, cj.SpatialScenario(slew_axis=np.array([0.0, 0.0, 1.0]), **base)))
    about_a2 = float(_J(gamma, cj.SpatialScenario(slew_axis=np.array([0.0, -1.0, 0.0]), **base)))
    assert (
        abs(about_a2 - about_a3) <= 1e-10 * about_a3
    )  # round-off in a permuted state: 2e-12 measured
    # and it needs J2 = J3: a lighter hub about a2 changes the slew about a2
    lighter = float(
        _J(
            gamma,
            cj.SpatialScenario(
                slew_axis=np.array([0.0, -1.0, 0.0]), **{**base, "hub_inertia_2": 110.0}
            ),
        )
    )
    assert abs(lighter - about_a3) > 1e-4 * about_a3


def test_the_mass_matrix_solve_differentiates_as_jaxs_own_solve():
    """`spd_solve`'s rule (dx = M^-1 (db - dM x), the factor reused) gives the JVP and
    VJP that JAX's rule through LAPACK gives, to round-off, on Kane's mass matrix of a
    deflected spinning beam; and `jax.hessian` still goes through it."""
    from csid_jax._spatial._dynamics import spd_solve

    sc = cj.spatial_spacecraft(jnp.ones(10), cj.SpatialScenario())
    keys = jax.random.split(jax.random.PRNGKey(7), 5)
    nu = sc.beam.n_modes
    kin = sc.kinematics(
        0.05 * jax.random.normal(keys[0], (nu,)),
        0.1 * jax.random.normal(keys[1], (nu,)),
        jnp.array([0.01, -0.02, 0.03]),
    )
    m = jnp.einsum("p,pai,paj->ij", sc.beam.point_mass, kin.partial, kin.partial)
    m = m.at[jnp.arange(6), jnp.arange(6)].add(jnp.array([300.0] * 3 + [150.0, 220.0, 260.0]))
    b = jax.random.normal(keys[2], (6 + nu,))
    dm = jax.random.normal(keys[3], m.shape)
    dm, db = dm + dm.T, jax.random.normal(keys[4], b.shape)
    x, tangent = jax.jvp(spd_solve, (m, b), (dm, db))
    x_lu, expected = jax.jvp(jnp.linalg.solve, (m, b), (dm, db))
    scale = float(jnp.abs(expected).max())
    np.testing.assert_allclose(x, x_lu, rtol=1e-10, atol=1e-13 * float(jnp.abs(x).max()))
    np.testing.assert_allclose(tangent, expected, rtol=1e-9, atol=1e-12 * scale)
    cotangent = jax.grad(lambda m, b: spd_solve(m, b) @ db, argnums=(0, 1))(m, b)
    reference = jax.grad(lambda m, b: jnp.linalg.solve(m, b) @ db, argnums=(0, 1))(m, b)
    for got, want in zip(cotangent, reference):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * float(jnp.abs(want).max()))
    hess = jax.hessian(lambda b: spd_solve(m * (1 + 1e-3 * (b @ b)), b) @ db)(b)
    hess_lu = jax.hessian(lambda b: jnp.linalg.solve(m * (1 + 1e-3 * (b @ b)), b) @ db)(b)
    np.testing.assert_allclose(hess, hess_lu, rtol=1e-8, atol=1e-11 * float(jnp.abs(hess_lu).max()))


@pytest.mark.parametrize("families", [(0, 0), (2, 2)], ids=["bending", "axial+torsion"])
def test_the_modal_integrals_give_the_point_sums(families):
    """Kane's mass matrix and generalized forces from the modal integrals (the default,
    computed once per design) equal the sums over the beam's mass points (the reference),
    to round-off, on random deflected, vibrating, tumbling states of a tapered beam with
    unequal bending planes, in orbit (the tidal force); and so do their derivatives in
    the state and in the beam's data (forward and reverse mode), through which the
    areas act."""
    import functools

    import equinox as eqx

    from csid_jax._spatial._integrals import spatial_integrals

    n_axial, n_torsion = families
    scenario = cj.SpatialScenario(
        n_modes_axial=n_axial, n_modes_torsion=n_torsion, bending_inertia_ratio=0.6
    )
    sc = cj.spatial_spacecraft(jnp.linspace(1.4, 0.6, 10), scenario)
    assert sc.integrals is not None  # the default carries them
    nu = sc.beam.n_modes

    @functools.partial(jax.jit, static_argnums=2)
    def terms(beam, state, reference):
        integrals = None if reference else spatial_integrals(beam, sc.hub_radius)
        body = eqx.tree_at(
            lambda s: (s.beam, s.integrals), sc, (beam, integrals), is_leaf=lambda x: x is None
        )
        return body.beam_terms(*state)

    @functools.partial(jax.jit, static_argnums=3)
    def derivatives(beam, state, directions, reference):
        d_shape, d_eta, weights = directions

        def forces(shape, eta):
            beam_ = eqx.tree_at(lambda b: b.point_shape, beam, shape)
            return terms(beam_, (state[0], state[1], eta, state[3]), reference)[1]

        _, tangent = jax.jvp(forces, (beam.point_shape, state[2]), (d_shape, d_eta))
        gradient = jax.grad(
            lambda g: (
                terms(eqx.tree_at(lambda b: b.point_stiffening, beam, g), state, reference)[1]
                @ weights
            )
        )(beam.point_stiffening)
        return tangent, gradient

    for seed in range(3):
        keys = jax.random.split(jax.random.PRNGKey(seed), 6)
        state = (
            jnp.array([6.9e6, 0.0, 0.0]) + 1e5 * jax.random.normal(keys[0], (3,)),
            0.05 * jax.random.normal(keys[1], (3,)),
            0.3 * jax.random.normal(keys[2], (nu,)),
            0.2 * jax.random.normal(keys[3], (nu,)),
        )
        directions = (
            jax.random.normal(keys[4], sc.beam.point_shape.shape),
            jnp.ones(nu) / nu,
            jax.random.normal(keys[5], (6 + nu,)),
        )
        for got, want in zip(
            terms(sc.beam, state, False) + derivatives(sc.beam, state, directions, False),
            terms(sc.beam, state, True) + derivatives(sc.beam, state, directions, True),
        ):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * float(jnp.abs(want).max()))
