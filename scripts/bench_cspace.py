#!/usr/bin/env python3
"""Cspace construction speed: grid nodes evaluated per second.

Usage: python scripts/bench_cspace.py [--json] [--resolution 0.04]

Two cells, each built from scratch (no cache): the Table I arm (with its
100 mm tool) among three obstacles (two spheres and a rounded block, as in
Example 1), and a UR5 (fitted capsules) among the same obstacles. "Nodes
evaluated" counts every grid node on which IK ran (kept or removed).
``nodes/s`` is the issue's figure: IK, obstacle / self-collision and
singularity checks per node. ``with edges`` is the whole construction,
including the certified checks of the ~11 edges per node. The per-step split
shows where the time goes. ``cpu [s]`` is
the process's CPU time (numpy runs single-threaded here), which stays
meaningful when other work shares the machine. Each cell is first built once
on a 200 mm grid (``warm_up_s``), so that the compiled kernels (``kernels``:
``numba`` by default, ``SSVPLAN_KERNELS=numpy`` for the reference) have loaded
before the timed build. ``threads`` is the number of threads the compiled
loops share a batch among (``SSVPLAN_THREADS``, see :mod:`robots.parallel`);
the same build is then timed again on one thread, side by side
(``one_thread_*``).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from planner.cspace import build_cspace
from planner.ssv import Rectangle, Sphere
from planner.ssv.batch import kernel_backend
from planner.world import Obstacles, self_collision_pairs
from planner.world.grid import Grid
from robots import load_robot, pose_from_xyz_rpy
from robots.parallel import thread_count, threads


def _cell(name: str, res: float) -> tuple:
    if name == "six_axis_arm":
        arm = load_robot("six_axis_arm_tool", base=pose_from_xyz_rpy([0, 0, 0], [math.pi, 0, 0]))
        seed = np.radians([180.4, 85.5, -70.1, -127.5, -84.9, -91.5])
        q0 = arm.ik([-0.403946, 0.0760782, 1.27503], seed=seed, restarts=0).q
        grid = Grid((-0.6, -0.2, 0.5), (0.6, 0.6, 1.4), res)
        obs = Obstacles([
            Sphere([-0.2, 0.3, 1.0], 0.025), Sphere([0.1, 0.25, 0.8], 0.025),
            Rectangle.from_block([0.0, 0.35, 0.95], np.eye(3), [0.05, 0.025, 0.005]),
        ])
    else:
        arm = load_robot("ur5")
        q0 = np.array([0.3, -1.2, 1.4, -1.8, -1.57, 0.0])
        grid = Grid((-0.5, -0.5, 0.0), (0.6, 0.6, 0.8), res * 0.75)
        obs = Obstacles([
            Sphere([0.3, 0.2, 0.4], 0.025), Sphere([0.2, -0.3, 0.3], 0.025),
            Rectangle.from_block([0.35, 0.0, 0.55], np.eye(3), [0.05, 0.025, 0.005]),
        ])
    self_collision_pairs(arm)  # one-time per description, not per Cspace
    return arm, grid, obs, q0


def _one_thread_wall(arm: object, grid: Grid, obs: Obstacles, q0: np.ndarray) -> float:
    """Wall time [s] of the same build with ``SSVPLAN_THREADS=1`` (the side-by-side figure)."""
    with threads(1):
        t0 = time.perf_counter()
        build_cspace(arm, grid, obs, q0)
        return time.perf_counter() - t0


def bench(name: str, res: float) -> dict:
    arm, grid, obs, q0 = _cell(name, res)
    # warm up: the compiled kernels load (or compile) on their first call in a process
    w0 = time.perf_counter()
    build_cspace(arm, _cell(name, 0.2)[1], obs, q0)
    warm = time.perf_counter() - w0
    t0, c0 = time.perf_counter(), time.process_time()
    cs = build_cspace(arm, grid, obs, q0)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    one = _one_thread_wall(arm, grid, obs, q0)
    return {
        "threads": thread_count(),
        "one_thread_wall_s": one,
        "one_thread_end_to_end_nodes_per_s": cs.evaluated / one,
        "nodes_evaluated": cs.evaluated,
        "nodes_kept": len(cs),
        "edges": cs.edges,
        "wall_s": wall,
        "cpu_s": cpu,
        "end_to_end_nodes_per_s": cs.evaluated / wall,
        "end_to_end_nodes_per_cpu_s": cs.evaluated / cpu,
        # the figure: IK, collision and singularity checks per node
        "nodes_per_s": cs.evaluated / (cs.timing["ik"] + cs.timing["nodes"]),
        "split_s": {k: round(v, 3) for k, v in cs.timing.items()},
        "warm_up_s": round(warm, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--resolution", type=float, default=0.04, help="[m]")
    args = parser.parse_args()
    six = bench("six_axis_arm", args.resolution)
    ur5 = bench("ur5", args.resolution)
    out = {
        "nodes_per_s_six_axis_arm": round(six["nodes_per_s"], 1),
        "nodes_per_s_ur5": round(ur5["nodes_per_s"], 1),
        "end_to_end_nodes_per_s_six_axis_arm": round(six["end_to_end_nodes_per_s"], 1),
        "end_to_end_nodes_per_s_ur5": round(ur5["end_to_end_nodes_per_s"], 1),
        "one_thread_end_to_end_nodes_per_s_six_axis_arm":
            round(six["one_thread_end_to_end_nodes_per_s"], 1),
        "one_thread_end_to_end_nodes_per_s_ur5": round(ur5["one_thread_end_to_end_nodes_per_s"], 1),
        "threads": thread_count(),
        "kernels": kernel_backend(),
        "six_axis_arm": six,
        "ur5": ur5,
    }
    if args.json:
        print(json.dumps(out))
        return
    print(f"kernels {out['kernels']}, {out['threads']} threads")
    print(f"{'cell':<14}{'evaluated':>10}{'kept':>8}{'edges':>9}{'wall [s]':>10}"
          f"{'cpu [s]':>9}{'nodes/s':>10}{'with edges':>12}{'1 thread':>10}   split [s]")
    for name, r in (("six_axis_arm", six), ("ur5", ur5)):
        split = ", ".join(f"{k} {v:.2f}" for k, v in r["split_s"].items())
        print(f"{name:<14}{r['nodes_evaluated']:>10}{r['nodes_kept']:>8}{r['edges']:>9}"
              f"{r['wall_s']:>10.2f}{r['cpu_s']:>9.2f}{r['nodes_per_s']:>10.0f}"
              f"{r['end_to_end_nodes_per_s']:>12.0f}"
              f"{r['one_thread_end_to_end_nodes_per_s']:>10.0f}   {split}")


if __name__ == "__main__":
    main()
