"""The compiled loops of :class:`planner.cspace.lazy_lpa.CompiledLazyLPAStar` (numba).

Imported only where the compiled kernels run (:func:`planner.ssv.kernel_backend`).
:func:`compute` is :func:`planner.cspace.search_kernels.compute` (so
:meth:`planner.search.LPAStar._compute_shortest_path`) step by step, on a graph
that is not known ahead: the nodes the search has met get *slots* (dense
indices, in the order met), each slot its g, rhs, heuristic and queue entry as
in :mod:`~planner.cspace.search_kernels`, and its neighbour row once it is
built: up to 26 entries (the neighbour's slot, int32, and the offset's index,
int8, whose integer cost ``qc`` gives; index :data:`REMOVED` for an edge whose
certificate failed after the row was built, of cost ``ABSENT``), in the order
of :meth:`planner.cspace.lazy.LazyCspace.neighbors`. A row
is built the first time the search needs it, from the lazy Cspace's arrays, as
``neighbors`` selects it (:func:`planner.cspace.fill_kernels.node_neighbors`)
but for the edges whose certificate failed. Where a node or one of its
neighbours is not evaluated yet, or the slots are full, the loop *pauses*
before it changes the search's state (g, rhs, the queue; it may have built
rows and given slots, which are not state), and returns what it needs: the
caller evaluates the node's neighbourhood (or grows the tables) and calls it
again, which goes on exactly where it stopped.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from planner.cspace.fill_kernels import node_neighbors
from planner.cspace.search_kernels import ABSENT, BLOCKED, pop, push, requeue

__all__ = ["NEED_NODES", "NEED_ROOM", "READY", "REMOVED", "best_rhs", "compute", "ensure_row",
           "trace"]

_jit = numba.njit(cache=True, nogil=True)

#: :func:`ensure_row`'s answers: the row is there; the slot's node or a neighbour needs
#: evaluating first; more slots are needed first.
READY, NEED_NODES, NEED_ROOM = 0, 1, 2
#: The offset index of a removed entry (``qc[REMOVED]`` is ``ABSENT``).
REMOVED = 26


@_jit
def _failed(keys: Any, a: int, b: int, size: int) -> bool:
    """Whether the edge of grid nodes a, b (flat) is in ``keys`` (sorted ``min * size + max``)."""
    if keys.shape[0] == 0:
        return False
    k = min(a, b) * size + max(a, b)
    i = np.searchsorted(keys, k)
    return i < keys.shape[0] and keys[i] == k


@_jit
def _heuristic(flat: int, shape: Any, goal: Any, resolution: float, sqrt2: float,
               sqrt3: float, quantum: float) -> int:
    """``quantise_heuristic(LazyCspace.heuristic(node, goal), quantum)``, the same operations."""
    z = flat % shape[2]
    y = (flat // shape[2]) % shape[1]
    x = flat // (shape[1] * shape[2])
    a = abs(x - goal[0])
    b = abs(y - goal[1])
    c = abs(z - goal[2])
    if a > b:
        a, b = b, a
    if b > c:
        b, c = c, b
    if a > b:
        a, b = b, a
    h = resolution * (sqrt3 * a + sqrt2 * (b - a) + (c - b))
    return math.floor(h / quantum)


@_jit
def ensure_row(s: int, meta: Any, slot_of: Any, flat_of: Any, g: Any, rhs: Any, h: Any,
               open_m: Any, open_c: Any, rlen: Any, rnb: Any, roff: Any,
               shape: Any, status: Any, row_of: Any, q: Any, offsets: Any, offset_flat: Any,
               qc: Any, max_step: float, unreached: int, failed: Any, goal: Any,
               resolution: float, sqrt2: float, sqrt3: float, quantum: float) -> int:
    """Build slot s's neighbour row if it is not built; :data:`READY` or what is needed first.

    Its new neighbours get slots (g and rhs none, the heuristic of their node).
    Nothing changes when it answers :data:`NEED_NODES` or :data:`NEED_ROOM`.
    """
    if rlen[s] >= 0:
        return READY
    f = flat_of[s]
    z = f % shape[2]
    y = (f // shape[2]) % shape[1]
    x = f // (shape[1] * shape[2])
    sel = np.empty(offsets.shape[0], dtype=np.int64)
    m = node_neighbors(x, y, z, shape, status, row_of, q, offsets, max_step, unreached, sel)
    if m < 0:
        return NEED_NODES
    size = status.shape[0]
    fresh = 0
    for t in range(m):
        fm = f + offset_flat[sel[t]]
        if slot_of[fm] < 0:
            fresh += 1
    n = meta[0]
    if n + fresh > flat_of.shape[0]:
        return NEED_ROOM
    k = 0
    for t in range(m):
        d = sel[t]
        fm = f + offset_flat[d]
        if _failed(failed, f, fm, size):
            continue
        v = slot_of[fm]
        if v < 0:
            v = n
            n += 1
            slot_of[fm] = v
            flat_of[v] = fm
            g[v] = ABSENT
            rhs[v] = ABSENT
            open_m[v] = 0
            open_c[v] = -1
            rlen[v] = -1
            h[v] = _heuristic(fm, shape, goal, resolution, sqrt2, sqrt3, quantum)
        rnb[s, k] = v
        roff[s, k] = d
        k += 1
    meta[0] = n
    rlen[s] = k
    return READY


@_jit
def best_rhs(node: int, bound: int, g: Any, rlen: Any, rnb: Any, roff: Any, qc: Any) -> int:
    """``LPAStar._best_rhs`` on a built row (ABSENT: none)."""
    best = ABSENT
    for e in range(rlen[node]):
        gp = g[rnb[node, e]]
        if gp != ABSENT and gp < best:
            val = gp + qc[roff[node, e]]
            if val < best:
                best = val
                if val == bound:
                    break
    return best


@_jit
def compute(goal_slot: int, g: Any, rhs: Any, h: Any, open_m: Any, open_c: Any, heap: Any,
            size: Any, st: Any, meta: Any, slot_of: Any, flat_of: Any, rlen: Any, rnb: Any,
            roff: Any, shape: Any, status: Any, row_of: Any, q: Any,
            offsets: Any, offset_flat: Any, qc: Any, max_step: float, unreached: int,
            failed: Any, goal: Any, resolution: float, sqrt2: float, sqrt3: float,
            quantum: float) -> tuple:
    """``LPAStar._compute_shortest_path`` until done or a pause.

    Returns:
        ``(heap, expanded, generated, need, slot)``: ``need`` :data:`READY` when
        the search is done, else what slot ``slot``'s row needs first (the
        expansion at the top of the queue has not started: call again).
    """
    hgoal = h[goal_slot]
    expanded = 0
    generated = 0
    while True:
        while size[0] > 0:  # lazy deletion: skip superseded entries
            if open_c[heap[0, 3]] == heap[0, 2]:
                break
            pop(heap, size)
        if size[0] == 0:
            break
        k1 = heap[0, 0]
        k2 = heap[0, 1]
        u = heap[0, 3]
        gg = g[goal_slot]
        if gg != ABSENT and gg == rhs[goal_slot]:
            gk1 = gg + hgoal
            if k1 > gk1 or (k1 == gk1 and k2 >= gg):
                break
        # the rows this expansion reads, before it changes anything: u's, and (u
        # under-consistent) those of the neighbours whose rhs came through u
        need = ensure_row(u, meta, slot_of, flat_of, g, rhs, h, open_m, open_c, rlen, rnb,
                          roff, shape, status, row_of, q, offsets, offset_flat, qc,
                          max_step, unreached, failed, goal, resolution, sqrt2, sqrt3,
                          quantum)
        if need != READY:
            return heap, expanded, generated, need, u
        gu = g[u]
        ru = rhs[u]
        if not gu > ru:
            for e in range(rlen[u]):
                v = rnb[u, e]
                rv = rhs[v]
                if rv == ABSENT:
                    rv = BLOCKED
                if rv <= gu or rv != gu + qc[roff[u, e]]:
                    continue
                need = ensure_row(v, meta, slot_of, flat_of, g, rhs, h, open_m, open_c, rlen,
                                  rnb, roff, shape, status, row_of, q, offsets,
                                  offset_flat, qc, max_step, unreached, failed, goal,
                                  resolution, sqrt2, sqrt3, quantum)
                if need != READY:
                    return heap, expanded, generated, need, v
        pop(heap, size)
        open_c[u] = -1
        st[2] -= 1
        expanded += 1
        if gu > ru:  # over-consistent: settle u, lower neighbours' rhs
            g[u] = ru
            for e in range(rlen[u]):
                v = rnb[u, e]
                rv = rhs[v]
                if rv <= ru:
                    continue
                nr = ru + qc[roff[u, e]]
                if nr >= rv:
                    continue
                rhs[v] = nr
                heap, pushed = requeue(v, g, rhs, h, open_m, open_c, heap, size, st)
                generated += pushed
        else:  # under-consistent: forget g(u), fix rhs it supported
            g[u] = ABSENT
            for e in range(rlen[u]):
                v = rnb[u, e]
                rv = rhs[v]
                if rv == ABSENT:
                    rv = BLOCKED
                if rv <= gu:
                    continue
                if rv != gu + qc[roff[u, e]]:
                    continue
                best = ABSENT
                for f in range(rlen[v]):
                    gp = g[rnb[v, f]]
                    if gp < best:
                        gp += qc[roff[v, f]]
                        if gp < best:
                            best = gp
                            if gp == rv:
                                break
                if best == rv:
                    continue
                rhs[v] = best
                heap, pushed = requeue(v, g, rhs, h, open_m, open_c, heap, size, st)
                generated += pushed
            if ru != ABSENT:  # u itself: g = inf now, rhs unchanged
                st[0] += 1
                st[2] += 1
                open_m[u] = ru
                open_c[u] = st[0]
                heap = push(heap, size, ru + h[u], ru, st[0], u)
                generated += 1
    return heap, expanded, generated, READY, -1


@_jit
def trace(start_slot: int, goal_slot: int, g: Any, rlen: Any, rnb: Any, roff: Any, qc: Any,
          n_slots: int) -> tuple:
    """``_trace_back`` on the built rows: the path's slots and offsets, goal first.

    Empty on an error (inconsistent g, a row not built, a cycle).
    """
    path = np.empty(n_slots + 1, dtype=np.int64)
    offs = np.empty(n_slots + 1, dtype=np.int64)
    seen = np.zeros(n_slots, dtype=np.bool_)
    node = goal_slot
    path[0] = goal_slot
    seen[goal_slot] = True
    k = 1
    while node != start_slot:
        if rlen[node] < 0:
            return path[:0], offs[:0]
        best = -1
        best_val = ABSENT
        best_d = -1
        for e in range(rlen[node]):
            gp = g[rnb[node, e]]
            if gp == ABSENT:
                continue
            val = gp + qc[roff[node, e]]
            if val < best_val:
                best, best_val, best_d = rnb[node, e], val, roff[node, e]
        if best < 0 or best_val != g[node] or seen[best]:
            return path[:0], offs[:0]
        seen[best] = True
        path[k] = best
        offs[k - 1] = best_d
        k += 1
        node = best
    return path[:k], offs[:k - 1]
