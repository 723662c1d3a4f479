"""Scenarios from TOML files: bring your own spacecraft (see `load_scenario`)."""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .._model import model_names, model_of
from .._performance._starting_point import starting_point
from ._scenario import Scenario

# Angles a file may give in degrees instead, converted to the field in radians.
_DEGREES = {
    "slew_angle_deg": "slew_angle",
    "theta0_deg": "theta0",
    "roll0_deg": "roll0",
    "pitch0_deg": "pitch0",
}
_EXTRAS = (
    "model",
    "altitude",
    "calibrate_weights",
    "uncertain",
    "angles_beyond_turn",
    "appendage",
    *_DEGREES,
)


def _models() -> dict:
    """The models a file may name (`model = "spatial"`), from the model registry: name ->
    (scenario class, float fields, static fields)."""
    return {name: (cls, *cls.field_rules()) for name, cls in model_names().items()}


# Float fields given as lists: their length.
_LISTS = {"modes": "n_modes", "modes_out": "n_modes_out", "axis": "3"}
_WEIGHTS = ("w_q", "w_r", "w_s")


def load_scenario(path, verbose: bool = True) -> Scenario:
    """The [`Scenario`][csid_jax.Scenario] of the TOML file `path`: reading the file, and,
    unless it gives the weights of J, **calibrating them with one simulation** (about a
    minute or two on a 2-core machine the first time, most of it compiling; a line is
    printed meanwhile unless `verbose=False`).

    The file is a table of Scenario fields (SI units, radians); fields left out keep their
    nominal values. For example:

    ```toml
    hub_mass = 300.0           # kg
    beam_length = 30.0         # m
    eta0 = [0.0, 0.0, 0.0]     # n_modes values
    n_modes = 3                # an int field takes an int, not 3.0
    altitude = 500e3           # m above EARTH_RADIUS, instead of orbit_radius
    calibrate_weights = true   # instead of w_q, w_r, w_s
    ```

    Angles are in radians; `slew_angle` or `theta0` beyond +-2 pi is refused as a likely
    unit mistake (-30 for -30 degrees), unless the file says `angles_beyond_turn = true`
    (radians beyond a full turn are meant). For degrees write `slew_angle_deg` or `theta0_deg`
    instead (not both forms of one angle): they are converted to radians, any size.

    `model = "spatial"` makes it a [`SpatialScenario`][csid_jax.SpatialScenario] (the
    3-D model), whose own fields it may then give (`slew_axis = [0.0, 1.0, 0.0]`,
    `roll0_deg`, `pitch0_deg`, `eta0_out`, ...); the default is `"planar"`.

    Two more keys are not fields: `altitude` (m, exclusive with `orbit_radius`; see
    [`Scenario.at_altitude`][csid_jax.Scenario.at_altitude]) and `calibrate_weights`
    (exclusive with `w_q`, `w_r`, `w_s`: sets them as [`starting_point`][csid_jax.starting_point]
    does, so that each integral term of J is 111.73/3 at the uniform areas with
    [`starting_gains`][csid_jax.starting_gains], from one simulation of the scenario).

    An `[uncertain]` table declares uncertain fields for robust design; `load_scenario`
    skips it and [`load_uncertainty`][csid_jax.load_uncertainty] reads it.

    With `model = "appendages"` ([`AppendageScenario`][csid_jax.AppendageScenario]) each
    `[[appendage]]` table is one [`Appendage`][csid_jax.Appendage]: `name`, `mount` and
    `axis` (3 numbers, hub axes, m), optionally `bending`, `areas`, `tip_actuator`, its
    beam's fields and `eta0`, `eta_rate0`; no table means the one-beam spacecraft.

    A file describes your own spacecraft, so it follows the own-spacecraft recipe unless
    it says otherwise ([`scenario_file_defaults`][csid_jax.scenario_file_defaults]):
    `reference` defaults to `"design"` (not `"nominal"` as in `Scenario()`: the reference
    performs the commanded slew for every design; write `reference = "nominal"` for the
    paper's fixed torque), and a file that gives none of `w_q`, `w_r`, `w_s` is calibrated
    (`calibrate_weights = false` keeps the paper's weights).

    **Raises:** `FileNotFoundError` if `path` does not exist; `ValueError` naming the file
    (and the key, where one is at fault) for a file that is not UTF-8 TOML, an unknown
    key, a value of the wrong type or out of range.
    """
    path = Path(path)
    mapping = read_toml(path, "Scenario file")
    return scenario_from_mapping(
        scenario_file_defaults(mapping), source=f"Scenario file {path}", verbose=verbose
    )


def read_toml(path: Path, what: str) -> dict:
    """The table of the TOML file `path`; **raises** `FileNotFoundError` or `ValueError`
    naming `what` ("Scenario file") and the file."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} {path} does not exist.") from None
    except OSError as error:
        raise ValueError(f"{what} {path}: cannot read it ({error.strerror or error}).") from None
    try:
        mapping = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as error:
        raise ValueError(
            f"{what} {path} is not UTF-8 text ({error.reason} at byte {error.start})."
        ) from None
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{what} {path} is not valid TOML: {error}.") from None
    return mapping


def scenario_file_defaults(mapping: Mapping) -> dict:
    """`mapping` (a scenario file's table) with the defaults of a file, which describes a
    spacecraft of the user's own and so follows the own-spacecraft recipe
    ([`starting_point`][csid_jax.starting_point]) unless it says otherwise:
    `reference = "design"` (every design performs the commanded slew) and, when it gives
    none of w_q, w_r, w_s, `calibrate_weights = true`. `load_scenario(path)` is
    `scenario_from_mapping(scenario_file_defaults(table))` of the file's table."""
    if not isinstance(mapping, Mapping):
        return mapping  # scenario_from_mapping names the error
    defaults = {"reference": "design"}
    if not any(w in mapping for w in _WEIGHTS):
        defaults["calibrate_weights"] = True
    return {**defaults, **mapping}


def scenario_from_mapping(
    mapping: Mapping, source: str = "scenario mapping", verbose: bool = False
) -> Scenario:
    """The [`Scenario`][csid_jax.Scenario] of `mapping`: Scenario field names to values
    (numbers for the floats, lists of `n_modes` numbers for `eta0` and `eta_rate0`, ints,
    bools and strings for the static fields), plus the optional `altitude` (m),
    `calibrate_weights` (bool), `slew_angle_deg` and `theta0_deg` (degrees, instead of
    the field in radians; `slew_angle` and `theta0` themselves must lie within +-2 pi,
    unless `angles_beyond_turn = true` says that radians beyond a full turn are meant).

    `source` names the mapping in error messages (`load_scenario` passes the file);
    `verbose` prints a line before calibrating the weights (one simulation: minutes the
    first time, as it compiles).
    **Raises:** `ValueError` naming `source` and the key at fault.
    """
    if not isinstance(mapping, Mapping):
        raise ValueError(
            f"{source} must be a table of Scenario fields, got {type(mapping).__name__}."
        )
    model = mapping.get("model", "planar")
    if not isinstance(model, str) or model not in _models():
        raise ValueError(
            f"{source}: model must be one of {', '.join(map(repr, _models()))}, got {_describe(model)}."
        )
    cls, floats, statics = _models()[model]
    fields = {**floats, **statics}
    unknown = [k for k in mapping if k not in fields and k not in _EXTRAS]
    if unknown:
        hints = [_hint(k, [*fields, *_EXTRAS], model) for k in unknown]
        raise ValueError(
            f"{source}: unknown key(s) {', '.join(hints)}. Its keys are the Scenario fields "
            f"({', '.join(fields)}) and {', '.join(_EXTRAS)}."
        )
    values = {
        key: _value(key, value, source, floats, statics)
        for key, value in mapping.items()
        if key not in _EXTRAS
    }
    beyond = mapping.get("angles_beyond_turn", False)
    if not isinstance(beyond, bool):
        raise ValueError(
            f"{source}: angles_beyond_turn must be true or false, got {_describe(beyond)}."
        )
    for field in _DEGREES.values():
        # Beyond a full turn is almost surely degrees written as radians (-30 for -30 degrees).
        if field in values and abs(values[field]) > 2 * math.pi and not beyond:
            raise ValueError(
                f"{source}: {field} = {values[field]:g} rad is beyond +-2 pi (it would be "
                f"{math.degrees(values[field]):.4g} degrees): angles are in radians; for degrees write "
                f"{field}_deg = {values[field]:g} (or, if radians beyond a turn are meant, angles_beyond_turn = true)."
            )
    for key, field in _DEGREES.items():
        if key in mapping:
            if field in mapping:
                raise ValueError(f"{source}: give {field} (rad) or {key} (degrees), not both.")
            values[field] = math.radians(_number(key, mapping[key], source))
    altitude = mapping.get("altitude")
    if altitude is not None:
        if "orbit_radius" in mapping:
            raise ValueError(
                f"{source}: give altitude or orbit_radius, not both (altitude = orbit_radius - EARTH_RADIUS)."
            )
        altitude = _number("altitude", altitude, source)
    calibrate = mapping.get("calibrate_weights", False)
    if not isinstance(calibrate, bool):
        raise ValueError(f"{source}: calibrate_weights must be true or false, got {calibrate!r}.")
    given = [w for w in _WEIGHTS if w in mapping]
    if calibrate and given:
        raise ValueError(
            f"{source}: calibrate_weights = true sets w_q, w_r and w_s; it also gives {', '.join(given)}."
        )
    if "appendage" in mapping:
        # [[appendage]] tables: the model's own reader (a model without one takes none).
        reader = getattr(cls, "appendages_from_tables", None)
        if reader is None:
            raise ValueError(
                f'{source}: [[appendage]] tables need model = "appendages" (this file\'s model is {model!r}).'
            )
        values["appendages"] = reader(mapping["appendage"], source)
    try:
        scenario = cls(**values) if altitude is None else cls.at_altitude(altitude, **values)
    except (ValueError, TypeError) as error:
        raise ValueError(f"{source}: {error}") from None
    return _calibrated(scenario, source, verbose) if calibrate else scenario


def scenario_to_mapping(scenario: Scenario) -> dict:
    """Every field of a (concrete) `scenario` as plain Python values: floats, lists of
    floats for the array fields (`eta0`, `eta_rate0`; a SpatialScenario's `slew_axis`,
    `eta0_out`, `eta_rate0_out`, with `model = "spatial"`), and the static fields as they
    are. JSON and TOML can hold it, and `scenario_from_mapping` gives the same scenario
    back."""
    model = model_of(scenario).name
    _, floats, statics = _models()[model]
    out: dict = {} if model == "planar" else {"model": model}
    for name, (_, rule) in floats.items():
        value = getattr(scenario, name)
        if value is None:  # an actuator without a limit: the field left out
            continue
        if rule == "limit":
            value = np.asarray(value)
            out[name] = float(value) if value.ndim == 0 else [float(v) for v in value]
            continue
        out[name] = [float(v) for v in value] if rule in _LISTS else float(value)
    for name in statics:
        out[name] = getattr(scenario, name)
    tables = getattr(scenario, "appendage_tables", None)
    if tables is not None:
        out["appendage"] = tables()
    if any(abs(out[field]) > 2 * math.pi for field in _DEGREES.values() if field in out):
        out["angles_beyond_turn"] = True  # they are meant: the mapping must give them back
    return out


def _number(key, value, source) -> float:
    # bool is an int in Python: `hub_mass = true` is a mistake, not 1 kg.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(
            f"{source}: {key} must be a number (SI units, radians), got {_describe(value)}."
        )
    return float(value)


def _value(key, value, source, floats, statics):
    if key in floats:
        rule = floats[key][1]
        if rule == "limit" and isinstance(value, list):  # a 3-D model's torque per axis
            return [_number(f"{key}[{i}]", v, source) for i, v in enumerate(value)]
        if rule not in _LISTS:
            return _number(key, value, source)
        if not isinstance(value, list):
            raise ValueError(
                f"{source}: {key} must be a list of {_LISTS[rule]} numbers, got {_describe(value)}."
            )
        return [_number(f"{key}[{i}]", v, source) for i, v in enumerate(value)]
    default, allowed = statics[key]
    if isinstance(allowed, int):  # an integer count: 3.0 is refused rather than rounded
        if isinstance(value, np.integer):  # a mapping built in numpy code
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(
                f"{source}: {key} must be an integer >= {allowed}, got {_describe(value)}."
            )
    elif type(value) is not type(default):
        kind = (
            "true or false"
            if isinstance(default, bool)
            else f"one of {', '.join(map(repr, allowed))}"
        )
        raise ValueError(f"{source}: {key} must be {kind}, got {_describe(value)}.")
    return value


def _hint(key, known, model) -> str:
    # A field of another model is no typo: taking the closest name of this one would put
    # the value on the wrong field (hub_inertia_1 -> hub_inertia, J3).
    owners = [
        name
        for name, (_, floats, statics) in _models().items()
        if name != model and key in {**floats, **statics}
    ]
    if owners:
        return f"{key!r} (a field of model = {owners[0]!r}; add model = {owners[0]!r} to the file)"
    close = difflib.get_close_matches(str(key), known, n=1)
    return f"{key!r} (did you mean {close[0]!r}?)" if close else repr(key)


def _describe(value) -> str:
    names = {
        bool: "a boolean",
        str: "a string",
        float: "a float",
        int: "an integer",
        list: "a list",
        dict: "a table",
    }
    return f"{names.get(type(value), type(value).__name__)} {value!r}"


def _calibrated(scenario: Scenario, source: str, verbose: bool) -> Scenario:
    if verbose:
        print(
            f"{source}: calibrating the weights of J (calibrate_weights = true): one simulation, which compiles "
            "first (a minute or two on 2 cores) ...",
            flush=True,
        )
    try:  # calibrate_weights refuses a scenario it cannot balance (no slew, at rest)
        calibrated, _ = starting_point(scenario)
    except ValueError as error:
        raise ValueError(
            f"{source}: calibrate_weights = true: {error} Give w_q, w_r and w_s instead."
        ) from None
    return calibrated
