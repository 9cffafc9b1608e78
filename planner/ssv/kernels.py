"""Distance kernels between the core primitives: point, segment, rectangle.

Each kernel takes an operations table (:class:`~planner.ssv.ops.Ops`) and the
float components of the cores (tuples of coordinates [m]; rotations as 9
row-major components) and returns squared distances [m^2] with the
parameters of the closest points. The same source runs on Python floats and
on NumPy arrays, bit for bit alike (see :mod:`planner.ssv.ops`).

Algorithms (all in double precision, no iteration, no tolerance):

* **Point-segment** (Fig. 2). Project the point on the segment's line,
  ``t = clamp((p - a).d / d.d, 0, 1)``; the distance is ``|p - (a + t d)|``.
  Computing the distance from the difference vector (never from a formula like
  ``|w|^2 - (w.d)^2/|d|^2``) keeps the error at a few ulps of the coordinates.

* **Segment-segment** (Fig. 3). The squared distance ``|P(s) - Q(t)|^2`` is a
  convex quadratic on the unit square. The stationary point of the two lines
  is computed from the 2x2 normal equations with the denominator
  ``|d1 x d2|^2`` taken from the cross product (not ``a e - b^2``, which
  cancels catastrophically for nearly parallel lines) and refined by two
  Newton steps whose right-hand side is the separation between ``P(s)`` and
  the closest point of the other line; that separation is small, so the
  step's error scales with it instead of with the segment length, and the
  error left after the steps is below ~2e-12 times the length at any angle.
  Ericson's clamped sequence (Real-Time Collision Detection, 5.1.9) then
  gives the exact minimiser over the square: ``s <- clamp(s)``,
  ``t <- clamp(T(s))``, ``s <- clamp(S(t))``, where ``T``/``S`` project a
  point of one line onto the other segment -- the paper's fallback of
  endpoint-against-segment distances for intersecting segments is contained
  in these clamps. Parallel and collinear segments (``sin^2(angle) < 1e-24``)
  start from ``s = 0``, for which the sequence is exact as well; intersecting
  segments give 0; zero-length segments need no special case because every
  division is by ``max(|d|^2, 1e-300)``.

* **Point-rectangle**. Express the point in the rectangle frame, clamp its
  local ``x, y`` to the half extents; the distance is the length of the residual.

* **Segment-rectangle** (Fig. 4). In the rectangle frame the squared distance
  ``f(s) = dx(s)^2 + dy(s)^2 + z(s)^2`` (``dx`` = distance of ``x(s)`` to
  ``[-hx, hx]``) is a convex, continuously differentiable, piecewise quadratic
  function of the line parameter. Each piece is a state of the closest
  rectangle feature: the plate interior (``z(s)^2``; its stationary point is
  the plane crossing of Fig. 4, where the distance is 0 when the crossing lies
  on the plate, i.e. the endpoints are on opposite sides and the projection is
  on the rectangle), one of the four edges (distance to the edge line, the
  "edges as cylinders" fallback of the paper) or one of the four corners. As
  ``f'`` is monotone, the signs of ``f'`` at the four breakpoints
  ``x(s) = +-hx``, ``y(s) = +-hy`` tell which piece holds the minimiser over
  the whole line; that piece's quadratic is stationary there. Its stationary
  point, clamped into the piece (needed only when the piece is flat, e.g. a
  segment parallel to the plate) and then into ``[0, 1]`` (1-D convexity; this
  yields the endpoint projections ``P7``/``P8`` when the minimiser lies
  beyond an end), is the exact minimiser. This equals the paper's minimum
  over "crossing", "endpoints against the plate" and "segment against the
  four edges", evaluated as one segment-feature distance instead of four
  segment-segment ones. Because the edges are axis aligned in the rectangle
  frame, a segment nearly parallel to an edge only makes some direction
  components small; nothing cancels.

* **Rectangle-rectangle**. If the plates are apart, one of the two closest
  points can be chosen on an edge, and if they intersect an edge of one plate
  meets the other plate; so the core distance is the minimum over the four
  edges of each plate against the other plate (segment-rectangle, which
  includes the crossing test).

Accuracy: every result is the distance of an actual pair of core points,
computed from their difference vector, so it is never too small by more than
rounding. Against the exact rational oracle of :mod:`planner.ssv.oracle` the
error is a few 1e-16 m for metre-sized shapes, degenerate configurations
included, and below ~1e-12 m for nearly parallel crossing segments at any
angle.
"""

from __future__ import annotations

from typing import Any

from planner.ssv.ops import Ops

__all__ = [
    "dir_to_local",
    "min_d2",
    "point_rect_local",
    "point_segment",
    "rect_rect",
    "rect_vertices_in",
    "segment_rect",
    "segment_rect_local",
    "segment_segment",
    "to_local",
]

# Floor for denominators that are squared lengths [m^2]; a zero-length vector
# then gives parameter 0 instead of 0/0.
_TINY = 1e-300
# Two segments count as parallel below sin^2(angle) = 1e-24 (angle 1e-12 rad);
# the clamped projections alone are then exact to ~1e-12 * length.
_PARALLEL = 1e-24
# A local direction component [m] at most this small is treated as zero.
_FLAT = 1e-150
# "Unbounded" end of a parameter interval.
_BIG = 1e300


def point_segment(o: Ops, p: tuple, a: tuple, b: tuple) -> tuple[Any, Any]:
    """Point-segment (Fig. 2): squared distance and segment parameter ``t``.

    Args:
        o: Operations table.
        p: Point components.
        a: Segment start components.
        b: Segment end components.

    Returns:
        ``(d2, t)`` with the closest point ``a + t (b - a)``.
    """
    px, py, pz = p
    ax, ay, az = a
    dx = b[0] - ax
    dy = b[1] - ay
    dz = b[2] - az
    wx = px - ax
    wy = py - ay
    wz = pz - az
    t = o.clamp01((wx * dx + wy * dy + wz * dz) / o.maximum(dx * dx + dy * dy + dz * dz, _TINY))
    ex = wx - t * dx
    ey = wy - t * dy
    ez = wz - t * dz
    return ex * ex + ey * ey + ez * ez, t


def segment_segment(o: Ops, p0: tuple, p1: tuple, q0: tuple, q1: tuple) -> list[tuple]:
    """Segment-segment (Fig. 3): squared distance and parameters ``(s, t)``.

    The interior stationary point ``s`` of the two lines is computed with the
    denominator ``|d1 x d2|^2`` from the cross product and refined by two
    Newton steps whose right-hand side is the separation between ``P(s)`` and
    the closest point of line Q. Then Ericson's clamped sequence
    ``s <- clamp(s)``, ``t <- clamp(T(s))``, ``s <- clamp(S(t))`` (``T``,
    ``S``: best parameter on one line for a point of the other) gives the
    exact minimiser over the unit square. For (nearly) parallel segments the
    interior step is skipped (``s = 0``), for which the sequence is exact too.

    Args:
        o: Operations table.
        p0: Start of segment P.
        p1: End of segment P.
        q0: Start of segment Q.
        q1: End of segment Q.

    Returns:
        One ``(d2, s, t)`` tuple in a list; closest points ``P(s)``, ``Q(t)``.
    """
    p0x, p0y, p0z = p0
    q0x, q0y, q0z = q0
    d1x = p1[0] - p0x
    d1y = p1[1] - p0y
    d1z = p1[2] - p0z
    d2x = q1[0] - q0x
    d2y = q1[1] - q0y
    d2z = q1[2] - q0z
    rx = p0x - q0x
    ry = p0y - q0y
    rz = p0z - q0z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    b = d1x * d2x + d1y * d2y + d1z * d2z
    c = d1x * rx + d1y * ry + d1z * rz
    f = d2x * rx + d2y * ry + d2z * rz
    # |d1 x d2|^2 without the cancellation of a*e - b*b.
    nx = d1y * d2z - d1z * d2y
    ny = d1z * d2x - d1x * d2z
    nz = d1x * d2y - d1y * d2x
    nn = nx * nx + ny * ny + nz * nz
    thr = _PARALLEL * a * e + _TINY
    inv = (nn > thr) / o.maximum(nn, thr)
    ie = 1.0 / o.maximum(e, _TINY)
    s = (b * f - c * e) * inv
    # Newton steps from u = P(s) - Q(T(s)), T(s) = the point of line Q closest
    # to P(s): u is perpendicular to Q and small (~ angle * error of s), so a
    # step's error scales with |u| instead of |r|. With the rounding of u the
    # error of s goes roughly eps/angle^2 -> eps/angle^2 * (eps/angle)^k.
    for _ in range(2):
        t = (b * s + f) * ie
        ux = rx + s * d1x - t * d2x
        uy = ry + s * d1y - t * d2y
        uz = rz + s * d1z - t * d2z
        cu = d1x * ux + d1y * uy + d1z * uz
        fu = d2x * ux + d2y * uy + d2z * uz
        s = s + (b * fu - cu * e) * inv
    s = o.clamp01(s)
    t = o.clamp01((b * s + f) * ie)
    s = o.clamp01((b * t - c) / o.maximum(a, _TINY))
    ux = rx + s * d1x - t * d2x
    uy = ry + s * d1y - t * d2y
    uz = rz + s * d1z - t * d2z
    return [(ux * ux + uy * uy + uz * uz, s, t)]


def dir_to_local(o: Ops, d: tuple, rot: tuple) -> tuple[Any, Any, Any]:
    """Express a world direction in a rectangle frame: ``R^T d``.

    Args:
        o: Operations table (unused; kept for a uniform signature).
        d: Direction components.
        rot: Row-major 3x3 rotation (9 components).

    Returns:
        Local ``(x, y, z)``.
    """
    wx, wy, wz = d
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    return (
        r00 * wx + r10 * wy + r20 * wz,
        r01 * wx + r11 * wy + r21 * wz,
        r02 * wx + r12 * wy + r22 * wz,
    )


def to_local(o: Ops, p: tuple, c: tuple, rot: tuple) -> tuple[Any, Any, Any]:
    """Express a world point in a rectangle frame: ``R^T (p - c)``.

    Args:
        o: Operations table (unused; kept for a uniform signature).
        p: Point components [m].
        c: Frame origin components [m].
        rot: Row-major 3x3 rotation (9 components); columns are local axes.

    Returns:
        Local ``(x, y, z)`` [m].
    """
    return dir_to_local(o, (p[0] - c[0], p[1] - c[1], p[2] - c[2]), rot)


def point_rect_local(o: Ops, x: Any, y: Any, z: Any, hx: Any, hy: Any) -> Any:
    """Squared distance of a local point to the rectangle ``|x|<=hx, |y|<=hy, z=0``.

    Args:
        o: Operations table.
        x: Local x [m].
        y: Local y [m].
        z: Local z [m].
        hx: Half extent along x [m].
        hy: Half extent along y [m].

    Returns:
        Squared distance [m^2].
    """
    ex = o.maximum(o.abs(x) - hx, 0.0)
    ey = o.maximum(o.abs(y) - hy, 0.0)
    return ex * ex + ey * ey + z * z


def segment_rect_local(o: Ops, a: tuple, d: tuple, hx: Any, hy: Any) -> list[tuple]:
    """Segment-rectangle (Fig. 4): squared distance and parameter, rectangle frame.

    See the module docstring: ``f(s) = dx(s)^2 + dy(s)^2 + z(s)^2`` is convex
    and continuously differentiable, so its minimiser over the whole line lies
    in the piece (closest-feature state) that the signs of ``f'`` at the four
    breakpoints select, and that state's quadratic is stationary there.
    Clamping the stationary point into the state's piece (which matters only
    when the quadratic is flat, e.g. a segment parallel to the plate) and then
    into ``[0, 1]`` gives the exact minimiser over the segment (1-D convexity).

    Args:
        o: Operations table.
        a: Local segment start ``(x, y, z)`` [m].
        d: Local segment direction ``b - a`` [m].
        hx: Half extent along x [m].
        hy: Half extent along y [m].

    Returns:
        One ``(d2, s)`` tuple in a list; the closest segment point is
        ``a + s d``, the closest rectangle point its local ``(x, y)`` clamped
        to the extents.
    """
    ax, ay, az = a
    dx, dy, dz = d
    nhx = -hx
    nhy = -hy
    dzaz = dz * az
    dzdz = dz * dz

    # Breakpoints x(s) = -+hx, y(s) = -+hy on the whole line. A direction
    # component <= _FLAT counts as zero (coordinate constant along the line).
    zx = o.abs(dx) <= _FLAT
    zy = o.abs(dy) <= _FLAT
    idx = (1.0 - zx) / (dx + zx)
    idy = (1.0 - zy) / (dy + zy)
    wxl = nhx - ax
    wxh = hx - ax
    wyl = nhy - ay
    wyh = hy - ay
    sxl = wxl * idx
    sxh = wxh * idx
    syl = wyl * idy
    syh = wyh * idy

    # f'(s)/2 at the breakpoints; the breaking coordinate's term is 0 there.
    def _g_x(s: Any) -> Any:
        y = ay + s * dy
        return (y - o.clamp(y, nhy, hy)) * dy + (dzaz + s * dzdz)

    def _g_y(s: Any) -> Any:
        x = ax + s * dx
        return (x - o.clamp(x, nhx, hx)) * dx + (dzaz + s * dzdz)

    # State at the minimiser: x below -hx <=> f' > 0 where x = -hx (for
    # dx > 0; the factor idx carries the sign of dx). For a constant
    # coordinate (zx) the added term decides: wxl > 0 <=> ax < -hx.
    below_x = idx * _g_x(sxl) + zx * wxl > 0.0
    above_x = idx * _g_x(sxh) + zx * wxh < 0.0
    below_y = idy * _g_y(syl) + zy * wyl > 0.0
    above_y = idy * _g_y(syh) + zy * wyh < 0.0
    out_x = below_x | above_x
    out_y = below_y | above_y
    # Stationary point of the state's quadratic; the edge coordinate of an
    # "out" axis is +-h.
    dxo = dx * out_x
    dyo = dy * out_y
    ex = ax - (hx * above_x - hx * below_x)
    ey = ay - (hy * above_y - hy * below_y)
    beta = dzaz + dxo * ex + dyo * ey
    alpha = dzdz + dxo * dx + dyo * dy
    s = -beta / o.maximum(alpha, _TINY)
    # Clamp into the piece where the coordinates that are inside stay inside
    # (only matters when the quadratic is flat, alpha = 0).
    free_x = zx | out_x
    free_y = zy | out_y
    lo = o.maximum(o.minimum(sxl, sxh) - _BIG * free_x, o.minimum(syl, syh) - _BIG * free_y)
    hi = o.minimum(o.maximum(sxl, sxh) + _BIG * free_x, o.maximum(syl, syh) + _BIG * free_y)
    s = o.clamp01(o.clamp(s, lo, hi))
    return [(point_rect_local(o, ax + s * dx, ay + s * dy, az + s * dz, hx, hy), s)]


def segment_rect(
    o: Ops, a: tuple, b: tuple, c: tuple, rot: tuple, h: tuple
) -> tuple[list[tuple], tuple, tuple]:
    """Segment-rectangle candidates for a world segment.

    Args:
        o: Operations table.
        a: World segment start.
        b: World segment end.
        c: Rectangle centre.
        rot: Row-major rotation (9 components).
        h: Half extents ``(hx, hy)``.

    Returns:
        ``(candidates, a_local, d_local)``: local start and direction.
    """
    al = to_local(o, a, c, rot)
    dl = dir_to_local(o, (b[0] - a[0], b[1] - a[1], b[2] - a[2]), rot)
    return segment_rect_local(o, al, dl, h[0], h[1]), al, dl


def rect_vertices_in(
    o: Ops, c: tuple, rot: tuple, h: tuple, cf: tuple, rotf: tuple
) -> list[tuple]:
    """Vertices of rectangle (c, rot, h) in the frame (cf, rotf), CCW.

    Args:
        o: Operations table.
        c: Centre of the rectangle.
        rot: Row-major rotation of the rectangle.
        h: Half extents.
        cf: Origin of the target frame.
        rotf: Row-major rotation of the target frame.

    Returns:
        Four local vertices ``(x, y, z)``.
    """
    cx, cy, cz = to_local(o, c, cf, rotf)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotf
    # Local axes of the rectangle (columns 0 and 1), expressed in the frame.
    u0, u1, u2 = rot[0], rot[3], rot[6]
    v0, v1, v2 = rot[1], rot[4], rot[7]
    hx, hy = h
    ux = (r00 * u0 + r10 * u1 + r20 * u2) * hx
    uy = (r01 * u0 + r11 * u1 + r21 * u2) * hx
    uz = (r02 * u0 + r12 * u1 + r22 * u2) * hx
    vx = (r00 * v0 + r10 * v1 + r20 * v2) * hy
    vy = (r01 * v0 + r11 * v1 + r21 * v2) * hy
    vz = (r02 * v0 + r12 * v1 + r22 * v2) * hy
    px = cx + ux
    py = cy + uy
    pz = cz + uz
    mx = cx - ux
    my = cy - uy
    mz = cz - uz
    return [
        (px + vx, py + vy, pz + vz),
        (mx + vx, my + vy, mz + vz),
        (mx - vx, my - vy, mz - vz),
        (px - vx, py - vy, pz - vz),
    ]


def rect_rect(
    o: Ops, c0: tuple, rot0: tuple, h0: tuple, c1: tuple, rot1: tuple, h1: tuple
) -> list[tuple]:
    """Rectangle-rectangle candidates: edges of each against the other plate.

    Args:
        o: Operations table.
        c0: Centre of rectangle 0.
        rot0: Row-major rotation of rectangle 0.
        h0: Half extents of rectangle 0.
        c1: Centre of rectangle 1.
        rot1: Row-major rotation of rectangle 1.
        h1: Half extents of rectangle 1.

    Returns:
        Tuples ``(d2, s, owner, edge, a_local, d_local)``: ``owner`` 0 means edge
        ``edge`` of rectangle 0 against plate 1 (local coordinates in frame 1),
        ``owner`` 1 the reverse.
    """
    out: list[tuple] = []
    for owner, (c, rot, h, cf, rotf, hf) in enumerate(
        ((c0, rot0, h0, c1, rot1, h1), (c1, rot1, h1, c0, rot0, h0))
    ):
        verts = rect_vertices_in(o, c, rot, h, cf, rotf)
        for k in range(4):
            va = verts[k]
            vb = verts[(k + 1) % 4]
            dv = (vb[0] - va[0], vb[1] - va[1], vb[2] - va[2])
            for d2, s in segment_rect_local(o, va, dv, hf[0], hf[1]):
                out.append((d2, s, owner, k, va, dv))
    return out


def min_d2(o: Ops, cands: list[tuple]) -> Any:
    """Smallest squared distance among candidates.

    Args:
        o: Operations table.
        cands: Candidate tuples whose first entry is a squared distance.

    Returns:
        The minimum squared distance.
    """
    best = cands[0][0]
    for cand in cands[1:]:
        best = o.minimum(best, cand[0])
    return best
