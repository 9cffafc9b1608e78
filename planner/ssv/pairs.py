"""The six pair types: their names, argument order and core distance kernels.

A pair of shapes is one of six types. Each type has a canonical order of its
two shapes (the order of the batch functions' arguments: capsule before
sphere and rectangle, sphere before rectangle), a name (``"capsule-sphere"``,
...; :data:`PAIR_TYPES`) and a kernel for the squared distance between the
two cores [m^2]. The *SSV distance* of a pair is the core distance minus both
radii [m] (paper, Section 3.2): positive when the shapes are apart, zero when
they touch, negative when they overlap, ``-(r_x + r_y)`` when the cores
intersect.

The ``sqdist_*`` kernels compose the core kernels of
:mod:`planner.ssv.kernels`; like them they take an operations table and core
components (:func:`~planner.ssv.shapes.core_components`) and run on floats
and on arrays alike.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from planner.ssv.kernels import (
    min_d2,
    point_rect_local,
    point_segment,
    rect_rect,
    segment_rect,
    segment_segment,
    to_local,
)
from planner.ssv.ops import Ops
from planner.ssv.shapes import Capsule, Rectangle, Shape, Sphere, check_shape

__all__ = [
    "PAIRS",
    "PAIR_TYPES",
    "PairKind",
    "pair_of",
    "pair_type",
    "sqdist_point_point",
    "sqdist_point_rect",
    "sqdist_point_segment",
    "sqdist_rect_rect",
    "sqdist_segment_point",
    "sqdist_segment_rect",
    "sqdist_segment_segment",
]


# --------------------------------------------------------------------------
# Squared core distances [m^2]
# --------------------------------------------------------------------------


def sqdist_point_point(o: Ops, p: tuple, q: tuple) -> Any:
    """Squared distance of two points.

    Args:
        o: Operations table (unused; kept for a uniform signature).
        p: First point [m].
        q: Second point [m].

    Returns:
        Squared distance [m^2].
    """
    ex = p[0] - q[0]
    ey = p[1] - q[1]
    ez = p[2] - q[2]
    return ex * ex + ey * ey + ez * ez


def sqdist_point_segment(o: Ops, p: tuple, a: tuple, b: tuple) -> Any:
    """Squared distance point-segment (Fig. 2).

    Args:
        o: Operations table.
        p: Point [m].
        a: Segment start [m].
        b: Segment end [m].

    Returns:
        Squared distance [m^2].
    """
    return point_segment(o, p, a, b)[0]


def sqdist_segment_point(o: Ops, a: tuple, b: tuple, p: tuple) -> Any:
    """Squared distance segment-point: :func:`sqdist_point_segment`, segment first.

    Args:
        o: Operations table.
        a: Segment start [m].
        b: Segment end [m].
        p: Point [m].

    Returns:
        Squared distance [m^2].
    """
    return point_segment(o, p, a, b)[0]


def sqdist_segment_segment(o: Ops, p0: tuple, p1: tuple, q0: tuple, q1: tuple) -> Any:
    """Squared distance segment-segment (Fig. 3).

    Args:
        o: Operations table.
        p0: Start of segment P [m].
        p1: End of segment P [m].
        q0: Start of segment Q [m].
        q1: End of segment Q [m].

    Returns:
        Squared distance [m^2].
    """
    return min_d2(o, segment_segment(o, p0, p1, q0, q1))


def sqdist_point_rect(o: Ops, p: tuple, c: tuple, rot: tuple, h: tuple) -> Any:
    """Squared distance point-rectangle.

    Args:
        o: Operations table.
        p: Point [m].
        c: Rectangle centre [m].
        rot: Row-major rotation (9 components).
        h: Half extents ``(hx, hy)`` [m].

    Returns:
        Squared distance [m^2].
    """
    x, y, z = to_local(o, p, c, rot)
    return point_rect_local(o, x, y, z, h[0], h[1])


def sqdist_segment_rect(o: Ops, a: tuple, b: tuple, c: tuple, rot: tuple, h: tuple) -> Any:
    """Squared distance segment-rectangle (Fig. 4); 0 where the segment crosses the plate.

    Args:
        o: Operations table.
        a: Segment start [m].
        b: Segment end [m].
        c: Rectangle centre [m].
        rot: Row-major rotation (9 components).
        h: Half extents ``(hx, hy)`` [m].

    Returns:
        Squared distance [m^2].
    """
    return min_d2(o, segment_rect(o, a, b, c, rot, h)[0])


def sqdist_rect_rect(
    o: Ops, c0: tuple, rot0: tuple, h0: tuple, c1: tuple, rot1: tuple, h1: tuple
) -> Any:
    """Squared distance between two rectangles (edges of each against the other).

    Args:
        o: Operations table.
        c0: Centre of rectangle 0 [m].
        rot0: Row-major rotation of rectangle 0.
        h0: Half extents of rectangle 0 [m].
        c1: Centre of rectangle 1 [m].
        rot1: Row-major rotation of rectangle 1.
        h1: Half extents of rectangle 1 [m].

    Returns:
        Squared distance [m^2].
    """
    return min_d2(o, rect_rect(o, c0, rot0, h0, c1, rot1, h1))


# --------------------------------------------------------------------------
# The pair table
# --------------------------------------------------------------------------


class PairKind(NamedTuple):
    """One of the six pair types.

    Attributes:
        name: Pair type name, e.g. ``"capsule-rectangle"``.
        core_sqdist: Squared core distance [m^2] as ``f(ops, *core_x, *core_y)``
            with the core components of the two shapes in canonical order.
    """

    name: str
    core_sqdist: Callable[..., Any]


#: Pair types by the shape classes in canonical order, in report order.
PAIRS: dict[tuple[type, type], PairKind] = {
    (Sphere, Sphere): PairKind("sphere-sphere", sqdist_point_point),
    (Capsule, Sphere): PairKind("capsule-sphere", sqdist_segment_point),
    (Capsule, Capsule): PairKind("capsule-capsule", sqdist_segment_segment),
    (Capsule, Rectangle): PairKind("capsule-rectangle", sqdist_segment_rect),
    (Sphere, Rectangle): PairKind("sphere-rectangle", sqdist_point_rect),
    (Rectangle, Rectangle): PairKind("rectangle-rectangle", sqdist_rect_rect),
}

#: Pair type names in report order.
PAIR_TYPES: tuple[str, ...] = tuple(kind.name for kind in PAIRS.values())


# Both orders of every pair type: (kind, swapped).
_PAIR_OF: dict[tuple[type, type], tuple[PairKind, bool]] = {
    **{(ty, tx): (kind, True) for (tx, ty), kind in PAIRS.items()},
    **{types: (kind, False) for types, kind in PAIRS.items()},
}


def pair_of(x: Shape, y: Shape) -> tuple[PairKind, bool]:
    """Pair type of two validated shapes and whether they are in reverse order.

    Args:
        x: First shape.
        y: Second shape.

    Returns:
        ``(kind, swapped)``; when ``swapped`` the canonical order is ``(y, x)``.
    """
    return _PAIR_OF[(type(x), type(y))]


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
    check_shape(x, "x")
    check_shape(y, "y")
    return pair_of(x, y)[0].name
