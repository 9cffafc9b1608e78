#!/usr/bin/env python3
"""Peer benchmark: ssvplan against OMPL planning all arms as one robot.

Usage::

    python scripts/bench_peers.py [--seeds 10] [--time-limit 5] [--jobs 2] [--json]
    python scripts/bench_peers.py --quick            # smoke run (one cell, 2 seeds)
    python scripts/bench_peers.py --ao aorrtc,bitstar --cell ur5_pair --cell my.toml

What OMPL users do for several arms (and what MoveIt does for a planning group
of several arms) is to plan in the *composite* joint space of all arms. This
script plans the same cells with

* **ssvplan** (decoupled: A* per arm in its Cartesian-grid Cspace, then LPA*
  replanning until the lockstep replay is collision-free), timed over a few
  repetitions with a fresh Cspace each, and once more with the Cspaces read
  from a :class:`planner.cspace.cache.CspaceCache`;
* **OMPL RRTConnect** (then ``simplifySolution``) and one asymptotically
  optimal planner (**AORRTC** by default, ``--ao bitstar`` for BIT*) in a
  ``RealVectorStateSpace`` of dimension sum(nq), bounded by the joint limits,
  with the default ``DiscreteMotionValidator`` at OMPL's default state validity
  checking resolution (1 % of the space extent) and, for RRTConnect, also at
  0.1 %. One process per run (``fork``), seeded by ``ompl.util.RNG.setSeed``
  before any OMPL object exists, so each seed is reproducible.

Collision model (the same for everybody): the arms' capsules
(``Robot.capsules``), the cell's obstacles (spheres, capsules, rounded plates
as ``coal.Box(2hx, 2hy, 0)`` with a swept-sphere radius), the pairs ssvplan
checks (every capsule against every obstacle, the arm's self-collision pairs
from :func:`planner.world.bodies.self_collision_pairs`, every capsule of one arm
against every capsule of another), each at least ``planner.clearance`` apart.
OMPL's state validity checker evaluates them with coal, through one Pinocchio
model of all arms (``pinocchio.computeDistances``, about 25 us per state).

Dense independent re-check of every returned path: linear interpolation in
the composite joint space with, per segment, ``max(200, ceil(B / 1 mm))``
samples, where B bounds how far any point of any capsule moves along the
segment (``sum_j |dq_j| * MotionBounds.lever_arms[j, k]``, a certified bound), so
between two samples no body moves by more than 1 mm; the distances are
computed with coal, and the worst sample is cross-checked with the exact SSV
kernels of :mod:`planner.ssv`. ssvplan's composite path is the lockstep
replay (arm i at step ``min(t, len_i - 1)``). A path *violates* the clearance
when its re-checked minimum distance is below ``clearance - 1e-9 m``.

Figures per planner: success rate (an exact solution joining the start to
the goal within the time limit; ssvplan is deterministic, so one run),
median planning time (wall clock: ssvplan Cspace + phase 1 + phase 2, with
the Cspace time also on its own; OMPL ``solve`` plus, for RRTConnect,
``simplifySolution``; loading the arms, IK of the end configurations and
building the collision model are left out for both) and the median process
CPU time of the same work (less sensitive to other load on the machine),
OMPL's time to its first solution, end-effector path length per arm
(forward kinematics along the dense path), joint-space path length (sum of
the norms of the composite joint steps), minimum clearance found by the
re-check (worst over runs; also split into arm-obstacle, arm-arm and
self-collision pairs) and the number of paths violating the clearance.

Known OMPL 2.0.1 behaviour handled here: when the straight start-goal motion
is valid, AORRTC logs "Zero-length path found", returns the status "Invalid
goal" and a two-state path goal -> goal, while ``haveExactSolutionPath()``
is true; such a run counts as a failure (a path must join the start to the
goal). BIT* (``--ao bitstar``) solves those cells.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_REPO = Path(__file__).resolve().parents[1]
if str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))

from planner.coordination import plan as ssv_plan  # noqa: E402
from planner.coordination import prepare_cell  # noqa: E402
from planner.ssv import Capsule  # noqa: E402
from planner.world import motion_bounds, pair_distances, self_collision_pairs  # noqa: E402
from planner.world.grid import Grid  # noqa: E402
from planner.world.scenario import (  # noqa: E402
    Obstacle,
    PlannerOptions,
    RobotSpec,
    Scenario,
    builtin_scenarios,
    load_scenario,
)

#: Stand-in for Example 1 while ``planner/scenarios/example1.toml`` is missing.
EXAMPLE1_STANDIN = Path("/tmp/scratch/scn/t_1.5_0.3.toml")
#: Re-check: largest motion of any body point between two samples [m].
RECHECK_STEP = 1e-3
#: Re-check: fewest samples per path segment.
RECHECK_MIN_SAMPLES = 200
#: A path violates the clearance below ``clearance - VIOLATION_TOL`` [m].
VIOLATION_TOL = 1e-9
#: OMPL's default state validity checking resolution (fraction of the extent).
DEFAULT_RESOLUTION = 0.01
FINE_RESOLUTION = 0.001
#: Asymptotically optimal OMPL planners offered by ``--ao``.
AO_LABELS = {"aorrtc": "AORRTC", "bitstar": "BIT*"}
#: Kinds of distance pairs, as ssvplan checks them.
PAIR_KINDS = ("obstacle", "arm-arm", "self")


# -- cells ------------------------------------------------------------------------------
def ur5_pair_scenario() -> Scenario:
    """Two UR5 arms facing each other, tools sweeping past each other over a post.

    Bases 0.95 m apart; each arm turns its shoulder from +35 to -35 deg with
    the tool pointing down about 0.5 m out, so the two tool paths cross
    above a post (a capsule of radius 40 mm up to z = 0.40 m) standing
    between the arms. The straight joint-space motion (all joints at once)
    brings the arms 81 mm into each other and a wrist 20 mm into the post.
    Free end-effector orientation (position only).
    """
    q0 = (35.0, -90.0, 90.0, -90.0, -90.0, 0.0)
    q1 = (-35.0, -90.0, 90.0, -90.0, -90.0, 0.0)
    robots = (
        RobotSpec(name="U1", arm="ur5", base_xyz=(0.0, 0.0, 0.0), base_rpy=(0.0, 0.0, 0.0),
                  orientation="free", start_q=tuple(math.radians(v) for v in q0),
                  goal_q=tuple(math.radians(v) for v in q1)),
        RobotSpec(name="U2", arm="ur5", base_xyz=(0.95, 0.0, 0.0),
                  base_rpy=(0.0, 0.0, math.pi), orientation="free",
                  start_q=tuple(math.radians(v) for v in q0),
                  goal_q=tuple(math.radians(v) for v in q1)),
    )
    post = Obstacle(name="post", shape=Capsule((0.42, 0.0, 0.0), (0.42, 0.0, 0.40), 0.04))
    return Scenario(
        name="ur5_pair",
        description="two UR5 arms facing each other, tools sweeping past each other over a post",
        grid=Grid((0.236, -0.469, 0.332), (0.714, 0.469, 0.532), 0.05),
        robots=robots,
        obstacles=(post,),
        planner=PlannerOptions(clearance=0.005, max_episodes=60),
        source="<bench_peers: ur5_pair>",
    )


def default_cells() -> list[tuple[str, Scenario | None, str]]:
    """(label, scenario or None, source note) of Examples 1, 2 and the UR5 pair."""
    shipped = builtin_scenarios()
    out: list[tuple[str, Scenario | None, str]] = []
    for name in ("example1", "example2"):
        if name in shipped:
            out.append((name, load_scenario(name), f"shipped {shipped[name].name}"))
        elif name == "example1" and EXAMPLE1_STANDIN.is_file():
            out.append((name, load_scenario(EXAMPLE1_STANDIN),
                        f"stand-in {EXAMPLE1_STANDIN} (example1.toml not shipped yet)"))
        else:
            out.append((name, None, f"not available ({name}.toml not shipped yet)"))
    out.append(("ur5_pair", ur5_pair_scenario(), "built in bench_peers.py"))
    return out


def cells_from_args(names: list[str]) -> list[tuple[str, Scenario | None, str]]:
    """Cells named on the command line: example1, example2, ur5_pair, or a TOML path."""
    known = {label: (scn, src) for label, scn, src in default_cells()}
    out = []
    for n in names:
        if n in known:
            out.append((n, *known[n]))
        else:
            scn = load_scenario(n)
            out.append((scn.name, scn, str(n)))
    return out


# -- collision model (coal through one Pinocchio model of all arms) --------------------
class CellModel:
    """All arms of a prepared cell as one Pinocchio model with coal capsules.

    Args:
        cell: A :class:`planner.coordination.Cell`.
    """

    def __init__(self, cell: object) -> None:
        """Build the composite kinematic model, the geometries and the pairs."""
        import coal
        import pinocchio as pin

        from planner.ssv.coal_backend import capsule_frame, to_coal

        scn = cell.scenario
        self.cell = cell
        self.robots = list(cell.robots)
        self.names = [s.name for s in scn.robots]
        self.clearance = float(scn.planner.clearance)
        self.nqs = [r.nq for r in self.robots]
        self.splits = np.cumsum(self.nqs)[:-1]
        self.nq = int(sum(self.nqs))
        self.lower = np.concatenate([r.lower for r in self.robots])
        self.upper = np.concatenate([r.upper for r in self.robots])
        self.start = np.concatenate(cell.start_q)
        self.goal = np.concatenate(cell.goal_q)
        model = pin.Model()
        jmaps = []
        for i, r in enumerate(self.robots):
            m = r.model
            base = pin.SE3(np.array(r.base[:3, :3]), np.array(r.base[:3, 3]))
            jm = {0: 0}
            for j in range(1, m.njoints):
                parent = m.parents[j]
                place = m.jointPlacements[j] if parent != 0 else base * m.jointPlacements[j]
                iq = m.joints[j].idx_q
                jm[j] = model.addJoint(
                    jm[parent], m.joints[j], place, f"{self.names[i]}:{m.names[j]}",
                    m.effortLimit[iq:iq + 1], m.velocityLimit[iq:iq + 1],
                    m.lowerPositionLimit[iq:iq + 1], m.upperPositionLimit[iq:iq + 1])
            jmaps.append(jm)
        if model.nq != self.nq:
            raise RuntimeError(f"composite model has nq={model.nq}, expected {self.nq}")
        geom = pin.GeometryModel()
        gids = []
        for i, r in enumerate(self.robots):
            ids = []
            for k, c in enumerate(r.capsules):
                rot, mid, length = capsule_frame(c.a, c.b)
                if c.joint == 0:  # on the base: the joint frame is the universe
                    rot = r.base[:3, :3] @ rot
                    mid = r.base[:3, :3] @ mid + r.base[:3, 3]
                obj = pin.GeometryObject(f"{self.names[i]}:{c.name}", jmaps[i][c.joint],
                                         pin.SE3(rot, mid), coal.Capsule(c.radius, length))
                ids.append(geom.addGeometryObject(obj))
            gids.append(ids)
        oids = []
        for o in scn.obstacles:
            g, tf = to_coal(o.shape)
            obj = pin.GeometryObject(f"obstacle:{o.name}", 0,
                                     pin.SE3(tf.getRotation(), tf.getTranslation()), g)
            oids.append(geom.addGeometryObject(obj))
        kinds: dict[str, list[tuple[int, int]]] = {k: [] for k in PAIR_KINDS}
        for i, r in enumerate(self.robots):
            kinds["obstacle"] += [(a, o) for a in gids[i] for o in oids]
            kinds["self"] += [(gids[i][a], gids[i][b]) for a, b in self_collision_pairs(r)]
            for j in range(i + 1, len(self.robots)):
                kinds["arm-arm"] += [(a, b) for a in gids[i] for b in gids[j]]
        pairs = [p for k in PAIR_KINDS for p in kinds[k]]
        self.pin, self.model, self.data = pin, model, model.createData()
        # one geometry model with every pair (the validity checker), one per kind (re-check)
        self.geom, self.gdata = self._geometry(geom, pairs)
        self.by_kind = {k: self._geometry(geom, v) for k, v in kinds.items() if v}
        self.pair_names = {k: [(geom.geometryObjects[a].name, geom.geometryObjects[b].name)
                               for a, b in v] for k, v in kinds.items()}
        self.pair_counts = {k: len(v) for k, v in kinds.items()}
        self.n_pairs = len(pairs)
        self.levers = [motion_bounds(r).lever_arms for r in self.robots]

    def _geometry(self, geom: object, pairs: list[tuple[int, int]]) -> tuple[object, object]:
        """A copy of ``geom`` with exactly ``pairs`` and signed, tight distance requests."""
        g = geom.copy()
        g.removeAllCollisionPairs()
        for a, b in pairs:
            g.addCollisionPair(self.pin.CollisionPair(int(a), int(b)))
        gd = g.createData()
        for req in gd.distanceRequests:
            req.enable_signed_distance = True
            req.gjk_tolerance = 1e-10
        return g, gd

    def kind_distances(self, q: np.ndarray) -> dict[str, tuple[float, int]]:
        """Smallest distance [m] and its pair index per kind of pair (coal)."""
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, q)
        out = {}
        for kind, (g, gd) in self.by_kind.items():
            pin.updateGeometryPlacements(self.model, self.data, g, gd)
            k = pin.computeDistances(g, gd)
            out[kind] = (gd.distanceResults[k].min_distance, k)
        return out

    def split(self, q: np.ndarray) -> list[np.ndarray]:
        """Per-arm parts of composite configurations (..., nq)."""
        return np.split(q, self.splits, axis=-1)

    def min_distance(self, q: np.ndarray) -> tuple[float, int]:
        """Smallest SSV distance over all pairs at ``q`` [m] and the pair index (coal)."""
        k = self.pin.computeDistances(self.model, self.data, self.geom, self.gdata, q)
        return self.gdata.distanceResults[k].min_distance, k

    def valid(self, q: np.ndarray) -> bool:
        """Every pair at least the clearance apart."""
        return self.min_distance(q)[0] >= self.clearance

    def ssv_min_distance(self, q: np.ndarray) -> float:
        """The same minimum with the exact kernels of :mod:`planner.ssv` (cross-check)."""
        qs = self.split(np.asarray(q, dtype=float)[None])
        segs = [r.capsules_in_world(qi) for r, qi in zip(self.robots, qs, strict=True)]
        obs = self.cell.obstacles
        best = math.inf
        for i, r in enumerate(self.robots):
            s, rad = segs[i]
            if len(obs):
                best = min(best, float(obs.distances(s, rad).min()))
            d = pair_distances(s, rad, s, rad, self_collision_pairs(r))
            if d.size:
                best = min(best, float(d.min()))
            for j in range(i + 1, len(self.robots)):
                best = min(best, float(pair_distances(s, rad, *segs[j]).min()))
        return best

    def densify(self, path: np.ndarray) -> np.ndarray:
        """Dense linear interpolation of a composite path (see the module docstring)."""
        path = np.asarray(path, dtype=float)
        if len(path) < 2:
            return path.copy()
        out = []
        for q0, q1 in zip(path[:-1], path[1:], strict=True):
            dq = np.abs(q1 - q0)
            bound = max(float((d @ lev).max()) if lev.size else 0.0
                        for d, lev in zip(self.split(dq), self.levers, strict=True))
            n = max(RECHECK_MIN_SAMPLES, math.ceil(bound / RECHECK_STEP))
            s = np.arange(n)[:, None] / n
            out.append(q0 + s * (q1 - q0))
        out.append(path[-1:])
        return np.concatenate(out)

    def recheck(self, path: np.ndarray) -> dict:
        """Dense re-check and lengths of a composite path."""
        t0 = time.perf_counter()
        dense = self.densify(path)
        best = {k: (math.inf, 0, 0) for k in self.by_kind}
        for i, q in enumerate(dense):
            for kind, (d, k) in self.kind_distances(q).items():
                if d < best[kind][0]:
                    best[kind] = (d, i, k)
        worst = min(best, key=lambda k: best[k][0])
        dmin, best_i, best_k = best[worst]
        ssv_d = self.ssv_min_distance(dense[best_i])
        ee = []
        for r, qi in zip(self.robots, self.split(dense), strict=True):
            _, pos = r.chain.frame_poses(qi, r.ee_joint, r.ee_placement)
            ee.append(float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1))))
        joint = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        return {
            "waypoints": len(path),
            "samples": len(dense),
            "min_distance_mm": dmin * 1e3,
            "min_distance_ssv_mm": ssv_d * 1e3,
            "min_distance_by_kind_mm": {k: v[0] * 1e3 for k, v in best.items()},
            "closest_pair": list(self.pair_names[worst][best_k]),
            "closest_at_fraction": best_i / max(len(dense) - 1, 1),
            "violates": bool(dmin < self.clearance - VIOLATION_TOL),
            "ee_length_mm": [v * 1e3 for v in ee],
            "joint_length_rad": joint,
            "recheck_s": time.perf_counter() - t0,
        }


# -- ssvplan ----------------------------------------------------------------------------
def _warm_up(scn: Scenario) -> None:
    """Load the arms once (URDF, fitted capsules, self pairs), so no repetition pays for it."""
    from robots import load_robot, pose_from_xyz_rpy

    for spec in scn.robots:
        robot = load_robot(spec.arm, base=pose_from_xyz_rpy(spec.base_xyz, spec.base_rpy),
                           ee_frame=spec.ee_frame, relative_to=scn.base_dir)
        self_collision_pairs(robot)


def lockstep(paths: list[np.ndarray]) -> np.ndarray:
    """Composite path of the lockstep replay: arm i at step min(t, len_i - 1)."""
    t_max = max(len(p) for p in paths)
    return np.concatenate([p[np.minimum(np.arange(t_max), len(p) - 1)] for p in paths], axis=1)


def run_ssvplan(scn: Scenario, reps: int, log) -> tuple[dict, dict, object]:
    """Plan with ssvplan ``reps`` times (fresh Cspaces) and with cached Cspaces."""
    runs, cached_runs = [], []
    res = cell = None
    _warm_up(scn)
    for rep in range(reps):
        c0 = time.process_time()
        cell = prepare_cell(scn)
        res = ssv_plan(scn, "lpa", cell=cell)
        cpu = time.process_time() - c0
        t = res.timing
        runs.append({"cspace_s": t["cspace_s"], "setup_s": t["setup_s"],
                     "phase1_s": t["phase1_s"], "phase2_s": t["phase2_s"],
                     "time_s": t["cspace_s"] + t["phase1_s"] + t["phase2_s"], "cpu_s": cpu})
        log(f"  ssvplan rep {rep + 1}/{reps}: {res.status}, {runs[-1]['time_s']:.2f} s "
            f"(Cspace {t['cspace_s']:.2f} s, {res.episodes} episodes)")
    from planner.cspace.cache import CspaceCache

    with tempfile.TemporaryDirectory(prefix="bench_peers_cache_") as tmp:
        cache = CspaceCache(Path(tmp))
        prepare_cell(scn, cache=cache)  # fill
        for _ in range(reps):
            c0 = time.process_time()
            c2 = prepare_cell(scn, cache=cache)
            r2 = ssv_plan(scn, "lpa", cell=c2)
            cpu = time.process_time() - c0
            t = r2.timing
            cached_runs.append({"cspace_s": t["cspace_s"], "setup_s": t["setup_s"],
                                "phase1_s": t["phase1_s"], "phase2_s": t["phase2_s"],
                                "time_s": t["cspace_s"] + t["phase1_s"] + t["phase2_s"],
                                "cpu_s": cpu})
            same = all(np.array_equal(a.path.q, b.path.q)
                       for a, b in zip(res.arms, r2.arms, strict=True))
            if not same:
                log("  warning: ssvplan paths differ between the fresh and the cached Cspaces")
    assert res is not None and cell is not None
    model = CellModel(cell)
    composite = lockstep([np.asarray(a.path.q) for a in res.arms])
    chk = model.recheck(composite)
    chk["path"] = composite.tolist()
    chk.update({"seed": None, "solved": res.ok, "episodes": res.episodes,
                "time_s": statistics.median(r["time_s"] for r in runs),
                "cpu_s": statistics.median(r["cpu_s"] for r in runs)})
    base = {"kind": "ssvplan", "deterministic": True, "algorithm": res.algorithm,
            "episodes": res.episodes, "repetitions": runs, "runs": [chk]}
    fresh = dict(base, label="ssvplan (LPA*)",
                 cspace_s=statistics.median(r["cspace_s"] for r in runs))
    cached = dict(base, label="ssvplan (Cspace cached)", repetitions=cached_runs,
                  runs=[dict(chk, time_s=statistics.median(r["time_s"] for r in cached_runs),
                             cpu_s=statistics.median(r["cpu_s"] for r in cached_runs))],
                  cspace_s=statistics.median(r["cspace_s"] for r in cached_runs))
    return fresh, cached, model


# -- OMPL -------------------------------------------------------------------------------
#: Cells of the current process, inherited by the forked planning processes.
_MODELS: dict[str, CellModel] = {}


@dataclass(frozen=True)
class OmplTask:
    """One OMPL run."""

    cell: str
    planner: str  # "rrtconnect" | "aorrtc" | "bitstar"
    seed: int
    resolution: float
    time_limit: float
    simplify: bool


def _ompl_run(task: OmplTask) -> dict:
    """Plan once with OMPL in this (fresh, forked) process, then re-check the path."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)  # warnings/errors go to stderr, nothing to stdout
    ou.RNG.setSeed(task.seed)  # before any OMPL object exists (fresh process)
    m = _MODELS[task.cell]
    n = m.nq
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(m.lower[i]))
        bounds.setHigh(i, float(m.upper[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    checks = [0]
    clearance = m.clearance

    def is_valid(state: object) -> bool:
        checks[0] += 1
        return bool(m.min_distance(np.asarray(state[0:n]))[0] >= clearance)

    ss.setStateValidityChecker(is_valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(task.resolution)
    start, goal = space.allocState(), space.allocState()
    start[0:n] = [float(v) for v in m.start]
    goal[0:n] = [float(v) for v in m.goal]
    ss.setStartAndGoalStates(start, goal)
    planner = {"rrtconnect": og.RRTConnect, "aorrtc": og.AORRTC,
               "bitstar": og.BITstar}[task.planner](si)
    ss.setPlanner(planner)
    ss.setup()
    pdef = ss.getProblemDefinition()
    # time to the first solution: BIT* publishes its solution only when it stops, so ask the
    # asymptotically optimal planners for their best cost instead of the problem definition
    best_cost = getattr(planner, "bestCost", None)
    first: list[float | None] = [None]
    t0 = time.perf_counter()

    def stop() -> bool:
        now = time.perf_counter() - t0
        if first[0] is None and (math.isfinite(best_cost().value()) if best_cost is not None
                                 else pdef.hasExactSolution()):
            first[0] = now
        return now >= task.time_limit

    c0 = time.process_time()
    status = ss.solve(ob.PlannerTerminationCondition(stop))
    plan_s = time.perf_counter() - t0
    plan_cpu = time.process_time() - c0
    status_text = str(status.asString())
    raw = ss.getSolutionPath() if ss.haveSolutionPath() else None
    ends_ok = False
    if raw is not None and raw.getStateCount() >= 1:
        q_first = np.asarray(raw.getState(0)[0:n])
        q_last = np.asarray(raw.getState(raw.getStateCount() - 1)[0:n])
        ends_ok = bool(np.allclose(q_first, m.start, atol=1e-9)
                       and np.allclose(q_last, m.goal, atol=1e-9))
    # success: an exact solution that really joins the start to the goal (OMPL 2.0.1's AORRTC
    # can report a zero-length "solution" with status "Invalid goal" when the straight
    # start-goal motion is valid)
    solved = bool(ss.haveExactSolutionPath()) and status_text == "Exact solution" and ends_ok
    out = {"seed": task.seed, "solved": solved, "plan_s": plan_s, "cpu_s": plan_cpu,
           "first_solution_s": first[0] if first[0] is not None else (plan_s if solved else None),
           "state_checks": checks[0], "extent": si.getMaximumExtent(),
           "status": status_text, "path_joins_start_goal": ends_ok}
    if not solved:
        out["time_s"] = plan_s
        return out
    out["raw_waypoints"] = raw.getStateCount()
    simplify_s = 0.0
    if task.simplify:
        c0 = time.process_time()
        ss.simplifySolution()
        simplify_s = float(ss.getLastSimplificationTime())
        out["cpu_s"] += time.process_time() - c0
    p = ss.getSolutionPath()
    path = np.array([p.getState(i)[0:n] for i in range(p.getStateCount())])
    # sanity: OMPL's own motion validator (at this resolution) accepts every segment
    motion_ok = all(si.checkMotion(p.getState(i), p.getState(i + 1))
                    for i in range(p.getStateCount() - 1))
    out["ompl_accepts_path"] = bool(motion_ok)
    out.update({"simplify_s": simplify_s, "time_s": plan_s + simplify_s,
                "path": path.tolist()})
    out.update(m.recheck(path))
    return out


def run_ompl(cell_key: str, planner: str, seeds: list[int], resolution: float,
             time_limit: float, simplify: bool, jobs: int) -> list[dict]:
    """All seeds of one OMPL planner, one fresh process per run, ``jobs`` at a time."""
    tasks = [OmplTask(cell_key, planner, s, resolution, time_limit, simplify) for s in seeds]
    ctx = mp.get_context("fork")
    with ctx.Pool(processes=max(1, jobs), maxtasksperchild=1) as pool:
        return pool.map(_ompl_run, tasks, chunksize=1)


# -- summary and table ------------------------------------------------------------------
def summarize(label: str, runs: list[dict], n_arms: int, extra: dict | None = None) -> dict:
    """Figures of one planner over its runs."""
    ok = [r for r in runs if r["solved"]]
    checked = [r for r in ok if "min_distance_mm" in r]

    def med(vals: list[float]) -> float | None:
        return statistics.median(vals) if vals else None

    out = {
        "label": label,
        "runs_total": len(runs),
        "successes": len(ok),
        "success_rate": len(ok) / len(runs) if runs else 0.0,
        "median_time_s": med([r["time_s"] for r in ok]),
        "median_time_all_s": med([r["time_s"] for r in runs]),
        "median_cpu_s": med([r["cpu_s"] for r in ok if r.get("cpu_s") is not None]),
        "median_first_solution_s": med([r["first_solution_s"] for r in ok
                                        if r.get("first_solution_s") is not None]),
        "ee_length_mm": [med([r["ee_length_mm"][i] for r in checked]) for i in range(n_arms)],
        "joint_length_rad": med([r["joint_length_rad"] for r in checked]),
        "min_clearance_mm": min((r["min_distance_mm"] for r in checked), default=None),
        "median_min_clearance_mm": med([r["min_distance_mm"] for r in checked]),
        "min_clearance_by_kind_mm": {
            k: min((r["min_distance_by_kind_mm"][k] for r in checked
                    if k in r["min_distance_by_kind_mm"]), default=None)
            for k in PAIR_KINDS},
        "violations": sum(r["violates"] for r in checked),
        "checked_paths": len(checked),
        "valid_successes": sum(not r["violates"] for r in checked),
        "max_ssv_coal_disagreement_mm": max(
            (abs(r["min_distance_mm"] - r["min_distance_ssv_mm"]) for r in checked
             if r["min_distance_mm"] > 0), default=None),
        "runs": runs,
    }
    if extra:
        out.update(extra)
    return out


def _f(v: float | None, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def format_table(name: str, cell: dict) -> str:
    """A readable table of one cell."""
    arms = cell["arms"]
    lines = [f"== {name}: {len(arms)} arms ({', '.join(arms)}), {cell['dof']} joints in all, "
             f"{cell['pairs']} distance pairs, {cell['obstacles']} obstacles, clearance "
             f"{cell['clearance_mm']:.1f} mm",
             f"   source: {cell['source']}; composite extent "
             f"{cell['composite_extent_rad']:.1f} rad, so OMPL checks states "
             f"{cell['composite_extent_rad'] * DEFAULT_RESOLUTION:.3f} rad apart at 1 %"]
    ee_hdr = "EE [mm] " + "/".join(arms)
    w_ee = max(15, len(ee_hdr))
    hdr = (f"{'planner':<30} {'success':>7} {'time[s]':>7} {'cpu[s]':>6} {'Cspace':>6} "
           f"{'1st sol':>7} {ee_hdr:>{w_ee}} {'joint[rad]':>10} {'min clr[mm]':>11} "
           f"{'obst/arm-arm/self':>19} {'violating':>9}")
    lines += [hdr, "-" * len(hdr)]
    notes = []
    for p in cell["planners"].values():
        ee = "/".join(_f(v, ".0f") for v in p["ee_length_mm"])
        succ = f"{p['successes']}/{p['runs_total']}"
        kinds = "/".join(_f(p["min_clearance_by_kind_mm"].get(k), ".1f") for k in PAIR_KINDS)
        lines.append(
            f"{p['label']:<30} {succ:>7} {_f(p['median_time_s'], '.2f'):>7} "
            f"{_f(p['median_cpu_s'], '.2f'):>6} {_f(p.get('cspace_s'), '.2f'):>6} "
            f"{_f(p['median_first_solution_s'], '.3f'):>7} {ee:>{w_ee}} "
            f"{_f(p['joint_length_rad'], '.2f'):>10} {_f(p['min_clearance_mm'], '.1f'):>11} "
            f"{kinds:>19} {p['violations']:>5}/{p['checked_paths']:<3}")
        failed = [r for r in p["runs"] if not r["solved"]]
        if failed:
            why: dict[str, int] = {}
            for r in failed:
                key = r.get("status") or "failed"
                if r.get("status") == "Invalid goal" or r.get("path_joins_start_goal") is False:
                    key += " (no path joining start and goal)"
                why[key] = why.get(key, 0) + 1
            notes.append(f"   {p['label']}: {len(failed)} failed: "
                         + ", ".join(f"{k} x{v}" for k, v in why.items()))
    return "\n".join(lines + notes)


# -- main -------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=None,
                    help="OMPL seeds per planner (default 10; 2 with --quick)")
    ap.add_argument("--time-limit", type=float, default=None,
                    help="OMPL time limit per run [s] (default 5; 1 with --quick)")
    ap.add_argument("--reps", type=int, default=None,
                    help="ssvplan timing repetitions (default 3; 1 with --quick)")
    ap.add_argument("--jobs", type=int, default=2, help="OMPL runs in parallel (processes)")
    ap.add_argument("--ao", default="aorrtc",
                    help="asymptotically optimal OMPL planner(s): aorrtc, bitstar, "
                         "aorrtc,bitstar or none (default aorrtc)")
    ap.add_argument("--no-fine", action="store_true",
                    help="skip the runs at the fine check resolution (0.1 %%)")
    ap.add_argument("--cell", action="append", default=None,
                    help="example1, example2, ur5_pair or a scenario TOML (repeatable)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: ur5_pair only, 2 seeds, 1 s, one ssvplan repetition")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    args = ap.parse_args(argv)
    quick = {"seeds": 2, "time_limit": 1.0, "reps": 1}
    full = {"seeds": 10, "time_limit": 5.0, "reps": 3}
    for k, v in (quick if args.quick else full).items():
        if getattr(args, k) is None:
            setattr(args, k, v)
    if args.quick:
        args.no_fine = True
        args.cell = args.cell or ["ur5_pair"]
    if args.seeds < 1 or args.time_limit <= 0 or args.reps < 1:
        ap.error("--seeds and --reps must be >= 1 and --time-limit > 0")
    ao_list = [a.strip().lower() for a in args.ao.split(",") if a.strip()]
    if ao_list == ["none"]:
        ao_list = []
    elif not ao_list or any(a not in AO_LABELS for a in ao_list):
        ap.error(f"--ao: choose from {', '.join(AO_LABELS)} (comma-separated), got {args.ao!r}")

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    import importlib.util

    if importlib.util.find_spec("ompl") is None:
        print("bench_peers: OMPL is not installed; pip install 'ompl>=2.0' (or .[bench])",
              file=sys.stderr)
        return 2
    # the OMPL objects live only in the forked planning processes (fresh RNG seeds there)
    cells = cells_from_args(args.cell) if args.cell else default_cells()
    seeds = list(range(1, args.seeds + 1))
    doc: dict = {
        "benchmark": "bench_peers/1",
        "config": {
            "seeds": seeds, "time_limit_s": args.time_limit, "ssvplan_repetitions": args.reps,
            "jobs": args.jobs, "ao_planners": [AO_LABELS[a] for a in ao_list],
            "quick": args.quick,
            "ompl_version": _dist_version("ompl"),
            "resolutions": [DEFAULT_RESOLUTION] + ([] if args.no_fine else [FINE_RESOLUTION]),
            "recheck": {"max_body_motion_between_samples_mm": RECHECK_STEP * 1e3,
                        "min_samples_per_segment": RECHECK_MIN_SAMPLES,
                        "distance": "coal via pinocchio.computeDistances; worst sample "
                                    "cross-checked with planner.ssv",
                        "violation": "min distance < clearance - 1e-9 m"},
            "cpus": os.cpu_count(),
        },
        "cells": {},
        "skipped": {},
    }
    t_all = time.perf_counter()
    for label, scn, source in cells:
        if scn is None:
            doc["skipped"][label] = source
            log(f"{label}: skipped, {source}")
            continue
        log(f"{label}: ssvplan ({source})")
        fresh, cached, model = run_ssvplan(scn, args.reps, log)
        _MODELS[label] = model
        n_arms = len(model.robots)
        planners = {
            "ssvplan": summarize(fresh["label"], fresh["runs"], n_arms,
                                 {k: fresh[k] for k in ("cspace_s", "episodes", "repetitions")}),
            "ssvplan_cached": summarize(cached["label"], cached["runs"], n_arms,
                                        {k: cached[k] for k in ("cspace_s", "repetitions")}),
        }
        variants = []
        for planner in ["rrtconnect", *ao_list]:
            simplify = planner == "rrtconnect"
            name = "RRTConnect+simplify" if simplify else AO_LABELS[planner]
            variants.append((planner, planner, DEFAULT_RESOLUTION, simplify, f"OMPL {name} 1%"))
            if not args.no_fine:
                variants.append((f"{planner}_fine", planner, FINE_RESOLUTION, simplify,
                                 f"OMPL {name} 0.1%"))
        for key, planner, res, simplify, plabel in variants:
            t0 = time.perf_counter()
            runs = run_ompl(label, planner, seeds, res, args.time_limit, simplify, args.jobs)
            planners[key] = summarize(plabel, runs, n_arms, {
                "planner": planner, "resolution": res, "simplified": simplify,
                "median_state_checks": statistics.median(r["state_checks"] for r in runs)})
            s = planners[key]
            log(f"  {plabel}: {s['successes']}/{len(runs)} solved, "
                f"{s['violations']}/{s['checked_paths']} violating, "
                f"{time.perf_counter() - t0:.1f} s wall")
        doc["cells"][label] = {
            "source": source,
            "arms": model.names,
            "arm_types": [s.arm for s in scn.robots],
            "dof": model.nq,
            "pairs": model.n_pairs,
            "obstacles": len(scn.obstacles),
            "clearance_mm": model.clearance * 1e3,
            "composite_extent_rad": float(np.linalg.norm(model.upper - model.lower)),
            "planners": planners,
        }
    doc["total_wall_s"] = time.perf_counter() - t_all
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        for name, cell in doc["cells"].items():
            print(format_table(name, cell))
            print()
        for name, why in doc["skipped"].items():
            print(f"== {name}: skipped, {why}")
        print(f"total wall time {doc['total_wall_s']:.0f} s")
    return 0


def _dist_version(name: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


if __name__ == "__main__":
    sys.exit(main())
