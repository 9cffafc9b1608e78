"""The certified motion check never passes a motion that touches anything.

Oracles: dense sampling of the interpolated motion (with coal-free, exact
segment geometry from planner.ssv) and the measured displacement of the
capsules against the bounds the certificate relies on.
"""

import math

import numpy as np
import pytest

from planner.collision import Obstacles, self_collision_pairs
from planner.cspace import check_motions, margin_rates, node_margins
from planner.ssv import Capsule, Rectangle, Sphere
from robots import load_robot, pose_from_xyz_rpy


@pytest.fixture(scope="module", params=["six_axis_arm_tool", "ur5"])
def arm(request):
    return load_robot(request.param, base=pose_from_xyz_rpy([0, 0, 0.1], [0.0, 0.0, 0.3]))


def test_lever_bounds_hold(arm):
    rng = np.random.default_rng(0)
    q0 = rng.uniform(arm.lower, arm.upper, size=(300, arm.nq))
    dq = rng.normal(0, 0.15, size=q0.shape)
    q1 = q0 + dq
    c = arm.motion_levers(arm.axis_distances(q0), arm.axis_distances(q1), dq).sum(axis=1)
    coarse = np.abs(dq) @ arm.lever_arms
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
