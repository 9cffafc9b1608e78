"""Figures of a planner result (matplotlib, headless), in the spirit of Figs. 10-11.

:func:`write_figures` reads a ``planner.result/1`` dictionary (see the result
contract in the README) and writes

* ``path-<robot>.png`` per arm: a 3-D plot of the end-effector path with and
  without coordination among the obstacles, with the arm drawn as capsules at
  its start and goal (the other arms in grey at their start);
* ``coordination.png``: the minimum arm-arm distance along the lockstep motion
  (:data:`COORDINATION_SAMPLES` samples per step, linear joint interpolation
  between the steps) before (the uncoordinated paths replayed together) and
  after coordination, with a zero line and the clearance when the result has
  one, and below it the progress of each arm along its path (flat stretches
  are waits).

Every figure is written atomically (:func:`planner.files.atomic_path`): an
interrupted run never leaves a truncated PNG under its final name. The arms,
the lockstep motion and the arm-arm distances come from
:mod:`planner.output.replay` (re-exported here). matplotlib is imported only
inside :func:`write_figures` (with the ``Agg`` backend), so the viewer does
not pay for it.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from planner.files import atomic_path
from planner.output.replay import (
    ARM_COLOURS,
    Arm,
    ee_positions,
    load_arms,
    lockstep_min_distance,
    min_distance_series,
)
from planner.results import check_result, clearance_of, lockstep_indices

__all__ = [
    "ARM_COLOURS",
    "COORDINATION_SAMPLES",
    "Arm",
    "ee_positions",
    "figure_names",
    "file_stem",
    "load_arms",
    "lockstep_min_distance",
    "min_distance_series",
    "write_figures",
]

#: Samples per lockstep step of the distance curves of ``coordination.png``.
COORDINATION_SAMPLES = 16

_OBSTACLE_COLOUR = "#8a94a6"


# -- file names --------------------------------------------------------------------------
def file_stem(name: str) -> str:
    """A file-name-safe version of an arm name."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("._")
    return stem or "robot"


# -- geometry for drawing ----------------------------------------------------------------
def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors orthogonal to ``axis`` and to each other."""
    n = np.linalg.norm(axis)
    w = axis / n if n > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(w, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(w, u)


def _grid_quads(grid: np.ndarray) -> np.ndarray:
    """Quads of a (m, n, 3) point grid, shape ((m-1)(n-1), 4, 3)."""
    q = np.stack([grid[:-1, :-1], grid[1:, :-1], grid[1:, 1:], grid[:-1, 1:]], axis=2)
    return q.reshape(-1, 4, 3)


def _capsule_quads(a: np.ndarray, b: np.ndarray, r: float, n: int = 14, m: int = 4) -> np.ndarray:
    """Surface quads of a capsule (two hemispheres joined by a cylinder)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    u, v = _frame(b - a)
    axis = b - a
    length = np.linalg.norm(axis)
    w = axis / length if length > 1e-12 else np.cross(u, v)
    theta = np.linspace(0.0, 2.0 * np.pi, n + 1)
    ring = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v  # (n+1, 3)
    rows = []
    for centre, phis in (
        (a, np.linspace(-np.pi / 2, 0.0, m + 1)),
        (b, np.linspace(0, np.pi / 2, m + 1)),
    ):
        for phi in phis:
            rows.append(centre + r * (np.cos(phi) * ring + np.sin(phi) * w))
    return _grid_quads(np.stack(rows))


def _sphere_quads(c: np.ndarray, r: float, n: int = 18, m: int = 10) -> np.ndarray:
    """Surface quads of a sphere."""
    return _capsule_quads(np.asarray(c, float), np.asarray(c, float), r, n, m // 2)


def _plate_polys(
    c: np.ndarray, rot: np.ndarray, half: np.ndarray, r: float, n_corner: int = 4, m: int = 4
) -> list[np.ndarray]:
    """Surface polygons of a rectangle swept by a sphere (a block with rounded edges)."""
    c, rot = np.asarray(c, float), np.asarray(rot, float)
    hx, hy = float(half[0]), float(half[1])
    ex, ey, ez = rot[:, 0], rot[:, 1], rot[:, 2]
    corners = [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)]
    start_angle = [0.0, np.pi / 2, np.pi, 1.5 * np.pi]
    perim_p, perim_n = [], []
    for (x, y), ang in zip(corners, start_angle, strict=True):
        p = c + x * ex + y * ey
        for alpha in np.linspace(ang, ang + np.pi / 2, n_corner + 1):
            perim_p.append(p)
            perim_n.append(np.cos(alpha) * ex + np.sin(alpha) * ey)
    perim_p.append(perim_p[0])
    perim_n.append(perim_n[0])
    pp, nn = np.array(perim_p), np.array(perim_n)
    polys: list[np.ndarray] = []
    if r > 1e-9:
        phis = np.linspace(-np.pi / 2, np.pi / 2, m + 1)
        grid = np.stack([pp + r * (np.cos(phi) * nn + np.sin(phi) * ez) for phi in phis])
        polys.extend(_grid_quads(grid))
    for sign in (1.0, -1.0):
        face = np.array([c + x * ex + y * ey + sign * r * ez for x, y in corners])
        polys.append(face)
    return polys


def _obstacle_polys(ob: dict[str, Any]) -> list[np.ndarray]:
    """Surface polygons of one obstacle of the result [m]."""
    shape = ob["shape"]
    r = float(ob["radius"])
    if shape == "sphere":
        return list(_sphere_quads(np.asarray(ob["center"], float), r))
    if shape == "capsule":
        return list(_capsule_quads(np.asarray(ob["a"], float), np.asarray(ob["b"], float), r))
    return _plate_polys(
        np.asarray(ob["center"], float),
        np.asarray(ob["rotation"], float).reshape(3, 3),
        np.asarray(ob["half_extents"], float).reshape(2),
        r,
    )


def _shade(polys: list[np.ndarray], colour: str, alpha: float) -> np.ndarray:
    """Face colours (RGBA) of polygons lit from above-front."""
    from matplotlib.colors import to_rgb

    base = np.array(to_rgb(colour))
    light = np.array([-0.4, -0.5, 0.77])
    light /= np.linalg.norm(light)
    out = np.empty((len(polys), 4))
    for i, p in enumerate(polys):
        nrm = np.cross(p[1] - p[0], p[2] - p[0]) if len(p) >= 3 else np.zeros(3)
        if len(p) == 4 and np.linalg.norm(nrm) < 1e-15:
            nrm = np.cross(p[2] - p[1], p[3] - p[1])
        ln = np.linalg.norm(nrm)
        k = abs(float(nrm @ light)) / ln if ln > 1e-15 else 0.5
        out[i, :3] = np.clip(base * (0.55 + 0.45 * k) + 0.08 * k, 0.0, 1.0)
        out[i, 3] = alpha
    return out


# -- figures -----------------------------------------------------------------------------
def _title_bits(result: dict[str, Any]) -> str:
    parts = [str(result.get("scenario", "")).strip(), str(result.get("algorithm", "")).upper()]
    status = result.get("status")
    if status:
        parts.append(str(status))
    return ", ".join(p for p in parts if p)


def _set_equal_3d(ax: Any, points: np.ndarray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    half = 0.5 * float(np.max(hi - lo)) * 1.05 + 1e-6
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))


def _save(fig: Any, out: Path) -> None:
    """Write a figure as a PNG file atomically, then close it."""
    import matplotlib.pyplot as plt

    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)


def _path_figure(result: dict[str, Any], arms: list[Arm], k: int, out: Path) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    arm = arms[k]
    mm = 1e3
    fig = plt.figure(figsize=(8.0, 7.0), dpi=110)
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    polys: list[np.ndarray] = []
    colours: list[np.ndarray] = []

    def add(ps: list[np.ndarray], colour: str, alpha: float) -> None:
        ps = [p * mm for p in ps]
        polys.extend(ps)
        colours.append(_shade(ps, colour, alpha))

    for ob in result.get("obstacles", []):
        add(_obstacle_polys(ob), _OBSTACLE_COLOUR, 0.45)
    for j, other in enumerate(arms):
        if j == k:
            continue
        q = other.path if len(other.path) else other.uncoordinated
        if len(q):
            seg, rad = other.robot.capsules_in_world(q[0])
            add(
                [
                    p
                    for s, r in zip(seg, rad, strict=True)
                    for p in _capsule_quads(s[0], s[1], r, 10, 3)
                ],
                "#b8bcc4",
                0.35,
            )
    q_main = arm.path if len(arm.path) else arm.uncoordinated
    poses = []
    if len(q_main):
        poses = [(q_main[0], 0.30, "start"), (q_main[-1], 0.75, "goal")]
    for q, alpha, _ in poses:
        seg, rad = arm.robot.capsules_in_world(q)
        add(
            [p for s, r in zip(seg, rad, strict=True) for p in _capsule_quads(s[0], s[1], r)],
            arm.colour,
            alpha,
        )
    if polys:
        coll = Poly3DCollection(polys, facecolors=np.concatenate(colours), edgecolors="none")
        coll.set_zorder(1)
        ax.add_collection3d(coll)

    handles: list[Any] = []
    pts = [np.concatenate(polys)] if polys else []
    for which, style, label, colour in (
        ("uncoordinated", dict(ls="--", lw=1.6), "without coordination", "#333333"),
        ("path", dict(ls="-", lw=2.6), "with coordination", arm.colour),
    ):
        q = arm.steps(which)
        if not len(q):
            continue
        ee = ee_positions(arm.robot, q) * mm
        pts.append(ee)
        ax.plot(ee[:, 0], ee[:, 1], ee[:, 2], color=colour, zorder=5, **style)
        length = (
            arm.entry.get(which, {}).get("length")
            if isinstance(arm.entry.get(which), dict)
            else None
        )
        extra = (
            f" ({float(length) * mm:.0f} mm, {len(q)} steps)"
            if isinstance(length, (int, float))
            else f" ({len(q)} steps)"
        )
        handles.append(Line2D([], [], color=colour, label=label + extra, **style))
    for point, marker, label in ((arm.start, "o", "start"), (arm.goal, "*", "goal")):
        if point is None:
            continue
        p = point * mm
        pts.append(p[None])
        ax.scatter(
            [p[0]],
            [p[1]],
            [p[2]],
            marker=marker,
            s=160 if marker == "*" else 70,
            color=arm.colour,
            edgecolors="black",
            linewidths=1.0,
            zorder=6,
            depthshade=False,
        )
        handles.append(
            Line2D(
                [],
                [],
                marker=marker,
                ls="none",
                markersize=11 if marker == "*" else 8,
                markerfacecolor=arm.colour,
                markeredgecolor="black",
                label=f"{label} (end effector)",
            )
        )
    handles.append(
        Patch(facecolor=arm.colour, alpha=0.75, label=f"{arm.name} at goal (faint: at start)")
    )
    if len(arms) > 1:
        handles.append(Patch(facecolor="#b8bcc4", alpha=0.6, label="other arms at start"))
    if result.get("obstacles"):
        handles.append(Patch(facecolor=_OBSTACLE_COLOUR, alpha=0.6, label="obstacles"))
    if pts:
        _set_equal_3d(ax, np.concatenate(pts))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.view_init(elev=24, azim=-58)
    ax.set_title(
        f"{arm.name}: end-effector path with and without coordination\n{_title_bits(result)}",
        fontsize=11,
    )
    ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.85)
    fig.tight_layout()
    _save(fig, out)


def _progress(arm: Arm, which: str, total: int) -> np.ndarray:
    """Fraction of the joint-space path length done at every lockstep step [%].

    Joint interpolation between the steps makes this fraction linear between
    them, so the line through the steps is the progress along the motion.
    """
    q = arm.steps(which)
    if len(q) == 0:
        return np.full(total, np.nan)
    done = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    idx = lockstep_indices([len(q)], total)[:, 0]
    return 100.0 * done[idx] / done[-1] if done[-1] > 0 else np.full(total, 100.0)


def _coordination_figure(result: dict[str, Any], arms: list[Arm], out: Path) -> None:
    import matplotlib.pyplot as plt

    mm = 1e3
    k = COORDINATION_SAMPLES
    before = min_distance_series(arms, "uncoordinated", k)
    after = min_distance_series(arms, "path", k)
    clearance = clearance_of(result)
    after_label = "after coordination"
    if result.get("status") == "failed":
        after_label = "last replanned paths (coordination failed)"
    fig, (ax, ax2) = plt.subplots(
        2, 1, figsize=(9.0, 6.6), dpi=110, sharex=True, gridspec_kw={"height_ratios": [3, 2]}
    )
    if before.size or after.size:
        for series, label, colour, style in (
            (before, "before coordination (uncoordinated paths together)", "#d62728", "--"),
            (after, after_label, "#2a7f3f", "-"),
        ):
            if not series.size:
                continue
            t = np.arange(series.size) / k  # lockstep time [steps]
            ax.plot(
                t,
                series * mm,
                style,
                color=colour,
                lw=2.0,
                label=f"{label}: min {series.min() * mm:.0f} mm along the motion",
            )
            ax.fill_between(t, series * mm, 0.0, where=series < 0, color=colour, alpha=0.18, lw=0)
        ax.axhline(0.0, color="black", lw=1.0, label="contact (0 mm)")
        failure = result.get("failure") if isinstance(result.get("failure"), dict) else {}
        step = failure.get("step")
        if isinstance(step, int) and not isinstance(step, bool):
            ax.axvline(step, color="#b91c1c", lw=1.0, ls="-.", label=f"failure at step {step}")
        if clearance is not None:
            ax.axhline(
                clearance * mm,
                color="#555555",
                lw=1.0,
                ls=":",
                label=f"clearance {clearance * mm:.0f} mm",
            )
        ax.legend(loc="best", fontsize=8, framealpha=0.9)
    else:
        ax.text(
            0.5,
            0.5,
            "fewer than two arms with a path: no arm-arm distance",
            ha="center",
            va="center",
            transform=ax.transAxes,
        )
    ax.set_ylabel("min arm-arm distance\nalong the motion [mm]")
    ax.grid(True, alpha=0.3)
    ax.set_title(
        "Coordination: minimum arm-arm capsule distance along the motion "
        f"({k} samples per step)\n{_title_bits(result)}",
        fontsize=11,
    )
    total = max([len(a.path) for a in arms] + [len(a.uncoordinated) for a in arms] + [1])
    for arm in arms:
        for which, style, lw, label in (
            ("path", "-", 2.0, "coordinated"),
            ("uncoordinated", ":", 1.4, "uncoordinated"),
        ):
            if len(arm.steps(which)):
                ax2.plot(
                    np.arange(total),
                    _progress(arm, which, total),
                    style,
                    color=arm.colour,
                    lw=lw,
                    label=f"{arm.name} ({label})",
                )
    ax2.set_ylabel("progress (joint-space) [%]")
    ax2.set_xlabel("lockstep step (joint interpolation between steps)")
    ax2.set_ylim(-3, 103)
    ax2.grid(True, alpha=0.3)
    ax2.legend(loc="lower right", fontsize=8, ncol=2, framealpha=0.9)
    fig.tight_layout()
    _save(fig, out)


def write_figures(result: dict[str, Any], out_dir: Path) -> list[Path]:
    """Write the path and coordination figures of a result as PNG files.

    Args:
        result: A ``planner.result/1`` dictionary.
        out_dir: Folder for the figures (created if missing).

    Each file is written atomically: an interrupted call leaves either the
    previous file or none under the final name, never a truncated one.

    Returns:
        The files written: ``path-<robot>.png`` per arm, then ``coordination.png``.

    Raises:
        PlannerError: The result is malformed or an arm cannot be loaded.
    """
    import matplotlib

    matplotlib.use("Agg")
    check_result(result)
    arms = load_arms(result)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    *paths, coordination = figure_names([arm.name for arm in arms])
    for k, name in enumerate(paths):
        path = out_dir / name
        _path_figure(result, arms, k, path)
        written.append(path)
    path = out_dir / coordination
    _coordination_figure(result, arms, path)
    written.append(path)
    return written


def figure_names(arm_names: list[str]) -> list[str]:
    """The file names :func:`write_figures` uses: ``path-<arm>.png`` each, ``coordination.png``."""
    names: list[str] = []
    used: set[str] = set()
    for k, name in enumerate(arm_names):
        stem = file_stem(name)
        if stem in used:
            stem = f"{stem}-{k}"
        used.add(stem)
        names.append(f"path-{stem}.png")
    return names + ["coordination.png"]
