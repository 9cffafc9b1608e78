"""``ssvplan crossval``: hand-written SSV distances against coal and an exact oracle.

For every pair type (sphere-sphere, capsule-sphere, capsule-capsule,
capsule-rectangle, sphere-rectangle, rectangle-rectangle) random pairs are
drawn by :mod:`planner.ssv.cases`, about half of them hard cases. Each pair is
evaluated by the vectorised batch functions of :mod:`planner.ssv.batch` and
by coal (:mod:`planner.ssv.coal_backend`, one call per pair).

Where the two differ by more than :data:`TOLERANCE` (1e-9 m), or their signs
differ, the exact rational oracle of :mod:`planner.ssv.oracle` decides which
one is wrong. A random sample of agreeing pairs is audited against the oracle
as well.

The command (``ssvplan crossval`` or ``python -m planner.ssv.crossval``) exits
with status 1 when a hand-written distance of a separated pair is wrong by
more than 1e-9 m.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from planner.errors import GeometryError
from planner.ssv.batch import SSV_BATCH
from planner.ssv.cases import generate_pairs
from planner.ssv.coal_backend import DEFAULT_GJK_TOLERANCE, CoalPair, distance_request
from planner.ssv.oracle import exact_core_sqdist, exact_distance, exact_distance_rounded
from planner.ssv.pairs import PAIR_TYPES
from planner.ssv.sets import batch_arguments
from planner.ssv.shapes import Shape

__all__ = [
    "CrossvalReport",
    "Disagreement",
    "PAIR_TYPES",
    "PairTypeReport",
    "TOLERANCE",
    "exact_core_sqdist",
    "exact_distance",
    "generate_pairs",
    "main",
    "run_crossval",
]

#: Largest accepted error of a distance [m].
TOLERANCE = 1e-9

# --------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Disagreement:
    """A pair on which the hand-written and the coal distance disagree.

    Attributes:
        pair_type: Pair type name.
        index: Index of the pair within its type.
        case: Case label (e.g. ``"near_parallel"``).
        ssv: Hand-written distance [m].
        coal: coal distance [m].
        exact: Oracle distance [m] (rounded to float).
        ssv_error: ``|ssv - exact|`` [m].
        coal_error: ``|coal - exact|`` [m]; for pairs whose cores intersect
            coal reports a penetration depth, so there only its sign is judged.
        verdict: ``"coal wrong"``, ``"ssv wrong"``, ``"both wrong"`` or
            ``"both right"`` (both within the tolerance; e.g. a sign flip of a
            touching pair), with a note when coal was judged by sign only.
    """

    pair_type: str
    index: int
    case: str
    ssv: float
    coal: float
    exact: float
    ssv_error: float
    coal_error: float
    verdict: str


@dataclass(frozen=True)
class PairTypeReport:
    """Cross-validation statistics of one pair type.

    Attributes:
        pair_type: Pair type name.
        count: Number of pairs.
        separated: Pairs with a positive distance (oracle, else hand-written).
        max_diff: Largest ``|ssv - coal|`` over separated pairs [m].
        p99_diff: 99th percentile of ``|ssv - coal|`` over separated pairs [m].
        overlapping: Pairs with a distance ``<= 0``.
        sign_agreements: Overlapping pairs on which coal is ``<= 0`` too.
        disagreements: Pairs that differ by more than the tolerance (or in sign).
        ssv_wrong: Separated pairs where the hand-written value is off by more
            than the tolerance from the oracle.
        coal_wrong: Checked pairs where coal is off by more than the tolerance
            (by sign only when the cores intersect).
        audited: Agreeing pairs also checked against the oracle.
        audit_max_error: Largest ``|ssv - exact|`` over the audited pairs [m].
        ssv_pairs_per_s: Throughput of the batch functions on these pairs.
        coal_pairs_per_s: Throughput of coal, one call per pair.
    """

    pair_type: str
    count: int
    separated: int
    max_diff: float
    p99_diff: float
    overlapping: int
    sign_agreements: int
    disagreements: tuple[Disagreement, ...]
    ssv_wrong: int
    coal_wrong: int
    audited: int
    audit_max_error: float
    ssv_pairs_per_s: float
    coal_pairs_per_s: float


@dataclass(frozen=True)
class CrossvalReport:
    """Result of :func:`run_crossval`.

    Attributes:
        pairs: Requested number of pairs (split over the six types).
        seed: Random seed.
        tolerance: Accepted error [m].
        gjk_tolerance: coal's GJK tolerance used.
        types: Per pair type statistics, in :data:`PAIR_TYPES` order.
        elapsed: Wall time of the run [s].
    """

    pairs: int
    seed: int
    tolerance: float
    gjk_tolerance: float
    types: tuple[PairTypeReport, ...]
    elapsed: float

    @property
    def ok(self) -> bool:
        """True when no hand-written distance of a separated pair is wrong."""
        return all(t.ssv_wrong == 0 for t in self.types)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dictionary of the report (``ok`` included)."""
        data = asdict(self)
        data["ok"] = self.ok
        return data


# --------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------

# The batch function of each pair type (a copy: tests may patch an entry).
_BATCH = dict(SSV_BATCH)


def _timed(func: Callable[[], Any], min_time: float = 0.02) -> tuple[Any, float]:
    """Run ``func`` repeatedly for at least ``min_time`` [s]; best time per run."""
    result = func()
    best = math.inf
    spent = 0.0
    runs = 0
    while spent < min_time or runs < 3:
        t0 = time.perf_counter()
        func()
        dt = time.perf_counter() - t0
        best = min(best, dt)
        spent += dt
        runs += 1
    return result, best


def _verdict(ssv_bad: bool, coal_bad: bool) -> str:
    """Label of a disagreement."""
    if ssv_bad and coal_bad:
        return "both wrong"
    if ssv_bad:
        return "ssv wrong"
    if coal_bad:
        return "coal wrong"
    return "both right"




def _check_type(
    pair_type: str,
    cases: list[tuple[str, Shape, Shape]],
    rng: np.random.Generator,
    *,
    audit: int,
    gjk_tolerance: float,
    tolerance: float,
) -> PairTypeReport:
    """Evaluate and compare one pair type."""
    xs = [c[1] for c in cases]
    ys = [c[2] for c in cases]
    args = batch_arguments(xs) + batch_arguments(ys)
    batch = _BATCH[pair_type]
    ours, t_ours = _timed(lambda: batch(*args))
    req = distance_request(gjk_tolerance)
    queries = [CoalPair(x, y, request=req) for x, y in zip(xs, ys)]
    theirs, t_coal = _timed(lambda: np.array([q.distance() for q in queries]))
    n = len(cases)

    disagreements: list[Disagreement] = []
    exact: dict[int, float] = {}
    diff = np.abs(ours - theirs)
    suspicious = np.flatnonzero((diff > tolerance) & ((ours > 0) | (theirs > 0)))
    sign_mismatch = np.flatnonzero((ours > 0) != (theirs > 0))
    to_check = sorted(set(suspicious.tolist()) | set(sign_mismatch.tolist()))
    cores_meet: dict[int, bool] = {}
    for i in to_check:
        exact[i], cores_meet[i] = exact_distance_rounded(xs[i], ys[i])
    rest = [i for i in range(n) if i not in exact]
    audit_idx = rng.choice(rest, size=min(audit, len(rest)), replace=False) if rest else []
    audit_err = 0.0
    ssv_wrong = 0
    for i in audit_idx:
        ex, meet = exact_distance_rounded(xs[i], ys[i])
        err = abs(float(ours[i]) - ex)
        audit_err = max(audit_err, err)
        if err > tolerance and (ex > 0 or ours[i] > 0):
            exact[int(i)], cores_meet[int(i)] = ex, meet
            to_check.append(int(i))
    coal_wrong = 0
    for i in sorted(set(to_check)):
        ex = exact[i]
        o, c = float(ours[i]), float(theirs[i])
        ssv_bad = abs(o - ex) > tolerance and (ex > 0.0 or o > 0)
        if cores_meet[i]:
            # Intersecting cores: coal reports a penetration depth, ssv
            # -(r_x + r_y); only the sign is comparable.
            coal_bad = c > tolerance
        else:
            coal_bad = abs(c - ex) > tolerance
        ssv_wrong += ssv_bad
        coal_wrong += coal_bad
        verdict = _verdict(ssv_bad, coal_bad)
        if cores_meet[i] and not coal_bad:
            verdict += " (cores intersect: coal's penetration depth judged by sign)"
        disagreements.append(
            Disagreement(pair_type, i, cases[i][0], o, c, ex, abs(o - ex), abs(c - ex), verdict)
        )
    truth = np.array([exact.get(i, float(ours[i])) for i in range(n)])
    sep = truth > 0.0
    sep_diff = diff[sep]
    return PairTypeReport(
        pair_type=pair_type,
        count=n,
        separated=int(sep.sum()),
        max_diff=float(sep_diff.max()) if sep_diff.size else 0.0,
        p99_diff=float(np.percentile(sep_diff, 99)) if sep_diff.size else 0.0,
        overlapping=int((~sep).sum()),
        sign_agreements=int(((theirs <= 0) & ~sep).sum()),
        disagreements=tuple(disagreements),
        ssv_wrong=ssv_wrong,
        coal_wrong=coal_wrong,
        audited=len(audit_idx),
        audit_max_error=audit_err,
        ssv_pairs_per_s=n / t_ours if t_ours > 0 else math.inf,
        coal_pairs_per_s=n / t_coal if t_coal > 0 else math.inf,
    )


def run_crossval(
    pairs: int = 2000,
    seed: int = 0,
    *,
    audit: int = 20,
    gjk_tolerance: float = DEFAULT_GJK_TOLERANCE,
    tolerance: float = TOLERANCE,
) -> CrossvalReport:
    """Cross-validate the hand-written distances against coal and the oracle.

    Args:
        pairs: Total number of random pairs, split evenly over the six types.
        seed: Random seed.
        audit: Agreeing pairs per type additionally checked against the oracle.
        gjk_tolerance: coal's GJK tolerance.
        tolerance: Accepted error [m].

    Returns:
        The report.

    Raises:
        GeometryError: If ``pairs < 6`` or ``audit < 0``.
    """
    if pairs < len(PAIR_TYPES):
        raise GeometryError(f"pairs must be >= {len(PAIR_TYPES)} (one per pair type), got {pairs}")
    if audit < 0:
        raise GeometryError(f"audit must be >= 0, got {audit}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    per = [pairs // len(PAIR_TYPES)] * len(PAIR_TYPES)
    for i in range(pairs - sum(per)):
        per[i] += 1
    reports = []
    for pair_type, count in zip(PAIR_TYPES, per):
        cases = generate_pairs(pair_type, count, rng)
        reports.append(
            _check_type(pair_type, cases, rng, audit=audit, gjk_tolerance=gjk_tolerance,
                        tolerance=tolerance)
        )
    return CrossvalReport(
        pairs=pairs,
        seed=seed,
        tolerance=tolerance,
        gjk_tolerance=gjk_tolerance,
        types=tuple(reports),
        elapsed=time.perf_counter() - t0,
    )


# --------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------


def _format(report: CrossvalReport) -> Iterator[str]:
    """Human-readable lines of a report."""
    yield (
        f"ssvplan crossval: {report.pairs} pairs, seed {report.seed}, tolerance "
        f"{report.tolerance:g} m, coal gjk_tolerance {report.gjk_tolerance:g}"
    )
    yield ""
    head = (
        f"{'pair type':<20} {'pairs':>6} {'separated':>9} {'max|diff|':>10} {'p99|diff|':>10} "
        f"{'overlap':>7} {'sign ok':>9} {'disagree':>8} {'ssv bad':>7} {'coal bad':>8} "
        f"{'ssv [pairs/s]':>13} {'coal [pairs/s]':>14}"
    )
    yield head
    yield "-" * len(head)
    for t in report.types:
        yield (
            f"{t.pair_type:<20} {t.count:>6} {t.separated:>9} {t.max_diff:>10.2e} "
            f"{t.p99_diff:>10.2e} {t.overlapping:>7} {f'{t.sign_agreements}/{t.overlapping}':>9} "
            f"{len(t.disagreements):>8} {t.ssv_wrong:>7} {t.coal_wrong:>8} "
            f"{t.ssv_pairs_per_s:>13.3g} {t.coal_pairs_per_s:>14.3g}"
        )
    dis = [d for t in report.types for d in t.disagreements]
    yield ""
    if dis:
        yield f"disagreements (> {report.tolerance:g} m or sign), decided by the exact oracle:"
        for d in dis:
            yield (
                f"  {d.pair_type} #{d.index} ({d.case}): ssv {d.ssv:.15g}  coal {d.coal:.15g}  "
                f"exact {d.exact:.15g}  -> {d.verdict} (ssv err {d.ssv_error:.2g}, "
                f"coal err {d.coal_error:.2g})"
            )
    else:
        yield "no disagreements"
    audited = sum(t.audited for t in report.types)
    worst = max((t.audit_max_error for t in report.types), default=0.0)
    yield (
        f"audit: {audited} agreeing pairs checked against the exact oracle, "
        f"max |ssv - exact| = {worst:.2g} m"
    )
    status = "OK" if report.ok else "FAIL"
    bad = sum(t.ssv_wrong for t in report.types)
    yield (
        f"result: {status}: {bad} hand-written distances wrong by more than "
        f"{report.tolerance:g} m ({report.elapsed:.1f} s)"
    )


def main(argv: list[str] | None = None) -> int:
    """Command line ``ssvplan crossval [--pairs N] [--seed S] [--json]``.

    Args:
        argv: Arguments after ``crossval`` (default: ``sys.argv[1:]``).

    Returns:
        0 when every separated hand-written distance is within 1e-9 m of the
        exact oracle, 1 otherwise (2 on usage errors, from argparse).
    """
    parser = argparse.ArgumentParser(
        prog="ssvplan crossval",
        description="Cross-validate the hand-written SSV distances against coal; an exact "
        "rational oracle decides disagreements larger than 1e-9 m.",
    )
    parser.add_argument("--pairs", type=int, default=2000, metavar="N",
                        help="random pairs over all six pair types (default 2000)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    parser.add_argument("--audit", type=int, default=20, metavar="K",
                        help="agreeing pairs per type also checked by the oracle (default 20)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.pairs < len(PAIR_TYPES):
        parser.error(f"--pairs must be >= {len(PAIR_TYPES)} (one per pair type)")
    if args.audit < 0:
        parser.error("--audit must be >= 0")
    report = run_crossval(args.pairs, args.seed, audit=args.audit)
    if args.json:
        print(json.dumps(report.to_json(), indent=2))
    else:
        for line in _format(report):
            print(line)
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
