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
    "CoordinationFailure",
    "PlanResult",
]

#: The ``format`` of every result file.
RESULT_FORMAT = "planner.result/1"

#: The per-arm ``metrics`` of a result (Table II and what it is computed from).
METRIC_KEYS = (
    "replanning_episodes",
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
FAILURE_REASONS = ("no_path", "max_episodes", "deadlock")

Node = tuple[int, int, int]


@dataclass(frozen=True)
class ArmPath:
    """A joint path of one arm.

    Attributes:
        q: Configurations per step, shape (T, nq) [rad]; ``q[0]`` is the start
            configuration and ``q[-1]`` reaches the goal.
        nodes: Grid node per step, or None for an off-grid start/goal.
        length: End-effector path length [m] (sum of straight segments
            between the steps' end-effector positions).
    """

    q: np.ndarray
    nodes: tuple[Node | None, ...]
    length: float

    def to_json(self) -> dict:
        """The ``path`` object of a result file."""
        return {
            "q": [[float(v) for v in row] for row in self.q],
            "nodes": [None if n is None else list(n) for n in self.nodes],
            "length": float(self.length),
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
    """

    name: str
    spec: RobotSpec
    robot: Robot
    start: np.ndarray
    goal: np.ndarray
    path: ArmPath
    uncoordinated: ArmPath
    metrics: dict


@dataclass(frozen=True)
class CoordinationFailure:
    """Why phase 2 stopped without coordinated paths.

    Attributes:
        reason: ``"no_path"``, ``"max_episodes"`` or ``"deadlock"``.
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
    """

    scenario: Scenario
    algorithm: str
    status: str
    arms: tuple[ArmPlan, ...]
    episodes: int
    failure: CoordinationFailure | None
    timing: dict[str, float]
    clearance: float

    @property
    def ok(self) -> bool:
        """True when the paths are coordinated."""
        return self.status == "coordinated"

    def to_json(self) -> dict:
        """The ``planner.result/1`` document (:func:`planner.results.document.result_json`)."""
        from planner.results.document import result_json

        return result_json(self)
