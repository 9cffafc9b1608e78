"""``planner.sweep``: many variants of a cell, planned in parallel, written as they finish.

The steps, in order:

1. Check everything before anything is written: the output folder, the
   scenario, every ``--vary`` and every variant's scenario (the loader's own
   checks), the options and the engine's arguments.
2. Read ``DIR/variants/``: variants already done (by an interrupted or earlier
   run of the same sweep) are skipped.
3. Plan the rest on the engine; each variant's files are written into
   ``DIR/variants/`` as soon as it finishes (atomically).
4. Rebuild the table from the variant files (each variant exactly once) and
   write ``sweep.csv``, ``sweep.parquet`` (when pyarrow is installed),
   ``sweep.png`` and ``best/``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from planner.errors import PlannerError
from planner.output.out_dir import check_out_dir
from planner.progress import Progress
from planner.sweeps.best import best_row, write_best
from planner.sweeps.engine import ENGINES, RayEngine, SerialEngine, TaskFailure
from planner.sweeps.options import SweepOptions
from planner.sweeps.plot import write_sweep_plot
from planner.sweeps.store import VariantStore
from planner.sweeps.sweep_file import is_sweep_file, read_sweep_file
from planner.sweeps.table import SweepTable, columns_for, make_row, write_csv, write_parquet
from planner.sweeps.variant import Variant, build_variants, load_base
from planner.sweeps.vary import Vary, as_vary
from planner.sweeps.worker import VariantOutcome, VariantTask

__all__ = ["sweep"]


def sweep(
    scenario: str | Path,
    vary: Iterable[str | tuple[str, Any] | Vary] = (),
    *,
    out: str | Path,
    address: str | None = None,
    jobs: int | None = None,
    engine: str = "ray",
    algorithm: str = "lpa",
    coordination: str | None = "auto",
    timing: str = "optimal",
    rate: float = 250.0,
    refine_iterations: int | None = None,
    search_iterations: int | None = None,
    cache: str | Path | bool | None = None,
    retries: int = 3,
    figures: bool = True,
    progress: Progress | None = None,
    on_variant: Callable[[dict], None] | None = None,
) -> SweepTable:
    """Plan every variant of a cell and write the sweep's files.

    Args:
        scenario: A shipped scenario's name, a scenario TOML file, or a sweep
            file (TOML with ``scenario = ...`` and ``[[vary]]`` tables).
        vary: ``"FIELD=SPEC"`` strings (as ``--vary``), ``(field, values)``
            pairs or :class:`planner.sweeps.Vary`; added to a sweep file's.
        out: The sweep's folder (created; an earlier run's variants are reused).
        address: A Ray cluster to join, or None for a local Ray instance.
        jobs: CPUs of the local Ray instance (default: all).
        engine: ``"ray"`` (the default) or ``"serial"`` (this process, in order).
        algorithm: ``"lpa"`` or ``"astar"``.
        coordination: The coordination method of every variant (default
            ``"auto"``: coordination in time), or None for each scenario's
            ``[planner] coordination``; when ``planner.coordination`` is
            varied, the variant's value is used.
        timing: ``"optimal"`` or ``"lockstep"``.
        rate: Trajectory sample rate [Hz].
        refine_iterations: Vertex moves of each trajectory's time-scored
            refinement (default :data:`planner.trajectory.REFINE_ITERATIONS`;
            0 skips it, which is faster to plan but slower to run).
        search_iterations: Rounds of each trajectory's informed search for a
            faster composite path (default
            :data:`planner.trajectory.SEARCH_ITERATIONS`; 0 skips it).
        cache: Cspace cache folder; None for ``out/cache``, False for none.
        retries: Times Ray reruns a variant whose worker died.
        figures: Write the best variant's figures and view.
        progress: A progress bar (default: one on stderr when it is a terminal).
        on_variant: Called with each row as its variant's files are written.

    Returns:
        The table, one row per variant (see :mod:`planner.sweeps.table`).

    Raises:
        VaryError: A bad ``--vary`` (nothing written).
        ScenarioError: A bad scenario (nothing written).
        PlannerError: A bad option or output folder, or Ray cannot start (nothing written).
    """
    if engine not in ENGINES:
        raise PlannerError(f"unknown sweep engine {engine!r}; valid: {', '.join(ENGINES)}")
    if engine == "serial" and (address is not None or jobs is not None):
        raise PlannerError("--address and --jobs are options of the ray engine, not of "
                           "--engine serial (one variant after another in this process)")
    out_dir = check_out_dir(out)
    varies = [as_vary(v) for v in vary]
    ref: str | Path = scenario
    if is_sweep_file(scenario):
        sf = read_sweep_file(scenario)
        ref, varies = sf.scenario, [*sf.varies, *varies]
    base = load_base(ref)
    if any(v.field.table == "planner" and v.field.key == "coordination" for v in varies):
        coordination = None
    extra = {k: v for k, v in (("refine_iterations", refine_iterations),
                               ("search_iterations", search_iterations)) if v is not None}
    options = SweepOptions(algorithm=algorithm, coordination=coordination, timing=timing,
                           rate=rate, **extra)
    variants = build_variants(base, tuple(varies), options)
    runner = RayEngine(address, jobs, retries) if engine == "ray" else SerialEngine()
    if cache is True or cache is None:
        cache_dir: Path | None = out_dir / "cache"
    elif cache is False:
        cache_dir = None
    else:
        cache_dir = check_out_dir(cache, "--cache")
    arms = tuple(r.name for r in base.scenario.robots)
    fields = tuple(v.field.text for v in varies)
    store = VariantStore(out_dir)

    done = {v.id for v in variants if store.load(v) is not None}
    todo = [v for v in variants if v.id not in done]
    by_id = {v.id: v for v in variants}
    kept: dict[str, dict] = {}  # variants not written (lost, internal error): rows in memory
    bar = progress if progress is not None else Progress()
    finished = len(done)
    bar("variants", finished, len(variants))

    def on_done(task: VariantTask, outcome: VariantOutcome | TaskFailure) -> None:
        nonlocal finished
        variant = by_id[task.id]
        if isinstance(outcome, TaskFailure):
            row = make_row(variant, {"status": outcome.status, "error": outcome.message}, arms)
            kept[variant.id] = row
        else:
            store.write(variant, outcome.row, outcome.result_gz)
            row = make_row(variant, outcome.row, arms)
        finished += 1
        bar("variants", finished, len(variants))
        if on_variant is not None:
            on_variant(row)

    tasks = [_task(v, base, options, cache_dir) for v in todo]
    try:
        if tasks:
            with runner:  # Ray up (or a one-line error): only then is anything written
                store.folder.mkdir(parents=True, exist_ok=True)
                runner.run(tasks, on_done)
        else:  # everything was done before: no engine needed
            store.folder.mkdir(parents=True, exist_ok=True)
    finally:
        bar.close()
    return _finish(variants, store, kept, arms, fields, out_dir,
                   computed=len(todo), skipped=len(done), figures=figures)


def _task(v: Variant, base: Any, options: SweepOptions, cache_dir: Path | None) -> VariantTask:
    return VariantTask(v.id, v.data, base.source, str(base.base_dir), options,
                       None if cache_dir is None else str(cache_dir))


def _finish(variants: tuple[Variant, ...], store: VariantStore, kept: dict[str, dict],
            arms: tuple[str, ...], fields: tuple[str, ...], out_dir: Path, *, computed: int,
            skipped: int, figures: bool) -> SweepTable:
    """The table rebuilt from the variant files, and the files made from it."""
    rows = []
    for v in variants:
        record = store.load(v)
        if record is not None:
            rows.append(make_row(v, record["row"], arms))
        elif v.id in kept:
            rows.append(kept[v.id])
        else:  # written, then removed or damaged by something else during the run
            rows.append(make_row(v, {"status": "lost", "error": "variant file missing"}, arms))
    table = SweepTable(columns_for(fields, arms), tuple(rows), fields, out_dir, computed,
                       skipped, None)
    best = best_row(table)
    files = [write_csv(table, out_dir / "sweep.csv")]
    parquet = write_parquet(table, out_dir / "sweep.parquet")
    if parquet is not None:
        files.append(parquet)
    files.append(write_sweep_plot(table, out_dir / "sweep.png"))
    files += write_best(table, store, out_dir, figures=figures)
    return SweepTable(table.columns, table.rows, fields, out_dir, computed, skipped,
                      None if best is None else best["variant"], tuple(files))
