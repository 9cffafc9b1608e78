"""Executable trajectories: the coordinated plan smoothed and timed under joint limits.

:func:`time_plan` takes a coordinated :class:`planner.results.PlanResult` and
returns it with a trajectory for every arm on one shared clock:

1. the nominal schedule as one polyline in the composite joint space of all
   arms (:mod:`planner.trajectory.composite`), so the schedule's who-moves-when
   is kept;
2. shortened by certified straight shortcuts, then its vertices pulled towards
   their neighbours where that saves travel time and stays certified; beside
   it, the composite paths of less travel time that an informed tree search
   finds afresh between the same start and goal
   (:mod:`planner.trajectory.informed`), shortened the same way; the one whose
   blended path times fastest is kept, then its vertices are moved where that
   shortens its timed duration with certified blends
   (:mod:`planner.trajectory.refine`);
3. its corners rounded by parabolic blends and timed with TOPP-RA under every
   joint's velocity and acceleration limits (:mod:`planner.trajectory.limits`);
4. sampled at ``rate`` Hz, every chord between samples certified again with
   the certificate of every edge (blends that fail are shrunk, then become
   stops) (:mod:`planner.trajectory.timing`).

``timing="lockstep"`` times the unsmoothed ticks instead, every tick as long
as the slowest one, for comparison.

The dependencies of the result stay those of the unsmoothed waypoints
(``path.waypoints``): the trajectory is the nominal, time-optimal execution on
one clock; a dependency-driven execution follows the waypoints. When the
search's path times faster, the trajectory's who-moves-when is that path's,
not the schedule's (``trajectory["path_source"]`` says which); it is certified
by the same certificate either way.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from planner.coordination.cell import Cell
from planner.errors import PlannerError
from planner.results import ArmTrajectory, PlanResult
from planner.trajectory.composite import (
    CompositeSpace,
    composite_length,
    drop_repeats,
    shortcut,
    tighten,
    travel_time,
)
from planner.trajectory.informed import SEARCH_ITERATIONS, informed_search
from planner.trajectory.limits import DEFAULT_TIME_TO_FULL_SPEED, JointLimits, arm_limits
from planner.trajectory.refine import SCORE_GRID, blend_shares
from planner.trajectory.refine import refine as _refine
from planner.trajectory.timing import (
    LIMIT_MARGIN,
    Sampled,
    lockstep_timing,
    optimal_timing,
    rest_to_rest_time,
    timed_duration,
)

__all__ = [
    "DEFAULT_RATE_HZ",
    "DEFAULT_TIME_TO_FULL_SPEED",
    "LIMIT_MARGIN",
    "REFINE_ITERATIONS",
    "SEARCH_ITERATIONS",
    "TIMINGS",
    "CompositeSpace",
    "JointLimits",
    "arm_limits",
    "solo_cycle_times",
    "solo_trajectories",
    "stop_and_go_time",
    "time_plan",
]

#: Accepted ``timing`` values (``ssvplan run --timing``).
TIMINGS = ("optimal", "lockstep")

#: Vertex moves the time-scored refinement scores at most, by default (about 1-4 s on the
#: test cells; :func:`planner.trajectory.refine.refine`).
REFINE_ITERATIONS = 300

#: Default sample rate of the trajectory [Hz].
DEFAULT_RATE_HZ = 250.0


def stop_and_go_time(q: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> float:
    """Time [s] of a composite polyline moved rest to rest along each segment (no smoothing)."""
    q = np.asarray(q, dtype=float)
    return float(sum(rest_to_rest_time(b - a, vel, acc) for a, b in zip(q[:-1], q[1:],
                                                                          strict=True)))


def time_plan(result: PlanResult, cell: Cell, *, timing: str = "optimal",
              rate: float = DEFAULT_RATE_HZ, seed: int = 0,
              refine_iterations: int = REFINE_ITERATIONS,
              search_iterations: int = SEARCH_ITERATIONS) -> PlanResult:
    """The result with every arm's limits and, when coordinated, its timed trajectory.

    Args:
        result: A result of :func:`planner.coordination.plan` on ``cell``.
        cell: The prepared cell it was planned on.
        timing: ``"optimal"`` (shortcuts, blends, TOPP-RA) or ``"lockstep"``.
        rate: Sample rate of the trajectory [Hz] (> 0).
        seed: Seed of the random shortcuts and vertex moves.
        refine_iterations: Vertex moves the time-scored refinement scores at
            most (:func:`planner.trajectory.refine.refine`; 0: none, faster to
            compute, slower to run).
        search_iterations: Rounds the informed search for faster composite
            paths runs at most (:func:`planner.trajectory.informed.informed_search`;
            0: none, the schedule's path only).

    Returns:
        A new result with ``cycle_time_s``, ``trajectory`` and per arm
        ``limits`` and ``trajectory`` (a failed result gets the limits only).

    Raises:
        PlannerError: An unknown timing, a bad rate or a negative number of iterations.
        ScenarioError: Bad limits (see :func:`arm_limits`).
    """
    _check_iterations("search_iterations", search_iterations)
    if timing not in TIMINGS:
        raise PlannerError(f"unknown timing {timing!r}; valid: {', '.join(TIMINGS)}")
    if not (isinstance(rate, (int, float)) and np.isfinite(rate) and rate > 0):
        raise PlannerError(f"rate must be a positive number of samples per second, got {rate!r}")
    _check_iterations("refine_iterations", refine_iterations)
    scn = result.scenario
    limits = [arm_limits(scn, i, a.spec, ca.robot)
              for i, (a, ca) in enumerate(zip(result.arms, cell.arms, strict=True))]
    arms = tuple(replace(a, limits=lim.to_json())
                 for a, lim in zip(result.arms, limits, strict=True))
    if not result.ok:
        return replace(result, arms=arms)
    t0 = time.perf_counter()
    vel = np.concatenate([lim.velocity for lim in limits])
    acc = np.concatenate([lim.acceleration for lim in limits])
    space = CompositeSpace(cell, scn.planner.clearance, max_depth=scn.planner.max_depth)
    rows = space.stack([a.path.q for a in result.arms])
    figures: dict = {"timing": timing, "rate_hz": float(rate),
                     "composite_length_rad": composite_length(rows)}
    if timing == "lockstep":
        sampled = lockstep_timing(rows, vel, acc, rate)
        figures["smoothed_length_rad"] = figures["composite_length_rad"]
    else:
        short, sampled, extra = _smooth_and_time(space, rows, vel, acc, rate, seed,
                                                 refine_iterations, search_iterations)
        figures.update(extra)
        figures["smoothed_length_rad"] = composite_length(short)
        figures["vertices"] = int(len(short))
    figures["stop_and_go_s"] = stop_and_go_time(rows, LIMIT_MARGIN * vel, LIMIT_MARGIN * acc)
    figures["timing_s"] = time.perf_counter() - t0
    arms = tuple(replace(a, trajectory=_arm_trajectory(sampled, sl))
                 for a, sl in zip(arms, space.slices, strict=True))
    timing_info = dict(result.timing)
    timing_info["trajectory_s"] = figures["timing_s"]
    return replace(result, arms=arms, cycle_time_s=sampled.duration, trajectory=figures,
                   timing=timing_info)


def solo_trajectories(result: PlanResult, cell: Cell, *, rate: float = DEFAULT_RATE_HZ,
                      seed: int = 0, refine_iterations: int = REFINE_ITERATIONS,
                      search_iterations: int = SEARCH_ITERATIONS) -> list[Sampled]:
    """Per arm, its own time-optimal trajectory with the other arms absent.

    The arm's phase-1 path (``uncoordinated``: planned alone, certified
    against the obstacles and itself) shortened, searched, blended and timed
    exactly as :func:`time_plan` does, in the arm's own joint space.

    Raises:
        PlannerError: A negative number of iterations.
    """
    _check_iterations("refine_iterations", refine_iterations)
    _check_iterations("search_iterations", search_iterations)
    scn = result.scenario
    out = []
    for i, (a, ca) in enumerate(zip(result.arms, cell.arms, strict=True)):
        lim = arm_limits(scn, i, a.spec, ca.robot)
        space = CompositeSpace(cell, scn.planner.clearance, max_depth=scn.planner.max_depth,
                               arms=[i])
        out.append(_smooth_and_time(space, np.asarray(a.uncoordinated.q, dtype=float),
                                    lim.velocity, lim.acceleration, rate, seed,
                                    refine_iterations, search_iterations)[1])
    return out


def _check_iterations(name: str, n: object) -> None:
    if isinstance(n, bool) or not (isinstance(n, int) and n >= 0):
        raise PlannerError(f"{name} must be a whole number >= 0, got {n!r}")


def _smooth_and_time(space: CompositeSpace, rows: np.ndarray, vel: np.ndarray,
                     acc: np.ndarray, rate: float, seed: int,
                     iterations: int = REFINE_ITERATIONS,
                     search_iterations: int = SEARCH_ITERATIONS,
                     ) -> tuple[np.ndarray, Sampled, dict]:
    """Shortcuts, tightening, the informed search, time-scored refinement, certified timing.

    Every candidate path (the schedule's, shortened; each path the search
    found, shortened the same way and no longer than the schedule's) is scored by its
    blended duration on the coarse grid, and the fastest is refined and timed
    (when its timing cannot be certified, the next fastest).

    Returns:
        The smoothed polyline, its sampled trajectory and the figures of its timing.
    """
    max_length = composite_length(rows)
    short = tighten(space, shortcut(space, rows, seed=seed), vel)
    cands = [short]
    found = None
    if search_iterations > 0 and len(short) > 2:
        found = informed_search(space, rows[0], rows[-1], vel, travel_time(short, vel),
                                iterations=search_iterations, seed=seed)
        # every path found: one of more travel time may still time faster (its corners)
        for p in found.paths:
            c = tighten(space, shortcut(space, p, seed=seed), vel)
            if composite_length(c) <= max_length:
                cands.append(c)
    order = [0]
    if len(cands) > 1:
        scores = [timed_duration(c, blend_shares(space, c), vel, acc, rate, SCORE_GRID)
                  for c in cands]
        order = [int(k) for k in np.argsort(scores, kind="stable")]
    search = {"search_paths": 0 if found is None else len(found.paths),
              "search_samples": 0 if found is None else found.samples,
              "search_cut_edges": 0 if found is None else found.cut_edges}

    def timed(pick: int) -> tuple[np.ndarray, Sampled, dict]:
        q, sampled, extra = _refine_and_time(space, cands[pick], vel, acc, rate, seed,
                                             iterations, max_length)
        return q, sampled, extra | search | {"path_source": "search" if pick else "schedule"}

    for pick in order[:-1]:
        try:
            return timed(pick)
        except PlannerError:
            continue  # no certified timing of this candidate: the next fastest
    return timed(order[-1])


def _refine_and_time(space: CompositeSpace, short: np.ndarray, vel: np.ndarray,
                     acc: np.ndarray, rate: float, seed: int, iterations: int,
                     max_length: float) -> tuple[np.ndarray, Sampled, dict]:
    """The time-scored refinement of one certified polyline, then its certified timing."""
    ref = _refine(space, short, vel, acc, rate, seed=seed, iterations=iterations,
                  max_length=max_length, bounds=(space.lower, space.upper))
    sampled, extra = optimal_timing(space, ref.q, vel, acc, rate, share=ref.share)
    if ref.moves and extra["halvings"] and sampled.duration > ref.start_score:
        # the certificate of the samples undid the gain: the path as it was, if faster
        plain, plain_extra = optimal_timing(space, short, vel, acc, rate)
        if plain.duration < sampled.duration:
            return drop_repeats(short), plain, plain_extra | {"refine_moves": 0}
    return ref.q, sampled, extra | {"refine_moves": ref.moves, "refine_score_s": ref.score,
                                    "refine_start_score_s": ref.start_score}


def solo_cycle_times(result: PlanResult, cell: Cell, *, rate: float = DEFAULT_RATE_HZ,
                     seed: int = 0, refine_iterations: int = REFINE_ITERATIONS,
                     search_iterations: int = SEARCH_ITERATIONS) -> list[float]:
    """Per arm, the duration [s] of :func:`solo_trajectories`.

    The slowest of these is the physical limit of any coordinated plan of the
    cell (``coordination_overhead`` = cycle time over it).
    """
    return [s.duration for s in solo_trajectories(result, cell, rate=rate, seed=seed,
                                                  refine_iterations=refine_iterations,
                                                  search_iterations=search_iterations)]


def _arm_trajectory(s: Sampled, sl: slice) -> ArmTrajectory:
    arrays = [np.array(x, dtype=float) for x in (s.t, s.q[:, sl], s.qd[:, sl], s.qdd[:, sl])]
    for a in arrays:
        a.setflags(write=False)
    return ArmTrajectory(*arrays)
