"""Tests of planner.output.viewer: the self-contained meshcat replay, in headless Chromium too."""

from __future__ import annotations

import base64
import copy
import json
import os
import re
import shutil
import subprocess
import warnings
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from demo_result import demo_result
from viewer_js import NODE_MISSING, check_script, node_command

from planner.errors import PlannerError
from planner.output import viewer
from planner.output.joint_plot import read_trajectory
from planner.output.replay import ee_positions, load_arms, lockstep_motion
from planner.output.viewer import view_main, write_html, write_html_from_file
from robots import load_robot, pose_from_xyz_rpy

CHROMIUM = "/usr/bin/chromium"
ROOT = Path(__file__).resolve().parents[1]
with warnings.catch_warnings():  # importing meshcat imports its (unused) zmq server
    warnings.simplefilter("ignore", DeprecationWarning)
    BUNDLE = resources.files("meshcat").joinpath("viewer/dist/main.min.js").read_text("utf-8")
#: The only URLs in meshcat's bundle: XML namespace names (never fetched) and the websocket
#: of ``Viewer.connect()``, which the page never calls.
BUNDLE_URLS = {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg",
               "ws://${location.host}"}
#: Keyframes per lockstep tick by default.
SPE = 10
#: Animated joints of the six-axis arm: 1-4 and 6 carry geometry (link5 has none).
ANIMATED = 5


@pytest.fixture(scope="module")
def result() -> dict:
    return demo_result()


@pytest.fixture(scope="module")
def page(result: dict, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_html(result, tmp_path_factory.mktemp("html") / "view.html")


def with_trajectory(result: dict, duration: float = 4.0, samples: int = 481) -> dict:
    """The result with a synthetic trajectory: the lockstep rows linearly over ``duration``.

    Lockstep tick s (of T) is reached at time ``s / (T - 1) * duration``; q is the linear
    interpolation of the path rows, qd its finite differences.
    """
    out = copy.deepcopy(result)
    arms = load_arms(out)
    t = np.linspace(0.0, duration, samples)
    q_all = _linear_rows([a.path for a in arms], t, duration)
    out["cycle_time_s"] = duration
    for entry, q in zip(out["robots"], q_all, strict=True):
        qd = np.gradient(q, t, axis=0)
        entry["trajectory"] = {
            "t": t.tolist(),
            "q": q.tolist(),
            "qd": qd.tolist(),
            "qdd": np.gradient(qd, t, axis=0).tolist(),
        }
        entry["limits"] = {"velocity": [3.0] * q.shape[1], "acceleration": [10.0] * q.shape[1]}
    return out


def _linear_rows(paths: list[np.ndarray], t: np.ndarray, duration: float) -> list[np.ndarray]:
    """Each arm's lockstep rows, linearly interpolated at the times t [s] (lockstep rule)."""
    ticks = max(len(p) for p in paths)
    s = t / duration * (ticks - 1)
    out = []
    for p in paths:
        idx = np.minimum(np.arange(ticks), len(p) - 1)  # an arm that has arrived waits
        rows = p[idx]
        out.append(np.stack([np.interp(s, np.arange(ticks), rows[:, j])
                             for j in range(rows.shape[1])], axis=1))
    return out


# -- decoding the page ---------------------------------------------------------------------
def _embedded(path: Path) -> dict:
    text = path.read_text(encoding="utf-8")
    m = re.search(r'<script type="application/json" id="ssvplan-data">(.*?)</script>', text, re.S)
    assert m, "no embedded data"
    return json.loads(m.group(1))


_EXT = {
    0x11: np.int8,
    0x12: np.uint8,
    0x14: np.uint16,
    0x16: np.uint32,
    0x17: np.float32,
}


def _decode(b64: str) -> dict:
    """One meshcat command of the page (msgpack, typed arrays as numpy arrays)."""
    handlers = {code: (lambda e, t=t: np.frombuffer(e.data, dtype=np.dtype(t).newbyteorder("<")))
                for code, t in _EXT.items()}
    return umsgpack.unpackb(base64.b64decode(b64), ext_handlers=handlers)


def _animation(run: dict) -> dict[str, dict]:
    """The keyframes of a run: clip path -> times [s], positions (F, 3), quaternions (F, 4)."""
    cmd = _decode(run["animation"])
    assert cmd["type"] == "set_animation" and cmd["options"]["play"] is False
    out = {}
    for anim in cmd["animations"]:
        clip = anim["clip"]
        tracks = {t["name"]: t for t in clip["tracks"]}
        pos, quat = tracks[".position"], tracks[".quaternion"]
        assert pos["type"] == "vector3" and quat["type"] == "quaternion"
        np.testing.assert_array_equal(pos["times"], quat["times"])
        out[anim["path"]] = {
            "times": np.asarray(pos["times"], float) / clip["fps"],  # three scales by 1/fps
            "position": np.asarray(pos["values"], float).reshape(-1, 3),
            "quaternion": np.asarray(quat["values"], float).reshape(-1, 4),
        }
    return out


def _objects(data: dict) -> dict[str, dict]:
    """The set_object commands of the scene: path -> object JSON."""
    out = {}
    for b64 in data["scene"]:
        cmd = _decode(b64)
        if cmd["type"] == "set_object":
            out[cmd["path"]] = cmd["object"]
    return out


def _rotation(quat: np.ndarray) -> np.ndarray:
    """Quaternions (F, 4) in three.js order (x, y, z, w) as rotation matrices (F, 3, 3)."""
    x, y, z, w = (quat / np.linalg.norm(quat, axis=1, keepdims=True)).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def _pinocchio_joint_pose(robot, q: np.ndarray, joint: int) -> np.ndarray:
    """The oracle: the world pose of a joint by Pinocchio's own forward kinematics."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, np.asarray(q, float))
    return robot.base @ data.oMi[joint].homogeneous


def _joint_index(robot, clip_path: str) -> int:
    name = clip_path.rsplit("/", 1)[1]
    return 0 if name == "base" else list(robot.model.names).index(name)


def _check_poses(arm, clips: dict, arm_node: str, frames: dict[int, np.ndarray]) -> int:
    """Keyframe f of every animated joint of the arm has the pose of FK at frames[f]."""
    checked = 0
    for path, clip in clips.items():
        if not path.startswith(arm_node + "/"):
            continue
        j = _joint_index(arm.robot, path)
        for f, q in frames.items():
            ref = _pinocchio_joint_pose(arm.robot, q, j)
            np.testing.assert_allclose(clip["position"][f], ref[:3, 3], atol=2e-6)
            rot = _rotation(clip["quaternion"][f : f + 1])[0]
            np.testing.assert_allclose(rot, ref[:3, :3], atol=2e-6)
            checked += 1
    return checked


# -- the file ----------------------------------------------------------------------------
def _outside_bundle(text: str) -> str:
    start = text.index('<script id="meshcat-bundle">')
    end = text.index("</script>", start)
    return text[:start] + text[end:]


def test_page_is_self_contained(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    ours = _outside_bundle(text)
    # nothing loaded from anywhere: no src/href attributes at all, no url(), no @import
    assert not re.search(r"""\b(src|href)\s*=""", ours, re.I)
    assert "@import" not in ours and "url(" not in ours
    assert not re.search(r"(https?|wss?)://", ours), "the page must not reference the network"
    # meshcat's bundle names XML namespaces and its server's websocket, nothing else
    urls = set(re.findall(r"""(?:https?|wss?)://[^\s"'`<>)]*""", text))
    assert urls <= BUNDLE_URLS, urls - BUNDLE_URLS
    assert ".connect(" not in viewer._asset("viewer.js")  # no websocket to meshcat's server
    assert "meshcat-pane" in text and "ssvplanViewer" in text
    assert page.stat().st_size < 3_000_000


def test_bundle_is_inlined_from_the_meshcat_package(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    assert text.count(BUNDLE) == 1
    m = re.search(r'<script id="meshcat-bundle">\n(.*?)\n</script>', text, re.S)
    assert m and m.group(1) == BUNDLE
    assert viewer._bundle() == BUNDLE
    # never vendored: no copy of the bundle (or any big file) in the package
    for p in (ROOT / "planner").rglob("*"):
        if p.is_file() and "__pycache__" not in p.parts:  # numba caches its kernels here
            assert p.name != "main.min.js" and p.stat().st_size < 300_000, p


def test_embedded_frames_match_kinematics(result: dict, page: Path) -> None:
    data = _embedded(page)
    assert data["steps_per_edge"] == SPE and data["timed"] is False
    assert data["cycle_time_s"] is None
    assert [r["key"] for r in data["runs"]] == ["path", "uncoordinated"]
    arms = load_arms(result)
    for run in data["runs"]:
        steps = max(len(a.steps(run["key"])) for a in arms)
        assert run["timed"] is False and run["ticks"] == steps
        assert run["frames"] == (steps - 1) * SPE + 1
        assert run["fps"] == SPE and run["duration"] == steps - 1  # 1 tick = 1 s
        clips = _animation(run)
        for k, arm in enumerate(arms):
            node = data["arms"][k]["node"]
            q = arm.steps(run["key"])
            frames = {t * SPE: q[min(t, len(q) - 1)] for t in (0, 3, steps - 1)}
            # half-way between steps 3 and 4: the joint-space midpoint
            frames[3 * SPE + SPE // 2] = 0.5 * (q[3] + q[4])
            assert _check_poses(arm, clips, node, frames) == ANIMATED * len(frames)
            for clip in (c for p, c in clips.items() if p.startswith(node + "/")):
                np.testing.assert_allclose(clip["times"], np.arange(run["frames"]) / SPE)
        dist = np.array(run["dist"]) * data["unit"]
        assert dist.shape == (run["frames"],)
    coordinated, uncoordinated = data["runs"]
    assert min(uncoordinated["dist"]) < 0 < min(coordinated["dist"])
    assert data["status"] == "coordinated"
    assert data["clearance_mm"] == pytest.approx(50.0)


def test_scene_objects(result: dict, page: Path) -> None:
    data = _embedded(page)
    objects = _objects(data)
    assert len(objects) == data["objects"]
    obstacles = {p: o for p, o in objects.items() if p.startswith("/ssvplan/obstacles/")}
    kinds = sorted(o["geometries"][0]["type"] for o in obstacles.values())
    assert kinds == ["BoxGeometry", "BufferGeometry", "SphereGeometry"]  # ball, pole, table
    for k, arm in enumerate(data["arms"]):
        assert len(arm["visual"]) == 6 and len(arm["capsules"]) == 6  # joints with geometry
        assert all(p in objects for p in arm["visual"] + arm["capsules"])
        assert arm["faces"] == arm["source_faces"] > 0  # primitives: nothing simplified
        for label in ("start", "goal"):
            assert f"/ssvplan/markers/{Path(arm['node']).name}/{label}" in objects
    trails = [p for p in objects if p.startswith("/ssvplan/trails/")]
    assert len(trails) == 4  # two replays, two arms
    assert objects["/ssvplan/floor"]["object"]["type"] == "LineSegments"  # under the scene
    floor = np.asarray(objects["/ssvplan/floor"]["geometries"][0]["data"]["attributes"]
                       ["position"]["array"]).reshape(-1, 3)
    assert np.allclose(floor[:, 2], data["bounds"]["floor"])


def _vertices(obj: dict) -> np.ndarray:
    return np.asarray(obj["geometries"][0]["data"]["attributes"]["position"]["array"],
                      float).reshape(-1, 3)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    s = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def test_visual_meshes_sit_on_the_capsules(result: dict, page: Path) -> None:
    """The six-axis arm's visuals (cylinders with end spheres) are its capsules.

    Placed by the URDF visuals (Pinocchio's visual model) and the joint poses of the
    first keyframe, every visual vertex lies on the capsule surface of the collision
    model (robots.Robot.capsules_in_world), and every capsule end is covered.
    """
    data = _embedded(page)
    objects = _objects(data)
    clips = _animation(data["runs"][0])
    arms = load_arms(result)
    for k, arm in enumerate(arms):
        q0 = arm.path[0]
        seg, radii = arm.robot.capsules_in_world(q0)
        world = []
        for path in data["arms"][k]["visual"]:
            joint_node = path.rsplit("/", 1)[0]
            j = _joint_index(arm.robot, joint_node)
            pose = _pinocchio_joint_pose(arm.robot, q0, j)
            if joint_node in clips:  # the animated joints: the keyframe pose is FK's
                np.testing.assert_allclose(clips[joint_node]["position"][0], pose[:3, 3],
                                           atol=2e-6)
            v = _vertices(objects[path])
            world.append(v @ pose[:3, :3].T + pose[:3, 3])
        world = np.concatenate(world)
        gap = np.min([_segment_distance(world, a, b) - r for (a, b), r in zip(seg, radii,
                                                                              strict=True)],
                     axis=0)
        assert gap.max() < 2e-4, gap.max()  # on (or inside) the capsules
        for (a, b), r in zip(seg, radii, strict=True):
            for end in (a, b):
                assert np.min(np.linalg.norm(world - end, axis=1)) < r + 1e-3


def test_page_with_a_trajectory(result: dict, tmp_path: Path) -> None:
    timed = with_trajectory(result, duration=4.0, samples=481)
    timed["trajectory"] = {"timing": "optimal", "rate_hz": 120.0}
    out = write_html(timed, tmp_path / "timed.html", fps=30)
    data = _embedded(out)
    assert data["timed"] is True and data["cycle_time_s"] == pytest.approx(4.0)
    assert data["timing"] == "optimal timing, samples at 120 Hz"
    assert [r["key"] for r in data["runs"]] == ["trajectory", "path", "uncoordinated"]
    run = data["runs"][0]
    assert run["timed"] is True and run["ticks"] is None
    assert run["duration"] == pytest.approx(timed["cycle_time_s"])
    assert run["frames"] == 121  # 30 keyframes per second, and one at the end
    clips = _animation(run)
    arms = load_arms(timed)
    q_traj = [np.array(e["trajectory"]["q"]) for e in timed["robots"]]
    for k, arm in enumerate(arms):
        node = data["arms"][k]["node"]
        for clip in (c for p, c in clips.items() if p.startswith(node + "/")):
            assert clip["times"][-1] == pytest.approx(timed["cycle_time_s"], abs=1e-6)
            np.testing.assert_allclose(np.diff(clip["times"]), 1 / 30, atol=1e-6)
        # keyframe f is at f / 30 s, which is trajectory sample 4 f (481 samples over 4 s)
        frames = {f: q_traj[k][4 * f] for f in (0, 7, 45, 61, 120)}
        assert _check_poses(arm, clips, node, frames) == ANIMATED * len(frames)
        # and the time is real: keyframe 45 (1.5 s) is where the lockstep rows are at
        # 1.5 / 4 of the motion, linearly interpolated
        lin = _linear_rows([a.path for a in arms], np.array([1.5]), 4.0)[k][0]
        assert _check_poses(arm, clips, node, {45: lin}) == ANIMATED
    # the lockstep replays are still there, at 1 tick = 1 s
    assert data["runs"][1]["duration"] == max(len(a.path) for a in arms) - 1


def test_trajectory_sampling_is_linear() -> None:
    """Between samples the trajectory is the straight line (what the planner certified)."""
    t = np.array([0.0, 0.3, 1.0, 1.0, 1.7, 2.0])  # a repeated time: a step is allowed
    q = np.array([0.2, 0.5, -0.4, 0.1, 0.9, 0.0])[:, None]
    res = demo_result(steps=5, wait=0)
    for entry in res["robots"]:
        entry["trajectory"] = {"t": t.tolist(), "q": np.repeat(q, 6, 1).tolist()}
    res["cycle_time_s"] = 2.0
    traj = read_trajectory(res)
    assert traj.qd == [None, None] and traj.cycle_time == 2.0
    ts = np.array([-0.5, 0.0, 0.15, 0.3, 0.65, 0.999, 1.35, 1.7, 1.85, 2.0, 2.5])
    expect = [0.2, 0.2, 0.35, 0.5, 0.05, 0.5 + 0.699 / 0.7 * -0.9, 0.5, 0.9, 0.45, 0.0, 0.0]
    np.testing.assert_allclose(traj.sample(ts)[1][:, 4], expect, atol=1e-12)


@pytest.mark.parametrize(
    "breakage, message",
    [
        ("partial", "without a trajectory"),
        ("rows", "rows for"),
        ("cycle", "cycle_time_s"),
        ("decreasing", "must not decrease"),
        ("grid", "time grid"),
        ("nan", "non-finite"),
        ("limits", "limits.velocity"),
    ],
)
def test_malformed_trajectory_is_a_planner_error(
    result: dict, tmp_path: Path, breakage: str, message: str
) -> None:
    bad = with_trajectory(result, samples=41)
    traj0, traj1 = bad["robots"][0]["trajectory"], bad["robots"][1]["trajectory"]
    if breakage == "partial":
        del bad["robots"][1]["trajectory"]
    elif breakage == "rows":
        traj0["q"] = traj0["q"][:-1]
    elif breakage == "cycle":
        bad["cycle_time_s"] = 5.0
    elif breakage == "decreasing":
        traj0["t"][3], traj0["t"][4] = traj0["t"][4], traj0["t"][3]
    elif breakage == "grid":
        traj1["t"] = (np.array(traj1["t"]) * 1.01).tolist()
    elif breakage == "nan":
        traj1["q"][2][0] = float("nan")
    else:
        bad["robots"][0]["limits"]["velocity"] = [1.0, 2.0]
    with pytest.raises(PlannerError, match=message):
        write_html(bad, tmp_path / "bad.html")
    assert not (tmp_path / "bad.html").exists()


def test_steps_per_edge_and_failed_result(result: dict, tmp_path: Path) -> None:
    failed = copy.deepcopy(result)
    failed["status"] = "failed"
    failed["failure"] = {"reason": "deadlock", "step": 3, "message": "arms <collide>"}
    failed["robots"][1]["path"] = {"q": [], "nodes": [], "length": 0.0}
    out = write_html(failed, tmp_path / "f.html", steps_per_edge=1)
    data = _embedded(out)
    run = data["runs"][0]
    assert run["frames"] == len(result["robots"][0]["path"]["q"]) and run["fps"] == 1
    assert run["moving"] == [True, False] and run["dist"] is None
    assert "failed" in run["label"]
    assert data["runs"][1]["moving"] == [True, True]
    clips = _animation(run)
    assert clips and all(p.startswith(data["arms"][0]["node"] + "/") for p in clips)
    assert data["failure"] == {"message": "arms <collide>", "step": 3}
    assert "<collide>" not in out.read_text()  # escaped inside the page
    for option, value in (("steps_per_edge", 0), ("fps", 0.0), ("max_faces", 5)):
        with pytest.raises(PlannerError, match=option):
            write_html(result, tmp_path / "x.html", **{option: value})


def test_write_html_from_file_and_cli(result: dict, tmp_path: Path, monkeypatch) -> None:
    src = tmp_path / "result-lpa.json"
    src.write_text(json.dumps(result))
    out = write_html_from_file(src)
    assert out == tmp_path / "result-lpa.html" and out.is_file()
    opened = []
    monkeypatch.setattr(viewer.webbrowser, "open", lambda url: opened.append(url) or True)
    target = tmp_path / "sub" / "v.html"
    assert view_main([str(src), "--out", str(target), "--open", "--steps-per-edge", "2"]) == 0
    assert target.is_file() and _embedded(target)["runs"][0]["fps"] == 2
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


def test_the_page_is_deterministic(result: dict, page: Path, tmp_path: Path) -> None:
    """Same result, same bytes (no time- or host-based ids in the scene)."""
    again = write_html(result, tmp_path / "again.html")
    assert again.read_bytes() == page.read_bytes()


# -- a UR5 pair: meshes from example-robot-data --------------------------------------------
def _ur5_result(steps: int = 12) -> dict:
    robots = []
    q0 = np.radians([35.0, -90, 90, -90, -90, 0])
    q1 = np.radians([-35.0, -90, 90, -90, -90, 0])
    for name, base in (("U1", pose_from_xyz_rpy([0, 0, 0], [0, 0, 0])),
                       ("U2", pose_from_xyz_rpy([0.9, 0, 0], [0, 0, np.pi]))):
        robot = load_robot("ur5", base=base)
        q = q0 + (q1 - q0) * np.linspace(0.0, 1.0, steps)[:, None]
        ee = ee_positions(robot, q)
        section = {"q": q.tolist(), "nodes": [None] * steps,
                   "length": float(np.linalg.norm(np.diff(ee, axis=0), axis=1).sum())}
        robots.append({
            "name": name, "arm": "ur5", "urdf": str(robot.urdf_path),
            "package_dirs": list(robot.package_dirs), "base": base.tolist(),
            "ee_frame": robot.ee_frame, "start": ee[0].tolist(), "goal": ee[-1].tolist(),
            "path": section, "uncoordinated": copy.deepcopy(section),
        })
    return {"format": "planner.result/1", "scenario": "ur5 pair", "algorithm": "lpa*",
            "status": "coordinated", "obstacles": [], "robots": robots}


@pytest.fixture(scope="module")
def ur5_page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_html(_ur5_result(), tmp_path_factory.mktemp("ur5") / "ur5.html")


def test_ur5_meshes_are_embedded_compactly(ur5_page: Path) -> None:
    assert ur5_page.stat().st_size < 10_000_000
    data = _embedded(ur5_page)
    objects = _objects(data)
    robot = load_robot("ur5")
    visual = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL,
                                   package_dirs=list(robot.package_dirs))
    for arm in data["arms"]:
        assert len(arm["visual"]) == 7  # base and six links, each one DAE mesh
        assert arm["source_faces"] > 90_000 and 20_000 < arm["faces"] < 7 * 8000
        for g in visual.geometryObjects:  # oracle: the mesh as Pinocchio (assimp) loaded it
            name = "base" if g.parentJoint == 0 else robot.model.names[g.parentJoint]
            v = _vertices(objects[f"{arm['node']}/{name}/visual"])
            m = g.placement.homogeneous
            ref = np.asarray(g.geometry.vertices()) @ m[:3, :3].T + m[:3, 3]
            np.testing.assert_allclose(v.min(axis=0), ref.min(axis=0), atol=4e-3)
            np.testing.assert_allclose(v.max(axis=0), ref.max(axis=0), atol=4e-3)
            tris = objects[f"{arm['node']}/{name}/visual"]["geometries"][0]["data"]["index"]
            assert tris["type"] in ("Uint16Array", "Uint32Array")
            assert len(tris["array"]) // 3 <= 8000


# -- the page's files ----------------------------------------------------------------------
ASSETS = ("viewer.html", "viewer.css", "viewer.js")


def test_page_files_are_shipped_and_well_formed() -> None:
    import fnmatch
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = project["tool"]["setuptools"]["package-data"]["planner.output"]
    for name in ASSETS:
        assert resources.files("planner.output").joinpath(name).is_file(), name
        assert any(fnmatch.fnmatch(name, g) for g in globs), f"{name} is not package data"
    template = viewer._asset("viewer.html")
    for slot in ("@@TITLE@@", "@@CSS@@", "@@DATA@@", "@@BUNDLE@@", "@@JS@@"):
        assert template.count(slot) == 1, slot
    for name, closing in (("viewer.css", "</style"), ("viewer.js", "</script")):
        text = viewer._asset(name).lower()
        assert closing not in text and "<!--" not in text and "@@" not in text, name


def test_page_is_built_from_the_shipped_files(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    css, js = viewer._asset("viewer.css"), viewer._asset("viewer.js")
    assert text.count(css) == 1 and text.count(js) == 1
    ours = _outside_bundle(text)
    assert "@@" not in ours.replace(json.dumps(_embedded(page)["scenario"]), "")


def test_slot_names_in_the_data_are_not_expanded(result: dict, tmp_path: Path) -> None:
    odd = copy.deepcopy(result)
    odd["scenario"] = "@@JS@@ & @@CSS@@ @@BUNDLE@@ </script>"
    text = write_html(odd, tmp_path / "odd.html").read_text(encoding="utf-8")
    assert text.count(viewer._asset("viewer.js")) == 1
    assert text.count(viewer._asset("viewer.css")) == 1
    assert text.count(BUNDLE) == 1
    assert _embedded(tmp_path / "odd.html")["scenario"] == odd["scenario"]
    assert "<title>ssvplan: @@JS@@ &amp; @@CSS@@ @@BUNDLE@@ &lt;/script&gt;</title>" in text


def test_missing_bundle_is_a_planner_error(result: dict, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(viewer, "_BUNDLE", "viewer/dist/no-such-bundle.js")
    viewer._bundle.cache_clear()
    try:
        with pytest.raises(PlannerError, match="bundle"):
            write_html(result, tmp_path / "x.html")
    finally:
        monkeypatch.undo()
        viewer._bundle.cache_clear()
    assert not (tmp_path / "x.html").exists()


# -- the JavaScript's syntax (Node.js) -------------------------------------------------------
def _need_node() -> None:
    if node_command():
        return
    if os.environ.get("CI"):
        pytest.fail(f"{NODE_MISSING}; in CI it must be there")
    pytest.skip(NODE_MISSING)


def _inline_scripts(text: str) -> list[str]:
    """The JavaScript of every ``<script>`` element without attributes (ours)."""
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
    # and the JSON data and meshcat's bundle
    assert len(re.findall(r"<script\b", text)) == 4
    for i, source in enumerate(scripts):
        error = check_script(source, f"{page.name}:script{i}")
        assert error is None, error
    m = re.search(r'<script id="meshcat-bundle">(.*?)</script>', text, re.S)
    assert m and BUNDLE in m.group(1) and "MeshCat" in m.group(1)


def test_bundle_compiles() -> None:
    """meshcat's bundle (not ours, but what the browser runs first) is a classic script."""
    _need_node()
    error = check_script(BUNDLE, "main.min.js")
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
        "stray token": js.replace("function show() {", "function show() { var = ;", 1),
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
        "--enable-unsafe-swiftshader",  # WebGL in software (trusted local test pages)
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
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=False)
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


def _status(html: str) -> dict[str, str]:
    m = re.search(r'<div id="ssvplan-status"([^>]*)>', html)
    assert m, html[-2000:]
    return dict(re.findall(r'data-([a-z-]+)="([^"]*)"', m.group(1)))


def _hue_pixels(rgb: np.ndarray, colour: str) -> int:
    """Pixels of the arm's hue (lit or shaded): blue or orange, saturated, not grey."""
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    if colour == "blue":
        return int(np.sum((b > r + 60) & (b > g + 20)))
    return int(np.sum((r > b + 90) & (r > g + 30) & (g > b)))


def test_page_draws_in_chromium(page: Path, tmp_path: Path) -> None:
    import matplotlib.image as mpimg

    shot = tmp_path / "shot.png"
    proc = _run_chromium([f"--screenshot={shot}"], tmp_path, page.as_uri() + "#pause")
    assert shot.is_file(), f"no screenshot: {proc.stderr[-2000:]}"
    assert not _js_errors(proc.stderr), _js_errors(proc.stderr)
    img = mpimg.imread(shot)
    rgb = (img[..., :3] * 255).round().astype(int)
    assert rgb.shape[:2] == (700, 900)
    # WebGL really drew the arms: their colours (blue "left", orange "right", lit by
    # meshcat's lights) cover a good part of the picture
    for colour in ("blue", "orange"):
        n = _hue_pixels(rgb, colour)
        assert n > 3000, f"arm colour {colour} in only {n} pixels"

    dom = _run_chromium(["--dump-dom"], tmp_path, page.as_uri())
    html = dom.stdout
    title = _title(html)
    assert "SSVPLAN-JS-ERROR" not in title, title
    assert not _js_errors(dom.stderr), _js_errors(dom.stderr)
    status = _status(html)
    data = _embedded(page)
    assert status["ready"] == "true"
    assert int(status["scene-objects"]) == data["objects"] >= 2 * (6 + 6 + 2) + 3 + 1
    assert int(status["frames"]) == data["runs"][0]["frames"]
    assert float(status["duration"]) == data["runs"][0]["duration"]
    assert status["run"] == "path"
    assert status["network"] == "0"  # nothing fetched over the network
    assert re.search(r'<span id="clock">t = [0-9.]+ s / 44\.00 s \(44 ticks\)</span>', html)
    assert "nominal time: 1 tick = 1 s" in html and "No trajectory in this result" in html


def test_uncoordinated_replay_shows_the_collision(
    result: dict, page: Path, tmp_path: Path
) -> None:
    data = _embedded(page)
    run = data["runs"][1]
    worst = int(np.argmin(run["dist"]))
    proc = _run_chromium(["--dump-dom"], tmp_path, f"{page.as_uri()}#run=1&frame={worst}&pause")
    assert "SSVPLAN-JS-ERROR" not in _title(proc.stdout)
    m = re.search(r"min arm-arm (-?\d+) mm", proc.stdout)
    assert m, proc.stdout[-2000:]
    assert int(m.group(1)) == round(run["dist"][worst] * data["unit"] * 1000)
    assert "collision" in proc.stdout
    status = _status(proc.stdout)
    assert status["run"] == "uncoordinated"
    t = worst / run["fps"]
    assert f'<span id="clock">t = {t:.2f} s / ' in proc.stdout
    # what three.js's animation mixer made of the keyframes: the probed joint of arm 0
    # is where Pinocchio puts it at that frame of the lockstep motion
    arms = load_arms(result)
    arm = arms[0]
    q = lockstep_motion([a.uncoordinated for a in arms], SPE)[0][worst]
    j = _joint_index(arm.robot, data["arms"][0]["probe"])
    probe = np.array([float(v) for v in status["probe"].split(",")])
    np.testing.assert_allclose(probe, _pinocchio_joint_pose(arm.robot, q, j)[:3, 3], atol=2e-5)


def test_trajectory_page_in_chromium(result: dict, tmp_path: Path) -> None:
    out = write_html(with_trajectory(result, duration=4.0), tmp_path / "timed.html")
    proc = _run_chromium(["--dump-dom"], tmp_path, out.as_uri() + "#t=1.5&pause&capsules")
    assert "SSVPLAN-JS-ERROR" not in _title(proc.stdout), _title(proc.stdout)
    assert not _js_errors(proc.stderr), _js_errors(proc.stderr)
    status = _status(proc.stdout)
    assert status["ready"] == "true" and status["run"] == "trajectory"
    assert float(status["duration"]) == pytest.approx(4.0)
    assert '<span id="clock">t = 1.50 s / 4.00 s</span>' in proc.stdout
    assert "real time (trajectory)" in proc.stdout and "cycle time 4.000 s" in proc.stdout
    assert status["capsules"] == "true" and status["meshes"] == "true"


def test_ur5_page_draws_in_chromium(ur5_page: Path, tmp_path: Path) -> None:
    proc = _run_chromium(["--dump-dom"], tmp_path, ur5_page.as_uri() + "#pause")
    assert "SSVPLAN-JS-ERROR" not in _title(proc.stdout), _title(proc.stdout)
    assert not _js_errors(proc.stderr), _js_errors(proc.stderr)
    status = _status(proc.stdout)
    assert status["ready"] == "true"
    assert int(status["scene-objects"]) == _embedded(ur5_page)["objects"]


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


def test_lockstep_motion_is_what_the_page_replays(result: dict, page: Path) -> None:
    """The keyframes of a lockstep replay are planner.output.replay.lockstep_motion's."""
    data = _embedded(page)
    arms = load_arms(result)
    motion = lockstep_motion([a.path for a in arms], SPE)
    clips = _animation(data["runs"][0])
    f = len(motion[1]) // 3 + 1
    for k, arm in enumerate(arms):
        assert _check_poses(arm, clips, data["arms"][k]["node"], {f: motion[k][f]}) == ANIMATED
