"""A robot arm loaded from a URDF: kinematics with Pinocchio, capsule links."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from .capsules import LinkCapsule
from .chain import SUPPORTED_JOINTS, Chain
from .errors import FrameNotFound, RobotError, UnsupportedJoint, URDFError
from .native_stderr import captured_stderr
from .registry import RobotSource, resolve

__all__ = ["IKResult", "Robot", "load_robot", "pose_from_xyz_rpy"]



def singularity_measure(jac: np.ndarray) -> np.ndarray:
    """|det J| (n = 6) or the manipulability (other n) of (N, 6, n) Jacobians."""
    n = jac.shape[2]
    if n == 6:
        return np.abs(np.linalg.det(jac))
    jt = np.transpose(jac, (0, 2, 1))
    gram = jac @ jt if n > 6 else jt @ jac
    return np.sqrt(np.clip(np.linalg.det(gram), 0.0, None))


def pose_from_xyz_rpy(xyz: object = (0.0, 0.0, 0.0), rpy: object = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Homogeneous 4 x 4 pose from a translation [m] and roll-pitch-yaw [rad].

    The rotation is ``Rz(yaw) Ry(pitch) Rx(roll)``, as in URDF.
    """
    out = np.eye(4)
    out[:3, :3] = pin.rpy.rpyToMatrix(*np.asarray(rpy, dtype=float).reshape(3))
    out[:3, 3] = np.asarray(xyz, dtype=float).reshape(3)
    return out


@dataclass(frozen=True)
class IKResult:
    """Result of :meth:`Robot.ik`.

    Attributes:
        q: Configuration found (the best one, even on failure) [rad].
        success: True when both residuals are under the tolerance and q is
            inside the joint limits.
        position_error: Remaining end-effector position error [m].
        rotation_error: Remaining orientation error [rad] (0 for position only).
        iterations: Iterations used.
    """

    q: np.ndarray
    success: bool
    position_error: float
    rotation_error: float
    iterations: int


class _Description:
    """What is shared by every instance of one URDF: models, capsules, pairs."""

    def __init__(self, source: RobotSource, ee_frame: str | None) -> None:
        if source.urdf.is_dir():
            raise URDFError(source.urdf, "is a folder, not a URDF file")
        if not source.urdf.is_file():
            raise URDFError(source.urdf, "no such file")
        try:
            with captured_stderr() as noise:
                model, geom, _ = pin.buildModelsFromUrdf(
                    str(source.urdf), list(source.package_dirs)
                )
        except (RuntimeError, ValueError, OSError) as exc:
            said = noise.summary()
            raise URDFError(
                source.urdf,
                "cannot be read by Pinocchio: " + " ".join(str(exc).split())
                + (f" (the URDF parser said: {said})" if said else ""),
            ) from exc
        self.source = source
        frames = [f.name for f in model.frames]
        ee = ee_frame or source.ee_frame or model.frames[len(model.frames) - 1].name
        if not model.existFrame(ee):
            raise FrameNotFound(ee, frames, source.name)
        fid = model.getFrameId(ee)
        support = set(model.supports[model.frames[fid].parentJoint])
        lock = [j for j in range(1, model.njoints) if j not in support]
        if lock:
            model, geom = pin.buildReducedModel(model, geom, lock, pin.neutral(model))
            fid = model.getFrameId(ee)
        for j in range(1, model.njoints):
            kind = model.joints[j].shortname()
            if kind not in SUPPORTED_JOINTS:
                raise UnsupportedJoint(model.names[j], kind, source.name)
        if model.njoints <= 1:
            raise RobotError(f"robot {source.name!r}: no movable joint before frame {ee!r}")
        lo, hi = model.lowerPositionLimit, model.upperPositionLimit
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
            raise RobotError(f"robot {source.name!r}: every joint needs finite limits")
        self.model = model
        self.geom = geom
        self.ee_frame = ee
        self.ee_fid = fid
        self.ee_joint = model.frames[fid].parentJoint
        self.ee_placement = model.frames[fid].placement.homogeneous
        self.urdf_capsules = self._urdf_capsules()

    def _urdf_capsules(self) -> tuple[LinkCapsule, ...] | None:
        """Capsules read from the URDF, or None if any collision object is not one."""
        out = []
        for g in self.geom.geometryObjects:
            shape = g.geometry
            link = self.model.frames[g.parentFrame].name
            m = g.placement.homogeneous
            if isinstance(shape, coal.Capsule):
                h = shape.halfLength
            elif isinstance(shape, coal.Sphere):
                h = 0.0
            else:
                return None
            a = m[:3, :3] @ np.array([0.0, 0.0, -h]) + m[:3, 3]
            b = m[:3, :3] @ np.array([0.0, 0.0, h]) + m[:3, 3]
            out.append(LinkCapsule(g.name, link, g.parentJoint, a, b, shape.radius, "urdf"))
        return tuple(out) if out else None


_CACHE: dict[tuple[str, str | None], _Description] = {}


def load_robot(
    name_or_path: str | os.PathLike,
    *,
    base: np.ndarray | None = None,
    ee_frame: str | None = None,
    relative_to: Path | None = None,
    package_dirs: tuple[str, ...] | list[str] | None = None,
) -> Robot:
    """Load an arm by name or URDF path.

    Args:
        name_or_path: ``"six_axis_arm"`` (Table I, ours), an example-robot-data
            loader name (``"ur5"``, ``"ur10"``, ``"panda"``, ...), or a URDF path.
        base: World pose of the arm's base, 4 x 4 (default identity).
        ee_frame: End-effector frame (default: the arm's usual tool frame).
        relative_to: Folder for relative URDF paths.
        package_dirs: Folders for ``package://`` URIs (default: the file's own
            folder, plus example-robot-data's robots folder).

    Returns:
        The arm. One description loads once; every call with another ``base``
        returns a new instance sharing the model.

    Raises:
        UnknownRobot: Unknown name (the message lists the known ones).
        URDFError: Missing or malformed URDF.
        FrameNotFound: No such end-effector frame (the message lists them).
        UnsupportedJoint: A joint type the planner cannot handle.
    """
    source = resolve(name_or_path, relative_to=relative_to)
    if package_dirs is not None:
        source = RobotSource(source.name, source.urdf,
                             tuple(str(p) for p in package_dirs) + source.package_dirs,
                             source.ee_frame)
    key = (str(source.urdf), ee_frame)
    desc = _CACHE.get(key)
    if desc is None:
        desc = _Description(source, ee_frame)
        _CACHE[key] = desc
    return Robot(desc, np.eye(4) if base is None else base)


class Robot:
    """One arm standing at one base pose in the world.

    Build it with :func:`load_robot`. Joint values are in [rad] (revolute) or
    [m] (prismatic); poses are 4 x 4 homogeneous matrices in the world frame.
    """

    def __init__(self, description: _Description, base: np.ndarray) -> None:
        """Wrap a loaded description at ``base`` (use :func:`load_robot`)."""
        base = np.array(base, dtype=float)
        if base.shape != (4, 4) or not np.all(np.isfinite(base)):
            raise RobotError(f"base must be a finite 4 x 4 pose, got shape {base.shape}")
        r = base[:3, :3]
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-9) or np.linalg.det(r) < 0:
            raise RobotError("base rotation is not a rotation matrix")
        base.setflags(write=False)
        self._d = description
        self.base = base
        self.model = description.model
        self.data = self.model.createData()
        self.chain = Chain(self.model, base, description.source.name)

    # -- description ------------------------------------------------------------------
    @property
    def name(self) -> str:
        """Short name of the description."""
        return self._d.source.name

    @property
    def urdf_path(self) -> Path:
        """Absolute path of the URDF loaded."""
        return self._d.source.urdf

    @property
    def srdf_path(self) -> Path | None:
        """The arm's SRDF (disabled collision pairs), or None."""
        return self._d.source.srdf

    @property
    def package_dirs(self) -> tuple[str, ...]:
        """Folders ``package://`` URIs resolve against."""
        return self._d.source.package_dirs

    @property
    def ee_frame(self) -> str:
        """Name of the end-effector frame."""
        return self._d.ee_frame

    @property
    def nq(self) -> int:
        """Number of joints."""
        return self.model.nq

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the joints in configuration order."""
        return tuple(self.model.names[1:])

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits [rad or m]."""
        return self.model.lowerPositionLimit.copy()

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits [rad or m]."""
        return self.model.upperPositionLimit.copy()

    @property
    def geometry_model(self) -> pin.GeometryModel:
        """The URDF's own collision objects (Pinocchio geometry model)."""
        return self._d.geom

    def with_base(self, base: np.ndarray) -> Robot:
        """The same arm at another base pose."""
        return Robot(self._d, base)

    # -- kinematics (Pinocchio) -------------------------------------------------------
    def _check_q(self, q: object) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.nq,):
            raise RobotError(f"robot {self.name!r}: q needs {self.nq} values, got {q.size}")
        return q

    def frame_pose(self, q: object, frame: str | None = None) -> np.ndarray:
        """World pose of a frame (default: the end effector), 4 x 4."""
        q = self._check_q(q)
        name = frame or self.ee_frame
        if not self.model.existFrame(name):
            raise FrameNotFound(name, [f.name for f in self.model.frames], self.name)
        fid = self.model.getFrameId(name)
        pin.forwardKinematics(self.model, self.data, q)
        return self.base @ pin.updateFramePlacement(self.model, self.data, fid).homogeneous

    def ee_pose(self, q: object) -> np.ndarray:
        """World pose of the end effector, 4 x 4."""
        return self.frame_pose(q)

    def ee_position(self, q: object) -> np.ndarray:
        """World position of the end effector [m]."""
        return self.frame_pose(q)[:3, 3]

    def jacobian(self, q: object) -> np.ndarray:
        """6 x n end-effector Jacobian in world axes (linear rows first).

        Rows 0-2 map joint rates to the linear velocity of the frame origin
        [m/s], rows 3-5 to its angular velocity [rad/s].
        """
        q = self._check_q(q)
        j = pin.computeFrameJacobian(
            self.model, self.data, q, self._d.ee_fid, pin.LOCAL_WORLD_ALIGNED
        )
        r = self.base[:3, :3]
        return np.vstack([r @ j[:3], r @ j[3:]])

    def jacobian_det(self, q: object) -> float:
        """The determinant of J for six joints (signed), the manipulability otherwise.

        The manipulability is sqrt(det(J J^T)) for more than six joints and
        sqrt(det(J^T J)) (the product of J's singular values) for fewer. For a
        6R arm the value has units [m^3] (three linear rows); a base rotation
        does not change it. Singularity checks use its absolute value.
        """
        return float(singularity_measure(self.jacobian(q)[None])[0] if self.nq != 6
                     else np.linalg.det(self.jacobian(q)))

    def neutral(self) -> np.ndarray:
        """The middle of the joint limits [rad], clipped at zero where it is inside."""
        mid = 0.5 * (self.model.lowerPositionLimit + self.model.upperPositionLimit)
        zero_ok = (self.model.lowerPositionLimit <= 0) & (self.model.upperPositionLimit >= 0)
        return np.where(zero_ok, 0.0, mid)

    def ik(
        self,
        position: object,
        *,
        rotation: np.ndarray | None = None,
        seed: object | None = None,
        tolerance: float = 1e-9,
        max_iterations: int = 200,
        restarts: int = 16,
    ) -> IKResult:
        """Numerical IK (damped least squares, seeded, inside the joint limits).

        Args:
            position: Target end-effector position in the world [m].
            rotation: Optional fixed end-effector orientation (3 x 3, world).
            seed: Start configuration (default :meth:`neutral`).
            tolerance: Position [m] and rotation [rad] tolerance.
            max_iterations: Iteration cap.
            restarts: If the seeded attempt fails, up to this many more
                attempts from deterministic pseudo-random seeds inside the
                limits, until one succeeds; on failure the attempt with the
                smallest residual is returned.

        Returns:
            The configuration and residuals; ``success`` is False instead of a
            wrong answer when the target is out of reach or outside the limits.
        """
        s = self.neutral() if seed is None else self._check_q(seed)
        rot = None if rotation is None else np.asarray(rotation, dtype=float)
        seeds = [s]
        if restarts > 0:
            rng = np.random.default_rng(0)
            seeds += list(rng.uniform(self.lower, self.upper, (restarts, self.nq)))
        best: IKResult | None = None
        found: list[IKResult] = []
        for k, s0 in enumerate(seeds):
            res = self._ik_once(position, rot, s0, tolerance, max_iterations)
            if res.success:
                found.append(res)
                if k == 0:
                    break
            elif best is None or (res.position_error + res.rotation_error
                                  < best.position_error + best.rotation_error):
                best = res
            if k >= 1 and found:
                break
        if found:  # the successful answer nearest the seed
            return min(found, key=lambda r: float(np.abs(r.q - s).sum()))
        if best is None:  # the first seed either succeeds or sets best; never reached
            raise RobotError(f"robot {self.name!r}: IK was given no seed")
        return best

    def _ik_once(
        self, position: object, rotation: np.ndarray | None, seed: np.ndarray,
        tolerance: float, max_iterations: int,
    ) -> IKResult:
        """One damped-least-squares run: :meth:`robots.chain.Chain.ik` for one target.

        There is one DLS implementation (the batched one the Cspace uses); the
        result is checked with Pinocchio's forward kinematics, which is
        independent of it, so a wrong answer is never reported as success.
        """
        target = np.asarray(position, dtype=float).reshape(3)
        res = self.chain.ik(
            self._d.ee_joint, self._d.ee_placement, target[None],
            np.asarray(seed, dtype=float)[None], target_rotation=rotation,
            tolerance=tolerance, max_iterations=max_iterations,
        )
        q = res.q[0].copy()
        # the residuals by Pinocchio: independent of the batched kinematics; twice the
        # tolerance leaves room for the two FKs' rounding (~1e-16 m) near convergence
        pose = self.ee_pose(q)
        e_p = float(np.linalg.norm(pose[:3, 3] - target))
        e_r = 0.0
        if rotation is not None:
            rot = np.asarray(rotation, dtype=float)
            e_r = float(np.linalg.norm(pin.log3(rot @ pose[:3, :3].T)))
        ok = bool(res.success[0]) and e_p <= 2 * tolerance and e_r <= 2 * tolerance
        return IKResult(q, ok, e_p, e_r, res.iterations)

    @property
    def ee_joint(self) -> int:
        """Index of the joint carrying the end-effector frame."""
        return self._d.ee_joint

    @property
    def ee_placement(self) -> np.ndarray:
        """End-effector frame in its joint frame, 4 x 4."""
        return self._d.ee_placement

    # -- collision geometry -----------------------------------------------------------
    @property
    def capsules(self) -> tuple[LinkCapsule, ...]:
        """Capsule model of the links: the URDF's capsules, or fitted to its meshes.

        Raises:
            RobotError: The URDF has no collision geometry at all.
        """
        caps = self._d.urdf_capsules
        if caps is None:
            caps = getattr(self._d, "fitted", None)
            if caps is None:
                from .capsule_fit import fit_capsules

                caps = fit_capsules(self.model, self.geometry_model)
                self._d.fitted = caps
        if not caps:
            raise RobotError(
                f"robot {self.name!r} ({self.urdf_path}): no collision geometry; the planner "
                "needs <collision> elements on its links"
            )
        return caps

    @property
    def fits_capsules(self) -> bool:
        """True when the capsules are fitted to the URDF's geometry (not its own capsules).

        Known without fitting them (see :meth:`adopt_fitted_capsules`).
        """
        return self._d.urdf_capsules is None

    @property
    def capsules_fitted(self) -> bool:
        """True when fitted capsules are at hand for this description (fitted or adopted)."""
        return getattr(self._d, "fitted", None) is not None

    def adopt_fitted_capsules(self, caps: tuple[LinkCapsule, ...]) -> bool:
        """Take capsules fitted to this arm's geometry earlier (a disk cache) instead of fitting.

        They become the capsules of every instance of the description when they
        can be its fit: the arm fits its capsules (:attr:`fits_capsules`) and has
        none yet in this process; every capsule is a fitted one (``"fit"``) with
        finite end points, a finite positive radius and hull corners ``(n, 3)``
        (finite, at least four) or none; and they are named, ordered and carried
        as :func:`robots.capsule_fit.fit_capsules` makes them and *enclose* the
        arm's collision geometry, hulls included
        (:func:`robots.capsule_fit.capsules_enclose`): what the collision checks
        rest on is checked here, whoever made them. They need not be the capsules
        a fit would give now (that is the caller's key: the URDF's and meshes'
        bytes, the code).

        Returns:
            True when they were taken; False (nothing changed) otherwise.
        """
        if not self.fits_capsules or self.capsules_fitted or not caps:
            return False
        for c in caps:
            if not (isinstance(c, LinkCapsule) and c.source == "fit"
                    and np.all(np.isfinite(c.a)) and np.all(np.isfinite(c.b))
                    and math.isfinite(c.radius) and c.radius > 0.0
                    and (c.hull is None or (c.hull.ndim == 2 and c.hull.shape[1] == 3
                                            and len(c.hull) >= 4
                                            and np.all(np.isfinite(c.hull))))):
                return False
        from .capsule_fit import capsules_enclose

        try:
            if not capsules_enclose(self.model, self.geometry_model, caps):
                return False
        except (RobotError, RuntimeError, ValueError):  # a degenerate hull, an odd mesh
            return False
        self._d.fitted = tuple(caps)
        return True

    def forget_fitted_capsules(self) -> None:
        """Drop adopted (or fitted) capsules of the description: the next use fits them again.

        For a cache that adopted capsules and then could not keep the rest of its
        entry; only before anything used them (nothing else is reset).
        """
        if self.fits_capsules:
            self._d.fitted = None

    @cached_property
    def _capsule_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        caps = self.capsules
        joints = np.array([c.joint for c in caps], dtype=int)
        a = np.stack([c.a for c in caps])
        b = np.stack([c.b for c in caps])
        r = np.array([c.radius for c in caps])
        return joints, a, b, r

    @property
    def capsule_radii(self) -> np.ndarray:
        """Radii of :attr:`capsules` [m]."""
        return self._capsule_arrays[3]

    def capsules_in_world(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """Capsule segments in the world for one or N configurations.

        Args:
            q: One configuration (nq,) or N configurations (N, nq).

        Returns:
            End points, shape (K, 2, 3) or (N, K, 2, 3) [m], and radii (K,) [m].
        """
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        joints, a, b, r = self._capsule_arrays
        rot, pos = self.chain.joint_poses(np.atleast_2d(q))
        seg = np.empty((rot.shape[0], len(joints), 2, 3))
        for k, j in enumerate(joints):  # K is small; each step is (N, 3) work
            rj, pj = rot[:, j], pos[:, j]
            for e, end in enumerate((a[k], b[k])):
                acc = pj.copy()
                for c in range(3):
                    if end[c] != 0.0:
                        acc += rj[:, :, c] * end[c]
                seg[:, k, e] = acc
        return (seg[0] if single else seg), r

    def collision_objects(self, q: object) -> list[tuple[str, coal.CollisionGeometry, np.ndarray]]:
        """The URDF's own collision objects at ``q``: (name, coal geometry, world pose)."""
        q = self._check_q(q)
        gdata = self.geometry_model.createData()
        pin.updateGeometryPlacements(self.model, self.data, self.geometry_model, gdata, q)
        return [
            (g.name, g.geometry, self.base @ gdata.oMg[i].homogeneous)
            for i, g in enumerate(self.geometry_model.geometryObjects)
        ]

    @cached_property
    def self_pair_candidates(self) -> np.ndarray:
        """Capsule index pairs (i, j), i < j, that may self-collide by topology.

        Excludes capsules on the same joint and on adjacent joints (parent and
        child), like an SRDF's ``Adjacent`` entries, and the link pairs the
        arm's own SRDF disables (example-robot-data ships one for UR arms and
        Panda), when it has one. Pairs that touch in every
        configuration are removed on top of this by the planner
        (:func:`planner.world.bodies.self_collision_pairs`), which owns distances.
        """
        caps = self.capsules
        parents = self.model.parents
        disabled = _srdf_disabled(self._d.source.srdf)
        out = [
            (i, j)
            for i in range(len(caps))
            for j in range(i + 1, len(caps))
            if caps[i].joint != caps[j].joint
            and parents[caps[i].joint] != caps[j].joint
            and parents[caps[j].joint] != caps[i].joint
            and frozenset((caps[i].link, caps[j].link)) not in disabled
        ]
        arr = np.array(out, dtype=int).reshape(-1, 2)
        arr.setflags(write=False)
        return arr

    def __repr__(self) -> str:
        """Name, joints and base position."""
        return f"Robot({self.name!r}, nq={self.nq}, base_xyz={self.base[:3, 3].tolist()})"


def _srdf_disabled(srdf: Path | None) -> set[frozenset[str]]:
    """Link pairs an SRDF disables (``<disable_collisions link1= link2=/>``)."""
    if srdf is None:
        return set()
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(srdf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise URDFError(srdf, f"cannot read the SRDF: {exc}") from exc
    return {
        frozenset((e.get("link1", ""), e.get("link2", "")))
        for e in root.iter("disable_collisions")
    }
