"""The collision-free Cartesian Cspace of one r1_arm.

Oracles: forward kinematics (Pinocchio, not the batched kernels that built
the Cspace), coal distances between the capsules and obstacles, |det J| from
Pinocchio, and a rebuild in another evaluation order.
"""


import coal
import numpy as np
import pytest

from planner.cspace import REMOVAL_REASONS, CspaceOptions, build_cspace
from planner.cspace.cache import CspaceCache
from planner.errors import PlannerError
from planner.search import astar
from planner.ssv import Rectangle, Sphere
from planner.world import Obstacles, self_collision_pairs
from planner.world.grid import Grid
from robots import load_robot


@pytest.fixture(scope="module")
def obstacles():
    rect = Rectangle.from_block([0.0, 0.35, 0.95], np.eye(3), [0.05, 0.025, 0.005])
    return Obstacles([Sphere([-0.2, 0.3, 1.0], 0.025), Sphere([0.1, 0.25, 0.8], 0.025), rect])


@pytest.fixture(scope="module")
def grid():
    return Grid((-0.5, -0.1, 0.55), (0.45, 0.45, 1.35), 0.06)


@pytest.fixture(scope="module")
def cspace(r1_arm, grid, obstacles, r1_start_q):
    return build_cspace(r1_arm, grid, obstacles, r1_start_q)


def coal_capsule(seg, radius):
    axis = seg[1] - seg[0]
    length = float(np.linalg.norm(axis))
    tf = coal.Transform3s()
    if length > 1e-12:
        z = axis / length
        helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        tf.setRotation(np.column_stack([x, np.cross(z, x), z]))
    tf.setTranslation(0.5 * (seg[0] + seg[1]))
    return coal.Capsule(radius, length), tf


def coal_obstacle(shape):
    tf = coal.Transform3s()
    if isinstance(shape, Sphere):
        tf.setTranslation(shape.center)
        return coal.Sphere(shape.radius), tf
    box = coal.Box(2 * shape.half_extents[0], 2 * shape.half_extents[1], 0.0)
    box.setSweptSphereRadius(shape.radius)
    tf.setRotation(np.asarray(shape.rotation))
    tf.setTranslation(shape.center)
    return box, tf


def coal_distance(g0, t0, g1, t1):
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-10
    return coal.distance(g0, t0, g1, t1, req, coal.DistanceResult())


def test_counts_add_up(cspace, grid):
    assert len(cspace) > 300
    assert cspace.evaluated == len(cspace) + sum(cspace.removed.values())
    assert cspace.evaluated <= grid.size
    assert set(cspace.removed) == set(REMOVAL_REASONS)
    st = np.asarray(cspace.status)
    assert np.sum(st == 0) == len(cspace)
    for i, reason in enumerate(REMOVAL_REASONS, start=1):
        assert np.sum(st == i) == cspace.removed[reason]
    assert cspace.removed["obstacle"] > 0  # the obstacles are in the r1_arm's way


def test_kept_nodes_reproduce_their_grid_points_within_limits(cspace, r1_arm, grid):
    for node, q in zip(cspace.nodes, cspace.q, strict=True):
        assert np.all(q >= r1_arm.lower) and np.all(q <= r1_arm.upper)
        assert np.linalg.norm(r1_arm.ee_position(q) - grid.position(node)) <= 1e-6


def test_fixed_orientation_is_held(cspace, r1_arm, r1_start_q):
    r0 = r1_arm.ee_pose(r1_start_q)[:3, :3]
    for q in cspace.q[::7]:
        assert np.linalg.norm(r1_arm.ee_pose(q)[:3, :3] - r0) <= 1e-6


def test_no_kept_node_collides_by_coal(cspace, r1_arm, obstacles):
    clearance = cspace.options.clearance
    obs = [coal_obstacle(s) for s in obstacles.shapes]
    pairs = self_collision_pairs(r1_arm)
    worst = np.inf
    for q in cspace.q[::3]:
        seg, radii = r1_arm.capsules_in_world(q)
        caps = [coal_capsule(seg[k], radii[k]) for k in range(len(radii))]
        for g, t in caps:
            for go, to in obs:
                worst = min(worst, coal_distance(g, t, go, to))
        for i, j in pairs:
            worst = min(worst, coal_distance(*caps[i], *caps[j]))
    assert worst >= clearance - 1e-7


def test_obstacle_removals_really_collide(cspace, r1_arm, obstacles, grid):
    obs = [coal_obstacle(s) for s in obstacles.shapes]
    st = np.asarray(cspace.status)[cspace.removed_flat]
    hit = cspace.removed_q[st == 1 + REMOVAL_REASONS.index("obstacle")]
    assert len(hit) > 0
    for q in hit[::5]:
        seg, radii = r1_arm.capsules_in_world(q)
        d = min(
            coal_distance(*coal_capsule(seg[k], radii[k]), go, to)
            for k in range(len(radii)) for go, to in obs
        )
        assert d < cspace.options.clearance + 1e-7


def test_singular_nodes_have_small_determinant(r1_arm, grid, r1_start_q):
    # a loose threshold makes some nodes singular; they must really be below it
    opts = CspaceOptions(singularity_threshold=0.02)
    cs = build_cspace(r1_arm, grid, Obstacles([]), r1_start_q, options=opts)
    st = np.asarray(cs.status)[cs.removed_flat]
    sing = cs.removed_q[st == 1 + REMOVAL_REASONS.index("singular")]
    assert len(sing) > 0
    for q in sing:
        assert abs(r1_arm.jacobian_det(q)) < 0.02
    for q in cs.q[::5]:
        assert abs(r1_arm.jacobian_det(q)) >= 0.02


def test_edges_respect_the_joint_step_and_are_symmetric(cspace):
    lim = cspace.options.max_joint_step
    for node in map(tuple, cspace.nodes[::4]):
        for nb, cost in cspace.neighbors(node):
            assert np.max(np.abs(cspace.config(nb) - cspace.config(node))) <= lim + 1e-12
            d = np.asarray(nb) - np.asarray(node)
            assert np.max(np.abs(d)) == 1
            assert cost == pytest.approx(cspace.grid.resolution * np.linalg.norm(d), abs=1e-12)
            assert any(n == node and c == cost for n, c in cspace.neighbors(nb))
            # Exact: heuristic and edge cost are both resolution * sqrt(k) for
            # the integer squared offset k (sums of integers are exact, sqrt and
            # the product are correctly rounded), so they are equal floats.
            assert cspace.heuristic(node, nb) <= cost


def test_same_cspace_whatever_the_construction_order(cspace, r1_arm, grid, obstacles, r1_start_q):
    other = build_cspace(r1_arm, grid, obstacles, r1_start_q, order_seed=7)
    assert len(other) == len(cspace)
    order_a = np.lexsort(cspace.nodes.T)
    order_b = np.lexsort(other.nodes.T)
    np.testing.assert_array_equal(cspace.nodes[order_a], other.nodes[order_b])
    np.testing.assert_array_equal(cspace.q[order_a], other.q[order_b])
    assert other.edges == cspace.edges
    assert other.removed == cspace.removed


def test_search_runs_on_the_cspace(cspace, r1_arm, grid):
    start = tuple(int(v) for v in grid.near(r1_arm.ee_position(cspace.start_q))[0])
    assert start in cspace
    seen, todo = {start}, [start]
    while todo:
        for nb, _ in cspace.neighbors(todo.pop()):
            if nb not in seen:
                seen.add(nb)
                todo.append(nb)
    # The wrist's fold band (the tool within the clearance of the forearm, |theta5| below
    # about 53 deg) and the singular bands cut this fixed-orientation Cspace: the start's
    # component holds 83 % of the nodes (789 of 951), the rest lies beyond the bands.
    assert len(seen) > 0.75 * len(cspace)
    goal = max(seen, key=lambda n: cspace.heuristic(start, n))
    res = astar(cspace, start, goal)
    assert res.path[0] == start and res.path[-1] == goal
    assert res.cost >= cspace.heuristic(start, goal) - 1e-12


def test_cache_round_trip_and_invalidation(tmp_path, r1_arm, grid, obstacles, r1_start_q, cspace):
    cache = CspaceCache(tmp_path)
    opts = cspace.options
    a = cache.get_or_build(r1_arm, grid, obstacles, r1_start_q, opts, cspace.rotation)
    b = cache.get_or_build(r1_arm, grid, obstacles, r1_start_q, opts, cspace.rotation)
    assert (cache.misses, cache.hits) == (1, 1)
    np.testing.assert_array_equal(a.nodes, b.nodes)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.edges == b.edges and a.removed == b.removed
    node = tuple(int(v) for v in a.nodes[0])
    assert a.neighbors(node) == b.neighbors(node)
    moved = Obstacles(list(obstacles.shapes[:-1]) + [Sphere([0.0, 0.3, 1.0], 0.03)])
    c = cache.get_or_build(r1_arm, grid, moved, r1_start_q, opts, cspace.rotation)
    assert cache.misses == 2
    assert c.removed != a.removed or not np.array_equal(c.nodes, a.nodes)
    assert len(list(tmp_path.glob("*.npz"))) == 2
    assert not list(tmp_path.glob(".*"))  # no temp files left


def test_urdf_collision_model_on_ur5():
    """The URDF's own meshes through coal: kept nodes clear of the obstacle by
    Pinocchio's independent distance computation, and a mesh collision is
    always a capsule collision too (fitted capsules enclose the meshes)."""
    import pinocchio as pin

    ur5 = load_robot("ur5")
    q0 = np.array([0.3, -1.2, 1.4, -1.8, -1.57, 0.0])
    p0 = ur5.ee_position(q0)
    grid = Grid(tuple(p0 - 0.12), tuple(p0 + 0.12), 0.06)
    ball = Sphere(p0 + np.array([0.0, 0.09, 0.05]), 0.04)
    obstacles = Obstacles([ball])
    mesh = build_cspace(ur5, grid, obstacles, q0,
                        options=CspaceOptions(collision="urdf", orientation="free"))
    caps = build_cspace(ur5, grid, obstacles, q0, options=CspaceOptions(orientation="free"))
    assert len(mesh) > 20 and mesh.removed["obstacle"] > 0
    hit = 1 + REMOVAL_REASONS.index("obstacle")
    mesh_hit = set(np.flatnonzero(np.asarray(mesh.status) == hit))
    caps_hit = set(np.flatnonzero(np.asarray(caps.status) == hit))
    assert mesh_hit <= caps_hit | set(np.flatnonzero(np.asarray(caps.status) > hit))
    # independent check with Pinocchio's geometry model plus the ball
    model = ur5.model
    gmodel = ur5.geometry_model.copy()
    ball_id = gmodel.addGeometryObject(
        pin.GeometryObject("ball", 0, pin.SE3(np.eye(3), ball.center), coal.Sphere(ball.radius)))
    for i in range(len(gmodel.geometryObjects) - 1):
        gmodel.addCollisionPair(pin.CollisionPair(i, ball_id))
    data, gdata = model.createData(), gmodel.createData()
    for q in mesh.q:
        pin.computeDistances(model, data, gmodel, gdata, q)
        d = min(r.min_distance for r in gdata.distanceResults)
        assert d >= mesh.options.clearance - 1e-7


def test_corrupt_or_unwritable_cache_never_costs_the_plan(tmp_path, r1_arm, grid, obstacles,
                                                           r1_start_q, cspace, capsys):
    cache = CspaceCache(tmp_path)
    opts = cspace.options
    a = cache.get_or_build(r1_arm, grid, obstacles, r1_start_q, opts, cspace.rotation)
    (entry,) = tmp_path.glob("*.npz")
    entry.write_bytes(b"not a zip file")
    b = cache.get_or_build(r1_arm, grid, obstacles, r1_start_q, opts, cspace.rotation)
    assert cache.misses == 2 and b.edges == a.edges
    blocked = tmp_path / "file"
    blocked.write_text("x")
    c = CspaceCache(blocked / "sub").get_or_build(r1_arm, grid, obstacles, r1_start_q, opts,
                                                   cspace.rotation)
    assert c.edges == a.edges
    assert "cache not written" in capsys.readouterr().err


def test_closed_form_ik_cspace_reaches_its_nodes() -> None:
    """``ik="analytic"``: every kept node's configuration puts the end effector on its grid
    point with the fixed orientation (Pinocchio FK as the oracle), and the closed form keeps
    at least the nodes the iterative solver keeps, less a few (it finds some the damped least
    squares misses: on Example 2 about 100 more per arm)."""
    import dataclasses

    import planner
    from planner.cspace import build_cspace

    scn = planner.load_scenario("example2")
    cell = planner.prepare_cell(scn)
    arm = cell.arms[1]
    cs = arm.cspace
    opts = dataclasses.replace(cs.options, ik="analytic")
    cs2 = build_cspace(arm.robot, cs.grid, cell.obstacles, cs.start_q, options=opts,
                       rotation=cs.rotation)
    assert len(cs2) >= 0.98 * len(cs)
    reach = 1.5  # [m], the arm's scale
    for n, q in zip(cs2.nodes[::7], cs2.q[::7], strict=True):
        pose = arm.robot.ee_pose(q)
        err = np.linalg.norm(pose[:3, 3] - cs.grid.position(np.array([n]))[0])
        assert err <= 1e3 * np.finfo(float).eps * reach
        assert np.abs(pose[:3, :3] - cs.rotation).max() <= 1e3 * np.finfo(float).eps
    with pytest.raises(PlannerError, match="ik must be"):
        dataclasses.replace(cs.options, ik="newton")


def test_neighbour_lists_hold_each_nodes_edges_in_edge_order(cspace):
    """Each node's list holds its edges in edge order, with their costs (the searches
    break ties in this order)."""
    nodes = [tuple(n) for n in np.asarray(cspace.nodes).tolist()]
    want = [[] for _ in nodes]
    for s, d in cspace.edge_rows.tolist():
        c = cspace.grid.resolution * float(np.linalg.norm(np.subtract(nodes[d], nodes[s])))
        want[s].append((nodes[d], c))
        want[d].append((nodes[s], c))
    assert cspace.edges > 1000
    for n, w in zip(nodes, want, strict=True):
        got = cspace.neighbors(n)
        assert [m for m, _ in got] == [m for m, _ in w]
        assert [c for _, c in got] == pytest.approx([c for _, c in w], rel=4 * np.finfo(float).eps)


def test_edges_certified_in_chunks_are_the_same(monkeypatch, cspace, r1_arm, grid, obstacles,
                                                r1_start_q):
    """The full build certifies its edges a chunk at a time; the chunk size changes nothing."""
    import planner.cspace.build as build_mod

    monkeypatch.setattr(build_mod, "EDGE_CHUNK", 37)
    other = build_cspace(r1_arm, grid, obstacles, r1_start_q)
    assert cspace.edges > 37 * 10
    for key, a in cspace.to_arrays().items():
        np.testing.assert_array_equal(a, other.to_arrays()[key], err_msg=key)
    assert other.rejected_edges == cspace.rejected_edges
