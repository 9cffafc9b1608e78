#!/usr/bin/env python3
"""FK, Jacobian and IK timings of the Table I arm [us per call].

Usage: python scripts/bench_kinematics.py [--json] [--calls N]

Single calls go through Pinocchio (FK, Jacobian) and the damped-least-squares
IK (seeded 0.1 rad away from the answer); the batch lines show the batched
kinematics the Cspace uses, per configuration (``Chain``: the batched IK runs
compiled by default, NumPy with ``SSVPLAN_KERNELS=numpy``; ``kernels`` says
which). The closed-form IK (:mod:`robots.analytic_ik`, all 8 branches of a
pose in one call, no seed) is timed for the Table I arm and the UR5, one pose
per call and batched (per pose), and one branch alone, batched (``on_branch``,
each branch in turn), next to the batched DLS IK of the UR5 (one branch,
seeded 0.05 rad away). The batched Jacobians and IK are warmed up
first (a fresh checkout compiles them once), then timed on ``threads``
threads (``SSVPLAN_THREADS``) and again on one, side by side.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from planner.ssv.batch import kernel_backend
from robots import load_robot
from robots.analytic_ik import analytic_solver
from robots.parallel import thread_count, threads


def _time(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def _poses(arm, qs: np.ndarray) -> np.ndarray:
    """End-effector world poses (N, 4, 4) of configurations (N, 6), batched numpy FK."""
    rot, pos = arm.chain.frame_poses(qs, arm.ee_joint, arm.ee_placement)
    out = np.zeros((len(qs), 4, 4))
    out[:, :3, :3], out[:, :3, 3], out[:, 3, 3] = rot, pos, 1.0
    return out


def _analytic(arm, n: int, rng: np.random.Generator) -> tuple[float, float, float, float]:
    """Closed-form IK of ``arm``, four figures.

    A single call [us], batched [us per pose], the mean number of valid branches,
    and one branch alone, batched (``on_branch``, the lazy Cspace's node rule) [us per pose].
    """
    solver = analytic_solver(arm)
    if solver is None:
        raise SystemExit(f"{arm.name}: no closed-form IK")
    targets = _poses(arm, rng.uniform(arm.lower, arm.upper, size=(n, 6)))
    solver.solve(targets[:8])  # warm up
    it = iter(range(10**9))
    single = _time(lambda: solver.solve(targets[next(it) % 200][None]), 200)
    t0 = time.perf_counter()
    _, valid = solver.solve(targets)
    batch = (time.perf_counter() - t0) / n * 1e6
    seed = np.zeros(6)
    solver.on_branch(targets[:8], 0, seed)  # warm up
    t0 = time.perf_counter()
    for k in range(8):
        solver.on_branch(targets, k, seed)
    one = (time.perf_counter() - t0) / (8 * n) * 1e6
    return single, batch, float(valid.sum(axis=1).mean()), one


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
    tgt = arm.chain.frame_poses(qb, arm.ee_joint, arm.ee_placement)
    seeds_b = np.clip(qb + 0.05, arm.lower, arm.upper)

    def batch() -> tuple[float, float, object]:
        t0 = time.perf_counter()
        arm.chain.frame_jacobians(qb, arm.ee_joint, arm.ee_placement)
        t1 = time.perf_counter()
        res = arm.chain.ik(arm.ee_joint, arm.ee_placement, tgt[1], seeds_b,
                           target_rotation=tgt[0])
        return (t1 - t0) / n * 1e6, (time.perf_counter() - t1) / n * 1e6, res

    # warm up: the compiled loops load (or, on a fresh checkout, compile) on first use
    arm.chain.frame_jacobians(qb[:300], arm.ee_joint, arm.ee_placement)
    arm.chain.ik(arm.ee_joint, arm.ee_placement, tgt[1][:300], seeds_b[:300],
                 target_rotation=tgt[0][:300])
    batch_jac, batch_ik, res = batch()
    with threads(1):  # the same batches on one thread, side by side
        jac_1, ik_1, _ = batch()
    a_single, a_batch, a_valid, a_one = _analytic(arm, n, rng)
    ur5 = load_robot("ur5")
    u_single, u_batch, u_valid, u_one = _analytic(ur5, n, rng)
    qu = rng.uniform(ur5.lower, ur5.upper, size=(n, 6))
    tu = _poses(ur5, qu)
    t0 = time.perf_counter()
    res_u = ur5.chain.ik(ur5.ee_joint, ur5.ee_placement, tu[:, :3, 3],
                         np.clip(qu + 0.05, ur5.lower, ur5.upper), target_rotation=tu[:, :3, :3])
    batch_ik_ur5 = (time.perf_counter() - t0) / n * 1e6
    out = {
        "fk_us": round(fk, 2),
        "jacobian_us": round(jac, 2),
        "ik_us": round(ik, 2),
        "batch_jacobian_us": round(batch_jac, 3),
        "batch_ik_us": round(batch_ik, 3),
        "batch_ik_success": float(np.mean(res.success)),
        "batch_jacobian_us_one_thread": round(jac_1, 3),
        "batch_ik_us_one_thread": round(ik_1, 3),
        "threads": thread_count(),
        "analytic_ik_us_six_axis": round(a_batch, 3),
        "analytic_ik_single_us_six_axis": round(a_single, 2),
        "analytic_ik_valid_six_axis": round(a_valid, 3),
        "analytic_ik_one_branch_us_six_axis": round(a_one, 3),
        "analytic_ik_us_ur5": round(u_batch, 3),
        "analytic_ik_single_us_ur5": round(u_single, 2),
        "analytic_ik_valid_ur5": round(u_valid, 3),
        "analytic_ik_one_branch_us_ur5": round(u_one, 3),
        "batch_ik_us_ur5": round(batch_ik_ur5, 3),
        "batch_ik_success_ur5": float(np.mean(res_u.success)),
        "kernels": kernel_backend(),
    }
    if args.json:
        print(json.dumps(out))
        return
    print("six_axis_arm kinematics [us per call]")
    print(f"  FK (Pinocchio, ee pose)             {fk:9.2f}")
    print(f"  Jacobian (Pinocchio, 6 x 6)         {jac:9.2f}")
    print(f"  IK (DLS, position + orientation)    {ik:9.2f}")
    label = f"batch Jacobian ({out['kernels']}, per config)"
    print(f"  {label:<36}{batch_jac:9.3f}  ({jac_1:.3f} on one thread)")
    ok = np.mean(res.success)
    label = f"batch IK ({out['kernels']}, per config)"
    print(f"  {label:<36}{batch_ik:9.3f}  ({ik_1:.3f} on one thread)  success {ok:.3f}")
    print("  closed-form IK, all 8 branches (robots.analytic_ik):")
    print(f"    single pose per call              {a_single:9.2f}")
    print(f"    batch (per pose)                  {a_batch:9.3f}  valid branches {a_valid:.2f}")
    print(f"    one branch alone, batch (per pose){a_one:9.3f}")
    print("ur5 kinematics [us per call]")
    label = f"batch IK (DLS, {out['kernels']}, per config)"
    print(f"  {label:<36}{batch_ik_ur5:9.3f}  success "
          f"{np.mean(res_u.success):.3f}")
    print("  closed-form IK, all 8 branches (Hawkins):")
    print(f"    single pose per call              {u_single:9.2f}")
    print(f"    batch (per pose)                  {u_batch:9.3f}  valid branches {u_valid:.2f}")
    print(f"    one branch alone, batch (per pose){u_one:9.3f}")


if __name__ == "__main__":
    main()
