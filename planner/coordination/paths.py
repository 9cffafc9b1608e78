"""Arm paths: from searched grid nodes to the joint path an arm follows."""

from __future__ import annotations

import numpy as np

from planner.coordination.cell import CellArm
from planner.cspace import check_motions, node_margins
from planner.results import ArmPath
from planner.world import Obstacles

__all__ = ["arm_path"]

Node = tuple[int, int, int]

#: Configurations closer than this [rad] are the same step (IK reproduces a
#: configuration to ~1e-9 rad).
_SAME_Q = 1e-6

#: At this many motions asked about at one exact start or goal, that end's motions to
#: all of its node's neighbours are certified in one batch (see :func:`arm_path`).
BATCH_AT = 2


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
        kept = arm.joins[id(obstacles)] = (obstacles, {}, {})
    table, asked = kept[1], kept[2]

    def joins(a: np.ndarray, b: np.ndarray, at_start: bool, node: Node) -> bool:
        """Whether the motion a -> b is certified.

        ``a`` is the exact start configuration (``at_start``), or ``b`` the exact goal
        configuration; the other one is, but for a path of one node, the configuration
        of a neighbour of ``node``, the grid node of that end.

        At the second (:data:`BATCH_AT`) motion asked about at one end, the motions
        between that end and all of its node's neighbours (those not decided yet) are
        certified in one batch: the episodes go on to ask about them, and each motion
        of a batch is decided on its own, as alone. A lazy Cspace is not asked for
        neighbours it has not evaluated (one whose nodes were all evaluated at once is).
        """
        key = (a.tobytes(), b.tobytes())
        hit = table.get(key)
        if hit is not None:
            return hit
        end = a if at_start else b
        side = (end.tobytes(), at_start)
        asked[side] = asked.get(side, 0) + 1
        pairs = {key: (a, b)}
        if asked[side] >= BATCH_AT and (not getattr(cs, "lazy", False)
                                        or getattr(cs, "at_once", False)):
            for m, _ in cs.neighbors(node):
                c = cs.config(m)
                pair = (end, c) if at_start else (c, end)
                k = (pair[0].tobytes(), pair[1].tobytes())
                if k not in table:
                    pairs.setdefault(k, pair)
        q0 = np.array([x for x, _ in pairs.values()])
        q1 = np.array([y for _, y in pairs.values()])
        # every motion shares the exact end: its margins (the same row each time, and
        # the costliest: its self pairs may be refined on the meshes) are measured once
        m_end = node_margins(arm.bodies, end[None], obstacles, opts.clearance)
        others = q1 if at_start else q0
        m_others = node_margins(arm.bodies, others, obstacles, opts.clearance)
        m_ends = np.repeat(m_end, len(others), axis=0)
        m0, m1 = (m_ends, m_others) if at_start else (m_others, m_ends)
        free = check_motions(arm.bodies, q0, q1, obstacles, opts.clearance, margin0=m0,
                             margin1=m1, max_depth=opts.max_depth)
        for k, v in zip(pairs, free, strict=True):
            table[k] = bool(v)
        return table[key]

    keep = np.ones(len(q), dtype=bool)
    if np.max(np.abs(q[1] - q[0])) < _SAME_Q and (len(q) < 3 or joins(q[0], q[2], True,
                                                                       nodes[0])):
        keep[1] = False  # the start node coincides with the start: keep step 0 only
        steps[0] = steps[1]
    if (np.max(np.abs(q[-1] - q[-2])) < _SAME_Q and keep[-2]
            and (len(q) < 3 or joins(q[-3], q[-1], False, nodes[-1]))):
        keep[-2] = False
        steps[-1] = steps[-2]
    q = q[keep]
    steps = [s for s, k in zip(steps, keep, strict=True) if k]
    _, pos = robot.chain.frame_poses(q, robot.ee_joint, robot.ee_placement)
    length = float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1)))
    q.setflags(write=False)
    return ArmPath(q, tuple(steps), length)
