"""The Cspace cache key follows the code and the libraries that build Cspaces.

Oracles: a copy of the ``planner`` and ``robots`` source trees edited on disk,
library versions changed in place, a fresh interpreter computing the same
key, and the hit/miss counters of a real :class:`CspaceCache`.
"""

import importlib
import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import R1_SEED_Q  # noqa: E402 (Example 1, R1)
from conftest import R1_START as START

import planner
import robots
from planner.cspace import CspaceOptions, cache
from planner.cspace.cache import CACHE_FORMAT, CspaceCache, cspace_key
from planner.ssv import Sphere
from planner.world import Obstacles
from planner.world.grid import Grid


@pytest.fixture(scope="module")
def grid():
    # 3 x 3 x 3 points around the start: builds in a few tens of ms
    return Grid(tuple(START - 0.06), tuple(START + 0.06), 0.06)


@pytest.fixture(scope="module")
def obstacles():
    return Obstacles([Sphere([-0.2, 0.3, 1.0], 0.025)])


@pytest.fixture
def key_of(r1_arm, grid, obstacles, r1_start_q):
    opts = CspaceOptions()
    rotation = r1_arm.ee_pose(r1_start_q)[:3, :3]
    return lambda: cspace_key(r1_arm, grid, obstacles, r1_start_q, opts, rotation)


@pytest.fixture
def fresh_memo():
    """Forget the memoised source hash before and after the test."""
    cache.source_hash.cache_clear()
    yield
    cache.source_hash.cache_clear()


@pytest.fixture
def tree_copy(tmp_path):
    """A copy of the ``planner`` and ``robots`` source trees; returns its roots."""
    roots = []
    for root in cache.package_roots():
        dst = tmp_path / "src" / root.name
        shutil.copytree(root, dst, ignore=shutil.ignore_patterns("__pycache__"))
        roots.append(dst)
    return roots


def test_sources_come_from_the_imported_packages():
    roots = cache.package_roots()
    assert roots == [Path(planner.__file__).resolve().parent,
                     Path(robots.__file__).resolve().parent]
    rels = [rel for rel, _ in cache.source_files()]
    assert rels == sorted(rels) and len(set(rels)) == len(rels)
    for needed in ["planner/cspace/cache.py", "planner/world/bodies.py",
                   "planner/cspace/build.py", "planner/world/grid.py",
                   "planner/world/motion.py", "planner/ssv/__init__.py",
                   "planner/scenarios/__init__.py", "robots/capsules.py", "robots/chain.py",
                   "robots/robot.py"]:
        assert needed in rels
    assert all(rel.endswith(".py") and "__pycache__" not in rel for rel in rels)


def test_source_digest_does_not_depend_on_where_the_tree_is(tree_copy):
    before = cache.source_digest(cache.source_files())
    copied = cache.source_digest(cache.source_files(tree_copy))
    after = cache.source_digest(cache.source_files())
    assert copied in {before, after}  # another engineer may edit a file meanwhile


def test_changed_source_file_changes_the_digest(tree_copy):
    digest = lambda: cache.source_digest(cache.source_files(tree_copy))  # noqa: E731
    base = digest()
    target = tree_copy[0] / "cspace" / "build.py"
    original = target.read_bytes()
    target.write_bytes(original + b"\n# a comment\n")
    edited = digest()
    assert edited != base
    target.write_bytes(original)
    assert digest() == base
    # a new module in a sub-package counts (the tree may be reorganised)
    sub = tree_copy[0] / "newstage"
    sub.mkdir()
    (sub / "__init__.py").write_text("")
    assert digest() not in {base, edited}
    shutil.rmtree(sub)
    assert digest() == base
    # bytecode and non-Python files do not
    (tree_copy[1] / "__pycache__").mkdir(exist_ok=True)
    (tree_copy[1] / "__pycache__" / "robot.cpython-311.pyc").write_bytes(b"\0junk")
    (tree_copy[1] / "notes.txt").write_text("x")
    assert digest() == base
    # renaming a file changes it even with the same bytes
    (tree_copy[1] / "chain.py").rename(tree_copy[1] / "chain2.py")
    assert digest() != base


def test_changed_source_file_changes_the_key(tree_copy, key_of, monkeypatch, fresh_memo):
    monkeypatch.setattr(cache, "package_roots", lambda packages=None: list(tree_copy))
    base = key_of()
    target = tree_copy[1] / "robot.py"
    original = target.read_bytes()
    target.write_bytes(original + b"\n# a comment\n")
    assert key_of() == base  # memoised: read once per process
    cache.source_hash.cache_clear()  # a new process
    edited = key_of()
    assert edited != base
    target.write_bytes(original)
    cache.source_hash.cache_clear()
    assert key_of() == base


def test_source_hash_is_computed_once_per_process(monkeypatch, fresh_memo):
    first = cache.source_hash()

    def boom(*args, **kwargs):
        raise AssertionError("source files listed again")

    monkeypatch.setattr(cache, "source_files", boom)
    assert cache.source_hash() == first


@pytest.mark.parametrize("module", ["numpy", "pinocchio", "coal"])
def test_changed_library_version_changes_the_key(module, key_of, monkeypatch):
    base = key_of()
    mod = importlib.import_module(module)
    monkeypatch.setattr(mod, "__version__", mod.__version__ + ".post99")
    assert cache.library_versions()[module] == mod.__version__
    changed = key_of()
    assert changed != base
    monkeypatch.undo()
    assert key_of() == base


def test_the_kernels_and_numba_are_in_the_key(key_of, monkeypatch):
    """An entry built with the NumPy kernels is not read with the compiled ones (their IK
    agrees to 1e-8 rad, not bit for bit), nor across numba versions."""
    pytest.importorskip("numba")
    base = key_of()
    monkeypatch.setenv("SSVPLAN_KERNELS", "numpy")
    assert cache.library_versions()["kernels"] == "numpy"
    assert key_of() != base
    monkeypatch.delenv("SSVPLAN_KERNELS")
    assert key_of() == base
    import numba

    monkeypatch.setattr(numba, "__version__", numba.__version__ + ".post99")
    assert key_of() != base


def test_changed_python_version_changes_the_key(key_of, monkeypatch):
    base = key_of()
    versions = dict(cache.library_versions(), python="3.99")
    monkeypatch.setattr(cache, "library_versions", lambda: versions)
    assert key_of() != base


def test_library_versions_are_the_installed_ones():
    v = cache.library_versions()
    assert set(v) == {"python", "numpy", "pinocchio", "coal", "numba", "kernels"}
    assert v["kernels"] in ("numba", "numpy")
    assert v["python"] == f"{sys.version_info.major}.{sys.version_info.minor}"
    assert v["numpy"] == importlib.metadata.version("numpy") == np.__version__
    assert v["pinocchio"] == importlib.metadata.version("pin")
    assert v["coal"] == importlib.metadata.version("coal")


def test_key_keeps_the_format_and_is_stable(key_of, r1_arm, grid, obstacles, r1_start_q):
    assert CACHE_FORMAT == "cspace/3"
    a, b = key_of(), key_of()
    assert a == b and len(a) == 64 and int(a, 16) >= 0
    # the existing inputs still count
    moved = Obstacles([Sphere([-0.2, 0.3, 1.0], 0.03)])
    opts = CspaceOptions()
    rotation = r1_arm.ee_pose(r1_start_q)[:3, :3]
    assert cspace_key(r1_arm, grid, moved, r1_start_q, opts, rotation) != a


def test_key_is_deterministic_across_processes(key_of, tmp_path):
    script = """
import json, math
import numpy as np
from planner.cspace import cache
from planner.world import Obstacles
from planner.cspace import CspaceOptions
from planner.world.grid import Grid
from planner.ssv import Sphere
from robots import load_robot, pose_from_xyz_rpy
r1_arm = load_robot("six_axis_arm_tool", base=pose_from_xyz_rpy([0, 0, 0], [math.pi, 0, 0]))
start = np.array(%r)
q = r1_arm.ik(start, seed=np.array(%r), restarts=0).q
grid = Grid(tuple(start - 0.06), tuple(start + 0.06), 0.06)
obs = Obstacles([Sphere([-0.2, 0.3, 1.0], 0.025)])
key = cache.cspace_key(r1_arm, grid, obs, q, CspaceOptions(), r1_arm.ee_pose(q)[:3, :3])
print(json.dumps({"key": key, "source": cache.source_hash()}))
""" % (START.tolist(), R1_SEED_Q.tolist())
    # the child imports the very packages this process runs
    same_code = os.pathsep.join(dict.fromkeys(str(r.parent) for r in cache.package_roots()))
    before = cache.source_digest(cache.source_files())
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True, cwd=tmp_path,
                         env={**os.environ, "PYTHONHASHSEED": "12345", "PYTHONPATH": same_code})
    after = cache.source_digest(cache.source_files())
    other = json.loads(out.stdout)
    if before == after == cache.source_hash():  # no file edited meanwhile
        assert other == {"key": key_of(), "source": before}
    else:
        assert other["source"] in {before, after}


def test_cache_misses_after_a_source_change(tmp_path, r1_arm, grid, obstacles, r1_start_q,
                                            monkeypatch):
    store = CspaceCache(tmp_path)
    opts = CspaceOptions()
    a = store.get_or_build(r1_arm, grid, obstacles, r1_start_q, opts, None)
    b = store.get_or_build(r1_arm, grid, obstacles, r1_start_q, opts, None)
    assert (store.misses, store.hits) == (1, 1)
    assert a.edges == b.edges and len(a) > 0
    real = cache.source_hash()
    monkeypatch.setattr(cache, "source_hash", lambda: "f" * 64)  # edited code
    c = store.get_or_build(r1_arm, grid, obstacles, r1_start_q, opts, None)
    assert (store.misses, store.hits) == (2, 1)
    assert c.edges == a.edges
    assert len(list(tmp_path.glob("cspace-*.npz"))) == 2
    monkeypatch.setattr(cache, "source_hash", lambda: real)  # the code restored
    store.get_or_build(r1_arm, grid, obstacles, r1_start_q, opts, None)
    assert (store.misses, store.hits) == (2, 2)
    versions = dict(cache.library_versions(), coal="0.0.1")
    monkeypatch.setattr(cache, "library_versions", lambda: versions)  # another coal
    store.get_or_build(r1_arm, grid, obstacles, r1_start_q, opts, None)
    assert (store.misses, store.hits) == (3, 2)
    assert not list(tmp_path.glob(".*"))  # no temp files left
