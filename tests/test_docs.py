"""The documentation site builds under `mkdocs build --strict` (a broken link, an
unresolved cross-reference or a page missing from the nav is an error), and the API
reference renders the docstrings. Needs the `dev` extra (mkdocs-material, mkdocstrings)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # the docs build and the docs' commands

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        timeout=600,
    )
    assert run.returncode == 0, f"mkdocs build --strict failed:\n{run.stdout}\n{run.stderr}"
    return out


def test_strict_build(site):
    assert (site / "index.html").is_file()
    for page in (
        "scenario",
        "fea",
        "dynamics",
        "simulation",
        "performance",
        "optimization",
        "runtime",
    ):
        assert (site / "api" / page / "index.html").is_file(), page


def test_api_page_renders_docstrings(site):
    html = (site / "api" / "simulation" / "index.html").read_text()
    assert 'id="csid_jax.simulate"' in html and 'id="csid_jax.Trajectory"' in html
    assert "Simulate the manoeuvre of design" in html  # from simulate's docstring
    # A cross-reference in a docstring became a link to the other API page.
    assert 'href="../scenario/#csid_jax.Scenario"' in html


def test_every_public_name_is_in_the_api_reference():
    import types

    import csid_jax

    pages = "".join(p.read_text() for p in (ROOT / "docs" / "api").glob("*.md"))
    public = [
        n
        for n in vars(csid_jax)
        if not n.startswith("_") and not isinstance(getattr(csid_jax, n), types.ModuleType)
    ]
    missing = [n for n in public if f"::: csid_jax.{n}\n" not in pages]
    assert not missing, f"not in docs/api/*.md: {missing}"


def _indented_commands(markdown: str) -> list[str]:
    return [line.strip() for line in markdown.splitlines() if line.startswith("    python -m venv")]


def test_the_readme_has_the_three_commands_and_ci_runs_the_test_one():
    readme = (ROOT / "README.md").read_text()
    install_section = readme.split("\n## Install\n", 1)[1].split("\n## ", 1)[0]
    install = 'python -m venv .venv && . .venv/bin/activate && pip install -e ".[dev]"'
    commands = [
        install,
        f"{install} && python -m experiments.sweep",
        f"{install} && python -m pytest",
    ]
    assert _indented_commands(install_section) == commands
    # .ci/run runs the README's test command, and the getting-started page shows the same three.
    ci = [
        line
        for line in (ROOT / ".ci" / "run").read_text().splitlines()
        if line and not line.startswith("#")
    ]
    assert ci[-1] == commands[2]
    assert _indented_commands((ROOT / "docs" / "getting-started.md").read_text()) == commands


def test_the_readme_scenario_file_values_are_the_example_file_s():
    import tomllib

    readme = (ROOT / "README.md").read_text()
    (block,) = re.findall(r"```toml\n(.*?)```", readme, flags=re.S)
    shown = tomllib.loads(block)
    actual = tomllib.loads((ROOT / "examples" / "scenarios" / "heavy_long.toml").read_text())
    assert shown == {key: actual[key] for key in shown}, (
        "the README's TOML block differs from heavy_long.toml"
    )
    assert set(shown) == set(actual), (
        f"keys of heavy_long.toml missing from the README: {set(actual) - set(shown)}"
    )


def test_the_scenario_page_lists_every_field_with_its_default(site):
    from csid_jax._scenario import _scenario

    html = (site / "api" / "scenario" / "index.html").read_text()
    for name in (*_scenario._FLOATS, *_scenario._STATICS):
        assert f"<td><code>{name}</code>" in html, name
    for default in ("6778137", "3.986004418e+14", "2800", "pi/4", "'nominal'", "100000"):
        assert f"<code>{default}</code>" in html or default in html, default


def _tool(name: str = "figures"):
    """The script tools/NAME.py as a module."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"{name}_tool", ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_pages_quote_the_figures_of_docs_figures_toml():
    assert _tool().problems() == []


def test_a_figure_that_drifts_is_caught_and_filled(tmp_path):
    figures = _tool()
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "figures.toml").write_text(
        '[figures.wall]\ntext = "12 s"\nsource = "bench.txt"\nfile = "docs/bench.txt"\npattern = "took (\\\\d+) s"\nunit = "s"\n'
        '[figures.count]\ntext = "7"\nsource = "a commit message"\n'
    )
    (tmp_path / "docs" / "bench.txt").write_text("the run took 12 s\n")
    (tmp_path / "README.md").write_text(
        "Done in <!-- fig:wall -->11 s<!-- /fig -->, <!-- fig:nope -->3<!-- /fig -->.\n"
    )
    (tmp_path / "docs" / "page.md").write_text("<!-- fig:count -->7<!-- /fig --> tests\n")
    found = figures.problems(tmp_path)
    assert any("README.md:1: wall reads '11 s'" in p for p in found), found
    assert any("no figure 'nope'" in p for p in found), found
    assert len(found) == 2, found
    assert figures.fill(tmp_path) == [tmp_path / "README.md"]
    assert "<!-- fig:wall -->12 s<!-- /fig -->" in (tmp_path / "README.md").read_text()
    # A new measurement that the figures file does not follow is caught too.
    (tmp_path / "docs" / "bench.txt").write_text("the run took 15 s\n")
    assert any("docs/bench.txt gives '15 s'" in p for p in figures.problems(tmp_path))


def test_the_readme_names_only_options_the_sweep_has():
    from experiments.cli import make_parser

    readme = (ROOT / "README.md").read_text()
    section = readme.split("\n## The main job", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"`(--[a-z][a-z-]*)", section))
    known = {flag for action in make_parser()._actions for flag in action.option_strings}
    assert named and named <= known, (
        f"the README names options the sweep lacks: {sorted(named - known)}"
    )


def test_the_readme_jax_block_calls_configure_cpu_first():
    readme = (ROOT / "README.md").read_text()
    section = readme.split("\n## J in your own JAX code\n", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    calls = [
        line for line in block.splitlines() if line and not line.startswith(("import", "from"))
    ]
    assert calls[0].startswith("cj.configure_cpu()"), calls[0]


def test_help_csid_jax_warns_of_float64_and_names_real_entry_points():
    import csid_jax

    doc = csid_jax.__doc__
    assert "WARNING: importing csid_jax turns on float64" in doc and "jax_enable_x64" in doc
    for name in (
        "Scenario",
        "performance_index",
        "Problem",
        "minimize",
        "starting_point",
        "simulate",
        "slew_check",
    ):
        assert f"{name}" in doc and hasattr(csid_jax, name), name


def test_the_durations_tool_sums_each_file_and_names_every_outcome(tmp_path):
    durations = _tool("durations")
    report = tmp_path / "junit.xml"
    report.write_text(
        '<testsuites><testsuite name="pytest">'
        '<testcase classname="tests.test_a" name="test_one" time="1.5"/>'
        '<testcase classname="tests.test_a" name="test_two" time="2.0"><failure message="x"/></testcase>'
        '<testcase classname="tests.test_b" name="test_three[p]" time="0.25"><skipped/></testcase>'
        "</testsuite></testsuites>"
    )
    text = durations.table(durations.read(str(report)), "here")
    assert "3 tests (1 failed, 1 passed, 1 skipped); 4 test-seconds in all" in text
    assert "| `tests/test_a.py` | 2 | 3.5 |" in text and "| `tests/test_b.py` | 1 | 0.2 |" in text
    lines = text.splitlines()
    assert lines.index("| `tests/test_a.py::test_two` | 2.0 | failed |") < lines.index(
        "| `tests/test_a.py::test_one` | 1.5 | passed |"
    )  # slowest first
