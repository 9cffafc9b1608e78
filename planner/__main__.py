"""``python -m planner`` runs the ``ssvplan`` command line."""

from .cli import main

raise SystemExit(main())
