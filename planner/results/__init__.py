"""Results: the result model, the ``planner.result/1`` file, Table II and the lockstep rule."""

from planner.results.document import check_result, clearance_of, read_result, result_json
from planner.results.lockstep import lockstep_indices, lockstep_rows, lockstep_step
from planner.results.model import (
    FAILURE_REASONS,
    METRIC_KEYS,
    RESULT_FORMAT,
    ArmPath,
    ArmPlan,
    ArmTrajectory,
    CoordinationFailure,
    PlanResult,
)
from planner.results.schema import SCHEMA_ID, result_schema
from planner.results.table import TABLE_ROWS, table_ii

__all__ = [
    "FAILURE_REASONS",
    "METRIC_KEYS",
    "RESULT_FORMAT",
    "SCHEMA_ID",
    "TABLE_ROWS",
    "ArmPath",
    "ArmPlan",
    "ArmTrajectory",
    "CoordinationFailure",
    "PlanResult",
    "check_result",
    "clearance_of",
    "lockstep_indices",
    "lockstep_rows",
    "lockstep_step",
    "read_result",
    "result_json",
    "result_schema",
    "table_ii",
]
