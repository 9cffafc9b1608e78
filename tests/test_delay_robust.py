"""The cells of the coordination-in-time issue: each coordinates, and its dependencies hold.

For every cell, planned with the default method (``auto``), 200 random executions (a random
duration per segment, random pauses, each arm leaving a waypoint only once its dependencies
hold) are replayed densely: every arm pair's capsules are compared with a numpy
segment-distance prefilter, and every pair near the clearance with coal. They must all stay
clear by the clearance. The same executions without the dependencies must collide on at least
one cell (the negative control). Each arm's path is also replayed densely against the cell's
obstacles with coal (timing cannot change those distances).

The cells: two arms whose tasks cross (one must wait), two arms where one's goal lies on the
other's path (the paths must change), four six-axis arms around a table, a UR5 beside a Panda.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from coal_oracle import coal_distance, coal_segment
from executions import closest_pair, dense_configurations, draw_timing, execute

from planner.coordination import plan, prepare_cell
from planner.ssv.coal_backend import to_coal
from planner.world.scenario import load_scenario

SCENARIOS = Path(__file__).parent / "scenarios"
EXECUTIONS = 200
#: Samples per segment an arm crosses in the dense replay (at least).
SAMPLES_PER_SEGMENT = 16
#: Body pairs whose numpy distance is below clearance + this are checked with coal [m].
COAL_BAND = 0.002
#: Tolerance on distances from coal [m].
DIST_TOL = 1e-6

#: cell -> the method ``auto`` is expected to end with.
CELLS = {
    "cross_wait": "schedule",
    "deadlock_between": "paper",
    "table4": "paper",
    "ur5_panda": "prioritised",
}


@dataclass(frozen=True)
class Dep:
    robot: int
    depart: int
    after_robot: int
    reached: int


class Planned:
    """One cell planned with ``auto``: its waypoints, dependencies and robots."""

    def __init__(self, name: str) -> None:
        # some of these cells pin the paper's method for other tests; here the default runs
        scn = load_scenario(SCENARIOS / f"{name}.toml")
        scn = replace(scn, planner=replace(scn.planner, coordination="auto", max_episodes=100))
        self.scenario = scn
        self.cell = prepare_cell(scn)
        self.result = plan(scn, "lpa", cell=self.cell)
        self.names = [a.name for a in self.result.arms]
        self.waypoints = [np.asarray(a.path.waypoints) for a in self.result.arms]
        self.lengths = [len(w) for w in self.waypoints]
        idx = {n: i for i, n in enumerate(self.names)}
        self.deps = [Dep(idx[d["robot"]], d["depart"], idx[d["after"]["robot"]],
                         d["after"]["reached"]) for d in self.result.dependencies]
        self.clearance = scn.planner.clearance

    def replay(self, reach, leave, *, stop_at_first: bool = False) -> float:
        """Smallest arm-arm distance [m] over the dense replay of one execution."""
        _, qs = dense_configurations(reach, leave, self.waypoints, SAMPLES_PER_SEGMENT)
        caps = [robot.capsules_in_world(q) for q, robot in zip(qs, self.cell.robots,
                                                                strict=True)]
        stop = self.clearance - DIST_TOL if stop_at_first else None
        best = math.inf
        for (sa, ra), (sb, rb) in itertools.combinations(caps, 2):
            d = closest_pair(sa, ra, sb, rb, self.clearance, COAL_BAND, stop)
            best = min(best, d)
            if stop is not None and d < stop:
                return d
        return best


@pytest.fixture(scope="module")
def planned() -> dict[str, Planned]:
    return {name: Planned(name) for name in CELLS}


@pytest.mark.parametrize("name", list(CELLS))
def test_cell_coordinates_with_dependencies_its_schedule_keeps(planned, name: str) -> None:
    p = planned[name]
    r = p.result
    assert r.status == "coordinated", r.failure
    assert r.coordination == CELLS[name]
    assert r.delay_robust and r.nominal_satisfies_dependencies
    # the nominal rows keep every dependency, checked tick by tick (an arm whose rows end
    # has arrived: it is at its last row from then on, the lockstep rule)
    rows = [list(a.path.waypoint_index) for a in r.arms]
    assert max(len(x) for x in rows) == r.makespan_ticks + 1
    rows = [x + [x[-1]] * (r.makespan_ticks + 1 - len(x)) for x in rows]
    for d in p.deps:
        for t in range(r.makespan_ticks):
            if rows[d.robot][t] == d.depart and rows[d.robot][t + 1] == d.depart + 1:
                assert rows[d.after_robot][t] >= d.reached, (name, d, t)


def test_paths_clear_of_the_obstacles(planned) -> None:
    """Dense replay of each arm's own path against the obstacles, with coal's shapes (SSV
    shapes converted by planner.ssv.coal_backend.to_coal, cross-validated in test_crossval)."""
    checked = 0
    for p in planned.values():
        geoms = [to_coal(ob.shape) for ob in p.scenario.obstacles]
        if not geoms:
            continue
        for q, robot in zip(p.waypoints, p.cell.robots, strict=True):
            steps = np.linspace(0, 1, SAMPLES_PER_SEGMENT, endpoint=False)[:, None]
            dense = np.concatenate([q[k] + steps * (q[k + 1] - q[k]) for k in range(len(q) - 1)]
                                   + [q[-1:]])
            seg, rad = robot.capsules_in_world(dense)
            for n in range(len(dense)):
                for k in range(len(rad)):
                    g0, t0 = coal_segment(seg[n, k, 0], seg[n, k, 1], rad[k])
                    for g1, t1 in geoms:
                        assert coal_distance(g0, t0, g1, t1) >= p.clearance - DIST_TOL
                        checked += 1
    assert checked > 0


def test_random_executions_stay_clear_and_collide_without_dependencies(planned) -> None:
    rng = np.random.default_rng(2026)
    colliding_total = 0
    report = []
    for name, p in planned.items():
        worst = math.inf
        colliding = 0
        for _ in range(EXECUTIONS):
            dur, pause = draw_timing(rng, p.lengths)
            reach, leave = execute(p.lengths, p.deps, dur, pause)
            worst = min(worst, p.replay(reach, leave))
            reach, leave = execute(p.lengths, [], dur, pause)
            colliding += p.replay(reach, leave, stop_at_first=True) < p.clearance - DIST_TOL
        assert worst >= p.clearance - DIST_TOL, (name, worst)
        colliding_total += colliding
        report.append(f"{name}: closest {worst * 1e3:.2f} mm with the dependencies, "
                      f"{colliding}/{EXECUTIONS} collide without them")
    print("; ".join(report))
    assert colliding_total > 0, "without the dependencies some execution must collide"
