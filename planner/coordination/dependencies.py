"""Delay-robust synchronisation: which arm waits for which, whatever the speeds.

The semantics are those of the issue-13 design note (``delay-robust.md``). For one
arm pair (a, b), with a's waypoints ``0 .. m`` and b's ``0 .. n``, an
execution at any speeds and with any pauses is a monotone curve in the
rectangle ``[0, m] x [0, n]`` of the two arms' progress. The rectangle is cut
into closed cells ``[i, i + 1] x [j, j + 1]``; a cell is *free* when the whole
closed cell is certified clear (both arms moving independently inside their
segments: :meth:`planner.coordination.schedule.PairGeometry.cells`), else
*blocked*. An 8-connected set of blocked cells is a *critical section* K,
spanning a's segments ``s0 .. s1`` and b's ``u0 .. u1``, and a curve passes it
one of two ways:

* **a first**: b may leave waypoint ``u0`` only once a has reached ``s1 + 1``;
* **b first**: a may leave waypoint ``s0`` only once b has reached ``u1 + 1``.

Each is a :class:`Dependency` (``{"robot": b, "depart": u0, "after": {"robot":
a, "reached": s1 + 1}}``). Every curve that respects one ordering per section
stays out of the interior of every section's bounding box, and every point
outside those interiors lies in a free closed cell, except on the border of
the rectangle, where one arm rests at its start or goal. So the border pieces
that an ordering makes a curve run along are checked directly (the motion of
one arm with the other at rest, certified like any motion, or the free cell):

* a first runs along ``u = 0`` over K's cells of row 0 (a crosses them while
  b rests at its start) and along ``s = m`` over K's cells of column
  ``m - 1`` (b crosses them while a rests at its goal);
* b first runs along ``s = 0`` over K's cells of column 0 and along ``u = n``
  over K's cells of row ``n - 1``.

An ordering whose border pieces are not clear is not an option: a start or
goal pose in the other arm's passage forces the other ordering. Both starts
together and both goals together must be clear.

The orderings are chosen by a search (:func:`plan_dependencies`): the
dependencies, with each arm's own order ``reach k -> leave k -> reach k + 1``,
must form an acyclic graph (then no execution can deadlock and every arm
reaches its goal). Among those choices it finds the one whose nominal
schedule has the least makespan, then the least waiting (branch and bound:
adding a dependency never makes the nominal schedule faster, so a partial
choice's schedule bounds all its completions). The *nominal schedule* is
derived from the dependencies by simulation (every arm advances one waypoint
per tick as soon as its dependencies hold), never the other way round. The
dependencies kept are the transitive reduction: one implied by the others and
the arms' own orders is dropped.

An existing schedule (the paper's lockstep, or the A* schedule of
:mod:`planner.coordination.schedule`) gets dependencies by the same rule
(:func:`dependencies_from_schedule`): each section's ordering is read off the
schedule; a section the schedule does not pass either way (it cuts through
the bounding box) is reported in :attr:`DependencyPlan.violated` and ordered
by the search.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from planner.coordination.schedule import PairGeometry, PathLike, Schedule, waypoints_of
from planner.errors import PlannerError
from planner.world import ArmBodies

__all__ = [
    "Dependency",
    "DependencyPlan",
    "NoDependencies",
    "PairCells",
    "Section",
    "all_pair_cells",
    "deadlock_free",
    "dependencies_from_schedule",
    "pair_cells",
    "plan_dependencies",
    "robust_dependencies",
    "sections_of",
    "simulate",
    "unsatisfied",
]


class NoDependencies(PlannerError):
    """No delay-robust dependencies exist for these paths (or the schedule given).

    Attributes:
        arms: The arms involved.
        sections: The critical sections involved (indices into the plan's
            sections; empty when the failure is at a start or goal).
    """

    def __init__(self, arms: tuple[int, ...], sections: tuple[int, ...], message: str) -> None:
        """Keep the data and the message."""
        self.arms = arms
        self.sections = sections
        super().__init__(message)


def _readonly(a: np.ndarray | Sequence[bool], shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.array(a, dtype=bool)
    if arr.size == 0 and 0 in shape:
        arr = arr.reshape(shape)
    if arr.shape != shape:
        raise PlannerError(f"{name} must have shape {shape}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class PairCells:
    """The conflict structure of one arm pair along fixed paths.

    With ``m + 1`` waypoints for arm a and ``n + 1`` for arm b:

    Attributes:
        arms: The arm indices ``(a, b)``.
        blocked: (m, n): cell ``[i, i + 1] x [j, j + 1]`` may come within the
            clearance (not certified free as a whole).
        a_start: (n,): b may cross segment j while a rests at its start.
        a_goal: (n,): b may cross segment j while a rests at its goal.
        b_start: (m,): a may cross segment i while b rests at its start.
        b_goal: (m,): a may cross segment i while b rests at its goal.
        rest_start: Both arms may rest at their starts together.
        rest_goal: Both arms may rest at their goals together.

    Raises:
        PlannerError: Shapes that do not fit, or ``a == b``.
    """

    arms: tuple[int, int]
    blocked: np.ndarray
    a_start: np.ndarray
    a_goal: np.ndarray
    b_start: np.ndarray
    b_goal: np.ndarray
    rest_start: bool = True
    rest_goal: bool = True

    def __post_init__(self) -> None:
        """Check the shapes and make the arrays read-only."""
        if self.arms[0] == self.arms[1]:
            raise PlannerError(f"a pair needs two different arms, got {self.arms}")
        blocked = np.asarray(self.blocked, dtype=bool)
        if blocked.ndim != 2:
            raise PlannerError(f"blocked must be (m, n), got shape {blocked.shape}")
        m, n = blocked.shape
        object.__setattr__(self, "blocked", _readonly(blocked, (m, n), "blocked"))
        for name, size in (("a_start", n), ("a_goal", n), ("b_start", m), ("b_goal", m)):
            object.__setattr__(self, name, _readonly(getattr(self, name), (size,), name))
        object.__setattr__(self, "rest_start", bool(self.rest_start))
        object.__setattr__(self, "rest_goal", bool(self.rest_goal))

    @property
    def segments(self) -> tuple[int, int]:
        """Segments of the two arms, ``(m, n)``."""
        return self.blocked.shape

    @classmethod
    def from_blocked(cls, arms: tuple[int, int], blocked: np.ndarray, **borders: object
                     ) -> PairCells:
        """Cells whose border pieces are clear exactly where their cell is free.

        Args:
            arms: The arm indices.
            blocked: (m, n) blocked cells.
            **borders: Any of the other fields, to override.
        """
        blocked = np.asarray(blocked, dtype=bool)
        m, n = blocked.shape
        fields: dict[str, object] = {
            "a_start": ~blocked[0] if m else np.ones(n, bool),
            "a_goal": ~blocked[-1] if m else np.ones(n, bool),
            "b_start": ~blocked[:, 0] if n else np.ones(m, bool),
            "b_goal": ~blocked[:, -1] if n else np.ones(m, bool),
        }
        fields.update(borders)
        return cls(arms, blocked, **fields)


@dataclass(frozen=True, order=True)
class Dependency:
    """Arm ``robot`` may leave waypoint ``depart`` only once ``after_robot`` reached ``reached``.

    Attributes:
        robot: The arm that may have to wait (index).
        depart: The waypoint it waits at.
        after_robot: The arm it waits for (index).
        reached: The waypoint that arm must have reached (or passed).
    """

    robot: int
    depart: int
    after_robot: int
    reached: int

    def to_json(self, names: Sequence[str] | None = None) -> dict:
        """``{"robot": B, "depart": j, "after": {"robot": A, "reached": i}}`` (names or indices)."""
        def who(a: int) -> str | int:
            return a if names is None else names[a]

        return {"robot": who(self.robot), "depart": self.depart,
                "after": {"robot": who(self.after_robot), "reached": self.reached}}

    def holds(self, waypoints: Sequence[int]) -> bool:
        """Whether it allows the departure when the arms are at (or past) ``waypoints``."""
        return waypoints[self.after_robot] >= self.reached


@dataclass(frozen=True)
class Section:
    """A critical section: an 8-connected set of blocked cells of one pair.

    Attributes:
        arms: The pair ``(a, b)``.
        cells: Its cells ``(i, j)``, sorted.
        a_segments: ``(s0, s1)``: the first and last of a's segments it spans.
        b_segments: ``(u0, u1)``: the same for b.
        a_first_ok: Whether "a first" is an option (its border pieces are clear).
        b_first_ok: Whether "b first" is an option.
    """

    arms: tuple[int, int]
    cells: tuple[tuple[int, int], ...]
    a_segments: tuple[int, int]
    b_segments: tuple[int, int]
    a_first_ok: bool
    b_first_ok: bool

    @property
    def options(self) -> tuple[int, ...]:
        """The arms that may pass first."""
        return tuple(arm for arm, ok in zip(self.arms, (self.a_first_ok, self.b_first_ok),
                                            strict=True) if ok)

    def dependency(self, first: int) -> Dependency:
        """The dependency of passing with ``first`` (one of :attr:`arms`) first.

        Raises:
            PlannerError: ``first`` is not an arm of the pair.
        """
        a, b = self.arms
        (s0, s1), (u0, u1) = self.a_segments, self.b_segments
        if first == a:
            return Dependency(b, u0, a, s1 + 1)
        if first == b:
            return Dependency(a, s0, b, u1 + 1)
        raise PlannerError(f"arm {first} is not in section of arms {self.arms}")


@dataclass(frozen=True)
class DependencyPlan:
    """The chosen orderings, their dependencies and the nominal schedule.

    Attributes:
        sections: Every critical section of every pair.
        first: Per section, the arm that passes first.
        dependencies: The dependencies, transitively reduced, sorted.
        schedule: The nominal schedule, simulated from the dependencies (every
            arm advances one waypoint per tick as soon as they allow).
        exhaustive: Whether the ordering search was complete (the plan is then
            optimal: least makespan, then least waiting).
        violated: Sections that a schedule given to
            :func:`dependencies_from_schedule` does not pass by either ordering
            (empty: that schedule satisfies every dependency).
    """

    sections: tuple[Section, ...]
    first: tuple[int, ...]
    dependencies: tuple[Dependency, ...]
    schedule: Schedule
    exhaustive: bool
    violated: tuple[int, ...] = ()

    def to_json(self, names: Sequence[str] | None = None) -> list[dict]:
        """The ``dependencies`` list of a result file."""
        return [d.to_json(names) for d in self.dependencies]


# -- sections -------------------------------------------------------------------------------
def sections_of(cells: PairCells) -> list[Section]:
    """The critical sections of one pair, in order of their first cell (row-major).

    Args:
        cells: The pair's conflict structure.

    Returns:
        The 8-connected components of blocked cells, with their options.
    """
    blocked = cells.blocked
    m, n = blocked.shape
    label = np.full((m, n), -1, dtype=int)
    out = []
    for i0, j0 in zip(*np.nonzero(blocked), strict=True):
        if label[i0, j0] >= 0:
            continue
        k = len(out)
        label[i0, j0] = k
        stack = [(int(i0), int(j0))]
        members = []
        while stack:
            i, j = stack.pop()
            members.append((i, j))
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    x, y = i + di, j + dj
                    if 0 <= x < m and 0 <= y < n and blocked[x, y] and label[x, y] < 0:
                        label[x, y] = k
                        stack.append((x, y))
        members.sort()
        ii = [c[0] for c in members]
        jj = [c[1] for c in members]
        a_ok = (all(cells.b_start[i] for i, j in members if j == 0)
                and all(cells.a_goal[j] for i, j in members if i == m - 1))
        b_ok = (all(cells.a_start[j] for i, j in members if i == 0)
                and all(cells.b_goal[i] for i, j in members if j == n - 1))
        out.append(Section(tuple(cells.arms), tuple(members), (min(ii), max(ii)),
                           (min(jj), max(jj)), a_ok, b_ok))
    return out


# -- the dependency graph -------------------------------------------------------------------
def _far(n_arms: int, deps: Sequence[Dependency], arm: int, event: int) -> list[float]:
    """Per arm, the earliest event reachable from ``(arm, event)`` (inf: none).

    Events: ``2 k`` is "reach waypoint k", ``2 k + 1`` "leave waypoint k"; each
    arm's events follow each other, and a dependency leads from "after_robot
    reaches ``reached``" to "robot leaves ``depart``".
    """
    far = [float("inf")] * n_arms
    far[arm] = event
    changed = True
    while changed:
        changed = False
        for d in deps:
            if far[d.after_robot] <= 2 * d.reached and 2 * d.depart + 1 < far[d.robot]:
                far[d.robot] = 2 * d.depart + 1
                changed = True
    return far


def _closes_cycle(n_arms: int, deps: Sequence[Dependency], d: Dependency) -> bool:
    """Whether ``d`` together with ``deps`` (and the arms' orders) lies on a cycle."""
    return _far(n_arms, deps, d.robot, 2 * d.depart + 1)[d.after_robot] <= 2 * d.reached


def deadlock_free(lengths: Sequence[int], deps: Sequence[Dependency]) -> bool:
    """Whether the dependencies and the arms' own waypoint orders form an acyclic graph.

    Then no execution that respects them can deadlock, and every arm reaches
    its goal. A dependency on a waypoint an arm does not have is a deadlock too.
    """
    if _invalid(lengths, deps):
        return False
    return not any(_closes_cycle(len(lengths), [x for x in deps if x != d], d) for d in deps)


def _invalid(lengths: Sequence[int], deps: Sequence[Dependency]) -> list[Dependency]:
    """The dependencies that name an arm, segment or waypoint the paths do not have."""
    n = len(lengths)
    return [d for d in deps
            if not (0 <= d.robot < n and 0 <= d.after_robot < n and d.robot != d.after_robot
                    and 0 <= d.depart < lengths[d.robot] - 1
                    and 0 <= d.reached < lengths[d.after_robot])]


def _reduce(n_arms: int, deps: Sequence[Dependency]) -> tuple[Dependency, ...]:
    """Transitive reduction: drop each dependency the others (and the arms' orders) imply."""
    kept = sorted(set(deps))
    for d in list(kept):
        others = [x for x in kept if x != d]
        if _far(n_arms, others, d.after_robot, 2 * d.reached)[d.robot] <= 2 * d.depart + 1:
            kept = others
    return tuple(kept)


def simulate(lengths: Sequence[int], deps: Sequence[Dependency]) -> Schedule:
    """The nominal schedule of dependencies: every arm advances as soon as they allow.

    At each tick every arm that is not at its goal and whose dependencies on
    leaving its current waypoint hold (on the waypoints at the start of the
    tick) advances one waypoint.

    Raises:
        NoDependencies: The dependencies deadlock.
        PlannerError: A dependency on an arm, segment or waypoint the paths do not have.
    """
    bad = _invalid(lengths, deps)
    if bad:
        raise PlannerError(f"dependencies that do not fit paths of {list(lengths)} waypoints: "
                           f"{bad}")
    gate: dict[tuple[int, int], list[Dependency]] = defaultdict(list)
    for d in deps:
        gate[(d.robot, d.depart)].append(d)
    goal = [n - 1 for n in lengths]
    pos = [0] * len(lengths)
    rows = [[0] for _ in lengths]
    while pos != goal:
        adv = [a for a in range(len(pos)) if pos[a] < goal[a]
               and all(d.holds(pos) for d in gate.get((a, pos[a]), ()))]
        if not adv:
            stuck = tuple(a for a in range(len(pos)) if pos[a] < goal[a])
            raise NoDependencies(stuck, (), f"the dependencies deadlock with the arms at "
                                 f"waypoints {pos}")
        for a in adv:
            pos[a] += 1
        for a, r in enumerate(rows):
            r.append(pos[a])
    return Schedule(tuple(tuple(r) for r in rows))


def unsatisfied(schedule: Schedule, deps: Sequence[Dependency]) -> list[Dependency]:
    """The dependencies a schedule breaks (an arm leaves too early)."""
    rows = schedule.tick_waypoint
    bad = []
    for d in deps:
        r = rows[d.robot]
        for t in range(schedule.makespan_ticks):
            if r[t] == d.depart and r[t + 1] > d.depart:
                if rows[d.after_robot][t] < d.reached:
                    bad.append(d)
                break
    return bad


# -- choosing the orderings -----------------------------------------------------------------
def _label(names: Sequence[str] | None, a: int) -> str:
    return f"arm {a}" if names is None else names[a]


def _check(lengths: Sequence[int], cells: Sequence[PairCells],
           names: Sequence[str] | None) -> None:
    """Shapes, starts, goals and pairs with an arm that never moves."""
    n = len(lengths)
    seen = set()
    for c in cells:
        a, b = c.arms
        if not (0 <= a < n and 0 <= b < n):
            raise PlannerError(f"cells for arms {c.arms}, but there are {n} arms")
        if (min(a, b), max(a, b)) in seen:
            raise PlannerError(f"two cell sets for the arm pair {(min(a, b), max(a, b))}")
        seen.add((min(a, b), max(a, b)))
        if c.segments != (lengths[a] - 1, lengths[b] - 1):
            raise PlannerError(f"cells of arms {c.arms} are for {c.segments} segments, the "
                               f"paths have {(lengths[a] - 1, lengths[b] - 1)}")
        la, lb = _label(names, a), _label(names, b)
        for ok, what in ((c.rest_start, "start"), (c.rest_goal, "goal")):
            if not ok:
                raise NoDependencies((a, b), (), f"{la} and {lb} collide at their {what} "
                                     "waypoints: no dependencies can separate them")
        m, nn = c.segments
        if m == 0 and not c.a_start.all():
            raise NoDependencies((a, b), (), f"{lb}'s path passes through {la}, which never "
                                 "moves")
        if nn == 0 and not c.b_start.all():
            raise NoDependencies((a, b), (), f"{la}'s path passes through {lb}, which never "
                                 "moves")


def _delay(sec: Section, first: int) -> int:
    """Ticks the other arm waits, in a free run, when ``first`` passes first (a heuristic)."""
    d = sec.dependency(first)
    return max(0, d.reached - d.depart)


def plan_dependencies(lengths: Sequence[int], cells: Sequence[PairCells], *,
                      fixed: Mapping[int, int] | None = None,
                      prefer: Mapping[int, int] | None = None,
                      names: Sequence[str] | None = None,
                      max_nodes: int = 20000) -> DependencyPlan:
    """Choose an ordering per critical section: acyclic, then the fastest nominal schedule.

    Args:
        lengths: Waypoints per arm.
        cells: The conflict structure per arm pair (pairs not given never conflict).
        fixed: Section index -> the arm that must pass first.
        prefer: Section index -> the arm to try first in the search.
        names: Arm names for the messages.
        max_nodes: Budget of search nodes; past it the best plan found so far
            is returned (``exhaustive`` False).

    Returns:
        The plan: least makespan, then least waiting, of the nominal schedule
        (when the search was exhaustive).

    Raises:
        NoDependencies: A section with no ordering (border), starts or goals
            in collision, or no acyclic choice of orderings.
        PlannerError: Cells that do not fit the lengths.
    """
    lengths = [int(v) for v in lengths]
    if not lengths or min(lengths) < 1:
        raise PlannerError(f"every arm needs at least one waypoint, got {lengths}")
    _check(lengths, cells, names)
    n_arms = len(lengths)
    sections = tuple(s for c in cells for s in sections_of(c))
    fixed = dict(fixed or {})
    prefer = dict(prefer or {})
    for k in (*fixed, *prefer):
        if not 0 <= k < len(sections):
            raise PlannerError(f"there is no section {k} (there are {len(sections)})")
    choices: list[tuple[int, ...]] = []
    for k, sec in enumerate(sections):
        a, b = sec.arms
        opts = sec.options
        if k in fixed:
            if fixed[k] not in sec.arms:
                raise PlannerError(f"section {k} is between arms {sec.arms}, not {fixed[k]}")
            opts = tuple(o for o in opts if o == fixed[k])
        if not opts:
            raise NoDependencies(
                (a, b), (k,),
                f"{_label(names, a)} and {_label(names, b)} cannot pass each other over "
                f"segments {list(sec.a_segments)} / {list(sec.b_segments)}: a start or goal "
                "pose lies in the other arm's passage either way"
                + (" (the ordering asked for is not possible)" if k in fixed else ""))
        want = prefer.get(k)
        choices.append(tuple(sorted(opts, key=lambda o: (o != want, _delay(sec, o), o))))
    # search the sections in order of where they begin along the paths
    order = sorted(range(len(sections)),
                   key=lambda k: (sections[k].a_segments[0] + sections[k].b_segments[0], k))
    best: tuple[tuple[int, int, int], tuple[int, ...], tuple[Dependency, ...]] | None = None
    chosen: list[Dependency] = []
    pick = [0] * len(sections)
    nodes = 0
    complete = True

    def bound(deps: Sequence[Dependency]) -> tuple[int, int]:
        s = simulate(lengths, deps)
        return s.makespan_ticks, s.total_waits

    def dfs(depth: int) -> None:
        nonlocal best, nodes, complete
        if nodes >= max_nodes:
            complete = False
            return
        nodes += 1
        low = bound(chosen)
        if best is not None and low > best[0][:2]:
            return
        if depth == len(order):
            reduced = _reduce(n_arms, chosen)
            score = (*low, len(reduced))
            if best is None or score < best[0]:
                best = (score, tuple(pick), reduced)
            return
        k = order[depth]
        for first in choices[k]:
            d = sections[k].dependency(first)
            if _closes_cycle(n_arms, chosen, d):
                continue
            chosen.append(d)
            pick[k] = first
            dfs(depth + 1)
            chosen.pop()

    dfs(0)
    if best is None:
        arms = tuple(sorted({a for s in sections for a in s.arms}))
        raise NoDependencies(
            arms, tuple(range(len(sections))),
            ("no choice of orderings is free of deadlock: "
             if complete else f"no deadlock-free choice of orderings found within {max_nodes} "
             "search nodes: ")
            + ", ".join(f"{_label(names, s.arms[0])}-{_label(names, s.arms[1])} over segments "
                        f"{list(s.a_segments)} / {list(s.b_segments)}" for s in sections))
    _, first, deps = best
    return DependencyPlan(sections, first, deps, simulate(lengths, deps), complete)


# -- the rule for an existing schedule ------------------------------------------------------
def dependencies_from_schedule(cells: Sequence[PairCells], schedule: Schedule, *,
                               names: Sequence[str] | None = None,
                               max_nodes: int = 20000) -> DependencyPlan:
    """The dependencies an existing schedule satisfies, by the rule of the sections.

    Each section's ordering is read off the schedule: "a first" when b leaves
    ``u0`` no earlier than a reaches ``s1 + 1``, "b first" when a leaves
    ``s0`` no earlier than b reaches ``u1 + 1``. A section the schedule passes
    neither way (it cuts through the section's bounding box, e.g. a lockstep
    diagonal through a notch or a blocked cell) is listed in ``violated`` and
    ordered by the search, trying first the arm that enters it first.

    Args:
        cells: The conflict structure per arm pair.
        schedule: The schedule (e.g. :func:`~planner.coordination.schedule.lockstep_schedule`).
        names: Arm names for the messages.
        max_nodes: Search budget for the violated sections.

    Returns:
        The plan; its ``schedule`` is the nominal one simulated from the
        dependencies, which is the given schedule's timing wherever it waits
        no more than needed.

    Raises:
        NoDependencies: The orderings read off cannot be completed without deadlock.
    """
    rows = schedule.tick_waypoint
    lengths = schedule.lengths
    _check(lengths, cells, names)

    def reach(a: int, k: int) -> int:
        return rows[a].index(k)

    def leave(a: int, k: int) -> int:
        return reach(a, k + 1) - 1

    fixed: dict[int, int] = {}
    prefer: dict[int, int] = {}
    violated = []
    k = 0
    for c in cells:
        for sec in sections_of(c):
            a, b = sec.arms
            (s0, s1), (u0, u1) = sec.a_segments, sec.b_segments
            if leave(b, u0) >= reach(a, s1 + 1) and sec.a_first_ok:
                fixed[k] = a
            elif leave(a, s0) >= reach(b, u1 + 1) and sec.b_first_ok:
                fixed[k] = b
            else:
                violated.append(k)
                prefer[k] = a if leave(a, s0) <= leave(b, u0) else b
            k += 1
    found = plan_dependencies(lengths, cells, fixed=fixed, prefer=prefer, names=names,
                              max_nodes=max_nodes)
    return DependencyPlan(found.sections, found.first, found.dependencies, found.schedule,
                          found.exhaustive, tuple(violated))


# -- the geometric cells --------------------------------------------------------------------
def pair_cells(body_a: ArmBodies, qa: PathLike, body_b: ArmBodies, qb: PathLike,
               clearance: float, *, arms: tuple[int, int] = (0, 1), max_depth: int = 10,
               max_evaluations: int = 512) -> PairCells:
    """The conflict structure of one arm pair along fixed paths, certified.

    Args:
        body_a: Arm a's bodies.
        qa: Arm a's path (waypoints, joints linear between them) [rad].
        body_b: Arm b's bodies.
        qb: Arm b's path [rad].
        clearance: Least distance between the arms [m].
        arms: The indices the cells are for.
        max_depth: Depth of the certified checks (see
            :meth:`~planner.coordination.schedule.PairGeometry.cells`).
        max_evaluations: Budget of evaluations per cell.

    Returns:
        Blocked cells (not certified free over the whole closed cell) and the
        border pieces (free cell, or the one-arm motion certified).
    """
    geo = PairGeometry(body_a, waypoints_of(qa), body_b, waypoints_of(qb), clearance,
                       max_depth=max_depth)
    p, q = geo.margins.shape[:2]
    m, n = p - 1, q - 1
    ii, jj = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    free = geo.cells(ii.ravel(), jj.ravel(), max_evaluations=max_evaluations).reshape(m, n)
    seg_a, seg_b = np.arange(m), np.arange(n)
    a_start = geo.move_b(np.zeros(n, int), seg_b)
    a_goal = geo.move_b(np.full(n, m), seg_b)
    b_start = geo.move_a(seg_a, np.zeros(m, int))
    b_goal = geo.move_a(seg_a, np.full(m, n))
    if m and n:
        a_start |= free[0]
        a_goal |= free[-1]
        b_start |= free[:, 0]
        b_goal |= free[:, -1]
    rest = geo.rest
    return PairCells(arms, ~free, a_start, a_goal, b_start, b_goal,
                     bool(rest[0, 0]), bool(rest[-1, -1]))


def all_pair_cells(bodies: Sequence[ArmBodies], paths: Sequence[PathLike], clearance: float,
                   *, max_depth: int = 10, max_evaluations: int = 512) -> list[PairCells]:
    """:func:`pair_cells` for every arm pair ``a < b``."""
    if len(bodies) != len(paths):
        raise PlannerError(f"{len(bodies)} arms but {len(paths)} paths")
    return [pair_cells(bodies[a], paths[a], bodies[b], paths[b], clearance, arms=(a, b),
                       max_depth=max_depth, max_evaluations=max_evaluations)
            for a in range(len(bodies)) for b in range(a + 1, len(bodies))]


def robust_dependencies(bodies: Sequence[ArmBodies], paths: Sequence[PathLike],
                        clearance: float, *, schedule: Schedule | None = None,
                        max_depth: int = 10, names: Sequence[str] | None = None,
                        max_nodes: int = 20000,
                        priority: Sequence[int] | None = None) -> DependencyPlan:
    """Delay-robust dependencies for fixed paths, and their nominal schedule.

    Args:
        bodies: Every arm's collision bodies (``Cell.bodies``).
        paths: Every arm's path [rad].
        clearance: Least distance between arms [m].
        schedule: An existing schedule to read the orderings off (e.g. the
            lockstep of the paper's coordinated paths); None: choose them.
        max_depth: Depth of the certified checks.
        names: Arm names for the messages.
        max_nodes: Budget of the ordering search.
        priority: Arms in a priority order: the ordering search tries, in
            every section, the arm earlier in it first (prioritised planning,
            whose reservations make that choice valid); None: no preference.

    Returns:
        The plan; its nominal schedule carries the per-tick configurations.

    Raises:
        NoDependencies: No delay-robust dependencies exist for these paths.
    """
    qs = [waypoints_of(p) for p in paths]
    cells = all_pair_cells(bodies, qs, clearance, max_depth=max_depth)
    if schedule is None:
        prefer = None
        if priority is not None:
            rank = {int(a): k for k, a in enumerate(priority)}
            secs = [s for c in cells for s in sections_of(c)]
            prefer = {k: min(s.arms, key=lambda a: rank.get(a, len(rank)))
                      for k, s in enumerate(secs)}
        found = plan_dependencies([len(q) for q in qs], cells, names=names, max_nodes=max_nodes,
                                  prefer=prefer)
    else:
        found = dependencies_from_schedule(cells, schedule, names=names, max_nodes=max_nodes)
    nominal = Schedule(found.schedule.tick_waypoint, q=tuple(found.schedule.rows(qs)))
    return DependencyPlan(found.sections, found.first, found.dependencies, nominal,
                          found.exhaustive, found.violated)
