"""Executions of a coordinated plan: every arm at its own pace, keeping the dependencies.

An *execution* gives every arm a duration per segment of its waypoints and a
pause before it leaves each waypoint; an arm leaves waypoint j once its pause
there is over and every dependency on that departure holds ("B may leave j only
once A has reached i"). :func:`execute` computes the event times in continuous
time; :func:`dense_configurations` samples every arm's configuration along
them (linear joint motion inside a segment). With random durations and pauses
(:func:`random_timing`) this is the delay test of the coordination-in-time
issue: the dependencies of a delay-robust plan keep every such execution
clear, which tests and ``scripts/bench_peers.py`` replay densely.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from planner.errors import PlannerError

__all__ = ["Gate", "along", "dense_configurations", "execute", "gates_of", "progress",
           "random_timing"]

#: One dependency as indices: (robot, depart, after robot, reached).
Gate = tuple[int, int, int, int]


def gates_of(dependencies: Sequence[dict], names: Sequence[str]) -> list[Gate]:
    """The result file's ``dependencies`` as index tuples.

    Raises:
        PlannerError: A dependency names an unknown robot.
    """
    idx = {n: i for i, n in enumerate(names)}
    try:
        return [(idx[d["robot"]], int(d["depart"]), idx[d["after"]["robot"]],
                 int(d["after"]["reached"])) for d in dependencies]
    except KeyError as exc:
        raise PlannerError(f"a dependency names an unknown robot or lacks a key: {exc}") from exc


def random_timing(rng: np.random.Generator, lengths: Sequence[int]
                  ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Random durations per segment [s] (uniform 0.2..2) and pauses per waypoint [s].

    A pause is none with probability 1/2, else exponential with mean 1.5 s.
    """
    dur = [rng.uniform(0.2, 2.0, size=max(n - 1, 0)) for n in lengths]
    pause = [np.where(rng.random(n) < 0.5, 0.0, rng.exponential(1.5, size=n)) for n in lengths]
    return dur, pause


def execute(lengths: Sequence[int], gates: Sequence[Gate], dur: Sequence[np.ndarray],
            pause: Sequence[np.ndarray]) -> tuple[list[list[float]], list[list[float]]]:
    """Event times of one execution: ``reach[a][k]`` and ``leave[a][k]`` [s].

    Args:
        lengths: Waypoints per arm.
        gates: The dependencies (:data:`Gate`).
        dur: Per arm, the duration of each segment [s].
        pause: Per arm, the pause before leaving each waypoint [s].

    Raises:
        PlannerError: The dependencies deadlock (no arm may move).
    """
    gate: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for robot, depart, after, reached in gates:
        gate.setdefault((robot, depart), []).append((after, reached))
    reach: list[list[float | None]] = [[0.0] + [None] * (n - 1) for n in lengths]
    leave: list[list[float | None]] = [[None] * max(n - 1, 0) for n in lengths]
    at = [0] * len(lengths)
    while any(at[a] < n - 1 for a, n in enumerate(lengths)):
        moved = False
        for a, n in enumerate(lengths):
            while at[a] < n - 1:
                k = at[a]
                need = gate.get((a, k), [])
                if any(reach[x][i] is None for x, i in need):
                    break
                leave[a][k] = max([reach[a][k] + pause[a][k]] + [reach[x][i] for x, i in need])
                reach[a][k + 1] = leave[a][k] + dur[a][k]
                at[a] += 1
                moved = True
        if not moved:
            raise PlannerError("the execution deadlocked: no arm may leave its waypoint")
    return reach, leave  # type: ignore[return-value]


def progress(reach: Sequence[float], leave: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints (times [s], progress) of an arm's progress s(t) along its waypoints.

    s = k from ``reach[k]`` to ``leave[k]``, linear in between (``np.interp`` evaluates it).
    """
    ts, ss = [reach[0]], [0.0]
    for k in range(len(leave)):
        ts += [leave[k], reach[k + 1]]
        ss += [float(k), float(k + 1)]
    return np.asarray(ts, dtype=float), np.asarray(ss, dtype=float)


def dense_configurations(reach: Sequence[Sequence[float]], leave: Sequence[Sequence[float]],
                         waypoints: Sequence[np.ndarray], samples_per_segment: int
                         ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Every arm's configuration along an execution, sampled densely in time.

    Between two event times each arm moves linearly inside its segment; every
    such piece gets at least ``samples_per_segment`` samples per segment the
    fastest arm crosses in it.

    Returns:
        The sample times [s], and per arm its configurations there (T, nq) [rad].
    """
    curves = [progress(r, lv) for r, lv in zip(reach, leave, strict=True)]
    bp = np.unique(np.concatenate([t for t, _ in curves]))
    ts = []
    for t0, t1 in itertools.pairwise(bp):
        span = max(abs(float(np.interp(t1, t, s) - np.interp(t0, t, s))) for t, s in curves)
        k = max(1, math.ceil(samples_per_segment * span))
        ts.append(np.linspace(t0, t1, k, endpoint=False))
    ts.append(bp[-1:])
    t = np.concatenate(ts)
    return t, [along(np.asarray(q, dtype=float), np.interp(t, tc, sc))
               for (tc, sc), q in zip(curves, waypoints, strict=True)]


def along(q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Configurations at fractional waypoint indices ``s`` of the polyline ``q`` (K, nq).

    ``s = 2.5`` is halfway from waypoint 2 to waypoint 3; a single waypoint is
    held whatever ``s`` is.
    """
    if len(q) == 1:
        return np.repeat(q, len(s), axis=0)
    k = np.minimum(np.floor(s).astype(int), len(q) - 2)
    return q[k] + (s - k)[:, None] * (q[k + 1] - q[k])
