"""``auto``'s prioritised method run ahead in a forked child (planner.coordination.ahead).

The oracle is the same plan with the run ahead turned off (``SSVPLAN_AHEAD=0``):
the same method, paths, nodes, Table II counters, dependencies, and the same
log lines and progress calls in the same order. ur5_panda is the cell whose
``auto`` plan reaches the prioritised method after 20 paper episodes and 7
schedule episodes. The child really ran (its pid is written to a file, and a
child that changes its answer changes the plan: the comparison can fail), and
every way the child can fail (it raises, warns, dies, stalls) gives the plan
computed in this process.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from planner.coordination import ahead, phases, plan, prepare_cell
from planner.world.scenario import load_scenario

SCENARIOS = Path(__file__).parent / "scenarios"

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or not hasattr(os, "fork"),
                                reason="the run ahead needs Linux's fork")


@pytest.fixture(scope="module")
def ur5_panda():
    scn = load_scenario(SCENARIOS / "ur5_panda.toml")
    return scn, prepare_cell(scn)


@pytest.fixture(autouse=True)
def _two_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    """The run ahead on, whatever the machine (it needs two threads) or the caller's setting."""
    monkeypatch.setenv("SSVPLAN_THREADS", "2")
    monkeypatch.delenv(ahead.AHEAD_ENV, raising=False)


def planned(scn, cell, **kw):
    calls: list = []
    res = plan(scn, "lpa", cell=cell, coordination="auto", log=lambda s: calls.append(("log", s)),
               progress=lambda *a: calls.append(("progress", a)), **kw)
    return res, calls


def digest(res, calls) -> tuple:
    arms = tuple((a.path.q.tobytes(), a.path.nodes, np.asarray(a.path.waypoints).tobytes(),
                  a.path.length,
                  tuple(sorted(a.metrics.items())), a.uncoordinated.q.tobytes())
                 for a in res.arms)
    return (res.status, res.coordination, res.episodes, res.makespan_ticks, res.dependencies,
            res.delay_robust, res.nominal_satisfies_dependencies, res.failure, arms,
            tuple(calls))


@pytest.fixture(scope="module")
def serial(ur5_panda):
    scn, cell = ur5_panda
    mp = pytest.MonkeyPatch()
    mp.setenv(ahead.AHEAD_ENV, "0")
    try:
        res, calls = planned(scn, cell)
    finally:
        mp.undo()
    assert res.coordination == "prioritised"
    assert sum(c[0] == "log" and c[1].startswith("episode") for c in calls) == 20
    return digest(res, calls)


class _Spy:
    """Counts the runs ahead started and which of them delivered a result."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.started = 0
        self.delivered: list[bool] = []
        real_init, real_result = ahead.Ahead.__init__, ahead.Ahead.result
        spy = self

        def init(self, work):
            spy.started += 1
            real_init(self, work)

        def result(self):
            got = real_result(self)
            spy.delivered.append(got is not None)
            return got

        monkeypatch.setattr(ahead.Ahead, "__init__", init)
        monkeypatch.setattr(ahead.Ahead, "result", result)


def in_child_only(monkeypatch: pytest.MonkeyPatch, then) -> list[int]:
    """Wrap the prioritised method: ``then(real, *args)`` in a child, the real one here."""
    me = os.getpid()
    here: list[int] = []
    real = phases.prioritised_method

    def method(*args):
        if os.getpid() != me:
            return then(real, *args)
        here.append(1)
        return real(*args)

    monkeypatch.setattr(phases, "prioritised_method", method)
    return here


def test_the_plan_run_ahead_is_the_plan_computed_here(ur5_panda, serial, tmp_path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    scn, cell = ur5_panda
    spy = _Spy(monkeypatch)
    pid_file = tmp_path / "pid"

    def record(real, *args):
        pid_file.write_text(str(os.getpid()))
        return real(*args)

    here = in_child_only(monkeypatch, record)
    res, calls = planned(scn, cell)
    assert spy.started == 1 and spy.delivered == [True] and not here
    assert int(pid_file.read_text()) != os.getpid()  # computed in another process
    assert digest(res, calls) == serial


def test_a_child_that_answers_otherwise_changes_the_plan(ur5_panda, serial,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """Negative control: the plan is the child's (a child that counts one order more shows
    in the result), so the comparison above would catch a child that computes otherwise."""
    scn, cell = ur5_panda

    def off_by_one(real, *args):
        timed, paths, attempts, failure = real(*args)
        return timed, paths, attempts + 1, failure

    in_child_only(monkeypatch, off_by_one)
    res, calls = planned(scn, cell)
    assert digest(res, calls) != serial
    assert res.episodes == serial[2] + 1


@pytest.mark.parametrize("how", ["raises", "warns", "dies", "unpicklable"])
def test_a_failed_child_leaves_the_method_to_this_process(ur5_panda, serial, how: str,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    scn, cell = ur5_panda
    spy = _Spy(monkeypatch)

    def fail(real, *args):
        out = real(*args)
        if how == "raises":
            raise RuntimeError("child")
        if how == "warns":
            warnings.warn("a warning the parent would show", RuntimeWarning, stacklevel=1)
        if how == "dies":
            os._exit(3)
        if how == "unpicklable":
            return (*out[:3], threading.Lock())
        return out

    here = in_child_only(monkeypatch, fail)
    res, calls = planned(scn, cell)
    assert spy.started == 1 and spy.delivered == [False] and here == [1]
    assert digest(res, calls) == serial


def test_a_stalled_child_is_killed_and_the_method_computed_here(
        ur5_panda, serial, monkeypatch: pytest.MonkeyPatch) -> None:
    """A child whose processor time stands still (a deadlock: here a long sleep) is given up
    after STALL_S; the plan is the one computed here."""
    scn, cell = ur5_panda
    monkeypatch.setattr(ahead, "STALL_S", 0.6)
    spy = _Spy(monkeypatch)
    children: list[int] = []
    real_init = ahead.Ahead.__init__

    def init(self, work):
        real_init(self, work)
        children.append(self.pid)

    monkeypatch.setattr(ahead.Ahead, "__init__", init)
    here = in_child_only(monkeypatch, lambda real, *a: time.sleep(600))
    t0 = time.monotonic()
    res, calls = planned(scn, cell)
    assert time.monotonic() - t0 < 60
    assert spy.delivered == [False] and here == [1]
    assert digest(res, calls) == serial
    _gone(children[0])


def _gone(pid: int) -> None:
    """The child was killed and reaped (no zombie left) within a few seconds."""
    deadline = time.monotonic() + 10
    while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not Path(f"/proc/{pid}").exists()


def test_a_child_not_needed_is_killed(monkeypatch: pytest.MonkeyPatch) -> None:
    """Example 1's paper plan takes 5 episodes: with the run ahead started at the first, the
    plan is the paper's as without it, and the child is killed and reaped."""
    scn = load_scenario("example1")
    cell = prepare_cell(scn)
    monkeypatch.setenv(ahead.AHEAD_ENV, "0")
    want = digest(*planned(scn, cell))
    monkeypatch.delenv(ahead.AHEAD_ENV)
    monkeypatch.setattr(ahead, "AFTER_EPISODES", 1)
    spy = _Spy(monkeypatch)
    children: list[int] = []
    real_init = ahead.Ahead.__init__

    def init(self, work):
        real_init(self, work)
        children.append(self.pid)

    monkeypatch.setattr(ahead.Ahead, "__init__", init)
    got = digest(*planned(scn, cell))
    assert got == want and got[1] == "paper"
    assert spy.started == 1 and spy.delivered == [] and len(children) == 1
    _gone(children[0])


def test_the_cells_that_do_not_struggle_never_fork(monkeypatch: pytest.MonkeyPatch) -> None:
    """Plans the paper's method finds in fewer than AFTER_EPISODES episodes, or the schedule
    method in fewer than AFTER_SCHEDULE_EPISODES replans, never fork; lazy Cspaces never."""
    spy = _Spy(monkeypatch)
    for name in ("table4", "cross_wait"):
        scn = load_scenario(SCENARIOS / f"{name}.toml")
        planned(scn, prepare_cell(scn))
    assert spy.started == 0
    scn = load_scenario(SCENARIOS / "ur5_panda.toml")
    lazy = dataclasses.replace(scn, planner=dataclasses.replace(scn.planner, cspace="lazy"))
    res, _ = planned(lazy, prepare_cell(lazy))
    assert res.coordination == "prioritised" and spy.started == 0


@pytest.mark.parametrize(("env", "value", "on"), [
    (ahead.AHEAD_ENV, "0", False), (ahead.AHEAD_ENV, "off", False),
    (ahead.AHEAD_ENV, " NO ", False), (ahead.AHEAD_ENV, "1", True), (ahead.AHEAD_ENV, "", True),
    ("SSVPLAN_THREADS", "1", False),
])
def test_who_may_run_ahead(monkeypatch: pytest.MonkeyPatch, env: str, value: str,
                           on: bool) -> None:
    monkeypatch.setenv(env, value)
    assert ahead.enabled() is (on and sys.platform.startswith("linux"))


def test_turned_off_the_plan_never_forks(ur5_panda, serial,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    scn, cell = ur5_panda
    spy = _Spy(monkeypatch)
    monkeypatch.setenv("SSVPLAN_THREADS", "1")  # (one processor: no second process either)
    assert digest(*planned(scn, cell)) == serial and spy.started == 0


def test_recorded_calls_replay_in_order() -> None:
    rec = ahead.Recorder()
    rec.log("a")
    rec.progress("x", 1, 4)
    rec.log("b")
    seen: list = []
    ahead.Recorder.replay(rec.calls, lambda s: seen.append(s), lambda *a: seen.append(a))
    assert seen == ["a", ("x", 1, 4), "b"]
    ahead.Recorder.replay(rec.calls, None, None)  # (no callbacks: nothing to call)


def test_numpy_result_survives_the_pipe() -> None:
    """A result larger than a pipe's buffer comes back whole."""
    big = np.arange(300_000, dtype=np.float64)
    got = ahead.Ahead(lambda rec: (rec.log("x"), big * 2)[1]).result()
    assert got is not None
    value, calls = got
    assert np.array_equal(value, big * 2) and calls == [("log", ("x",))]


def test_a_child_that_works_long_is_waited_for(ur5_panda, serial,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """Control of the stall rule: a child busy for longer than STALL_S (its processor time
    moving) is waited for, and its plan used."""
    scn, cell = ur5_panda
    monkeypatch.setattr(ahead, "STALL_S", 0.3)
    spy = _Spy(monkeypatch)

    def busy(real, *args):
        end = time.monotonic() + 1.2
        while time.monotonic() < end:
            pass
        return real(*args)

    here = in_child_only(monkeypatch, busy)
    res, calls = planned(scn, cell)
    assert spy.delivered == [True] and not here
    assert digest(res, calls) == serial


def test_no_run_ahead_from_another_thread() -> None:
    got: list[bool] = []
    t = threading.Thread(target=lambda: got.append(ahead.enabled()))
    t.start()
    t.join()
    assert got == [False] and ahead.enabled() is sys.platform.startswith("linux")
