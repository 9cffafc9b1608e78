"""The compiled LPA* on lazy Cspaces evaluated node by node (planner.cspace.lazy_lpa).

The oracle is the Python LPA* (planner.search.LPAStar) on a twin of the same
lazy Cspace, given the same history of LazySP rounds, blocks and copies:
every plan must give the same path, float cost, integer cost and counters
(expanded, generated) and the same totals, fail at the same moment with the
same counters, and leave its Cspace with the same nodes evaluated and edges
certified (``counts()``). Small spheres between grid nodes make optimistic
edges fail their certificates, so the rhs repair of ``remove_edges`` runs.
Negative controls: a search without that repair, and one that never reads
the failures other callers found, are caught by the same comparison.
"""

from __future__ import annotations

import random
from dataclasses import replace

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


@pytest.fixture(autouse=True)
def node_by_node(monkeypatch: pytest.MonkeyPatch) -> None:
    """These small grids are evaluated node by node, as a large grid is."""
    monkeypatch.setattr(lazy_mod, "WHOLE_AT", 0)


def _twins(arm: str, seed: int, spheres: int = 8):
    """Two identical node-by-node lazy Cspaces (fixed orientation: the closed form) of an arm
    among small spheres at grid cells' centres (between nodes), and the start and goal nodes."""
    if arm == "ur5":
        robot = load_robot("ur5")
        grid = Grid(lower=(0.25, -0.35, 0.2), upper=(0.65, 0.35, 0.6), resolution=0.05)
        qs = np.radians([35.0, -90, 90, -90, -90, 0])
        qg = np.radians([-35.0, -90, 90, -90, -90, 0])
    else:
        robot = load_robot("six_axis_arm_tool")
        seed_q = np.radians([0.0, 97.0, -109.0, 180.0, -102.0, 0.0])
        rot = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
        qs = robot.ik(np.array([0.8, 0.3, 1.0]), rotation=rot, seed=seed_q).q
        qg = robot.ik(np.array([0.8, -0.3, 1.0]), rotation=rot, seed=qs).q
        grid = Grid(lower=(0.6, -0.4, 0.8), upper=(1.0, 0.4, 1.2), resolution=0.05)
    rng = np.random.default_rng(seed)
    centres = grid.position(grid.unflat(np.arange(grid.size))) + grid.resolution / 2
    obs = Obstacles([Sphere(c, 0.012) for c in centres[rng.choice(len(centres), spheres,
                                                                   replace=False)]])
    opts = CspaceOptions(clearance=0.005, orientation="fixed")
    ends = [tuple(int(v) for v in grid.near(robot.ee_position(q))[0]) for q in (qs, qg)]
    twins = [LazyCspace(robot, grid, obs, qs, options=opts) for _ in range(2)]
    assert not any(cs.at_once for cs in twins)
    return twins, ends


def _same(a, b) -> None:
    assert (a.path, a.cost, a.quantised_cost, a.expanded, a.generated, a.quantum) == (
        b.path, b.cost, b.quantised_cost, b.expanded, b.generated, b.quantum)


def _both(ref_cs, got_cs, start, goal, seed: int, episodes: int = 25, make=compiled_lpa,
          rounds: int = 100_000) -> int:
    """LazySP with the Python LPA* on one twin and the compiled one on the other, and blocks
    on each path; returns the edges whose certificate failed."""
    ref, got = LPAStar(ref_cs, start, goal), make(got_cs, start, goal)
    assert isinstance(got, CompiledLazyLPAStar) and got.quantum == ref.quantum
    assert ref_cs.counts() == got_cs.counts()  # (the start's neighbours, for the quantum)
    rng = random.Random(seed)
    for _ in range(episodes):
        try:
            want = lazy_search(ref_cs, ref.plan, ref.remove_edges)
        except NoPathFound as exc:
            with pytest.raises(NoPathFound) as info:
                lazy_search(got_cs, got.plan, got.remove_edges, max_rounds=rounds)
            assert (info.value.expanded, info.value.generated) == (exc.expanded, exc.generated)
            break
        _same(want, lazy_search(got_cs, got.plan, got.remove_edges, max_rounds=rounds))
        assert ref_cs.counts() == got_cs.counts()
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
    assert ref_cs.counts() == got_cs.counts()
    return ref_cs.rejected_edges["motion"]


def test_copies_go_their_own_ways() -> None:
    """copy() after some blocks: each copy goes on as LPAStar's copy does. (Plans alone, no
    LazySP: LPAStar's copies share the Cspace, and an edge that fails in one copy's round
    leaves the other's g unrepaired. auto copies searches only on full Cspaces.)"""
    (ref_cs, got_cs), (s, g) = _plain_twins()
    ref, got = LPAStar(ref_cs, s, g), compiled_lpa(got_cs, s, g)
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
        assert ref_cs.counts() == got_cs.counts()


@pytest.mark.parametrize("arm", ["six_axis", "ur5"])
def test_same_search_as_lpastar(arm: str) -> None:
    """Round by round through LazySP's removed edges, blocks and copies: the Python LPA*'s
    paths, costs, counters, and the same nodes evaluated and edges certified."""
    removed = 0
    for seed in range(4):
        (ref_cs, got_cs), (s, g) = _twins(arm, seed)
        removed += _both(ref_cs, got_cs, s, g, seed)
    assert removed > 0, "no certificate failed: remove_edges was never exercised"


def test_pauses_for_room_and_a_compacted_queue(monkeypatch: pytest.MonkeyPatch) -> None:
    """Tables of two slots (doubled time and again) and a queue compacted at every plan:
    the same searches."""
    monkeypatch.setattr(lazy_lpa, "START_SLOTS", 2)
    monkeypatch.setattr(lazy_lpa, "COMPACT_SLACK", 0)
    (ref_cs, got_cs), (s, g) = _twins("six_axis", 5)
    _both(ref_cs, got_cs, s, g, 5, episodes=8)


def test_failures_found_by_others_reach_the_search() -> None:
    """Edges whose certificate failed outside the search (another caller of certify) are
    gone from its graph at its next call, as from LPAStar's (which reads neighbors); told of
    them, both repair the same way."""
    for seed in range(4):
        (ref_cs, got_cs), (s, g) = _twins("ur5", seed, spheres=14)
        ref, got = LPAStar(ref_cs, s, g), compiled_lpa(got_cs, s, g)
        first = ref.plan()
        _same(first, got.plan())
        # every optimistic edge of the first path's nodes, certified by "someone else"
        edges = sorted({(a, b) for a in first.path for b, _ in ref_cs.neighbors(a)})
        ok = [cs.certify(edges) for cs in (ref_cs, got_cs)][0]
        if ok.all():
            continue
        bad = [(a, b, ref_cs.edge_cost(a, b)) for (a, b), k in zip(edges, ok, strict=True)
               if not k]
        ref.remove_edges(bad)  # (as LazySP tells them)
        got.remove_edges(bad)
        _same(lazy_search(ref_cs, ref.plan, ref.remove_edges),
              lazy_search(got_cs, got.plan, got.remove_edges))
        assert ref_cs.counts() == got_cs.counts()
        return
    pytest.fail("no certificate failed: the test is vacuous")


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


def test_the_planner_gives_the_python_searchs_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    """Example 1 on a 25 mm grid (113,738 grid nodes: node by node), lazy, auto: the same plan
    (paths bit for bit, method, ticks, episodes, expansions) and the same nodes evaluated
    with the compiled search as with the Python one."""
    monkeypatch.undo()  # (the real WHOLE_AT: this grid is above it)
    scn = planner.load_scenario("example1")
    scn = replace(scn, grid=replace(scn.grid, resolution=0.025),
                  planner=replace(scn.planner, cspace="lazy", coordination="auto"))

    def run():
        cell = planner.prepare_cell(scn)
        res = planner.plan(scn, "lpa", cell=cell)
        return res, [a.cspace.counts() for a in cell.arms]

    got, got_counts = run()
    monkeypatch.setattr(phases, "compiled_lpa", lambda cs, s, g: None)
    want, want_counts = run()
    assert got_counts == want_counts
    assert (got.coordination, got.makespan_ticks, got.episodes, got.status) == (
        want.coordination, want.makespan_ticks, want.episodes, want.status)
    for a, b in zip(got.arms, want.arms, strict=True):
        assert np.array_equal(a.path.q, b.path.q)
        assert np.array_equal(a.uncoordinated.q, b.uncoordinated.q)
        assert a.metrics == b.metrics  # (Table II's: nodes expanded among them)
