#!/usr/bin/env python3
"""Cycle times of the timed trajectories, side by side, for the examples and the test cells.

Usage: python scripts/bench_trajectory.py [--json] [--cell NAME|FILE ...] [--rate 250]

Per cell (planned with its scenario's method for the examples, ``auto`` for the test cells,
LPA*): the cycle time of the ``optimal`` trajectory (certified shortcuts, the informed search,
blends, TOPP-RA), and side by side the same without the search (the schedule's path only),
of ``lockstep`` timing (every tick as long as the slowest, rest to rest), and the closed-form
stop-and-go time of the unsmoothed ticks; the composite path length before and after the
shortcuts; the time the timing took; and ``coordination_overhead``: the optimal cycle time
over the slowest arm's own optimal cycle with the other arms absent (its phase-1 path,
shortened and timed the same way), the physical limit of any coordinated plan.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import planner
from planner.trajectory import solo_cycle_times, time_plan

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CELLS = ("example1", "example2", "cross_wait", "table4", "ur5_panda", "ur5_pair")


def load(name: str) -> planner.Scenario:
    path = ROOT / "tests" / "scenarios" / f"{name}.toml"
    if name.endswith(".toml"):
        return planner.load_scenario(name)
    if path.is_file():
        scn = planner.load_scenario(path)
        return replace(scn, planner=replace(scn.planner, coordination="auto", max_episodes=100))
    return planner.load_scenario(name)


def bench(name: str, rate: float) -> dict:
    scn = load(name)
    cell = planner.prepare_cell(scn)
    res = planner.plan(scn, "lpa", cell=cell)
    row: dict = {"status": res.status, "coordination": res.coordination,
                 "makespan_ticks": res.makespan_ticks}
    if not res.ok:
        return row
    t0 = time.perf_counter()
    opt = time_plan(res, cell, rate=rate)
    t_opt = time.perf_counter() - t0
    t0 = time.perf_counter()
    plain = time_plan(res, cell, rate=rate, search_iterations=0)
    t_plain = time.perf_counter() - t0
    lock = time_plan(res, cell, timing="lockstep", rate=rate)
    solo = solo_cycle_times(res, cell, rate=rate)
    tr = opt.trajectory
    row.update({
        "cycle_time_s": round(opt.cycle_time_s, 4),
        "path_source": tr.get("path_source"),
        "search_paths": tr.get("search_paths"),
        "cycle_without_search_s": round(plain.cycle_time_s, 4),
        "lockstep_cycle_s": round(lock.cycle_time_s, 4),
        "stop_and_go_s": round(tr["stop_and_go_s"], 4),
        "solo_cycle_s": [round(s, 4) for s in solo],
        "coordination_overhead": round(opt.cycle_time_s / max(solo), 4) if max(solo) > 0
        else None,
        "composite_length_rad": round(tr["composite_length_rad"], 4),
        "smoothed_length_rad": round(tr["smoothed_length_rad"], 4),
        "stops": tr.get("stops"),
        "timing_s": round(t_opt, 3),
        "timing_without_search_s": round(t_plain, 3),
    })
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    ap.add_argument("--cell", action="append", help="a shipped or test cell, or a TOML file")
    ap.add_argument("--rate", type=float, default=250.0)
    args = ap.parse_args()
    cells = args.cell or list(DEFAULT_CELLS)
    rows = {c: bench(c, args.rate) for c in cells}
    timed = [r for r in rows.values() if "cycle_time_s" in r]
    out = {
        "cells": rows,
        "cycle_time_s": {c: r.get("cycle_time_s") for c, r in rows.items()},
        "cycle_without_search_s": {c: r.get("cycle_without_search_s")
                                   for c, r in rows.items()},
        "coordination_overhead": {c: r.get("coordination_overhead") for c, r in rows.items()},
        "optimal_over_lockstep_max": max((r["cycle_time_s"] / r["lockstep_cycle_s"]
                                          for r in timed), default=None),
    }
    if args.json:
        print(json.dumps(out))
        return
    cols = ["coordination", "makespan_ticks", "cycle_time_s", "cycle_without_search_s",
            "path_source", "lockstep_cycle_s", "stop_and_go_s", "coordination_overhead",
            "composite_length_rad", "smoothed_length_rad", "timing_s",
            "timing_without_search_s"]
    w = {c: max(14, len(c) + 2) for c in cols}
    print(f"{'cell':<18}" + "".join(f"{c:>{w[c]}}" for c in cols))
    for c, r in rows.items():
        print(f"{c:<18}" + "".join(f"{str(r.get(k, '-')):>{w[k]}}" for k in cols))


if __name__ == "__main__":
    main()
