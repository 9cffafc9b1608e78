"""The collision bodies of an arm (capsules or URDF geometry) and their distances.

Everything is batched: configurations along the first axes, bodies along
the last, and the SSV distance kernels of :mod:`planner.ssv` run once per
obstacle (or once for all capsule pairs) over the whole batch.
"""

from __future__ import annotations

import weakref

import coal
import numpy as np

from planner.errors import PlannerError
from planner.ssv import Capsule
from planner.world.capsule_distances import pair_distances
from planner.world.obstacles import Obstacles
from robots import Robot

__all__ = [
    "BODY_MODELS",
    "ArmBodies",
    "arm_bodies",
    "as_bodies",
    "bodies_distances",
    "self_collision_pairs",
    "self_pair_masks",
]


_SELF_PAIRS: dict[tuple, np.ndarray] = {}


def self_collision_pairs(robot: Robot, *, samples: int = 400, always: float = 0.95) -> np.ndarray:
    """Capsule pairs of one arm checked for self-collision, shape (P, 2).

    Starts from :attr:`robots.Robot.self_pair_candidates` (no capsules on the
    same or adjacent joints) and drops, like an SRDF's ``Default``/``Never``
    entries made by a setup assistant, the pairs that touch in at least
    ``always`` of ``samples`` random configurations (deterministic seed):
    links that meet by construction, such as those sharing a wrist centre.
    Computed once per arm description.
    """
    key = (str(robot.urdf_path), robot.ee_frame, len(robot.capsules), samples, always)
    hit = _SELF_PAIRS.get(key)
    if hit is not None:
        return hit
    cand = robot.self_pair_candidates
    if len(cand):
        rng = np.random.default_rng(12345)
        qs = rng.uniform(robot.lower, robot.upper, size=(samples, robot.nq))
        seg, radii = robot.capsules_in_world(qs)
        d = pair_distances(seg, radii, seg, radii, cand)
        cand = cand[np.mean(d <= 0.0, axis=0) < always]
    out = np.array(cand, dtype=int).reshape(-1, 2)
    out.setflags(write=False)
    _SELF_PAIRS[key] = out
    return out


_MASKS: dict[tuple, np.ndarray] = {}


def self_pair_masks(robot: Robot, pairs: np.ndarray) -> np.ndarray:
    """Which joints change the distance of each self-collision pair, (2, nq, P).

    A joint that moves both capsules of a pair moves them rigidly together and
    does not change their distance, so only the joints on the chain between
    the two capsules count: for capsules i (joint Ji) and k (joint Jk),
    ``masks[1][:, p]`` marks the joints that move k but not i (they act on k),
    ``masks[0][:, p]`` those that move i but not k.
    """
    key = (str(robot.urdf_path), robot.ee_frame, np.asarray(pairs).tobytes())
    hit = _MASKS.get(key)
    if hit is not None:
        return hit
    model = robot.model
    anc = []
    for c in robot.capsules:
        mask = np.zeros(robot.nq, dtype=bool)
        j = c.joint
        while j > 0:
            mask[model.joints[j].idx_q] = True
            j = model.parents[j]
        anc.append(mask)
    out = np.zeros((2, robot.nq, len(pairs)))
    for p, (i, k) in enumerate(np.asarray(pairs)):
        out[0, :, p] = anc[i] & ~anc[k]
        out[1, :, p] = anc[k] & ~anc[i]
    out.setflags(write=False)
    _MASKS[key] = out
    return out


#: Collision models an arm can be planned with.
BODY_MODELS = ("capsules", "urdf")


class ArmBodies:
    """The collision bodies of one arm: its capsules, or its URDF's own geometry.

    ``"capsules"`` (default) uses :attr:`robots.Robot.capsules` (the URDF's
    capsules, or capsules fitted to its meshes) with the vectorised SSV
    distances of :mod:`planner.ssv`. ``"urdf"`` uses the URDF's collision
    objects (meshes, boxes, cylinders...) through coal, one pair at a time:
    exact for the URDF geometry, and much slower. Either way the certified
    motion check bounds a body's motion by that of the capsule of its link,
    which encloses it (fitted capsules contain every mesh vertex).

    Args:
        robot: The arm.
        model: ``"capsules"`` or ``"urdf"``.
    """

    def __init__(self, robot: Robot, model: str = "capsules") -> None:
        """Index the bodies and their self-collision pairs."""
        if model not in BODY_MODELS:
            raise PlannerError(
                f"collision model must be one of {', '.join(BODY_MODELS)}, got {model!r}"
            )
        self.robot = robot
        self.model = model
        caps = robot.capsules
        if model == "capsules":
            self.names = tuple(c.name for c in caps)
            self.capsule_of = np.arange(len(caps))
            self.joints = np.array([c.joint for c in caps], dtype=int)
            self.self_pairs = self_collision_pairs(robot)
            self._objects: list = []
        else:
            geom = robot.geometry_model
            self._objects = list(geom.geometryObjects)
            self.names = tuple(g.name for g in self._objects)
            self.joints = np.array([g.parentJoint for g in self._objects], dtype=int)
            links = [robot.model.frames[g.parentFrame].name for g in self._objects]
            by_name = {c.name: k for k, c in enumerate(caps) if c.source == "urdf"}
            link_cap = {c.link: k for k, c in enumerate(caps) if c.source == "fit"}
            # the capsule that encloses each body: itself (a URDF capsule) or
            # its link's fitted capsule (which contains every mesh vertex)
            self.capsule_of = np.array(
                [by_name[n] if n in by_name else link_cap[lk]
                 for n, lk in zip(self.names, links, strict=True)], dtype=int)
            self.self_pairs = _urdf_self_pairs(self, links)
        self.self_pairs.setflags(write=False)

    def __len__(self) -> int:
        """Number of bodies."""
        return len(self.names)

    def joint_levers(self, q0: np.ndarray, q1: np.ndarray, rho0: np.ndarray | None = None,
                     rho1: np.ndarray | None = None) -> np.ndarray:
        """Per-joint bounds (E, nq, B) [m] on how far each body moves during q0 -> q1.

        :meth:`robots.Robot.motion_levers` bounds the motion of each capsule's
        core segment. A capsule body is that segment swept by its radius, so
        its distances change no faster. A URDF body lies *within* its capsule,
        up to the radius away from the core, so a revolute joint moves it by
        up to ``|dq_j| * radius`` more.
        """
        robot = self.robot
        r0 = robot.axis_distances(q0) if rho0 is None else rho0
        r1 = robot.axis_distances(q1) if rho1 is None else rho1
        c = robot.motion_levers(r0, r1, q1 - q0)[:, :, self.capsule_of]
        if self.model == "urdf":
            c = c + np.abs(q1 - q0)[:, :, None] * self._radius_levers[None]
        return c

    @property
    def _radius_levers(self) -> np.ndarray:
        """(nq, B): the enclosing capsule's radius where a revolute joint moves the body."""
        robot = self.robot
        rev = np.zeros(robot.nq, dtype=bool)
        for j in range(1, robot.model.njoints):
            rev[robot.model.joints[j].idx_q] = robot.chain.revolute[j]
        moves = robot.lever_arms[:, self.capsule_of] > 0
        return (moves & rev[:, None]) * robot.capsule_radii[self.capsule_of][None]

    @property
    def fixed(self) -> np.ndarray:
        """Which bodies never move (attached to the base)."""
        return self.joints == 0

    def place(self, q: np.ndarray) -> object:
        """The bodies at N configurations (an opaque value for the distance functions)."""
        q = np.atleast_2d(q)
        if self.model == "capsules":
            return self.robot.capsules_in_world(q)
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

    def all_distances(self, q: np.ndarray, obstacles: Obstacles) -> np.ndarray:
        """Obstacle distances (N, B) then self-pair distances (N, P), one placement."""
        q = np.atleast_2d(q)
        if self.model == "capsules":
            seg, radii = self.robot.capsules_in_world(q)
            return np.concatenate([obstacles.distances(seg, radii),
                                   pair_distances(seg, radii, seg, radii, self.self_pairs)],
                                  axis=1)
        return np.concatenate([self.obstacle_distances(q, obstacles),
                               self.self_distances(q)], axis=1)

    def obstacle_distances(self, q: np.ndarray, obstacles: Obstacles) -> np.ndarray:
        """Distance of each body to the nearest obstacle, (N, B) [m]."""
        q = np.atleast_2d(q)
        if self.model == "capsules":
            seg, radii = self.robot.capsules_in_world(q)
            return obstacles.distances(seg, radii)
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
        q = np.atleast_2d(q)
        if self.model == "capsules":
            seg, radii = self.robot.capsules_in_world(q)
            return pair_distances(seg, radii, seg, radii, self.self_pairs)
        placed = self.place(q)
        out = np.empty((q.shape[0], len(self.self_pairs)))
        for n, row in enumerate(placed):
            for p, (i, k) in enumerate(self.self_pairs):
                out[n, p] = _coal_distance(*row[i], *row[k])
        return out


_BODIES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def arm_bodies(robot: Robot, model: str = "capsules") -> ArmBodies:
    """The (cached) :class:`ArmBodies` of an arm instance."""
    per = _BODIES.setdefault(robot, {})
    if model not in per:
        per[model] = ArmBodies(robot, model)
    return per[model]


def as_bodies(arm: Robot | ArmBodies) -> ArmBodies:
    """An arm's bodies: itself if already :class:`ArmBodies`, else its capsules."""
    return arm if isinstance(arm, ArmBodies) else arm_bodies(arm, "capsules")


def bodies_distances(a: ArmBodies, qa: np.ndarray, b: ArmBodies, qb: np.ndarray) -> np.ndarray:
    """Distances of every body pair of two arms at N configuration pairs, (N, Ba * Bb) [m]."""
    if a.model == "capsules" and b.model == "capsules":
        sa, ra = a.place(qa)
        sb, rb = b.place(qb)
        return pair_distances(sa, ra, sb, rb)
    pa, pb = _as_coal(a, qa), _as_coal(b, qb)
    out = np.empty((len(pa), len(a) * len(b)))
    for n, (row_a, row_b) in enumerate(zip(pa, pb, strict=True)):
        out[n] = [_coal_distance(*x, *y) for x in row_a for y in row_b]
    return out


def _as_coal(bodies: ArmBodies, q: np.ndarray) -> list:
    if bodies.model == "urdf":
        return bodies.place(q)
    from planner.ssv.coal_backend import to_coal

    seg, radii = bodies.place(q)
    return [[to_coal(Capsule(s[0], s[1], float(r))) for s, r in zip(row, radii, strict=True)]
            for row in seg]


def _coal_distance(g0: object, t0: object, g1: object, t1: object) -> float:
    return float(coal.distance(g0, t0, g1, t1, _REQ, coal.DistanceResult()))


_REQ = coal.DistanceRequest()
_REQ.gjk_tolerance = 1e-10


def _urdf_self_pairs(bodies: ArmBodies, links: list[str], samples: int = 200,
                     always: float = 0.95) -> np.ndarray:
    """Self pairs of URDF bodies.

    The capsule candidates mapped to bodies, minus the pairs in contact in at
    least ``always`` of ``samples`` configurations.
    """
    robot = bodies.robot
    cand_caps = {tuple(p) for p in robot.self_pair_candidates.tolist()}
    cap = bodies.capsule_of
    cand = [(i, k) for i in range(len(links)) for k in range(i + 1, len(links))
            if (min(cap[i], cap[k]), max(cap[i], cap[k])) in cand_caps]
    if not cand:
        return np.zeros((0, 2), dtype=int)
    rng = np.random.default_rng(12345)
    qs = rng.uniform(robot.lower, robot.upper, size=(samples, robot.nq))
    placed = bodies.place(qs)
    keep = []
    for i, k in cand:
        hits = sum(_coal_distance(*row[i], *row[k]) <= 0.0 for row in placed)
        if hits < always * samples:
            keep.append((i, k))
    return np.array(keep, dtype=int).reshape(-1, 2)
