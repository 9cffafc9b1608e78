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
