"""Sensitivity: derivatives of the optimal design d gamma* / dp.

At the case 1 (CU, uniform start, a = 0) and case 10 (a = 0.1 per kg) optima, for p in
mu, slew_time, hub_inertia, youngs_modulus and density: the implicit function theorem on
the stationarity conditions of the free variables, with J's exact Hessian, checked against
re-optimizing at p (1 +- 1 %).

**Free set.** In scaled variables z = [xi, log G] the CU optimum has most areas on a bound
of the box; F = the areas strictly inside it (farther than `BOUND_TOL` from either bound)
plus the four log-gains. The others are active and are held on their bound; strict
complementarity (their gradient pushes outward, by a margin) is checked and reported.

**IFT.** With s = p / p0 - 1 (so d/ds = p d/dp), grad_F J(z*(s), s) = 0 gives

    dz_F/ds = -H_FF^-1 d(grad_F J)/ds,   dz_A/ds = 0,

H = d^2 J / dz^2 and d(grad J)/ds from one forward-over-reverse derivative of J
(`jax.jacfwd(jax.grad(J))`, forward mode over the discrete adjoint's reverse pass): the
n x (|F| + n_p) block [H_zF, d grad_z/ds] (n the design's length). Physical: dxi/dp = (dz/ds) / p,
dG/dp = G (d log G/ds) / p; normalized (dimensionless): (p / gamma) dgamma/dp, which is
dz/ds / xi for an area and d log G/ds for a gain.

**Check.** Each optimum is re-optimized (warm-started from it, the same gtol) at
p (1 +- h), h = 1 %, and d gamma/dp = (gamma+ - gamma-) / (2 h p) compared per free
variable with the IFT value: relative difference |IFT - FD| / max(|IFT|, |FD|) <= 5 %.
An optimum is resolved only to about |H_FF^-1| g, g the final projected-gradient norm, so
a central difference cannot see a derivative below (r+ + r-) / (2 h) (r the row sums of
|H_FF^-1| times g of the + and - runs): such components are reported "below resolution",
and a difference larger than 5 % but smaller than that "within resolution"; neither is
counted as agreement. The active set at p (1 +- h) is compared with the optimum's.

Where the 1 % difference disagrees, the pair is re-optimized again at p (1 +- 0.1 %): the
central difference's error is O(h^2) times the curvature of gamma*(p), so if the 0.1 %
difference agrees the 1 % one was off by curvature (reported with the forward and
backward one-sided differences), not the derivative. Only a disagreement at both steps is
a failure.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

import csid_jax as cj

from ..engine.tasks import Run, mapping
from ._common import StudySettings, compute, optimize, save_figure, write_outputs

NAME = "sensitivity"
PARAMETERS = ("mu", "slew_time", "hub_inertia", "youngs_modulus", "density")
UNITS = {
    "mu": "m^3/s^2",
    "slew_time": "s",
    "hub_inertia": "kg m^2",
    "youngs_modulus": "Pa",
    "density": "kg/m^3",
}
CASES = {"1": 0.0, "10": 0.1}  # case -> mass weight a (per kg); both CU from the uniform start
STEP = 0.01  # relative perturbation of p for the re-optimizations
SMALL_STEP = 0.001  # the second check, where the 1 % one disagrees
AGREEMENT = 0.05  # relative agreement required of IFT and re-optimization
BOUND_TOL = 1e-6  # an area closer than this to a bound is on it
MARGIN = 1e-3  # strict complementarity: the active areas' outward gradient must exceed this


@dataclasses.dataclass(frozen=True)
class Plan:
    """What the study runs: its `name`, the cases (of `CASES`), the parameters (of
    `PARAMETERS`), gtol and iteration limit of the optima and of the re-optimizations,
    and `overrides`: Scenario fields set on the base spacecraft."""

    name: str
    cases: tuple[str, ...] = tuple(CASES)
    parameters: tuple[str, ...] = PARAMETERS
    gtol: float = 1e-6
    reopt_gtol: float = 2e-6
    max_iter: int = 40
    reopt_max_iter: int = 12
    overrides: dict = dataclasses.field(default_factory=dict)


PLANS = {"full": Plan("full"), "quick": Plan("quick", ("1",), ("mu", "slew_time", "hub_inertia"))}


def _labels(layout: cj.DesignLayout) -> list[str]:
    return [f"xi{i + 1}" for i in range(layout.n_sections)] + list(layout.gain_names)


# --- the derivative task -------------------------------------------------------------


def hessian_task(spec: dict) -> dict:
    """The task: at scaled design `spec["z"]` in the scenario of the mapping
    `spec["scenario"]`, J's gradient `g` (n,), `h_zf` = d^2 J / dz dz_F (n, |F|) over the
    free variables `spec["free"]` and `m_zs` = d(grad_z J)/ds (n, n_p) over
    `spec["parameters"]`, s_k = p_k / p_k0 - 1, by forward-over-reverse differentiation
    (forward mode over the discrete adjoint); compile and run seconds."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    sc = cj.scenario_from_mapping(spec["scenario"], "sensitivity hessian")
    free, parameters = spec["free"], spec["parameters"]
    z0 = jnp.asarray(spec["z"], dtype=jnp.float64)
    free_idx = jnp.asarray(free, dtype=jnp.int32)
    nf = len(free)

    def objective(zz, s):
        values = tuple(getattr(sc, name) * (1.0 + s[k]) for k, name in enumerate(parameters))
        perturbed = eqx.tree_at(
            lambda q: tuple(getattr(q, name) for name in parameters), sc, values
        )
        return cj.performance_index(sc.design.from_scaled(zz), perturbed)

    def gradient(w):
        zz, s = z0.at[free_idx].set(w[:nf]), w[nf:]
        g = jax.grad(objective)(zz, s)
        return g, g

    w0 = jnp.concatenate([z0[free_idx], jnp.zeros(len(parameters))])
    start = time.perf_counter()
    compiled = jax.jit(jax.jacfwd(gradient, has_aux=True)).lower(w0).compile()
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    block, g = compiled(w0)
    block, g = np.asarray(block), np.asarray(g)
    run_s = time.perf_counter() - start
    return {
        "g": g.tolist(),
        "h_zf": block[:, :nf].tolist(),
        "m_zs": block[:, nf:].tolist(),
        "compile_s": compile_s,
        "run_s": run_s,
    }


# --- the analysis, plain numpy (tested on a closed-form problem) ---------------------


def free_set(z, g, n_sections: int, lower: float, upper: float, tol: float = BOUND_TOL) -> dict:
    """The free and active variables of a box-constrained stationary point `z` with
    gradient `g`: `free` (indices: areas strictly inside the box, then every gain),
    `active` (areas on a bound), `outward` (each active area's gradient component pushing
    out of the box, positive under strict complementarity), `margin` (their minimum)."""
    z, g = np.asarray(z, float), np.asarray(g, float)
    xi = z[:n_sections]
    at_lower, at_upper = xi <= lower + tol, xi >= upper - tol
    active = np.flatnonzero(at_lower | at_upper)
    free = [i for i in range(len(z)) if i not in set(active.tolist())]
    outward = np.where(at_lower, g[:n_sections], -g[:n_sections])[active]
    return {
        "free": free,
        "active": active.tolist(),
        "outward": outward.tolist(),
        "margin": float(np.min(outward)) if outward.size else float("inf"),
    }


def implicit_derivatives(h_zf, m_zs, free, active) -> dict:
    """dz/ds by the implicit function theorem: `dz_ds` (n, n_p) with dz_F/ds =
    -H_FF^-1 d(grad_F)/ds and zero rows for the active variables; `dg_active_ds` (the
    active gradient's total derivative H_AF dz_F/ds + d grad_A/ds, for the active set's
    stability); `h_ff`, its eigenvalues and condition number; `h_ff_inv_abs_rows` (row
    sums of |H_FF^-1|, the resolution of an optimum per unit gradient)."""
    h_zf, m_zs = np.asarray(h_zf, float), np.asarray(m_zs, float)
    free, active = list(free), list(active)
    h_ff = h_zf[free, :]
    h_ff = 0.5 * (h_ff + h_ff.T)
    dz_f = -np.linalg.solve(h_ff, m_zs[free, :])
    dz = np.zeros((h_zf.shape[0], m_zs.shape[1]))
    dz[free, :] = dz_f
    eig = np.linalg.eigvalsh(h_ff)
    return {
        "dz_ds": dz,
        "dg_active_ds": h_zf[active, :] @ dz_f + m_zs[active, :]
        if active
        else np.zeros((0, m_zs.shape[1])),
        "h_ff": h_ff,
        "h_ff_eigenvalues": eig,
        "h_ff_condition": float(eig[-1] / eig[0]) if eig[0] > 0 else float("inf"),
        "h_ff_inv_abs_rows": np.abs(np.linalg.inv(h_ff)).sum(axis=1),
        "h_symmetry": float(
            np.max(np.abs(h_zf[free, :] - h_zf[free, :].T)) / max(np.max(np.abs(h_ff)), 1e-300)
        ),
    }


def compare(ift, fd, floor, tol: float = AGREEMENT) -> list[dict]:
    """Per component: IFT and central-difference values, their relative difference
    |ift - fd| / max(|ift|, |fd|), and a verdict: "agree" (within `tol`); "below
    resolution" where max(|ift|, |fd|) < `floor` (the difference cannot see the value);
    "within resolution" where they differ by more than `tol` but by less than `floor` (the
    optima are not resolved well enough to tell); else "DISAGREE"."""
    out = []
    for a, b, f in zip(np.ravel(ift), np.ravel(fd), np.ravel(floor)):
        scale = max(abs(a), abs(b))
        rel = abs(a - b) / scale if scale > 0 else 0.0
        if scale < f:
            verdict = "below resolution"
        elif rel <= tol:
            verdict = "agree"
        elif abs(a - b) <= f:
            verdict = "within resolution"
        else:
            verdict = "DISAGREE"
        out.append(
            {
                "ift": float(a),
                "fd": float(b),
                "rel_diff": float(rel),
                "floor": float(f),
                "verdict": verdict,
            }
        )
    return out


# --- the study -----------------------------------------------------------------------


def _case_key(case: str) -> str:
    return f"case{case}"


def _reopt_key(case: str, parameter: str, sign: str, step: float = STEP) -> str:
    return f"case{case}-{parameter}-{sign}" + ("" if step == STEP else f"-{step:g}")


def run(client, settings: StudySettings, plan: Plan) -> list[Path]:
    base = cj.scenario_from_mapping(
        {**mapping(settings.scenario), **plan.overrides}, "sensitivity plan"
    )
    layout = base.design
    n = layout.n_sections
    lower, upper = (float(b) for b in cj.ConstraintSet("CU", area_sum=float(n)).bounds())
    gamma0 = tuple(float(v) for v in cj.initial_design("uniform"))
    started = time.perf_counter()

    parameters = [p for p in plan.parameters if float(getattr(base, p)) != 0.0]
    skipped = [p for p in plan.parameters if p not in parameters]
    case_maps = {c: mapping(base, mass_weight=CASES[c]) for c in plan.cases}
    optima_runs = [
        Run(_case_key(c), case_maps[c], "CU", gamma0, gtol=plan.gtol, max_iter=plan.max_iter)
        for c in plan.cases
    ]
    # 1. The optima.
    optima = optimize(client, settings, optima_runs, f"{NAME}: optimization")
    found = [c for c in plan.cases if _case_key(c) in optima]

    # 2. The derivatives at each optimum (tasks), then 3. the re-optimizations at p (1 +- h).
    hessian_specs = {}
    for c in found:
        z = layout.to_scaled(np.asarray(optima[_case_key(c)].gamma))
        # The free set by the bounds; the derivative task returns the gradient, with which
        # the analysis checks it (strict complementarity).
        bounds_free = [
            i for i in range(len(z)) if i >= n or lower + BOUND_TOL < z[i] < upper - BOUND_TOL
        ]
        hessian_specs[c] = {
            "kind": "hessian",
            "scenario": case_maps[c],
            "z": [float(v) for v in z],
            "free": bounds_free,
            "parameters": parameters,
        }
    derived = compute(client, settings, hessian_task, list(hessian_specs.values()), errors=True)
    hessians = {}
    for c, value in zip(hessian_specs, derived):
        if isinstance(value, Exception):  # reported, the other case goes on
            settings.failures.append(
                f"{NAME}: derivatives of case {c}: {type(value).__name__}: {value}"
            )
        else:
            hessians[c] = value
    pairs = [(c, p) for c in found for p in parameters]
    reopts = _reoptimize(client, settings, plan, optima_runs, case_maps, pairs, STEP)

    # 4. The analysis; where the 1 % difference disagrees, 5. a 0.1 % one tells curvature
    # of gamma*(p) (the difference's O(h^2) error) from a wrong derivative.
    cases_out, ifts = {}, {}
    for c in hessians:
        cases_out[c], ifts[c] = _analyse(
            c,
            optima[_case_key(c)],
            hessians[c],
            hessian_specs[c],
            parameters,
            layout,
            lower,
            upper,
            settings,
        )
        for p in parameters:
            cases_out[c]["parameters"][p]["check"] = _check(
                cases_out[c], ifts[c], hessian_specs[c], p, reopts, c, STEP, layout, lower, upper
            )
    retry = [
        (c, p)
        for c in cases_out
        for p in parameters
        if (chk := cases_out[c]["parameters"][p]["check"]) is not None and chk["n_disagree"] > 0
    ]
    if retry:
        small = _reoptimize(client, settings, plan, optima_runs, case_maps, retry, SMALL_STEP)
        for c, p in retry:
            cases_out[c]["parameters"][p]["check_small"] = _check(
                cases_out[c],
                ifts[c],
                hessian_specs[c],
                p,
                small,
                c,
                SMALL_STEP,
                layout,
                lower,
                upper,
            )
    for c, case in cases_out.items():
        for p, entry in case["parameters"].items():
            entry["verdict"] = _verdict(entry)
            if entry["verdict"].startswith("DISAGREE"):
                worst = entry.get("check_small") or entry["check"]
                settings.failures.append(
                    f"sensitivity: case {c}, d gamma/d{p}: IFT and re-optimization differ by up to "
                    f"{100 * worst['max_rel_diff']:.1f} % (> {100 * AGREEMENT:.0f} %) at h = {100 * worst['step']:g} %"
                )
            for sign, act in (entry["check"] or {}).get("active_sets", {}).items():
                if not act["same"]:
                    entry["active_set_changes"] = True
    elapsed = time.perf_counter() - started
    data = {
        "study": NAME,
        "scenario_source": settings.scenario_source,
        "mode": plan.name,
        "overrides": dict(plan.overrides),
        "parameters": parameters,
        "skipped_parameters": skipped,
        "step": STEP,
        "small_step": SMALL_STEP,
        "agreement": AGREEMENT,
        "bound_tol": BOUND_TOL,
        "gtol": plan.gtol,
        "reopt_gtol": plan.reopt_gtol,
        "cases": cases_out,
        "failures": list(settings.failures),
        "elapsed_s": elapsed,
    }
    written = write_outputs(settings, NAME, data, _markdown(data))
    if cases_out:
        written.append(_figure(data, settings))
    return written


def _reoptimize(client, settings, plan, optima_runs, case_maps, pairs, step) -> dict:
    """Re-optimize each (case, parameter) of `pairs` at p (1 +- step), warm-started from the
    case's optimum (whose saved run is reused). **Returns:** the results by key."""
    runs = [
        Run(
            _reopt_key(c, p, sign, step),
            {**case_maps[c], p: float(case_maps[c][p]) * (1.0 + factor * step)},
            "CU",
            after=_case_key(c),
            gtol=plan.reopt_gtol,
            max_iter=plan.reopt_max_iter,
        )
        for c, p in pairs
        for sign, factor in (("plus", 1.0), ("minus", -1.0))
    ]
    wanted = {r.after for r in runs}
    return optimize(
        client,
        settings,
        [r for r in optima_runs if r.key in wanted] + runs,
        f"{NAME}: re-optimization",
    )


def _analyse(
    case, opt, hess, spec, parameters, layout, lower, upper, settings
) -> tuple[dict, dict]:
    """The free set, the IFT derivatives and their predicted active set at one optimum.
    **Returns:** `(case summary, the IFT arrays)`."""
    n, labels = layout.n_sections, _labels(layout)
    z = np.asarray(spec["z"])
    gamma = np.asarray(opt.gamma)
    g = np.asarray(hess["g"])
    sets = free_set(z, g, n, lower, upper)
    if sets["free"] != spec["free"]:
        settings.failures.append(
            f"sensitivity: case {case}: free set by gradient {sets['free']} differs from the bounds' {spec['free']}"
        )
    if not sets["margin"] > MARGIN:
        settings.failures.append(
            f"sensitivity: case {case}: strict complementarity fails (smallest outward gradient {sets['margin']:.3g})"
        )
    free, active = spec["free"], sets["active"]
    ift = implicit_derivatives(hess["h_zf"], hess["m_zs"], free, active)
    dz = ift["dz_ds"]  # (n_design, n_p): p dz/dp
    per_param = {}
    for k, p in enumerate(parameters):
        p0 = float(spec["scenario"][p])
        # p dgamma/dp: areas dz/ds; gains G dlogG/ds.
        p_dgamma = np.where(np.arange(len(z)) < n, dz[:, k], gamma * dz[:, k])
        entry = {
            "p0": p0,
            "unit": UNITS[p],
            "dgamma_dp": (p_dgamma / p0)[free].tolist(),
            "normalized": (p_dgamma / gamma)[free].tolist(),
        }
        # The active set at p (1 +- h) as the IFT predicts it, to first order: the active
        # areas' outward gradient stays positive, the free areas stay inside the box.
        if active:
            predicted = np.asarray(sets["outward"]) - STEP * np.abs(ift["dg_active_ds"][:, k])
            entry["predicted_min_outward_gradient"] = float(np.min(predicted))
        xi_f = [i for i in free if i < n]
        entry["predicted_free_areas_inside"] = bool(
            all(
                lower < z[i] - STEP * abs(dz[i, k]) and z[i] + STEP * abs(dz[i, k]) < upper
                for i in xi_f
            )
        )
        per_param[p] = entry
    summary = {
        "J": opt.final["Jf"],
        "gamma": gamma.tolist(),
        "iterations": opt.final["iterations"],
        "pg_norm": opt.final["pg_norm"],
        "reason": opt.final["reason"],
        "free": [labels[i] for i in free],
        "active": [labels[i] for i in active],
        "complementarity_margin": sets["margin"],
        "h_ff": ift["h_ff"].tolist(),
        "h_ff_eigenvalues": ift["h_ff_eigenvalues"].tolist(),
        "h_ff_condition": ift["h_ff_condition"],
        "h_symmetry": ift["h_symmetry"],
        "newton_step_inf": float(np.max(np.abs(np.linalg.solve(ift["h_ff"], g[free])))),
        "hessian_compile_s": hess["compile_s"],
        "hessian_run_s": hess["run_s"],
        "parameters": per_param,
    }
    return summary, {**ift, "active": active, "free": free}


def _check(summary, ift, spec, p, reopts, case, step, layout, lower, upper) -> dict | None:
    """The IFT derivative against the central difference of the optima at p (1 +- step),
    per free variable; the one-sided differences (their spread is the curvature of
    gamma*(p), the central difference's error is about its square); the active sets."""
    plus, minus = (
        reopts.get(_reopt_key(case, p, "plus", step)),
        reopts.get(_reopt_key(case, p, "minus", step)),
    )
    if plus is None or minus is None:
        return None
    n, labels = layout.n_sections, _labels(layout)
    free, active = ift["free"], ift["active"]
    p0 = float(spec["scenario"][p])
    gamma = np.asarray(summary["gamma"])
    entry = summary["parameters"][p]
    gp, gm = np.asarray(plus.gamma), np.asarray(minus.gamma)
    fd = ((gp - gm) / (2 * step * p0))[free]
    forward, backward = ((gp - gamma) / (step * p0))[free], ((gamma - gm) / (step * p0))[free]
    # Resolution: each re-optimized optimum is off by about |H_FF^-1| pg in z.
    dz_res = ift["h_ff_inv_abs_rows"] * (plus.final["pg_norm"] + minus.final["pg_norm"])
    floor = np.where(np.asarray(free) < n, dz_res, gamma[free] * dz_res) / (2 * step * p0)
    rows = compare(entry["dgamma_dp"], fd, floor)
    for row, i, fw, bw in zip(rows, free, forward, backward):
        row.update(variable=labels[i], forward=float(fw), backward=float(bw))
    sets = {}
    for sign, result in (("plus", plus), ("minus", minus)):
        xi = result.final["xi"]
        act = [i for i in range(n) if xi[i] <= lower + BOUND_TOL or xi[i] >= upper - BOUND_TOL]
        sets[sign] = {
            "active": act,
            "same": act == active,
            **{k: result.final[k] for k in ("pg_norm", "reason", "iterations")},
        }
    compared = [r for r in rows if r["verdict"] in ("agree", "DISAGREE")]
    scale = np.maximum(np.abs(entry["dgamma_dp"]), np.abs(fd))
    resolved = scale >= floor
    return {
        "step": step,
        "rows": rows,
        "active_sets": sets,
        "max_rel_diff": max((r["rel_diff"] for r in compared), default=None),
        "n_agree": sum(r["verdict"] == "agree" for r in rows),
        "n_disagree": sum(r["verdict"] == "DISAGREE" for r in rows),
        "n_within_resolution": sum(r["verdict"] == "within resolution" for r in rows),
        "n_below_resolution": sum(r["verdict"] == "below resolution" for r in rows),
        # |forward - backward| / (2 |central|): how far gamma*(p) bends over +- step.
        "curvature": float(np.max((np.abs(forward - backward) / (2 * scale))[resolved]))
        if resolved.any()
        else None,
    }


def _verdict(entry: dict) -> str:
    """One word for a parameter: "agree" (every resolved component within AGREEMENT),
    "agree at 0.1 %" (the 1 % difference is off by the curvature of gamma*(p), the 0.1 %
    one agrees), "unresolved" (no component resolved), "DISAGREE"."""
    check, small = entry["check"], entry.get("check_small")
    if check is None:
        return "re-optimization failed"
    unresolved = len(check["rows"]) - check["n_agree"] - check["n_disagree"]
    tail = f" ({unresolved} unresolved)" if unresolved else ""
    if check["n_disagree"] == 0:
        return ("agree" + tail) if check["n_agree"] else "unresolved"
    if small is not None and small["n_disagree"] == 0 and small["n_agree"]:
        return f"agree at {100 * small['step']:g} % (curved at {100 * check['step']:g} %)"
    return "DISAGREE"


def _ranking(case: dict) -> list[tuple[str, float, str]]:
    """Parameters by their largest normalized sensitivity over the free variables."""
    out = []
    for p, entry in case["parameters"].items():
        values = np.abs(entry["normalized"])
        i = int(np.argmax(values))
        out.append((p, float(values[i]), case["free"][i]))
    return sorted(out, key=lambda t: -t[1])


def _summary(check: dict | None, agreement: float) -> str:
    if check is None:
        return "re-optimization failed"
    parts = []
    n = len(check["rows"])
    resolved = check["n_agree"] + check["n_disagree"]
    if resolved:
        parts.append(
            f"{check['n_agree']}/{resolved} within {100 * agreement:.0f} % (max {100 * check['max_rel_diff']:.2g} %)"
        )
    if check["n_within_resolution"]:
        parts.append(f"{check['n_within_resolution']}/{n} differ within the optima's resolution")
    if check["n_below_resolution"]:
        parts.append(f"{check['n_below_resolution']}/{n} below resolution")
    if check["curvature"] is not None:
        parts.append(f"curvature {check['curvature']:.2g}")
    if not all(a["same"] for a in check["active_sets"].values()):
        parts.append("ACTIVE SET CHANGES")
    return "; ".join(parts)


def _markdown(data: dict) -> str:
    lines = ["### Sensitivity of the optimal design", ""]
    if data["overrides"]:
        changed = ", ".join(f"{k} = {v}" for k, v in data["overrides"].items())
        lines += [f"(plan {data['mode']}: the base spacecraft with {changed})", ""]
    step, small = 100 * data["step"], 100 * data["small_step"]
    lines += [
        f"d gamma*/dp at the CU optima by the implicit function theorem on the stationarity of the free "
        f"variables (areas strictly inside the box, all four log-gains) with J's exact Hessian "
        f"(`jax.jacfwd(jax.grad(J))`, forward over the discrete adjoint), checked against re-optimizing at "
        f"p (1 +- {step:g} %), warm-started from the optimum (gtol {data['reopt_gtol']:g}; the optima "
        f"{data['gtol']:g}): central difference (gamma+ - gamma-) / (2 h p), relative difference to "
        f"max(|IFT|, |FD|) per free variable, {100 * data['agreement']:.0f} % allowed. Where a 1 % "
        f"difference disagrees, the re-optimization is repeated at p (1 +- {small:g} %): if that agrees, "
        f'gamma*(p) bends over +- 1 % ("curvature" = |forward - backward difference| / (2 |central|)) '
        f'and the derivative is right. "Below resolution": the value is smaller than what the optima\'s '
        f'resolution (|H_FF^-1| x their projected-gradient norms) lets a difference see; "within '
        f'resolution": IFT and difference differ by more than {100 * data["agreement"]:.0f} % but by less '
        f"than that. Base spacecraft: {data['scenario_source']}. Normalized sensitivities "
        f"(p / gamma) d gamma/dp: the % change of gamma per % of p.",
        "",
    ]
    if data["skipped_parameters"]:
        lines += [
            f"Skipped (zero in the base scenario): {', '.join(data['skipped_parameters'])}.",
            "",
        ]
    for c, case in data["cases"].items():
        lines += [
            f"**Case {c}** (a = {CASES[c]} per kg): J = {case['J']:.6g}, {case['iterations']} iterations, "
            f"projected-gradient norm {case['pg_norm']:.2g} ({case['reason']}); free: {', '.join(case['free'])} "
            f"(active: {len(case['active'])} areas on their bounds, smallest outward gradient "
            f"{case['complementarity_margin']:.3g}: strict complementarity); H_FF eigenvalues "
            f"{', '.join(f'{e:.3g}' for e in case['h_ff_eigenvalues'])} (condition {case['h_ff_condition']:.3g}, "
            f"asymmetry {case['h_symmetry']:.1g}); the optimum is within a Newton step of "
            f"{case['newton_step_inf']:.2g} in z of stationarity. Derivative task: compile "
            f"{case['hessian_compile_s']:.0f} s, run {case['hessian_run_s']:.0f} s.",
            "",
            "| p | p0 | "
            + " | ".join(f"(p/{v}) d{v}/dp" for v in case["free"])
            + f" | check at {step:g} % | verdict |",
            "|---|---|" + "---|" * len(case["free"]) + "---|---|",
        ]
        for p, entry in case["parameters"].items():
            verdict = entry["verdict"]
            if entry.get("check_small") is not None:
                verdict += f" ({small:g} %: {_summary(entry['check_small'], data['agreement'])})"
            lines.append(
                f"| {p} | {entry['p0']:.4g} {entry['unit']} | "
                + " | ".join(f"{v:+.3g}" for v in entry["normalized"])
                + f" | {_summary(entry['check'], data['agreement'])} | {verdict} |"
            )
        lines.append("")
        ranking = _ranking(case)
        lines += [
            "Most sensitive to: "
            + ", ".join(f"{p} ({s:.3g}, {v})" for p, s, v in ranking)
            + " (largest |normalized sensitivity| over the free variables, and that variable).",
            "",
            "Physical derivatives d gamma/dp (xi per unit of p; gains in their units per unit of p):",
            "",
            "| p | " + " | ".join(f"d{v}/dp" for v in case["free"]) + " |",
            "|---|" + "---|" * len(case["free"]),
        ]
        for p, entry in case["parameters"].items():
            lines.append(
                f"| {p} ({entry['unit']}) | "
                + " | ".join(f"{v:.4g}" for v in entry["dgamma_dp"])
                + " |"
            )
        lines += [
            "",
            "IFT against re-optimization per derivative (physical units; forward and backward one-sided "
            "differences beside the central one):",
            "",
            "| p | h | variable | IFT | central | forward | backward | rel. diff | verdict |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for p, entry in case["parameters"].items():
            for check in (entry["check"], entry.get("check_small")):
                if check is None:
                    continue
                for r in check["rows"]:
                    note = f" (resolution {r['floor']:.2g})" if "resolution" in r["verdict"] else ""
                    lines.append(
                        f"| {p} | {100 * check['step']:g} % | {r['variable']} | {r['ift']:.5g} | {r['fd']:.5g} | "
                        f"{r['forward']:.5g} | {r['backward']:.5g} | {r['rel_diff']:.2g} | {r['verdict']}{note} |"
                    )
        lines.append("")
    if data["failures"]:
        lines += ["Failures:", ""] + [f"- {f}" for f in data["failures"]] + [""]
    if data["cases"]:
        lines += [
            f"![Normalized sensitivities, IFT and re-optimization]({NAME}_normalized.png)",
            "",
        ]
    lines += [f"Study wall time {data['elapsed_s']:.0f} s.", ""]
    return "\n".join(lines)


def _figure(data: dict, settings: StudySettings) -> Path:
    import matplotlib.pyplot as plt

    cases = data["cases"]
    fig, axes = plt.subplots(1, len(cases), figsize=(6.5 * len(cases), 4.2), squeeze=False)
    for ax, (c, case) in zip(axes[0], cases.items()):
        params = list(case["parameters"])
        nv = len(case["free"])
        width = 0.8 / nv
        x = np.arange(len(params))
        for j, v in enumerate(case["free"]):
            values = [case["parameters"][p]["normalized"][j] for p in params]
            ax.bar(x + (j - (nv - 1) / 2) * width, values, width, label=v)
            for i, p in enumerate(params):
                entry = case["parameters"][p]
                check = entry.get("check_small") or entry["check"]
                if check is None:
                    continue
                r = check["rows"][j]
                # The re-optimization's value, normalized like the bar.
                scale = values[i] / r["ift"] if r["ift"] != 0 else 0.0
                ax.plot(x[i] + (j - (nv - 1) / 2) * width, r["fd"] * scale, "k_", markersize=8)
        ax.set_yscale("symlog", linthresh=1e-5)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xticks(x, params, rotation=20)
        ax.set_title(f"case {c}: (p/gamma) d gamma*/dp")
        ax.set_ylabel("bars: IFT; black: re-optimization")
        ax.legend(fontsize=8, ncol=2)
    return save_figure(fig, settings, f"{NAME}_normalized.png")
