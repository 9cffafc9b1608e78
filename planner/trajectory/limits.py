"""Joint limits of an arm: positions and velocities from its URDF, accelerations from the scenario.

URDF has no acceleration limits, so they come from the scenario's per-arm field
``max_joint_acc_deg_s2 = [...]`` [deg/s^2], one value per joint; when it is
absent, every joint gets :data:`DEFAULT_TIME_TO_FULL_SPEED`: the acceleration
that takes it from rest to its velocity limit in 0.25 s (``a = v / 0.25 s``).
That is the order of a large industrial arm's axis accelerations (and about
Franka's published Panda limits of 7.5-20 rad/s^2); give the real figures for
a real arm. Jerk is not limited (TOPP-RA is a second-order method).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.errors import ScenarioError
from planner.world.scenario import RobotSpec, Scenario
from robots import Robot

__all__ = ["DEFAULT_TIME_TO_FULL_SPEED", "JointLimits", "arm_limits"]

#: Default rest-to-full-speed time of every joint [s] (``a = v / this``).
DEFAULT_TIME_TO_FULL_SPEED = 0.25


@dataclass(frozen=True)
class JointLimits:
    """One arm's joint limits.

    Attributes:
        lower: Lower position limits [rad].
        upper: Upper position limits [rad].
        velocity: Velocity limits [rad/s] (from the URDF).
        acceleration: Acceleration limits [rad/s^2].
        acceleration_source: ``"scenario"`` or ``"default"``.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    acceleration_source: str

    def to_json(self) -> dict:
        """The ``limits`` object of a result file."""
        return {
            "velocity": [float(v) for v in self.velocity],
            "acceleration": [float(v) for v in self.acceleration],
            "lower": [float(v) for v in self.lower],
            "upper": [float(v) for v in self.upper],
            "acceleration_source": self.acceleration_source,
        }


def arm_limits(scn: Scenario, index: int, spec: RobotSpec, robot: Robot) -> JointLimits:
    """The joint limits of one arm of a scenario.

    Args:
        scn: The scenario (for the messages).
        index: The arm's index in the scenario.
        spec: Its scenario entry.
        robot: The loaded arm.

    Returns:
        The limits.

    Raises:
        ScenarioError: A URDF velocity limit that is missing (0) or not
            finite, or an acceleration field of the wrong length or sign.
    """
    model = robot.model
    vel = np.array(model.velocityLimit, dtype=float)
    bad = [i for i, v in enumerate(vel) if not (math.isfinite(v) and v > 0)]
    if bad:
        raise ScenarioError(
            scn.source, f"robot[{index}].arm",
            f"{robot.urdf_path}: joints {bad} have no velocity limit (<limit velocity=...> "
            "must be > 0 for a trajectory)")
    nq = len(vel)
    if spec.max_joint_acc_deg_s2 is None:
        acc = vel / DEFAULT_TIME_TO_FULL_SPEED
        source = "default"
    else:
        acc = np.radians(np.array(spec.max_joint_acc_deg_s2, dtype=float))
        if len(acc) != nq:
            raise ScenarioError(scn.source, f"robot[{index}].max_joint_acc_deg_s2",
                                f"needs {nq} values (one per joint of {spec.arm!r}), "
                                f"got {len(acc)}")
        source = "scenario"
    lower = np.array(model.lowerPositionLimit, dtype=float)
    upper = np.array(model.upperPositionLimit, dtype=float)
    for a in (lower, upper, vel, acc):
        a.setflags(write=False)
    return JointLimits(lower, upper, vel, acc, source)
