"""A lazily evaluated Cspace: nodes and edges are checked only when a search needs them.

The same graph as a full build would give under one node rule, evaluated on demand:

* **Nodes.** The configuration of a grid node is the closed-form IK solution
  (:mod:`robots.analytic_ik`) on the *start configuration's branch* (shoulder,
  elbow and wrist side are kept; each joint takes the 2 pi copy inside its
  limits nearest the start's value). So it depends on the node alone, never on
  the order of evaluation: a lazy and a full evaluation agree exactly. A node
  is evaluated (IK, obstacle and self-collision margins, singularity) the
  first time a search asks about it, in batches of a node's 26 neighbours.
  The removal reasons are those of :mod:`planner.cspace.build`:
  ``unreachable`` (the branch does not exist there), ``joint_limits`` (it
  exists outside the limits), ``obstacle``, ``self_collision``, ``singular``.
* **Edges.** :meth:`LazyCspace.neighbors` returns the *optimistic* edges: both
  ends kept and no joint moving more than ``max_joint_step``; the motion
  certificate of an edge (:func:`planner.cspace.check_motions`) runs only in
  :meth:`LazyCspace.certify`, when a path is about to be returned
  (:func:`lazy_search`: LazySP, Dellin & Srinivasa 2016, certifying every
  edge of the path found at once). An edge that fails is gone from then on;
  the searches see it as an edge-cost change to infinity (A* on the next round, LPA* through
  :meth:`planner.search.LPAStar.remove_edges`).

Heuristic: the length of the shortest path on the empty 26-neighbour grid
(:meth:`LazyCspace.heuristic`), admissible and consistent, and far tighter
than the Euclidean distance of the full build: the searches expand, and so
evaluate, fewer nodes (on Example 1's 10 mm grid 96,000 against 154,000) for
the same path costs.

Cache: :meth:`LazyCspace.snapshot` gives what was evaluated (nodes and edge
certificates), :meth:`LazyCspace.restore` takes an earlier snapshot of the same
inputs, whose entries then stand in for evaluations as the searches ask for
them, in the same order and with the same counts, so a warm run is a cold one,
only faster; :meth:`planner.cspace.cache.CspaceCache.lazy` keeps the
snapshots on disk.

Soundness: no path leaves :func:`lazy_search` with an edge that was not
certified. The tests compare lazy searches with searches on the completed
graph (:meth:`LazyCspace.complete`: every node evaluated, every edge
certified): the same path costs.

A grid of at most :data:`WHOLE_AT` nodes is evaluated whole instead
(:attr:`LazyCspace.whole`): every node by the same rule, in one batch, the
first time anything is asked (:meth:`LazyCspace.fill`); its optimistic edges
are then compressed rows, which the compiled LPA* searches
(:func:`planner.cspace.search.compiled_lpa`). A larger grid, evaluated node
by node as the searches go, is searched by the LPA* compiled for it
(:mod:`planner.cspace.lazy_lpa`), which evaluates what ``neighbors`` would
(:meth:`LazyCspace.evaluate_around`) and reads the failed certificates from
:attr:`LazyCspace.failed`.

Arms without a closed form, or with a free orientation, take the full
build's node rule instead (:attr:`LazyCspace.filled`): its flood fill
(:func:`planner.cspace.build.fill_nodes`) evaluates every node at once, up
front (:meth:`LazyCspace.fill`), so the nodes, their configurations and
margins are the full build's, bit for bit; only the edges are lazy, as above.

Limitation of the node rule: a joint whose range exceeds 2 pi takes the copy
nearest its start value, so the graph is cut where that joint is half a turn
from its start (the configuration jumps by a full turn and the edge exceeds
``max_joint_step``). A task that turns such a joint by more than pi needs the
full build, whose flood fill follows the joint continuously.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

from planner.cspace.build import analytic, fill_nodes, singularity_reference
from planner.cspace.graph import REMOVAL_REASONS, NodeStatus
from planner.cspace.motions import check_motions, node_margins
from planner.cspace.options import CspaceOptions
from planner.errors import NoPathFound, PlannerError
from planner.search import SearchResult
from planner.ssv.batch import kernel_backend
from planner.world import ArmBodies, Obstacles, arm_bodies, motion_bounds
from planner.world.grid import NEIGHBOR_OFFSETS, Grid
from robots import Robot, singularity_measure

__all__ = ["TILE", "WHOLE_AT", "LazyCspace", "lazy_available", "lazy_search", "merge_snapshots"]

#: Edge of the aligned cube of grid nodes evaluated together [nodes].
TILE = 6

#: Grids of at most this many nodes are evaluated whole at the first question, even by
#: the node-by-node rule (:attr:`LazyCspace.whole`): one batch costs less than the
#: searches' tiles and the Python LPA*, and the compiled LPA* then runs on the rows.
WHOLE_AT = 20_000

_SQRT2, _SQRT3 = math.sqrt(2.0), math.sqrt(3.0)
_UNREACHED = int(NodeStatus.UNREACHED)  # plain ints for the hot paths (enum lookups cost)
_ALL26 = np.arange(len(NEIGHBOR_OFFSETS))
_OFFSETS = np.ascontiguousarray(NEIGHBOR_OFFSETS, dtype=np.int64)

Node = tuple[int, int, int]


def lazy_available(robot: Robot, options: CspaceOptions) -> bool:
    """Whether the arm's lazy Cspace evaluates its nodes one by one.

    That takes a closed form and a fixed orientation; every other arm's lazy Cspace takes
    its nodes from the flood fill (:meth:`LazyCspace.fill`).
    """
    return options.orientation == "fixed" and analytic(robot) is not None


class LazyCspace:
    """One arm's Cspace, evaluated on demand (see the module docstring).

    Args:
        robot: The arm at its base.
        grid: The shared grid.
        obstacles: The cell's obstacles.
        start_q: Start configuration [rad] (by the node-by-node rule its IK branch is
            every node's; a filled Cspace's flood fill starts there).
        options: Construction options.
        rotation: The fixed end-effector orientation (3 x 3); default the start's
            (None with a free orientation).
    """

    lazy = True

    def __init__(self, robot: Robot, grid: Grid, obstacles: Obstacles, start_q: np.ndarray, *,
                 options: CspaceOptions | None = None,
                 rotation: np.ndarray | None = None) -> None:
        """Set up the arm's solver and empty tables."""
        opts = options or CspaceOptions()
        solver = analytic(robot) if opts.orientation == "fixed" else None
        self.robot, self.grid, self.options, self.obstacles = robot, grid, opts, obstacles
        self.start_q = np.asarray(start_q, dtype=float)
        self.rotation = (None if opts.orientation == "free"
                         else robot.ee_pose(self.start_q)[:3, :3] if rotation is None
                         else np.asarray(rotation, dtype=float))
        self._solver = solver
        #: The node rule: False, the closed form on the start's branch, node by node;
        #: True, the full build's flood fill, all nodes at once (:meth:`fill`).
        self.filled = solver is None
        #: Node by node, but the grid is small (at most :data:`WHOLE_AT` nodes): every
        #: grid node in one batch (:meth:`fill`), and the edges as :attr:`filled`'s.
        self.whole = solver is not None and grid.size <= WHOLE_AT
        #: Every node evaluated at once (:attr:`filled` or :attr:`whole`; :meth:`fill`).
        self.at_once = self.filled or self.whole
        self._fill_done = False
        self._fill_lock = threading.Lock()
        self._graph: _FilledGraph | None = None
        self.branch = -1 if solver is None else int(solver.branch_of(self.start_q[None])[0])
        self.bodies: ArmBodies = arm_bodies(robot, opts.collision)
        self._cutoff = max(opts.singularity_threshold,
                           opts.singularity_ratio * singularity_reference(robot))
        self._status = np.full(grid.size, NodeStatus.UNREACHED, dtype=np.int8)
        self._row = np.full(grid.size, -1, dtype=np.int64)  # flat index -> row of kept nodes
        self._Q = np.zeros((64, robot.nq))  # kept configurations, grown by doubling
        self._M: np.ndarray | None = None  # their margins (obstacles, then self pairs)
        # their axis distances (the motion bounds' rho), computed the first time an edge
        # at the row is certified: row -> its slot in _R (-1: none yet), and the slots
        # ((nq, K) [m] each), only as many as rows asked about
        self._R: np.ndarray | None = None
        self._R_slot = np.zeros(0, dtype=np.int64)
        self._R_used = 0
        self._kept = 0
        self._adj: dict[Node, tuple[tuple[Node, float], ...]] = {}
        self._edges: dict[tuple[Node, Node], bool] = {}
        #: The edges whose certificate failed, (lesser end, other end), in the order found
        #: (:mod:`planner.cspace.lazy_lpa` reads what is new since it last looked).
        self.failed: list[tuple[Node, Node]] = []
        self._shape = np.asarray(grid.shape)
        self._strides = np.array([grid.shape[1] * grid.shape[2], grid.shape[2], 1])
        self._offset_cost = grid.resolution * np.sqrt((NEIGHBOR_OFFSETS ** 2).sum(axis=1))
        self._offset_flat = NEIGHBOR_OFFSETS @ self._strides
        self._offsets = [tuple(int(v) for v in o) for o in NEIGHBOR_OFFSETS]
        self._costs = self._offset_cost.tolist()
        self._offset_index = {o: i for i, o in enumerate(self._offsets)}
        self._dims = tuple(int(v) for v in grid.shape)
        self._cube = np.stack(np.meshgrid(*(np.arange(TILE),) * 3, indexing="ij"),
                              -1).reshape(-1, 3)
        self.evaluated = 0
        #: Wall time spent evaluating nodes so far [s] (:meth:`fill` and the tiles).
        self.evaluate_s = 0.0
        self.certified = 0
        self.rejected_edges = {"joint_step": 0, "motion": 0}
        # what an earlier run evaluated (restore): used in place of evaluating, never shown
        # to the searches before this run asks, so a warm run behaves as a cold one
        self._pre_status: np.ndarray | None = None
        self._pre_row: np.ndarray | None = None
        self._pre_q = np.zeros((0, robot.nq))
        self._pre_m = np.zeros((0, 0))
        self._pre_edges: dict[tuple[Node, Node], bool] = {}
        self._dirty = False
        #: Where :meth:`persist` writes (set by :meth:`planner.cspace.cache.CspaceCache.lazy`).
        self.persist_to: Callable[[LazyCspace], None] | None = None

    # -- nodes -----------------------------------------------------------------------------
    def _flat(self, nodes: np.ndarray) -> np.ndarray:
        return self.grid.flat(np.asarray(nodes, dtype=int).reshape(-1, 3))

    def _evaluate(self, flat: np.ndarray) -> None:
        """Evaluate the grid nodes (flat indices) not evaluated yet, with their tiles.

        Every node asked for brings the whole aligned tile of ``TILE``^3 grid
        nodes it lies in, all in one batch: a batch costs far more than a
        node, and a search that needs a node soon needs its neighbours.
        """
        if self.at_once:  # (fill times itself)
            self.fill()
            return
        t0 = time.perf_counter()
        try:
            self._evaluate_tiles(flat)
        finally:
            self.evaluate_s += time.perf_counter() - t0

    def _evaluate_tiles(self, flat: np.ndarray) -> None:
        """:meth:`_evaluate` by the node-by-node rule."""
        flat = flat[self._status[flat] == _UNREACHED]
        if not flat.size:
            return
        shape = self._shape
        tshape = -(-shape // TILE)  # tiles per axis
        tid = np.unique((self.grid.unflat(flat) // TILE) @ np.array([tshape[1] * tshape[2],
                                                                      tshape[2], 1]))
        tiles = np.stack(np.unravel_index(tid, tuple(tshape)), axis=-1)
        nodes = (tiles[:, None, :] * TILE + self._cube[None]).reshape(-1, 3)
        nodes = nodes[np.all(nodes < shape, axis=1)]
        flat = nodes @ self._strides  # distinct tiles: distinct nodes
        flat = flat[self._status[flat] == _UNREACHED]
        self.evaluated += flat.size
        if self._pre_status is not None:  # an earlier run's results for these nodes
            known = self._pre_status[flat] != _UNREACHED
            if known.any():
                self._recall(flat[known])
                flat = flat[~known]
                if not flat.size:
                    return
        self._dirty = True  # something new for the cache
        pos = self.grid.position(self.grid.unflat(flat))
        poses = np.repeat(np.eye(4)[None], flat.size, axis=0)
        poses[:, :3, :3] = self.rotation
        poses[:, :3, 3] = pos
        q, exists, valid = self._solver.on_branch(poses, self.branch, self.start_q)
        status = np.where(valid, NodeStatus.KEPT,
                          np.where(exists, NodeStatus.JOINT_LIMITS, NodeStatus.UNREACHABLE))
        rows = np.flatnonzero(valid)
        if rows.size:
            qv = q[rows]
            m = node_margins(self.bodies, qv, self.obstacles, self.options.clearance)
            k = len(self.bodies)
            bad_obs = m[:, :k].min(axis=1, initial=np.inf) < 0
            bad_self = ~bad_obs & (m[:, k:].min(axis=1, initial=np.inf) < 0)
            chain = self.robot.chain
            _, _, jac = chain.frame_jacobians(qv, self.robot.ee_joint, self.robot.ee_placement)
            bad_sing = ~bad_obs & ~bad_self & (singularity_measure(jac) <= self._cutoff)
            st = np.full(rows.size, NodeStatus.KEPT, dtype=np.int8)
            st[bad_obs] = NodeStatus.OBSTACLE
            st[bad_self] = NodeStatus.SELF_COLLISION
            st[bad_sing] = NodeStatus.SINGULAR
            status[rows] = st
            good = st == NodeStatus.KEPT
            self._store(flat[rows[good]], qv[good], m[good])
        self._status[flat] = status

    def fill(self, progress: Callable[[int, int], None] | None = None) -> None:
        """Every node at once, once: a :attr:`filled` or :attr:`whole` Cspace (else nothing).

        Filled: the nodes, their configurations and margins are those of
        :func:`planner.cspace.build_cspace` (its steps 1 and 2,
        :func:`planner.cspace.build.fill_nodes`), or of a restored snapshot of
        the same inputs. Whole: every grid node by the node-by-node rule, in
        one batch (the restored ones recalled). The edges stay lazy either way.

        Args:
            progress: Called as ``progress(done, total_estimate)`` after each layer.
        """
        if not self.at_once or self._fill_done:
            return
        with self._fill_lock:  # (from a worker thread, or the first question)
            if self._fill_done:
                return
            saved = (self._status.copy(), self._row.copy(), self._kept, self.evaluated,
                     self._Q, self._M, self._dirty)
            t0 = time.perf_counter()
            try:
                self._fill(progress)
            except BaseException:  # nothing half done: as before the call
                (self._status, self._row, self._kept, self.evaluated, self._Q, self._M,
                 self._dirty) = saved
                self._graph = None
                raise
            finally:
                self.evaluate_s += time.perf_counter() - t0
            self._fill_done = True

    def _fill(self, progress: Callable[[int, int], None] | None) -> None:
        """:meth:`fill`'s work (under its lock; it marks it done)."""
        if self.whole:  # the node-by-node rule, every grid node in one batch
            self._evaluate_tiles(np.arange(self.grid.size, dtype=np.int64))
            self._index_graph()
            return
        if self._pre_status is not None:  # an earlier run filled the same inputs
            flat = np.flatnonzero(self._pre_status != _UNREACHED)
            self._recall(flat)
        else:
            nodes = fill_nodes(self.robot, self.grid, self.obstacles, self.start_q,
                               options=self.options, rotation=self.rotation, progress=progress)
            flat = np.flatnonzero(nodes.status != _UNREACHED)
            self._store(nodes.kept_flat, nodes.kept_q, nodes.kept_margins)
            self._status[flat] = nodes.status[flat]
            self._dirty = True
        self.evaluated = int(flat.size)
        self._index_graph()

    def _index_graph(self, chunk: int = 20000) -> None:
        """The optimistic edges of every kept node, as compressed rows (filled or whole).

        Row r's entries are :meth:`neighbors`' of the node of row r, in its order
        (the 26 offsets in :data:`NEIGHBOR_OFFSETS` order, kept ends within the
        joint step, the same comparisons), before any certificate.
        """
        n = self._kept
        flat_of = np.empty(n, dtype=np.int64)
        kept = np.flatnonzero(self._row >= 0)
        flat_of[self._row[kept]] = kept
        nodes = self.grid.unflat(flat_of).astype(np.int64)
        q = self._Q[:n]
        if kernel_backend() == "numba":  # the same rows, compiled
            from planner.cspace.fill_kernels import optimistic_rows

            start, rows_c, o = optimistic_rows(
                np.ascontiguousarray(nodes), self._shape.astype(np.int64), self._row,
                np.ascontiguousarray(q), _OFFSETS, float(self.options.max_joint_step))
            self._graph = _FilledGraph(self, nodes, start, rows_c, self._offset_cost[o],
                                       [tuple(v) for v in nodes.tolist()])
            return
        counts = np.zeros(n, dtype=np.int64)
        rows, offs = [], []
        for lo in range(0, n, chunk):
            nb = nodes[lo:lo + chunk, None, :] + NEIGHBOR_OFFSETS[None]
            inside = np.all((nb >= 0) & (nb < self._shape), axis=2)
            nrow = np.where(inside, self._row[np.where(inside, nb @ self._strides, 0)], -1)
            ok = nrow >= 0
            dq = np.abs(q[np.where(ok, nrow, 0)] - q[lo:lo + chunk, None, :]).max(axis=2)
            ok &= dq <= self.options.max_joint_step
            counts[lo:lo + chunk] = ok.sum(axis=1)
            r, o = np.nonzero(ok)  # row by row, each in offset order
            rows.append(nrow[r, o])
            offs.append(o)
        start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=start[1:])
        o = np.concatenate(offs) if offs else np.zeros(0, dtype=np.int64)
        self._graph = _FilledGraph(
            self, nodes, start, np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64),
            self._offset_cost[o], [tuple(v) for v in nodes.tolist()])

    def _recall(self, flat: np.ndarray) -> None:
        """Take nodes' status, configuration and margins from the restored tables."""
        status = self._pre_status[flat]
        kept = flat[status == NodeStatus.KEPT]
        rows = self._pre_row[kept]
        self._store(kept, self._pre_q[rows], self._pre_m[rows])
        self._status[flat] = status

    def _store(self, flat: np.ndarray, q: np.ndarray, m: np.ndarray) -> None:
        """Append kept nodes' configurations and margins."""
        n = len(flat)
        if not n:
            return
        need = self._kept + n
        if self._M is None:
            self._M = np.zeros((len(self._Q), m.shape[1]))
        if need > len(self._Q):
            cap = max(need, 2 * len(self._Q))
            self._Q = np.vstack([self._Q, np.zeros((cap - len(self._Q), self._Q.shape[1]))])
            self._M = np.vstack([self._M, np.zeros((cap - len(self._M), self._M.shape[1]))])
        self._Q[self._kept:need] = q
        self._M[self._kept:need] = m
        self._row[flat] = np.arange(self._kept, need)
        self._kept = need

    def _axis_rows(self, rows: np.ndarray) -> np.ndarray:
        """The axis distances (:meth:`planner.world.MotionBounds.axis_distances`) of kept rows.

        Each row's are computed once, when first asked for (row by row, so the same
        values as for the rows alone), and kept: a node's edges are certified a few
        at a time, as the searches reach them. Only the rows asked about take room.
        """
        if len(self._R_slot) < self._kept:
            grown = np.full(len(self._Q), -1, dtype=np.int64)
            grown[:len(self._R_slot)] = self._R_slot
            self._R_slot = grown
        todo = np.unique(rows[self._R_slot[rows] < 0])
        if todo.size:
            rho = motion_bounds(self.robot).axis_distances(self._Q[todo])
            need = self._R_used + todo.size
            if self._R is None or need > len(self._R):
                cap = max(need, 2 * (0 if self._R is None else len(self._R)), 64)
                room = np.zeros((cap,) + rho.shape[1:])
                if self._R is not None:
                    room[:self._R_used] = self._R[:self._R_used]
                self._R = room
            self._R[self._R_used:need] = rho
            self._R_slot[todo] = np.arange(self._R_used, need)
            self._R_used = need
        return self._R[self._R_slot[rows]]

    def _config_of(self, f: int) -> np.ndarray | None:
        r = self._row[f]
        return None if r < 0 else self._Q[r]

    def status(self, node: Node) -> NodeStatus:
        """The node's status (evaluating it)."""
        f = self._flat(np.array(node))
        self._evaluate(f)
        return NodeStatus(int(self._status[f[0]]))

    def __contains__(self, node: object) -> bool:
        """Whether a grid node is kept (evaluating it)."""
        try:
            n = np.asarray(node, dtype=int).reshape(3)
        except (TypeError, ValueError):
            return False
        if np.any(n < 0) or np.any(n >= np.asarray(self.grid.shape)):
            return False
        return self.status(tuple(int(v) for v in n)) == NodeStatus.KEPT

    def __len__(self) -> int:
        """Kept nodes among those evaluated so far."""
        return int(self._kept)

    def config(self, node: Node) -> np.ndarray:
        """The node's configuration [rad] (it must be kept)."""
        if self._graph is not None:  # a kept node's row is its graph row
            r = self._graph._index.get(tuple(map(int, node)))
            if r is not None:
                return self._Q[r]
        f = int(self._flat(np.array(node))[0])
        self._evaluate(np.array([f]))
        q = self._config_of(f)
        if q is None:
            raise PlannerError(f"grid node {list(node)} is not in the Cspace "
                               f"({self.why_not(node)})")
        return q

    def position(self, node: Node) -> np.ndarray:
        """The node's end-effector position [m]."""
        return self.grid.position(np.array([node]))[0]

    def why_not(self, node: Node) -> str:
        """Why a grid node is not in the Cspace."""
        st = self.status(node)
        if st == NodeStatus.KEPT:
            return "it is in the Cspace"
        if st == NodeStatus.UNREACHED:
            return "the flood fill from the start never reached it (cut off by unreachable nodes)"
        return st.reason

    def counts(self) -> dict[str, int]:
        """Evaluated nodes per outcome, and the edges certified so far."""
        st = self._status
        out = {"evaluated": int(self.evaluated), "kept": int(self._kept)}
        for i, r in enumerate(REMOVAL_REASONS):
            out[r] = int(np.sum(st == 1 + i))
        out["edges_certified"] = int(self.certified)
        out["edges_rejected"] = int(self.rejected_edges["motion"])
        return out

    # -- the graph -------------------------------------------------------------------------
    def neighbors(self, node: Node) -> tuple[tuple[Node, float], ...]:
        """Optimistic edges of a kept node: kept neighbours within the joint step [m]."""
        adj = self._adj.get(node)
        if adj is not None:
            return adj
        if self.at_once:
            return self._filled_neighbors(node)
        i, j, k = node
        if kernel_backend() == "numba":  # the same selection, compiled (once evaluated)
            from planner.cspace.fill_kernels import node_neighbors

            sel = np.empty(len(_OFFSETS), dtype=np.int64)
            m = node_neighbors(i, j, k, self._shape, self._status, self._row, self._Q,
                               _OFFSETS, float(self.options.max_joint_step), _UNREACHED, sel)
            if m >= 0:
                return self._neighbor_tuple(node, sel[:m].tolist())
        which, flat, f0 = self._around(node)
        r0 = self._row[f0]
        out: tuple[tuple[Node, float], ...] = ()
        if r0 >= 0:
            rows = self._row[flat]
            keep = np.flatnonzero(rows >= 0)
            dq = np.abs(self._Q[rows[keep]] - self._Q[r0]).max(axis=1)
            return self._neighbor_tuple(
                node, which[keep[dq <= self.options.max_joint_step]].tolist())
        self._adj[node] = out
        return out

    def _around(self, node: Node) -> tuple[np.ndarray, np.ndarray, int]:
        """A grid node's neighbourhood, evaluated: (offset indices, flat indices, its own).

        The node and its grid neighbours (the offsets inside the grid) are evaluated
        where one of them is not yet, with their tiles (:meth:`_evaluate`).
        """
        i, j, k = node
        d0, d1, d2 = self._dims
        f0 = int(i * self._strides[0] + j * self._strides[1] + k)
        if 0 < i < d0 - 1 and 0 < j < d1 - 1 and 0 < k < d2 - 1:
            which = _ALL26  # an interior node: all 26 neighbours are grid nodes
        else:
            nb = np.asarray(node, dtype=np.int64)[None] + NEIGHBOR_OFFSETS
            which = np.flatnonzero(np.all((nb >= 0) & (nb < self._shape), axis=1))
        flat = self._offset_flat[which] + f0
        status = self._status
        if status[f0] == _UNREACHED or (status[flat] == _UNREACHED).any():
            self._evaluate(np.append(flat, f0))
        return which, flat, f0

    def evaluate_around(self, node: Node) -> None:
        """Evaluate what :meth:`neighbors` evaluates for a grid node (node by node).

        The node and its grid neighbours, with their tiles, where one is not
        evaluated yet; nothing else changes. The compiled search over a Cspace
        evaluated node by node (:mod:`planner.cspace.lazy_lpa`) calls it where
        ``neighbors`` would evaluate, so both evaluate the same nodes.
        """
        self._around(node)

    def _neighbor_tuple(self, node: Node, sel: list[int]) -> tuple[tuple[Node, float], ...]:
        """The edges of ``node`` to the neighbours at these offsets (indices), kept.

        Those whose certificate failed are left out.
        """
        i, j, k = node
        edges, offsets, costs = self._edges, self._offsets, self._costs
        res = []
        for n in sel:
            a, b, c = offsets[n]
            m = (i + a, j + b, k + c)
            if edges and edges.get(_key(node, m)) is False:
                continue
            res.append((m, costs[n]))
        out = tuple(res)
        self._adj[node] = out
        return out

    def _filled_neighbors(self, node: Node) -> tuple[tuple[Node, float], ...]:
        """:meth:`neighbors` of a filled Cspace, read from its compressed rows."""
        self.fill()
        gr = self._graph
        r0 = gr._index.get(node, -1)
        out: tuple[tuple[Node, float], ...] = ()
        if r0 >= 0:
            lo, hi = int(gr._adj_start[r0]), int(gr._adj_start[r0 + 1])
            names, edges = gr._node_t, self._edges
            out = tuple((names[m], c) for m, c in zip(gr._adj_rows[lo:hi].tolist(),
                                                      gr._adj_cost[lo:hi].tolist(), strict=True)
                        if not (edges and edges.get(_key(node, names[m])) is False))
        self._adj[node] = out
        return out

    def compiled_graph(self) -> _FilledGraph | None:
        """The compressed rows of a filled or whole Cspace (None: evaluated node by node)."""
        if not self.at_once:
            return None
        self.fill()
        return self._graph

    def heuristic(self, node: Node, goal: Node) -> float:
        """Length of the shortest 26-neighbour grid path between the nodes [m] (consistent).

        With the offsets sorted ``a <= b <= c`` [nodes]: ``a`` diagonal steps
        (sqrt 3), ``b - a`` face-diagonal ones (sqrt 2) and ``c - b`` straight
        ones, times the resolution: the cost of the best path if no node were
        removed, so it never overestimates, and one step changes it by at most
        that step's cost. It is much tighter than the Euclidean distance (which
        the full build keeps, as the paper's A* does): on a fine grid the search
        expands and evaluates far fewer nodes, for the same path costs.
        """
        a, b, c = sorted((abs(node[0] - goal[0]), abs(node[1] - goal[1]),
                          abs(node[2] - goal[2])))
        return self.grid.resolution * (_SQRT3 * a + _SQRT2 * (b - a) + (c - b))

    def edge_cost(self, a: Node, b: Node) -> float:
        """Cost of the grid edge between 26-neighbours ``a`` and ``b`` [m], as listed."""
        return self._costs[self._offset_index[(b[0] - a[0], b[1] - a[1], b[2] - a[2])]]

    def known(self, a: Node, b: Node) -> bool | None:
        """The certificate of edge a-b if it has run (True: free), else None."""
        return self._edges.get(_key(a, b))

    def certify(self, edges: Sequence[tuple[Node, Node]]) -> np.ndarray:
        """Certify edges (optimistic ones, both ends kept) once each; (E,) True where free.

        An edge that fails is removed from both ends' neighbour lists. Each edge
        is certified as the motion from its lesser end (in the nodes' order) to
        the other, whichever way it is asked for: the motion a full build
        certifies, so a filled Cspace's certificates are the full build's, bit for bit.
        """
        out = np.zeros(len(edges), dtype=bool)
        todo = []
        if len(edges):
            ends = self._flat(np.array([e[0] for e in edges] + [e[1] for e in edges]))
            self._evaluate(ends)
            if np.any(self._row[ends] < 0):
                raise PlannerError("certify: both ends of every edge must be kept nodes")
        keys = [_key(a, b) for a, b in edges]
        known = self._edges
        for i, k in enumerate(keys):
            v = known.get(k)
            if v is None:
                todo.append(i)
            else:
                out[i] = v
        if todo:
            free = np.zeros(len(todo), dtype=bool)
            fresh = []
            for t, i in enumerate(todo):  # an earlier run's certificate, where there is one
                v = self._pre_edges.get(keys[i])
                if v is None:
                    fresh.append(t)
                else:
                    free[t] = v
            if fresh:  # each from its lesser end, as the full build certifies it
                ends = np.array([keys[todo[t]] for t in fresh])  # (F, 2, 3)
                fa, fb = self._flat(ends[:, 0]), self._flat(ends[:, 1])
                ra, rb = self._row[fa], self._row[fb]
                q0, q1 = self._Q[ra], self._Q[rb]
                m0, m1 = self._M[ra], self._M[rb]
                rho = self._axis_rows(np.concatenate([ra, rb]))
                free[fresh] = check_motions(
                    self.bodies, q0, q1, self.obstacles, self.options.clearance,
                    margin0=m0, margin1=m1, rho0=rho[:ra.size], rho1=rho[ra.size:],
                    max_depth=self.options.max_depth)
                self._dirty = True
            self.certified += len(todo)
            for i, ok in zip(todo, free, strict=True):
                a, b = edges[i]
                known[keys[i]] = bool(ok)
                out[i] = bool(ok)
                if not ok:
                    self.rejected_edges["motion"] += 1
                    self.failed.append(keys[i])
                    for x, y in ((a, b), (b, a)):
                        if x in self._adj:
                            self._adj[x] = tuple(e for e in self._adj[x] if e[0] != y)
        return out

    # -- what was evaluated, for the disk cache --------------------------------------------
    def snapshot(self) -> dict[str, np.ndarray]:
        """Everything evaluated so far, this run's and the restored tables', as arrays.

        ``flat`` / ``status``: the evaluated grid nodes and their status;
        ``kept_flat`` / ``q`` / ``margins``: the kept ones' configurations [rad]
        and margins [m]; ``edge_a`` / ``edge_b`` / ``edge_free``: the certified
        edges (flat indices of their ends) and their certificates; ``filled``
        ``(1,)``: True when the nodes are a whole flood fill (:meth:`fill`).
        """
        status = self._status.copy()
        if self._pre_status is not None:
            fill = status == _UNREACHED
            status[fill] = self._pre_status[fill]
        flat = np.flatnonzero(status != _UNREACHED)
        kept_flat = flat[status[flat] == NodeStatus.KEPT]
        q = np.zeros((kept_flat.size, self.robot.nq))
        width = self._M.shape[1] if self._M is not None else self._pre_m.shape[1]
        m = np.zeros((kept_flat.size, width))
        mine = self._row[kept_flat]
        have = mine >= 0
        if have.any():  # (this run may have kept nothing: then there is no _M)
            q[have], m[have] = self._Q[mine[have]], self._M[mine[have]]
        if (~have).any():
            pre = self._pre_row[kept_flat[~have]]
            q[~have], m[~have] = self._pre_q[pre], self._pre_m[pre]
        certs = {**self._pre_edges, **self._edges}
        ends = np.array([[*a, *b] for a, b in certs], dtype=np.int64).reshape(-1, 6)
        filled = self.filled and (self._fill_done or self._pre_status is not None)
        return {"flat": flat.astype(np.int64), "status": status[flat].astype(np.int8),
                "filled": np.array([filled]),
                "kept_flat": kept_flat.astype(np.int64), "q": q, "margins": m,
                "edge_a": self._flat(ends[:, :3]) if len(ends) else np.zeros(0, np.int64),
                "edge_b": self._flat(ends[:, 3:]) if len(ends) else np.zeros(0, np.int64),
                "edge_free": np.array(list(certs.values()), dtype=bool)}

    def fits(self, arrays: dict[str, np.ndarray]) -> bool:
        """Whether ``arrays`` can be a :meth:`snapshot` of this Cspace's inputs.

        Not: a missing array or another dtype, wrong shapes, indices outside the
        grid, repeated nodes, kept nodes that are not those of status kept,
        configurations that are not finite, NaN margins; for an arm whose nodes
        come from the flood fill, a snapshot that does not hold a whole one.
        """
        if self.filled:
            done = arrays.get("filled")
            if not (isinstance(done, np.ndarray) and done.dtype == np.bool_
                    and done.shape == (1,) and bool(done[0])):
                return False
        want = {"flat": np.int64, "status": np.int8, "kept_flat": np.int64, "q": np.float64,
                "margins": np.float64, "edge_a": np.int64, "edge_b": np.int64,
                "edge_free": np.bool_}
        got = {k: arrays.get(k) for k in want}
        if not all(isinstance(v, np.ndarray) and v.dtype == want[k] for k, v in got.items()):
            return False  # a missing array, or another type: not ours
        flat, status, kept, q, m = (got[k] for k in ("flat", "status", "kept_flat", "q",
                                                     "margins"))
        ea, eb, ok = got["edge_a"], got["edge_b"], got["edge_free"]
        size = self.grid.size
        width = len(self.bodies) + len(getattr(self.bodies, "self_pairs", ()))
        return (flat.ndim == 1 and status.shape == flat.shape and kept.ndim == 1
                and q.shape == (kept.size, self.robot.nq) and m.shape == (kept.size, width)
                and ea.shape == eb.shape == ok.shape and ea.ndim == 1
                and all(x.size == 0 or (x.min() >= 0 and x.max() < size)
                        for x in (flat, kept, ea, eb))
                and np.unique(flat).size == flat.size and np.unique(kept).size == kept.size
                and bool(np.isfinite(q).all()) and not bool(np.isnan(m).any())
                and bool(np.all((status >= int(NodeStatus.KEPT))
                                & (status <= max(int(s) for s in NodeStatus))))
                and np.array_equal(np.sort(kept), np.sort(flat[status == NodeStatus.KEPT])))

    def restore(self, arrays: dict[str, np.ndarray]) -> bool:
        """Take an earlier run's :meth:`snapshot` (of the same inputs) as known results.

        Nothing is shown to the searches before they ask: a node or edge they
        ask about is taken from these tables instead of being evaluated, with
        the same counts, so the run is the one without them (only the internal
        row order of the kept nodes may differ, which nothing reads). Returns
        False (and takes nothing) when the arrays do not :meth:`fits` this Cspace.
        """
        if not self.fits(arrays):
            return False
        flat, status, kept = arrays["flat"], arrays["status"], arrays["kept_flat"]
        pre = np.full(self.grid.size, _UNREACHED, dtype=np.int8)
        pre[flat] = status
        row = np.full(self.grid.size, -1, dtype=np.int64)
        row[kept] = np.arange(kept.size)
        na, nb = self.grid.unflat(arrays["edge_a"]), self.grid.unflat(arrays["edge_b"])
        self._pre_edges = {
            _key(tuple(a), tuple(b)): bool(v)
            for a, b, v in zip(na.tolist(), nb.tolist(), arrays["edge_free"].tolist(),
                               strict=True)}
        self._pre_status, self._pre_row = pre, row
        self._pre_q, self._pre_m = arrays["q"], arrays["margins"]
        return True

    def persist(self) -> None:
        """Write what was evaluated to the cache this Cspace came from (if any, if new)."""
        if self.persist_to is not None and self._dirty:
            self.persist_to(self)
            self._dirty = False

    def complete(self) -> LazyCspace:
        """Evaluate every node reachable from the start's node and certify every edge.

        The graph is then the full build under the same node rule (for tests and
        for reports that need the total node count).
        """
        start = tuple(int(v) for v in self.grid.near(self.robot.ee_position(self.start_q))[0])
        if start not in self:
            return self
        seen = {start}
        todo = [start]
        while todo:
            n = todo.pop()
            adj = self.neighbors(n)
            ok = self.certify([(n, m) for m, _ in adj])
            for (m, _), k in zip(adj, ok, strict=True):
                if k and m not in seen:
                    seen.add(m)
                    todo.append(m)
        return self


class _FilledGraph:
    """A filled or whole :class:`LazyCspace`'s optimistic graph as rows, for the compiled LPA*.

    The attributes :class:`planner.cspace.search.CompiledLPAStar` reads of a full
    Cspace (``nodes``, ``_index``, ``_node_t``, ``_adj_start``, ``_adj_rows``,
    ``_adj_cost``, ``grid``), the Cspace's ``neighbors`` and ``heuristic``, its
    heuristic for every row (:meth:`heuristic_rows`) and the entries of the edges
    whose certificate failed so far (:meth:`failed_entries`).
    """

    lazy = True

    def __init__(self, cs: LazyCspace, nodes: np.ndarray, start: np.ndarray, rows: np.ndarray,
                 cost: np.ndarray, names: list[Node]) -> None:
        """Keep the arrays (read-only)."""
        for a in (nodes, start, rows, cost):
            a.setflags(write=False)
        self.cspace, self.grid, self.nodes = cs, cs.grid, nodes
        self._adj_start, self._adj_rows, self._adj_cost = start, rows, cost
        self._node_t = names
        self._index = {t: r for r, t in enumerate(names)}

    def neighbors(self, node: Node) -> tuple[tuple[Node, float], ...]:
        """The Cspace's :meth:`LazyCspace.neighbors`."""
        return self.cspace.neighbors(node)

    def heuristic(self, node: Node, goal: Node) -> float:
        """The Cspace's :meth:`LazyCspace.heuristic`."""
        return self.cspace.heuristic(node, goal)

    def heuristic_rows(self, goal: Node) -> np.ndarray:
        """:meth:`LazyCspace.heuristic` from every row's node to ``goal`` [m], the same bits."""
        d = np.sort(np.abs(self.nodes - np.asarray(goal, dtype=np.int64)), axis=1)
        a, b, c = d[:, 0], d[:, 1], d[:, 2]
        return self.grid.resolution * (_SQRT3 * a + _SQRT2 * (b - a) + (c - b))

    def entry(self, a: Node, b: Node) -> int:
        """The entry of edge ``a -> b`` in ``a``'s row (-1: none)."""
        ra, rb = self._index.get(a, -1), self._index.get(b, -1)
        if ra < 0 or rb < 0:
            return -1
        lo, hi = int(self._adj_start[ra]), int(self._adj_start[ra + 1])
        hit = np.flatnonzero(self._adj_rows[lo:hi] == rb)
        return int(lo + hit[0]) if hit.size else -1

    def failed_entries(self) -> np.ndarray:
        """The entries (both directions) of the edges whose certificate failed."""
        out = [self.entry(x, y) for (a, b), ok in self.cspace._edges.items() if not ok
               for x, y in ((a, b), (b, a))]
        return np.array([e for e in out if e >= 0], dtype=np.int64)


def _key(a: Node, b: Node) -> tuple[Node, Node]:
    return (a, b) if a <= b else (b, a)


def merge_snapshots(mine: dict[str, np.ndarray],
                    theirs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The union of two :meth:`LazyCspace.snapshot` of the same inputs (``mine`` first).

    For the disk cache, when two runs add to one entry: a node or edge in both
    is the same result (the node rule and the certificate depend on it alone),
    so either copy will do.
    """
    out = {}
    flat = np.concatenate([mine["flat"], theirs["flat"]])
    _, first = np.unique(flat, return_index=True)
    out["flat"] = flat[first]
    out["status"] = np.concatenate([mine["status"], theirs["status"]])[first]
    kept = np.concatenate([mine["kept_flat"], theirs["kept_flat"]])
    _, first = np.unique(kept, return_index=True)
    out["kept_flat"] = kept[first]
    for k in ("q", "margins"):
        out[k] = np.concatenate([mine[k], theirs[k]])[first]
    a = np.concatenate([mine["edge_a"], theirs["edge_a"]])
    b = np.concatenate([mine["edge_b"], theirs["edge_b"]])
    pair = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    _, first = np.unique(pair, axis=0, return_index=True) if len(pair) else (None, [])
    first = np.sort(np.asarray(first, dtype=np.int64))
    out["edge_a"], out["edge_b"] = a[first], b[first]
    out["edge_free"] = np.concatenate([mine["edge_free"], theirs["edge_free"]])[first]
    out["filled"] = np.array([any(bool(np.all(x.get("filled", False))) for x in (mine, theirs))])
    return out


def lazy_search(cs: LazyCspace, search: Callable[[], SearchResult],
                on_removed: Callable[[list[tuple[Node, Node, float]]], None] | None = None,
                max_rounds: int = 100_000) -> SearchResult:
    """LazySP: search on the optimistic graph, certify the path's edges, repeat until clear.

    Args:
        cs: The lazy Cspace.
        search: One search on the current graph (A* from scratch, or an LPA* ``plan``).
        on_removed: Told the edges (a, b, cost) that failed, before the next search
            (LPA*: :meth:`planner.search.LPAStar.remove_edges`).
        max_rounds: Budget of rounds.

    Returns:
        The result of the last search: every edge of its path is certified.
        ``expanded`` and ``generated`` are summed over the rounds.

    Raises:
        NoPathFound: No path is left.
    """
    expanded = generated = 0
    for _ in range(max_rounds):
        res = search()
        expanded += res.expanded
        generated += res.generated
        edges = list(itertools.pairwise(res.path))
        ok = cs.certify(edges)
        if ok.all():
            return SearchResult(path=res.path, cost=res.cost, expanded=expanded,
                                generated=generated, quantised_cost=res.quantised_cost,
                                quantum=res.quantum)
        if on_removed is not None:
            bad = [(a, b, cs.edge_cost(a, b)) for (a, b), k in zip(edges, ok, strict=True)
                   if not k]
            on_removed(bad)
    raise NoPathFound(None, None, expanded, generated)
