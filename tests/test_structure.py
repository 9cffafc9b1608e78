"""Properties of the source tree itself: library code raises, it does not ``assert``."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from planner.errors import PlannerError
from planner.world import arm_bodies
from robots import load_robot

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = sorted(p for pkg in ("planner", "robots") for p in (ROOT / pkg).rglob("*.py"))


def test_the_walk_finds_the_library() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in LIBRARY}
    assert "planner/coordination/phases.py" in names and "robots/robot.py" in names


def assert_lines(path: Path) -> list[int]:
    tree = ast.parse(path.read_text(), filename=str(path))
    return [node.lineno for node in ast.walk(tree) if isinstance(node, ast.Assert)]


@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_library_code_has_no_assert(path: Path) -> None:
    """``python -O`` strips asserts: a check that matters must raise a domain error."""
    assert not assert_lines(path), f"{path.relative_to(ROOT)}: assert on lines"


def test_the_assert_check_can_fail(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f(x):\n    y = x  # assert in a comment is fine\n    assert y\n")
    assert assert_lines(bad) == [3]


def test_unknown_collision_model_is_a_planner_error() -> None:
    with pytest.raises(PlannerError, match="capsules"):
        arm_bodies(load_robot("six_axis_arm"), "meshes")
