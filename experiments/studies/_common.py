"""What every study shares: its settings, its runs and evaluations, its outputs.

A study's plan (each study's `Plan`: its grid, budgets and cases) is given to its `run`;
each study defines `PLANS["full"]` and `PLANS["quick"]` (`--quick`), and the tests build
smaller ones. Its optimizations are [`experiments.engine.tasks.Run`][]s, run by
[`optimize`][] with their files in `<folder>/runs/`, and its simulations go through
[`compute`][] with their values in `<folder>/values.json`: a rerun with the same
settings reuses both, so an interrupted study continues where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import csid_jax as cj

from ..engine import cluster
from ..engine.results import ResultsError, Values, write_text_atomic
from ..engine.tasks import Run, RunResult, Store


@dataclasses.dataclass
class StudySettings:
    """`folder`: where the study writes; `scenario`: the base spacecraft (`--scenario`,
    default the paper's); `scenario_source`: where it came from, for the report;
    `scenario_path`: its `--scenario` file, None for the paper's;
    `progress`: show bars; `failures`: what failed (the study lists it in its outputs;
    the command exits 1)."""

    folder: Path
    scenario: cj.Scenario
    scenario_source: str = "the paper's spacecraft (nominal Scenario)"
    scenario_path: Path | None = None
    progress: bool = True
    failures: list[str] = dataclasses.field(default_factory=list)


def optimize(client, settings: StudySettings, runs: list[Run], what: str) -> dict[str, RunResult]:
    """Run `runs` (`cluster.run_all`), continuing or reusing the saved run of each that
    has the same settings (a saved run of other settings, or a file that cannot be read,
    is run again and replaced). **Returns:** the finished results by key; each failure is
    added to `settings.failures` as "<what> <key>: <error>" (`what`: "orbit: optimization")."""
    store = Store(settings.folder / "runs")
    saved = {}
    for run in runs:
        try:
            result = store.read(run.key)
        except ResultsError:
            continue
        if result is not None and result.record is not None and not result.run.differences(run):
            saved[run.key] = result
    results = cluster.run_all(
        client, runs, store, saved=saved, progress=settings.progress, noun="run"
    )
    for key, result in results.items():
        if result.failure is not None:
            settings.failures.append(f"{what} {key}: {result.failure['error']}")
    return {key: result for key, result in results.items() if result.finished}


def compute(
    client, settings: StudySettings, function, specs: list[dict], *, errors: bool = False
) -> list:
    """`cluster.compute` of `specs`, the values kept in `<folder>/values.json`; **raises**
    the error of the first task that failed (after saving the others), unless `errors`:
    then a failed task's value is its exception."""
    values = Values.load(settings.folder / "values.json")
    known = len(values.values)
    out = cluster.compute(client, function, specs, values)
    if len(values.values) > known:
        values.save()
    for value in out:
        if isinstance(value, Exception) and not errors:
            raise value
    return out


def kept(folder: Path) -> str:
    """What a stopped study leaves in `folder`, in words: its finished runs, the runs saved
    at their last iteration (a rerun continues them) and the simulations in values.json."""
    store = Store(folder / "runs")
    finished = partial = 0
    for key in store.keys():
        try:
            result = store.read(key)
        except ResultsError:
            continue  # unreadable: the rerun runs it again
        if result is not None and result.record is not None:
            finished, partial = (
                (finished + 1, partial) if result.finished else (finished, partial + 1)
            )
    try:
        values = len(Values.load(folder / "values.json").values)
    except ResultsError:
        values = 0
    return (
        f"{folder} keeps {finished} finished run(s) and {partial} saved at their last iteration (runs/), "
        f"and {values} simulation value(s) (values.json)"
    )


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


def areas_figure(
    settings: StudySettings, designs: dict, filename: str, title: str | None = None
) -> Path:
    """The area ratios of `designs` (label -> xi, root first) as steps per section, saved
    as `filename` in the study folder."""
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for label, xi in designs.items():
        ax.step(np.arange(1, len(xi) + 1), xi, where="mid", label=label)
    ax.set_xlabel("section (1 = root)")
    ax.set_ylabel("area ratio xi")
    if title:
        ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return save_figure(fig, settings, filename)
