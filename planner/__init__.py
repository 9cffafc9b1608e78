"""ssvplan: decoupled, coordinated path planning for several robot arms.

The method of "Offline decoupled path planning approach for effective
coordination of multiple robots" (Robotica, 2009): swept-sphere-volume (SSV)
geometry, a collision-free Cartesian Cspace per arm on a grid shared by all
arms, A* for each arm alone, then lockstep replay and replanning with
Lifelong Planning A* until the arms no longer collide.

Typical use::

    import planner
    scn = planner.load_scenario("example1")
    cell = planner.prepare_cell(scn)
    result = planner.plan(scn, algorithm="lpa", cell=cell)
    timed = planner.time_plan(result, cell)     # the trajectory: cycle_time_s, per arm
    print(planner.table_ii([result]))
    timed.to_json()
    table = planner.sweep("example1", ["robot.R2.base_xyz[1]=linspace(1.3, 1.6, 4)"],
                          out="out/sweep")  # many variants on Ray: planner.sweep
"""

from __future__ import annotations

import importlib
from typing import Any

from planner._version import __version__ as __version__

#: Public names and the module that defines each. They are imported on first use
#: (PEP 562), so ``import planner`` and the ``ssvplan`` command start at once and
#: an interrupt is handled by the command from its first moment.
_EXPORTS = {
    "ALGORITHMS": "planner.coordination",
    "plan": "planner.coordination",
    "prepare_cell": "planner.coordination",
    "GeometryError": "planner.errors",
    "NoPathFound": "planner.errors",
    "PlannerError": "planner.errors",
    "ScenarioError": "planner.errors",
    "SearchError": "planner.errors",
    "ArmPath": "planner.results",
    "ArmPlan": "planner.results",
    "PlanResult": "planner.results",
    "table_ii": "planner.results",
    "time_plan": "planner.trajectory",
    "sweep": "planner.sweeps",
    "Capsule": "planner.ssv",
    "Rectangle": "planner.ssv",
    "Sphere": "planner.ssv",
    "Grid": "planner.world.grid",
    "Obstacle": "planner.world.scenario",
    "PlannerOptions": "planner.world.scenario",
    "RobotSpec": "planner.world.scenario",
    "Scenario": "planner.world.scenario",
    "builtin_scenarios": "planner.world.scenario",
    "load_scenario": "planner.world.scenario",
}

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
    "sweep",
    "table_ii",
    "time_plan",
]


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'planner' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The public names, for completion."""
    return sorted(set(globals()) | set(_EXPORTS))
