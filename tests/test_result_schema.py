"""The published JSON Schema of the result files (``planner/results/schema.json``).

The results of the shipped examples (both algorithms), of a failed plan and of
``ssvplan run`` validate with the ``jsonschema`` package; documents that break
the contract do not; ``ssvplan schema`` prints the shipped file. (Every other
result a test produces is validated too, by the fixture in ``conftest.py``.)
"""

from __future__ import annotations

import dataclasses
import json
from importlib.resources import files
from pathlib import Path

import jsonschema
import pytest

import planner
from planner.cli import main
from planner.results import FAILURE_REASONS, METRIC_KEYS, RESULT_FORMAT
from planner.results.schema import SCHEMA_ID, result_schema

SCENARIOS = Path(__file__).parent / "scenarios"
ALGOS = ["lpa", "astar"]


def shipped_schema() -> dict:
    """The schema file as installed with the package, read here independently."""
    return json.loads(files("planner.results").joinpath("schema.json").read_text("utf-8"))


def violations(doc: object) -> list[str]:
    validator = jsonschema.Draft202012Validator(result_schema())
    return [f"{e.json_path}: {e.message[:200]}" for e in validator.iter_errors(doc)]


def as_file(doc: dict) -> dict:
    """The document as a reader of the written file sees it."""
    return json.loads(json.dumps(doc, allow_nan=False))


@pytest.fixture(scope="module")
def documents() -> dict[tuple[str, str], dict]:
    """Result documents of both shipped examples with both algorithms (one cell each)."""
    docs = {}
    for name in ("example1", "example2"):
        scn = planner.load_scenario(name)
        cell = planner.prepare_cell(scn)
        for algo in ALGOS:
            res = planner.plan(scn, algo, cell=cell)
            assert res.ok, res.failure
            docs[name, algo] = res.to_json()
    return docs


@pytest.fixture(scope="module")
def failed() -> planner.PlanResult:
    res = planner.plan(planner.load_scenario(SCENARIOS / "deadlock.toml"), "lpa")
    assert res.status == "failed" and res.failure is not None
    return res


# -- the schema itself ----------------------------------------------------------------
def test_schema_is_a_valid_draft_2020_12_schema() -> None:
    schema = result_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["$id"] == SCHEMA_ID
    assert jsonschema.validators.validator_for(schema) is jsonschema.Draft202012Validator


def test_schema_ships_in_the_package_and_is_returned_as_a_copy() -> None:
    assert result_schema() == shipped_schema()
    mine = result_schema()
    mine["properties"].clear()
    assert result_schema() == shipped_schema()


def test_schema_agrees_with_the_model_constants() -> None:
    schema = result_schema()
    assert schema["properties"]["format"] == {**schema["properties"]["format"],
                                              "const": RESULT_FORMAT}
    metrics = schema["$defs"]["metrics"]
    assert metrics["required"] == list(METRIC_KEYS)
    assert set(metrics["properties"]) == set(METRIC_KEYS)
    assert schema["$defs"]["failure"]["properties"]["reason"]["enum"] == list(FAILURE_REASONS)
    assert set(schema["properties"]["algorithm"]["enum"]) == set(planner.ALGORITHMS.values())


# -- documents that validate -----------------------------------------------------------
@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("example", ["example1", "example2"])
def test_example_results_validate(documents: dict, example: str, algo: str) -> None:
    doc = documents[example, algo]
    assert doc["status"] == "coordinated" and "failure" not in doc
    assert violations(doc) == []
    assert violations(as_file(doc)) == []


def test_failed_result_validates(failed: planner.PlanResult) -> None:
    doc = failed.to_json()
    assert doc["status"] == "failed" and doc["failure"]["reason"] == "deadlock"
    assert any(r["metrics"]["nodes_searched_last"] is None for r in doc["robots"])
    assert violations(doc) == []
    assert violations(as_file(doc)) == []


def test_coordination_keys_are_described(documents: dict) -> None:
    doc = as_file(documents["example1", "lpa"])
    assert doc["coordination"] == "paper" and doc["makespan_ticks"] >= 1
    for bad in ({"coordination": "lockstep"}, {"makespan_ticks": -1},
                {"dependencies": [{"robot": "R2", "depart": 1}]}):
        broken = {**doc, **bad}
        assert violations(broken), bad
    row = doc["robots"][0]["path"]
    broken = as_file(doc)
    broken["robots"][0]["path"] = {**row, "tick_waypoint": [-1]}
    assert violations(broken)


def test_keys_added_by_later_formats_are_allowed(documents: dict) -> None:
    doc = as_file(documents["example1", "lpa"])
    doc["energy_j"] = 4.2
    doc["robots"][0]["jerk"] = {"t": [0.0, 0.1], "q": doc["robots"][0]["path"]["q"][:2]}
    doc["robots"][0]["dependencies"] = []
    doc["robots"][1]["metrics"]["waits"] = 3
    assert violations(doc) == []


# -- documents that break the contract -------------------------------------------------
def _drop_key(doc: dict) -> None:
    del doc["robots"][0]["metrics"]["deviation_mm"]


def _drop_top_key(doc: dict) -> None:
    del doc["grid"]


def _wrong_format(doc: dict) -> None:
    doc["format"] = "planner.result/2"


def _bad_algorithm(doc: dict) -> None:
    doc["algorithm"] = "lpa"


def _bad_base(doc: dict) -> None:
    doc["robots"][0]["base"] = doc["robots"][0]["base"][:3]  # 3 x 4


def _short_node(doc: dict) -> None:
    nodes = doc["robots"][1]["path"]["nodes"]
    i = next(i for i, n in enumerate(nodes) if n is not None)
    nodes[i] = nodes[i][:2]


def _float_node(doc: dict) -> None:
    nodes = doc["robots"][0]["uncoordinated"]["nodes"]
    i = next(i for i, n in enumerate(nodes) if n is not None)
    nodes[i] = [float(v) + 0.5 for v in nodes[i]]


def _short_position(doc: dict) -> None:
    doc["robots"][0]["goal"] = doc["robots"][0]["goal"][:2]


def _text_in_q(doc: dict) -> None:
    doc["robots"][0]["path"]["q"][0][0] = "0.1"


def _obstacle_lacks_radius(doc: dict) -> None:
    del doc["obstacles"][0]["radius"]


def _unknown_shape(doc: dict) -> None:
    doc["obstacles"][0]["shape"] = "box"


def _failure_when_coordinated(doc: dict) -> None:
    doc["failure"] = {"reason": "deadlock", "robots": ["R1"], "step": 1, "links": [],
                      "message": "x"}


def _failed_without_failure(doc: dict) -> None:
    doc["status"] = "failed"


BROKEN = [  # (how, where the schema reports it)
    (_drop_key, "$.robots[0].metrics"), (_drop_top_key, "$"), (_wrong_format, "$.format"),
    (_bad_algorithm, "$.algorithm"), (_bad_base, "$.robots[0].base"),
    (_short_node, "$.robots[1].path.nodes["), (_float_node, "$.robots[0].uncoordinated.nodes["),
    (_short_position, "$.robots[0].goal"), (_text_in_q, "$.robots[0].path.q[0][0]"),
    (_obstacle_lacks_radius, "$.obstacles[0]"), (_unknown_shape, "$.obstacles[0]"),
    (_failure_when_coordinated, "$"), (_failed_without_failure, "$"),
]


@pytest.mark.parametrize(("breaks", "where"), BROKEN,
                         ids=[f.__name__.strip("_") for f, _ in BROKEN])
def test_broken_documents_do_not_validate(documents: dict, breaks, where: str) -> None:
    doc = as_file(documents["example1", "lpa"])
    assert violations(doc) == []
    breaks(doc)
    found = violations(doc)
    assert found and all(v.startswith(where) for v in found), found


def _bad_reason(doc: dict) -> None:
    doc["failure"]["reason"] = "timeout"


def _step_is_text(doc: dict) -> None:
    doc["failure"]["step"] = "3"


def _link_is_one_name(doc: dict) -> None:
    doc["failure"]["links"][0] = ["R1"]


@pytest.mark.parametrize("breaks", [_bad_reason, _step_is_text, _link_is_one_name],
                         ids=lambda f: f.__name__.strip("_"))
def test_broken_failures_do_not_validate(failed: planner.PlanResult, breaks) -> None:
    doc = as_file(failed.to_json())
    assert violations(doc) == []
    breaks(doc)
    found = violations(doc)
    assert found and all(v.startswith("$.failure") for v in found), found


def test_every_produced_result_is_checked(failed: planner.PlanResult) -> None:
    """The conftest wrapper fails a test whose result breaks the schema."""
    bad = dataclasses.replace(failed, status="unknown")
    with pytest.raises(pytest.fail.Exception, match="violates"):
        bad.to_json()
    with pytest.raises(pytest.fail.Exception, match="violates"):
        planner.results.result_json(bad)


# -- the command line ------------------------------------------------------------------
def test_cli_schema_prints_the_shipped_schema(capsys: pytest.CaptureFixture) -> None:
    assert main(["schema"]) == 0
    out = capsys.readouterr().out
    assert json.loads(out) == shipped_schema()


def test_cli_schema_out_writes_the_file(tmp_path: Path,
                                        capsys: pytest.CaptureFixture) -> None:
    target = tmp_path / "sub" / "result.schema.json"
    assert main(["schema", "--out", str(target)]) == 0
    assert str(target) in capsys.readouterr().out
    assert json.loads(target.read_text("utf-8")) == shipped_schema()
    assert [p.name for p in target.parent.iterdir()] == [target.name]


def test_cli_schema_rejects_an_unwritable_target(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["schema", "--out", str(blocker / "schema.json")]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_cli_run_writes_results_that_validate(tmp_path: Path,
                                              capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    rc = main(["run", "example1", "--out", str(out), "--no-figures", "--no-cache", "--quiet"])
    capsys.readouterr()
    assert rc == 0
    doc = json.loads((out / "result-lpa.json").read_text("utf-8"))
    assert violations(doc) == []
    jsonschema.validate(doc, shipped_schema())  # what a user's own check does

