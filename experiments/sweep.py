"""`python -m experiments.sweep`: the study's entry point (see `experiments.cli`)."""

from __future__ import annotations

import sys

from .cli import __doc__ as __doc__  # noqa: F401  (the command's help)
from .cli import main, parse_args

__all__ = ["main", "parse_args"]

if __name__ == "__main__":
    sys.exit(main())
