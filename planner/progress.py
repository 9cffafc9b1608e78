"""Progress bars on a terminal; silent otherwise."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """A one-line progress bar per label, drawn on stderr when it is a TTY.

    Args:
        enabled: Draw at all (``--quiet`` turns it off). Even when enabled,
            nothing is drawn unless the stream is a terminal.
        stream: Where to draw (default stderr).
    """

    def __init__(self, enabled: bool = True, stream: TextIO | None = None) -> None:
        """Decide once whether to draw."""
        self.stream = stream or sys.stderr
        self.enabled = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self._label: str | None = None
        self._last = 0.0

    def __call__(self, label: str, done: int, total: int) -> None:
        """Update the bar of ``label`` (at most 20 redraws per second)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if label == self._label and now - self._last < 0.05 and done < total:
            return
        if self._label is not None and label != self._label:
            self.stream.write("\n")
        self._label, self._last = label, now
        frac = 0.0 if total <= 0 else min(1.0, done / total)
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{label:<24} [{bar:<30}] {done}/{total}")
        self.stream.flush()

    def close(self) -> None:
        """End the current line."""
        if self.enabled and self._label is not None:
            self.stream.write("\n")
            self.stream.flush()
        self._label = None
