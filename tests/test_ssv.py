"""Tests of planner.ssv (shapes, distances, batch kernels) and planner.ssv.coal_backend."""

from __future__ import annotations

import inspect
import math

import coal
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import ssv
from planner.errors import GeometryError
from planner.ssv import Capsule, Rectangle, Sphere
from planner.ssv.batch import SSV_BATCH
from planner.ssv.cases import generate_pairs
from planner.ssv.coal_backend import (
    CoalPair,
    capsule_frame,
    coal_distance,
    coal_distances,
    distance_request,
    to_coal,
)
from planner.ssv.oracle import exact_distance
from planner.ssv.pairs import PAIR_TYPES

TOL = 1e-9
I3 = np.eye(3)
# Rounding-level tolerances are written as (number of roundings) * EPS * (the
# magnitude they happen at): numpy's OpenBLAS picks its kernels per CPU
# (DYNAMIC_ARCH), so matmul, norm, det and SVD results move by a few ulps
# from machine to machine; a bare 1e-15 is one or two ulps and not portable.
EPS = float(np.finfo(np.float64).eps)  # one ulp of 1.0, 2.2e-16


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def random_shapes(kind: str, rng: np.random.Generator, n: int) -> list:
    """n random shapes of one kind, in a 2 m cube."""
    if kind == "sphere":
        c = rng.uniform(-1, 1, (n, 3))
        r = rng.uniform(0, 0.2, n)
        return [Sphere(c[i], r[i]) for i in range(n)]
    if kind == "capsule":
        a = rng.uniform(-1, 1, (n, 3))
        b = rng.uniform(-1, 1, (n, 3))
        r = rng.uniform(0, 0.1, n)
        return [Capsule(a[i], b[i], r[i]) for i in range(n)]
    c = rng.uniform(-1, 1, (n, 3))
    rot = random_rotations(rng, n)
    h = rng.uniform(0, 0.6, (n, 2))
    r = rng.uniform(0, 0.05, n)
    return [Rectangle(c[i], rot[i], h[i], r[i]) for i in range(n)]


def stack(shapes: list) -> list[np.ndarray]:
    radii = np.array([s.radius for s in shapes])
    s0 = shapes[0]
    if isinstance(s0, Sphere):
        return [np.array([s.center for s in shapes]), radii]
    if isinstance(s0, Capsule):
        return [np.array([s.a for s in shapes]), np.array([s.b for s in shapes]), radii]
    return [
        np.array([s.center for s in shapes]),
        np.array([s.rotation for s in shapes]),
        np.array([s.half_extents for s in shapes]),
        radii,
    ]


BATCH = {
    "sphere-sphere": ssv.sphere_sphere_batch,
    "capsule-sphere": ssv.capsule_sphere_batch,
    "capsule-capsule": ssv.capsule_capsule_batch,
    "capsule-rectangle": ssv.capsule_rectangle_batch,
    "sphere-rectangle": ssv.sphere_rectangle_batch,
    "rectangle-rectangle": ssv.rectangle_rectangle_batch,
}
KINDS = {
    "sphere-sphere": ("sphere", "sphere"),
    "capsule-sphere": ("capsule", "sphere"),
    "capsule-capsule": ("capsule", "capsule"),
    "capsule-rectangle": ("capsule", "rectangle"),
    "sphere-rectangle": ("sphere", "rectangle"),
    "rectangle-rectangle": ("rectangle", "rectangle"),
}


def batch_of(pair_type: str, xs: list, ys: list) -> np.ndarray:
    return BATCH[pair_type](*(stack(xs) + stack(ys)))


# --------------------------------------------------------------------------
# Closed-form cases
# --------------------------------------------------------------------------

PLATE = Rectangle([0, 0, 0], I3, [1.0, 0.5], 0.0)


@pytest.mark.parametrize(
    ("x", "y", "expected"),
    [
        # sphere-sphere
        (Sphere([0, 0, 0], 1.0), Sphere([3, 4, 0], 2.0), 2.0),
        (Sphere([0, 0, 0], 1.0), Sphere([1, 0, 0], 0.5), -0.5),
        (Sphere([1, 2, 3], 0.0), Sphere([1, 2, 3], 0.25), -0.25),
        # capsule-sphere (Fig. 2): interior projection, beyond each end
        (Capsule([0, 0, 0], [2, 0, 0], 0.5), Sphere([1, 2, 0], 0.5), 1.0),
        (Capsule([0, 0, 0], [2, 0, 0], 0.5), Sphere([5, 4, 0], 0.5), 4.0),
        (Capsule([0, 0, 0], [2, 0, 0], 0.5), Sphere([-3, 0, 0], 0.5), 2.0),
        (Capsule([0, 0, 0], [0, 0, 0], 0.5), Sphere([0, 3, 4], 0.5), 4.0),
        (Capsule([0, 0, 0], [2, 0, 0], 0.5), Sphere([1, 0, 0], 0.5), -1.0),
        # capsule-capsule (Fig. 3): skew, parallel, collinear, crossing, end-end
        (Capsule([-1, 0, 0], [1, 0, 0], 0.1), Capsule([0, -1, 2], [0, 1, 2], 0.2), 1.7),
        (Capsule([0, 0, 0], [1, 0, 0], 0.0), Capsule([0.5, 1, 0], [2, 1, 0], 0.0), 1.0),
        (Capsule([0, 0, 0], [1, 0, 0], 0.0), Capsule([3, 0, 0], [4, 0, 0], 0.0), 2.0),
        (Capsule([0, 0, 0], [1, 0, 0], 0.0), Capsule([-2, 0, 0], [-4, 0, 0], 0.0), 2.0),
        (Capsule([0, 0, 0], [1, 0, 0], 0.0), Capsule([2, 1, 0], [3, 5, 0], 0.0), math.sqrt(2)),
        (Capsule([-1, 0, 0], [1, 0, 0], 0.1), Capsule([0, -1, 0], [0, 1, 0], 0.2), -0.3),
        (Capsule([0, 0, 0], [1, 0, 0], 0.0), Capsule([1, 0, 0], [1, 1, 0], 0.0), 0.0),
        (Capsule([0, 0, 0], [0, 0, 0], 0.0), Capsule([3, 4, 0], [3, 4, 0], 0.0), 5.0),
        # capsule-rectangle (Fig. 4): above, crossing, parallel, in plane, corner
        (Capsule([0.2, 0.1, 1], [0.2, 0.1, 2], 0.1), Rectangle([0, 0, 0], I3, [1, 0.5], 0.2), 0.7),
        (Capsule([0.2, 0.1, -1], [0.2, 0.1, 2], 0.1), Rectangle([0, 0, 0], I3, [1, 0.5], 0.2),
         -0.3),
        (Capsule([-5, 0.2, 0.3], [5, 0.2, 0.3], 0.0), PLATE, 0.3),
        (Capsule([2, 0, 0], [3, 0, 0], 0.0), PLATE, 1.0),
        (Capsule([1.5, -3, 0], [1.5, 3, 0], 0.0), PLATE, 0.5),
        (Capsule([2, 1.5, 1], [2, 1.5, 1], 0.0), PLATE, math.sqrt(3)),
        (Capsule([3, 0, -1], [3, 0, 1], 0.0), PLATE, 2.0),
        (Capsule([2, 0, 1], [3, 0, 2], 0.0), PLATE, math.sqrt(2)),
        (Capsule([1.5, 0, -1], [1.5, 0, 1], 0.0), PLATE, 0.5),
        (Capsule([0, 0, 0], [0.1, 0.1, 0], 0.0), PLATE, 0.0),
        # sphere-rectangle
        (Sphere([0.3, -0.2, 2], 0.5), Rectangle([0, 0, 0], I3, [1, 0.5], 0.5), 1.0),
        (Sphere([4, 0, 0], 0.5), PLATE, 2.5),
        (Sphere([4, 4.5, 0], 0.0), PLATE, 5.0),
        (Sphere([0.5, 0.2, 0], 0.1), PLATE, -0.1),
        # rectangle-rectangle: stacked, coplanar, perpendicular, crossing, edge-edge
        (PLATE, Rectangle([0.3, 0.1, 0.5], rot_z(0.7), [0.2, 0.1], 0.0), 0.5),
        (PLATE, Rectangle([3, 0, 0], I3, [1, 0.5], 0.0), 1.0),
        (PLATE, Rectangle([0, 0, 1.5], rot_x(math.pi / 2), [0.3, 0.5], 0.0), 1.0),
        (PLATE, Rectangle([0, 0, 0], rot_x(math.pi / 2), [0.3, 0.5], 0.1), -0.1),
        (PLATE, Rectangle([2, 0, 1], rot_x(math.pi / 2), [0.5, 0.5], 0.0), math.sqrt(0.25 + 0.25)),
        (PLATE, Rectangle([0.2, 0.1, 0], rot_z(0.3), [0.1, 0.1], 0.0), 0.0),
    ],
)
def test_closed_form(x, y, expected) -> None:
    assert np.isclose(ssv.distance(x, y), expected, rtol=0.0, atol=1e-12)
    assert np.isclose(ssv.distance(y, x), expected, rtol=0.0, atol=1e-12)
    w = ssv.distance_and_points(x, y)
    assert np.isclose(w.distance, expected, rtol=0.0, atol=1e-12)
    core = float(np.linalg.norm(w.core_y - w.core_x))
    assert np.isclose(core - x.radius - y.radius, max(expected, -x.radius - y.radius), atol=1e-12)


def test_from_block_maps_paper_block() -> None:
    block = Rectangle.from_block([0, 0, 0], I3, [0.050, 0.025, 0.005])
    # (W - T)/2: the literals W, T and the expected value carry half an ulp
    # each and W - T rounds once (halving is exact): under 2 EPS * W.
    assert np.allclose(block.half_extents, [0.0225, 0.010], rtol=0.0, atol=2 * EPS * 0.050)
    # T/2: halving is exact in binary, so this is the float nearest 0.0025.
    assert block.radius == 0.0025
    # The SSV spans exactly W x D x T along its axes.
    for axis, half in ((0, 0.025), (1, 0.0125), (2, 0.0025)):
        p = np.zeros(3)
        p[axis] = 1.0
        # Four roundings at magnitude 1 (the clamped offset, its square, the
        # root, minus the radius) against one in the expected 1 - half.
        assert ssv.distance(Sphere(p, 0.0), block) == pytest.approx(1.0 - half, abs=4 * EPS)
    with pytest.raises(GeometryError, match="must be <= min"):
        Rectangle.from_block([0, 0, 0], I3, [0.01, 0.02, 0.03])
    with pytest.raises(GeometryError, match=">= 0"):
        Rectangle.from_block([0, 0, 0], I3, [0.05, -0.02, 0.01])


# --------------------------------------------------------------------------
# Properties
# --------------------------------------------------------------------------


@pytest.mark.parametrize("pair_type", PAIR_TYPES)
def test_symmetry_and_rigid_invariance(pair_type: str) -> None:
    rng = np.random.default_rng(7)
    kx, ky = KINDS[pair_type]
    xs = random_shapes(kx, rng, 300)
    ys = random_shapes(ky, rng, 300)
    rots = random_rotations(rng, 300)
    trans = rng.uniform(-3, 3, (300, 3))
    for x, y, rot, t in zip(xs, ys, rots, trans):
        d = ssv.distance(x, y)
        # The two argument orders take different operation sequences, each a
        # few roundings from the exact distance, at magnitudes up to
        # max(2, d) (rectangle corners reach ~1.9 m): 8 EPS times that.
        assert np.isclose(ssv.distance(y, x), d, rtol=0.0, atol=8 * EPS * max(2.0, abs(d)))
        moved = ssv.distance(x.transformed(rot, t), y.transformed(rot, t))
        assert np.isclose(moved, d, rtol=0.0, atol=1e-12)


@given(
    st.lists(st.floats(-2, 2, allow_nan=False), min_size=12, max_size=12),
    st.floats(0, 0.3),
    st.floats(0, 0.3),
)
@settings(max_examples=150, deadline=None)
def test_capsule_capsule_properties(coords, r0, r1) -> None:
    c = np.array(coords).reshape(4, 3)
    x = Capsule(c[0], c[1], r0)
    y = Capsule(c[2], c[3], r1)
    d = ssv.distance(x, y)
    # Exact: d = (core - r0) - r1 with core >= 0, and rounding is monotone,
    # so d >= fl(-r0 - r1) = -(r0 + r1) holds without slack.
    assert d >= -(r0 + r1)
    # The distance is at most that of any pair of points (e.g. the endpoints).
    ends = min(float(np.linalg.norm(p - q)) for p in c[:2] for q in c[2:])
    assert d <= ends - r0 - r1 + 1e-12
    # Two operation orders of the clamped 2x2 solve (about a dozen roundings
    # each) at magnitudes up to max(2, d) (coordinates within +-2 m).
    assert np.isclose(ssv.distance(y, x), d, rtol=0.0, atol=16 * EPS * max(2.0, abs(d)))
    assert np.isclose(ssv.distance(x, y) - ssv.distance(Capsule(c[0], c[1], 0), y), -r0, atol=1e-12)


@given(
    st.lists(st.floats(-2, 2, allow_nan=False), min_size=6, max_size=6),
    st.lists(st.floats(-2, 2, allow_nan=False), min_size=3, max_size=3),
    st.floats(0, 2 * math.pi),
    st.floats(0, 1),
    st.floats(0, 1),
)
@settings(max_examples=150, deadline=None)
def test_capsule_rectangle_matches_oracle(seg, center, angle, hx, hy) -> None:
    cap = Capsule(seg[:3], seg[3:], 0.0)
    rect = Rectangle(center, rot_z(angle) @ rot_x(angle / 3), [hx, hy], 0.0)
    assert np.isclose(ssv.distance(cap, rect), float(exact_distance(cap, rect)), atol=TOL)


# --------------------------------------------------------------------------
# Agreement with coal and with the exact oracle
# --------------------------------------------------------------------------


@pytest.mark.parametrize("pair_type", PAIR_TYPES)
def test_agrees_with_coal_on_random_pairs(pair_type: str) -> None:
    rng = np.random.default_rng(hash(pair_type) % 2**32)
    n = 10_000
    kx, ky = KINDS[pair_type]
    xs = random_shapes(kx, rng, n)
    ys = random_shapes(ky, rng, n)
    ours = batch_of(pair_type, xs, ys)
    theirs = coal_distances(list(zip(xs, ys)))
    sep = (ours > 0) | (theirs > 0)
    bad = np.flatnonzero(sep & (np.abs(ours - theirs) > TOL))
    # Where coal differs, the exact oracle must side with us.
    for i in bad:
        assert np.isclose(ours[i], float(exact_distance(xs[i], ys[i])), atol=TOL)
    # Overlapping pairs: same sign (coal reports penetration depth instead).
    both = ~sep
    assert np.all(theirs[both] <= 0) and np.all(ours[both] <= 0)


@pytest.mark.parametrize("pair_type", PAIR_TYPES)
def test_hard_cases_against_coal_and_oracle(pair_type: str) -> None:
    rng = np.random.default_rng(2024)
    cases = generate_pairs(pair_type, 1500, rng)
    xs = [c[1] for c in cases]
    ys = [c[2] for c in cases]
    ours = batch_of(pair_type, xs, ys)
    theirs = coal_distances(list(zip(xs, ys)))
    suspicious = np.flatnonzero(
        ((np.abs(ours - theirs) > TOL) & ((ours > 0) | (theirs > 0))) | ((ours > 0) != (theirs > 0))
    )
    audit = rng.choice(len(cases), size=25, replace=False)
    for i in sorted(set(suspicious.tolist()) | set(audit.tolist())):
        exact = float(exact_distance(xs[i], ys[i]))
        assert abs(ours[i] - exact) <= TOL, (cases[i][0], ours[i], exact)


def test_near_parallel_crossing_segments() -> None:
    """Nearly parallel lines that cross: the hardest case for the 2x2 solve."""
    rng = np.random.default_rng(17)
    worst = 0.0
    for _ in range(300):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        w = np.cross(u, rng.normal(size=3))
        w /= np.linalg.norm(w)
        angle = 10.0 ** rng.uniform(-13, -4)
        v = u * math.cos(angle) + np.cross(w, u) * math.sin(angle)
        p = rng.uniform(-1, 1, 3)
        gap = 0.0 if rng.random() < 0.5 else 10.0 ** rng.uniform(-12, -6)
        q = p + 0.3 * u + gap * np.cross(u, v) / max(np.linalg.norm(np.cross(u, v)), 1e-300)
        x = Capsule(p, p + rng.uniform(0.1, 2) * u, 0.0)
        y = Capsule(q - rng.uniform(0, 1) * v, q + rng.uniform(0.1, 2) * v, 0.0)
        worst = max(worst, abs(ssv.distance(x, y) - float(exact_distance(x, y))))
    assert worst <= 1e-11


def test_near_parallel_capsules_where_coal_is_off() -> None:
    """Nearly parallel axes: ours matches the oracle, coal may be off by ~1e-7 m."""
    rng = np.random.default_rng(3)
    worst_ours = worst_coal = 0.0
    for _ in range(60):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        n = np.cross(u, rng.normal(size=3))
        n /= np.linalg.norm(n)
        angle = 10.0 ** rng.uniform(-9, -5)
        axis = np.cross(u, n)
        v = u * math.cos(angle) + np.cross(axis, u) * math.sin(angle)
        p = rng.uniform(-1, 1, 3)
        x = Capsule(p, p + 0.8 * u, 0.01)
        y = Capsule(p + 0.05 * n + 0.2 * u, p + 0.05 * n + 0.2 * u + 0.7 * v, 0.02)
        exact = float(exact_distance(x, y))
        worst_ours = max(worst_ours, abs(ssv.distance(x, y) - exact))
        worst_coal = max(worst_coal, abs(coal_distance(x, y) - exact))
    assert worst_ours <= 1e-12
    assert worst_coal < 1e-5  # coal is close but not always within 1e-9


ADVERSARIAL = [
    # segment on an edge line, along the edge, overlapping it
    (Capsule([-2, 0.5, 0], [0.3, 0.5, 0], 0.0), PLATE),
    (Capsule([-2, 0.5 + 1e-12, 0], [-1.5, 0.5 + 1e-12, 0], 0.0), PLATE),
    # parallel to an edge, above and outside (flat state: dx = dz = 0)
    (Capsule([1.5, -3, 0.2], [1.5, 3, 0.2], 0.0), PLATE),
    (Capsule([1.5, -0.2, 0.2], [1.5, 0.1, 0.2], 0.0), PLATE),
    # parallel to the plate above its interior, longer than the plate
    (Capsule([-10, 0.1, 1e-3], [10, 0.1, 1e-3], 0.0), PLATE),
    # crossing exactly at an edge and at a corner
    (Capsule([1, 0, -1], [1, 0, 1], 0.0), PLATE),
    (Capsule([1, 0.5, -1], [1, 0.5, 1], 0.0), PLATE),
    (Capsule([2, 0.5, -1], [0, 0.5, 1], 0.0), PLATE),
    # segment in the plane through the plate, and outside it skimming a corner
    (Capsule([-3, -3, 0], [3, 3, 0], 0.0), PLATE),
    (Capsule([1 + 1e-9, -3, 0], [4, 0, 0], 0.0), PLATE),
    # zero-size plate (a point) and a segment-shaped plate
    (Capsule([0, 0, 1], [1, 1, 1], 0.0), Rectangle([0.5, 0.5, 0], I3, [0, 0], 0.0)),
    (Capsule([-1, 1, 0], [1, 1, 0], 0.0), Rectangle([0, 0, 0], I3, [2, 0], 0.0)),
    (Capsule([0, -1, 0], [0, 1, 0], 0.0), Rectangle([0, 0, 0], I3, [2, 0], 0.0)),
    # zero-length capsules on an edge, a corner, inside, far
    (Capsule([1, 0.2, 0], [1, 0.2, 0], 0.0), PLATE),
    (Capsule([1, 0.5, 1e-300], [1, 0.5, 1e-300], 0.0), PLATE),
    (Capsule([0, 0, 0], [0, 0, 0], 0.0), PLATE),
    # millimetre plate far from the origin
    (
        Capsule([100.0, 100.0, 100.001], [100.002, 100.0, 100.001], 0.0),
        Rectangle([100.0, 100.0, 100.0], I3, [0.001, 0.0005], 0.0),
    ),
    # tiny non-zero direction components (1e-200) mixed with normal ones
    (Capsule([2, 0, 1], [2 + 1e-200, 1e-200, -1], 0.0), PLATE),
    (Capsule([0.2, 0.1, 1], [0.2 + 1e-200, 0.1, 1 + 1e-200], 0.0), PLATE),
]


@pytest.mark.parametrize(("x", "y"), ADVERSARIAL)
def test_adversarial_segment_rectangle(x, y) -> None:
    exact = float(exact_distance(x, y))
    assert np.isclose(ssv.distance(x, y), exact, rtol=0.0, atol=1e-12)
    assert np.isclose(float(np.sqrt(ssv.segment_rectangle_sqdist(
        x.a, x.b, y.center, y.rotation, y.half_extents))), exact, rtol=0.0, atol=1e-12)
    # The same rectangle as two coplanar plates meeting the segment's plate.
    rr = Rectangle(0.5 * (x.a + x.b), rot_z(0.25), [0.5 * x.length, 0.0], 0.0)
    assert np.isclose(ssv.distance(rr, y), float(exact_distance(rr, y)), rtol=0.0, atol=1e-12)


def test_degenerate_capsule_pairs() -> None:
    cases = [
        (Capsule([0, 0, 0], [1, 0, 0], 0), Capsule([0.5, 0, 0], [2, 0, 0], 0)),  # collinear overlap
        (Capsule([0, 0, 0], [1, 0, 0], 0), Capsule([1, 0, 0], [2, 0, 0], 0)),  # touching ends
        (Capsule([0, 0, 0], [1, 0, 0], 0), Capsule([1, 0, 0], [0, 0, 0], 0)),  # identical
        (Capsule([0, 0, 0], [1, 0, 0], 0), Capsule([0, 1e-9, 0], [1, 1e-9, 0], 0)),  # parallel
        (Capsule([0, 0, 0], [1, 1e-300, 0], 0), Capsule([0.5, 1, 0], [0.5, 1, 0], 0)),
        (Capsule([0, 0, 0], [0, 0, 0], 0), Capsule([0, 0, 0], [0, 0, 0], 0)),
        (Capsule([0, 0, 0], [1e-3, 0, 0], 0), Capsule([0, 1e-3, 0], [1e-3, 1e-3 + 1e-12, 0], 0)),
        (Capsule([1e3, 1e3, 1e3], [1e3 + 1e-3, 1e3, 1e3], 0),
         Capsule([1e3, 1e3 + 1e-3, 1e3], [1e3 + 1e-3, 1e3 + 1e-3, 1e3 + 1e-9], 0)),
    ]
    for x, y in cases:
        exact = float(exact_distance(x, y))
        assert np.isclose(ssv.distance(x, y), exact, rtol=0.0, atol=1e-12)
        assert np.isclose(ssv.distance(y, x), exact, rtol=0.0, atol=1e-12)


def test_plates_touching_and_coplanar() -> None:
    # The answers come from a few roundings at the magnitude of the radii and
    # gaps (0.02 m), or of the unit distance: 4 EPS times those.
    rect = Rectangle([0, 0, 0], rot_z(0.4), [0.3, 0.2], 0.01)
    assert ssv.distance(rect, rect) == pytest.approx(-0.02, abs=4 * EPS * 0.02)
    stacked = Rectangle([0.1, 0.0, 0.02], rot_z(0.4), [0.3, 0.2], 0.01)
    assert ssv.distance(rect, stacked) == pytest.approx(0.0, abs=4 * EPS * 0.02)
    point = Rectangle([0, 0, 1], I3, [0, 0], 0.0)
    assert ssv.distance(point, PLATE) == pytest.approx(1.0, abs=4 * EPS)


# --------------------------------------------------------------------------
# Batch API
# --------------------------------------------------------------------------


@pytest.mark.parametrize("pair_type", PAIR_TYPES)
def test_batch_equals_scalar(pair_type: str) -> None:
    rng = np.random.default_rng(11)
    cases = generate_pairs(pair_type, 400, rng)
    xs = [c[1] for c in cases]
    ys = [c[2] for c in cases]
    batch = batch_of(pair_type, xs, ys)
    scalar = np.array([ssv.distance(x, y) for x, y in zip(xs, ys)])
    assert np.array_equal(batch, scalar)
    # Across chunk boundaries and with N = 1.
    assert np.array_equal(batch_of(pair_type, xs[:1], ys[:1]), scalar[:1])


def test_batch_broadcasting_one_against_many() -> None:
    rng = np.random.default_rng(5)
    caps = random_shapes("capsule", rng, 50)
    rect = random_shapes("rectangle", rng, 1)[0]
    sph = random_shapes("sphere", rng, 1)[0]
    a, b, r = stack(caps)
    d = ssv.capsule_rectangle_batch(a, b, r, rect.center, rect.rotation, rect.half_extents,
                                    rect.radius)
    assert d.shape == (50,)
    assert np.array_equal(d, [ssv.distance(c, rect) for c in caps])
    d = ssv.capsule_sphere_batch(a, b, r, sph.center, sph.radius)
    assert np.array_equal(d, [ssv.distance(c, sph) for c in caps])
    # (N, 1) against (1, M) gives the full matrix.
    m = ssv.capsule_capsule_batch(a[:, None], b[:, None], r[:, None], a[None], b[None], r[None])
    assert m.shape == (50, 50)
    # m.T swaps the argument order (another operation sequence): 8 EPS times
    # the largest magnitude involved (coordinates up to 1 m, distances ~3 m).
    assert np.allclose(m, m.T, rtol=0.0, atol=8 * EPS * max(2.0, float(np.abs(m).max())))
    assert m[3, 7] == ssv.distance(caps[3], caps[7])
    # Scalar-only inputs give a 0-d result.
    d0 = ssv.sphere_sphere_batch([0, 0, 0], 1.0, [3, 0, 0], 1.0)
    assert d0.shape == () and float(d0) == 1.0
    # Empty batches.
    empty = ssv.capsule_capsule_batch(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0),
                                      np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    assert empty.shape == (0,)


def test_pairwise_distances_mixed_types() -> None:
    rng = np.random.default_rng(9)
    shapes_a = random_shapes("capsule", rng, 4) + random_shapes("rectangle", rng, 3)
    shapes_b = random_shapes("sphere", rng, 2) + random_shapes("rectangle", rng, 2)
    shapes_b += random_shapes("capsule", rng, 2)
    m = ssv.pairwise_distances(shapes_a, shapes_b)
    expected = np.array([[ssv.distance(x, y) for y in shapes_b] for x in shapes_a])
    assert np.array_equal(m, expected)
    assert ssv.min_distance_batch(shapes_a, shapes_b) == expected.min()
    assert ssv.min_distance_batch([], shapes_b) == math.inf


def test_sqdist_kernels() -> None:
    rng = np.random.default_rng(4)
    caps = random_shapes("capsule", rng, 200)
    caps2 = random_shapes("capsule", rng, 200)
    rects = random_shapes("rectangle", rng, 200)
    pts = rng.uniform(-1, 1, (200, 3))
    a, b, _ = stack(caps)
    a2, b2, _ = stack(caps2)
    c, rot, h, _ = stack(rects)
    zero = [Capsule(x.a, x.b, 0) for x in caps]
    flat = [Rectangle(x.center, x.rotation, x.half_extents, 0) for x in rects]
    dots = [Sphere(p, 0) for p in pts]
    checks = [
        (ssv.point_segment_sqdist(pts, a, b), [ssv.distance(s, z) for s, z in zip(dots, zero)]),
        (ssv.segment_segment_sqdist(a, b, a2, b2),
         [ssv.distance(z, Capsule(q.a, q.b, 0)) for z, q in zip(zero, caps2)]),
        (ssv.point_rectangle_sqdist(pts, c, rot, h),
         [ssv.distance(s, f) for s, f in zip(dots, flat)]),
        (ssv.segment_rectangle_sqdist(a, b, c, rot, h),
         [ssv.distance(z, f) for z, f in zip(zero, flat)]),
        (ssv.rectangle_rectangle_sqdist(c, rot, h, c[::-1], rot[::-1], h[::-1]),
         [ssv.distance(f, g) for f, g in zip(flat, flat[::-1])]),
    ]
    for sq, dist in checks:
        # Exact: distance() of zero-radius shapes is sqrt(sqdist) - 0 - 0 from
        # the same kernel (scalar and batch paths agree bitwise, see
        # test_batch_equals_scalar), and subtracting 0 is exact.
        np.testing.assert_array_equal(np.sqrt(sq), dist)


def test_batch_shape_errors() -> None:
    with pytest.raises(GeometryError, match=r"a0 must have shape \(\.\.\., 3\)"):
        ssv.capsule_capsule_batch(np.zeros((5, 2)), np.zeros((5, 3)), 0, 0, np.zeros(3), 0)
    with pytest.raises(GeometryError, match="do not broadcast"):
        ssv.capsule_sphere_batch(np.zeros((5, 3)), np.zeros((5, 3)), 0, np.zeros((4, 3)), 0)
    with pytest.raises(GeometryError, match=r"rotation must have shape \(\.\.\., 3, 3\)"):
        ssv.sphere_rectangle_batch(np.zeros(3), 0, np.zeros(3), np.eye(2), [1, 1], 0)


# The batch functions are made by one factory; their signatures are API.
SIGNATURES = {
    "sphere_sphere_batch": "c0 r0 c1 r1",
    "capsule_sphere_batch": "a b r c rc",
    "capsule_capsule_batch": "a0 b0 r0 a1 b1 r1",
    "capsule_rectangle_batch": "a b r center rotation half_extents rr",
    "sphere_rectangle_batch": "c r center rotation half_extents rr",
    "rectangle_rectangle_batch": "c0 rot0 h0 r0 c1 rot1 h1 r1",
    "point_segment_sqdist": "p a b",
    "segment_segment_sqdist": "p0 p1 q0 q1",
    "point_rectangle_sqdist": "p center rotation half_extents",
    "segment_rectangle_sqdist": "a b center rotation half_extents",
    "rectangle_rectangle_sqdist": "c0 rot0 h0 c1 rot1 h1",
}


@pytest.mark.parametrize("name", sorted(SIGNATURES))
def test_batch_function_signature_and_docstring(name: str) -> None:
    func = getattr(ssv, name)
    params = list(inspect.signature(func).parameters)
    assert params == SIGNATURES[name].split()
    assert func.__name__ == name
    doc = inspect.getdoc(func)
    assert doc is not None and "Args:" in doc and "Returns:" in doc
    for p in params:
        assert f"    {p}: " in doc
    assert ("[m^2]" if name.endswith("_sqdist") else "[m]") in doc.split("Returns:")[1]


def test_batch_functions_take_keywords() -> None:
    a, b = np.zeros((4, 3)), np.ones((4, 3))
    pos = ssv.capsule_sphere_batch(a, b, 0.1, [2.0, 0, 0], 0.2)
    kw = ssv.capsule_sphere_batch(a, b, rc=0.2, c=[2.0, 0, 0], r=0.1)
    assert np.array_equal(pos, kw)
    with pytest.raises(TypeError, match="rc"):
        ssv.capsule_sphere_batch(a, b, 0.1, [2.0, 0, 0])
    with pytest.raises(TypeError):
        ssv.capsule_sphere_batch(a, b, 0.1, [2.0, 0, 0], 0.2, 0.3)
    with pytest.raises(TypeError, match="radius"):
        ssv.capsule_sphere_batch(a, b, 0.1, [2.0, 0, 0], 0.2, radius=0.2)


def test_pair_table_is_complete_and_in_report_order() -> None:
    assert PAIR_TYPES == (
        "sphere-sphere", "capsule-sphere", "capsule-capsule",
        "capsule-rectangle", "sphere-rectangle", "rectangle-rectangle",
    )
    assert tuple(SSV_BATCH) == PAIR_TYPES
    assert all(SSV_BATCH[t] is BATCH[t] for t in PAIR_TYPES)
    kinds = {"sphere": Sphere([0, 0, 0], 0), "capsule": Capsule([0, 0, 0], [1, 0, 0], 0),
             "rectangle": Rectangle([0, 0, 0], I3, [1, 1], 0)}
    for pair_type, (kx, ky) in KINDS.items():
        assert ssv.pair_type(kinds[kx], kinds[ky]) == pair_type
        assert ssv.pair_type(kinds[ky], kinds[kx]) == pair_type


def test_package_exports() -> None:
    assert ssv.__all__ == sorted(ssv.__all__)
    for name in ssv.__all__:
        assert getattr(ssv, name) is not None
    assert set(SIGNATURES) < set(ssv.__all__)


# --------------------------------------------------------------------------
# Witness points
# --------------------------------------------------------------------------


@pytest.mark.parametrize("pair_type", PAIR_TYPES)
def test_witness_points(pair_type: str) -> None:
    rng = np.random.default_rng(12)
    cases = generate_pairs(pair_type, 150, rng)
    for _, x, y in cases:
        w = ssv.distance_and_points(x, y)
        assert w.distance == ssv.distance(x, y)
        gap = float(np.linalg.norm(w.core_y - w.core_x))
        assert np.isclose(gap, ssv.core_distance(x, y), rtol=0.0, atol=1e-12)
        # The core points lie on the cores.
        assert ssv.core_distance(Sphere(w.core_x, 0.0), x) <= 1e-12
        assert ssv.core_distance(Sphere(w.core_y, 0.0), y) <= 1e-12
        if gap > 1e-9:
            assert np.isclose(np.linalg.norm(w.normal), 1.0, atol=1e-12)
            if w.distance > 0:
                sgap = float(np.linalg.norm(w.surface_y - w.surface_x))
                assert np.isclose(sgap, w.distance, rtol=0.0, atol=1e-12)


# --------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: Sphere([0, 0, 0], -0.1), r"Sphere.radius must be >= 0"),
        (lambda: Sphere([0, 0], 0.1), r"Sphere.center must have shape \(3,\)"),
        (lambda: Sphere([0, np.nan, 0], 0.1), r"Sphere.center must be finite"),
        (lambda: Sphere([0, 0, 0], np.inf), r"Sphere.radius must be finite"),
        (lambda: Sphere("abc", 0.1), r"Sphere.center must be an array of real numbers"),
        (lambda: Sphere([0, 0, 0], [0.1, 0.2]), r"Sphere.radius must have shape \(\)"),
        (lambda: Capsule([0, 0, 0], [1, 0], 0.1), r"Capsule.b must have shape \(3,\)"),
        (lambda: Capsule([0, 0, 0], [1, 0, 0], -1e-9), r"Capsule.radius must be >= 0"),
        (lambda: Capsule([0, 0, np.inf], [1, 0, 0], 0.1), r"Capsule.a must be finite"),
        (lambda: Rectangle([0, 0, 0], 2 * I3, [1, 1], 0.1), r"orthonormal columns"),
        (lambda: Rectangle([0, 0, 0], I3 + 1e-6, [1, 1], 0.1), r"max \|R\^T R - I\|"),
        (lambda: Rectangle([0, 0, 0], np.diag([1.0, 1.0, -1.0]), [1, 1], 0.1), r"determinant"),
        (lambda: Rectangle([0, 0, 0], np.eye(2), [1, 1], 0.1), r"rotation must have shape \(3,"),
        (lambda: Rectangle([0, 0, 0], I3, [1, -1], 0.1), r"half_extents must be >= 0"),
        (lambda: Rectangle([0, 0, 0], I3, [1, 1, 1], 0.1), r"half_extents must have shape \(2,\)"),
        (lambda: Rectangle([0, 0, 0], I3, [1, 1], -0.1), r"Rectangle.radius must be >= 0"),
        (lambda: ssv.distance(Sphere([0, 0, 0], 1), "sphere"), r"y must be a Sphere, Capsule or"),
        (lambda: to_coal(3), r"must be a Sphere, Capsule or Rectangle"),
        (lambda: distance_request(0.0), r"gjk_tolerance must be a finite number > 0"),
    ],
)
def test_validation_errors(factory, match: str) -> None:
    with pytest.raises(GeometryError, match=match):
        factory()


def test_shapes_are_frozen_hashable_and_reorthonormalised() -> None:
    s = Sphere([1, 2, 3], 0.5)
    assert s == Sphere(np.array([1.0, 2.0, 3.0]), 0.5) and hash(s) == hash(Sphere([1, 2, 3], 0.5))
    assert s != Sphere([1, 2, 3], 0.6)
    with pytest.raises(AttributeError):
        s.radius = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        s.center[0] = 5.0
    # Within the tolerance a rotation is accepted and replaced by the nearest one.
    rot = rot_z(0.3) + 1e-11
    r = Rectangle([0, 0, 0], rot, [1, 1], 0)
    # U @ Vt from the SVD is orthonormal to a few ulps (LAPACK's backward
    # error plus 3 roundings per entry of the product), and R^T R rounds 3
    # more times per entry at magnitude 1; the library accepts <= 8 EPS as
    # already orthonormal. The input was ~1e5 * EPS off (1e-11 per entry).
    assert np.abs(r.rotation.T @ r.rotation - I3).max() <= 8 * EPS
    # ... so a second construction keeps the matrix as it is (copied, not
    # re-orthonormalised again): exact.
    np.testing.assert_array_equal(Rectangle([0, 0, 0], r.rotation, [1, 1], 0).rotation,
                                  r.rotation)
    assert np.abs(r.rotation - rot).max() < 1e-10
    assert len({Rectangle([0, 0, 0], I3, [1, 1], 0), Rectangle([0, 0, 0], I3, [1, 1], 0)}) == 1
    assert ssv.pair_type(Rectangle([0, 0, 0], I3, [1, 1], 0), s) == "sphere-rectangle"
    assert ssv.pair_type(s, Capsule([0, 0, 0], [1, 0, 0], 0)) == "capsule-sphere"


# --------------------------------------------------------------------------
# coal backend semantics (coal 3.0.3)
# --------------------------------------------------------------------------


def test_coal_flat_box_includes_swept_radius() -> None:
    plate = Rectangle([0, 0, 0], I3, [1.0, 0.5], 0.1)
    geom, _ = to_coal(plate)
    assert isinstance(geom, coal.Box)
    # Exact: the half extents are copied into coal, not computed.
    np.testing.assert_array_equal(geom.halfSide, [1.0, 0.5, 0.0])
    assert geom.getSweptSphereRadius() == 0.1
    cases = [([0.3, 0.2, 1.0], 0.7), ([2, 0, 0], 0.7), ([2, 1.5, 1], math.sqrt(3) - 0.3)]
    for centre, expected in cases:
        assert coal_distance(plate, Sphere(centre, 0.2)) == pytest.approx(expected, abs=1e-12)


def test_coal_capsule_axis_mapping() -> None:
    cap = Capsule([1, 2, 3], [1, 2, 5], 0.1)
    geom, tf = to_coal(cap)
    assert geom.halfLength == pytest.approx(1.0) and geom.radius == 0.1
    # Exact: the midpoint 0.5 * (a + b) of small integers is exact in floats.
    np.testing.assert_array_equal(tf.getTranslation(), [1, 2, 4])
    assert coal_distance(cap, Sphere([1, 2, 7], 0.4)) == pytest.approx(1.5, abs=1e-12)
    rng = np.random.default_rng(1)
    for _ in range(50):
        a, b = rng.normal(size=3), rng.normal(size=3)
        rot, mid, length = capsule_frame(a, b)
        # z = d/|d| is unit to ~2 ulps (norm, division), the Duff et al. basis
        # adds ~3 roundings per entry and R^T R 3 more, all at magnitude 1.
        assert np.allclose(rot.T @ rot, I3, rtol=0.0, atol=8 * EPS)
        assert np.linalg.det(rot) == pytest.approx(1.0)
        # mid, |d|, z, the product and the sum: ~6 roundings at the
        # magnitude of the end points.
        scale = float(np.abs([a, b]).max())
        assert np.allclose(mid + 0.5 * length * rot[:, 2], b, rtol=0.0, atol=8 * EPS * scale)
    zero = Capsule([0, 0, 0], [0, 0, 0], 0.25)
    assert coal_distance(zero, Sphere([1, 0, 0], 0.25)) == pytest.approx(0.5, abs=1e-12)


def test_coal_plate_plate_needs_small_gjk_tolerance() -> None:
    rng = np.random.default_rng(8)
    xs = random_shapes("rectangle", rng, 400)
    ys = random_shapes("rectangle", rng, 400)
    ours = batch_of("rectangle-rectangle", xs, ys)
    fine = coal_distances(list(zip(xs, ys)), gjk_tolerance=1e-10)
    sep = ours > 1e-6
    assert np.abs(fine[sep] - ours[sep]).max() < TOL
    coarse = coal_distances(list(zip(xs, ys)), gjk_tolerance=1e-6)
    assert np.abs(coarse[sep] - ours[sep]).max() < 1e-5


def test_coal_pair_reuse_and_overlap_semantics() -> None:
    plate = Rectangle([0, 0, 0], I3, [0.5, 0.5], 0.05)
    through = Capsule([0.1, 0.1, -0.5], [0.1, 0.1, 0.5], 0.01)
    q = CoalPair(through, plate)
    # coal reports the penetration depth of intersecting cores; ssv -(r_x + r_y).
    assert q.distance() == pytest.approx(-0.46, abs=1e-9)
    # The cores intersect (core distance exactly 0), so this is -0.01 - 0.05:
    # one rounding plus the literals' half ulps, under 2 EPS * 0.06.
    assert ssv.distance(through, plate) == pytest.approx(-0.06, abs=2 * EPS * 0.06)
    far = CoalPair(Sphere([0, 0, 3], 0.5), plate)
    assert far.distance() == pytest.approx(2.45, abs=1e-12)
    assert far.distance() == pytest.approx(2.45, abs=1e-12)
    p1, p2 = far.nearest_points()
    assert np.allclose(p1, [0, 0, 2.5], atol=1e-9) and np.allclose(p2, [0, 0, 0.05], atol=1e-9)


def test_coal_result_must_be_cleared_for_gjk_pairs() -> None:
    """coal 3.0.3 keeps the minimum in a reused DistanceResult for GJK pairs."""
    plate = Rectangle([0, 0, 0], I3, [0.5, 0.5], 0.05)
    gp, tp = to_coal(plate)
    near, tn = to_coal(Capsule([0, 0, 0.12], [0, 0, 0.32], 0.1))  # overlapping
    _, tf = to_coal(Capsule([0, 0, 2.2], [0, 0, 2.4], 0.1))
    functor = coal.ComputeDistance(gp, near)
    req = distance_request()
    res = coal.DistanceResult()
    assert functor(tp, tn, req, res) == pytest.approx(-0.03, abs=1e-9)
    assert functor(tp, tf, req, res) == pytest.approx(-0.03, abs=1e-9)  # stale!
    res.clear()
    assert functor(tp, tf, req, res) == pytest.approx(2.05, abs=1e-9)
    # A separated first query only leaves min_distance stale.
    res = coal.DistanceResult()
    _, tn2 = to_coal(Capsule([0, 0, 0.2], [0, 0, 0.4], 0.1))
    assert functor(tp, tn2, req, res) == pytest.approx(0.05, abs=1e-9)
    assert functor(tp, tf, req, res) == pytest.approx(2.05, abs=1e-9)
    assert res.min_distance == pytest.approx(0.05, abs=1e-9)
    # CoalPair clears, so it is safe for any sequence of queries.
    pairs = [CoalPair(Capsule([0, 0, z], [0, 0, z + 0.2], 0.1), plate) for z in (0.12, 2.2)]
    assert [q.distance() for q in pairs] == pytest.approx([-0.03, 2.05], abs=1e-9)


def test_coal_capsule_capsule_absolute_parallel_threshold() -> None:
    """coal treats sub-millimetre capsules as parallel; the hand-written kernel does not."""
    length = 3e-4
    x = Capsule([-0.3 * length, 0, 0], [0.7 * length, 0, 0], 0.0)
    y = Capsule([0, -0.6 * length, 0.1 * length], [0, 0.4 * length, 0.1 * length], 0.0)
    # The 2x2 solve rounds ~8 times at the magnitude of the coordinates (~length).
    assert ssv.distance(x, y) == pytest.approx(0.1 * length, abs=8 * EPS * length)
    # Exact: the segments cross in plan view, so the exact distance of these
    # float inputs is their z offset, the float 0.1 * length itself.
    assert float(exact_distance(x, y)) == 0.1 * length
    assert coal_distance(x, y) > 2.0 * length * 0.1  # documented coal failure
