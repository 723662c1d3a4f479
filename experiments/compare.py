"""Compare optimizers: one Markdown table of the cases found in several sweep folders.

    python -m experiments.compare results results_bfgs results_paper [--cases 1,3] [--out table.md]

Each folder is the `--out` of a `python -m experiments.sweep --optimizer ...` run; every
`case_<id>.json` in it becomes a row (iterations, J-only and J + gradient evaluations, stopping
reason, final J and projected-gradient norm, optimizer wall time), sorted by case. A case
that failed before its first iteration is a row too, its stop "failed: <error>". Exit
status 2, with one line, for a folder given twice, a folder without case files, or a case
of --cases that is unknown or in none of the folders.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .cases import case_order, read_folder
from .engine.results import ResultsError, write_text_atomic
from .engine.tasks import RunResult
from .paper import get_case


def _case_key(row: dict):
    return (*case_order(row["case"]), row["optimizer"] or "")


def _check_folders(folders: list[Path]) -> None:
    """**Raises** `ResultsError` when a folder is given twice (its rows would be doubled)."""
    seen: dict[Path, Path] = {}
    for folder in folders:
        key = Path(folder).resolve()
        if key in seen:
            if str(seen[key]) == str(folder):
                raise ResultsError(f"folder {folder} is given twice; give each folder once.")
            raise ResultsError(
                f"folders {seen[key]} and {folder} are the same folder; give each folder once."
            )
        seen[key] = folder


def _failed_row(result: RunResult) -> dict:
    """The row of a case without an optimizer record (it failed before its first iteration)."""
    run = result.run
    return {
        "case": result.key,
        "constraints": run.constraints,
        "optimizer": run.optimizer,
        **dict.fromkeys(
            ("iterations", "values", "gradients", "failures", "J0", "Jf", "pg_norm", "wall"), None
        ),
        "reason": ("failed: " + result.failure["error"]) if result.failure else "not started",
        "gtol": run.gtol,
    }


def load_rows(folders: list[Path], cases: set[str] | None = None) -> list[dict]:
    """One row per case file in `folders` (only `cases`, when given); **raises**
    `ResultsError` for a folder given twice or without case files, and for a case of
    `cases` in none of the folders."""
    _check_folders(list(folders))
    rows = []
    found = set()
    for folder in folders:
        results = read_folder(folder)
        if not results:
            raise ResultsError(f"{folder}: no case_*.json files (is it a sweep's --out folder?)")
        for cid, result in results.items():
            if cases is not None and cid not in cases:
                continue
            found.add(cid)
            if result.record is None:
                rows.append(_failed_row(result))
                continue
            rec = result.record
            rows.append(
                {
                    "case": cid,
                    "constraints": result.run.constraints,
                    "optimizer": result.run.optimizer,
                    "iterations": rec["iteration"],
                    "values": rec["n_values"],
                    "gradients": rec["n_gradients"],
                    "failures": rec["n_failures"],
                    "reason": ("failed: " + result.failure["error"])
                    if result.failure
                    else (rec["reason"] or "running"),
                    "J0": rec["history"][0]["f"],
                    "Jf": rec["history"][-1]["f"],
                    "pg_norm": rec["history"][-1]["pg_norm"],
                    "wall": rec["elapsed"],
                    "gtol": result.run.gtol,
                }
            )
    absent = sorted(set(cases or ()) - found, key=case_order)
    if absent:
        raise ResultsError(
            f"--cases: case(s) {', '.join(absent)} in none of the folders {', '.join(map(str, folders))}; "
            "give cases that these sweeps ran."
        )
    return sorted(rows, key=_case_key)


def _cell(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def markdown_table(rows: list[dict]) -> str:
    lines = [
        "| case | set | optimizer | iterations | J-only evaluations | J + gradient evaluations | failed sims | stop | J0 | Jf | pg norm (gtol) | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {_cell(r['constraints'], '')} | {_cell(r['optimizer'], '')} | {_cell(r['iterations'], '')} | "
            f"{_cell(r['values'], '')} | {_cell(r['gradients'], '')} | {_cell(r['failures'], '')} | {r['reason']} | "
            f"{_cell(r['J0'], '.4f')} | {_cell(r['Jf'], '.4f')} | {_cell(r['pg_norm'], '.2e')} ({_cell(r['gtol'], 'g')}) | "
            f"{_cell(r['wall'], '.0f')} |"
        )
    return "\n".join(lines) + "\n"


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.compare",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("folders", nargs="+", type=Path, help="sweep output folders")
    p.add_argument("--cases", default=None, help="comma-separated case ids to keep (default: all)")
    p.add_argument(
        "--out", type=Path, default=None, help="write the table here (default: print it)"
    )
    return p


def main(argv=None) -> int:
    """The command line; **returns** the exit status (0: table written, 2: bad input)."""
    parser = make_parser()
    args = parser.parse_args(argv)
    cases = None if args.cases is None else {c.strip() for c in args.cases.split(",") if c.strip()}
    if cases is not None and not cases:
        parser.error(
            "--cases is empty; give case ids such as 1,3,7-mass (or leave it out for every case)"
        )
    for cid in sorted(cases or (), key=case_order):
        try:
            get_case(cid)
        except ValueError as error:
            print(f"error: --cases: {error}")
            return 2
    try:
        table = markdown_table(load_rows(args.folders, cases))
    except ResultsError as error:
        print(f"error: {error}")
        return 2
    if args.out is None:
        print(table, end="")
    else:
        write_text_atomic(args.out, table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
