"""Certified separation of convex pieces of meshes, compiled (numba): "farther apart than t?".

A link's URDF collision mesh is covered by convex pieces: slabs of it across
its principal axis (:func:`mesh_pieces`). Two meshes are farther apart than a
threshold when every pair of their pieces is, and for one pair of pieces this
module finds a direction ``u`` with GJK (Gilbert, Johnson and Keerthi 1988: the
closest point of the Minkowski difference ``A - B`` to the origin) and takes the
*support gap* along it,

    gap(u) = min over a in A of u.a  -  max over b in B of u.b   (|u| = 1),

a lower bound on the distance of the two hulls for *any* unit ``u``: for
every a and b, ``|a - b| >= u.(a - b) >= gap(u)``. The bound comes from the
vertices themselves, so it does not rest on GJK's convergence or its simplex
arithmetic: GJK only picks ``u``, and a poorly picked one gives a smaller bound,
still valid. A bounding sphere per piece settles the pairs that are far apart
without GJK (the spheres' distance is a lower bound too).

Rounding: the vertices are placed and projected in double precision, so a
bound is within a few ulps of the coordinates' magnitude (about 1e-15 m in a
workcell of a few metres) of its exact value; callers compare bounds with a
threshold that carries a slack many orders of magnitude larger
(:data:`planner.world.self_pairs.PIECES_SLACK`).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from planner.errors import GeometryError

__all__ = ["SLABS", "MeshPieces", "mesh_pieces", "pair_bound", "pieces_apart"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

#: Slabs a mesh is cut into across its principal axis.
SLABS = 16
#: GJK iterations per pair of pieces (it converges in far fewer on these hulls).
_MAX_ITERATIONS = 64
#: GJK stops when ``|v|^2 - v.w`` is below this share of ``|v|^2`` (converged).
_REL_TOL = 1e-12


class MeshPieces:
    """Convex pieces covering one mesh, in the frame of the joint that carries it.

    Attributes:
        vertices: Every piece's points (its hull's vertices among them), piece after
            piece, (V, 3) [m].
        offsets: Piece p's points are ``vertices[offsets[p]:offsets[p + 1]]``, (P + 1,).
        centres: A centre per piece, (P, 3) [m].
        radii: Each piece lies within this distance of its centre, (P,) [m].
    """

    def __init__(self, vertices: np.ndarray, offsets: np.ndarray, centres: np.ndarray,
                 radii: np.ndarray) -> None:
        """Keep the arrays (contiguous, read-only).

        Args:
            vertices: The pieces' points (V, 3) [m].
            offsets: Where each piece's points start, and the end (P + 1,).
            centres: A centre per piece (P, 3) [m].
            radii: The radius about it that holds the piece (P,) [m].
        """
        self.vertices = _frozen(vertices, np.float64)
        self.offsets = _frozen(offsets, np.int64)
        self.centres = _frozen(centres, np.float64)
        self.radii = _frozen(radii, np.float64)

    def __len__(self) -> int:
        """The number of pieces."""
        return len(self.radii)

    def piece(self, p: int) -> np.ndarray:
        """The points of one piece.

        Args:
            p: The piece, in ``0 .. len(self) - 1``.

        Returns:
            Its points (n, 3) [m].
        """
        return self.vertices[self.offsets[p]:self.offsets[p + 1]]


def _frozen(a: np.ndarray, dtype: type) -> np.ndarray:
    out = np.ascontiguousarray(a, dtype=dtype)
    out.setflags(write=False)
    return out


def mesh_pieces(vertices: np.ndarray, triangles: np.ndarray, slabs: int = SLABS
                ) -> MeshPieces | None:
    """Cover a triangle mesh with convex pieces: its slabs across its principal axis.

    The planes that cut the mesh into ``slabs`` slabs of equal width are normal to
    the principal axis of its vertices. The part of a triangle within a slab is a
    convex polygon whose corners are the triangle's vertices inside the slab and
    the points where its edges cross the slab's two planes; so the hull of a
    slab's vertices and of those crossing points holds every triangle's part in
    it, and the pieces together hold the whole surface. The least distance
    between two meshes' pieces is then a lower bound on the distance of their
    triangles. A long triangle (a tube's side runs its whole length) is cut into
    its slabs' parts, so each piece hugs its part of the link.

    Args:
        vertices: The mesh's vertices (V, 3) [m], in the frame wanted for the pieces.
        triangles: Vertex indices of its triangles (T, 3).
        slabs: Number of slabs.

    Returns:
        The pieces (empty slabs left out), or None for a mesh without triangles.

    Raises:
        GeometryError: If ``slabs`` is not positive.
    """
    if int(slabs) < 1:
        raise GeometryError(f"mesh_pieces: slabs must be a positive integer, got {slabs!r}")
    v = np.asarray(vertices, dtype=float)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if not len(t) or not len(v):
        return None
    used = np.unique(t)
    axis = np.linalg.svd(v[used] - v[used].mean(axis=0), full_matrices=False)[2][0]
    x = v @ axis
    planes = np.linspace(x[used].min(), x[used].max(), slabs + 1)
    edges = np.unique(np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]),
                              axis=1), axis=0)
    xa, xb = x[edges[:, 0]], x[edges[:, 1]]
    crossing = []
    for p in planes:  # where the edges cross each plane
        hit = ((xa < p) & (xb > p)) | ((xa > p) & (xb < p))
        a, b = v[edges[hit, 0]], v[edges[hit, 1]]
        s = (p - xa[hit]) / (xb[hit] - xa[hit])
        crossing.append(a + s[:, None] * (b - a))
    xu = x[used]
    points, offsets, centres, radii = [], [0], [], []
    for k in range(slabs):
        lo = -math.inf if k == 0 else planes[k]  # (the outer slabs take what rounding left out)
        hi = math.inf if k == slabs - 1 else planes[k + 1]
        p = np.concatenate([v[used[(xu >= lo) & (xu <= hi)]], crossing[k], crossing[k + 1]])
        if not len(p):
            continue
        mid = 0.5 * (p.min(axis=0) + p.max(axis=0))
        r = float(np.sqrt(((p - mid) ** 2).sum(axis=1)).max())
        points.append(p)
        offsets.append(offsets[-1] + len(p))
        centres.append(mid)
        radii.append(r * (1.0 + 1e-9) + 1e-12)  # (every point inside, rounding included)
    return MeshPieces(np.concatenate(points), np.array(offsets), np.array(centres),
                      np.array(radii))


def pieces_apart(rot_a: np.ndarray, pos_a: np.ndarray, a: MeshPieces, rot_b: np.ndarray,
                 pos_b: np.ndarray, b: MeshPieces, threshold: float) -> bool:
    """Whether every piece of ``a`` is certified at least ``threshold`` from every piece of ``b``.

    Args:
        rot_a: Rotation of ``a``'s frame in the world (3, 3).
        pos_a: Its position (3,) [m].
        a: The first mesh's pieces.
        rot_b: Rotation of ``b``'s frame (3, 3).
        pos_b: Its position (3,) [m].
        b: The second mesh's pieces.
        threshold: [m].

    Returns:
        True when a lower bound of every pair's distance is at least ``threshold``
        (the meshes are that far apart); False when some pair's is not (the meshes
        may still be), and always for a threshold that is not positive (a bound of
        the pieces' penetration says nothing of the whole triangles').
    """
    if not threshold > 0.0:
        return False
    return bool(_apart(_c(rot_a), _c(pos_a), a.vertices, a.offsets, a.centres, a.radii,
                       _c(rot_b), _c(pos_b), b.vertices, b.offsets, b.centres, b.radii,
                       float(threshold)))


def pair_bound(rot_a: np.ndarray, pos_a: np.ndarray, va: np.ndarray, rot_b: np.ndarray,
               pos_b: np.ndarray, vb: np.ndarray, threshold: float = math.inf) -> float:
    """The support-gap lower bound [m] on the distance of two point sets' hulls.

    GJK runs until it converges, or until the bound reaches ``threshold`` or the
    distance is known to be below it (the loop :func:`pieces_apart` runs).

    Args:
        rot_a: Rotation of the first set's frame (3, 3).
        pos_a: Its position (3,) [m].
        va: The first set's points in its frame (n, 3) [m].
        rot_b: Rotation of the second set's frame (3, 3).
        pos_b: Its position (3,) [m].
        vb: The second set's points (m, 3) [m].
        threshold: Where GJK may stop [m] (inf: at convergence).

    Returns:
        A lower bound of the distance of the hulls (``-inf`` where they meet).

    Raises:
        GeometryError: If a set has no points or points of other than 3 coordinates.
    """
    for what, pts in (("va", va), ("vb", vb)):
        shape = np.shape(pts)
        if len(shape) != 2 or shape[0] < 1 or shape[1] != 3:
            raise GeometryError(f"pair_bound: {what} must hold points of shape (n >= 1, 3), "
                                f"got {shape}")
    return float(_bound(_c(rot_a), _c(pos_a), _c(va), _c(rot_b), _c(pos_b), _c(vb),
                        float(threshold)))


def _c(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


# -- compiled ----------------------------------------------------------------------------


@_jit
def _place(rot: Any, pos: Any, x: float, y: float, z: float) -> tuple:
    """The point (x, y, z) of a frame, in the world."""
    return (rot[0, 0] * x + rot[0, 1] * y + rot[0, 2] * z + pos[0],
            rot[1, 0] * x + rot[1, 1] * y + rot[1, 2] * z + pos[1],
            rot[2, 0] * x + rot[2, 1] * y + rot[2, 2] * z + pos[2])


@_jit
def _support(rot: Any, pos: Any, v: Any, dx: float, dy: float, dz: float) -> tuple:
    """The point of ``v`` (placed by rot, pos) farthest along the world direction d."""
    # the direction in the set's frame: rot^T d
    lx = rot[0, 0] * dx + rot[1, 0] * dy + rot[2, 0] * dz
    ly = rot[0, 1] * dx + rot[1, 1] * dy + rot[2, 1] * dz
    lz = rot[0, 2] * dx + rot[1, 2] * dy + rot[2, 2] * dz
    best = 0
    top = -np.inf
    for i in range(v.shape[0]):
        s = lx * v[i, 0] + ly * v[i, 1] + lz * v[i, 2]
        if s > top:
            top = s
            best = i
    return _place(rot, pos, v[best, 0], v[best, 1], v[best, 2])


@_jit
def _dot(a: tuple, b: tuple) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@_jit
def _sub(a: tuple, b: tuple) -> tuple:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@_jit
def _axpy(s: float, a: tuple, b: tuple) -> tuple:
    """The point ``b + s a``."""
    return (b[0] + s * a[0], b[1] + s * a[1], b[2] + s * a[2])


@_jit
def _closest_segment(a: tuple, b: tuple) -> tuple:
    """Closest point to the origin on segment ab; the ends it needs (bit 1: a, bit 2: b)."""
    ab = _sub(b, a)
    den = _dot(ab, ab)
    t = -_dot(a, ab)
    if t <= 0.0 or den <= 0.0:
        return a, 1
    if t >= den:
        return b, 2
    return _axpy(t / den, ab, a), 3


@_jit
def _closest_triangle(a: tuple, b: tuple, c: tuple) -> tuple:
    """Closest point to the origin on triangle abc; the vertices it needs (bits 1, 2, 4).

    Ericson, *Real-Time Collision Detection* (2005), 5.1.5, with p the origin.
    """
    ab = _sub(b, a)
    ac = _sub(c, a)
    ap = (-a[0], -a[1], -a[2])
    d1 = _dot(ab, ap)
    d2 = _dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return a, 1
    bp = (-b[0], -b[1], -b[2])
    d3 = _dot(ab, bp)
    d4 = _dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return b, 2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        return _axpy(d1 / (d1 - d3), ab, a), 3
    cp = (-c[0], -c[1], -c[2])
    d5 = _dot(ab, cp)
    d6 = _dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return c, 4
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        return _axpy(d2 / (d2 - d6), ac, a), 5
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        return _axpy((d4 - d3) / ((d4 - d3) + (d5 - d6)), _sub(c, b), b), 6
    den = va + vb + vc
    if not den > 0.0:
        p, m = _closest_segment(a, b)
        q, n = _closest_segment(a, c)
        if _dot(q, q) < _dot(p, p):
            p, m = q, (1 if n == 1 else (4 if n == 2 else 5))
        return p, m
    v = vb / den
    w = vc / den
    return (a[0] + ab[0] * v + ac[0] * w, a[1] + ab[1] * v + ac[1] * w,
            a[2] + ab[2] * v + ac[2] * w), 7


@_jit
def _bound(rot_a: Any, pos_a: Any, va: Any, rot_b: Any, pos_b: Any, vb: Any,
           threshold: float) -> float:
    """GJK on the Minkowski difference; the best support-gap bound it meets (see the module)."""
    # a first point of A - B: one vertex of each
    pa = _place(rot_a, pos_a, va[0, 0], va[0, 1], va[0, 2])
    pb = _place(rot_b, pos_b, vb[0, 0], vb[0, 1], vb[0, 2])
    v = _sub(pa, pb)
    s0 = v
    s1 = v
    s2 = v
    n = 1
    best = -np.inf
    for _ in range(_MAX_ITERATIONS):
        vv = _dot(v, v)
        if not vv > 0.0:
            return -np.inf  # (the origin is in A - B: the hulls meet)
        vn = math.sqrt(vv)
        # w: the point of A - B least along v (A's support along -v minus B's along v)
        w = _sub(_support(rot_a, pos_a, va, -v[0], -v[1], -v[2]),
                 _support(rot_b, pos_b, vb, v[0], v[1], v[2]))
        vw = _dot(v, w)
        gap = vw / vn  # min over A - B of u.x, u = v / |v|: the support gap
        if gap > best:
            best = gap
        if best >= threshold:
            return best  # cleared
        if threshold < np.inf and vn < threshold:
            return best  # the distance, at most |v|, is below the threshold
        if vv - vw <= _REL_TOL * vv:
            return best  # converged
        # the closest point to the origin of the simplex with w, and the points it needs
        if n == 1:
            v, m = _closest_segment(s0, w)
            if m == 1:
                n = 1
            elif m == 2:
                s0, n = w, 1
            else:
                s1, n = w, 2
        elif n == 2:
            v, m = _closest_triangle(s0, s1, w)
            pts = (s0, s1, w)
            n = 0
            t0, t1 = s0, s0
            for i in range(3):
                if m & (1 << i):
                    if n == 0:
                        t0 = pts[i]
                    else:
                        t1 = pts[i]
                    n += 1
            if n == 3:
                s0, s1, s2 = pts[0], pts[1], pts[2]
            else:
                s0, s1 = t0, t1
        else:
            # a tetrahedron: the origin inside it means the hulls meet; else its nearest face
            tri = ((s0, s1, w), (s0, s2, w), (s1, s2, w), (s0, s1, s2))
            inside = True
            far = (s2, s1, s0, w)
            for f in range(4):
                a, b, c = tri[f]
                nrm = (
                    (b[1] - a[1]) * (c[2] - a[2]) - (b[2] - a[2]) * (c[1] - a[1]),
                    (b[2] - a[2]) * (c[0] - a[0]) - (b[0] - a[0]) * (c[2] - a[2]),
                    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]),
                )
                so = -_dot(nrm, a)
                sf = _dot(nrm, _sub(far[f], a))
                if not so * sf > 0.0:  # (a flat tetrahedron holds nothing: its faces decide)
                    inside = False
            if inside:
                return -np.inf
            dbest = np.inf
            pts = tri[3]
            mm = 7
            for f in range(4):
                p, m = _closest_triangle(tri[f][0], tri[f][1], tri[f][2])
                dp = _dot(p, p)
                if dp < dbest:
                    dbest = dp
                    v = p
                    pts = tri[f]
                    mm = m
            n = 0
            t0, t1, t2 = pts[0], pts[0], pts[0]
            for i in range(3):
                if mm & (1 << i):
                    if n == 0:
                        t0 = pts[i]
                    elif n == 1:
                        t1 = pts[i]
                    else:
                        t2 = pts[i]
                    n += 1
            s0, s1, s2 = t0, t1, t2
    return best


@_jit
def _apart(rot_a: Any, pos_a: Any, va: Any, off_a: Any, cen_a: Any, rad_a: Any,
           rot_b: Any, pos_b: Any, vb: Any, off_b: Any, cen_b: Any, rad_b: Any,
           threshold: float) -> bool:
    """The loop of :func:`pieces_apart`."""
    pa = off_a.shape[0] - 1
    pb = off_b.shape[0] - 1
    for i in range(pa):
        ca = _place(rot_a, pos_a, cen_a[i, 0], cen_a[i, 1], cen_a[i, 2])
        for j in range(pb):
            cb = _place(rot_b, pos_b, cen_b[j, 0], cen_b[j, 1], cen_b[j, 2])
            d = _sub(ca, cb)
            if math.sqrt(_dot(d, d)) - rad_a[i] - rad_b[j] >= threshold:
                continue  # (the bounding spheres are that far apart)
            if _bound(rot_a, pos_a, va[off_a[i]:off_a[i + 1]], rot_b, pos_b,
                      vb[off_b[j]:off_b[j + 1]], threshold) < threshold:
                return False
    return True
