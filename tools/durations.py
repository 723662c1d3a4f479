"""Every test's duration from a pytest JUnit XML report, as the markdown table that
docs/data/ keeps (per file, then per test, slowest first).

    python -m pytest --junitxml=junit.xml
    python tools/durations.py junit.xml "how it was run" > docs/data/test_durations.md

A test's time includes its setup and teardown (module fixtures are charged to the first
test of the file that builds them), as pytest's JUnit report gives it."""

from __future__ import annotations

import argparse
import collections
import xml.etree.ElementTree as ET


def read(path: str) -> list[tuple[str, str, float, str]]:
    """`(file, test, seconds, outcome)` of every test case in the report."""
    out = []
    for case in ET.parse(path).getroot().iter("testcase"):
        module = case.get("classname", "")
        file = "tests/" + module.split(".")[1] + ".py" if module.startswith("tests.") else module
        outcome = (
            "failed"
            if case.find("failure") is not None or case.find("error") is not None
            else ("skipped" if case.find("skipped") is not None else "passed")
        )
        out.append((file, case.get("name", ""), float(case.get("time") or 0.0), outcome))
    return out


def table(cases: list[tuple[str, str, float, str]], title: str) -> str:
    per_file = collections.defaultdict(float)
    counts = collections.Counter()
    for file, _, seconds, _ in cases:
        per_file[file] += seconds
        counts[file] += 1
    outcomes = collections.Counter(c[3] for c in cases)
    lines = [
        f"# Test durations: {title}",
        "",
        f"{len(cases)} tests ({', '.join(f'{n} {k}' for k, n in sorted(outcomes.items()))}); "
        f"{sum(per_file.values()):.0f} test-seconds in all (summed over the workers).",
        "",
        "| file | tests | seconds |",
        "|---|---:|---:|",
        *(
            f"| `{f}` | {counts[f]} | {s:.1f} |"
            for f, s in sorted(per_file.items(), key=lambda kv: -kv[1])
        ),
        "",
        "| test | seconds | outcome |",
        "|---|---:|---|",
        *(f"| `{f}::{n}` | {s:.1f} | {o} |" for f, n, s, o in sorted(cases, key=lambda c: -c[2])),
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", help="pytest's --junitxml file")
    parser.add_argument("title", help="how the tests were run (machine, command)")
    args = parser.parse_args(argv)
    print(table(read(args.report), args.title), end="")


if __name__ == "__main__":
    main()
