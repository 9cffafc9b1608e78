"""Scenario files: every bad input is a clear error naming the file and the field.

Each bad case is ``tests/scenarios/small.toml`` with one change, written to
its own file. It must raise :class:`planner.errors.ScenarioError` (while
loading, while preparing the cell for what needs the arms, or in phase 1 for
an arm that cannot reach its goal even alone) whose message names the file
and the field, and ``ssvplan run`` on it must exit with 2 and write nothing.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from planner.cli import main
from planner.coordination import plan, prepare_cell
from planner.errors import ScenarioError
from planner.ssv import Sphere
from planner.world.grid import Grid
from planner.world.scenario import (
    Obstacle,
    PlannerOptions,
    RobotSpec,
    Scenario,
    builtin_scenarios,
    load_scenario,
)

SCENARIOS = Path(__file__).parent / "scenarios"
BASE = SCENARIOS / "small.toml"


# -- a minimal TOML writer (the subset the scenarios use) -------------------------------
def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(v)


def dump_toml(doc: dict) -> str:
    lines = [f"{k} = {_value(v)}" for k, v in doc.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v
                                                 and isinstance(v[0], dict))]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{kk} = {_value(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines.append(f"[[{k}]]")
                lines += [f"{kk} = {_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def base_doc() -> dict:
    return tomllib.loads(BASE.read_text())


def test_writer_round_trips_the_base() -> None:
    assert tomllib.loads(dump_toml(base_doc())) == base_doc()


# -- the bad cases -----------------------------------------------------------------------
Mutation = Callable[[dict], None]


def _set(path: str, value) -> Mutation:
    """Set ``a.b[1].c`` to value (creating the key)."""

    def apply(doc: dict) -> None:
        node, key = _walk(doc, path)
        node[key] = value

    return apply


def _del(path: str) -> Mutation:
    def apply(doc: dict) -> None:
        node, key = _walk(doc, path)
        del node[key]

    return apply


def _walk(doc: dict, path: str):
    parts = []
    for p in path.split("."):
        if "[" in p:
            name, idx = p[:-1].split("[")
            parts += [name, int(idx)]
        else:
            parts.append(p)
    node = doc
    for p in parts[:-1]:
        node = node[p]
    return node, parts[-1]


def _both(*muts: Mutation) -> Mutation:
    def apply(doc: dict) -> None:
        for m in muts:
            m(doc)

    return apply


def _add_plate(**fields) -> Mutation:
    """Append a rectangle obstacle (valid unless ``fields`` say otherwise)."""

    def apply(doc: dict) -> None:
        plate = {"name": "plate", "shape": "rectangle", "center": [0.75, 0.0, 1.15],
                 "rpy": [0.0, 0.0, 0.3], "half_extents": [0.02, 0.02], "radius": 0.005}
        plate.update(fields)
        doc["obstacle"].append(plate)

    return apply


BIG_X = _set("grid.upper", [2.0, 0.3, 1.2])  # room for a point the arm cannot reach
SEED = [0.0, 97.0, -109.0, 180.0, -102.0, 0.0]

#: (id, change, field named in the error)
CASES: list[tuple[str, Mutation, str]] = [
    # unknown fields
    ("unknown_top", _set("colour", "red"), "colour"),
    ("unknown_grid", _set("grid.spacing", 0.1), "grid.spacing"),
    ("unknown_planner", _set("planner.speed", 1.0), "planner.speed"),
    ("unknown_robot", _set("robot[1].speed", 1.0), "robot[1].speed"),
    ("unknown_obstacle", _set("obstacle[0].colour", "red"), "obstacle[0].colour"),
    ("capsule_field_on_sphere", _set("obstacle[0].a", [0.0, 0.0, 0.0]), "obstacle[0].a"),
    # wrong types
    ("string_resolution", _set("grid.resolution", "0.1"), "grid.resolution"),
    ("string_in_vector", _set("robot[0].base_xyz", ["0", 0.0, 0.0]), "robot[0].base_xyz[0]"),
    ("bool_radius", _set("obstacle[0].radius", True), "obstacle[0].radius"),
    ("float_episodes", _set("planner.max_episodes", 2.5), "planner.max_episodes"),
    ("short_vector", _set("grid.lower", [0.4, -0.3]), "grid.lower"),
    ("scalar_for_vector", _set("robot[1].goal", 0.8), "robot[1].goal"),
    ("number_name", _set("robot[0].name", 1), "robot[0].name"),
    ("bad_orientation", _set("robot[0].orientation", "sideways"), "robot[0].orientation"),
    ("bad_collision_model", _set("robot[0].collision", "meshes"), "robot[0].collision"),
    ("grid_not_table", _set("grid", 0.1), "grid"),
    ("robot_not_table", _set("robot", [1]), "robot[0]"),
    ("obstacles_not_array", _set("obstacle", 1), "obstacle"),
    ("number_description", _set("description", 3), "description"),
    ("number_ee_frame", _set("robot[0].ee_frame", 3), "robot[0].ee_frame"),
    ("empty_name", _set("name", ""), "name"),
    ("empty_robot_name", _set("robot[0].name", ""), "robot[0].name"),
    ("nan_center", _set("obstacle[0].center", [math.nan, 0.0, 0.8]), "obstacle[0].center[0]"),
    ("inf_resolution", _set("grid.resolution", math.inf), "grid.resolution"),
    ("rectangle_three_half_extents", _add_plate(half_extents=[0.02, 0.02, 0.01]),
     "obstacle[1].half_extents"),
    # wrong units
    ("resolution_mm", _set("grid.resolution", 20), "grid.resolution"),
    ("resolution_cm", _set("grid.resolution", 5.0), "grid.resolution"),
    ("base_xyz_mm", _set("robot[1].base_xyz", [1500.0, 0.0, 0.0]), "robot[1].base_xyz[0]"),
    ("base_rpy_deg", _set("robot[1].base_rpy", [180.0, 0.0, 180.0]), "robot[1].base_rpy"),
    ("orientation_rpy_deg", _set("robot[0].orientation_rpy", [0.0, 90.0, 0.0]),
     "robot[0].orientation_rpy"),
    ("radius_mm", _set("obstacle[0].radius", 30.0), "obstacle[0].radius"),
    ("rectangle_rpy_deg", _add_plate(rpy=[0.0, 0.0, 45.0]), "obstacle[1].rpy"),
    ("start_mm", _set("robot[0].start", [700.0, 200.0, 1000.0]), "robot[0].start[0]"),
    # bad values
    ("negative_radius", _set("obstacle[0].radius", -0.01), "obstacle[0].radius"),
    ("negative_half_extent", _add_plate(half_extents=[-0.02, 0.02]), "obstacle[1].half_extents"),
    ("negative_clearance", _set("planner.clearance", -0.001), "planner.clearance"),
    ("zero_episodes", _set("planner.max_episodes", 0), "planner.max_episodes"),
    ("upper_below_lower", _set("grid.upper", [0.3, 0.3, 1.2]), "grid.upper"),
    ("too_many_nodes", _set("grid.resolution", 0.001), "grid.resolution"),
    # unknown names
    ("unknown_arm", _set("robot[1].arm", "six_axis_armm"), "robot[1].arm"),
    ("unknown_ee_frame", _set("robot[0].ee_frame", "no_such_frame"), "robot[0].ee_frame"),
    ("unknown_shape", _set("obstacle[0].shape", "cube"), "obstacle[0].shape"),
    ("missing_urdf", _set("robot[0].arm", "arms/none.urdf"), "robot[0].arm"),
    # missing fields
    ("missing_grid", _del("grid"), "grid"),
    ("missing_lower", _del("grid.lower"), "grid.lower"),
    ("missing_robot_name", _del("robot[0].name"), "robot[0].name"),
    ("missing_arm", _del("robot[1].arm"), "robot[1].arm"),
    ("missing_goal", _del("robot[0].goal"), "robot[0].goal"),
    ("missing_radius", _del("obstacle[0].radius"), "obstacle[0].radius"),
    ("missing_shape", _del("obstacle[0].shape"), "obstacle[0].shape"),
    ("missing_robots", _del("robot"), "robot"),
    ("start_and_start_q", _set("robot[0].start_q_deg", SEED), "robot[0].start"),
    # joint values
    ("start_q_wrong_length", _both(_del("robot[0].start"),
                                   _set("robot[0].start_q_deg", [0.0, 90.0, -100.0])),
     "robot[0].start_q_deg"),
    ("start_q_beyond_limits", _both(_del("robot[0].start"),
                                    _set("robot[0].start_q_deg",
                                         [0.0, 97.0, -109.0, 180.0, -102.0, 400.0])),
     "robot[0].start_q_deg"),
    ("seed_q_wrong_length", _set("robot[0].seed_q_deg", [0.0, 1.0]), "robot[0].seed_q_deg"),
    # tasks the arms cannot do
    ("start_unreachable", _both(BIG_X, _set("robot[0].start", [1.9, 0.0, 1.0])),
     "robot[0].start"),
    ("goal_unreachable", _both(BIG_X, _set("robot[0].goal", [1.9, 0.0, 1.0])),
     "robot[0].goal"),
    ("start_outside_grid", _set("robot[0].start", [0.7, 0.2, 1.5]), "robot[0].start"),
    ("goal_outside_grid", _set("robot[1].goal", [0.8, 0.2, 1.5]), "robot[1].goal"),
    # FK of these joint angles: (1.105, 0, 0.5) and (0.299, 0.517, 1.2), outside the grid
    ("goal_q_outside_grid", _both(_del("robot[0].goal"), _set("robot[0].goal_q_deg", [0.0] * 6)),
     "robot[0].goal"),
    ("start_q_outside_grid", _both(_del("robot[0].start"),
                                   _set("robot[0].start_q_deg", [60.0] + SEED[1:])),
     "robot[0].start"),
    ("start_in_obstacle", _set("obstacle[0].center", [0.7, 0.2, 1.0]), "robot[0].start"),
    # a wall in the plane y = 0 across the whole grid: R1 cannot reach its goal even alone
    ("goal_behind_a_wall", _add_plate(name="wall", center=[0.75, 0.0, 1.0],
                                      rpy=[math.pi / 2, 0.0, 0.0], half_extents=[0.45, 0.3]),
     "robot[0].goal"),
    ("goal_in_obstacle", _set("obstacle[0].center", [0.8, 0.2, 1.0]), "robot[1].goal"),
    ("obstacle_on_base", _set("obstacle[0].center", [1.5, 0.0, -0.2]), "obstacle[0]"),
    ("arms_overlap_at_start", _set("robot[1].start", [0.7, 0.2, 1.0]), "robot[1].start"),
    ("arms_overlap_at_goal", _set("robot[1].goal", [0.7, -0.2, 1.0]), "robot[1].goal"),
    ("same_base", _set("robot[1].base_xyz", [0.0, 0.0, 0.0]), "robot[1].start"),
    # duplicate names
    ("duplicate_robot", _set("robot[1].name", "R1"), "robot[1].name"),
    ("duplicate_obstacle",
     lambda d: d["obstacle"].append(dict(d["obstacle"][0], center=[0.75, 0.0, 0.7])),
     "obstacle[1].name"),
]


def _write_case(tmp_path: Path, case_id: str, change: Mutation) -> Path:
    doc = copy.deepcopy(base_doc())
    change(doc)
    path = tmp_path / f"case-{case_id}.toml"
    path.write_text(dump_toml(doc))
    return path


def _load_and_prepare(path: Path) -> None:
    """Load, prepare the cell and plan phase 1: where every input error must surface."""
    scn = load_scenario(path)
    plan(scn, "lpa", cell=prepare_cell(scn))


@pytest.fixture(autouse=True)
def _private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Keep ``ssvplan run`` from writing Cspaces to the user's cache."""
    monkeypatch.setenv("SSVPLAN_CACHE", str(tmp_path / "cache"))


def _check_cli(path: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> str:
    out = tmp_path / "out"
    rc = main(["run", str(path), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert not out.exists() or not any(out.iterdir())
    assert path.name in err
    return err


@pytest.mark.parametrize(("case_id", "change", "fld"), CASES, ids=[c[0] for c in CASES])
def test_bad_scenario(case_id: str, change: Mutation, fld: str, tmp_path: Path,
                      capsys: pytest.CaptureFixture) -> None:
    path = _write_case(tmp_path, case_id, change)
    with pytest.raises(ScenarioError) as info:
        _load_and_prepare(path)
    err = info.value
    msg = str(err)
    assert path.name in msg
    assert err.field == fld, msg
    assert fld in msg
    assert len(msg) > len(f"{path}: {fld}: ") + 5, "the message should say what is wrong"
    assert fld in _check_cli(path, tmp_path, capsys)


def test_clearance_in_mm_is_a_unit_error(tmp_path: Path) -> None:
    path = _write_case(tmp_path, "clearance_mm", _set("planner.clearance", 5.0))
    with pytest.raises(ScenarioError) as info:
        _load_and_prepare(path)
    assert info.value.field == "planner.clearance", str(info.value)


def test_unknown_field_lists_the_valid_ones(tmp_path: Path) -> None:
    path = _write_case(tmp_path, "unknown", _set("robot[0].colour", "red"))
    with pytest.raises(ScenarioError, match="valid fields") as info:
        load_scenario(path)
    assert "base_xyz" in str(info.value)


def test_unknown_arm_lists_known_arms(tmp_path: Path) -> None:
    path = _write_case(tmp_path, "arm", _set("robot[1].arm", "six_axis_armm"))
    with pytest.raises(ScenarioError, match="six_axis_arm_tool"):
        _load_and_prepare(path)


def test_units_are_named(tmp_path: Path) -> None:
    path = _write_case(tmp_path, "deg", _set("robot[1].base_rpy", [180.0, 0.0, 0.0]))
    with pytest.raises(ScenarioError, match="radians"):
        load_scenario(path)
    path = _write_case(tmp_path, "mm", _set("robot[1].base_xyz", [1500.0, 0.0, 0.0]))
    with pytest.raises(ScenarioError, match="metres"):
        load_scenario(path)


BAD_TOML = {
    "unclosed_table": "name = 'x'\n[grid\nresolution = 0.1\n",
    "missing_value": "name =\n",
    "duplicate_key": "name = 'a'\nname = 'b'\n",
}


@pytest.mark.parametrize("case_id", sorted(BAD_TOML))
def test_bad_toml(case_id: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / f"case-{case_id}.toml"
    path.write_text(BAD_TOML[case_id])
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert path.name in str(info.value)
    assert "TOML" in str(info.value)
    assert info.value.field == "<file>"
    _check_cli(path, tmp_path, capsys)


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "case-absent.toml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert path.name in str(info.value)
    _check_cli(path, tmp_path, capsys)


def test_base_scenario_is_valid() -> None:
    """The bad cases fail because of their one change."""
    cell = prepare_cell(load_scenario(BASE))
    assert [len(c) for c in cell.cspaces] == [len(cell.cspaces[0])] * 2
    assert len(cell.cspaces[0]) > 50


# -- shipped scenarios -------------------------------------------------------------------
def test_shipped_scenarios_load(capsys: pytest.CaptureFixture) -> None:
    shipped = builtin_scenarios()
    if not shipped:
        pytest.skip("no scenario ships yet (planner/scenarios/*.toml)")
    for name, path in shipped.items():
        scn = load_scenario(name)
        assert scn.name
        assert len(scn.robots) >= 1
        assert Path(path).is_file()
        assert load_scenario(path).robots == scn.robots
    assert main(["scenarios"]) == 0
    printed = capsys.readouterr().out
    for name in shipped:
        assert name in printed


# -- a scenario built in code ------------------------------------------------------------
def test_scenario_in_code_plans_like_toml() -> None:
    pi = math.pi
    seed = tuple(math.radians(v) for v in (0.0, 97.0, -109.0, 180.0, -102.0, 0.0))
    code = Scenario(
        name="small",
        description="coarse two-arm swap with one ball",
        grid=Grid((0.4, -0.3, 0.8), (1.1, 0.3, 1.2), 0.1),
        planner=PlannerOptions(clearance=0.005, max_episodes=30, coordination="paper"),
        robots=(
            RobotSpec(name="R1", arm="six_axis_arm_tool", base_xyz=(0.0, 0.0, 0.0),
                      base_rpy=(pi, 0.0, 0.0), orientation_rpy=(0.0, pi / 2, 0.0),
                      seed_q=seed, start=(0.7, 0.2, 1.0), goal=(0.7, -0.2, 1.0)),
            RobotSpec(name="R2", arm="six_axis_arm_tool", base_xyz=(1.5, 0.0, 0.0),
                      base_rpy=(pi, 0.0, pi), orientation_rpy=(0.0, -pi / 2, 0.0),
                      seed_q=seed, start=(0.8, -0.2, 1.0), goal=(0.8, 0.2, 1.0)),
        ),
        obstacles=(Obstacle("ball", Sphere((0.75, 0.0, 0.8), 0.03)),),
    )
    toml = load_scenario(BASE)
    assert code.robots == toml.robots
    assert code.grid == toml.grid
    assert code.planner == toml.planner
    assert [o.name for o in code.obstacles] == [o.name for o in toml.obstacles]
    assert code.obstacles[0].shape == toml.obstacles[0].shape
    a, b = plan(code, "lpa"), plan(toml, "lpa")
    assert a.status == b.status == "coordinated"
    assert a.episodes == b.episodes > 0
    for x, y in zip(a.arms, b.arms, strict=True):
        np.testing.assert_array_equal(x.path.q, y.path.q)
        np.testing.assert_array_equal(x.uncoordinated.q, y.uncoordinated.q)
        assert x.path.nodes == y.path.nodes
        assert x.metrics == y.metrics
    ja, jb = a.to_json(), b.to_json()
    ja.pop("timing"), jb.pop("timing")
    assert ja == jb


def test_scenario_in_code_is_validated() -> None:
    grid = Grid((0.4, -0.3, 0.8), (1.1, 0.3, 1.2), 0.1)
    spec = RobotSpec(name="R1", arm="six_axis_arm_tool", start=(0.7, 0.2, 1.0),
                     goal=(0.7, -0.2, 1.0))
    with pytest.raises(ScenarioError) as info:
        Scenario(name="x", grid=grid, robots=(spec, spec))
    assert info.value.field == "robot[1].name"
    assert "<scenario>" in str(info.value)
    with pytest.raises(ScenarioError) as info:
        Scenario(name="x", grid=grid, robots=())
    assert info.value.field == "robot"
    with pytest.raises(ScenarioError) as info:
        prepare_cell(Scenario(name="x", grid=grid, robots=(
            RobotSpec(name="R1", arm="no_such_arm", start=(0.7, 0.2, 1.0),
                      goal=(0.7, -0.2, 1.0)),)))
    assert info.value.field == "robot[0].arm"
