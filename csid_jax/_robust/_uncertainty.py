"""Uncertain scenario parameters: a distribution for any scalar Scenario float, their
correlations, and the fixed samples a robust objective averages over."""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float
from scipy import stats
from scipy.stats import qmc

from .._model import model_names
from .._scenario._scenario import _FLOATS, EARTH_RADIUS, FIELD_UNITS, Scenario, _is_concrete
from .._scenario._scenario_file import read_toml

DISTRIBUTIONS = ("normal", "uniform", "lognormal")
SAMPLING = ("sobol", "lhs", "random")
# The rules of the scalar floats a distribution may vary, and the least value each allows.
_LOWER = {"positive": 0.0, "non-negative": 0.0, "finite": -math.inf, "poisson": -1.0}
# The widest lognormal spread (std of ln(value)) taken: at 2 the 1st and 99th percentiles
# of the factor exp(spread Z) are 1/105 and 105 times the median (see `Uncertain`).
_MAX_LOG_SPREAD = 2.0
_Z99 = float(stats.norm.ppf(0.99))  # 2.326


def _quantity(name: str, value: float) -> str:
    """`value` with `name`'s SI unit."""
    return f"{value:.6g} {FIELD_UNITS.get(name, '')}".rstrip()


def _exp_text(x: float) -> str:
    return f"{math.exp(x):.2g}" if abs(x) < 700 else f"e^{x:.4g}"  # exp overflows at 710


def _percent_hint(spread: float, limit: float) -> str:
    """The fraction meant, if `spread` reads as a percentage (50 for 0.5) within `limit`."""
    return (
        f" If {spread:g} % was meant, give spread={spread / 100:g}."
        if spread <= 100 * limit
        else ""
    )


def float_rules(scenario: Scenario | type[Scenario]) -> dict[str, str]:
    """Every scalar float of `scenario`'s class (or of the class itself): name -> its rule
    ("positive", ...)."""
    cls = scenario if isinstance(scenario, type) else type(scenario)
    floats, _ = cls.field_rules()
    return {name: rule for name, (_, rule) in floats.items() if rule in _LOWER}


@dataclasses.dataclass(frozen=True)
class Uncertain:
    """The distribution of one uncertain Scenario float, in the field's own SI units.

    - `distribution`: `"normal"` (mean `center`, standard deviation `spread` before any
      truncation),
      `"uniform"` (on `center +- spread`) or `"lognormal"` (median `center`; `spread` is
      the standard deviation of ln(value), dimensionless, about the relative spread).
    - `spread`: >= 0; with `relative`, a fraction of `center` (normal, uniform).
      0 is the nominal value itself.
    - `center`: the mean, midpoint or median; `None`: the scenario's own value.
    - `relative`: `spread` as a fraction of `center` (required for a lognormal, whose
      spread is relative by nature).
    - `truncate`: a normal cut at `center +- truncate * spread` (in standard deviations);
      a normal over a field that must stay positive needs it, or a lognormal.

    Spreads that make the samples meaningless are refused (by [`csid_jax.Uncertainty`][]),
    most often a percentage given as a fraction (50 for 50 %):

    - a lognormal `spread` above 2: its factor exp(spread Z) then puts the
      1st and 99th percentiles more than e^(2 * 2.326 * 2) ~ 1.1e4 apart (four decades)
      and the mean exp(spread^2 / 2) > 7.4 times the median: no tolerance on a quantity
      whose value is known, and a sample mean of J that a few extreme samples decide.
      Measured material and mass-property spreads are 0.01-0.3.
    - a `relative` normal or uniform `spread` above 1 (100 %): the value's sign is then
      unknown, and a fraction of the center no longer describes it; give such a spread in
      SI units (`relative=False`). A field that must stay positive is refused sooner, where
      its samples would reach 0 ([`csid_jax.Uncertainty.resolve`][]).

    `str()` is one line: the distribution, center and spread.
    """

    distribution: Literal["normal", "uniform", "lognormal"]
    spread: float
    center: float | None = None
    relative: bool = False
    truncate: float | None = None

    def describe(self, unit: str = "") -> str:
        """One line: the distribution, its center and spread (absolute ones in `unit`, the
        field's SI unit) and the truncation."""

        def amount(value):
            return f"{value:.6g} {unit}".rstrip()

        center = "the scenario's value" if self.center is None else amount(self.center)
        if self.distribution == "lognormal":
            return f"lognormal, median {center}, std of ln {self.spread:g} (about {100 * self.spread:.3g} %)"
        spread = (
            f"{100 * self.spread:.6g} % of the center" if self.relative else amount(self.spread)
        )
        if self.distribution == "uniform":
            return f"uniform, midpoint {center}, half-width {spread}"
        cut = "" if self.truncate is None else f", truncated at +-{self.truncate:g} std"
        return f"{self.distribution}, mean {center}, std {spread}{cut}"

    __str__ = describe

    def to_mapping(self) -> dict:
        """Plain values (a scenario file's `[uncertain.<field>]` table)."""
        out = {
            "distribution": self.distribution,
            "spread": float(self.spread),
            "relative": self.relative,
        }
        if self.center is not None:
            out["center"] = float(self.center)
        if self.truncate is not None:
            out["truncate"] = float(self.truncate)
        return out


def _number(where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"{where} must be a number, got {value!r}.")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{where} must be finite, got {value!r}.")
    return value


class Uncertainty:
    """Uncertain fields of a scenario, with optional correlations.

    **Arguments:**

    - `fields`: field name -> [`csid_jax.Uncertain`][], in a fixed order.
    - `correlation`: `(n, n)` correlation matrix over `fields` in that order (symmetric,
      unit diagonal, positive definite), imposed by a Gaussian copula: the marginals stay
      as declared. Default: independent.

    `resolve(scenario)` checks the fields against a scenario; `sample` draws fixed samples.
    Its `repr` and `str` are a summary: each field's distribution, center and spread in
    SI units, truncation and correlations. **Raises** `ValueError` naming the field for a
    spread that makes the samples meaningless (see [`csid_jax.Uncertain`][]).
    """

    def __init__(self, fields: Mapping[str, Uncertain], correlation=None):
        if not isinstance(fields, Mapping) or not fields:
            raise ValueError(
                "Uncertainty: fields must be a non-empty mapping of Scenario field names to cj.Uncertain."
            )
        for name, u in fields.items():
            if not isinstance(u, Uncertain):
                raise TypeError(
                    f"Uncertainty: {name} must be a cj.Uncertain, got {type(u).__name__}."
                )
            if u.distribution not in DISTRIBUTIONS:
                raise ValueError(
                    f"Uncertainty: {name}.distribution must be one of {DISTRIBUTIONS}, got {u.distribution!r}."
                )
            spread = _number(f"Uncertainty: {name}.spread", u.spread)
            if spread < 0:
                raise ValueError(
                    f"Uncertainty: {name}.spread (a standard deviation or half-width) must be >= 0, got {spread}."
                )
            if u.center is not None:
                _number(f"Uncertainty: {name}.center", u.center)
            if not isinstance(u.relative, bool):
                raise ValueError(
                    f"Uncertainty: {name}.relative must be True or False, got {u.relative!r}."
                )
            if u.distribution == "lognormal" and not u.relative:
                raise ValueError(
                    f"Uncertainty: {name} is lognormal, whose spread is the standard deviation of ln(value), "
                    "a relative spread: give relative=True."
                )
            if u.distribution == "lognormal" and spread > _MAX_LOG_SPREAD:
                low, high = _exp_text(-_Z99 * spread), _exp_text(_Z99 * spread)
                raise ValueError(
                    f"Uncertainty: {name} ~ lognormal with spread {spread:g} (the std of ln {name}) multiplies "
                    f"its median by {low} at the 1st percentile and by {high} at the 99th: a spread above "
                    f"{_MAX_LOG_SPREAD:g} puts them more than four decades apart: no tolerance."
                    f"{_percent_hint(spread, _MAX_LOG_SPREAD)}"
                )
            if u.relative and u.distribution != "lognormal" and spread > 1:
                raise ValueError(
                    f"Uncertainty: {name} has a relative spread of {spread:g}, {100 * spread:g} % of its center: "
                    "beyond 100 % its sign is unknown; give such a spread in SI units (relative=False)."
                    f"{_percent_hint(spread, 1.0)}"
                )
            if u.truncate is not None:
                if u.distribution != "normal":
                    raise ValueError(
                        f"Uncertainty: {name}.truncate applies to a normal distribution only."
                    )
                if not _number(f"Uncertainty: {name}.truncate", u.truncate) > 0:
                    raise ValueError(
                        f"Uncertainty: {name}.truncate (standard deviations) must be > 0, got {u.truncate}."
                    )
        self.fields = dict(fields)
        n = len(self.fields)
        if correlation is None:
            self.correlation = np.eye(n)
        else:
            c = np.asarray(correlation, dtype=np.float64)
            if c.shape != (n, n) or not np.all(np.isfinite(c)):
                raise ValueError(
                    f"Uncertainty: correlation must be a finite ({n}, {n}) matrix over {list(self.fields)}."
                )
            if not np.allclose(c, c.T) or not np.allclose(np.diag(c), 1.0) or np.any(np.abs(c) > 1):
                raise ValueError(
                    "Uncertainty: correlation must be symmetric with a unit diagonal and entries in [-1, 1]."
                )
            if np.min(np.linalg.eigvalsh(c)) <= 1e-12:
                raise ValueError("Uncertainty: correlation must be positive definite.")
            self.correlation = c

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.fields)

    def summary(self) -> str:
        """A few lines: each field's distribution, center and spread, and the correlations."""
        n, c = len(self.fields), self.correlation
        dependence = (
            "independent" if np.array_equal(c, np.eye(n)) else "correlated (Gaussian copula)"
        )
        pairs = [
            f"{a}-{b} {c[i, j]:g}"
            for i, a in enumerate(self.names)
            for j, b in enumerate(self.names)
            if i < j and c[i, j] != 0
        ]
        return "\n".join(
            [f"Uncertainty: {n} field{'s' * (n != 1)}, {dependence}"]
            + [
                f"  {name}: {u.describe(FIELD_UNITS.get(name, ''))}"
                for name, u in self.fields.items()
            ]
            + ([f"  correlation: {', '.join(pairs)}"] if pairs else [])
        )

    __repr__ = __str__ = summary

    def to_mapping(self) -> dict:
        """Plain values: `{field: table, ..., "correlation": rows}` (a scenario file's
        `[uncertain]` table); `uncertainty_from_mapping` reads it back."""
        out = {name: u.to_mapping() for name, u in self.fields.items()}
        if not np.array_equal(self.correlation, np.eye(len(self.fields))):
            out["correlation"] = self.correlation.tolist()
        return out

    def resolve(self, scenario: Scenario) -> dict[str, tuple[str, float, float, float | None]]:
        """Each field's `(distribution, center, spread, truncate)` in SI units for
        `scenario`. **Raises** `ValueError` naming the field: not a scalar float of the
        scenario, or a distribution that can give values the field does not allow (a
        negative density from an untruncated normal)."""
        rules = float_rules(scenario)
        out = {}
        for name, u in self.fields.items():
            if name not in rules:
                raise ValueError(
                    f"Uncertainty: {name!r} is not a scalar float of {type(scenario).__name__} "
                    f"(one of {', '.join(rules)})."
                )
            center = float(getattr(scenario, name)) if u.center is None else float(u.center)
            if u.relative and u.distribution != "lognormal" and center == 0 and u.spread > 0:
                raise ValueError(
                    f"Uncertainty: {name} has a relative spread about a center of 0: give it in SI units."
                )
            spread = float(u.spread) * (
                abs(center) if u.relative and u.distribution != "lognormal" else 1.0
            )
            lower = _LOWER[rules[name]]
            if name == "orbit_radius" and float(scenario.mu) == _FLOATS["mu"][0]:
                lower = EARTH_RADIUS  # the Earth's mu, as Scenario checks: an orbit inside it is meaningless
            if u.distribution == "normal":
                low = (
                    center - spread * (math.inf if u.truncate is None else u.truncate)
                    if spread > 0
                    else center
                )
            elif u.distribution == "uniform":
                low = center - spread
            else:
                if not center > 0:
                    raise ValueError(
                        f"Uncertainty: {name} is lognormal, so its median (center) must be > 0, got {center}."
                    )
                low = math.ulp(0.0)  # a lognormal lies in (0, inf)
            allowed = (
                lower == -math.inf
                or low > lower
                or (rules[name] == "non-negative" and low >= lower)
            )
            if not allowed:
                fix = (
                    " without truncation: give truncate, or a lognormal"
                    if u.distribution == "normal" and u.truncate is None
                    else ""
                )
                raise ValueError(
                    f"Uncertainty: {name} ~ {u.distribution}(center {center:g}, spread {spread:g}) can give "
                    f"{name} = {low:g}, below the least it allows ({lower:g}, {rules[name]}){fix}."
                )
            out[name] = (u.distribution, center, spread, u.truncate)
        return out

    def sample(
        self, scenario: Scenario, n: int, *, method: str = "sobol", seed: int = 0
    ) -> ScenarioSamples:
        """`n` fixed samples of the uncertain fields of `scenario` (common random numbers:
        the same `seed` gives the same samples).

        `method`: `"sobol"` (scrambled Sobol points, `scipy.stats.qmc.Sobol`; best with
        `n` a power of 2), `"lhs"` (Latin hypercube) or `"random"` (independent draws).
        Uniform points are mapped to the marginals through a Gaussian copula with
        `correlation`."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"Uncertainty.sample: n must be an int >= 1, got {n!r}.")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"Uncertainty.sample: seed must be an int >= 0, got {seed!r}.")
        if method not in SAMPLING:
            raise ValueError(
                f"Uncertainty.sample: method must be one of {SAMPLING}, got {method!r}."
            )
        resolved = self.resolve(scenario)
        d = len(resolved)
        if method == "sobol":
            with warnings.catch_warnings():  # balance is best at 2^m points; others are still valid
                warnings.filterwarnings("ignore", message=".*balance properties.*")
                u = qmc.Sobol(d, scramble=True, seed=seed).random(int(n))
        elif method == "lhs":
            u = qmc.LatinHypercube(d, seed=seed).random(int(n))
        else:
            u = np.random.default_rng(seed).random((int(n), d))
        u = np.clip(u, 1e-12, 1 - 1e-12)
        if not np.array_equal(self.correlation, np.eye(d)):
            normal = stats.norm.ppf(u) @ np.linalg.cholesky(self.correlation).T
            u = np.clip(stats.norm.cdf(normal), 1e-12, 1 - 1e-12)
        columns = [_quantile(*resolved[name], u[:, j]) for j, name in enumerate(resolved)]
        samples = ScenarioSamples(
            names=self.names,
            values=jnp.asarray(np.stack(columns, axis=1)),
            method=method,
            seed=int(seed),
        )
        check_samples(samples, scenario, "Uncertainty.sample")
        return samples


def _quantile(
    distribution: str, center: float, spread: float, truncate: float | None, u: np.ndarray
) -> np.ndarray:
    if spread == 0:
        return np.full_like(u, center)
    if distribution == "uniform":
        return center + spread * (2 * u - 1)
    if distribution == "lognormal":
        return center * np.exp(spread * stats.norm.ppf(u))
    if truncate is None:
        return center + spread * stats.norm.ppf(u)
    return stats.truncnorm.ppf(u, -truncate, truncate, loc=center, scale=spread)


def sample_text(names: tuple[str, ...], row) -> str:
    """`name = value unit, ...` of one sample (messages)."""
    return ", ".join(f"{n} = {_quantity(n, float(v))}" for n, v in zip(names, row))


def check_samples(samples, scenario: Scenario, who: str) -> None:
    """The check of every public function taking samples, run before it traces anything:
    `scenario` a Scenario, `samples` [`csid_jax.ScenarioSamples`][] whose `names` (a tuple)
    are distinct scalar floats of `scenario` and whose `values` have shape
    `(n, len(names))`, n >= 1; and, where `values` and `scenario` are concrete, each
    sample's scenario checked as `Scenario` checks its fields, alone and together (an upper
    bound such as the Poisson ratio's, t_final >= slew_time).

    Traced values (under the caller's `jit`) get the type and shape checks only: their
    values meet `Scenario`'s runtime checks inside the batched solve, which cannot say which
    sample failed; `samples.check(scenario)` before the `jit` can.

    **Raises** `TypeError` or `ValueError` starting with `who`, naming the argument and the
    shapes, or the first failing sample (`samples[i]`) with its values in SI units."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"{who}: scenario must be a cj.Scenario, got {type(scenario).__name__}.")
    if not isinstance(samples, ScenarioSamples):
        raise TypeError(
            f"{who}: samples must be cj.ScenarioSamples (Uncertainty.sample), got {type(samples).__name__}."
        )
    names = samples.names
    if not isinstance(names, tuple):  # a static field: a list would not hash under jit
        raise TypeError(f"{who}: samples.names must be a tuple of field names, got {names!r}.")
    rules = float_rules(scenario)
    unknown = [n for n in names if n not in rules]
    if unknown:
        raise ValueError(
            f"{who}: the samples vary {unknown}, which are not scalar floats of {type(scenario).__name__} "
            f"(one of {', '.join(rules)})."
        )
    if len(set(names)) != len(names):
        raise ValueError(f"{who}: samples.names repeats a field: {names}.")
    shape = np.shape(samples.values)
    if len(shape) != 2 or shape[1] != len(names) or shape[0] < 1:
        raise ValueError(
            f"{who}: samples.values must have shape (n, {len(names)}), n >= 1, a column for each of "
            f"samples.names {names}; got {shape}."
        )
    if not all(_is_concrete(x) for x in jax.tree_util.tree_leaves((scenario, samples.values))):
        return
    for i, row in enumerate(np.asarray(samples.values, dtype=np.float64)):
        try:
            samples.scenario(scenario, row).checked()
        except ValueError as error:
            raise ValueError(
                f"{who}: samples[{i}] ({sample_text(names, row)}) is not a valid scenario: {error}"
            ) from None


class ScenarioSamples(eqx.Module):
    """Fixed samples of uncertain Scenario fields: `values` `(n, len(names))`, SI units,
    column j the field `names[j]`. [`csid_jax.Uncertainty.sample`][] makes them."""

    values: Float[Array, "n fields"]
    names: tuple[str, ...] = eqx.field(static=True)
    method: str = eqx.field(static=True, default="given")
    seed: int = eqx.field(static=True, default=0)

    @property
    def n(self) -> int:
        return self.values.shape[0]

    def scenario(self, scenario: Scenario, row) -> Scenario:
        """`scenario` with the fields of sample `row` `(len(names),)` (traced or concrete)."""
        return eqx.tree_at(
            lambda s: tuple(getattr(s, name) for name in self.names),
            scenario,
            tuple(jnp.asarray(row[j], dtype=jnp.float64) for j in range(len(self.names))),
        )

    def check(self, scenario: Scenario) -> None:
        """Check concrete samples against `scenario` now, naming the first invalid one, as
        every function taking samples does: for samples you will pass traced into your
        own `jit`, where only the solve's runtime checks, which cannot name the sample,
        would see them. **Raises** `TypeError`/`ValueError` (`samples[i]`, its fields and
        values in SI units, and why)."""
        check_samples(self, scenario, "ScenarioSamples.check")

    def identity(self) -> dict:
        """What the samples are, as plain JSON (a run record's entry)."""
        return {"names": list(self.names), "n": self.n, "method": self.method, "seed": self.seed}


def uncertainty_from_mapping(mapping: Mapping, source: str = "uncertainty mapping") -> Uncertainty:
    """The [`csid_jax.Uncertainty`][] of a mapping: field name -> table of
    [`csid_jax.Uncertain`][]'s keys, and an optional `correlation` (rows in the fields'
    order). A scenario file's `[uncertain]` table is one. **Raises** `ValueError` naming
    `source` and the key at fault."""
    if not isinstance(mapping, Mapping):
        raise ValueError(
            f"{source} must be a table of uncertain fields, got {type(mapping).__name__}."
        )
    keys = {f.name for f in dataclasses.fields(Uncertain)}
    fields = {}
    for name, table in mapping.items():
        if name == "correlation":
            continue
        if not isinstance(table, Mapping):
            raise ValueError(
                f"{source}: {name} must be a table (distribution, spread, ...), got {table!r}."
            )
        unknown = sorted(set(table) - keys)
        if unknown or "distribution" not in table or "spread" not in table:
            raise ValueError(
                f"{source}: {name} needs distribution and spread (and may give center, relative, truncate); "
                f"unknown: {unknown}."
                if unknown
                else f"{source}: {name} needs distribution and spread."
            )
        relative = table.get("relative", False)
        if not isinstance(relative, bool):
            raise ValueError(f"{source}: {name}.relative must be true or false, got {relative!r}.")
        fields[name] = Uncertain(**table)
    try:
        return Uncertainty(fields, mapping.get("correlation"))
    except (TypeError, ValueError) as error:
        raise ValueError(f"{source}: {error}") from None


def load_uncertainty(path, default: Uncertainty | None = None) -> Uncertainty:
    """The [`csid_jax.Uncertainty`][] of a scenario file's `[uncertain]` table, e.g.

    ```toml
    [uncertain.youngs_modulus]
    distribution = "lognormal"   # normal, uniform or lognormal
    spread = 0.05                # std of ln E: 5 %
    relative = true
    [uncertain.orbit_radius]
    distribution = "uniform"
    spread = 50e3                # m, half-width
    [uncertain]
    correlation = [[1.0, 0.0], [0.0, 1.0]]   # optional, in the fields' order
    ```

    `default`: what a file without the table gives (None: it is an error).

    **Raises:** `ValueError` naming the file and the field at fault, or if the file has
    no `[uncertain]` table and no `default` is given."""
    path = Path(path)
    table = read_toml(path, "Scenario file")
    if "uncertain" not in table and default is not None:
        return default
    if "uncertain" not in table:
        raise ValueError(f"Scenario file {path} has no [uncertain] table of uncertain fields.")
    source = f"Scenario file {path}: [uncertain]"
    uncertainty = uncertainty_from_mapping(table["uncertain"], source)
    cls = model_names().get(
        table.get("model", "planar"), Scenario
    )  # load_scenario refuses an unknown model
    rules = float_rules(cls)
    unknown = [name for name in uncertainty.names if name not in rules]
    if unknown:
        raise ValueError(
            f"{source}: {', '.join(map(repr, unknown))} is not a scalar float of {cls.__name__} "
            f"(one of {', '.join(rules)})."
        )
    return uncertainty


def paper_uncertainty() -> Uncertainty:
    """The default uncertainty of the paper's spacecraft (docs/robust design):

    - `youngs_modulus`: lognormal, 5 % (the spread of handbook moduli of structural
      aluminium alloys, 68-73 GPa, and of a truss's effective stiffness);
    - `density`: lognormal, 3 % (aluminium alloys, 2.66-2.85 g/cm^3);
    - `hub_inertia`: lognormal, 10 % (a mass-properties estimate before measurement;
      design-stage mass growth allowances are 10-20 %);
    - `orbit_radius`: uniform, +-50 km (the orbit the mission may be assigned and the
      launcher's injection dispersion, altitude 350-450 km);
    - `slew_time`: normal, 2 %, truncated at 3 standard deviations (the manoeuvre time
      as flown: the whole command, reference and feed-forward, runs faster or slower).

    Engineering judgement, not measured data: state your own for your spacecraft.
    """
    return Uncertainty(
        {
            "youngs_modulus": Uncertain("lognormal", 0.05, relative=True),
            "density": Uncertain("lognormal", 0.03, relative=True),
            "hub_inertia": Uncertain("lognormal", 0.10, relative=True),
            "orbit_radius": Uncertain("uniform", 50e3),
            "slew_time": Uncertain("normal", 0.02, relative=True, truncate=3.0),
        }
    )
