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
