"""The lazy Cspace (planner.cspace.lazy): soundness against the completed graph and dense sampling.

Oracles:
* the completed graph (every node evaluated, every edge certified up front): lazy A* and lazy
  LPA* find paths of the same cost on random cells (or neither finds one);
* dense sampling of every edge of every lazy path (64 configurations per edge, the exact SSV
  distances to the obstacles and between the arm's self pairs): all clear, while the same
  search without the edge certificate returns a path that is not (the negative control);
* order independence: nodes evaluated in another order get the same configurations, and a
  small grid evaluated whole (``WHOLE_AT``) the same as node by node;
* LPA*'s edge removal against Dijkstra on random graphs.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import replace

import numpy as np
import pytest

import planner
import planner.cspace.lazy as lazy_mod
from planner.cspace import CspaceOptions, node_margins
from planner.cspace.lazy import LazyCspace, lazy_search
from planner.errors import NoPathFound
from planner.search import LPAStar, astar
from planner.ssv import Sphere
from planner.world import Obstacles
from planner.world.grid import Grid
from robots import load_robot


@pytest.fixture(autouse=True)
def node_by_node(monkeypatch: pytest.MonkeyPatch) -> None:
    """These small grids are evaluated node by node, as a large grid is (the tests of the
    whole-grid batch set ``WHOLE_AT`` back themselves)."""
    monkeypatch.setattr(lazy_mod, "WHOLE_AT", 0)


def six_axis_task():
    """The six-axis arm (tool pointing down along +x) moving its tool 0.6 m along -y."""
    robot = load_robot("six_axis_arm_tool")
    seed = np.radians([0.0, 97.0, -109.0, 180.0, -102.0, 0.0])
    rot = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    start_q = robot.ik(np.array([0.8, 0.3, 1.0]), rotation=rot, seed=seed).q
    goal_q = robot.ik(np.array([0.8, -0.3, 1.0]), rotation=rot, seed=start_q).q
    return robot, start_q, goal_q


def random_cell(rng: np.random.Generator, arm: str):
    if arm == "ur5":
        robot = load_robot("ur5")
        grid = Grid(lower=(0.25, -0.35, 0.2), upper=(0.65, 0.35, 0.6), resolution=0.05)
        start_q = np.radians([35.0, -90, 90, -90, -90, 0])
        goal_q = np.radians([-35.0, -90, 90, -90, -90, 0])
    else:
        robot, start_q, goal_q = six_axis_task()
        grid = Grid(lower=(0.6, -0.4, 0.8), upper=(1.0, 0.4, 1.2), resolution=0.05)
    ends = np.array([robot.ee_position(start_q), robot.ee_position(goal_q)])
    centres = []
    while len(centres) < int(rng.integers(1, 4)) + 1:  # spheres away from the start and goal
        c = rng.uniform(grid.lower, grid.upper)
        if np.min(np.linalg.norm(ends - c, axis=1)) > 0.15:
            centres.append(c)
    obs = Obstacles([Sphere(c, float(rng.uniform(0.02, 0.06))) for c in centres])
    return robot, grid, obs, start_q, goal_q


def nodes_of(robot, grid, q):
    return tuple(int(v) for v in grid.near(robot.ee_position(q))[0])


def dense_clear(cs: LazyCspace, path) -> bool:
    s = np.linspace(0, 1, 64)[:, None]
    for a, b in itertools.pairwise(path):
        qa, qb = cs.config(a), cs.config(b)
        m = node_margins(cs.bodies, qa + s * (qb - qa), cs.obstacles, cs.options.clearance)
        if m.min() < 0:
            return False
    return True


CASES = [(arm, seed) for arm in ("six_axis", "ur5") for seed in range(6)]
#: Arms whose lazy Cspace takes its nodes from the flood fill (a free orientation: no
#: node-by-node closed form) and only its edges on demand.
FILLED = [("six_axis", 10), ("ur5", 11), ("ur5", 12), ("six_axis", 13)]


@pytest.mark.parametrize(("arm", "seed"), CASES + FILLED)
def test_lazy_paths_cost_what_the_completed_graph_gives(arm: str, seed: int,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    # Even seeds at the default tile, odd ones at 3 nodes: the tile is a batch size,
    # and on these small grids the default's tiles cover most of the grid, so the
    # laziness (fewer nodes evaluated than the full build) is checked at 3. The FILLED
    # cases (a free orientation) evaluate every node up front: their laziness is in the
    # edges, fewer certified than the completed graph's.
    filled = (arm, seed) in FILLED
    small = seed % 2 == 1
    if small:
        monkeypatch.setattr(lazy_mod, "TILE", 3)
    rng = np.random.default_rng(seed)
    opts = CspaceOptions(clearance=0.005, orientation="free" if filled else "fixed")
    for _ in range(10):  # draw until the obstacles leave the start and goal nodes free
        robot, grid, obs, qs, qg = random_cell(rng, arm)
        make = lambda: LazyCspace(robot, grid, obs, qs, options=opts)  # noqa: E731
        lazy = make()
        s, g = nodes_of(robot, grid, qs), nodes_of(robot, grid, qg)
        if s in lazy and g in lazy:
            break
    else:
        pytest.fail("no draw left the start and goal nodes free")
    full = make().complete()
    try:
        want = astar(full, s, g).cost
    except NoPathFound:
        want = None
    for kind in ("astar", "lpa"):
        lz = make()
        try:
            if kind == "astar":
                got = lazy_search(lz, lambda lz=lz: astar(lz, s, g))
            else:
                lpa = LPAStar(lz, s, g)
                got = lazy_search(lz, lpa.plan, lpa.remove_edges)
        except NoPathFound:
            assert want is None, (kind, want)
            continue
        assert want is not None
        assert got.cost == pytest.approx(want, rel=64 * np.finfo(float).eps), kind
        assert all(lz.known(a, b) for a, b in itertools.pairwise(got.path))
        assert dense_clear(lz, got.path)
        assert lz.filled == filled
        if filled:
            assert lz.evaluated == full.evaluated and lz.certified < full.certified
        else:
            assert lz.evaluated < full.evaluated or len(full) < 50 or not small


def test_without_the_certificate_a_path_collides() -> None:
    """The negative control: the optimistic graph alone (no edge certified) gives a path that
    dense sampling rejects, on a cell where a thin obstacle lies between two grid nodes."""
    robot, qs, qg = six_axis_task()
    grid = Grid(lower=(0.6, -0.4, 0.8), upper=(1.0, 0.4, 1.2), resolution=0.1)
    found = 0
    for x in np.linspace(0.72, 0.88, 5):
        for z in np.linspace(0.92, 1.08, 5):
            obs = Obstacles([Sphere(np.array([x, 0.05, z]), 0.02)])
            lz = LazyCspace(robot, grid, obs, qs, options=CspaceOptions(clearance=0.005))
            s, g = nodes_of(robot, grid, qs), nodes_of(robot, grid, qg)
            if s not in lz or g not in lz:
                continue
            try:
                res = astar(lz, s, g)  # optimistic: no certificate
            except NoPathFound:
                continue
            if not dense_clear(lz, res.path):
                found += 1
                certified = lazy_search(lz, lambda lz=lz, s=s, g=g: astar(lz, s, g))
                assert dense_clear(lz, certified.path)
    assert found > 0, "no cell where the optimistic path collides: the control is vacuous"


def test_node_configurations_do_not_depend_on_the_order() -> None:
    rng = np.random.default_rng(7)
    robot, grid, obs, qs, _ = random_cell(rng, "six_axis")
    a = LazyCspace(robot, grid, obs, qs)
    b = LazyCspace(robot, grid, obs, qs)
    nodes = [tuple(int(v) for v in n) for n in grid.unflat(np.arange(grid.size))]
    for n in nodes:
        _ = n in a
    for n in rng.permutation(len(nodes)):
        _ = nodes[n] in b
    for n in nodes:
        assert (n in a) == (n in b)
        if n in a:
            np.testing.assert_array_equal(a.config(n), b.config(n))
    q = a.config(next(n for n in nodes if n in a))
    pose = robot.ee_pose(q)
    np.testing.assert_allclose(pose[:3, :3], a.rotation, atol=1e3 * np.finfo(float).eps)


@pytest.mark.parametrize("arm", ["six_axis", "ur5"])
def test_compiled_neighbours_are_the_numpy_ones(monkeypatch: pytest.MonkeyPatch,
                                                arm: str) -> None:
    """A node's optimistic edges, from the compiled selection, are NumPy's tuple for tuple
    (the same order, which the searches' ties follow): on every grid node, corners and faces
    included, asked about in a shuffled order on two Cspaces (so some nodes meet unevaluated
    neighbours, evaluated first, and some do not), with edges whose certificate failed left
    out the same way and nodes that are not kept."""
    import planner.cspace.fill_kernels as fk

    rng = np.random.default_rng(21)
    robot, grid, obs, qs, _ = random_cell(rng, arm)
    nodes = [tuple(int(v) for v in n) for n in grid.unflat(np.arange(grid.size))]
    order = rng.permutation(len(nodes))
    calls = []
    real = fk.node_neighbors
    monkeypatch.setattr(fk, "node_neighbors", lambda *a: calls.append(real(*a)) or calls[-1])
    got = {}
    for backend in ("numpy", "numba"):
        monkeypatch.setenv("SSVPLAN_KERNELS", backend)
        lz = LazyCspace(robot, grid, obs, qs)
        for n in order[: len(order) // 2]:
            lz.neighbors(nodes[n])
        kept = [n for n in nodes if n in lz]
        bad = [(a, b) for a in kept[::7] for b, _ in lz.neighbors(a)][:40]
        for a, b in bad:  # edges whose certificate failed
            lz._edges[(a, b) if a <= b else (b, a)] = False
        lz._adj.clear()
        got[backend] = [lz.neighbors(nodes[n]) for n in order]
    assert got["numba"] == got["numpy"]
    assert min(calls) == -1 and max(calls) > 0  # (unevaluated neighbours first; and not)
    outside = np.zeros(26, dtype=np.int64)
    assert real(*grid.shape, np.asarray(grid.shape), lz._status, lz._row, lz._Q,
                lazy_mod._OFFSETS, 1.0, lazy_mod._UNREACHED, outside) == -1
    assert real(-1, 0, 0, np.asarray(grid.shape), lz._status, lz._row, lz._Q,
                lazy_mod._OFFSETS, 1.0, lazy_mod._UNREACHED, outside) == -1
    assert any(not t for t in got["numpy"]) and any(len(t) == 26 for t in got["numpy"])
    assert any(len(t) not in (0, 26) for t in got["numpy"])


class _Grid2D:
    """A random weighted grid graph for LPA*'s edge removal (edges can be taken away)."""

    def __init__(self, rng: np.random.Generator, n: int) -> None:
        self.w: dict = {}
        for i, j in itertools.product(range(n), repeat=2):
            for di, dj in ((1, 0), (0, 1), (1, 1)):
                a, b = (i, j), (i + di, j + dj)
                if b[0] < n and b[1] < n:
                    self.w[(a, b)] = float(rng.uniform(1.5, 3.0))
        self.removed: set = set()

    def cost(self, a, b):
        return self.w.get((a, b), self.w.get((b, a)))

    def neighbors(self, a):
        out = []
        for di, dj in itertools.product((-1, 0, 1), repeat=2):
            b = (a[0] + di, a[1] + dj)
            c = self.cost(a, b)
            if c is not None and frozenset((a, b)) not in self.removed:
                out.append((b, c))
        return out

    def heuristic(self, a, b):
        return 1.5 * max(abs(a[0] - b[0]), abs(a[1] - b[1]))


def _dijkstra(g: _Grid2D, s, t) -> float | None:
    dist = {s: 0.0}
    heap = [(0.0, s)]
    while heap:
        d, a = heapq.heappop(heap)
        if a == t:
            return d
        if d > dist[a]:
            continue
        for b, c in g.neighbors(a):
            if d + c < dist.get(b, np.inf):
                dist[b] = d + c
                heapq.heappush(heap, (d + c, b))
    return None


@pytest.mark.parametrize("seed", range(8))
def test_lpa_edge_removal_matches_dijkstra(seed: int) -> None:
    rng = np.random.default_rng(seed)
    g = _Grid2D(rng, 9)
    s, t = (0, 0), (8, 8)
    lpa = LPAStar(g, s, t)
    for _ in range(12):
        want = _dijkstra(g, s, t)
        try:
            got = lpa.plan().cost
        except NoPathFound:
            assert want is None
            break
        assert got == pytest.approx(want, rel=1e-12)
        path = _path(lpa, g, s, t)
        k = int(rng.integers(len(path) - 1))  # cut an edge of the current path
        a, b = path[k], path[k + 1]
        c = g.cost(a, b)
        g.removed.add(frozenset((a, b)))
        lpa.remove_edges([(a, b, c)])


def _path(lpa: LPAStar, g, s, t):
    return list(lpa.plan().path)


def test_pipeline_with_a_lazy_cspace() -> None:
    scn = planner.load_scenario("example1")
    scn = replace(scn, planner=replace(scn.planner, cspace="lazy"))
    cell = planner.prepare_cell(scn)
    assert all(getattr(a.cspace, "lazy", False) for a in cell.arms)
    res = planner.plan(scn, "lpa", cell=cell)
    assert res.ok and res.to_json()["cspace"] == "lazy"
    full = planner.prepare_cell(planner.load_scenario("example1"))
    for arm, lz in zip(full.arms, cell.arms, strict=True):
        assert lz.cspace.evaluated < len(arm.cspace) * 1.5  # it touched part of the box
    for a, arm in zip(res.arms, cell.arms, strict=True):
        nodes = [n for n in a.path.nodes if n is not None]
        assert dense_clear(arm.cspace, [n for k, n in enumerate(nodes)
                                        if k == 0 or n != nodes[k - 1]])


def test_certify_refuses_edges_with_removed_ends() -> None:
    from planner.errors import PlannerError

    robot, qs, _ = six_axis_task()
    grid = Grid(lower=(0.6, -0.4, 0.8), upper=(1.0, 0.4, 1.2), resolution=0.1)
    obs = Obstacles([Sphere(np.array([0.8, 0.0, 1.0]), 0.03)])
    lz = LazyCspace(robot, grid, obs, qs)
    s = nodes_of(robot, grid, qs)
    gone = next(tuple(int(v) for v in n) for n in grid.unflat(np.arange(grid.size))
                if tuple(int(v) for v in n) not in lz)
    with pytest.raises(PlannerError, match="kept nodes"):
        lz.certify([(s, gone)])


def _grid_distances(shape, goal) -> dict:
    """Dijkstra from ``goal`` over every node of an empty 26-neighbour grid [nodes]."""
    offs = [d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)]
    dist = {goal: 0.0}
    heap = [(0.0, goal)]
    while heap:
        d, a = heapq.heappop(heap)
        if d > dist[a]:
            continue
        for o in offs:
            b = (a[0] + o[0], a[1] + o[1], a[2] + o[2])
            if all(0 <= b[i] < shape[i] for i in range(3)):
                nd = d + float(np.sqrt(np.dot(o, o)))
                if nd < dist.get(b, np.inf):
                    dist[b] = nd
                    heapq.heappush(heap, (nd, b))
    return dist


def _heuristic_faults(h, cs: LazyCspace, goal, dist) -> tuple[int, int]:
    """(overestimates of the true grid distance, edges where h drops by more than the step)."""
    eps = 8 * np.finfo(float).eps * max(dist.values()) * cs.grid.resolution
    over = sum(h(n, goal) > dist[n] * cs.grid.resolution + eps for n in dist)
    jumps = 0
    for n in dist:
        for o in itertools.product((-1, 0, 1), repeat=3):
            m = (n[0] + o[0], n[1] + o[1], n[2] + o[2])
            if o != (0, 0, 0) and m in dist:
                jumps += h(n, goal) > cs.edge_cost(n, m) + h(m, goal) + eps
    return int(over), int(jumps)


def test_heuristic_is_the_empty_grid_distance_and_consistent() -> None:
    """Oracle: Dijkstra on the empty grid. The octile heuristic equals it (so it is
    admissible on any Cspace, whose nodes and edges are a subset) and is consistent;
    a heuristic 2 % too large is caught by the same checks (negative control)."""
    robot, start_q, _ = six_axis_task()
    grid = Grid(lower=(0.6, -0.4, 0.8), upper=(1.0, 0.4, 1.2), resolution=0.05)
    cs = LazyCspace(robot, grid, Obstacles([]), start_q)
    goal = (3, 5, 2)
    dist = _grid_distances(grid.shape, goal)
    assert len(dist) == grid.size
    tight = max(abs(cs.heuristic(n, goal) - d * grid.resolution) for n, d in dist.items())
    assert tight <= 8 * np.finfo(float).eps * max(dist.values()) * grid.resolution
    assert _heuristic_faults(cs.heuristic, cs, goal, dist) == (0, 0)
    over, jumps = _heuristic_faults(lambda a, b: 1.02 * cs.heuristic(a, b), cs, goal, dist)
    assert over > 0 and jumps > 0
    # every listed edge costs what edge_cost says
    node = (2, 2, 2)
    listed = cs.neighbors(node)
    assert len(listed) == 26
    for m, c in listed:  # the listed cost, the cost lazy_search reports, the grid step
        step = np.subtract(m, node)
        assert c == cs.edge_cost(node, m) == grid.resolution * np.sqrt(np.dot(step, step))


# -- the disk cache of what was evaluated -----------------------------------------------------
def _lazy_run(lz: LazyCspace, s, g):
    lpa = LPAStar(lz, s, g)
    return lazy_search(lz, lpa.plan, lpa.remove_edges)


def _work(monkeypatch: pytest.MonkeyPatch) -> dict:
    """Counts the edges whose certificate runs, from here on."""
    done = {"edges": 0}
    real_check = lazy_mod.check_motions

    def check(bodies, q0, *a, **k):
        done["edges"] += len(q0)
        return real_check(bodies, q0, *a, **k)

    monkeypatch.setattr(lazy_mod, "check_motions", check)
    return done


def _cell_and_goals():
    robot, qs, qg = six_axis_task()
    grid = Grid(lower=(0.6, -0.4, 0.8), upper=(1.0, 0.4, 1.2), resolution=0.025)
    obs = Obstacles([Sphere(np.array([0.8, 0.0, 1.0]), 0.05)])
    s, g = nodes_of(robot, grid, qs), nodes_of(robot, grid, qg)
    other = (1, 16, 1)  # a second goal in the same cell, in tiles the first run left alone
    return robot, grid, obs, qs, s, g, other


def _count_ik(monkeypatch: pytest.MonkeyPatch, lz: LazyCspace) -> list[int]:
    rows: list[int] = []
    real = lz._solver.on_branch
    monkeypatch.setattr(lz._solver, "on_branch",
                        lambda poses, *a: rows.append(len(poses)) or real(poses, *a))
    return rows


def test_a_restored_lazy_cspace_plans_as_a_fresh_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """A search on a Cspace restored from an earlier run's snapshot returns the same path,
    cost and counts as on a fresh Cspace, evaluating only what the earlier run had not."""
    robot, grid, obs, qs, s, g, other = _cell_and_goals()
    first = LazyCspace(robot, grid, obs, qs)
    _lazy_run(first, s, g)  # the earlier run
    snap = first.snapshot()
    assert snap["flat"].size == first.evaluated and snap["edge_a"].size == first.certified
    for goal in (g, other):  # the same task, then another goal in the same cell
        fresh = LazyCspace(robot, grid, obs, qs)
        want = _lazy_run(fresh, s, goal)
        warm = LazyCspace(robot, grid, obs, qs)
        assert warm.restore(snap)
        rows = _count_ik(monkeypatch, warm)
        edges = _work(monkeypatch)
        got = _lazy_run(warm, s, goal)
        monkeypatch.undo()
        assert got.path == want.path and got.cost == want.cost
        assert (got.expanded, got.generated) == (want.expanded, want.generated)
        assert warm.counts() == fresh.counts()
        assert warm.rejected_edges == fresh.rejected_edges
        if goal == g:  # everything was known: no IK, no certificate ran
            assert sum(rows) == 0 and edges["edges"] == 0
        else:  # only what the first run had not evaluated
            assert 0 < sum(rows) < fresh.evaluated
    # the snapshot of a restored Cspace holds both runs' nodes
    assert warm.snapshot()["flat"].size >= max(first.evaluated, warm.evaluated)


def test_control_a_tampered_snapshot_changes_the_plan() -> None:
    """Negative control: the restored certificates are really used (a certificate turned
    to False on the path makes the search go round it), so the equality above means
    something; and a snapshot that does not fit is refused."""
    robot, grid, obs, qs, s, g, _ = _cell_and_goals()
    first = LazyCspace(robot, grid, obs, qs)
    want = _lazy_run(first, s, g)
    snap = first.snapshot()
    a, b = want.path[len(want.path) // 2], want.path[len(want.path) // 2 + 1]
    fa, fb = grid.flat(np.array([a, b]))
    hit = ((snap["edge_a"] == fa) & (snap["edge_b"] == fb)) | (
        (snap["edge_a"] == fb) & (snap["edge_b"] == fa))
    assert hit.sum() == 1
    bad = {**snap, "edge_free": np.where(hit, False, snap["edge_free"])}
    warm = LazyCspace(robot, grid, obs, qs)
    assert warm.restore(bad)
    got = _lazy_run(warm, s, g)
    used = {frozenset(e) for e in itertools.pairwise(got.path)}
    assert got.path != want.path and frozenset((a, b)) not in used
    for broken in ({**snap, "q": snap["q"][:, :3]}, {**snap, "flat": snap["flat"] + grid.size},
                   {k: v for k, v in snap.items() if k != "margins"}):
        assert not LazyCspace(robot, grid, obs, qs).restore(broken)


def test_the_cache_keeps_what_lazy_plans_evaluated(tmp_path) -> None:
    """Through prepare_cell / plan: a second run reads the first's entry and gives the same
    result; a corrupt entry is dropped and costs nothing but the caching."""
    from planner.cspace.cache import CspaceCache

    scn = planner.load_scenario("example1")
    scn = replace(scn, planner=replace(scn.planner, cspace="lazy"))
    results, counts = [], []
    stamps = None
    for _ in range(2):
        cache = CspaceCache(tmp_path)
        cell = planner.prepare_cell(scn, cache=cache)
        results.append(planner.plan(scn, "lpa", cell=cell))
        counts.append([a.cspace.counts() for a in cell.arms])
        assert (cache.hits, cache.misses) == ((0, 2) if len(results) == 1 else (2, 0))
        now = {p.name: p.read_bytes() for p in tmp_path.glob("cspace-lazy-*.npz")}
        if stamps is not None:  # the warm run evaluated nothing new: nothing rewritten
            assert now == stamps
        stamps = now
    entries = sorted(tmp_path.glob("cspace-lazy-*.npz"))
    assert len(entries) == 2
    a, b = results
    assert a.status == b.status and a.episodes == b.episodes
    for x, y in zip(a.arms, b.arms, strict=True):
        assert np.array_equal(x.path.q, y.path.q)
    assert counts[0] == counts[1]
    entries[0].write_bytes(b"not an npz")
    cache = CspaceCache(tmp_path)
    cell = planner.prepare_cell(scn, cache=cache)
    again = planner.plan(scn, "lpa", cell=cell)
    assert (cache.hits, cache.misses) == (1, 1)
    assert all(np.array_equal(x.path.q, y.path.q) for x, y in zip(a.arms, again.arms,
                                                                   strict=True))


def test_a_restored_cspace_gives_back_its_snapshot_and_runs_goal_after_goal() -> None:
    """snapshot() of a restored Cspace that evaluated nothing yet is the snapshot it took;
    a warm Cspace planning to several goals in turn, with A* and LPA* alternating, gives
    what a fresh one gives at every step."""
    robot, grid, obs, qs, s, g, other = _cell_and_goals()
    first = LazyCspace(robot, grid, obs, qs)
    _lazy_run(first, s, g)
    snap = first.snapshot()
    warm = LazyCspace(robot, grid, obs, qs)
    assert warm.restore(snap)
    back = warm.snapshot()  # nothing kept by this one yet
    for k in snap:
        assert np.array_equal(back[k], snap[k]), k
    fresh = LazyCspace(robot, grid, obs, qs)
    for goal, kind in ((other, "astar"), (g, "lpa"), ((8, 16, 1), "astar"), (other, "lpa")):
        runs = []
        for lz in (warm, fresh):
            if kind == "astar":
                runs.append(lazy_search(lz, lambda lz=lz, goal=goal: astar(lz, s, goal)))
            else:
                runs.append(_lazy_run(lz, s, goal))
        a, b = runs
        assert (a.path, a.cost, a.expanded, a.generated) == (b.path, b.cost, b.expanded,
                                                             b.generated), (goal, kind)
        assert warm.counts() == fresh.counts() and list(warm._edges.items()) == list(
            fresh._edges.items())


def test_two_runs_from_one_entry_keep_both_in_the_cache(tmp_path) -> None:
    """Two runs that start from the same entry and write in turn: the entry keeps the union
    (the second writer merges what the first one wrote), and it restores."""
    from planner.cspace.cache import CspaceCache

    robot, grid, obs, qs, s, g, other = _cell_and_goals()
    opts = CspaceOptions()
    cache = CspaceCache(tmp_path)
    one = cache.lazy(robot, grid, obs, qs, opts, None)
    two = cache.lazy(robot, grid, obs, qs, opts, None)
    _lazy_run(one, s, g)
    _lazy_run(two, s, other)
    one.persist()
    two.persist()
    (entry,) = tmp_path.glob("cspace-lazy-*.npz")
    with np.load(entry) as z:
        kept = {k: z[k] for k in z.files}
    for run in (one, two):
        mine = run.snapshot()
        assert set(mine["flat"].tolist()) <= set(kept["flat"].tolist())
        assert set(zip(mine["edge_a"].tolist(), mine["edge_b"].tolist())) <= set(
            zip(kept["edge_a"].tolist(), kept["edge_b"].tolist()))
    assert kept["flat"].size > max(one.evaluated, two.evaluated)
    third = cache.lazy(robot, grid, obs, qs, opts, None)
    assert cache.hits == 1  # the merged entry fits
    fresh = LazyCspace(robot, grid, obs, qs)
    assert _lazy_run(third, s, other).path == _lazy_run(fresh, s, other).path


def test_the_cache_never_costs_the_plan(tmp_path, monkeypatch: pytest.MonkeyPatch,
                                       capsys: pytest.CaptureFixture) -> None:
    """A snapshot that fails to write, or an unreadable entry that cannot be removed (a
    read-only folder), costs the caching only: a warning, never an exception."""
    from pathlib import Path

    from planner.cspace.cache import CspaceCache

    robot, grid, obs, qs, s, g, _ = _cell_and_goals()
    cache = CspaceCache(tmp_path)
    lz = cache.lazy(robot, grid, obs, qs, CspaceOptions(), None)
    _lazy_run(lz, s, g)

    def boom(self):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(LazyCspace, "snapshot", boom)
    lz.persist()
    assert "lazy Cspace cache not written (disk on fire)" in capsys.readouterr().err
    monkeypatch.undo()
    entry = tmp_path / "cspace-lazy-x.npz"
    entry.write_bytes(b"junk")

    def read_only(self, missing_ok=False):
        raise PermissionError("read-only folder")

    monkeypatch.setattr(Path, "unlink", read_only)
    assert CspaceCache._read_lazy(entry) == {}
    assert entry.exists()


# -- arms without the node-by-node rule: the flood fill's nodes, the edges on demand ------
def _free_ur5_cell():
    robot = load_robot("ur5")
    grid = Grid(lower=(0.25, -0.35, 0.2), upper=(0.65, 0.35, 0.6), resolution=0.05)
    qs = np.radians([35.0, -90, 90, -90, -90, 0])
    qg = np.radians([-35.0, -90, 90, -90, -90, 0])
    obs = Obstacles([Sphere(np.array([0.45, 0.0, 0.42]), 0.06)])
    opts = CspaceOptions(clearance=0.005, orientation="free")
    return robot, grid, obs, qs, nodes_of(robot, grid, qs), nodes_of(robot, grid, qg), opts


@pytest.mark.parametrize("orientation", ["free", "fixed"])
def test_filled_nodes_and_completed_edges_are_the_full_builds(orientation: str) -> None:
    """A lazy Cspace without the node-by-node rule (the Panda has no closed form; the UR5
    with a free orientation) has the full build's nodes, bit for bit, and its completed
    graph the full build's edges on the start's component."""
    from planner.cspace import build_cspace

    if orientation == "free":
        robot, grid, obs, qs, s, _, opts = _free_ur5_cell()
    else:
        robot = load_robot("panda")
        qs = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
        p = robot.ee_position(qs)
        grid = Grid(lower=tuple(p - 0.15), upper=tuple(p + 0.15), resolution=0.05)
        obs = Obstacles([Sphere(p + np.array([0.1, 0.1, 0.0]), 0.04)])
        opts = CspaceOptions(clearance=0.005)
        s = nodes_of(robot, grid, qs)
    full = build_cspace(robot, grid, obs, qs, options=opts)
    lz = LazyCspace(robot, grid, obs, qs, options=opts)
    assert lz.filled and lz.evaluated == 0 and (lz.rotation is None) == (orientation == "free")
    assert s in lz  # the first question fills every node
    assert lz.evaluated == full.evaluated and len(lz) == len(full)
    assert np.array_equal(lz._status, full.status)
    for k, n in enumerate(full._node_t):
        assert np.array_equal(lz.config(n), full.q[k])
    lz.complete()
    seen, todo = {s}, [s]  # the full build's component of the start
    while todo:
        for m, _ in full.neighbors(todo.pop()):
            if m not in seen:
                seen.add(m)
                todo.append(m)
    want = {frozenset((a, m)) for a in seen for m, _ in full.neighbors(a)}
    got = {frozenset(e) for e, ok in lz._edges.items() if ok}
    assert got == want and len(want) > 0
    assert lz.rejected_edges["motion"] == sum(not ok for ok in lz._edges.values())


def test_certificates_are_the_full_builds_whichever_way_asked(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Each edge is certified from its lesser end, with the axis distances of its ends'
    rows (kept, computed once): the full build's motion, so its certificate is the full
    build's however the search asks for it (here, edges asked both ways round)."""
    from planner.cspace import build_cspace
    from planner.world import motion_bounds

    robot, grid, obs, qs, s, _, opts = _free_ur5_cell()
    full = build_cspace(robot, grid, obs, qs, options=opts)
    lz = LazyCspace(robot, grid, obs, qs, options=opts)
    calls = []
    real = lazy_mod.check_motions

    def recording(bodies, q0, q1, *args, **kw):
        calls.append((q0.copy(), q1.copy(), kw["rho0"].copy(), kw["rho1"].copy()))
        return real(bodies, q0, q1, *args, **kw)

    monkeypatch.setattr(lazy_mod, "check_motions", recording)
    assert s in lz
    rng = np.random.default_rng(5)
    nodes = [n for n in full._node_t]
    asked = []
    for n in rng.choice(len(nodes), 40, replace=False):
        a = nodes[n]
        for m, _ in lz.neighbors(a)[:4]:
            asked.append((a, m) if rng.random() < 0.5 else (m, a))
    asked = list(dict.fromkeys(tuple(sorted(e)) for e in asked))
    asked = [e if k % 2 else e[::-1] for k, e in enumerate(asked)]  # half of them reversed
    got = lz.certify(asked)
    want = np.array([any(m == b for m, _ in full.neighbors(a)) for a, b in asked])
    assert np.array_equal(got, want) and 0 < want.sum()
    q0, q1, r0, r1 = (np.concatenate(x) for x in zip(*calls, strict=True))
    lesser = [min(e) for e in asked]
    greater = [max(e) for e in asked]
    assert np.array_equal(q0, np.array([lz.config(n) for n in lesser]))
    assert np.array_equal(q1, np.array([lz.config(n) for n in greater]))
    bounds = motion_bounds(robot)
    assert np.array_equal(r0, bounds.axis_distances(q0))
    assert np.array_equal(r1, bounds.axis_distances(q1))
    # asked again, either way round: the kept answers, no new certificate
    assert np.array_equal(lz.certify([e[::-1] for e in asked]), got) and len(calls) == 1


def test_filled_lazy_cells_plan_the_full_builds_costs() -> None:
    """Through prepare_cell / plan, a cell whose arm has a free orientation: lazy, the same
    path lengths as the full build, far fewer edges certified, every path densely clear."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import bench_peers

    scn = bench_peers.ur5_pair_scenario()
    assert {r.orientation for r in scn.robots} == {"free"}
    res_full = planner.plan(scn, "lpa", cell=planner.prepare_cell(scn), coordination="paper")
    lazy = replace(scn, planner=replace(scn.planner, cspace="lazy"))
    cell = planner.prepare_cell(lazy)
    assert all(a.cspace.filled for a in cell.arms)
    res = planner.plan(lazy, "lpa", cell=cell, coordination="paper")
    assert res.ok and res_full.ok
    for a, b in zip(res.arms, res_full.arms, strict=True):
        assert a.metrics["coordinated_length_mm"] == pytest.approx(
            b.metrics["coordinated_length_mm"], rel=64 * np.finfo(float).eps)
    full = planner.prepare_cell(scn)
    for arm, fa in zip(cell.arms, full.arms, strict=True):
        assert len(arm.cspace) == len(fa.cspace)  # Table II's count: the same nodes
        assert arm.cspace.certified < fa.cspace.edges / 4
    for a, arm in zip(res.arms, cell.arms, strict=True):
        nodes = [n for n in a.path.nodes if n is not None]
        assert dense_clear(arm.cspace, [n for k, n in enumerate(nodes)
                                        if k == 0 or n != nodes[k - 1]])


def test_a_restored_filled_cspace_fills_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    """A filled Cspace restored from a snapshot takes its nodes from it (no flood fill) and
    plans as a fresh one; a snapshot without a whole fill (an old entry, or a tampered
    marker) is refused, so the nodes are never half known."""
    robot, grid, obs, qs, s, g, opts = _free_ur5_cell()
    first = LazyCspace(robot, grid, obs, qs, options=opts)
    want = _lazy_run(first, s, g)
    snap = first.snapshot()
    assert snap["filled"].tolist() == [True]
    warm = LazyCspace(robot, grid, obs, qs, options=opts)
    assert warm.restore(snap)
    calls = []
    real = lazy_mod.fill_nodes
    monkeypatch.setattr(lazy_mod, "fill_nodes", lambda *a, **k: calls.append(1) or real(*a, **k))
    edges = _work(monkeypatch)
    got = _lazy_run(warm, s, g)
    assert calls == [] and edges["edges"] == 0
    assert got.path == want.path and got.cost == want.cost
    assert warm.counts() == first.counts()
    # the control: a fresh one does fill (so the zero above is the restore's doing)
    fresh = LazyCspace(robot, grid, obs, qs, options=opts)
    _lazy_run(fresh, s, g)
    assert calls == [1] and fresh.counts() == first.counts()
    for broken in ({k: v for k, v in snap.items() if k != "filled"},
                   {**snap, "filled": np.array([False])}):
        assert not LazyCspace(robot, grid, obs, qs, options=opts).restore(broken)
    # an entry written by a node-by-node Cspace is not a fill
    assert not LazyCspace(robot, grid, obs, qs, options=opts).restore(
        LazyCspace(robot, grid, obs, qs).snapshot())



def test_the_compiled_rows_are_the_numpy_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    """A filled Cspace's compressed rows: compiled (numba) and NumPy give the same arrays,
    bit for bit, on a cell where the joint step and removed nodes drop some neighbours."""
    pytest.importorskip("numba")
    robot, grid, obs, qs, s, _, opts = _free_ur5_cell()
    rows = {}
    for step in (opts.max_joint_step, 0.2):
        lz = LazyCspace(robot, grid, obs, qs, options=replace(opts, max_joint_step=step))
        monkeypatch.setattr(lazy_mod, "kernel_backend", lambda: "numba")
        lz.fill()
        got = lz.compiled_graph()
        monkeypatch.setattr(lazy_mod, "kernel_backend", lambda: "numpy")
        lz._index_graph()
        want = lz.compiled_graph()
        for a in ("_adj_start", "_adj_rows", "_adj_cost", "nodes"):
            assert np.array_equal(getattr(got, a), getattr(want, a)), a
        assert got._node_t == want._node_t
        rows[step] = want._adj_rows
        assert len(want._adj_rows) < 26 * len(lz)  # some neighbours dropped
    # the control: another joint step drops other neighbours (the comparison sees them)
    assert len(rows[0.2]) < len(rows[opts.max_joint_step])


def test_the_nodes_evaluated_for_the_connectors_count_as_cspace_time() -> None:
    """A lazy cell's node evaluations (the tiles near the starts and goals, asked while the
    connectors are made) are Cspace time, not setup: cspace_s holds every second of them,
    and setup_s + cspace_s is still the whole preparation."""
    import time
    from pathlib import Path

    scn = planner.load_scenario(Path(__file__).parent / "scenarios" / "cross_wait.toml")
    scn = replace(scn, planner=replace(scn.planner, cspace="lazy"))
    t0 = time.perf_counter()
    cell = planner.prepare_cell(scn)
    total = time.perf_counter() - t0
    spent = sum(a.cspace.evaluate_s for a in cell.arms)
    assert spent > 0 and not any(a.cspace.filled for a in cell.arms)
    assert cell.timing["cspace_s"] >= spent
    assert cell.timing["setup_s"] > 0
    assert cell.timing["setup_s"] + cell.timing["cspace_s"] <= total


# -- small grids, evaluated whole ---------------------------------------------------------
@pytest.mark.parametrize("arm", ["six_axis", "ur5"])
def test_a_whole_grid_is_the_node_by_node_graph(arm: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A grid of at most WHOLE_AT nodes is evaluated in one batch at the first question: every
    node's status and configuration are the node-by-node rule's, bit for bit, and LazySP on it
    (compiled LPA* and Python A*) gives the completed graph's costs, every path certified and
    densely clear."""
    from planner.cspace.search import CompiledLPAStar, compiled_lpa

    rng = np.random.default_rng(21 if arm == "ur5" else 20)
    for _ in range(10):
        robot, grid, obs, qs, qg = random_cell(rng, arm)
        s, g = nodes_of(robot, grid, qs), nodes_of(robot, grid, qg)
        tiles = LazyCspace(robot, grid, obs, qs)
        if s in tiles and g in tiles:
            break
    full = LazyCspace(robot, grid, obs, qs).complete()
    want = astar(full, s, g).cost
    monkeypatch.setattr(lazy_mod, "WHOLE_AT", grid.size)
    whole = LazyCspace(robot, grid, obs, qs)
    assert whole.whole and not whole.filled and whole.evaluated == 0
    assert s in whole and whole.evaluated == grid.size
    for f in range(grid.size):  # the same rule, node by node
        n = tuple(int(v) for v in grid.unflat(np.array([f]))[0])
        assert whole.status(n) == tiles.status(n)
        if n in tiles:
            assert np.array_equal(whole.config(n), tiles.config(n))
    lpa = compiled_lpa(whole, s, g)
    assert isinstance(lpa, CompiledLPAStar)
    for got in (lazy_search(whole, lpa.plan, lpa.remove_edges),
                lazy_search(whole, lambda: astar(whole, s, g))):
        assert got.cost == pytest.approx(want, rel=64 * np.finfo(float).eps)
        assert all(whole.known(a, b) for a, b in itertools.pairwise(got.path))
        assert dense_clear(whole, got.path)
    assert whole.certified < full.certified
    fresh_whole = LazyCspace(robot, grid, obs, qs)
    monkeypatch.setattr(lazy_mod, "WHOLE_AT", 0)
    fresh_tiles = LazyCspace(robot, grid, obs, qs)
    kept = [n for n in map(tuple, grid.unflat(np.arange(grid.size)).tolist()) if n in tiles]
    assert fresh_whole.whole and not fresh_tiles.whole
    for n in kept:  # the optimistic edges, read from the rows, are neighbors' own
        assert fresh_whole.neighbors(n) == fresh_tiles.neighbors(n)
    # one above the threshold: node by node again
    monkeypatch.setattr(lazy_mod, "WHOLE_AT", grid.size - 1)
    assert not LazyCspace(robot, grid, obs, qs).whole


def test_a_restored_whole_grid_evaluates_only_what_is_new(monkeypatch: pytest.MonkeyPatch) -> None:
    """A whole grid restored from a node-by-node run's snapshot recalls those nodes and
    evaluates only the others, with the counts of a fresh whole evaluation."""
    robot, grid, obs, qs, s, g, _ = _cell_and_goals()
    first = LazyCspace(robot, grid, obs, qs)
    _lazy_run(first, s, g)
    snap = first.snapshot()
    monkeypatch.setattr(lazy_mod, "WHOLE_AT", grid.size)
    fresh = LazyCspace(robot, grid, obs, qs)
    want = _lazy_run(fresh, s, g)
    warm = LazyCspace(robot, grid, obs, qs)
    assert warm.restore(snap)
    rows = _count_ik(monkeypatch, warm)
    got = _lazy_run(warm, s, g)
    assert got.path == want.path and got.cost == want.cost
    assert warm.counts()["evaluated"] == fresh.counts()["evaluated"] == grid.size
    assert sum(rows) == grid.size - first.evaluated  # the rest, in one batch


def test_the_merged_entry_keeps_the_fill_marker() -> None:
    """Two runs' snapshots of a filled Cspace merge into one that still restores (a lost
    marker would make every later run fill again); with an entry that lacks it, the filled
    side's marker stands."""
    from planner.cspace.lazy import merge_snapshots

    robot, grid, obs, qs, s, g, opts = _free_ur5_cell()
    a = LazyCspace(robot, grid, obs, qs, options=opts)
    _lazy_run(a, s, g)
    b = LazyCspace(robot, grid, obs, qs, options=opts)
    b.fill()
    merged = merge_snapshots(a.snapshot(), b.snapshot())
    assert merged["filled"].tolist() == [True]
    assert LazyCspace(robot, grid, obs, qs, options=opts).restore(merged)
    old = {k: v for k, v in b.snapshot().items() if k != "filled"}
    assert merge_snapshots(a.snapshot(), old)["filled"].tolist() == [True]
    assert merge_snapshots(old, old)["filled"].tolist() == [False]


def test_an_interrupted_fill_leaves_nothing_half_done(monkeypatch: pytest.MonkeyPatch) -> None:
    """A fill that fails (here: interrupted in the flood fill's IK) leaves the Cspace as it
    was, and the next question fills it as a fresh one would; its time is counted once."""
    import time

    robot, grid, obs, qs, s, g, opts = _free_ur5_cell()
    lz = LazyCspace(robot, grid, obs, qs, options=opts)
    real = lazy_mod.fill_nodes

    def interrupted(*a, **k):
        k["progress"] = lambda done, total: (_ for _ in ()).throw(KeyboardInterrupt)
        return real(*a, **k)

    monkeypatch.setattr(lazy_mod, "fill_nodes", interrupted)
    with pytest.raises(KeyboardInterrupt):
        lz.fill()
    assert len(lz) == 0 and lz.evaluated == 0 and not lz._fill_done
    assert (lz._status == int(lazy_mod.NodeStatus.UNREACHED)).all() and lz._graph is None
    monkeypatch.setattr(lazy_mod, "fill_nodes", real)
    before = lz.evaluate_s
    t0 = time.perf_counter()
    assert s in lz  # the first question fills it, timed once (not again by the question)
    wall = time.perf_counter() - t0
    assert 0 < lz.evaluate_s - before <= wall
    fresh = LazyCspace(robot, grid, obs, qs, options=opts)
    assert _lazy_run(lz, s, g).path == _lazy_run(fresh, s, g).path
    assert lz.counts() == fresh.counts()

