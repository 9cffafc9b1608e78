"""Random executions of timed plans, and their dense replay (shared by several test files).

The execution model is the library's (:mod:`planner.coordination.executions`); these are
the tests' spellings of it (dependencies as objects with ``robot``, ``depart``,
``after_robot``, ``reached``), and the tests' own numpy segment distances.
"""

import numpy as np
from coal_oracle import coal_distance, coal_segment

from planner.coordination import executions as _ex
from planner.coordination.executions import dense_configurations  # noqa: F401 - re-export

draw_timing = _ex.random_timing


def execute(lengths, deps, dur, pause):
    """Event times: reach[a][k], leave[a][k] (the library's, with dependency objects)."""
    gates = [(d.robot, d.depart, d.after_robot, d.reached) for d in deps]
    return _ex.execute(lengths, gates, dur, pause)


def progress_fn(reach, leave):
    """s(t) of one arm: waypoint k from reach[k] to leave[k], linear in between."""
    ts, ss = _ex.progress(reach, leave)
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


def closest_pair(seg_a, ra, seg_b, rb, clearance, band, stop_below=None):
    """Smallest distance [m] between two arms' capsules over samples (N, K, 2, 3).

    Every capsule pair at every sample with the numpy segment distances; the pairs
    closer than ``clearance + band`` again with coal, whose distance counts. With
    ``stop_below``, the first coal distance below it is returned at once.
    """
    d = segment_distances(seg_a[:, :, None, 0], seg_a[:, :, None, 1],
                          seg_b[:, None, :, 0], seg_b[:, None, :, 1])
    d = d - ra[None, :, None] - rb[None, None, :]
    best = float(d.min())
    for n, ka, kb in zip(*np.nonzero(d < clearance + band), strict=True):
        g0, t0 = coal_segment(seg_a[n, ka, 0], seg_a[n, ka, 1], ra[ka])
        g1, t1 = coal_segment(seg_b[n, kb, 0], seg_b[n, kb, 1], rb[kb])
        dc = coal_distance(g0, t0, g1, t1)
        best = min(best, dc)
        if stop_below is not None and dc < stop_below:
            return dc
    return best
