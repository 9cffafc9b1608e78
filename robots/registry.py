"""Where robot descriptions come from: built-in URDFs and example-robot-data."""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .errors import UnknownRobot

__all__ = ["RobotSource", "arm_names", "builtin_names", "known_names", "resolve"]

#: Built-in arms: name -> (URDF file in ``urdf/``, default end-effector frame).
BUILTIN = {
    "six_axis_arm": ("six_axis_arm.urdf", "ee"),
    "six_axis_arm_tool": ("six_axis_arm_tool.urdf", "ee"),
}

#: Default end-effector frames of example-robot-data arms.
ERD_EE = {
    "ur3": "tool0",
    "ur3_limited": "tool0",
    "ur5": "tool0",
    "ur5_limited": "tool0",
    "ur10": "tool0",
    "ur10_limited": "tool0",
    "panda": "panda_hand",
    "panda_collision": "panda_hand",
    "kinova": "j2s6s200_end_effector",
    "xarm7": "link7",
    "z1": "link06",
}


@dataclass(frozen=True)
class RobotSource:
    """A robot description on disk.

    Attributes:
        name: Short name (``six_axis_arm``, ``ur5``, or the URDF stem).
        urdf: Absolute path of the URDF file.
        package_dirs: Folders that ``package://`` URIs resolve against.
        ee_frame: Default end-effector frame, or None to pick the deepest frame.
        srdf: The arm's SRDF (its ``disable_collisions`` pairs are honoured),
            or None.
    """

    name: str
    urdf: Path
    package_dirs: tuple[str, ...]
    ee_frame: str | None
    srdf: Path | None = None


def _urdf_dir() -> Path:
    """Folder of the shipped URDFs (``urdf/``, installed as ``robots.urdf``)."""
    return Path(str(resources.files("robots.urdf")))


def builtin_names() -> tuple[str, ...]:
    """Names of the arms that ship with ssvplan."""
    return tuple(sorted(BUILTIN))


def _erd_names() -> tuple[str, ...]:
    try:
        from example_robot_data.robots_loader import ROBOTS
    except ImportError:  # pragma: no cover - a dependency, always there
        return ()
    return tuple(sorted(ROBOTS))


def _erd_package_dirs() -> tuple[str, ...]:
    """Folders that resolve example-robot-data's ``package://`` URIs."""
    try:
        from example_robot_data.utils import getModelPath
    except ImportError:  # pragma: no cover
        return ()
    try:
        root = Path(getModelPath(os.path.join("ur_description", "urdf", "ur5_robot.urdf")))
    except OSError:  # pragma: no cover
        return ()
    return (str(root.resolve().parent.parent), str(root.resolve()))


def arm_names() -> tuple[str, ...]:
    """The arms ssvplan plans by name: built-in ones and example-robot-data's arms.

    example-robot-data also ships hands, humanoids and quadrupeds; they load by
    name too, but only these arms have a known end-effector frame (:data:`ERD_EE`).
    """
    erd = set(_erd_names())
    return builtin_names() + tuple(sorted(n for n in ERD_EE if n in erd))


def known_names() -> tuple[str, ...]:
    """Every name :func:`resolve` accepts (built-in and example-robot-data)."""
    return builtin_names() + _erd_names()


def resolve(name_or_path: str | os.PathLike, *, relative_to: Path | None = None) -> RobotSource:
    """Find the URDF of a robot name or path.

    Args:
        name_or_path: A built-in name, an example-robot-data loader name, or a
            path to a ``.urdf`` file.
        relative_to: Folder that relative paths are read against.

    Returns:
        Where the description is.

    Raises:
        UnknownRobot: Neither a known name nor an existing file.
    """
    text = os.fspath(name_or_path)
    if text in BUILTIN:
        fname, ee = BUILTIN[text]
        path = _urdf_dir() / fname
        return RobotSource(text, path, (str(path.parent),), ee)
    erd = _erd_names()
    if text in erd:
        from example_robot_data.robots_loader import ROBOTS
        from example_robot_data.utils import getModelPath

        loader = ROBOTS[text]
        sub = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
        root = getModelPath(sub)
        urdf = Path(root, sub).resolve()
        srdf = None
        if getattr(loader, "srdf_filename", ""):
            cand = Path(root, loader.path, loader.srdf_subpath, loader.srdf_filename).resolve()
            srdf = cand if cand.is_file() else None
        return RobotSource(text, urdf, (str(Path(root).resolve().parent.parent),
                                        str(Path(root).resolve())), ERD_EE.get(text), srdf)
    path = Path(text)
    if relative_to is not None and not path.is_absolute():
        path = relative_to / path
    if path.suffix.lower() == ".urdf" or path.exists() or os.sep in text or "/" in text:
        path = path.resolve()
        dirs = [str(path.parent)] + list(_erd_package_dirs())
        # a URDF of a built-in or example-robot-data arm keeps its usual ee frame
        ee = next((e for n, (f, e) in BUILTIN.items() if _urdf_dir() / f == path), None)
        return RobotSource(path.stem, path, tuple(dirs), ee)
    raise UnknownRobot(text, builtin_names() + erd, arm_names())
