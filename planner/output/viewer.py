"""A self-contained HTML replay of a planner result: all arms moving together.

:func:`write_html` writes ONE file that opens offline (no network, no CDN, no
external fonts): a ``<canvas>`` 3-D view drawn by a small renderer in inline
JavaScript (perspective projection, drag to orbit, shift/right-drag to pan,
wheel to zoom), a play/pause button, a time slider over the lockstep steps
(``steps_per_edge`` interpolated frames per step), end-effector trails, a
legend with the arm names and the status, and a strip of the minimum arm-arm
distance over time. Both replays are embedded when the result has them: the
coordinated paths and the uncoordinated ones (to see the collisions that the
coordination removed).

Everything geometric is computed here in Python (capsule end points of every
arm at every frame, end-effector trails, per-frame minimum distance) and
embedded as JSON in integer units of 0.1 mm; the page only projects and
paints. After its first draw the page sets
``window.ssvplanViewer = {frames, ready: true, drawnSegments}`` and writes the
same into ``#ssvplan-status`` (attribute ``data-drawn-segments``); a
JavaScript error puts ``SSVPLAN-JS-ERROR`` into the document title, so a
headless browser can check that the page really drew.

:func:`view_main` is the ``ssvplan view RESULT.json [--out FILE.html]
[--open]`` command.
"""

from __future__ import annotations

import argparse
import html
import json
import math
import webbrowser
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import PlannerError
from planner.output.figures import (
    Arm,
    _capsule_set_distance,
    ee_positions,
    load_arms,
)
from planner.results import check_result, clearance_of, read_result

__all__ = ["demo_result", "view_main", "write_html", "write_html_from_file"]

#: Units of the embedded integers [m] (0.1 mm).
_UNIT = 1e-4

#: Replays shown by the page: result key -> label.
_RUNS = (("path", "coordinated"), ("uncoordinated", "uncoordinated"))


def _ints(values: np.ndarray) -> list[int]:
    """Values [m] as a flat list of integers in units of 0.1 mm."""
    return np.rint(np.asarray(values, dtype=float).reshape(-1) / _UNIT).astype(np.int64).tolist()


def _interpolate(q: np.ndarray, frames: int, steps_per_edge: int) -> np.ndarray:
    """Configurations at every frame of a lockstep replay, (frames, nq) [rad].

    Frame f is at lockstep time ``f / steps_per_edge``; an arm whose path is
    shorter waits at its last configuration.
    """
    s = np.arange(frames) / steps_per_edge
    n = len(q)
    i0 = np.minimum(np.floor(s).astype(int), n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    w = np.where(i0 < n - 1, s - np.floor(s), 0.0)[:, None]
    return (1.0 - w) * q[i0] + w * q[i1]


def _run_data(arms: list[Arm], key: str, label: str, steps_per_edge: int) -> dict[str, Any] | None:
    """The frames of one replay (coordinated or uncoordinated), or None if it has no path."""
    paths = [arm.steps(key) for arm in arms]
    steps = max((len(p) for p in paths), default=0)
    if steps == 0:
        return None
    frames = (steps - 1) * steps_per_edge + 1
    seg_out, ee_out, caps = [], [], []
    for arm, q in zip(arms, paths, strict=True):
        if len(q) == 0:
            seg_out.append([])
            ee_out.append([])
            caps.append(None)
            continue
        qf = _interpolate(q, frames, steps_per_edge)
        seg, rad = arm.robot.capsules_in_world(qf)
        caps.append((seg, np.asarray(rad, dtype=float)))
        seg_out.append(_ints(seg))
        ee_out.append(_ints(ee_positions(arm.robot, qf)))
    dist = np.full(frames, np.inf)
    have = [i for i, c in enumerate(caps) if c is not None]
    for n, i in enumerate(have):
        for j in have[n + 1 :]:
            dist = np.minimum(dist, _capsule_set_distance(*caps[i], *caps[j]))
    return {
        "key": key,
        "label": label,
        "steps": steps,
        "frames": frames,
        "lengths": [len(p) for p in paths],
        "seg": seg_out,
        "ee": ee_out,
        "dist": _ints(dist) if len(have) >= 2 else None,
        "_points": [c[0].reshape(-1, 3) for c in caps if c is not None],
    }


def _box_faces(ob: dict[str, Any]) -> list[list[float]]:
    """Faces of the bounding block of a rounded plate: 6 quads of 3-D points [m]."""
    c = np.asarray(ob["center"], float).reshape(3)
    rot = np.asarray(ob["rotation"], float).reshape(3, 3)
    hx, hy = (float(v) for v in np.asarray(ob["half_extents"], float).reshape(2))
    r = float(ob["radius"])
    ext = np.array([hx + r, hy + r, max(r, 1e-4)])
    corner = {}
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                corner[sx, sy, sz] = c + rot @ (ext * np.array([sx, sy, sz]))
    faces = []
    for axis in range(3):
        for sign in (-1, 1):
            quad = []
            for u, v in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                idx = [0, 0, 0]
                idx[axis] = sign
                others = [a for a in range(3) if a != axis]
                idx[others[0]], idx[others[1]] = u, v
                quad.append(corner[tuple(idx)])
            faces.append(_ints(np.array(quad)))
    return faces


def _obstacle_data(
    obstacles: list[dict[str, Any]],
) -> tuple[list[dict[str, Any]], list[np.ndarray]]:
    """Obstacles for the page and their extreme points (for the camera) [m]."""
    out, pts = [], []
    for i, ob in enumerate(obstacles):
        name = str(ob.get("name", f"obstacle{i}"))
        r = float(ob["radius"])
        if ob["shape"] == "sphere":
            c = np.asarray(ob["center"], float).reshape(3)
            out.append({"type": "sphere", "name": name, "c": _ints(c), "r": _ints(r)[0]})
            pts += [c - r, c + r]
        elif ob["shape"] == "capsule":
            a, b = (np.asarray(ob[k], float).reshape(3) for k in ("a", "b"))
            out.append(
                {"type": "capsule", "name": name, "a": _ints(a), "b": _ints(b), "r": _ints(r)[0]}
            )
            pts += [a - r, a + r, b - r, b + r]
        else:
            faces = _box_faces(ob)
            out.append(
                {
                    "type": "box",
                    "name": name,
                    "faces": faces,
                    "c": _ints(np.asarray(ob["center"], float)),
                }
            )
            pts += [np.array(f).reshape(-1, 3) * _UNIT for f in faces]
    return out, pts


#: Known metrics of the planner (Table II) shown in the legend: key -> (label, format).
_METRICS = {
    "replanning_episodes": ("episodes", "{:d}"),
    "nodes_searched_total": ("nodes searched", "{:d}"),
    "cspace_nodes": ("Cspace nodes", "{:d}"),
    "deviation_mm": ("deviation", "{:.1f} mm"),
}


def _metric_items(metrics: object) -> list[list[str]]:
    """A few metrics of an arm as (label, value) text pairs for the legend."""
    if not isinstance(metrics, dict):
        return []
    items = []
    for key, (label, fmt) in _METRICS.items():
        v = metrics.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            try:
                items.append([label, fmt.format(v)])
            except (ValueError, TypeError):
                items.append([label, f"{v:.4g}"])
    if items:
        return items
    for k, v in metrics.items():  # unknown metrics: the first few scalars
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            continue
        items.append([str(k), (f"{v:.4g}" if isinstance(v, float) else str(v))[:40]])
        if len(items) == 4:
            break
    return items


def _failure(result: dict[str, Any]) -> dict[str, Any] | None:
    """The ``failure`` section of a failed result, reduced to message and step."""
    f = result.get("failure")
    if not isinstance(f, dict):
        return None
    step = f.get("step")
    return {
        "message": str(f.get("message") or f.get("reason") or "failed"),
        "step": step if isinstance(step, int) and not isinstance(step, bool) else None,
    }


def _page_data(result: dict[str, Any], steps_per_edge: int) -> dict[str, Any]:
    """Everything the page draws, as JSON-ready data."""
    arms = load_arms(result)
    labels = dict(_RUNS)
    if result.get("status") == "failed":
        labels["path"] = "last replanned (failed)"
    runs = [r for key in labels if (r := _run_data(arms, key, labels[key], steps_per_edge))]
    obstacles, pts = _obstacle_data(result.get("obstacles", []))
    for run in runs:
        pts += run.pop("_points")
    arm_data = []
    for arm in arms:
        radii = arm.robot.capsule_radii
        entry = arm.entry
        info = {}
        for key in ("path", "uncoordinated"):
            sec = entry.get(key)
            if isinstance(sec, dict) and isinstance(sec.get("length"), (int, float)):
                info[key] = round(float(sec["length"]) * 1e3, 1)
        arm_data.append(
            {
                "name": arm.name,
                "colour": arm.colour,
                "radii": _ints(radii),
                "start": None if arm.start is None else _ints(arm.start),
                "goal": None if arm.goal is None else _ints(arm.goal),
                "length_mm": info,
                "metrics": _metric_items(entry.get("metrics")),
            }
        )
        for p in (arm.start, arm.goal):
            if p is not None:
                pts.append(p[None])
        if not any(len(arm.steps(k)) for k, _ in _RUNS):
            pts.append(arm.robot.base[:3, 3][None])
    allp = (
        np.concatenate([np.asarray(p, float).reshape(-1, 3) for p in pts])
        if pts
        else np.zeros((1, 3))
    )
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.3)
    clearance = clearance_of(result)
    return {
        "format": "ssvplan.viewer/1",
        "scenario": str(result.get("scenario", "")),
        "algorithm": str(result.get("algorithm", "")),
        "status": str(result.get("status", "")),
        "failure": _failure(result),
        "clearance_mm": None if clearance is None else round(clearance * 1e3, 1),
        "unit": _UNIT,
        "steps_per_edge": steps_per_edge,
        "arms": arm_data,
        "runs": runs,
        "default_run": 0,
        "obstacles": obstacles,
        "bounds": {
            "center": [round(float(v), 4) for v in centre],
            "radius": round(radius, 4),
            "floor": round(min(0.0, float(lo[2])), 4),
            "lo": [round(float(v), 4) for v in lo],
            "hi": [round(float(v), 4) for v in hi],
        },
    }


def write_html(result: dict[str, Any], path: Path, *, steps_per_edge: int = 4) -> Path:
    """Write the self-contained HTML replay of a result.

    Args:
        result: A ``planner.result/1`` dictionary.
        path: The HTML file to write (its folder is created if missing).
        steps_per_edge: Interpolated frames per lockstep step (>= 1).

    Returns:
        The file written.

    Raises:
        PlannerError: The result is malformed, an arm cannot be loaded, or
            ``steps_per_edge`` < 1.
    """
    if not isinstance(steps_per_edge, int) or steps_per_edge < 1:
        raise PlannerError(f"steps_per_edge must be a positive integer, got {steps_per_edge!r}")
    check_result(result)
    data = _page_data(result, steps_per_edge)
    blob = json.dumps(data, separators=(",", ":"), allow_nan=False)
    blob = blob.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    title = "ssvplan: " + (data["scenario"] or "result")
    page = (
        _TEMPLATE.replace("@@TITLE@@", html.escape(title))
        .replace("@@CSS@@", _CSS)
        .replace("@@DATA@@", blob)
        .replace("@@JS@@", _JS)
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path


def write_html_from_file(
    result_json: Path, out: Path | None = None, *, steps_per_edge: int = 4
) -> Path:
    """Write the HTML replay of a result file.

    Args:
        result_json: A ``result-*.json`` file of the planner.
        out: The HTML file (default: ``result_json`` with suffix ``.html``).
        steps_per_edge: Interpolated frames per lockstep step.

    Returns:
        The file written.

    Raises:
        PlannerError: Missing file, not a ``planner.result/1`` file, or an arm
            that cannot be loaded.
    """
    result_json = Path(result_json)
    result = read_result(result_json)
    out = result_json.with_suffix(".html") if out is None else Path(out)
    return write_html(result, out, steps_per_edge=steps_per_edge)


def view_main(argv: list[str] | None = None) -> int:
    """``ssvplan view RESULT.json [--out FILE.html] [--open]``: write (and open) the replay.

    Args:
        argv: Arguments after ``view`` (None: ``sys.argv[1:]``, as argparse does).

    Returns:
        The exit status (0).

    Raises:
        PlannerError: Missing or invalid result file.
    """
    parser = argparse.ArgumentParser(
        prog="ssvplan view",
        description="Write a self-contained HTML replay of a planner result "
        "(all arms moving together; opens offline in any browser).",
    )
    parser.add_argument(
        "result", metavar="RESULT.json", type=Path, help="result file of the planner"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="HTML file to write (default: RESULT.html beside the JSON file)",
    )
    parser.add_argument("--open", action="store_true", help="open the page in the web browser")
    parser.add_argument(
        "--steps-per-edge",
        type=int,
        default=4,
        metavar="N",
        help="interpolated frames per lockstep step (default 4)",
    )
    args = parser.parse_args(None if argv is None else list(argv))
    out = write_html_from_file(args.result, args.out, steps_per_edge=args.steps_per_edge)
    print(out)
    if args.open:
        webbrowser.open(out.resolve().as_uri())
    return 0


# -- a synthetic result (demos and tests) ------------------------------------------------
def demo_result(steps: int = 25, wait: int = 20) -> dict[str, Any]:
    """A small synthetic ``planner.result/1`` of two ``six_axis_arm`` arms 1.2 m apart.

    Arm ``left`` sweeps from +y to -y in front of it, arm ``right`` from -y to
    +y; replayed together (``uncoordinated``) they collide in the middle. In
    the coordinated paths ``right`` first waits ``wait`` steps, then sweeps
    with its upper arm raised. The scene has a sphere, a capsule and a
    rectangle obstacle. Paths are joint interpolations, so this is test and
    demo data, not a planner's output.

    Args:
        steps: Steps of each uncoordinated path.
        wait: Steps that ``right`` waits in the coordinated replay.

    Returns:
        The result dictionary (JSON-ready).
    """
    from robots import load_robot, pose_from_xyz_rpy

    q0 = np.array([1.45, 0.8, -1.0, 0.0, 0.9, 0.0])
    q1 = q0 * np.array([-1.0, 1, 1, 1, 1, 1])
    t = np.linspace(0.0, 1.0, steps)[:, None]
    sweep = q0 + (q1 - q0) * t
    raised = sweep + np.sin(np.pi * t) * np.array([0.0, 0.6, 0.6, 0.0, 0.0, 0.0])
    bases = {
        "left": pose_from_xyz_rpy([0.0, 0.0, 0.45], [math.pi, 0.0, 0.0]),
        "right": pose_from_xyz_rpy([1.2, 0.0, 0.45], [math.pi, 0.0, math.pi]),
    }
    paths = {"left": sweep, "right": np.vstack([np.repeat(q0[None], wait, axis=0), raised])}
    robots = []
    for name, base in bases.items():
        robot = load_robot("six_axis_arm", base=base)
        entry: dict[str, Any] = {
            "name": name,
            "urdf": str(robot.urdf_path),
            "package_dirs": list(robot.package_dirs),
            "base": base.tolist(),
            "ee_frame": robot.ee_frame,
            "start": robot.ee_position(q0).tolist(),
            "goal": robot.ee_position(q1).tolist(),
        }
        for key, q in (("path", paths[name]), ("uncoordinated", sweep)):
            ee = ee_positions(robot, q)
            entry[key] = {
                "q": q.tolist(),
                "nodes": [None] * len(q),
                "length": float(np.linalg.norm(np.diff(ee, axis=0), axis=1).sum()),
            }
        entry["metrics"] = {"steps": len(paths[name]), "waits": wait if name == "right" else 0}
        robots.append(entry)
    plate_rot = np.eye(3)
    return {
        "format": "planner.result/1",
        "scenario": "demo: two arms crossing",
        "algorithm": "lpa*",
        "status": "coordinated",
        "planner": {"clearance": 0.05},
        "obstacles": [
            {"name": "ball", "shape": "sphere", "center": [0.6, 0.0, 0.25], "radius": 0.2},
            {
                "name": "pole",
                "shape": "capsule",
                "a": [0.6, 1.35, 0.0],
                "b": [0.6, 1.35, 1.0],
                "radius": 0.05,
            },
            {
                "name": "table",
                "shape": "rectangle",
                "center": [0.6, -1.05, 0.7],
                "rotation": plate_rot.tolist(),
                "half_extents": [0.3, 0.2],
                "radius": 0.03,
            },
        ],
        "robots": robots,
        "timing": {"total_s": 0.0},
    }


# -- the page ----------------------------------------------------------------------------
_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@@TITLE@@</title>
<style>@@CSS@@</style>
<script>
window.ssvplanErrors = [];
window.onerror = function (msg, src, line, col) {
  var text = String(msg) + ' (line ' + line + ':' + col + ')';
  window.ssvplanErrors.push(text);
  document.title = 'SSVPLAN-JS-ERROR: ' + text;
  var el = document.getElementById('ssvplan-error');
  if (el) { el.textContent = 'JavaScript error: ' + text; el.style.display = 'block'; }
  return false;
};
</script>
</head>
<body>
<canvas id="view"></canvas>
<div id="legend" class="panel"></div>
<div id="readout" class="panel"></div>
<div id="ssvplan-error"></div>
<div id="bar" class="panel">
  <button id="play" type="button" title="play / pause (space)">&#9654;</button>
  <input id="slider" type="range" min="0" max="0" value="0" step="1" aria-label="time">
  <span id="stepinfo"></span>
  <select id="speed" title="playback speed">
    <option value="0.25">0.25&times;</option><option value="0.5">0.5&times;</option>
    <option value="1" selected>1&times;</option><option value="2">2&times;</option>
    <option value="4">4&times;</option>
  </select>
  <select id="run" title="which paths to replay"></select>
  <label title="end-effector trails"><input id="trails" type="checkbox" checked> trails</label>
  <button id="reset" type="button" title="reset the camera (double-click the view)">view</button>
  <canvas id="spark" width="10" height="10" title="minimum arm-arm distance over time"></canvas>
</div>
<div id="ssvplan-status" data-drawn-segments="0" data-ready="false">loading</div>
<script type="application/json" id="ssvplan-data">@@DATA@@</script>
<script>@@JS@@</script>
</body>
</html>
"""

_CSS = """
html, body { margin: 0; padding: 0; height: 100%; overflow: hidden; background: #f3f4f6;
  font: 13px/1.35 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
  color: #1f2937; }
#view { position: absolute; left: 0; top: 0; width: 100%; height: 100%; display: block;
  cursor: grab; touch-action: none; }
#view.dragging { cursor: grabbing; }
.panel { position: absolute; background: rgba(255, 255, 255, 0.86); border: 1px solid #d1d5db;
  border-radius: 6px; box-shadow: 0 1px 3px rgba(0, 0, 0, 0.08); }
#legend { left: 10px; top: 10px; padding: 8px 10px; max-width: 300px; }
#legend h1 { font-size: 14px; margin: 0 0 4px 0; }
#legend .sub { color: #4b5563; margin-bottom: 6px; }
#legend .arm { display: flex; align-items: baseline; gap: 6px; margin: 2px 0; }
#legend .sw { width: 12px; height: 12px; border-radius: 3px; flex: none;
  transform: translateY(1px); }
#legend .small { color: #6b7280; font-size: 11px; }
#legend .fail { color: #991b1b; font-size: 12px; margin: 2px 0 6px 0; }
.badge { display: inline-block; padding: 0 6px; border-radius: 8px; color: #fff; font-size: 12px; }
.badge.ok { background: #15803d; }
.badge.bad { background: #b91c1c; }
.badge.other { background: #6b7280; }
#readout { right: 10px; top: 10px; padding: 8px 10px; text-align: right; min-width: 180px; }
#readout .dist { font-size: 15px; font-weight: 600; }
#readout .coll { color: #b91c1c; }
#bar { left: 10px; right: 10px; bottom: 10px; padding: 6px 8px; display: flex; flex-wrap: wrap;
  align-items: center; gap: 8px; }
#bar button { min-width: 34px; height: 28px; border: 1px solid #9ca3af; background: #fff;
  border-radius: 5px; cursor: pointer; font-size: 14px; }
#slider { flex: 1 1 260px; min-width: 120px; }
#stepinfo { font-variant-numeric: tabular-nums; min-width: 120px; }
#spark { flex: 1 1 100%; height: 38px; width: 100%; }
#ssvplan-error { display: none; position: absolute; left: 50%; top: 10px;
  transform: translateX(-50%); background: #fee2e2; color: #991b1b;
  border: 1px solid #fca5a5; padding: 6px 10px; border-radius: 6px; }
#ssvplan-status { position: absolute; left: -10000px; top: 0; }
"""

_JS = r"""
(function () {
  'use strict';
  var D = JSON.parse(document.getElementById('ssvplan-data').textContent);
  var U = D.unit;
  var $ = function (id) { return document.getElementById(id); };
  var canvas = $('view'), ctx = canvas.getContext('2d');
  var spark = $('spark'), sctx = spark.getContext('2d');
  var slider = $('slider'), playBtn = $('play'), runSel = $('run');
  var speedSel = $('speed'), trailsBox = $('trails');
  var STEPS_PER_SECOND = 4;

  // ---- state (the URL hash may set run=N, frame=N, pause) ----
  var hash = {};
  location.hash.replace(/^#/, '').split('&').forEach(function (kv) {
    var p = kv.split('=');
    if (p[0]) hash[p[0]] = p.length > 1 ? decodeURIComponent(p[1]) : '1';
  });
  var runIndex = Math.min(Number(hash.run) || D.default_run || 0, Math.max(D.runs.length - 1, 0));
  var frame = 0, playing = D.runs.length > 0 && !hash.pause, speed = 1, hold = 0;
  var lastTime = null, dirty = true, firstDrawn = false;
  var W = 1, H = 1, DPR = 1;
  var B = D.bounds;
  var cam = {};
  function resetCamera() {
    cam.az = -1.05; cam.el = 0.42; cam.fov = 40 * Math.PI / 180;
    cam.target = [B.center[0], B.center[1], B.center[2]];
    cam.dist = B.radius / Math.sin(cam.fov / 2) * 1.05;
    dirty = true;
  }
  resetCamera();
  function run() { return D.runs[runIndex] || null; }
  function nFrames() { var r = run(); return r ? r.frames : 1; }

  // ---- colours ----
  function hexRgb(h) {
    var v = parseInt(h.slice(1), 16);
    return [(v >> 16) & 255, (v >> 8) & 255, v & 255];
  }
  function rgb(c, a) {
    var s = Math.round(c[0]) + ',' + Math.round(c[1]) + ',' + Math.round(c[2]);
    return a === undefined ? 'rgb(' + s + ')' : 'rgba(' + s + ',' + a + ')';
  }
  function mix(c, d, t) {
    return [c[0] + (d[0] - c[0]) * t, c[1] + (d[1] - c[1]) * t, c[2] + (d[2] - c[2]) * t];
  }
  var WHITE = [255, 255, 255], BLACK = [0, 0, 0], OBST = [138, 148, 166];
  var armRgb = D.arms.map(function (a) { return hexRgb(a.colour); });

  // ---- camera: orbit about a target, z up, perspective ----
  var eye, fwd, right, up, focal, NEAR = 0.02;
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }
  function norm(a) { var n = Math.sqrt(dot(a, a)) || 1; return [a[0] / n, a[1] / n, a[2] / n]; }
  function setupCamera() {
    var ce = Math.cos(cam.el), se = Math.sin(cam.el);
    var back = [ce * Math.cos(cam.az), ce * Math.sin(cam.az), se];
    eye = [0, 1, 2].map(function (i) { return cam.target[i] + cam.dist * back[i]; });
    fwd = [-back[0], -back[1], -back[2]];
    right = norm(cross(fwd, [0, 0, 1]));
    up = cross(right, fwd);
    focal = (Math.min(W, H) / 2) / Math.tan(cam.fov / 2);
  }
  function project(p) {
    var d = sub(p, eye), z = dot(d, fwd), zz = Math.max(z, NEAR);
    return [W / 2 + focal * dot(d, right) / zz, H / 2 - focal * dot(d, up) / zz, z];
  }
  function pt(arr, i) { return [arr[i] * U, arr[i + 1] * U, arr[i + 2] * U]; }
  function onFloor(p) { return [p[0], p[1], B.floor]; }

  // ---- primitives, painted far to near ----
  var prims = [];
  function addCapsule(a, b, r, colour) {
    var pa = project(a), pb = project(b);
    if (pa[2] < NEAR || pb[2] < NEAR) return;
    prims.push({ kind: 'cap', z: (pa[2] + pb[2]) / 2, a: pa, b: pb, r: r, c: colour });
  }
  function addSphere(c, r, colour) {
    var p = project(c);
    if (p[2] < NEAR) return;
    prims.push({ kind: 'sph', z: p[2], p: p, r: r, c: colour });
  }
  function addPoly(points, colour, alpha) {
    var ps = points.map(project), z = 0;
    for (var i = 0; i < ps.length; i++) { if (ps[i][2] < NEAR) return; z += ps[i][2]; }
    var n = norm(cross(sub(points[1], points[0]), sub(points[2], points[0])));
    var k = Math.abs(dot(n, norm([-0.4, -0.5, 0.77])));
    prims.push({ kind: 'poly', z: z / ps.length, ps: ps, c: mix(colour, WHITE, 0.3 * k),
                 alpha: alpha });
  }
  function strokeSeg(a, b, width, style, ox, oy) {
    var dx = b[0] - a[0], dy = b[1] - a[1];
    ctx.beginPath();
    if (dx * dx + dy * dy < 0.25) {
      ctx.fillStyle = style;
      ctx.arc(a[0] + ox, a[1] + oy, width / 2, 0, 2 * Math.PI);
      ctx.fill();
    } else {
      ctx.strokeStyle = style; ctx.lineWidth = width;
      ctx.moveTo(a[0] + ox, a[1] + oy); ctx.lineTo(b[0] + ox, b[1] + oy);
      ctx.stroke();
    }
  }
  function drawCapsule(q) {
    var w = Math.max(2 * q.r * focal / Math.max((q.a[2] + q.b[2]) / 2, NEAR), 0.3), c = q.c;
    ctx.lineCap = 'round';
    strokeSeg(q.a, q.b, w + 2, rgb(mix(c, BLACK, 0.45)), 0, 0);
    strokeSeg(q.a, q.b, w, rgb(c), 0, 0);
    strokeSeg(q.a, q.b, w * 0.55, rgb(mix(c, WHITE, 0.18)), -w * 0.1, -w * 0.1);
    strokeSeg(q.a, q.b, w * 0.22, rgb(mix(c, WHITE, 0.5)), -w * 0.2, -w * 0.2);
  }
  function drawSphere(q) {
    var x = q.p[0], y = q.p[1], rr = q.r * focal / Math.max(q.p[2], NEAR);
    var g = ctx.createRadialGradient(x - rr * 0.35, y - rr * 0.35, rr * 0.1, x, y, rr);
    g.addColorStop(0, rgb(mix(q.c, WHITE, 0.55), 0.9));
    g.addColorStop(1, rgb(mix(q.c, BLACK, 0.25), 0.85));
    ctx.fillStyle = g;
    ctx.beginPath(); ctx.arc(x, y, rr, 0, 2 * Math.PI); ctx.fill();
    ctx.strokeStyle = rgb(mix(q.c, BLACK, 0.4), 0.8); ctx.lineWidth = 1; ctx.stroke();
  }
  function drawPoly(q) {
    ctx.beginPath();
    ctx.moveTo(q.ps[0][0], q.ps[0][1]);
    for (var i = 1; i < q.ps.length; i++) ctx.lineTo(q.ps[i][0], q.ps[i][1]);
    ctx.closePath();
    ctx.fillStyle = rgb(q.c, q.alpha); ctx.fill();
    ctx.strokeStyle = rgb(mix(q.c, BLACK, 0.45), 0.9); ctx.lineWidth = 1; ctx.stroke();
  }

  // ---- floor, axes and shadows ----
  function line3(a, b, style, width) {
    var pa = project(a), pb = project(b);
    if (pa[2] < NEAR || pb[2] < NEAR) return;
    ctx.strokeStyle = style; ctx.lineWidth = width;
    ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); ctx.stroke();
  }
  function drawFloor() {
    var z = B.floor, span = Math.max(B.hi[0] - B.lo[0], B.hi[1] - B.lo[1]) * 0.6 + 0.4;
    var step = span > 3 ? 0.5 : 0.25, n = Math.ceil(span / step);
    var cx = Math.round(B.center[0] / step) * step, cy = Math.round(B.center[1] / step) * step;
    ctx.lineCap = 'butt';
    for (var i = -n; i <= n; i++) {
      var x = cx + i * step, y = cy + i * step;
      var mx = Math.abs(x - Math.round(x)) < 1e-6, my = Math.abs(y - Math.round(y)) < 1e-6;
      line3([x, cy - n * step, z], [x, cy + n * step, z], mx ? '#c3c8d2' : '#dde0e6', 1);
      line3([cx - n * step, y, z], [cx + n * step, y, z], my ? '#c3c8d2' : '#dde0e6', 1);
    }
    var L = 0.3, o = [0, 0, z], axes = [[[L, 0, z], '#dc2626', 'x'], [[0, L, z], '#16a34a', 'y'],
                                       [[0, 0, z + L], '#2563eb', 'z']];
    ctx.lineCap = 'round';
    ctx.font = '11px system-ui, sans-serif'; ctx.textAlign = 'center';
    ctx.textBaseline = 'middle';
    axes.forEach(function (a) {
      line3(o, a[0], a[1], 2.5);
      var p = project([a[0][0] * 1.15, a[0][1] * 1.15, z + (a[0][2] - z) * 1.15]);
      if (p[2] > NEAR) { ctx.fillStyle = a[1]; ctx.fillText(a[2], p[0], p[1]); }
    });
  }
  function drawShadows(r, f) {
    var style = 'rgba(30,40,60,0.10)';
    ctx.lineCap = 'round';
    function cap(a, b, rad) {
      if (a[2] < B.floor && b[2] < B.floor) return;
      var pa = project(onFloor(a)), pb = project(onFloor(b));
      if (pa[2] < NEAR || pb[2] < NEAR) return;
      strokeSeg(pa, pb, 2 * rad * focal / ((pa[2] + pb[2]) / 2), style, 0, 0);
    }
    D.obstacles.forEach(function (o) {
      if (o.type === 'sphere') cap(pt(o.c, 0), pt(o.c, 0), o.r * U);
      else if (o.type === 'capsule') cap(pt(o.a, 0), pt(o.b, 0), o.r * U);
      else {
        var f0 = o.faces[4];
        var ps = [0, 3, 6, 9].map(function (i) { return project(onFloor(pt(f0, i))); });
        ctx.beginPath(); ctx.moveTo(ps[0][0], ps[0][1]);
        for (var i = 1; i < 4; i++) ctx.lineTo(ps[i][0], ps[i][1]);
        ctx.closePath(); ctx.fillStyle = style; ctx.fill();
      }
    });
    if (!r) return;
    D.arms.forEach(function (arm, k) {
      var seg = r.seg[k];
      if (!seg || !seg.length) return;
      var K = arm.radii.length, base = f * K * 6;
      for (var j = 0; j < K; j++) {
        cap(pt(seg, base + j * 6), pt(seg, base + j * 6 + 3), arm.radii[j] * U);
      }
    });
  }
  function frameIndex() { return Math.max(0, Math.min(nFrames() - 1, Math.round(frame))); }

  // ---- one picture ----
  function draw() {
    setupCamera();
    ctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    ctx.fillStyle = '#f3f4f6';
    ctx.fillRect(0, 0, W, H);
    var r = run(), f = frameIndex();
    drawFloor();
    drawShadows(r, f);
    prims = [];
    D.obstacles.forEach(function (o) {
      if (o.type === 'sphere') addSphere(pt(o.c, 0), o.r * U, OBST);
      else if (o.type === 'capsule') addCapsule(pt(o.a, 0), pt(o.b, 0), o.r * U, OBST);
      else {
        o.faces.forEach(function (q) {
          addPoly([pt(q, 0), pt(q, 3), pt(q, 6), pt(q, 9)], OBST, 0.55);
        });
      }
    });
    if (r) {
      D.arms.forEach(function (arm, k) {
        var seg = r.seg[k];
        if (!seg || !seg.length) return;
        var K = arm.radii.length, base = f * K * 6;
        for (var j = 0; j < K; j++) {
          var i = base + j * 6;
          addCapsule(pt(seg, i), pt(seg, i + 3), arm.radii[j] * U, armRgb[k]);
        }
      });
    }
    prims.sort(function (a, b) { return b.z - a.z; });
    var drawn = 0;
    prims.forEach(function (q) {
      if (q.kind === 'cap') { drawCapsule(q); drawn += 1; }
      else if (q.kind === 'sph') drawSphere(q);
      else drawPoly(q);
    });
    drawTrails(r, f);
    drawLabels();
    updateReadout(f);
    drawSpark(f);
    var info = { frames: nFrames(), ready: true, drawnSegments: drawn, frame: f,
                 run: r ? r.key : null };
    window.ssvplanViewer = info;
    if (!firstDrawn) {
      firstDrawn = true;
      var st = $('ssvplan-status');
      st.setAttribute('data-drawn-segments', String(drawn));
      st.setAttribute('data-ready', 'true');
      st.setAttribute('data-frames', String(nFrames()));
      st.textContent = 'ready: drawn ' + drawn + ' segments, ' + nFrames() + ' frames';
    }
  }
  function drawTrails(r, f) {
    ctx.lineCap = 'round'; ctx.lineJoin = 'round';
    D.arms.forEach(function (arm, k) {
      var c = armRgb[k];
      if (r && trailsBox.checked && r.ee[k] && r.ee[k].length) {
        var ee = r.ee[k], started = false;
        ctx.strokeStyle = rgb(mix(c, BLACK, 0.2), 0.9); ctx.lineWidth = 2.5;
        ctx.beginPath();
        for (var t = 0; t <= f; t++) {
          var p = project(pt(ee, t * 3));
          if (p[2] < NEAR) { started = false; continue; }
          if (started) ctx.lineTo(p[0], p[1]); else { ctx.moveTo(p[0], p[1]); started = true; }
        }
        ctx.stroke();
      }
      [['start', arm.start], ['goal', arm.goal]].forEach(function (m) {
        if (!m[1]) return;
        var p = project(pt(m[1], 0)), x = p[0], y = p[1];
        if (p[2] < NEAR) return;
        ctx.lineWidth = 2; ctx.strokeStyle = '#111827'; ctx.fillStyle = rgb(c);
        ctx.beginPath();
        if (m[0] === 'start') {
          ctx.arc(x, y, 5, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
        } else {
          ctx.rect(x - 5, y - 5, 10, 10); ctx.fill(); ctx.stroke();
          ctx.beginPath(); ctx.moveTo(x - 5, y - 5); ctx.lineTo(x + 5, y + 5);
          ctx.moveTo(x + 5, y - 5); ctx.lineTo(x - 5, y + 5); ctx.stroke();
        }
      });
    });
  }
  function drawLabels() {
    ctx.font = '11px system-ui, sans-serif'; ctx.textAlign = 'center';
    ctx.textBaseline = 'middle'; ctx.fillStyle = '#374151';
    D.obstacles.forEach(function (o) {
      var c = o.type === 'capsule' ? o.a.map(function (v, i) { return (v + o.b[i]) / 2; }) : o.c;
      var p = project(pt(c, 0));
      if (p[2] > NEAR && o.name) ctx.fillText(o.name, p[0], p[1]);
    });
  }

  // ---- HUD ----
  function esc(s) {
    var map = { '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' };
    return String(s).replace(/[&<>"]/g, function (ch) { return map[ch]; });
  }
  function buildLegend() {
    var st = D.status || 'unknown';
    var cls = st === 'coordinated' ? 'ok' : (st === 'failed' ? 'bad' : 'other');
    var h = '<h1>' + esc(D.scenario || 'planner result') + '</h1><div class="sub">' +
      esc((D.algorithm || '').toUpperCase()) + ' &middot; <span class="badge ' + cls + '">' +
      esc(st) + '</span>';
    if (D.clearance_mm !== null) h += ' &middot; clearance ' + D.clearance_mm + ' mm';
    h += '</div>';
    if (D.failure) {
      h += '<div class="fail">' + esc(D.failure.message) + '</div>';
    }
    D.arms.forEach(function (arm) {
      var info = [];
      if (arm.length_mm.path !== undefined) {
        info.push('path ' + Math.round(arm.length_mm.path) + ' mm');
      }
      if (arm.length_mm.uncoordinated !== undefined) {
        info.push('uncoord. ' + Math.round(arm.length_mm.uncoordinated) + ' mm');
      }
      arm.metrics.forEach(function (m) { info.push(esc(m[0]) + ' ' + esc(m[1])); });
      h += '<div class="arm"><span class="sw" style="background:' + arm.colour + '"></span>' +
        '<span><b>' + esc(arm.name) + '</b>' +
        (info.length ? '<br><span class="small">' + info.join(', ') + '</span>' : '') +
        '</span></div>';
    });
    h += '<div class="small">&#9679; start &nbsp;&#9746; goal (end effector) &middot; ' +
      'drag: orbit, shift/right-drag: pan, wheel: zoom</div>';
    $('legend').innerHTML = h;
    runSel.innerHTML = '';
    D.runs.forEach(function (r, i) {
      var o = document.createElement('option');
      o.value = String(i); o.textContent = r.label + ' paths';
      runSel.appendChild(o);
    });
    if (!D.runs.length) {
      var o = document.createElement('option');
      o.textContent = 'no paths'; runSel.appendChild(o); runSel.disabled = true;
    }
    runSel.value = String(runIndex);
  }
  function updateReadout(f) {
    var r = run(), h, spe = D.steps_per_edge;
    $('stepinfo').textContent = r ? 'step ' + (f / spe).toFixed(2) + ' / ' + (r.steps - 1)
                                  : 'no path';
    if (r && r.dist) {
      var d = r.dist[f] * U * 1000, coll = d < 0;
      h = '<div>' + esc(r.label) + ' paths</div><div class="dist' + (coll ? ' coll' : '') +
        '">min arm-arm ' + d.toFixed(0) + ' mm' + (coll ? ' &mdash; collision' : '') + '</div>';
    } else {
      h = '<div>' + (r ? esc(r.label) + ' paths' : 'no path in the result') + '</div>';
    }
    $('readout').innerHTML = h;
    if (String(slider.value) !== String(f)) slider.value = String(f);
  }
  function drawSpark(f) {
    var w = spark.clientWidth || 300, h = spark.clientHeight || 38, i;
    if (spark.width !== Math.round(w * DPR) || spark.height !== Math.round(h * DPR)) {
      spark.width = Math.round(w * DPR); spark.height = Math.round(h * DPR);
    }
    sctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    sctx.clearRect(0, 0, w, h);
    sctx.font = '10px system-ui, sans-serif'; sctx.textBaseline = 'top';
    var r = run();
    if (!r || !r.dist) {
      sctx.fillStyle = '#6b7280';
      sctx.fillText('minimum arm-arm distance: needs two arms with paths', 4, 2);
      return;
    }
    var ds = r.dist, lo = 0, hi = 0, pad = 3;
    for (i = 0; i < ds.length; i++) { lo = Math.min(lo, ds[i]); hi = Math.max(hi, ds[i]); }
    if (hi - lo < 1) hi = lo + 1;
    var X = function (j) { return pad + (w - 2 * pad) * j / Math.max(ds.length - 1, 1); };
    var Y = function (v) { return 13 + (h - 13 - pad) * (hi - v) / (hi - lo); };
    sctx.fillStyle = 'rgba(220,38,38,0.12)';
    sctx.fillRect(0, Y(0), w, h - Y(0));
    sctx.strokeStyle = '#111827'; sctx.lineWidth = 1;
    sctx.beginPath(); sctx.moveTo(0, Y(0)); sctx.lineTo(w, Y(0)); sctx.stroke();
    if (D.clearance_mm) {
      var yc = Y(D.clearance_mm / 1000 / U);
      sctx.setLineDash([3, 3]); sctx.strokeStyle = '#6b7280';
      sctx.beginPath(); sctx.moveTo(0, yc); sctx.lineTo(w, yc); sctx.stroke();
      sctx.setLineDash([]);
    }
    sctx.strokeStyle = r.key === 'path' ? '#15803d' : '#dc2626'; sctx.lineWidth = 1.5;
    sctx.beginPath();
    for (i = 0; i < ds.length; i++) {
      if (i) sctx.lineTo(X(i), Y(ds[i])); else sctx.moveTo(X(i), Y(ds[i]));
    }
    sctx.stroke();
    if (D.failure && D.failure.step !== null && r.key === 'path') {
      var xf = X(Math.min(D.failure.step * D.steps_per_edge, ds.length - 1));
      sctx.strokeStyle = '#b91c1c'; sctx.setLineDash([2, 2]);
      sctx.beginPath(); sctx.moveTo(xf, 0); sctx.lineTo(xf, h); sctx.stroke();
      sctx.setLineDash([]);
    }
    sctx.strokeStyle = '#1f2937'; sctx.lineWidth = 1.5;
    sctx.beginPath(); sctx.moveTo(X(f), 0); sctx.lineTo(X(f), h); sctx.stroke();
    sctx.fillStyle = '#4b5563';
    sctx.fillText('min arm-arm distance over time (' + Math.round(lo * U * 1000) + ' .. ' +
                  Math.round(hi * U * 1000) + ' mm; red: collision)', 6, 1);
  }

  // ---- sizing, input, animation ----
  function resize() {
    DPR = window.devicePixelRatio || 1;
    W = Math.max(window.innerWidth, 1); H = Math.max(window.innerHeight, 1);
    canvas.width = Math.round(W * DPR); canvas.height = Math.round(H * DPR);
    dirty = true;
  }
  function setPlaying(p) {
    playing = p && D.runs.length > 0;
    playBtn.innerHTML = playing ? '&#10074;&#10074;' : '&#9654;';
    lastTime = null;
  }
  function setRun(i) {
    runIndex = i; frame = 0; hold = 0;
    slider.max = String(nFrames() - 1);
    dirty = true;
  }
  function stepBy(n) {
    setPlaying(false);
    frame = Math.max(0, Math.min(nFrames() - 1, frameIndex() + n));
    dirty = true;
  }
  playBtn.addEventListener('click', function () {
    if (!playing && frameIndex() >= nFrames() - 1) frame = 0;
    setPlaying(!playing);
  });
  slider.addEventListener('input', function () {
    frame = Number(slider.value); setPlaying(false); dirty = true;
  });
  speedSel.addEventListener('change', function () { speed = Number(speedSel.value) || 1; });
  runSel.addEventListener('change', function () { setRun(Number(runSel.value) || 0); });
  trailsBox.addEventListener('change', function () { dirty = true; });
  $('reset').addEventListener('click', resetCamera);
  canvas.addEventListener('dblclick', resetCamera);
  canvas.addEventListener('contextmenu', function (e) { e.preventDefault(); });
  var drag = null;
  canvas.addEventListener('pointerdown', function (e) {
    drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey };
    canvas.classList.add('dragging');
    if (canvas.setPointerCapture) canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener('pointermove', function (e) {
    if (!drag) return;
    var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      var s = cam.dist / focal;
      for (var i = 0; i < 3; i++) cam.target[i] += (-dx * right[i] + dy * up[i]) * s;
    } else {
      cam.az -= dx * 0.008;
      cam.el = Math.max(-1.5, Math.min(1.5, cam.el + dy * 0.008));
    }
    dirty = true;
  });
  function endDrag() { drag = null; canvas.classList.remove('dragging'); }
  canvas.addEventListener('pointerup', endDrag);
  canvas.addEventListener('pointercancel', endDrag);
  canvas.addEventListener('wheel', function (e) {
    e.preventDefault();
    cam.dist = Math.max(0.2, Math.min(100, cam.dist * Math.exp(e.deltaY * 0.0012)));
    dirty = true;
  }, { passive: false });
  window.addEventListener('keydown', function (e) {
    var tag = e.target && e.target.tagName;
    if (tag === 'SELECT' || (tag === 'INPUT' && e.target.type !== 'range')) return;
    if (e.key === ' ') { e.preventDefault(); playBtn.click(); }
    else if (e.key === 'ArrowRight') stepBy(1);
    else if (e.key === 'ArrowLeft') stepBy(-1);
  });
  window.addEventListener('resize', resize);

  function tick(now) {
    if (playing) {
      if (lastTime !== null) {
        var dt = Math.min((now - lastTime) / 1000, 0.25), last = nFrames() - 1;
        if (frame >= last) {
          hold += dt;
          if (hold > 1.2) { frame = 0; hold = 0; }
        } else {
          frame = Math.min(last, frame + dt * STEPS_PER_SECOND * D.steps_per_edge * speed);
        }
        dirty = true;
      }
      lastTime = now;
    }
    if (dirty) { dirty = false; draw(); }
    window.requestAnimationFrame(tick);
  }

  buildLegend();
  resize();
  setRun(runIndex);
  if (hash.frame !== undefined) {
    frame = Math.max(0, Math.min(nFrames() - 1, Number(hash.frame) || 0));
  }
  setPlaying(playing);
  draw();
  dirty = false;
  window.requestAnimationFrame(tick);
})();
"""


def _main(argv: Sequence[str] | None = None) -> int:  # python -m planner.output.viewer
    import sys

    try:
        return view_main(list(sys.argv[1:] if argv is None else argv))
    except PlannerError as exc:
        print(f"ssvplan view: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_main())
