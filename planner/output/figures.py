"""Figures of a planner result (matplotlib, headless), in the spirit of Figs. 10-11.

:func:`write_figures` reads a ``planner.result/1`` dictionary (see the result
contract in the README) and writes

* ``path-<robot>.png`` per arm: a 3-D plot of the end-effector path with and
  without coordination among the obstacles, with the arm drawn as capsules at
  its start and goal (the other arms in grey at their start);
* ``coordination.png``: the minimum arm-arm distance per lockstep step before
  (the uncoordinated paths replayed together) and after coordination, with a
  zero line and the clearance when the result has one, and below it the
  progress of each arm along its path (flat stretches are waits).

The helpers shared with :mod:`planner.output.viewer` live here too: reading and
checking a result (:func:`check_result`, :func:`read_result`), loading its arms
(:func:`load_arms`), lockstep replay (:func:`lockstep_indices`) and a
vectorised capsule-capsule distance (:func:`segment_distances`). matplotlib is
imported only inside :func:`write_figures` (with the ``Agg`` backend), so the
viewer does not pay for it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.errors import PlannerError
from planner.results import check_result, clearance_of, lockstep_indices

if TYPE_CHECKING:  # pragma: no cover
    from robots import Robot

__all__ = [
    "ARM_COLOURS",
    "Arm",
    "ee_positions",
    "file_stem",
    "load_arms",
    "lockstep_min_distance",
    "min_distance_series",
    "segment_distances",
    "write_figures",
]


#: Colours of the arms, in result order (matplotlib's tab10), shared with the viewer.
ARM_COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#9467bd",
    "#d62728",
    "#17becf",
    "#8c564b",
    "#e377c2",
    "#bcbd22",
    "#7f7f7f",
)

_OBSTACLE_COLOUR = "#8a94a6"


# -- reading a result -------------------------------------------------------------------
def file_stem(name: str) -> str:
    """A file-name-safe version of an arm name."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("._")
    return stem or "robot"


# -- arms --------------------------------------------------------------------------------
@dataclass
class Arm:
    """One arm of a result, loaded.

    Attributes:
        name: Name of the arm in the scenario.
        robot: The loaded robot at its base pose.
        colour: Drawing colour (hex).
        path: Coordinated path, shape (S, nq) [rad] (S may be 0 when planning failed).
        uncoordinated: Uncoordinated path, shape (U, nq) [rad].
        start: Start end-effector position [m], or None.
        goal: Goal end-effector position [m], or None.
        entry: The arm's entry in the result.
    """

    name: str
    robot: Robot
    colour: str
    path: np.ndarray
    uncoordinated: np.ndarray
    start: np.ndarray | None
    goal: np.ndarray | None
    entry: dict[str, Any]

    def steps(self, which: str) -> np.ndarray:
        """The ``"path"`` or ``"uncoordinated"`` configurations, (S, nq) [rad]."""
        return self.path if which == "path" else self.uncoordinated


def _load_robot(entry: dict[str, Any], index: int) -> Robot:
    """Load the arm of one result entry, tolerating a moved built-in URDF."""
    from robots import RobotError, builtin_names, known_names, load_robot
    from robots.registry import resolve

    urdf = str(entry["urdf"])
    base = np.asarray(entry["base"], dtype=float)
    ee = entry.get("ee_frame")
    label = f"robots[{index}] ({entry.get('name', '?')})"
    if base.shape != (4, 4):
        raise PlannerError(f"{label}: base must be 4 x 4, got shape {base.shape}")
    try:
        return load_robot(urdf, base=base, ee_frame=ee)
    except RobotError as exc:
        first = exc
    # The file moved (result from another machine): a built-in arm of the same name.
    for name in (entry.get("arm"), Path(urdf).stem):
        if isinstance(name, str) and name in builtin_names():
            try:
                return load_robot(name, base=base, ee_frame=ee)
            except RobotError:
                pass
    # example-robot-data URDFs need their package folders, which load_robot takes
    # only through the robot's name: the entry's "arm" if it is one, else the
    # name whose URDF is this file.
    arm = entry.get("arm")
    if isinstance(arm, str) and arm in known_names():
        try:
            return load_robot(arm, base=base, ee_frame=ee)
        except RobotError:
            pass
    if Path(urdf).is_file() and entry.get("package_dirs"):
        for name in known_names():
            if name in builtin_names():
                continue
            try:
                if str(resolve(name).urdf) == str(Path(urdf).resolve()):
                    return load_robot(name, base=base, ee_frame=ee)
            except RobotError:
                continue
            except Exception:  # noqa: BLE001 - a broken loader entry is not ours to report
                continue
    raise PlannerError(f"{label}: cannot load the arm from {urdf}: {first}") from first


def _path_array(entry: dict[str, Any], key: str, nq: int, label: str) -> np.ndarray:
    """The configurations of ``entry[key]["q"]`` as (S, nq), empty if absent."""
    section = entry.get(key)
    q = section.get("q") if isinstance(section, dict) else None
    if not q:
        return np.zeros((0, nq))
    arr = np.asarray(q, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != nq:
        raise PlannerError(f"{label}: {key}.q must be a list of {nq}-value configurations")
    if not np.all(np.isfinite(arr)):
        raise PlannerError(f"{label}: {key}.q has non-finite values")
    return arr


def _point(value: object) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float).reshape(-1)
    return arr if arr.shape == (3,) and np.all(np.isfinite(arr)) else None


def load_arms(result: dict[str, Any]) -> list[Arm]:
    """Load every arm of a result with its paths.

    Args:
        result: A checked ``planner.result/1`` dictionary.

    Returns:
        The arms, in result order, coloured by :data:`ARM_COLOURS`.

    Raises:
        PlannerError: An arm cannot be loaded or a path has the wrong shape.
    """
    arms = []
    for i, entry in enumerate(result["robots"]):
        robot = _load_robot(entry, i)
        label = f"robots[{i}] ({entry.get('name', '?')})"
        arms.append(
            Arm(
                name=str(entry.get("name", f"arm{i}")),
                robot=robot,
                colour=ARM_COLOURS[i % len(ARM_COLOURS)],
                path=_path_array(entry, "path", robot.nq, label),
                uncoordinated=_path_array(entry, "uncoordinated", robot.nq, label),
                start=_point(entry.get("start")),
                goal=_point(entry.get("goal")),
                entry=entry,
            )
        )
    return arms


def ee_positions(robot: Robot, q: np.ndarray) -> np.ndarray:
    """End-effector positions of N configurations, (N, nq) -> (N, 3) [m]."""
    q = np.asarray(q, dtype=float).reshape(-1, robot.nq)
    if q.shape[0] == 0:
        return np.zeros((0, 3))
    return robot.chain.frame_poses(q, robot.ee_joint, robot.ee_placement)[1]


# -- distances ---------------------------------------------------------------------------
def segment_distances(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Distances between segments [p0, p1] and [q0, q1], broadcast over leading axes.

    The closest-point computation of Ericson (Real-Time Collision Detection,
    5.1.9), vectorised; degenerate segments (points) and parallel segments are
    handled.

    Args:
        p0: First end points of the first segments, shape (..., 3) [m].
        p1: Second end points of the first segments, (..., 3) [m].
        q0: First end points of the second segments, (..., 3) [m].
        q1: Second end points of the second segments, (..., 3) [m].

    Returns:
        Distances, shape of the broadcast leading axes [m].
    """
    eps = 1e-18
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    a_small = a <= eps
    e_small = e <= eps
    sa = np.where(a_small, 1.0, a)
    se = np.where(e_small, 1.0, e)
    denom = a * e - b * b
    par = denom <= 1e-12 * a * e
    s = np.where(par, 0.0, np.clip((b * f - c * e) / np.where(par, 1.0, denom), 0.0, 1.0))
    t = (b * s + f) / se
    s = np.where(
        t < 0.0,
        np.clip(-c / sa, 0.0, 1.0),
        np.where(t > 1.0, np.clip((b - c) / sa, 0.0, 1.0), s),
    )
    t = np.clip(t, 0.0, 1.0)
    s = np.where(a_small, 0.0, np.where(e_small, np.clip(-c / sa, 0.0, 1.0), s))
    t = np.where(e_small, 0.0, np.where(a_small, np.clip(f / se, 0.0, 1.0), t))
    diff = (p0 + d1 * s[..., None]) - (q0 + d2 * t[..., None])
    return np.sqrt(np.einsum("...i,...i->...", diff, diff))


def _capsule_set_distance(
    seg_a: np.ndarray, r_a: np.ndarray, seg_b: np.ndarray, r_b: np.ndarray
) -> np.ndarray:
    """Minimum capsule-capsule distance between two arms per step.

    Args:
        seg_a: Capsules of arm A, (T, KA, 2, 3) [m].
        r_a: Their radii, (KA,) [m].
        seg_b: Capsules of arm B, (T, KB, 2, 3) [m].
        r_b: Their radii, (KB,) [m].

    Returns:
        Signed surface distance (negative: penetration), shape (T,) [m].
    """
    pa0, pa1 = seg_a[:, :, None, 0], seg_a[:, :, None, 1]
    pb0, pb1 = seg_b[:, None, :, 0], seg_b[:, None, :, 1]
    d = segment_distances(pa0, pa1, pb0, pb1) - r_a[None, :, None] - r_b[None, None, :]
    return d.reshape(d.shape[0], -1).min(axis=1)


def min_distance_series(arms: list[Arm], which: str = "path") -> np.ndarray:
    """Minimum arm-arm distance at every lockstep step of loaded arms.

    Args:
        arms: Arms from :func:`load_arms`.
        which: ``"path"`` (coordinated) or ``"uncoordinated"``.

    Returns:
        Distances, shape (T,) [m] with T the longest path; empty with fewer
        than two arms that have a path.
    """
    paths = [arm.steps(which) for arm in arms]
    idx = lockstep_indices([len(p) for p in paths])
    have = [i for i, p in enumerate(paths) if len(p)]
    if len(have) < 2:
        return np.zeros(0)
    caps = {}
    for i in have:
        seg, rad = arms[i].robot.capsules_in_world(paths[i][idx[:, i]])
        caps[i] = (seg, np.asarray(rad, dtype=float))
    out = np.full(idx.shape[0], np.inf)
    for n, i in enumerate(have):
        for j in have[n + 1 :]:
            d = _capsule_set_distance(caps[i][0], caps[i][1], caps[j][0], caps[j][1])
            out = np.minimum(out, d)
    return out


def lockstep_min_distance(result: dict[str, Any], which: str = "path") -> np.ndarray:
    """Minimum arm-arm capsule distance per lockstep step of a result.

    At lockstep step t every arm is at step ``min(t, len - 1)`` of its path.

    Args:
        result: A ``planner.result/1`` dictionary.
        which: ``"path"`` (after coordination) or ``"uncoordinated"`` (before).

    Returns:
        Signed distances, shape (T,) [m] (negative where capsules overlap).
    """
    check_result(result)
    return min_distance_series(load_arms(result), which)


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
    fig.savefig(out)
    plt.close(fig)


def _progress(arm: Arm, which: str, total: int) -> np.ndarray:
    """Fraction of the joint-space path length done at every lockstep step [%]."""
    q = arm.steps(which)
    if len(q) == 0:
        return np.full(total, np.nan)
    done = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    idx = np.minimum(np.arange(total), len(q) - 1)
    return 100.0 * done[idx] / done[-1] if done[-1] > 0 else np.full(total, 100.0)


def _coordination_figure(result: dict[str, Any], arms: list[Arm], out: Path) -> None:
    import matplotlib.pyplot as plt

    mm = 1e3
    before = min_distance_series(arms, "uncoordinated")
    after = min_distance_series(arms, "path")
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
            t = np.arange(series.size)
            ax.plot(
                t,
                series * mm,
                style,
                color=colour,
                lw=2.0,
                label=f"{label}: min {series.min() * mm:.0f} mm",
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
    ax.set_ylabel("min arm-arm distance [mm]")
    ax.grid(True, alpha=0.3)
    ax.set_title(
        f"Coordination over time: minimum arm-arm capsule distance\n{_title_bits(result)}",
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
    ax2.set_xlabel("lockstep step")
    ax2.set_ylim(-3, 103)
    ax2.grid(True, alpha=0.3)
    ax2.legend(loc="lower right", fontsize=8, ncol=2, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def write_figures(result: dict[str, Any], out_dir: Path) -> list[Path]:
    """Write the path and coordination figures of a result as PNG files.

    Args:
        result: A ``planner.result/1`` dictionary.
        out_dir: Folder for the figures (created if missing).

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
    used: set[str] = set()
    for k, arm in enumerate(arms):
        stem = file_stem(arm.name)
        if stem in used:
            stem = f"{stem}-{k}"
        used.add(stem)
        path = out_dir / f"path-{stem}.png"
        _path_figure(result, arms, k, path)
        written.append(path)
    path = out_dir / "coordination.png"
    _coordination_figure(result, arms, path)
    written.append(path)
    return written
