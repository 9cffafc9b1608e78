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

The page is put together from three files shipped beside this module
(``viewer.html``, the skeleton with the slots ``@@TITLE@@``, ``@@CSS@@``,
``@@DATA@@`` and ``@@JS@@``; ``viewer.css``; ``viewer.js``), read with
:mod:`importlib.resources` and inlined, so the written page still needs
nothing else. It is written atomically (:func:`planner.files.write_text_atomic`).

:func:`view_main` is the ``ssvplan view RESULT.json [--out FILE.html]
[--open]`` command.
"""

from __future__ import annotations

import argparse
import functools
import html
import json
import re
import webbrowser
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import PlannerError
from planner.files import write_text_atomic
from planner.output.replay import Arm, ee_positions, load_arms, lockstep_motion, min_arm_distance
from planner.results import check_result, clearance_of, read_result

__all__ = ["view_main", "write_html", "write_html_from_file"]

#: Units of the embedded integers [m] (0.1 mm).
_UNIT = 1e-4

#: Replays shown by the page: result key -> label.
_RUNS = (("path", "coordinated"), ("uncoordinated", "uncoordinated"))


def _ints(values: np.ndarray) -> list[int]:
    """Values [m] as a flat list of integers in units of 0.1 mm."""
    return np.rint(np.asarray(values, dtype=float).reshape(-1) / _UNIT).astype(np.int64).tolist()


def _run_data(arms: list[Arm], key: str, label: str, steps_per_edge: int) -> dict[str, Any] | None:
    """The frames of one replay (coordinated or uncoordinated), or None if it has no path.

    Frame f is at lockstep time ``f / steps_per_edge``
    (:func:`planner.output.replay.lockstep_motion`).
    """
    paths = [arm.steps(key) for arm in arms]
    steps = max((len(p) for p in paths), default=0)
    if steps == 0:
        return None
    motion = lockstep_motion(paths, steps_per_edge)
    frames = (steps - 1) * steps_per_edge + 1
    seg_out, ee_out, caps = [], [], []
    for arm, qf in zip(arms, motion, strict=True):
        if len(qf) == 0:
            seg_out.append([])
            ee_out.append([])
            caps.append(None)
            continue
        seg, rad = arm.robot.capsules_in_world(qf)
        caps.append((seg, np.asarray(rad, dtype=float)))
        seg_out.append(_ints(seg))
        ee_out.append(_ints(ee_positions(arm.robot, qf)))
    dist = min_arm_distance(caps)
    return {
        "key": key,
        "label": label,
        "steps": steps,
        "frames": frames,
        "lengths": [len(p) for p in paths],
        "seg": seg_out,
        "ee": ee_out,
        "dist": None if dist is None else _ints(dist),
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


#: The slots of ``viewer.html``.
_SLOTS = re.compile(r"@@(TITLE|CSS|DATA|JS)@@")


@functools.cache
def _asset(name: str) -> str:
    """The text of one file of the page shipped beside this module.

    Args:
        name: ``viewer.html``, ``viewer.css`` or ``viewer.js``.

    Returns:
        The file's text.

    Raises:
        PlannerError: The file is missing from the installed package.
    """
    try:
        return resources.files("planner.output").joinpath(name).read_text(encoding="utf-8")
    except OSError as exc:
        raise PlannerError(
            f"the viewer's {name} is missing from the installed package: {exc}"
        ) from exc


def _render_page(title: str, data: str) -> str:
    """The page: ``viewer.html`` with its slots filled in one pass.

    One pass, so text put into one slot (the scenario's name, say) is never
    taken for another slot.

    Args:
        title: The page title, HTML-escaped.
        data: The page data as JSON, safe inside ``<script>``.

    Returns:
        The HTML text of the page.
    """
    parts = {"TITLE": title, "CSS": _asset("viewer.css"), "DATA": data, "JS": _asset("viewer.js")}
    return _SLOTS.sub(lambda m: parts[m.group(1)], _asset("viewer.html"))


def write_html(result: dict[str, Any], path: Path, *, steps_per_edge: int = 4) -> Path:
    """Write the self-contained HTML replay of a result.

    Args:
        result: A ``planner.result/1`` dictionary.
        path: The HTML file to write (its folder is created if missing).
        steps_per_edge: Interpolated frames per lockstep step (>= 1).

    Returns:
        The file written (atomically: an interrupted call leaves the previous
        file or none, never part of one).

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
    page = _render_page(html.escape(title), blob)
    return write_text_atomic(path, page)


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


def _main(argv: Sequence[str] | None = None) -> int:  # python -m planner.output.viewer
    import sys

    try:
        return view_main(list(sys.argv[1:] if argv is None else argv))
    except PlannerError as exc:
        print(f"ssvplan view: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_main())
