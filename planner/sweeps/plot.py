"""``sweep.png``: cycle time against one or two varied fields, failures marked.

One varied field: a line of cycle time over its values (numeric values on a
numeric axis, others as categories), every variant without a cycle time
marked by a red cross on the axis. Two or more: a heat map over the first
two fields (each cell the least cycle time over the other fields' values),
cells with no coordinated variant crossed out.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from planner.files import atomic_path
from planner.sweeps.table import SweepTable
from planner.sweeps.variant import value_text

__all__ = ["write_sweep_plot"]


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def _axis(table: SweepTable, fld: str) -> list[Any]:
    seen: list[Any] = []
    for v in table.column(fld):
        if not any(v == s for s in seen):
            seen.append(v)
    return seen


def _cycle(row: dict) -> float | None:
    t = row.get("cycle_time_s")
    return float(t) if row.get("status") == "coordinated" and t is not None else None


def write_sweep_plot(table: SweepTable, path: Path) -> Path:
    """Write the plot (see the module docstring) atomically; returns ``path``."""
    import numpy as np
    from matplotlib.figure import Figure  # no pyplot: no backend, no global state

    fields = table.fields
    fig = Figure(figsize=(7.5, 5.0))
    ax = fig.add_subplot()
    title = f"{len(table)} variants: cycle time"
    if len(fields) == 1:
        fld = fields[0]
        xs = _axis(table, fld)
        numeric = _numeric(xs)
        pos = {value_text(v): (float(v) if numeric else i) for i, v in enumerate(xs)}
        ok = [(pos[value_text(r[fld])], _cycle(r)) for r in table if _cycle(r) is not None]
        bad = [pos[value_text(r[fld])] for r in table if _cycle(r) is None]
        ok.sort()
        if ok:
            ax.plot([p for p, _ in ok], [t for _, t in ok], "o-", color="#1f77b4",
                    label="coordinated")
        if bad:
            low = min((t for _, t in ok), default=0.0)
            ax.plot(bad, [low] * len(bad), "x", color="#d62728", markersize=10, mew=2,
                    label="failed or error", clip_on=False)
        if not numeric:
            ax.set_xticks(range(len(xs)), [value_text(v) for v in xs], rotation=30,
                          ha="right")
        ax.set_xlabel(fld)
        ax.set_ylabel("cycle time [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
    else:
        fx, fy = fields[0], fields[1]
        xs, ys = _axis(table, fx), _axis(table, fy)
        grid = np.full((len(ys), len(xs)), np.nan)
        ix = {value_text(v): i for i, v in enumerate(xs)}
        iy = {value_text(v): i for i, v in enumerate(ys)}
        for r in table:
            t = _cycle(r)
            j, i = iy[value_text(r[fy])], ix[value_text(r[fx])]
            if t is not None and not (grid[j, i] <= t):
                grid[j, i] = t
        mesh = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label="cycle time [s]")
        for j in range(len(ys)):
            for i in range(len(xs)):
                if math.isnan(grid[j, i]):
                    ax.plot(i, j, "x", color="#d62728", markersize=12, mew=2)
                elif len(xs) * len(ys) <= 64:
                    ax.text(i, j, f"{grid[j, i]:.2f}", ha="center", va="center",
                            color="white", fontsize=8)
        ax.set_xticks(range(len(xs)), [value_text(v) for v in xs], rotation=30, ha="right")
        ax.set_yticks(range(len(ys)), [value_text(v) for v in ys])
        ax.set_xlabel(fx)
        ax.set_ylabel(fy)
        if len(fields) > 2:
            title += f" (least over {', '.join(fields[2:])})"
        title += "; x: no coordinated variant"
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return Path(path)
