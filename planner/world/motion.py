"""Certified checks of interpolated motions: nothing passes between two checks.

A motion moves every joint linearly from ``q0`` to ``q1`` (several arms may
move at once). Each *channel* c is one distance that must stay at or above
the clearance: a capsule against the static obstacles, a pair of capsules of
one arm (self-collision), or a pair of capsules of two arms. Its *margin* is
that distance minus the clearance [m].

While the joints move by ``dq``, no point of capsule k's core segment moves
farther than ``|dq| @ lever_arms[:, k]`` (see
:attr:`planner.world.motion_bound.MotionBounds.lever_arms`), and an SSV
distance (its cores' distance minus the radii) changes no faster than the
points of its two cores move. (A distance measured on meshes that a capsule
encloses adds ``|dq_j| r`` per revolute joint: :class:`planner.world.CapsuleBodies`.) So on a
sub-interval ``[s0, s1]`` of the motion, with ``rate_c`` the sum of the two
shapes' displacement bounds over the whole motion, every intermediate
configuration is within ``(s1 - s0) / 2`` of an end, and

    margin_c(s) >= min(margin_c(s0), margin_c(s1)) - rate_c (s1 - s0) / 2.

An interval whose ends both satisfy ``margin_c >= rate_c (s1 - s0) / 2`` for
every channel is certified collision-free; otherwise it is bisected and its
midpoint checked. A sampled configuration with a negative margin is a
collision; an interval still uncertified after ``max_depth`` bisections
(shorter than ``2**-max_depth`` of the motion) is treated as a collision, so
the check is conservative: it never passes a motion that touches anything.
This is the planner's "check density": adaptive, exact, and documented here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["MotionCheck", "certify_motions"]

#: margins(s_indices, s_values) -> (len(s_indices), C) margins [m] at those
#: motions' interpolation parameters.
MarginFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class MotionCheck:
    """Outcome of :func:`certify_motions`.

    Attributes:
        free: Which motions are certified collision-free, shape (E,).
        hit_s: For motions that are not: 0 or 1 when an end collides, else the
            smallest interpolation parameter among the colliding samples of the
            first bisection level that has any (NaN when the motion was
            rejected only for lack of a certificate at the depth limit), shape (E,).
        samples: Configurations evaluated beyond the end points.
    """

    free: np.ndarray
    hit_s: np.ndarray
    samples: int


#: Slack [m] of :func:`certify_motions`' floors: 1 nm, far above the rounding of
#: distances of metres and far below any clearance.
FLOOR_TOL = 1e-9


def certify_motions(
    margin0: np.ndarray,
    margin1: np.ndarray,
    rate: np.ndarray,
    margins: MarginFn,
    *,
    max_depth: int = 10,
    floors: bool = False,
) -> MotionCheck:
    """Certify E motions at once.

    Args:
        margin0: Margins at the start of each motion, shape (E, C) [m].
        margin1: Margins at the end of each motion, shape (E, C) [m].
        rate: Displacement bound of each channel over the whole motion,
            shape (E, C) [m].
        margins: Evaluates margins at intermediate parameters.
        max_depth: Bisection depth limit.
        floors: Call ``margins(idx, s, floor)`` instead, with ``floor`` (n, C)
            [m]: a channel may be given any lower bound of its margin that is
            at least its floor, in place of the margin, and the decisions, first
            hits and sample counts stay the same. (The floor is a quarter of the
            sampled interval's width times the channel's rate, plus
            :data:`FLOOR_TOL`: such a value passes every check below it, and so
            does the margin, which is larger; both are positive.) An expensive
            refinement of a channel can so be left out where its cheap lower
            bound already clears the floor.

    Returns:
        Which motions are free, and where the others collide.
    """
    e = margin0.shape[0]
    free = np.ones(e, dtype=bool)
    hit = np.full(e, np.nan)
    ends_bad = (margin0.min(axis=1, initial=np.inf) < 0) | (margin1.min(axis=1, initial=np.inf) < 0)
    free[ends_bad] = False
    hit[margin0.min(axis=1, initial=np.inf) < 0] = 0.0
    hit[(margin1.min(axis=1, initial=np.inf) < 0) & np.isnan(hit)] = 1.0
    # pending intervals: motion index, s0, s1, margins at both ends
    idx = np.flatnonzero(~ends_bad)
    s0 = np.zeros(idx.size)
    s1 = np.ones(idx.size)
    m0, m1 = margin0[idx], margin1[idx]
    samples = 0
    depth = 0
    while idx.size:
        half = (0.5 * (s1 - s0))[:, None] * rate[idx]
        ok = np.all((m0 >= half) & (m1 >= half), axis=1)
        idx, s0, s1, m0, m1 = idx[~ok], s0[~ok], s1[~ok], m0[~ok], m1[~ok]
        if not idx.size:
            break
        alive = free[idx]
        idx, s0, s1, m0, m1 = idx[alive], s0[alive], s1[alive], m0[alive], m1[alive]
        if not idx.size:
            break
        if depth >= max_depth:
            free[idx] = False
            break
        depth += 1
        mid = 0.5 * (s0 + s1)
        if floors:  # (a NaN rate: no floor at all; a negative one: none under zero)
            floor = (0.25 * (s1 - s0))[:, None] * rate[idx]
            floor = np.where(np.isnan(floor), np.inf, np.maximum(floor, 0.0)) + FLOOR_TOL
            mm = margins(idx, mid, floor)
        else:
            mm = margins(idx, mid)
        samples += idx.size
        bad = mm.min(axis=1, initial=np.inf) < 0
        if np.any(bad):
            # the smallest colliding midpoint of each motion at this level: written last
            order = np.argsort(-mid[bad], kind="stable")
            bi, bm = idx[bad][order], mid[bad][order]
            first = np.isnan(hit[bi]) | (bm < hit[bi])
            hit[bi[first]] = bm[first]
            free[bi] = False
        keep = ~bad & free[idx]
        idx, s0, s1, m0, m1, mid, mm = (
            idx[keep], s0[keep], s1[keep], m0[keep], m1[keep], mid[keep], mm[keep]
        )
        idx = np.concatenate([idx, idx])
        s0, s1 = np.concatenate([s0, mid]), np.concatenate([mid, s1])
        m0, m1 = np.concatenate([m0, mm]), np.concatenate([mm, m1])
    return MotionCheck(free, hit, samples)
