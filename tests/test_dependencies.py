"""Delay-robust dependencies (planner.coordination.dependencies).

Oracles independent of the code under test:

* random executions: random duration per segment, random pauses, each arm
  leaving a waypoint only once its dependencies hold, as event times in
  continuous time (computed here);
* on abstract cells, an exact check of each execution's curve in every
  pair's rectangle: each straight piece of it lies in a free closed cell, on
  an edge next to a free cell, or on a border piece that is clear;
* brute force over every choice of orderings (acyclic by Kahn's algorithm on
  the explicit event graph, nominal makespan by longest path), and the
  sections by union-find;
* on ``cross_wait.toml``, a dense replay of the executions with coal on the
  capsules (``Robot.capsules_in_world``), pre-filtered by a numpy
  segment-segment distance that is itself checked against coal; the same
  executions without the dependencies must collide (the negative control).
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from coal_oracle import coal_distance, coal_segment
from executions import (
    closest_pair,
    dense_configurations,
    draw_timing,
    execute,
    pieces,
    progress_fn,
    segment_distances,
)

from planner.coordination import plan, prepare_cell
from planner.coordination.dependencies import (
    Dependency,
    NoDependencies,
    PairCells,
    all_pair_cells,
    deadlock_free,
    dependencies_from_schedule,
    plan_dependencies,
    robust_dependencies,
    sections_of,
    simulate,
    unsatisfied,
)
from planner.coordination.schedule import (
    Schedule,
    all_pair_tables,
    lockstep_schedule,
    schedule_conflicts,
    schedule_paths,
)
from planner.world import bodies_distances
from planner.world.scenario import load_scenario

SCENARIOS = Path(__file__).parent / "scenarios"
#: Tolerance on distances from coal [m].
DIST_TOL = 1e-6
#: Samples per segment an arm crosses in the dense replay (at least).
SAMPLES_PER_SEGMENT = 16
#: Body pairs whose numpy distance is below clearance + this are checked with coal [m].
COAL_BAND = 0.002
EXECUTIONS = 200


# -- independent helpers: event graph, executions ------------------------------------------------
def event_graph(lengths, deps):
    """Explicit events ("r", a, k) / ("l", a, k) and edges: own order plus dependencies."""
    nodes, edges = [], []
    for a, n in enumerate(lengths):
        for k in range(n):
            nodes.append(("r", a, k))
            if k < n - 1:
                nodes.append(("l", a, k))
                edges += [(("r", a, k), ("l", a, k)), (("l", a, k), ("r", a, k + 1))]
    for d in deps:
        edges.append((("r", d.after_robot, d.reached), ("l", d.robot, d.depart)))
    return nodes, edges


def kahn_order(lengths, deps):
    """A topological order of the event graph, or None when it has a cycle."""
    nodes, edges = event_graph(lengths, deps)
    indeg = dict.fromkeys(nodes, 0)
    succ = defaultdict(list)
    for u, v in edges:
        succ[u].append(v)
        indeg[v] += 1
    ready = [u for u in nodes if indeg[u] == 0]
    order = []
    while ready:
        u = ready.pop()
        order.append(u)
        for v in succ[u]:
            indeg[v] -= 1
            if indeg[v] == 0:
                ready.append(v)
    return order if len(order) == len(nodes) else None


def nominal_times(lengths, deps):
    """Earliest integer ticks of every event (one tick per segment): (makespan, waits)."""
    order = kahn_order(lengths, deps)
    assert order is not None
    gate = defaultdict(list)
    for d in deps:
        gate[(d.robot, d.depart)].append((d.after_robot, d.reached))
    t = {}
    for kind, a, k in order:
        if kind == "r":
            t[("r", a, k)] = 0 if k == 0 else t[("l", a, k - 1)] + 1
        else:
            t[("l", a, k)] = max([t[("r", a, k)]] + [t[("r", x, i)] for x, i in gate[(a, k)]])
    finish = [t[("r", a, n - 1)] for a, n in enumerate(lengths)]
    return max(finish), sum(f - (n - 1) for f, n in zip(finish, lengths, strict=True))


def curve_safe(cells: PairCells, ex_a, ex_b) -> bool:
    """Exact check of a pair's execution curve against the cells (see the module doc)."""
    (ta, fa), (tb, fb) = ex_a, ex_b
    m, n = cells.segments
    blocked = cells.blocked
    if not cells.rest_start:
        return False
    bp = pieces([(ta, fa), (tb, fb)])
    for t0, t1 in itertools.pairwise(bp):
        if t1 <= t0:
            continue
        s0, s1, u0, u1 = fa(t0), fa(t1), fb(t0), fb(t1)
        a_moves, b_moves = s1 > s0, u1 > u0
        if a_moves and b_moves:
            i, j = math.floor(0.5 * (s0 + s1)), math.floor(0.5 * (u0 + u1))
            if blocked[i, j]:
                return False
        elif a_moves:
            i, j = math.floor(0.5 * (s0 + s1)), int(u0)
            ok = ((j > 0 and not blocked[i, j - 1]) or (j < n and not blocked[i, j])
                  or (j == 0 and cells.b_start[i]) or (j == n and cells.b_goal[i]))
            if not ok:
                return False
        elif b_moves:
            i, j = int(s0), math.floor(0.5 * (u0 + u1))
            ok = ((i > 0 and not blocked[i - 1, j]) or (i < m and not blocked[i, j])
                  or (i == 0 and cells.a_start[j]) or (i == m and cells.a_goal[j]))
            if not ok:
                return False
    return cells.rest_goal


def random_cells(rng, arms, m, n, density, border_fail=0.3) -> PairCells:
    blocked = rng.random((m, n)) < density

    def border(cell_free):
        return cell_free | (rng.random(cell_free.shape) > border_fail)

    return PairCells(arms, blocked,
                     border(~blocked[0]) if m else np.ones(n, bool),
                     border(~blocked[-1]) if m else np.ones(n, bool),
                     border(~blocked[:, 0]) if n else np.ones(m, bool),
                     border(~blocked[:, -1]) if n else np.ones(m, bool))


def components(blocked):
    """8-connected components of blocked cells by union-find, as sorted cell tuples."""
    m, n = blocked.shape
    parent = {c: c for c in zip(*np.nonzero(blocked), strict=True)}

    def find(c):
        while parent[c] != c:
            parent[c] = parent[parent[c]]
            c = parent[c]
        return c

    for i, j in list(parent):
        for di, dj in ((0, 1), (1, -1), (1, 0), (1, 1)):
            o = (i + di, j + dj)
            if o in parent:
                parent[find((i, j))] = find(o)
    groups = defaultdict(list)
    for c in parent:
        groups[find(c)].append((int(c[0]), int(c[1])))
    return sorted(tuple(sorted(g)) for g in groups.values())


def brute_force(lengths, cells):
    """Least (makespan, waits) over every choice of orderings; None when none is acyclic."""
    secs = [s for c in cells for s in sections_of(c)]
    best = None
    for firsts in itertools.product(*[s.options for s in secs]):
        deps = [s.dependency(f) for s, f in zip(secs, firsts, strict=True)]
        if kahn_order(lengths, deps) is None:
            continue
        score = nominal_times(lengths, deps)
        best = score if best is None or score < best else best
    return best


# -- abstract cells ------------------------------------------------------------------------------
def test_sections_are_8_connected_with_their_boxes() -> None:
    blocked = np.zeros((6, 5), bool)
    blocked[1, 1] = blocked[2, 2] = True  # diagonal neighbours: one section
    blocked[4, 0] = blocked[5, 0] = True  # another, on the border u = 0
    blocked[0, 4] = True
    secs = sections_of(PairCells.from_blocked((0, 1), blocked))
    assert [s.cells for s in secs] == [((0, 4),), ((1, 1), (2, 2)), ((4, 0), (5, 0))]
    assert secs[1].a_segments == (1, 2) and secs[1].b_segments == (1, 2)
    assert secs[1].dependency(0) == Dependency(1, 1, 0, 3)  # b leaves 1 once a reached 3
    assert secs[1].dependency(1) == Dependency(0, 1, 1, 3)
    rng = np.random.default_rng(3)
    for _ in range(50):
        b = rng.random((7, 6)) < 0.35
        secs = sections_of(PairCells.from_blocked((0, 1), b))
        assert sorted(s.cells for s in secs) == components(b)
        for s in secs:
            ii, jj = zip(*s.cells, strict=True)
            assert s.a_segments == (min(ii), max(ii)) and s.b_segments == (min(jj), max(jj))


def test_a_start_pose_in_the_passage_forces_the_other_ordering() -> None:
    blocked = np.zeros((5, 5), bool)
    blocked[2, 0] = blocked[2, 1] = True  # a crosses segment 2 near b's start
    # b's start pose is in a's passage: "a first" would have a cross segment 2 next to it
    cells = PairCells.from_blocked((0, 1), blocked)
    (sec,) = sections_of(cells)
    assert sec.options == (1,)  # only b first: b leaves its start before a comes
    plan_ = plan_dependencies([6, 6], [cells])
    assert plan_.first == (1,)
    assert plan_.dependencies == (Dependency(0, 2, 1, 2),)
    # with b's start clear of that passage, both orderings are possible and "a first" is faster
    clear = PairCells.from_blocked((0, 1), blocked, b_start=np.ones(5, bool))
    assert sections_of(clear)[0].options == (0, 1)
    # every border piece of a section filling the rectangle blocked: no ordering at all
    with pytest.raises(NoDependencies, match="start or goal") as info:
        plan_dependencies([3, 3], [PairCells.from_blocked((0, 1), np.ones((2, 2), bool))])
    assert info.value.arms == (0, 1) and info.value.sections == (0,)
    # the same section with b's start and goal clear of a's passage: a passes first
    open_ = PairCells.from_blocked((0, 1), np.ones((2, 2), bool), b_start=np.ones(2, bool),
                                   a_goal=np.ones(2, bool))
    assert plan_dependencies([3, 3], [open_]).dependencies == (Dependency(1, 0, 0, 2),)


def test_orderings_that_deadlock_are_avoided() -> None:
    """K2 lies before K1 along a's path: a first in K1 and b first in K2 is a cycle."""
    blocked = np.zeros((8, 8), bool)
    blocked[5:7, 1:3] = True  # K1: a's segments 5..6, b's 1..2
    blocked[1:3, 5:7] = True  # K2: a's segments 1..2, b's 5..6
    cells = PairCells.from_blocked((0, 1), blocked)
    secs = sections_of(cells)
    k2, k1 = secs  # row-major: K2 first
    bad = [k1.dependency(0), k2.dependency(1)]
    assert not deadlock_free([9, 9], bad) and kahn_order([9, 9], bad) is None
    with pytest.raises(NoDependencies, match="deadlock"):
        simulate([9, 9], bad)
    got = plan_dependencies([9, 9], [cells])
    assert deadlock_free([9, 9], got.dependencies)
    assert kahn_order([9, 9], got.dependencies) is not None
    assert (got.schedule.makespan_ticks, got.schedule.total_waits) == brute_force([9, 9], [cells])


def test_implied_dependencies_are_dropped() -> None:
    blocked = np.zeros((9, 9), bool)
    blocked[1:3, 2:4] = True  # K1
    blocked[5:7, 6:8] = True  # K2, later along both paths
    cells = PairCells.from_blocked((0, 1), blocked)
    # b first in both: a leaves 1 after b reached 4, a leaves 5 after b reached 8 (not implied)
    got = plan_dependencies([10, 10], [cells], fixed={0: 1, 1: 1})
    assert got.dependencies == (Dependency(0, 1, 1, 4), Dependency(0, 5, 1, 8))
    # a first in K1 and b first in K2 ... versus a first in both: b leaves 2 after a reached 3
    # and b leaves 6 after a reached 7; neither implies the other
    got = plan_dependencies([10, 10], [cells], fixed={0: 0, 1: 0})
    assert len(got.dependencies) == 2
    # nested sections: one ordering implies the other
    blocked = np.zeros((9, 9), bool)
    blocked[2:5, 1:2] = True  # K1: a 2..4, b 1
    blocked[2:3, 4:5] = True  # K2: a 2, b 4: a first needs b to leave 4 after a reached 3
    cells = PairCells.from_blocked((0, 1), blocked)
    got = plan_dependencies([10, 10], [cells], fixed={0: 0, 1: 0})
    # a first in K1: b leaves 1 after a reached 5 implies b leaves 4 after a reached 3
    assert got.dependencies == (Dependency(1, 1, 0, 5),)
    assert simulate([10, 10], got.dependencies).tick_waypoint == simulate(
        [10, 10], [s.dependency(0) for s in got.sections]).tick_waypoint


@pytest.mark.parametrize("n_arms, cases", [(2, 120), (3, 40)])
def test_orderings_match_brute_force_and_executions_stay_safe(n_arms: int, cases: int) -> None:
    rng = np.random.default_rng(100 + n_arms)
    solved = failed = unsafe_without = 0
    for _ in range(cases):
        lengths = [int(v) for v in rng.integers(2, 9 if n_arms == 2 else 6, size=n_arms)]
        density = float(rng.uniform(0.05, 0.35 if n_arms == 2 else 0.2))
        cells = [random_cells(rng, (a, b), lengths[a] - 1, lengths[b] - 1, density)
                 for a, b in itertools.combinations(range(n_arms), 2)]
        want = brute_force(lengths, cells)
        if want is None:
            with pytest.raises(NoDependencies):
                plan_dependencies(lengths, cells)
            failed += 1
            continue
        got = plan_dependencies(lengths, cells)
        solved += 1
        assert got.exhaustive
        assert (got.schedule.makespan_ticks, got.schedule.total_waits) == want
        assert nominal_times(lengths, got.dependencies) == want
        assert kahn_order(lengths, got.dependencies) is not None
        assert deadlock_free(lengths, got.dependencies)
        assert unsatisfied(got.schedule, got.dependencies) == []
        # every dependency kept is needed: dropping it changes the implied order
        for d in got.dependencies:
            rest = [x for x in got.dependencies if x != d]
            assert not implied(lengths, rest, d), (d, got.dependencies)
        # ... and every section's ordering is implied by those kept
        for sec, first in zip(got.sections, got.first, strict=True):
            assert implied(lengths, got.dependencies, sec.dependency(first))
        by_pair = {c.arms: c for c in cells}
        for _ in range(15):
            dur, pause = draw_timing(rng, lengths)
            reach, leave = execute(lengths, got.dependencies, dur, pause)
            fns = [progress_fn(r, lv) for r, lv in zip(reach, leave, strict=True)]
            for (a, b), c in by_pair.items():
                assert curve_safe(c, fns[a], fns[b]), (lengths, got.dependencies)
            reach, leave = execute(lengths, [], dur, pause)
            fns = [progress_fn(r, lv) for r, lv in zip(reach, leave, strict=True)]
            unsafe_without += not all(curve_safe(c, fns[a], fns[b])
                                      for (a, b), c in by_pair.items())
    assert solved > cases // 3 and failed > 0
    assert unsafe_without > 0  # the check can fail


def implied(lengths, deps, d) -> bool:
    """Whether every execution of deps (with the arms' orders) satisfies d (path in the graph)."""
    nodes, edges = event_graph(lengths, deps)
    succ = defaultdict(list)
    for u, v in edges:
        succ[u].append(v)
    src, dst = ("r", d.after_robot, d.reached), ("l", d.robot, d.depart)
    seen, todo = {src}, [src]
    while todo:
        u = todo.pop()
        for v in succ[u]:
            if v not in seen:
                seen.add(v)
                todo.append(v)
    return dst in seen


def test_rule_for_an_existing_schedule() -> None:
    blocked = np.zeros((6, 6), bool)
    blocked[2:4, 2:4] = True
    cells = PairCells.from_blocked((0, 1), blocked)
    # a schedule in which b waits at 2 until a is at 4 passes "a first"
    s = Schedule(((0, 1, 2, 3, 4, 5, 6, 6, 6, 6), (0, 1, 2, 2, 2, 3, 4, 5, 6, 6)))
    got = dependencies_from_schedule([cells], s)
    assert got.violated == () and got.first == (0,)
    assert got.dependencies == (Dependency(1, 2, 0, 4),)
    assert unsatisfied(s, got.dependencies) == []
    # the lockstep runs diagonally through the section: it passes it neither way
    ls = lockstep_schedule([7, 7])
    got = dependencies_from_schedule([cells], ls)
    assert got.violated == (0,)
    assert unsatisfied(ls, got.dependencies)  # the lockstep itself breaks the rule ...
    assert unsatisfied(got.schedule, got.dependencies) == []  # ... the nominal one does not
    # two diagonal blocked cells are one section; the lockstep slips through the notch
    # between them: safe in its own timing, but it breaks the rule (a delay is not safe)
    blocked = np.zeros((4, 4), bool)
    blocked[1, 2] = blocked[2, 1] = True
    cells = PairCells.from_blocked((0, 1), blocked)
    ls = lockstep_schedule([5, 5])
    unit = [progress_fn(list(range(5)), list(range(4))) for _ in range(2)]
    assert curve_safe(cells, *unit)
    got = dependencies_from_schedule([cells], ls)
    assert got.violated == (0,) and unsatisfied(ls, got.dependencies)
    delayed = progress_fn([0, 1, 2.5, 3.5, 4.5], [0, 1.5, 2.5, 3.5])  # a half tick late at 1
    assert not curve_safe(cells, unit[0], delayed)


# -- the geometric cell --------------------------------------------------------------------------
class Cross:
    """cross_wait.toml: the cell, its phase-1 paths and their robust dependencies."""

    def __init__(self) -> None:
        self.scenario = load_scenario(SCENARIOS / "cross_wait.toml")
        self.cell = prepare_cell(self.scenario)
        res = plan(self.scenario, "astar", cell=self.cell)
        self.paths = [a.uncoordinated.q for a in res.arms]
        self.lengths = [len(p) for p in self.paths]
        self.names = [a.name for a in res.arms]
        self.clearance = self.scenario.planner.clearance
        self.plan = robust_dependencies(self.cell.bodies, self.paths, self.clearance,
                                        names=self.names)
        self.checked_prefilter = False

    def replay(self, reach, leave, *, stop_at_first: bool = False) -> float:
        """Smallest arm-arm distance [m] over the dense replay of one execution."""
        t, qs = dense_configurations(reach, leave, self.paths, SAMPLES_PER_SEGMENT)
        (sa, ra), (sb, rb) = (r.capsules_in_world(q)
                              for r, q in zip(self.cell.robots, qs, strict=True))
        d_np = segment_distances(sa[:, :, None, 0], sa[:, :, None, 1],
                                 sb[:, None, :, 0], sb[:, None, :, 1])
        d_np = d_np - ra[None, :, None] - rb[None, None, :]
        if not self.checked_prefilter:  # the numpy prefilter against coal, once
            rng = np.random.default_rng(0)
            for _ in range(300):
                n, ka, kb = (int(rng.integers(len(t))), int(rng.integers(len(ra))),
                             int(rng.integers(len(rb))))
                g0, t0 = coal_segment(sa[n, ka, 0], sa[n, ka, 1], ra[ka])
                g1, t1 = coal_segment(sb[n, kb, 0], sb[n, kb, 1], rb[kb])
                assert abs(coal_distance(g0, t0, g1, t1) - d_np[n, ka, kb]) < 1e-6
            self.checked_prefilter = True
        return closest_pair(sa, ra, sb, rb, self.clearance, COAL_BAND,
                            self.clearance - DIST_TOL if stop_at_first else None)


@pytest.fixture(scope="module")
def cross() -> Cross:
    return Cross()


def test_cross_wait_dependencies(cross: Cross) -> None:
    p = cross.plan
    assert len(p.sections) == 1 and p.exhaustive and p.dependencies
    assert deadlock_free(cross.lengths, p.dependencies)
    assert kahn_order(cross.lengths, p.dependencies) is not None
    doc = p.to_json(cross.names)
    assert doc == [{"robot": cross.names[d.robot], "depart": d.depart,
                    "after": {"robot": cross.names[d.after_robot], "reached": d.reached}}
                   for d in p.dependencies]
    # the nominal schedule: derived from the dependencies, it satisfies them and waits
    s = p.schedule
    assert unsatisfied(s, p.dependencies) == []
    assert (s.makespan_ticks, s.total_waits) == nominal_times(cross.lengths, p.dependencies)
    assert s.total_waits > 0
    assert len(s.q) == 2 and all(len(q) == s.makespan_ticks + 1 for q in s.q)
    for d in p.dependencies:  # checked tick by tick, independently of unsatisfied()
        rows = s.tick_waypoint
        for t in range(s.makespan_ticks):
            if rows[d.robot][t] == d.depart and rows[d.robot][t + 1] == d.depart + 1:
                assert rows[d.after_robot][t] >= d.reached
    # it is collision-free at waypoint resolution too
    tables = all_pair_tables(cross.cell.bodies, cross.paths, cross.clearance)
    assert schedule_conflicts(s, tables) == []


def test_random_executions_stay_clear_and_collide_without_dependencies(cross: Cross) -> None:
    rng = np.random.default_rng(2024)
    worst = math.inf
    colliding = 0
    for _ in range(EXECUTIONS):
        dur, pause = draw_timing(rng, cross.lengths)
        reach, leave = execute(cross.lengths, cross.plan.dependencies, dur, pause)
        worst = min(worst, cross.replay(reach, leave))
        reach, leave = execute(cross.lengths, [], dur, pause)
        colliding += cross.replay(reach, leave, stop_at_first=True) < cross.clearance - DIST_TOL
    assert worst >= cross.clearance - DIST_TOL, worst
    assert colliding > 0, "without the dependencies some execution must collide"
    print(f"{EXECUTIONS} executions: closest approach {worst * 1e3:.2f} mm with the "
          f"dependencies; {colliding} collide without them")


def test_lockstep_gets_dependencies_by_the_same_rule(cross: Cross) -> None:
    cells = all_pair_cells(cross.cell.bodies, cross.paths, cross.clearance)
    ls = lockstep_schedule(cross.lengths)
    got = dependencies_from_schedule(cells, ls, names=cross.names)
    assert got.violated == (0,)  # the lockstep collides: it cannot pass the section
    assert unsatisfied(got.schedule, got.dependencies) == []
    assert deadlock_free(cross.lengths, got.dependencies)
    # the rule reproduces a plan from its own nominal schedule
    again = dependencies_from_schedule(cells, cross.plan.schedule)
    assert again.violated == () and again.dependencies == cross.plan.dependencies
    assert again.schedule.tick_waypoint == cross.plan.schedule.tick_waypoint


def test_the_fastest_schedule_slips_through_the_box(cross: Cross) -> None:
    """The trap: the A* schedule is collision-free in its own timing but cuts the
    section's box, so orderings read off it would not hold under delays."""
    fast = schedule_paths(cross.cell.bodies, cross.paths, cross.clearance)
    cells = all_pair_cells(cross.cell.bodies, cross.paths, cross.clearance)
    got = dependencies_from_schedule(cells, fast)
    assert fast.makespan_ticks <= cross.plan.schedule.makespan_ticks
    assert got.violated == (0,)
    assert unsatisfied(fast, cross.plan.dependencies)


def test_deadlock_cell_has_no_dependencies() -> None:
    scn = load_scenario(SCENARIOS / "deadlock.toml")
    cell = prepare_cell(scn)
    res = plan(scn, "astar", cell=cell)
    with pytest.raises(NoDependencies, match="R1 and R2") as info:
        robust_dependencies(cell.bodies, [a.uncoordinated.q for a in res.arms],
                            scn.planner.clearance, names=[a.name for a in res.arms])
    assert info.value.arms == (0, 1)


def test_free_cells_and_border_pieces_are_clear_on_a_dense_grid(cross: Cross) -> None:
    """The two-parameter certificate against dense sampling of each cell (SSV kernels)."""
    (cells,) = all_pair_cells(cross.cell.bodies, cross.paths, cross.clearance)
    ba, bb = cross.cell.bodies
    qa, qb = cross.paths
    s = np.linspace(0.0, 1.0, 9)
    ss, uu = (g.ravel() for g in np.meshgrid(s, s, indexing="ij"))
    m, n = cells.segments
    collide = 0
    for i in range(m):
        for j in range(n):
            xa = qa[i] + ss[:, None] * (qa[i + 1] - qa[i])
            xb = qb[j] + uu[:, None] * (qb[j + 1] - qb[j])
            d = bodies_distances(ba, xa, bb, xb).min()
            if not cells.blocked[i, j]:
                assert d >= cross.clearance - DIST_TOL, (i, j, d)
            collide += d < cross.clearance
    assert collide > 0 and cells.blocked.sum() >= collide
    t = np.linspace(0.0, 1.0, 33)[:, None]
    for end, flags in ((0, cells.a_start), (m, cells.a_goal)):  # b moves, a rests at an end
        for j in np.flatnonzero(flags):
            xb = qb[j] + t * (qb[j + 1] - qb[j])
            d = bodies_distances(ba, np.repeat(qa[end][None], len(t), 0), bb, xb).min()
            assert d >= cross.clearance - DIST_TOL
    for end, flags in ((0, cells.b_start), (n, cells.b_goal)):  # a moves, b rests at an end
        for i in np.flatnonzero(flags):
            xa = qa[i] + t * (qa[i + 1] - qa[i])
            d = bodies_distances(ba, xa, bb, np.repeat(qb[end][None], len(t), 0)).min()
            assert d >= cross.clearance - DIST_TOL


def test_dependency_checks_and_json() -> None:
    d = Dependency(1, 2, 0, 3)
    assert d.to_json() == {"robot": 1, "depart": 2, "after": {"robot": 0, "reached": 3}}
    assert d.to_json(["A", "B"])["after"]["robot"] == "A"
    assert d.holds([3, 0]) and not d.holds([2, 5])
    assert deadlock_free([5, 5], [d])
    assert not deadlock_free([5, 5], [Dependency(1, 4, 0, 3)])  # b has no segment from 4
    assert not deadlock_free([5, 5], [Dependency(1, 2, 0, 5)])  # a has no waypoint 5
    assert not deadlock_free([5, 5], [Dependency(0, 2, 0, 3)])  # an arm waiting for itself
    assert not deadlock_free([5, 5], [d, Dependency(0, 1, 1, 3)])
    # an arm that never moves: the other's path must be clear of it
    free = PairCells.from_blocked((0, 1), np.zeros((0, 3), bool))
    assert plan_dependencies([1, 4], [free]).schedule.makespan_ticks == 3
    hit = PairCells((0, 1), np.zeros((0, 3), bool), [True, False, True], [True, False, True],
                    [], [])
    with pytest.raises(NoDependencies, match="never moves"):
        plan_dependencies([1, 4], [hit])
    with pytest.raises(NoDependencies, match="start"):
        plan_dependencies([3, 3], [PairCells.from_blocked((0, 1), np.zeros((2, 2), bool),
                                                          rest_start=False)])
