import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj
from csid_jax._planar import _dynamics as planar_dynamics

from .helpers import simulate

_DESIGN = cj.Scenario().design
FREE = _DESIGN.join(
    jnp.ones(_DESIGN.n_sections), jnp.zeros(_DESIGN.n_gains)
)  # uniform beam, feedback off


def test_relative_gravity_keeps_the_tidal_digits():
    mu, r = 3.986004418e14, np.array([6_778_137.0, 1234.5])
    rho = np.array([[1.0, 0.0], [10.0, -3.0], [21.0, 0.02], [-5.0, 7.0]])

    def g(p):
        p = p.astype(np.longdouble)
        return -np.longdouble(mu) * p / np.linalg.norm(p, axis=-1, keepdims=True) ** 3

    exact = (g(r[None] + rho) - g(r[None])).astype(np.float64)
    got = np.asarray(cj.relative_gravity(mu, jnp.asarray(r), jnp.asarray(rho)))
    np.testing.assert_allclose(got, exact, rtol=1e-12, atol=1e-12 * np.abs(exact).max())
    naive = np.asarray(g(r[None] + rho) - g(r[None]), dtype=np.float64)
    assert np.abs(naive).max() > 1e-6  # the tidal term is ~1e-6 of |g| ~ 8.7 m/s^2


def test_mass_matrix_symmetric_positive_definite(nominal):
    gamma = cj.initial_design("tailored")
    field = cj.closed_loop(gamma, nominal)
    sc = field.flexible
    eta = jnp.array([0.05, -0.01, 0.003])
    kin = planar_dynamics.point_kinematics(
        sc.hub_radius,
        sc.beam.point_x,
        sc.beam.point_shape,
        sc.beam.point_stiffening,
        eta,
        0.1 * eta,
        0.02,
    )
    hub = jnp.array([sc.hub_mass, sc.hub_mass, sc.hub_inertia, 0, 0, 0])
    m = jnp.diag(hub) + jnp.einsum("p,pai,paj->ij", sc.beam.point_mass, kin.partial, kin.partial)
    np.testing.assert_allclose(m, m.T, atol=1e-12)
    assert float(jnp.linalg.eigvalsh(m).min()) > 0
    x = jax.random.normal(jax.random.PRNGKey(0), (6,))
    np.testing.assert_allclose(
        planar_dynamics.block_spd_solve(m, x), jnp.linalg.solve(m, x), rtol=1e-10
    )
    # Its custom JVP (dx = M^-1 (db - dM x)) against differentiating LAPACK's solve.
    dm, dx = (
        jax.random.normal(jax.random.PRNGKey(1), (6, 6)),
        jax.random.normal(jax.random.PRNGKey(2), (6,)),
    )
    dm = dm + dm.T
    _, tangent = jax.jvp(planar_dynamics.block_spd_solve, (m, x), (dm, dx))
    _, expected = jax.jvp(jnp.linalg.solve, (m, x), (dm, dx))
    np.testing.assert_allclose(
        tangent, expected, rtol=1e-9, atol=1e-12 * float(jnp.abs(expected).max())
    )


def _point_sums(sc, q, u):
    """Kane's mass matrix and beam forces summed over the mass points (the definition)."""
    eta, eta_dot, w = q[3:], u[3:], u[1] + u[2]
    b = sc.beam
    kin = planar_dynamics.point_kinematics(
        sc.hub_radius, b.point_x, b.point_shape, b.point_stiffening, eta, eta_dot, w
    )
    hub = jnp.concatenate([jnp.stack([sc.hub_mass, sc.hub_mass, sc.hub_inertia]), jnp.zeros(3)])
    m = jnp.diag(hub) + jnp.einsum("p,pai,paj->ij", b.point_mass, kin.partial, kin.partial)
    r_body = q[0] * jnp.stack([jnp.cos(q[2]), -jnp.sin(q[2])])
    tidal = cj.relative_gravity(sc.mu, r_body, kin.rho)
    inertial = -jnp.einsum("p,pai,pa->i", b.point_mass, kin.partial, kin.bias)
    return m, inertial, jnp.einsum("p,pai,pa->i", b.point_mass, kin.partial, tidal)


@pytest.mark.parametrize("seed", [0, 1])
def test_modal_integrals_reproduce_the_point_sums(nominal, seed):
    # Large deflections (tip ~1 m) so that every stiffening term matters.
    gamma = cj.initial_design("tailored")
    sc = cj.closed_loop(gamma, nominal).flexible
    key = jax.random.split(jax.random.PRNGKey(seed), 3)
    q = jnp.concatenate(
        [jnp.array([nominal.orbit_radius, 0.3, 0.7]), 0.3 * jax.random.normal(key[0], (3,))]
    )
    u = jnp.concatenate([jnp.array([2.0, 1.1e-3, 0.05]), 0.5 * jax.random.normal(key[1], (3,))])
    m_ref, inertial_ref, tidal_ref = _point_sums(sc, q, u)
    m, forces = sc.mass_matrix_and_forces(q, u)
    np.testing.assert_allclose(m, m_ref, rtol=1e-12, atol=1e-12 * float(jnp.abs(m_ref).max()))
    exact = dataclasses.replace(sc, gravity="exact")
    m_exact, forces_exact = exact.mass_matrix_and_forces(q, u)
    np.testing.assert_array_equal(m_exact, m)
    scale = float(jnp.abs(inertial_ref + tidal_ref).max())
    np.testing.assert_allclose(
        forces_exact, inertial_ref + tidal_ref, rtol=1e-12, atol=1e-12 * scale
    )
    # The expansion's error is third order in |rho|/R (~3e-6) relative to the tidal force.
    tidal = forces - inertial_ref
    err = float(jnp.abs(tidal - tidal_ref).max() / jnp.abs(tidal_ref).max())
    # (rho = (a, 0) in the second-order term: its deflection part, ~Y/a, is dropped.)
    assert err < 1e-6, err
    # Without gravity the two paths are the same algebra.
    free = eqx.tree_at(lambda s: s.mu, sc, jnp.zeros(()))
    np.testing.assert_allclose(
        free.mass_matrix_and_forces(q, u)[1], inertial_ref, rtol=1e-12, atol=1e-12 * scale
    )


@pytest.mark.parametrize("n_modes", [1, 3])
def test_integral_layout_names_the_rows_of_the_stacked_moments(n_modes):
    # The layout that mass_matrix_and_forces reads must be the one modal_integrals wrote:
    # each named block holds its moment, and the blocks tile the matrices' rows.
    sc = cj.Scenario(n_modes=n_modes)
    ig = cj.modal_integrals(cj.beam_model(jnp.ones(sc.n_sections), sc), sc.hub_radius)
    nu = n_modes
    linear = {"psi": ig.psi, "a_psi": ig.a_psi, "g": ig.g, "a_g": ig.a_g, "psi_psi": ig.psi_psi}
    quadratic = {
        "g": ig.g.ravel(),
        "a_g": ig.a_g.ravel(),
        "psi_psi": ig.psi_psi.ravel(),
        "psi_g": ig.psi_g.reshape(nu, nu * nu),
        "psi_g_kjl": np.swapaxes(ig.psi_g, 0, 1).reshape(nu, nu * nu),
        "g_g": ig.g_g.reshape(nu * nu, nu * nu),
        "g_g_ikjl": np.swapaxes(ig.g_g, 1, 2).reshape(nu * nu, nu * nu),
    }
    for matrix, rows, moments in (
        (ig.linear, ig.layout.linear_rows, linear),
        (ig.quadratic, ig.layout.quadratic_rows, quadratic),
    ):
        assert sorted(rows) == sorted(moments)
        covered = np.zeros(matrix.shape[0], int)
        for name, where in rows.items():
            np.testing.assert_array_equal(matrix[where], moments[name], err_msg=name)
            covered[where] += 1
        assert covered.tolist() == [1] * matrix.shape[0]
    with pytest.raises(ValueError, match="IntegralLayout: the moments are"):
        ig.layout.stack_linear({"psi": ig.psi})


def test_state_layout_joins_what_it_splits(nominal):
    layout = cj.StateLayout(nominal.n_modes)
    y0 = cj.initial_state(nominal)
    assert y0.shape == (layout.size,)
    q, u, q_ref, u_ref, costs = layout.split(y0)
    np.testing.assert_array_equal(layout.join(q, u, q_ref, u_ref, costs), y0)
    # The circular orbit's start: the flexible spacecraft and its rigid reference agree.
    np.testing.assert_array_equal(q[:3], q_ref)
    np.testing.assert_array_equal(u[:3], u_ref)
    np.testing.assert_allclose(u[1], np.sqrt(nominal.mu / nominal.orbit_radius**3), rtol=1e-15)
    np.testing.assert_array_equal(costs, 0.0)
    scales = layout.split(cj.state_scales(nominal))[4]
    np.testing.assert_allclose(
        scales, 1 / np.array([nominal.w_q, nominal.w_r, nominal.w_s]), rtol=1e-15
    )
    with pytest.raises(ValueError, match="StateLayout.join needs parts of lengths"):
        layout.join(q, u, q_ref, u_ref, costs[:2])


def test_expanded_gravity_of_the_rigid_reference(nominal):
    sc = cj.closed_loop(cj.initial_design("uniform"), nominal).flexible
    q, u = jnp.array([nominal.orbit_radius, 0.2, 0.9]), jnp.array([1.0, 1.1e-3, 0.02])
    exact = dataclasses.replace(sc, gravity="exact").rigid_accelerations(q, u, jnp.asarray(0.3))
    expanded = sc.rigid_accelerations(q, u, jnp.asarray(0.3))
    free = eqx.tree_at(lambda s: s.mu, sc, jnp.zeros(()))
    tidal_part = np.abs(
        np.asarray(exact) - np.asarray(free.rigid_accelerations(q, u, jnp.asarray(0.3)))
    )
    np.testing.assert_allclose(expanded, exact, rtol=0, atol=1e-9 * tidal_part.max())


@pytest.mark.parametrize("mu", [3.986004418e14, 0.0])
def test_energy_and_angular_momentum_conserved_without_control(mu):
    sc = cj.Scenario(
        mu=mu,
        slew_angle=0.0,
        t_final=60.0,
        theta_rate0=0.01,
        eta0=jnp.array([0.05, 0.01, 0.002]),
        eta_rate0=jnp.array([0.0, 0.02, 0.0]),
        rtol=1e-11,
        atol=1e-11,
    )
    tr = simulate(FREE, sc, jnp.linspace(0.0, 60.0, 61))
    assert bool(tr.succeeded)
    e, h = np.asarray(tr.energy), np.asarray(tr.angular_momentum)
    # The motion is not trivial: energy flows between beam, attitude and orbit.
    elastic = 0.5 * np.sum(
        (np.asarray(cj.beam_modes(jnp.ones(sc.n_sections), sc)[0]) * np.asarray(tr.eta)) ** 2, -1
    )
    assert np.ptp(elastic) > 1e-4
    assert np.ptp(np.asarray(tr.theta)) > 0.1
    # Conserved to round-off of the state size (|E| ~ 4e9 J in orbit).
    scale_e = max(abs(e[0]), 1.0)
    assert np.abs(e - e[0]).max() < 1e-11 * scale_e + 1e-9, np.abs(e - e[0]).max()
    assert np.abs(h - h[0]).max() < 1e-11 * max(abs(h[0]), 1.0) + 1e-9


def test_rigid_reference_conserves_energy_and_momentum():
    """The rigid reference (closed-form 3x3 solve) checked on its own invariants."""
    import diffrax

    from csid_jax._solve._simulate import solve

    sc = cj.Scenario(slew_angle=0.0, t_final=60.0, theta_rate0=0.01, rtol=1e-11, atol=1e-11)
    field = cj.closed_loop(FREE, sc)
    sol = solve(field, sc, diffrax.SaveAt(ts=jnp.linspace(0.0, 60.0, 31)))
    _, _, q_ref, u_ref, _ = field.layout.split(sol.ys)
    pad = jnp.zeros((31, 3))
    e, h = jax.vmap(lambda q, u: field.flexible.energy_and_momentum(q, u))(
        jnp.concatenate([q_ref, pad], -1), jnp.concatenate([u_ref, pad], -1)
    )
    assert np.ptp(np.asarray(q_ref[:, 2])) > 0.1  # it librates under gravity gradient
    assert np.abs(np.asarray(e - e[0])).max() < 1e-11 * abs(float(e[0]))
    assert np.abs(np.asarray(h - h[0])).max() < 1e-11 * abs(float(h[0]))


def test_hub_torque_changes_angular_momentum_by_its_impulse():
    """mu = 0, feedback off: dH/dt = T_rb exactly, so H rises by T* t_m/2 then returns."""
    sc = cj.Scenario(mu=0.0, t_final=80.0, rtol=1e-11, atol=1e-11)
    t_m = float(sc.slew_time)
    tr = simulate(FREE, sc, jnp.array([0.0, 0.25 * t_m, 0.5 * t_m, 0.75 * t_m, t_m, 80.0]))
    amp = float(cj.reference_torque_amplitude(sc))
    dh = np.asarray(tr.angular_momentum - tr.angular_momentum[0])
    np.testing.assert_allclose(dh, amp * np.array([0, 0.25, 0.5, 0.25, 0, 0]) * t_m, atol=1e-7)
    # The reference rigid slew is rest-to-rest through 45 deg (to O(d/R) ~ 1e-7: Theta is
    # measured from e_r, which turns as A* circles the mass centre by d = 0.35 m).
    np.testing.assert_allclose(tr.theta_ref[-1] - tr.theta_ref[0], sc.slew_angle, atol=1e-7)
    np.testing.assert_allclose(tr.theta_ref_rate[-1], 0.0, atol=1e-9)


def test_gravity_gradient_torque_on_the_rigid_body(nominal):
    """Initial angular acceleration of the rigid reference = -(3/2) n^2 (I*-J3)/I* sin 2Theta."""
    field = cj.closed_loop(FREE, nominal)
    y0 = cj.initial_state(nominal)
    q, u = y0[:3], y0[6:9]
    acc = field.flexible.rigid_accelerations(q, u, jnp.zeros(()))
    i_star = float(cj.rigid_inertia(field.flexible.beam, nominal))
    n2 = float(nominal.mu / nominal.orbit_radius**3)
    expected = (
        -1.5
        * n2
        * (i_star - float(nominal.hub_inertia))
        / i_star
        * np.sin(2 * float(nominal.theta0))
    )
    np.testing.assert_allclose(acc[2], expected, rtol=1e-4)
    # Circular orbit to O(offset / R): no radial acceleration of note.
    assert abs(float(acc[0])) < 1e-5


def test_geometric_stiffening_keeps_a_spinning_beam_stable():
    """Spinning at 1.5 rad/s (> omega_1 = 0.62): the foreshortening term stiffens the
    beam (bounded vibration); the classic linear model without it diverges."""
    kwargs = dict(
        mu=0.0,
        slew_angle=0.0,
        slew_time=20.0,
        theta_rate0=1.5,
        t_final=20.0,
        eta0=jnp.array([1e-3, 0.0, 0.0]),
    )
    peaks = []
    for stiffening in (True, False):
        sc = cj.Scenario(geometric_stiffening=stiffening, **kwargs)
        tr = cj.simulate(FREE, sc, jnp.linspace(0.0, 20.0, 201))
        peaks.append(float(jnp.abs(tr.eta[:, 0]).max()))
    assert peaks[0] < 2e-3, peaks
    assert peaks[1] > 1e-2, peaks


def test_scenario_rejects_bad_values():
    with pytest.raises(ValueError, match="beam_length"):
        cj.Scenario(beam_length=-1.0)
    with pytest.raises(ValueError, match="hub_mass"):
        cj.Scenario(hub_mass=0.0)
    with pytest.raises(ValueError, match="t_final"):
        cj.Scenario(t_final=float("nan"))
    with pytest.raises(ValueError, match="eta0"):
        cj.Scenario(eta0=jnp.zeros(2))
    with pytest.raises(ValueError, match="area_ref"):
        cj.Scenario(area_ref=0.0)
    with pytest.raises(ValueError, match="control_cost"):
        cj.Scenario(control_cost="all")
    with pytest.raises(ValueError, match="n_modes"):
        cj.Scenario(n_modes=0)
