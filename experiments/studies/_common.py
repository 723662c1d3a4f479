"""What every study shares: its settings and its outputs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import csid_jax as cj

from ..results import write_text_atomic


@dataclasses.dataclass
class StudySettings:
    """`quick`: the reduced version (<= 3 min on 2 cores); `smoke`: the tests' version
    (smaller still: a couple of grid points, a short horizon, few iterations; its numbers
    mean nothing, it runs every code path in well under a minute); `folder`: where the study
    writes; `scenario`: the base spacecraft (`--scenario`, default the paper's);
    `scenario_source`: where it came from, for the report; `progress`: show bars;
    `failures`: what failed (the study lists it in its outputs; the command exits 1)."""

    quick: bool
    folder: Path
    scenario: cj.Scenario
    scenario_source: str = "the paper's spacecraft (nominal Scenario)"
    progress: bool = True
    smoke: bool = False
    failures: list[str] = dataclasses.field(default_factory=list)


def write_outputs(settings: StudySettings, name: str, data: dict, markdown: str) -> list[Path]:
    """Write `<name>.json` and `<name>.md` into the study folder; **returns** their paths."""
    settings.folder.mkdir(parents=True, exist_ok=True)
    json_path = settings.folder / f"{name}.json"
    md_path = settings.folder / f"{name}.md"
    write_text_atomic(json_path, json.dumps(data, indent=1, default=float))
    write_text_atomic(md_path, markdown)
    return [json_path, md_path]


def save_figure(fig, settings: StudySettings, filename: str) -> Path:
    """Save a matplotlib figure into the study folder (and close it)."""
    import matplotlib.pyplot as plt

    settings.folder.mkdir(parents=True, exist_ok=True)
    path = settings.folder / filename
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path
