#!/usr/bin/env python3
"""Example 1 over grid resolutions: how lengths, expansions and time change.

Usage: python scripts/sweep_resolution.py [--resolutions 0.06 0.05 0.04 0.03] [--json]

Each resolution re-anchors nothing else: the scenario's grid box, obstacles
and tasks stay as shipped; only ``grid.resolution`` changes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import planner
from planner.world.grid import Grid


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="example1")
    parser.add_argument("--resolutions", type=float, nargs="+",
                        default=[0.07, 0.06, 0.05, 0.04, 0.03])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    base = planner.load_scenario(args.scenario)
    rows = []
    for res in args.resolutions:
        grid = Grid(base.grid.lower, base.grid.upper, res)
        scn = dataclasses.replace(base, grid=grid)
        t0 = time.perf_counter()
        try:
            cell = planner.prepare_cell(scn)
        except planner.PlannerError as exc:
            rows.append({"resolution_m": res, "error": str(exc)})
            continue
        t_cell = time.perf_counter() - t0
        for algo in ("lpa", "astar"):
            t1 = time.perf_counter()
            r = planner.plan(scn, algo, cell=cell)
            rows.append({
                "resolution_m": res,
                "algorithm": r.algorithm,
                "status": r.status,
                "episodes": r.episodes,
                "cspace_nodes": [a.metrics["cspace_nodes"] for a in r.arms],
                "expanded_total": [a.metrics["nodes_searched_total"] for a in r.arms],
                "length_mm": [round(a.metrics["coordinated_length_mm"], 1) for a in r.arms],
                "uncoordinated_mm": [round(a.metrics["uncoordinated_length_mm"], 1)
                                     for a in r.arms],
                "time_s": round(t_cell + time.perf_counter() - t1, 3),  # Cspace + this plan
            })
    if args.json:
        print(json.dumps(rows))
        return
    print(f"{'res [mm]':>8} {'algo':>5} {'status':>12} {'ep':>3}  {'nodes':>14}  "
          f"{'expanded':>12}  {'length [mm]':>20}  {'uncoord [mm]':>20} {'time [s]':>8}")
    for r in rows:
        if "error" in r:
            print(f"{r['resolution_m'] * 1e3:>8.0f}  error: {r['error']}")
            continue
        print(f"{r['resolution_m'] * 1e3:>8.0f} {r['algorithm']:>5} {r['status']:>12} "
              f"{r['episodes']:>3}  {str(r['cspace_nodes']):>14}  {str(r['expanded_total']):>12}"
              f"  {str(r['length_mm']):>20}  {str(r['uncoordinated_mm']):>20} {r['time_s']:>8}")


if __name__ == "__main__":
    main()
