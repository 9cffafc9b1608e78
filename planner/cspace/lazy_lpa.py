"""LPA* compiled on a lazy Cspace evaluated node by node.

:class:`CompiledLazyLPAStar` is :class:`planner.search.LPAStar` on a
:class:`~planner.cspace.lazy.LazyCspace` that evaluates its nodes as the
searches reach them (a fixed orientation on a grid of more than
:data:`~planner.cspace.lazy.WHOLE_AT` nodes), where the graph is not known
ahead and :class:`~planner.cspace.search.CompiledLPAStar`'s compressed rows do
not exist. It runs the same search (the same integer costs, heuristic, queue
order and neighbour order) in machine code (:mod:`planner.cspace.lazy_lpa_kernels`),
so it gives the same paths, costs and counters, episode by episode, and
evaluates the same nodes: a node's neighbour row is built the first time the
search reads it, from the Cspace's arrays, and where its neighbourhood is not
evaluated yet the loop pauses and :meth:`LazyCspace.evaluate_around
<planner.cspace.lazy.LazyCspace.evaluate_around>` evaluates what
``neighbors`` would have.

The graph it reads is the one ``LPAStar`` reads through ``neighbors`` at the
same moments: an edge whose certificate failed (by LazySP's rounds, or any
other caller of :meth:`~planner.cspace.lazy.LazyCspace.certify`) is gone from
the rows the next time the search is called, and :meth:`remove_edges` repairs
the rhs values as ``LPAStar.remove_edges`` does (the Cspace's
:attr:`~planner.cspace.lazy.LazyCspace.failed` lists them, in the order
found). ``tests/test_lazy_lpa.py`` checks it against ``LPAStar`` through LazySP
rounds and blocks, failures found by other callers, copies (without LazySP:
``LPAStar``'s copies share the Cspace, and one copy's failed edge leaves the
other's g values unrepaired) and the whole planner.

Where it does not apply (:func:`compiled_lazy_lpa` returns None) the planner
keeps ``LPAStar``: the NumPy kernels, a start or goal outside the grid,
integer costs beyond :data:`LIMIT` quanta, or a grid of :data:`MAX_GRID` nodes
or more.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from planner.cspace.search import CompiledSearch
from planner.cspace.search import _kernels as _heap_kernels  # (the queue's compiled steps)
from planner.errors import SearchError
from planner.search import SearchResult, _new_blocks, _resolve_quantum

__all__ = ["CompiledLazyLPAStar", "compiled_lazy_lpa"]

Node = tuple[int, int, int]

#: g / rhs of a node without one, and rhs of a blocked node (:mod:`planner.cspace.search_kernels`'
#: ``ABSENT`` and ``BLOCKED``).
ABSENT = 1 << 62
BLOCKED = -1
#: Largest integer cost or heuristic the compiled search takes [quanta].
LIMIT = 1 << 52
#: Largest grid [nodes] (int32 slots; an edge's key ``min * size + max`` in 64 bits).
MAX_GRID = 1 << 31
#: Rebuild the queue from its live entries above four per queued node plus this many.
COMPACT_SLACK = 1024
#: Slots (nodes met) the tables start with (3 MB, its pages taken as they are used); doubled
#: when full. A 10 mm search of Example 1 meets 11,000-27,000 nodes, a 5 mm one up to 151,000.
START_SLOTS = 16384


def _kernels() -> Any:
    """The compiled loops (:mod:`planner.cspace.lazy_lpa_kernels`), loaded on first use."""
    from planner.cspace import lazy_lpa_kernels

    return lazy_lpa_kernels


def compiled_lazy_lpa(cs: Any, start: Node, goal: Node) -> CompiledLazyLPAStar | None:
    """A :class:`CompiledLazyLPAStar`, or None where ``LPAStar`` must search.

    None unless ``cs`` is a lazy Cspace evaluated node by node, the compiled
    kernels run, the grid has fewer than :data:`MAX_GRID` nodes, the start and
    goal are grid nodes and the integer costs fit :data:`LIMIT`.
    """
    from planner.ssv.batch import kernel_backend

    if (kernel_backend() != "numba" or not getattr(cs, "lazy", False)
            or getattr(cs, "at_once", True)):
        return None
    shape = tuple(int(v) for v in cs.grid.shape)
    if math.prod(shape) >= MAX_GRID:
        return None
    if _grid_node(start, shape) is None or _grid_node(goal, shape) is None:
        return None
    lpa = CompiledLazyLPAStar(cs, start, goal)
    return lpa if lpa.fits else None


def _grid_node(node: object, shape: tuple[int, ...]) -> Node | None:
    """``node`` as a grid node's integer tuple, or None where it names none."""
    try:
        if len(node) != 3 or any(v != int(v) for v in node):  # type: ignore[arg-type]
            return None
        out = tuple(int(v) for v in node)  # type: ignore[union-attr]
    except (TypeError, ValueError, OverflowError):
        return None
    return out if all(0 <= v < s for v, s in zip(out, shape, strict=True)) else None


class CompiledLazyLPAStar(CompiledSearch):
    """:class:`planner.search.LPAStar` on a node-by-node lazy Cspace, compiled.

    See the module docstring. It offers what the planner's phases use:
    :meth:`plan`, :meth:`block`, :meth:`remove_edges`, :meth:`copy` and the
    counters.

    Args:
        cs: The lazy Cspace (evaluated node by node).
        start: Start node (never blockable).
        goal: Goal node (never blockable).
        quantum: Integer-cost quantum [cost]; default as ``LPAStar``'s.

    Attributes:
        total_expanded: Expansions over all :meth:`plan` calls.
        total_generated: Queue insertions over all calls (with those of :meth:`block`).
        episodes: Number of :meth:`plan` calls.
        fits: Whether the integer costs and heuristics fit (below :data:`LIMIT`).
    """

    def __init__(self, cs: Any, start: Node, goal: Node, *, quantum: float | None = None) -> None:
        """Quantise the costs, give the start a slot and put it in the queue."""
        from planner.cspace.lazy import _OFFSETS, _SQRT2, _SQRT3, _UNREACHED

        self._graph = cs
        self._start = tuple(int(v) for v in start)
        self._goal = tuple(int(v) for v in goal)
        # (as LPAStar's: this asks for the start's neighbours, evaluating them)
        self._quantum = _resolve_quantum(cs, start, goal, quantum)
        inv_q = 1.0 / self._quantum
        self._fcost = list(cs._costs)
        shape = np.asarray(cs.grid.shape, dtype=np.int64)
        self._shape = shape
        # each offset's integer cost (as _cache_cost), then a removed entry's (REMOVED: none)
        qc = [math.floor(c * inv_q) + 2 for c in self._fcost]
        corner = float(cs.heuristic((0, 0, 0), tuple(int(v) - 1 for v in shape)))
        self.fits = bool(max(qc) < LIMIT and corner / self._quantum < LIMIT)
        self._qc = np.array((qc if self.fits else [0] * len(qc)) + [ABSENT], dtype=np.int64)
        self._offsets = _OFFSETS  # (the neighbours' offsets, as neighbors reads them)
        self._offset_flat = np.ascontiguousarray(cs._offset_flat, dtype=np.int64)
        self._consts = (float(cs.options.max_joint_step), int(_UNREACHED))
        self._geom = (np.asarray(self._goal, dtype=np.int64), float(cs.grid.resolution),
                      float(_SQRT2), float(_SQRT3), float(self._quantum))
        self._slot_of = np.full(int(np.prod(shape)), -1, dtype=np.int32)
        self._alloc(START_SLOTS)
        self._meta = np.zeros(1, dtype=np.int64)  # slots in use
        self._heap = np.empty((1024, 4), dtype=np.int64)
        self._size = np.zeros(1, dtype=np.int64)
        self._st = np.zeros(3, dtype=np.int64)  # count, pending generated, open nodes
        self._blocked: set[Node] = set()
        self._failed = np.zeros(0, dtype=np.int64)  # failed edges' keys, sorted
        self._failed_seen = 0  # entries of the Cspace's failed certificates read so far
        self.total_expanded = 0
        self.total_generated = 0
        self.episodes = 0
        self._si = self._slot(self._start)
        self._gi = self._slot(self._goal)
        self._rhs[self._si] = 0
        if self.fits:
            self._heap = _heap_kernels().update_vertex(
                self._si, self._g, self._rhs, self._h, self._open_m, self._open_c, self._heap,
                self._size, self._st)

    # -- tables ----------------------------------------------------------------------------
    _TABLES = ("_flat_of", "_g", "_rhs", "_h", "_open_m", "_open_c", "_rlen", "_rnb", "_roff")

    def _alloc(self, n: int) -> None:
        """Empty tables for ``n`` slots."""
        self._flat_of = np.zeros(n, dtype=np.int64)
        for name in ("_g", "_rhs", "_h", "_open_m", "_open_c", "_rlen"):
            setattr(self, name, np.zeros(n, dtype=np.int64))
        self._rnb = np.zeros((n, len(self._fcost)), dtype=np.int32)
        self._roff = np.zeros((n, len(self._fcost)), dtype=np.int8)

    def _grow(self) -> None:
        """Double the slots, keeping what is in them."""
        old = {name: getattr(self, name) for name in self._TABLES}
        self._alloc(2 * len(self._flat_of))
        for name, arr in old.items():
            getattr(self, name)[:len(arr)] = arr

    def _slot(self, node: Node) -> int:
        """A grid node's slot, given one (g and rhs none) if it has none yet."""
        f = int(np.ravel_multi_index(node, tuple(self._shape)))
        s = int(self._slot_of[f])
        if s >= 0:
            return s
        if self._meta[0] >= len(self._flat_of):
            self._grow()
        s = int(self._meta[0])
        self._meta[0] += 1
        self._slot_of[f] = s
        self._flat_of[s] = f
        self._g[s] = self._rhs[s] = ABSENT
        self._open_m[s], self._open_c[s], self._rlen[s] = 0, -1, -1
        goal, res, s2, s3, q = self._geom
        self._h[s] = _kernels()._heuristic(f, self._shape, goal, res, s2, s3, q)
        return s

    def _node(self, s: int) -> Node:
        return tuple(int(v) for v in np.unravel_index(int(self._flat_of[s]),
                                                      tuple(self._shape)))

    def _graph_args(self) -> tuple:
        """The Cspace's arrays as they are now (they grow as it evaluates)."""
        cs = self._graph
        return (self._shape, cs._status, cs._row, cs._Q, self._offsets, self._offset_flat,
                self._qc, *self._consts, self._failed, *self._geom)

    def _settle(self, need: int, s: int, last: tuple[int, int] | None) -> tuple[int, int]:
        """Do what a paused loop needs for slot s: its neighbourhood evaluated, or room.

        Returns:
            ``(need, s)``, for the next call's ``last``.

        Raises:
            SearchError: The same neighbourhood asked for twice in a row (its
                evaluation left a node unevaluated: an internal error).
        """
        if need == _kernels().NEED_ROOM:
            self._grow()
        elif last == (need, s):
            raise SearchError(f"internal error: the neighbourhood of {self._node(s)} stays "
                              "unevaluated")
        else:
            self._graph.evaluate_around(self._node(s))
        return need, s

    def _row(self, s: int) -> None:
        """Slot s's neighbour row, built if it is not (evaluating as ``neighbors`` would)."""
        k = _kernels()
        last = None
        while True:
            need = k.ensure_row(s, self._meta, self._slot_of, self._flat_of, self._g, self._rhs,
                                self._h, self._open_m, self._open_c, self._rlen, self._rnb,
                                self._roff, *self._graph_args())
            if need == k.READY:
                return
            last = self._settle(need, s, last)

    def _sync_failed(self) -> None:
        """Drop from the rows the edges whose certificate failed since the last call.

        ``LPAStar`` reads the Cspace's ``neighbors``, which leave such an edge out
        from then on; here its entries (both ways) become ``REMOVED``, of an
        absent cost, which no step of the search can take, and rows built later
        leave it out.
        """
        failed = self._graph.failed
        if len(failed) == self._failed_seen:
            return
        new = failed[self._failed_seen:]
        self._failed_seen = len(failed)
        shape = tuple(self._shape)
        size = int(self._slot_of.shape[0])
        keys = []
        for a, b in new:
            fa = int(np.ravel_multi_index(a, shape))
            fb = int(np.ravel_multi_index(b, shape))
            keys.append(min(fa, fb) * size + max(fa, fb))
            sa, sb = int(self._slot_of[fa]), int(self._slot_of[fb])
            for x, y in ((sa, sb), (sb, sa)):
                if x >= 0 and y >= 0 and self._rlen[x] > 0:
                    hit = np.flatnonzero(self._rnb[x, :self._rlen[x]] == y)
                    self._roff[x, hit] = _kernels().REMOVED
        self._failed = np.unique(np.concatenate([self._failed,
                                                 np.asarray(keys, dtype=np.int64)]))

    # -- the search ------------------------------------------------------------------------
    def copy(self) -> CompiledLazyLPAStar:
        """An independent copy of the search state (the Cspace shared)."""
        twin = object.__new__(CompiledLazyLPAStar)
        twin.__dict__.update(self.__dict__)
        for name in (*self._TABLES, "_slot_of", "_meta", "_heap", "_size", "_st"):
            setattr(twin, name, getattr(self, name).copy())
        twin._blocked = set(self._blocked)
        return twin

    def _set_rhs(self, s: int, value: int) -> None:
        """``LPAStar._set_rhs``: store rhs (ABSENT: none) and requeue the node if needed."""
        self._rhs[s] = value
        self._heap = _heap_kernels().update_vertex(s, self._g, self._rhs, self._h,
                                                   self._open_m, self._open_c, self._heap,
                                                   self._size, self._st)

    def _best_rhs(self, s: int, bound: int) -> int:
        self._row(s)
        return int(_kernels().best_rhs(s, bound, self._g, self._rlen, self._rnb, self._roff,
                                       self._qc))

    def block(self, nodes: Iterable[Node]) -> None:
        """Remove nodes from the graph, as :meth:`planner.search.LPAStar.block`.

        Raises:
            SearchError: If ``nodes`` contains the start or the goal (nothing is
                blocked then).
        """
        new = _new_blocks(nodes, self._blocked, self._start, self._goal)
        self._sync_failed()
        shape = tuple(int(v) for v in self._shape)
        supports = []
        for b in new:
            node = _grid_node(b, shape)
            if node is None:
                continue  # (not a grid node: never in a row)
            s = self._slot(node)
            gb = int(self._g[s])
            self._g[s] = ABSENT
            self._rhs[s] = BLOCKED
            if self._open_c[s] >= 0:
                self._open_c[s] = -1
                self._st[2] -= 1
            if gb != ABSENT:
                supports.append((s, gb))
        for s, gb in supports:
            self._row(s)
            for e in range(int(self._rlen[s])):
                v = int(self._rnb[s, e])
                rv = int(self._rhs[v])
                if rv != ABSENT and rv == gb + int(self._qc[self._roff[s, e]]):
                    best = self._best_rhs(v, rv)
                    if best != rv:
                        self._set_rhs(v, best)

    def remove_edges(self, edges: Iterable[tuple[Node, Node, float]]) -> None:
        """:meth:`planner.search.LPAStar.remove_edges` (LazySP's failed certificates).

        The Cspace no longer lists the edges (their certificates failed); an end
        whose rhs came through the other end recomputes it.

        Args:
            edges: ``(u, v, cost)`` of each removed edge, the cost it had [cost].
        """
        edges = list(edges)
        self._sync_failed()
        inv_q = 1.0 / self._quantum
        shape = tuple(int(v) for v in self._shape)
        for u, v, c in edges:
            for x, y in ((u, v), (v, u)):
                if x == self._start or x in self._blocked:
                    continue
                gx, gy_node = _grid_node(x, shape), _grid_node(y, shape)
                if gx is None or gy_node is None:
                    continue  # (not grid nodes: no rhs, no g)
                sx = int(self._slot_of[int(np.ravel_multi_index(gx, shape))])
                sy = int(self._slot_of[int(np.ravel_multi_index(gy_node, shape))])
                if sx < 0 or sy < 0:
                    continue
                rx, gy = int(self._rhs[sx]), int(self._g[sy])
                if rx != ABSENT and gy != ABSENT and rx == gy + math.floor(c * inv_q) + 2:
                    best = self._best_rhs(sx, rx)
                    if best != rx:
                        self._set_rhs(sx, best)

    def plan(self) -> SearchResult:
        """Compute a least-cost path for the current graph, reusing work.

        Returns:
            As :meth:`planner.search.LPAStar.plan`.

        Raises:
            NoPathFound: If the goal is currently unreachable.
            SearchError: If the costs do not fit 64-bit integers (``fits`` is False).
        """
        if not self.fits:
            raise SearchError("CompiledLazyLPAStar: integer costs beyond 2**52 quanta; use "
                              "planner.search.LPAStar (compiled_lazy_lpa does)")
        k = _kernels()
        self.episodes += 1
        self._sync_failed()
        self._compact(COMPACT_SLACK)  # drop stale entries
        expanded = generated = 0
        last = None
        while True:
            self._heap, ex, gen, need, s = k.compute(
                self._gi, self._g, self._rhs, self._h, self._open_m, self._open_c, self._heap,
                self._size, self._st, self._meta, self._slot_of, self._flat_of, self._rlen,
                self._rnb, self._roff, *self._graph_args())
            expanded += ex
            generated += gen
            if need == k.READY:
                break
            last = self._settle(need, s, last)
        generated, gg = self._end_episode(expanded, generated)
        path, offs = k.trace(self._si, self._gi, self._g, self._rlen, self._rnb, self._roff,
                             self._qc, int(self._meta[0]))
        if not len(path):
            raise SearchError("internal error: inconsistent g-values while tracing the path "
                              "back")
        fcost = self._fcost
        return SearchResult(
            path=tuple(self._node(s) for s in path[::-1].tolist()),
            cost=math.fsum(fcost[d] for d in offs.tolist()),
            expanded=int(expanded),
            generated=int(generated),
            quantised_cost=gg,
            quantum=self._quantum,
        )
