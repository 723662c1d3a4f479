"""Study `robust`: cases 1 (CU) and 10 (CU with the mass term) optimized for the nominal
spacecraft, for the mean of J over sampled spacecraft and for mean + 2 standard
deviations, then all three designs flown on fresh samples (Dask tasks): the distribution
of J, its 95th percentile and how often the peak tip deflection exceeds a bound.

The uncertainty is `csid_jax.paper_uncertainty()` (E 5 %, density 3 %, hub inertia 10 %,
orbit +-50 km, slew time 2 %), or the `[uncertain]` table of a `--scenario` file. The
optimization samples are fixed scrambled Sobol points (common random numbers); the
evaluation draws independent Monte Carlo samples of another seed. The sample size is
checked: the robust optima of case 1 with N and with 2N samples, flown on the fresh
samples, must give the same statistic within `Plan.agreement` of the robust gain.

    python -m experiments.studies robust [--quick] [--scenario FILE]
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from distributed import Client

import csid_jax as cj

from ..cases import RunOptions, case_run
from ..paper import PAPER_MAX_STEPS
from ._common import StudySettings, areas_figure, compute, optimize, save_figure, write_outputs

NAME = "robust"
OBJECTIVES = {
    "nominal": None,
    "mean": {"kind": "mean"},
    "mean-2std": {"kind": "mean_std", "k": 2.0},  # mean + 2 std
}
TITLES = {"nominal": "nominal", "mean": "mean", "mean-2std": "mean + 2 std"}
# The peak tip deflection's bound: this factor times the nominal optimum's own peak on
# the nominal spacecraft (a 20 % margin over what the nominal design was sized to).
BOUND_MARGIN = 1.2


@dataclasses.dataclass(frozen=True)
class Plan:
    """`cases` (paper case ids), `n_samples` N of the optimizations (2N for the check on
    `check_case`), `n_fresh` evaluation samples in tasks of `batch`, the optimizer's
    `gtol` and `max_iter`, `points` per trajectory for the peaks, and the `agreement`:
    the N and 2N optima's statistics on the fresh samples must differ by less than this
    fraction of what the 2N design gains over the nominal one on that statistic."""

    name: str
    cases: tuple[str, ...] = ("1", "10")
    n_samples: int = 16
    check_case: str = "1"
    n_fresh: int = 1000
    batch: int = 125
    gtol: float = 1e-3
    max_iter: int = 100
    points: int = 181
    seed: int = 0
    fresh_seed: int = 20261220
    agreement: float = 0.25


PLANS = {
    "full": Plan("full"),
    "quick": Plan("quick", cases=("1",), n_samples=4, n_fresh=16, batch=8, max_iter=3, points=61),
}


# How the samples are drawn: fixed Sobol points for the optimizations, independent Monte
# Carlo draws for the fresh evaluation.
OPTIMIZATION_SAMPLING, FRESH_SAMPLING = "sobol", "random"


def _uncertainty(settings: StudySettings) -> cj.Uncertainty:
    if settings.scenario_path is None:
        return cj.paper_uncertainty()
    return cj.load_uncertainty(settings.scenario_path, default=cj.paper_uncertainty())


def _options(settings: StudySettings, plan: Plan, start_gains=None) -> RunOptions:
    """The cases' settings: the sweep's step limit on the paper's spacecraft (every
    sample's solve keeps its accepted steps for the adjoint, a buffer of max_steps per
    sample under vmap), a `--scenario` file's own otherwise."""
    overrides = {} if settings.scenario_path is not None else {"max_steps": PAPER_MAX_STEPS}
    return RunOptions(
        max_iter=plan.max_iter,
        gtol=plan.gtol,
        scenario=cj.scenario_to_mapping(settings.scenario),
        overrides=overrides,
        start_gains=start_gains,
    )


def _sizes(plan: Plan, case: str) -> list[int]:
    """The sample sizes N of a case's robust runs (and 2N for the check case)."""
    return [plan.n_samples] + ([2 * plan.n_samples] if case == plan.check_case else [])


def check(settings: StudySettings, plan: Plan) -> None:
    """Draw every sample of a `--scenario` file's uncertainty that the study will fly (the
    optimizations' and the fresh ones, on each case's scenario), as the tasks will: a
    sample that is no valid scenario (a Poisson ratio above 0.5, t_final < slew_time) is
    refused now, naming the file, the field and its value. **Raises** `ValueError`."""
    if settings.scenario_path is None:
        return  # the paper's: its samples are flown in the documented runs
    paper = cj.paper_uncertainty()
    uncertainty = cj.load_uncertainty(settings.scenario_path, default=paper)
    table = (
        "[uncertain]"
        if uncertainty is not paper
        else "the paper's uncertainty (it has no [uncertain] table)"
    )
    options = _options(settings, plan)
    try:
        for case in plan.cases:
            scenario = cj.scenario_from_mapping(
                case_run(case, options).scenario, f"robust case {case}"
            )
            for n in _sizes(plan, case):
                uncertainty.sample(scenario, n, method=OPTIMIZATION_SAMPLING, seed=plan.seed)
            uncertainty.sample(scenario, plan.n_fresh, method=FRESH_SAMPLING, seed=plan.fresh_seed)
    except ValueError as error:
        raise ValueError(f"Scenario file {settings.scenario_path}: {table}: {error}") from None


def fresh_flights(spec: dict) -> dict:
    """The task of one batch of the evaluation: design `spec["gamma"]` on samples
    `start:stop` of `n` Monte Carlo draws (seed `seed`) of `spec["uncertainty"]` about
    `spec["scenario"]`. **Returns:** `J` and the peak tip deflection `peak` (m) per
    sample (None where a solve failed)."""
    import equinox as eqx
    import jax.numpy as jnp

    scenario = cj.scenario_from_mapping(spec["scenario"], "robust evaluation")
    uncertainty = cj.uncertainty_from_mapping(spec["uncertainty"], "robust evaluation")
    samples = uncertainty.sample(scenario, spec["n"], method=FRESH_SAMPLING, seed=spec["seed"])
    batch = cj.ScenarioSamples(
        samples.values[spec["start"] : spec["stop"]], samples.names, FRESH_SAMPLING, spec["seed"]
    )
    gamma = jnp.asarray(spec["gamma"], dtype=jnp.float64)
    values, _ = eqx.filter_jit(cj.sampled_costs)(gamma, scenario, batch)
    peaks = eqx.filter_jit(cj.sampled_peaks)(
        gamma, scenario, batch, "tip_deflection", spec["points"]
    )

    def plain(x):
        return [float(v) if math.isfinite(v) else None for v in np.asarray(x)]

    return {"J": plain(values), "peak": plain(peaks)}


def nominal_flight(spec: dict) -> dict:
    """The task of one nominal flight: J and the peak tip deflection (m)."""
    import jax.numpy as jnp

    scenario = cj.scenario_from_mapping(spec["scenario"], "robust nominal flight")
    gamma = jnp.asarray(spec["gamma"], dtype=jnp.float64)
    tr = cj.simulate(gamma, scenario, jnp.linspace(0.0, 1.0, spec["points"]) * scenario.t_final)
    tip = np.reshape(
        np.asarray(tr.tip_deflection), (spec["points"], -1)
    )  # (v, w) in 3-D: its length
    return {
        "J": float(cj.performance_index(gamma, scenario)),
        "peak": float(np.max(np.linalg.norm(tip, axis=1))),
    }


def _robust(uncertainty: cj.Uncertainty, statistic: dict | None, n: int, seed: int) -> dict | None:
    if statistic is None:
        return None
    return {
        "uncertainty": uncertainty.to_mapping(),
        "n_samples": n,
        "method": OPTIMIZATION_SAMPLING,
        "seed": seed,
        "statistic": statistic,
    }


def _stats(values: list, peaks: list, bound: float) -> dict:
    J = np.array([np.nan if v is None else v for v in values])
    peak = np.array([np.nan if v is None else v for v in peaks])
    ok = np.isfinite(J) & np.isfinite(
        peak
    )  # a failed flight counts in `failed`, not as within the bound
    j = J[ok]
    rate = float(np.mean(peak[ok] > bound))
    return {
        "n": int(J.size),
        "failed": int(np.sum(~ok)),
        "J_mean": float(np.mean(j)),
        "J_std": float(np.std(j, ddof=1)),
        "J_mean_plus_2std": float(np.mean(j) + 2 * np.std(j, ddof=1)),
        "J_p95": float(np.percentile(j, 95)),
        "J_cvar95": float(cj.CVaR(0.95)(j)),
        "J_max": float(np.max(j)),
        "peak_mean": float(np.mean(peak[ok])),
        "exceedance_rate": rate,
        "exceedance_ci95": _wilson(int(np.sum(peak[ok] > bound)), int(j.size)),
    }


def _wilson(k: int, n: int, z: float = 1.959964) -> list[float]:
    """The Wilson score 95 % interval of a rate of k in n (sound at a few events, and at 0)."""
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / (1 + z**2 / n)
    return [max(0.0, centre - half), min(1.0, centre + half)]


def run(client: Client, settings: StudySettings, plan: Plan) -> list[Path]:
    start = time.perf_counter()
    uncertainty = _uncertainty(settings)
    # Your own spacecraft starts from its starting gains, as the sweep's --scenario does.
    gains = (
        None
        if settings.scenario_path is None
        else tuple(float(g) for g in cj.starting_gains(settings.scenario))
    )
    options = _options(settings, plan, gains)
    runs, what = [], {}
    for case in plan.cases:
        template = case_run(case, options)
        for name, statistic in OBJECTIVES.items():
            for n in _sizes(plan, case) if statistic is not None else [0]:
                key = f"case{case}-{name}" + (f"-N{n}" if statistic is not None else "")
                robust = _robust(uncertainty, statistic, n, plan.seed)
                labels = {**template.labels, "objective": name, "n_samples": n}
                runs.append(dataclasses.replace(template, key=key, robust=robust, labels=labels))
                what[key] = (case, name, n)
    results = optimize(client, settings, runs, f"{NAME}: optimization")
    designs = {key: r for key, r in results.items()}

    # Every design on the nominal spacecraft (J, peak), then on the fresh samples.
    scenarios = {r.key: r.scenario for r in runs}
    nominal_specs = [
        {
            "kind": "robust-nominal",
            "scenario": scenarios[k],
            "gamma": d.gamma,
            "points": plan.points,
        }
        for k, d in designs.items()
    ]
    nominal = dict(zip(designs, compute(client, settings, nominal_flight, nominal_specs)))
    fresh_specs = {
        k: [
            {
                "kind": "robust-fresh",
                "scenario": scenarios[k],
                "gamma": d.gamma,
                "uncertainty": uncertainty.to_mapping(),
                "n": plan.n_fresh,
                "seed": plan.fresh_seed,
                "start": i,
                "stop": min(i + plan.batch, plan.n_fresh),
                "points": plan.points,
            }
            for i in range(0, plan.n_fresh, plan.batch)
        ]
        for k, d in designs.items()
    }
    flat = [s for specs in fresh_specs.values() for s in specs]
    flown = iter(compute(client, settings, fresh_flights, flat))
    fresh = {}
    for k, specs in fresh_specs.items():
        parts = [next(flown) for _ in specs]
        fresh[k] = {
            "J": [v for p in parts for v in p["J"]],
            "peak": [v for p in parts for v in p["peak"]],
        }

    cases = {}
    for case in plan.cases:
        nominal_key = f"case{case}-nominal"
        if nominal_key not in designs:
            settings.failures.append(f"{NAME}: case {case}'s nominal optimum is missing")
            continue
        bound = BOUND_MARGIN * nominal[nominal_key]["peak"]
        entries = {}
        for key, (c, name, n) in what.items():
            if c != case or key not in designs:
                continue
            final = designs[key].final
            entries[key] = {
                "objective": TITLES[name],
                "n_samples": n,
                "xi": final["xi"],
                "gains": final["gains"],
                "beam_mass": final["beam_mass"],
                "Jf_objective": final["Jf"],
                "iterations": final["iterations"],
                "reason": final["reason"],
                "J_nominal": nominal[key]["J"],
                "peak_nominal": nominal[key]["peak"],
                "fresh": _stats(fresh[key]["J"], fresh[key]["peak"], bound),
            }
            failed = entries[key]["fresh"]["failed"]
            if failed:
                settings.failures.append(
                    f"{NAME}: {key}: {failed} of {plan.n_fresh} fresh samples failed"
                )
        base_entry = entries[nominal_key]
        for entry in entries.values():
            entry["price_nominal_J"] = entry["J_nominal"] - base_entry["J_nominal"]
            entry["gain_p95"] = base_entry["fresh"]["J_p95"] - entry["fresh"]["J_p95"]
            entry["gain_mean"] = base_entry["fresh"]["J_mean"] - entry["fresh"]["J_mean"]
        independent = np.array_equal(uncertainty.correlation, np.eye(len(uncertainty.names)))
        fields = uncertainty.sample(
            cj.scenario_from_mapping(scenarios[nominal_key]),
            plan.n_fresh,
            method=FRESH_SAMPLING,
            seed=plan.fresh_seed,
        )
        cases[case] = {
            "bound_m": bound,
            "designs": entries,
            # The shares of a linear fit add up for independent fields only.
            "variance_shares": _variance_shares(
                np.asarray(fields.values), fresh[nominal_key]["J"], fields.names
            )
            if independent
            else None,
        }
    check = _sample_size_check(plan, cases)
    data = {
        "study": NAME,
        "mode": plan.name,
        "scenario_source": settings.scenario_source,
        "uncertainty": uncertainty.to_mapping(),
        "plan": dataclasses.asdict(plan),
        "bound_margin": BOUND_MARGIN,
        "cases": cases,
        "sample_size_check": check,
        "fresh_J": {k: v["J"] for k, v in fresh.items()},
        "wall_s": time.perf_counter() - start,
        "failures": list(settings.failures),
    }
    figures = _figures(settings, data)
    return write_outputs(settings, NAME, data, _markdown(data, figures)) + figures


def _variance_shares(values: np.ndarray, J: list, names: tuple[str, ...]) -> dict:
    """Where J's spread comes from: the linear fit of J on the sampled fields (standardized
    regression coefficients; the fields are independent), each field's share of J's
    variance, beta_j^2 var(x_j) / var(J), and the fit's R^2."""
    y = np.array([np.nan if v is None else v for v in J])
    ok = np.isfinite(y)
    spread = values[ok].std(axis=0) > 0  # a field of zero spread explains nothing
    names = tuple(n for n, keep in zip(names, spread) if keep)
    values = values[:, spread]
    x = (values[ok] - values[ok].mean(axis=0)) / values[ok].std(axis=0)
    design = np.column_stack([np.ones(ok.sum()), x])
    beta, *_ = np.linalg.lstsq(design, y[ok], rcond=None)
    residual = y[ok] - design @ beta
    var = np.var(y[ok])
    shares = {name: float(b**2 / var) for name, b in zip(names, beta[1:])}
    return {"shares": shares, "r2": float(1 - np.var(residual) / var)}


def _sample_size_check(plan: Plan, cases: dict) -> dict:
    """The N and 2N optima of `plan.check_case` on the fresh samples: their statistic's
    difference against `plan.agreement` times the 2N optimum's gain over the nominal
    optimum, and their largest area difference."""
    entries = cases.get(plan.check_case, {}).get("designs", {})
    out = {}
    for name, statistic in OBJECTIVES.items():
        if statistic is None:
            continue
        a = entries.get(f"case{plan.check_case}-{name}-N{plan.n_samples}")
        b = entries.get(f"case{plan.check_case}-{name}-N{2 * plan.n_samples}")
        if a is None or b is None:
            continue
        stat = "J_mean" if name == "mean" else "J_mean_plus_2std"
        nominal = entries[f"case{plan.check_case}-nominal"]["fresh"][stat]
        diff = abs(a["fresh"][stat] - b["fresh"][stat])
        gain = nominal - b["fresh"][stat]
        out[name] = {
            "statistic": stat,
            "N": a["fresh"][stat],
            "2N": b["fresh"][stat],
            "nominal": nominal,
            "rel_diff": diff / abs(b["fresh"][stat]),
            "diff_over_gain": diff / abs(gain) if gain != 0 else math.inf,
            "max_dxi": float(np.max(np.abs(np.subtract(a["xi"], b["xi"])))),
            "agree": bool(diff < plan.agreement * abs(gain)),
        }
    return out


def _figures(settings: StudySettings, data: dict) -> list[Path]:
    import matplotlib.pyplot as plt

    paths = []
    for case, entry in data["cases"].items():
        main = {
            k: e
            for k, e in entry["designs"].items()
            if e["n_samples"] in (0, data["plan"]["n_samples"])
        }
        fig, ax = plt.subplots(figsize=(6, 3.6))
        values = [np.array([v for v in data["fresh_J"][k] if v is not None]) for k in main]
        bins = np.histogram_bin_edges(np.concatenate(values), bins=40)
        for (k, e), v in zip(main.items(), values):
            ax.hist(
                v,
                bins=bins,
                histtype="step",
                lw=1.5,
                label=f"{e['objective']} (p95 {e['fresh']['J_p95']:.3g})",
            )
        ax.set_xlabel("J on a sampled spacecraft")
        ax.set_ylabel("samples")
        ax.set_title(f"case {case}: {data['plan']['n_fresh']} fresh samples")
        ax.legend()
        ax.grid(alpha=0.3)
        paths.append(save_figure(fig, settings, f"{NAME}_hist_case{case}.png"))
        designs = {e["objective"]: e["xi"] for e in main.values()}
        paths.append(
            areas_figure(
                settings, designs, f"{NAME}_areas_case{case}.png", f"case {case}: the designs"
            )
        )
    return paths


def _markdown(data: dict, figures: list[Path]) -> str:
    plan = data["plan"]
    names = ", ".join(
        f"{k} ({u['distribution']}, {u['spread']:g}{' relative' if u['relative'] else ''})"
        for k, u in data["uncertainty"].items()
        if k != "correlation"
    )
    lines = [
        f"### Robust design: the spacecraft as it may be built ({data['mode']} run)",
        "",
        f"Uncertain: {names}. Each optimization averages over N = {plan['n_samples']} fixed Sobol samples "
        f"(gauss-newton, gtol {plan['gtol']:g}, at most {plan['max_iter']} iterations); every design is then "
        f"flown on {plan['n_fresh']} fresh Monte Carlo samples (seed {plan['fresh_seed']}). The peak-deflection "
        f"bound is {data['bound_margin']:g} x the nominal optimum's own peak on the nominal spacecraft.",
        "",
    ]
    for case, entry in data["cases"].items():
        lines += [
            f"**Case {case}** (bound {100 * entry['bound_m']:.3g} cm):",
            "",
            "| design | N | J nominal | J mean | J std | J p95 | exceedance (95 % CI) | beam mass (kg) | price (nominal J) | gain (p95) | iterations |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for e in entry["designs"].values():
            f = e["fresh"]
            lines.append(
                f"| {e['objective']} | {e['n_samples'] or '-'} | {e['J_nominal']:.4f} | {f['J_mean']:.4f} | "
                f"{f['J_std']:.4f} | {f['J_p95']:.4f} | {100 * f['exceedance_rate']:.1f} % "
                f"({100 * f['exceedance_ci95'][0]:.1f}-{100 * f['exceedance_ci95'][1]:.1f}) | {e['beam_mass']:.3f} | "
                f"{e['price_nominal_J']:+.4f} | "
                f"{e['gain_p95']:+.4f} | {e['iterations']} |"
            )
        lines.append("")
        designs = entry["designs"]
        base = designs[f"case{case}-nominal"]
        for key, stat in (
            (f"case{case}-mean-N{plan['n_samples']}", "J_mean"),
            (f"case{case}-mean-2std-N{plan['n_samples']}", "J_mean_plus_2std"),
        ):
            if key not in designs:
                continue
            e = designs[key]
            own = base["fresh"][stat] - e["fresh"][stat]
            lines.append(
                f"- The {e['objective']} optimum pays {e['price_nominal_J']:+.4f} in nominal J "
                f"({100 * e['price_nominal_J'] / base['J_nominal']:+.3f} %) and lowers its own statistic "
                f"({stat} on the fresh samples) by {own:+.4f} ({100 * own / base['fresh'][stat]:+.3f} %); "
                f"its 95th percentile changes by {-e['gain_p95']:+.4f}, its exceedance rate from "
                f"{100 * base['fresh']['exceedance_rate']:.1f} % to {100 * e['fresh']['exceedance_rate']:.1f} %."
            )
        lines.append("")
        spread = entry["variance_shares"]
        if spread is not None:
            ranked = sorted(spread["shares"].items(), key=lambda kv: -kv[1])
            lines += [
                "Where the nominal optimum's spread of J comes from (a linear fit of J on the independent sampled "
                f"fields, R^2 = {spread['r2']:.3f}): "
                + ", ".join(f"{k} {100 * v:.1f} %" for k, v in ranked)
                + ".",
                "",
            ]
        lines += ["| design | xi (root .. tip) | G1, G2, G3, G4 |", "|---|---|---|"]
        for e in entry["designs"].values():
            xi = ", ".join(f"{v:.3f}" for v in e["xi"])
            gains = ", ".join(f"{v:.4g}" for v in e["gains"])
            lines.append(f"| {e['objective']} (N {e['n_samples'] or '-'}) | {xi} | {gains} |")
        lines.append("")
    for name, c in data["sample_size_check"].items():
        verdict = "agree" if c["agree"] else "DO NOT agree"
        lines.append(
            f"Sample size ({name}): the optima with N and 2N samples give {c['statistic']} = {c['N']:.5f} and "
            f"{c['2N']:.5f} on the fresh samples (the nominal optimum {c['nominal']:.5f}): they differ by "
            f"{c['diff_over_gain']:.2f} of the 2N optimum's gain over the nominal one (relative {c['rel_diff']:.1e}; "
            f"tolerance {plan['agreement']:g} of the gain: they {verdict}); areas within {c['max_dxi']:.3f}."
        )
    lines += [""] + [f"![{p.stem}]({p.name})" for p in figures]
    if data["failures"]:
        lines += ["", "Failures: " + "; ".join(data["failures"])]
    return "\n".join(lines) + "\n"
