"""The compiled (numba) batch kernels against the NumPy reference, and the kernel switch.

Bound: 0 ulp. :mod:`planner.ssv.compiled` evaluates the same IEEE-754
operations in the same order as the NumPy kernels (no fast-math, so no FMA
contraction or reassociation), so every result must be bit for bit the
NumPy one (signed zeros aside: ``-0.0 == 0.0``; NaN where NumPy gives NaN).
Any ulp means the two sources diverged; :func:`max_ulps` reports how far.
``tests/test_ssv.py``'s bitwise batch-versus-scalar tests hold the compiled
kernels (the default) to the scalar ones as well. coal is the independent
oracle for a sample.

Reference results come from the public functions with ``SSVPLAN_KERNELS=numpy``,
compiled ones with ``SSVPLAN_KERNELS=numba``. Without numba the comparisons
skip; the fallback tests run either way.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable

import coal
import numpy as np
import pytest
from coal_oracle import coal_distance, coal_segment
from test_ssv import random_rotations

from planner import ssv
from planner.errors import GeometryError, PlannerError
from planner.ssv import batch
from planner.ssv.cases import generate_pairs
from planner.ssv.pairs import PAIR_TYPES

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed")

EPS = float(np.finfo(np.float64).eps)
#: Largest accepted difference between compiled and NumPy results [ulp]: see the docstring.
MAX_ULPS = 0

FUNCTIONS = (
    "sphere_sphere_batch", "capsule_sphere_batch", "capsule_capsule_batch",
    "capsule_rectangle_batch", "sphere_rectangle_batch", "rectangle_rectangle_batch",
    "point_segment_sqdist", "segment_segment_sqdist", "point_rectangle_sqdist",
    "segment_rectangle_sqdist", "rectangle_rectangle_sqdist",
)


# --------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------


def ordered(x: np.ndarray) -> np.ndarray:
    """float64 -> int64 with the order of the reals (-0.0 and 0.0 both map to 0)."""
    i = np.ascontiguousarray(x, dtype=np.float64).view(np.int64)
    return np.where(i < 0, np.iinfo(np.int64).min - i, i)


def max_ulps(a: np.ndarray, b: np.ndarray) -> int:
    """Largest distance in ulps between two arrays; NaN must be NaN in both."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    assert a.shape == b.shape
    nan = np.isnan(a)
    assert np.array_equal(nan, np.isnan(b)), "NaN in one result only"
    if nan.all():
        return 0
    d = np.abs(ordered(a[~nan]).astype(object) - ordered(b[~nan]).astype(object))
    return int(d.max())


def both(monkeypatch: pytest.MonkeyPatch, fn: Callable, *args: object) -> tuple:
    """``fn(*args)`` with the NumPy reference and with the compiled kernels."""
    monkeypatch.setenv(batch.KERNELS_ENV, "numpy")
    ref = fn(*args)
    monkeypatch.setenv(batch.KERNELS_ENV, "numba")
    got = fn(*args)
    monkeypatch.delenv(batch.KERNELS_ENV)
    return ref, got


def assert_same(ref: np.ndarray, got: np.ndarray) -> None:
    """Compiled equals reference within :data:`MAX_ULPS` (here: bit for bit)."""
    assert isinstance(got, np.ndarray) and got.shape == ref.shape and got.dtype == ref.dtype
    assert max_ulps(ref, got) <= MAX_ULPS


def rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniform random rotations (n, 3, 3)."""
    return random_rotations(rng, n)


def stack(shapes: list) -> list[np.ndarray]:
    """Batch arguments of shapes of one kind."""
    radii = np.array([s.radius for s in shapes])
    s0 = shapes[0]
    if isinstance(s0, ssv.Sphere):
        return [np.array([s.center for s in shapes]), radii]
    if isinstance(s0, ssv.Capsule):
        return [np.array([s.a for s in shapes]), np.array([s.b for s in shapes]), radii]
    return [np.array([s.center for s in shapes]), np.array([s.rotation for s in shapes]),
            np.array([s.half_extents for s in shapes]), radii]


def segments(rng: np.random.Generator, n: int, scale: float = 1.0,
             offset: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segment pairs ``p0, p1, q0, q1`` (n, 3) [m], about a third of them degenerate.

    Generic pairs in a cube of side ``2 scale`` around ``offset``, then, in
    equal shares: zero-length P, both zero-length, exactly parallel and
    antiparallel, collinear overlapping, nearly parallel (1e-14..1e-4 rad),
    touching (Q starts on P), sharing an end point (an arm's chain) and far
    apart (1e8 scale).
    """
    p0 = rng.uniform(-scale, scale, (n, 3)) + offset
    p1 = rng.uniform(-scale, scale, (n, 3)) + offset
    q0 = rng.uniform(-scale, scale, (n, 3)) + offset
    q1 = rng.uniform(-scale, scale, (n, 3)) + offset
    k = n // 12
    parts = [slice(i * k, (i + 1) * k) for i in range(1, 9)]
    p1[parts[0]] = p0[parts[0]]                                    # zero-length P
    p1[parts[1]] = p0[parts[1]]                                    # both zero-length
    q1[parts[1]] = q0[parts[1]]
    d = p1[parts[2]] - p0[parts[2]]                                # parallel, antiparallel
    sign = rng.choice([-1.0, 1.0], (k, 1))
    q1[parts[2]] = q0[parts[2]] + sign * d * rng.uniform(0.1, 2.0, (k, 1))
    d = p1[parts[3]] - p0[parts[3]]                                # collinear, overlapping
    q0[parts[3]] = p0[parts[3]] + d * rng.uniform(-0.5, 0.5, (k, 1))
    q1[parts[3]] = p0[parts[3]] + d * rng.uniform(0.5, 1.5, (k, 1))
    d = p1[parts[4]] - p0[parts[4]]                                # nearly parallel
    tilt = rng.normal(size=(k, 3)) * 10.0 ** rng.uniform(-14, -4, (k, 1))
    q1[parts[4]] = q0[parts[4]] + d + np.linalg.norm(d, axis=1, keepdims=True) * tilt
    q0[parts[5]] = p0[parts[5]] + (p1[parts[5]] - p0[parts[5]]) * rng.uniform(0, 1, (k, 1))
    q0[parts[6]] = p1[parts[6]]                                    # shared end point
    q0[parts[7]] += 1e8 * scale                                    # far apart
    q1[parts[7]] += 1e8 * scale
    return p0, p1, q0, q1


def plates(rng: np.random.Generator, n: int, scale: float = 1.0,
           offset: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rectangles ``center, rotation, half_extents`` [m]; degenerate ones included.

    A sixth each: axis-aligned frames, zero half extents (a point), one zero
    half extent (a segment).
    """
    c = rng.uniform(-scale, scale, (n, 3)) + offset
    rot = rotations(rng, n)
    h = rng.uniform(0.0, scale, (n, 2))
    k = n // 6
    rot[:k] = np.eye(3)
    h[k : 2 * k] = 0.0
    h[2 * k : 3 * k, 0] = 0.0
    return c, rot, h


# --------------------------------------------------------------------------
# Compiled against the NumPy reference
# --------------------------------------------------------------------------


@needs_numba
@pytest.mark.parametrize("pair_type", PAIR_TYPES)
def test_hard_cases_bit_for_bit(monkeypatch: pytest.MonkeyPatch, pair_type: str) -> None:
    """planner.ssv.cases: random pairs, half of them hard (parallel, touching, ...)."""
    cases = generate_pairs(pair_type, 1500, np.random.default_rng(21))
    args = stack([c[1] for c in cases]) + stack([c[2] for c in cases])
    ref, got = both(monkeypatch, batch.SSV_BATCH[pair_type], *args)
    assert_same(ref, got)


@needs_numba
@pytest.mark.parametrize(("scale", "offset"), [(1.0, 0.0), (1e-3, 0.0), (1e3, 0.0),
                                               (0.5, 1e6), (1e-4, -3e7)])
def test_segment_batches_bit_for_bit(monkeypatch: pytest.MonkeyPatch, scale: float,
                                     offset: float) -> None:
    """Segment kernels on degenerate pairs, from millimetres to large coordinates."""
    rng = np.random.default_rng(7)
    p0, p1, q0, q1 = segments(rng, 6000, scale, offset)
    r0, r1 = rng.uniform(0, 0.1 * scale, 6000), rng.uniform(0, 0.1 * scale, 6000)
    ref, got = both(monkeypatch, ssv.segment_segment_sqdist, p0, p1, q0, q1)
    assert_same(ref, got)
    # touching and crossing pairs are 0 in both
    assert np.array_equal(ref == 0.0, got == 0.0)
    assert_same(*both(monkeypatch, ssv.capsule_capsule_batch, p0, p1, r0, q0, q1, r1))
    assert_same(*both(monkeypatch, ssv.point_segment_sqdist, q0, p0, p1))
    assert_same(*both(monkeypatch, ssv.capsule_sphere_batch, p0, p1, r0, q1, r1))
    c, rot, h = plates(rng, 6000, scale, offset)
    assert_same(*both(monkeypatch, ssv.segment_rectangle_sqdist, p0, p1, c, rot, h))
    assert_same(*both(monkeypatch, ssv.capsule_rectangle_batch, p0, p1, r0, c, rot, h, r1))
    assert_same(*both(monkeypatch, ssv.point_rectangle_sqdist, q0, c, rot, h))
    assert_same(*both(monkeypatch, ssv.sphere_rectangle_batch, q0, r0, c, rot, h, r1))
    assert_same(*both(monkeypatch, ssv.sphere_sphere_batch, p0, r0, q0, r1))


@needs_numba
def test_segment_rectangle_special_directions(monkeypatch: pytest.MonkeyPatch) -> None:
    """Segments parallel to the plate, to an edge, normal to it, crossing it, on it."""
    rng = np.random.default_rng(3)
    n = 3000
    c, rot, h = np.zeros(3), np.eye(3), np.array([0.4, 0.2])
    a = rng.uniform(-1, 1, (n, 3))
    d = rng.uniform(-1, 1, (n, 3))
    k = n // 6
    d[:k, 2] = 0.0                      # parallel to the plate
    d[k : 2 * k, 1:] = 0.0              # parallel to the x edges
    d[2 * k : 3 * k, :2] = 0.0          # along the normal
    a[3 * k : 4 * k, 2] = 0.0           # in the plane
    d[3 * k : 4 * k, 2] = 0.0
    d[4 * k : 5 * k] *= 1e-160          # below the kernel's "flat" threshold
    a[5 * k :, 0] = 0.4                 # starting on the edge x = hx
    ref, got = both(monkeypatch, ssv.segment_rectangle_sqdist, a, a + d, c, rot, h)
    assert_same(ref, got)
    # and against rotated plates, one against many
    rr = rotations(rng, 1)[0]
    assert_same(*both(monkeypatch, ssv.segment_rectangle_sqdist, a @ rr.T, (a + d) @ rr.T,
                      c, rr, h))


@needs_numba
def test_rectangle_pairs_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(5)
    c0, rot0, h0 = plates(rng, 3000)
    c1, rot1, h1 = plates(rng, 3000)
    c1[:500] = c0[:500] + rng.normal(size=(500, 3)) * 1e-9      # nearly coincident
    rot1[:250] = rot0[:250]                                      # coplanar
    r0, r1 = rng.uniform(0, 0.05, 3000), rng.uniform(0, 0.05, 3000)
    assert_same(*both(monkeypatch, ssv.rectangle_rectangle_sqdist, c0, rot0, h0, c1, rot1, h1))
    assert_same(*both(monkeypatch, ssv.rectangle_rectangle_batch,
                      c0, rot0, h0, r0, c1, rot1, h1, r1))


@needs_numba
def test_broadcasting_layouts_and_shapes(monkeypatch: pytest.MonkeyPatch) -> None:
    """One against many either way, (N, 1) x (1, M), strided and Fortran inputs, 0-d, empty."""
    rng = np.random.default_rng(8)
    p0, p1, q0, q1 = segments(rng, 240)
    r = rng.uniform(0, 0.05, 240)
    c, rot, h = plates(rng, 240)
    f = ssv.capsule_capsule_batch
    cases = [
        (f, (p0, p1, r, q0[0], q1[0], 0.03)),                          # many against one
        (f, (p0[5], p1[5], 0.02, q0, q1, r)),                          # one against many
        (f, (p0[:, None], p1[:, None], r[:, None], q0[None], q1[None], r[None])),  # (N, M)
        (f, (p0[:, None], p1[:, None], 0.02, q0[None, :7], q1[None, :7], r[None, :7])),
        (f, (p0[:1], p1, r, q0, q1[:1], r[:1])),                       # (1,) against (N,)
        (f, (p0[0], p1[0], 0.01, q0[0], q1[0], 0.02)),                 # 0-d
        (f, (p0[:0], p1[:0], r[:0], q0[:0], q1[:0], r[:0])),            # empty
        (f, (np.asfortranarray(p0), p1[::-1], r[::-1], q0, np.stack([q1, q0], 1)[:, 0], 0.0)),
        (f, (p0.tolist(), p1.astype(np.float32), r.tolist(), q0.astype(int), q1, 0)),
        (ssv.capsule_rectangle_batch, (p0, p1, r, c[3], rot[3], h[3], 0.01)),
        (ssv.capsule_rectangle_batch, (p0[4], p1[4], 0.01, c, rot, h, r)),
        (ssv.capsule_rectangle_batch, (p0, p1, 0.01, c, rot[7], h, r)),  # mixed
        (ssv.capsule_sphere_batch, (p0, p1, r, q0[2], 0.1)),
        (ssv.sphere_rectangle_batch, (q0, r, c[1], rot[1], h[1], 0.0)),
        (ssv.rectangle_rectangle_batch, (c, rot, h, r, c[9], rot[9], h[9], 0.02)),
        (ssv.sphere_sphere_batch, ([0, 0, 0], 1.0, [3, 0, 0], 1.0)),
    ]
    for fn, args in cases:
        ref, got = both(monkeypatch, fn, *args)
        assert_same(ref, got)
    # keywords reach the compiled kernels as well
    ref, got = both(monkeypatch, lambda: f(a0=p0, b0=p1, r0=r, a1=q0, b1=q1, r1=r))
    assert_same(ref, got)


@needs_numba
def test_nan_and_inf_propagate_like_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    """NaN in, NaN out, at the same places; inf coordinates alike."""
    rng = np.random.default_rng(4)
    p0, p1, q0, q1 = segments(rng, 600)
    c, rot, h = plates(rng, 600)
    for arr, bad in ((p0, np.nan), (q1, np.nan), (p1, np.inf), (q0, -np.inf)):
        arr[rng.integers(0, 600, 40), rng.integers(0, 3, 40)] = bad
    h[rng.integers(0, 600, 20), 0] = np.nan
    for fn, args in (
        (ssv.segment_segment_sqdist, (p0, p1, q0, q1)),
        (ssv.point_segment_sqdist, (q0, p0, p1)),
        (ssv.segment_rectangle_sqdist, (p0, p1, c, rot, h)),
        (ssv.point_rectangle_sqdist, (q1, c, rot, h)),
        (ssv.rectangle_rectangle_sqdist, (c, rot, h, c[::-1], rot[::-1], h[::-1])),
    ):
        with np.errstate(invalid="ignore", over="ignore"):
            ref, got = both(monkeypatch, fn, *args)
        assert np.isnan(ref).any()
        assert_same(ref, got)


@needs_numba
def test_scalar_api_agrees_with_compiled_batches(monkeypatch: pytest.MonkeyPatch) -> None:
    """The scalar kernels (Python floats) give the compiled batch values too."""
    monkeypatch.setenv(batch.KERNELS_ENV, "numba")
    for pair_type in PAIR_TYPES:
        cases = generate_pairs(pair_type, 100, np.random.default_rng(2))
        xs, ys = [c[1] for c in cases], [c[2] for c in cases]
        got = batch.SSV_BATCH[pair_type](*(stack(xs) + stack(ys)))
        assert np.array_equal(got, [ssv.distance(x, y) for x, y in zip(xs, ys)])


@needs_numba
def test_constants_are_the_kernels_constants() -> None:
    """compiled.py copies them (its numba cache tracks that file only)."""
    from planner.ssv import compiled, kernels

    for name in ("_TINY", "_PARALLEL", "_FLAT", "_BIG"):
        assert getattr(compiled, name) == getattr(kernels, name), name


@needs_numba
def test_each_kernel_compiles_once_for_every_layout() -> None:
    """One signature per function covers C, strided, broadcast and single-row inputs."""
    from planner.ssv import compiled

    assert set(compiled.COMPILED) == set(FUNCTIONS)
    rng = np.random.default_rng(1)
    a = rng.uniform(-1, 1, (50, 2, 3))
    for args in ((a[:, 0], a[:, 1], a[0, 0], a[0, 1]), (a[:, 0].copy(), a[:, 1], a[:, 0], a[:, 1])):
        ssv.segment_segment_sqdist(*args)
    disp = compiled.compiled_kernel("segment_segment_sqdist")
    assert disp is compiled.compiled_kernel("segment_segment_sqdist")
    assert len(disp.signatures) == 1
    with pytest.raises(KeyError):
        compiled.compiled_kernel("no_such_batch")


@needs_numba
def test_capsule_pair_distances_equal_pair_distances(monkeypatch: pytest.MonkeyPatch) -> None:
    """The fused gather of two arms' capsules against planner.world's gather + batch."""
    from planner.ssv.compiled import capsule_pair_distances
    from planner.world.capsule_distances import pair_distances

    rng = np.random.default_rng(12)
    n, ka, kb = 300, 7, 5
    sa = rng.uniform(-1, 1, (n, ka, 2, 3))
    sb = rng.uniform(-1, 1, (n, kb, 2, 3))
    sa[:, 2, 1] = sa[:, 2, 0]                       # a zero-length capsule
    sb[:, 0] = sa[:, 1]                             # coincident capsules
    sb[:, 1, 1] = sb[:, 1, 0] + (sa[:, 3, 1] - sa[:, 3, 0])  # parallel to one of arm a
    ra, rb = rng.uniform(0, 0.1, ka), rng.uniform(0, 0.1, kb)
    pairs = np.array([[0, 1], [2, 0], [6, 4], [3, 1], [1, 0], [-1, -2]])
    monkeypatch.setenv(batch.KERNELS_ENV, "numpy")
    for p in (pairs, None, pairs[:0]):
        ref = pair_distances(sa, ra, sb, rb, p)
        got = capsule_pair_distances(sa, ra, sb, rb, p)
        assert got.shape == ref.shape
        assert_same(ref, got)
    # an arm against itself, leading dimensions (2, 150), strided input
    sp = np.array([[i, k] for i in range(ka) for k in range(i + 2, ka)])
    ref = pair_distances(sa.reshape(2, 150, ka, 2, 3), ra, sa.reshape(2, 150, ka, 2, 3), ra, sp)
    got = capsule_pair_distances(sa.reshape(2, 150, ka, 2, 3)[:, ::-1][:, ::-1], ra,
                                 sa.reshape(2, 150, ka, 2, 3), ra, sp)
    assert got.shape == (2, 150, len(sp))
    assert_same(ref, got)
    with pytest.raises(GeometryError, match="out of range"):
        capsule_pair_distances(sa, ra, sb, rb, [[0, kb]])
    with pytest.raises(GeometryError, match="do not fit"):
        capsule_pair_distances(sa, ra, sb[:10], rb, pairs)


# --------------------------------------------------------------------------
# coal as an independent oracle
# --------------------------------------------------------------------------


def coal_plate(center: np.ndarray, rotation: np.ndarray, half: np.ndarray, radius: float):
    """A coal rectangle (a flat box with a swept sphere), with its pose."""
    box = coal.Box(2.0 * float(half[0]), 2.0 * float(half[1]), 0.0)
    box.setSweptSphereRadius(float(radius))
    return box, coal.Transform3s(np.asarray(rotation), np.asarray(center))


@needs_numba
def test_compiled_against_coal(monkeypatch: pytest.MonkeyPatch) -> None:
    """Separated random link capsules against capsules, spheres and plates, vs coal.

    coal's GJK (tolerance 1e-10) meets the exact value to ~1e-10 m on these
    metre-sized pairs; 1e-9 m is the project's crossval tolerance.
    """
    monkeypatch.setenv(batch.KERNELS_ENV, "numba")
    rng = np.random.default_rng(17)
    n = 150
    a = rng.uniform(-0.75, 0.75, (n, 3))
    u = rng.normal(size=(n, 3))
    b = a + u / np.linalg.norm(u, axis=1, keepdims=True) * rng.uniform(0.0, 0.6, (n, 1))
    b[:10] = a[:10]                                    # zero-length cores: spheres in coal
    r = rng.uniform(0.01, 0.08, n)
    a1, b1 = rng.uniform(-0.75, 0.75, (n, 3)), rng.uniform(-0.75, 0.75, (n, 3))
    r1 = rng.uniform(0.01, 0.08, n)
    c, rot, h = plates(rng, n, 0.4)
    c += rng.uniform(-0.5, 0.5, (n, 3))
    rr = rng.uniform(0.0, 0.02, n)
    got = {
        "capsule": ssv.capsule_capsule_batch(a, b, r, a1, b1, r1),
        "sphere": ssv.capsule_sphere_batch(a, b, r, a1, r1),
        "plate": ssv.capsule_rectangle_batch(a, b, r, c, rot, h, rr),
    }
    checked = 0
    for i in range(n):
        g0, t0 = coal_segment(a[i], b[i], float(r[i]))
        others = {
            "capsule": coal_segment(a1[i], b1[i], float(r1[i])),
            "sphere": coal_segment(a1[i], a1[i], float(r1[i])),
            "plate": coal_plate(c[i], rot[i], h[i], float(rr[i])),
        }
        for kind, (g1, t1) in others.items():
            ours = float(got[kind][i])
            if ours > 1e-6:
                theirs = coal_distance(g0, t0, g1, t1)
                assert math.isclose(ours, theirs, rel_tol=0.0, abs_tol=1e-9), (kind, i)
                checked += 1
    assert checked > 300


# --------------------------------------------------------------------------
# The switch: SSVPLAN_KERNELS
# --------------------------------------------------------------------------


@needs_numba
def test_switch_selects_the_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    from planner.ssv import compiled

    calls: list[str] = []
    real = compiled.run

    def spy(name: str, *rest: object) -> np.ndarray:
        calls.append(name)
        return real(name, *rest)

    monkeypatch.setattr(compiled, "run", spy)
    args = (np.zeros((4, 3)), np.ones((4, 3)), 0.1, np.full(3, 2.0), 0.2)
    for value, backend in (("", "numba"), ("numba", "numba"), (" NumPy ", "numpy"),
                           ("numpy", "numpy"), (" NUMBA", "numba"), ("auto", "numba"),
                           (" Auto", "numba")):
        monkeypatch.setenv(batch.KERNELS_ENV, value)
        assert batch.kernel_backend() == backend
        calls.clear()
        ssv.capsule_sphere_batch(*args)
        assert calls == (["capsule_sphere_batch"] if backend == "numba" else [])
    monkeypatch.delenv(batch.KERNELS_ENV)
    assert batch.kernel_backend() == "numba"  # the default where numba imports


@needs_numba
def test_numpy_setting_is_the_reference_evaluation(monkeypatch: pytest.MonkeyPatch) -> None:
    """SSVPLAN_KERNELS=numpy runs the reference kernels themselves, chunked as before."""
    monkeypatch.setenv(batch.KERNELS_ENV, "numpy")
    rng = np.random.default_rng(6)
    p0, p1, q0, q1 = segments(rng, 20000)   # more than one chunk of 8192
    r = rng.uniform(0, 0.1, 20000)
    args = batch._prepare("capsule_capsule_batch", _arg_specs("capsule_capsule_batch"),
                          (p0, p1, r, q0, q1, r))
    ref = batch._run_batch(*args, _kernel("capsule_capsule_batch"))
    got = ssv.capsule_capsule_batch(p0, p1, r, q0, q1, r)
    assert np.array_equal(got, ref)


def _closure(fn_name: str, want: Callable[[object], bool]) -> object:
    """A value captured by a batch function (its argument table or its kernel)."""
    fn = getattr(batch, fn_name)
    return next(c.cell_contents for c in fn.__closure__ if want(c.cell_contents))


def _arg_specs(fn_name: str) -> tuple:
    return _closure(fn_name, lambda v: isinstance(v, tuple) and bool(v)
                    and all(isinstance(a, batch._Arg) for a in v))


def _kernel(fn_name: str) -> Callable:
    return _closure(fn_name, lambda v: callable(v) and getattr(v, "__name__", "") == "kernel")


def test_invalid_setting_is_a_planner_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(batch.KERNELS_ENV, "fortran")
    with pytest.raises(PlannerError, match="SSVPLAN_KERNELS must be 'auto', 'numba' or 'numpy'"):
        ssv.sphere_sphere_batch([0, 0, 0], 1.0, [3, 0, 0], 1.0)


def test_without_numba_the_numpy_kernels_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """numba missing (simulated): the default runs NumPy, an explicit ``numba`` is an error."""
    monkeypatch.setattr(batch, "_compiled", False)
    monkeypatch.delenv(batch.KERNELS_ENV, raising=False)
    assert batch.kernel_backend() == "numpy"
    monkeypatch.setenv(batch.KERNELS_ENV, "auto")
    assert batch.kernel_backend() == "numpy"
    monkeypatch.delenv(batch.KERNELS_ENV)
    x, y = ssv.Capsule([0, 0, 0], [1, 1, 1], 0.1), ssv.Capsule([2, 0, 0], [2, 1, 0], 0.1)
    d = ssv.capsule_capsule_batch(np.zeros((3, 3)), np.ones((3, 3)), 0.1, y.a, y.b, 0.1)
    assert np.array_equal(d, [ssv.distance(x, y)] * 3)  # the scalar kernels, bit for bit
    monkeypatch.setenv(batch.KERNELS_ENV, "numba")
    with pytest.raises(PlannerError, match="numba cannot be imported"):
        batch.kernel_backend()


class _Broken:
    """A meta-path finder that fails to import one module the way a broken numba would."""

    def __init__(self, name: str) -> None:
        self.name = name

    def find_spec(self, fullname, path=None, target=None):
        if fullname == self.name:
            raise RuntimeError("cannot cache function: no locator available (simulated)")
        return None


@pytest.mark.parametrize(("package", "module"), [("planner.ssv", "compiled"),
                                                 ("robots", "compiled_ik")])
def test_broken_compiled_kernels_fall_back_to_numpy(monkeypatch: pytest.MonkeyPatch,
                                                    package: str, module: str) -> None:
    """numba present but unusable (no cache location, a broken install): NumPy, with a warning."""
    import importlib
    import sys

    from robots import chain as chain_mod

    name = f"{package}.{module}"
    monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.delattr(importlib.import_module(package), module, raising=False)
    monkeypatch.setattr(sys, "meta_path", [_Broken(name), *sys.meta_path])
    monkeypatch.setattr(batch, "_compiled", None)
    monkeypatch.setattr(chain_mod, "_COMPILED_IK", None)
    monkeypatch.delenv(batch.KERNELS_ENV, raising=False)
    with pytest.warns(RuntimeWarning, match="unavailable"):
        if module == "compiled":
            assert batch.kernel_backend() == "numpy"
        else:
            assert chain_mod._compiled_ik() is None
    if module == "compiled":
        d = ssv.sphere_sphere_batch(np.zeros((2, 3)), 0.5, [3.0, 0, 0], 1.0)
        assert np.array_equal(d, [1.5, 1.5])
