"""Certified motions of one arm against the obstacles and itself, and their margins.

A configuration's *margins* are its bodies' distances to the obstacles and its
self-collision pairs' distances, minus the clearance; a linear joint motion is
free when :func:`planner.world.certify_motions` proves every margin positive
along it, from bounds on how fast each margin can change (:func:`margin_rates`).
"""

from __future__ import annotations

import numpy as np

from planner.errors import GeometryError
from planner.world import (
    ArmBodies,
    CapsuleBodies,
    Obstacles,
    as_bodies,
    certify_motions,
    self_pair_masks,
    sum_over_joints,
)
from robots import Robot

__all__ = ["check_motions", "margin_rates", "node_margins"]


def node_margins(
    bodies: ArmBodies | Robot, q: np.ndarray, obstacles: Obstacles, clearance: float, *,
    removal_only: bool = False, floor: np.ndarray | None = None,
) -> np.ndarray:
    """Margins of N configurations: (N, B + P) [m].

    Columns: each body against all obstacles (B), then each self-collision
    pair (P), minus the clearance. A :class:`robots.Robot` means its capsules.

    With ``removal_only``, a row with a negative margin (a configuration to
    remove) is right only in having one: its other margins may be lower bounds
    (the mesh refinement of its self pairs stops there). Every other row is
    exact. A Cspace build keeps only the rows without one.

    With ``floor`` (N, B + P) [m], a mesh-refined self pair whose margin on the
    capsules (or hulls) is at least its floor keeps that lower bound: the
    floors of :func:`planner.world.certify_motions`.
    """
    bodies = as_bodies(bodies)
    if getattr(bodies, "refine_below", clearance) < clearance:
        # mesh-refined self pairs must be exact up to the clearance, where the decision
        # is made; the threshold only grows (more exactness), so sharing it is safe
        bodies.refine_below = clearance
    if removal_only:
        return bodies.all_distances(q, obstacles, settle_below=clearance) - clearance
    if floor is not None:
        return bodies.all_distances(q, obstacles, exact_below=floor + clearance) - clearance
    return bodies.all_distances(q, obstacles) - clearance


def margin_rates(
    bodies: ArmBodies | Robot,
    q0: np.ndarray,
    q1: np.ndarray,
    rho0: np.ndarray | None = None,
    rho1: np.ndarray | None = None,
    *,
    chunk: int = 20000,
    index0: np.ndarray | None = None,
    index1: np.ndarray | None = None,
) -> np.ndarray:
    """Displacement bounds (E, B + P) [m] of the channels of :func:`node_margins`.

    Body channels: every joint's bound from
    :meth:`planner.world.bodies.ArmBodies.joint_levers` (the actual distances of
    the enclosing capsules from the joint axes at both ends). Self-collision
    pairs: those levers with
    :meth:`planner.world.bodies.ArmBodies.self_pair_levers` (the parts of a
    pair refined on the meshes reach past the capsules' cores), and only the
    joints between the two bodies count
    (:func:`planner.world.bodies.self_pair_masks` explains why).

    With ``index0`` and ``index1`` (E,), motion e runs from row ``index0[e]`` of
    ``q0`` (and ``rho0``) to row ``index1[e]`` of ``q1`` (and ``rho1``): the
    motions between a set of nodes, without gathering their rows.
    """
    bodies = as_bodies(bodies)
    pairs = bodies.self_pairs  # (P, 2) body indices
    masks = self_pair_masks(bodies.robot, bodies.capsule_of[pairs])  # (2, nq, P)
    fast = bodies.compiled_rates() if isinstance(bodies, CapsuleBodies) else None
    if fast is not None:  # the same sums, compiled (bit for bit)
        if index0 is not None or index1 is not None:
            return fast(q0, q1, rho0, rho1, masks, chunk, index0=index0, index1=index1)
        return fast(q0, q1, rho0, rho1, masks, chunk)
    if index0 is not None or index1 is not None:
        q0, q1, rho0, rho1 = _gather(index0, index1, q0, q1, rho0, rho1)
    out = []
    for lo in range(0, q0.shape[0], chunk):
        sl = slice(lo, lo + chunk)
        c = bodies.joint_levers(q0[sl], q1[sl], None if rho0 is None else rho0[sl],
                                None if rho1 is None else rho1[sl])  # (e, nq, B)
        caps = sum_over_joints(c)  # (in joint order, as the compiled rates add)
        c = bodies.self_pair_levers(c, q1[sl] - q0[sl])
        pa = np.zeros((c.shape[0], len(pairs)))
        pb = np.zeros((c.shape[0], len(pairs)))
        for j in range(c.shape[1]):
            pa += c[:, j, pairs[:, 0]] * masks[0][j]
            pb += c[:, j, pairs[:, 1]] * masks[1][j]
        out.append(np.concatenate([caps, pa + pb], axis=1))
    if not out:
        return np.zeros((0, len(bodies) + len(pairs)))
    return np.concatenate(out, axis=0)


def check_motions(
    bodies: ArmBodies | Robot,
    q0: np.ndarray,
    q1: np.ndarray,
    obstacles: Obstacles,
    clearance: float,
    *,
    margin0: np.ndarray | None = None,
    margin1: np.ndarray | None = None,
    rho0: np.ndarray | None = None,
    rho1: np.ndarray | None = None,
    max_depth: int = 10,
    index0: np.ndarray | None = None,
    index1: np.ndarray | None = None,
) -> np.ndarray:
    """Which linear joint motions q0[e] -> q1[e] are free of obstacles and self-collision.

    With ``index0`` and ``index1`` (E,), motion e runs from row ``index0[e]`` of
    ``q0`` (``margin0``, ``rho0``) to row ``index1[e]`` of ``q1`` (``margin1``,
    ``rho1``): the edges between a set of nodes, decided as if their rows had
    been gathered, but the compiled kernels read them in place.
    """
    bodies = as_bodies(bodies)
    q0 = np.atleast_2d(q0)
    q1 = np.atleast_2d(q1)
    indexed = index0 is not None or index1 is not None
    fused = bodies.compiled(obstacles) if isinstance(bodies, CapsuleBodies) else None
    if indexed and fused is None:  # NumPy: gather the rows, then as always
        q0, q1, margin0, margin1, rho0, rho1 = _gather(index0, index1, q0, q1, margin0,
                                                       margin1, rho0, rho1)
        return check_motions(bodies, q0, q1, obstacles, clearance, margin0=margin0,
                             margin1=margin1, rho0=rho0, rho1=rho1, max_depth=max_depth)
    m0 = node_margins(bodies, q0, obstacles, clearance) if margin0 is None else margin0
    m1 = node_margins(bodies, q1, obstacles, clearance) if margin1 is None else margin1
    rate = margin_rates(bodies, q0, q1, rho0, rho1, index0=index0, index1=index1)
    if fused is None:
        return certify_motions(m0, m1, rate, _midpoints(bodies, q0, q1, obstacles, clearance),
                               max_depth=max_depth).free
    # the same bisection, compiled; motions that sample a self pair closer than where
    # the meshes refine it are decided here, on the refined margins
    below = -np.inf
    if bodies.refined:
        bodies.refine_below = below = max(bodies.refine_below, clearance)  # as node_margins
    free, _, _, needs = fused.certify(q0, q1, m0, m1, rate, clearance, max_depth, below,
                                      index0, index1)
    if needs.any():
        idx = np.flatnonzero(needs)
        if indexed:  # those motions' own rows
            q0, q1, m0, m1 = _gather(np.asarray(index0)[idx], np.asarray(index1)[idx], q0, q1,
                                     m0, m1)
        else:
            q0, q1, m0, m1 = q0[idx], q1[idx], m0[idx], m1[idx]
        # (floors: a self pair whose capsule margin clears its floor is not refined)
        free[idx] = certify_motions(m0, m1, rate[idx],
                                    _midpoints(bodies, q0, q1, obstacles, clearance, True),
                                    max_depth=max_depth, floors=True).free
    return free


def _midpoints(bodies: ArmBodies, q0: np.ndarray, q1: np.ndarray, obstacles: Obstacles,
               clearance: float, floors: bool = False) -> object:
    """The margins at parameters ``s`` of motions ``idx`` (the bisection's samples).

    With ``floors``, ``margins(idx, s, floor)`` (see :func:`certify_motions`).
    """
    dq = q1 - q0
    if floors:
        def at(idx: np.ndarray, s: np.ndarray, floor: np.ndarray) -> np.ndarray:
            return node_margins(bodies, q0[idx] + s[:, None] * dq[idx], obstacles, clearance,
                                floor=floor)

        return at

    def margins(idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        return node_margins(bodies, q0[idx] + s[:, None] * dq[idx], obstacles, clearance)

    return margins


def _gather(index0: np.ndarray | None, index1: np.ndarray | None, q0: np.ndarray,
            q1: np.ndarray, *rows: np.ndarray | None) -> list:
    """The per-motion rows of node arrays: ``q0``, ``q1``, then each pair (start, end) of ``rows``.

    Raises:
        GeometryError: Only one of the indices given, or rows out of range.
    """
    if index0 is None or index1 is None:
        raise GeometryError("give both index0 and index1, or neither")
    i0, i1 = np.asarray(index0, dtype=np.int64), np.asarray(index1, dtype=np.int64)
    if (i0.shape != i1.shape
            or (i0.size and (i0.min() < 0 or i0.max() >= len(q0) or i1.min() < 0
                             or i1.max() >= len(q1)))):
        raise GeometryError("motion rows out of range or of different lengths")
    out = [q0[i0], q1[i1]]
    for k, x in enumerate(rows):
        out.append(None if x is None else x[i0 if k % 2 == 0 else i1])
    return out
