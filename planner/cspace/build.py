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

import dataclasses
import time
import weakref
from collections.abc import Callable

import numpy as np

from planner.cspace.graph import REMOVAL_REASONS, ArmCspace, NodeStatus, assemble
from planner.cspace.motions import check_motions, node_margins
from planner.cspace.options import CspaceOptions
from planner.ssv.batch import kernel_backend
from planner.world import Obstacles, arm_bodies, motion_bounds
from planner.world.grid import NEIGHBOR_OFFSETS, Grid
from robots import Robot, singularity_measure

__all__ = ["SINGULARITY_SAMPLES", "NodeFill", "build_cspace", "fill_nodes", "singularity_reference"]

Node = tuple[int, int, int]

#: Rank of each offset (parent minus child) in the choice of a seed parent:
#: shortest first, then lexicographic, so the rule is translation-invariant.
_SEED_RANK = np.lexsort((*NEIGHBOR_OFFSETS.T[::-1], np.abs(NEIGHBOR_OFFSETS).sum(axis=1)))
_SEED_RANK = np.argsort(_SEED_RANK)

#: The offsets and their ranks as the compiled flood fill takes them.
_OFFSETS = np.ascontiguousarray(NEIGHBOR_OFFSETS, dtype=np.int64)
_RANK = np.ascontiguousarray(_SEED_RANK, dtype=np.int64)

#: The 13 offsets with a positive first non-zero component: each undirected edge once.
_HALF = np.array([d for d in NEIGHBOR_OFFSETS if tuple(d) > (0, 0, 0)], dtype=int)


#: Edges certified per call in a full build (memory and cache, not results: each
#: motion is decided on its own).
EDGE_CHUNK = 8192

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


ProgressFn = Callable[[int, int], None]


_ANALYTIC: dict[int, object] = {}


def analytic(robot: Robot) -> object | None:
    """The arm's closed-form IK solver (:mod:`robots.analytic_ik`), or None; one per robot.

    Kept while the robot lives (dropped with it, so sweeps over many cells do not
    accumulate solvers).
    """
    key = id(robot)
    if key not in _ANALYTIC:
        from robots.analytic_ik import analytic_solver

        _ANALYTIC[key] = analytic_solver(robot)
        weakref.finalize(robot, _ANALYTIC.pop, key, None)
    return _ANALYTIC[key]


def next_layer(grid: Grid, ok: np.ndarray, status: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The flood fill's next layer: the unreached 26-neighbours of the nodes ``ok``.

    Each child comes with its seed parent, the node of ``ok`` in the direction
    of smallest :data:`_SEED_RANK` from it. Compiled where the kernels are
    (:mod:`planner.cspace.fill_kernels`, the same integers); this is the NumPy
    reference.

    Args:
        grid: The grid.
        ok: Flat indices of the layer's kept nodes (any order).
        status: Every node's :class:`NodeStatus` (int8, flat).

    Returns:
        The children's flat indices (ascending) and their seed parents' (int64).
    """
    if kernel_backend() == "numba":
        from planner.cspace.fill_kernels import next_layer as compiled

        return compiled(np.ascontiguousarray(ok, dtype=np.int64),
                        np.asarray(grid.shape, dtype=np.int64), status, _OFFSETS, _RANK,
                        int(NodeStatus.UNREACHED))
    nb = grid.unflat(ok)[:, None, :] - NEIGHBOR_OFFSETS[None]  # children (n, 26, 3)
    parent = np.repeat(ok, len(NEIGHBOR_OFFSETS))
    rank = np.tile(_SEED_RANK, ok.size)
    nb = nb.reshape(-1, 3)
    inside = np.all((nb >= 0) & (nb < np.asarray(grid.shape)), axis=1)
    nb, parent, rank = nb[inside], parent[inside], rank[inside]
    flat = grid.flat(nb)
    fresh = status[flat] == NodeStatus.UNREACHED
    flat, parent, rank = flat[fresh], parent[fresh], rank[fresh]
    order = np.lexsort((rank, flat))
    flat, parent = flat[order], parent[order]
    first = np.ones(flat.size, dtype=bool)
    first[1:] = flat[1:] != flat[:-1]
    return flat[first].astype(np.int64), parent[first].astype(np.int64)


def _classify_ik(
    robot: Robot, targets: np.ndarray, seeds: np.ndarray, rotation: np.ndarray | None,
    options: CspaceOptions,
) -> tuple[np.ndarray, np.ndarray]:
    """IK for a layer. Returns configurations and status (0 ok, 1 unreachable, 2 limits).

    With a fixed orientation and an arm that has a closed form (a spherical
    wrist, or the UR family), every node gets the branch nearest its seed
    among the branches that exist: inside the limits it is kept, outside them
    it counts as ``joint_limits`` (where the iterative solver, started at the
    seed, would stop on the limit), and with no branch the node is
    ``unreachable``. Otherwise damped least squares from the seed; a failed
    node whose best configuration rests on a joint limit is counted as
    ``joint_limits`` (the limit stopped the solver), otherwise ``unreachable``.
    """
    solver = analytic(robot) if (rotation is not None and options.ik == "analytic") else None
    if solver is not None and len(targets):
        poses = np.repeat(np.eye(4)[None], len(targets), axis=0)
        poses[:, :3, :3] = rotation
        poses[:, :3, 3] = targets
        near = solver.nearest(poses, seeds, among="existing")
        status = np.where(near.valid, NodeStatus.KEPT,
                          np.where(near.branch >= 0, NodeStatus.JOINT_LIMITS,
                                   NodeStatus.UNREACHABLE))
        return near.q, status
    chain = robot.chain
    res = chain.ik(
        robot.ee_joint, robot.ee_placement, targets, seeds,
        target_rotation=rotation, tolerance=options.ik_tolerance,
        max_iterations=options.ik_iterations,
    )
    at_limit = np.any((res.q <= chain.lower + 1e-9) | (res.q >= chain.upper - 1e-9), axis=1)
    status = np.where(res.success, NodeStatus.KEPT,
                      np.where(at_limit, NodeStatus.JOINT_LIMITS, NodeStatus.UNREACHABLE))
    return res.q, status


#: Nodes the compiled flood fill evaluates per call (then progress is reported).
FILL_BATCH = 4096


def _compiled_fill(robot: Robot, grid: Grid, rotation: np.ndarray | None,
                   options: CspaceOptions) -> Callable | None:
    """The flood fill's DLS layers in one compiled loop, or None where it does not apply.

    :func:`planner.cspace.fill_kernels.fill_layers`: the same layers, configurations
    and statuses as the loop of :func:`fill_nodes` with :func:`_classify_ik`'s damped
    least squares. It applies with the compiled kernels, a chain the compiled IK takes,
    no closed form in use, and where the IK's batches would not be shared among threads
    anyway (one thread, or a build running in a thread of its own beside other arms'):
    elsewhere each layer's batch goes to :func:`robots.compiled_ik.solve`, which cuts
    it among the threads.

    Returns:
        ``f(layer, seeds, status, qs) -> (layer, seeds, evaluated, near_pi)``.
    """
    from robots.chain import Chain, _compiled_ik
    from robots.parallel import splits

    if kernel_backend() != "numba" or splits():
        return None
    if rotation is not None and options.ik == "analytic" and analytic(robot) is not None:
        return None
    fast = _compiled_ik()
    if fast is None or not fast._compiled_chain(robot.chain):
        return None
    from planner.cspace.fill_kernels import fill_layers

    chain = robot.chain
    geo = fast._chain_arrays(chain, robot.ee_joint, robot.ee_placement)
    defaults = Chain.ik.__kwdefaults__
    full = rotation is not None
    rot = np.ascontiguousarray(rotation if full else np.zeros((3, 3)), dtype=float)
    fixed = (np.asarray(grid.shape, dtype=np.int64), np.asarray(grid.lower, dtype=float),
             float(grid.resolution), _OFFSETS, _RANK,
             np.array([NodeStatus.UNREACHED, NodeStatus.KEPT, NodeStatus.UNREACHABLE,
                       NodeStatus.JOINT_LIMITS], dtype=np.int64), FILL_BATCH, rot, full,
             *geo[:7], np.ascontiguousarray(chain.lower, dtype=float),
             np.ascontiguousarray(chain.upper, dtype=float), *geo[7:],
             float(options.ik_tolerance), int(options.ik_iterations),
             float(defaults["damping"]), float(defaults["max_step"]),
             int(defaults["stall_window"]))

    def run(layer: np.ndarray, seeds: np.ndarray, status: np.ndarray,
            qs: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, bool]:
        out = fill_layers(np.ascontiguousarray(layer, dtype=np.int64),
                          np.ascontiguousarray(seeds, dtype=float), status, qs, *fixed)
        return out[0], out[1], int(out[2]), bool(out[3])

    return run


@dataclasses.dataclass(frozen=True)
class NodeFill:
    """Steps 1 and 2 of a build: every grid node the flood fill reached, and what was decided.

    Attributes:
        status: Per grid node (flat index), a :class:`NodeStatus` value (read-only).
        kept_flat: Flat indices of the kept nodes, ascending ``(N,)``.
        kept_q: Their configurations ``(N, nq)`` [rad].
        kept_margins: Their margins ``(N, B + P)`` [m] (exact: :func:`node_margins`).
        removed_flat: Flat indices of the solved nodes that were removed.
        removed_q: Their configurations [rad].
        evaluated: Grid nodes whose IK was attempted.
        removed: Removed nodes per reason (:data:`REMOVAL_REASONS`).
        rotation: The fixed end-effector orientation (None: free).
        timing: Wall time of the steps [s] (``ik``, ``nodes``).
    """

    status: np.ndarray
    kept_flat: np.ndarray
    kept_q: np.ndarray
    kept_margins: np.ndarray
    removed_flat: np.ndarray
    removed_q: np.ndarray
    evaluated: int
    removed: dict[str, int]
    rotation: np.ndarray | None
    timing: dict[str, float]


def fill_nodes(
    robot: Robot,
    grid: Grid,
    obstacles: Obstacles,
    start_q: np.ndarray,
    *,
    options: CspaceOptions | None = None,
    rotation: np.ndarray | None = None,
    progress: ProgressFn | None = None,
    order_seed: int | None = None,
) -> NodeFill:
    """Steps 1 and 2 of :func:`build_cspace`: the layered IK flood fill and the node checks.

    The arguments are :func:`build_cspace`'s; its nodes are these.
    """
    opts = options or CspaceOptions()
    start_q = np.asarray(start_q, dtype=float)
    if opts.orientation == "fixed":
        rot = robot.ee_pose(start_q)[:3, :3] if rotation is None else np.asarray(rotation, float)
    else:
        rot = None
    size = grid.size
    status = np.full(size, NodeStatus.UNREACHED, dtype=np.int8)
    qs = np.zeros((size, robot.nq))
    near = grid.near(robot.ee_position(start_q))
    layer = np.sort(grid.flat(near))
    seeds = np.repeat(start_q[None], layer.size, axis=0)
    rng = np.random.default_rng(order_seed) if order_seed is not None else None
    evaluated = 0
    t0 = time.perf_counter()
    compiled = _compiled_fill(robot, grid, rot, opts) if rng is None else None
    while layer.size:
        if compiled is not None:  # layers in one compiled loop, FILL_BATCH nodes at a time
            layer, seeds, done, near_pi = compiled(layer, seeds, status, qs)
            evaluated += done
            if done and progress is not None:
                progress(evaluated, size)
            if not near_pi:
                continue
            # (a layer with a rotation error near pi: this one as below, with NumPy there)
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
        ok = layer[st == NodeStatus.KEPT]
        if not ok.size:
            break
        # seed parent: the solved neighbour in the direction of smallest rank
        # (face, then edge, then corner neighbours, in a fixed order), so the
        # choice depends only on the geometry around a node, not on the box
        layer, par = next_layer(grid, ok, status)
        seeds = qs[par]
    t1 = time.perf_counter()
    solved = np.flatnonzero(status == NodeStatus.KEPT)
    removed = {r: 0 for r in REMOVAL_REASONS}
    removed["unreachable"] = int(np.sum(status == NodeStatus.UNREACHABLE))
    removed["joint_limits"] = int(np.sum(status == NodeStatus.JOINT_LIMITS))
    q_solved = qs[solved]
    # the start node's configuration is the start configuration itself when they coincide
    bodies = arm_bodies(robot, opts.collision)
    # (the rows removed below need no exact margins: only the kept ones are used)
    margins = node_margins(bodies, q_solved, obstacles, opts.clearance, removal_only=True)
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
    status[solved[bad_obs]] = NodeStatus.OBSTACLE
    status[solved[bad_self]] = NodeStatus.SELF_COLLISION
    status[solved[bad_sing]] = NodeStatus.SINGULAR
    status.setflags(write=False)
    return NodeFill(status=status, kept_flat=solved[keep], kept_q=q_solved[keep],
                    kept_margins=margins[keep], removed_flat=solved[~keep],
                    removed_q=q_solved[~keep], evaluated=evaluated, removed=removed,
                    rotation=rot, timing={"ik": t1 - t0, "nodes": time.perf_counter() - t1})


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
    fill = fill_nodes(robot, grid, obstacles, start_q, options=opts, rotation=rotation,
                      progress=progress, order_seed=order_seed)
    shape = np.asarray(grid.shape)
    size = grid.size
    bodies = arm_bodies(robot, opts.collision)
    kept_flat, kept_q, kept_m = fill.kept_flat, fill.kept_q, fill.kept_margins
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
    rho = motion_bounds(robot).axis_distances(kept_q)
    # a chunk of edges at a time: each motion is decided on its own; the kernels read
    # the end points' rows (configurations, margins, axis distances) in place, and the
    # rates (~0.3 kB per edge) stay small and reused
    free = np.zeros(src.size, dtype=bool)
    for lo in range(0, src.size, EDGE_CHUNK):
        free[lo:lo + EDGE_CHUNK] = check_motions(
            bodies, kept_q, kept_q, obstacles, opts.clearance, margin0=kept_m, margin1=kept_m,
            rho0=rho, rho1=rho, max_depth=opts.max_depth, index0=src[lo:lo + EDGE_CHUNK],
            index1=dst[lo:lo + EDGE_CHUNK],
        )
    rejected["motion"] = int((~free).sum())
    src, dst = src[free], dst[free]
    t3 = time.perf_counter()
    cs = assemble(robot, grid, opts, nodes, kept_q, start_q, fill.rotation, fill.evaluated,
                  dict(fill.removed), rejected, src, dst, fill.status, fill.removed_flat,
                  fill.removed_q)
    timing = {**fill.timing, "edges": t3 - t2, "assemble": time.perf_counter() - t3}
    return dataclasses.replace(cs, timing=timing)
