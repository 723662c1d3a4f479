"""Sensor and actuator placement along the beam (`Scenario.actuator_position`,
`sensor_position`; `cj.beam_point`): the tip is today's model exactly, J is
differentiable in each position inside an element and across its boundary, collocated
rate feedback on a clamped beam damps every mode (passivity), and swapping a
non-collocated pair leaves the closed-loop poles unchanged (Maxwell-Betti reciprocity).
With `Scenario.design_positions` the positions are design variables s = x / L in gamma:
at s = 1 the tip model again, their derivative the position fields' times L, and the
optimizers keep them in their box."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

from .helpers import SHORT_MANOEUVRE, J, grad_J

GAMMA = cj.initial_design("tailored")


def _short(**fields):
    return cj.Scenario(**SHORT_MANOEUVRE, **fields)


@pytest.mark.loop
def test_a_beam_point_is_the_tip_at_l_and_the_mass_points_at_theirs():
    """At x = L: Psi(L), Psi'(L) and G(L) of the beam model exactly. At the Gauss points:
    their shapes and stiffening (1e-14). Psi' is dPsi/dx (central differences, 1e-7)."""
    scenario = cj.Scenario()
    beam = cj.beam_model(GAMMA[:10], scenario)
    tip = cj.beam_point(beam, scenario.beam_length, scenario.beam_length)
    assert jnp.array_equal(tip.shape, beam.tip_shape)
    assert jnp.array_equal(tip.slope, beam.tip_slope)
    assert jnp.array_equal(tip.stiffening, beam.tip_stiffening)
    at = jax.vmap(lambda x: cj.beam_point(beam, x, scenario.beam_length))(beam.point_x)
    np.testing.assert_allclose(at.shape, beam.point_shape, rtol=0, atol=1e-14)
    np.testing.assert_allclose(at.stiffening, beam.point_stiffening, rtol=0, atol=1e-14)
    h = 1e-5
    for x in (3.3, 11.7):
        plus, minus = (cj.beam_point(beam, x + d, scenario.beam_length) for d in (h, -h))
        fd = (plus.shape - minus.shape) / (2 * h)
        slope = cj.beam_point(beam, x, scenario.beam_length).slope
        np.testing.assert_allclose(slope, fd, rtol=1e-7, atol=1e-10)


@pytest.mark.loop
def test_a_beam_point_is_smooth_across_an_element_boundary():
    """Either side of the node at 4 m (1 m elements): Psi, Psi', G and their x-derivatives
    meet (the Hermite elements' C1 continuity; dG/dx = Psi' Psi'^T)."""
    scenario = cj.Scenario()
    beam = cj.beam_model(GAMMA[:10], scenario)
    length = scenario.beam_length

    def fields(x):
        p = cj.beam_point(beam, x, length)
        return jnp.concatenate([p.shape, p.slope, p.stiffening.ravel()])

    left, right = fields(4.0 - 1e-9), fields(4.0 + 1e-9)
    np.testing.assert_allclose(left, right, rtol=0, atol=1e-9)
    d_left, d_right = jax.jacfwd(fields)(4.0 - 1e-9), jax.jacfwd(fields)(4.0 + 1e-9)
    nu = beam.omega.shape[0]
    np.testing.assert_allclose(d_left[:nu], d_right[:nu], rtol=0, atol=1e-8)  # dPsi/dx
    np.testing.assert_allclose(d_left[2 * nu :], d_right[2 * nu :], rtol=0, atol=1e-8)
    slope = cj.beam_point(beam, 4.0, length).slope
    np.testing.assert_allclose(
        d_right[2 * nu :].reshape(nu, nu), jnp.outer(slope, slope), rtol=1e-6, atol=1e-12
    )


def test_at_the_tip_the_actuator_and_sensor_give_todays_j_and_gradient():
    """Both placed at L: J of the tip model (1e-12; measured bit for bit) and dJ/dgamma,
    1e-11 of its norm (measured 4e-13 here) and 1e-9 entry by entry (measured 5e-11)."""
    tip = _short()
    placed = _short(actuator_position=20.0, sensor_position=20.0)
    assert float(J(GAMMA, placed)) == pytest.approx(float(J(GAMMA, tip)), rel=1e-12)
    # The actuator's point enters the program by another graph (the interpolation's zero
    # weights, G(L)'s drift term), which XLA compiles to other roundings of the reverse
    # pass; the areas' entries, sums of large cancelling terms, carry them furthest.
    exact, moved = grad_J(GAMMA, tip), grad_J(GAMMA, placed)
    assert np.linalg.norm(moved - exact) <= 1e-11 * np.linalg.norm(exact)
    np.testing.assert_allclose(moved, exact, rtol=1e-9, atol=0)


def test_dj_dposition_matches_central_differences_inside_an_element_and_at_a_node():
    """dJ/dx of the actuator's and of the sensor's position, each on its own, at 12.3 m
    (inside an element) and at the node at 15 m, against central differences (step 1e-4
    m, O(h^2) ~ 1e-9 relative; tolerance 1e-5 of the derivative at rtol 1e-11)."""
    tol = dict(rtol=1e-11, atol=1e-11)
    for name, other in (("actuator_position", "sensor_position"), ("sensor_position", None)):
        for x in (12.3, 15.0):
            fixed = {} if other is None else {other: 17.0}

            def j_at(position, name=name, fixed=fixed):
                return cj.performance_index(GAMMA, _short(**tol, **fixed, **{name: position}))

            exact = float(jax.grad(j_at)(x))
            h = 1e-4
            fd = (float(j_at(x + h)) - float(j_at(x - h))) / (2 * h)
            assert abs(exact - fd) <= 1e-5 * abs(fd), (name, x, exact, fd)


def _flexible_damping(actuator, sensor, rate_gain):
    """The poles and damping ratios of the flexible modes (above 1e-3 rad/s) of the
    paper's beam on a hub 10^10 times heavier (a clamped beam), no orbit, rate feedback
    only on the tip loop (G3 = 0), linearized at rest."""
    scenario = cj.Scenario(
        n_modes=3,
        mu=0.0,
        slew_angle=0.0,
        hub_mass=1e12,
        hub_inertia=1e12,
        actuator_position=actuator,
        sensor_position=sensor,
    )
    gamma = GAMMA.at[-2:].set(jnp.array([0.0, rate_gain]))
    lin = cj.linearize(gamma, scenario, at="initial")
    flexible = np.asarray(lin.frequencies) > 1e-3
    order = np.argsort(np.asarray(lin.eigenvalues)[flexible])  # real part, then imaginary
    return (
        np.asarray(lin.eigenvalues)[flexible][order],
        np.asarray(lin.damping_ratios)[flexible][order],
    )


def test_collocated_rate_feedback_damps_every_mode_and_a_swapped_pair_keeps_the_poles():
    """On a clamped beam, F = -G4 dw(x)/dt at the point x where F acts takes energy out
    at every instant (collocated velocity feedback is passive; Preumont, Vibration
    Control of Active Structures, 2011, Sec. 13.3): every flexible mode is damped, at
    the tip and at 6 m, for G4 over two decades. The non-collocated pair (F at the tip,
    w read at 10 m) and its swap have the same closed-loop poles (1e-9 of their size;
    measured 2.5e-11, falling as 1 / the hub's mass, whose motion the force also drives):
    the loop is c^T (M s^2 + K)^-1 b with M and K symmetric (Maxwell-Betti reciprocity).
    That pair destabilises a mode at these gains, as non-collocated feedback may (Balas
    1978): the two placements differ."""
    for x in (20.0, 6.0):
        for g4 in (0.35, 3.5, 35.0):
            _, zeta = _flexible_damping(x, x, g4)
            assert np.all(zeta > 0), (x, g4, zeta)
    poles, zeta = _flexible_damping(20.0, 10.0, 3.5)
    swapped, _ = _flexible_damping(10.0, 20.0, 3.5)
    np.testing.assert_allclose(poles, swapped, rtol=0, atol=1e-9 * np.max(np.abs(poles)))
    assert np.min(zeta) < 0


@pytest.mark.loop
def test_a_position_off_the_beam_is_refused_and_positions_go_through_scenario_files():
    with pytest.raises(ValueError, match="actuator_position = 21 m lies beyond the beam's tip"):
        cj.Scenario(actuator_position=21.0)
    with pytest.raises(ValueError, match="sensor_position must be positive"):
        cj.Scenario(sensor_position=0.0)
    with pytest.raises(ValueError, match="sensor_position must be positive"):
        cj.Scenario(sensor_position=-3.0)
    with pytest.raises(ValueError, match="3-D models keep the tip actuator"):
        cj.SpatialScenario(actuator_position=10.0)
    mapping = cj.scenario_to_mapping(cj.Scenario(sensor_position=12.5))
    assert mapping["sensor_position"] == 12.5 and "actuator_position" not in mapping
    back = cj.scenario_from_mapping(mapping)
    assert float(back.sensor_position) == 12.5 and back.actuator_position is None


def _placed_design(scenario, areas_and_gains, positions):
    layout = scenario.design
    return layout.join(layout.areas(areas_and_gains), layout.gains(areas_and_gains), positions)


@pytest.mark.loop
def test_the_design_layout_carries_positions_after_the_gains_in_their_box():
    layout = _short(design_positions="both").design
    assert layout.size == 16 and layout.names[-2:] == ("s_actuator", "s_sensor")
    assert layout.position_lower == pytest.approx(1 / 20)  # the first node off the root
    gamma = _placed_design(_short(design_positions="both"), GAMMA, [0.5, 1.0])
    z = layout.to_scaled(gamma)
    np.testing.assert_array_equal(layout.positions(z), [0.5, 1.0])  # s is its own scale
    np.testing.assert_allclose(layout.from_scaled(z), gamma, rtol=1e-15)
    np.testing.assert_array_equal(layout.gains(gamma), layout.gains(GAMMA))
    outside = z.copy()
    outside[-2:] = [-0.3, 1.7]
    box = cj.ConstraintSet("UU")
    np.testing.assert_allclose(layout.positions(layout.project(outside, box)), [0.05, 1.0])
    assert "s_actuator = 0.5" in layout.describe(gamma)
    with pytest.raises(ValueError, match="positions \\(2,\\)"):
        layout.join(layout.areas(GAMMA), layout.gains(GAMMA))
    with pytest.raises(ValueError, match="design_positions must be one of"):
        cj.Scenario(design_positions="tip")
    with pytest.raises(ValueError, match="placement along the beam is the planar model's"):
        cj.SpatialScenario(design_positions="sensor")


def test_designed_positions_at_the_tip_are_the_tip_model_and_their_gradient_is_l_dj_dx():
    """s = 1 for both: J bit for bit and dJ/d(areas, gains) as the tip model's (as the
    fields at L, above). Inside an element, dJ/ds = L dJ/dx of the position field (1e-9)
    and matches central differences in s (step 1e-5, O(h^2); 1e-5 of the derivative)."""
    tol = dict(rtol=1e-11, atol=1e-11)
    both = _short(design_positions="both", **tol)
    at_tip = _placed_design(both, GAMMA, [1.0, 1.0])
    value, gradient = jax.value_and_grad(cj.performance_index)(at_tip, both)
    tip_value, exact = jax.value_and_grad(cj.performance_index)(GAMMA, _short(**tol))
    assert float(value) == float(tip_value)
    assert np.linalg.norm(gradient[:14] - exact) <= 1e-11 * np.linalg.norm(exact)

    s_act, s_sen = 0.615, 0.85  # 12.3 m and 17 m
    gamma = _placed_design(both, GAMMA, [s_act, s_sen])
    d_s = jax.grad(cj.performance_index)(gamma, both)[14:]
    fields = dict(actuator_position=20.0 * s_act, sensor_position=20.0 * s_sen)

    def j_of_x(x, name):
        return cj.performance_index(GAMMA, _short(**tol, **{**fields, name: x}))

    for k, name in enumerate(("actuator_position", "sensor_position")):
        d_x = float(jax.grad(j_of_x)(fields[name], name))
        assert float(d_s[k]) == pytest.approx(20.0 * d_x, rel=1e-9)
    h = 1e-5
    for k in range(2):
        up, down = (gamma.at[14 + k].add(step) for step in (h, -h))
        fd = (float(J(up, both)) - float(J(down, both))) / (2 * h)
        assert abs(float(d_s[k]) - fd) <= 1e-5 * abs(fd), (k, float(d_s[k]), fd)


@pytest.mark.raises_in_jit
def test_a_designed_position_outside_its_box_is_refused_naming_the_field():
    both = _short(design_positions="both")
    with pytest.raises(Exception, match="design positions s = x / L must lie in"):
        cj.performance_index(_placed_design(both, GAMMA, [1.2, 1.0]), both)


def test_minimize_moves_designed_positions_within_their_box_and_files_keep_them(tmp_path):
    """From the actuator at 15 m and the sensor at the tip: five SPG iterations lower J,
    keep s in [1 / n_elements, 1] and report it; a saved design reloads with its layout,
    and a scenario mapping keeps `design_positions`."""
    scenario, gamma0 = cj.starting_point(
        _short(design_positions="both", actuator_position=15.0), calibrate=False
    )
    np.testing.assert_array_equal(scenario.design.positions(gamma0), [0.75, 1.0])
    problem = cj.Problem(scenario, cj.ConstraintSet("UC", area_sum=10.0))
    record = cj.minimize(
        problem, cj.OPTIMIZERS["spg"](), scenario.design.to_scaled(gamma0), max_iter=5
    )
    assert record.J < record["history"][0]["f"]
    placed = record.positions
    assert set(placed) == {"s_actuator", "s_sensor"}
    assert all(0.05 <= s <= 1.0 for s in placed.values()), placed
    assert placed != {"s_actuator": 0.75, "s_sensor": 1.0}  # the optimizer moved them
    assert len(record.gains) == 4 and "positions x / L: s_actuator" in record.summary()
    saved = cj.load_design(cj.save_design(tmp_path / "d.json", record.gamma, scenario, record))
    assert saved.scenario.design_positions == "both"
    np.testing.assert_array_equal(saved.gamma, record.gamma)
    assert cj.scenario_from_mapping(cj.scenario_to_mapping(scenario)).design_positions == "both"


@pytest.mark.loop
def test_the_sweep_and_runs_start_designed_positions_where_the_scenario_puts_them():
    """A `--scenario` that designs both positions: case 1's start appends s = 0.6 (the
    actuator's field, 12 m) and 1 (the tip); a run warm-started on another's design takes
    its positions, one warm-started on its areas keeps its own."""
    from experiments.cases import RunOptions, case_run
    from experiments.engine.tasks import Run, RunResult
    from experiments.evaluations import design

    base = cj.scenario_to_mapping(cj.Scenario(design_positions="both", actuator_position=12.0))
    run = case_run("1", RunOptions(scenario=base))
    assert len(run.gamma0) == 16 and run.gamma0[-2:] == (0.6, 1.0)
    layout = cj.scenario_from_mapping(run.scenario).design
    final = {
        "xi": [1.1] * 10,
        "gains": [2.0, 20.0, 0.05, 0.5],
        "positions": {"s_actuator": 0.7, "s_sensor": 0.9},
    }
    z0 = layout.to_scaled(np.asarray(run.gamma0))
    after = RunResult(run, record={"history": [{"z": list(z0)}]}, final=final)
    assert after.gamma[-2:] == [0.7, 0.9]
    # The sweep's evaluations read a case's start in its own layout, positions included.
    np.testing.assert_allclose(design(after, "initial"), run.gamma0, rtol=1e-15)
    warm_design = Run("b", run.scenario, "CU", None, after="1", warm="design")
    np.testing.assert_array_equal(
        warm_design.start(layout, after)[-6:], [2.0, 20.0, 0.05, 0.5, 0.7, 0.9]
    )
    warm_areas = Run("c", run.scenario, "CU", run.gamma0, after="1", warm="areas")
    np.testing.assert_array_equal(warm_areas.start(layout, after)[-2:], [0.6, 1.0])


def test_gauss_newton_puts_a_position_pushed_out_of_its_box_on_the_bound():
    """The two-metric step's active set takes the positions too: the actuator at s =
    0.995, within epsilon (0.01) of the tip and pushed past it by dJ/ds < 0, lands on s = 1
    exactly in the first iteration, while the rest of the design moves and J falls."""
    scenario, gamma0 = cj.starting_point(
        _short(design_positions="actuator", actuator_position=19.9), calibrate=False
    )
    assert float(jax.grad(cj.performance_index)(gamma0, scenario)[-1]) < 0
    problem = cj.Problem(scenario, cj.ConstraintSet("UC", area_sum=10.0))
    record = cj.minimize(
        problem, cj.OPTIMIZERS["gauss-newton"](), scenario.design.to_scaled(gamma0), max_iter=2
    )
    assert record.J < record["history"][0]["f"]
    assert record["history"][1]["z"][-1] == 1.0 and record.positions == {"s_actuator": 1.0}
