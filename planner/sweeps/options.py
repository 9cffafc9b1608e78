"""How each variant of a sweep is planned: one frozen set of options for every variant."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from planner.errors import PlannerError
from planner.trajectory import REFINE_ITERATIONS, SEARCH_ITERATIONS

__all__ = ["SweepOptions"]

_ALGORITHMS = ("lpa", "astar")
_COORDINATION = ("paper", "schedule", "prioritised", "auto")
_TIMINGS = ("optimal", "lockstep")


@dataclass(frozen=True)
class SweepOptions:
    """The planning options shared by every variant.

    Attributes:
        algorithm: Phase-2 replanning, ``"lpa"`` or ``"astar"``.
        coordination: ``"paper"``, ``"schedule"``, ``"prioritised"`` or
            ``"auto"`` (coordination in time, the default), or None for each
            variant's ``[planner] coordination`` (used when that field is varied).
        timing: How the trajectory is timed, ``"optimal"`` or ``"lockstep"``.
        rate: Trajectory sample rate [Hz].
        refine_iterations: Vertex moves of the trajectory's time-scored
            refinement (:func:`planner.time_plan`; 0: none, faster to plan,
            slower to run).
        search_iterations: Rounds of the trajectory's informed search for a
            faster composite path (:func:`planner.time_plan`; 0: none).
    """

    algorithm: str = "lpa"
    coordination: str | None = "auto"
    timing: str = "optimal"
    rate: float = 250.0
    refine_iterations: int = REFINE_ITERATIONS
    search_iterations: int = SEARCH_ITERATIONS

    def __post_init__(self) -> None:
        """Check every option against its valid values."""
        for name, value, valid in (("algorithm", self.algorithm, _ALGORITHMS),
                                   ("timing", self.timing, _TIMINGS)):
            if value not in valid:
                raise PlannerError(f"sweep {name} {value!r} is not one of {', '.join(valid)}")
        if self.coordination is not None and self.coordination not in _COORDINATION:
            raise PlannerError(f"sweep coordination {self.coordination!r} is not one of "
                               f"{', '.join(_COORDINATION)}")
        rate = self.rate
        if isinstance(rate, bool) or not isinstance(rate, int | float) or not rate > 0 \
                or rate == float("inf"):
            raise PlannerError(f"sweep rate must be a positive number of samples per second "
                               f"[Hz], got {rate!r}")
        for name in ("refine_iterations", "search_iterations"):
            n = getattr(self, name)
            if isinstance(n, bool) or not isinstance(n, int) or n < 0:
                raise PlannerError(f"sweep {name} must be a whole number >= 0, got {n!r}")

    def to_json(self) -> dict:
        """The options as JSON (part of every variant's id)."""
        return asdict(self) | {"rate": float(self.rate)}
