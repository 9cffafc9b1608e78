"""Random executions of timed plans, and their dense replay (shared by several test files).

An execution: a random duration per segment, a random pause before leaving each waypoint,
each arm leaving a waypoint only once its dependencies hold; event times in continuous time.
"""

from collections import defaultdict

import numpy as np


def draw_timing(rng, lengths):
    """Random durations per segment (0.2..2) and pauses before leaving each waypoint."""
    dur = [rng.uniform(0.2, 2.0, size=max(n - 1, 0)) for n in lengths]
    pause = [np.where(rng.random(n) < 0.5, 0.0, rng.exponential(1.5, size=n)) for n in lengths]
    return dur, pause


def execute(lengths, deps, dur, pause):
    """Event times: reach[a][k], leave[a][k]; an arm leaves once its pause is over and its
    dependencies hold."""
    gate = defaultdict(list)
    for d in deps:
        gate[(d.robot, d.depart)].append((d.after_robot, d.reached))
    reach = [[0.0] + [None] * (n - 1) for n in lengths]
    leave = [[None] * (n - 1) for n in lengths]
    at = [0] * len(lengths)
    while any(at[a] < n - 1 for a, n in enumerate(lengths)):
        moved = False
        for a, n in enumerate(lengths):
            while at[a] < n - 1:
                k = at[a]
                need = gate[(a, k)]
                if any(reach[x][i] is None for x, i in need):
                    break
                leave[a][k] = max([reach[a][k] + pause[a][k]] + [reach[x][i] for x, i in need])
                reach[a][k + 1] = leave[a][k] + dur[a][k]
                at[a] += 1
                moved = True
        assert moved, "the execution deadlocked"
    return reach, leave


def progress_fn(reach, leave):
    """s(t) of one arm: waypoint k from reach[k] to leave[k], linear in between."""
    ts, ss = [reach[0]], [0.0]
    for k in range(len(leave)):
        ts += [leave[k], reach[k + 1]]
        ss += [float(k), float(k + 1)]
    ts, ss = np.array(ts), np.array(ss)
    return ts, lambda t: np.interp(t, ts, ss)


def pieces(times):
    """The breakpoints of an execution (all event times), sorted."""
    return np.unique(np.concatenate([t for t, _ in times]))


def segment_distances(p1, q1, p2, q2) -> np.ndarray:
    """Distances between segments p1-q1 and p2-q2 (broadcast, non-degenerate), numpy."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...i,...i", d1, d1)
    e = np.einsum("...i,...i", d2, d2)
    f = np.einsum("...i,...i", d2, r)
    c = np.einsum("...i,...i", d1, r)
    b = np.einsum("...i,...i", d1, d2)
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-14 * a * e, np.clip((b * f - c * e) / denom, 0, 1), 0.0)
        t = (b * s + f) / e
        s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = np.clip(t, 0, 1)
    gap = p1 + d1 * s[..., None] - p2 - d2 * t[..., None]
    return np.linalg.norm(gap, axis=-1)


def dense_configurations(reach, leave, waypoints, samples_per_segment):
    """Every arm's configuration along an execution, sampled densely in time.

    Between two event times each arm moves linearly in its segment; every piece gets at
    least ``samples_per_segment`` samples per segment the fastest arm crosses.

    Returns:
        The sample times, and per arm its configurations there (T, nq).
    """
    import itertools
    import math

    fns = [progress_fn(r, lv) for r, lv in zip(reach, leave, strict=True)]
    bp = pieces(fns)
    ts = []
    for t0, t1 in itertools.pairwise(bp):
        span = max(abs(f(t1) - f(t0)) for _, f in fns)
        k = max(1, math.ceil(samples_per_segment * span))
        ts.append(np.linspace(t0, t1, k, endpoint=False))
    ts.append(bp[-1:])
    t = np.concatenate(ts)
    out = []
    for (_, f), q in zip(fns, waypoints, strict=True):
        q = np.asarray(q, dtype=float)
        if len(q) == 1:
            out.append(np.repeat(q, len(t), axis=0))
            continue
        s = f(t)
        k = np.minimum(np.floor(s).astype(int), len(q) - 2)
        out.append(q[k] + (s - k)[:, None] * (q[k + 1] - q[k]))
    return t, out
