"""The documentation site builds under `mkdocs build --strict` (a broken link, an
unresolved cross-reference or a page missing from the nav is an error), and the API
reference renders the docstrings. Needs the `dev` extra (mkdocs-material, mkdocstrings)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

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
    public = [n for n in vars(csid_jax) if not n.startswith("_") and not isinstance(getattr(csid_jax, n), types.ModuleType)]
    missing = [n for n in public if f"::: csid_jax.{n}\n" not in pages]
    assert not missing, f"not in docs/api/*.md: {missing}"
