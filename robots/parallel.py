"""Row-parallel calls of compiled loops on a small, shared thread pool.

The compiled loops (:mod:`robots.compiled_ik`, :mod:`planner.ssv.compiled`)
release the GIL and treat every row of a batch on its own: row ``i`` of the
output depends only on row ``i`` of the inputs. So a batch can be cut into
contiguous chunks of rows, each written by whichever thread takes it, and the
result is the serial one bit for bit, whatever the number of threads and
however they interleave. Chunks are many and small (their cost varies a lot
from row to row: a motion's bisection may stop at once or go ten levels deep),
and the threads take them in turn, so neither thread idles while the other
has work.

``SSVPLAN_THREADS`` sets the number of threads; ``1`` runs every loop in the
calling thread. Unset, the convention of OpenMP programs holds: a positive
``OMP_NUM_THREADS`` (Ray sets it to a task's CPUs, so the workers of a sweep,
which already share the machine, take one thread each), else the processors
this process may run on, at most :data:`MAX_THREADS` (counted once per process
and setting). An exported
``SSVPLAN_THREADS`` reaches Ray's workers too (they inherit the environment),
so leave it unset, or set it to 1, for a sweep.

Only the loops that call :func:`for_row_chunks` are cut (the arm kernels of
:class:`planner.ssv.compiled.ChainCapsules` and the compiled IK); the single
SSV batch kernels run in the calling thread.
"""

from __future__ import annotations

import contextlib
import os
import re
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor

__all__ = ["MAX_THREADS", "MIN_ROWS", "THREADS_ENV", "env_values", "for_each",
           "for_row_chunks", "splits", "thread_count", "threads"]

#: The environment variable that sets the number of threads.
THREADS_ENV = "SSVPLAN_THREADS"

#: Threads used at most when ``SSVPLAN_THREADS`` is unset.
MAX_THREADS = 8

#: Smallest chunk worth a thread [rows]; a batch of fewer than twice this is not cut
#: (a chunk costs about 20 us of bookkeeping).
MIN_ROWS = 256

#: Chunks per thread: enough for the threads to even out uneven rows.
CHUNKS_PER_THREAD = 16

_PREFIX = "ssvplan-rows"
_POSITIVE = re.compile(r"[0-9]+")
_lock = threading.Lock()
#: Per thread: ``chunk`` is True while the thread runs a chunk of a cut batch.
_inside = threading.local()
_pool: ThreadPoolExecutor | None = None
_pool_key: tuple[int, int] = (0, 0)
#: thread_count's answers per setting: (SSVPLAN_THREADS, OMP_NUM_THREADS) -> threads.
_COUNTS: dict[tuple, int] = {}  # env_values(THREADS_ENV, OMP_NUM_THREADS) -> count


def _reset_after_fork() -> None:
    """In a forked child: the parent's pool has no threads here, and its lock may be held."""
    global _lock, _pool, _pool_key
    _lock = threading.Lock()
    _pool, _pool_key = None, (0, 0)
    _COUNTS.clear()  # (a child may be given other processors)


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_reset_after_fork)


def env_values(*names: str) -> tuple[str | bytes | None, ...]:
    """What ``os.environ`` holds for ``names`` now (None where unset), fast: a cache key.

    Every compiled call asks for its settings, so this reads them where
    ``os.environ`` keeps them (on POSIX, its dict of bytes, which every change made
    through ``os.environ`` updates) without ``os.environ.get``'s encoding and
    decoding: about 0.1 us a name against 0.7 us. The values are then the raw
    bytes; elsewhere (or without that dict) the strings of ``os.environ.get``.
    Decode with :func:`os.fsdecode`, which takes either.
    """
    data = getattr(os.environ, "_data", None)
    if _POSIX and type(data) is dict:
        get = data.get
        try:
            return tuple([get(_ENCODED[name]) for name in names])
        except KeyError:  # a name not asked for before
            for name in names:
                _ENCODED.setdefault(name, os.fsencode(name))
            return tuple([get(_ENCODED[name]) for name in names])
    return tuple([os.environ.get(name) for name in names])


_POSIX = os.name == "posix"
_ENCODED: dict[str, bytes] = {}  # name -> os.fsencode(name)


def thread_count() -> int:
    """Threads a batch may use: ``SSVPLAN_THREADS``, ``OMP_NUM_THREADS``, or the processors.

    Raises:
        RobotError: If ``SSVPLAN_THREADS`` is set but not a positive integer.
    """
    key = env_values(THREADS_ENV, "OMP_NUM_THREADS")
    hit = _COUNTS.get(key)  # (every compiled call asks: the setting's answer, kept)
    if hit is not None:
        return hit
    raw = (os.fsdecode(key[0]) if key[0] is not None else "").strip()
    if raw:
        if not _POSITIVE.fullmatch(raw) or int(raw) < 1:
            from robots.errors import RobotError

            raise RobotError(f"{THREADS_ENV} must be a positive integer (1: no threads), "
                             f"got {raw!r}")
        count = int(raw)
    else:
        omp = (os.fsdecode(key[1]) if key[1] is not None else "").split(",")[0].strip()
        if _POSITIVE.fullmatch(omp) and int(omp) > 0:  # anything else is OpenMP's business
            count = min(MAX_THREADS, int(omp))
        else:
            try:  # (the processors when first asked: a later change of affinity is not seen)
                usable = len(os.sched_getaffinity(0))
            except (AttributeError, OSError):  # not on Linux
                usable = os.cpu_count() or 1
            count = max(1, min(MAX_THREADS, usable))
    if len(_COUNTS) > 64:
        _COUNTS.clear()
    _COUNTS[key] = count
    return count


@contextlib.contextmanager
def threads(n: int) -> Iterator[None]:
    """``SSVPLAN_THREADS=n`` within the block (for side-by-side timings), as it was after."""
    before = os.environ.get(THREADS_ENV)
    os.environ[THREADS_ENV] = str(int(n))
    try:
        yield
    finally:
        if before is None:
            del os.environ[THREADS_ENV]
        else:
            os.environ[THREADS_ENV] = before


def _executor(n: int) -> ThreadPoolExecutor:
    """The shared pool of ``n`` threads (a new one after a fork or a change of ``n``)."""
    global _pool, _pool_key
    key = (os.getpid(), n)
    with _lock:
        if _pool is None or _pool_key != key:
            if _pool is not None and _pool_key[0] == key[0]:
                _pool.shutdown(wait=False)  # idle threads of the old size
            _pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix=_PREFIX)
            _pool_key = key
        return _pool


def splits() -> bool:
    """Whether :func:`for_row_chunks` called here would share a large batch among threads.

    False with one thread, and inside a chunk or a pool thread (a nested batch runs
    in the thread that asks for it).
    """
    return not (thread_count() == 1 or getattr(_inside, "chunk", False)
                or threading.current_thread().name.startswith(_PREFIX))


def for_row_chunks(n: int, run: Callable[[int, int], object], *,
                   min_rows: int = MIN_ROWS) -> None:
    """Call ``run(lo, hi)`` on chunks of rows that cover ``range(n)`` once each.

    ``run`` must write only rows ``lo:hi`` of its outputs and release the GIL
    for the work to overlap. The calling thread takes chunks too. With one
    thread, or fewer than ``2 * min_rows`` rows, it is one call ``run(0, n)``
    in the calling thread; so is a call from inside a chunk, in any thread (a
    nested batch runs in the thread that asks for it: the others are busy with
    the outer batch). If a chunk raises, or the caller is
    interrupted, no new chunk starts, and the first exception is raised here
    once the running chunks have finished.

    Args:
        n: Rows in the batch.
        run: The chunk's work.
        min_rows: Smallest chunk worth a thread.

    Raises:
        RobotError: If ``SSVPLAN_THREADS`` is not a positive integer (checked
            on every call, whatever the batch size).
    """
    threads = thread_count()
    if n < 2 * min_rows or not splits():
        run(0, n)
        return
    size = max(min_rows, -(-n // (threads * CHUNKS_PER_THREAD)))
    starts = range(0, n, size)
    turn = iter(starts)
    lock = threading.Lock()
    errors: list[BaseException] = []
    stop = False

    def work() -> None:
        while True:
            with lock:
                lo = None if (stop or errors) else next(turn, None)
            if lo is None:
                return
            before = getattr(_inside, "chunk", False)
            _inside.chunk = True
            try:
                run(lo, min(lo + size, n))
            except BaseException as err:  # re-raised by the caller below
                with lock:
                    errors.append(err)
            finally:
                _inside.chunk = before

    helpers: list[Future] = []
    try:
        try:
            pool = _executor(threads - 1)
            for _ in range(min(threads, len(starts)) - 1):
                helpers.append(pool.submit(work))
        except RuntimeError:  # the interpreter is shutting down: the caller does it all
            pass
        work()
    finally:
        stop = True  # an interrupt in the caller: the helpers start nothing new
        for h in helpers:
            h.exception()  # wait; work() records its own exceptions
    if errors:
        raise errors[0]


def for_each(n: int, task: Callable[[int], object]) -> None:
    """Call ``task(i)`` once for each ``i`` in ``range(n)``, the tasks shared among the threads.

    For a few independent tasks that each release the GIL for much of their
    work, such as one Cspace build per arm: each task's own batches then run
    in its thread (they are nested, see :func:`for_row_chunks`), and the
    threads work on different tasks at once. The tasks start in order; with
    one thread or one task they run one after another in the calling thread.
    Errors and interrupts as in :func:`for_row_chunks` (no task starts after
    one has failed).

    Args:
        n: Number of tasks.
        task: The work of task ``i``; it must not touch another task's data.

    Raises:
        RobotError: If ``SSVPLAN_THREADS`` is not a positive integer.
    """
    for_row_chunks(n, lambda lo, hi: [task(i) for i in range(lo, hi)], min_rows=1)
