"""The coordinated plan as one path in the composite joint space of all arms, and its certificate.

The nominal schedule fixes who moves when: at tick t every arm is at its row t
(an arm that has arrived holds its goal). Stacking the arms' rows gives one
polyline in the composite joint space (the sum of the arms' joint spaces); a
straight composite segment moves every arm linearly in its own joint space over
the same parameter, so the arms' relative timing along it is fixed, whatever
clock later runs along the path. Its certificate is the one of every edge:
each arm's motion against the obstacles and itself
(:func:`planner.cspace.check_motions`) and each pair of arms moving together
(:func:`planner.coordination.prioritised.motions_free`).

:func:`shortcut` shortens the polyline by replacing stretches with straight
composite segments that are certified, which never lengthens it (the triangle
inequality) and keeps its start and goal.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from planner.coordination.cell import Cell
from planner.coordination.prioritised import motions_free
from planner.cspace import check_motions, node_margins
from planner.results import lockstep_rows
from planner.world import CapsuleBodies, bodies_distances, pair_distances

__all__ = ["CompositeSpace", "composite_length", "drop_repeats", "shortcut", "tighten",
           "time_metric", "travel_time"]


class CompositeSpace:
    """The arms of a cell stacked into one joint vector, with the certificate of segments.

    Args:
        cell: The prepared cell.
        clearance: Least distance to obstacles, between arms and within an arm [m].
        max_depth: Bisection depth of the certified checks.
        arms: The arms of the cell that take part, in order (default all);
            the others are absent (an arm alone: ``arms=[i]``).
    """

    def __init__(self, cell: Cell, clearance: float, *, max_depth: int = 10,
                 arms: Sequence[int] | None = None) -> None:
        """Index the arms' joints in the composite vector."""
        self.cell = cell
        self.clearance = float(clearance)
        self.max_depth = int(max_depth)
        self.arms = tuple(range(len(cell.arms)) if arms is None else (int(a) for a in arms))
        sizes = [cell.arms[a].robot.model.nq for a in self.arms]
        edges = np.concatenate([[0], np.cumsum(sizes)])
        self.slices = tuple(slice(int(a), int(b)) for a, b in itertools.pairwise(edges))
        self.dim = int(edges[-1])
        #: Joint position limits of the composite vector (dim,) [rad].
        self.lower = np.concatenate([cell.arms[a].robot.lower for a in self.arms])
        self.upper = np.concatenate([cell.arms[a].robot.upper for a in self.arms])
        self._fused = _FusedCapsules.of([cell.arms[a].bodies for a in self.arms])

    def stack(self, rows: Sequence[np.ndarray]) -> np.ndarray:
        """Composite rows (T, dim) from the arms' tick rows (lockstep-padded at the goals)."""
        return np.hstack(lockstep_rows([np.asarray(r, dtype=float) for r in rows]))

    def split(self, q: np.ndarray) -> list[np.ndarray]:
        """Per arm, its columns of composite rows."""
        q = np.atleast_2d(q)
        return [q[:, s] for s in self.slices]

    def clear_at(self, q: np.ndarray) -> bool:
        """Whether every composite configuration of ``q`` (N, dim) keeps the clearance.

        A point check (every arm against the obstacles and itself, every arm
        pair), necessary for the segments through these points to be certified
        and much cheaper than :meth:`certify`: a quick way to reject them.
        """
        return bool(self.clear_points(q).all())

    def clear_points(self, q: np.ndarray) -> np.ndarray:
        """Per composite configuration of ``q`` (N, dim), whether it keeps the clearance, (N,).

        The point check of :meth:`clear_at`, one answer per row. When every
        arm is a capsule model, all arms are placed once and every distance
        (capsules to obstacles, self pairs, arm pairs) comes from one kernel
        call per kind; the self pairs of arms refined on their meshes are then
        refined only in the rows whose capsules fail there (refined distances
        are never smaller), by the full check of every refined arm in those
        rows. Otherwise (and as the reference the tests compare with)
        :meth:`clear_points_per_arm`.
        """
        q = np.atleast_2d(q)
        if self._fused is None or not len(q):
            return self.clear_points_per_arm(q)
        fused = self._fused
        placed = [b.place(x) for b, x in zip(fused.bodies, self.split(q), strict=True)]
        seg = np.concatenate([p[0] for p in placed], axis=1)
        ok = np.all(self.cell.obstacles.distances(seg, fused.radii) >= self.clearance, axis=1)
        for pairs, refined in ((fused.self_pairs, fused.refined_pair), (fused.cross_pairs, None)):
            idx = np.flatnonzero(ok)
            if not idx.size or not len(pairs):
                continue
            # a NaN distance fails, as in the reference
            clear = pair_distances(seg[idx], fused.radii, seg[idx], fused.radii,
                                   pairs) >= self.clearance
            if refined is None:
                ok[idx] = np.all(clear, axis=1)
                continue
            ok[idx] = np.all(clear | refined, axis=1)
            # rows failing only on self pairs refined on the meshes: refine them
            redo = idx[ok[idx] & ~np.all(clear, axis=1)]
            if redo.size:
                parts = self.split(q[redo])
                for a in fused.refined_arms:
                    sub = np.all(node_margins(fused.bodies[a], parts[a], self.cell.obstacles,
                                              self.clearance) >= 0, axis=1)
                    ok[redo[~sub]] = False
        return ok

    def clear_points_per_arm(self, q: np.ndarray) -> np.ndarray:
        """:meth:`clear_points` arm by arm and pair by pair (any body model)."""
        q = np.atleast_2d(q)
        ok = np.ones(len(q), dtype=bool)
        arms = [self.cell.arms[a] for a in self.arms]
        parts = self.split(q)
        for arm, x in zip(arms, parts, strict=True):
            idx = np.flatnonzero(ok)
            if not idx.size:
                return ok
            ok[idx] = np.all(node_margins(arm.bodies, x[idx], self.cell.obstacles,
                                          self.clearance) >= 0, axis=-1)
        for i, j in itertools.combinations(range(len(arms)), 2):
            idx = np.flatnonzero(ok)
            if not idx.size:
                return ok
            ok[idx] = np.all(bodies_distances(arms[i].bodies, parts[i][idx], arms[j].bodies,
                                              parts[j][idx]) >= self.clearance, axis=-1)
        return ok

    def certify(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """Which straight composite segments ``q0[e] -> q1[e]`` are certified clear, (E,).

        Every arm against the obstacles and itself, and every pair of arms
        moving together along the same parameter.
        """
        q0, q1 = np.atleast_2d(q0), np.atleast_2d(q1)
        ok = np.ones(len(q0), dtype=bool)
        if not len(q0):
            return ok
        arms = [self.cell.arms[a] for a in self.arms]
        a0, a1 = self.split(q0), self.split(q1)
        for i, arm in enumerate(arms):
            moving = np.flatnonzero(ok & np.any(a0[i] != a1[i], axis=1))
            if moving.size:
                ok[moving] = check_motions(arm.bodies, a0[i][moving], a1[i][moving],
                                           self.cell.obstacles, self.clearance,
                                           max_depth=self.max_depth)
        for i, j in itertools.combinations(range(len(arms)), 2):
            idx = np.flatnonzero(ok)
            if not idx.size:
                break
            ok[idx] = motions_free(arms[i].bodies, a0[i][idx], a1[i][idx], arms[j].bodies,
                                   a0[j][idx], a1[j][idx], self.clearance,
                                   max_depth=self.max_depth)
        return ok


class _FusedCapsules:
    """The capsules of several arms as one set: radii, and every pair a point check needs."""

    def __init__(self, bodies: list[CapsuleBodies]) -> None:
        self.bodies = bodies
        self.radii = np.concatenate([b.robot.capsule_radii for b in bodies])
        sizes = [len(b.robot.capsules) for b in bodies]
        start = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        pairs, refined, cross = [], [], []
        for b, o in zip(bodies, start, strict=True):
            pairs.append(np.asarray(b.self_pairs, dtype=int).reshape(-1, 2) + o)
            refined.append(np.full(len(pairs[-1]), b.refined))
        for i, j in itertools.combinations(range(len(bodies)), 2):
            ii, jj = np.meshgrid(np.arange(sizes[i]) + start[i], np.arange(sizes[j]) + start[j],
                                 indexing="ij")
            cross.append(np.stack([ii.ravel(), jj.ravel()], axis=1))
        #: Self pairs of every arm, in the fused capsule indices (P, 2), and which arm's
        #: capsules are refined on meshes (P,).
        self.self_pairs = np.concatenate(pairs)
        self.refined_pair = np.concatenate(refined)
        #: Every capsule pair of two different arms (C, 2).
        self.cross_pairs = np.concatenate(cross) if cross else np.zeros((0, 2), dtype=int)
        self.refined_arms = [a for a, b in enumerate(bodies) if b.refined]

    @classmethod
    def of(cls, bodies: list) -> _FusedCapsules | None:
        """The fused set, or None unless every arm is a plain capsule model."""
        if not bodies or not all(type(b) is CapsuleBodies for b in bodies):
            return None
        return cls(bodies)


def composite_length(q: np.ndarray) -> float:
    """Length of a composite polyline [rad] (sum of the norms of its steps)."""
    q = np.asarray(q, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1))) if len(q) > 1 else 0.0


def drop_repeats(q: np.ndarray) -> np.ndarray:
    """Rows equal to the previous one removed (nobody moves there)."""
    keep = np.ones(len(q), dtype=bool)
    keep[1:] = np.any(np.diff(q, axis=0) != 0, axis=1)
    return q[keep]


def shortcut(space: CompositeSpace, q: np.ndarray, *, rounds: int = 30, batch: int = 16,
             seed: int = 0, patience: int = 6) -> np.ndarray:
    """Shorten a certified composite polyline by certified straight shortcuts.

    First a greedy pass (from each kept vertex, the farthest later vertex it
    joins in a straight certified segment, tried in batches), then random
    pairs of vertices (``rounds`` batches of ``batch``, seeded; stopping after
    ``patience`` batches in a row without a shortcut). A shortcut
    replaces the vertices between its ends, so the polyline keeps its ends,
    and by the triangle inequality it never gets longer.

    Args:
        space: The composite space and its certificate.
        q: Composite polyline (K, dim) [rad] whose segments are certified.
        rounds: Batches of random shortcuts.
        batch: Shortcuts certified per batch.
        seed: Seed of the random pairs.
        patience: Unproductive batches before it stops.

    Returns:
        The shortened polyline.
    """
    q = drop_repeats(np.asarray(q, dtype=float))
    if len(q) <= 2:
        return q
    # greedy: from vertex i, the farthest j (tried from far to near, a batch at a time)
    out = [q[0]]
    i = 0
    while i < len(q) - 1:
        best = i + 1
        far = len(q) - 1
        while far > i + 1:
            js = np.arange(far, max(i + 1, far - batch), -1)
            ok = space.certify(np.repeat(q[i][None], len(js), axis=0), q[js])
            if ok.any():
                best = int(js[np.argmax(ok)])
                break
            far -= batch
        out.append(q[best])
        i = best
    q = np.array(out)
    rng = np.random.default_rng(seed)
    idle = 0
    for _ in range(rounds):
        if len(q) <= 2 or idle >= patience:
            break
        n = len(q)
        a = rng.integers(0, n - 2, size=batch)
        b = np.minimum(n - 1, a + 2 + rng.integers(0, max(1, n - 2), size=batch))
        keep = b - a >= 2
        a, b = a[keep], b[keep]
        if not len(a):
            continue
        ok = space.certify(q[a], q[b])
        if not ok.any():
            idle += 1
            continue
        idle = 0
        # apply the certified shortcuts that do not overlap, the biggest gains first
        gains = [(composite_length(q[x:y + 1]) - float(np.linalg.norm(q[y] - q[x])), x, y)
                 for x, y, k in zip(a, b, ok, strict=True) if k]
        gains.sort(reverse=True)
        removed = np.zeros(n, dtype=bool)
        used: list[tuple[int, int]] = []
        for _, x, y in gains:
            if any(not (y <= u or x >= v) for u, v in used):
                continue
            used.append((x, y))
            removed[x + 1:y] = True
        q = q[~removed]
    return q


def time_metric(a: np.ndarray, b: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Travel time [s] of straight moves ``a -> b`` at full speed: their slowest joint's."""
    return np.max(np.abs(np.asarray(b) - np.asarray(a)) / vel, axis=-1)


def travel_time(q: np.ndarray, vel: np.ndarray) -> float:
    """Velocity-limited time [s] of a polyline: per segment, its slowest joint at full speed."""
    q = np.asarray(q, dtype=float)
    if len(q) < 2:
        return 0.0
    return float(np.sum(time_metric(q[:-1], q[1:], vel)))


def tighten(space: CompositeSpace, q: np.ndarray, vel: np.ndarray, *, sweeps: int = 6,
            steps: tuple[float, ...] = (1.0, 0.5, 0.25)) -> np.ndarray:
    """Pull interior vertices towards their neighbours' midpoint while it saves travel time.

    A vertex moves only when both segments at it stay certified and the
    velocity-limited travel time (:func:`travel_time`, the time the timing is
    bounded below by) drops, so the result is certified and no slower by that
    measure; the ends never move.

    Args:
        space: The composite space and its certificate.
        q: Certified composite polyline (K, dim) [rad].
        vel: Velocity limits (dim,) [rad/s].
        sweeps: Passes over the vertices.
        steps: Fractions of the way to the midpoint tried, in order.

    Returns:
        The tightened polyline.
    """
    q = np.array(q, dtype=float)
    vel = np.asarray(vel, dtype=float)
    for _ in range(sweeps):
        moved = False
        for k in range(1, len(q) - 1):
            mid = 0.5 * (q[k - 1] + q[k + 1])
            base = travel_time(q[k - 1:k + 2], vel)
            cands = [q[k] + a * (mid - q[k]) for a in steps]
            gains = [base - travel_time(np.stack([q[k - 1], c, q[k + 1]]), vel) for c in cands]
            order = [i for i in np.argsort(gains)[::-1] if gains[i] > 1e-9 * (base + 1e-300)]
            if not order:
                continue
            c = np.array([cands[i] for i in order])
            ok_a = space.certify(np.repeat(q[k - 1][None], len(c), axis=0), c)
            ok_b = space.certify(c, np.repeat(q[k + 1][None], len(c), axis=0))
            good = np.flatnonzero(ok_a & ok_b)
            if good.size:
                q[k] = c[good[0]]
                moved = True
        if not moved:
            break
    return drop_repeats(q)
