"""[`csid_jax.OptimizationRecord`][]: what a run of [`csid_jax.minimize`][] returns, and
its progress lines."""

from __future__ import annotations

import numpy as np

from .._scenario._design import PLANAR_GAIN_UNITS, PLANAR_GAINS
from .._solve._slew import SlewCheck
from ._optimizer import StopReason


class OptimizationRecord(dict):
    """What [`csid_jax.minimize`][] returns and passes to its callback: a dict (JSON-
    serialisable, resumable: pass it back as `minimize(..., state=record)`) with readable
    accessors and a summary (`print(record)`).

    Keys: `optimizer`; `problem` (what the run solves: `n_sections`, the constraint set
    and the objective's identity, for the simulated J the scenario's fields; `minimize`
    refuses to resume a record under another problem); `iteration` (completed
    iterations); `state` (the optimizer's); `history` (per iteration `f` = J, `pg_norm`,
    scaled `z` = [xi, log G, s], elapsed `time` s); `gamma` (the current design in
    physical units: xi_1..xi_n, then the gains, for the planar model G1 N m/rad,
    G2 N m s/rad, G3 N/m, G4 N s/m, then any positions s = x / L); `gains` (the layout's
    gain `names` and `units`); `positions` (the position names, where there are any); `J`; `beam_mass` kg; `elapsed` s; the counts `n_values` (J-only
    evaluations), `n_gradients` (J + gradient), `n_failures`; `failures` (each failed
    trial: `iteration` during which it happened, `why`); `reason` (a
    [`csid_jax.StopReason`][], None while running).
    """

    @property
    def n_sections(self) -> int:
        """The number of area ratios at the head of `gamma` (the problem's)."""
        if "problem" in self:
            return self["problem"]["n_sections"]
        return len(self["gamma"]) - len(PLANAR_GAINS)  # recorded before the problem was: planar

    @property
    def gamma(self) -> np.ndarray:
        """The final (current) design, physical units, shape `(n_sections + n_gains,)`."""
        return np.asarray(self["gamma"])

    @property
    def xi(self) -> np.ndarray:
        """Area ratios xi_1 (root) .. xi_n (tip) of `gamma`."""
        return self.gamma[: self.n_sections]

    @property
    def gains(self) -> np.ndarray:
        """The gains of `gamma`: for the planar model G1 (N m/rad), G2 (N m s/rad), G3
        (N/m), G4 (N s/m)."""
        return self.gamma[self.n_sections : len(self.gamma) - len(self.get("positions", ()))]

    @property
    def positions(self) -> dict[str, float]:
        """The design positions of `gamma`, name -> s = x / L (empty if none were designed)."""
        names = self.get("positions", ())
        return dict(zip(names, self.gamma[len(self.gamma) - len(names) :].tolist(), strict=True))

    @property
    def J(self) -> float:
        """J at `gamma`."""
        return self["J"]

    @property
    def reason(self) -> StopReason | None:
        """Why the run ended; None while it runs."""
        return self["reason"]

    @property
    def iterations(self) -> int:
        """Completed iterations."""
        return self["iteration"]

    @property
    def slew(self) -> SlewCheck | None:
        """Where the final design's rigid reference ends against the commanded attitude
        ([`csid_jax.slew_check`][]), set when the run stops; None before, or for an
        objective without a slew."""
        values = self.get("slew")
        return None if values is None else SlewCheck.from_dict(values)

    def _gains_text(self) -> str:
        gains = self.gains
        # The design layout's names and units; a record saved before they were: planar.
        names = self.get("gains", {"names": PLANAR_GAINS, "units": PLANAR_GAIN_UNITS})
        if len(gains) != len(names["names"]):
            return " ".join(f"{g:.4g}" for g in gains)
        return ", ".join(
            f"{n} = {g:.4g} {u}"
            for n, g, u in zip(names["names"], gains, names["units"], strict=True)
        )

    def summary(self) -> str:
        """A few lines: iterations and stop reason, J, the design in physical units, counts."""
        first, last = self["history"][0], self["history"][-1]
        reason = "running" if self["reason"] is None else f"stopped: {self['reason']}"
        return "\n".join(
            [
                f"{self['optimizer']}: {self['iteration']} iterations, {reason}",
                f"  J = {first['f']:.6g} -> {self['J']:.6g} (projected-gradient norm {last['pg_norm']:.2e})",
                "  areas xi, root to tip: "
                + " ".join(f"{x:.4g}" for x in self.xi)
                + (
                    ""
                    if self.get("beam_mass") is None
                    else f" (beam mass {self['beam_mass']:.4g} kg)"
                ),
                f"  gains: {self._gains_text()}",
            ]
            + (
                ["  positions x / L: " + ", ".join(f"{n} = {s:.4g}" for n, s in placed.items())]
                if (placed := self.positions)
                else []
            )
            + [
                f"  evaluations: {self['n_values']} J, {self['n_gradients']} J + gradient, "
                f"{self['n_failures']} failed trials; {self['elapsed']:.3g} s",
            ]
            + ([] if self.slew is None else [f"  slew: {self.slew}"])
        )

    def __repr__(self) -> str:
        return f"OptimizationRecord({self.summary()})"

    __str__ = summary


def print_progress(record: OptimizationRecord, failures: list[dict]) -> None:
    """The verbose lines of [`csid_jax.minimize`][]: a header at the start, each failed
    trial, one line per iteration and the stop reason."""
    if record["iteration"] == 0 and len(record["history"]) == 1:
        print(
            f"{'iter':>5} {'J':>14} {'pg norm':>9} {'J calls':>8} {'grads':>6} {'failed':>6} {'time s':>8}"
        )
    for failure in failures:
        print(f"      failed trial (iteration {failure['iteration']}): {failure['why']}")
    last = record["history"][-1]
    print(
        f"{record['iteration']:5d} {last['f']:14.8g} {last['pg_norm']:9.2e} {record['n_values']:8d} "
        f"{record['n_gradients']:6d} {record['n_failures']:6d} {record['elapsed']:8.2f}"
    )
    if record["reason"] is not None:
        print(f"stopped: {record['reason']}")
        if record.slew is not None:
            print(f"slew: {record.slew}")
