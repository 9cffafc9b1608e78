"""Options of a Cspace construction."""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.errors import PlannerError
from planner.world import BODY_MODELS

__all__ = ["CspaceOptions"]


@dataclass(frozen=True)
class CspaceOptions:
    """Options of the Cspace construction.

    Attributes:
        clearance: Smallest allowed SSV distance to obstacles and between
            links [m].
        singularity_threshold: Nodes whose |det J| (or manipulability) is at
            or below this are removed [m^3] (0: only exact singularities).
        singularity_ratio: Nodes whose measure is at or below this times
            :func:`singularity_reference` of the arm are removed [-].
        max_joint_step: Largest change of any joint along one edge [rad].
        orientation: ``"fixed"`` (hold the end-effector orientation) or
            ``"free"`` (position only).
        ik_tolerance: IK convergence threshold [m] and [rad].
        ik_iterations: IK iteration cap per node.
        ik: ``"analytic"``: the closed form where the arm has one and the
            orientation is fixed (else damped least squares); ``"dls"``:
            always damped least squares.
        max_depth: Bisection depth limit of the motion certificate.
        collision: Collision model of the arm: ``"capsules"`` (its SSV
            capsules, fast) or ``"urdf"`` (its URDF's own geometry via coal).
    """

    clearance: float = 0.005
    singularity_threshold: float = 0.0
    singularity_ratio: float = 0.05
    max_joint_step: float = math.radians(30.0)
    orientation: str = "fixed"
    ik_tolerance: float = 1e-10
    ik_iterations: int = 60
    ik: str = "dls"
    max_depth: int = 10
    collision: str = "capsules"

    def __post_init__(self) -> None:
        """Validate."""
        if self.collision not in BODY_MODELS:
            raise PlannerError(
                f"collision must be one of {', '.join(BODY_MODELS)}, got {self.collision!r}"
            )
        if self.ik not in ("analytic", "dls"):
            raise PlannerError(f"ik must be 'analytic' or 'dls', got {self.ik!r}")
        if self.orientation not in ("fixed", "free"):
            raise PlannerError(
                f"orientation must be 'fixed' or 'free', got {self.orientation!r}"
            )
        if not (math.isfinite(self.singularity_ratio) and 0 <= self.singularity_ratio < 1):
            raise PlannerError(
                f"singularity_ratio must be in [0, 1), got {self.singularity_ratio}"
            )
        for name in ("clearance", "singularity_threshold", "max_joint_step", "ik_tolerance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise PlannerError(f"{name} must be a non-negative number, got {v}")
