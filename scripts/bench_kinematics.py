#!/usr/bin/env python3
"""FK, Jacobian and IK timings of the Table I arm [us per call].

Usage: python scripts/bench_kinematics.py [--json] [--calls N]

Single calls go through Pinocchio (FK, Jacobian) and the damped-least-squares
IK (seeded 0.1 rad away from the answer); the batch line shows the numpy
kernels the Cspace uses, per configuration.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from robots import load_robot


def _time(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--calls", type=int, default=2000)
    args = parser.parse_args()
    arm = load_robot("six_axis_arm")
    rng = np.random.default_rng(0)
    qs = rng.uniform(arm.lower, arm.upper, size=(args.calls, 6))
    it = iter(range(10**9))
    fk = _time(lambda: arm.ee_pose(qs[next(it) % len(qs)]), args.calls)
    it = iter(range(10**9))
    jac = _time(lambda: arm.jacobian(qs[next(it) % len(qs)]), args.calls)
    targets = [arm.ee_pose(q) for q in qs[:200]]
    seeds = np.clip(qs[:200] + 0.1, arm.lower, arm.upper)
    it = iter(range(10**9))

    def one_ik() -> None:
        k = next(it) % 200
        arm.ik(targets[k][:3, 3], rotation=targets[k][:3, :3], seed=seeds[k])

    ik = _time(one_ik, 200)
    n = 10000
    qb = rng.uniform(arm.lower, arm.upper, size=(n, 6))
    t0 = time.perf_counter()
    arm.chain.frame_jacobians(qb, arm.ee_joint, arm.ee_placement)
    batch_jac = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    tgt = arm.chain.frame_poses(qb, arm.ee_joint, arm.ee_placement)
    res = arm.chain.ik(arm.ee_joint, arm.ee_placement, tgt[1], np.clip(qb + 0.05, arm.lower,
                       arm.upper), target_rotation=tgt[0])
    batch_ik = (time.perf_counter() - t0) / n * 1e6
    out = {
        "fk_us": round(fk, 2),
        "jacobian_us": round(jac, 2),
        "ik_us": round(ik, 2),
        "batch_jacobian_us": round(batch_jac, 3),
        "batch_ik_us": round(batch_ik, 3),
        "batch_ik_success": float(np.mean(res.success)),
    }
    if args.json:
        print(json.dumps(out))
        return
    print("six_axis_arm kinematics [us per call]")
    print(f"  FK (Pinocchio, ee pose)             {fk:9.2f}")
    print(f"  Jacobian (Pinocchio, 6 x 6)         {jac:9.2f}")
    print(f"  IK (DLS, position + orientation)    {ik:9.2f}")
    print(f"  batch Jacobian (numpy, per config)  {batch_jac:9.3f}")
    ok = np.mean(res.success)
    print(f"  batch IK (numpy, per config)        {batch_ik:9.3f}  success {ok:.3f}")


if __name__ == "__main__":
    main()
