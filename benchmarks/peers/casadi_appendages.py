"""The CasADi peer of a hub carrying several flexible appendages: the 3-D peer
(`casadi_spatial`) with any number of beams clamped on the hub, written independently of
csid_jax (only a scenario's numbers are shared), as an engineer in optimal control would
write it with CasADi.

- **Appendage i:** clamped at r_i (hub axes, from the hub centre A*), along the unit axis
  a_i, its first bending family deflecting along b_i (the given direction made normal to
  a_i) and its second along a_i x b_i; C_i = [a_i, b_i, a_i x b_i]. A mass point at
  undeformed distance x from the root is at r_i + C_i (x - s, v, w) in hub axes, s = 1/2
  (eta_v^T G_v(x) eta_v + eta_w^T G_w(x) eta_w) the foreshortening of both deflections.
  Each appendage has its own beam (`casadi_beam.BeamFEA` of its length, material,
  sections and elements; its cantilever modes in both planes, the second with E I0 times
  its `bending_inertia_ratio`), mass at the 4 Gauss points of each element, and its own
  tip actuator or none.
- **Equations of motion (Kane):** the 3-D peer's, in inertial Cartesian coordinates:
  x = (r, q, eta_1, .., eta_N), u = (v, omega, deta_1, .., deta_N); every point of every
  appendage is p_k = r + C(q) rho_k(eta), its velocity and partial velocities by CasADi's
  symbolic derivatives; the exact inverse-square tidal field g(p_k) - g(r) at every point,
  the hub's inertia and gravity-gradient torque, each actuated tip's force along its
  deformed tip section's transverse axes. The appendages meet only in the hub's speeds:
  nothing is written per pair.
- **Control and J:** the 3-D peer's reference slew, attitude loop (G1, G2) on the hub and
  J; each actuated appendage's tip force (F2, F3)_i = -G3 (v, w)_i(L) - G4 (dv, dw)_i/dt(L)
  in its own axes, weighted in J's control term by l_i = |r_i| + L_i.
- **Integrator and gradient:** CVODES on scaled states in three pieces; CasADi's reverse
  mode through CVODES (adjoint sensitivities).

`appendage_numbers(appendages, **changes)` gives the numbers (the 3-D peer's table plus a
list of appendage tables); `appendage_numbers_of(scenario)` reads them off any object
with those attribute names (a `csid_jax.AppendageScenario`), importing nothing.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .casadi_beam import BeamFEA, Modes, point_data
from .casadi_dynamics import _tidal
from .casadi_spatial import (
    N_GAINS,
    _BeamSymbols,
    _tip_normals,
    closed_loop_ode,
    compile_peer,
    cvodes_options,
    flown_cost,
    initial_state,
    quaternion_matrix,
    quaternion_rate,
    spatial_numbers,
    spatial_numbers_of,
    state_and_errors,
    state_scales,
)

BEAM_FIELDS = (
    "beam_length",  # L, m
    "area_ref",  # A0, m^2
    "density",  # kg/m^3
    "youngs_modulus",  # E, Pa
    "inertia_ref",  # I0, m^4
    "bending_inertia_ratio",  # the second family's I over I0
    "n_sections",
    "elements_per_section",
    "n_modes",  # first bending family (along b_i)
    "n_modes_out",  # second family (along a_i x b_i)
)
"""An appendage table's beam fields; one it leaves out takes the scenario's."""


def appendage_numbers(appendages, **changes) -> dict:
    """`casadi_spatial.spatial_numbers(**changes)` plus `"appendages"`: a list of tables,
    each `name`, `mount` (3,) m, `axis` (3,), `bending` (3,) (default a3 x axis), `areas`
    (the design's area set; default `name`), `tip_actuator` (default True), the
    `BEAM_FIELDS` (default the scenario's) and `eta0`, `eta_rate0` (first family, then
    second; default zero); and `"reference"` ("nominal" or "design", default nominal).

    **Raises:** `KeyError` naming an unknown number, `ValueError` for an appendage without
    modes in its first family or with an axis along a3 and no bending given."""
    reference = changes.pop("reference", "nominal")
    p = spatial_numbers(**changes)
    tables = []
    for a in appendages:
        t = {"areas": a["name"], "tip_actuator": True, **{k: p[k] for k in BEAM_FIELDS}, **a}
        axis = np.asarray(t["axis"], dtype=float)
        if t.get("bending") is None:
            t["bending"] = np.cross([0.0, 0.0, 1.0], axis)
            if np.linalg.norm(t["bending"]) <= 1e-12 * np.linalg.norm(axis):
                raise ValueError(f"appendage {t['name']!r}: give bending for an axis along a3")
        if t["n_modes"] < 1:
            raise ValueError(f"appendage {t['name']!r}: n_modes must be >= 1")
        n = t["n_modes"] + t["n_modes_out"]
        for name in ("eta0", "eta_rate0"):
            t[name] = tuple(float(v) for v in np.ravel(t.get(name, np.zeros(n))))
        for name in ("mount", "axis", "bending"):
            t[name] = tuple(float(v) for v in np.ravel(t[name]))
        tables.append(t)
    return {**p, "appendages": tables, "reference": reference}


def appendage_numbers_of(scenario) -> dict:
    """The numbers of `appendage_numbers()` read off `scenario`'s attributes (a
    `csid_jax.AppendageScenario`, its appendages with the scenario's beam fields filled in,
    `scenario.beams`; nothing is imported from csid_jax)."""
    p = spatial_numbers_of(scenario)
    tables = []
    for a in scenario.beams:
        t = {"name": a.name, "areas": a.area_set, "tip_actuator": bool(a.tip_actuator)}
        for name in ("mount", "axis", "bending", "eta0", "eta_rate0"):
            t[name] = np.asarray(getattr(a, name), dtype=float)
        for name in BEAM_FIELDS:
            value = getattr(a, name)
            t[name] = value if isinstance(value, int) else float(value)
        tables.append(t)
    same = {k: p[k] for k in p if k not in ("eta0", "eta_rate0", "eta0_out", "eta_rate0_out")}
    return appendage_numbers(tables, **same, reference=getattr(scenario, "reference", "nominal"))


def appendage_frame(axis, bending) -> np.ndarray:
    """C_i `(3, 3)`: the columns a_i (axis normalised), b_i (bending made normal to a_i,
    normalised) and a_i x b_i, in hub axes."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    b = np.asarray(bending, dtype=float)
    b = b - (b @ a) * a
    b = b / np.linalg.norm(b)
    return np.stack([a, b, np.cross(a, b)], 1)


class _Beam:
    """One appendage's numbers and beam: its frame, its two bending families' FEA (the
    second absent without modes), eigensolve callbacks and mass points."""

    def __init__(self, p: dict, a: dict, index: int):
        self.name, self.area_set, self.actuated = a["name"], a["areas"], a["tip_actuator"]
        self.mount = np.asarray(a["mount"], dtype=float)
        self.frame = appendage_frame(a["axis"], a["bending"])
        self.length, self.n_sections = a["beam_length"], a["n_sections"]
        self.lever = float(np.linalg.norm(self.mount)) + self.length  # l_i = |r_i| + L_i
        self.mass_per_section = a["density"] * a["area_ref"] * self.length / self.n_sections
        beam = {**p, **{k: a[k] for k in BEAM_FIELDS}}
        out = {
            "n_modes": a["n_modes_out"],
            "inertia_ref": a["inertia_ref"] * a["bending_inertia_ratio"],
        }
        fea = [BeamFEA(beam)] + ([BeamFEA({**beam, **out})] if a["n_modes_out"] else [])
        self.sizes = [f.n_modes for f in fea] + [0] * (2 - len(fea))  # (nv, nw)
        self.n_modes = sum(self.sizes)
        self.modes = [Modes(f, f"modes{index}_{'vw'[j]}") for j, f in enumerate(fea)]
        data = [point_data(beam, f) for f in fea]
        self.points = [d[0] for d in data]
        self.x = data[0][1]
        self.eta0, self.eta_rate0 = list(a["eta0"]), list(a["eta_rate0"])
        self.uniform_mass = a["density"] * a["area_ref"] * self.length

    def symbols(self, index: int) -> list:
        """Its families' ODE parameters (`casadi_spatial._BeamSymbols`), None for none."""
        return [
            _BeamSymbols(f"beam{index}_{'vw'[j]}", nu, self.x.size) if nu else None
            for j, nu in enumerate(self.sizes)
        ]

    def parameters(self, xi):
        """Its families' ODE parameters of areas xi (MX or numbers)."""
        return ca.vertcat(*[pts(modes(xi), xi) for pts, modes in zip(self.points, self.modes)])


def _local(fam, etas, k=None):
    """[-s, v, w] of point k (the tip for None) in the appendage's axes: `fam` its
    families' symbols (None for none), `etas` their modal coordinates."""
    out = [0, 0, 0]
    for j, (sym, e) in enumerate(zip(fam, etas)):
        if sym is not None:
            g, psi = (sym.g_tip, sym.psi_tip) if k is None else (sym.g[k], sym.psi[k])
            out[0] = out[0] - 0.5 * ca.dot(e, ca.mtimes(g, e))
            out[j + 1] = ca.dot(psi, e)
    return out


def kane(p: dict, beams: list, families, masses):
    """`(inputs, z)`: the symbols [r, q, eta, v, omega, deta, T (3), F (2 actuated)] and
    z = (dv/dt - g(r), domega/dt, d2eta/dt2) of the hub and its appendages from Kane's
    equations in inertial Cartesian coordinates (`families = None`: the rigid spacecraft,
    eta = 0, no tip forces). `families[i]`: appendage i's `_BeamSymbols` (v, w; None for
    none); `masses[i]`: its points' mass symbols."""
    flexible = families is not None
    sizes = [b.sizes if flexible else [0, 0] for b in beams]
    nu = int(np.sum(sizes))
    n_forces = 2 * sum(b.actuated for b in beams) if flexible else 0
    r, q, v, omega = ca.SX.sym("r", 3), ca.SX.sym("q", 4), ca.SX.sym("v", 3), ca.SX.sym("omega", 3)
    eta, eta_dot = ca.SX.sym("eta", nu), ca.SX.sym("eta_dot", nu)
    torque, tip_force = ca.SX.sym("T", 3), ca.SX.sym("F", n_forces)
    coords, speeds = ca.vertcat(r, q, eta), ca.vertcat(v, omega, eta_dot)
    coords_dot = ca.vertcat(v, quaternion_rate(q, omega), eta_dot)
    c_nb = quaternion_matrix(q)
    n_dof = 6 + nu

    # p_k - r of every point in inertial axes; each actuated tip's (position from A* in
    # hub axes, C_i, tip slopes (v'(L), w'(L))).
    offsets, tips, at = [], [], 0
    for i, b in enumerate(beams):
        nv, nw = sizes[i]
        etas = [eta[at : at + nv], eta[at + nv : at + nv + nw]]
        at += nv + nw
        fam = families[i] if flexible else [None, None]
        mount, frame = ca.DM(b.mount), ca.DM(b.frame)
        for k in range(b.x.size):
            s_k, v_k, w_k = _local(fam, etas, k)
            local = ca.vertcat(b.x[k] + s_k, v_k, w_k)
            offsets.append(ca.mtimes(c_nb, mount + ca.mtimes(frame, local)))
        if flexible and b.actuated:
            tip = _local(fam, etas)
            tip = ca.vertcat(tip[0] + b.length, tip[1], tip[2])
            slopes = [ca.dot(s.slope_tip, e) if s is not None else 0 for s, e in zip(fam, etas)]
            tips.append((mount + ca.mtimes(frame, tip), frame, slopes))

    n_points = len(offsets)
    positions = ca.repmat(r, n_points, 1) + ca.vertcat(*offsets)
    velocities = ca.jtimes(positions, coords, coords_dot)  # d p_k / dt
    partial = ca.jacobian(velocities, speeds)  # (3 points, dof)
    convective = ca.jtimes(velocities, coords, coords_dot)  # a_k - P_k du/dt
    tidal = ca.vertcat(*[_tidal(p["mu"], r, d) for d in offsets])
    m_all = ca.vertcat(*masses)
    m3 = ca.reshape(ca.repmat(ca.reshape(m_all, 1, -1), 3, 1), -1, 1)  # m of each row
    weighted = partial * ca.repmat(m3, 1, n_dof)
    mass_matrix = ca.SX.zeros(n_dof, n_dof)
    for i in range(n_dof):  # sum_k m_k P_k^T P_k, its upper triangle formed once
        for j in range(i, n_dof):
            mass_matrix[i, j] = mass_matrix[j, i] = ca.dot(partial[:, i], weighted[:, j])
    forces = ca.mtimes(weighted.T, tidal - convective)
    # The hub: a point mass at A* and principal inertias I_A in hub axes, with its own
    # gravity-gradient torque 3 mu / |r|^5 (C^T r) x I_A (C^T r).
    inertia = ca.DM([p["hub_inertia_1"], p["hub_inertia_2"], p["hub_inertia"]])
    mass_matrix[0:3, 0:3] += p["hub_mass"] * ca.DM.eye(3)
    mass_matrix[3:6, 3:6] += ca.diag(inertia)
    r_body = ca.mtimes(c_nb.T, r)
    gravity_gradient = 3 * p["mu"] / ca.dot(r, r) ** 2.5 * ca.cross(r_body, inertia * r_body)
    forces[3:6] += torque - ca.cross(omega, inertia * omega) + gravity_gradient
    if nu:
        omegas = ca.vertcat(*[s.omega for fam in families for s in fam if s is not None])
        forces[6:] += -(omegas**2) * eta
    for k, (tip_hub, frame, slopes) in enumerate(tips):
        tip_velocity = ca.jtimes(r + ca.mtimes(c_nb, tip_hub), coords, coords_dot)
        n2, n3 = _tip_normals(*slopes)
        local = tip_force[2 * k] * n2 + tip_force[2 * k + 1] * n3  # appendage axes
        force = ca.mtimes(c_nb, ca.mtimes(frame, local))
        forces += ca.mtimes(ca.jacobian(tip_velocity, speeds).T, force)
    return [r, q, eta, v, omega, eta_dot, torque, tip_force], ca.solve(mass_matrix, forces)


def nominal_inertia(p: dict, beams: list) -> np.ndarray:
    """I* (kg m^2, hub axes): the rigid spacecraft with uniform beams (xi = 1, continua
    from r_i to r_i + L_i a_i) about its mass centre."""
    about_a = np.diag([p["hub_inertia_1"], p["hub_inertia_2"], p["hub_inertia"]])
    first, total = np.zeros(3), p["hub_mass"]
    for b in beams:
        m, r, a, length = b.uniform_mass, b.mount, b.frame[:, 0], b.length
        # int (r + s a)(r + s a)^T dm over s in [0, L], dm = m ds / L
        second = m * (
            np.outer(r, r)
            + length / 2 * (np.outer(r, a) + np.outer(a, r))
            + length**2 / 3 * np.outer(a, a)
        )
        about_a += np.trace(second) * np.eye(3) - second
        first += m * (r + length / 2 * a)
        total += m
    c = first / total
    return about_a - total * ((c @ c) * np.eye(3) - np.outer(c, c))


def design_inertia(p: dict, beams: list, masses):
    """I*(xi) (SX, kg m^2, hub axes): the design's rigid spacecraft (its mass points
    undeformed) about its mass centre; `masses[i]` appendage i's point mass symbols."""
    about_a = ca.SX(np.diag([p["hub_inertia_1"], p["hub_inertia_2"], p["hub_inertia"]]))
    first, total = ca.SX.zeros(3), p["hub_mass"]
    for b, m in zip(beams, masses):
        for k in range(b.x.size):
            rho = ca.DM(b.mount + b.x[k] * b.frame[:, 0])
            about_a += m[k] * (ca.dot(rho, rho) * ca.DM.eye(3) - ca.mtimes(rho, rho.T))
            first += m[k] * rho
            total += m[k]
    c = first / total
    return about_a - total * (ca.dot(c, c) * ca.DM.eye(3) - ca.mtimes(c, c.T))


def vector_field(p: dict, beams: list):
    """The scaled closed-loop ODE dz/dtau = duration D^-1 f(D z) of one piece, tau in
    [0, 1], parameters [each appendage's beam symbols, gains, alpha, rate at tau = 0,
    its change over the piece, duration]; `(dae, scales, diagnostics)` as in
    `casadi_spatial.vector_field`. State: [r, q, eta, v, omega, deta] (eta every
    appendage's modes in turn, first family then second), the rigid reference's
    [r, q, v, omega], the integrals [Q, R, S]."""
    families = [b.symbols(i) for i, b in enumerate(beams)]
    masses = [fam[0].m for fam in families]
    gains = ca.SX.sym("gains", N_GAINS)
    alpha, rate0, rate_change, duration = (
        ca.SX.sym(n) for n in ("alpha", "rate0", "rate_change", "duration")
    )
    beam_syms = [s.sym for fam in families for s in fam if s is not None]
    params = ca.vertcat(*beam_syms, gains, alpha, rate0, rate_change, duration)
    flex_in, flex_out = kane(p, beams, families, masses)
    flexible = ca.Function("kane", [*flex_in, params], [flex_out])
    rigid_in, rigid_out = kane(p, beams, None, masses)
    rigid = ca.Function(
        "kane_rigid", [*rigid_in[:2], *rigid_in[3:5], rigid_in[6], params], [rigid_out]
    )

    nu = sum(b.n_modes for b in beams)
    scales = state_scales(p, nu)
    tau, zs, parts, phi, rate_error = state_and_errors(scales, nu)
    r, q, eta, v, omega, eta_dot, r_ref, q_ref, v_ref, w_ref = parts
    # The reference torque, the hub's feedback and each actuated tip's own loop.
    if p["reference"] == "design":
        inertia = design_inertia(p, beams, masses)
    else:
        inertia = ca.DM(nominal_inertia(p, beams))
    k = np.asarray(p["slew_axis"], dtype=float)
    k = ca.DM(k / np.linalg.norm(k))
    i_k = ca.mtimes(inertia, k)
    rate = rate0 + rate_change * tau
    t_rb = alpha * i_k + rate**2 * ca.cross(k, i_k)
    g1, g2, g3, g4 = gains[0], gains[1], gains[2], gains[3]
    torque = t_rb - g1 * phi - g2 * rate_error
    sensor_rows, levers, at = [], [], 0
    for b, fam in zip(beams, families):
        if b.actuated:
            rows = ca.SX.zeros(2, nu)
            for j, s in enumerate(fam):
                if s is not None:
                    start = at + sum(b.sizes[:j])
                    rows[j, start : start + s.nu] = s.psi_tip.T
            sensor_rows.append(rows)
            levers += [b.lever, b.lever]
        at += b.n_modes
    if sensor_rows:
        sensor = ca.vertcat(*sensor_rows)
        force = -g3 * ca.mtimes(sensor, eta) - g4 * ca.mtimes(sensor, eta_dot)
    else:
        force = ca.SX(0, 1)
    acc = flexible(r, q, eta, v, omega, eta_dot, torque, force, params)
    acc_ref = rigid(r_ref, q_ref, v_ref, w_ref, t_rb, params)
    omegas = ca.vertcat(*[s.omega for fam in families for s in fam if s is not None])
    arm_force = ca.DM(levers) * force if sensor_rows else ca.SX(0, 1)
    controls = (torque, t_rb, force, ca.dot(arm_force, arm_force))
    symbols, errors = (zs, params, tau, duration), (phi, rate_error)
    return closed_loop_ode(p, symbols, scales, parts, errors, controls, (acc, acc_ref), omegas)


class CasadiAppendagePeer:
    """J(gamma) of a hub with appendages, numbers `p` (`appendage_numbers()`), as CasADi
    functions.

    The design gamma: each area set's section areas (root first) in the order the
    appendages first name them, then G1..G4. `method`: `"adams"` or `"bdf"` (CVODES);
    `rtol`, `atol` default to `p`'s. Attributes: `cost` (gamma -> J), `value_and_grad`
    (gamma -> (J, dJ/dgamma) by CVODES's adjoint sensitivities), `final_state(gamma)`,
    `objective(gamma_mx)`, `diagnostics` (state rates, errors, controls at one scaled
    state) and `beam_parameters(gamma)` (the ODE's beam parameters). Keep the peer alive
    while using them: they call its eigensolve callbacks."""

    def __init__(
        self,
        p: dict,
        *,
        method: str = "adams",
        rtol: float | None = None,
        atol: float | None = None,
        max_num_steps: int = 200_000,
    ):
        opts = cvodes_options(p, method, rtol, atol, max_num_steps)
        self.p = p
        self.beams = [_Beam(p, a, i) for i, a in enumerate(p["appendages"])]
        self.area_sets: dict[str, tuple[int, int]] = {}  # name -> (start, n_sections)
        for b in self.beams:
            if b.area_set not in self.area_sets:
                start = sum(n for _, n in self.area_sets.values())
                self.area_sets[b.area_set] = (start, b.n_sections)
            elif self.area_sets[b.area_set][1] != b.n_sections:
                raise ValueError(f"appendage {b.name!r}: its area set has other sections")
        self.n_sections = sum(n for _, n in self.area_sets.values())
        self.n_design = self.n_sections + N_GAINS
        self.n_modes = sum(b.n_modes for b in self.beams)
        dae, self.scales, self.diagnostics = vector_field(p, self.beams)
        compile_peer(self, dae, opts)

    def areas(self, gamma) -> list:
        """Each appendage's section areas in gamma."""
        out = []
        for b in self.beams:
            start, n = self.area_sets[b.area_set]
            out.append(gamma[start : start + n])
        return out

    def beam_parameters(self, gamma):
        """The ODE's beam parameters of the design gamma (MX or numbers)."""
        return ca.vertcat(*[b.parameters(xi) for b, xi in zip(self.beams, self.areas(gamma))])

    def structural_mass(self, gamma):
        """sum_i rho_i A0_i L_i / n_i sum xi_i, kg."""
        return sum(b.mass_per_section * ca.sum1(xi) for b, xi in zip(self.beams, self.areas(gamma)))

    def initial_state(self) -> np.ndarray:
        """The scaled state at t = 0: A* on the circular orbit at R0 N1 (E(0) = N), attitude
        (roll0, pitch0, theta0) 3-2-1 relative to E, body rates relative to E plus E's own,
        each appendage's eta0, eta_rate0 in turn."""
        eta = [e for b in self.beams for e in b.eta0]
        eta_dot = [e for b in self.beams for e in b.eta_rate0]
        return initial_state(self.p, eta, eta_dot, self.scales)

    def objective(self, gamma, final_state: bool = False):
        """J as a CasADi MX expression of `gamma` `(n_design,)` (and the scaled final state
        with `final_state`)."""
        beam, gains = self.beam_parameters(gamma), gamma[self.n_sections :]
        z0 = self.initial_state()
        mass = self.structural_mass(gamma)
        j, z = flown_cost(self.p, self._integrator, z0, self.scales, beam, gains, mass)
        return (j, z) if final_state else j
