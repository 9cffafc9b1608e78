"""``DIR/best/``: the best variant's result, table row, figures and 3-D view.

The best variant is the coordinated one with the least cycle time (the
first in variant order on a tie). Its folder is an
:class:`planner.output.out_dir.OutDir`, so files a previous run put there
for another best variant are removed, and nothing else is touched.
"""

from __future__ import annotations

from pathlib import Path

from planner.files import write_json_atomic
from planner.output.out_dir import OutDir
from planner.sweeps.store import VariantStore
from planner.sweeps.table import SweepTable

__all__ = ["best_row", "write_best"]


def best_row(table: SweepTable) -> dict | None:
    """The coordinated row with the least cycle time, or None."""
    ok = [r for r in table if r["status"] == "coordinated" and r.get("cycle_time_s") is not None]
    return min(ok, key=lambda r: (r["cycle_time_s"], r["index"])) if ok else None


def write_best(table: SweepTable, store: VariantStore, root: Path, *,
               figures: bool = True) -> list[Path]:
    """Write ``root / "best"`` (emptied of ssvplan's files when there is no best variant).

    Args:
        table: The sweep table.
        store: Where the variants' results are.
        root: The sweep's folder.
        figures: Also write the figures and the view (a few seconds).

    Returns:
        The files written.
    """
    od = OutDir(Path(root) / "best")
    row = best_row(table)
    if row is not None:
        doc = store.read_result(row["variant"])
        od.wrote(write_json_atomic(od.path("result.json"), doc))
        od.wrote(write_json_atomic(od.path("variant.json"), row))
        if figures:
            from planner.output.result_figures import write_result_figures

            write_result_figures(doc, od)
    if row is not None or od.earlier:
        od.finish()
    return list(od.written)
