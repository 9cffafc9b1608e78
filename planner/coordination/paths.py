"""Arm paths: from searched grid nodes to the joint path an arm follows."""

from __future__ import annotations

import numpy as np

from planner.coordination.cell import CellArm
from planner.cspace import check_motions
from planner.results import ArmPath
from planner.world import Obstacles

__all__ = ["arm_path"]

Node = tuple[int, int, int]

#: Configurations closer than this [rad] are the same step (IK reproduces a
#: configuration to ~1e-9 rad).
_SAME_Q = 1e-6


def arm_path(arm: CellArm, obstacles: Obstacles, nodes: tuple[Node, ...]) -> ArmPath:
    """The joint path of one arm through grid nodes, with its start and goal connectors.

    Args:
        arm: The arm of the prepared cell.
        obstacles: The cell's obstacles.
        nodes: The searched grid nodes, start node to goal node.

    Returns:
        The path: the exact start configuration, the nodes' configurations, the
        exact goal configuration (zero-length connectors dropped when certified).
    """
    cs = arm.cspace
    robot = arm.robot
    qs = [arm.start_q]
    steps: list[Node | None] = [None]
    for n in nodes:
        qs.append(cs.config(n))
        steps.append(n)
    qs.append(arm.goal_q)
    steps.append(None)
    q = np.array(qs)
    # drop connectors of zero length (start/goal on a node: IK reproduces the
    # configuration to ~1e-9 rad). The exact start/goal configuration is kept,
    # so the motion from it to the next node replaces a certified one: it is
    # certified too, and the connector stays when it is not.
    opts = cs.options

    # the same motion gets the same certificate: episodes ask about the same connectors
    kept = arm.joins.get(id(obstacles))
    if kept is None or kept[0] is not obstacles:  # (an id reused by another set)
        kept = arm.joins[id(obstacles)] = (obstacles, {})
    table = kept[1]

    def joins(a: np.ndarray, b: np.ndarray) -> bool:
        key = (a.tobytes(), b.tobytes())
        hit = table.get(key)
        if hit is None:
            hit = table[key] = bool(check_motions(arm.bodies, a, b, obstacles, opts.clearance,
                                                  max_depth=opts.max_depth)[0])
        return hit

    keep = np.ones(len(q), dtype=bool)
    if np.max(np.abs(q[1] - q[0])) < _SAME_Q and (len(q) < 3 or joins(q[0], q[2])):
        keep[1] = False  # the start node coincides with the start: keep step 0 only
        steps[0] = steps[1]
    if (np.max(np.abs(q[-1] - q[-2])) < _SAME_Q and keep[-2]
            and (len(q) < 3 or joins(q[-3], q[-1]))):
        keep[-2] = False
        steps[-1] = steps[-2]
    q = q[keep]
    steps = [s for s, k in zip(steps, keep, strict=True) if k]
    _, pos = robot.chain.frame_poses(q, robot.ee_joint, robot.ee_placement)
    length = float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1)))
    q.setflags(write=False)
    return ArmPath(q, tuple(steps), length)
