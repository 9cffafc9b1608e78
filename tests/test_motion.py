"""The certified motion check never passes a motion that touches anything.

Oracles: dense sampling of the interpolated motion (with coal-free, exact
segment geometry from planner.ssv) and the measured displacement of the
capsules against the bounds the certificate relies on.
"""

import math

import numpy as np
import pytest

from planner.cspace import check_motions, margin_rates, node_margins
from planner.ssv import Capsule, Rectangle, Sphere
from planner.world import Obstacles, motion_bounds, self_collision_pairs
from robots import load_robot, pose_from_xyz_rpy


@pytest.fixture(scope="module", params=["six_axis_arm_tool", "ur5"])
def arm(request):
    return load_robot(request.param, base=pose_from_xyz_rpy([0, 0, 0.1], [0.0, 0.0, 0.3]))


def test_lever_bounds_hold(arm):
    rng = np.random.default_rng(0)
    q0 = rng.uniform(arm.lower, arm.upper, size=(300, arm.nq))
    dq = rng.normal(0, 0.15, size=q0.shape)
    q1 = q0 + dq
    mb = motion_bounds(arm)
    c = mb.motion_levers(mb.axis_distances(q0), mb.axis_distances(q1), dq).sum(axis=1)
    coarse = np.abs(dq) @ mb.lever_arms
    assert np.all(c <= coarse + 1e-12)  # the refined bound is never looser
    s0, _ = arm.capsules_in_world(q0)
    for s in np.linspace(0.0, 1.0, 41)[1:]:
        ss, _ = arm.capsules_in_world(q0 + s * dq)
        moved = np.linalg.norm(ss - s0, axis=3).max(axis=2)  # (N, K) end points
        assert np.all(moved <= s * coarse + 1e-12)
    # the refined bound: displacement from the nearer end is at most half of it
    for s in np.linspace(0.0, 1.0, 21):
        ss, _ = arm.capsules_in_world(q0 + s * dq)
        s1, _ = arm.capsules_in_world(q1)
        d0 = np.linalg.norm(ss - s0, axis=3).max(axis=2)
        d1 = np.linalg.norm(ss - s1, axis=3).max(axis=2)
        assert np.all(np.minimum(d0, d1) <= 0.5 * c + 1e-12)


def test_certificate_is_sound_against_dense_sampling(arm):
    rng = np.random.default_rng(1)
    # obstacles where the arm goes: at capsule points of random configurations
    seg, _ = arm.capsules_in_world(rng.uniform(arm.lower, arm.upper, size=(3, arm.nq)))
    p = seg[:, -2].mean(axis=1)  # (3, 3) points on a distal link
    obstacles = Obstacles([
        Sphere(p[0], 0.06),
        Capsule(p[1] + [0, -0.2, 0], p[1] + [0, 0.2, 0], 0.03),
        Rectangle.from_block(p[2], np.eye(3), [0.3, 0.2, 0.02]),
    ])
    clearance = 0.01
    q0 = rng.uniform(arm.lower, arm.upper, size=(400, arm.nq))
    q1 = q0 + rng.normal(0, 0.5, size=q0.shape)
    m0 = node_margins(arm, q0, obstacles, clearance)
    m1 = node_margins(arm, q1, obstacles, clearance)
    ends_ok = (m0.min(axis=1) >= 0) & (m1.min(axis=1) >= 0)
    free = check_motions(arm, q0, q1, obstacles, clearance)
    assert not np.any(free & ~ends_ok)
    dense_ok = np.ones(len(q0), dtype=bool)
    for s in np.linspace(0.0, 1.0, 201):
        m = node_margins(arm, q0 + s * (q1 - q0), obstacles, clearance)
        dense_ok &= m.min(axis=1) >= 0
    # sound: a certified motion never touches anything at any dense sample
    assert not np.any(free & ~dense_ok)
    # and useful: most motions that are free (and not grazing) get certified
    assert free.sum() >= 0.5 * dense_ok.sum()
    assert dense_ok.sum() > 20 and (~dense_ok & ends_ok).sum() > 0


def test_self_pair_rates_ignore_common_joints(arm):
    pairs = self_collision_pairs(arm)
    rng = np.random.default_rng(2)
    q0 = rng.uniform(arm.lower, arm.upper, size=(50, arm.nq))
    dq = np.zeros_like(q0)
    dq[:, 0] = 0.3  # the first joint moves everything rigidly
    rate = margin_rates(arm, q0, q0 + dq)
    k = len(arm.capsules)
    fixed = np.array([c.joint == 0 for c in arm.capsules])
    for p, (i, j) in enumerate(pairs):
        if not fixed[i] and not fixed[j]:
            assert np.all(rate[:, k + p] == 0.0)
    # and the distances of those pairs indeed do not change
    m0 = node_margins(arm, q0, Obstacles([]), 0.0)[:, k:]
    m1 = node_margins(arm, q0 + dq, Obstacles([]), 0.0)[:, k:]
    moving = ~(fixed[pairs[:, 0]] | fixed[pairs[:, 1]])
    np.testing.assert_allclose(m0[:, moving], m1[:, moving], atol=1e-9)
    assert math.isfinite(rate.sum())


SCENARIOS = __import__("pathlib").Path(__file__).parent / "scenarios"


def test_urdf_bodies_include_the_capsule_radius_in_their_rate():
    """A box link sweeps its corner through a ball: the end points are clear, the
    middle is not, and the certificate for the URDF geometry must not pass it."""
    from planner.world import arm_bodies

    robot = load_robot(SCENARIOS / "post_arm.urdf", ee_frame="ee")
    bodies = arm_bodies(robot, "urdf")
    q0, q1 = np.array([0.0, 0.0]), np.array([np.radians(30), 0.0])
    ang = np.radians(60)  # the box corner (at 45 deg) passes 60 deg at mid motion
    ball = Obstacles([Sphere([0.066 * np.cos(ang), 0.066 * np.sin(ang), 0.5], 0.001)])
    s = np.linspace(0.0, 1.0, 201)
    m = node_margins(bodies, q0 + s[:, None] * (q1 - q0), ball, 0.0)[:, 0]
    assert m[0] > 0 and m[-1] > 0 and m.min() < 0
    assert not check_motions(bodies, q0, q1, ball, 0.0)[0]
    # the rate bounds the sampled slope of the mesh distance
    rate = margin_rates(bodies, q0[None], q1[None])[0, 0]
    assert np.max(np.abs(np.diff(m))) / (s[1] - s[0]) <= rate + 1e-9


def test_urdf_model_certificate_sound_on_ur5():
    from planner.world import arm_bodies

    ur5 = load_robot("ur5")
    bodies = arm_bodies(ur5, "urdf")
    rng = np.random.default_rng(5)
    q0 = rng.uniform(-2.5, 2.5, size=(25, 6))
    q1 = q0 + rng.normal(0, 0.4, size=q0.shape)
    seg, _ = ur5.capsules_in_world(rng.uniform(-2.5, 2.5, size=(1, 6)))
    ball = Obstacles([Sphere(seg[0, 3].mean(axis=0), 0.08)])
    free = check_motions(bodies, q0, q1, ball, 0.005)
    dense_ok = np.ones(len(q0), dtype=bool)
    for s in np.linspace(0.0, 1.0, 41):
        dense_ok &= node_margins(bodies, q0 + s * (q1 - q0), ball, 0.005).min(axis=1) >= 0
    assert not np.any(free & ~dense_ok)
    assert free.sum() > 0


def test_refined_arms_add_the_mesh_term_to_self_pairs_only():
    """UR5 (capsules fitted, self pairs refined on the meshes): the obstacle and arm-arm
    channels are capsule distances, so their rate is the cores' bound, as for an arm with
    nothing refined; the self pairs' rate adds ``|dq_j| r``. Oracles: the capsule distances'
    change over each motion (obstacles: exact SSV; another arm's capsule) stays within the
    cores' rate; the link meshes' distance stays within the self pairs' rate. Negative
    control: the cores' rate alone does not bound the meshes (the term is needed there)."""
    from planner.world import arm_bodies, self_pair_masks
    from planner.world.self_pairs import link_meshes

    arm = load_robot("ur5")
    bodies = arm_bodies(arm, "capsules")
    assert bodies.refined
    rng = np.random.default_rng(3)
    q0 = rng.uniform(arm.lower, arm.upper, size=(150, arm.nq))
    q1 = q0 + rng.normal(0.0, 0.3, size=q0.shape)
    mb = motion_bounds(arm)
    core = mb.motion_levers(mb.axis_distances(q0), mb.axis_distances(q1), q1 - q0)
    core_rate = core[:, :, bodies.capsule_of].sum(axis=1)
    eps = 64 * np.finfo(float).eps  # sums of a few lever terms of a metre or less
    np.testing.assert_allclose(bodies.body_rates(q0, q1), core_rate, rtol=0, atol=eps)
    rates = margin_rates(bodies, q0, q1)
    k = len(bodies)
    np.testing.assert_allclose(rates[:, :k], core_rate, rtol=0, atol=eps)
    pairs = bodies.self_pairs
    masks = self_pair_masks(arm, bodies.capsule_of[pairs])
    c = core[:, :, bodies.capsule_of]
    core_pairs = (np.einsum("ejp,jp->ep", c[:, :, pairs[:, 0]], masks[0])
                  + np.einsum("ejp,jp->ep", c[:, :, pairs[:, 1]], masks[1]))
    assert np.all(rates[:, k:] >= core_pairs - eps) and np.any(rates[:, k:] > core_pairs + 1e-3)
    # capsule channels: obstacle distances and another arm's capsules change within the rate
    ball = Obstacles([Sphere([0.3, 0.2, 0.4], 0.05)])
    other = load_robot("ur5", base=pose_from_xyz_rpy([0.6, 0.0, 0.0], [0.0, 0.0, math.pi]))
    qo = rng.uniform(other.lower, other.upper, size=(len(q0), other.nq))
    seg_o, rad_o = other.capsules_in_world(qo)
    seg0, radii = arm.capsules_in_world(q0)
    seg1, _ = arm.capsules_in_world(q1)
    d_obs = [ball.distances(s, radii) for s in (seg0, seg1)]
    # (the planner's obstacle channels are these capsule distances, not refined ones)
    np.testing.assert_allclose(node_margins(bodies, q0, ball, 0.0)[:, :k], d_obs[0], rtol=0,
                               atol=eps)
    assert np.all(np.abs(d_obs[1] - d_obs[0]) <= core_rate + eps)
    for t in (0.25, 0.5, 0.75):  # inside the motion: the certificate's bound from the ends
        mid, _ = arm.capsules_in_world(q0 + t * (q1 - q0))
        assert np.all(ball.distances(mid, radii)
                      >= np.minimum(d_obs[0], d_obs[1]) - 0.5 * core_rate - eps)
    from planner.world import bodies_distances
    from planner.world.capsule_distances import pair_distances

    every = np.array([(a, b) for a in range(k) for b in range(len(rad_o))])
    d_arm = [np.stack([pair_distances(s[n:n + 1], radii, seg_o[n:n + 1], rad_o, every)[0]
                       for n in range(len(q0))]) for s in (seg0, seg1)]
    # (the planner's arm-arm channels are these capsule distances)
    np.testing.assert_allclose(bodies_distances(bodies, q0, arm_bodies(other, "capsules"), qo),
                               d_arm[0], rtol=0, atol=eps)
    assert np.all(np.abs(d_arm[1] - d_arm[0]) <= core_rate[:, every[:, 0]] + eps)
    assert np.any(np.abs(d_arm[1] - d_arm[0]) > 0.5 * core_rate[:, every[:, 0]])  # it bites
    # self pairs: the link meshes' distance changes within the self pairs' rate, not the cores'
    meshes = link_meshes(arm)
    links = meshes.capsule_link[pairs]
    rot0, pos0 = arm.chain.joint_poses(q0)
    rot1, pos1 = arm.chain.joint_poses(q1)
    change = np.array([[abs(meshes.mesh_distance(rot1[e], pos1[e], a, b)
                            - meshes.mesh_distance(rot0[e], pos0[e], a, b)) for a, b in links]
                       for e in range(len(q0))])
    coal_tol = 1e-9  # two coal distances, each to its GJK tolerance (1e-10 m), with room
    assert np.all(change <= rates[:, k:] + coal_tol)
    assert np.any(change > 1.5 * core_pairs)  # the control: the cores' rate would not do


def test_manipulability_of_an_arm_with_fewer_than_six_joints():
    robot = load_robot(SCENARIOS / "post_arm.urdf", ee_frame="ee")
    q = np.array([0.3, 0.7])
    jac = robot.jacobian(q)
    assert robot.jacobian_det(q) == pytest.approx(np.sqrt(np.linalg.det(jac.T @ jac)), rel=1e-12)
    assert robot.jacobian_det(q) > 1e-3


# -- leave-outs that keep every decision ------------------------------------------------------
def _ur5_motions(n: int = 600, seed: int = 7):
    arm = load_robot("ur5", base=pose_from_xyz_rpy([0.1, 0.2, 0.3], [math.pi, 0.2, 0.1]))
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(arm.lower, arm.upper, size=(n, arm.nq))
    step = rng.choice([0.01, 0.05, 0.2, 0.8], size=(n, 1))
    return arm, q0, q0 + rng.normal(size=q0.shape) * step


OBS = Obstacles([Sphere([0.3, 0.2, 0.4], 0.05), Capsule([0.0, 0.0, 0.5], [0.3, 0.2, 0.6], 0.05)])


def test_floors_keep_every_decision_and_save_refinements(monkeypatch):
    """certify_motions with floors: the same decisions, first hits and samples, fewer meshes.

    The mesh-refined UR5 self pairs keep their capsule (or hull) margin where it
    clears its floor. The negative control: stand-ins just under the floors (still
    lower bounds of the margins) change the outcome, so the floor is what keeps
    the decisions.
    """
    from planner.world import arm_bodies, certify_motions
    from planner.world import self_pairs as sp

    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    arm, q0, q1 = _ur5_motions()
    bodies = arm_bodies(arm, "capsules")
    c = 0.005
    m0, m1 = node_margins(bodies, q0, OBS, c), node_margins(bodies, q1, OBS, c)
    rate = margin_rates(bodies, q0, q1)
    dq = q1 - q0
    meshes = []
    real = sp.LinkMeshes.mesh_distance
    monkeypatch.setattr(sp.LinkMeshes, "mesh_distance",
                        lambda self, *a: meshes.append(1) or real(self, *a))

    def exact(i, s):
        return node_margins(bodies, q0[i] + s[:, None] * dq[i], OBS, c)

    def floored(i, s, floor):
        return node_margins(bodies, q0[i] + s[:, None] * dq[i], OBS, c, floor=floor)

    ref = certify_motions(m0, m1, rate, exact)
    n_exact = len(meshes)
    got = certify_motions(m0, m1, rate, floored, floors=True)
    n_floored = len(meshes) - n_exact
    assert 0 < ref.free.sum() < len(ref.free)
    assert np.array_equal(got.free, ref.free)
    assert np.array_equal(got.hit_s, ref.hit_s, equal_nan=True)
    assert got.samples == ref.samples
    assert 0 < n_floored < n_exact  # refinements left out, some still needed

    def under(i, s, floor):  # a lower bound, but under the floor where the margin clears it
        m = exact(i, s)
        return np.where(m >= floor, 0.5 * floor, m)

    bad = certify_motions(m0, m1, rate, under, floors=True)
    assert not (np.array_equal(bad.free, ref.free) and bad.samples == ref.samples)


def test_removal_only_margins_are_exact_where_kept(monkeypatch):
    """node_margins(removal_only=True): kept rows exact, removed rows still removed, cheaper.

    Link pairs closer than the clearance are found by coal's contact test alone
    (``LinkMeshes.within``), not measured."""
    from planner.world import arm_bodies
    from planner.world import self_pairs as sp

    arm, q, _ = _ur5_motions(800, 9)
    bodies = arm_bodies(arm, "capsules")
    meshes, tests = [], []
    real = sp.LinkMeshes.mesh_distance
    monkeypatch.setattr(sp.LinkMeshes, "mesh_distance",
                        lambda self, *a: meshes.append(1) or real(self, *a))
    real_within = sp.LinkMeshes.within
    monkeypatch.setattr(sp.LinkMeshes, "within",
                        lambda self, *a: tests.append(real_within(self, *a)) or tests[-1])
    for backend in ("numba", "numpy"):
        monkeypatch.setenv("SSVPLAN_KERNELS", backend)
        meshes.clear()
        tests.clear()
        ref = node_margins(bodies, q, OBS, 0.005)
        n_ref = len(meshes)
        assert not tests  # (exact rows: measured)
        got = node_margins(bodies, q, OBS, 0.005, removal_only=True)
        n_got = len(meshes) - n_ref
        removed = ref.min(axis=1) < 0
        assert 0 < removed.sum() < len(q)
        assert np.array_equal(got.min(axis=1) < 0, removed)
        assert np.array_equal(got[~removed], ref[~removed])
        assert np.all(got <= ref)  # removed rows: lower bounds
        assert n_got < n_ref
        assert any(tests) and n_got + sum(tests) == len(tests)  # contacts: tested only
    # negative control: a contact test that finds contact everywhere is caught
    monkeypatch.setattr(sp.LinkMeshes, "within", lambda self, *a: True)
    bad = node_margins(bodies, q, OBS, 0.005, removal_only=True)
    assert not (np.array_equal(bad.min(axis=1) < 0, removed)
                and np.array_equal(bad[~removed], ref[~removed]))


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_node_margins_of_a_row_do_not_depend_on_the_batch(monkeypatch, backend):
    """The margins of a configuration are the same bits alone, repeated or among others (the
    path connectors measure their shared exact end once and repeat it): the UR5, whose self
    pairs are refined on the meshes in many of these rows, and the Table I arm."""
    from planner.world import arm_bodies
    from planner.world import self_pairs as sp

    monkeypatch.setenv("SSVPLAN_KERNELS", backend)
    hulls = []
    real = sp.LinkMeshes.hull_bounds
    monkeypatch.setattr(sp.LinkMeshes, "hull_bounds",
                        lambda self, *a: hulls.append(1) or real(self, *a))
    arm, q, _ = _ur5_motions(60, 21)
    for robot, qs in ((arm, q), (load_robot("six_axis_arm_tool"), q)):
        bodies = arm_bodies(robot, "capsules")
        whole = node_margins(bodies, qs, OBS, 0.005)
        alone = np.concatenate([node_margins(bodies, x[None], OBS, 0.005) for x in qs])
        assert np.array_equal(whole, alone)
        again = node_margins(bodies, np.repeat(qs[:1], 7, axis=0), OBS, 0.005)
        assert np.array_equal(again, np.repeat(alone[:1], 7, axis=0))
    assert arm_bodies(arm, "capsules").refined and hulls  # (the refinement ran)


#: coal's contact test (its default request: GJK tolerance 1e-6, relative) against its
#: distance (1e-10): poses this close to a margin are not compared [m]
CONTACT_TOL = 1e-6


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_link_contact_test_agrees_with_the_mesh_distance(name):
    """LinkMeshes.within(a, b, m) is True exactly where the measured mesh distance is below m
    (random poses, every checked link pair, m = 5 and 20 mm); both answers occur. The
    Panda's hand links hold four collision objects each (every pair of objects is tested)."""
    from planner.world import arm_bodies
    from planner.world.self_pairs import link_meshes

    arm = load_robot(name)
    q = np.random.default_rng(4).uniform(arm.lower, arm.upper, size=(300, arm.nq))
    bodies = arm_bodies(arm, "capsules")
    meshes = link_meshes(arm)
    links = sorted({(int(a), int(b)) for a, b in meshes.capsule_link[bodies.self_pairs]})
    if name == "panda":
        assert max(len(meshes._objects[i]) for pair in links for i in pair) > 1
    rot, pos = arm.chain.joint_poses(q)
    seen = set()
    for n in range(len(q)):
        for a, b in links:
            d = meshes.mesh_distance(rot[n], pos[n], a, b)
            for m in (0.005, 0.02):
                if abs(d - m) < CONTACT_TOL:
                    continue  # (the contact test and the distance agree to its tolerance)
                inside = meshes.within(rot[n], pos[n], a, b, m)
                assert inside == (d < m), (n, a, b, m, d)
                seen.add(inside)
    assert seen == {True, False}


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_hull_bounds_of_a_batch_are_coal_distances_each_alone(name):
    """LinkMeshes.hull_bounds (one placement per joint and configuration, one result object
    cleared before each call) gives each entry the bits of a call of its own: coal's distance
    of the two hulls, fresh placements and result, minus GJK_SLACK (random poses, every pair
    of capsules with hulls, in a shuffled order). Negative control: the result object reused
    without clearing (coal keeps the least distance seen) changes many entries."""
    import coal

    from planner.world import self_pairs as sp

    arm = load_robot(name)
    meshes = sp.link_meshes(arm)
    q = np.random.default_rng(8).uniform(arm.lower, arm.upper, size=(40, arm.nq))
    rot, pos = arm.chain.joint_poses(q)
    caps = [i for i, h in enumerate(meshes.hulls) if h is not None]
    entries = np.array([(r, i, k) for r in range(len(q)) for i in caps for k in caps if i < k])
    entries = entries[np.random.default_rng(9).permutation(len(entries))]
    rows, i, k = entries.T
    got = meshes.hull_bounds(rot, pos, rows, i, k)

    def alone(r, a, b, res):
        ja, jb = meshes._cap_joint[a], meshes._cap_joint[b]
        return float(coal.distance(
            meshes.hulls[a], coal.Transform3s(rot[r, ja], pos[r, ja]), meshes.hulls[b],
            coal.Transform3s(rot[r, jb], pos[r, jb]), sp._REQ, res)) - sp.GJK_SLACK

    ref = np.array([alone(r, a, b, coal.DistanceResult()) for r, a, b in entries])
    assert np.array_equal(got, ref)
    assert float(meshes.hull_distance(rot[3], pos[3], caps[0], caps[-1])) == alone(
        3, caps[0], caps[-1], coal.DistanceResult())
    kept = coal.DistanceResult()
    stale = np.array([alone(r, a, b, kept) for r, a, b in entries])
    assert (stale != ref).sum() > len(ref) // 4
