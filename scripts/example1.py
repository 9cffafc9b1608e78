#!/usr/bin/env python3
"""The paper's Example 1 from Python: two Table I arms, two spheres, one block.

Usage: python scripts/example1.py [--out DIR]

Loads the shipped scenario, builds the Cspaces once, plans with LPA* and with
A* from scratch, prints Table II and (with --out) writes the result files.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import planner
from planner.files import write_json_atomic


def run(name: str, out: Path | None) -> int:
    """Plan a shipped scenario with both algorithms; return the exit status."""
    scn = planner.load_scenario(name)
    cell = planner.prepare_cell(scn)
    results = [planner.plan(scn, algo, cell=cell) for algo in ("lpa", "astar")]
    print(planner.table_ii(results))
    if out is not None:
        for algo, res in zip(("lpa", "astar"), results, strict=True):
            print("wrote", write_json_atomic(out / f"result-{algo}.json", res.to_json()))
    return 0 if all(r.ok for r in results) else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    return run("example1", args.out)


if __name__ == "__main__":
    raise SystemExit(main())
