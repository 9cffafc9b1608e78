"""What native libraries (urdfdom, Pinocchio's C++) print to stderr, caught at the fd level.

The C++ URDF parser writes its complaints straight to file descriptor 2, past
Python's ``sys.stderr``. :func:`captured_stderr` redirects the descriptor to a
temporary file for the duration of a call, so the text can be folded into
our own one-line error instead of appearing as noise above it.
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

__all__ = ["Captured", "captured_stderr"]


@dataclass
class Captured:
    """The text a block wrote to file descriptor 2 (filled in when the block ends)."""

    text: str = field(default="")

    def summary(self, limit: int = 300) -> str:
        """The captured lines folded into one line, at most ``limit`` characters."""
        one = " ".join(part.strip() for part in self.text.splitlines() if part.strip())
        return one if len(one) <= limit else one[: limit - 3] + "..."


@contextmanager
def captured_stderr() -> Iterator[Captured]:
    """Redirect file descriptor 2 into a buffer while the block runs.

    Yields:
        A :class:`Captured` whose ``text`` holds what was written, once the
        block has ended (also when it raised).
    """
    out = Captured()
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # no real stderr (e.g. captured by a tool)
        fd = 2
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield out
        finally:
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            out.text = tmp.read().decode("utf-8", "replace")
