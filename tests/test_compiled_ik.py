"""The compiled damped-least-squares IK (robots.compiled_ik) against Chain.ik in NumPy.

The same iteration in another arithmetic order (plain loops instead of
OpenBLAS / LAPACK): the same success flags, configurations within 1e-8 rad,
residuals within the tolerance, and the same Cspaces for the paper's examples.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("numba")

import planner  # noqa: E402
from robots import chain as chain_mod  # noqa: E402
from robots import compiled_ik, load_robot, pose_from_xyz_rpy  # noqa: E402

BASE = pose_from_xyz_rpy([0.1, 0.2, 0.3], [math.pi, 0.2, 0.1])
TOL = 1e-10


def _problem(name: str, n: int, seed: int):
    arm = load_robot(name, base=BASE)
    c = arm.chain
    rng = np.random.default_rng(seed)
    qt = rng.uniform(c.lower, c.upper, size=(n, arm.nq))
    rf, pf = c.frame_poses(qt, arm.ee_joint, arm.ee_placement)
    seeds = qt + rng.normal(size=qt.shape) * rng.choice([0.01, 0.1, 0.5, 2.0], size=(n, 1))
    return arm, rf, pf, seeds


def _ik(monkeypatch, backend: str, arm, pf, seeds, rot):
    monkeypatch.setenv("SSVPLAN_KERNELS", backend)
    return arm.chain.ik(arm.ee_joint, arm.ee_placement, pf, seeds, target_rotation=rot,
                        tolerance=TOL, max_iterations=60)


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5", "panda"])
@pytest.mark.parametrize("full", [False, True])
def test_same_solutions_as_numpy(monkeypatch: pytest.MonkeyPatch, name: str, full: bool) -> None:
    arm, rf, pf, seeds = _problem(name, 600, 1)
    rot = rf if full else None
    ref = _ik(monkeypatch, "numpy", arm, pf, seeds, rot)
    calls = []
    real = compiled_ik.solve
    monkeypatch.setattr(compiled_ik, "solve", lambda *a: calls.append(1) or real(*a))
    got = _ik(monkeypatch, "auto", arm, pf, seeds, rot)
    assert calls  # the compiled loop ran
    assert 0 < ref.success.sum() < len(pf)  # some seeds are too far: both outcomes occur
    assert np.array_equal(got.success, ref.success)
    ok = ref.success
    assert np.abs(got.q[ok] - ref.q[ok]).max() <= 1e-8
    assert np.all(got.position_error[ok] <= TOL) and np.all(got.rotation_error[ok] <= TOL)
    # the residuals it reports are the configurations' own (an independent FK)
    r_f, p_f = arm.chain.frame_poses(got.q, arm.ee_joint, arm.ee_placement)
    assert np.allclose(np.linalg.norm(pf - p_f, axis=1), got.position_error, rtol=0.0,
                       atol=64 * np.finfo(float).eps)
    assert np.all((got.q >= arm.chain.lower) & (got.q <= arm.chain.upper))
    assert got.iterations == ref.iterations


def test_rotation_errors_near_pi_are_solved_in_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    """A target turned by pi from the seed's orientation: NumPy's log3 path, same answer."""
    arm = _problem("six_axis_arm_tool", 1, 2)[0]
    q0 = np.random.default_rng(3).uniform(arm.chain.lower, arm.chain.upper, size=(40, 6))
    r0, p0 = arm.chain.frame_poses(q0, arm.ee_joint, arm.ee_placement)
    flip = np.diag([1.0, -1.0, -1.0])  # pi about x
    target = r0 @ flip
    ref = _ik(monkeypatch, "numpy", arm, p0, q0, target)
    out = compiled_ik.solve(arm.chain, arm.ee_joint, arm.ee_placement, p0, q0, target, TOL,
                            60, 1e-6, 0.3, 8)
    assert out[4].all()  # every row flagged near pi at its first iteration
    got = _ik(monkeypatch, "auto", arm, p0, q0, target)
    assert np.array_equal(got.q, ref.q) and np.array_equal(got.success, ref.success)


def test_unaligned_or_prismatic_chains_keep_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    arm, rf, pf, seeds = _problem("ur5", 20, 4)
    aligned = arm.chain.aligned.copy()
    aligned[2] = -1
    monkeypatch.setattr(arm.chain, "aligned", aligned)
    assert compiled_ik.solve(arm.chain, arm.ee_joint, arm.ee_placement, pf, seeds, rf, TOL,
                             60, 1e-6, 0.3, 8) is None
    ref = _ik(monkeypatch, "numpy", arm, pf, seeds, rf)
    got = _ik(monkeypatch, "auto", arm, pf, seeds, rf)
    assert np.array_equal(got.q, ref.q)


def test_numpy_setting_never_imports_the_compiled_ik(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    assert chain_mod._compiled_ik() is None
    monkeypatch.setenv("SSVPLAN_KERNELS", "auto")
    assert chain_mod._compiled_ik() is compiled_ik


@pytest.mark.parametrize("name", ["example1", "example2"])
def test_paper_cspaces_do_not_change(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """Examples 1 and 2: the same nodes, statuses and edges; configurations within 1e-8 rad."""
    def cspaces(backend: str):
        monkeypatch.setenv("SSVPLAN_KERNELS", backend)
        cell = planner.prepare_cell(planner.load_scenario(name))
        return [a.cspace.to_arrays() for a in cell.arms]

    for ref, got in zip(cspaces("numpy"), cspaces("auto"), strict=True):
        for key in ("nodes", "edges", "counts", "status", "removed_flat"):
            assert np.array_equal(ref[key], got[key]), key
        assert np.abs(ref["q"] - got["q"]).max() <= 1e-8


def test_numba_setting_insists(monkeypatch: pytest.MonkeyPatch) -> None:
    """SSVPLAN_KERNELS=numba with numba unusable is an error, not a silent NumPy run."""
    from robots.errors import RobotError

    monkeypatch.setattr(chain_mod, "_COMPILED_IK", False)
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    with pytest.raises(RobotError, match="numba cannot be imported"):
        chain_mod._compiled_ik()
    monkeypatch.setenv("SSVPLAN_KERNELS", "auto")
    assert chain_mod._compiled_ik() is None


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5", "panda"])
def test_frame_jacobians_bit_for_bit(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """The compiled frame poses and Jacobians equal the NumPy ones exactly (threads included)."""
    arm = load_robot(name, base=BASE)
    rng = np.random.default_rng(7)
    q = rng.uniform(arm.chain.lower, arm.chain.upper, size=(1500, arm.nq))
    placement = pose_from_xyz_rpy([0.01, -0.02, 0.15], [0.3, -0.2, 0.1]) @ arm.ee_placement
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    ref = arm.chain.frame_jacobians(q, arm.ee_joint, placement)
    ref_poses = arm.chain.frame_poses(q, arm.ee_joint, placement)
    calls = []
    real = compiled_ik.frame_jacobians
    monkeypatch.setattr(compiled_ik, "frame_jacobians",
                        lambda *a: calls.append(1) or real(*a))
    monkeypatch.setenv("SSVPLAN_KERNELS", "auto")
    monkeypatch.setenv("SSVPLAN_THREADS", "3")
    got = arm.chain.frame_jacobians(q, arm.ee_joint, placement)
    assert calls
    for a, b in zip(got, ref, strict=True):  # as bits: signed zeros count too
        assert a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))
    # frame_poses takes the same compiled loop (the paths' lengths, the connectors)
    n_calls = len(calls)
    poses = arm.chain.frame_poses(q, arm.ee_joint, placement)
    assert len(calls) == n_calls + 1
    for a, b in zip(poses, ref_poses, strict=True):
        assert a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))
    # and against Robot.jacobian (Pinocchio, an independent oracle) at the arm's own frame
    _, _, jac = arm.chain.frame_jacobians(q[::300], arm.ee_joint, arm.ee_placement)
    for qi, ji in zip(q[::300], jac, strict=True):
        np.testing.assert_allclose(ji, arm.jacobian(qi), rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("name", ["six_axis_arm_tool", "ur5", "panda"])
def test_joint_poses_bit_for_bit(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """The compiled joint poses (the mesh refinement places the links with them) equal the
    NumPy ones exactly (threads, one row, no row); against Pinocchio, an independent oracle,
    through the end-effector frame. Input of the wrong shape takes the NumPy version, which
    reports it."""
    arm = load_robot(name, base=BASE)
    rng = np.random.default_rng(11)
    q = rng.uniform(arm.chain.lower, arm.chain.upper, size=(900, arm.nq))
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    ref = arm.chain.joint_poses(q)
    calls = []
    real = compiled_ik.joint_poses
    monkeypatch.setattr(compiled_ik, "joint_poses", lambda *a: calls.append(1) or real(*a))
    monkeypatch.setenv("SSVPLAN_KERNELS", "auto")
    monkeypatch.setenv("SSVPLAN_THREADS", "3")
    got = arm.chain.joint_poses(q)
    assert calls and real(arm.chain, q) is not None
    for a, b in zip(got, ref, strict=True):  # as bits: signed zeros count too
        assert a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))
    one = arm.chain.joint_poses(q[5])
    assert np.array_equal(one[0], ref[0][5:6]) and np.array_equal(one[1], ref[1][5:6])
    assert arm.chain.joint_poses(q[:0])[0].shape == (0, len(arm.chain.parents), 3, 3)
    j, m = arm.ee_joint, arm.ee_placement
    for n in range(0, len(q), 150):
        ee = got[1][n, j] + got[0][n, j] @ m[:3, 3]
        np.testing.assert_allclose(ee, arm.ee_position(q[n]), rtol=0.0, atol=1e-12)
    assert real(arm.chain, q[:, :-1]) is None
    with pytest.raises(IndexError):  # (NumPy's own error: a joint's angle is missing)
        arm.chain.joint_poses(q[:, :-1])
