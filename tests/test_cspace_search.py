"""The compiled LPA* on full Cspaces (planner.cspace.search) against planner.search.LPAStar.

The oracle is the Python LPA* on the same Cspace, given the same history:
every plan must give the same path, float cost, integer cost and counters
(expanded, generated), the same totals, and fail (no path) at the same
episode with the same counters. The histories block nodes on and off the
current path until the goal is cut off, and copies go their own ways.
"""

from __future__ import annotations

import random
from pathlib import Path

import pytest

pytest.importorskip("numba")

from planner.coordination import prepare_cell  # noqa: E402
from planner.cspace.search import CompiledLPAStar, compiled_lpa  # noqa: E402
from planner.errors import NoPathFound, SearchError  # noqa: E402
from planner.search import LPAStar  # noqa: E402
from planner.world.scenario import load_scenario  # noqa: E402

SCENARIOS = Path(__file__).parent / "scenarios"


@pytest.fixture(scope="module", params=["small.toml", "ur5_pair.toml", "ring4.toml"])
def cell(request):
    return prepare_cell(load_scenario(SCENARIOS / request.param))


def _same(a, b) -> None:
    assert (a.path, a.cost, a.quantised_cost, a.expanded, a.generated, a.quantum) == (
        b.path, b.cost, b.quantised_cost, b.expanded, b.generated, b.quantum)


def _run_both(ref: LPAStar, got: CompiledLPAStar, cs, start, goal, seed: int,
              episodes: int = 40) -> int:
    """Plan, block, plan... on both; returns the episodes until no path (or all)."""
    rng = random.Random(seed)
    others = [n for n in cs._node_t if n not in (start, goal)]
    for ep in range(episodes):
        try:
            want = ref.plan()
        except NoPathFound as exc:
            with pytest.raises(NoPathFound) as info:
                got.plan()
            assert (info.value.expanded, info.value.generated) == (exc.expanded, exc.generated)
            return ep
        _same(want, got.plan())
        inner = list(want.path[1:-1])
        nodes = rng.sample(inner, min(len(inner), rng.randint(1, 3)))
        nodes += rng.sample(others, min(len(others), rng.randint(0, 4)))
        nodes += nodes[:1]  # a repeat, and one already blocked
        ref.block(nodes)
        got.block(nodes)
        assert got.blocked == ref.blocked
        assert (got.total_expanded, got.total_generated, got.episodes) == (
            ref.total_expanded, ref.total_generated, ref.episodes)
    return episodes


def test_same_search_as_lpastar(cell) -> None:
    """Every arm of three cells, two histories each: the same episodes and failures."""
    for arm in cell.arms:
        cs, start, goal = arm.cspace, arm.start_node, arm.goal_node
        for seed in (0, 1):
            got = compiled_lpa(cs, start, goal)
            ref = LPAStar(cs, start, goal)
            assert isinstance(got, CompiledLPAStar) and got.quantum == ref.quantum
            if _run_both(ref, got, cs, start, goal, seed) < 40:
                continue
            # cut the goal off: every neighbour of it blocked (the start is never one here)
            ring = [v for v, _ in cs.neighbors(goal) if v != start]
            ref.block(ring)
            got.block(ring)
            assert _run_both(ref, got, cs, start, goal, seed, 1) == 0


def test_copies_go_their_own_ways(cell) -> None:
    """copy(): the copy and the original each match an LPA* with their own history."""
    arm = cell.arms[0]
    cs, start, goal = arm.cspace, arm.start_node, arm.goal_node
    original = compiled_lpa(cs, start, goal)
    ref = LPAStar(cs, start, goal)
    _same(ref.plan(), original.plan())
    twin, ref_twin = original.copy(), ref.copy()
    _run_both(ref, original, cs, start, goal, 5, 10)
    _run_both(ref_twin, twin, cs, start, goal, 6, 10)
    assert twin.blocked != original.blocked


def test_start_and_goal_cannot_be_blocked(cell) -> None:
    arm = cell.arms[0]
    got = compiled_lpa(arm.cspace, arm.start_node, arm.goal_node)
    for node in (arm.start_node, arm.goal_node):
        with pytest.raises(SearchError, match="cannot block"):
            got.block([node])
    assert not got.blocked
    _same(LPAStar(arm.cspace, arm.start_node, arm.goal_node).plan(), got.plan())


def test_only_where_it_applies(monkeypatch: pytest.MonkeyPatch, cell) -> None:
    """NumPy kernels, or a graph without compressed rows: the Python LPA* instead."""
    arm = cell.arms[0]
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    assert compiled_lpa(arm.cspace, arm.start_node, arm.goal_node) is None
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")

    class Lazy:
        lazy = True

    assert compiled_lpa(Lazy(), arm.start_node, arm.goal_node) is None


class _Reversed:
    """A Cspace whose neighbours come in reverse order (another tie-break of equal paths)."""

    def __init__(self, cs) -> None:
        self._cs = cs

    def neighbors(self, node):
        return tuple(reversed(self._cs.neighbors(node)))

    def heuristic(self, node, goal):
        return self._cs.heuristic(node, goal)


def test_the_comparison_sees_the_neighbour_order(cell) -> None:
    """Negative control: the Python LPA* with the neighbours reversed (the same costs, another
    order of equal choices) differs from the compiled one somewhere in the histories, so the
    equality above really checks the order (and the tie-breaking that depends on it)."""
    differs = False
    for arm in cell.arms:
        cs, start, goal = arm.cspace, arm.start_node, arm.goal_node
        ref, got = LPAStar(_Reversed(cs), start, goal), compiled_lpa(cs, start, goal)
        try:
            _run_both(ref, got, cs, start, goal, 0, 15)
        except AssertionError:
            differs = True
    assert differs


def test_queue_growth_and_compaction(monkeypatch: pytest.MonkeyPatch, cell) -> None:
    """A queue that must grow from one row, and one rebuilt at every plan: the same search."""
    from planner.cspace import search as search_mod

    monkeypatch.setattr(search_mod, "COMPACT_SLACK", 0)
    arm = cell.arms[-1]
    cs, start, goal = arm.cspace, arm.start_node, arm.goal_node
    got = compiled_lpa(cs, start, goal)
    got._heap = got._heap[:1].copy()  # full: the next entry doubles it
    _run_both(LPAStar(cs, start, goal), got, cs, start, goal, 3, 20)
    assert len(got._heap) > 1


def test_costs_that_do_not_fit_are_refused(cell) -> None:
    from planner.cspace import search as search_mod
    from planner.cspace import search_kernels

    assert search_mod.ABSENT == search_kernels.ABSENT  # one sentinel on both sides
    arm = cell.arms[0]
    cs, start, goal = arm.cspace, arm.start_node, arm.goal_node
    tiny = CompiledLPAStar(cs, start, goal, quantum=1e-300)
    assert not tiny.fits
    with pytest.raises(SearchError, match="2\\*\\*52"):
        tiny.plan()
    assert compiled_lpa(cs, start, (-1, -1, -1)) is None  # a goal off the graph: LPAStar's


# -- filled lazy Cspaces: the compiled LPA* with LazySP's removed edges -----------------
def _lazy_cell(name: str):
    from dataclasses import replace

    scn = load_scenario(SCENARIOS / name)
    return prepare_cell(replace(scn, planner=replace(scn.planner, cspace="lazy")))


def _obstacle_cell(seed: int, orientation: str = "free"):
    """A UR5, small spheres at grid cells' centres (between nodes, so that optimistic edges
    fail their certificates), twice: a free orientation fills the nodes by the flood fill, a
    fixed one evaluates this small grid whole by the closed form."""
    import numpy as np

    from planner.cspace import CspaceOptions
    from planner.cspace.lazy import LazyCspace
    from planner.ssv import Sphere
    from planner.world import Obstacles
    from planner.world.grid import Grid
    from robots import load_robot

    robot = load_robot("ur5")
    grid = Grid(lower=(0.25, -0.35, 0.2), upper=(0.65, 0.35, 0.6), resolution=0.05)
    qs = np.radians([35.0, -90, 90, -90, -90, 0])
    qg = np.radians([-35.0, -90, 90, -90, -90, 0])
    rng = np.random.default_rng(seed)
    centres = grid.position(grid.unflat(np.arange(grid.size))) + grid.resolution / 2
    obs = Obstacles([Sphere(c, 0.012) for c in centres[rng.choice(len(centres), 8,
                                                                   replace=False)]])
    opts = CspaceOptions(clearance=0.005, orientation=orientation)
    ends = [tuple(int(v) for v in grid.near(robot.ee_position(q))[0]) for q in (qs, qg)]
    return [LazyCspace(robot, grid, obs, qs, options=opts) for _ in range(2)], ends


def _lazy_both(ref_cs, got_cs, start, goal, seed: int, episodes: int = 25,
               make=compiled_lpa) -> int:
    """The Python LPA* on one copy of a filled lazy Cspace, the compiled one on the other,
    the same LazySP rounds and blocks; returns the edges removed."""
    from planner.cspace.lazy import lazy_search

    assert (ref_cs.filled or ref_cs.whole) and (got_cs.filled or got_cs.whole)
    ref, got = LPAStar(ref_cs, start, goal), make(got_cs, start, goal)
    assert isinstance(got, CompiledLPAStar) and got.quantum == ref.quantum
    rng = random.Random(seed)
    for _ in range(episodes):
        try:
            want = lazy_search(ref_cs, ref.plan, ref.remove_edges)
        except NoPathFound as exc:
            with pytest.raises(NoPathFound) as info:
                lazy_search(got_cs, got.plan, got.remove_edges)
            assert (info.value.expanded, info.value.generated) == (exc.expanded, exc.generated)
            break
        _same(want, lazy_search(got_cs, got.plan, got.remove_edges))
        assert ref_cs.counts() == got_cs.counts()
        inner = list(want.path[1:-1])
        nodes = rng.sample(inner, min(len(inner), rng.randint(1, 2)))
        ref.block(nodes)
        got.block(nodes)
        assert (got.total_expanded, got.total_generated) == (ref.total_expanded,
                                                             ref.total_generated)
    # new searches on the Cspaces as the history left them (the failed edges gone from the
    # start, as auto's later methods begin): the same again
    ref2, got2 = LPAStar(ref_cs, start, goal), make(got_cs, start, goal)
    try:
        want = lazy_search(ref_cs, ref2.plan, ref2.remove_edges)
    except NoPathFound:
        with pytest.raises(NoPathFound):
            lazy_search(got_cs, got2.plan, got2.remove_edges)
    else:
        _same(want, lazy_search(got_cs, got2.plan, got2.remove_edges))
    return ref_cs.rejected_edges["motion"]


@pytest.mark.parametrize("orientation", ["free", "fixed"])
def test_same_lazy_search_as_lpastar(orientation: str) -> None:
    """Lazy Cspaces with every node in (filled: a free orientation, the Panda; whole: a small
    grid by the closed form): the compiled LPA* gives the Python one's paths, costs and
    counters round by round, through removed edges and blocks."""
    removed = 0
    for seed in (0, 3, 4):
        (ref_cs, got_cs), (s, g) = _obstacle_cell(seed, orientation)
        assert ref_cs.whole == (orientation == "fixed")
        if s in ref_cs and g in ref_cs:
            removed += _lazy_both(ref_cs, got_cs, s, g, seed)
    assert removed > 0, "no certificate failed: remove_edges was never exercised"
    if orientation == "fixed":
        return
    for k in (0, 1):  # the cells' arms: UR5s with a free orientation, the Panda
        for name in ("ur5_pair.toml", "ur5_panda.toml"):
            ref_arm, got_arm = _lazy_cell(name).arms[k], _lazy_cell(name).arms[k]
            _lazy_both(ref_arm.cspace, got_arm.cspace, ref_arm.start_node, ref_arm.goal_node,
                       k, 10)


class _NoRepair(CompiledLPAStar):
    """remove_edges without the rhs repair: the costs go, the nodes they supported keep theirs."""

    def remove_edges(self, edges) -> None:
        from planner.cspace.search import ABSENT

        for u, v, _ in edges:
            for x, y in ((u, v), (v, u)):
                e = self._graph.entry(x, y)
                if e >= 0:
                    self._adj[2][e] = ABSENT


def test_control_the_comparison_sees_the_rhs_repair() -> None:
    """Negative control: a compiled search that drops the failed edges' costs but skips the
    rhs repair of LPAStar.remove_edges departs from the Python one in these histories, so
    their equality above checks the repair too."""
    differs = False
    for seed in (0, 3, 4):
        (ref_cs, got_cs), (s, g) = _obstacle_cell(seed)
        if s not in ref_cs or g not in ref_cs:
            continue
        make = lambda cs, a, b: _NoRepair(cs.compiled_graph(), a, b)  # noqa: E731
        try:
            _lazy_both(ref_cs, got_cs, s, g, seed, make=make)
        except (AssertionError, SearchError, NoPathFound):
            differs = True
    assert differs, "skipping the repair changed nothing: the control is vacuous"


def test_control_without_removed_edges_lazysp_never_ends() -> None:
    """Negative control: a compiled LPA* that ignores the failed edges keeps returning a path
    through one, which LazySP never accepts (the removal above is what lets it move on)."""
    from planner.cspace.lazy import lazy_search

    for seed in (0, 3, 4):
        (cs, _), (s, g) = _obstacle_cell(seed)
        if s not in cs or g not in cs:
            continue
        lpa = compiled_lpa(cs, s, g)
        rng = random.Random(seed)
        try:
            for _ in range(25):
                res = lazy_search(cs, lpa.plan, lambda edges: None, max_rounds=4)
                inner = list(res.path[1:-1])
                lpa.block(rng.sample(inner, min(len(inner), rng.randint(1, 2))))
        except NoPathFound as exc:
            if exc.start is None:  # LazySP's rounds ran out (a search's own failure names it)
                assert cs.rejected_edges["motion"] > 0
                return
    pytest.fail("no history met a failed certificate: the control is vacuous")


def test_a_lazy_copy_learns_its_removed_edges_itself() -> None:
    """copy() of a compiled lazy search keeps its own edge costs: removing edges from one
    leaves the other's graph (and its plan) as an LPA* of its own history gives it."""
    arm = _lazy_cell("ur5_pair.toml").arms[0]
    cs, s, g = arm.cspace, arm.start_node, arm.goal_node
    got = compiled_lpa(cs, s, g)
    first = got.plan()
    twin = got.copy()
    a, b = first.path[1], first.path[2]
    cs._edges[(a, b) if a <= b else (b, a)] = False  # as a failed certificate leaves it
    cs._adj.pop(a, None)
    cs._adj.pop(b, None)
    got.remove_edges([(a, b, cs.edge_cost(a, b))])
    moved = got.plan()
    assert (a, b) not in set(zip(moved.path, moved.path[1:], strict=False))
    assert twin.plan().path == first.path  # the copy never heard of it
    full = prepare_cell(load_scenario(SCENARIOS / "small.toml")).arms[0]
    on_full = compiled_lpa(full.cspace, full.start_node, full.goal_node)
    with pytest.raises(SearchError, match="lazy"):  # a full Cspace's edges never go
        on_full.remove_edges([])
