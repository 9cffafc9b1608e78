"""A disk cache of Cspaces, keyed by everything that affects them.

The key is a SHA-256 of: the ssvplan version and :data:`CACHE_FORMAT`, the
code that builds Cspaces (:func:`source_hash`), the versions of the libraries
it runs on (:func:`library_versions`), the URDF file's bytes (and its SRDF's,
and its meshes' for the ``"urdf"`` collision model), the end-effector frame,
the base pose, the capsule model, the grid, every obstacle, the start
configuration, the fixed orientation and every Cspace option. A changed input
therefore never reads a stale entry. Entries are ``.npz`` files written
atomically (temporary file + rename): ``cspace-<key>.npz`` a full build,
``cspace-lazy-<key>.npz`` what the lazy Cspaces of those inputs have evaluated
so far (:meth:`CspaceCache.lazy`), and ``cspace-arm-<key>.npz`` an arm description's
capsules fitted to its meshes and its self-collision matrix
(:meth:`CspaceCache.arm_model`, keyed by :func:`arm_key`), which a fresh process
would otherwise spend about a second per arm making again.

The code: :func:`source_hash` is a SHA-256 over every ``.py`` file of the
``planner`` and ``robots`` packages, found recursively (so sub-packages count
too) under the directories of the *imported* packages' ``__file__``, which
works for editable and normal installs alike. Files are taken in the order of
their path relative to the package's parent (``planner/cspace.py``, ...),
each hashed with that path and its exact bytes; ``__pycache__`` and hidden
directories are skipped. It is computed once per process (a few ms). Editing
any of these files, even a comment, therefore starts a fresh set of entries:
a few needless rebuilds are the price of never reading an entry built by
other code. Whole packages are hashed on purpose, rather than a hand-kept
list of the modules that build Cspaces, which would silently go stale.

The libraries: the versions of numpy, Pinocchio (module ``pinocchio``,
package ``pin``), coal and numba, Python's major.minor version, and which
kernels run (compiled or NumPy), since any of them may change the kinematics,
distances or floating-point results.
:data:`CACHE_FORMAT` stays for changes of the entry layout itself.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import importlib.metadata
import json
import os
import sys
import threading
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from planner._version import __version__
from planner.cspace.build import ProgressFn, build_cspace
from planner.cspace.graph import ArmCspace, cspace_from_arrays
from planner.cspace.lazy import LazyCspace, merge_snapshots
from planner.cspace.options import CspaceOptions
from planner.errors import PlannerError
from planner.files import atomic_path
from planner.world import Obstacles, obstacle_json
from planner.world.grid import Grid
from planner.world.self_pairs import (
    adopt_matrix,
    matrix_fits,
    matrix_from_json,
    matrix_json,
    self_collision_matrix,
)
from robots import LinkCapsule, Robot, RobotError

__all__ = [
    "ARM_FORMAT",
    "CACHE_FORMAT",
    "CspaceCache",
    "arm_key",
    "cspace_key",
    "default_cache_dir",
    "library_versions",
    "package_roots",
    "source_digest",
    "source_files",
    "source_hash",
]

#: Bumped whenever the entries change layout or meaning (old entries are then
#: never read). Code and library changes need no bump: :func:`source_hash` and
#: :func:`library_versions` are in the key too.
CACHE_FORMAT = "cspace/3"

#: The packages whose code is hashed into the key (:func:`source_hash`).
SOURCE_PACKAGES = ("planner", "robots")

#: The libraries whose versions are part of the key: (module, distribution).
KEY_LIBRARIES = (("numpy", "numpy"), ("pinocchio", "pin"), ("coal", "coal"))


def package_roots(packages: Sequence[str] = SOURCE_PACKAGES) -> list[Path]:
    """The directories of the imported ``packages`` (from their ``__file__``)."""
    roots = []
    for name in packages:
        file = getattr(importlib.import_module(name), "__file__", None)
        if file is None:
            raise RuntimeError(f"cannot locate the sources of package {name!r}")
        roots.append(Path(file).resolve().parent)
    return roots


def source_files(roots: Iterable[Path] | None = None) -> list[tuple[str, Path]]:
    """Every ``.py`` file under ``roots`` (default :func:`package_roots`), recursively.

    Returns ``(relative path, file)`` pairs sorted by the relative path, which
    starts with the package's directory name (``"planner/cspace.py"``) and uses
    ``/`` on every platform. ``__pycache__`` and hidden directories are skipped.
    """
    out = []
    for root in package_roots() if roots is None else roots:
        root = Path(root)
        for f in root.rglob("*.py"):
            rel = f.relative_to(root.parent)
            if any(p == "__pycache__" or p.startswith(".") for p in rel.parts[:-1]):
                continue
            if f.is_file():
                out.append((rel.as_posix(), f))
    return sorted(out)


def source_digest(files: Iterable[tuple[str, Path]]) -> str:
    """SHA-256 (hex) of ``files``' relative paths and bytes, in the given order."""
    h = hashlib.sha256()
    for rel, f in files:
        data = Path(f).read_bytes()
        name = rel.encode()
        h.update(b"%d:%s\0%d\0" % (len(name), name, len(data)))
        h.update(data)
    return h.hexdigest()


@functools.cache
def source_hash() -> str:
    """SHA-256 (hex) of the code that builds Cspaces; computed once per process."""
    return source_digest(source_files())


def _version(module: str, dist: str) -> str:
    mod = importlib.import_module(module)
    version = getattr(mod, "__version__", None)
    if version is None:
        try:
            version = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            version = "unknown"
    return str(version)


def library_versions() -> dict[str, str]:
    """Versions of Python (major.minor), numpy, pinocchio, coal and numba, and the kernels.

    ``kernels`` is :func:`planner.ssv.batch.kernel_backend` (the compiled IK
    agrees with NumPy's to 1e-8 rad, not bit for bit, so an entry built with
    one is not read with the other); ``numba`` is its version, or ``none``.
    """
    from planner.ssv.batch import kernel_backend

    out = {"python": f"{sys.version_info.major}.{sys.version_info.minor}"}
    for module, dist in KEY_LIBRARIES:
        out[module] = _version(module, dist)
    try:
        out["numba"] = _version("numba", "numba")
    except ImportError:
        out["numba"] = "none"
    out["kernels"] = kernel_backend()
    return out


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
    h.update(f"code {source_hash()}\n".encode())
    h.update(f"libs {json.dumps(library_versions(), sort_keys=True)}\n".encode())
    h.update(Path(robot.urdf_path).read_bytes())
    srdf = robot.srdf_path
    if srdf is not None:  # its disabled pairs decide the self-collision checks
        h.update(Path(srdf).read_bytes())
    fitted = any(c.source == "fit" for c in robot.capsules)
    if options.collision == "urdf" or fitted:  # the meshes decide (model, or exact self pairs)
        for data in _mesh_files(robot):
            if data is not None:
                h.update(data)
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


#: Bumped whenever arm-model entries (:meth:`CspaceCache.arm_model`) change layout or meaning.
ARM_FORMAT = "arm/1"


def _mesh_files(robot: Robot) -> list[bytes | None]:
    """The bytes of each collision object's mesh file, in order (None: not a mesh file)."""
    out: list[bytes | None] = []
    for g in robot.geometry_model.geometryObjects:
        mesh = getattr(g, "meshPath", "")
        out.append(Path(mesh).read_bytes() if mesh and Path(mesh).is_file() else None)
    return out


#: Distributions the fit may use besides :data:`KEY_LIBRARIES`: scipy's hulls, trimesh's
#: mesh reader, and the assimp that Pinocchio and coal read the meshes with.
_ARM_LIBRARIES = ("scipy", "trimesh", "cmeel-assimp")


def _dist_version(dist: str) -> str:
    """An installed distribution's version, without importing it ("none": not installed)."""
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "none"


def arm_key(robot: Robot) -> str:
    """The cache key of an arm description's fitted capsules and self pairs (hex SHA-256).

    What they are made from: the code and libraries (as for :func:`cspace_key`,
    with the versions of :data:`_ARM_LIBRARIES`, read without importing them), the URDF's, the
    SRDF's and the meshes' bytes, and the end-effector frame (it decides the
    chain); each part with its length. Not the base pose: the capsules live in
    the joint frames, and the pair judgements move with the base only by
    rounding. Known without fitting anything.
    """
    h = hashlib.sha256()

    def part(data: bytes) -> None:
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)

    libs = {**library_versions(), **{d: _dist_version(d) for d in _ARM_LIBRARIES}}
    part(f"ssvplan {__version__} {ARM_FORMAT}".encode())
    part(f"code {source_hash()}".encode())
    part(f"libs {json.dumps(libs, sort_keys=True)}".encode())
    part(Path(robot.urdf_path).read_bytes())
    srdf = robot.srdf_path
    part(b"srdf:1" if srdf is not None else b"srdf:0")
    if srdf is not None:
        part(Path(srdf).read_bytes())
    for data in _mesh_files(robot):
        part(b"" if data is None else data)
    part(json.dumps({"ee": robot.ee_frame}).encode())
    return h.hexdigest()


def _arm_arrays(robot: Robot) -> dict[str, np.ndarray]:
    """An arm-model entry: the fitted capsules (hull corners concatenated) and the matrix."""
    caps = robot.capsules
    hulls = [c.hull if c.hull is not None else np.zeros((0, 3)) for c in caps]
    start = np.zeros(len(caps) + 1, dtype=np.int64)
    np.cumsum([len(x) for x in hulls], out=start[1:])
    return {
        "name": np.array([c.name for c in caps]), "link": np.array([c.link for c in caps]),
        "joint": np.array([c.joint for c in caps], dtype=np.int64),
        "a": np.array([c.a for c in caps]), "b": np.array([c.b for c in caps]),
        "radius": np.array([c.radius for c in caps]),
        "has_hull": np.array([c.hull is not None for c in caps]),
        "hull_start": start, "hull": np.concatenate(hulls).reshape(-1, 3),
        "matrix": np.array(matrix_json(self_collision_matrix(robot))),
    }


def _arm_capsules(z: dict[str, np.ndarray]) -> tuple[LinkCapsule, ...]:
    """The capsules of an entry (:func:`_arm_arrays`).

    Raises:
        ValueError: Arrays that do not fit together.
    """
    k = len(z["name"])
    start = z["hull_start"]
    if not (len(z["link"]) == len(z["joint"]) == len(z["radius"]) == len(z["has_hull"]) == k
            and z["a"].shape == z["b"].shape == (k, 3) and start.shape == (k + 1,)
            and start[0] == 0 and np.all(np.diff(start) >= 0) and start[-1] == len(z["hull"])
            and z["has_hull"].dtype == np.bool_):
        raise ValueError("the arrays do not fit together")
    return tuple(
        LinkCapsule(str(z["name"][i]), str(z["link"][i]), int(z["joint"][i]), z["a"][i],
                    z["b"][i], float(z["radius"][i]), "fit",
                    z["hull"][start[i]:start[i + 1]] if z["has_hull"][i] else None)
        for i in range(k))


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
        #: Arm-model entries (:meth:`arm_model`) taken and made.
        self.arm_hits = 0
        self.arm_misses = 0
        self._counting = threading.Lock()  # (the arms of a cell are built side by side)
        self._outcome = threading.local()  # per thread: whether its last look-up was a hit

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
        *,
        arm: str | None = None,
    ) -> ArmCspace:
        """The cached Cspace, or a new one (then stored).

        A corrupt entry is rebuilt; a folder that cannot be written only costs
        the caching (a warning on stderr), never the plan. ``arm`` names the
        arm in its scenario, for subclasses that record the calls (the arms of a
        cell may be looked up from several threads at once).
        """
        if options.orientation == "fixed" and rotation is None:
            rotation = robot.ee_pose(start_q)[:3, :3]  # what build_cspace would use
        key = cspace_key(robot, grid, obstacles, start_q, options, rotation)
        path = self.path(key)
        with self.entry_lock(key):
            if path.is_file():
                try:
                    with np.load(path, allow_pickle=False) as z:
                        arrays = {k: z[k] for k in z.files}
                    cs = cspace_from_arrays(robot, grid, options, start_q, rotation, arrays)
                    self._count(hit=True)
                    return cs
                except Exception:  # noqa: BLE001 - any unreadable entry is rebuilt
                    with contextlib.suppress(OSError):  # a read-only folder keeps it
                        path.unlink(missing_ok=True)
            cs = build_cspace(robot, grid, obstacles, start_q, options=options,
                              rotation=rotation, progress=progress)
            self._count(hit=False)
            try:
                self._store(path, cs)
            except OSError as exc:
                print(f"ssvplan: warning: Cspace cache not written ({exc})", file=sys.stderr)
            return cs

    def lazy(self, robot: Robot, grid: Grid, obstacles: Obstacles, start_q: np.ndarray,
             options: CspaceOptions, rotation: np.ndarray | None) -> LazyCspace:
        """A lazy Cspace that knows what earlier runs of the same inputs evaluated.

        The entry (``cspace-lazy-<key>.npz``, with the key of :func:`cspace_key`
        for the same inputs; the ``lazy`` name keeps it apart from a full build's)
        holds the nodes and edges evaluated so far (:meth:`LazyCspace.snapshot`);
        the Cspace takes them instead of evaluating them again, with the same
        results and counts (:meth:`LazyCspace.restore`), and
        :meth:`LazyCspace.persist` writes back the union of the entry as it is
        then (another run may have added to it) and what this run knows. An
        unreadable entry is dropped; a folder that cannot be read or written
        only costs the caching, never the plan.
        """
        cs = LazyCspace(robot, grid, obstacles, start_q, options=options, rotation=rotation)
        key = "lazy-" + cspace_key(robot, grid, obstacles, start_q, options, cs.rotation)
        path = self.path(key)
        with self.entry_lock(key):
            restored = cs.restore(self._read_lazy(path))
        self._count(hit=bool(restored))

        def persist(c: LazyCspace) -> None:
            try:
                with self.entry_lock(key):
                    snap = c.snapshot()
                    old = self._read_lazy(path)
                    if old and c.fits(old):
                        snap = merge_snapshots(snap, old)
                    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
                        np.savez(fh, **snap)
            except Exception as exc:  # noqa: BLE001 - the cache never costs the plan
                print(f"ssvplan: warning: lazy Cspace cache not written ({exc})", file=sys.stderr)

        cs.persist_to = persist
        return cs

    def arm_path(self, key: str) -> Path:
        """File of an arm-model entry (:func:`arm_key`): the entry ``"arm-" + key``."""
        return self.path("arm-" + key)

    def arm_model(self, robot: Robot) -> bool | None:
        """The arm's fitted capsules and self-collision matrix, from the cache or made and stored.

        Fitting the capsules to the meshes and judging the link pairs on them
        (:func:`planner.world.self_pairs.self_collision_matrix`) takes about a
        second per arm description, each process anew; an entry
        (``cspace-arm-<key>.npz``, :func:`arm_key`) keeps them, so a later process takes
        them (:meth:`robots.Robot.adopt_fitted_capsules`,
        :func:`planner.world.self_pairs.adopt_matrix`) instead, the same
        capsules and pairs, bit for bit. An entry that is unreadable or does
        not fit the arm is made again; a folder that cannot be written only
        costs the caching (a warning on stderr). Counted in :attr:`arm_hits` and
        :attr:`arm_misses`, not with the Cspaces.

        Returns:
            True: taken from the cache; False: made here (and stored); None:
            nothing to keep (URDF capsules, made already in this process, or an
            arm whose geometry cannot be fitted: the caller's own checks say why).
        """
        if not robot.fits_capsules or robot.capsules_fitted:
            return None
        try:
            key = arm_key(robot)
            lock = self.entry_lock("arm-" + key)
            with lock:
                return self._arm_model(robot, self.arm_path(key))
        except (OSError, PlannerError):  # an unreadable mesh, no lock, bad settings: the
            return None                  # cell's own checks report what matters

    def _arm_model(self, robot: Robot, path: Path) -> bool | None:
        """:meth:`arm_model` under the entry's lock."""
        if robot.capsules_fitted:  # (made meanwhile, by another user of the description)
            return None
        if path.is_file():
            adopted = taken = False
            try:
                with np.load(path, allow_pickle=False) as z:
                    arrays = {k: z[k] for k in z.files}
                caps = _arm_capsules(arrays)
                matrix = matrix_from_json(str(arrays["matrix"]), robot)
                # all or nothing: the matrix first (it needs no capsules), then the capsules
                adopted = matrix_fits(robot, matrix) and robot.adopt_fitted_capsules(caps)
                taken = adopted and adopt_matrix(robot, matrix)
            except Exception:  # noqa: BLE001 - any unreadable entry is made again
                taken = False
            if taken:
                self._count_arm(hit=True)
                return True
            if adopted:  # the capsules taken, the matrix not (another one is kept): undo
                robot.forget_fitted_capsules()
            with contextlib.suppress(OSError):  # a read-only folder keeps it
                path.unlink(missing_ok=True)
        try:
            arrays = _arm_arrays(robot)
        except RobotError:  # no geometry to fit: the cell's checks report it
            return None
        self._count_arm(hit=False)
        try:
            with atomic_path(path) as tmp, open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
        except OSError as exc:
            print(f"ssvplan: warning: arm cache not written ({exc})", file=sys.stderr)
        return False

    def _count_arm(self, *, hit: bool) -> None:
        with self._counting:
            if hit:
                self.arm_hits += 1
            else:
                self.arm_misses += 1

    def _count(self, *, hit: bool) -> None:
        self._outcome.hit = hit
        with self._counting:
            if hit:
                self.hits += 1
            else:
                self.misses += 1

    @staticmethod
    def _read_lazy(path: Path) -> dict[str, np.ndarray]:
        """A lazy entry's arrays, or ``{}`` (missing or unreadable: then dropped)."""
        if not path.is_file():
            return {}
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except Exception:  # noqa: BLE001 - any unreadable entry is dropped
            with contextlib.suppress(OSError):  # a read-only folder keeps it
                path.unlink(missing_ok=True)
            return {}

    def entry_lock(self, key: str) -> contextlib.AbstractContextManager:
        """Held while one entry is looked up and, if missing, built and stored.

        None here (one process); :class:`planner.sweeps.locked_cache.LockedCspaceCache`
        makes it a lock between the processes that share the folder.
        """
        return contextlib.nullcontext()

    def _store(self, path: Path, cs: ArmCspace) -> None:
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **cs.to_arrays())
