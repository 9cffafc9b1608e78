"""A result's arms, loaded, and their lockstep motion (shared by the figures and the viewer).

:func:`load_arms` loads every arm of a ``planner.result/1`` dictionary with
its coordinated and uncoordinated paths. :func:`lockstep_motion` turns the
paths into one timed motion by the lockstep rule of :mod:`planner.results`
(at tick t an arm is at step ``min(t, len - 1)``), sampled between the ticks
by linear joint interpolation, and :func:`min_arm_distance` gives the minimum
arm-arm SSV distance along it with the project's capsule kernels
(:func:`planner.world.pair_distances`). :func:`min_distance_series` and
:func:`lockstep_min_distance` put the two together.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.errors import PlannerError
from planner.results import check_result, lockstep_indices
from planner.world import pair_distances

if TYPE_CHECKING:  # pragma: no cover
    from robots import Robot

__all__ = [
    "ARM_COLOURS",
    "Arm",
    "ee_positions",
    "load_arms",
    "lockstep_min_distance",
    "lockstep_motion",
    "min_arm_distance",
    "min_distance_series",
]

#: Colours of the arms, in result order (matplotlib's tab10), shared by figures and viewer.
ARM_COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#9467bd",
    "#d62728",
    "#17becf",
    "#8c564b",
    "#e377c2",
    "#bcbd22",
    "#7f7f7f",
)


# -- arms --------------------------------------------------------------------------------
@dataclass
class Arm:
    """One arm of a result, loaded.

    Attributes:
        name: Name of the arm in the scenario.
        robot: The loaded robot at its base pose.
        colour: Drawing colour (hex).
        path: Coordinated path, shape (S, nq) [rad] (S may be 0 when planning failed).
        uncoordinated: Uncoordinated path, shape (U, nq) [rad].
        start: Start end-effector position [m], or None.
        goal: Goal end-effector position [m], or None.
        entry: The arm's entry in the result.
    """

    name: str
    robot: Robot
    colour: str
    path: np.ndarray
    uncoordinated: np.ndarray
    start: np.ndarray | None
    goal: np.ndarray | None
    entry: dict[str, Any]

    def steps(self, which: str) -> np.ndarray:
        """The ``"path"`` or ``"uncoordinated"`` configurations, (S, nq) [rad]."""
        return self.path if which == "path" else self.uncoordinated


def _load_robot(entry: dict[str, Any], index: int) -> Robot:
    """Load the arm of one result entry, tolerating a moved built-in URDF."""
    from robots import RobotError, builtin_names, known_names, load_robot
    from robots.registry import resolve

    urdf = str(entry["urdf"])
    base = np.asarray(entry["base"], dtype=float)
    ee = entry.get("ee_frame")
    label = f"robots[{index}] ({entry.get('name', '?')})"
    if base.shape != (4, 4):
        raise PlannerError(f"{label}: base must be 4 x 4, got shape {base.shape}")
    try:
        return load_robot(urdf, base=base, ee_frame=ee)
    except RobotError as exc:
        first = exc
    # The file moved (result from another machine): a built-in arm of the same name.
    for name in (entry.get("arm"), Path(urdf).stem):
        if isinstance(name, str) and name in builtin_names():
            try:
                return load_robot(name, base=base, ee_frame=ee)
            except RobotError:
                pass
    # example-robot-data URDFs need their package folders, which load_robot takes
    # only through the robot's name: the entry's "arm" if it is one, else the
    # name whose URDF is this file.
    arm = entry.get("arm")
    if isinstance(arm, str) and arm in known_names():
        try:
            return load_robot(arm, base=base, ee_frame=ee)
        except RobotError:
            pass
    if Path(urdf).is_file() and entry.get("package_dirs"):
        for name in known_names():
            if name in builtin_names():
                continue
            try:
                if str(resolve(name).urdf) == str(Path(urdf).resolve()):
                    return load_robot(name, base=base, ee_frame=ee)
            except RobotError:
                continue
            except Exception:  # noqa: BLE001 - a broken loader entry is not ours to report
                continue
    raise PlannerError(f"{label}: cannot load the arm from {urdf}: {first}") from first


def _path_array(entry: dict[str, Any], key: str, nq: int, label: str) -> np.ndarray:
    """The configurations of ``entry[key]["q"]`` as (S, nq), empty if absent."""
    section = entry.get(key)
    q = section.get("q") if isinstance(section, dict) else None
    if not q:
        return np.zeros((0, nq))
    arr = np.asarray(q, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != nq:
        raise PlannerError(f"{label}: {key}.q must be a list of {nq}-value configurations")
    if not np.all(np.isfinite(arr)):
        raise PlannerError(f"{label}: {key}.q has non-finite values")
    return arr


def _point(value: object) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float).reshape(-1)
    return arr if arr.shape == (3,) and np.all(np.isfinite(arr)) else None


def load_arms(result: dict[str, Any]) -> list[Arm]:
    """Load every arm of a result with its paths.

    Args:
        result: A checked ``planner.result/1`` dictionary.

    Returns:
        The arms, in result order, coloured by :data:`ARM_COLOURS`.

    Raises:
        PlannerError: An arm cannot be loaded or a path has the wrong shape.
    """
    arms = []
    for i, entry in enumerate(result["robots"]):
        robot = _load_robot(entry, i)
        label = f"robots[{i}] ({entry.get('name', '?')})"
        arms.append(
            Arm(
                name=str(entry.get("name", f"arm{i}")),
                robot=robot,
                colour=ARM_COLOURS[i % len(ARM_COLOURS)],
                path=_path_array(entry, "path", robot.nq, label),
                uncoordinated=_path_array(entry, "uncoordinated", robot.nq, label),
                start=_point(entry.get("start")),
                goal=_point(entry.get("goal")),
                entry=entry,
            )
        )
    return arms


def ee_positions(robot: Robot, q: np.ndarray) -> np.ndarray:
    """End-effector positions of N configurations, (N, nq) -> (N, 3) [m]."""
    q = np.asarray(q, dtype=float).reshape(-1, robot.nq)
    if q.shape[0] == 0:
        return np.zeros((0, 3))
    return robot.chain.frame_poses(q, robot.ee_joint, robot.ee_placement)[1]


# -- the lockstep motion -----------------------------------------------------------------
def _no_motion(path: np.ndarray) -> np.ndarray:
    """The (0, nq) motion of an arm without a path."""
    return np.zeros((0, path.shape[-1] if path.ndim == 2 else 0))


def lockstep_motion(paths: Sequence[np.ndarray], samples_per_step: int = 1) -> list[np.ndarray]:
    """Every arm's configurations along the lockstep motion, sampled between the ticks.

    Sample f is at lockstep time ``f / samples_per_step``. At a tick every arm
    is where the lockstep rule (:func:`planner.results.lockstep_indices`) puts
    it; between ticks t and t + 1 it moves linearly in joint space from its
    step at t to its step at t + 1 (an arm that has arrived stays put). With
    ``samples_per_step`` 1 the samples are exactly the ticks.

    Args:
        paths: Configurations of each arm, (S_i, nq_i) [rad]; S_i may be 0.
        samples_per_step: Samples per lockstep step (>= 1).

    Returns:
        One array per arm, (F, nq_i) [rad] with ``F = (T - 1) * samples_per_step
        + 1`` for the longest path's T steps; (0, nq_i) for an arm without a
        path (and for every arm when none has one).

    Raises:
        PlannerError: ``samples_per_step`` is not a positive integer.
    """
    if isinstance(samples_per_step, bool) or not isinstance(samples_per_step, (int, np.integer)):
        raise PlannerError(f"samples_per_step must be a positive integer, got {samples_per_step!r}")
    k = int(samples_per_step)
    if k < 1:
        raise PlannerError(f"samples_per_step must be a positive integer, got {samples_per_step!r}")
    arrays = [np.asarray(p, dtype=float) for p in paths]
    lengths = [len(p) for p in arrays]
    ticks = max(lengths, default=0)
    if ticks == 0:
        return [_no_motion(p) for p in arrays]
    # one tick past the end, so that every sample has a next tick (the last one
    # is at the last tick with weight 0; past the end every arm has arrived)
    idx = lockstep_indices(lengths, ticks + 1)
    f = np.arange((ticks - 1) * k + 1)
    t0 = f // k
    t1 = t0 + 1
    w = ((f % k) / k)[:, None]
    out = []
    for i, p in enumerate(arrays):
        if lengths[i] == 0:
            out.append(_no_motion(p))
            continue
        out.append((1.0 - w) * p[idx[t0, i]] + w * p[idx[t1, i]])
    return out


def min_arm_distance(
    capsules: Sequence[tuple[np.ndarray, np.ndarray] | None],
) -> np.ndarray | None:
    """Minimum SSV distance between any two arms at every sample of a motion.

    Args:
        capsules: Per arm, its capsules along the motion as ``(segments (F, K, 2, 3)
            [m], radii (K,) [m])``, or None for an arm without a path.

    Returns:
        Signed distances, shape (F,) [m] (negative where capsules overlap; see
        :mod:`planner.ssv` for what the value means then), or None when fewer
        than two arms have capsules.
    """
    have = [c for c in capsules if c is not None]
    if len(have) < 2:
        return None
    out = np.full(have[0][0].shape[0], np.inf)
    for n, (seg_a, rad_a) in enumerate(have):
        for seg_b, rad_b in have[n + 1 :]:
            d = pair_distances(seg_a, np.asarray(rad_a, float), seg_b, np.asarray(rad_b, float))
            out = np.minimum(out, d.min(axis=1))
    return out


def min_distance_series(
    arms: list[Arm], which: str = "path", samples_per_step: int = 1
) -> np.ndarray:
    """Minimum arm-arm distance along the lockstep motion of loaded arms.

    Args:
        arms: Arms from :func:`load_arms`.
        which: ``"path"`` (coordinated) or ``"uncoordinated"``.
        samples_per_step: Samples per lockstep step (1: at the steps only).

    Returns:
        Distances, shape ((T - 1) * samples_per_step + 1,) [m] with T the
        longest path (sample f at lockstep time ``f / samples_per_step``);
        empty with fewer than two arms that have a path.

    Raises:
        PlannerError: ``samples_per_step`` is not a positive integer.
    """
    paths = [arm.steps(which) for arm in arms]
    motion = lockstep_motion(paths, samples_per_step)
    if sum(1 for p in paths if len(p)) < 2:
        return np.zeros(0)
    capsules = []
    for arm, q in zip(arms, motion, strict=True):
        if len(q) == 0:
            capsules.append(None)
            continue
        seg, rad = arm.robot.capsules_in_world(q)
        capsules.append((seg, np.asarray(rad, dtype=float)))
    dist = min_arm_distance(capsules)
    return np.zeros(0) if dist is None else dist


def lockstep_min_distance(
    result: dict[str, Any], which: str = "path", samples_per_step: int = 1
) -> np.ndarray:
    """Minimum arm-arm capsule distance along the lockstep motion of a result.

    At lockstep step t every arm is at step ``min(t, len - 1)`` of its path;
    between steps the arms move by linear joint interpolation.

    Args:
        result: A ``planner.result/1`` dictionary.
        which: ``"path"`` (after coordination) or ``"uncoordinated"`` (before).
        samples_per_step: Samples per lockstep step (1: at the steps only).

    Returns:
        Signed distances [m] (negative where capsules overlap), one per
        sample (see :func:`min_distance_series`).

    Raises:
        PlannerError: The result is malformed or an arm cannot be loaded.
    """
    check_result(result)
    return min_distance_series(load_arms(result), which, samples_per_step)
