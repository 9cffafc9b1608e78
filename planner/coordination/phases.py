"""Decoupled coordinated planning: the two phases of Section 3.3 (Fig. 5).

Phase 1 plans each arm alone with A* over its Cspace (static obstacles only):
the uncoordinated path R_nP_1.

Phase 2 replays all arms at once, in lockstep: at step t every arm is at step
``min(t, len - 1)`` of its path (an arm that has arrived waits at its goal),
and between steps the joints of every arm move linearly; arm-arm distances are
checked at every step and *certified* in between (:mod:`planner.world.motion`), so
nothing passes through anything between two checks. At the first step where
two arms come closer than the clearance, the two configurations (grid nodes)
are removed from the arms' Cspaces — a start or goal node, or an off-grid
start/goal configuration, is never removed; then only the other arm's node
goes — and the arms that lost a node replan. Replanning uses one
:class:`planner.search.LPAStar` per arm kept across episodes (``"lpa"``) or
A* from scratch on the Cspace minus every removed node (``"astar"``). This
repeats until no collision remains, an arm has no path left, or
``max_episodes`` episodes have run.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from planner.coordination.cell import Cell, CellArm, ProgressFn, prepare_cell
from planner.coordination.collisions import Collision, first_collision
from planner.coordination.paths import arm_path
from planner.coordination.prioritised import prioritised_method
from planner.coordination.timing import lockstep_dependencies, schedule_method
from planner.cspace import ArmCspace
from planner.cspace.lazy import lazy_search
from planner.cspace.search import compiled_lpa
from planner.errors import NoPathFound, PlannerError, ScenarioError
from planner.results import ArmPath, ArmPlan, CoordinationFailure, PlanResult, lockstep_step
from planner.search import LPAStar, SearchResult, astar
from planner.world.scenario import AUTO_PAPER_EPISODES, COORDINATION_METHODS, Scenario

__all__ = ["ALGORITHMS", "plan"]

#: Accepted ``algorithm`` values and their names in result files.
ALGORITHMS = {"lpa": "lpa*", "astar": "a*"}

Node = tuple[int, int, int]


def _err(scn: Scenario, fld: str, msg: str) -> ScenarioError:
    return ScenarioError(scn.source, fld, msg)


# -- planning ------------------------------------------------------------------------------
class _Replanner:
    """Per-arm search state across episodes (LPA* kept, or A* from scratch)."""

    def __init__(self, cs: ArmCspace, start: Node, goal: Node, algorithm: str) -> None:
        self.cs, self.start, self.goal, self.algorithm = cs, start, goal, algorithm
        self.blocked: set[Node] = set()
        # (the compiled LPA* on a full Cspace, or a lazy one with every node in: the same
        # search, see planner.cspace.search)
        self.lpa = ((compiled_lpa(cs, start, goal) or LPAStar(cs, start, goal))
                    if algorithm == "lpa" else None)
        self.expanded_total = 0
        self.expanded_last = 0
        self.episodes = 0  # replanning episodes (phase-2 searches)
        self.phase1_expanded = 0

    def search(self) -> SearchResult:
        if getattr(self.cs, "lazy", False):  # LazySP: certify the path's edges, repeat
            if self.lpa is not None:
                res = lazy_search(self.cs, self.lpa.plan, self.lpa.remove_edges)
            else:
                res = lazy_search(self.cs, lambda: astar(self.cs, self.start, self.goal,
                                                         blocked=self.blocked))
        elif self.lpa is not None:
            res = self.lpa.plan()
        else:
            res = astar(self.cs, self.start, self.goal, blocked=self.blocked)
        self.expanded_last = res.expanded
        self.expanded_total += res.expanded
        return res

    def block(self, node: Node) -> None:
        self.blocked.add(node)
        if self.lpa is not None:
            self.lpa.block([node])

    def clone(self) -> _Replanner:
        """An independent copy (the Cspace shared): it goes on as this one would."""
        twin = object.__new__(_Replanner)
        twin.__dict__.update(self.__dict__)
        twin.blocked = set(self.blocked)
        twin.lpa = None if self.lpa is None else self.lpa.copy()
        return twin


def plan(
    scenario: Scenario,
    algorithm: str = "lpa",
    *,
    cell: Cell | None = None,
    progress: ProgressFn | None = None,
    log: Callable[[str], None] | None = None,
    cache: object | None = None,
    coordination: str | None = None,
) -> PlanResult:
    """Plan coordinated paths for every arm of a scenario.

    Args:
        scenario: The cell and tasks.
        algorithm: ``"lpa"`` (LPA*, incremental) or ``"astar"`` (A* from
            scratch) for phase-2 replanning.
        cell: A prepared cell to reuse (from :func:`prepare_cell`), so both
            algorithms can run on the same Cspaces.
        progress: ``progress(label, done, total)`` for progress bars.
        log: Called with one line per episode (``--verbose``).
        cache: A :class:`planner.cspace.cache.CspaceCache`, or None.
        coordination: ``"paper"``, ``"schedule"``, ``"prioritised"`` or
            ``"auto"``; None: the
            scenario's ``[planner] coordination`` (see
            :class:`planner.world.scenario.PlannerOptions`).

    Returns:
        The result; ``status`` is ``"failed"`` (with ``failure``) when phase 2
        could not coordinate the arms. Whatever was found is kept.

    Raises:
        ScenarioError: Invalid input (see :func:`prepare_cell`), or an arm
            with no collision-free path even alone (phase 1).
    """
    if algorithm not in ALGORITHMS:
        raise PlannerError(f"unknown algorithm {algorithm!r}; valid: {', '.join(ALGORITHMS)}")
    method = scenario.planner.coordination if coordination is None else coordination
    if method not in COORDINATION_METHODS:
        raise PlannerError(f"unknown coordination {method!r}; valid: "
                           f"{', '.join(COORDINATION_METHODS)}")
    if cell is None:
        cell = prepare_cell(scenario, progress=progress, cache=cache)
    elif not _same_cell(cell.scenario, scenario):
        raise PlannerError(
            "the prepared cell belongs to another scenario (grid, arms, obstacles or "
            "clearance differ); prepare_cell(scenario) again"
        )
    try:
        return _coordinate(scenario, algorithm, cell, method, progress, log)
    finally:  # a lazy Cspace from the disk cache keeps what this plan evaluated, even
        for arm in cell.arms:  # when the plan raises (an arm with no path alone)
            persist = getattr(arm.cspace, "persist", None)
            if persist is not None:
                persist()


def _coordinate(scn: Scenario, algorithm: str, cell: Cell, method: str,
                progress: ProgressFn | None,
                log: Callable[[str], None] | None) -> PlanResult:
    """:func:`plan` on a prepared cell: phase 1, then the coordination method."""
    t0 = time.perf_counter()
    planners, phase1 = _phase1(scn, cell, algorithm)
    t1 = time.perf_counter()
    if method == "auto":
        used, timed, paths, episodes, planners, failure, phase1 = _auto(
            scn, cell, algorithm, planners, phase1, progress, log)
    elif method == "paper":
        used, timed = "paper", None
        paths, episodes, failure = _phase2(scn, cell, planners, phase1, progress, log,
                                           scn.planner.max_episodes)
        if failure is None:
            timed = lockstep_dependencies(scn, cell, paths)
    elif method == "schedule":
        used = "schedule"
        timed, paths, episodes, failure = schedule_method(scn, cell, planners, phase1,
                                                          progress, log)
    else:
        used = "prioritised"
        timed, paths, episodes, failure = prioritised_method(scn, cell, planners, phase1,
                                                             progress, log)
    t2 = time.perf_counter()
    final = list(timed.paths) if timed is not None else paths
    arms = tuple(
        _arm_plan(arm, planner, path, alone)
        for arm, planner, path, alone in zip(cell.arms, planners, final, phase1, strict=True)
    )
    timing = dict(cell.timing)
    timing.update({"phase1_s": t1 - t0, "phase2_s": t2 - t1})
    return PlanResult(
        scenario=scn, algorithm=ALGORITHMS[algorithm],
        status="coordinated" if failure is None else "failed",
        arms=arms, episodes=episodes, failure=failure, timing=timing,
        clearance=scn.planner.clearance, coordination=used,
        makespan_ticks=timed.makespan_ticks if timed else max(len(p.q) for p in final) - 1,
        dependencies=timed.dependencies if timed else (),
        nominal_satisfies_dependencies=timed.nominal_satisfies_dependencies if timed else False,
        delay_robust=timed.delay_robust if timed else False,
    )


def _auto(scn: Scenario, cell: Cell, algorithm: str, planners: list, phase1: list[ArmPath],
          progress: ProgressFn | None, log: Callable[[str], None] | None) -> tuple:
    """``coordination = "auto"``: the first delay-robust plan of paper, schedule, prioritised.

    The paper's method runs with at most :data:`AUTO_PAPER_EPISODES` episodes (a
    lockstep that cuts a section's box is retimed to its dependencies' schedule);
    each later method starts again from the phase-1 paths (from copies of the
    phase-1 searches, which go on exactly as new ones would; new searches for
    lazy Cspaces, whose edges the methods certify meanwhile). A plan that is safe
    only on its nominal timing (no deadlock-free dependencies) is kept as the
    fallback, the first such one, when no later method gives a delay-robust plan.

    Returns:
        ``(method, timed, paths, episodes, planners, failure, phase1)``.
    """
    fallback = None
    cap = min(scn.planner.max_episodes, AUTO_PAPER_EPISODES)
    # each later method starts from phase 1 again: from a copy of its searches, the same
    # as searching again (not for lazy Cspaces, whose edges the methods certify meanwhile)
    fresh = None if any(getattr(a.cspace, "lazy", False) for a in cell.arms) else (
        [rp.clone() for rp in planners], phase1)
    paths, episodes, failure = _phase2(scn, cell, planners, phase1, progress, log, cap)
    if failure is None:
        timed = lockstep_dependencies(scn, cell, paths, retime=True)
        if timed.delay_robust:
            return "paper", timed, paths, episodes, planners, None, phase1
        fallback = ("paper", timed, paths, episodes, planners, None, phase1)
        why = "the paper's lockstep has no delay-robust dependencies"
    else:
        why = f"the paper's method failed ({failure.reason})"
    for name, method in (("schedule", schedule_method), ("prioritised", prioritised_method)):
        if log is not None:
            log(f"auto: {why}; {name} instead")
        if fresh is None:  # from the phase-1 paths again
            planners, phase1 = _phase1(scn, cell, algorithm)
        else:
            planners, phase1 = [rp.clone() for rp in fresh[0]], fresh[1]
        timed, paths, episodes, failure = method(scn, cell, planners, phase1, progress, log)
        if failure is None and timed.delay_robust:
            return name, timed, paths, episodes, planners, None, phase1
        if failure is None:
            fallback = fallback or (name, timed, paths, episodes, planners, None, phase1)
            why = f"the {name} plan is not delay-robust"
        else:
            why = f"{name} failed ({failure.reason})"
    if fallback is not None:
        return fallback
    return "prioritised", timed, paths, episodes, planners, failure, phase1


def _phase1(scn: Scenario, cell: Cell,
            algorithm: str) -> tuple[list[_Replanner], list[ArmPath]]:
    """Phase 1: each arm alone, static obstacles only (the uncoordinated paths)."""
    planners, paths = [], []
    for i, arm in enumerate(cell.arms):
        rp = _Replanner(arm.cspace, arm.start_node, arm.goal_node, algorithm)
        try:
            res = rp.search()
        except NoPathFound as exc:
            raise _err(scn, f"robot[{i}].goal",
                       f"no collision-free path for {arm.spec.name!r} from its start to its "
                       "goal even without the other arms") from exc
        paths.append(arm_path(arm, cell.obstacles, res.path))
        rp.phase1_expanded = res.expanded
        rp.expanded_total = 0
        planners.append(rp)
    return planners, paths


def _phase2(
    scn: Scenario, cell: Cell, planners: list[_Replanner], phase1: list[ArmPath],
    progress: ProgressFn | None, log: Callable[[str], None] | None, max_episodes: int,
) -> tuple[list[ArmPath], int, CoordinationFailure | None]:
    """Phase 2: lockstep replay; remove colliding configurations and replan until clear.

    The episode options (``max_episodes``) are those of ``scn``, which may
    differ from those the cell was prepared with.

    Returns:
        The last paths, the number of episodes, and why it failed (None when
        the paths are coordinated).
    """
    names = [a.spec.name for a in cell.arms]
    paths = list(phase1)
    episodes = 0
    protected = [{a.start_node, a.goal_node} for a in cell.arms]
    memo: dict = {}  # what the collision checks learnt of the paths that stay
    while True:
        col = first_collision(cell.bodies, paths, scn.planner.clearance,
                              max_depth=scn.planner.max_depth, memo=memo)
        if col is None:
            return paths, episodes, None
        links = tuple(  # consecutive entries are the two bodies of one colliding pair
            link for a, ka, b, kb in col.links
            for link in ((names[a], cell.arms[a].bodies.names[ka]),
                         (names[b], cell.arms[b].bodies.names[kb]))
        )
        involved = tuple(sorted({names[a] for p in col.pairs for a in p}))
        if episodes >= max_episodes:
            return paths, episodes, CoordinationFailure(
                "max_episodes", involved, col.step, links,
                f"still colliding after {episodes} replanning episodes (max_episodes) at step "
                f"{col.step}",
            )
        to_block = _nodes_to_block(col, paths, protected)
        if not to_block:
            return paths, episodes, CoordinationFailure(
                "deadlock", involved, col.step, links,
                f"arms {', '.join(involved)} collide "
                + (f"moving from step {col.step - 1} to step {col.step}" if col.moving
                   else f"at step {col.step}")
                + " where every configuration involved is a start or goal, which is never "
                f"removed ({_describe_configurations(col, paths, names)}; links "
                f"{', '.join(f'{r}:{c}' for r, c in links)})",
            )
        episodes += 1
        if log is not None:
            log(f"episode {episodes}: collision at step {col.step} between "
                + ", ".join(f"{names[a]}-{names[b]}" for a, b in col.pairs)
                + "; removing " + ", ".join(f"{names[i]}{list(nd)}" for i, nd in to_block.items()))
        if progress is not None:
            progress("replanning", episodes, max_episodes)
        for arm, node in sorted(to_block.items()):
            planners[arm].block(node)
            planners[arm].episodes += 1
            try:
                res = planners[arm].search()
            except NoPathFound:
                return paths, episodes, CoordinationFailure(
                    "no_path", (names[arm],), col.step, links,
                    f"{names[arm]} has no path left after removing the configurations where it "
                    f"collides with the other arms (episode {episodes}, step {col.step})",
                )
            paths[arm] = arm_path(cell.arms[arm], cell.obstacles, res.path)


def _arm_plan(arm: CellArm, rp: _Replanner, path: ArmPath, alone: ArmPath) -> ArmPlan:
    """One arm's share of the result, with its Table II metrics."""
    metrics = {
        "replanning_episodes": rp.episodes,
        "ticks_waited": path.ticks_waited,
        "cspace_nodes": len(arm.cspace),
        "cspace_nodes_final": len(arm.cspace) - len(rp.blocked),
        "removed_nodes": len(rp.blocked),
        "nodes_searched_last": rp.expanded_last if rp.episodes else None,
        "nodes_searched_total": rp.expanded_total,
        "nodes_searched_phase1": rp.phase1_expanded,
        "coordinated_length_mm": path.length * 1e3,
        "uncoordinated_length_mm": alone.length * 1e3,
        "deviation_mm": (path.length - alone.length) * 1e3,
    }
    robot = arm.robot
    return ArmPlan(
        name=arm.spec.name, spec=arm.spec, robot=robot,
        start=robot.ee_position(arm.start_q), goal=robot.ee_position(arm.goal_q),
        path=path, uncoordinated=alone, metrics=metrics,
    )


def _same_cell(a: Scenario, b: Scenario) -> bool:
    """Whether two scenarios describe the same Cspaces (only episode options may differ)."""
    pa, pb = a.planner, b.planner
    return (a.grid == b.grid and a.robots == b.robots and a.obstacles == b.obstacles
            and a.base_dir == b.base_dir
            and pa.clearance == pb.clearance
            and pa.singularity_threshold == pb.singularity_threshold
            and pa.singularity_ratio == pb.singularity_ratio
            and pa.max_joint_step_deg == pb.max_joint_step_deg and pa.max_depth == pb.max_depth
            and pa.cspace == pb.cspace)


def _step_node(path: ArmPath, t: int) -> Node | None:
    return path.nodes[lockstep_step(len(path.nodes), t)]


def _collision_steps(col: Collision) -> tuple[int, ...]:
    """The lockstep steps whose configurations take part in a collision."""
    return (col.step, col.step - 1) if col.moving else (col.step,)


def _nodes_to_block(col: Collision, paths: list[ArmPath],
                    protected: list[set[Node]]) -> dict[int, Node]:
    """Per arm, the node to remove for a collision (starts and goals never are).

    The nodes at the colliding step come first (the paper's rule). When the
    collision lies in the motion into that step and every node there is a start
    or goal, the nodes the arms move from (step - 1) are removed instead: they
    take part in the same motion.
    """
    for t in _collision_steps(col):
        to_block: dict[int, Node] = {}
        for a, b in col.pairs:
            for arm in (a, b):
                node = _step_node(paths[arm], t)
                if node is not None and node not in protected[arm]:
                    to_block[arm] = node
        if to_block:
            return to_block
    return {}


def _describe_configurations(col: Collision, paths: list[ArmPath], names: list[str]) -> str:
    """Each involved arm's configurations at the colliding steps, with what they are."""
    parts = []
    arms = sorted({a for p in col.pairs for a in p})
    for arm in arms:
        path = paths[arm]
        last = len(path.nodes) - 1
        for t in sorted(_collision_steps(col)):
            k = lockstep_step(len(path.nodes), t)
            role = "start" if k == 0 else "goal" if k == last else "via"
            node = path.nodes[k]
            where = "off grid" if node is None else f"node {list(node)}"
            parts.append(f"{names[arm]} step {t}: {role} ({where})")
    return ", ".join(parts)
