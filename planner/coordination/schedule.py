"""Scheduling along fixed paths: which arm advances at each tick, and which waits.

Every arm keeps its path (waypoints ``q_0 .. q_m``, joints linear between
them, e.g. the phase-1 paths of :func:`planner.coordination.plan`); only the
timing changes. Time runs in *ticks*. At each tick every arm either advances
one waypoint (``k -> k + 1``, joints linear in the tick) or rests where it is,
and all arms that advance move together. A schedule is therefore a monotone
path through the *coordination space*: the grid of index tuples
``(k_1, .., k_N)``, ``0 <= k_a <= m_a``, from ``(0, .., 0)`` to
``(m_1, .., m_N)``, where each step adds 0 or 1 to every index (not all 0).

Collisions are pairwise, so four tables per arm pair (a, b) decide every
step (True: free, certified at the clearance):

* ``rest[i, j]``: a at waypoint i, b at waypoint j;
* ``move_a[i, j]``: a moves ``i -> i + 1`` while b rests at j;
* ``move_b[i, j]``: b moves ``j -> j + 1`` while a rests at i;
* ``move_both[i, j]``: both move in one tick, ``i -> i + 1`` and ``j -> j + 1``,
  linearly in the shared tick (the lockstep motion).

The tables are computed once per pair (:func:`pair_tables`): the node table
with the batched SSV kernels (:func:`planner.world.bodies_distances`), the
motions with the certified check of :func:`planner.world.certify_motions`
(rate bounds from :meth:`planner.world.ArmBodies.joint_levers`, exactly as
the lockstep check of :mod:`planner.coordination.collisions`), so nothing
passes through anything between two waypoints.

:func:`search_schedule` then finds, by A* over the coordination space, the
schedule with the fewest ticks (the makespan) and, among those, the least
total waiting (ticks an arm rests before it has reached its goal). Its edge
costs are integers, ``BIG + w`` with ``w`` the arms that wait during the tick
and ``BIG = (N - 1) sum(m_a) + 1`` (more than any schedule's total waiting:
every tick advances at least one arm, so no schedule has more than
``sum(m_a)`` ticks), so the lexicographic order (ticks, waiting) is exact; the
heuristic ``BIG * max_a(m_a - k_a)`` is consistent. The search sees every
step the tables allow, so it is complete at waypoint resolution: when it
raises :class:`NoSchedule`, no schedule of these paths exists at that
resolution (``tests/test_schedule.py`` checks this against brute force).
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from planner.errors import PlannerError
from planner.results import ArmPath, lockstep_indices
from planner.world import (
    ArmBodies,
    CapsuleBodies,
    bodies_distances,
    motion_bounds,
    pair_distances,
    pair_motions_free,
)

__all__ = [
    "NoSchedule",
    "PairGeometry",
    "PairTables",
    "Schedule",
    "all_pair_tables",
    "lockstep_schedule",
    "pair_tables",
    "schedule_conflicts",
    "schedule_paths",
    "search_schedule",
    "waypoints_of",
]

PathLike = ArmPath | np.ndarray | Sequence[Sequence[float]]


class NoSchedule(PlannerError):
    """No collision-free schedule exists along the given paths (at waypoint resolution).

    Attributes:
        arms: The arms (indices) whose pairwise tables stopped the search.
        pairs: The arm pairs (a, b) that rejected at least one step.
        expanded: Coordination-space nodes the search expanded.
        reached: The explored index tuple closest to the goal (largest sum).
    """

    def __init__(self, arms: tuple[int, ...], pairs: tuple[tuple[int, int], ...],
                 expanded: int, reached: tuple[int, ...], message: str) -> None:
        """Keep the data and the message."""
        self.arms = arms
        self.pairs = pairs
        self.expanded = expanded
        self.reached = reached
        super().__init__(message)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=bool)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class PairTables:
    """The collision tables of one arm pair along fixed paths (True: free).

    With ``m + 1`` waypoints for arm ``a`` and ``n + 1`` for arm ``b``:

    Attributes:
        arms: The arm indices ``(a, b)``, ``a != b``.
        rest: (m + 1, n + 1): a at waypoint i and b at waypoint j.
        move_a: (m, n + 1): a moves ``i -> i + 1`` while b rests at j.
        move_b: (m + 1, n): b moves ``j -> j + 1`` while a rests at i.
        move_both: (m, n): both move in one tick, ``i -> i + 1`` and ``j -> j + 1``.

    Raises:
        PlannerError: Shapes that do not fit together, or ``a == b``.
    """

    arms: tuple[int, int]
    rest: np.ndarray
    move_a: np.ndarray
    move_b: np.ndarray
    move_both: np.ndarray

    def __post_init__(self) -> None:
        """Check the shapes and make the tables read-only."""
        a, b = self.arms
        if a == b:
            raise PlannerError(f"a pair needs two different arms, got {self.arms}")
        rest = np.asarray(self.rest)
        if rest.ndim != 2 or min(rest.shape) < 1:
            raise PlannerError(f"rest must be (m + 1, n + 1) with m, n >= 0, got {rest.shape}")
        p, q = rest.shape
        want = {"move_a": (p - 1, q), "move_b": (p, q - 1), "move_both": (p - 1, q - 1)}
        for name, shape in want.items():
            got = np.shape(getattr(self, name))
            if got != shape:
                raise PlannerError(f"{name} must have shape {shape} for rest {rest.shape}, "
                                   f"got {got}")
        for name in ("rest", *want):
            object.__setattr__(self, name, _readonly(np.asarray(getattr(self, name))))

    @property
    def shape(self) -> tuple[int, int]:
        """Waypoints of the two arms, ``(m + 1, n + 1)``."""
        return self.rest.shape

    @classmethod
    def free(cls, arms: tuple[int, int], waypoints_a: int, waypoints_b: int) -> PairTables:
        """Tables of a pair that never conflicts (every entry True)."""
        p, q = waypoints_a, waypoints_b
        return cls(arms, np.ones((p, q), bool), np.ones((p - 1, q), bool),
                   np.ones((p, q - 1), bool), np.ones((p - 1, q - 1), bool))


@dataclass(frozen=True)
class Schedule:
    """A timing of fixed paths: each arm's waypoint at every tick.

    Attributes:
        tick_waypoint: Per arm, its waypoint at ticks ``0 .. makespan_ticks``:
            starts at 0, steps of 0 or 1, ends at the arm's last waypoint.
        makespan_ticks: Number of ticks until every arm is at its goal.
        waits: Per arm, the ticks it rests before reaching its goal.
        expanded: Coordination-space nodes the search expanded (0: not searched).
        q: Per arm, its configuration at every tick, ``(makespan_ticks + 1, nq)``
            [rad], when the schedule was made from paths (:func:`schedule_paths`);
            empty otherwise (see :meth:`rows`).

    Raises:
        PlannerError: Tick rows of different lengths, not starting at 0 or with
            steps other than 0 and 1.
    """

    tick_waypoint: tuple[tuple[int, ...], ...]
    makespan_ticks: int = field(init=False)
    waits: tuple[int, ...] = field(init=False)
    expanded: int = 0
    q: tuple[np.ndarray, ...] = field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        """Check the rows and derive the makespan and the waiting."""
        rows = tuple(tuple(int(k) for k in row) for row in self.tick_waypoint)
        if not rows or any(len(r) != len(rows[0]) for r in rows) or not rows[0]:
            raise PlannerError("tick_waypoint needs one non-empty row per arm, all of one "
                               "length (ticks + 1)")
        for a, r in enumerate(rows):
            if r[0] != 0:
                raise PlannerError(f"arm {a} does not start at waypoint 0 (got {r[0]})")
            steps = np.diff(r)
            if steps.size and (steps.min() < 0 or steps.max() > 1):
                raise PlannerError(f"arm {a} steps by other than 0 or 1 per tick")
        object.__setattr__(self, "tick_waypoint", rows)
        object.__setattr__(self, "makespan_ticks", len(rows[0]) - 1)
        waits = []
        for r in rows:
            arrive = r.index(r[-1])  # first tick at the goal
            waits.append(arrive - r[-1])
        object.__setattr__(self, "waits", tuple(waits))
        qs = tuple(np.asarray(q) for q in self.q)
        for q in qs:
            q.setflags(write=False)
        object.__setattr__(self, "q", qs)

    @property
    def total_waits(self) -> int:
        """Sum of :attr:`waits` [ticks]."""
        return sum(self.waits)

    @property
    def lengths(self) -> tuple[int, ...]:
        """Waypoints per arm (last waypoint + 1)."""
        return tuple(r[-1] + 1 for r in self.tick_waypoint)

    def advancing(self, tick: int) -> tuple[bool, ...]:
        """Which arms advance during tick ``tick`` (from ``tick`` to ``tick + 1``)."""
        return tuple(r[tick + 1] > r[tick] for r in self.tick_waypoint)

    def rows(self, paths: Sequence[PathLike]) -> list[np.ndarray]:
        """Every arm's configuration at every tick, each ``(makespan_ticks + 1, nq)`` [rad].

        Raises:
            PlannerError: A path whose number of waypoints does not fit.
        """
        qs = [waypoints_of(p) for p in paths]
        if [len(q) for q in qs] != list(self.lengths):
            raise PlannerError(f"paths with {[len(q) for q in qs]} waypoints do not fit a "
                               f"schedule of {list(self.lengths)}")
        return [q[list(r)] for q, r in zip(qs, self.tick_waypoint, strict=True)]


def waypoints_of(path: PathLike) -> np.ndarray:
    """A path's waypoints as a float array (waypoints, nq) [rad] (an ``ArmPath``'s ``q``)."""
    q = path.q if isinstance(path, ArmPath) else path
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or len(q) < 1:
        raise PlannerError(f"a path needs shape (waypoints, nq), got {q.shape}")
    return q


def lockstep_schedule(lengths: Sequence[int]) -> Schedule:
    """The paper's lockstep as a schedule: at tick t every arm is at ``min(t, len - 1)``."""
    if not lengths or min(lengths) < 1:
        raise PlannerError(f"every arm needs at least one waypoint, got {list(lengths)}")
    idx = lockstep_indices(lengths)  # the one home of the lockstep rule
    return Schedule(tuple(tuple(idx[:, a].tolist()) for a in range(len(lengths))))


# -- the search -----------------------------------------------------------------------------
def _check_tables(lengths: Sequence[int], tables: Sequence[PairTables]) -> None:
    n = len(lengths)
    seen = set()
    for t in tables:
        a, b = t.arms
        if not (0 <= a < n and 0 <= b < n):
            raise PlannerError(f"tables for arms {t.arms}, but there are {n} arms")
        key = (min(a, b), max(a, b))
        if key in seen:
            raise PlannerError(f"two tables for the arm pair {key}")
        seen.add(key)
        if t.shape != (lengths[a], lengths[b]):
            raise PlannerError(f"tables of arms {t.arms} are for {t.shape} waypoints, the "
                               f"paths have {(lengths[a], lengths[b])}")


def search_schedule(lengths: Sequence[int], tables: Sequence[PairTables], *,
                    names: Sequence[str] | None = None) -> Schedule:
    """The schedule of least makespan, then least total waiting (A* on the tables).

    Args:
        lengths: Waypoints per arm (``m_a + 1``, at least 1).
        tables: Collision tables per arm pair; a pair without a table never
            conflicts.
        names: Arm names for the error message (default ``arm 0``, ``arm 1``...).

    Returns:
        The optimal schedule (its ``q`` is empty: see :meth:`Schedule.rows`).

    Raises:
        NoSchedule: No schedule exists (the start, the goal or every way
            between them is blocked).
        PlannerError: Tables that do not fit the lengths.
    """
    lengths = [int(v) for v in lengths]
    if not lengths or min(lengths) < 1:
        raise PlannerError(f"every arm needs at least one waypoint, got {lengths}")
    _check_tables(lengths, tables)
    n_arms = len(lengths)
    label = list(names) if names is not None else [f"arm {a}" for a in range(n_arms)]
    goal = tuple(v - 1 for v in lengths)
    start = (0,) * n_arms
    # per pair, python lists (fast scalar lookups); oriented so that p < q
    pairs = []
    for t in tables:
        a, b = t.arms
        rest, ma, mb, mab = t.rest, t.move_a, t.move_b, t.move_both
        if a > b:
            a, b = b, a
            rest, ma, mb, mab = rest.T, mb.T, ma.T, mab.T
        pairs.append((a, b, rest.tolist(), ma.tolist(), mb.tolist(), mab.tolist()))
    rejected = [0] * len(pairs)

    def rest_ok(k: tuple[int, ...]) -> int:
        """-1 when every pair may rest at k, else the index of the first pair that may not."""
        for p, (a, b, rest, _, _, _) in enumerate(pairs):
            if not rest[k[a]][k[b]]:
                return p
        return -1

    for k, what in ((start, "start"), (goal, "goal")):
        p = rest_ok(k)
        if p >= 0:
            a, b = pairs[p][:2]
            raise NoSchedule((a, b), ((a, b),), 0, start,
                             f"{label[a]} and {label[b]} collide at their {what} waypoints: "
                             "no schedule exists")
    big = (n_arms - 1) * sum(goal) + 1
    moves = [d for d in itertools.product((0, 1), repeat=n_arms) if any(d)]
    moves.sort(key=lambda d: (-sum(d), d[::-1]))  # all together first: deterministic order

    def h(k: tuple[int, ...]) -> int:
        return big * max(g - v for g, v in zip(goal, k, strict=True))

    g_best: dict[tuple[int, ...], int] = {start: 0}
    parent: dict[tuple[int, ...], tuple[int, ...] | None] = {start: None}
    closed: set[tuple[int, ...]] = set()
    counter = 0
    heap = [(h(start), h(start), counter, start)]
    expanded = 0
    reached = start
    while heap:
        _, _, _, k = heapq.heappop(heap)
        if k in closed:
            continue
        closed.add(k)
        expanded += 1
        if sum(k) > sum(reached):
            reached = k
        if k == goal:
            break
        gk = g_best[k]
        for d in moves:
            if any(di and ki == gi for di, ki, gi in zip(d, k, goal, strict=True)):
                continue  # an arm at its goal cannot advance
            nxt = tuple(ki + di for ki, di in zip(k, d, strict=True))
            if nxt in closed:
                continue
            ok = True
            for p, (a, b, rest, ma, mb, mab) in enumerate(pairs):
                da, db = d[a], d[b]
                if da and db:
                    free = mab[k[a]][k[b]]
                elif da:
                    free = ma[k[a]][k[b]]
                elif db:
                    free = mb[k[a]][k[b]]
                else:
                    continue  # both rest: k is free already
                if not (free and rest[nxt[a]][nxt[b]]):
                    rejected[p] += 1
                    ok = False
                    break
            if not ok:
                continue
            waiting = sum(1 for di, ki, gi in zip(d, k, goal, strict=True)
                          if not di and ki < gi)
            ng = gk + big + waiting
            if ng < g_best.get(nxt, ng + 1):
                g_best[nxt] = ng
                parent[nxt] = k
                counter += 1
                hn = h(nxt)
                heapq.heappush(heap, (ng + hn, hn, counter, nxt))
    else:
        blocking = tuple(pairs[p][:2] for p in range(len(pairs)) if rejected[p])
        arms = tuple(sorted({a for pr in blocking for a in pr}))
        raise NoSchedule(arms, blocking, expanded, reached,
                         f"no collision-free schedule along the paths: "
                         f"{', '.join(f'{label[a]}-{label[b]}' for a, b in blocking)} block "
                         f"every way on (furthest waypoints reached {list(reached)} of "
                         f"{list(goal)}, {expanded} nodes expanded)")
    states = []
    k: tuple[int, ...] | None = goal
    while k is not None:
        states.append(k)
        k = parent[k]
    states.reverse()
    rows = tuple(tuple(s[a] for s in states) for a in range(n_arms))
    return Schedule(rows, expanded=expanded)


def schedule_conflicts(schedule: Schedule,
                       tables: Sequence[PairTables]) -> list[tuple[int, int, int]]:
    """The ticks at which a schedule breaks the tables.

    Returns:
        ``(tick, a, b)`` for every tick (``-1``: the start itself) and pair
        whose table does not allow the step (or the rest) at that tick.
    """
    rows = schedule.tick_waypoint
    _check_tables(schedule.lengths, tables)
    out = []
    for t in tables:
        a, b = t.arms
        ra, rb = rows[a], rows[b]
        if not t.rest[ra[0], rb[0]]:
            out.append((-1, a, b))
        for tick in range(schedule.makespan_ticks):
            i, j = ra[tick], rb[tick]
            da, db = ra[tick + 1] - i, rb[tick + 1] - j
            if da and db:
                free = t.move_both[i, j]
            elif da:
                free = t.move_a[i, j]
            elif db:
                free = t.move_b[i, j]
            else:
                free = True
            if not (free and t.rest[ra[tick + 1], rb[tick + 1]]):
                out.append((tick, a, b))
    return sorted(out)


# -- the geometric tables -------------------------------------------------------------------
def _segment_levers(body: ArmBodies, q: np.ndarray) -> np.ndarray:
    """Displacement bound [m] of each body over each segment of a path, (len - 1, B)."""
    if len(q) < 2:
        return np.zeros((0, len(body)))
    rho = motion_bounds(body.robot).axis_distances(q)
    return body.body_rates(q[:-1], q[1:], rho[:-1], rho[1:])


class PairGeometry:
    """Two arms along their paths: margins at waypoint pairs and certified motions.

    The margins of every body pair (distance minus clearance [m]) at every
    waypoint pair are computed once, with the batched SSV kernels; the motion
    checks reuse them as their end points.

    Args:
        body_a: Arm a's bodies.
        qa: Arm a's waypoints, (m + 1, nq_a) [rad].
        body_b: Arm b's bodies.
        qb: Arm b's waypoints, (n + 1, nq_b) [rad].
        clearance: Least distance between the arms [m].
        max_depth: Bisection depth of the certified motion check.
    """

    def __init__(self, body_a: ArmBodies, qa: np.ndarray, body_b: ArmBodies, qb: np.ndarray,
                 clearance: float, *, max_depth: int = 10) -> None:
        """Compute the waypoint-pair margins and each segment's displacement bounds."""
        self.body_a, self.body_b = body_a, body_b
        self.qa, self.qb = np.asarray(qa, dtype=float), np.asarray(qb, dtype=float)
        self.clearance = float(clearance)
        self.max_depth = int(max_depth)
        p, q = len(self.qa), len(self.qb)
        ii, jj = np.meshgrid(np.arange(p), np.arange(q), indexing="ij")
        if isinstance(body_a, CapsuleBodies) and isinstance(body_b, CapsuleBodies):
            # bodies_distances of every waypoint pair, each waypoint placed once (the
            # placement treats each row on its own: the same values)
            sa, ra = body_a.place(self.qa)
            sb, rb = body_b.place(self.qb)
            d = pair_distances(sa[ii.ravel()], ra, sb[jj.ravel()], rb)
        else:
            d = bodies_distances(body_a, self.qa[ii.ravel()], body_b, self.qb[jj.ravel()])
        self.margins = (d - self.clearance).reshape(p, q, -1)  # (m + 1, n + 1, C)
        self.levers_a = _segment_levers(body_a, self.qa)  # (m, Ba)
        self.levers_b = _segment_levers(body_b, self.qb)  # (n, Bb)

    @property
    def rest(self) -> np.ndarray:
        """Which waypoint pairs are clear, (m + 1, n + 1)."""
        return self.margins.min(axis=2) >= 0

    def _rate(self, ra: np.ndarray | None, rb: np.ndarray | None, e: int) -> np.ndarray:
        nb = len(self.body_b)
        na = len(self.body_a)
        la = np.zeros((e, na)) if ra is None else ra
        lb = np.zeros((e, nb)) if rb is None else rb
        return (la[:, :, None] + lb[:, None, :]).reshape(e, -1)

    def _distances(self, xa: np.ndarray, xb: np.ndarray) -> np.ndarray:
        return bodies_distances(self.body_a, xa, self.body_b, xb) - self.clearance

    def move_a(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Whether a moving ``i -> i + 1`` while b rests at j is certified free, (E,)."""
        i, j = np.asarray(i, dtype=int), np.asarray(j, dtype=int)
        if not i.size:
            return np.zeros(0, dtype=bool)
        qa, qb = self.qa, self.qb
        return pair_motions_free(self.body_a, qa[i], qa[i + 1], self.body_b, qb[j], qb[j],
                                 self.margins[i, j], self.margins[i + 1, j],
                                 self._rate(self.levers_a[i], None, i.size), self.clearance,
                                 self.max_depth)

    def move_b(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Whether b moving ``j -> j + 1`` while a rests at i is certified free, (E,)."""
        i, j = np.asarray(i, dtype=int), np.asarray(j, dtype=int)
        if not i.size:
            return np.zeros(0, dtype=bool)
        qa, qb = self.qa, self.qb
        return pair_motions_free(self.body_a, qa[i], qa[i], self.body_b, qb[j], qb[j + 1],
                                 self.margins[i, j], self.margins[i, j + 1],
                                 self._rate(None, self.levers_b[j], i.size), self.clearance,
                                 self.max_depth)

    def move_both(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Whether a ``i -> i + 1`` and b ``j -> j + 1`` in one tick are certified free, (E,)."""
        i, j = np.asarray(i, dtype=int), np.asarray(j, dtype=int)
        if not i.size:
            return np.zeros(0, dtype=bool)
        qa, qb = self.qa, self.qb
        return pair_motions_free(self.body_a, qa[i], qa[i + 1], self.body_b, qb[j], qb[j + 1],
                                 self.margins[i, j], self.margins[i + 1, j + 1],
                                 self._rate(self.levers_a[i], self.levers_b[j], i.size),
                                 self.clearance, self.max_depth)

    def cells(self, i: np.ndarray, j: np.ndarray, *, max_evaluations: int = 512) -> np.ndarray:
        """Whether whole cells ``[i, i + 1] x [j, j + 1]`` are certified free, (E,).

        In a cell both arms move independently inside their segments, a by
        ``s`` and b by ``u`` in [0, 1]. A channel's margin changes by at most
        ``L_a |ds| + L_b |du|`` (each arm's displacement bound over its
        segment, times the fraction moved), so a rectangle of parameters is
        free when the margins at its corners (the waypoint pairs, for a whole
        cell) or at its centre exceed half its extent in both. Rectangles that
        are not proved free are halved along the parameter with the larger
        bound and their centres checked; a negative margin is a collision. A
        cell still unproved after ``2 * max_depth`` halvings or
        ``max_evaluations`` centre evaluations counts as blocked: the check
        is conservative.

        Args:
            i: Arm a's segment per cell.
            j: Arm b's segment per cell.
            max_evaluations: Budget of centre evaluations per cell.

        Returns:
            True for cells certified free over the whole closed cell.
        """
        i, j = np.asarray(i, dtype=int), np.asarray(j, dtype=int)
        e = i.size
        free = np.zeros(e, dtype=bool)
        if not e:
            return free
        ka = self.body_a.kernels() if isinstance(self.body_a, CapsuleBodies) else None
        kb = self.body_b.kernels() if isinstance(self.body_b, CapsuleBodies) else None
        if ka is not None and kb is not None:  # the same rectangles and decisions, compiled
            return ka.certify_cells(kb, self.qa, self.qb, i, j, self.margins, self.levers_a,
                                    self.levers_b, self.clearance, self.max_depth,
                                    max_evaluations)
        m = self.margins
        corners = np.stack([m[i, j], m[i + 1, j], m[i, j + 1], m[i + 1, j + 1]])  # (4, E, C)
        la = self.levers_a[i]  # (E, Ba)
        lb = self.levers_b[j]  # (E, Bb)
        ra = self._rate(la, None, e)  # (E, C)
        rb = self._rate(None, lb, e)
        low = corners.min(axis=0)
        hit = low.min(axis=1) < 0
        ok = np.all(low >= 0.5 * (ra + rb), axis=1)
        free[ok & ~hit] = True
        pend = np.flatnonzero(~ok & ~hit)
        # pending rectangles: cell index, lower corner (s0, u0), extent (ds, du)
        cell = pend
        s0 = np.zeros(cell.size)
        u0 = np.zeros(cell.size)
        ds = np.ones(cell.size)
        du = np.ones(cell.size)
        evaluations = np.zeros(e, dtype=int)
        dead = np.zeros(e, dtype=bool)  # collision found or budget spent
        qa, qb = self.qa, self.qb
        unproved = np.zeros(e, dtype=bool)
        for depth in range(2 * self.max_depth + 1):
            alive = ~dead[cell]
            cell, s0, u0, ds, du = cell[alive], s0[alive], u0[alive], ds[alive], du[alive]
            if not cell.size:
                break
            sc, uc = s0 + 0.5 * ds, u0 + 0.5 * du
            ia, jb = i[cell], j[cell]
            mc = self._distances(qa[ia] + sc[:, None] * (qa[ia + 1] - qa[ia]),
                                 qb[jb] + uc[:, None] * (qb[jb + 1] - qb[jb]))
            np.add.at(evaluations, cell, 1)
            bad = mc.min(axis=1) < 0
            dead[cell[bad]] = True
            need_a = ra[cell] * (0.5 * ds)[:, None]
            need_b = rb[cell] * (0.5 * du)[:, None]
            proved = np.all(mc >= need_a + need_b, axis=1) & ~bad
            dead[evaluations > max_evaluations] = True
            split = ~proved & ~bad
            if depth == 2 * self.max_depth:
                unproved[cell[split]] = True
                break
            cell, s0, u0, ds, du = cell[split], s0[split], u0[split], ds[split], du[split]
            na, nb = need_a[split].max(axis=1), need_b[split].max(axis=1)
            along_s = na >= nb
            hs = np.where(along_s, 0.5 * ds, ds)
            hu = np.where(along_s, du, 0.5 * du)
            cell = np.concatenate([cell, cell])
            s0 = np.concatenate([s0, np.where(along_s, s0 + hs, s0)])
            u0 = np.concatenate([u0, np.where(along_s, u0, u0 + hu)])
            ds = np.concatenate([hs, hs])
            du = np.concatenate([hu, hu])
        free[pend] = True  # every rectangle of these cells proved, unless ...
        free[dead | unproved] = False  # ... a collision, the budget or the depth stopped it
        return free


def pair_tables(body_a: ArmBodies, qa: PathLike, body_b: ArmBodies, qb: PathLike,
                clearance: float, *, arms: tuple[int, int] = (0, 1),
                max_depth: int = 10) -> PairTables:
    """The four collision tables of one arm pair along fixed paths.

    Args:
        body_a: Arm a's bodies.
        qa: Arm a's path (waypoints, joints linear between them) [rad].
        body_b: Arm b's bodies.
        qb: Arm b's path [rad].
        clearance: Least distance between the arms [m].
        arms: The indices the tables are for.
        max_depth: Bisection depth of the certified motion check.

    Returns:
        The tables; a motion is free only when certified.
    """
    geo = PairGeometry(body_a, waypoints_of(qa), body_b, waypoints_of(qb), clearance,
                       max_depth=max_depth)
    p, q = geo.margins.shape[:2]

    def grid(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
        ii, jj = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        return ii.ravel(), jj.ravel()

    move_a = geo.move_a(*grid(p - 1, q)).reshape(p - 1, q)
    move_b = geo.move_b(*grid(p, q - 1)).reshape(p, q - 1)
    move_both = geo.move_both(*grid(p - 1, q - 1)).reshape(p - 1, q - 1)
    return PairTables(arms, geo.rest, move_a, move_b, move_both)


def all_pair_tables(bodies: Sequence[ArmBodies], paths: Sequence[PathLike], clearance: float,
                    *, max_depth: int = 10) -> list[PairTables]:
    """:func:`pair_tables` for every arm pair ``a < b``."""
    if len(bodies) != len(paths):
        raise PlannerError(f"{len(bodies)} arms but {len(paths)} paths")
    return [pair_tables(bodies[a], paths[a], bodies[b], paths[b], clearance, arms=(a, b),
                        max_depth=max_depth)
            for a in range(len(bodies)) for b in range(a + 1, len(bodies))]


def schedule_paths(bodies: Sequence[ArmBodies], paths: Sequence[PathLike], clearance: float,
                   *, max_depth: int = 10, names: Sequence[str] | None = None) -> Schedule:
    """The collision-free schedule of least makespan (then waiting) along fixed paths.

    Args:
        bodies: Every arm's collision bodies (``Cell.bodies``).
        paths: Every arm's path, e.g. ``ArmPath`` of phase 1 [rad].
        clearance: Least distance between arms [m].
        max_depth: Bisection depth of the certified motion check.
        names: Arm names for the error message.

    Returns:
        The schedule, with its per-tick configurations in ``q``.

    Raises:
        NoSchedule: No schedule exists at waypoint resolution.
    """
    qs = [waypoints_of(p) for p in paths]
    tables = all_pair_tables(bodies, qs, clearance, max_depth=max_depth)
    found = search_schedule([len(q) for q in qs], tables, names=names)
    return Schedule(found.tick_waypoint, expanded=found.expanded, q=tuple(found.rows(qs)))
