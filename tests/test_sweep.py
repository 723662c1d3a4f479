"""Smoke and resume tests of `python -m experiments.sweep` on a short horizon."""

import json

import numpy as np
import pytest

from experiments import compare, sweep
from experiments.cases import RunOptions, case_run, store
from experiments.engine.tasks import RunResult, run
from experiments.paper import LAYOUT, get_case

pytestmark = pytest.mark.slow  # the sweep's command end to end (subprocesses, a Dask cluster)

SHORT = ["--t-final", "20", "--slew-time", str(20.0 / 3), "--rtol", "1e-7"]


def test_sweep_cli_writes_results_report_and_figures(tmp_path):
    # Two processes: case 9 must wait for case 5, which it starts from.
    cases = "1,7,9,1-no-orbit,7-mass"
    assert (
        sweep.main(
            ["--cases", cases, "--max-iter", "2", "--jobs", "2", "--out", str(tmp_path), *SHORT]
        )
        == 0
    )
    # Case 9 pulls in case 5; the reruns of cases 1 and 7 are cases of their own.
    for cid in ("1", "5", "7", "9", "1-no-orbit", "7-mass"):
        data = json.loads((tmp_path / f"case_{cid}.json").read_text())
        rec = data["record"]
        assert rec["reason"] in ("gradient tolerance", "iteration limit")
        assert len(rec["history"]) == rec["iteration"] + 1
        assert (
            len(data["final"]["xi"]) == LAYOUT.n_sections
            and len(data["final"]["gains"]) == LAYOUT.n_gains
        )
        assert data["final"]["beam_mass"] > 0 and rec["n_gradients"] >= 1
    assert json.loads((tmp_path / "case_1-no-orbit.json").read_text())["orbit"] is False
    assert json.loads((tmp_path / "case_7-mass.json").read_text())["mass_weight"] == pytest.approx(
        0.1
    )
    assert json.loads((tmp_path / "case_7.json").read_text())["mass_weight"] == 0.0
    # Case 9 (mass only) hits the lower bound at once: its gradient is the mass alone.
    nine = json.loads((tmp_path / "case_9.json").read_text())
    np.testing.assert_allclose(nine["final"]["xi"], 0.5)
    assert nine["record"]["reason"] == "gradient tolerance"
    report = (tmp_path / "report.md").read_text()
    for needle in (
        "Table 4",
        "Table 6",
        "Well-posed UU",
        "Findings",
        "J keeps falling as mass is added",
        "Headline, case 1",
        "fig06_tip_case1.png",
        "Sweep wall time",
    ):
        assert needle in report
    for fig in ("fig04_J_cases_1_2.png", "fig06_tip_case1.png", "fig10_tip_case9.png"):
        assert (tmp_path / fig).stat().st_size > 1000
    # The optimizer comparison reads the same files: one row per case, counts as saved.
    rows = compare.load_rows([tmp_path])
    assert [r["case"] for r in rows] == ["1", "1-no-orbit", "5", "7", "7-mass", "9"]
    assert (
        rows[-1]["gradients"] == nine["record"]["n_gradients"]
        and rows[-1]["optimizer"] == get_case("9").default_optimizer
    )
    table = compare.markdown_table(rows)
    assert (
        table.count("\n") == len(rows) + 2
        and f"| 7-mass | UU | {get_case('7-mass').default_optimizer} |" in table
    )
    assert [r["case"] for r in compare.load_rows([tmp_path], {"5", "9"})] == ["5", "9"]


def test_resume_after_interrupt_gives_the_same_result(tmp_path):
    options = RunOptions(
        max_iter=4, overrides={"t_final": 20.0, "slew_time": 20.0 / 3, "rtol": 1e-7, "atol": 1e-7}
    )
    case = case_run("1", options)
    whole = run(case)
    saved = []

    def interrupt(result):  # what Ctrl-C does to a running case: it stops after a checkpoint
        saved.append(
            RunResult.from_json(json.loads(json.dumps(result.to_json())))
        )  # as the case file holds it
        if result.record["iteration"] >= 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run(case, checkpoint=interrupt)
    assert saved[-1].record["iteration"] == 2 and saved[-1].record["reason"] is None
    resumed = run(case, saved=saved[-1].record)
    a, b = whole.record, resumed.record
    assert a["reason"] == b["reason"] and a["iteration"] == b["iteration"]
    assert [h["f"] for h in a["history"]] == [h["f"] for h in b["history"]]
    assert a["state"]["z"] == b["state"]["z"]
    assert (a["n_values"], a["n_gradients"]) == (b["n_values"], b["n_gradients"])
    assert whole.final == resumed.final


def test_case_ids_and_their_variants():
    assert get_case("7-mass").index == "full" and get_case("7-mass").constraints == "UU"
    assert float(get_case("8-mass").scenario().mass_weight) == pytest.approx(0.1)
    assert float(get_case("7").scenario().mass_weight) == 0.0
    assert (
        float(get_case("10-no-orbit").scenario().mu) == 0.0
        and get_case("10-no-orbit").index == "full"
    )
    for bad in ("12", "1-mass", "7-foo", "x"):
        with pytest.raises(ValueError, match="Unknown case"):
            get_case(bad)


def test_cli_rejects_bad_options():
    for argv in (["--jobs", "0"], ["--max-iter", "-1"]):
        with pytest.raises(SystemExit):
            sweep.parse_args(argv)


def test_a_failing_case_fails_alone(tmp_path):
    # A saved case 5 whose optimizer state is broken makes case 5 fail on its worker;
    # case 9 starts from case 5 and fails with it; case 1 (on the other worker) finishes.
    options = RunOptions(
        max_iter=1,
        overrides={
            "max_steps": 20_000,
            "t_final": 20.0,
            "slew_time": 20.0 / 3,
            "rtol": 1e-7,
            "atol": 1e-7,
        },
    )
    broken = {
        "iteration": 0,
        "state": {},
        "history": [{"f": 1.0, "pg_norm": 1.0, "z": [1.0] * LAYOUT.size, "time": 0.0}],
        "reason": None,
        "n_values": 1,
        "n_gradients": 1,
        "n_failures": 0,
    }
    store(tmp_path).write(RunResult(case_run("5", options), broken))
    argv = [
        "--cases",
        "1,9",
        "--resume",
        "--max-iter",
        "1",
        "--jobs",
        "2",
        "--no-headline",
        "--no-figures",
    ]
    status = sweep.main([*argv, "--out", str(tmp_path), *SHORT])
    assert status == 1
    assert store(tmp_path).read("1").record["reason"] == "iteration limit"
    five = store(tmp_path).read("5")
    kind = five.failure["error"].split(":")[0]  # KeyError, or minimize's own check of the state
    assert kind in ("KeyError", "ValueError") and five.record["state"] == {}  # kept for inspection
    nine = store(tmp_path).read("9")
    assert nine.failure["error"] == "starts from case 5, which failed"
    report = (tmp_path / "report.md").read_text()
    assert "## Failed cases" in report and f"**case 5**: {kind}" in report
    assert "Traceback" in report and "**case 9**: starts from case 5, which failed" in report
    assert "| 1 | CU |" in report  # the finished case is still reported


def test_scenario_file_reaches_the_case_files_and_resume_refuses_another(tmp_path, capsys):
    # calibrate_weights at the very horizon and tolerance the run uses makes case 1's J0
    # (uniform start, a = 0) exactly 111.73 on this spacecraft: the worker flew it.
    craft = tmp_path / "craft.toml"
    craft.write_text(
        "hub_mass = 150.0\nt_final = 20.0\nslew_time = 6.666666666666667\nrtol = 1e-7\natol = 1e-7\ncalibrate_weights = true\n"
    )
    out = tmp_path / "out"
    argv = [
        "--cases",
        "1",
        "--max-iter",
        "1",
        "--jobs",
        "1",
        "--no-headline",
        "--no-figures",
        "--no-progress",
        *SHORT,
    ]
    assert sweep.main([*argv, "--out", str(out), "--scenario", str(craft)]) == 0
    data = json.loads((out / "case_1.json").read_text())
    # The file's spacecraft (`base_scenario`) and the case's own scenario, which the worker flew.
    assert data["base_scenario"]["hub_mass"] == data["scenario"]["hub_mass"] == 150.0
    assert data["scenario"]["w_q"] != pytest.approx(831.668, rel=1e-3)
    assert data["final"]["J0"] == pytest.approx(111.73, rel=1e-6)
    assert store(out).read("1").run.scenario == data["scenario"]
    assert (
        f"Base scenario (`{craft}`): the nominal one with hub_mass = 150, slew_time"
        in (out / "report.md").read_text()
    )
    capsys.readouterr()
    other = tmp_path / "other.toml"
    other.write_text("hub_mass = 160.0\n")
    for extra in (["--scenario", str(other)], []):  # another spacecraft, and the nominal one
        assert sweep.main([*argv, "--out", str(out), "--resume", *extra]) == 2
        said = capsys.readouterr().out
        assert "case 1: the saved case was run with other settings" in said
        assert "scenario.hub_mass: 150.0 (saved) != " in said
    assert sweep.main([*argv, "--out", str(out), "--scenario", str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml does not exist" in capsys.readouterr().out


def test_a_case_is_what_it_computes_whatever_names_its_spacecraft():
    from experiments.engine.tasks import mapping

    plain = RunResult.from_json(RunResult(case_run("1", RunOptions(max_iter=1))).to_json()).run
    assert plain.labels["base_scenario"] is None  # the nominal spacecraft, no --scenario
    # The nominal spacecraft given as a file's fields is the same run; another hub is not.
    nominal = case_run("1", RunOptions(max_iter=1, scenario=mapping()))
    assert plain.differences(nominal) == []
    heavy = case_run("1", RunOptions(max_iter=1, scenario=mapping(hub_mass=300.0)))
    assert plain.differences(heavy) == ["scenario.hub_mass: 120.0 (saved) != 300.0 (this command)"]


OWN_CRAFT = """\
# Not the paper's spacecraft: a 500 kg hub with a 12 m beam, a 30-degree slew in 10 s.
hub_mass = 500.0
hub_inertia = 800.0
beam_length = 12.0
theta0 = 0.5235987755982988
slew_angle = -0.5235987755982988
slew_time = 10.0
t_final = 20.0
rtol = 1e-7
atol = 1e-7
altitude = 700e3
calibrate_weights = true
"""


def test_own_spacecraft_through_the_sweep_and_through_the_api_is_the_same_problem(tmp_path, capsys):
    import csid_jax as cj

    craft = tmp_path / "own.toml"
    craft.write_text(OWN_CRAFT)
    out = tmp_path / "out"
    argv = ["--cases", "1", "--max-iter", "2", "--jobs", "1", "--no-figures", "--no-progress"]
    assert sweep.main([*argv, "--scenario", str(craft), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    swept = store(out).read("1")

    # The API recipe (README): the spacecraft, csid_jax.starting_point, Problem, minimize.
    own = cj.Scenario.at_altitude(
        700e3,
        hub_mass=500.0,
        hub_inertia=800.0,
        beam_length=12.0,
        theta0=0.5235987755982988,
        slew_angle=-0.5235987755982988,
        slew_time=10.0,
        t_final=20.0,
        rtol=1e-7,
        atol=1e-7,
        reference="design",
    )
    scenario, gamma0 = cj.starting_point(own)
    layout = scenario.design
    record = cj.minimize(
        cj.Problem(scenario, cj.ConstraintSet("CU")),
        cj.ProjectedGaussNewton(),
        layout.to_scaled(gamma0),
        max_iter=2,
        gtol=1e-3,
    )

    # The same start: the uniform areas with starting_gains, not the paper's Table 2 gains.
    np.testing.assert_allclose(
        swept.run.labels["start_gains"], np.asarray(layout.gains(gamma0)), rtol=1e-12
    )
    assert not np.allclose(
        swept.run.labels["start_gains"], layout.gains(cj.initial_design("uniform")), rtol=1e-3
    )
    np.testing.assert_allclose(
        swept.record["history"][0]["z"], layout.to_scaled(gamma0), rtol=1e-12
    )
    # The same weights, calibrated there: J0 is the paper's 111.73 on this spacecraft too.
    for w in ("w_q", "w_r", "w_s"):
        assert swept.run.scenario[w] == pytest.approx(float(getattr(scenario, w)), rel=1e-12)
        assert swept.run.labels["base_scenario"][w] == swept.run.scenario[w]
    assert swept.final["J0"] == pytest.approx(111.73, rel=1e-9)
    assert swept.run.scenario["reference"] == "design"
    # The same run, compiled apart (the sweep's worker and this process): round-off moves
    # the last digits of z, and a step that one solve accepts at the error threshold and
    # the other rejects then moves J by up to the solver's tolerance, rtol = atol = 1e-7
    # (a CI run measured 1.3e-9 at the second iteration). Another problem moves J by far
    # more (the start gains or weights: 1e-3 and above).
    np.testing.assert_allclose(
        [h["f"] for h in swept.record["history"]], [h["f"] for h in record["history"]], rtol=1e-7
    )
    np.testing.assert_allclose(
        swept.record["state"]["z"], record["state"]["z"], rtol=1e-7, atol=1e-12
    )
    assert (
        swept.record["reason"] == record["reason"]
        and swept.record["iteration"] == record["iteration"]
    )
    # What the sweep said about it.
    g1 = float(layout.gains(gamma0)[0])
    assert (
        f"starting gains (csid_jax.starting_gains of {craft}): G1 = {g1:.6g} N m/rad, G2 = " in said
    )
    assert "N m s/rad, G3 = " in said and "N/m, G4 = " in said
    assert (
        f"weights at the start (calibrated at the uniform areas with these gains): w_q = {float(scenario.w_q):.6g}"
        in said
    )
    assert "reference: design" in said
    assert "case 1: rigid reference ends at " in said
