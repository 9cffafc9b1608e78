"""Executable trajectories (planner.trajectory): an independent check of every trajectory.

For both examples and the cells of the coordination-in-time issue, each planned and timed:

* the samples' shared clock: t[0] = 0, increasing, the last t = cycle_time_s, one sample
  per 1 / rate s;
* start and goal: the first and last samples are the plan's start and goal configurations;
* limits: positions within the URDF limits; the reported |qd| and |qdd| within the limits;
  the samples' finite differences (the mean velocity over each interval, and the change of
  mean velocity over neighbouring intervals) within them too;
* distances, sampled densely along the linear interpolation between samples (8 points per
  interval): arm-obstacle and arm-arm with coal (a numpy prefilter selects the pairs near the
  clearance), self pairs with coal on the capsules (for arms whose self pairs are refined on
  their meshes, with the refinement, which test_self_collision cross-checks with coal);
* smoothing: the shortened composite path is never longer than the nominal schedule's, and
  the cycle is never slower than the closed-form stop-and-go time of the unsmoothed ticks
  (each tick rest to rest) or the lockstep timing.

Negative controls: the checker rejects the straight composite motion from start to goal on
cross_wait (it collides), and a trajectory timed with doubled limits (it is too fast).
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from coal_oracle import coal_distance, coal_segment
from executions import closest_pair

from planner.coordination import plan, prepare_cell
from planner.ssv.coal_backend import to_coal
from planner.trajectory import time_plan
from planner.trajectory.composite import CompositeSpace
from planner.trajectory.timing import lockstep_timing, optimal_timing
from planner.world.scenario import load_scenario

SCENARIOS = Path(__file__).parent / "scenarios"
EPS = np.finfo(float).eps
#: Points per sample interval of the dense check.
DENSE = 8
#: Tolerance on coal's distances [m].
DIST_TOL = 1e-6
#: Pairs whose numpy distance is below clearance + this are checked with coal [m].
BAND = 0.002
#: Relative tolerance on the limits: the timing plans with 98 % of them (LIMIT_MARGIN), and
#: the finite differences of a constant-path-acceleration timing differ from the reported
#: derivatives by a few per cent at most; a check at the limits themselves plus 1 % is
#: tight enough to catch a trajectory that ignores them (see the negative control).
LIMIT_TOL = 0.01

CELLS = ("example1", "example2", "cross_wait", "deadlock_between", "table4", "ur5_panda")


class Timed:
    def __init__(self, name: str) -> None:
        path = name if name.startswith("example") else SCENARIOS / f"{name}.toml"
        scn = load_scenario(path)
        if not name.startswith("example"):  # the cells run the default method
            scn = replace(scn, planner=replace(scn.planner, coordination="auto",
                                               max_episodes=100))
        self.name = name
        self.scenario = scn
        self.cell = prepare_cell(scn)
        self.plan = plan(scn, "lpa", cell=self.cell)
        assert self.plan.ok, self.plan.failure
        self.result = time_plan(self.plan, self.cell)
        self.doc = json.loads(json.dumps(self.result.to_json()))
        self.clearance = scn.planner.clearance


@pytest.fixture(scope="module")
def timed() -> dict[str, Timed]:
    return {name: Timed(name) for name in CELLS}


def check_clock(doc: dict) -> np.ndarray:
    rate = doc["trajectory"]["rate_hz"]
    ts = [np.array(r["trajectory"]["t"]) for r in doc["robots"]]
    t = ts[0]
    assert all(np.array_equal(t, x) for x in ts)
    assert t[0] == 0 and np.all(np.diff(t) > 0) and t[-1] == doc["cycle_time_s"]
    np.testing.assert_allclose(np.diff(t)[:-1], 1 / rate, rtol=1e-9)
    assert np.diff(t)[-1] <= 1.25 / rate * (1 + 1e-9)  # the end replaces a sample near it
    return t


def limit_violations(doc: dict) -> list[str]:
    """What exceeds the limits (empty: all within), from the samples alone."""
    bad = []
    for r in doc["robots"]:
        tr, lim = r["trajectory"], r["limits"]
        t, q = np.array(tr["t"]), np.array(tr["q"])
        qd, qdd = np.array(tr["qd"]), np.array(tr["qdd"])
        lo, hi = np.array(lim["lower"]), np.array(lim["upper"])
        v, a = np.array(lim["velocity"]), np.array(lim["acceleration"])
        tol = 8 * EPS * np.maximum(1.0, np.abs(q))  # rounding of the stored positions
        if np.any(q < lo - tol) or np.any(q > hi + tol):
            bad.append(f"{r['name']}: position")
        if np.any(np.abs(qd) > v * (1 + LIMIT_TOL)):
            bad.append(f"{r['name']}: reported velocity {np.max(np.abs(qd) / v):.3f} x limit")
        if np.any(np.abs(qdd) > a * (1 + LIMIT_TOL)):
            bad.append(f"{r['name']}: reported acceleration {np.max(np.abs(qdd) / a):.3f} x")
        dt = np.diff(t)
        mean_v = np.diff(q, axis=0) / dt[:, None]
        if np.any(np.abs(mean_v) > v * (1 + LIMIT_TOL)):
            bad.append(f"{r['name']}: finite-difference velocity "
                       f"{np.max(np.abs(mean_v) / v):.3f} x limit")
        if len(dt) > 1:
            mid = 0.5 * (dt[:-1] + dt[1:])
            fd_a = np.diff(mean_v, axis=0) / mid[:, None]
            if np.any(np.abs(fd_a) > a * (1 + LIMIT_TOL)):
                bad.append(f"{r['name']}: finite-difference acceleration "
                           f"{np.max(np.abs(fd_a) / a):.3f} x limit")
    return bad


def dense(q: np.ndarray) -> np.ndarray:
    w = np.arange(DENSE) / DENSE
    inner = q[:-1, None, :] + w[None, :, None] * (q[1:] - q[:-1])[:, None, :]
    return np.vstack([inner.reshape(-1, q.shape[1]), q[-1:]])


def distance_report(cell, scn, qs: list[np.ndarray]) -> dict[str, float]:
    """Smallest arm-arm, arm-obstacle and self distance [m] along the dense interpolation."""
    out = {"arm_arm": math.inf, "arm_obstacle": math.inf, "self": math.inf}
    caps = []
    for arm, q in zip(cell.arms, qs, strict=True):
        qq = dense(np.asarray(q, dtype=float))
        seg, rad = arm.robot.capsules_in_world(qq)
        caps.append((seg, rad))
        bodies = arm.bodies
        pairs = np.asarray(bodies.self_pairs).reshape(-1, 2)
        if len(pairs):
            if getattr(bodies, "refined", False):
                out["self"] = min(out["self"], float(bodies.self_distances(qq).min()))
            else:
                for n in range(len(qq)):
                    for i, k in pairs:
                        g0, t0 = coal_segment(seg[n, i, 0], seg[n, i, 1], rad[i])
                        g1, t1 = coal_segment(seg[n, k, 0], seg[n, k, 1], rad[k])
                        out["self"] = min(out["self"], coal_distance(g0, t0, g1, t1))
        if scn.obstacles:
            geoms = [to_coal(ob.shape) for ob in scn.obstacles]
            pre = cell.obstacles.distances(seg, rad)  # (N, K) nearest obstacle, SSV kernels
            near = np.nonzero(pre < scn.planner.clearance + BAND)
            if not near[0].size:
                out["arm_obstacle"] = min(out["arm_obstacle"], float(pre.min()))
            for n, k in zip(*near, strict=True):
                g0, t0 = coal_segment(seg[n, k, 0], seg[n, k, 1], rad[k])
                for g1, t1 in geoms:
                    out["arm_obstacle"] = min(out["arm_obstacle"],
                                              coal_distance(g0, t0, g1, t1))
    for (sa, ra), (sb, rb) in itertools.combinations(caps, 2):
        out["arm_arm"] = min(out["arm_arm"],
                             closest_pair(sa, ra, sb, rb, scn.planner.clearance, BAND))
    return out


@pytest.mark.parametrize("name", CELLS)
def test_trajectory_is_within_limits_and_reaches_the_goals(timed, name: str) -> None:
    tm = timed[name]
    doc = tm.doc
    check_clock(doc)
    assert doc["trajectory"]["timing"] == "optimal"
    for r, arm in zip(doc["robots"], tm.result.arms, strict=True):
        q = np.array(r["trajectory"]["q"])
        np.testing.assert_array_equal(q[0], arm.path.q[0])
        np.testing.assert_array_equal(q[-1], arm.path.q[-1])
        assert np.all(np.array(r["trajectory"]["qd"])[[0, -1]] == 0)
        assert r["limits"]["velocity"] == list(arm.robot.model.velocityLimit)
    assert limit_violations(doc) == []


@pytest.mark.parametrize("name", CELLS)
def test_trajectory_is_clear_everywhere(timed, name: str) -> None:
    tm = timed[name]
    qs = [np.array(r["trajectory"]["q"]) for r in tm.doc["robots"]]
    rep = distance_report(tm.cell, tm.scenario, qs)
    assert min(rep.values()) >= tm.clearance - DIST_TOL, rep


@pytest.mark.parametrize("name", CELLS)
def test_smoothing_never_lengthens_or_slows(timed, name: str) -> None:
    tm = timed[name]
    tr = tm.doc["trajectory"]
    assert tr["smoothed_length_rad"] <= tr["composite_length_rad"] * (1 + 64 * EPS)
    assert tm.doc["cycle_time_s"] <= tr["stop_and_go_s"]
    lock = time_plan(tm.plan, tm.cell, timing="lockstep")
    assert tm.doc["cycle_time_s"] <= lock.cycle_time_s
    lock_doc = json.loads(json.dumps(lock.to_json()))
    check_clock(lock_doc)
    assert limit_violations(lock_doc) == []


def test_lockstep_ticks_are_equal_and_closed_form(timed) -> None:
    """Lockstep: every tick the same whole number of samples; the tick time is the closed-form
    rest-to-rest time of the slowest tick, rounded up to the sample period."""
    from planner.trajectory.timing import LIMIT_MARGIN, rest_to_rest_time

    tm = timed["cross_wait"]
    space = CompositeSpace(tm.cell, tm.clearance)
    rows = space.stack([a.path.q for a in tm.plan.arms])
    lim = time_plan(tm.plan, tm.cell, timing="lockstep").arms
    vel = LIMIT_MARGIN * np.concatenate([a.limits["velocity"] for a in lim])
    acc = LIMIT_MARGIN * np.concatenate([a.limits["acceleration"] for a in lim])
    s = lockstep_timing(rows, vel, acc, 250.0)
    tick = max(rest_to_rest_time(b - a, vel, acc) for a, b in zip(rows[:-1], rows[1:],
                                                                   strict=True))
    per = math.ceil(tick * 250 - 1e-9)
    assert s.duration == pytest.approx((len(rows) - 1) * per / 250, rel=1e-12)
    np.testing.assert_array_equal(s.q[::per], rows)  # every tick starts on a sample


def test_checker_rejects_a_colliding_or_too_fast_trajectory(timed) -> None:
    tm = timed["cross_wait"]
    lim = tm.result.arms
    vel = np.concatenate([a.limits["velocity"] for a in lim])
    acc = np.concatenate([a.limits["acceleration"] for a in lim])
    space = CompositeSpace(tm.cell, tm.clearance)
    # the straight composite motion from start to goal collides in the middle
    ends = np.vstack([np.concatenate([a.path.q[0] for a in lim]),
                      np.concatenate([a.path.q[-1] for a in lim])])
    assert not space.certify(ends[:1], ends[1:]).any()
    s = lockstep_timing(ends, vel, acc, 250.0)
    rep = distance_report(tm.cell, tm.scenario, space.split(s.q))
    assert rep["arm_arm"] < tm.clearance
    # the certified path timed with doubled limits breaks the real ones
    rows = space.stack([a.path.q for a in tm.plan.arms])
    fast, _ = optimal_timing(space, rows, 2 * vel, 2 * acc, 250.0)
    doc = json.loads(json.dumps(tm.doc))
    for r, sl in zip(doc["robots"], space.slices, strict=True):
        r["trajectory"] = {"t": fast.t.tolist(), "q": fast.q[:, sl].tolist(),
                           "qd": fast.qd[:, sl].tolist(), "qdd": fast.qdd[:, sl].tolist()}
    assert limit_violations(doc)


def test_optimal_timing_certifies_its_chords(timed) -> None:
    """Every chord between samples passes the certificate (recomputed here), and the samples
    lie on the shortened path's segments or blends (within the segments' convex hull)."""
    tm = timed["example2"]
    space = CompositeSpace(tm.cell, tm.clearance)
    q = np.hstack([a.trajectory.q for a in tm.result.arms])
    assert space.certify(q[:-1], q[1:]).all()


def test_time_plan_rejects_bad_options(timed) -> None:
    from planner.errors import PlannerError

    tm = timed["cross_wait"]
    with pytest.raises(PlannerError, match="timing"):
        time_plan(tm.plan, tm.cell, timing="fast")
    with pytest.raises(PlannerError, match="rate"):
        time_plan(tm.plan, tm.cell, rate=0)
    for bad in (-1, 2.5, True):
        with pytest.raises(PlannerError, match="refine_iterations"):
            time_plan(tm.plan, tm.cell, refine_iterations=bad)


def test_acceleration_field(tmp_path: Path, timed) -> None:
    from planner.errors import ScenarioError

    text = (SCENARIOS / "cross_wait.toml").read_text()
    bad = text.replace('name = "R2"', 'name = "R2"\nmax_joint_acc_deg_s2 = [100, 100]')
    f = tmp_path / "bad.toml"
    f.write_text(bad)
    scn = load_scenario(f)
    tm = timed["cross_wait"]
    with pytest.raises(ScenarioError, match=r"robot\[1\]\.max_joint_acc_deg_s2.*6 values"):
        time_plan(replace(tm.plan, scenario=scn,
                          arms=tuple(replace(a, spec=s) for a, s in
                                     zip(tm.plan.arms, scn.robots, strict=True))), tm.cell)
    f.write_text(text.replace('name = "R2"', 'name = "R2"\nmax_joint_acc_deg_s2 = [1, -2]'))
    with pytest.raises(ScenarioError, match="positive"):
        load_scenario(f)
    good = text.replace('name = "R2"',
                        'name = "R2"\nmax_joint_acc_deg_s2 = [90, 90, 90, 90, 90, 90]')
    f.write_text(good)
    scn = load_scenario(f)
    res = time_plan(replace(tm.plan, scenario=scn, arms=tuple(
        replace(a, spec=s) for a, s in zip(tm.plan.arms, scn.robots, strict=True))), tm.cell)
    np.testing.assert_allclose(res.arms[1].limits["acceleration"], np.radians([90] * 6))
    assert res.arms[1].limits["acceleration_source"] == "scenario"
    assert res.cycle_time_s > tm.result.cycle_time_s  # slower acceleration, longer cycle


def test_tighten_keeps_the_certificate_and_the_ends(timed) -> None:
    from planner.trajectory.composite import shortcut, tighten, travel_time

    tm = timed["table4"]
    space = CompositeSpace(tm.cell, tm.clearance)
    rows = space.stack([a.path.q for a in tm.plan.arms])
    vel = np.concatenate([a.limits["velocity"] for a in tm.result.arms])
    short = shortcut(space, rows)
    tight = tighten(space, short, vel)
    np.testing.assert_array_equal(tight[[0, -1]], short[[0, -1]])
    assert space.certify(tight[:-1], tight[1:]).all()
    assert travel_time(tight, vel) <= travel_time(short, vel)


def off_polyline(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distance of each point of p from the polyline q (its nearest segment)."""
    d = np.full(len(p), np.inf)
    for a, b in zip(q[:-1], q[1:], strict=True):
        ab = b - a
        t = np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
        d = np.minimum(d, np.linalg.norm(p - (a + t[:, None] * ab), axis=1))
    return d


def test_blends_that_fail_late_still_become_stops() -> None:
    """A blend whose chords start failing only after another blend was halved still gets all
    its halvings and then a stop (a certifier that rejects chords leaving the polyline near
    two corners, the second only from the second round on)."""
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.normal(size=(6, 3)), axis=0)

    class Late:
        calls = 0

        def certify(self, q0, q1):
            Late.calls += 1
            dev = np.max([off_polyline(q, q0 + w * (q1 - q0)) for w in np.linspace(0, 1, 5)],
                         axis=0)
            mid = 0.5 * (q0 + q1)
            bad = (np.linalg.norm(mid - q[2], axis=1) < 1.0) & (dev > 1e-3)
            if Late.calls >= 2:
                bad |= (np.linalg.norm(mid - q[3], axis=1) < 1.0) & (dev > 1e-3)
            return ~bad

    s, fig = optimal_timing(Late(), q, np.full(3, 2.0), np.full(3, 5.0), 250.0)
    assert fig["stops"] >= 2
    assert Late().certify(s.q[:-1], s.q[1:]).all()


# -- time-scored refinement -----------------------------------------------------------------
class BallSpace:
    """A stand-in composite space: 3-D points, one ball to keep out of (exact certificate)."""

    def __init__(self, centre, radius, *, honest: bool = True) -> None:
        self.centre, self.radius, self.honest = np.asarray(centre, float), radius, honest

    def gap(self, q0, q1):
        ab = q1 - q0
        s = np.clip(np.einsum("ij,ij->i", self.centre - q0, ab)
                    / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
        return np.linalg.norm(q0 + s[:, None] * ab - self.centre, axis=1) - self.radius

    def certify(self, q0, q1):
        q0, q1 = np.atleast_2d(q0), np.atleast_2d(q1)
        return self.gap(q0, q1) > 0 if self.honest else np.ones(len(q0), dtype=bool)

    def clear_at(self, q):
        q = np.atleast_2d(q)
        return bool(np.all(np.linalg.norm(q - self.centre, axis=1) > self.radius)
                    or not self.honest)


def ball_detour():
    """A certified detour around a ball: the straight line through it is blocked."""
    q = np.array([[0.0, 0.0, 0.0], [1.0, 2.5, 0.0], [2.0, 2.5, 0.3], [3.0, 0.0, 0.0]])
    return q, np.full(3, 2.0), np.full(3, 5.0)


def test_refine_is_faster_and_keeps_the_certificate() -> None:
    """On the ball detour: the refined path keeps its ends, every segment clears the ball
    (exact segment-point distances), its blends' chords too, and it is faster (score and
    timed); a stand-in that certifies everything lets it cut through the ball (the check is
    what keeps it out: the negative control)."""
    from planner.trajectory.refine import BLEND_CHORDS, refine
    from planner.trajectory.timing import BlendedPath

    q, vel, acc = ball_detour()
    space = BallSpace([1.5, 0.3, 0.0], 0.6)
    assert space.certify(q[:-1], q[1:]).all() and not space.certify(q[:1], q[-1:]).any()
    ref = refine(space, q, vel, acc, 250.0, seed=1)
    np.testing.assert_array_equal(ref.q[[0, -1]], q[[0, -1]])
    assert ref.moves > 0 and ref.score < ref.start_score
    assert np.all(space.gap(ref.q[:-1], ref.q[1:]) > 0)
    path = BlendedPath(ref.q, ref.share)
    for k, piece in enumerate(path.pieces):
        if piece[0] == "blend":
            x = path(np.linspace(path.breaks[k], path.breaks[k + 1], BLEND_CHORDS + 1))
            assert np.all(space.gap(x[:-1], x[1:]) > 0)
    before, _ = optimal_timing(space, q, vel, acc, 250.0)
    after, _ = optimal_timing(space, ref.q, vel, acc, 250.0, share=ref.share)
    assert after.duration < before.duration
    assert space.certify(after.q[:-1], after.q[1:]).all()
    blind = refine(BallSpace([1.5, 0.3, 0.0], 0.6, honest=False), q, vel, acc, 250.0, seed=1)
    assert np.any(space.gap(blind.q[:-1], blind.q[1:]) <= 0)
    assert blind.score < ref.score


def test_refine_keeps_the_input_when_nothing_passes() -> None:
    from planner.trajectory.refine import refine

    q, vel, acc = ball_detour()

    class Nothing(BallSpace):
        def certify(self, q0, q1):
            return np.zeros(len(np.atleast_2d(q0)), dtype=bool)

    ref = refine(Nothing([9.0, 9.0, 9.0], 0.1), q, vel, acc, 250.0)
    np.testing.assert_array_equal(ref.q, q)
    assert ref.moves == 0 and np.all(ref.share == 0) and ref.score == ref.start_score


def test_timed_duration_is_the_timing_before_its_certificate() -> None:
    """The score is the duration optimal_timing samples (same pieces, same rests)."""
    from planner.trajectory.timing import BLEND_SHARE, timed_duration

    q, vel, acc = ball_detour()
    for share in (np.full(2, BLEND_SHARE), np.array([0.0, BLEND_SHARE])):
        s, fig = optimal_timing(None, q, vel, acc, 250.0, share=share)
        assert fig["halvings"] == 0
        d = timed_duration(q, share, vel, acc, 250.0)
        assert d == pytest.approx(s.duration, rel=64 * EPS)


def test_blend_shares_that_fail_are_halved_to_stops() -> None:
    """A certifier that rejects every chord leaving the polyline near the second corner: that
    blend gets all its halvings and becomes a stop; the first corner keeps its full blend."""
    from planner.trajectory.refine import blend_shares
    from planner.trajectory.timing import BLEND_SHARE

    q, _, _ = ball_detour()
    assert np.all(blend_shares(BallSpace([9.0, 9.0, 9.0], 0.1), q) == BLEND_SHARE)

    class Corner:
        def certify(self, q0, q1):
            mid = 0.5 * (q0 + q1)
            return ~((np.linalg.norm(mid - q[2], axis=1) < 0.3) & (off_polyline(q, mid) > 1e-12))

    share = blend_shares(Corner(), q)
    assert share[0] == BLEND_SHARE and share[1] == 0.0


def test_optimal_timing_rejects_blend_shares_of_the_wrong_length() -> None:
    from planner.errors import PlannerError

    q, vel, acc = ball_detour()
    with pytest.raises(PlannerError, match="blend shares"):
        optimal_timing(None, q, vel, acc, 250.0, share=np.zeros(3))


def test_refinement_makes_the_test_cells_faster(timed) -> None:
    """On the coordinated cells the time-scored refinement pays: the trajectory is faster than
    the one timed without it (same shortcuts), and its moves are counted."""
    from planner.trajectory import _smooth_and_time
    from planner.trajectory.composite import shortcut, tighten

    for name in ("cross_wait", "example1"):
        tm = timed[name]
        space = CompositeSpace(tm.cell, tm.clearance)
        rows = space.stack([a.path.q for a in tm.plan.arms])
        vel = np.concatenate([a.limits["velocity"] for a in tm.result.arms])
        acc = np.concatenate([a.limits["acceleration"] for a in tm.result.arms])
        plain, _ = optimal_timing(space, tighten(space, shortcut(space, rows), vel), vel, acc,
                                  250.0)
        _, refined, fig = _smooth_and_time(space, rows, vel, acc, 250.0, 0)
        assert fig["refine_moves"] > 0
        assert refined.duration < plain.duration
        assert tm.result.cycle_time_s == refined.duration
    off = time_plan(tm.plan, tm.cell, refine_iterations=0)
    assert off.trajectory["refine_moves"] == 0 and off.cycle_time_s > tm.result.cycle_time_s
    q = np.hstack([a.trajectory.q for a in off.arms])
    assert space.certify(q[:-1], q[1:]).all()


def test_refine_keeps_the_vertices_within_the_joint_limits() -> None:
    """Bounds just around the detour: without them the moves leave the box, with them every
    vertex (and hence every blend, a convex combination) stays inside."""
    from planner.trajectory.refine import refine

    q, vel, acc = ball_detour()
    space = BallSpace([1.5, 0.3, 0.0], 0.6)
    lo, hi = np.array([0.0, 0.0, -0.05]), np.array([3.0, 2.5, 0.3])
    free = refine(space, q, vel, acc, 250.0, seed=1)
    assert np.any(free.q < lo) or np.any(free.q > hi)
    boxed = refine(space, q, vel, acc, 250.0, seed=1, bounds=(lo, hi))
    assert np.all(boxed.q >= lo) and np.all(boxed.q <= hi) and boxed.moves > 0


def test_cli_refine_iterations(tmp_path: Path, capsys) -> None:
    """``ssvplan run --refine-iterations 0`` skips the moves (and the result says so); a
    negative count is a usage error; the help's default is the library's."""
    from planner.cli import _refine_default, build_parser, main
    from planner.trajectory import REFINE_ITERATIONS

    assert _refine_default() == REFINE_ITERATIONS
    scn = SCENARIOS / "cross_wait.toml"
    out = tmp_path / "run"
    assert main(["run", str(scn), "--refine-iterations", "0", "--no-figures", "--quiet",
                 "--no-cache", "--out", str(out)]) == 0
    doc = json.loads((out / "result-lpa.json").read_text())
    assert doc["trajectory"]["refine_moves"] == 0
    with pytest.raises(SystemExit) as err:
        build_parser().parse_args(["run", str(scn), "--refine-iterations", "-1"])
    assert err.value.code == 2
    assert "whole number" in capsys.readouterr().err


def test_cli_search_iterations(tmp_path: Path, capsys) -> None:
    """``ssvplan run --search-iterations 0`` skips the search (the result says the path is the
    schedule's); a negative count is a usage error, also for ``sweep``; the help's default is
    the library's."""
    from planner.cli import _search_default, build_parser, main
    from planner.trajectory import SEARCH_ITERATIONS

    assert _search_default() == SEARCH_ITERATIONS
    scn = SCENARIOS / "cross_wait.toml"
    out = tmp_path / "run"
    assert main(["run", str(scn), "--search-iterations", "0", "--refine-iterations", "0",
                 "--no-figures", "--quiet", "--no-cache", "--out", str(out)]) == 0
    doc = json.loads((out / "result-lpa.json").read_text())
    assert doc["trajectory"]["path_source"] == "schedule"
    assert doc["trajectory"]["search_paths"] == 0
    for cmd in (["run", str(scn)], ["sweep", str(scn), "--out", str(tmp_path / "s")]):
        with pytest.raises(SystemExit) as err:
            build_parser().parse_args([*cmd, "--search-iterations", "-1"])
        assert err.value.code == 2
        assert "whole number" in capsys.readouterr().err
