"""Tests of planner.output.figures: PNG figures and the lockstep arm-arm distance series."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import coal
import numpy as np
import pytest

from planner.errors import PlannerError
from planner.output.figures import (
    ee_positions,
    load_arms,
    lockstep_min_distance,
    segment_distances,
    write_figures,
)
from planner.output.viewer import demo_result
from planner.results import check_result, lockstep_indices, read_result

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result() -> dict:
    return demo_result()


@pytest.fixture(scope="module")
def figures(result: dict, tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return write_figures(result, tmp_path_factory.mktemp("figs"))


# -- independent references --------------------------------------------------------------
def _rotation_z_to(z: np.ndarray) -> np.ndarray:
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _coal_capsule(seg: np.ndarray, radius: float) -> tuple[coal.Capsule, coal.Transform3s]:
    axis = seg[1] - seg[0]
    length = float(np.linalg.norm(axis))
    tf = coal.Transform3s()
    if length > 1e-12:
        tf.setRotation(_rotation_z_to(axis / length))
    tf.setTranslation(0.5 * (seg[0] + seg[1]))
    return coal.Capsule(float(radius), length), tf


def _coal_min_distance(result: dict, which: str, step: int) -> float:
    """Min capsule distance between the two arms at one lockstep step, by coal."""
    arms = load_arms(result)
    caps = []
    for arm in arms:
        q = arm.steps(which)
        seg, rad = arm.robot.capsules_in_world(q[min(step, len(q) - 1)])
        caps.append([_coal_capsule(s, r) for s, r in zip(seg, rad, strict=True)])
    req = coal.DistanceRequest()
    best = np.inf
    for ga, ta in caps[0]:
        for gb, tb in caps[1]:
            res = coal.DistanceResult()
            best = min(best, coal.distance(ga, ta, gb, tb, req, res))
    return float(best)


def _brute_segment_distance(p0, p1, q0, q1, n: int = 401) -> float:
    s = np.linspace(0.0, 1.0, n)
    a = p0 + (p1 - p0) * s[:, None]
    b = q0 + (q1 - q0) * s[:, None]
    return float(np.min(np.linalg.norm(a[:, None] - b[None], axis=2)))


# -- distances ---------------------------------------------------------------------------
def test_segment_distances_match_brute_force() -> None:
    rng = np.random.default_rng(7)
    p0, p1, q0, q1 = rng.uniform(-1, 1, size=(4, 40, 3))
    # degenerate and parallel cases
    p1[0] = p0[0]  # point vs segment
    q1[1] = q0[1]  # segment vs point
    p1[2], q1[2] = p0[2], q0[2]  # point vs point
    off = np.cross(p1[3] - p0[3], [0.0, 0.0, 1.0])
    off *= 0.3 / np.linalg.norm(off)
    q0[3], q1[3] = p0[3] + off, p1[3] + off  # parallel, overlapping
    q0[4], q1[4] = p1[4] + (p1[4] - p0[4]) * 0.5, p1[4] + (p1[4] - p0[4]) * 1.5  # collinear gap
    got = segment_distances(p0, p1, q0, q1)
    assert got.shape == (40,)
    for i in range(40):
        ref = _brute_segment_distance(p0[i], p1[i], q0[i], q1[i])
        assert got[i] <= ref + 1e-12
        assert got[i] == pytest.approx(ref, abs=6e-3)
    assert got[2] == pytest.approx(np.linalg.norm(p0[2] - q0[2]))
    assert got[3] == pytest.approx(0.3, abs=1e-9)
    assert got[4] == pytest.approx(0.5 * np.linalg.norm(p1[4] - p0[4]), abs=1e-9)


def test_segment_distances_broadcast() -> None:
    a = np.zeros((3, 1, 3))
    b = np.array([[[1.0, 0, 0]]] * 3)
    q0 = np.array([[[0.5, 1.0, 0.0], [0.5, 2.0, 0.0]]])
    q1 = q0 + [0.0, 0.0, 1.0]
    d = segment_distances(a, b, q0, q1)
    assert d.shape == (3, 2)
    np.testing.assert_allclose(d, [[1.0, 2.0]] * 3)


def test_min_distance_series_matches_coal(result: dict) -> None:
    before = lockstep_min_distance(result, "uncoordinated")
    after = lockstep_min_distance(result, "path")
    arms = load_arms(result)
    assert before.shape == (max(len(a.uncoordinated) for a in arms),)
    assert after.shape == (max(len(a.path) for a in arms),)
    for step in (0, 6, 12, 18, 24):
        assert before[step] == pytest.approx(
            _coal_min_distance(result, "uncoordinated", step), abs=1e-6
        )
    for step in (0, 15, 25, 30, 44):
        assert after[step] == pytest.approx(_coal_min_distance(result, "path", step), abs=1e-6)
    # the demo collides without coordination and not with it
    assert before.min() < 0.0 < after.min()


def test_lockstep_waits_at_goal() -> None:
    idx = lockstep_indices([3, 5, 0])
    assert idx.tolist() == [[0, 0, -1], [1, 1, -1], [2, 2, -1], [2, 3, -1], [2, 4, -1]]


def test_ee_positions_match_pinocchio(result: dict) -> None:
    arm = load_arms(result)[1]
    q = arm.path[::7]
    ee = ee_positions(arm.robot, q)
    for qi, pi in zip(q, ee, strict=True):
        np.testing.assert_allclose(pi, arm.robot.ee_position(qi), atol=1e-9)


# -- figures -----------------------------------------------------------------------------
def _check_png(path: Path) -> None:
    import matplotlib.image as mpimg

    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 20_000, f"{path.name} is suspiciously small ({len(data)} bytes)"
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 400 and img.shape[1] > 400
    rgb = (img[..., :3] * 255).round().astype(int)
    flat = rgb.reshape(-1, 3)
    colours = np.unique(flat[:: max(len(flat) // 20000, 1)], axis=0)
    assert len(colours) > 50, f"{path.name} has only {len(colours)} colours"
    white = np.all(flat > 250, axis=1).mean()
    assert white < 0.97, f"{path.name} is almost blank"


def test_write_figures(figures: list[Path]) -> None:
    # No wall-clock assertion (timings belong in benchmarks): the figures
    # written, and nothing else left in the folder.
    files = figures
    assert [f.name for f in files] == ["path-left.png", "path-right.png", "coordination.png"]
    assert sorted(p.name for p in files[0].parent.iterdir()) == sorted(f.name for f in files)
    for f in files:
        assert f.is_file()
        _check_png(f)


def test_arm_colour_in_path_figure(figures: list[Path]) -> None:
    import matplotlib.image as mpimg

    (path,) = [f for f in figures if f.name == "path-left.png"]
    rgb = (mpimg.imread(path)[..., :3] * 255).round().astype(int)
    blue = np.array([0x1F, 0x77, 0xB4])
    near = np.all(np.abs(rgb - blue) <= 12, axis=-1).sum()
    assert near > 200, "the arm's colour (its path line) should be visible"


def test_figures_single_arm_and_failed(result: dict, tmp_path: Path) -> None:
    one = copy.deepcopy(result)
    one["robots"] = one["robots"][:1]
    files = write_figures(one, tmp_path / "one")
    assert [f.name for f in files] == ["path-left.png", "coordination.png"]
    failed = copy.deepcopy(result)
    failed["status"] = "failed"
    failed["failure"] = {"reason": "deadlock", "step": 12, "message": "deadlock at step 12"}
    failed["robots"][1]["path"] = {"q": [], "nodes": [], "length": 0.0}
    failed["robots"][0]["name"] = "left/arm 1"  # not a safe file name
    files = write_figures(failed, tmp_path / "failed")
    assert [f.name for f in files] == ["path-left_arm_1.png", "path-right.png", "coordination.png"]
    for f in files:
        _check_png(f)


# -- result checks -----------------------------------------------------------------------
def test_check_result_rejects_bad_input(result: dict, tmp_path: Path) -> None:
    with pytest.raises(PlannerError, match="planner.result/1"):
        check_result({"format": "something/else", "robots": []})
    with pytest.raises(PlannerError, match="robots"):
        check_result({"format": "planner.result/1", "robots": []})
    bad = copy.deepcopy(result)
    bad["obstacles"].append({"name": "x", "shape": "torus"})
    with pytest.raises(PlannerError, match="torus"):
        check_result(bad)
    bad = copy.deepcopy(result)
    bad["robots"][0]["path"]["q"] = [[0.0, 1.0]]
    with pytest.raises(PlannerError, match="6-value"):
        load_arms(bad)
    with pytest.raises(PlannerError, match="no such result file"):
        read_result(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(PlannerError, match="not a planner.result/1 file"):
        read_result(tmp_path / "bad.json")
    (tmp_path / "ok.json").write_text(json.dumps(result))
    assert read_result(tmp_path / "ok.json")["scenario"] == result["scenario"]


def test_moved_builtin_urdf_still_loads(result: dict) -> None:
    moved = copy.deepcopy(result)
    moved["robots"][0]["urdf"] = "/nonexistent/elsewhere/six_axis_arm.urdf"
    arms = load_arms(moved)
    assert arms[0].robot.nq == 6
    moved["robots"][0]["urdf"] = "/nonexistent/elsewhere/unknown_arm.urdf"
    with pytest.raises(PlannerError, match="cannot load the arm"):
        load_arms(moved)
