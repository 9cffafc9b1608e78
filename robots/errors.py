"""Errors of the :mod:`robots` package: one root, leaves that carry their data."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = [
    "FrameNotFound",
    "MeshError",
    "RobotError",
    "UnknownRobot",
    "UnsupportedJoint",
    "URDFError",
]


class RobotError(Exception):
    """Root of every error raised by :mod:`robots`."""


class UnknownRobot(RobotError, KeyError):
    """A robot name is neither built in, nor in example-robot-data, nor a file.

    Attributes:
        name: The name that was asked for.
        known: Every name that is accepted.
        arms: The accepted names that are arms ssvplan plans (a kinematic
            chain with a known end-effector frame), listed in the message.
    """

    def __init__(self, name: str, known: Iterable[str], arms: Iterable[str] = ()) -> None:
        """Store the name and the valid choices."""
        self.name = name
        self.known = tuple(sorted(known))
        self.arms = tuple(sorted(arms)) or self.known
        super().__init__(name)

    def __str__(self) -> str:
        """Say what is valid, and the closest names."""
        close = difflib.get_close_matches(self.name, self.known, n=3, cutoff=0.5)
        hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
        return (
            f"unknown robot {self.name!r}{hint}: not a URDF file and not a known name; "
            f"arms: {', '.join(self.arms)} (or a path to a .urdf file)"
        )


class URDFError(RobotError):
    """A URDF file is missing, unreadable or malformed.

    Attributes:
        path: The file.
    """

    def __init__(self, path: object, reason: str) -> None:
        """Store the file and the reason."""
        self.path = str(path)
        super().__init__(f"{path}: {reason}")


class FrameNotFound(RobotError, KeyError):
    """A frame name does not exist in the robot model.

    Attributes:
        frame: The requested frame.
        frames: The frames that exist.
    """

    def __init__(self, frame: str, frames: Iterable[str], robot: str = "") -> None:
        """Store the frame and the valid choices."""
        self.frame = frame
        self.frames = tuple(frames)
        self.robot = robot
        super().__init__(frame)

    def __str__(self) -> str:
        """List the frames that exist."""
        where = f" in robot {self.robot!r}" if self.robot else ""
        return f"no frame {self.frame!r}{where}; frames: {', '.join(self.frames)}"


class UnsupportedJoint(RobotError):
    """The arm has a joint type the planner cannot handle.

    Attributes:
        joint: Joint name.
        kind: Pinocchio joint model short name.
    """

    def __init__(self, joint: str, kind: str, robot: str = "") -> None:
        """Store the joint and its kind."""
        self.joint = joint
        self.kind = kind
        super().__init__(
            f"robot {robot!r}: joint {joint!r} is of type {kind}; the planner handles "
            "revolute (bounded), prismatic and fixed joints only"
        )


class MeshError(RobotError):
    """A collision mesh cannot be read (missing file or no vertices).

    Attributes:
        path: The mesh file.
        link: The link it belongs to.
    """

    def __init__(self, path: str, link: str, reason: str) -> None:
        """Store the file, the link and the reason."""
        self.path = path
        self.link = link
        super().__init__(f"collision mesh {path!r} of link {link!r}: {reason}")
