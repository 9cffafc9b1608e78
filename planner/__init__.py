"""ssvplan: decoupled, coordinated path planning for several robot arms.

The method of "Offline decoupled path planning approach for effective
coordination of multiple robots" (Robotica, 2009): swept-sphere-volume (SSV)
geometry, a collision-free Cartesian Cspace per arm on a grid shared by all
arms, A* for each arm alone, then lockstep replay and replanning with
Lifelong Planning A* until the arms no longer collide.

Typical use::

    import planner
    scn = planner.load_scenario("example1")
    result = planner.plan(scn, algorithm="lpa")
    print(planner.table_ii([result]))
    result.to_json()
"""

from planner._version import __version__ as __version__
from planner.coordination import ALGORITHMS, plan, prepare_cell
from planner.errors import GeometryError, NoPathFound, PlannerError, ScenarioError, SearchError
from planner.results import ArmPath, ArmPlan, PlanResult, table_ii
from planner.ssv import Capsule, Rectangle, Sphere
from planner.world.grid import Grid
from planner.world.scenario import (
    Obstacle,
    PlannerOptions,
    RobotSpec,
    Scenario,
    builtin_scenarios,
    load_scenario,
)

__all__ = [
    "ALGORITHMS",
    "ArmPath",
    "ArmPlan",
    "Capsule",
    "GeometryError",
    "Grid",
    "NoPathFound",
    "Obstacle",
    "PlanResult",
    "PlannerError",
    "PlannerOptions",
    "Rectangle",
    "RobotSpec",
    "Scenario",
    "ScenarioError",
    "SearchError",
    "Sphere",
    "builtin_scenarios",
    "load_scenario",
    "plan",
    "prepare_cell",
    "table_ii",
]
