"""The lockstep replay: at tick t every arm is at step ``min(t, len - 1)`` of its path.

This one rule turns per-arm paths of different lengths into one timed motion
(an arm that has arrived waits at its goal); the coordination, the figures,
the viewer and the result file's ``path.q`` all use it from here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["lockstep_indices", "lockstep_rows", "lockstep_step"]


def lockstep_step(length: int, t: int) -> int:
    """The step of a path of ``length`` steps at lockstep tick ``t``."""
    return min(t, length - 1)


def lockstep_indices(lengths: Sequence[int], steps: int | None = None) -> np.ndarray:
    """Step of each path at every lockstep tick: ``min(t, len - 1)``.

    Args:
        lengths: Number of steps of each path (0 for no path).
        steps: Number of lockstep ticks (default the longest path).

    Returns:
        Indices, shape (T, len(lengths)); -1 for arms without a path.
    """
    total = max(lengths, default=0) if steps is None else steps
    t = np.arange(total)[:, None]
    n = np.asarray(lengths, dtype=int)[None, :]
    return np.where(n > 0, np.minimum(t, n - 1), -1)


def lockstep_rows(paths: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Every path's configurations at every lockstep tick, each (T, nq)."""
    idx = lockstep_indices([len(p) for p in paths])
    return [np.asarray(p)[idx[:, i]] for i, p in enumerate(paths)]
