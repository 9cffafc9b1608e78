"""The flood fill's compiled step (``fill_kernels.next_layer``) against its NumPy reference.

Both give the next layer of a Cspace build: every unreached 26-neighbour of a
layer's kept nodes, ascending, each with its seed parent (the neighbour in the
direction of least rank). The outputs are integers, so they must be equal;
random grids, statuses and layers (in any order) cover the box's faces and
corners. Negative control: the seed parent of the *largest* rank differs.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.cspace import build
from planner.cspace.graph import NodeStatus
from planner.world.grid import Grid


def _case(rng: np.random.Generator):
    shape = tuple(int(x) for x in rng.integers(2, 9, size=3))
    grid = Grid((0.0, 0.0, 0.0), tuple(0.1 * (s - 1) for s in shape), 0.1)
    status = rng.choice(np.array([-1, -1, -1, 0, 1, 3], dtype=np.int8), size=grid.size)
    ok = rng.permutation(np.flatnonzero(status == NodeStatus.KEPT))[:rng.integers(0, 40)]
    return grid, ok, status


def test_compiled_next_layer_equals_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("numba")
    rng = np.random.default_rng(11)
    cases = [_case(rng) for _ in range(300)]
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    want = [build.next_layer(*c) for c in cases]
    monkeypatch.setenv("SSVPLAN_KERNELS", "numba")
    got = [build.next_layer(*c) for c in cases]
    nonempty = 0
    for (wl, wp), (gl, gp) in zip(want, got, strict=True):
        assert gl.dtype == wl.dtype == np.int64 and gp.dtype == wp.dtype == np.int64
        assert np.array_equal(gl, wl) and np.array_equal(gp, wp)
        nonempty += len(wl) > 0
    assert nonempty > 200
    # control: the other tie rule (the largest rank) gives other seed parents
    monkeypatch.setattr(build, "_RANK", np.ascontiguousarray(25 - build._SEED_RANK))
    flipped = [build.next_layer(*c) for c in cases]
    assert all(np.array_equal(f[0], w[0]) for f, w in zip(flipped, want, strict=True))
    assert any(not np.array_equal(f[1], w[1]) for f, w in zip(flipped, want, strict=True))


def _fill_case(name: str, arm: int = 0, **options):
    """An arm of a shipped cell as ``fill_nodes`` takes it (the scenario's own options)."""
    import dataclasses
    from pathlib import Path

    from planner.coordination.cell import cspace_options, prepare_cell
    from planner.world.scenario import load_scenario

    path = name if name.startswith("example") else Path(__file__).parent / "scenarios" / name
    scn = load_scenario(path)
    cell = prepare_cell(scn)
    ca = cell.arms[arm]
    opts = dataclasses.replace(cspace_options(scn, scn.robots[arm]), **options)
    return ca.robot, scn.grid, cell.obstacles, ca.start_q, opts


def _fill(monkeypatch, case, compiled: bool, **kwargs):
    real = build._compiled_fill
    used = []

    def spy(*args):
        f = real(*args) if compiled else None
        used.append(f is not None)
        return f

    monkeypatch.setattr(build, "_compiled_fill", spy)
    robot, grid, obstacles, start_q, opts = case
    fill = build.fill_nodes(robot, grid, obstacles, start_q, options=opts, **kwargs)
    monkeypatch.undo()
    return fill, used


def _same_fill(a, b) -> None:
    assert a.evaluated == b.evaluated and a.removed == b.removed
    for name in ("status", "kept_flat", "kept_q", "kept_margins", "removed_flat", "removed_q"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x.view(np.uint8), y.view(np.uint8)), name


@pytest.mark.parametrize(("name", "arm", "options"), [
    ("example1", 0, {}), ("example2", 2, {}), ("cross_wait.toml", 1, {}),
    ("ur5_panda.toml", 1, {}),  # the Panda: seven joints
    ("ur5_panda.toml", 0, {"ik": "dls"}),  # the UR5 by DLS (its closed form set aside)
    ("example1", 1, {"orientation": "free"}),  # position only
])
def test_the_compiled_flood_fill_builds_the_same_nodes(monkeypatch: pytest.MonkeyPatch,
                                                       name: str, arm: int,
                                                       options: dict) -> None:
    """The flood fill's layers in one compiled loop (``fill_kernels.fill_layers``) give the
    nodes, configurations (bit for bit), statuses and counts of the layer by layer loop
    with ``Chain.ik``, on one thread and in a build's own thread beside others (on Example
    1 with nodes the IK does not reach). Control: the compiled loop ran, and where the
    IK's batches would be shared among threads it stands aside."""
    pytest.importorskip("numba")
    from robots.parallel import for_each

    case = _fill_case(name, arm, **options)
    monkeypatch.setenv("SSVPLAN_THREADS", "1")
    want, used = _fill(monkeypatch, case, False)
    assert used == [False]
    monkeypatch.setenv("SSVPLAN_THREADS", "1")
    got, used = _fill(monkeypatch, case, True)
    assert used == [True]
    _same_fill(got, want)
    assert len(want.kept_flat) > 100
    if name == "example1":  # (nodes the IK does not reach, too)
        assert want.removed["unreachable"] + want.removed["joint_limits"] > 0
    # two builds side by side, an arm per thread: each build's IK stays in its thread
    monkeypatch.setenv("SSVPLAN_THREADS", "2")
    real = build._compiled_fill
    used = []
    monkeypatch.setattr(build, "_compiled_fill",
                        lambda *args: used.append(real(*args) is not None) or real(*args))
    robot, grid, obstacles, start_q, opts = case
    side: list = [None, None]
    for_each(2, lambda i: side.__setitem__(i, build.fill_nodes(robot, grid, obstacles, start_q,
                                                               options=opts)))
    monkeypatch.setattr(build, "_compiled_fill", real)
    assert used == [True, True]
    for fill in side:
        _same_fill(fill, want)
    shared, used = _fill(monkeypatch, case, True)  # (the calling thread: threads to share)
    assert used == [False]
    _same_fill(shared, want)


def test_the_compiled_flood_fill_hands_a_rotation_near_pi_to_numpy(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A layer whose seeds are a half turn from the fixed orientation (a rotation error
    near pi, which the compiled IK leaves to NumPy) is solved as ``Chain.ik`` solves it,
    and the loop goes on compiled: the same nodes as the layer by layer loop. Control: the
    NumPy IK ran for it. Progress comes every ``FILL_BATCH`` nodes, ending at the count."""
    pytest.importorskip("numba")
    from robots.chain import Chain

    robot, grid, obstacles, start_q, opts = case = _fill_case("example1", 0)
    turn = np.diag([-1.0, -1.0, 1.0])  # a half turn about z, in the end effector's frame
    rot = robot.ee_pose(start_q)[:3, :3] @ turn
    monkeypatch.setenv("SSVPLAN_THREADS", "1")
    want, _ = _fill(monkeypatch, case, False, rotation=rot)
    numpy_rows = []
    real = Chain._ik_numpy
    monkeypatch.setenv("SSVPLAN_THREADS", "1")
    monkeypatch.setattr(build, "FILL_BATCH", 16)
    calls: list[tuple[int, int]] = []
    real_fill = build._compiled_fill

    def spy_numpy(self, joint, placement, tp, *args):
        numpy_rows.append(len(tp))
        return real(self, joint, placement, tp, *args)

    from planner.cspace import fill_kernels

    loops: list[bool] = []
    real_layers = fill_kernels.fill_layers

    def spy_layers(*args):
        out = real_layers(*args)
        loops.append(bool(out[3]))
        return out

    monkeypatch.setattr(Chain, "_ik_numpy", spy_numpy)
    monkeypatch.setattr(build, "_compiled_fill", real_fill)
    monkeypatch.setattr(fill_kernels, "fill_layers", spy_layers)
    got = build.fill_nodes(robot, grid, obstacles, start_q, options=opts, rotation=rot,
                           progress=lambda done, total: calls.append((done, total)))
    _same_fill(got, want)
    assert numpy_rows and len(want.kept_flat) > 0
    assert loops[0] and not all(loops)  # near pi first (that layer to NumPy), then compiled
    assert len(calls) > 3 and calls[-1][0] == want.evaluated
    assert all(a[0] < b[0] for a, b in zip(calls, calls[1:], strict=False))
