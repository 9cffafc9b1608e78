"""The convex pieces of link meshes and their certified separation (planner.ssv.convex).

Oracles: coal's distance between convex hulls and between the URDF meshes, and the
meshes' own points. The mesh refinement only skips coal's contact test where the
pieces say the meshes are apart, so its values must stay coal's, bit for bit.
"""

from __future__ import annotations

import math

import coal
import numpy as np
import pytest

from planner.ssv import convex
from planner.world import arm_bodies
from planner.world import self_pairs as sp
from robots import load_robot

#: Bounds and coal's distances agree to this [m]: twice the GJK tolerance coal is asked for
#: (``self_pairs._REQ``, 1e-10 m), which is far above both GJK's stopping rule here (1e-12
#: of the distance) and the rounding of points placed, projected and differenced in double
#: precision (some hundreds of ulps of coordinates of a metre, ~1e-13 m).
TOL = 2.0 * sp._REQ.gjk_tolerance


def _rotation(rng: np.random.Generator) -> np.ndarray:
    r = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    if np.linalg.det(r) < 0:
        r[:, 0] *= -1.0
    return r


def _hull_distance(ra, pa, va, rb, pb, vb) -> float:
    return float(coal.distance(sp._convex(va), coal.Transform3s(ra, pa), sp._convex(vb),
                               coal.Transform3s(rb, pb), sp._REQ, coal.DistanceResult()))


def _random_sets(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        va = rng.normal(size=(rng.integers(4, 60), 3)) * rng.uniform(0.01, 0.2, 3)
        vb = rng.normal(size=(rng.integers(4, 60), 3)) * rng.uniform(0.01, 0.2, 3)
        yield (_rotation(rng), rng.normal(size=3) * 0.3, va, _rotation(rng),
               rng.normal(size=3) * 0.3, vb)


def test_support_gap_bound_is_coal_hull_distance():
    """pair_bound equals coal's hull distance where the hulls are apart and is never above it
    (random sets and poses, some apart, some overlapping). Negative control: the same check
    on the hull of all but the nearest point of one set (farther than the whole set) fails,
    so the comparison catches a bound that is not one."""
    apart = overlap = 0
    for ra, pa, va, rb, pb, vb in _random_sets(1500, 1):
        lb = convex.pair_bound(ra, pa, va, rb, pb, vb)
        d = _hull_distance(ra, pa, va, rb, pb, vb)
        assert lb <= d + TOL
        if d > 1e-9:
            apart += 1
            assert abs(lb - d) <= TOL
        else:
            overlap += 1
            assert lb <= TOL
    assert apart > 500 and overlap > 100
    caught = 0
    for ra, pa, va, rb, pb, vb in _random_sets(300, 2):
        if _hull_distance(ra, pa, va, rb, pb, vb) <= 1e-3:
            continue
        d2 = (((va @ ra.T + pa)[:, None] - (vb @ rb.T + pb)[None]) ** 2).sum(axis=-1)
        fewer = np.delete(va, np.unravel_index(np.argmin(d2), d2.shape)[0], axis=0)
        if len(fewer) >= 4:
            caught += convex.pair_bound(ra, pa, fewer, rb, pb, vb) > (
                _hull_distance(ra, pa, va, rb, pb, vb) + TOL)
    assert caught > 50


def test_pair_bound_stops_at_its_threshold():
    """With a threshold, the bound stops early: at or above it only where the hulls are that
    far apart, below it wherever they are nearer."""
    for ra, pa, va, rb, pb, vb in _random_sets(600, 3):
        d = _hull_distance(ra, pa, va, rb, pb, vb)
        for t in (0.005, 0.05, 0.2):
            if abs(d - t) < 1e-9:
                continue
            assert (convex.pair_bound(ra, pa, va, rb, pb, vb, t) >= t) == (d >= t)


def _meshes(name: str):
    arm = load_robot(name)
    meshes = sp.link_meshes(arm)
    out = []
    for link, objs in zip(meshes.links, meshes._objects, strict=True):
        for g, m, _ in objs:
            if hasattr(g, "num_tris") and g.num_tris:
                v = np.asarray(g.vertices()) @ m[:3, :3].T + m[:3, 3]
                t = np.array([[g.tri_indices(i)[k] for k in range(3)]
                              for i in range(g.num_tris)])
                out.append((link, v, t))
    return arm, meshes, out


def _covered(points: np.ndarray, pieces: convex.MeshPieces) -> np.ndarray:
    """Whether each point lies in some piece's hull (its bound to the piece is not positive)."""
    eye, zero = np.eye(3), np.zeros(3)
    return np.array([any(convex.pair_bound(eye, zero, p[None], eye, zero, pieces.piece(k))
                         <= TOL for k in range(len(pieces))) for p in points])


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_pieces_cover_every_triangle(name):
    """Every mesh's pieces hold its vertices and random points of its triangles (the long
    ones cut across the slabs included). Negative control: pieces of the mesh without some
    of its triangles leave points of those out."""
    rng = np.random.default_rng(5)
    _, _, meshes = _meshes(name)
    assert len(meshes) >= 7
    for link, v, t in meshes:
        pieces = convex.mesh_pieces(v, t)
        assert 1 < len(pieces) <= convex.SLABS
        tri = t[rng.choice(len(t), size=min(len(t), 120), replace=False)]
        w = rng.dirichlet([1.0, 1.0, 1.0], size=len(tri))
        points = np.concatenate([v[np.unique(tri)], np.einsum("nk,nkd->nd", w, v[tri])])
        assert _covered(points, pieces).all(), link
    link, v, t = max(meshes, key=lambda m: len(m[2]))
    drop = np.argsort(v[t].mean(axis=1) @ np.ones(3))[-len(t) // 4:]  # a corner of the mesh
    fewer = convex.mesh_pieces(v, np.delete(t, drop, axis=0))
    w = rng.dirichlet([1.0, 1.0, 1.0], size=len(drop))
    assert not _covered(np.einsum("nk,nkd->nd", w, v[t[drop]]), fewer).all()


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_pieces_bound_the_mesh_distance(name):
    """The pieces' least bound never exceeds coal's distance of the two links' meshes, and
    pieces_apart(t) holds only where the meshes are at least t apart (random poses, every
    checked pair of mesh objects; both answers occur)."""
    arm = load_robot(name)
    meshes = sp.link_meshes(arm)
    bodies = arm_bodies(arm, "capsules")
    links = sorted({(int(a), int(b)) for a, b in meshes.capsule_link[bodies.self_pairs]})
    pieces = meshes._pieces()
    q = np.random.default_rng(6).uniform(arm.lower, arm.upper, size=(60, arm.nq))
    rot, pos = arm.chain.joint_poses(q)
    answers = set()
    for n in range(len(q)):
        for a, b in links:
            for ia, (ga, ma, ja) in enumerate(meshes._objects[a]):
                for ib, (gb, mb, jb) in enumerate(meshes._objects[b]):
                    pa, pb = pieces[a][ia], pieces[b][ib]
                    if pa is None or pb is None:
                        continue
                    d = float(coal.distance(ga, sp._placed(rot[n, ja], pos[n, ja], ma), gb,
                                            sp._placed(rot[n, jb], pos[n, jb], mb), sp._REQ,
                                            coal.DistanceResult()))
                    lb = min(convex.pair_bound(rot[n, ja], pos[n, ja], pa.piece(i),
                                               rot[n, jb], pos[n, jb], pb.piece(k))
                             for i in range(len(pa)) for k in range(len(pb)))
                    assert lb <= d + TOL
                    # fixed margins, and margins at the pair's own distance: just above it
                    # the pieces can never be certified that far apart
                    for t in (0.005, 0.02, d - 5e-5, d - 1e-6, d + 1e-6, d + 5e-5):
                        ok = convex.pieces_apart(rot[n, ja], pos[n, ja], pa, rot[n, jb],
                                                 pos[n, jb], pb, t)
                        assert not ok or d >= t - TOL
                        if t <= 0.02:
                            answers.add(ok)
                    assert not convex.pieces_apart(rot[n, ja], pos[n, ja], pa, rot[n, jb],
                                                   pos[n, jb], pb, 0.0)
    assert answers == {True, False}


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_mesh_distance_and_contact_test_keep_their_values(monkeypatch, name):
    """With the pieces (compiled kernels), LinkMeshes.mesh_distance and within give the
    values they give without them, bit for bit, on random poses and margins of 5, 10 and
    20 mm, while coal's contact test runs on a fraction of the pairs."""
    arm = load_robot(name)
    meshes = sp.link_meshes(arm)
    bodies = arm_bodies(arm, "capsules")
    links = sorted({(int(a), int(b)) for a, b in meshes.capsule_link[bodies.self_pairs]})
    q = np.random.default_rng(7).uniform(arm.lower, arm.upper, size=(120, arm.nq))
    rot, pos = arm.chain.joint_poses(q)
    tests = []
    real = coal.collide
    monkeypatch.setattr(sp.coal, "collide", lambda *a: tests.append(1) or real(*a))

    def run() -> tuple[list, int]:
        tests.clear()
        out = [(meshes.mesh_distance(rot[n], pos[n], a, b, m), meshes.within(rot[n], pos[n],
                                                                               a, b, m))
               for n in range(len(q)) for a, b in links for m in (0.005, 0.01, 0.02)]
        return out, len(tests)

    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    with_pieces, n_with = run()
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    without, n_without = run()
    assert with_pieces == without
    assert any(math.isfinite(d) and d < m for (d, _), m in
               zip(without, [0.005, 0.01, 0.02] * (len(without) // 3), strict=True))
    assert n_with < (0.5 if name == "ur5" else 0.85) * n_without, (n_with, n_without)


def _points_on(v: np.ndarray, t: np.ndarray, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tri = t[rng.integers(0, len(t), size=n)]
    w = rng.dirichlet([1.0, 1.0, 1.0], size=n)
    return np.concatenate([v[np.unique(t)], np.einsum("nk,nkd->nd", w, v[tri])])


def test_pieces_of_awkward_meshes():
    """The cover holds on synthetic meshes: one long triangle across every slab beside small
    ones, vertices exactly on the slabs' planes, a flat mesh, one slab; vertices no triangle
    uses are left out; bad input is an error."""
    rng = np.random.default_rng(12)
    small = rng.normal(size=(30, 3)) * 0.01
    long = np.array([[-0.5, 0.0, 0.0], [0.5, 0.02, 0.0], [0.5, -0.02, 0.01]])
    v = np.concatenate([long, small + [0.4, 0.0, 0.0], small - [0.4, 0.0, 0.0]])
    t = np.concatenate([[[0, 1, 2]], rng.integers(3, 33, size=(20, 3)),
                        rng.integers(33, 63, size=(20, 3))])
    xs = np.linspace(0.0, 1.0, convex.SLABS + 1)  # a ladder: every vertex on a plane
    ladder = np.array([[x, y, 0.0] for x in xs for y in (0.0, 0.05)])
    rungs = np.array([[2 * i + a, 2 * i + b, 2 * i + c] for i in range(convex.SLABS)
                      for a, b, c in ((0, 1, 2), (1, 3, 2))])
    flat = np.column_stack([rng.uniform(-0.1, 0.1, (40, 2)), np.zeros(40)])
    flat_t = rng.integers(0, 40, size=(30, 3))
    for verts, tris, slabs in ((v, t, convex.SLABS), (ladder, rungs, convex.SLABS),
                               (flat, flat_t, 5), (v, t, 1)):
        pieces = convex.mesh_pieces(verts, tris, slabs)
        assert 1 <= len(pieces) <= slabs
        assert _covered(_points_on(verts, tris, 200, 13), pieces).all()
    far = np.concatenate([v, [[50.0, 50.0, 50.0]]])  # used by no triangle
    assert convex.mesh_pieces(far, t).radii.max() == convex.mesh_pieces(v, t).radii.max()
    assert convex.mesh_pieces(v, np.zeros((0, 3), dtype=int)) is None
    with pytest.raises(ValueError, match="slabs"):
        convex.mesh_pieces(v, t, 0)
    with pytest.raises(ValueError, match="shape"):
        convex.pair_bound(np.eye(3), np.zeros(3), np.zeros((0, 3)), np.eye(3), np.zeros(3), v)


def test_negative_margins_never_skip_the_contact_test(monkeypatch):
    """A margin below zero asks about penetration, which the pieces do not bound (a bound of
    the pieces' overlap says nothing of the whole triangles'): the contact test then always
    runs, with the pieces' kernels as without. At zero the pieces still serve (they are then
    certified 0.1 mm apart), with the same values."""
    arm = load_robot("ur5")
    meshes = sp.link_meshes(arm)
    q = np.random.default_rng(14).uniform(arm.lower, arm.upper, size=(20, arm.nq))
    rot, pos = arm.chain.joint_poses(q)
    a, b = 2, 4  # upper arm, wrist 1
    tests = []
    real = coal.collide
    monkeypatch.setattr(sp.coal, "collide", lambda *x: tests.append(1) or real(*x))
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    for m in (-1e-5, -0.01, 0.0):
        tests.clear()
        got = [(meshes.mesh_distance(rot[n], pos[n], a, b, m),
                meshes.within(rot[n], pos[n], a, b, m)) for n in range(len(q))]
        assert (len(tests) == 2 * len(q)) == (m < 0)
        monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
        assert got == [(meshes.mesh_distance(rot[n], pos[n], a, b, m),
                        meshes.within(rot[n], pos[n], a, b, m)) for n in range(len(q))]
        monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
