"""The ``ssvplan`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from . import __version__
from .errors import PlannerError

__all__ = ["main"]


def _robot_table(name: str, ee_frame: str | None, ssv: bool) -> str:
    from robots import load_robot

    robot = load_robot(name, ee_frame=ee_frame)
    lines = [
        f"robot {robot.name}  ({robot.urdf_path})",
        f"end-effector frame: {robot.ee_frame}",
        "",
        f"{'joint':<16}{'lower [deg]':>12}{'upper [deg]':>12}",
    ]
    for jn, lo, hi in zip(robot.joint_names, robot.lower, robot.upper, strict=True):
        lines.append(f"{jn:<16}{np.degrees(lo):>12.1f}{np.degrees(hi):>12.1f}")
    caps = robot.capsules
    source = caps[0].source if caps else "urdf"
    title = "collision capsules" + (" (fitted to the URDF meshes)" if source == "fit" else "")
    lines += ["", title, f"{'capsule':<20}{'link':<20}{'radius [mm]':>12}{'length [mm]':>12}"]
    for c in caps:
        lines.append(f"{c.name:<20}{c.link:<20}{c.radius * 1e3:>12.1f}{c.length * 1e3:>12.1f}")
    if not ssv and source == "fit":
        lines += ["", "URDF collision objects"]
        for g in robot.geometry_model.geometryObjects:
            lines.append(f"  {g.name:<28}{type(g.geometry).__name__}")
    return "\n".join(lines)


def _cmd_robot(args: argparse.Namespace) -> int:
    print(_robot_table(args.robot, args.ee_frame, args.ssv))
    return 0


def _cmd_crossval(args: argparse.Namespace, rest: list[str]) -> int:
    from .crossval import main as crossval_main

    return crossval_main(rest)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ssvplan``."""
    parser = argparse.ArgumentParser(
        prog="ssvplan",
        description="Coordinated collision-free paths for several robot arms "
        "(swept-sphere volumes, A* and Lifelong Planning A*).",
    )
    parser.add_argument("--version", action="version", version=f"ssvplan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("robot", help="print an arm's joints, end-effector frame and capsules")
    p.add_argument("robot", metavar="NAME_OR_URDF")
    p.add_argument("--ee-frame", default=None, help="end-effector frame (default: the arm's)")
    p.add_argument("--ssv", action="store_true", help="show the capsule (SSV) model only")
    p.set_defaults(func=_cmd_robot)
    p = sub.add_parser(
        "crossval",
        help="cross-validate the hand-written SSV distances against coal",
        add_help=False,
    )
    p.set_defaults(func=_cmd_crossval, passthrough=True)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ssvplan``; return the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        if getattr(args, "passthrough", False):
            return args.func(args, rest)
        if rest:
            parser.error(f"unrecognized arguments: {' '.join(rest)}")
        return args.func(args)
    except PlannerError as exc:
        print(f"ssvplan: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - robots errors are reported the same way
        from robots import RobotError

        if isinstance(exc, RobotError):
            print(f"ssvplan: error: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    raise SystemExit(main())
