"""The three swept-sphere volumes: :class:`Sphere`, :class:`Capsule`, :class:`Rectangle`.

An SSV is a core primitive swept by a sphere (paper, Section 3.1, Fig. 1): a
point (:class:`Sphere`), a segment (:class:`Capsule`) or a rectangle
(:class:`Rectangle`). The classes validate and freeze their fields (finite,
read-only arrays; radii and half extents ``>= 0`` [m]; proper rotations),
compare and hash by value and keep the float components of their core for
the kernels (:func:`core_components`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Self, Union

import numpy as np
from numpy.typing import ArrayLike

from planner.errors import GeometryError
from planner.ssv.validation import (
    FloatArray,
    as_array,
    as_radius,
    as_rigid_transform,
    as_rotation,
)

__all__ = [
    "Capsule",
    "Rectangle",
    "SHAPE_TYPES",
    "Shape",
    "Sphere",
    "check_shape",
    "core_components",
]


@dataclass(frozen=True, eq=False)
class _SweptVolume:
    """What the three shape classes share: value semantics and the core components.

    ``_key`` holds all field values as floats (equality and hash use it);
    ``_core`` the core components for the kernels (:func:`core_components`).
    """

    _key: tuple[float, ...] = field(init=False, repr=False)
    _core: tuple[tuple[float, ...], ...] = field(init=False, repr=False)

    def _freeze(self, fields: dict[str, Any], core_sizes: tuple[int, ...]) -> None:
        """Set the validated fields, ``_key`` and ``_core``.

        Args:
            fields: Validated field values in declaration order.
            core_sizes: Number of floats of each core component; the
                components are the leading floats of ``_key``, in order.
        """
        key: list[float] = []
        for name, value in fields.items():
            object.__setattr__(self, name, value)
            key.extend(np.ravel(value).tolist())
        object.__setattr__(self, "_key", tuple(key))
        core = []
        start = 0
        for size in core_sizes:
            core.append(self._key[start : start + size])
            start += size
        object.__setattr__(self, "_core", tuple(core))

    def transformed(self, rotation: ArrayLike, translation: ArrayLike) -> Self:
        """Return the shape moved by the rigid transform ``x -> R x + t``.

        Args:
            rotation: 3x3 rotation matrix.
            translation: Translation ``(3,)`` [m].

        Returns:
            The transformed shape (same class, same radius).

        Raises:
            GeometryError: If ``rotation`` is not a proper rotation or
                ``translation`` is not a finite 3-vector.
        """
        rot, trans = as_rigid_transform(rotation, translation)
        return self._moved(rot, trans)

    def _moved(self, rot: FloatArray, trans: FloatArray) -> Self:
        """The shape moved by ``x -> rot x + trans``; each shape class defines it."""
        raise NotImplementedError(type(self).__name__)

    def __eq__(self, other: object) -> bool:
        """Return whether ``other`` is a shape of the same class with identical fields."""
        if not isinstance(other, type(self)):
            return NotImplemented
        return self._key == other._key

    def __hash__(self) -> int:
        """Hash of the class name and the field values."""
        return hash((type(self).__name__, self._key))


@dataclass(frozen=True, eq=False)
class Sphere(_SweptVolume):
    """Point SSV: a sphere.

    Attributes:
        center: Centre ``(3,)`` [m], read-only.
        radius: Radius [m], ``>= 0``.
    """

    center: FloatArray
    radius: float

    def __post_init__(self) -> None:
        """Validate and freeze the fields.

        Raises:
            GeometryError: On a wrong shape, NaN/inf or a negative radius.
        """
        center = as_array("Sphere", "center", self.center, (3,))
        self._freeze({"center": center, "radius": as_radius("Sphere", self.radius)}, (3,))

    def _moved(self, rot: FloatArray, trans: FloatArray) -> Sphere:
        """The sphere moved by ``x -> rot x + trans`` (a validated transform)."""
        return Sphere(rot @ self.center + trans, self.radius)


@dataclass(frozen=True, eq=False)
class Capsule(_SweptVolume):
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

    def __post_init__(self) -> None:
        """Validate and freeze the fields.

        Raises:
            GeometryError: On a wrong shape, NaN/inf or a negative radius.
        """
        a = as_array("Capsule", "a", self.a, (3,))
        b = as_array("Capsule", "b", self.b, (3,))
        radius = as_radius("Capsule", self.radius)
        self._freeze({"a": a, "b": b, "radius": radius}, (3, 3))

    @property
    def length(self) -> float:
        """Length of the core segment [m]."""
        return float(np.linalg.norm(self.b - self.a))

    def _moved(self, rot: FloatArray, trans: FloatArray) -> Capsule:
        """The capsule moved by ``x -> rot x + trans`` (a validated transform)."""
        return Capsule(rot @ self.a + trans, rot @ self.b + trans, self.radius)


@dataclass(frozen=True, eq=False)
class Rectangle(_SweptVolume):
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

    def __post_init__(self) -> None:
        """Validate and freeze the fields.

        Raises:
            GeometryError: On a wrong shape, NaN/inf, a rotation that is not a
                proper rotation, negative half extents or a negative radius.
        """
        center = as_array("Rectangle", "center", self.center, (3,))
        rotation = as_rotation("Rectangle", self.rotation)
        half = as_array("Rectangle", "half_extents", self.half_extents, (2,))
        if np.any(half < 0.0):
            raise GeometryError(
                f"Rectangle.half_extents must be >= 0 [m] (hx, hy), got {half.tolist()}"
            )
        half = half + 0.0
        half.setflags(write=False)
        radius = as_radius("Rectangle", self.radius)
        self._freeze(
            {"center": center, "rotation": rotation, "half_extents": half, "radius": radius},
            (3, 9, 2),
        )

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
        size = as_array("Rectangle.from_block", "size_xyz", size_xyz, (3,))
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

    def _moved(self, rot: FloatArray, trans: FloatArray) -> Rectangle:
        """The rectangle moved by ``x -> rot x + trans`` (a validated transform)."""
        return Rectangle(
            rot @ self.center + trans, rot @ self.rotation, self.half_extents, self.radius
        )


Shape = Union[Sphere, Capsule, Rectangle]


#: The shape classes, in the order sphere < capsule < rectangle.
SHAPE_TYPES: tuple[type, ...] = (Sphere, Capsule, Rectangle)


def check_shape(value: object, name: str) -> None:
    """Raise unless ``value`` is a :class:`Sphere`, :class:`Capsule` or :class:`Rectangle`.

    Args:
        value: The object to check (subclasses are rejected).
        name: Argument name used in the error message.

    Raises:
        GeometryError: If ``value`` is not one of the three shape classes.
    """
    if type(value) not in SHAPE_TYPES:
        raise GeometryError(
            f"{name} must be a Sphere, Capsule or Rectangle, got {type(value).__name__}"
        )


def core_components(shape: Shape) -> tuple[tuple[float, ...], ...]:
    """Float components of a shape's core, as the kernels take them.

    Args:
        shape: A validated shape.

    Returns:
        ``(center,)`` for a sphere, ``(a, b)`` for a capsule and ``(center,
        rotation, half_extents)`` for a rectangle: tuples of 3, 3 and 9
        (row-major) and 2 floats [m], computed once at construction.
    """
    return shape._core
