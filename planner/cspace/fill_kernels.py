"""The compiled steps of the Cspace build's flood fill and of a lazy Cspace's graph (numba).

Imported only where the compiled kernels run (:func:`planner.ssv.kernel_backend`);
:func:`planner.cspace.build.next_layer` and
:meth:`planner.cspace.lazy.LazyCspace._index_graph` hold the NumPy references,
which the tests compare them with.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from robots.compiled_ik import _dls

__all__ = ["fill_layers", "next_layer", "node_neighbors", "optimistic_rows"]

_jit = numba.njit(cache=True, nogil=True)


@_jit
def next_layer(ok: Any, shape: Any, status: Any, offsets: Any, rank: Any,
               unreached: int) -> tuple[Any, Any]:
    """The unreached 26-neighbours of the nodes ``ok`` (flat indices), each with its seed parent.

    A child ``c`` of node ``p`` is ``p - offsets[d]``; of the nodes it is a
    child of, its seed parent is the one whose offset has the least ``rank``
    (a parent and a child give one offset, so the choice is unique). Returns
    the children's flat indices, ascending, and their parents' (int64 arrays).
    """
    n = ok.shape[0]
    nd = offsets.shape[0]
    keys = np.empty(n * nd, dtype=np.int64)
    parents = np.empty(n * nd, dtype=np.int64)
    span = np.int64(nd + 1)  # rank < span: key = child * span + rank is unique
    s0, s1, s2 = shape[0], shape[1], shape[2]
    m = 0
    for i in range(n):
        f = ok[i]
        x = f // (s1 * s2)
        y = (f // s2) % s1
        z = f % s2
        for d in range(nd):
            cx = x - offsets[d, 0]
            cy = y - offsets[d, 1]
            cz = z - offsets[d, 2]
            if 0 <= cx < s0 and 0 <= cy < s1 and 0 <= cz < s2:
                c = (cx * s1 + cy) * s2 + cz
                if status[c] == unreached:
                    keys[m] = c * span + rank[d]
                    parents[m] = f
                    m += 1
    order = np.argsort(keys[:m])
    layer = np.empty(m, dtype=np.int64)
    seed = np.empty(m, dtype=np.int64)
    k = 0
    last = np.int64(-1)
    for t in range(m):
        e = order[t]
        c = keys[e] // span
        if c != last:
            layer[k] = c
            seed[k] = parents[e]
            k += 1
            last = c
    return layer[:k], seed[:k]


@_jit
def fill_layers(layer: Any, seeds: Any, status: Any, qs: Any, shape: Any, lower: Any,
                resolution: float, offsets: Any, rank: Any, codes: Any, budget: int,
                rotation: Any, full: bool, parents: Any, idx_q: Any, aligned: Any,
                place_r: Any, place_p: Any, base_r: Any, base_p: Any, q_lower: Any,
                q_upper: Any, joint: int, chain_joints: Any, f_r: Any, f_p: Any,
                tolerance: float, max_iterations: int, damping: float, max_step: float,
                stall_window: int) -> tuple[Any, Any, int, bool]:
    """Layers of the Cspace build's flood fill by damped least squares, in one loop.

    The steps of :func:`planner.cspace.build.fill_nodes` per layer: the layer's
    grid positions (``Grid.position``), the DLS of :func:`robots.compiled_ik.solve`
    from the seeds (the same loop, ``_dls``), each node's status (kept, or joint
    limits where the best configuration rests on a limit, else unreachable, as
    ``_classify_ik``), then :func:`next_layer` and the children's seeds. ``status``
    and ``qs`` (flat grid index) are written in place.

    ``layer`` and ``seeds``: the layer's flat indices and seed configurations [rad];
    ``shape``, ``lower`` [m] and ``resolution`` [m]: the grid's; ``offsets`` and
    ``rank``: :func:`next_layer`'s; ``codes``: the status codes ``(unreached, kept,
    unreachable, joint limits)``; ``budget``: stop after the layer that brings the
    nodes evaluated to it; ``rotation``: the fixed end-effector rotation (3 x 3, any
    where ``full`` is False: position only); then the arguments of ``_dls`` (the
    chain's arrays, its joint limits ``q_lower``, ``q_upper`` [rad], and
    ``Chain.ik``'s tolerance [m, rad], iterations, damping, step [rad] and stall
    window).

    Returns:
        The next layer and its seeds, the nodes evaluated, and whether the loop
        stopped at a layer with a rotation error near pi (``layer`` is that layer,
        not evaluated: the caller solves it with NumPy, as ``Chain.ik`` does).
    """
    unreached, kept, unreachable, at_limits = codes[0], codes[1], codes[2], codes[3]
    s1, s2 = shape[1], shape[2]
    nq = qs.shape[1]
    evaluated = 0
    while layer.shape[0] and evaluated < budget:
        n = layer.shape[0]
        tp = np.empty((n, 3))
        for i in range(n):
            f = layer[i]
            tp[i, 0] = lower[0] + resolution * float(f // (s1 * s2))
            tp[i, 1] = lower[1] + resolution * float((f // s2) % s1)
            tp[i, 2] = lower[2] + resolution * float(f % s2)
        tr = np.zeros((n, 3, 3))
        if full:
            for i in range(n):
                tr[i] = rotation
        q = np.empty((n, nq))
        flags = np.zeros((n, 2), dtype=np.bool_)
        errs = np.zeros((n, 3))
        _dls(q, flags, errs, tp, tr, seeds, full, parents, idx_q, aligned, place_r, place_p,
             base_r, base_p, q_lower, q_upper, joint, chain_joints, f_r, f_p, tolerance,
             max_iterations, damping, max_step, stall_window)
        for i in range(n):
            if flags[i, 1]:
                return layer, seeds, evaluated, True
        n_ok = 0
        for i in range(n):
            f = layer[i]
            for k in range(nq):
                qs[f, k] = q[i, k]
            if flags[i, 0]:
                status[f] = kept
                n_ok += 1
            else:
                limit = False
                for k in range(nq):
                    limit = limit or q[i, k] <= q_lower[k] + 1e-9 or q[i, k] >= q_upper[k] - 1e-9
                status[f] = at_limits if limit else unreachable
        evaluated += n
        if n_ok == 0:
            return layer[:0], seeds[:0], evaluated, False
        ok = np.empty(n_ok, dtype=np.int64)
        k = 0
        for i in range(n):
            if status[layer[i]] == kept:
                ok[k] = layer[i]
                k += 1
        layer, par = next_layer(ok, shape, status, offsets, rank, unreached)
        seeds = np.empty((par.shape[0], nq))
        for i in range(par.shape[0]):
            for k in range(nq):
                seeds[i, k] = qs[par[i], k]
    return layer, seeds, evaluated, False


@_jit
def optimistic_rows(nodes: Any, shape: Any, row_of: Any, q: Any, offsets: Any,
                    max_step: float) -> tuple[Any, Any, Any]:
    """A filled lazy Cspace's optimistic edges as compressed rows.

    Row r (grid node ``nodes[r]``) lists, in the order of ``offsets``, each
    26-neighbour inside ``shape`` that is a kept node (``row_of`` of its flat
    index >= 0) and that no joint changes by more than ``max_step`` [rad] to
    (``q`` the rows' configurations). Returns the rows' starts ``(N + 1,)``,
    the neighbours' rows and the offsets' indices (int64), trimmed to the edges
    (one pass into room for 26 per row: a second, counting pass took ten times
    as long).
    """
    n = nodes.shape[0]
    nd = offsets.shape[0]
    start = np.zeros(n + 1, dtype=np.int64)
    rows = np.empty(n * nd, dtype=np.int64)
    offs = np.empty(n * nd, dtype=np.int64)
    m = 0
    for r in range(n):
        m = _edges_of(nodes[r, 0], nodes[r, 1], nodes[r, 2], r, shape, row_of, q, offsets,
                      max_step, rows, offs, m)
        start[r + 1] = m
    return start, rows[:m].copy(), offs[:m].copy()


@_jit
def node_neighbors(x: int, y: int, z: int, shape: Any, status: Any, row_of: Any, q: Any,
                   offsets: Any, max_step: float, unreached: int, out: Any) -> int:
    """One node's optimistic edges in a lazy Cspace evaluated node by node.

    :meth:`planner.cspace.lazy.LazyCspace.neighbors`' selection: the indices of
    ``offsets`` (in their order) whose neighbour is inside ``shape``, a kept node
    (``row_of`` of its flat index >= 0), and no joint changes by more than
    ``max_step`` [rad] to it (``q`` the kept rows' configurations), written to
    ``out`` (room for every offset). Returns how many; 0 for a node that is not
    kept; -1, with nothing written, when the node or one of its neighbours is not
    evaluated yet (``status`` ``unreached``): the caller evaluates them first; -1 too
    for a node outside ``shape``.
    """
    nd = offsets.shape[0]
    s0, s1, s2 = shape[0], shape[1], shape[2]
    if not (0 <= x < s0 and 0 <= y < s1 and 0 <= z < s2):
        return -1  # (not a grid node: the caller's NumPy path reports it)
    f0 = (x * s1 + y) * s2 + z
    if status[f0] == unreached:
        return -1
    for d in range(nd):
        cx = x + offsets[d, 0]
        cy = y + offsets[d, 1]
        cz = z + offsets[d, 2]
        if 0 <= cx < s0 and 0 <= cy < s1 and 0 <= cz < s2:
            if status[(cx * s1 + cy) * s2 + cz] == unreached:
                return -1
    r = row_of[f0]
    if r < 0:
        return 0
    return _edges_of(x, y, z, r, shape, row_of, q, offsets, max_step,
                     np.empty(nd, dtype=np.int64), out, 0)


@_jit
def _edges_of(x: int, y: int, z: int, r: int, shape: Any, row_of: Any, q: Any, offsets: Any,
              max_step: float, rows: Any, offs: Any, m: int) -> int:
    """Node (x, y, z), row r: its optimistic edges from entry m on; returns the next entry.

    Each 26-neighbour (``offsets`` order) inside ``shape`` that is a kept node and
    within the joint step gets its row in ``rows`` and its offset's index in ``offs``.
    """
    s0, s1, s2 = shape[0], shape[1], shape[2]
    for d in range(offsets.shape[0]):
        cx = x + offsets[d, 0]
        cy = y + offsets[d, 1]
        cz = z + offsets[d, 2]
        if 0 <= cx < s0 and 0 <= cy < s1 and 0 <= cz < s2:
            rr = row_of[(cx * s1 + cy) * s2 + cz]
            if rr >= 0 and _within_step(q, r, rr, max_step):
                rows[m] = rr
                offs[m] = d
                m += 1
    return m


@_jit
def _within_step(q: Any, r: int, rr: int, max_step: float) -> bool:
    """Whether no joint changes by more than ``max_step`` [rad] from row r of ``q`` to rr.

    As NumPy's ``abs(q[rr] - q[r]).max() <= max_step`` (its max: NaN wins, and fails).
    """
    big = abs(q[rr, 0] - q[r, 0])
    for j in range(1, q.shape[1]):
        v = abs(q[rr, j] - q[r, j])
        if v > big or v != v:
            big = v
    return big <= max_step
