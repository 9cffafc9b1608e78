"""Benchmark A* from scratch against one LPA* kept across replanning episodes.

A 50^3 grid (26-neighbourhood, Euclidean edge costs 1, sqrt2, sqrt3, exact
Euclidean heuristic) with 20 % random obstacles; start and goal are opposite
corners and stay free. After the initial plan, 10 episodes each block 5-50
random free cells near the current path (at least one on it, the rest within
2 cells of it, Chebyshev distance; cells next to start or goal are spared so
the corners cannot be walled in). Every episode runs A* from scratch with the
cumulative blocked set and replans with the single LPAStar; both costs must
agree.

Usage::

    python scripts/bench_search.py [--json] [--seed S] [--size N] [--repeat R]

Without ``--json`` a side-by-side table is printed; with it ONE JSON object
with (among others) ``astar_expansions_per_s`` (all A* runs, initial plan
included), ``lpa_over_astar_expansions`` and ``lpa_over_astar_time`` (LPA*
over A* totals of episodes 1..10, the initial plan excluded; wall time).
CPU-time variants (``time.process_time``) are included because wall time
suffers on a shared machine; ``--repeat R`` times the identical episode
sequence R times and reports medians.

The grid graph below binds ``neighbors`` / ``heuristic`` directly to C
callables (a dict lookup of precomputed adjacency and ``math.dist``), so the
figures measure the search code, not the graph.
"""

from __future__ import annotations

import argparse
import gc
import itertools
import json
import math
import random
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from planner.errors import NoPathFound  # noqa: E402
from planner.search import LPAStar, SearchResult, astar, quantise_cost  # noqa: E402

Node = tuple[int, int, int]


class GridGraph:
    """Dense 3D grid with permanent obstacles and 26-connectivity.

    Cells are ``(x, y, z)`` int tuples in ``[0, n)^3``. The grid is padded by
    one obstacle layer so neighbour offsets need no bounds checks, and each
    free cell's ``(neighbour, cost)`` list is precomputed once (pair tuples
    are shared between cells), so :meth:`neighbors` is one dict lookup.
    """

    def __init__(self, n: int, obstacles: set[Node]) -> None:
        """Build the grid.

        Args:
            n: Cells per axis.
            obstacles: Cells that are permanently occupied.
        """
        self.n = n
        p = n + 2
        size = p**3
        free = bytearray(size)
        nodes: list[Node | None] = [None] * size
        for x, y, z in itertools.product(range(n), repeat=3):
            i = ((x + 1) * p + (y + 1)) * p + (z + 1)
            nodes[i] = (x, y, z)
            if (x, y, z) not in obstacles:
                free[i] = 1
        costs = {k: math.sqrt(k) for k in (1, 2, 3)}
        pairs = {
            k: [None if nd is None else (nd, c) for nd in nodes]
            for k, c in costs.items()
        }
        offsets = []
        for dx, dy, dz in itertools.product((-1, 0, 1), repeat=3):
            k = dx * dx + dy * dy + dz * dz
            if k:
                offsets.append(((dx * p + dy) * p + dz, pairs[k]))
        self._adj: dict[Node, list[tuple[Node, float]]] = {}
        for i, nd in enumerate(nodes):
            if nd is not None and free[i]:
                self._adj[nd] = [pr[i + d] for d, pr in offsets if free[i + d]]
        self.obstacles = frozenset(obstacles)
        self._quantised: dict[float, dict[Node, list[tuple[Node, int]]]] = {}
        # Hot-path speed: bind the graph interface straight to C callables
        # (same behaviour as the documented methods below, no Python frame).
        self.neighbors = self._adj.__getitem__  # type: ignore[method-assign]
        self.heuristic = math.dist  # type: ignore[method-assign]

    def quantised_neighbors(self, quantum: float) -> Callable[[Node], list[tuple[Node, int]]]:
        """Integer-cost adjacency for ``quantum`` (the optional A* hook).

        Lists are built the first time a node is asked for and kept for that
        quantum, so repeated searches on this grid reuse them.
        """
        table = self._quantised.get(quantum)
        if table is None:
            adj = self._adj
            costs = {c: quantise_cost(c, quantum) for c in (1.0, math.sqrt(2), math.sqrt(3))}

            class _Lazy(dict):
                def __missing__(self, node: Node) -> list[tuple[Node, int]]:
                    lst = [(v, costs[c]) for v, c in adj[node]]
                    self[node] = lst
                    return lst

            table = self._quantised[quantum] = _Lazy()
        return table.__getitem__

    def is_free(self, node: Node) -> bool:
        """Return whether ``node`` is a free cell of the grid."""
        return node in self._adj

    def neighbors(self, node: Node) -> list[tuple[Node, float]]:
        """Return the free neighbours of ``node`` with their costs [cells]."""
        return self._adj[node]

    def heuristic(self, node: Node, goal: Node) -> float:
        """Return the Euclidean distance [cells] from ``node`` to ``goal``."""
        return math.dist(node, goal)


def make_grid(n: int, density: float, rng: random.Random) -> GridGraph:
    """Return an ``n^3`` grid with ``density`` random obstacles."""
    start, goal = (0, 0, 0), (n - 1, n - 1, n - 1)
    cells = [c for c in itertools.product(range(n), repeat=3) if c not in (start, goal)]
    obstacles = set(rng.sample(cells, round(density * n**3)))
    return GridGraph(n, obstacles)


def cells_near(
    graph: GridGraph, path: Sequence[Node], radius: int, forbidden: set[Node]
) -> list[Node]:
    """Return free cells within Chebyshev ``radius`` of ``path`` (sorted)."""
    n = graph.n
    out: set[Node] = set()
    rng_ = range(-radius, radius + 1)
    for x, y, z in path:
        for dx, dy, dz in itertools.product(rng_, repeat=3):
            c = (x + dx, y + dy, z + dz)
            if 0 <= c[0] < n and 0 <= c[1] < n and 0 <= c[2] < n:
                out.add(c)
    return sorted(c for c in out if graph.is_free(c) and c not in forbidden)


def timed_astar(
    graph: GridGraph, start: Node, goal: Node, blocked: set[Node]
) -> tuple[SearchResult | None, int, float, float]:
    """Run A*; return (result or None, expansions, wall [s], CPU [s])."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        res = astar(graph, start, goal, blocked=blocked)
        exp = res.expanded
    except NoPathFound as exc:
        res, exp = None, exc.expanded
    return res, exp, time.perf_counter() - t0, time.process_time() - c0


def run_episodes(graph: GridGraph, seed: int, episodes: int) -> list[dict[str, Any]]:
    """Run the initial plan and the replanning episodes once; one row each."""
    rng = random.Random(seed + 1)
    n = graph.n
    start, goal = (0, 0, 0), (n - 1, n - 1, n - 1)
    spared = {
        (a + dx, b + dy, c + dz)
        for (a, b, c) in (start, goal)
        for dx, dy, dz in itertools.product((-1, 0, 1), repeat=3)
    }
    blocked: set[Node] = set()
    lpa: LPAStar | None = None
    rows: list[dict[str, Any]] = []
    chosen: list[Node] = []
    path: tuple[Node, ...] = ()
    for ep in range(episodes + 1):
        if ep:
            k = rng.randint(5, 50)
            on_path = [c for c in path if c not in spared and c not in blocked]
            near = cells_near(graph, path, 2, spared | blocked)
            chosen = [rng.choice(on_path)] if on_path else []
            rest = [c for c in near if c not in chosen]
            chosen += rng.sample(rest, min(k - len(chosen), len(rest)))
            blocked.update(chosen)
        a_res, a_exp, a_t, a_c = timed_astar(graph, start, goal, blocked)
        t0, c0 = time.perf_counter(), time.process_time()
        if lpa is None:
            lpa = LPAStar(graph, start, goal)
        lpa.block(chosen)
        try:
            l_res: SearchResult | None = lpa.plan()
            l_exp = l_res.expanded
        except NoPathFound as exc:
            l_res, l_exp = None, exc.expanded
        l_t, l_c = time.perf_counter() - t0, time.process_time() - c0
        if (a_res is None) != (l_res is None) or (
            a_res is not None
            and l_res is not None
            and abs(a_res.cost - l_res.cost) > 1e-9
        ):
            raise SystemExit(f"episode {ep}: A* and LPA* disagree")
        rows.append(
            dict(
                episode=ep,
                blocked=len(chosen),
                cost=l_res.cost if l_res is not None else math.inf,
                astar_expanded=a_exp,
                astar_s=a_t,
                astar_cpu_s=a_c,
                lpa_expanded=l_exp,
                lpa_s=l_t,
                lpa_cpu_s=l_c,
            )
        )
        if l_res is not None:
            path = l_res.path
    return rows


def run(seed: int, n: int = 50, episodes: int = 10, repeat: int = 1) -> dict[str, Any]:
    """Run the benchmark and return its figures as a JSON-ready dict.

    With ``repeat > 1`` the identical episode sequence is timed that many
    times and every time is the median over the repetitions.
    """
    t0 = time.perf_counter()
    graph = make_grid(n, 0.20, random.Random(seed))
    build_s = time.perf_counter() - t0
    gc.collect()
    gc.freeze()  # the static graph never needs to be scanned by the GC
    runs = [run_episodes(graph, seed, episodes) for _ in range(repeat)]
    rows = []
    for per_ep in zip(*runs, strict=True):
        row = dict(per_ep[0])
        for key in ("astar_s", "astar_cpu_s", "lpa_s", "lpa_cpu_s"):
            row[key] = statistics.median(r[key] for r in per_ep)
        assert all(r["lpa_expanded"] == row["lpa_expanded"] for r in per_ep)
        rows.append(row)

    def total(key: str, first: int = 1) -> float:
        return sum(r[key] for r in rows[first:])

    return {
        "seed": seed,
        "grid": n,
        "obstacle_density": 0.20,
        "repeat": repeat,
        "graph_build_s": build_s,
        "episodes": rows,
        "astar_expansions_per_s": total("astar_expanded", 0) / total("astar_s", 0),
        "astar_expansions_per_cpu_s": total("astar_expanded", 0)
        / total("astar_cpu_s", 0),
        "lpa_expansions_per_s": total("lpa_expanded", 0) / total("lpa_s", 0),
        "astar_replan_expanded": total("astar_expanded"),
        "lpa_replan_expanded": total("lpa_expanded"),
        "astar_replan_s": total("astar_s"),
        "lpa_replan_s": total("lpa_s"),
        "lpa_over_astar_expansions": total("lpa_expanded") / total("astar_expanded"),
        "lpa_over_astar_time": total("lpa_s") / total("astar_s"),
        "lpa_over_astar_cpu_time": total("lpa_cpu_s") / total("astar_cpu_s"),
    }


def print_table(res: dict[str, Any]) -> None:
    """Print the benchmark result as a readable side-by-side table."""
    print(
        f"{res['grid']}^3 grid, {res['obstacle_density']:.0%} obstacles, "
        f"seed {res['seed']}, median of {res['repeat']} run(s) "
        f"(graph built in {res['graph_build_s']:.2f} s)"
    )
    head = (
        f"{'ep':>4} {'+blk':>5} {'cost':>9} | {'A* exp':>7} {'A* ms':>7} | "
        f"{'LPA* exp':>8} {'LPA* ms':>8} | {'exp ratio':>9} {'time ratio':>10}"
    )
    print(head)
    print("-" * len(head))
    for r in res["episodes"]:
        er = r["lpa_expanded"] / max(r["astar_expanded"], 1)
        tr = r["lpa_s"] / max(r["astar_s"], 1e-12)
        print(
            f"{r['episode']:>4} {r['blocked']:>5} {r['cost']:>9.4f} | "
            f"{r['astar_expanded']:>7} {r['astar_s'] * 1e3:>7.1f} | "
            f"{r['lpa_expanded']:>8} {r['lpa_s'] * 1e3:>8.1f} | "
            f"{er:>9.3f} {tr:>10.3f}"
        )
    print("-" * len(head))
    last = len(res["episodes"]) - 1
    print(
        f"{f'1..{last}':>4} {'':>5} {'':>9} | {res['astar_replan_expanded']:>7} "
        f"{res['astar_replan_s'] * 1e3:>7.1f} | {res['lpa_replan_expanded']:>8} "
        f"{res['lpa_replan_s'] * 1e3:>8.1f} | "
        f"{res['lpa_over_astar_expansions']:>9.3f} "
        f"{res['lpa_over_astar_time']:>10.3f}"
    )
    print(
        f"A* throughput:   {res['astar_expansions_per_s']:>9,.0f} expansions/s "
        f"(CPU time: {res['astar_expansions_per_cpu_s']:,.0f}/s)"
    )
    print(f"LPA* throughput: {res['lpa_expansions_per_s']:>9,.0f} expansions/s")
    print(
        f"LPA*/A* replanning ({f'1..{last}'}): expansions "
        f"{res['lpa_over_astar_expansions']:.3f}, wall time "
        f"{res['lpa_over_astar_time']:.3f} (CPU time "
        f"{res['lpa_over_astar_cpu_time']:.3f})"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Parse arguments, run the benchmark, print a table or JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    ap.add_argument("--size", type=int, default=50, help="cells per axis (50)")
    ap.add_argument(
        "--repeat", type=int, default=1, help="time the episodes N times (median)"
    )
    args = ap.parse_args(argv)
    res = run(args.seed, args.size, repeat=args.repeat)
    if args.json:
        print(json.dumps(res))
    else:
        print_table(res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
