"""One variant planned end to end: the function every worker runs, serially or on Ray.

:func:`run_variant` takes a :class:`VariantTask` (the variant's scenario data,
the options, the cache folder), runs the whole pipeline of ``ssvplan run``
(``prepare_cell``, ``plan``, ``time_plan``) and returns a
:class:`VariantOutcome`: the row of the sweep table and the result document,
gzip-compressed. It writes nothing into the sweep's folder itself (the driver
does, so workers on other machines need no shared file system); only the
Cspace cache is written, on the worker's own machine.

A variant whose planning raises a :class:`planner.errors.PlannerError` (or a
:class:`robots.RobotError`: a start out of reach, an obstacle overlapping a
base, ...) is an ``"error"`` row carrying the message; a plan that cannot be
coordinated is a ``"failed"`` row carrying the failure's reason and message.

Set ``$SSVPLAN_SWEEP_TRACE`` to a file name to have each worker append one
line ``start VARIANT_ID PID HOST`` when a variant starts and ``end ...`` when
it ends (a debugging aid; the tests use it to find the process running a
variant and to count the variants actually computed).
"""

from __future__ import annotations

import gzip
import json
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import PlannerError
from planner.sweeps.options import SweepOptions

__all__ = ["TRACE_ENV", "VariantOutcome", "VariantTask", "min_clearance", "run_variant"]

#: Environment variable naming the trace file (see the module docstring).
TRACE_ENV = "SSVPLAN_SWEEP_TRACE"


@dataclass(frozen=True)
class VariantTask:
    """What a worker needs to plan one variant (plain data: it crosses machines).

    Attributes:
        id: The variant's id.
        data: Its scenario's TOML data.
        source: The base scenario's file (for messages).
        base_dir: The folder relative URDF paths are read against.
        options: The planning options.
        cache_dir: The Cspace cache folder, or None for no cache.
    """

    id: str
    data: dict[str, Any]
    source: str
    base_dir: str
    options: SweepOptions
    cache_dir: str | None


@dataclass(frozen=True)
class VariantOutcome:
    """What a worker returns for one variant.

    Attributes:
        id: The variant's id.
        row: The measured columns of its table row (see :data:`planner.sweeps.table.COLUMNS`).
        result_gz: Its ``planner.result/1`` document as gzip-compressed JSON, or
            None when planning raised before there was a result.
    """

    id: str
    row: dict[str, Any]
    result_gz: bytes | None


def _trace(event: str, variant: str) -> None:
    path = os.environ.get(TRACE_ENV)
    if not path:
        return
    line = f"{event} {variant} {os.getpid()} {socket.gethostname()} {time.time():.6f}\n"
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        os.write(fd, line.encode())  # one write with O_APPEND: lines never interleave
    finally:
        os.close(fd)


def min_clearance(result: Any, cell: Any) -> float | None:
    """Least capsule distance along a result's motion [m]: arm to arm and arm to obstacle.

    Measured at the trajectory's samples when the result has a trajectory,
    else at the ticks of ``path.q``; None for a failed result.
    """
    if not result.ok:
        return None
    from planner.output.replay import min_arm_distance

    caps = []
    best = np.inf
    n = max(len(a.trajectory.q) if a.trajectory is not None else len(a.path.q)
            for a in result.arms)
    for arm in result.arms:
        q = arm.trajectory.q if arm.trajectory is not None else arm.path.q
        q = np.asarray(q, dtype=float)
        if len(q) < n:  # an arm that has arrived rests at its goal
            q = np.vstack([q, np.repeat(q[-1:], n - len(q), axis=0)])
        seg, rad = arm.robot.capsules_in_world(q)
        rad = np.asarray(rad, dtype=float)
        caps.append((seg, rad))
        if len(cell.obstacles):
            best = min(best, float(cell.obstacles.distances(seg, rad).min()))
    between = min_arm_distance(caps)
    if between is not None:
        best = min(best, float(between.min()))
    return None if not np.isfinite(best) else best


def run_variant(task: VariantTask) -> VariantOutcome:
    """Plan one variant with the whole pipeline and measure it.

    Args:
        task: The variant.

    Returns:
        Its row and result document. Never raises for a bad variant: input
        errors become ``"error"`` rows.
    """
    from planner.coordination import plan, prepare_cell
    from planner.sweeps.locked_cache import LockedCspaceCache
    from planner.trajectory import time_plan
    from planner.world.scenario import Scenario
    from robots import RobotError

    _trace("start", task.id)
    t0 = time.perf_counter()
    opts = task.options
    cache = LockedCspaceCache(Path(task.cache_dir)) if task.cache_dir else None
    row: dict[str, Any] = {"status": "error", "method": None, "cycle_time_s": None,
                           "makespan_ticks": None, "path_length_mm": None,
                           "min_clearance_mm": None, "planning_time_s": None, "error": None}
    result_gz = None
    name_of: dict[int, str] = {}
    try:
        scn = Scenario.from_dict(task.data, task.source, Path(task.base_dir))
        cell = prepare_cell(scn, cache=cache)
        name_of = {id(a.robot): a.spec.name for a in cell.arms}
        result = plan(scn, opts.algorithm, cell=cell, coordination=opts.coordination)
        result = time_plan(result, cell, timing=opts.timing, rate=opts.rate,
                           refine_iterations=opts.refine_iterations,
                           search_iterations=opts.search_iterations)
        row["planning_time_s"] = time.perf_counter() - t0
        clear = min_clearance(result, cell)
        row.update({
            "status": result.status,
            "method": result.coordination,
            "cycle_time_s": result.cycle_time_s,
            "makespan_ticks": result.makespan_ticks if result.ok else None,
            "path_length_mm": {a.name: a.path.length * 1e3 for a in result.arms}
            if result.ok else None,
            "min_clearance_mm": None if clear is None else clear * 1e3,
            "error": None if result.ok else f"{result.failure.reason}: {result.failure.message}",
        })
        doc = result.to_json()
        result_gz = gzip.compress(json.dumps(doc).encode(), compresslevel=6, mtime=0)
    except (PlannerError, RobotError) as exc:
        row["planning_time_s"] = time.perf_counter() - t0
        row["error"] = str(exc)
    events = cache.events if cache is not None else []
    row["cache_hits"] = events.count("hit")
    row["cache_misses"] = events.count("miss")
    built: list[str] = []
    if cache is not None and name_of:
        built = [name_of.get(r, "?") for r, e in zip(cache.robot_ids, events, strict=True)
                 if e == "miss"]
    elif cache is not None:  # planning stopped inside prepare_cell: the names it gave
        built = [n or "?" for n, e in zip(cache.arms, events, strict=True) if e == "miss"]
    # (the arms are built side by side: the calls end in any order; the scenario's here)
    names = [r.get("name", "?") for r in task.data.get("robot", []) if isinstance(r, dict)]
    order = {n: i for i, n in enumerate(names)}
    row["cspace_built"] = sorted(built, key=lambda n: order.get(n, len(order)))
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    _trace("end", task.id)
    return VariantOutcome(task.id, row, result_gz)
