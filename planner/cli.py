"""The ``ssvplan`` command line."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Sequence

from planner._version import __version__
from planner.errors import PlannerError

__all__ = ["entry", "main"]


def _robot_table(name: str, ee_frame: str | None, ssv: bool) -> str:
    import numpy as np

    from robots import load_robot

    robot = load_robot(name, ee_frame=ee_frame)
    lines = [
        f"robot {robot.name}  ({robot.urdf_path})",
        f"end-effector frame: {robot.ee_frame}",
        "",
        f"{'joint':<16}{'lower [deg]':>12}{'upper [deg]':>12}",
    ]
    for jn, lo, hi in zip(robot.joint_names, robot.lower, robot.upper, strict=True):
        lines.append(f"{jn:<16}{np.degrees(lo):>12.1f}{np.degrees(hi):>12.1f}")
    caps = robot.capsules
    source = caps[0].source if caps else "urdf"
    title = "collision capsules" + (" (fitted to the URDF meshes)" if source == "fit" else "")
    lines += ["", title, f"{'capsule':<20}{'link':<20}{'radius [mm]':>12}{'length [mm]':>12}"]
    for c in caps:
        lines.append(f"{c.name:<20}{c.link:<20}{c.radius * 1e3:>12.1f}{c.length * 1e3:>12.1f}")
    if not ssv and source == "fit":
        lines += ["", "URDF collision objects"]
        for g in robot.geometry_model.geometryObjects:
            lines.append(f"  {g.name:<28}{type(g.geometry).__name__}")
    return "\n".join(lines)


def _cmd_robot(args: argparse.Namespace) -> int:
    if args.srdf:
        from planner.world import self_collision_srdf
        from robots import load_robot

        print(self_collision_srdf(load_robot(args.robot, ee_frame=args.ee_frame)))
        return 0
    print(_robot_table(args.robot, args.ee_frame, args.ssv))
    return 0


def _cmd_crossval(args: argparse.Namespace, rest: list[str]) -> int:
    from planner.ssv.crossval import main as crossval_main

    return crossval_main(rest)


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from planner.world.scenario import builtin_scenarios, load_scenario

    for name, path in builtin_scenarios().items():
        scn = load_scenario(path)
        print(f"{name:<16}{len(scn.robots)} arms, {len(scn.obstacles)} obstacles  "
              f"{scn.description.splitlines()[0] if scn.description else ''}")
    return 0


def _positive_rate(text: str) -> float:
    import math

    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of samples per second, "
                                         f"got {text!r}")
    return v


def _whole_number(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = -1
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}")
    return v


def _refine_default() -> int:
    """The refinement's default number of moves (kept in sync with planner.trajectory)."""
    return 300


def _search_default() -> int:
    """The informed search's default number of rounds (kept in sync with planner.trajectory)."""
    return 600


def _cmd_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from planner.coordination import plan, prepare_cell
    from planner.cspace.cache import CspaceCache
    from planner.files import write_json_atomic, write_text_atomic
    from planner.output.out_dir import OutDir, check_out_dir
    from planner.progress import Progress
    from planner.results import table_ii
    from planner.world.scenario import load_scenario

    out = check_out_dir(args.out) if args.out else None  # bad output is bad input: first
    scn = load_scenario(args.scenario)
    if args.cspace is not None:
        from dataclasses import replace

        scn = replace(scn, planner=replace(scn.planner, cspace=args.cspace))
    progress = Progress(enabled=not args.quiet)
    log = (lambda line: print(line, file=sys.stderr)) if args.verbose else None
    cache = None if args.no_cache else CspaceCache(Path(args.cache) if args.cache else None)
    algos = ["lpa", "astar"] if args.algorithm == "both" else [args.algorithm]
    try:
        cell = prepare_cell(scn, progress=progress, cache=cache)
        results = [plan(scn, a, cell=cell, progress=progress, log=log,
                        coordination=args.coordination) for a in algos]
        if args.timing != "none":
            from planner.trajectory import time_plan

            results = [time_plan(r, cell, timing=args.timing, rate=args.rate,
                                 refine_iterations=args.refine_iterations,
                                 search_iterations=args.search_iterations) for r in results]
    finally:
        progress.close()
    text = table_ii(results)
    print(text)
    for r in results:
        if r.cycle_time_s is not None:
            tr = r.trajectory
            print(f"{r.algorithm}: cycle time {r.cycle_time_s:.3f} s ({tr['timing']} timing, "
                  f"{tr['rate_hz']:g} Hz; stop-and-go along the ticks {tr['stop_and_go_s']:.3f} s)")
    if out is not None:
        od = _RUN.out = OutDir(out)
        for a, res in zip(algos, results, strict=True):
            od.wrote(write_json_atomic(od.path(f"result-{a}.json"), res.to_json()))
        od.wrote(write_text_atomic(od.path("table2.txt"), text + "\n"))
        if not args.no_figures:
            _figures(results, od)
        od.finish()
        print("wrote " + ", ".join(str(p) for p in od.written))
    bad = [r for r in results if not r.ok]
    for r in bad:
        print(f"ssvplan: {r.algorithm}: coordination failed: {r.failure.message}", file=sys.stderr)
    return 1 if bad else 0


def _figures(results: list, od: object) -> None:
    from planner.output.result_figures import write_result_figures

    write_result_figures(results[0].to_json(), od)


class _RunState:
    """What the running command has written, for the line printed on an interrupt."""

    out: object | None = None


_RUN = _RunState()


def _cmd_schema(args: argparse.Namespace) -> int:
    import json

    from planner.files import write_text_atomic
    from planner.results.schema import result_schema

    text = json.dumps(result_schema(), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        path = write_text_atomic(args.out, text)
    except OSError as exc:
        raise PlannerError(f"{args.out}: cannot write the schema ({exc})") from exc
    print(f"wrote {path}")
    return 0


def _cmd_view(args: argparse.Namespace, rest: list[str]) -> int:
    from planner.output.viewer import view_main

    return view_main(rest)


def _cmd_export(args: argparse.Namespace, rest: list[str]) -> int:
    from planner.output.export import export_main

    return export_main(rest)


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return v


class _SweepKept:
    """The variant files a sweep has written so far, for the line printed on an interrupt.

    Listed from the folder when asked, so a file renamed into place an instant
    before the interrupt counts too (every file there is complete: atomic writes).
    """

    def __init__(self, root: object) -> None:
        import time

        self.root = root
        self._since = time.time_ns() - 1_000_000_000  # [ns], with slack for coarse mtimes

    @property
    def written(self) -> list:
        """The record files written since the sweep started, complete ones only."""
        out = []
        try:
            for p in sorted(self.root.glob("*.json")):
                if not p.name.startswith(".") and p.stat().st_mtime_ns >= self._since:
                    out.append(p)
        except OSError:  # the folder, or a file, went away meanwhile
            pass
        return out


def _cmd_sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from planner.progress import Progress
    from planner.sweeps import sweep

    if args.no_cache and args.cache:
        raise PlannerError("--cache DIR and --no-cache contradict each other; give one")
    progress = Progress(enabled=not args.quiet)
    _RUN.out = _SweepKept(Path(args.out).expanduser().absolute() / "variants")
    table = sweep(args.scenario, args.vary, out=args.out, address=args.address,
                  jobs=args.jobs, engine=args.engine, algorithm=args.algorithm,
                  coordination=args.coordination, timing=args.timing, rate=args.rate,
                  refine_iterations=args.refine_iterations,
                  search_iterations=args.search_iterations,
                  cache=False if args.no_cache else args.cache, retries=args.retries,
                  figures=not args.no_figures, progress=progress)
    counts = table.counts()
    print(f"{len(table)} variants ({table.computed} planned, {table.skipped} done before): "
          + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())))
    best = next((r for r in table if r["variant"] == table.best), None)
    if best is not None:
        vals = ", ".join(f"{f}={best[f]}" for f in table.fields)
        print(f"best: variant {best['variant']} ({vals}): cycle time "
              f"{best['cycle_time_s']:.3f} s, {best['method']}")
    else:
        print("best: no variant was coordinated")
    print("wrote " + ", ".join(str(p) for p in table.files))
    lost = sum(n for s, n in counts.items() if s == "lost") + sum(
        1 for r in table if str(r.get("error") or "").startswith("internal error"))
    if lost:
        print(f"ssvplan: {lost} variants did not complete (lost or internal error); "
              "run the same sweep again to retry them", file=sys.stderr)
    return 1 if lost else 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ssvplan``."""
    parser = argparse.ArgumentParser(
        prog="ssvplan",
        description="Coordinated collision-free paths for several robot arms "
        "(swept-sphere volumes, A* and Lifelong Planning A*).",
    )
    parser.add_argument("--version", action="version", version=f"ssvplan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("robot", help="print an arm's joints, end-effector frame and capsules")
    p.add_argument("robot", metavar="NAME_OR_URDF")
    p.add_argument("--ee-frame", default=None, help="end-effector frame (default: the arm's)")
    p.add_argument("--ssv", action="store_true", help="show the capsule (SSV) model only")
    p.add_argument("--srdf", action="store_true", help="print the self-collision pairs that "
                   "are not checked, as SRDF <disable_collisions> entries (with the reasons)")
    p.set_defaults(func=_cmd_robot)
    p = sub.add_parser("scenarios", help="list the scenarios that ship with ssvplan")
    p.set_defaults(func=_cmd_scenarios)
    p = sub.add_parser("run", help="plan a scenario (a shipped name or a TOML file)")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--algorithm", choices=["lpa", "astar", "both"], default="lpa",
                   help="phase-2 replanning: LPA* (incremental), A* from scratch, or both")
    p.add_argument("--coordination", choices=["paper", "schedule", "prioritised", "auto"],
                   default=None,
                   help="paper: remove and replan (lockstep); schedule: arms wait along their "
                   "paths; prioritised: arms planned one after another in space-time; auto: "
                   "paper, then schedule, then prioritised (default: the scenario's, else auto)")
    p.add_argument("--cspace", choices=["full", "lazy"], default=None,
                   help="full: build every arm's whole Cspace first (Table II's node counts); "
                   "lazy: evaluate nodes and certify edges only where the searches need them "
                   "(default: the scenario's [planner] cspace, else full)")
    p.add_argument("--timing", choices=["optimal", "lockstep", "none"], default="optimal",
                   help="optimal: shortcut, blend and time the coordinated motion with TOPP-RA "
                   "under the joint limits (default); lockstep: every tick as long as the "
                   "slowest; none: no trajectory")
    p.add_argument("--rate", type=_positive_rate, default=250.0, metavar="HZ",
                   help="sample rate of the trajectory [Hz] (default 250)")
    p.add_argument("--refine-iterations", type=_whole_number, default=_refine_default(),
                   metavar="N", help="vertex moves of the time-scored refinement of the "
                   "trajectory (default %(default)s; 0: none, faster to plan, slower to run)")
    p.add_argument("--search-iterations", type=_whole_number, default=_search_default(),
                   metavar="N", help="rounds of the informed search for a faster composite "
                   "path than the schedule's (default %(default)s; 0: none, the schedule's "
                   "path only)")
    p.add_argument("--out", metavar="DIR", help="write result-<algorithm>.json, table2.txt, "
                   "figures and view.html here")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures and HTML view")
    p.add_argument("--cache", metavar="DIR", help="Cspace cache folder (default ~/.cache/ssvplan"
                   " or $SSVPLAN_CACHE)")
    p.add_argument("--no-cache", action="store_true", help="always rebuild the Cspaces")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--verbose", action="store_true", help="log each replanning episode")
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("sweep", help="plan many variants of a scenario (on Ray) and "
                       "tabulate them: sweep.csv, sweep.png, best/")
    p.add_argument("scenario", metavar="SCENARIO",
                   help="a shipped name, a scenario TOML, or a sweep file ([[vary]] tables)")
    p.add_argument("--vary", action="append", default=[], metavar="FIELD=SPEC",
                   help="a field (robot.R2.base_xyz, robot.R2.base_rpy[2], "
                   "obstacle.block.center, grid.resolution, robot.R1.arm, ...) and its values: "
                   "[v1, v2, ...], linspace(a, b, n), arange(a, b, step), or grid(c0, c1, c2) "
                   "for a vector; several --vary make the product")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="sweep folder: variants/, sweep.csv, sweep.png, best/ (a rerun resumes)")
    p.add_argument("--address", metavar="ADDR", default=None,
                   help="join this Ray cluster (default: start a local Ray instance)")
    p.add_argument("--jobs", type=_positive_int, default=None, metavar="N",
                   help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--engine", choices=["ray", "serial"], default="ray",
                   help="ray (default) or serial: one variant after another in this process")
    p.add_argument("--retries", type=int, default=3, metavar="N",
                   help="reruns of a variant whose worker dies (default 3)")
    p.add_argument("--algorithm", choices=["lpa", "astar"], default="lpa",
                   help="phase-2 replanning (default lpa)")
    p.add_argument("--coordination", choices=["paper", "schedule", "prioritised", "auto"],
                   default="auto", help="coordination method of every variant (default auto: "
                   "coordination in time; varying planner.coordination overrides it)")
    p.add_argument("--timing", choices=["optimal", "lockstep"], default="optimal",
                   help="how each trajectory is timed (default optimal)")
    p.add_argument("--rate", type=_positive_rate, default=250.0, metavar="HZ",
                   help="sample rate of the trajectories [Hz] (default 250)")
    p.add_argument("--refine-iterations", type=_whole_number, default=None, metavar="N",
                   help="vertex moves of each trajectory's time-scored refinement "
                   f"(default {_refine_default()}; 0: none, faster to plan, slower to run)")
    p.add_argument("--search-iterations", type=_whole_number, default=None, metavar="N",
                   help="rounds of each trajectory's informed search for a faster composite "
                   f"path (default {_search_default()}; 0: none)")
    p.add_argument("--cache", metavar="DIR", help="Cspace cache folder (default DIR/cache)")
    p.add_argument("--no-cache", action="store_true", help="always rebuild the Cspaces")
    p.add_argument("--no-figures", action="store_true",
                   help="skip the best variant's figures and view")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)
    p = sub.add_parser("schema", help="print the JSON Schema of the result files "
                       "(planner.result/1)")
    p.add_argument("--out", metavar="FILE", help="write the schema to FILE instead")
    p.set_defaults(func=_cmd_schema)
    p = sub.add_parser("view", help="export (and open) the animated 3-D view of a result file",
                       add_help=False)
    p.set_defaults(func=_cmd_view, passthrough=True)
    p = sub.add_parser("export", help="write a result's trajectories as CSV or ROS "
                       "JointTrajectory JSON, one file per arm", add_help=False)
    p.set_defaults(func=_cmd_export, passthrough=True)
    p = sub.add_parser(
        "crossval",
        help="cross-validate the hand-written SSV distances against coal",
        add_help=False,
    )
    p.set_defaults(func=_cmd_crossval, passthrough=True)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ssvplan``; return the exit status.

    Exit status: 0 done; 1 coordination failed (results written); 2 bad input
    (one line on stderr, nothing written); 130 interrupted (Ctrl-C: one line
    saying which complete files were kept); 141 stdout closed early (a pipe).
    """
    _RUN.out = None
    previous = signal.getsignal(signal.SIGINT)
    interrupted = _Interrupt()
    try:
        signal.signal(signal.SIGINT, interrupted)
    except ValueError:  # not the main thread: keep Python's default handler
        previous = None
    hook = sys.unraisablehook
    sys.unraisablehook = interrupted.unraisable
    try:
        status = _main(argv)
        if interrupted.hit:  # swallowed where Python cannot raise (a weakref callback)
            print(f"ssvplan: interrupted; {_kept()}", file=sys.stderr)
            return 130
        return status
    except BaseException as exc:  # noqa: BLE001 - every interrupt ends the same way
        if interrupted.hit or _caused_by(exc, KeyboardInterrupt):
            print(f"ssvplan: interrupted; {_kept()}", file=sys.stderr)
            return 130
        if _caused_by(exc, BrokenPipeError):
            # the reader went away (ssvplan robot ... | head): stop quietly
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return 141
        raise
    finally:
        if not interrupted.hit:  # after an interrupt, stay quiet through interpreter shutdown
            sys.unraisablehook = hook
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _main(argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        if getattr(args, "passthrough", False):
            return args.func(args, rest)
        if rest:
            parser.error(f"unrecognized arguments: {' '.join(rest)}")
        status = args.func(args)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler of main()
        return status
    except PlannerError as exc:
        print(f"ssvplan: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        from robots import RobotError

        if isinstance(exc, RobotError):
            print(f"ssvplan: error: {exc}", file=sys.stderr)
            return 2
        raise


class _Interrupt:
    """SIGINT handler: remember the interrupt, then raise KeyboardInterrupt as Python does.

    Remembering it matters because an interrupt that lands inside library code
    (matplotlib's class creation, say) can surface as another exception type.
    """

    def __init__(self) -> None:
        self.hit = False

    def __call__(self, signum: int, frame: object) -> None:
        self.hit = True
        raise KeyboardInterrupt

    def unraisable(self, info: object) -> None:
        """An interrupt raised where Python can only print it ("Exception ignored in"): quiet."""
        if isinstance(getattr(info, "exc_value", None), KeyboardInterrupt):
            self.hit = True
            return
        sys.__unraisablehook__(info)


def _caused_by(exc: BaseException | None, kind: type[BaseException]) -> bool:
    """Whether ``exc`` or anything in its cause/context chain is a ``kind``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, kind):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _kept() -> str:
    od = _RUN.out
    if od is None or not od.written:
        return "no output file was written"
    names = ", ".join(p.name for p in od.written)
    return f"kept {len(od.written)} complete files in {od.root} ({names})"


def entry() -> None:
    """The ``ssvplan`` program: :func:`main`, then exit with its status.

    Once :func:`main` has returned, the run is over: a Ctrl-C that lands during
    interpreter shutdown is ignored instead of killing the process by signal.
    After an interrupt the process ends at once with 130: CPython re-raises a
    KeyboardInterrupt it saw during an import as SIGINT at shutdown, which
    would replace the status (every file is already complete: atomic writes).
    """
    status = main()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if status == 130:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    raise SystemExit(status)


if __name__ == "__main__":
    entry()
