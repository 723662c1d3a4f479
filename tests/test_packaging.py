"""What `pip install .` ships (the library alone, with its LICENSE), the release files'
versions, and the checkout-only commands' help (real command names, defaults shown)."""

import argparse
import importlib
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

import csid_jax as cj

pytestmark = pytest.mark.slow  # the wheel's build and install

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
COMMANDS = [
    "experiments.cli",  # python -m experiments.sweep
    "experiments.compare",
    "experiments.report",
    "benchmarks.simulation",
    "benchmarks.gradients",
    "benchmarks.optimizers",
    "benchmarks.casadi_peer",
    "benchmarks.basilisk_peer",
    "benchmarks.accuracy",
]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    # --no-build-isolation: the build backend (hatchling, in the dev extra) is already
    # installed, and no index is needed.
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(ROOT),
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, (
        f"building the wheel failed (is hatchling installed?):\n{run.stdout}\n{run.stderr}"
    )
    (path,) = out.glob("csid_jax-*.whl")
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        (metadata,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        return names, z.read(metadata).decode()


def test_the_wheel_holds_the_library_and_its_license_only(wheel):
    names, _ = wheel
    assert "csid_jax/__init__.py" in names and "csid_jax/py.typed" in names
    assert any(re.fullmatch(r"csid_jax-[^/]+\.dist-info/licenses/LICENSE", n) for n in names), names
    # experiments/ and benchmarks/ run from a checkout; tests and examples stay there too.
    tops = {n.split("/")[0] for n in names}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"csid_jax"}, tops


def test_the_wheel_version_is_the_package_version(wheel):
    _, metadata = wheel
    fields = dict(
        line.split(": ", 1)
        for line in metadata.splitlines()
        if ": " in line and not line.startswith(" ")
    )
    assert fields["Name"] == "csid_jax" and fields["License-File"] == "LICENSE"
    assert fields["Version"] == PYPROJECT["project"]["version"]
    assert fields["Version"] == cj.__version__, (
        "csid_jax.__version__ differs from pyproject.toml's version"
    )


def test_release_files_name_the_same_version():
    version = PYPROJECT["project"]["version"]
    citation = (ROOT / "CITATION.cff").read_text()
    assert re.search(rf"^version: {re.escape(version)}$", citation, re.M), "CITATION.cff's version"
    assert "cff-version: 1.2.0" in citation and re.search(r"^license: MIT$", citation, re.M)
    changelog = (ROOT / "CHANGELOG.md").read_text()
    latest = re.search(r"^## \[(\d+\.\d+\.\d+)\] - (\d{4}-\d{2}-\d{2})$", changelog, re.M)
    assert latest is not None and latest.group(1) == version, "CHANGELOG.md's latest release"
    assert re.search(rf'^date-released: "{latest.group(2)}"$', citation, re.M), (
        "CITATION.cff's date-released"
    )
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


@pytest.mark.parametrize("module", COMMANDS)
def test_help_names_the_command_and_shows_every_default(module):
    parser = importlib.import_module(module).make_parser()
    command = "experiments.sweep" if module == "experiments.cli" else module
    assert parser.prog == f"python -m {command}"
    assert parser.format_usage().startswith(f"usage: python -m {command} ")
    for action in parser._actions:
        if (
            not action.option_strings
            or isinstance(action, argparse._HelpAction)
            or action.default in (False, argparse.SUPPRESS)
        ):
            continue  # positionals (required), -h, and flags that are off unless given
        if action.default is None:
            assert "default" in (action.help or ""), (
                f"{action.option_strings}: say what leaving it out does"
            )
        else:
            assert "%(default)s" in (action.help or ""), (
                f"{action.option_strings}: show its default"
            )
