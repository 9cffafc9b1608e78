"""A synthetic ``planner.result/1`` for the figure and viewer tests (test data, not planner output).

Imported by the tests as ``from demo_result import demo_result`` (pytest puts
``tests/`` on ``sys.path``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner.output.replay import ee_positions
from robots import load_robot, pose_from_xyz_rpy

__all__ = ["demo_result"]


def demo_result(steps: int = 25, wait: int = 20) -> dict[str, Any]:
    """A small synthetic ``planner.result/1`` of two ``six_axis_arm`` arms 1.2 m apart.

    Arm ``left`` sweeps from +y to -y in front of it, arm ``right`` from -y to
    +y; replayed together (``uncoordinated``) they collide in the middle. In
    the coordinated paths ``right`` first waits ``wait`` steps, then sweeps
    with its upper arm raised. The scene has a sphere, a capsule and a
    rectangle obstacle. Paths are joint interpolations, so this is test and
    demo data, not a planner's output.

    Args:
        steps: Steps of each uncoordinated path.
        wait: Steps that ``right`` waits in the coordinated replay.

    Returns:
        The result dictionary (JSON-ready).
    """
    q0 = np.array([1.45, 0.8, -1.0, 0.0, 0.9, 0.0])
    q1 = q0 * np.array([-1.0, 1, 1, 1, 1, 1])
    t = np.linspace(0.0, 1.0, steps)[:, None]
    sweep = q0 + (q1 - q0) * t
    raised = sweep + np.sin(np.pi * t) * np.array([0.0, 0.6, 0.6, 0.0, 0.0, 0.0])
    bases = {
        "left": pose_from_xyz_rpy([0.0, 0.0, 0.45], [math.pi, 0.0, 0.0]),
        "right": pose_from_xyz_rpy([1.2, 0.0, 0.45], [math.pi, 0.0, math.pi]),
    }
    paths = {"left": sweep, "right": np.vstack([np.repeat(q0[None], wait, axis=0), raised])}
    robots = []
    for name, base in bases.items():
        robot = load_robot("six_axis_arm", base=base)
        entry: dict[str, Any] = {
            "name": name,
            "urdf": str(robot.urdf_path),
            "package_dirs": list(robot.package_dirs),
            "base": base.tolist(),
            "ee_frame": robot.ee_frame,
            "start": robot.ee_position(q0).tolist(),
            "goal": robot.ee_position(q1).tolist(),
        }
        for key, q in (("path", paths[name]), ("uncoordinated", sweep)):
            ee = ee_positions(robot, q)
            entry[key] = {
                "q": q.tolist(),
                "nodes": [None] * len(q),
                "length": float(np.linalg.norm(np.diff(ee, axis=0), axis=1).sum()),
            }
        entry["metrics"] = {"steps": len(paths[name]), "waits": wait if name == "right" else 0}
        robots.append(entry)
    plate_rot = np.eye(3)
    return {
        "format": "planner.result/1",
        "scenario": "demo: two arms crossing",
        "algorithm": "lpa*",
        "status": "coordinated",
        "planner": {"clearance": 0.05},
        "obstacles": [
            {"name": "ball", "shape": "sphere", "center": [0.6, 0.0, 0.25], "radius": 0.2},
            {
                "name": "pole",
                "shape": "capsule",
                "a": [0.6, 1.35, 0.0],
                "b": [0.6, 1.35, 1.0],
                "radius": 0.05,
            },
            {
                "name": "table",
                "shape": "rectangle",
                "center": [0.6, -1.05, 0.7],
                "rotation": plate_rot.tolist(),
                "half_extents": [0.3, 0.2],
                "radius": 0.03,
            },
        ],
        "robots": robots,
        "timing": {"total_s": 0.0},
    }
