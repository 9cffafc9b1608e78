"""The first lockstep collision of a set of arm paths, certified between steps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.results import ArmPath, lockstep_rows
from planner.world import (
    ArmBodies,
    as_bodies,
    bodies_distances,
    motion_bounds,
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
    max_depth: int = 10,
) -> Collision | None:
    """The first lockstep step at which two arms come closer than the clearance.

    A collision strictly between steps t-1 and t (found by the certified
    motion check of :mod:`planner.world.motion`) is reported at step t. Arms given
    as :class:`robots.Robot` are checked with their capsules.
    """
    bodies = [as_bodies(b) for b in bodies]
    qs = lockstep_rows([p.q for p in paths])
    best: int | None = None
    found: list[tuple[int, int]] = []
    for a in range(len(bodies)):
        for b in range(a + 1, len(bodies)):
            first = _first_pair_collision(bodies[a], qs[a], bodies[b], qs[b], clearance,
                                          max_depth)
            if first is not None:
                found.append((a, b, first))
                best = first if best is None else min(best, first)
    if best is None:
        return None
    pairs = []
    links = []
    at_step = False
    for a, b, first in found:
        if first != best:
            continue
        pairs.append((a, b))
        m = bodies_distances(bodies[a], qs[a][best][None], bodies[b], qs[b][best][None])[0]
        at_step |= bool(m.min() < clearance)
        kb = len(bodies[b])
        k = int(np.argmin(m))
        links.append((a, k // kb, b, k % kb))
    return Collision(best, tuple(pairs), tuple(links), moving=not at_step)


def _first_pair_collision(ba: ArmBodies, qa: np.ndarray, bb: ArmBodies, qb: np.ndarray,
                          clearance: float, max_depth: int) -> int | None:
    """First lockstep step (or transition into it) where two arms collide, or None."""
    t_max = qa.shape[0]
    m = bodies_distances(ba, qa, bb, qb) - clearance  # (T, Ba*Bb)
    bad_step = np.flatnonzero(m.min(axis=1) < 0)
    first = int(bad_step[0]) if bad_step.size else t_max
    if first > 1:  # transitions t-1 -> t before the first colliding step
        t_idx = np.arange(1, first)
        q0a, q1a, q0b, q1b = qa[t_idx - 1], qa[t_idx], qb[t_idx - 1], qb[t_idx]
        # the transitions are consecutive lockstep rows: axis distances once per row
        rho_a = motion_bounds(ba.robot).axis_distances(qa[:first])
        rho_b = motion_bounds(bb.robot).axis_distances(qb[:first])
        la = ba.body_rates(q0a, q1a, rho_a[:-1], rho_a[1:])
        lb = bb.body_rates(q0b, q1b, rho_b[:-1], rho_b[1:])
        rate = (la[:, :, None] + lb[:, None, :]).reshape(la.shape[0], -1)
        free = pair_motions_free(ba, q0a, q1a, bb, q0b, q1b, m[t_idx - 1], m[t_idx], rate,
                                 clearance, max_depth)
        bad_move = np.flatnonzero(~free)
        if bad_move.size:
            first = min(first, int(t_idx[bad_move[0]]))
    return first if first < t_max else None
