"""The README's quick start, exactly as written, and the examples in their fast settings,
each in a fresh Python process (as a user runs them)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # the README's and the examples' scripts in subprocesses

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def environment():
    # No shared compilation cache: JAX does not store programs with host callbacks, and
    # every solve has them (the eqx.error_if checks), so each process compiles its own.
    return {**os.environ, "MPLBACKEND": "Agg"}


def _run(arguments, cwd, environment):
    done = subprocess.run(
        [sys.executable, *arguments],
        cwd=cwd,
        env=environment,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def quick_start_block() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Quick start\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "the quick start is one Python block"
    return blocks[0]


def test_the_readme_quick_start_runs_as_written(tmp_path, environment):
    (tmp_path / "quickstart.py").write_text(quick_start_block())
    out = _run(["quickstart.py"], tmp_path, environment)
    J = float(re.search(r"^J = ([0-9.]+)", out, flags=re.M).group(1))
    assert J == pytest.approx(
        111.73, rel=1e-6
    )  # the paper's J0 of case 1, by the weights' calibration
    assert "gauss-newton: 5 iterations, stopped: iteration limit" in out
    final = float(re.search(r"J = 111\.73 -> ([0-9.]+)", out).group(1))
    assert final < 111.73  # five iterations descend
    assert (tmp_path / "quickstart.png").stat().st_size > 10_000


def test_the_own_spacecraft_example_runs(tmp_path, environment):
    out = _run(
        [str(ROOT / "examples" / "own_spacecraft.py"), "--quick", "--out", str(tmp_path)],
        tmp_path,
        environment,
    )
    # Recalibrated: the three integral terms equal, 111.73 / 3 each.
    terms = re.search(
        r"recalibrated:\nCostBreakdown: J = ([0-9.]+)\s+\(mass 0 \+ Q ([0-9.]+) \+ R ([0-9.]+) \+ S ([0-9.]+)\)",
        out,
    )
    assert terms is not None, out
    J, q, r, s = (float(x) for x in terms.groups())
    assert J == pytest.approx(111.73, rel=1e-5) and q == pytest.approx(
        r, rel=1e-5
    ) == pytest.approx(s, rel=1e-5)
    assert "gauss-newton: 2 iterations" in out and "G1 = " in out
    assert (tmp_path / "manoeuvre.png").stat().st_size > 10_000


def test_the_jax_interop_example_runs(tmp_path, environment):
    out = _run([str(ROOT / "examples" / "jax_interop.py"), "--quick"], tmp_path, environment)
    steps = [float(x) for x in re.findall(r"optax step +\d+: J = ([0-9.]+)", out)]
    final = float(re.search(r"final J = ([0-9.]+)", out).group(1))
    assert len(steps) == 3 and final < steps[0]  # Adam on the gains lowers J
    assert re.search(r"dJ/d\(hub inertia\) = -?[0-9.]+(e-?\d+)? per kg m\^2", out)
