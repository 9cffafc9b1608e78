"""Swept-sphere-volume (SSV) geometry: shapes and exact minimum distances.

An SSV is a core primitive swept by a sphere (paper, Section 3.1, Fig. 1):

* :class:`Sphere` -- point core (sphere around a point; obstacles of complex shape),
* :class:`Capsule` -- segment core ("cylinder with hemispherical ends"; robot links),
* :class:`Rectangle` -- plate core (a "block with rounded edges and corners";
  obstacles with a rectangular cross-section).

All lengths are in metres. The *SSV distance* of two shapes is the distance
between their core primitives minus both radii (Section 3.2): positive when the
shapes are apart, zero when they touch, negative when they overlap. When the
cores themselves intersect the value is ``-(r_x + r_y)``; it is not a
penetration depth (that would need EPA and is not used by the planner).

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
rounding. Against the exact rational oracle of :mod:`planner.ssv.crossval` the
error is a few 1e-16 m for metre-sized shapes, degenerate configurations
included, and below ~1e-12 m for nearly parallel crossing segments at any
angle.

Every kernel is written once against a tiny operations table and runs both on
Python floats (the scalar API: :func:`distance`, :func:`distance_and_points`,
a few microseconds per call) and on NumPy arrays (the ``*_batch`` API,
evaluated in chunks of 8192 pairs that keep the temporaries in cache, without
a Python loop per pair). Both use the same IEEE operations in the same order,
so batch and scalar results are bit for bit identical. Batch arguments
broadcast; an argument without leading dimensions (one obstacle against many
link capsules, the planner's hot path) is passed to the kernels as Python
floats, which is about twice as fast as materialising it. Batch inputs are
not validated beyond their shapes (NaN in, NaN out; rotations must be
orthonormal); the shape classes validate.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.errors import GeometryError

__all__ = [
    "ORTHONORMAL_TOL",
    "Capsule",
    "DistanceWitness",
    "Rectangle",
    "Shape",
    "Sphere",
    "capsule_capsule_batch",
    "capsule_rectangle_batch",
    "capsule_sphere_batch",
    "core_distance",
    "distance",
    "distance_and_points",
    "min_distance_batch",
    "pair_type",
    "pairwise_distances",
    "point_rectangle_sqdist",
    "point_segment_sqdist",
    "rectangle_rectangle_batch",
    "rectangle_rectangle_sqdist",
    "segment_rectangle_sqdist",
    "segment_segment_sqdist",
    "sphere_rectangle_batch",
    "sphere_sphere_batch",
]

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]

#: Largest accepted deviation ``max |R^T R - I|`` of a rotation matrix.
ORTHONORMAL_TOL = 1e-9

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
# Pairs per NumPy chunk: the temporaries of one chunk stay in the L2 cache.
_CHUNK = 8192


# --------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------


def _as_array(owner: str, name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    """Convert ``value`` to a read-only finite float array of ``shape``.

    Args:
        owner: Class or function name used in error messages.
        name: Field name used in error messages.
        value: Input value.
        shape: Required shape.

    Returns:
        A fresh read-only ``float64`` array.

    Raises:
        GeometryError: If the value is not numeric, has the wrong shape or is
            not finite.
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise GeometryError(
            f"{owner}.{name} must be an array of real numbers of shape {shape}, got {value!r}"
        ) from exc
    if arr.shape != shape:
        raise GeometryError(f"{owner}.{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise GeometryError(f"{owner}.{name} must be finite (no NaN or inf), got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _as_radius(owner: str, value: ArrayLike, name: str = "radius") -> float:
    """Validate a sweep radius [m]: a finite real number ``>= 0``.

    Args:
        owner: Class name used in error messages.
        value: Input value.
        name: Field name used in error messages.

    Returns:
        The radius as a Python float.

    Raises:
        GeometryError: If the value is not a finite number ``>= 0``.
    """
    arr = _as_array(owner, name, value, ())
    radius = float(arr)
    if radius < 0.0:
        raise GeometryError(f"{owner}.{name} must be >= 0 [m], got {radius!r}")
    return radius + 0.0  # normalises -0.0


def _as_rotation(owner: str, value: ArrayLike, name: str = "rotation") -> FloatArray:
    """Validate a proper rotation matrix and return it re-orthonormalised.

    Matrices whose columns deviate from orthonormality by more than a few ulps
    (but at most :data:`ORTHONORMAL_TOL`) are replaced by the nearest rotation
    (polar decomposition), so that the distance kernels, which use ``R^T`` as
    the inverse, stay exact.

    Args:
        owner: Class or function name used in error messages.
        value: A 3x3 matrix whose columns are the local axes in world frame.
        name: Field name used in error messages.

    Returns:
        A read-only 3x3 rotation matrix.

    Raises:
        GeometryError: If the matrix is not 3x3, not finite, not orthonormal
            within :data:`ORTHONORMAL_TOL` or a reflection (determinant -1).
    """
    rot = _as_array(owner, name, value, (3, 3))
    dev = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    if dev > ORTHONORMAL_TOL:
        raise GeometryError(
            f"{owner}.{name} must be a rotation matrix with orthonormal columns "
            f"(max |R^T R - I| <= {ORTHONORMAL_TOL:g}), got max |R^T R - I| = {dev:.3g}"
        )
    if np.linalg.det(rot) < 0.0:
        raise GeometryError(
            f"{owner}.{name} must be a proper rotation (determinant +1), got a "
            "reflection (determinant -1); swap two columns or negate one"
        )
    if dev > 8.0 * np.finfo(np.float64).eps:
        u, _, vt = np.linalg.svd(rot)
        rot = u @ vt
        rot.setflags(write=False)
    return rot


# --------------------------------------------------------------------------
# Shapes
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Sphere:
    """Point SSV: a sphere.

    Attributes:
        center: Centre ``(3,)`` [m], read-only.
        radius: Radius [m], ``>= 0``.
    """

    center: FloatArray
    radius: float
    _key: tuple[float, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Validate and freeze the fields.

        Raises:
            GeometryError: On a wrong shape, NaN/inf or a negative radius.
        """
        center = _as_array("Sphere", "center", self.center, (3,))
        radius = _as_radius("Sphere", self.radius)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "_key", (*center.tolist(), radius))

    def __eq__(self, other: object) -> bool:
        """Return whether ``other`` is a sphere with identical fields."""
        if not isinstance(other, Sphere):
            return NotImplemented
        return self._key == other._key

    def __hash__(self) -> int:
        """Hash of the field values."""
        return hash(("Sphere", self._key))

    def transformed(self, rotation: ArrayLike, translation: ArrayLike) -> Sphere:
        """Return the sphere moved by the rigid transform ``x -> R x + t``.

        Args:
            rotation: 3x3 rotation matrix.
            translation: Translation ``(3,)`` [m].

        Returns:
            The transformed sphere.
        """
        rot, trans = _rigid(rotation, translation)
        return Sphere(rot @ self.center + trans, self.radius)


@dataclass(frozen=True, eq=False)
class Capsule:
    """Line SSV: a cylinder with hemispherical ends around segment ``a``-``b``.

    A zero-length segment (``a == b``) is allowed and is a sphere.

    Attributes:
        a: First segment end ``(3,)`` [m], read-only.
        b: Second segment end ``(3,)`` [m], read-only.
        radius: Radius [m], ``>= 0``.
    """

    a: FloatArray
    b: FloatArray
    radius: float
    _key: tuple[float, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Validate and freeze the fields.

        Raises:
            GeometryError: On a wrong shape, NaN/inf or a negative radius.
        """
        a = _as_array("Capsule", "a", self.a, (3,))
        b = _as_array("Capsule", "b", self.b, (3,))
        radius = _as_radius("Capsule", self.radius)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "_key", (*a.tolist(), *b.tolist(), radius))

    def __eq__(self, other: object) -> bool:
        """Return whether ``other`` is a capsule with identical fields."""
        if not isinstance(other, Capsule):
            return NotImplemented
        return self._key == other._key

    def __hash__(self) -> int:
        """Hash of the field values."""
        return hash(("Capsule", self._key))

    @property
    def length(self) -> float:
        """Length of the core segment [m]."""
        return float(np.linalg.norm(self.b - self.a))

    def transformed(self, rotation: ArrayLike, translation: ArrayLike) -> Capsule:
        """Return the capsule moved by the rigid transform ``x -> R x + t``.

        Args:
            rotation: 3x3 rotation matrix.
            translation: Translation ``(3,)`` [m].

        Returns:
            The transformed capsule.
        """
        rot, trans = _rigid(rotation, translation)
        return Capsule(rot @ self.a + trans, rot @ self.b + trans, self.radius)


@dataclass(frozen=True, eq=False)
class Rectangle:
    """Rectangle SSV: a plate with rounded edges and corners.

    The core is the rectangle ``{center + u R[:, 0] + v R[:, 1] : |u| <= hx,
    |v| <= hy}``; ``R[:, 2]`` is its normal. Zero half extents are allowed (a
    segment or a point core).

    Attributes:
        center: Centre of the rectangle ``(3,)`` [m], read-only.
        rotation: 3x3 rotation; columns are the local axes in world frame.
        half_extents: ``(hx, hy)`` along local x and y [m], each ``>= 0``.
        radius: Sweep radius [m], ``>= 0`` (half the plate thickness).
    """

    center: FloatArray
    rotation: FloatArray
    half_extents: FloatArray
    radius: float
    _key: tuple[float, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Validate and freeze the fields.

        Raises:
            GeometryError: On a wrong shape, NaN/inf, a rotation that is not a
                proper rotation, negative half extents or a negative radius.
        """
        center = _as_array("Rectangle", "center", self.center, (3,))
        rotation = _as_rotation("Rectangle", self.rotation)
        half = _as_array("Rectangle", "half_extents", self.half_extents, (2,))
        if np.any(half < 0.0):
            raise GeometryError(
                f"Rectangle.half_extents must be >= 0 [m] (hx, hy), got {half.tolist()}"
            )
        half = half + 0.0
        half.setflags(write=False)
        radius = _as_radius("Rectangle", self.radius)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "half_extents", half)
        object.__setattr__(self, "radius", radius)
        object.__setattr__(
            self,
            "_key",
            (*center.tolist(), *rotation.ravel().tolist(), *half.tolist(), radius),
        )

    def __eq__(self, other: object) -> bool:
        """Return whether ``other`` is a rectangle with identical fields."""
        if not isinstance(other, Rectangle):
            return NotImplemented
        return self._key == other._key

    def __hash__(self) -> int:
        """Hash of the field values."""
        return hash(("Rectangle", self._key))

    @classmethod
    def from_block(
        cls, center: ArrayLike, rotation: ArrayLike, size_xyz: ArrayLike
    ) -> Rectangle:
        """Model a ``W x D x T`` block with rounded edges as a rectangle SSV.

        Mapping: the core is the ``(W - T) x (D - T)`` rectangle in the block's
        mid-plane (half extents ``((W - T)/2, (D - T)/2)``, local z = thickness
        direction) swept by radius ``T/2``. The SSV has exactly the block's
        overall size ``W x D x T`` and touches all six faces; its edges and, in
        plan view, its corners are rounded with radius ``T/2``. Example: the
        paper's 50 x 25 x 5 mm block is a 45 x 20 mm rectangle with radius
        2.5 mm.

        Args:
            center: Block centre ``(3,)`` [m].
            rotation: 3x3 rotation; columns are the block's W, D, T axes.
            size_xyz: ``(W, D, T)`` [m] with ``0 <= T <= min(W, D)``.

        Returns:
            The rectangle SSV.

        Raises:
            GeometryError: On negative sizes or ``T > min(W, D)``.
        """
        size = _as_array("Rectangle.from_block", "size_xyz", size_xyz, (3,))
        width, depth, thick = (float(v) for v in size)
        if min(width, depth, thick) < 0.0:
            raise GeometryError(
                f"Rectangle.from_block: size_xyz (W, D, T) must be >= 0 [m], got {size.tolist()}"
            )
        if thick > min(width, depth):
            raise GeometryError(
                f"Rectangle.from_block: thickness T={thick!r} must be <= min(W, D)="
                f"{min(width, depth)!r}; orient the block so that its thinnest side is T"
            )
        return cls(
            center,
            rotation,
            (0.5 * (width - thick), 0.5 * (depth - thick)),
            0.5 * thick,
        )

    @property
    def normal(self) -> FloatArray:
        """Unit normal of the plate (local z axis) ``(3,)``."""
        return self.rotation[:, 2].copy()

    def corners(self) -> FloatArray:
        """Corners of the core rectangle, counter-clockwise, ``(4, 3)`` [m]."""
        hx, hy = self.half_extents
        u = self.rotation[:, 0] * hx
        v = self.rotation[:, 1] * hy
        c = self.center
        return np.array([c + u + v, c - u + v, c - u - v, c + u - v])

    def transformed(self, rotation: ArrayLike, translation: ArrayLike) -> Rectangle:
        """Return the rectangle moved by the rigid transform ``x -> R x + t``.

        Args:
            rotation: 3x3 rotation matrix.
            translation: Translation ``(3,)`` [m].

        Returns:
            The transformed rectangle.
        """
        rot, trans = _rigid(rotation, translation)
        return Rectangle(
            rot @ self.center + trans, rot @ self.rotation, self.half_extents, self.radius
        )


Shape = Union[Sphere, Capsule, Rectangle]


def _rigid(rotation: ArrayLike, translation: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Validate a rigid transform.

    Args:
        rotation: 3x3 rotation matrix.
        translation: Translation ``(3,)`` [m].

    Returns:
        ``(R, t)`` as arrays.
    """
    return _as_rotation("transformed", rotation), _as_array(
        "transformed", "translation", translation, (3,)
    )


# --------------------------------------------------------------------------
# Operation tables: the kernels below run on floats and on NumPy arrays
# --------------------------------------------------------------------------


def _py_clamp(x: float, lo: float, hi: float) -> float:
    """Return ``min(max(x, lo), hi)`` (same order as the NumPy table)."""
    y = lo if x < lo else x
    return hi if y > hi else y


def _py_clamp01(x: float) -> float:
    """Return ``min(max(x, 0), 1)``."""
    y = 0.0 if x < 0.0 else x
    return 1.0 if y > 1.0 else y


class _Ops:
    """Elementary operations used by the kernels (floats or arrays)."""

    __slots__ = ("abs", "clamp", "clamp01", "maximum", "minimum", "sqrt")

    def __init__(
        self,
        sqrt: Callable[[Any], Any],
        minimum: Callable[[Any, Any], Any],
        maximum: Callable[[Any, Any], Any],
        abs_: Callable[[Any], Any],
        clamp: Callable[[Any, Any, Any], Any],
        clamp01: Callable[[Any], Any],
    ) -> None:
        """Store the operations."""
        self.sqrt = sqrt
        self.minimum = minimum
        self.maximum = maximum
        self.abs = abs_
        self.clamp = clamp
        self.clamp01 = clamp01


_PY = _Ops(math.sqrt, min, max, abs, _py_clamp, _py_clamp01)
_NP = _Ops(
    np.sqrt,
    np.minimum,
    np.maximum,
    np.abs,
    lambda x, lo, hi: np.minimum(np.maximum(x, lo), hi),
    lambda x: np.minimum(np.maximum(x, 0.0), 1.0),
)


# --------------------------------------------------------------------------
# Kernels (component form). Each returns candidates (squared distance [m^2],
# parameters...) whose minimum is the exact core distance.
# --------------------------------------------------------------------------


def _k_point_segment(o: _Ops, p: tuple, a: tuple, b: tuple) -> tuple[Any, Any]:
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


def _k_segment_segment(o: _Ops, p0: tuple, p1: tuple, q0: tuple, q1: tuple) -> list[tuple]:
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


def _k_to_local(o: _Ops, p: tuple, c: tuple, rot: tuple) -> tuple[Any, Any, Any]:
    """Express a world point in a rectangle frame: ``R^T (p - c)``.

    Args:
        o: Operations table (unused; kept for a uniform signature).
        p: Point components.
        c: Frame origin components.
        rot: Row-major 3x3 rotation (9 components); columns are local axes.

    Returns:
        Local ``(x, y, z)``.
    """
    wx = p[0] - c[0]
    wy = p[1] - c[1]
    wz = p[2] - c[2]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    return (
        r00 * wx + r10 * wy + r20 * wz,
        r01 * wx + r11 * wy + r21 * wz,
        r02 * wx + r12 * wy + r22 * wz,
    )


def _k_point_rect_local(o: _Ops, x: Any, y: Any, z: Any, hx: Any, hy: Any) -> Any:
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


def _k_segment_rect_local(o: _Ops, a: tuple, d: tuple, hx: Any, hy: Any) -> list[tuple]:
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
    return [(_k_point_rect_local(o, ax + s * dx, ay + s * dy, az + s * dz, hx, hy), s)]


def _k_dir_to_local(o: _Ops, d: tuple, rot: tuple) -> tuple[Any, Any, Any]:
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


def _k_segment_rect(
    o: _Ops, a: tuple, b: tuple, c: tuple, rot: tuple, h: tuple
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
    al = _k_to_local(o, a, c, rot)
    dl = _k_dir_to_local(o, (b[0] - a[0], b[1] - a[1], b[2] - a[2]), rot)
    return _k_segment_rect_local(o, al, dl, h[0], h[1]), al, dl


def _k_rect_vertices_in(
    o: _Ops, c: tuple, rot: tuple, h: tuple, cf: tuple, rotf: tuple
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
    cx, cy, cz = _k_to_local(o, c, cf, rotf)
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


def _k_rect_rect(
    o: _Ops, c0: tuple, rot0: tuple, h0: tuple, c1: tuple, rot1: tuple, h1: tuple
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
        verts = _k_rect_vertices_in(o, c, rot, h, cf, rotf)
        for k in range(4):
            va = verts[k]
            vb = verts[(k + 1) % 4]
            dv = (vb[0] - va[0], vb[1] - va[1], vb[2] - va[2])
            for d2, s in _k_segment_rect_local(o, va, dv, hf[0], hf[1]):
                out.append((d2, s, owner, k, va, dv))
    return out


def _min_d2(o: _Ops, cands: list[tuple]) -> Any:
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


# Distance kernels: core squared distance -> SSV distance.


def _d_sphere_sphere(o: _Ops, c0: tuple, r0: Any, c1: tuple, r1: Any) -> Any:
    """SSV distance of two spheres."""
    ex = c0[0] - c1[0]
    ey = c0[1] - c1[1]
    ez = c0[2] - c1[2]
    return o.sqrt(ex * ex + ey * ey + ez * ez) - r0 - r1


def _d_capsule_sphere(o: _Ops, a: tuple, b: tuple, r0: Any, c: tuple, r1: Any) -> Any:
    """SSV distance capsule-sphere."""
    return o.sqrt(_k_point_segment(o, c, a, b)[0]) - r0 - r1


def _d_capsule_capsule(
    o: _Ops, a0: tuple, b0: tuple, r0: Any, a1: tuple, b1: tuple, r1: Any
) -> Any:
    """SSV distance capsule-capsule."""
    return o.sqrt(_min_d2(o, _k_segment_segment(o, a0, b0, a1, b1))) - r0 - r1


def _d_capsule_rect(
    o: _Ops, a: tuple, b: tuple, r0: Any, c: tuple, rot: tuple, h: tuple, r1: Any
) -> Any:
    """SSV distance capsule-rectangle."""
    cands = _k_segment_rect(o, a, b, c, rot, h)[0]
    return o.sqrt(_min_d2(o, cands)) - r0 - r1


def _d_sphere_rect(
    o: _Ops, p: tuple, r0: Any, c: tuple, rot: tuple, h: tuple, r1: Any
) -> Any:
    """SSV distance sphere-rectangle."""
    x, y, z = _k_to_local(o, p, c, rot)
    return o.sqrt(_k_point_rect_local(o, x, y, z, h[0], h[1])) - r0 - r1


def _d_rect_rect(
    o: _Ops,
    c0: tuple,
    rot0: tuple,
    h0: tuple,
    r0: Any,
    c1: tuple,
    rot1: tuple,
    h1: tuple,
    r1: Any,
) -> Any:
    """SSV distance rectangle-rectangle."""
    return o.sqrt(_min_d2(o, _k_rect_rect(o, c0, rot0, h0, c1, rot1, h1))) - r0 - r1


# --------------------------------------------------------------------------
# Batch API
# --------------------------------------------------------------------------

_VEC = (3,)
_SCAL: tuple[int, ...] = ()
_ROT = (3, 3)
_HALF = (2,)


def _prepare(
    func: str, specs: Sequence[tuple[str, ArrayLike, tuple[int, ...], int]]
) -> tuple[tuple[int, ...], list[Any]]:
    """Broadcast batch inputs to a common leading shape.

    Args:
        func: Function name for error messages.
        specs: ``(name, value, trailing_shape, n_components)`` per argument.

    Returns:
        ``(leading_shape, args)``; ``args[i]`` is an ``(M, n_components)``
        array, or a list of Python floats when argument ``i`` is not batched
        (one shape against many: NumPy then broadcasts the scalars for free).

    Raises:
        GeometryError: On wrong trailing shapes or non-broadcastable inputs.
    """
    arrays = []
    leads = []
    for name, value, trail, _ in specs:
        arr = np.asarray(value, dtype=np.float64)
        k = len(trail)
        if arr.ndim < k or arr.shape[arr.ndim - k :] != trail:
            want = "(..., " + ", ".join(map(str, trail)) + ")" if trail else "(...)"
            raise GeometryError(f"{func}: {name} must have shape {want}, got shape {arr.shape}")
        arrays.append(arr)
        leads.append(arr.shape[: arr.ndim - k])
    try:
        lead = np.broadcast_shapes(*leads)
    except ValueError as exc:
        shapes = ", ".join(f"{s[0]}{a.shape}" for s, a in zip(specs, arrays))
        raise GeometryError(f"{func}: inputs do not broadcast: {shapes}") from exc
    m = math.prod(lead)
    args: list[Any] = []
    for arr, lead_i, (_, _, trail, ncomp) in zip(arrays, leads, specs):
        if lead_i == () and m > 1:
            args.append(arr.reshape(ncomp).tolist())
        else:
            args.append(np.broadcast_to(arr, lead + trail).reshape(m, ncomp))
    return lead, args


def _run_batch(
    lead: tuple[int, ...],
    args: list[Any],
    kernel: Callable[[list[list[Any]]], FloatArray],
) -> FloatArray:
    """Evaluate ``kernel`` over cache-sized chunks of contiguous components.

    Args:
        lead: Leading (broadcast) shape of the result.
        args: Arguments from :func:`_prepare`.
        kernel: Function of the per-argument component lists returning ``(n,)``.

    Returns:
        Array of shape ``lead``.
    """
    m = math.prod(lead)
    out = np.empty(m, dtype=np.float64)
    for i in range(0, m, _CHUNK):
        j = min(i + _CHUNK, m)
        comps = []
        for arg in args:
            if isinstance(arg, list):
                comps.append(arg)
            else:
                blk = arg[i:j]
                if blk.shape[1] == 1:
                    comps.append([blk[:, 0]])
                else:
                    comps.append([blk[:, c].copy() for c in range(blk.shape[1])])
        out[i:j] = kernel(comps)
    return out.reshape(lead)


def sphere_sphere_batch(
    c0: ArrayLike, r0: ArrayLike, c1: ArrayLike, r1: ArrayLike
) -> FloatArray:
    """SSV distances of sphere pairs.

    Inputs broadcast against each other (e.g. one sphere against N).
    Values are not validated (use the shape classes for that).

    Args:
        c0: Centres ``(..., 3)`` [m].
        r0: Radii ``(...)`` [m].
        c1: Centres ``(..., 3)`` [m].
        r1: Radii ``(...)`` [m].

    Returns:
        Distances ``(...)`` [m], negative when overlapping.
    """
    lead, comps = _prepare(
        "sphere_sphere_batch",
        [("c0", c0, _VEC, 3), ("r0", r0, _SCAL, 1), ("c1", c1, _VEC, 3), ("r1", r1, _SCAL, 1)],
    )
    return _run_batch(
        lead,
        comps,
        lambda k: _d_sphere_sphere(_NP, tuple(k[0]), k[1][0], tuple(k[2]), k[3][0]),
    )


def capsule_sphere_batch(
    a: ArrayLike, b: ArrayLike, r: ArrayLike, c: ArrayLike, rc: ArrayLike
) -> FloatArray:
    """SSV distances capsule-sphere.

    Args:
        a: Capsule segment starts ``(..., 3)`` [m].
        b: Capsule segment ends ``(..., 3)`` [m].
        r: Capsule radii ``(...)`` [m].
        c: Sphere centres ``(..., 3)`` [m].
        rc: Sphere radii ``(...)`` [m].

    Returns:
        Distances ``(...)`` [m].
    """
    lead, comps = _prepare(
        "capsule_sphere_batch",
        [
            ("a", a, _VEC, 3),
            ("b", b, _VEC, 3),
            ("r", r, _SCAL, 1),
            ("c", c, _VEC, 3),
            ("rc", rc, _SCAL, 1),
        ],
    )
    return _run_batch(
        lead,
        comps,
        lambda k: _d_capsule_sphere(
            _NP, tuple(k[0]), tuple(k[1]), k[2][0], tuple(k[3]), k[4][0]
        ),
    )


def capsule_capsule_batch(
    a0: ArrayLike,
    b0: ArrayLike,
    r0: ArrayLike,
    a1: ArrayLike,
    b1: ArrayLike,
    r1: ArrayLike,
) -> FloatArray:
    """SSV distances capsule-capsule (robot link against robot link).

    Args:
        a0: Segment starts of the first capsules ``(..., 3)`` [m].
        b0: Segment ends of the first capsules ``(..., 3)`` [m].
        r0: Radii of the first capsules ``(...)`` [m].
        a1: Segment starts of the second capsules ``(..., 3)`` [m].
        b1: Segment ends of the second capsules ``(..., 3)`` [m].
        r1: Radii of the second capsules ``(...)`` [m].

    Returns:
        Distances ``(...)`` [m].
    """
    lead, comps = _prepare(
        "capsule_capsule_batch",
        [
            ("a0", a0, _VEC, 3),
            ("b0", b0, _VEC, 3),
            ("r0", r0, _SCAL, 1),
            ("a1", a1, _VEC, 3),
            ("b1", b1, _VEC, 3),
            ("r1", r1, _SCAL, 1),
        ],
    )
    return _run_batch(
        lead,
        comps,
        lambda k: _d_capsule_capsule(
            _NP, tuple(k[0]), tuple(k[1]), k[2][0], tuple(k[3]), tuple(k[4]), k[5][0]
        ),
    )


def capsule_rectangle_batch(
    a: ArrayLike,
    b: ArrayLike,
    r: ArrayLike,
    center: ArrayLike,
    rotation: ArrayLike,
    half_extents: ArrayLike,
    rr: ArrayLike,
) -> FloatArray:
    """SSV distances capsule-rectangle.

    Args:
        a: Capsule segment starts ``(..., 3)`` [m].
        b: Capsule segment ends ``(..., 3)`` [m].
        r: Capsule radii ``(...)`` [m].
        center: Rectangle centres ``(..., 3)`` [m].
        rotation: Rectangle rotations ``(..., 3, 3)`` (columns = local axes;
            must be orthonormal, not checked).
        half_extents: ``(hx, hy)`` ``(..., 2)`` [m].
        rr: Rectangle radii ``(...)`` [m].

    Returns:
        Distances ``(...)`` [m].
    """
    lead, comps = _prepare(
        "capsule_rectangle_batch",
        [
            ("a", a, _VEC, 3),
            ("b", b, _VEC, 3),
            ("r", r, _SCAL, 1),
            ("center", center, _VEC, 3),
            ("rotation", rotation, _ROT, 9),
            ("half_extents", half_extents, _HALF, 2),
            ("rr", rr, _SCAL, 1),
        ],
    )
    return _run_batch(
        lead,
        comps,
        lambda k: _d_capsule_rect(
            _NP, tuple(k[0]), tuple(k[1]), k[2][0], tuple(k[3]), tuple(k[4]), tuple(k[5]), k[6][0]
        ),
    )


def sphere_rectangle_batch(
    c: ArrayLike,
    r: ArrayLike,
    center: ArrayLike,
    rotation: ArrayLike,
    half_extents: ArrayLike,
    rr: ArrayLike,
) -> FloatArray:
    """SSV distances sphere-rectangle.

    Args:
        c: Sphere centres ``(..., 3)`` [m].
        r: Sphere radii ``(...)`` [m].
        center: Rectangle centres ``(..., 3)`` [m].
        rotation: Rectangle rotations ``(..., 3, 3)``.
        half_extents: ``(hx, hy)`` ``(..., 2)`` [m].
        rr: Rectangle radii ``(...)`` [m].

    Returns:
        Distances ``(...)`` [m].
    """
    lead, comps = _prepare(
        "sphere_rectangle_batch",
        [
            ("c", c, _VEC, 3),
            ("r", r, _SCAL, 1),
            ("center", center, _VEC, 3),
            ("rotation", rotation, _ROT, 9),
            ("half_extents", half_extents, _HALF, 2),
            ("rr", rr, _SCAL, 1),
        ],
    )
    return _run_batch(
        lead,
        comps,
        lambda k: _d_sphere_rect(
            _NP, tuple(k[0]), k[1][0], tuple(k[2]), tuple(k[3]), tuple(k[4]), k[5][0]
        ),
    )


def rectangle_rectangle_batch(
    c0: ArrayLike,
    rot0: ArrayLike,
    h0: ArrayLike,
    r0: ArrayLike,
    c1: ArrayLike,
    rot1: ArrayLike,
    h1: ArrayLike,
    r1: ArrayLike,
) -> FloatArray:
    """SSV distances rectangle-rectangle.

    Args:
        c0: Centres ``(..., 3)`` [m].
        rot0: Rotations ``(..., 3, 3)``.
        h0: Half extents ``(..., 2)`` [m].
        r0: Radii ``(...)`` [m].
        c1: Centres ``(..., 3)`` [m].
        rot1: Rotations ``(..., 3, 3)``.
        h1: Half extents ``(..., 2)`` [m].
        r1: Radii ``(...)`` [m].

    Returns:
        Distances ``(...)`` [m].
    """
    lead, comps = _prepare(
        "rectangle_rectangle_batch",
        [
            ("c0", c0, _VEC, 3),
            ("rot0", rot0, _ROT, 9),
            ("h0", h0, _HALF, 2),
            ("r0", r0, _SCAL, 1),
            ("c1", c1, _VEC, 3),
            ("rot1", rot1, _ROT, 9),
            ("h1", h1, _HALF, 2),
            ("r1", r1, _SCAL, 1),
        ],
    )
    return _run_batch(
        lead,
        comps,
        lambda k: _d_rect_rect(
            _NP,
            tuple(k[0]),
            tuple(k[1]),
            tuple(k[2]),
            k[3][0],
            tuple(k[4]),
            tuple(k[5]),
            tuple(k[6]),
            k[7][0],
        ),
    )


def point_segment_sqdist(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Squared distances point-segment (core kernel of Fig. 2).

    Args:
        p: Points ``(..., 3)`` [m].
        a: Segment starts ``(..., 3)`` [m].
        b: Segment ends ``(..., 3)`` [m].

    Returns:
        Squared distances ``(...)`` [m^2].
    """
    lead, comps = _prepare(
        "point_segment_sqdist", [("p", p, _VEC, 3), ("a", a, _VEC, 3), ("b", b, _VEC, 3)]
    )
    return _run_batch(
        lead,
        comps,
        lambda k: _k_point_segment(_NP, tuple(k[0]), tuple(k[1]), tuple(k[2]))[0],
    )


def segment_segment_sqdist(
    p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike
) -> FloatArray:
    """Squared distances segment-segment (core kernel of Fig. 3).

    Args:
        p0: Starts of the first segments ``(..., 3)`` [m].
        p1: Ends of the first segments ``(..., 3)`` [m].
        q0: Starts of the second segments ``(..., 3)`` [m].
        q1: Ends of the second segments ``(..., 3)`` [m].

    Returns:
        Squared distances ``(...)`` [m^2].
    """
    lead, comps = _prepare(
        "segment_segment_sqdist",
        [("p0", p0, _VEC, 3), ("p1", p1, _VEC, 3), ("q0", q0, _VEC, 3), ("q1", q1, _VEC, 3)],
    )
    return _run_batch(
        lead,
        comps,
        lambda k: _min_d2(
            _NP, _k_segment_segment(_NP, tuple(k[0]), tuple(k[1]), tuple(k[2]), tuple(k[3]))
        ),
    )


def point_rectangle_sqdist(
    p: ArrayLike, center: ArrayLike, rotation: ArrayLike, half_extents: ArrayLike
) -> FloatArray:
    """Squared distances point-rectangle.

    Args:
        p: Points ``(..., 3)`` [m].
        center: Rectangle centres ``(..., 3)`` [m].
        rotation: Rectangle rotations ``(..., 3, 3)``.
        half_extents: ``(hx, hy)`` ``(..., 2)`` [m].

    Returns:
        Squared distances ``(...)`` [m^2].
    """
    lead, comps = _prepare(
        "point_rectangle_sqdist",
        [
            ("p", p, _VEC, 3),
            ("center", center, _VEC, 3),
            ("rotation", rotation, _ROT, 9),
            ("half_extents", half_extents, _HALF, 2),
        ],
    )

    def kernel(k: list[list[Any]]) -> FloatArray:
        x, y, z = _k_to_local(_NP, tuple(k[0]), tuple(k[1]), tuple(k[2]))
        return _k_point_rect_local(_NP, x, y, z, k[3][0], k[3][1])

    return _run_batch(lead, comps, kernel)


def segment_rectangle_sqdist(
    a: ArrayLike,
    b: ArrayLike,
    center: ArrayLike,
    rotation: ArrayLike,
    half_extents: ArrayLike,
) -> FloatArray:
    """Squared distances segment-rectangle (core kernel of Fig. 4).

    Args:
        a: Segment starts ``(..., 3)`` [m].
        b: Segment ends ``(..., 3)`` [m].
        center: Rectangle centres ``(..., 3)`` [m].
        rotation: Rectangle rotations ``(..., 3, 3)``.
        half_extents: ``(hx, hy)`` ``(..., 2)`` [m].

    Returns:
        Squared distances ``(...)`` [m^2]; 0 where the segment crosses the plate.
    """
    lead, comps = _prepare(
        "segment_rectangle_sqdist",
        [
            ("a", a, _VEC, 3),
            ("b", b, _VEC, 3),
            ("center", center, _VEC, 3),
            ("rotation", rotation, _ROT, 9),
            ("half_extents", half_extents, _HALF, 2),
        ],
    )
    return _run_batch(
        lead,
        comps,
        lambda k: _min_d2(
            _NP,
            _k_segment_rect(
                _NP, tuple(k[0]), tuple(k[1]), tuple(k[2]), tuple(k[3]), tuple(k[4])
            )[0],
        ),
    )


def rectangle_rectangle_sqdist(
    c0: ArrayLike, rot0: ArrayLike, h0: ArrayLike, c1: ArrayLike, rot1: ArrayLike, h1: ArrayLike
) -> FloatArray:
    """Squared distances between core rectangles.

    Args:
        c0: Centres ``(..., 3)`` [m].
        rot0: Rotations ``(..., 3, 3)``.
        h0: Half extents ``(..., 2)`` [m].
        c1: Centres ``(..., 3)`` [m].
        rot1: Rotations ``(..., 3, 3)``.
        h1: Half extents ``(..., 2)`` [m].

    Returns:
        Squared distances ``(...)`` [m^2].
    """
    lead, comps = _prepare(
        "rectangle_rectangle_sqdist",
        [
            ("c0", c0, _VEC, 3),
            ("rot0", rot0, _ROT, 9),
            ("h0", h0, _HALF, 2),
            ("c1", c1, _VEC, 3),
            ("rot1", rot1, _ROT, 9),
            ("h1", h1, _HALF, 2),
        ],
    )
    return _run_batch(
        lead,
        comps,
        lambda k: _min_d2(
            _NP,
            _k_rect_rect(
                _NP,
                tuple(k[0]),
                tuple(k[1]),
                tuple(k[2]),
                tuple(k[3]),
                tuple(k[4]),
                tuple(k[5]),
            ),
        ),
    )


# --------------------------------------------------------------------------
# Scalar API
# --------------------------------------------------------------------------


class DistanceWitness(NamedTuple):
    """Result of :func:`distance_and_points`.

    Attributes:
        distance: SSV distance [m] (core distance minus both radii).
        core_x: Closest point on the core primitive of ``x`` ``(3,)`` [m].
        core_y: Closest point on the core primitive of ``y`` ``(3,)`` [m].
        normal: Unit vector from ``core_x`` to ``core_y``; zeros when the cores
            touch or intersect (no unique direction).
        surface_x: ``core_x + r_x * normal``: the point of ``x``'s surface
            facing ``y`` [m] (equals ``core_x`` when ``normal`` is zero).
        surface_y: ``core_y - r_y * normal`` [m]. For separated shapes
            ``|surface_y - surface_x| == distance``.
    """

    distance: float
    core_x: FloatArray
    core_y: FloatArray
    normal: FloatArray
    surface_x: FloatArray
    surface_y: FloatArray


_ORDER = {Sphere: 0, Capsule: 1, Rectangle: 2}
_NAMES = {Sphere: "sphere", Capsule: "capsule", Rectangle: "rectangle"}


def pair_type(x: Shape, y: Shape) -> str:
    """Canonical name of a pair type, e.g. ``"capsule-rectangle"``.

    Args:
        x: First shape.
        y: Second shape.

    Returns:
        ``"<a>-<b>"`` with the names ordered sphere < capsule < rectangle
        except that capsule-sphere is named ``"capsule-sphere"``.

    Raises:
        GeometryError: If an argument is not a shape.
    """
    _check_shape(x, "x")
    _check_shape(y, "y")
    tx, ty = type(x), type(y)
    if _ORDER[tx] > _ORDER[ty]:
        tx, ty = ty, tx
    if (tx, ty) == (Sphere, Capsule):
        return "capsule-sphere"
    return f"{_NAMES[tx]}-{_NAMES[ty]}"


def _check_shape(value: object, name: str) -> None:
    """Raise GeometryError unless ``value`` is a Sphere, Capsule or Rectangle."""
    if type(value) not in _ORDER:
        raise GeometryError(
            f"{name} must be a Sphere, Capsule or Rectangle, got {type(value).__name__}"
        )


def _args(shape: Shape) -> tuple:
    """Float arguments of a shape for the kernels (cached on the instance)."""
    key = shape._key
    if isinstance(shape, Sphere):
        return (key[0:3],)
    if isinstance(shape, Capsule):
        return (key[0:3], key[3:6])
    return (key[0:3], key[3:12], key[12:14])


def core_distance(x: Shape, y: Shape) -> float:
    """Distance between the core primitives of two shapes [m] (radii ignored).

    Args:
        x: First shape.
        y: Second shape.

    Returns:
        Core distance [m], ``>= 0``.

    Raises:
        GeometryError: If an argument is not a Sphere, Capsule or Rectangle.
    """
    _check_shape(x, "x")
    _check_shape(y, "y")
    return math.sqrt(_core_d2_and_points(x, y)[0])


def distance(x: Shape, y: Shape) -> float:
    """SSV distance of two shapes [m] (any of the six pair types, any order).

    Equals the batch functions bit for bit.

    Args:
        x: First shape.
        y: Second shape.

    Returns:
        Core distance minus both radii [m]; negative when the shapes overlap.

    Raises:
        GeometryError: If an argument is not a Sphere, Capsule or Rectangle.
    """
    _check_shape(x, "x")
    _check_shape(y, "y")
    if _ORDER[type(x)] > _ORDER[type(y)]:
        x, y = y, x
    o = _PY
    if isinstance(x, Sphere):
        if isinstance(y, Sphere):
            return _d_sphere_sphere(o, x._key[0:3], x.radius, y._key[0:3], y.radius)
        if isinstance(y, Capsule):
            (a, b) = _args(y)
            return _d_capsule_sphere(o, a, b, y.radius, x._key[0:3], x.radius)
        c, rot, h = _args(y)
        return _d_sphere_rect(o, x._key[0:3], x.radius, c, rot, h, y.radius)
    if isinstance(x, Capsule):
        a, b = _args(x)
        if isinstance(y, Capsule):
            a1, b1 = _args(y)
            return _d_capsule_capsule(o, a, b, x.radius, a1, b1, y.radius)
        c, rot, h = _args(y)
        return _d_capsule_rect(o, a, b, x.radius, c, rot, h, y.radius)
    c0, rot0, h0 = _args(x)
    c1, rot1, h1 = _args(y)
    return _d_rect_rect(o, c0, rot0, h0, x.radius, c1, rot1, h1, y.radius)


def _lerp(a: Vec3, b: Vec3, s: float) -> Vec3:
    """Point ``a + s (b - a)``."""
    return (a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2]))


def _rect_point(c: Vec3, rot: tuple, u: float, v: float) -> Vec3:
    """World point of local rectangle coordinates ``(u, v, 0)``."""
    return (
        c[0] + rot[0] * u + rot[1] * v,
        c[1] + rot[3] * u + rot[4] * v,
        c[2] + rot[6] * u + rot[7] * v,
    )


def _local_to_world(c: Vec3, rot: tuple, p: Vec3) -> Vec3:
    """World point of local coordinates ``p``."""
    return (
        c[0] + rot[0] * p[0] + rot[1] * p[1] + rot[2] * p[2],
        c[1] + rot[3] * p[0] + rot[4] * p[1] + rot[5] * p[2],
        c[2] + rot[6] * p[0] + rot[7] * p[1] + rot[8] * p[2],
    )


def _along(a: Vec3, d: Vec3, s: float) -> Vec3:
    """Point ``a + s d``."""
    return (a[0] + s * d[0], a[1] + s * d[1], a[2] + s * d[2])


def _on_plate(al: Vec3, dl: Vec3, s: float, h: tuple) -> tuple[float, float]:
    """Closest local plate point to the local segment point ``al + s dl``."""
    x, y, _ = _along(al, dl, s)
    return _py_clamp(x, -h[0], h[0]), _py_clamp(y, -h[1], h[1])


def _core_d2_and_points(x: Shape, y: Shape) -> tuple[float, Vec3, Vec3]:
    """Squared core distance and closest core points, for ``x``, ``y`` in any order."""
    if _ORDER[type(x)] > _ORDER[type(y)]:
        d2, py, px = _core_d2_and_points(y, x)
        return d2, px, py
    o = _PY
    if isinstance(x, Sphere):
        p = x._key[0:3]
        if isinstance(y, Sphere):
            q = y._key[0:3]
            ex, ey, ez = p[0] - q[0], p[1] - q[1], p[2] - q[2]
            return ex * ex + ey * ey + ez * ez, p, q
        if isinstance(y, Capsule):
            a, b = _args(y)
            d2, t = _k_point_segment(o, p, a, b)
            return d2, p, _lerp(a, b, t)
        c, rot, h = _args(y)
        lx, ly, lz = _k_to_local(o, p, c, rot)
        d2 = _k_point_rect_local(o, lx, ly, lz, h[0], h[1])
        u = _py_clamp(lx, -h[0], h[0])
        v = _py_clamp(ly, -h[1], h[1])
        return d2, p, _rect_point(c, rot, u, v)
    if isinstance(x, Capsule):
        a, b = _args(x)
        if isinstance(y, Capsule):
            a1, b1 = _args(y)
            d2, s, t = min(_k_segment_segment(o, a, b, a1, b1), key=lambda cand: cand[0])
            return d2, _lerp(a, b, s), _lerp(a1, b1, t)
        c, rot, h = _args(y)
        cands, al, dl = _k_segment_rect(o, a, b, c, rot, h)
        d2, s = min(cands, key=lambda cand: cand[0])
        u, v = _on_plate(al, dl, s, h)
        return d2, _lerp(a, b, s), _rect_point(c, rot, u, v)
    c0, rot0, h0 = _args(x)
    c1, rot1, h1 = _args(y)
    d2, s, owner, _, va, dv = min(
        _k_rect_rect(o, c0, rot0, h0, c1, rot1, h1), key=lambda cand: cand[0]
    )
    if owner == 0:  # edge of x (local in frame of y) against plate y
        u, v = _on_plate(va, dv, s, h1)
        return d2, _local_to_world(c1, rot1, _along(va, dv, s)), _rect_point(c1, rot1, u, v)
    u, v = _on_plate(va, dv, s, h0)
    return d2, _rect_point(c0, rot0, u, v), _local_to_world(c0, rot0, _along(va, dv, s))


def distance_and_points(x: Shape, y: Shape) -> DistanceWitness:
    """SSV distance with witness points.

    The witness points are the closest points of the *core primitives* (point,
    segment, rectangle), which are well defined even when the shapes overlap;
    the surface points are derived from them along the unit vector between the
    cores. When the closest points are not unique (parallel segments, parallel
    plates) one valid pair is returned.

    Args:
        x: First shape.
        y: Second shape.

    Returns:
        A :class:`DistanceWitness`. ``distance`` equals :func:`distance` up to
        rounding (it is recomputed from the witness points).

    Raises:
        GeometryError: If an argument is not a Sphere, Capsule or Rectangle.
    """
    _check_shape(x, "x")
    _check_shape(y, "y")
    d2, px, py = _core_d2_and_points(x, y)
    cx = np.array(px, dtype=np.float64)
    cy = np.array(py, dtype=np.float64)
    diff = cy - cx
    norm = float(np.linalg.norm(diff))
    normal = diff / norm if norm > 0.0 else np.zeros(3)
    dist = distance(x, y)
    return DistanceWitness(
        dist, cx, cy, normal, cx + x.radius * normal, cy - y.radius * normal
    )


# --------------------------------------------------------------------------
# Many shapes at once
# --------------------------------------------------------------------------


def _pack(shapes: Sequence[Shape]) -> dict[type, tuple[NDArray[np.intp], list[FloatArray]]]:
    """Group shapes by type into index arrays and stacked field arrays."""
    groups: dict[type, list[int]] = {}
    for i, s in enumerate(shapes):
        _check_shape(s, f"shapes[{i}]")
        groups.setdefault(type(s), []).append(i)
    packed: dict[type, tuple[NDArray[np.intp], list[FloatArray]]] = {}
    for tp, idx in groups.items():
        items = [shapes[i] for i in idx]
        radii = np.array([s.radius for s in items])
        if tp is Sphere:
            fields = [np.array([s.center for s in items]), radii]
        elif tp is Capsule:
            fields = [np.array([s.a for s in items]), np.array([s.b for s in items]), radii]
        else:
            fields = [
                np.array([s.center for s in items]),
                np.array([s.rotation for s in items]),
                np.array([s.half_extents for s in items]),
                radii,
            ]
        packed[tp] = (np.array(idx, dtype=np.intp), fields)
    return packed


_BATCH: dict[tuple[type, type], Callable[..., FloatArray]] = {
    (Sphere, Sphere): sphere_sphere_batch,
    (Capsule, Sphere): capsule_sphere_batch,
    (Capsule, Capsule): capsule_capsule_batch,
    (Capsule, Rectangle): capsule_rectangle_batch,
    (Sphere, Rectangle): sphere_rectangle_batch,
    (Rectangle, Rectangle): rectangle_rectangle_batch,
}


def pairwise_distances(shapes_a: Sequence[Shape], shapes_b: Sequence[Shape]) -> FloatArray:
    """SSV distances of every shape in ``shapes_a`` against every one in ``shapes_b``.

    Shapes are grouped by type and each group pair goes through one batch call
    (e.g. all link capsules against all obstacle rectangles).

    Args:
        shapes_a: First list of shapes.
        shapes_b: Second list of shapes.

    Returns:
        Matrix ``(len(shapes_a), len(shapes_b))`` of distances [m].
    """
    out = np.empty((len(shapes_a), len(shapes_b)), dtype=np.float64)
    pa = _pack(shapes_a)
    pb = _pack(shapes_b)
    for ta, (ia, fa) in pa.items():
        for tb, (ib, fb) in pb.items():
            swap = (ta, tb) not in _BATCH
            first, second = (fb, fa) if swap else (fa, fb)
            func = _BATCH[(tb, ta) if swap else (ta, tb)]
            # Broadcast: first group along axis 0, second along axis 1.
            n1 = len(ib) if swap else len(ia)
            args = [f.reshape((len(f),) + (1,) + f.shape[1:]) for f in first]
            args += [f.reshape((1,) + f.shape) for f in second]
            block = func(*args)
            if block.shape[0] != n1:
                raise GeometryError(
                    f"batch kernel {ta}-{tb} returned {block.shape[0]} rows, expected {n1}"
                )
            if swap:
                block = block.T
            out[np.ix_(ia, ib)] = block
    return out


def min_distance_batch(shapes_a: Sequence[Shape], shapes_b: Sequence[Shape]) -> float:
    """Smallest SSV distance between any shape of ``shapes_a`` and any of ``shapes_b``.

    Args:
        shapes_a: First list of shapes.
        shapes_b: Second list of shapes.

    Returns:
        The minimum distance [m]; ``inf`` if either list is empty.
    """
    if len(shapes_a) == 0 or len(shapes_b) == 0:
        return math.inf
    return float(pairwise_distances(shapes_a, shapes_b).min())
