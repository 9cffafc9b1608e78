"""``ssvplan crossval``: hand-written SSV distances against coal and an exact oracle.

For every pair type (sphere-sphere, capsule-sphere, capsule-capsule,
capsule-rectangle, sphere-rectangle, rectangle-rectangle) random pairs are
drawn, about half of them hard cases: parallel, nearly parallel (1e-13 to
1e-3 rad, also crossing with zero radii), collinear, crossing,
skimming/touching (gap of +-1e-12 to 1e-6 m), zero-length segments,
degenerate rectangles, axis-aligned and millimetre-scale configurations.
Each pair is evaluated by the vectorised batch functions of
:mod:`planner.ssv` and by coal (:mod:`planner.ssv.coal_backend`, one call per pair).

Where the two differ by more than :data:`TOLERANCE` (1e-9 m), or their signs
differ, the exact oracle decides which one is wrong. The oracle works on the
exact binary values of the float inputs with rational arithmetic
(:class:`fractions.Fraction`): every core is an affine image of a box of
parameters (point: none; segment: ``s in [0, 1]``; rectangle:
``u in [-hx, hx]``, ``v in [-hy, hy]``), so the squared core distance is a
convex quadratic over a box. Its minimum lies in the relative interior of some
face of the box, where it is the solution of the face's normal equations;
enumerating all ``3^k`` faces (each parameter at its lower bound, upper bound
or free; ``k <= 4``) and solving each small system exactly gives the exact
squared distance. The square root and the radii are then taken with mpmath at
50 significant digits. A random sample of agreeing pairs is audited against
the oracle as well.

The command exits with status 1 when a hand-written distance of a separated
pair is wrong by more than 1e-9 m.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from fractions import Fraction
from typing import Any

import mpmath
import numpy as np
from numpy.typing import NDArray

from planner import ssv
from planner.errors import GeometryError
from planner.ssv import Capsule, Rectangle, Shape, Sphere
from planner.ssv.coal_backend import DEFAULT_GJK_TOLERANCE, CoalPair, distance_request

__all__ = [
    "PAIR_TYPES",
    "TOLERANCE",
    "CrossvalReport",
    "Disagreement",
    "PairTypeReport",
    "exact_core_sqdist",
    "exact_distance",
    "generate_pairs",
    "main",
    "run_crossval",
]

#: Largest accepted error of a distance [m].
TOLERANCE = 1e-9
#: Pair types in report order.
PAIR_TYPES = (
    "sphere-sphere",
    "capsule-sphere",
    "capsule-capsule",
    "capsule-rectangle",
    "sphere-rectangle",
    "rectangle-rectangle",
)
_DIGITS = 50


# --------------------------------------------------------------------------
# Exact oracle
# --------------------------------------------------------------------------


def _frac_vec(values: Sequence[float]) -> list[Fraction]:
    """Exact rationals of float components."""
    return [Fraction(float(v)) for v in values]


def _core_param(shape: Shape) -> tuple[list[Fraction], list[list[Fraction]], list[tuple]]:
    """Affine parametrisation of a core: origin, columns, parameter bounds.

    Args:
        shape: An SSV shape.

    Returns:
        ``(origin, columns, bounds)`` in exact rationals; the core is
        ``origin + sum_i z_i columns[i]`` with ``bounds[i][0] <= z_i <= bounds[i][1]``.
    """
    if isinstance(shape, Sphere):
        return _frac_vec(shape.center), [], []
    if isinstance(shape, Capsule):
        a = _frac_vec(shape.a)
        b = _frac_vec(shape.b)
        return a, [[bi - ai for ai, bi in zip(a, b)]], [(Fraction(0), Fraction(1))]
    rot = shape.rotation
    hx, hy = (Fraction(float(h)) for h in shape.half_extents)
    return (
        _frac_vec(shape.center),
        [_frac_vec(rot[:, 0]), _frac_vec(rot[:, 1])],
        [(-hx, hx), (-hy, hy)],
    )


def _solve(mat: list[list[Fraction]], rhs: list[Fraction]) -> list[Fraction] | None:
    """Solve a small linear system exactly (Gaussian elimination).

    Args:
        mat: Square matrix (copied).
        rhs: Right-hand side.

    Returns:
        The solution, or ``None`` if the matrix is singular.
    """
    n = len(rhs)
    m = [row[:] + [rhs[i]] for i, row in enumerate(mat)]
    for col in range(n):
        piv = next((r for r in range(col, n) if m[r][col] != 0), None)
        if piv is None:
            return None
        m[col], m[piv] = m[piv], m[col]
        p = m[col][col]
        for r in range(col + 1, n):
            fac = m[r][col] / p
            if fac:
                m[r] = [vr - fac * vc for vr, vc in zip(m[r], m[col])]
    sol = [Fraction(0)] * n
    for r in range(n - 1, -1, -1):
        acc = m[r][n] - sum(m[r][c] * sol[c] for c in range(r + 1, n))
        sol[r] = acc / m[r][r]
    return sol


def exact_core_sqdist(x: Shape, y: Shape) -> Fraction:
    """Exact squared distance between the cores of two shapes [m^2].

    Uses the exact binary values of all float inputs (the rectangle's axes are
    taken as stored; they are orthonormal to rounding).

    Args:
        x: First shape.
        y: Second shape.

    Returns:
        The squared core distance as an exact rational.
    """
    ox, cx, bx = _core_param(x)
    oy, cy, by = _core_param(y)
    cols = cx + [[-v for v in col] for col in cy]
    bounds = bx + by
    w = [a - b for a, b in zip(ox, oy)]
    k = len(cols)
    gram = [[sum(ci * cj for ci, cj in zip(cols[i], cols[j])) for j in range(k)] for i in range(k)]
    cw = [sum(ci * wi for ci, wi in zip(cols[i], w)) for i in range(k)]
    ww = sum(v * v for v in w)
    best: Fraction | None = None
    for states in itertools.product((0, 1, 2), repeat=k):
        z: list[Fraction] = [Fraction(0)] * k
        free = [i for i, st in enumerate(states) if st == 2]
        for i, st in enumerate(states):
            if st < 2:
                z[i] = bounds[i][st]
        if free:
            mat = [[gram[i][j] for j in free] for i in free]
            rhs = [
                -(cw[i] + sum(gram[i][j] * z[j] for j in range(k) if states[j] < 2)) for i in free
            ]
            sol = _solve(mat, rhs)
            if sol is None:
                continue
            ok = True
            for i, val in zip(free, sol):
                if not bounds[i][0] <= val <= bounds[i][1]:
                    ok = False
                    break
                z[i] = val
            if not ok:
                continue
        val = ww + 2 * sum(z[i] * cw[i] for i in range(k))
        val += sum(z[i] * gram[i][j] * z[j] for i in range(k) for j in range(k))
        if best is None or val < best:
            best = val
    if best is None:  # the corner cases (no free variable) always give one; never reached
        raise GeometryError("exact oracle: no candidate face was feasible")
    return max(best, Fraction(0))


def exact_distance(x: Shape, y: Shape) -> mpmath.mpf:
    """Exact SSV distance to 50 significant digits [m].

    Args:
        x: First shape.
        y: Second shape.

    Returns:
        ``sqrt(exact squared core distance) - r_x - r_y`` as an mpmath number.
    """
    d2 = exact_core_sqdist(x, y)
    with mpmath.workdps(_DIGITS):
        core = mpmath.sqrt(mpmath.mpf(d2.numerator) / mpmath.mpf(d2.denominator))
        return core - mpmath.mpf(x.radius) - mpmath.mpf(y.radius)


# --------------------------------------------------------------------------
# Random pairs, hard cases included
# --------------------------------------------------------------------------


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
    core = ssv.core_distance(x, y)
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


def _case_sphere_sphere(rng: np.random.Generator) -> tuple[str, Shape, Shape]:
    """One sphere-sphere case."""
    kind = rng.choice(["random", "random", "touching", "concentric", "mm"])
    if kind == "concentric":
        c = rng.uniform(-1, 1, 3)
        return kind, Sphere(c, _radius(rng)), Sphere(c, _radius(rng))
    scale = 1e-3 if kind == "mm" else 1.0
    x, y = _rand_sphere(rng, scale), _rand_sphere(rng, scale)
    if kind == "touching":
        x, y = _skim(rng, x, y)
    return kind, x, y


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
    if kind in ("random", "mm", "zero_length", "touching"):
        scale = 1e-3 if kind == "mm" else 1.0
        x, y = _rand_capsule(rng, scale), _rand_capsule(rng, scale)
        if kind == "zero_length":
            x = Capsule(x.a, x.a, x.radius)
            if rng.random() < 0.3:
                y = Capsule(y.b, y.b, y.radius)
        if kind == "touching":
            x, y = _skim(rng, x, y)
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
    if kind in ("random", "mm", "touching", "zero_length"):
        scale = 1e-3 if kind == "mm" else 1.0
        cap, rect = _rand_capsule(rng, scale), _rand_rect(rng, scale)
        if kind == "zero_length":
            cap = Capsule(cap.a, cap.a, cap.radius)
        if kind == "touching":
            cap, rect = _skim(rng, cap, rect)
        return kind, cap, rect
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
        scale = 1e-3 if kind == "mm" else 1.0
        sph, rect = _rand_sphere(rng, scale), _rand_rect(rng, scale)
        if kind == "touching":
            sph, rect = _skim(rng, sph, rect)
        return kind, sph, rect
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
        scale = 1e-3 if kind == "mm" else 1.0
        x, y = _rand_rect(rng, scale), _rand_rect(rng, scale)
        if kind == "touching":
            x, y = _skim(rng, x, y)
        return kind, x, y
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


# --------------------------------------------------------------------------
# Batch evaluation of one pair type
# --------------------------------------------------------------------------


def _stack(shapes: Sequence[Shape]) -> list[NDArray[np.float64]]:
    """Batch arguments of same-type shapes."""
    radii = np.array([s.radius for s in shapes])
    first = shapes[0]
    if isinstance(first, Sphere):
        return [np.array([s.center for s in shapes]), radii]  # type: ignore[union-attr]
    if isinstance(first, Capsule):
        return [
            np.array([s.a for s in shapes]),  # type: ignore[union-attr]
            np.array([s.b for s in shapes]),  # type: ignore[union-attr]
            radii,
        ]
    return [
        np.array([s.center for s in shapes]),  # type: ignore[union-attr]
        np.array([s.rotation for s in shapes]),  # type: ignore[union-attr]
        np.array([s.half_extents for s in shapes]),  # type: ignore[union-attr]
        radii,
    ]


_BATCH = {
    "sphere-sphere": ssv.sphere_sphere_batch,
    "capsule-sphere": ssv.capsule_sphere_batch,
    "capsule-capsule": ssv.capsule_capsule_batch,
    "capsule-rectangle": ssv.capsule_rectangle_batch,
    "sphere-rectangle": ssv.sphere_rectangle_batch,
    "rectangle-rectangle": ssv.rectangle_rectangle_batch,
}


def _timed(func: Callable[[], Any], min_time: float = 0.02) -> tuple[Any, float]:
    """Run ``func`` repeatedly for at least ``min_time`` [s]; best time per run."""
    result = func()
    best = math.inf
    spent = 0.0
    runs = 0
    while spent < min_time or runs < 3:
        t0 = time.perf_counter()
        func()
        dt = time.perf_counter() - t0
        best = min(best, dt)
        spent += dt
        runs += 1
    return result, best


# --------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Disagreement:
    """A pair on which the hand-written and the coal distance disagree.

    Attributes:
        pair_type: Pair type name.
        index: Index of the pair within its type.
        case: Case label (e.g. ``"near_parallel"``).
        ssv: Hand-written distance [m].
        coal: coal distance [m].
        exact: Oracle distance [m] (rounded to float).
        ssv_error: ``|ssv - exact|`` [m].
        coal_error: ``|coal - exact|`` [m]; for pairs whose cores intersect
            coal reports a penetration depth, so there only its sign is judged.
        verdict: ``"coal wrong"``, ``"ssv wrong"``, ``"both wrong"`` or
            ``"both right"`` (both within the tolerance; e.g. a sign flip of a
            touching pair), with a note when coal was judged by sign only.
    """

    pair_type: str
    index: int
    case: str
    ssv: float
    coal: float
    exact: float
    ssv_error: float
    coal_error: float
    verdict: str


@dataclass(frozen=True)
class PairTypeReport:
    """Cross-validation statistics of one pair type.

    Attributes:
        pair_type: Pair type name.
        count: Number of pairs.
        separated: Pairs with a positive distance (oracle, else hand-written).
        max_diff: Largest ``|ssv - coal|`` over separated pairs [m].
        p99_diff: 99th percentile of ``|ssv - coal|`` over separated pairs [m].
        overlapping: Pairs with a distance ``<= 0``.
        sign_agreements: Overlapping pairs on which coal is ``<= 0`` too.
        disagreements: Pairs that differ by more than the tolerance (or in sign).
        ssv_wrong: Separated pairs where the hand-written value is off by more
            than the tolerance from the oracle.
        coal_wrong: Checked pairs where coal is off by more than the tolerance
            (by sign only when the cores intersect).
        audited: Agreeing pairs also checked against the oracle.
        audit_max_error: Largest ``|ssv - exact|`` over the audited pairs [m].
        ssv_pairs_per_s: Throughput of the batch functions on these pairs.
        coal_pairs_per_s: Throughput of coal, one call per pair.
    """

    pair_type: str
    count: int
    separated: int
    max_diff: float
    p99_diff: float
    overlapping: int
    sign_agreements: int
    disagreements: tuple[Disagreement, ...]
    ssv_wrong: int
    coal_wrong: int
    audited: int
    audit_max_error: float
    ssv_pairs_per_s: float
    coal_pairs_per_s: float


@dataclass(frozen=True)
class CrossvalReport:
    """Result of :func:`run_crossval`.

    Attributes:
        pairs: Requested number of pairs (split over the six types).
        seed: Random seed.
        tolerance: Accepted error [m].
        gjk_tolerance: coal's GJK tolerance used.
        types: Per pair type statistics, in :data:`PAIR_TYPES` order.
        elapsed: Wall time of the run [s].
    """

    pairs: int
    seed: int
    tolerance: float
    gjk_tolerance: float
    types: tuple[PairTypeReport, ...]
    elapsed: float

    @property
    def ok(self) -> bool:
        """True when no hand-written distance of a separated pair is wrong."""
        return all(t.ssv_wrong == 0 for t in self.types)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dictionary of the report (``ok`` included)."""
        data = asdict(self)
        data["ok"] = self.ok
        return data


def _verdict(ssv_bad: bool, coal_bad: bool) -> str:
    """Label of a disagreement."""
    if ssv_bad and coal_bad:
        return "both wrong"
    if ssv_bad:
        return "ssv wrong"
    if coal_bad:
        return "coal wrong"
    return "both right"


def _oracle(x: Shape, y: Shape) -> tuple[float, bool]:
    """Exact SSV distance (rounded to float) and whether the cores intersect."""
    d2 = exact_core_sqdist(x, y)
    with mpmath.workdps(_DIGITS):
        core = mpmath.sqrt(mpmath.mpf(d2.numerator) / mpmath.mpf(d2.denominator))
        dist = core - mpmath.mpf(x.radius) - mpmath.mpf(y.radius)
    return float(dist), d2 == 0


def _check_type(
    pair_type: str,
    cases: list[tuple[str, Shape, Shape]],
    rng: np.random.Generator,
    *,
    audit: int,
    gjk_tolerance: float,
    tolerance: float,
) -> PairTypeReport:
    """Evaluate and compare one pair type."""
    xs = [c[1] for c in cases]
    ys = [c[2] for c in cases]
    args = _stack(xs) + _stack(ys)
    batch = _BATCH[pair_type]
    ours, t_ours = _timed(lambda: batch(*args))
    req = distance_request(gjk_tolerance)
    queries = [CoalPair(x, y, request=req) for x, y in zip(xs, ys)]
    theirs, t_coal = _timed(lambda: np.array([q.distance() for q in queries]))
    n = len(cases)

    disagreements: list[Disagreement] = []
    exact: dict[int, float] = {}
    diff = np.abs(ours - theirs)
    suspicious = np.flatnonzero((diff > tolerance) & ((ours > 0) | (theirs > 0)))
    sign_mismatch = np.flatnonzero((ours > 0) != (theirs > 0))
    to_check = sorted(set(suspicious.tolist()) | set(sign_mismatch.tolist()))
    cores_meet: dict[int, bool] = {}
    for i in to_check:
        exact[i], cores_meet[i] = _oracle(xs[i], ys[i])
    rest = [i for i in range(n) if i not in exact]
    audit_idx = rng.choice(rest, size=min(audit, len(rest)), replace=False) if rest else []
    audit_err = 0.0
    ssv_wrong = 0
    for i in audit_idx:
        ex, meet = _oracle(xs[i], ys[i])
        err = abs(float(ours[i]) - ex)
        audit_err = max(audit_err, err)
        if err > tolerance and (ex > 0 or ours[i] > 0):
            exact[int(i)], cores_meet[int(i)] = ex, meet
            to_check.append(int(i))
    coal_wrong = 0
    for i in sorted(set(to_check)):
        ex = exact[i]
        o, c = float(ours[i]), float(theirs[i])
        ssv_bad = abs(o - ex) > tolerance and (ex > 0.0 or o > 0)
        if cores_meet[i]:
            # Intersecting cores: coal reports a penetration depth, ssv
            # -(r_x + r_y); only the sign is comparable.
            coal_bad = c > tolerance
        else:
            coal_bad = abs(c - ex) > tolerance
        ssv_wrong += ssv_bad
        coal_wrong += coal_bad
        verdict = _verdict(ssv_bad, coal_bad)
        if cores_meet[i] and not coal_bad:
            verdict += " (cores intersect: coal's penetration depth judged by sign)"
        disagreements.append(
            Disagreement(pair_type, i, cases[i][0], o, c, ex, abs(o - ex), abs(c - ex), verdict)
        )
    truth = np.array([exact.get(i, float(ours[i])) for i in range(n)])
    sep = truth > 0.0
    sep_diff = diff[sep]
    return PairTypeReport(
        pair_type=pair_type,
        count=n,
        separated=int(sep.sum()),
        max_diff=float(sep_diff.max()) if sep_diff.size else 0.0,
        p99_diff=float(np.percentile(sep_diff, 99)) if sep_diff.size else 0.0,
        overlapping=int((~sep).sum()),
        sign_agreements=int(((theirs <= 0) & ~sep).sum()),
        disagreements=tuple(disagreements),
        ssv_wrong=ssv_wrong,
        coal_wrong=coal_wrong,
        audited=len(audit_idx),
        audit_max_error=audit_err,
        ssv_pairs_per_s=n / t_ours if t_ours > 0 else math.inf,
        coal_pairs_per_s=n / t_coal if t_coal > 0 else math.inf,
    )


def run_crossval(
    pairs: int = 2000,
    seed: int = 0,
    *,
    audit: int = 20,
    gjk_tolerance: float = DEFAULT_GJK_TOLERANCE,
    tolerance: float = TOLERANCE,
) -> CrossvalReport:
    """Cross-validate the hand-written distances against coal and the oracle.

    Args:
        pairs: Total number of random pairs, split evenly over the six types.
        seed: Random seed.
        audit: Agreeing pairs per type additionally checked against the oracle.
        gjk_tolerance: coal's GJK tolerance.
        tolerance: Accepted error [m].

    Returns:
        The report.

    Raises:
        GeometryError: If ``pairs < 6`` or ``audit < 0``.
    """
    if pairs < len(PAIR_TYPES):
        raise GeometryError(f"pairs must be >= {len(PAIR_TYPES)} (one per pair type), got {pairs}")
    if audit < 0:
        raise GeometryError(f"audit must be >= 0, got {audit}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    per = [pairs // len(PAIR_TYPES)] * len(PAIR_TYPES)
    for i in range(pairs - sum(per)):
        per[i] += 1
    reports = []
    for pair_type, count in zip(PAIR_TYPES, per):
        cases = generate_pairs(pair_type, count, rng)
        reports.append(
            _check_type(pair_type, cases, rng, audit=audit, gjk_tolerance=gjk_tolerance,
                        tolerance=tolerance)
        )
    return CrossvalReport(
        pairs=pairs,
        seed=seed,
        tolerance=tolerance,
        gjk_tolerance=gjk_tolerance,
        types=tuple(reports),
        elapsed=time.perf_counter() - t0,
    )


def _format(report: CrossvalReport) -> Iterator[str]:
    """Human-readable lines of a report."""
    yield (
        f"ssvplan crossval: {report.pairs} pairs, seed {report.seed}, tolerance "
        f"{report.tolerance:g} m, coal gjk_tolerance {report.gjk_tolerance:g}"
    )
    yield ""
    head = (
        f"{'pair type':<20} {'pairs':>6} {'separated':>9} {'max|diff|':>10} {'p99|diff|':>10} "
        f"{'overlap':>7} {'sign ok':>9} {'disagree':>8} {'ssv bad':>7} {'coal bad':>8} "
        f"{'ssv [pairs/s]':>13} {'coal [pairs/s]':>14}"
    )
    yield head
    yield "-" * len(head)
    for t in report.types:
        yield (
            f"{t.pair_type:<20} {t.count:>6} {t.separated:>9} {t.max_diff:>10.2e} "
            f"{t.p99_diff:>10.2e} {t.overlapping:>7} {f'{t.sign_agreements}/{t.overlapping}':>9} "
            f"{len(t.disagreements):>8} {t.ssv_wrong:>7} {t.coal_wrong:>8} "
            f"{t.ssv_pairs_per_s:>13.3g} {t.coal_pairs_per_s:>14.3g}"
        )
    dis = [d for t in report.types for d in t.disagreements]
    yield ""
    if dis:
        yield f"disagreements (> {report.tolerance:g} m or sign), decided by the exact oracle:"
        for d in dis:
            yield (
                f"  {d.pair_type} #{d.index} ({d.case}): ssv {d.ssv:.15g}  coal {d.coal:.15g}  "
                f"exact {d.exact:.15g}  -> {d.verdict} (ssv err {d.ssv_error:.2g}, "
                f"coal err {d.coal_error:.2g})"
            )
    else:
        yield "no disagreements"
    audited = sum(t.audited for t in report.types)
    worst = max((t.audit_max_error for t in report.types), default=0.0)
    yield (
        f"audit: {audited} agreeing pairs checked against the exact oracle, "
        f"max |ssv - exact| = {worst:.2g} m"
    )
    status = "OK" if report.ok else "FAIL"
    bad = sum(t.ssv_wrong for t in report.types)
    yield (
        f"result: {status}: {bad} hand-written distances wrong by more than "
        f"{report.tolerance:g} m ({report.elapsed:.1f} s)"
    )


def main(argv: list[str] | None = None) -> int:
    """Command line ``ssvplan crossval [--pairs N] [--seed S] [--json]``.

    Args:
        argv: Arguments after ``crossval`` (default: ``sys.argv[1:]``).

    Returns:
        0 when every separated hand-written distance is within 1e-9 m of the
        exact oracle, 1 otherwise (2 on usage errors, from argparse).
    """
    parser = argparse.ArgumentParser(
        prog="ssvplan crossval",
        description="Cross-validate the hand-written SSV distances against coal; an exact "
        "rational oracle decides disagreements larger than 1e-9 m.",
    )
    parser.add_argument("--pairs", type=int, default=2000, metavar="N",
                        help="random pairs over all six pair types (default 2000)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    parser.add_argument("--audit", type=int, default=20, metavar="K",
                        help="agreeing pairs per type also checked by the oracle (default 20)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.pairs < len(PAIR_TYPES):
        parser.error(f"--pairs must be >= {len(PAIR_TYPES)} (one per pair type)")
    if args.audit < 0:
        parser.error("--audit must be >= 0")
    report = run_crossval(args.pairs, args.seed, audit=args.audit)
    if args.json:
        print(json.dumps(report.to_json(), indent=2))
    else:
        for line in _format(report):
            print(line)
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
