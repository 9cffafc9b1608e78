"""Tests of planner.output.viewer: the self-contained HTML replay, in headless Chromium too."""

from __future__ import annotations

import copy
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from demo_result import demo_result
from viewer_js import NODE_MISSING, check_script, node_command

from planner.errors import PlannerError
from planner.output import viewer
from planner.output.replay import load_arms
from planner.output.viewer import view_main, write_html, write_html_from_file

CHROMIUM = "/usr/bin/chromium"
BACKGROUND = (0xF3, 0xF4, 0xF6)
ARM_COLOURS = ((0x1F, 0x77, 0xB4), (0xFF, 0x7F, 0x0E))


@pytest.fixture(scope="module")
def result() -> dict:
    return demo_result()


@pytest.fixture(scope="module")
def page(result: dict, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_html(result, tmp_path_factory.mktemp("html") / "view.html")


def _embedded(path: Path) -> dict:
    text = path.read_text(encoding="utf-8")
    m = re.search(r'<script type="application/json" id="ssvplan-data">(.*?)</script>', text, re.S)
    assert m, "no embedded data"
    return json.loads(m.group(1))


# -- the file ----------------------------------------------------------------------------
def test_page_is_self_contained(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    # nothing loaded from anywhere: no src/href attributes at all, no url(), no @import
    assert not re.search(r"""\b(src|href)\s*=""", text, re.I)
    assert "@import" not in text and "url(" not in text
    assert not re.search(r"https?://", text), "the page must not reference the network"
    assert "<canvas" in text and "ssvplanViewer" in text
    assert page.stat().st_size < 1_000_000


def test_embedded_frames_match_kinematics(result: dict, page: Path) -> None:
    data = _embedded(page)
    spe = data["steps_per_edge"]
    assert spe == 4
    assert [r["key"] for r in data["runs"]] == ["path", "uncoordinated"]
    arms = load_arms(result)
    for run in data["runs"]:
        steps = max(len(a.steps(run["key"])) for a in arms)
        assert run["steps"] == steps
        assert run["frames"] == (steps - 1) * spe + 1
        for k, arm in enumerate(arms):
            q = arm.steps(run["key"])
            ncap = len(data["arms"][k]["radii"])
            seg = np.array(run["seg"][k]).reshape(run["frames"], ncap, 2, 3) * data["unit"]
            ee = np.array(run["ee"][k]).reshape(run["frames"], 3) * data["unit"]
            for t in (0, 3, steps - 1):  # lockstep step t is frame t * spe
                ref, radii = arm.robot.capsules_in_world(q[min(t, len(q) - 1)])
                np.testing.assert_allclose(seg[t * spe], ref, atol=0.51e-4)  # 0.1 mm rounding
                np.testing.assert_allclose(
                    ee[t * spe], arm.robot.ee_position(q[min(t, len(q) - 1)]), atol=0.51e-4
                )
            np.testing.assert_allclose(
                np.array(data["arms"][k]["radii"]) * 1e-4, radii, atol=0.51e-4
            )
            # half-way between steps 3 and 4: the joint-space midpoint
            mid, _ = arm.robot.capsules_in_world(0.5 * (q[3] + q[4]))
            np.testing.assert_allclose(seg[3 * spe + spe // 2], mid, atol=0.51e-4)
        dist = np.array(run["dist"]) * data["unit"]
        assert dist.shape == (run["frames"],)
    coordinated, uncoordinated = data["runs"]
    assert min(uncoordinated["dist"]) < 0 < min(coordinated["dist"])
    assert data["status"] == "coordinated"
    assert data["clearance_mm"] == pytest.approx(50.0)
    assert {o["type"] for o in data["obstacles"]} == {"sphere", "capsule", "box"}


def test_steps_per_edge_and_failed_result(result: dict, tmp_path: Path) -> None:
    failed = copy.deepcopy(result)
    failed["status"] = "failed"
    failed["failure"] = {"reason": "deadlock", "step": 3, "message": "arms <collide>"}
    failed["robots"][1]["path"] = {"q": [], "nodes": [], "length": 0.0}
    out = write_html(failed, tmp_path / "f.html", steps_per_edge=1)
    data = _embedded(out)
    assert data["runs"][0]["frames"] == len(result["robots"][0]["path"]["q"])
    assert data["runs"][0]["seg"][1] == [] and data["runs"][0]["dist"] is None
    assert data["failure"] == {"message": "arms <collide>", "step": 3}
    assert "<collide>" not in out.read_text()  # escaped inside the page
    with pytest.raises(PlannerError, match="steps_per_edge"):
        write_html(result, tmp_path / "x.html", steps_per_edge=0)


def test_write_html_from_file_and_cli(result: dict, tmp_path: Path, monkeypatch) -> None:
    src = tmp_path / "result-lpa.json"
    src.write_text(json.dumps(result))
    out = write_html_from_file(src)
    assert out == tmp_path / "result-lpa.html" and out.is_file()
    opened = []
    monkeypatch.setattr(viewer.webbrowser, "open", lambda url: opened.append(url) or True)
    target = tmp_path / "sub" / "v.html"
    assert view_main([str(src), "--out", str(target), "--open"]) == 0
    assert target.is_file()
    assert opened == [target.resolve().as_uri()]
    with pytest.raises(PlannerError, match="no such result file"):
        view_main([str(tmp_path / "nope.json")])
    (tmp_path / "other.json").write_text(json.dumps({"format": "something/2"}))
    with pytest.raises(PlannerError, match="not a planner.result/1 file"):
        view_main([str(tmp_path / "other.json")])
    (tmp_path / "garbage.json").write_text("<html>")
    with pytest.raises(PlannerError, match="not a planner.result/1 file"):
        write_html_from_file(tmp_path / "garbage.json", tmp_path / "g.html")


def test_interrupted_write_keeps_the_old_page(result: dict, tmp_path: Path, monkeypatch) -> None:
    """Issue 15: an interrupt leaves the previous page whole (and no temporary file)."""
    import planner.files

    target = write_html(result, tmp_path / "view.html")
    old = target.read_bytes()
    other = copy.deepcopy(result)
    other["scenario"] = "another scenario"

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(planner.files.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_html(other, target)
    assert [p.name for p in tmp_path.iterdir()] == ["view.html"]
    assert target.read_bytes() == old


# -- the page's files ----------------------------------------------------------------------
ASSETS = ("viewer.html", "viewer.css", "viewer.js")


def test_page_files_are_shipped_and_well_formed() -> None:
    import fnmatch
    import tomllib
    from importlib import resources

    root = Path(__file__).resolve().parents[1]
    project = tomllib.loads((root / "pyproject.toml").read_text())
    globs = project["tool"]["setuptools"]["package-data"]["planner.output"]
    for name in ASSETS:
        assert resources.files("planner.output").joinpath(name).is_file(), name
        assert any(fnmatch.fnmatch(name, g) for g in globs), f"{name} is not package data"
    template = viewer._asset("viewer.html")
    for slot in ("@@TITLE@@", "@@CSS@@", "@@DATA@@", "@@JS@@"):
        assert template.count(slot) == 1, slot
    for name, closing in (("viewer.css", "</style"), ("viewer.js", "</script")):
        text = viewer._asset(name).lower()
        assert closing not in text and "<!--" not in text and "@@" not in text, name


def test_page_is_built_from_the_shipped_files(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    css, js = viewer._asset("viewer.css"), viewer._asset("viewer.js")
    assert text.count(css) == 1 and text.count(js) == 1
    assert "@@" not in text.replace(json.dumps(_embedded(page)["scenario"]), "")


def test_slot_names_in_the_data_are_not_expanded(result: dict, tmp_path: Path) -> None:
    odd = copy.deepcopy(result)
    odd["scenario"] = "@@JS@@ & @@CSS@@ </script>"
    text = write_html(odd, tmp_path / "odd.html").read_text(encoding="utf-8")
    assert text.count(viewer._asset("viewer.js")) == 1
    assert text.count(viewer._asset("viewer.css")) == 1
    assert _embedded(tmp_path / "odd.html")["scenario"] == odd["scenario"]
    assert "<title>ssvplan: @@JS@@ &amp; @@CSS@@ &lt;/script&gt;</title>" in text


# -- the JavaScript's syntax (Node.js) -------------------------------------------------------
def _need_node() -> None:
    if node_command():
        return
    if os.environ.get("CI"):
        pytest.fail(f"{NODE_MISSING}; in CI it must be there")
    pytest.skip(NODE_MISSING)


def _inline_scripts(text: str) -> list[str]:
    """The JavaScript of every ``<script>`` element without a type (what a browser runs)."""
    return re.findall(r"<script>(.*?)</script>", text, re.S)


def test_viewer_js_compiles() -> None:
    _need_node()
    error = check_script(viewer._asset("viewer.js"), "viewer.js")
    assert error is None, error


def test_page_scripts_compile(page: Path) -> None:
    _need_node()
    text = page.read_text(encoding="utf-8")
    scripts = _inline_scripts(text)
    assert len(scripts) == 2  # the error hook in viewer.html, then viewer.js
    assert len(re.findall(r"<script\b", text)) == 3  # and the JSON data
    for i, source in enumerate(scripts):
        error = check_script(source, f"{page.name}:script{i}")
        assert error is None, error


@pytest.mark.parametrize(
    "breakage",
    ["last closing brace dropped", "stray token", "top-level return", "unterminated string"],
)
def test_js_check_rejects_broken_code(breakage: str) -> None:
    """The negative control: the check does reject broken JavaScript."""
    _need_node()
    js = viewer._asset("viewer.js")
    broken = {
        "last closing brace dropped": js[: js.rindex("}")] + js[js.rindex("}") + 1 :],
        "stray token": js.replace("function draw() {", "function draw() { var = ;", 1),
        "top-level return": "return 1;\n",  # valid in a CommonJS module, not in a <script>
        "unterminated string": "var s = 'abc;\n",
    }[breakage]
    assert broken != js
    error = check_script(broken, "broken.js")
    assert error is not None and "SyntaxError" in error, error


def test_js_check_accepts_valid_code() -> None:
    _need_node()
    assert check_script("(function () { 'use strict'; var a = [1, 2].map(function (x) "
                        "{ return x * 2; }); window.x = a; })();\n") is None


# -- in a browser ------------------------------------------------------------------------
def _chromium() -> str:
    if os.path.exists(CHROMIUM):
        return CHROMIUM
    if os.environ.get("CI"):
        pytest.fail(f"{CHROMIUM} is missing in CI: run scripts/install_chromium.sh first")
    pytest.skip(f"{CHROMIUM} is not installed (scripts/install_chromium.sh installs it)")


def _run_chromium(args: list[str], tmp_path: Path, url: str) -> subprocess.CompletedProcess:
    profile = tmp_path / f"profile-{len(list(tmp_path.iterdir()))}"
    cmd = [
        _chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-extensions",
        "--hide-scrollbars",
        "--force-device-scale-factor=1",
        f"--user-data-dir={profile}",
        "--window-size=900,700",
        "--virtual-time-budget=3000",
        "--enable-logging=stderr",
        "--v=0",
        *args,
        url,
    ]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return proc


def _title(html: str) -> str:
    m = re.search(r"<title>(.*?)</title>", html, re.S)
    assert m, f"no title in the DOM dump: {html[-1000:]}"
    return m.group(1)


def _js_errors(stderr: str) -> list[str]:
    return [
        line
        for line in stderr.splitlines()
        if "CONSOLE" in line and ("Uncaught" in line or "Error" in line)
    ]


def test_page_draws_in_chromium(page: Path, tmp_path: Path) -> None:
    import matplotlib.image as mpimg

    shot = tmp_path / "shot.png"
    proc = _run_chromium([f"--screenshot={shot}"], tmp_path, page.as_uri())
    assert shot.is_file(), f"no screenshot: {proc.stderr[-2000:]}"
    assert not _js_errors(proc.stderr), _js_errors(proc.stderr)
    img = mpimg.imread(shot)
    rgb = (img[..., :3] * 255).round().astype(int)
    assert rgb.shape[:2] == (700, 900)
    background = np.all(np.abs(rgb - BACKGROUND) <= 2, axis=-1).mean()
    assert background < 0.85, f"the page looks blank ({background:.0%} background)"
    for colour in ARM_COLOURS:
        n = np.all(np.abs(rgb - colour) <= 10, axis=-1).sum()
        assert n > 1500, f"arm colour {colour} in only {n} pixels"

    dom = _run_chromium(["--dump-dom"], tmp_path, page.as_uri())
    html = dom.stdout
    title = _title(html)
    assert "SSVPLAN-JS-ERROR" not in title, title
    assert not _js_errors(dom.stderr), _js_errors(dom.stderr)
    status = re.search(r'<div id="ssvplan-status"([^>]*)>', html).group(1)
    assert 'data-ready="true"' in status
    drawn = int(re.search(r'data-drawn-segments="(\d+)"', status).group(1))
    assert drawn >= 14  # 7 capsules per arm (+ the capsule obstacle)
    frames = int(re.search(r'data-frames="(\d+)"', status).group(1))
    assert frames == _embedded(page)["runs"][0]["frames"]
    assert re.search(r'<span id="stepinfo">step [0-9.]+ / \d+</span>', html)


def test_uncoordinated_replay_shows_the_collision(page: Path, tmp_path: Path) -> None:
    data = _embedded(page)
    run = data["runs"][1]
    worst = int(np.argmin(run["dist"]))
    proc = _run_chromium(["--dump-dom"], tmp_path, f"{page.as_uri()}#run=1&frame={worst}&pause")
    assert "SSVPLAN-JS-ERROR" not in _title(proc.stdout)
    m = re.search(r"min arm-arm (-?\d+) mm", proc.stdout)
    assert m, proc.stdout[-2000:]
    assert int(m.group(1)) == round(run["dist"][worst] * data["unit"] * 1000)
    assert "collision" in proc.stdout


def test_javascript_error_is_detected(result: dict, tmp_path: Path, monkeypatch) -> None:
    real = viewer._asset
    js = real("viewer.js")
    assert js.count("buildLegend();\n") == 1  # the start-up call
    broken_js = js.replace("buildLegend();\n", "noSuchFn();\n")
    monkeypatch.setattr(
        viewer, "_asset", lambda name: broken_js if name == "viewer.js" else real(name)
    )
    broken = write_html(result, tmp_path / "broken.html")
    assert "noSuchFn();" in broken.read_text()
    proc = _run_chromium(["--dump-dom"], tmp_path, broken.as_uri())
    title = _title(proc.stdout)
    assert "SSVPLAN-JS-ERROR" in title and "noSuchFn" in title
    assert 'data-ready="false"' in proc.stdout
