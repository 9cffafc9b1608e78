"""Graph search: A* from scratch and Lifelong Planning A* (LPA*) for replanning.

Both searches work on any *graph* object (see :class:`Graph`) that offers

* ``neighbors(node)`` -> iterable of ``(node, cost)`` pairs. The graph is
  undirected (costs are symmetric) and every cost is a finite float > 0;
* ``heuristic(node, goal)`` -> float, admissible and consistent.

Nodes only have to be hashable; they are discovered lazily, so the graph may
be huge or implicit (nothing ever enumerates all nodes).

Optionally a graph may also offer ``quantised_neighbors(quantum)``, returning
a callable ``node -> iterable of (node, c_int)`` with exactly
``c_int = quantise_cost(c, quantum)`` for every edge of ``neighbors``. A*
then skips the per-edge float-to-integer conversion (the same integers, so
the same result; see ``tests/test_search.py``); graphs with few distinct costs
can precompute them. LPA* does not need it.

Algorithms
==========
:func:`astar` is textbook A* (Hart, Nilsson & Raphael 1968) in the style of
networkx's ``astar_path``: a binary heap with lazy deletion (an improved node
is pushed again and stale entries are skipped when popped) and an insertion
counter in every entry so that nodes themselves are never compared. A set of
*blocked* nodes is treated as absent from the graph (membership is tested
once per discovered node). For speed the key ``(f, g, n)`` of an entry is
packed into a single int (exactly order-preserving, see ``_COUNT_BITS``).

:class:`LPAStar` is Lifelong Planning A* (Koenig, Likhachev & Furcy, "Lifelong
Planning A*", Artificial Intelligence 155, 2004), the optimised version of the
paper's Figure 6. Every node has a g-value and a one-step look-ahead value
``rhs(s) = min over neighbours p of g(p) + c(p, s)`` (``rhs(start) = 0``). A
node is *locally consistent* when ``g == rhs``; exactly the inconsistent nodes
are in the priority queue, keyed by ``[min(g, rhs) + h; min(g, rhs)]``
(compared lexicographically). ``ComputeShortestPath`` pops the smallest key
until the goal is consistent and no key is smaller than the goal's key. An
over-consistent node (g > rhs) gets ``g = rhs`` and lowers its neighbours'
rhs; an under-consistent one (g < rhs) gets ``g = inf`` and the neighbours
whose rhs was supported by it recompute their rhs. Blocking a node makes all
of its edges infinitely expensive: its own g and rhs become inf (nothing can
depend on them any more) and the neighbours whose rhs it supported are
recomputed. Unblocking restores the edges: only the node's own rhs can
change (its g is inf, so no neighbour's rhs does). The next
:meth:`LPAStar.plan` then repairs only the part of the search that the
changes affected. Because the arithmetic is exact (below), an rhs recompute
stops at the first neighbour that attains the old rhs (a lower bound).

Counters: ``expanded`` counts queue pops that are processed (the goal's
included; LPA* counts over- and under-consistent expansions alike);
``generated`` counts queue insertions, re-insertions with a new key included.

Tie-breaking (identical in both algorithms, deterministic)
----------------------------------------------------------
1. The queue is ordered lexicographically by ``(f, g, n)``: in A* ``f = g + h``;
   in LPA* the key ``[min(g, rhs) + h; min(g, rhs)]``. Among equal f the
   *smaller* g is expanded first (LPA*'s canonical second key component, on
   which its correctness proof and the path trace below rely), and among
   equal ``(f, g)`` the entry inserted first (FIFO via the counter ``n``).
   LPA*'s first :meth:`~LPAStar.plan` therefore expands exactly the nodes A*
   expands, in the same order.
2. Paths are extracted the same way in both: walk back from the goal, always
   to the neighbour ``p`` minimising ``g(p) + c(p, node)`` among nodes whose g
   is final (A*: expanded nodes; LPA*: nodes with finite g), taking the first
   minimiser in ``graph.neighbors(node)`` order. Every step must satisfy
   ``g(p) + c(p, node) == g(node)``, so g strictly decreases and the walk cannot
   cycle; a visited set guards this anyway and any violation raises
   :class:`~planner.errors.SearchError` instead of looping or capping steps.

Floating-point design: exact integer arithmetic on a quantum
============================================================
LPA* compares float sums that were accumulated along *different* routes: the
test ``g == rhs`` decides whether a node is consistent, and ties between keys
(``1 + sqrt2`` vs ``sqrt2 + 1`` added in other orders, ``0.1 + 0.2`` vs
``0.3``) decide termination and the path trace. With plain floats a node can
look inconsistent by one ulp forever, a tiny edge cost can vanish in a sum
(``g + c == g``, a zero-cost cycle that makes the trace loop), and an outdated
under-consistent node can win a tie it must lose by the key order, sending
the trace through stale g-values. Therefore both searches run entirely on
Python integers:

* The quantum ``q`` [cost units] is a power of two, so ``c / q`` and ``h / q``
  are *exact* float operations (only the exponent changes) and ``floor`` of
  them is exact as well.
* Edge cost: ``c_int = floor(c / q) + 2`` (always >= 2, so there are no
  zero-cost edges, whatever the magnitudes).
* Heuristic: ``h_int(s) = floor(h(s, goal) / q)`` (``h(goal, goal) = 0`` for
  an admissible heuristic, so ``h_int(goal) = 0``).

All g, rhs and key values are then sums of integers, so every comparison is
exact, keys tie only when they are truly equal, and LPA*'s invariants and
proofs (which assume exact arithmetic) hold literally for the integer graph.
Inf (no value) is represented by ``float("inf")``, which compares exactly with
any int. The reported ``cost`` is ``math.fsum`` of the original float edge
costs along the returned path; ``quantised_cost`` is the exact integer cost.

Lemma (the integer heuristic is consistent). Let ``h`` be consistent up to a
float error ``eps < q``: ``h(u) <= c(u, v) + h(v) + eps``. Write ``a = c/q``,
``b = h(v)/q``, ``x = h(u)/q`` (exact reals; the float divisions by a power of
two are exact). Then ``x < a + b + 1``, and since ``a < floor(a) + 1`` and
``b < floor(b) + 1``, ``floor(x) <= x < floor(a) + floor(b) + 3``. Both ends
are integers, hence ``h_int(u) = floor(x) <= floor(a) + 2 + floor(b) =
c_int(u, v) + h_int(v)``. Consistency together with ``h_int(goal) = 0``
implies that ``h_int`` is admissible for the integer costs, so A* and LPA*
are exactly optimal on the integer graph (and A* never reopens a node).
The ``+ 2`` is exactly the slack that absorbs both floors and the few-ulp
float error of the heuristic (e.g. a correctly rounded Euclidean distance
violates the triangle inequality by at most ~1.5 ulp of ``h``; the lazy
Cspace's empty-grid distance, a sum of three rounded products, by a few ulp).

Choice of ``q``. By default ``q`` is the largest power of two not above
``scale * 2**-QUANTUM_BITS`` with ``QUANTUM_BITS = 40`` and ``scale = max(h(start,
goal), cost of the first edge listed for start)`` (both algorithms use the
same rule, independent of the blocked set, so they agree exactly). Effects:

* Heuristic tolerance: ``eps < q ~ 9e-13 * scale``; a few-ulp error of a
  Euclidean ``h`` stays below that while ``h < ~2**10 * scale``.
* Distortion: ``c_int * q - c`` lies in ``(q, 2q]``, so an integer-optimal path
  with ``N`` edges costs at most ``2 * N * q`` (~1.8e-12 * N * scale) more than
  the float optimum. Only paths whose true costs differ by less than that can
  swap; mathematically equal routes made of the same edges (the grid case
  ``1 + sqrt2 + sqrt3`` in any order) get *identical* integer costs.
* Size: integers stay ~2**40 per ``scale``; Python ints never overflow.

Pass ``quantum=`` (rounded down to a power of two) to trade tolerance
against distortion for unusual graphs.
"""

from __future__ import annotations

import math
from collections.abc import Container, Hashable, Iterable
from dataclasses import dataclass
from heapq import heapify, heappop, heappush
from typing import Any, Protocol

from planner.errors import NoPathFound, SearchError

__all__ = [
    "QUANTUM_BITS",
    "Graph",
    "LPAStar",
    "SearchResult",
    "astar",
    "default_quantum",
    "quantise_cost",
    "quantise_heuristic",
]

QUANTUM_BITS = 40
"""Default quantum is ``2**-QUANTUM_BITS`` of the problem's cost scale."""

_INF = float("inf")
# rhs value of a blocked node inside LPAStar (and g value of a blocked node
# inside astar): smaller than every candidate, so a blocked node is never
# improved or recomputed, and it is never equal to ``g + c_int`` (> 0). This
# folds the "is it blocked?" test into the dict lookup the loops do anyway.
_BLOCKED = -1
# Edge-cost quantisation cache limit (graphs with few distinct costs hit it
# every time; graphs with continuous costs stop caching).
_CACHE_LIMIT = 1 << 16


class Graph(Protocol):
    """What the searches need from a graph (undirected, positive costs)."""

    def neighbors(self, node: Any) -> Iterable[tuple[Any, float]]:
        """Return ``(neighbour, cost)`` pairs of ``node``; cost [cost] > 0."""
        ...

    def heuristic(self, node: Any, goal: Any) -> float:
        """Return an admissible, consistent estimate [cost] of node -> goal."""
        ...


@dataclass(frozen=True, slots=True)
class SearchResult:
    """Outcome of one search (one A* call or one LPA* episode).

    Attributes:
        path: Nodes from start to goal, both inclusive.
        cost: Sum [cost] of the graph's float edge costs along ``path``
            (``math.fsum``).
        expanded: Nodes expanded (popped from the queue and processed).
        generated: Queue insertions (including re-insertions with a new key).
        quantised_cost: Exact integer path cost [quanta] the search minimised.
        quantum: Quantum ``q`` [cost] of the integer costs.
    """

    path: tuple[Hashable, ...]
    cost: float
    expanded: int
    generated: int
    quantised_cost: int = 0
    quantum: float = 0.0


def default_quantum(scale: float) -> float:
    """Return the default quantum for a problem of the given cost scale.

    Args:
        scale: Typical cost [cost] (e.g. an edge cost or a start-goal
            distance). Non-positive or non-finite values mean 1.

    Returns:
        The largest power of two not above ``scale * 2**-QUANTUM_BITS`` [cost].
    """
    if not (0.0 < scale < _INF):
        scale = 1.0
    return math.ldexp(1.0, math.frexp(scale)[1] - 1 - QUANTUM_BITS)


def _power_of_two_below(quantum: float) -> float:
    """Round a user quantum down to a power of two (exact divisions)."""
    if not (0.0 < quantum < _INF):
        raise SearchError(f"quantum must be a finite float > 0, got {quantum!r}")
    return math.ldexp(1.0, math.frexp(quantum)[1] - 1)


def _new_blocks(nodes: Iterable[Hashable], blocked: set[Hashable], start: Hashable,
                goal: Hashable) -> list[Hashable]:
    """The nodes not blocked yet, once each, added to ``blocked``.

    Raises:
        SearchError: If they contain the start or the goal (nothing is blocked then).
    """
    new = [n for n in dict.fromkeys(nodes) if n not in blocked]
    for n in new:
        if n == start:
            raise SearchError(f"cannot block the start node {n!r}")
        if n == goal:
            raise SearchError(f"cannot block the goal node {n!r}")
    blocked.update(new)
    return new


def _resolve_quantum(
    graph: Graph, start: Hashable, goal: Hashable, quantum: float | None
) -> float:
    """Return the (power-of-two) quantum used for one search problem."""
    if quantum is not None:
        return _power_of_two_below(float(quantum))
    scale = 0.0 if start == goal else float(graph.heuristic(start, goal))
    for _, cost in graph.neighbors(start):
        scale = max(scale, float(cost))
        break
    return default_quantum(scale)


def quantise_cost(cost: float, quantum: float) -> int:
    """Return the integer edge cost ``floor(cost / quantum) + 2`` [quanta].

    Args:
        cost: Float edge cost [cost], finite and > 0.
        quantum: Power-of-two quantum [cost].

    Returns:
        The integer cost, always >= 2.
    """
    return math.floor(cost / quantum) + 2


def quantise_heuristic(h: float, quantum: float) -> int | float:
    """Return the integer heuristic ``floor(h / quantum)`` [quanta].

    Args:
        h: Float heuristic value [cost]; ``inf`` (dead end) stays ``inf``.
        quantum: Power-of-two quantum [cost].

    Returns:
        The integer heuristic, or ``inf``.

    Raises:
        SearchError: If ``h`` is NaN or ``-inf``.
    """
    x = h / quantum
    if x == _INF:
        return _INF
    if x != x or x == -_INF:
        raise SearchError(f"heuristic returned {h!r}")
    return math.floor(x)


def _cache_cost(cache: dict[float, int], cost: float, inv_q: float) -> int:
    """Quantise a cost (``inv_q = 1 / q`` exactly) and memoise it."""
    qc = math.floor(cost * inv_q) + 2
    if len(cache) < _CACHE_LIMIT:
        cache[cost] = qc
    return qc


def _trace_back(
    graph: Graph,
    start: Hashable,
    goal: Hashable,
    g: dict[Hashable, int],
    cache: dict[float, int],
    inv_q: float,
) -> tuple[tuple[Hashable, ...], list[float]]:
    """Walk from the goal to the start along g-minimising predecessors.

    Args:
        graph: The searched graph.
        start: Start node.
        goal: Goal node (must have a final g-value).
        g: Final g-values [quanta]; absent nodes are skipped.
        cache: Edge-cost quantisation cache.
        inv_q: ``1 / quantum`` (exact).

    Returns:
        The path from start to goal and its float edge costs [cost].

    Raises:
        SearchError: If the g-values are inconsistent (internal error).
    """
    neighbors = graph.neighbors
    qget = cache.get
    node = goal
    path = [goal]
    costs: list[float] = []
    seen = {goal}
    while node != start:
        best: Hashable = None
        best_val: int | float = _INF
        best_cost = 0.0
        for p, c in neighbors(node):
            gp = g.get(p)
            if gp is None:
                continue
            qc = qget(c)
            if qc is None:
                qc = _cache_cost(cache, c, inv_q)
            val = gp + qc
            if val < best_val:
                best, best_val, best_cost = p, val, c
        if best_val != g[node] or best in seen:
            raise SearchError(
                f"internal error: inconsistent g-values while tracing the path "
                f"back at {node!r} (g={g[node]}, best predecessor value "
                f"{best_val})"
            )
        seen.add(best)
        path.append(best)
        costs.append(best_cost)
        node = best
    path.reverse()
    costs.reverse()
    return tuple(path), costs


# A* packs its queue key (f, g, n) into one int ``f << (G + C) | g << C | n``
# (C = _COUNT_BITS, G = current g-field width): comparing ints is much cheaper
# than comparing tuples, and the order is exactly the lexicographic one as
# long as 0 <= g < 2**G and 0 <= n < 2**C (2**40 insertions would not fit in
# memory anyway). Should some g reach 2**G, the field is widened and all keys
# are re-encoded (an order-preserving map, so the heap stays valid).
_COUNT_BITS = 40
_COUNT_MASK = (1 << _COUNT_BITS) - 1
_G_BITS = 64
# Default of ``g.get`` for unseen nodes in astar: larger than any possible
# g-value (float costs are < 2**1024 and q >= 2**-1074, so an edge is < 2**2100
# quanta).
_ABSENT = 1 << 4096


def _repack(heap: list[int], gbits: int, g: int) -> tuple[int, int, list[int]]:
    """Widen the g field of packed A* keys so that ``g`` fits."""
    new_bits = max(2 * gbits, g.bit_length() + 8)
    old_shift = gbits + _COUNT_BITS
    new_shift = new_bits + _COUNT_BITS
    low = (1 << old_shift) - 1
    heap = [((k >> old_shift) << new_shift) | (k & low) for k in heap]
    return new_bits, new_shift, heap


def astar(
    graph: Graph,
    start: Hashable,
    goal: Hashable,
    *,
    blocked: Container[Hashable] = (),
    quantum: float | None = None,
) -> SearchResult:
    """Find a least-cost path with A*, treating ``blocked`` nodes as absent.

    Args:
        graph: Undirected graph with ``neighbors`` and ``heuristic``.
        start: Start node.
        goal: Goal node.
        blocked: Nodes to ignore (anything supporting ``in``).
        quantum: Integer-cost quantum [cost]; default
            :func:`default_quantum` of the problem scale (see module docs).

    Returns:
        The optimal path, its float cost and the search counters.

    Raises:
        SearchError: If the start or the goal is blocked.
        NoPathFound: If the goal is unreachable.
    """
    if start in blocked:
        raise SearchError(f"start node {start!r} is blocked")
    if goal in blocked:
        raise SearchError(f"goal node {goal!r} is blocked")
    q = _resolve_quantum(graph, start, goal, quantum)
    inv_q = 1.0 / q  # exact: q is a power of two
    neighbors = graph.neighbors
    hook = getattr(graph, "quantised_neighbors", None)
    qneighbors = hook(q) if hook is not None else None
    qmode = qneighbors is not None
    heuristic = graph.heuristic
    cache: dict[float, int] = {}
    qget = cache.get
    floor = math.floor
    h0 = quantise_heuristic(heuristic(start, goal), q)
    if h0 == _INF:
        raise NoPathFound(start, goal, 0, 0)
    hcache: dict[Hashable, int] = {start: h0}
    g: dict[Hashable, int] = {start: 0}
    gget = g.get
    absent = _ABSENT
    closed: dict[Hashable, int] = {}
    # Heap entries are single ints packing the key (f, g, n) (see the note at
    # _COUNT_BITS); entry n's node and g-value are nodes[n] and gs[n].
    gbits = _G_BITS
    shift = gbits + _COUNT_BITS
    glimit = 1 << gbits
    heap = [h0 << shift]
    nodes: list[Hashable] = [start]
    gs: list[int] = [0]
    append_node = nodes.append
    append_g = gs.append
    push = heappush
    pop = heappop
    cbits = _COUNT_BITS
    cmask = _COUNT_MASK
    count = 0
    expanded = 0
    while heap:
        i = pop(heap) & cmask
        u = nodes[i]
        gu = gs[i]
        if gu != g[u]:  # stale: a cheaper entry for u was pushed later
            continue
        closed[u] = gu
        expanded += 1
        if u == goal:
            break
        for v, c in (qneighbors(u) if qmode else neighbors(u)):
            gv = gget(v, absent)
            if gv <= gu:  # c_int > 0: no improvement (also: blocked)
                continue
            if qmode:  # the graph gave the integer cost itself
                qc = c
            else:
                qc = qget(c)
                if qc is None:
                    qc = _cache_cost(cache, c, inv_q)
            ng = gu + qc
            if ng >= gv:
                continue
            if gv is absent:  # first sight of v
                if v in blocked:
                    g[v] = _BLOCKED
                    continue
                try:
                    hv = floor(heuristic(v, goal) * inv_q)
                except (OverflowError, ValueError):  # inf: dead end; nan
                    quantise_heuristic(heuristic(v, goal), q)  # raises on nan
                    g[v] = _BLOCKED
                    continue
                hcache[v] = hv
                if ng >= glimit:  # widen the g field of the packed keys
                    gbits, shift, heap = _repack(heap, gbits, ng)
                    glimit = 1 << gbits
            else:  # an improvement: ng < gv < glimit
                hv = hcache[v]
            g[v] = ng
            count += 1
            append_node(v)
            append_g(ng)
            push(heap, ((ng + hv) << shift) | (ng << cbits) | count)
    else:
        raise NoPathFound(start, goal, expanded, count + 1)
    generated = count + 1
    path, costs = _trace_back(graph, start, goal, closed, cache, inv_q)
    return SearchResult(
        path=path,
        cost=math.fsum(costs),
        expanded=expanded,
        generated=generated,
        quantised_cost=closed[goal],
        quantum=q,
    )


class LPAStar:
    """Lifelong Planning A*: repeated searches that reuse previous effort.

    Create it once, call :meth:`plan`, then change the graph with
    :meth:`block` / :meth:`unblock` and call :meth:`plan` again; only the
    part of the search affected by the changes is redone.

    Attributes:
        total_expanded: Expansions over all :meth:`plan` calls.
        total_generated: Queue insertions over all calls (including those
            made by :meth:`block` / :meth:`unblock`).
        episodes: Number of :meth:`plan` calls (successful or not).
    """

    def __init__(
        self,
        graph: Graph,
        start: Hashable,
        goal: Hashable,
        *,
        quantum: float | None = None,
    ) -> None:
        """Set up the search (no expansion happens before :meth:`plan`).

        Args:
            graph: Undirected graph with ``neighbors`` and ``heuristic``.
            start: Start node (never blockable).
            goal: Goal node (never blockable).
            quantum: Integer-cost quantum [cost]; default
                :func:`default_quantum` of the problem scale.
        """
        self._graph = graph
        self._start = start
        self._goal = goal
        self._quantum = _resolve_quantum(graph, start, goal, quantum)
        self._inv_q = 1.0 / self._quantum
        self._g: dict[Hashable, int] = {}
        self._rhs: dict[Hashable, int] = {start: 0}
        self._h: dict[Hashable, int | float] = {}
        self._cache: dict[float, int] = {}
        self._open: dict[Hashable, tuple[Any, int, int, Hashable]] = {}
        self._heap: list[tuple[Any, int, int, Hashable]] = []
        self._count = 0
        self._blocked: set[Hashable] = set()
        self._pending_generated = 0
        self.total_expanded = 0
        self.total_generated = 0
        self.episodes = 0
        self._update_vertex(start)

    def copy(self) -> LPAStar:
        """An independent copy of the search state (the graph is shared, not copied).

        The copy and the original go on separately: the same blocks and plans
        give both the same paths and counters as a search that had been run
        with them from the start.
        """
        twin = object.__new__(LPAStar)
        twin.__dict__.update(self.__dict__)
        for name in ("_g", "_rhs", "_h", "_cache", "_open"):
            setattr(twin, name, dict(getattr(self, name)))
        twin._heap = list(self._heap)
        twin._blocked = set(self._blocked)
        return twin

    # ------------------------------------------------------------ properties
    @property
    def graph(self) -> Graph:
        """The searched graph."""
        return self._graph

    @property
    def start(self) -> Hashable:
        """Start node."""
        return self._start

    @property
    def goal(self) -> Hashable:
        """Goal node."""
        return self._goal

    @property
    def quantum(self) -> float:
        """Quantum [cost] of the internal integer costs (a power of two)."""
        return self._quantum

    @property
    def blocked(self) -> frozenset[Hashable]:
        """Currently blocked nodes (a snapshot)."""
        return frozenset(self._blocked)

    # --------------------------------------------------------------- helpers
    def _heuristic(self, node: Hashable) -> int | float:
        """Return the (cached) integer heuristic of ``node`` [quanta]."""
        h = self._h.get(node)
        if h is None:
            h = self._h[node] = quantise_heuristic(
                self._graph.heuristic(node, self._goal), self._quantum
            )
        return h

    def _qcost(self, cost: float) -> int:
        """Return the integer cost [quanta] of a float edge cost."""
        qc = self._cache.get(cost)
        if qc is None:
            qc = _cache_cost(self._cache, cost, self._inv_q)
        return qc

    def _best_rhs(self, node: Hashable, bound: int | float = -1) -> int | float:
        """Return ``min over neighbours p of g(p) + c(p, node)`` (or inf).

        Args:
            node: Node whose rhs is recomputed.
            bound: Known lower bound of the result [quanta]; the scan stops
                as soon as it is attained.
        """
        g = self._g
        best: int | float = _INF
        for p, c in self._graph.neighbors(node):
            gp = g.get(p)
            if gp is not None and gp < best:
                val = gp + self._qcost(c)
                if val < best:
                    best = val
                    if val == bound:
                        break
        return best

    def _set_rhs(self, node: Hashable, value: int | float) -> None:
        """Store rhs (absent means inf) and requeue the node if needed."""
        if value == _INF:
            self._rhs.pop(node, None)
        else:
            self._rhs[node] = value
        self._update_vertex(node)

    def _update_vertex(self, node: Hashable) -> None:
        """Put ``node`` in the queue iff it is locally inconsistent."""
        gv = self._g.get(node, _INF)
        rv = self._rhs.get(node, _INF)
        if gv == rv:
            self._open.pop(node, None)
            return
        m = gv if gv < rv else rv
        entry = self._open.get(node)
        if entry is not None and entry[1] == m:
            return  # same key (h is fixed): keep the FIFO position
        self._count += 1
        entry = (m + self._heuristic(node), m, self._count, node)
        self._open[node] = entry
        heappush(self._heap, entry)
        self._pending_generated += 1

    # ------------------------------------------------------------ changes
    def block(self, nodes: Iterable[Hashable]) -> None:
        """Remove nodes from the graph (their edges become infinitely costly).

        Args:
            nodes: Nodes to block (an iterable of nodes; already blocked ones
                are ignored).

        Raises:
            SearchError: If ``nodes`` contains the start or the goal (nothing
                is blocked then).
        """
        new = _new_blocks(nodes, self._blocked, self._start, self._goal)
        g, rhs, open_ = self._g, self._rhs, self._open
        supports = []
        for b in new:
            gb = g.pop(b, None)
            rhs[b] = _BLOCKED
            open_.pop(b, None)
            if gb is not None:
                supports.append((b, gb))
        # A neighbour whose rhs came through a now-blocked node recomputes it.
        for b, gb in supports:
            for v, c in self._graph.neighbors(b):
                rv = rhs.get(v)
                if rv is not None and rv == gb + self._qcost(c):
                    best = self._best_rhs(v, rv)  # rv: a lower bound
                    if best != rv:
                        self._set_rhs(v, best)

    def unblock(self, nodes: Iterable[Hashable]) -> None:
        """Restore previously blocked nodes (unknown or free ones are ignored).

        Args:
            nodes: Nodes to restore.
        """
        new = [n for n in dict.fromkeys(nodes) if n in self._blocked]
        self._blocked.difference_update(new)
        rhs = self._rhs
        for b in new:
            del rhs[b]
        # g(b) is inf, so only b's own rhs changes.
        for b in new:
            self._set_rhs(b, self._best_rhs(b))

    def remove_edges(self, edges: Iterable[tuple[Hashable, Hashable, float]]) -> None:
        """Tell the search that edges are gone (their cost became infinite).

        The graph must no longer list them when this is called (a lazily
        certified graph drops an edge whose certificate failed). An end whose
        rhs came through the other end recomputes it.

        Args:
            edges: ``(u, v, cost)`` of each removed edge, the cost it had [cost].
        """
        g, rhs = self._g, self._rhs
        for u, v, c in edges:
            for x, y in ((u, v), (v, u)):
                if x == self._start or x in self._blocked:
                    continue
                rx, gy = rhs.get(x), g.get(y)
                if rx is not None and gy is not None and rx == gy + self._qcost(c):
                    best = self._best_rhs(x, rx)
                    if best != rx:
                        self._set_rhs(x, best)

    # --------------------------------------------------------------- search
    def plan(self) -> SearchResult:
        """Compute a least-cost path for the current graph, reusing work.

        Returns:
            The optimal path, its float cost and this episode's counters
            (generated includes insertions made by block/unblock since the
            previous call).

        Raises:
            NoPathFound: If the goal is currently unreachable (the planner
                stays usable; unblock nodes and plan again).
        """
        self.episodes += 1
        if len(self._heap) > 4 * len(self._open) + 1024:
            self._heap = list(self._open.values())  # drop stale entries
            heapify(self._heap)
        expanded, generated = self._compute_shortest_path()
        generated += self._pending_generated
        self._pending_generated = 0
        self.total_expanded += expanded
        self.total_generated += generated
        gg = self._g.get(self._goal)
        if gg is None:
            raise NoPathFound(self._start, self._goal, expanded, generated)
        path, costs = _trace_back(
            self._graph, self._start, self._goal, self._g, self._cache, self._inv_q
        )
        return SearchResult(
            path=path,
            cost=math.fsum(costs),
            expanded=expanded,
            generated=generated,
            quantised_cost=gg,
            quantum=self._quantum,
        )

    def _compute_shortest_path(self) -> tuple[int, int]:
        """Run LPA*'s ComputeShortestPath; return (expanded, generated)."""
        heap, open_ = self._heap, self._open
        oget, opop = open_.get, open_.pop
        g, rhs, hcache, cache = self._g, self._rhs, self._h, self._cache
        gget, rget, hget, qget = g.get, rhs.get, hcache.get, cache.get
        neighbors = self._graph.neighbors
        heuristic = self._graph.heuristic
        goal = self._goal
        hgoal = self._heuristic(goal)
        q, inv_q = self._quantum, self._inv_q
        push, pop = heappush, heappop
        absent = _ABSENT  # g / rhs of a node without one (= inf), an int
        count = self._count
        expanded = 0
        generated = 0
        while True:
            while heap:  # lazy deletion: skip superseded entries
                top = heap[0]
                if oget(top[3]) is top:
                    break
                pop(heap)
            else:
                break  # queue empty: every node is consistent
            gg = gget(goal, absent)
            if gg is not absent and gg == rget(goal):
                k1 = top[0]
                gk1 = gg + hgoal
                if k1 > gk1 or (k1 == gk1 and top[1] >= gg):
                    break  # TopKey >= CalculateKey(goal), goal consistent
            pop(heap)
            u = top[3]
            del open_[u]
            expanded += 1
            gu = gget(u, absent)
            ru = rget(u, absent)
            if gu > ru:  # over-consistent: settle u, lower neighbours' rhs
                g[u] = ru
                for v, c in neighbors(u):
                    rv = rget(v, absent)
                    if rv <= ru:
                        continue  # c_int > 0: no improvement (also: blocked)
                    qc = qget(c)
                    if qc is None:
                        qc = _cache_cost(cache, c, inv_q)
                    nr = ru + qc
                    if nr >= rv:
                        continue
                    rhs[v] = nr
                    gv = gget(v, absent)
                    if gv == nr:
                        opop(v, None)
                        continue
                    m = gv if gv < nr else nr
                    entry = oget(v)
                    if entry is not None and entry[1] == m:
                        continue  # key unchanged
                    hv = hget(v)
                    if hv is None:
                        hv = hcache[v] = quantise_heuristic(heuristic(v, goal), q)
                    count += 1
                    entry = (m + hv, m, count, v)
                    open_[v] = entry
                    push(heap, entry)
                    generated += 1
            else:  # under-consistent: forget g(u), fix rhs it supported
                del g[u]
                for v, c in neighbors(u):
                    rv = rget(v, _BLOCKED)
                    if rv <= gu:
                        continue  # cannot be g(u) + c_int > g(u)
                    qc = qget(c)
                    if qc is None:
                        qc = _cache_cost(cache, c, inv_q)
                    if rv != gu + qc:
                        continue  # v's rhs does not depend on u
                    # Recompute rhs(v). The old rhs(v) is a lower bound of
                    # the new one (only g(u) grew), so an equally good
                    # alternative support ends the scan with nothing to do.
                    best = absent
                    for p, cp in neighbors(v):
                        gp = gget(p, absent)
                        if gp < best:
                            qp = qget(cp)
                            if qp is None:
                                qp = _cache_cost(cache, cp, inv_q)
                            gp += qp
                            if gp < best:
                                best = gp
                                if gp == rv:
                                    break
                    if best == rv:
                        continue
                    if best is absent:
                        del rhs[v]
                    else:
                        rhs[v] = best
                    gv = gget(v, absent)
                    if gv == best:
                        opop(v, None)
                        continue
                    m = gv if gv < best else best
                    entry = oget(v)
                    if entry is not None and entry[1] == m:
                        continue
                    hv = hget(v)
                    if hv is None:
                        hv = hcache[v] = quantise_heuristic(heuristic(v, goal), q)
                    count += 1
                    entry = (m + hv, m, count, v)
                    open_[v] = entry
                    push(heap, entry)
                    generated += 1
                if ru is not absent:  # u itself: g = inf now, rhs unchanged
                    count += 1
                    entry = (ru + hcache[u], ru, count, u)
                    open_[u] = entry
                    push(heap, entry)
                    generated += 1
        self._count = count
        return expanded, generated
