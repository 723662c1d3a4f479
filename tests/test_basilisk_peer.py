"""The Basilisk peer (benchmarks/basilisk_peer.py, benchmarks/peers/basilisk_model.py): the
csid side's pieces, which need no Basilisk (the panel that stands for the beam, the
reference samples), and Basilisk's runs against closed forms where its environment
(`.venv-basilisk`, docs/basilisk_peer.md) exists."""

import math
from pathlib import Path

import numpy as np
import pytest

import csid_jax as cj
from benchmarks import basilisk_peer as bp

ROOT = Path(__file__).resolve().parents[1]
BASILISK_PYTHON = ROOT / ".venv-basilisk" / "bin" / "python"
needs_basilisk = pytest.mark.skipif(
    not BASILISK_PYTHON.exists(),
    reason="no Basilisk environment: python -m venv .venv-basilisk && .venv-basilisk/bin/pip "
    "install -r benchmarks/peers/basilisk-requirements.txt",
)
GAINS = np.array([1.0, 10.0, 0.08, 0.5])  # N m/rad, N m s/rad, N/m, N s/m
TAPER = np.array([1.3, 1.2, 1.1, 1.0, 1.0, 0.9, 0.8, 0.7, 0.6, 0.5])


def _section_moments(scenario, xi):
    """Mass, first and second moment about the root of the piecewise-uniform beam, from
    its sections in closed form (kg, kg m, kg m^2)."""
    edges = np.linspace(0.0, float(scenario.beam_length), xi.size + 1)
    rho_a = float(scenario.density) * float(scenario.area_ref) * xi
    return (
        float(np.sum(rho_a * np.diff(edges))),
        float(np.sum(rho_a * np.diff(edges**2) / 2)),
        float(np.sum(rho_a * np.diff(edges**3) / 3)),
    )


@pytest.mark.parametrize("xi", [np.ones(10), TAPER], ids=["uniform", "tapered"])
def test_the_panel_has_the_beams_first_frequency_mass_and_moments(xi):
    scenario = bp.guide_scenario()
    gamma = scenario.design.join(xi, GAINS)
    panel = bp.panel_parameters(gamma, scenario)
    omega_1 = float(cj.beam_model(xi, scenario).omega[0])  # the in-plane cantilever family
    assert bp.panel_frequency(panel) == pytest.approx(omega_1, rel=1e-10, abs=0)
    mass, first, second = _section_moments(scenario, xi)
    assert panel["mass"] == pytest.approx(mass, rel=1e-12)
    assert panel["mass"] * panel["d"] == pytest.approx(first, rel=1e-12)
    assert panel["inertia_hinge"] == pytest.approx(second, rel=1e-12)
    assert panel["beam_mass"] == pytest.approx(mass, rel=1e-12)
    centre = second - first**2 / mass
    assert panel["inertia_cm"] == pytest.approx([0.0, centre, centre], rel=1e-12, abs=1e-12)
    # Hub + panel, rigid: csid_jax's own reference inertia ("design"), about the mass centre.
    r = float(scenario.hub_radius) + panel["d"]
    total = float(scenario.hub_mass) + mass
    transverse = centre + mass * r**2 - (mass * r) ** 2 / total
    expected = np.diag(np.asarray(scenario.hub_inertias) + np.array([0.0, transverse, transverse]))
    reference = np.asarray(cj.closed_loop(gamma, scenario).reference_inertia)
    np.testing.assert_allclose(reference, expected, rtol=1e-12, atol=1e-9)


def test_the_uniform_panels_frequency_is_the_euler_bernoulli_cantilevers():
    scenario = bp.guide_scenario()
    panel = bp.panel_parameters(scenario.design.join(np.ones(10), GAINS), scenario)
    rigidity = float(scenario.youngs_modulus) * float(scenario.inertia_ref)
    per_length = float(scenario.density) * float(scenario.area_ref)
    closed_form = 1.8751040687**2 * math.sqrt(rigidity / (per_length * 15.0**4))
    assert bp.panel_frequency(panel) == pytest.approx(closed_form, rel=1e-5)  # 20 elements


def test_changing_an_area_changes_the_panel():
    scenario = bp.guide_scenario()
    base = bp.panel_parameters(scenario.design.join(np.ones(10), GAINS), scenario)
    root, tip = np.ones(10), np.ones(10)
    root[0], tip[-1] = 1.2, 1.2
    heavier_root = bp.panel_parameters(scenario.design.join(root, GAINS), scenario)
    heavier_tip = bp.panel_parameters(scenario.design.join(tip, GAINS), scenario)
    section_mass = 0.2 * float(scenario.density) * float(scenario.area_ref) * 1.5
    for changed in (heavier_root, heavier_tip):
        assert changed["mass"] == pytest.approx(base["mass"] + section_mass, rel=1e-12)
    # Mass at the root pulls the centre in and stiffens the first mode; at the tip, the
    # opposite (the tip section adds mass and little stiffness where the mode moves most).
    assert heavier_root["d"] < base["d"] < heavier_tip["d"]
    assert heavier_root["beam_frequency"] > base["beam_frequency"] > heavier_tip["beam_frequency"]
    assert heavier_root["k"] != base["k"] and heavier_tip["k"] != base["k"]


def test_the_finite_difference_designs_step_each_variable_both_ways():
    gamma = np.array([1.0, 0.8, 2.0, 30.0])
    designs, steps = bp.fd_designs(gamma, relative_step=1e-3)
    assert len(designs) == 1 + 2 * gamma.size
    np.testing.assert_array_equal(designs[0], gamma)
    for i, h in enumerate(steps):
        assert h == pytest.approx(1e-3 * gamma[i])
        np.testing.assert_allclose(designs[1 + 2 * i] - gamma, h * np.eye(4)[i], atol=1e-15)
        np.testing.assert_allclose(designs[2 + 2 * i] - gamma, -h * np.eye(4)[i], atol=1e-15)


def _quat_multiply(p, q):
    return np.concatenate(
        [[p[0] * q[0] - p[1:] @ q[1:]], p[0] * q[1:] + q[0] * p[1:] + np.cross(p[1:], q[1:])]
    )


def _axis_angle(axis, angle):
    return np.concatenate(
        [[math.cos(angle / 2)], math.sin(angle / 2) * np.asarray(axis, dtype=float)]
    )


def _rotation_matrix(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _bang_bang(t, slew_angle, slew_time):
    """The slew angle, rate and acceleration of the bang-bang profile at times `t`."""
    a = 4 * slew_angle / slew_time**2
    half = slew_time / 2
    accel = np.where(t < half, a, np.where(t < slew_time, -a, 0.0))
    rate = a * np.where(t < half, t, np.where(t < slew_time, slew_time - t, 0.0))
    angle = np.where(
        t < half,
        a * t**2 / 2,
        np.where(t < slew_time, slew_angle - a * (slew_time - t) ** 2 / 2, slew_angle),
    )
    return angle, rate, accel


@pytest.mark.slow  # two compiled solves of the quick guide spacecraft
def test_the_reference_samples_are_csid_jaxs_rigid_reference():
    scenario = bp.guide_scenario(quick=True)
    gamma = scenario.design.join(np.array([1.2, 1.0, 0.7]), GAINS)
    ts = np.arange(1501) * 0.01
    ref = bp.reference_samples(gamma, scenario, ts)
    q, omega, torque = ref["q"], ref["omega"], ref["torque"]
    assert q.shape == (1501, 4) and omega.shape == torque.shape == (1501, 3)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)
    # The start: the 3-2-1 attitude in the orbital frame (= N at t = 0), turning with it.
    e = np.eye(3)
    q0 = _quat_multiply(
        _quat_multiply(_axis_angle(e[2], scenario.theta0), _axis_angle(e[1], scenario.pitch0)),
        _axis_angle(e[0], scenario.roll0),
    )
    np.testing.assert_allclose(q[0], q0, atol=1e-14)
    n = math.sqrt(float(scenario.mu) / float(scenario.orbit_radius) ** 3)
    np.testing.assert_allclose(omega[0], _rotation_matrix(q0).T @ np.array([0, 0, n]), atol=1e-15)
    # The torque: the bang-bang acceleration about k plus the gyroscopic hold, at each time.
    k = np.asarray(scenario.slew_unit_axis)
    inertia_k = np.asarray(cj.closed_loop(gamma, scenario).reference_inertia) @ k
    _, rate, accel = _bang_bang(ts, float(scenario.slew_angle), float(scenario.slew_time))
    expected = accel[:, None] * inertia_k + rate[:, None] ** 2 * np.cross(k, inertia_k)
    np.testing.assert_allclose(torque, expected, rtol=1e-12, atol=1e-12)
    # The kinematics: dq/dt = 1/2 q (0, omega), by central differences (O(dt^2)).
    dq = (q[2:] - q[:-2]) / (2 * 0.01)
    body_rate = np.stack(
        [2 * _quat_multiply(qq * np.array([1, -1, -1, -1]), d)[1:] for qq, d in zip(q[1:-1], dq)]
    )
    switch_distance = np.min(np.abs(ts[1:-1, None] - np.array([5.0, 10.0])), 1)
    smooth = switch_distance > 0.015  # the difference quotients not across a torque switch
    np.testing.assert_allclose(body_rate[smooth], omega[1:-1][smooth], atol=1e-7)
    # The same reference as csid_jax's simulation of the design flies (attitude relative to
    # the orbital frame; the reference drifts metres from the circular orbit, 1e-7 rad).
    trajectory = cj.simulate(gamma, scenario, ts[::50])
    roll_pitch_yaw = []
    for t, qq in zip(ts[::50], q[::50]):
        c_ne = _rotation_matrix(_axis_angle(e[2], n * t))  # the circular orbit's frame
        c = c_ne.T @ _rotation_matrix(qq)
        roll_pitch_yaw.append(
            [math.atan2(c[2, 1], c[2, 2]), -math.asin(c[2, 0]), math.atan2(c[1, 0], c[0, 0])]
        )
    np.testing.assert_allclose(np.asarray(trajectory.attitude_ref), roll_pitch_yaw, atol=1e-6)
    # And it slews: relative to the orbital frame, the turn from the start to t_m is the
    # slew about k, to the 2 % csid_jax.slew_check allows.
    q_em = _quat_multiply(_axis_angle(e[2], -n * 10.0), q[1000])  # q_EB at t_m
    turn = _quat_multiply(q0 * np.array([1, -1, -1, -1]), q_em)
    turn_vector = (
        2 * math.atan2(np.linalg.norm(turn[1:]), turn[0]) * turn[1:] / np.linalg.norm(turn[1:])
    )
    slew = float(scenario.slew_angle) * k
    assert np.linalg.norm(turn_vector - slew) < 0.02 * np.linalg.norm(slew)


def _spec(scenario, panel, gains, step, reference_file, **options):
    return bp.basilisk_input(
        scenario,
        step,
        [panel],
        [scenario.design.join(np.ones(scenario.n_sections), gains)],
        [],
        [0],
        reference_file=str(reference_file),
        **options,
    )


@needs_basilisk
@pytest.mark.slow  # Basilisk in a subprocess
def test_basilisks_rigid_slew_is_the_closed_form(tmp_path):
    """No gravity, the panel locked, no feedback (gains 0): under the bang-bang torque
    T = alpha I k + dtheta^2 k x (I k) the rigid body turns about k exactly (Euler's
    equations), so Basilisk's attitude must follow q0 q(k, theta(t)) to its ZOH and RK4
    error."""
    scenario = bp.guide_scenario(quick=True, mu=0.0)
    panel = bp.panel_parameters(scenario.design.join(np.ones(3), GAINS), scenario)
    mass = float(scenario.hub_mass) + panel["mass"]
    r = float(scenario.hub_radius) + panel["d"]
    transverse = panel["inertia_cm"][1] + panel["mass"] * r**2 - (panel["mass"] * r) ** 2 / mass
    inertia = np.diag(np.asarray(scenario.hub_inertias) + np.array([0.0, transverse, transverse]))
    k = np.asarray(scenario.slew_unit_axis)
    ts = np.arange(1501) * 0.01
    angle, rate, accel = _bang_bang(ts, float(scenario.slew_angle), float(scenario.slew_time))
    q0 = np.array([0.9, 0.1, -0.3, 0.2])
    q0 /= np.linalg.norm(q0)
    q = np.stack([_quat_multiply(q0, _axis_angle(k, a)) for a in angle])
    ik = inertia @ k
    reference = {
        "q": q,
        "omega": rate[:, None] * k,
        "torque": accel[:, None] * ik + rate[:, None] ** 2 * np.cross(k, ik),
    }
    bp.write_references(tmp_path / "ref.npz", [reference], 0.01)
    errors = []
    for gains in (np.zeros(4), np.array([1000.0, 1000.0, 0.0, 0.0])):
        spec = _spec(scenario, panel, gains, 0.01, tmp_path / "ref.npz", panel_model="rigid")
        out = bp.run_basilisk(str(BASILISK_PYTHON), spec, tmp_path)
        assert out["summary"]["samples"] == 1501
        # Open loop: phi is Basilisk's own deviation from the closed form; a wrong frame,
        # sign or inertia gives a deviation the size of the 30-degree slew.
        errors.append(math.radians(out["summary"]["peak_attitude_error_deg"]))
        assert out["summary"]["peak_torque_norm"] == pytest.approx(
            np.max(np.linalg.norm(reference["torque"], axis=1)), rel=1e-2
        )
    assert errors[0] < 1e-4
    # A stiff feedback loop (2 rad/s, damping 0.9) rejects the ZOH's small disturbance:
    # the law's signs and frames are right (a wrong one diverges).
    assert errors[1] < 0.1 * errors[0]


@needs_basilisk
@pytest.mark.slow  # Basilisk in a subprocess
def test_basilisks_panel_swings_at_the_beams_first_frequency(tmp_path):
    """No gravity, a hub 1e8 times the panel's inertia (clamped), no control: the panel released
    at 0.01 rad swings as theta0 cos(omega_1 t), and J's vibration term is its constant
    energy analog, 1/2 w_Q k theta0^2 t_f."""
    scenario = bp.guide_scenario(quick=True, mu=0.0, hub_mass=3e10, hub_inertia=3e10,
                                 hub_inertia_1=3e10, hub_inertia_2=3e10)  # fmt: skip
    panel = bp.panel_parameters(scenario.design.join(np.ones(3), GAINS), scenario)
    ts = np.arange(1501) * 0.01
    still = {"q": np.tile([1.0, 0.0, 0.0, 0.0], (ts.size, 1)), "omega": np.zeros((ts.size, 3))}
    still["torque"] = np.zeros((ts.size, 3))
    bp.write_references(tmp_path / "ref.npz", [still], 0.01)
    theta0 = 0.01
    spec = _spec(scenario, panel, np.zeros(4), 0.01, tmp_path / "ref.npz", theta0=theta0)
    spec["weights"] = {"w_q": 1.0, "w_r": 0.0, "w_s": 0.0, "mass_weight": 0.0}
    out = bp.run_basilisk(str(BASILISK_PYTHON), spec, tmp_path)
    omega_1 = panel["beam_frequency"]
    t_final = float(scenario.t_final)
    assert out["summary"]["final_hinge_angle"] == pytest.approx(
        theta0 * math.cos(omega_1 * t_final), abs=1e-6 * theta0
    )
    assert out["summary"]["peak_tip_deflection"] == pytest.approx(
        float(scenario.beam_length) * math.sin(theta0), rel=1e-6
    )
    assert out["J"] == pytest.approx(0.5 * panel["k"] * theta0**2 * t_final, rel=1e-6)


def test_the_command_refuses_bad_arguments_before_measuring(capsys):
    parser = bp.make_parser()
    assert parser.prog == "python -m benchmarks.basilisk_peer"
    assert parser.parse_args([]).steps == [0.1, 0.01]
    for argv in (["--steps", "0.1,0"], ["--steps", "fast"], ["--repeats", "0"]):
        with pytest.raises(SystemExit) as exit_:
            parser.parse_args(argv)
        assert exit_.value.code == 2
    for argv, named in (
        (["--basilisk-python", "/nowhere/python"], "not found"),
        (["--basilisk-python", __file__, "--steps", "0.1,0.03"], "multiple of the smallest"),
    ):
        with pytest.raises(SystemExit) as exit_:
            bp.main(argv)
        assert exit_.value.code == 2 and named in capsys.readouterr().err
