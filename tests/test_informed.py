"""The informed search for faster composite paths (planner.trajectory.informed).

Oracles: on a stand-in space (points in 3-D, a ball to keep out of) the exact
segment-ball distance; on a real cell a recording certificate (every edge of every
returned path must be one the certificate passed) and coal along the dense
interpolation of the found path. Negative controls: a point check that sees nothing still
gives only certified paths (the certificate cuts what the probes missed), and a blind
certificate lets the path cut through the ball (the certificate is what keeps it out).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_trajectory import BallSpace as TrajectoryBallSpace

from planner.trajectory.composite import CompositeSpace, travel_time
from planner.trajectory.informed import (
    _informed_samples,
    informed_search,
    time_metric,
)

EPS = np.finfo(float).eps
SCENARIOS = Path(__file__).parent / "scenarios"


class Records:
    """A certificate that records every segment it passes (mixed in before a space)."""

    def certify(self, q0, q1):
        q0, q1 = np.atleast_2d(q0), np.atleast_2d(q1)
        ok = super().certify(q0, q1)
        if not hasattr(self, "certified"):
            self.certified = []
        self.certified += [(a, b) for a, b, k in zip(q0, q1, ok, strict=True) if k]
        return ok


class BallSpace(Records, TrajectoryBallSpace):
    """The ball stand-in of the trajectory tests, with joint limits, probes that may see
    nothing, and a record of every segment its certificate passed."""

    def __init__(self, centre, radius, *, probes: bool = True, honest: bool = True) -> None:
        super().__init__(centre, radius, honest=honest)
        self.probes = probes
        self.lower, self.upper = np.full(3, -5.0), np.full(3, 5.0)
        self.certified: list[tuple[np.ndarray, np.ndarray]] = []

    def clear_points(self, q):
        q = np.atleast_2d(q)
        if not self.probes or not self.honest:
            return np.ones(len(q), dtype=bool)
        return np.linalg.norm(q - self.centre, axis=1) > self.radius

    def clear_at(self, q):
        return bool(self.clear_points(q).all())


START, GOAL = np.array([0.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])
VEL = np.array([2.0, 1.0, 1.0])
#: A certified detour around the ball (its travel time is the first bound).
DETOUR = np.array([START, [1.0, 1.2, 0.0], [2.0, 1.2, 0.0], GOAL])


def edges_certified(space, path) -> bool:
    """Every edge of the path is one the certificate passed (exactly those rows)."""
    seen = {(a.tobytes(), b.tobytes()) for a, b in space.certified}
    return all((a.tobytes(), b.tobytes()) in seen or (b.tobytes(), a.tobytes()) in seen
               for a, b in zip(path[:-1], path[1:], strict=True))


def test_informed_samples_lie_in_the_informed_set() -> None:
    """Brute force over many samples: the travel time via each is below the bound, each is
    inside the limits, and a bound below the straight travel time draws nothing."""
    rng = np.random.default_rng(0)
    lo, hi = np.full(3, -0.5), np.full(3, 4.0)
    bound = 1.3 * float(time_metric(START, GOAL, VEL))
    q = _informed_samples(rng, START, GOAL, VEL, bound, lo, hi, 4000)
    assert len(q) > 1000
    via = time_metric(START, q, VEL) + time_metric(q, GOAL, VEL)
    assert np.all(via <= bound * (1 + 16 * EPS))
    assert np.all((q >= lo) & (q <= hi))
    # the samples fill the set: some come close to its boundary, on both sides of the line
    assert via.max() > 0.95 * bound and q[:, 1].min() < -0.1 and q[:, 1].max() > 0.1
    floor = float(time_metric(START, GOAL, VEL))
    assert len(_informed_samples(rng, START, GOAL, VEL, 0.99 * floor, lo, hi, 100)) == 0


def test_paths_are_certified_and_beat_the_bound() -> None:
    space = BallSpace([1.5, 0.0, 0.0], 0.6)
    bound = travel_time(DETOUR, VEL)
    found = informed_search(space, START, GOAL, VEL, bound, iterations=400, seed=1)
    assert found.paths
    last = bound
    for path, t in zip(found.paths, found.travel_s, strict=True):
        np.testing.assert_array_equal(path[0], START)
        np.testing.assert_array_equal(path[-1], GOAL)
        assert np.all(space.gap(path[:-1], path[1:]) > 0)
        assert edges_certified(space, path)
        assert t == pytest.approx(travel_time(path, VEL), rel=16 * EPS)
        assert t < last
        last = t
    # nothing beats the straight line, and the ball costs something
    assert float(time_metric(START, GOAL, VEL)) < found.travel_s[-1] < bound


def test_same_seed_same_paths() -> None:
    a = informed_search(BallSpace([1.5, 0.0, 0.0], 0.6), START, GOAL, VEL,
                        travel_time(DETOUR, VEL), iterations=200, seed=3)
    b = informed_search(BallSpace([1.5, 0.0, 0.0], 0.6), START, GOAL, VEL,
                        travel_time(DETOUR, VEL), iterations=200, seed=3)
    assert len(a.paths) == len(b.paths) and a.travel_s == b.travel_s
    for x, y in zip(a.paths, b.paths, strict=True):
        np.testing.assert_array_equal(x, y)


def test_the_certificate_cuts_what_the_probes_miss() -> None:
    """Probes that see nothing let edges through the ball into the trees; the certificate of
    a joining path cuts them, and every returned path still clears the ball exactly."""
    space = BallSpace([1.5, 0.0, 0.0], 0.6, probes=False)
    found = informed_search(space, START, GOAL, VEL, travel_time(DETOUR, VEL),
                            iterations=400, seed=1)
    assert found.cut_edges > 0
    assert found.paths
    for path in found.paths:
        assert np.all(space.gap(path[:-1], path[1:]) > 0)
        assert edges_certified(space, path)


def test_a_blind_certificate_cuts_through_the_ball() -> None:
    """Negative control: with a certificate that passes everything the search goes (nearly)
    straight through the ball, which the exact check catches."""
    blind = BallSpace([1.5, 0.0, 0.0], 0.6, honest=False)
    found = informed_search(blind, START, GOAL, VEL, travel_time(DETOUR, VEL),
                            iterations=400, seed=1)
    honest = BallSpace([1.5, 0.0, 0.0], 0.6)
    assert np.any(honest.gap(found.paths[-1][:-1], found.paths[-1][1:]) <= 0)


def test_no_search_below_the_straight_line() -> None:
    """A bound at or below the straight travel time has no paths and draws no sample."""
    space = BallSpace([9.0, 9.0, 9.0], 0.1)
    found = informed_search(space, START, GOAL, VEL, float(time_metric(START, GOAL, VEL)))
    assert found.paths == () and found.samples == 0 and space.certified == []
    # nor from a start that is the goal (every "path" would be a zero-length loop)
    same = informed_search(space, START, START, VEL, 1.0)
    assert same.paths == () and same.samples == 0


class Recording(Records, CompositeSpace):
    """The real certificate, recording every segment it passes."""


@pytest.fixture(scope="module")
def ur5_pair():
    from planner.coordination import plan, prepare_cell
    from planner.trajectory import arm_limits
    from planner.world.scenario import load_scenario

    scn = load_scenario(SCENARIOS / "ur5_pair.toml")
    scn = replace(scn, planner=replace(scn.planner, coordination="auto", max_episodes=100))
    cell = prepare_cell(scn)
    res = plan(scn, "lpa", cell=cell)
    assert res.ok, res.failure
    vel = np.concatenate([arm_limits(scn, i, a.spec, ca.robot).velocity
                          for i, (a, ca) in enumerate(zip(res.arms, cell.arms, strict=True))])
    return scn, cell, res, vel


def test_search_on_a_real_cell_is_certified_and_clear(ur5_pair) -> None:
    """Two UR5s: the search beats the schedule's shortened path; every edge of every path
    went through the real certificate, and coal finds the found path clear when sampled
    densely (the oracle of the trajectory tests)."""
    from test_trajectory import distance_report

    from planner.trajectory.composite import shortcut, tighten

    scn, cell, res, vel = ur5_pair
    space = Recording(cell, scn.planner.clearance, max_depth=scn.planner.max_depth)
    rows = space.stack([a.path.q for a in res.arms])
    short = tighten(space, shortcut(space, rows), vel)
    found = informed_search(space, rows[0], rows[-1], vel, travel_time(short, vel),
                            iterations=150, seed=0)
    assert found.paths and found.travel_s[-1] < travel_time(short, vel)
    for path in found.paths:
        assert edges_certified(space, path)
    fine = np.vstack([np.linspace(a, b, 65)[:-1] for a, b in
                      zip(found.paths[-1][:-1], found.paths[-1][1:], strict=True)]
                     + [found.paths[-1][-1:]])
    rep = distance_report(cell, scn, space.split(fine))
    assert min(rep.values()) >= scn.planner.clearance - 1e-6, rep


def test_time_plan_reports_the_search_and_can_skip_it(ur5_pair) -> None:
    """With the search the trajectory takes the search's path on this cell and is faster than
    the schedule's alone (search_iterations=0); bad counts are refused."""
    from planner.errors import PlannerError
    from planner.trajectory import time_plan

    scn, cell, res, _ = ur5_pair
    on = time_plan(res, cell, refine_iterations=50)
    off = time_plan(res, cell, refine_iterations=50, search_iterations=0)
    assert on.trajectory["path_source"] == "search" and on.trajectory["search_paths"] > 0
    assert off.trajectory["path_source"] == "schedule" and off.trajectory["search_paths"] == 0
    assert on.cycle_time_s < off.cycle_time_s
    assert on.trajectory["smoothed_length_rad"] <= on.trajectory["composite_length_rad"]
    for bad in (-1, 2.5, True):
        with pytest.raises(PlannerError, match="search_iterations"):
            time_plan(res, cell, search_iterations=bad)


@pytest.mark.parametrize("cell_name", ["ur5_pair", "table4"])
def test_fused_point_check_is_the_per_arm_one(ur5_pair, cell_name: str) -> None:
    """The point check that places every arm once and fuses the kernel calls answers like the
    arm-by-arm reference on random configurations around the plan (UR5s whose self pairs are
    refined on their meshes, where some rows pass only thanks to that refinement; four six-axis
    arms), with both answers well represented; the plan's own rows all pass."""
    from planner.coordination import plan, prepare_cell
    from planner.world.scenario import load_scenario

    if cell_name == "ur5_pair":
        scn, cell, res, _ = ur5_pair
    else:
        scn = load_scenario(SCENARIOS / f"{cell_name}.toml")
        scn = replace(scn, planner=replace(scn.planner, coordination="auto", max_episodes=100))
        cell = prepare_cell(scn)
        res = plan(scn, "lpa", cell=cell)
    space = CompositeSpace(cell, scn.planner.clearance)
    assert space._fused is not None
    rows = space.stack([a.path.q for a in res.arms])
    rng = np.random.default_rng(5)
    scale = {"ur5_pair": 0.6, "table4": 0.15}[cell_name]  # about half of them clear
    q = rows[rng.integers(0, len(rows), 1500)] + rng.normal(size=(1500, space.dim)) * scale
    fused = space.clear_points(q)
    np.testing.assert_array_equal(fused, space.clear_points_per_arm(q))
    assert 0.05 < fused.mean() < 0.95
    assert space.clear_points(rows).all()
    if space._fused.refined_arms:  # the refinement decides some rows
        seg = np.concatenate([b.place(x)[0] for b, x in
                              zip(space._fused.bodies, space.split(q), strict=True)], axis=1)
        from planner.world import pair_distances

        caps = pair_distances(seg, space._fused.radii, seg, space._fused.radii,
                              space._fused.self_pairs).min(axis=1)
        assert np.any(fused & (caps < scn.planner.clearance))


def test_a_candidate_without_certified_timing_falls_back_to_the_next(ur5_pair,
                                                                     monkeypatch) -> None:
    """When the fastest-scored candidate's timing cannot be certified, the next one is timed
    (the schedule's path is always a candidate); when none can be, the error surfaces."""
    import planner.trajectory as trajectory
    from planner.errors import PlannerError

    scn, cell, res, _ = ur5_pair
    real = trajectory._refine_and_time
    calls: list[np.ndarray] = []

    def first_fails(space, short, *args):
        calls.append(short)
        if len(calls) == 1:
            raise PlannerError("stand-in: no certified timing")
        return real(space, short, *args)

    monkeypatch.setattr(trajectory, "_refine_and_time", first_fails)
    out = trajectory.time_plan(res, cell, refine_iterations=20)
    assert len(calls) == 2 and not np.array_equal(calls[0], calls[1])
    assert out.cycle_time_s > 0 and out.trajectory["search_paths"] > 0

    def always_fails(space, short, *args):
        raise PlannerError("stand-in: no certified timing")

    monkeypatch.setattr(trajectory, "_refine_and_time", always_fails)
    with pytest.raises(PlannerError, match="stand-in"):
        trajectory.time_plan(res, cell, refine_iterations=20)
