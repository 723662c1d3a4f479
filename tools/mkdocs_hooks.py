"""MkDocs hooks: the Scenario API page's table of fields, defaults and units, generated
from `csid_jax.scenario_fields()` and the Scenario docstring at every build, so it cannot
drift from the code."""

from __future__ import annotations

import inspect
import math
import re

MARKER = "<!-- scenario-fields -->"


def _descriptions(doc: str) -> dict[str, str]:
    """Field name -> the docstring's first clause about it (its symbol and unit).

    Reads the two forms the Scenario docstring uses: "`a`, `b`: text." (one text for
    every name in the group) and "`a` (text)"."""
    text = " ".join(doc.split())
    found: dict[str, str] = {}
    for match in re.finditer(r"((?:`\w+`(?:, )?)+)(?: \(static\))?(: |\s\()", text):
        names = re.findall(r"`(\w+)`", match.group(1))
        rest, parenthesised = text[match.end() :], match.group(2) != ": "
        depth, end = 0, len(rest)
        for i, char in enumerate(rest):
            if char == "(":
                depth += 1
            elif char == ")":
                depth -= 1
                if depth < 0:  # the end of the "`a` (text)" form
                    end = i
                    break
            elif depth == 0 and char in ".;:" and rest[i + 1 : i + 2] in (" ", ""):
                # A sentence, or the first clause of the "`a`: text" form, ends here.
                if char == "." or not parenthesised or char == ";":
                    end = i
                    break
        clause = rest[:end].strip()
        for name in names[-1:] if parenthesised else names:  # "`a`, `b` (text)": text is b's
            found.setdefault(name, clause.replace("|", "\\|"))
    return found


def _default(name: str, value, rule) -> str:
    if rule == "modes":
        return "zeros `(n_modes,)`"
    if isinstance(value, float):
        quarter = value / (math.pi / 4)
        if value != 0 and abs(quarter - round(quarter)) < 1e-12:
            k = round(quarter)
            sign = "-" if k < 0 else ""
            k = abs(k)
            frac = {1: "pi/4", 2: "pi/2", 4: "pi"}.get(k, f"{k} pi/4")
            return f"`{sign}{frac}` ({value:.6g})"
        return f"`{value:.10g}`"
    return f"`{value!r}`"


def scenario_table() -> str:
    """The Markdown table of every Scenario field: default, allowed values, description."""
    import csid_jax as cj

    fields = cj.scenario_fields()
    described = _descriptions(inspect.getdoc(cj.Scenario))
    rows = [
        "| field | default | allowed | symbol, unit (from the docstring below) |",
        "|---|---|---|---|",
    ]
    for name, default, rule, _ in (f for f in fields if not f.static):
        if name not in described:
            raise ValueError(
                f"docs hook: Scenario.{name} has no description in the Scenario docstring."
            )
        allowed = "array, finite" if rule == "modes" else rule
        note = " (calibrated, see `calibrate_weights`)" if name in ("w_q", "w_r", "w_s") else ""
        rows.append(
            f"| `{name}` | {_default(name, default, rule)}{note} | {allowed} | {described[name]} |"
        )
    for name, default, allowed, _ in (f for f in fields if f.static):
        if isinstance(allowed, int):
            allowed_text = f"int >= {allowed}"
        else:
            allowed_text = ", ".join(f"`{v!r}`" for v in allowed)
        rows.append(
            f"| `{name}` (static) | {_default(name, default, None)} | {allowed_text} | {described.get(name, '-')} |"
        )
    return "\n".join(rows)


def on_page_markdown(markdown, page, config, files):
    if MARKER in markdown:
        return markdown.replace(MARKER, scenario_table())
    return markdown
