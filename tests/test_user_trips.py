"""What a new user tripped on (issue 30), each fixed at the door: a hub that cannot exist,
a tiny slew axis, a 3-D key in a planar file, a gamma of no real dtype, jvp of J, saving a
design, and the progress lines of long first calls."""

from __future__ import annotations

import functools
import json

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

HUB = dict(hub_inertia_1=150.0, hub_inertia_2=220.0, hub_inertia=260.0)


@pytest.mark.parametrize(
    "inertias",
    [
        dict(hub_inertia_1=400.0),  # J1 = 400 > J2 + J3 = 260 (the defaults 130, 130)
        dict(hub_inertia_2=1300.0),  # a typo for 130
        dict(hub_inertia_1=10.0, hub_inertia_2=10.0, hub_inertia=25.0),  # J3 > J1 + J2
    ],
)
def test_a_hub_that_breaks_the_triangle_inequality_is_refused(inertias, tmp_path):
    """Principal inertias satisfy J1 <= J2 + J3 cyclically (J1 = int(y^2 + z^2) dm, ...):
    the constructor and a scenario file refuse any other triple, naming the three."""
    with pytest.raises(ValueError, match="triangle inequality") as error:
        cj.SpatialScenario(**inertias)
    for name in ("J1 =", "J2 =", "J3 ="):
        assert name in str(error.value)
    text = "\n".join(f"{k} = {v}" for k, v in inertias.items())
    path = tmp_path / "hub.toml"
    path.write_text(f'model = "spatial"\nw_q = 1.0\nw_r = 1.0\nw_s = 1.0\n{text}\n')
    with pytest.raises(ValueError, match=f"{path}.*triangle inequality"):
        cj.load_scenario(path)


def test_a_flat_hub_on_the_triangle_inequality_is_accepted():
    """Equality is a flat body (a plate normal to a3: J3 = J1 + J2), which exists."""
    scenario = cj.SpatialScenario(hub_inertia_1=100.0, hub_inertia_2=160.0, hub_inertia=260.0)
    np.testing.assert_array_equal(np.asarray(scenario.hub_inertias), [100.0, 160.0, 260.0])


@pytest.mark.raises_in_jit
def test_the_triangle_inequality_is_checked_under_jit():
    """A traced inertia is checked at run time (equinox's error), naming the fields."""

    @jax.jit
    def inertias(j1):
        return cj.SpatialScenario(hub_inertia_1=j1).checked().hub_inertias

    np.testing.assert_array_equal(np.asarray(inertias(200.0)), [200.0, 130.0, 130.0])
    with pytest.raises(Exception, match="triangle inequality"):
        jax.block_until_ready(inertias(300.0))


@pytest.mark.parametrize("model", [cj.Scenario, cj.SpatialScenario])
def test_j_runs_inside_a_users_jit_that_closes_over_the_scenario(model):
    """`jax.jit(lambda g: cj.performance_index(g, scenario))`, the scenario a constant
    of the user's program: its checks run on the known values (the 3-D hub's triangle
    inequality once called numpy on a traced stack there), and J is the one of the plain
    call, whose program it is."""
    from .helpers import SHORT_MANOEUVRE

    extra = HUB if model is cj.SpatialScenario else {}
    scenario = model(**SHORT_MANOEUVRE, **extra)
    gamma = cj.initial_design("uniform")
    inside = jax.jit(lambda g: cj.performance_index(g, scenario))(gamma)
    np.testing.assert_allclose(
        float(inside), float(cj.performance_index(gamma, scenario)), rtol=1e-12
    )


@pytest.mark.parametrize("scale", [1e-300, 1.0, 1e300])
def test_a_tiny_or_huge_slew_axis_is_normalised_safely(scale):
    """Any nonzero axis has a direction: (0.3, -0.5, 1) at 1e-300 (its square underflows)
    or 1e300 (it overflows) gives the unit axis of (0.3, -0.5, 1)."""
    axis = np.array([0.3, -0.5, 1.0])
    unit = np.asarray(cj.SpatialScenario(slew_axis=axis * scale).slew_unit_axis)
    np.testing.assert_allclose(unit, axis / np.linalg.norm(axis), rtol=1e-12)
    with pytest.raises(ValueError, match="nonzero vector"):
        cj.SpatialScenario(slew_axis=np.zeros(3))
    with pytest.raises(
        ValueError, match="too small to normalise"
    ):  # subnormal: XLA flushes it to zero
        cj.SpatialScenario(slew_axis=axis * 1e-320)


def test_a_3d_key_in_a_planar_file_names_its_model(tmp_path):
    """hub_inertia_1 in a planar file is no typo of hub_inertia (J3): the message says it
    belongs to model = "spatial" and offers no close planar name."""
    path = tmp_path / "planar.toml"
    path.write_text("w_q = 1.0\nw_r = 1.0\nw_s = 1.0\nhub_inertia_1 = 150.0\n")
    with pytest.raises(ValueError, match="a field of model = 'spatial'") as error:
        cj.load_scenario(path)
    assert "did you mean" not in str(error.value)
    path.write_text("w_q = 1.0\nw_r = 1.0\nw_s = 1.0\nhub_mas = 150.0\n")
    with pytest.raises(ValueError, match="did you mean 'hub_mass'"):  # a typo still gets its hint
        cj.load_scenario(path)


@pytest.mark.parametrize(
    "gamma, error, message",
    [
        (np.array(["1.0"] * 14), TypeError, "gamma must hold real numbers.*<U3"),
        (np.ones(14, dtype=complex), TypeError, "gamma must hold real numbers.*complex"),
        (np.ones(14, dtype=bool), TypeError, "gamma must hold real numbers.*bool"),
        ([None] * 14, TypeError, "gamma must hold real numbers.*object"),
        (np.full(14, np.nan), ValueError, "gamma must be finite"),
        (np.ones((14, 1)), ValueError, r"gamma must have shape \(14,\)"),
    ],
)
@pytest.mark.parametrize(
    "entry", [cj.performance_index, cj.simulate, cj.slew_check, cj.closed_loop]
)
def test_a_gamma_of_no_real_dtype_is_refused_at_every_door(entry, gamma, error, message):
    """Before anything is traced, naming gamma (a complex gamma was cast silently before)."""
    with pytest.raises(error, match=message):
        entry(gamma, cj.Scenario())


@pytest.mark.slow
def test_jvp_of_j_names_the_forward_mode_adjoint():
    """jax.jvp of J through the default (reverse-only) discrete adjoint says what to pass;
    with it, the jvp equals the gradient's projection (the same discrete solution)."""
    scenario = cj.Scenario(t_final=8.0, slew_time=6.0, n_sections=2, n_modes=1)
    gamma = jnp.concatenate([jnp.ones(2), cj.initial_design("uniform")[10:]])
    direction = jnp.ones_like(gamma)
    with pytest.raises(TypeError, match=r"adjoint=diffrax.ForwardMode\(\)"):
        jax.jvp(lambda g: cj.performance_index(g, scenario), (gamma,), (direction,))
    forward = functools.partial(
        cj.performance_index, scenario=scenario, adjoint=diffrax.ForwardMode()
    )
    _, tangent = jax.jvp(forward, (gamma,), (direction,))
    gradient = jax.grad(cj.performance_index)(gamma, scenario)
    np.testing.assert_allclose(float(tangent), float(gradient @ direction), rtol=1e-8)


@pytest.mark.parametrize("model", [cj.Scenario, cj.SpatialScenario])
def test_a_design_saved_with_its_scenario_loads_back_exactly(model, tmp_path):
    """save_design -> load_design: the same gamma, the same scenario field by field (to
    the bit: JSON holds every digit) and the same record."""
    extra = dict(**HUB, slew_axis=np.array([0.3, -0.5, 1.0])) if model is cj.SpatialScenario else {}
    scenario = model(w_q=1.2345678901234567, reference="design", **extra)
    gamma = np.asarray(cj.initial_design("tailored")) * np.pi / 3
    record = cj.OptimizationRecord(
        optimizer="gauss-newton", problem={"n_sections": 10}, iteration=1, state={"z": [0.1] * 14, "f": 2.0},
        history=[{"f": 3.0, "pg_norm": 1.0, "z": [0.1] * 14, "time": 0.0}], gamma=list(gamma), J=2.0,
        beam_mass=4.0, elapsed=1.0, n_values=2, n_gradients=1, n_failures=0, failures=[],
        reason=cj.StopReason.ITERATION_LIMIT,
    )  # fmt: skip
    path = cj.save_design(tmp_path / "design.json", gamma, scenario, record)
    loaded = cj.load_design(path)
    assert type(loaded.scenario) is model
    np.testing.assert_array_equal(loaded.gamma, gamma)
    assert cj.scenario_to_mapping(loaded.scenario) == cj.scenario_to_mapping(scenario)
    assert (
        dict(loaded.record) == dict(record)
        and loaded.record.reason is cj.StopReason.ITERATION_LIMIT
    )
    assert cj.load_design(cj.save_design(tmp_path / "bare.json", gamma, scenario)).record is None


def test_a_bad_design_file_is_refused_naming_it(tmp_path):
    scenario = cj.Scenario()
    gamma = np.asarray(cj.initial_design("uniform"))
    with pytest.raises(ValueError, match=r"save_design: gamma must have shape \(14,\)"):
        cj.save_design(tmp_path / "x.json", gamma[:3], scenario)
    with pytest.raises(TypeError, match="save_design: scenario"):
        cj.save_design(tmp_path / "x.json", gamma, {"hub_mass": 1.0})
    with pytest.raises(FileNotFoundError, match="does not exist"):
        cj.load_design(tmp_path / "missing.json")
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"gamma": [1.0]}))
    with pytest.raises(ValueError, match=f"{other} is not a csid_jax design"):
        cj.load_design(other)
    path = cj.save_design(tmp_path / "design.json", gamma, scenario)
    content = json.loads(path.read_text())
    content["scenario"]["n_sections"] = 3
    path.write_text(json.dumps(content))
    with pytest.raises(ValueError, match="does not fit its scenario"):
        cj.load_design(path)


def test_a_first_call_tells_progress_that_it_compiles():
    """`progress` hears of the first call of each (what, static structure), once: later
    calls, and the same structure with other values, are quiet."""
    lines = []
    objective = cj.PerformanceObjective(cj.Scenario(n_sections=3))
    objective.progress = lines.append
    what = f"a stand-in call {id(lines)}"  # unique to this test: nothing compiled it before
    assert objective._call(what, lambda x: x + 1.0, jnp.asarray(1.0)) == 2.0
    assert (
        len(lines) == 2
        and lines[0].startswith(f"compiling {what}")
        and "compiled and evaluated" in lines[1]
    )
    objective._call(what, lambda x: x, 1.0)
    cj.PerformanceObjective(cj.Scenario(n_sections=3, hub_mass=200.0)).progress = lines.append
    assert len(lines) == 2
    other = cj.PerformanceObjective(cj.Scenario(n_sections=4))  # another structure compiles again
    other.progress = lines.append
    other._call(what, lambda x: x, 1.0)
    assert len(lines) == 4


def test_minimize_verbose_hands_progress_print_for_the_run_only(capsys):
    """`minimize(verbose=True)` sets the objective's `progress` to `print` during the run
    and takes it back after; without verbose nothing is set."""
    from .problems import unit_quadratic

    problem = unit_quadratic()
    z0 = np.full(problem.design.size, 0.7)
    record = cj.minimize(problem, cj.ProjectedGaussNewton(), z0, max_iter=1, verbose=True)
    assert record.iterations == 1 and problem.objective.progress is None
    assert "iter" in capsys.readouterr().out


@pytest.mark.parametrize("name", [cj.Scenario(), 1, None])
def test_initial_design_names_its_choices_for_anything_but_their_names(name):
    """A scenario passed where the design's name goes gave equinox's unhashable-array
    TypeError; every non-name now gets the ValueError that lists the names."""
    with pytest.raises(ValueError, match=r"one of \['tailored', 'uniform'\]"):
        cj.initial_design(name)
