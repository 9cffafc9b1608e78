"""The result model: what a plan returns, the result-file format and its metric keys."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.world.scenario import RobotSpec, Scenario
from robots import Robot

__all__ = [
    "FAILURE_REASONS",
    "METRIC_KEYS",
    "RESULT_FORMAT",
    "ArmPath",
    "ArmPlan",
    "ArmTrajectory",
    "CoordinationFailure",
    "PlanResult",
]

#: The ``format`` of every result file.
RESULT_FORMAT = "planner.result/1"

#: The per-arm ``metrics`` of a result (Table II and what it is computed from).
METRIC_KEYS = (
    "replanning_episodes",
    "ticks_waited",
    "cspace_nodes",
    "cspace_nodes_final",
    "removed_nodes",
    "nodes_searched_last",
    "nodes_searched_total",
    "nodes_searched_phase1",
    "coordinated_length_mm",
    "uncoordinated_length_mm",
    "deviation_mm",
)

#: Why coordination can fail (``failure.reason``).
FAILURE_REASONS = ("no_path", "max_episodes", "deadlock", "no_schedule", "no_prioritised_plan")

Node = tuple[int, int, int]


@dataclass(frozen=True)
class ArmPath:
    """A joint path of one arm, and when the arm is where along it.

    Attributes:
        q: Configurations per tick, shape (T, nq) [rad]; ``q[0]`` is the start
            configuration and ``q[-1]`` reaches the goal. A wait repeats a row.
        nodes: Grid node per row of ``q``, or None for an off-grid start/goal.
        length: End-effector path length [m] (sum of straight segments
            between the rows' end-effector positions; waits add nothing).
        tick_waypoint: Per row of ``q``, the index of its waypoint (the
            arm's distinct configurations in order): non-decreasing by 0 or 1.
            None: every row is a waypoint of its own (no wait), as in the
            paper's lockstep.
    """

    q: np.ndarray
    nodes: tuple[Node | None, ...]
    length: float
    tick_waypoint: tuple[int, ...] | None = None

    @property
    def waypoint_index(self) -> tuple[int, ...]:
        """Per row of :attr:`q`, the index of its waypoint."""
        if self.tick_waypoint is None:
            return tuple(range(len(self.q)))
        return self.tick_waypoint

    @property
    def waypoints(self) -> np.ndarray:
        """The arm's distinct configurations in order, (W, nq) [rad]."""
        idx = self.waypoint_index
        first = [t for t in range(len(idx)) if t == 0 or idx[t] != idx[t - 1]]
        return np.asarray(self.q)[first]

    @property
    def ticks_waited(self) -> int:
        """Rows that repeat the previous waypoint before the arm reaches its goal."""
        idx = self.waypoint_index
        return sum(1 for t in range(1, len(idx)) if idx[t] == idx[t - 1])

    def to_json(self) -> dict:
        """The ``path`` object of a result file."""
        return {
            "q": [[float(v) for v in row] for row in self.q],
            "nodes": [None if n is None else list(n) for n in self.nodes],
            "length": float(self.length),
            "waypoints": [[float(v) for v in row] for row in self.waypoints],
            "tick_waypoint": list(self.waypoint_index),
        }


@dataclass(frozen=True)
class ArmTrajectory:
    """One arm's timed trajectory, sampled on the clock all arms share.

    Attributes:
        t: Sample times [s], from 0 to the cycle time.
        q: Positions (T, nq) [rad]; linear interpolation between samples is
            the certified motion.
        qd: Velocities (T, nq) [rad/s].
        qdd: Accelerations (T, nq) [rad/s^2].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    def to_json(self) -> dict:
        """The ``trajectory`` object of a result file."""
        return {
            "t": [float(v) for v in self.t],
            "q": [[float(v) for v in row] for row in self.q],
            "qd": [[float(v) for v in row] for row in self.qd],
            "qdd": [[float(v) for v in row] for row in self.qdd],
        }


@dataclass(frozen=True)
class ArmPlan:
    """Everything one arm contributes to a result (one row group of Table II).

    Attributes:
        name: Arm name in the scenario.
        spec: Its scenario entry.
        robot: The arm at its base.
        start: Start end-effector position [m].
        goal: Goal end-effector position [m].
        path: Coordinated path (the last one planned if coordination failed).
        uncoordinated: Phase-1 path.
        metrics: Table II metrics (the keys of :data:`METRIC_KEYS`).
        limits: The joint limits of the trajectory (the ``limits`` object of
            the result file), or None before timing.
        trajectory: The timed trajectory, or None.
    """

    name: str
    spec: RobotSpec
    robot: Robot
    start: np.ndarray
    goal: np.ndarray
    path: ArmPath
    uncoordinated: ArmPath
    metrics: dict
    limits: dict | None = None
    trajectory: ArmTrajectory | None = None


@dataclass(frozen=True)
class CoordinationFailure:
    """Why phase 2 stopped without coordinated paths.

    Attributes:
        reason: One of :data:`FAILURE_REASONS`.
        robots: Arms involved.
        step: Lockstep step of the last collision (None if not applicable).
        links: Colliding capsules as ``(robot, capsule)`` names.
        message: Human-readable explanation.
    """

    reason: str
    robots: tuple[str, ...]
    step: int | None
    links: tuple[tuple[str, str], ...]
    message: str


@dataclass(frozen=True)
class PlanResult:
    """Outcome of :func:`plan` for one algorithm.

    Attributes:
        scenario: The scenario planned.
        algorithm: ``"lpa*"`` or ``"a*"``.
        status: ``"coordinated"`` or ``"failed"``.
        arms: Per-arm plans in scenario order.
        episodes: Replanning episodes run in phase 2.
        failure: Why it failed, or None.
        timing: Wall time per phase [s].
        clearance: The clearance used [m].
        coordination: The method that produced the paths and their timing:
            ``"paper"`` (phase 2, lockstep), ``"schedule"`` (phase-1 paths
            timed in coordination space, replanned where they block) or
            ``"prioritised"`` (the arms planned one after another in space-time).
        makespan_ticks: Ticks until every arm is at its goal (the nominal
            schedule: rows of ``path.q`` minus one, the longest arm).
        dependencies: Delay-robust synchronisation points, each
            ``{"robot": B, "depart": j, "after": {"robot": A, "reached": i}}``:
            B may leave its waypoint j (towards j + 1) only once A has reached
            its waypoint i. Any execution that keeps them, at any speeds and
            with any pauses, stays clear.
        nominal_satisfies_dependencies: Whether the nominal schedule (the rows
            of ``path.q``) keeps every dependency (the paper's lockstep can
            slip through a notch of a critical section, which a dependency
            cannot express; it is then False, and the dependencies' own
            nominal schedule differs).
        delay_robust: Whether keeping the dependencies makes any execution safe.
            False when no deadlock-free dependencies exist for the paths: the
            nominal schedule is then safe only when every arm keeps it.
        cycle_time_s: Duration of the timed trajectory [s], or None (not timed,
            or coordination failed).
        trajectory: How it was timed (``timing``: ``"optimal"`` or
            ``"lockstep"``, ``rate_hz`` and the smoothing figures), or None.
    """

    scenario: Scenario
    algorithm: str
    status: str
    arms: tuple[ArmPlan, ...]
    episodes: int
    failure: CoordinationFailure | None
    timing: dict[str, float]
    clearance: float
    coordination: str = "paper"
    makespan_ticks: int = 0
    dependencies: tuple[dict, ...] = ()
    nominal_satisfies_dependencies: bool = True
    delay_robust: bool = True
    cycle_time_s: float | None = None
    trajectory: dict | None = None

    @property
    def ok(self) -> bool:
        """True when the paths are coordinated."""
        return self.status == "coordinated"

    def to_json(self) -> dict:
        """The ``planner.result/1`` document (:func:`planner.results.document.result_json`)."""
        from planner.results.document import result_json

        return result_json(self)
