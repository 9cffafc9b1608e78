"""Issue 13: the coordination methods (paper, schedule, auto) as planner.plan runs them.

Oracles: the dense coal replay of tests/test_coordination.py (independent of the
planner's certificates), the result file's own dependencies checked against its
own per-tick rows (a dependency "B leaves j only once A has reached i" holds at
every tick where B leaves j), and the paper's method as it ran before (the
examples' Table II figures are unchanged under coordination = "paper").
"""

from __future__ import annotations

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
