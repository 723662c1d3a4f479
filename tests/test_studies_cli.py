"""The studies' entry point: its help and its refusals (nothing is computed)."""

import pytest

from experiments.studies import STUDIES, cli

pytestmark = pytest.mark.slow  # the studies' command in subprocesses


def test_help_lists_every_study_with_the_defaults(capsys):
    with pytest.raises(SystemExit) as exit:
        cli.main(["--help"])
    assert exit.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: python -m experiments.studies")
    assert all(name in text for name in STUDIES) and "(default: results/studies)" in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["nonsense"], "invalid choice"),
        (["orbit", "--jobs", "0"], "--jobs must be at least 1"),
        (["paper-check", "--scenario", "x.toml"], "paper-check evaluates the paper's own spacecraft"),
    ],
)
def test_refusals_exit_2_naming_why(argv, message, capsys):
    with pytest.raises(SystemExit) as exit:
        cli.main(argv)
    assert exit.value.code == 2 and message in capsys.readouterr().err


def test_a_bad_scenario_file_is_refused_before_any_cluster(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("hub_mass = 'heavy'\n")
    assert cli.main(["orbit", "--scenario", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "hub_mass" in err


def test_a_bad_uncertain_table_is_refused_before_any_cluster(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('hub_mass = 150.0\n[uncertain.density]\ndistribution = "normal"\nspread = 0.03\nrelative = true\n')
    assert cli.main(["robust", "--quick", "--scenario", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "[uncertain]" in err and "density" in err and "without truncation" in err
    assert not (tmp_path / "out").exists()
