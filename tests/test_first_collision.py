"""The lockstep collision check (``first_collision``) with its memo and per-pair rows.

The oracle is the check as it was written before: every pair on the rows of
*all* the paths (padded to the longest), everything computed afresh per pair.
The planner's version checks each pair on its two paths' rows only, keeps
what it learnt of each path and pair across calls, and must give the same
``Collision`` (step, pairs, links, moving) on every call of a replanning-like
sequence in which some paths change and others stay. Negative controls: a
pair checked on too few rows (the shorter path's) disagrees with the oracle,
and planted memo entries of other paths are not used.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

import planner.coordination.collisions as colmod
from planner.coordination import first_collision, plan, prepare_cell
from planner.results import ArmPath, lockstep_rows
from planner.world import bodies_distances, motion_bounds, pair_motions_free
from planner.world.scenario import load_scenario

SCENARIOS = Path(__file__).parent / "scenarios"


def _oracle(bodies, paths, clearance, max_depth=10):
    """first_collision as written before: all paths' rows, nothing kept."""
    qs = lockstep_rows([p.q for p in paths])
    found = []
    for a, b in itertools.combinations(range(len(bodies)), 2):
        qa, qb = qs[a], qs[b]
        t_max = qa.shape[0]
        m = bodies_distances(bodies[a], qa, bodies[b], qb) - clearance
        bad = np.flatnonzero(m.min(axis=1) < 0)
        first = int(bad[0]) if bad.size else t_max
        if first > 1:
            t = np.arange(1, first)
            ra = motion_bounds(bodies[a].robot).axis_distances(qa[:first])
            rb = motion_bounds(bodies[b].robot).axis_distances(qb[:first])
            la = bodies[a].body_rates(qa[t - 1], qa[t], ra[:-1], ra[1:])
            lb = bodies[b].body_rates(qb[t - 1], qb[t], rb[:-1], rb[1:])
            rate = (la[:, :, None] + lb[:, None, :]).reshape(len(t), -1)
            free = pair_motions_free(bodies[a], qa[t - 1], qa[t], bodies[b], qb[t - 1], qb[t],
                                     m[t - 1], m[t], rate, clearance, max_depth)
            if (~free).any():
                first = min(first, int(t[np.flatnonzero(~free)[0]]))
        if first < t_max:
            found.append((a, b, first))
    if not found:
        return None
    best = min(f for _, _, f in found)
    pairs, links, at_step = [], [], False
    for a, b, f in found:
        if f != best:
            continue
        pairs.append((a, b))
        d = bodies_distances(bodies[a], qs[a][best][None], bodies[b], qs[b][best][None])[0]
        at_step |= bool(d.min() < clearance)
        k = int(np.argmin(d))
        links.append((a, k // len(bodies[b]), b, k % len(bodies[b])))
    return colmod.Collision(best, tuple(pairs), tuple(links), moving=not at_step)


def _wait(path: ArmPath, ticks: int) -> ArmPath:
    """The same path after waiting ``ticks`` at its start."""
    q = np.concatenate([np.repeat(path.q[:1], ticks, axis=0), path.q])
    return ArmPath(q, (path.nodes[0],) * ticks + path.nodes, path.length)


def _stop(path: ArmPath, share: float) -> ArmPath:
    """The path's first ``share`` of rows: the arm stops on the way, where others pass."""
    n = max(1, round(share * len(path.q)))
    return ArmPath(path.q[:n], path.nodes[:n], path.length)


@pytest.fixture(scope="module", params=["table4", "cross_wait"])
def variants(request):
    """A cell's bodies, clearance, and per arm a few paths (phase 1, coordinated, waits)."""
    scn = load_scenario(SCENARIOS / f"{request.param}.toml")
    cell = prepare_cell(scn)
    res = plan(scn, "lpa", cell=cell, coordination="paper")
    per_arm = []
    for arm in res.arms:
        base = [arm.uncoordinated, arm.path]
        per_arm.append(base + [_wait(p, k) for p in base for k in (1, 3, 7)]
                       + [_stop(arm.uncoordinated, f) for f in (0.3, 0.5, 0.7)])
    return cell.bodies, scn.planner.clearance, per_arm


def _sequence(per_arm, n_calls: int, seed: int):
    """Path sets where, call to call, one or two arms change path and the others stay."""
    rng = np.random.default_rng(seed)
    current = [opts[0] for opts in per_arm]
    for _ in range(n_calls):
        yield list(current)
        for arm in rng.choice(len(per_arm), size=rng.integers(1, 3), replace=False):
            current[arm] = per_arm[arm][rng.integers(len(per_arm[arm]))]


def test_memo_and_pair_rows_give_the_oracles_collisions(variants) -> None:
    bodies, clearance, per_arm = variants
    memo: dict = {}
    results = []
    for paths in _sequence(per_arm, 24, seed=3):
        want = _oracle(bodies, paths, clearance)
        assert first_collision(bodies, paths, clearance, memo=memo) == want
        assert first_collision(bodies, paths, clearance) == want  # (no memo)
        results.append(want)
    assert any(r is None for r in results) or len({r for r in results}) > 1  # not all alike
    assert any(r is not None for r in results)


def test_control_a_pair_on_the_shorter_paths_rows_disagrees(
        variants, monkeypatch: pytest.MonkeyPatch) -> None:
    """Checking a pair only while both arms move (the shorter path's rows) misses what
    happens after one arm has arrived: the same comparison catches it."""
    bodies, clearance, per_arm = variants
    real_pair = colmod._first_pair_collision

    def shorter(sa, sb, clearance, max_depth):
        n = min(len(sa.q), len(sb.q))
        return real_pair(colmod._Path(sa.body, sa.q[:n]), colmod._Path(sb.body, sb.q[:n]),
                         clearance, max_depth)

    monkeypatch.setattr(colmod, "_first_pair_collision", shorter)
    differ = sum(first_collision(bodies, paths, clearance) != _oracle(bodies, paths, clearance)
                 for paths in _sequence(per_arm, 24, seed=3))
    assert differ > 0


def test_planted_entries_of_other_paths_are_not_used(variants) -> None:
    """A memo entry under a path's id but holding another path object is recomputed."""
    bodies, clearance, per_arm = variants
    paths = [opts[0] for opts in per_arm]
    want = _oracle(bodies, paths, clearance)
    others = next(o for o in itertools.product(*per_arm)  # paths with another answer
                  if _oracle(bodies, list(o), clearance) != want)
    memo: dict = {}
    first_collision(bodies, others, clearance, memo=memo)
    planted = {"setting": memo["setting"], "paths": {}, "pairs": {}}
    for p, o in zip(paths, others, strict=True):
        planted["paths"][id(p)] = memo["paths"][id(o)]
    for (ia, ib), entry in memo["pairs"].items():
        a = next(i for i, o in enumerate(others) if id(o) == ia)
        b = next(i for i, o in enumerate(others) if id(o) == ib)
        planted["pairs"][(id(paths[a]), id(paths[b]))] = entry
    assert first_collision(bodies, paths, clearance, memo=planted) == want


def test_a_memo_is_not_used_for_another_clearance_or_depth(variants) -> None:
    bodies, clearance, per_arm = variants
    memo: dict = {}
    paths = [opts[0] for opts in per_arm]
    first_collision(bodies, paths, clearance, memo=memo)
    for c, depth in ((clearance + 0.05, 10), (clearance, 2), (0.0, 10)):
        assert (first_collision(bodies, paths, c, max_depth=depth, memo=memo)
                == _oracle(bodies, paths, c, depth))
    answers = {_oracle(bodies, paths, c) for c in (clearance, clearance + 0.05, 0.0)}
    assert len(answers) > 1  # (the settings do decide differently here)
