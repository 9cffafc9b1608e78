"""The compiled LPA* on lazy Cspaces evaluated node by node (planner.cspace.lazy_lpa).

The oracle is the Python LPA* (planner.search.LPAStar) on a twin of the same
lazy Cspace, given the same history (LazySP rounds and blocks; copies; failed
certificates found by other callers): every plan must give the same path,
float cost, integer cost and counters (expanded, generated) and the same
totals, fail at the same moment with the same counters, and leave its Cspace
with the same nodes evaluated (the same status of every grid node) and the
same failed certificates. Small spheres between grid nodes make optimistic
edges fail their certificates, so the rhs repair of ``remove_edges`` runs.
The whole planner, with either search, plans the test cells and Example 1 at
25 mm the same. Negative controls: a search without that repair, and one deaf
to failed certificates, are caught by the same comparison.
"""

from __future__ import annotations

import random
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

import planner  # noqa: E402
import planner.coordination.phases as phases  # noqa: E402
import planner.cspace.lazy as lazy_mod  # noqa: E402
import planner.cspace.lazy_lpa as lazy_lpa  # noqa: E402
from planner.cspace import CspaceOptions  # noqa: E402
from planner.cspace.lazy import LazyCspace, lazy_search  # noqa: E402
from planner.cspace.lazy_lpa import CompiledLazyLPAStar, compiled_lazy_lpa  # noqa: E402
from planner.cspace.search import compiled_lpa  # noqa: E402
from planner.errors import NoPathFound, SearchError  # noqa: E402
from planner.search import LPAStar  # noqa: E402
from planner.ssv import Sphere  # noqa: E402
from planner.world import Obstacles  # noqa: E402
from planner.world.grid import Grid  # noqa: E402
from robots import load_robot  # noqa: E402

SCENARIOS = Path(__file__).parent / "scenarios"


@pytest.fixture(autouse=True)
def node_by_node(monkeypatch: pytest.MonkeyPatch) -> None:
    """These small grids are evaluated node by node, as a large grid is."""
    monkeypatch.setattr(lazy_mod, "WHOLE_AT", 0)


def _twins(arm: str, seed: int, spheres: int = 8, resolution: float = 0.05):
    """Two identical node-by-node lazy Cspaces (fixed orientation: the closed form) of an arm
    among small spheres at grid cells' centres (between nodes), and the start and goal nodes."""
    if arm == "ur5":
        robot = load_robot("ur5")
        grid = Grid(lower=(0.25, -0.35, 0.2), upper=(0.65, 0.35, 0.6), resolution=resolution)
        qs = np.radians([35.0, -90, 90, -90, -90, 0])
        qg = np.radians([-35.0, -90, 90, -90, -90, 0])
    else:
        robot = load_robot("six_axis_arm_tool")
        seed_q = np.radians([0.0, 97.0, -109.0, 180.0, -102.0, 0.0])
        rot = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
        qs = robot.ik(np.array([0.8, 0.3, 1.0]), rotation=rot, seed=seed_q).q
        qg = robot.ik(np.array([0.8, -0.3, 1.0]), rotation=rot, seed=qs).q
        grid = Grid(lower=(0.6, -0.4, 0.8), upper=(1.0, 0.4, 1.2), resolution=resolution)
    rng = np.random.default_rng(seed)
    centres = grid.position(grid.unflat(np.arange(grid.size))) + grid.resolution / 2
    obs = Obstacles([Sphere(c, 0.012) for c in centres[rng.choice(len(centres), spheres,
                                                                   replace=False)]])
    opts = CspaceOptions(clearance=0.005, orientation="fixed")
    ends = [tuple(int(v) for v in grid.near(robot.ee_position(q))[0]) for q in (qs, qg)]
    twins = [LazyCspace(robot, grid, obs, qs, options=opts) for _ in range(2)]
    assert not any(cs.at_once for cs in twins)
    return twins, ends


class _Watch:
    """Counts what the compiled searches did: pauses (at the queue's top, or for a neighbour
    of it, or for room), queue compactions, and the searches made."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.top = self.other = self.room = self.compact = self.made = 0
        settle, compact, init = (CompiledLazyLPAStar._settle, CompiledLazyLPAStar._compact,
                                 CompiledLazyLPAStar.__init__)
        watch = self

        def _settle(lpa, need, s, last):
            if need == lazy_lpa._kernels().NEED_ROOM:
                watch.room += 1
            elif lpa._size[0] and s == lpa._heap[0, 3]:
                watch.top += 1
            else:
                watch.other += 1
            return settle(lpa, need, s, last)

        def _compact(lpa, slack):
            watch.compact += int(lpa._size[0]) > 4 * int(lpa._st[2]) + slack  # (it runs)
            compact(lpa, slack)

        def __init__(lpa, *args, **kwargs):
            watch.made += 1
            init(lpa, *args, **kwargs)

        monkeypatch.setattr(CompiledLazyLPAStar, "_settle", _settle)
        monkeypatch.setattr(CompiledLazyLPAStar, "_compact", _compact)
        monkeypatch.setattr(CompiledLazyLPAStar, "__init__", __init__)


def _same_cspaces(a, b) -> None:
    """The same nodes evaluated, with the same outcomes, and the same edges certified."""
    assert a.counts() == b.counts()
    assert np.array_equal(a._status, b._status)
    assert a.failed == b.failed


def _same(a, b) -> None:
    assert (a.path, a.cost, a.quantised_cost, a.expanded, a.generated, a.quantum) == (
        b.path, b.cost, b.quantised_cost, b.expanded, b.generated, b.quantum)


def _both(ref_cs, got_cs, start, goal, seed: int, episodes: int = 25, make=compiled_lpa,
          rounds: int = 100_000) -> tuple[int, bool]:
    """LazySP with the Python LPA* on one twin and the compiled one on the other, and blocks
    on each path; returns the edges whose certificate failed and whether the goal was cut
    off."""
    ref, got = LPAStar(ref_cs, start, goal), make(got_cs, start, goal)
    assert isinstance(got, CompiledLazyLPAStar) and got.quantum == ref.quantum
    _same_cspaces(ref_cs, got_cs)  # (the start's neighbours, for the quantum)
    rng = random.Random(seed)
    cut_off = False
    for _ in range(episodes):
        try:
            want = lazy_search(ref_cs, ref.plan, ref.remove_edges)
        except NoPathFound as exc:
            with pytest.raises(NoPathFound) as info:
                lazy_search(got_cs, got.plan, got.remove_edges, max_rounds=rounds)
            assert (info.value.expanded, info.value.generated) == (exc.expanded, exc.generated)
            cut_off = True
            break
        _same(want, lazy_search(got_cs, got.plan, got.remove_edges, max_rounds=rounds))
        _same_cspaces(ref_cs, got_cs)
        inner = list(want.path[1:-1])
        nodes = rng.sample(inner, min(len(inner), rng.randint(1, 2)))
        nodes += nodes[:1]  # a repeat
        ref.block(nodes)
        got.block(nodes)
        assert got.blocked == ref.blocked
        assert (got.total_expanded, got.total_generated, got.episodes) == (
            ref.total_expanded, ref.total_generated, ref.episodes)
    # new searches on the Cspaces as the histories left them (the failed edges gone)
    ref2, got2 = LPAStar(ref_cs, start, goal), make(got_cs, start, goal)
    try:
        want = lazy_search(ref_cs, ref2.plan, ref2.remove_edges)
    except NoPathFound:
        with pytest.raises(NoPathFound):
            lazy_search(got_cs, got2.plan, got2.remove_edges, max_rounds=rounds)
    else:
        _same(want, lazy_search(got_cs, got2.plan, got2.remove_edges, max_rounds=rounds))
    _same_cspaces(ref_cs, got_cs)
    return ref_cs.rejected_edges["motion"], cut_off


def test_copies_go_their_own_ways() -> None:
    """copy() after some blocks: each copy goes on as LPAStar's copy does. (Plans alone, no
    LazySP: LPAStar's copies share the Cspace, and an edge that fails in one copy's round
    leaves the other's g unrepaired. auto copies searches only on full Cspaces.)"""
    (ref_cs, got_cs), (s, g) = _plain_twins()
    ref, got = LPAStar(ref_cs, s, g), compiled_lpa(got_cs, s, g)
    assert isinstance(got, CompiledLazyLPAStar)
    rng = random.Random(7)
    pairs = [(ref, got)]
    for ep in range(12):
        if ep == 3:
            pairs.append((ref.copy(), got.copy()))
        for r, c in list(pairs):
            try:
                want = r.plan()
            except NoPathFound:
                with pytest.raises(NoPathFound):
                    c.plan()
                pairs.remove((r, c))
                continue
            _same(want, c.plan())
            inner = list(want.path[1:-1])
            nodes = rng.sample(inner, min(len(inner), rng.randint(1, 3)))
            r.block(nodes)
            c.block(nodes)
            assert (c.total_expanded, c.total_generated) == (r.total_expanded,
                                                             r.total_generated)
        _same_cspaces(ref_cs, got_cs)


@pytest.mark.parametrize("arm", ["six_axis", "ur5"])
def test_same_search_as_lpastar(arm: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Round by round through LazySP's removed edges and blocks until the goal is cut off:
    the Python LPA*'s paths, costs and counters, the same nodes evaluated and the same edges
    certified; the searches paused for nodes at the queue's top and for neighbours of it.
    (These grids have a dozen tiles; the planner's test below runs hundreds per arm.)"""
    watch = _Watch(monkeypatch)
    removed = cut_off = 0
    for seed in range(4):
        (ref_cs, got_cs), (s, g) = _twins(arm, seed)
        r, c = _both(ref_cs, got_cs, s, g, seed)
        removed += r
        cut_off += c
    assert removed > 0, "no certificate failed: remove_edges was never exercised"
    assert cut_off > 0, "no history cut the goal off: NoPathFound was never compared"
    assert watch.top > 0 and watch.other > 0, vars(watch)


def test_pauses_for_room_and_a_compacted_queue(monkeypatch: pytest.MonkeyPatch) -> None:
    """Tables of two slots (doubled time and again) and a queue compacted at every plan:
    the same searches."""
    monkeypatch.setattr(lazy_lpa, "START_SLOTS", 2)
    monkeypatch.setattr(lazy_lpa, "COMPACT_SLACK", -(1 << 40))  # (whatever the queue holds)
    watch = _Watch(monkeypatch)
    (ref_cs, got_cs), (s, g) = _twins("six_axis", 5)
    _both(ref_cs, got_cs, s, g, 5, episodes=8)
    assert watch.room > 0 and watch.compact > 0, vars(watch)


@pytest.mark.parametrize("then", ["plan", "block", "remove_edges"])
def test_failures_found_by_others_reach_the_search(then: str) -> None:
    """Edges whose certificate failed outside the search (another caller of certify) are
    gone from its graph at its next call, as from LPAStar's (which reads neighbors): its
    next plan (LPAStar's trace-back then finds its g values stale, or goes round the edge),
    its next block, or remove_edges, as LazySP tells them; the same outcome each time."""
    for seed in range(4):
        (ref_cs, got_cs), (s, g) = _twins("six_axis", seed, spheres=14)
        ref, got = LPAStar(ref_cs, s, g), compiled_lpa(got_cs, s, g)
        assert isinstance(got, CompiledLazyLPAStar)
        try:
            first = ref.plan()
        except NoPathFound:
            continue
        _same(first, got.plan())
        # every optimistic edge of the first path's nodes, certified by "someone else"
        edges = sorted({(a, b) for a in first.path for b, _ in ref_cs.neighbors(a)})
        assert edges == sorted({(a, b) for a in first.path for b, _ in got_cs.neighbors(a)})
        ok = [cs.certify(edges) for cs in (ref_cs, got_cs)][0]
        if ok.all() or not any(not k for (a, b), k in zip(edges, ok, strict=True)
                               if (a, b) in set(zip(first.path, first.path[1:]))):
            continue  # (no failed edge on the first path)
        _same_cspaces(ref_cs, got_cs)
        if then == "plan":
            outcome = []
            for lpa in (ref, got):
                try:
                    outcome.append(lpa.plan())
                except NoPathFound as exc:
                    outcome.append((NoPathFound, exc.expanded, exc.generated))
                except SearchError:
                    outcome.append((SearchError,))
            if isinstance(outcome[0], tuple):
                assert outcome[0] == outcome[1]
            else:
                _same(*outcome)
            return
        if then == "block":
            nodes = list(first.path[1:-1])[:2]
            ref.block(nodes)
            got.block(nodes)
        else:
            bad = [(a, b, ref_cs.edge_cost(a, b)) for (a, b), k in zip(edges, ok, strict=True)
                   if not k]
            ref.remove_edges(bad)
            got.remove_edges(bad)
        try:
            want = lazy_search(ref_cs, ref.plan, ref.remove_edges)
        except (NoPathFound, SearchError) as exc:
            with pytest.raises(type(exc)):
                lazy_search(got_cs, got.plan, got.remove_edges)
        else:
            _same(want, lazy_search(got_cs, got.plan, got.remove_edges))
        _same_cspaces(ref_cs, got_cs)
        return
    pytest.fail("no certificate on a first path failed: the test is vacuous")


class _NoRepair(CompiledLazyLPAStar):
    """remove_edges without the rhs repair: the edges go, the rhs they gave stays."""

    def remove_edges(self, edges) -> None:
        self._sync_failed()


class _Deaf(CompiledLazyLPAStar):
    """Never reads the failed certificates (its rows keep every optimistic edge)."""

    def _sync_failed(self) -> None:
        pass


@pytest.mark.parametrize("variant", [_NoRepair, _Deaf])
def test_control_the_comparison_sees_a_wrong_search(variant) -> None:
    """Negative controls: without the rhs repair, or deaf to the failed certificates, the
    compiled search departs from the Python one in these histories (the deaf one may not end:
    LazySP never accepts its paths)."""
    differs = False
    for seed in range(4):
        (ref_cs, got_cs), (s, g) = _twins("six_axis", seed)
        try:
            _both(ref_cs, got_cs, s, g, seed, make=variant, rounds=50)
        except (AssertionError, SearchError, NoPathFound):
            differs = True
    assert differs, "the wrong search went unnoticed: the control is vacuous"


def test_an_unevaluated_neighbourhood_is_an_error_not_a_loop(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A Cspace whose evaluation leaves a node unevaluated stops the search with an error."""
    (cs, _), (s, g) = _twins("six_axis", 0)
    lpa = compiled_lazy_lpa(cs, s, g)
    monkeypatch.setattr(cs, "evaluate_around", lambda node: None)
    with pytest.raises(SearchError, match="unevaluated"):
        lpa.plan()


def test_where_it_applies(monkeypatch: pytest.MonkeyPatch) -> None:
    """Only on a node-by-node lazy Cspace, with the compiled kernels and grid nodes at the
    ends; the NumPy kernels keep LPAStar."""
    (cs, _), (s, g) = _twins("six_axis", 0)
    assert isinstance(compiled_lpa(cs, s, g), CompiledLazyLPAStar)
    outside = (cs.grid.shape[0], 0, 0)
    assert compiled_lazy_lpa(cs, s, outside) is None
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    assert compiled_lpa(cs, s, g) is None
    monkeypatch.setattr(lazy_mod, "WHOLE_AT", 10 ** 9)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    (whole, _), _ = _plain_twins()
    assert whole.at_once and not isinstance(compiled_lpa(whole, s, g), CompiledLazyLPAStar)
    with pytest.raises(SearchError, match="block the start"):
        compiled_lazy_lpa(cs, s, g).block([s])
    tiny = CompiledLazyLPAStar(cs, s, g, quantum=1e-300)  # costs beyond 2**52 quanta
    assert not tiny.fits
    with pytest.raises(SearchError, match="2\\*\\*52"):
        tiny.plan()


def test_start_at_the_goal_and_blocks_off_the_grid() -> None:
    """A search from the goal to itself, and blocks of nodes that are not grid nodes (or
    never met): as LPAStar."""
    (ref_cs, got_cs), (s, g) = _twins("six_axis", 1)
    for a, b in ((s, s), (s, g)):
        ref, got = LPAStar(ref_cs, a, b), compiled_lpa(got_cs, a, b)
        assert isinstance(got, CompiledLazyLPAStar)
        nodes = [(-1, 0, 0), (0.5, 1, 1), (1.0, 2, 2), tuple(v - 1 for v in ref_cs.grid.shape)]
        nodes = [n for n in nodes if n != b and n != a]
        ref.block(nodes)
        got.block(nodes)
        _same(ref.plan(), got.plan())
        _same_cspaces(ref_cs, got_cs)


def _plain_twins():
    """Two lazy Cspaces of the six-axis arm without obstacles (whole under a large WHOLE_AT)."""
    robot = load_robot("six_axis_arm_tool")
    seed_q = np.radians([0.0, 97.0, -109.0, 180.0, -102.0, 0.0])
    rot = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    qs = robot.ik(np.array([0.8, 0.3, 1.0]), rotation=rot, seed=seed_q).q
    grid = Grid(lower=(0.6, -0.4, 0.8), upper=(1.0, 0.4, 1.2), resolution=0.05)
    opts = CspaceOptions(clearance=0.005, orientation="fixed")
    qg = robot.ik(np.array([0.8, -0.3, 1.0]), rotation=rot, seed=qs).q
    twins = [LazyCspace(robot, grid, Obstacles([]), qs, options=opts) for _ in range(2)]
    ends = [tuple(int(v) for v in grid.near(robot.ee_position(q))[0]) for q in (qs, qg)]
    return twins, ends


def _plans_both_ways(scn, monkeypatch: pytest.MonkeyPatch) -> list:
    """The plan of ``scn`` with the compiled search on node-by-node lazy Cspaces, and with
    the Python one: the same paths bit for bit, method, ticks, dependencies, Table II
    metrics, nodes evaluated (their statuses) and failed certificates."""

    def run():
        cell = planner.prepare_cell(scn)
        res = planner.plan(scn, "lpa", cell=cell)
        return res, [(a.cspace.counts(), a.cspace._status.tobytes(), a.cspace.failed)
                     for a in cell.arms]

    watch = _Watch(monkeypatch)
    got, got_counts = run()
    assert watch.made >= len(scn.robots)  # (each arm's phase 1 at least: compiled)
    with monkeypatch.context() as m:
        m.setattr(phases, "compiled_lpa", lambda cs, s, g: None)
        made = watch.made
        want, want_counts = run()
        assert watch.made == made  # (the Python search alone)
    assert got_counts == want_counts  # (the same grid nodes evaluated, edges failed)
    assert (got.coordination, got.makespan_ticks, got.episodes, got.status,
            len(got.dependencies)) == (want.coordination, want.makespan_ticks, want.episodes,
                                       want.status, len(want.dependencies))
    for a, b in zip(got.arms, want.arms, strict=True):
        assert np.array_equal(a.path.q, b.path.q)
        assert np.array_equal(a.uncoordinated.q, b.uncoordinated.q)
        assert a.metrics == b.metrics  # (Table II's: nodes expanded among them)
    return got_counts


@pytest.mark.parametrize("name", ["example2", "cross_wait", "table4", "deadlock_between"])
def test_cells_plan_as_with_the_python_search(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The test cells with fixed orientations, their lazy Cspaces evaluated node by node
    (``WHOLE_AT`` 0: the paper's method, schedules and prioritised planning over them, with
    their blocks and LazySP rounds): the same plans with either search."""
    path = SCENARIOS / f"{name}.toml" if name != "example2" else None
    scn = planner.load_scenario(path or name)
    scn = replace(scn, planner=replace(scn.planner, cspace="lazy", coordination="auto"))
    _plans_both_ways(scn, monkeypatch)


def test_the_planner_gives_the_python_searchs_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    """Example 1 on a 25 mm grid (113,738 grid nodes: node by node), lazy, auto: the same plan
    (paths bit for bit, method, ticks, episodes, expansions) and the same nodes evaluated
    with the compiled search as with the Python one."""
    monkeypatch.undo()  # (the real WHOLE_AT: this grid is above it)
    scn = planner.load_scenario("example1")
    scn = replace(scn, grid=replace(scn.grid, resolution=0.025),
                  planner=replace(scn.planner, cspace="lazy", coordination="auto"))
    counts = _plans_both_ways(scn, monkeypatch)
    assert all(c["evaluated"] < scn.grid.size / 2 for c, _, _ in counts)
