"""The disk cache of arm models: fitted capsules and self-collision matrices.

A fresh process spends about a second per fitted arm description fitting its
capsules and judging its link pairs; ``CspaceCache.arm_model`` keeps both. The
oracle is the process that made them: a later process (simulated here by
emptying the in-process caches) must take the same capsules and pairs, bit for
bit, without fitting or judging anything, and must refuse an entry that does not
fit the arm (the controls: a tampered entry is never used).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import planner
import planner.world.self_pairs as self_pairs
import robots.capsule_fit as capsule_fit
import robots.robot as robot_mod
from planner.cspace.cache import CspaceCache, arm_key
from planner.world import self_collision_matrix, self_collision_pairs
from planner.world.self_pairs import adopt_matrix, matrix_from_json, matrix_json
from robots import load_robot, pose_from_xyz_rpy


def _fresh(monkeypatch: pytest.MonkeyPatch) -> None:
    """Forget every arm description, fit and matrix, as a new process would."""
    monkeypatch.setattr(robot_mod, "_CACHE", {})
    for name in ("_MATRICES", "_SELF_PAIRS", "_MESHES", "_MASKS"):
        monkeypatch.setattr(self_pairs, name, {})


def _nothing_made(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("made again")

    monkeypatch.setattr(capsule_fit, "fit_capsules", refuse)
    monkeypatch.setattr(self_pairs, "_mesh_matrix", refuse)


def _same_capsules(a, b) -> None:
    assert len(a) == len(b) > 0
    for x, y in zip(a, b, strict=True):
        assert (x.name, x.link, x.joint, x.source) == (y.name, y.link, y.joint, y.source)
        assert x.radius == y.radius
        assert np.array_equal(x.a, y.a) and np.array_equal(x.b, y.b)
        assert (x.hull is None) == (y.hull is None)
        if x.hull is not None:
            assert np.array_equal(x.hull, y.hull)


def _same_matrix(a, b) -> None:
    assert (a.links, a.disabled, a.enabled, a.rule, a.samples) == (
        b.links, b.disabled, b.enabled, b.rule, b.samples)


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_a_later_process_takes_the_same_capsules_and_pairs(
        monkeypatch: pytest.MonkeyPatch, tmp_path, arm: str) -> None:
    _fresh(monkeypatch)
    cache = CspaceCache(tmp_path)
    robot = load_robot(arm)
    assert robot.fits_capsules and not robot.capsules_fitted
    assert cache.arm_model(robot) is False and cache.arm_misses == 1
    caps, matrix = robot.capsules, self_collision_matrix(robot)
    pairs = self_collision_pairs(robot)
    assert len(list(tmp_path.glob("cspace-arm-*.npz"))) == 1
    assert cache.arm_model(robot) is None  # made in this process already: nothing to do

    _fresh(monkeypatch)
    _nothing_made(monkeypatch)
    again = load_robot(arm, base=pose_from_xyz_rpy([0.3, -0.2, 0.1], [0.0, 0.0, 1.0]))
    later = CspaceCache(tmp_path)
    assert later.arm_model(again) is True and (later.arm_hits, later.arm_misses) == (1, 0)
    _same_capsules(again.capsules, caps)
    _same_matrix(self_collision_matrix(again), matrix)
    assert np.array_equal(self_collision_pairs(again), pairs)
    assert self_collision_matrix(again).srdf() == matrix.srdf()


def test_urdf_capsule_arms_keep_nothing(tmp_path) -> None:
    robot = load_robot("six_axis_arm_tool")
    assert not robot.fits_capsules
    assert CspaceCache(tmp_path).arm_model(robot) is None
    assert not list(tmp_path.iterdir())


def test_an_unreadable_entry_is_made_again(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    _fresh(monkeypatch)
    robot = load_robot("ur5")
    path = CspaceCache(tmp_path).arm_path(arm_key(robot))
    path.write_bytes(b"not an npz")
    assert CspaceCache(tmp_path).arm_model(robot) is False
    _fresh(monkeypatch)
    _nothing_made(monkeypatch)
    assert CspaceCache(tmp_path).arm_model(load_robot("ur5")) is True  # written anew


@pytest.mark.parametrize("tamper", ["joint", "link", "radius", "thin", "hull", "small_hull",
                                    "dropped", "matrix_links", "matrix_reason",
                                    "matrix_adjacent", "matrix_srdf", "samples"])
def test_control_an_entry_that_does_not_fit_the_arm_is_refused(
        monkeypatch: pytest.MonkeyPatch, tmp_path, tamper: str) -> None:
    """An entry whose capsules or matrix cannot be this arm's is never used: the arm is
    fitted and judged again (the same as from scratch) and the entry replaced."""
    _fresh(monkeypatch)
    robot = load_robot("ur5")
    cache = CspaceCache(tmp_path)
    cache.arm_model(robot)
    caps, matrix = robot.capsules, self_collision_matrix(robot)
    path = cache.arm_path(arm_key(robot))
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k].copy() for k in z.files}
    if tamper == "joint":
        arrays["joint"][1] += 1
    elif tamper == "link":
        arrays["link"] = np.array(["nowhere_link", *arrays["link"][1:]])
    elif tamper == "radius":
        arrays["radius"][0] = -0.01
    elif tamper == "thin":  # a plausible capsule that no longer encloses its link
        arrays["radius"][2] -= 1e-4
    elif tamper == "hull":
        arrays["hull"][0, 0] = np.nan
    elif tamper == "small_hull":
        lo, hi = arrays["hull_start"][3], arrays["hull_start"][4]
        part = arrays["hull"][lo:hi]
        arrays["hull"][lo:hi] = part.mean(axis=0) + 0.999 * (part - part.mean(axis=0))
    elif tamper == "dropped":
        keep = np.arange(len(arrays["name"])) != 4
        for k in ("name", "link", "joint", "a", "b", "radius", "has_hull"):
            arrays[k] = arrays[k][keep]
        lo, hi = arrays["hull_start"][4], arrays["hull_start"][5]
        arrays["hull"] = np.concatenate([arrays["hull"][:lo], arrays["hull"][hi:]])
        start = arrays["hull_start"]
        arrays["hull_start"] = np.concatenate([start[:4], start[5:] - (hi - lo)])
    else:
        m = matrix_from_json(str(arrays["matrix"]), robot)
        if tamper == "matrix_links":
            m = dataclasses.replace(m, links=m.links[:-1])
        elif tamper == "matrix_reason":
            m = dataclasses.replace(m, disabled={**m.disabled, (m.links[0], m.links[-1]): "Why"})
        elif tamper in ("matrix_adjacent", "matrix_srdf"):  # a pair the arm decides, checked
            why = "Adjacent" if tamper == "matrix_adjacent" else "SRDF"
            pair = next(p for p, w in m.disabled.items() if w == why)
            m = dataclasses.replace(m, disabled={p: w for p, w in m.disabled.items()
                                                 if p != pair})
        else:
            m = dataclasses.replace(m, samples=m.samples // 2)
        arrays["matrix"] = np.array(matrix_json(m))
    np.savez(path, **arrays)

    _fresh(monkeypatch)
    fits = []
    real_fit = capsule_fit.fit_capsules
    monkeypatch.setattr(capsule_fit, "fit_capsules",
                        lambda *a, **k: fits.append(1) or real_fit(*a, **k))
    again = load_robot("ur5")
    later = CspaceCache(tmp_path)
    assert later.arm_model(again) is False  # refused: made again, all of it
    assert fits == [1]
    _same_capsules(again.capsules, caps)
    _same_matrix(self_collision_matrix(again), matrix)
    _fresh(monkeypatch)
    _nothing_made(monkeypatch)
    assert CspaceCache(tmp_path).arm_model(load_robot("ur5")) is True  # the entry replaced


def test_adopting_keeps_nothing_it_cannot_use(monkeypatch: pytest.MonkeyPatch) -> None:
    _fresh(monkeypatch)
    robot = load_robot("ur5")
    caps = robot.capsules
    matrix = self_collision_matrix(robot)
    assert not robot.adopt_fitted_capsules(caps)  # fitted already in this process
    assert adopt_matrix(robot, matrix)  # judged already, the same: taken
    pair = next(p for p, why in matrix.disabled.items() if why == "Never")
    other = dataclasses.replace(matrix, disabled={
        p: why for p, why in matrix.disabled.items() if p != pair})
    assert not adopt_matrix(robot, other)  # judged already, another: refused
    _fresh(monkeypatch)
    fresh = load_robot("ur5")
    moved = (dataclasses.replace(caps[0], joint=caps[0].joint + 1), *caps[1:])
    urdf = tuple(dataclasses.replace(c, source="urdf") for c in caps)
    for bad in (moved, urdf, ()):
        assert not fresh.adopt_fitted_capsules(bad) and not fresh.capsules_fitted
    assert not load_robot("six_axis_arm_tool").adopt_fitted_capsules(caps)
    assert fresh.adopt_fitted_capsules(caps) and fresh.capsules_fitted
    _same_capsules(fresh.capsules, caps)


def test_the_key_follows_the_code_and_the_chain_not_the_base(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import planner.cspace.cache as cache_mod

    robot = load_robot("ur5")
    key = arm_key(robot)
    assert arm_key(load_robot("ur5", base=pose_from_xyz_rpy([1, 2, 3], [0, 0, 1]))) == key
    other = [f.name for f in robot.model.frames if f.name != robot.ee_frame
             and f.name.endswith("_link")][-1]
    assert arm_key(load_robot("ur5", ee_frame=other)) != key
    monkeypatch.setattr(cache_mod, "source_hash", lambda: "edited")
    assert arm_key(robot) != key


def test_an_unwritable_folder_only_costs_the_caching(monkeypatch: pytest.MonkeyPatch,
                                                     tmp_path, capsys) -> None:
    _fresh(monkeypatch)
    blocker = tmp_path / "file"
    blocker.write_text("a file where the folder should be")
    robot = load_robot("panda")
    assert CspaceCache(blocker).arm_model(robot) is False
    assert "arm cache not written" in capsys.readouterr().err
    assert robot.capsules_fitted and len(self_collision_pairs(robot))


def test_prepare_cell_takes_the_arm_models(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    """Through prepare_cell (the CLI's default cache): a later process takes both arms'
    models, fits nothing, and plans the same paths."""
    from pathlib import Path

    from planner.world.scenario import load_scenario

    scn = load_scenario(Path(__file__).parent / "scenarios" / "ur5_panda.toml")
    _fresh(monkeypatch)
    first = CspaceCache(tmp_path)
    res = planner.plan(scn, "lpa", cell=planner.prepare_cell(scn, cache=first))
    assert first.arm_misses == 2 and first.arm_hits == 0
    _fresh(monkeypatch)
    _nothing_made(monkeypatch)
    later = CspaceCache(tmp_path)
    again = planner.plan(scn, "lpa", cell=planner.prepare_cell(scn, cache=later))
    assert later.arm_hits == 2 and later.arm_misses == 0 and later.hits == 2
    for a, b in zip(res.arms, again.arms, strict=True):
        assert np.array_equal(a.path.q, b.path.q)
    assert (res.coordination, res.episodes) == (again.coordination, again.episodes)


def test_the_sweeps_locked_cache_keeps_arm_models(monkeypatch: pytest.MonkeyPatch,
                                                  tmp_path) -> None:
    """A sweep's workers share the folder under per-entry locks: the arm entry is one of
    them (a killed worker's temporary file of it is cleared), and a later worker takes it."""
    from planner.sweeps.locked_cache import LockedCspaceCache

    _fresh(monkeypatch)
    robot = load_robot("panda")
    cache = LockedCspaceCache(tmp_path)
    stale = tmp_path / f".{cache.arm_path(arm_key(robot)).name}.x.tmp.npz"
    stale.write_bytes(b"half written")
    assert cache.arm_model(robot) is False and not stale.exists()
    _fresh(monkeypatch)
    _nothing_made(monkeypatch)
    assert LockedCspaceCache(tmp_path).arm_model(load_robot("panda")) is True


def test_control_capsules_are_not_kept_without_their_matrix(
        monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    """All or nothing: when the matrix cannot be kept after the capsules were (here
    forced), the capsules are dropped again and fitted anew with the matrix."""
    import planner.cspace.cache as cache_mod

    _fresh(monkeypatch)
    CspaceCache(tmp_path).arm_model(load_robot("panda"))
    _fresh(monkeypatch)
    fits = []
    real_fit = capsule_fit.fit_capsules
    monkeypatch.setattr(capsule_fit, "fit_capsules",
                        lambda *a, **k: fits.append(1) or real_fit(*a, **k))
    monkeypatch.setattr(cache_mod, "adopt_matrix", lambda robot, matrix: False)
    robot = load_robot("panda")
    assert CspaceCache(tmp_path).arm_model(robot) is False
    assert fits == [1] and robot.capsules_fitted
