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

The distances are exact to rounding (no iteration, no tolerance): a few
1e-16 m for metre-sized shapes against an exact rational oracle, degenerate
configurations included. The same kernels run on Python floats (the scalar
API: :func:`distance`, :func:`distance_and_points`) and on NumPy arrays (the
``*_batch`` and ``*_sqdist`` API), bit for bit alike.

Modules, bottom up (each imports only those above it):

* :mod:`~planner.ssv.validation` -- checks of shape fields (finite arrays,
  radii, rotations);
* :mod:`~planner.ssv.shapes` -- :class:`Sphere`, :class:`Capsule`,
  :class:`Rectangle`;
* :mod:`~planner.ssv.ops` -- the operation tables that let one kernel run on
  floats and on arrays;
* :mod:`~planner.ssv.kernels` -- the core-primitive distance algorithms;
* :mod:`~planner.ssv.pairs` -- the six pair types, their names and order;
* :mod:`~planner.ssv.batch` -- the batch functions;
* :mod:`~planner.ssv.scalar` -- :func:`distance`, :func:`core_distance`,
  :func:`distance_and_points`;
* :mod:`~planner.ssv.sets` -- :func:`pairwise_distances`,
  :func:`min_distance_batch`;
* :mod:`~planner.ssv.coal_backend` -- the shapes as coal geometries;
* :mod:`~planner.ssv.oracle` -- exact rational distances;
* :mod:`~planner.ssv.cases` -- random pairs, hard cases included;
* :mod:`~planner.ssv.crossval` -- ``ssvplan crossval``: these distances
  against coal and the oracle.

The last four are not imported here (coal and mpmath load on demand).
"""

from planner.ssv.batch import (
    capsule_capsule_batch,
    capsule_rectangle_batch,
    capsule_sphere_batch,
    point_rectangle_sqdist,
    point_segment_sqdist,
    rectangle_rectangle_batch,
    rectangle_rectangle_sqdist,
    segment_rectangle_sqdist,
    segment_segment_sqdist,
    sphere_rectangle_batch,
    sphere_sphere_batch,
)
from planner.ssv.pairs import pair_type
from planner.ssv.scalar import DistanceWitness, core_distance, distance, distance_and_points
from planner.ssv.sets import min_distance_batch, pairwise_distances
from planner.ssv.shapes import Capsule, Rectangle, Shape, Sphere
from planner.ssv.validation import ORTHONORMAL_TOL

__all__ = [
    "Capsule",
    "DistanceWitness",
    "ORTHONORMAL_TOL",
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
