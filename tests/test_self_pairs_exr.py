"""Issue 15: self-collision of example-robot-data arms, judged against their own meshes.

The oracle is coal on each arm's URDF collision objects, placed by Pinocchio
(``updateGeometryPlacements``; the planner places them with its own batched
chain, from a different base pose): a configuration is *clear* when every
oracle link pair is at least CLEARANCE apart, *in collision* when one pair
touches. The oracle pairs are written here, independently of the planner's
choice: every pair of links with geometry except those on the same joint or
on a joint and its nearest ancestor with geometry, those the arm's own SRDF
disables, those touching at the default configuration and those touching in
at least 95 % of the test sample (MoveIt's rules, on the meshes). Pairs the
planner judged ``Never`` in collision stay in the oracle, so a wrong
``Never`` would show as a missed collision.

For every arm ssvplan loads, over 1,000 random configurations inside the
joint limits (seed 2024; the planner's own sample uses another seed), the
planner's self-collision check (``CapsuleBodies``: capsules, then hulls, then
meshes) must reject under 2 % of the clear ones and accept none in collision.
The old check (one capsule per link, pairs dropped only when touching in 95 %
of 400 samples) is rebuilt here as the negative control: it rejects most
clear UR10 poses.
"""

from __future__ import annotations

import functools
import math
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from planner.cspace import check_motions, node_margins
from planner.world import Obstacles, arm_bodies, pair_distances
from planner.world.bodies import REFINE_BELOW, CapsuleBodies, MeshBodies
from planner.world.self_pairs import (
    self_collision_matrix,
    self_collision_pairs,
    self_collision_srdf,
)
from robots import Robot, load_robot, pose_from_xyz_rpy
from robots.capsule_fit import fit_capsules
from robots.registry import resolve
from robots.robot import _Description

CLEARANCE = 0.005  # [m] the examples' clearance
POSES = 1000
SEED = 2024
LIMIT = 0.02  # largest share of clear poses the check may reject
NO_OBSTACLES = Obstacles([])
BASE = pose_from_xyz_rpy([0.4, -0.3, 0.2], [0.2, -0.1, 0.7])  # the planner's arms stand here
UR10_HOME = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])


def _ur3_urdf() -> str:
    """The UR3's own URDF (example-robot-data's ``ur3`` loader points at the UR5's)."""
    return str(resolve("ur5").urdf.parent / "ur3_robot.urdf")


#: Every example-robot-data arm ssvplan loads (revolute joints with limits), by
#: loader name, plus the UR3's own URDF. ``so101`` is left out for time only
#: (67,000-triangle meshes: a 13 s capsule fit); kinova and bravo7 have
#: continuous joints, which the planner does not take.
ARMS = {
    "ur3": "ur3",  # example-robot-data's name: the UR5's URDF and SRDF
    "ur3-urdf": _ur3_urdf(),
    "ur5": "ur5",
    "ur5_limited": "ur5_limited",
    "ur10": "ur10",
    "ur10_limited": "ur10_limited",
    "panda": "panda",
    "panda_collision": "panda_collision",
    "xarm7": "xarm7",
    "z1": "z1",
    "talos_arm": "talos_arm",
    "so100": "so100",
}


# -- the oracle ---------------------------------------------------------------------------
class Oracle:
    """Coal on an arm's URDF collision objects, placed by Pinocchio."""

    def __init__(self, robot: Robot) -> None:
        self.model = robot.model
        self.gm = robot.geometry_model
        self.data, self.gdata = self.model.createData(), self.gm.createData()
        self.geo = [g.geometry for g in self.gm.geometryObjects]
        self.by_link: dict[str, list[int]] = {}
        self.joint: dict[str, int] = {}
        for i, g in enumerate(self.gm.geometryObjects):
            link = self.model.frames[g.parentFrame].name
            self.by_link.setdefault(link, []).append(i)
            self.joint.setdefault(link, int(g.parentJoint))
        self.near = coal.CollisionRequest()
        self.near.security_margin = CLEARANCE
        self.touch = coal.CollisionRequest()
        self.dist = coal.DistanceRequest()
        self.dist.gjk_tolerance = 1e-10  # primitives (z1's cylinders) to 0.1 nm, not 1 um

    def _place(self, q: np.ndarray) -> list[coal.Transform3s]:
        pin.updateGeometryPlacements(self.model, self.data, self.gm, self.gdata, q)
        return [coal.Transform3s(m.rotation, m.translation) for m in self.gdata.oMg]

    def status(self, q: np.ndarray, pairs: list[tuple[str, str]]) -> np.ndarray:
        """Per pair: 0 clear by CLEARANCE, 1 closer, 2 touching."""
        tf = self._place(q)
        out = np.zeros(len(pairs), dtype=int)
        for p, (a, b) in enumerate(pairs):
            for i in self.by_link[a]:
                for k in self.by_link[b]:
                    args = (self.geo[i], tf[i], self.geo[k], tf[k])
                    if coal.collide(*args, self.near, coal.CollisionResult()):
                        out[p] = max(out[p], 1)
                        if coal.collide(*args, self.touch, coal.CollisionResult()):
                            out[p] = 2
        return out

    def distance(self, q: np.ndarray, a: str, b: str) -> float:
        tf = self._place(q)
        return min(float(coal.distance(self.geo[i], tf[i], self.geo[k], tf[k], self.dist,
                                       coal.DistanceResult()))
                   for i in self.by_link[a] for k in self.by_link[b])


def candidate_pairs(robot: Robot, oracle: Oracle) -> list[tuple[str, str]]:
    """Link pairs not adjacent (same joint, or a joint and its nearest ancestor with geometry)
    and not disabled by the arm's own SRDF."""
    parents = robot.model.parents
    carrying = set(oracle.joint.values())

    def up(j: int) -> int:
        p = parents[j] if j > 0 else -1
        while p > 0 and p not in carrying:
            p = parents[p]
        return p

    off = set()
    if robot.srdf_path is not None:
        for e in ET.parse(robot.srdf_path).getroot().iter("disable_collisions"):
            off.add(frozenset((e.get("link1"), e.get("link2"))))
    links = list(oracle.by_link)
    out = []
    for i, a in enumerate(links):
        for b in links[i + 1:]:
            ja, jb = oracle.joint[a], oracle.joint[b]
            if ja == jb or up(ja) == jb or up(jb) == ja or frozenset((a, b)) in off:
                continue
            out.append((a, b))
    return out


@dataclass
class Sample:
    name: str  # the key in ARMS
    robot: Robot  # at BASE
    oracle: Oracle
    qs: np.ndarray
    pairs: list[tuple[str, str]]  # the oracle pairs
    status: np.ndarray  # (POSES, pairs)
    margins: np.ndarray  # the planner's self-pair margins (POSES, P)
    seconds: float  # the planner's check of the 1,000 poses

    @property
    def clear(self) -> np.ndarray:
        return (self.status == 0).all(axis=1)

    @property
    def colliding(self) -> np.ndarray:
        return (self.status == 2).any(axis=1)

    @property
    def rejected(self) -> np.ndarray:
        return (self.margins < 0).any(axis=1)


@functools.cache
def make_sample(name: str) -> Sample:
    """The planner's check and the oracle on the 1,000 poses of one arm (once per session)."""
    robot = load_robot(ARMS[name], base=BASE)
    bodies = arm_bodies(robot, "capsules")
    oracle = Oracle(load_robot(ARMS[name]))
    qs = np.random.default_rng(SEED).uniform(robot.lower, robot.upper, (POSES, robot.nq))
    t = time.perf_counter()
    margins = node_margins(bodies, qs, NO_OBSTACLES, CLEARANCE)[:, len(bodies):]
    seconds = time.perf_counter() - t
    pairs = candidate_pairs(robot, oracle)
    status = np.array([oracle.status(q, pairs) for q in qs]).reshape(POSES, len(pairs))
    default = oracle.status(robot.neutral(), pairs) == 2
    always = np.mean(status == 2, axis=0) >= 0.95
    keep = ~(default | always)
    return Sample(name, robot, oracle, qs, [p for p, k in zip(pairs, keep, strict=True) if k],
                  status[:, keep], margins, seconds)


@pytest.fixture(scope="module", params=sorted(ARMS))
def sample(request) -> Sample:
    return make_sample(request.param)


@pytest.fixture(scope="module")
def ur10_sample() -> Sample:
    return make_sample("ur10")


def test_false_rejections_under_two_percent_and_no_collision_accepted(sample: Sample) -> None:
    clear, rejected, colliding = sample.clear, sample.rejected, sample.colliding
    false = float((rejected & clear).sum() / clear.sum())
    missed = int((~rejected & colliding).sum())
    print(f"\n{sample.name}: {clear.sum()} of {POSES} poses clear by {CLEARANCE * 1e3:g} mm, "
          f"{colliding.sum()} in collision; check rejects {false:.2%} of the clear ones, "
          f"accepts {missed} in collision ({sample.seconds:.2f} s for {POSES} poses)")
    assert clear.sum() >= 0.5 * POSES and colliding.sum() > 0  # the sample tests something
    assert false < LIMIT
    assert missed == 0


def test_a_checked_pair_below_the_threshold_is_measured_exactly(sample: Sample) -> None:
    """Where a checked link pair's meshes are closer than REFINE_BELOW, the smallest margin of
    its capsule pairs is the mesh distance minus the clearance."""
    robot = sample.robot
    bodies = arm_bodies(robot, "capsules")
    if not isinstance(bodies, CapsuleBodies) or not bodies.refined:
        pytest.skip("URDF capsules: nothing refined")
    caps = robot.capsules
    links = [(caps[i].link, caps[k].link) for i, k in bodies.self_pairs]
    near = np.flatnonzero((sample.status == 1).any(axis=1))[:5]
    assert near.size
    checked = 0
    for n in near:
        for a, b in {links[p] for p in range(len(links))}:
            d = sample.oracle.distance(sample.qs[n], a, b)
            if d >= REFINE_BELOW or d <= 0.0:
                continue
            cols = [p for p, lk in enumerate(links) if lk == (a, b)]
            assert sample.margins[n, cols].min() == pytest.approx(d - CLEARANCE, abs=1e-8)
            checked += 1
    assert checked


# -- the UR10 of the issue ----------------------------------------------------------------
def old_check(robot: Robot, qs: np.ndarray) -> np.ndarray:
    """Self margins of the check before issue 15: one capsule per link, fitted to its meshes,
    every pair of capsules not on the same or adjacent joints, minus those touching in 95 % of
    400 random configurations (seed 12345)."""
    caps = fit_capsules(robot.model, robot.geometry_model, split=False)
    parents = robot.model.parents
    cand = np.array([(i, k) for i in range(len(caps)) for k in range(i + 1, len(caps))
                     if caps[i].joint != caps[k].joint and parents[caps[i].joint] != caps[k].joint
                     and parents[caps[k].joint] != caps[i].joint])
    rot_pos = robot.chain.joint_poses

    def place(q: np.ndarray) -> np.ndarray:
        rot, pos = rot_pos(q)
        return np.stack([np.stack([pos[:, c.joint] + rot[:, c.joint] @ c.a,
                                   pos[:, c.joint] + rot[:, c.joint] @ c.b], axis=1)
                         for c in caps], axis=1)

    radii = np.array([c.radius for c in caps])
    rng = np.random.default_rng(12345)
    seg = place(rng.uniform(robot.lower, robot.upper, size=(400, robot.nq)))
    touch = np.mean(pair_distances(seg, radii, seg, radii, cand) <= 0.0, axis=0)
    seg = place(qs)
    return pair_distances(seg, radii, seg, radii, cand[touch < 0.95]) - CLEARANCE


def test_negative_control_the_old_check_rejects_most_good_ur10_poses(ur10_sample: Sample) -> None:
    s = ur10_sample
    old = (old_check(s.robot, s.qs) < 0).any(axis=1)
    false = float((old & s.clear).sum() / s.clear.sum())
    print(f"\nold UR10 check: rejects {false:.1%} of the clear poses")
    assert false > 0.5  # the issue: 92 %


def test_negative_control_colliding_poses_are_rejected(ur10_sample: Sample) -> None:
    """The sample's colliding poses, one per oracle pair that collides anywhere: all rejected,
    and by a margin of that very link pair."""
    s = ur10_sample
    caps = s.robot.capsules
    bodies = arm_bodies(s.robot, "capsules")
    links = [frozenset((caps[i].link, caps[k].link)) for i, k in bodies.self_pairs]
    seen = 0
    for p, (a, b) in enumerate(s.pairs):
        hits = np.flatnonzero(s.status[:, p] == 2)
        if not hits.size:
            continue
        n = hits[0]
        cols = [c for c, lk in enumerate(links) if lk == frozenset((a, b))]
        assert cols and s.margins[n, cols].min() < 0, (a, b)
        seen += 1
    assert seen >= 5


def test_ur10_home_pose_is_accepted(ur10_sample: Sample) -> None:
    s = ur10_sample
    gap = s.oracle.distance(UR10_HOME, "base_link", "upper_arm_link")
    assert gap == pytest.approx(0.0191, abs=5e-4)  # the 19.1 mm
    m = node_margins(arm_bodies(s.robot, "capsules"), UR10_HOME, NO_OBSTACLES, CLEARANCE)
    assert m.min() >= 0
    mat = self_collision_matrix(s.robot)
    assert mat.disabled[("base_link", "upper_arm_link")] == "Never"
    # the old check rejects it: the capsules overlap by 18.5 mm
    assert old_check(s.robot, UR10_HOME[None]).min() < -0.015


def test_ur10_upper_arm_gets_two_capsules(ur10_sample: Sample) -> None:
    caps = [c for c in ur10_sample.robot.capsules if c.link == "upper_arm_link"]
    assert [c.name for c in caps] == ["upper_arm_link_fit_0", "upper_arm_link_fit_1"]


# -- the SRDF-style list ------------------------------------------------------------------
def test_srdf_text_names_every_pair_not_checked() -> None:
    robot = load_robot("ur10")
    text = self_collision_srdf(robot)
    root = ET.fromstring(text.split("\n", 1)[1])  # after the XML declaration
    got = {(e.get("link1"), e.get("link2")): e.get("reason")
           for e in root.iter("disable_collisions")}
    mat = self_collision_matrix(robot)
    assert got == mat.disabled
    assert set(got.values()) <= {"Adjacent", "Default", "Never", "Always", "SRDF"}
    assert got[("base_link", "shoulder_link")] == "Adjacent"
    assert got[("base_link", "upper_arm_link")] == "Never"
    # the planner checks the capsule pairs of exactly the pairs not listed
    caps = robot.capsules
    planned = {(caps[i].link, caps[k].link) for i, k in self_collision_pairs(robot)}
    assert planned == set(mat.checked)
    assert not planned & set(got)
    assert ("forearm_link", "wrist_2_link") in planned


def _with_srdf(robot: Robot, srdf: Path) -> Robot:
    desc = _Description(replace(robot._d.source, srdf=srdf), robot.ee_frame)
    desc.fitted = robot.capsules  # the same URDF: the same fit
    return Robot(desc, np.eye(4))


def test_the_arms_own_srdf_wins(tmp_path: Path) -> None:
    ur10 = load_robot("ur10")
    path = tmp_path / "ur10.srdf"
    path.write_text(
        '<robot name="ur10">\n'
        '  <disable_collisions link1="forearm_link" link2="wrist_2_link" reason="User"/>\n'
        '  <enable_collisions link1="base_link" link2="upper_arm_link" reason="User"/>\n'
        '</robot>\n')
    robot = _with_srdf(ur10, path)
    mat = self_collision_matrix(robot)
    assert mat.disabled[("forearm_link", "wrist_2_link")] == "SRDF"
    assert mat.is_checked("base_link", "upper_arm_link")
    assert not mat.is_checked("base_link", "shoulder_link")  # the rest as computed
    caps = robot.capsules
    planned = {(caps[i].link, caps[k].link) for i, k in self_collision_pairs(robot)}
    assert ("base_link", "upper_arm_link") in planned
    assert ("forearm_link", "wrist_2_link") not in planned
    # enabled back, the pair is checked on the meshes: the home pose is still clear
    m = node_margins(arm_bodies(robot, "capsules"), UR10_HOME, NO_OBSTACLES, CLEARANCE)
    assert m.min() >= 0
    # the URDF model uses the same list
    mb = MeshBodies(robot)
    links = [robot.model.frames[g.parentFrame].name for g in robot.geometry_model.geometryObjects]
    assert {(links[i], links[k]) for i, k in mb.self_pairs} == set(mat.checked)


def test_the_written_srdf_read_back_as_the_arms_own_checks_the_same_pairs(tmp_path: Path) -> None:
    ur10 = load_robot("ur10")
    path = tmp_path / "ur10.srdf"
    path.write_text(self_collision_srdf(ur10))
    robot = _with_srdf(ur10, path)
    mat = self_collision_matrix(robot)
    assert set(mat.checked) == set(self_collision_matrix(ur10).checked)
    assert set(mat.disabled.values()) == {"SRDF"}
    np.testing.assert_array_equal(self_collision_pairs(robot), self_collision_pairs(ur10))


def _box(xyz: str, size: str) -> str:
    return (f'<collision><origin xyz="{xyz}"/><geometry><box size="{size}"/></geometry>'
            '</collision>')


def _joint(name: str, parent: str, child: str, z: float, limit: float) -> str:
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 {z}"/><axis xyz="0 0 1"/>'
            f'<limit lower="{-limit}" upper="{limit}" effort="1" velocity="1"/></joint>')


#: Boxes on four vertical axes. link1 is a square frame (half-size 80 mm) with a 20 mm gap on
#: its +x side; link3's bar, at the frame's height on the frame's axis, crosses the frame at
#: every angle but the gap's; link4's bar crosses link2's cube when q3 + q4 is near 0.
TOY = "\n".join([
    '<robot name="toy">',
    '<link name="base_link">' + _box("0 0 0", "0.1 0.1 0.1") + "</link>",
    '<link name="link1">' + "".join([
        _box("-0.08 0 0.1", "0.01 0.17 0.02"), _box("0 0.08 0.1", "0.17 0.01 0.02"),
        _box("0 -0.08 0.1", "0.17 0.01 0.02"), _box("0.08 0.0475 0.1", "0.01 0.075 0.02"),
        _box("0.08 -0.0475 0.1", "0.01 0.075 0.02")]) + "</link>",
    '<link name="link2">' + _box("0.15 0 0.3", "0.02 0.02 0.02") + "</link>",
    '<link name="link3">' + _box("0.075 0 0", "0.11 0.006 0.006") + "</link>",
    '<link name="link4">' + _box("0.15 0 0", "0.2 0.01 0.01") + "</link>",
    _joint("j1", "base_link", "link1", 0.1, 3.0),
    _joint("j2", "link1", "link2", 0.0, 0.01),
    _joint("j3", "link2", "link3", 0.1, 3.0),
    _joint("j4", "link3", "link4", 0.2, 3.0),
    "</robot>",
])


def test_each_rule_on_a_toy_arm(tmp_path: Path) -> None:
    """Adjacent (neighbouring joints), Always (link3's bar crosses link1's frame in all but
    3 % of the angles, not at the default configuration), Default (link4's bar crosses link2's
    cube at q = 0 only), Never (the rest: apart)."""
    path = tmp_path / "toy.urdf"
    path.write_text(TOY)
    robot = load_robot(path, ee_frame="link4")
    got = self_collision_matrix(robot).disabled
    assert got == {
        ("base_link", "link1"): "Adjacent", ("base_link", "link2"): "Never",
        ("base_link", "link3"): "Never", ("base_link", "link4"): "Never",
        ("link1", "link2"): "Adjacent", ("link1", "link3"): "Always",
        ("link1", "link4"): "Never", ("link2", "link3"): "Adjacent",
        ("link2", "link4"): "Default", ("link3", "link4"): "Adjacent",
    }
    assert len(self_collision_pairs(robot)) == 0


def test_capsule_arms_keep_the_capsule_rule() -> None:
    """The built-in arms (URDF capsules): nothing refined, the capsule rule's pairs."""
    arm = load_robot("six_axis_arm_tool")
    bodies = arm_bodies(arm, "capsules")
    assert not bodies.refined
    levers = np.ones((2, arm.nq, len(bodies)))
    assert bodies.self_pair_levers(levers, np.ones((2, arm.nq))) is levers
    cand = arm.self_pair_candidates
    rng = np.random.default_rng(12345)
    seg, radii = arm.capsules_in_world(rng.uniform(arm.lower, arm.upper, size=(400, arm.nq)))
    touch = np.mean(pair_distances(seg, radii, seg, radii, cand) <= 0.0, axis=0)
    np.testing.assert_array_equal(self_collision_pairs(arm), cand[touch < 0.95])
    assert self_collision_matrix(arm).rule == "capsules"


# -- certified motions through refined pairs ----------------------------------------------
def test_certified_motions_through_refined_pairs_are_sound(ur10_sample: Sample) -> None:
    """UR10 motions between clear poses. Through a collision: from either side of a sampled
    colliding pose, both ends clear on the meshes, the middle touching; none is certified.
    Random: every certified motion is clear at each of 101 samples on the meshes (the dense
    oracle), most clear ones are certified, and some of those pass where the capsules alone
    overlap (the meshes decided)."""
    s = ur10_sample
    bodies = arm_bodies(s.robot, "capsules")
    assert bodies.refined
    caps = s.robot.capsules
    checked = sorted({(caps[i].link, caps[k].link) for i, k in bodies.self_pairs})
    lo, hi = s.robot.lower, s.robot.upper
    rng = np.random.default_rng(7)

    def clear(q: np.ndarray) -> bool:
        return bool((s.oracle.status(q, checked) == 0).all())

    def leave(q: np.ndarray, d: np.ndarray) -> np.ndarray | None:
        """The first clear configuration from q along d (0.1 rad steps, up to 1.2 rad)."""
        for t in np.arange(0.1, 1.25, 0.1):
            x = q + t * d
            if np.any((x < lo) | (x > hi)):
                return None
            if clear(x):
                return x
        return None

    # through a collision: a sampled colliding pose, left along one joint either way
    through = []
    for mid in s.qs[s.colliding][:80]:
        for j in range(s.robot.nq):
            d = np.eye(s.robot.nq)[j]
            a = leave(mid, -d)
            b = leave(mid, d) if a is not None else None
            if b is not None:
                through.append((a, b))
                break
    assert len(through) >= 10
    q0, q1 = np.array([t[0] for t in through]), np.array([t[1] for t in through])
    assert not check_motions(bodies, q0, q1, NO_OBSTACLES, CLEARANCE).any()
    # random motions
    q0 = s.qs[s.clear][:100]
    q1 = np.clip(q0 + rng.normal(0.0, 0.35, size=q0.shape), lo, hi)
    ends = np.array([clear(q) for q in q1])
    q0, q1 = q0[ends], q1[ends]
    free = check_motions(bodies, q0, q1, NO_OBSTACLES, CLEARANCE)
    steps = np.linspace(0.0, 1.0, 101)
    dense_ok = np.array([all((s.oracle.status(a + t * (b - a), checked) < 2).all() for t in steps)
                         for a, b in zip(q0, q1, strict=True)])
    assert not np.any(free & ~dense_ok)  # sound: no certified motion touches
    assert free.sum() >= 0.5 * dense_ok.sum()  # and useful
    seg = [s.robot.capsules_in_world(q0[free] + t * (q1[free] - q0[free]))[0] for t in steps]
    radii = s.robot.capsule_radii
    overlap = np.array([pair_distances(g, radii, g, radii, bodies.self_pairs).min(axis=1)
                        for g in seg]).min(axis=0) < 0
    assert overlap.sum() >= 3
    print(f"\nUR10: {len(through)} motions through a collision, none certified; {len(q0)} random "
          f"motions between clear ends, {free.sum()} certified ({overlap.sum()} of them through "
          f"overlapping capsules), {(~dense_ok).sum()} touching on the meshes")


def test_urdf_model_certificate_sound_with_two_capsule_links(ur10_sample: Sample) -> None:
    """The ``urdf`` model of the UR10 (its upper arm enclosed by two capsules): a body's rate is
    the larger of its two capsules', and certified motions stay clear on dense samples."""
    s = ur10_sample
    bodies = arm_bodies(s.robot, "urdf")
    up = [k for k, c in enumerate(s.robot.capsules) if c.link == "upper_arm_link"]
    body = [b for b, n in enumerate(bodies.names) if n.startswith("upper_arm_link")][0]
    rng = np.random.default_rng(11)
    q0 = s.qs[s.clear][:6]
    q1 = q0 + rng.normal(0.0, 0.3, size=q0.shape)
    lev = bodies.joint_levers(q0, q1)
    caps = CapsuleBodies.joint_levers(arm_bodies(s.robot, "capsules"), q0, q1)
    assert np.all(lev[:, :, body] >= caps[:, :, up].max(axis=2) - 1e-12)
    ball = Obstacles([])
    free = check_motions(bodies, q0, q1, ball, CLEARANCE)
    for a, b, ok in zip(q0, q1, free, strict=True):
        if ok:
            m = node_margins(bodies, a + np.linspace(0, 1, 21)[:, None] * (b - a), ball, CLEARANCE)
            assert m.min() >= 0
    assert math.isfinite(lev.sum())
