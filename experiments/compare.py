"""Compare optimizers: one Markdown table of the cases found in several sweep folders.

    python -m experiments.compare results results_bfgs results_paper [--cases 1,3] [--out table.md]

Each folder is the `--out` of a `python -m experiments.sweep --optimizer ...` run; every
`case_<id>.json` in it becomes a row (iterations, J-only and J + gradient evaluations, stopping
reason, final J and projected-gradient norm, optimizer wall time), sorted by case.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .results import ResultsError, read_folder, write_text_atomic


def _case_key(row: dict):
    base, _, suffix = row["case"].partition("-")
    return (int(base), suffix, row["optimizer"])


def load_rows(folders: list[Path], cases: set[str] | None = None) -> list[dict]:
    """One row per case file in `folders` (only `cases`, when given)."""
    rows = []
    for folder in folders:
        results = read_folder(folder)
        if not results:
            raise ResultsError(f"{folder}: no case_*.json files (is it a sweep's --out folder?)")
        for cid, result in results.items():
            if (cases is not None and cid not in cases) or result.record is None:
                continue  # not asked for, or failed before its first iteration
            rec = result.record
            rows.append(
                {
                    "case": cid,
                    "constraints": result.settings.constraints,
                    "optimizer": result.settings.optimizer,
                    "iterations": rec["iteration"],
                    "values": rec["n_values"],
                    "gradients": rec["n_gradients"],
                    "failures": rec["n_failures"],
                    "reason": ("failed: " + result.failure["error"]) if result.failure else (rec["reason"] or "running"),
                    "J0": rec["history"][0]["f"],
                    "Jf": rec["history"][-1]["f"],
                    "pg_norm": rec["history"][-1]["pg_norm"],
                    "wall": rec["elapsed"],
                    "gtol": result.settings.gtol,
                }
            )
    return sorted(rows, key=_case_key)


def markdown_table(rows: list[dict]) -> str:
    lines = [
        "| case | set | optimizer | iterations | J-only evaluations | J + gradient evaluations | failed sims | stop | J0 | Jf | pg norm (gtol) | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['constraints']} | {r['optimizer']} | {r['iterations']} | {r['values']} | "
            f"{r['gradients']} | {r['failures']} | {r['reason']} | {r['J0']:.4f} | {r['Jf']:.4f} | "
            f"{r['pg_norm']:.2e} ({r['gtol']:g}) | {r['wall']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.compare", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("folders", nargs="+", type=Path, help="sweep output folders")
    p.add_argument("--cases", default=None, help="comma-separated case ids to keep (default: all)")
    p.add_argument("--out", type=Path, default=None, help="write the table here (default: print it)")
    return p


def main(argv=None):
    args = make_parser().parse_args(argv)
    cases = None if args.cases is None else {c.strip() for c in args.cases.split(",") if c.strip()}
    table = markdown_table(load_rows(args.folders, cases))
    if args.out is None:
        print(table, end="")
    else:
        write_text_atomic(args.out, table)
    return table


if __name__ == "__main__":
    main()
