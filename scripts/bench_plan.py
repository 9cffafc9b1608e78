#!/usr/bin/env python3
"""Planning time per phase for the paper's examples, both algorithms.

Usage: python scripts/bench_plan.py [--json] [--repeat 3]

Times are in-process (Python start-up and imports excluded), with a cold
Cspace (no disk cache): ``cspace_s`` (IK, checks, edges), ``setup_s``
(loading, validation, connectors), ``phase1_s`` (A* per arm) and ``phase2_s``
(lockstep replay and replanning). ``exampleN_s`` is the end-to-end time with
LPA* (setup + Cspace + both phases), the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import json
import time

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    rows = {name: bench(name, args.repeat) for name in ("example1", "example2")}
    out = {
        "example1_s": rows["example1"]["lpa_end_to_end_s"],
        "example2_s": rows["example2"]["lpa_end_to_end_s"],
        **rows,
    }
    if args.json:
        print(json.dumps(out))
        return
    cols = ["setup_s", "cspace_s", "lpa_phase1_s", "lpa_phase2_s", "astar_phase2_s",
            "lpa_episodes", "astar_episodes", "lpa_end_to_end_s", "astar_end_to_end_s"]
    print(f"{'':<10}" + "".join(f"{c:>19}" for c in cols))
    for name, r in rows.items():
        print(f"{name:<10}" + "".join(f"{r[c]!s:>19}" for c in cols))


if __name__ == "__main__":
    raise SystemExit(main())
