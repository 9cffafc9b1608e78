"""Cell layout sweeps (issue #16): variants on a real local Ray instance against serial replanning.

The oracle of every Ray result is the variant planned again in this process,
from scratch and without the sweep's code: the base scenario edited with
``dataclasses.replace``, then ``prepare_cell`` (no cache), ``plan`` and
``time_plan``. The cell is ``tests/scenarios/small.toml`` (about 0.5 s a
variant) with R2's base moved; a base 2.6 m away puts R2's start out of
reach, an invalid variant the sweep must record with the loader's message.
"""

from __future__ import annotations

import gzip
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import planner
from planner.coordination import plan, prepare_cell
from planner.errors import PlannerError, ScenarioError
from planner.sweeps import (
    SweepOptions,
    VaryError,
    build_variants,
    load_base,
    parse_spec,
    read_sweep_file,
    sweep,
)
from planner.sweeps.plot import write_sweep_plot
from planner.sweeps.table import SweepTable, columns_for
from planner.sweeps.vary import as_vary
from planner.sweeps.worker import TRACE_ENV, min_clearance
from planner.trajectory import time_plan

ray = pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "tests" / "scenarios" / "small.toml"
XS = (1.5, 1.6, 2.6)
YS = (-0.05, 0.0, 0.05)
VARY_X = "robot.R2.base_xyz[0]=[1.5, 1.6, 2.6]"
VARY_Y = "robot.R2.base_xyz[1]=linspace(-0.05, 0.05, 3)"
COMPARED = ("status", "method", "cycle_time_s", "makespan_ticks", "path_length_mm_R1",
            "path_length_mm_R2", "min_clearance_mm")


# -- fixtures ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def trace(tmp_path_factory):
    """The file every Ray worker appends ``start``/``end`` lines to (see planner.sweeps.worker)."""
    return tmp_path_factory.mktemp("trace") / "trace.txt"


@pytest.fixture(scope="module")
def local_ray(trace):
    """A real local Ray instance: 2 CPUs, loopback only, no dashboard; stopped afterwards."""
    if ray.is_initialized():
        ray.shutdown()
    old = os.environ.get(TRACE_ENV)
    os.environ[TRACE_ENV] = str(trace)  # the raylet and its workers inherit it
    ray.init(num_cpus=2, include_dashboard=False, address="local",
             _node_ip_address="127.0.0.1", log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()
        if old is None:
            os.environ.pop(TRACE_ENV, None)
        else:
            os.environ[TRACE_ENV] = old


def _serial(x: float, y: float) -> dict:
    """One variant planned in this process without the sweep's code: the oracle."""
    base = planner.load_scenario(SMALL)
    r2 = replace(base.robots[1], base_xyz=(x, y, 0.0))
    scn = replace(base, robots=(base.robots[0], r2))
    try:
        cell = prepare_cell(scn)
        result = time_plan(plan(scn, "lpa", cell=cell, coordination="auto"), cell)
    except PlannerError as exc:
        return {"status": "error", "error": str(exc)}
    clear = min_clearance(result, cell)
    return {"status": result.status, "method": result.coordination,
            "cycle_time_s": result.cycle_time_s, "makespan_ticks": result.makespan_ticks,
            "path_length_mm_R1": result.arms[0].path.length * 1e3,
            "path_length_mm_R2": result.arms[1].path.length * 1e3,
            "min_clearance_mm": clear * 1e3, "clearance_m": scn.planner.clearance,
            "q": [np.asarray(a.path.q) for a in result.arms],
            "traj": [np.asarray(a.trajectory.q) for a in result.arms]}


@pytest.fixture(scope="module")
def oracle():
    """Every variant of the 3 x 3 sweep, planned serially: (x, y) -> measured values."""
    return {(x, y): _serial(x, y) for x in XS for y in YS}


def _starts(trace: Path) -> list[tuple[str, int]]:
    if not trace.exists():
        return []
    out = []
    for line in trace.read_text().splitlines():
        parts = line.split()
        if parts and parts[0] == "start":
            out.append((parts[1], int(parts[2])))
    return out


def _check_against_oracle(table: SweepTable, oracle: dict, out: Path) -> None:
    for row in table:
        want = oracle[(row["robot.R2.base_xyz[0]"], row["robot.R2.base_xyz[1]"])]
        assert row["status"] == want["status"], row
        if want["status"] == "error":
            assert row["error"] == want["error"]
            assert row["cycle_time_s"] is None
            continue
        assert row["method"] == want["method"]
        for col in COMPARED[2:]:
            assert row[col] == pytest.approx(want[col], rel=1e-9, abs=1e-9), (col, row)
        assert row["min_clearance_mm"] >= want["clearance_m"] * 1e3 - 1e-6  # the guarantee
        doc = json.loads(gzip.decompress(
            (out / "variants" / f"{row['variant']}.result.json.gz").read_bytes()))
        for arm, q, traj in zip(doc["robots"], want["q"], want["traj"], strict=True):
            np.testing.assert_allclose(np.asarray(arm["path"]["q"]), q, rtol=0, atol=1e-12)
            np.testing.assert_allclose(np.asarray(arm["trajectory"]["q"]), traj, rtol=0,
                                       atol=1e-9)


def _no_temporary_files(root: Path) -> None:
    """No half-written file of the sweep's own (the Cspace cache may hold one that a worker
    killed by a cancellation left; the next builder of that entry removes it)."""
    left = [p for p in root.rglob("*") if (p.name.endswith(".tmp") or ".tmp." in p.name)
            and "cache" not in p.relative_to(root).parts]
    assert not left, left


# -- the SPEC grammar -------------------------------------------------------------------
def test_spec_forms() -> None:
    assert parse_spec("[0.9, 1.0, 1.1]") == (0.9, 1.0, 1.1)
    assert parse_spec("linspace(0.9, 1.5, 13)")[:3] == (0.9, 0.95, 1.0)
    assert len(parse_spec("linspace(0.9, 1.5, 13)")) == 13
    assert parse_spec("linspace(0.9, 1.5, 13)")[-1] == 1.5
    assert parse_spec("arange(0, 1, 0.25)") == (0.0, 0.25, 0.5, 0.75)
    assert parse_spec("[-pi / 2, pi]") == (-np.pi / 2, np.pi)
    assert parse_spec("['ur5', 'panda']") == ("ur5", "panda")
    assert parse_spec("[[0, 1.4, 0], [0, 1.5, 0]]") == ([0, 1.4, 0], [0, 1.5, 0])
    assert parse_spec("grid(0, linspace(1.3, 1.4, 2), [0, 0.1])") == (
        [0, 1.3, 0], [0, 1.3, 0.1], [0, 1.4, 0], [0, 1.4, 0.1])


# -- bad input: a clear error naming the --vary, nothing written -------------------------
@pytest.mark.parametrize(("vary", "expect"), [
    ("robot.R3.base_xyz=[[0, 0, 0]]", r"no robot named 'R3' \(its robots: 'R1', 'R2'\)"),
    ("robots.R2.base_xyz=[[0, 0, 0]]", r"unknown field path; valid forms: robot.NAME.KEY"),
    ("robot.R2.base_xy=[[0, 0, 0]]",
     r"robot\[1\].base_xy: unknown field; valid fields: .*base_xyz"),
    ("robot.R2.base_xyz[1]=linspace(1.3, 1.5, 0)", r"gives no values \(an empty list or range\)"),
    ("robot.R2.base_xyz[1]=[]", r"gives no values"),
    ("robot.R2.base_xyz[1]=['a', 'b']", r"is a number in the scenario \(0.0\), but the SPEC "
     r"gives a string"),
    ("robot.R2.base_xyz=[1.4, 1.5]", r"is a vector of 3 in the scenario .* give whole vectors"),
    ("grid.resolution=[0.1, 'fine']", r"grid.resolution is a number"),
    ("robot.R2.base_xyz[3]=[1.0]", r"has 3 components, so \[3\] is out of range \(valid: 0..2\)"),
    ("robot.R2.base_xyz[0]=[1500.0]", r"the value 1500.0 is not valid for robot.R2.base_xyz\[0\]"
     r".*robot\[1\].base_xyz\[0\]: 1500.0 m is implausibly large"),
    ("robot.R2.base_xyz[0]=frange(1, 2, 3)", r"unknown function 'frange' \(valid here: "
     r"linspace, arange, grid\)"),
    ("robot.R2.base_xyz[0]", r"expected FIELD=SPEC"),
    ("robot.R2.base_xyz[0]=[1.5, 1.6, 1.5]", r"gives the value 1.5 more than once"),
    ("robot.R2.base_xyz[-1]=[0.0]", r"component indices count from 0"),
    ("robot.R2.base_xyz[0]=arange(0, 1e308 * 10, 1)", r"OverflowError"),
    ("robot.R2.base_xyz[0]=[1e308 * 10]", r"not a finite number: inf"),
    ("robot.R2.base_xyz[0]=[" + "-" * 5000 + "1]", r"cannot parse"),
])
def test_bad_vary_is_a_clear_error_and_nothing_is_written(tmp_path, vary, expect) -> None:
    out = tmp_path / "sweep"
    with pytest.raises(VaryError, match=expect) as info:
        sweep(SMALL, ["planner.clearance=[0.005]", vary], out=out, engine="serial")
    assert str(info.value).startswith(f"--vary {vary}:")
    assert isinstance(info.value, ScenarioError)
    assert not out.exists()


def test_two_varies_of_one_value_are_an_error(tmp_path) -> None:
    with pytest.raises(VaryError, match=r"sets the same value as --vary robot.R2.base_xyz="):
        sweep(SMALL, ["robot.R2.base_xyz=[[1.5, 0, 0]]", VARY_Y], out=tmp_path / "s",
              engine="serial")
    assert not (tmp_path / "s").exists()


def test_bad_vary_on_the_command_line_exits_2_with_one_line(tmp_path) -> None:
    out = tmp_path / "sweep"
    proc = subprocess.run(
        [sys.executable, "-m", "planner", "sweep", str(SMALL), "--vary",
         "robot.R2.base_xyz[1]=linspace(1.3, 1.5, 0)", "--out", str(out)],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "ssvplan: error: --vary robot.R2.base_xyz[1]=linspace(1.3, 1.5, 0): "), proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()


# -- sweep files and the Python entry point ---------------------------------------------
def test_a_sweep_file_gives_the_same_variants_as_vary_options(tmp_path) -> None:
    f = tmp_path / "layout.toml"
    f.write_text(f'scenario = "{SMALL}"\n'
                 '[[vary]]\nfield = "robot.R2.base_xyz[0]"\nvalues = [1.5, 1.6, 2.6]\n'
                 '[[vary]]\nfield = "robot.R2.base_xyz[1]"\n'
                 'spec = "linspace(-0.05, 0.05, 3)"\n')
    sf = read_sweep_file(f)
    base = load_base(sf.scenario)
    from_file = build_variants(base, sf.varies, SweepOptions())
    from_cli = build_variants(load_base(SMALL), (as_vary(VARY_X), as_vary(VARY_Y)),
                              SweepOptions())
    assert [v.id for v in from_file] == [v.id for v in from_cli]
    assert [v.values for v in from_file][:2] == [
        {"robot.R2.base_xyz[0]": 1.5, "robot.R2.base_xyz[1]": -0.05},
        {"robot.R2.base_xyz[0]": 1.5, "robot.R2.base_xyz[1]": 0.0}]
    # a variant's scenario is the loader's: R2's base moved, nothing else
    assert from_file[4].scenario.robots[1].base_xyz == (1.6, 0.0, 0.0)
    assert from_file[4].scenario.robots[0] == base.scenario.robots[0]
    bad = tmp_path / "bad.toml"
    bad.write_text(f'scenario = "{SMALL}"\n[[vary]]\nfield = "robot.R2.base_xyz[0]"\n')
    with pytest.raises(VaryError, match=r"bad.toml \[\[vary\]\] #1 \(robot.R2.base_xyz\[0\]\): "
                       "give exactly one of values"):
        read_sweep_file(bad)


def test_planner_sweep_is_the_function_whichever_way_it_is_reached(tmp_path) -> None:
    import planner.sweeps.table  # the package is planner.sweeps: planner.sweep stays the function

    for fn in (planner.sweep, sweep):
        with pytest.raises(VaryError, match="no robot named 'R9'"):
            fn(SMALL, ["robot.R9.arm=['ur5']"], out=tmp_path / "x", engine="serial")
    assert "sweep" in planner.__all__


def test_the_plot_of_one_field_is_a_line_with_failures_marked(tmp_path) -> None:
    rows = tuple({"index": i, "variant": f"v{i}", "grid.resolution": r,
                  "status": "coordinated" if i != 1 else "failed",
                  "cycle_time_s": 1.0 + i if i != 1 else None} for i, r in
                 enumerate((0.1, 0.08, 0.06)))
    table = SweepTable(columns_for(("grid.resolution",), ("R1",)), rows, ("grid.resolution",),
                       tmp_path, 3, 0, "v0")
    path = write_sweep_plot(table, tmp_path / "sweep.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# -- Ray ---------------------------------------------------------------------------------
def test_ray_sweep_gives_the_serial_results(local_ray, oracle, tmp_path) -> None:
    out = tmp_path / "sweep"
    table = sweep(SMALL, [VARY_X, VARY_Y], out=out)
    assert len(table) == 9 and table.computed == 9 and table.skipped == 0
    assert [(r["robot.R2.base_xyz[0]"], r["robot.R2.base_xyz[1]"]) for r in table] == [
        (x, y) for x in XS for y in YS]
    assert table.counts() == {"coordinated": 6, "error": 3}
    _check_against_oracle(table, oracle, out)
    errors = [r["error"] for r in table if r["status"] == "error"]
    assert all("robot[1].start" in e and "unreachable" in e for e in errors)
    # both workers ran variants; R1's Cspace (the same in every variant) was built once
    workers = {r["worker"] for r in table}
    assert len(workers) == 2, workers
    built = [r["cspace_built"] for r in table if r["status"] == "coordinated"]
    assert sum("R1" in b.split(";") for b in built) == 1, built
    assert all("R2" in b.split(";") for b in built)
    assert sum(r["cache_hits"] for r in table) == 5
    # the files
    import csv

    with open(out / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["variant"] for r in rows] == [r["variant"] for r in table]
    assert len({r["variant"] for r in rows}) == 9
    assert rows[0]["robot.R2.base_xyz[1]"] == "-0.05" and rows[6]["status"] == "error"
    assert float(rows[4]["cycle_time_s"]) == table.rows[4]["cycle_time_s"]
    assert (out / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    ok = [r for r in table if r["status"] == "coordinated"]
    best = min(ok, key=lambda r: r["cycle_time_s"])
    assert table.best == best["variant"]
    doc = json.loads((out / "best" / "result.json").read_text())
    assert doc["cycle_time_s"] == best["cycle_time_s"]
    assert (out / "best" / "view.html").is_file()
    assert (out / "best" / "figures" / "joints.png").is_file()
    try:
        import pyarrow.parquet as pq
    except ImportError:
        assert not (out / "sweep.parquet").exists()
    else:
        assert pq.read_table(out / "sweep.parquet").num_rows == 9
    _no_temporary_files(out)


def test_a_killed_worker_is_retried_and_the_sweep_completes(local_ray, oracle, trace,
                                                             tmp_path) -> None:
    out = tmp_path / "sweep"
    before = len(_starts(trace))
    box: dict = {}

    def run() -> None:
        try:
            box["table"] = sweep(SMALL, ["robot.R2.base_xyz[0]=[1.5, 1.6]",
                                         "robot.R2.base_xyz[1]=[-0.05, 0.05]"], out=out,
                                 figures=False)
        except BaseException as exc:  # noqa: BLE001 - reported below
            box["error"] = exc

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 60
    while len(_starts(trace)) == before and time.monotonic() < deadline:
        time.sleep(0.01)
    victim_id, victim_pid = _starts(trace)[before]
    os.kill(victim_pid, signal.SIGKILL)  # the worker running a variant, mid-variant
    thread.join(timeout=240)
    assert not thread.is_alive()
    assert "error" not in box, box.get("error")
    table = box["table"]
    assert len(table) == 4 and table.counts() == {"coordinated": 4}
    _check_against_oracle(table, oracle, out)
    starts = _starts(trace)[before:]
    tries = [pid for vid, pid in starts if vid == victim_id]
    assert tries[0] == victim_pid and len(tries) >= 2 and victim_pid not in tries[1:], starts
    victim_row = next(r for r in table if r["variant"] == victim_id)
    assert victim_row["worker"].split(":")[-1] != str(victim_pid)  # finished by another process
    records = sorted(p.name for p in (out / "variants").glob("*.json"))
    assert records == sorted(f"{r['variant']}.json" for r in table)
    assert len((out / "sweep.csv").read_text().splitlines()) == 1 + 4
    _no_temporary_files(out)


def test_an_interrupted_sweep_resumes_and_computes_only_the_rest(local_ray, oracle, trace,
                                                                  tmp_path) -> None:
    out = tmp_path / "sweep"
    varies = ["robot.R2.base_xyz[0]=[1.5, 1.6]", VARY_Y]
    seen: list[dict] = []

    def stop_after_two(row: dict) -> None:
        seen.append(row)
        if len(seen) == 2:
            raise KeyboardInterrupt  # as Ctrl-C in the driver

    with pytest.raises(KeyboardInterrupt):
        sweep(SMALL, varies, out=out, figures=False, on_variant=stop_after_two)
    done = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in
            (out / "variants").glob("*.json")}
    assert sorted(done) == sorted(f"{r['variant']}.json" for r in seen)
    assert not (out / "sweep.csv").exists()
    _no_temporary_files(out)

    time.sleep(0.5)  # cancelled tasks of the first run are gone before counting
    before = len(_starts(trace))
    table = sweep(SMALL, varies, out=out, figures=False)
    assert table.computed == 4 and table.skipped == 2 and len(table) == 6
    computed = {vid for vid, _ in _starts(trace)[before:]}
    assert computed == {r["variant"] for r in table} - {r["variant"] for r in seen}
    for name, (mtime, data) in done.items():  # the first run's files were kept, not redone
        p = out / "variants" / name
        assert (p.stat().st_mtime_ns, p.read_bytes()) == (mtime, data)
    lines = (out / "sweep.csv").read_text().splitlines()
    ids = [line.split(",")[1] for line in lines[1:]]
    assert len(ids) == 6 and sorted(ids) == sorted({r["variant"] for r in table})
    _check_against_oracle(table, oracle, out)

    # negative control: a third run finds everything done and computes nothing
    before = len(_starts(trace))
    again = sweep(SMALL, varies, out=out, figures=False)
    assert again.computed == 0 and again.skipped == 6 and len(_starts(trace)) == before
    assert [r["cycle_time_s"] for r in again] == [r["cycle_time_s"] for r in table]


def test_ctrl_c_on_the_command_line_keeps_complete_files_only(tmp_path) -> None:
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "planner", "sweep", str(SMALL), "--engine", "serial",
           "--vary", "robot.R2.base_xyz[0]=[1.5, 1.6]", "--vary", VARY_Y, "--out", str(out),
           "--no-figures", "--quiet"]
    env = dict(os.environ)
    env.pop(TRACE_ENV, None)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    def records() -> list[str]:
        return sorted(p.name for p in (out / "variants").glob("*.json")
                      if not p.name.startswith("."))  # not a temporary file mid-write

    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not records():
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().startswith("ssvplan: interrupted; kept "), err
    assert "Traceback" not in err
    _no_temporary_files(out)
    first = records()
    assert 1 <= len(first) < 6
    assert f"({', '.join(first)})" in err  # the line names exactly the complete records
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=240)
    assert done.returncode == 0, done.stderr
    assert f"6 variants ({6 - len(first)} planned, {len(first)} done before)" in done.stdout
    assert len((out / "sweep.csv").read_text().splitlines()) == 7


@pytest.mark.parametrize("name", ["refine_iterations", "search_iterations"])
def test_trajectory_iterations_are_options_of_every_variant_id(name: str) -> None:
    """The counts are part of the options' JSON, so another value gives other ids (a result
    timed otherwise is never reused); a bad value is refused."""
    from planner import trajectory

    assert SweepOptions().to_json()[name] == getattr(trajectory, name.upper())
    base = load_base(SMALL)
    vary = (as_vary(VARY_Y),)
    ids = [v.id for v in build_variants(base, vary, SweepOptions())]
    other = [v.id for v in build_variants(base, vary, SweepOptions(**{name: 0}))]
    assert not set(ids) & set(other)
    for bad in (-1, 1.5, True):
        with pytest.raises(PlannerError, match=name):
            SweepOptions(**{name: bad})


def test_an_edited_urdf_gives_new_variant_ids(tmp_path) -> None:
    """Variant ids cover the arms' URDF bytes: after an edit a rerun plans again instead of
    reusing results planned with the old arm; the same bytes give the same ids."""
    import shutil

    from robots.registry import resolve

    arms = {r.arm for r in planner.load_scenario(SMALL).robots}
    assert len(arms) == 1
    src = resolve(next(iter(arms))).urdf
    urdf = tmp_path / "arm.urdf"
    shutil.copy(src, urdf)
    text = Path(SMALL).read_text()
    scn = tmp_path / "cell.toml"
    for arm in arms:
        text = text.replace(f'arm = "{arm}"', 'arm = "arm.urdf"')
    scn.write_text(text)
    vary = (as_vary(VARY_Y),)
    ids = [v.id for v in build_variants(load_base(scn), vary, SweepOptions())]
    assert ids == [v.id for v in build_variants(load_base(scn), vary, SweepOptions())]
    urdf.write_text(urdf.read_text() + "\n<!-- edited -->\n")
    again = [v.id for v in build_variants(load_base(scn), vary, SweepOptions())]
    assert not set(ids) & set(again)


def test_an_address_where_nothing_answers_is_one_line_and_writes_nothing(tmp_path) -> None:
    """Ray itself would wait minutes on a dead address; the sweep says so at once."""
    import socket

    with socket.socket() as s:  # a free port: nothing listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "sweep"
    t0 = time.monotonic()
    with pytest.raises(PlannerError, match=rf"cannot join the Ray cluster at 127.0.0.1:{port}"):
        sweep(SMALL, [VARY_Y], out=out, address=f"127.0.0.1:{port}", figures=False)
    assert time.monotonic() - t0 < 30
    assert not (out / "variants").exists()


def test_options_that_do_not_apply_are_refused(tmp_path) -> None:
    from planner.cli import main

    with pytest.raises(PlannerError, match="options of the ray engine"):
        sweep(SMALL, [VARY_Y], out=tmp_path / "s", engine="serial", jobs=2)
    assert main(["sweep", str(SMALL), "--vary", VARY_Y, "--out", str(tmp_path / "t"),
                 "--cache", str(tmp_path / "c"), "--no-cache", "--engine", "serial"]) == 2
    assert not (tmp_path / "s").exists() and not (tmp_path / "t").exists()


def test_cspace_built_names_the_arm_whose_cspace_was_built(tmp_path) -> None:
    """Lazy Cspaces (every arm, with or without a closed form) do not go through the full
    builds' cache; with full builds, an arm whose entry is cached is not built, and the row
    names the one that was, not the first arm in the scenario."""
    from planner.sweeps.worker import VariantTask, run_variant
    from planner.world.scenario import load_scenario

    base = load_base(SMALL)
    data = json.loads(json.dumps(base.data))
    data.setdefault("planner", {})["cspace"] = "lazy"
    scn = load_scenario(SMALL)
    out = run_variant(VariantTask("x", data, base.source, str(base.base_dir), SweepOptions(
        refine_iterations=0), str(tmp_path / "cache")))
    assert out.row["status"] == "coordinated", out.row
    assert out.row["cspace_built"] == [] and out.row["cache_misses"] == 0, out.row
    # an arm with a free orientation (no node-by-node rule) is lazy too: its nodes come from
    # the flood fill, its edges on demand; still no full build
    data["robot"][1]["orientation"] = "free"
    data["robot"][1].pop("orientation_rpy", None)
    free = run_variant(VariantTask("y", data, base.source, str(base.base_dir), SweepOptions(
        refine_iterations=0), str(tmp_path / "cache")))
    assert free.row["status"] == "coordinated", free.row
    assert free.row["cspace_built"] == [] and free.row["cache_misses"] == 0, free.row
    # full builds: both arms built, then only the second, whose inputs changed (the first's
    # entry is read), and the row names it (call order alone would name the first arm)
    data["planner"]["cspace"] = "full"
    both = run_variant(VariantTask("z", data, base.source, str(base.base_dir), SweepOptions(
        refine_iterations=0), str(tmp_path / "cache2")))
    assert both.row["cache_misses"] == 2, both.row
    assert both.row["cspace_built"] == [r.name for r in scn.robots]
    data["robot"][1]["orientation"] = "fixed"
    mixed = run_variant(VariantTask("w", data, base.source, str(base.base_dir), SweepOptions(
        refine_iterations=0), str(tmp_path / "cache2")))
    assert mixed.row["cache_misses"] == 1, mixed.row
    assert mixed.row["cspace_built"] == [scn.robots[1].name]


def test_the_ray_engine_keeps_a_bounded_window_in_flight() -> None:
    """A stand-in for Ray (remote/wait/get) with 1 CPU: never more than the window of tasks
    submitted and unfinished, yet every task runs once and ``done`` sees each."""
    from planner.sweeps import RayEngine
    from planner.sweeps.engine import _WINDOW_PER_CPU

    class Ref:
        def __init__(self, task):
            self.task = task

    class FakeRay:
        in_flight = 0
        most = 0
        exceptions = type("E", (), {"RayTaskError": RuntimeError})

        def is_initialized(self):
            return True

        def cluster_resources(self):
            return {"CPU": 1.0}

        def remote(self, **_):
            fake = self

            def wrap(fn):
                class Remote:
                    @staticmethod
                    def remote(task):
                        fake.in_flight += 1
                        fake.most = max(fake.most, fake.in_flight)
                        return Ref(task)
                return Remote
            return wrap

        def wait(self, refs, num_returns, timeout):
            self.in_flight -= 1
            return refs[:1], refs[1:]

        def get(self, ref):
            return ref.task

        def cancel(self, ref, force):
            pass

    engine = RayEngine(None, None, 0)
    engine._ray = FakeRay()
    tasks = list(range(50))
    seen = []
    engine.run(tasks, lambda task, outcome: seen.append((task, outcome)))
    assert sorted(t for t, _ in seen) == tasks and all(t == o for t, o in seen)
    assert engine._ray.most == max(_WINDOW_PER_CPU * 1, 8)


def test_cspace_built_when_planning_stops_after_the_builds(tmp_path, monkeypatch) -> None:
    """prepare_cell builds both arms side by side, then fails (their ends): the row names the
    arms it built, in the scenario's order, from the names the cell gave the cache."""
    import planner.coordination.cell as cellmod
    from planner.sweeps import LockedCspaceCache
    from planner.sweeps.worker import VariantTask, run_variant

    monkeypatch.setenv("SSVPLAN_THREADS", "2")
    base = load_base(SMALL)
    data = json.loads(json.dumps(base.data))
    for r in data["robot"]:  # (full builds for both arms, through the cache)
        r["orientation"] = "free"
        r.pop("orientation_rpy", None)

    def fail(scn, *args, **kwargs):
        raise ScenarioError(scn.source, "robot[0].goal", "stand-in failure after the builds")

    monkeypatch.setattr(cellmod, "_connect_ends", fail)
    out = run_variant(VariantTask("z", data, base.source, str(base.base_dir), SweepOptions(
        refine_iterations=0), str(tmp_path / "cache")))
    assert out.row["status"] == "error" and "stand-in failure" in out.row["error"]
    names = [r["name"] for r in data["robot"]]
    assert out.row["cspace_built"] == names and out.row["cache_misses"] == 2
    cache = LockedCspaceCache(tmp_path / "cache")  # the same cache again: every arm a hit
    with pytest.raises(ScenarioError, match="stand-in"):
        prepare_cell(planner.world.scenario.Scenario.from_dict(data, base.source,
                                                               Path(base.base_dir)), cache=cache)
    assert cache.events == ["hit", "hit"] and sorted(cache.arms) == sorted(names)
