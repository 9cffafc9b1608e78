"""Scenario files: a workcell (arms, bases, obstacles), a grid and a task per arm.

A scenario is a TOML file (see ``planner/scenarios/example1.toml``)::

    name = "example1"
    description = "..."
    [grid]
    resolution = 0.02            # [m]
    lower = [-1.0, -1.0, -0.2]   # world corner [m]
    upper = [2.0, 1.0, 1.6]
    [planner]
    clearance = 0.005            # [m]
    max_episodes = 100
    [[robot]]
    name = "R1"
    arm = "six_axis_arm"         # built-in or example-robot-data name, or URDF path
    ee_frame = "ee"              # optional
    base_xyz = [0.0, 0.0, 0.0]   # [m]
    base_rpy = [0.0, 0.0, 0.0]   # [rad]
    start = [0.1, 0.2, 0.3]      # end-effector position in the world [m] ...
    goal = [0.4, 0.5, 0.6]
    # ... or start_q_deg = [...] / goal_q_deg = [...]
    [[obstacle]]
    name = "ball1"
    shape = "sphere"             # sphere | capsule | rectangle
    center = [0.5, 0.0, 0.8]
    radius = 0.025

Every field is validated; a bad one raises :class:`planner.errors.ScenarioError`
naming the file and the field, and saying what is valid.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import GeometryError, ScenarioError
from planner.ssv import Capsule, Rectangle, Sphere
from planner.world.bodies import BODY_MODELS
from planner.world.grid import Grid

__all__ = [
    "AUTO_PAPER_EPISODES",
    "COORDINATION_METHODS",
    "CSPACE_MODES",
    "Obstacle",
    "PlannerOptions",
    "RobotSpec",
    "Scenario",
    "builtin_scenarios",
    "load_scenario",
]

Shape = Sphere | Capsule | Rectangle


@dataclass(frozen=True)
class Obstacle:
    """A named static obstacle.

    Attributes:
        name: Unique name.
        shape: Its SSV shape (metres, world frame).
    """

    name: str
    shape: Shape


@dataclass(frozen=True)
class RobotSpec:
    """One arm of the cell and its task.

    Attributes:
        name: Unique name (``R1``...).
        arm: Built-in or example-robot-data name, or a URDF path.
        base_xyz: Base position in the world [m].
        base_rpy: Base roll-pitch-yaw [rad].
        ee_frame: End-effector frame, or None for the arm's default.
        start: Start end-effector position in the world [m], or None.
        goal: Goal end-effector position in the world [m], or None.
        start_q: Start configuration [rad], or None.
        goal_q: Goal configuration [rad], or None.
        orientation_rpy: Fixed end-effector orientation (world) [rad], or
            None for the start configuration's orientation.
        orientation: ``"fixed"`` or ``"free"`` (position only).
        seed_q: Seed of the start IK [rad], or None (the arm's neutral pose).
        collision: ``"capsules"`` (SSV capsules, default) or ``"urdf"`` (the
            URDF's own collision geometry through coal; slower).
        max_joint_acc_deg_s2: Acceleration limit per joint [deg/s^2] for the
            trajectory, or None for the default (see
            :mod:`planner.trajectory.limits`).
    """

    name: str
    arm: str
    base_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    base_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ee_frame: str | None = None
    start: tuple[float, float, float] | None = None
    goal: tuple[float, float, float] | None = None
    start_q: tuple[float, ...] | None = None
    goal_q: tuple[float, ...] | None = None
    orientation_rpy: tuple[float, float, float] | None = None
    orientation: str = "fixed"
    seed_q: tuple[float, ...] | None = None
    collision: str = "capsules"
    max_joint_acc_deg_s2: tuple[float, ...] | None = None


@dataclass(frozen=True)
class PlannerOptions:
    """The ``[planner]`` table.

    Attributes:
        clearance: Smallest allowed distance between any two bodies [m].
        max_episodes: Replanning episodes before giving up.
        singularity_threshold: Absolute singularity cut-off on |det J| [m^3]
            (0: off; see planner.cspace.build).
        singularity_ratio: Scale-free singularity cut-off: |det J| relative
            to the arm's reference value [-] (see planner.cspace.build).
        max_joint_step_deg: Largest joint change along one grid edge [deg].
        max_depth: Bisection depth of the certified motion check.
        coordination: How the arms are coordinated (:data:`COORDINATION_METHODS`):
            ``"paper"`` (phase 2 of the paper: remove and replan, lockstep),
            ``"schedule"`` (the phase-1 paths timed in coordination space, arms
            waiting; replanned where the paths block each other),
            ``"prioritised"`` (the arms planned one after another in
            space-time, see :mod:`planner.coordination.prioritised`) or
            ``"auto"`` (the paper's method with at most
            :data:`AUTO_PAPER_EPISODES` episodes, then ``"schedule"``, then
            ``"prioritised"``).
        cspace: ``"full"`` or ``"lazy"`` (:data:`CSPACE_MODES`).
    """

    clearance: float = 0.005
    max_episodes: int = 100
    singularity_threshold: float = 0.0
    singularity_ratio: float = 0.05
    max_joint_step_deg: float = 30.0
    max_depth: int = 10
    coordination: str = "auto"
    cspace: str = "full"


@dataclass(frozen=True)
class Scenario:
    """A workcell and its tasks.

    Attributes:
        name: Scenario name.
        description: Free text.
        grid: The grid shared by every arm.
        planner: Planner options.
        robots: The arms and their tasks.
        obstacles: The static obstacles.
        source: The file it came from (``"<scenario>"`` when built in code).
        base_dir: Folder that relative URDF paths are read against.
    """

    name: str
    grid: Grid
    robots: tuple[RobotSpec, ...]
    obstacles: tuple[Obstacle, ...] = ()
    planner: PlannerOptions = field(default_factory=PlannerOptions)
    description: str = ""
    source: str = "<scenario>"
    base_dir: Path = field(default_factory=Path.cwd)

    def __post_init__(self) -> None:
        """Check names are unique and there is at least one robot."""
        if not self.robots:
            raise ScenarioError(self.source, "robot", "a scenario needs at least one [[robot]]")
        for kind, items in (("robot", self.robots), ("obstacle", self.obstacles)):
            seen: set[str] = set()
            for i, it in enumerate(items):
                if it.name in seen:
                    raise ScenarioError(self.source, f"{kind}[{i}].name",
                                        f"duplicate name {it.name!r}")
                seen.add(it.name)


    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<scenario>",
                  base_dir: Path | None = None) -> Scenario:
        """Build and validate a scenario from parsed TOML."""
        return _parse(data, source, base_dir or Path.cwd())

    @classmethod
    def from_file(cls, path: str | Path) -> Scenario:
        """Read and validate a scenario file."""
        path = Path(path)
        src = str(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError as exc:
            raise ScenarioError(src, "<file>", "no such file") from exc
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(src, "<file>", f"cannot be read: {exc}") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(src, "<file>", f"not valid TOML: {exc}") from exc
        return _parse(data, src, path.resolve().parent)


def builtin_scenarios() -> dict[str, Path]:
    """The scenarios that ship with ssvplan: name -> file."""
    root = Path(str(resources.files("planner.scenarios")))
    return {p.stem: p for p in sorted(root.glob("*.toml"))}


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name, or a scenario file by path."""
    text = str(name_or_path)
    shipped = builtin_scenarios()
    if text in shipped and not Path(text).exists():
        return Scenario.from_file(shipped[text])
    path = Path(text)
    if not path.exists():
        raise ScenarioError(
            text, "<file>",
            f"no such file, and not a shipped scenario ({', '.join(shipped) or 'none'})",
        )
    return Scenario.from_file(path)


# -- parsing ---------------------------------------------------------------------------
_TOP = {"name", "description", "grid", "planner", "robot", "obstacle"}
_GRID = {"resolution", "lower", "upper"}
_PLANNER = {"clearance", "max_episodes", "singularity_threshold", "singularity_ratio",
            "max_joint_step_deg", "max_depth", "coordination", "cspace"}

#: Values of ``[planner] cspace`` (and ``ssvplan run --cspace``): ``"full"`` builds every
#: arm's whole Cspace up front (the paper's Table II counts); ``"lazy"`` certifies edges only
#: where the searches need them, and evaluates nodes only there too for arms with a
#: closed-form IK and a fixed orientation on large grids (small grids: every node at once;
#: the other arms take every node from the full build's flood fill). See
#: :mod:`planner.cspace.lazy`.
CSPACE_MODES = ("full", "lazy")

#: Values of ``[planner] coordination`` (and ``ssvplan run --coordination``).
COORDINATION_METHODS = ("paper", "schedule", "prioritised", "auto")

#: Episodes the ``"auto"`` method gives the paper's phase 2 before it schedules instead:
#: a cell the paper's method solves needs few (Examples 1 and 2: 5 and 10), one it
#: cannot solve would otherwise spend ``max_episodes`` replanning before failing.
AUTO_PAPER_EPISODES = 20
_ROBOT = {"name", "arm", "ee_frame", "base_xyz", "base_rpy", "start", "goal", "start_q_deg",
          "goal_q_deg", "orientation_rpy", "orientation", "seed_q_deg",
          "collision", "max_joint_acc_deg_s2"}
_SHAPES = {
    "sphere": {"name", "shape", "center", "radius"},
    "capsule": {"name", "shape", "a", "b", "radius"},
    "rectangle": {"name", "shape", "center", "rpy", "half_extents", "radius"},
}
#: Lengths above this [m] are taken as a unit mistake (millimetres).
_MAX_LENGTH = 20.0


class _Ctx:
    def __init__(self, source: str) -> None:
        self.source = source

    def err(self, fld: str, msg: str) -> ScenarioError:
        return ScenarioError(self.source, fld, msg)

    def table(self, data: Any, fld: str, allowed: set[str]) -> dict[str, Any]:
        if not isinstance(data, dict):
            raise self.err(fld, f"must be a table, got {type(data).__name__}")
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise self.err(
                f"{fld}.{unknown[0]}" if fld else unknown[0],
                f"unknown field; valid fields: {', '.join(sorted(allowed))}",
            )
        return data

    def number(self, v: Any, fld: str, *, positive: bool = False, nonneg: bool = False,
               length: bool = False) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.err(fld, f"must be a number, got {v!r} ({type(v).__name__})")
        x = float(v)
        if not math.isfinite(x):
            raise self.err(fld, f"must be finite, got {v!r}")
        if positive and x <= 0:
            raise self.err(fld, f"must be > 0, got {v!r}")
        if nonneg and x < 0:
            raise self.err(fld, f"must be >= 0, got {v!r}")
        if length and abs(x) > _MAX_LENGTH:
            raise self.err(fld, f"{v!r} m is implausibly large: lengths are in metres, not mm")
        return x

    def vector(self, v: Any, fld: str, n: int | None = 3, *, length: bool = False,
               angle: bool = False) -> tuple[float, ...]:
        if not isinstance(v, list):
            raise self.err(fld, f"must be a list of {n or 'some'} numbers, got {v!r}")
        if n is not None and len(v) != n:
            raise self.err(fld, f"must have {n} values, got {len(v)}")
        out = tuple(self.number(x, f"{fld}[{i}]", length=length) for i, x in enumerate(v))
        if angle and any(abs(x) > 2 * math.pi + 1e-9 for x in out):
            raise self.err(fld, f"{list(v)} looks like degrees: angles here are in radians")
        return out


def _parse(data: dict[str, Any], source: str, base_dir: Path) -> Scenario:
    c = _Ctx(source)
    c.table(data, "", _TOP)
    name = data.get("name", Path(source).stem if source != "<scenario>" else "scenario")
    if not isinstance(name, str) or not name:
        raise c.err("name", "must be a non-empty string")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise c.err("description", "must be a string")
    if "grid" not in data:
        raise c.err("grid", "missing table [grid] (resolution, lower, upper)")
    g = c.table(data["grid"], "grid", _GRID)
    for k in sorted(_GRID):
        if k not in g:
            raise c.err(f"grid.{k}", "missing")
    res = c.number(g["resolution"], "grid.resolution", positive=True, length=True)
    if res > 1.0:
        raise c.err("grid.resolution", f"{res} m is coarser than 1 m: lengths are in metres")
    lo = c.vector(g["lower"], "grid.lower", length=True)
    hi = c.vector(g["upper"], "grid.upper", length=True)
    if any(h <= a for a, h in zip(lo, hi, strict=True)):
        raise c.err("grid.upper", f"{list(hi)} must exceed grid.lower {list(lo)} on every axis")
    grid = Grid(lo, hi, res)
    if grid.size > 2_000_000:
        raise c.err("grid.resolution", f"{grid.size} nodes is too many (limit 2,000,000)")
    p = c.table(data.get("planner", {}), "planner", _PLANNER)
    popts = PlannerOptions(
        clearance=_clearance(c, p.get("clearance", 0.005)),
        max_episodes=_int(c, p.get("max_episodes", 100), "planner.max_episodes", 1),
        singularity_threshold=c.number(p.get("singularity_threshold", 0.0),
                                       "planner.singularity_threshold", nonneg=True),
        singularity_ratio=_ratio(c, p.get("singularity_ratio", 0.05)),
        max_joint_step_deg=c.number(p.get("max_joint_step_deg", 30.0),
                                    "planner.max_joint_step_deg", positive=True),
        max_depth=_int(c, p.get("max_depth", 10), "planner.max_depth", 1, 20),
        coordination=_choice(c, p.get("coordination", "auto"), "planner.coordination",
                             COORDINATION_METHODS),
        cspace=_choice(c, p.get("cspace", "full"), "planner.cspace", CSPACE_MODES),
    )
    robots_raw = data.get("robot")
    if not isinstance(robots_raw, list) or not robots_raw:
        raise c.err("robot", "needs at least one [[robot]] table")
    specs = tuple(_robot(c, r, f"robot[{i}]") for i, r in enumerate(robots_raw))
    obs_raw = data.get("obstacle", [])
    if not isinstance(obs_raw, list):
        raise c.err("obstacle", "must be an array of [[obstacle]] tables")
    obstacles = tuple(_obstacle(c, o, f"obstacle[{i}]") for i, o in enumerate(obs_raw))
    return Scenario(name=name, description=desc, grid=grid, planner=popts, robots=specs,
                    obstacles=obstacles, source=source, base_dir=base_dir)


def _clearance(c: _Ctx, v: Any) -> float:
    x = c.number(v, "planner.clearance", nonneg=True, length=True)
    if x > 0.5:
        raise c.err("planner.clearance", f"{v!r} m is implausibly large: lengths are in metres, "
                    "not mm (a clearance of 5 mm is 0.005)")
    return x


def _choice(c: _Ctx, v: Any, fld: str, valid: tuple[str, ...]) -> str:
    if v not in valid:
        raise c.err(fld, f"must be one of {', '.join(map(repr, valid))}, got {v!r}")
    return str(v)


def _ratio(c: _Ctx, v: Any) -> float:
    x = c.number(v, "planner.singularity_ratio", nonneg=True)
    if x >= 1.0:
        raise c.err("planner.singularity_ratio", f"{v!r} must be below 1: it is |det J| relative "
                    "to the arm's median over its joint space (0.05 removes the 5 % nearest to "
                    "a singularity's value scale; 0 keeps all but exact singularities)")
    return x


def _int(c: _Ctx, v: Any, fld: str, minimum: int, maximum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise c.err(fld, f"must be an integer, got {v!r}")
    if v < minimum or (maximum is not None and v > maximum):
        valid = f"{minimum}..{maximum}" if maximum is not None else f">= {minimum}"
        raise c.err(fld, f"must be {valid}, got {v}")
    return int(v)


def _robot(c: _Ctx, r: Any, fld: str) -> RobotSpec:
    r = c.table(r, fld, _ROBOT)
    for k in ("name", "arm"):
        if k not in r:
            raise c.err(f"{fld}.{k}", "missing")
        if not isinstance(r[k], str) or not r[k]:
            raise c.err(f"{fld}.{k}", "must be a non-empty string")
    ee = r.get("ee_frame")
    if ee is not None and (not isinstance(ee, str) or not ee):
        raise c.err(f"{fld}.ee_frame", "must be a non-empty frame name")
    collision = r.get("collision", "capsules")
    if collision not in BODY_MODELS:
        raise c.err(f"{fld}.collision",
                    f"must be one of {', '.join(map(repr, BODY_MODELS))}, got {collision!r}")
    orient = r.get("orientation", "fixed")
    if orient not in ("fixed", "free"):
        raise c.err(f"{fld}.orientation", f"must be 'fixed' or 'free', got {orient!r}")

    def qdeg(key: str) -> tuple[float, ...] | None:
        if key not in r:
            return None
        return tuple(math.radians(v) for v in c.vector(r[key], f"{fld}.{key}", None))

    for end in ("start", "goal"):
        has_p, has_q = end in r, f"{end}_q_deg" in r
        if has_p == has_q:
            raise c.err(f"{fld}.{end}", f"give exactly one of {end} [m] or {end}_q_deg [deg]")
    return RobotSpec(
        name=r["name"],
        arm=r["arm"],
        base_xyz=c.vector(r.get("base_xyz", [0.0, 0.0, 0.0]), f"{fld}.base_xyz", length=True),
        base_rpy=c.vector(r.get("base_rpy", [0.0, 0.0, 0.0]), f"{fld}.base_rpy", angle=True),
        ee_frame=ee,
        start=c.vector(r["start"], f"{fld}.start", length=True) if "start" in r else None,
        goal=c.vector(r["goal"], f"{fld}.goal", length=True) if "goal" in r else None,
        start_q=qdeg("start_q_deg"),
        goal_q=qdeg("goal_q_deg"),
        orientation_rpy=(c.vector(r["orientation_rpy"], f"{fld}.orientation_rpy", angle=True)
                         if "orientation_rpy" in r else None),
        orientation=orient,
        seed_q=qdeg("seed_q_deg"),
        collision=collision,
        max_joint_acc_deg_s2=_accelerations(c, r, f"{fld}.max_joint_acc_deg_s2"),
    )


def _accelerations(c: _Ctx, r: dict, fld: str) -> tuple[float, ...] | None:
    """The ``max_joint_acc_deg_s2`` field: positive finite values [deg/s^2].

    Their count is checked against the arm's joints when the trajectory is timed.
    """
    if "max_joint_acc_deg_s2" not in r:
        return None
    acc = c.vector(r["max_joint_acc_deg_s2"], fld, None)
    if not acc or any(not (math.isfinite(v) and v > 0) for v in acc):
        raise c.err(fld, f"must be a non-empty list of positive values [deg/s^2], got {acc}")
    return tuple(float(v) for v in acc)


def _obstacle(c: _Ctx, o: Any, fld: str) -> Obstacle:
    if not isinstance(o, dict):
        raise c.err(fld, "must be a table")
    kind = o.get("shape")
    if kind not in _SHAPES:
        raise c.err(f"{fld}.shape", f"must be one of {', '.join(sorted(_SHAPES))}, got {kind!r}")
    o = c.table(o, fld, _SHAPES[kind])
    for k in sorted(_SHAPES[kind]):
        if k not in o:
            needs = ", ".join(sorted(_SHAPES[kind]))
            raise c.err(f"{fld}.{k}", f"missing (a {kind} needs {needs})")
    name = o["name"]
    if not isinstance(name, str) or not name:
        raise c.err(f"{fld}.name", "must be a non-empty string")
    radius = c.number(o["radius"], f"{fld}.radius", nonneg=True, length=True)
    try:
        if kind == "sphere":
            shape: Shape = Sphere(c.vector(o["center"], f"{fld}.center", length=True), radius)
        elif kind == "capsule":
            shape = Capsule(c.vector(o["a"], f"{fld}.a", length=True),
                            c.vector(o["b"], f"{fld}.b", length=True), radius)
        else:
            from robots import pose_from_xyz_rpy

            rot = pose_from_xyz_rpy((0, 0, 0), c.vector(o["rpy"], f"{fld}.rpy", angle=True))
            hx, hy = c.vector(o["half_extents"], f"{fld}.half_extents", 2, length=True)
            if hx < 0 or hy < 0:
                raise c.err(f"{fld}.half_extents", "must be >= 0")
            shape = Rectangle(c.vector(o["center"], f"{fld}.center", length=True),
                              np.asarray(rot[:3, :3]), (hx, hy), radius)
    except GeometryError as exc:
        raise c.err(fld, str(exc)) from exc
    return Obstacle(name, shape)
