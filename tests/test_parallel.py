"""Row-parallel compiled loops (robots.parallel): the threaded results are the serial ones.

Every compiled loop writes row i of its outputs from row i of its inputs
only, so cutting a batch into chunks on several threads must give the
one-thread result bit for bit. The oracle is the same call with
``SSVPLAN_THREADS=1``; three threads are forced so the chunks interleave even
on a one-processor machine.
"""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
import pytest

from planner.cspace.motions import check_motions, margin_rates, node_margins
from planner.ssv import Rectangle, Sphere
from planner.world import Obstacles, arm_bodies
from robots import RobotError, load_robot, pose_from_xyz_rpy
from robots.parallel import (
    THREADS_ENV,
    env_values,
    for_each,
    for_row_chunks,
    thread_count,
    threads,
)

OBSTACLES = Obstacles([
    Sphere([-0.2, 0.3, 1.0], 0.025), Sphere([0.1, 0.25, 0.8], 0.025),
    Rectangle.from_block([0.0, 0.35, 0.95], np.eye(3), [0.05, 0.025, 0.005]),
])


def _serial_and_threaded(monkeypatch: pytest.MonkeyPatch, fn, kernels: bool = True):
    if kernels:
        pytest.importorskip("numba")
        monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    monkeypatch.setenv(THREADS_ENV, "1")
    one = fn()
    monkeypatch.setenv(THREADS_ENV, "3")
    return one, fn()


@pytest.mark.parametrize(("n", "min_rows"), [(0, 4), (1, 4), (7, 4), (8, 4), (1000, 4),
                                             (1001, 256), (5000, 1)])
def test_chunks_cover_every_row_once(monkeypatch: pytest.MonkeyPatch, n: int,
                                     min_rows: int) -> None:
    monkeypatch.setenv(THREADS_ENV, "3")
    seen = np.zeros(n, dtype=np.int64)
    lock = threading.Lock()
    names = set()

    def run(lo: int, hi: int) -> None:
        assert 0 <= lo < hi <= n or n == 0
        with lock:
            seen[lo:hi] += 1
            names.add(threading.current_thread().name)

    for_row_chunks(n, run, min_rows=min_rows)
    assert np.all(seen == 1)
    if n < 2 * min_rows:  # small batches stay in the calling thread
        assert names <= {threading.current_thread().name}


def test_a_pool_thread_takes_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    """The first two chunks wait for each other: only two threads get both through."""
    monkeypatch.setenv(THREADS_ENV, "2")
    meet = threading.Barrier(2, timeout=20)
    names = []

    def run(lo: int, hi: int) -> None:
        names.append(threading.current_thread().name)
        if lo < 2 * 100:  # the first two chunks (100 rows each)
            meet.wait()

    for_row_chunks(3000, run, min_rows=100)
    assert threading.current_thread().name in names
    assert any(n.startswith("ssvplan-rows") for n in names)


def test_a_bad_thread_setting_is_refused_on_any_batch(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(THREADS_ENV, "lots")
    with pytest.raises(RobotError, match="SSVPLAN_THREADS"):
        for_row_chunks(3, lambda lo, hi: None)


def test_the_planner_refuses_a_bad_thread_setting_in_its_own_family(
        monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("numba")
    from planner.errors import PlannerError
    from planner.ssv.batch import kernel_backend

    monkeypatch.setenv("SSVPLAN_KERNELS", "auto")
    monkeypatch.setenv(THREADS_ENV, "0")
    with pytest.raises(PlannerError, match="SSVPLAN_THREADS must be a positive integer"):
        kernel_backend()
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")  # no compiled loop, no threads to set
    assert kernel_backend() == "numpy"


def test_a_failing_chunk_raises_in_the_caller(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(THREADS_ENV, "2")

    def run(lo: int, hi: int) -> None:
        if lo <= 700 < hi:
            raise ValueError("chunk failed")

    with pytest.raises(ValueError, match="chunk failed"):
        for_row_chunks(2000, run, min_rows=100)
    done = []  # the pool still works afterwards
    for_row_chunks(2000, lambda lo, hi: done.append(hi - lo), min_rows=100)
    assert sum(done) == 2000


def test_an_interrupt_stops_new_chunks_and_reaches_the_caller(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C in the calling thread between chunks (while it takes the next one, outside
    any chunk): no chunk starts after it, and it reaches the caller."""
    import types

    import robots.parallel as par

    monkeypatch.setenv(THREADS_ENV, "2")
    caller = threading.current_thread()
    entries = []

    class InterruptedLock:
        """The chunk queue's lock; the caller's second turn at it is interrupted."""

        def __init__(self) -> None:
            self._lock = threading.Lock()

        def __enter__(self):
            if threading.current_thread() is caller:
                entries.append(1)
                if len(entries) == 2:
                    raise KeyboardInterrupt
            return self._lock.__enter__()

        def __exit__(self, *exc):
            return self._lock.__exit__(*exc)

    fake = types.SimpleNamespace(Lock=InterruptedLock, current_thread=threading.current_thread)
    monkeypatch.setattr(par, "threading", fake)
    started = []
    helper_in = threading.Event()

    def run(lo: int, hi: int) -> None:
        started.append(lo)
        if threading.current_thread() is caller:
            helper_in.wait(5.0)  # (a loaded machine may start the helper late)
        else:
            helper_in.set()
        time.sleep(0.002)

    with pytest.raises(KeyboardInterrupt):
        for_row_chunks(64_000, run, min_rows=100)
    # 64,000 rows on two threads: 32 chunks of 2,000; the caller ran one, the helper was
    # inside one or two when the interrupt came, and no other started (without the stop
    # check the helper would run all the rest)
    assert 2 <= len(started) <= 4


def test_a_chunk_that_cuts_a_batch_runs_it_itself(monkeypatch: pytest.MonkeyPatch) -> None:
    """No deadlock: a chunk on a pool thread runs its inner batch serially."""
    monkeypatch.setenv(THREADS_ENV, "2")
    total = []
    lock = threading.Lock()

    def inner(lo: int, hi: int) -> None:
        with lock:
            total.append(hi - lo)

    for_row_chunks(4000, lambda lo, hi: for_row_chunks(1000, inner, min_rows=10), min_rows=500)
    assert sum(total) == 4 * 1000 * 2  # every outer chunk ran its whole inner batch


def test_thread_count_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(THREADS_ENV, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # as Ray sets it for a one-CPU task
    assert thread_count() == 1
    monkeypatch.setenv("OMP_NUM_THREADS", "4,2")
    assert thread_count() == 4
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert 1 <= thread_count() <= 8
    monkeypatch.setenv(THREADS_ENV, "2")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert thread_count() == 2  # ours wins
    for bad in ("0", "-1", "two", "1.5", "1_0", "\u00b2"):
        monkeypatch.setenv(THREADS_ENV, bad)
        with pytest.raises(RobotError, match="SSVPLAN_THREADS must be a positive integer"):
            thread_count()


def test_env_values_are_what_os_environ_holds(monkeypatch: pytest.MonkeyPatch) -> None:
    """The fast read of the settings sees every change made through os.environ at once,
    set or unset, non-ASCII too; decoded, the values are os.environ's."""
    names = ("SSVPLAN_TEST_A", "SSVPLAN_TEST_B")
    for a, b in (("3", None), (None, "x y"), ("\u00e9t\u00e9", "2"), (None, None)):
        for name, value in zip(names, (a, b), strict=True):
            if value is None:
                monkeypatch.delenv(name, raising=False)
            else:
                monkeypatch.setenv(name, value)
        got = env_values(*names)
        want = tuple(os.environ.get(n) for n in names)
        assert tuple(None if v is None else os.fsdecode(v) for v in got) == want
    os.environ["SSVPLAN_TEST_A"] = "7"  # (not through monkeypatch)
    try:
        assert os.fsdecode(env_values("SSVPLAN_TEST_A")[0]) == "7"
    finally:
        del os.environ["SSVPLAN_TEST_A"]
    assert env_values("SSVPLAN_TEST_A") == (None,)


def test_kept_answers_follow_the_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    """thread_count and kernel_backend keep their answer per setting: a change is seen
    on the next call, and a bad setting is refused on every call, not once."""
    pytest.importorskip("numba")
    from planner.errors import PlannerError
    from planner.ssv.batch import kernel_backend

    monkeypatch.delenv("SSVPLAN_KERNELS", raising=False)
    for n in ("3", "1", "3"):
        monkeypatch.setenv(THREADS_ENV, n)
        assert thread_count() == int(n) and kernel_backend() == "numba"
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    assert kernel_backend() == "numpy"
    monkeypatch.setenv("SSVPLAN_KERNELS", "cuda")
    for _ in range(2):
        with pytest.raises(PlannerError, match="SSVPLAN_KERNELS must be"):
            kernel_backend()
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    assert kernel_backend() == "numba"
    monkeypatch.setenv(THREADS_ENV, "none")
    for _ in range(2):
        with pytest.raises(PlannerError, match="SSVPLAN_THREADS"):
            kernel_backend()
        with pytest.raises(RobotError, match="SSVPLAN_THREADS"):
            thread_count()


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_forked_child_gets_a_pool_of_its_own(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(THREADS_ENV, "2")
    for_row_chunks(1000, lambda lo, hi: None, min_rows=10)  # the parent's pool exists
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # child: must not wait forever on the parent's threads
        code = 1
        try:
            rows = []
            for_row_chunks(1000, lambda lo, hi: rows.append(hi - lo), min_rows=10)
            os.write(write, str(sum(rows)).encode())
            code = 0
        finally:
            os._exit(code)
    os.close(write)
    deadline = time.monotonic() + 60
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > deadline:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
            pytest.fail("the forked child hung on the parent's pool")
        time.sleep(0.01)
    assert os.WEXITSTATUS(status) == 0
    assert os.read(read, 64) == b"1000"


def _arm(name: str):
    return load_robot(name, base=pose_from_xyz_rpy([0.1, 0.2, 0.3], [math.pi, 0.2, 0.1]))


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5"])
def test_kernels_on_threads_equal_one_thread(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """Distances, rates, certificate (decisions, first hits, sample counts) and IK."""
    arm = _arm(name)
    bodies = arm_bodies(arm, "capsules")
    rng = np.random.default_rng(3)
    q0 = rng.uniform(arm.chain.lower, arm.chain.upper, size=(4000, arm.nq))
    q1 = q0 + rng.normal(size=q0.shape) * rng.choice([0.01, 0.1, 0.5], size=(4000, 1))
    fused = bodies.compiled(OBSTACLES)

    def everything():
        m0 = node_margins(bodies, q0, OBSTACLES, 0.005)
        m1 = node_margins(bodies, q1, OBSTACLES, 0.005)
        rate = margin_rates(bodies, q0, q1)
        below = bodies.refine_below if bodies.refined else -math.inf  # as check_motions
        cert = fused.certify(q0, q1, m0, m1, rate, 0.005, 10, below)
        free = check_motions(bodies, q0, q1, OBSTACLES, 0.005)
        rot, pos = arm.chain.frame_poses(q1, arm.ee_joint, arm.ee_placement)
        ik = arm.chain.ik(arm.ee_joint, arm.ee_placement, pos, q0, target_rotation=rot,
                          tolerance=1e-10, max_iterations=60)
        return [m0, m1, rate, bodies.place(q0)[0], *cert, free, ik.q, ik.success]

    one, three = _serial_and_threaded(monkeypatch, everything)
    assert 0 < one[4].sum() < len(q0)  # both certificate outcomes occur
    if name == "ur5":  # mesh-refined self pairs: some motions go back to NumPy
        assert one[7].any()
    for a, b in zip(one, three, strict=True):
        assert np.array_equal(a, b, equal_nan=True)


def test_pair_certificate_on_threads_equals_one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    from planner.coordination.prioritised import motions_free

    arm_a = load_robot("ur5", base=pose_from_xyz_rpy([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]))
    arm_b = load_robot("ur5", base=pose_from_xyz_rpy([0.7, 0.1, 0.0], [0.0, 0.0, math.pi]))
    ba, bb = arm_bodies(arm_a, "capsules"), arm_bodies(arm_b, "capsules")
    rng = np.random.default_rng(5)
    a0 = rng.uniform(arm_a.chain.lower, arm_a.chain.upper, size=(3000, 6))
    b0 = rng.uniform(arm_b.chain.lower, arm_b.chain.upper, size=(3000, 6))
    a1, b1 = a0 + rng.normal(size=a0.shape) * 0.2, b0 + rng.normal(size=b0.shape) * 0.2
    one, three = _serial_and_threaded(
        monkeypatch, lambda: motions_free(ba, a0, a1, bb, b0, b1, 0.005))
    assert 0 < one.sum() < len(one)
    assert np.array_equal(one, three)


def test_cspace_on_threads_equals_one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    from planner.cspace import build_cspace
    from planner.world.grid import Grid

    arm = load_robot("six_axis_arm_tool", base=pose_from_xyz_rpy([0, 0, 0], [math.pi, 0, 0]))
    seed = np.radians([180.4, 85.5, -70.1, -127.5, -84.9, -91.5])
    q_start = arm.ik([-0.403946, 0.0760782, 1.27503], seed=seed, restarts=0).q
    grid = Grid((-0.6, -0.2, 0.5), (0.6, 0.6, 1.4), 0.06)

    def build():
        cs = build_cspace(arm, grid, OBSTACLES, q_start)
        return cs.to_arrays()

    one, three = _serial_and_threaded(monkeypatch, build)
    assert one["nodes"].shape[0] > 1000
    for key in one:
        assert np.array_equal(one[key], three[key]), key


def test_control_a_loop_that_reads_other_rows_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    """Negative control: the one-thread oracle detects a loop whose rows are not independent.

    A running sum restarts at every chunk, so cutting the batch changes it; the
    comparison the tests above make must see that.
    """
    x = np.random.default_rng(0).normal(size=5000)

    def running_sum() -> np.ndarray:
        out = np.empty_like(x)

        def run(lo: int, hi: int) -> None:
            out[lo:hi] = np.cumsum(x[lo:hi])  # depends on where the chunk starts

        for_row_chunks(len(x), run)
        return out

    one, three = _serial_and_threaded(monkeypatch, running_sum, kernels=False)
    assert not np.array_equal(one, three)


def test_threads_sets_the_count_for_a_block_only(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(THREADS_ENV, raising=False)
    with threads(1):
        assert thread_count() == 1
    assert THREADS_ENV not in os.environ
    monkeypatch.setenv(THREADS_ENV, "3")
    with pytest.raises(ValueError), threads(1):
        assert thread_count() == 1
        raise ValueError("inside")
    assert os.environ[THREADS_ENV] == "3"


def test_for_each_runs_every_task_once_and_side_by_side(monkeypatch: pytest.MonkeyPatch) -> None:
    """Two tasks that wait for each other: only two threads at once get both through."""
    monkeypatch.setenv(THREADS_ENV, "2")
    meet = threading.Barrier(2, timeout=20)
    ran = []

    def task(i: int) -> None:
        ran.append((i, threading.current_thread().name))
        if i < 2:
            meet.wait()

    for_each(5, task)
    assert sorted(i for i, _ in ran) == [0, 1, 2, 3, 4]
    assert len({name for _, name in ran}) == 2
    monkeypatch.setenv(THREADS_ENV, "1")  # one thread: in order, in the caller
    ran.clear()
    for_each(3, lambda i: ran.append((i, threading.current_thread().name)))
    assert ran == [(i, threading.current_thread().name) for i in range(3)]


def test_a_task_batch_runs_in_its_own_thread_on_either_side(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Each of two tasks cuts a batch, then waits for the other task.

    The pool's one thread is busy with the other task, so a batch of the task in
    the calling thread must run there, as one in a pool thread does: handing a
    chunk to the pool would wait for the other task, which waits at the barrier
    for this one (the barrier's timeout then breaks it, and the test fails).
    """
    monkeypatch.setenv(THREADS_ENV, "2")
    meet = threading.Barrier(2, timeout=10)
    seen: dict[int, set[str]] = {0: set(), 1: set()}
    owner: dict[int, str] = {}

    def task(i: int) -> None:
        owner[i] = threading.current_thread().name

        def inner(lo: int, hi: int) -> None:
            seen[i].add(threading.current_thread().name)

        for_row_chunks(4000, inner, min_rows=10)
        meet.wait()

    for_each(2, task)
    assert owner[0] != owner[1]
    assert seen == {0: {owner[0]}, 1: {owner[1]}}
    again = threading.Barrier(2, timeout=20)  # outside the tasks, batches are cut again

    def run(lo: int, hi: int) -> None:
        if lo < 2 * 100:  # the first two chunks wait for each other
            again.wait()

    for_row_chunks(3000, run, min_rows=100)


def test_for_each_raises_a_failing_task_and_starts_no_more(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(THREADS_ENV, "1")
    ran = []

    def task(i: int) -> None:
        ran.append(i)
        if i == 1:
            raise ValueError("task 1 failed")

    with pytest.raises(ValueError, match="task 1 failed"):
        for_each(4, task)
    assert ran == [0, 1]


def test_for_each_on_two_threads_raises_a_failing_task(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(THREADS_ENV, "2")

    def task(i: int) -> None:
        if i == 1:
            raise ValueError("task 1 failed")

    with pytest.raises(ValueError, match="task 1 failed"):
        for_each(6, task)
    done = []  # the pool still works afterwards
    for_each(4, done.append)
    assert sorted(done) == [0, 1, 2, 3]
