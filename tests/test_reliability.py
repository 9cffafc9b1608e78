"""Issue 15: output folders, interrupts, stale files, messages and early validation.

Oracles: the exit code and the exact stderr of a real ``ssvplan`` (in-process
or a subprocess), the file system itself (every file present parses
completely: JSON loads, a PNG ends with its IEND chunk, the view ends with
``</html>``), and monkeypatched construction functions that fail the test if
the planner reaches them.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planner.cli import main
from planner.errors import PlannerError, ScenarioError
from planner.output.out_dir import MANIFEST, OutDir, check_out_dir
from planner.world.scenario import load_scenario
from robots import UnknownRobot, URDFError, load_robot

SCENARIOS = Path(__file__).parent / "scenarios"
SMALL = str(SCENARIOS / "small.toml")
SSVPLAN = [sys.executable, "-m", "planner"]


def run_cli(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def complete(path: Path) -> bool:
    """Whether a file ssvplan writes is whole (parsed to its end)."""
    data = path.read_bytes()
    if path.suffix == ".json":
        json.loads(data)
        return True
    if path.suffix == ".png":
        return data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(b"IEND\xaeB`\x82")
    if path.suffix == ".html":
        return data.rstrip().endswith(b"</html>")
    return True


# -- the output folder is checked before planning ------------------------------------------
def test_out_naming_a_file_is_bad_input(tmp_path, capsys, monkeypatch) -> None:
    target = tmp_path / "plan.txt"
    target.write_text("mine")
    monkeypatch.setattr("planner.coordination.prepare_cell",
                        lambda *a, **k: pytest.fail("planned before checking --out"))
    rc, out, err = run_cli(capsys, "run", SMALL, "--out", str(target), "--quiet")
    assert rc == 2
    assert err.count("\n") == 1 and "--out" in err and "is a file" in err
    assert target.read_text() == "mine" and out == ""


def test_out_under_a_file_is_bad_input(tmp_path, capsys) -> None:
    (tmp_path / "f").write_text("x")
    rc, _, err = run_cli(capsys, "run", SMALL, "--out", str(tmp_path / "f" / "sub"), "--quiet")
    assert rc == 2 and "--out" in err and "lies under" in err and err.count("\n") == 1


def test_out_that_cannot_be_written_is_bad_input(tmp_path, capsys, monkeypatch) -> None:
    import tempfile

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "TemporaryFile", refuse)  # as if the folder were read-only
    rc, _, err = run_cli(capsys, "run", SMALL, "--out", str(tmp_path / "new"), "--quiet")
    assert rc == 2 and "--out" in err and "cannot write" in err and err.count("\n") == 1
    assert not (tmp_path / "new").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_in_a_read_only_folder(tmp_path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(PlannerError, match="cannot write"):
            check_out_dir(ro / "out")
    finally:
        ro.chmod(0o700)


def test_check_creates_nothing(tmp_path) -> None:
    out = check_out_dir(tmp_path / "a" / "b")
    assert out == (tmp_path / "a" / "b").absolute() and not (tmp_path / "a").exists()


# -- a folder never mixes runs -------------------------------------------------------------
def test_rerun_removes_what_the_earlier_run_wrote_and_nothing_else(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    rc, _, _ = run_cli(capsys, "run", SMALL, "--algorithm", "both", "--out", str(out),
                       "--quiet", "--no-cache")
    assert rc == 0
    first = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert {"result-lpa.json", "result-astar.json", "table2.txt", "view.html",
            "figures/coordination.png", MANIFEST} <= set(first)
    (out / "notes.txt").write_text("the user's own file")
    (out / "figures" / "sketch.png").write_bytes(b"not ours")
    rc, _, _ = run_cli(capsys, "run", SMALL, "--algorithm", "lpa", "--no-figures",
                       "--out", str(out), "--quiet", "--no-cache")
    assert rc == 0
    now = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert now == sorted([MANIFEST, "figures/sketch.png", "notes.txt", "result-lpa.json",
                          "table2.txt"])
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["files"] == ["result-lpa.json", "table2.txt"]
    assert all(complete(out / f) for f in manifest["files"])


def test_a_forged_manifest_never_reaches_outside_the_folder(tmp_path) -> None:
    outside = tmp_path / "precious.txt"
    outside.write_text("keep")
    out = tmp_path / "out"
    out.mkdir()
    (out / MANIFEST).write_text(json.dumps(
        {"format": "ssvplan.manifest/1", "files": ["../precious.txt", str(outside)]}))
    od = OutDir(out)
    od.wrote(od.path("table2.txt")).write_text("x")
    od.finish()
    assert outside.read_text() == "keep"


def test_the_manifest_lists_a_file_before_it_exists(tmp_path) -> None:
    od = OutDir(tmp_path)
    target = od.path("result-lpa.json")
    assert not target.exists()
    assert json.loads((tmp_path / MANIFEST).read_text())["files"] == ["result-lpa.json"]


# -- interrupts ------------------------------------------------------------------------------
def _interrupt_at(tmp_path: Path, delay: float) -> tuple[int, str, Path]:
    out = tmp_path / f"out-{delay}"
    env = dict(os.environ, SSVPLAN_CACHE=str(tmp_path / "cache"))
    proc = subprocess.Popen([*SSVPLAN, "run", "example1", "--out", str(out), "--no-cache",
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env, cwd=tmp_path)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err.decode(), out


@pytest.mark.parametrize("delay", [0.3, 1.2, 2.0, 2.6])
def test_sigint_gives_130_one_line_and_only_complete_files(tmp_path, delay) -> None:
    rc, err, out = _interrupt_at(tmp_path, delay)
    assert "Traceback" not in err, err
    if rc == 0:  # finished before the signal: nothing to check but the files
        assert (out / "view.html").is_file()
    else:
        assert rc == 130, f"exit {rc}: {err}"
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("ssvplan: interrupted;"), repr(err)
    if out.exists():
        for p in out.rglob("*"):
            if p.is_file():
                assert not p.name.endswith(".tmp") and ".tmp." not in p.name, p
                assert complete(p), p


def test_interrupt_inside_library_code_is_still_an_interrupt(capsys, monkeypatch) -> None:
    """An interrupt that a library wraps (matplotlib's __set_name__) still gives 130."""
    def wrapped(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise RuntimeError("Error calling __set_name__ on '_axis_method_wrapper'") from exc

    import planner.cli as cli

    monkeypatch.setattr(cli, "build_parser", _parser_with(cli, wrapped))
    rc, _, err = run_cli(capsys, "scenarios")
    assert rc == 130 and err.startswith("ssvplan: interrupted;") and err.count("\n") == 1


def _parser_with(cli, func):
    real = cli.build_parser

    def build():
        parser = real()
        for action in parser._subparsers._group_actions:
            action.choices["scenarios"].set_defaults(func=func)
        return parser

    return build


def test_closed_pipe_is_quiet() -> None:
    proc = subprocess.run(f"{sys.executable} -m planner robot ur5 | head -1", shell=True,
                          capture_output=True, text=True, timeout=120)
    assert proc.stdout.startswith("robot ur5")
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr


# -- messages ----------------------------------------------------------------------------------
def test_urdf_that_is_not_xml_gives_one_line(tmp_path) -> None:
    bad = tmp_path / "arm.urdf"
    bad.write_text("root:x:0:0:root:/root:/bin/bash\n")
    code = f"from planner.cli import main; raise SystemExit(main(['robot', {str(bad)!r}]))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr  # the C++ parser's own lines are folded in
    assert str(bad) in lines[0] and "URDF parser said" in lines[0]


def test_urdf_path_that_is_a_folder(tmp_path) -> None:
    with pytest.raises(URDFError, match="is a folder"):
        load_robot(str(tmp_path))


def test_unknown_arm_lists_arms_and_suggests() -> None:
    with pytest.raises(UnknownRobot) as info:
        load_robot("ur6")
    msg = str(info.value)
    assert "did you mean 'ur5'" in msg or "'ur5'" in msg.split("arms:")[0]
    arms = msg.split("arms: ", 1)[1]
    assert "ur10" in arms and "six_axis_arm" in arms and "panda" in arms
    assert "allegro" not in arms and "solo" not in arms and "anymal" not in arms  # not arms
    assert len(arms) < 400


# -- validate everything before building anything -----------------------------------------------
def test_unreachable_goal_fails_before_any_cspace(monkeypatch) -> None:
    import dataclasses

    import planner.coordination.cell as cell

    scn = load_scenario(SMALL)
    corner = tuple(scn.grid.upper)  # inside the grid, 1.66 m from R1's base: out of reach
    far = dataclasses.replace(scn.robots[0], goal=corner, goal_q=None)
    scn = dataclasses.replace(scn, robots=(far, *scn.robots[1:]))

    def no_cspace(*args, **kwargs):
        pytest.fail("a Cspace was built before the goals were checked")

    monkeypatch.setattr(cell, "build_cspace", no_cspace)
    with pytest.raises(ScenarioError, match=r"robot\[0\]\.goal.*unreachable"):
        cell.prepare_cell(scn)


def test_early_goal_check_does_not_refuse_good_cells() -> None:
    """The shipped examples pass the early checks (the negative control of the test above)."""
    from planner.coordination import prepare_cell

    cell = prepare_cell(load_scenario(SMALL))
    assert len(cell.arms) == 2


# -- self-collision pairs as an SRDF the user can read ---------------------------------------
def test_robot_srdf_lists_the_pairs_not_checked(capsys) -> None:
    import xml.etree.ElementTree as ET

    rc, out, _ = run_cli(capsys, "robot", "ur10", "--srdf")
    assert rc == 0
    root = ET.fromstring(out)
    pairs = {frozenset((d.get("link1"), d.get("link2"))): d.get("reason")
             for d in root.iter("disable_collisions")}
    assert pairs[frozenset(("base_link", "upper_arm_link"))] == "Never"
    assert frozenset(("forearm_link", "wrist_2_link")) not in pairs  # their meshes do meet


def test_exact_self_pairs_follow_a_larger_clearance() -> None:
    import numpy as np

    from planner.cspace import node_margins
    from planner.world import Obstacles, arm_bodies

    arm = load_robot("ur10")
    bodies = arm_bodies(arm)
    q = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])  # home: meshes 19.1 mm apart
    m = node_margins(bodies, q, Obstacles([]), 0.015)[0]
    assert bodies.refine_below >= 0.015
    assert m.min() >= 0  # exact on the meshes up to the clearance: 19.1 mm > 15 mm


def test_goal_in_collision_on_every_branch_fails_before_any_cspace(monkeypatch) -> None:
    """R1's goal point is the centre of an obstacle ball: every IK solution collides."""
    import dataclasses

    import planner.coordination.cell as cell
    from planner.ssv import Sphere
    from planner.world.scenario import Obstacle

    scn = load_scenario(SMALL)
    goal = scn.robots[0].goal
    ball = Obstacle("at_the_goal", Sphere(goal, 0.03))
    scn = dataclasses.replace(scn, obstacles=(*scn.obstacles, ball))
    monkeypatch.setattr(cell, "build_cspace",
                        lambda *a, **k: pytest.fail("a Cspace was built before the goals"))
    with pytest.raises(ScenarioError, match=r"robot\[0\]\.goal.*solutions found is in coll"):
        cell.prepare_cell(scn)


def test_goals_that_overlap_fail_before_any_cspace(monkeypatch) -> None:
    """Both arms' tools asked to the same point: no two goal configurations are apart."""
    import dataclasses

    import planner.coordination.cell as cell

    scn = load_scenario(SMALL)
    r1, r2 = scn.robots[:2]
    scn = dataclasses.replace(scn, robots=(r1, dataclasses.replace(r2, goal=r1.goal),
                                           *scn.robots[2:]))
    monkeypatch.setattr(cell, "build_cspace",
                        lambda *a, **k: pytest.fail("a Cspace was built before the goals"))
    with pytest.raises(ScenarioError, match=r"robot\[1\]\.goal.*overlap at their goals"):
        cell.prepare_cell(scn)
