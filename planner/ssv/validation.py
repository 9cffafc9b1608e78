"""Validation of shape fields: finite arrays, radii, rotations, rigid transforms.

The shape classes of :mod:`planner.ssv.shapes` pass every field through these
helpers, so a constructed shape is always finite, read-only and has a proper
rotation; the kernels rely on that (they use ``R^T`` as the inverse of ``R``).
Errors are :class:`~planner.errors.GeometryError` with the owner and field
name in the message.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.errors import GeometryError

__all__ = [
    "FloatArray",
    "ORTHONORMAL_TOL",
    "as_array",
    "as_radius",
    "as_rigid_transform",
    "as_rotation",
]

FloatArray = NDArray[np.float64]

#: Largest accepted deviation ``max |R^T R - I|`` of a rotation matrix.
ORTHONORMAL_TOL = 1e-9


def as_array(owner: str, name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    """Convert ``value`` to a read-only finite float array of ``shape``.

    Args:
        owner: Class or function name used in error messages.
        name: Field name used in error messages.
        value: Input value (lengths in [m]).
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


def as_radius(owner: str, value: ArrayLike, name: str = "radius") -> float:
    """Validate a sweep radius [m]: a finite real number ``>= 0``.

    Args:
        owner: Class name used in error messages.
        value: Input value [m].
        name: Field name used in error messages.

    Returns:
        The radius [m] as a Python float.

    Raises:
        GeometryError: If the value is not a finite number ``>= 0``.
    """
    arr = as_array(owner, name, value, ())
    radius = float(arr)
    if radius < 0.0:
        raise GeometryError(f"{owner}.{name} must be >= 0 [m], got {radius!r}")
    return radius + 0.0  # normalises -0.0


def as_rotation(owner: str, value: ArrayLike, name: str = "rotation") -> FloatArray:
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
    rot = as_array(owner, name, value, (3, 3))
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


def as_rigid_transform(
    rotation: ArrayLike, translation: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Validate a rigid transform ``x -> R x + t``.

    Args:
        rotation: 3x3 rotation matrix.
        translation: Translation ``(3,)`` [m].

    Returns:
        ``(R, t)`` as read-only arrays.

    Raises:
        GeometryError: If ``R`` is not a proper rotation or ``t`` is not a
            finite 3-vector.
    """
    return as_rotation("transformed", rotation), as_array(
        "transformed", "translation", translation, (3,)
    )
