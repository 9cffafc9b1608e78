"""Reports of a plan: the Table II metrics as text, and ``planner.result/1`` files."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from planner.ssv import Capsule, Rectangle, Sphere

__all__ = ["TABLE_ROWS", "result_json", "table_ii", "write_json_atomic", "write_text_atomic"]

#: Table II rows: (metric key, label, format).
TABLE_ROWS = (
    ("replanning_episodes", "No. of replanning episodes", "{:d}"),
    ("cspace_nodes", "Total nodes in Cspace", "{:d}"),
    ("nodes_searched_last", "No. of nodes searched (last episode)", "{:d}"),
    ("nodes_searched_total", "No. of nodes searched (all episodes)", "{:d}"),
    ("coordinated_length_mm", "Length of coordinated path (mm)", "{:.2f}"),
    ("uncoordinated_length_mm", "Length of path without coordination (mm)", "{:.2f}"),
    ("deviation_mm", "Deviation in path length due to coordination (mm)", "{:.2f}"),
)


def obstacle_json(name: str, shape: Sphere | Capsule | Rectangle) -> dict:
    """An obstacle entry of a result file (metres)."""
    if isinstance(shape, Sphere):
        return {"name": name, "shape": "sphere", "center": shape.center.tolist(),
                "radius": float(shape.radius)}
    if isinstance(shape, Capsule):
        return {"name": name, "shape": "capsule", "a": shape.a.tolist(), "b": shape.b.tolist(),
                "radius": float(shape.radius)}
    return {"name": name, "shape": "rectangle", "center": shape.center.tolist(),
            "rotation": np.asarray(shape.rotation).tolist(),
            "half_extents": [float(v) for v in shape.half_extents],
            "radius": float(shape.radius)}


def result_json(result: object) -> dict:
    """The ``planner.result/1`` document of a :class:`planner.coordination.phases.PlanResult`."""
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
            "start": arm.start.tolist(),
            "goal": arm.goal.tolist(),
            "path": arm.path.to_json(),
            "uncoordinated": arm.uncoordinated.to_json(),
            "metrics": dict(arm.metrics),
        })
    out = {
        "format": "planner.result/1",
        "scenario": scn.name,
        "algorithm": r.algorithm,
        "status": r.status,
        "clearance": r.clearance,
        "grid": scn.grid.key(),
        "episodes": r.episodes,
        "obstacles": [obstacle_json(o.name, o.shape) for o in scn.obstacles],
        "robots": robots,
        "timing": {k: float(v) for k, v in r.timing.items()},
    }
    if r.failure is not None:
        f = r.failure
        out["failure"] = {"reason": f.reason, "robots": list(f.robots), "step": f.step,
                          "links": [list(x) for x in f.links], "message": f.message}
    return out


def table_ii(results: Sequence[object]) -> str:
    """Table II of the paper for one or more results (columns: algorithm x arm)."""
    cols = []
    for r in results:
        for arm in r.arms:
            cols.append((f"{r.algorithm} {arm.name}", arm.metrics))
    label_w = max(len(lbl) for _, lbl, _ in TABLE_ROWS) + 2
    col_w = max(12, *(len(c) + 2 for c, _ in cols))
    lines = ["Parameter".ljust(label_w) + "".join(c.rjust(col_w) for c, _ in cols)]
    lines.append("-" * len(lines[0]))
    for key, label, fmt in TABLE_ROWS:
        lines.append(label.ljust(label_w)
                     + "".join(_cell(fmt, m.get(key)).rjust(col_w) for _, m in cols))
    for r in results:
        state = r.status if r.failure is None else f"{r.status}: {r.failure.message}"
        lines.append(f"{r.algorithm}: {state} after {r.episodes} episodes "
                     f"(Cspace {r.timing.get('cspace_s', 0):.2f} s, phase 1 "
                     f"{r.timing.get('phase1_s', 0):.3f} s, "
                     f"phase 2 {r.timing.get('phase2_s', 0):.3f} s)")
    return "\n".join(lines)


def _cell(fmt: str, value: object) -> str:
    """One Table II entry; ``-`` for a figure that does not apply (None)."""
    return "-" if value is None else fmt.format(value)


def write_text_atomic(path: Path, text: str) -> Path:
    """Write a file so that a crash never leaves half of it (temp file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: Path, data: dict) -> Path:
    """Write JSON atomically (see :func:`write_text_atomic`)."""
    return write_text_atomic(path, json.dumps(data, indent=1) + "\n")
