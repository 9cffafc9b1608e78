"""Closed-form inverse kinematics of six-axis arms: every branch at once, batched.

Two classes of 6R arm have an analytic IK with up to eight solutions per pose:

* :class:`PieperIK` -- a spherical wrist (axes 4, 5 and 6 meet in one point,
  the wrist centre) behind two parallel axes 2 and 3 (Pieper's solution): the
  wrist centre gives theta1 (2 shoulder branches), then theta3 and theta2
  (2 elbow branches); the orientation left for the wrist gives theta4..6
  (2 wrist branches). The paper's Table I arm (``six_axis_arm``,
  ``six_axis_arm_tool``) is of this class.
* :class:`HawkinsIK` -- three parallel axes 2, 3 and 4 and a wrist whose axes
  5 and 6 meet (the Universal Robots UR3/UR5/UR10, and the Unitree Z1):
  Hawkins' solution ("Analytic Inverse Kinematics for the Universal Robots
  UR-5/UR-10 Arms", 2013) -- theta1 from the point where axes 5 and 6 meet
  (2 shoulder branches), theta5 from the direction of axis 6 (2 wrist
  branches), theta6 and theta2 + theta3 + theta4 from the orientation, then
  theta3 (2 elbow branches), theta2 and theta4.

No DH table is typed in: both solvers read the screw axes of the Pinocchio
model at q = 0 (world direction and a point of every joint axis, in the frame
of the model's root) and the end-effector pose at q = 0, and solve in the
product-of-exponentials form ``T(q) = exp(xi1 q1) ... exp(xi6 q6) M`` with
Paden-Kahan subproblems. The constructor checks the structure the closed form
needs (serial 6R chain, the parallel and intersecting axes, exactly to
``STRUCTURE_TOL``) and raises :class:`NotAnalytic` otherwise;
:func:`analytic_solver` returns None instead, so the caller falls back to the
damped-least-squares :meth:`robots.chain.Chain.ik`.

Branch index ``k = 4 s + 2 e + w`` (the same for both classes; a bit of 0 is
the nominal choice, so branch 0 holds the zero configuration where it is
regular):

* ``s`` (shoulder): 0 when the wrist point (the wrist centre, or where axes 5
  and 6 meet) is on the same side of axis 1 as at q = 0, measured along the
  link-1 direction ``omega1 x omega2``; 1 when the arm reaches over behind
  axis 1.
* ``e`` (elbow): 0 when ``sin(q3 - q3_stretched) > 0``, where
  ``q3_stretched`` (:attr:`AnalyticIK.q3_stretched`) is the joint-3 angle of
  the stretched arm (the wrist point farthest from axis 2); 1 otherwise.
* ``w`` (wrist): 0 when ``sin(q5 - q5_singular) > 0``, where ``q5_singular``
  in [0, pi) (:attr:`AnalyticIK.q5_singular`) is the joint-5 angle of the
  wrist singularity (Table I arm: axis 6 folded onto axis 4, q5 = 0; UR: axis
  6 parallel to axis 2, q5 = 0); 1 otherwise.

Each label is the sign of a function of q that is zero exactly where the two
branches it separates meet (a singular configuration), so a continuous path
of regular configurations stays on one branch, and :meth:`AnalyticIK.branch_of`
tells which one a configuration is on.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .errors import RobotError

if TYPE_CHECKING:
    from .robot import Robot

__all__ = [
    "BRANCHES",
    "STRUCTURE_TOL",
    "AnalyticIK",
    "HawkinsIK",
    "IKBranches",
    "NearestBranch",
    "NotAnalytic",
    "PieperIK",
    "analytic_solver",
]

#: Number of branches every solver returns (2 shoulder x 2 elbow x 2 wrist).
BRANCHES = 8

#: Tolerance of the structure checks: directions [rad] (sine of the angle
#: between axes that must be parallel), and this times the reach [m] for
#: distances between axes that must meet. The closed form is exact only for the
#: exact structure, so the check is tight: a model off by more is refused.
STRUCTURE_TOL = 1e-12

_EPS = float(np.finfo(float).eps)
#: Slack on the cosine of a root (dimensionless) before a branch is declared
#: missing: rounding of a pose exactly on the workspace boundary (a stretched
#: arm) leaves the cosine a few ulps beyond 1; 1e3 eps keeps that branch (its
#: pose error is then ~1e3 eps times the reach [m]) and is far below any
#: distance a planner resolves.
_ROOT_TOL = 1e3 * _EPS
_TWO_PI = 2.0 * np.pi


class NotAnalytic(RobotError):
    """The arm's kinematic structure does not fit a closed-form IK solver.

    Attributes:
        robot: Robot name.
        solver: The solver that refused (class name).
        reason: What does not fit.
    """

    def __init__(self, robot: str, solver: str, reason: str) -> None:
        """Store the robot, the solver and the reason."""
        self.robot = robot
        self.solver = solver
        self.reason = reason
        super().__init__(f"robot {robot!r}: no closed-form IK by {solver}: {reason}")


@dataclass(frozen=True)
class IKBranches:
    """Every branch of the closed-form IK of N poses (:meth:`AnalyticIK.branches`).

    Attributes:
        q: Joint angles, shape (N, 8, 6) [rad]; each angle is wrapped into its
            joint limits by a multiple of 2 pi where one fits (otherwise into
            [-pi, pi)). Always finite; meaningless where ``exists`` is False.
        valid: The branch exists and is inside the joint limits, shape (N, 8).
        exists: The branch exists (the pose is reachable on it), joint limits
            ignored, shape (N, 8).
    """

    q: np.ndarray
    valid: np.ndarray
    exists: np.ndarray


@dataclass(frozen=True)
class NearestBranch:
    """The branch nearest a seed for each of N poses (:meth:`AnalyticIK.nearest`).

    Attributes:
        q: Joint angles, shape (N, 6) [rad], each wrapped into its limits by a
            multiple of 2 pi to lie nearest the seed; the seed (clipped into the
            limits) where ``valid`` is False.
        branch: Branch index 0..7 (see :mod:`robots.analytic_ik`), -1 where no
            branch is valid, shape (N,).
        valid: Some branch is valid, shape (N,).
        distance: Euclidean joint-space distance from the seed [rad], inf where
            ``valid`` is False, shape (N,).
    """

    q: np.ndarray
    branch: np.ndarray
    valid: np.ndarray
    distance: np.ndarray


# -- vector kernels (a fixed model axis, batched vectors) ---------------------------------
@dataclass(frozen=True)
class _Axis:
    """A fixed unit direction with the matrices the kernels need.

    Attributes:
        w: The unit vector, shape (3,).
        kt: Transposed cross-product matrix: ``v @ kt = w x v``.
        proj: Projector onto the plane perpendicular to ``w``: ``v @ proj``.
    """

    w: np.ndarray
    kt: np.ndarray
    proj: np.ndarray

    @classmethod
    def of(cls, w: np.ndarray) -> _Axis:
        """The axis along unit ``w``."""
        k = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
        return cls(np.array(w, dtype=float), k.T.copy(), np.eye(3) - np.outer(w, w))


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products over the last axis (broadcasting)."""
    return np.vecdot(a, b)


def _rotate(ax: _Axis, theta: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) about the axis by ``theta`` (...) [rad] (Rodrigues)."""
    theta = np.asarray(theta)[..., None]
    kv = v @ ax.kt
    return v + np.sin(theta) * kv + (1.0 - np.cos(theta)) * (kv @ ax.kt)


def _rotate_point(ax: _Axis, p: np.ndarray, theta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``exp(xi theta) x``: rotate points ``x`` about the line through ``p`` along the axis."""
    return _rotate(ax, theta, x - p) + p


def _angle_about(ax: _Axis, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Subproblem 1: the angle [rad] about the axis that turns ``u`` onto ``v``.

    Only the components perpendicular to the axis count; if either is zero the
    angle is arbitrary and 0 is returned (atan2(0, 0)). The perpendicular parts
    are formed before the dot product (not ``u . v - (u . w)(v . w)``), so that
    vectors nearly along the axis keep their precision.
    """
    up = u @ ax.proj
    vp = v @ ax.proj
    return np.arctan2(_dot(up @ ax.kt, vp), _dot(up, vp))


def _root(x: np.ndarray, y2: np.ndarray, r2: float | np.ndarray,
          slack2: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The angle in [0, pi] [rad] whose cosine is x / r, from x and y2 = r^2 - x^2.

    ``atan2(sqrt(y2), x)`` rather than ``acos(x / r)``: callers pass y2 in a
    form without cancellation where the problem allows it (|a x b|^2 instead
    of 1 - (a . b)^2), so an angle near 0 or pi keeps full precision.

    Args:
        x: Cosine times r.
        y2: r^2 - x^2, computed by the caller.
        r2: r^2 (for the slack).
        slack2: Absolute slack on y2, on top of ``2 _ROOT_TOL r2``.

    Returns:
        The angle and whether it exists (y2 >= -slack).
    """
    ok = y2 >= -(2.0 * _ROOT_TOL * r2 + slack2)
    return np.arctan2(np.sqrt(np.maximum(y2, 0.0)), x), ok


def _sides(branch: int | None) -> tuple[slice, slice, slice]:
    """Per branching step (shoulder, elbow, wrist), the sides kept: both, or ``branch``'s.

    Branch ``k = 4 s + 2 e + w`` (see the module docstring).
    """
    if branch is None:
        return (slice(None),) * 3
    k = int(branch)
    return tuple(slice(b, b + 1) for b in (k >> 2, (k >> 1) & 1, k & 1))


def _wrap(x: np.ndarray) -> np.ndarray:
    """Angles into [-pi, pi) [rad]."""
    return np.remainder(x + np.pi, _TWO_PI) - np.pi


# -- geometry of the model at q = 0 -------------------------------------------------------
@dataclass(frozen=True)
class _Screws:
    """Joint axes of a serial 6R model at q = 0, in the model's root frame.

    Attributes:
        w: Unit axis directions, shape (6, 3).
        axes: The same directions as kernels' axes.
        p: A point on each axis (the joint origin), shape (6, 3) [m].
        m: End-effector pose at q = 0, 4 x 4.
        reach: Sum of the distances along the chain [m] (joint origins, then
            the end effector): no point of the arm is farther from joint 1's
            origin.
    """

    w: np.ndarray
    p: np.ndarray
    m: np.ndarray
    reach: float
    axes: tuple[_Axis, ...]


def _screws(robot: Robot, solver: str) -> _Screws:
    """Read the screw axes of ``robot`` at q = 0; refuse what is not a serial 6R chain."""
    model = robot.model
    name = robot.name

    def refuse(reason: str) -> NotAnalytic:
        return NotAnalytic(name, solver, reason)

    if model.nq != 6 or model.njoints != 7:
        raise refuse(f"needs 6 revolute joints, the model has nq = {model.nq}")
    if list(model.parents)[1:] != [0, 1, 2, 3, 4, 5]:
        raise refuse("the joints are not one serial chain")
    if robot.ee_joint != 6:
        raise refuse("the end effector is not carried by the last joint")
    for j in range(1, 7):
        if model.joints[j].idx_q != j - 1 or model.joints[j].nq != 1:
            raise refuse(f"joint {model.names[j]!r} is not one configuration variable")
        if not robot.chain.revolute[j]:
            raise refuse(f"joint {model.names[j]!r} is not revolute")
    data = model.createData()
    pin.forwardKinematics(model, data, np.zeros(6))
    w = np.stack([data.oMi[j].rotation @ robot.chain.axes[j] for j in range(1, 7)])
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    p = np.stack([np.array(data.oMi[j].translation) for j in range(1, 7)])
    m = data.oMi[6].homogeneous @ np.asarray(robot.ee_placement)
    reach = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
                  + np.linalg.norm(m[:3, 3] - p[5]))
    if reach <= 0.0:
        raise refuse("all joint axes and the end effector are at one point")
    return _Screws(w, p, m, reach, tuple(_Axis.of(v) for v in w))


def _parallel(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.linalg.norm(np.cross(a, b)) <= STRUCTURE_TOL)


def _meet(w1: np.ndarray, p1: np.ndarray, w2: np.ndarray, p2: np.ndarray,
          tol: float) -> np.ndarray | None:
    """The point where two non-parallel lines meet (within ``tol`` [m]), or None."""
    n = np.cross(w1, w2)
    nn = float(n @ n)
    if nn <= STRUCTURE_TOL**2:
        return None
    d = p2 - p1
    if abs(d @ n) / np.sqrt(nn) > tol:
        return None
    t1 = np.cross(d, w2) @ n / nn
    t2 = np.cross(d, w1) @ n / nn
    return 0.5 * ((p1 + t1 * w1) + (p2 + t2 * w2))


def _off_line(w: np.ndarray, p: np.ndarray, x: np.ndarray) -> float:
    """Distance of point ``x`` from the line through ``p`` along unit ``w`` [m]."""
    return float(np.linalg.norm(np.cross(w, x - p)))


class AnalyticIK(ABC):
    """Closed-form IK of one arm at its base: up to 8 solutions per pose, batched.

    Use :func:`analytic_solver`, or a subclass directly (which raises
    :class:`NotAnalytic` for an arm it does not fit). Poses are 4 x 4 world
    poses of the robot's end-effector frame (:attr:`robots.Robot.ee_frame`),
    the same target as :meth:`robots.Robot.ik`; the robot's base pose (as it
    was when the solver was made) is taken into account. Branch indices are
    described in :mod:`robots.analytic_ik`.

    Args:
        robot: The arm (its model, base, end-effector frame and limits).

    Attributes:
        name: Robot name.
        lower: Lower joint limits [rad].
        upper: Upper joint limits [rad].
        q3_stretched: Joint-3 angle of the stretched arm [rad] (elbow bit).
        q5_singular: Joint-5 angle of the wrist singularity in [0, pi) [rad]
            (wrist bit).

    Raises:
        NotAnalytic: The arm does not have the structure this solver needs.
    """

    #: Joints (0-based) moved between joint 1 and the wrist point (its
    #: position relative to link 1 depends on these only).
    _ARM_JOINTS: tuple[int, ...] = ()

    def __init__(self, robot: Robot) -> None:
        """Read the geometry of ``robot`` and check its structure."""
        kind = type(self).__name__
        self.name = robot.name
        self._g = _screws(robot, kind)
        base = np.asarray(robot.base, dtype=float)
        self._base_rt = base[:3, :3].T.copy()
        self._base_p = base[:3, 3].copy()
        self.lower = np.asarray(robot.lower, dtype=float).copy()
        self.upper = np.asarray(robot.upper, dtype=float).copy()
        w, p = self._g.w, self._g.p
        if _parallel(w[0], w[1]):
            raise NotAnalytic(self.name, kind, "axes 1 and 2 are parallel")
        self._wrist = self._wrist_point()  # raises NotAnalytic
        m = self._g.m
        self._wrist_ee = m[:3, :3].T @ (self._wrist - m[:3, 3])  # in the end-effector frame
        # shoulder: sigma makes q = 0 lie on branch s = 0
        self._n12 = np.cross(w[0], w[1])
        self._fwd = self._n12 / np.linalg.norm(self._n12)
        side = float(self._fwd @ (self._wrist - p[0]))
        self._sigma_s = -1.0 if side < 0.0 else 1.0
        self._w12 = float(w[0] @ w[1])
        self._k1 = float(w[1] @ (self._wrist - p[1]))
        self._c1 = float(w[1] @ (p[0] - p[1]))
        # elbow: the point carried by link 3 whose distance from axis 2 sets q3
        self._elbow_point = self._planar_point()
        u = self._elbow_point - p[2]
        v = p[1] - p[2]
        u -= w[1] * (u @ w[1])
        v -= w[1] * (v @ w[1])
        self._nu2, self._nv2 = float(u @ u), float(v @ v)
        tol = STRUCTURE_TOL * self._g.reach
        if np.sqrt(self._nu2) <= tol or np.sqrt(self._nv2) <= tol:
            raise NotAnalytic(self.name, kind, "axis 3 is axis 2, or passes through the point "
                              "whose distance from axis 2 it sets (no elbow)")
        self._theta0 = float(_angle_about(self._g.axes[2], u, v))  # q3 of the folded arm
        #: Joint-3 angle of the stretched arm (wrist point farthest from axis 2) [rad].
        self.q3_stretched = float(_wrap(np.array(self._theta0 + np.pi)))
        #: Joint-5 angle of the wrist singularity, in [0, pi) [rad].
        self.q5_singular = 0.0
        self._setup_wrist()  # sets q5_singular; raises NotAnalytic

    # -- structure (subclasses) -----------------------------------------------------------
    @abstractmethod
    def _wrist_point(self) -> np.ndarray:
        """The wrist point at q = 0 [m], after checking the structure."""

    @abstractmethod
    def _planar_point(self) -> np.ndarray:
        """The point of link 3 (or 4) whose distance from axis 2 gives q3, at q = 0 [m]."""

    @abstractmethod
    def _setup_wrist(self) -> None:
        """Constants of the wrist steps; sets :attr:`q5_singular`."""

    @abstractmethod
    def _solve_root(self, rt: np.ndarray, pt: np.ndarray,
                    branch: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """All branches for rotations (N, 3, 3) and positions (N, 3) [m] in the root frame.

        With ``branch``, only that one: each branching step keeps its side
        (the same operations on fewer elements).

        Returns:
            Angles (N, 2, 2, 2, 6) in [-pi, pi) [rad], axes (shoulder, elbow,
            wrist, joint), and existence (N, 2, 2, 2); (N, 1, 1, 1, ...) with
            ``branch``.
        """

    # -- public ---------------------------------------------------------------------------
    @property
    def reach(self) -> float:
        """Sum of the distances along the chain [m]: the arm's scale for tolerances."""
        return self._g.reach

    @property
    def nq(self) -> int:
        """Number of joints (6)."""
        return 6

    def branches(self, poses: np.ndarray) -> IKBranches:
        """Every branch for a batch of end-effector poses.

        Args:
            poses: Target world poses of the end-effector frame, shape (N, 4, 4)
                (or one 4 x 4); rotations must be proper rotation matrices.

        Returns:
            Angles (N, 8, 6) [rad], validity and existence (N, 8).

        Raises:
            RobotError: ``poses`` is not (N, 4, 4) or not finite.
        """
        rt, pt = self._root_targets(poses)
        q, exists = self._solve_root(rt, pt)
        n = rt.shape[0]
        q = q.reshape(n, BRANCHES, 6)
        exists = exists.reshape(n, BRANCHES)
        q, inside = self._into_limits(q)
        return IKBranches(q, exists & inside, exists)

    def _root_targets(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Checked poses as rotations (N, 3, 3) and positions (N, 3) [m] in the root frame."""
        t = np.asarray(poses, dtype=float)
        if t.shape == (4, 4):
            t = t[None]
        if t.ndim != 3 or t.shape[1:] != (4, 4):
            raise RobotError(f"robot {self.name!r}: poses must be (N, 4, 4), got {t.shape}")
        if not np.all(np.isfinite(t)):
            raise RobotError(f"robot {self.name!r}: poses must be finite")
        return self._base_rt @ t[:, :3, :3], (t[:, :3, 3] - self._base_p) @ self._base_rt.T

    def solve(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every branch for a batch of end-effector poses.

        Args:
            poses: Target world poses of the end-effector frame, shape (N, 4, 4).

        Returns:
            ``(q, valid)``: angles (N, 8, 6) [rad] (branch ``k = 4 s + 2 e + w``,
            see :mod:`robots.analytic_ik`), and (N, 8) True where the branch
            exists and lies inside the joint limits.
        """
        res = self.branches(poses)
        return res.q, res.valid

    def nearest(self, poses: np.ndarray, seed: np.ndarray, *,
                among: str = "valid") -> NearestBranch:
        """For each pose, the valid branch nearest a seed configuration.

        Every angle is first moved by multiples of 2 pi to the value inside its
        limits nearest the seed's, then the branch with the smallest Euclidean
        joint distance to the seed is taken (the lowest index on a tie).

        Args:
            poses: Target world poses, shape (N, 4, 4).
            seed: Seed configurations, shape (N, 6) or (6,) [rad].
            among: ``"valid"``: the nearest branch inside the joint limits;
                ``"existing"``: the nearest branch that exists, inside the
                limits or not (what a local solver started at the seed finds:
                it stops on a limit rather than jump to another branch);
                ``valid`` then says whether that branch is inside.

        Returns:
            The nearest branch per pose (``branch`` -1 where none qualifies).
        """
        if among not in ("valid", "existing"):
            raise RobotError(f"among must be 'valid' or 'existing', got {among!r}")
        res = self.branches(poses)
        n = res.q.shape[0]
        s = np.broadcast_to(np.asarray(seed, dtype=float), (n, 6))
        q = self._near_seed(res.q, s[:, None, :])
        pool = res.valid if among == "valid" else res.exists
        dist = np.where(pool, np.linalg.norm(q - s[:, None, :], axis=2), np.inf)
        k = np.argmin(dist, axis=1)
        rows = np.arange(n)
        found = pool[rows, k]
        ok = res.valid[rows, k] & found
        out_q = np.where(ok[:, None], q[rows, k], np.clip(s, self.lower, self.upper))
        return NearestBranch(out_q, np.where(found, k, -1), ok, dist[rows, k])

    def on_branch(self, poses: np.ndarray, branch: int,
                  seed: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For each pose, the solution on one fixed branch.

        Each angle takes the multiple-of-2-pi copy inside its limits nearest
        the seed's value (where one exists).

        Args:
            poses: Target world poses, shape (N, 4, 4).
            branch: Branch index 0..7 (see :mod:`robots.analytic_ik`).
            seed: One configuration (nq,) [rad] whose copies are preferred.

        Returns:
            ``(q, exists, valid)``: angles (N, 6) [rad]; whether the branch exists
            at each pose; whether it also lies inside the joint limits.

        Raises:
            RobotError: A branch index out of range.
        """
        if not 0 <= int(branch) < BRANCHES:
            raise RobotError(f"branch must be 0..{BRANCHES - 1}, got {branch}")
        rt, pt = self._root_targets(poses)
        q, exists = self._solve_root(rt, pt, int(branch))  # that branch alone
        n = rt.shape[0]
        q, inside = self._into_limits(q.reshape(n, 1, 6))
        q, exists = q[:, 0], exists.reshape(n).copy()
        s = np.broadcast_to(np.asarray(seed, dtype=float), q.shape)
        q = self._near_seed(q, s)
        return q, exists, exists & inside[:, 0]

    def branch_of(self, q: np.ndarray) -> np.ndarray:
        """The branch index 0..7 that configurations lie on.

        Computed from q alone (the three signs described in
        :mod:`robots.analytic_ik`); at a singular configuration, where two
        branches meet, the label is arbitrary.

        Args:
            q: Configurations, shape (N, 6) or (6,) [rad].

        Returns:
            Branch indices, shape (N,) (one integer for one configuration).
        """
        q = np.asarray(q, dtype=float)
        qq = np.atleast_2d(q)
        ax, p = self._g.axes, self._g.p
        x = np.broadcast_to(self._wrist, qq.shape[:-1] + (3,))
        for j in reversed(self._ARM_JOINTS):
            x = _rotate_point(ax[j], p[j], qq[:, j], x)
        shoulder = self._sigma_s * _dot(self._fwd, x - p[0]) <= 0.0
        elbow = np.sin(qq[:, 2] - self.q3_stretched) <= 0.0
        wrist = np.sin(qq[:, 4] - self.q5_singular) <= 0.0
        k = 4 * shoulder.astype(int) + 2 * elbow.astype(int) + wrist.astype(int)
        return k[0] if q.ndim == 1 else k

    # -- steps shared by both solvers -----------------------------------------------------
    def _shoulder(self, c_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """theta1 of both shoulder branches from the wrist point (N, 3) [m] in the root frame.

        The wrist point's coordinate along axis 2 does not depend on q2.. (the
        axes after joint 1 that move it are parallel to axis 2), so
        ``f(q1) = omega2 . (exp(-xi1 q1) c_t - p2)`` must equal its value at
        q = 0, ``a cos q1 + b sin q1 + c``: two roots ``phase -+ acos(.)``.
        The root with ``f'(q1) = (omega1 x omega2) . (c' - p1) > 0`` has the
        wrist point in front of axis 1 (c' is the wrist point with q1 undone).

        Returns:
            Angles (N, 2) [rad] (shoulder branch on the last axis) and existence.
        """
        w, p = self._g.w, self._g.p
        v = c_t - p[0]
        a1v = v @ w[0]
        a = v @ w[1] - a1v * self._w12
        b = v @ self._n12
        c = a1v * self._w12 + self._c1
        x = self._k1 - c
        r2 = a * a + b * b
        root, ok = _root(x, r2 - x * x, r2, (_ROOT_TOL * self._g.reach) ** 2)
        phase = np.arctan2(b, a)
        # f' = -r sin(q1 - phase): q1 = phase - m root has f' = m r sin(root) >= 0
        m = np.array([self._sigma_s, -self._sigma_s])
        q1 = phase[:, None] - m * root[:, None]
        return q1, np.repeat(ok[:, None], 2, axis=1)

    def _elbow(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """theta3 (both elbow branches) and theta2 that bring the planar point to ``target``.

        Subproblem 3 (distance from axis 2) gives q3, subproblem 1 about axis
        2 then q2.

        Args:
            target: Where the planar point must go with q1 undone, (..., 1, 3) [m].

        Returns:
            q2 and q3 of shape (..., 2) [rad] (elbow branch on the last axis),
            and existence (..., 1).
        """
        ax, p = self._g.axes, self._g.p
        d = target - p[1]
        dp = d @ ax[1].proj
        delta2 = _dot(dp, dp)
        x = self._nu2 + self._nv2 - delta2
        r2 = 4.0 * self._nu2 * self._nv2
        root, ok = _root(x, r2 - x * x, r2)
        # q3 = theta0 + m root: sin(q3 - stretched) = -m sin(root); e = 0 takes m = -1
        q3 = self._theta0 + np.concatenate([-root, root], axis=-1)
        x = _rotate_point(ax[2], p[2], q3, self._elbow_point)
        q2 = _angle_about(ax[1], x - p[1], d)
        return q2, q3, ok

    # -- joint limits ---------------------------------------------------------------------
    def _into_limits(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Move angles by multiples of 2 pi into the limits where possible.

        Angles already inside stay; one below the lower limit goes up by the
        fewest turns, one above the upper goes down by the fewest turns.

        Returns:
            The angles and (N, 8) True where all six are inside.
        """
        lo, hi = self.lower, self.upper
        up = _TWO_PI * np.ceil((lo - q) / _TWO_PI)
        down = -_TWO_PI * np.ceil((q - hi) / _TWO_PI)
        q = q + np.where(q < lo, up, np.where(q > hi, down, 0.0))
        inside = np.all((q >= lo) & (q <= hi), axis=-1)
        return q, inside

    def _near_seed(self, q: np.ndarray, seed: np.ndarray) -> np.ndarray:
        """Angles moved by multiples of 2 pi to the value inside the limits nearest ``seed``."""
        lo, hi = self.lower, self.upper
        r = q + _TWO_PI * np.round((seed - q) / _TWO_PI)
        r = np.where(r > hi, r - _TWO_PI, np.where(r < lo, r + _TWO_PI, r))
        return np.where((r >= lo) & (r <= hi), r, q)

    def __repr__(self) -> str:
        """Solver class and robot."""
        return f"{type(self).__name__}({self.name!r})"


class PieperIK(AnalyticIK):
    """Pieper's solution: spherical wrist (axes 4, 5, 6 meet) after parallel axes 2, 3.

    The wrist centre c depends on q1..q3 only. theta1 makes its coordinate
    along axis 2 right (two roots, shoulder branches); subproblem 3 gives
    theta3 (elbow branches), subproblem 1 theta2. The remaining rotation
    ``exp(w4 q4) exp(w5 q5) exp(w6 q6) = R`` is subproblem 2 for the direction
    of axis 6 (two roots, the wrist branches: theta4, theta5), then subproblem
    1 gives theta6. At the wrist singularity (axis 6 on axis 4) theta4 is set
    to 0 and theta6 takes the whole turn.
    """

    _ARM_JOINTS = (1, 2)

    def _wrist_point(self) -> np.ndarray:
        kind = type(self).__name__
        w, p = self._g.w, self._g.p
        tol = STRUCTURE_TOL * self._g.reach
        if not _parallel(w[1], w[2]):
            raise NotAnalytic(self.name, kind, "axes 2 and 3 are not parallel")
        c = _meet(w[3], p[3], w[4], p[4], tol)
        if c is None or _off_line(w[5], p[5], c) > tol:
            raise NotAnalytic(self.name, kind, "axes 4, 5 and 6 do not meet in one point "
                              "(no spherical wrist)")
        if _parallel(w[4], w[5]):
            raise NotAnalytic(self.name, kind, "axes 5 and 6 are parallel")
        return c

    def _planar_point(self) -> np.ndarray:
        return self._wrist

    def _setup_wrist(self) -> None:
        w = self._g.w
        w4, w5, w6 = w[3], w[4], w[5]
        self._c45 = float(w4 @ w5)
        self._n45 = np.cross(w4, w5)
        self._w56 = float(w5 @ w6)
        m_r = self._g.m[:3, :3]
        self._w6_ee = m_r.T @ w6  # axis 6 in the end-effector frame
        x6 = np.cross(w6, w5)  # a direction perpendicular to axis 6
        self._x6 = x6 / np.linalg.norm(x6)
        self._x6_ee = m_r.T @ self._x6
        # gamma |w4 x w5|^2 = (w4 x w5) . exp(w5 q5) w6 = pc cos q5 + qc sin q5
        pc = float(self._n45 @ (w6 - w5 * self._w56))
        qc = float(self._n45 @ np.cross(w5, w6))
        psi = -float(np.arctan2(pc, qc))  # gamma ~ sin(q5 - psi)
        turns = np.floor(psi / np.pi)
        self.q5_singular = float(psi - turns * np.pi)
        self._sigma_w = 1.0 if int(turns) % 2 == 0 else -1.0

    def _solve_root(self, rt: np.ndarray, pt: np.ndarray,
                    branch: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        w, p, ax = self._g.w, self._g.p, self._g.axes
        side = _sides(branch)
        c_t = rt @ self._wrist_ee + pt
        q1, ok1 = self._shoulder(c_t)  # (N, 2)
        q1, ok1 = q1[:, side[0]], ok1[:, side[0]]
        cp = _rotate_point(ax[0], p[0], -q1, c_t[:, None, :])  # (N, 2, 3)
        q2, q3, ok3 = self._elbow(cp[:, :, None, :])  # (N, 2, 2), ok (N, 2, 1)
        q2, q3 = q2[..., side[1]], q3[..., side[1]]
        # axis 6 and a direction across it, with joints 1-3 undone: (N, 2, 2, 2, 3)
        vec = np.stack([rt @ self._w6_ee, rt @ self._x6_ee], axis=1)[:, None, None]
        vec = _rotate(ax[0], -q1[:, :, None, None], vec)
        vec = _rotate(ax[1], -q2[..., None], vec)
        vec = _rotate(ax[2], -q3[..., None], vec)
        d, xg = vec[..., 0, :], vec[..., 1, :]  # (N, 2, 2, 3)
        # subproblem 2: exp(w4 q4) exp(w5 q5) w6 = d, z = exp(w5 q5) w6
        w4, w5, w6 = w[3], w[4], w[5]
        c = self._c45
        b = self._w56
        d4 = _dot(d, w4)
        alpha = (d4 - c * b) / (1.0 - c * c)
        beta = (b - c * d4) / (1.0 - c * c)
        # gamma^2 (1 - c^2)^2 = 1 - c^2 - d4^2 - b^2 + 2 c b d4, with 1 - d4^2 = |w4 x d|^2
        # (d is a unit vector): no cancellation as axis 6 folds onto axis 4
        w4xd = d @ ax[3].kt
        g2 = _dot(w4xd, w4xd) - c * c - b * b + 2.0 * c * b * d4
        okw = g2 >= -2.0 * _ROOT_TOL
        g = np.sqrt(np.maximum(g2, 0.0)) / (1.0 - c * c)
        gam = np.stack([self._sigma_w * g, -self._sigma_w * g], axis=-1)  # (N, 2, 2, 2)
        gam = gam[..., side[2]]
        z = (alpha[..., None, None] * w4 + beta[..., None, None] * w5
             + gam[..., None] * self._n45)
        q5 = _angle_about(ax[4], w6, z)
        q4 = _angle_about(ax[3], z, d[..., None, :])
        y = _rotate(ax[4], -q5, _rotate(ax[3], -q4, xg[..., None, :]))
        q6 = _angle_about(ax[5], self._x6, y)
        q = np.empty(q4.shape + (6,))
        q[..., 0] = q1[:, :, None, None]
        q[..., 1] = q2[..., None]
        q[..., 2] = q3[..., None]
        q[..., 3], q[..., 4], q[..., 5] = q4, q5, q6
        exists = ok1[:, :, None, None] & ok3[..., None] & okw[..., None]
        return _wrap(q), np.broadcast_to(exists, q4.shape)


class HawkinsIK(AnalyticIK):
    """Hawkins' solution for UR-type arms: axes 2, 3, 4 parallel, axes 5 and 6 meet.

    The point W where axes 5 and 6 meet depends on q1..q4 only, and its
    coordinate along axis 2 fixes theta1 (two roots, shoulder branches). The
    direction of axis 6 along axis 2 depends on theta5 only (two roots, wrist
    branches); the orientation then gives theta6 and the sum of the three
    parallel joints. A point on axis 4 gives theta3 by subproblem 3 (elbow
    branches) and theta2 by subproblem 1; theta4 is what remains of the sum.
    At the wrist singularity (axis 6 parallel to axis 2) theta6 is set to 0.
    """

    _ARM_JOINTS = (1, 2, 3)

    def _wrist_point(self) -> np.ndarray:
        kind = type(self).__name__
        w, p = self._g.w, self._g.p
        tol = STRUCTURE_TOL * self._g.reach
        if not (_parallel(w[1], w[2]) and _parallel(w[1], w[3])):
            raise NotAnalytic(self.name, kind, "axes 2, 3 and 4 are not parallel")
        c = _meet(w[4], p[4], w[5], p[5], tol)
        if c is None:
            raise NotAnalytic(self.name, kind, "axes 5 and 6 do not meet")
        return c

    def _planar_point(self) -> np.ndarray:
        return self._g.p[3]

    def _setup_wrist(self) -> None:
        kind = type(self).__name__
        w = self._g.w
        w2, w5, w6 = w[1], w[4], w[5]
        self._sig3 = float(np.sign(w[2] @ w2))
        self._sig4 = float(np.sign(w[3] @ w2))
        m_r = self._g.m[:3, :3]
        self._w6_ee = m_r.T @ w6
        # f(q5) = w2 . exp(w5 q5) w6 = a cos q5 + b sin q5 + c
        w56 = float(w5 @ w6)
        a = float(w2 @ w6) - w56 * float(w2 @ w5)
        b = float(w2 @ np.cross(w5, w6))
        self._c5 = w56 * float(w2 @ w5)
        self._phase5 = float(np.arctan2(b, a))
        self._amp2 = a * a + b * b
        # amp^2 - (t - c)^2 = |w2 x t6|^2 + k5 + 2 c t for a unit axis t6 with t = w2 . t6;
        # k5 = amp^2 - 1 - c^2 is 0 when axis 5 is perpendicular to axes 2 and 6 (the UR)
        k5 = self._amp2 - 1.0 - self._c5**2
        self._k5 = 0.0 if abs(k5) <= _ROOT_TOL else k5
        if self._amp2 <= 1e-12:
            raise NotAnalytic(self.name, kind, "axis 6 keeps its angle to axis 2 for every "
                              "theta5 (axis 5 or 6 parallel to axis 2)")
        turns = np.floor(self._phase5 / np.pi)
        self.q5_singular = float(self._phase5 - turns * np.pi)
        # sin(q5 - q5_singular) = (-1)^turns sin(q5 - phase5)
        self._sigma_w = 1.0 if int(turns) % 2 == 0 else -1.0
        x2 = np.cross(w2, w5)
        if np.linalg.norm(x2) <= 1e-6:
            x2 = np.cross(w2, np.eye(3)[int(np.argmin(np.abs(w2)))])
        self._x2 = x2 / np.linalg.norm(x2)  # a direction perpendicular to axis 2
        m = self._g.m
        self._m_inv_r = m[:3, :3].T
        self._m_inv_p = -m[:3, :3].T @ m[:3, 3]

    def _solve_root(self, rt: np.ndarray, pt: np.ndarray,
                    branch: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        w, p, ax = self._g.w, self._g.p, self._g.axes
        side = _sides(branch)
        w_t = rt @ self._wrist_ee + pt
        q1, ok1 = self._shoulder(w_t)  # (N, 2)
        q1, ok1 = q1[:, side[0]], ok1[:, side[0]]
        q1b = q1[:, :, None, None]  # (N, 2, 1, 1): axes (shoulder, elbow, wrist)
        # theta5: w2 . exp(-w1 q1) (axis 6 in the target) = f(q5)
        a6 = _rotate(ax[0], -q1, (rt @ self._w6_ee)[:, None, :])  # (N, 2, 3)
        t5 = a6 @ w[1]
        w2xa6 = a6 @ ax[1].kt
        s2 = _dot(w2xa6, w2xa6) + self._k5 + 2.0 * self._c5 * t5
        root, ok5 = _root(t5 - self._c5, s2, self._amp2)
        m = np.array([self._sigma_w, -self._sigma_w])[side[2]]
        q5 = (self._phase5 + m * root[..., None])[:, :, None, :]  # (N, 2, 1, 2)
        # theta6: exp(-w6 q6) exp(-w5 q5) w2 = Re^T exp(w1 q1) w2, Re = Rt M_R^T
        u = _rotate(ax[0], q1, w[1])  # (N, 2, 3)
        u = np.einsum("nji,nsj->nsi", rt, u) @ self._m_inv_r  # M_R Rt^T u
        r5w2 = _rotate(ax[4], -q5, w[1])  # (N, 2, 1, 2, 3)
        q6 = _angle_about(ax[5], u[:, :, None, None, :], r5w2)
        # q2 + s3 q3 + s4 q4 about axis 2: exp(-w1 q1) Re exp(-w6 q6) exp(-w5 q5) x2
        y = _rotate(ax[5], -q6, _rotate(ax[4], -q5, self._x2))
        y = np.einsum("nij,n...j->n...i", rt, y @ self._m_inv_r.T)  # Rt M_R^T y
        y = _rotate(ax[0], -q1b, y)
        q234 = _angle_about(ax[1], self._x2, y)
        # where axis 4's point must go: exp(-xi1 q1) T M^-1 exp(-xi6 q6) exp(-xi5 q5) p4
        x = _rotate_point(ax[4], p[4], -q5, p[3])
        x = _rotate_point(ax[5], p[5], -q6, x)
        x = x @ self._m_inv_r.T + self._m_inv_p
        x = np.einsum("nij,n...j->n...i", rt, x) + pt[:, None, None, None, :]
        x = _rotate_point(ax[0], p[0], -q1b, x)  # (N, 2, 1, 2, 3)
        q2, q3, ok3 = self._elbow(np.swapaxes(x, 2, 3))  # (N, 2, 2, 2): last axis elbow
        q2, q3, ok3 = (np.swapaxes(v, 2, 3) for v in (q2, q3, ok3))
        q2, q3 = q2[:, :, side[1]], q3[:, :, side[1]]
        q4 = self._sig4 * (q234 - q2 - self._sig3 * q3)
        q = np.empty(q4.shape + (6,))
        q[..., 0] = q1b
        q[..., 1], q[..., 2], q[..., 3] = q2, q3, q4
        q[..., 4] = q5
        q[..., 5] = q6
        exists = ok1[:, :, None, None] & ok5[:, :, None, None] & ok3
        return _wrap(q), np.broadcast_to(exists, q4.shape)


def analytic_solver(robot: Robot) -> AnalyticIK | None:
    """A closed-form IK solver for ``robot``, or None if its structure has none here.

    Tries :class:`PieperIK` (spherical wrist), then :class:`HawkinsIK` (UR type).
    None means: use the damped-least-squares IK (:meth:`robots.Robot.ik`,
    :meth:`robots.chain.Chain.ik`).
    """
    for kind in (PieperIK, HawkinsIK):
        try:
            return kind(robot)
        except NotAnalytic:
            continue
    return None
