"""The compiled loops of :class:`planner.cspace.search.CompiledLPAStar` (numba).

Imported only where the compiled kernels run (:func:`planner.ssv.kernel_backend`).
Every function follows its :class:`planner.search.LPAStar` counterpart step by
step, on arrays: g and rhs per node (:data:`ABSENT` for none, :data:`BLOCKED`
for a blocked node's rhs), the queue as a binary heap of rows ``(k1, k2,
count, node)``, a node's live queue entry as its ``count`` in ``open_c`` (-1:
not queued), and ``st`` = (count, generated outside a search, queued nodes).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

__all__ = ["ABSENT", "BLOCKED", "block", "compute", "push", "requeue", "trace",
           "update_vertex"]

#: g / rhs of a node without one (larger than any cost, far from overflowing).
ABSENT = 1 << 62
#: rhs of a blocked node (as ``LPAStar``'s: below every real value).
BLOCKED = -1

_jit = numba.njit(cache=True, nogil=True)


@_jit
def push(heap: Any, size: Any, k1: int, k2: int, count: int, node: int) -> Any:
    """Push the entry ``(k1, k2, count, node)``; the heap, doubled when full."""
    if size[0] == heap.shape[0]:
        bigger = np.empty((2 * heap.shape[0], 4), dtype=np.int64)
        bigger[:size[0]] = heap[:size[0]]
        heap = bigger
    i = size[0]
    size[0] += 1
    while i > 0:
        p = (i - 1) >> 1
        a = heap[p]
        if (a[0] < k1 or (a[0] == k1 and (a[1] < k2 or (a[1] == k2 and a[2] < count)))):
            break
        heap[i] = a
        i = p
    heap[i, 0] = k1
    heap[i, 1] = k2
    heap[i, 2] = count
    heap[i, 3] = node
    return heap

@_jit
def less(x: Any, y: Any) -> bool:
    """Whether entry x comes before entry y (k1, then k2, then count)."""
    return x[0] < y[0] or (x[0] == y[0] and (x[1] < y[1] or (x[1] == y[1] and x[2] < y[2])))

@_jit
def pop(heap: Any, size: Any) -> None:
    """Drop the smallest entry."""
    size[0] -= 1
    n = size[0]
    if n == 0:
        return
    last = heap[n].copy()
    i = 0
    while True:
        c = 2 * i + 1
        if c >= n:
            break
        if c + 1 < n and less(heap[c + 1], heap[c]):
            c += 1
        if not less(heap[c], last):
            break
        heap[i] = heap[c]
        i = c
    heap[i] = last

@_jit
def requeue(node: int, g: Any, rhs: Any, h: Any, open_m: Any, open_c: Any, heap: Any,
            size: Any, st: Any) -> tuple:
    """Queue ``node`` iff it is inconsistent, keeping an entry of the same key.

    Returns:
        The heap and whether an entry was pushed.
    """
    gv = g[node]
    rv = rhs[node]
    if gv == rv:
        if open_c[node] >= 0:
            open_c[node] = -1
            st[2] -= 1
        return heap, False
    m = gv if gv < rv else rv
    if open_c[node] >= 0 and open_m[node] == m:
        return heap, False
    st[0] += 1
    if open_c[node] < 0:
        st[2] += 1
    open_m[node] = m
    open_c[node] = st[0]
    return push(heap, size, m + h[node], m, st[0], node), True


@_jit
def update_vertex(node: int, g: Any, rhs: Any, h: Any, open_m: Any, open_c: Any, heap: Any,
                  size: Any, st: Any) -> Any:
    """``LPAStar._update_vertex``: queue ``node`` iff it is inconsistent; the heap."""
    heap, pushed = requeue(node, g, rhs, h, open_m, open_c, heap, size, st)
    if pushed:
        st[1] += 1
    return heap


@_jit
def best_rhs(node: int, bound: int, g: Any, start: Any, rows: Any, cost: Any) -> int:
    """``LPAStar._best_rhs``: min over neighbours p of g(p) + c(p, node) (ABSENT: none)."""
    best = ABSENT
    for e in range(start[node], start[node + 1]):
        gp = g[rows[e]]
        if gp != ABSENT and gp < best:
            val = gp + cost[e]
            if val < best:
                best = val
                if val == bound:
                    break
    return best

@_jit
def block(nodes: Any, g: Any, rhs: Any, h: Any, open_m: Any, open_c: Any, heap: Any,
          size: Any, st: Any, start: Any, rows: Any, cost: Any) -> Any:
    """``LPAStar.block`` for new, distinct, blockable nodes (the caller checks); the heap."""
    supports = np.empty(nodes.shape[0], dtype=np.int64)
    gb_of = np.empty(nodes.shape[0], dtype=np.int64)
    k = 0
    for b in nodes:
        gb = g[b]
        g[b] = ABSENT
        rhs[b] = BLOCKED
        if open_c[b] >= 0:
            open_c[b] = -1
            st[2] -= 1
        if gb != ABSENT:
            supports[k] = b
            gb_of[k] = gb
            k += 1
    for t in range(k):
        b = supports[t]
        gb = gb_of[t]
        for e in range(start[b], start[b + 1]):
            v = rows[e]
            rv = rhs[v]
            if rv != ABSENT and rv == gb + cost[e]:
                best = best_rhs(v, rv, g, start, rows, cost)
                if best != rv:
                    rhs[v] = best
                    heap = update_vertex(v, g, rhs, h, open_m, open_c, heap, size, st)
    return heap

@_jit
def compute(goal: int, g: Any, rhs: Any, h: Any, open_m: Any, open_c: Any, heap: Any,
            size: Any, st: Any, start: Any, rows: Any, cost: Any) -> tuple:
    """``LPAStar._compute_shortest_path``: ``(heap, expanded, generated)``."""
    hgoal = h[goal]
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
        gg = g[goal]
        if gg != ABSENT and gg == rhs[goal]:
            gk1 = gg + hgoal
            if k1 > gk1 or (k1 == gk1 and k2 >= gg):
                break
        pop(heap, size)
        open_c[u] = -1
        st[2] -= 1
        expanded += 1
        gu = g[u]
        ru = rhs[u]
        if gu > ru:  # over-consistent: settle u, lower neighbours' rhs
            g[u] = ru
            for e in range(start[u], start[u + 1]):
                v = rows[e]
                rv = rhs[v]
                if rv <= ru:
                    continue
                nr = ru + cost[e]
                if nr >= rv:
                    continue
                rhs[v] = nr
                heap, pushed = requeue(v, g, rhs, h, open_m, open_c, heap, size, st)
                generated += pushed
        else:  # under-consistent: forget g(u), fix rhs it supported
            g[u] = ABSENT
            for e in range(start[u], start[u + 1]):
                v = rows[e]
                rv = rhs[v]
                if rv == ABSENT:
                    rv = BLOCKED
                if rv <= gu:
                    continue
                if rv != gu + cost[e]:
                    continue
                best = ABSENT
                for f in range(start[v], start[v + 1]):
                    gp = g[rows[f]]
                    if gp < best:
                        gp += cost[f]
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
    return heap, expanded, generated

@_jit
def trace(start_node: int, goal: int, g: Any, start: Any, rows: Any, cost: Any) -> tuple:
    """``_trace_back``: the path's nodes and CSR entries, goal first; empty on an error."""
    n = rows.shape[0] + 2
    path = np.empty(n, dtype=np.int64)
    edges = np.empty(n, dtype=np.int64)
    seen = np.zeros(start.shape[0] - 1, dtype=np.bool_)
    node = goal
    path[0] = goal
    seen[goal] = True
    k = 1
    while node != start_node:
        best = -1
        best_val = ABSENT
        best_e = -1
        for e in range(start[node], start[node + 1]):
            gp = g[rows[e]]
            if gp == ABSENT:
                continue
            val = gp + cost[e]
            if val < best_val:
                best, best_val, best_e = rows[e], val, e
        if best < 0 or best_val != g[node] or seen[best]:
            return path[:0], edges[:0]
        seen[best] = True
        path[k] = best
        edges[k - 1] = best_e
        k += 1
        node = best
    return path[:k], edges[:k - 1]

