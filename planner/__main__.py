"""``python -m planner`` runs the ``ssvplan`` command line."""

from planner.cli import entry

entry()
