"""Moving the vertices of a certified composite polyline to shorten its timed duration.

Shortcuts (:func:`planner.trajectory.composite.shortcut`) make the path short in
joint space, but what the cell runs is its time under the joint limits, with
blended corners, and a blend cuts the corner it rounds: next to an obstacle it
fails its certificate and is halved, and the arms slow down there. This module
scores a path by the duration TOPP-RA gives it with its blends
(:func:`planner.trajectory.timing.timed_duration`, on a coarse grid) and
improves that score by a seeded random local search, in the spirit of OMPL's
``PathSimplifier::perturbPath`` but scored by time:

1. one vertex is added at the middle of the segment that takes longest at
   full speed (room for the path to bend where it matters most);
2. every blend gets the largest share of :data:`~planner.trajectory.timing.BLEND_SHARE`,
   halved up to :data:`~planner.trajectory.timing.MAX_HALVINGS` times, whose
   curve passes the certificate (its chords at :data:`BLEND_CHORDS` points);
3. a move displaces one interior vertex by a random step, scaled per joint by
   its velocity limit, whose length is a time [s] that grows after a success
   and shrinks after a failure; it is kept only when the score drops and the
   two segments at the vertex and the three blends around it pass the
   certificate (after a cheap point check of :data:`PROBES` points along each
   segment and the blends' chord ends, which rejects most failing moves).

A move may also be bounded by a composite length, so that smoothing as a
whole never lengthens the path. The result therefore has certified segments,
and its blends passed the same check the timing makes (the timing still
certifies every sampled chord and halves a blend where one fails). The ends
never move.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.trajectory.composite import (
    CompositeSpace,
    composite_length,
    drop_repeats,
    time_metric,
)
from planner.trajectory.timing import (
    BLEND_SHARE,
    MAX_HALVINGS,
    BlendedPath,
    timed_duration,
)

__all__ = ["BLEND_CHORDS", "SCORE_GRID", "Refined", "blend_shares", "refine"]

#: Vertices added, one at a time, in the middle of the slowest segment before the moves.
INSERTS = 1

#: Points along a blend whose chords are certified while refining [-].
BLEND_CHORDS = 12

#: TOPP-RA grid points per line and per blend of the score (the timing uses 16 and 96; on
#: the test cells the coarse score is within 0.5 % of the fine duration).
SCORE_GRID = (8, 16)


#: Points along a moved vertex's segments checked before their certificate (a cheap reject).
PROBES = 16
_PROBE = np.linspace(0.0, 1.0, PROBES + 1)[1:]


@dataclass(frozen=True)
class Refined:
    """A refined composite polyline and its blends.

    Attributes:
        q: Vertices (K, dim) [rad], no two consecutive ones equal.
        share: Blend share per interior vertex (K - 2,) (0: a stop).
        score: Its duration on the coarse grid [s].
        start_score: The input's duration on the coarse grid, with its blends
            certified the same way [s].
        moves: Vertex moves kept [-].
        tries: Vertex moves scored [-].
    """

    q: np.ndarray
    share: np.ndarray
    score: float
    start_score: float
    moves: int
    tries: int


def _blend_chords(path: BlendedPath, vertices: set[int]) -> tuple[np.ndarray, np.ndarray]:
    """The chords (starts, ends) of the blends at the given vertices of a path."""
    a, b = [], []
    for k, piece in enumerate(path.pieces):
        if piece[0] == "blend" and path.owners[k][0] in vertices:
            x = path(np.linspace(path.breaks[k], path.breaks[k + 1], BLEND_CHORDS + 1))
            a.append(x[:-1])
            b.append(x[1:])
    dim = path.vertices.shape[1]
    return ((np.vstack(a), np.vstack(b)) if a else (np.zeros((0, dim)), np.zeros((0, dim))))


def blend_shares(space: CompositeSpace, q: np.ndarray) -> np.ndarray:
    """Per interior vertex, the largest blend share whose curve passes the certificate.

    Starting from :data:`BLEND_SHARE`, a failing blend is halved (all failing
    ones at once), and after :data:`MAX_HALVINGS` halvings it becomes a stop (0).

    Args:
        space: The composite space and its certificate.
        q: Composite polyline (K, dim) [rad] without repeated rows.

    Returns:
        The shares (K - 2,).
    """
    share = np.full(max(len(q) - 2, 0), BLEND_SHARE)
    halvings = np.zeros(len(share), dtype=int)
    todo = set(range(1, len(q) - 1))
    while todo:
        path = BlendedPath(q, share)
        failed = set()
        for v in sorted(todo):
            a, b = _blend_chords(path, {v})
            if len(a) and not space.certify(a, b).all():
                failed.add(v)
        for v in failed:
            halvings[v - 1] += 1
            share[v - 1] = 0.0 if halvings[v - 1] > MAX_HALVINGS else share[v - 1] / 2
        # a shrunk blend changes no other blend (each keeps to its half of a segment)
        todo = {v for v in failed if share[v - 1] > 0}
    return share


def _longest_split(q: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """The polyline with a vertex added in the middle of its slowest segment at full speed."""
    k = int(np.argmax(time_metric(q[:-1], q[1:], vel)))
    return np.vstack([q[:k + 1], 0.5 * (q[k] + q[k + 1]), q[k + 1:]])


def refine(space: CompositeSpace, q: np.ndarray, vel: np.ndarray, acc: np.ndarray,
           rate: float, *, iterations: int = 300, patience: int = 40, seed: int = 0,
           first_step: float = 0.2, least_step: float = 0.003,
           max_length: float = np.inf,
           bounds: tuple[np.ndarray, np.ndarray] | None = None) -> Refined:
    """Move interior vertices of a certified polyline where that shortens its timed duration.

    Args:
        space: The composite space and its certificate.
        q: Certified composite polyline (K, dim) [rad], start to goal.
        vel: Velocity limits (dim,) [rad/s].
        acc: Acceleration limits (dim,) [rad/s^2].
        rate: Sample rate of the trajectory [Hz] (a stop rests one period).
        iterations: Moves scored at most.
        patience: Failed moves in a row, at the least step, before it stops.
        seed: Seed of the random moves.
        first_step: First step, as the time its slowest joint needs at full speed [s].
        least_step: Smallest step [s].
        max_length: Longest composite length [rad] a move may leave the path
            with (the caller's promise that smoothing never lengthens).
        bounds: Joint position limits (lower, upper), each (dim,) [rad]: a
            moved vertex is clipped into them (blends are convex combinations
            of their segments' points, so they stay inside too).

    Returns:
        The refined polyline with its blend shares, never scored slower than
        the input with its certified blends.
    """
    vel = np.asarray(vel, dtype=float)
    q = drop_repeats(np.asarray(q, dtype=float))
    if len(q) < 2:
        return Refined(q, np.zeros(0), 0.0, 0.0, 0, 0)
    start_share = blend_shares(space, q)
    start_score = timed_duration(q, start_share, vel, acc, rate, SCORE_GRID)
    best = Refined(q, start_share, start_score, start_score, 0, 0)
    if iterations <= 0:
        return best
    for _ in range(INSERTS):
        q = _longest_split(q, vel)
    share = blend_shares(space, q)
    score = timed_duration(q, share, vel, acc, rate, SCORE_GRID)
    rng = np.random.default_rng(seed)
    step, idle, moves, tries = float(first_step), 0, 0, 0
    for _ in range(int(iterations)):
        if idle >= patience:
            break
        tries += 1
        k = int(rng.integers(1, len(q) - 1))
        d = rng.normal(size=q.shape[1]) * vel
        d *= step / max(float(np.max(np.abs(d) / vel)), 1e-300)
        c = q.copy()
        c[k] = q[k] + d if bounds is None else np.clip(q[k] + d, bounds[0], bounds[1])
        if np.all(c[k] == c[k - 1]) or np.all(c[k] == c[k + 1]):
            continue
        if composite_length(c) > max_length:
            step = max(step * 0.93, least_step)
            continue
        s = timed_duration(c, share, vel, acc, rate, SCORE_GRID)
        if s < score:
            path = BlendedPath(c, share)
            ba, bb = _blend_chords(path, {k - 1, k, k + 1})
            a = np.vstack([c[k - 1:k + 1], ba])
            b = np.vstack([c[k:k + 2], bb])
            probe = np.vstack([ba, c[k - 1] + _PROBE[:, None] * (c[k] - c[k - 1]),
                               c[k] + _PROBE[:, None] * (c[k + 1] - c[k])])
            if space.clear_at(probe) and space.certify(a, b).all():
                q, score = c, s
                moves += 1
                step *= 1.5
                idle = 0
                continue
        step = max(step * 0.93, least_step)
        idle = idle + 1 if step <= least_step else 0
    if score < best.score:
        return Refined(q, share, score, start_score, moves, tries)
    return Refined(best.q, best.share, best.score, start_score, moves, tries)
