"""Coordination: preparing a cell, the lockstep collision check, and the two phases."""

from planner.coordination.cell import Cell, CellArm, cspace_options, prepare_cell
from planner.coordination.collisions import Collision, first_collision
from planner.coordination.paths import arm_path
from planner.coordination.phases import ALGORITHMS, plan

__all__ = [
    "ALGORITHMS",
    "Cell",
    "CellArm",
    "Collision",
    "arm_path",
    "cspace_options",
    "first_collision",
    "plan",
    "prepare_cell",
]
