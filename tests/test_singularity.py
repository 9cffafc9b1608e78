"""The scale-free singularity test of the Cspace (issue 11).

Oracles: |det J| from Pinocchio (``Robot.jacobian_det``, not the batched
kinematics the construction uses), an arm scaled by 2 (every length doubled:
the three linear rows of J double, so |det J| grows by exactly 8), and the
scenario validator's own contract (field named, valid range given).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from planner.cspace import (
    REMOVAL_REASONS,
    SINGULARITY_SAMPLES,
    CspaceOptions,
    build_cspace,
    singularity_reference,
)
from planner.errors import PlannerError, ScenarioError
from planner.world import Obstacles
from planner.world.grid import Grid
from planner.world.scenario import load_scenario
from robots import load_robot, pose_from_xyz_rpy

URDF = Path(__file__).resolve().parents[1] / "urdf" / "six_axis_arm_tool.urdf"
EPS = np.finfo(float).eps
SINGULAR = 1 + REMOVAL_REASONS.index("singular")


@pytest.fixture(scope="module")
def arm():
    return load_robot("six_axis_arm_tool")


def scaled_urdf(tmp_path: Path, factor: float) -> Path:
    """The arm with every origin (joints, tool, geometry) scaled by ``factor``."""
    text = URDF.read_text()

    def scale(m: re.Match) -> str:
        return 'xyz="' + " ".join(repr(float(v) * factor) for v in m.group(1).split()) + '"'

    out = tmp_path / "scaled_arm.urdf"
    out.write_text(re.sub(r'xyz="([^"]*)"', scale, text))
    return out


def test_reference_is_the_median_of_pinocchio_determinants(arm) -> None:
    ref = singularity_reference(arm)
    rng = np.random.default_rng(20090101)  # the documented seed and sample
    qs = rng.uniform(arm.lower, arm.upper, size=(SINGULARITY_SAMPLES, arm.nq))
    dets = np.abs([arm.jacobian_det(q) for q in qs])
    # batched numpy FK vs Pinocchio: a few hundred roundings on values ~0.1 m^3
    assert ref == pytest.approx(float(np.median(dets)), rel=1e3 * EPS)
    assert 0.1 < ref < 0.2  # the documented 0.135 m^3 of the Table I arm


def test_reference_does_not_depend_on_the_base(arm) -> None:
    base = pose_from_xyz_rpy((1.0, -2.0, 0.5), (0.3, 0.2, 1.0))
    moved = load_robot("six_axis_arm_tool", base=base)
    # same arm description: the memo is shared, so check the measure itself is base-free
    q = np.radians([10.0, 40.0, -30.0, 20.0, 50.0, 10.0])
    assert abs(moved.jacobian_det(q)) == pytest.approx(abs(arm.jacobian_det(q)), rel=64 * EPS)


def test_ratio_is_scale_free(arm, tmp_path: Path) -> None:
    big = load_robot(str(scaled_urdf(tmp_path, 2.0)), ee_frame=arm.ee_frame)
    ratio = singularity_reference(big) / singularity_reference(arm)
    assert ratio == pytest.approx(8.0, rel=1e3 * EPS)
    q = np.radians([5.0, 60.0, -40.0, 30.0, 2.0, 0.0])  # close to the wrist singularity
    rel_small = abs(arm.jacobian_det(q)) / singularity_reference(arm)
    rel_big = abs(big.jacobian_det(q)) / singularity_reference(big)
    assert rel_big == pytest.approx(rel_small, rel=1e3 * EPS)
    # while the absolute |det J| differs by 8x: an absolute cut-off is not scale-free
    assert abs(big.jacobian_det(q)) == pytest.approx(8 * abs(arm.jacobian_det(q)), rel=1e3 * EPS)


@pytest.fixture(scope="module")
def near_singular_cell():
    """Example 1's R1 task box (60 mm grid): its Cspace reaches into singular bands."""
    arm = load_robot("six_axis_arm_tool", base=pose_from_xyz_rpy([0, 0, 0], [np.pi, 0, 0]))
    grid = Grid((-0.5, -0.1, 0.55), (0.45, 0.45, 1.35), 0.06)
    seed = np.radians([180.4, 85.5, -70.1, -127.5, -84.9, -91.5])
    res = arm.ik(np.array([-0.403946, 0.0760782, 1.27503]), seed=seed, restarts=0)
    assert res.success
    return arm, grid, res.q


@pytest.mark.parametrize("ratio", [0.05, 0.3])
def test_removed_nodes_are_exactly_those_at_or_below_the_cutoff(near_singular_cell,
                                                                ratio) -> None:
    arm, grid, q0 = near_singular_cell
    cs = build_cspace(arm, grid, Obstacles([]), q0,
                      options=CspaceOptions(singularity_ratio=ratio, max_joint_step=np.pi))
    cutoff = ratio * singularity_reference(arm)
    st = np.asarray(cs.status)[cs.removed_flat]
    sing = cs.removed_q[st == SINGULAR]
    kept = [abs(arm.jacobian_det(q)) for q in cs.q]
    removed = [abs(arm.jacobian_det(q)) for q in sing]
    # Pinocchio's |det J| against the batched one: a relative 1e3 eps band around the cutoff
    band = 1e3 * EPS * cutoff
    assert min(kept) > cutoff - band
    assert all(d <= cutoff + band for d in removed)
    assert len(removed) > 0  # the box reaches singular bands: the test can fail


def test_ratio_zero_is_the_papers_reading(near_singular_cell) -> None:
    arm, grid, q0 = near_singular_cell
    cs = build_cspace(arm, grid, Obstacles([]), q0,
                      options=CspaceOptions(singularity_ratio=0.0, max_joint_step=np.pi))
    # det J = 0 exactly never happens at grid nodes: nothing is removed as singular
    assert cs.removed["singular"] == 0


def test_absolute_threshold_still_applies(near_singular_cell) -> None:
    arm, grid, q0 = near_singular_cell
    opts = CspaceOptions(singularity_ratio=0.0, singularity_threshold=0.04,
                         max_joint_step=np.pi)
    cs = build_cspace(arm, grid, Obstacles([]), q0, options=opts)
    assert cs.removed["singular"] > 0
    assert all(abs(arm.jacobian_det(q)) > 0.04 * (1 - 1e3 * EPS) for q in cs.q)


@pytest.mark.parametrize("bad", [1.0, 2.5, -0.1, float("nan")])
def test_bad_ratio_is_rejected(bad) -> None:
    with pytest.raises(PlannerError, match="singularity_ratio"):
        CspaceOptions(singularity_ratio=bad)


@pytest.mark.parametrize("bad", ["1.5", "-0.2", '"a lot"'])
def test_scenario_names_the_field(tmp_path: Path, bad: str) -> None:
    src = (Path(__file__).parent / "scenarios" / "small.toml").read_text()
    assert "[planner]" in src
    text = src.replace("[planner]", f"[planner]\nsingularity_ratio = {bad}", 1)
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError, match=r"planner\.singularity_ratio") as info:
        load_scenario(f)
    assert str(f) in str(info.value)


def test_examples_document_what_the_default_removes() -> None:
    for name in ("example1", "example2"):
        scn = load_scenario(name)
        assert scn.planner.singularity_ratio == 0.05  # written out, the default
        assert scn.planner.singularity_threshold == 0.0
