"""Distances between two sets of shapes of mixed types.

The shapes of each set are grouped by type and stacked into batch arguments
(:func:`batch_arguments`); each pair of groups then goes through one batch
call of :mod:`planner.ssv.batch` (e.g. all link capsules against all obstacle
rectangles).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from planner.errors import GeometryError
from planner.ssv.batch import SSV_BATCH
from planner.ssv.pairs import PAIRS
from planner.ssv.shapes import Capsule, Shape, Sphere, check_shape
from planner.ssv.validation import FloatArray

__all__ = ["batch_arguments", "min_distance_batch", "pairwise_distances"]


def batch_arguments(shapes: Sequence[Shape]) -> list[FloatArray]:
    """Stack the fields of shapes of one type as batch function arguments.

    Args:
        shapes: Non-empty sequence of shapes, all of the type of the first.

    Returns:
        ``[centers (N, 3), radii (N,)]`` for spheres, ``[a (N, 3), b (N, 3),
        radii]`` for capsules and ``[centers, rotations (N, 3, 3),
        half_extents (N, 2), radii]`` for rectangles [m].
    """
    radii = np.array([s.radius for s in shapes])
    first = shapes[0]
    if isinstance(first, Sphere):
        return [np.array([s.center for s in shapes]), radii]
    if isinstance(first, Capsule):
        return [
            np.array([s.a for s in shapes]),
            np.array([s.b for s in shapes]),
            radii,
        ]
    return [
        np.array([s.center for s in shapes]),
        np.array([s.rotation for s in shapes]),
        np.array([s.half_extents for s in shapes]),
        radii,
    ]


def _pack(shapes: Sequence[Shape]) -> dict[type, tuple[NDArray[np.intp], list[FloatArray]]]:
    """Group shapes by type into index arrays and stacked field arrays."""
    groups: dict[type, list[int]] = {}
    for i, s in enumerate(shapes):
        check_shape(s, f"shapes[{i}]")
        groups.setdefault(type(s), []).append(i)
    return {
        tp: (np.array(idx, dtype=np.intp), batch_arguments([shapes[i] for i in idx]))
        for tp, idx in groups.items()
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

    Raises:
        GeometryError: If an element is not a Sphere, Capsule or Rectangle.
    """
    out = np.empty((len(shapes_a), len(shapes_b)), dtype=np.float64)
    pa = _pack(shapes_a)
    pb = _pack(shapes_b)
    for ta, (ia, fa) in pa.items():
        for tb, (ib, fb) in pb.items():
            swap = (ta, tb) not in PAIRS
            first, second = (fb, fa) if swap else (fa, fb)
            func = SSV_BATCH[PAIRS[(tb, ta) if swap else (ta, tb)].name]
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

    Raises:
        GeometryError: If an element is not a Sphere, Capsule or Rectangle.
    """
    if len(shapes_a) == 0 or len(shapes_b) == 0:
        return math.inf
    return float(pairwise_distances(shapes_a, shapes_b).min())
