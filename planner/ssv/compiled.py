"""Compiled (numba) batch kernels: the batch API's pairs in one machine-code loop.

The NumPy batch path of :mod:`planner.ssv.batch` evaluates a kernel of
:mod:`planner.ssv.kernels` as a few hundred whole-array operations per chunk
of pairs, each of which writes a temporary: ~100-140 ns per segment-segment
or segment-rectangle pair and ~40 ns per segment-point pair, plus ~100 us of
per-call overhead, although the arithmetic is a few dozen floating point
operations. The functions here run the same kernels pair by pair in one loop
compiled by numba (``@numba.njit``, no build step), with everything in
registers: ~35-40 ns per segment-segment pair (the latency of its chain of
divisions and Newton steps), 2-4.5x faster on large batches and 7-12x on
small ones (49 pairs: ~9 us per call instead of 60-120 us).
:func:`capsule_pair_distances` also does the gather of
:func:`planner.world.capsule_distances.pair_distances` in the loop (~40 ns
per pair there instead of ~280 ns with NumPy, ~140 ns with the compiled
batch function behind NumPy's gather).

**Reference and accuracy.** The NumPy kernels stay the reference. Each
function here is a transcription of its kernel that performs the same IEEE-754
double operations (``+ - * /``, ``sqrt``, comparisons, NaN-propagating
``min``/``max`` as ``np.minimum``/``np.maximum``) in the same order, including
the bool-times-float products of the NumPy source, so the results are bit for
bit identical: 0 ulp (``tests/test_ssv_compiled.py`` checks it on random and
degenerate batches; the bitwise batch-versus-scalar tests of
``tests/test_ssv.py`` run on these kernels by default). Results could differ
only if the two stopped evaluating the same operation sequence:

* FMA contraction: fusing ``a * b + c`` into one fused multiply-add rounds
  once instead of twice (up to half an ulp of the product per fusion, which
  the following operations carry on). LLVM fuses only operations that carry
  the ``contract`` fast-math flag; numba sets it only with ``fastmath``,
  which these kernels do not use (checked: separate ``vmulsd``/``vaddsd`` on
  an AVX2/FMA CPU).
* Reassociation, reciprocal or ``sqrt`` approximations, flush-to-zero:
  ``fastmath`` only, too.
* A change of either source: the transcription follows
  :mod:`planner.ssv.kernels` line by line (keep it so); the tests fail on any
  divergence.

Signed zeros are the one freedom: ``np.maximum(-0.0, 0.0)`` is ``-0.0`` in
NumPy's scalar loop and may be ``+0.0`` in its SIMD loops; a zero only ever
reaches a result squared or through ``abs``, so the results do not depend on
it. Division follows IEEE (``error_model="numpy"``), as NumPy does.

**Calling convention.** :func:`run` takes the batch function's arguments:
each becomes an ``(M, n_components)`` array, or ``(1, n_components)`` when it
has no leading dimensions (one shape against many), read with row stride 1 or
0; general broadcasting goes through :func:`planner.ssv.batch._prepare` first
(:func:`run_prepared`). One signature per function (float64 2-D arrays of any
layout, read-only) covers every input, so each function compiles once: on its
first call, or it loads from numba's on-disk cache (``__pycache__`` beside
this file, ``cache=True``; a change of this file invalidates it).

**Costs that NumPy does not have** (measured on this 2-core machine):
importing this module imports numba (~0.2-0.3 s); the first compiled call of a
process initialises numba's CPU target (~0.1-0.3 s, which imports
``scipy.linalg`` when it is not yet imported); then each kernel loads from the
cache in ~3 ms, or compiles when the cache is cold (a fresh checkout compiles
everything a planning run uses in about 15 s, once). The batch kernels alone
would not earn that back in a short process; with the arm's whole pipeline
compiled (:class:`ChainCapsules`, :mod:`robots.compiled_ik`) a planning run
does: Example 1 end to end takes 4.5-5.9 s against 8.3 s with NumPy.

**The cosines.** The kernels that interpolate configurations, and the loop
that gives every placement its joints' cosines (``_chain_trig``), take the
cosines and sines from ``math.cos`` / ``math.sin``, i.e. the C library, which
NumPy's float64 ``np.cos`` / ``np.sin`` also call on this platform (a test
checks that they agree). numba would replace them with Intel's SVML, which is
not correctly rounded, if the ``icc_rt`` package were installed; the results
would then differ from NumPy's in the last bits (the certificate stays sound,
its decisions could differ at a margin within an ulp of zero).

**Threads.** The arm loops of :class:`ChainCapsules` compile with
``nogil=True``, and each writes row i of its outputs from row i of its inputs
only, so their batches are cut into row chunks that the calling thread and a
small pool share (:func:`robots.parallel.for_row_chunks`, ``SSVPLAN_THREADS``):
the results are the one-thread results bit for bit. Each chunk gets its own
scratch arrays. The single batch kernels of :func:`compiled_kernel` run in the
calling thread.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numba
import numpy as np
from numba import types
from numpy.typing import ArrayLike

from planner.ssv.validation import FloatArray
from robots.parallel import for_row_chunks

__all__ = [
    "COMPILED", "ChainCapsules", "capsule_pair_distances", "compiled_kernel", "run", "run_prepared",
]

# The constants of planner.ssv.kernels, copied: numba freezes globals into the
# compiled code, and its cache tracks this file only (the tests compare them).
_TINY = 1e-300
_PARALLEL = 1e-24
_FLAT = 1e-150
_BIG = 1e300

# error_model="numpy": IEEE division (x / 0 is inf or NaN, as in NumPy) instead
# of a ZeroDivisionError check and branch per division.
_jit = numba.njit(cache=True, error_model="numpy")


# --------------------------------------------------------------------------
# Elementary operations (planner.ssv.ops.ARRAY_OPS)
# --------------------------------------------------------------------------


@_jit
def _max(x: float, y: float) -> float:
    """``np.maximum`` on floats: NaN if either is NaN."""
    return x if (x >= y or x != x) else y


@_jit
def _min(x: float, y: float) -> float:
    """``np.minimum`` on floats: NaN if either is NaN."""
    return x if (x <= y or x != x) else y


@_jit
def _clamp(x: float, lo: float, hi: float) -> float:
    """``np.minimum(np.maximum(x, lo), hi)``."""
    return _min(_max(x, lo), hi)


@_jit
def _clamp01(x: float) -> float:
    """``np.minimum(np.maximum(x, 0.0), 1.0)``."""
    return _min(_max(x, 0.0), 1.0)


@_jit
def _f(flag: bool) -> float:
    """A bool as NumPy multiplies it with a float: 1.0 or 0.0."""
    return 1.0 if flag else 0.0


# --------------------------------------------------------------------------
# Core kernels (planner.ssv.kernels / planner.ssv.pairs), one pair each
# --------------------------------------------------------------------------


@_jit
def _point_point(p: tuple, q: tuple) -> float:
    """:func:`planner.ssv.pairs.sqdist_point_point` [m^2]."""
    ex = p[0] - q[0]
    ey = p[1] - q[1]
    ez = p[2] - q[2]
    return ex * ex + ey * ey + ez * ez


@_jit
def _point_segment(p: tuple, a: tuple, b: tuple) -> float:
    """:func:`planner.ssv.kernels.point_segment`, squared distance only [m^2]."""
    px, py, pz = p
    ax, ay, az = a
    dx = b[0] - ax
    dy = b[1] - ay
    dz = b[2] - az
    wx = px - ax
    wy = py - ay
    wz = pz - az
    t = _clamp01((wx * dx + wy * dy + wz * dz) / _max(dx * dx + dy * dy + dz * dz, _TINY))
    ex = wx - t * dx
    ey = wy - t * dy
    ez = wz - t * dz
    return ex * ex + ey * ey + ez * ez


@_jit
def _segment_segment(p0: tuple, p1: tuple, q0: tuple, q1: tuple) -> float:
    """:func:`planner.ssv.kernels.segment_segment`, squared distance only [m^2]."""
    p0x, p0y, p0z = p0
    q0x, q0y, q0z = q0
    d1x = p1[0] - p0x
    d1y = p1[1] - p0y
    d1z = p1[2] - p0z
    d2x = q1[0] - q0x
    d2y = q1[1] - q0y
    d2z = q1[2] - q0z
    rx = p0x - q0x
    ry = p0y - q0y
    rz = p0z - q0z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    b = d1x * d2x + d1y * d2y + d1z * d2z
    c = d1x * rx + d1y * ry + d1z * rz
    f = d2x * rx + d2y * ry + d2z * rz
    nx = d1y * d2z - d1z * d2y
    ny = d1z * d2x - d1x * d2z
    nz = d1x * d2y - d1y * d2x
    nn = nx * nx + ny * ny + nz * nz
    thr = _PARALLEL * a * e + _TINY
    inv = _f(nn > thr) / _max(nn, thr)
    ie = 1.0 / _max(e, _TINY)
    s = (b * f - c * e) * inv
    for _ in range(2):
        t = (b * s + f) * ie
        ux = rx + s * d1x - t * d2x
        uy = ry + s * d1y - t * d2y
        uz = rz + s * d1z - t * d2z
        cu = d1x * ux + d1y * uy + d1z * uz
        fu = d2x * ux + d2y * uy + d2z * uz
        s = s + (b * fu - cu * e) * inv
    s = _clamp01(s)
    t = _clamp01((b * s + f) * ie)
    s = _clamp01((b * t - c) / _max(a, _TINY))
    ux = rx + s * d1x - t * d2x
    uy = ry + s * d1y - t * d2y
    uz = rz + s * d1z - t * d2z
    return ux * ux + uy * uy + uz * uz


@_jit
def _dir_to_local(wx: float, wy: float, wz: float, rot: tuple) -> tuple:
    """:func:`planner.ssv.kernels.dir_to_local`: ``R^T d``."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    return (
        r00 * wx + r10 * wy + r20 * wz,
        r01 * wx + r11 * wy + r21 * wz,
        r02 * wx + r12 * wy + r22 * wz,
    )


@_jit
def _to_local(p: tuple, c: tuple, rot: tuple) -> tuple:
    """:func:`planner.ssv.kernels.to_local`: ``R^T (p - c)`` [m]."""
    return _dir_to_local(p[0] - c[0], p[1] - c[1], p[2] - c[2], rot)


@_jit
def _point_rect_local(x: float, y: float, z: float, hx: float, hy: float) -> float:
    """:func:`planner.ssv.kernels.point_rect_local` [m^2]."""
    ex = _max(abs(x) - hx, 0.0)
    ey = _max(abs(y) - hy, 0.0)
    return ex * ex + ey * ey + z * z


@_jit
def _g(a: float, d: float, lo: float, hi: float, s: float, dzaz: float, dzdz: float) -> float:
    """``_g_x`` / ``_g_y`` of :func:`planner.ssv.kernels.segment_rect_local`."""
    y = a + s * d
    return (y - _clamp(y, lo, hi)) * d + (dzaz + s * dzdz)


@_jit
def _segment_rect_local(a: tuple, d: tuple, hx: float, hy: float) -> float:
    """:func:`planner.ssv.kernels.segment_rect_local`, squared distance only [m^2]."""
    ax, ay, az = a
    dx, dy, dz = d
    nhx = -hx
    nhy = -hy
    dzaz = dz * az
    dzdz = dz * dz
    zx = _f(abs(dx) <= _FLAT)
    zy = _f(abs(dy) <= _FLAT)
    idx = (1.0 - zx) / (dx + zx)
    idy = (1.0 - zy) / (dy + zy)
    wxl = nhx - ax
    wxh = hx - ax
    wyl = nhy - ay
    wyh = hy - ay
    sxl = wxl * idx
    sxh = wxh * idx
    syl = wyl * idy
    syh = wyh * idy
    below_x = idx * _g(ay, dy, nhy, hy, sxl, dzaz, dzdz) + zx * wxl > 0.0
    above_x = idx * _g(ay, dy, nhy, hy, sxh, dzaz, dzdz) + zx * wxh < 0.0
    below_y = idy * _g(ax, dx, nhx, hx, syl, dzaz, dzdz) + zy * wyl > 0.0
    above_y = idy * _g(ax, dx, nhx, hx, syh, dzaz, dzdz) + zy * wyh < 0.0
    out_x = _f(below_x or above_x)
    out_y = _f(below_y or above_y)
    dxo = dx * out_x
    dyo = dy * out_y
    ex = ax - (hx * _f(above_x) - hx * _f(below_x))
    ey = ay - (hy * _f(above_y) - hy * _f(below_y))
    beta = dzaz + dxo * ex + dyo * ey
    alpha = dzdz + dxo * dx + dyo * dy
    s = -beta / _max(alpha, _TINY)
    free_x = _f(zx != 0.0 or out_x != 0.0)
    free_y = _f(zy != 0.0 or out_y != 0.0)
    lo = _max(_min(sxl, sxh) - _BIG * free_x, _min(syl, syh) - _BIG * free_y)
    hi = _min(_max(sxl, sxh) + _BIG * free_x, _max(syl, syh) + _BIG * free_y)
    s = _clamp01(_clamp(s, lo, hi))
    return _point_rect_local(ax + s * dx, ay + s * dy, az + s * dz, hx, hy)


@_jit
def _segment_rect(a: tuple, b: tuple, c: tuple, rot: tuple, h: tuple) -> float:
    """:func:`planner.ssv.pairs.sqdist_segment_rect` [m^2]."""
    al = _to_local(a, c, rot)
    dl = _dir_to_local(b[0] - a[0], b[1] - a[1], b[2] - a[2], rot)
    return _segment_rect_local(al, dl, h[0], h[1])


@_jit
def _point_rect(p: tuple, c: tuple, rot: tuple, h: tuple) -> float:
    """:func:`planner.ssv.pairs.sqdist_point_rect` [m^2]."""
    x, y, z = _to_local(p, c, rot)
    return _point_rect_local(x, y, z, h[0], h[1])


@_jit
def _edge(va: tuple, vb: tuple, hf: tuple) -> float:
    """Edge ``va -> vb`` (frame coordinates) against the plate ``hf`` [m^2]."""
    return _segment_rect_local(va, (vb[0] - va[0], vb[1] - va[1], vb[2] - va[2]), hf[0], hf[1])


@_jit
def _edges_against(
    best: float, first: bool, c: tuple, rot: tuple, h: tuple, cf: tuple, rotf: tuple, hf: tuple
) -> float:
    """The four edges of one rectangle against the other plate, folded into ``best``.

    :func:`planner.ssv.kernels.rect_vertices_in` and one owner of
    :func:`planner.ssv.kernels.rect_rect`, with :func:`~planner.ssv.kernels.min_d2`
    (``first``: ``best`` is not yet set).
    """
    cx, cy, cz = _to_local(c, cf, rotf)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotf
    u0, u1, u2 = rot[0], rot[3], rot[6]
    v0, v1, v2 = rot[1], rot[4], rot[7]
    hx, hy = h
    ux = (r00 * u0 + r10 * u1 + r20 * u2) * hx
    uy = (r01 * u0 + r11 * u1 + r21 * u2) * hx
    uz = (r02 * u0 + r12 * u1 + r22 * u2) * hx
    vx = (r00 * v0 + r10 * v1 + r20 * v2) * hy
    vy = (r01 * v0 + r11 * v1 + r21 * v2) * hy
    vz = (r02 * v0 + r12 * v1 + r22 * v2) * hy
    px = cx + ux
    py = cy + uy
    pz = cz + uz
    mx = cx - ux
    my = cy - uy
    mz = cz - uz
    w0 = (px + vx, py + vy, pz + vz)
    w1 = (mx + vx, my + vy, mz + vz)
    w2 = (mx - vx, my - vy, mz - vz)
    w3 = (px - vx, py - vy, pz - vz)
    d = _edge(w0, w1, hf)
    best = d if first else _min(best, d)
    best = _min(best, _edge(w1, w2, hf))
    best = _min(best, _edge(w2, w3, hf))
    return _min(best, _edge(w3, w0, hf))


@_jit
def _rect_rect(
    c0: tuple, rot0: tuple, h0: tuple, c1: tuple, rot1: tuple, h1: tuple
) -> float:
    """:func:`planner.ssv.pairs.sqdist_rect_rect` [m^2]."""
    best = _edges_against(0.0, True, c0, rot0, h0, c1, rot1, h1)
    return _edges_against(best, False, c1, rot1, h1, c0, rot0, h0)


# --------------------------------------------------------------------------
# Reading arguments: row i of an (M, k) array; an argument with one row (no
# leading dimensions: one shape against many) is read with row stride 0
# --------------------------------------------------------------------------


@_jit
def _step(x: Any) -> int:
    """Row stride of an argument: 0 for a single row (broadcast), else 1."""
    return 1 if x.shape[0] > 1 else 0


@_jit
def _v2(x: Any, i: int) -> tuple:
    """Row ``i`` of an ``(n, 2)`` argument (half extents)."""
    return (x[i, 0], x[i, 1])


@_jit
def _v3(x: Any, i: int) -> tuple:
    """Row ``i`` of an ``(n, 3)`` argument (a point)."""
    return (x[i, 0], x[i, 1], x[i, 2])


@_jit
def _v9(x: Any, i: int) -> tuple:
    """Row ``i`` of an ``(n, 9)`` argument (a row-major rotation)."""
    return (x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], x[i, 6], x[i, 7], x[i, 8])


# --------------------------------------------------------------------------
# The batch loops, one per function of planner.ssv.batch (same argument order)
# --------------------------------------------------------------------------


def _sphere_sphere_batch(out: Any, c0: Any, r0: Any, c1: Any, r1: Any) -> None:
    """Loop of :func:`~planner.ssv.batch.sphere_sphere_batch`; ``out`` ``(M,)`` first."""
    s0, s1, s2, s3 = _step(c0), _step(r0), _step(c1), _step(r1)
    for i in range(out.shape[0]):
        d2 = _point_point(_v3(c0, i * s0), _v3(c1, i * s2))
        out[i] = math.sqrt(d2) - r0[i * s1, 0] - r1[i * s3, 0]


def _capsule_sphere_batch(out: Any, a: Any, b: Any, r: Any, c: Any, rc: Any) -> None:
    """Loop of :func:`~planner.ssv.batch.capsule_sphere_batch`; ``out`` ``(M,)`` first."""
    s0, s1, s2, s3, s4 = _step(a), _step(b), _step(r), _step(c), _step(rc)
    for i in range(out.shape[0]):
        d2 = _point_segment(_v3(c, i * s3), _v3(a, i * s0), _v3(b, i * s1))
        out[i] = math.sqrt(d2) - r[i * s2, 0] - rc[i * s4, 0]


def _capsule_capsule_batch(
    out: Any, a0: Any, b0: Any, r0: Any, a1: Any, b1: Any, r1: Any
) -> None:
    """Loop of :func:`~planner.ssv.batch.capsule_capsule_batch`; ``out`` ``(M,)`` first."""
    s0, s1, s2 = _step(a0), _step(b0), _step(r0)
    s3, s4, s5 = _step(a1), _step(b1), _step(r1)
    for i in range(out.shape[0]):
        d2 = _segment_segment(_v3(a0, i * s0), _v3(b0, i * s1), _v3(a1, i * s3),
                              _v3(b1, i * s4))
        out[i] = math.sqrt(d2) - r0[i * s2, 0] - r1[i * s5, 0]


def _capsule_rectangle_batch(
    out: Any, a: Any, b: Any, r: Any, center: Any, rotation: Any, half: Any, rr: Any
) -> None:
    """Loop of :func:`~planner.ssv.batch.capsule_rectangle_batch`; ``out`` ``(M,)`` first."""
    s0, s1, s2, s3 = _step(a), _step(b), _step(r), _step(center)
    s4, s5, s6 = _step(rotation), _step(half), _step(rr)
    for i in range(out.shape[0]):
        d2 = _segment_rect(_v3(a, i * s0), _v3(b, i * s1), _v3(center, i * s3),
                           _v9(rotation, i * s4), _v2(half, i * s5))
        out[i] = math.sqrt(d2) - r[i * s2, 0] - rr[i * s6, 0]


def _sphere_rectangle_batch(
    out: Any, c: Any, r: Any, center: Any, rotation: Any, half: Any, rr: Any
) -> None:
    """Loop of :func:`~planner.ssv.batch.sphere_rectangle_batch`; ``out`` ``(M,)`` first."""
    s0, s1, s2 = _step(c), _step(r), _step(center)
    s3, s4, s5 = _step(rotation), _step(half), _step(rr)
    for i in range(out.shape[0]):
        d2 = _point_rect(_v3(c, i * s0), _v3(center, i * s2), _v9(rotation, i * s3),
                         _v2(half, i * s4))
        out[i] = math.sqrt(d2) - r[i * s1, 0] - rr[i * s5, 0]


def _rectangle_rectangle_batch(
    out: Any, c0: Any, rot0: Any, h0: Any, r0: Any, c1: Any, rot1: Any, h1: Any, r1: Any
) -> None:
    """Loop of :func:`~planner.ssv.batch.rectangle_rectangle_batch`; ``out`` ``(M,)`` first."""
    s0, s1, s2, s3 = _step(c0), _step(rot0), _step(h0), _step(r0)
    s4, s5, s6, s7 = _step(c1), _step(rot1), _step(h1), _step(r1)
    for i in range(out.shape[0]):
        d2 = _rect_rect(_v3(c0, i * s0), _v9(rot0, i * s1), _v2(h0, i * s2),
                        _v3(c1, i * s4), _v9(rot1, i * s5), _v2(h1, i * s6))
        out[i] = math.sqrt(d2) - r0[i * s3, 0] - r1[i * s7, 0]


def _point_segment_sqdist(out: Any, p: Any, a: Any, b: Any) -> None:
    """Loop of :func:`~planner.ssv.batch.point_segment_sqdist`; ``out`` ``(M,)`` first."""
    s0, s1, s2 = _step(p), _step(a), _step(b)
    for i in range(out.shape[0]):
        out[i] = _point_segment(_v3(p, i * s0), _v3(a, i * s1), _v3(b, i * s2))


def _segment_segment_sqdist(out: Any, p0: Any, p1: Any, q0: Any, q1: Any) -> None:
    """Loop of :func:`~planner.ssv.batch.segment_segment_sqdist`; ``out`` ``(M,)`` first."""
    s0, s1, s2, s3 = _step(p0), _step(p1), _step(q0), _step(q1)
    for i in range(out.shape[0]):
        out[i] = _segment_segment(_v3(p0, i * s0), _v3(p1, i * s1), _v3(q0, i * s2),
                                  _v3(q1, i * s3))


def _point_rectangle_sqdist(out: Any, p: Any, center: Any, rotation: Any, half: Any) -> None:
    """Loop of :func:`~planner.ssv.batch.point_rectangle_sqdist`; ``out`` ``(M,)`` first."""
    s0, s1, s2, s3 = _step(p), _step(center), _step(rotation), _step(half)
    for i in range(out.shape[0]):
        out[i] = _point_rect(_v3(p, i * s0), _v3(center, i * s1), _v9(rotation, i * s2),
                             _v2(half, i * s3))


def _segment_rectangle_sqdist(
    out: Any, a: Any, b: Any, center: Any, rotation: Any, half: Any
) -> None:
    """Loop of :func:`~planner.ssv.batch.segment_rectangle_sqdist`; ``out`` ``(M,)`` first."""
    s0, s1, s2, s3, s4 = _step(a), _step(b), _step(center), _step(rotation), _step(half)
    for i in range(out.shape[0]):
        out[i] = _segment_rect(_v3(a, i * s0), _v3(b, i * s1), _v3(center, i * s2),
                               _v9(rotation, i * s3), _v2(half, i * s4))


def _rectangle_rectangle_sqdist(
    out: Any, c0: Any, rot0: Any, h0: Any, c1: Any, rot1: Any, h1: Any
) -> None:
    """Loop of :func:`~planner.ssv.batch.rectangle_rectangle_sqdist`; ``out`` ``(M,)`` first."""
    s0, s1, s2 = _step(c0), _step(rot0), _step(h0)
    s3, s4, s5 = _step(c1), _step(rot1), _step(h1)
    for i in range(out.shape[0]):
        out[i] = _rect_rect(_v3(c0, i * s0), _v9(rot0, i * s1), _v2(h0, i * s2),
                            _v3(c1, i * s3), _v9(rot1, i * s4), _v2(h1, i * s5))


#: The compiled batch loop of each function of :mod:`planner.ssv.batch`
#: (plain Python until :func:`compiled_kernel` compiles it).
COMPILED: dict[str, Callable[..., None]] = {
    "sphere_sphere_batch": _sphere_sphere_batch,
    "capsule_sphere_batch": _capsule_sphere_batch,
    "capsule_capsule_batch": _capsule_capsule_batch,
    "capsule_rectangle_batch": _capsule_rectangle_batch,
    "sphere_rectangle_batch": _sphere_rectangle_batch,
    "rectangle_rectangle_batch": _rectangle_rectangle_batch,
    "point_segment_sqdist": _point_segment_sqdist,
    "segment_segment_sqdist": _segment_segment_sqdist,
    "point_rectangle_sqdist": _point_rectangle_sqdist,
    "segment_rectangle_sqdist": _segment_rectangle_sqdist,
    "rectangle_rectangle_sqdist": _rectangle_rectangle_sqdist,
}

# One signature per loop: the output, then read-only float64 (n, k) arrays of
# any layout (C-contiguous, strided views, broadcasts all convert to it).
_OUT = types.Array(types.float64, 1, "C")
_ARG = types.Array(types.float64, 2, "A", readonly=True)
_DISPATCHERS: dict[str, Any] = {}


def _loop(func: Callable[..., None], signature: Any) -> Any:
    """The compiled loop ``func`` of one ``signature``, compiled (or loaded) on first use."""
    disp = _DISPATCHERS.get(func.__name__)
    if disp is None:
        disp = _DISPATCHERS[func.__name__] = numba.njit(signature, cache=True, nogil=True,
                                                        error_model="numpy")(func)
    return disp


def compiled_kernel(name: str) -> Any:
    """The compiled batch loop of a batch function, compiled on first use.

    The first call per process compiles the loop or, usually, loads it from
    numba's on-disk cache (see the module docstring).

    Args:
        name: Name of a function of :mod:`planner.ssv.batch`, a key of
            :data:`COMPILED`.

    Returns:
        A numba dispatcher ``f(out, *args)`` that writes ``out`` ``(M,)``
        from the ``(1 or M, n_components)`` argument arrays.

    Raises:
        KeyError: If ``name`` is not a key of :data:`COMPILED`.
    """
    disp = _DISPATCHERS.get(name)
    if disp is None:
        func = COMPILED[name]
        nargs = func.__code__.co_argcount - 1
        disp = numba.njit(types.void(_OUT, *([_ARG] * nargs)), cache=True,
                          error_model="numpy")(func)
        _DISPATCHERS[name] = disp
    return disp


def run(
    name: str,
    args: Sequence[Any],
    values: Sequence[ArrayLike],
    prepare: Callable[[str, Sequence[Any], Sequence[ArrayLike]], tuple[tuple[int, ...], list[Any]]],
) -> FloatArray:
    """Evaluate a batch function with its compiled loop.

    The usual calls (every batched argument with the same leading shape, the
    others without leading dimensions) need no broadcasting: each argument is
    reshaped to ``(M or 1, n_components)`` and read with row stride 1 or 0,
    at ~1 us per argument instead of the ~5 us of ``np.broadcast_to``. Others
    (and wrong shapes, for the error) go through ``prepare``.

    Args:
        name: Batch function name (a key of :data:`COMPILED`).
        args: The function's arguments (``planner.ssv.batch._Arg``: ``trail``,
            the trailing shape, and ``ncomp``, its number of components).
        values: The value of each argument.
        prepare: :func:`planner.ssv.batch._prepare`.

    Returns:
        Distances [m] or squared distances [m^2], of the broadcast leading shape.
    """
    arrays = []
    lead: tuple[int, ...] = ()
    for arg, value in zip(args, values):
        arr = np.asarray(value, dtype=np.float64)
        k = len(arg.trail)
        cut = arr.ndim - k
        if cut < 0 or arr.shape[cut:] != arg.trail:
            return run_prepared(name, *prepare(name, args, values))
        if cut:
            if not lead:
                lead = arr.shape[:cut]
            elif arr.shape[:cut] != lead:
                return run_prepared(name, *prepare(name, args, values))
        arrays.append(arr.reshape(-1, arg.ncomp))
    m = math.prod(lead)
    out = np.empty(m, dtype=np.float64)
    if m:
        compiled_kernel(name)(out, *arrays)
    return out.reshape(lead)


def run_prepared(name: str, lead: tuple[int, ...], comps: list[Any]) -> FloatArray:
    """Evaluate a batch function with its compiled loop on prepared arguments.

    Args:
        name: Batch function name (a key of :data:`COMPILED`).
        lead: Leading (broadcast) shape of the result.
        comps: Arguments as :func:`planner.ssv.batch._prepare` returns them:
            ``(M, n_components)`` arrays, or floats (tuples of floats) for an
            argument without leading dimensions.

    Returns:
        Array of shape ``lead`` (distances [m] or squared distances [m^2]).
    """
    m = math.prod(lead)
    out = np.empty(m, dtype=np.float64)
    if m:
        arrays = [c if isinstance(c, np.ndarray) else np.array(c, dtype=np.float64, ndmin=2)
                  for c in comps]
        compiled_kernel(name)(out, *arrays)
    return out.reshape(lead)


# --------------------------------------------------------------------------
# Capsule pairs of two arms, gathered in the loop
# --------------------------------------------------------------------------


def _capsule_pairs(out: Any, seg_a: Any, radii_a: Any, seg_b: Any, radii_b: Any,
                   pairs: Any) -> None:
    """The loop of :func:`capsule_pair_distances` (``out`` ``(N, P)``)."""
    for n in range(out.shape[0]):
        for p in range(out.shape[1]):
            i = pairs[p, 0]
            k = pairs[p, 1]
            d2 = _segment_segment(
                (seg_a[n, i, 0, 0], seg_a[n, i, 0, 1], seg_a[n, i, 0, 2]),
                (seg_a[n, i, 1, 0], seg_a[n, i, 1, 1], seg_a[n, i, 1, 2]),
                (seg_b[n, k, 0, 0], seg_b[n, k, 0, 1], seg_b[n, k, 0, 2]),
                (seg_b[n, k, 1, 0], seg_b[n, k, 1, 1], seg_b[n, k, 1, 2]),
            )
            out[n, p] = math.sqrt(d2) - radii_a[i] - radii_b[k]


_PAIRS_SIG = types.void(
    types.Array(types.float64, 2, "C"),
    types.Array(types.float64, 4, "A", readonly=True),
    types.Array(types.float64, 1, "A", readonly=True),
    types.Array(types.float64, 4, "A", readonly=True),
    types.Array(types.float64, 1, "A", readonly=True),
    types.Array(types.int64, 2, "A", readonly=True),
)


#: Every capsule pair of two sets of ``(Ka, Kb)`` capsules, row-major (read-only).
_ALL_PAIRS: dict[tuple[int, int], np.ndarray] = {}


def capsule_pair_distances(
    seg_a: ArrayLike,
    radii_a: ArrayLike,
    seg_b: ArrayLike,
    radii_b: ArrayLike,
    pairs: ArrayLike | None = None,
) -> FloatArray:
    """SSV distances of index pairs of capsules of two sets, gathered in the compiled loop.

    The same values as :func:`planner.world.capsule_distances.pair_distances`
    (gather ``seg[..., i]``, then :func:`~planner.ssv.batch.capsule_capsule_batch`),
    bit for bit, without the gathered copies of the end points and radii:
    the loop reads the capsules by index.

    Args:
        seg_a: End points ``(..., Ka, 2, 3)`` [m].
        radii_a: Radii ``(Ka,)`` [m].
        seg_b: End points ``(..., Kb, 2, 3)`` [m], the same leading shape.
        radii_b: Radii ``(Kb,)`` [m].
        pairs: Index pairs ``(P, 2)`` into ``(a, b)`` (negative ones count
            from the end); None for all ``Ka x Kb`` pairs in row-major order.

    Returns:
        Distances ``(..., P)`` [m].

    Raises:
        GeometryError: On wrong shapes or indices out of range.
    """
    from planner.errors import GeometryError

    sa = np.asarray(seg_a, dtype=np.float64)
    sb = np.asarray(seg_b, dtype=np.float64)
    ra = np.asarray(radii_a, dtype=np.float64)
    rb = np.asarray(radii_b, dtype=np.float64)
    if (sa.ndim < 3 or sb.ndim < 3 or sa.shape[-2:] != (2, 3) or sb.shape[-2:] != (2, 3)
            or sa.shape[:-3] != sb.shape[:-3] or ra.shape != sa.shape[-3:-2]
            or rb.shape != sb.shape[-3:-2]):
        raise GeometryError(f"capsule_pair_distances: shapes {sa.shape}, {ra.shape}, "
                            f"{sb.shape}, {rb.shape} do not fit (..., K, 2, 3) and (K,)")
    ka, kb = sa.shape[-3], sb.shape[-3]
    if pairs is None:
        idx = _ALL_PAIRS.get((ka, kb))
        if idx is None:  # (kept: arm-arm checks ask for the same few shapes all the time)
            ii, jj = np.meshgrid(np.arange(ka), np.arange(kb), indexing="ij")
            idx = _ro(np.stack([ii.ravel(), jj.ravel()], axis=1), np.int64)
            if len(_ALL_PAIRS) > 64:
                _ALL_PAIRS.clear()
            _ALL_PAIRS[(ka, kb)] = idx
    else:
        idx = np.asarray(pairs).reshape(-1, 2).astype(np.int64)
        if idx.size and ((idx < -np.array([ka, kb])) | (idx >= np.array([ka, kb]))).any():
            raise GeometryError(f"capsule_pair_distances: pair index out of range "
                                f"({ka} and {kb} capsules)")
        idx = np.where(idx < 0, idx + np.array([ka, kb]), idx)
    lead = sa.shape[:-3]
    out = np.empty((math.prod(lead), len(idx)), dtype=np.float64)
    if out.size:
        disp = _loop(_capsule_pairs, _PAIRS_SIG)
        disp(out, sa.reshape((-1,) + sa.shape[-3:]), ra, sb.reshape((-1,) + sb.shape[-3:]), rb,
             idx)
    return out.reshape(lead + (len(idx),))


# --------------------------------------------------------------------------
# The capsules of one arm placed by its kinematic chain, against obstacles
# and each other, in one loop
# --------------------------------------------------------------------------


@_jit
def _place_chain(cos: Any, sin: Any, parents: Any, aligned: Any, place_r: Any, place_p: Any,
                 base_r: Any, base_p: Any, cap_joint: Any, cap_a: Any, cap_b: Any, rot: Any,
                 pos: Any, seg: Any) -> None:
    """One configuration's capsule end points into ``seg`` ``(K, 2, 3)`` [m].

    ``cos`` and ``sin`` ``(nj,)``: each joint's; ``rot``, ``pos``: scratch.
    (:mod:`robots.compiled_ik` has its own copy of the joint-pose loops: numba's
    cache does not notice a change in a function of another file.)
    """
    nj = parents.shape[0]
    nk = cap_joint.shape[0]
    for i in range(3):
        pos[0, i] = base_p[i]
        for k in range(3):
            rot[0, i, k] = base_r[i, k]
    for j in range(1, nj):
        par = parents[j]
        # Chain.joint_poses: _matvec(r_par, place_p[j]), _matmat(r_par, place_r[j])
        for i in range(3):
            acc = 0.0
            for k in range(3):
                v = place_p[j, k]
                if v != 0.0:
                    acc = acc + rot[par, i, k] * v
            pos[j, i] = pos[par, i] + acc
        for i in range(3):
            for k in range(3):
                acc = 0.0
                for m in range(3):
                    c = place_r[j, m, k]
                    if c == 1.0:
                        acc = acc + rot[par, i, m]
                    elif c == -1.0:
                        acc = acc - rot[par, i, m]
                    elif c != 0.0:
                        acc = acc + rot[par, i, m] * c
                rot[j, i, k] = acc
        a = aligned[j]
        u = (a + 1) % 3
        w = (a + 2) % 3
        c = cos[j]
        s = sin[j]
        for i in range(3):
            cu = rot[j, i, u]
            cv = rot[j, i, w]
            rot[j, i, u] = c * cu + s * cv
            rot[j, i, w] = c * cv - s * cu
    # Robot.capsules_in_world
    for k in range(nk):
        j = cap_joint[k]
        for i in range(3):
            acc = pos[j, i]
            for m in range(3):
                e = cap_a[k, m]
                if e != 0.0:
                    acc = acc + rot[j, i, m] * e
            seg[k, 0, i] = acc
            acc = pos[j, i]
            for m in range(3):
                e = cap_b[k, m]
                if e != 0.0:
                    acc = acc + rot[j, i, m] * e
            seg[k, 1, i] = acc


@_jit
def _place_measure(out: Any, skip: Any, cos: Any, sin: Any, parents: Any, aligned: Any,
                   place_r: Any, place_p: Any, base_r: Any, base_p: Any, cap_joint: Any,
                   cap_a: Any, cap_b: Any, radii: Any, spheres: Any, capsules: Any, rects: Any,
                   pairs: Any, rot: Any, pos: Any, seg: Any) -> None:
    """One configuration: obstacle then self-pair distances into ``out`` ``(K + P,)`` [m].

    ``cos`` and ``sin`` ``(nj,)``: each joint's; ``rot``, ``pos``, ``seg``: scratch.
    Channels with ``skip[c]`` are not measured (``out[c]`` is left as it was).
    """
    _place_chain(cos, sin, parents, aligned, place_r, place_p, base_r, base_p, cap_joint,
                 cap_a, cap_b, rot, pos, seg)
    _measure_placed(out, skip, seg, radii, spheres, capsules, rects, pairs)


@_jit
def _measure_placed(out: Any, skip: Any, seg: Any, radii: Any, spheres: Any, capsules: Any,
                    rects: Any, pairs: Any) -> None:
    """:func:`_place_measure` for capsules already placed (``seg`` ``(K, 2, 3)``) [m]."""
    nk = seg.shape[0]
    # Obstacles.distances: the nearest obstacle of each capsule
    for k in range(nk):
        if skip[k]:
            continue
        p0 = (seg[k, 0, 0], seg[k, 0, 1], seg[k, 0, 2])
        p1 = (seg[k, 1, 0], seg[k, 1, 1], seg[k, 1, 2])
        best = math.inf
        for o in range(spheres.shape[0]):
            d2 = _point_segment((spheres[o, 0], spheres[o, 1], spheres[o, 2]), p0, p1)
            best = _min(best, math.sqrt(d2) - radii[k] - spheres[o, 3])
        for o in range(capsules.shape[0]):
            d2 = _segment_segment(p0, p1, (capsules[o, 0], capsules[o, 1], capsules[o, 2]),
                                  (capsules[o, 3], capsules[o, 4], capsules[o, 5]))
            best = _min(best, math.sqrt(d2) - radii[k] - capsules[o, 6])
        for o in range(rects.shape[0]):
            d2 = _segment_rect(
                p0, p1, (rects[o, 0], rects[o, 1], rects[o, 2]),
                (rects[o, 3], rects[o, 4], rects[o, 5], rects[o, 6], rects[o, 7],
                 rects[o, 8], rects[o, 9], rects[o, 10], rects[o, 11]),
                (rects[o, 12], rects[o, 13]))
            best = _min(best, math.sqrt(d2) - radii[k] - rects[o, 14])
        out[k] = best
    # the self pairs (planner.world.capsule_distances.pair_distances)
    for p in range(pairs.shape[0]):
        if skip[nk + p]:
            continue
        i = pairs[p, 0]
        k = pairs[p, 1]
        d2 = _segment_segment((seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2]),
                              (seg[i, 1, 0], seg[i, 1, 1], seg[i, 1, 2]),
                              (seg[k, 0, 0], seg[k, 0, 1], seg[k, 0, 2]),
                              (seg[k, 1, 0], seg[k, 1, 1], seg[k, 1, 2]))
        out[nk + p] = math.sqrt(d2) - radii[i] - radii[k]


def _chain_capsules(out: Any, cos: Any, sin: Any, parents: Any, aligned: Any, place_r: Any,
                    place_p: Any, base_r: Any, base_p: Any, cap_joint: Any, cap_a: Any,
                    cap_b: Any, radii: Any, spheres: Any, capsules: Any, rects: Any,
                    pairs: Any, rot: Any, pos: Any, seg: Any) -> None:
    """The loop of :meth:`ChainCapsules.distances`: :func:`_place_measure` per row."""
    skip = np.zeros(out.shape[1], dtype=np.bool_)
    for n in range(out.shape[0]):
        _place_measure(out[n], skip, cos[n], sin[n], parents, aligned, place_r, place_p, base_r,
                       base_p, cap_joint, cap_a, cap_b, radii, spheres, capsules, rects, pairs,
                       rot, pos, seg)


def _chain_segments(seg: Any, cos: Any, sin: Any, parents: Any, aligned: Any, place_r: Any,
                    place_p: Any, base_r: Any, base_p: Any, cap_joint: Any, cap_a: Any,
                    cap_b: Any, rot: Any, pos: Any) -> None:
    """The loop of :meth:`ChainCapsules.place`: :func:`_place_chain` per row."""
    for n in range(seg.shape[0]):
        _place_chain(cos[n], sin[n], parents, aligned, place_r, place_p, base_r, base_p,
                     cap_joint, cap_a, cap_b, rot, pos, seg[n])


@_jit
def _box_gap(seg_a: Any, i: int, seg_b: Any, k: int) -> float:
    """Distance [m] between the bounding boxes of segments ``seg_a[i]`` and ``seg_b[k]``.

    A lower bound of the segments' distance: each segment lies in its box.
    """
    g2 = 0.0
    for t in range(3):
        a0, a1 = seg_a[i, 0, t], seg_a[i, 1, t]
        b0, b1 = seg_b[k, 0, t], seg_b[k, 1, t]
        g = _max(_min(b0, b1) - _max(a0, a1), _min(a0, a1) - _max(b0, b1))
        if g != g:
            return math.nan  # (no bound: the distance is NaN too)
        if g > 0.0:
            g2 += g * g
    return math.sqrt(g2)


@_jit
def _cross_distances(out: Any, skip: Any, seg: Any, radii: Any, seg_b: Any,
                     radii_b: Any) -> None:
    """Every capsule pair of two arms, row-major (``pair_distances`` with all pairs) [m].

    Pairs with ``skip[c]`` are not measured (``out[c]`` is left as it was).
    """
    nb = seg_b.shape[0]
    for i in range(seg.shape[0]):
        p0 = (seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2])
        p1 = (seg[i, 1, 0], seg[i, 1, 1], seg[i, 1, 2])
        for k in range(nb):
            if skip[i * nb + k]:
                continue
            d2 = _segment_segment(p0, p1, (seg_b[k, 0, 0], seg_b[k, 0, 1], seg_b[k, 0, 2]),
                                  (seg_b[k, 1, 0], seg_b[k, 1, 1], seg_b[k, 1, 2]))
            out[i * nb + k] = math.sqrt(d2) - radii[i] - radii_b[k]


def _chain_axis_distances(out: Any, cos: Any, sin: Any, parents: Any, aligned: Any,
                          place_r: Any, place_p: Any, base_r: Any, base_p: Any, cap_joint: Any,
                          cap_a: Any, cap_b: Any, idx_q: Any, moves: Any, rot: Any, pos: Any,
                          seg: Any) -> None:
    """The loop of :meth:`ChainCapsules.axis_distances` (``out`` zeroed, ``(N, nq, K)``)."""
    for n in range(out.shape[0]):
        _place_chain(cos[n], sin[n], parents, aligned, place_r, place_p, base_r, base_p,
                     cap_joint, cap_a, cap_b, rot, pos, seg)
        _axis_row(out[n], idx_q, aligned, moves, rot, pos, seg)


@_jit
def _axis_row(out: Any, idx_q: Any, aligned: Any, moves: Any, rot: Any, pos: Any,
              seg: Any) -> None:
    """One placed configuration's axis distances into ``out`` ``(nq, K)`` (moved entries only).

    ``rot``, ``pos``, ``seg``: the joint poses and capsules :func:`_place_chain` wrote.
    """
    for j in range(1, rot.shape[0]):
        iq = idx_q[j]
        a = aligned[j]
        ux = rot[j, 0, a]
        uy = rot[j, 1, a]
        uz = rot[j, 2, a]
        for k in range(seg.shape[0]):
            if not moves[iq, k]:
                continue
            best = 0.0
            for e in range(2):
                r0 = seg[k, e, 0] - pos[j, 0]
                r1 = seg[k, e, 1] - pos[j, 1]
                r2 = seg[k, e, 2] - pos[j, 2]
                along = r0 * ux + r1 * uy + r2 * uz
                d = math.sqrt(_max((r0 * r0 + r1 * r1 + r2 * r2) - along * along, 0.0))
                best = d if e == 0 else _max(best, d)
            out[iq, k] = best


def _margin_rates(out: Any, q0: Any, q1: Any, rho0: Any, rho1: Any, i0: Any, i1: Any,
                  lever: Any, after: Any, capsule_of: Any, extra: Any, pairs: Any,
                  masks: Any) -> None:
    """The loop of :meth:`ChainCapsules.margin_rates` (``out`` ``(E, B + P)``).

    Motion e runs from row ``i0[e]`` of ``q0`` / ``rho0`` to row ``i1[e]`` of ``q1`` / ``rho1``.
    """
    nq = lever.shape[0]
    adq = np.empty(nq)
    c = np.empty((nq, lever.shape[1]))
    cb = np.empty((nq, capsule_of.shape[0]))
    n_after, later = _later_joints(after)
    terms = _nonzero_terms(later, n_after, lever, masks)
    for e in range(out.shape[0]):
        _rates_row(out[e], q0[i0[e]], q1[i1[e]], rho0[i0[e]], rho1[i1[e]], lever, n_after,
                   later, capsule_of, extra, pairs, masks, adq, c, cb, terms)


@_jit
def _later_joints(after: Any) -> tuple:
    """The joints after each joint, in joint order: counts ``(nq,)`` and indices ``(nq, nq)``."""
    nq = after.shape[0]
    n_after = np.zeros(nq, dtype=np.int64)
    later = np.empty((nq, nq), dtype=np.int64)
    for j in range(nq):
        for jp in range(nq):
            if after[j, jp]:
                later[j, n_after[j]] = jp
                n_after[j] += 1
    return n_after, later


@_jit
def _nonzero_terms(later: Any, n_after: Any, lever: Any, masks: Any) -> tuple:
    """The terms of :func:`_rates_row`'s sums that can be other than +0, in their order.

    ``lever_n[j, k]`` and ``lever_jp[j, k, :]``: the joints after j (``later``, in order)
    whose lever on capsule k is not zero; ``mask_n[s, p]`` and ``mask_j[s, p, :]``: the
    joints (ascending) whose ``masks[s, j, p]`` is not zero. A term left out is a product
    with an exact zero, +0 where the other factor is finite and not negative, and a sum
    of such terms that starts at +0 never is -0: adding it changes no bit.
    """
    nq, nk = lever.shape
    npairs = masks.shape[2]
    lever_n = np.zeros((nq, nk), dtype=np.int64)
    lever_jp = np.empty((nq, nk, max(nq, 1)), dtype=np.int64)
    for j in range(nq):
        for k in range(nk):
            for t in range(n_after[j]):
                jp = later[j, t]
                if lever[jp, k] != 0.0:
                    lever_jp[j, k, lever_n[j, k]] = jp
                    lever_n[j, k] += 1
    mask_n = np.zeros((2, npairs), dtype=np.int64)
    mask_j = np.empty((2, npairs, max(nq, 1)), dtype=np.int64)
    for side in range(2):
        for p in range(npairs):
            for j in range(nq):
                if masks[side, j, p] != 0.0:
                    mask_j[side, p, mask_n[side, p]] = j
                    mask_n[side, p] += 1
    return lever_n, lever_jp, mask_n, mask_j


@_jit
def _rates_row(out: Any, q0: Any, q1: Any, rho0: Any, rho1: Any, lever: Any, n_after: Any,
               later: Any, capsule_of: Any, extra: Any, pairs: Any, masks: Any, adq: Any,
               c: Any, cb: Any, terms: tuple) -> None:
    """One motion ``q0 -> q1`` of :func:`_margin_rates` into ``out`` ``(B + P,)`` [m].

    ``rho0``, ``rho1`` ``(nq, K)``: the axis distances at the ends; ``adq``, ``c``, ``cb``:
    scratch; ``terms``: :func:`_nonzero_terms` of the arm's arrays. Where the joint
    motions (and then the capsules' levers) are finite, the sums skip the terms that
    are products with an exact zero (their +0 changes no bit); elsewhere every term is
    added, as NumPy does, so that a NaN or an infinity propagates as there.
    """
    nq = lever.shape[0]
    nk = lever.shape[1]
    nb = capsule_of.shape[0]
    npairs = pairs.shape[0]
    lever_n, lever_jp, mask_n, mask_j = terms
    finite = True
    for j in range(nq):
        adq[j] = abs(q1[j] - q0[j])
        finite = finite and adq[j] < math.inf
    # MotionBounds.motion_levers (revolute joints)
    for j in range(nq):
        for k in range(nk):
            x = 0.0
            if finite:
                for t in range(lever_n[j, k]):
                    jp = lever_jp[j, k, t]
                    x = x + adq[jp] * lever[jp, k]
            else:
                for t in range(n_after[j]):
                    jp = later[j, t]
                    x = x + adq[jp] * lever[jp, k]
            c[j, k] = adq[j] * _min(0.5 * (rho0[j, k] + rho1[j, k]) + 0.5 * x, lever[j, k])
    # margin_rates: the bodies' sums over the joints (ArmBodies.joint_levers: each
    # body its capsule's), then the self pairs' (self_pair_levers: plus the refined
    # parts' |dq| r)
    for b in range(nb):
        acc = c[0, capsule_of[b]]
        for j in range(1, nq):
            acc = acc + c[j, capsule_of[b]]
        out[b] = acc
    if npairs == 0:  # (the bodies' rates alone: body_rates)
        return
    for j in range(nq):
        for b in range(nb):
            v = c[j, capsule_of[b]] + adq[j] * extra[j, b]
            cb[j, b] = v
            finite = finite and abs(v) < math.inf
    for p in range(npairs):
        pa = 0.0
        pb = 0.0
        if finite:
            for t in range(mask_n[0, p]):
                j = mask_j[0, p, t]
                pa = pa + cb[j, pairs[p, 0]] * masks[0, j, p]
            for t in range(mask_n[1, p]):
                j = mask_j[1, p, t]
                pb = pb + cb[j, pairs[p, 1]] * masks[1, j, p]
        else:
            for j in range(nq):
                pa = pa + cb[j, pairs[p, 0]] * masks[0, j, p]
                pb = pb + cb[j, pairs[p, 1]] * masks[1, j, p]
        out[nb + p] = pa + pb


@_jit
def _place_axis(q: Any, idx_q: Any, parents: Any, aligned: Any, place_r: Any, place_p: Any,
                base_r: Any, base_p: Any, cap_joint: Any, cap_a: Any, cap_b: Any, moves: Any,
                cos: Any, sin: Any, rot: Any, pos: Any, seg: Any, rho: Any) -> None:
    """One configuration ``q``: its capsules into ``seg``, its axis distances into ``rho``.

    As :func:`_chain_trig`, :func:`_chain_segments` and :func:`_chain_axis_distances`
    compute them for a row (``cos``, ``sin`` ``(nj,)``, their entry 0 zero; ``rot``,
    ``pos``: scratch; ``rho`` ``(nq, K)`` zeroed here).
    """
    for j in range(1, idx_q.shape[0]):
        theta = q[idx_q[j]]
        cos[j] = math.cos(theta)
        sin[j] = math.sin(theta)
    _place_chain(cos, sin, parents, aligned, place_r, place_p, base_r, base_p, cap_joint,
                 cap_a, cap_b, rot, pos, seg)
    rho[:, :] = 0.0
    _axis_row(rho, idx_q, aligned, moves, rot, pos, seg)


def _pair_terms(m0: Any, m1: Any, rate: Any, a0: Any, a1: Any, b0: Any, b1: Any,
                clearance: float, idx_a: Any, parents_a: Any, aligned_a: Any, place_r_a: Any,
                place_p_a: Any, base_r_a: Any, base_p_a: Any, joint_a: Any, cap_a_a: Any,
                cap_b_a: Any, radii_a: Any, moves_a: Any, lever_a: Any, after_a: Any,
                capsule_of_a: Any, idx_b: Any, parents_b: Any, aligned_b: Any, place_r_b: Any,
                place_p_b: Any, base_r_b: Any, base_p_b: Any, joint_b: Any, cap_a_b: Any,
                cap_b_b: Any, radii_b: Any, moves_b: Any, lever_b: Any, after_b: Any,
                capsule_of_b: Any) -> None:
    """The loop of :meth:`ChainCapsules.pair_terms`: one motion pair per row.

    Row e: arm a moves ``a0[e] -> a1[e]`` while arm b moves ``b0[e] -> b1[e]``.
    ``m0[e]`` and ``m1[e]`` get every capsule pair's distance minus ``clearance`` at
    the two ends (row-major, a's capsule first), ``rate[e]`` the sum of the two
    arms' body rates, each value as the separate loops compute it.
    """
    nq_a, ka = lever_a.shape[0], joint_a.shape[0]
    nq_b, kb = lever_b.shape[0], joint_b.shape[0]
    nj_a, nj_b = parents_a.shape[0], parents_b.shape[0]
    ba, bb = capsule_of_a.shape[0], capsule_of_b.shape[0]
    cos_a, sin_a = np.zeros(nj_a), np.zeros(nj_a)
    cos_b, sin_b = np.zeros(nj_b), np.zeros(nj_b)
    rot_a, pos_a = np.empty((nj_a, 3, 3)), np.empty((nj_a, 3))
    rot_b, pos_b = np.empty((nj_b, 3, 3)), np.empty((nj_b, 3))
    seg_a0, seg_a1 = np.empty((ka, 2, 3)), np.empty((ka, 2, 3))
    seg_b0, seg_b1 = np.empty((kb, 2, 3)), np.empty((kb, 2, 3))
    rho_a0, rho_a1 = np.zeros((nq_a, ka)), np.zeros((nq_a, ka))
    rho_b0, rho_b1 = np.zeros((nq_b, kb)), np.zeros((nq_b, kb))
    la, lb = np.empty(ba), np.empty(bb)
    adq_a, c_a, cb_a = np.empty(nq_a), np.empty((nq_a, ka)), np.empty((nq_a, ba))
    adq_b, c_b, cb_b = np.empty(nq_b), np.empty((nq_b, kb)), np.empty((nq_b, bb))
    no_pairs = np.zeros((0, 2), dtype=np.int64)
    extra_a, extra_b = np.zeros((nq_a, ba)), np.zeros((nq_b, bb))
    masks_a, masks_b = np.zeros((2, nq_a, 0)), np.zeros((2, nq_b, 0))
    skip = np.zeros(ka * kb, dtype=np.bool_)
    n_after_a, later_a = _later_joints(after_a)
    n_after_b, later_b = _later_joints(after_b)
    terms_a = _nonzero_terms(later_a, n_after_a, lever_a, masks_a)
    terms_b = _nonzero_terms(later_b, n_after_b, lever_b, masks_b)
    for e in range(m0.shape[0]):
        # an end equal (bit for bit) to the previous row's is not computed again: the same
        # inputs give the same values (the rows of a batch share nodes and poses)
        new_a0 = e == 0 or not _same_bits(a0[e], a0[e - 1])
        new_a1 = e == 0 or not _same_bits(a1[e], a1[e - 1])
        new_b0 = e == 0 or not _same_bits(b0[e], b0[e - 1])
        new_b1 = e == 0 or not _same_bits(b1[e], b1[e - 1])
        if new_a0:
            _place_axis(a0[e], idx_a, parents_a, aligned_a, place_r_a, place_p_a, base_r_a,
                        base_p_a, joint_a, cap_a_a, cap_b_a, moves_a, cos_a, sin_a, rot_a,
                        pos_a, seg_a0, rho_a0)
        if new_a1:
            _place_axis(a1[e], idx_a, parents_a, aligned_a, place_r_a, place_p_a, base_r_a,
                        base_p_a, joint_a, cap_a_a, cap_b_a, moves_a, cos_a, sin_a, rot_a,
                        pos_a, seg_a1, rho_a1)
        if new_b0:
            _place_axis(b0[e], idx_b, parents_b, aligned_b, place_r_b, place_p_b, base_r_b,
                        base_p_b, joint_b, cap_a_b, cap_b_b, moves_b, cos_b, sin_b, rot_b,
                        pos_b, seg_b0, rho_b0)
        if new_b1:
            _place_axis(b1[e], idx_b, parents_b, aligned_b, place_r_b, place_p_b, base_r_b,
                        base_p_b, joint_b, cap_a_b, cap_b_b, moves_b, cos_b, sin_b, rot_b,
                        pos_b, seg_b1, rho_b1)
        if new_a0 or new_a1:
            _rates_row(la, a0[e], a1[e], rho_a0, rho_a1, lever_a, n_after_a, later_a,
                       capsule_of_a, extra_a, no_pairs, masks_a, adq_a, c_a, cb_a, terms_a)
        if new_b0 or new_b1:
            _rates_row(lb, b0[e], b1[e], rho_b0, rho_b1, lever_b, n_after_b, later_b,
                       capsule_of_b, extra_b, no_pairs, masks_b, adq_b, c_b, cb_b, terms_b)
        if new_a0 or new_a1 or new_b0 or new_b1:
            for i in range(ba):  # (la[:, :, None] + lb[:, None, :]).reshape(e, -1)
                for k in range(bb):
                    rate[e, i * bb + k] = la[i] + lb[k]
        else:
            rate[e] = rate[e - 1]
        if new_a0 or new_b0:
            _cross_distances(m0[e], skip, seg_a0, radii_a, seg_b0, radii_b)
            for c in range(ka * kb):  # (d - clearance)
                m0[e, c] = m0[e, c] - clearance
        else:
            m0[e] = m0[e - 1]
        if new_a1 or new_b1:
            _cross_distances(m1[e], skip, seg_a1, radii_a, seg_b1, radii_b)
            for c in range(ka * kb):
                m1[e, c] = m1[e, c] - clearance
        else:
            m1[e] = m1[e - 1]


@_jit
def _same_bits(x: Any, y: Any) -> bool:
    """Whether two rows hold the same floats, bit for bit (signed zeros told apart)."""
    for i in range(x.shape[0]):
        u = x[i]
        v = y[i]
        if not (u == v and (u != 0.0 or math.copysign(1.0, u) == math.copysign(1.0, v))):
            return False
    return True


#: Slack [m] of the certificate's settled channels (``_certify_chain``): 1 nm, far
#: above the rounding of distances of metres (1e-15 m) and far below any clearance.
SETTLE_TOL = 1e-9


@_jit
def _row_min(x: Any) -> float:
    """``x.min(initial=inf)`` with NumPy's NaN propagation."""
    best = math.inf
    for v in x:
        best = _min(best, v)
    return best


@_jit
def _grow(x: Any, n: int) -> Any:
    """``x`` with room for at least ``n`` rows (doubled), the first rows kept."""
    if x.shape[0] >= n:
        return x
    shape = (max(n, 2 * x.shape[0]),) + x.shape[1:]
    y = np.empty(shape, dtype=x.dtype)
    y[:x.shape[0]] = x
    return y


def _certify_chain(free: Any, hit: Any, counts: Any, m0: Any, m1: Any, rate: Any, q0: Any,
                   q1: Any, i0: Any, i1: Any, idx_q: Any, clearance: float, max_depth: int,
                   parents: Any, aligned: Any, place_r: Any, place_p: Any, base_r: Any,
                   base_p: Any, cap_joint: Any, cap_a: Any, cap_b: Any, radii: Any, spheres: Any,
                   capsules: Any, rects: Any, pairs: Any, pair: bool, q0b: Any, q1b: Any,
                   idx_qb: Any, parents_b: Any, aligned_b: Any, place_r_b: Any,
                   place_p_b: Any, base_r_b: Any, base_p_b: Any, cap_joint_b: Any,
                   cap_a_b: Any, cap_b_b: Any, radii_b: Any, refine_below: float,
                   needs: Any, settle_scale: float, settle_tol: float,
                   bound_scale: float) -> None:
    """The loop of :meth:`ChainCapsules.certify`: each motion's bisection, level by level.

    The same intervals, samples and decisions as
    :func:`planner.world.motion.certify_motions` (breadth first, so ``hit`` is
    the smallest colliding midpoint of the first level that has one). The
    margins: one arm's obstacle and self-pair distances, or (``pair``) the
    distances of every capsule pair of this arm and a second one (``*_b``,
    moving ``q0b -> q0b + dqb`` over the same parameter), minus ``clearance``.
    A motion with a sample whose self-pair distance is below ``refine_below``
    (an arm whose self pairs are refined on its meshes there) is given up and
    marked in ``needs``: its margins need the mesh refinement, in NumPy.

    Motion e runs from row ``i0[e]`` (of ``q0``, ``m0`` and ``q0b``) to row
    ``i1[e]`` (of ``q1``, ``m1`` and ``q1b``); its rates are row e of ``rate``.

    **Settled channels are not measured.** On an interval of width ``w`` whose
    end margins of channel c are both at least ``w rate_c`` (plus
    ``settle_tol``), c passes every check of every sub-interval whatever its
    value at the midpoint: the certificate's bound ``margin(mid) >= min(ends)
    - rate_c w / 2`` leaves at least ``rate_c w / 2`` there, twice what the
    checks below it ask for. So the midpoint keeps that bound, not the
    distance, for c, and no decision, sample count or first hit changes (the
    tests compare them with NumPy's bisection, which measures everything). The
    tolerance (1 nm, far above the rounding of distances of metres) keeps the
    bound clear of zero and of the checks' thresholds. Self pairs refined on
    the meshes are never settled (their end margins are the meshes', the
    midpoints the capsules'), only bounded (below). ``settle_scale`` is 1; tests lower it to 0 to
    show the comparison catches a rule that skips too much.

    **Bounded capsule pairs are not measured either.** At the midpoint of an
    interval of width ``w``, a capsule pair (a self pair, or one of two arms)
    whose bounding-box bound ``L`` (the distance of its segments' boxes minus
    the radii, minus ``settle_tol``: at most its distance) leaves a margin of
    at least ``w rate_c / 2`` (plus ``settle_tol``) keeps ``L``: every check
    below that midpoint asks for at most ``w rate_c / 4``, which both ``L`` and
    the distance pass, and at the next level such a channel is settled either
    way (or, a refined self pair, measured again), so no decision, sample
    count or first hit changes. A refined self pair is bounded only where ``L``
    is at least ``refine_below`` (its distance too: no refinement is needed).
    ``bound_scale`` is 1 (tests: 0 bounds too much, inf never bounds); the
    channels bounded go to ``counts[1]`` where ``counts`` has two entries.
    """
    ne = free.shape[0]
    nc = m0.shape[1]
    nj = idx_q.shape[0]
    nq = q0.shape[1]
    nk = cap_joint.shape[0]
    rot = np.empty((nj, 3, 3))
    pos = np.empty((nj, 3))
    seg = np.empty((nk, 2, 3))
    cs = np.zeros(nj)
    sn = np.zeros(nj)
    q = np.empty(nq)
    njb = idx_qb.shape[0]
    nkb = cap_joint_b.shape[0]
    rot_b = np.empty((njb, 3, 3))
    pos_b = np.empty((njb, 3))
    seg_b = np.empty((nkb, 2, 3))
    cs_b = np.zeros(njb)
    sn_b = np.zeros(njb)
    qb = np.empty(q0b.shape[1])
    mm = np.empty(nc)
    skip = np.zeros(nc, dtype=np.bool_)
    skip2 = np.zeros(nc, dtype=np.bool_)  # settled or bounded: not measured
    low = np.empty(nc)
    measure_self = refine_below > -math.inf  # refined self pairs: never settled
    lo = np.empty(64)
    hi = np.empty(64)
    a = np.empty((64, nc))
    b = np.empty((64, nc))
    lo2 = np.empty(64)
    hi2 = np.empty(64)
    a2 = np.empty((64, nc))
    b2 = np.empty((64, nc))
    total = 0
    bounded = 0
    for e in range(ne):
        e0 = i0[e]
        e1 = i1[e]
        bad0 = _row_min(m0[e0]) < 0
        bad1 = _row_min(m1[e1]) < 0
        free[e] = not (bad0 or bad1)
        hit[e] = 0.0 if bad0 else (1.0 if bad1 else math.nan)
        if bad0 or bad1:
            continue
        n = 1
        lo[0] = 0.0
        hi[0] = 1.0
        a[0] = m0[e0]
        b[0] = m1[e1]
        depth = 0
        # the second arm at rest (its two ends equal): each sample's pose is q0b + mid * 0,
        # the same bits whatever mid, so it is placed at the first sample and kept
        b_still = pair
        if pair:
            for t in range(q0b.shape[1]):
                if not q1b[e1, t] == q0b[e0, t]:
                    b_still = False
        b_placed = False
        while n:
            # drop the certified intervals
            k = 0
            for i in range(n):
                half = 0.5 * (hi[i] - lo[i])
                ok = True
                for c in range(nc):
                    h = half * rate[e, c]
                    if not (a[i, c] >= h and b[i, c] >= h):
                        ok = False
                        break
                if not ok:
                    lo[k] = lo[i]
                    hi[k] = hi[i]
                    a[k] = a[i]
                    b[k] = b[i]
                    k += 1
            n = k
            if not n:
                break
            if depth >= max_depth:
                free[e] = False
                break
            depth += 1
            lo2 = _grow(lo2, 2 * n)
            hi2 = _grow(hi2, 2 * n)
            a2 = _grow(a2, 2 * n)
            b2 = _grow(b2, 2 * n)
            k = 0
            for i in range(n):
                mid = 0.5 * (lo[i] + hi[i])
                width = hi[i] - lo[i]
                half = 0.5 * width
                for c in range(nc):
                    r = rate[e, c]
                    m = _min(a[i, c], b[i, c])
                    # (NaN, infinite and negative rates are never settled)
                    sk = 0.0 <= r < math.inf and m >= settle_scale * width * r + settle_tol
                    if sk and measure_self and not pair and c >= nk:
                        sk = False
                    skip[c] = sk
                    if sk:
                        low[c] = m - half * r
                for t in range(nq):
                    q[t] = q0[e0, t] + mid * (q1[e1, t] - q0[e0, t])
                for j in range(1, nj):
                    cs[j] = math.cos(q[idx_q[j]])
                    sn[j] = math.sin(q[idx_q[j]])
                if pair:
                    if not (b_still and b_placed):  # (at rest: every sample's pose is the same)
                        for t in range(qb.shape[0]):
                            qb[t] = q0b[e0, t] + mid * (q1b[e1, t] - q0b[e0, t])
                        for j in range(1, njb):
                            cs_b[j] = math.cos(qb[idx_qb[j]])
                            sn_b[j] = math.sin(qb[idx_qb[j]])
                        _place_chain(cs_b, sn_b, parents_b, aligned_b, place_r_b, place_p_b,
                                     base_r_b, base_p_b, cap_joint_b, cap_a_b, cap_b_b, rot_b,
                                     pos_b, seg_b)
                        b_placed = True
                    _place_chain(cs, sn, parents, aligned, place_r, place_p, base_r, base_p,
                                 cap_joint, cap_a, cap_b, rot, pos, seg)
                    nbk = seg_b.shape[0]
                    for c in range(nc):
                        skip2[c] = skip[c]
                        r = rate[e, c]
                        if skip[c] or not 0.0 <= r < math.inf:
                            continue
                        i_a = c // nbk
                        k_b = c - i_a * nbk
                        bound = (_box_gap(seg, i_a, seg_b, k_b) - radii[i_a] - radii_b[k_b]
                                 - settle_tol)
                        if bound - clearance >= bound_scale * half * r + settle_tol:
                            mm[c] = bound
                            skip2[c] = True
                            bounded += 1
                    _cross_distances(mm, skip2, seg, radii, seg_b, radii_b)
                else:
                    _place_chain(cs, sn, parents, aligned, place_r, place_p, base_r, base_p,
                                 cap_joint, cap_a, cap_b, rot, pos, seg)
                    for c in range(nc):
                        skip2[c] = skip[c]
                    for p in range(pairs.shape[0]):
                        c = nk + p
                        r = rate[e, c]
                        if skip[c] or not 0.0 <= r < math.inf:
                            continue
                        i_a = pairs[p, 0]
                        k_b = pairs[p, 1]
                        bound = (_box_gap(seg, i_a, seg, k_b) - radii[i_a] - radii[k_b]
                                 - settle_tol)
                        if (bound >= refine_below
                                and bound - clearance >= bound_scale * half * r + settle_tol):
                            mm[c] = bound
                            skip2[c] = True
                            bounded += 1
                    _measure_placed(mm, skip2, seg, radii, spheres, capsules, rects, pairs)
                    for c in range(nk, nc):
                        if not skip[c] and mm[c] < refine_below:
                            needs[e] = True
                    if needs[e]:
                        break
                for c in range(nc):
                    mm[c] = low[c] if skip[c] else mm[c] - clearance
                total += 1
                if _row_min(mm) < 0:
                    if free[e] or mid < hit[e]:
                        hit[e] = mid
                    free[e] = False
                elif free[e]:
                    lo2[k] = lo[i]
                    hi2[k] = mid
                    a2[k] = a[i]
                    b2[k] = mm
                    lo2[k + 1] = mid
                    hi2[k + 1] = hi[i]
                    a2[k + 1] = mm
                    b2[k + 1] = b[i]
                    k += 2
            if not free[e] or needs[e]:
                break
            lo, lo2 = lo2, lo
            hi, hi2 = hi2, hi
            a, a2 = a2, a
            b, b2 = b2, b
            n = k
    counts[0] = total
    if counts.shape[0] > 1:
        counts[1] = bounded


def _certify_cells(free: Any, ci: Any, cj: Any, qa: Any, qb: Any, m: Any, la: Any, lb: Any,
                   clearance: float, max_depth: int, max_evaluations: int, idx_q: Any,
                   parents: Any, aligned: Any, place_r: Any, place_p: Any, base_r: Any,
                   base_p: Any, cap_joint: Any, cap_a: Any, cap_b: Any, radii: Any,
                   idx_qb: Any, parents_b: Any, aligned_b: Any, place_r_b: Any,
                   place_p_b: Any, base_r_b: Any, base_p_b: Any, cap_joint_b: Any,
                   cap_a_b: Any, cap_b_b: Any, radii_b: Any, settle_scale: float,
                   settle_tol: float) -> None:
    """The loop of :meth:`ChainCapsules.certify_cells`: each cell's rectangles, level by level.

    :meth:`planner.coordination.schedule.PairGeometry.cells` for one cell at a
    time (its cells never share anything): the same rectangles, centres,
    halvings and budget, so the same decisions. A cell stops at its first
    colliding centre or when its budget is spent (then it is not free whatever
    else its level holds, as there): before a level whose centres would take
    it past the budget, which are not measured.

    **Settled channels are not measured**, as in ``_certify_chain``. A
    channel's margin moves by at most ``need = rate_a ds / 2 + rate_b du / 2``
    from a rectangle's centre to any point of it, and the centres of all the
    rectangles halved out of it are within ``need`` of its centre together. So
    a channel whose margin at a centre is at least twice that rectangle's need
    (plus ``settle_tol``) keeps a lower bound at every later centre inside it
    (the margin there less the moves) that passes every check there and is
    positive; the exact margin, larger, does too. The corners bound the first
    centre the same way (a channel at least three needs clear at its nearest
    corner). ``settle_scale`` is 1; tests set it to 0 to show the comparison
    with NumPy catches a rule that skips too much.
    """
    ne = ci.shape[0]
    na = la.shape[1]
    nb = lb.shape[1]
    nc = na * nb
    nj = idx_q.shape[0]
    njb = idx_qb.shape[0]
    nqa = qa.shape[1]
    nqb = qb.shape[1]
    rot = np.empty((nj, 3, 3))
    pos = np.empty((nj, 3))
    seg = np.empty((cap_joint.shape[0], 2, 3))
    cs = np.zeros(nj)
    sn = np.zeros(nj)
    rot_b = np.empty((njb, 3, 3))
    pos_b = np.empty((njb, 3))
    seg_b = np.empty((cap_joint_b.shape[0], 2, 3))
    cs_b = np.zeros(njb)
    sn_b = np.zeros(njb)
    x = np.empty(nqa)
    y = np.empty(nqb)
    mc = np.empty(nc)
    ra = np.empty(nc)
    rb = np.empty(nc)
    # pending rectangles of the cell: lower corner (s0, u0), extent (ds, du), and per
    # channel whether it is settled and, if so, the lower bound it holds at the centre
    s0 = np.empty(64)
    u0 = np.empty(64)
    ds = np.empty(64)
    du = np.empty(64)
    sk = np.zeros((64, nc), dtype=np.bool_)
    low = np.empty((64, nc))
    s0n = np.empty(64)
    u0n = np.empty(64)
    dsn = np.empty(64)
    dun = np.empty(64)
    skn = np.zeros((64, nc), dtype=np.bool_)
    lown = np.empty((64, nc))
    for e in range(ne):
        i = ci[e]
        j = cj[e]
        low_min = math.inf
        ok = True
        for ka in range(na):
            for kb in range(nb):
                c = ka * nb + kb
                ra[c] = la[i, ka] + 0.0  # PairGeometry._rate: a's bound, b's zero
                rb[c] = 0.0 + lb[j, kb]
                corner = _min(_min(_min(m[i, j, c], m[i + 1, j, c]), m[i, j + 1, c]),
                              m[i + 1, j + 1, c])
                low_min = _min(low_min, corner)
                need = 0.5 * (ra[c] + rb[c])
                if not (corner >= need):
                    ok = False
                # the first centre: within `need` of every corner
                settled = (0.0 <= ra[c] < math.inf and 0.0 <= rb[c] < math.inf
                           and corner >= settle_scale * 3.0 * need + settle_tol)
                sk[0, c] = settled
                low[0, c] = corner - need
        if low_min < 0:
            free[e] = False
            continue
        if ok:
            free[e] = True
            continue
        n = 1
        s0[0] = 0.0
        u0[0] = 0.0
        ds[0] = 1.0
        du[0] = 1.0
        evaluations = 0
        dead = False
        unproved = False
        for depth in range(2 * max_depth + 1):
            if n == 0:
                break
            s0n = _grow(s0n, 2 * n)
            u0n = _grow(u0n, 2 * n)
            dsn = _grow(dsn, 2 * n)
            dun = _grow(dun, 2 * n)
            skn = _grow(skn, 2 * n)
            lown = _grow(lown, 2 * n)
            k = 0
            evaluations += n
            if evaluations > max_evaluations:  # the budget is spent whatever this level
                dead = True                    # finds: not free (as at its end), unmeasured
                break
            for r in range(n):
                sc = s0[r] + 0.5 * ds[r]
                uc = u0[r] + 0.5 * du[r]
                for t in range(nqa):
                    x[t] = qa[i, t] + sc * (qa[i + 1, t] - qa[i, t])
                for t in range(nqb):
                    y[t] = qb[j, t] + uc * (qb[j + 1, t] - qb[j, t])
                for t in range(1, nj):
                    cs[t] = math.cos(x[idx_q[t]])
                    sn[t] = math.sin(x[idx_q[t]])
                for t in range(1, njb):
                    cs_b[t] = math.cos(y[idx_qb[t]])
                    sn_b[t] = math.sin(y[idx_qb[t]])
                _place_chain(cs, sn, parents, aligned, place_r, place_p, base_r, base_p,
                             cap_joint, cap_a, cap_b, rot, pos, seg)
                _place_chain(cs_b, sn_b, parents_b, aligned_b, place_r_b, place_p_b, base_r_b,
                             base_p_b, cap_joint_b, cap_a_b, cap_b_b, rot_b, pos_b, seg_b)
                _cross_distances(mc, sk[r], seg, radii, seg_b, radii_b)
                row = math.inf
                proved = True
                half_s = 0.5 * ds[r]
                half_u = 0.5 * du[r]
                worst_a = -math.inf
                worst_b = -math.inf
                first = True
                for c in range(nc):
                    v = low[r, c] if sk[r, c] else mc[c] - clearance
                    mc[c] = v
                    row = _min(row, v)
                    need_a = ra[c] * half_s
                    need_b = rb[c] * half_u
                    if not (v >= need_a + need_b):
                        proved = False
                    if first:
                        worst_a = need_a
                        worst_b = need_b
                        first = False
                    else:
                        worst_a = _max(worst_a, need_a)
                        worst_b = _max(worst_b, need_b)
                if row < 0:
                    dead = True
                    break
                if proved:
                    continue
                if depth == 2 * max_depth:
                    unproved = True
                    continue
                along_s = worst_a >= worst_b
                if along_s:  # halve along s
                    hs = 0.5 * ds[r]
                    s0n[k] = s0[r]
                    u0n[k] = u0[r]
                    s0n[k + 1] = s0[r] + hs
                    u0n[k + 1] = u0[r]
                    dsn[k] = hs
                    dsn[k + 1] = hs
                    dun[k] = du[r]
                    dun[k + 1] = du[r]
                else:
                    hu = 0.5 * du[r]
                    s0n[k] = s0[r]
                    u0n[k] = u0[r]
                    s0n[k + 1] = s0[r]
                    u0n[k + 1] = u0[r] + hu
                    dsn[k] = ds[r]
                    dsn[k + 1] = ds[r]
                    dun[k] = hu
                    dun[k + 1] = hu
                for c in range(nc):  # the children's centres: a quarter extent away
                    need = ra[c] * half_s + rb[c] * half_u
                    settled = sk[r, c] or (
                        0.0 <= ra[c] < math.inf and 0.0 <= rb[c] < math.inf
                        and mc[c] >= settle_scale * 2.0 * need + settle_tol)
                    moved = mc[c] - (ra[c] * 0.5 * half_s if along_s else rb[c] * 0.5 * half_u)
                    skn[k, c] = settled
                    skn[k + 1, c] = settled
                    lown[k, c] = moved
                    lown[k + 1, c] = moved
                k += 2
            if dead or evaluations > max_evaluations or unproved:
                dead = True
                break
            s0, s0n = s0n, s0
            u0, u0n = u0n, u0
            ds, dsn = dsn, ds
            du, dun = dun, du
            sk, skn = skn, sk
            low, lown = lown, low
            n = k
        free[e] = not dead


_F1 = types.Array(types.float64, 1, "C", readonly=True)
_F2 = types.Array(types.float64, 2, "C", readonly=True)
_F3 = types.Array(types.float64, 3, "C", readonly=True)
_I1 = types.Array(types.int64, 1, "C", readonly=True)
_I2 = types.Array(types.int64, 2, "C", readonly=True)
_TRIG_SIG = types.void(types.Array(types.float64, 2, "C"), types.Array(types.float64, 2, "C"),
                       _F2, _I1)


def _chain_trig(cos: Any, sin: Any, q: Any, idx_q: Any) -> None:
    """Row i, joint j >= 1: ``cos[i, j]``, ``sin[i, j]`` of ``q[i, idx_q[j]]`` (C library)."""
    for i in range(q.shape[0]):
        for j in range(1, idx_q.shape[0]):
            theta = q[i, idx_q[j]]
            cos[i, j] = math.cos(theta)
            sin[i, j] = math.sin(theta)


_CHAIN_SIG = types.void(
    types.Array(types.float64, 2, "C"), _F2, _F2, _I1, _I1, _F3, _F2, _F2, _F1,
    _I1, _F2, _F2, _F1, _F2, _F2, _F2, _I2,
    types.Array(types.float64, 3, "C"), types.Array(types.float64, 2, "C"),
    types.Array(types.float64, 3, "C"),
)
_SEGMENTS_SIG = types.void(
    types.Array(types.float64, 4, "C"), _F2, _F2, _I1, _I1, _F3, _F2, _F2, _F1, _I1, _F2, _F2,
    types.Array(types.float64, 3, "C"), types.Array(types.float64, 2, "C"),
)
_AXIS_SIG = types.void(
    types.Array(types.float64, 3, "C"), _F2, _F2, _I1, _I1, _F3, _F2, _F2, _F1, _I1, _F2, _F2,
    _I1, types.Array(types.boolean, 2, "C", readonly=True),
    types.Array(types.float64, 3, "C"), types.Array(types.float64, 2, "C"),
    types.Array(types.float64, 3, "C"),
)
_RATES_SIG = types.void(
    types.Array(types.float64, 2, "C"), _F2, _F2, _F3, _F3, _I1, _I1, _F2,
    types.Array(types.boolean, 2, "C", readonly=True), _I1, _F2, _I2, _F3,
)
_GEO_SIG = (_I1, _I1, _F3, _F2, _F2, _F1, _I1, _F2, _F2, _F1, _F2, _F2, _F2, _I2)
_CERTIFY_SIG = types.void(
    types.Array(types.boolean, 1, "C"), types.Array(types.float64, 1, "C"),
    types.Array(types.int64, 1, "C"), _F2, _F2, _F2, _F2, _F2, _I1, _I1, _I1, types.float64,
    types.int64, *_GEO_SIG, types.boolean, _F2, _F2, _I1, *_GEO_SIG[:10], types.float64,
    types.Array(types.boolean, 1, "C"), types.float64, types.float64, types.float64,
)


_CELLS_SIG = types.void(
    types.Array(types.boolean, 1, "C"), _I1, _I1, _F2, _F2, _F3, _F2, _F2, types.float64,
    types.int64, types.int64, _I1, *_GEO_SIG[:10], _I1, *_GEO_SIG[:10], types.float64,
    types.float64,
)

_BOOL2 = types.Array(types.boolean, 2, "C", readonly=True)
#: One arm's arrays of ``_pair_terms``: idx_q, the chain and capsules (``_GEO_SIG[:10]``),
#: then moves, lever, after, capsule_of.
_ARM_TERMS_SIG = (_I1, *_GEO_SIG[:10], _BOOL2, _F2, _BOOL2, _I1)
_TERMS_SIG = types.void(
    types.Array(types.float64, 2, "C"), types.Array(types.float64, 2, "C"),
    types.Array(types.float64, 2, "C"), _F2, _F2, _F2, _F2, types.float64, *_ARM_TERMS_SIG,
    *_ARM_TERMS_SIG,
)


def _motion_rows(where: str, q0: np.ndarray, q1: np.ndarray, index0: ArrayLike | None,
                 index1: ArrayLike | None) -> tuple[np.ndarray, np.ndarray]:
    """Each motion's start and end rows: ``index0`` / ``index1``, or one motion per row.

    Raises:
        GeometryError: Indices out of range, of different lengths, or only one given;
            or (no indices) ``q0`` and ``q1`` of different lengths.
    """
    from planner.errors import GeometryError

    if index0 is None and index1 is None:
        if len(q0) != len(q1):
            raise GeometryError(f"ChainCapsules.{where}: q0 has {len(q0)} rows, q1 {len(q1)}")
        rows = np.arange(len(q0), dtype=np.int64)
        return rows, rows
    if index0 is None or index1 is None:
        raise GeometryError(f"ChainCapsules.{where}: give both index0 and index1, or neither")
    i0 = np.ascontiguousarray(np.reshape(index0, -1), dtype=np.int64)
    i1 = np.ascontiguousarray(np.reshape(index1, -1), dtype=np.int64)
    if (len(i0) != len(i1)
            or (len(i0) and (i0.min() < 0 or i0.max() >= len(q0) or i1.min() < 0
                             or i1.max() >= len(q1)))):
        raise GeometryError(f"ChainCapsules.{where}: motion rows out of range or of different "
                            "lengths")
    return i0, i1


def _expect(where: str, what: str, arr: np.ndarray, shape: tuple[int, ...]) -> None:
    """Raise :class:`planner.errors.GeometryError` unless ``arr`` has ``shape``.

    The compiled loops do not check their indices: a wrong shape must never reach them.
    """
    if arr.shape != shape:
        from planner.errors import GeometryError

        raise GeometryError(f"ChainCapsules.{where}: {what} has shape {arr.shape}, "
                            f"expected {shape}")


def _ro(x: ArrayLike, dtype: type) -> np.ndarray:
    """A C-contiguous read-only copy (kept by :class:`ChainCapsules`, never written)."""
    arr = np.array(x, dtype=dtype, order="C", copy=True)
    arr.setflags(write=False)
    return arr


class ChainCapsules:
    """An arm's capsules on a chain of coordinate-axis revolute joints, compiled.

    The same values as the NumPy path, bit for bit: :meth:`robots.chain.Chain.joint_poses`
    (its closed form for a joint about a coordinate axis), then
    :meth:`robots.Robot.capsules_in_world`, then :meth:`planner.world.Obstacles.distances`
    and :func:`planner.world.capsule_distances.pair_distances` on the self pairs,
    each operation in the same order; the joints' cosines and sines come from
    the C library's ``cos`` / ``sin`` in a compiled loop (:meth:`_trig`), the
    functions NumPy's float64 ``np.cos`` / ``np.sin``, which ``joint_poses``
    takes, call on this platform (see the module docstring; a test compares them).

    Args:
        parents: Parent of each joint ``(nj,)`` (joint 0: the root).
        idx_q: Configuration index of each joint ``(nj,)``.
        aligned: Axis (0, 1, 2) of each joint ``(nj,)``; every joint but the
            root must have one.
        place_r: Joint placements' rotations ``(nj, 3, 3)``.
        place_p: Joint placements' translations ``(nj, 3)`` [m].
        base_r: Base rotation ``(3, 3)``.
        base_p: Base position ``(3,)`` [m].
        cap_joint: Joint carrying each capsule ``(K,)``.
        cap_a: Capsule end points in their joint's frame ``(K, 3)`` [m].
        cap_b: The other end points ``(K, 3)`` [m].
        radii: Capsule radii ``(K,)`` [m].
        spheres: Sphere obstacles ``(S, 4)``: centre [m], radius [m].
        capsules: Capsule obstacles ``(C, 7)``: end points [m], radius [m].
        rects: Rectangle obstacles ``(R, 15)``: centre [m], row-major rotation,
            half extents [m], radius [m].
        pairs: Self pairs ``(P, 2)`` of capsule indices.
    """

    def __init__(self, parents: ArrayLike, idx_q: ArrayLike, aligned: ArrayLike,
                 place_r: ArrayLike, place_p: ArrayLike, base_r: ArrayLike, base_p: ArrayLike,
                 cap_joint: ArrayLike, cap_a: ArrayLike, cap_b: ArrayLike, radii: ArrayLike,
                 spheres: ArrayLike, capsules: ArrayLike, rects: ArrayLike,
                 pairs: ArrayLike) -> None:
        """Keep read-only copies of the arrays."""
        from planner.errors import GeometryError

        self._idx_q = np.asarray(idx_q, dtype=np.int64)
        self._idx_q_ro = _ro(idx_q, np.int64)
        aligned_arr = _ro(aligned, np.int64)
        if len(aligned_arr) and np.any((aligned_arr[1:] < 0) | (aligned_arr[1:] > 2)):
            raise GeometryError("ChainCapsules: every joint must turn about a coordinate axis")
        self._args = (
            _ro(parents, np.int64), aligned_arr, _ro(place_r, np.float64),
            _ro(place_p, np.float64), _ro(base_r, np.float64), _ro(base_p, np.float64),
            _ro(cap_joint, np.int64), _ro(np.reshape(cap_a, (-1, 3)), np.float64),
            _ro(np.reshape(cap_b, (-1, 3)), np.float64), _ro(radii, np.float64),
            _ro(np.reshape(spheres, (-1, 4)), np.float64),
            _ro(np.reshape(capsules, (-1, 7)), np.float64),
            _ro(np.reshape(rects, (-1, 15)), np.float64),
            _ro(np.reshape(pairs, (-1, 2)), np.int64),
        )
        #: The bisection's rule for settled channels (see ``_certify_chain``): scale of
        #: ``width * rate`` [-] and tolerance [m]. Tests change it, nothing else does.
        self._settle = (1.0, SETTLE_TOL)
        self._bound = 1.0  # (the bounded capsule pairs' scale: see _certify_chain)
        self._rate_kept: dict[tuple, tuple] = {}  # margin_rates' checked arm arrays
        self.n_capsules = len(self._args[9])
        self.n_pairs = len(self._args[13])
        nj = len(self._args[0])
        #: Number of joint coordinates the configurations have.
        self.nq = int(self._idx_q[1:].max()) + 1 if nj > 1 else 0
        k = self.n_capsules
        bad = (len(self._idx_q) != nj or len(self._args[1]) != nj
               or self._args[2].shape != (nj, 3, 3) or self._args[3].shape != (nj, 3)
               or self._args[4].shape != (3, 3) or self._args[5].shape != (3,)
               or len(self._args[6]) != k or len(self._args[7]) != k or len(self._args[8]) != k
               or (nj and np.any((self._args[0][1:] < 0) | (self._args[0][1:] >= nj)))
               or (k and np.any((self._args[6] < 0) | (self._args[6] >= nj)))
               or (self.n_pairs and np.any((self._args[13] < 0) | (self._args[13] >= k))))
        if bad:
            raise GeometryError("ChainCapsules: the chain, capsule and pair arrays do not fit "
                                "together (shapes or indices out of range)")

    def _trig(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each joint's cosine and sine ``(N, nj)`` (column 0, the root's, zero).

        From the C library's ``cos`` / ``sin`` in a compiled loop: the values of
        ``np.cos`` / ``np.sin`` that ``Chain.joint_poses`` takes (see the module
        docstring), without a NumPy call per joint and function.
        """
        q = np.ascontiguousarray(q, dtype=np.float64)
        _expect("placement", "q", q, (q.shape[0], self.nq))
        n, nj = q.shape[0], len(self._idx_q)
        cos = np.zeros((n, nj))
        sin = np.zeros((n, nj))
        if n:
            disp = _loop(_chain_trig, _TRIG_SIG)
            for_row_chunks(n, lambda lo, hi: disp(cos[lo:hi], sin[lo:hi], q[lo:hi],
                                                  self._idx_q_ro))
        return cos, sin

    def place(self, q: np.ndarray) -> np.ndarray:
        """Capsule end points ``(N, K, 2, 3)`` [m] at ``(N, nq)`` configurations.

        :meth:`robots.Robot.capsules_in_world` (with ``Chain.joint_poses``), bit for bit.
        """
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        n, nj = q.shape[0], len(self._idx_q)
        seg = np.empty((n, self.n_capsules, 2, 3))
        if n:
            cos, sin = self._trig(q)
            disp = _loop(_chain_segments, _SEGMENTS_SIG)
            for_row_chunks(n, lambda lo, hi: disp(
                seg[lo:hi], cos[lo:hi], sin[lo:hi], *self._args[:9], np.empty((nj, 3, 3)),
                np.empty((nj, 3))))
        return seg

    def margin_rates(self, q0: np.ndarray, q1: np.ndarray, rho0: np.ndarray,
                     rho1: np.ndarray, lever: np.ndarray, after: np.ndarray,
                     capsule_of: np.ndarray, extra: np.ndarray, pairs: np.ndarray,
                     masks: np.ndarray, index0: np.ndarray | None = None,
                     index1: np.ndarray | None = None) -> np.ndarray:
        """:func:`planner.cspace.motions.margin_rates` compiled (revolute joints), bit for bit.

        Args:
            q0: Start configurations ``(E, nq)`` [rad] (with ``index0``: ``(N0, nq)``,
                the rows the motions start from).
            q1: End configurations ``(E, nq)`` [rad] (with ``index1``: ``(N1, nq)``).
            rho0: Distances from the joint axes at ``q0`` ``(E, nq, K)`` [m] (rows as ``q0``).
            rho1: The same at ``q1`` [m].
            lever: Configuration-free lever arms ``(nq, K)`` [m].
            after: ``after[j, j']``: joint j' lies between joint j and the tip ``(nq, nq)``.
            capsule_of: The capsule enclosing each body ``(B,)``.
            extra: Per joint and body, the refined parts' radius lever ``(nq, B)`` [m],
                added to the self pairs' levers only (the bodies' channels are capsules').
            pairs: Self pairs of bodies ``(P, 2)``.
            masks: Joints acting on each pair's first and second body ``(2, nq, P)``.
            index0: Motion e starts at row ``index0[e]`` of ``q0`` and ``rho0``
                (None: row e); no gathered copies.
            index1: Motion e ends at row ``index1[e]`` of ``q1`` and ``rho1``.

        Returns:
            Displacement bounds ``(E, B + P)`` [m].
        """
        arrays = [np.ascontiguousarray(x, dtype=np.float64) for x in (q0, q1, rho0, rho1)]
        i0, i1 = _motion_rows("margin_rates", arrays[0], arrays[1], index0, index1)
        arrays += self._rate_constants(lever, after, capsule_of, extra, pairs, masks)
        n0, n1, nq, k = arrays[0].shape[0], arrays[1].shape[0], self.nq, self.n_capsules
        for what, arr, shape in (("q0", arrays[0], (n0, nq)), ("q1", arrays[1], (n1, nq)),
                                 ("rho0", arrays[2], (n0, nq, k)),
                                 ("rho1", arrays[3], (n1, nq, k))):
            _expect("margin_rates", what, arr, shape)
        out = np.empty((len(i0), len(arrays[6]) + len(arrays[8])))
        if len(out):
            disp = _loop(_margin_rates, _RATES_SIG)
            for_row_chunks(len(out), lambda lo, hi: disp(
                out[lo:hi], *arrays[:4], i0[lo:hi], i1[lo:hi], *arrays[4:]))
        return out

    def _rate_constants(self, lever: np.ndarray, after: np.ndarray, capsule_of: np.ndarray,
                        extra: np.ndarray, pairs: np.ndarray, masks: np.ndarray) -> list:
        """:meth:`margin_rates`' arm arrays, as the loop takes them, checked.

        They are the same arrays batch after batch: read-only ones that own their
        data (no writable base under them) are checked once and kept, by identity;
        others every time. (An owner can make itself writable again; the arm's
        arrays never do, by convention.)

        Raises:
            GeometryError: A shape that does not fit the arm, or an index out of range.
        """
        given = (lever, after, capsule_of, extra, pairs, masks)
        fixed = all(isinstance(x, np.ndarray) and not x.flags.writeable and x.base is None
                    for x in given)
        key = tuple(map(id, given))
        if fixed:
            hit = self._rate_kept.get(key)
            if hit is not None and all(a is b for a, b in zip(hit[0], given, strict=True)):
                return hit[1]
        arrays = [np.ascontiguousarray(lever, dtype=np.float64),
                  np.ascontiguousarray(after, dtype=bool),
                  np.ascontiguousarray(capsule_of, dtype=np.int64),
                  np.ascontiguousarray(extra, dtype=np.float64),
                  np.ascontiguousarray(np.reshape(pairs, (-1, 2)), dtype=np.int64),
                  np.ascontiguousarray(masks, dtype=np.float64)]
        nq, k = self.nq, self.n_capsules
        nb, npairs = len(arrays[2]), len(arrays[4])
        for what, arr, shape in (("lever", arrays[0], (nq, k)), ("after", arrays[1], (nq, nq)),
                                 ("extra", arrays[3], (nq, nb)),
                                 ("masks", arrays[5], (2, nq, npairs))):
            _expect("margin_rates", what, arr, shape)
        if ((nb and np.any((arrays[2] < 0) | (arrays[2] >= k)))
                or (npairs and np.any((arrays[4] < 0) | (arrays[4] >= nb)))):
            from planner.errors import GeometryError

            raise GeometryError("ChainCapsules.margin_rates: capsule_of or pairs has an "
                                "index out of range")
        if fixed:
            if len(self._rate_kept) > 16:
                self._rate_kept.clear()
            self._rate_kept[key] = (given, arrays)  # (the given arrays kept alive: ids stay)
        return arrays

    def axis_distances(self, q: np.ndarray, moves: np.ndarray) -> np.ndarray:
        """:meth:`planner.world.motion_bound.MotionBounds.axis_distances`, compiled.

        Args:
            q: Configurations ``(N, nq)`` [rad].
            moves: Which joint moves which capsule ``(nq, K)`` (``lever_arms > 0``).

        Returns:
            ``(N, nq, K)`` [m]: for each joint and capsule it moves, the largest
            distance of the capsule's end points from the joint's axis; 0 elsewhere.
        """
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        n, nj = q.shape[0], len(self._idx_q)
        out = np.zeros((n, q.shape[1], self.n_capsules))
        if n:
            cos, sin = self._trig(q)
            disp = _loop(_chain_axis_distances, _AXIS_SIG)
            mv = np.array(moves, dtype=bool, order="C")
            _expect("axis_distances", "moves", mv, (self.nq, self.n_capsules))
            for_row_chunks(n, lambda lo, hi: disp(
                out[lo:hi], cos[lo:hi], sin[lo:hi], *self._args[:9], self._idx_q_ro, mv,
                np.empty((nj, 3, 3)), np.empty((nj, 3)), np.empty((self.n_capsules, 2, 3))))
        return out

    def distances(self, q: np.ndarray) -> np.ndarray:
        """Obstacle then self-pair distances ``(N, K + P)`` [m] at ``(N, nq)`` configurations."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        n, nj = q.shape[0], len(self._idx_q)
        out = np.empty((n, self.n_capsules + self.n_pairs))
        if n:
            cos, sin = self._trig(q)
            disp = _loop(_chain_capsules, _CHAIN_SIG)
            for_row_chunks(n, lambda lo, hi: disp(
                out[lo:hi], cos[lo:hi], sin[lo:hi], *self._args, np.empty((nj, 3, 3)),
                np.empty((nj, 3)), np.empty((self.n_capsules, 2, 3))))
        return out

    def certify(self, q0: np.ndarray, q1: np.ndarray, margin0: np.ndarray, margin1: np.ndarray,
                rate: np.ndarray, clearance: float, max_depth: int,
                refine_below: float = -math.inf, index0: np.ndarray | None = None,
                index1: np.ndarray | None = None, *, stats: dict | None = None) -> tuple:
        """Certify motions ``q0 -> q1``: :func:`planner.world.motion.certify_motions` compiled.

        The same bisection and decisions; the margins at the midpoints are
        :meth:`distances` minus ``clearance``, with the joints' cosines and
        sines from the C library's ``cos`` / ``sin`` (the functions NumPy's
        float64 ``np.cos`` / ``np.sin`` call; the tests check both agree).
        For an arm whose self pairs are refined on its meshes below
        ``refine_below`` [m], a motion that samples a self-pair distance below
        it is left to the caller (``needs``): only there do the refined margins
        differ from the capsules'.

        Args:
            q0: Start configurations ``(E, nq)`` [rad].
            q1: End configurations ``(E, nq)`` [rad].
            margin0: Margins at ``q0`` ``(E, K + P)`` [m].
            margin1: Margins at ``q1`` ``(E, K + P)`` [m].
            rate: Displacement bounds ``(E, K + P)`` [m] (``margin_rates``).
            clearance: Subtracted from the distances [m].
            max_depth: Bisection depth limit.

            refine_below: See above [m]; -inf: nothing is refined.
            index0: Motion e starts at row ``index0[e]`` of ``q0`` and ``margin0``
                (None: row e); no gathered copies.
            index1: Motion e ends at row ``index1[e]`` of ``q1`` and ``margin1``.
            stats: If given, ``stats["bounded"]`` is set to the number of capsule
                pairs the bounding-box bound kept (see ``_certify_chain``).

        Returns:
            ``free`` ``(E,)``, ``hit_s`` ``(E,)``, the number of midpoint samples
            and ``needs`` ``(E,)`` (True: not decided, the refinement is needed;
            ``free`` and ``hit_s`` mean nothing there).
        """
        q0 = np.ascontiguousarray(np.atleast_2d(q0), dtype=np.float64)
        q1 = np.ascontiguousarray(np.atleast_2d(q1), dtype=np.float64)
        _expect("certify", "q0", q0, (q0.shape[0], self.nq))
        _expect("certify", "q1", q1, (q1.shape[0], self.nq))
        i0, i1 = _motion_rows("certify", q0, q1, index0, index1)
        e = len(i0)
        arrays = [np.ascontiguousarray(x, dtype=np.float64)
                  for x in (margin0, margin1, rate, q0, q1)]
        nc = self.n_capsules + self.n_pairs
        for what, arr, rows in (("margin0", arrays[0], len(q0)), ("margin1", arrays[1], len(q1)),
                                ("rate", arrays[2], e)):
            _expect("certify", what, arr, (rows, nc))
        free = np.ones(e, dtype=bool)
        hit = np.full(e, np.nan)
        needs = np.zeros(e, dtype=bool)
        counts: list[int] = []
        if e:
            disp = _loop(_certify_chain, _CERTIFY_SIG)

            def chunk(lo: int, hi: int) -> None:
                samples = np.zeros(2, dtype=np.int64)
                disp(free[lo:hi], hit[lo:hi], samples, arrays[0], arrays[1], arrays[2][lo:hi],
                     arrays[3], arrays[4], i0[lo:hi], i1[lo:hi], self._idx_q_ro,
                     float(clearance), int(max_depth), *self._args, False, arrays[3], arrays[4],
                     self._idx_q_ro, *self._args[:10], float(refine_below), needs[lo:hi],
                     *self._settle, float(self._bound))
                counts.append((int(samples[0]), int(samples[1])))

            for_row_chunks(e, chunk)
        if stats is not None:
            stats["bounded"] = sum(b for _, b in counts)
        return free, hit, sum(n for n, _ in counts), needs

    def certify_cells(self, other: ChainCapsules, qa: np.ndarray, qb: np.ndarray,
                      i: np.ndarray, j: np.ndarray, margins: np.ndarray, levers_a: np.ndarray,
                      levers_b: np.ndarray, clearance: float, max_depth: int,
                      max_evaluations: int) -> np.ndarray:
        """:meth:`planner.coordination.schedule.PairGeometry.cells` compiled (the same decisions).

        Args:
            other: The second arm's kernels (its obstacles are not used).
            qa: This arm's waypoints ``(P, nq)`` [rad].
            qb: The other arm's waypoints ``(Q, nq_b)`` [rad].
            i: This arm's segment of each cell ``(E,)``, in ``0 .. P - 2``.
            j: The other arm's segment ``(E,)``, in ``0 .. Q - 2``.
            margins: The margins at every waypoint pair ``(P, Q, K * K_b)`` [m].
            levers_a: This arm's displacement bounds per segment ``(P - 1, K)`` [m].
            levers_b: The other arm's ``(Q - 1, K_b)`` [m].
            clearance: Subtracted from the distances [m].
            max_depth: Halvings per parameter.
            max_evaluations: Budget of centre evaluations per cell.

        Returns:
            ``free`` ``(E,)``.
        """
        qa = np.ascontiguousarray(qa, dtype=np.float64)
        qb = np.ascontiguousarray(qb, dtype=np.float64)
        p, q = qa.shape[0], qb.shape[0]
        ka, kb = self.n_capsules, other.n_capsules
        _expect("certify_cells", "qa", qa, (p, self.nq))
        _expect("certify_cells", "qb", qb, (q, other.nq))
        arrays = [np.ascontiguousarray(x, dtype=np.float64) for x in (margins, levers_a, levers_b)]
        for what, arr, shape in (("margins", arrays[0], (p, q, ka * kb)),
                                 ("levers_a", arrays[1], (p - 1, ka)),
                                 ("levers_b", arrays[2], (q - 1, kb))):
            _expect("certify_cells", what, arr, shape)
        i = np.ascontiguousarray(np.reshape(i, -1), dtype=np.int64)
        j = np.ascontiguousarray(np.reshape(j, -1), dtype=np.int64)
        if (len(i) != len(j) or (len(i) and (i.min() < 0 or i.max() > p - 2 or j.min() < 0
                                             or j.max() > q - 2))):
            from planner.errors import GeometryError

            raise GeometryError("ChainCapsules.certify_cells: cell indices out of range or of "
                                "different lengths")
        free = np.zeros(len(i), dtype=bool)
        if len(i):
            disp = _loop(_certify_cells, _CELLS_SIG)
            for_row_chunks(len(i), lambda lo, hi: disp(
                free[lo:hi], i[lo:hi], j[lo:hi], qa, qb, *arrays, float(clearance),
                int(max_depth), int(max_evaluations), self._idx_q_ro, *self._args[:10],
                other._idx_q_ro, *other._args[:10], *self._settle), min_rows=16)
        return free

    def pair_terms(self, other: ChainCapsules, a0: np.ndarray, a1: np.ndarray,
                   b0: np.ndarray, b1: np.ndarray, clearance: float, terms: tuple,
                   other_terms: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The inputs of :meth:`certify_pair` for motion pairs, in one compiled loop.

        Row e: this arm moves ``a0[e] -> a1[e]`` while ``other`` moves ``b0[e] -> b1[e]``.
        The values of the separate calls, bit for bit: :meth:`place` and
        :func:`capsule_pair_distances` (every pair, row-major) minus ``clearance`` at
        both ends; each arm's :meth:`axis_distances` at both ends and
        :meth:`margin_rates` with no pairs (the bodies' rates), summed over the
        pairs as ``la[:, :, None] + lb[:, None, :]``. An end equal to the previous
        row's is not computed again (the same inputs, the same values).

        Args:
            other: The second arm's kernels (its obstacles are not used).
            a0: This arm's start configurations ``(E, nq)`` [rad].
            a1: Its end configurations ``(E, nq)`` [rad].
            b0: The other arm's start configurations ``(E, nq_b)`` [rad].
            b1: Its end configurations ``(E, nq_b)`` [rad].
            clearance: Subtracted from the distances [m].
            terms: This arm's motion-bound arrays ``(moves, lever, after, capsule_of)``:
                which joints move which capsule ``(nq, K)`` bool, the lever arms
                ``(nq, K)`` [m], ``after`` ``(nq, nq)`` bool and each body's
                capsule ``(B,)``, with one body per capsule (``B == K``).
            other_terms: The other arm's.

        Returns:
            ``margin0``, ``margin1`` and ``rate``, each ``(E, K * K_b)`` [m].

        Raises:
            GeometryError: Arrays of the wrong shapes, or an index out of range.
        """
        return self.pair_terms_for(other, terms, other_terms)(a0, a1, b0, b1, clearance)

    def pair_arm(self, terms: tuple) -> tuple:
        """This arm's arrays as ``_pair_terms`` takes them (``_ARM_TERMS_SIG``), checked.

        Args:
            terms: The motion-bound arrays ``(moves, lever, after, capsule_of)`` of
                :meth:`pair_terms`.

        Returns:
            idx_q, the chain and capsules, then read-only copies of ``terms``.

        Raises:
            GeometryError: Arrays that do not fit the arm, or an index out of range.
        """
        from planner.errors import GeometryError

        moves, lever, after, capsule_of = (_ro(terms[0], np.bool_), _ro(terms[1], np.float64),
                                           _ro(terms[2], np.bool_), _ro(terms[3], np.int64))
        k, nq = self.n_capsules, self.nq
        if (moves.shape != (nq, k) or lever.shape != (nq, k) or after.shape != (nq, nq)
                or capsule_of.shape != (k,) or (k and (capsule_of.min() < 0
                                                       or capsule_of.max() >= k))):
            raise GeometryError("ChainCapsules.pair_terms: the motion-bound arrays do not "
                                "fit the arm (one body per capsule)")
        return (self._idx_q_ro, *self._args[:10], moves, lever, after, capsule_of)

    def pair_terms_for(self, other: ChainCapsules, terms: tuple,
                       other_terms: tuple) -> Callable[..., tuple]:
        """:meth:`pair_terms` for one arm pair, its arrays checked once.

        Returns:
            ``f(a0, a1, b0, b1, clearance) -> (margin0, margin1, rate)``.
        """
        arms = (*self.pair_arm(terms), *other.pair_arm(other_terms))
        nq_a, nq_b = self.nq, other.nq
        c = self.n_capsules * other.n_capsules
        disp = _loop(_pair_terms, _TERMS_SIG)

        def terms_of(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray,
                     clearance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            arrays = [np.ascontiguousarray(np.atleast_2d(x), dtype=np.float64)
                      for x in (a0, a1, b0, b1)]
            e = arrays[0].shape[0]
            for what, arr, nq in (("a0", arrays[0], nq_a), ("a1", arrays[1], nq_a),
                                  ("b0", arrays[2], nq_b), ("b1", arrays[3], nq_b)):
                _expect("pair_terms", what, arr, (e, nq))
            m0, m1, rate = np.empty((e, c)), np.empty((e, c)), np.empty((e, c))
            if e:
                for_row_chunks(e, lambda lo, hi: disp(
                    m0[lo:hi], m1[lo:hi], rate[lo:hi], *(x[lo:hi] for x in arrays),
                    float(clearance), *arms))
            return m0, m1, rate

        return terms_of

    def certify_pair(self, other: ChainCapsules, a0: np.ndarray, a1: np.ndarray,
                     b0: np.ndarray, b1: np.ndarray, margin0: np.ndarray, margin1: np.ndarray,
                     rate: np.ndarray, clearance: float, max_depth: int, *,
                     stats: dict | None = None) -> np.ndarray:
        """Certify this arm moving ``a0 -> a1`` while ``other`` moves ``b0 -> b1``, compiled.

        :func:`planner.coordination.prioritised.motions_free`'s bisection, its
        margins the distances of every capsule pair of the two arms
        (row-major, this arm's capsule first) minus ``clearance``.

        Args:
            other: The second arm's kernels (its obstacles are not used).
            a0: This arm's start configurations ``(E, nq)`` [rad].
            a1: Its end configurations ``(E, nq)`` [rad].
            b0: The other arm's start configurations ``(E, nq_b)`` [rad].
            b1: Its end configurations ``(E, nq_b)`` [rad].
            margin0: Margins at the starts ``(E, K * K_b)`` [m].
            margin1: Margins at the ends ``(E, K * K_b)`` [m].
            rate: Displacement bounds of the margins ``(E, K * K_b)`` [m].
            clearance: Subtracted from the distances [m].
            max_depth: Bisection depth limit.
            stats: If given, ``stats["bounded"]`` is set to the number of capsule
                pairs the bounding-box bound kept (see ``_certify_chain``).

        Returns:
            ``free`` ``(E,)``.
        """
        a0 = np.ascontiguousarray(np.atleast_2d(a0), dtype=np.float64)
        b0 = np.ascontiguousarray(np.atleast_2d(b0), dtype=np.float64)
        a1 = np.asarray(a1, dtype=np.float64)
        b1 = np.asarray(b1, dtype=np.float64)
        e = a0.shape[0]
        for what, arr, shape in (("a0", a0, (e, self.nq)), ("a1", a1, (e, self.nq)),
                                 ("b0", b0, (e, other.nq)), ("b1", b1, (e, other.nq))):
            _expect("certify_pair", what, arr, shape)
        arrays = [np.ascontiguousarray(x, dtype=np.float64) for x in (
            margin0, margin1, rate, a0, a1, b0, b1)]
        for what, arr in zip(("margin0", "margin1", "rate"), arrays[:3], strict=True):
            _expect("certify_pair", what, arr, (e, self.n_capsules * other.n_capsules))
        free = np.ones(e, dtype=bool)
        if e:
            disp = _loop(_certify_chain, _CERTIFY_SIG)
            rows = np.arange(e, dtype=np.int64)

            def chunk(lo: int, hi: int) -> None:
                part = [x[lo:hi] for x in arrays]
                got = np.zeros(2, dtype=np.int64)
                disp(free[lo:hi], np.full(hi - lo, np.nan), got,
                     *part[:5], rows[:hi - lo], rows[:hi - lo], self._idx_q_ro, float(clearance),
                     int(max_depth), *self._args, True, part[5], part[6], other._idx_q_ro,
                     *other._args[:10], -math.inf, np.zeros(hi - lo, dtype=bool),
                     *self._settle, float(self._bound))
                bounded.append(int(got[1]))

            bounded: list[int] = []
            for_row_chunks(e, chunk)
            if stats is not None:
                stats["bounded"] = sum(bounded)
        elif stats is not None:
            stats["bounded"] = 0
        return free
