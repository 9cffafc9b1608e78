#!/usr/bin/env python3
"""Peer benchmark: ssvplan against OMPL planning all arms as one robot.

Usage::

    python scripts/bench_peers.py [--seeds 10] [--time-limit 5] [--jobs 2] [--json]
    python scripts/bench_peers.py --quick            # smoke run (one cell, 2 seeds)
    python scripts/bench_peers.py --ao aorrtc,bitstar --cell ur5_pair --cell my.toml
    python scripts/bench_peers.py --cell cross_wait --executions 200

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
Self pairs of arms whose capsules are fitted to their meshes (UR, Panda) are judged as
the planner judges them: where two capsules come closer than the clearance, on the
links' hulls and then their URDF meshes (``CapsuleBodies.self_distances``); the capsule
figure is reported beside it (``min_self_capsule_distance_mm``). OMPL plans with the
capsules alone, which is stricter, so this only relaxes the re-check, for everybody.
OMPL's state validity checker evaluates them with coal, through one Pinocchio
model of all arms (``pinocchio.computeDistances``, about 25 us per state).

Dense independent re-check of every returned path: linear interpolation in
the composite joint space with, per segment, ``max(200, ceil(B / 1 mm))``
samples, where B bounds how far any point of any capsule moves along the
segment (``sum_j |dq_j| * MotionBounds.lever_arms[j, k]``, a certified bound), so
between two samples no body moves by more than 1 mm; the distances are
computed with coal, and the worst sample is cross-checked with the exact SSV
kernels of :mod:`planner.ssv`. ssvplan's composite path is the lockstep
replay (arm i at step ``min(t, len_i - 1)``) of its rows per tick
(``ArmPath.q``, the waits of its nominal schedule included). A path *violates* the clearance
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

Cells: Examples 1 and 2 (shipped), the UR5 pair (built here) and the cells of
ssvplan's coordination-in-time tests (``tests/scenarios/*.toml``, read as data):
``cross_wait`` (two arms whose tasks cross: one must wait), ``deadlock_between``
(one arm's goal near the other's path), ``table4`` (four six-axis arms around a
table with a table-top obstacle) and ``ur5_panda`` (a UR5 and a Panda; ``auto``
ends with prioritised planning). ssvplan always plans with its default
coordination method, ``coordination="auto"`` (the paper's phase 2 with an
episode cap, then scheduling, then prioritised planning), passed explicitly
because some of those files pin ``"paper"`` for other tests; per cell the table
and the JSON give the method ``auto`` ended with, the makespan in ticks (seconds
once ssvplan times its trajectories), the number of dependencies and whether
the plan is delay-robust.

Delay test (``--executions N``, default 100): N random executions of each path,
the same random stream (``numpy.random.default_rng(DELAY_SEED)``, fresh per
path) for every planner: per arm and segment a duration uniform in 0.2..2 and,
before leaving each waypoint, a pause (none with probability 1/2, else
exponential with mean 1.5), in continuous time. ssvplan's arms follow their
waypoints (``ArmPath.waypoints``) and leave a waypoint only once its
dependencies hold (the other arm has reached the waypoint named); OMPL's
composite path gives each arm its own waypoint sequence (its component of the
path's states, consecutive duplicates dropped), executed with no constraint at
all: that is how a delayed arm behaves when nothing synchronises the arms. (The
delay test runs on RRTConnect+simplify at 0.1 %, or at 1 % with ``--no-fine``.)
Each execution is replayed densely: sample times at every event and, in
between, so many that no point of any body moves more than 2 mm from one sample
to the next (the lever-arm bound above); every capsule pair of two arms is
measured in numpy (bounding spheres, then exact segment distances), and every
pair within clearance + 2 mm again with coal, whose distance counts. An
execution *stays clear* when no arm-arm distance falls below ``clearance - 1e-6
m``. Only arm-arm pairs are replayed: an arm's distances to the obstacles and to
itself depend on its path, not on its timing, and the dense re-check above
already covers them. ssvplan's plan is also replayed without its dependencies,
for contrast (the figure shows whether they are needed). JSON: per cell
``delay_clear_share`` (ssvplan and OMPL), and at the top level
``schedule_success`` (cells ssvplan coordinates with ``auto``),
``ompl_success`` (cells where RRTConnect at 0.1 % solves at least 8 of 10
seeds, i.e. 80 % of the seeds run), ``cells_total``,
``ssvplan_delay_clear_share_min``, ``ompl_delay_collisions`` (colliding
executions over all cells and solved seeds), ``ompl_delay_executions``,
``target_ssvplan_covers_ompl``, ``target_delay_clear`` and ``target_met``.

Cycle times (``--rate``, default 250 Hz; 0 skips them): ssvplan's plan timed by
:func:`planner.trajectory.time_plan` (``timing="optimal"``: certified shortcuts of its
composite path, parabolic blends, TOPP-RA at ``LIMIT_MARGIN`` (98 %) of every joint's
velocity and acceleration limit, every sample chord certified), and every solved OMPL
path (every variant run, its returned path as is) timed by
:func:`planner.trajectory.timing.optimal_timing` with the same blends, TOPP-RA, limits
and rate but nothing certified (``space=None``), in its worker process. Every timed
trajectory, ssvplan's and OMPL's alike, is then checked densely by the path re-check's
checker: its samples joined linearly, every chord sampled so that no body moves more
than 1 mm (at least one sample per chord instead of 200), every pair of every kind
against the clearance; and its velocities (finite differences of the samples) and
accelerations against the real limits. (A blend of an OMPL path leaves its checked
straight segments: only this check sees where it cuts a corner into a collision.) Per
planner: ``cycle_time_s`` (ssvplan: its trajectory; OMPL: the median over the solved
seeds), ``cycle_time_clear_s`` (the median over the timed trajectories that stay clear),
``trajectory_violations`` of ``checked_trajectories``; per cell the same per planner,
``best_ompl_planner`` (the smallest OMPL ``cycle_time_s``), ``cycle_over_best_ompl``
(ssvplan's cycle time over it), ``cycle_over_best_clear_ompl`` (over the best
``cycle_time_clear_s``), ``solo_cycle_s`` (:func:`planner.trajectory.solo_cycle_times`:
every arm's own optimal motion with the other arms absent), ``coordination_overhead``
(the cycle time over the slowest arm's solo cycle, the physical limit of any coordinated
plan) and ``tasks_independent``: the arms' solo trajectories started together stay clear
of each other (then nothing needs coordinating; the overhead target applies to those
cells). Top level: ``cycle_over_best_ompl`` (worst cell), ``coordination_overhead_max``
(and over the independent cells), ``ssvplan_trajectory_violations``,
``ompl_trajectory_violations``, ``target_cycle_over_best_ompl`` (ratio <= 1 on every
cell OMPL times, ssvplan's trajectories all checked and clear),
``target_coordination_overhead`` (reported on every cell, < 1.25 on independent ones)
and ``target_trajectory_met``.

Known OMPL 2.0.1 behaviour handled here: when the straight start-goal motion
is valid, AORRTC logs "Zero-length path found", returns the status "Invalid
goal" and a two-state path goal -> goal, while ``haveExactSolutionPath()``
is true; such a run counts as a failure (a path must join the start to the
goal). BIT* (``--ao bitstar``) solves those cells.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_REPO = Path(__file__).resolve().parents[1]
if str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))

from planner.coordination import plan as ssv_plan  # noqa: E402
from planner.coordination import prepare_cell  # noqa: E402
from planner.coordination.executions import (  # noqa: E402
    Gate,
    along,
    execute,
    gates_of,
    progress,
    random_timing,
)
from planner.errors import PlannerError  # noqa: E402
from planner.ssv import Capsule  # noqa: E402
from planner.trajectory.composite import drop_repeats  # noqa: E402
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
#: Delay test: random executions per path (``--executions``).
DELAY_EXECUTIONS = 100
#: Delay test: seed of the random timings (the same stream for every planner's paths).
DELAY_SEED = 2026
#: Delay test replay: largest motion of any body point between two samples [m].
DELAY_STEP = 2e-3
#: Delay test replay: capsule pairs closer than clearance + this are measured with coal [m].
DELAY_COAL_BAND = 2e-3
#: Delay test: an execution stays clear at a distance >= clearance - this [m].
DELAY_TOL = 1e-6
#: Delay test replay: samples evaluated at once.
DELAY_CHUNK = 1024
#: ssvplan's coordination method here: the default (some cells pin "paper" for tests).
SSV_COORDINATION = "auto"
#: Coordination figures of ssvplan's plan, in both ssvplan entries of a cell.
SSV_KEYS = ("cspace_s", "episodes", "repetitions", "coordination_requested", "coordination",
            "status", "failure", "makespan_ticks", "n_dependencies", "dependencies",
            "delay_robust", "waypoints")
#: OMPL solves a cell when it solves at least this share of the seeds (8 of 10).
OMPL_SOLVES_SHARE = 0.8
#: Cycle times: sample rate of every timed trajectory [Hz] (``--rate``).
TRAJECTORY_RATE = 250.0
#: Cycle times: a trajectory exceeds a joint limit above this share of it [-].
LIMIT_TOL = 1.0 + 1e-6
#: Cycle times: target of ``cycle_over_best_ompl`` (every cell), at most.
TARGET_CYCLE_RATIO = 1.0
#: Cycle times: target of ``coordination_overhead`` where the tasks are independent, below.
TARGET_OVERHEAD = 1.25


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


#: The coordination-in-time cells (the test cells of ssvplan's delay-robustness tests):
#: label -> what they exercise. Read from :data:`COORDINATION_CELL_DIR` (scenario data
#: only; nothing of the test tree is imported).
COORDINATION_CELLS = {
    "cross_wait": "two arms whose tasks cross: one must wait",
    "deadlock_between": "one arm's goal near the other's path",
    "table4": "four six-axis arms around a table, a table-top obstacle",
    "ur5_panda": "a UR5 and a Panda; auto ends with prioritised planning",
}
COORDINATION_CELL_DIR = _REPO / "tests" / "scenarios"


def default_cells() -> list[tuple[str, Scenario | None, str]]:
    """(label, scenario or None, source note) of every default cell.

    Examples 1 and 2, the UR5 pair and the coordination cells of :data:`COORDINATION_CELLS`.
    """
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
    for name, what in COORDINATION_CELLS.items():
        path = COORDINATION_CELL_DIR / f"{name}.toml"
        if path.is_file():
            out.append((name, load_scenario(path),
                        f"{path.relative_to(_REPO)} ({what})"))
        else:
            out.append((name, None, f"not available ({path} missing)"))
    return out


def cells_from_args(names: list[str]) -> list[tuple[str, Scenario | None, str]]:
    """Cells named on the command line: a label of :func:`default_cells` or a TOML path."""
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
        # per arm, its own self pairs (judging self pairs as the planner does: see
        # mesh_self_distance)
        self.self_by_arm = []
        for i, r in enumerate(self.robots):
            own = [(gids[i][a], gids[i][b]) for a, b in self_collision_pairs(r)]
            self.self_by_arm.append(self._geometry(geom, own) if own else (None, None))
        self.pair_names = {k: [(geom.geometryObjects[a].name, geom.geometryObjects[b].name)
                               for a, b in v] for k, v in kinds.items()}
        self.pair_counts = {k: len(v) for k, v in kinds.items()}
        self.n_pairs = len(pairs)
        self.levers = [motion_bounds(r).lever_arms for r in self.robots]
        # joint limits of the timing (all arms, arm order), the same for every planner
        self.vel = self.acc = None
        self.limits_error: str | None = None
        try:
            from planner.trajectory import arm_limits

            lims = [arm_limits(scn, i, spec, ca.robot)
                    for i, (spec, ca) in enumerate(zip(scn.robots, cell.arms, strict=True))]
            self.vel = np.concatenate([lim.velocity for lim in lims])
            self.acc = np.concatenate([lim.acceleration for lim in lims])
        except Exception as exc:  # noqa: BLE001 - e.g. a URDF without velocity limits
            self.limits_error = f"{type(exc).__name__}: {exc}"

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

    @property
    def refined_self(self) -> bool:
        """Whether some arm's self pairs are judged on its meshes (fitted capsules)."""
        return any(getattr(a.bodies, "refined", False) for a in self.cell.arms)

    @property
    def refine_below(self) -> float:
        """Capsule self distance [m] below which those arms' meshes decide (>= clearance)."""
        return max([self.clearance] + [a.bodies.refine_below for a in self.cell.arms
                                       if getattr(a.bodies, "refined", False)])

    def mesh_self_distance(self, q: np.ndarray) -> float:
        """Smallest self-pair distance [m] at ``q`` as the planner judges it.

        Arms with fitted capsules: capsules, then hulls, then coal on the URDF meshes
        wherever the capsules are closer than the clearance
        (:meth:`planner.world.bodies.CapsuleBodies.self_distances`, cross-checked with coal
        in tests/test_self_pairs_exr.py); other arms: their capsules (coal).
        """
        best = math.inf
        self.pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        for arm, qi, (g, gd) in zip(self.cell.arms, self.split(np.asarray(q, float)[None]),
                                    self.self_by_arm, strict=True):
            bodies = arm.bodies
            if getattr(bodies, "refined", False):
                bodies.refine_below = max(bodies.refine_below, self.clearance)
                d = bodies.self_distances(qi)
                best = min(best, float(d.min()) if d.size else math.inf)
            elif g is not None:
                self.pin.updateGeometryPlacements(self.model, self.data, g, gd)
                k = self.pin.computeDistances(g, gd)
                best = min(best, gd.distanceResults[k].min_distance)
        return best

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
            bodies = self.cell.arms[i].bodies
            if getattr(bodies, "refined", False):  # as the planner judges them
                bodies.refine_below = max(bodies.refine_below, self.clearance)
                d = bodies.self_distances(qs[i])
            else:
                d = pair_distances(s, rad, s, rad, self_collision_pairs(r))
            if d.size:
                best = min(best, float(d.min()))
            for j in range(i + 1, len(self.robots)):
                best = min(best, float(pair_distances(s, rad, *segs[j]).min()))
        return best

    def densify(self, path: np.ndarray,
                min_samples: int = RECHECK_MIN_SAMPLES) -> np.ndarray:
        """Dense linear interpolation of a composite path (see the module docstring).

        Per segment ``max(min_samples, ceil(B / RECHECK_STEP))`` samples, B the lever-arm
        bound of the segment's body motion (a timed trajectory's samples are already
        close: it passes ``min_samples=1``, so only the 1 mm bound counts).
        """
        path = np.asarray(path, dtype=float)
        if len(path) < 2:
            return path.copy()
        dq = np.abs(np.diff(path, axis=0))
        bound = np.zeros(len(dq))
        for d, lev in zip(self.split(dq), self.levers, strict=True):
            if lev.size:
                bound = np.maximum(bound, (d @ lev).max(axis=1))
        counts = np.maximum(min_samples, np.ceil(bound / RECHECK_STEP)).astype(int)
        counts = np.maximum(counts, 1)
        seg = np.repeat(np.arange(len(dq)), counts)
        s = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) / \
            np.repeat(counts, counts)
        out = path[seg] + s[:, None] * (path[seg + 1] - path[seg])
        return np.concatenate([out, path[-1:]])

    def recheck(self, path: np.ndarray, min_samples: int = RECHECK_MIN_SAMPLES) -> dict:
        """Dense re-check and lengths of a composite path (``min_samples``: see densify)."""
        t0 = time.perf_counter()
        dense = self.densify(path, min_samples)
        best = {k: (math.inf, 0, 0) for k in self.by_kind}
        capsule_self = math.inf
        for i, q in enumerate(dense):
            for kind, (d, k) in self.kind_distances(q).items():
                if kind == "self":
                    capsule_self = min(capsule_self, d)
                    if self.refined_self and d < self.refine_below:
                        d = self.mesh_self_distance(q)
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
            "min_self_capsule_distance_mm": capsule_self * 1e3,
            "closest_pair": list(self.pair_names[worst][best_k]),
            "closest_at_fraction": best_i / max(len(dense) - 1, 1),
            "violates": bool(dmin < self.clearance - VIOLATION_TOL),
            "ee_length_mm": [v * 1e3 for v in ee],
            "joint_length_rad": joint,
            "recheck_s": time.perf_counter() - t0,
        }


# -- cycle times ------------------------------------------------------------------------
def check_trajectory(model: CellModel, t: np.ndarray, q: np.ndarray,
                     qdd: np.ndarray | None = None) -> dict:
    """Dense check of a timed composite trajectory: its samples joined linearly.

    The distances are those of :meth:`CellModel.recheck` (every pair of every kind, coal,
    the worst sample cross-checked with planner.ssv) along the chords between the samples,
    each sampled so densely that no body moves more than :data:`RECHECK_STEP` (one sample
    per chord at least, not 200: the chords are already short); the trajectory *violates*
    the clearance as a path does. The joint limits are checked on the samples themselves:
    velocities by finite differences (independent of what the timing reports), and, when
    ``qdd`` is given, the accelerations the timing reports, each as a share of the real
    limits (``exceeds_limits`` above :data:`LIMIT_TOL`).
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    chk = model.recheck(q, min_samples=1)
    out = {
        "cycle_time_s": float(t[-1] - t[0]),
        "trajectory_samples": len(t),
        "samples": chk["samples"],
        "min_distance_mm": chk["min_distance_mm"],
        "min_distance_ssv_mm": chk["min_distance_ssv_mm"],
        "min_distance_by_kind_mm": chk["min_distance_by_kind_mm"],
        "min_self_capsule_distance_mm": chk["min_self_capsule_distance_mm"],
        "closest_pair": chk["closest_pair"],
        "violates": chk["violates"],
        "check_s": chk["recheck_s"],
    }
    if model.vel is not None and len(t) > 1:
        dt = np.diff(t)
        step = dt > 1e-6  # the last chord may be a sliver (the end lands off the clock)
        fd = np.abs(np.diff(q, axis=0))[step] / dt[step, None]
        vr = float((fd / model.vel).max()) if fd.size else 0.0
        ar = (float((np.abs(np.asarray(qdd, dtype=float)) / model.acc).max())
              if qdd is not None else None)
        out.update({"max_velocity_ratio": vr, "max_acceleration_ratio": ar,
                    "exceeds_limits": bool(vr > LIMIT_TOL
                                           or (ar is not None and ar > LIMIT_TOL))})
    return out


def time_ompl_path(model: CellModel, path: np.ndarray, rate: float) -> dict:
    """OMPL's composite path timed like ssvplan's and checked densely.

    The same parabolic blends and TOPP-RA at the same limits (:data:`planner.trajectory.
    LIMIT_MARGIN` of every joint's) as :func:`planner.trajectory.time_plan`, but nothing is
    certified (``space=None``): the blends may leave OMPL's straight segments, which only
    the dense check of the timed trajectory sees.
    """
    from planner.errors import PlannerError
    from planner.trajectory.timing import optimal_timing

    if model.vel is None:
        return {"cycle_time_s": None, "failure": model.limits_error}
    q = drop_repeats(path)
    t0 = time.perf_counter()
    try:
        sampled, figures = optimal_timing(None, q, model.vel, model.acc, rate)
    except PlannerError as exc:
        return {"cycle_time_s": None, "failure": str(exc)}
    timing_s = time.perf_counter() - t0
    out = check_trajectory(model, sampled.t, sampled.q, sampled.qdd)
    out.update(figures)
    out.update({"vertices": len(q), "timing_s": timing_s})
    return out


def solo_trajectories(result: object, cell: object, rate: float) -> list[object]:
    """Per arm, its own optimal trajectory with the other arms absent (``Sampled``)."""
    from planner.trajectory import solo_trajectories as library_solo

    return library_solo(result, cell, rate=rate)


def solo_together(model: CellModel, solos: list[object], rate: float) -> dict:
    """The arms' solo trajectories started together, every arm at its own optimal speed.

    On one clock (every ``1 / rate`` s, an arm that has arrived holds its goal), checked
    densely like any trajectory. When they stay clear of each other the arms' tasks are
    *independent*: nothing needs coordinating, and a coordinated plan can match the
    slowest arm's solo cycle (the reading of "the arms' tasks do not block each other"
    behind the overhead target).
    """
    end = max(s.duration for s in solos)
    t = np.arange(int(math.floor(end * rate + 1e-9)) + 1) / rate
    if end - t[-1] > 1e-12:
        t = np.append(t, end)
    q = np.hstack([np.stack([np.interp(t, s.t, s.q[:, j]) for j in range(s.q.shape[1])],
                            axis=1) for s in solos])
    chk = check_trajectory(model, t, q)
    arm_arm = chk["min_distance_by_kind_mm"].get("arm-arm")
    return {"durations_s": [s.duration for s in solos], "cycle_time_s": chk["cycle_time_s"],
            "min_distance_by_kind_mm": chk["min_distance_by_kind_mm"],
            "min_arm_arm_mm": arm_arm,
            "independent": bool(arm_arm is None
                                or arm_arm >= (model.clearance - VIOLATION_TOL) * 1e3)}


def time_ssvplan(result: object, cell: object, model: CellModel, rate: float,
                 log: Callable[[str], None]) -> tuple[dict | None, dict]:
    """The trajectory of ssvplan's plan (:func:`planner.trajectory.time_plan`), checked densely.

    Returns:
        The trajectory figures (None: not coordinated, or no timing), and the cell's
        figures of the arms alone: ``solo_cycle_s`` (:func:`planner.trajectory.
        solo_cycle_times`), ``coordination_overhead`` (the cycle time over the slowest
        arm's solo cycle), ``tasks_independent`` and ``solo_together``.
    """
    from planner.trajectory import solo_cycle_times, time_plan

    cellfig: dict = {"solo_cycle_s": None, "coordination_overhead": None,
                     "tasks_independent": None, "solo_together": None}
    if not result.ok or model.vel is None:
        return None, cellfig
    t0 = time.perf_counter()
    try:
        timed = time_plan(result, cell, timing="optimal", rate=rate)
    except Exception as exc:  # noqa: BLE001 - reported, the rest of the benchmark goes on
        log(f"  ssvplan trajectory: {type(exc).__name__}: {exc}")
        return {"cycle_time_s": None, "failure": f"{type(exc).__name__}: {exc}"}, cellfig
    timing_s = time.perf_counter() - t0
    tr = timed.arms[0].trajectory
    q = np.hstack([a.trajectory.q for a in timed.arms])
    qdd = np.hstack([a.trajectory.qdd for a in timed.arms])
    traj = check_trajectory(model, tr.t, q, qdd)
    traj.update({k: timed.trajectory.get(k) for k in (
        "stops", "blends", "halvings", "vertices", "composite_length_rad",
        "smoothed_length_rad", "stop_and_go_s", "path_source", "search_paths")})
    traj["timing_s"] = timing_s
    if abs(traj["cycle_time_s"] - float(timed.cycle_time_s)) > 1e-9:
        log("  warning: ssvplan's trajectory samples and its cycle_time_s disagree")
    solo = solo_cycle_times(result, cell, rate=rate)
    together = solo_together(model, solo_trajectories(result, cell, rate), rate)
    if max(abs(a - b) for a, b in zip(solo, together["durations_s"], strict=True)) > 1e-6:
        log("  warning: the rebuilt solo trajectories differ from solo_cycle_times")
    slowest = max(solo)
    cellfig.update({
        "solo_cycle_s": solo,
        "coordination_overhead": traj["cycle_time_s"] / slowest if slowest > 0 else None,
        "tasks_independent": together["independent"],
        "solo_together": together,
    })
    return traj, cellfig


# -- delayed executions -----------------------------------------------------------------
def dependencies_of(result: object) -> list[Gate]:
    """The dependencies of an ssvplan :class:`planner.results.PlanResult`, by arm index."""
    return gates_of(result.dependencies, [a.name for a in result.arms])


def arm_waypoints(model: CellModel, path: np.ndarray) -> list[np.ndarray]:
    """Each arm's waypoint sequence along a composite path.

    Its component of the path's states, consecutive duplicates dropped (an arm that does
    not move in a segment of the composite path has no segment there).
    """
    out = []
    for q in model.split(np.asarray(path, dtype=float)):
        keep = np.ones(len(q), dtype=bool)
        keep[1:] = np.any(q[1:] != q[:-1], axis=1)
        out.append(q[keep])
    return out


def segment_distances(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray,
                      q2: np.ndarray) -> np.ndarray:
    """Distances between segments p1-q1 and p2-q2 (broadcast over leading axes), in numpy.

    The closest points of Ericson, *Real-Time Collision Detection*, 5.1.9, zero-length
    segments included; independent of the kernels of :mod:`planner.ssv`.
    """
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    f = np.sum(d2 * r, axis=-1)
    c = np.sum(d1 * r, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    tiny = 1e-24
    a_ok, e_ok = a > tiny, e > tiny
    a_s, e_s = np.where(a_ok, a, 1.0), np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    general = denom > 1e-14 * a * e
    s = np.where(general & a_ok & e_ok,
                 np.clip((b * f - c * e) / np.where(general, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_s
    s = np.where(t < 0, np.clip(-c / a_s, 0.0, 1.0),
                 np.where(t > 1, np.clip((b - c) / a_s, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # degenerate: a point against a segment, or two points
    s = np.where(a_ok, s, 0.0)
    t = np.where(a_ok, t, np.clip(f / e_s, 0.0, 1.0))
    s = np.where(e_ok | ~a_ok, s, np.clip(-c / a_s, 0.0, 1.0))
    t = np.where(e_ok, t, 0.0)
    gap = p1 + d1 * s[..., None] - p2 - d2 * t[..., None]
    return np.sqrt(np.sum(gap * gap, axis=-1))


def _coal_capsule_distance(a0: np.ndarray, a1: np.ndarray, ra: float, b0: np.ndarray,
                           b1: np.ndarray, rb: float) -> float:
    """The (signed) coal distance of two capsules given by their world segments [m]."""
    import coal

    from planner.ssv.coal_backend import capsule_frame

    shapes = []
    for p, q, rad in ((a0, a1, ra), (b0, b1, rb)):
        rot, mid, length = capsule_frame(p, q)
        tf = coal.Transform3s()
        tf.setRotation(rot)
        tf.setTranslation(mid)
        shapes += [coal.Capsule(float(rad), length), tf]
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    req.gjk_tolerance = 1e-10
    return float(coal.distance(*shapes, req, coal.DistanceResult()))


class DelayReplay:
    """Dense replay of executions of per-arm waypoint sequences in one cell.

    Args:
        model: The cell's :class:`CellModel` (robots, motion bounds, clearance).
        waypoints: Per arm, its waypoints (W_a, nq_a) [rad]; between two, the joints
            move linearly.
    """

    def __init__(self, model: CellModel, waypoints: list[np.ndarray]) -> None:
        """Precompute the sampling density of every segment (samples per unit progress)."""
        self.model = model
        self.waypoints = [np.asarray(w, dtype=float) for w in waypoints]
        self.lengths = [len(w) for w in self.waypoints]
        self.density = []
        for w, lev in zip(self.waypoints, model.levers, strict=True):
            if len(w) < 2 or not lev.size:
                self.density.append(np.ones(max(len(w) - 1, 1)))
                continue
            bound = (np.abs(np.diff(w, axis=0)) @ lev).max(axis=1)  # (W-1,) [m]
            self.density.append(np.maximum(1.0, np.ceil(bound / DELAY_STEP)))
        self.max_coal_disagreement = 0.0
        self.samples = 0

    def sample_times(self, fns: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """Sample times of one execution.

        Every event time, and in between so many that no point of any body moves more
        than :data:`DELAY_STEP` from one sample to the next.
        """
        bp = np.unique(np.concatenate([t for t, _ in fns]))
        if len(bp) < 2:
            return bp
        count = np.ones(len(bp) - 1)
        for (ts, ss), dens, n in zip(fns, self.density, self.lengths, strict=True):
            if n < 2:
                continue
            s = np.interp(bp, ts, ss)
            seg = np.clip(np.floor(0.5 * (s[:-1] + s[1:])).astype(int), 0, n - 2)
            count = np.maximum(count, np.ceil(np.abs(np.diff(s)) * dens[seg]))
        count = count.astype(int)
        start = np.repeat(bp[:-1], count)
        span = np.repeat(np.diff(bp) / count, count)
        offset = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        return np.concatenate([start + span * offset, bp[-1:]])

    def configurations(self, fns: list[tuple[np.ndarray, np.ndarray]],
                       t: np.ndarray) -> list[np.ndarray]:
        """Every arm's configurations at times ``t`` (N,) -> per arm (N, nq_a)."""
        return [along(w, np.interp(t, ts, ss))
                for (ts, ss), w in zip(fns, self.waypoints, strict=True)]

    def min_distance(self, reach: list[list[float]], leave: list[list[float]], *,
                     stop_below: float | None = None) -> float:
        """Smallest arm-arm distance [m] over the dense replay of one execution.

        Every pair of capsules of two arms at every sample with numpy; those closer than
        the clearance plus :data:`DELAY_COAL_BAND` again with coal (its distance counts).
        With ``stop_below``, return as soon as coal finds a distance below it.
        """
        m = self.model
        fns = [progress(r, lv) for r, lv in zip(reach, leave, strict=True)]
        times = self.sample_times(fns)
        self.samples += len(times)
        band = m.clearance + DELAY_COAL_BAND
        best = math.inf
        for c0 in range(0, len(times), DELAY_CHUNK):
            t = times[c0:c0 + DELAY_CHUNK]
            caps = []
            for r, q in zip(m.robots, self.configurations(fns, t), strict=True):
                seg, rad = r.capsules_in_world(q)
                rad = np.asarray(rad, dtype=float)
                # bounding spheres: centre, and half the core length plus the radius
                centre = 0.5 * (seg[:, :, 0] + seg[:, :, 1])
                reach_ = 0.5 * np.linalg.norm(seg[:, :, 1] - seg[:, :, 0], axis=-1) + rad
                caps.append((seg, rad, centre, reach_))
            for (sa, ra, ca, ha), (sb, rb, cb, hb) in itertools.combinations(caps, 2):
                gap = ca[:, :, None] - cb[:, None, :]
                lower = (np.sqrt(np.sum(gap * gap, axis=-1))
                         - ha[:, :, None] - hb[:, None, :])  # <= the capsules' distance
                thr = band
                if stop_below is None:  # the exact minimum: no pair whose bound is above it
                    i0 = np.unravel_index(np.argmin(lower), lower.shape)
                    d0 = float(segment_distances(sa[i0[0], i0[1], 0], sa[i0[0], i0[1], 1],
                                                 sb[i0[0], i0[2], 0], sb[i0[0], i0[2], 1])
                               - ra[i0[1]] - rb[i0[2]])
                    thr = max(band, min(best, d0) + 1e-12)
                cand = lower < thr
                if not cand.all():  # each of those is farther than thr (>= band)
                    best = min(best, float(lower[~cand].min()))
                n, ka, kb = np.nonzero(cand)
                if not len(n):
                    continue
                d = segment_distances(sa[n, ka, 0], sa[n, ka, 1], sb[n, kb, 0], sb[n, kb, 1])
                d = d - ra[ka] - rb[kb]
                near = d < band
                if not near.all():
                    best = min(best, float(d[~near].min()))
                order = np.nonzero(near)[0]
                order = order[np.argsort(d[order])]
                for i in order:
                    dn = float(d[i])
                    if stop_below is not None and dn >= stop_below + DELAY_COAL_BAND:
                        best = min(best, dn)
                        break  # ascending: with coal agreeing, none of the rest is below
                    a_, b_ = ka[i], kb[i]
                    dc = _coal_capsule_distance(sa[n[i], a_, 0], sa[n[i], a_, 1], ra[a_],
                                                sb[n[i], b_, 0], sb[n[i], b_, 1], rb[b_])
                    self.max_coal_disagreement = max(self.max_coal_disagreement,
                                                     abs(dc - dn))
                    best = min(best, dc)
                    if stop_below is not None and dc < stop_below:
                        return best
        return best


def delay_test(model: CellModel, waypoints: list[np.ndarray], deps: list[Gate],
               executions: int, *, stop_at_first: bool = False) -> dict:
    """Replay ``executions`` random executions of per-arm waypoints that keep ``deps``.

    The timings come from ``np.random.default_rng(DELAY_SEED)``, fresh for every call, so
    every planner's paths meet the same random stream. An execution *stays clear* when its
    smallest arm-arm distance is at least ``clearance - DELAY_TOL``; one whose dependencies
    deadlock does not. With ``stop_at_first`` an execution's replay ends at its first
    collision (its distance is then no minimum).
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(DELAY_SEED)
    replay = DelayReplay(model, waypoints)
    limit = model.clearance - DELAY_TOL
    dists = []
    deadlocked = 0
    for _ in range(executions):
        dur, pause = random_timing(rng, replay.lengths)
        try:
            reach, leave = execute(replay.lengths, deps, dur, pause)
        except PlannerError:  # a deadlock: never with a delay-robust plan; counts as not clear
            deadlocked += 1
            continue
        dists.append(replay.min_distance(reach, leave,
                                         stop_below=limit if stop_at_first else None))
    clear = sum(d >= limit for d in dists)
    out = {
        "executions": executions,
        "clear": int(clear),
        "colliding": int(executions - clear),
        "clear_share": clear / executions if executions else None,
        "dependencies": len(deps),
        "deadlocked": deadlocked,
        "samples": replay.samples,
        "max_numpy_coal_disagreement_mm": replay.max_coal_disagreement * 1e3,
        "time_s": time.perf_counter() - t0,
    }
    if not stop_at_first:
        out["min_distance_mm"] = min(dists) * 1e3 if dists else None
    return out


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


def run_ssvplan(scn: Scenario, reps: int, log: Callable[[str], None],
                executions: int = 0, rate: float = 0.0) -> tuple[dict, dict, CellModel]:
    """Plan with ssvplan ``reps`` times (fresh Cspaces) and with cached Cspaces.

    With the default coordination method (:data:`SSV_COORDINATION`, passed explicitly:
    some cells pin another one for their own tests); then the delay test of the plan
    (``executions`` random executions that keep its dependencies, and the same without
    them, for contrast); with ``rate`` > 0 the timed trajectory of the plan (its run's
    ``trajectory``, checked densely) and the cell's solo figures (:func:`time_ssvplan`).
    """
    runs, cached_runs = [], []
    res = cell = None
    _warm_up(scn)
    for rep in range(reps):
        c0 = time.process_time()
        cell = prepare_cell(scn)
        res = ssv_plan(scn, "lpa", cell=cell, coordination=SSV_COORDINATION)
        cpu = time.process_time() - c0
        t = res.timing
        runs.append({"cspace_s": t["cspace_s"], "setup_s": t["setup_s"],
                     "phase1_s": t["phase1_s"], "phase2_s": t["phase2_s"],
                     "time_s": t["cspace_s"] + t["phase1_s"] + t["phase2_s"], "cpu_s": cpu})
        log(f"  ssvplan rep {rep + 1}/{reps}: {res.status} ({res.coordination}), "
            f"{runs[-1]['time_s']:.2f} s (Cspace {t['cspace_s']:.2f} s, {res.episodes} "
            f"episodes, makespan {res.makespan_ticks} ticks)")
    from planner.cspace.cache import CspaceCache

    with tempfile.TemporaryDirectory(prefix="bench_peers_cache_") as tmp:
        cache = CspaceCache(Path(tmp))
        prepare_cell(scn, cache=cache)  # fill
        for _ in range(reps):
            c0 = time.process_time()
            c2 = prepare_cell(scn, cache=cache)
            r2 = ssv_plan(scn, "lpa", cell=c2, coordination=SSV_COORDINATION)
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
    solo: dict = {"solo_cycle_s": None, "coordination_overhead": None,
                  "tasks_independent": None, "solo_together": None}
    if rate > 0:
        traj, solo = time_ssvplan(res, cell, model, rate, log)
        if traj is not None:
            chk["trajectory"] = traj
            if traj.get("cycle_time_s") is not None:
                st = solo["solo_together"]
                log(f"  ssvplan trajectory: cycle {traj['cycle_time_s']:.3f} s, slowest arm "
                    f"alone {max(solo['solo_cycle_s']):.3f} s (overhead "
                    f"{solo['coordination_overhead']:.3f}; solo trajectories together: "
                    f"arm-arm {_f(st['min_arm_arm_mm'], '.1f')} mm), dense check "
                    f"{'VIOLATES' if traj['violates'] else 'clear'} "
                    f"({traj['min_distance_mm']:.2f} mm), {traj['timing_s']:.1f} s")
    deps = dependencies_of(res)
    base = {"kind": "ssvplan", "deterministic": True, "algorithm": res.algorithm,
            "episodes": res.episodes, "repetitions": runs, "runs": [chk],
            "coordination_requested": SSV_COORDINATION, "coordination": res.coordination,
            "status": res.status, "failure": res.failure.message if res.failure else None,
            "makespan_ticks": res.makespan_ticks, "n_dependencies": len(deps),
            "dependencies": list(res.dependencies), "delay_robust": bool(res.delay_robust),
            "waypoints": [len(a.path.waypoints) for a in res.arms], **solo}
    delay = without = None
    if res.ok and executions > 0:
        waypoints = [np.asarray(a.path.waypoints) for a in res.arms]
        delay = delay_test(model, waypoints, deps, executions)
        without = delay_test(model, waypoints, [], executions, stop_at_first=True)
        log(f"  ssvplan delay test: {delay['clear']}/{executions} executions clear "
            f"(closest {_f(delay['min_distance_mm'], '.2f')} mm; without its "
            f"{_dependencies(len(deps))} {without['clear']}/{executions}), "
            f"{delay['time_s'] + without['time_s']:.1f} s")
    fresh = dict(base, label="ssvplan (LPA*)",
                 cspace_s=statistics.median(r["cspace_s"] for r in runs),
                 delay=delay, delay_without_dependencies=without,
                 delay_clear_share=delay["clear_share"] if delay else None)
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
    executions: int = 0  # delay test: random executions of the solution path
    rate: float = 0.0  # cycle time: sample rate of the timed solution path (0: not timed)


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
    if task.rate > 0:
        # timed like ssvplan's trajectory (same blends, TOPP-RA, limits), checked densely
        out["trajectory"] = time_ompl_path(m, path, task.rate)
    if task.executions > 0:
        # each arm its own waypoints, its own random timing, no synchronisation
        out["delay"] = delay_test(m, arm_waypoints(m, path), [], task.executions,
                                  stop_at_first=True)
    return out


def run_ompl(cell_key: str, planner: str, seeds: list[int], resolution: float,
             time_limit: float, simplify: bool, jobs: int, executions: int = 0,
             rate: float = 0.0) -> list[dict]:
    """All seeds of one OMPL planner, one fresh process per run, ``jobs`` at a time.

    With ``executions`` > 0 each solution also gets the delay test, and with ``rate`` > 0
    its timed trajectory (:func:`time_ompl_path`), in its process.
    """
    tasks = [OmplTask(cell_key, planner, s, resolution, time_limit, simplify, executions,
                      rate) for s in seeds]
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
    out.update(trajectory_summary(ok))
    if extra:
        out.update(extra)
    return out


def trajectory_summary(ok: list[dict]) -> dict:
    """Cycle-time figures of a planner over its solved runs' timed trajectories."""
    timed = [r["trajectory"] for r in ok if r.get("trajectory")]
    cyc = [d["cycle_time_s"] for d in timed if d.get("cycle_time_s") is not None]
    chk = [d for d in timed if "violates" in d]
    lim = [d for d in chk if "max_velocity_ratio" in d]
    clear = [d["cycle_time_s"] for d in chk if not d["violates"]]

    def med(vals: list[float]) -> float | None:
        return statistics.median(vals) if vals else None

    def worst(key: str) -> float | None:
        vals = [d[key] for d in lim if d.get(key) is not None]
        return max(vals) if vals else None

    return {
        "cycle_time_s": med(cyc),
        "cycle_time_clear_s": med(clear),
        "cycle_time_min_s": min(cyc) if cyc else None,
        "timed_trajectories": len(cyc),
        "timing_failures": len(timed) - len(cyc),
        "trajectory_violations": int(sum(d["violates"] for d in chk)),
        "checked_trajectories": len(chk),
        "trajectory_min_clearance_mm": min((d["min_distance_mm"] for d in chk), default=None),
        "trajectory_min_clearance_by_kind_mm": {
            k: min((d["min_distance_by_kind_mm"][k] for d in chk
                    if k in d["min_distance_by_kind_mm"]), default=None) for k in PAIR_KINDS},
        "trajectory_max_velocity_ratio": worst("max_velocity_ratio"),
        "trajectory_max_acceleration_ratio": worst("max_acceleration_ratio"),
        "trajectory_limit_exceedances": int(sum(d["exceeds_limits"] for d in lim)),
    }


def delay_summary(runs: list[dict], executions: int) -> dict:
    """The delay test over an OMPL planner's solved runs (each path ``executions`` times)."""
    tested = [r["delay"] for r in runs if r.get("delay")]
    n = sum(d["executions"] for d in tested)
    colliding = sum(d["colliding"] for d in tested)
    return {
        "executions_per_path": executions,
        "seed": DELAY_SEED,
        "paths": len(tested),
        "executions": n,
        "colliding": colliding,
        "clear": n - colliding,
        "clear_share": (n - colliding) / n if n else None,
        "paths_with_collisions": sum(d["colliding"] > 0 for d in tested),
        "min_clear_share_per_path": min((d["clear_share"] for d in tested), default=None),
    }


def _f(v: float | None, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def _dependencies(n: int) -> str:
    return f"{n} dependenc{'y' if n == 1 else 'ies'}"


def _yn(v: bool | None) -> str:
    return "-" if v is None else ("yes" if v else "no")


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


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
           f"{'obst/arm-arm/self':>19} {'violating':>9} {'method':>11} {'mksp':>4} "
           f"{'deps':>4} {'delay clr':>9} {'cycle[s]':>8} {'traj viol':>9}")
    lines += [hdr, "-" * len(hdr)]
    notes = []
    for p in cell["planners"].values():
        ee = "/".join(_f(v, ".0f") for v in p["ee_length_mm"])
        succ = f"{p['successes']}/{p['runs_total']}"
        kinds = "/".join(_f(p["min_clearance_by_kind_mm"].get(k), ".1f") for k in PAIR_KINDS)
        deps = p.get("n_dependencies")
        lines.append(
            f"{p['label']:<30} {succ:>7} {_f(p['median_time_s'], '.2f'):>7} "
            f"{_f(p['median_cpu_s'], '.2f'):>6} {_f(p.get('cspace_s'), '.2f'):>6} "
            f"{_f(p['median_first_solution_s'], '.3f'):>7} {ee:>{w_ee}} "
            f"{_f(p['joint_length_rad'], '.2f'):>10} {_f(p['min_clearance_mm'], '.1f'):>11} "
            f"{kinds:>19} {p['violations']:>5}/{p['checked_paths']:<3} "
            f"{p.get('coordination') or '-':>11} {_f(p.get('makespan_ticks'), 'd'):>4} "
            f"{'-' if deps is None else deps:>4} {_pct(p.get('delay_clear_share')):>9} "
            f"{_f(p.get('cycle_time_s'), '.3f'):>8} "
            f"{p.get('trajectory_violations', 0):>5}/{p.get('checked_trajectories', 0):<3}")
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
    ssv = cell["planners"]["ssvplan"]
    if ssv.get("failure"):
        notes.append(f"   ssvplan ({ssv['coordination_requested']}): {ssv['failure']}")
    d, w = ssv.get("delay"), ssv.get("delay_without_dependencies")
    if d:
        notes.append(
            f"   delay test, ssvplan ({ssv['coordination_requested']} -> {ssv['coordination']}"
            f", {'delay-robust' if ssv['delay_robust'] else 'NOT delay-robust'}): "
            f"{d['clear']}/{d['executions']} random executions keeping its "
            f"{_dependencies(d['dependencies'])} stay clear (closest "
            f"{_f(d.get('min_distance_mm'), '.2f')} mm); without them "
            f"{w['clear']}/{w['executions']}")
    if cell.get("coordination_overhead") is not None:
        st = cell["solo_together"]
        best = cell.get("best_ompl_planner")
        notes.append(
            f"   cycle time: ssvplan {_f(ssv.get('cycle_time_s'), '.3f')} s, best OMPL: "
            + (f"{cell['planners'][best]['label']} {cell['best_ompl_cycle_time_s']:.3f} s "
               f"(ratio {cell['cycle_over_best_ompl']:.3f})" if best else "-")
            + f"; slowest arm alone {max(cell['solo_cycle_s']):.3f} s (solo "
            + "/".join(f"{v:.3f}" for v in cell["solo_cycle_s"])
            + f" s), coordination overhead {cell['coordination_overhead']:.3f}; the solo "
            f"trajectories together: arm-arm {_f(st['min_arm_arm_mm'], '.1f')} mm, tasks "
            f"{'independent' if st['independent'] else 'block each other'}")
    for key, p in cell["planners"].items():
        od = p.get("delay")
        if od and not key.startswith("ssvplan"):
            notes.append(
                f"   delay test, {p['label']} (arms unsynchronised): "
                f"{od['clear']}/{od['executions']} executions stay clear over {od['paths']} "
                f"paths ({od['colliding']} collide; paths with a collision: "
                f"{od['paths_with_collisions']})")
    return "\n".join(lines + notes)


def format_summary(doc: dict) -> str:
    """One line per cell: ssvplan and OMPL's RRTConnect (the delay-tested variant)."""
    key = doc["ompl_success_planner"]
    w = max([4] + [len(n) for n in doc["cells"]])
    hdr = (f"{'cell':<{w}} | {'ssvplan':>7} {'method':>11} {'time[s]':>7} {'mksp':>4} "
           f"{'deps':>4} {'delay clr':>9} | {'OMPL':>5} {'time[s]':>7} {'violating':>9} "
           f"{'delay collide':>13} {'clr share':>9} | {'cycle':>6} {'OMPL':>6} "
           f"{'ratio':>5} {'overhd':>6} {'indep':>5}")
    lines = [f"== summary: ssvplan coordination={SSV_COORDINATION!r}; OMPL = {key} "
             f"(solves a cell at >= {OMPL_SOLVES_SHARE:.0%} of the seeds); "
             f"{doc['config']['executions_per_path']} random executions per path",
             hdr, "-" * len(hdr)]
    for name, cell in doc["cells"].items():
        s, o = cell["planners"]["ssvplan"], cell["planners"].get(key, {})
        od = o.get("delay") or {}
        lines.append(
            f"{name:<{w}} | {'yes' if s['successes'] else 'NO':>7} {s['coordination']:>11} "
            f"{_f(s['median_time_s'], '.2f'):>7} {s['makespan_ticks']:>4} "
            f"{s['n_dependencies']:>4} {_pct(s.get('delay_clear_share')):>9} | "
            f"{o.get('successes', 0):>2}/{o.get('runs_total', 0):<2} "
            f"{_f(o.get('median_time_s'), '.2f'):>7} "
            f"{o.get('violations', 0):>5}/{o.get('checked_paths', 0):<3} "
            f"{od.get('colliding', 0):>6}/{od.get('executions', 0):<6} "
            f"{_pct(od.get('clear_share')):>9} | {_f(s.get('cycle_time_s'), '.3f'):>6} "
            f"{_f(cell.get('best_ompl_cycle_time_s'), '.3f'):>6} "
            f"{_f(cell.get('cycle_over_best_ompl'), '.2f'):>5} "
            f"{_f(cell.get('coordination_overhead'), '.3f'):>6} "
            f"{_yn(cell.get('tasks_independent')):>5}")
    lines.append(
        f"ssvplan coordinates {doc['schedule_success']}/{doc['cells_total']} cells, OMPL solves "
        f"{doc['ompl_success']}; ssvplan on every cell OMPL solves: "
        f"{doc['target_ssvplan_covers_ompl']}; smallest share of ssvplan's delayed executions "
        f"that stay clear: {_pct(doc['ssvplan_delay_clear_share_min'])}; OMPL's delayed "
        f"executions colliding: {doc['ompl_delay_collisions']}/{doc['ompl_delay_executions']}")
    if doc.get("cycle_over_best_ompl") is not None or doc.get("coordination_overhead_max"):
        lines.append(
            f"cycle time over the best OMPL planner's (median over its seeds; every OMPL "
            f"variant, best per cell), worst cell: {_f(doc['cycle_over_best_ompl'], '.3f')} "
            f"({doc['cycle_over_best_ompl_cell']}; target <= {TARGET_CYCLE_RATIO:g}: "
            f"{doc['target_cycle_over_best_ompl']}); timed trajectories violating: ssvplan "
            f"{doc['ssvplan_trajectory_violations']}/{doc['ssvplan_checked_trajectories']}, "
            f"OMPL {doc['ompl_trajectory_violations']}/{doc['ompl_checked_trajectories']}; "
            f"coordination overhead max {_f(doc['coordination_overhead_max'], '.3f')}, on "
            f"independent cells ({', '.join(doc['independent_cells']) or 'none'}) "
            f"{_f(doc['coordination_overhead_max_independent'], '.3f')} (target < "
            f"{TARGET_OVERHEAD:g}: {doc['target_coordination_overhead']})")
    return "\n".join(lines)


def headline(doc: dict, delay_key: str) -> dict:
    """The top-level figures of issue 13 over the cells run."""
    cells = doc["cells"].values()
    ssv_shares = [c["delay_clear_share"]["ssvplan"] for c in cells
                  if c["delay_clear_share"]["ssvplan"] is not None]
    ompl_delay = [c["planners"][delay_key]["delay"] for c in cells
                  if c["planners"][delay_key].get("delay")]
    covers = all(c["ssvplan_coordinated"] for c in cells if c["ompl_solves"])
    share_min = min(ssv_shares) if ssv_shares else None
    delay_ok = (share_min == 1.0
                and len(ssv_shares) == sum(c["ssvplan_coordinated"] for c in cells))
    n_exec = sum(d["executions"] for d in ompl_delay)
    n_col = sum(d["colliding"] for d in ompl_delay)
    # the speed issue's figure: ssvplan's cold wall time over RRTConnect at 0.1 % (per cell)
    cold = {}
    for name, c in doc["cells"].items():
        ssv = c.get("planners", {}).get("ssvplan", {}).get("median_time_s")
        rrt = c.get("planners", {}).get("rrtconnect_fine", {}).get("median_time_s")
        if ssv is not None and rrt:
            cold[name] = ssv / rrt
            c["cold_over_rrtconnect"] = cold[name]
    return {
        "cold_over_rrtconnect": max(cold.values()) if cold else None,
        "cold_over_rrtconnect_cells": cold,
        "cells_total": len(doc["cells"]),
        "schedule_success": sum(c["ssvplan_coordinated"] for c in cells),
        "ompl_success": sum(c["ompl_solves"] for c in cells),
        "ompl_success_planner": delay_key,
        "ssvplan_delay_clear_share_min": share_min,
        "ompl_delay_collisions": n_col,
        "ompl_delay_executions": n_exec,
        "ompl_delay_clear_share": 1 - n_col / n_exec if n_exec else None,
        "target_ssvplan_covers_ompl": bool(covers),
        "target_delay_clear": bool(delay_ok),
        "target_met": bool(covers and delay_ok),
    }


def _limit_margin() -> float | None:
    try:
        from planner.trajectory import LIMIT_MARGIN
    except ImportError:
        return None
    return float(LIMIT_MARGIN)


def cycle_figures(planners: dict, fresh: dict) -> dict:
    """A cell's cycle-time figures: per planner, against the best OMPL one, over the solo."""
    cycles = {k: p.get("cycle_time_s") for k, p in planners.items()}
    ompl = {k: v for k, v in cycles.items() if not k.startswith("ssvplan") and v is not None}
    ompl_clear = {k: p["cycle_time_clear_s"] for k, p in planners.items()
                  if not k.startswith("ssvplan") and p.get("cycle_time_clear_s") is not None}
    ssv = cycles.get("ssvplan")
    best = min(ompl, key=ompl.get) if ompl else None
    best_clear = min(ompl_clear, key=ompl_clear.get) if ompl_clear else None
    return {
        "cycle_time_s": cycles,
        "trajectory_violations": {k: p.get("trajectory_violations")
                                  for k, p in planners.items()},
        "checked_trajectories": {k: p.get("checked_trajectories")
                                 for k, p in planners.items()},
        "best_ompl_planner": best,
        "best_ompl_cycle_time_s": ompl[best] if best else None,
        "cycle_over_best_ompl": ssv / ompl[best] if ssv is not None and best else None,
        "best_clear_ompl_planner": best_clear,
        "cycle_over_best_clear_ompl": (ssv / ompl_clear[best_clear]
                                       if ssv is not None and best_clear else None),
        "solo_cycle_s": fresh.get("solo_cycle_s"),
        "coordination_overhead": fresh.get("coordination_overhead"),
        "tasks_independent": fresh.get("tasks_independent"),
        "solo_together": fresh.get("solo_together"),
    }


def cycle_headline(doc: dict) -> dict:
    """The top-level cycle-time figures and targets over the cells run."""
    cells = doc["cells"]
    ratios = {n: c["cycle_over_best_ompl"] for n, c in cells.items()
              if c.get("cycle_over_best_ompl") is not None}
    over = {n: c["coordination_overhead"] for n, c in cells.items()
            if c.get("coordination_overhead") is not None}
    indep = [n for n, c in cells.items() if c.get("tasks_independent")]
    ssv = [c["planners"]["ssvplan"] for c in cells.values()]
    ompl = [p for c in cells.values() for k, p in c["planners"].items()
            if not k.startswith("ssvplan")]
    ssv_viol = sum(p.get("trajectory_violations") or 0 for p in ssv)
    # every cell with an OMPL cycle time needs ssvplan's, at most the best OMPL one
    with_ompl = [n for n, c in cells.items() if c.get("best_ompl_planner")]
    cycle_ok = (bool(cells) and ssv_viol == 0
                and all(n in ratios and ratios[n] <= TARGET_CYCLE_RATIO + 1e-9
                        for n in with_ompl)
                and all(p.get("checked_trajectories") == 1 for p in ssv))
    over_ok = (bool(cells) and len(over) == len(cells)
               and all(over[n] < TARGET_OVERHEAD for n in indep))
    worst = max(ratios, key=ratios.get) if ratios else None
    return {
        "cycle_over_best_ompl": ratios[worst] if worst else None,
        "cycle_over_best_ompl_cell": worst,
        "cycle_over_best_ompl_cells_above_target": sorted(
            n for n, r in ratios.items() if r > TARGET_CYCLE_RATIO + 1e-9),
        "coordination_overhead_max": max(over.values()) if over else None,
        "coordination_overhead_max_independent": (max(over[n] for n in indep if n in over)
                                                  if any(n in over for n in indep) else None),
        "independent_cells": indep,
        "ssvplan_trajectory_violations": int(ssv_viol),
        "ssvplan_checked_trajectories": int(sum(p.get("checked_trajectories") or 0
                                                for p in ssv)),
        "ompl_trajectory_violations": int(sum(p.get("trajectory_violations") or 0
                                              for p in ompl)),
        "ompl_checked_trajectories": int(sum(p.get("checked_trajectories") or 0
                                             for p in ompl)),
        "trajectory_limit_exceedances": int(sum(p.get("trajectory_limit_exceedances") or 0
                                                for p in ssv + ompl)),
        "target_cycle_over_best_ompl": bool(cycle_ok),
        "target_coordination_overhead": bool(over_ok),
        "target_trajectory_met": bool(cycle_ok and over_ok),
    }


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
                    help="example1, example2, ur5_pair, " + ", ".join(COORDINATION_CELLS)
                         + " or a scenario TOML (repeatable)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: ur5_pair only, 2 seeds, 1 s, one ssvplan repetition, "
                         "20 executions")
    ap.add_argument("--executions", type=int, default=None,
                    help=f"delay test: random executions per path (default "
                         f"{DELAY_EXECUTIONS}; 20 with --quick; 0 skips the test)")
    ap.add_argument("--rate", type=float, default=TRAJECTORY_RATE,
                    help=f"cycle times: sample rate of every timed trajectory [Hz] (default "
                         f"{TRAJECTORY_RATE:g}; 0 skips the cycle times)")
    ap.add_argument("--cspace", choices=["scenario", "full", "lazy"], default="scenario",
                    help="ssvplan's Cspace mode on every cell: each scenario's own (default), "
                         "full or lazy")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    args = ap.parse_args(argv)
    quick = {"seeds": 2, "time_limit": 1.0, "reps": 1, "executions": 20}
    full = {"seeds": 10, "time_limit": 5.0, "reps": 3, "executions": DELAY_EXECUTIONS}
    for k, v in (quick if args.quick else full).items():
        if getattr(args, k) is None:
            setattr(args, k, v)
    if args.quick:
        args.no_fine = True
        args.cell = args.cell or ["ur5_pair"]
    if args.seeds < 1 or args.time_limit <= 0 or args.reps < 1 or args.executions < 0:
        ap.error("--seeds and --reps must be >= 1, --time-limit > 0 and --executions >= 0")
    if not (math.isfinite(args.rate) and args.rate >= 0):
        ap.error("--rate must be >= 0")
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
    if args.cspace != "scenario":
        cells = [(label, None if scn is None else dataclasses.replace(
            scn, planner=dataclasses.replace(scn.planner, cspace=args.cspace)), source)
                 for label, scn, source in cells]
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
            "ssvplan_coordination": SSV_COORDINATION,
            "ssvplan_cspace": args.cspace,
            "executions_per_path": args.executions,
            "delay_test": {
                "seed": DELAY_SEED,
                "timing": "per arm and segment a duration uniform in 0.2..2, before leaving "
                          "each waypoint a pause (none with probability 1/2, else "
                          "exponential, mean 1.5); ssvplan's arms keep its dependencies, "
                          "OMPL's arms (each its component of the composite path, "
                          "consecutive duplicates dropped) keep nothing",
                "replay_max_body_motion_between_samples_mm": DELAY_STEP * 1e3,
                "coal_band_mm": DELAY_COAL_BAND * 1e3,
                "clear": f"arm-arm distance >= clearance - {DELAY_TOL:g} m throughout",
                "ompl_planner": None,
            },
            "ompl_solves_share": OMPL_SOLVES_SHARE,
            "trajectory": {
                "rate_hz": args.rate,
                "timing": "planner.trajectory: parabolic blends (half the shorter adjacent "
                          "segment), TOPP-RA at LIMIT_MARGIN of every joint's velocity "
                          "(URDF) and acceleration (scenario, else v / 0.25 s) limit, all "
                          "arms on one clock; ssvplan: time_plan (certified shortcuts of its "
                          "composite path, every sample chord certified); OMPL: every "
                          "solved seed's returned path as is, nothing certified",
                "limit_margin": _limit_margin(),
                "check": "the samples joined linearly, every chord sampled so that no "
                         f"body moves more than {RECHECK_STEP * 1e3:g} mm; every pair of "
                         "every kind with coal (the path re-check's checker)",
                "limits_check": f"finite-difference velocities and reported accelerations "
                                f"over the real limits, exceeded above {LIMIT_TOL:.6f}",
                "cycle_time_s": "ssvplan: its trajectory; OMPL: median over the solved "
                                "seeds",
                "cycle_over_best_ompl": "ssvplan's cycle time over the smallest OMPL "
                                        "planner's (every OMPL variant run)",
                "coordination_overhead": "ssvplan's cycle time over the slowest arm's own "
                                         "optimal cycle with the other arms absent "
                                         "(planner.trajectory.solo_cycle_times)",
                "tasks_independent": "the arms' solo trajectories started together stay "
                                     "clear of each other (dense check, arm-arm pairs)",
                "targets": {"cycle_over_best_ompl_at_most": TARGET_CYCLE_RATIO,
                            "coordination_overhead_below": TARGET_OVERHEAD},
            },
        },
        "cells": {},
        "skipped": {},
    }
    # the delay test and the "OMPL solves" criterion use RRTConnect at the finest resolution run
    delay_key = "rrtconnect" if args.no_fine else "rrtconnect_fine"
    doc["config"]["delay_test"]["ompl_planner"] = delay_key
    t_all = time.perf_counter()
    for label, scn, source in cells:
        if scn is None:
            doc["skipped"][label] = source
            log(f"{label}: skipped, {source}")
            continue
        log(f"{label}: ssvplan ({source})")
        fresh, cached, model = run_ssvplan(scn, args.reps, log, args.executions, args.rate)
        _MODELS[label] = model
        n_arms = len(model.robots)
        planners = {
            "ssvplan": summarize(fresh["label"], fresh["runs"], n_arms,
                                 {k: fresh[k] for k in (*SSV_KEYS, "delay", "delay_clear_share",
                                                        "delay_without_dependencies")}),
            "ssvplan_cached": summarize(cached["label"], cached["runs"], n_arms,
                                        {k: cached[k] for k in SSV_KEYS}),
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
            n_exec = args.executions if key == delay_key else 0
            runs = run_ompl(label, planner, seeds, res, args.time_limit, simplify, args.jobs,
                            n_exec, args.rate)
            planners[key] = summarize(plabel, runs, n_arms, {
                "planner": planner, "resolution": res, "simplified": simplify,
                "median_state_checks": statistics.median(r["state_checks"] for r in runs)})
            s = planners[key]
            if n_exec:
                s["delay"] = delay_summary(runs, n_exec)
                s["delay_clear_share"] = s["delay"]["clear_share"]
            log(f"  {plabel}: {s['successes']}/{len(runs)} solved, "
                f"{s['violations']}/{s['checked_paths']} violating, "
                + (f"delayed executions {s['delay']['colliding']}/{s['delay']['executions']} "
                   "colliding, " if n_exec else "")
                + (f"cycle {_f(s['cycle_time_s'], '.3f')} s (median), timed trajectories "
                   f"{s['trajectory_violations']}/{s['checked_trajectories']} violating, "
                   if args.rate > 0 else "")
                + f"{time.perf_counter() - t0:.1f} s wall")
        need = math.ceil(OMPL_SOLVES_SHARE * len(seeds) - 1e-9)
        ompl_solves = planners[delay_key]["successes"] >= need
        doc["cells"][label] = {
            "source": source,
            "arms": model.names,
            "arm_types": [s.arm for s in scn.robots],
            "dof": model.nq,
            "pairs": model.n_pairs,
            "obstacles": len(scn.obstacles),
            "clearance_mm": model.clearance * 1e3,
            "composite_extent_rad": float(np.linalg.norm(model.upper - model.lower)),
            "ssvplan_coordinated": bool(fresh["status"] == "coordinated"),
            "ssvplan_coordination": fresh["coordination"],
            "ompl_solves": bool(ompl_solves),
            "delay_clear_share": {"ssvplan": fresh["delay_clear_share"],
                                  delay_key: planners[delay_key].get("delay_clear_share")},
            "planners": planners,
        }
        doc["cells"][label].update(cycle_figures(planners, fresh))
    doc.update(headline(doc, delay_key))
    doc.update(cycle_headline(doc))
    doc["total_wall_s"] = time.perf_counter() - t_all
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        for name, cell in doc["cells"].items():
            print(format_table(name, cell))
            print()
        for name, why in doc["skipped"].items():
            print(f"== {name}: skipped, {why}")
        if doc["cells"]:
            print()
            print(format_summary(doc))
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
