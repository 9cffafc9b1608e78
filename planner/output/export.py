"""``ssvplan export``: a result's trajectories in the forms robot controllers take.

* ``--format csv``: one ``<robot>.csv`` per arm, one row per sample: ``time_s``,
  then each joint's position (``<joint>_pos_rad``), then each joint's velocity
  (``<joint>_vel_rad_s``), the joints named as the URDF names them. This is the
  table that robot vendors' offline-programming importers read.
* ``--format json``: one ``<robot>.json`` per arm shaped as ROS's
  ``trajectory_msgs/JointTrajectory`` (``joint_names``, ``points`` with
  ``positions``, ``velocities``, ``accelerations`` and ``time_from_start``
  as ``{"sec", "nanosec"}``).

``--rate HZ`` is the result's own sample rate (the default) or a whole
multiple of it. The certified motion is the linear interpolation of the
result's samples, so samples added on those chords keep it, and their chords
are pieces of the certified ones; velocities and accelerations are
interpolated linearly there. Any other rate would cut the corners between
certified samples: plan again with ``ssvplan run --rate HZ`` instead.

What is certified is the linear interpolation of the samples. A controller
that instead splines through them with the exported velocities and
accelerations (ROS's ``joint_trajectory_controller`` does) follows the
smooth trajectory the samples were taken from; it leaves the chords by at most
about ``a dt^2 / 8`` per joint (``a`` the joint's acceleration, ``dt`` the
sample period: 2e-5 rad at 250 Hz and 10 rad/s^2), far below the clearance,
but outside the certificate.

Every file is written atomically; on bad input nothing is written.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import PlannerError
from planner.files import write_text_atomic
from planner.results import read_result

__all__ = ["FORMATS", "export_main", "export_trajectories", "resample"]

#: Accepted ``--format`` values.
FORMATS = ("csv", "json")


def resample(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
             factor: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``factor - 1`` samples added linearly inside every sample interval."""
    if factor == 1 or len(t) < 2:
        return t, q, qd, qdd
    w = np.arange(factor) / factor
    idx = np.arange(len(t) - 1)

    def fill(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        flat = x.reshape(len(x), -1)
        x0, x1 = flat[idx], flat[idx + 1]
        inner = x0[:, None, :] + w[None, :, None] * (x1 - x0)[:, None, :]
        return np.concatenate([inner.reshape(-1, flat.shape[1]), flat[-1:]]).reshape(
            (-1,) + x.shape[1:])

    return fill(t), fill(q), fill(qd), fill(qdd)


def _joint_names(entry: dict[str, Any], nq: int, index: int) -> list[str]:
    names = entry.get("joint_names")
    if isinstance(names, list) and len(names) == nq and all(isinstance(n, str) for n in names):
        return list(names)
    from planner.output.replay import _load_robot

    robot = _load_robot(entry, index)
    return [str(robot.model.names[j]) for j in range(1, robot.model.njoints)][:nq]


def _trajectory(entry: dict[str, Any], index: int, source: str) -> dict[str, np.ndarray]:
    tr = entry.get("trajectory")
    if not isinstance(tr, dict):
        raise PlannerError(f"{source}: robots[{index}] has no trajectory (a failed result, or "
                           "one planned with --timing none): nothing to export")
    try:
        out = {k: np.asarray(tr[k], dtype=float) for k in ("t", "q", "qd", "qdd")}
    except (KeyError, TypeError, ValueError) as exc:
        raise PlannerError(f"{source}: robots[{index}].trajectory is malformed ({exc})") from exc
    n = len(out["t"])
    if out["q"].ndim != 2 or any(out[k].shape != out["q"].shape for k in ("qd", "qdd")) \
            or out["q"].shape[0] != n or n == 0:
        raise PlannerError(f"{source}: robots[{index}].trajectory: t, q, qd and qdd must "
                           "have one row per sample")
    return out


def _rate_factor(result: dict[str, Any], rate: float | None, source: str) -> tuple[int, float]:
    info = result.get("trajectory")
    base = info.get("rate_hz") if isinstance(info, dict) else None
    if not isinstance(base, (int, float)) or base <= 0:
        raise PlannerError(f"{source}: the result has no trajectory rate (trajectory.rate_hz)")
    if rate is None:
        return 1, float(base)
    factor = rate / base
    k = round(factor)
    if k < 1 or abs(factor - k) > 1e-9 * factor:
        raise PlannerError(
            f"--rate {rate:g}: must be the result's rate ({base:g} Hz) or a whole multiple of "
            f"it (the certified motion joins the result's samples linearly; another rate cuts "
            f"their corners); plan again with 'ssvplan run --rate {rate:g}'")
    return int(k), float(rate)


def _csv_text(names: list[str], tr: dict[str, np.ndarray]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time_s"] + [f"{n}_pos_rad" for n in names] + [f"{n}_vel_rad_s" for n in names])
    for i, t in enumerate(tr["t"]):
        w.writerow([repr(float(t))] + [repr(float(v)) for v in tr["q"][i]]
                   + [repr(float(v)) for v in tr["qd"][i]])
    return buf.getvalue()


def _ros_json(name: str, names: list[str], tr: dict[str, np.ndarray], rate: float) -> str:
    points = []
    for i, t in enumerate(tr["t"]):
        sec = math.floor(float(t))
        nanosec = int(round((float(t) - sec) * 1e9))
        if nanosec >= 1_000_000_000:
            sec, nanosec = sec + 1, nanosec - 1_000_000_000
        points.append({"positions": [float(v) for v in tr["q"][i]],
                       "velocities": [float(v) for v in tr["qd"][i]],
                       "accelerations": [float(v) for v in tr["qdd"][i]],
                       "time_from_start": {"sec": int(sec), "nanosec": nanosec}})
    doc = {"robot": name, "rate_hz": rate, "joint_names": names, "points": points}
    return json.dumps(doc) + "\n"


def export_trajectories(result: dict[str, Any], out: Path, *, fmt: str = "csv",
                        rate: float | None = None, source: str = "<result>") -> list[Path]:
    """Write one file per arm; return their paths.

    Args:
        result: A decoded result file with trajectories.
        out: The folder to write into (created).
        fmt: ``"csv"`` or ``"json"``.
        rate: Samples per second [Hz]: None (the result's) or a whole multiple.
        source: Where the result came from, for the messages.

    Raises:
        PlannerError: No trajectory, a bad rate or format; nothing is written then.
    """
    if fmt not in FORMATS:
        raise PlannerError(f"unknown format {fmt!r}; valid: {', '.join(FORMATS)}")
    k, used = _rate_factor(result, rate, source)
    files = []
    for i, entry in enumerate(result["robots"]):  # everything checked before anything is written
        tr = _trajectory(entry, i, source)
        tr = dict(zip(("t", "q", "qd", "qdd"), resample(tr["t"], tr["q"], tr["qd"], tr["qdd"], k),
                      strict=True))
        names = _joint_names(entry, tr["q"].shape[1], i)
        name = str(entry.get("name", f"robot{i}"))
        text = _csv_text(names, tr) if fmt == "csv" else _ros_json(name, names, tr, used)
        files.append((Path(out) / f"{name}.{fmt}", text))
    Path(out).mkdir(parents=True, exist_ok=True)
    return [write_text_atomic(p, text) for p, text in files]


def export_main(argv: Sequence[str] | None = None) -> int:
    """``ssvplan export RESULT.json [--format csv|json] [--rate HZ] --out DIR``."""
    p = argparse.ArgumentParser(prog="ssvplan export",
                                description="write a result's trajectories, one file per arm")
    p.add_argument("result", help="a result-*.json file with trajectories")
    p.add_argument("--format", choices=FORMATS, default="csv",
                   help="csv: time, positions, velocities; json: ROS JointTrajectory")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="the result's sample rate (default) or a whole multiple of it")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the files")
    args = p.parse_args(argv)
    result = read_result(Path(args.result))
    paths = export_trajectories(result, Path(args.out), fmt=args.format, rate=args.rate,
                                source=args.result)
    print("wrote " + ", ".join(str(x) for x in paths))
    return 0
