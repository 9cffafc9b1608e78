"""How far an arm's capsules can move during a linear joint motion (the certificate's bounds).

The certified motion check (:mod:`planner.world.motion`) needs, for every
capsule, a bound on how far any point of its core segment moves while the joints move
linearly from q0 to q1. :class:`MotionBounds` gives three, each tighter than
the last: :attr:`MotionBounds.lever_arms` (configuration-free),
:meth:`MotionBounds.axis_distances` (the actual distances from the joint axes
at given configurations) and :meth:`MotionBounds.motion_levers` (the two
combined for a motion). These are planner mathematics, not kinematics, so
they live here rather than on :class:`robots.Robot`.
"""

from __future__ import annotations

import weakref
from functools import cached_property

import numpy as np

from planner.ssv.batch import kernel_backend
from robots import Robot

__all__ = ["MotionBounds", "motion_bounds"]


class MotionBounds:
    """Motion bounds of one arm's capsules.

    Args:
        robot: The arm.
    """

    def __init__(self, robot: Robot) -> None:
        """Keep the arm; everything else is computed on first use."""
        self.robot = robot

    @cached_property
    def lever_arms(self) -> np.ndarray:
        """Bounds on how fast each capsule moves per unit joint motion, (nq, K).

        ``lever_arms[j, k]`` bounds the distance from joint j's axis to any
        point of capsule k's core segment, in every configuration: the sum of
        the joint-to-joint offsets along the chain from j to the capsule's
        joint (prismatic travel included at its largest), plus the farther end
        point. It is 0 where joint j does not move capsule k, and 1 for a
        prismatic joint j. So while q moves linearly by ``dq``, no point of
        capsule k's core moves farther than ``|dq| @ lever_arms[:, k]`` [m]: the
        certificate behind every interpolated motion check (``planner.world.motion``).
        """
        robot = self.robot
        model = robot.model
        caps = robot.capsules
        out = np.zeros((robot.nq, len(caps)))
        offset = [float(np.linalg.norm(model.jointPlacements[j].translation))
                  for j in range(model.njoints)]
        travel = [0.0] * model.njoints
        for j in range(1, model.njoints):
            if not robot.chain.revolute[j]:
                iq = model.joints[j].idx_q
                travel[j] = float(max(abs(model.lowerPositionLimit[iq]),
                                      abs(model.upperPositionLimit[iq])))
        for k, cap in enumerate(caps):
            tip = float(max(np.linalg.norm(cap.a), np.linalg.norm(cap.b)))
            reach = tip + travel[cap.joint]
            j = cap.joint
            while j > 0:
                iq = model.joints[j].idx_q
                out[iq, k] = reach if robot.chain.revolute[j] else 1.0
                reach += offset[j] + travel[model.parents[j]]
                j = model.parents[j]
        out.setflags(write=False)
        return out

    def axis_distances(self, q: np.ndarray) -> np.ndarray:
        """Distance from each joint axis to the farthest point of each capsule.

        Args:
            q: Configurations (N, nq).

        Returns:
            (N, nq, K) [m]: for revolute joint j the largest distance of capsule
            k's core segment from the axis line of j (a convex function along
            the segment, so attained at an end point); 1 for prismatic joints;
            0 where joint j does not move capsule k.
        """
        robot = self.robot
        q = np.atleast_2d(np.asarray(q, dtype=float))
        fast = self._kernels()
        if fast is not None:  # the same arithmetic, compiled
            return fast.axis_distances(q, self._moves)
        rot, pos = robot.chain.joint_poses(q)
        seg, _ = robot.capsules_in_world(q)  # (N, K, 2, 3)
        out = np.zeros((q.shape[0], robot.nq, seg.shape[1]))
        moves = self._moves  # (nq, K)
        model = robot.model
        chain = robot.chain
        for j in range(1, model.njoints):
            iq = model.joints[j].idx_q
            if not moves[iq].any():
                continue
            if not chain.revolute[j]:
                out[:, iq, moves[iq]] = 1.0
                continue
            a = chain.aligned[j]
            # the axis direction; for a coordinate axis exactly the rotation's column
            u = rot[:, j, :, a] if a >= 0 else np.einsum("nij,j->ni", rot[:, j], chain.axes[j])
            rel = seg - pos[:, j][:, None, None, :]  # (N, K, 2, 3)
            r0, r1, r2 = rel[..., 0], rel[..., 1], rel[..., 2]
            along = (r0 * u[:, None, None, 0] + r1 * u[:, None, None, 1]
                     + r2 * u[:, None, None, 2])
            perp2 = (r0 * r0 + r1 * r1 + r2 * r2) - along * along
            dist = np.sqrt(np.maximum(perp2, 0.0)).max(axis=2)  # (N, K)
            out[:, iq] = np.where(moves[iq], dist, 0.0)
        return out

    @cached_property
    def _moves(self) -> np.ndarray:
        """Which joints move which capsules, (nq, K), read-only."""
        moves = self.lever_arms > 0
        moves.setflags(write=False)
        return moves

    def _kernels(self) -> object | None:
        """The arm's compiled placement where the kernels are compiled, else None."""
        if kernel_backend() != "numba":
            return None
        if not hasattr(self, "_compiled"):
            chain = self.robot.chain
            self._compiled = None
            if chain.revolute[1:].all() and (chain.aligned[1:] >= 0).all():
                from planner.ssv.compiled import ChainCapsules

                joints, a, b, r = self.robot._capsule_arrays
                self._compiled = ChainCapsules(
                    chain.parents, chain.idx_q, chain.aligned, chain.place_r, chain.place_p,
                    chain.base_r, chain.base_p, joints, a, b, r, [], [], [], [])
        return self._compiled

    @cached_property
    def _after(self) -> np.ndarray:
        """after[j, j'] is True when joint j' lies strictly between joint j and the tip."""
        model = self.robot.model
        after = np.zeros((self.robot.nq, self.robot.nq), dtype=bool)
        for jp in range(1, model.njoints):
            j = model.parents[jp]
            while j > 0:
                after[model.joints[j].idx_q, model.joints[jp].idx_q] = True
                j = model.parents[j]
        after.setflags(write=False)
        return after

    def motion_levers(self, rho0: np.ndarray, rho1: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Per-joint bounds on how far each capsule moves during linear joint motions.

        For the motion q0 -> q0 + dq, the distance of capsule k from joint j's
        axis at any point of the motion is at most ``(rho0 + rho1) / 2 + X / 2``
        where ``rho0``, ``rho1`` are that distance at both ends
        (:meth:`axis_distances`) and ``X = sum over joints j' after j of
        |dq_j'| lever_arms[j', k]`` bounds how much the joints beyond j can
        change it; :attr:`lever_arms` bounds it too, and the smaller bound is
        used. So joint j moves capsule k by at most ``|dq_j|`` times that.

        Args:
            rho0: :meth:`axis_distances` at the start configurations, (E, nq, K).
            rho1: The same at the end configurations, (E, nq, K).
            dq: Joint changes (E, nq).

        Returns:
            (E, nq, K) [m]; summing over joints bounds each capsule's motion.
        """
        nq = self.robot.nq
        model = self.robot.model
        adq = np.abs(dq)
        lever = self.lever_arms  # (nq, K)
        # X[e, j, k] = sum_j' after[j, j'] |dq_j'| lever[j', k], summed in joint order (the
        # compiled rates of planner.ssv.compiled add in the same order, bit for bit)
        x = np.zeros((adq.shape[0], nq, lever.shape[1]))
        for j in range(nq):
            for jp in np.flatnonzero(self._after[j]):
                x[:, j] += adq[:, jp, None] * lever[jp]
        prismatic = np.zeros(nq, dtype=bool)
        for j in range(1, model.njoints):
            prismatic[model.joints[j].idx_q] = not self.robot.chain.revolute[j]
        # both the refined distance and the configuration-free lever bound hold
        c = adq[:, :, None] * np.minimum(0.5 * (rho0 + rho1) + 0.5 * x, lever[None])
        if prismatic.any():
            c[:, prismatic] = adq[:, prismatic, None] * (lever[prismatic] > 0)
        return c


_BOUNDS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def motion_bounds(robot: Robot) -> MotionBounds:
    """The (cached) :class:`MotionBounds` of an arm instance."""
    hit = _BOUNDS.get(robot)
    if hit is None:
        hit = _BOUNDS[robot] = MotionBounds(robot)
    return hit
