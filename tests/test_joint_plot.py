"""Tests of planner.output.joint_plot: the PNG of joint positions and velocities over time."""

from __future__ import annotations

import copy
import struct
from pathlib import Path

import numpy as np
import pytest
from demo_result import demo_result
from test_viewer import with_trajectory

from planner.errors import PlannerError
from planner.output.joint_plot import joint_plot_size, read_trajectory, write_joint_plot

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, "not a PNG file"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def timed() -> dict:
    return with_trajectory(demo_result(), duration=4.0, samples=161)


def test_joint_plot_is_written(timed: dict, tmp_path: Path) -> None:
    out = write_joint_plot(timed, tmp_path / "figures" / "joints.png")
    assert out == tmp_path / "figures" / "joints.png" and out.is_file()
    assert _png_size(out) == joint_plot_size(2) == (1100, 660)
    assert [p.name for p in out.parent.iterdir()] == ["joints.png"]  # no temporary left


def test_joint_plot_draws_the_data(timed: dict, tmp_path: Path) -> None:
    """The figure holds every joint's curve and its dashed limits (checked on the axes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = []
    real_close = plt.close
    plt.close = lambda fig=None: figures.append(fig)  # keep the figure to inspect it
    try:
        write_joint_plot(timed, tmp_path / "j.png")
    finally:
        plt.close = real_close
    (fig,) = figures
    axes = fig.axes
    assert len(axes) == 4  # two arms, positions and velocities
    traj = read_trajectory(timed)
    for k in range(2):
        ax_q, ax_v = axes[2 * k], axes[2 * k + 1]
        solid = [ln for ln in ax_q.get_lines() if ln.get_linestyle() == "-"]
        dashed = [ln for ln in ax_q.get_lines() if ln.get_linestyle() == "--"]
        assert len(solid) == 6 and len(dashed) == 12  # six joints, two position limits each
        np.testing.assert_allclose(solid[2].get_ydata(), traj.q[k][:, 2])
        np.testing.assert_allclose(solid[2].get_xdata(), traj.t)
        vel = [ln for ln in ax_v.get_lines() if ln.get_linestyle() == "-"]
        np.testing.assert_allclose(vel[0].get_ydata(), traj.qd[k][:, 0])
        vlim = sorted({round(float(ln.get_ydata()[0]), 9)
                       for ln in ax_v.get_lines() if ln.get_linestyle() == "--"})
        assert vlim == [-3.0, 3.0]  # limits.velocity of the result
        assert ax_v.get_ylabel() == "velocity [rad/s]" and ax_q.get_xlabel() == "time [s]"
    real_close(fig)


def test_joint_plot_without_velocity_limits_or_qd(timed: dict, tmp_path: Path) -> None:
    res = copy.deepcopy(timed)
    for entry in res["robots"]:
        del entry["limits"]
        del entry["trajectory"]["qd"]
    out = write_joint_plot(res, tmp_path / "j.png")
    assert _png_size(out) == joint_plot_size(2)


def test_no_trajectory_is_a_planner_error(tmp_path: Path) -> None:
    with pytest.raises(PlannerError, match="no trajectory"):
        write_joint_plot(demo_result(), tmp_path / "j.png")
    failed = demo_result()
    failed["status"] = "failed"
    with pytest.raises(PlannerError, match="'failed'.*no trajectory"):
        write_joint_plot(failed, tmp_path / "j.png")
    assert not (tmp_path / "j.png").exists()


def test_malformed_trajectory_is_a_planner_error(timed: dict, tmp_path: Path) -> None:
    bad = copy.deepcopy(timed)
    bad["robots"][1]["trajectory"]["qd"] = [[0.0]]
    with pytest.raises(PlannerError, match="qd has shape"):
        write_joint_plot(bad, tmp_path / "j.png")
    bad = copy.deepcopy(timed)
    traj = bad["robots"][0]["trajectory"]
    for key in ("q", "qd", "qdd"):
        traj[key] = [row[:5] for row in traj[key]]
    del bad["robots"][0]["limits"]
    with pytest.raises(PlannerError, match="5 joints"):
        write_joint_plot(bad, tmp_path / "j.png")


def test_interrupted_write_keeps_the_old_plot(timed: dict, tmp_path: Path, monkeypatch) -> None:
    import planner.files

    target = write_joint_plot(timed, tmp_path / "j.png")
    old = target.read_bytes()

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(planner.files.os, "replace", interrupted)
    other = copy.deepcopy(timed)
    other["scenario"] = "another"
    with pytest.raises(KeyboardInterrupt):
        write_joint_plot(other, target)
    assert [p.name for p in tmp_path.iterdir()] == ["j.png"]
    assert target.read_bytes() == old
