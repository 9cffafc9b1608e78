"""The collision-free Cartesian Cspace of one arm (Section 3.2 of the paper).

The Cspace of an arm is the set of grid nodes (:class:`planner.world.grid.Grid`,
shared by every arm of the cell) that its end effector reaches with a valid
configuration, and the edges between them that it can travel.

Construction (deterministic, independent of any search):

1. **IK by layered flood fill.** Starting around the start, nodes are solved
   in breadth-first layers of the 26-neighbourhood.
   Every node of a layer is solved by damped-least-squares IK (all of the
   layer in one batch) seeded with the configuration of its *seed parent*:
   the solved neighbour of the previous layer that lies in the first
   direction of a fixed order (face neighbours first, then edge, then corner
   neighbours), so the choice depends only on the geometry around the node.
   So each node's configuration depends only on the inputs, never on the
   order of evaluation or of any later search, and neighbouring nodes stay
   on the same IK branch. The orientation of the end effector is held fixed
   (the start's, or the scenario's) unless ``orientation="free"``. A node
   whose IK fails is not expanded further.
2. **Node checks.** A solved node is removed, for the first reason in this
   order: ``unreachable`` (IK does not converge),
   ``joint_limits`` (IK stalls with a joint resting on its limit), ``obstacle``
   (a capsule closer than the clearance to a static obstacle),
   ``self_collision`` (two non-adjacent capsules of the arm closer than the
   clearance; pairs touching by construction are excluded like an SRDF
   would), ``singular`` (the singularity measure at or below
   ``singularity_ratio`` times the arm's reference value, or at or below the
   absolute ``singularity_threshold``; see below).
3. **Edges.** Two kept 26-neighbours are joined when no joint changes by
   more than ``max_joint_step`` between them (no IK branch flip) and the
   linearly interpolated motion is certified free of obstacles and
   self-collision by :func:`planner.world.motion.certify_motions`.

Edge cost is the Euclidean distance between the nodes' positions [m]; the
heuristic is the Euclidean distance to the goal, which is consistent.

Singularities. The measure is |det J| for six joints and the manipulability
sqrt(det(J J^T)) (sqrt(det(J^T J)) for fewer) otherwise; it has units [m^3]
for a 6R arm (three linear rows [m/rad]) and grows with the arm's size (as
length^3), so an absolute cut-off means different things for different arms.
The default test is therefore scale-free: a node is singular when its measure
is at most ``singularity_ratio`` (default 0.05) times the arm's *reference
value*, the median of the measure over 4,096 configurations drawn uniformly
inside the joint limits with a fixed seed (:func:`singularity_reference`; a
base pose does not change the measure, so it is one number per arm model).
Reference values: 0.135 m^3 for the Table I arm, 0.014 m^3 for the UR5,
0.031 for the Panda, 0.043 for the UR10. Near the Table I arm's wrist
singularity |det J| falls like |sin theta5|, so 0.05 removes a band of about
1.5 degrees around it. With the default, Example 1 loses 1 and 2 of the 815
and 818 nodes it kept before (R1, R2) to ``singular``, Example 2 none (the nearest
of its nodes is at 33 % of the reference). The absolute
``singularity_threshold`` [m^3] (default 0: off) still applies when set; the
paper's reading (remove where det J = 0) is the limit case of both at 0.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planner.errors import PlannerError
from planner.world import (
    BODY_MODELS,
    ArmBodies,
    Obstacles,
    arm_bodies,
    as_bodies,
    self_pair_masks,
)
from planner.world.grid import NEIGHBOR_OFFSETS, Grid
from planner.world.motion import certify_motions
from robots import Robot, singularity_measure

__all__ = [
    "REMOVAL_REASONS",
    "ArmCspace",
    "CspaceOptions",
    "build_cspace",
    "singularity_reference",
]

Node = tuple[int, int, int]

REMOVAL_REASONS = ("unreachable", "joint_limits", "obstacle", "self_collision", "singular")

#: Rank of each offset (parent minus child) in the choice of a seed parent:
#: shortest first, then lexicographic, so the rule is translation-invariant.
_SEED_RANK = np.lexsort((*NEIGHBOR_OFFSETS.T[::-1], np.abs(NEIGHBOR_OFFSETS).sum(axis=1)))
_SEED_RANK = np.argsort(_SEED_RANK)

#: The 13 offsets with a positive first non-zero component: each undirected edge once.
_HALF = np.array([d for d in NEIGHBOR_OFFSETS if tuple(d) > (0, 0, 0)], dtype=int)


#: Configurations sampled for an arm's singularity reference value.
SINGULARITY_SAMPLES = 4096

_SING_REF: dict[tuple, float] = {}


def singularity_reference(robot: Robot, *, samples: int = SINGULARITY_SAMPLES) -> float:
    """The arm's reference value of the singularity measure [m^3 for a 6R arm].

    The median of |det J| (the manipulability for n != 6) over ``samples``
    configurations drawn uniformly inside the joint limits (fixed seed): the
    conditioning of a typical posture of this arm, so that a ratio to it means
    the same for a small and a large arm. Computed once per arm description.
    """
    key = (str(robot.urdf_path), robot.ee_frame, samples)
    hit = _SING_REF.get(key)
    if hit is None:
        rng = np.random.default_rng(20090101)
        qs = rng.uniform(robot.lower, robot.upper, size=(samples, robot.nq))
        _, _, jac = robot.chain.frame_jacobians(qs, robot.ee_joint, robot.ee_placement)
        hit = _SING_REF[key] = float(np.median(singularity_measure(jac)))
    return hit


@dataclass(frozen=True)
class CspaceOptions:
    """Options of the Cspace construction.

    Attributes:
        clearance: Smallest allowed SSV distance to obstacles and between
            links [m].
        singularity_threshold: Nodes whose |det J| (or manipulability) is at
            or below this are removed [m^3] (0: only exact singularities).
        singularity_ratio: Nodes whose measure is at or below this times
            :func:`singularity_reference` of the arm are removed [-].
        max_joint_step: Largest change of any joint along one edge [rad].
        orientation: ``"fixed"`` (hold the end-effector orientation) or
            ``"free"`` (position only).
        ik_tolerance: IK convergence threshold [m] and [rad].
        ik_iterations: IK iteration cap per node.
        max_depth: Bisection depth limit of the motion certificate.
        collision: Collision model of the arm: ``"capsules"`` (its SSV
            capsules, fast) or ``"urdf"`` (its URDF's own geometry via coal).
    """

    clearance: float = 0.005
    singularity_threshold: float = 0.0
    singularity_ratio: float = 0.05
    max_joint_step: float = math.radians(30.0)
    orientation: str = "fixed"
    ik_tolerance: float = 1e-10
    ik_iterations: int = 60
    max_depth: int = 10
    collision: str = "capsules"

    def __post_init__(self) -> None:
        """Validate."""
        if self.collision not in BODY_MODELS:
            raise PlannerError(
                f"collision must be one of {', '.join(BODY_MODELS)}, got {self.collision!r}"
            )
        if self.orientation not in ("fixed", "free"):
            raise PlannerError(
                f"orientation must be 'fixed' or 'free', got {self.orientation!r}"
            )
        if not (math.isfinite(self.singularity_ratio) and 0 <= self.singularity_ratio < 1):
            raise PlannerError(
                f"singularity_ratio must be in [0, 1), got {self.singularity_ratio}"
            )
        for name in ("clearance", "singularity_threshold", "max_joint_step", "ik_tolerance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise PlannerError(f"{name} must be a non-negative number, got {v}")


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
        status: Per grid node (flat index): -1 never reached by the flood
            fill, 0 kept, ``1 + i`` removed for ``REMOVAL_REASONS[i]``.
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
    _index: dict[tuple[int, int, int], int] = field(repr=False)
    _adjacency: list[tuple[tuple[tuple[int, int, int], float], ...]] = field(repr=False)
    removed_flat: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)
    removed_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    timing: dict[str, float] = field(default_factory=dict, repr=False)
    _quantised: dict = field(default_factory=dict, repr=False, compare=False)

    # -- graph contract ---------------------------------------------------------------
    def neighbors(self, node: Node) -> tuple[tuple[Node, float], ...]:
        """Joined neighbours of a node with edge costs [m]."""
        return self._adjacency[self._index[node]]

    def quantised_neighbors(self, quantum: float) -> Callable[[Node], list[tuple[Node, int]]]:
        """Integer-cost adjacency for A*'s optional hook (:mod:`planner.search`)."""
        cache = self._quantised
        table = cache.get(quantum)
        if table is None:
            from planner.search import quantise_cost

            ints: dict[float, int] = {}
            table = {
                node: [(v, ints.setdefault(c, quantise_cost(c, quantum))) for v, c in adj]
                for node, adj in zip(self._index, self._adjacency, strict=True)
            }
            cache[quantum] = table
        return table.__getitem__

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
        st = int(self.status[self.grid.flat(np.array(node))[0]])
        if st == -1:
            return "the flood fill from the start never reached it (cut off by unreachable nodes)"
        if st == 0:
            return "it is in the Cspace"
        return f"it was removed: {REMOVAL_REASONS[st - 1].replace('_', ' ')}"

    def counts(self) -> dict[str, int]:
        """Counts for the report: kept, evaluated, removed by reason, edges."""
        return {
            "nodes": len(self),
            "evaluated": self.evaluated,
            **{f"removed_{k}": v for k, v in self.removed.items()},
            "edges": self.edges,
        }


ProgressFn = Callable[[int, int], None]


def _classify_ik(
    robot: Robot, targets: np.ndarray, seeds: np.ndarray, rotation: np.ndarray | None,
    options: CspaceOptions,
) -> tuple[np.ndarray, np.ndarray]:
    """IK for a layer. Returns configurations and status (0 ok, 1 unreachable, 2 limits).

    A failed node whose best configuration rests on a joint limit is counted as
    ``joint_limits`` (the limit stopped the solver), otherwise ``unreachable``.
    """
    chain = robot.chain
    res = chain.ik(
        robot.ee_joint, robot.ee_placement, targets, seeds,
        target_rotation=rotation, tolerance=options.ik_tolerance,
        max_iterations=options.ik_iterations,
    )
    at_limit = np.any((res.q <= chain.lower + 1e-9) | (res.q >= chain.upper - 1e-9), axis=1)
    status = np.where(res.success, 0, np.where(at_limit, 2, 1))
    return res.q, status


def node_margins(
    bodies: ArmBodies | Robot, q: np.ndarray, obstacles: Obstacles, clearance: float
) -> np.ndarray:
    """Margins of N configurations: (N, B + P) [m].

    Columns: each body against all obstacles (B), then each self-collision
    pair (P), minus the clearance. A :class:`robots.Robot` means its capsules.
    """
    return as_bodies(bodies).all_distances(q, obstacles) - clearance


def margin_rates(
    bodies: ArmBodies | Robot,
    q0: np.ndarray,
    q1: np.ndarray,
    rho0: np.ndarray | None = None,
    rho1: np.ndarray | None = None,
    *,
    chunk: int = 20000,
) -> np.ndarray:
    """Displacement bounds (E, B + P) [m] of the channels of :func:`node_margins`.

    Body channels: every joint's bound from
    :meth:`planner.world.bodies.ArmBodies.joint_levers` (the actual distances of
    the enclosing capsules from the joint axes at both ends). Self-collision
    pairs: only the joints between the two bodies count
    (:func:`planner.world.bodies.self_pair_masks` explains why).
    """
    bodies = as_bodies(bodies)
    pairs = bodies.self_pairs  # (P, 2) body indices
    masks = self_pair_masks(bodies.robot, bodies.capsule_of[pairs])  # (2, nq, P)
    out = []
    for lo in range(0, q0.shape[0], chunk):
        sl = slice(lo, lo + chunk)
        c = bodies.joint_levers(q0[sl], q1[sl], None if rho0 is None else rho0[sl],
                                None if rho1 is None else rho1[sl])  # (e, nq, B)
        caps = c.sum(axis=1)
        pair = (np.einsum("ejp,jp->ep", c[:, :, pairs[:, 0]], masks[0])
                + np.einsum("ejp,jp->ep", c[:, :, pairs[:, 1]], masks[1]))
        out.append(np.concatenate([caps, pair], axis=1))
    if not out:
        return np.zeros((0, len(bodies) + len(pairs)))
    return np.concatenate(out, axis=0)


def check_motions(
    bodies: ArmBodies | Robot,
    q0: np.ndarray,
    q1: np.ndarray,
    obstacles: Obstacles,
    clearance: float,
    *,
    margin0: np.ndarray | None = None,
    margin1: np.ndarray | None = None,
    rho0: np.ndarray | None = None,
    rho1: np.ndarray | None = None,
    max_depth: int = 10,
) -> np.ndarray:
    """Which linear joint motions q0[e] -> q1[e] are free of obstacles and self-collision."""
    bodies = as_bodies(bodies)
    q0 = np.atleast_2d(q0)
    q1 = np.atleast_2d(q1)
    m0 = node_margins(bodies, q0, obstacles, clearance) if margin0 is None else margin0
    m1 = node_margins(bodies, q1, obstacles, clearance) if margin1 is None else margin1
    dq = q1 - q0

    def margins(idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        return node_margins(bodies, q0[idx] + s[:, None] * dq[idx], obstacles, clearance)

    rate = margin_rates(bodies, q0, q1, rho0, rho1)
    return certify_motions(m0, m1, rate, margins, max_depth=max_depth).free


def build_cspace(
    robot: Robot,
    grid: Grid,
    obstacles: Obstacles,
    start_q: np.ndarray,
    *,
    options: CspaceOptions | None = None,
    rotation: np.ndarray | None = None,
    progress: ProgressFn | None = None,
    order_seed: int | None = None,
) -> ArmCspace:
    """Build the Cspace of one arm by layered flood fill from its start.

    Args:
        robot: The arm (at its base pose).
        grid: The shared grid.
        obstacles: Static obstacles of the cell.
        start_q: Start configuration [rad]; the flood fill starts at the grid
            node nearest to its end-effector position, seeded with it.
        options: Construction options (defaults: :class:`CspaceOptions`).
        rotation: Fixed end-effector orientation; default the start's (ignored
            when ``options.orientation == "free"``).
        progress: Called as ``progress(done, total_estimate)`` after each layer.
        order_seed: If given, nodes of each layer are evaluated in a random
            order (tests use it to show the result does not depend on order).

    Returns:
        The arm's Cspace.
    """
    opts = options or CspaceOptions()
    start_q = np.asarray(start_q, dtype=float)
    if opts.orientation == "fixed":
        rot = robot.ee_pose(start_q)[:3, :3] if rotation is None else np.asarray(rotation, float)
    else:
        rot = None
    shape = np.asarray(grid.shape)
    size = grid.size
    status = np.full(size, -1, dtype=np.int8)  # -1 unvisited, 0 solved, 1 unreachable, 2 limits
    qs = np.zeros((size, robot.nq))
    near = grid.near(robot.ee_position(start_q))
    layer = np.sort(grid.flat(near))
    seeds = np.repeat(start_q[None], layer.size, axis=0)
    rng = np.random.default_rng(order_seed) if order_seed is not None else None
    evaluated = 0
    t0 = time.perf_counter()
    while layer.size:
        if rng is not None:
            perm = rng.permutation(layer.size)
            layer, seeds = layer[perm], seeds[perm]
        targets = grid.position(grid.unflat(layer))
        q_layer, st = _classify_ik(robot, targets, seeds, rot, opts)
        qs[layer] = q_layer
        status[layer] = st
        evaluated += layer.size
        if progress is not None:
            progress(evaluated, size)
        ok = layer[st == 0]
        if not ok.size:
            break
        # seed parent: the solved neighbour in the direction of smallest rank
        # (face, then edge, then corner neighbours, in a fixed order), so the
        # choice depends only on the geometry around a node, not on the box
        nb = grid.unflat(ok)[:, None, :] - NEIGHBOR_OFFSETS[None]  # children (n, 26, 3)
        parent = np.repeat(ok, len(NEIGHBOR_OFFSETS))
        rank = np.tile(_SEED_RANK, ok.size)
        nb = nb.reshape(-1, 3)
        inside = np.all((nb >= 0) & (nb < shape), axis=1)
        nb, parent, rank = nb[inside], parent[inside], rank[inside]
        flat = grid.flat(nb)
        fresh = status[flat] == -1
        flat, parent, rank = flat[fresh], parent[fresh], rank[fresh]
        order = np.lexsort((rank, flat))
        flat, parent = flat[order], parent[order]
        first = np.ones(flat.size, dtype=bool)
        first[1:] = flat[1:] != flat[:-1]
        layer, par = flat[first], parent[first]
        seeds = qs[par]
    t1 = time.perf_counter()
    solved = np.flatnonzero(status == 0)
    removed = {r: 0 for r in REMOVAL_REASONS}
    removed["unreachable"] = int(np.sum(status == 1))
    removed["joint_limits"] = int(np.sum(status == 2))
    q_solved = qs[solved]
    # the start node's configuration is the start configuration itself when they coincide
    bodies = arm_bodies(robot, opts.collision)
    margins = node_margins(bodies, q_solved, obstacles, opts.clearance)
    k = len(bodies)
    bad_obs = margins[:, :k].min(axis=1, initial=np.inf) < 0
    bad_self = ~bad_obs & (margins[:, k:].min(axis=1, initial=np.inf) < 0)
    _, _, jac = robot.chain.frame_jacobians(q_solved, robot.ee_joint, robot.ee_placement)
    measure = singularity_measure(jac)
    cutoff = max(opts.singularity_threshold, opts.singularity_ratio * singularity_reference(robot))
    bad_sing = ~bad_obs & ~bad_self & (measure <= cutoff)
    removed["obstacle"] = int(bad_obs.sum())
    removed["self_collision"] = int(bad_self.sum())
    removed["singular"] = int(bad_sing.sum())
    keep = ~(bad_obs | bad_self | bad_sing)
    # per-grid-node status: -1 never reached, 0 kept, 1 + index in REMOVAL_REASONS
    status[solved[bad_obs]] = 3
    status[solved[bad_self]] = 4
    status[solved[bad_sing]] = 5
    kept_flat = solved[keep]
    kept_q = q_solved[keep]
    kept_m = margins[keep]
    nodes = grid.unflat(kept_flat)
    t2 = time.perf_counter()
    row_of = np.full(size, -1, dtype=np.int64)
    row_of[kept_flat] = np.arange(kept_flat.size)
    # candidate edges: each kept node with its 13 "positive" neighbours
    cand = nodes[:, None, :] + _HALF[None]
    src = np.repeat(np.arange(nodes.shape[0]), len(_HALF))
    cand = cand.reshape(-1, 3)
    inside = np.all((cand >= 0) & (cand < shape), axis=1)
    src, cand = src[inside], cand[inside]
    dst = row_of[grid.flat(cand)]
    has = dst >= 0
    src, dst = src[has], dst[has]
    dq = kept_q[dst] - kept_q[src]
    small = np.max(np.abs(dq), axis=1) <= opts.max_joint_step
    rejected = {"joint_step": int((~small).sum()), "motion": 0}
    src, dst = src[small], dst[small]
    rho = robot.axis_distances(kept_q)
    free = check_motions(
        bodies, kept_q[src], kept_q[dst], obstacles, opts.clearance,
        margin0=kept_m[src], margin1=kept_m[dst], rho0=rho[src], rho1=rho[dst],
        max_depth=opts.max_depth,
    )
    rejected["motion"] = int((~free).sum())
    src, dst = src[free], dst[free]
    t3 = time.perf_counter()
    status.setflags(write=False)
    cs = _assemble(robot, grid, opts, nodes, kept_q, start_q, rot, evaluated, removed,
                   rejected, src, dst, status)
    object.__setattr__(cs, "removed_flat", solved[~keep])
    object.__setattr__(cs, "removed_q", q_solved[~keep])
    object.__setattr__(cs, "timing", {"ik": t1 - t0, "nodes": t2 - t1, "edges": t3 - t2,
                                      "assemble": time.perf_counter() - t3})
    return cs


def _assemble(
    robot: Robot, grid: Grid, opts: CspaceOptions, nodes: np.ndarray, q: np.ndarray,
    start_q: np.ndarray, rot: np.ndarray | None, evaluated: int, removed: dict[str, int],
    rejected: dict[str, int], src: np.ndarray, dst: np.ndarray, status: np.ndarray,
) -> ArmCspace:
    """Build the adjacency lists and freeze everything."""
    nodes = np.array(nodes, dtype=np.int64).reshape(-1, 3)
    q = np.array(q, dtype=float).reshape(nodes.shape[0], robot.nq)
    cost = grid.resolution * np.linalg.norm(nodes[dst] - nodes[src], axis=1)
    node_t = [tuple(n) for n in nodes.tolist()]
    adj: list[list[tuple[tuple[int, int, int], float]]] = [[] for _ in node_t]
    for s, d, c in zip(src.tolist(), dst.tolist(), cost.tolist(), strict=True):
        adj[s].append((node_t[d], c))
        adj[d].append((node_t[s], c))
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
        _index={n: i for i, n in enumerate(node_t)},
        _adjacency=[tuple(a) for a in adj],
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
    cs = _assemble(robot, grid, opts, arrays["nodes"], arrays["q"], start_q, rot,
                   int(counts[0]), removed, rejected, edges[:, 0], edges[:, 1], status)
    object.__setattr__(cs, "removed_flat", np.asarray(arrays["removed_flat"]))
    object.__setattr__(cs, "removed_q", np.asarray(arrays["removed_q"]))
    return cs
