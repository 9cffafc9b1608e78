"""The Cspace graph of one arm: kept nodes, their configurations, edges and node status."""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planner.cspace.options import CspaceOptions
from planner.world.grid import Grid
from robots import Robot

__all__ = ["REMOVAL_REASONS", "ArmCspace", "NodeStatus", "assemble", "cspace_from_arrays"]

Node = tuple[int, int, int]


class NodeStatus(enum.IntEnum):
    """What the construction decided about a grid node (stored as int8 per node)."""

    UNREACHED = -1  #: never reached by the flood fill from the start
    KEPT = 0  #: in the Cspace
    UNREACHABLE = 1  #: IK does not converge
    JOINT_LIMITS = 2  #: IK stalls with a joint resting on its limit
    OBSTACLE = 3  #: a body closer than the clearance to an obstacle
    SELF_COLLISION = 4  #: two checked bodies of the arm closer than the clearance
    SINGULAR = 5  #: the singularity measure at or below the cut-off

    @property
    def reason(self) -> str:
        """The removal reason's name (``"self_collision"``...), as in :data:`REMOVAL_REASONS`."""
        return self.name.lower()


#: Removal reasons in status order: ``NodeStatus(1 + i).reason == REMOVAL_REASONS[i]``.
REMOVAL_REASONS = tuple(s.reason for s in NodeStatus if s > NodeStatus.KEPT)


def _frozen(a: np.ndarray) -> np.ndarray:
    out = np.array(a)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class ArmCspace:
    """The Cspace of one arm: kept nodes, their configurations and edges.

    It is the graph searched by :mod:`planner.search` (``neighbors``,
    ``heuristic``). Arrays are read-only.

    Attributes:
        robot: The arm.
        grid: The shared grid.
        options: Construction options.
        nodes: Kept nodes, shape (M, 3) integers.
        q: Their configurations, shape (M, nq) [rad].
        start_q: Configuration at the exact start position [rad].
        rotation: Fixed end-effector orientation (3 x 3), or None.
        evaluated: Number of grid nodes on which IK was run.
        removed: Removed nodes per reason (:data:`REMOVAL_REASONS`).
        edges: Number of undirected edges.
        rejected_edges: Neighbouring kept pairs not joined, by reason
            (``joint_step`` or ``motion``).
        edge_rows: The edges as row pairs into :attr:`nodes`, shape (E, 2).
        status: Per grid node (flat index), a :class:`NodeStatus` value:
            ``UNREACHED`` (-1), ``KEPT`` (0), or the removal reason
            ``1 + i`` for ``REMOVAL_REASONS[i]``.
        removed_flat: Flat indices of the nodes with a valid IK solution that
            were removed (obstacle, self-collision, singular).
        removed_q: Their configurations [rad], for inspection and tests.
        timing: Wall time of the construction steps [s] (``ik``, ``nodes``,
            ``edges``, ``assemble``); empty when read from the cache.
    """

    robot: Robot
    grid: Grid
    options: CspaceOptions
    nodes: np.ndarray
    q: np.ndarray
    start_q: np.ndarray
    rotation: np.ndarray | None
    evaluated: int
    removed: dict[str, int]
    edges: int
    rejected_edges: dict[str, int]
    edge_rows: np.ndarray
    status: np.ndarray
    removed_flat: np.ndarray = field(repr=False)
    removed_q: np.ndarray = field(repr=False)
    timing: dict[str, float] = field(repr=False)
    _index: dict[tuple[int, int, int], int] = field(repr=False)
    #: the adjacency in compressed rows: node i's neighbours are rows
    #: ``_adj_rows[_adj_start[i]:_adj_start[i + 1]]``, at ``_adj_cost`` [m]
    _adj_start: np.ndarray = field(repr=False)
    _adj_rows: np.ndarray = field(repr=False)
    _adj_cost: np.ndarray = field(repr=False)
    _node_t: list[tuple[int, int, int]] = field(repr=False)
    #: each node's neighbour tuple, built when a search first asks (a memo, not state)
    _adjacency: list = field(repr=False, compare=False)
    #: integer-cost adjacency per quantum, filled on first use (a memo, not state)
    _quantised: dict = field(default_factory=dict, repr=False, compare=False)

    # -- graph contract ---------------------------------------------------------------
    def neighbors(self, node: Node) -> tuple[tuple[Node, float], ...]:
        """Joined neighbours of a node with edge costs [m].

        In a fixed order (the order of :attr:`edge_rows`); built on first use,
        so a search pays only for the nodes it touches.
        """
        i = self._index[node]
        adj = self._adjacency[i]
        if adj is None:
            lo, hi = int(self._adj_start[i]), int(self._adj_start[i + 1])
            names = self._node_t
            adj = self._adjacency[i] = tuple(zip(
                [names[r] for r in self._adj_rows[lo:hi].tolist()],
                self._adj_cost[lo:hi].tolist(), strict=True))
        return adj

    def quantised_neighbors(self, quantum: float) -> Callable[[Node], list[tuple[Node, int]]]:
        """Integer-cost adjacency for A*'s optional hook (:mod:`planner.search`)."""
        cache = self._quantised
        table = cache.get(quantum)
        if table is None:
            from planner.search import quantise_cost

            ints: dict[float, int] = {}
            memo: dict[Node, list[tuple[Node, int]]] = {}

            def quantised(node: Node) -> list[tuple[Node, int]]:
                hit = memo.get(node)
                if hit is None:
                    hit = memo[node] = [
                        (v, ints.setdefault(c, quantise_cost(c, quantum)))
                        for v, c in self.neighbors(node)]
                return hit

            cache[quantum] = table = quantised
        return table

    def heuristic(self, node: tuple[int, int, int], goal: tuple[int, int, int]) -> float:
        """Euclidean distance between the nodes' positions [m] (consistent)."""
        return self.grid.resolution * math.sqrt(
            (node[0] - goal[0]) ** 2 + (node[1] - goal[1]) ** 2 + (node[2] - goal[2]) ** 2
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Arrays that rebuild this Cspace (:func:`cspace_from_arrays`)."""
        counts = [self.evaluated] + [self.removed[r] for r in REMOVAL_REASONS] + [
            self.rejected_edges["joint_step"], self.rejected_edges["motion"]]
        return {"nodes": np.asarray(self.nodes), "q": np.asarray(self.q),
                "edges": np.asarray(self.edge_rows), "counts": np.array(counts, dtype=np.int64),
                "status": np.asarray(self.status), "removed_flat": self.removed_flat,
                "removed_q": self.removed_q}

    # -- node data --------------------------------------------------------------------
    def __contains__(self, node: object) -> bool:
        """Whether a node is kept."""
        return node in self._index

    def __len__(self) -> int:
        """Number of kept nodes."""
        return len(self._index)

    def row(self, node: tuple[int, int, int]) -> int:
        """Row of a kept node in :attr:`nodes` and :attr:`q`."""
        return self._index[node]

    def config(self, node: tuple[int, int, int]) -> np.ndarray:
        """Configuration of a kept node [rad]."""
        return self.q[self._index[node]]

    def position(self, node: tuple[int, int, int]) -> np.ndarray:
        """World position of a node [m]."""
        return self.grid.position(node)

    def why_not(self, node: tuple[int, int, int]) -> str:
        """Why a node is not in this Cspace (for error messages)."""
        if node in self._index:
            return "it is in the Cspace"
        if not self.grid.contains(np.array(node))[0]:
            return "it is outside the grid"
        st = NodeStatus(int(self.status[self.grid.flat(np.array(node))[0]]))
        if st is NodeStatus.UNREACHED:
            return "the flood fill from the start never reached it (cut off by unreachable nodes)"
        if st is NodeStatus.KEPT:
            return "it is in the Cspace"
        return f"it was removed: {st.reason.replace('_', ' ')}"

    def counts(self) -> dict[str, int]:
        """Counts for the report: kept, evaluated, removed by reason, edges."""
        return {
            "nodes": len(self),
            "evaluated": self.evaluated,
            **{f"removed_{k}": v for k, v in self.removed.items()},
            "edges": self.edges,
        }


def assemble(
    robot: Robot, grid: Grid, opts: CspaceOptions, nodes: np.ndarray, q: np.ndarray,
    start_q: np.ndarray, rot: np.ndarray | None, evaluated: int, removed: dict[str, int],
    rejected: dict[str, int], src: np.ndarray, dst: np.ndarray, status: np.ndarray,
    removed_flat: np.ndarray, removed_q: np.ndarray, timing: dict[str, float] | None = None,
) -> ArmCspace:
    """Index the adjacency (compressed rows, edge order) and freeze it into an :class:`ArmCspace`.

    The per-node neighbour tuples are built on first use (:meth:`ArmCspace.neighbors`).
    """
    nodes = np.array(nodes, dtype=np.int64).reshape(-1, 3)
    q = np.array(q, dtype=float).reshape(nodes.shape[0], robot.nq)
    src = np.asarray(src, dtype=np.int64)
    dst = np.asarray(dst, dtype=np.int64)
    cost = grid.resolution * np.linalg.norm(nodes[dst] - nodes[src], axis=1)
    node_t = [tuple(n) for n in nodes.tolist()]
    # each edge (s, d) lists d among s's neighbours, then s among d's, in edge order
    owner = np.stack([src, dst], axis=1).ravel()
    order = np.argsort(owner, kind="stable")
    adj_rows = np.stack([dst, src], axis=1).ravel()[order]
    adj_cost = np.repeat(cost, 2)[order]
    adj_start = np.zeros(len(node_t) + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner, minlength=len(node_t)), out=adj_start[1:])
    for a in (adj_rows, adj_cost, adj_start):
        a.setflags(write=False)
    nodes.setflags(write=False)
    q.setflags(write=False)
    edges = np.stack([src, dst], axis=1).astype(np.int64)
    edges.setflags(write=False)
    return ArmCspace(
        robot=robot,
        grid=grid,
        options=opts,
        nodes=nodes,
        q=q,
        start_q=np.asarray(start_q, dtype=float),
        rotation=rot,
        evaluated=evaluated,
        removed=removed,
        edges=int(src.size),
        rejected_edges=rejected,
        edge_rows=edges,
        status=status,
        removed_flat=_frozen(removed_flat),
        removed_q=_frozen(removed_q),
        timing=dict(timing or {}),
        _index={n: i for i, n in enumerate(node_t)},
        _adj_start=adj_start,
        _adj_rows=adj_rows,
        _adj_cost=adj_cost,
        _node_t=node_t,
        _adjacency=[None] * len(node_t),
    )


def cspace_from_arrays(
    robot: Robot, grid: Grid, opts: CspaceOptions, start_q: np.ndarray,
    rot: np.ndarray | None, arrays: dict[str, np.ndarray],
) -> ArmCspace:
    """Rebuild a Cspace from :meth:`ArmCspace.to_arrays` (the disk cache)."""
    counts = arrays["counts"]
    removed = dict(zip(REMOVAL_REASONS, (int(v) for v in counts[1:6]), strict=True))
    rejected = {"joint_step": int(counts[6]), "motion": int(counts[7])}
    edges = arrays["edges"]
    status = np.array(arrays["status"], dtype=np.int8)
    status.setflags(write=False)
    return assemble(robot, grid, opts, arrays["nodes"], arrays["q"], start_q, rot,
                    int(counts[0]), removed, rejected, edges[:, 0], edges[:, 1], status,
                    arrays["removed_flat"], arrays["removed_q"])
