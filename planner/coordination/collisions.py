"""The first lockstep collision of a set of arm paths, certified between steps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.results import ArmPath
from planner.world import (
    ArmBodies,
    CapsuleBodies,
    as_bodies,
    bodies_distances,
    motion_bounds,
    pair_distances,
    pair_motions_free,
)
from robots import Robot

__all__ = ["Collision", "first_collision"]


@dataclass(frozen=True)
class Collision:
    """The first lockstep collision.

    ``moving`` is True when no colliding pair is closer than the clearance at
    step ``step`` itself, only during the motion from ``step - 1`` into it: the
    configurations involved are then those of both steps.
    """

    step: int
    pairs: tuple[tuple[int, int], ...]  # arm pairs colliding at that step
    links: tuple[tuple[int, int, int, int], ...]  # (arm a, capsule a, arm b, capsule b)
    moving: bool = False


def first_collision(
    bodies: list[ArmBodies] | list[Robot], paths: list[ArmPath], clearance: float, *,
    max_depth: int = 10, memo: dict | None = None,
) -> Collision | None:
    """The first lockstep step at which two arms come closer than the clearance.

    A collision strictly between steps t-1 and t (found by the certified
    motion check of :mod:`planner.world.motion`) is reported at step t. Arms given
    as :class:`robots.Robot` are checked with their capsules.

    Each pair of arms is checked on the lockstep rows of its two paths alone:
    after the longer one ends both rest at their goals, where the last row's
    distances hold and a motion at rest has nothing to certify, so the pair's
    first collision is the same on the rows of all the paths. What an arm's
    checks need of its own path (its capsules placed at every step, the
    displacement bounds of its transitions) is computed once for all its
    pairs; every row of those batches depends on its own step only, so the
    values are those of one batch per pair.

    Args:
        bodies: The arms' bodies (or robots: their capsules).
        paths: One path per arm.
        clearance: Least distance between arms [m].
        max_depth: Bisection depth of the certified checks.
        memo: Kept by the caller across calls with the same bodies, clearance and
            depth (a replanning loop, where most paths stay as they were): what
            was learnt of each path (by the path object) and each pair of paths.
    """
    bodies = [as_bodies(b) for b in bodies]
    memo = {} if memo is None else memo
    if memo.get("setting", (clearance, max_depth)) != (clearance, max_depth):
        memo.clear()
    memo["setting"] = (clearance, max_depth)
    known: dict[int, tuple[ArmPath, _Path]] = memo.setdefault("paths", {})
    decided: dict[tuple[int, int], tuple] = memo.setdefault("pairs", {})
    live = {id(p) for p in paths}
    for k in [k for k in known if k not in live]:  # (paths replaced by replanning)
        del known[k]
    for k in [k for k in decided if k[0] not in live or k[1] not in live]:
        del decided[k]
    steps = []
    for body, path in zip(bodies, paths, strict=True):
        hit = known.get(id(path))
        if hit is None or hit[0] is not path:
            hit = known[id(path)] = (path, _Path(body, np.asarray(path.q)))
        steps.append(hit[1])
    best: int | None = None
    found: list[tuple[int, int, int, np.ndarray]] = []
    for a in range(len(bodies)):
        for b in range(a + 1, len(bodies)):
            key = (id(paths[a]), id(paths[b]))
            hit = decided.get(key)
            if hit is None or hit[0] is not paths[a] or hit[1] is not paths[b]:
                hit = decided[key] = (paths[a], paths[b],
                                      *_first_pair_collision(steps[a], steps[b], clearance,
                                                             max_depth))
            first, d = hit[2], hit[3]
            if first is not None:
                found.append((a, b, first, d))
                best = first if best is None else min(best, first)
    if best is None:
        return None
    pairs = []
    links = []
    at_step = False
    for a, b, first, d in found:
        if first != best:
            continue
        pairs.append((a, b))
        m = d[best]
        at_step |= bool(m.min() < clearance)
        kb = len(bodies[b])
        k = int(np.argmin(m))
        links.append((a, k // kb, b, k % kb))
    return Collision(best, tuple(pairs), tuple(links), moving=not at_step)


class _Path:
    """One arm's path: its placements and its transitions' rates, computed once.

    Lockstep rows past the path's end repeat its last configuration (the arm
    waits at its goal): their placement is the last row's, and their
    transition a motion at rest, whose rates are computed once too.
    """

    def __init__(self, body: ArmBodies, q: np.ndarray) -> None:
        self.body, self.q = body, q
        self._placed: tuple[np.ndarray, np.ndarray] | None = None
        self._rates: tuple[np.ndarray, np.ndarray] | None = None  # (own, axis distances)
        self._rest: np.ndarray | None = None

    def rows(self, t: int) -> np.ndarray:
        """The configurations of the first ``t`` lockstep rows, (t, nq) [rad]."""
        return self.q[np.minimum(np.arange(t), len(self.q) - 1)]

    def placed(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Capsule end points of the first ``t`` rows (t, K, 2, 3) [m], and the radii [m]."""
        if self._placed is None:
            self._placed = self.body.place(self.q)
        seg, radii = self._placed
        return seg[np.minimum(np.arange(t), len(seg) - 1)], radii

    def rates(self, n: int) -> np.ndarray:
        """The bodies' displacement bounds over the first ``n`` transitions, (n, B) [m].

        The rates of the motion at rest past the path's end are computed the first
        time a pair needs them (a pair with a longer path).
        """
        if self._rates is None:
            q = self.q
            rho = motion_bounds(self.body.robot).axis_distances(q)
            self._rates = self.body.body_rates(q[:-1], q[1:], rho[:-1], rho[1:]), rho
        own, rho = self._rates
        if n <= len(own):
            return own[:n]
        if self._rest is None:
            q = self.q
            self._rest = self.body.body_rates(q[-1:], q[-1:], rho[-1:], rho[-1:])
        return np.concatenate([own, np.repeat(self._rest, n - len(own), axis=0)])

    def distances(self, other: _Path, t: int) -> np.ndarray:
        """Every body pair's distance on the first ``t`` rows (as :func:`bodies_distances`).

        Returns:
            (t, Ba * Bb) [m].
        """
        if isinstance(self.body, CapsuleBodies) and isinstance(other.body, CapsuleBodies):
            return pair_distances(*self.placed(t), *other.placed(t))
        return bodies_distances(self.body, self.rows(t), other.body, other.rows(t))


def _first_pair_collision(sa: _Path, sb: _Path, clearance: float,
                          max_depth: int) -> tuple[int | None, np.ndarray]:
    """First lockstep step (or transition into it) where two arms collide, or None.

    On the rows of the two paths (the longer one's length). Also returns the
    distances at those rows (:meth:`_Path.distances`).
    """
    t_max = max(len(sa.q), len(sb.q))
    qa, qb = sa.rows(t_max), sb.rows(t_max)
    d = sa.distances(sb, t_max)
    m = d - clearance  # (T, Ba*Bb)
    bad_step = np.flatnonzero(m.min(axis=1) < 0)
    first = int(bad_step[0]) if bad_step.size else t_max
    if first > 1:  # transitions t-1 -> t before the first colliding step
        t_idx = np.arange(1, first)
        q0a, q1a, q0b, q1b = qa[t_idx - 1], qa[t_idx], qb[t_idx - 1], qb[t_idx]
        la, lb = sa.rates(first - 1), sb.rates(first - 1)
        rate = (la[:, :, None] + lb[:, None, :]).reshape(la.shape[0], -1)
        free = pair_motions_free(sa.body, q0a, q1a, sb.body, q0b, q1b, m[t_idx - 1], m[t_idx],
                                 rate, clearance, max_depth)
        bad_move = np.flatnonzero(~free)
        if bad_move.size:
            first = min(first, int(t_idx[bad_move[0]]))
    return (first if first < t_max else None), d
