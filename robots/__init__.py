"""Robot arms: URDF loading, kinematics, IK and SSV (capsule) link models."""

from .capsules import LinkCapsule
from .chain import BatchIK, Chain
from .errors import (
    FrameNotFound,
    MeshError,
    RobotError,
    UnknownRobot,
    UnsupportedJoint,
    URDFError,
)
from .registry import builtin_names, known_names
from .robot import IKResult, Robot, load_robot, pose_from_xyz_rpy, singularity_measure

__all__ = [
    "BatchIK",
    "Chain",
    "FrameNotFound",
    "IKResult",
    "LinkCapsule",
    "MeshError",
    "Robot",
    "RobotError",
    "URDFError",
    "UnknownRobot",
    "UnsupportedJoint",
    "builtin_names",
    "known_names",
    "load_robot",
    "pose_from_xyz_rpy",
    "singularity_measure",
]
