"""The sweep's input error: a bad ``--vary`` (or ``[[vary]]`` table), named in the message."""

from __future__ import annotations

from planner.errors import ScenarioError

__all__ = ["VaryError"]


class VaryError(ScenarioError):
    """A ``--vary FIELD=SPEC`` (or a sweep file's ``[[vary]]`` table) is invalid.

    The message starts with the ``--vary`` text as the user gave it, then says
    what is wrong and what is valid. Nothing has been written when it is raised.

    Attributes:
        vary: The ``--vary`` text (``FIELD=SPEC``), or a sweep file's table as text.
        source: Where it came from (``"--vary"`` or the sweep file).
        field: The field path (``robot.R2.base_xyz``), or ``""`` when it did not parse.
    """

    def __init__(self, vary: str, message: str, *, field: str = "",
                 source: str = "--vary") -> None:
        """Build the message ``--vary TEXT: message``."""
        self.vary = vary
        Exception.__init__(self, f"{source} {vary}: {message}" if vary else f"{source}: {message}")
        self.source = source
        self.field = field
