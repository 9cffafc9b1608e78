"""A later method of ``auto``'s cascade run ahead, in a forked process, beside the earlier ones.

``coordination = "auto"`` takes the first delay-robust plan of the paper's
method, the schedule method and the prioritised method, each started again
from the phase-1 paths. When the paper's method is slow to coordinate the
arms, the prioritised method is likely to be needed, and it does not depend
on what the earlier methods find: it starts from copies of the phase-1
searches (full Cspaces; lazy ones certify their edges as the methods run, so
they are never run ahead). So :class:`Ahead` forks a child process that runs
it while this process goes on with the earlier methods, and hands its result
over when the cascade gets there; when an earlier method gives the plan, the
child is killed.

The result is the one this process would have computed itself, bit for bit:
the child is a copy of this process when it forks, and the caches it shares
with the earlier methods (the cell's, each arm's) hold answers that do not
depend on when or in which batch they were computed. Its log lines and
progress calls are recorded and replayed in order when the result is used,
as if it ran then. Whenever the child cannot deliver exactly that (it raised,
warned, died, could not pickle its result, or its CPU time stood still for
:data:`STALL_S`, a deadlock), the caller computes the method itself, as
without it: the child only ever saves time.

A run ahead needs ``os.fork`` on Linux, the main thread, and at least two threads
(:func:`robots.parallel.thread_count`: ``SSVPLAN_THREADS=1``, or the
``OMP_NUM_THREADS=1`` Ray gives a one-CPU task, turns it off, as a plan that
may use one processor should not take two). ``SSVPLAN_AHEAD=0`` turns it off
too. It trades processor time for wall time: a child killed early wasted
what it computed (it starts only once the earlier methods struggle,
so a plan the earlier methods find quickly never forks: see :data:`AFTER_EPISODES`
and :data:`AFTER_SCHEDULE_EPISODES`).
"""

from __future__ import annotations

import contextlib
import gc
import os
import pickle
import select
import signal
import struct
import sys
import threading
import time
import warnings
from collections.abc import Callable
from typing import Any

from robots.parallel import env_values, thread_count

__all__ = ["AFTER_EPISODES", "AFTER_SCHEDULE_EPISODES", "AHEAD_ENV", "STALL_S", "Ahead",
           "Recorder", "enabled"]

#: The environment variable that turns the run ahead off (``0``, ``off``, ``no``, ``false``).
AHEAD_ENV = "SSVPLAN_AHEAD"

#: The paper's episode (of ``auto``'s 20) that starts the prioritised method ahead: a
#: paper plan found in fewer episodes never forks.
AFTER_EPISODES = 15

#: The schedule method's replanning episode that starts it ahead (when the paper's
#: method ended sooner): a schedule found with fewer replans never forks.
AFTER_SCHEDULE_EPISODES = 2

#: A child whose processor time has not moved for this long [s] while its result is
#: awaited is taken for deadlocked: it is killed and the caller computes the method.
STALL_S = 2.0

_OFF = {"0", "off", "no", "false"}


def enabled() -> bool:
    """Whether a method may be run ahead here (Linux fork, two threads, not turned off).

    Only from the main thread: a plan run in another thread may have company
    in the middle of its own work, whose locks a fork would copy held.
    """
    if not sys.platform.startswith("linux") or not hasattr(os, "fork"):
        return False
    if threading.current_thread() is not threading.main_thread():
        return False
    raw = env_values(AHEAD_ENV)[0]
    if raw is not None and os.fsdecode(raw).strip().lower() in _OFF:
        return False
    return thread_count() >= 2


class Recorder:
    """Stands in for ``log`` and ``progress`` in the child: their calls, kept in order."""

    def __init__(self) -> None:
        """Start with no calls."""
        self.calls: list[tuple[str, tuple]] = []

    def log(self, line: str) -> None:
        """A log line."""
        self.calls.append(("log", (line,)))

    def progress(self, *args: Any) -> None:
        """A progress call."""
        self.calls.append(("progress", args))

    @staticmethod
    def replay(calls: list[tuple[str, tuple]], log: Callable[[str], None] | None,
               progress: Callable[..., None] | None) -> None:
        """Make the recorded calls on the real callbacks, in their order."""
        for kind, args in calls:
            target = log if kind == "log" else progress
            if target is not None:
                target(*args)


class Ahead:
    """``work(recorder)`` running in a forked child; its result when asked for.

    Args:
        work: What to compute. It is given a :class:`Recorder` for its log and
            progress calls; its result must pickle.
    """

    def __init__(self, work: Callable[[Recorder], Any]) -> None:
        """Fork the child (or note that it could not be forked: :meth:`result` is then None)."""
        self.pid: int | None = None
        self._fd: int | None = None
        read, write = os.pipe()
        try:
            with warnings.catch_warnings():  # (3.12+: fork with threads alive; the child
                warnings.simplefilter("ignore", DeprecationWarning)  # runs only this code)
                pid = os.fork()
        except OSError:
            os.close(read)
            os.close(write)
            return
        if pid == 0:  # the child: never returns
            os.close(read)
            _child(work, write)
        os.close(write)
        self.pid, self._fd = pid, read

    def result(self) -> tuple[Any, list[tuple[str, tuple]]] | None:
        """The child's result and recorded calls; None: compute it yourself.

        Waits for the child as long as it works (its processor time moves).
        """
        if self.pid is None:
            return None
        data = bytearray()
        need = None  # the message's length, once its header is in
        try:
            last_cpu, last_move = _cpu_time(self.pid), time.monotonic()
            while need is None or len(data) < need:
                ready, _, _ = select.select([self._fd], [], [], 0.25)
                if ready:
                    chunk = os.read(self._fd, 1 << 20)
                    if not chunk:  # closed before the whole message: it failed
                        return None
                    data += chunk
                    if need is None and len(data) >= _HEADER.size:
                        need = _HEADER.size + _HEADER.unpack_from(data)[0]
                    continue
                cpu = _cpu_time(self.pid)
                if cpu is None:  # gone without a word
                    return None
                if cpu != last_cpu:
                    last_cpu, last_move = cpu, time.monotonic()
                elif time.monotonic() - last_move > STALL_S:
                    return None  # (stuck: the finally kills it)
        finally:
            self.cancel()
        try:
            return pickle.loads(bytes(data[_HEADER.size:need]))
        except Exception:  # noqa: BLE001 (anything amiss: compute it here)
            return None

    def cancel(self) -> None:
        """Kill the child if it still runs; it is reaped in the background.

        (A process as large as this one takes milliseconds to tear down: the
        caller does not wait for that.)
        """
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self.pid is None:
            return
        pid, self.pid = self.pid, None
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:  # (already reaped by someone else's waitpid(-1))
            return
        threading.Thread(target=_reap, args=(pid,), name="ssvplan-ahead-reaper",
                         daemon=True).start()


def _reap(pid: int) -> None:
    """Wait for a killed child (no zombie left)."""
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)


#: A message's header: the length of the pickle that follows [bytes].
_HEADER = struct.Struct("<Q")


def _child(work: Callable[[Recorder], Any], fd: int) -> None:
    """The child's whole life: run, send the pickled result (or nothing), exit at once."""
    code = 1
    try:
        signal.signal(signal.SIGINT, signal.SIG_DFL)  # (Ctrl-C: the parent kills it anyway)
        gc.disable()  # (short-lived: no collection touching every page of the parent's)
        rec = Recorder()
        with warnings.catch_warnings(record=True) as caught:
            value = work(rec)
        if not caught:  # (a warning the parent would show: it computes the method itself)
            body = pickle.dumps((value, rec.calls), protocol=pickle.HIGHEST_PROTOCOL)
            data = memoryview(_HEADER.pack(len(body)) + body)
            while data:
                data = data[os.write(fd, data):]
            code = 0
        os.close(fd)  # (the parent reads its end now, not after this process's teardown)
    except BaseException:  # noqa: BLE001, S110 (any failure: the parent computes it)
        pass
    finally:
        os._exit(code)


def _cpu_time(pid: int) -> int | None:
    """A process's user plus system time [clock ticks] (``/proc``), or None when it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return None
    fields = stat[stat.rindex(b")") + 2:].split()
    if fields[0] == b"Z":  # a zombie: it has exited
        return None
    return int(fields[11]) + int(fields[12])
