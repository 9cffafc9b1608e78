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
