"""The compiled arm kernels (planner.ssv.compiled.ChainCapsules) against the NumPy reference.

One compiled loop places an arm's capsules by its kinematic chain and measures
them against the obstacles and each other; a second runs the motion
certificate's bisection with it. Both must give the NumPy path's values and
decisions exactly (SSVPLAN_KERNELS=numpy is the reference), and the
certificate must stay sound: a dense replay of every motion it passes finds
no margin below zero.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from planner.cspace.motions import check_motions, margin_rates, node_margins  # noqa: E402
from planner.errors import GeometryError  # noqa: E402
from planner.ssv import Capsule, Rectangle, Sphere  # noqa: E402
from planner.ssv.compiled import ChainCapsules  # noqa: E402
from planner.world import Obstacles, arm_bodies, certify_motions  # noqa: E402
from robots import load_robot, pose_from_xyz_rpy  # noqa: E402

OBSTACLES = Obstacles([
    Sphere([-0.2, 0.3, 1.0], 0.025), Sphere([0.1, 0.25, 0.8], 0.025),
    Rectangle.from_block([0.0, 0.35, 0.95], np.eye(3), [0.05, 0.025, 0.005]),
    Capsule([0.0, 0.0, 0.5], [0.3, 0.2, 0.6], 0.05),
])
BASE = pose_from_xyz_rpy([0.1, 0.2, 0.3], [math.pi, 0.2, 0.1])


def _arm(name: str):
    return load_robot(name, base=BASE)


def _configs(arm, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(arm.chain.lower, arm.chain.upper, size=(n, arm.nq))


def _distances(monkeypatch, backend: str, bodies, q, obstacles=OBSTACLES) -> np.ndarray:
    monkeypatch.setenv("SSVPLAN_KERNELS", backend)
    return bodies.all_distances(q, obstacles)


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5", "panda"])
def test_distances_bit_for_bit(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """Placement and distances in one loop equal the NumPy path exactly, refinement included."""
    arm = _arm(name)
    bodies = arm_bodies(arm, "capsules")
    q = _configs(arm, 400, 1)
    ref = _distances(monkeypatch, "numpy", bodies, q)
    got = _distances(monkeypatch, "numba", bodies, q)
    assert bodies.compiled(OBSTACLES) is not None
    assert got.shape == (len(q), len(bodies) + len(bodies.self_pairs))
    assert np.array_equal(got, ref)
    # one configuration, and none
    assert np.array_equal(_distances(monkeypatch, "numba", bodies, q[3]), ref[3:4])
    assert _distances(monkeypatch, "numba", bodies, q[:0]).shape == (0, ref.shape[1])


def test_no_obstacles_is_infinite_and_the_cache_follows_the_obstacles(
        monkeypatch: pytest.MonkeyPatch) -> None:
    arm = _arm("six_axis_arm_tool")
    bodies = arm_bodies(arm, "capsules")
    q = _configs(arm, 50, 2)
    empty = Obstacles([])
    ref = _distances(monkeypatch, "numpy", bodies, q, empty)
    got = _distances(monkeypatch, "numba", bodies, q, empty)
    assert np.all(np.isinf(got[:, :len(bodies)]))
    assert np.array_equal(got, ref)
    # another obstacle set is not served from the first one's compiled arrays
    assert np.array_equal(_distances(monkeypatch, "numba", bodies, q),
                          _distances(monkeypatch, "numpy", bodies, q))


def test_joint_cosines_agree_with_numpy() -> None:
    """The certificate's loop takes cos / sin from the C library; NumPy's float64 ones agree."""
    x = np.random.default_rng(3).uniform(-8.0, 8.0, 200_000)

    @numba.njit
    def libm(v):
        c = np.empty_like(v)
        s = np.empty_like(v)
        for i in range(v.size):
            c[i] = math.cos(v[i])
            s[i] = math.sin(v[i])
        return c, s

    c, s = libm(x)
    assert np.array_equal(c, np.cos(x)) and np.array_equal(s, np.sin(x))


def test_joint_trig_is_numpys_per_joint_column() -> None:
    """The placements' cosines and sines (a compiled loop) are ``np.cos`` / ``np.sin`` of each
    joint's column, as ``Chain.joint_poses`` takes them, for a strided batch and one row."""
    arm = load_robot("ur5")
    fast = arm_bodies(arm, "capsules").kernels()
    q = np.random.default_rng(4).uniform(-9.0, 9.0, (3000, 2 * arm.nq))[:, ::2]
    for rows in (q, q[:1]):
        cos, sin = fast._trig(rows)
        assert cos.shape == sin.shape == (len(rows), len(fast._idx_q))
        assert not cos[:, 0].any() and not sin[:, 0].any()
        for j in range(1, len(fast._idx_q)):
            col = rows[:, fast._idx_q[j]]
            assert np.array_equal(cos[:, j], np.cos(col)) and np.array_equal(sin[:, j], np.sin(col))


def _edges(arm, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q0 = _configs(arm, n, seed)
    step = rng.choice([0.01, 0.05, 0.2, 0.8], size=(n, 1))
    return q0, q0 + rng.normal(size=q0.shape) * step


def _facing_arm():
    """A second six-axis arm facing the first 0.7 m away, and 1,500 of its motions."""
    other = load_robot("six_axis_arm_tool", base=pose_from_xyz_rpy([0.7, 0.1, 0.0],
                                                                   [0.0, 0.0, math.pi]))
    return (arm_bodies(other, "capsules"), *_edges(other, 1500, 10))


@pytest.mark.parametrize("clearance", [0.0, 0.005, 0.03])
def test_certificate_equals_numpy(monkeypatch: pytest.MonkeyPatch, clearance: float) -> None:
    """Same decisions, first hits and sample counts as certify_motions."""
    arm = _arm("six_axis_arm_tool")
    bodies = arm_bodies(arm, "capsules")
    q0, q1 = _edges(arm, 3000, 4)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    m0 = node_margins(bodies, q0, OBSTACLES, clearance)
    m1 = node_margins(bodies, q1, OBSTACLES, clearance)
    rate = margin_rates(bodies, q0, q1)
    dq = q1 - q0
    for depth in (3, 10):
        ref = certify_motions(
            m0, m1, rate,
            lambda i, s: node_margins(bodies, q0[i] + s[:, None] * dq[i], OBSTACLES, clearance),
            max_depth=depth)
        monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
        free, hit, samples, _ = bodies.compiled(OBSTACLES).certify(q0, q1, m0, m1, rate,
                                                                clearance, depth)
        monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
        assert 0 < free.sum() < len(free)  # both outcomes occur
        assert np.array_equal(free, ref.free)
        assert np.array_equal(hit, ref.hit_s, equal_nan=True)
        assert samples == ref.samples


def test_settled_channels_rule_is_what_keeps_the_decisions(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Negative control of the settled channels (``_certify_chain``).

    The compiled bisection does not measure a channel whose end margins are both
    at least the interval's width times its rate. With a rule that settles every
    channel of positive margin (scale 0, no tolerance), the midpoints keep
    bounds that are too low, and the comparison with NumPy's bisection that the
    tests above make fails; one arm, and two arms.
    """
    from planner.coordination.prioritised import motions_free

    arm = _arm("six_axis_arm_tool")
    bodies = arm_bodies(arm, "capsules")
    q0, q1 = _edges(arm, 3000, 4)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    m0 = node_margins(bodies, q0, OBSTACLES, 0.005)
    m1 = node_margins(bodies, q1, OBSTACLES, 0.005)
    rate = margin_rates(bodies, q0, q1)
    dq = q1 - q0
    ref = certify_motions(
        m0, m1, rate,
        lambda i, s: node_margins(bodies, q0[i] + s[:, None] * dq[i], OBSTACLES, 0.005))
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    fused = bodies.compiled(OBSTACLES)
    monkeypatch.setattr(fused, "_settle", (0.0, 0.0))
    free, hit, samples, _ = fused.certify(q0, q1, m0, m1, rate, 0.005, 10)
    assert not (np.array_equal(free, ref.free) and np.array_equal(hit, ref.hit_s, equal_nan=True)
                and samples == ref.samples)
    monkeypatch.setattr(fused, "_settle", (1.0, math.inf))  # never settles: NumPy's again
    free, hit, samples, _ = fused.certify(q0, q1, m0, m1, rate, 0.005, 10)
    assert np.array_equal(free, ref.free) and samples == ref.samples
    # two arms
    bb, b0, b1 = _facing_arm()
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    ref = motions_free(bodies, q0[:1500], q1[:1500], bb, b0, b1, 0.005)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    monkeypatch.setattr(bodies.kernels(), "_settle", (0.0, 0.0))
    assert not np.array_equal(motions_free(bodies, q0[:1500], q1[:1500], bb, b0, b1, 0.005), ref)


def test_bounded_capsule_pairs_keep_the_decisions(monkeypatch: pytest.MonkeyPatch) -> None:
    """The bounding-box bound of ``_certify_chain`` (capsule pairs left unmeasured).

    Against NumPy's bisection (which measures everything) for the six-axis arm,
    and against the compiled bisection without the bound (scale inf, which the
    tests above compare with NumPy) for the UR5's mesh-refined self pairs and
    for two arms: the same decisions, first hits, sample counts and hand-overs,
    with pairs bounded. Negative control: a bound kept wherever it clears the
    clearance (scale 0) changes them.
    """
    from planner.coordination.prioritised import motions_free

    def run(fused, *args, scale: float, **kwargs):
        monkeypatch.setattr(fused, "_bound", scale)
        stats: dict = {}
        out = fused.certify(*args, stats=stats, **kwargs)
        return out, stats["bounded"]

    # the six-axis arm against NumPy
    arm = _arm("six_axis_arm_tool")
    bodies = arm_bodies(arm, "capsules")
    q0, q1 = _edges(arm, 3000, 4)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    m0, m1 = (node_margins(bodies, q, OBSTACLES, 0.005) for q in (q0, q1))
    rate = margin_rates(bodies, q0, q1)
    ref = certify_motions(
        m0, m1, rate,
        lambda i, s: node_margins(bodies, q0[i] + s[:, None] * (q1 - q0)[i], OBSTACLES, 0.005))
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    fused = bodies.compiled(OBSTACLES)
    (free, hit, samples, _), bounded = run(fused, q0, q1, m0, m1, rate, 0.005, 10, scale=1.0)
    assert bounded > 0
    assert np.array_equal(free, ref.free) and samples == ref.samples
    assert np.array_equal(hit, ref.hit_s, equal_nan=True)
    (free0, hit0, samples0, _), _ = run(fused, q0, q1, m0, m1, rate, 0.005, 10, scale=0.0)
    assert not (np.array_equal(free0, ref.free) and samples0 == ref.samples
                and np.array_equal(hit0, ref.hit_s, equal_nan=True))
    # the UR5: refined self pairs, against the compiled bisection without the bound
    ur5 = _arm("ur5")
    ub = arm_bodies(ur5, "capsules")
    u0, u1 = _edges(ur5, 3000, 6)
    um0, um1 = (node_margins(ub, q, OBSTACLES, 0.005) for q in (u0, u1))
    urate = margin_rates(ub, u0, u1)
    kern = ub.compiled(OBSTACLES)
    below = max(ub.refine_below, 0.005)
    args = (u0, u1, um0, um1, urate, 0.005, 10, below)
    without, none = run(kern, *args, scale=math.inf)
    with_, bounded = run(kern, *args, scale=1.0)
    assert none == 0 and bounded > 0 and without[3].any() and not without[3].all()
    assert np.array_equal(without[0][~without[3]], with_[0][~with_[3]])
    assert np.array_equal(without[3], with_[3]) and without[2] == with_[2]
    assert np.array_equal(without[1], with_[1], equal_nan=True)
    # two arms, against NumPy's motions_free
    bb, b0, b1 = _facing_arm()
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    ref2 = motions_free(bodies, q0[:1500], q1[:1500], bb, b0, b1, 0.005)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    ka = bodies.kernels()
    calls = []
    real = type(ka).certify_pair

    def counted(self, *a, **k):
        stats: dict = {}
        out = real(self, *a, stats=stats, **k)
        calls.append(stats["bounded"])
        return out

    monkeypatch.setattr(type(ka), "certify_pair", counted)
    assert np.array_equal(motions_free(bodies, q0[:1500], q1[:1500], bb, b0, b1, 0.005), ref2)
    assert sum(calls) > 0
    monkeypatch.setattr(ka, "_bound", 0.0)
    assert not np.array_equal(motions_free(bodies, q0[:1500], q1[:1500], bb, b0, b1, 0.005),
                              ref2)


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5"])
@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_motions_between_rows_equal_gathered_motions(monkeypatch: pytest.MonkeyPatch, name: str,
                                                     backend: str) -> None:
    """check_motions over node rows (index0, index1) decides as on the gathered rows.

    The Cspace build's edges: the kernels read the end points in place. The UR5's
    mesh-refined self pairs take the NumPy hand-over for some motions, on their
    own rows. Both kernels; rows used many times, in any order.
    """
    arm = _arm(name)
    bodies = arm_bodies(arm, "capsules")
    monkeypatch.setenv("SSVPLAN_KERNELS", backend)
    monkeypatch.setenv("SSVPLAN_THREADS", "3")
    rng = np.random.default_rng(31)
    nodes = _configs(arm, 300, 30)
    nodes[150:] = nodes[:150] + rng.normal(size=(150, arm.nq)) * 0.1  # near pairs too
    i0 = rng.integers(0, 300, size=2000)
    i1 = np.where(rng.random(2000) < 0.5, (i0 + 150) % 300, rng.integers(0, 300, size=2000))
    m = node_margins(bodies, nodes, OBSTACLES, 0.005)
    from planner.world.motion_bound import motion_bounds

    rho = motion_bounds(arm).axis_distances(nodes)
    import planner.cspace.motions as motions_mod

    handed = []
    real = motions_mod.certify_motions
    monkeypatch.setattr(motions_mod, "certify_motions",
                        lambda m0, *a, **k: handed.append(len(m0)) or real(m0, *a, **k))
    got = check_motions(bodies, nodes, nodes, OBSTACLES, 0.005, margin0=m, margin1=m,
                        rho0=rho, rho1=rho, index0=i0, index1=i1)
    if name == "ur5":  # the mesh-refined arm: some motions go to NumPy on their own rows
        assert handed and 0 < handed[0] < len(i0) if backend == "numba" else handed
    monkeypatch.setattr(motions_mod, "certify_motions", real)
    ref = check_motions(bodies, nodes[i0], nodes[i1], OBSTACLES, 0.005, margin0=m[i0],
                        margin1=m[i1], rho0=rho[i0], rho1=rho[i1])
    assert 0 < ref.sum() < len(ref)
    assert np.array_equal(got, ref)
    assert np.array_equal(margin_rates(bodies, nodes, nodes, rho, rho, index0=i0, index1=i1),
                          margin_rates(bodies, nodes[i0], nodes[i1], rho[i0], rho[i1]))
    with pytest.raises(GeometryError, match="index0 and index1"):
        check_motions(bodies, nodes, nodes, OBSTACLES, 0.005, index0=i0)
    with pytest.raises(GeometryError, match="out of range"):
        check_motions(bodies, nodes, nodes, OBSTACLES, 0.005, index0=[-1], index1=[0])
    if backend == "numba":
        with pytest.raises(GeometryError, match="out of range"):
            bodies.compiled(OBSTACLES).certify(nodes, nodes, m, m, np.zeros((1, m.shape[1])),
                                               0.005, 10, index0=[0], index1=[300])


def test_certificate_is_sound_dense_replay(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every motion the compiled certificate passes is clear at 257 samples along it.

    Negative control: a certifier told that nothing moves (zero rates) passes
    motions the same replay finds in collision, so the replay would catch an
    unsound certificate.
    """
    arm = _arm("six_axis_arm_tool")
    bodies = arm_bodies(arm, "capsules")
    q0, q1 = _edges(arm, 1500, 5)
    clearance = 0.005
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    fused = bodies.compiled(OBSTACLES)
    m0 = node_margins(bodies, q0, OBSTACLES, clearance)
    m1 = node_margins(bodies, q1, OBSTACLES, clearance)
    rate = margin_rates(bodies, q0, q1)
    free, _, _, _ = fused.certify(q0, q1, m0, m1, rate, clearance, 10)
    blind, _, _, _ = fused.certify(q0, q1, m0, m1, np.zeros_like(rate), clearance, 10)
    s = np.linspace(0.0, 1.0, 257)

    def dense_min(idx: np.ndarray) -> np.ndarray:
        q = q0[idx, None] + s[None, :, None] * (q1 - q0)[idx, None]
        monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
        d = node_margins(bodies, q.reshape(-1, arm.nq), OBSTACLES, clearance)
        return d.min(axis=1).reshape(len(idx), len(s)).min(axis=1)

    passed = np.flatnonzero(free)
    assert passed.size > 100
    assert np.all(dense_min(passed) >= 0.0)
    only_blind = np.flatnonzero(blind & ~free)
    assert only_blind.size and np.any(dense_min(only_blind) < 0.0)


def test_check_motions_takes_the_compiled_certificate(monkeypatch: pytest.MonkeyPatch) -> None:
    """check_motions runs the compiled loop under numba, with the NumPy path's answer."""
    arm = _arm("six_axis_arm_tool")
    bodies = arm_bodies(arm, "capsules")
    q0, q1 = _edges(arm, 800, 6)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    ref = check_motions(bodies, q0, q1, OBSTACLES, 0.005)
    calls = []
    original = ChainCapsules.certify

    def spy(self, *args, **kwargs):
        calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(ChainCapsules, "certify", spy)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    got = check_motions(bodies, q0, q1, OBSTACLES, 0.005)
    assert calls and np.array_equal(got, ref)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_mesh_refined_arms_decide_as_numpy(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """Self pairs refined on the meshes: the compiled bisection hands over where they matter.

    A motion whose samples bring a self pair closer than the refinement's
    threshold goes to the NumPy certificate (the refined margins); the others
    are decided in the compiled loop, on margins that equal the refined ones.
    Both kinds occur, and every decision is NumPy's.
    """
    arm = _arm(name)
    bodies = arm_bodies(arm, "capsules")
    assert bodies.refined
    q0, q1 = _edges(arm, 600, 7)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    ref = check_motions(bodies, q0, q1, OBSTACLES, 0.005)
    handed = []
    original = ChainCapsules.certify

    def spy(self, *args, **kwargs):
        out = original(self, *args, **kwargs)
        handed.append((int(out[3].sum()), len(out[3])))
        return out

    monkeypatch.setattr(ChainCapsules, "certify", spy)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    got = check_motions(bodies, q0, q1, OBSTACLES, 0.005)
    assert np.array_equal(got, ref)
    assert handed and 0 < handed[0][0] < handed[0][1]
    assert 0 < ref.sum() < len(ref)


def test_unaligned_joint_falls_back_to_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    arm = _arm("six_axis_arm_tool")
    bodies = arm_bodies(arm, "capsules")
    aligned = arm.chain.aligned.copy()
    aligned[3] = -1
    monkeypatch.setattr(arm.chain, "aligned", aligned)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    assert bodies.compiled(OBSTACLES) is None
    with pytest.raises(GeometryError, match="coordinate axis"):
        ChainCapsules(arm.chain.parents, arm.chain.idx_q, aligned, arm.chain.place_r,
                      arm.chain.place_p, arm.chain.base_r, arm.chain.base_p, [1], [[0, 0, 0]],
                      [[0, 0, 0.1]], [0.01], [], [], [], [])


def test_aligned_axes_read_from_the_model() -> None:
    """Table I arm: every joint about z; UR5: z, y, y, y, z, y (the closed form of each)."""
    assert _arm("six_axis_arm_tool").chain.aligned[1:].tolist() == [2] * 6
    assert _arm("ur5").chain.aligned[1:].tolist() == [2, 1, 1, 1, 2, 1]


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5", "panda"])
def test_placement_bit_for_bit(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """The compiled placement equals Robot.capsules_in_world exactly."""
    arm = _arm(name)
    bodies = arm_bodies(arm, "capsules")
    q = _configs(arm, 300, 8)
    seg, radii = arm.capsules_in_world(q)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    got, got_r = bodies.place(q)
    assert got.shape == seg.shape and np.array_equal(got, seg)
    assert np.array_equal(got_r, radii)
    assert np.array_equal(bodies.place(q[0])[0], seg[:1])


@pytest.mark.parametrize(("name_a", "name_b"), [("six_axis_arm_tool", "six_axis_arm_tool"),
                                                ("ur5", "panda")])
def test_arm_pair_certificate_equals_numpy(monkeypatch: pytest.MonkeyPatch, name_a: str,
                                           name_b: str) -> None:
    """motions_free compiled (two arms moving, or one at rest, or both kinds of row in one
    batch: the loop places an arm at rest once per motion) decides as in NumPy."""
    from planner.coordination.prioritised import motions_free

    arm_a = load_robot(name_a, base=pose_from_xyz_rpy([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]))
    arm_b = load_robot(name_b, base=pose_from_xyz_rpy([0.7, 0.1, 0.0], [0.0, 0.0, math.pi]))
    ba, bb = arm_bodies(arm_a, "capsules"), arm_bodies(arm_b, "capsules")
    a0, a1 = _edges(arm_a, 1500, 9)
    b0, b1 = _edges(arm_b, 1500, 10)
    still = np.random.default_rng(11).random(len(b0)) < 0.5
    for rest in (False, True, "mixed"):
        bend = np.where(still[:, None], b0, b1) if rest == "mixed" else b0 if rest else b1
        monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
        ref = motions_free(ba, a0, a1, bb, b0, bend, 0.005)
        calls = []
        original = ChainCapsules.certify_pair
        monkeypatch.setattr(ChainCapsules, "certify_pair",
                            lambda self, *a: calls.append(1) or original(self, *a))
        monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
        got = motions_free(ba, a0, a1, bb, b0, bend, 0.005)
        monkeypatch.undo()
        assert calls and 0 < ref.sum() < len(ref)
        assert np.array_equal(got, ref)


@pytest.mark.parametrize(("name_a", "name_b"), [("six_axis_arm_tool", "six_axis_arm_tool"),
                                                ("ur5", "panda"), ("panda", "ur5")])
@pytest.mark.parametrize("threads", ["1", "3"])
def test_pair_motion_terms_bit_for_bit(monkeypatch: pytest.MonkeyPatch, name_a: str,
                                       name_b: str, threads: str) -> None:
    """pair_motion_terms (one compiled loop per batch) gives the margins and rates of the
    separate NumPy calls exactly: bodies_distances minus the clearance at both ends, and the
    two arms' body rates summed over the body pairs. The batch repeats ends row after row
    (the loop computes such an end once), holds arms at rest, and has rows that differ from
    the one before by a signed zero, by one ulp and by 1e-12 rad only (computed again: the
    last changes the reference's margins, so a row reused on near equality would show)."""
    from planner.world import bodies_distances, motion_bounds, pair_motion_terms

    arm_a = load_robot(name_a, base=pose_from_xyz_rpy([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]))
    arm_b = load_robot(name_b, base=pose_from_xyz_rpy([0.7, 0.1, 0.0], [0.0, 0.0, math.pi]))
    ba, bb = arm_bodies(arm_a, "capsules"), arm_bodies(arm_b, "capsules")
    rng = np.random.default_rng(21)
    a0, a1 = _edges(arm_a, 300, 22)
    b0, b1 = _edges(arm_b, 300, 23)
    rep = rng.random(300) < 0.6  # an end repeating the row before's
    for x in (a0, a1, b0, b1):
        for i in np.flatnonzero(rep[1:]) + 1:
            if rng.random() < 0.5:
                x[i] = x[i - 1]
    b1[:40] = b0[:40]  # b at rest
    a1[40:60] = a0[40:60]  # a at rest (a wait)
    a0[100, 1] = 0.0
    a0[101] = a0[100]
    a0[101, 1] = -0.0  # a signed zero
    a0[103] = a0[102]
    a0[103, 2] = np.nextafter(a0[102, 2], np.inf)  # one ulp
    a0[105] = a0[104]
    a0[105, 2] += 1e-12
    clearance = 0.005

    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    assert pair_motion_terms(ba, a0, a1, bb, b0, b1, clearance) is None
    m0 = bodies_distances(ba, a0, bb, b0) - clearance
    m1 = bodies_distances(ba, a1, bb, b1) - clearance

    def rates(body, q0, q1):
        mb = motion_bounds(body.robot)
        return body.body_rates(q0, q1, mb.axis_distances(q0), mb.axis_distances(q1))

    la, lb = rates(ba, a0, a1), rates(bb, b0, b1)
    rate = (la[:, :, None] + lb[:, None, :]).reshape(len(a0), -1)
    assert not np.array_equal(m0[105], m0[104])
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    monkeypatch.setenv("SSVPLAN_THREADS", threads)
    got = pair_motion_terms(ba, a0, a1, bb, b0, b1, clearance)
    assert got is not None
    for g, r in zip(got, (m0, m1, rate), strict=True):
        assert g.shape == r.shape == (len(a0), len(ba) * len(bb))
        assert np.array_equal(g.view(np.uint64), r.view(np.uint64))
    one = pair_motion_terms(ba, a0[7], a1[7], bb, b0[7], b1[7], clearance)
    assert all(np.array_equal(g, r[7:8]) for g, r in zip(one, (m0, m1, rate), strict=True))
    none = pair_motion_terms(ba, a0[:0], a1[:0], bb, b0[:0], b1[:0], clearance)
    assert all(g.shape == (0, len(ba) * len(bb)) for g in none)
    with pytest.raises(GeometryError, match="b1 has shape"):
        pair_motion_terms(ba, a0, a1, bb, b0, b1[:, :3], clearance)
    with pytest.raises(GeometryError, match="do not fit"):
        ba.kernels().pair_terms(bb.kernels(), a0, a1, b0, b1, clearance,
                                (np.zeros((2, 2), bool),) * 4, (np.zeros((2, 2), bool),) * 4)
    # mesh bodies go through coal: no compiled terms
    assert pair_motion_terms(arm_bodies(arm_a, "urdf"), a0, a1, bb, b0, b1, clearance) is None


@pytest.mark.parametrize(("name_a", "name_b"), [("six_axis_arm_tool", "six_axis_arm_tool"),
                                                ("ur5", "panda")])
def test_coordination_cells_equal_numpy(monkeypatch: pytest.MonkeyPatch, name_a: str,
                                        name_b: str) -> None:
    """PairGeometry.cells compiled decides every cell as the NumPy rectangles do.

    Two random paths that cross each other's reach (free, colliding and
    undecided cells), the default budget and depth, a small budget (cells
    stopped by it), a shallow depth (cells left unproved), and threads.
    """
    from planner.coordination.schedule import PairGeometry

    arm_a = load_robot(name_a, base=pose_from_xyz_rpy([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]))
    arm_b = load_robot(name_b, base=pose_from_xyz_rpy([0.75, 0.1, 0.0], [0.0, 0.0, math.pi]))
    ba, bb = arm_bodies(arm_a, "capsules"), arm_bodies(arm_b, "capsules")
    rng = np.random.default_rng(21)

    def path(arm, n):
        ends = rng.uniform(arm.chain.lower, arm.chain.upper, size=(2, arm.nq)) * 0.4
        s = np.linspace(0.0, 1.0, n)[:, None]
        return ends[0] + s * (ends[1] - ends[0]) + rng.normal(size=(n, arm.nq)) * 0.05

    qa, qb = path(arm_a, 30), path(arm_b, 26)
    ii, jj = (x.ravel() for x in np.meshgrid(np.arange(29), np.arange(25), indexing="ij"))
    monkeypatch.setenv("SSVPLAN_THREADS", "3")
    outcomes = set()
    for depth, budget in ((10, 512), (10, 6), (2, 512)):
        monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
        geo = PairGeometry(ba, qa, bb, qb, 0.005, max_depth=depth)
        ref = geo.cells(ii, jj, max_evaluations=budget)
        calls = []
        original = ChainCapsules.certify_cells
        monkeypatch.setattr(ChainCapsules, "certify_cells",
                            lambda self, *a: calls.append(1) or original(self, *a))
        monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
        got = PairGeometry(ba, qa, bb, qb, 0.005, max_depth=depth).cells(
            ii, jj, max_evaluations=budget)
        monkeypatch.setattr(ChainCapsules, "certify_cells", original)
        assert calls and np.array_equal(got, ref), (depth, budget)
        assert 0 < ref.sum() < len(ref)
        outcomes.add(int(ref.sum()))
        rest = geo.rest
        assert not got[~(rest[ii, jj] & rest[ii + 1, jj] & rest[ii, jj + 1]
                         & rest[ii + 1, jj + 1])].any()  # a colliding corner is never free
    assert len(outcomes) == 3  # the budget and the depth each decide some cells
    # negative control of the settled channels: a rule that settles every positive
    # channel (scale 0, no tolerance) changes decisions the comparison above keeps
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    ref = PairGeometry(ba, qa, bb, qb, 0.005).cells(ii, jj)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    monkeypatch.setattr(ba.kernels(), "_settle", (0.0, 0.0))
    assert not np.array_equal(PairGeometry(ba, qa, bb, qb, 0.005).cells(ii, jj), ref)
    monkeypatch.undo()
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    with pytest.raises(GeometryError, match="out of range"):
        ba.kernels().certify_cells(bb.kernels(), qa, qb, [29], [0], geo.margins, geo.levers_a,
                                   geo.levers_b, 0.005, 10, 512)


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5", "panda"])
def test_axis_distances_bit_for_bit(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """The motion bound's distances from the joint axes, compiled, equal NumPy's exactly."""
    from planner.world import motion_bounds

    arm = _arm(name)
    mb = motion_bounds(arm)
    q = _configs(arm, 300, 11)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    ref = mb.axis_distances(q)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    got = mb.axis_distances(q)
    assert mb._kernels() is not None
    assert got.shape == ref.shape and np.array_equal(got, ref)
    assert np.array_equal(mb.axis_distances(q[5]), ref[5:6])
    # 0 exactly where a joint does not move a capsule, positive where it does
    assert np.all(got[:, ~(mb.lever_arms > 0)] == 0.0)


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5", "panda"])
def test_margin_rates_bit_for_bit(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """The certificate's displacement bounds, compiled, equal NumPy's exactly.

    The UR5 and the Panda have mesh-refined self pairs (their extra radius levers).
    The inputs stay writable: the compiled calls only read them.
    """
    arm = _arm(name)
    bodies = arm_bodies(arm, "capsules")
    q0, q1 = _edges(arm, 500, 12)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    ref = margin_rates(bodies, q0, q1)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    assert bodies.compiled_rates() is not None
    got = margin_rates(bodies, q0, q1)
    assert got.shape == ref.shape == (len(q0), len(bodies) + len(bodies.self_pairs))
    assert np.array_equal(got, ref)
    assert q0.flags.writeable and q1.flags.writeable
    assert margin_rates(bodies, q0[:0], q1[:0]).shape == (0, ref.shape[1])


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5", "panda"])
def test_margin_rates_of_non_finite_motions_are_numpys(monkeypatch: pytest.MonkeyPatch,
                                                       name: str) -> None:
    """The compiled rates skip the products with an exact zero lever or mask, which changes
    no bit while the joint motions are finite; an infinite or NaN motion takes every term,
    so its NaNs and infinities are NumPy's (an infinite motion times a zero lever is NaN
    there). Control: the reference has NaN in self-pair channels of those rows, which a
    sum that skipped the zero terms would not have everywhere."""
    arm = _arm(name)
    bodies = arm_bodies(arm, "capsules")
    q0, q1 = _edges(arm, 60, 31)
    q1[3, 1] = np.inf
    q1[7, 0] = np.nan
    q1[9, arm.nq - 1] = -np.inf
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    with np.errstate(invalid="ignore"):
        ref = margin_rates(bodies, q0, q1)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    got = margin_rates(bodies, q0, q1)
    assert np.array_equal(got, ref, equal_nan=True)
    k = len(bodies)
    assert np.isnan(ref[[3, 7, 9], k:]).any() and np.isfinite(ref[[0, 1, 2]]).all()


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5", "panda"])
def test_body_rates_bit_for_bit(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """The bodies' displacement bounds (the arm-arm checks' rates), compiled, equal NumPy's.

    The reference is the sum of ``joint_levers`` over the joints, as the coordination
    code took it before (NumPy's ``sum``, which adds in joint order here: every arm
    has more than one body), and the same sum term by term; the rows are independent
    (threads, one row, no row). The Panda (nine joints) runs the compiled rates too.
    """
    from planner.world.bodies import ArmBodies

    arm = _arm(name)
    bodies = arm_bodies(arm, "capsules")
    q0, q1 = _edges(arm, 700, 14)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    levers = bodies.joint_levers(q0, q1)
    ref = levers.sum(axis=1)
    in_order = levers[:, 0].copy()
    for j in range(1, levers.shape[1]):
        in_order += levers[:, j]
    assert np.array_equal(ref, in_order)
    assert np.array_equal(bodies.body_rates(q0, q1), ref)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    monkeypatch.setenv("SSVPLAN_THREADS", "3")
    calls, numpy_calls = [], []
    real = bodies.compiled_rates
    monkeypatch.setattr(bodies, "compiled_rates", lambda: calls.append(1) or real())
    real_numpy = ArmBodies.body_rates
    monkeypatch.setattr(ArmBodies, "body_rates",
                        lambda self, *a: numpy_calls.append(1) or real_numpy(self, *a))
    got = bodies.body_rates(q0, q1)
    assert calls and real() is not None and not numpy_calls
    assert got.shape == ref.shape == (len(q0), len(bodies))
    assert np.array_equal(got.view(np.uint64), ref.view(np.uint64))
    assert np.array_equal(bodies.body_rates(q0[3], q1[3]), ref[3:4])
    assert bodies.body_rates(q0[:0], q1[:0]).shape == (0, len(bodies))
    # with the axis distances given (as the callers pass them)
    from planner.world.motion_bound import motion_bounds

    mb = motion_bounds(arm)
    r0, r1 = mb.axis_distances(q0), mb.axis_distances(q1)
    assert np.array_equal(bodies.body_rates(q0, q1, r0, r1), ref)


def test_wrong_shapes_never_reach_the_compiled_loops(monkeypatch: pytest.MonkeyPatch) -> None:
    """The loops do not check indices: every entry point checks the shapes first."""
    arm = _arm("six_axis_arm_tool")
    bodies = arm_bodies(arm, "capsules")
    q0, q1 = _edges(arm, 50, 13)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    m0 = node_margins(bodies, q0, OBSTACLES, 0.01)
    m1 = node_margins(bodies, q1, OBSTACLES, 0.01)
    fused = bodies.compiled(OBSTACLES)
    rate = margin_rates(bodies, q0, q1)
    with pytest.raises(GeometryError, match="margin0 has shape"):
        check_motions(bodies, q0, q1, OBSTACLES, 0.01, margin0=m0[:, :3], margin1=m1[:, :3])
    with pytest.raises(GeometryError, match="margin0 has shape"):
        fused.certify(q0, q1, m0[:5], m1, rate, 0.01, 10)
    with pytest.raises(GeometryError, match="q1 has shape"):
        fused.certify(q0, q1[:, :4], m0, m1, rate, 0.01, 10)
    with pytest.raises(GeometryError, match="q has shape"):
        fused.distances(q0[:, :5])
    with pytest.raises(GeometryError, match="rate has shape"):
        fused.certify_pair(fused, q0, q1, q0, q1, np.zeros((50, 64)), np.zeros((50, 64)),
                           np.zeros((50, 63)), 0.01, 10)
    from planner.world import motion_bounds

    mb = motion_bounds(arm)
    with pytest.raises(GeometryError, match="rho0 has shape"):
        fused.margin_rates(q0, q1, np.zeros((50, 6, 3)), np.zeros((50, 6, 8)), mb.lever_arms,
                           mb._after, bodies.capsule_of, np.zeros((6, 8)), bodies.self_pairs,
                           np.zeros((2, 6, len(bodies.self_pairs))))


def test_the_rates_arm_arrays_are_checked_once_only_when_read_only(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """margin_rates keeps its checked arm arrays only for read-only ones (their contents
    cannot change): a writable array is checked again on every call, so an index made
    out of range after a good call is refused (the control); a read-only bad one is
    refused on every call; kept arrays give the unkept call's rates, bit for bit."""
    from planner.world import motion_bounds, self_pair_masks

    arm = _arm("ur5")
    bodies = arm_bodies(arm, "capsules")
    q0, q1 = _edges(arm, 40, 15)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    fused = bodies.kernels()
    mb = motion_bounds(arm)
    r0, r1 = mb.axis_distances(q0), mb.axis_distances(q1)
    pairs = bodies.self_pairs
    masks = self_pair_masks(arm, bodies.capsule_of[pairs])
    extra = bodies._extra
    assert not any(x.flags.writeable for x in (mb.lever_arms, mb._after, bodies.capsule_of,
                                                extra, pairs, masks))
    fused._rate_kept.clear()
    args = (mb.lever_arms, mb._after, bodies.capsule_of, extra)
    kept = fused.margin_rates(q0, q1, r0, r1, *args, pairs, masks)
    assert len(fused._rate_kept) == 1
    again = fused.margin_rates(q0, q1, r0, r1, *args, pairs, masks)
    assert len(fused._rate_kept) == 1 and np.array_equal(again, kept)
    loose = pairs.copy()  # writable: never kept
    fresh = fused.margin_rates(q0, q1, r0, r1, *args, loose, masks)
    assert len(fused._rate_kept) == 1 and np.array_equal(fresh, kept)
    loose[0, 0] = len(bodies) + 3
    with pytest.raises(GeometryError, match="index out of range"):
        fused.margin_rates(q0, q1, r0, r1, *args, loose, masks)
    loose.setflags(write=False)
    for _ in range(2):
        with pytest.raises(GeometryError, match="index out of range"):
            fused.margin_rates(q0, q1, r0, r1, *args, loose, masks)
    assert len(fused._rate_kept) == 1
    under = pairs.copy()  # a read-only view of a writable array: its contents can change
    view = under[:]
    view.setflags(write=False)
    assert np.array_equal(fused.margin_rates(q0, q1, r0, r1, *args, view, masks), kept)
    assert len(fused._rate_kept) == 1  # not kept
    under[0, 0] = len(bodies) + 3
    with pytest.raises(GeometryError, match="index out of range"):
        fused.margin_rates(q0, q1, r0, r1, *args, view, masks)


def test_the_box_gap_is_a_lower_bound_of_the_segments_distance() -> None:
    """``_box_gap`` against ``_segment_segment`` (the certificate's exact distance) on random,
    parallel, crossing and zero-length segments: never above it, and tight for
    boxes apart along one axis (a pair stacked in z)."""
    from planner.ssv.compiled import _box_gap, _segment_segment

    rng = np.random.default_rng(2)
    segs = []
    for _ in range(4000):
        a = rng.normal(size=(2, 3)) * rng.choice([0.01, 0.3, 2.0])
        kind = rng.integers(4)
        if kind == 0:
            b = rng.normal(size=(2, 3))
        elif kind == 1:  # parallel, shifted
            b = a + rng.normal(size=3) * 0.1
        elif kind == 2:  # zero length
            b = np.repeat(rng.normal(size=(1, 3)), 2, axis=0)
        else:  # crossing near a's middle
            mid = a.mean(axis=0)
            d = rng.normal(size=3)
            b = np.array([mid - d, mid + d])
        segs.append((a, b))
    worst = -np.inf
    for a, b in segs:
        sa, sb = a[None], b[None]
        gap = _box_gap(sa, 0, sb, 0)
        exact = math.sqrt(_segment_segment(tuple(a[0]), tuple(a[1]), tuple(b[0]), tuple(b[1])))
        worst = max(worst, gap - exact)
    assert worst <= 64 * np.finfo(float).eps * 10  # (coordinates up to about 10 m)
    stacked = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], [[0.2, 0.0, 0.5], [0.7, 0.0, 0.5]]])
    assert _box_gap(stacked, 0, stacked, 1) == 0.5
    nan = stacked.copy()
    nan[1, 0, 2] = np.nan
    assert math.isnan(_box_gap(nan, 0, nan, 1))
