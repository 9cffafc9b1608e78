"""Scheduling along fixed paths (planner.coordination.schedule).

Oracles independent of the code under test:

* brute force: a dynamic programme over every monotone index tuple of the
  coordination space (in order of the index sum), minimising (ticks,
  waiting) lexicographically, on random abstract tables and on the tables
  of two geometric cells;
* a dense replay with coal of the scheduled motion (capsules from
  ``Robot.capsules_in_world``, joints linear in each tick, every arm that
  advances moving at once);
* the lockstep replay of the same paths, which must collide in
  ``cross_wait.toml`` (so the schedule's waiting is what makes it clear).
"""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path

import numpy as np
import pytest
from coal_oracle import coal_distance, coal_segment

from planner.coordination import plan, prepare_cell
from planner.coordination.schedule import (
    NoSchedule,
    PairTables,
    Schedule,
    all_pair_tables,
    lockstep_schedule,
    schedule_conflicts,
    schedule_paths,
    search_schedule,
)
from planner.errors import PlannerError
from planner.world import bodies_distances
from planner.world.scenario import load_scenario

SCENARIOS = Path(__file__).parent / "scenarios"
#: Tolerance on distances from coal [m].
DIST_TOL = 1e-6
#: Interpolated configurations per tick in the dense replay.
SAMPLES_PER_TICK = 32
#: Pairs whose bounding spheres are this far beyond the clearance need no coal call [m].
PREFILTER = 0.01


# -- brute force ------------------------------------------------------------------------------
def step_free(tables: list[PairTables], k: tuple[int, ...], d: tuple[int, ...]) -> bool:
    """Whether the step k -> k + d is allowed: written out from the table definitions."""
    nxt = tuple(a + b for a, b in zip(k, d, strict=True))
    for t in tables:
        a, b = t.arms
        i, j = k[a], k[b]
        if not t.rest[nxt[a], nxt[b]]:
            return False
        if d[a] and d[b] and not t.move_both[i, j]:
            return False
        if d[a] and not d[b] and not t.move_a[i, j]:
            return False
        if d[b] and not d[a] and not t.move_b[i, j]:
            return False
    return True


def brute_force(lengths: list[int], tables: list[PairTables]) -> tuple[int, int] | None:
    """Least (ticks, waiting) over every schedule, by DP over all index tuples; None: none."""
    goal = tuple(n - 1 for n in lengths)
    start = tuple(0 for _ in lengths)
    if not all(t.rest[start[t.arms[0]], start[t.arms[1]]] for t in tables):
        return None
    best: dict[tuple[int, ...], tuple[int, int]] = {start: (0, 0)}
    states = sorted(itertools.product(*[range(n) for n in lengths]), key=sum)
    moves = [d for d in itertools.product((0, 1), repeat=len(lengths)) if any(d)]
    for k in states:
        if k not in best:
            continue
        for d in moves:
            nxt = tuple(a + b for a, b in zip(k, d, strict=True))
            if any(v > g for v, g in zip(nxt, goal, strict=True)):
                continue
            if not step_free(tables, k, d):
                continue
            waiting = sum(1 for a in range(len(k)) if not d[a] and k[a] < goal[a])
            cand = (best[k][0] + 1, best[k][1] + waiting)
            if nxt not in best or cand < best[nxt]:
                best[nxt] = cand
    return best.get(goal)


def random_tables(rng: np.random.Generator, lengths: list[int], density: float
                  ) -> list[PairTables]:
    out = []
    for a, b in itertools.combinations(range(len(lengths)), 2):
        p, q = lengths[a], lengths[b]

        def draw(shape):
            return rng.random(shape) >= density

        rest = draw((p, q))
        rest[0, 0] = rng.random() > 0.05
        out.append(PairTables((a, b), rest, draw((p - 1, q)), draw((p, q - 1)),
                              draw((p - 1, q - 1))))
    return out


def check_schedule_shape(s: Schedule, lengths: list[int]) -> None:
    assert len(s.tick_waypoint) == len(lengths)
    for row, n in zip(s.tick_waypoint, lengths, strict=True):
        assert row[0] == 0 and row[-1] == n - 1
        assert len(row) == s.makespan_ticks + 1
        assert set(np.diff(row).tolist()) <= {0, 1}
    for t in range(s.makespan_ticks):
        assert any(s.advancing(t)), "a tick in which no arm advances is never optimal"
    waits = [row.index(row[-1]) - row[-1] for row in s.tick_waypoint]
    assert list(s.waits) == waits


# -- abstract tables ---------------------------------------------------------------------------
@pytest.mark.parametrize("n_arms, max_len, cases, density", [(2, 7, 150, 0.45),
                                                            (3, 4, 80, 0.25)])
def test_search_matches_brute_force_on_random_tables(n_arms: int, max_len: int, cases: int,
                                                     density: float) -> None:
    rng = np.random.default_rng(13 + n_arms)
    found = failed = 0
    for _ in range(cases):
        lengths = [int(v) for v in rng.integers(1, max_len + 1, size=n_arms)]
        tables = random_tables(rng, lengths, density=float(rng.uniform(0.02, density)))
        want = brute_force(lengths, tables)
        if want is None:
            with pytest.raises(NoSchedule) as info:
                search_schedule(lengths, tables)
            assert info.value.pairs and set(info.value.arms) <= set(range(n_arms))
            failed += 1
            continue
        s = search_schedule(lengths, tables)
        check_schedule_shape(s, lengths)
        assert schedule_conflicts(s, tables) == []
        assert (s.makespan_ticks, s.total_waits) == want
        found += 1
    assert found > cases // 5 and failed > cases // 10  # both outcomes are exercised


def test_a_single_conflict_makes_one_arm_wait() -> None:
    # both arms have 3 waypoints; both at their waypoint 1 together collide
    lengths = [3, 3]
    t = PairTables.free((0, 1), 3, 3)
    rest = np.ones((3, 3), bool)
    rest[1, 1] = False
    t = PairTables((0, 1), rest, t.move_a, t.move_b, t.move_both)
    s = search_schedule(lengths, [t])
    assert s.makespan_ticks == 3  # one arm passes waypoint 1 while the other waits
    assert s.total_waits == 1 and sorted(s.waits) == [0, 1]
    assert schedule_conflicts(lockstep_schedule(lengths), [t]) == [(0, 0, 1)]


def test_free_pairs_give_the_lockstep() -> None:
    lengths = [4, 6, 1]
    tables = [PairTables.free((a, b), lengths[a], lengths[b])
              for a, b in itertools.combinations(range(3), 2)]
    s = search_schedule(lengths, tables)
    assert s.tick_waypoint == lockstep_schedule(lengths).tick_waypoint
    assert s.makespan_ticks == 5 and s.waits == (0, 0, 0)


def test_blocked_start_goal_or_wall_raises() -> None:
    free = PairTables.free((0, 1), 4, 4)
    for bad in ((0, 0), (3, 3)):
        rest = np.ones((4, 4), bool)
        rest[bad] = False
        t = PairTables((0, 1), rest, free.move_a, free.move_b, free.move_both)
        with pytest.raises(NoSchedule, match="start" if bad == (0, 0) else "goal") as info:
            search_schedule([4, 4], [t], names=["R1", "R2"])
        assert info.value.arms == (0, 1)
    rest = np.ones((4, 4), bool)
    rest[2, :] = False  # arm 0 can never be at waypoint 2 whatever arm 1 does
    t = PairTables((0, 1), rest, free.move_a, free.move_b, free.move_both)
    with pytest.raises(NoSchedule, match="R1-R2") as info:
        search_schedule([4, 4], [t], names=["R1", "R2"])
    assert info.value.pairs == ((0, 1),) and info.value.reached[0] == 1
    assert brute_force([4, 4], [t]) is None


def test_tables_are_validated() -> None:
    with pytest.raises(PlannerError, match="move_a"):
        PairTables((0, 1), np.ones((3, 3), bool), np.ones((3, 3), bool),
                   np.ones((3, 2), bool), np.ones((2, 2), bool))
    with pytest.raises(PlannerError, match="different arms"):
        PairTables.free((1, 1), 2, 2)
    with pytest.raises(PlannerError, match="waypoints"):
        search_schedule([3, 4], [PairTables.free((0, 1), 3, 3)])
    t = PairTables.free((0, 1), 2, 2)
    assert not t.rest.flags.writeable


def test_schedule_rows_are_validated() -> None:
    with pytest.raises(PlannerError, match="steps"):
        Schedule(((0, 2), (0, 1)))
    with pytest.raises(PlannerError, match="start"):
        Schedule(((1, 1), (0, 1)))
    with pytest.raises(PlannerError, match="one length"):
        Schedule(((0, 1), (0, 1, 1)))
    s = Schedule(((0, 0, 1, 2), (0, 1, 1, 1)))
    assert s.makespan_ticks == 3 and s.waits == (1, 0) and s.lengths == (3, 2)
    with pytest.raises(PlannerError, match="do not fit"):
        s.rows([np.zeros((2, 6)), np.zeros((2, 6))])


def test_tables_of_a_swapped_pair_mean_the_same() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        t = random_tables(rng, [4, 5], 0.3)[0]
        swapped = PairTables((1, 0), t.rest.T, t.move_b.T, t.move_a.T, t.move_both.T)
        want = brute_force([4, 5], [t])
        try:
            got = search_schedule([4, 5], [swapped])
        except NoSchedule:
            assert want is None
            continue
        assert (got.makespan_ticks, got.total_waits) == want


# -- geometric cells ---------------------------------------------------------------------------
class Cell:
    """A scenario's prepared cell and its phase-1 paths."""

    def __init__(self, file: str) -> None:
        self.scenario = load_scenario(SCENARIOS / file)
        self.cell = prepare_cell(self.scenario)
        res = plan(self.scenario, "astar", cell=self.cell)
        self.paths = [a.uncoordinated.q for a in res.arms]
        self.clearance = self.scenario.planner.clearance
        self.names = [a.name for a in res.arms]


@pytest.fixture(scope="module")
def cross() -> Cell:
    return Cell("cross_wait.toml")


@pytest.fixture(scope="module")
def deadlock() -> Cell:
    return Cell("deadlock.toml")


def dense_rows(rows: list[np.ndarray], per_tick: int) -> list[np.ndarray]:
    """Every arm's tick rows with joints linear in each tick, per_tick samples a tick."""
    s = np.arange(per_tick) / per_tick
    out = []
    for q in rows:
        if len(q) == 1:
            out.append(q.copy())
            continue
        q0, q1 = q[:-1], q[1:]
        dense = q0[:, None, :] + s[None, :, None] * (q1 - q0)[:, None, :]
        out.append(np.vstack([dense.reshape(-1, q.shape[1]), q[-1:]]))
    return out


def min_arm_distance(robots, rows: list[np.ndarray], per_tick: int = SAMPLES_PER_TICK
                     ) -> tuple[float, float]:
    """Smallest coal distance between the two arms over the dense replay, and its tick."""
    qs = dense_rows(rows, per_tick)
    (sa, ra), (sb, rb) = (r.capsules_in_world(q) for r, q in zip(robots, qs, strict=True))

    def bounding(seg, radii):
        centre = 0.5 * (seg[..., 0, :] + seg[..., 1, :])
        return centre, 0.5 * np.linalg.norm(seg[..., 1, :] - seg[..., 0, :], axis=-1) + radii

    ca, rba = bounding(sa, ra)
    cb, rbb = bounding(sb, rb)
    lower = (np.linalg.norm(ca[:, :, None, :] - cb[:, None, :, :], axis=-1)
             - rba[:, :, None] - rbb[:, None, :])
    best = (math.inf, -1.0)
    for n, ka, kb in zip(*np.nonzero(lower < PREFILTER), strict=True):
        g0, t0 = coal_segment(sa[n, ka, 0], sa[n, ka, 1], ra[ka])
        g1, t1 = coal_segment(sb[n, kb, 0], sb[n, kb, 1], rb[kb])
        d = coal_distance(g0, t0, g1, t1)
        if d < best[0]:
            best = (d, n / per_tick)
    return best


def test_cross_wait_schedule_waits_and_is_clear(cross: Cell) -> None:
    lengths = [len(p) for p in cross.paths]
    s = schedule_paths(cross.cell.bodies, cross.paths, cross.clearance, names=cross.names)
    check_schedule_shape(s, lengths)
    assert s.total_waits > 0 and s.makespan_ticks > max(lengths) - 1  # somebody waits
    assert len(s.q) == 2 and all(len(q) == s.makespan_ticks + 1 for q in s.q)
    for q, path, row in zip(s.q, cross.paths, s.tick_waypoint, strict=True):
        np.testing.assert_array_equal(q, path[list(row)])
    d, _ = min_arm_distance(cross.cell.robots, list(s.q))
    assert d >= cross.clearance - DIST_TOL


def test_cross_wait_lockstep_collides(cross: Cell) -> None:
    lengths = [len(p) for p in cross.paths]
    tables = all_pair_tables(cross.cell.bodies, cross.paths, cross.clearance)
    assert schedule_conflicts(lockstep_schedule(lengths), tables)
    rows = lockstep_schedule(lengths).rows(cross.paths)
    d, tick = min_arm_distance(cross.cell.robots, rows)
    assert d < cross.clearance - DIST_TOL, "the lockstep replay of the same paths must collide"
    assert 0 < tick < max(lengths) - 1


def test_cross_wait_search_matches_brute_force(cross: Cell) -> None:
    lengths = [len(p) for p in cross.paths]
    tables = all_pair_tables(cross.cell.bodies, cross.paths, cross.clearance)
    s = search_schedule(lengths, tables)
    assert (s.makespan_ticks, s.total_waits) == brute_force(lengths, tables)
    # the tables see the conflict: some waypoint pairs in the middle, never the ends
    t = tables[0]
    assert not t.rest.all() and t.rest[0, :].all() and t.rest[-1, :].all()
    assert t.rest[:, 0].all() and t.rest[:, -1].all()


def test_no_schedule_where_brute_force_finds_none(deadlock: Cell) -> None:
    lengths = [len(p) for p in deadlock.paths]
    tables = all_pair_tables(deadlock.cell.bodies, deadlock.paths, deadlock.clearance)
    assert brute_force(lengths, tables) is None
    with pytest.raises(NoSchedule, match="R1-R2") as info:
        schedule_paths(deadlock.cell.bodies, deadlock.paths, deadlock.clearance,
                       names=deadlock.names)
    assert info.value.arms == (0, 1)


def test_motion_tables_agree_with_dense_sampling(cross: Cell) -> None:
    """A motion certified free is clear at 64 samples; the lockstep collisions are seen."""
    tables = all_pair_tables(cross.cell.bodies, cross.paths, cross.clearance)[0]
    qa, qb = cross.paths
    s = np.linspace(0.0, 1.0, 65)
    ba, bb = cross.cell.bodies
    for i in range(len(qa) - 1):
        for j in range(len(qb) - 1):
            xa = qa[i] + s[:, None] * (qa[i + 1] - qa[i])
            xb = qb[j] + s[:, None] * (qb[j + 1] - qb[j])
            both = bodies_distances(ba, xa, bb, xb).min()
            if tables.move_both[i, j]:
                assert both >= cross.clearance - DIST_TOL
            only_a = bodies_distances(ba, xa, bb, np.repeat(qb[j][None], len(s), 0)).min()
            if tables.move_a[i, j]:
                assert only_a >= cross.clearance - DIST_TOL
    assert not tables.move_both.all()


def test_forty_waypoints_schedule(cross: Cell) -> None:
    """Paths subdivided to 41 waypoints each (the same motions): tables and search."""
    def subdivide(q: np.ndarray, n: int) -> np.ndarray:
        s = np.linspace(0, len(q) - 1, n)
        k = np.minimum(np.floor(s).astype(int), len(q) - 2)
        return q[k] + (s - k)[:, None] * (q[k + 1] - q[k])

    paths = [subdivide(p, 41) for p in cross.paths]
    t0 = time.perf_counter()
    s = schedule_paths(cross.cell.bodies, paths, cross.clearance)
    elapsed = time.perf_counter() - t0
    check_schedule_shape(s, [41, 41])
    assert s.total_waits > 0
    print(f"41 x 41 waypoints: tables and search in {elapsed:.3f} s, "
          f"makespan {s.makespan_ticks}, {s.expanded} nodes expanded")


def test_schedule_is_deterministic(cross: Cell) -> None:
    a = schedule_paths(cross.cell.bodies, cross.paths, cross.clearance)
    b = schedule_paths(cross.cell.bodies, [p.copy() for p in cross.paths], cross.clearance)
    assert a.tick_waypoint == b.tick_waypoint and a.expanded == b.expanded


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_pair_geometry_margins_are_every_waypoint_pairs_distances(
        monkeypatch: pytest.MonkeyPatch, backend: str) -> None:
    """``PairGeometry`` places each waypoint once; its margins are, bit for bit, the
    distances of every waypoint pair computed pair by pair, minus the clearance."""
    from planner.coordination.schedule import PairGeometry

    if backend == "numba":
        pytest.importorskip("numba")
    monkeypatch.setenv("SSVPLAN_KERNELS", backend)
    scn = load_scenario(Path(__file__).parent / "scenarios" / "cross_wait.toml")
    cell = prepare_cell(scn)
    res = plan(scn, "lpa", cell=cell, coordination="paper")
    qa, qb = res.arms[0].uncoordinated.q, res.arms[1].uncoordinated.q
    geo = PairGeometry(cell.bodies[0], qa, cell.bodies[1], qb, 0.005)
    want = np.array([[bodies_distances(cell.bodies[0], qa[i][None], cell.bodies[1],
                                       qb[j][None])[0] - 0.005 for j in range(len(qb))]
                     for i in range(len(qa))])
    assert geo.margins.shape == want.shape and np.array_equal(geo.margins, want)
    assert not np.array_equal(geo.margins[:, ::-1], want)  # (the pairs are told apart)
