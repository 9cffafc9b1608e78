#!/usr/bin/env python3
"""Planning time per phase for the paper's examples, both algorithms.

Usage: python scripts/bench_plan.py [--json] [--repeat 3]

Times are in-process (Python start-up and imports excluded), with a cold
Cspace (no disk cache): ``cspace_s`` (IK, checks, edges), ``setup_s``
(loading, validation, connectors), ``phase1_s`` (A* per arm) and ``phase2_s``
(lockstep replay and replanning). ``exampleN_s`` is the end-to-end time with
LPA* (setup + Cspace + both phases), the best of ``--repeat`` runs, as the
scenario ships (``cspace = "full"``, the paper's method).

The same with a lazy Cspace (``cspace = "lazy"``, coordination ``auto``):
``example1_lazy_s``, and Example 1 on finer grids over the same box,
``example1_25mm_s`` and ``example1_10mm_s`` (one cold run each, end to end:
prepare_cell + plan), with ``nodes_evaluated_25mm`` / ``nodes_evaluated_10mm``
(grid nodes whose IK and checks ran, all arms) and the grid's node count;
and on a 5 mm grid, ``example1_5mm_s`` and ``nodes_evaluated_5mm`` (6.7 million
grid nodes per arm, about 0.8 GB of memory). ``--no-fine`` skips the 10 mm and
5 mm runs.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import planner


def bench(name: str, repeat: int) -> dict:
    best: dict = {}
    for _ in range(repeat):
        scn = planner.load_scenario(name)
        t0 = time.perf_counter()
        cell = planner.prepare_cell(scn)
        t_cell = time.perf_counter() - t0
        row = {"setup_s": cell.timing["setup_s"], "cspace_s": cell.timing["cspace_s"]}
        for algo in ("lpa", "astar"):
            t1 = time.perf_counter()
            r = planner.plan(scn, algo, cell=cell)
            t_plan = time.perf_counter() - t1
            row[f"{algo}_phase1_s"] = r.timing["phase1_s"]
            row[f"{algo}_phase2_s"] = r.timing["phase2_s"]
            row[f"{algo}_episodes"] = r.episodes
            row[f"{algo}_status"] = r.status
            row[f"{algo}_end_to_end_s"] = t_cell + t_plan
        if not best or row["lpa_end_to_end_s"] < best["lpa_end_to_end_s"]:
            best = row
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in best.items()}


def lazy_run(resolution: float | None) -> dict:
    scn = planner.load_scenario("example1")
    grid = scn.grid if resolution is None else replace(scn.grid, resolution=resolution)
    scn = replace(scn, grid=grid, planner=replace(scn.planner, cspace="lazy",
                                                   coordination="auto"))
    t0 = time.perf_counter()
    cell = planner.prepare_cell(scn)
    r = planner.plan(scn, "lpa", cell=cell)
    total = time.perf_counter() - t0
    return {"s": round(total, 4), "status": r.status, "coordination": r.coordination,
            "nodes_evaluated": int(sum(getattr(a.cspace, "evaluated", 0) for a in cell.arms)),
            "grid_nodes": int(scn.grid.size) * len(cell.arms),
            "lengths_mm": [round(a.path.length * 1e3, 1) for a in r.arms]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-fine", action="store_true",
                        help="skip the 10 mm and 5 mm lazy runs")
    args = parser.parse_args()
    rows = {name: bench(name, args.repeat) for name in ("example1", "example2")}
    lazy = min((lazy_run(None) for _ in range(args.repeat)), key=lambda r: r["s"])
    fine = {"25mm": lazy_run(0.025)}
    if not args.no_fine:
        fine["10mm"] = lazy_run(0.01)
        fine["5mm"] = lazy_run(0.005)
    out = {
        "example1_s": rows["example1"]["lpa_end_to_end_s"],
        "example2_s": rows["example2"]["lpa_end_to_end_s"],
        "example1_lazy_s": lazy["s"],
        **{f"example1_{k}_s": v["s"] for k, v in fine.items()},
        **{f"nodes_evaluated_{k}": v["nodes_evaluated"] for k, v in fine.items()},
        **rows,
        "lazy": {"100mm": lazy, **fine},
    }
    if args.json:
        print(json.dumps(out))
        return
    for k, v in out["lazy"].items():
        print(f"lazy {k:>6}: {v}")
    cols = ["setup_s", "cspace_s", "lpa_phase1_s", "lpa_phase2_s", "astar_phase2_s",
            "lpa_episodes", "astar_episodes", "lpa_end_to_end_s", "astar_end_to_end_s"]
    print(f"{'':<10}" + "".join(f"{c:>19}" for c in cols))
    for name, r in rows.items():
        print(f"{name:<10}" + "".join(f"{r[c]!s:>19}" for c in cols))


if __name__ == "__main__":
    raise SystemExit(main())
