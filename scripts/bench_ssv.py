"""Benchmark: hand-written SSV batch distances against coal called per pair.

``python scripts/bench_ssv.py [--pairs N] [--repeats R] [--seed S] [--json]``

For each section (capsule-capsule, capsule-sphere, capsule-rectangle; 10^5
pairs each by default) the same random pairs go through

* the vectorised batch function of :mod:`planner.ssv` (one call for all pairs),
* coal from Python in its fastest per-pair form: a prebuilt
  ``coal.ComputeDistance`` functor per pair, prebuilt ``Transform3s``, one
  shared ``DistanceRequest`` and one reused ``DistanceResult``, cleared before
  each call (without ``clear()`` GJK pairs return the minimum of all calls so
  far and look 3-4x faster); building the objects is not timed, the calls are,

timed alternately ``R`` times, keeping the best time of each (the machine may
be shared). The pairs model robot links (capsules 5-60 cm long, 2-8 cm radius)
among obstacles in a 1.5 m workcell. Reported: pairs/s both ways, their ratio,
and the largest ``|ssv - coal|`` over separated pairs (same answers). The
target is a ratio of at least 5 in every section.

``--json`` prints one JSON object; ``batch_over_coal`` is the smallest ratio.
To add a section (e.g. arm against arm), write a function
``(rng, n) -> Workload`` and append it to :data:`SECTIONS`.

The batch functions run on the kernels ``SSVPLAN_KERNELS`` selects: the
compiled ones by default (:mod:`planner.ssv.compiled`, see
:func:`planner.ssv.batch.kernel_backend`), the NumPy reference with
``SSVPLAN_KERNELS=numpy``; ``kernels`` in the output says which. Each
section also times both kernels side by side (``numpy_pairs_per_s``,
``numba_pairs_per_s``, ``numba_over_numpy``, ``numba_max_ulps_vs_numpy``: 0
when bit for bit), and ``compiled_kernels`` does so for the three kernels in
the planner's shapes of call: pairs against pairs, many capsules against one
obstacle (the obstacle path) and 49 pairs per call (per-call overhead), with
top-level keys ``numba_over_numpy_segment_segment``,
``numba_over_numpy_segment_point`` and ``numba_over_numpy_segment_rectangle``
(pairs against pairs); ``compiled_kernels.first_call_s`` has the seconds of
importing numba and of the first compiled call of each kernel (numba's CPU
target start-up on the first, then the load from its on-disk cache, or the
compilation when there is none).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import coal
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner import ssv  # noqa: E402
from planner.errors import PlannerError  # noqa: E402
from planner.ssv.batch import KERNELS_ENV, kernel_backend  # noqa: E402
from planner.ssv.coal_backend import capsule_frame, distance_request  # noqa: E402

TARGET_RATIO = 5.0


@dataclass
class Workload:
    """One benchmark section.

    Attributes:
        name: Section name (pair type).
        batch: Calls the hand-written batch function on all pairs, returns (N,).
        coal_items: Per pair ``(functor, transform_1, transform_2)``.
        keepalive: The coal geometries; ``coal.ComputeDistance`` holds raw
            pointers to them, so they must outlive the functors.
    """

    name: str
    batch: Callable[[], np.ndarray]
    coal_items: list[tuple[Any, Any, Any]]
    keepalive: list[Any]


def _rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniform random rotation matrices (n, 3, 3)."""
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


def _links(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Link capsules: ends (n, 3) x 2 [m] and radii (n,) [m]."""
    a = rng.uniform(-0.75, 0.75, (n, 3))
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    b = a + u * rng.uniform(0.05, 0.6, (n, 1))
    return a, b, rng.uniform(0.02, 0.08, n)


def _coal_capsules(a: np.ndarray, b: np.ndarray, r: np.ndarray) -> list[tuple[Any, Any]]:
    """Coal capsules and transforms."""
    out = []
    for ai, bi, ri in zip(a, b, r):
        rot, mid, length = capsule_frame(ai, bi)
        out.append((coal.Capsule(float(ri), length), coal.Transform3s(rot, mid)))
    return out


def _functors(
    first: list[tuple[Any, Any]], second: list[tuple[Any, Any]]
) -> tuple[list[tuple[Any, Any, Any]], list[Any]]:
    """Prebuilt per-pair coal functors and the geometries they point to."""
    items = [(coal.ComputeDistance(g1, g2), t1, t2) for (g1, t1), (g2, t2) in zip(first, second)]
    return items, [first, second]


def capsule_capsule(rng: np.random.Generator, n: int) -> Workload:
    """Link against link."""
    a0, b0, r0 = _links(rng, n)
    a1, b1, r1 = _links(rng, n)
    items, keep = _functors(_coal_capsules(a0, b0, r0), _coal_capsules(a1, b1, r1))
    return Workload(
        "capsule-capsule", lambda: ssv.capsule_capsule_batch(a0, b0, r0, a1, b1, r1), items, keep
    )


def capsule_sphere(rng: np.random.Generator, n: int) -> Workload:
    """Link against spherical obstacle."""
    a, b, r = _links(rng, n)
    c = rng.uniform(-0.75, 0.75, (n, 3))
    rc = rng.uniform(0.01, 0.15, n)
    spheres = [(coal.Sphere(float(ri)), coal.Transform3s(np.eye(3), ci)) for ci, ri in zip(c, rc)]
    items, keep = _functors(_coal_capsules(a, b, r), spheres)
    return Workload(
        "capsule-sphere", lambda: ssv.capsule_sphere_batch(a, b, r, c, rc), items, keep
    )


def capsule_rectangle(rng: np.random.Generator, n: int) -> Workload:
    """Link against rounded block."""
    a, b, r = _links(rng, n)
    c = rng.uniform(-0.75, 0.75, (n, 3))
    rot = _rotations(rng, n)
    h = rng.uniform(0.02, 0.4, (n, 2))
    rr = rng.uniform(0.002, 0.02, n)
    plates = []
    for ci, ri, hi, rri in zip(c, rot, h, rr):
        box = coal.Box(2.0 * float(hi[0]), 2.0 * float(hi[1]), 0.0)
        box.setSweptSphereRadius(float(rri))
        plates.append((box, coal.Transform3s(ri, ci)))
    items, keep = _functors(_coal_capsules(a, b, r), plates)
    return Workload(
        "capsule-rectangle",
        lambda: ssv.capsule_rectangle_batch(a, b, r, c, rot, h, rr),
        items,
        keep,
    )


#: Benchmark sections, in report order. Append ``(rng, n) -> Workload`` functions.
SECTIONS: list[Callable[[np.random.Generator, int], Workload]] = [
    capsule_capsule,
    capsule_sphere,
    capsule_rectangle,
]


def _coal_loop(items: list[tuple[Any, Any, Any]], req: Any) -> np.ndarray:
    """Coal per pair from Python (the timed loop)."""
    res = coal.DistanceResult()
    clear = res.clear
    out = np.empty(len(items))
    for i, (f, t1, t2) in enumerate(items):
        clear()  # required: GJK pairs otherwise keep the minimum of all calls
        out[i] = f(t1, t2, req, res)
    return out


def measure(work: Workload, repeats: int) -> dict[str, Any]:
    """Time one section; both sides alternate and keep their best time.

    Args:
        work: The section.
        repeats: Number of alternating rounds.

    Returns:
        Section results (pairs/s, ratio, max difference over separated pairs).
    """
    req = distance_request()
    n = len(work.coal_items)
    ours = work.batch()
    theirs = _coal_loop(work.coal_items, req)
    best_ssv = best_coal = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        work.batch()
        best_ssv = min(best_ssv, time.perf_counter() - t0)
        t0 = time.perf_counter()
        _coal_loop(work.coal_items, req)
        best_coal = min(best_coal, time.perf_counter() - t0)
    sep = (ours > 0) & (theirs > 0)
    ssv_rate = n / best_ssv
    coal_rate = n / best_coal
    return {
        "pairs": n,
        "ssv_pairs_per_s": ssv_rate,
        "coal_pairs_per_s": coal_rate,
        "ratio": ssv_rate / coal_rate,
        "separated": int(sep.sum()),
        "max_abs_diff": float(np.abs(ours[sep] - theirs[sep]).max()) if sep.any() else 0.0,
        "sign_agreement": float(np.mean((ours > 0) == (theirs > 0))),
        **side_by_side(work.batch, n, repeats),
    }


# --------------------------------------------------------------------------
# NumPy against compiled (numba) kernels
# --------------------------------------------------------------------------


def have_numba() -> bool:
    """True when the compiled kernels can run (numba importable)."""
    with kernels("numba"):
        try:
            kernel_backend()
        except PlannerError:  # numba cannot be imported
            return False
    return True


@contextlib.contextmanager
def kernels(value: str) -> Iterator[None]:
    """Run the batch functions on ``value`` (``"numpy"`` or ``"numba"``) inside the block."""
    old = os.environ.get(KERNELS_ENV)
    os.environ[KERNELS_ENV] = value
    try:
        yield
    finally:
        if old is None:
            del os.environ[KERNELS_ENV]
        else:
            os.environ[KERNELS_ENV] = old


def max_ulps(a: np.ndarray, b: np.ndarray) -> int:
    """Largest distance in ulps between two float64 arrays (-0.0 = 0.0; NaN skipped)."""
    a, b = np.atleast_1d(a), np.atleast_1d(b)
    keep = ~(np.isnan(a) | np.isnan(b))
    if not keep.any():
        return 0
    ia, ib = (np.ascontiguousarray(x[keep]).view(np.int64) for x in (a, b))
    low = np.iinfo(np.int64).min
    oa = np.where(ia < 0, low - ia, ia).astype(object)
    ob = np.where(ib < 0, low - ib, ib).astype(object)
    return int(np.abs(oa - ob).max())


def side_by_side(fn: Callable[[], np.ndarray], pairs: int, repeats: int) -> dict[str, Any]:
    """The same batch call on the NumPy and the compiled kernels, alternately, best times.

    Args:
        fn: The batch call.
        pairs: Pairs per call.
        repeats: Alternating timing rounds.

    Returns:
        ``numpy_pairs_per_s``, ``numba_pairs_per_s``, ``numba_over_numpy`` and
        ``numba_max_ulps_vs_numpy`` (None without numba).
    """
    with kernels("numpy"):
        ref = fn()
    out: dict[str, Any] = {"numpy_pairs_per_s": None, "numba_pairs_per_s": None,
                           "numba_over_numpy": None, "numba_max_ulps_vs_numpy": None}
    if not have_numba():
        with kernels("numpy"):
            out["numpy_pairs_per_s"] = pairs / _best(fn, repeats)
        return out
    with kernels("numba"):
        got = fn()
    t_np = t_nb = math.inf
    for _ in range(repeats):
        with kernels("numpy"):
            t_np = min(t_np, _best(fn, 1))
        with kernels("numba"):
            t_nb = min(t_nb, _best(fn, 1))
    out.update({
        "numpy_pairs_per_s": pairs / t_np,
        "numba_pairs_per_s": pairs / t_nb,
        "numba_over_numpy": t_np / t_nb,
        "numba_max_ulps_vs_numpy": max_ulps(ref, got),
    })
    return out


def compiled_kernels(pairs: int = 100_000, repeats: int = 5, seed: int = 0) -> dict[str, Any]:
    """Segment-segment, segment-point and segment-rectangle, NumPy against numba.

    For each kernel (as the capsule-capsule, capsule-sphere and
    capsule-rectangle SSV distances) three shapes of call: ``pairs`` pairs
    (``pairs_*``), ``pairs`` capsules against one obstacle (``one_obstacle_*``,
    the planner's obstacle path) and 49 pairs per call (``small_*``, 7 x 7
    capsules of two arms; per-call overhead dominates).

    Args:
        pairs: Pairs per large call.
        repeats: Alternating timing rounds.
        seed: Random seed.

    Returns:
        ``{kernel: {shape_of_call: side_by_side(...)}}``.
    """
    rng = np.random.default_rng(seed)
    a, b, r = _links(rng, pairs)
    a1, b1, r1 = _links(rng, pairs)
    c = rng.uniform(-0.75, 0.75, (pairs, 3))
    rot = _rotations(rng, pairs)
    h = rng.uniform(0.02, 0.4, (pairs, 2))
    rr = rng.uniform(0.002, 0.02, pairs)
    s = slice(0, 49)
    calls: dict[str, dict[str, tuple[Callable[[], np.ndarray], int]]] = {
        "segment_segment": {
            "pairs": (lambda: ssv.capsule_capsule_batch(a, b, r, a1, b1, r1), pairs),
            "one_obstacle": (lambda: ssv.capsule_capsule_batch(a, b, r, a1[0], b1[0], 0.05),
                             pairs),
            "small": (lambda: ssv.capsule_capsule_batch(a[s], b[s], r[s], a1[s], b1[s], r1[s]),
                      49),
        },
        "segment_point": {
            "pairs": (lambda: ssv.capsule_sphere_batch(a, b, r, c, r1), pairs),
            "one_obstacle": (lambda: ssv.capsule_sphere_batch(a, b, r, c[0], 0.05), pairs),
            "small": (lambda: ssv.capsule_sphere_batch(a[s], b[s], r[s], c[s], r1[s]), 49),
        },
        "segment_rectangle": {
            "pairs": (lambda: ssv.capsule_rectangle_batch(a, b, r, c, rot, h, rr), pairs),
            "one_obstacle": (lambda: ssv.capsule_rectangle_batch(a, b, r, c[0], rot[0], h[0],
                                                                 0.01), pairs),
            "small": (lambda: ssv.capsule_rectangle_batch(a[s], b[s], r[s], c[s], rot[s], h[s],
                                                          rr[s]), 49),
        },
    }
    out: dict[str, Any] = {}
    for kernel, shapes in calls.items():
        row = {}
        for shape, (fn, n) in shapes.items():
            # small calls: time 200 in a row so the clock resolution does not matter
            many = fn if n == pairs else (lambda fn=fn: [fn() for _ in range(200)][-1])
            res = side_by_side(many, n if n == pairs else 200 * n, repeats)
            if n != pairs:
                res = {**res, "numpy_us_per_call": 49e6 / res["numpy_pairs_per_s"],
                       "numba_us_per_call": (49e6 / res["numba_pairs_per_s"]
                                             if res["numba_pairs_per_s"] else None)}
            row[shape] = res
        out[kernel] = row
    return out


def run(pairs: int = 100_000, repeats: int = 5, seed: int = 0) -> dict[str, Any]:
    """Run all sections.

    Args:
        pairs: Pairs per section.
        repeats: Alternating timing rounds per section.
        seed: Random seed.

    Returns:
        ``{"pairs", "repeats", "sections": {name: results}, "batch_over_coal",
        "target", "meets_target"}``.
    """
    rng = np.random.default_rng(seed)
    sections = {}
    for make in SECTIONS:
        work = make(rng, pairs)
        sections[work.name] = measure(work, repeats)
    ratio = min(s["ratio"] for s in sections.values())
    return {
        "pairs": pairs,
        "repeats": repeats,
        "seed": seed,
        "kernels": kernel_backend(),
        "sections": sections,
        "batch_over_coal": ratio,
        "target": TARGET_RATIO,
        "meets_target": ratio >= TARGET_RATIO,
    }


def _best(fn: Callable[[], Any], repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def arm_vs_arm(calls: int = 200, repeats: int = 3, seed: int = 0) -> dict[str, Any]:
    """Arm-against-arm minimum distance per call, both ways, and UR5 meshes vs capsules.

    Two arms 1.2 m apart, random configurations; one call = all body pairs of
    the two arms at one configuration pair, kinematics included:

    * six-axis arms (7 capsules each, 49 pairs): planner.world.bodies batch over
      all calls at once, vs coal per pair (capsules from the same FK);
    * UR5 arms: the URDF meshes through coal (the planner's ``"urdf"``
      collision model, 7 x 7 mesh pairs) vs the fitted capsules (8 x 8 pairs)
      through the batch path.
    """
    from planner.ssv import Capsule
    from planner.ssv.coal_backend import to_coal
    from planner.world import arm_bodies, bodies_distances
    from robots import load_robot, pose_from_xyz_rpy

    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"calls": calls}
    for name in ("six_axis_arm", "ur5"):
        rpy = [math.pi, 0, 0] if name == "six_axis_arm" else [0, 0, 0]
        ra = load_robot(name, base=pose_from_xyz_rpy([0, 0, 0], rpy))
        rb = load_robot(name, base=pose_from_xyz_rpy([1.2, 0, 0], [rpy[0], 0, math.pi]))
        qa = rng.uniform(ra.lower, ra.upper, (calls, ra.nq))
        qb = rng.uniform(rb.lower, rb.upper, (calls, rb.nq))
        ba, bb = arm_bodies(ra), arm_bodies(rb)
        ours = bodies_distances(ba, qa, bb, qb).min(axis=1)
        t_ours = _best(lambda: bodies_distances(ba, qa, bb, qb).min(axis=1), repeats)
        with kernels("numpy"):
            t_numpy = _best(lambda: bodies_distances(ba, qa, bb, qb).min(axis=1), repeats)
        req = coal.DistanceRequest()
        res = coal.DistanceResult()

        def coal_caps() -> np.ndarray:
            sa, rad_a = ra.capsules_in_world(qa)
            sb, rad_b = rb.capsules_in_world(qb)
            d = np.empty(calls)
            for n in range(calls):
                objs_a = [to_coal(Capsule(s[0], s[1], float(r))) for s, r in zip(sa[n], rad_a)]
                objs_b = [to_coal(Capsule(s[0], s[1], float(r))) for s, r in zip(sb[n], rad_b)]
                best = math.inf
                for g0, t0 in objs_a:
                    for g1, t1 in objs_b:
                        res.clear()
                        best = min(best, coal.distance(g0, t0, g1, t1, req, res))
                d[n] = best
            return d

        theirs = coal_caps()
        t_coal = _best(coal_caps, repeats)
        row = {
            "capsule_pairs": len(ba) * len(bb),
            "ssv_batch_us_per_call": t_ours / calls * 1e6,
            "ssv_batch_numpy_us_per_call": t_numpy / calls * 1e6,
            "coal_capsules_us_per_call": t_coal / calls * 1e6,
            "max_abs_diff": float(np.abs(ours - theirs).max()),
        }
        if name == "ur5":
            # the URDF's own meshes, through coal (the planner's "urdf" collision model)
            ma, mb = arm_bodies(ra, "urdf"), arm_bodies(rb, "urdf")

            def meshes() -> np.ndarray:
                return bodies_distances(ma, qa, mb, qb).min(axis=1)

            mesh_d = meshes()
            t_mesh = _best(meshes, repeats)
            row.update({
                "mesh_pairs": len(ma) * len(mb),
                "urdf_meshes_us_per_call": t_mesh / calls * 1e6,
                "capsules_over_meshes_speedup": t_mesh / t_ours,
                "capsules_never_closer_than_meshes": bool(np.all(ours <= mesh_d + 1e-9)),
            })
        out[name] = row
    return out


def first_compiled_calls() -> dict[str, float]:
    """Seconds of the first compiled call of each kernel in this process [s].

    Run before anything else: numba's start-up (import, CPU target) falls on
    the first, then each loads from numba's on-disk cache (or compiles when
    there is none). Empty without numba.
    """
    out: dict[str, float] = {}
    t0 = time.perf_counter()
    if not have_numba():
        return out
    out["import_numba"] = time.perf_counter() - t0
    a, b, r = np.zeros((49, 3)), np.ones((49, 3)), np.full(49, 0.01)
    rot, h = np.tile(np.eye(3), (49, 1, 1)), np.full((49, 2), 0.1)
    calls = {
        "segment_segment": lambda: ssv.capsule_capsule_batch(a, b, r, b, a, r),
        "segment_point": lambda: ssv.capsule_sphere_batch(a, b, r, b, r),
        "segment_rectangle": lambda: ssv.capsule_rectangle_batch(a, b, r, b, rot, h, r),
    }
    with kernels("numba"):
        for kernel, fn in calls.items():
            t0 = time.perf_counter()
            fn()
            out[kernel] = time.perf_counter() - t0
    return out


def _first_calls(comp: dict[str, Any]) -> str:
    """The first compiled calls of :func:`compiled_kernels`, for the table."""
    first = comp["first_call_s"]
    return ", ".join(f"{k} {v:.3f} s" for k, v in first.items()) if first else "no numba"


def main(argv: list[str] | None = None) -> int:
    """Command line; returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=100_000, help="pairs per section")
    parser.add_argument("--repeats", type=int, default=5, help="alternating timing rounds")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.pairs < 1 or args.repeats < 1:
        parser.error("--pairs and --repeats must be >= 1")
    first = first_compiled_calls()
    result = run(args.pairs, args.repeats, args.seed)
    result["arm_vs_arm"] = arm_vs_arm(repeats=min(args.repeats, 3), seed=args.seed)
    comp = {"first_call_s": first, **compiled_kernels(args.pairs, args.repeats, args.seed)}
    result["compiled_kernels"] = comp
    for kernel in ("segment_segment", "segment_point", "segment_rectangle"):
        result[f"numba_over_numpy_{kernel}"] = comp[kernel]["pairs"]["numba_over_numpy"]
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"SSV distance benchmark: {args.pairs} pairs per section, best of {args.repeats}")
    head = (
        f"{'section':<20} {'ssv batch [pairs/s]':>20} {'coal per pair [pairs/s]':>24} "
        f"{'ratio':>7} {'max|diff| [m]':>14}"
    )
    print(head)
    print("-" * len(head))
    for name, s in result["sections"].items():
        print(
            f"{name:<20} {s['ssv_pairs_per_s']:>20.3e} {s['coal_pairs_per_s']:>24.3e} "
            f"{s['ratio']:>7.2f} {s['max_abs_diff']:>14.2e}"
        )
    arms = result["arm_vs_arm"]
    print(f"\narm against arm, per call ({arms['calls']} random configuration pairs, "
          "kinematics included)")
    for name in ("six_axis_arm", "ur5"):
        r = arms[name]
        line = (f"  {name:<13} {r['capsule_pairs']:>3} capsule pairs: ssv batch "
                f"{r['ssv_batch_us_per_call']:8.1f} us, coal per pair "
                f"{r['coal_capsules_us_per_call']:8.1f} us")
        if "urdf_meshes_us_per_call" in r:
            line += (f"; URDF meshes (coal, {r['mesh_pairs']} pairs) "
                     f"{r['urdf_meshes_us_per_call']:8.1f} us = "
                     f"{r['capsules_over_meshes_speedup']:.0f}x slower than fitted capsules")
        print(line)
    print(f"\nNumPy against compiled (numba) kernels [pairs/s]; max ulps numba vs numpy "
          f"(first compiled call: {_first_calls(comp)})")
    for kernel in ("segment_segment", "segment_point", "segment_rectangle"):
        for shape, r in comp[kernel].items():
            nb = r["numba_pairs_per_s"]
            line = f"  {kernel:<18} {shape:<13} numpy {r['numpy_pairs_per_s']:10.3e}"
            if nb is not None:
                line += (f"  numba {nb:10.3e}  x{r['numba_over_numpy']:5.1f}"
                         f"  ulps {r['numba_max_ulps_vs_numpy']}")
            if "numpy_us_per_call" in r:
                line += f"  ({r['numpy_us_per_call']:.1f} us per call with numpy"
                line += f", {r['numba_us_per_call']:.1f} with numba)" if nb else ")"
            print(line)
    verdict = "meets" if result["meets_target"] else "MISSES"
    print(
        f"batch_over_coal = {result['batch_over_coal']:.2f} ({verdict} the target "
        f">= {TARGET_RATIO:g})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
