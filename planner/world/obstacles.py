"""The static obstacles of a cell as SSV shapes, and their entries in result files."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner import ssv
from planner.ssv import Capsule, Rectangle, Sphere

__all__ = ["Obstacles", "obstacle_json"]


class Obstacles:
    """The static obstacles of a cell, as SSV shapes.

    Args:
        shapes: Spheres, capsules and rectangles (world frame, metres).
    """

    def __init__(self, shapes: Sequence[Sphere | Capsule | Rectangle]) -> None:
        """Keep the shapes."""
        self.shapes = tuple(shapes)

    def __len__(self) -> int:
        """Number of obstacles."""
        return len(self.shapes)

    def per_obstacle(self, seg: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """SSV distances of capsules to each obstacle.

        Args:
            seg: Capsule end points, shape (..., K, 2, 3) [m].
            radii: Capsule radii, shape (K,) [m].

        Returns:
            Distances, shape (..., K, n_obstacles) [m].
        """
        a, b = seg[..., 0, :], seg[..., 1, :]
        r = np.broadcast_to(radii, a.shape[:-1])
        out = np.empty(a.shape[:-1] + (len(self.shapes),))
        fa, fb, fr = a.reshape(-1, 3), b.reshape(-1, 3), r.reshape(-1)
        for i, s in enumerate(self.shapes):
            if isinstance(s, Sphere):
                d = ssv.capsule_sphere_batch(fa, fb, fr, s.center, s.radius)
            elif isinstance(s, Capsule):
                d = ssv.capsule_capsule_batch(fa, fb, fr, s.a, s.b, s.radius)
            else:
                d = ssv.capsule_rectangle_batch(
                    fa, fb, fr, s.center, s.rotation, s.half_extents, s.radius
                )
            out[..., i] = np.asarray(d).reshape(a.shape[:-1])
        return out

    def coal_objects(self) -> list:
        """The obstacles as (coal geometry, transform) pairs (built once)."""
        if not hasattr(self, "_coal"):
            from planner.ssv.coal_backend import to_coal

            self._coal = [to_coal(s) for s in self.shapes]
        return self._coal

    def distances(self, seg: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Distance of each capsule to the nearest obstacle, shape (..., K) [m].

        ``inf`` when the cell has no obstacle.
        """
        if not self.shapes:
            return np.full(seg.shape[:-2], np.inf)
        return self.per_obstacle(seg, radii).min(axis=-1)


def obstacle_json(name: str, shape: Sphere | Capsule | Rectangle) -> dict:
    """An obstacle entry of a result file (metres)."""
    if isinstance(shape, Sphere):
        return {"name": name, "shape": "sphere", "center": shape.center.tolist(),
                "radius": float(shape.radius)}
    if isinstance(shape, Capsule):
        return {"name": name, "shape": "capsule", "a": shape.a.tolist(), "b": shape.b.tolist(),
                "radius": float(shape.radius)}
    return {"name": name, "shape": "rectangle", "center": shape.center.tolist(),
            "rotation": np.asarray(shape.rotation).tolist(),
            "half_extents": [float(v) for v in shape.half_extents],
            "radius": float(shape.radius)}
