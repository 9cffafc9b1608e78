"""The goal check before any Cspace: closed-form branches as the candidate solutions."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

from planner.coordination import prepare_cell
from planner.errors import ScenarioError
from planner.ssv import Sphere
from planner.world.scenario import Obstacle, load_scenario
from robots.analytic_ik import analytic_solver


def test_a_goal_whose_every_branch_collides_is_refused_naming_the_count() -> None:
    """A ball around R1's goal position: every solution's flange is inside it. The count in
    the message is the number of closed-form branches inside the limits (an independent
    solve of the same pose), plus at most the start-seeded DLS solution if it is not one."""
    scn = load_scenario("example1")
    goal = np.asarray(scn.robots[0].goal, dtype=float)
    ball = Obstacle("around_goal", Sphere(goal, 0.06))
    bad = replace(scn, obstacles=(*scn.obstacles, ball))
    with pytest.raises(ScenarioError, match=r"robot\[0\]\.goal") as err:
        prepare_cell(bad)
    found = re.search(r"every one of the (\d+) IK solutions found is in collision",
                      str(err.value))
    assert found, str(err.value)
    n = int(found.group(1))
    # the same pose solved independently: the start posture's orientation, held fixed
    arm = prepare_cell(scn).arms[0]
    robot = arm.robot
    rot, _ = robot.chain.frame_poses(np.asarray(arm.start_q)[None], robot.ee_joint,
                                     robot.ee_placement)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot[0], goal
    br = analytic_solver(robot).branches(pose)
    valid = int(br.valid[0].sum())
    assert valid >= 2 and n in (valid, valid + 1)
    # the goal the plan uses is one of those branches, up to whole turns of a joint
    q = br.q[0][br.valid[0]]
    turns = np.remainder(q - arm.goal_q + np.pi, 2 * np.pi) - np.pi
    assert np.min(np.abs(turns).max(axis=1)) < 1e-6
