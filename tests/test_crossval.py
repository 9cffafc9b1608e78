"""Tests of the exact oracle (planner.ssv.oracle), the random cases (planner.ssv.cases) and
``ssvplan crossval`` (planner.ssv.crossval): the report and the command line."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import mpmath
import numpy as np
import pytest

from planner import ssv
from planner.errors import GeometryError
from planner.ssv import Capsule, Rectangle, Sphere, crossval
from planner.ssv.cases import generate_pairs
from planner.ssv.crossval import CrossvalReport, main, run_crossval
from planner.ssv.oracle import exact_core_sqdist, exact_distance
from planner.ssv.pairs import PAIR_TYPES

I3 = np.eye(3)
# Rounding-level tolerances below are (roundings) * EPS * (magnitude), never a
# bare 1e-16: one ulp of 1.0 is EPS = 2.2e-16.
EPS = float(np.finfo(np.float64).eps)
ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------
# The oracle on closed-form cases
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("x", "y", "expected"),
    [
        (Sphere([0, 0, 0], 0), Sphere([3, 4, 0], 0), Fraction(25)),
        (Capsule([0, 0, 0], [2, 0, 0], 0), Sphere([1, 2, 0], 0), Fraction(4)),
        (Capsule([0, 0, 0], [2, 0, 0], 0), Sphere([-1, 0, 1], 0), Fraction(2)),
        (Capsule([1, 0, 0], [0, 1, 0], 0), Sphere([0, 0, 0], 0), Fraction(1, 2)),
        (Capsule([-1, 0, 0], [1, 0, 0], 0), Capsule([0, -1, 2], [0, 1, 2], 0), Fraction(4)),
        (Capsule([0, 0, 0], [1, 0, 0], 0), Capsule([3, 0, 0], [4, 0, 0], 0), Fraction(4)),
        (Capsule([0, 0, 0], [1, 0, 0], 0), Capsule([0.5, 1, 0], [2, 1, 0], 0), Fraction(1)),
        (Capsule([-1, 0, 0], [1, 0, 0], 0), Capsule([0, -1, 0], [0, 1, 0], 0), Fraction(0)),
        (Capsule([0, 0, 0], [1, 1, 1], 0), Capsule([1, 0, 0], [0, 1, 0], 0), Fraction(1, 6)),
        (Sphere([2, 1.5, 1], 0), Rectangle([0, 0, 0], I3, [1, 0.5], 0), Fraction(3)),
        (Sphere([0.2, 0.1, -3], 0), Rectangle([0, 0, 0], I3, [1, 0.5], 0), Fraction(9)),
        (Capsule([0, 0, -1], [0, 0, 1], 0), Rectangle([0, 0, 0], I3, [1, 0.5], 0), Fraction(0)),
        (Capsule([2, -5, 1], [2, 5, 1], 0), Rectangle([0, 0, 0], I3, [1, 0.5], 0), Fraction(2)),
        (
            Rectangle([0, 0, 0], I3, [1, 0.5], 0),
            Rectangle([0.2, 0.1, 0.5], I3, [0.2, 0.1], 0),
            Fraction(1, 4),
        ),
        (
            Rectangle([0, 0, 0], I3, [1, 0.5], 0),
            Rectangle([3, 2, 0], I3, [1, 0.5], 0),
            Fraction(2),
        ),
    ],
)
def test_oracle_closed_form(x, y, expected: Fraction) -> None:
    assert exact_core_sqdist(x, y) == expected
    assert exact_core_sqdist(y, x) == expected
    with mpmath.workdps(60):
        want = mpmath.sqrt(mpmath.mpf(expected.numerator) / expected.denominator)
        assert abs(exact_distance(x, y) - want) < mpmath.mpf(10) ** -45


def test_oracle_subtracts_radii_at_50_digits() -> None:
    x = Capsule([1, 0, 0], [0, 1, 0], 0.25)
    y = Sphere([0, 0, 0], 0.125)
    d = exact_distance(x, y)
    with mpmath.workdps(60):
        want = mpmath.sqrt(mpmath.mpf(1) / 2) - mpmath.mpf("0.375")
        assert abs(d - want) < mpmath.mpf(10) ** -45
    # math.sqrt(0.5) rounds once (half an ulp of 0.71: EPS/4), the subtraction
    # of 0.375 is exact (Sterbenz), float(d) rounds once (half an ulp of
    # 0.33: EPS/8): 3/8 EPS in all.
    assert float(d) == pytest.approx(math.sqrt(0.5) - 0.375, abs=EPS / 2)


def test_oracle_rotated_plates() -> None:
    """Rotated rectangles: the oracle uses the float axes exactly, ~1e-16 from closed form."""
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    plate = Rectangle([0, 0, 0], rot, [1.0, 1.0], 0.0)
    # The corner (sqrt(2), 0, 0) is 1 away from the point (sqrt(2) + 1, 0, 0).
    point = Sphere([math.sqrt(2) + 1.0, 0, 0], 0.0)
    # The float inputs are off the closed form: the corner 2 cos(pi/4) by
    # EPS/2, the point sqrt(2) + 1 by 3/2 EPS (two roundings, the second at
    # 2.4); float() adds EPS/2. 5/2 EPS in all.
    assert float(exact_distance(plate, point)) == pytest.approx(1.0, abs=3 * EPS)
    above = Rectangle([0, 0, 2.0], rot.T, [0.3, 0.3], 0.0)
    # Exact: both plates lie in planes z = 0 and z = 2 exactly (third axis
    # (0, 0, 1) with no rounding) and overlap in plan view.
    assert float(exact_distance(plate, above)) == 2.0


def test_oracle_agrees_with_hand_written_on_hard_cases() -> None:
    rng = np.random.default_rng(5)
    for pair_type in PAIR_TYPES:
        for case, x, y in generate_pairs(pair_type, 12, rng):
            assert ssv.distance(x, y) == pytest.approx(float(exact_distance(x, y)), abs=1e-12), case


# --------------------------------------------------------------------------
# run_crossval and the report
# --------------------------------------------------------------------------


def test_run_crossval_small() -> None:
    report = run_crossval(pairs=62, seed=3, audit=2)
    assert isinstance(report, CrossvalReport)
    assert report.ok
    assert [t.pair_type for t in report.types] == list(PAIR_TYPES)
    assert sum(t.count for t in report.types) == 62
    for t in report.types:
        assert t.separated + t.overlapping == t.count
        assert 0 <= t.sign_agreements <= t.overlapping
        assert t.ssv_wrong == 0
        assert t.max_diff >= t.p99_diff >= 0.0
        assert t.ssv_pairs_per_s > 0 and t.coal_pairs_per_s > 0
        assert t.audited <= 2 and t.audit_max_error <= 1e-9
        for d in t.disagreements:
            verdict = d.verdict.split(" (")[0]
            assert verdict in {"coal wrong", "ssv wrong", "both wrong", "both right"}
    data = report.to_json()
    assert data["ok"] is True and data["pairs"] == 62 and data["seed"] == 3
    assert len(data["types"]) == 6
    json.dumps(data)  # serialisable


def test_run_crossval_is_deterministic() -> None:
    a = run_crossval(pairs=30, seed=9, audit=0)
    b = run_crossval(pairs=30, seed=9, audit=0)
    key = [(t.separated, t.max_diff) for t in a.types]
    assert key == [(t.separated, t.max_diff) for t in b.types]


def test_run_crossval_validates_arguments() -> None:
    with pytest.raises(GeometryError, match="pairs must be >= 6"):
        run_crossval(pairs=5)
    with pytest.raises(GeometryError, match="audit must be >= 0"):
        run_crossval(pairs=6, audit=-1)
    with pytest.raises(GeometryError, match="unknown pair type"):
        generate_pairs("cube-cube", 1, np.random.default_rng(0))


def test_wrong_hand_written_distance_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    good = crossval._BATCH["sphere-sphere"]
    monkeypatch.setitem(crossval._BATCH, "sphere-sphere", lambda *a: good(*a) + 1e-6)
    report = run_crossval(pairs=24, seed=1, audit=0)
    ss = report.types[0]
    assert not report.ok and ss.ssv_wrong > 0
    assert any(d.verdict in ("ssv wrong", "both wrong") for d in ss.disagreements)
    assert main(["--pairs", "24", "--seed", "1", "--audit", "0"]) == 1


def test_wrong_coal_distance_is_reported_not_fatal(monkeypatch: pytest.MonkeyPatch) -> None:
    class OffByMicron(crossval.CoalPair):
        __slots__ = ()

        def distance(self) -> float:
            return super().distance() + 1e-6

    monkeypatch.setattr(crossval, "CoalPair", OffByMicron)
    report = run_crossval(pairs=24, seed=2, audit=0)
    assert report.ok
    assert sum(t.coal_wrong for t in report.types) > 0
    assert all(
        d.verdict.startswith("coal wrong")
        for t in report.types
        for d in t.disagreements
        if d.exact > 1e-6
    )


# --------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------


def test_main_text_and_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--pairs", "36", "--seed", "4", "--audit", "1"]) == 0
    out = capsys.readouterr().out
    for pair_type in PAIR_TYPES:
        assert pair_type in out
    assert "result: OK" in out and "pairs/s" in out
    assert main(["--pairs", "36", "--seed", "4", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["ok"] is True and [t["pair_type"] for t in data["types"]] == list(PAIR_TYPES)


def test_main_usage_errors(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--pairs", "3"])
    assert exc.value.code == 2
    assert "--pairs must be >= 6" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["--seed", "x"])
    assert exc.value.code == 2


def test_python_dash_m() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "planner.ssv.crossval", "--pairs", "12", "--audit", "0", "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["ok"] is True
