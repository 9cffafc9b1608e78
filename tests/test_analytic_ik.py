"""Closed-form IK (robots/analytic_ik.py) of the Table I arm and UR-type arms.

Oracles: Pinocchio's forward kinematics (every branch must reproduce the pose it
was solved for), the configuration the pose was made from (one branch must be
it), Table I (the stretched elbow angle), and the damped-least-squares IK
(``Chain.ik``), which from a seed near a branch must converge onto that branch
and which, from many random seeds, must find no branch the closed form misses.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from robots import RobotError, load_robot, pose_from_xyz_rpy
from robots.analytic_ik import (
    BRANCHES,
    HawkinsIK,
    NotAnalytic,
    PieperIK,
    analytic_solver,
)

EPS = np.finfo(float).eps

#: Pose tolerance of a branch, as a multiple of eps: position error <= TOL * reach [m],
#: rotation error <= TOL [rad] (i.e. <= TOL * reach [m] of displacement at the arm's
#: scale). Why 1e3: a branch is ~100 flops away from the pose (each step is one
#: atan2 of quantities of size <= reach or 1, written without cancellation, so its
#: conditioning is O(1) even next to a singularity, where only the split of a sum
#: such as q4 + q6 is lost, not the pose), and Pinocchio's FK replays ~100 more
#: flops. Over thousands of configurations, near-singular ones included, the worst
#: seen is ~12 eps * reach; 1e3 leaves a factor ~100, while a wrong formula, a lost
#: digit (acos near 1) or a model not fitting the structure shows at 1e-9 or worse.
TOL = 1e3 * EPS

#: Arms with a closed form, with the solver class, and base poses (one non-trivial).
ARMS = {
    "six_axis_arm": PieperIK,
    "six_axis_arm_tool": PieperIK,
    "ur5": HawkinsIK,
    "ur10": HawkinsIK,
    "ur3_limited": HawkinsIK,  # example-robot-data's "ur3" loads ur5_robot.urdf
    "z1": HawkinsIK,  # Unitree Z1: UR-type with no lateral offset
}
BASE = pose_from_xyz_rpy([0.4, -1.1, 0.7], [math.pi, 0.3, -2.0])


@pytest.fixture(scope="module", params=[*ARMS, "ur5@base", "six_axis_arm_tool@base"])
def arm(request):
    name, _, based = request.param.partition("@")
    robot = load_robot(name, base=BASE if based else None)
    return robot, analytic_solver(robot), ARMS[name]


def random_q(robot, n, seed):
    return np.random.default_rng(seed).uniform(robot.lower, robot.upper, size=(n, robot.nq))


def fk(robot, qs):
    """World end-effector poses by Pinocchio, one call per configuration."""
    return np.stack([robot.ee_pose(q) for q in np.reshape(qs, (-1, robot.nq))])


def pose_errors(robot, qs, targets):
    """Position [m] and rotation [rad] errors of FK(qs) against the targets."""
    got = fk(robot, qs)
    pos = np.linalg.norm(got[:, :3, 3] - targets[:, :3, 3], axis=1)
    rot = np.array([np.linalg.norm(pin.log3(g[:3, :3] @ t[:3, :3].T))
                    for g, t in zip(got, targets, strict=True)])
    return pos, rot


def angle_diff(a, b):
    """Largest joint difference modulo 2 pi [rad]."""
    return np.abs(np.remainder(a - b + np.pi, 2 * np.pi) - np.pi).max(axis=-1)


def regular(robot, solver, qs, margin=1e-6):
    """Configurations at least ``margin`` (normalised |det J|) away from singular."""
    det = np.array([abs(robot.jacobian_det(q)) for q in qs]) / solver.reach**3
    return qs[det >= margin]


# -- which arms ----------------------------------------------------------------------------
def test_each_arm_gets_its_solver(arm):
    robot, solver, kind = arm
    assert type(solver) is kind
    assert solver.reach > 0 and solver.nq == 6


def test_arms_without_the_structure_get_none(tmp_path):
    panda = load_robot("panda")
    assert analytic_solver(panda) is None
    with pytest.raises(NotAnalytic, match="6 revolute joints"):
        PieperIK(panda)
    # the Table I arm with a 50 mm offset in the wrist: axes 4, 5, 6 no longer meet
    text = load_robot("six_axis_arm").urdf_path.read_text()
    seat = '<child link="link5"/><origin xyz="0 0 0"'
    assert text.count(seat) == 1
    bent = tmp_path / "offset_wrist.urdf"
    bent.write_text(text.replace(seat, '<child link="link5"/><origin xyz="0.05 0 0"'))
    offset = load_robot(bent)
    assert analytic_solver(offset) is None
    with pytest.raises(NotAnalytic, match="spherical wrist") as err:
        PieperIK(offset)
    assert isinstance(err.value, RobotError)
    with pytest.raises(NotAnalytic, match="axes 2, 3 and 4 are not parallel"):
        HawkinsIK(load_robot("six_axis_arm"))


# -- the closed form against Pinocchio -----------------------------------------------------
def test_every_branch_reproduces_the_pose(arm):
    robot, solver, _ = arm
    qs = random_q(robot, 150, seed=1)
    targets = fk(robot, qs)
    res = solver.branches(targets)
    assert res.q.shape == (150, BRANCHES, 6) and res.valid.shape == (150, BRANCHES)
    assert np.all(np.isfinite(res.q))
    assert not np.any(res.valid & ~res.exists)
    i, k = np.nonzero(res.exists)
    pos, rot = pose_errors(robot, res.q[i, k], targets[i])
    assert pos.max() <= TOL * solver.reach
    assert rot.max() <= TOL
    # valid branches are inside the limits (each angle moved by whole turns)
    qv = res.q[res.valid]
    assert np.all((qv >= robot.lower) & (qv <= robot.upper))
    q, valid = solver.solve(targets)
    assert np.array_equal(q, res.q) and np.array_equal(valid, res.valid)


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5"])
def test_full_precision_next_to_singularities(name):
    """Next to the wrist singularity and the stretched elbow, branches still reproduce
    the pose to TOL: an angle near 0 is taken by atan2 of a cross product, never as
    acos of a cosine near 1 or from a difference of nearly equal dot products (those
    lose up to half the digits here: ~1e-9 instead of ~1e-15)."""
    robot = load_robot(name)
    solver = analytic_solver(robot)
    qs = random_q(robot, 60, seed=16)
    gap = 10.0 ** -np.arange(4, 8)
    qs[:30, 4] = solver.q5_singular + np.resize(np.concatenate([gap, -gap]), 30)
    qs[30:, 2] = solver.q3_stretched + np.resize(np.concatenate([gap, -gap]), 30)
    targets = fk(robot, qs)
    res = solver.branches(targets)
    i, k = np.nonzero(res.exists)
    assert np.all(res.exists.any(axis=1))
    pos, rot = pose_errors(robot, res.q[i, k], targets[i])
    assert pos.max() <= TOL * solver.reach
    assert rot.max() <= TOL


def test_one_branch_is_the_original_configuration(arm):
    robot, solver, _ = arm
    qs = regular(robot, solver, random_q(robot, 150, seed=2))
    assert len(qs) >= 140
    q, valid = solver.solve(fk(robot, qs))
    diff = angle_diff(q, qs[:, None, :])
    best = np.argmin(np.where(valid, diff, np.inf), axis=1)
    rows = np.arange(len(qs))
    # away from singularities the angles are well conditioned: the branch equals the
    # original to ~1e-12 rad (seen), 1e-9 rad asserted
    assert diff[rows, best].max() <= 1e-9
    assert np.all(valid[rows, best])  # q is inside the limits, so its branch is valid
    assert np.array_equal(solver.branch_of(qs), best)


def test_branch_indices_are_stable(arm):
    """Branch k of the solver is what branch_of(q) computes from q alone, for every k."""
    robot, solver, _ = arm
    qs = regular(robot, solver, random_q(robot, 100, seed=3), margin=1e-4)
    res = solver.branches(fk(robot, qs))
    i, k = np.nonzero(res.exists)
    assert set(k) == set(range(BRANCHES))
    assert np.array_equal(solver.branch_of(res.q[i, k]), k)
    # the bits: k = 4 s + 2 e + w, each the sign of an invariant
    qk = res.q[i, k]
    elbow = np.sin(qk[:, 2] - solver.q3_stretched) <= 0
    wrist = np.sin(qk[:, 4] - solver.q5_singular) <= 0
    assert np.array_equal((k >> 1) & 1, elbow.astype(int))
    assert np.array_equal(k & 1, wrist.astype(int))
    assert 0.0 <= solver.q5_singular < np.pi


def test_branch_geometry_of_the_table_i_arm():
    robot = load_robot("six_axis_arm")
    solver = analytic_solver(robot)
    # Table I: the wrist centre is a3 = 0.155 m along x3 and d4 = -0.6 m along z4 = -y3
    # of the elbow; stretched when it points away from axis 2, i.e. q3 = -atan2(0.6, 0.155)
    assert solver.q3_stretched == pytest.approx(-math.atan2(0.600, 0.155), abs=1e-12)
    assert solver.q5_singular == 0.0  # the fold: z6 along z4 at q5 = 0
    zero = np.zeros(6)
    zero[4] = 0.5  # off the fold
    assert solver.branch_of(zero) == 0  # the zero configuration is the nominal branch
    flip = zero.copy()
    flip[[3, 4, 5]] = [np.pi, -0.5, -np.pi]  # the same pose, other wrist branch
    np.testing.assert_allclose(robot.ee_pose(flip), robot.ee_pose(zero), atol=1e-12)
    assert solver.branch_of(flip) == 1


# -- counts --------------------------------------------------------------------------------
def test_ur5_branch_counts():
    """All eight branches exist for most poses; fewer where the elbow cannot reach.

    theta1 (2 roots) and theta5 (2 roots) always exist for a pose the arm reaches;
    each of the four (shoulder, wrist) pairs then leaves the point on axis 4 at a
    definite distance from axis 2, which the two-link elbow reaches (2 elbow
    branches) or not. So counts are 2, 4, 6 or 8; with the full +-2 pi limits,
    every existing branch is valid. Of uniformly random configurations about 3/4
    give all eight.
    """
    robot = load_robot("ur5")
    solver = analytic_solver(robot)
    generic = np.array([0.3, -1.2, 1.4, -0.9, 1.1, 0.5])
    assert solver.solve(fk(robot, generic))[1].sum() == 8
    res = solver.branches(fk(robot, random_q(robot, 400, seed=4)))
    count = res.exists.sum(axis=1)
    assert set(count) <= {2, 4, 6, 8}
    assert np.array_equal(res.valid, res.exists)
    assert 0.6 <= np.mean(count == 8) <= 0.9
    # the elbow branches come in pairs
    pairs = res.exists.reshape(-1, 2, 2, 2)
    assert np.array_equal(pairs[:, :, 0, :], pairs[:, :, 1, :])


def test_table_i_arm_branch_counts():
    """Both shoulder roots and both wrist roots always exist (no offset along axis 2, a
    full wrist); an elbow pair exists where the wrist centre is in reach of that
    shoulder: 4 or 8 branches. The front shoulder is the nearer one, so its pair
    exists for every reachable pose (unless the wrist centre comes within
    |0.65 - |(0.155, 0.6)|| = 30 mm of axis 2). The joint limits (q2 -55..115 deg,
    q3 -210..70 deg, q5 +-135 deg) leave 2 or 4 valid branches for most poses."""
    robot = load_robot("six_axis_arm")
    solver = analytic_solver(robot)
    res = solver.branches(fk(robot, random_q(robot, 400, seed=5)))
    assert set(res.exists.sum(axis=1)) <= {4, 8}
    assert np.all(res.exists[:, :4])
    assert np.all(res.valid.sum(axis=1) >= 1)  # the configuration the pose came from


def test_no_branch_is_missed():
    """DLS from many random seeds finds only branches the closed form has, at its q."""
    for name in ("ur5", "six_axis_arm"):
        robot = load_robot(name)
        solver = analytic_solver(robot)
        qs = random_q(robot, 10, seed=6)
        targets = fk(robot, qs)
        res = solver.branches(targets)
        seeds = random_q(robot, 10 * 48, seed=7)
        tgt = np.repeat(targets, 48, axis=0)
        dls = robot.chain.ik(robot.ee_joint, robot.ee_placement, tgt[:, :3, 3], seeds,
                             target_rotation=tgt[:, :3, :3], tolerance=1e-10,
                             max_iterations=150)
        ok = np.flatnonzero(dls.success)
        assert len(ok) >= 100
        pose = ok // 48
        k = solver.branch_of(dls.q[ok])
        assert np.all(res.exists[pose, k])
        assert angle_diff(dls.q[ok], res.q[pose, k]).max() <= 1e-6


# -- unreachable and malformed -------------------------------------------------------------
@pytest.mark.parametrize("name", ["six_axis_arm", "ur5"])
def test_unreachable_poses_have_no_branch(name):
    robot = load_robot(name)
    solver = analytic_solver(robot)
    rng = np.random.default_rng(8)
    far = fk(robot, random_q(robot, 50, seed=9))
    direction = rng.normal(size=(50, 3))
    far[:, :3, 3] = 3 * solver.reach * direction / np.linalg.norm(direction, axis=1)[:, None]
    res = solver.branches(far)
    assert not np.any(res.exists) and not np.any(res.valid)
    assert np.all(np.isfinite(res.q))
    near = solver.nearest(far, random_q(robot, 50, seed=10))
    assert np.all(near.branch == -1) and not np.any(near.valid)
    assert np.all(np.isinf(near.distance)) and np.all(np.isfinite(near.q))


def test_ur5_wrist_point_on_the_shoulder_axis_is_unreachable():
    """The point where axes 5 and 6 meet is 109 mm (the UR5's d4) off axis 1 at best."""
    robot = load_robot("ur5")
    solver = analytic_solver(robot)
    pose = fk(robot, np.zeros(6))[0]
    # move the tool so that the wrist point lies on axis 1 (the world z axis)
    wrist = pose[:3, :3] @ solver._wrist_ee + pose[:3, 3]
    pose[:2, 3] -= wrist[:2]
    res = solver.branches(pose[None])
    assert not np.any(res.exists)


def test_poses_must_be_a_finite_batch():
    solver = analytic_solver(load_robot("ur5"))
    with pytest.raises(RobotError, match=r"\(N, 4, 4\)"):
        solver.solve(np.eye(3))
    bad = np.eye(4)[None].copy()
    bad[0, 0, 3] = np.nan
    with pytest.raises(RobotError, match="finite"):
        solver.solve(bad)
    assert solver.solve(np.eye(4))[0].shape == (1, BRANCHES, 6)


# -- seeds ---------------------------------------------------------------------------------
def test_nearest_picks_the_branch_of_the_seed(arm):
    robot, solver, _ = arm
    qs = regular(robot, solver, random_q(robot, 100, seed=11), margin=1e-4)
    targets = fk(robot, qs)
    seeds = qs + np.random.default_rng(12).uniform(-0.02, 0.02, qs.shape)
    near = solver.nearest(targets, seeds)
    assert np.all(near.valid)
    assert np.array_equal(near.branch, solver.branch_of(qs))
    # the angles are the representatives nearest the seed: q itself, not q + 2 pi k
    np.testing.assert_allclose(near.q, qs, atol=1e-9)
    np.testing.assert_allclose(near.distance, np.linalg.norm(near.q - seeds, axis=1))


def test_one_branch_alone_is_that_branch_of_all(arm):
    """on_branch solves only its branch (each branching step keeps one side): the same angles,
    existence and validity as that branch of branches(), bit for bit, on random and on
    unreachable poses, with the seed's 2 pi copies; a neighbouring branch is another answer
    (the comparison sees which branch is taken)."""
    robot, solver, _ = arm
    qs = random_q(robot, 300, seed=31)
    targets = fk(robot, qs)
    targets[::7, :3, 3] += 5.0  # out of reach: no branch exists there
    res = solver.branches(targets)
    seed = qs[0]
    assert not res.exists[::7].any() and res.exists.any()
    for k in range(8):
        q, exists, valid = solver.on_branch(targets, k, seed)
        want = solver._near_seed(res.q[:, k], np.broadcast_to(seed, res.q[:, k].shape))
        assert np.array_equal(q, want) and np.array_equal(exists, res.exists[:, k])
        assert np.array_equal(valid, res.valid[:, k])
        other = solver._near_seed(res.q[:, k ^ 1], np.broadcast_to(seed, q.shape))
        assert not np.array_equal(q[exists], other[exists])


def test_dls_seeded_near_a_branch_converges_to_it(arm):
    robot, solver, _ = arm
    qs = regular(robot, solver, random_q(robot, 30, seed=13), margin=1e-3)
    targets = fk(robot, qs)
    q, valid = solver.solve(targets)
    i, k = np.nonzero(valid)
    seeds = q[i, k] + np.random.default_rng(14).uniform(-0.05, 0.05, (len(i), 6))
    dls = robot.chain.ik(robot.ee_joint, robot.ee_placement, targets[i, :3, 3], seeds,
                         target_rotation=targets[i, :3, :3], tolerance=1e-10)
    # near a joint limit the clamped DLS may stall; it must converge nearly everywhere
    assert np.mean(dls.success) >= 0.95
    ok = dls.success
    assert np.array_equal(solver.branch_of(dls.q[ok]), k[ok])
    assert angle_diff(dls.q[ok], q[i[ok], k[ok]]).max() <= 1e-6


def test_the_base_pose_is_honoured():
    moved = load_robot("ur5", base=BASE)
    home = load_robot("ur5")
    qs = random_q(home, 20, seed=15)
    q_home, v_home = analytic_solver(home).solve(fk(home, qs))
    q_moved, v_moved = analytic_solver(moved).solve(fk(moved, qs))
    assert np.array_equal(v_home, v_moved)
    assert angle_diff(q_home[v_home], q_moved[v_moved]).max() <= 1e-9
