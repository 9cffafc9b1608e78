"""Coordination in time: arms that wait along their paths, and delay-robust dependencies.

Two uses of :mod:`planner.coordination.schedule` and
:mod:`planner.coordination.dependencies`:

* :func:`lockstep_dependencies` gives any coordinated lockstep result (the
  paper's method) its delay-robust dependencies, read off the lockstep;
* :func:`schedule_method` is the ``"schedule"`` coordination: the phase-1
  paths are timed in coordination space (arms wait instead of detouring).
  Where the paths themselves block each other (no schedule exists: one arm's
  start or goal pose lies on the other's path), the blocking configurations
  are removed from the passing arm's Cspace and it is replanned (LPA* or A*,
  as in phase 2), then the paths are scheduled again. The nominal schedule
  reported is the one the chosen dependencies produce (simulated from them),
  so it keeps every dependency.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.coordination.cell import Cell, ProgressFn
from planner.coordination.dependencies import (
    NoDependencies,
    robust_dependencies,
)
from planner.coordination.paths import arm_path
from planner.coordination.schedule import (
    NoSchedule,
    PairTables,
    all_pair_tables,
    lockstep_schedule,
    search_schedule,
)
from planner.errors import NoPathFound
from planner.results import ArmPath, CoordinationFailure
from planner.world.scenario import Scenario

__all__ = ["Timed", "lockstep_dependencies", "schedule_method", "timed_path"]

Node = tuple[int, int, int]


@dataclass(frozen=True)
class Timed:
    """Paths with their nominal timing and dependencies.

    Attributes:
        paths: Per arm, the path with one row per tick (waits repeated).
        makespan_ticks: Ticks of the nominal schedule.
        dependencies: The ``dependencies`` entries of the result file.
        nominal_satisfies_dependencies: Whether the rows keep every dependency.
        delay_robust: Whether keeping the dependencies makes every execution safe
            (False: no deadlock-free dependencies exist; only the nominal timing is).
    """

    paths: tuple[ArmPath, ...]
    makespan_ticks: int
    dependencies: tuple[dict, ...]
    nominal_satisfies_dependencies: bool
    delay_robust: bool = True


def lockstep_dependencies(scn: Scenario, cell: Cell, paths: Sequence[ArmPath], *,
                          retime: bool = False) -> Timed:
    """The paper's lockstep result, with dependencies read off the lockstep.

    When the lockstep slips through a notch of a critical section (which no
    dependency can express), the dependencies keep the section's box. Then,
    with ``retime``, the nominal schedule becomes the one the dependencies
    produce (simulated from them: the paper's paths, some arms waiting), so it
    keeps them all; without it the lockstep stays (the paper's own timing) and
    ``nominal_satisfies_dependencies`` is False. When no deadlock-free
    dependencies exist at all, there are none and it is False too.
    """
    names = [a.spec.name for a in cell.arms]
    lengths = [len(p.q) for p in paths]
    try:
        plan = robust_dependencies(cell.bodies, [p.q for p in paths], scn.planner.clearance,
                                   schedule=lockstep_schedule(lengths),
                                   max_depth=scn.planner.max_depth, names=names)
    except NoDependencies:
        return Timed(tuple(paths), max(lengths) - 1, (), True, delay_robust=False)
    if plan.violated and retime:
        timed = tuple(timed_path(p, row, q) for p, row, q in
                      zip(paths, plan.schedule.tick_waypoint, plan.schedule.q, strict=True))
        return Timed(timed, plan.schedule.makespan_ticks, tuple(plan.to_json(names)), True)
    return Timed(tuple(paths), max(lengths) - 1, tuple(plan.to_json(names)), not plan.violated)


def schedule_method(
    scn: Scenario, cell: Cell, planners: list, phase1: list[ArmPath],
    progress: ProgressFn | None, log: Callable[[str], None] | None,
) -> tuple[Timed | None, list[ArmPath], int, CoordinationFailure | None]:
    """Schedule the phase-1 paths; replan the passing arm where the paths block each other.

    Args:
        scn: The scenario (``max_episodes`` caps the replanning).
        cell: The prepared cell.
        planners: Per arm, the phase-1 search state (``block``, ``search``).
        phase1: The phase-1 paths.
        progress: Progress callback.
        log: One line per replanning episode.

    Returns:
        The timed paths (None on failure), the last paths, the episodes run,
        and why it failed (None on success).
    """
    names = [a.spec.name for a in cell.arms]
    clearance, depth = scn.planner.clearance, scn.planner.max_depth
    paths = list(phase1)
    protected = [{a.start_node, a.goal_node} for a in cell.arms]
    episodes = 0
    while True:
        qs = [p.q for p in paths]
        tables = all_pair_tables(cell.bodies, qs, clearance, max_depth=depth)
        try:
            found = search_schedule([len(q) for q in qs], tables, names=names)
        except NoSchedule as exc:
            to_block = _blocking_nodes(tables, paths, protected)
            if not to_block or episodes >= scn.planner.max_episodes:
                why = ("every blocking configuration is a start or goal" if not to_block
                       else f"still no schedule after {episodes} replanning episodes")
                return None, paths, episodes, CoordinationFailure(
                    "no_schedule", tuple(names[a] for a in exc.arms) or tuple(names), None, (),
                    f"no collision-free schedule along the paths ({why}): {exc}")
            episodes += 1
            if log is not None:
                log(f"schedule episode {episodes}: the paths block each other; removing "
                    + ", ".join(f"{names[i]}{list(n)}" for i, ns in to_block.items() for n in ns))
            if progress is not None:
                progress("scheduling", episodes, scn.planner.max_episodes)
            for arm, nodes in sorted(to_block.items()):
                for node in nodes:
                    planners[arm].block(node)
                planners[arm].episodes += 1
                try:
                    res = planners[arm].search()
                except NoPathFound:
                    return None, paths, episodes, CoordinationFailure(
                        "no_path", (names[arm],), None, (),
                        f"{names[arm]} has no path left after removing the configurations "
                        f"where its path blocks another arm's (schedule episode {episodes})")
                paths[arm] = arm_path(cell.arms[arm], cell.obstacles, res.path)
            continue
        try:
            plan = robust_dependencies(cell.bodies, qs, clearance, max_depth=depth, names=names)
        except NoDependencies as exc:
            # a schedule exists, but no ordering of the critical sections' boxes is free of
            # deadlock: the least-makespan schedule is safe on its nominal timing only
            if log is not None:
                log(f"schedule: no delay-robust dependencies ({exc}); the nominal schedule is "
                    "safe only when every arm keeps it")
            timed = tuple(timed_path(p, row, q) for p, row, q in
                          zip(paths, found.tick_waypoint, found.rows(qs), strict=True))
            return (Timed(timed, found.makespan_ticks, (), True, delay_robust=False),
                    paths, episodes, None)
        timed = tuple(
            timed_path(p, row, q)
            for p, row, q in zip(paths, plan.schedule.tick_waypoint, plan.schedule.q, strict=True)
        )
        return (Timed(timed, plan.schedule.makespan_ticks, tuple(plan.to_json(names)), True),
                paths, episodes, None)


def timed_path(path: ArmPath, row: Sequence[int], q: np.ndarray) -> ArmPath:
    """A path with one row per tick (waits repeated) from its waypoints and a schedule row."""
    row = tuple(int(k) for k in row)
    nodes = tuple(path.nodes[k] for k in row)
    rows = np.array(q, dtype=float)
    rows.setflags(write=False)
    return ArmPath(rows, nodes, path.length, row)


def _blocking_nodes(tables: Sequence[PairTables], paths: list[ArmPath],
                    protected: list[set[Node]]) -> dict[int, list[Node]]:
    """Configurations of one arm's path that conflict with another arm at rest at its ends.

    For every pair, the waypoints of arm B that are not clear of arm A resting
    at its start or goal (or that B cannot leave or enter with A resting
    there) block every ordering in which A is at that end while B passes.
    Those nodes of B (never B's own start or goal) are what is removed.
    """
    out: dict[int, set[Node]] = {}
    for t in tables:
        a, b = t.arms
        for me, other, rest, move in ((b, a, t.rest, t.move_b), (a, b, t.rest.T, t.move_a.T)):
            ends = [0, rest.shape[0] - 1]  # the other arm at its start or goal
            bad: set[int] = set()
            for i in ends:
                bad |= set(np.flatnonzero(~rest[i]).tolist())
                if move.shape[0] == rest.shape[0]:  # move[i, j]: me j -> j+1, other at i
                    for j in np.flatnonzero(~move[i]).tolist():
                        bad |= {j, j + 1}
            for j in sorted(bad):
                node = paths[me].nodes[j]
                if node is not None and node not in protected[me]:
                    out.setdefault(me, set()).add(node)
    return {arm: sorted(nodes) for arm, nodes in out.items()}
