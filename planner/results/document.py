"""The result file: ``planner.result/1`` documents written from a plan, read back and checked."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import PlannerError
from planner.results.model import METRIC_KEYS, RESULT_FORMAT, PlanResult
from planner.world.obstacles import obstacle_json

__all__ = ["check_result", "clearance_of", "read_result", "result_json"]


def result_json(result: PlanResult) -> dict:
    """The ``planner.result/1`` document of a :class:`PlanResult`."""
    r = result
    scn = r.scenario
    robots = []
    for arm in r.arms:
        robots.append({
            "name": arm.name,
            "arm": arm.spec.arm,
            "urdf": str(arm.robot.urdf_path),
            "package_dirs": list(arm.robot.package_dirs),
            "base": np.asarray(arm.robot.base).tolist(),
            "ee_frame": arm.robot.ee_frame,
            "joint_names": [str(arm.robot.model.names[j])
                            for j in range(1, arm.robot.model.njoints)],
            "start": arm.start.tolist(),
            "goal": arm.goal.tolist(),
            "path": arm.path.to_json(),
            "uncoordinated": arm.uncoordinated.to_json(),
            "metrics": {k: arm.metrics[k] for k in METRIC_KEYS},
        })
        if arm.limits is not None:
            robots[-1]["limits"] = dict(arm.limits)
        if arm.trajectory is not None:
            robots[-1]["trajectory"] = arm.trajectory.to_json()
    out = {
        "format": RESULT_FORMAT,
        "scenario": scn.name,
        "algorithm": r.algorithm,
        "status": r.status,
        "clearance": r.clearance,
        "grid": scn.grid.key(),
        "episodes": r.episodes,
        "obstacles": [obstacle_json(o.name, o.shape) for o in scn.obstacles],
        "robots": robots,
        "timing": {k: float(v) for k, v in r.timing.items()},
        "coordination": r.coordination,
        "makespan_ticks": int(r.makespan_ticks),
        "dependencies": [dict(d) for d in r.dependencies],
        "nominal_satisfies_dependencies": bool(r.nominal_satisfies_dependencies),
        "delay_robust": bool(r.delay_robust),
        "cycle_time_s": None if r.cycle_time_s is None else float(r.cycle_time_s),
        "cspace": scn.planner.cspace,
    }
    if r.trajectory is not None:
        out["trajectory"] = dict(r.trajectory)
    if r.failure is not None:
        f = r.failure
        out["failure"] = {"reason": f.reason, "robots": list(f.robots), "step": f.step,
                          "links": [list(x) for x in f.links], "message": f.message}
    return out


def read_result(path: Path) -> dict[str, Any]:
    """Read and check a result file.

    Args:
        path: A ``result-*.json`` file written by the planner.

    Returns:
        The result dictionary.

    Raises:
        PlannerError: Missing file, not JSON, or not a ``planner.result/1`` file.
    """
    path = Path(path)
    if not path.is_file():
        raise PlannerError(f"{path}: no such result file")
    try:
        result = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PlannerError(f"{path}: not a {RESULT_FORMAT} file (cannot read JSON: {exc})") from exc
    check_result(result, str(path))
    return result


def check_result(result: object, source: str = "<result>") -> None:
    """Check the parts of a result that the figures and the viewer use.

    Args:
        result: A decoded result file.
        source: Where it came from, for the messages.

    Raises:
        PlannerError: It is not a ``planner.result/1`` dictionary with robots.
    """
    if not isinstance(result, dict):
        raise PlannerError(f"{source}: not a {RESULT_FORMAT} file (top level is not an object)")
    fmt = result.get("format")
    if fmt != RESULT_FORMAT:
        raise PlannerError(f"{source}: not a {RESULT_FORMAT} file (format is {fmt!r})")
    robots = result.get("robots")
    if not isinstance(robots, list) or not robots:
        raise PlannerError(f"{source}: 'robots' must be a non-empty list")
    for i, entry in enumerate(robots):
        if not isinstance(entry, dict):
            raise PlannerError(f"{source}: robots[{i}] is not an object")
        for key in ("urdf", "base"):
            if key not in entry:
                raise PlannerError(f"{source}: robots[{i}] has no {key!r}")
    obstacles = result.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise PlannerError(f"{source}: 'obstacles' must be a list")
    for i, ob in enumerate(obstacles):
        shape = ob.get("shape") if isinstance(ob, dict) else None
        need = {
            "sphere": ("center", "radius"),
            "capsule": ("a", "b", "radius"),
            "rectangle": ("center", "rotation", "half_extents", "radius"),
        }.get(shape)
        if need is None:
            raise PlannerError(f"{source}: obstacles[{i}] has unknown shape {shape!r}")
        missing = [k for k in need if k not in ob]
        if missing:
            raise PlannerError(f"{source}: obstacles[{i}] ({shape}) lacks {', '.join(missing)}")


def clearance_of(result: dict[str, Any]) -> float | None:
    """The clearance [m] of a result (top level or ``planner`` section), or None."""
    for section in (result, result.get("planner")):
        if isinstance(section, dict) and isinstance(section.get("clearance"), (int, float)):
            return float(section["clearance"])
    return None
