"""Table II of the paper: the per-arm metrics of one or more results as text."""

from __future__ import annotations

from collections.abc import Sequence

from planner.results.model import PlanResult

__all__ = ["TABLE_ROWS", "table_ii"]

#: Table II rows: (metric key, label, format).
TABLE_ROWS = (
    ("replanning_episodes", "No. of replanning episodes", "{:d}"),
    ("ticks_waited", "No. of ticks waited", "{:d}"),
    ("cspace_nodes", "Total nodes in Cspace", "{:d}"),
    ("nodes_searched_last", "No. of nodes searched (last episode)", "{:d}"),
    ("nodes_searched_total", "No. of nodes searched (all episodes)", "{:d}"),
    ("coordinated_length_mm", "Length of coordinated path (mm)", "{:.2f}"),
    ("uncoordinated_length_mm", "Length of path without coordination (mm)", "{:.2f}"),
    ("deviation_mm", "Deviation in path length due to coordination (mm)", "{:.2f}"),
)


def table_ii(results: Sequence[PlanResult]) -> str:
    """Table II of the paper for one or more results (columns: algorithm x arm)."""
    cols = []
    for r in results:
        for arm in r.arms:
            cols.append((f"{r.algorithm} {arm.name}", arm.metrics))
    label_w = max(len(lbl) for _, lbl, _ in TABLE_ROWS) + 2
    col_w = max(12, *(len(c) + 2 for c, _ in cols))
    lines = ["Parameter".ljust(label_w) + "".join(c.rjust(col_w) for c, _ in cols)]
    lines.append("-" * len(lines[0]))
    for key, label, fmt in TABLE_ROWS:
        lines.append(label.ljust(label_w)
                     + "".join(_cell(fmt, m.get(key)).rjust(col_w) for _, m in cols))
    for r in results:
        state = r.status if r.failure is None else f"{r.status}: {r.failure.message}"
        robust = "" if r.delay_robust or not r.ok else ", not delay-robust"
        lines.append(f"{r.algorithm}: {state} ({r.coordination}, makespan {r.makespan_ticks} "
                     f"ticks, {len(r.dependencies)} dependencies{robust}) after {r.episodes} "
                     "episodes "
                     f"(Cspace {r.timing.get('cspace_s', 0):.2f} s, phase 1 "
                     f"{r.timing.get('phase1_s', 0):.3f} s, "
                     f"phase 2 {r.timing.get('phase2_s', 0):.3f} s)")
    return "\n".join(lines)


def _cell(fmt: str, value: object) -> str:
    """One Table II entry; ``-`` for a figure that does not apply (None)."""
    return "-" if value is None else fmt.format(value)
