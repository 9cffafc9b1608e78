"""``ssvplan export``: the trajectories as CSV and as ROS JointTrajectory JSON."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from planner.cli import main
from planner.coordination import plan, prepare_cell
from planner.errors import PlannerError
from planner.output.export import export_trajectories, resample
from planner.trajectory import time_plan
from planner.world.scenario import load_scenario

SCENARIOS = Path(__file__).parent / "scenarios"


@pytest.fixture(scope="module")
def result_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    scn = load_scenario(SCENARIOS / "cross_wait.toml")
    cell = prepare_cell(scn)
    res = time_plan(plan(scn, "lpa", cell=cell), cell)
    path = tmp_path_factory.mktemp("export") / "result-lpa.json"
    path.write_text(json.dumps(res.to_json()))
    return path


def test_csv_has_the_urdf_joint_names_and_every_sample(result_file: Path, tmp_path: Path) -> None:
    doc = json.loads(result_file.read_text())
    assert main(["export", str(result_file), "--out", str(tmp_path)]) == 0
    for r in doc["robots"]:
        rows = list(csv.reader((tmp_path / f"{r['name']}.csv").open()))
        names = r["joint_names"]
        assert names == [f"joint{i}" for i in range(1, 7)]  # the six-axis arm's URDF
        assert rows[0] == (["time_s"] + [f"{n}_pos_rad" for n in names]
                           + [f"{n}_vel_rad_s" for n in names])
        data = np.array(rows[1:], dtype=float)
        tr = r["trajectory"]
        np.testing.assert_array_equal(data[:, 0], tr["t"])  # repr() round-trips exactly
        np.testing.assert_array_equal(data[:, 1:7], tr["q"])
        np.testing.assert_array_equal(data[:, 7:], tr["qd"])


def test_json_is_a_joint_trajectory(result_file: Path, tmp_path: Path) -> None:
    doc = json.loads(result_file.read_text())
    paths = export_trajectories(doc, tmp_path, fmt="json")
    assert [p.name for p in paths] == [f"{r['name']}.json" for r in doc["robots"]]
    jt = json.loads(paths[0].read_text())
    tr = doc["robots"][0]["trajectory"]
    assert jt["joint_names"] == doc["robots"][0]["joint_names"]
    assert len(jt["points"]) == len(tr["t"])
    for p, t, q in zip(jt["points"], tr["t"], tr["q"], strict=True):
        assert p["positions"] == q
        assert abs(p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 - t) < 1e-9
        assert 0 <= p["time_from_start"]["nanosec"] < 1_000_000_000


def test_a_whole_multiple_of_the_rate_adds_samples_on_the_chords(result_file: Path,
                                                                  tmp_path: Path) -> None:
    doc = json.loads(result_file.read_text())
    export_trajectories(doc, tmp_path, rate=1000.0)
    tr = doc["robots"][0]["trajectory"]
    data = np.array(list(csv.reader((tmp_path / "R1.csv").open()))[1:], dtype=float)
    assert len(data) == 4 * (len(tr["t"]) - 1) + 1
    np.testing.assert_array_equal(data[::4, 1:7], tr["q"])  # the original samples, unchanged
    q = np.array(tr["q"])
    mid = 0.5 * (q[:-1] + q[1:])
    np.testing.assert_allclose(data[2::4, 1:7], mid, rtol=0, atol=8 * np.finfo(float).eps * 4)


def test_resample_is_linear() -> None:
    t = np.array([0.0, 1.0, 3.0])
    q = np.array([[0.0, 1.0], [2.0, 3.0], [4.0, -1.0]])
    t2, q2, _, _ = resample(t, q, q, q, 2)
    np.testing.assert_array_equal(t2, [0.0, 0.5, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(q2[1], [1.0, 2.0])
    np.testing.assert_array_equal(q2[3], [3.0, 1.0])


@pytest.mark.parametrize("rate", ["100", "375", "0"])
def test_other_rates_are_refused_and_nothing_is_written(result_file: Path, tmp_path: Path,
                                                        capsys, rate: str) -> None:
    out = tmp_path / "x"
    assert main(["export", str(result_file), "--rate", rate, "--out", str(out)]) == 2
    assert "whole multiple" in capsys.readouterr().err
    assert not out.exists()


def test_a_result_without_trajectory_is_refused(result_file: Path, tmp_path: Path) -> None:
    doc = json.loads(result_file.read_text())
    del doc["robots"][1]["trajectory"]
    with pytest.raises(PlannerError, match=r"robots\[1\] has no trajectory"):
        export_trajectories(doc, tmp_path / "y")
    assert not (tmp_path / "y").exists()
    with pytest.raises(PlannerError, match="format"):
        export_trajectories(json.loads(result_file.read_text()), tmp_path / "z", fmt="xml")
