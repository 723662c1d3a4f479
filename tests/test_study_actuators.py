"""The actuators study's pieces, without its optimizations (an end-to-end run of a
two-iteration plan took 506 s here; `python -m experiments.studies actuators --quick`
runs it): its flight reports a torque limit's effect and the margins, its placement
finds positions inside the beam no worse than the tip, the task engine takes a damping
floor, and the study refuses a 3-D spacecraft."""

import math
from pathlib import Path

import numpy as np
import pytest

import csid_jax as cj
from experiments.engine.tasks import Run, mapping
from experiments.studies import actuators
from experiments.studies._common import StudySettings

SHORT = dict(n_modes=2, t_final=40.0, slew_time=30.0)
GAMMA = [float(v) for v in np.asarray(cj.initial_design("tailored"))]


@pytest.mark.slow
def test_a_flight_under_a_limit_below_the_reference_torque_is_flagged_and_bounded():
    """Under half the reference torque T*: the applied torque stays at the limit while the
    command exceeds it, the slew check calls it infeasible with the bang-bang time t_m
    sqrt(T* / limit) (here sqrt(2) t_m), and both linearizations solve. Without the limit
    the attitude loop has its phase margin; under it the wheel is saturated at t = 0 (the
    reference torque T* alone exceeds the limit), where the saturation's slope is 0: the
    linearized loop has no gain crossover, no feedback. At the slew's end (T_rb = 0) the
    command is back inside the limit and the margin with it."""
    ideal = actuators.flight({"scenario": mapping(cj.Scenario(**SHORT)), "gamma": GAMMA})
    limit = 0.5 * ideal["T_star"]
    out = actuators.flight(
        {"scenario": mapping(cj.Scenario(**SHORT), torque_limit=limit), "gamma": GAMMA}
    )
    assert out["succeeded"] and ideal["within_limits"] and not out["within_limits"]
    assert out["peak_applied_torque"] <= limit < out["peak_commanded_torque"]
    assert out["shortest_slew_time"] == pytest.approx(math.sqrt(2) * 30.0, rel=1e-10)
    assert out["J"] > ideal["J"]
    for at in ("initial", "end"):
        assert out[at]["succeeded"] and 0 < ideal[at]["phase_margin_deg"] < 180
    assert out["initial"]["phase_margin_deg"] == math.inf
    assert 0 < out["end"]["phase_margin_deg"] < 180


@pytest.mark.slow
def test_the_placement_stays_inside_the_beam_and_is_no_worse_than_the_tip():
    out = actuators.placement(
        {"scenario": mapping(cj.Scenario(**SHORT)), "gamma": GAMMA, "fractions": (0.5, 1.0)}
    )
    assert all(1.0 <= x <= 20.0 for x in out["best"])
    assert out["J_best"] <= out["J_tip"] == pytest.approx(out["J_collocated"][-1], rel=1e-12)


@pytest.mark.loop
def test_runs_take_a_damping_floor_and_the_study_refuses_a_3d_spacecraft():
    run = Run("floor", {}, "CU", tuple(GAMMA), margin_floor={"min_damping": 0.05})
    assert Run.from_json(run.to_json()).margin_floor == {"min_damping": 0.05}
    with pytest.raises(ValueError, match="margin_floor must be a table"):
        Run("floor", {}, "CU", tuple(GAMMA), margin_floor={"min_zeta": 0.05})
    with pytest.raises(ValueError, match="min_gain_margin"):
        Run("floor", {}, "CU", tuple(GAMMA), margin_floor={"min_gain_margin": -3.0})
    settings = StudySettings(folder=Path("unused"), scenario=cj.SpatialScenario())
    with pytest.raises(ValueError, match="planar spacecraft only"):
        actuators.check(settings, actuators.PLANS["quick"])
