#!/usr/bin/env python3
"""A 24-variant sweep of Example 1, serial against Ray with 2 workers on this machine.

Usage: python scripts/bench_sweep.py [--json] [--jobs 2] [--address ADDR]

The sweep moves R2's base along y (``robot.R2.base_xyz[1]``, 6 values) and
turns it about the vertical (``robot.R2.base_rpy[2]``, 4 values): 24
variants, each planned with the whole pipeline (``auto`` coordination, LPA*,
optimal timing at 250 Hz).

* ``serial_s``: :func:`planner.sweep` with ``engine="serial"``: the same
  per-variant function as on Ray, in this process, one variant after the
  other, with its own fresh output folder and Cspace cache.
* ``ray_s``: the same sweep on Ray with ``--jobs`` workers (a fresh folder and
  cache too), timed from the call to the last file written. The Ray instance
  is started before (``ray_init_s``, reported apart: a cluster is started
  once for many sweeps); the workers' own start-up and imports are inside
  ``ray_s``. Both sides write the same files (no figures).
* ``sweep_speedup`` = ``serial_s / ray_s`` [target >= 1.7 on 2 cores].
* ``cache_hits``: Cspaces read from the disk cache in the Ray sweep, summed
  over the variants (``cache_hits`` column); ``r1_cspace_builds``: variants
  that built R1's Cspace (R1 does not change, so 1 means built once while two
  workers started at the same moment); R2's Cspace changes with every variant.
  The same figures are given for the serial sweep.
* ``per_variant_s``: ``serial_s / 24``, the wall time of one variant on one
  core; ``cost_1000_s``: the estimated wall time of 1,000 such variants on
  N machines of this machine's cores, at the measured parallel efficiency.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import planner

VARY = ("robot.R2.base_xyz[1]=linspace(1.45, 1.6, 6)",
        "robot.R2.base_rpy[2]=[3.1216, 3.1416, 3.1616, 3.1816]")


def run(engine: str, root: Path, **kw: object) -> tuple[float, object]:
    out = root / engine
    t0 = time.perf_counter()
    table = planner.sweep("example1", VARY, out=out, engine=engine, figures=False, **kw)
    return time.perf_counter() - t0, table


def summary(table: object) -> dict:
    rows = list(table)
    return {
        "variants": len(rows),
        "status": table.counts(),
        "cache_hits": sum(r["cache_hits"] or 0 for r in rows),
        "cache_misses": sum(r["cache_misses"] or 0 for r in rows),
        "r1_cspace_builds": sum("R1" in (r["cspace_built"] or "").split(";") for r in rows),
        "mean_planning_time_s": sum(r["planning_time_s"] or 0 for r in rows) / len(rows),
        "workers": len({r["worker"] for r in rows}),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--jobs", type=int, default=2, help="Ray workers (local instance)")
    ap.add_argument("--address", default=None, help="a Ray cluster to use instead")
    args = ap.parse_args()
    import ray

    root = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    try:
        serial_s, serial = run("serial", root)
        t0 = time.perf_counter()
        if args.address:
            ray.init(address=args.address, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address="local", num_cpus=args.jobs, include_dashboard=False,
                     _node_ip_address="127.0.0.1", log_to_driver=False)
        ray_init_s = time.perf_counter() - t0
        cpus = int(ray.cluster_resources().get("CPU", args.jobs))
        try:
            ray_s, on_ray = run("ray", root)
        finally:
            ray.shutdown()
        same = [(a["status"], a["cycle_time_s"]) for a in serial] == \
            [(b["status"], b["cycle_time_s"]) for b in on_ray]
    finally:
        shutil.rmtree(root, ignore_errors=True)
    n = len(serial)
    per_variant = serial_s / n
    speedup = serial_s / ray_s
    efficiency = speedup / cpus
    cores = os.cpu_count() or 1
    cost = {str(m): 1000 * per_variant / (m * cores * efficiency) for m in (1, 2, 4, 8, 16)}
    ser, ray_sum = summary(serial), summary(on_ray)
    out = {
        "variants": n,
        "serial_s": serial_s,
        "ray_s": ray_s,
        "ray_init_s": ray_init_s,
        "ray_cpus": cpus,
        "sweep_speedup": speedup,
        "parallel_efficiency": efficiency,
        "per_variant_s": per_variant,
        "cache_hits": ray_sum["cache_hits"],
        "cache_misses": ray_sum["cache_misses"],
        "r1_cspace_builds": ray_sum["r1_cspace_builds"],
        "serial_cache_hits": ser["cache_hits"],
        "serial_r1_cspace_builds": ser["r1_cspace_builds"],
        "ray_workers_used": ray_sum["workers"],
        "status": ray_sum["status"],
        "same_results": same,
        "cost_1000_s": cost,
        "machine_cores": cores,
    }
    if args.json:
        print(json.dumps(out, indent=1))
        return
    print(f"24-variant sweep of Example 1 ({', '.join(VARY)})")
    print(f"{'':<34}{'serial':>10}{'ray':>10}")
    print(f"{'wall time [s]':<34}{serial_s:>10.2f}{ray_s:>10.2f}")
    print(f"{'Cspace cache hits / misses':<34}{ser['cache_hits']:>5}/{ser['cache_misses']:<4}"
          f"{ray_sum['cache_hits']:>5}/{ray_sum['cache_misses']:<4}")
    print(f"{'variants that built R1':<34}{ser['r1_cspace_builds']:>10}"
          f"{ray_sum['r1_cspace_builds']:>10}")
    print(f"{'mean planning time [s]':<34}{ser['mean_planning_time_s']:>10.2f}"
          f"{ray_sum['mean_planning_time_s']:>10.2f}")
    print(f"statuses {ray_sum['status']}; same results serial and Ray: {same}")
    print(f"sweep_speedup {speedup:.2f} on {cpus} Ray CPUs (efficiency {efficiency:.2f}); "
          f"Ray start-up {ray_init_s:.1f} s (not in ray_s); per variant {per_variant:.2f} s")
    print("1,000 variants: " + ", ".join(
        f"{m} machine{'s' if m != '1' else ''} {math.ceil(s / 60)} min" for m, s in cost.items())
        + f" ({cores} cores each)")


if __name__ == "__main__":
    main()
