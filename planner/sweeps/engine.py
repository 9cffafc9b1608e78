"""Where the variants run: in this process one after another, or as Ray tasks.

Both engines run the same function, :func:`planner.sweeps.worker.run_variant`,
and hand each :class:`~planner.sweeps.worker.VariantOutcome` to a callback in
this process as soon as it is there, so the driver writes every variant's
files as it finishes.

:class:`RayEngine` starts a local Ray instance on this machine (``jobs``
CPUs, dashboard off, bound to the loopback address) or joins a running
cluster (``address``, e.g. ``"auto"`` or ``"HOST:6379"``). Each variant is one
task of one CPU with ``max_retries``: when the process running it dies (or
its node), Ray runs it again on another worker. Results are collected with
``ray.wait`` in the order they finish. On the way out (done, an error, or
Ctrl-C) the tasks still pending are cancelled, and a Ray instance this
engine started is shut down.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Callable, Sequence
from typing import Any

from planner.errors import PlannerError
from planner.sweeps.worker import VariantOutcome, VariantTask, run_variant

__all__ = ["ENGINES", "RayEngine", "SerialEngine", "TaskFailure"]

#: Engine names accepted by :func:`planner.sweep`.
ENGINES = ("ray", "serial")

#: Seconds between two looks for an interrupt while waiting for Ray.
_POLL_S = 0.25


class TaskFailure(Exception):
    """A variant's task failed outside planning (kept by the driver, not written).

    Attributes:
        id: The variant's id.
        status: ``"lost"`` (its worker or node died on every try) or
            ``"error"`` (an unexpected exception in the worker: a bug).
        message: What happened.
    """

    def __init__(self, variant_id: str, status: str, message: str) -> None:
        """Keep the id, status and message."""
        super().__init__(message)
        self.id = variant_id
        self.status = status
        self.message = message


Callback = Callable[[VariantTask, "VariantOutcome | TaskFailure"], None]


class SerialEngine:
    """Every variant in this process, one after another (the reference for the others)."""

    name = "serial"

    def __enter__(self) -> SerialEngine:
        """Nothing to start."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Nothing to stop."""

    def run(self, tasks: Sequence[VariantTask], done: Callback) -> None:
        """Run the tasks in order, calling ``done`` after each."""
        for task in tasks:
            try:
                outcome: VariantOutcome | TaskFailure = run_variant(task)
            except Exception as exc:  # noqa: BLE001 - a bug in one variant, as on Ray
                outcome = TaskFailure(task.id, "error",
                                      f"internal error: {type(exc).__name__}: {exc}")
            done(task, outcome)


#: Tasks kept in flight per CPU of the cluster [-].
_WINDOW_PER_CPU = 4

#: Longest wait for cancelled tasks to be gone when a sweep is left early [s].
_CANCEL_WAIT_S = 10.0


def _reachable(address: str) -> None:
    """Raise a one-line error when a cluster address does not answer (Ray would hang).

    ``ray://`` client addresses and ``auto`` are left to Ray.
    """
    if address == "auto" or "://" in address:
        return
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=5):
            pass
    except (OSError, ValueError) as exc:
        raise PlannerError(f"cannot join the Ray cluster at {address}: nothing answers there "
                           f"({exc}); start it with 'ray start --head' and give its "
                           "HOST:PORT") from exc


class RayEngine:
    """Variants as Ray tasks, on a local instance or a cluster.

    Args:
        address: A running cluster's address (``ray start --head`` prints it;
            ``"auto"`` finds one on this machine), or None to start a local
            instance.
        jobs: CPUs of the local instance (default: all of this machine's);
            ignored with ``address``.
        retries: Times a task is rerun when its worker dies (``max_retries``).
    """

    name = "ray"

    def __init__(self, address: str | None = None, jobs: int | None = None,
                 retries: int = 3) -> None:
        """Check the arguments; Ray starts in ``__enter__``."""
        if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int)
                                 or jobs < 1):
            raise PlannerError(f"--jobs must be a positive number of CPUs, got {jobs!r}")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise PlannerError(f"retries must be an integer >= 0, got {retries!r}")
        import importlib.util

        if importlib.util.find_spec("ray") is None:  # before anything is written
            raise PlannerError("the sweep engine is Ray, which is not installed: "
                               "pip install 'ssvplan[cluster]' (or pip install ray), "
                               "or run the variants here with --engine serial")
        self.address = address
        self.jobs = jobs
        self.retries = retries
        self._started = False
        self._ray: Any = None

    def __enter__(self) -> RayEngine:
        """Join the cluster or start the local instance (reuse one already initialised)."""
        try:
            import ray
        except ImportError as exc:
            raise PlannerError("the sweep engine is Ray, which is not installed: "
                               "pip install 'ssvplan[cluster]' (or pip install ray)") from exc
        self._ray = ray
        if self.address is not None:
            _reachable(self.address)
        if ray.is_initialized():
            return self
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                  "logging_level": logging.WARNING,
                                  "configure_logging": True}
        where = f"join the Ray cluster at {self.address}" if self.address \
            else "start a local Ray instance"
        try:
            if self.address is None:
                ray.init(address="local", num_cpus=self.jobs or os.cpu_count() or 1,
                         _node_ip_address="127.0.0.1", **kwargs)
            else:
                ray.init(address=self.address, **kwargs)
        except BaseException as exc:
            if ray.is_initialized():  # half started: leave nothing running
                ray.shutdown()
            if isinstance(exc, (ConnectionError, RuntimeError, ValueError, TimeoutError)):
                raise PlannerError(f"cannot {where} ({exc})") from exc
            raise
        self._started = True
        return self

    def __exit__(self, *exc: object) -> None:
        """Shut down the Ray instance this engine started."""
        if self._started:
            self._ray.shutdown()
            self._started = False

    def run(self, tasks: Sequence[VariantTask], done: Callback) -> None:
        """Run every task, calling ``done`` for each as it finishes.

        At most :data:`_WINDOW_PER_CPU` tasks per cluster CPU are in flight at once.

        Pending tasks are cancelled when this is left early (an exception in
        ``done``, or Ctrl-C).
        """
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=self.retries,
                            retry_exceptions=False)(run_variant)
        # a bounded window of tasks in flight: the cluster stays busy, and each wait looks
        # at the window, not at every variant of a large sweep
        cpus = int(ray.cluster_resources().get("CPU", 1)) if ray.is_initialized() else 1
        window = max(_WINDOW_PER_CPU * cpus, 8)
        queue = iter(tasks)
        pending: dict[Any, VariantTask] = {}

        def fill() -> None:
            while len(pending) < window:
                task = next(queue, None)
                if task is None:
                    return
                pending[remote.remote(task)] = task

        try:
            fill()
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=_POLL_S)
                for ref in ready:
                    task = pending.pop(ref)
                    done(task, self._get(ref, task))
                fill()
        finally:
            for ref in pending:
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001 - best effort on the way out
                    pass
            if pending:  # cancelled tasks resolve (with TaskCancelledError) once they are
                try:     # gone: wait for that, so none still runs when this returns
                    ray.wait(list(pending), num_returns=len(pending), timeout=_CANCEL_WAIT_S)
                except Exception:  # noqa: BLE001 - best effort on the way out
                    pass

    def _get(self, ref: Any, task: VariantTask) -> VariantOutcome | TaskFailure:
        ray = self._ray
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as exc:  # raised inside run_variant: a bug
            cause = exc.cause if getattr(exc, "cause", None) is not None else exc
            return TaskFailure(task.id, "error",
                               f"internal error: {type(cause).__name__}: {cause}")
        except ray.exceptions.RayError as exc:  # the worker or node died on every try
            return TaskFailure(task.id, "lost", f"task lost after {self.retries} retries: "
                               f"{type(exc).__name__}: {str(exc).splitlines()[0]}")
