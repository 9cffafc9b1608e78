"""A self-contained HTML replay of a planner result: all arms moving together, in 3-D.

:func:`write_html` writes ONE file that opens offline (no network, no CDN,
no external fonts). The 3-D view is meshcat's three.js viewer: its prebuilt
bundle ``meshcat/viewer/dist/main.min.js`` ships inside the ``meshcat`` Python
package (a dependency of ssvplan, never copied into this repository) and is
inlined into the page. The scene is built here in Python with meshcat's own
command and geometry classes (:class:`meshcat.commands.SetObject`,
``SetTransform``, ``SetProperty``, ``SetAnimation``, :mod:`meshcat.geometry`,
:mod:`meshcat.animation`), lowered to the msgpack bytes that the page hands to
``viewer.handle_command_bytearray`` -- what meshcat's ``static_html()`` does,
without its ZMQ server.

The scene:

* every arm's VISUAL geometry (the URDF's ``<visual>`` elements through
  Pinocchio's visual geometry model: meshes such as the DAE/STL files of
  example-robot-data's UR5 and Panda, or primitives such as the cylinders and
  spheres of the paper's six-axis arm), merged per joint, simplified by
  vertex clustering to at most ``max_faces`` triangles per joint and embedded
  as binary buffers (float32 positions, int8 normals, 16/32-bit indices), in
  the arm's colour;
* the arm's collision model (its capsules) as a second layer, hidden by
  default (a check box; meshcat's scene tree GUI toggles every node too);
* the obstacles (spheres, capsules, rounded plates drawn as their bounding
  boxes), start and goal markers of the end effectors, end-effector trails,
  and a floor grid sized to the scene (in place of meshcat's 20 m grid).

The motion is a meshcat animation of every joint's world pose, computed here
with the arm's forward kinematics: when the result has a trajectory
(``"cycle_time_s"`` and ``robots[i]["trajectory"]``, see
:mod:`planner.output.joint_plot`) it is sampled at ``fps`` keyframes per
second of trajectory time (linear between the trajectory samples: the
certified motion) and played at real speed; without one (older or failed
results) the lockstep rows ``robots[i]["path"]["q"]`` are played at a
nominal 1 tick = 1 s with
``steps_per_edge`` keyframes per tick (linear joint interpolation), and the
page says so. The uncoordinated lockstep rows (and, with a trajectory, the
coordinated lockstep rows) are further replays to choose from. The page's own
controls: play/pause, a time slider, a clock (current time and cycle time
[s]), a speed selector (0.25x to 4x), the replay choice, layer check boxes,
a legend with the status (and failure), and the minimum arm-arm capsule
distance now and over time.

Test hooks: after its first render the page sets ``window.ssvplanViewer =
{frames, ready: true, sceneObjects, duration, run, ...}`` and writes the
same into the attributes of ``#ssvplan-status`` (``data-ready``,
``data-frames``, ``data-duration``, ``data-run``, ``data-scene-objects``:
meshes and lines under ``/ssvplan``, ``data-network``: resources fetched over
http(s), always 0; ``data-probe``: where the animation put the last moving
joint of the first arm [m]; the layer check boxes); a JavaScript error puts
``SSVPLAN-JS-ERROR`` into the document title. The URL hash may set
``run=N``, ``t=SECONDS``, ``frame=N``, ``speed=X``, ``capsules`` and
``pause``.

The page is put together from files shipped beside this module
(``viewer.html`` with the slots ``@@TITLE@@``, ``@@CSS@@``, ``@@DATA@@``,
``@@BUNDLE@@`` and ``@@JS@@``; ``viewer.css``; ``viewer.js``), read with
:mod:`importlib.resources`, and written atomically
(:func:`planner.files.write_text_atomic`).

:func:`view_main` is the ``ssvplan view RESULT.json [--out FILE.html]
[--open]`` command.
"""

from __future__ import annotations

import argparse
import base64
import functools
import html
import json
import math
import re
import warnings
import webbrowser
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.errors import PlannerError
from planner.files import write_text_atomic
from planner.output.joint_plot import Trajectory, read_trajectory
from planner.output.replay import Arm, ee_positions, load_arms, lockstep_motion, min_arm_distance
from planner.results import check_result, clearance_of, read_result

if TYPE_CHECKING:  # pragma: no cover
    import trimesh

    from robots import Robot

__all__ = ["view_main", "write_html", "write_html_from_file"]

#: Units of the embedded distances [m] (0.1 mm).
_UNIT = 1e-4

#: Root of everything ssvplan puts into meshcat's scene tree.
_ROOT = "ssvplan"

#: Colour of the obstacles.
_OBSTACLE_COLOUR = 0x8A94A6

#: Crease angle above which mesh normals are not smoothed across an edge [rad].
_CREASE = math.radians(35.0)

#: The bundle inside the meshcat package.
_BUNDLE = "viewer/dist/main.min.js"


# -- meshcat ------------------------------------------------------------------------------
@functools.cache
def _mc() -> Any:
    """The Python modules of meshcat (imported on first use: they pull in zmq and IPython).

    Returns:
        A namespace with ``geometry``, ``commands``, ``animation``, ``Path``
        and ``umsgpack``.

    Raises:
        PlannerError: meshcat is not installed.
    """
    try:
        with warnings.catch_warnings():  # meshcat imports its (unused) server: zmq warnings
            warnings.simplefilter("ignore", DeprecationWarning)
            import umsgpack
            from meshcat import animation, commands, geometry
            from meshcat.path import Path as McPath
    except ImportError as exc:  # pragma: no cover - a dependency of ssvplan
        raise PlannerError(
            f"the HTML view needs the meshcat package (pip install meshcat): {exc}"
        ) from exc

    class NS:
        pass

    ns = NS()
    ns.geometry, ns.commands, ns.animation = geometry, commands, animation
    ns.Path, ns.umsgpack = McPath, umsgpack
    return ns


@functools.cache
def _bundle() -> str:
    """The prebuilt meshcat viewer (three.js included), as shipped in the meshcat package.

    Returns:
        The text of ``meshcat/viewer/dist/main.min.js``.

    Raises:
        PlannerError: The file is missing, or it contains text that would
            end the ``<script>`` element it is inlined into.
    """
    try:
        text = resources.files("meshcat").joinpath(_BUNDLE).read_text(encoding="utf-8")
    except (ModuleNotFoundError, OSError) as exc:
        raise PlannerError(
            f"meshcat's viewer bundle {_BUNDLE} is missing from the meshcat package: {exc}"
        ) from exc
    low = text.lower()
    if "</script" in low or "<!--" in low:
        raise PlannerError(
            f"meshcat's {_BUNDLE} contains '</script' or '<!--' and cannot be inlined"
        )
    return text


def _node(*parts: str) -> Any:
    """A meshcat scene path under the ssvplan root."""
    return _mc().Path((_ROOT, *parts))


def _path_text(*parts: str) -> str:
    """The same path as meshcat writes it (``/ssvplan/a/b``)."""
    return "/" + "/".join((_ROOT, *parts))


def _safe(name: str, used: set[str]) -> str:
    """A scene-tree name for ``name``: no slashes, unique within ``used``."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("._") or "item"
    out, n = stem, 1
    while out in used:
        n += 1
        out = f"{stem}_{n}"
    used.add(out)
    return out


class _Scene:
    """The lowered meshcat commands of the page, with deterministic ids."""

    def __init__(self) -> None:
        self.commands: list[str] = []
        self.objects = 0
        self._ids = 0

    def _id(self) -> str:
        self._ids += 1
        return f"00000000-0000-4000-8000-{self._ids:012x}"

    def send(self, command: Any) -> None:
        """Lower one meshcat command to msgpack and keep it (base64)."""
        self.commands.append(_packed(command))

    def add(self, parts: tuple[str, ...], obj: Any, matrix: np.ndarray | None = None) -> None:
        """Put a meshcat object at a path (and the path's node at ``matrix``)."""
        mc = _mc()
        obj.uuid = self._id()
        obj.geometry.uuid = self._id()
        obj.material.uuid = self._id()
        self.send(mc.commands.SetObject(obj, path=_node(*parts)))
        self.objects += 1
        if matrix is not None:
            self.send(mc.commands.SetTransform(np.asarray(matrix, float), _node(*parts)))


def _packed(command: Any) -> str:
    """A meshcat command as base64 text of its msgpack bytes."""
    data = _mc().umsgpack.packb(command.lower())
    return base64.b64encode(data).decode("ascii")


def _ext(array: np.ndarray) -> Any:
    """A numpy array as the msgpack extension type meshcat's viewer decodes to a typed array."""
    dt = np.dtype(array.dtype)
    codes = {("i", 1): 0x11, ("u", 1): 0x12, ("u", 2): 0x14, ("u", 4): 0x16, ("f", 4): 0x17}
    code = codes.get((dt.kind, dt.itemsize))
    if code is None:
        raise PlannerError(f"cannot embed an array of type {dt}")
    data = np.ascontiguousarray(array, dtype=dt.newbyteorder("<")).tobytes()
    return _mc().umsgpack.Ext(code, data)


def _attribute(array: np.ndarray, item: int, normalized: bool = False) -> dict[str, Any]:
    """A three.js BufferAttribute in the JSON form three's loader reads."""
    names = {
        np.dtype(np.int8): "Int8Array",
        np.dtype(np.uint16): "Uint16Array",
        np.dtype(np.uint32): "Uint32Array",
        np.dtype(np.float32): "Float32Array",
    }
    return {
        "itemSize": item,
        "type": names[np.dtype(array.dtype)],
        "array": _ext(array.reshape(-1)),
        "normalized": normalized,
    }


@dataclass
class _MeshData:
    """A triangle mesh ready to embed.

    Attributes:
        positions: Vertices (V, 3) [m], float32.
        normals: Unit normals (V, 3) scaled to int8 (x 127).
        faces: Triangles (F, 3), uint16 or uint32.
        source_faces: Triangles before simplification.
    """

    positions: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    source_faces: int

    @property
    def nbytes(self) -> int:
        """Size of the embedded buffers [byte]."""
        return self.positions.nbytes + self.normals.nbytes + self.faces.nbytes


def _geometry_class() -> type:
    """A meshcat Geometry subclass for a :class:`_MeshData` (positions, normals, index)."""
    mc = _mc()

    class PackedMesh(mc.geometry.Geometry):
        def __init__(self, data: _MeshData) -> None:
            super().__init__()
            self.data = data

        def lower(self, object_data: Any) -> dict[str, Any]:
            d = self.data
            return {
                "uuid": self.uuid,
                "type": "BufferGeometry",
                "data": {
                    "attributes": {
                        "position": _attribute(d.positions, 3),
                        "normal": _attribute(d.normals, 3, normalized=True),
                    },
                    "index": _attribute(d.faces, 1),
                },
            }

    return PackedMesh


def _mesh_object(data: _MeshData, material: Any) -> Any:
    """A meshcat Mesh of a packed triangle mesh."""
    return _mc().geometry.Mesh(_geometry_class()(data), material)


# -- meshes -------------------------------------------------------------------------------
def _cluster(vertices: np.ndarray, faces: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: merge the vertices in each cube of side ``cell`` [m].

    Returns:
        The new vertices (the mean of each cluster) and the triangles that
        keep three distinct vertices (duplicates removed).
    """
    cells = np.floor((vertices - vertices.min(axis=0)) / cell).astype(np.int64)
    span = cells.max(axis=0) + 1  # one integer per cell (1-D unique is much faster)
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, inverse = np.unique(keys, return_inverse=True)
    inverse = inverse.reshape(-1)
    n = int(inverse.max()) + 1
    new_v = np.stack(
        [np.bincount(inverse, weights=vertices[:, c], minlength=n) for c in range(3)], axis=1
    ) / np.bincount(inverse, minlength=n)[:, None]
    f = inverse[faces]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    if len(f):
        srt = np.sort(f, axis=1)
        _, first = np.unique((srt[:, 0] * n + srt[:, 1]) * n + srt[:, 2], return_index=True)
        f = f[np.sort(first)]
    used = np.unique(f)
    remap = np.full(n, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return new_v[used], remap[f]


def _simplified(mesh: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    """The mesh with at most ``max_faces`` triangles (vertex clustering), else itself."""
    import trimesh

    if len(mesh.faces) <= max_faces:
        return mesh
    v = np.asarray(mesh.vertices, float)
    f = np.asarray(mesh.faces, np.int64)
    extent = float(np.max(v.max(axis=0) - v.min(axis=0)))
    lo, hi = extent * 1e-4, extent / 4.0  # cell sizes [m]: too fine, surely coarse enough
    best = _cluster(v, f, hi)
    for _ in range(14):  # bisection on a log scale
        mid = math.sqrt(lo * hi)
        nv, nf = _cluster(v, f, mid)
        if len(nf) <= max_faces:
            hi, best = mid, (nv, nf)
        else:
            lo = mid
    return trimesh.Trimesh(best[0], best[1], process=False)


def _pack_mesh(mesh: trimesh.Trimesh, source_faces: int, smooth_all: bool = False) -> _MeshData:
    """Positions, normals (split at creases) and indices of a mesh, in embeddable types."""
    import trimesh

    if smooth_all:
        shaded = mesh
    else:
        shaded = trimesh.graph.smooth_shade(mesh, angle=_CREASE)
    v = np.asarray(shaded.vertices, np.float32)
    n = np.asarray(shaded.vertex_normals, float)
    n = np.rint(np.clip(n, -1.0, 1.0) * 127.0).astype(np.int8)
    idx = np.uint16 if len(v) < 65536 else np.uint32
    return _MeshData(v, n, np.asarray(shaded.faces).astype(idx), source_faces)


def _shape_mesh(g: Any) -> trimesh.Trimesh | None:
    """A trimesh of one Pinocchio geometry object in its joint's frame, or None.

    Primitives (sphere, cylinder, capsule, box, cone) are tessellated; meshes
    are read from their file with trimesh (scaled by ``meshScale``).
    """
    import coal
    import trimesh

    shape = g.geometry
    mesh = None
    if isinstance(shape, coal.Sphere):
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=shape.radius)
    elif isinstance(shape, coal.Capsule):
        mesh = trimesh.creation.capsule(
            height=2 * shape.halfLength, radius=shape.radius, count=[24, 12]
        )
    elif isinstance(shape, coal.Cylinder):
        mesh = trimesh.creation.cylinder(
            radius=shape.radius, height=2 * shape.halfLength, sections=32
        )
    elif isinstance(shape, coal.Cone):
        mesh = trimesh.creation.cone(radius=shape.radius, height=2 * shape.halfLength, sections=32)
        mesh.apply_translation([0.0, 0.0, -shape.halfLength])
    elif isinstance(shape, coal.Box):
        mesh = trimesh.creation.box(extents=2 * np.asarray(shape.halfSide, float))
    else:
        path = Path(str(getattr(g, "meshPath", "") or ""))
        if not path.is_file():
            return None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            loaded = trimesh.load(str(path), force="mesh")
        if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
            return None
        mesh = loaded.copy()
        scale = np.asarray(getattr(g, "meshScale", np.ones(3)), float).reshape(3)
        if not np.allclose(scale, 1.0):
            mesh.apply_transform(np.diag([*scale, 1.0]))
    mesh.apply_transform(np.asarray(g.placement.homogeneous, float))
    return mesh


@dataclass
class _ArmMeshes:
    """The embeddable meshes of one arm description, per joint.

    Attributes:
        visual: Joint index -> merged visual mesh (in the joint's frame).
        capsules: Joint index -> merged capsule mesh (in the joint's frame).
        notes: Problems met (meshes that could not be read).
    """

    visual: dict[int, _MeshData] = field(default_factory=dict)
    capsules: dict[int, _MeshData] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _capsule_mesh(a: np.ndarray, b: np.ndarray, r: float) -> trimesh.Trimesh:
    """A capsule between two points [m] of radius ``r`` [m]."""
    import trimesh

    axis = np.asarray(b, float) - np.asarray(a, float)
    length = float(np.linalg.norm(axis))
    if length < 1e-9:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=r)
    else:
        mesh = trimesh.creation.capsule(height=length, radius=r, count=[20, 10])
        rot = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis / length)
        mesh.apply_transform(rot)
    mesh.apply_translation(0.5 * (np.asarray(a, float) + np.asarray(b, float)))
    return mesh


_MESH_CACHE: dict[tuple[Any, ...], _ArmMeshes] = {}


def _arm_meshes(robot: Robot, max_faces: int) -> _ArmMeshes:
    """The visual and capsule meshes of an arm, per joint (cached per description)."""
    import pinocchio as pin
    import trimesh

    from robots.native_stderr import captured_stderr

    key = (str(robot.urdf_path), robot.ee_frame, tuple(robot.package_dirs), max_faces)
    cached = _MESH_CACHE.get(key)
    if cached is not None:
        return cached
    out = _ArmMeshes()
    try:
        with captured_stderr():
            visual = pin.buildGeomFromUrdf(
                robot.model,
                str(robot.urdf_path),
                pin.GeometryType.VISUAL,
                package_dirs=list(robot.package_dirs),
            )
        objects = list(visual.geometryObjects)
    except (RuntimeError, ValueError, OSError) as exc:
        out.notes.append(f"visual geometry not loaded ({' '.join(str(exc).split())[:200]})")
        objects = []
    per_joint: dict[int, list[trimesh.Trimesh]] = {}
    for g in objects:
        try:
            mesh = _shape_mesh(g)
        except Exception as exc:  # noqa: BLE001 - a broken mesh file must not stop the page
            out.notes.append(f"visual {g.name}: {type(exc).__name__}: {exc}"[:200])
            continue
        if mesh is None:
            out.notes.append(f"visual {g.name}: no drawable geometry")
            continue
        per_joint.setdefault(int(g.parentJoint), []).append(mesh)
    for j, meshes in sorted(per_joint.items()):
        merged = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
        source = len(merged.faces)
        out.visual[j] = _pack_mesh(_simplified(merged, max_faces), source)
    caps: dict[int, list[trimesh.Trimesh]] = {}
    for c in robot.capsules:
        caps.setdefault(int(c.joint), []).append(_capsule_mesh(c.a, c.b, float(c.radius)))
    for j, meshes in sorted(caps.items()):
        merged = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
        out.capsules[j] = _pack_mesh(merged, len(merged.faces), smooth_all=True)
    _MESH_CACHE[key] = out
    return out


# -- motion -------------------------------------------------------------------------------
@dataclass
class _Run:
    """One replay of the page.

    Attributes:
        key: ``"trajectory"``, ``"path"`` or ``"uncoordinated"``.
        label: Text of the replay choice.
        timed: True for the trajectory (real time), False for lockstep rows.
        q: Per arm, the configurations at the keyframes (F, nq) [rad]; (0, nq)
            for an arm without motion in this replay.
        fps: Keyframes per second.
        ticks: Lockstep steps (None for a trajectory).
        duration: Length of the replay [s].
    """

    key: str
    label: str
    timed: bool
    q: list[np.ndarray]
    fps: float
    ticks: int | None
    duration: float

    @property
    def frames(self) -> int:
        """Number of keyframes."""
        return max((len(q) for q in self.q), default=0)


def _trajectory_run(arms: list[Arm], traj: Trajectory, fps: float) -> _Run:
    """The trajectory sampled at ``fps`` keyframes per second (and at its end)."""
    for arm, q in zip(arms, traj.q, strict=True):
        if q.shape[1] != arm.robot.nq:
            raise PlannerError(
                f"arm {arm.name!r}: its trajectory has {q.shape[1]} joints, the arm {arm.robot.nq}"
            )
    duration = traj.cycle_time
    n = max(1, math.ceil(duration * fps - 1e-9)) if duration > 0 else 0
    times = np.linspace(0.0, duration, n + 1) if n else np.zeros(1)
    return _Run(
        "trajectory",
        "trajectory (real time)",
        True,
        traj.sample(times),
        n / duration if n else 1.0,
        None,
        duration,
    )


def _lockstep_run(arms: list[Arm], key: str, label: str, steps_per_edge: int) -> _Run | None:
    """The lockstep rows of ``key`` at 1 tick = 1 s, or None when no arm has any."""
    paths = [arm.steps(key) for arm in arms]
    ticks = max((len(p) for p in paths), default=0)
    if ticks == 0:
        return None
    return _Run(
        key,
        label,
        False,
        lockstep_motion(paths, steps_per_edge),
        float(steps_per_edge),
        ticks,
        float(ticks - 1),
    )


def _quaternions(rot: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) as unit quaternions (N, 4) in three.js order (x, y, z, w).

    Consecutive quaternions are given the same sign (no flips between keyframes).
    """
    m = rot
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    cand = np.stack(
        [
            np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0],
                      m[:, 1, 0] - m[:, 0, 1], 1.0 + tr], axis=1),
            np.stack([1.0 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2], m[:, 0, 1] + m[:, 1, 0],
                      m[:, 0, 2] + m[:, 2, 0], m[:, 2, 1] - m[:, 1, 2]], axis=1),
            np.stack([m[:, 0, 1] + m[:, 1, 0], 1.0 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2],
                      m[:, 1, 2] + m[:, 2, 1], m[:, 0, 2] - m[:, 2, 0]], axis=1),
            np.stack([m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1],
                      1.0 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2], m[:, 1, 0] - m[:, 0, 1]],
                     axis=1),
        ],
        axis=1,
    )  # (N, 4 candidates, 4); candidate c is the stable one when its big term is largest
    big = np.stack([1.0 + tr, 1.0 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2],
                    1.0 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2],
                    1.0 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2]], axis=1)
    q = cand[np.arange(len(m)), np.argmax(big, axis=1)]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q


def _track_class() -> type:
    """A meshcat AnimationTrack subclass that embeds its keys as typed arrays."""
    mc = _mc()

    class TypedTrack(mc.animation.AnimationTrack):
        """Keys as ``times``/``values`` float32 arrays (three's compact track form)."""

        def lower(self) -> dict[str, Any]:
            return {
                "name": "." + self.name,
                "type": self.jstype,
                "times": _ext(np.asarray(self.frames, np.float32)),
                "values": _ext(np.asarray(self.values, np.float32).reshape(-1)),
            }

    return TypedTrack


@dataclass
class _ArmNodes:
    """Where one arm lives in the scene tree.

    Attributes:
        name: The arm's node name (under ``/ssvplan/arms``).
        joints: Joint index -> node name of every joint that carries geometry.
        moving: Joint indices animated (those after the base).
    """

    name: str
    joints: dict[int, str]
    moving: list[int]


def _animation(run: _Run, arms: list[Arm], nodes: list[_ArmNodes]) -> str:
    """The run's joint poses as a meshcat SetAnimation command (base64 msgpack)."""
    mc = _mc()
    track = _track_class()
    anim = mc.animation.Animation(default_framerate=run.fps)
    for arm, q, nd in zip(arms, run.q, nodes, strict=True):
        if len(q) == 0 or not nd.moving:
            continue
        rot, pos = arm.robot.chain.joint_poses(q)
        frames = np.arange(len(q), dtype=np.float32)
        for j in nd.moving:
            clip = mc.animation.AnimationClip(fps=run.fps, name=f"{nd.name}/{nd.joints[j]}")
            clip.tracks["position"] = track("position", "vector3", frames, pos[:, j])
            clip.tracks["quaternion"] = track(
                "quaternion", "quaternion", frames, _quaternions(rot[:, j])
            )
            anim.clips[_node("arms", nd.name, nd.joints[j])] = clip
    return _packed(mc.commands.SetAnimation(anim, play=False, repetitions=1))


# -- page data ---------------------------------------------------------------------------
def _ints(values: np.ndarray) -> list[int]:
    """Values [m] as a flat list of integers in units of 0.1 mm."""
    return np.rint(np.asarray(values, dtype=float).reshape(-1) / _UNIT).astype(np.int64).tolist()


def _colour(hex_colour: str) -> int:
    """``#rrggbb`` as an integer."""
    return int(hex_colour.lstrip("#"), 16)


def _pose(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """A 4 x 4 pose from a rotation and a position."""
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = pos
    return out


def _obstacles(scene: _Scene, obstacles: list[dict[str, Any]]) -> list[np.ndarray]:
    """Put the obstacles into the scene; returns their extreme points [m]."""
    import trimesh

    mc = _mc()
    used: set[str] = set()
    pts: list[np.ndarray] = []
    for i, ob in enumerate(obstacles):
        name = _safe(str(ob.get("name", f"obstacle{i}")), used)
        r = float(ob["radius"])
        shape = ob["shape"]
        if shape == "sphere":
            c = np.asarray(ob["center"], float).reshape(3)
            material = mc.geometry.MeshPhongMaterial(color=_OBSTACLE_COLOUR, opacity=0.9)
            scene.add(("obstacles", name), mc.geometry.Mesh(mc.geometry.Sphere(r), material),
                      _pose(np.eye(3), c))
            pts += [c - r, c + r]
        elif shape == "capsule":
            a, b = (np.asarray(ob[k], float).reshape(3) for k in ("a", "b"))
            data = _pack_mesh(_capsule_mesh(a, b, r), 0, smooth_all=True)
            material = mc.geometry.MeshPhongMaterial(color=_OBSTACLE_COLOUR, opacity=0.9)
            scene.add(("obstacles", name), _mesh_object(data, material), np.eye(4))
            pts += [a - r, a + r, b - r, b + r]
        else:  # a rounded plate, drawn as its bounding block
            c = np.asarray(ob["center"], float).reshape(3)
            rot = np.asarray(ob["rotation"], float).reshape(3, 3)
            hx, hy = (float(v) for v in np.asarray(ob["half_extents"], float).reshape(2))
            ext = np.array([hx + r, hy + r, max(r, 1e-4)])
            material = mc.geometry.MeshPhongMaterial(color=_OBSTACLE_COLOUR, opacity=0.6)
            scene.add(("obstacles", name), mc.geometry.Mesh(mc.geometry.Box(2 * ext), material),
                      _pose(rot, c))
            corners = trimesh.creation.box(extents=2 * ext).vertices @ rot.T + c
            pts.append(np.asarray(corners))
    return pts


def _floor_grid(scene: _Scene, lo: np.ndarray, hi: np.ndarray, z: float) -> None:
    """A floor grid under the scene at height ``z`` [m], instead of meshcat's 20 m one.

    Sized to the scene (0.25 m squares, 0.5 m for large scenes; whole metres
    darker), so that its lines do not run behind the camera.
    """
    mc = _mc()
    step = 0.25 if float(np.max(hi[:2] - lo[:2])) < 3.0 else 0.5
    x0, y0 = (math.floor(v / step - 2) * step for v in lo[:2])
    x1, y1 = (math.ceil(v / step + 2) * step for v in hi[:2])
    pts, cols = [], []
    for value, is_x in [(x, True) for x in np.arange(x0, x1 + step / 2, step)] + [
        (y, False) for y in np.arange(y0, y1 + step / 2, step)
    ]:
        ends = ([value, y0, z], [value, y1, z]) if is_x else ([x0, value, z], [x1, value, z])
        pts += ends
        whole = abs(value - round(value)) < 1e-9
        cols += [[0.55, 0.58, 0.63] if whole else [0.72, 0.75, 0.79]] * 2
    line = mc.geometry.LineSegments(
        mc.geometry.PointsGeometry(np.asarray(pts, np.float32).T, np.asarray(cols, np.float32).T),
        mc.geometry.LineBasicMaterial(vertexColors=True),
    )
    scene.send(mc.commands.SetProperty("visible", False, mc.Path(("Grid",))))
    scene.add(("floor",), line)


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


def _timing_text(result: dict[str, Any]) -> str | None:
    """How the trajectory was timed (the result's top-level ``trajectory``), as short text."""
    info = result.get("trajectory")
    if not isinstance(info, dict):
        return None
    bits = []
    if isinstance(info.get("timing"), str):
        bits.append(f"{info['timing'][:40]} timing")
    rate = info.get("rate_hz")
    if isinstance(rate, (int, float)) and not isinstance(rate, bool) and math.isfinite(rate):
        bits.append(f"samples at {rate:g} Hz")
    return ", ".join(bits) or None


def _runs(
    result: dict[str, Any], arms: list[Arm], steps_per_edge: int, fps: float
) -> tuple[list[_Run], Trajectory | None]:
    """The replays of the page: the trajectory (if any), then the lockstep rows."""
    traj = read_trajectory(result)
    runs: list[_Run] = []
    if traj is not None:
        runs.append(_trajectory_run(arms, traj, fps))
    failed = result.get("status") == "failed"
    lockstep = (
        ("path", "last replanned (failed), lockstep rows" if failed else
         "coordinated, lockstep rows"),
        ("uncoordinated", "uncoordinated, lockstep rows"),
    )
    for key, label in lockstep:
        run = _lockstep_run(arms, key, label, steps_per_edge)
        if run is not None:
            runs.append(run)
    return runs, traj


def _build(
    result: dict[str, Any], steps_per_edge: int, fps: float, max_faces: int
) -> dict[str, Any]:
    """The scene commands and everything else the page shows, as JSON-ready data."""
    mc = _mc()
    arms = load_arms(result)
    runs, traj = _runs(result, arms, steps_per_edge, fps)
    scene = _Scene()
    # a light background (meshcat's default is a dark blue gradient)
    for key, value in (("top_color", [0.97, 0.975, 0.98]), ("bottom_color", [0.80, 0.82, 0.86])):
        scene.send(mc.commands.SetProperty(key, value, mc.Path(("Background",))))
    pts = _obstacles(scene, result.get("obstacles", []))

    used: set[str] = set()
    nodes: list[_ArmNodes] = []
    arm_data = []
    for k, arm in enumerate(arms):
        robot = arm.robot
        name = _safe(arm.name, used)
        meshes = _arm_meshes(robot, max_faces)
        joint_used: set[str] = set()
        joints = {
            j: _safe("base" if j == 0 else robot.model.names[j], joint_used)
            for j in sorted(set(meshes.visual) | set(meshes.capsules))
        }
        nd = _ArmNodes(name, joints, [j for j in joints if j > 0])
        nodes.append(nd)
        colour = _colour(arm.colour)
        # the first pose: the first keyframe of the first replay that moves the arm
        q0 = next((r.q[k][0] for r in runs if len(r.q[k])), robot.neutral())
        rot, pos = robot.chain.joint_poses(q0[None])
        visual_paths, capsule_paths = [], []
        for j, jn in joints.items():
            scene.send(mc.commands.SetTransform(_pose(rot[0, j], pos[0, j]),
                                                _node("arms", name, jn)))
            if j in meshes.visual:
                material = mc.geometry.MeshPhongMaterial(color=colour, shininess=40)
                scene.add(("arms", name, jn, "visual"), _mesh_object(meshes.visual[j], material))
                visual_paths.append(_path_text("arms", name, jn, "visual"))
            if j in meshes.capsules:
                material = mc.geometry.MeshLambertMaterial(
                    color=colour, opacity=0.35, transparent=True, depthWrite=False
                )
                scene.add(("arms", name, jn, "capsules"),
                          _mesh_object(meshes.capsules[j], material))
                capsule_paths.append(_path_text("arms", name, jn, "capsules"))
        for label, point, geom in (
            ("start", arm.start, mc.geometry.Sphere(0.02)),
            ("goal", arm.goal, mc.geometry.Box([0.035, 0.035, 0.035])),
        ):
            if point is None:
                continue
            material = mc.geometry.MeshPhongMaterial(color=colour, opacity=0.95)
            scene.add(("markers", name, label), mc.geometry.Mesh(geom, material),
                      _pose(np.eye(3), point))
            pts.append(point[None])
        entry = arm.entry
        lengths = {}
        for key in ("path", "uncoordinated"):
            sec = entry.get(key)
            if isinstance(sec, dict) and isinstance(sec.get("length"), (int, float)):
                lengths[key] = round(float(sec["length"]) * 1e3, 1)
        vis = meshes.visual.values()
        arm_data.append(
            {
                "name": arm.name,
                "node": _path_text("arms", name),
                "colour": arm.colour,
                "robot": robot.name,
                "visual": visual_paths,
                "capsules": capsule_paths,
                "probe": _path_text("arms", name, joints[nd.moving[-1]]) if nd.moving else None,
                "faces": int(sum(len(m.faces) for m in vis)),
                "source_faces": int(sum(m.source_faces for m in vis)),
                "notes": meshes.notes[:5],
                "length_mm": lengths,
                "metrics": _metric_items(entry.get("metrics")),
            }
        )
        pts.append(robot.base[:3, 3][None])

    run_data = []
    for i, run in enumerate(runs):
        caps, trails = [], []
        for k, (arm, q) in enumerate(zip(arms, run.q, strict=True)):
            if len(q) == 0:
                caps.append(None)
                continue
            seg, rad = arm.robot.capsules_in_world(q)
            caps.append((seg, np.asarray(rad, float)))
            pts.append(seg.reshape(-1, 3))
            ee = ee_positions(arm.robot, q)
            if len(ee) > 1:
                line = mc.geometry.Line(
                    mc.geometry.PointsGeometry(ee.T.astype(np.float32)),
                    mc.geometry.LineBasicMaterial(color=_colour(arm.colour), linewidth=2),
                )
                parts = ("trails", run.key, nodes[k].name)
                scene.add(parts, line)
                if i != 0:
                    scene.send(mc.commands.SetProperty("visible", False, _node(*parts)))
                trails.append(_path_text(*parts))
        dist = min_arm_distance(caps)
        run_data.append(
            {
                "key": run.key,
                "label": run.label,
                "timed": run.timed,
                "frames": run.frames,
                "fps": run.fps,
                "duration": run.duration,
                "ticks": run.ticks,
                "moving": [len(q) > 0 for q in run.q],
                "dist": None if dist is None else _ints(dist),
                "trails": trails,
                "animation": _animation(run, arms, nodes),
            }
        )
    allp = np.concatenate([np.asarray(p, float).reshape(-1, 3) for p in pts])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    floor = min(0.0, float(lo[2]))
    _floor_grid(scene, lo, hi, floor)
    clearance = clearance_of(result)
    return {
        "format": "ssvplan.viewer/2",
        "scenario": str(result.get("scenario", "")),
        "algorithm": str(result.get("algorithm", "")),
        "status": str(result.get("status", "")),
        "failure": _failure(result),
        "clearance_mm": None if clearance is None else round(clearance * 1e3, 1),
        "cycle_time_s": None if traj is None else traj.cycle_time,
        "timing": None if traj is None else _timing_text(result),
        "timed": traj is not None,
        "unit": _UNIT,
        "steps_per_edge": steps_per_edge,
        "fps": fps,
        "arms": arm_data,
        "runs": run_data,
        "default_run": 0,
        "scene": scene.commands,
        "objects": scene.objects,
        "bounds": {
            "center": [round(float(v), 4) for v in 0.5 * (lo + hi)],
            "radius": round(max(0.5 * float(np.linalg.norm(hi - lo)), 0.3), 4),
            "floor": round(floor, 4),
            "lo": [round(float(v), 4) for v in lo],
            "hi": [round(float(v), 4) for v in hi],
        },
    }


# -- the page ------------------------------------------------------------------------------
#: The slots of ``viewer.html``.
_SLOTS = re.compile(r"@@(TITLE|CSS|DATA|BUNDLE|JS)@@")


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

    One pass, so text put into one slot (the scenario's name, the bundle) is
    never taken for another slot.

    Args:
        title: The page title, HTML-escaped.
        data: The page data as JSON, safe inside ``<script>``.

    Returns:
        The HTML text of the page.
    """
    parts = {
        "TITLE": title,
        "CSS": _asset("viewer.css"),
        "DATA": data,
        "BUNDLE": _bundle(),
        "JS": _asset("viewer.js"),
    }
    return _SLOTS.sub(lambda m: parts[m.group(1)], _asset("viewer.html"))


def write_html(
    result: dict[str, Any],
    path: Path,
    *,
    steps_per_edge: int = 10,
    fps: float = 50.0,
    max_faces: int = 8000,
) -> Path:
    """Write the self-contained HTML replay of a result.

    Args:
        result: A ``planner.result/1`` dictionary.
        path: The HTML file to write (its folder is created if missing).
        steps_per_edge: Keyframes per lockstep tick (1 tick = 1 s) of the
            lockstep replays (>= 1).
        fps: Keyframes per second of trajectory time (> 0).
        max_faces: Most triangles of one joint's visual mesh (>= 100; larger
            meshes are simplified).

    Returns:
        The file written (atomically: an interrupted call leaves the previous
        file or none, never part of one).

    Raises:
        PlannerError: The result or its trajectory is malformed, an arm cannot
            be loaded, meshcat's viewer bundle is missing, or an option is out
            of range.
    """
    if isinstance(steps_per_edge, bool) or not isinstance(steps_per_edge, int) or (
        steps_per_edge < 1
    ):
        raise PlannerError(f"steps_per_edge must be a positive integer, got {steps_per_edge!r}")
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (
        math.isfinite(fps) and fps > 0
    ):
        raise PlannerError(f"fps must be a positive number, got {fps!r}")
    if isinstance(max_faces, bool) or not isinstance(max_faces, int) or max_faces < 100:
        raise PlannerError(f"max_faces must be an integer >= 100, got {max_faces!r}")
    check_result(result)
    _bundle()  # fail early (before the meshes) when meshcat's bundle is missing
    data = _build(result, steps_per_edge, float(fps), max_faces)
    blob = json.dumps(data, separators=(",", ":"), allow_nan=False)
    blob = blob.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    title = "ssvplan: " + (data["scenario"] or "result")
    page = _render_page(html.escape(title), blob)
    return write_text_atomic(path, page)


def write_html_from_file(
    result_json: Path,
    out: Path | None = None,
    *,
    steps_per_edge: int = 10,
    fps: float = 50.0,
    max_faces: int = 8000,
) -> Path:
    """Write the HTML replay of a result file.

    Args:
        result_json: A ``result-*.json`` file of the planner.
        out: The HTML file (default: ``result_json`` with suffix ``.html``).
        steps_per_edge: Keyframes per lockstep tick (see :func:`write_html`).
        fps: Keyframes per second of trajectory time.
        max_faces: Most triangles of one joint's visual mesh.

    Returns:
        The file written.

    Raises:
        PlannerError: Missing file, not a ``planner.result/1`` file, or an arm
            that cannot be loaded.
    """
    result_json = Path(result_json)
    result = read_result(result_json)
    out = result_json.with_suffix(".html") if out is None else Path(out)
    return write_html(result, out, steps_per_edge=steps_per_edge, fps=fps, max_faces=max_faces)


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
        "(all arms moving together in 3-D; opens offline in any browser with WebGL).",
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
        default=10,
        metavar="N",
        help="keyframes per lockstep tick when the result has no trajectory (default 10)",
    )
    parser.add_argument(
        "--fps",
        type=float,
        default=50.0,
        help="keyframes per second of trajectory time (default 50)",
    )
    parser.add_argument(
        "--max-faces",
        type=int,
        default=8000,
        metavar="N",
        help="most triangles per link mesh; larger meshes are simplified (default 8000)",
    )
    args = parser.parse_args(None if argv is None else list(argv))
    out = write_html_from_file(
        args.result,
        args.out,
        steps_per_edge=args.steps_per_edge,
        fps=args.fps,
        max_faces=args.max_faces,
    )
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
