"""Tests of the capsule fitting of link collision geometry (robots.capsule_fit)."""

from __future__ import annotations

import math
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
import trimesh

from robots import MeshError, load_robot
from robots.capsule_fit import (
    SPLIT_GAIN,
    LinkGeometry,
    _subdivide,
    capsule_volume,
    capsules_enclose,
    fit_capsule,
    fit_capsules,
    link_geometries,
)
from robots.capsules import LinkCapsule
from robots.errors import RobotError

MESH_ROBOTS = ("ur5", "ur10", "panda")


def seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances of points (n, 3) to the segment [a, b] [m], written independently."""
    ab = b - a
    den = float(ab @ ab)
    s = np.zeros(len(p)) if den == 0 else np.clip((p - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(p - a - s[:, None] * ab, axis=1)


def rot_z_to(z: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector ``z``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def coal_capsule(cap: LinkCapsule) -> tuple[coal.Capsule, coal.Transform3s]:
    """The capsule as a coal shape and its pose in the joint frame."""
    axis = cap.b - cap.a
    length = float(np.linalg.norm(axis))
    tf = coal.Transform3s()
    if length > 0:
        tf.setRotation(rot_z_to(axis / length))
    tf.setTranslation(0.5 * (cap.a + cap.b))
    return coal.Capsule(cap.radius, length), tf


def link_of(robot, g: pin.GeometryObject) -> str:
    """Link name of a collision object."""
    return robot.model.frames[g.parentFrame].name


def file_vertices(g: pin.GeometryObject) -> np.ndarray:
    """Mesh vertices read from the file, scaled and placed in the joint frame [m]."""
    v = np.asarray(trimesh.load(g.meshPath, force="mesh").vertices, dtype=float)
    v = v * np.asarray(g.meshScale).reshape(1, 3)
    m = g.placement.homogeneous
    return v @ m[:3, :3].T + m[:3, 3]


def primitive_samples(g: pin.GeometryObject, n: int = 720) -> np.ndarray:
    """Points on the extreme features of a primitive, in the joint frame [m]."""
    s = g.geometry
    m = g.placement.homogeneous
    ang = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    if isinstance(s, coal.Box):
        h = np.asarray(s.halfSide)
        local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    elif isinstance(s, coal.Cylinder):
        ring = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(n)]) * s.radius
        local = np.vstack([ring + [0, 0, -s.halfLength], ring + [0, 0, s.halfLength]])
    elif isinstance(s, coal.Sphere):
        rng = np.random.default_rng(0)
        d = rng.normal(size=(n, 3))
        local = s.radius * d / np.linalg.norm(d, axis=1, keepdims=True)
    else:
        raise AssertionError(type(s))
    return local @ m[:3, :3].T + m[:3, 3]


@pytest.fixture(scope="module", params=MESH_ROBOTS)
def mesh_robot(request):
    """A mesh robot and its fitted capsules."""
    robot = load_robot(request.param)
    return robot, robot.capsules


def test_one_or_two_fit_capsules_per_link(mesh_robot):
    robot, caps = mesh_robot
    links = []
    for g in robot.geometry_model.geometryObjects:
        if link_of(robot, g) not in links:
            links.append(link_of(robot, g))
    assert list(dict.fromkeys(c.link for c in caps)) == links
    for link in links:
        names = [c.name for c in caps if c.link == link]
        assert names in ([f"{link}_fit"], [f"{link}_fit_0", f"{link}_fit_1"]), names
    for c in caps:
        assert c.source == "fit"
        assert c.radius > 0 and np.all(np.isfinite(c.a)) and np.all(np.isfinite(c.b))
    joint = {link_of(robot, g): g.parentJoint for g in robot.geometry_model.geometryObjects}
    assert all(c.joint == joint[c.link] for c in caps)


def triangle_samples(g: pin.GeometryObject) -> np.ndarray:
    """Points on every triangle of a mesh file (corners, edge points, inner points), scaled and
    placed in the joint frame [m]: (t, s, 3)."""
    mesh = trimesh.load(g.meshPath, force="mesh")
    v = np.asarray(mesh.vertices, dtype=float) * np.asarray(g.meshScale).reshape(1, 3)
    m = g.placement.homogeneous
    v = v @ m[:3, :3].T + m[:3, 3]
    tri = v[np.asarray(mesh.faces)]  # (t, 3, 3)
    w = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (0.5, 0.5, 0), (0, 0.5, 0.5), (0.5, 0, 0.5),
         (1 / 3, 1 / 3, 1 / 3), (0.7, 0.2, 0.1), (0.1, 0.7, 0.2), (0.2, 0.1, 0.7),
         (0.25, 0.75, 0), (0.75, 0.25, 0), (0, 0.25, 0.75), (0, 0.75, 0.25)]
    return np.einsum("sk,tkd->tsd", np.array(w, dtype=float), tri)


def test_every_mesh_vertex_inside(mesh_robot):
    """Every vertex (and primitive) inside its link's capsule; with two capsules, every point
    of every triangle inside one of them (each capsule holds whole triangles)."""
    robot, caps = mesh_robot
    worst = -np.inf
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    rng = np.random.default_rng(7)
    tiny = coal.Sphere(1e-7)
    for g in robot.geometry_model.geometryObjects:
        mine = [c for c in caps if c.link == link_of(robot, g)]
        if len(mine) == 2:
            pts = triangle_samples(g).reshape(-1, 3)
        elif isinstance(g.geometry, coal.BVHModelBase):
            pts = file_vertices(g)
        else:
            pts = primitive_samples(g)
        over = np.min([seg_dist(pts, c.a, c.b) - c.radius for c in mine], axis=0)
        worst = max(worst, float(over.max()))
        assert np.all(over <= 0.0), (g.name, float(over.max()))
        shapes = [coal_capsule(c) for c in mine]
        for p in pts[rng.choice(len(pts), size=min(40, len(pts)), replace=False)]:
            tp = coal.Transform3s()
            tp.setTranslation(p)
            res.clear()
            assert min(coal.distance(tiny, tp, shape, tf, req, res)
                       for shape, tf in shapes) <= 0.0, (g.name, p)
    print(f"\n{robot.name}: worst vertex distance minus radius {worst:.3e} m")
    assert worst < 0.0


def test_hulls_hold_the_geometry(mesh_robot):
    """Each fitted capsule's hull polytope lies inside the capsule, and the hulls of a link
    together hold every point of its triangles (a box: its corners)."""
    from scipy.spatial import ConvexHull

    robot, caps = mesh_robot
    for c in caps:
        if c.hull is None:
            continue
        assert np.all(seg_dist(c.hull, c.a, c.b) <= c.radius)
    for g in robot.geometry_model.geometryObjects:
        mine = [c for c in caps if c.link == link_of(robot, g)]
        if any(c.hull is None for c in mine):
            continue
        if isinstance(g.geometry, coal.BVHModelBase):
            pts = triangle_samples(g).reshape(-1, 3)
        else:
            pts = primitive_samples(g)
        inside = np.zeros(len(pts), dtype=bool)
        for c in mine:
            eq = ConvexHull(c.hull).equations  # a.x + b <= 0 inside
            inside |= (pts @ eq[:, :3].T + eq[:, 3]).max(axis=1) <= 1e-12
        assert inside.all(), (g.name, int((~inside).sum()))


def test_ur10_upper_arm_gets_two_smaller_capsules():
    """The UR10 upper arm (the shoulder housing across the tube): two capsules with at most
    SPLIT_GAIN of the one capsule's volume; the UR10 forearm (a tapered tube) keeps one."""
    robot = load_robot("ur10")
    one = {c.link: c for c in fit_capsules(robot.model, robot.geometry_model, split=False)}
    two = [c for c in robot.capsules if c.link == "upper_arm_link"]
    assert len(two) == 2
    volume = sum(capsule_volume(c.radius, c.length) for c in two)
    ratio = volume / capsule_volume(one["upper_arm_link"].radius, one["upper_arm_link"].length)
    print(f"\nUR10 upper arm: two capsules, {ratio:.2f} of the one capsule's volume")
    assert ratio <= SPLIT_GAIN
    assert [c.link for c in robot.capsules].count("forearm_link") == 1


def test_subdivision_covers_the_triangles():
    rng = np.random.default_rng(5)
    pts = rng.normal(size=(30, 3))
    tris = rng.integers(0, 30, size=(20, 3))
    sub_pts, sub_tris = _subdivide(pts, tris, 0.3)
    edges = np.linalg.norm(sub_pts[sub_tris][:, [1, 2, 0]] - sub_pts[sub_tris], axis=2)
    assert edges.max() <= 0.3
    np.testing.assert_array_equal(sub_pts[:30], pts)
    # the pieces' areas add up to each triangle's (halving keeps the plane)
    def area(p):
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    assert area(sub_pts[sub_tris]).sum() == pytest.approx(area(pts[tris]).sum(), rel=1e-9)


def test_fit_runs_once_per_link_and_is_cached(mesh_robot, monkeypatch):
    """The fit's work, counted: one fit of each link (and one two-capsule attempt),
    deterministic, and done once per arm description (wall-clock time belongs
    in benchmarks)."""
    import robots.capsule_fit as capsule_fit

    robot, caps = mesh_robot
    calls, tries = [], []
    real, real_two = capsule_fit.fit_capsule, capsule_fit.fit_two_capsules

    def counting(geo, **kw):
        if geo.names:  # a whole link (the parts of a split have no objects of their own)
            calls.append(geo.link)
        return real(geo, **kw)

    def counting_two(geo, one=None):
        tries.append(geo.link)
        return real_two(geo, one)

    monkeypatch.setattr(capsule_fit, "fit_capsule", counting)
    monkeypatch.setattr(capsule_fit, "fit_two_capsules", counting_two)
    again = fit_capsules(robot.model, robot.geometry_model)
    links = list(dict.fromkeys(c.link for c in caps))
    assert tries == links  # one attempt per link, none repeated
    assert calls == links  # one fit per link, in order
    # Exact: the same inputs in the same process give the same floats.
    calls.clear()
    tries.clear()
    for c, d in zip(caps, again, strict=True):
        assert (c.name, c.link, c.joint, c.radius, c.source) == (
            d.name, d.link, d.joint, d.radius, d.source)
        np.testing.assert_array_equal(c.a, d.a)
        np.testing.assert_array_equal(c.b, d.b)
    # The arm keeps its fit: later reads, other base poses and a reload of the
    # same description reuse the very same tuple without fitting again.
    calls.clear()
    assert robot.capsules is caps
    assert robot.with_base(np.eye(4)).capsules is caps
    assert load_robot(robot.name).capsules is caps
    assert calls == [] and tries == []


def test_volume_close_to_convex_hull(mesh_robot):
    robot, caps = mesh_robot
    geos = {g.link: g for g in link_geometries(robot.model, robot.geometry_model)}
    lines = []
    for link in dict.fromkeys(c.link for c in caps):
        hull = trimesh.convex.convex_hull(geos[link].points).volume
        ratio = sum(capsule_volume(c.radius, c.length) for c in caps if c.link == link) / hull
        lines.append(f"{link} {ratio:.2f}")
        # The UR bases are flat plates (UR5: 0.147 x 0.184 x 0.024 m): any
        # capsule around them has a radius of at least half the plate width.
        limit = 6.0 if link == "base_link" else 4.0
        assert ratio <= limit, (link, ratio)
    print(f"\n{robot.name} capsule/hull volume: " + ", ".join(lines))


def test_robot_capsules_are_the_fit():
    robot = load_robot("ur5")
    direct = fit_capsules(robot.model, robot.geometry_model)
    assert [c.name for c in robot.capsules] == [c.name for c in direct]
    for c, d in zip(robot.capsules, direct, strict=True):
        assert c.joint == d.joint and c.radius == d.radius
        np.testing.assert_array_equal(c.a, d.a)
        np.testing.assert_array_equal(c.b, d.b)


def _cylinder_groups(robot) -> dict[str, list[pin.GeometryObject]]:
    out: dict[str, list[pin.GeometryObject]] = {}
    for g in robot.geometry_model.geometryObjects:
        out.setdefault(link_of(robot, g), []).append(g)
    return out


def test_panda_collision_cylinders_become_their_capsules():
    robot = load_robot("panda_collision")
    caps = robot.capsules
    groups = _cylinder_groups(robot)
    assert [c.link for c in caps] == list(groups)
    exact = 0
    for cap in caps:
        objs = groups[cap.link]
        cyl = [g for g in objs if isinstance(g.geometry, coal.Cylinder)]
        sph = [g for g in objs if isinstance(g.geometry, coal.Sphere)]
        # Every primitive is inside (rims sampled, spheres exact).
        for g in objs:
            d = seg_dist(primitive_samples(g), cap.a, cap.b)
            assert np.all(d <= cap.radius), g.name
        for g in sph:
            d = seg_dist(g.placement.translation[None], cap.a, cap.b)[0]
            assert d + g.geometry.radius <= cap.radius, g.name
        if len(cyl) != 1 or len(sph) != 2:
            continue  # panda_link5 and panda_link7 hold two cylinder+sphere groups
        g = cyl[0]
        m = g.placement.homogeneous
        h, rad = g.geometry.halfLength, g.geometry.radius
        ends = [m[:3, 3] - h * m[:3, 2], m[:3, 3] + h * m[:3, 2]]
        centres = [s.placement.translation for s in sph]
        at_ends = all(
            min(np.linalg.norm(c - e) for e in ends) < 1e-12 and s.geometry.radius == rad
            for c, s in zip(centres, sph, strict=True)
        )
        if not at_ends:
            # panda_hand: its cylinder is turned by rpy 1.57, not pi/2, so the
            # spheres miss the cylinder ends by 6e-5 m; the fit stays close.
            assert cap.radius <= rad + 1e-4 and abs(cap.length - 2 * h) < 1e-3
            continue
        if np.linalg.norm(cap.a - ends[0]) > np.linalg.norm(cap.a - ends[1]):
            ends.reverse()
        np.testing.assert_allclose(cap.a, ends[0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(cap.b, ends[1], rtol=0, atol=1e-9)
        assert abs(cap.radius - rad) <= 1e-9 and cap.radius >= rad
        assert abs(cap.length - 2 * h) <= 1e-9
        exact += 1
    assert exact == 8  # link0-4, link6, both fingers


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _points_in_capsule(
    rng: np.random.Generator, n: int, radius: float, length: float, surface: bool
) -> np.ndarray:
    """Points inside (or on the surface of) a z-capsule centred at the origin [m]."""
    box = np.array([radius, radius, radius + 0.5 * length])
    p = rng.uniform(-box, box, size=(20 * n, 3))
    core = np.zeros_like(p)
    core[:, 2] = np.clip(p[:, 2], -0.5 * length, 0.5 * length)
    off = p - core
    d = np.linalg.norm(off, axis=1)
    if surface:
        keep = d > 0.2 * radius
        p = core[keep] + off[keep] * (radius / d[keep])[:, None]
    else:
        p = p[d <= radius]
    return p[:n]


@pytest.mark.parametrize("surface", [False, True])
@pytest.mark.parametrize(("radius", "length"), [(0.05, 0.4), (0.08, 0.08), (0.1, 0.0)])
def test_synthetic_capsule_refit(radius, length, surface):
    rng = np.random.default_rng(int(1000 * radius + 10 * length) + surface)
    rot, shift = _random_rotation(rng), rng.uniform(-0.5, 0.5, 3)
    pts = _points_in_capsule(rng, 3000, radius, length, surface) @ rot.T + shift
    fit = fit_capsule(LinkGeometry("synthetic", 0, points=pts))
    assert np.all(seg_dist(pts, fit.a, fit.b) <= fit.radius)
    known = capsule_volume(radius, length)
    print(
        f"\ncapsule r={radius} L={length} surface={surface}: fit/known volume "
        f"{fit.volume / known:.4f}"
    )
    assert fit.volume <= 1.1 * known, fit.volume / known


def test_random_clouds_are_enclosed():
    rng = np.random.default_rng(3)
    for _ in range(20):
        pts = rng.normal(size=(200, 3)) * rng.uniform(0.01, 0.5, size=3) @ _random_rotation(rng)
        fit = fit_capsule(LinkGeometry("cloud", 0, points=pts))
        assert np.all(seg_dist(pts, fit.a, fit.b) <= fit.radius)
        sphere = capsule_volume(float(np.linalg.norm(pts - pts.mean(0), axis=1).max()), 0.0)
        assert fit.volume <= sphere


def _geometry(objs: list[tuple[str, coal.CollisionGeometry, np.ndarray]]):
    """A one-joint model whose link ``l1`` carries the given objects."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j1")
    model.addBodyFrame("l1", j, pin.SE3.Identity(), model.addJointFrame(j))
    fid = model.getFrameId("l1")
    gm = pin.GeometryModel()
    for name, shape, pose in objs:
        gm.addGeometryObject(pin.GeometryObject(name, j, fid, pin.SE3(pose), shape))
    return model, gm


def test_primitives_enclosed_exactly():
    rng = np.random.default_rng(11)
    hull_pts = rng.normal(size=(25, 3)) * 0.05
    vec = coal.StdVec_Vec3s()
    for p in hull_pts:
        vec.append(p)
    convex = coal.Convex.convexHull(vec, False, "")
    poses = [np.eye(4) for _ in range(6)]
    for k, pose in enumerate(poses):
        pose[:3, :3] = _random_rotation(rng)
        pose[:3, 3] = 0.1 * k * np.array([1.0, 0.5, -0.2])
    shapes = [
        coal.Box(0.1, 0.05, 0.02),
        coal.Cylinder(0.03, 0.2),
        coal.Sphere(0.04),
        coal.Capsule(0.02, 0.1),
        coal.Cone(0.05, 0.1),
        convex,
    ]
    objs = [(f"o{k}", s, p) for k, (s, p) in enumerate(zip(shapes, poses, strict=True))]
    model, gm = _geometry(objs)
    (cap,) = fit_capsules(model, gm)
    assert cap.link == "l1" and cap.joint == 1 and cap.name == "l1_fit"
    ang = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    ring = np.column_stack([np.cos(ang), np.sin(ang), 0 * ang])
    for k, (s, pose) in enumerate(zip(shapes, poses, strict=True)):
        if isinstance(s, coal.Box):
            local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
            local = local * np.asarray(s.halfSide)
        elif isinstance(s, coal.Cylinder):
            local = np.vstack([s.radius * ring + [0, 0, z] for z in (-s.halfLength, s.halfLength)])
        elif isinstance(s, coal.Cone):
            local = np.vstack([s.radius * ring - [0, 0, s.halfLength], [[0, 0, s.halfLength]]])
        elif isinstance(s, coal.ConvexBase):
            local = np.asarray(s.points())
        else:  # sphere, capsule: the end ball centres, checked with the radius
            h = getattr(s, "halfLength", 0.0)
            c = np.array([[0, 0, -h], [0, 0, h]]) @ pose[:3, :3].T + pose[:3, 3]
            assert np.all(seg_dist(c, cap.a, cap.b) + s.radius <= cap.radius), k
            continue
        pts = local @ pose[:3, :3].T + pose[:3, 3]
        assert np.all(seg_dist(pts, cap.a, cap.b) <= cap.radius), k


def test_links_without_geometry_get_no_capsule():
    model, gm = _geometry([("box", coal.Box(0.1, 0.1, 0.1), np.eye(4))])
    model.addJoint(1, pin.JointModelRZ(), pin.SE3.Identity(), "j2")
    caps = fit_capsules(model, gm)
    assert [c.link for c in caps] == ["l1"]
    assert fit_capsules(model, pin.GeometryModel()) == ()


def test_two_objects_on_one_link_are_fitted_together():
    left, right = np.eye(4), np.eye(4)
    left[:3, 3], right[:3, 3] = [-0.2, 0, 0], [0.2, 0, 0]
    model, gm = _geometry([("a", coal.Sphere(0.05), left), ("b", coal.Sphere(0.05), right)])
    (cap,) = fit_capsules(model, gm)
    assert cap.radius == pytest.approx(0.05, abs=1e-9)
    assert cap.length == pytest.approx(0.4, abs=1e-9)
    assert abs(cap.a[0]) == pytest.approx(0.2, abs=1e-9)


def test_missing_mesh_file_is_a_robot_error(tmp_path: Path):
    missing = tmp_path / "nope.stl"
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j1")
    model.addBodyFrame("l1", j, pin.SE3.Identity(), model.addJointFrame(j))
    gm = pin.GeometryModel()
    gm.addGeometryObject(
        pin.GeometryObject(
            "m", j, model.getFrameId("l1"), pin.SE3.Identity(), coal.BVHModelOBBRSS(), str(missing)
        )
    )
    with pytest.raises(MeshError, match="nope.stl") as info:
        fit_capsules(model, gm)
    assert isinstance(info.value, RobotError) and info.value.link == "l1"


def test_mesh_file_fallback_applies_scale(tmp_path: Path):
    mesh = trimesh.creation.box(extents=(0.2, 0.1, 0.05))
    path = tmp_path / "box.stl"
    mesh.export(path)
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j1")
    model.addBodyFrame("l1", j, pin.SE3.Identity(), model.addJointFrame(j))
    gm = pin.GeometryModel()
    pose = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.1), np.array([0.1, 0.0, 0.3]))
    gm.addGeometryObject(
        pin.GeometryObject(
            "m",
            j,
            model.getFrameId("l1"),
            pose,
            coal.BVHModelOBBRSS(),
            str(path),
            np.array([2.0, 1.0, 3.0]),
        )
    )
    (cap,) = fit_capsules(model, gm)
    pts = (mesh.vertices * [2.0, 1.0, 3.0]) @ pose.rotation.T + pose.translation
    assert np.all(seg_dist(pts, cap.a, cap.b) <= cap.radius)
    assert cap.length > 0.25  # the 0.4 m long side (scaled) sets the axis


def test_unbounded_shape_is_refused():
    model, gm = _geometry([("plane", coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0), np.eye(4))])
    with pytest.raises(RobotError, match="unbounded"):
        fit_capsules(model, gm)


def test_volume_formula():
    assert capsule_volume(1.0, 0.0) == pytest.approx(4.0 / 3.0 * math.pi)
    assert capsule_volume(0.5, 2.0) == pytest.approx(math.pi * 0.25 * 2 + 4 / 3 * math.pi / 8)


def test_flat_mesh_gets_no_hull_and_still_a_capsule():
    """A flat mesh (a square of two triangles) has no solid hull: the capsule holds it, the
    hull is None (coal's Qhull call does not survive a flat point set), and the planner's
    mesh machinery skips it."""
    from planner.world.self_pairs import _convex

    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(2, 4)
    corners = [np.array(p, dtype=float) for p in ([0, 0, 0], [0.2, 0, 0], [0.2, 0.1, 0],
                                                  [0, 0.1, 0])]
    for p in corners:
        bvh.addVertex(p)
    bvh.addTriangle(corners[0], corners[1], corners[2])
    bvh.addTriangle(corners[0], corners[2], corners[3])
    bvh.endModel()
    model, gm = _geometry([("plate", bvh, np.eye(4))])
    (cap,) = fit_capsules(model, gm)
    assert cap.hull is None
    assert np.all(seg_dist(np.array([c for c in corners]), cap.a, cap.b) <= cap.radius)
    assert _convex(np.array(corners)) is None


def test_the_fit_encloses_its_geometry_and_a_shrunk_one_does_not(mesh_robot) -> None:
    """capsules_enclose (what an adopted fit from a disk cache must pass) accepts the fit
    itself, and refuses, as controls, each capsule a tenth of a millimetre thinner, each
    hull shrunk by 0.1 % towards its centre, a capsule moved to another joint, a dropped
    capsule and the two parts of a split link swapped (the UR10's upper arm)."""
    import dataclasses

    robot, caps = mesh_robot
    model, geom = robot.model, robot.geometry_model
    assert capsules_enclose(model, geom, caps)
    for i, c in enumerate(caps):
        thin = dataclasses.replace(c, radius=c.radius - 1e-4)
        assert not capsules_enclose(model, geom, (*caps[:i], thin, *caps[i + 1:])), c.name
        if c.hull is not None:
            mid = c.hull.mean(axis=0)
            small = dataclasses.replace(c, hull=mid + 0.999 * (c.hull - mid))
            assert not capsules_enclose(model, geom, (*caps[:i], small, *caps[i + 1:])), c.name
    moved = dataclasses.replace(caps[1], joint=caps[1].joint + 1)
    assert not capsules_enclose(model, geom, (caps[0], moved, *caps[2:]))
    assert not capsules_enclose(model, geom, caps[:-1])
    split = [i for i, c in enumerate(caps) if c.name.endswith("_fit_0")]
    for i in split:
        a, b = caps[i], caps[i + 1]
        swapped = (dataclasses.replace(a, hull=b.hull), dataclasses.replace(b, hull=a.hull))
        assert not capsules_enclose(model, geom, (*caps[:i], *swapped, *caps[i + 2:]))
    assert bool(split) == (robot.name == "ur10")


@pytest.mark.parametrize("tilt", [0.0, 0.3])
def test_a_fitted_cylinder_passes_the_circle_check_and_a_thinner_one_not(tilt: float) -> None:
    """A bare cylinder (two rims, square to the axis or tilted): its fit passes the
    enclosure check of circles; the same capsule a micrometre thinner does not."""
    from robots.capsule_fit import _circles_inside

    n = np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    geo = LinkGeometry("l", 1, circle_centres=np.array([[0, 0, -0.1], [0, 0, 0.1]]),
                       circle_normals=np.array([n, n]), circle_radii=np.array([0.05, 0.05]))
    f = fit_capsule(geo)
    rims = (geo.circle_centres, geo.circle_normals, geo.circle_radii)
    assert _circles_inside(LinkCapsule("l_fit", "l", 1, f.a, f.b, f.radius, "fit"), *rims)
    assert not _circles_inside(LinkCapsule("l_fit", "l", 1, f.a, f.b, f.radius - 1e-6, "fit"),
                               *rims)


def test_a_triangle_shared_by_two_capsules_is_held_piece_by_piece() -> None:
    """A long triangle across two capsules is held by neither whole, but its halves are
    (as the fit halves long triangles); with a gap between the capsules it is not."""
    from robots.capsule_fit import _held, _split_held

    c0 = LinkCapsule("x_fit_0", "x", 1, [0, 0, 0], [0.5, 0, 0], 0.1, "fit")
    c1 = LinkCapsule("x_fit_1", "x", 1, [0.5, 0, 0], [1, 0, 0], 0.1, "fit")
    tri = np.array([[[0.02, 0, 0], [0.98, 0, 0], [0.5, 0.05, 0]]])
    assert not _held([c0, c1], tri)[0].any()
    assert _split_held([c0, c1], tri)
    apart = LinkCapsule("x_fit_1", "x", 1, [0.75, 0, 0], [1, 0, 0], 0.1, "fit")
    assert not _split_held([c0, apart], tri)
