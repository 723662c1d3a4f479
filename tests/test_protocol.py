"""The model protocol (csid_jax._model): a third model, written here and registered in
this file alone, gets J, jax.grad, simulate, the slew check and minimize with no library
file edited; a Scenario subclass that registers nothing is refused; the registry's own
refusals.

The third model is a rigid hub with a rigid boom (no flexibility, no orbit): I theta'' =
T, I = J3 + the boom's inertia about the hub centre, under the bang-bang torque T_rb that
slews the nominal (uniform-boom) body of inertia I*, and the attitude feedback
T = T_rb - G1 (theta - theta_ref) - G2 (dtheta - dtheta_ref); its reference is that
nominal rigid body. The checks: the reference ends exactly on the command (the closed
form T* t_m^2 / (4 I*) = slew_angle), and dJ/dgamma equals central differences.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import Array, Float

import csid_jax as cj

from .helpers import TOY_3D, central_difference


class RigidScenario(cj.Scenario):
    """The paper's fields; its design is the boom's areas and the two attitude gains."""

    @property
    def design(self) -> cj.DesignLayout:
        return cj.DesignLayout(
            self.n_sections, gain_names=("G1", "G2"), gain_units=("N m/rad", "N m s/rad")
        )


class RigidLayout(cj.AbstractStateLayout):
    """[theta, dtheta, theta_ref, dtheta_ref, Q, R, S]."""

    @property
    def size(self) -> int:
        return 7

    @property
    def costs(self) -> slice:
        return slice(4, 7)


def _inertia(xi, s, xp):
    """J3 + the rigid boom's inertia about the hub centre, kg m^2 (sections of equal length)."""
    ends = s.hub_radius + s.beam_length * xp.arange(xi.shape[0] + 1, dtype=float) / xi.shape[0]
    return s.hub_inertia + s.density * s.area_ref * xi @ ((ends[1:] ** 3 - ends[:-1] ** 3) / 3)


class RigidClosedLoop(cj.AbstractClosedLoop):
    inertia: Float[Array, ""]
    reference_inertia: Float[Array, ""]
    mass: Float[Array, ""]
    gains: Float[Array, " 2"]
    torque_amplitude: Float[Array, ""]
    slew_time: Float[Array, ""]
    layout: RigidLayout

    def controls(self, t, y):
        t_rb = cj.reference_torque(t, self.torque_amplitude, self.slew_time)
        return t_rb - self.gains[0] * (y[0] - y[2]) - self.gains[1] * (y[1] - y[3]), t_rb

    def residuals(self, t, y, controls=None):
        torque, t_rb = self.controls(t, y) if controls is None else controls
        return jnp.zeros(1), jnp.stack([torque - t_rb]), jnp.stack([y[0] - y[2], y[1] - y[3]])

    def structural_mass(self):
        return self.mass

    def fastest_mode(self):
        return jnp.sqrt(self.gains[0] / self.inertia)  # no structure: the attitude loop's

    def state_groups(self):
        return (cj.StateGroup("attitude", (0, 1), False, self.inertia),)

    def attitude_feedback(self, t, y):
        torque, t_rb = self.controls(t, y)
        return torque - t_rb

    def without_attitude_feedback(self):
        return eqx.tree_at(lambda f: f.gains, self, jnp.zeros(2))

    def __call__(self, t, y, args):
        del args
        torque, t_rb = controls = self.controls(t, y)
        rates = jnp.stack([r @ r for r in self.residuals(t, y, controls)])
        accelerations = jnp.stack(
            [y[1], torque / self.inertia, y[3], t_rb / self.reference_inertia]
        )
        return jnp.concatenate([accelerations, rates])


def rigid_closed_loop(gamma, scenario) -> RigidClosedLoop:
    xi, gains = scenario.design.split(jnp.asarray(gamma, dtype=jnp.float64))
    nominal = _inertia(jnp.ones(scenario.n_sections), scenario, jnp)
    return RigidClosedLoop(
        inertia=_inertia(xi, scenario, jnp),
        reference_inertia=nominal,
        mass=cj.beam_mass(xi, scenario),
        gains=gains,
        torque_amplitude=4 * scenario.slew_angle * nominal / scenario.slew_time**2,
        slew_time=scenario.slew_time,
        layout=RigidLayout(),
    )


def rigid_initial_state(s):
    zero = jnp.zeros(())
    return jnp.stack([s.theta0, s.theta_rate0, s.theta0, s.theta_rate0, zero, zero, zero])


def rigid_state_scales(s):
    return jnp.concatenate(
        [jnp.array([1.0, 1e-2, 1.0, 1e-2]), 1.0 / jnp.stack([s.w_q, s.w_r, s.w_s])]
    )


class RigidTrajectory(eqx.Module):
    t: Float[Array, " times"]
    theta: Float[Array, " times"]
    theta_ref: Float[Array, " times"]
    torque: Float[Array, " times"]
    succeeded: object


def rigid_trajectory(field, ts, ys, sol, succeeded):
    torque, _ = jax.vmap(field.controls)(ts, ys)
    return RigidTrajectory(
        t=ts, theta=ys[:, 0], theta_ref=ys[:, 2], torque=torque, succeeded=succeeded
    )


def rigid_slew_check(gamma, scenario):
    # A rigid body of inertia I* under +-T* for t_m / 2 each turns by T* t_m^2 / (4 I*).
    field = rigid_closed_loop(gamma, scenario)
    turn = field.torque_amplitude * scenario.slew_time**2 / (4 * field.reference_inertia)
    return cj.SlewCheck(
        commanded=scenario.theta0 + scenario.slew_angle,
        reference_end=scenario.theta0 + turn,
        slew_angle=jnp.asarray(scenario.slew_angle),
    )


cj.register_model(
    RigidScenario,
    cj.Model(
        name="rigid hub (tests)",
        closed_loop=rigid_closed_loop,
        initial_state=rigid_initial_state,
        state_scales=rigid_state_scales,
        trajectory=rigid_trajectory,
        slew_check=rigid_slew_check,
        attitude_inertia=lambda xi, s: float(_inertia(np.asarray(xi, dtype=float), s, np)),
    ),
)

_J = jax.jit(cj.performance_index)
SCENARIO = RigidScenario(mu=0.0, orbit_radius=1.0, t_final=40.0, slew_time=30.0, n_sections=3)
GAMMA = jnp.array([1.2, 1.0, 0.8, 1.5, 15.0])


def test_a_third_model_gives_j_its_gradient_and_a_trajectory():
    J, gradient = jax.jit(jax.value_and_grad(cj.performance_index))(GAMMA, SCENARIO)
    assert np.isfinite(float(J)) and float(J) > 0
    for i in range(GAMMA.shape[0]):  # the adjoint against central differences
        fd = central_difference(lambda g: float(_J(g, SCENARIO)), GAMMA, i)
        np.testing.assert_allclose(float(gradient[i]), fd, rtol=1e-5, atol=1e-9)
    trajectory = cj.simulate(GAMMA, SCENARIO, jnp.linspace(0.0, 40.0, 9))
    assert isinstance(trajectory, RigidTrajectory) and bool(trajectory.succeeded)
    # The nominal reference ends on the command, and stays there (the closed form).
    np.testing.assert_allclose(
        float(trajectory.theta_ref[-1]), float(SCENARIO.theta0 + SCENARIO.slew_angle), atol=1e-8
    )
    assert bool(cj.slew_check(GAMMA, SCENARIO).ok)
    # The mass term charges the model's structural mass.
    heavy = eqx.tree_at(lambda s: s.mass_weight, SCENARIO, 1.0)
    np.testing.assert_allclose(
        float(cj.performance_index(GAMMA, heavy) - J),
        float(cj.beam_mass(GAMMA[:3], SCENARIO)),
        rtol=1e-9,
    )


@pytest.mark.loop
def test_the_third_models_linearization_is_the_rigid_pd_loop():
    # I s^2 + G2 s + G1 = 0: s = -zeta w_n +- i w_n sqrt(1 - zeta^2), w_n = sqrt(G1 / I),
    # zeta = G2 / (2 sqrt(G1 I)) (any text on second-order systems, e.g. Ogata, Modern
    # Control Engineering, 5th ed., sec. 5-3). The reference is an input: it is held.
    inertia = _inertia(np.asarray(GAMMA[:3]), SCENARIO, np)
    g1, g2 = float(GAMMA[3]), float(GAMMA[4])
    expected = np.roots([inertia, g2, g1])
    for at in ("initial", "end", 12.5):
        lin = cj.linearize(GAMMA, SCENARIO, at)
        assert lin.jacobian.shape == (2, 2)
        np.testing.assert_allclose(
            np.sort_complex(np.asarray(lin.eigenvalues)), np.sort_complex(expected), rtol=1e-12
        )
        np.testing.assert_allclose(
            np.asarray(lin.damping_ratios), g2 / (2 * np.sqrt(g1 * inertia)), rtol=1e-12
        )
        np.testing.assert_allclose(np.asarray(lin.frequencies), np.sqrt(g1 / inertia), rtol=1e-12)
        assert lin.labels() == ("rigid: attitude", "rigid: attitude")
    assert "rigid: attitude" in lin.summary() and "t = 12.5 s" in lin.summary()
    # Broken at the torque, L(s) = (G2 s + G1) / (I s^2): |L| = 1 at
    # w_c^2 = (G2^2 + sqrt(G2^4 + 4 I^2 G1^2)) / (2 I^2), where the phase margin is
    # atan(G2 w_c / G1); the phase never reaches -180 deg at a finite w: no gain margin.
    w_c = np.sqrt((g2**2 + np.sqrt(g2**4 + 4 * inertia**2 * g1**2)) / (2 * inertia**2))
    margins = lin.margins()
    np.testing.assert_allclose(np.asarray(lin.input_matrix)[:, 0], [0.0, 1 / inertia], atol=1e-15)
    np.testing.assert_allclose(float(margins.gain_crossover[0]), w_c, rtol=1e-9)
    np.testing.assert_allclose(
        float(margins.phase_margin[0]), np.degrees(np.arctan(g2 * w_c / g1)), rtol=1e-9
    )
    assert np.isinf(float(margins.gain_margin[0])) and np.isnan(float(margins.phase_crossover[0]))


def test_a_damping_floor_on_the_third_model_is_its_closed_form_penalty():
    # zeta = G2 / (2 sqrt(G1 I)) (the closed form above): below the floor, the penalty is
    # w/2 x 2 (floor - zeta)^2 (a complex pair), and J + penalty has J's gradient plus
    # the penalty's; minimized, the floor holds to about |dJ/dz| / w.
    inertia = _inertia(np.asarray(GAMMA[:3]), SCENARIO, np)
    zeta = float(GAMMA[4]) / (2 * np.sqrt(float(GAMMA[3]) * inertia))
    floor = cj.MarginFloor(SCENARIO, min_damping=zeta + 0.2, above=0.0, weight=50.0)
    z = SCENARIO.design.to_scaled(GAMMA)
    np.testing.assert_allclose(np.asarray(floor.shortfalls(z)), 0.2, rtol=1e-10)
    j = float(_J(GAMMA, SCENARIO))
    np.testing.assert_allclose(float(floor.value(z)), j + 50.0 * 0.2**2, rtol=1e-10)
    _, gradient = floor.value_and_grad(z)
    for i in range(z.shape[0]):
        fd = central_difference(lambda x: float(floor.value(x)), jnp.asarray(z), i)
        np.testing.assert_allclose(float(gradient[i]), fd, rtol=1e-5, atol=1e-8)
    # J's own optimum is overdamped (zeta = 1): the floor does not bind there, so J +
    # penalty, started below the floor, reaches J's infimum as J does.
    runs = [
        cj.minimize(
            cj.Problem(o, cj.ConstraintSet("CU")), cj.ProjectedGaussNewton(), z, max_iter=60
        )
        for o in (SCENARIO, floor)
    ]
    assert [r.reason for r in runs] == [cj.StopReason.GRADIENT_TOLERANCE] * 2
    lin = cj.linearize(jnp.asarray(runs[0].gamma), SCENARIO, "initial")
    assert float(lin.least_damping_ratio()) > floor.min_damping
    assert runs[0].J < 1e-9 * j and runs[1].J < 1e-9 * j  # both reach J's infimum, 0
    np.testing.assert_allclose(runs[1]["problem"]["margin_floor"]["min_damping"], zeta + 0.2)
    with pytest.raises(ValueError, match="MarginFloor.min_damping"):
        cj.MarginFloor(SCENARIO, min_damping=-0.1)
    with pytest.raises(ValueError, match="MarginFloor.min_phase_margin"):
        cj.MarginFloor(SCENARIO, min_phase_margin=200.0)


def test_a_third_model_is_optimized_by_minimize():
    problem = cj.Problem(SCENARIO, cj.ConstraintSet("CU"))
    z0 = SCENARIO.design.to_scaled(GAMMA)
    record = cj.minimize(problem, cj.ProjectedGaussNewton(), z0, max_iter=3)
    assert record.J < float(cj.performance_index(GAMMA, SCENARIO))
    assert record.slew is not None and record.slew.ok
    assert (
        record.gains.shape == (2,)
        and "G2 = " in record.summary()
        and "N m s/rad" in record.summary()
    )


@pytest.mark.loop
def test_a_scenario_subclass_that_registers_nothing_is_refused():
    """It would otherwise run its parent's model silently."""

    class Unregistered(cj.Scenario):
        pass

    scenario = Unregistered()
    for call in (
        lambda: cj.performance_index(cj.initial_design("uniform"), scenario),
        lambda: cj.simulate(cj.initial_design("uniform"), scenario),
        lambda: cj.initial_state(scenario),
        lambda: cj.slew_check(cj.initial_design("uniform"), scenario),
    ):
        with pytest.raises(
            TypeError, match="No model is registered for Unregistered.*register_model"
        ):
            call()


@pytest.mark.loop
def test_the_registry_refuses_what_it_cannot_serve():
    model = cj.model_of(cj.Scenario())
    with pytest.raises(ValueError, match="has a model already"):
        cj.register_model(cj.Scenario, model)
    with pytest.raises(TypeError, match="Scenario subclass"):
        cj.register_model(dict, model)
    with pytest.raises(TypeError, match="csid_jax.Model"):
        cj.register_model(type("Other", (cj.Scenario,), {}), "planar")
    with pytest.raises(TypeError, match="expected a csid_jax.Scenario"):
        cj.model_of({"hub_mass": 1.0})
    assert cj.model_of(cj.SpatialScenario()).name == "spatial" and model.name == "planar"


def test_the_discrete_adjoint_serves_the_third_model_exactly():
    """The default adjoint's gradient equals diffrax's reverse mode through the same steps
    (to 1e-9, as for the planar and 3-D models)."""
    reverse = jax.grad(
        lambda g: cj.performance_index(g, SCENARIO, adjoint=diffrax.RecursiveCheckpointAdjoint())
    )
    np.testing.assert_allclose(
        np.asarray(jax.grad(cj.performance_index)(GAMMA, SCENARIO)),
        np.asarray(reverse(GAMMA)),
        rtol=1e-9,
    )


# --- The protocol's battery, on every model the registry serves (jax-md's manner): a toy
# spacecraft of each model (3 sections, 2 modes a plane, an 8 s manoeuvre), and the third
# model above. A model registered later gets the battery by adding its toy here.
TOYS = {
    "planar": cj.Scenario(
        n_sections=3, elements_per_section=1, n_modes=2, t_final=8.0, slew_time=6.0
    ),
    "spatial": cj.SpatialScenario(**TOY_3D),  # tests/helpers.py
    "rigid": SCENARIO,
    "appendages": cj.AppendageScenario(
        (
            cj.Appendage("wing+", mount=(0.0, 1.0, 0.0), axis=(0.0, 1.0, 0.0), areas="wings"),
            cj.Appendage("wing-", mount=(0.0, -1.0, 0.0), axis=(0.0, -1.0, 0.0), areas="wings"),
        ),
        **TOY_3D,
    ),  # two mirrored wings sharing one set of 3 areas
}


def _toy_design(scenario) -> jnp.ndarray:
    layout = scenario.design
    gains = jnp.asarray([1.5, 15.0, 2.0, 3.0][: layout.n_gains])
    return jnp.asarray(layout.join(jnp.array([1.2, 1.0, 0.8]), gains))


@pytest.fixture(params=sorted(TOYS))
def toy(request):
    return TOYS[request.param]


@pytest.mark.loop
def test_every_model_is_registered_under_its_own_name(toy):
    model = cj.model_of(toy)
    names = {"planar", "spatial", "rigid hub (tests)", "appendages"}
    assert isinstance(model, cj.Model) and model.name in names
    assert cj.model_of(type(toy)()) is model  # by the scenario's type, not its values


@pytest.mark.loop
def test_the_closed_loop_and_its_state_agree_on_the_layout(toy):
    gamma = _toy_design(toy)
    field = cj.closed_loop(gamma, toy)
    assert isinstance(field, cj.AbstractClosedLoop)
    assert isinstance(field.layout, cj.AbstractStateLayout)
    y0 = cj.initial_state(toy)
    assert y0.shape == (field.layout.size,) == cj.state_scales(toy).shape
    dy = field(0.0, y0, None)
    assert dy.shape == y0.shape and bool(jnp.all(jnp.isfinite(dy)))
    # The costs are the last integrands (Q, R, S); they start at zero and do not decrease.
    assert field.layout.costs.stop - field.layout.costs.start == 3
    np.testing.assert_array_equal(np.asarray(y0[field.layout.costs]), 0.0)
    assert bool(jnp.all(dy[field.layout.costs] >= 0))
    # The structural mass is the beam's, rho A0 (L / n) sum(xi), whatever the model (the
    # appendages' toy: two such beams sharing the areas).
    n = toy.design.n_sections
    copies = len(toy.appendages) if isinstance(toy, cj.AppendageScenario) else 1
    expected = copies * toy.density * toy.area_ref * toy.beam_length / n * float(jnp.sum(gamma[:n]))
    np.testing.assert_allclose(float(field.structural_mass()), expected, rtol=1e-12)
    assert float(field.fastest_mode()) >= 0.0
    controls = field.controls(0.0, y0)
    assert all(bool(jnp.all(jnp.isfinite(jnp.asarray(c)))) for c in controls)


def test_the_linearization_is_the_fields_jacobian_and_names_every_state(toy):
    gamma = _toy_design(toy)
    lin = cj.linearize(gamma, toy, "initial")  # at a solved state: tests/test_linearize.py
    field, groups = cj.closed_loop(gamma, toy), lin.groups
    states = sorted(i for g in groups for i in g.states)
    # The spacecraft's own states, each in one group: not the reference nor J's integrals.
    assert len(states) == len(set(states)) == lin.jacobian.shape[0]
    assert not set(states) & set(range(field.layout.size)[field.layout.costs])
    # Against central differences of the vector field about that state (float64,
    # step 1e-5 of each state's scale), in scaled units D^-1 A D (D the states' scales, so
    # metres and radians compare): every entry within 1e-6 of the largest. The
    # differences' round-off is eps |dy/dt| / h, near 1e-10 of it here.
    y, t = np.asarray(lin.state), float(lin.t)
    scales = np.asarray(cj.state_scales(toy))[states]
    rate = jax.jit(lambda y: field(t, y, None))
    fd = np.empty(lin.jacobian.shape)
    for column, i in enumerate(states):
        h = 1e-5 * scales[column]
        up, down = y.copy(), y.copy()
        up[i] += h
        down[i] -= h
        fd[:, column] = (np.asarray(rate(up)) - np.asarray(rate(down)))[states] / (2 * h)
    scaled = np.asarray(lin.jacobian) * scales[None, :] / scales[:, None]
    fd_scaled = fd * scales[None, :] / scales[:, None]
    np.testing.assert_allclose(scaled, fd_scaled, rtol=0, atol=1e-6 * np.max(np.abs(scaled)))
    labels = lin.labels()
    assert len(labels) == lin.eigenvalues.shape[0]
    kinds = {g.name: g.flexible for g in groups}
    assert "attitude" in kinds and not kinds["attitude"]
    for label in labels:
        kind, name = label.split(": ", 1)
        assert kinds[name] == (kind == "flexible")


@pytest.mark.loop
def test_the_design_layout_names_the_gains_the_field_reads(toy):
    layout = toy.design
    assert layout.size == toy.n_sections + layout.n_gains and layout.n_gains == len(
        layout.gain_names
    )
    gamma = _toy_design(toy)
    with pytest.raises((ValueError, TypeError), match="gamma"):
        cj.closed_loop(gamma[:-1], toy)  # one gain short
    # Changing any gain changes the field, off the equilibrium: the closed loop reads each.
    scales = cj.state_scales(toy)
    y = cj.initial_state(toy) + 1e-3 * scales * jnp.arange(1, scales.shape[0] + 1) / scales.shape[0]
    base = np.asarray(cj.closed_loop(gamma, toy)(0.0, y, None))
    for i in range(toy.n_sections, layout.size):
        other = np.asarray(cj.closed_loop(gamma.at[i].multiply(2.0), toy)(0.0, y, None))
        assert not np.array_equal(base, other), layout.gain_names[i - toy.n_sections]


@pytest.mark.loop
def test_the_jump_times_are_the_reference_switches(toy):
    """The bang-bang reference switches at t_m / 2 and t_m (the solver steps onto them)."""
    from csid_jax._model import jump_times

    np.testing.assert_allclose(
        np.asarray(jump_times(toy)), [0.5 * float(toy.slew_time), float(toy.slew_time)], rtol=1e-15
    )


def test_minimize_compiles_nothing_after_its_first_iteration(toy):
    """Every program an iteration needs (J, the sensitivities, the line search's trials)
    is traced in the first iteration; later ones reuse them. Counted by JAX's own
    monitoring events: one per traced program (a jit cache miss), cached or not."""
    traced = []

    def listener(event, duration, **kwargs):
        if event == "/jax/core/compile/jaxpr_trace_duration":
            traced.append(duration)

    after = []  # programs traced by the end of each iteration, before the final slew check
    problem = cj.Problem(toy, cj.ConstraintSet("CU"))
    jax.clear_caches()  # an earlier test in this process may have traced the same programs
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        record = cj.minimize(
            problem,
            cj.ProjectedGaussNewton(),
            toy.design.to_scaled(_toy_design(toy)),
            max_iter=4,
            gtol=0.0,
            callback=lambda r: after.append(len(traced)) if r["reason"] is None else None,
        )
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert record["iteration"] == 4 and len(after) == 4  # the start and iterations 1-3
    assert after[0] > 0  # the first evaluation traced its programs
    assert after[1] == after[3], f"programs traced in iterations 2-3: {after[3] - after[1]}"


def test_every_model_broadcasts_and_promotes_explicitly(toy):
    """With rank promotion raising and dtype promotion strict, as diffrax's tests run, J,
    its gradient, the sensitivities, a trajectory and the slew check trace on every
    registered model: the library never lets `(n, 2) + (2,)` broadcast, nor an int array
    meet a float array, silently (issue 31; before it, the first failure was the finite
    elements' assembly). Both are checked when a program is traced, so J, the gradient
    and the sensitivities are traced only (`jax.eval_shape`), not compiled."""
    gamma = _toy_design(toy)
    jax.clear_caches()  # the promotions are checked at trace time: trace afresh
    with jax.numpy_rank_promotion("raise"), jax.numpy_dtype_promotion("strict"):
        for function in (cj.performance_index, jax.grad(cj.performance_index), cj.sensitivities):
            jax.eval_shape(function, gamma, toy)
        trajectory = cj.simulate(gamma, toy, jnp.linspace(0.0, float(toy.t_final), 5))
        assert bool(trajectory.succeeded)
        cj.slew_check(gamma, toy)
