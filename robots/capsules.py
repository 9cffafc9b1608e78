"""Capsule (line swept-sphere volume) models of robot links."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["LinkCapsule"]


@dataclass(frozen=True)
class LinkCapsule:
    """A capsule rigidly attached to a joint frame of an arm.

    Attributes:
        name: Name of the collision object (from the URDF; ``<link>_fit`` for
            the one capsule fitted to a link's meshes, ``<link>_fit_0`` and
            ``<link>_fit_1`` when the link got two).
        link: Name of the URDF link it belongs to.
        joint: Index of the Pinocchio joint whose frame carries it (0 = base).
        a: First end point of the core segment in the joint frame [m].
        b: Second end point of the core segment in the joint frame [m].
        radius: Swept-sphere radius [m].
        source: ``"urdf"`` (a URDF capsule) or ``"fit"`` (fitted to meshes).
        hull: For a fitted capsule, the corners (n, 3) in the joint frame [m]
            of a convex polytope that, like the capsule, holds the part of the
            link's collision geometry this capsule encloses (every mesh
            triangle assigned to it, every box corner); tighter than the
            capsule, so a cheaper test than the meshes themselves. None when
            that part has curved primitives (spheres, cylinders), and for URDF
            capsules.
    """

    name: str
    link: str
    joint: int
    a: np.ndarray
    b: np.ndarray
    radius: float
    source: str = field(default="urdf")
    hull: np.ndarray | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        """Freeze the end points (and hull corners) as read-only float arrays."""
        for attr in ("a", "b"):
            arr = np.array(getattr(self, attr), dtype=float).reshape(3)
            arr.setflags(write=False)
            object.__setattr__(self, attr, arr)
        object.__setattr__(self, "radius", float(self.radius))
        if self.hull is not None:
            arr = np.array(self.hull, dtype=float).reshape(-1, 3)
            arr.setflags(write=False)
            object.__setattr__(self, "hull", arr)

    @property
    def length(self) -> float:
        """Length of the core segment [m]."""
        return float(np.linalg.norm(self.b - self.a))
