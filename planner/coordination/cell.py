"""Preparing a cell: the arms at their bases, their tasks checked, their Cspaces built.

:func:`prepare_cell` runs five stages, each a function of its own:

1. :func:`_load_arms`: load every arm at its base and check its joint-space
   start, goal and seed against the arm's joints and limits;
2. :func:`_collision_bodies`: the arms' collision bodies, and no obstacle
   overlapping a base;
3. :func:`_start_configurations`: the start configurations (given, or by IK),
   collision-free and apart from each other; then :func:`_check_goals`: every
   goal inside the grid and reachable (and, given as joints, collision-free
   and apart), all before the first Cspace is built;
4. :func:`_build_cspaces`: one Cspace per arm (from the disk cache when one
   is given);
5. :func:`_connect_ends`: the goal configurations, and the grid nodes that
   short certified connectors join to each start and goal.

Every failure raises :class:`planner.errors.ScenarioError` naming the
scenario file and field.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planner.cspace import ArmCspace, CspaceOptions, build_cspace, check_motions, node_margins
from planner.cspace.build import analytic
from planner.cspace.lazy import LazyCspace
from planner.errors import ScenarioError
from planner.ssv.batch import kernel_backend
from planner.world import ArmBodies, Obstacles, arm_bodies, bodies_distances
from planner.world.scenario import RobotSpec, Scenario
from robots import Robot, RobotError, load_robot, pose_from_xyz_rpy
from robots.parallel import for_each, thread_count

__all__ = ["Cell", "CellArm", "ProgressFn", "prepare_cell"]

Node = tuple[int, int, int]
ProgressFn = Callable[[str, int, int], None]


@dataclass(frozen=True)
class CellArm:
    """One arm of a prepared cell.

    Attributes:
        spec: Its scenario entry.
        robot: The arm at its base.
        bodies: Its collision bodies.
        cspace: Its Cspace.
        start_q: Start configuration [rad].
        goal_q: Goal configuration [rad].
        start_node: The grid node joined to the start.
        goal_node: The grid node joined to the goal.
        joins: Certified single motions of this arm (against the obstacles and
            itself) already decided: per obstacle set (by ``id``, the set kept
            with its table), by the two configurations' bytes. They are the
            path connectors of :func:`planner.coordination.paths.arm_path`,
            which every replanning episode asks about again; the third entry
            counts the motions asked about per exact start or goal (at the
            second, that end's motions to all its node's neighbours are
            certified in one batch).
    """

    spec: RobotSpec
    robot: Robot
    bodies: ArmBodies
    cspace: ArmCspace
    start_q: np.ndarray
    goal_q: np.ndarray
    start_node: Node
    goal_node: Node
    joins: dict[int, tuple[Obstacles, dict[tuple[bytes, bytes], bool],
                           dict[tuple[bytes, bool], int]]] = field(
        default_factory=dict, compare=False, repr=False)


def _per_arm(name: str, doc: str) -> property:
    """A read-only view of one :class:`CellArm` field across the arms, as a tuple."""
    return property(lambda self: tuple(getattr(a, name) for a in self.arms), doc=doc)


@dataclass(frozen=True)
class Cell:
    """The prepared cell: every arm with its Cspace and end configurations.

    Attributes:
        scenario: The scenario it was prepared from.
        arms: Per-arm records, in scenario order.
        obstacles: The static obstacles.
        timing: Wall time of the set-up and of the Cspace construction [s].
    """

    scenario: Scenario
    arms: tuple[CellArm, ...]
    obstacles: Obstacles
    timing: dict[str, float]

    robots = _per_arm("robot", "The arms at their bases.")
    bodies = _per_arm("bodies", "The arms' collision bodies.")
    cspaces = _per_arm("cspace", "The arms' Cspaces.")
    start_q = _per_arm("start_q", "The start configurations [rad].")
    goal_q = _per_arm("goal_q", "The goal configurations [rad].")
    start_node = _per_arm("start_node", "The grid nodes joined to the starts.")
    goal_node = _per_arm("goal_node", "The grid nodes joined to the goals.")


def _err(scn: Scenario, fld: str, msg: str) -> ScenarioError:
    return ScenarioError(scn.source, fld, msg)


def prepare_cell(
    scenario: Scenario,
    *,
    progress: ProgressFn | None = None,
    cache: object | None = None,
) -> Cell:
    """Load the arms, check the tasks and build every arm's Cspace.

    Args:
        scenario: The cell and tasks.
        progress: ``progress(label, done, total)`` for progress bars.
        cache: A :class:`planner.cspace.cache.CspaceCache`, or None. It keeps the
            Cspaces, and the arms' fitted capsules and self pairs
            (:meth:`~planner.cspace.cache.CspaceCache.arm_model`).

    Returns:
        The prepared cell.

    Raises:
        ScenarioError: Naming the file and field of whatever is invalid:
            unknown arm, start or goal unreachable or in collision, goal
            outside the grid, an obstacle overlapping a base, arms
            overlapping at the start or goal.
    """
    scn = scenario
    t0 = time.perf_counter()
    obstacles = Obstacles([o.shape for o in scn.obstacles])
    robots = _load_arms(scn)
    arm_model = getattr(cache, "arm_model", None)
    if arm_model is not None:  # fitted capsules and self pairs made in an earlier process
        for robot in robots:
            arm_model(robot)
    bodies = _collision_bodies(scn, robots, obstacles)
    start_q, rotations = _start_configurations(scn, robots, bodies, obstacles)
    _check_goals(scn, robots, bodies, obstacles, start_q, rotations)
    t1 = time.perf_counter()
    cspaces = _build_cspaces(scn, robots, obstacles, start_q, rotations, progress, cache)
    t2 = time.perf_counter()
    lazy_s = _evaluate_s(cspaces)
    ends = _connect_ends(scn, robots, bodies, cspaces, obstacles, start_q)
    t3 = time.perf_counter()
    # the nodes a lazy Cspace evaluated for the connectors count as Cspace time, not setup
    lazy_s = _evaluate_s(cspaces) - lazy_s
    arms = tuple(
        CellArm(spec, robot, body, cs, q0, qg, sn, gn)
        for spec, robot, body, cs, q0, (qg, sn, gn) in zip(
            scn.robots, robots, bodies, cspaces, start_q, ends, strict=True)
    )
    return Cell(scn, arms, obstacles, {"setup_s": (t1 - t0) + (t3 - t2) - lazy_s,
                                       "cspace_s": t2 - t1 + lazy_s})


def _evaluate_s(cspaces: list) -> float:
    """Wall time the lazy Cspaces spent evaluating nodes so far [s]."""
    return sum(getattr(cs, "evaluate_s", 0.0) for cs in cspaces)


# -- stage 1: arms ---------------------------------------------------------------------
def _load_arms(scn: Scenario) -> list[Robot]:
    """Every arm at its base, with its joint-space start, goal and seed checked."""
    robots: list[Robot] = []
    for i, spec in enumerate(scn.robots):
        fld = f"robot[{i}]"
        try:
            robot = load_robot(spec.arm, base=pose_from_xyz_rpy(spec.base_xyz, spec.base_rpy),
                               ee_frame=spec.ee_frame, relative_to=scn.base_dir)
        except RobotError as exc:
            frame_err = "frame" in type(exc).__name__.lower()
            field_name = f"{fld}.ee_frame" if frame_err else f"{fld}.arm"
            raise _err(scn, field_name, str(exc)) from exc
        for name, q in (("start_q_deg", spec.start_q), ("goal_q_deg", spec.goal_q),
                        ("seed_q_deg", spec.seed_q)):
            if q is not None:
                _check_joint_values(scn, f"{fld}.{name}", robot, q)
        robots.append(robot)
    return robots


def _check_joint_values(scn: Scenario, fld: str, robot: Robot, q: tuple[float, ...]) -> None:
    """A joint-space configuration of the right length, inside the limits."""
    if len(q) != robot.nq:
        raise _err(scn, fld, f"needs {robot.nq} joint values, got {len(q)}")
    qa = np.asarray(q)
    bad = np.flatnonzero((qa < robot.lower - 1e-12) | (qa > robot.upper + 1e-12))
    if bad.size:
        j = bad[0]
        raise _err(
            scn, fld,
            f"{robot.joint_names[j]} = {math.degrees(qa[j]):.3f} deg is outside its "
            f"limits [{math.degrees(robot.lower[j]):.1f}, {math.degrees(robot.upper[j]):.1f}] deg",
        )


# -- stage 2: collision bodies ---------------------------------------------------------
def _collision_bodies(scn: Scenario, robots: list[Robot], obstacles: Obstacles) -> list[ArmBodies]:
    """The arms' collision bodies (capsules may be fitted to meshes here); bases kept free."""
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
            if d[body.fixed].min() < scn.planner.clearance:
                raise _err(scn, f"obstacle[{j}]",
                           f"{obs.name!r} overlaps the base of {scn.robots[i].name!r}")
    return bodies


# -- stage 3: start configurations -----------------------------------------------------
def _start_configurations(
    scn: Scenario, robots: list[Robot], bodies: list[ArmBodies], obstacles: Obstacles
) -> tuple[list[np.ndarray], list[np.ndarray | None]]:
    """Start configurations and the fixed end-effector rotations (None: free)."""
    clearance = scn.planner.clearance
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
            q0 = _start_by_ik(scn, fld, spec, robot, rot)
        if spec.orientation == "fixed" and rot is None:
            rot = robot.ee_pose(q0)[:3, :3]
        start_q.append(q0)
        rotations.append(rot if spec.orientation == "fixed" else None)
        m = node_margins(bodies[i], q0, obstacles, clearance)[0]
        if m.min() < 0:
            raise _err(scn, f"{fld}.start", _collision_text(bodies[i], m))
    _check_arms_apart(scn, bodies, start_q, clearance, "start")
    return start_q, rotations


def _start_by_ik(scn: Scenario, fld: str, spec: RobotSpec, robot: Robot,
                 rot: np.ndarray | None) -> np.ndarray:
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
    return res.q


def _check_goals(scn: Scenario, robots: list[Robot], bodies: list[ArmBodies],
                 obstacles: Obstacles, start_q: list[np.ndarray],
                 rotations: list[np.ndarray | None]) -> None:
    """What can be known of every goal before any Cspace is built.

    A goal position must lie inside the grid and be reachable (IK from the
    start configuration, then from pseudo-random seeds), and at least one of
    the IK solutions tried (the start's and every closed-form branch for arms
    that have one and a fixed orientation, else :data:`GOAL_SEEDS` seeded
    ones) must be free of obstacles and of the arm itself; a goal given in
    joints must be collision-free. Every two arms must have goal
    configurations (among those found) that are apart.
    The configuration the plan uses is solved again after the Cspace exists,
    seeded on the Cspace's own IK branch (:func:`_goal_by_ik`), and checked
    again then.
    """
    clearance = scn.planner.clearance
    joint_goals: dict[int, np.ndarray] = {}
    candidates: dict[int, np.ndarray] = {}
    for i, (spec, robot) in enumerate(zip(scn.robots, robots, strict=True)):
        fld = f"robot[{i}]"
        qg, gpos = _goal(scn, fld, spec, robot)
        if qg is not None:
            joint_goals[i] = qg
            m = node_margins(bodies[i], qg, obstacles, clearance)[0]
            if m.min() < 0:
                raise _err(scn, f"{fld}.goal_q_deg", _collision_text(bodies[i], m))
            continue
        res = robot.ik(gpos, rotation=rotations[i], seed=start_q[i], restarts=8)
        if not res.success:
            raise _err(scn, f"{fld}.goal",
                       f"{list(spec.goal)} is unreachable for {spec.arm!r} at this base"
                       f" (IK residual {res.position_error * 1e3:.1f} mm"
                       + (", with the fixed end-effector orientation"
                          if rotations[i] is not None else "") + ")")
        candidates[i] = _free_goal_solutions(scn, fld, spec, robot, bodies[i], obstacles,
                                             gpos, rotations[i], res.q)
    for i, qg in joint_goals.items():
        candidates[i] = qg[None]
    for a in range(len(robots)):
        for b in range(a + 1, len(robots)):
            ca, cb = candidates[a], candidates[b]  # every combination, in one batch
            d = bodies_distances(bodies[a], np.repeat(ca, len(cb), axis=0),
                                 bodies[b], np.tile(cb, (len(ca), 1))).min(axis=1)
            if np.max(d) < clearance:
                raise _err(scn, f"robot[{b}].goal",
                           f"arms {scn.robots[a].name!r} and {scn.robots[b].name!r} overlap at "
                           f"their goals in every configuration found for them (at best "
                           f"{np.max(d) * 1e3:.1f} mm apart < clearance {clearance * 1e3:.1f} mm)")


#: IK solutions tried per goal position before any Cspace exists (seeded from the start,
#: then from pseudo-random seeds inside the limits), for arms without a closed-form IK or
#: with a free orientation; the others try the start's solution and every branch.
GOAL_SEEDS = 12

#: Position error [m] (and rotation-matrix entry error [-]) a closed-form goal solution may
#: have: it is exact up to rounding, so this only guards against a frame mismatch.
GOAL_REACH_TOL = 1e-6


def _free_goal_solutions(scn: Scenario, fld: str, spec: RobotSpec, robot: Robot,
                         bodies: ArmBodies, obstacles: Obstacles, gpos: np.ndarray,
                         rotation: np.ndarray | None, first: np.ndarray) -> np.ndarray:
    """The collision-free IK solutions found for a goal position, (K, nq) [rad].

    Raises:
        ScenarioError: Every solution found collides with an obstacle or the arm.
    """
    found = [first]
    solver = analytic(robot) if rotation is not None else None
    if solver is not None:  # every branch at once, in closed form (cross-checked with FK)
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rotation, gpos
        br = solver.branches(pose)
        qs = br.q[0][br.valid[0]]
        if len(qs):
            rot, pos = robot.chain.frame_poses(qs, robot.ee_joint, robot.ee_placement)
            qs = qs[(np.linalg.norm(pos - gpos, axis=1) <= GOAL_REACH_TOL)
                    & (np.abs(rot - rotation).max(axis=(1, 2)) <= GOAL_REACH_TOL)]
        found += [q for q in qs if np.abs(q - first).max() > 1e-6]
    else:
        rng = np.random.default_rng(7)
        for seed in rng.uniform(robot.lower, robot.upper, size=(GOAL_SEEDS - 1, robot.nq)):
            res = robot.ik(gpos, rotation=rotation, seed=seed, restarts=0)
            if res.success and min(np.abs(res.q - q).max() for q in found) > 1e-6:
                found.append(res.q)
    qs = np.array(found)
    m = node_margins(bodies, qs, obstacles, scn.planner.clearance)
    free = qs[m.min(axis=1) >= 0]
    if not len(free):
        raise _err(scn, f"{fld}.goal",
                   f"{list(spec.goal)}: every one of the {len(qs)} IK solutions found is in "
                   f"collision, e.g. {_collision_text(bodies, m[0])} (give goal_q_deg to "
                   "choose a configuration)")
    return free


# -- stage 4: Cspaces ------------------------------------------------------------------
def cspace_options(scn: Scenario, spec: RobotSpec) -> CspaceOptions:
    """The Cspace options of one arm of a scenario."""
    popts = scn.planner
    return CspaceOptions(
        clearance=popts.clearance,
        singularity_threshold=popts.singularity_threshold,
        singularity_ratio=popts.singularity_ratio,
        max_joint_step=math.radians(popts.max_joint_step_deg),
        orientation=spec.orientation,
        max_depth=popts.max_depth,
        collision=spec.collision,
    )


def _build_cspaces(scn: Scenario, robots: list[Robot], obstacles: Obstacles,
                   start_q: list[np.ndarray], rotations: list[np.ndarray | None],
                   progress: ProgressFn | None, cache: object | None) -> list[ArmCspace]:
    """Every arm's Cspace; the full builds of several arms side by side.

    The builds are independent (each arm's own robot, bodies and arrays), and
    most of a build runs in compiled loops that release the GIL. So, with the
    compiled kernels and at least as many full builds as threads
    (``SSVPLAN_THREADS``, see :mod:`robots.parallel`), the builds share the
    threads an arm each, each build's own batches in its thread; with more
    threads than builds, one build after the other, each cutting its batches
    among all the threads, as before. Either way every Cspace is the one a
    build on its own gives. An error is the first arm's in the scenario's order,
    as one build after the other raises it: the arms after a failed one are not
    started, or stop at their next layer, and so does every build when the
    calling thread is interrupted. Progress goes to one bar for the arms built
    together (their nodes summed).
    """
    cspaces: list[ArmCspace | None] = [None] * len(robots)
    options = [cspace_options(scn, spec) for spec in scn.robots]
    full: list[int] = []
    for i, (opts, robot) in enumerate(zip(options, robots, strict=True)):
        if scn.planner.cspace == "lazy":
            # nothing is evaluated yet: the searches evaluate what they touch (or take it
            # from the cache, where an earlier run of the same inputs evaluated it); the
            # arms whose nodes are evaluated all at once (the flood fill's, or a small
            # grid's) evaluate them now, side by side with the full builds
            if cache is not None:
                cspaces[i] = cache.lazy(robot, scn.grid, obstacles, start_q[i], opts,
                                        rotations[i])
            else:
                cspaces[i] = LazyCspace(robot, scn.grid, obstacles, start_q[i], options=opts,
                                        rotation=rotations[i])
            if cspaces[i].at_once:
                full.append(i)
        else:
            full.append(i)
    label = "Cspace " + ", ".join(scn.robots[i].name for i in full)
    lock = threading.Lock()
    counts = {i: (0, 0) for i in full}
    failed: dict[int, Exception] = {}
    last = [len(full)]  # builds after this one (by position in ``full``) are not wanted

    def build(k: int) -> None:
        if k > last[0]:
            return
        i = full[k]
        opts = options[i]

        def layer_progress(done: int, total: int) -> None:
            if k > last[0]:
                raise _Stopped
            if progress is not None:
                with lock:  # (the builds report from their threads)
                    counts[i] = (done, total)
                    progress(label, sum(d for d, _ in counts.values()),
                             sum(t for _, t in counts.values()))

        try:
            if isinstance(cspaces[i], LazyCspace):  # its nodes (or a restored snapshot's)
                cspaces[i].fill(layer_progress)
            elif cache is not None:
                cspaces[i] = cache.get_or_build(robots[i], scn.grid, obstacles, start_q[i], opts,
                                                rotations[i], layer_progress,
                                                arm=scn.robots[i].name)
            else:
                cspaces[i] = build_cspace(robots[i], scn.grid, obstacles, start_q[i],
                                          options=opts, rotation=rotations[i],
                                          progress=layer_progress)
        except _Stopped:
            pass
        except Exception as exc:  # noqa: BLE001 - raised below, the first arm's first
            with lock:
                failed[i] = exc
                last[0] = min(last[0], k)
        except BaseException:  # an interrupt: every build stops at its next layer
            last[0] = -1
            raise

    if len(full) > 1 and kernel_backend() == "numba" and len(full) >= thread_count():
        for_each(len(full), build)
    else:
        for k in range(len(full)):
            build(k)
    if failed:
        raise failed[min(failed)]
    return cspaces


class _Stopped(Exception):
    """A build stopped because an earlier arm's failed (or the caller was interrupted)."""


# -- stage 5: goals and connectors -----------------------------------------------------
def _connect_ends(scn: Scenario, robots: list[Robot], bodies: list[ArmBodies],
                  cspaces: list[ArmCspace], obstacles: Obstacles,
                  start_q: list[np.ndarray]) -> list[tuple[np.ndarray, Node, Node]]:
    """Per arm: the goal configuration, the start's node and the goal's node."""
    clearance = scn.planner.clearance
    out = []
    goal_q = []
    for i, (spec, robot, cs) in enumerate(zip(scn.robots, robots, cspaces, strict=True)):
        fld = f"robot[{i}]"
        qg, gpos = _goal(scn, fld, spec, robot)
        sn = _connect(scn, f"{fld}.start", bodies[i], cs, obstacles, start_q[i], None, "start")
        if qg is None:
            qg = _goal_by_ik(scn, fld, spec, robot, cs, gpos)
        m = node_margins(bodies[i], qg, obstacles, clearance)[0]
        if m.min() < 0:
            raise _err(scn, f"{fld}.goal", _collision_text(bodies[i], m))
        gn = _connect(scn, f"{fld}.goal", bodies[i], cs, obstacles, qg, gpos, "goal")
        goal_q.append(qg)
        out.append((qg, sn, gn))
    _check_arms_apart(scn, bodies, goal_q, clearance, "goal")
    return out


def _goal(scn: Scenario, fld: str, spec: RobotSpec,
          robot: Robot) -> tuple[np.ndarray | None, np.ndarray]:
    """The goal as given: its joint configuration (or None) and its position inside the grid."""
    qg = None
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
    return qg, gpos


def _goal_by_ik(scn: Scenario, fld: str, spec: RobotSpec, robot: Robot, cs: ArmCspace,
                gpos: np.ndarray) -> np.ndarray:
    """IK at the goal, seeded by the nearest Cspace node there."""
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
    return res.q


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
    names = [r.name for r in scn.robots]
    for a in range(len(bodies)):
        for b in range(a + 1, len(bodies)):
            d = bodies_distances(bodies[a], qs[a][None], bodies[b], qs[b][None])
            if d.min() < clearance:
                raise _err(scn, f"robot[{b}].{end}",
                           f"arms {names[a]!r} and {names[b]!r} overlap at "
                           f"their {end} configurations (distance {d.min() * 1e3:.1f} mm < "
                           f"clearance {clearance * 1e3:.1f} mm)")
