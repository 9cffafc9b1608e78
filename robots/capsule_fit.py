"""Fit conservative, small capsules (one, or two) to the collision geometry of each link.

Method
------
Every collision object of a link is turned into exact "extreme elements" in
the frame of the joint that carries the link (geometry placement and mesh
scale applied):

* **points**: mesh vertices (from the coal BVH, or the mesh file), box and
  convex-polytope corners, cone apexes;
* **balls** (centre, radius): spheres, and the two end balls of a capsule (a
  capsule is the convex hull of its end balls);
* **circles** (centre, normal, radius): the two rim circles of a cylinder and
  the base circle of a cone (a cylinder is the convex hull of its rims).

A capsule is convex, so it encloses an object exactly when it encloses these
elements. For a fixed axis direction ``u`` the tightest capsule is found
exactly:

1. Project the elements onto the plane orthogonal to ``u``: points and balls
   give discs (radius 0 or the ball radius), a circle whose normal is parallel
   to ``u`` gives a disc as well (its farthest point from the axis is on the
   circle of radius ``|d| + rho`` around the axis). A circle that is tilted
   against ``u`` is replaced by the corners of its circumscribed regular
   128-gon, which contains the circle, so the result stays conservative (at
   most 0.03 % of that circle's radius too large).
2. The axis line goes through the centre of the minimal enclosing circle of
   these discs (an LP-type problem, solved exactly with an active-set
   iteration over bases of at most three discs). Its radius is the smallest
   capsule radius ``r_min`` for this direction.
3. For a radius ``r >= r_min`` each element at axial coordinate ``t`` allows
   the segment to stop ``w = sqrt((r - rho_b)^2 - s^2)`` before it (``s`` the
   radial distance of its farthest point, ``rho_b`` the ball radius), so the
   segment is ``[min(t + w), max(t - w)]`` (a single point when that is
   empty). A larger radius shortens the segment; the radius minimising the
   volume ``pi r^2 L + 4/3 pi r^3`` is found on a grid between ``r_min`` and
   the radius of an enclosing sphere, then refined.

The direction is chosen among candidates (principal axes of the elements, the
joint frame axes, the joint axis, the axes of cylinders and capsules, the
diameter direction), then improved by a small pattern search on the unit
sphere. Finally the radius is checked against every point and ball in 3-D and
made 1e-10 m larger, so rounding never puts a vertex outside.

A link made of one cylinder with a sphere of the same radius at each end of
its axis (``panda_collision.urdf``) therefore becomes exactly that capsule.

Two capsules
------------
One capsule fits a link badly when its mesh is two bodies at an angle (the
UR10 upper arm: the shoulder housing across the tube). :func:`fit_two_capsules`
splits the link's mesh *triangles* in two groups (a triangle lies in a
capsule exactly when its three corners do, so each capsule holds whole
triangles and the two hold every triangle; long triangles are first halved,
which covers them exactly, so that a cut can pass through them): the best of
a few cuts across the one capsule's axis, improved by reassigning each
triangle to the capsule it overshoots less and refitting, a few times. The
link keeps two capsules when they have at most :data:`SPLIT_GAIN` of the
volume of one. Links with primitives (boxes, cylinders, ...), which are
solids, and stubby links keep one capsule. The two capsules hold the mesh
*surface*, which is what coal's mesh distances measure.

Every fitted capsule also records the corners of a convex polytope holding
its part of the geometry (:attr:`robots.capsules.LinkCapsule.hull`), a
tighter and still cheap bound between the capsule and the meshes (None for
curved primitives, or a flat part).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import combinations

import coal
import numpy as np
import pinocchio as pin

from .capsules import LinkCapsule
from .errors import MeshError, RobotError

__all__ = [
    "SPLIT_GAIN",
    "CapsuleFit",
    "LinkGeometry",
    "capsule_volume",
    "capsules_enclose",
    "fit_capsule",
    "fit_capsules",
    "fit_two_capsules",
    "link_geometries",
]

#: Radius added to every fitted capsule so that rounding keeps it conservative [m].
SLACK = 1e-10
#: Corners of the regular polygon that replaces a circle tilted against the axis.
_CIRCLE_SIDES = 128
#: Radius grid between the smallest radius (0) and an enclosing sphere (1).
_GRID = np.concatenate([[0.0], np.geomspace(1e-6, 1.0, 40)])
_FINE = np.linspace(0.0, 1.0, 41)
#: A circle normal counts as parallel to the axis below this |n x u|.
_PARALLEL = 1e-12
#: A link gets two capsules when together they have at most this share of the
#: volume of its one capsule.
SPLIT_GAIN = 0.7
#: Rounds of reassigning triangles between the two capsules.
_SPLIT_ROUNDS = 8
#: Before a split, triangles are halved down to this share of the link's size.
_SUBDIVIDE = 0.1
#: A split is refined only when the scan along the one capsule's axis finds
#: two capsules within this share of its volume.
_SPLIT_HOPE = 0.9


@dataclass
class LinkGeometry:
    """Extreme elements of the collision geometry of one link, in its joint frame.

    A convex body encloses the link's collision objects exactly when it
    encloses all of these elements.

    Attributes:
        link: Link name.
        joint: Index of the Pinocchio joint carrying the link.
        points: Vertices and corners, (n, 3) [m].
        ball_centres: Centres of spheres and capsule end balls, (m, 3) [m].
        ball_radii: Their radii, (m,) [m].
        circle_centres: Centres of cylinder rims and cone bases, (k, 3) [m].
        circle_normals: Unit normals of those circles, (k, 3).
        circle_radii: Their radii, (k,) [m].
        axes: Preferred axis directions (cylinder, capsule and joint axes), unit.
        names: Names of the collision objects merged into this link.
        mesh_points: Every mesh vertex (not only the hull's), (v, 3) [m].
        mesh_triangles: The mesh triangles, (t, 3) indices into ``mesh_points``
            (a vertex on no triangle is a triangle of three equal corners).
        meshes_only: True when every object is a mesh (two capsules may then
            share the triangles); a primitive is a solid and stays whole.
    """

    link: str
    joint: int
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ball_centres: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ball_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    circle_centres: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    circle_normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    circle_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    axes: list[np.ndarray] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    mesh_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    mesh_triangles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=int))
    meshes_only: bool = True

    @property
    def empty(self) -> bool:
        """True when there is nothing to enclose."""
        return not (len(self.points) or len(self.ball_radii) or len(self.circle_radii))

    @property
    def polytope(self) -> bool:
        """True when the elements are all points (no balls, no circles)."""
        return not (len(self.ball_radii) or len(self.circle_radii))


@dataclass(frozen=True)
class CapsuleFit:
    """A fitted capsule.

    Attributes:
        a: First end of the core segment [m].
        b: Second end of the core segment [m].
        radius: Radius, slack included [m].
    """

    a: np.ndarray
    b: np.ndarray
    radius: float

    @property
    def length(self) -> float:
        """Length of the core segment [m]."""
        return float(np.linalg.norm(self.b - self.a))

    @property
    def volume(self) -> float:
        """Volume [m^3]."""
        return capsule_volume(self.radius, self.length)


def capsule_volume(radius: float, length: float) -> float:
    """Volume of a capsule of a radius [m] and a core segment length [m], in [m^3]."""
    return math.pi * radius * radius * length + 4.0 / 3.0 * math.pi * radius**3


# -- collecting the elements --------------------------------------------------------------


def _transform(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ m[:3, :3].T + m[:3, 3]


def _mesh_data(g: pin.GeometryObject, link: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (scaled [m], own frame) and triangles (t, 3) of a mesh object."""
    shape = g.geometry
    getter = getattr(shape, "vertices", None)
    if getter is not None and getattr(shape, "num_vertices", 0) > 0:
        # Pinocchio applies meshScale when it builds the BVH.
        verts = np.asarray(getter(), dtype=float).reshape(-1, 3)
        tris = [shape.tri_indices(i) for i in range(int(getattr(shape, "num_tris", 0)))]
        return verts, np.array([[t[0], t[1], t[2]] for t in tris], dtype=int).reshape(-1, 3)
    path = g.meshPath
    if not path or not os.path.isfile(path):
        raise MeshError(path, link, "no such file (and the geometry holds no vertices)")
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds
        raise MeshError(path, link, f"cannot be read: {exc}") from exc
    verts = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=float).reshape(-1, 3)
    if len(verts) == 0:
        raise MeshError(path, link, "has no vertices")
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=int).reshape(-1, 3)
    return verts * np.asarray(g.meshScale, dtype=float).reshape(1, 3), faces


def _box_corners(half: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return signs * np.asarray(half, dtype=float).reshape(1, 3)


def _solid_hull(pts: np.ndarray) -> np.ndarray | None:
    """The corners of the convex hull of ``pts``, or None when it is flat (or fails)."""
    if len(pts) < 4:
        return None
    try:
        from scipy.spatial import ConvexHull

        hull = ConvexHull(pts)
    except Exception:  # flat or degenerate point set (Qhull error), or no scipy
        return None
    size = float(np.ptp(pts, axis=0).max())
    if not hull.volume > 1e-12 * size**3:
        return None
    return pts[hull.vertices]


def _hull_points(pts: np.ndarray) -> np.ndarray:
    """The convex hull vertices of ``pts`` (all of them if the hull fails)."""
    if len(pts) <= 16:
        return pts
    try:
        from scipy.spatial import ConvexHull

        return pts[ConvexHull(pts).vertices]
    except Exception:  # no scipy, or flat/degenerate point set
        return pts


def _add_object(geo: LinkGeometry, g: pin.GeometryObject) -> None:
    """Add the extreme elements of one collision object to ``geo``."""
    m = g.placement.homogeneous
    rot, pos = m[:3, :3], m[:3, 3]
    z = rot[:, 2].copy()
    s = g.geometry
    pts: list[np.ndarray] = []
    balls: list[tuple[np.ndarray, float]] = []
    circles: list[tuple[np.ndarray, np.ndarray, float]] = []
    if isinstance(s, coal.Sphere):
        balls.append((pos.copy(), float(s.radius)))
    elif isinstance(s, coal.Capsule):
        h = float(s.halfLength)
        balls += [(pos - h * z, float(s.radius)), (pos + h * z, float(s.radius))]
        geo.axes.append(z)
    elif isinstance(s, coal.Cylinder):
        h = float(s.halfLength)
        circles += [(pos - h * z, z, float(s.radius)), (pos + h * z, z, float(s.radius))]
        geo.axes.append(z)
    elif isinstance(s, coal.Cone):
        h = float(s.halfLength)
        circles.append((pos - h * z, z, float(s.radius)))
        pts.append((pos + h * z)[None])
        geo.axes.append(z)
    elif isinstance(s, coal.Box):
        pts.append(_transform(m, _box_corners(np.asarray(s.halfSide))))
    elif isinstance(s, coal.BVHModelBase):
        verts, tris = _mesh_data(g, geo.link)
        pts.append(_transform(m, _hull_points(verts)))
        loose = np.setdiff1d(np.arange(len(verts)), tris.reshape(-1))
        tris = np.vstack([tris, np.repeat(loose[:, None], 3, axis=1)]) + len(geo.mesh_points)
        geo.mesh_points = np.vstack([geo.mesh_points, _transform(m, verts)])
        geo.mesh_triangles = np.vstack([geo.mesh_triangles, tris])
    elif isinstance(s, coal.ConvexBase):
        pts.append(_transform(m, np.asarray(s.points(), dtype=float).reshape(-1, 3)))
    elif isinstance(s, (coal.Plane, coal.Halfspace)):
        raise RobotError(
            f"collision object {g.name!r} of link {geo.link!r} is an unbounded "
            f"{type(s).__name__}; it cannot be enclosed in a capsule"
        )
    else:  # Ellipsoid and anything else bounded: the corners of its local AABB
        s.computeLocalAABB()
        box = s.aabb_local
        lo, hi = np.asarray(box.min_, dtype=float), np.asarray(box.max_, dtype=float)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise RobotError(
                f"collision object {g.name!r} of link {geo.link!r} "
                f"({type(s).__name__}) has no finite bounding box"
            )
        corners = 0.5 * (lo + hi) + _box_corners(0.5 * (hi - lo))
        pts.append(_transform(m, corners))
    if not isinstance(s, coal.BVHModelBase):
        geo.meshes_only = False
    if pts:
        geo.points = np.vstack([geo.points, *pts])
    if balls:
        geo.ball_centres = np.vstack([geo.ball_centres, [c for c, _ in balls]])
        geo.ball_radii = np.concatenate([geo.ball_radii, [r for _, r in balls]])
    if circles:
        geo.circle_centres = np.vstack([geo.circle_centres, [c for c, _, _ in circles]])
        geo.circle_normals = np.vstack([geo.circle_normals, [n for _, n, _ in circles]])
        geo.circle_radii = np.concatenate([geo.circle_radii, [r for _, _, r in circles]])
    geo.names.append(g.name)


def _joint_axis(model: pin.Model, joint: int) -> np.ndarray | None:
    """Axis of a revolute or prismatic joint in its own frame, or None."""
    if joint <= 0:
        return None
    kind = model.joints[joint].shortname()
    if kind.endswith(("RX", "PX")):
        return np.array([1.0, 0.0, 0.0])
    if kind.endswith(("RY", "PY")):
        return np.array([0.0, 1.0, 0.0])
    if kind.endswith(("RZ", "PZ")):
        return np.array([0.0, 0.0, 1.0])
    axis = getattr(model.joints[joint].extract(), "axis", None)
    if axis is None:
        return None
    axis = np.asarray(axis, dtype=float).reshape(3)
    n = np.linalg.norm(axis)
    return axis / n if n > 0 else None


def _link_name(model: pin.Model, g: pin.GeometryObject) -> str:
    if 0 <= g.parentFrame < model.nframes:
        return model.frames[g.parentFrame].name
    return model.names[g.parentJoint]


def link_geometries(model: pin.Model, geometry_model: pin.GeometryModel) -> list[LinkGeometry]:
    """Group the collision objects by link and collect their extreme elements.

    Args:
        model: The Pinocchio model.
        geometry_model: Its collision geometry model.

    Returns:
        One entry per link that has collision objects, in the order the links
        first appear in ``geometry_model``; coordinates in the joint frame [m].

    Raises:
        MeshError: A mesh file is missing or unreadable.
        RobotError: An unbounded shape, or a link on two joints.
    """
    out: dict[str, LinkGeometry] = {}
    for g in geometry_model.geometryObjects:
        link = _link_name(model, g)
        geo = out.get(link)
        if geo is None:
            geo = out[link] = LinkGeometry(link, int(g.parentJoint))
            axis = _joint_axis(model, geo.joint)
            if axis is not None:
                geo.axes.append(axis)
        elif geo.joint != g.parentJoint:
            raise RobotError(
                f"link {link!r}: collision objects on joints {geo.joint} and {g.parentJoint}"
            )
        _add_object(geo, g)
    return [geo for geo in out.values() if not geo.empty]


# -- fitting for one axis -----------------------------------------------------------------


def _basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``u`` to a right-handed orthonormal basis."""
    x, y, z = (float(v) for v in u)
    # u x (1, 0, 0) or u x (0, 1, 0), whichever is better conditioned
    e1 = np.array([0.0, z, -y]) if abs(x) < 0.9 else np.array([-z, 0.0, x])
    e1 /= math.sqrt(float(e1 @ e1))
    e2 = np.array([y * e1[2] - z * e1[1], z * e1[0] - x * e1[2], x * e1[1] - y * e1[0]])
    return e1, e2


_Disc = tuple[float, float, float]  # centre x [m], centre y [m], radius [m]


def _tangent_circle(discs: Sequence[_Disc]) -> _Disc | None:
    """Smallest circle internally tangent to 1-3 discs (None if there is none)."""
    if len(discs) == 1:
        return discs[0]
    if len(discs) == 2:
        (x0, y0, r0), (x1, y1, r1) = discs
        dx, dy = x1 - x0, y1 - y0
        n = math.hypot(dx, dy)
        if n <= 0.0:
            return None
        big = 0.5 * (n + r0 + r1)
        f = (big - r0) / n
        return x0 + f * dx, y0 + f * dy, big
    # |o - q_k| = R - rho_k for k = 0, 1, 2: two linear equations give o(R),
    # the first one then a quadratic in R (Apollonius' problem).
    (x0, y0, r0), (x1, y1, r1), (x2, y2, r2) = discs
    a11, a12, a21, a22 = 2 * (x1 - x0), 2 * (y1 - y0), 2 * (x2 - x0), 2 * (y2 - y0)
    det = a11 * a22 - a12 * a21
    scale = max(abs(a11), abs(a12), abs(a21), abs(a22), 1e-300)
    if abs(det) <= 1e-12 * scale * scale:
        return None
    s0 = x0 * x0 + y0 * y0
    b1 = x1 * x1 + y1 * y1 - s0 - r1 * r1 + r0 * r0
    b2 = x2 * x2 + y2 * y2 - s0 - r2 * r2 + r0 * r0
    c1, c2 = 2 * (r1 - r0), 2 * (r2 - r0)
    ox0, oy0 = (a22 * b1 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det
    ox1, oy1 = (a22 * c1 - a12 * c2) / det, (a11 * c2 - a21 * c1) / det
    ex, ey = ox0 - x0, oy0 - y0
    qa = ox1 * ox1 + oy1 * oy1 - 1.0
    qb = 2.0 * (ex * ox1 + ey * oy1 + r0)
    qc = ex * ex + ey * ey - r0 * r0
    if abs(qa) < 1e-14:
        roots = [-qc / qb] if qb != 0 else []
    else:
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0:
            return None
        sq = math.sqrt(disc)
        roots = [(-qb - sq) / (2 * qa), (-qb + sq) / (2 * qa)]
    lo = max(r0, r1, r2)
    good = [r for r in roots if r >= lo - 1e-15 * (1 + lo)]
    if not good:
        return None
    big = min(good)
    return ox0 + big * ox1, oy0 + big * oy1, big


def _enclosing_circle(
    q: np.ndarray, rho: np.ndarray, warm: Sequence[int] = ()
) -> tuple[np.ndarray, list[int]]:
    """Minimal circle enclosing the discs (q, rho), q (n, 2).

    Active-set iteration: keep the basis (at most three discs) of the minimal
    circle of a subset, add the most violating disc, solve the at most four
    discs exactly by trying every basis, repeat. The radius grows at every
    step, so it ends; the caller recomputes the radius for the centre found.

    Args:
        q: Disc centres (n, 2) [m].
        rho: Disc radii (n,) [m].
        warm: Indices of a likely basis (from a nearby axis) to start from.

    Returns:
        The centre (2,) [m] and the indices of its basis.
    """
    shift = q.mean(axis=0)
    qx, qy = q[:, 0] - shift[0], q[:, 1] - shift[1]
    scale = float(max(np.abs(qx).max(), np.abs(qy).max()) + rho.max()) + 1e-300
    tol = 1e-13 * scale

    def disc(i: int) -> _Disc:
        return float(qx[i]), float(qy[i]), float(rho[i])

    warm = [i for i in warm if 0 <= i < len(rho)]
    start = _small_circle({i: disc(i) for i in warm}, None, tol) if warm else None
    if start is None:
        i0 = int(np.argmax(np.hypot(qx, qy) + rho))
        start = (disc(i0), [i0])
    (cx, cy, big), basis = start
    for _ in range(200):
        viol = np.hypot(qx - cx, qy - cy) + rho - big
        j = int(np.argmax(viol))
        if viol[j] <= tol or j in basis:
            break
        best = _small_circle({i: disc(i) for i in basis + [j]}, j, tol)
        if best is None or best[0][2] <= big:
            break
        (cx, cy, big), basis = best
    return np.array([cx + shift[0], cy + shift[1]]), basis


def _small_circle(
    discs: dict[int, _Disc], must: int | None, tol: float
) -> tuple[_Disc, list[int]] | None:
    """Minimal circle enclosing a few discs by trying every basis.

    Only bases holding ``must`` are tried when it is given (the disc that
    violated the previous circle lies on the new one).
    """
    ids = list(discs)
    for size in range(1, min(3, len(ids)) + 1):
        best = None
        for sub in combinations(ids, size):
            if must is not None and must not in sub:
                continue
            res = _tangent_circle([discs[i] for i in sub])
            if res is None or (best is not None and res[2] >= best[0][2]):
                continue
            cx, cy, big = res
            if all(math.hypot(x - cx, y - cy) + r <= big + tol for x, y, r in discs.values()):
                best = (res, list(sub))
        if best is not None:
            return best
    return None


@dataclass
class _Elements:
    """Extreme elements of one link, ready for the per-axis fit."""

    pts: np.ndarray  # points, plus polygon corners of every circle (for tilted axes)
    n_plain: int  # the first n_plain rows of pts are real points
    circle_of: np.ndarray  # circle index of each polygon corner row
    balls: np.ndarray
    ball_r: np.ndarray
    circles: np.ndarray
    normals: np.ndarray
    circle_r: np.ndarray


def _elements(geo: LinkGeometry) -> _Elements:
    k = len(geo.circle_radii)
    corners = np.zeros((0, 3))
    owner = np.zeros(0, dtype=int)
    if k:
        ang = 2.0 * np.pi * np.arange(_CIRCLE_SIDES) / _CIRCLE_SIDES
        grow = 1.0 / math.cos(math.pi / _CIRCLE_SIDES)
        rows = []
        for c, n, r in zip(geo.circle_centres, geo.circle_normals, geo.circle_radii, strict=True):
            e1, e2 = _basis(n / np.linalg.norm(n))
            ring = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2
            rows.append(c + (r * grow) * ring)
        corners = np.vstack(rows)
        owner = np.repeat(np.arange(k), _CIRCLE_SIDES)
    pts = np.vstack([geo.points, corners])
    return _Elements(
        pts,
        len(geo.points),
        owner,
        geo.ball_centres,
        geo.ball_radii,
        geo.circle_centres,
        geo.circle_normals,
        geo.circle_radii,
    )


@dataclass(frozen=True)
class _AxisFit:
    """Best capsule for one axis direction.

    Attributes:
        volume: Its volume [m^3].
        u: The direction (unit).
        radius: Radius [m].
        lo: Start of the segment along ``u`` [m].
        hi: End of the segment along ``u`` [m].
        centre: Axis point in the ``_basis(u)`` plane coordinates (2,) [m].
        basis: Elements defining the enclosing circle.
    """

    volume: float
    u: np.ndarray
    radius: float
    lo: float
    hi: float
    centre: np.ndarray
    basis: list[int]


def _axis_fit(el: _Elements, u: np.ndarray, warm: Sequence[int] = ()) -> _AxisFit:
    """Tightest capsule with direction ``u`` (unit).

    Args:
        el: The elements to enclose.
        u: Axis direction, unit.
        warm: Basis of the enclosing circle of a nearby direction.
    """
    e1, e2 = _basis(u)
    frame = np.stack([e1, e2, u], axis=1)
    flat = np.zeros(len(el.circle_r), dtype=bool)
    if len(el.circle_r):
        flat = np.linalg.norm(el.normals - np.outer(el.normals @ u, u), axis=1) <= _PARALLEL
    use = np.ones(len(el.pts), dtype=bool)
    use[el.n_plain :] = ~flat[el.circle_of]
    p = el.pts[use] @ frame
    b = el.balls @ frame
    c = el.circles[flat] @ frame
    q = np.vstack([p[:, :2], b[:, :2], c[:, :2]])
    t = np.concatenate([p[:, 2], b[:, 2], c[:, 2]])
    rho = np.concatenate([np.zeros(len(p)), el.ball_r, el.circle_r[flat]])
    is_ball = np.zeros(len(t), dtype=bool)
    is_ball[len(p) : len(p) + len(b)] = True
    o, basis = _enclosing_circle(q, rho, warm)
    d = np.hypot(q[:, 0] - o[0], q[:, 1] - o[1])
    rb = np.where(is_ball, rho, 0.0)  # a ball shrinks the usable radius
    ss = np.where(is_ball, d, d + rho)  # radial distance of the farthest point
    r_min = float((rb + ss).max())
    tm = 0.5 * (t.min() + t.max())
    r_sph = float((np.sqrt((t - tm) ** 2 + ss**2) + rb).max())
    tol = 1e-12 * (r_min + 1e-3)

    def scan(radii: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rr = radii[:, None] - rb[None]
        w = np.sqrt(np.maximum(rr - ss[None] - tol, 0.0) * np.maximum(rr + ss[None], 0.0))
        hi = (t[None] - w).max(axis=1)
        lo = (t[None] + w).min(axis=1)
        length = np.maximum(hi - lo, 0.0)
        vol = np.pi * radii**2 * length + 4.0 / 3.0 * np.pi * radii**3
        return vol, lo, hi

    span = max(r_sph - r_min, 0.0)
    grid = r_min + span * _GRID
    vol, lo, hi = scan(grid)
    i = int(np.argmin(vol))
    if 0 < i:
        fine = grid[i - 1] + (grid[min(i + 1, len(grid) - 1)] - grid[i - 1]) * _FINE
        v2, l2, h2 = scan(fine)
        j = int(np.argmin(v2))
        if v2[j] < vol[i]:
            grid, vol, lo, hi, i = fine, v2, l2, h2, j
    r = float(grid[i])
    a, bb = float(lo[i]), float(hi[i])
    if a > bb:  # a sphere: any point of [hi, lo] is a valid centre
        a = bb = 0.5 * (a + bb)
    return _AxisFit(float(vol[i]), u, r, a, bb, o, basis)


def _pca_axes(pts: np.ndarray) -> list[np.ndarray]:
    if len(pts) < 2:
        return []
    x = pts - pts.mean(axis=0)
    _, vecs = np.linalg.eigh(x.T @ x)
    axes = [vecs[:, k] for k in (2, 1, 0)]
    far = pts[int(np.argmax(np.linalg.norm(x, axis=1)))]
    far2 = pts[int(np.argmax(np.linalg.norm(pts - far, axis=1)))]
    diam = far2 - far
    if np.linalg.norm(diam) > 0:
        axes.append(diam / np.linalg.norm(diam))
    return axes


def fit_capsule(geo: LinkGeometry, *, refine: bool = True) -> CapsuleFit:
    """Fit a small capsule that encloses every element of ``geo``.

    Args:
        geo: The elements to enclose (see :func:`link_geometries`, or build a
            :class:`LinkGeometry` with ``points`` only).
        refine: Improve the best candidate axis by a pattern search.

    Returns:
        The capsule, in the frame of ``geo``'s coordinates. Every point lies
        within ``radius - SLACK`` of the segment up to rounding [m].

    Raises:
        RobotError: ``geo`` holds nothing to enclose.
    """
    if geo.empty:
        raise RobotError(f"link {geo.link!r}: no collision geometry to enclose")
    el = _elements(geo)
    sample = np.vstack([el.pts, el.balls, el.circles])
    cands = [np.asarray(a, dtype=float) for a in geo.axes]
    cands += list(np.eye(3)) + _pca_axes(sample)
    best: _AxisFit | None = None
    seen: list[np.ndarray] = []
    for u in cands:
        u = u / np.linalg.norm(u)
        if any(abs(float(u @ s)) > 1.0 - 1e-15 for s in seen):
            continue
        seen.append(u)
        fit = _axis_fit(el, u)
        if best is None or fit.volume < best.volume * (1.0 - 1e-12):
            best = fit
    if best is None:  # the first candidate axis is always kept; never reached
        raise RobotError(f"link {geo.link!r}: no capsule axis could be fitted")
    if refine:
        best = _pattern_search(el, best)
    e1, e2 = _basis(best.u)
    base = best.centre[0] * e1 + best.centre[1] * e2
    pa, pb = base + best.lo * best.u, base + best.hi * best.u
    r = best.radius
    # Safety net: measure points and balls directly in 3-D.
    check = [_seg_dist(geo.points, pa, pb)]
    if len(geo.ball_radii):
        check.append(_seg_dist(geo.ball_centres, pa, pb) + geo.ball_radii)
    r = max([r, *(float(c.max()) for c in check if len(c))]) + SLACK
    return CapsuleFit(pa, pb, r)


def _pattern_search(el: _Elements, best: _AxisFit) -> _AxisFit:
    """Tilt the axis by shrinking steps while the volume decreases."""
    step = 0.2
    moves = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1)]
    while step > 2e-3:
        centre = best
        e1, e2 = _basis(centre.u)
        for m1, m2 in moves:
            u = centre.u + step * (m1 * e1 + m2 * e2)
            fit = _axis_fit(el, u / np.linalg.norm(u), centre.basis)
            if fit.volume < best.volume * (1.0 - 1e-9):
                best = fit
        if best is centre:
            step *= 0.5
    return best


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances of points (n, 3) to the segment [a, b] [m]."""
    if len(p) == 0:
        return np.zeros(0)
    ab = b - a
    den = float(ab @ ab)
    s = np.zeros(len(p)) if den == 0.0 else np.clip((p - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else None


def fit_two_capsules(
    geo: LinkGeometry, one: CapsuleFit | None = None
) -> tuple[CapsuleFit, CapsuleFit, np.ndarray, np.ndarray] | None:
    """Two capsules that together hold every mesh triangle of ``geo``, if they pay.

    Args:
        geo: A link's elements; only meshes (``geo.meshes_only``) are split.
        one: Its one-capsule fit (computed if not given).

    Returns:
        The two capsules and the corners of the triangles each holds (n, 3)
        [m] (long triangles are halved first, so a triangle may be shared),
        or None when the link keeps one capsule: not meshes only, too few
        triangles, ``one`` shorter than its diameter, or the two would have
        more than :data:`SPLIT_GAIN` of the volume of ``one``.
    """
    if not geo.meshes_only or len(geo.mesh_triangles) < 8:
        return None
    one = fit_capsule(geo) if one is None else one
    if one.length < 2.0 * one.radius:  # stubby: two cuts across it gain little
        return None
    pts, tris = _subdivide(geo.mesh_points, geo.mesh_triangles,
                           _SUBDIVIDE * (one.length + 2.0 * one.radius))
    u = _unit(one.b - one.a)
    if u is None:  # a sphere: nothing to cut across
        return None
    axes = [*geo.axes, u]

    hulls: dict[bytes, np.ndarray] = {}

    def part(mask: np.ndarray) -> np.ndarray:
        key = np.packbits(mask).tobytes()
        if key not in hulls:
            hulls[key] = _hull_points(pts[np.unique(tris[mask])])
        return hulls[key]

    def fit(mask: np.ndarray, refine: bool = False) -> CapsuleFit:
        return fit_capsule(LinkGeometry(geo.link, geo.joint, points=part(mask), axes=axes),
                           refine=refine)

    def along(mask: np.ndarray) -> float:
        # both parts with the one capsule's axis: an upper bound of their fits
        return sum(_axis_fit(_elements(LinkGeometry(geo.link, geo.joint, points=part(m))),
                             u).volume for m in (mask, ~mask))

    # cut across the axis: a coarse scan of the triangle centres, then finer
    s = pts[tris].mean(axis=1) @ u
    scan: dict[float, float] = {}

    def cut(share: float) -> np.ndarray:
        return s <= np.quantile(s, share)

    for share in np.linspace(0.1, 0.9, 9):
        mask = cut(share)
        if mask.any() and not mask.all():
            scan[float(share)] = along(mask)
    if not scan:
        return None
    mid = min(scan, key=scan.__getitem__)
    for share in (mid - 0.05, mid + 0.05):
        mask = cut(share)
        if 0.0 < share < 1.0 and mask.any() and not mask.all():
            scan[float(share)] = along(mask)
    share = min(scan, key=scan.__getitem__)
    if scan[share] > _SPLIT_HOPE * one.volume:
        return None
    mask = cut(share)
    fa, fb = fit(mask), fit(~mask)
    vol = fa.volume + fb.volume
    for _ in range(_SPLIT_ROUNDS):
        # each triangle to the capsule it overshoots less (0: inside)
        over_a = (_seg_dist(pts, fa.a, fa.b) - fa.radius)[tris].max(axis=1)
        over_b = (_seg_dist(pts, fb.a, fb.b) - fb.radius)[tris].max(axis=1)
        new = over_a <= over_b
        if new.all() or not new.any() or np.array_equal(new, mask):
            break
        ga, gb = fit(new), fit(~new)
        if ga.volume + gb.volume >= vol:
            break
        vol, mask, fa, fb = ga.volume + gb.volume, new, ga, gb
    fa, fb = fit(mask, refine=True), fit(~mask, refine=True)
    if fa.volume + fb.volume > SPLIT_GAIN * one.volume:
        return None
    # the capsule nearer the joint origin first
    if np.linalg.norm(fb.a + fb.b) < np.linalg.norm(fa.a + fa.b):
        fa, fb, mask = fb, fa, ~mask
    return fa, fb, pts[np.unique(tris[mask])], pts[np.unique(tris[~mask])]


def _subdivide(pts: np.ndarray, tris: np.ndarray, longest: float) -> tuple[np.ndarray, np.ndarray]:
    """Halve triangles across their longest edge until no edge is longer than ``longest``.

    The halves cover their triangle exactly, so capsules holding every half
    hold the mesh. Returns the vertices (the old ones first) and triangles.
    """
    pts, tris = np.asarray(pts, dtype=float), np.asarray(tris, dtype=int)
    done = []
    for _ in range(30):
        corner = pts[tris]  # (t, 3, 3)
        edge = np.linalg.norm(corner[:, [1, 2, 0]] - corner, axis=2)  # edge k: k -> k+1
        k = np.argmax(edge, axis=1)
        long = edge[np.arange(len(tris)), k] > longest
        done.append(tris[~long])
        tris, k = tris[long], k[long]
        if not len(tris):
            break
        rows = np.arange(len(tris))
        a, b, c = tris[rows, k], tris[rows, (k + 1) % 3], tris[rows, (k + 2) % 3]
        mid = len(pts) + rows
        pts = np.vstack([pts, 0.5 * (pts[a] + pts[b])])
        tris = np.vstack([np.stack([a, mid, c], axis=1), np.stack([mid, b, c], axis=1)])
    return pts, np.vstack(done + [tris])


def fit_capsules(
    model: pin.Model, geometry_model: pin.GeometryModel, *, split: bool = True
) -> tuple[LinkCapsule, ...]:
    """Conservative capsules for every link with collision geometry: one, or two.

    Args:
        model: The Pinocchio model.
        geometry_model: Its collision geometry (meshes and/or primitives).
        split: Try two capsules for mesh links (:func:`fit_two_capsules`).

    Returns:
        Capsules with ``source="fit"``, end points in the frame of the
        carrying joint [m], in the order the links first appear in
        ``geometry_model``: ``<link>_fit``, or ``<link>_fit_0`` and
        ``<link>_fit_1`` for a link with two. Each records the corners of a
        convex polytope holding its part of the geometry
        (:attr:`robots.capsules.LinkCapsule.hull`; None with curved
        primitives). Links without collision objects get none.

    Raises:
        MeshError: A mesh file is missing or unreadable.
        RobotError: A shape that cannot be enclosed.
    """
    out = []
    for geo in link_geometries(model, geometry_model):
        fit = fit_capsule(geo)
        two = fit_two_capsules(geo, fit) if split else None
        if two is None:
            hull = _solid_hull(geo.points) if geo.polytope else None
            out.append(LinkCapsule(f"{geo.link}_fit", geo.link, geo.joint, fit.a, fit.b,
                                   fit.radius, "fit", hull))
            continue
        for k, (f, part) in enumerate(((two[0], two[2]), (two[1], two[3]))):
            hull = _solid_hull(part)
            out.append(LinkCapsule(f"{geo.link}_fit_{k}", geo.link, geo.joint, f.a, f.b,
                                   f.radius, "fit", hull))
    return tuple(out)


#: Tolerance of the hull test of :func:`capsules_enclose` [m]: a nanometre, under the
#: 1e-7 m that the refinement takes off every hull distance (``GJK_SLACK``). Capsules get
#: none: the fit leaves :data:`SLACK` of room on every radius, by the same distances.
ENCLOSE_TOL = 1e-9
#: Halvings of a split link's triangle, at most, to find pieces that its two capsules hold
#: (the fit halves long triangles first, and may give the halves to different capsules).
_PIECE_ROUNDS = 12
#: Pieces at most in one round of that halving (beyond, the capsules are refused).
_MAX_PIECES = 20_000


def _hull_faces(hull: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The faces of the convex hull of ``hull``'s corners: normals (m, 3), offsets (m,).

    From coal (its own Qhull, the polytope the refinement measures against), so no
    other library is needed; inside is ``normal . x + offset <= 0``. None: not a solid.
    """
    vec = coal.StdVec_Vec3s()
    vec.extend(list(np.asarray(hull, dtype=float)))
    poly = coal.Convex.convexHull(vec, False, "")
    m = poly.num_normals_and_offsets
    if m < 4:
        return None
    return (np.array([poly.normal(i) for i in range(m)]).reshape(-1, 3),
            np.array([poly.offset(i) for i in range(m)]))


def _inside(faces: tuple[np.ndarray, np.ndarray] | None, pts: np.ndarray) -> np.ndarray:
    """Which points (n, 3) lie in a hull of :func:`_hull_faces` (within the tolerance)."""
    if faces is None:  # not a solid: holds nothing
        return np.zeros(len(pts), dtype=bool)
    normals, offsets = faces
    return np.all(pts @ normals.T + offsets <= ENCLOSE_TOL, axis=1)


def _circles_inside(c: LinkCapsule, centres: np.ndarray, normals: np.ndarray,
                    radii: np.ndarray) -> bool:
    """Whether every circle (rim of a cylinder, base of a cone) lies in capsule ``c``.

    Enough (not necessary), per circle, either: its points' distance from the axis
    line is at most the centre's plus the circle's radius, and their place along the
    axis is within the circle's radius times the sine of its tilt (exact for a circle
    square to the axis, as the fit takes it); or the corners of its circumscribed
    polygon, which the fit encloses for a tilted one, are in the capsule.
    """
    if not len(radii):
        return True
    ab = c.b - c.a
    length = float(np.linalg.norm(ab))
    if length > 0.0:
        u = ab / length
        rel = centres - c.a
        t = rel @ u
        off = np.linalg.norm(rel - t[:, None] * u, axis=1)
        n = normals / np.linalg.norm(normals, axis=1)[:, None]
        tilt = np.linalg.norm(np.cross(n, u), axis=1)  # sine of the angle to the axis
        reach = radii * tilt
        over = np.maximum(0.0, np.maximum(reach - t, t + reach - length))
        square = np.hypot(off + radii, over) <= c.radius
    else:
        square = np.zeros(len(radii), dtype=bool)
    ang = 2.0 * np.pi * np.arange(_CIRCLE_SIDES) / _CIRCLE_SIDES
    grow = 1.0 / math.cos(math.pi / _CIRCLE_SIDES)
    for i in np.flatnonzero(~square):
        e1, e2 = _basis(normals[i] / np.linalg.norm(normals[i]))
        ring = centres[i] + (radii[i] * grow) * (np.cos(ang)[:, None] * e1
                                                 + np.sin(ang)[:, None] * e2)
        if np.any(_seg_dist(ring, c.a, c.b) > c.radius):
            return False
    return True


def _held(caps: Sequence[LinkCapsule], corners: np.ndarray,
          faces: Sequence | None = None) -> tuple[np.ndarray, bool]:
    """Triangles (t, 3, 3) wholly inside one capsule and its hull (if it has one).

    ``faces``: each capsule's :func:`_hull_faces` (None where it has no hull), if known.

    Returns:
        Which are held, and whether every corner lies in some capsule and its hull
        (when one does not, no piece of its triangle can be held either).
    """
    if faces is None:
        faces = [None if c.hull is None else _hull_faces(c.hull) for c in caps]
    flat = corners.reshape(-1, 3)
    held = np.zeros(len(corners), dtype=bool)
    anywhere = np.zeros(len(flat), dtype=bool)
    for c, f in zip(caps, faces, strict=True):
        inside = _seg_dist(flat, c.a, c.b) <= c.radius
        if c.hull is not None:
            inside &= _inside(f, flat)
        anywhere |= inside
        held |= inside.reshape(-1, 3).all(axis=1)
    return held, bool(anywhere.all())


def _split_held(caps: Sequence[LinkCapsule], corners: np.ndarray) -> bool:
    """Whether every triangle (t, 3, 3) is held by the two capsules, piece by piece.

    A triangle not held whole is halved across its longest edge (as the fit's
    ``_subdivide`` halves it), again and again (at most :data:`_PIECE_ROUNDS`
    times, and never past a corner that no capsule holds), until every piece is
    held by one capsule and its hull; the pieces cover it exactly.
    """
    faces = [None if c.hull is None else _hull_faces(c.hull) for c in caps]  # (once)
    held, everywhere = _held(caps, corners, faces)
    todo = corners[~held]
    for _ in range(_PIECE_ROUNDS):
        if not len(todo):
            return True
        if not everywhere or len(todo) > _MAX_PIECES:
            return False
        edge = np.linalg.norm(todo[:, [1, 2, 0]] - todo, axis=2)  # edge k: k -> k+1
        k = np.argmax(edge, axis=1)
        rows = np.arange(len(todo))
        a, b, c = todo[rows, k], todo[rows, (k + 1) % 3], todo[rows, (k + 2) % 3]
        mid = 0.5 * (a + b)
        pieces = np.concatenate([np.stack([a, mid, c], axis=1), np.stack([mid, b, c], axis=1)])
        held, everywhere = _held(caps, pieces, faces)
        todo = pieces[~held]
    return not len(todo)


def capsules_enclose(model: pin.Model, geometry_model: pin.GeometryModel,
                     caps: Sequence[LinkCapsule]) -> bool:
    """Whether ``caps`` can be :func:`fit_capsules`' result for this geometry, soundly.

    The capsules must be named, ordered and carried as :func:`fit_capsules`
    names them, one or two (meshes only) per link with collision geometry,
    and must *enclose* it. One capsule: every corner of the link in it (and in
    its hull, which only a link of corners has), every ball and circle in it
    (a ball by its centre's distance plus its radius; a circle as
    :func:`_circles_inside` says, which may refuse a tight fit of a tilted
    one). Two capsules: every mesh triangle, or every piece of its halving, in
    one of them and in its hull (where it has one). What the refinement's
    bounds rest on is so checked, whoever made the capsules; a refusal only
    means fitting again. About 15-20 ms for the UR5 or the Panda, against
    0.35-0.55 s of fitting.

    Args:
        model: The Pinocchio model.
        geometry_model: Its collision geometry.
        caps: Capsules, e.g. from a disk cache.

    Returns:
        True when they pass every check.
    """
    geos = link_geometries(model, geometry_model)
    k = 0
    for geo in geos:
        mine = list(caps[k:k + 2])
        one = [f"{geo.link}_fit"]
        two = [f"{geo.link}_fit_0", f"{geo.link}_fit_1"]
        if [c.name for c in mine[:1]] == one:
            mine = mine[:1]
        elif geo.meshes_only and [c.name for c in mine] == two:
            pass
        else:
            return False
        k += len(mine)
        if any(c.link != geo.link or c.joint != geo.joint for c in mine):
            return False
        if len(mine) == 1:
            c = mine[0]
            if (np.any(_seg_dist(geo.points, c.a, c.b) > c.radius)
                    or np.any(_seg_dist(geo.ball_centres, c.a, c.b) + geo.ball_radii > c.radius)
                    or not _circles_inside(c, geo.circle_centres, geo.circle_normals,
                                           geo.circle_radii)):
                return False
            if c.hull is not None and not (geo.polytope
                                           and _inside(_hull_faces(c.hull), geo.points).all()):
                return False
            continue
        if not len(geo.mesh_triangles) or not _split_held(mine,
                                                          geo.mesh_points[geo.mesh_triangles]):
            return False
    return k == len(caps)
