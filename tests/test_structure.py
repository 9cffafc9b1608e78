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


# -- layers ------------------------------------------------------------------------------
#: Stages of the data flow, lowest first. A module may import only from its own stage and
#: the stages below it; ``robots`` knows arms and never imports ``planner``.
LAYERS = (
    ("planner._version", "planner.errors", "planner.files", "planner.progress",
     "planner.search"),
    ("planner.ssv",),
    ("planner.world",),
    ("planner.cspace",),
    ("planner.results",),
    ("planner.coordination",),
    ("planner.trajectory",),
    ("planner.output",),
    ("planner.sweeps",),
    ("planner.cli", "planner.__main__", "planner"),
)


def layer_of(module: str) -> int | None:
    """The stage of a planner module (the longest matching prefix), None outside planner."""
    best, rank = -1, None
    for r, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and len(name) > best:
                best, rank = len(name), r
    return rank


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path, text: str | None = None) -> list[tuple[int, str]]:
    """Every module an import statement of the file names, relative ones resolved."""
    tree = ast.parse(path.read_text() if text is None else text, filename=str(path))
    me = module_name(path)
    package = me if path.name == "__init__.py" else me.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")
                up = up[: len(up) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            if base == "planner":  # `from planner import ssv` names the submodule
                out += [(node.lineno, f"planner.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, base))
    return out


def layer_violations(path: Path, text: str | None = None) -> list[str]:
    me = module_name(path)
    mine = layer_of(me)
    where = path.relative_to(ROOT)
    bad = []
    for line, mod in imported_modules(path, text):
        if me.startswith("robots") and (mod == "planner" or mod.startswith("planner.")):
            bad.append(f"{where}:{line} imports {mod} (robots never imports planner)")
            continue
        theirs = layer_of(mod)
        if mine is not None and theirs is not None and theirs > mine:
            bad.append(f"{where}:{line} imports {mod} from a stage above it")
    return bad


@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_modules_import_only_from_their_stage_and_below(path: Path) -> None:
    assert layer_of(module_name(path)) is not None or module_name(path).startswith("robots"), (
        f"{path.relative_to(ROOT)} belongs to no stage of LAYERS"
    )
    assert not layer_violations(path)


def test_the_layer_check_can_fail() -> None:
    upward = "from planner.coordination import plan\nfrom planner.ssv import Sphere\n"
    assert layer_violations(ROOT / "planner" / "world" / "upward.py", upward) == [
        "planner/world/upward.py:1 imports planner.coordination from a stage above it"
    ]
    relative = "from ..output import figures\n"
    assert layer_violations(ROOT / "planner" / "cspace" / "upward.py", relative) == [
        "planner/cspace/upward.py:1 imports planner.output from a stage above it"
    ]
    assert layer_violations(ROOT / "robots" / "upward.py", "import planner.world\n") == [
        "robots/upward.py:1 imports planner.world (robots never imports planner)"
    ]



def test_the_lazy_public_api_is_complete() -> None:
    import importlib

    import planner

    assert sorted(planner._EXPORTS) == sorted(planner.__all__)
    for name in planner.__all__:
        module = importlib.import_module(planner._EXPORTS[name])
        assert getattr(planner, name) is getattr(module, name)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        planner.nope  # noqa: B018
