"""Compiled (numba) damped-least-squares IK: :meth:`robots.chain.Chain.ik`, one target per loop.

:meth:`Chain.ik <robots.chain.Chain.ik>` runs N targets at once as whole-array
NumPy operations, a few dozen per iteration, each with a temporary; on the
small 3 x 3 and 6 x 6 products of an arm the per-operation overhead is most
of the time (a Cspace build of the Table I arm spends 70 % of it in IK). This
module runs the same iteration target by target in machine code:

* forward kinematics and the Jacobian as in :meth:`Chain.joint_poses` and
  :meth:`Chain.frame_jacobians` (the same operations in the same order, for
  chains of revolute joints about coordinate axes: the Table I arm, the UR
  family, the Panda);
* the error, its rotation part ``log3(R_target R^T)``, the convergence and
  stall tests, the damped step ``J^T (J J^T + damping^2 I)^-1 e``, its
  scaling to ``max_step`` and the clamp to the limits, as in ``Chain.ik``.

**Accuracy.** The iteration is the same, the arithmetic not quite: NumPy's
stacked 3 x 3 rotation products and its 6 x 6 solve run in OpenBLAS / LAPACK
(whose kernels, and so whose roundings, depend on the processor); here they
are plain loops (a product summed in index order, Gaussian elimination with
partial pivoting). The iterates therefore differ in the last bits, and a
converged solution by far less than the tolerance it converged to
(``tests/test_compiled_ik.py``: the same success flags and configurations
within 1e-8 rad on random targets, the same Cspaces of Examples 1 and 2).
This holds away from singular configurations: where the Jacobian has a null
space, the two can drift apart along it (both still solve the target).
A rotation error near pi (where ``_log3_batch`` hands over to Pinocchio) is
not handled here: such a target is flagged and the caller solves it with
NumPy.

Like :mod:`planner.ssv.compiled`, the loop compiles on first use or loads
from numba's on-disk cache. Importing this module imports numba;
:meth:`Chain.ik <robots.chain.Chain.ik>` does so only where ``SSVPLAN_KERNELS``
allows it (unset or ``auto``, the default, or ``numba``; ``numpy`` never).
The loop releases the GIL and solves each target on its own, so a batch of
at least 128 targets is cut into chunks that several threads share
(:func:`robots.parallel.for_row_chunks`): the same results as on one thread.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from robots.parallel import for_row_chunks

__all__ = ["frame_jacobians", "joint_poses", "solve"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _dls(q_out: Any, flags: Any, errs: Any, tp: Any, tr: Any, seed: Any, full: bool,
         parents: Any, idx_q: Any, aligned: Any, place_r: Any, place_p: Any, base_r: Any,
         base_p: Any, lower: Any, upper: Any, joint: int, chain_joints: Any, f_r: Any,
         f_p: Any, tolerance: float, max_iterations: int, damping: float, max_step: float,
         stall_window: int) -> None:
    """The loop of :func:`solve`.

    ``flags`` (N, 2): success, near pi; ``errs`` (N, 3): position and rotation
    errors, iterations.
    """
    n = tp.shape[0]
    nj = parents.shape[0]
    nq = lower.shape[0]
    m = 6 if full else 3
    rot = np.empty((nj, 3, 3))
    pos = np.empty((nj, 3))
    jac = np.zeros((6, nq))
    rf = np.empty((3, 3))
    pf = np.empty(3)
    err = np.empty(6)
    a = np.empty((6, 6))
    lu = np.empty((6, 7))  # _solve's scratch
    y = np.empty(6)
    dq = np.empty(nq)
    history = np.empty(max_iterations + 1)
    q = np.empty(nq)
    d2 = damping * damping
    for t in range(n):
        for k in range(nq):
            q[k] = min(max(seed[t, k], lower[k]), upper[k])  # np.clip
        pos_err = math.inf
        rot_err = 0.0
        used = max_iterations
        near_pi = False
        for it in range(1, max_iterations + 1):
            _pose_jacobian(q, parents, idx_q, aligned, place_r, place_p, base_r, base_p,
                           joint, chain_joints, f_r, f_p, rot, pos, rf, pf, jac)
            for i in range(3):
                err[i] = tp[t, i] - pf[i]
            if full:
                near_pi = _log3_error(tr[t], rf, err)
                if near_pi:
                    break
                rot_err = math.sqrt(err[3] * err[3] + err[4] * err[4] + err[5] * err[5])
            pos_err = math.sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2])
            done = pos_err <= tolerance and rot_err <= tolerance
            total = pos_err + rot_err
            history[it - 1] = total
            if it - 1 >= stall_window and total > 0.5 * history[it - 1 - stall_window]:
                done = True  # no halving over the window: stalled
            if done:
                used = it
                break
            # a = J J^T + damping^2 I; y = a^-1 err; dq = J^T y. (a is symmetric: entry
            # (k, i) sums the same products in the same order as (i, k), so it is copied.)
            for i in range(m):
                for k in range(i, m):
                    s = 0.0
                    for c in range(nq):
                        s += jac[i, c] * jac[k, c]
                    if i == k:
                        a[i, i] = s + d2
                    else:
                        a[i, k] = s
                        a[k, i] = s
            _solve(a, err, y, m, lu)
            biggest = 0.0
            for c in range(nq):
                s = 0.0
                for i in range(m):
                    s += jac[i, c] * y[i]
                dq[c] = s
                biggest = max(biggest, abs(s))
            scale = min(1.0, max_step / max(biggest, 1e-300))
            for c in range(nq):
                q[c] = min(max(q[c] + dq[c] * scale, lower[c]), upper[c])
        flags[t, 1] = near_pi
        if near_pi:
            continue
        # the final residuals, as Chain.ik computes them after its loop
        _pose_jacobian(q, parents, idx_q, aligned, place_r, place_p, base_r, base_p,
                       joint, chain_joints[:0], f_r, f_p, rot, pos, rf, pf, jac)
        for i in range(3):
            err[i] = tp[t, i] - pf[i]
        pos_err = math.sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2])
        rot_err = 0.0
        if full:
            if _log3_error(tr[t], rf, err):
                flags[t, 1] = True
                continue
            rot_err = math.sqrt(err[3] * err[3] + err[4] * err[4] + err[5] * err[5])
        for k in range(nq):
            q_out[t, k] = q[k]
        flags[t, 0] = pos_err <= tolerance and rot_err <= tolerance
        errs[t, 0] = pos_err
        errs[t, 1] = rot_err
        errs[t, 2] = used


@_jit
def _times_placement(r: Any, p: Any, out: Any) -> None:
    """``out = r @ p`` as ``robots.chain._matmat``: p's entries 1, -1 and 0 add, subtract, skip.

    (:mod:`planner.ssv.compiled` has its own copy of these loops: numba's cache
    does not notice a change in a function of another file.)
    """
    for i in range(3):
        for k in range(3):
            acc = 0.0
            for m in range(3):
                c = p[m, k]
                if c == 1.0:
                    acc = acc + r[i, m]
                elif c == -1.0:
                    acc = acc - r[i, m]
                elif c != 0.0:
                    acc = acc + r[i, m] * c
            out[i, k] = acc


@_jit
def _pose_jacobian(q: Any, parents: Any, idx_q: Any, aligned: Any, place_r: Any,
                   place_p: Any, base_r: Any, base_p: Any, joint: int, chain_joints: Any,
                   f_r: Any, f_p: Any, rot: Any, pos: Any, rf: Any, pf: Any, jac: Any) -> None:
    """Joint poses, the end-effector frame (``rf``, ``pf``) and its Jacobian columns.

    The frame is fixed to ``joint`` at rotation ``f_r`` and translation ``f_p``;
    ``chain_joints``: the joints from ``joint`` to the root whose Jacobian
    columns are filled (none: the pose only).
    """
    nj = parents.shape[0]
    for i in range(3):
        pos[0, i] = base_p[i]
        for k in range(3):
            rot[0, i, k] = base_r[i, k]
    for j in range(1, nj):
        par = parents[j]
        for i in range(3):
            acc = 0.0
            for k in range(3):
                v = place_p[j, k]
                if v != 0.0:
                    acc = acc + rot[par, i, k] * v
            pos[j, i] = pos[par, i] + acc
        _times_placement(rot[par], place_r[j], rot[j])
        ax = aligned[j]
        u = (ax + 1) % 3
        w = (ax + 2) % 3
        theta = q[idx_q[j]]
        c = math.cos(theta)
        s = math.sin(theta)
        for i in range(3):
            cu = rot[j, i, u]
            cv = rot[j, i, w]
            rot[j, i, u] = c * cu + s * cv
            rot[j, i, w] = c * cv - s * cu
    # the frame (Chain._frame_from)
    _times_placement(rot[joint], f_r, rf)
    for i in range(3):
        acc = 0.0
        for k in range(3):
            v = f_p[k]
            if v != 0.0:
                acc = acc + rot[joint, i, k] * v
        pf[i] = pos[joint, i] + acc
    for r in range(chain_joints.shape[0]):
        j = chain_joints[r]
        col = idx_q[j]
        ax = aligned[j]
        wx = rot[j, 0, ax]  # _matvec(rot[j], unit axis): the axis column
        wy = rot[j, 1, ax]
        wz = rot[j, 2, ax]
        dx = pf[0] - pos[j, 0]
        dy = pf[1] - pos[j, 1]
        dz = pf[2] - pos[j, 2]
        jac[0, col] = wy * dz - wz * dy
        jac[1, col] = wz * dx - wx * dz
        jac[2, col] = wx * dy - wy * dx
        jac[3, col] = wx
        jac[4, col] = wy
        jac[5, col] = wz


@_jit
def _log3_error(tr: Any, rf: Any, err: Any) -> bool:
    """``err[3:6] = log3(tr rf^T)`` as ``_log3_batch``; True (nothing written) near pi.

    (The product's entries in locals, each the same sum as a 3 x 3 loop would form.)
    """
    r00 = tr[0, 0] * rf[0, 0] + tr[0, 1] * rf[0, 1] + tr[0, 2] * rf[0, 2]
    r11 = tr[1, 0] * rf[1, 0] + tr[1, 1] * rf[1, 1] + tr[1, 2] * rf[1, 2]
    r22 = tr[2, 0] * rf[2, 0] + tr[2, 1] * rf[2, 1] + tr[2, 2] * rf[2, 2]
    cos = min(max((r00 + r11 + r22 - 1.0) / 2.0, -1.0), 1.0)
    angle = math.acos(cos)
    sin = math.sin(angle)
    small = sin < 1e-7
    if small and cos < 0:
        return True
    scale = 0.5 if small else angle / (2.0 * sin)
    r01 = tr[0, 0] * rf[1, 0] + tr[0, 1] * rf[1, 1] + tr[0, 2] * rf[1, 2]
    r02 = tr[0, 0] * rf[2, 0] + tr[0, 1] * rf[2, 1] + tr[0, 2] * rf[2, 2]
    r10 = tr[1, 0] * rf[0, 0] + tr[1, 1] * rf[0, 1] + tr[1, 2] * rf[0, 2]
    r12 = tr[1, 0] * rf[2, 0] + tr[1, 1] * rf[2, 1] + tr[1, 2] * rf[2, 2]
    r20 = tr[2, 0] * rf[0, 0] + tr[2, 1] * rf[0, 1] + tr[2, 2] * rf[0, 2]
    r21 = tr[2, 0] * rf[1, 0] + tr[2, 1] * rf[1, 1] + tr[2, 2] * rf[1, 2]
    err[3] = (r21 - r12) * scale
    err[4] = (r02 - r20) * scale
    err[5] = (r10 - r01) * scale
    return False


@_jit
def _solve(a: Any, b: Any, x: Any, m: int, lu: Any) -> None:
    """``x = a^-1 b`` for the leading m x m block: Gaussian elimination, partial pivoting.

    ``lu`` (at least m x (m + 1)): scratch.
    """
    for i in range(m):
        for k in range(m):
            lu[i, k] = a[i, k]
        lu[i, m] = b[i]
    for c in range(m):
        p = c
        for i in range(c + 1, m):
            if abs(lu[i, c]) > abs(lu[p, c]):
                p = i
        if p != c:
            for k in range(m + 1):
                lu[c, k], lu[p, k] = lu[p, k], lu[c, k]
        for i in range(c + 1, m):
            f = lu[i, c] / lu[c, c]
            for k in range(c, m + 1):
                lu[i, k] -= f * lu[c, k]
    for i in range(m - 1, -1, -1):
        s = lu[i, m]
        for k in range(i + 1, m):
            s -= lu[i, k] * x[k]
        x[i] = s / lu[i, i]


def _compiled_chain(chain: Any) -> bool:
    """Whether the loops here take the chain: revolute joints about coordinate axes only."""
    return bool(chain.revolute[1:].all() and (chain.aligned[1:] >= 0).all())


def _chain_arrays(chain: Any, joint: int, placement: np.ndarray) -> tuple:
    """The chain's arrays as the loops take them.

    ``parents, idx_q, aligned, place_r, place_p, base_r, base_p, joint,
    chain_joints, f_r, f_p``: ``chain_joints`` from ``joint`` to the root,
    ``f_r`` and ``f_p`` the frame's placement on ``joint``.
    """
    joints = []
    j = joint
    while j > 0:
        joints.append(j)
        j = chain.parents[j]
    return (chain.parents.astype(np.int64), chain.idx_q.astype(np.int64),
            chain.aligned.astype(np.int64), np.ascontiguousarray(chain.place_r),
            np.ascontiguousarray(chain.place_p), np.ascontiguousarray(chain.base_r),
            np.ascontiguousarray(chain.base_p), int(joint), np.array(joints, dtype=np.int64),
            np.ascontiguousarray(placement[:3, :3], dtype=float),
            np.ascontiguousarray(placement[:3, 3], dtype=float))


def solve(chain: Any, joint: int, placement: np.ndarray, target_position: np.ndarray,
          seed: np.ndarray, target_rotation: np.ndarray | None, tolerance: float,
          max_iterations: int, damping: float, max_step: float,
          stall_window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                      np.ndarray, int] | None:
    """:meth:`Chain.ik <robots.chain.Chain.ik>` compiled, or None where the chain needs NumPy.

    Args: those of ``Chain.ik``, with the chain first.

    Returns:
        ``(q, success, position_error, rotation_error, near_pi, iterations)``;
        rows with ``near_pi`` set are not solved (the caller solves them).
    """
    if not _compiled_chain(chain):
        return None
    tp = np.ascontiguousarray(np.atleast_2d(target_position), dtype=float)
    n = tp.shape[0]
    seeds = np.ascontiguousarray(np.broadcast_to(seed, (n, chain.nq)), dtype=float)
    full = target_rotation is not None
    tr = (np.ascontiguousarray(np.broadcast_to(target_rotation, (n, 3, 3)), dtype=float)
          if full else np.zeros((n, 3, 3)))
    q = np.empty((n, chain.nq))
    flags = np.zeros((n, 2), dtype=bool)
    errs = np.zeros((n, 3))
    if n:
        geo = _chain_arrays(chain, joint, placement)
        fixed = (*geo[:7], np.ascontiguousarray(chain.lower, dtype=float),
                 np.ascontiguousarray(chain.upper, dtype=float), *geo[7:], float(tolerance),
                 int(max_iterations), float(damping), float(max_step), int(stall_window))
        # rows are solved independently: chunks on threads give the serial result
        for_row_chunks(n, lambda lo, hi: _dls(q[lo:hi], flags[lo:hi], errs[lo:hi], tp[lo:hi],
                                              tr[lo:hi], seeds[lo:hi], full, *fixed),
                       min_rows=64)
    iterations = int(errs[~flags[:, 1], 2].max()) if (~flags[:, 1]).any() else 0
    return q, flags[:, 0].copy(), errs[:, 0].copy(), errs[:, 1].copy(), flags[:, 1].copy(), \
        iterations


@_jit
def _jacobian_rows(r_out: Any, p_out: Any, jac_out: Any, qs: Any, parents: Any, idx_q: Any,
                   aligned: Any, place_r: Any, place_p: Any, base_r: Any, base_p: Any,
                   joint: int, chain_joints: Any, f_r: Any, f_p: Any) -> None:
    """The loop of :func:`frame_jacobians`: one configuration per row."""
    nj = parents.shape[0]
    rot = np.empty((nj, 3, 3))
    pos = np.empty((nj, 3))
    for t in range(qs.shape[0]):
        _pose_jacobian(qs[t], parents, idx_q, aligned, place_r, place_p, base_r, base_p,
                       joint, chain_joints, f_r, f_p, rot, pos, r_out[t], p_out[t], jac_out[t])


@_jit
def _pose_rows(r_out: Any, p_out: Any, qs: Any, parents: Any, idx_q: Any, aligned: Any,
               place_r: Any, place_p: Any, base_r: Any, base_p: Any, joint: int,
               chain_joints: Any, f_r: Any, f_p: Any) -> None:
    """The loop of :func:`joint_poses`: every joint's pose, one configuration per row."""
    rf = np.empty((3, 3))
    pf = np.empty(3)
    jac = np.empty((6, qs.shape[1]))
    for t in range(qs.shape[0]):
        _pose_jacobian(qs[t], parents, idx_q, aligned, place_r, place_p, base_r, base_p,
                       joint, chain_joints, f_r, f_p, r_out[t], p_out[t], rf, pf, jac)


def joint_poses(chain: Any, q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """:meth:`Chain.joint_poses <robots.chain.Chain.joint_poses>` compiled, or None.

    The joint poses of :func:`frame_jacobians` (the same operations in the same
    order as the NumPy version, so the same values bit for bit), without a frame or
    Jacobian. None where :func:`frame_jacobians` is, and for input of the wrong shape.

    Args:
        chain: The arm's :class:`robots.chain.Chain`.
        q: Configurations (N, nq) or (nq,) [rad].

    Returns:
        Rotations ``(N, J, 3, 3)`` and positions ``(N, J, 3)`` [m].
    """
    if not _compiled_chain(chain):
        return None
    qs = np.ascontiguousarray(np.atleast_2d(q), dtype=float)
    if qs.ndim != 2 or qs.shape[1] != chain.nq:
        return None
    n, nj = qs.shape[0], len(chain.parents)
    rot = np.empty((n, nj, 3, 3))
    pos = np.empty((n, nj, 3))
    if n:
        fixed = _chain_arrays(chain, 0, np.eye(4))  # (joint 0, the root: no Jacobian columns)
        for_row_chunks(n, lambda lo, hi: _pose_rows(rot[lo:hi], pos[lo:hi], qs[lo:hi], *fixed))
    return rot, pos


def frame_jacobians(chain: Any, q: np.ndarray, joint: int,
                    placement: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """:meth:`Chain.frame_jacobians <robots.chain.Chain.frame_jacobians>` compiled, or None.

    The same operations in the same order as the NumPy version (its joint
    poses, ``_frame_from`` and ``_cross``; the cosines from the C library, as
    NumPy's), so the same values bit for bit (``tests/test_compiled_ik.py``).
    None where the chain needs NumPy (a prismatic joint, or an axis that is
    not a coordinate axis), and for inputs of the wrong shape or a joint out of
    range (the NumPy version then raises as it always did).

    Returns:
        Rotations ``(N, 3, 3)``, positions ``(N, 3)`` [m] and Jacobians ``(N, 6, nq)``.
    """
    if not _compiled_chain(chain):
        return None
    qs = np.ascontiguousarray(np.atleast_2d(q), dtype=float)
    if (qs.ndim != 2 or qs.shape[1] != chain.nq
            or not isinstance(joint, (int, np.integer)) or isinstance(joint, bool)
            or not 0 <= int(joint) < len(chain.parents)):
        return None  # the loop does not check indices: NumPy reports the bad input
    n = qs.shape[0]
    r_f = np.empty((n, 3, 3))
    p_f = np.empty((n, 3))
    jac = np.zeros((n, 6, chain.nq))
    if n:
        fixed = _chain_arrays(chain, joint, placement)
        for_row_chunks(n, lambda lo, hi: _jacobian_rows(r_f[lo:hi], p_f[lo:hi], jac[lo:hi],
                                                        qs[lo:hi], *fixed))
    return r_f, p_f, jac
