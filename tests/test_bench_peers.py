"""Smoke test of scripts/bench_peers.py (ssvplan against OMPL in the composite joint space)."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ompl")

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_peers.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_peers", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bench_peers"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def quick(bench):
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = bench.main(["--quick", "--json", "--time-limit", "0.5"])
    assert rc == 0
    return json.loads(buf.getvalue())


def test_json_structure(quick):
    cfg = quick["config"]
    assert cfg["quick"] is True
    assert len(cfg["seeds"]) == 2
    assert list(quick["cells"]) == ["ur5_pair"]
    cell = quick["cells"]["ur5_pair"]
    assert cell["arms"] == ["U1", "U2"]
    assert cell["dof"] == 12
    assert cell["clearance_mm"] == pytest.approx(5.0)
    planners = cell["planners"]
    assert set(planners) == {"ssvplan", "ssvplan_cached", "rrtconnect", "aorrtc"}
    keys = {"label", "success_rate", "successes", "runs_total", "median_time_s",
            "ee_length_mm", "joint_length_rad", "min_clearance_mm", "violations",
            "checked_paths", "min_clearance_by_kind_mm", "runs"}
    for name, p in planners.items():
        assert keys <= set(p), name
        assert len(p["ee_length_mm"]) == 2
        assert 0.0 <= p["success_rate"] <= 1.0
        assert p["violations"] <= p["checked_paths"] <= p["runs_total"]
    for name in ("rrtconnect", "aorrtc"):
        p = planners[name]
        assert p["runs_total"] == 2
        assert [r["seed"] for r in p["runs"]] == [1, 2]
        for r in p["runs"]:
            if r["solved"]:
                # OMPL's own motion validator accepted what it returned; the dense
                # re-check is what may find it too close
                assert r["ompl_accepts_path"]
                assert r["samples"] >= 200 * (r["waypoints"] - 1)
    assert planners["rrtconnect"]["simplified"] is True
    assert planners["rrtconnect"]["resolution"] == pytest.approx(0.01)


def test_ssvplan_path_passes_dense_recheck(quick):
    cell = quick["cells"]["ur5_pair"]
    p = cell["planners"]["ssvplan"]
    assert p["success_rate"] == 1.0
    assert p["violations"] == 0 and p["checked_paths"] == 1
    assert p["min_clearance_mm"] >= cell["clearance_mm"] - 1e-6
    run = p["runs"][0]
    assert not run["violates"]
    # coal (re-check) and planner.ssv (cross-check) agree at the worst sample
    assert run["min_distance_ssv_mm"] == pytest.approx(run["min_distance_mm"], abs=1e-6)
    assert p["cspace_s"] > 0
    assert p["median_time_s"] >= p["cspace_s"]
    assert all(v > 0 for v in p["ee_length_mm"])
    assert math.isfinite(p["joint_length_rad"])


def test_recheck_catches_a_collision(bench):
    from planner.coordination import prepare_cell

    cell = prepare_cell(bench.ur5_pair_scenario())
    model = bench.CellModel(cell)
    assert model.valid(model.start) and model.valid(model.goal)
    # all joints at once, straight from start to goal: the arms meet half way
    chk = model.recheck(np.stack([model.start, model.goal]))
    assert chk["violates"]
    assert chk["min_distance_by_kind_mm"]["arm-arm"] < 0
    assert chk["samples"] >= 200
    assert chk["min_distance_ssv_mm"] == pytest.approx(chk["min_distance_mm"], abs=1e-6)
    # a path that stays at the start does not violate, and has zero length
    still = model.recheck(np.stack([model.start, model.start]))
    assert not still["violates"]
    assert still["joint_length_rad"] == 0.0
    assert still["ee_length_mm"] == [0.0, 0.0]


def test_lockstep(bench):
    a = np.arange(6.0).reshape(3, 2)
    b = np.arange(2.0).reshape(1, 2) + 10
    out = bench.lockstep([a, b])
    assert out.shape == (3, 4)
    assert np.all(out[:, 2:] == b[0])
    assert np.all(out[:, :2] == a)


# -- coordination cells and the delay test ----------------------------------------------
@pytest.fixture(scope="module")
def quick_cross(bench):
    """A quick run on cross_wait (one arm must wait): 2 seeds, 5 executions per path."""
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = bench.main(["--quick", "--json", "--cell", "cross_wait", "--seeds", "2",
                         "--executions", "5", "--time-limit", "0.5", "--ao", "none"])
    assert rc == 0
    return json.loads(buf.getvalue())


def test_default_cells_include_the_coordination_cells(bench):
    labels = [label for label, _, _ in bench.default_cells()]
    for name in ("example1", "example2", "ur5_pair", "cross_wait", "deadlock_between",
                 "table4", "ur5_panda"):
        assert name in labels
    cells = {label: scn for label, scn, _ in bench.default_cells()}
    assert len(cells["table4"].robots) == 4 and cells["table4"].obstacles


def test_quick_run_reports_coordination_and_delay_figures(quick_cross):
    doc = quick_cross
    cfg = doc["config"]
    assert cfg["ssvplan_coordination"] == "auto"
    assert cfg["executions_per_path"] == 5
    assert cfg["delay_test"]["ompl_planner"] == "rrtconnect"  # --quick: no 0.1 % runs
    assert list(doc["cells"]) == ["cross_wait"]
    cell = doc["cells"]["cross_wait"]
    ssv = cell["planners"]["ssvplan"]
    # cross_wait pins nothing; auto ends with scheduling (the arms' paths cross: one waits)
    assert ssv["coordination_requested"] == "auto"
    assert ssv["coordination"] == cell["ssvplan_coordination"] == "schedule"
    assert ssv["status"] == "coordinated" and cell["ssvplan_coordinated"]
    assert ssv["makespan_ticks"] >= max(ssv["waypoints"]) - 1 > 0
    assert ssv["n_dependencies"] == len(ssv["dependencies"]) >= 1
    assert ssv["delay_robust"] is True
    d = ssv["delay"]
    assert d["executions"] == 5 and d["clear"] == 5 and d["deadlocked"] == 0
    assert d["min_distance_mm"] >= cell["clearance_mm"] - 1e-3
    assert ssv["delay_clear_share"] == cell["delay_clear_share"]["ssvplan"] == 1.0
    assert ssv["delay_without_dependencies"]["executions"] == 5
    assert cell["planners"]["ssvplan_cached"]["coordination"] == "schedule"
    rrt = cell["planners"]["rrtconnect"]
    od = rrt["delay"]
    assert od["paths"] == rrt["successes"]
    assert od["executions"] == 5 * od["paths"]
    assert 0 <= od["colliding"] <= od["executions"]
    share = cell["delay_clear_share"]["rrtconnect"]
    assert share is None or 0.0 <= share <= 1.0
    assert all(r["delay"]["executions"] == 5 for r in rrt["runs"] if r["solved"])
    # top level
    assert doc["cells_total"] == 1
    assert doc["schedule_success"] == 1
    assert doc["ompl_success"] == int(cell["ompl_solves"])
    assert cell["ompl_solves"] == (rrt["successes"] >= 2)  # 80 % of 2 seeds
    assert doc["ompl_success_planner"] == "rrtconnect"
    assert doc["ssvplan_delay_clear_share_min"] == 1.0
    assert doc["ompl_delay_collisions"] == od["colliding"]
    assert doc["ompl_delay_executions"] == od["executions"]
    assert doc["target_ssvplan_covers_ompl"] is True
    assert doc["target_delay_clear"] is True and doc["target_met"] is True
    # the speed issue's ratio: present, None when RRTConnect at 0.1 % did not run
    fine = cell["planners"].get("rrtconnect_fine")
    if fine is None:
        assert doc["cold_over_rrtconnect"] is None
    else:
        want = cell["planners"]["ssvplan"]["median_time_s"] / fine["median_time_s"]
        assert doc["cold_over_rrtconnect"] == pytest.approx(want)


def test_quick_default_run_has_the_delay_figures(quick):
    assert quick["config"]["executions_per_path"] == 20
    assert quick["cells_total"] == 1 and quick["schedule_success"] == 1
    assert quick["ssvplan_delay_clear_share_min"] == 1.0
    assert isinstance(quick["ompl_delay_collisions"], int)


@pytest.fixture(scope="module")
def cross_wait(bench):
    from planner.coordination import plan, prepare_cell
    from planner.world.scenario import load_scenario

    scn = load_scenario(bench.COORDINATION_CELL_DIR / "cross_wait.toml")
    cell = prepare_cell(scn)
    res = plan(scn, "lpa", cell=cell, coordination="auto")
    assert res.ok and res.dependencies
    return res, bench.CellModel(cell)


def test_delay_test_collides_without_the_dependencies(bench, cross_wait):
    """Negative control: the same random timings without the dependencies collide."""
    res, model = cross_wait
    waypoints = [np.asarray(a.path.waypoints) for a in res.arms]
    deps = bench.dependencies_of(res)
    kept = bench.delay_test(model, waypoints, deps, 20)
    assert kept["clear"] == 20 and kept["min_distance_mm"] >= 5.0 - 1e-3
    free = bench.delay_test(model, waypoints, [], 20)
    assert free["colliding"] > 0
    assert free["min_distance_mm"] < 0  # the tools pass through each other
    assert free["max_numpy_coal_disagreement_mm"] < 1e-6
    # stopping at the first collision counts the same executions
    fast = bench.delay_test(model, waypoints, [], 20, stop_at_first=True)
    assert fast["colliding"] == free["colliding"]


def test_execute_keeps_dependencies_and_detects_deadlock(bench):
    rng = np.random.default_rng(1)
    lengths = [4, 3]
    dep = (1, 0, 0, 3)  # robot 1 leaves waypoint 0 once robot 0 has reached waypoint 3
    for _ in range(20):
        dur, pause = bench.random_timing(rng, lengths)
        reach, leave = bench.execute(lengths, [dep], dur, pause)
        assert leave[1][0] >= reach[0][3]
        for r, lv in zip(reach, leave, strict=True):
            assert all(r[k] <= lv[k] < r[k + 1] for k in range(len(lv)))
    cycle = [dep, (0, 0, 1, 2)]
    with pytest.raises(bench.PlannerError, match="deadlock"):
        bench.execute(lengths, cycle, *bench.random_timing(rng, lengths))


def test_segment_distances_match_planner_ssv(bench):
    from planner import ssv

    rng = np.random.default_rng(3)
    p1, q1, p2, q2 = (rng.normal(size=(200, 3)) for _ in range(4))
    q1[:20] = p1[:20]  # points against segments, and points against points
    q2[10:30] = p2[10:30]
    q2[40:50] = p2[40:50] + 1e-3 * (q1[40:50] - p1[40:50])  # nearly parallel
    got = bench.segment_distances(p1, q1, p2, q2)
    zero = np.zeros(len(p1))
    want = np.asarray(ssv.capsule_capsule_batch(p1, q1, zero, p2, q2, zero))
    assert got == pytest.approx(want, abs=1e-9)


def test_arm_waypoints_drop_repeats(bench, cross_wait):
    _, model = cross_wait
    a = np.zeros((4, 6))
    a[2:] = 1.0
    b = np.arange(24.0).reshape(4, 6)
    wp = bench.arm_waypoints(model, np.concatenate([a, b], axis=1))
    assert [len(w) for w in wp] == [2, 4]
    assert np.array_equal(wp[0], a[[0, 2]])


def test_replay_of_the_nominal_schedule_matches_the_dense_recheck(bench, cross_wait):
    """Positive control: replayed at its nominal ticks, the plan's closest arm-arm approach
    is the one the dense re-check of its lockstep composite path finds."""
    res, model = cross_wait
    reach, leave = [], []
    for a in res.arms:
        idx = list(a.path.waypoint_index)
        ticks = {k: [t for t, i in enumerate(idx) if i == k] for k in range(idx[-1] + 1)}
        reach.append([float(ticks[k][0]) for k in ticks])
        leave.append([float(ticks[k][-1]) for k in list(ticks)[:-1]])
    waypoints = [np.asarray(a.path.waypoints) for a in res.arms]
    replayed = bench.DelayReplay(model, waypoints).min_distance(reach, leave)
    chk = model.recheck(bench.lockstep([np.asarray(a.path.q) for a in res.arms]))
    assert replayed * 1e3 == pytest.approx(chk["min_distance_by_kind_mm"]["arm-arm"], abs=0.05)


# -- cycle times ------------------------------------------------------------------------
def test_quick_run_reports_cycle_times(quick_cross):
    doc = quick_cross
    cell = doc["cells"]["cross_wait"]
    planners = cell["planners"]
    assert doc["config"]["trajectory"]["rate_hz"] == 250.0
    for name, p in planners.items():
        assert isinstance(p["trajectory_violations"], int), name
        assert isinstance(p["checked_trajectories"], int), name
        assert p["trajectory_violations"] <= p["checked_trajectories"] <= p["successes"]
        assert isinstance(p["trajectory_limit_exceedances"], int)
        assert cell["cycle_time_s"][name] == p["cycle_time_s"]
        assert cell["trajectory_violations"][name] == p["trajectory_violations"]
        if p["successes"]:
            assert p["cycle_time_s"] > 0, name
            assert p["checked_trajectories"] == p["successes"] == p["timed_trajectories"]
            # the same limits for everybody, and every timed trajectory keeps them
            assert p["trajectory_limit_exceedances"] == 0
            assert 0.9 < p["trajectory_max_velocity_ratio"] <= 1.0
    ssv = planners["ssvplan"]
    assert ssv["checked_trajectories"] == 1 and ssv["trajectory_violations"] == 0
    assert ssv["trajectory_min_clearance_mm"] >= cell["clearance_mm"] - 1e-6
    run = ssv["runs"][0]["trajectory"]
    assert run["min_distance_ssv_mm"] == pytest.approx(run["min_distance_mm"], abs=1e-6)
    assert run["samples"] >= run["trajectory_samples"]
    # the slowest arm alone is the physical limit of any coordinated plan
    solo = cell["solo_cycle_s"]
    assert len(solo) == 2 and all(v > 0 for v in solo)
    assert cell["coordination_overhead"] == pytest.approx(ssv["cycle_time_s"] / max(solo))
    # up to TOPP-RA's grid error: the solo time is our own optimiser's too, and on cross_wait
    # the coordinated plan now runs the slowest arm as fast as it runs alone (0.99999 x)
    assert cell["coordination_overhead"] >= 1.0 - 1e-3
    # cross_wait's tasks cross: the arms alone, started together, collide
    assert cell["tasks_independent"] is False
    assert cell["solo_together"]["min_arm_arm_mm"] < cell["clearance_mm"]
    ompl = {k: v for k, v in cell["cycle_time_s"].items()
            if not k.startswith("ssvplan") and v is not None}
    if ompl:
        best = cell["best_ompl_planner"]
        assert ompl[best] == min(ompl.values()) == cell["best_ompl_cycle_time_s"]
        assert cell["cycle_over_best_ompl"] == pytest.approx(ssv["cycle_time_s"] / ompl[best])
        assert doc["cycle_over_best_ompl"] == cell["cycle_over_best_ompl"]
    # top level
    assert doc["ssvplan_trajectory_violations"] == 0
    assert doc["ssvplan_checked_trajectories"] == 1
    assert isinstance(doc["ompl_trajectory_violations"], int)
    assert doc["ompl_checked_trajectories"] == planners["rrtconnect"]["checked_trajectories"]
    assert doc["coordination_overhead_max"] == cell["coordination_overhead"]
    assert doc["independent_cells"] == [] and doc["coordination_overhead_max_independent"] is None
    assert doc["target_coordination_overhead"] is True
    assert doc["target_cycle_over_best_ompl"] == (
        not ompl or cell["cycle_over_best_ompl"] <= 1.0 + 1e-9)
    assert doc["target_trajectory_met"] == doc["target_cycle_over_best_ompl"]


def test_quick_default_run_has_the_cycle_times(quick):
    cell = quick["cells"]["ur5_pair"]
    assert cell["cycle_time_s"]["ssvplan"] > 0
    # up to TOPP-RA's grid error: the solo time is our own optimiser's too, and on cross_wait
    # the coordinated plan now runs the slowest arm as fast as it runs alone (0.99999 x)
    assert cell["coordination_overhead"] >= 1.0 - 1e-3
    assert isinstance(cell["tasks_independent"], bool)
    for p in cell["planners"].values():
        assert isinstance(p["trajectory_violations"], int)
    assert isinstance(quick["ompl_trajectory_violations"], int)
    assert quick["ssvplan_trajectory_violations"] == 0


def test_trajectory_check_flags_collisions_and_speeding(bench, cross_wait):
    """Negative controls of the trajectory check; ssvplan's own trajectory passes it."""
    from planner.trajectory import time_plan

    res, model = cross_wait
    # straight composite start -> goal, timed like an OMPL path: the tools pass through
    straight = bench.time_ompl_path(model, np.stack([model.start, model.start, model.goal]),
                                    250.0)
    assert straight["vertices"] == 2 and straight["cycle_time_s"] > 0
    assert straight["violates"]
    assert straight["min_distance_by_kind_mm"]["arm-arm"] < 0
    assert straight["min_distance_ssv_mm"] == pytest.approx(straight["min_distance_mm"],
                                                            abs=1e-6)
    assert not straight["exceeds_limits"] and straight["max_velocity_ratio"] <= 1.0
    # ssvplan's certified trajectory: clear and within the limits
    timed = time_plan(res, model.cell)
    t = timed.arms[0].trajectory.t
    q = np.hstack([a.trajectory.q for a in timed.arms])
    qdd = np.hstack([a.trajectory.qdd for a in timed.arms])
    ok = bench.check_trajectory(model, t, q, qdd)
    assert not ok["violates"] and not ok["exceeds_limits"]
    assert ok["cycle_time_s"] == pytest.approx(timed.cycle_time_s)
    assert ok["min_distance_mm"] >= 5.0 - 1e-6
    # the same samples twice as fast: the finite differences exceed the velocity limits
    fast = bench.check_trajectory(model, 0.5 * t, q)
    assert fast["exceeds_limits"] and fast["max_velocity_ratio"] > 1.5
    assert fast["min_distance_mm"] == pytest.approx(ok["min_distance_mm"])


def test_densify_bounds_the_body_motion(bench, cross_wait):
    _, model = cross_wait
    path = np.stack([model.start, model.start, 0.5 * (model.start + model.goal), model.goal])
    dense = model.densify(path, min_samples=1)
    assert np.array_equal(dense[0], path[0]) and np.array_equal(dense[-1], path[-1])
    assert len(dense) >= len(path) - 1  # at least one sample per chord, the repeat included
    for p in path[1:]:  # every vertex is a sample
        assert np.any(np.all(dense == p, axis=1))
    step = np.abs(np.diff(dense, axis=0))
    for d, lev in zip(model.split(step), model.levers, strict=True):
        assert (d @ lev).max() <= bench.RECHECK_STEP * (1 + 1e-9)
    assert len(model.densify(path)) >= 200 * (len(path) - 1)


def test_solo_trajectories_match_solo_cycle_times(bench, cross_wait):
    from planner.trajectory import solo_cycle_times

    res, model = cross_wait
    solos = bench.solo_trajectories(res, model.cell, 250.0)
    want = solo_cycle_times(res, model.cell, rate=250.0)
    assert [s.duration for s in solos] == pytest.approx(want, abs=1e-9)
    together = bench.solo_together(model, solos, 250.0)
    assert together["cycle_time_s"] == pytest.approx(max(want))
    assert together["independent"] is False and together["min_arm_arm_mm"] < 0
