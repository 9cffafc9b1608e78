"""Operation tables: one kernel source for Python floats and NumPy arrays.

Every kernel of :mod:`planner.ssv.kernels` is written once against a tiny
table of elementary operations (``sqrt``, ``minimum``, ``maximum``, ``abs``,
``clamp``, ``clamp01``) and runs with

* :data:`FLOAT_OPS` on Python floats (the scalar API of
  :mod:`planner.ssv.scalar`, a few microseconds per call), and
* :data:`ARRAY_OPS` on NumPy arrays (the batch API of :mod:`planner.ssv.batch`,
  without a Python loop per pair).

Everything else in a kernel is ``+ - * /`` and comparisons, which mean the
same on both. Both tables use the same IEEE operations in the same order (the
clamps compare ``lo`` first, then ``hi``), so scalar and batch results are bit
for bit identical; a float may be mixed with arrays (NumPy broadcasts it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["ARRAY_OPS", "FLOAT_OPS", "Ops", "float_clamp"]


def float_clamp(x: float, lo: float, hi: float) -> float:
    """Return ``min(max(x, lo), hi)`` (same order as the NumPy table).

    Args:
        x: Value.
        lo: Lower bound.
        hi: Upper bound.

    Returns:
        ``x`` clamped to ``[lo, hi]``.
    """
    y = lo if x < lo else x
    return hi if y > hi else y


def _float_clamp01(x: float) -> float:
    """Return ``min(max(x, 0), 1)``."""
    y = 0.0 if x < 0.0 else x
    return 1.0 if y > 1.0 else y


class Ops:
    """Elementary operations used by the kernels (floats or arrays).

    Attributes:
        sqrt: Square root.
        minimum: Elementwise minimum of two values.
        maximum: Elementwise maximum of two values.
        abs: Absolute value.
        clamp: ``clamp(x, lo, hi) = min(max(x, lo), hi)``.
        clamp01: ``clamp(x, 0, 1)``.
    """

    __slots__ = ("abs", "clamp", "clamp01", "maximum", "minimum", "sqrt")

    def __init__(
        self,
        sqrt: Callable[[Any], Any],
        minimum: Callable[[Any, Any], Any],
        maximum: Callable[[Any, Any], Any],
        abs_: Callable[[Any], Any],
        clamp: Callable[[Any, Any, Any], Any],
        clamp01: Callable[[Any], Any],
    ) -> None:
        """Store the operations."""
        self.sqrt = sqrt
        self.minimum = minimum
        self.maximum = maximum
        self.abs = abs_
        self.clamp = clamp
        self.clamp01 = clamp01


#: Operations on Python floats.
FLOAT_OPS = Ops(math.sqrt, min, max, abs, float_clamp, _float_clamp01)
#: Operations on NumPy arrays (and floats broadcast against them).
ARRAY_OPS = Ops(
    np.sqrt,
    np.minimum,
    np.maximum,
    np.abs,
    lambda x, lo, hi: np.minimum(np.maximum(x, lo), hi),
    lambda x: np.minimum(np.maximum(x, 0.0), 1.0),
)
