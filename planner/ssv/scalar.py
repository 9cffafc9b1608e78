"""The scalar API: distance of two shapes, core distance and witness points.

:func:`distance` runs the kernels of :mod:`planner.ssv.pairs` on Python
floats (a few microseconds per call) and equals the batch functions of
:mod:`planner.ssv.batch` bit for bit. :func:`distance_and_points` also gives
the closest points of the two cores and of the two surfaces.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from planner.ssv.kernels import (
    point_rect_local,
    point_segment,
    rect_rect,
    segment_rect,
    segment_segment,
    to_local,
)
from planner.ssv.ops import FLOAT_OPS, float_clamp
from planner.ssv.pairs import pair_of
from planner.ssv.shapes import Shape, check_shape, core_components
from planner.ssv.validation import FloatArray

__all__ = ["DistanceWitness", "core_distance", "distance", "distance_and_points"]

Vec3 = tuple[float, float, float]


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
    check_shape(x, "x")
    check_shape(y, "y")
    kind, swapped = pair_of(x, y)
    if swapped:
        x, y = y, x
    d2 = kind.core_sqdist(FLOAT_OPS, *core_components(x), *core_components(y))
    return math.sqrt(d2) - x.radius - y.radius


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
    check_shape(x, "x")
    check_shape(y, "y")
    return math.sqrt(_closest_core_points(x, y)[0])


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
    check_shape(x, "x")
    check_shape(y, "y")
    d2, px, py = _closest_core_points(x, y)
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
# Closest core points, one function per pair type (canonical order)
# --------------------------------------------------------------------------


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
    return float_clamp(x, -h[0], h[0]), float_clamp(y, -h[1], h[1])


_Points = tuple[float, Vec3, Vec3]


def _points_sphere_sphere(p: Vec3, q: Vec3) -> _Points:
    """Sphere-sphere: the centres."""
    ex, ey, ez = p[0] - q[0], p[1] - q[1], p[2] - q[2]
    return ex * ex + ey * ey + ez * ez, p, q


def _points_capsule_sphere(a: Vec3, b: Vec3, p: Vec3) -> _Points:
    """Capsule-sphere: the projection of the centre on the segment."""
    d2, t = point_segment(FLOAT_OPS, p, a, b)
    return d2, _lerp(a, b, t), p


def _points_capsule_capsule(a: Vec3, b: Vec3, a1: Vec3, b1: Vec3) -> _Points:
    """Capsule-capsule: the closest points of the segments."""
    d2, s, t = min(segment_segment(FLOAT_OPS, a, b, a1, b1), key=lambda cand: cand[0])
    return d2, _lerp(a, b, s), _lerp(a1, b1, t)


def _points_capsule_rectangle(a: Vec3, b: Vec3, c: Vec3, rot: tuple, h: tuple) -> _Points:
    """Capsule-rectangle: the segment point and its projection on the plate."""
    cands, al, dl = segment_rect(FLOAT_OPS, a, b, c, rot, h)
    d2, s = min(cands, key=lambda cand: cand[0])
    u, v = _on_plate(al, dl, s, h)
    return d2, _lerp(a, b, s), _rect_point(c, rot, u, v)


def _points_sphere_rectangle(p: Vec3, c: Vec3, rot: tuple, h: tuple) -> _Points:
    """Sphere-rectangle: the centre and its projection on the plate."""
    lx, ly, lz = to_local(FLOAT_OPS, p, c, rot)
    d2 = point_rect_local(FLOAT_OPS, lx, ly, lz, h[0], h[1])
    u = float_clamp(lx, -h[0], h[0])
    v = float_clamp(ly, -h[1], h[1])
    return d2, p, _rect_point(c, rot, u, v)


def _points_rectangle_rectangle(
    c0: Vec3, rot0: tuple, h0: tuple, c1: Vec3, rot1: tuple, h1: tuple
) -> _Points:
    """Rectangle-rectangle: the closest edge point and its projection on the other plate."""
    d2, s, owner, _, va, dv = min(
        rect_rect(FLOAT_OPS, c0, rot0, h0, c1, rot1, h1), key=lambda cand: cand[0]
    )
    if owner == 0:  # edge of x (local in frame of y) against plate y
        u, v = _on_plate(va, dv, s, h1)
        return d2, _local_to_world(c1, rot1, _along(va, dv, s)), _rect_point(c1, rot1, u, v)
    u, v = _on_plate(va, dv, s, h0)
    return d2, _rect_point(c0, rot0, u, v), _local_to_world(c0, rot0, _along(va, dv, s))


_POINTS: dict[str, Callable[..., _Points]] = {
    "sphere-sphere": _points_sphere_sphere,
    "capsule-sphere": _points_capsule_sphere,
    "capsule-capsule": _points_capsule_capsule,
    "capsule-rectangle": _points_capsule_rectangle,
    "sphere-rectangle": _points_sphere_rectangle,
    "rectangle-rectangle": _points_rectangle_rectangle,
}


def _closest_core_points(x: Shape, y: Shape) -> _Points:
    """Squared core distance [m^2] and the closest core points of ``x`` and ``y`` [m]."""
    kind, swapped = pair_of(x, y)
    if swapped:
        d2, py, px = _POINTS[kind.name](*core_components(y), *core_components(x))
        return d2, px, py
    return _POINTS[kind.name](*core_components(x), *core_components(y))
