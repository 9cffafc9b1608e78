"""Issue 11: the six-axis arm sees its flange or tool folding back onto the forearm.

The forearm after joint 4 is two capsules (``link4_0``, the wrist housing round
the wrist centre, and ``link4_1``, the forearm proper), the flange/tool is
``link6_0`` (see ``scripts/make_six_axis_urdf.py``). In Table I's frames +z4
points from the wrist back to the elbow and the flange lies along +z6, so
theta5 = 0 is the *folded* wrist (the tool along the forearm) and |theta5| =
135 deg, the joint limit, the straightest. The distance of the forearm proper
to the flange depends on theta5 alone and has a closed form, which, with coal,
is the oracle here. The old model (one forearm capsule through the wrist
centre) is rebuilt from its old numbers as the negative control.
"""

from __future__ import annotations

import math

import coal
import numpy as np
import pytest

from planner.cspace import check_motions, node_margins
from planner.world import Obstacles, pair_distances, self_collision_pairs
from robots import load_robot

CLEARANCE = 0.005  # [m] the examples' clearance
WRIST_HOUSING = 0.150  # [m] wrist centre to the forearm proper (the generator's value)
R_FOREARM, R_FLANGE = 0.065, 0.050  # [m]
#: Example 1's start posture (R1 and R2), with theta5 replaced below [deg].
POSTURE_DEG = (180.4, 85.5, -70.1, -127.5, -84.9, -91.5)
NO_OBSTACLES = Obstacles([])

ARMS = {"six_axis_arm": 0.080, "six_axis_arm_tool": 0.100}  # link6 capsule length [m]


@pytest.fixture(scope="module", params=sorted(ARMS))
def arm(request):
    return load_robot(request.param)


def flange_length(arm) -> float:
    return ARMS[arm.urdf_path.stem]


def index(arm, name: str) -> int:
    return [c.name for c in arm.capsules].index(name)


def posture(theta5_deg: float) -> np.ndarray:
    q = np.radians(np.array(POSTURE_DEG))
    q[4] = math.radians(theta5_deg)
    return q


def closed_form(theta5_deg: float, length: float) -> float:
    """Surface distance forearm proper / flange at theta5 (both on rays from the wrist centre).

    The forearm proper's core starts WRIST_HOUSING along +z4, the flange's core
    runs from the wrist centre along +z6 for ``length``; the angle between the
    rays is |theta5|.
    """
    s, t = WRIST_HOUSING, math.radians(abs(theta5_deg))
    r = R_FOREARM + R_FLANGE
    if t >= math.pi / 2:
        return s - r
    if s * math.cos(t) <= length:
        return s * math.sin(t) - r
    return math.sqrt(s * s + length * length - 2 * s * length * math.cos(t)) - r


def fold_limit(length: float) -> float:
    """|theta5| [deg] below which the flange/tool is closer than CLEARANCE (closed form)."""
    lo, hi = 1.0, 89.0  # closed_form rises monotonically from the fold to 90 deg
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if closed_form(mid, length) < CLEARANCE else (lo, mid)
    return 0.5 * (lo + hi)


def coal_segment(a: np.ndarray, b: np.ndarray, radius: float):
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    tf = coal.Transform3s()
    tf.setRotation(np.column_stack([x, np.cross(z, x), z]))
    tf.setTranslation(0.5 * (a + b))
    return coal.Capsule(radius, length), tf


def coal_distance(seg0, r0, seg1, r1) -> float:
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-10
    return float(coal.distance(*coal_segment(*seg0, r0), *coal_segment(*seg1, r1), req,
                               coal.DistanceResult()))


def self_margins(arm, qs) -> np.ndarray:
    """The planner's self-collision margins (N, P): the self-pair columns of node_margins."""
    k = len(arm.capsules)
    return node_margins(arm, np.atleast_2d(qs), NO_OBSTACLES, CLEARANCE)[:, k:]


# -- the old model, rebuilt: one forearm capsule (0, 0, 0.3) -> wrist centre -----------------
def old_model(arm, qs):
    """The old capsules at qs (link4_0 and link4_1 merged back): segments, radii, joints, names."""
    seg, radii = arm.capsules_in_world(np.atleast_2d(qs))
    h, f = index(arm, "link4_0"), index(arm, "link4_1")
    merged = seg.copy()
    merged[:, h, 0] = seg[:, f, 0]  # (0, 0, 0.3) ... wrist centre (link4_0's far end)
    keep = [k for k in range(len(radii)) if k != f]
    joints = [int(arm.capsules[k].joint) for k in keep]
    return merged[:, keep], radii[keep], joints, [arm.capsules[k].name for k in keep]


def old_checked_pairs(arm) -> tuple[np.ndarray, list[str]]:
    """The pairs the old model checks: same rules as the planner (topology, then the 95 % rule)."""
    parents = arm.model.parents
    rng = np.random.default_rng(12345)
    qs = rng.uniform(arm.lower, arm.upper, size=(400, arm.nq))
    seg, radii, joints, names = old_model(arm, qs)
    cand = np.array([(i, j) for i in range(len(joints)) for j in range(i + 1, len(joints))
                     if joints[i] != joints[j] and parents[joints[i]] != joints[j]
                     and parents[joints[j]] != joints[i]])
    d = pair_distances(seg, radii, seg, radii, cand)
    return cand[np.mean(d <= 0.0, axis=0) < 0.95], names


def old_self_margins(arm, qs) -> np.ndarray:
    pairs, _ = old_checked_pairs(arm)
    seg, radii, _, _ = old_model(arm, qs)
    return pair_distances(seg, radii, seg, radii, pairs) - CLEARANCE


# -- the model -----------------------------------------------------------------------------
def test_split_forearm_encloses_exactly_the_old_capsule(arm):
    """No body shrinks: the two forearm capsules are the old one, cut in two."""
    h, f = arm.capsules[index(arm, "link4_0")], arm.capsules[index(arm, "link4_1")]
    assert h.link == f.link == "link4" and h.radius == f.radius == R_FOREARM
    np.testing.assert_allclose(h.b, [0, 0, 0], atol=1e-12)  # the wrist centre
    np.testing.assert_allclose(h.a, [0, 0, WRIST_HOUSING], atol=1e-12)
    np.testing.assert_allclose(f.b, h.a, atol=1e-12)
    np.testing.assert_allclose(f.a, [0, 0, 0.300], atol=1e-12)
    rng = np.random.default_rng(7)
    pts = rng.uniform([-0.1, -0.1, -0.1], [0.1, 0.1, 0.4], size=(20000, 3))

    def seg_dist(p, a, b):
        u = b - a
        t = np.clip((p - a) @ u / (u @ u), 0.0, 1.0)
        return np.linalg.norm(p - (a + t[:, None] * u), axis=1)

    old = seg_dist(pts, np.array([0, 0, 0.3]), np.zeros(3)) <= R_FOREARM
    new = np.minimum(seg_dist(pts, h.a, h.b), seg_dist(pts, f.a, f.b)) <= R_FOREARM
    assert old.sum() > 1000 and np.array_equal(old, new)
    fl = arm.capsules[index(arm, "link6_0")]  # the flange/tool is unchanged
    np.testing.assert_allclose([*fl.a, *fl.b], [0, 0, 0, 0, 0, flange_length(arm)], atol=1e-12)
    assert fl.radius == R_FLANGE


def test_forearm_flange_pair_is_checked_now_and_was_dropped_before(arm):
    names = [c.name for c in arm.capsules]
    pairs = {(names[i], names[j]) for i, j in self_collision_pairs(arm)}
    assert ("link4_1", "link6_0") in pairs  # forearm proper / flange: checked
    assert ("link4_0", "link6_0") not in pairs  # both contain the wrist centre: dropped
    old_pairs, old_names = old_checked_pairs(arm)
    old = {(old_names[i], old_names[j]) for i, j in old_pairs}
    assert ("link4_0", "link6_0") not in old  # the old forearm / flange pair: never checked
    assert old == {p for p in pairs if "link4_1" not in p}  # everything else as before


def test_pair_distance_is_the_closed_form_of_theta5(arm):
    """Over random configurations the planner's distance equals the closed form and coal."""
    names = [c.name for c in arm.capsules]
    col = [(names[i], names[j]) for i, j in self_collision_pairs(arm)].index(("link4_1", "link6_0"))
    rng = np.random.default_rng(3)
    qs = rng.uniform(arm.lower, arm.upper, size=(200, arm.nq))
    got = self_margins(arm, qs)[:, col] + CLEARANCE
    seg, radii = arm.capsules_in_world(qs)
    f, g = index(arm, "link4_1"), index(arm, "link6_0")
    length = flange_length(arm)
    for q, d, s in zip(qs, got, seg, strict=True):
        ref = closed_form(math.degrees(q[4]), length)
        assert d == pytest.approx(ref, abs=1e-9)
        assert d == pytest.approx(coal_distance(s[f], radii[f], s[g], radii[g]), abs=1e-6)
    # ... so it is kept: it touches in far fewer than 95 % of configurations
    touching = np.mean(got <= 0.0)
    assert 0.2 < touching < 0.5


# -- nodes ---------------------------------------------------------------------------------
@pytest.mark.parametrize("theta5", [0.0, 20.0, -20.0, 40.0, -45.0])
def test_folded_wrist_is_rejected_and_the_old_model_accepted_it(arm, theta5):
    q = posture(theta5)
    assert self_margins(arm, q).min() < 0  # rejected now
    assert old_self_margins(arm, q).min() > 0  # accepted by the old capsules
    # the oracle: coal on the placed capsules, and the closed form
    seg, radii = arm.capsules_in_world(q)
    f, g = index(arm, "link4_1"), index(arm, "link6_0")
    d = coal_distance(seg[f], radii[f], seg[g], radii[g])
    assert d == pytest.approx(closed_form(theta5, flange_length(arm)), abs=1e-6)
    assert d < -0.005  # a real interpenetration, not a graze


def test_neutral_configuration_is_folded_and_rejected(arm):
    """q = 0 has theta5 = 0: the flange/tool lies along the forearm, inside it."""
    q = arm.neutral()
    seg, _ = arm.capsules_in_world(q)
    g = seg[index(arm, "link6_0")]
    fore = seg[index(arm, "link4_1")]
    u, v = g[1] - g[0], fore[0] - fore[1]
    assert np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v) == pytest.approx(1.0)
    assert self_margins(arm, q).min() < 0
    assert old_self_margins(arm, q).min() > 0


@pytest.mark.parametrize("theta5", [60.0, -60.0, 90.0, -90.0, 120.0, -135.0, 135.0])
def test_ordinary_wrist_poses_are_accepted(arm, theta5):
    q = posture(theta5)
    assert self_margins(arm, q).min() > 0
    assert old_self_margins(arm, q).min() > 0
    assert closed_form(theta5, flange_length(arm)) > CLEARANCE


def test_fold_limit_is_where_the_margin_changes_sign(arm):
    limit = fold_limit(flange_length(arm))
    assert 52.5 < limit < 53.5  # 52.8 deg (80 mm flange), 53.1 deg (100 mm tool)
    eps = 0.05  # [deg]
    for sign in (1.0, -1.0):
        assert self_margins(arm, posture(sign * (limit + eps))).min() > 0
        assert self_margins(arm, posture(sign * (limit - eps))).min() < 0


# -- motions -------------------------------------------------------------------------------
def test_motion_from_straight_to_folded_wrist_is_caught(arm):
    q0, q1 = posture(-135.0), posture(-20.0)  # straightest wrist -> folded back
    assert not check_motions(arm, q0, q1, NO_OBSTACLES, CLEARANCE)[0]
    # the motion towards the fold stopping short of it is certified free
    assert check_motions(arm, q0, posture(-60.0), NO_OBSTACLES, CLEARANCE)[0]


def test_motion_through_the_fold_between_clear_ends_is_caught(arm):
    """Both ends are clear; the wrist swings through theta5 = 0 on the way."""
    q0, q1 = posture(-70.0), posture(70.0)
    assert self_margins(arm, np.stack([q0, q1])).min() > 0
    assert not check_motions(arm, q0, q1, NO_OBSTACLES, CLEARANCE)[0]
    # negative control: the old model accepts every configuration of that motion
    s = np.linspace(0.0, 1.0, 201)[:, None]
    assert old_self_margins(arm, q0 + s * (q1 - q0)).min() > 0
    # and the oracle agrees that the middle is a collision
    seg, radii = arm.capsules_in_world(0.5 * (q0 + q1))
    f, g = index(arm, "link4_1"), index(arm, "link6_0")
    assert coal_distance(seg[f], radii[f], seg[g], radii[g]) < 0
