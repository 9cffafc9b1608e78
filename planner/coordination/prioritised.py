"""Prioritised planning in space-time: the last resort of ``coordination = "auto"``.

When neither the paper's method nor scheduling the phase-1 paths coordinates
the arms, the arms are planned one after another, in a priority order, each
over the states (Cspace node, tick) with waiting allowed, against the timed
paths of the arms planned before it.

The order: arms with the longer phase-1 path (end-effector length) first, they
have the most to do; ties keep the scenario's order. When an arm finds no
path, it moves to the front and the order is tried again; when the paths
found admit no delay-robust dependencies, the arm last in the order moves to
the front. When the order a rule asks for was tried already, the next untried permutation
(in the order of the first one) is taken. At most ``N * N`` orders are tried
for N arms, each one once.

**The search of one arm** (A* in space-time): from (node, t) the arm moves to
a neighbouring node or stays, arriving at tick t + 1. A step is allowed when
it is certified clear (the certified motion check of every edge, both arms
moving linearly within the tick) of

* every arm planned before it, moving along its timed path in the same tick;
* every arm planned before it, *at rest at its goal* (a reservation);
* every arm planned after it, *at rest at its start* (a reservation).

After the last earlier arm has arrived nothing moves any more, so ticks past
that one are one state: the search is finite, and complete at grid
resolution for the reservations. The goal counts as reached at tick t when
resting there is clear of the earlier arms from t on. Costs: the arrival tick,
then the end-effector path length; the heuristic, the grid's Chebyshev
distance (one neighbour per tick), is consistent for the ticks.

**When a step is certified**: when its state comes off the open list, not
when it is generated (:data:`CERTIFY_ON_POP`). Every move to a state not yet
expanded goes on the list (but along an edge already known blocked); the first
entry of a state whose move is certified clear expands it, the others are
dropped. A move undecided when it comes off is certified together with the
undecided entries next in line (:data:`POP_BATCH`, :data:`POP_SCAN`; one batch
per other arm: its reserved poses and its timed moves). Every answer is the move's
own (an edge against a reserved pose from its lesser end, a timed move at its
tick), the entries a search certifying when generating would push are pushed
in the same order, and of a state's clear entries the first to come off is the
one that search keeps: so the states expanded, in their order, and the path
are that search's, for a fraction of the certificates (tests compare both).

**Why the reservations**: they make the priority order itself a delay-robust
ordering. For arms i before j, i's whole path is clear of j at its start and
j's whole path of i at its goal, so "i first" in every critical section of the
pair (:mod:`planner.coordination.dependencies`) passes its border checks, and
one priority order for every section is acyclic. This holds for the grid part
of the paths, which the search checks; the short connectors from the exact
start configuration to its grid node and from the goal node to the exact goal
configuration are checked against the reserved poses before an arm is searched
(an order where they meet one is not tried further), but not timed against the
moving earlier arms. So the dependencies exist for the paths found up to those
connectors; the dependency search, which certifies the whole paths, decides,
and when it finds none the next order is tried. The dependencies are chosen as
for every method (the search prefers the priority order and keeps the fastest
nominal schedule it finds), and the nominal schedule reported is the one they
produce, simulated from them. The ticks of the space-time search only choose
the paths.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.coordination.cell import Cell, ProgressFn
from planner.coordination.dependencies import NoDependencies, robust_dependencies
from planner.coordination.paths import arm_path
from planner.coordination.timing import Timed, timed_path
from planner.errors import PlannerError
from planner.results import ArmPath, CoordinationFailure
from planner.world import (
    ArmBodies,
    CapsuleBodies,
    bodies_distances,
    motion_bounds,
    pair_distances,
    pair_motion_terms,
    pair_motions_free,
)
from planner.world.scenario import Scenario

__all__ = [
    "NoSpaceTimePath",
    "SpaceTimePath",
    "motions_free",
    "prioritised_method",
    "priority_order",
    "space_time_search",
]

Node = tuple[int, int, int]

#: Budget of state expansions of one arm's space-time search.
MAX_EXPANSIONS = 200_000

#: Certify only the moves that would improve a state (tests set False: every move, as
#: the search used to; the same paths). Only where moves are certified when generated.
IMPROVING_ONLY = True

#: Certify a move's clearance (a lazy Cspace's edge, the other arms) when its state comes
#: off the open list, not when the move is generated (tests set False: the same paths,
#: states expanded and answers; a lazy Cspace then certifies every edge it generates).
CERTIFY_ON_POP = True

#: Search a full Cspace of capsule arms in the compiled loop of
#: :mod:`planner.coordination.space_time_kernels` (the same states, order and path; tests
#: set False to compare it with the Python search).
COMPILED = True

#: Moves certified together when one comes off the open list undecided: it and the
#: undecided entries next in line (among the first :data:`POP_SCAN` of the heap).
POP_BATCH = 8
POP_SCAN = 32


def motions_free(body_a: ArmBodies, a0: np.ndarray, a1: np.ndarray, body_b: ArmBodies,
                 b0: np.ndarray, b1: np.ndarray, clearance: float, *,
                 max_depth: int = 10) -> np.ndarray:
    """Whether arm a moving ``a0 -> a1`` while b moves ``b0 -> b1`` is certified clear.

    Both arms move linearly in joint space over the same parameter ``s`` in
    [0, 1]; this is the certificate of every motion (end-point margins, the
    bodies' displacement bounds, bisection), for a batch of motions.

    Args:
        body_a: Arm a's bodies.
        a0: Arm a's start configurations, (E, nq_a) [rad].
        a1: Its end configurations, (E, nq_a) [rad].
        body_b: Arm b's bodies.
        b0: Arm b's start configurations, (E, nq_b) [rad] (equal to ``b1``: at rest).
        b1: Its end configurations, (E, nq_b) [rad].
        clearance: Least distance between the arms [m].
        max_depth: Bisection depth.

    Returns:
        (E,) bool.
    """
    a0, a1, b0, b1 = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (a0, a1, b0, b1))
    e = len(a0)
    if e == 0:
        return np.zeros(0, dtype=bool)
    terms = pair_motion_terms(body_a, a0, a1, body_b, b0, b1, clearance)
    if terms is not None:  # capsule arms, compiled: the same margins and rates in one loop
        return pair_motions_free(body_a, a0, a1, body_b, b0, b1, *terms, clearance, max_depth)

    def levers(body: ArmBodies, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        mb = motion_bounds(body.robot)
        rho0 = _same_rows(mb.axis_distances, q0)
        rho1 = rho0 if q1 is q0 else _same_rows(mb.axis_distances, q1)
        return _same_rows(lambda x, y, r0, r1: body.body_rates(x, y, r0, r1), q0, q1, rho0, rho1)

    la, lb = levers(body_a, a0, a1), levers(body_b, b0, b1)
    rate = (la[:, :, None] + lb[:, None, :]).reshape(e, -1)
    m0 = _same_rows(lambda x, y: bodies_distances(body_a, x, body_b, y), a0, b0) - clearance
    m1 = _same_rows(lambda x, y: bodies_distances(body_a, x, body_b, y), a1, b1) - clearance
    return pair_motions_free(body_a, a0, a1, body_b, b0, b1, m0, m1, rate, clearance,
                             max_depth)


def _edge(n: Node, m: Node) -> tuple[Node, Node]:
    """The edge n-m as certified against a pose at rest: from its lesser end."""
    return (n, m) if n <= m else (m, n)


def _same_rows(fn: Callable[..., np.ndarray], *arrays: np.ndarray) -> np.ndarray:
    """``fn(*arrays)``, computed once when every array repeats its first row (a pose at rest).

    ``fn`` treats each row on its own (the batched kernels do), so its first row,
    repeated, is the whole result.
    """
    if len(arrays[0]) > 1 and all((x == x[:1]).all() for x in arrays):
        one = fn(*(x[:1] for x in arrays))
        return np.broadcast_to(one, (len(arrays[0]),) + one.shape[1:])
    return fn(*arrays)


class _PairChecks:
    """:func:`motions_free` for one arm's space-time search, its reusable parts kept.

    A search asks about the same edges at many ticks and about the same nodes
    against the same poses from many states. The parts of the certificate
    that depend only on those are computed once each, row by row as
    :func:`motions_free` computes them (the same values, so the same
    decisions): an edge's displacement bounds of this arm, another arm's over
    one of its motions, and the margins of a node against a pose.
    """

    def __init__(self, cs: object, body: ArmBodies, clearance: float, max_depth: int) -> None:
        self.cs, self.body, self.clearance, self.max_depth = cs, body, clearance, max_depth
        self._rates: dict[tuple[Node, Node], np.ndarray] = {}
        self._margins: dict[tuple[Node, object], np.ndarray] = {}
        self._other_rates: dict[object, np.ndarray] = {}
        self._rho: dict[Node, np.ndarray] = {}  # a node's axis distances
        self._seg: dict[Node, np.ndarray] = {}  # a node's capsules placed (capsule arms)
        self._other_seg: dict[object, np.ndarray] = {}  # another arm's, per pose key

    def _node_rows(self, table: dict[Node, np.ndarray], nodes: Sequence[Node],
                   fn: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """``fn`` of the nodes' configurations, row by row, each node's row computed once."""
        todo = [m for m in dict.fromkeys(nodes) if m not in table]
        if todo:
            for m, row in zip(todo, fn(np.array([self.cs.config(m) for m in todo])),
                              strict=True):
                table[m] = row
        return np.array([table[m] for m in nodes])

    def _margins_of(self, nodes: Sequence[Node], keys: Sequence[object], other: ArmBodies,
                    q: np.ndarray) -> np.ndarray:
        """Margins of each node against the pose its key names (row i: ``q[i]``).

        Each (node, pose) row is computed once, all missing rows in one batch.

        Returns:
            Every body pair's distance minus the clearance, (E, Ba * Bb) [m].
        """
        todo: dict[tuple[Node, object], int] = {}
        for i, nk in enumerate(zip(nodes, keys, strict=True)):
            if nk not in self._margins and nk not in todo:
                todo[nk] = i
        if todo:
            pairs, rows = list(todo), list(todo.values())
            if isinstance(self.body, CapsuleBodies) and isinstance(other, CapsuleBodies):
                # bodies_distances from placements kept per node and per pose (row by row)
                sa = self._node_rows(self._seg, [m for m, _ in pairs],
                                     lambda x: self.body.place(x)[0])
                new = {k: i for (_, k), i in zip(pairs, rows, strict=True)
                       if k not in self._other_seg}
                if new:
                    placed = other.place(np.asarray(q, dtype=float)[list(new.values())])[0]
                    self._other_seg.update(zip(new, placed, strict=True))
                sb = np.array([self._other_seg[k] for _, k in pairs])
                d = pair_distances(sa, self.body.robot.capsule_radii, sb,
                                   other.robot.capsule_radii)
            else:
                qa = np.array([self.cs.config(m) for m, _ in pairs])
                d = bodies_distances(self.body, qa, other, np.asarray(q, dtype=float)[rows])
            for nk, row in zip(pairs, d - self.clearance, strict=True):
                self._margins[nk] = row
        return np.array([self._margins[nk] for nk in zip(nodes, keys, strict=True)])

    def _motion_rates(self, keys: Sequence[tuple[object, object]], other: ArmBodies,
                      b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
        """The other arm's displacement bounds over each of its motions (row i: its keys)."""
        todo: dict[tuple[object, object], int] = {}
        for i, key in enumerate(keys):
            if key not in self._other_rates and key not in todo:
                todo[key] = i
        if todo:
            rows = list(todo.values())
            q0, q1 = b0[rows], b1[rows]
            rho = motion_bounds(other.robot).axis_distances(np.concatenate([q0, q1]))
            k = len(rows)
            self._other_rates.update(zip(todo, other.body_rates(q0, q1, rho[:k], rho[k:]),
                                         strict=True))
        return np.array([self._other_rates[key] for key in keys])

    def free_rows(self, moves: Sequence[tuple[Node, Node]], other: ArmBodies,
                  keys0: Sequence[object], b0: np.ndarray, keys1: Sequence[object],
                  b1: np.ndarray) -> np.ndarray:
        """Whether each move ``n -> m`` is clear while ``other`` moves ``b0[i] -> b1[i]``.

        One batch for motions of any nodes against any poses of one other arm
        (row i: ``moves[i]``, the poses named ``keys0[i]`` and ``keys1[i]``); each
        row is decided as alone.

        Args:
            moves: ``(n, m)`` node pairs, E of them.
            other: The other arm's bodies.
            keys0: Names of the poses ``b0`` (E,).
            b0: The other arm's start configurations (E, nq_b) [rad].
            keys1: Names of the poses ``b1`` (E,) (equal keys: at rest).
            b1: Its end configurations (E, nq_b) [rad].

        Returns:
            (E,) bool.
        """
        e = len(moves)
        if e == 0:
            return np.zeros(0, dtype=bool)
        cs = self.cs
        a0 = np.array([cs.config(n) for n, _ in moves])
        a1 = np.array([cs.config(m) for _, m in moves])
        b0 = np.asarray(b0, dtype=float)
        b1 = np.asarray(b1, dtype=float)
        terms = pair_motion_terms(self.body, a0, a1, other, b0, b1, self.clearance)
        if terms is not None:  # capsule arms, compiled: every row's terms in one loop
            return pair_motions_free(self.body, a0, a1, other, b0, b1, *terms,
                                     self.clearance, self.max_depth)
        la = self._move_rates(moves)
        lb = self._motion_rates(list(zip(keys0, keys1, strict=True)), other, b0, b1)
        rate = (la[:, :, None] + lb[:, None, :]).reshape(e, -1)
        m = self._margins_of([n for n, _ in moves] + [m for _, m in moves],
                             [*keys0, *keys1], other, np.concatenate([b0, b1]))
        m0, m1 = m[:e], m[e:]
        return pair_motions_free(self.body, a0, a1, other, b0, b1, m0, m1, rate,
                                 self.clearance, self.max_depth)

    def _move_rates(self, moves: Sequence[tuple[Node, Node]]) -> np.ndarray:
        """This arm's displacement bounds over each move, each directed edge computed once."""
        todo = list(dict.fromkeys(mv for mv in moves if mv not in self._rates))
        if todo:
            cs = self.cs
            q0 = np.array([cs.config(n) for n, _ in todo])
            q1 = np.array([cs.config(m) for _, m in todo])
            rho = self._node_rows(self._rho, [n for n, _ in todo] + [m for _, m in todo],
                                  motion_bounds(self.body.robot).axis_distances)
            k = len(todo)
            for mv, row in zip(todo, self.body.body_rates(q0, q1, rho[:k], rho[k:]),
                               strict=True):
                self._rates[mv] = row
        return np.array([self._rates[mv] for mv in moves])


class NoSpaceTimePath(PlannerError):
    """One arm has no space-time path against the arms planned before it."""


@dataclass(frozen=True)
class SpaceTimePath:
    """One arm's space-time search result.

    Attributes:
        nodes: The node at every tick, start node first (waits repeated).
        arrival: The tick the goal is reached.
        expanded: States expanded.
    """

    nodes: tuple[Node, ...]
    arrival: int
    expanded: int


@dataclass(frozen=True)
class _Mover:
    """An arm planned before: its configuration per tick (its last one held after)."""

    body: ArmBodies
    q: np.ndarray  # (T + 1, nq)


def space_time_search(
    cell: Cell, arm: int, movers: Sequence[_Mover],
    resting: Sequence[tuple[tuple, ArmBodies, np.ndarray]], clearance: float, *,
    max_depth: int = 10, max_expansions: int = MAX_EXPANSIONS, memo: dict | None = None,
) -> SpaceTimePath:
    """A* over (node, tick) for one arm against timed and resting arms.

    Args:
        cell: The prepared cell.
        arm: The arm to plan.
        movers: The arms planned before, timed.
        resting: Reserved poses (key, bodies, configuration [rad]): earlier
            arms' goals and later arms' starts; the key names the pose (e.g.
            ``(other, "goal")``) for ``memo``.
        clearance: Least distance between arms [m].
        max_depth: Bisection depth of the certified checks.
        max_expansions: Budget of expanded states.
        memo: Certified motions against reserved poses, kept across calls (the
            same arm, pose and edge give the same answer in every order).

    Returns:
        The timed node path.

    Raises:
        NoSpaceTimePath: No path within the reservations (or the budget).
    """
    ca = cell.arms[arm]
    cs, body = ca.cspace, ca.bodies
    horizon = max((len(m.q) - 1 for m in movers), default=0)
    start, goal = ca.start_node, ca.goal_node
    memo = {} if memo is None else memo
    if COMPILED and CERTIFY_ON_POP and not getattr(cs, "lazy", False):
        found = _compiled_search(cell, arm, movers, resting, clearance, max_depth,
                                 max_expansions, memo, horizon)
        if found is not None:
            return found
    checks = _PairChecks(cs, body, clearance, max_depth)
    lazy_cs = getattr(cs, "lazy", False)
    tables = [memo.setdefault((arm, *key), {}) for key, _, _ in resting]
    timed_known: dict[tuple[Node, Node, int], bool] = {}

    def cspace_free(n: Node, targets: list[Node]) -> list[bool]:
        """A lazy Cspace's edges, certified on demand (a full one's are all certified)."""
        ok = [True] * len(targets)
        if lazy_cs:
            moves = [(i, m) for i, m in enumerate(targets) if m != n]
            free = cs.certify([(n, m) for _, m in moves])
            for (i, _), v in zip(moves, free, strict=True):
                ok[i] = bool(v)
        return ok

    # resting at the goal from tick t on: clear of every earlier arm's remaining motion
    goal_rest = timed_free_rest(cs.config(goal), body, movers, horizon, clearance, max_depth)

    def h(n: Node) -> int:
        return max(abs(n[0] - goal[0]), abs(n[1] - goal[1]), abs(n[2] - goal[2]))

    def h_len(n: Node) -> float:
        return cs.heuristic(n, goal)

    def static_known(n: Node, m: Node) -> bool | None:
        """A lazy Cspace's certificate of the edge n-m if it has run (a full one's: True)."""
        return True if not lazy_cs or n == m else cs.known(n, m)

    def known_clear(mv: tuple[Node, Node, int]) -> bool | None:
        """A move's clearance (a lazy Cspace's edge, the other arms) if known, else None."""
        n, m, s = mv
        st = static_known(n, m)
        if not st:
            return st
        edge = _edge(n, m)
        if not all(edge in table for table in tables):
            return None
        if not all(table[edge] for table in tables):
            return False
        return True if s >= horizon else timed_known.get(mv)

    def settle(moves: list[tuple[Node, Node, int]]) -> None:
        """Certify what these moves' clearance still needs, in one batch per other arm.

        A lazy Cspace's edges not certified yet (one batch); then, for the moves
        along free ones, the reserved poses' edges not known yet and the moves at
        their ticks against every earlier arm still moving (but for a move
        already known to meet a reserved pose): each other arm's rows, poses at
        rest and timed ones, in one call.
        """
        if lazy_cs:  # the static edges first: a move along a blocked one needs nothing else
            todo = list(dict.fromkeys((n, m) for n, m, _ in moves if static_known(n, m) is None))
            if todo:
                cs.certify(todo)
            moves = [mv for mv in moves if static_known(mv[0], mv[1])]
        groups: dict[int, tuple[ArmBodies, list]] = {}
        edges = list(dict.fromkeys(_edge(n, m) for n, m, _ in moves))
        for (key, other, q), table in zip(resting, tables, strict=True):
            for ed in edges:
                if ed not in table:
                    groups.setdefault(id(other), (other, []))[1].append(
                        (ed, key, q, key, q, table, ed))
        timed = []
        for mv in dict.fromkeys(moves):
            n, m, s = mv
            ed = _edge(n, m)
            if s < horizon and mv not in timed_known and all(
                    table.get(ed, True) for table in tables):
                timed.append(mv)
        for i, mover in enumerate(movers):
            last = len(mover.q) - 1  # (at rest at its goal after last: the reservation)
            for mv in timed:
                s = mv[2]
                if s < last:
                    groups.setdefault(id(mover.body), (mover.body, []))[1].append(
                        (mv[:2], ("tick", i, s), mover.q[s], ("tick", i, s + 1),
                         mover.q[s + 1], None, mv))
        timed_clear = dict.fromkeys(timed, True)
        for other, rows in groups.values():
            free = checks.free_rows([r[0] for r in rows], other, [r[1] for r in rows],
                                    np.array([r[2] for r in rows]), [r[3] for r in rows],
                                    np.array([r[4] for r in rows]))
            for r, v in zip(rows, free, strict=True):
                if r[5] is not None:
                    r[5][r[6]] = bool(v)
                else:
                    timed_clear[r[6]] = timed_clear[r[6]] and bool(v)
        timed_known.update(timed_clear)

    def move(e: tuple) -> tuple[Node, Node, int]:
        """A heap entry's move: from e[6] at tick e[4] - 1 to e[3] at tick e[4]."""
        return e[6], e[3], e[4] - 1

    def next_in_line() -> list[tuple]:
        """The undecided entries of open states next in line, in the heap's order.

        At most :data:`POP_BATCH` - 1 of them, among its first :data:`POP_SCAN`
        entries (a walk down the heap's tree: no scan of the whole heap).
        """
        out: list[tuple] = []
        if POP_BATCH <= 1 or not open_:
            return out
        frontier = [(open_[0], 0)]
        seen = 0
        while frontier and seen < POP_SCAN and len(out) < POP_BATCH - 1:
            e, i = heapq.heappop(frontier)
            seen += 1
            if (e[6] is not None and (e[3], min(e[4], horizon)) not in closed
                    and known_clear(move(e)) is None):
                out.append(e)
            for c in (2 * i + 1, 2 * i + 2):
                if c < len(open_):
                    heapq.heappush(frontier, (open_[c], c))
        return out

    def pop_free(entry: tuple) -> bool:
        """Whether the move of an entry just taken off is clear (Cspace edge, other arms).

        When it is not decided yet, the undecided entries next in line (up to
        :data:`POP_BATCH` with it, of states still open, among the first
        :data:`POP_SCAN` of the heap) are certified with it (:func:`settle`): most of
        them come off soon. Every answer is each move's own (an edge against a
        reserved pose from its lesser end, a timed move at its tick), so which
        moves share a batch changes no decision.
        """
        mv = move(entry)
        if known_clear(mv) is None:
            settle([mv, *(move(e) for e in next_in_line())])
        ok = known_clear(mv)
        if ok is None:  # (settle decides every move it is given)
            raise PlannerError(f"space-time search: the move {mv} was left undecided")
        return ok

    settle([(start, start, 0)])
    if not known_clear((start, start, 0)):
        raise NoSpaceTimePath(f"{ca.spec.name} collides at its start with the arms planned before")

    def improves(k1: tuple[Node, int], g: tuple[int, float]) -> bool:
        """Whether reaching state ``k1`` at cost ``g`` would change the search."""
        return k1 not in closed and not (k1 in best and best[k1] <= g)

    tie = itertools.count()
    # heap entries carry the real tick and the state they come from; states are keyed by
    # (node, tick capped at the horizon)
    open_: list = [(h(start), h_len(start), next(tie), start, 0, 0.0, None)]
    parent: dict[tuple[Node, int], tuple[Node, int] | None] = {}
    best: dict[tuple[Node, int], tuple[int, float]] = {(start, 0): (0, 0.0)}
    closed: set[tuple[Node, int]] = set()
    expanded = 0
    on_pop = CERTIFY_ON_POP
    while open_:
        entry = heapq.heappop(open_)
        _, _, _, n, t, g_len, came = entry
        key = (n, min(t, horizon))
        if key in closed:
            continue
        if on_pop and came is not None and not pop_free(entry):
            continue
        closed.add(key)
        parent[key] = None if came is None else (came, min(t - 1, horizon))
        expanded += 1
        if n == goal and goal_rest[min(t, horizon)]:
            nodes: list[Node] = []
            k: tuple[Node, int] | None = key
            while k is not None:
                nodes.append(k[0])
                k = parent[k]
            nodes.reverse()
            return SpaceTimePath(tuple(nodes), t, expanded)
        if expanded > max_expansions:
            break
        moves = [(n, 0.0), *cs.neighbors(n)]
        nxt = min(t + 1, horizon)
        if on_pop:
            # every move to an open state (but along an edge known blocked) goes on the open
            # list; its clearance (a lazy Cspace's edge, the other arms) is certified when it
            # comes off
            for m, c in moves:
                if (m, nxt) not in closed and static_known(n, m) is not False:
                    heapq.heappush(open_, (t + 1 + h(m), g_len + c + h_len(m), next(tie), m,
                                           t + 1, g_len + c, n))
            continue
        # (tests: certified when generated, as the search used to.) Only the moves that would
        # improve a state are certified: the others' answers would not be used, and each
        # move's state is its own, so the answers are the same. (A lazy Cspace certifies its
        # static edges as before.)
        useful = [improves((m, nxt), (t + 1, g_len + c)) for m, c in moves]
        nbrs = moves if lazy_cs else [mc for mc, u in zip(moves, useful, strict=True) if u]
        if IMPROVING_ONLY:
            keep = useful if lazy_cs else [True] * len(nbrs)
        else:  # (tests: every move, as the search used to)
            nbrs, keep = moves, [True] * len(moves)
        if not nbrs:
            continue
        ok_cs = cspace_free(n, [m for m, _ in nbrs])
        cand = [mc for mc, ok, k in zip(nbrs, ok_cs, keep, strict=True) if ok and k]
        if not cand:
            continue
        settle([(n, m, t) for m, _ in cand])
        ok_t = [known_clear((n, m, t)) for m, _ in cand]
        for (m, c), ok in zip(cand, ok_t, strict=True):
            k1 = (m, nxt)
            g = (t + 1, g_len + c)
            if not ok or not improves(k1, g):
                continue
            best[k1] = g
            heapq.heappush(open_, (t + 1 + h(m), g_len + c + h_len(m), next(tie), m, t + 1,
                                   g_len + c, n))
    raise NoSpaceTimePath(
        f"{ca.spec.name}: no space-time path clear of the arms planned before it (moving) "
        "and of the reserved poses (earlier arms at their goals, later arms at their starts); "
        f"{expanded} states expanded")


def _compiled_search(cell: Cell, arm: int, movers: Sequence[_Mover],
                     resting: Sequence[tuple[tuple, ArmBodies, np.ndarray]], clearance: float,
                     max_depth: int, max_expansions: int, memo: dict,
                     horizon: int) -> SpaceTimePath | None:
    """:func:`space_time_search` in one compiled loop (:mod:`.space_time_kernels`), or None.

    None where the loop does not apply: an arm without compiled capsule kernels, or
    ``SSVPLAN_KERNELS=numpy``; the Python search runs instead.

    Raises:
        NoSpaceTimePath: As the Python search.
    """
    from planner.ssv.batch import kernel_backend

    if kernel_backend() != "numba":
        return None
    from planner.coordination import space_time_kernels as stk

    arrays: dict[int, tuple | None] = {}

    def of(body: ArmBodies) -> tuple | None:
        if id(body) not in arrays:
            arrays[id(body)] = stk.arm_arrays(body)
        return arrays[id(body)]

    ca = cell.arms[arm]
    cs, body = ca.cspace, ca.bodies
    own = of(body)
    others = [of(b) for _, b, _ in resting] + [of(m.body) for m in movers]
    if own is None or any(o is None for o in others):
        return None
    goal_rest = timed_free_rest(cs.config(ca.goal_node), body, movers, horizon, clearance,
                                max_depth)
    rest = [(of(b)[0], q, memo.setdefault(("compiled", arm, *key), stk.new_table(cs)))
            for key, b, q in resting]
    status, rows, arrival, expanded = stk.search(
        cs, cs.row(ca.start_node), cs.row(ca.goal_node), horizon, goal_rest, max_expansions,
        clearance, max_depth, own, rest, [(of(m.body)[0], m.q) for m in movers])
    if status == 1:
        raise NoSpaceTimePath(f"{ca.spec.name} collides at its start with the arms planned before")
    if status == 2:
        raise NoSpaceTimePath(
            f"{ca.spec.name}: no space-time path clear of the arms planned before it (moving) "
            "and of the reserved poses (earlier arms at their goals, later arms at their "
            f"starts); {expanded} states expanded")
    names = cs._node_t
    return SpaceTimePath(tuple(names[r] for r in rows.tolist()), arrival, expanded)


def timed_free_rest(q: np.ndarray, body: ArmBodies, movers: Sequence[_Mover], horizon: int,
                    clearance: float, max_depth: int) -> np.ndarray:
    """Per tick t in 0..horizon: whether resting at q from t on is clear of every mover."""
    ok_step = np.ones(horizon, dtype=bool)  # tick t -> t + 1
    for mv in movers:
        last = len(mv.q) - 1
        if last <= 0:
            continue
        qa = np.repeat(np.asarray(q, dtype=float)[None], last, axis=0)
        ok_step[:last] &= motions_free(body, qa, qa, mv.body, mv.q[:-1], mv.q[1:], clearance,
                                       max_depth=max_depth)
    out = np.ones(horizon + 1, dtype=bool)
    for t in range(horizon - 1, -1, -1):
        out[t] = out[t + 1] and ok_step[t]
    return out


def priority_order(cell: Cell, phase1: Sequence[ArmPath]) -> list[int]:
    """The first order tried: longer phase-1 paths first, ties in the scenario's order."""
    return sorted(range(len(cell.arms)), key=lambda i: (-phase1[i].length, i))


def _connector_conflict(cell: Cell, arm: int, resting: Sequence, clearance: float,
                        depth: int) -> str | None:
    """Why an arm's start or goal connector meets a reserved pose, or None."""
    ca = cell.arms[arm]
    moves = [("start", ca.start_q, ca.cspace.config(ca.start_node)),
             ("goal", ca.cspace.config(ca.goal_node), ca.goal_q)]
    for end, q0, q1 in moves:
        for (other, pose), body, q in resting:
            qb = np.asarray(q, dtype=float)[None]
            if not motions_free(ca.bodies, q0[None], q1[None], body, qb, qb, clearance,
                                max_depth=depth)[0]:
                return (f"{ca.spec.name}: its {end} connector meets "
                        f"{cell.arms[other].spec.name} at its {pose}")
    return None


def _next_order(want: list[int], tried: set[tuple[int, ...]],
                others: itertools.permutations) -> list[int] | None:
    """The order a rule asks for, or when it was tried, the next untried permutation."""
    if tuple(want) not in tried:
        return want
    for cand in others:
        if cand not in tried:
            return list(cand)
    return None


def prioritised_method(
    scn: Scenario, cell: Cell, planners: list, phase1: list[ArmPath],
    progress: ProgressFn | None, log: Callable[[str], None] | None,
) -> tuple[Timed | None, list[ArmPath], int, CoordinationFailure | None]:
    """Plan the arms one after another in space-time; delay-robust dependencies for the paths.

    Args:
        scn: The scenario.
        cell: The prepared cell.
        planners: Per arm, the phase-1 search state (its counters are updated).
        phase1: The phase-1 paths.
        progress: Progress callback (orders tried).
        log: One line per order tried.

    Returns:
        The timed paths (None on failure), the last paths, the orders tried,
        and why it failed (None on success).
    """
    names = [a.spec.name for a in cell.arms]
    n_arms = len(cell.arms)
    clearance, depth = scn.planner.clearance, scn.planner.max_depth
    first = priority_order(cell, phase1)
    order = first
    tried: set[tuple[int, ...]] = set()
    others = itertools.permutations(first)  # the next untried order, when a rule repeats one
    memo: dict = {}
    paths = list(phase1)
    attempts = 0
    why = ""
    while order is not None and attempts < n_arms * n_arms:
        tried.add(tuple(order))
        attempts += 1
        if progress is not None:
            progress("prioritised", attempts, n_arms * n_arms)
        movers: list[_Mover] = []
        found: dict[int, ArmPath] = {}
        failed: int | None = None
        for pos, arm in enumerate(order):
            resting = [((e, "goal"), cell.arms[e].bodies, cell.arms[e].goal_q)
                       for e in order[:pos]]
            resting += [((e, "start"), cell.arms[e].bodies, cell.arms[e].start_q)
                        for e in order[pos + 1:]]
            bad = _connector_conflict(cell, arm, resting, clearance, depth)
            if bad is not None:
                failed, why = arm, bad
                break
            try:
                st = space_time_search(cell, arm, movers, resting, clearance, max_depth=depth,
                                       memo=memo)
            except NoSpaceTimePath as exc:
                failed, why = arm, str(exc)
                break
            planners[arm].episodes += 1
            planners[arm].expanded_last = st.expanded
            planners[arm].expanded_total += st.expanded
            cs = cell.arms[arm].cspace
            movers.append(_Mover(cell.arms[arm].bodies, np.array([cs.config(n) for n in st.nodes])))
            distinct = [n for k, n in enumerate(st.nodes) if k == 0 or n != st.nodes[k - 1]]
            found[arm] = arm_path(cell.arms[arm], cell.obstacles, tuple(distinct))
        label = " > ".join(names[a] for a in order)
        if failed is not None:
            if log is not None:
                log(f"prioritised: order {label}: {why}")
            order = _next_order([failed] + [a for a in order if a != failed], tried, others)
            continue
        cand = [found[i] for i in range(n_arms)]
        try:
            plan = robust_dependencies(cell.bodies, [p.q for p in cand], clearance,
                                       max_depth=depth, names=names, priority=order)
        except NoDependencies as exc:
            why = f"no delay-robust dependencies for its paths ({exc})"
            if log is not None:
                log(f"prioritised: order {label}: {why}")
            order = _next_order([order[-1]] + order[:-1], tried, others)
            paths = cand
            continue
        if log is not None:
            log(f"prioritised: order {label}: makespan {plan.schedule.makespan_ticks} ticks, "
                f"{len(plan.dependencies)} dependencies")
        timed = tuple(timed_path(p, row, q) for p, row, q in
                      zip(cand, plan.schedule.tick_waypoint, plan.schedule.q, strict=True))
        return (Timed(timed, plan.schedule.makespan_ticks, tuple(plan.to_json(names)),
                      not plan.violated), cand, attempts, None)
    return None, paths, attempts, CoordinationFailure(
        "no_prioritised_plan", tuple(names), None, (),
        f"prioritised planning found no plan in {attempts} priority orders (last: {why})")
