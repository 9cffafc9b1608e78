"""The arms' Cspaces built side by side (``prepare_cell``): the same Cspaces, the same errors.

``_build_cspaces`` hands the full builds of a cell's arms to the threads of
:mod:`robots.parallel`, one arm each. The oracle is the build one arm after
the other (``SSVPLAN_THREADS=1``); a barrier shows the builds really run at
once, and a failing arm shows the error is the first arm's in the
scenario's order, not the first to fail in time.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

import planner.coordination.cell as cellmod
from planner.coordination import prepare_cell
from planner.errors import PlannerError
from planner.world.scenario import load_scenario
from robots.parallel import THREADS_ENV

CROSS = Path(__file__).parent / "scenarios" / "cross_wait.toml"


def _arrays(cell) -> list[dict[str, np.ndarray]]:
    return [a.cspace.to_arrays() for a in cell.arms]


def _same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def _arm_of(scn, robot) -> int:
    """The scenario index of the arm at this base."""
    base = robot.base[:3, 3]
    return next(i for i, r in enumerate(scn.robots) if np.allclose(r.base_xyz, base))


def test_side_by_side_builds_equal_builds_one_by_one(monkeypatch: pytest.MonkeyPatch) -> None:
    scn = load_scenario(CROSS)
    monkeypatch.setenv(THREADS_ENV, "1")
    one = _arrays(prepare_cell(scn))
    monkeypatch.setenv(THREADS_ENV, "2")
    two = _arrays(prepare_cell(scn))
    assert all(_same(a, b) for a, b in zip(one, two, strict=True))
    # the comparison sees a different Cspace: the other arm's
    assert not _same(one[0], two[1]) and not _same(one[1], two[0])


def test_the_builds_run_at_once_and_report_one_bar(monkeypatch: pytest.MonkeyPatch) -> None:
    """Each build waits for the other at a barrier: one after the other would break it."""
    scn = load_scenario(CROSS)
    monkeypatch.setenv(THREADS_ENV, "2")
    meet = threading.Barrier(2, timeout=20)
    real = cellmod.build_cspace

    def build(robot, *args, **kwargs):
        meet.wait()
        return real(robot, *args, **kwargs)

    monkeypatch.setattr(cellmod, "build_cspace", build)
    calls = []
    cell = prepare_cell(scn, progress=lambda label, done, total: calls.append((label, done,
                                                                                 total)))
    assert len(cell.arms) == 2
    assert {label for label, _, _ in calls} == {"Cspace R1, R2"}
    done = [d for _, d, _ in calls]
    assert done == sorted(done)  # the sum only grows
    assert calls[-1][1] == sum(a.cspace.evaluated for a in cell.arms)
    assert calls[-1][2] == 2 * scn.grid.size


@pytest.mark.parametrize("threads", ["1", "2"])
def test_the_error_is_the_first_arms(monkeypatch: pytest.MonkeyPatch, threads: str) -> None:
    """R2 fails at once; R1 fails only after R2 has: R1's error is the one raised."""
    scn = load_scenario(CROSS)
    monkeypatch.setenv(THREADS_ENV, threads)
    second_failed = threading.Event()

    def build(robot, *args, **kwargs):
        if _arm_of(scn, robot) == 1:
            second_failed.set()
            raise PlannerError("R2 failed")
        second_failed.wait(timeout=5)  # (one thread: R1 runs first and does not wait long)
        raise PlannerError("R1 failed")

    monkeypatch.setattr(cellmod, "build_cspace", build)
    with pytest.raises(PlannerError, match="R1 failed"):
        prepare_cell(scn)


def test_arms_after_a_failed_one_are_not_built(monkeypatch: pytest.MonkeyPatch) -> None:
    """table4 on two threads: R2 fails at once; R3 and R4 (after it) are never built, R1
    (before it) is, and R2's error is raised."""
    scn = load_scenario(Path(__file__).parent / "scenarios" / "table4.toml")
    monkeypatch.setenv(THREADS_ENV, "2")
    real = cellmod.build_cspace
    started = []

    def build(robot, *args, **kwargs):
        arm = _arm_of(scn, robot)
        started.append(arm)
        if arm == 1:
            raise PlannerError("R2 failed")
        return real(robot, *args, **kwargs)

    monkeypatch.setattr(cellmod, "build_cspace", build)
    with pytest.raises(PlannerError, match="R2 failed"):
        prepare_cell(scn)
    assert sorted(started) == [0, 1]


def test_a_build_running_when_an_earlier_arm_fails_stops_at_its_next_layer(
        monkeypatch: pytest.MonkeyPatch) -> None:
    scn = load_scenario(CROSS)
    monkeypatch.setenv(THREADS_ENV, "2")
    second_running = threading.Event()
    stopped = []

    def build(robot, *args, progress=None, **kwargs):
        if _arm_of(scn, robot) == 1:  # layers until told to stop
            try:
                for layer in range(2000):
                    progress(layer, 2000)
                    second_running.set()
                    threading.Event().wait(0.005)
            except Exception as exc:
                stopped.append(type(exc).__name__)
                raise
            return None
        assert second_running.wait(timeout=20)
        raise PlannerError("R1 failed")

    monkeypatch.setattr(cellmod, "build_cspace", build)
    with pytest.raises(PlannerError, match="R1 failed"):
        prepare_cell(scn)
    assert stopped == ["_Stopped"]


def test_with_more_threads_than_builds_they_run_one_after_the_other(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Three threads, two arms: each build cuts its own batches among all the threads."""
    scn = load_scenario(CROSS)
    monkeypatch.setenv(THREADS_ENV, "3")
    real = cellmod.build_cspace
    seen = []

    def build(robot, *args, **kwargs):
        seen.append(threading.current_thread().name)
        return real(robot, *args, **kwargs)

    monkeypatch.setattr(cellmod, "build_cspace", build)
    prepare_cell(scn)
    assert seen == [threading.current_thread().name] * 2


def test_numpy_kernels_do_not_read_the_thread_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    scn = load_scenario(Path(__file__).parent / "scenarios" / "small.toml")
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    monkeypatch.setenv(THREADS_ENV, "lots")  # (only the compiled loops use threads)
    assert len(prepare_cell(scn).arms) == 2


def test_side_by_side_builds_through_a_cache(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    from planner.cspace.cache import CspaceCache

    scn = load_scenario(CROSS)
    monkeypatch.setenv(THREADS_ENV, "1")
    one = _arrays(prepare_cell(scn))
    monkeypatch.setenv(THREADS_ENV, "2")
    cache = CspaceCache(tmp_path)
    built = _arrays(prepare_cell(scn, cache=cache))
    again = _arrays(prepare_cell(scn, cache=cache))
    assert (cache.misses, cache.hits) == (2, 2)
    for a, b, c in zip(one, built, again, strict=True):
        assert _same(a, b) and _same(a, c)
