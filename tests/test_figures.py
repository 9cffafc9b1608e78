"""Tests of planner.output.figures (and .replay): PNG figures, the distances along the motion."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import coal
import numpy as np
import pytest
from demo_result import demo_result

from planner.errors import PlannerError
from planner.output import figures as figures_module
from planner.output.figures import (
    COORDINATION_SAMPLES,
    ee_positions,
    load_arms,
    lockstep_min_distance,
    min_distance_series,
    write_figures,
)
from planner.output.replay import lockstep_motion, min_arm_distance
from planner.results import check_result, lockstep_indices, read_result
from planner.ssv import Capsule
from planner.ssv.crossval import exact_distance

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


def _coal_capsule_sets(caps_a, caps_b) -> float:
    """Min distance between two capsule sets [(segment (2, 3), radius)], by coal."""
    req = coal.DistanceRequest()
    best = np.inf
    for ga, ta in (_coal_capsule(s, r) for s, r in caps_a):
        for gb, tb in (_coal_capsule(s, r) for s, r in caps_b):
            res = coal.DistanceResult()
            best = min(best, coal.distance(ga, ta, gb, tb, req, res))
    return float(best)


def _coal_min_distance(result: dict, which: str, time: float) -> float:
    """Min capsule distance between the two arms at lockstep time ``time``, by coal.

    Between steps each arm is at the joint-space interpolation of its steps at
    the two neighbouring ticks (an arm that has arrived stays at its goal).
    """
    arms = load_arms(result)
    caps = []
    for arm in arms:
        q = arm.steps(which)
        t0 = int(np.floor(time))
        w = time - t0
        qa, qb = q[min(t0, len(q) - 1)], q[min(t0 + 1, len(q) - 1)]
        seg, rad = arm.robot.capsules_in_world((1.0 - w) * qa + w * qb)
        caps.append(list(zip(seg, rad, strict=True)))
    return _coal_capsule_sets(caps[0], caps[1])


# -- distances ---------------------------------------------------------------------------
def test_min_arm_distance_matches_coal() -> None:
    rng = np.random.default_rng(7)
    samples, ka, kb = 6, 4, 3
    seg_a = rng.uniform(-1.0, 1.0, size=(samples, ka, 2, 3))
    seg_b = rng.uniform(-1.0, 1.0, size=(samples, kb, 2, 3)) + [1.2, 0.0, 0.0]
    seg_a[0, 0, 1] = seg_a[0, 0, 0]  # a sphere (zero-length capsule)
    r_a = rng.uniform(0.01, 0.1, size=ka)
    r_b = rng.uniform(0.01, 0.1, size=kb)
    got = min_arm_distance([(seg_a, r_a), None, (seg_b, r_b)])
    assert got.shape == (samples,)
    for f in range(samples):
        ref = _coal_capsule_sets(
            list(zip(seg_a[f], r_a, strict=True)), list(zip(seg_b[f], r_b, strict=True))
        )
        assert got[f] == pytest.approx(ref, abs=1e-6)
    assert min_arm_distance([(seg_a, r_a), None]) is None


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-9, 1e-6, 1e-3])
def test_min_arm_distance_nearly_parallel(angle: float) -> None:
    """Long, nearly parallel links crossing 0.2 m apart: where ``a e - b^2`` cancels."""
    half, gap, radius = 1.5, 0.2, 0.05
    a = np.array([[[[-half, 0.0, 0.0], [half, 0.0, 0.0]]]])
    d = np.array([np.cos(angle), np.sin(angle), 0.0])
    centre = np.array([0.0, 0.0, gap])
    b = np.array([[[centre - half * d, centre + half * d]]])
    r = np.array([radius])
    got = float(min_arm_distance([(a, r), (b, r)])[0])
    exact = exact_distance(
        Capsule(a[0, 0, 0], a[0, 0, 1], radius), Capsule(b[0, 0, 0], b[0, 0, 1], radius)
    )
    assert got == pytest.approx(float(exact), abs=1e-12)
    assert got == pytest.approx(gap - 2 * radius, abs=1e-9)


def test_lockstep_motion_interpolates_between_steps() -> None:
    p = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 2.0]])  # 3 steps
    short = np.array([[5.0], [7.0]])  # 2 steps, then waits
    none = np.zeros((0, 4))
    got = lockstep_motion([p, short, none], 4)
    assert [g.shape for g in got] == [(9, 2), (9, 1), (0, 4)]
    np.testing.assert_allclose(got[0][::4], p)  # the ticks are the steps
    np.testing.assert_allclose(got[0][1], [0.25, 0.5])
    np.testing.assert_allclose(got[0][6], [2.0, 2.0])
    np.testing.assert_allclose(got[1][:, 0], [5.0, 5.5, 6.0, 6.5, 7.0, 7.0, 7.0, 7.0, 7.0])
    # one sample per step: exactly the lockstep rows of planner.results
    rows = lockstep_motion([p, short], 1)
    idx = lockstep_indices([3, 2])
    np.testing.assert_array_equal(rows[0], p[idx[:, 0]])
    np.testing.assert_array_equal(rows[1], short[idx[:, 1]])
    assert [g.shape for g in lockstep_motion([none], 3)] == [(0, 4)]
    for bad in (0, -1, 1.5, True):
        with pytest.raises(PlannerError, match="samples_per_step"):
            lockstep_motion([p], bad)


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


def test_distance_along_the_motion_matches_coal(result: dict) -> None:
    k = COORDINATION_SAMPLES
    arms = load_arms(result)
    for which in ("uncoordinated", "path"):
        at_steps = min_distance_series(arms, which)
        along = min_distance_series(arms, which, k)
        assert along.shape == ((len(at_steps) - 1) * k + 1,)
        np.testing.assert_array_equal(along[::k], at_steps)
        assert along.min() <= at_steps.min()
        for f in (1, 5 * k + 3, 11 * k + 8, 19 * k + 15, 23 * k + 9):
            ref = _coal_min_distance(result, which, f / k)
            assert along[f] == pytest.approx(ref, abs=1e-6), (which, f)


def test_collision_between_steps_is_seen() -> None:
    """Issue 11: four steps, apart at every step, colliding between steps 1 and 2."""
    coarse = demo_result(steps=4, wait=2)
    k = COORDINATION_SAMPLES
    at_steps = lockstep_min_distance(coarse, "uncoordinated")
    along = lockstep_min_distance(coarse, "uncoordinated", k)
    assert at_steps.min() > 0.1
    worst = int(np.argmin(along))
    assert along[worst] < -0.1
    assert 1.0 < worst / k < 2.0
    assert along[worst] == pytest.approx(
        _coal_min_distance(coarse, "uncoordinated", worst / k), abs=1e-6
    )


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


def test_coordination_figure_plots_along_the_motion(monkeypatch, tmp_path: Path) -> None:
    """Issue 11: the curves sample between steps and say so."""
    drawn = {}
    save = figures_module._save

    def capture(fig, out: Path) -> None:
        if out.name == "coordination.png":
            ax = fig.axes[0]
            drawn["ylabel"] = ax.get_ylabel()
            drawn["lines"] = {
                line.get_label(): (np.asarray(line.get_xdata()), np.asarray(line.get_ydata()))
                for line in ax.get_lines()
            }
        save(fig, out)

    monkeypatch.setattr(figures_module, "_save", capture)
    coarse = demo_result(steps=4, wait=2)
    files = write_figures(coarse, tmp_path)
    _check_png(files[-1])
    assert "along the motion" in drawn["ylabel"]
    (before,) = [v for k, v in drawn["lines"].items() if k.startswith("before coordination")]
    (label,) = [k for k in drawn["lines"] if k.startswith("before coordination")]
    assert "along the motion" in label
    x, y = before
    k = COORDINATION_SAMPLES
    assert len(x) == 3 * k + 1
    np.testing.assert_allclose(x, np.arange(3 * k + 1) / k)
    assert y[::k].min() > 100.0  # apart at every step [mm] ...
    assert y.min() < -100.0  # ... and colliding between steps 1 and 2
    assert f"min {y.min():.0f} mm" in label


def _interrupt_savefig(monkeypatch) -> None:
    """The next savefig writes half a PNG, then the run is interrupted."""
    from matplotlib.figure import Figure

    real = Figure.savefig

    def broken(self, fname, *args, **kwargs):
        real(self, fname, *args, **kwargs)
        data = Path(fname).read_bytes()
        Path(fname).write_bytes(data[: len(data) // 2])
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", broken)


def test_interrupted_write_leaves_no_truncated_png(result: dict, monkeypatch, tmp_path) -> None:
    """Issue 15: an interrupt never leaves a truncated PNG under a final name."""
    fresh = tmp_path / "fresh"
    with monkeypatch.context() as m:
        _interrupt_savefig(m)
        with pytest.raises(KeyboardInterrupt):
            write_figures(result, fresh)
    assert list(fresh.iterdir()) == []  # no PNG, no temporary file

    old = tmp_path / "old"
    files = write_figures(result, old)
    before = {f.name: f.read_bytes() for f in files}
    with monkeypatch.context() as m:
        _interrupt_savefig(m)
        with pytest.raises(KeyboardInterrupt):
            write_figures(result, old)
    assert {f.name: f.read_bytes() for f in old.iterdir()} == before  # the old files, whole
