"""Argparse types that the sweep, the studies and the benchmarks share."""

from __future__ import annotations

import argparse
import math


def number(kind=float, low: float | None = None, above: bool = False):
    """An argparse type: a finite `kind` (int or float) at least `low` (above it, with
    `above`); a bad value gives argparse's one-line error naming the flag."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be {'an integer' if kind is int else 'a number'}, got {text!r}"
            ) from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        if low is not None and (value <= low if above else value < low):
            raise argparse.ArgumentTypeError(
                f"must be {'>' if above else '>='} {low:g}, got {text!r}"
            )
        return value

    parse.__name__ = kind.__name__  # argparse names the type in some messages
    return parse
