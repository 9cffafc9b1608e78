"""The collision bodies of an arm, in one of two models, and their distances.

:class:`ArmBodies` is the interface the planner uses; an arm's bodies are
either its capsules (:class:`CapsuleBodies`: the SSV kernels of
:mod:`planner.ssv`, batched over configurations) or its URDF's own collision
geometry (:class:`MeshBodies`: meshes, boxes, cylinders through coal, one
pair at a time: exact for the URDF geometry, and much slower). Either way the
certified motion check bounds a body's motion by that of the capsule of its
link, which encloses it (fitted capsules contain every mesh vertex).
"""

from __future__ import annotations

import weakref
from abc import ABC, abstractmethod

import coal
import numpy as np

from planner.errors import PlannerError
from planner.ssv import Capsule
from planner.world.capsule_distances import pair_distances
from planner.world.motion_bound import motion_bounds
from planner.world.obstacles import Obstacles
from planner.world.self_pairs import self_collision_pairs, self_pair_masks
from robots import Robot

__all__ = [
    "BODY_MODELS",
    "ArmBodies",
    "CapsuleBodies",
    "MeshBodies",
    "arm_bodies",
    "as_bodies",
    "bodies_distances",
    "self_collision_pairs",
    "self_pair_masks",
]

#: Coal geometry placed in the world: (geometry, transform).
Placed = tuple[object, object]


class ArmBodies(ABC):
    """The collision bodies of one arm.

    Attributes:
        robot: The arm.
        model: ``"capsules"`` or ``"urdf"`` (the key in :data:`BODY_MODELS`).
        names: Body names.
        joints: The joint that carries each body (0: the base).
        capsule_of: Index of the capsule that encloses each body.
        self_pairs: Body index pairs checked for self-collision, (P, 2).
    """

    model: str

    def __init__(self, robot: Robot, names: tuple[str, ...], joints: np.ndarray,
                 capsule_of: np.ndarray, self_pairs: np.ndarray) -> None:
        """Keep the index arrays (read-only)."""
        self.robot = robot
        self.names = names
        self.joints = joints
        self.capsule_of = capsule_of
        self.self_pairs = np.array(self_pairs, dtype=int).reshape(-1, 2)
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
        capsule that encloses it, plus :meth:`_extra_levers`.
        """
        bounds = motion_bounds(self.robot)
        r0 = bounds.axis_distances(q0) if rho0 is None else rho0
        r1 = bounds.axis_distances(q1) if rho1 is None else rho1
        c = bounds.motion_levers(r0, r1, q1 - q0)[:, :, self.capsule_of]
        return self._extra_levers(c, q1 - q0)

    def _extra_levers(self, levers: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Bodies that are their capsule move as its core does: nothing to add."""
        return levers

    def all_distances(self, q: np.ndarray, obstacles: Obstacles) -> np.ndarray:
        """Obstacle distances (N, B) then self-pair distances (N, P) [m]."""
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
    """An arm's capsules (:attr:`robots.Robot.capsules`) with the batched SSV kernels."""

    model = "capsules"

    def __init__(self, robot: Robot) -> None:
        """Index the capsules and their self-collision pairs."""
        caps = robot.capsules
        super().__init__(robot, tuple(c.name for c in caps),
                         np.array([c.joint for c in caps], dtype=int),
                         np.arange(len(caps)), self_collision_pairs(robot))

    def place(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Capsule end points (N, K, 2, 3) [m] and radii (K,) [m] at N configurations."""
        return self.robot.capsules_in_world(np.atleast_2d(q))

    def all_distances(self, q: np.ndarray, obstacles: Obstacles) -> np.ndarray:
        """Obstacle then self-pair distances from one placement, (N, B + P) [m]."""
        seg, radii = self.place(q)
        return np.concatenate([obstacles.distances(seg, radii),
                               pair_distances(seg, radii, seg, radii, self.self_pairs)], axis=1)

    def obstacle_distances(self, q: np.ndarray, obstacles: Obstacles) -> np.ndarray:
        """Distance of each capsule to the nearest obstacle, (N, K) [m]."""
        seg, radii = self.place(q)
        return obstacles.distances(seg, radii)

    def self_distances(self, q: np.ndarray) -> np.ndarray:
        """Distances of the self-collision pairs, (N, P) [m]."""
        seg, radii = self.place(q)
        return pair_distances(seg, radii, seg, radii, self.self_pairs)

    def coal_objects(self, q: np.ndarray) -> list[list[Placed]]:
        """The capsules as coal objects, one row per configuration."""
        from planner.ssv.coal_backend import to_coal

        seg, radii = self.place(q)
        return [[to_coal(Capsule(s[0], s[1], float(r))) for s, r in zip(row, radii, strict=True)]
                for row in seg]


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
        link_cap = {c.link: k for k, c in enumerate(caps) if c.source == "fit"}
        # the capsule that encloses each body: itself (a URDF capsule) or
        # its link's fitted capsule (which contains every mesh vertex)
        capsule_of = np.array([by_name[n] if n in by_name else link_cap[lk]
                               for n, lk in zip(names, links, strict=True)], dtype=int)
        joints = np.array([g.parentJoint for g in self._objects], dtype=int)
        super().__init__(robot, names, joints, capsule_of, np.zeros((0, 2), dtype=int))
        self.self_pairs = self._mesh_self_pairs()
        self.self_pairs.setflags(write=False)

    def _extra_levers(self, levers: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """A body lies within its capsule, up to the radius off the core: add |dq_j| r."""
        return levers + np.abs(dq)[:, :, None] * self._radius_levers[None]

    @property
    def _radius_levers(self) -> np.ndarray:
        """(nq, B): the enclosing capsule's radius where a revolute joint moves the body."""
        robot = self.robot
        rev = np.zeros(robot.nq, dtype=bool)
        for j in range(1, robot.model.njoints):
            rev[robot.model.joints[j].idx_q] = robot.chain.revolute[j]
        moves = motion_bounds(robot).lever_arms[:, self.capsule_of] > 0
        return (moves & rev[:, None]) * robot.capsule_radii[self.capsule_of][None]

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

    def _mesh_self_pairs(self, samples: int = 200, always: float = 0.95) -> np.ndarray:
        """The capsule candidates mapped to bodies, minus pairs touching in ``always`` of them."""
        robot = self.robot
        cand_caps = {tuple(p) for p in robot.self_pair_candidates.tolist()}
        cap = self.capsule_of
        n = len(self)
        cand = [(i, k) for i in range(n) for k in range(i + 1, n)
                if (min(cap[i], cap[k]), max(cap[i], cap[k])) in cand_caps]
        if not cand:
            return np.zeros((0, 2), dtype=int)
        rng = np.random.default_rng(12345)
        qs = rng.uniform(robot.lower, robot.upper, size=(samples, robot.nq))
        placed = self.place(qs)
        keep = []
        for i, k in cand:
            hits = sum(_coal_distance(*row[i], *row[k]) <= 0.0 for row in placed)
            if hits < always * samples:
                keep.append((i, k))
        return np.array(keep, dtype=int).reshape(-1, 2)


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


def _coal_distance(g0: object, t0: object, g1: object, t1: object) -> float:
    return float(coal.distance(g0, t0, g1, t1, _REQ, coal.DistanceResult()))


_REQ = coal.DistanceRequest()
_REQ.gjk_tolerance = 1e-10
