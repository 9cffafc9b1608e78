"""Issue 13: the coordination methods (paper, schedule, auto) as planner.plan runs them.

Oracles: the dense coal replay of tests/test_coordination.py (independent of the
planner's certificates), the result file's own dependencies checked against its
own per-tick rows (a dependency "B leaves j only once A has reached i" holds at
every tick where B leaves j), and the paper's method as it ran before (the
examples' Table II figures are unchanged under coordination = "paper").
"""

from __future__ import annotations

import itertools
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from test_coordination import replay

from planner.coordination import plan, prepare_cell
from planner.world.scenario import load_scenario

SCENARIOS = Path(__file__).parent / "scenarios"


def run(name: str, method: str, cells: dict = {}):  # noqa: B006 - a per-module memo
    path = SCENARIOS / f"{name}.toml" if not name.startswith("example") else name
    if name not in cells:
        scn = load_scenario(path)
        cells[name] = (scn, prepare_cell(scn))
    scn, cell = cells[name]
    return scn, cell, plan(scn, "lpa", cell=cell, coordination=method)


def toml_of(name: str) -> dict:
    return tomllib.loads((SCENARIOS / f"{name}.toml").read_text())


def _logging_search(searched: list):
    """``space_time_search`` that appends each search's path, arrival and states expanded
    (or its failure's message) to ``searched``."""
    import planner.coordination.prioritised as pr

    search = pr.space_time_search

    def logged(*args, **kwargs):
        try:
            st = search(*args, **kwargs)
        except pr.NoSpaceTimePath as exc:
            searched.append(str(exc))
            raise
        searched.append((st.nodes, st.arrival, st.expanded))
        return st

    return logged


def dependencies_hold(doc: dict) -> bool:
    """Every dependency holds at every tick of the file's own nominal schedule."""
    rows = {r["name"]: r["path"]["tick_waypoint"] for r in doc["robots"]}
    ticks = max(len(v) for v in rows.values())
    at = {n: (lambda t, v=v: v[min(t, len(v) - 1)]) for n, v in rows.items()}
    for d in doc["dependencies"]:
        b, j, a, i = d["robot"], d["depart"], d["after"]["robot"], d["after"]["reached"]
        for t in range(ticks - 1):
            if at[b](t) == j and at[b](t + 1) == j + 1 and at[a](t) < i:
                return False
    return True


def check_rows(doc: dict) -> None:
    for r in doc["robots"]:
        p = r["path"]
        tw = p["tick_waypoint"]
        assert len(tw) == len(p["q"]) == len(p["nodes"]) and tw[0] == 0
        assert all(b - a in (0, 1) for a, b in zip(tw, tw[1:], strict=False))
        assert tw[-1] == len(p["waypoints"]) - 1
        np.testing.assert_array_equal(np.array(p["q"]), np.array(p["waypoints"])[tw])
        assert r["metrics"]["ticks_waited"] == sum(
            1 for a, b in zip(tw, tw[1:], strict=False) if a == b)


def test_schedule_makes_an_arm_wait_and_stays_clear() -> None:
    scn, cell, res = run("cross_wait", "schedule")
    assert res.ok and res.coordination == "schedule" and res.delay_robust
    doc = json.loads(json.dumps(res.to_json()))
    check_rows(doc)
    assert sum(r["metrics"]["ticks_waited"] for r in doc["robots"]) > 0  # somebody waits
    assert doc["dependencies"] and doc["nominal_satisfies_dependencies"]
    assert dependencies_hold(doc)
    rep = replay(cell.robots, [a.path.q for a in res.arms], toml_of("cross_wait"),
                 scn.planner.clearance)
    assert not rep["arm_arm_bad"] and not rep["arm_obstacle_bad"]
    # the negative control: the same paths without waiting collide
    lock = replay(cell.robots, [a.path.waypoints for a in res.arms], toml_of("cross_wait"),
                  scn.planner.clearance)
    assert lock["arm_arm_bad"]


def test_auto_schedules_where_the_paper_fails() -> None:
    _, _, paper = run("cross_wait", "paper")
    assert not paper.ok and paper.failure.reason == "max_episodes"
    _, _, auto = run("cross_wait", "auto")
    assert auto.ok and auto.coordination == "schedule"


def test_schedule_replans_where_the_paths_block_each_other() -> None:
    """deadlock_between: the phase-1 paths admit no schedule; a replanned one does."""
    scn, cell, res = run("deadlock_between", "schedule")
    assert res.ok and res.coordination == "schedule" and res.episodes >= 1
    assert any(a.metrics["removed_nodes"] > 0 for a in res.arms)
    rep = replay(cell.robots, [a.path.q for a in res.arms], toml_of("deadlock_between"),
                 scn.planner.clearance)
    assert not rep["arm_arm_bad"]


def test_schedule_reports_what_cannot_be_scheduled() -> None:
    _, _, res = run("deadlock", "schedule")
    assert not res.ok and res.failure.reason == "no_schedule"
    assert "start or goal" in res.failure.message
    assert set(res.failure.robots) == {"R1", "R2"}


@pytest.mark.parametrize("name", ["example1", "example2"])
def test_the_papers_results_get_dependencies_and_keep_table_ii(name: str) -> None:
    scn, cell, res = run(name, "paper")
    assert res.ok and res.coordination == "paper"
    assert scn.planner.coordination == "paper"  # written out in the shipped examples
    doc = json.loads(json.dumps(res.to_json()))
    check_rows(doc)
    assert all(r["metrics"]["ticks_waited"] == 0 for r in doc["robots"])  # lockstep: no waits
    assert doc["makespan_ticks"] == max(len(r["path"]["q"]) for r in doc["robots"]) - 1
    assert doc["dependencies"] and doc["delay_robust"]
    assert dependencies_hold(doc) == doc["nominal_satisfies_dependencies"]
    expected = {"example1": [5, 5], "example2": [10, 1, 6]}[name]
    assert [a.metrics["replanning_episodes"] for a in res.arms] == expected


def test_unknown_coordination_is_refused() -> None:
    from planner.errors import PlannerError

    scn = load_scenario(SCENARIOS / "small.toml")
    with pytest.raises(PlannerError, match="coordination"):
        plan(scn, "lpa", coordination="lockstep")


def test_scenario_field_is_validated(tmp_path: Path) -> None:
    from planner.errors import ScenarioError

    text = (SCENARIOS / "small.toml").read_text().replace(
        'coordination = "paper"', 'coordination = "lockstep"')
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError, match=r"planner\.coordination.*'paper', 'schedule'"):
        load_scenario(f)


def test_cli_flag_overrides_the_scenario(tmp_path: Path, capsys) -> None:
    from planner.cli import main

    out = tmp_path / "out"
    rc = main(["run", str(SCENARIOS / "cross_wait.toml"), "--coordination", "schedule",
               "--out", str(out), "--no-figures", "--no-cache", "--quiet"])
    assert rc == 0
    doc = json.loads((out / "result-lpa.json").read_text())
    assert doc["coordination"] == "schedule"
    assert "No. of ticks waited" in capsys.readouterr().out


# -- prioritised planning in space-time ---------------------------------------------------------
def test_prioritised_makes_an_arm_wait_and_stays_clear() -> None:
    scn, cell, res = run("cross_wait", "prioritised")
    assert res.ok and res.coordination == "prioritised" and res.delay_robust
    doc = json.loads(json.dumps(res.to_json()))
    check_rows(doc)
    assert doc["coordination"] == "prioritised"
    assert sum(r["metrics"]["ticks_waited"] for r in doc["robots"]) > 0
    assert doc["nominal_satisfies_dependencies"] and dependencies_hold(doc)
    rep = replay(cell.robots, [a.path.q for a in res.arms], toml_of("cross_wait"),
                 scn.planner.clearance)
    assert not rep["arm_arm_bad"] and not rep["arm_obstacle_bad"]


def test_auto_ends_with_prioritised_where_scheduling_is_not_robust() -> None:
    """ur5_panda: the paper's method fails, the schedule of the paths is safe only on its
    nominal timing; auto goes on to prioritised planning, which is delay-robust."""
    from dataclasses import replace

    from planner.world.scenario import AUTO_PAPER_EPISODES

    scn, cell, _ = run("ur5_panda", "schedule")
    capped = replace(scn, planner=replace(scn.planner, max_episodes=AUTO_PAPER_EPISODES))
    paper = plan(capped, "lpa", cell=cell, coordination="paper")
    assert not paper.ok and paper.failure.reason == "max_episodes"
    _, _, sched = run("ur5_panda", "schedule")
    assert sched.ok and not sched.delay_robust and not sched.dependencies
    scn, cell, auto = run("ur5_panda", "auto")
    assert auto.ok and auto.coordination == "prioritised" and auto.delay_robust
    rep = replay(cell.robots, [a.path.q for a in auto.arms], toml_of("ur5_panda"),
                 scn.planner.clearance)
    assert not rep["arm_arm_bad"]


def test_prioritised_reservations_make_the_priority_order_valid() -> None:
    """The reason every prioritised plan has dependencies: for arms i before j in the order,
    i's whole path is clear of j at its start and j's whole path of i at its goal (checked
    with the schedule's certified pair tables, another code path than the search's)."""
    from planner.coordination.prioritised import priority_order
    from planner.coordination.schedule import pair_tables

    _, cell, res = run("ur5_panda", "prioritised")
    assert res.ok
    alone = [a.uncoordinated for a in res.arms]
    order = priority_order(cell, alone)
    paths = [a.path.waypoints for a in res.arms]
    for pi, pj in ((order[k], order[m]) for k in range(len(order))
                   for m in range(k + 1, len(order))):
        start_j = paths[pj][:1]
        goal_i = paths[pi][-1:]
        t = pair_tables(cell.bodies[pi], paths[pi], cell.bodies[pj], start_j, 0.005)
        assert t.rest.all() and t.move_a.all()  # i moves, j rests at its start
        t = pair_tables(cell.bodies[pi], goal_i, cell.bodies[pj], paths[pj], 0.005)
        assert t.rest.all() and t.move_b.all()  # j moves, i rests at its goal


def test_space_time_search_is_clear_of_the_timed_arm() -> None:
    """The search's own output: each tick's motion against the earlier arm's motion in the
    same tick, replayed densely with coal; and an arm alone arrives in the fewest ticks
    (the grid's Chebyshev distance, one neighbour per tick)."""
    from test_schedule import min_arm_distance

    from planner.coordination.prioritised import _Mover, space_time_search

    scn, cell, _ = run("cross_wait", "prioritised")
    c = scn.planner.clearance
    first = space_time_search(cell, 0, [], [], c)
    g, s = cell.arms[0].goal_node, cell.arms[0].start_node
    assert first.arrival == max(abs(a - b) for a, b in zip(g, s, strict=True))
    q0 = np.array([cell.arms[0].cspace.config(n) for n in first.nodes])
    second = space_time_search(cell, 1, [_Mover(cell.bodies[0], q0)], [], c)
    q1 = np.array([cell.arms[1].cspace.config(n) for n in second.nodes])

    def padded(rows):
        ticks = max(len(r) for r in rows)
        return [np.vstack([r, np.repeat(r[-1:], ticks - len(r), axis=0)]) for r in rows]

    d, _ = min_arm_distance(cell.robots, padded([q0, q1]))
    assert d >= c - 1e-6
    # negative control: R2's own shortest path, on the same clock, meets R1 (so the search
    # had to wait or go round)
    alone = space_time_search(cell, 1, [], [], c)
    qa = np.array([cell.arms[1].cspace.config(n) for n in alone.nodes])
    assert min_arm_distance(cell.robots, padded([q0, qa]))[0] < c
    assert alone.nodes != second.nodes


def test_motions_free_agrees_with_the_pair_tables_and_dense_sampling() -> None:
    from planner.coordination.prioritised import motions_free
    from planner.coordination.schedule import PairGeometry
    from planner.world import bodies_distances

    _, cell, res = run("cross_wait", "paper")
    qa, qb = (a.uncoordinated.q for a in res.arms)
    geo = PairGeometry(cell.bodies[0], qa, cell.bodies[1], qb, 0.005)
    i, j = np.meshgrid(np.arange(len(qa) - 1), np.arange(len(qb) - 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    got = motions_free(cell.bodies[0], qa[i], qa[i + 1], cell.bodies[1], qb[j], qb[j + 1], 0.005)
    np.testing.assert_array_equal(got, geo.move_both(i, j))
    rest = motions_free(cell.bodies[0], qa[i], qa[i + 1], cell.bodies[1], qb[j], qb[j], 0.005)
    np.testing.assert_array_equal(rest, geo.move_a(i, j))
    s = np.linspace(0, 1, 65)[:, None]
    sampled_bad = 0
    for k, free in enumerate(got):
        a = qa[i[k]] + s * (qa[i[k] + 1] - qa[i[k]])
        b = qb[j[k]] + s * (qb[j[k] + 1] - qb[j[k]])
        d = bodies_distances(cell.bodies[0], a, cell.bodies[1], b).min()
        if free:
            assert d >= 0.005
        sampled_bad += d < 0.005
    assert sampled_bad > 0  # some motions do collide: the check is not vacuous
    assert got.any()


def test_prioritised_reports_when_no_order_works(tmp_path: Path) -> None:
    """deadlock.toml: R1's goal overlaps R2's start and the reverse holds for R2, so with
    the reservations neither order has a path."""
    _, _, res = run("deadlock", "prioritised")
    assert not res.ok and res.failure.reason == "no_prioritised_plan"
    assert "2 priority orders" in res.failure.message
    assert res.coordination == "prioritised"


def test_cli_accepts_prioritised(tmp_path: Path) -> None:
    from planner.cli import main

    out = tmp_path / "out"
    rc = main(["run", str(SCENARIOS / "cross_wait.toml"), "--coordination", "prioritised",
               "--out", str(out), "--no-figures", "--no-cache", "--quiet"])
    assert rc == 0
    assert json.loads((out / "result-lpa.json").read_text())["coordination"] == "prioritised"


@pytest.mark.parametrize("algorithm", ["lpa", "astar"])
def test_auto_starts_each_method_from_a_copy_of_phase_1(monkeypatch: pytest.MonkeyPatch,
                                                        algorithm: str) -> None:
    """auto runs phase 1 once; each later method starts from a copy of its searches.

    ur5_panda goes through all three methods. The oracle is the same plan with
    every copy replaced by a new search from scratch (what auto did before): the
    same method, paths, episodes and Table II counters.
    """
    from planner.coordination import phases

    scn = load_scenario(SCENARIOS / "ur5_panda.toml")
    cell = prepare_cell(scn)
    calls = []
    real_phase1 = phases._phase1
    monkeypatch.setattr(phases, "_phase1", lambda *a: calls.append(1) or real_phase1(*a))
    got = plan(scn, algorithm, cell=cell, coordination="auto")
    assert len(calls) == 1 and got.coordination == "prioritised"

    def searched_again(self):
        rp = phases._Replanner(self.cs, self.start, self.goal, self.algorithm)
        res = rp.search()
        rp.phase1_expanded, rp.expanded_total = res.expanded, 0
        return rp

    monkeypatch.setattr(phases._Replanner, "clone", searched_again)
    want = plan(scn, algorithm, cell=prepare_cell(scn), coordination="auto")
    assert (got.coordination, got.episodes, got.makespan_ticks, got.dependencies) == (
        want.coordination, want.episodes, want.makespan_ticks, want.dependencies)
    for a, b in zip(got.arms, want.arms, strict=True):
        assert np.array_equal(a.path.q, b.path.q) and a.metrics == b.metrics
    # negative control: a "copy" that is the searches themselves (the paper's removed
    # nodes kept) does not give the same plan
    monkeypatch.setattr(phases._Replanner, "clone", lambda self: self)
    shared = plan(scn, algorithm, cell=prepare_cell(scn), coordination="auto")
    assert [a.metrics for a in shared.arms] != [a.metrics for a in want.arms]


@pytest.mark.parametrize("fused", [False, True])
def test_the_space_time_checks_kept_parts_decide_as_motions_free(
        monkeypatch: pytest.MonkeyPatch, fused: bool) -> None:
    """``_PairChecks.free_rows`` decides every motion as :func:`motions_free` does from
    scratch, over batches that mix origins, targets and poses row by row (at rest and
    moving) and revisit nodes and poses: with its parts kept per edge, node and pose (rates,
    axis distances, placements, margins; the path where the compiled terms are not
    available), where a kept margin of the wrong pose changes a decision; and with every
    row's terms from the compiled loop (``pair_motion_terms``), which keeps nothing."""
    import planner.coordination.prioritised as pr
    from planner.coordination.prioritised import _PairChecks, motions_free

    terms_calls = []
    real_terms = pr.pair_motion_terms

    def terms(*args):
        terms_calls.append(1)
        return real_terms(*args) if fused else None

    monkeypatch.setattr(pr, "pair_motion_terms", terms)
    scn = load_scenario(Path(__file__).parent / "scenarios" / "ur5_panda.toml")
    cell = prepare_cell(scn)
    arm, other = cell.arms
    cs = arm.cspace
    clearance, depth = scn.planner.clearance, scn.planner.max_depth
    checks = _PairChecks(cs, arm.bodies, clearance, depth)
    rng = np.random.default_rng(5)
    nodes = [arm.start_node, arm.goal_node]
    poses = [other.start_q, other.goal_q,
             0.5 * (other.start_q + other.goal_q), 0.8 * other.start_q + 0.2 * other.goal_q]

    def want(moves, k0, k1):
        a0 = np.array([cs.config(n) for n, _ in moves])
        a1 = np.array([cs.config(m) for _, m in moves])
        b0 = np.array([poses[k] for k in k0])
        b1 = np.array([poses[k] for k in k1])
        return motions_free(arm.bodies, a0, a1, other.bodies, b0, b1, clearance,
                            max_depth=depth)

    decided = []
    for _ in range(40):
        moves = []
        for n in (nodes[i] for i in rng.integers(len(nodes), size=3)):
            targets = [n] + [m for m, _ in cs.neighbors(n)]
            moves += [(n, m) for m in targets]
            nodes.extend(targets[1:3])
        k0 = rng.integers(len(poses), size=len(moves)).tolist()
        k1 = [k if rng.random() < 0.5 else int(rng.integers(len(poses))) for k in k0]
        got = checks.free_rows(moves, other.bodies, k0, np.array([poses[k] for k in k0]), k1,
                               np.array([poses[k] for k in k1]))
        ref = want(moves, k0, k1)
        assert np.array_equal(got, ref)
        decided.append(ref)
    both = np.concatenate(decided)
    assert both.any() and not both.all()  # the batches decide both ways
    assert terms_calls  # (both paths ask for the compiled terms first)
    # control: margins kept under another pose's key change some decision (the
    # comparison above would catch a table keyed by less than the pose); the compiled
    # terms keep no margins, so they decide each row from its own poses
    differ = 0
    for n in nodes[:20]:
        moves = [(n, n)] + [(n, m) for m, _ in cs.neighbors(n)]
        e = len(moves)
        right = [want(moves, [k] * e, [k] * e) for k in range(len(poses))]
        for i, k in itertools.permutations(range(len(poses)), 2):
            wrong = _PairChecks(cs, arm.bodies, clearance, depth)
            q_i, q_k = np.repeat(poses[i][None], e, 0), np.repeat(poses[k][None], e, 0)
            wrong.free_rows(moves, other.bodies, [i] * e, q_i, [i] * e, q_i)
            got = wrong.free_rows(moves, other.bodies, [i] * e, q_k, [i] * e, q_k)
            differ += not np.array_equal(got, right[k])
    assert (differ > 0) == (not fused)


@pytest.mark.parametrize(("name", "method"), [("ur5_panda", "auto"), ("cross_wait", "prioritised"),
                                              ("table4", "prioritised")])
def test_the_compiled_pair_terms_plan_the_same(monkeypatch: pytest.MonkeyPatch, name: str,
                                               method: str) -> None:
    """The space-time searches and the prioritised method give the same paths, arrivals,
    states expanded, dependencies and log with the motions' margins and rates from the
    compiled loop (``pair_motion_terms``) as with them computed part by part and kept.
    Control: the compiled terms are asked for, and answer, in the first run only."""
    import planner.coordination.prioritised as pr

    monkeypatch.setattr(pr, "COMPILED", False)  # (the Python search's batches)
    scn = load_scenario(SCENARIOS / f"{name}.toml")
    searched: list = []
    search = pr.space_time_search

    def logged(*args, **kwargs):
        st = search(*args, **kwargs)
        searched.append((st.nodes, st.arrival, st.expanded))
        return st

    monkeypatch.setattr(pr, "space_time_search", logged)
    answered = [0]
    real_terms = pr.pair_motion_terms
    runs = []
    for fused in (True, False):
        def terms(*args, fused=fused):
            got = real_terms(*args) if fused else None
            answered[0] += got is not None
            return got

        monkeypatch.setattr(pr, "pair_motion_terms", terms)
        searched.clear()
        answered[0] = 0
        lines: list[str] = []
        res = plan(scn, "lpa", cell=prepare_cell(scn), coordination=method, log=lines.append)
        runs.append((res, list(searched), lines, answered[0]))
    (new, s_new, l_new, n_new), (old, s_old, l_old, n_old) = runs
    assert n_new > 0 and n_old == 0
    assert new.coordination == old.coordination == "prioritised" and new.ok
    assert s_new == s_old and len(s_new) >= 2 and l_new == l_old
    assert new.dependencies == old.dependencies and new.makespan_ticks == old.makespan_ticks
    for a, b in zip(new.arms, old.arms, strict=True):
        assert np.array_equal(a.path.q, b.path.q) and a.metrics == b.metrics


@pytest.mark.parametrize(("name", "cspace"), [("ur5_panda", "full"), ("cross_wait", "lazy"),
                                              ("table4", "lazy"), ("deadlock_between", "full"),
                                              ("cross_wait", "lazy, node by node")])
def test_the_space_time_search_certifying_on_pop_plans_the_same(
        monkeypatch: pytest.MonkeyPatch, name: str, cspace: str) -> None:
    """Certifying a move's clearance of the other arms when its state comes off the open list
    (``CERTIFY_ON_POP``, in batches of any size) gives every search the path, arrival and
    states expanded of certifying it when generated, for two plans on one cell; a lazy
    Cspace ends with the same nodes evaluated and a share of the same edges certified,
    fewer. Control: the two modes certify different numbers of motions (the comparison is
    not of one mode with itself)."""
    import dataclasses

    import planner.coordination.prioritised as pr
    from planner.ssv.compiled import ChainCapsules

    monkeypatch.setattr(pr, "COMPILED", False)  # (the Python search's batches)
    node_by_node = cspace == "lazy, node by node"
    if node_by_node:  # (the grid is small: its nodes would all come at once)
        import planner.cspace.lazy as lazy_mod

        monkeypatch.setattr(lazy_mod, "WHOLE_AT", 0)
        cspace = "lazy"
    scn = load_scenario(SCENARIOS / f"{name}.toml")
    scn = dataclasses.replace(scn, planner=dataclasses.replace(scn.planner, cspace=cspace))
    searched: list = []
    logged = _logging_search(searched)

    motions = [0, 0]  # motions certified, calls
    certify_pair = ChainCapsules.certify_pair

    def counted(self, other, a0, *args, **kwargs):
        motions[0] += len(np.atleast_2d(a0))
        motions[1] += 1
        return certify_pair(self, other, a0, *args, **kwargs)

    monkeypatch.setattr(pr, "space_time_search", logged)
    monkeypatch.setattr(ChainCapsules, "certify_pair", counted)

    def two_plans(on_pop: bool, batch: int):
        monkeypatch.setattr(pr, "CERTIFY_ON_POP", on_pop)
        monkeypatch.setattr(pr, "POP_BATCH", batch)
        searched.clear()
        motions[:] = [0, 0]
        cell = prepare_cell(scn)
        # (two plans on one cell, the second by A*: what the first left in a lazy Cspace
        # is the second's start)
        runs = [plan(scn, algorithm, cell=cell, coordination="prioritised")
                for algorithm in ("lpa", "astar")]
        snaps = [a.cspace.snapshot() for a in cell.arms if getattr(a.cspace, "lazy", False)]
        assert not node_by_node or not any(a.cspace.at_once for a in cell.arms)
        return runs, snaps, list(searched), tuple(motions)

    old, snaps_old, searched_old, motions_old = two_plans(False, 8)
    certified_fewer = False
    calls = {}
    for batch in (1, 8, 32):
        new, snaps_new, searched_new, motions_new = two_plans(True, batch)
        assert searched_new == searched_old and len(searched_old) >= 2
        assert motions_new[0] != motions_old[0]
        calls[batch] = motions_new[1]
        for r_new, r_old in zip(new, old, strict=True):
            assert r_new.status == r_old.status and r_new.makespan_ticks == r_old.makespan_ticks
            assert r_new.dependencies == r_old.dependencies
            for a, b in zip(r_new.arms, r_old.arms, strict=True):
                assert np.array_equal(a.path.q, b.path.q) and a.metrics == b.metrics
        assert len(snaps_new) == (len(scn.robots) if cspace == "lazy" else 0)
        for s_new, s_old in zip(snaps_new, snaps_old, strict=True):
            # the same nodes evaluated; of the edges, a share of those certified when generated
            # (the moves whose states came off the open list, and the next in line), with the
            # same certificates
            assert s_new.keys() == s_old.keys()
            assert all(np.array_equal(s_new[k], s_old[k]) for k in s_new if "edge" not in k)
            old_edges = dict(zip(zip(s_old["edge_a"].tolist(), s_old["edge_b"].tolist()),
                                 s_old["edge_free"].tolist()))
            new_edges = dict(zip(zip(s_new["edge_a"].tolist(), s_new["edge_b"].tolist()),
                                 s_new["edge_free"].tolist()))
            assert new_edges.items() <= old_edges.items()
            certified_fewer |= len(new_edges) < len(old_edges)
    assert certified_fewer == (cspace == "lazy")
    assert calls[1] > calls[8]  # the batches are taken (fewer, larger calls)


@pytest.mark.parametrize("compiled", [False, True])
def test_the_space_time_search_on_pop_spends_its_budget_as_when_generated(
        monkeypatch: pytest.MonkeyPatch, compiled: bool) -> None:
    """A search cut short by its budget of expanded states fails after the same states
    whichever way its moves are certified, in Python or in the compiled loop (the second
    arm of ur5_panda against the first's timed path, budgets below and at its need)."""
    import planner.coordination.prioritised as pr

    monkeypatch.setattr(pr, "COMPILED", compiled)

    scn = load_scenario(SCENARIOS / "ur5_panda.toml")
    cell = prepare_cell(scn)
    c, depth = scn.planner.clearance, scn.planner.max_depth
    first = pr.space_time_search(cell, 0, [], [((1, "start"), cell.bodies[1],
                                                cell.arms[1].start_q)], c, max_depth=depth)
    mover = pr._Mover(cell.bodies[0], np.array([cell.arms[0].cspace.config(n)
                                                for n in first.nodes]))
    rest = [((0, "goal"), cell.bodies[0], cell.arms[0].goal_q)]

    def outcome(on_pop: bool, budget: int):
        monkeypatch.setattr(pr, "CERTIFY_ON_POP", on_pop)
        try:
            st = pr.space_time_search(cell, 1, [mover], rest, c, max_depth=depth,
                                      max_expansions=budget)
        except pr.NoSpaceTimePath as exc:
            return str(exc)
        return st.nodes, st.arrival, st.expanded

    full = outcome(False, pr.MAX_EXPANSIONS)
    need = full[2]
    for budget in (3, need // 2, need - 1, need):
        want = outcome(False, budget)
        assert outcome(True, budget) == want
        assert isinstance(want, str) == (budget < need - 1)


@pytest.mark.parametrize("name", ["ur5_panda", "cross_wait", "table4", "deadlock_between",
                                  "ur5_pair", "example2"])
def test_the_compiled_space_time_search_plans_as_the_python_one(
        monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """The compiled space-time search (:mod:`planner.coordination.space_time_kernels`)
    gives every search of the prioritised method the path, arrival and states expanded
    (or the failure) of the Python search, and so the same plan, log and dependencies,
    for two plans on one cell (the second reuses the tables the first left in ``memo``).
    Control: the compiled loop runs where it is on, and the Python search's certificates
    (``_PairChecks.free_rows``) only where it is off."""
    import planner.coordination.prioritised as pr
    import planner.coordination.space_time_kernels as stk

    path = SCENARIOS / f"{name}.toml" if not name.startswith("example") else name
    scn = load_scenario(path)
    searched: list = []
    logged = _logging_search(searched)

    ran = {"compiled": 0, "python": 0}
    real_search, real_rows = stk.search, pr._PairChecks.free_rows

    def counted_search(*args):
        ran["compiled"] += 1
        return real_search(*args)

    def counted_rows(self, *args):
        ran["python"] += 1
        return real_rows(self, *args)

    monkeypatch.setattr(pr, "space_time_search", logged)
    monkeypatch.setattr(stk, "search", counted_search)
    monkeypatch.setattr(pr._PairChecks, "free_rows", counted_rows)
    runs = []
    for compiled in (True, False):
        monkeypatch.setattr(pr, "COMPILED", compiled)
        searched.clear()
        ran.update(compiled=0, python=0)
        cell = prepare_cell(scn)
        lines: list[str] = []
        results = [plan(scn, algorithm, cell=cell, coordination="prioritised", log=lines.append)
                   for algorithm in ("lpa", "astar")]
        runs.append((results, list(searched), lines, dict(ran)))
    (new, s_new, l_new, ran_new), (old, s_old, l_old, ran_old) = runs
    assert ran_new["compiled"] > 0 and ran_new["python"] == 0
    assert ran_old["compiled"] == 0 and ran_old["python"] > 0
    assert s_new == s_old and len(s_new) >= 4 and l_new == l_old
    for a, b in zip(new, old, strict=True):
        assert a.status == b.status and a.failure == b.failure
        assert a.dependencies == b.dependencies and a.makespan_ticks == b.makespan_ticks
        for x, y in zip(a.arms, b.arms, strict=True):
            assert np.array_equal(x.path.q, y.path.q) and x.metrics == y.metrics


def test_the_compiled_space_time_search_reports_a_start_in_collision(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """An arm whose start meets a reserved pose fails as the Python search fails (the same
    message); a pose clear of it does not (control)."""
    import planner.coordination.prioritised as pr

    scn = load_scenario(SCENARIOS / "cross_wait.toml")
    cell = prepare_cell(scn)
    c = scn.planner.clearance
    a = cell.arms[0]
    # a pose of arm 1 (one of its Cspace's) that meets arm 0 resting at its start
    qb = np.asarray(cell.arms[1].cspace.q)
    qa = np.repeat(a.start_q[None], len(qb), axis=0)
    meets = ~pr.motions_free(a.bodies, qa, qa, cell.bodies[1], qb, qb, c)
    assert meets.any() and not meets.all()
    blocking = qb[np.flatnonzero(meets)[0]]
    outcomes = []
    for compiled in (True, False):
        monkeypatch.setattr(pr, "COMPILED", compiled)
        got = []
        for q in (cell.arms[1].start_q, blocking):
            try:
                st = pr.space_time_search(cell, 0, [], [((1, "pose"), cell.bodies[1], q)], c)
                got.append((st.nodes, st.arrival, st.expanded))
            except pr.NoSpaceTimePath as exc:
                got.append(str(exc))
        outcomes.append(got)
    assert outcomes[0] == outcomes[1]
    assert not isinstance(outcomes[0][0], str)  # the control: arm 1 at its start is clear
    assert "collides at its start" in outcomes[0][1]


@pytest.mark.parametrize(("name", "cspace"), [("ur5_panda", "full"), ("cross_wait", "lazy"),
                                              ("table4", "lazy")])
def test_the_space_time_search_certifying_improving_moves_only_plans_the_same(
        monkeypatch: pytest.MonkeyPatch, name: str, cspace: str) -> None:
    """Certifying only the moves that would improve a state (``IMPROVING_ONLY``) gives the
    paths and metrics of certifying every move, for two plans on one cell; a lazy Cspace
    ends with the same edges certified (what a later search on the cell sees)."""
    import dataclasses

    import planner.coordination.prioritised as pr

    scn = load_scenario(SCENARIOS / f"{name}.toml")
    scn = dataclasses.replace(scn, planner=dataclasses.replace(scn.planner, cspace=cspace))

    def two_plans(improving: bool):
        monkeypatch.setattr(pr, "CERTIFY_ON_POP", False)  # (the rule of certifying when generated)
        monkeypatch.setattr(pr, "IMPROVING_ONLY", improving)
        cell = prepare_cell(scn)
        runs = [plan(scn, "lpa", cell=cell, coordination="prioritised") for _ in range(2)]
        snaps = [a.cspace.snapshot() for a in cell.arms if getattr(a.cspace, "lazy", False)]
        return runs, snaps

    (new, snaps_new), (old, snaps_old) = two_plans(True), two_plans(False)
    assert all(r.coordination == "prioritised" for r in new + old)
    for r_new, r_old in zip(new, old, strict=True):
        assert r_new.status == r_old.status and r_new.makespan_ticks == r_old.makespan_ticks
        for a, b in zip(r_new.arms, r_old.arms, strict=True):
            assert np.array_equal(a.path.q, b.path.q) and a.metrics == b.metrics
    assert len(snaps_new) == (len(scn.robots) if cspace == "lazy" else 0)
    for s_new, s_old in zip(snaps_new, snaps_old, strict=True):
        assert s_new.keys() == s_old.keys()
        assert all(np.array_equal(s_new[k], s_old[k]) for k in s_new)
