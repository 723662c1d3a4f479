"""The shared catalogue of test problems: objectives of the scaled design z = [xi, log G]
with known minima under each constraint set (no simulation), as `cj.AbstractObjective`s,
for the optimizer x problem tests (parametrised over `KNOWN_MINIMA`, as optimistix's
tests are), and the objectives of the failure, stop-rule and resume tests."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import csid_jax as cj


class JaxObjective(cj.AbstractObjective):
    """J(z) given as a JAX function `function` of z (`layout` names its parts), its value
    and gradient compiled; the Gauss-Newton matrix `gauss_newton(z)` (default J's own
    Hessian). The beam mass is sum(xi) kg; no start is refused and there is no slew.
    The record's identity is `label`, with the fields of `scenario` if one is given (so
    the resume checks see a scenario as the simulated J's records do)."""

    def __init__(
        self,
        function: Callable,
        layout: cj.DesignLayout,
        label: str,
        gauss_newton: Callable | None = None,
        scenario: cj.Scenario | None = None,
    ):
        self.layout = layout
        self.label = label
        self.scenario = scenario
        self._value = jax.jit(function)
        self._value_and_grad = jax.jit(jax.value_and_grad(function))
        self._hessian = jax.jit(jax.hessian(function))
        self._gauss_newton = gauss_newton or self._hessian

    @property
    def design(self) -> cj.DesignLayout:
        return self.layout

    def value(self, z):
        return self._value(z)

    def value_and_grad(self, z):
        return self._value_and_grad(z)

    def value_grad_hessian(self, z):
        return (*self._value_and_grad(z), self._gauss_newton(z))

    def value_grad_exact_hessian(self, z):
        return (*self._value_and_grad(z), self._hessian(z))

    def beam_mass(self, xi) -> float:
        return float(np.sum(xi))

    def identity(self) -> dict:
        labelled = (
            {} if self.scenario is None else cj.PerformanceObjective(self.scenario).identity()
        )
        return {**labelled, "objective": self.label}

    def start_failure(self, z) -> str | None:
        return None

    def slew(self, gamma) -> dict | None:
        return None


def box_sum_minimum(center, weights, lower, upper, total=None):
    """argmin sum w (x - c)^2 over lower <= x <= upper (and sum x = `total` if given):
    x = clip(c - lam / 2w), lam found by bisection so that the sum holds."""
    c, w = np.asarray(center, dtype=float), np.asarray(weights, dtype=float)
    if total is None:
        return np.clip(c, lower, upper)
    lo, hi = -1e3, 1e3
    for _ in range(200):
        lam = 0.5 * (lo + hi)
        lo, hi = (lam, hi) if np.clip(c - lam / (2 * w), lower, upper).sum() > total else (lo, lam)
    return np.clip(c - lam / (2 * w), lower, upper)


def constrained_minimum(constraint: cj.ConstraintSet, center, weights, n: int):
    """The minimum of sum w (z - c)^2 with the areas z[:n] in `constraint`."""
    lower, upper = (float(b) for b in constraint.bounds())
    total = float(constraint.area_sum) if constraint.mass_fixed else None
    xi = box_sum_minimum(center[:n], weights[:n], lower, upper, total)
    return np.concatenate([xi, np.asarray(center[n:], dtype=float)])


# The box/sum-pulling quadratic J = sum w (z - c)^2 on 3 areas and the 4 log-gains: its
# areas pull outside the box [0.5, 1.5] at both ends.
N = 3
LAYOUT = cj.DesignLayout(N)
CENTER = [1.8, 1.0, 0.2, 0.5, -1.0, 2.0, 0.0]
WEIGHTS = [1.0, 3.0, 0.5, 2.0, 1.0, 0.3, 5.0]
Z0 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
# UC's sum below sum(CENTER[:3]) = 3 pushes the third area onto the floor xi >= 0.05.
AREA_SUMS = {"CU": 3.0, "CC": 3.0, "UC": 2.4, "UU": 3.0}


def weighted(center=CENTER, weights=WEIGHTS):
    """J(z) = sum w (z - c)^2."""
    c, w = jnp.asarray(center), jnp.asarray(weights)
    return lambda z: jnp.sum(w * (z - c) ** 2)


def quadratic(label: str, area_sum: float | None = None) -> cj.Problem:
    """The CENTER/WEIGHTS quadratic with its areas in the set `label`; its Gauss-Newton
    matrix is its own Hessian 2 diag(w)."""
    hessian = 2 * np.diag(np.asarray(WEIGHTS))
    objective = JaxObjective(weighted(), LAYOUT, "quadratic CENTER/WEIGHTS", lambda z: hessian)
    return cj.Problem(
        objective,
        cj.ConstraintSet(label, area_sum=AREA_SUMS[label] if area_sum is None else area_sum),
    )


def known_minimum(label: str) -> np.ndarray:
    """The minimizer of `quadratic(label)`."""
    constraint = cj.ConstraintSet(label, area_sum=AREA_SUMS[label])
    return constrained_minimum(constraint, CENTER, WEIGHTS, N)


def failing(mode: str) -> cj.Problem:
    """The CU quadratic whose evaluation fails far from the minimum: `overflow`: the gains
    exp(log G) overflow for log G > 709, and J refuses them as `closed_loop` does;
    `raises`: J raises (an `eqx.error_if` check) for log G1 > 100; `inf`: J is +inf (a
    failed simulation) wherever the first area exceeds 1.2."""
    c, w = jnp.asarray(CENTER), jnp.asarray(WEIGHTS)

    def f(z):
        if mode == "overflow":
            gains = jnp.exp(LAYOUT.gains(z))
            z = eqx.error_if(z, ~jnp.all(jnp.isfinite(gains)), "gamma: gains must be finite.")
        elif mode == "raises":
            z = eqx.error_if(z, LAYOUT.gains(z)[0] > 100.0, "J: this design is refused.")
        else:
            return jnp.where(z[0] > 1.2, jnp.inf, jnp.sum(w * (z - c) ** 2))
        return jnp.sum(w * (z - c) ** 2)

    hessian = 2 * np.diag(np.asarray(WEIGHTS))
    return cj.Problem(
        JaxObjective(f, LAYOUT, f"failing quadratic ({mode})", lambda z: hessian),
        cj.ConstraintSet("CU"),
    )


def falling() -> cj.Problem:
    """UU with no finite minimizer: J = 1/(1 + sum xi) + a gains term falls forever as the
    areas grow."""
    c = jnp.asarray(CENTER)

    def f(z):
        return 1.0 / (1.0 + jnp.sum(LAYOUT.areas(z))) + jnp.sum(
            (LAYOUT.gains(z) - LAYOUT.gains(c)) ** 2
        )

    return cj.Problem(JaxObjective(f, LAYOUT, "falling along the mass ray"), cj.ConstraintSet("UU"))


def least_squares(residuals: Callable, name: str, label: str) -> cj.Problem:
    """J = 1/2 |r(z)|^2 on `LAYOUT` with Gauss-Newton's matrix Dr^T Dr, under the
    constraint set `label` (sum(xi) = 3 where the mass is fixed)."""

    def value(z):
        r = residuals(z)
        return 0.5 * r @ r

    @jax.jit
    def gauss_newton(z):
        jac = jax.jacfwd(residuals)(z)
        return jac.T @ jac

    objective = JaxObjective(value, LAYOUT, name, gauss_newton)
    return cj.Problem(objective, cj.ConstraintSet(label, area_sum=3.0))


def rosenbrock(label: str = "CU") -> cj.Problem:
    """J = 1/2 |r|^2 with Rosenbrock residuals r = (10 (z1 - z0^2), 1 - z0) on the first
    two areas, plus residuals z_i - 0.3 for the rest: Gauss-Newton's matrix Dr^T Dr."""

    def residuals(z):
        return jnp.concatenate([jnp.stack([10 * (z[1] - z[0] ** 2), 1 - z[0]]), z[2:] - 0.3])

    return least_squares(residuals, "rosenbrock", label)


def vanishing_gain(label: str = "UU") -> cj.Problem:
    """J = 1/2 |r|^2 with r = (xi - 0.3, ..., 1 + G_1, z_G - 0.2 for the other log-gains):
    J's infimum lies at G_1 -> 0, where its gradient in z = log G_1 falls as G_1 but the
    Gauss-Newton curvature (the residual 1 + G_1 is not small) as G_1^2, the pattern of a
    feedback gain that a design no longer needs (the appendages study's hub and tip
    gains)."""
    n = LAYOUT.n_sections

    def residuals(z):
        return jnp.concatenate([z[:n] - 0.3, 1.0 + jnp.exp(z[n : n + 1]), z[n + 1 :] - 0.2])

    return least_squares(residuals, "vanishing gain", label)


def pushed_against_its_gradient() -> cj.Problem:
    """Under CC (sum(xi) = 3): J = 1/2 (xi_1 - 1.4)^2 + 5 (xi_2^2 + xi_3^2) + 1/2 |z_G - 0.2|^2,
    whose minimum has xi = (1.5, 0.75, 0.75) (xi_1 held on its upper bound by the mass
    equality: multiplier 7.5, so d J / d xi_1 - 7.5 = -7.4 < 0 pushes it up though
    d J / d xi_1 = 0.1 > 0) and log-gains 0.2."""
    n = LAYOUT.n_sections

    def value(z):
        xi, gains = z[:n], z[n:]
        return 0.5 * (xi[0] - 1.4) ** 2 + 5.0 * xi[1:] @ xi[1:] + 0.5 * jnp.sum((gains - 0.2) ** 2)

    objective = JaxObjective(value, LAYOUT, "pushed against its gradient")
    return cj.Problem(objective, cj.ConstraintSet("CC", area_sum=3.0))


def rosenbrock_minimum(label: str) -> np.ndarray:
    """(1, 1) for the Rosenbrock pair, 0.3 for the rest, or the lower bound 0.5 of the box
    for the third area."""
    rest = np.full(LAYOUT.size - 2, 0.3)
    if label in ("CU", "CC"):
        rest[0] = 0.5
    return np.concatenate([[1.0, 1.0], rest])


def unit_quadratic(
    label: str = "CU", n: int = 3, scenario: cj.Scenario | None = None
) -> cj.Problem:
    """J(z) = |z - c|^2, c = linspace(0.6, 1.4), on `n` areas and four log-gains, the sum
    of the areas `n` under a mass equality; `scenario` only labels the record's identity."""
    center = jnp.linspace(0.6, 1.4, n + 4)
    objective = JaxObjective(
        lambda z: jnp.sum((z - center) ** 2),
        cj.DesignLayout(n),
        "unit quadratic",
        lambda z: 2 * np.eye(n + 4),
        scenario,
    )
    return cj.Problem(objective, cj.ConstraintSet(label, area_sum=float(n)))


def unit_minimum(label: str, n: int = 3) -> np.ndarray:
    constraint = cj.ConstraintSet(label, area_sum=float(n))
    return constrained_minimum(constraint, np.linspace(0.6, 1.4, n + 4), np.ones(n + 4), n)


# J(z, s) = 1/2 (z - c(s))^T A (z - c(s)), c(s) = c0 + s c1, on 4 areas in [0.5, 1.5] and
# two unbounded "gains": the optimum z* is chosen (two areas on bounds, two inside) and c0
# is set so that z* is its KKT point with outward gradients on the bounds (the
# sensitivity study's test).
SENSITIVITY_LAYOUT = cj.DesignLayout(4, ("g1", "g2"), ("1", "1"))
_B = np.random.default_rng(0).normal(size=(6, 6))
A = _B @ _B.T + 6 * np.eye(6)
Z_STAR = np.array([1.5, 0.9, 0.5, 1.2, 0.3, -0.7])
G_STAR = np.array([-2.0, 0.0, 3.0, 0.0, 0.0, 0.0])  # outward at 1.5 (negative) and 0.5 (positive)
C0 = Z_STAR - np.linalg.solve(A, G_STAR)
C1 = np.array([0.4, -1.0, 0.3, 2.0, 0.5, -1.5])
FREE, ACTIVE = [1, 3, 4, 5], [0, 2]


def sensitivity_quadratic(s: float = 0.0) -> cj.Problem:
    """The study's quadratic at parameter `s`; its Gauss-Newton matrix is A."""
    a, c = jnp.asarray(A), jnp.asarray(C0 + s * C1)
    objective = JaxObjective(
        lambda z: 0.5 * (z - c) @ a @ (z - c),
        SENSITIVITY_LAYOUT,
        f"sensitivity quadratic s = {s!r}",
        lambda z: A,
    )
    return cj.Problem(objective, cj.ConstraintSet("CU", area_sum=4.0))


@dataclasses.dataclass(frozen=True)
class KnownMinimum:
    """A problem with its minimizer: `make()` builds a fresh Problem (counts at 0); `gtol`
    and `atol` fit the exact methods (gtol / the smallest curvature at the minimum);
    `iterations` bounds their iteration counts where the test fixes one."""

    name: str
    make: Callable[[], cj.Problem]
    minimum: np.ndarray
    z0: np.ndarray
    gtol: float = 1e-5
    atol: float = 3e-5
    iterations: dict = dataclasses.field(default_factory=dict)


QUADRATIC_ITERATIONS = {"gauss-newton": 10, "bfgs": 30, "spg": 100}

KNOWN_MINIMA = [
    *(
        KnownMinimum(
            f"quadratic-{label}",
            lambda label=label: quadratic(label),
            known_minimum(label),
            Z0,
            iterations=QUADRATIC_ITERATIONS if label in ("CU", "CC") else {},
        )
        for label in ("CU", "UC", "CC", "UU")
    ),
    *(
        KnownMinimum(
            f"unit-quadratic-{label}",
            lambda label=label: unit_quadratic(label),
            unit_minimum(label),
            np.ones(7),
        )
        for label in ("CU", "CC")
    ),
    *(
        # A small curvature along Rosenbrock's valley: a tighter gtol for the same atol.
        KnownMinimum(
            f"rosenbrock-{label}",
            lambda label=label: rosenbrock(label),
            rosenbrock_minimum(label),
            np.array([0.6, 1.4, 1.0, 0.0, 0.0, 0.0, 0.0])
            if label == "UU"
            else np.array([1.5, 0.5, 0.5, 0, 0, 0, 0.0]),
            gtol=1e-8,
            atol=1e-6,
        )
        for label in ("CU", "UU")
    ),
    KnownMinimum(
        "sensitivity-quadratic",
        sensitivity_quadratic,
        Z_STAR,
        Z_STAR + 0.05 * C1,
        gtol=1e-10,
        atol=1e-8,
    ),
]
"""The catalogue of problems with known minima."""
