"""A design saved with its scenario: [`save_design`][csid_jax.save_design] and
[`load_design`][csid_jax.load_design], one JSON file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._optimizers._optimizer import StopReason
from .._optimizers._record import OptimizationRecord
from ._scenario import Scenario
from ._scenario_file import scenario_from_mapping, scenario_to_mapping

_FORMAT = "csid_jax design"
_VERSION = 1


class SavedDesign(NamedTuple):
    """What [`load_design`][csid_jax.load_design] returns."""

    gamma: np.ndarray
    """The design `(scenario.n_design,)` in physical units: the area ratios, then the gains."""
    scenario: Scenario
    """The scenario it was saved with, every field as it was (weights included)."""
    record: OptimizationRecord | None
    """The optimization record saved with it, or None."""


def save_design(path, gamma, scenario: Scenario, record: OptimizationRecord | None = None) -> Path:
    """Write `gamma` (physical units, `(scenario.n_design,)`), its `scenario` (every field,
    so the calibrated weights of J too) and optionally the `record` of the run that found
    it to the JSON file `path`; returns the path. `load_design(path)` gives all three back
    exactly (floats are written with all their digits).

    **Raises:** `TypeError` for a scenario that is not a concrete `cj.Scenario`,
    `ValueError` for a gamma of the wrong shape or not finite.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(
            f"save_design: scenario must be a csid_jax.Scenario, got {type(scenario).__name__}."
        )
    layout = scenario.design
    layout.check(gamma, "save_design: gamma")
    values = np.asarray(gamma, dtype=float)
    if record is not None and not isinstance(record, OptimizationRecord):
        raise TypeError(
            f"save_design: record must be a csid_jax.OptimizationRecord or None, got {type(record).__name__}."
        )
    content = {
        "format": _FORMAT,
        "version": _VERSION,
        "names": list(layout.names),
        "gamma": [float(v) for v in values],
        "scenario": scenario_to_mapping(scenario),
        "record": None if record is None else _plain(dict(record)),
    }
    path = Path(path)
    path.write_text(json.dumps(content, indent=1) + "\n")
    return path


def load_design(path) -> SavedDesign:
    """The design, scenario and record that [`save_design`][csid_jax.save_design] wrote to
    `path` (a `SavedDesign`: `gamma`, `scenario`, `record`).

    **Raises:** `FileNotFoundError` if `path` does not exist; `ValueError` naming the file
    if it is not such a design file or its design does not fit its scenario.
    """
    path = Path(path)
    try:
        content = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"Design file {path} does not exist.") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"Design file {path} is not JSON ({error}).") from None
    if not isinstance(content, dict) or content.get("format") != _FORMAT:
        raise ValueError(
            f"Design file {path} is not a csid_jax design (written by cj.save_design)."
        )
    if content.get("version") != _VERSION:
        raise ValueError(
            f"Design file {path}: version {content.get('version')!r}, this csid_jax reads {_VERSION}."
        )
    scenario = scenario_from_mapping(content["scenario"], source=f"Design file {path}")
    gamma = np.asarray(content["gamma"], dtype=float)
    if gamma.shape != (scenario.design.size,) or list(content.get("names", [])) != list(
        scenario.design.names
    ):
        raise ValueError(
            f"Design file {path}: its design {content.get('names')} does not fit its scenario's layout "
            f"{list(scenario.design.names)}."
        )
    record = content.get("record")
    if record is not None:
        record = OptimizationRecord(record)
        if record.get("reason") is not None:  # JSON holds the plain string
            record["reason"] = StopReason(record["reason"])
    return SavedDesign(gamma, scenario, record)


def _plain(value):
    """`value` with numpy scalars and arrays as JSON's numbers and lists."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value
