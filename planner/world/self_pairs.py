"""Which pairs of an arm's own bodies are checked for self-collision, and which joints move them.

Arms whose capsules are fitted to the URDF's meshes (``source == "fit"``)
get their pairs the way MoveIt's setup assistant picks them, judged on the
URDF's own collision geometry through coal, never on the (larger) capsules.
A pair of links is *not* checked when it is

* ``Adjacent``: on the same joint, or on a joint and the nearest joint above
  it that carries geometry (they meet at the joint by construction);
* ``Default``: in collision at the default configuration
  (:meth:`robots.Robot.neutral`);
* ``Always``: in collision in at least 95 % of :data:`SAMPLES` random
  configurations inside the joint limits (fixed seed);
* ``Never``: never closer than :data:`NEVER_MARGIN` (the default clearance)
  in all of them;
* ``SRDF``: disabled by the arm's own SRDF (:attr:`robots.Robot.srdf_path`).

The arm's own SRDF wins: its ``<disable_collisions>`` pairs are never
checked and its ``<enable_collisions>`` pairs always are, whatever the
sample says. :func:`self_collision_srdf` writes the result as an SRDF the
user can read, and copy into the arm's SRDF to override. It is computed once
per arm description and process (about a second for a six-joint arm: the
capsules and convex hulls answer most samples, the meshes only the close ones).

Arms modelled by URDF capsules (the built-in arms) keep the capsule rule of
:func:`self_collision_pairs`: their geometry *is* the capsules.

:class:`LinkMeshes` is the machinery both here and in
:class:`planner.world.bodies.CapsuleBodies` (which checks the chosen pairs on
the meshes where the capsules cannot tell): each link's URDF collision objects
and the convex hulls recorded with its fitted capsules, placed by the chain's
joint poses, with coal distances between two links.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

import coal
import numpy as np

from planner.ssv.batch import kernel_backend
from planner.world.capsule_distances import pair_distances
from robots import Robot, URDFError

if TYPE_CHECKING:
    from planner.ssv.convex import MeshPieces

__all__ = [
    "NEVER_MARGIN",
    "SAMPLES",
    "LinkMeshes",
    "SelfCollisionMatrix",
    "adopt_matrix",
    "fitted",
    "link_meshes",
    "matrix_fits",
    "matrix_from_json",
    "matrix_json",
    "self_collision_matrix",
    "self_collision_pairs",
    "self_collision_srdf",
    "self_pair_masks",
]

#: Random configurations the link pairs of a fitted arm are judged on (MoveIt's default).
SAMPLES = 10_000
#: Share of those in collision from which a pair is ``Always`` in collision.
ALWAYS = 0.95
#: A pair is ``Never`` in collision when its meshes stay farther apart than this [m].
NEVER_MARGIN = 0.005
#: Seed of the sample (deterministic).
SEED = 12345
#: Contact test: distances are measured exactly below this [m] (a positive
#: security margin keeps "no contact" apart from a lower bound of 0).
_TOUCH = 1e-9
#: GJK's tolerance on a convex hull distance, taken off it to keep a lower bound [m].
GJK_SLACK = 1e-7
#: Two meshes are left out of coal's contact test with margin m when their convex pieces
#: are certified farther apart than m plus this [m]: a hundred times the test's tolerance
#: (its GJK's, 1e-6 m), so the test would surely find them apart.
PIECES_SLACK = 1e-4

_REQ = coal.DistanceRequest()
_REQ.gjk_tolerance = 1e-10


def fitted(robot: Robot) -> bool:
    """True when the arm's capsules are fitted to its URDF geometry (not URDF capsules)."""
    return any(c.source == "fit" for c in robot.capsules)


# -- the URDF geometry by link ------------------------------------------------------------


def _convex(points: np.ndarray | None) -> coal.ConvexBase | None:
    """A coal polytope of the hull of ``points``, or None.

    None for no points and for a flat hull, which coal's Qhull call does not survive.
    """
    if points is None or len(points) < 4:
        return None
    pts = np.asarray(points, dtype=float)
    centred = pts - pts.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if not sv[-1] > 1e-9 * max(float(sv[0]), 1e-300):
        return None
    vec = coal.StdVec_Vec3s()
    vec.extend(list(pts))
    return coal.Convex.convexHull(vec, False, "")


def _contact_request(margin: float) -> coal.CollisionRequest:
    """The request of coal's contact test: ``margin`` [m] as its security margin, else defaults."""
    req = coal.CollisionRequest()
    req.security_margin = margin
    return req


def _object_pieces(geometry: object, placement: np.ndarray) -> MeshPieces | None:
    """A collision object's convex pieces in its joint's frame, or None when it is no mesh."""
    if not hasattr(geometry, "num_tris") or not geometry.num_tris:
        return None
    from planner.ssv.convex import mesh_pieces

    vertices = np.asarray(geometry.vertices(), dtype=float)
    tris = np.array([[t[0], t[1], t[2]] for t in
                     (geometry.tri_indices(i) for i in range(geometry.num_tris))],
                    dtype=np.int64)
    return mesh_pieces(vertices @ placement[:3, :3].T + placement[:3, 3], tris)


def _apart(pa: MeshPieces | None, pb: MeshPieces | None, rot_a: np.ndarray, pos_a: np.ndarray,
           rot_b: np.ndarray, pos_b: np.ndarray, threshold: float) -> bool:
    """Whether two objects' pieces are certified ``threshold`` [m] apart (False: no pieces)."""
    if pa is None or pb is None:
        return False
    from planner.ssv.convex import pieces_apart  # (compiled: numba loads on first use)

    return pieces_apart(rot_a, pos_a, pa, rot_b, pos_b, pb, threshold)


def _placed(rot: np.ndarray, pos: np.ndarray, m: np.ndarray | None) -> coal.Transform3s:
    if m is None:
        return coal.Transform3s(rot, pos)
    return coal.Transform3s(rot @ m[:3, :3], pos + rot @ m[:3, 3])


class LinkMeshes:
    """An arm's URDF collision objects grouped by link, and its capsules' hulls.

    Attributes:
        links: Names of the links with collision objects (first appearance).
        joints: The joint carrying each link, (L,).
        capsule_link: The link (index into ``links``) of each capsule, (K,).
        hulls: Each capsule's convex hull (:attr:`robots.LinkCapsule.hull`)
            as a coal polytope in its joint frame, or None.
    """

    def __init__(self, robot: Robot) -> None:
        """Group the objects; build the hull polytopes."""
        model = robot.model
        objs: dict[str, list[tuple[object, np.ndarray, int]]] = {}
        for g in robot.geometry_model.geometryObjects:
            f = g.parentFrame
            link = model.frames[f].name if 0 <= f < model.nframes else model.names[g.parentJoint]
            objs.setdefault(link, []).append(
                (g.geometry, g.placement.homogeneous.copy(), int(g.parentJoint)))
        self.links = tuple(objs)
        self._objects = [objs[name] for name in self.links]
        self.joints = np.array([o[0][2] for o in self._objects], dtype=int)
        caps = robot.capsules
        self.capsule_link = np.array([self.links.index(c.link) for c in caps], dtype=int)
        self._cap_joint = np.array([c.joint for c in caps], dtype=int)
        self.hulls = [_convex(c.hull) for c in caps]
        self._mesh_pieces: list[list[MeshPieces | None]] | None = None

    def mesh_distance(self, rot: np.ndarray, pos: np.ndarray, a: int, b: int,
                      below: float = math.inf) -> float:
        """Coal distance [m] between links ``a`` and ``b`` (all their objects).

        Args:
            rot: Joint rotations of one configuration, (J, 3, 3).
            pos: Joint positions, (J, 3) [m].
            a: Link index.
            b: Link index.
            below: Exact only below this [m]: two objects that coal's collision
                test (with this security margin) finds farther apart count as
                ``below``, a lower bound, and are not measured. Two meshes whose
                convex pieces are certified :data:`PIECES_SLACK` farther apart
                than that are not even tested: the test would find them apart, so
                the value is the same (see :meth:`_object_pairs`).

        Returns:
            The distance when it is below ``below``, else a lower bound of at
            least ``below``.
        """
        best = math.inf
        req = _contact_request(below) if math.isfinite(below) else None
        for ga, ta, gb, tb in self._object_pairs(rot, pos, a, b, below):
            if ga is None or (req is not None
                              and not coal.collide(ga, ta, gb, tb, req, coal.CollisionResult())):
                best = min(best, below)
                continue
            d = float(coal.distance(ga, ta, gb, tb, _REQ, coal.DistanceResult()))
            best = min(best, d)
        return best

    def within(self, rot: np.ndarray, pos: np.ndarray, a: int, b: int, margin: float) -> bool:
        """Whether links ``a`` and ``b`` come closer than ``margin`` [m] (coal's contact test).

        The contact test of :meth:`mesh_distance` with ``below=margin`` (the same
        request), without measuring: True when any two of their objects are in
        contact with that security margin, that is, when their distance is below
        ``margin`` (to the test's tolerance: :meth:`mesh_distance` measures a pair
        that passes it, so the two agree there).
        Several times cheaper than the distance where they are in contact: the
        test stops at the first pair of triangles it finds.
        """
        req = _contact_request(margin)
        return any(ga is not None and coal.collide(ga, ta, gb, tb, req, coal.CollisionResult())
                   for ga, ta, gb, tb in self._object_pairs(rot, pos, a, b, margin))

    def _object_pairs(self, rot: np.ndarray, pos: np.ndarray, a: int, b: int,
                      apart: float = math.inf) -> Iterator[tuple]:
        """Every (object of ``a``, its placement, object of ``b``, its placement), placed.

        With a finite ``apart`` >= 0 [m] and the compiled kernels, a pair of meshes whose
        convex pieces (:mod:`planner.ssv.convex`, slabs of each mesh) are certified
        farther apart than ``apart`` + :data:`PIECES_SLACK` comes as ``(None, None,
        None, None)``, unplaced: coal's contact test with margin ``apart`` would find
        them apart (it is good to its GJK tolerance, 1e-6 m).
        """
        objects_a, objects_b = self._objects[a], self._objects[b]
        pieces = (self._pieces() if 0.0 <= apart < math.inf and kernel_backend() == "numba"
                  else None)  # (the pieces' test is compiled)
        placed_b: list = [None] * len(objects_b)
        for ia, (ga, ma, ja) in enumerate(objects_a):
            ta = None
            for ib, (gb, mb, jb) in enumerate(objects_b):
                if pieces is not None and _apart(pieces[a][ia], pieces[b][ib], rot[ja], pos[ja],
                                                 rot[jb], pos[jb], apart + PIECES_SLACK):
                    yield None, None, None, None
                    continue
                if ta is None:
                    ta = _placed(rot[ja], pos[ja], ma)
                if placed_b[ib] is None:
                    placed_b[ib] = _placed(rot[jb], pos[jb], mb)
                yield ga, ta, gb, placed_b[ib]

    def _pieces(self) -> list[list[MeshPieces | None]]:
        """Each object's convex pieces in its joint's frame (None: no mesh), made on first use."""
        if self._mesh_pieces is None:
            self._mesh_pieces = [[_object_pieces(g, m) for g, m, _ in objs]
                                 for objs in self._objects]
        return self._mesh_pieces

    def hull_distance(self, rot: np.ndarray, pos: np.ndarray, i: int, k: int) -> float:
        """A lower bound [m] on the distance of capsules ``i`` and ``k``'s parts (their hulls).

        Only for capsules with hulls (:attr:`hulls`).
        """
        return float(self.hull_bounds(rot[None], pos[None], np.zeros(1, dtype=int),
                                      np.array([i]), np.array([k]))[0])

    def hull_bounds(self, rot: np.ndarray, pos: np.ndarray, rows: np.ndarray, i: np.ndarray,
                    k: np.ndarray) -> np.ndarray:
        """:meth:`hull_distance` of many capsule pairs in many configurations, (E,) [m].

        Entry e is capsules ``i[e]`` and ``k[e]`` at configuration ``rows[e]``, with the
        same bits as :meth:`hull_distance` alone: one placement object per joint, set
        to a configuration's pose when an entry first needs it there (entries of one
        configuration best come together), and one result object, cleared before each
        call (coal's distance does not clear it: it keeps the least distance seen).

        Args:
            rot: Joint rotations (N, J, 3, 3).
            pos: Joint positions (N, J, 3) [m].
            rows: Configuration of each entry (E,), into ``rot``.
            i: First capsule of each entry (E,) (with a hull).
            k: Second capsule (E,) (with a hull).

        Returns:
            Each entry's lower bound on the distance of the two capsules' parts (E,) [m].
        """
        out = np.empty(len(rows))
        res = coal.DistanceResult()
        placed = [coal.Transform3s() for _ in range(rot.shape[1])]
        at = [-1] * rot.shape[1]  # the configuration each placement holds
        joint, hulls, distance = self._cap_joint.tolist(), self.hulls, coal.distance
        for e, (r, a, b) in enumerate(zip(np.asarray(rows).tolist(), np.asarray(i).tolist(),
                                          np.asarray(k).tolist(), strict=True)):
            ja, jb = joint[a], joint[b]
            for j in (ja, jb):
                if at[j] != r:
                    placed[j].setRotation(rot[r, j])
                    placed[j].setTranslation(pos[r, j])
                    at[j] = r
            res.clear()
            out[e] = float(distance(hulls[a], placed[ja], hulls[b], placed[jb], _REQ,
                                    res)) - GJK_SLACK
        return out


_MESHES: dict[tuple, LinkMeshes] = {}


def _key(robot: Robot) -> tuple:
    return (str(robot.urdf_path), robot.ee_frame, str(robot.srdf_path), len(robot.capsules))


def link_meshes(robot: Robot) -> LinkMeshes:
    """The (cached, per arm description) :class:`LinkMeshes` of an arm."""
    key = _key(robot)
    hit = _MESHES.get(key)
    if hit is None:
        hit = _MESHES[key] = LinkMeshes(robot)
    return hit


# -- the allowed-collision matrix ---------------------------------------------------------


@dataclass(frozen=True)
class SelfCollisionMatrix:
    """Which link pairs of an arm are checked for self-collision, and why the others are not.

    Attributes:
        robot: The arm's name.
        urdf: Its URDF.
        links: The links with collision geometry.
        disabled: ``(link1, link2) -> reason`` for every pair not checked
            (link1 before link2 in :attr:`links`); reasons are ``Adjacent``,
            ``Default``, ``Never``, ``Always`` and ``SRDF``.
        enabled: Pairs the arm's SRDF enables explicitly.
        rule: How it was judged: ``"meshes"`` (MoveIt's rules on the URDF
            geometry) or ``"capsules"`` (URDF capsule arms).
        samples: Random configurations judged.
    """

    robot: str
    urdf: str
    links: tuple[str, ...]
    disabled: dict[tuple[str, str], str]
    enabled: frozenset[frozenset[str]]
    rule: str
    samples: int

    def is_checked(self, a: str, b: str) -> bool:
        """True when links ``a`` and ``b`` are checked against each other."""
        return a != b and (a, b) not in self.disabled and (b, a) not in self.disabled

    @property
    def checked(self) -> tuple[tuple[str, str], ...]:
        """The link pairs checked, in link order."""
        n = self.links
        return tuple((a, b) for i, a in enumerate(n) for b in n[i + 1:] if self.is_checked(a, b))

    def srdf(self) -> str:
        """The matrix as SRDF text: one ``<disable_collisions>`` per pair not checked."""
        if self.rule == "meshes":
            how = [
                "judged on the URDF's collision geometry (coal) at the default configuration",
                f"and at {self.samples} random configurations inside the joint limits (seed "
                f"{SEED}), like MoveIt's setup assistant.",
                "Adjacent: same joint, or a joint and the nearest one above it with geometry;",
                "Default: in collision at the default configuration; Always: in collision in",
                f"at least {ALWAYS:.0%} of the samples; Never: never within "
                f"{NEVER_MARGIN * 1e3:g} mm of each other;",
            ]
        else:
            how = [
                "judged on the URDF's own capsules (its collision geometry) at "
                f"{self.samples} random",
                f"configurations inside the joint limits (seed {SEED}), capsule pair by "
                "capsule pair;",
                "a link pair is listed when none of its capsule pairs is checked.",
                "Adjacent: on the same or neighbouring joints; Always: every other capsule "
                "pair",
                f"touches in at least {ALWAYS:.0%} of the samples;",
            ]
        lines = [
            '<?xml version="1.0"?>',
            "<!--",
            f"  Self-collision pairs of {self.robot} ({self.urdf}),",
            *(f"  {line}" for line in how),
            "  SRDF: disabled by the arm's own SRDF. Every pair not listed is checked. To",
            "  override, put <disable_collisions> or <enable_collisions> entries in the",
            "  arm's own SRDF: they win over these.",
            "-->",
            f"<robot name={quoteattr(self.robot)}>",
        ]
        for (a, b), why in self.disabled.items():
            lines.append(f"  <disable_collisions link1={quoteattr(a)} link2={quoteattr(b)} "
                         f"reason={quoteattr(why)}/>")
        for a, b in self.checked:
            lines.append(f"  <!-- checked: {a} {b} -->")
        lines.append("</robot>")
        return "\n".join(lines) + "\n"


def _srdf_rules(srdf: Path | None) -> tuple[set[frozenset[str]], set[frozenset[str]]]:
    """Link pairs an SRDF disables and enables (``disable_collisions``, ``enable_collisions``)."""
    if srdf is None:
        return set(), set()
    try:
        root = ET.parse(srdf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise URDFError(srdf, f"cannot read the SRDF: {exc}") from exc

    def pairs(tag: str) -> set[frozenset[str]]:
        return {frozenset((e.get("link1", ""), e.get("link2", ""))) for e in root.iter(tag)}

    return pairs("disable_collisions"), pairs("enable_collisions")


def _adjacent(robot: Robot, joints: np.ndarray) -> np.ndarray:
    """(L, L): links on the same joint, or on a joint and its nearest ancestor with geometry."""
    parents = robot.model.parents
    carrying = set(int(j) for j in joints)
    up = {}
    for j in carrying:
        p = parents[j] if j > 0 else -1
        while p > 0 and p not in carrying:
            p = parents[p]
        up[j] = p
    n = len(joints)
    out = np.zeros((n, n), dtype=bool)
    for a in range(n):
        for b in range(n):
            ja, jb = int(joints[a]), int(joints[b])
            out[a, b] = ja == jb or up[ja] == jb or up[jb] == ja
    return out


_MATRICES: dict[tuple, SelfCollisionMatrix] = {}


def self_collision_matrix(robot: Robot, *, samples: int = SAMPLES) -> SelfCollisionMatrix:
    """The arm's allowed-collision matrix (cached per arm description).

    Fitted arms are judged on their URDF geometry (see the module's rules);
    URDF capsule arms report :func:`self_collision_pairs`'s capsule rule at
    the level of links (a link pair is listed when none of its capsule pairs
    is checked).
    """
    key = (*_key(robot), samples)
    hit = _MATRICES.get(key)
    if hit is None:
        hit = _mesh_matrix(robot, samples) if fitted(robot) else _capsule_matrix(robot)
        _MATRICES[key] = hit
    return hit


def matrix_json(matrix: SelfCollisionMatrix) -> str:
    """A matrix as JSON text (for a disk cache): :func:`matrix_from_json` reads it back."""
    return json.dumps({
        "links": list(matrix.links), "rule": matrix.rule, "samples": matrix.samples,
        "disabled": [[a, b, why] for (a, b), why in matrix.disabled.items()],
        "enabled": sorted(sorted(p) for p in matrix.enabled),
    })


def matrix_from_json(text: str, robot: Robot) -> SelfCollisionMatrix:
    """The matrix :func:`matrix_json` wrote, for ``robot`` (its name and URDF).

    Raises:
        ValueError: Text that is not such a matrix.
    """
    raw = json.loads(text)
    links = tuple(raw["links"])
    if not (all(isinstance(x, str) for x in links) and isinstance(raw["samples"], int)
            and raw["rule"] in ("meshes", "capsules")):
        raise ValueError("not a self-collision matrix")
    names = set(links)
    disabled = {}
    for a, b, why in raw["disabled"]:
        if a not in names or b not in names or why not in _REASONS:
            raise ValueError("not a self-collision matrix")
        disabled[(a, b)] = why
    enabled = frozenset(frozenset(p) for p in raw["enabled"])  # (the SRDF's, as it has them)
    if any(not 1 <= len(p) <= 2 or not all(isinstance(x, str) for x in p) for p in enabled):
        raise ValueError("not a self-collision matrix")
    return SelfCollisionMatrix(robot.name, str(robot.urdf_path), links, disabled, enabled,
                               raw["rule"], raw["samples"])


def _geometry_links(robot: Robot) -> tuple[tuple[str, ...], np.ndarray]:
    """The links with collision objects (first appearance) and their joints.

    As :class:`LinkMeshes` has them, without the capsules.
    """
    model = robot.model
    joints: dict[str, int] = {}
    for g in robot.geometry_model.geometryObjects:
        f = g.parentFrame
        link = model.frames[f].name if 0 <= f < model.nframes else model.names[g.parentJoint]
        joints.setdefault(link, int(g.parentJoint))
    return tuple(joints), np.array(list(joints.values()), dtype=int)


def matrix_fits(robot: Robot, matrix: SelfCollisionMatrix) -> bool:
    """Whether ``matrix`` can be the judgement of this fitted arm (without judging it).

    Judged on the meshes with :data:`SAMPLES` samples, over exactly the arm's
    links with collision geometry, and with what follows from the arm alone as
    :func:`self_collision_matrix` makes it: every pair its SRDF disables
    (``SRDF``) and no pair it enables, every adjacent pair (``Adjacent``), the
    enabled pairs the SRDF's. What only the sample decides (``Default``,
    ``Never``, ``Always``) is the entry's, under its key.
    """
    if matrix.rule != "meshes" or matrix.samples != SAMPLES:
        return False
    links, joints = _geometry_links(robot)
    if matrix.links != links:
        return False
    srdf_off, srdf_on = _srdf_rules(robot.srdf_path)
    if matrix.enabled != frozenset(srdf_on):
        return False
    adj = _adjacent(robot, joints)
    listed = 0  # disabled pairs found in link order (any other key is not the judge's)
    for a in range(len(links)):
        for b in range(a + 1, len(links)):
            pair = frozenset((links[a], links[b]))
            why = matrix.disabled.get((links[a], links[b]))
            listed += why is not None
            if pair in srdf_on:
                want = why is None
            elif pair in srdf_off:
                want = why == "SRDF"
            elif adj[a, b]:
                want = why == "Adjacent"
            else:
                want = why in (None, "Default", "Never", "Always")
            if not want:
                return False
    return listed == len(matrix.disabled)


def adopt_matrix(robot: Robot, matrix: SelfCollisionMatrix) -> bool:
    """Take a matrix judged earlier (a disk cache) for a fitted arm instead of judging it.

    It is kept for the arm's description when it can be its matrix
    (:func:`matrix_fits`) and none is there yet in this process; one that is
    there already and equal counts as taken.

    Returns:
        True when it was taken (or is there already); False (nothing changed) otherwise.
    """
    if not fitted(robot) or not matrix_fits(robot, matrix):
        return False
    key = (*_key(robot), SAMPLES)
    kept = _MATRICES.get(key)
    if kept is not None:
        return (kept.links, kept.disabled, kept.enabled) == (
            matrix.links, matrix.disabled, matrix.enabled)
    _MATRICES[key] = matrix
    return True


#: The reasons a link pair is not checked.
_REASONS = ("Adjacent", "Default", "Never", "Always", "SRDF")


def _capsule_matrix(robot: Robot) -> SelfCollisionMatrix:
    caps = robot.capsules
    links = tuple(dict.fromkeys(c.link for c in caps))
    pairs = {(caps[i].link, caps[k].link) for i, k in self_collision_pairs(robot)}
    pairs |= {(b, a) for a, b in pairs}
    cand = {(caps[i].link, caps[k].link) for i, k in robot.self_pair_candidates}
    cand |= {(b, a) for a, b in cand}
    srdf_off, _ = _srdf_rules(robot.srdf_path)
    disabled = {}
    for i, a in enumerate(links):
        for b in links[i + 1:]:
            if (a, b) in pairs:
                continue
            if frozenset((a, b)) in srdf_off:
                disabled[(a, b)] = "SRDF"
            else:
                disabled[(a, b)] = "Always" if (a, b) in cand else "Adjacent"
    return SelfCollisionMatrix(robot.name, str(robot.urdf_path), links, disabled, frozenset(),
                               "capsules", _CAPSULE_SAMPLES)


def _mesh_matrix(robot: Robot, samples: int) -> SelfCollisionMatrix:
    meshes = link_meshes(robot)
    links = meshes.links
    srdf_off, srdf_on = _srdf_rules(robot.srdf_path)
    adj = _adjacent(robot, meshes.joints)
    disabled: dict[tuple[str, str], str] = {}
    todo = []
    for a in range(len(links)):
        for b in range(a + 1, len(links)):
            pair = frozenset((links[a], links[b]))
            if pair in srdf_on:
                continue
            if pair in srdf_off:
                disabled[(links[a], links[b])] = "SRDF"
            elif adj[a, b]:
                disabled[(links[a], links[b])] = "Adjacent"
            else:
                todo.append((a, b))
    # the default configuration
    rot, pos = robot.chain.joint_poses(robot.neutral()[None])
    left = []
    for a, b in todo:
        if meshes.mesh_distance(rot[0], pos[0], a, b) <= 0.0:
            disabled[(links[a], links[b])] = "Default"
        else:
            left.append((a, b))
    # the sample: capsules, then hulls, then meshes, each only where the last is close
    rng = np.random.default_rng(SEED)
    qs = rng.uniform(robot.lower, robot.upper, size=(samples, robot.nq))
    rot, pos = robot.chain.joint_poses(qs)
    seg, radii = robot.capsules_in_world(qs)
    link_of = meshes.capsule_link
    for a, b in left:
        ci, ck = np.flatnonzero(link_of == a), np.flatnonzero(link_of == b)
        cp = np.array([(i, k) for i in ci for k in ck], dtype=int)
        dc = pair_distances(seg, radii, seg, radii, cp)  # (N, C)
        why = _judge(meshes, rot, pos, a, b, cp, dc, samples)
        if why is not None:
            disabled[(links[a], links[b])] = why
    order = {name: i for i, name in enumerate(links)}
    disabled = dict(sorted(disabled.items(), key=lambda kv: (order[kv[0][0]], order[kv[0][1]])))
    return SelfCollisionMatrix(robot.name, str(robot.urdf_path), links, disabled,
                               frozenset(srdf_on), "meshes", samples)


def _judge(meshes: LinkMeshes, rot: np.ndarray, pos: np.ndarray, a: int, b: int,
           cp: np.ndarray, dc: np.ndarray, samples: int) -> str | None:
    """``Never``, ``Always`` or None (checked) for links a, b over the sample."""
    hulls = all(meshes.hulls[i] is not None for i in cp.reshape(-1))

    def lower(n: int, below: float) -> float:
        """The mesh distance at sample n when it is below ``below``, else at least ``below``."""
        d = float(dc[n].min())
        if d >= below:
            return d
        if hulls:
            d = max(d, min(meshes.hull_distance(rot[n], pos[n], i, k) for i, k in cp))
            if d >= below:
                return d
        return meshes.mesh_distance(rot[n], pos[n], a, b, below)

    # Always: at least ALWAYS of the samples in contact (the capsules touch there too)
    cap_touch = np.flatnonzero(dc.min(axis=1) <= 0.0)
    if cap_touch.size >= ALWAYS * samples:
        misses = samples - cap_touch.size
        for n in cap_touch:
            if lower(int(n), _TOUCH) > 0.0:
                misses += 1
                if misses > (1.0 - ALWAYS) * samples:
                    break
        else:
            return "Always"
    # Never: no sample closer than NEVER_MARGIN (the capsules are closer there too)
    for n in np.flatnonzero(dc.min(axis=1) < NEVER_MARGIN):
        if lower(int(n), NEVER_MARGIN) < NEVER_MARGIN:
            return None
    return "Never"


def self_collision_srdf(robot: Robot) -> str:
    """The arm's self-collision pairs as SRDF text (:meth:`SelfCollisionMatrix.srdf`)."""
    return self_collision_matrix(robot).srdf()


# -- the pairs the planner checks ---------------------------------------------------------

_CAPSULE_SAMPLES = 400
_SELF_PAIRS: dict[tuple, np.ndarray] = {}


def self_collision_pairs(robot: Robot, *, samples: int = _CAPSULE_SAMPLES,
                         always: float = ALWAYS) -> np.ndarray:
    """Capsule pairs of one arm checked for self-collision, shape (P, 2), i < k.

    Fitted arms: the capsule pairs of the link pairs
    :func:`self_collision_matrix` checks (judged on the meshes; ``samples``
    and ``always`` do not apply). URDF capsule arms: starts from
    :attr:`robots.Robot.self_pair_candidates` (no capsules on the same or
    adjacent joints, none the arm's SRDF disables) and drops the pairs that
    touch in at least ``always`` of ``samples`` random configurations
    (deterministic seed): links that meet by construction, such as those
    sharing a wrist centre. Computed once per arm description.
    """
    key = (*_key(robot), samples, always)
    hit = _SELF_PAIRS.get(key)
    if hit is not None:
        return hit
    if fitted(robot):
        mat = self_collision_matrix(robot)
        caps = robot.capsules
        cand = [(i, k) for i in range(len(caps)) for k in range(i + 1, len(caps))
                if mat.is_checked(caps[i].link, caps[k].link)]
    else:
        cand = robot.self_pair_candidates
        if len(cand):
            rng = np.random.default_rng(SEED)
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
