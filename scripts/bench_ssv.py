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
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import coal
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner import ssv  # noqa: E402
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
    }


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
    result = run(args.pairs, args.repeats, args.seed)
    result["arm_vs_arm"] = arm_vs_arm(repeats=min(args.repeats, 3), seed=args.seed)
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
    verdict = "meets" if result["meets_target"] else "MISSES"
    print(
        f"batch_over_coal = {result['batch_over_coal']:.2f} ({verdict} the target "
        f">= {TARGET_RATIO:g})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
