"""Kinematics of the Table I arm and of example-robot-data arms.

Oracles: an independent modified-DH implementation (Craig's convention),
finite differences, Pinocchio itself for the batched numpy kernels, and the
known singular configurations of a 6R arm with a spherical wrist.
"""

import math

import numpy as np
import pytest

import robots
from robots import FrameNotFound, RobotError, UnknownRobot, UnsupportedJoint, URDFError, load_robot

# Table I: alpha_{i-1} [rad], a_{i-1} [m], d_i [m], limits [deg]
TABLE_I = [
    (math.pi, 0.0, 0.0, (-185, 185)),
    (math.pi / 2, 0.300, 0.0, (-55, 115)),
    (0.0, 0.650, 0.0, (-210, 70)),
    (math.pi / 2, 0.155, -0.600, (-350, 350)),
    (-math.pi / 2, 0.0, 0.0, (-135, 135)),
    (math.pi / 2, 0.0, 0.0, (-350, 350)),
]


def mdh(alpha, a, d, theta):
    """Craig's modified DH transform RotX(alpha) TransX(a) RotZ(theta) TransZ(d)."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st, 0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0, 0, 0, 1],
        ]
    )


def dh_fk(q, tool=0.0):
    t = np.eye(4)
    for (alpha, a, d, _), th in zip(TABLE_I, q, strict=True):
        t = t @ mdh(alpha, a, d, th)
    tool_t = np.eye(4)
    tool_t[2, 3] = tool
    return t @ tool_t


@pytest.fixture(scope="module")
def arm():
    return load_robot("six_axis_arm")


def random_q(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.lower, robot.upper, size=(n, robot.nq))


def test_joint_limits_equal_table_i(arm):
    assert arm.joint_names == tuple(f"joint{i}" for i in range(1, 7))
    lo = [math.radians(r[3][0]) for r in TABLE_I]
    hi = [math.radians(r[3][1]) for r in TABLE_I]
    np.testing.assert_allclose(arm.lower, lo, atol=1e-12)
    np.testing.assert_allclose(arm.upper, hi, atol=1e-12)
    assert arm.ee_frame == "ee"


@pytest.mark.parametrize("name,tool", [("six_axis_arm", 0.0), ("six_axis_arm_tool", 0.1)])
def test_fk_matches_modified_dh(name, tool):
    robot = load_robot(name)
    for q in random_q(robot, 1000, seed=1):
        ref = dh_fk(q, tool)
        got = robot.ee_pose(q)
        assert np.linalg.norm(got[:3, 3] - ref[:3, 3]) <= 1e-6
        assert np.linalg.norm(got[:3, :3] - ref[:3, :3]) <= 1e-9


def test_base_pose_applies(arm):
    base = robots.pose_from_xyz_rpy([1.0, -2.0, 0.5], [math.pi, 0.0, 0.3])
    moved = arm.with_base(base)
    for q in random_q(arm, 20, seed=2):
        np.testing.assert_allclose(moved.ee_pose(q), base @ arm.ee_pose(q), atol=1e-12)
        assert moved.jacobian_det(q) == pytest.approx(arm.jacobian_det(q), abs=1e-12)


def test_batched_chain_matches_pinocchio(arm):
    base = robots.pose_from_xyz_rpy([0.3, 0.2, 0.1], [0.1, -0.2, 0.3])
    moved = arm.with_base(base)
    qs = random_q(arm, 50, seed=3)
    r, p, jac = moved.chain.frame_jacobians(qs, moved.ee_joint, moved.ee_placement)
    for n, q in enumerate(qs):
        pose = moved.ee_pose(q)
        np.testing.assert_allclose(p[n], pose[:3, 3], atol=1e-12)
        np.testing.assert_allclose(r[n], pose[:3, :3], atol=1e-12)
        np.testing.assert_allclose(jac[n], moved.jacobian(q), atol=1e-12)


def test_capsule_axes_lie_along_links(arm):
    """Each capsule's core segment joins joint origins / lies on the link's DH offsets."""
    for q in random_q(arm, 20, seed=4):
        seg, _ = arm.capsules_in_world(q)
        t = [np.eye(4)]
        for (alpha, a, d, _), th in zip(TABLE_I, q, strict=True):
            t.append(t[-1] @ mdh(alpha, a, d, th))
        o = [m[:3, 3] for m in t]
        names = [c.name for c in arm.capsules]
        byname = dict(zip(names, seg, strict=True))
        np.testing.assert_allclose(byname["link1_0"][0], o[1], atol=1e-9)
        np.testing.assert_allclose(byname["link1_0"][1], o[2], atol=1e-9)
        np.testing.assert_allclose(byname["link2_0"][0], o[2], atol=1e-9)
        np.testing.assert_allclose(byname["link2_0"][1], o[3], atol=1e-9)
        np.testing.assert_allclose(byname["link4_0"][1], o[4], atol=1e-9)  # wrist centre
        # forearm capsules lie on the line elbow-offset -> wrist centre
        elbow = t[3] @ np.array([0.155, 0, 0, 1])
        for pt in (byname["link3_1"][0], byname["link3_1"][1], byname["link4_0"][0]):
            u = o[4] - elbow[:3]
            w = pt - elbow[:3]
            assert np.linalg.norm(np.cross(u, w)) / np.linalg.norm(u) <= 1e-9
        np.testing.assert_allclose(byname["link6_0"][0], o[6], atol=1e-9)


def test_jacobian_matches_finite_differences(arm):
    eps = 1e-6
    for q in random_q(arm, 20, seed=5):
        jac = arm.jacobian(q)
        pose = arm.ee_pose(q)
        for k in range(arm.nq):
            dq = np.zeros(arm.nq)
            dq[k] = eps
            plus, minus = arm.ee_pose(q + dq), arm.ee_pose(q - dq)
            v = (plus[:3, 3] - minus[:3, 3]) / (2 * eps)
            dr = (plus[:3, :3] - minus[:3, :3]) / (2 * eps) @ pose[:3, :3].T
            w = np.array([dr[2, 1], dr[0, 2], dr[1, 0]])
            np.testing.assert_allclose(jac[:3, k], v, atol=1e-7)
            np.testing.assert_allclose(jac[3:, k], w, atol=1e-7)


def test_determinant_vanishes_at_singularities(arm):
    rng = np.random.default_rng(6)
    generic = np.radians([20, 30, -40, 25, 60, 10])
    assert abs(arm.jacobian_det(generic)) > 1e-2
    for _ in range(10):
        q = rng.uniform(arm.lower, arm.upper)
        q[4] = 0.0  # wrist: axes 4 and 6 aligned
        assert abs(arm.jacobian_det(q)) <= 1e-12
    # Elbow stretched: the vector from joint 3 to the wrist centre, Rz(theta3) (a3, -d4),
    # is parallel to the upper arm (x2) when a3 sin(theta3) - d4 cos(theta3) = 0.
    t3 = math.atan2(-0.600, 0.155)
    assert arm.lower[2] < t3 < arm.upper[2]
    for _ in range(10):
        q = rng.uniform(arm.lower, arm.upper)
        q[2] = t3
        q[4] = rng.uniform(0.3, 1.2)
        assert abs(arm.jacobian_det(q)) <= 1e-9
    near = np.array([0.3, 0.4, t3 + 0.3, 0.2, 0.8, 0.1])
    assert abs(arm.jacobian_det(near)) > 1e-2


def test_ik_round_trip(arm):
    for q in random_q(arm, 200, seed=7):
        target = arm.ee_pose(q)
        seed = np.clip(q + np.random.default_rng(0).normal(0, 0.1, 6), arm.lower, arm.upper)
        res = arm.ik(target[:3, 3], rotation=target[:3, :3], seed=seed)
        if abs(arm.jacobian_det(q)) < 1e-3:
            continue
        assert res.success, res
        np.testing.assert_allclose(arm.ee_pose(res.q), target, atol=1e-6)
        assert np.all(res.q >= arm.lower) and np.all(res.q <= arm.upper)


def test_ik_reports_failure_out_of_reach(arm):
    res = arm.ik([3.0, 0.0, 0.0])
    assert not res.success
    assert res.position_error > 1.0


@pytest.mark.parametrize("name,nq", [("ur5", 6), ("panda", 7)])
def test_erd_arms_load_and_run_fk(name, nq):
    robot = load_robot(name)
    assert robot.nq == nq
    q = random_q(robot, 5, seed=8)
    for qi in q:
        p = robot.ee_position(qi)
        assert np.all(np.isfinite(p))
        r, pos = robot.chain.frame_poses(qi[None], robot.ee_joint, robot.ee_placement)
        np.testing.assert_allclose(pos[0], p, atol=1e-12)
    res = robot.ik(robot.ee_position(q[0]), seed=q[0] + 0.05)
    assert res.success


def test_bad_inputs(tmp_path):
    with pytest.raises(UnknownRobot, match="ur5"):
        load_robot("no_such_arm")
    with pytest.raises(URDFError, match="no such file"):
        load_robot(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(URDFError):
        load_robot(bad)
    with pytest.raises(FrameNotFound, match="link6"):
        load_robot("six_axis_arm", ee_frame="nope")
    cont = tmp_path / "cont.urdf"
    cont.write_text(
        "<robot name='c'><link name='a'/><link name='b'/>"
        "<joint name='j' type='continuous'><parent link='a'/><child link='b'/>"
        "<axis xyz='0 0 1'/></joint></robot>"
    )
    with pytest.raises(UnsupportedJoint, match="continuous|RUBZ"):
        load_robot(cont, ee_frame="b")
    assert issubclass(UnsupportedJoint, RobotError)


def test_single_ik_agrees_with_batched_ik():
    """Pinocchio's one-at-a-time DLS and the batched numpy DLS take the same steps."""
    base = robots.pose_from_xyz_rpy([0.2, -0.1, 0.4], [math.pi, 0.0, 0.5])
    robot = load_robot("six_axis_arm_tool", base=base)
    q = random_q(robot, 40, seed=9)
    seeds = np.clip(q + 0.15, robot.lower, robot.upper)
    r, p = robot.chain.frame_poses(q, robot.ee_joint, robot.ee_placement)
    batch = robot.chain.ik(robot.ee_joint, robot.ee_placement, p, seeds, target_rotation=r,
                           tolerance=1e-10, max_iterations=100)
    for k in range(len(q)):
        one = robot.ik(p[k], rotation=r[k], seed=seeds[k], tolerance=1e-10,
                       max_iterations=100, restarts=0)
        assert one.success == bool(batch.success[k])
        if one.success:
            np.testing.assert_allclose(one.q, batch.q[k], atol=1e-7)
            np.testing.assert_allclose(robot.ee_pose(one.q)[:3, 3], p[k], atol=1e-9)
