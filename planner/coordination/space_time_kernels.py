"""The space-time search of :mod:`planner.coordination.prioritised`, in one compiled loop.

:func:`planner.coordination.prioritised.space_time_search` is an A* over
(node, tick) whose Python loop (its heap, its dictionaries, a few hundred
small certificate batches) takes most of the prioritised method's time: on
the ur5_panda cell about 30 of its 55 ms, against some 20 ms of compiled
certificates. :func:`search` runs the same search in machine code (numba),
for a full Cspace and capsule arms with compiled kernels:

* the same heap entries ``(tick + h, length + h_len, tie, node, tick,
  length, came from)`` in the same order, so the same states are expanded
  in the same order and the same path is found (the Python search certifies
  a move when its state comes off the open list, :data:`CERTIFY_ON_POP`;
  so does this one, one move at a time, where the Python search certifies
  the move with the undecided entries next in line: every answer is the
  move's own, so the batches change no decision);
* the same certificates: against a reserved pose, the edge from its lesser
  end at rest; against an arm planned before, the move at its tick, both
  arms moving; each from the margins and rates of
  :meth:`planner.ssv.compiled.ChainCapsules.pair_terms` and the bisection of
  :meth:`~planner.ssv.compiled.ChainCapsules.certify_pair` (their own loops,
  ``_pair_terms`` and ``_certify_chain``, one row at a time: the same values);
* the answers against reserved poses kept in tables that outlive one search
  (``memo``), as the Python search keeps its own.

The tests compare paths, arrivals and states expanded with the Python
search on the coordination cells (``tests/test_coordination_methods.py``).
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import numba
import numpy as np
from numba import types
from numba.typed import Dict

from planner.ssv.compiled import _certify_chain, _pair_terms

__all__ = ["arm_arrays", "new_table", "search"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

#: ``_certify_chain`` and ``_pair_terms`` (the loops of ``ChainCapsules.certify_pair`` and
#: ``ChainCapsules.pair_terms``) for the types this loop passes: numba compiles them for those.
_certify = _jit(_certify_chain)
_terms = _jit(_pair_terms)


@_jit
def _motion_free(a0: Any, a1: Any, b0: Any, b1: Any, clearance: float, max_depth: int,
                 ga: tuple, cert_a: tuple, gb: tuple, settle: tuple) -> bool:
    """Whether arm a moving ``a0 -> a1`` while b moves ``b0 -> b1`` is certified clear.

    One row of :meth:`~planner.ssv.compiled.ChainCapsules.pair_terms` (its margins
    and rates), then of :meth:`~planner.ssv.compiled.ChainCapsules.certify_pair`.
    ``ga``, ``gb``: the arms' arrays (:func:`arm_arrays`); ``cert_a``: arm a's
    obstacle arrays and self pairs (the rest of its kernels' arrays); ``settle``:
    the scale and tolerance of the settled channels and the bounded pairs' scale.
    """
    c = ga[7].shape[0] * gb[7].shape[0]
    m0 = np.empty((1, c))
    m1 = np.empty((1, c))
    rate = np.empty((1, c))
    q0 = np.empty((1, a0.shape[0]))
    q1 = np.empty((1, a0.shape[0]))
    p0 = np.empty((1, b0.shape[0]))
    p1 = np.empty((1, b0.shape[0]))
    q0[0] = a0
    q1[0] = a1
    p0[0] = b0
    p1[0] = b1
    _terms(m0, m1, rate, q0, q1, p0, p1, clearance, *ga, *gb)
    free = np.ones(1, dtype=np.bool_)
    rows = np.zeros(1, dtype=np.int64)
    _certify(free, np.full(1, np.nan), np.zeros(2, dtype=np.int64), m0, m1, rate, q0, q1,
             rows, rows, ga[0], clearance, max_depth, ga[1], ga[2], ga[3], ga[4], ga[5], ga[6],
             ga[7], ga[8], ga[9], ga[10], cert_a[0], cert_a[1], cert_a[2], cert_a[3], True,
             p0, p1, gb[0], gb[1], gb[2], gb[3], gb[4], gb[5], gb[6], gb[7], gb[8], gb[9],
             gb[10], -math.inf, np.zeros(1, dtype=np.bool_), settle[0], settle[1], settle[2])
    return free[0]


@_jit
def _edge_id(nodes: Any, adj_start: Any, adj_rows: Any, n: int, m: int) -> tuple:
    """The edge n-m from its lesser node (as ``_edge`` orders node tuples): (id, lo, hi).

    The id of an edge lo-hi is the position of hi among lo's neighbours in the
    compressed rows; a wait (n == m) is ``len(adj_rows) + n``.
    """
    lo, hi = n, m
    if (nodes[m, 0], nodes[m, 1], nodes[m, 2]) < (nodes[n, 0], nodes[n, 1], nodes[n, 2]):
        lo, hi = m, n
    if lo == hi:
        return adj_rows.shape[0] + lo, lo, hi
    for p in range(adj_start[lo], adj_start[lo + 1]):
        if adj_rows[p] == hi:
            return p, lo, hi
    return -1, lo, hi  # (not an edge: never asked)


@_jit
def _arm(arms: tuple, i: int) -> tuple:
    """Arm i of the padded arrays of the other arms (:func:`_padded`), its own shapes."""
    (nj, nk, nq, idx_q, parents, aligned, place_r, place_p, base_r, base_p, cap_joint, cap_a,
     cap_b, radii, moves, lever, after, capsule_of) = arms
    j, k, d = nj[i], nk[i], nq[i]
    return (idx_q[i, :j], parents[i, :j], aligned[i, :j], place_r[i, :j], place_p[i, :j],
            base_r[i], base_p[i], cap_joint[i, :k], cap_a[i, :k], cap_b[i, :k], radii[i, :k],
            moves[i, :d, :k], lever[i, :d, :k], after[i, :d, :d], capsule_of[i, :k])


@_jit
def _known(tables: Any, edge: int, n: int, m: int, s: int, horizon: int, rows: int,
           timed: Any) -> int:
    """``known_clear`` of the move n -> m at tick s: 1 clear, 0 blocked, -1 not decided."""
    for r in range(tables.shape[0]):
        if tables[r, edge] < 0:
            return -1
    for r in range(tables.shape[0]):
        if tables[r, edge] == 0:
            return 0
    if s >= horizon:
        return 1
    key = (n * rows + m) * (horizon + 1) + s
    if key not in timed:
        return -1
    return 1 if timed[key] else 0


@_jit
def _settle(q: Any, edge: int, lo: int, hi: int, n: int, m: int, s: int, horizon: int,
            clearance: float, max_depth: int, ga: tuple, cert_a: tuple, settle: tuple,
            arms: tuple, rest_arm: Any, rest_q: Any, tables: Any, mover_arm: Any,
            mover_q: Any, mover_len: Any, timed: Any) -> None:
    """``settle`` of one move: the reserved poses' answers for its edge, then its tick's."""
    blocked = False
    for r in range(tables.shape[0]):
        if tables[r, edge] < 0:
            pose = rest_q[r, :arms[2][rest_arm[r]]]
            tables[r, edge] = _motion_free(q[lo], q[hi], pose, pose, clearance, max_depth, ga,
                                           cert_a, _arm(arms, rest_arm[r]), settle)
        blocked = blocked or tables[r, edge] == 0
    key = (n * q.shape[0] + m) * (horizon + 1) + s
    if s < horizon and not blocked and key not in timed:
        clear = True
        for i in range(mover_q.shape[0]):
            if s < mover_len[i] - 1:
                d = arms[2][mover_arm[i]]
                clear = _motion_free(q[n], q[m], mover_q[i, s, :d], mover_q[i, s + 1, :d],
                                     clearance, max_depth, ga, cert_a,
                                     _arm(arms, mover_arm[i]), settle) and clear
        timed[key] = clear


@_jit
def _chebyshev(nodes: Any, n: int, goal: int) -> int:
    """The grid's Chebyshev distance of n to the goal (one neighbour per tick)."""
    return max(abs(nodes[n, 0] - nodes[goal, 0]), abs(nodes[n, 1] - nodes[goal, 1]),
               abs(nodes[n, 2] - nodes[goal, 2]))


@_jit
def _euclid(nodes: Any, n: int, goal: int, resolution: float) -> float:
    """``ArmCspace.heuristic``: the nodes' distance [m] (integer squares, then the root)."""
    dx = nodes[n, 0] - nodes[goal, 0]
    dy = nodes[n, 1] - nodes[goal, 1]
    dz = nodes[n, 2] - nodes[goal, 2]
    return resolution * math.sqrt(dx * dx + dy * dy + dz * dz)


@_jit
def _search(nodes: Any, q: Any, adj_start: Any, adj_rows: Any, adj_cost: Any, start: int,
            goal: int, horizon: int, goal_rest: Any, resolution: float, max_expansions: int,
            clearance: float, max_depth: int, ga: tuple, cert_a: tuple, settle: tuple,
            arms: tuple, rest_arm: Any, rest_q: Any, tables: Any, mover_arm: Any,
            mover_q: Any, mover_len: Any) -> tuple:
    """The loop of :func:`search`. Returns (status, path rows, arrival, expanded).

    status 0: found; 1: the start collides; 2: no path (or the budget spent).
    """
    rows = q.shape[0]
    timed = Dict.empty(key_type=types.int64, value_type=types.boolean)
    empty = np.zeros(0, dtype=np.int64)
    edge, lo, hi = _edge_id(nodes, adj_start, adj_rows, start, start)
    _settle(q, edge, lo, hi, start, start, 0, horizon, clearance, max_depth, ga, cert_a,
            settle, arms, rest_arm, rest_q, tables, mover_arm, mover_q, mover_len, timed)
    if _known(tables, edge, start, start, 0, horizon, rows, timed) != 1:
        return 1, empty, 0, 0
    open_ = [(_chebyshev(nodes, start, goal), _euclid(nodes, start, goal, resolution), 0,
              start, 0, 0.0, -1)]
    tie = 1
    closed = Dict.empty(key_type=types.int64, value_type=types.boolean)
    parent = Dict.empty(key_type=types.int64, value_type=types.int64)
    expanded = 0
    span = horizon + 1
    while len(open_):
        entry = heapq.heappop(open_)
        n, t, g_len, came = entry[3], entry[4], entry[5], entry[6]
        key = n * span + min(t, horizon)
        if key in closed:
            continue
        if came >= 0:  # the move came -> n at tick t - 1, certified when it comes off
            edge, lo, hi = _edge_id(nodes, adj_start, adj_rows, came, n)
            ok = _known(tables, edge, came, n, t - 1, horizon, rows, timed)
            if ok < 0:
                _settle(q, edge, lo, hi, came, n, t - 1, horizon, clearance, max_depth, ga,
                        cert_a, settle, arms, rest_arm, rest_q, tables, mover_arm, mover_q,
                        mover_len, timed)
                ok = _known(tables, edge, came, n, t - 1, horizon, rows, timed)
            if ok != 1:
                continue
        closed[key] = True
        parent[key] = -1 if came < 0 else came * span + min(t - 1, horizon)
        expanded += 1
        if n == goal and goal_rest[min(t, horizon)]:
            count = 0
            k = key
            while k >= 0:
                count += 1
                k = parent[k]
            path = np.empty(count, dtype=np.int64)
            k = key
            for i in range(count - 1, -1, -1):
                path[i] = k // span
                k = parent[k]
            return 0, path, t, expanded
        if expanded > max_expansions:
            break
        nxt = min(t + 1, horizon)
        first, last = adj_start[n], adj_start[n + 1]
        for idx in range(first - 1, last):  # (waiting first, then the neighbours in order)
            if idx < first:
                m, c = n, 0.0
            else:
                m, c = adj_rows[idx], adj_cost[idx]
            if m * span + nxt not in closed:
                heapq.heappush(open_, (t + 1 + _chebyshev(nodes, m, goal),
                                       g_len + c + _euclid(nodes, m, goal, resolution), tie,
                                       m, t + 1, g_len + c, n))
                tie += 1
    return 2, empty, 0, expanded


def arm_arrays(body: Any) -> tuple | None:
    """An arm's arrays as :func:`search` takes them, or None (not capsules compiled).

    Returns:
        ``(geo, cert, settle)``: ``geo`` the joints' configuration indices, the chain
        and capsules, which joints move which capsule, the lever arms, ``after`` and
        each body's capsule (the arrays of ``pair_terms``); ``cert`` the kernels'
        obstacle arrays and self pairs; ``settle`` the certificate's settled-channel
        scale and tolerance and its bounded-pair scale.
    """
    from planner.world import CapsuleBodies

    if not isinstance(body, CapsuleBodies):
        return None
    kern = body.kernels()
    if kern is None or body.compiled_rates() is None:
        return None
    settle = (float(kern._settle[0]), float(kern._settle[1]), float(kern._bound))
    return kern.pair_arm(body.motion_terms()), tuple(kern._args[10:14]), settle


def _padded(geos: list[tuple]) -> tuple:
    """The other arms' ``geo`` arrays stacked, padded to the largest (``_arm`` cuts them)."""
    o = max(len(geos), 1)
    nj = max((len(g[1]) for g in geos), default=1)
    nk = max((len(g[7]) for g in geos), default=1)
    nq = max((len(g[12]) for g in geos), default=1)
    out = (np.zeros((o, nj), np.int64), np.zeros((o, nj), np.int64),
           np.zeros((o, nj), np.int64), np.zeros((o, nj, 3, 3)), np.zeros((o, nj, 3)),
           np.zeros((o, 3, 3)), np.zeros((o, 3)), np.zeros((o, nk), np.int64),
           np.zeros((o, nk, 3)), np.zeros((o, nk, 3)), np.zeros((o, nk)),
           np.zeros((o, nq, nk), np.bool_), np.zeros((o, nq, nk)), np.zeros((o, nq, nq), np.bool_),
           np.zeros((o, nk), np.int64))
    sizes = np.zeros((3, o), np.int64)
    for i, g in enumerate(geos):
        sizes[:, i] = len(g[1]), len(g[7]), len(g[12])
        for dst, src in zip(out, g, strict=True):
            dst[(i, *(slice(0, n) for n in src.shape))] = src
    return (sizes[0], sizes[1], sizes[2], *out)


def search(cs: Any, start: int, goal: int, horizon: int, goal_rest: np.ndarray,
           max_expansions: int, clearance: float, max_depth: int, arm: tuple,
           resting: list[tuple[tuple, np.ndarray, np.ndarray]],
           movers: list[tuple[tuple, np.ndarray]]) -> tuple[int, np.ndarray, int, int]:
    """The space-time search of one arm over a full Cspace, compiled.

    Args:
        cs: The arm's full Cspace (:class:`planner.cspace.graph.ArmCspace`).
        start: The start node's row.
        goal: The goal node's row.
        horizon: The last tick anything moves.
        goal_rest: Per tick 0..horizon, whether resting at the goal from then on is clear.
        max_expansions: Budget of expanded states.
        clearance: Least distance between arms [m].
        max_depth: Bisection depth of the certificates.
        arm: :func:`arm_arrays` of the arm searched.
        resting: Per reserved pose: the other arm's :func:`arm_arrays` ``geo``, its
            configuration [rad] and the table of the edges decided against it
            (:func:`new_table`; filled here).
        movers: Per arm planned before: its ``geo`` and its configuration per tick [rad].

    Returns:
        ``(status, rows, arrival, expanded)``: status 0 found (``rows``: the node row
        at every tick), 1 the start collides, 2 no path within the budget.
    """
    ga, cert_a, settle = arm
    geos: list[tuple] = []
    index: dict[int, int] = {}

    def arm_of(geo: tuple) -> int:
        if id(geo) not in index:
            index[id(geo)] = len(geos)
            geos.append(geo)
        return index[id(geo)]

    rest_arm = np.array([arm_of(g) for g, _, _ in resting], dtype=np.int64)
    mover_arm = np.array([arm_of(g) for g, _ in movers], dtype=np.int64)
    arms = _padded(geos)
    nq = arms[2].max(initial=1)
    rest_q = np.zeros((len(resting), nq))
    for r, (_, q, _) in enumerate(resting):
        rest_q[r, :len(q)] = q
    tables = np.empty((len(resting), len(cs._adj_rows) + len(cs.nodes)), dtype=np.int8)
    for r, (_, _, table) in enumerate(resting):
        tables[r] = table
    ticks = max((len(q) for _, q in movers), default=1)
    mover_q = np.zeros((len(movers), ticks, nq))
    for i, (_, q) in enumerate(movers):
        mover_q[i, :len(q), :q.shape[1]] = q
    mover_len = np.array([len(q) for _, q in movers], dtype=np.int64)
    status, rows, arrival, expanded = _search(
        np.ascontiguousarray(cs.nodes, dtype=np.int64), np.ascontiguousarray(cs.q),
        np.ascontiguousarray(cs._adj_start, dtype=np.int64),
        np.ascontiguousarray(cs._adj_rows, dtype=np.int64),
        np.ascontiguousarray(cs._adj_cost, dtype=np.float64), int(start), int(goal),
        int(horizon), np.ascontiguousarray(goal_rest, dtype=np.bool_),
        float(cs.grid.resolution), int(max_expansions), float(clearance), int(max_depth),
        ga, cert_a, settle, arms, rest_arm, rest_q, tables, mover_arm, mover_q, mover_len)
    for (_, _, table), row in zip(resting, tables, strict=True):
        table[:] = row  # (what this search decided, for the next one)
    return int(status), rows, int(arrival), int(expanded)


def new_table(cs: Any) -> np.ndarray:
    """An empty table of the edges decided against a reserved pose (for ``memo``).

    One entry per edge of the compressed rows and per node (its wait): -1 not
    decided, 0 blocked, 1 clear.
    """
    return np.full(len(cs._adj_rows) + len(cs.nodes), -1, dtype=np.int8)
