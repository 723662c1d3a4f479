"""The discrete adjoint (`csid_jax.DiscreteAdjoint`, J's default reverse mode): the exact
derivative of the discrete solution, against diffrax's reverse and forward modes, central
differences, and the closed-form derivative with respect to the end time."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj
from csid_jax._shared import torque_switch_times
from csid_jax._solve._discrete_adjoint import _solve, _step_end, runge_kutta_step
from csid_jax._solve._simulate import SOLVERS, solve, state_scales

from .helpers import central_difference

CHECKPOINT = diffrax.RecursiveCheckpointAdjoint(checkpoints=4096)


def _gradient(adjoint, scenario):
    return jax.jit(jax.grad(lambda x: cj.performance_index(x, scenario, adjoint=adjoint)))


def _loose(solver="dopri8"):
    """A 40 s manoeuvre at rtol = atol = 1e-7: few steps. The adjoints differentiate the
    same discrete solution at any tolerance, so their agreement needs no tight one."""
    return cj.Scenario(t_final=40.0, slew_time=30.0, rtol=1e-7, atol=1e-7, solver=solver)


def _designs():
    rng = np.random.default_rng(7)
    uniform = cj.initial_design("uniform")
    return {
        "uniform": uniform,
        "tailored": cj.initial_design("tailored"),
        "random": uniform * rng.uniform(0.7, 1.3, uniform.shape),
    }


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_replayed_steps_reproduce_diffrax_states(solver):
    """The backward pass linearizes one Runge-Kutta step per accepted step, rebuilt from
    the tableau and the saved step times (just before and after each torque switch):
    replayed from each saved state it must land on diffrax's next state to rounding."""
    sc = _loose(solver)
    field = cj.closed_loop(cj.initial_design("uniform"), sc)
    jumps = torque_switch_times(sc.slew_time)
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(rtol=sc.rtol, atol=sc.atol * state_scales(sc)), jump_ts=jumps
    )
    dynamic, static = eqx.partition(field, eqx.is_inexact_array)
    differentiable = (
        dynamic,
        cj.initial_state(sc),
        {"t1": sc.t_final, "jump_ts": jumps},
        (controller, None),
    )
    sol = _solve(
        differentiable, static, 0.0, SOLVERS[solver](), sc.max_steps, diffrax.SaveAt(steps=True)
    )
    n = int(sol.stats["num_accepted_steps"])
    ts, ys = sol.ts[:n], sol.ys[:n]
    step = jax.vmap(runge_kutta_step(static, SOLVERS[solver]().tableau), in_axes=(0, 0, 0, None))
    starts = jnp.concatenate([jnp.zeros(1), ts[:-1]])
    ends = jax.vmap(lambda t: _step_end(t, jumps))(ts)
    replayed = step(starts, ends, jnp.concatenate([cj.initial_state(sc)[None], ys[:-1]]), dynamic)
    assert bool(jnp.any(ends != ts)), (
        "no step ended at a torque switch: the test would not cover them"
    )
    error = np.max(np.abs(np.asarray(replayed - ys)) / np.asarray(state_scales(sc)))
    assert error < 1e-11, error


@pytest.mark.parametrize(
    "solver",
    [pytest.param(s, marks=() if s == "dopri8" else pytest.mark.slow) for s in sorted(SOLVERS)],
)
def test_gradient_equals_diffrax_reverse_and_forward_mode(solver):
    """Step sizes are constants in diffrax's derivatives too, so all three differentiate
    the same discrete solution: they must agree to rounding (1e-9 relative, issue 21)."""
    sc = _loose(solver)
    discrete, checkpoint = _gradient(cj.DiscreteAdjoint(), sc), _gradient(CHECKPOINT, sc)
    forward = jax.jit(
        jax.jacfwd(lambda x: cj.performance_index(x, sc, adjoint=diffrax.ForwardMode()))
    )
    designs = _designs() if solver == "dopri8" else {"random": _designs()["random"]}
    for name, gamma in designs.items():
        g = np.asarray(discrete(gamma))
        references = (
            (checkpoint(gamma), forward(gamma)) if solver == "dopri8" else (checkpoint(gamma),)
        )
        for reference in references:
            reference = np.asarray(reference)
            error = np.linalg.norm(g - reference) / np.linalg.norm(reference)
            assert error < 1e-9, (solver, name, error)


def test_gradient_matches_central_differences_on_a_random_design(short):
    gamma = _designs()["random"]
    g = np.asarray(_gradient(cj.DiscreteAdjoint(), short)(gamma))
    fd = np.array(
        [
            central_difference(
                lambda x: float(cj.performance_index(x, short)), gamma, i, rel_step=1e-4
            )
            for i in range(short.n_design)
        ]
    )
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7 * np.abs(g).max())


def test_time_derivatives(short):
    """dJ/dt_final is J's integrand at t_final (Leibniz's rule: J = a M_B + the integrals
    of the cost rates); dJ/dt_m, where the torque switches move with t_m, against central
    differences."""
    gamma = cj.initial_design("uniform")
    grad = eqx.filter_jit(eqx.filter_grad(lambda s: cj.performance_index(gamma, s)))(short)
    field = cj.closed_loop(gamma, short)
    sol = solve(field, short, diffrax.SaveAt(t1=True), CHECKPOINT)
    rates = field(short.t_final, sol.ys[-1], None)[field.layout.costs]
    weights = 0.5 * jnp.stack([short.w_q, short.w_r, short.w_s])
    np.testing.assert_allclose(float(grad.t_final), float(weights @ rates), rtol=1e-8)

    def j_of_slew(tm):
        return float(
            cj.performance_index(gamma, eqx.tree_at(lambda s: s.slew_time, short, jnp.asarray(tm)))
        )

    fd = (j_of_slew(short.slew_time + 1e-3) - j_of_slew(short.slew_time - 1e-3)) / 2e-3
    np.testing.assert_allclose(float(grad.slew_time), fd, rtol=1e-5)


@pytest.fixture(scope="module")
def hessian_reference():
    """At the tailored design of the 40 s manoeuvre: J's Hessian in gamma by
    forward-over-forward through diffrax (`ForwardMode`, no adjoint involved), compiled
    once for the Hessian tests below."""
    sc = _loose()
    gamma = cj.initial_design("tailored")
    reference = jax.jit(
        jax.jacfwd(jax.jacfwd(lambda x: cj.performance_index(x, sc, adjoint=diffrax.ForwardMode())))
    )(gamma)
    return sc, gamma, np.asarray(reference)


@pytest.mark.slow
def test_hessian_and_hessian_vector_product(hessian_reference):
    """Forward over the discrete adjoint's reverse pass: `jax.hessian` and jvp-of-grad
    against forward-over-forward through diffrax (`ForwardMode`), symmetric."""
    short, gamma, reference = hessian_reference
    hessian = np.asarray(jax.jit(jax.hessian(lambda x: cj.performance_index(x, short)))(gamma))
    assert np.linalg.norm(hessian - reference) / np.linalg.norm(reference) < 1e-9
    assert np.linalg.norm(hessian - hessian.T) / np.linalg.norm(hessian) < 1e-9
    v = jnp.linspace(-1.0, 1.0, short.n_design)
    hvp = jax.jit(
        lambda x, v: jax.jvp(jax.grad(lambda x: cj.performance_index(x, short)), (x,), (v,))[1]
    )
    np.testing.assert_allclose(
        hvp(gamma, v), reference @ np.asarray(v), rtol=1e-8, atol=1e-10 * np.abs(reference).max()
    )


def test_refuses_saved_trajectories():
    with pytest.raises(ValueError, match="final state only"):
        cj.simulate(cj.initial_design("uniform"), _loose(), adjoint=cj.DiscreteAdjoint())


def test_changing_the_design_changes_the_gradient():
    grad = _gradient(cj.DiscreteAdjoint(), _loose())
    designs = _designs()
    assert not np.allclose(grad(designs["uniform"]), grad(designs["random"]), rtol=1e-3)


@pytest.mark.slow
def test_objective_exact_hessian_in_scaled_variables(hessian_reference):
    """`PerformanceObjective.value_grad_exact_hessian` (what `ProjectedNewton` uses): J,
    its gradient and its Hessian in z = [xi, log G] against the chain rule through
    gamma = [xi, exp(log G)]: dJ/dz = D dJ/dgamma and
    d^2J/dz^2 = D H D + diag(dJ/dgamma * d^2gamma/dz^2), where D = d gamma/dz is 1 on the
    areas and G on the gains, and so is d^2gamma/dz^2 on the gains (0 on the areas); H is
    the forward-over-forward Hessian in gamma."""
    sc, gamma, hessian = hessian_reference
    z = jnp.asarray(sc.design.to_scaled(gamma))
    f, g, h = cj.PerformanceObjective(sc).value_grad_exact_hessian(z)
    gradient = np.asarray(_gradient(cj.DiscreteAdjoint(), sc)(gamma))
    layout, gains = sc.design, np.asarray(sc.design.gains(gamma))
    d = layout.join(np.ones(layout.n_sections), gains)  # d gamma / dz
    curvature = layout.join(np.zeros(layout.n_sections), gains)  # d^2 gamma / dz^2
    expected_h = d[:, None] * hessian * d[None, :] + np.diag(gradient * curvature)
    # J and its gradient come out of 14 batched jvps, whose kernels round differently.
    np.testing.assert_allclose(float(f), float(cj.performance_index(gamma, sc)), rtol=1e-9)
    np.testing.assert_allclose(g, d * gradient, rtol=1e-9, atol=1e-12 * float(np.abs(g).max()))
    assert np.linalg.norm(np.asarray(h) - expected_h) / np.linalg.norm(expected_h) < 1e-9


def _decay(k, t, y, args):
    return -k * y


def test_any_vector_field_against_the_closed_form():
    """`solve_final_state` on dy/dt = -k y, y(T) = y0 exp(-k T): d y(T)/d y0 = exp(-k T),
    d y(T)/dk = -T y0 exp(-k T), to the solver's accuracy; a closure over arrays is refused."""
    k, horizon, y0 = 0.5, 2.0, jnp.array([1.0, -2.0, 3.0])

    def total(y0, k):
        field = jax.tree_util.Partial(_decay, k)
        controller = diffrax.PIDController(rtol=1e-12, atol=1e-12)
        sol = cj.solve_final_state(
            field, diffrax.Tsit5(), 0.0, horizon, y0, controller, max_steps=10_000
        )
        return jnp.sum(sol.ys)

    d_y0, d_k = jax.grad(total, argnums=(0, 1))(y0, jnp.asarray(k))
    np.testing.assert_allclose(d_y0, np.exp(-k * horizon), rtol=1e-9)
    np.testing.assert_allclose(d_k, -horizon * float(jnp.sum(y0)) * np.exp(-k * horizon), rtol=1e-9)

    def closure(y0, k):
        sol = cj.solve_final_state(
            lambda t, y, args: -k * y,
            diffrax.Tsit5(),
            0.0,
            horizon,
            y0,
            diffrax.ConstantStepSize(),
            max_steps=100,
            dt0=0.1,
        )
        return jnp.sum(sol.ys)

    with pytest.raises(ValueError, match="closing over arrays"):
        closure(y0, jnp.asarray(k))


def test_vmap_of_the_gradient_over_designs_with_different_step_counts():
    """Batched, the backward loop runs to the longest solve's steps; each design's
    gradient must be its own (to 1e-9: batched kernels round differently)."""
    sc = _loose()
    designs = _designs()
    # Designs far apart in steps (uniform 512-513, tailored 484): round-off moves a count
    # by a few steps from CPU to CPU (uniform and random took 512 and 513 steps with AVX2
    # code, 513 and 507 with SSE4.2 code), so two close counts may coincide elsewhere.
    batch = jnp.stack([designs["uniform"], designs["tailored"]])
    steps = [int(cj.cost_breakdown(g, sc).num_steps) for g in batch]
    assert steps[0] != steps[1]
    batched = jax.jit(jax.vmap(jax.grad(lambda x: cj.performance_index(x, sc))))(batch)
    single = _gradient(cj.DiscreteAdjoint(), sc)
    for row, gamma in zip(batched, batch):
        np.testing.assert_allclose(
            row, single(gamma), rtol=1e-9, atol=1e-12 * float(jnp.abs(row).max())
        )
