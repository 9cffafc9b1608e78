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

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planner.cspace.build import ArmCspace, CspaceOptions, build_cspace, check_motions, node_margins
from planner.errors import NoPathFound, PlannerError, ScenarioError
from planner.results import ArmPath, ArmPlan, CoordinationFailure, PlanResult
from planner.search import LPAStar, SearchResult, astar
from planner.world import ArmBodies, Obstacles, arm_bodies, as_bodies, bodies_distances
from planner.world.motion import certify_motions
from planner.world.scenario import Scenario
from robots import Robot, RobotError, load_robot, pose_from_xyz_rpy

__all__ = [
    "ALGORITHMS",
    "ArmPath",
    "ArmPlan",
    "Cell",
    "CoordinationFailure",
    "PlanResult",
    "plan",
    "prepare_cell",
]

#: Accepted ``algorithm`` values and their names in result files.
ALGORITHMS = {"lpa": "lpa*", "astar": "a*"}

Node = tuple[int, int, int]

#: Configurations closer than this [rad] are the same step (IK reproduces a
#: configuration to ~1e-9 rad).
_SAME_Q = 1e-6


@dataclass
class Cell:
    """The prepared cell: arms at their bases, Cspaces and end configurations."""

    scenario: Scenario
    robots: list[Robot]
    bodies: list[ArmBodies]
    obstacles: Obstacles
    cspaces: list[ArmCspace]
    start_q: list[np.ndarray]
    goal_q: list[np.ndarray]
    start_node: list[Node]
    goal_node: list[Node]
    timing: dict[str, float]


ProgressFn = Callable[[str, int, int], None]


def _err(scn: Scenario, fld: str, msg: str) -> ScenarioError:
    return ScenarioError(scn.source, fld, msg)


def prepare_cell(
    scenario: Scenario,
    *,
    progress: ProgressFn | None = None,
    cache: object | None = None,
) -> Cell:
    """Load the arms, check the tasks and build every arm's Cspace.

    Raises:
        ScenarioError: Naming the file and field of whatever is invalid:
            unknown arm, start or goal unreachable or in collision, goal
            outside the grid, an obstacle overlapping a base, arms
            overlapping at the start or goal.
    """
    scn = scenario
    popts = scn.planner
    clearance = popts.clearance
    t0 = time.perf_counter()
    obstacles = Obstacles([o.shape for o in scn.obstacles])
    robots: list[Robot] = []
    for i, spec in enumerate(scn.robots):
        fld = f"robot[{i}]"
        try:
            robots.append(
                load_robot(spec.arm, base=pose_from_xyz_rpy(spec.base_xyz, spec.base_rpy),
                           ee_frame=spec.ee_frame, relative_to=scn.base_dir)
            )
        except RobotError as exc:
            frame_err = "frame" in type(exc).__name__.lower()
            field_name = f"{fld}.ee_frame" if frame_err else f"{fld}.arm"
            raise _err(scn, field_name, str(exc)) from exc
        robot = robots[-1]
        for name, q in (("start_q_deg", spec.start_q), ("goal_q_deg", spec.goal_q),
                        ("seed_q_deg", spec.seed_q)):
            if q is None:
                continue
            if len(q) != robot.nq:
                raise _err(scn, f"{fld}.{name}", f"needs {robot.nq} joint values, got {len(q)}")
            qa = np.asarray(q)
            bad = np.flatnonzero((qa < robot.lower - 1e-12) | (qa > robot.upper + 1e-12))
            if bad.size:
                j = bad[0]
                raise _err(
                    scn, f"{fld}.{name}",
                    f"{robot.joint_names[j]} = {math.degrees(qa[j]):.3f} deg is outside its "
                    f"limits [{math.degrees(robot.lower[j]):.1f}, "
                    f"{math.degrees(robot.upper[j]):.1f}]"
                    " deg",
                )
    # the collision bodies (capsules may be fitted to meshes here)
    bodies = []
    for i, (robot, spec) in enumerate(zip(robots, scn.robots, strict=True)):
        try:
            bodies.append(arm_bodies(robot, spec.collision))
        except RobotError as exc:
            raise _err(scn, f"robot[{i}].arm", str(exc)) from exc
    # obstacles overlapping a base (bodies on the root, which never move)
    for i, (robot, body) in enumerate(zip(robots, bodies, strict=True)):
        if not body.fixed.any():
            continue
        for j, obs in enumerate(scn.obstacles):
            d = body.obstacle_distances(robot.neutral(), Obstacles([obs.shape]))[0]
            if d[body.fixed].min() < clearance:
                raise _err(scn, f"obstacle[{j}]",
                           f"{obs.name!r} overlaps the base of {scn.robots[i].name!r}")
    # start configurations
    start_q: list[np.ndarray] = []
    rotations: list[np.ndarray | None] = []
    for i, (spec, robot) in enumerate(zip(scn.robots, robots, strict=True)):
        fld = f"robot[{i}]"
        rot = None
        if spec.orientation_rpy is not None:
            rot = pose_from_xyz_rpy((0, 0, 0), spec.orientation_rpy)[:3, :3]
        if spec.start_q is not None:
            q0 = np.asarray(spec.start_q, dtype=float)
        elif spec.start is None:  # the scenario loader demands one of the two
            raise _err(scn, f"{fld}.start", "missing (give start or start_q_deg)")
        else:
            if not scn.grid.inside(spec.start):
                raise _err(scn, f"{fld}.start", f"{list(spec.start)} is outside the grid "
                           f"[{list(scn.grid.lower)}, {list(scn.grid.upper)}]")
            seed = robot.neutral() if spec.seed_q is None else np.asarray(spec.seed_q)
            res = robot.ik(spec.start, rotation=rot, seed=seed)
            if not res.success:
                raise _err(scn, f"{fld}.start",
                           f"{list(spec.start)} is unreachable for {spec.arm!r} at this base"
                           f" (IK residual {res.position_error * 1e3:.1f} mm"
                           + (", with the given orientation_rpy" if rot is not None else "")
                           + ")")
            q0 = res.q
        if spec.orientation == "fixed" and rot is None:
            rot = robot.ee_pose(q0)[:3, :3]
        start_q.append(q0)
        rotations.append(rot if spec.orientation == "fixed" else None)
        m = node_margins(bodies[i], q0, obstacles, clearance)[0]
        if m.min() < 0:
            raise _err(scn, f"{fld}.start", _collision_text(bodies[i], m))
    _check_arms_apart(scn, bodies, start_q, clearance, "start")
    t1 = time.perf_counter()
    # Cspaces
    cspaces: list[ArmCspace] = []
    for i, (spec, robot) in enumerate(zip(scn.robots, robots, strict=True)):
        opts = CspaceOptions(
            clearance=clearance,
            singularity_threshold=popts.singularity_threshold,
            singularity_ratio=popts.singularity_ratio,
            max_joint_step=math.radians(popts.max_joint_step_deg),
            orientation=spec.orientation,
            max_depth=popts.max_depth,
            collision=spec.collision,
        )

        def layer_progress(done: int, total: int, _name: str = spec.name) -> None:
            if progress is not None:
                progress(f"Cspace {_name}", done, total)

        if cache is not None:
            cs = cache.get_or_build(robot, scn.grid, obstacles, start_q[i], opts,
                                    rotations[i], layer_progress)
        else:
            cs = build_cspace(robot, scn.grid, obstacles, start_q[i], options=opts,
                              rotation=rotations[i], progress=layer_progress)
        cspaces.append(cs)
    t2 = time.perf_counter()
    # start / goal nodes and connectors
    goal_q: list[np.ndarray] = []
    start_node: list[Node] = []
    goal_node: list[Node] = []
    for i, (spec, robot, cs) in enumerate(zip(scn.robots, robots, cspaces, strict=True)):
        fld = f"robot[{i}]"
        if spec.goal_q is not None:
            qg = np.asarray(spec.goal_q, dtype=float)
            gpos = robot.ee_position(qg)
        elif spec.goal is None:  # the scenario loader demands one of the two
            raise _err(scn, f"{fld}.goal", "missing (give goal or goal_q_deg)")
        else:
            gpos = np.asarray(spec.goal, dtype=float)
        if not scn.grid.inside(gpos):
            raise _err(scn, f"{fld}.goal", f"{np.round(gpos, 6).tolist()} is outside the grid "
                       f"[{list(scn.grid.lower)}, {list(scn.grid.upper)}]")
        sn = _connect(scn, f"{fld}.start", bodies[i], cs, obstacles, start_q[i], None, "start")
        if spec.goal_q is None:
            # IK at the goal, seeded by the nearest Cspace node there
            near = [tuple(int(v) for v in n) for n in scn.grid.near(gpos)]
            seeds = [cs.config(n) for n in near if n in cs]
            if not seeds:
                raise _err(scn, f"{fld}.goal", "unreachable: no grid node near the goal is in "
                           f"the arm's Cspace ({cs.why_not(near[0]) if near else 'off grid'})")
            res = robot.ik(gpos, rotation=cs.rotation, seed=seeds[0])
            if not res.success:
                raise _err(scn, f"{fld}.goal", f"{list(spec.goal)} is unreachable with the fixed "
                           "end-effector orientation (IK residual "
                           f"{res.position_error * 1e3:.2f} mm)")
            qg = res.q
        m = node_margins(bodies[i], qg, obstacles, clearance)[0]
        if m.min() < 0:
            raise _err(scn, f"{fld}.goal", _collision_text(bodies[i], m))
        gn = _connect(scn, f"{fld}.goal", bodies[i], cs, obstacles, qg, gpos, "goal")
        goal_q.append(qg)
        start_node.append(sn)
        goal_node.append(gn)
    _check_arms_apart(scn, bodies, goal_q, clearance, "goal")
    t3 = time.perf_counter()
    return Cell(scn, robots, bodies, obstacles, cspaces, start_q, goal_q, start_node, goal_node,
                {"setup_s": (t1 - t0) + (t3 - t2), "cspace_s": t2 - t1})


def _connect(scn: Scenario, fld: str, bodies: ArmBodies, cs: ArmCspace, obstacles: Obstacles,
             q: np.ndarray, pos: np.ndarray | None, end: str) -> Node:
    """The nearest Cspace node that a short certified connector joins to ``q``."""
    pos = bodies.robot.ee_position(q) if pos is None else pos
    near = [tuple(int(v) for v in n) for n in scn.grid.near(pos)]
    reasons = []
    for n in near:
        if n not in cs:
            reasons.append(f"{list(n)}: {cs.why_not(n)}")
            continue
        qn = cs.config(n)
        a, b = (q, qn) if end == "start" else (qn, q)
        if np.max(np.abs(b - a)) > cs.options.max_joint_step:
            reasons.append(f"{list(n)}: joint change too large (another IK branch)")
            continue
        if not check_motions(bodies, a, b, obstacles, cs.options.clearance,
                             max_depth=cs.options.max_depth)[0]:
            reasons.append(f"{list(n)}: the connecting motion collides")
            continue
        return n
    raise _err(scn, fld, f"the {end} cannot be joined to any nearby grid node of the arm's "
               f"Cspace ({'; '.join(reasons[:4]) or 'no grid node near it'}); move it or change "
               "grid.resolution / grid.lower")


def _collision_text(bodies: ArmBodies, margins: np.ndarray) -> str:
    k = len(bodies)
    j = int(np.argmin(margins))
    if j < k:
        return (f"in collision: body {bodies.names[j]!r} is within the clearance of an "
                f"obstacle (margin {margins[j] * 1e3:.1f} mm)")
    a, b = bodies.self_pairs[j - k]
    return (f"in self-collision: bodies {bodies.names[a]!r} and "
            f"{bodies.names[b]!r} (margin {margins[j] * 1e3:.1f} mm)")


def _check_arms_apart(scn: Scenario, bodies: list[ArmBodies], qs: list[np.ndarray],
                      clearance: float, end: str) -> None:
    for a in range(len(bodies)):
        for b in range(a + 1, len(bodies)):
            d = bodies_distances(bodies[a], qs[a][None], bodies[b], qs[b][None])
            if d.min() < clearance:
                raise _err(scn, f"robot[{b}].{end}",
                           f"arms {scn.robots[a].name!r} and {scn.robots[b].name!r} overlap at "
                           f"their {end} configurations (distance {d.min() * 1e3:.1f} mm < "
                           f"clearance {clearance * 1e3:.1f} mm)")


# -- paths -------------------------------------------------------------------------------
def _arm_path(cell: Cell, i: int, nodes: tuple[Node, ...]) -> ArmPath:
    cs = cell.cspaces[i]
    robot = cell.robots[i]
    qs = [cell.start_q[i]]
    steps: list[Node | None] = [None]
    for n in nodes:
        qs.append(cs.config(n))
        steps.append(n)
    qs.append(cell.goal_q[i])
    steps.append(None)
    q = np.array(qs)
    # drop connectors of zero length (start/goal on a node: IK reproduces the
    # configuration to ~1e-9 rad). The exact start/goal configuration is kept,
    # so the motion from it to the next node replaces a certified one: it is
    # certified too, and the connector stays when it is not.
    opts = cs.options

    def joins(a: np.ndarray, b: np.ndarray) -> bool:
        return bool(check_motions(cell.bodies[i], a, b, cell.obstacles, opts.clearance,
                                  max_depth=opts.max_depth)[0])

    keep = np.ones(len(q), dtype=bool)
    if np.max(np.abs(q[1] - q[0])) < _SAME_Q and (len(q) < 3 or joins(q[0], q[2])):
        keep[1] = False  # the start node coincides with the start: keep step 0 only
        steps[0] = steps[1]
    if (np.max(np.abs(q[-1] - q[-2])) < _SAME_Q and keep[-2]
            and (len(q) < 3 or joins(q[-3], q[-1]))):
        keep[-2] = False
        steps[-1] = steps[-2]
    q = q[keep]
    steps = [s for s, k in zip(steps, keep, strict=True) if k]
    _, pos = robot.chain.frame_poses(q, robot.ee_joint, robot.ee_placement)
    length = float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1)))
    q.setflags(write=False)
    return ArmPath(q, tuple(steps), length)


@dataclass(frozen=True)
class _Collision:
    """The first lockstep collision.

    ``moving`` is True when no colliding pair is closer than the clearance at
    step ``step`` itself, only during the motion from ``step - 1`` into it: the
    configurations involved are then those of both steps.
    """

    step: int
    pairs: tuple[tuple[int, int], ...]  # arm pairs colliding at that step
    links: tuple[tuple[int, int, int, int], ...]  # (arm a, capsule a, arm b, capsule b)
    moving: bool = False


def _lockstep(paths: list[ArmPath]) -> tuple[int, list[np.ndarray]]:
    t_max = max(len(p.q) for p in paths)
    qs = []
    for p in paths:
        idx = np.minimum(np.arange(t_max), len(p.q) - 1)
        qs.append(p.q[idx])
    return t_max, qs


def first_collision(
    bodies: list[ArmBodies] | list[Robot], paths: list[ArmPath], clearance: float, *,
    max_depth: int = 10,
) -> _Collision | None:
    """The first lockstep step at which two arms come closer than the clearance.

    A collision strictly between steps t-1 and t (found by the certified
    motion check of :mod:`planner.world.motion`) is reported at step t. Arms given
    as :class:`robots.Robot` are checked with their capsules.
    """
    bodies = [as_bodies(b) for b in bodies]
    t_max, qs = _lockstep(paths)
    best: int | None = None
    found: list[tuple[int, int]] = []
    for a in range(len(bodies)):
        for b in range(a + 1, len(bodies)):
            first = _first_pair_collision(bodies[a], qs[a], bodies[b], qs[b], clearance,
                                          max_depth)
            if first is not None:
                found.append((a, b, first))
                best = first if best is None else min(best, first)
    if best is None:
        return None
    pairs = []
    links = []
    at_step = False
    for a, b, first in found:
        if first != best:
            continue
        pairs.append((a, b))
        m = bodies_distances(bodies[a], qs[a][best][None], bodies[b], qs[b][best][None])[0]
        at_step |= bool(m.min() < clearance)
        kb = len(bodies[b])
        k = int(np.argmin(m))
        links.append((a, k // kb, b, k % kb))
    return _Collision(best, tuple(pairs), tuple(links), moving=not at_step)


def _first_pair_collision(ba: ArmBodies, qa: np.ndarray, bb: ArmBodies, qb: np.ndarray,
                          clearance: float, max_depth: int) -> int | None:
    """First lockstep step (or transition into it) where two arms collide, or None."""
    t_max = qa.shape[0]
    m = bodies_distances(ba, qa, bb, qb) - clearance  # (T, Ba*Bb)
    bad_step = np.flatnonzero(m.min(axis=1) < 0)
    first = int(bad_step[0]) if bad_step.size else t_max
    if first > 1:  # transitions t-1 -> t before the first colliding step
        t_idx = np.arange(1, first)
        q0a, q1a, q0b, q1b = qa[t_idx - 1], qa[t_idx], qb[t_idx - 1], qb[t_idx]
        # the transitions are consecutive lockstep rows: axis distances once per row
        rho_a = ba.robot.axis_distances(qa[:first])
        rho_b = bb.robot.axis_distances(qb[:first])
        la = ba.joint_levers(q0a, q1a, rho_a[:-1], rho_a[1:]).sum(axis=1)
        lb = bb.joint_levers(q0b, q1b, rho_b[:-1], rho_b[1:]).sum(axis=1)
        rate = (la[:, :, None] + lb[:, None, :]).reshape(la.shape[0], -1)

        def margins(idx: np.ndarray, s: np.ndarray) -> np.ndarray:
            xa = q0a[idx] + s[:, None] * (q1a - q0a)[idx]
            xb = q0b[idx] + s[:, None] * (q1b - q0b)[idx]
            return bodies_distances(ba, xa, bb, xb) - clearance

        chk = certify_motions(m[t_idx - 1], m[t_idx], rate, margins, max_depth=max_depth)
        bad_move = np.flatnonzero(~chk.free)
        if bad_move.size:
            first = min(first, int(t_idx[bad_move[0]]))
    return first if first < t_max else None


# -- planning ------------------------------------------------------------------------------
class _Replanner:
    """Per-arm search state across episodes (LPA* kept, or A* from scratch)."""

    def __init__(self, cs: ArmCspace, start: Node, goal: Node, algorithm: str) -> None:
        self.cs, self.start, self.goal, self.algorithm = cs, start, goal, algorithm
        self.blocked: set[Node] = set()
        self.lpa = LPAStar(cs, start, goal) if algorithm == "lpa" else None
        self.expanded_total = 0
        self.expanded_last = 0
        self.episodes = 0  # replanning episodes (phase-2 searches)

    def search(self) -> SearchResult:
        if self.lpa is not None:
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


def plan(
    scenario: Scenario,
    algorithm: str = "lpa",
    *,
    cell: Cell | None = None,
    progress: ProgressFn | None = None,
    log: Callable[[str], None] | None = None,
    cache: object | None = None,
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

    Returns:
        The result; ``status`` is ``"failed"`` (with ``failure``) when phase 2
        could not coordinate the arms. Whatever was found is kept.

    Raises:
        ScenarioError: Invalid input (see :func:`prepare_cell`), or an arm
            with no collision-free path even alone (phase 1).
    """
    if algorithm not in ALGORITHMS:
        raise PlannerError(f"unknown algorithm {algorithm!r}; valid: {', '.join(ALGORITHMS)}")
    if cell is None:
        cell = prepare_cell(scenario, progress=progress, cache=cache)
    elif not _same_cell(cell.scenario, scenario):
        raise PlannerError(
            "the prepared cell belongs to another scenario (grid, arms, obstacles or "
            "clearance differ); prepare_cell(scenario) again"
        )
    scn = scenario
    n = len(cell.robots)
    clearance = scn.planner.clearance
    t0 = time.perf_counter()
    # phase 1
    phase1: list[ArmPath] = []
    phase1_expanded: list[int] = []
    planners = []
    for i in range(n):
        rp = _Replanner(cell.cspaces[i], cell.start_node[i], cell.goal_node[i], algorithm)
        try:
            res = rp.search()
        except NoPathFound as exc:
            raise _err(scn, f"robot[{i}].goal",
                       f"no collision-free path for {scn.robots[i].name!r} from its start to its "
                       "goal even without the other arms") from exc
        phase1.append(_arm_path(cell, i, res.path))
        phase1_expanded.append(res.expanded)
        rp.expanded_total = 0
        planners.append(rp)
    t1 = time.perf_counter()
    # phase 2
    paths = list(phase1)
    episodes = 0
    failure: CoordinationFailure | None = None
    protected = [
        {cell.start_node[i], cell.goal_node[i]} for i in range(n)
    ]
    while True:
        col = first_collision(cell.bodies, paths, clearance, max_depth=scn.planner.max_depth)
        if col is None:
            break
        names = [scn.robots[i].name for i in range(n)]
        links = tuple(  # consecutive entries are the two bodies of one colliding pair
            link for a, ka, b, kb in col.links
            for link in ((names[a], cell.bodies[a].names[ka]),
                         (names[b], cell.bodies[b].names[kb]))
        )
        if episodes >= scn.planner.max_episodes:
            failure = CoordinationFailure(
                "max_episodes", tuple(sorted({names[a] for p in col.pairs for a in p})),
                col.step, links,
                f"still colliding after {episodes} replanning episodes (max_episodes) at step "
                f"{col.step}",
            )
            break
        to_block = _nodes_to_block(col, paths, protected)
        if not to_block:
            involved = tuple(sorted({names[a] for p in col.pairs for a in p}))
            failure = CoordinationFailure(
                "deadlock", involved, col.step, links,
                f"arms {', '.join(involved)} collide "
                + (f"moving from step {col.step - 1} to step {col.step}" if col.moving
                   else f"at step {col.step}")
                + " where every configuration involved is a start or goal, which is never "
                f"removed ({_describe_configurations(col, paths, names)}; links "
                f"{', '.join(f'{r}:{c}' for r, c in links)})",
            )
            break
        episodes += 1
        if log is not None:
            log(f"episode {episodes}: collision at step {col.step} between "
                + ", ".join(f"{names[a]}-{names[b]}" for a, b in col.pairs)
                + "; removing " + ", ".join(f"{names[i]}{list(nd)}" for i, nd in to_block.items()))
        if progress is not None:
            progress("replanning", episodes, scn.planner.max_episodes)
        dead = None
        for arm, node in sorted(to_block.items()):
            planners[arm].block(node)
            planners[arm].episodes += 1
            try:
                res = planners[arm].search()
            except NoPathFound:
                dead = arm
                break
            paths[arm] = _arm_path(cell, arm, res.path)
        if dead is not None:
            failure = CoordinationFailure(
                "no_path", (names[dead],), col.step, links,
                f"{names[dead]} has no path left after removing the configurations where it "
                f"collides with the other arms (episode {episodes}, step {col.step})",
            )
            break
    t2 = time.perf_counter()
    arms = []
    for i in range(n):
        rp = planners[i]
        metrics = {
            "replanning_episodes": rp.episodes,
            "cspace_nodes": len(cell.cspaces[i]),
            "cspace_nodes_final": len(cell.cspaces[i]) - len(rp.blocked),
            "removed_nodes": len(rp.blocked),
            "nodes_searched_last": rp.expanded_last if rp.episodes else None,
            "nodes_searched_total": rp.expanded_total,
            "nodes_searched_phase1": phase1_expanded[i],
            "coordinated_length_mm": paths[i].length * 1e3,
            "uncoordinated_length_mm": phase1[i].length * 1e3,
            "deviation_mm": (paths[i].length - phase1[i].length) * 1e3,
        }
        robot = cell.robots[i]
        arms.append(ArmPlan(
            name=scn.robots[i].name, spec=scn.robots[i], robot=robot,
            start=robot.ee_position(cell.start_q[i]), goal=robot.ee_position(cell.goal_q[i]),
            path=paths[i], uncoordinated=phase1[i], metrics=metrics,
        ))
    timing = dict(cell.timing)
    timing.update({"phase1_s": t1 - t0, "phase2_s": t2 - t1})
    return PlanResult(
        scenario=scn, algorithm=ALGORITHMS[algorithm],
        status="coordinated" if failure is None else "failed",
        arms=tuple(arms), episodes=episodes, failure=failure, timing=timing,
        clearance=clearance,
    )


def _same_cell(a: Scenario, b: Scenario) -> bool:
    """Whether two scenarios describe the same Cspaces (only episode options may differ)."""
    pa, pb = a.planner, b.planner
    return (a.grid == b.grid and a.robots == b.robots and a.obstacles == b.obstacles
            and a.base_dir == b.base_dir
            and pa.clearance == pb.clearance
            and pa.singularity_threshold == pb.singularity_threshold
            and pa.singularity_ratio == pb.singularity_ratio
            and pa.max_joint_step_deg == pb.max_joint_step_deg and pa.max_depth == pb.max_depth)


def _step_node(path: ArmPath, t: int) -> Node | None:
    return path.nodes[min(t, len(path.nodes) - 1)]


def _collision_steps(col: _Collision) -> tuple[int, ...]:
    """The lockstep steps whose configurations take part in a collision."""
    return (col.step, col.step - 1) if col.moving else (col.step,)


def _nodes_to_block(col: _Collision, paths: list[ArmPath],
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


def _describe_configurations(col: _Collision, paths: list[ArmPath], names: list[str]) -> str:
    """Each involved arm's configurations at the colliding steps, with what they are."""
    parts = []
    arms = sorted({a for p in col.pairs for a in p})
    for arm in arms:
        path = paths[arm]
        last = len(path.nodes) - 1
        for t in sorted(_collision_steps(col)):
            k = min(t, last)
            role = "start" if k == 0 else "goal" if k == last else "via"
            node = path.nodes[k]
            where = "off grid" if node is None else f"node {list(node)}"
            parts.append(f"{names[arm]} step {t}: {role} ({where})")
    return ", ".join(parts)
