"""LPA* on a full Cspace, compiled: :class:`planner.search.LPAStar`'s search, machine code.

:class:`CompiledLPAStar` runs the same Lifelong Planning A* as
:class:`planner.search.LPAStar` on an :class:`~planner.cspace.graph.ArmCspace`:
the same integer costs (``floor(c / q) + 2`` per edge, ``floor(h / q)`` for the
heuristic, the same quantum), the same queue order (smallest key, then smallest
g, then first in), the same neighbour order (the Cspace's compressed rows, the
order of ``neighbors``), so the same paths, costs and counters (expanded,
generated, in total), episode by episode. It reads the graph's arrays
instead of asking ``neighbors`` node by node, and keeps g, rhs and the queue
in arrays. ``tests/test_cspace_search.py`` checks it against ``LPAStar`` on
random block sequences, and the planner's results (Table II's counters among
them) are unchanged.

It offers what the planner's phases use: :meth:`plan`, :meth:`block`,
:meth:`copy`, and the counters. :func:`compiled_lpa` gives one where it
applies (a full Cspace, the compiled kernels on, integer costs that fit
64 bits), else None, and the caller keeps ``LPAStar``.

A lazy Cspace whose nodes are all in (:attr:`planner.cspace.lazy.LazyCspace.filled`
or :attr:`~planner.cspace.lazy.LazyCspace.whole`) has the same compressed rows of
its optimistic edges (:meth:`~planner.cspace.lazy.LazyCspace.compiled_graph`); the search then takes
the lazy Cspace's heuristic per row, starts with the edges whose certificate
failed already gone, and :meth:`CompiledLPAStar.remove_edges` is
``LPAStar.remove_edges`` for the ones LazySP finds later (each copy keeps its
own edge costs). A lazy Cspace evaluated node by node has no such rows;
:func:`compiled_lpa` gives its own compiled LPA* for it
(:class:`planner.cspace.lazy_lpa.CompiledLazyLPAStar`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from planner.errors import NoPathFound, SearchError
from planner.search import SearchResult, _new_blocks, _resolve_quantum

__all__ = ["CompiledLPAStar", "CompiledSearch", "compiled_lpa"]

Node = tuple[int, int, int]

#: g / rhs of a node without one (:mod:`planner.cspace.search_kernels`' ``ABSENT``).
ABSENT = 1 << 62
#: Largest integer cost or heuristic the compiled search takes [quanta].
LIMIT = 1 << 52
#: The queue is rebuilt from its live entries when it holds more than four per queued
#: node plus this many (as ``LPAStar``'s; the order of the entries stays).
COMPACT_SLACK = 1024


def _kernels() -> Any:
    """The compiled loops (:mod:`planner.cspace.search_kernels`), loaded on first use."""
    from planner.cspace import search_kernels

    return search_kernels


def compiled_lpa(cs: object, start: Node, goal: Node) -> Any:
    """A compiled LPA* for this search, or None where ``LPAStar`` must do it.

    A :class:`CompiledLPAStar` on a full Cspace, or on a lazy one with every
    node in (filled or whole), searched on its rows; on a lazy Cspace evaluated
    node by node, a :class:`planner.cspace.lazy_lpa.CompiledLazyLPAStar`. None
    for a start or goal that is not one of its nodes (not a grid node, for the
    node-by-node one), the NumPy kernels (``SSVPLAN_KERNELS=numpy``), or
    integer costs beyond :data:`LIMIT`.
    """
    from planner.ssv.batch import kernel_backend

    if kernel_backend() != "numba":
        return None
    if getattr(cs, "lazy", False) and not getattr(cs, "at_once", True):  # node by node
        from planner.cspace.lazy_lpa import compiled_lazy_lpa

        return compiled_lazy_lpa(cs, start, goal)
    if getattr(cs, "lazy", False):  # filled or whole: its rows
        make = getattr(cs, "compiled_graph", None)
        cs = None if make is None else make()
    if (cs is None or not hasattr(cs, "_adj_start") or start not in cs._index
            or goal not in cs._index):
        return None
    lpa = CompiledLPAStar(cs, start, goal)
    return lpa if lpa.fits else None


class CompiledSearch:
    """What the compiled LPA*s share: their graph, quantum, blocked nodes and queue.

    The queue is a binary heap of rows ``(k1, k2, count, node)`` in ``_heap``
    (``_size`` in use), a node's live entry its ``count`` in ``_open_c``, and
    ``_st`` = (count, generated outside a search, queued nodes).
    """

    _graph: Any
    _quantum: float
    _blocked: set
    _heap: np.ndarray
    _size: np.ndarray
    _st: np.ndarray
    _open_c: np.ndarray
    _g: np.ndarray
    _gi: int
    _start: Node
    _goal: Node
    total_expanded: int
    total_generated: int

    @property
    def graph(self) -> Any:
        """The searched graph."""
        return self._graph

    @property
    def quantum(self) -> float:
        """Quantum [cost] of the internal integer costs (a power of two)."""
        return self._quantum

    @property
    def blocked(self) -> frozenset[Node]:
        """Currently blocked nodes (a snapshot)."""
        return frozenset(self._blocked)

    def _end_episode(self, expanded: int, generated: int) -> tuple[int, int]:
        """A plan's counters in: the generated count with ``block``'s, and g of the goal.

        Returns:
            ``(generated, g_goal)`` [-, quanta].

        Raises:
            NoPathFound: If the goal has no g (no path).
        """
        generated += int(self._st[1])
        self._st[1] = 0
        self.total_expanded += expanded
        self.total_generated += generated
        gg = int(self._g[self._gi])
        if gg == ABSENT:
            raise NoPathFound(self._start, self._goal, expanded, generated)
        return generated, gg

    def _compact(self, slack: int) -> None:
        """Drop the queue's stale entries when it holds more than 4 per queued node + slack.

        As ``LPAStar.plan`` rebuilds its heap: the live entries, in key order (a
        sorted array is a heap, and the keys are unique, their counts), so the
        entries come off in the same order.
        """
        if self._size[0] <= 4 * self._st[2] + slack:
            return
        live = self._heap[:self._size[0]]
        live = live[self._open_c[live[:, 3]] == live[:, 2]]
        self._heap[:len(live)] = live[np.lexsort((live[:, 2], live[:, 1], live[:, 0]))]
        self._size[0] = len(live)


class CompiledLPAStar(CompiledSearch):
    """:class:`planner.search.LPAStar` on a full Cspace, compiled (see the module docstring).

    Args:
        cs: The arm's full Cspace, or a lazy one's compressed rows
            (:meth:`planner.cspace.lazy.LazyCspace.compiled_graph`).
        start: Start node (never blockable).
        goal: Goal node (never blockable).
        quantum: Integer-cost quantum [cost]; default as ``LPAStar``'s.

    Attributes:
        total_expanded: Expansions over all :meth:`plan` calls.
        total_generated: Queue insertions over all calls (with those of :meth:`block`).
        episodes: Number of :meth:`plan` calls.
        fits: Whether the integer costs and heuristic fit (below :data:`LIMIT`);
            :meth:`plan` refuses otherwise.
    """

    def __init__(self, cs: Any, start: Node, goal: Node, *, quantum: float | None = None) -> None:
        """Index the graph's integer costs and heuristic; put the start in the queue."""
        self._graph = cs
        self._start, self._goal = start, goal
        self._quantum = _resolve_quantum(cs, start, goal, quantum)
        inv_q = 1.0 / self._quantum
        # quantise_cost and quantise_heuristic, in floats until they are known to fit
        cf = np.floor(np.asarray(cs._adj_cost, dtype=float) * inv_q) + 2
        nodes = np.asarray(cs.nodes, dtype=np.int64)
        rows_h = getattr(cs, "heuristic_rows", None)  # a lazy Cspace's own heuristic
        if rows_h is not None:
            hf = np.floor(rows_h(goal) / self._quantum)
        else:
            gi = np.asarray(goal, dtype=np.int64)
            d2 = ((nodes - gi) ** 2).sum(axis=1).astype(float)
            hf = np.floor(cs.grid.resolution * np.sqrt(d2) / self._quantum)
        self.fits = bool(np.isfinite(cf).all() and np.isfinite(hf).all()
                         and (not cf.size or cf.max() < LIMIT)
                         and (not hf.size or hf.max() < LIMIT))
        n = len(nodes)
        self._lazy = bool(getattr(cs, "lazy", False))
        cost = cf.astype(np.int64) if self.fits else np.zeros(len(cf), dtype=np.int64)
        if self._lazy:  # the edges whose certificate failed already: gone
            cost[cs.failed_entries()] = ABSENT
        self._adj = (np.ascontiguousarray(cs._adj_start, dtype=np.int64),
                     np.ascontiguousarray(cs._adj_rows, dtype=np.int64), cost)
        self._h = hf.astype(np.int64) if self.fits else np.zeros(n, dtype=np.int64)
        self._si, self._gi = cs._index[start], cs._index[goal]
        self._g = np.full(n, ABSENT, dtype=np.int64)
        self._rhs = np.full(n, ABSENT, dtype=np.int64)
        self._rhs[self._si] = 0
        self._open_m = np.zeros(n, dtype=np.int64)
        self._open_c = np.full(n, -1, dtype=np.int64)
        self._heap = np.empty((max(1024, 4 * n), 4), dtype=np.int64)
        self._size = np.zeros(1, dtype=np.int64)
        self._st = np.zeros(3, dtype=np.int64)  # count, pending generated, open nodes
        self._blocked: set[Node] = set()
        self.total_expanded = 0
        self.total_generated = 0
        self.episodes = 0
        if self.fits:
            k = _kernels()
            self._heap = k.update_vertex(self._si, self._g, self._rhs, self._h, self._open_m,
                                         self._open_c, self._heap, self._size, self._st)

    def copy(self) -> CompiledLPAStar:
        """An independent copy of the search state (the graph shared)."""
        twin = object.__new__(CompiledLPAStar)
        twin.__dict__.update(self.__dict__)
        for name in ("_g", "_rhs", "_open_m", "_open_c", "_heap", "_size", "_st"):
            setattr(twin, name, getattr(self, name).copy())
        if self._lazy:  # its own edge costs: each copy learns of removed edges itself
            twin._adj = (*self._adj[:2], self._adj[2].copy())
        twin._blocked = set(self._blocked)
        return twin

    def remove_edges(self, edges: Iterable[tuple[Node, Node, float]]) -> None:
        """:meth:`planner.search.LPAStar.remove_edges` (a lazy Cspace's failed certificates).

        Args:
            edges: ``(u, v, cost)`` of each removed edge, the cost it had [cost].

        Raises:
            SearchError: On a full Cspace, whose edges are all certified.
        """
        if not self._lazy:
            raise SearchError("CompiledLPAStar.remove_edges: only a lazy Cspace's edges go")
        edges = list(edges)
        graph, cost = self._graph, self._adj[2]
        index = graph._index
        found = []
        for u, v, _ in edges:  # first every removed edge's cost, as the graph no longer lists them
            for x, y in ((u, v), (v, u)):
                e = graph.entry(x, y)
                found.append((x, y, e, int(cost[e]) if e >= 0 else -1))
                if e >= 0:
                    cost[e] = ABSENT
        k = _kernels()
        for x, y, e, old in found:
            if e < 0 or old == ABSENT or x == self._start or x in self._blocked:
                continue
            rx, gy = int(self._rhs[index[x]]), int(self._g[index[y]])
            if rx != ABSENT and gy != ABSENT and rx == gy + old:
                best = int(k.best_rhs(index[x], rx, self._g, *self._adj))
                if best != rx:
                    self._rhs[index[x]] = best
                    self._heap = k.update_vertex(index[x], self._g, self._rhs, self._h,
                                                 self._open_m, self._open_c, self._heap,
                                                 self._size, self._st)

    def block(self, nodes: Iterable[Node]) -> None:
        """Remove nodes from the graph, as :meth:`planner.search.LPAStar.block`.

        Raises:
            SearchError: If ``nodes`` contains the start or the goal (nothing is
                blocked then).
        """
        new = _new_blocks(nodes, self._blocked, self._start, self._goal)
        index = self._graph._index
        rows = np.array([index[n] for n in new if n in index], dtype=np.int64)
        if rows.size:
            self._heap = _kernels().block(rows, self._g, self._rhs, self._h, self._open_m,
                                          self._open_c, self._heap, self._size, self._st,
                                          *self._adj)

    def plan(self) -> SearchResult:
        """Compute a least-cost path for the current graph, reusing work.

        Returns:
            As :meth:`planner.search.LPAStar.plan`.

        Raises:
            NoPathFound: If the goal is currently unreachable.
            SearchError: If the costs do not fit 64-bit integers (``fits`` is False).
        """
        if not self.fits:
            raise SearchError("CompiledLPAStar: integer costs beyond 2**52 quanta; use "
                              "planner.search.LPAStar (compiled_lpa does)")
        k = _kernels()
        self.episodes += 1
        self._compact(COMPACT_SLACK)  # drop stale entries
        self._heap, expanded, generated = k.compute(
            self._gi, self._g, self._rhs, self._h, self._open_m, self._open_c, self._heap,
            self._size, self._st, *self._adj)
        generated, gg = self._end_episode(expanded, generated)
        path, edges = k.trace(self._si, self._gi, self._g, *self._adj)
        if not len(path):
            raise SearchError("internal error: inconsistent g-values while tracing the path "
                              "back")
        names = self._graph._node_t
        costs = np.asarray(self._graph._adj_cost)[edges[::-1]].tolist()
        return SearchResult(
            path=tuple(names[i] for i in path[::-1].tolist()),
            cost=math.fsum(costs),
            expanded=int(expanded),
            generated=int(generated),
            quantised_cost=gg,
            quantum=self._quantum,
        )
