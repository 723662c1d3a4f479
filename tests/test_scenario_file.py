"""Scenarios from TOML files (`csid_jax.load_scenario`), the example file among them."""

import dataclasses
import inspect
import math
import tomllib
from pathlib import Path

import diffrax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj
from csid_jax import scenario_from_mapping, scenario_to_mapping

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "heavy_long.toml"


def _write(tmp_path, text, name="craft.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_file_sets_its_fields_and_keeps_the_rest_nominal(tmp_path):
    path = _write(
        tmp_path,
        'hub_mass = 300\nbeam_length = 30.0\neta0 = [0.0, 1e-3, 0]\nsolver = "tsit5"\nn_modes = 3\naltitude = 500e3\n'
        "calibrate_weights = false\n",  # a file that gives no weights is calibrated unless it says so
    )
    sc = cj.load_scenario(path)
    assert float(sc.hub_mass) == 300.0 and float(sc.beam_length) == 30.0 and sc.solver == "tsit5"
    np.testing.assert_array_equal(sc.eta0, [0.0, 1e-3, 0.0])
    assert float(sc.orbit_radius) == cj.EARTH_RADIUS + 500e3 and float(sc.altitude) == 500e3
    fields = scenario_to_mapping(sc)
    nominal = scenario_to_mapping(cj.Scenario())
    changed = {k for k in fields if fields[k] != nominal[k]}
    # A file's reference defaults to "design" (its own spacecraft), Scenario()'s to "nominal".
    assert changed == {"hub_mass", "beam_length", "eta0", "solver", "orbit_radius", "reference"}
    assert sc.reference == "design"
    # The mapping the sweep sends to its workers gives the same scenario back.
    assert scenario_to_mapping(scenario_from_mapping(fields)) == fields


def test_a_file_defaults_to_the_own_spacecraft_recipe():
    assert cj.scenario_file_defaults({"hub_mass": 300.0}) == {
        "reference": "design",
        "calibrate_weights": True,
        "hub_mass": 300.0,
    }
    # Weights of its own: not calibrated; what the file says wins over the defaults.
    assert cj.scenario_file_defaults({"w_q": 1.0, "reference": "nominal"}) == {
        "reference": "nominal",
        "w_q": 1.0,
    }


def test_scenario_fields_and_solvers_describe_the_scenario():
    from csid_jax._solve._stiffness import STABILITY_RADIUS

    fields = cj.scenario_fields()
    parameters = inspect.signature(cj.Scenario).parameters
    assert [f.name for f in fields] == list(parameters)
    assert all(parameters[f.name].default == f.default for f in fields)
    static = {f.name for f in dataclasses.fields(cj.Scenario) if f.metadata.get("static")}
    assert {f.name for f in fields if f.static} == static
    (solver,) = [f for f in fields if f.name == "solver"]
    assert solver.allowed == tuple(cj.SOLVERS) == tuple(STABILITY_RADIUS)
    for name, method in cj.SOLVERS.items():
        assert cj.Scenario(solver=name).solver == name and isinstance(
            method(), diffrax.AbstractSolver
        )


def test_the_example_file_and_its_sign_conventions():
    mapping = tomllib.loads(EXAMPLE.read_text())
    assert mapping.pop("calibrate_weights") is True
    sc = scenario_from_mapping(mapping, source=str(EXAMPLE))
    assert (float(sc.hub_mass), float(sc.beam_length), float(sc.altitude)) == (300.0, 30.0, 500e3)
    assert float(sc.theta0) == pytest.approx(math.pi / 2) and float(sc.slew_angle) == pytest.approx(
        -math.pi / 2
    )
    # Its comments say: the slew turns the beam from along-track (Theta = 90 deg, toward
    # the orbital motion) to the local vertical; the rigid reference ends the slew there.
    # Checked on a short, coarse run to the end of the slew (t_final = slew_time = 90 s).
    assert float(sc.slew_time) == 90.0 and sc.reference == "design"
    short = scenario_from_mapping(
        {**mapping, "t_final": 90.0, "n_modes": 1, "rtol": 1e-6, "atol": 1e-6}
    )
    traj = cj.simulate(cj.initial_design("uniform"), short, ts=jnp.array([0.0, 45.0, 90.0]))
    np.testing.assert_allclose(np.degrees(traj.theta_ref), [90.0, 45.0, 0.0], atol=0.5)


def test_calibrate_weights_gives_three_equal_terms(tmp_path):
    path = _write(
        tmp_path,
        "hub_mass = 200.0\nt_final = 20.0\nslew_time = 10.0\nn_modes = 1\nrtol = 1e-6\natol = 1e-6\ncalibrate_weights = true\n",
    )
    sc = cj.load_scenario(path)
    assert float(sc.w_q) != pytest.approx(
        float(cj.Scenario().w_q), rel=1e-3
    )  # recalibrated, not the nominal
    # A file that gives no weights is calibrated by default: the same weights.
    path.write_text(path.read_text().replace("calibrate_weights = true\n", ""))
    default = cj.load_scenario(path)
    assert [float(default.w_q), float(default.w_r), float(default.w_s)] == [
        float(sc.w_q),
        float(sc.w_r),
        float(sc.w_s),
    ]
    # At the recipe's start (cj.starting_point): uniform areas, the carried-over gains.
    _, gamma0 = cj.starting_point(sc, calibrate=False)
    terms = cj.cost_breakdown(gamma0, sc)
    # To the solve's tolerance (rtol 1e-6): the step control of the cost states is scaled
    # by the weights, so the recalibrated scenario's solve takes slightly other steps.
    for term in (terms.q, terms.r, terms.s):
        assert float(term) == pytest.approx(111.73 / 3, rel=1e-6)


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        ("hub_mas = 300.0\n", ["hub_mas", "did you mean 'hub_mass'"]),
        ('hub_mass = "300 kg"\n', ["hub_mass must be a number", "'300 kg'"]),
        ("hub_mass = true\n", ["hub_mass must be a number", "boolean"]),
        ("n_modes = 3.0\n", ["n_modes must be an integer", "3.0"]),
        ("geometric_stiffening = 1\n", ["geometric_stiffening must be true or false"]),
        ("eta0 = [0.0, 0.0]\n", ["Scenario.eta0 must have shape (3,)"]),
        ('eta0 = [0.0, "x", 0.0]\n', ["eta0[1] must be a number"]),
        ("hub_mass = -1.0\n", ["Scenario.hub_mass must be positive"]),
        ('solver = "rk4"\n', ["Scenario.solver must be one of"]),
        ("hub_mass = \n", ["is not valid TOML", "line 1"]),
        ("altitude = 5e5\norbit_radius = 7e6\n", ["altitude or orbit_radius, not both"]),
        ("calibrate_weights = true\nw_s = 1.0\n", ["calibrate_weights", "w_s"]),
        ('calibrate_weights = "yes"\n', ["calibrate_weights must be true or false"]),
        (
            "calibrate_weights = true\nslew_angle = 0.0\n",
            ["calibrate_weights = true", "w_q, w_r and w_s"],
        ),
        ("[hub]\nmass = 300.0\n", ["unknown key(s) 'hub'"]),
    ],
)
def test_a_bad_file_is_refused_naming_the_file_and_the_key(tmp_path, text, needles):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as error:
        cj.load_scenario(path)
    message = str(error.value)
    assert str(path) in message
    for needle in needles:
        assert needle in message


def test_a_missing_or_binary_file_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.toml does not exist"):
        cj.load_scenario(tmp_path / "nowhere.toml")
    path = tmp_path / "binary.toml"
    path.write_bytes(b"hub_mass = 1.0\n\xff\xfe")
    with pytest.raises(ValueError, match="binary.toml is not UTF-8"):
        cj.load_scenario(path)
    with pytest.raises(ValueError, match="must be a table"):
        scenario_from_mapping([("hub_mass", 1.0)])


SPATIAL_EXAMPLE = EXAMPLE.parent / "eigenaxis_3d.toml"


def test_a_spatial_scenario_file_gives_the_3d_model_and_round_trips():
    mapping = tomllib.loads(SPATIAL_EXAMPLE.read_text())
    mapping["calibrate_weights"] = False  # the round trip, not the calibration, is tested here
    scenario = cj.scenario_from_mapping(mapping)
    assert isinstance(scenario, cj.SpatialScenario)
    np.testing.assert_allclose(np.asarray(scenario.slew_axis), [0.3, -0.5, 1.0])
    assert float(scenario.roll0) == pytest.approx(np.radians(5.0), rel=1e-15)
    again = cj.scenario_from_mapping(cj.scenario_to_mapping(scenario))
    assert isinstance(again, cj.SpatialScenario)
    assert cj.scenario_to_mapping(again) == cj.scenario_to_mapping(scenario)
    # A planar scenario's mapping names no model, as before.
    assert "model" not in cj.scenario_to_mapping(cj.Scenario())


def test_a_planar_file_refuses_3d_fields_and_an_unknown_model():
    with pytest.raises(ValueError, match="unknown key"):
        cj.scenario_from_mapping({"slew_axis": [0.0, 1.0, 0.0]})
    with pytest.raises(ValueError, match="model must be one of"):
        cj.scenario_from_mapping({"model": "3d"})
    with pytest.raises(ValueError, match="slew_axis must be a list of 3"):
        cj.scenario_from_mapping({"model": "spatial", "slew_axis": 1.0})


def test_a_sweep_case_on_a_3d_scenario_file_flies_the_3d_model():
    """The sweep's cases build the model their base mapping names: a 3-D file's case 10
    is a SpatialScenario with the file's axis and the case's own mass weight and mu."""
    from experiments.paper import get_case

    mapping = tomllib.loads(SPATIAL_EXAMPLE.read_text())
    mapping["calibrate_weights"] = False
    base = cj.scenario_to_mapping(cj.scenario_from_mapping(mapping))
    scenario = get_case("10").scenario(base)
    assert isinstance(scenario, cj.SpatialScenario)
    assert float(scenario.mass_weight) == pytest.approx(0.1)
    np.testing.assert_allclose(np.asarray(scenario.slew_axis), [0.3, -0.5, 1.0])
    assert float(get_case("10-no-orbit").scenario(base).mu) == 0.0
