"""The Basilisk peer of the 3-D guide spacecraft: Basilisk's nearest model of csid_jax's hub
+ beam in orbit, flown under csid_jax's control law, and J of its trajectory.

    .venv-basilisk/bin/python benchmarks/peers/basilisk_model.py [INPUT.json] [--out OUT.json]

Runs **only in the Basilisk environment** (`benchmarks/peers/basilisk-requirements.txt`):
it imports Basilisk and NumPy, never jax or csid_jax. `benchmarks/basilisk_peer.py` (main
environment) writes its input and reads its output; docs/basilisk_peer.md describes both.

**The model.** The rigid hub is `spacecraft.Spacecraft` (mass, principal inertias about
its centre B, the body frame's origin). The beam is one `hingedRigidBodyStateEffector`
panel hinged at the beam root H = r_h a1, extending along a1, its hinge axis a3 (in-plane
bending: deflection along a2); its mass, first and second moments about H are the beam's
and its spring makes its clamped frequency the beam's first cantilever frequency (the
numbers come in the input, from the csid side). The out-of-plane bending (along a3) has no
Basilisk counterpart here: the panel is rigid about a2. A point-mass Earth
(`gravityEffector`, mu from the input) and `GravityGradientEffector` on the whole
spacecraft's inertia; Basilisk's default fixed-step RK4, one step per task step.

**The control law** (a Python `sysModel.SysModel`, run once per task step, its commands
held over the step): T = T_ref - G1 phi - G2 (omega - C_err^T omega_ref), phi the rotation
vector of q_ref^-1 q (inertial attitudes; csid_jax measures each body from its own orbital
frame, the same to the metres-over-7000-km the two bodies drift apart). The tip force
F = -G3 v(L) - G4 dv(L)/dt, v(L) = L sin(beta) the panel tip's deflection along a2, acts
normal to the panel at its tip; Basilisk has no external force on a panel point, so it is
applied exactly through its generalized forces: the hinge motor torque L F
(`motorTorqueInMsg`), and on the hub (`extForceTorque`, about B) the torque
(L + r_h cos beta) F a3 and the force F n.

**J** (trapezoid over the task-step samples): J = a M_B + 1/2 int [w_Q Q + w_R R + w_S S],
Q = I_H dbeta^2 + k beta^2 (twice the panel's relative kinetic and spring energy: the
beam's |deta|^2 + |Omega eta|^2 with eta = sqrt(I_H) beta), R = |T - T_ref|^2 + (l F)^2,
S = |phi|^2 + |rate error|^2.

**Input** (JSON, a file or stdin): `step` (s), `t_final`, `mu`, `orbit_radius`, `hub`
{`mass`, `inertia` (3,), `radius`}, `beam_length`, `lever_arm`, `weights` {`w_q`, `w_r`,
`w_s`, `mass_weight`}, `reference_file` (.npz: `q` (refs, samples, 4) scalar-first q_NB,
`omega` (refs, samples, 3) rad/s hub axes, `torque` (refs, samples, 3) N m hub axes, and
`sample_step` s, of which `step` is a multiple), `designs` (a list; the first is the
design, then +h_i and -h_i of each design variable i in turn), each {`gains` (4,),
`panel` {`mass`, `d`, `inertia_cm` (3,) about s1, s2, s3, `k`}, `beam_mass`, `reference`
(index into the .npz)}, `fd_steps` (h_i), `fd` (bool), `repeats`, `panel_model`
("hinged", or "rigid": the panel's mass properties merged into the hub), `theta0`
(initial hinge angle, rad; default 0).

**Output** (JSON): `J`, `J_terms`, `summary` (peaks, final error), `run_s` (best of
`repeats` runs of the design: build + initialize + execute), `build_s`, `execute_s`,
`law_s` (of it, seconds in the Python control law), and `fd` {`gradient`, `wall_s`,
`runs`} where asked.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
from Basilisk.architecture import messaging, sysModel
from Basilisk.simulation import (
    GravityGradientEffector,
    extForceTorque,
    hingedRigidBodyStateEffector,
    spacecraft,
)
from Basilisk.utilities import SimulationBaseClass, macros, simIncludeGravBody

# The hinge frame H in hub axes: h1 = -a1 (Basilisk's panel lies along -s1 from the
# hinge), h2 = a3 the hinge axis, h3 = a2 the direction of positive tip deflection.
DCM_HB = [[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]


def quaternion_to_mrp(q) -> list[float]:
    """The MRP sigma_BN of the scalar-first q_NB (csid_jax's quaternion of B in N is
    Basilisk's Euler-parameter set beta_BN: the same four numbers)."""
    w, x, y, z = (float(c) for c in q)
    if w < 0:  # the shadow set: |sigma| <= 1
        w, x, y, z = -w, -x, -y, -z
    return [x / (1 + w), y / (1 + w), z / (1 + w)]


def rotation_matrix(q) -> np.ndarray:
    """C_NB `(3, 3)` of the scalar-first unit quaternion q_NB (maps hub to N axes)."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def panel_mass_properties(panel: dict, hub_radius: float) -> tuple[float, np.ndarray, np.ndarray]:
    """`(mass, r_SB (3,), I_S (3, 3))` of the undeflected panel in hub axes: its centre S
    at r_h + d along a1, its inertia about S (s1 along a1, s2 = a3, s3 = a2)."""
    i1, i2, i3 = panel["inertia_cm"]
    return (
        float(panel["mass"]),
        np.array([hub_radius + panel["d"], 0.0, 0.0]),
        np.diag([i1, i3, i2]),  # about a1 (s1), a2 (s3), a3 (s2: the hinge axis)
    )


class FeedbackLaw(sysModel.SysModel):
    """csid_jax's output feedback as a Basilisk module: reads the hub and panel states,
    writes the hub torque and force (`extForceTorque`) and the hinge motor torque, held
    over the task step; logs what J needs at every step (`rows`)."""

    def __init__(self, spec: dict, design: dict, reference: dict, stride: int, hinged: bool):
        super().__init__()
        self.sc_in = messaging.SCStatesMsgReader()
        self.panel_in = messaging.HingedRigidBodyMsgReader()
        self.torque_out = messaging.CmdTorqueBodyMsg()
        self.force_out = messaging.CmdForceBodyMsg()
        self.motor_out = messaging.ArrayMotorTorqueMsg()
        self.torque_payload = messaging.CmdTorqueBodyMsgPayload()
        self.force_payload = messaging.CmdForceBodyMsgPayload()
        self.motor_payload = messaging.ArrayMotorTorqueMsgPayload()
        self.gains = [float(g) for g in design["gains"]]
        self.length = float(spec["beam_length"])
        self.hub_radius = float(spec["hub"]["radius"])
        self.hinged = hinged
        # Python lists, not arrays: indexing them per step is several times cheaper.
        self.q_ref = reference["q"][::stride].tolist()
        self.w_ref = reference["omega"][::stride].tolist()
        self.t_ref = reference["torque"][::stride].tolist()
        self.rows: list[tuple] = []
        self.law_s = 0.0

    def Reset(self, CurrentSimNanos):
        self.rows = []
        self.law_s = 0.0

    def UpdateState(self, CurrentSimNanos):
        start = time.perf_counter()
        k = len(self.rows)
        state = self.sc_in()
        s1, s2, s3 = state.sigma_BN
        w1, w2, w3 = state.omega_BN_B
        # q_NB of the hub from its MRP, then q_err = q_ref^-1 q (Hamilton products).
        ss = s1 * s1 + s2 * s2 + s3 * s3
        den = 1 + ss
        b0, b1, b2, b3 = (1 - ss) / den, 2 * s1 / den, 2 * s2 / den, 2 * s3 / den
        r0, r1, r2, r3 = self.q_ref[k]
        e0 = r0 * b0 + r1 * b1 + r2 * b2 + r3 * b3
        e1 = r0 * b1 - r1 * b0 - r2 * b3 + r3 * b2
        e2 = r0 * b2 - r2 * b0 - r3 * b1 + r1 * b3
        e3 = r0 * b3 - r3 * b0 - r1 * b2 + r2 * b1
        if e0 < 0:
            e0, e1, e2, e3 = -e0, -e1, -e2, -e3
        sin_half = math.sqrt(e1 * e1 + e2 * e2 + e3 * e3)
        scale = 2 * math.atan2(sin_half, e0) / sin_half if sin_half > 1e-12 else 2.0 / e0
        p1, p2, p3 = scale * e1, scale * e2, scale * e3
        # C_err^T omega_ref: the reference's rate in hub axes (C_err maps hub to reference axes).
        v1, v2, v3 = self.w_ref[k]
        c11, c22, c33 = (
            1 - 2 * (e2 * e2 + e3 * e3),
            1 - 2 * (e1 * e1 + e3 * e3),
            1 - 2 * (e1 * e1 + e2 * e2),
        )
        c12, c21 = 2 * (e1 * e2 - e0 * e3), 2 * (e1 * e2 + e0 * e3)
        c13, c31 = 2 * (e1 * e3 + e0 * e2), 2 * (e1 * e3 - e0 * e2)
        c23, c32 = 2 * (e2 * e3 - e0 * e1), 2 * (e2 * e3 + e0 * e1)
        d1 = w1 - (c11 * v1 + c21 * v2 + c31 * v3)
        d2 = w2 - (c12 * v1 + c22 * v2 + c32 * v3)
        d3 = w3 - (c13 * v1 + c23 * v2 + c33 * v3)
        g1, g2, g3, g4 = self.gains
        f1, f2, f3 = -g1 * p1 - g2 * d1, -g1 * p2 - g2 * d2, -g1 * p3 - g2 * d3  # T - T_ref
        t1, t2, t3 = self.t_ref[k]
        if self.hinged:
            panel = self.panel_in()
            beta, beta_dot = panel.theta, panel.thetaDot
            cos_b, sin_b = math.cos(beta), math.sin(beta)
            tip = self.length * sin_b
            force = -g3 * tip - g4 * self.length * cos_b * beta_dot
        else:
            beta = beta_dot = tip = force = cos_b = sin_b = 0.0
        # The tip force F n at the tip, as the generalized forces it exerts (module docstring).
        arm = self.length + self.hub_radius * cos_b
        self.torque_payload.torqueRequestBody = [t1 + f1, t2 + f2, t3 + f3 + arm * force]
        self.torque_out.write(self.torque_payload, CurrentSimNanos, self.moduleID)
        if self.hinged:
            self.force_payload.forceRequestBody = [-force * sin_b, force * cos_b, 0.0]
            self.force_out.write(self.force_payload, CurrentSimNanos, self.moduleID)
            self.motor_payload.motorTorque = [self.length * force]
            self.motor_out.write(self.motor_payload, CurrentSimNanos, self.moduleID)
        total = (t1 + f1, t2 + f2, t3 + f3)
        self.rows.append((p1, p2, p3, d1, d2, d3, f1, f2, f3, *total, force, tip, beta, beta_dot))
        self.law_s += time.perf_counter() - start


def build(spec: dict, design: dict, reference: dict):
    """`(simulation, law)`: the Basilisk simulation of `design`, initialized, not run."""
    step = float(spec["step"])
    stride = int(round(step / reference["sample_step"]))
    hinged = spec.get("panel_model", "hinged") == "hinged"
    sim = SimulationBaseClass.SimBaseClass()
    process = sim.CreateNewProcess("dynamics")
    process.addTask(sim.CreateNewTask("task", macros.sec2nano(step)))

    hub = spec["hub"]
    panel = design["panel"]
    m_p, r_s, i_s = panel_mass_properties(panel, hub["radius"])
    sc = spacecraft.Spacecraft()
    sc.ModelTag = "guide"
    if hinged:
        sc.hub.mHub = hub["mass"]
        sc.hub.r_BcB_B = [[0.0], [0.0], [0.0]]
        sc.hub.IHubPntBc_B = np.diag(hub["inertia"]).tolist()
        c_b = m_p * r_s / (hub["mass"] + m_p)
    else:  # the panel locked: one rigid body of the same mass properties
        mass = hub["mass"] + m_p
        c_b = m_p * r_s / mass
        i_b = np.diag(hub["inertia"]) + i_s + m_p * (r_s @ r_s * np.eye(3) - np.outer(r_s, r_s))
        i_c = i_b - mass * (c_b @ c_b * np.eye(3) - np.outer(c_b, c_b))
        sc.hub.mHub = mass
        sc.hub.r_BcB_B = [[c] for c in c_b]
        sc.hub.IHubPntBc_B = i_c.tolist()

    # csid_jax's start: the hub centre B on the circular orbit (velocity v_c), the hub
    # turning with the reference; Basilisk takes the mass centre's position and velocity.
    q0 = reference["q"][0]
    omega0 = reference["omega"][0]
    c_nb = rotation_matrix(q0)
    mu, radius = float(spec["mu"]), float(spec["orbit_radius"])
    r_b = np.array([radius, 0.0, 0.0])
    v_b = np.array([0.0, math.sqrt(mu / radius) if mu > 0 else 0.0, 0.0])
    sc.hub.r_CN_NInit = [[c] for c in r_b + c_nb @ c_b]
    sc.hub.v_CN_NInit = [[c] for c in v_b + c_nb @ np.cross(omega0, c_b)]
    sc.hub.sigma_BNInit = [[c] for c in quaternion_to_mrp(q0)]
    sc.hub.omega_BN_BInit = [[c] for c in omega0]

    models = []
    if hinged:
        hinge = hingedRigidBodyStateEffector.HingedRigidBodyStateEffector()
        hinge.ModelTag = "beam_panel"
        hinge.mass = m_p
        hinge.d = float(panel["d"])
        hinge.IPntS_S = np.diag(panel["inertia_cm"]).tolist()
        hinge.k = float(panel["k"])
        hinge.c = 0.0
        hinge.r_HB_B = [[hub["radius"]], [0.0], [0.0]]
        hinge.dcm_HB = DCM_HB
        hinge.thetaInit = float(spec.get("theta0", 0.0))
        hinge.thetaDotInit = 0.0
        sc.addStateEffector(hinge)
        models.append((hinge, 300))  # reads the motor torque before the dynamics step

    ext = extForceTorque.ExtForceTorque()
    ext.ModelTag = "hub_torque"
    sc.addDynamicEffector(ext)
    models.append((ext, 400))
    gravity = None
    if mu > 0:
        gravity = simIncludeGravBody.gravBodyFactory()
        earth = gravity.createEarth()
        earth.isCentralBody = True
        earth.mu = mu
        gravity.addBodiesTo(sc)
        gradient = GravityGradientEffector.GravityGradientEffector()
        gradient.ModelTag = "gravity_gradient"
        gradient.addPlanetName(earth.planetName)
        sc.addDynamicEffector(gradient)
        models.append((gradient, 350))
    models.append((sc, 200))

    law = FeedbackLaw(spec, design, reference, stride, hinged)
    law.ModelTag = "csid_feedback"
    law.sc_in.subscribeTo(sc.scStateOutMsg)
    ext.cmdTorqueInMsg.subscribeTo(law.torque_out)
    if hinged:
        law.panel_in.subscribeTo(hinge.hingedRigidBodyOutMsg)
        ext.cmdForceBodyInMsg.subscribeTo(law.force_out)
        hinge.motorTorqueInMsg.subscribeTo(law.motor_out)
    # Priorities (higher first): the effectors read the commands of the previous step,
    # the spacecraft integrates over the step, then the law reads the new state.
    models.append((law, 100))
    for model, priority in models:
        sim.AddModelToTask("task", model, priority)
    sim.InitializeSimulation()
    sim._keep = (sc, models, gravity)  # keep the SWIG objects alive with the simulation
    return sim, law


def performance_index(spec: dict, design: dict, law: FeedbackLaw) -> dict:
    """J of the logged run and its three weighted terms; the trajectory's summary."""
    rows = np.asarray(law.rows)
    step = float(spec["step"])
    phi, rate, feedback = rows[:, 0:3], rows[:, 3:6], rows[:, 6:9]
    torque, (force, tip, beta, beta_dot) = rows[:, 9:12], rows[:, 12:16].T
    panel = design["panel"]
    i_hinge = panel["inertia_cm"][1] + panel["mass"] * panel["d"] ** 2
    q = i_hinge * beta_dot**2 + panel["k"] * beta**2
    r = np.sum(feedback**2, 1) + (spec["lever_arm"] * force) ** 2
    s = np.sum(phi**2, 1) + np.sum(rate**2, 1)
    w = spec["weights"]

    def integral(values):
        return float(step * (np.sum(values) - 0.5 * (values[0] + values[-1])))

    terms = {
        "Q": 0.5 * w["w_q"] * integral(q),
        "R": 0.5 * w["w_r"] * integral(r),
        "S": 0.5 * w["w_s"] * integral(s),
        "mass": w["mass_weight"] * design["beam_mass"],
    }
    summary = {
        "samples": int(rows.shape[0]),
        "peak_torque": np.max(np.abs(torque), 0).tolist(),
        "peak_torque_norm": float(np.max(np.linalg.norm(torque, axis=1))),
        "peak_tip_deflection": float(np.max(np.abs(tip))),
        "peak_tip_force": float(np.max(np.abs(force))),
        "final_attitude_error_deg": float(np.degrees(np.linalg.norm(phi[-1]))),
        "peak_attitude_error_deg": float(np.degrees(np.max(np.linalg.norm(phi, axis=1)))),
        "final_hinge_angle": float(beta[-1]),
    }
    return {"J": sum(terms.values()), "J_terms": terms, "summary": summary}


def run(spec: dict, design: dict, reference: dict) -> dict:
    """One run of `design`: J, its terms, the summary, and the run's timings (s)."""
    start = time.perf_counter()
    sim, law = build(spec, design, reference)
    built = time.perf_counter()
    sim.ConfigureStopTime(macros.sec2nano(float(spec["t_final"])))
    sim.ExecuteSimulation()
    done = time.perf_counter()
    out = performance_index(spec, design, law)
    expected = int(round(float(spec["t_final"]) / float(spec["step"]))) + 1
    if out["summary"]["samples"] != expected:
        raise RuntimeError(f"the law ran {out['summary']['samples']} times, expected {expected}")
    out.update(build_s=built - start, execute_s=done - built, run_s=done - start, law_s=law.law_s)
    return out


def load_references(path: str) -> list[dict]:
    """The reference samples of the .npz `path`, one dict per reference."""
    data = np.load(path)
    sample_step = float(data["sample_step"])
    return [
        {
            "q": data["q"][i],
            "omega": data["omega"][i],
            "torque": data["torque"][i],
            "sample_step": sample_step,
        }
        for i in range(data["q"].shape[0])
    ]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(
        prog="python benchmarks/peers/basilisk_model.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("input", nargs="?", default="-", help="input JSON (default: stdin)")
    parser.add_argument("--out", default="-", help="output JSON (default: stdout)")
    args = parser.parse_args(argv)
    spec = json.load(sys.stdin if args.input == "-" else open(args.input))
    references = load_references(spec["reference_file"])
    designs = spec["designs"]

    def run_design(design):
        return run(spec, design, references[design["reference"]])

    repeats = int(spec.get("repeats", 1))
    runs = [run_design(designs[0]) for _ in range(repeats)]
    out = dict(runs[0])
    for key in ("build_s", "execute_s", "run_s", "law_s"):
        out[key] = min(r[key] for r in runs)
    out["step"] = float(spec["step"])
    out["repeats"] = repeats
    if spec.get("fd", False):
        steps = spec["fd_steps"]
        if len(designs) != 1 + 2 * len(steps):
            raise ValueError(
                f"{len(designs)} designs for {len(steps)} FD steps; expected 1 + 2 per step"
            )
        start = time.perf_counter()
        values = [run_design(design)["J"] for design in designs[1:]]
        wall = time.perf_counter() - start
        gradient = [(values[2 * i] - values[2 * i + 1]) / (2 * h) for i, h in enumerate(steps)]
        out["fd"] = {"gradient": gradient, "wall_s": wall, "runs": len(values)}
    text = json.dumps(out, indent=1)
    if args.out == "-":
        print(text)
    else:
        with open(args.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
