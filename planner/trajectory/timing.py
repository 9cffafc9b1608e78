"""Time along the composite path: rounded corners, TOPP-RA, sampling and the final certificate.

**Optimal timing.** The shortened composite polyline gets its corners rounded
by quadratic (parabolic) blends: at corner P between segments of lengths l0
and l1 (composite joint space), the path leaves the first segment at distance
d = f * min(l0, l1) before P and joins the second d after it, along the
quadratic Bezier curve with control point P. Parameterised by arc length on
the lines and by ``2 d u`` on the blend, the path's first derivative is
continuous, so TOPP-RA (Pham & Pham 2018, the ``toppra`` package) finds the
time-optimal timing under every joint's velocity and acceleration limits
(all arms' joints together: one clock). A corner with f = 0 is a stop: the
path is cut there into pieces, each timed from rest to rest, and the arm
rests at the corner for one sample period.

**The certificate of what is exported.** The trajectory is sampled at the
given rate; the samples, joined linearly, are what a controller interpolates.
Every one of those composite chords is certified (obstacles, self, every arm
pair: :class:`planner.trajectory.composite.CompositeSpace`). Where chords fail
near a blend, that blend is halved, and after :data:`MAX_HALVINGS` halvings it
becomes a stop; a stop's samples lie on the certified straight segments (one
sample falls on the corner itself, during its rest).

**Lockstep timing** (``timing="lockstep"``, for comparison): every tick takes
the same time, the slowest arm's, each tick a rest-to-rest trapezoidal move
along the tick's straight segment, the same profile for every tick, scaled so
that no joint in any tick exceeds its limits; the tick is rounded up to whole
sample periods, so every tick starts on a sample.

The limits are planned with :data:`LIMIT_MARGIN` of the real ones, so that the
samples' finite differences stay within the limits themselves.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.errors import PlannerError
from planner.trajectory.composite import CompositeSpace, drop_repeats

__all__ = [
    "LIMIT_MARGIN",
    "MAX_HALVINGS",
    "BlendedPath",
    "Sampled",
    "lockstep_timing",
    "optimal_timing",
    "rest_to_rest_time",
    "timed_duration",
]

#: Share of the joint limits the timing plans with [-].
LIMIT_MARGIN = 0.98

#: Halvings of a blend that fails the certificate before it becomes a stop.
MAX_HALVINGS = 5

#: First blend size, as a share of the room beside a corner [-]: of the shorter adjacent
#: segment, counting a segment that ends the path twice (0.5: neighbouring blends meet).
BLEND_SHARE = 0.5

#: TOPP-RA grid points per line of the path (a line's joint accelerations are constant
#: between grid points, so the limits hold exactly there).
GRID_PER_LINE = 16

#: TOPP-RA grid points per blend: inside a blend the accelerations vary between grid points
#: (the curvature term); 96 keeps them within the limits' 2 % margin (measured on Example 2:
#: 24 points give 1.039 x the planned limit, 48 give 1.007 x, 96 give 0.990 x the real one).
GRID_PER_BLEND = 96


@dataclass(frozen=True)
class Sampled:
    """A composite trajectory sampled on one clock.

    Attributes:
        t: Sample times [s], from 0 to the duration.
        q: Positions (T, dim) [rad].
        qd: Velocities (T, dim) [rad/s].
        qdd: Accelerations (T, dim) [rad/s^2].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    @property
    def duration(self) -> float:
        """The cycle time [s]."""
        return float(self.t[-1])


class BlendedPath:
    """A C1 path through composite vertices: straight lines joined by parabolic blends.

    Args:
        q: Vertices (K, dim) [rad], no two consecutive ones equal.
        share: Blend size per interior vertex, as a share of the shorter
            adjacent segment (0: a sharp corner), (K - 2,).

    The path parameter s is arc length on the lines and ``2 d u`` on a blend of
    size d (u in [0, 1]): unit speed at both ends of every piece.
    """

    def __init__(self, q: np.ndarray, share: np.ndarray) -> None:
        """Lay out the pieces."""
        q = np.asarray(q, dtype=float)
        seg = np.diff(q, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        if np.any(lengths <= 0):
            raise PlannerError("a composite path has two equal consecutive vertices")
        units = seg / lengths[:, None]
        d = np.zeros(len(q))  # blend size at each vertex (0 at the ends)
        # the room on each side: a whole segment towards an end of the path (no blend
        # there), half of it towards another corner (whose blend takes the other half)
        before = np.where(np.arange(len(seg) - 1) == 0, 2.0, 1.0) * lengths[:-1]
        after = np.where(np.arange(1, len(seg)) == len(seg) - 1, 2.0, 1.0) * lengths[1:]
        d[1:-1] = np.asarray(share, dtype=float) * np.minimum(before, after)
        self.vertices = q
        self.blend = d
        # pieces: ("line", p0, unit, length) and ("blend", a, corner, b, d)
        pieces: list[tuple] = []
        owners: list[tuple[int, ...]] = []  # the vertices whose blends a piece touches
        for k in range(len(seg)):
            start = q[k] + units[k] * d[k]
            length = lengths[k] - d[k] - d[k + 1]
            if length > 1e-9 * lengths[k]:  # not a rounding leftover of blends that meet
                pieces.append(("line", start, units[k], length))
                owners.append((k, k + 1))
            if k + 1 < len(q) - 1 and d[k + 1] > 0:
                a = q[k + 1] - units[k] * d[k + 1]
                b = q[k + 1] + units[k + 1] * d[k + 1]
                pieces.append(("blend", a, q[k + 1], b, d[k + 1]))
                owners.append((k + 1,))
        self.pieces = pieces
        self.owners = owners
        spans = [p[3] if p[0] == "line" else 2 * p[4] for p in pieces]
        self.breaks = np.concatenate([[0.0], np.cumsum(spans)])

    @property
    def length(self) -> float:
        """Path parameter range [rad]."""
        return float(self.breaks[-1])

    def piece_of(self, s: np.ndarray) -> np.ndarray:
        """Index of the piece holding each path position."""
        return np.clip(np.searchsorted(self.breaks, s, side="right") - 1, 0, len(self.pieces) - 1)

    def __call__(self, s: np.ndarray | float, order: int = 0) -> np.ndarray:
        """Position (order 0) or derivatives (1, 2) with respect to s."""
        scalar = np.ndim(s) == 0
        s = np.atleast_1d(np.asarray(s, dtype=float))
        out = np.zeros((len(s), self.vertices.shape[1]))
        idx = self.piece_of(s)
        for k in np.unique(idx):
            m = idx == k
            p = self.pieces[k]
            r = s[m] - self.breaks[k]
            if p[0] == "line":
                _, p0, u, _ = p
                out[m] = (p0 + r[:, None] * u) if order == 0 else (u if order == 1 else 0.0)
            else:
                _, a, c, b, d = p
                w = (r / (2 * d))[:, None]
                if order == 0:
                    out[m] = (1 - w) ** 2 * a + 2 * w * (1 - w) * c + w ** 2 * b
                elif order == 1:
                    out[m] = (2 * (1 - w) * (c - a) + 2 * w * (b - c)) / (2 * d)
                else:
                    out[m] = 2 * (a - 2 * c + b) / (2 * d) ** 2
        return out[0] if scalar else out

    def gridpoints(self, per_line: int = GRID_PER_LINE,
                   per_blend: int = GRID_PER_BLEND) -> np.ndarray:
        """TOPP-RA grid: every piece's ends and points inside (per line, per blend)."""
        pts = [np.linspace(a, b, (per_line if p[0] == "line" else per_blend) + 1)[:-1]
               for a, b, p in zip(self.breaks[:-1], self.breaks[1:], self.pieces, strict=True)]
        return np.unique(np.concatenate(pts + [self.breaks[-1:]]))


def _toppra_path(path: BlendedPath) -> object:
    import toppra

    class _Path(toppra.interpolator.AbstractGeometricPath):
        def __call__(self, ss, order: int = 0):  # noqa: D102 - toppra's interface
            return path(ss, order)

        @property
        def dof(self) -> int:  # noqa: D102
            return path.vertices.shape[1]

        @property
        def path_interval(self) -> np.ndarray:  # noqa: D102
            return np.array([0.0, path.length])

    return _Path()


@functools.lru_cache(maxsize=16)
def _constraints_of(vel: bytes, acc: bytes) -> list:
    import logging

    import toppra

    logging.getLogger("toppra").setLevel(logging.ERROR)
    v, a = np.frombuffer(vel), np.frombuffer(acc)
    return [toppra.constraint.JointVelocityConstraint(np.stack([-v, v], axis=1)),
            toppra.constraint.JointAccelerationConstraint(np.stack([-a, a], axis=1))]


def _constraints(vel: np.ndarray, acc: np.ndarray) -> list:
    """TOPP-RA's joint velocity and acceleration constraints, built once per pair of limits.

    They hold only the limits (the path and grid come with each solve), and building them
    costs about as much as a solve on a coarse grid.
    """
    return _constraints_of(np.ascontiguousarray(vel, dtype=float).tobytes(),
                           np.ascontiguousarray(acc, dtype=float).tobytes())


def _time_piece(path: BlendedPath, vel: np.ndarray, acc: np.ndarray,
                grid: tuple[int, int] = (GRID_PER_LINE, GRID_PER_BLEND)) -> object:
    """TOPP-RA on one rest-to-rest path: a trajectory with ``duration`` and ``(t, order)``.

    ``grid`` is the TOPP-RA grid points per line and per blend.
    """
    import toppra

    algo = toppra.algorithm.TOPPRA(_constraints(vel, acc), _toppra_path(path),
                                   gridpoints=path.gridpoints(*grid),
                                   parametrizer="ParametrizeConstAccel")
    traj = algo.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise PlannerError("TOPP-RA found no timing for the composite path")
    # the path position at each grid point's time (constant path acceleration between them)
    ss = np.asarray(algo.problem_data.gridpoints, dtype=float)
    sd = np.asarray(algo.problem_data.sd_vec, dtype=float)
    dt = np.where(sd[:-1] + sd[1:] > 0, 2 * np.diff(ss) / np.maximum(sd[:-1] + sd[1:], 1e-300),
                  0.0)
    traj.grid_times = np.concatenate([[0.0], np.cumsum(dt)])
    traj.grid_positions = ss
    return traj


def _split_at_stops(q: np.ndarray, share: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The polyline cut at its sharp corners: (vertices, blend shares) per piece."""
    cuts = [0] + [k + 1 for k, f in enumerate(share) if f <= 0] + [len(q) - 1]
    return [(q[a:b + 1], share[a:b - 1]) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]


def _sample(pieces: Sequence[tuple[BlendedPath, object]], rate: float) -> tuple[Sampled, list]:
    """Sample timed pieces on one clock (a rest of one period between pieces).

    Returns:
        The samples, and per sample the (piece, path position) it came from
        (None during a rest), to find which blend a failing chord belongs to.
    """
    starts, t0 = [], 0.0
    for k, (_, traj) in enumerate(pieces):
        starts.append(t0)
        t0 += float(traj.duration) + (1.0 / rate if k < len(pieces) - 1 else 0.0)
    total = t0
    n = int(math.floor(total * rate + 1e-9))
    t = np.arange(n + 1) / rate
    if total - t[-1] > 0.25 / rate:
        t = np.append(t, total)
    else:  # a last sample within a quarter period of the end would be all but a duplicate
        t[-1] = total
    dim = pieces[0][0].vertices.shape[1]
    q, qd, qdd = np.zeros((len(t), dim)), np.zeros((len(t), dim)), np.zeros((len(t), dim))
    where: list = [None] * len(t)
    for k, (path, traj) in enumerate(pieces):
        dur = float(traj.duration)
        end = starts[k] + dur
        nxt = starts[k + 1] if k + 1 < len(pieces) else math.inf
        m = (t >= starts[k]) & (t < nxt) if k + 1 < len(pieces) else (t >= starts[k])
        tau = np.clip(t[m] - starts[k], 0.0, dur)
        moving = t[m] <= end
        q[m] = traj(tau, 0)
        qd[m] = np.where(moving[:, None], traj(tau, 1), 0.0)
        qdd[m] = np.where(moving[:, None], traj(tau, 2), 0.0)
        for i in np.flatnonzero(m):
            where[i] = ((k, float(np.interp(t[i] - starts[k], traj.grid_times,
                                            traj.grid_positions)))
                        if t[i] <= end else None)
    q[0] = pieces[0][0].vertices[0]
    q[-1] = pieces[-1][0].vertices[-1]
    qd[-1] = 0.0
    qdd[-1] = 0.0
    return Sampled(t, q, qd, qdd), where


def optimal_timing(space: CompositeSpace | None, q: np.ndarray, vel: np.ndarray,
                   acc: np.ndarray, rate: float,
                   share: np.ndarray | None = None) -> tuple[Sampled, dict]:
    """Round the corners, time with TOPP-RA, sample, and certify the samples' chords.

    Args:
        space: The composite space and its certificate; None times the path
            without certifying it (for paths of other planners, which a
            benchmark then checks on its own).
        q: Certified composite polyline (K, dim) [rad], start to goal.
        vel: Velocity limits (dim,) [rad/s].
        acc: Acceleration limits (dim,) [rad/s^2].
        rate: Samples per second [Hz].
        share: First blend size per interior vertex of ``q`` (K - 2,), as a
            share of the room beside it (0: a stop); default
            :data:`BLEND_SHARE` everywhere. ``q`` must then have no repeated
            rows.

    Returns:
        The sampled trajectory, and figures (``stops``, ``blends``, ``halvings``).

    Raises:
        PlannerError: No certified timing (not even with a stop at every corner),
            or ``share`` of the wrong length.
    """
    vel, acc = LIMIT_MARGIN * np.asarray(vel, float), LIMIT_MARGIN * np.asarray(acc, float)
    rows = len(q)
    q = drop_repeats(np.asarray(q, dtype=float))  # rows where nothing moves add nothing
    if share is not None:
        share = np.array(share, dtype=float)
        if len(q) != rows or share.shape != (max(len(q) - 2, 0),):
            raise PlannerError(f"blend shares: need one per interior vertex of a path without "
                               f"repeated rows ({max(rows - 2, 0)}), got {share.shape}")
    if len(q) < 2:
        t = np.array([0.0])
        z = np.zeros_like(q[:1])
        return Sampled(t, q[:1].copy(), z, z.copy()), {"stops": 0, "blends": 0, "halvings": 0}
    share = np.full(len(q) - 2, BLEND_SHARE) if share is None else np.clip(share, 0.0,
                                                                           BLEND_SHARE)
    halvings = np.zeros(len(q) - 2, dtype=int)
    # every vertex may need all its halvings, and a halving can move a failure elsewhere
    for _ in range(len(share) * (MAX_HALVINGS + 1) + 2):
        parts = _split_at_stops(q, share)
        offsets = np.cumsum([0] + [len(v) - 1 for v, _ in parts])  # first vertex of each part
        timed = []
        for verts, sh in parts:
            path = BlendedPath(verts, sh)
            timed.append((path, _time_piece(path, vel, acc)))
        sampled, where = _sample(timed, rate)
        if space is None:
            ok = np.ones(len(sampled.q) - 1, dtype=bool)
        else:
            ok = space.certify(sampled.q[:-1], sampled.q[1:])
        if ok.all():
            figures = {"stops": int(np.sum(share <= 0)), "blends": int(np.sum(share > 0)),
                       "halvings": int(halvings.sum())}
            return sampled, figures
        # the blends that the failing chords touch get halved (or become stops)
        touched: set[int] = set()
        for e in np.flatnonzero(~ok):
            for w in (where[e], where[e + 1]):
                if w is None:
                    continue
                part, s = w
                path = timed[part][0]
                k = int(path.piece_of(np.array([s]))[0])
                touched |= {int(offsets[part]) + v - 1 for v in path.owners[k]}
        touched = {v for v in touched if 0 <= v < len(share) and share[v] > 0}
        if not touched:
            break
        for v in touched:
            halvings[v] += 1
            share[v] = 0.0 if halvings[v] > MAX_HALVINGS else share[v] / 2
    raise PlannerError("the timed composite path could not be certified at the sample rate "
                       f"({rate} Hz)")


def timed_duration(q: np.ndarray, share: np.ndarray, vel: np.ndarray, acc: np.ndarray,
                   rate: float, grid: tuple[int, int] = (GRID_PER_LINE, GRID_PER_BLEND)) -> float:
    """Duration [s] :func:`optimal_timing` gives a blended path before its certificate.

    Its pieces between stops timed by TOPP-RA on ``grid`` points per line and
    per blend (coarser grids are faster and close: a score for optimisers),
    plus a rest of one sample period at every stop.

    Args:
        q: Composite polyline (K, dim) [rad] without repeated rows.
        share: Blend share per interior vertex (K - 2,) (0: a stop).
        vel: Velocity limits (dim,) [rad/s] (the margin is applied here).
        acc: Acceleration limits (dim,) [rad/s^2].
        rate: Samples per second [Hz] (the length of a rest).
        grid: TOPP-RA grid points per line and per blend.
    """
    vel, acc = LIMIT_MARGIN * np.asarray(vel, float), LIMIT_MARGIN * np.asarray(acc, float)
    parts = _split_at_stops(np.asarray(q, dtype=float), np.asarray(share, dtype=float))
    total = sum(float(_time_piece(BlendedPath(v, sh), vel, acc, grid).duration)
                for v, sh in parts)
    return total + (len(parts) - 1) / rate


def rest_to_rest_time(d: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> float:
    """Least time [s] of a straight rest-to-rest move of displacement d, every joint's limits.

    With all joints on one profile (a trapezoid, or a triangle when it never
    reaches full speed), the move takes ``c + A / c`` with ``V = max |d| / v``,
    ``A = max |d| / a`` and ``c = max(V, sqrt(A))``.
    """
    d = np.abs(np.asarray(d, dtype=float))
    big_v = float(np.max(d / vel)) if d.size else 0.0
    big_a = float(np.max(d / acc)) if d.size else 0.0
    if big_a <= 0:
        return 0.0
    c = max(big_v, math.sqrt(big_a))
    return c + big_a / c


def lockstep_timing(q: np.ndarray, vel: np.ndarray, acc: np.ndarray, rate: float) -> Sampled:
    """Every tick the same duration, the slowest tick's, rest to rest along each tick's segment.

    Args:
        q: Composite rows, one per tick (T, dim) [rad].
        vel: Velocity limits (dim,) [rad/s].
        acc: Acceleration limits (dim,) [rad/s^2].
        rate: Samples per second [Hz].

    Returns:
        The sampled trajectory (its ticks start on samples).
    """
    vel, acc = LIMIT_MARGIN * np.asarray(vel, float), LIMIT_MARGIN * np.asarray(acc, float)
    q = np.asarray(q, dtype=float)
    if len(q) < 2:
        z = np.zeros_like(q[:1])
        return Sampled(np.array([0.0]), q[:1].copy(), z, z.copy())
    d = np.abs(np.diff(q, axis=0))
    big_v = float(np.max(d / vel))
    big_a = float(np.max(d / acc))
    if big_a <= 0:  # nothing moves
        z = np.zeros_like(q[:1])
        return Sampled(np.array([0.0]), q[:1].copy(), z, z.copy())
    c = max(big_v, math.sqrt(big_a))
    ta = big_a / c  # acceleration time of the shared profile
    per = math.ceil((c + ta) * rate - 1e-9)
    tick = per / rate
    # the profile sigma(tau) over [0, tick], 0 -> 1: stretched to the rounded tick by
    # lowering its cruise speed (c grows, ta stays), which keeps every limit
    c = tick - ta
    vmax = 1.0 / c
    amax = vmax / ta
    ticks = len(q) - 1
    t = np.arange(ticks * per + 1) / rate
    k = np.minimum((t * rate) // per, ticks - 1).astype(int)
    tau = t - k * tick
    sigma = np.where(tau < ta, 0.5 * amax * tau ** 2,
                     np.where(tau <= tick - ta, 0.5 * amax * ta ** 2 + vmax * (tau - ta),
                              1.0 - 0.5 * amax * (tick - tau) ** 2))
    dsig = np.where(tau < ta, amax * tau, np.where(tau <= tick - ta, vmax, amax * (tick - tau)))
    ddsig = np.where(tau < ta, amax, np.where(tau <= tick - ta, 0.0, -amax))
    step = q[k + 1] - q[k]
    qs = q[k] + sigma[:, None] * step
    qs[-1] = q[-1]
    qd = dsig[:, None] * step
    qdd = ddsig[:, None] * step
    qd[-1] = 0.0
    qdd[-1] = 0.0
    return Sampled(t, qs, qd, qdd)
