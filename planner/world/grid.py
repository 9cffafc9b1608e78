"""The world-frame Cartesian grid shared by every arm of a cell."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from planner.errors import PlannerError

__all__ = ["NEIGHBOR_OFFSETS", "Grid"]

#: The 26-neighbourhood: every (di, dj, dk) in {-1, 0, 1}^3 but (0, 0, 0).
NEIGHBOR_OFFSETS = np.array(
    [d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)], dtype=int
)
NEIGHBOR_OFFSETS.setflags(write=False)


@dataclass(frozen=True)
class Grid:
    """Axis-aligned grid of end-effector positions.

    Nodes are integer triples ``(i, j, k)`` at ``lower + resolution * (i, j, k)``
    for ``0 <= i < shape[0]`` etc.; the last node along an axis is the last one
    not beyond ``upper``.

    Attributes:
        lower: World corner with the smallest coordinates [m].
        upper: Opposite corner [m].
        resolution: Spacing of the nodes [m].
        shape: Number of nodes along x, y and z.
    """

    lower: tuple[float, float, float]
    upper: tuple[float, float, float]
    resolution: float
    shape: tuple[int, int, int] = field(init=False)

    def __post_init__(self) -> None:
        """Validate the corners and resolution."""
        lo = tuple(float(v) for v in self.lower)
        hi = tuple(float(v) for v in self.upper)
        res = float(self.resolution)
        if len(lo) != 3 or len(hi) != 3:
            raise PlannerError("grid corners need three coordinates [m]")
        if not (math.isfinite(res) and res > 0):
            raise PlannerError(f"grid resolution must be a positive length [m], got {res}")
        pairs = list(zip(lo, hi, strict=True))
        if not all(math.isfinite(v) for v in lo + hi) or any(h <= a for a, h in pairs):
            raise PlannerError(f"grid upper corner {hi} must exceed lower corner {lo}")
        shape = tuple(int(math.floor((h - a) / res + 1e-9)) + 1 for a, h in pairs)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "shape", shape)

    @property
    def size(self) -> int:
        """Number of nodes."""
        return self.shape[0] * self.shape[1] * self.shape[2]

    def position(self, node: tuple[int, int, int] | np.ndarray) -> np.ndarray:
        """World position of one node or of an (N, 3) array of nodes [m]."""
        return np.asarray(self.lower) + self.resolution * np.asarray(node, dtype=float)

    def contains(self, nodes: np.ndarray) -> np.ndarray:
        """Which of the (N, 3) integer nodes lie inside the grid."""
        nodes = np.atleast_2d(nodes)
        return np.all((nodes >= 0) & (nodes < np.asarray(self.shape)), axis=1)

    def inside(self, point: object, *, tol: float = 1e-9) -> bool:
        """Whether a world point [m] lies inside the grid's box."""
        p = np.asarray(point, dtype=float)
        lo, hi = np.asarray(self.lower), np.asarray(self.upper)
        return bool(np.all(p >= lo - tol) and np.all(p <= hi + tol))

    def nearest(self, point: object) -> tuple[int, int, int]:
        """The node nearest to a world point [m], clamped into the grid."""
        p = (np.asarray(point, dtype=float) - np.asarray(self.lower)) / self.resolution
        idx = np.clip(np.rint(p).astype(int), 0, np.asarray(self.shape) - 1)
        return (int(idx[0]), int(idx[1]), int(idx[2]))

    def near(self, point: object) -> np.ndarray:
        """Nodes within sqrt(3) resolutions of a world point, nearest first, (N, 3).

        Ties are broken by flat index, so the order is deterministic.
        """
        p = (np.asarray(point, dtype=float) - np.asarray(self.lower)) / self.resolution
        base = np.floor(p).astype(int)
        offs = np.array([(i, j, k) for i in (-1, 0, 1, 2) for j in (-1, 0, 1, 2)
                         for k in (-1, 0, 1, 2)])
        cand = base + offs
        cand = cand[self.contains(cand)]
        d = np.linalg.norm(cand - p, axis=1)
        cand, d = cand[d <= math.sqrt(3) + 1e-9], d[d <= math.sqrt(3) + 1e-9]
        order = np.lexsort((self.flat(cand) if len(cand) else np.zeros(0, int), d))
        return cand[order]

    def flat(self, nodes: np.ndarray) -> np.ndarray:
        """Flat (C-order) indices of (N, 3) nodes."""
        nodes = np.atleast_2d(nodes)
        return np.ravel_multi_index(nodes.T, self.shape)

    def unflat(self, flat: np.ndarray) -> np.ndarray:
        """Nodes (N, 3) of flat indices."""
        return np.stack(np.unravel_index(np.asarray(flat), self.shape), axis=-1)

    def key(self) -> dict:
        """What identifies this grid (for cache keys and result files)."""
        return {"lower": list(self.lower), "upper": list(self.upper), "resolution": self.resolution}
