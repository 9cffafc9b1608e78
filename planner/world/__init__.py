"""The world: scenarios, the grid, obstacles, arm bodies and certified motions."""

from planner.world.bodies import (
    BODY_MODELS,
    ArmBodies,
    CapsuleBodies,
    MeshBodies,
    arm_bodies,
    as_bodies,
    bodies_distances,
    pair_motion_terms,
    pair_motions_free,
    self_collision_pairs,
    self_pair_masks,
    sum_over_joints,
)
from planner.world.capsule_distances import pair_distances
from planner.world.grid import NEIGHBOR_OFFSETS, Grid
from planner.world.motion import certify_motions
from planner.world.motion_bound import MotionBounds, motion_bounds
from planner.world.obstacles import Obstacles, obstacle_json
from planner.world.scenario import (
    Obstacle,
    PlannerOptions,
    RobotSpec,
    Scenario,
    builtin_scenarios,
    load_scenario,
)
from planner.world.self_pairs import self_collision_matrix, self_collision_srdf

__all__ = [
    "BODY_MODELS",
    "NEIGHBOR_OFFSETS",
    "ArmBodies",
    "CapsuleBodies",
    "MeshBodies",
    "MotionBounds",
    "Grid",
    "Obstacle",
    "Obstacles",
    "PlannerOptions",
    "RobotSpec",
    "Scenario",
    "arm_bodies",
    "as_bodies",
    "bodies_distances",
    "pair_motion_terms",
    "pair_motions_free",
    "builtin_scenarios",
    "certify_motions",
    "load_scenario",
    "motion_bounds",
    "obstacle_json",
    "pair_distances",
    "self_collision_matrix",
    "self_collision_pairs",
    "self_collision_srdf",
    "self_pair_masks",
    "sum_over_joints",
]
