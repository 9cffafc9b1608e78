"""Capsule (line swept-sphere volume) models of robot links."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["LinkCapsule"]


@dataclass(frozen=True)
class LinkCapsule:
    """A capsule rigidly attached to a joint frame of an arm.

    Attributes:
        name: Name of the collision object (from the URDF, or ``<link>_fit``).
        link: Name of the URDF link it belongs to.
        joint: Index of the Pinocchio joint whose frame carries it (0 = base).
        a: First end point of the core segment in the joint frame [m].
        b: Second end point of the core segment in the joint frame [m].
        radius: Swept-sphere radius [m].
        source: ``"urdf"`` (a URDF capsule) or ``"fit"`` (fitted to meshes).
    """

    name: str
    link: str
    joint: int
    a: np.ndarray
    b: np.ndarray
    radius: float
    source: str = field(default="urdf")

    def __post_init__(self) -> None:
        """Freeze the end points as read-only float arrays."""
        for attr in ("a", "b"):
            arr = np.array(getattr(self, attr), dtype=float).reshape(3)
            arr.setflags(write=False)
            object.__setattr__(self, attr, arr)
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def length(self) -> float:
        """Length of the core segment [m]."""
        return float(np.linalg.norm(self.b - self.a))
