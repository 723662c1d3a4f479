"""Properties over generated inputs (hypothesis): the constraint projections are feasible,
idempotent and optimal; every public door refuses a bad input with the TypeError or
ValueError that names it, and nothing else (scenario mappings and files, run files, the
sweep's command line, design arrays of a wrong dtype, shape or rank).

The number of examples is hypothesis' profile: "dev" (the default, a bounded loop) or
"ci" (more, set by `CI=true`; tests/conftest.py registers both).
"""

from __future__ import annotations

import contextlib
import io
import math
import string

import equinox as eqx
import hypothesis.extra.numpy as hnp
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import csid_jax as cj
from experiments import cli
from experiments.engine.results import ResultsError
from experiments.engine.tasks import Run

LABELS = ("CU", "UC", "CC", "UU")
N = 10  # areas, as the paper's beam
TIGHT = 1e-10  # the bisection finds its multiplier to machine precision: round-off of sums of 10

_project = eqx.filter_jit(lambda constraint, xi: constraint.project(xi))
areas = hnp.arrays(np.float64, N, elements=st.floats(-2.0, 4.0))
# A feasible area sum for every set: the box [0.5, 1.5] holds sums in [5, 15].
area_sums = st.floats(5.5, 14.5)


def _feasible(p, constraint) -> bool:
    lower, upper = (float(b) for b in constraint.bounds())
    inside = p.min() >= lower - TIGHT and p.max() <= upper + TIGHT
    return inside and (
        not constraint.mass_fixed or abs(p.sum() - float(constraint.area_sum)) <= TIGHT
    )


@pytest.mark.parametrize("label", LABELS)
@given(y=areas, total=area_sums)
def test_a_projection_is_feasible_and_idempotent(label, y, total):
    constraint = cj.ConstraintSet(label, area_sum=total)
    p = np.asarray(_project(constraint, jnp.asarray(y)))
    assert _feasible(p, constraint)
    np.testing.assert_allclose(np.asarray(_project(constraint, jnp.asarray(p))), p, atol=1e-12)


@pytest.mark.parametrize("label", LABELS)
@given(y=areas, other=areas, total=area_sums)
def test_a_projection_is_the_nearest_feasible_point(label, y, other, total):
    """|y - P(y)| <= |y - q| for every feasible q (here q = P(other)), and the KKT
    conditions of min |p - y|^2 hold: y - p is the mass multiplier on the free areas and
    pushes outward on the active bounds."""
    constraint = cj.ConstraintSet(label, area_sum=total)
    p = np.asarray(_project(constraint, jnp.asarray(y)))
    q = np.asarray(_project(constraint, jnp.asarray(other)))
    assert np.sum((y - p) ** 2) <= np.sum((y - q) ** 2) + 1e-9
    lower, upper = (float(b) for b in constraint.bounds())
    residual = y - p
    free, low, high = (
        (p > lower + TIGHT) & (p < upper - TIGHT),
        p <= lower + TIGHT,
        p >= upper - TIGHT,
    )
    if not constraint.mass_fixed:
        multipliers = (0.0, 0.0)
    elif free.any():
        multipliers = (residual[free].mean(),) * 2
    else:  # every area on a bound: any multiplier between these two serves
        multipliers = (residual[low].max(initial=-np.inf), residual[high].min(initial=np.inf))
        assert multipliers[0] <= multipliers[1] + 1e-9
    np.testing.assert_allclose(residual[free], multipliers[0], atol=1e-9)
    assert np.all(
        residual[low] <= multipliers[1] + 1e-9
    )  # y lies below the bound, or the mass pulls it there
    assert np.all(residual[high] >= multipliers[0] - 1e-9)


# -- Scenario mappings and files --------------------------------------------------------

_FIELDS = sorted(
    set(cj.SpatialScenario.__init__.__signature__.parameters) - {"self"}
)  # both models
_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-10, 10**6),
    st.booleans(),
    st.text(string.ascii_letters, max_size=8),
    st.lists(st.floats(-1e3, 1e3), max_size=4),
    st.sampled_from(
        ["dopri8", "tsit5", "exact", "expanded", "design", "nominal", "spatial", "planar"]
    ),
)
_keys = st.one_of(
    st.sampled_from(_FIELDS),
    st.sampled_from(["model", "altitude", "slew_angle_deg"]),
    st.text(max_size=6),
)
# Weights given: no file is calibrated (that is a simulation, not a door).
_WEIGHTS = {"w_q": 1.0, "w_r": 1.0, "w_s": 1.0}


@given(st.dictionaries(_keys, _values, max_size=4))
def test_a_scenario_mapping_is_a_scenario_or_a_value_error(mapping):
    mapping = {**mapping, **_WEIGHTS, "calibrate_weights": False}
    try:
        scenario = cj.scenario_from_mapping(mapping, source="generated")
    except ValueError as error:
        assert str(error).startswith("generated")  # names its source
    else:
        assert isinstance(scenario, cj.Scenario)
        assert (
            cj.scenario_from_mapping(cj.scenario_to_mapping(scenario)) == scenario
        )  # and round-trips


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, str):
        return '"' + value + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


@given(
    lines=st.dictionaries(st.sampled_from(_FIELDS + ["model"]), _values, max_size=4),
    junk=st.text(max_size=12),
)
def test_a_scenario_file_is_a_scenario_or_a_value_error_naming_it(tmp_path_factory, lines, junk):
    path = tmp_path_factory.mktemp("files") / "generated.toml"
    body = "\n".join(f"{k} = {_toml(v)}" for k, v in {**lines, **_WEIGHTS}.items())
    path.write_text(body + "\n" + junk)
    try:
        scenario = cj.load_scenario(path, verbose=False)
    except ValueError as error:
        assert str(path) in str(error)
    else:
        assert isinstance(scenario, cj.Scenario)


# -- Run files and the sweep's command line ----------------------------------------------

_run_values = st.one_of(
    _values, st.none(), st.dictionaries(st.text(max_size=4), st.integers(), max_size=2)
)


@given(st.dictionaries(st.sampled_from(["key", "scenario", "constraints", "gamma0", "after", "warm", "optimizer",
                                        "gtol", "max_iter", "robust", "area_sum"]), _run_values, max_size=8))  # fmt: skip
def test_a_run_file_is_a_run_or_a_results_error(data):
    try:
        run = Run.from_json(data, source="generated run")
    except ResultsError as error:
        assert "generated run" in str(error)
    else:
        assert Run.from_json(run.to_json()) == run


_FLAGS = ["--cases", "--optimizer", "--max-iter", "--gtol", "--reference", "--jobs", "--t-final", "--slew-time",
          "--rtol", "--max-steps", "--no-orbit", "--no-headline", "--resume", "--force", "--no-figures"]  # fmt: skip
_words = st.one_of(
    st.sampled_from(_FLAGS),
    st.sampled_from(["1", "1,2", "0", "-3", "nan", "1e-6", "bfgs", "x", "99"]),
)


@given(st.lists(_words, max_size=6))
def test_the_sweep_command_line_parses_or_exits_2(argv):
    """argparse's one-line error and exit 2, never a traceback, for any word list."""
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            args = cli.parse_args(argv)
    except SystemExit as exit:
        assert exit.code == 2
        assert "error:" in err.getvalue()
    else:
        assert args.order  # some cases to run


# -- Design arrays at the public doors ------------------------------------------------------

_DOORS = {
    "performance_index": lambda g: cj.performance_index(g, cj.Scenario()),
    "simulate": lambda g: cj.simulate(g, cj.Scenario()),
    "slew_check": lambda g: cj.slew_check(g, cj.Scenario()),
    "sensitivities": lambda g: cj.sensitivities(g, cj.Scenario()),
    "spatial performance_index": lambda g: cj.performance_index(g, cj.SpatialScenario()),
    "to_scaled": lambda g: cj.to_scaled(g, 10),
    "save_design": lambda g: cj.save_design("/nonexistent/x.json", g, cj.Scenario()),
}
_dtypes = st.sampled_from(
    [np.float64, np.float32, np.int64, np.bool_, np.complex128, np.dtype("<U2")]
)


@pytest.mark.parametrize("door", _DOORS)
@given(gamma=hnp.arrays(_dtypes, hnp.array_shapes(min_dims=0, max_dims=3, max_side=15)))
def test_a_bad_design_array_is_refused_naming_gamma(door, gamma):
    """Any array that is not a finite real (14,) vector: TypeError or ValueError naming
    gamma, raised before anything is traced (a good one would run a simulation)."""
    real = gamma.dtype.kind in "fi"
    assume(not (real and gamma.shape == (14,) and np.all(np.isfinite(gamma.astype(float)))))
    with pytest.raises((TypeError, ValueError), match="gamma"):
        _DOORS[door](gamma)
