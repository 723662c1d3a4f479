"""The results folder's files: written atomically, read back with errors that name them.

Every file is written by [`write_text_atomic`][] (a reader sees the old or the new file,
never half of one; permissions 0644). [`read_json`][] names a file that cannot be read or
is not JSON. [`Values`][] is a table of task values by spec in one such file (the sweep's
`evaluations.json`, a study's `values.json`); the run files themselves are
`experiments.engine.tasks.Store`'s.

The folder: [`check_writable`][] (a real 1 MiB probe, and at least [`MIN_FREE_BYTES`][]
free) before any computing, and [`lock_folder`][] so that two sweeps (or studies) never
write into one folder at once.
"""

from __future__ import annotations

import contextlib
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

MIN_FREE_BYTES = 100 * 2**20
"""Free space (100 MiB) a sweep asks of its `--out` disk before computing: the case files,
evaluations.json, the figures and JAX's compilation cache in `.xla-cache`."""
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


def read_json(path: Path, what: str = "results file"):
    """The JSON in `path`; **raises** `ResultsError` naming the file when it cannot be
    read or is not JSON (a truncated write, say)."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except OSError as error:
        raise ResultsError(f"{path}: cannot read it ({error.strerror}).") from None
    except ValueError as error:
        raise ResultsError(
            f"{path} is not a readable {what} ({error}); move it away to compute it again."
        ) from None


def spec_key(spec: dict) -> str:
    """A spec as the text that keys its value."""
    return json.dumps(spec, sort_keys=True)


class Values:
    """Values of tasks by their spec (plain JSON), kept in the file `path` (None: in
    memory only)."""

    def __init__(self, path: Path | None = None, values: dict[str, dict] | None = None):
        self.path, self.values = path, dict(values or {})

    @classmethod
    def load(cls, path: Path) -> Values:
        """The table in `path` (empty if there is none); **raises** `ResultsError` naming
        a file that is not one."""
        if not Path(path).exists():
            return cls(Path(path))
        values = read_json(path, "table of values")
        if not isinstance(values, dict):
            raise ResultsError(f"{path} is not a table of values; delete it to compute them again.")
        return cls(Path(path), values)

    def get(self, spec: dict) -> dict | None:
        return self.values.get(spec_key(spec))

    def put(self, spec: dict, value) -> None:
        self.values[spec_key(spec)] = value

    def only(self, specs: list[dict]) -> Values:
        """The values of `specs` alone, to be kept in the same file."""
        return Values(self.path, {spec_key(s): v for s in specs if (v := self.get(s)) is not None})

    def find(self, **match) -> list[tuple[dict, dict]]:
        """(spec, value) pairs whose spec has all of `match`'s items."""
        pairs = [(json.loads(key), value) for key, value in self.values.items()]
        return [
            (spec, value)
            for spec, value in pairs
            if all(spec.get(k) == v for k, v in match.items())
        ]

    def save(self) -> None:
        write_text_atomic(self.path, json.dumps(self.values))


def check_writable(out: Path, min_free: int = MIN_FREE_BYTES) -> None:
    """Create `out` if needed and check, before any computing starts, that a real file
    can be written there (1 MiB of random bytes, synced to disk: an empty probe passes on
    a full disk) and that its disk has at least `min_free` bytes free; **raises**
    `ResultsError` naming it."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-check") as probe:
            probe.write(
                os.urandom(PROBE_BYTES)
            )  # random: a compressing filesystem cannot shrink it
            probe.flush()
            os.fsync(probe.fileno())
        free = shutil.disk_usage(out).free
    except OSError as error:
        raise ResultsError(
            f"--out {out}: cannot write there ({error.strerror or error})."
        ) from None
    if free < min_free:
        raise ResultsError(
            f"--out {out}: its disk has {free / 2**20:.0f} MiB free; a sweep needs at least "
            f"{min_free / 2**20:.0f} MiB (case files, evaluations, figures, the compilation cache). "
            "Free some space or choose another --out."
        )


@contextlib.contextmanager
def lock_folder(out: Path, note=print, what: str = "sweep"):
    """Hold `out/.sweep.lock` (the owner's pid, host, start time and `what` it is: "sweep",
    "study") while it writes into `out`; removed on leaving.

    The lock is an `fcntl.flock` on the file, which the system drops when its process
    dies. A lock file left by a process that is gone (killed, say) is taken over, with a
    `note`. **Raises** `ResultsError` naming the folder, the pid and the host when a live
    holder (a sweep or a study) has it, or when the file names another host (whose
    processes cannot be seen from here).
    """
    path = Path(out) / LOCK_FILE
    me = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
        "what": what,
    }
    fd = _acquire(path, out)
    try:
        previous = _holder(os.read(fd, 4096))
        if previous and previous.get("pid") != me["pid"]:
            if previous.get("host") != me["host"] or (
                fcntl is None and _alive(previous.get("pid"))
            ):
                raise ResultsError(
                    _held(out, path, previous, other_host=previous.get("host") != me["host"])
                )
            note(
                f"note: {path}: took over the lock of pid {previous.get('pid')} on {previous.get('host')} "
                f"(started {previous.get('started', '?')}), which no longer runs a {_what(previous)} there"
            )
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        os.fsync(fd)
    except OSError as error:
        os.close(fd)
        raise ResultsError(
            f"--out {out}: cannot write its lock file {path} ({error.strerror or error})."
        ) from None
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
            raise ResultsError(
                f"--out {out}: cannot create its lock file {path} ({error.strerror or error})."
            ) from None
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


def _what(holder: dict) -> str:
    """What holds the lock: "sweep" for a file written before the field existed."""
    return str(holder.get("what", "sweep"))


def _held(out, path: Path, holder: dict, other_host: bool) -> str:
    who = f"pid {holder.get('pid', '?')} on host {holder.get('host', '?')} (since {holder.get('started', '?')})"
    what = _what(holder)
    if other_host:
        return (
            f"--out {out} may be in use by another {what}: {path} names {who}, which cannot be checked from here. "
            f"Use another --out, or delete {path} if no {what} runs there."
        )
    return f"--out {out} is in use by another {what}: {who} holds {path}. Wait for it to finish, or use another --out."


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
