"""python -m experiments.studies NAME [--quick] [--out DIR] [--scheduler ADDRESS]"""

from .cli import main

raise SystemExit(main())
