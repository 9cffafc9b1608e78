"""The Cspace disk cache shared by the workers of one machine: each entry built once.

:class:`LockedCspaceCache` is a :class:`planner.cspace.cache.CspaceCache`
whose look-up-or-build of one key runs under an exclusive ``fcntl.flock`` on
``cspace-KEY.lock`` in the cache folder. Two workers that need the same arm's
Cspace at the same moment therefore do not both build it: the second waits,
then reads the entry the first stored. The lock is the kernel's, so it is
released when its holder's process dies (a killed worker never leaves a
stale lock), and it serialises only builders of the same key.

It also records, per call, whether the entry was read or built, so a worker
can report which arms' Cspaces it built.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from planner.cspace.cache import CspaceCache
from planner.cspace.graph import ArmCspace

__all__ = ["LockedCspaceCache"]


class LockedCspaceCache(CspaceCache):
    """A Cspace cache whose entries are built by one process at a time per key.

    Args:
        folder: The cache folder (created if missing).

    Attributes:
        events: One entry per :meth:`get_or_build` call, in the order they return:
            ``"hit"`` (read from the folder) or ``"miss"`` (built and stored).
        robot_ids: ``id()`` of the robot of each call (arms with a lazy Cspace
            make no such call: they go through :meth:`CspaceCache.lazy`, which
            counts in ``hits`` / ``misses`` only, so call order alone does not
            name the arm).
        arms: The ``arm`` name given to each call (None where none was), parallel
            to ``events``: :func:`planner.coordination.prepare_cell` gives the
            scenario's, and builds the arms side by side, so the order of the
            calls is not the scenario's.
    """

    def __init__(self, folder: Path) -> None:
        """Use ``folder``."""
        super().__init__(Path(folder))
        self.events: list[str] = []
        self.robot_ids: list[int] = []
        self.arms: list[str | None] = []

    def lock_path(self, key: str) -> Path:
        """The lock file of an entry."""
        return self.folder / f"cspace-{key}.lock"

    @contextlib.contextmanager
    def entry_lock(self, key: str) -> Iterator[None]:
        """An exclusive ``flock`` on the entry's lock file while it is read or built.

        Without a lock file (a read-only folder) it holds nothing: the plan never
        depends on the cache.
        """
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.lock_path(key), os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:
            fd = None
        try:
            if fd is not None:
                fcntl.flock(fd, fcntl.LOCK_EX)
                # the lock holder is the entry's only writer: a temporary file of it now is
                # what a killed worker left mid-write
                for tmp in self.folder.glob(f".cspace-{key}.npz.*.tmp.npz"):
                    tmp.unlink(missing_ok=True)
            yield
        finally:
            if fd is not None:
                os.close(fd)  # closing the descriptor releases the lock

    def get_or_build(self, robot: Any, *args: Any, **kwargs: Any) -> ArmCspace:
        """:meth:`CspaceCache.get_or_build`, recording whether it read or built.

        The robot object of each call goes to ``robot_ids`` and its ``arm`` name to
        ``arms``, parallel to ``events``.
        """
        cs = super().get_or_build(robot, *args, **kwargs)
        with self._counting:  # (the arms of a cell are built side by side, in threads)
            self.events.append("hit" if self._outcome.hit else "miss")
            self.robot_ids.append(id(robot))
            self.arms.append(kwargs.get("arm"))
        return cs
