"""Coal as the tests' independent distance oracle: capsules as coal objects, and their distance.

Shared by the test files that replay paths densely (test_coordination,
test_schedule, test_dependencies); nothing here uses the planner's own kernels.
"""

from __future__ import annotations

import coal
import numpy as np


def cross(a, b) -> np.ndarray:
    """a x b, written out (np.cross costs ~0.1 ms a call and replays make thousands)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def frame_z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is along ``axis``."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, cross(z, x), z])


def coal_segment(p0: np.ndarray, p1: np.ndarray, radius: float):
    """A coal capsule around segment p0-p1 (a sphere for a zero-length core), with its pose."""
    length = float(np.linalg.norm(p1 - p0))
    tf = coal.Transform3s()
    tf.setTranslation(0.5 * (p0 + p1))
    if length < 1e-12:
        return coal.Sphere(radius), tf
    tf.setRotation(frame_z_to(p1 - p0))
    return coal.Capsule(radius, length), tf


def coal_distance(g0, t0, g1, t1) -> float:
    """coal's distance between two placed geometries [m] (a fresh result every call)."""
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-10
    return float(coal.distance(g0, t0, g1, t1, req, coal.DistanceResult()))
