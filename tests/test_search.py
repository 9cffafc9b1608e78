"""Tests of :mod:`planner.search`: A*, LPA* and their floating-point design.

The reference everywhere is a brute-force float Dijkstra written here; costs
must agree within 1e-9 (relative for large scales) and every returned path is
checked edge by edge against the graph.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import math
import random
from collections.abc import Hashable, Iterable, Iterator
from dataclasses import FrozenInstanceError
from fractions import Fraction
from unittest import mock

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner import search
from planner.errors import NoPathFound, SearchError
from planner.search import (
    QUANTUM_BITS,
    LPAStar,
    SearchResult,
    astar,
    default_quantum,
    quantise_cost,
    quantise_heuristic,
)

Node = Hashable

# --------------------------------------------------------------------------
# Test graphs and the reference solver
# --------------------------------------------------------------------------


class DictGraph:
    """Explicit undirected graph with an optional heuristic table (default 0)."""

    def __init__(
        self,
        edges: Iterable[tuple[Node, Node, float]],
        h: dict[Node, float] | None = None,
    ) -> None:
        """Build the adjacency from ``(u, v, cost)`` triples."""
        self.adj: dict[Node, dict[Node, float]] = {}
        for u, v, c in edges:
            self.adj.setdefault(u, {})[v] = c
            self.adj.setdefault(v, {})[u] = c
        self.h = h or {}

    def neighbors(self, node: Node) -> list[tuple[Node, float]]:
        """Return ``(neighbour, cost)`` pairs."""
        return list(self.adj.get(node, {}).items())

    def heuristic(self, node: Node, goal: Node) -> float:
        """Return the tabulated heuristic (0 when absent)."""
        return self.h.get(node, 0.0)


_OFFSETS = [d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)]


class Grid3D:
    """``n^3`` grid, 26-neighbourhood, costs ``scale * (1, sqrt2, sqrt3)``."""

    def __init__(self, n: int, obstacles: Iterable[Node] = (), scale: float = 1.0):
        """Store the grid; neighbour lists are built lazily and cached."""
        self.n = n
        self.obstacles = frozenset(obstacles)
        self.scale = scale
        self.costs = {k: math.sqrt(k) * scale for k in (1, 2, 3)}
        self._cache: dict[Node, list[tuple[Node, float]]] = {}

    def inside(self, c: Node) -> bool:
        """Return whether ``c`` is a free cell of the grid."""
        n = self.n
        return (
            0 <= c[0] < n and 0 <= c[1] < n and 0 <= c[2] < n
        ) and c not in self.obstacles

    def neighbors(self, node: Node) -> list[tuple[Node, float]]:
        """Return the free neighbours of ``node`` with Euclidean costs."""
        out = self._cache.get(node)
        if out is None:
            x, y, z = node
            out = []
            for dx, dy, dz in _OFFSETS:
                v = (x + dx, y + dy, z + dz)
                if self.inside(v):
                    out.append((v, self.costs[dx * dx + dy * dy + dz * dz]))
            self._cache[node] = out
        return out

    def heuristic(self, node: Node, goal: Node) -> float:
        """Return the (scaled) Euclidean distance: admissible, consistent."""
        return math.dist(node, goal) * self.scale


class LatticeGraph:
    """Infinite 2D 4-connected lattice (never enumerable) with walls."""

    def __init__(self, walls: Iterable[Node] = ()) -> None:
        """Store the wall cells."""
        self.walls = set(walls)
        self.calls = 0

    def neighbors(self, node: Node) -> list[tuple[Node, float]]:
        """Return the 4 neighbours (cost 1) that are not walls."""
        self.calls += 1
        x, y = node
        cand = ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1))
        return [(v, 1.0) for v in cand if v not in self.walls]

    def heuristic(self, node: Node, goal: Node) -> float:
        """Return the Manhattan distance."""
        return float(abs(node[0] - goal[0]) + abs(node[1] - goal[1]))


def dijkstra(graph, start: Node, goal: Node, blocked=frozenset()) -> float | None:
    """Return the least float cost from start to goal avoiding ``blocked``."""
    if start in blocked or goal in blocked:
        return None
    dist = {start: 0.0}
    done: set[Node] = set()
    heap = [(0.0, 0, start)]
    tie = itertools.count(1)
    while heap:
        d, _, u = heapq.heappop(heap)
        if u in done:
            continue
        if u == goal:
            return d
        done.add(u)
        for v, c in graph.neighbors(u):
            if v in blocked or v in done:
                continue
            nd = d + c
            if nd < dist.get(v, math.inf):
                dist[v] = nd
                heapq.heappush(heap, (nd, next(tie), v))
    return None


def check_result(graph, res: SearchResult, start, goal, blocked, expected) -> None:
    """Assert that ``res`` is a valid optimal answer (cost within 1e-9)."""
    assert isinstance(res, SearchResult)
    path = res.path
    assert isinstance(path, tuple)
    assert path[0] == start and path[-1] == goal
    assert len(set(path)) == len(path), "path revisits a node"
    assert not any(n in blocked for n in path), "path crosses a blocked node"
    costs = []
    for u, v in itertools.pairwise(path):
        nbrs = dict(graph.neighbors(u))
        assert v in nbrs, f"{u!r} -> {v!r} is not an edge"
        costs.append(nbrs[v])
    assert res.cost == math.fsum(costs)
    assert abs(res.cost - expected) <= 1e-9 * max(1.0, abs(expected))
    assert res.expanded >= 0 and res.generated >= 0


# --------------------------------------------------------------------------
# One contract, three ways of solving (parametrised)
# --------------------------------------------------------------------------


def solve_astar(graph, start, goal, blocked=()) -> SearchResult:
    """A* from scratch."""
    return astar(graph, start, goal, blocked=set(blocked))


def solve_lpa(graph, start, goal, blocked=()) -> SearchResult:
    """LPA*: block first, then a single plan."""
    planner = LPAStar(graph, start, goal)
    planner.block(blocked)
    return planner.plan()


def solve_lpa_replanned(graph, start, goal, blocked=()) -> SearchResult:
    """LPA*: plan on the free graph, then block and replan incrementally."""
    planner = LPAStar(graph, start, goal)
    try:
        planner.plan()
    except NoPathFound:
        pass
    planner.block(blocked)
    return planner.plan()


SOLVERS = pytest.mark.parametrize(
    "solve",
    [solve_astar, solve_lpa, solve_lpa_replanned],
    ids=["astar", "lpa", "lpa-replanned"],
)


@SOLVERS
def test_line_graph_exact(solve):
    """A chain has one path; its cost is the fsum of the edges."""
    g = DictGraph([("a", "b", 1.0), ("b", "c", 2.0), ("c", "d", 0.5)])
    res = solve(g, "a", "d")
    assert res.path == ("a", "b", "c", "d")
    assert res.cost == 3.5
    if solve is not solve_lpa_replanned:  # its second plan has nothing to do
        assert res.expanded == 4 and res.generated >= 4


@SOLVERS
def test_prefers_cheaper_route(solve):
    """Of two routes the cheaper one wins, also against a fewer-edge route."""
    g = DictGraph(
        [
            ("s", "a", 1.0),
            ("a", "t", 1.0),
            ("s", "b", 0.5),
            ("b", "c", 0.25),
            ("c", "t", 0.5),
            ("s", "t", 2.5),
        ]
    )
    res = solve(g, "s", "t")
    assert res.path == ("s", "b", "c", "t")
    assert res.cost == 1.25


@SOLVERS
def test_heuristic_guided_exact(solve):
    """An admissible, consistent heuristic table still gives the optimum."""
    edges = [(0, 1, 2.0), (1, 3, 2.0), (0, 2, 1.0), (2, 3, 4.0), (3, 4, 1.0)]
    h = {0: 5.0, 1: 3.0, 2: 5.0, 3: 1.0, 4: 0.0}
    res = solve(DictGraph(edges, h), 0, 4)
    assert res.path == (0, 1, 3, 4)
    assert res.cost == 5.0


@SOLVERS
def test_start_equals_goal(solve):
    """A trivial query returns the one-node path at cost 0."""
    g = DictGraph([("a", "b", 1.0)])
    res = solve(g, "a", "a")
    assert res.path == ("a",)
    assert res.cost == 0.0
    assert res.quantised_cost == 0


@SOLVERS
def test_unreachable_goal_raises_no_path_found(solve):
    """Disconnected goal: NoPathFound with the end points and counters."""
    g = DictGraph([("s", "a", 1.0), ("a", "b", 1.0), ("x", "t", 1.0)])
    with pytest.raises(NoPathFound) as info:
        solve(g, "s", "t")
    exc = info.value
    assert (exc.start, exc.goal) == ("s", "t")
    assert isinstance(exc.expanded, int) and isinstance(exc.generated, int)
    assert "no path" in str(exc)


@SOLVERS
def test_blocked_nodes_can_cut_all_routes(solve):
    """Blocking a cut set makes the goal unreachable; a detour is used before."""
    g = DictGraph([("s", "a", 1.0), ("a", "t", 1.0), ("s", "b", 2.0), ("b", "t", 2.0)])
    res = solve(g, "s", "t", blocked={"a"})
    assert res.path == ("s", "b", "t") and res.cost == 4.0
    with pytest.raises(NoPathFound):
        solve(g, "s", "t", blocked={"a", "b"})


@SOLVERS
@pytest.mark.parametrize("which", ["start", "goal"])
def test_blocked_start_or_goal_is_a_search_error(solve, which):
    """Blocking an end point is a usage error, not 'no path'."""
    g = DictGraph([("s", "a", 1.0), ("a", "t", 1.0)])
    node = "s" if which == "start" else "t"
    with pytest.raises(SearchError, match=which) as info:
        solve(g, "s", "t", blocked={node})
    assert not isinstance(info.value, NoPathFound)


@SOLVERS
def test_result_is_frozen(solve):
    """SearchResult is an immutable value."""
    res = solve(DictGraph([(1, 2, 1.0)]), 1, 2)
    with pytest.raises(FrozenInstanceError):
        res.cost = 0.0  # type: ignore[misc]
    assert res.quantum > 0 and res.quantised_cost > 0


@SOLVERS
@pytest.mark.parametrize("seed", range(4))
def test_random_grid_matches_dijkstra(solve, seed):
    """Random 12^3 grids with 25 % obstacles and random blocked cells."""
    rng = random.Random(seed)
    n = 12
    start, goal = (0, 0, 0), (n - 1, n - 1, n - 1)
    cells = [c for c in itertools.product(range(n), repeat=3) if c not in (start, goal)]
    grid = Grid3D(n, rng.sample(cells, int(0.25 * n**3)))
    free = [c for c in cells if grid.inside(c)]
    blocked = set(rng.sample(free, 60))
    expected = dijkstra(grid, start, goal, blocked)
    assert expected is not None
    check_result(grid, solve(grid, start, goal, blocked), start, goal, blocked, expected)


@SOLVERS
def test_huge_cost_range(solve):
    """Costs from 1e-3 to 1e40: integers far beyond 64 bits stay exact."""
    rng = random.Random(7)
    edges = [(i, i + 1, 1e-3) for i in range(5)]
    edges += [(rng.randrange(30), rng.randrange(30), 10.0 ** rng.uniform(-3, 40))
              for _ in range(120)]
    edges = [(u, v, c) for u, v, c in edges if u != v]
    g = DictGraph(edges)
    bits = []
    for goal in range(1, 30):
        expected = dijkstra(g, 0, goal)
        if expected is None:
            with pytest.raises(NoPathFound):
                solve(g, 0, goal)
        else:
            res = solve(g, 0, goal)
            check_result(g, res, 0, goal, set(), expected)
            bits.append(res.quantised_cost.bit_length())
    assert max(bits) > 64  # beyond the initial g field of A*'s packed keys


@SOLVERS
def test_dead_end_with_infinite_heuristic(solve):
    """h = inf marks a dead end; the search simply never needs it."""
    g = DictGraph(
        [("s", "x", 0.5), ("x", "y", 0.5), ("s", "a", 1.0), ("a", "t", 1.0)],
        h={"x": math.inf, "y": math.inf, "s": 2.0, "a": 1.0},
    )
    res = solve(g, "s", "t")
    assert res.path == ("s", "a", "t") and res.cost == 2.0


# Graphs whose optimal routes tie mathematically but not in float arithmetic.
TIE_GRAPHS = {
    # 0.1 + 0.2 == 0.30000000000000004 != 0.3: the tie is float-broken.
    "point-one-two-three": (
        [("s", "a", 0.1), ("a", "m", 0.2), ("s", "m", 0.3), ("m", "t", 0.7),
         ("s", "b", 0.2), ("b", "m", 0.1), ("m", "c", 0.35), ("c", "t", 0.35)],
        "s", "t",
    ),
    # 1 + sqrt2 vs sqrt2 + 1 along parallel ladders, summed in other orders.
    "sqrt-ladder": (
        [(("L", i), ("L", i + 1), 1.0 if i % 2 else math.sqrt(2)) for i in range(8)]
        + [(("R", i), ("R", i + 1), math.sqrt(2) if i % 2 else 1.0) for i in range(8)]
        + [(("L", i), ("R", i), math.sqrt(3)) for i in range(0, 9, 2)]
        + [("s", ("L", 0), 0.0 + 1e-3), ("s", ("R", 0), 1e-3),
           (("L", 8), "t", 0.1), (("R", 8), "t", 0.1)],
        "s", "t",
    ),
    # Scaled thirds: 0.1 * 3 vs 0.3 vs 0.15 * 2.
    "thirds": (
        [(0, 1, 0.1), (1, 2, 0.1), (2, 3, 0.1), (0, 3, 0.3), (0, 4, 0.15),
         (4, 3, 0.15), (3, 5, 1 / 3), (3, 6, 1 / 6), (6, 5, 1 / 6)],
        0, 5,
    ),
    # The only route has an edge below one ulp: g(3) == g(6) + 1e-17 == g(6)
    # in floats, a zero-cost cycle 6 <-> 3 on which a float trace loops.
    "vanishing-edge": (
        [(3, 4, 0.1), (0, 1, 0.1), (0, 2, 0.1), (3, 6, 1e-17), (4, 7, 0.1),
         (1, 6, 0.1)],
        0, 7,
    ),
    # Edges far below one ulp of the route cost, forming a float-free cycle.
    "tiny-edges": (
        [("s", "a", 1.0), ("a", "b", 1e-17), ("b", "c", 1e-17), ("c", "a", 1e-17),
         ("b", "t", 1.0), ("c", "t", 1.0), ("s", "t", 2.0 + 1e-15)],
        "s", "t",
    ),
}


@SOLVERS
@pytest.mark.parametrize("name", sorted(TIE_GRAPHS))
def test_float_tie_graphs(solve, name):
    """Mathematically tied routes: optimal, valid, and blocking each keeps it so."""
    edges, s, t = TIE_GRAPHS[name]
    g = DictGraph(edges)
    check_result(g, solve(g, s, t), s, t, set(), dijkstra(g, s, t))
    for node in sorted(g.adj, key=repr):
        if node in (s, t):
            continue
        ref = dijkstra(g, s, t, {node})
        if ref is None:
            with pytest.raises(NoPathFound):
                solve(g, s, t, {node})
        else:
            check_result(g, solve(g, s, t, {node}), s, t, {node}, ref)


@SOLVERS
def test_heuristic_inconsistent_by_ulps(solve):
    """A float heuristic a few ulps above consistency is still handled.

    ``h(u)`` is ``c(u, v) + h(v)`` rounded *up* by 3 ulps along the optimal
    chain, so it violates the triangle inequality by a few ulps.
    """
    chain = [("n", i) for i in range(6)]
    costs = [0.1, 0.7, math.sqrt(2), 0.3, 1 / 3]
    h = {chain[-1]: 0.0}
    for i in range(len(costs) - 1, -1, -1):
        val = costs[i] + h[chain[i + 1]]
        for _ in range(3):
            val = math.nextafter(val, math.inf)
        h[chain[i]] = val
    edges = list(zip(chain[:-1], chain[1:], costs, strict=True))
    edges += [(chain[0], ("d", 0), 2.0), (("d", 0), chain[-1], 1.5)]
    h[("d", 0)] = 1.5
    g = DictGraph(edges, h)
    res = solve(g, chain[0], chain[-1])
    check_result(g, res, chain[0], chain[-1], set(), dijkstra(g, chain[0], chain[-1]))
    assert res.path == tuple(chain)


# --------------------------------------------------------------------------
# LPA* across many replanning episodes
# --------------------------------------------------------------------------


def make_grid(seed: int, n: int = 12, density: float = 0.25, scale: float = 1.0):
    """Return (grid, start, goal, free cells) for a seeded random grid."""
    rng = random.Random(seed)
    start, goal = (0, 0, 0), (n - 1, n - 1, n - 1)
    cells = [c for c in itertools.product(range(n), repeat=3) if c not in (start, goal)]
    grid = Grid3D(n, rng.sample(cells, int(density * n**3)), scale)
    return grid, start, goal, [c for c in cells if grid.inside(c)]


def episodes(
    seed: int,
    grid: Grid3D,
    start: Node,
    goal: Node,
    free: list[Node],
    count: int,
) -> Iterable[tuple[str, list[Node]]]:
    """Yield random (action, nodes) episodes; reads the current path via send."""
    rng = random.Random(1000 + seed)
    blocked: set[Node] = set()
    path: tuple[Node, ...] = yield ("plan", [])
    for _ in range(count):
        roll = rng.random()
        inner = [c for c in path if c not in (start, goal)]
        if blocked and roll < 0.3:
            k = rng.randint(1, min(6, len(blocked)))
            nodes = rng.sample(sorted(blocked), k)
            blocked -= set(nodes)
            action = "unblock"
        elif blocked and roll < 0.35:
            nodes = sorted(blocked)
            blocked.clear()
            action = "unblock"
        else:
            nodes = []
            if inner and roll < 0.75:  # on the current path
                nodes += rng.sample(inner, min(len(inner), rng.randint(1, 3)))
            if roll >= 0.55:  # within 2 cells of the path
                near = {
                    (x + dx, y + dy, z + dz)
                    for x, y, z in path
                    for dx, dy, dz in itertools.product(range(-2, 3), repeat=3)
                }
                near_free = sorted(c for c in near if grid.inside(c))
                nodes += rng.sample(near_free, min(len(near_free), rng.randint(1, 8)))
            if roll >= 0.85:  # far away
                nodes += rng.sample(free, 5)
            nodes = [c for c in nodes if c not in (start, goal)]
            blocked |= set(nodes)
            action = "block"
        new_path = yield (action, nodes)
        if new_path is not None:
            path = new_path


def replay(seed: int, grid, start, goal, free, count: int, cross_check=True):
    """Run LPA* over random episodes, checking every one against Dijkstra.

    With ``cross_check`` a fresh A* must also find the same integer cost.
    """
    planner = LPAStar(grid, start, goal)
    gen = episodes(seed, grid, start, goal, free, count)
    action, nodes = next(gen)
    blocked: set[Node] = set()
    path: tuple[Node, ...] = ()
    checked = 0
    while True:
        if action == "block":
            planner.block(nodes)
            blocked |= set(nodes)
        elif action == "unblock":
            planner.unblock(nodes)
            blocked -= set(nodes)
        assert planner.blocked == frozenset(blocked)
        expected = dijkstra(grid, start, goal, blocked)
        if expected is None:
            with pytest.raises(NoPathFound):
                planner.plan()
        else:
            res = planner.plan()
            check_result(grid, res, start, goal, blocked, expected)
            if cross_check:
                fresh = astar(grid, start, goal, blocked=blocked)
                assert fresh.quantised_cost == res.quantised_cost
            path = res.path
        checked += 1
        try:
            action, nodes = gen.send(path)
        except StopIteration:
            return checked


@pytest.mark.parametrize("seed", range(6))
def test_lpa_random_episodes_match_dijkstra(seed):
    """12^3 grids, 25 % obstacles, 30 random block/unblock episodes each."""
    grid, start, goal, free = make_grid(seed)
    assert replay(seed, grid, start, goal, free, 30) == 31


@pytest.mark.parametrize(
    ("scale", "seed"),
    [(0.1, 0), (0.1, 2), (0.1, 3), (0.3, 4), (0.3, 5), (1e-3, 7), (7e5, 8)],
)
def test_lpa_random_episodes_scaled_costs(scale, seed):
    """The same on 10^3 grids with costs scaled so float sums round differently.

    These seeds are among those that break a naive float LPA* (see the
    negative control below).
    """
    grid, start, goal, free = make_grid(seed, n=10, scale=scale)
    assert replay(seed, grid, start, goal, free, 30) == 31


@contextlib.contextmanager
def naive_float_arithmetic() -> Iterator[None]:
    """Patch LPA*'s quantisation out: float costs and heuristic used as is.

    This turns :class:`LPAStar` into a textbook float implementation of the
    very same code (the negative control of the floating-point tests; it
    relies on the private helper ``_cache_cost``).
    """
    with (
        mock.patch.object(search, "_cache_cost", lambda cache, c, inv_q: c),
        mock.patch.object(search, "quantise_heuristic", lambda h, q: h),
    ):
        yield


def test_naive_float_lpa_fails_on_tie_graphs():
    """Negative control: a float LPA* breaks on a hand-made tie graph."""

    def fails(name: str) -> bool:
        edges, s, t = TIE_GRAPHS[name]
        g = DictGraph(edges)
        try:
            for solve in (solve_lpa, solve_lpa_replanned):
                check_result(g, solve(g, s, t), s, t, set(), dijkstra(g, s, t))
        except (AssertionError, SearchError):
            return True
        return False

    with naive_float_arithmetic():
        failures = {name for name in TIE_GRAPHS if fails(name)}
    assert "vanishing-edge" in failures
    assert not any(fails(name) for name in TIE_GRAPHS)


def test_naive_float_lpa_fails_on_these_episodes():
    """Negative control: float arithmetic instead of the integer design fails.

    The very same LPA* code, with the quantisation patched out (float costs
    and heuristic used directly), must break on the episodes above -- wrong
    cost, an inconsistent path trace, or a missing path. This proves that the
    episode tests target the floating-point failure mode.
    """

    class Exhausted(Exception):
        """A (naive) search ran far longer than it possibly should."""

    class BudgetGrid(Grid3D):
        def neighbors(self, node):
            self.calls = getattr(self, "calls", 0) + 1
            if self.calls > 500_000:
                raise Exhausted
            return super().neighbors(node)

    def run(seed: int, scale: float) -> bool:
        grid, start, goal, free = make_grid(seed, n=10, scale=scale)
        grid.__class__ = BudgetGrid
        try:
            replay(seed, grid, start, goal, free, 30, cross_check=False)
        except (AssertionError, SearchError, Exhausted, pytest.fail.Exception):
            return True
        return False

    with naive_float_arithmetic():
        naive_failures = [seed for seed in range(4) if run(seed, 0.1)]
    assert naive_failures  # seeds 0, 2 and 3 at the time of writing
    assert not any(run(seed, 0.1) for seed in range(4))


def test_first_plan_expands_no_more_than_astar():
    """LPA*'s first episode is A*: same path, no more expansions."""
    for seed in range(4):
        grid, start, goal, _ = make_grid(seed)
        a = astar(grid, start, goal)
        lpa = LPAStar(grid, start, goal).plan()
        assert lpa.expanded <= a.expanded
        assert lpa.path == a.path
        assert lpa.quantised_cost == a.quantised_cost


def test_unblock_restores_original_optimum():
    """Block the optimal path, replan, unblock: the original optimum is back."""
    grid, start, goal, _ = make_grid(3)
    planner = LPAStar(grid, start, goal)
    first = planner.plan()
    inner = list(first.path[1:-1])
    planner.block(inner)
    detour = planner.plan()
    assert detour.quantised_cost > first.quantised_cost
    assert not set(detour.path) & set(inner)
    planner.unblock(inner)
    again = planner.plan()
    assert again.quantised_cost == first.quantised_cost
    assert abs(again.cost - first.cost) <= 1e-12
    assert planner.blocked == frozenset()


def test_replan_without_changes_expands_nothing():
    """A second plan() with no change reuses everything."""
    grid, start, goal, _ = make_grid(0)
    planner = LPAStar(grid, start, goal)
    first = planner.plan()
    second = planner.plan()
    assert second.expanded == 0 and second.generated == 0
    assert second.path == first.path and second.cost == first.cost


def test_lpa_counters_accumulate():
    """Per-episode counters add up to the cumulative attributes."""
    grid, start, goal, _ = make_grid(1)
    planner = LPAStar(grid, start, goal)
    results = [planner.plan()]
    planner.block(results[0].path[3:6])
    results.append(planner.plan())
    planner.unblock(results[0].path[4:5])
    results.append(planner.plan())
    assert planner.episodes == 3
    assert planner.total_expanded == sum(r.expanded for r in results)
    assert planner.total_generated == sum(r.generated for r in results)
    assert results[1].expanded > 0


def test_lpa_block_end_points_is_an_error_and_changes_nothing():
    """Blocking start or goal raises SearchError and leaves the planner intact."""
    g = DictGraph([("s", "a", 1.0), ("a", "t", 1.0), ("s", "b", 3.0), ("b", "t", 1.0)])
    planner = LPAStar(g, "s", "t")
    assert planner.plan().cost == 2.0
    for node in ("s", "t"):
        with pytest.raises(SearchError) as info:
            planner.block(["a", node])
        assert not isinstance(info.value, NoPathFound)
    assert planner.blocked == frozenset()
    assert planner.plan().cost == 2.0
    planner.block(["a"])
    assert planner.blocked == frozenset({"a"})
    assert planner.plan().path == ("s", "b", "t")


def test_lpa_no_path_then_unblock():
    """NoPathFound is raised per episode and the planner recovers."""
    g = DictGraph([("s", "a", 1.0), ("a", "t", 1.0), ("s", "b", 3.0), ("b", "t", 1.0)])
    planner = LPAStar(g, "s", "t")
    planner.plan()
    planner.block({"a", "b"})
    with pytest.raises(NoPathFound) as info:
        planner.plan()
    assert info.value.expanded >= 1
    assert (info.value.start, info.value.goal) == ("s", "t")
    planner.unblock(["b", "never-blocked", "b"])
    res = planner.plan()
    assert res.path == ("s", "b", "t") and res.cost == 4.0
    assert planner.episodes == 3


def test_no_path_counters_of_fresh_searches():
    """Exhaustive failed searches count exactly the start's component."""
    g = DictGraph([("s", "a", 1.0), ("a", "b", 1.0), ("x", "t", 1.0)])
    for solve in (solve_astar, solve_lpa):
        with pytest.raises(NoPathFound) as info:
            solve(g, "s", "t")
        assert info.value.expanded == 3
        assert info.value.generated >= 3


def test_lazy_discovery_on_an_infinite_graph():
    """Neither search enumerates nodes: an infinite lattice is fine."""
    walls = {(5, y) for y in range(-3, 4)}
    g = LatticeGraph(walls)
    a = astar(g, (0, 0), (10, 0))
    planner = LPAStar(g, (0, 0), (10, 0))
    res = planner.plan()
    assert res.cost == a.cost == 18.0
    planner.block([(5, 4), (5, -4)])
    assert planner.plan().cost == 20.0
    assert g.calls < 5000


def test_lpa_block_is_idempotent_and_accepts_iterables():
    """Duplicates and re-blocking are harmless; blocked is a frozenset."""
    grid, start, goal, _ = make_grid(2)
    planner = LPAStar(grid, start, goal)
    res = planner.plan()
    cell = res.path[2]
    planner.block(iter([cell, cell]))
    planner.block([cell])
    assert isinstance(planner.blocked, frozenset) and planner.blocked == {cell}
    expected = dijkstra(grid, start, goal, {cell})
    check_result(grid, planner.plan(), start, goal, {cell}, expected)


# --------------------------------------------------------------------------
# Property tests: random small graphs with nasty float costs
# --------------------------------------------------------------------------

NASTY = [0.1, 0.2, 0.3, 0.7, 1 / 3, 2 / 3, math.sqrt(2), math.sqrt(3), 1.0, 1e-17]


@st.composite
def graph_and_ops(draw):
    """A random connected-ish graph on 8 nodes plus block/unblock operations."""
    nodes = list(range(8))
    pairs = list(itertools.combinations(nodes, 2))
    chosen = draw(st.lists(st.sampled_from(pairs), min_size=6, max_size=20, unique=True))
    edges = [(u, v, draw(st.sampled_from(NASTY))) for u, v in chosen]
    ops = draw(
        st.lists(
            st.tuples(st.booleans(), st.lists(st.integers(1, 6), max_size=3)),
            max_size=12,
        )
    )
    exact_h = draw(st.booleans())
    return edges, ops, exact_h


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(graph_and_ops())
def test_property_lpa_equals_dijkstra_after_every_operation(case):
    """LPA* (and A*) agree with Dijkstra after every block/unblock.

    With ``exact_h`` the heuristic is the float distance to the goal itself:
    consistent only up to rounding and full of exact f-ties.
    """
    edges, ops, exact_h = case
    start, goal = 0, 7
    g = DictGraph(edges)
    if exact_h:
        for node in list(g.adj):
            d = dijkstra(g, node, goal)
            g.h[node] = 0.0 if d is None else d
    if start not in g.adj or goal not in g.adj:
        return
    planner = LPAStar(g, start, goal)
    blocked: set[int] = set()
    for is_block, nodes in [(True, [])] + ops:
        if is_block:
            planner.block(nodes)
            blocked |= set(nodes)
        else:
            planner.unblock(nodes)
            blocked -= set(nodes)
        expected = dijkstra(g, start, goal, blocked)
        if expected is None:
            with pytest.raises(NoPathFound):
                planner.plan()
            with pytest.raises(NoPathFound):
                astar(g, start, goal, blocked=blocked)
            continue
        res = planner.plan()
        check_result(g, res, start, goal, blocked, expected)
        assert astar(g, start, goal, blocked=blocked).quantised_cost == res.quantised_cost


# --------------------------------------------------------------------------
# The quantisation itself
# --------------------------------------------------------------------------

floats = st.floats(min_value=1e-9, max_value=1e9, allow_nan=False, allow_infinity=False)


@settings(max_examples=400, deadline=None)
@given(c=floats, hv=floats | st.just(0.0), ulps=st.integers(0, 6), scale=floats)
def test_integer_heuristic_stays_consistent(c, hv, ulps, scale):
    """Lemma: h(u) <= c + h(v) + eps with eps < q gives an integer inequality."""
    q = default_quantum(scale)
    hu = c + hv
    for _ in range(ulps):
        hu = math.nextafter(hu, math.inf)
    eps = Fraction(hu) - Fraction(c) - Fraction(hv)
    assume(eps < Fraction(q))
    assert quantise_heuristic(hu, q) <= quantise_cost(c, q) + quantise_heuristic(hv, q)


@settings(max_examples=300, deadline=None)
@given(c=floats, scale=floats)
def test_quantised_cost_bounds(c, scale):
    """c_int * q - c lies in (q, 2q]; q is a power of two below the scale."""
    q = default_quantum(scale)
    assert math.frexp(q)[0] == 0.5  # power of two
    assert q <= scale * 2.0**-QUANTUM_BITS < 2 * q
    over = Fraction(quantise_cost(c, q)) * Fraction(q) - Fraction(c)
    assert Fraction(q) < over <= 2 * Fraction(q)


def test_quantum_argument_and_errors():
    """User quanta are rounded down to powers of two; bad input is rejected."""
    g = DictGraph([("a", "b", 0.1)])
    planner = LPAStar(g, "a", "b", quantum=3e-10)
    assert planner.quantum == 2.0**-32
    res = astar(g, "a", "b", quantum=3e-10)
    assert res.quantum == 2.0**-32
    assert res.quantised_cost == quantise_cost(0.1, 2.0**-32)
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(SearchError):
            astar(g, "a", "b", quantum=bad)
    assert quantise_heuristic(math.inf, 1.0) == math.inf
    with pytest.raises(SearchError):
        quantise_heuristic(math.nan, 1.0)


def test_default_quantum_is_shared_by_both_algorithms():
    """A* and LPA* pick the same quantum, independent of blocked nodes."""
    grid, start, goal, free = make_grid(5)
    q = LPAStar(grid, start, goal).quantum
    assert astar(grid, start, goal).quantum == q
    assert astar(grid, start, goal, blocked=set(free[:50])).quantum == q
    assert q == default_quantum(max(grid.heuristic(start, goal), 1.0))


def test_graph_protocol_is_structural():
    """Any object with the two methods is a graph (no base class needed)."""
    g: search.Graph = DictGraph([(1, 2, 1.0)])
    assert isinstance(astar(g, 1, 2), SearchResult)



class _HookedGrid:
    """A small 3D grid offering the optional ``quantised_neighbors`` hook."""

    def __init__(self, n: int, blocked: set) -> None:
        self.adj = {}
        offs = [d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)]
        for c in itertools.product(range(n), repeat=3):
            if c in blocked:
                continue
            lst = []
            for d in offs:
                nb = tuple(a + b for a, b in zip(c, d, strict=True))
                if all(0 <= v < n for v in nb) and nb not in blocked:
                    lst.append((nb, math.sqrt(sum(x * x for x in d))))
            self.adj[c] = lst
        self.calls = 0

    def neighbors(self, node):
        return self.adj[node]

    def heuristic(self, node, goal):
        return math.dist(node, goal)

    def quantised_neighbors(self, quantum):
        self.calls += 1
        table = {u: [(v, quantise_cost(c, quantum)) for v, c in lst] for u, lst in self.adj.items()}
        return table.__getitem__


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_quantised_neighbors_hook_gives_the_same_result(seed: int) -> None:
    rng = random.Random(seed)
    cells = list(itertools.product(range(9), repeat=3))
    blocked = set(rng.sample(cells[1:-1], 150))
    hooked = _HookedGrid(9, blocked)

    class Plain:
        neighbors = staticmethod(hooked.neighbors)
        heuristic = staticmethod(hooked.heuristic)

    start, goal = (0, 0, 0), (8, 8, 8)
    a = astar(Plain(), start, goal)
    b = astar(hooked, start, goal)
    assert hooked.calls == 1
    assert (a.path, a.cost, a.quantised_cost, a.expanded, a.generated) == (
        b.path, b.cost, b.quantised_cost, b.expanded, b.generated)


@pytest.mark.parametrize("seed", range(6))
def test_lpa_copy_goes_on_as_a_search_run_from_the_start(seed):
    """LPAStar.copy: after a plan, the copy and the original go their own ways.

    The oracle: a fresh LPA* given the same history (the first plan, then the
    episodes). Every later plan of the original, then of the copy, gives the
    same path, integer cost and counters as its fresh twin. The histories block
    nodes of the current path (so each plan takes entries off the queue) and
    unblock earlier ones, and they differ, so state shared by mistake (the
    queue above all: the original's plans would take the copy's entries) shows.
    """
    grid, start, goal, free = make_grid(seed)
    original = LPAStar(grid, start, goal)
    first = original.plan()
    twin = original.copy()
    for planner, offset in ((original, 0), (twin, 1)):
        rng = random.Random(100 * seed + offset)
        fresh = LPAStar(grid, start, goal)
        ref = fresh.plan()
        assert (ref.path, ref.expanded, ref.generated) == (first.path, first.expanded,
                                                          first.generated)
        path, blocked = ref.path, []
        for k in range(12):
            inner = [c for c in path if c not in (start, goal)]
            nodes = rng.sample(inner, min(2, len(inner))) + rng.sample(free, 2)
            for p in (planner, fresh):
                if k % 3 == 2 and blocked:
                    p.unblock(blocked[:2])
                p.block(nodes)
            if k % 3 == 2:
                blocked = blocked[2:]
            blocked += nodes
            try:
                want = fresh.plan()
            except NoPathFound:
                with pytest.raises(NoPathFound):
                    planner.plan()
                continue
            got = planner.plan()
            assert (got.path, got.quantised_cost, got.expanded, got.generated) == (
                want.path, want.quantised_cost, want.expanded, want.generated)
            path = want.path
        assert planner.blocked == fresh.blocked
        assert (planner.total_expanded, planner.total_generated, planner.episodes) == (
            fresh.total_expanded, fresh.total_generated, fresh.episodes)
    assert original.blocked != twin.blocked  # the histories differed
