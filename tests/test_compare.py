"""`python -m experiments.compare` on hand-made sweep folders: every case a row (a failed
one too), and bad input (an unknown or absent case, a folder twice) refused with one line."""

from experiments import compare
from experiments.cases import RunOptions, case_run, store
from experiments.engine.tasks import RunResult

from .test_report import case


def folders(tmp_path):
    """Folder a: case 1 finished, case 5 failed before its first iteration; b: case 1."""
    a, b = tmp_path / "a", tmp_path / "b"
    store(a).write(case("1"))
    store(a).write(
        RunResult(
            case_run("5", RunOptions(max_iter=2)),
            failure={"error": "KeyError: 'z'", "traceback": ""},
        )
    )
    store(b).write(case("1"))
    return a, b


def test_every_case_is_a_row_a_failed_one_too(tmp_path, capsys):
    a, b = folders(tmp_path)
    rows = compare.load_rows([a, b])
    assert [r["case"] for r in rows] == ["1", "1", "5"]
    assert rows[2]["reason"] == "failed: KeyError: 'z'" and rows[2]["constraints"] == "CC"
    assert compare.main([str(a), str(b), "--cases", "5"]) == 0
    table = capsys.readouterr().out
    assert (
        table.count("\n") == 3
        and "| 5 | CC | gauss-newton | - | - | - | - | failed: KeyError: 'z' | - | - | - (0.001) | - |"
        in table
    )
    out = tmp_path / "table.md"
    assert compare.main([str(a), "--out", str(out)]) == 0 and out.read_text().count("\n") == 4


def test_an_unknown_or_absent_case_is_an_error_naming_it(tmp_path, capsys):
    a, b = folders(tmp_path)
    assert compare.main([str(a), str(b), "--cases", "1,99"]) == 2
    said = capsys.readouterr().out
    assert said.count("\n") == 1 and said.startswith("error: --cases: Unknown case '99'")
    assert compare.main([str(a), str(b), "--cases", "1,4,7-mass"]) == 2
    said = capsys.readouterr().out
    assert (
        said.count("\n") == 1
        and "case(s) 4, 7-mass in none of the folders" in said
        and "| case |" not in said
    )


def test_a_folder_given_twice_is_refused(tmp_path, capsys):
    a, b = folders(tmp_path)
    assert compare.main([str(a), str(b), str(a)]) == 2
    assert capsys.readouterr().out == f"error: folder {a} is given twice; give each folder once.\n"
    assert compare.main([str(a), str(a / ".." / "a")]) == 2
    assert "are the same folder" in capsys.readouterr().out
    assert compare.main([str(a), str(tmp_path / "empty")]) == 2
    assert "no case_*.json files" in capsys.readouterr().out
