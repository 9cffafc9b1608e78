"""The collision bodies of an arm, in one of two models, and their distances.

:class:`ArmBodies` is the interface the planner uses; an arm's bodies are
either its capsules (:class:`CapsuleBodies`: the SSV kernels of
:mod:`planner.ssv`, batched over configurations) or its URDF's own collision
geometry (:class:`MeshBodies`: meshes, boxes, cylinders through coal, one
pair at a time: exact for the URDF geometry, and much slower). Either way the
certified motion check bounds a body's motion by that of the capsules of its
link, which enclose it (fitted capsules contain every mesh triangle).

The self-collision pairs of an arm with fitted capsules are checked on the
meshes where the capsules cannot tell (:class:`CapsuleBodies`): the capsule
distance is the broad phase, the convex hulls recorded with the capsules the
middle one, and coal on the two links' URDF objects the exact test, so such an
arm rejects a configuration for self-collision exactly when its meshes are
closer than the clearance (up to :attr:`CapsuleBodies.refine_below`).
"""

from __future__ import annotations

import weakref
from abc import ABC, abstractmethod
from collections.abc import Callable

import coal
import numpy as np

from planner.errors import PlannerError
from planner.ssv import Capsule, Sphere
from planner.ssv.batch import kernel_backend
from planner.world.capsule_distances import pair_distances
from planner.world.motion import certify_motions
from planner.world.motion_bound import motion_bounds
from planner.world.obstacles import Obstacles
from planner.world.self_pairs import (
    fitted,
    link_meshes,
    self_collision_matrix,
    self_collision_pairs,
    self_pair_masks,
)
from robots import Robot

__all__ = [
    "BODY_MODELS",
    "REFINE_BELOW",
    "ArmBodies",
    "CapsuleBodies",
    "MeshBodies",
    "arm_bodies",
    "as_bodies",
    "bodies_distances",
    "pair_motion_terms",
    "pair_motions_free",
    "self_collision_pairs",
    "self_pair_masks",
    "sum_over_joints",
]

#: Coal geometry placed in the world: (geometry, transform).
Placed = tuple[object, object]

#: Self-pair distances of fitted arms below this are checked on the meshes [m]:
#: a clearance up to it is tested exactly on the URDF geometry (a larger one
#: against the hulls, conservatively).
REFINE_BELOW = 0.01
#: Margin [m] added to coal's contact test when a mesh distance is needed only up to a
#: floor (``CapsuleBodies._mesh_distance``): a hundred times coal's GJK tolerance.
COLLIDE_SLACK = 1e-4

_NO_OBSTACLES = Obstacles([])  # the compiled placement alone
_NO_PAIRS = np.zeros((0, 2), dtype=int)  # the bodies' rates alone
_NO_PAIRS.setflags(write=False)
_NO_MASKS: dict[int, np.ndarray] = {}  # nq -> (2, nq, 0) masks of no pairs (read-only)


def _no_masks(nq: int) -> np.ndarray:
    hit = _NO_MASKS.get(nq)
    if hit is None:
        hit = _NO_MASKS[nq] = np.zeros((2, nq, 0))
        hit.setflags(write=False)
    return hit


class ArmBodies(ABC):
    """The collision bodies of one arm.

    Attributes:
        robot: The arm.
        model: ``"capsules"`` or ``"urdf"`` (the key in :data:`BODY_MODELS`).
        names: Body names.
        joints: The joint that carries each body (0: the base).
        capsule_of: Index of the capsule that encloses each body (for a link
            with two fitted capsules: the first; the two enclose it together).
        self_pairs: Body index pairs checked for self-collision, (P, 2).
    """

    model: str

    def __init__(self, robot: Robot, names: tuple[str, ...], joints: np.ndarray,
                 capsule_of: np.ndarray, self_pairs: np.ndarray) -> None:
        """Keep the index arrays (read-only)."""
        self.robot = robot
        self.names = names
        self.joints = joints
        self.capsule_of = np.array(capsule_of, dtype=int)
        self.capsule_of.setflags(write=False)
        self.self_pairs = np.array(np.reshape(self_pairs, (-1, 2)), dtype=int)  # (its own data)
        self.self_pairs.setflags(write=False)

    def __len__(self) -> int:
        """Number of bodies."""
        return len(self.names)

    @property
    def fixed(self) -> np.ndarray:
        """Which bodies never move (attached to the base)."""
        return self.joints == 0

    def joint_levers(self, q0: np.ndarray, q1: np.ndarray, rho0: np.ndarray | None = None,
                     rho1: np.ndarray | None = None) -> np.ndarray:
        """Per-joint bounds (E, nq, B) [m] on how far each body moves during q0 -> q1.

        :meth:`planner.world.motion_bound.MotionBounds.motion_levers` bounds
        the motion of each capsule's core segment; a body gets the bound of the
        capsule that encloses it. That is the rate of every distance measured on
        the capsule (to an obstacle, to another arm's capsules); a self pair's
        channel adds :meth:`self_pair_levers`.
        """
        bounds = motion_bounds(self.robot)
        r0 = bounds.axis_distances(q0) if rho0 is None else rho0
        r1 = bounds.axis_distances(q1) if rho1 is None else rho1
        return bounds.motion_levers(r0, r1, q1 - q0)[:, :, self.capsule_of]

    def self_pair_levers(self, levers: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The levers (E, nq, B) [m] of the self-pair channels, from :meth:`joint_levers`.

        Nothing to add here: bodies whose self-pair distances are their capsules'
        move as their cores do, and :class:`MeshBodies`' own :meth:`joint_levers`
        already hold its meshes' radius term (see :class:`CapsuleBodies` for the
        capsules refined on the meshes).
        """
        return levers

    def body_rates(self, q0: np.ndarray, q1: np.ndarray, rho0: np.ndarray | None = None,
                   rho1: np.ndarray | None = None) -> np.ndarray:
        """Bounds (E, B) [m] on how far each body moves during q0 -> q1.

        :meth:`joint_levers` summed over the joints, in joint order: the rate
        of a body's channels against anything at rest (add the other body's
        when both move), by :func:`sum_over_joints`.
        """
        return sum_over_joints(self.joint_levers(q0, q1, rho0, rho1))

    def all_distances(self, q: np.ndarray, obstacles: Obstacles, *,
                      settle_below: float | None = None,
                      exact_below: np.ndarray | None = None) -> np.ndarray:
        """Obstacle distances (N, B) then self-pair distances (N, P) [m].

        ``settle_below`` [m] and ``exact_below`` [m]: leave-outs the exact
        values allow (see :meth:`CapsuleBodies.all_distances`); every value is
        exact here.
        """
        q = np.atleast_2d(q)
        return np.concatenate([self.obstacle_distances(q, obstacles), self.self_distances(q)],
                              axis=1)

    @abstractmethod
    def obstacle_distances(self, q: np.ndarray, obstacles: Obstacles) -> np.ndarray:
        """Distance of each body to the nearest obstacle, (N, B) [m] (inf: no obstacle)."""

    @abstractmethod
    def self_distances(self, q: np.ndarray) -> np.ndarray:
        """Distances of the self-collision pairs, (N, P) [m]."""

    @abstractmethod
    def coal_objects(self, q: np.ndarray) -> list[list[Placed]]:
        """The bodies at N configurations as coal objects, one row per configuration."""


class CapsuleBodies(ArmBodies):
    """An arm's capsules (:attr:`robots.Robot.capsules`) with the batched SSV kernels.

    For an arm with fitted capsules every self pair is *refined*: where a
    pair's capsule distance is below :attr:`refine_below`, the distance of the
    two capsules' hulls replaces it when larger, and where that is still
    below, the coal distance of the two links' URDF objects does. Each value
    is a lower bound on the distance between the parts of the two links'
    geometry that the two capsules enclose (the capsules, the hulls and the
    whole links all hold those parts), and the smallest over a link pair's
    channels is its mesh distance whenever that is below ``refine_below``. Such
    a part stays within the capsule's radius of its core, so its displacement
    bound is the capsule's plus ``|dq_j| r`` for each revolute joint moving it
    (:meth:`self_pair_levers`, as for :class:`MeshBodies`); the certified motion
    check stays sound. Only the self pairs are refined: the distances to the
    obstacles and to other arms are the capsules', whose rate is their
    cores' (:meth:`joint_levers`, :meth:`body_rates`), so only the self-pair
    channels take the extra term. Arms with URDF capsules have nothing refined.

    Attributes:
        refine_below: Threshold of the refinement [m] (:data:`REFINE_BELOW`);
            exact for clearances up to it.
    """

    model = "capsules"

    def __init__(self, robot: Robot) -> None:
        """Index the capsules and their self-collision pairs."""
        caps = robot.capsules
        super().__init__(robot, tuple(c.name for c in caps),
                         np.array([c.joint for c in caps], dtype=int),
                         np.arange(len(caps)), self_collision_pairs(robot))
        self.refine_below = REFINE_BELOW
        # compiled kernels per obstacle set (id -> the set, kept alive, and its kernels)
        self._fused: dict[int, tuple[Obstacles, object | None]] = {}
        self._meshes = link_meshes(robot) if fitted(robot) and len(self.self_pairs) else None
        self._extra: np.ndarray | None = None
        self._rates_for: tuple[object, Callable] | None = None  # compiled_rates' closure
        self._pair_terms: dict[int, tuple] = {}  # pair_terms: id(other) -> (other, kernels, fn)
        if self._meshes is not None:
            refined = np.zeros(len(caps), dtype=bool)
            refined[self.self_pairs.reshape(-1)] = True
            self._extra = _radius_levers(robot, np.arange(len(caps))) * refined[None]
            self._extra.setflags(write=False)
            self._links = self._meshes.capsule_link[self.self_pairs]  # (P, 2) link indices
            self._hulls = np.array([self._meshes.hulls[i] is not None
                                    and self._meshes.hulls[k] is not None
                                    for i, k in self.self_pairs], dtype=bool)

    @property
    def refined(self) -> bool:
        """True when the self pairs are checked on the meshes below :attr:`refine_below`."""
        return self._meshes is not None

    def self_pair_levers(self, levers: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Refined capsules stand for mesh parts up to their radius off the core: add |dq_j| r.

        Args:
            levers: :meth:`joint_levers` (E, nq, B) [m].
            dq: The motions' joint changes (E, nq) [rad].

        Returns:
            The self-pair channels' levers (E, nq, B) [m]: ``levers`` itself when
            nothing is refined.
        """
        if self._extra is None:
            return levers
        return levers + np.abs(dq)[:, :, None] * self._extra[None]

    def place(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Capsule end points (N, K, 2, 3) [m] and radii (K,) [m] at N configurations.

        Compiled like :meth:`all_distances` where it can be (the same values).
        """
        fused = self.kernels()
        if fused is not None:
            return fused.place(q), self.robot.capsule_radii
        return self.robot.capsules_in_world(np.atleast_2d(q))

    def all_distances(self, q: np.ndarray, obstacles: Obstacles, *,
                      settle_below: float | None = None,
                      exact_below: np.ndarray | None = None) -> np.ndarray:
        """Obstacle then self-pair distances from one placement, (N, B + P) [m].

        With the compiled kernels (:func:`planner.ssv.kernel_backend`) and a chain
        of coordinate-axis revolute joints, the placement and the capsule
        distances run in one compiled loop (:class:`planner.ssv.compiled.ChainCapsules`),
        bit for bit the same values; the mesh refinement follows either way.

        Args:
            q: Configurations (N, nq) [rad].
            obstacles: The obstacles.
            settle_below: For rows with a distance below this [m] (a configuration
                that will be thrown away), only that fact is kept: such a row's
                self pairs are refined no further once one of them is below it,
                and not at all when an obstacle distance is; a link pair coal's
                contact test finds closer than this keeps its capsule and hull
                values (see :meth:`_refine`). Every other row is exact, as
                without it.
            exact_below: (N, B + P) [m]: a self pair at or above its entry may
                keep a lower bound of its distance (the capsules', or the hulls')
                that is at least that entry, in place of the refined distance
                (:func:`planner.world.certify_motions`' floors).
        """
        q = np.atleast_2d(q)
        fused = self.compiled(obstacles)
        k = len(self)
        limit = None if exact_below is None else np.asarray(exact_below, dtype=float)[:, k:]
        if fused is not None:
            d = fused.distances(q)
            if self._meshes is not None:
                self._refine(q, d[:, k:], *self._settled(d[:, :k], settle_below), limit)
            return d
        seg, radii = self.place(q)
        d_obs = obstacles.distances(seg, radii)
        d_self = pair_distances(seg, radii, seg, radii, self.self_pairs)
        if self._meshes is not None:
            self._refine(q, d_self, *self._settled(d_obs, settle_below), limit)
        return np.concatenate([d_obs, d_self], axis=1)

    @staticmethod
    def _settled(d_obs: np.ndarray, settle_below: float | None) -> tuple:
        """``_refine``'s rows to leave (an obstacle below ``settle_below``) and its stop value."""
        if settle_below is None:
            return None, None
        return d_obs.min(axis=1, initial=np.inf) < settle_below, float(settle_below)

    def body_rates(self, q0: np.ndarray, q1: np.ndarray, rho0: np.ndarray | None = None,
                   rho1: np.ndarray | None = None) -> np.ndarray:
        """:meth:`ArmBodies.body_rates`, compiled where :meth:`compiled_rates` is (bit for bit)."""
        fast = self.compiled_rates()
        if fast is None:
            return super().body_rates(q0, q1, rho0, rho1)
        q0 = np.atleast_2d(np.asarray(q0, dtype=float))
        q1 = np.atleast_2d(np.asarray(q1, dtype=float))
        return fast(q0, q1, rho0, rho1, _no_masks(self.robot.nq), pairs=_NO_PAIRS)

    def compiled_rates(self) -> object | None:
        """``margin_rates`` compiled for this arm (``(q0, q1, rho0, rho1, masks) -> rates``).

        ``pairs=`` (keyword) takes other body pairs than the self pairs (with their masks;
        their levers are the self pairs', with the mesh term of refined capsules);
        ``index0=`` and ``index1=`` make motion e run from row ``index0[e]`` of ``q0``
        (and ``rho0``) to row ``index1[e]`` of ``q1`` (see ``ChainCapsules.margin_rates``).

        None where the kernels are NumPy or the chain is not all coordinate-axis
        revolute joints (see :func:`planner.cspace.motions.margin_rates`).
        """
        fast = self.kernels()
        if fast is not None and self._rates_for is not None and self._rates_for[0] is fast:
            return self._rates_for[1]
        if fast is None or not self.robot.chain.revolute[1:].all():
            return None
        bounds = motion_bounds(self.robot)
        extra = self._extra
        if extra is None:
            extra = np.zeros((self.robot.nq, len(self)))
            extra.setflags(write=False)

        def rates(q0: np.ndarray, q1: np.ndarray, rho0: np.ndarray | None,
                  rho1: np.ndarray | None, masks: np.ndarray,
                  chunk: int = 20000, pairs: np.ndarray | None = None,
                  index0: np.ndarray | None = None,
                  index1: np.ndarray | None = None) -> np.ndarray:
            pairs = self.self_pairs if pairs is None else pairs
            if index0 is not None or index1 is not None:  # motions between rows: no chunks
                r0 = bounds.axis_distances(q0) if rho0 is None else rho0
                r1 = bounds.axis_distances(q1) if rho1 is None else rho1
                return fast.margin_rates(q0, q1, r0, r1, bounds.lever_arms, bounds._after,
                                         self.capsule_of, extra, pairs, masks, index0, index1)
            out = []
            for lo in range(0, len(q0), chunk):  # the axis distances a chunk at a time
                sl = slice(lo, lo + chunk)
                r0 = bounds.axis_distances(q0[sl]) if rho0 is None else rho0[sl]
                r1 = bounds.axis_distances(q1[sl]) if rho1 is None else rho1[sl]
                out.append(fast.margin_rates(q0[sl], q1[sl], r0, r1, bounds.lever_arms,
                                             bounds._after, self.capsule_of, extra,
                                             pairs, masks))
            if not out:
                return np.zeros((0, len(self) + len(pairs)))
            return np.concatenate(out, axis=0)

        self._rates_for = (fast, rates)  # (for these kernels: asked for on every batch)
        return rates

    def motion_terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The motion-bound arrays of the compiled arm-pair terms (``ChainCapsules.pair_terms``).

        Returns:
            Which joints move which capsule (nq, K), the lever arms (nq, K) [m],
            ``after`` (nq, nq) and each body's capsule (B,).
        """
        mb = motion_bounds(self.robot)
        return mb._moves, mb.lever_arms, mb._after, self.capsule_of

    def pair_terms(self, other: ArmBodies) -> Callable | None:
        """:func:`pair_motion_terms` against ``other`` compiled, or None (kept per arm pair).

        ``f(a0, a1, b0, b1, clearance) -> (margin0, margin1, rate)``: see
        :meth:`planner.ssv.compiled.ChainCapsules.pair_terms`.
        """
        fast = self.kernels()
        hit = self._pair_terms.get(id(other))
        if hit is not None and hit[0] is other and hit[1] is fast:
            return hit[2]
        fn = None
        if isinstance(other, CapsuleBodies):
            kb = other.kernels()
            if (fast is not None and kb is not None and self.compiled_rates() is not None
                    and other.compiled_rates() is not None):
                fn = fast.pair_terms_for(kb, self.motion_terms(), other.motion_terms())
        if len(self._pair_terms) > 8:  # (other arms come and go: sweeps)
            self._pair_terms.clear()
        self._pair_terms[id(other)] = (other, fast, fn)  # (the other kept alive: ids stay)
        return fn

    def kernels(self) -> object | None:
        """The compiled placement of this arm (no obstacles), or None (NumPy)."""
        return self.compiled(_NO_OBSTACLES)

    def compiled(self, obstacles: Obstacles) -> object | None:
        """The compiled placement and distances for these obstacles, or None (NumPy)."""
        if kernel_backend() != "numba":
            return None
        cached = self._fused.get(id(obstacles))
        if cached is not None and cached[0] is obstacles:
            return cached[1]
        if len(self._fused) > 8:  # obstacle sets come and go (sweeps): keep the last few
            self._fused.clear()
        chain = self.robot.chain
        if np.any(chain.aligned[1:] < 0):
            self._fused[id(obstacles)] = (obstacles, None)
            return None
        from planner.ssv.compiled import ChainCapsules

        joints, a, b, r = self.robot._capsule_arrays
        spheres, capsules, rects = [], [], []
        for s in obstacles.shapes:
            if isinstance(s, Sphere):
                spheres.append([*s.center, s.radius])
            elif isinstance(s, Capsule):
                capsules.append([*s.a, *s.b, s.radius])
            else:
                rects.append([*s.center, *np.asarray(s.rotation).ravel(), *s.half_extents,
                              s.radius])
        fused = ChainCapsules(chain.parents, chain.idx_q, chain.aligned, chain.place_r,
                              chain.place_p, chain.base_r, chain.base_p, joints, a, b, r,
                              spheres, capsules, rects, self.self_pairs)
        self._fused[id(obstacles)] = (obstacles, fused)
        return fused

    def obstacle_distances(self, q: np.ndarray, obstacles: Obstacles) -> np.ndarray:
        """Distance of each capsule to the nearest obstacle, (N, K) [m]."""
        seg, radii = self.place(q)
        return obstacles.distances(seg, radii)

    def self_distances(self, q: np.ndarray) -> np.ndarray:
        """Distances of the self-collision pairs, (N, P) [m] (refined: see the class)."""
        q = np.atleast_2d(q)
        seg, radii = self.place(q)
        return self._self_distances(q, seg, radii)

    def _self_distances(self, q: np.ndarray, seg: np.ndarray, radii: np.ndarray) -> np.ndarray:
        d = pair_distances(seg, radii, seg, radii, self.self_pairs)
        if self._meshes is not None:
            self._refine(q, d)
        return d

    def _refine(self, q: np.ndarray, d: np.ndarray, skip: np.ndarray | None = None,
                stop_below: float | None = None, limit: np.ndarray | None = None) -> None:
        """Refine the capsule self-pair distances ``d`` (N, P) on the meshes, in place.

        Rows marked in ``skip`` are left as they are; with ``stop_below`` [m], a
        row's link pairs are refined closest first and no further once a refined
        value is below it, and a link pair that coal's contact test finds closer
        than ``stop_below`` (:meth:`LinkMeshes.within`) is not measured: its
        channels keep their capsule and hull values b, lower bounds. Measured, a
        channel would get ``max(b, d)`` with the pair's distance ``d <
        stop_below``, which is below ``stop_below`` exactly where b is: the same
        comparisons, the same row thrown away at the same channel. With
        ``limit`` (N, P) [m], a pair is refined only while below its entry (see
        :meth:`all_distances`).
        """
        below = self.refine_below
        upto = np.broadcast_to(below, d.shape) if limit is None else np.minimum(below, limit)
        low = d < upto
        need = low.any(axis=1)
        if skip is not None:
            need &= ~skip
        rows = np.flatnonzero(need)
        if not rows.size:
            return
        meshes, pairs, links, hulls = self._meshes, self.self_pairs, self._links, self._hulls
        rot, pos = self.robot.chain.joint_poses(q[rows])
        # the hulls first, every row's at once (each value is its row's and pair's alone)
        r_h, p_h = np.nonzero(low[rows] & hulls[None])
        if r_h.size:
            n_h = rows[r_h]
            h = meshes.hull_bounds(rot, pos, r_h, pairs[p_h, 0], pairs[p_h, 1])
            was = d[n_h, p_h]
            d[n_h, p_h] = np.where(h > was, h, was)  # (max(was, h), as the row loop took it)
        # then the meshes, in the rows that still need them
        still = (d[rows] < upto[rows]).any(axis=1)
        for r, n in zip(np.flatnonzero(still).tolist(), rows[still].tolist(), strict=True):
            row = d[n]
            cols = np.flatnonzero(row < upto[n])
            if stop_below is not None:  # the likeliest contact first
                cols = cols[np.argsort(row[cols], kind="stable")]
            # a link pair is measured exactly up to the largest limit of its channels here
            # (below: the refinement's threshold; with limits, a lower bound past them does)
            reach: dict[tuple[int, int], float] = {}
            for p in cols:
                key = (int(links[p, 0]), int(links[p, 1]))
                reach[key] = max(reach.get(key, -np.inf), float(upto[n, p]))
            done: dict[tuple[int, int], float] = {}
            for p in cols:
                key = (int(links[p, 0]), int(links[p, 1]))
                if key not in done:
                    if stop_below is not None and meshes.within(rot[r], pos[r], *key,
                                                                stop_below):
                        # closer than stop_below: not measured. Each channel keeps its
                        # bound b; max(b, d) with d < stop_below would be below
                        # stop_below exactly where b is, so the same row is thrown away
                        # at the same channel as when measured
                        done[key] = -np.inf
                    else:
                        done[key] = self._mesh_distance(rot[r], pos[r], key, below,
                                                        reach[key])
                row[p] = max(row[p], done[key])
                if stop_below is not None and row[p] < stop_below:
                    break  # in contact: the row is thrown away, the rest does not matter

    def _mesh_distance(self, rot: np.ndarray, pos: np.ndarray, key: tuple[int, int],
                       below: float, reach: float) -> float:
        """A link pair's mesh distance [m]: exact below ``below``, or a bound past ``reach``.

        With ``reach`` under ``below`` (floors), coal's contact test runs with a margin
        :data:`COLLIDE_SLACK` wider than ``reach``, so a pair it finds beyond that
        margin is surely beyond ``reach`` (coal's test is good to its GJK tolerance,
        1e-6 m): ``reach`` is then a lower bound; anything nearer is measured exactly,
        as without a reach.
        """
        meshes = self._meshes
        if reach >= below:
            return meshes.mesh_distance(rot, pos, *key, below)
        return min(meshes.mesh_distance(rot, pos, *key, min(below, reach + COLLIDE_SLACK)),
                   reach)

    def coal_objects(self, q: np.ndarray) -> list[list[Placed]]:
        """The capsules as coal objects, one row per configuration."""
        from planner.ssv.coal_backend import to_coal

        seg, radii = self.place(q)
        return [[to_coal(Capsule(s[0], s[1], float(r))) for s, r in zip(row, radii, strict=True)]
                for row in seg]


def _radius_levers(robot: Robot, capsules: np.ndarray) -> np.ndarray:
    """(nq, len(capsules)): each capsule's radius where a revolute joint moves it."""
    rev = np.zeros(robot.nq, dtype=bool)
    for j in range(1, robot.model.njoints):
        rev[robot.model.joints[j].idx_q] = robot.chain.revolute[j]
    moves = motion_bounds(robot).lever_arms[:, capsules] > 0
    return (moves & rev[:, None]) * robot.capsule_radii[capsules][None]


class MeshBodies(ArmBodies):
    """An arm's URDF collision objects (meshes, boxes, cylinders...) through coal."""

    model = "urdf"

    def __init__(self, robot: Robot) -> None:
        """Index the URDF's collision objects, their enclosing capsules and self pairs."""
        caps = robot.capsules
        geom = robot.geometry_model
        self._objects = list(geom.geometryObjects)
        names = tuple(g.name for g in self._objects)
        links = [robot.model.frames[g.parentFrame].name for g in self._objects]
        by_name = {c.name: k for k, c in enumerate(caps) if c.source == "urdf"}
        link_caps: dict[str, list[int]] = {}
        for k, c in enumerate(caps):
            if c.source == "fit":
                link_caps.setdefault(c.link, []).append(k)
        # the capsules that enclose each body: itself (a URDF capsule) or its
        # link's fitted capsules (which together contain every mesh triangle)
        self._enclosing = [[by_name[n]] if n in by_name else link_caps[lk]
                           for n, lk in zip(names, links, strict=True)]
        capsule_of = np.array([e[0] for e in self._enclosing], dtype=int)
        joints = np.array([g.parentJoint for g in self._objects], dtype=int)
        super().__init__(robot, names, joints, capsule_of, np.zeros((0, 2), dtype=int))
        self._links = links
        self.self_pairs = self._mesh_self_pairs()
        self.self_pairs.setflags(write=False)

    def joint_levers(self, q0: np.ndarray, q1: np.ndarray, rho0: np.ndarray | None = None,
                     rho1: np.ndarray | None = None) -> np.ndarray:
        """Per-joint bounds (E, nq, B) [m]: the largest over a body's enclosing capsules.

        A point of a body lies within one of its link's capsules, up to that
        capsule's radius off its core: it moves at most as that core does plus
        ``|dq_j| r`` per revolute joint moving it.
        """
        bounds = motion_bounds(self.robot)
        r0 = bounds.axis_distances(q0) if rho0 is None else rho0
        r1 = bounds.axis_distances(q1) if rho1 is None else rho1
        c = bounds.motion_levers(r0, r1, q1 - q0)  # (E, nq, K)
        extra = _radius_levers(self.robot, np.arange(len(self.robot.capsules)))
        c = c + np.abs(q1 - q0)[:, :, None] * extra[None]
        if all(len(e) == 1 for e in self._enclosing):
            return c[:, :, self.capsule_of]
        return np.stack([c[:, :, e].max(axis=2) for e in self._enclosing], axis=2)

    def place(self, q: np.ndarray) -> list[list[Placed]]:
        """The bodies at N configurations as coal (geometry, transform) rows."""
        q = np.atleast_2d(q)
        rot, pos = self.robot.chain.joint_poses(q)
        out = []
        for n in range(q.shape[0]):
            row = []
            for g, j in zip(self._objects, self.joints, strict=True):
                m = g.placement.homogeneous
                tf = coal.Transform3s()
                tf.setRotation(rot[n, j] @ m[:3, :3])
                tf.setTranslation(pos[n, j] + rot[n, j] @ m[:3, 3])
                row.append((g.geometry, tf))
            out.append(row)
        return out

    coal_objects = place

    def obstacle_distances(self, q: np.ndarray, obstacles: Obstacles) -> np.ndarray:
        """Distance of each body to the nearest obstacle, (N, B) [m]."""
        q = np.atleast_2d(q)
        out = np.full((q.shape[0], len(self)), np.inf)
        if not len(obstacles):
            return out
        obs = obstacles.coal_objects()
        for n, row in enumerate(self.place(q)):
            for b, (g, tf) in enumerate(row):
                out[n, b] = min(_coal_distance(g, tf, go, to) for go, to in obs)
        return out

    def self_distances(self, q: np.ndarray) -> np.ndarray:
        """Distances of the self-collision pairs, (N, P) [m]."""
        placed = self.place(q)
        out = np.empty((len(placed), len(self.self_pairs)))
        for n, row in enumerate(placed):
            for p, (i, k) in enumerate(self.self_pairs):
                out[n, p] = _coal_distance(*row[i], *row[k])
        return out

    def _mesh_self_pairs(self) -> np.ndarray:
        """Body pairs checked for self-collision.

        Fitted arms: every pair of objects of two links that
        :func:`planner.world.self_pairs.self_collision_matrix` checks. URDF
        capsule arms (each object is a capsule): the capsule pairs of
        :func:`planner.world.self_pairs.self_collision_pairs`, as in the
        capsule model.
        """
        n = len(self)
        if fitted(self.robot):
            mat = self_collision_matrix(self.robot)
            links = self._links
            out = [(i, k) for i in range(n) for k in range(i + 1, n)
                   if mat.is_checked(links[i], links[k])]
        else:
            caps = {tuple(p) for p in self_collision_pairs(self.robot).tolist()}
            cap = self.capsule_of
            out = [(i, k) for i in range(n) for k in range(i + 1, n)
                   if (min(cap[i], cap[k]), max(cap[i], cap[k])) in caps]
        return np.array(out, dtype=int).reshape(-1, 2)


#: Collision models an arm can be planned with, and their implementations.
BODY_MODELS: dict[str, type[ArmBodies]] = {"capsules": CapsuleBodies, "urdf": MeshBodies}

_BODIES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def arm_bodies(robot: Robot, model: str = "capsules") -> ArmBodies:
    """The (cached) bodies of an arm instance in a collision model.

    Args:
        robot: The arm.
        model: A key of :data:`BODY_MODELS` (``"capsules"`` or ``"urdf"``).

    Raises:
        PlannerError: An unknown model.
    """
    if model not in BODY_MODELS:
        raise PlannerError(
            f"collision model must be one of {', '.join(BODY_MODELS)}, got {model!r}"
        )
    per = _BODIES.setdefault(robot, {})
    if model not in per:
        per[model] = BODY_MODELS[model](robot)
    return per[model]


def sum_over_joints(levers: np.ndarray) -> np.ndarray:
    """Levers (E, nq, B) [m] summed over the joints, one addition after the other, (E, B) [m].

    In joint order, as the compiled rates add (NumPy's ``sum`` adds eight or more
    terms pairwise where B is one): the rates' reference.
    """
    out = levers[:, 0].copy()
    for j in range(1, levers.shape[1]):
        out += levers[:, j]
    return out


def as_bodies(arm: Robot | ArmBodies) -> ArmBodies:
    """An arm's bodies: itself if already :class:`ArmBodies`, else its capsules."""
    return arm if isinstance(arm, ArmBodies) else arm_bodies(arm, "capsules")


def bodies_distances(a: ArmBodies, qa: np.ndarray, b: ArmBodies, qb: np.ndarray) -> np.ndarray:
    """Distances of every body pair of two arms at N configuration pairs, (N, Ba * Bb) [m]."""
    if isinstance(a, CapsuleBodies) and isinstance(b, CapsuleBodies):
        sa, ra = a.place(qa)
        sb, rb = b.place(qb)
        return pair_distances(sa, ra, sb, rb)
    pa, pb = a.coal_objects(qa), b.coal_objects(qb)
    out = np.empty((len(pa), len(a) * len(b)))
    for n, (row_a, row_b) in enumerate(zip(pa, pb, strict=True)):
        out[n] = [_coal_distance(*x, *y) for x in row_a for y in row_b]
    return out


def pair_motion_terms(a: ArmBodies, a0: np.ndarray, a1: np.ndarray, b: ArmBodies,
                      b0: np.ndarray, b1: np.ndarray,
                      clearance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The margins and rates of :func:`pair_motions_free` for motion pairs, in one compiled call.

    Row e: arm a moves ``a0[e] -> a1[e]`` while b moves ``b0[e] -> b1[e]``. The
    values of :func:`bodies_distances` minus ``clearance`` at both ends and of the
    two arms' :meth:`~ArmBodies.body_rates` (their axis distances from
    :meth:`~planner.world.motion_bound.MotionBounds.axis_distances`) summed over the
    body pairs, bit for bit, computed row by row in one loop
    (:meth:`planner.ssv.compiled.ChainCapsules.pair_terms`) instead of a
    placement, a distance and a rate call per arm.

    Args:
        a: Arm a's bodies.
        a0: Its start configurations (E, nq_a) [rad].
        a1: Its end configurations (E, nq_a) [rad].
        b: Arm b's bodies.
        b0: Its start configurations (E, nq_b) [rad].
        b1: Its end configurations (E, nq_b) [rad].
        clearance: Least distance between the arms [m].

    Returns:
        ``(margin0, margin1, rate)``, each (E, Ba * Bb) [m]; None unless both arms are
        capsules with compiled kernels and rates (the caller computes them one by one).
    """
    if not (isinstance(a, CapsuleBodies) and isinstance(b, CapsuleBodies)):
        return None
    fn = a.pair_terms(b)
    return None if fn is None else fn(a0, a1, b0, b1, clearance)


def pair_motions_free(a: ArmBodies, a0: np.ndarray, a1: np.ndarray, b: ArmBodies,
                      b0: np.ndarray, b1: np.ndarray, margin0: np.ndarray,
                      margin1: np.ndarray, rate: np.ndarray, clearance: float,
                      max_depth: int = 10) -> np.ndarray:
    """Whether arm a moving ``a0 -> a1`` while b moves ``b0 -> b1`` is certified clear, (E,).

    Both arms move linearly in joint space over one parameter; the certificate
    of :func:`planner.world.certify_motions` on :func:`bodies_distances` minus
    ``clearance``. Two capsule arms with compiled kernels run it in the
    compiled loop (:meth:`planner.ssv.compiled.ChainCapsules.certify_pair`, the
    same decisions).

    Args:
        a: Arm a's bodies.
        a0: Its start configurations (E, nq_a) [rad].
        a1: Its end configurations (E, nq_a) [rad] (equal to ``a0``: at rest).
        b: Arm b's bodies.
        b0: Its start configurations (E, nq_b) [rad].
        b1: Its end configurations (E, nq_b) [rad].
        margin0: Margins at the starts, (E, Ba * Bb) [m].
        margin1: Margins at the ends, (E, Ba * Bb) [m].
        rate: Displacement bounds of the margins over the motion, (E, Ba * Bb) [m].
        clearance: Least distance between the arms [m].
        max_depth: Bisection depth.
    """
    ka = a.kernels() if isinstance(a, CapsuleBodies) else None
    kb = b.kernels() if isinstance(b, CapsuleBodies) else None
    if ka is not None and kb is not None:
        return ka.certify_pair(kb, a0, a1, b0, b1, margin0, margin1, rate, clearance, max_depth)
    da, db = a1 - a0, b1 - b0

    def margins(idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        return bodies_distances(a, a0[idx] + s[:, None] * da[idx],
                                b, b0[idx] + s[:, None] * db[idx]) - clearance

    return certify_motions(margin0, margin1, rate, margins, max_depth=max_depth).free


def _coal_distance(g0: object, t0: object, g1: object, t1: object) -> float:
    return float(coal.distance(g0, t0, g1, t1, _REQ, coal.DistanceResult()))


_REQ = coal.DistanceRequest()
_REQ.gjk_tolerance = 1e-10
