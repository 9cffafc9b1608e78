"""Vectorised kinematics of a Pinocchio model: many configurations at once.

Pinocchio computes one configuration per call; the Cspace construction needs
forward kinematics, Jacobians and IK at tens of thousands of grid nodes, where
the Python call overhead per configuration would dominate. :class:`Chain`
copies a model's joint placements and axes into numpy arrays once and then
evaluates ``N`` configurations per call with batched matrix products. It is
cross-checked against Pinocchio in ``tests/test_kinematics.py``.

Only revolute (axis-aligned or unaligned) and prismatic joints are supported;
fixed joints are already folded into the joint placements by Pinocchio.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .errors import RobotError, UnsupportedJoint

__all__ = ["SUPPORTED_JOINTS", "BatchIK", "Chain"]

_REVOLUTE = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0), "JointModelRZ": (0, 0, 1)}
_PRISMATIC = {"JointModelPX": (1, 0, 0), "JointModelPY": (0, 1, 0), "JointModelPZ": (0, 0, 1)}

#: Pinocchio joint models the kinematics handle (fixed-axis and unaligned revolute and
#: prismatic joints); any other movable joint before the end effector is refused.
SUPPORTED_JOINTS = frozenset(
    {*_REVOLUTE, *_PRISMATIC, "JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"}
)


@dataclass(frozen=True)
class BatchIK:
    """Result of :meth:`Chain.ik`.

    Attributes:
        q: Joint configurations, shape (N, nq) [rad or m].
        success: Converged inside the joint limits, shape (N,).
        position_error: Remaining position error, shape (N,) [m].
        rotation_error: Remaining rotation error (0 if position only), shape (N,) [rad].
        iterations: Iterations used (max over the batch).
    """

    q: np.ndarray
    success: np.ndarray
    position_error: np.ndarray
    rotation_error: np.ndarray
    iterations: int


def _log3_batch(r: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices, shape (N, 3, 3) -> (N, 3) [rad]."""
    cos = np.clip((np.trace(r, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    vee = np.stack(
        [r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1
    )
    sin = np.sin(angle)
    small = sin < 1e-7
    scale = np.where(small, 0.5, angle / (2.0 * np.where(small, 1.0, sin)))
    out = vee * scale[:, None]
    near_pi = small & (cos < 0)
    if np.any(near_pi):  # angle ~ pi: axis from the diagonal
        for i in np.flatnonzero(near_pi):
            out[i] = pin.log3(r[i])
    return out


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (faster than np.cross for 3-vectors)."""
    out = np.empty_like(u)
    out[:, 0] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    out[:, 1] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    out[:, 2] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return out


def _matvec(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3, 3) times a fixed 3-vector, skipping zero components (faster than matmul)."""
    out = np.zeros(m.shape[:-1])
    for k in range(3):
        if v[k] != 0.0:
            out += m[..., k] * v[k]
    return out


def _matmat(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N, 3, 3) times a fixed 3 x 3 matrix, skipping its zero entries.

    Joint placements are often signed permutations (DH twists of 0, +-pi/2, pi),
    so this is a handful of scaled copies instead of a stacked matmul.
    """
    out = np.zeros(m.shape)
    for k in range(3):
        col = out[..., k]
        for j in range(3):
            c = p[j, k]
            if c == 1.0:
                col += m[..., j]
            elif c == -1.0:
                col -= m[..., j]
            elif c != 0.0:
                col += m[..., j] * c
    return out


def _compiled_ik() -> Any:
    """:mod:`robots.compiled_ik` where ``SSVPLAN_KERNELS`` allows it and numba imports, else None.

    Unset, ``auto`` or ``numba``: compiled; ``numpy``: the NumPy iteration (any
    other value is reported by the planner, which reads the same variable).

    Raises:
        RobotError: ``numba`` was asked for and numba cannot be imported.
    """
    global _COMPILED_IK
    want = os.environ.get("SSVPLAN_KERNELS", "").strip().lower()
    if want not in ("", "auto", "numba"):
        return None
    if _COMPILED_IK is None:
        try:
            from robots import compiled_ik
        except Exception as exc:  # noqa: BLE001 (numba missing or broken: NumPy instead)
            if not (isinstance(exc, ModuleNotFoundError) and exc.name == "numba"):
                warnings.warn(f"robots: compiled IK unavailable ({exc}); using NumPy",
                              RuntimeWarning, stacklevel=2)
            compiled_ik = False
        _COMPILED_IK = compiled_ik
    if not _COMPILED_IK and want == "numba":
        raise RobotError("SSVPLAN_KERNELS=numba but numba cannot be imported (pip install "
                         "numba)")
    return _COMPILED_IK or None


_COMPILED_IK: Any = None


class Chain:
    """Batched forward kinematics and Jacobians of a Pinocchio model.

    Args:
        model: A Pinocchio model with revolute/prismatic joints only.
        base: World pose of the model's root, 4 x 4 homogeneous matrix.
        name: Robot name used in error messages.
    """

    def __init__(self, model: pin.Model, base: np.ndarray, name: str = "") -> None:
        """Copy placements and axes of ``model``."""
        self.nq = model.nq
        njoints = model.njoints
        self.parents = np.array([model.parents[j] for j in range(njoints)], dtype=int)
        self.idx_q = np.array([model.joints[j].idx_q for j in range(njoints)], dtype=int)
        self.place_r = np.stack([model.jointPlacements[j].rotation for j in range(njoints)])
        self.place_p = np.stack([model.jointPlacements[j].translation for j in range(njoints)])
        self.axes = np.zeros((njoints, 3))
        self.revolute = np.zeros(njoints, dtype=bool)
        for j in range(1, njoints):
            kind = model.joints[j].shortname()
            if kind in _REVOLUTE:
                self.axes[j] = _REVOLUTE[kind]
                self.revolute[j] = True
            elif kind == "JointModelRevoluteUnaligned":
                self.axes[j] = np.asarray(model.joints[j].extract().axis).reshape(3)
                self.revolute[j] = True
            elif kind in _PRISMATIC:
                self.axes[j] = _PRISMATIC[kind]
            elif kind == "JointModelPrismaticUnaligned":
                self.axes[j] = np.asarray(model.joints[j].extract().axis).reshape(3)
            else:
                raise UnsupportedJoint(model.names[j], kind, name)
        #: For each joint, the coordinate axis (0, 1, 2) a revolute joint turns about,
        #: or -1 (any other axis, a prismatic joint, the root).
        self.aligned = np.full(njoints, -1, dtype=int)
        for j in range(1, njoints):
            hit = np.flatnonzero(self.axes[j] == 1.0)
            if self.revolute[j] and hit.size == 1 and np.count_nonzero(self.axes[j]) == 1:
                self.aligned[j] = hit[0]
        self.base_r = np.asarray(base, dtype=float)[:3, :3].copy()
        self.base_p = np.asarray(base, dtype=float)[:3, 3].copy()
        self.lower = model.lowerPositionLimit.copy()
        self.upper = model.upperPositionLimit.copy()

    def joint_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World poses of every joint frame.

        Compiled where :meth:`frame_jacobians` is (the same values bit for bit).

        Args:
            q: Configurations, shape (N, nq).

        Returns:
            Rotations (N, njoints, 3, 3) and positions (N, njoints, 3) [m];
            index 0 is the model root (the base).
        """
        fast = _compiled_ik()
        if fast is not None:
            got = fast.joint_poses(self, q)
            if got is not None:
                return got
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = q.shape[0]
        nj = len(self.parents)
        rot = np.empty((n, nj, 3, 3))
        pos = np.empty((n, nj, 3))
        rot[:, 0] = self.base_r
        pos[:, 0] = self.base_p
        for j in range(1, nj):
            par = self.parents[j]
            theta = q[:, self.idx_q[j]]
            r_par = rot[:, par]
            r_place = _matmat(r_par, self.place_r[j])
            pos_j = pos[:, par] + _matvec(r_par, self.place_p[j])
            ax = self.axes[j]
            if self.revolute[j]:
                c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
                a = self.aligned[j]
                if a >= 0:  # about a coordinate axis a: mix the other two columns u, v
                    u, v = (a + 1) % 3, (a + 2) % 3
                    out = rot[:, j]
                    cu, cv = r_place[:, :, u], r_place[:, :, v]
                    out[:, :, u] = c * cu + s * cv
                    out[:, :, v] = c * cv - s * cu
                    out[:, :, a] = r_place[:, :, a]
                else:
                    k = np.array(
                        [[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]]
                    )
                    rq = (
                        np.eye(3)[None]
                        + s[:, :, None] * k[None]
                        + (1 - c)[:, :, None] * (k @ k)[None]
                    )
                    rot[:, j] = r_place @ rq
            else:
                rot[:, j] = r_place
                pos_j = pos_j + _matvec(r_place, ax) * theta[:, None]
            pos[:, j] = pos_j
        return rot, pos

    def frame_poses(
        self, q: np.ndarray, joint: int, placement: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """World poses of a frame fixed to ``joint`` at ``placement`` (4 x 4).

        Compiled where :meth:`frame_jacobians` is (the same values bit for bit).

        Returns:
            Rotations (N, 3, 3) and positions (N, 3) [m].
        """
        fast = _compiled_ik()
        if fast is not None:
            got = fast.frame_jacobians(self, q, joint, placement)
            if got is not None:
                return got[0], got[1]
        rot, pos = self.joint_poses(q)
        return self._frame_from(rot, pos, joint, placement)

    @staticmethod
    def _frame_from(
        rot: np.ndarray, pos: np.ndarray, joint: int, placement: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        r_j = rot[:, joint]
        return (_matmat(r_j, placement[:3, :3]),
                pos[:, joint] + _matvec(r_j, placement[:3, 3]))

    def frame_jacobians(
        self, q: np.ndarray, joint: int, placement: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frame poses and 6 x nq Jacobians (world-aligned, linear rows first).

        Compiled (:func:`robots.compiled_ik.frame_jacobians`, the same values
        bit for bit) where ``SSVPLAN_KERNELS`` allows it and the chain has only
        revolute joints about coordinate axes.

        Returns:
            Rotations (N, 3, 3), positions (N, 3) [m] and Jacobians (N, 6, nq).
        """
        fast = _compiled_ik()
        if fast is not None:
            got = fast.frame_jacobians(self, q, joint, placement)
            if got is not None:
                return got
        rot, pos = self.joint_poses(q)
        r_f, p_f = self._frame_from(rot, pos, joint, placement)
        n = rot.shape[0]
        jac = np.zeros((n, 6, self.nq))
        j = joint
        while j > 0:
            axis_w = _matvec(rot[:, j], self.axes[j])
            col = self.idx_q[j]
            if self.revolute[j]:
                jac[:, :3, col] = _cross(axis_w, p_f - pos[:, j])
                jac[:, 3:, col] = axis_w
            else:
                jac[:, :3, col] = axis_w
            j = self.parents[j]
        return r_f, p_f, jac

    def ik(
        self,
        joint: int,
        placement: np.ndarray,
        target_position: np.ndarray,
        seed: np.ndarray,
        *,
        target_rotation: np.ndarray | None = None,
        tolerance: float = 1e-9,
        max_iterations: int = 100,
        damping: float = 1e-6,
        max_step: float = 0.3,
        stall_window: int = 8,
    ) -> BatchIK:
        """Damped-least-squares IK for N targets at once, inside the joint limits.

        Each iteration solves ``(J J^T + damping^2 I) y = e`` and steps ``J^T y``
        (at most ``max_step`` [rad] per joint), then clamps to the limits. A
        target whose error stays above ``tolerance`` is reported, not hidden.

        Args:
            joint: Joint carrying the end-effector frame.
            placement: End-effector frame in that joint frame (4 x 4).
            target_position: Targets, shape (N, 3) [m], world frame.
            seed: Initial configurations, shape (N, nq).
            target_rotation: Fixed orientations (N, 3, 3) or (3, 3); None for
                position only.
            tolerance: Convergence threshold on position [m] and rotation [rad].
            max_iterations: Iteration cap.
            damping: Damping factor (dimensionless on these units).
            max_step: Largest joint change per iteration [rad or m].
            stall_window: A target whose error has not halved over this many
                iterations is given up (reported as failed).

        Returns:
            The configurations and their residuals.
        """
        tp = np.atleast_2d(np.asarray(target_position, dtype=float))
        fast = _compiled_ik()
        if fast is not None:
            out = fast.solve(self, joint, placement, tp, seed, target_rotation, tolerance,
                             max_iterations, damping, max_step, stall_window)
            if out is not None:
                q, success, pos_err, rot_err, near_pi, it = out
                if near_pi.any():  # rotation errors near pi: Pinocchio's log3, in NumPy
                    rows = np.flatnonzero(near_pi)
                    sub = self._ik_numpy(joint, placement, tp[rows],
                                         np.broadcast_to(seed, (len(tp), self.nq))[rows],
                                         None if target_rotation is None else np.broadcast_to(
                                             target_rotation, (len(tp), 3, 3))[rows],
                                         tolerance, max_iterations, damping, max_step,
                                         stall_window)
                    q[rows], success[rows] = sub.q, sub.success
                    pos_err[rows], rot_err[rows] = sub.position_error, sub.rotation_error
                    it = max(it, sub.iterations)
                return BatchIK(q, success, pos_err, rot_err, it)
        return self._ik_numpy(joint, placement, tp, seed, target_rotation, tolerance,
                              max_iterations, damping, max_step, stall_window)

    def _ik_numpy(self, joint: int, placement: np.ndarray, tp: np.ndarray, seed: np.ndarray,
                  target_rotation: np.ndarray | None, tolerance: float, max_iterations: int,
                  damping: float, max_step: float, stall_window: int) -> BatchIK:
        """:meth:`ik` in NumPy (the reference of :mod:`robots.compiled_ik`)."""
        q = np.array(np.broadcast_to(seed, (tp.shape[0], self.nq)), dtype=float)
        q = np.clip(q, self.lower, self.upper)
        full = target_rotation is not None
        if full:
            tr = np.broadcast_to(target_rotation, (tp.shape[0], 3, 3))
        m = 6 if full else 3
        eye = np.eye(m) * damping**2
        active = np.ones(tp.shape[0], dtype=bool)
        pos_err = np.full(tp.shape[0], np.inf)
        rot_err = np.zeros(tp.shape[0])
        history: list[np.ndarray] = []  # total error per iteration, to detect stagnation
        it = 0
        for it in range(1, max_iterations + 1):  # noqa: B007
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            r_f, p_f, jac = self.frame_jacobians(q[idx], joint, placement)
            e_p = tp[idx] - p_f
            if full:
                e_r = _log3_batch(tr[idx] @ np.transpose(r_f, (0, 2, 1)))
                err = np.concatenate([e_p, e_r], axis=1)
                rot_err[idx] = np.linalg.norm(e_r, axis=1)
                jm = jac
            else:
                err = e_p
                jm = jac[:, :3]
            pos_err[idx] = np.linalg.norm(e_p, axis=1)
            done = (pos_err[idx] <= tolerance) & (rot_err[idx] <= tolerance)
            total = pos_err + rot_err
            history.append(total.copy())
            if len(history) > stall_window:
                # no halving of the error over the window: DLS has stalled (out of reach)
                stalled = total[idx] > 0.5 * history[-1 - stall_window][idx]
                done |= stalled
            active[idx[done]] = False
            keep = ~done
            if not np.any(keep):
                break
            idx, jm, err = idx[keep], jm[keep], err[keep]
            a = jm @ np.transpose(jm, (0, 2, 1)) + eye
            y = np.linalg.solve(a, err[..., None])[..., 0]
            dq = np.einsum("nmk,nm->nk", jm, y)
            biggest = np.max(np.abs(dq), axis=1, keepdims=True)
            dq *= np.minimum(1.0, max_step / np.maximum(biggest, 1e-300))
            q[idx] = np.clip(q[idx] + dq, self.lower, self.upper)
        r_f, p_f = self.frame_poses(q, joint, placement)
        pos_err = np.linalg.norm(tp - p_f, axis=1)
        if full:
            rot_err = np.linalg.norm(
                _log3_batch(tr @ np.transpose(r_f, (0, 2, 1))), axis=1
            )
        success = (pos_err <= tolerance) & (rot_err <= tolerance)
        return BatchIK(q, success, pos_err, rot_err, it)
