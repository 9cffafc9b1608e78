"""Exact oracle: SSV distances in rational arithmetic, to check the float kernels.

The oracle works on the exact binary values of the float inputs with rational
arithmetic (:class:`fractions.Fraction`): every core is an affine image of a
box of parameters (point: none; segment: ``s in [0, 1]``; rectangle:
``u in [-hx, hx]``, ``v in [-hy, hy]``), so the squared core distance is a
convex quadratic over a box. Its minimum lies in the relative interior of
some face of the box, where it is the solution of the face's normal
equations; enumerating all ``3^k`` faces (each parameter at its lower bound,
upper bound or free; ``k <= 4``) and solving each small system exactly gives
the exact squared distance [m^2]. The square root and the radii are then
taken with mpmath at 50 significant digits. It is slow (milliseconds per
pair) and independent of every kernel of :mod:`planner.ssv`.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from fractions import Fraction

import mpmath

from planner.errors import GeometryError
from planner.ssv.shapes import Capsule, Shape, Sphere

__all__ = ["exact_core_sqdist", "exact_distance", "exact_distance_rounded"]

_DIGITS = 50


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


def _ssv_distance(d2: Fraction, x: Shape, y: Shape) -> mpmath.mpf:
    """``sqrt(d2) - r_x - r_y`` to :data:`_DIGITS` significant digits [m]."""
    with mpmath.workdps(_DIGITS):
        core = mpmath.sqrt(mpmath.mpf(d2.numerator) / mpmath.mpf(d2.denominator))
        return core - mpmath.mpf(x.radius) - mpmath.mpf(y.radius)


def exact_distance(x: Shape, y: Shape) -> mpmath.mpf:
    """Exact SSV distance to 50 significant digits [m].

    Args:
        x: First shape.
        y: Second shape.

    Returns:
        ``sqrt(exact squared core distance) - r_x - r_y`` as an mpmath number.
    """
    return _ssv_distance(exact_core_sqdist(x, y), x, y)


def exact_distance_rounded(x: Shape, y: Shape) -> tuple[float, bool]:
    """Exact SSV distance rounded to a float, and whether the cores intersect.

    Args:
        x: First shape.
        y: Second shape.

    Returns:
        ``(distance [m], cores_intersect)``; the cores intersect when the
        exact squared core distance is 0.
    """
    d2 = exact_core_sqdist(x, y)
    return float(_ssv_distance(d2, x, y)), d2 == 0
