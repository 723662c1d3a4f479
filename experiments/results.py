"""The case file `case_<id>.json`: the one module that reads, validates and writes it.

A case file holds a typed [`CaseResult`][]: the settings the case was run with (case,
constraint set, start, index, orbit, optimizer, gtol, scenario overrides, mass weight,
mass target, and `scenario`, the fields of a `--scenario` file's spacecraft, absent for
the nominal one), the optimizer's resumable record (history of J and z per iteration), the
final design in physical units once it has finished, and a failure if it failed. Files
are written atomically with permissions 0644; a file that is not JSON or not a case file
raises [`ResultsError`][] naming it.

The folder itself: [`check_writable`][] (a real 1 MiB probe, and at least
[`MIN_FREE_BYTES`][] free) and [`check_folder`][] (no stray `case_*.json`) before any
computing, and [`lock_folder`][] so that two sweeps never write into one folder at once.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import socket
import tempfile
import time
from pathlib import Path

try:
    import fcntl
except ImportError:  # not on Windows: the lock file's contents alone guard the folder
    fcntl = None

FORMAT = "csid_jax.case/1"
MIN_FREE_BYTES = 100 * 2**20
"""Free space (100 MiB) a sweep asks of its `--out` disk before computing: case files (tens
of kB each), evaluations.json (about 1 MB), the figures (about 1 MB) and JAX's
compilation cache in `.xla-cache` (tens of MB)."""
PROBE_BYTES = 2**20
LOCK_FILE = ".sweep.lock"


class ResultsError(ValueError):
    """A results file or folder that cannot be used as asked; the message names it."""


def write_text_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` so that a reader sees the old or the new file, never half
    of one; the file gets the usual permissions 0644 (`mkstemp` alone gives 0600)."""
    write_bytes_atomic(path, text.encode())


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """`write_text_atomic` for bytes (figures): the old file or the new one, never a
    partial or 0-byte file; on failure the temporary file is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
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
    files written before it existed, which lack the key). `start_gains`: G1..G4 the case
    started from, or None for the paper's Table 2 gains (as in files that lack it)."""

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
    start_gains: list | None = None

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
            for key in ("scenario", "start_gains"):
                if out[key] is None:
                    del out[key]  # the nominal scenario, Table 2 gains: the file reads as before the keys existed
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
        optional = {"scenario", "start_gains"}  # absent: the nominal scenario, Table 2 gains
        settings = None
        if any(n in data for n in names if n != "case"):
            missing = [n for n in names if n not in data and n not in optional]
            if missing:
                raise ResultsError(f"{source} is not a complete csid_jax case file: it lacks {missing}.")
            if not isinstance(data.get("scenario"), dict | None):
                raise ResultsError(f"{source}: its scenario is not a table of Scenario fields.")
            gains = data.get("start_gains")
            if gains is not None and not (isinstance(gains, list) and len(gains) == 4):
                raise ResultsError(f"{source}: its start_gains is not a list of the 4 gains G1..G4.")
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


def check_writable(out: Path, min_free: int = MIN_FREE_BYTES) -> None:
    """Create `out` if needed and check, before any computing starts, that a real file
    can be written there (1 MiB of random bytes, synced to disk: an empty probe passes on
    a full disk) and that its disk has at least `min_free` bytes free; **raises**
    `ResultsError` naming it."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-check") as probe:
            probe.write(os.urandom(PROBE_BYTES))  # random: a compressing filesystem cannot shrink it
            probe.flush()
            os.fsync(probe.fileno())
        free = shutil.disk_usage(out).free
    except OSError as error:
        raise ResultsError(f"--out {out}: cannot write there ({error.strerror or error}).") from None
    if free < min_free:
        raise ResultsError(
            f"--out {out}: its disk has {free / 2**20:.0f} MiB free; a sweep needs at least "
            f"{min_free / 2**20:.0f} MiB (case files, evaluations, figures, the compilation cache). "
            "Free some space or choose another --out."
        )


def check_folder(out: Path, replacing=()) -> None:
    """Before any computing: every `case_*.json` in `out` must be a readable case file of
    a sweep case (the report reads them all), except those of `replacing` (the cases
    `--force` reruns); **raises** `ResultsError` naming the first that is not."""
    from .cases import get_case

    for path in sorted(Path(out).glob("case_*.json")):
        case_id = path.name.removeprefix("case_").removesuffix(".json")
        if case_id in replacing:
            continue
        try:
            get_case(case_id)
        except ValueError:
            raise ResultsError(
                f"{path} is not a file of the sweep (there is no case {case_id!r}), and the report reads every "
                "case_*.json in --out: move it away or rename it."
            ) from None
        read_case(path)


@contextlib.contextmanager
def lock_folder(out: Path, note=print):
    """Hold `out/.sweep.lock` (the owner's pid, host and start time) while a sweep
    writes into `out`; removed on leaving.

    The lock is an `fcntl.flock` on the file, which the system drops when its process
    dies. A lock file left by a process that is gone (killed, say) is taken over, with a
    `note`. **Raises** `ResultsError` naming the folder, the pid and the host when a live
    sweep holds it, or when the file names another host (whose processes cannot be seen
    from here).
    """
    path = Path(out) / LOCK_FILE
    me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%d %H:%M:%S")}
    fd = _acquire(path, out)
    try:
        previous = _holder(os.read(fd, 4096))
        if previous and previous.get("pid") != me["pid"]:
            if previous.get("host") != me["host"] or (fcntl is None and _alive(previous.get("pid"))):
                raise ResultsError(_held(out, path, previous, other_host=previous.get("host") != me["host"]))
            note(
                f"note: {path}: took over the lock of pid {previous.get('pid')} on {previous.get('host')} "
                f"(started {previous.get('started', '?')}), which no longer runs a sweep there"
            )
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        os.fsync(fd)
    except OSError as error:
        os.close(fd)
        raise ResultsError(f"--out {out}: cannot write its lock file {path} ({error.strerror or error}).") from None
    except BaseException:
        os.close(fd)
        raise
    try:
        yield path
    finally:
        # Removed while still held: a sweep that opened this file meanwhile finds it gone
        # once it gets the lock, and tries again with a new one (see _acquire).
        path.unlink(missing_ok=True)
        os.close(fd)


def _acquire(path: Path, out) -> int:
    """An open descriptor of `path` holding its flock; **raises** `ResultsError` when a
    live process holds it."""
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as error:
            raise ResultsError(f"--out {out}: cannot create its lock file {path} ({error.strerror or error}).") from None
        if fcntl is None:
            return fd
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # BlockingIOError: held by a running sweep
            os.close(fd)
            holder = None
            with contextlib.suppress(OSError):
                holder = _holder(path.read_bytes())
            raise ResultsError(_held(out, path, holder or {}, other_host=False)) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # the file was removed by the sweep that held it: lock its successor


def _holder(data: bytes) -> dict | None:
    try:
        holder = json.loads(data.decode())
    except ValueError:
        return None
    return holder if isinstance(holder, dict) else None


def _alive(pid) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def _held(out, path: Path, holder: dict, other_host: bool) -> str:
    who = f"pid {holder.get('pid', '?')} on host {holder.get('host', '?')} (since {holder.get('started', '?')})"
    if other_host:
        return (
            f"--out {out} may be in use by another sweep: {path} names {who}, which cannot be checked from here. "
            f"Use another --out, or delete {path} if no sweep runs there."
        )
    return f"--out {out} is in use by another sweep: {who} holds {path}. Wait for it to finish, or use another --out."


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
