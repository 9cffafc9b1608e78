"""Random pairs of shapes for cross-validation, about half of them hard cases.

For every pair type (:data:`~planner.ssv.pairs.PAIR_TYPES`) :func:`generate_pairs`
draws random pairs in a metre-sized cell and hard cases: parallel, nearly
parallel (1e-13 to 1e-3 rad, also crossing with zero radii), collinear,
crossing, skimming/touching (gap of +-1e-12 to 1e-6 m), zero-length segments,
degenerate rectangles, axis-aligned and millimetre-scale configurations. Each
pair carries a case label (e.g. ``"near_parallel"``) for the report.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from planner.errors import GeometryError
from planner.ssv.pairs import PAIR_TYPES
from planner.ssv.scalar import core_distance
from planner.ssv.shapes import Capsule, Rectangle, Shape, Sphere

__all__ = ["generate_pairs"]


def _unit(rng: np.random.Generator) -> NDArray[np.float64]:
    """Uniform random unit vector."""
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _perp(rng: np.random.Generator, u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Random unit vector perpendicular to the unit vector ``u``."""
    v = rng.normal(size=3)
    v -= u * float(v @ u)
    return v / np.linalg.norm(v)


def _rotation(rng: np.random.Generator) -> NDArray[np.float64]:
    """Uniform random rotation matrix."""
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _axis_rotation(rng: np.random.Generator) -> NDArray[np.float64]:
    """Random signed permutation matrix with determinant +1 (axis aligned)."""
    perm = rng.permutation(3)
    rot = np.zeros((3, 3))
    rot[np.arange(3), perm] = rng.choice([-1.0, 1.0], size=3)
    if np.linalg.det(rot) < 0:
        rot[:, 0] *= -1.0
    return rot


def _rotate_about(u: NDArray[np.float64], axis: NDArray[np.float64], angle: float) -> NDArray:
    """Rotate ``u`` about the unit ``axis`` by ``angle`` [rad] (Rodrigues)."""
    return (
        u * math.cos(angle)
        + np.cross(axis, u) * math.sin(angle)
        + axis * float(axis @ u) * (1.0 - math.cos(angle))
    )


def _logu(rng: np.random.Generator, lo: float, hi: float) -> float:
    """Log-uniform random number in ``[lo, hi]``."""
    return float(10.0 ** rng.uniform(math.log10(lo), math.log10(hi)))


def _radius(rng: np.random.Generator, scale: float = 0.05) -> float:
    """Random radius [m]; zero in 15 % of the draws."""
    return 0.0 if rng.random() < 0.15 else float(rng.uniform(0.0, scale))


def _place(
    rng: np.random.Generator, shapes: tuple[Shape, Shape], axis_aligned: bool = False
) -> tuple[Shape, Shape]:
    """Apply one random rigid transform (or an axis-aligned one) to a pair."""
    rot = _axis_rotation(rng) if axis_aligned else _rotation(rng)
    trans = rng.uniform(-1.0, 1.0, 3)
    return shapes[0].transformed(rot, trans), shapes[1].transformed(rot, trans)


def _skim(rng: np.random.Generator, x: Shape, y: Shape) -> tuple[Shape, Shape]:
    """Set the radii so that the SSV gap is a tiny +- value (skimming/touching)."""
    core = core_distance(x, y)
    gap = _logu(rng, 1e-12, 1e-6) * (1.0 if rng.random() < 0.7 else -1.0)
    total = core - gap
    if total <= 0.0:
        return x, y
    share = float(rng.uniform(0.2, 0.8))
    return _with_radius(x, total * share), _with_radius(y, total * (1.0 - share))


def _with_radius(shape: Shape, radius: float) -> Shape:
    """Copy of ``shape`` with another radius."""
    if isinstance(shape, Sphere):
        return Sphere(shape.center, radius)
    if isinstance(shape, Capsule):
        return Capsule(shape.a, shape.b, radius)
    return Rectangle(shape.center, shape.rotation, shape.half_extents, radius)


def _rand_capsule(rng: np.random.Generator, scale: float = 1.0) -> Capsule:
    """Capsule with random ends in a cube of side ``2 scale``."""
    return Capsule(
        rng.uniform(-scale, scale, 3), rng.uniform(-scale, scale, 3), _radius(rng, 0.05 * scale)
    )


def _rand_rect(rng: np.random.Generator, scale: float = 1.0) -> Rectangle:
    """Rectangle with random pose and extents."""
    return Rectangle(
        rng.uniform(-scale, scale, 3),
        _rotation(rng),
        rng.uniform(0.0, 0.6 * scale, 2),
        _radius(rng, 0.03 * scale),
    )


def _rand_sphere(rng: np.random.Generator, scale: float = 1.0) -> Sphere:
    """Sphere with a random centre."""
    return Sphere(rng.uniform(-scale, scale, 3), _radius(rng, 0.2 * scale))


def _segment(p: NDArray, u: NDArray, length: float, at: float) -> tuple[NDArray, NDArray]:
    """Segment of ``length`` along ``u`` containing ``p`` at fraction ``at``."""
    return p - at * length * u, p + (1.0 - at) * length * u


def _random_pair(
    rng: np.random.Generator,
    kind: str,
    make_x: Callable[[np.random.Generator, float], Shape],
    make_y: Callable[[np.random.Generator, float], Shape],
) -> tuple[Shape, Shape]:
    """Two random shapes at metre scale (millimetre for ``"mm"``), skimming for ``"touching"``."""
    scale = 1e-3 if kind == "mm" else 1.0
    x, y = make_x(rng, scale), make_y(rng, scale)
    if kind == "touching":
        x, y = _skim(rng, x, y)
    return x, y


def _case_sphere_sphere(rng: np.random.Generator) -> tuple[str, Shape, Shape]:
    """One sphere-sphere case."""
    kind = rng.choice(["random", "random", "touching", "concentric", "mm"])
    if kind == "concentric":
        c = rng.uniform(-1, 1, 3)
        return kind, Sphere(c, _radius(rng)), Sphere(c, _radius(rng))
    return kind, *_random_pair(rng, kind, _rand_sphere, _rand_sphere)


def _case_capsule_sphere(rng: np.random.Generator) -> tuple[str, Shape, Shape]:
    """One capsule-sphere case."""
    kind = str(
        rng.choice(["random", "random", "end", "collinear", "on_segment", "zero_length",
                    "touching", "mm"])
    )
    scale = 1e-3 if kind == "mm" else 1.0
    cap = _rand_capsule(rng, scale)
    if kind == "end":
        u = _unit(rng)
        c = cap.b + u * _logu(rng, 1e-9, 0.1)
        return kind, cap, Sphere(c, _radius(rng))
    if kind == "collinear":
        d = cap.b - cap.a
        c = cap.a + d * float(rng.uniform(-1.0, 2.0))
        return kind, cap, Sphere(c, _radius(rng))
    if kind == "on_segment":
        return kind, cap, Sphere(cap.a + (cap.b - cap.a) * float(rng.random()), _radius(rng))
    if kind == "zero_length":
        cap = Capsule(cap.a, cap.a, cap.radius)
    sph = _rand_sphere(rng, scale)
    if kind == "touching":
        cap, sph = _skim(rng, cap, sph)
    return kind, cap, sph


def _case_capsule_capsule(rng: np.random.Generator) -> tuple[str, Shape, Shape]:
    """One capsule-capsule case."""
    kind = str(
        rng.choice(["random", "random", "parallel", "near_parallel", "near_parallel",
                    "collinear", "crossing", "touching", "zero_length", "t_junction", "mm"])
    )
    if kind in ("random", "mm", "touching"):
        return kind, *_random_pair(rng, kind, _rand_capsule, _rand_capsule)
    if kind == "zero_length":
        x, y = _rand_capsule(rng), _rand_capsule(rng)
        x = Capsule(x.a, x.a, x.radius)
        if rng.random() < 0.3:
            y = Capsule(y.b, y.b, y.radius)
        return kind, x, y
    u = _unit(rng)
    l1, l2 = _logu(rng, 1e-3, 1.5), _logu(rng, 1e-3, 1.5)
    p0 = rng.uniform(-1, 1, 3)
    a0, b0 = p0, p0 + l1 * u
    if kind == "crossing":
        v = _unit(rng)
        x_pt = a0 + (b0 - a0) * float(rng.random())
        a1, b1 = _segment(x_pt, v, l2, float(rng.random()))
        if rng.random() < 0.5:
            n = np.cross(u, v)
            n /= np.linalg.norm(n)
            off = n * _logu(rng, 1e-12, 1e-6)
            a1, b1 = a1 + off, b1 + off
        return kind, Capsule(a0, b0, _radius(rng)), Capsule(a1, b1, _radius(rng))
    if kind == "t_junction":
        v = _perp(rng, u)
        x_pt = a0 + (b0 - a0) * float(rng.random())
        gap = 0.0 if rng.random() < 0.5 else _logu(rng, 1e-12, 1e-3)
        a1 = x_pt + v * gap
        return kind, Capsule(a0, b0, _radius(rng)), Capsule(a1, a1 + v * l2, _radius(rng))
    n = _perp(rng, u)
    gap = 0.0 if kind == "collinear" else _logu(rng, 1e-6, 0.5)
    v = u.copy()
    r0, r1 = _radius(rng, 0.01), _radius(rng, 0.01)
    if kind == "near_parallel":
        v = _rotate_about(u, _perp(rng, u), _logu(rng, 1e-13, 1e-3))
        if rng.random() < 0.4:  # nearly parallel lines that cross (or almost)
            gap = 0.0 if rng.random() < 0.5 else _logu(rng, 1e-12, 1e-6)
            r0 = r1 = 0.0
    if rng.random() < 0.5:
        v = -v
    shift = float(rng.uniform(-1.5, 1.5)) * max(l1, l2)
    a1 = p0 + n * gap + u * shift
    return kind, Capsule(a0, b0, r0), Capsule(a1 - v * l2 * float(rng.random()), a1 + v * l2, r1)


def _local_rect(rng: np.random.Generator, scale: float = 1.0) -> Rectangle:
    """Rectangle at the origin with identity rotation (local construction)."""
    return Rectangle(np.zeros(3), np.eye(3), rng.uniform(0.01, 0.6, 2) * scale, _radius(rng, 0.02))


def _case_capsule_rectangle(rng: np.random.Generator) -> tuple[str, Shape, Shape]:
    """One capsule-rectangle case."""
    kind = str(
        rng.choice(["random", "random", "parallel_above", "in_plane", "crossing",
                    "crossing_outside", "edge_parallel", "edge_near_parallel", "corner",
                    "touching", "zero_length", "degenerate", "axis_aligned", "mm"])
    )
    if kind in ("random", "mm", "touching"):
        return kind, *_random_pair(rng, kind, _rand_capsule, _rand_rect)
    if kind == "zero_length":
        cap, rect = _rand_capsule(rng), _rand_rect(rng)
        return kind, Capsule(cap.a, cap.a, cap.radius), rect
    rect = _local_rect(rng)
    hx, hy = rect.half_extents
    if kind == "degenerate":
        h = rect.half_extents.copy()
        h[int(rng.integers(2))] = 0.0
        if rng.random() < 0.3:
            h[:] = 0.0
        rect = Rectangle(rect.center, rect.rotation, h, rect.radius)
        hx, hy = rect.half_extents
    length = _logu(rng, 1e-3, 1.5)
    inside = np.array([rng.uniform(-hx, hx), rng.uniform(-hy, hy), 0.0])
    r = _radius(rng, 0.02)
    if kind in ("parallel_above", "in_plane", "degenerate", "axis_aligned"):
        z = 0.0 if kind == "in_plane" else _logu(rng, 1e-9, 0.5) * rng.choice([-1.0, 1.0])
        ang = float(rng.uniform(0, 2 * math.pi))
        if kind == "axis_aligned":
            ang = float(rng.integers(4)) * math.pi / 2
        u = np.array([math.cos(ang), math.sin(ang), 0.0])
        if kind == "axis_aligned":
            u = np.round(u)
        p = inside + np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), z])
        a, b = _segment(p, u, length, float(rng.random()))
        return kind, *_place(rng, (Capsule(a, b, r), rect), axis_aligned=kind == "axis_aligned")
    if kind == "crossing":
        u = _unit(rng)
        a, b = _segment(inside, u, length, float(rng.uniform(0.05, 0.95)))
        return kind, *_place(rng, (Capsule(a, b, r), rect))
    if kind == "crossing_outside":
        side = int(rng.integers(4))
        edge_pt = np.array(
            [hx, rng.uniform(-hy, hy), 0.0] if side % 2 == 0 else [rng.uniform(-hx, hx), hy, 0.0]
        )
        if side >= 2:
            edge_pt[:2] *= -1.0
        out = edge_pt.copy()
        out[side % 2] += np.sign(edge_pt[side % 2]) * _logu(rng, 1e-12, 1e-4)
        a, b = _segment(out, _unit(rng), length, float(rng.uniform(0.05, 0.95)))
        return kind, *_place(rng, (Capsule(a, b, r), rect))
    if kind in ("edge_parallel", "edge_near_parallel"):
        along_x = rng.random() < 0.5
        u = np.array([1.0, 0.0, 0.0]) if along_x else np.array([0.0, 1.0, 0.0])
        off = np.array([0.0, hy, 0.0]) if along_x else np.array([hx, 0.0, 0.0])
        off *= rng.choice([-1.0, 1.0])
        nrm = off / np.linalg.norm(off) if np.linalg.norm(off) > 0 else np.array([0.0, 1.0, 0.0])
        p = off + nrm * _logu(rng, 1e-9, 0.1) + np.array([0, 0, rng.uniform(-0.05, 0.05)])
        p += u * float(rng.uniform(-1.0, 1.0)) * max(hx, hy)
        if kind == "edge_near_parallel":
            u = _rotate_about(u, _perp(rng, u), _logu(rng, 1e-10, 1e-3))
        a, b = _segment(p, u, length, float(rng.random()))
        return kind, *_place(rng, (Capsule(a, b, r), rect))
    # corner
    corner = np.array([hx * rng.choice([-1, 1]), hy * rng.choice([-1, 1]), 0.0])
    p = corner + _unit(rng) * _logu(rng, 1e-9, 0.1)
    a, b = _segment(p, _unit(rng), length, float(rng.random()))
    return kind, *_place(rng, (Capsule(a, b, r), rect))


def _case_sphere_rectangle(rng: np.random.Generator) -> tuple[str, Shape, Shape]:
    """One sphere-rectangle case."""
    kind = str(
        rng.choice(["random", "random", "above", "edge", "corner", "in_plane", "touching",
                    "degenerate", "mm"])
    )
    if kind in ("random", "mm", "touching"):
        return kind, *_random_pair(rng, kind, _rand_sphere, _rand_rect)
    rect = _local_rect(rng)
    if kind == "degenerate":
        rect = Rectangle(rect.center, rect.rotation, [rect.half_extents[0], 0.0], rect.radius)
    hx, hy = rect.half_extents
    if kind in ("above", "degenerate"):
        c = np.array([rng.uniform(-hx, hx), rng.uniform(-hy, hy), _logu(rng, 1e-9, 0.5)])
    elif kind == "edge":
        c = np.array([hx + _logu(rng, 1e-9, 0.1), rng.uniform(-hy, hy), rng.uniform(-0.1, 0.1)])
    elif kind == "corner":
        c = np.array([hx, hy, 0.0]) + np.abs(_unit(rng)) * _logu(rng, 1e-9, 0.1)
    else:  # in_plane
        c = np.array([rng.uniform(-2 * hx, 2 * hx), rng.uniform(-2 * hy, 2 * hy), 0.0])
    return kind, *_place(rng, (Sphere(c, _radius(rng, 0.05)), rect))


def _case_rectangle_rectangle(rng: np.random.Generator) -> tuple[str, Shape, Shape]:
    """One rectangle-rectangle case."""
    kind = str(
        rng.choice(["random", "random", "coplanar", "stacked", "perpendicular", "edge_to_edge",
                    "crossing", "near_parallel", "touching", "degenerate", "mm"])
    )
    if kind in ("random", "mm", "touching"):
        return kind, *_random_pair(rng, kind, _rand_rect, _rand_rect)
    x = _local_rect(rng)
    h = rng.uniform(0.01, 0.6, 2)
    r = _radius(rng, 0.02)
    ang = float(rng.uniform(0, 2 * math.pi))
    cos, sin = math.cos(ang), math.sin(ang)
    rz = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
    if kind == "coplanar":
        c = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.0])
        y: Shape = Rectangle(c, rz, h, r)
    elif kind == "stacked":
        c = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), _logu(rng, 1e-9, 0.3)])
        y = Rectangle(c, rz if rng.random() < 0.5 else np.eye(3), h, r)
    elif kind == "near_parallel":
        c = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), _logu(rng, 1e-6, 0.3)])
        tilt = _logu(rng, 1e-10, 1e-3)
        axis = _perp(rng, np.array([0.0, 0.0, 1.0]))
        cols = np.column_stack([_rotate_about(col, axis, tilt) for col in rz.T])
        y = Rectangle(c, cols, h, r)
    elif kind == "perpendicular":
        rot = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]) @ rz
        c = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.8)])
        y = Rectangle(c, rot, h, r)
    elif kind == "edge_to_edge":
        hx0 = x.half_extents[0]
        gap = _logu(rng, 1e-9, 0.2)
        c = np.array([hx0 + gap + h[0], rng.uniform(-0.5, 0.5), rng.uniform(-1e-3, 1e-3)])
        y = Rectangle(c, np.eye(3), h, r)
    elif kind == "crossing":
        rot = _rotation(rng)
        c = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1)])
        y = Rectangle(c, rot, h, r)
    else:  # degenerate
        h[int(rng.integers(2))] = 0.0
        y = Rectangle(rng.uniform(-0.5, 0.5, 3), _rotation(rng), h, r)
    return kind, *_place(rng, (x, y), axis_aligned=rng.random() < 0.2)


_CASES: dict[str, Callable[[np.random.Generator], tuple[str, Shape, Shape]]] = {
    "sphere-sphere": _case_sphere_sphere,
    "capsule-sphere": _case_capsule_sphere,
    "capsule-capsule": _case_capsule_capsule,
    "capsule-rectangle": _case_capsule_rectangle,
    "sphere-rectangle": _case_sphere_rectangle,
    "rectangle-rectangle": _case_rectangle_rectangle,
}


def generate_pairs(
    pair_type: str, count: int, rng: np.random.Generator
) -> list[tuple[str, Shape, Shape]]:
    """Random pairs of one type, hard cases included.

    Args:
        pair_type: One of :data:`PAIR_TYPES`.
        count: Number of pairs.
        rng: Random generator.

    Returns:
        ``(case_label, x, y)`` triples; ``x`` and ``y`` are in the canonical
        order of the pair type name (e.g. capsule first, rectangle second).

    Raises:
        GeometryError: If the pair type is unknown.
    """
    if pair_type not in _CASES:
        raise GeometryError(
            f"unknown pair type {pair_type!r}; valid: {', '.join(PAIR_TYPES)}"
        )
    return [_CASES[pair_type](rng) for _ in range(count)]
