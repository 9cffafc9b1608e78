"""The coordinated planner (Section 3.3 of the paper): phase 1, phase 2, results, CLI.

Oracles independent of the code under test:

* a dense lockstep replay of every path (joints interpolated linearly,
  ``SAMPLES_PER_STEP`` samples per step), with the arm-arm and arm-obstacle
  distances computed by coal (capsules from ``Robot.capsules_in_world``,
  obstacles rebuilt from the TOML numbers, rectangles as flat coal boxes with
  a swept-sphere radius);
* forward kinematics with Pinocchio from the URDF, base and end-effector frame
  written in the result file (not the batched kinematics of ``robots.chain``);
* rotations from roll-pitch-yaw written out here (``Rz Ry Rx``);
* the planner's own episode log, recounted.

The scenarios are in ``tests/scenarios`` (small grids, a few seconds each).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
from coal_oracle import coal_distance, coal_segment

from planner.cli import main
from planner.coordination import first_collision, plan, prepare_cell
from planner.results import TABLE_ROWS, table_ii
from planner.world.scenario import load_scenario

SCENARIOS = Path(__file__).parent / "scenarios"
#: Interpolated configurations per lockstep step in the replay (the planner
#: certifies the motion between steps; 64 samples are far denser than needed
#: to see any of the collisions of these scenarios: the tools are 0.1 m wide).
SAMPLES_PER_STEP = 64
#: Tolerance on distances from coal [m].
DIST_TOL = 1e-6
#: Tolerance on FK positions and orientations [m], [-].
FK_TOL = 1e-6
#: Pairs whose bounding spheres are this far beyond the clearance need no coal call [m].
PREFILTER = 0.01

METRIC_KEYS = {
    "replanning_episodes", "cspace_nodes", "cspace_nodes_final", "removed_nodes",
    "nodes_searched_last", "nodes_searched_total", "nodes_searched_phase1",
    "coordinated_length_mm", "uncoordinated_length_mm", "deviation_mm",
}


# -- independent helpers ---------------------------------------------------------------
def rpy_matrix(rpy) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll), written out."""
    r, p, y = (float(v) for v in rpy)
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def base_pose(xyz, rpy) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rpy_matrix(rpy)
    out[:3, 3] = xyz
    return out


class PinArm:
    """Forward kinematics with Pinocchio from a URDF, a base pose and a frame."""

    def __init__(self, urdf: str, base: np.ndarray, ee_frame: str) -> None:
        self.model = pin.buildModelFromUrdf(urdf)
        self.data = self.model.createData()
        self.base = np.asarray(base, dtype=float)
        assert self.model.existFrame(ee_frame), ee_frame
        self.fid = self.model.getFrameId(ee_frame)

    def pose(self, q) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.base @ self.data.oMf[self.fid].homogeneous

    def positions(self, qs) -> np.ndarray:
        return np.array([self.pose(q)[:3, 3] for q in qs])


def pin_arms(doc: dict) -> list[PinArm]:
    """Independent FK for every arm of a result document."""
    return [PinArm(r["urdf"], np.array(r["base"]), r["ee_frame"]) for r in doc["robots"]]


def polyline_length(points: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def coal_obstacles(toml_doc: dict) -> list[tuple[str, object, object, np.ndarray, float]]:
    """(name, geometry, transform, bounding centre, bounding radius) from the TOML numbers."""
    out = []
    for o in toml_doc.get("obstacle", []):
        tf = coal.Transform3s()
        if o["shape"] == "sphere":
            c = np.array(o["center"], dtype=float)
            tf.setTranslation(c)
            out.append((o["name"], coal.Sphere(o["radius"]), tf, c, o["radius"]))
        elif o["shape"] == "capsule":
            a, b = np.array(o["a"], dtype=float), np.array(o["b"], dtype=float)
            geom, tf = coal_segment(a, b, o["radius"])
            out.append((o["name"], geom, tf, 0.5 * (a + b),
                        0.5 * np.linalg.norm(b - a) + o["radius"]))
        else:
            hx, hy = o["half_extents"]
            box = coal.Box(2 * hx, 2 * hy, 0.0)
            box.setSweptSphereRadius(o["radius"])
            c = np.array(o["center"], dtype=float)
            tf.setRotation(rpy_matrix(o["rpy"]))
            tf.setTranslation(c)
            out.append((o["name"], box, tf, c, math.hypot(hx, hy) + o["radius"]))
    return out


def lockstep_samples(paths: list[np.ndarray], per_step: int) -> list[np.ndarray]:
    """Every arm at step min(t, len - 1), joints linear in between, per_step samples a step."""
    t_max = max(len(p) for p in paths)
    s = np.arange(per_step) / per_step
    out = []
    for p in paths:
        idx = np.minimum(np.arange(t_max), len(p) - 1)
        q = p[idx]
        if t_max == 1:
            out.append(q.copy())
            continue
        q0, q1 = q[:-1], q[1:]
        dense = q0[:, None, :] + s[None, :, None] * (q1 - q0)[:, None, :]
        out.append(np.vstack([dense.reshape(-1, q.shape[1]), q[-1:]]))
    return out


def replay(robots, paths: list[np.ndarray], toml_doc: dict, clearance: float,
           per_step: int = SAMPLES_PER_STEP) -> dict:
    """Dense lockstep replay with coal.

    Returns the smallest arm-arm and arm-obstacle distances found with where
    they occur, and the lists of violations (distance < clearance - DIST_TOL).
    """
    qs = lockstep_samples(paths, per_step)
    caps = [r.capsules_in_world(q) for r, q in zip(robots, qs, strict=True)]
    names = [[c.name for c in r.capsules] for r in robots]
    obstacles = coal_obstacles(toml_doc)
    res = {"arm_arm": (math.inf, None), "arm_obstacle": (math.inf, None),
           "arm_arm_bad": [], "arm_obstacle_bad": [], "samples": len(qs[0]), "coal_calls": 0}

    def bounding(seg, radii):
        centre = 0.5 * (seg[..., 0, :] + seg[..., 1, :])
        rad = 0.5 * np.linalg.norm(seg[..., 1, :] - seg[..., 0, :], axis=-1) + radii
        return centre, rad

    def record(kind, d, where):
        if d < res[kind][0]:
            res[kind] = (d, where)
        if d < clearance - DIST_TOL:
            res[kind + "_bad"].append((d, where))

    for a in range(len(robots)):
        sa, ra = caps[a]
        ca, rba = bounding(sa, ra)
        for b in range(a + 1, len(robots)):
            sb, rb = caps[b]
            cb, rbb = bounding(sb, rb)
            lower = (np.linalg.norm(ca[:, :, None, :] - cb[:, None, :, :], axis=-1)
                     - rba[:, :, None] - rbb[:, None, :])
            for n, ka, kb in zip(*np.nonzero(lower < clearance + PREFILTER), strict=True):
                g0, t0 = coal_segment(sa[n, ka, 0], sa[n, ka, 1], ra[ka])
                g1, t1 = coal_segment(sb[n, kb, 0], sb[n, kb, 1], rb[kb])
                res["coal_calls"] += 1
                record("arm_arm", coal_distance(g0, t0, g1, t1),
                       (n / per_step, a, names[a][ka], b, names[b][kb]))
        for name, geom, tf, oc, orad in obstacles:
            lower = np.linalg.norm(ca - oc, axis=-1) - rba - orad
            for n, ka in zip(*np.nonzero(lower < clearance + PREFILTER), strict=True):
                g0, t0 = coal_segment(sa[n, ka, 0], sa[n, ka, 1], ra[ka])
                res["coal_calls"] += 1
                record("arm_obstacle", coal_distance(g0, t0, geom, tf),
                       (n / per_step, a, names[a][ka], name))
    return res


class EpisodeLog:
    """Collects the planner's episode lines and the nodes each arm lost."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def __call__(self, line: str) -> None:
        self.lines.append(line)

    def removed(self) -> dict[str, list[tuple[int, int, int]]]:
        out: dict[str, list[tuple[int, int, int]]] = {}
        for line in self.lines:
            assert "removing " in line, line
            tail = line.split("removing ", 1)[1]
            found = re.findall(r"(\w+)\[(-?\d+), (-?\d+), (-?\d+)\]", tail)
            assert found, line
            for name, i, j, k in found:
                out.setdefault(name, []).append((int(i), int(j), int(k)))
        return out


class Run:
    """One scenario: its TOML, the prepared cell and both plans (with logs)."""

    def __init__(self, file: str) -> None:
        self.path = SCENARIOS / file
        self.toml = tomllib.loads(self.path.read_text())
        self.scenario = load_scenario(self.path)
        self.cell = prepare_cell(self.scenario)
        self.logs: dict[str, EpisodeLog] = {}
        self._replays: dict[str, dict] = {}
        self.progress: dict[str, int] = {}
        self.results = {}
        for algo in ("lpa", "astar"):
            log = EpisodeLog()
            count = [0]

            def progress(label, done, total, count=count):
                if label == "replanning":
                    count[0] += 1

            self.results[algo] = plan(self.scenario, algo, cell=self.cell, log=log,
                                      progress=progress)
            self.logs[algo] = log
            self.progress[algo] = count[0]

    @property
    def clearance(self) -> float:
        return self.toml.get("planner", {}).get("clearance", 0.005)

    def replay(self, paths) -> dict:
        return replay(self.cell.robots, [np.asarray(p) for p in paths], self.toml,
                      self.clearance)

    def replay_of(self, which: str) -> dict:
        """Replay of ``"phase1"`` (the same for both algorithms), ``"lpa"`` or ``"astar"``."""
        if which not in self._replays:
            if which == "phase1":
                paths = [a.uncoordinated.q for a in self.results["lpa"].arms]
            else:
                paths = [a.path.q for a in self.results[which].arms]
            self._replays[which] = self.replay(paths)
        return self._replays[which]


@pytest.fixture(scope="module")
def swap() -> Run:
    return Run("swap.toml")


@pytest.fixture(scope="module")
def ring4() -> Run:
    return Run("ring4.toml")


@pytest.fixture(scope="module")
def ur5_pair() -> Run:
    return Run("ur5_pair.toml")


@pytest.fixture(scope="module")
def deadlock() -> Run:
    return Run("deadlock.toml")


@pytest.fixture(scope="module")
def deadlock_between() -> Run:
    return Run("deadlock_between.toml")


@pytest.fixture(scope="module")
def swap_replays(swap: Run) -> dict:
    """Dense replays of the phase-1 paths and of both coordinated results."""
    return {k: swap.replay_of(k) for k in ("phase1", "lpa", "astar")}


ALGOS = ["lpa", "astar"]


# -- 1. coordination succeeds where the uncoordinated paths collide -----------------------
def test_swap_phase1_paths_collide(swap: Run, swap_replays: dict) -> None:
    res = swap.results["lpa"]
    col = first_collision(swap.cell.robots, [a.uncoordinated for a in res.arms],
                          swap.clearance)
    assert col is not None and col.step > 0
    assert col.pairs == ((0, 1),)
    # the independent replay agrees: the tools meet
    bad = swap_replays["phase1"]["arm_arm_bad"]
    assert bad, "the phase-1 paths of swap.toml should collide"
    d, where = swap_replays["phase1"]["arm_arm"]
    assert d < 0.0  # they interpenetrate, not merely come closer than the clearance
    assert {where[2], where[4]} == {"link6_0"}


@pytest.mark.parametrize("algo", ALGOS)
def test_swap_coordinates(swap: Run, algo: str) -> None:
    res = swap.results[algo]
    assert res.status == "coordinated", res.failure
    assert res.ok and res.failure is None
    assert res.algorithm == {"lpa": "lpa*", "astar": "a*"}[algo]
    assert res.episodes > 0
    assert first_collision(swap.cell.robots, [a.path for a in res.arms], swap.clearance) is None
    # coordination made at least one arm deviate from its phase-1 path
    assert any(a.metrics["deviation_mm"] > 1.0 for a in res.arms)
    assert [a.name for a in res.arms] == ["R1", "R2"]


# -- 2. dense replay with coal ----------------------------------------------------------
@pytest.mark.parametrize("algo", ALGOS)
def test_swap_coordinated_paths_clear_in_dense_replay(swap: Run, swap_replays: dict,
                                                      algo: str) -> None:
    rep = swap_replays[algo]
    assert rep["samples"] > 10 * SAMPLES_PER_STEP
    assert rep["coal_calls"] > 0
    assert rep["arm_arm_bad"] == []
    assert rep["arm_obstacle_bad"] == []
    # the replay looked at near misses, not only at far-apart bodies
    assert min(rep["arm_arm"][0], rep["arm_obstacle"][0]) < 0.2


def test_swap_phase1_paths_clear_of_obstacles(swap_replays: dict) -> None:
    assert swap_replays["phase1"]["arm_obstacle_bad"] == []


def test_replay_detects_an_obstacle_on_the_path(swap: Run) -> None:
    """The obstacle half of the oracle can fail: put a ball on R1's coordinated path."""
    res = swap.results["lpa"]
    arm = res.arms[0]
    mid = arm.path.q[len(arm.path.q) // 2]
    tip = arm.robot.ee_position(mid)
    doc = dict(swap.toml)
    doc["obstacle"] = [{"name": "intruder", "shape": "rectangle", "center": tip.tolist(),
                        "rpy": [0.3, 0.2, 0.1], "half_extents": [0.01, 0.01], "radius": 0.0}]
    rep = replay(swap.cell.robots, [a.path.q for a in res.arms], doc, swap.clearance)
    assert rep["arm_obstacle_bad"]


# -- 3. end points, joint steps, nodes --------------------------------------------------
def check_paths(run: Run, res) -> None:
    """Start/goal, orientation, joint steps and node positions of every path of a result."""
    doc = res.to_json()
    arms = pin_arms(doc)
    grid = run.toml["grid"]
    lower, resolution = np.array(grid["lower"], dtype=float), float(grid["resolution"])
    max_step = math.radians(run.toml.get("planner", {}).get("max_joint_step_deg", 20.0))
    for i, (arm, fk, spec) in enumerate(zip(res.arms, arms, run.toml["robot"], strict=True)):
        cs = run.cell.cspaces[i]
        for path in (arm.path, arm.uncoordinated):
            q = np.asarray(path.q)
            assert q.ndim == 2 and q.shape[1] == arm.robot.nq and len(q) >= 2
            assert len(path.nodes) == len(q)
            np.testing.assert_array_equal(q[0], run.cell.start_q[i])
            np.testing.assert_array_equal(q[-1], run.cell.goal_q[i])
            if "start_q_deg" in spec:
                np.testing.assert_allclose(q[0], np.radians(spec["start_q_deg"]), atol=1e-12)
                start = fk.pose(np.radians(spec["start_q_deg"]))[:3, 3]
            else:
                start = np.array(spec["start"])
            if "goal_q_deg" in spec:
                np.testing.assert_allclose(q[-1], np.radians(spec["goal_q_deg"]), atol=1e-12)
                goal = fk.pose(np.radians(spec["goal_q_deg"]))[:3, 3]
            else:
                goal = np.array(spec["goal"])
            poses = [fk.pose(x) for x in q]
            assert np.linalg.norm(poses[0][:3, 3] - start) <= FK_TOL
            assert np.linalg.norm(poses[-1][:3, 3] - goal) <= FK_TOL
            if spec.get("orientation", "fixed") == "fixed" and "orientation_rpy" in spec:
                want = rpy_matrix(spec["orientation_rpy"])
                for k, p in enumerate(poses):
                    assert np.abs(p[:3, :3] - want).max() <= FK_TOL, (arm.name, k)
            steps = np.abs(np.diff(q, axis=0)).max(axis=1)
            assert steps.max() <= max_step + 1e-9, (arm.name, steps.max())
            assert np.all((q >= arm.robot.lower - 1e-9) & (q <= arm.robot.upper + 1e-9))
            for k, node in enumerate(path.nodes):
                if node is None:
                    assert k in (0, len(q) - 1), "only the start and goal may be off the grid"
                    continue
                assert node in cs, (arm.name, node)
                want = lower + resolution * np.asarray(node, dtype=float)
                assert np.linalg.norm(poses[k][:3, 3] - want) <= FK_TOL, (arm.name, k, node)
            inner = [n for n in path.nodes[1:-1]]
            assert None not in inner
            assert len(set(inner)) == len(inner), "a path visits a node twice"
        # the phase-1 end effector path has the reported length
        pts = fk.positions(arm.path.q)
        assert abs(polyline_length(pts) - arm.path.length) <= 1e-9


@pytest.mark.parametrize("algo", ALGOS)
def test_swap_paths_start_goal_steps_nodes(swap: Run, algo: str) -> None:
    check_paths(swap, swap.results[algo])


@pytest.mark.parametrize("algo", ALGOS)
def test_removed_nodes_are_avoided(swap: Run, algo: str) -> None:
    res = swap.results[algo]
    removed = swap.logs[algo].removed()
    assert set(removed) <= {"R1", "R2"} and removed
    for i, arm in enumerate(res.arms):
        lost = removed.get(arm.name, [])
        assert len(set(lost)) == len(lost), "a node was removed twice"
        assert not set(lost) & set(arm.path.nodes)
        assert {swap.cell.start_node[i], swap.cell.goal_node[i]}.isdisjoint(lost)
        assert all(n in swap.cell.cspaces[i] for n in lost)


def test_reused_cell_plans_deterministically(swap: Run) -> None:
    again = plan(swap.scenario, "lpa", cell=swap.cell)
    first = swap.results["lpa"]
    assert again.episodes == first.episodes
    for a, b in zip(first.arms, again.arms, strict=True):
        np.testing.assert_array_equal(a.path.q, b.path.q)
        assert a.path.nodes == b.path.nodes
        assert a.metrics == b.metrics


# -- 4. Table II numbers of the result file ----------------------------------------------
@pytest.mark.parametrize("algo", ALGOS)
def test_table_ii_numbers_match_paths(swap: Run, algo: str) -> None:
    res = swap.results[algo]
    doc = json.loads(json.dumps(res.to_json()))
    arms = pin_arms(doc)
    log = swap.logs[algo]
    removed = log.removed()
    assert doc["episodes"] == res.episodes == len(log.lines) == swap.progress[algo]
    for i, (r, fk) in enumerate(zip(doc["robots"], arms, strict=True)):
        m = r["metrics"]
        assert set(m) >= METRIC_KEYS
        assert {k for k, _, _ in TABLE_ROWS} <= set(m)
        coord = polyline_length(fk.positions(r["path"]["q"]))
        unco = polyline_length(fk.positions(r["uncoordinated"]["q"]))
        assert m["coordinated_length_mm"] == pytest.approx(coord * 1e3, abs=1e-6)
        assert m["uncoordinated_length_mm"] == pytest.approx(unco * 1e3, abs=1e-6)
        assert r["path"]["length"] == pytest.approx(coord, abs=1e-9)
        assert r["uncoordinated"]["length"] == pytest.approx(unco, abs=1e-9)
        assert m["deviation_mm"] == pytest.approx((coord - unco) * 1e3, abs=1e-6)
        lost = removed.get(r["name"], [])
        assert m["replanning_episodes"] == len(lost)
        assert m["removed_nodes"] == len(lost)
        assert 0 < m["replanning_episodes"] <= doc["episodes"]
        assert m["cspace_nodes"] == len(swap.cell.cspaces[i])
        assert m["cspace_nodes_final"] == m["cspace_nodes"] - len(lost)
        for k in ("nodes_searched_last", "nodes_searched_total", "nodes_searched_phase1"):
            assert isinstance(m[k], int) and m[k] >= 0
        assert m["nodes_searched_last"] <= m["nodes_searched_total"]
        if algo == "astar":  # A* with a consistent heuristic expands a node at most once
            assert m["nodes_searched_last"] <= m["cspace_nodes_final"]
        # the phase-1 path is A*-optimal: never longer than the coordinated one
        assert unco <= coord + 1e-9
    # the lockstep makes arms that wait at the goal; the step count is the longest path
    assert doc["status"] == "coordinated"


# -- 5. A* and LPA* --------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["swap", "ring4", "ur5_pair"])
def test_phase1_identical_for_astar_and_lpa(name: str, request: pytest.FixtureRequest) -> None:
    run: Run = request.getfixturevalue(name)
    lpa, ast = run.results["lpa"], run.results["astar"]
    for a, b in zip(lpa.arms, ast.arms, strict=True):
        np.testing.assert_array_equal(a.uncoordinated.q, b.uncoordinated.q)
        assert a.uncoordinated.nodes == b.uncoordinated.nodes
        assert a.uncoordinated.length == b.uncoordinated.length


def test_lpa_expands_no_more_than_astar_on_swap(swap: Run) -> None:
    """On swap.toml LPA* replans with fewer expansions than A* from scratch, arm by arm.

    This is not a theorem: LPA* may expand a node twice (once over-, once
    under-consistent), and on a tiny graph an A* from scratch can win for one
    arm (ring4.toml, R2: 15 LPA* expansions against 13 for A*, see the next
    test). On swap.toml (about 1,200 nodes per arm, 12 episodes) the reuse pays.
    """
    lpa, ast = swap.results["lpa"], swap.results["astar"]
    assert lpa.episodes == ast.episodes  # same removals: see the logs
    assert swap.logs["lpa"].lines == swap.logs["astar"].lines
    for a, b in zip(lpa.arms, ast.arms, strict=True):
        assert a.metrics["nodes_searched_total"] <= b.metrics["nodes_searched_total"]
        assert a.metrics["nodes_searched_total"] > 0


def test_lpa_expands_no_more_than_astar_in_total_on_ring4(ring4: Run) -> None:
    lpa, ast = ring4.results["lpa"], ring4.results["astar"]
    assert ring4.logs["lpa"].lines == ring4.logs["astar"].lines
    total = [sum(a.metrics["nodes_searched_total"] for a in r.arms) for r in (lpa, ast)]
    assert total[0] <= total[1]


# -- 6. deadlock -------------------------------------------------------------------------
@pytest.mark.parametrize("algo", ALGOS)
def test_deadlock_is_reported(deadlock: Run, algo: str) -> None:
    res = deadlock.results[algo]
    assert res.status == "failed" and not res.ok
    f = res.failure
    assert f is not None
    assert f.reason == "deadlock"
    assert set(f.robots) == {"R1", "R2"}
    assert "R1" in f.message and "R2" in f.message
    assert f.step is not None and f.step >= 1
    assert {r for r, _ in f.links} == {"R1", "R2"}
    doc = json.loads(json.dumps(res.to_json()))
    assert doc["status"] == "failed"
    assert doc["failure"]["reason"] == "deadlock"
    assert set(doc["failure"]["robots"]) == {"R1", "R2"}
    assert "R1" in doc["failure"]["message"] and "R2" in doc["failure"]["message"]
    # the paths kept are the phase-1 ones, and they do collide (replay oracle)
    rep = deadlock.replay([a.path.q for a in res.arms])
    assert rep["arm_arm_bad"]


@pytest.mark.parametrize("algo", ALGOS)
def test_collision_between_steps_is_not_a_false_deadlock(deadlock_between: Run,
                                                         algo: str) -> None:
    """Issue 11: the first collision lies in the motion into a step of starts/goals only.

    The nodes the arms move from are neither, so removing them coordinates the
    arms (the planner used to stop with a false "deadlock" after 0 episodes).
    """
    run = deadlock_between
    phase1 = [a.uncoordinated for a in run.results[algo].arms]
    col = first_collision(run.cell.robots, phase1, run.clearance)
    assert col is not None and col.moving  # between steps col.step - 1 and col.step
    # the configurations at col.step itself are all starts or goals (the trap) ...
    for a, b in col.pairs:
        for arm in (a, b):
            nodes = phase1[arm].nodes
            k = min(col.step, len(nodes) - 1)
            assert k in (0, len(nodes) - 1)
    # ... and the independent replay sees the collision of the phase-1 paths
    rep = run.replay([p.q for p in phase1])
    assert rep["arm_arm_bad"]
    res = run.results[algo]
    assert res.status == "coordinated", res.failure
    assert res.episodes >= 1
    # independent dense replay (coal): the coordinated arms stay apart by the clearance
    rep = run.replay([a.path.q for a in res.arms])
    assert not rep["arm_arm_bad"] and not rep["arm_obstacle_bad"]
    assert rep["arm_arm"][0] >= run.clearance - DIST_TOL


@pytest.mark.parametrize("algo", ALGOS)
def test_deadlock_message_names_what_the_configurations_are(deadlock: Run, algo: str) -> None:
    res = deadlock.results[algo]
    f = res.failure
    assert f is not None and f.reason == "deadlock"
    # every configuration the message names is, by the paths, the start or goal it says
    named = re.findall(r"(R\d) step (\d+): (start|goal|via) \((off grid|node \[[-\d, ]+\])\)",
                       f.message)
    assert named, f.message
    arms = {a.name: a for a in res.arms}
    for robot, step, role, where in named:
        path = arms[robot].path
        k = min(int(step), len(path.nodes) - 1)
        assert role == ("start" if k == 0 else "goal" if k == len(path.nodes) - 1 else "via")
        assert role != "via"  # a deadlock is declared only when nothing else could be removed
        node = path.nodes[k]
        assert where == ("off grid" if node is None else f"node {list(node)}")
    assert {r for r, *_ in named} == set(f.robots)


@pytest.mark.parametrize("algo", ALGOS)
def test_table_ii_reports_no_last_episode_for_an_arm_without_one(deadlock: Run,
                                                                 algo: str) -> None:
    """Issue 11: "nodes searched (last episode)" is "-" (null), not phase 1's figure."""
    res = deadlock.results[algo]
    text = table_ii([res])
    row = next(line for line in text.splitlines() if "(last episode)" in line)
    for arm in res.arms:
        assert arm.metrics["replanning_episodes"] == 0
        assert arm.metrics["nodes_searched_last"] is None
        assert arm.metrics["nodes_searched_phase1"] > 0
    assert row.split()[-len(res.arms):] == ["-"] * len(res.arms)
    doc = json.loads(json.dumps(res.to_json()))
    assert all(r["metrics"]["nodes_searched_last"] is None for r in doc["robots"])


def test_deadlock_cli_fails_but_writes_results(tmp_path: Path,
                                               capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    rc = main(["run", str(SCENARIOS / "deadlock.toml"), "--algorithm", "both", "--out", str(out),
               "--no-figures", "--no-cache", "--quiet"])
    err = capsys.readouterr().err
    assert rc != 0
    assert "R1" in err and "R2" in err
    for algo in ALGOS:
        doc = json.loads((out / f"result-{algo}.json").read_text())
        assert doc["status"] == "failed"
        assert doc["failure"]["reason"] == "deadlock"
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]


def test_start_on_a_grid_node_adds_no_zero_length_step(deadlock: Run) -> None:
    res = deadlock.results["lpa"]
    doc = res.to_json()
    for arm, fk in zip(res.arms, pin_arms(doc), strict=True):
        pts = fk.positions(arm.path.q)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        assert seg.min() > 1e-6, (arm.name, seg)
        # start and goal are adjacent grid nodes: one step
        assert len(arm.path.q) == 2, (arm.name, arm.path.nodes)


def test_max_episodes_is_reported() -> None:
    """small.toml needs 7 episodes; with 2 allowed coordination stops with max_episodes."""
    base = load_scenario(SCENARIOS / "small.toml")
    scn = dataclasses.replace(base, planner=dataclasses.replace(base.planner, max_episodes=2))
    res = plan(scn, "lpa")
    assert res.status == "failed"
    assert res.failure.reason == "max_episodes"
    assert res.episodes == 2
    assert set(res.failure.robots) == {"R1", "R2"}
    assert "2" in res.failure.message
    doc = res.to_json()
    assert doc["failure"]["reason"] == "max_episodes" and doc["episodes"] == 2
    # with the default budget the same cell coordinates
    assert plan(base, "lpa").status == "coordinated"


def test_connector_certificates_are_kept_per_arm_and_obstacle_set(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """arm_path decides a connector once per arm and obstacle set, as a fresh check would.

    Every episode asks about the same start and goal connectors again: the second
    plan on a prepared cell certifies none of them, and gives the same paths. Another
    obstacle set (here one that blocks the goal connector) is certified afresh, so a
    kept decision never stands in for another set's.
    """
    from planner.coordination import paths as paths_mod
    from planner.ssv import Sphere
    from planner.world import Obstacles

    scn = load_scenario(SCENARIOS / "small.toml")
    cell = prepare_cell(scn)
    first = plan(scn, "lpa", cell=cell)
    assert any(a.joins for a in cell.arms)  # connectors were decided and kept
    calls = []
    real = paths_mod.check_motions
    monkeypatch.setattr(paths_mod, "check_motions",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    again = plan(scn, "lpa", cell=cell)
    assert not calls
    for a, b in zip(first.arms, again.arms, strict=True):
        assert np.array_equal(a.path.q, b.path.q)
    # every kept decision is what a fresh certificate says
    arm = cell.arms[0]
    opts = arm.cspace.options
    assert list(arm.joins) == [id(cell.obstacles)] and arm.joins[id(cell.obstacles)][0] is (
        cell.obstacles)
    table = arm.joins[id(cell.obstacles)][1]
    for (qa, qb), kept in table.items():
        q0, q1 = (np.frombuffer(x, dtype=float) for x in (qa, qb))
        assert kept == bool(real(arm.bodies, q0, q1, cell.obstacles, opts.clearance,
                                 max_depth=opts.max_depth)[0])
    # another obstacle set: a sphere on the arm's start and goal end effectors
    nodes = tuple(n for n in first.arms[0].path.nodes if n is not None)
    kept = dict(table)
    blocker = Obstacles([Sphere(arm.robot.ee_position(q), 0.05)
                         for q in (arm.start_q, arm.goal_q)])
    paths_mod.arm_path(arm, blocker, nodes)
    fresh = arm.joins[id(blocker)][1]
    assert calls and fresh and not any(fresh.values())  # asked afresh, and blocked
    assert arm.joins[id(cell.obstacles)][1] == kept  # the cell's decisions stand
    # a set at the address of a freed one is not taken for it
    arm.joins[id(blocker)] = (Obstacles([]), {k: True for k in fresh})
    n_calls = len(calls)
    paths_mod.arm_path(arm, blocker, nodes)
    assert len(calls) > n_calls and arm.joins[id(blocker)][0] is blocker


@pytest.mark.parametrize("cspace", ["full", "lazy"])
def test_connectors_certified_in_a_batch_are_decided_as_alone(
        monkeypatch: pytest.MonkeyPatch, cspace: str) -> None:
    """ur5_panda's episodes ask about each end's connectors again and again: from the second
    one on, arm_path certifies all of an end's motions to its node's neighbours at once
    (lazy: the arms' nodes are all evaluated at once, so asking for the neighbours
    evaluates nothing). Every batched decision is the single motion's certificate, and
    the plan is the one without batches (``BATCH_AT`` out of reach), a lazy Cspace
    evaluated and certified the same; a flipped entry fails the comparison."""
    from planner.coordination import paths as paths_mod

    scn = load_scenario(SCENARIOS / "ur5_panda.toml")
    scn = dataclasses.replace(scn, planner=dataclasses.replace(scn.planner, cspace=cspace))
    real = paths_mod.check_motions

    def run(batch_at: int):
        monkeypatch.setattr(paths_mod, "BATCH_AT", batch_at)
        cell = prepare_cell(scn)
        calls = []
        monkeypatch.setattr(paths_mod, "check_motions",
                            lambda *a, **k: calls.append(len(a[1])) or real(*a, **k))
        res = plan(scn, "lpa", cell=cell, coordination="auto")
        monkeypatch.setattr(paths_mod, "check_motions", real)
        return cell, res, calls

    cell, res, calls = run(2)
    cell_alone, alone, single = run(10**9)
    assert max(calls) > 1 and max(single) == 1 and len(calls) < len(single)
    for a, b in zip(res.arms, alone.arms, strict=True):
        assert np.array_equal(a.path.q, b.path.q) and a.metrics == b.metrics
    for a, b in zip(cell.arms, cell_alone.arms, strict=True):
        assert getattr(a.cspace, "at_once", True)
        if cspace == "lazy":
            sa, sb = a.cspace.snapshot(), b.cspace.snapshot()
            assert sa.keys() == sb.keys() and all(np.array_equal(sa[k], sb[k]) for k in sa)

    def mismatches(arm, table) -> int:
        opts = arm.cspace.options
        return sum(kept != bool(real(arm.bodies, *(np.frombuffer(x, dtype=float) for x in key),
                                     cell.obstacles, opts.clearance,
                                     max_depth=opts.max_depth)[0])
                   for key, kept in table.items())

    tables = [(arm, arm.joins[id(cell.obstacles)][1]) for arm in cell.arms if arm.joins]
    assert sum(len(t) for _, t in tables) > len(single)  # more decided than asked about
    assert all(mismatches(arm, t) == 0 for arm, t in tables)
    arm, table = tables[0]
    key = next(iter(table))
    assert mismatches(arm, {key: not table[key]}) == 1


def test_plan_with_a_cell_honours_the_scenario_passed() -> None:
    base = load_scenario(SCENARIOS / "small.toml")
    cell = prepare_cell(base)
    scn = dataclasses.replace(base, planner=dataclasses.replace(base.planner, max_episodes=2))
    res = plan(scn, "lpa", cell=cell)
    assert res.failure is not None and res.failure.reason == "max_episodes"


def test_single_arm_needs_no_coordination(deadlock: Run) -> None:
    scn = dataclasses.replace(deadlock.scenario, robots=deadlock.scenario.robots[:1])
    res = plan(scn, "lpa")
    assert res.status == "coordinated" and res.episodes == 0
    (arm,) = res.arms
    np.testing.assert_array_equal(arm.path.q, arm.uncoordinated.q)
    assert arm.metrics["deviation_mm"] == 0.0
    assert arm.metrics["replanning_episodes"] == 0


# -- 7. four arms, and two UR5 ---------------------------------------------------------
@pytest.mark.parametrize("algo", ALGOS)
def test_four_arms_in_a_ring(ring4: Run, algo: str) -> None:
    res = ring4.results[algo]
    assert len(res.arms) == 4
    assert res.status == "coordinated", res.failure
    assert res.episodes > 0
    phase1 = ring4.replay_of("phase1")
    assert phase1["arm_arm_bad"], "the ring's phase-1 paths should collide"
    rep = ring4.replay_of(algo)
    assert rep["arm_arm_bad"] == [] and rep["arm_obstacle_bad"] == []
    check_paths(ring4, res)


@pytest.mark.parametrize("algo", ALGOS)
def test_two_ur5_arms(ur5_pair: Run, algo: str) -> None:
    res = ur5_pair.results[algo]
    assert [a.spec.arm for a in res.arms] == ["ur5", "ur5"]
    assert all(c.source == "fit" for a in res.arms for c in a.robot.capsules)
    assert res.status == "coordinated", res.failure
    assert res.episodes > 0
    phase1 = ur5_pair.replay_of("phase1")
    assert phase1["arm_arm_bad"], "the UR5 phase-1 paths should collide"
    rep = ur5_pair.replay_of(algo)
    assert rep["arm_arm_bad"] == [] and rep["arm_obstacle_bad"] == []
    check_paths(ur5_pair, res)


# -- 8. the CLI and the result-file contract -------------------------------------------
def _vec(v, n: int) -> bool:
    return isinstance(v, list) and len(v) == n and all(isinstance(x, float | int) for x in v)


def check_path_json(p: dict, nq: int) -> None:
    assert set(p) >= {"q", "nodes", "length"}
    assert len(p["q"]) == len(p["nodes"]) >= 2
    assert all(_vec(row, nq) for row in p["q"])
    assert all(n is None or (isinstance(n, list) and len(n) == 3
                             and all(isinstance(v, int) for v in n)) for n in p["nodes"])
    assert isinstance(p["length"], float) and p["length"] > 0


def test_cli_run_both_writes_the_contract(tmp_path: Path, swap: Run,
                                          capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    rc = main(["run", str(SCENARIOS / "swap.toml"), "--algorithm", "both", "--out", str(out),
               "--no-figures", "--no-cache", "--quiet"])
    printed = capsys.readouterr().out
    assert rc == 0
    assert "No. of replanning episodes" in printed
    names = sorted(p.name for p in out.iterdir())
    assert "result-lpa.json" in names and "result-astar.json" in names
    # no temporary file is left; the one hidden file is the run's manifest (issue 15)
    assert not [n for n in names if n.endswith(".tmp") or ".tmp." in n], names
    assert [n for n in names if n.startswith(".")] == [".ssvplan-manifest.json"]
    assert not (out / "figures").exists() and not (out / "view.html").exists()
    toml = swap.toml
    for algo, label in (("lpa", "lpa*"), ("astar", "a*")):
        doc = json.loads((out / f"result-{algo}.json").read_text())
        assert doc["format"] == "planner.result/1"
        assert doc["scenario"] == "swap"
        assert doc["algorithm"] == label
        assert doc["status"] == "coordinated"
        assert doc["episodes"] == swap.results[algo].episodes
        # obstacles: the keys of each shape, and the values of the scenario
        obs = {o["name"]: o for o in doc["obstacles"]}
        assert set(obs) == {"ball", "pole", "plate"}
        assert set(obs["ball"]) >= {"name", "shape", "center", "radius"}
        assert obs["ball"]["shape"] == "sphere"
        assert obs["ball"]["center"] == [0.75, 0.0, 0.8] and obs["ball"]["radius"] == 0.03
        assert set(obs["pole"]) >= {"name", "shape", "a", "b", "radius"}
        assert obs["pole"]["shape"] == "capsule"
        assert obs["pole"]["a"] == [0.75, 0.5, 0.7] and obs["pole"]["b"] == [0.75, 0.5, 1.3]
        plate = obs["plate"]
        assert set(plate) >= {"name", "shape", "center", "rotation", "half_extents", "radius"}
        assert plate["shape"] == "rectangle"
        np.testing.assert_allclose(plate["rotation"], rpy_matrix([0.0, 0.0, 0.3]), atol=1e-12)
        assert plate["half_extents"] == [0.06, 0.04] and plate["radius"] == 0.005
        # robots
        assert [r["name"] for r in doc["robots"]] == ["R1", "R2"]
        for r, spec in zip(doc["robots"], toml["robot"], strict=True):
            assert set(r) >= {"name", "urdf", "package_dirs", "base", "ee_frame", "start",
                              "goal", "path", "uncoordinated", "metrics"}
            urdf = Path(r["urdf"])
            assert urdf.is_absolute() and urdf.is_file()
            assert isinstance(r["package_dirs"], list)
            assert all(isinstance(d, str) and Path(d).is_dir() for d in r["package_dirs"])
            np.testing.assert_allclose(r["base"], base_pose(spec["base_xyz"], spec["base_rpy"]),
                                       atol=1e-12)
            assert r["ee_frame"] == "ee"
            np.testing.assert_allclose(r["start"], spec["start"], atol=FK_TOL)
            np.testing.assert_allclose(r["goal"], spec["goal"], atol=FK_TOL)
            check_path_json(r["path"], 6)
            check_path_json(r["uncoordinated"], 6)
            assert set(r["metrics"]) >= METRIC_KEYS
            fk = PinArm(r["urdf"], np.array(r["base"]), r["ee_frame"])
            np.testing.assert_allclose(fk.pose(r["path"]["q"][0])[:3, 3], r["start"],
                                       atol=FK_TOL)
            np.testing.assert_allclose(fk.pose(r["path"]["q"][-1])[:3, 3], r["goal"],
                                       atol=FK_TOL)
        # same paths as planning in-process
        for r, arm in zip(doc["robots"], swap.results[algo].arms, strict=True):
            np.testing.assert_array_equal(np.array(r["path"]["q"]), arm.path.q)
        assert isinstance(doc["timing"], dict) and doc["timing"]
        assert all(isinstance(v, float) and v >= 0 for v in doc["timing"].values())
        assert "failure" not in doc
