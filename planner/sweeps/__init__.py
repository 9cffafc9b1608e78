"""Cell layout sweeps: many variants of a cell, planned in parallel on Ray.

``ssvplan sweep SCENARIO --vary FIELD=SPEC ... --out DIR`` and
:func:`planner.sweep` (:func:`planner.sweeps.run.sweep`). The modules, along
the data flow:

* :mod:`~planner.sweeps.spec`: the values of a SPEC (lists, ranges, grids);
* :mod:`~planner.sweeps.fields`: field paths into the scenario's TOML data;
* :mod:`~planner.sweeps.vary`: one ``--vary`` (field and values);
* :mod:`~planner.sweeps.sweep_file`: sweep files (``[[vary]]`` tables);
* :mod:`~planner.sweeps.variant`: the product of the values, each variant checked
  by the scenario loader, with its stable id;
* :mod:`~planner.sweeps.options`: the planning options of every variant;
* :mod:`~planner.sweeps.locked_cache`: the Cspace cache with one builder per entry;
* :mod:`~planner.sweeps.worker`: one variant planned and measured;
* :mod:`~planner.sweeps.engine`: serial or Ray tasks (retries, ``ray.wait``);
* :mod:`~planner.sweeps.store`: ``DIR/variants/`` (resume);
* :mod:`~planner.sweeps.table`, :mod:`~planner.sweeps.plot`, :mod:`~planner.sweeps.best`:
  ``sweep.csv`` / ``sweep.parquet``, ``sweep.png``, ``DIR/best/``;
* :mod:`~planner.sweeps.run`: :func:`sweep`, the steps in order.

The package is ``planner.sweeps`` and the function ``planner.sweep``, so that
importing the package never rebinds the function's name.
"""

from __future__ import annotations

from planner.sweeps.engine import ENGINES, RayEngine, SerialEngine, TaskFailure
from planner.sweeps.errors import VaryError
from planner.sweeps.fields import FieldPath, parse_field
from planner.sweeps.locked_cache import LockedCspaceCache
from planner.sweeps.options import SweepOptions
from planner.sweeps.run import sweep
from planner.sweeps.spec import parse_spec
from planner.sweeps.store import VariantStore
from planner.sweeps.sweep_file import SweepFile, read_sweep_file
from planner.sweeps.table import SweepTable
from planner.sweeps.variant import Variant, build_variants, load_base
from planner.sweeps.vary import Vary, parse_vary
from planner.sweeps.worker import VariantOutcome, VariantTask, run_variant

__all__ = [
    "ENGINES",
    "FieldPath",
    "LockedCspaceCache",
    "RayEngine",
    "SerialEngine",
    "SweepFile",
    "SweepOptions",
    "SweepTable",
    "TaskFailure",
    "Variant",
    "VariantOutcome",
    "VariantStore",
    "VariantTask",
    "Vary",
    "VaryError",
    "build_variants",
    "load_base",
    "parse_field",
    "parse_spec",
    "parse_vary",
    "read_sweep_file",
    "run_variant",
    "sweep",
]

