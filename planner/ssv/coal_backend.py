"""coal backend: the SSV shapes of :mod:`planner.ssv` as coal geometries.

Mapping (all verified with coal 3.0.3, see ``tests/test_ssv.py``):

* :class:`~planner.ssv.Sphere` -> ``coal.Sphere(radius)`` at the centre.
* :class:`~planner.ssv.Capsule` -> ``coal.Capsule(radius, length)``. coal's
  capsule is centred at the origin with its axis along local z and the second
  argument is the *full* length of the core segment (``halfLength`` is half of
  it), so the transform puts the origin at the segment midpoint and maps local
  z onto ``b - a``. A zero-length capsule (``coal.Capsule(r, 0)``) is a sphere
  and works.
* :class:`~planner.ssv.Rectangle` -> ``coal.Box(2 hx, 2 hy, 0)`` with
  ``setSweptSphereRadius(radius)`` and the rectangle's rotation. In coal 3.0.3
  the swept-sphere radius *is* included in distances (a plate with radius 0.1
  and a sphere of radius 0.2 whose centre is 1 m above it are 0.7 m apart),
  and a zero-thickness box is handled correctly by GJK, so no workaround (such
  as a thin box) is needed. Zero half extents work too.

Semantics and accuracy (measured against the exact oracle of
:mod:`planner.ssv.oracle`):

* For separated shapes coal's ``min_distance`` is the SSV distance of
  :func:`planner.ssv.distance`. For overlapping shapes coal reports the
  (negative) penetration depth when the cores intersect (e.g. a capsule
  crossing a plate), whereas :mod:`planner.ssv` reports ``-(r_x + r_y)``; the
  signs agree.
* Plate-plate (box-box) distances go through GJK; at the default
  ``DistanceRequest.gjk_tolerance`` (1e-6) they are off by up to ~3e-7 m
  (4.7e-7 m seen), at 1e-10 by less than 1e-9 m for generic poses, hence the
  default ``gjk_tolerance=1e-10`` here. Independently of the tolerance and of
  the GJK variant, box-box results are biased low by ~1e-10 times the box size
  (0.4999999999 for a 0.5 m gap between 2 m plates).
* Capsule-capsule at nearly parallel axes is off by about ``angle * 0.5 m``
  between 1e-9 and 2.5e-7 rad (1.2e-7 m at 2.5e-7 rad for 0.7-0.8 m links)
  whatever the tolerance: coal is not always right.

* Capsule-capsule uses an absolute parallelism threshold: when
  ``|d1|^2 |d2|^2 - (d1.d2)^2`` falls below ~1e-14 m^4 (between 8e-15 and
  6e-14 in a probe) the segments are treated as parallel. Hence the errors for
  nearly parallel links and, worse, for any pair of sub-millimetre capsules:
  perpendicular skew segments 0.3 mm long, 30 um apart, come out 95 um apart;
  at a 0.1 mm scale most random pairs are wrong by up to 0.17 mm.
* Nearly parallel plates (tilt 1e-10 to 1e-3 rad) are off by up to 4.7e-7 m at
  ``gjk_tolerance`` 1e-6, 1.8e-8 m at 1e-8 and 7.7e-9 m at 1e-10; smaller
  tolerances do not improve on that floor.

Pitfall: ``coal.ComputeDistance.__call__`` *updates* the ``DistanceResult`` it
is given. For the GJK-based pairs (box-box, capsule-box) a result that has seen
an overlap makes every later call return that stale negative distance (and
GJK stops early against it, so such a loop looks 3-4x faster than it is);
after a separated query only ``min_distance`` stays stale (it keeps the
minimum). The closed-form pairs (capsule-capsule, capsule-sphere, sphere-box)
are not affected. Always call ``DistanceResult.clear()`` before a query
(:class:`CoalPair` does).

Speed: the fastest correct per-pair form from Python is a prebuilt
``coal.ComputeDistance`` functor called with prebuilt ``Transform3s``, a shared
``DistanceRequest`` and a reused, cleared ``DistanceResult`` (about 2x faster
than ``coal.distance``); :class:`CoalPair` packages that.
"""

from __future__ import annotations

from collections.abc import Sequence

import coal
import numpy as np
from numpy.typing import NDArray

from planner.errors import GeometryError
from planner.ssv.shapes import Capsule, Rectangle, Shape, Sphere

__all__ = [
    "CoalPair",
    "DEFAULT_GJK_TOLERANCE",
    "capsule_frame",
    "coal_distance",
    "coal_distances",
    "distance_request",
    "to_coal",
]

#: GJK tolerance that brings plate-plate distances under 1e-9 m.
DEFAULT_GJK_TOLERANCE = 1e-10


def capsule_frame(
    a: NDArray[np.float64], b: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Frame of a coal capsule for the segment ``a``-``b``.

    Args:
        a: Segment start ``(3,)`` [m].
        b: Segment end ``(3,)`` [m].

    Returns:
        ``(rotation, midpoint, length)``: a proper rotation whose third column
        is the unit axis ``(b - a)/|b - a|`` (identity for a zero-length
        segment), the midpoint [m] and the length [m].
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d = b - a
    length = float(np.linalg.norm(d))
    mid = 0.5 * (a + b)
    if length == 0.0:
        return np.eye(3), mid, 0.0
    z = d / length
    # Branch-free orthonormal basis (Duff et al., JCGT 2017).
    sign = 1.0 if z[2] >= 0.0 else -1.0
    k = -1.0 / (sign + z[2])
    m = z[0] * z[1] * k
    x = np.array([1.0 + sign * z[0] * z[0] * k, sign * m, -sign * z[0]])
    y = np.array([m, sign + z[1] * z[1] * k, -z[1]])
    return np.column_stack([x, y, z]), mid, length


def to_coal(shape: Shape) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
    """Convert an SSV shape to a coal geometry and its placement.

    Args:
        shape: A :class:`Sphere`, :class:`Capsule` or :class:`Rectangle`.

    Returns:
        ``(geometry, transform)``.

    Raises:
        GeometryError: If ``shape`` is not an SSV shape.
    """
    if isinstance(shape, Sphere):
        return coal.Sphere(shape.radius), coal.Transform3s(np.eye(3), shape.center)
    if isinstance(shape, Capsule):
        rot, mid, length = capsule_frame(shape.a, shape.b)
        return coal.Capsule(shape.radius, length), coal.Transform3s(rot, mid)
    if isinstance(shape, Rectangle):
        hx, hy = shape.half_extents
        box = coal.Box(2.0 * float(hx), 2.0 * float(hy), 0.0)
        box.setSweptSphereRadius(shape.radius)
        return box, coal.Transform3s(np.asarray(shape.rotation), shape.center)
    raise GeometryError(
        f"to_coal: shape must be a Sphere, Capsule or Rectangle, got {type(shape).__name__}"
    )


def distance_request(gjk_tolerance: float = DEFAULT_GJK_TOLERANCE) -> coal.DistanceRequest:
    """A coal distance request with signed distances and the given tolerance.

    Args:
        gjk_tolerance: GJK convergence tolerance (coal's default is 1e-6).

    Returns:
        The request.

    Raises:
        GeometryError: If the tolerance is not a finite positive number.
    """
    tol = float(gjk_tolerance)
    if not (np.isfinite(tol) and tol > 0.0):
        raise GeometryError(f"gjk_tolerance must be a finite number > 0, got {gjk_tolerance!r}")
    req = coal.DistanceRequest()
    req.gjk_tolerance = tol
    req.enable_signed_distance = True
    return req


class CoalPair:
    """A reusable coal distance query for one pair of shapes (fastest form).

    Args:
        x: First shape.
        y: Second shape.
        gjk_tolerance: GJK tolerance (see the module docstring).
        request: Optional shared request (overrides ``gjk_tolerance``).
    """

    __slots__ = ("_functor", "_req", "_res", "_tx", "_ty", "geometries")

    def __init__(
        self,
        x: Shape,
        y: Shape,
        *,
        gjk_tolerance: float = DEFAULT_GJK_TOLERANCE,
        request: coal.DistanceRequest | None = None,
    ) -> None:
        """Build the geometries, transforms and the distance functor."""
        gx, self._tx = to_coal(x)
        gy, self._ty = to_coal(y)
        self.geometries = (gx, gy)  # keep them alive for the functor
        self._functor = coal.ComputeDistance(gx, gy)
        self._req = request if request is not None else distance_request(gjk_tolerance)
        self._res = coal.DistanceResult()

    def distance(self) -> float:
        """SSV distance according to coal [m] (see the module docstring)."""
        self._res.clear()
        return self._functor(self._tx, self._ty, self._req, self._res)

    def nearest_points(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Witness points on the two swept surfaces from the last query [m]."""
        return (
            np.array(self._res.getNearestPoint1(), dtype=np.float64),
            np.array(self._res.getNearestPoint2(), dtype=np.float64),
        )


def coal_distance(x: Shape, y: Shape, *, gjk_tolerance: float = DEFAULT_GJK_TOLERANCE) -> float:
    """SSV distance of two shapes computed by coal [m].

    Same result semantics as :func:`planner.ssv.distance` for separated
    shapes; see the module docstring for overlaps and accuracy. For many
    queries prefer :class:`CoalPair` or :func:`coal_distances`.

    Args:
        x: First shape.
        y: Second shape.
        gjk_tolerance: GJK tolerance (default 1e-10 for plate-plate accuracy).

    Returns:
        Distance [m], negative when overlapping.
    """
    req = _REQUESTS.get(gjk_tolerance)
    if req is None:
        req = _REQUESTS.setdefault(gjk_tolerance, distance_request(gjk_tolerance))
    return CoalPair(x, y, request=req).distance()


_REQUESTS: dict[float, coal.DistanceRequest] = {}


def coal_distances(
    pairs: Sequence[tuple[Shape, Shape]], *, gjk_tolerance: float = DEFAULT_GJK_TOLERANCE
) -> NDArray[np.float64]:
    """Coal distances of many pairs, one coal call per pair.

    Args:
        pairs: ``(x, y)`` shape pairs.
        gjk_tolerance: GJK tolerance.

    Returns:
        Distances ``(len(pairs),)`` [m].
    """
    req = distance_request(gjk_tolerance)
    queries = [CoalPair(x, y, request=req) for x, y in pairs]
    return np.array([q.distance() for q in queries], dtype=np.float64)
