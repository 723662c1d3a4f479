"""Fill, or check, the measured figures that README.md and the docs pages quote.

    python tools/figures.py            # write docs/figures.toml's figures into every span
    python tools/figures.py --check    # exit 1, listing each disagreement

A page quotes a figure as `<!-- fig:NAME -->TEXT<!-- /fig -->` (invisible on GitHub and
on the docs site); `docs/figures.toml` holds each figure's text and where it was measured.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPAN = re.compile(r"<!-- fig:(\w+) -->(.*?)<!-- /fig -->")


def load(root: Path = ROOT) -> dict[str, dict]:
    return tomllib.loads((root / "docs" / "figures.toml").read_text())["figures"]


def pages(root: Path = ROOT) -> list[Path]:
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def measured(figure: dict, root: Path = ROOT) -> str | None:
    """The figure's text as its measurement file gives it, or None without a file."""
    if "file" not in figure:
        return None
    text = (root / figure["file"]).read_text()
    if "key" in figure:
        value = json.loads(text)
        for part in figure["key"].split("."):
            value = value[part]
        return figure["format"].format(value)
    match = re.search(figure["pattern"], text)
    if match is None:
        return f"<no match of {figure['pattern']!r}>"
    return match.group(1) + (f" {figure['unit']}" if "unit" in figure else "")


def problems(root: Path = ROOT) -> list[str]:
    """Every disagreement: a span that differs from the file or names no figure, a figure
    that its measurement file no longer gives, a figure no page quotes."""
    figures, found, used = load(root), [], set()
    for name, figure in figures.items():
        if not figure.get("source"):
            found.append(f"docs/figures.toml: {name} has no source")
        got = measured(figure, root)
        if got is not None and got != figure["text"]:
            found.append(
                f"docs/figures.toml: {name} is {figure['text']!r} but {figure['file']} gives {got!r}"
            )
    for page in pages(root):
        for number, line in enumerate(page.read_text().splitlines(), 1):
            for match in SPAN.finditer(line):
                name, text = match.groups()
                where = f"{page.relative_to(root)}:{number}"
                if name not in figures:
                    found.append(f"{where}: no figure {name!r} in docs/figures.toml")
                elif text != figures[name]["text"]:
                    found.append(
                        f"{where}: {name} reads {text!r}, docs/figures.toml has {figures[name]['text']!r}"
                    )
                used.add(name)
    found += [
        f"docs/figures.toml: {name} is quoted on no page" for name in figures if name not in used
    ]
    return found


def fill(root: Path = ROOT) -> list[Path]:
    """Write each figure's text into its spans; returns the pages changed."""
    figures, changed = load(root), []
    for page in pages(root):
        old = page.read_text()
        new = SPAN.sub(
            lambda m: (
                f"<!-- fig:{m[1]} -->{figures[m[1]]['text']}<!-- /fig -->"
                if m[1] in figures
                else m[0]
            ),
            old,
        )
        if new != old:
            page.write_text(new)
            changed.append(page)
    return changed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python tools/figures.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--check", action="store_true", help="change nothing; exit 1 on any disagreement"
    )
    args = parser.parse_args(argv)
    if not args.check:
        for page in fill():
            print(f"updated {page.relative_to(ROOT)}")
    found = problems()
    for line in found:
        print(line, file=sys.stderr)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
