"""``python -m aeroassist``: the command line (see :mod:`aeroassist.cli`)."""

from .cli import main

raise SystemExit(main())
