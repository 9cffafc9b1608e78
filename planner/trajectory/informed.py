"""Faster composite paths found afresh: an anytime, informed, bidirectional tree search in time.

The coordinated plan's composite path keeps the grid's corners and the
schedule's waits, and smoothing only bends it locally. What the cell runs is
time, and for velocity-limited joints a straight composite segment takes the
time its slowest joint needs (:func:`~planner.trajectory.composite.time_metric`):
every other joint has slack, so the arms can swerve around each other without
slowing down. This module
searches for such paths directly, in the composite joint space of all arms
with the time metric ``d(a, b) = max_j |b_j - a_j| / v_j`` [s]:

- two trees grow from the start and the goal (RRT-Connect-like: a sample is
  joined straight to the cheapest tree node that reaches it within the bound,
  and the new node straight to the other tree);
- samples are *informed*: a time ``tau`` in ``[0, T]`` is drawn and the sample
  is drawn in the box of configurations the start reaches in ``tau`` and the
  goal in ``T - tau`` at full speed (inside the joint limits), so every sample
  can lie on a path of travel time at most the bound ``T``;
- it is *anytime*: each path found sets the bound to a fraction
  (:data:`SHRINK`) of its travel time, and the search goes on for better ones;
- edges are checked *lazily*: a tree grows after a point check of the new edge
  (:meth:`planner.trajectory.composite.CompositeSpace.clear_at` at probes no
  more than :data:`PROBE_S` of travel apart, a necessary condition), and only
  a path joining the trees gets the full certificate of every edge
  (:meth:`~planner.trajectory.composite.CompositeSpace.certify`). An edge that
  fails it is cut with the subtree behind it, so a returned path is certified
  edge by edge, like every other composite path.

Its paths are candidates for :func:`planner.trajectory.time_plan`, which keeps
whichever path times fastest. The search is seeded and deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.trajectory.composite import CompositeSpace, time_metric, travel_time

__all__ = [
    "PROBE_S",
    "SEARCH_ITERATIONS",
    "SHRINK",
    "Search",
    "informed_search",
    "time_metric",
]

#: Rounds a search runs by default (about 0.1-9 s on the benchmark cells).
SEARCH_ITERATIONS = 600

#: A path found sets the bound to this fraction of its travel time [-].
SHRINK = 0.98

#: Largest travel time between the probes of a new edge's point check [s].
PROBE_S = 0.05

#: Samples drawn and point-checked at once [-].
SAMPLE_BATCH = 32

#: Probes per edge checked first, for all candidate edges at once (the rest only for the
#: edges that pass them).
COARSE = 6

#: Tree nodes a sample (or a new node) tries to join, cheapest first.
TRIES = 6


@dataclass
class _Tree:
    """One search tree: nodes, cost from its root [s], parents, children, and who is cut."""

    root: np.ndarray
    nodes: list[np.ndarray] = field(default_factory=list)
    cost: list[float] = field(default_factory=list)
    parent: list[int] = field(default_factory=list)
    children: list[list[int]] = field(default_factory=list)
    alive: list[bool] = field(default_factory=list)
    certified: list[bool] = field(default_factory=list)  # the edge from the parent

    def __post_init__(self) -> None:
        """The root is the first node."""
        self.add(self.root, 0.0, -1, certified=True)

    def add(self, q: np.ndarray, cost: float, parent: int, *, certified: bool = False) -> int:
        self.nodes.append(np.asarray(q, dtype=float))
        self.cost.append(float(cost))
        self.parent.append(int(parent))
        self.children.append([])
        self.alive.append(True)
        self.certified.append(bool(certified))
        if parent >= 0:
            self.children[parent].append(len(self.nodes) - 1)
        return len(self.nodes) - 1

    def live(self) -> np.ndarray:
        return np.flatnonzero(self.alive)

    def chain(self, i: int) -> list[int]:
        """Node indices from node i up to the root."""
        out = []
        while i >= 0:
            out.append(i)
            i = self.parent[i]
        return out

    def cut(self, i: int) -> None:
        """Node i and everything grown from it leave the tree."""
        todo = [i]
        while todo:
            k = todo.pop()
            self.alive[k] = False
            todo.extend(self.children[k])


@dataclass(frozen=True)
class Search:
    """What an informed search found.

    Attributes:
        paths: Certified composite polylines, start to goal, in the order found
            (each of less travel time than the one before).
        travel_s: Their travel times at full speed [s].
        samples: Samples drawn [-] (inside the informed set; those not clear are dropped).
        nodes: Tree nodes grown, both trees [-].
        cut_edges: Tree edges that passed the point check but failed the certificate [-].
    """

    paths: tuple[np.ndarray, ...]
    travel_s: tuple[float, ...]
    samples: int
    nodes: int
    cut_edges: int


def _informed_samples(rng: np.random.Generator, start: np.ndarray, goal: np.ndarray,
                      vel: np.ndarray, bound: float, lo: np.ndarray, hi: np.ndarray,
                      n: int) -> np.ndarray:
    """Up to n configurations of travel time below ``bound`` via them, inside the limits.

    For a time ``tau`` drawn in ``[0, bound]``, the box the start reaches in
    ``tau`` and the goal in ``bound - tau`` at full speed (an empty box draws nothing).
    """
    tau = rng.uniform(0.0, bound, size=(n, 1))
    a = np.maximum(np.maximum(start - vel * tau, goal - vel * (bound - tau)), lo)
    b = np.minimum(np.minimum(start + vel * tau, goal + vel * (bound - tau)), hi)
    u = rng.uniform(size=a.shape)
    keep = np.all(a <= b, axis=1)
    return (a + u * (b - a))[keep]


def _probes(a: np.ndarray, b: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Points inside the segment a -> b, at most :data:`PROBE_S` of travel apart."""
    n = max(int(np.ceil(float(time_metric(a, b, vel)) / PROBE_S)), 1)
    s = np.arange(1, n)[:, None] / n
    return a + s * (b - a)


def informed_search(space: CompositeSpace, start: np.ndarray, goal: np.ndarray,
                    vel: np.ndarray, bound: float, *, iterations: int = SEARCH_ITERATIONS,
                    seed: int = 0) -> Search:
    """Composite paths from start to goal of travel time below ``bound``, certified.

    Args:
        space: The composite space and its certificate.
        start: Composite start configuration (dim,) [rad] (clear).
        goal: Composite goal configuration (dim,) [rad] (clear).
        vel: Velocity limits (dim,) [rad/s] (> 0).
        bound: Travel time a path must beat [s] (for example the current path's).
        iterations: Rounds at most: each grows a tree from one clear sample
            (a round whose fresh batch of :data:`SAMPLE_BATCH` samples has none
            clear grows nothing).
        seed: Seed of the samples.

    Returns:
        The paths found, each certified edge by edge (possibly none).
    """
    vel = np.asarray(vel, dtype=float)
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    lo, hi = space.lower, space.upper
    trees = (_Tree(start), _Tree(goal))
    rng = np.random.default_rng(seed)
    bound = float(bound)
    paths: list[np.ndarray] = []
    travel: list[float] = []
    cut_edges = 0
    drawn = 0
    pool: list[np.ndarray] = []
    floor = float(time_metric(start, goal, vel))  # no path beats the straight one
    for it in range(int(iterations)):
        if bound <= floor or floor == 0.0:  # nothing to gain (or nowhere to go)
            break
        if not pool:
            batch = _informed_samples(rng, start, goal, vel, bound, lo, hi, SAMPLE_BATCH)
            drawn += len(batch)
            pool = list(batch[space.clear_points(batch)][::-1]) if len(batch) else []
            if not pool:
                continue
        q = pool.pop()
        grow, other = trees[it % 2], trees[1 - it % 2]
        if float(time_metric(start, q, vel) + time_metric(q, goal, vel)) >= bound:
            continue  # drawn under a looser bound
        new = _grow(space, grow, q, float(time_metric(q, other.root, vel)), bound, vel)
        if new is None:
            continue
        # join the new node to the other tree, cheapest total first
        live = other.live()
        total = (grow.cost[new] + time_metric(np.array([other.nodes[k] for k in live]), q, vel)
                 + np.array(other.cost)[live])
        order = [int(live[k]) for k in np.argsort(total)[:TRIES] if total[k] < bound]
        m = _first_clear(space, [(q, other.nodes[k]) for k in order], vel)
        if m is None:
            continue
        found, cut = _certify_path(space, grow, new, other, order[m])
        cut_edges += cut
        if found is None:
            continue
        path = found if grow is trees[0] else found[::-1]
        paths.append(path)
        travel.append(travel_time(path, vel))
        bound = travel[-1] * SHRINK
    return Search(tuple(paths), tuple(travel), drawn,
                  sum(len(t.nodes) for t in trees), cut_edges)


def _first_clear(space: CompositeSpace, segments: list[tuple[np.ndarray, np.ndarray]],
                 vel: np.ndarray) -> int | None:
    """Index of the first segment whose probes all pass the point check.

    Coarse to fine: :data:`COARSE` probes of every segment in one batch, then
    the remaining probes of the segments that passed, in order.
    """
    if not segments:
        return None
    probes = [_probes(a, b, vel) for a, b in segments]
    coarse = [p[np.unique(np.linspace(0, len(p) - 1, min(COARSE, len(p))).astype(int))]
              if len(p) else p for p in probes]
    ok = space.clear_points(np.vstack(coarse)) if sum(map(len, coarse)) else np.ones(0, bool)
    ends = np.cumsum([len(p) for p in coarse])
    for k, (lo, hi) in enumerate(zip(np.concatenate([[0], ends[:-1]]), ends, strict=True)):
        if ok[lo:hi].all() and (len(probes[k]) <= COARSE or space.clear_at(probes[k])):
            return k
    return None


def _grow(space: CompositeSpace, tree: _Tree, q: np.ndarray, to_go: float, bound: float,
          vel: np.ndarray) -> int | None:
    """Join q to the cheapest node of the tree that passes the point check; its index."""
    live = tree.live()
    cost = np.array(tree.cost)[live] + time_metric(np.array([tree.nodes[k] for k in live]), q,
                                                    vel)
    order = [k for k in np.argsort(cost)[:TRIES] if cost[k] + to_go < bound]
    k = _first_clear(space, [(tree.nodes[int(live[k])], q) for k in order], vel)
    if k is None:
        return None
    return tree.add(q, float(cost[order[k]]), int(live[order[k]]))


def _certify_path(space: CompositeSpace, first: _Tree, i: int, second: _Tree,
                  j: int) -> tuple[np.ndarray | None, int]:
    """The path root(first) .. i, j .. root(second) if all its edges pass the certificate.

    Edges not certified yet are certified in one batch; a failing tree edge is
    cut with its subtree (and None returned), a certified one remembered.

    Returns:
        The path (None: an edge failed) and the number of tree edges cut.
    """
    up = first.chain(i)[::-1]  # root .. i
    down = second.chain(j)  # j .. root
    edges = ([(first, up[k], up[k - 1]) for k in range(1, len(up))]
             + [(second, down[k], down[k + 1]) for k in range(len(down) - 1)])
    todo = [(t, c, p) for t, c, p in edges if not t.certified[c]]
    a = [t.nodes[p] for t, c, p in todo] + [first.nodes[i]]
    b = [t.nodes[c] for t, c, p in todo] + [second.nodes[j]]
    ok = space.certify(np.array(a), np.array(b))
    for (t, c, _), good in zip(todo, ok[:-1], strict=True):
        if good:
            t.certified[c] = True
        else:
            t.cut(c)
    if not ok.all():
        return None, int(np.sum(~ok[:-1]))
    return np.array([first.nodes[k] for k in up] + [second.nodes[k] for k in down]), 0
