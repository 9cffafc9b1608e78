"""Coordination: preparing a cell, the lockstep collision check, the phases, timing in time."""

from planner.coordination.cell import Cell, CellArm, cspace_options, prepare_cell
from planner.coordination.collisions import Collision, first_collision
from planner.coordination.dependencies import (
    Dependency,
    DependencyPlan,
    NoDependencies,
    robust_dependencies,
)
from planner.coordination.paths import arm_path
from planner.coordination.phases import ALGORITHMS, plan
from planner.coordination.schedule import NoSchedule, Schedule, lockstep_schedule, schedule_paths

__all__ = [
    "ALGORITHMS",
    "Cell",
    "CellArm",
    "Collision",
    "Dependency",
    "DependencyPlan",
    "NoDependencies",
    "NoSchedule",
    "Schedule",
    "arm_path",
    "cspace_options",
    "first_collision",
    "lockstep_schedule",
    "plan",
    "prepare_cell",
    "robust_dependencies",
    "schedule_paths",
]
