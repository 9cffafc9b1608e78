"""A disk cache of Cspaces, keyed by everything that affects them.

The key is a SHA-256 of: the ssvplan version, the URDF file's bytes (and
its SRDF's, and its meshes' for the ``"urdf"`` collision model), the
end-effector frame, the base pose, the capsule model, the grid, every
obstacle, the start configuration, the fixed orientation and every Cspace
option. A changed input therefore never reads a stale entry. Entries are
``.npz`` files written atomically (temporary file + rename).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from robots import Robot

from . import __version__
from .collision import Obstacles
from .cspace import ArmCspace, CspaceOptions, ProgressFn, build_cspace, cspace_from_arrays
from .grid import Grid
from .report import obstacle_json

__all__ = ["CACHE_FORMAT", "CspaceCache", "cspace_key", "default_cache_dir"]

#: Bumped whenever the construction changes what it produces (old entries are
#: then never read).
CACHE_FORMAT = "cspace/3"


def default_cache_dir() -> Path:
    """``$SSVPLAN_CACHE``, else ``$XDG_CACHE_HOME/ssvplan``, else ``~/.cache/ssvplan``."""
    env = os.environ.get("SSVPLAN_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return Path(xdg) / "ssvplan" if xdg else Path.home() / ".cache" / "ssvplan"


def cspace_key(
    robot: Robot,
    grid: Grid,
    obstacles: Obstacles,
    start_q: np.ndarray,
    options: CspaceOptions,
    rotation: np.ndarray | None,
) -> str:
    """The cache key of one arm's Cspace (hex SHA-256)."""
    h = hashlib.sha256()
    h.update(f"ssvplan {__version__} {CACHE_FORMAT}\n".encode())
    h.update(Path(robot.urdf_path).read_bytes())
    srdf = robot.srdf_path
    if srdf is not None:  # its disabled pairs decide the self-collision checks
        h.update(Path(srdf).read_bytes())
    if options.collision == "urdf":  # the meshes themselves are the collision model
        for g in robot.geometry_model.geometryObjects:
            mesh = getattr(g, "meshPath", "")
            if mesh and Path(mesh).is_file():
                h.update(Path(mesh).read_bytes())
    caps = [(c.name, c.joint, c.a.tolist(), c.b.tolist(), c.radius) for c in robot.capsules]
    meta = {
        "ee": robot.ee_frame,
        "base": np.asarray(robot.base).tolist(),
        "capsules": caps,
        "grid": grid.key(),
        "obstacles": [obstacle_json(str(i), s) for i, s in enumerate(obstacles.shapes)],
        "start_q": np.asarray(start_q, dtype=float).tolist(),
        "rotation": None if rotation is None else np.asarray(rotation, float).tolist(),
        "options": {k: getattr(options, k) for k in options.__dataclass_fields__},
    }
    h.update(json.dumps(meta, sort_keys=True).encode())
    return h.hexdigest()


class CspaceCache:
    """Reads and writes Cspaces under a folder.

    Args:
        folder: Where entries live (created on first write).
    """

    def __init__(self, folder: Path | None = None) -> None:
        """Use ``folder`` (default :func:`default_cache_dir`)."""
        self.folder = Path(folder) if folder is not None else default_cache_dir()
        self.hits = 0
        self.misses = 0

    def path(self, key: str) -> Path:
        """File of an entry."""
        return self.folder / f"cspace-{key}.npz"

    def get_or_build(
        self,
        robot: Robot,
        grid: Grid,
        obstacles: Obstacles,
        start_q: np.ndarray,
        options: CspaceOptions,
        rotation: np.ndarray | None,
        progress: ProgressFn | None = None,
    ) -> ArmCspace:
        """The cached Cspace, or a new one (then stored).

        A corrupt entry is rebuilt; a folder that cannot be written only costs
        the caching (a warning on stderr), never the plan.
        """
        if options.orientation == "fixed" and rotation is None:
            rotation = robot.ee_pose(start_q)[:3, :3]  # what build_cspace would use
        key = cspace_key(robot, grid, obstacles, start_q, options, rotation)
        path = self.path(key)
        if path.is_file():
            try:
                with np.load(path, allow_pickle=False) as z:
                    arrays = {k: z[k] for k in z.files}
                cs = cspace_from_arrays(robot, grid, options, start_q, rotation, arrays)
                self.hits += 1
                return cs
            except Exception:  # noqa: BLE001 - any unreadable entry is rebuilt
                path.unlink(missing_ok=True)
        cs = build_cspace(robot, grid, obstacles, start_q, options=options, rotation=rotation,
                          progress=progress)
        self.misses += 1
        try:
            self._store(path, cs)
        except OSError as exc:
            print(f"ssvplan: warning: Cspace cache not written ({exc})", file=sys.stderr)
        return cs

    def _store(self, path: Path, cs: ArmCspace) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".cspace-", suffix=".npz", dir=path.parent)
        os.close(fd)
        try:
            with open(tmp, "wb") as fh:
                np.savez(fh, **cs.to_arrays())
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
