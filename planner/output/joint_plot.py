"""The timed trajectory of a result, and a PNG plot of its joint positions and velocities.

A result whose paths were turned into an executable motion carries, per arm,
``robots[i]["trajectory"] = {"t": [s...], "q": [[rad...]...], "qd": [...],
"qdd": [...]}`` (every arm on the same time grid, ``t[0] = 0``, the last time
equal to the top-level ``"cycle_time_s"``) and optionally
``robots[i]["limits"] = {"velocity": [rad/s...], "acceleration": [rad/s^2...]}``.

:func:`read_trajectory` reads and checks that part of a result
(:class:`Trajectory`, or None for a result without one) and
:meth:`Trajectory.sample` evaluates it at any time (linear between the
samples: the motion a controller interpolates, the one the planner
certified); the HTML viewer (:mod:`planner.output.viewer`) uses both.

:func:`write_joint_plot` writes one PNG (matplotlib, ``Agg`` backend,
written atomically through :func:`planner.files.atomic_path`): one row per
arm, joint positions [rad] on the left and joint velocities [rad/s] on the
right against time [s], with the URDF's position limits and the result's
velocity limits as dashed lines in the joint's colour.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import PlannerError
from planner.files import atomic_path
from planner.output.replay import load_arms
from planner.results import check_result

__all__ = [
    "DPI",
    "FIG_WIDTH_IN",
    "ROW_HEIGHT_IN",
    "Trajectory",
    "joint_plot_size",
    "read_trajectory",
    "write_joint_plot",
]

#: Width of the joint plot [in].
FIG_WIDTH_IN = 11.0
#: Height of one arm's row of the joint plot [in].
ROW_HEIGHT_IN = 3.0
#: Extra height for the title [in].
_TITLE_IN = 0.6
#: Resolution of the joint plot [pixel/in].
DPI = 100

#: Slack allowed between the last trajectory time and ``cycle_time_s`` [s].
_CYCLE_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Trajectory:
    """The timed motion of every arm of a result.

    Attributes:
        t: Sample times, shape (N,) [s], non-decreasing, ``t[0] = 0``.
        q: Per arm, joint positions at the samples, (N, nq_i) [rad].
        qd: Per arm, joint velocities (N, nq_i) [rad/s], or None when absent.
        qdd: Per arm, joint accelerations (N, nq_i) [rad/s^2], or None when absent.
        cycle_time: Duration of the motion [s] (the last sample time).
        velocity_limits: Per arm, the velocity limits (nq_i,) [rad/s], or None.
        acceleration_limits: Per arm, the acceleration limits (nq_i,) [rad/s^2], or None.
    """

    t: np.ndarray
    q: list[np.ndarray]
    qd: list[np.ndarray | None]
    qdd: list[np.ndarray | None]
    cycle_time: float
    velocity_limits: list[np.ndarray | None]
    acceleration_limits: list[np.ndarray | None]

    def sample(self, times: np.ndarray) -> list[np.ndarray]:
        """Every arm's joint positions at the given times.

        Between two samples the motion is the straight line in joint space:
        the samples joined linearly are what a controller interpolates and what
        the planner certified collision-free. Before 0 and after the cycle time
        the arm rests at its first or last sample.

        Args:
            times: Times, shape (M,) [s].

        Returns:
            Per arm, positions (M, nq_i) [rad].
        """
        times = np.clip(np.asarray(times, dtype=float).reshape(-1), 0.0, self.cycle_time)
        t = self.t
        if len(t) == 1:
            return [np.repeat(q[:1], len(times), axis=0) for q in self.q]
        i = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 2)
        h = t[i + 1] - t[i]
        s = np.where(h > 0, (times - t[i]) / np.where(h > 0, h, 1.0), 1.0)[:, None]
        return [q[i] + s * (q[i + 1] - q[i]) for q in self.q]

    def velocities(self) -> list[np.ndarray]:
        """Per arm, the joint velocities at the samples (N, nq_i) [rad/s].

        The result's own ``qd`` when present, else finite differences of ``q``.
        """
        out = []
        for q, qd in zip(self.q, self.qd, strict=True):
            if qd is not None:
                out.append(qd)
            elif len(self.t) < 2 or self.cycle_time <= 0:
                out.append(np.zeros_like(q))
            else:
                out.append(np.gradient(q, self.t, axis=0))
        return out


def _array(value: object, label: str, ndim: int) -> np.ndarray:
    """A finite float array of ``ndim`` dimensions, or PlannerError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PlannerError(f"{label} is not a numeric array: {exc}") from exc
    if arr.ndim != ndim:
        raise PlannerError(f"{label} must have {ndim} dimension(s), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PlannerError(f"{label} has non-finite values")
    return arr


def _limit(entry: dict[str, Any], key: str, nq: int, label: str) -> np.ndarray | None:
    """``entry["limits"][key]`` as (nq,) positive values, None when absent."""
    limits = entry.get("limits")
    if not isinstance(limits, dict) or limits.get(key) is None:
        return None
    arr = _array(limits[key], f"{label}.limits.{key}", 1)
    if arr.shape != (nq,):
        raise PlannerError(f"{label}.limits.{key} needs {nq} values, got {arr.size}")
    if np.any(arr <= 0):
        raise PlannerError(f"{label}.limits.{key} must be positive")
    return arr


def read_trajectory(result: dict[str, Any]) -> Trajectory | None:
    """The timed trajectory of a result, checked, or None when it has none.

    Args:
        result: A ``planner.result/1`` dictionary.

    Returns:
        The trajectory of every arm, or None when no arm has a ``trajectory``
        (older results, failed results).

    Raises:
        PlannerError: Some arms have a trajectory and others not, or a
            trajectory is malformed (shapes, non-finite values, decreasing
            times, arms on different time grids, a ``cycle_time_s`` that is
            not the last time).
    """
    check_result(result)
    robots = result["robots"]
    have = [isinstance(e.get("trajectory"), dict) for e in robots]
    if not any(have):
        return None
    if not all(have):
        missing = ", ".join(f"robots[{i}]" for i, h in enumerate(have) if not h)
        raise PlannerError(f"{missing} without a trajectory, while other arms have one")
    t_ref: np.ndarray | None = None
    qs, qds, qdds, vel, acc = [], [], [], [], []
    for i, entry in enumerate(robots):
        label = f"robots[{i}] ({entry.get('name', '?')})"
        traj = entry["trajectory"]
        t = _array(traj.get("t"), f"{label}.trajectory.t", 1)
        if len(t) == 0:
            raise PlannerError(f"{label}.trajectory.t is empty")
        if np.any(np.diff(t) < 0):
            raise PlannerError(f"{label}.trajectory.t must not decrease")
        if abs(t[0]) > 1e-6:
            raise PlannerError(f"{label}.trajectory.t must start at 0 s, starts at {t[0]:.6g} s")
        if t_ref is None:
            t_ref = t
        elif t.shape != t_ref.shape or not np.allclose(t, t_ref, rtol=0.0, atol=1e-9):
            raise PlannerError(f"{label}.trajectory.t differs from robots[0]'s time grid")
        q = _array(traj.get("q"), f"{label}.trajectory.q", 2)
        if q.shape[0] != len(t):
            raise PlannerError(
                f"{label}.trajectory.q has {q.shape[0]} rows for {len(t)} times"
            )
        nq = q.shape[1]
        qs.append(q)
        for key, out in (("qd", qds), ("qdd", qdds)):
            if traj.get(key) is None:
                out.append(None)
                continue
            arr = _array(traj[key], f"{label}.trajectory.{key}", 2)
            if arr.shape != q.shape:
                raise PlannerError(
                    f"{label}.trajectory.{key} has shape {arr.shape}, q has {q.shape}"
                )
            out.append(arr)
        vel.append(_limit(entry, "velocity", nq, label))
        acc.append(_limit(entry, "acceleration", nq, label))
    if t_ref is None:  # pragma: no cover - robots is never empty after check_result
        return None
    t_ref = t_ref - t_ref[0]
    duration = float(t_ref[-1])
    cycle = result.get("cycle_time_s")
    if cycle is not None:
        if isinstance(cycle, bool) or not isinstance(cycle, (int, float)) or not math.isfinite(
            cycle
        ):
            raise PlannerError(f"cycle_time_s must be a finite number, got {cycle!r}")
        if abs(float(cycle) - duration) > _CYCLE_TOLERANCE:
            raise PlannerError(
                f"cycle_time_s is {float(cycle):.6g} s but the trajectories end at "
                f"{duration:.6g} s"
            )
    return Trajectory(t_ref, qs, qds, qdds, duration, vel, acc)


def joint_plot_size(arms: int) -> tuple[int, int]:
    """Width and height [pixel] of the joint plot of a result with ``arms`` arms."""
    return (
        round(FIG_WIDTH_IN * DPI),
        round((ROW_HEIGHT_IN * max(arms, 1) + _TITLE_IN) * DPI),
    )


def write_joint_plot(result: dict[str, Any], path: Path) -> Path:
    """Write the PNG of every arm's joint positions and velocities over the trajectory.

    One row per arm: positions [rad] (left) and velocities [rad/s] (right)
    against time [s], one colour per joint; dashed lines in the joint's
    colour mark the URDF's position limits and, when the result has them
    (``robots[i]["limits"]["velocity"]``), the velocity limits.

    Args:
        result: A ``planner.result/1`` dictionary with a trajectory.
        path: The PNG file to write (its folder is created if missing).

    Returns:
        ``path``, written atomically (an interrupted call leaves the previous
        file or none).

    Raises:
        PlannerError: The result has no trajectory, the trajectory is
            malformed, or an arm cannot be loaded.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    traj = read_trajectory(result)
    if traj is None:
        status = result.get("status", "?")
        raise PlannerError(
            f"the result (status {status!r}) has no trajectory (robots[i].trajectory): "
            "nothing to plot; plan it with trajectory generation first"
        )
    arms = load_arms(result)
    for arm, q in zip(arms, traj.q, strict=True):
        if q.shape[1] != arm.robot.nq:
            raise PlannerError(
                f"arm {arm.name!r}: trajectory has {q.shape[1]} joints, the arm {arm.robot.nq}"
            )
    width, height = joint_plot_size(len(arms))
    fig, axes = plt.subplots(
        len(arms), 2, figsize=(width / DPI, height / DPI), dpi=DPI, squeeze=False
    )
    colours = plt.get_cmap("tab10").colors
    t = traj.t
    span = (0.0, traj.cycle_time if traj.cycle_time > 0 else 1.0)
    for k, (arm, q, qd) in enumerate(zip(arms, traj.q, traj.velocities(), strict=True)):
        ax_q, ax_v = axes[k]
        names = arm.robot.joint_names
        lower, upper = arm.robot.lower, arm.robot.upper
        vmax = traj.velocity_limits[k]
        for j in range(q.shape[1]):
            c = colours[j % len(colours)]
            ax_q.plot(t, q[:, j], color=c, lw=1.4, label=names[j] if j < len(names) else f"q{j}")
            for lim in (lower[j], upper[j]):
                ax_q.axhline(lim, color=c, lw=0.9, ls="--", alpha=0.8)
            ax_v.plot(t, qd[:, j], color=c, lw=1.4)
            if vmax is not None:
                for lim in (-vmax[j], vmax[j]):
                    ax_v.axhline(lim, color=c, lw=0.9, ls="--", alpha=0.8)
        ax_q.set_title(f"{arm.name}: joint positions (dashed: URDF limits)", fontsize=10)
        ax_v.set_title(
            f"{arm.name}: joint velocities"
            + (" (dashed: velocity limits)" if vmax is not None else " (no velocity limits)"),
            fontsize=10,
        )
        ax_q.set_ylabel("position [rad]")
        ax_v.set_ylabel("velocity [rad/s]")
        for ax in (ax_q, ax_v):
            ax.set_xlim(*span)
            ax.grid(True, alpha=0.3)
            ax.set_xlabel("time [s]")
        ax_q.legend(fontsize=7, loc="upper right", ncol=2, framealpha=0.8)
    scenario = str(result.get("scenario", "")) or "result"
    fig.suptitle(f"{scenario}: trajectory, cycle time {traj.cycle_time:.3f} s", fontsize=12)
    fig.subplots_adjust(
        left=0.07,
        right=0.98,
        bottom=0.5 / (height / DPI) + 0.02,
        top=1.0 - _TITLE_IN / (height / DPI),
        wspace=0.22,
        hspace=0.55,
    )
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=DPI)
    finally:
        plt.close(fig)
    return Path(path)
