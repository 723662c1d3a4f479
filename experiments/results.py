"""The case file `case_<id>.json`: the one module that reads, validates and writes it.

A case file holds a typed [`CaseResult`][]: the settings the case was run with (case,
constraint set, start, index, orbit, optimizer, gtol, scenario overrides, mass weight,
mass target, and `scenario`, the fields of a `--scenario` file's spacecraft, absent for
the nominal one), the optimizer's resumable record (history of J and z per iteration), the
final design in physical units once it has finished, and a failure if it failed. Files
are written atomically with permissions 0644; a file that is not JSON or not a case file
raises [`ResultsError`][] naming it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from pathlib import Path

FORMAT = "csid_jax.case/1"


class ResultsError(ValueError):
    """A results file or folder that cannot be used as asked; the message names it."""


def write_text_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` so that a reader sees the old or the new file, never half
    of one; the file gets the usual permissions 0644 (`mkstemp` alone gives 0600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@dataclasses.dataclass(frozen=True)
class CaseSettings:
    """What defines a case's run. `--resume` continues a saved case only when every
    field but `max_iter` (which may grow) is the same. `scenario`: every Scenario field
    of the base scenario (`--scenario`), or None for the nominal scenario (and in case
    files written before it existed, which lack the key)."""

    case: str
    constraints: str
    initial: str
    index: str
    orbit: bool
    optimizer: str
    gtol: float
    max_iter: int
    scenario_overrides: dict
    mass_weight: float
    area_sum: float
    scenario: dict | None = None

    def differences(self, other: CaseSettings) -> list[str]:
        """`name: saved -> wanted` for every field that differs, `max_iter` excepted (and
        `scenario.<field>: ...` for each Scenario field that differs)."""
        out = [
            f"{f.name}: {getattr(self, f.name)!r} (saved) != {getattr(other, f.name)!r} (this command)"
            for f in dataclasses.fields(self)
            if f.name not in ("max_iter", "scenario")
            and _normal(getattr(self, f.name)) != _normal(getattr(other, f.name))
        ]
        if _normal(self.scenario) != _normal(other.scenario):
            saved, wanted = scenario_fields(self.scenario), scenario_fields(other.scenario)
            out += [
                f"scenario.{k}: {saved.get(k)!r} (saved) != {wanted.get(k)!r} (this command)"
                for k in sorted(set(saved) | set(wanted))
                if _normal(saved.get(k)) != _normal(wanted.get(k))
            ]
        return out


def _normal(value):
    # JSON turns tuples into lists and may reorder nothing else; compare through it.
    return json.loads(json.dumps(value, sort_keys=True))


def scenario_fields(scenario: dict | None) -> dict:
    """Every field of a settings' `scenario`; None stands for the nominal scenario."""
    if scenario is not None:
        return scenario
    import csid_jax as cj
    from csid_jax._scenario_file import scenario_to_mapping

    return scenario_to_mapping(cj.Scenario())


@dataclasses.dataclass
class CaseResult:
    """One case: its settings, the optimizer's record (None before the first
    evaluation), the final summary (`xi`, `gains`, `beam_mass`, `J0`, `Jf`, ...; None
    until it has finished) and a failure (`{"error", "traceback"}`) if it failed."""

    case: str
    settings: CaseSettings | None = None
    record: dict | None = None
    final: dict | None = None
    failure: dict | None = None

    @property
    def finished(self) -> bool:
        return self.failure is None and self.final is not None and self.record is not None

    def to_json(self) -> dict:
        out: dict = {"format": FORMAT, "case": self.case}
        if self.settings is not None:
            out.update(dataclasses.asdict(self.settings))
            if out["scenario"] is None:
                del out["scenario"]  # the nominal scenario: the file reads as before the key existed
        for name in ("record", "final", "failure"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out

    @classmethod
    def from_json(cls, data, source: str = "case data") -> CaseResult:
        """Validate and read a case file's JSON; **raises** `ResultsError` naming `source`."""
        if not isinstance(data, dict) or not isinstance(data.get("case"), str):
            raise ResultsError(f"{source} is not a csid_jax case file (no case id).")
        if data.get("format", FORMAT) != FORMAT:
            raise ResultsError(f"{source} has format {data.get('format')!r}; this version reads {FORMAT!r}.")
        names = [f.name for f in dataclasses.fields(CaseSettings)]
        optional = {"scenario"}  # absent: the nominal scenario
        settings = None
        if any(n in data for n in names if n != "case"):
            missing = [n for n in names if n not in data and n not in optional]
            if missing:
                raise ResultsError(f"{source} is not a complete csid_jax case file: it lacks {missing}.")
            if not isinstance(data.get("scenario"), dict | None):
                raise ResultsError(f"{source}: its scenario is not a table of Scenario fields.")
            settings = CaseSettings(**{n: data[n] for n in names if n in data})
        record, final, failure = data.get("record"), data.get("final"), data.get("failure")
        if record is not None:
            keys = {"iteration", "state", "history", "reason", "n_values", "n_gradients"}
            if not isinstance(record, dict) or not keys <= set(record) or not record["history"]:
                raise ResultsError(f"{source}: its optimizer record is incomplete.")
            if settings is None:
                raise ResultsError(f"{source} holds a record but no settings.")
        if final is not None and not (isinstance(final, dict) and {"xi", "gains", "Jf"} <= set(final)):
            raise ResultsError(f"{source}: its final design is incomplete.")
        if settings is None and failure is None:
            raise ResultsError(f"{source} is not a csid_jax case file (no settings, no failure).")
        return cls(case=data["case"], settings=settings, record=record, final=final, failure=failure)


def case_path(out: Path, case_id: str) -> Path:
    return Path(out) / f"case_{case_id}.json"


def read_case(path: Path) -> CaseResult:
    """The case in `path`; **raises** `ResultsError` naming the file if it is unreadable,
    not JSON (a truncated write, say) or not a case file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as error:
        raise ResultsError(f"{path}: cannot read it ({error.strerror}).") from None
    except ValueError as error:
        raise ResultsError(f"{path} is not a readable case file ({error}); move it away to rerun the case.") from None
    result = CaseResult.from_json(data, str(path))
    if path.name != f"case_{result.case}.json":
        raise ResultsError(f"{path} holds case {result.case!r}, not the case its name says.")
    return result


def write_case(out: Path, result: CaseResult) -> Path:
    path = case_path(out, result.case)
    write_text_atomic(path, json.dumps(result.to_json()))
    return path


def case_order(case_id: str):
    """Sort key: paper case number first, then its variants ("1", "1-no-orbit", "2", ...)."""
    base, _, suffix = case_id.partition("-")
    return (int(base), suffix) if base.isdigit() else (10**9, case_id)


def read_folder(out: Path) -> dict[str, CaseResult]:
    """Every case file in `out`, by case id in case order; **raises** `ResultsError` at
    the first bad one."""
    results = [read_case(p) for p in Path(out).glob("case_*.json")]
    return {r.case: r for r in sorted(results, key=lambda r: case_order(r.case))}


def existing_cases(out: Path, case_ids: list[str]) -> list[str]:
    """Those of `case_ids` that already have a case file in `out`."""
    return [c for c in case_ids if case_path(out, c).exists()]


def check_writable(out: Path) -> None:
    """Create `out` if needed and check a file can be written there, before any
    computing starts; **raises** `ResultsError` naming it."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-check"):
            pass
    except OSError as error:
        raise ResultsError(f"--out {out}: cannot write there ({error.strerror or error}).") from None


def check_json_target(path: str | None) -> None:
    """For a benchmark's `--json PATH`: its folder must exist and be writable, checked
    before the benchmark runs; **raises** `ResultsError`."""
    if path is None:
        return
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise ResultsError(f"--json {path} is a folder; give a file name.")
    if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
        raise ResultsError(f"--json {path}: cannot write into {folder}.")
