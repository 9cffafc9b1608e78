"""The sweep table: one row per variant, and its files ``sweep.csv`` and ``sweep.parquet``.

Columns, in order: ``index``, ``variant`` (the id), one column per varied
field (named by its path), then ``status`` (``coordinated``, ``failed``,
``error``, or ``lost`` when the variant's task failed on every retry),
``method`` (the coordination method that produced the plan),
``cycle_time_s`` [s], ``makespan_ticks``, ``path_length_mm_ARM`` per arm
[mm], ``min_clearance_mm`` (least capsule distance arm-arm or arm-obstacle
along the trajectory's samples [mm]), ``planning_time_s`` (the worker's wall
time for the variant [s]), ``cache_hits`` and ``cache_misses`` (Cspaces read
from and built into the disk cache), ``cspace_built`` (the arms whose Cspace
this variant built), ``worker`` (host:pid) and ``error``. Empty cells are
values that do not apply (no cycle time for a failed plan).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.files import atomic_path, write_text_atomic
from planner.sweeps.variant import Variant, value_text

__all__ = ["MEASURED", "SweepTable", "make_row", "write_csv", "write_parquet"]

#: The measured columns after the varied fields (``path_length_mm`` expands per arm).
MEASURED = ("status", "method", "cycle_time_s", "makespan_ticks", "path_length_mm",
            "min_clearance_mm", "planning_time_s", "cache_hits", "cache_misses",
            "cspace_built", "worker", "error")


def columns_for(fields: tuple[str, ...], arms: tuple[str, ...]) -> tuple[str, ...]:
    """The table's columns for these varied fields and arm names."""
    out = ["index", "variant", *fields]
    for m in MEASURED:
        out += [f"path_length_mm_{a}" for a in arms] if m == "path_length_mm" else [m]
    return tuple(out)


def make_row(variant: Variant, measured: dict[str, Any], arms: tuple[str, ...]) -> dict:
    """A table row: the variant's index, id and values, then what the worker measured."""
    row: dict[str, Any] = {"index": variant.index, "variant": variant.id}
    row.update(variant.values)
    for m in MEASURED:
        if m == "path_length_mm":
            lengths = measured.get(m) or {}
            for a in arms:
                row[f"path_length_mm_{a}"] = lengths.get(a)
        elif m == "cspace_built":
            row[m] = ";".join(measured.get(m) or [])
        else:
            row[m] = measured.get(m)
    return row


@dataclass(frozen=True)
class SweepTable:
    """What :func:`planner.sweep` returns: the table, and how the run went.

    Attributes:
        columns: Column names (see the module docstring).
        rows: One mapping per variant, in variant order.
        fields: The varied field paths.
        out: The sweep's folder.
        computed: Variants planned by this run.
        skipped: Variants already done by an earlier run (read from ``variants/``).
        best: Id of the variant with the least cycle time among the
            coordinated ones, or None.
        files: The files written into ``out`` at the end (table, plot, best).
    """

    columns: tuple[str, ...]
    rows: tuple[dict, ...]
    fields: tuple[str, ...]
    out: Path
    computed: int
    skipped: int
    best: str | None
    files: tuple[Path, ...] = ()

    def __len__(self) -> int:
        """Number of variants."""
        return len(self.rows)

    def __iter__(self) -> Iterator[dict]:
        """The rows, in variant order."""
        return iter(self.rows)

    def column(self, name: str) -> list[Any]:
        """One column's values, in variant order."""
        if name not in self.columns:
            raise KeyError(f"no column {name!r}; columns: {', '.join(self.columns)}")
        return [r.get(name) for r in self.rows]

    def counts(self) -> dict[str, int]:
        """Variants per status."""
        out: dict[str, int] = {}
        for r in self.rows:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | dict):
        return json.dumps(value)
    return value_text(value) if not isinstance(value, int | bool) else str(value)


def write_csv(table: SweepTable, path: Path) -> Path:
    """Write the table as CSV (header row, then one row per variant), atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(table.columns)
    for r in table.rows:
        w.writerow([_cell(r.get(c)) for c in table.columns])
    return write_text_atomic(path, buf.getvalue())


def write_parquet(table: SweepTable, path: Path) -> Path | None:
    """Write the table as Parquet when ``pyarrow`` imports; None (nothing written) otherwise.

    Vector values are stored as their JSON text, so every column has one type.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    cols: dict[str, list] = {}
    for c in table.columns:
        vals = [r.get(c) for r in table.rows]
        present = [v for v in vals if v is not None]
        if present and all(isinstance(v, int | float) and not isinstance(v, bool)
                           for v in present):
            vals = [None if v is None else v for v in vals]
            if any(isinstance(v, float) for v in present):
                vals = [None if v is None else float(v) for v in vals]
        elif any(isinstance(v, list | dict) for v in vals) or \
                len({type(v) for v in vals if v is not None}) > 1:
            vals = [None if v is None else _cell(v) for v in vals]
        cols[c] = vals
    with atomic_path(path) as tmp:
        pq.write_table(pa.table(cols), str(tmp))
    return Path(path)
