"""Checks of settings and arguments, with the messages that name them (the optimizers,
`Problem`, `MassRayStop` and `minimize` share them)."""

from __future__ import annotations

import math
import re

import numpy as np


def kind(value) -> str:
    """`type name value` for a message, the value's repr cut short."""
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 60 else text[:57] + '...'}"


def describe_error(error: Exception) -> str:
    """One line naming an exception: JAX wraps a check that raised inside a compiled
    function in a runtime error whose message holds the original `Type: message` line."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    inner = [line for line in lines if re.match(r"^[\w.]*(Error|Exception): ", line)]
    if not inner:
        return f"{type(error).__name__}: {lines[0] if lines else ''}"
    name, message = inner[-1].split(": ", 1)
    return f"{name.rsplit('.', 1)[-1].lstrip('_')}: {message}"


def real(value) -> float | None:
    """`float(value)` of a real number (Python, numpy or a JAX scalar); None for anything else."""
    if isinstance(value, bool | str):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def count(value, what: str, minimum: int = 1) -> int:
    """`value` as an int >= `minimum` (a numpy integer too, not a bool); **raises**
    `ValueError` naming `what`."""
    if isinstance(value, np.integer):
        value = int(value)
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise ValueError(f"{what} must be an int >= {minimum}, got {value!r}.")
    return value


def check_positive(owner, *names: str, zero: bool = False) -> None:
    """Each setting `names` of `owner` a finite number > 0 (>= 0 with `zero`)."""
    for name in names:
        value = real(getattr(owner, name))
        if value is None or not math.isfinite(value) or not (value >= 0 if zero else value > 0):
            raise ValueError(
                f"{type(owner).__name__}.{name} must be a finite number {'>= 0' if zero else '> 0'}, "
                f"got {getattr(owner, name)!r}."
            )


def check_count(owner, name: str, minimum: int = 1) -> None:
    """The setting `name` an int >= `minimum` (a numpy integer becomes an int)."""
    setattr(owner, name, count(getattr(owner, name), f"{type(owner).__name__}.{name}", minimum))


def check_armijo(owner) -> None:
    """The Armijo constant `owner.armijo` in (0, 1)."""
    value = real(owner.armijo)
    if value is None or not 0 < value < 1:
        raise ValueError(f"{type(owner).__name__}.armijo must lie in (0, 1), got {owner.armijo!r}.")
