"""Shared test setup: the schema check of every result, and fixtures used by several files.

Result schema check: every ``planner.result/1`` document that a test
produces is validated against the published JSON Schema
(``planner/results/schema.json``), so the schema and the producer cannot drift
apart. The session fixture below wraps
:func:`planner.results.document.result_json`, which ``PlanResult.to_json``
(and through it ``ssvplan run``, the figures and the view) imports lazily at
each call, so the wrapper sees every document made in the test process (the
re-export ``planner.results.result_json`` is wrapped too; a subprocess is not
covered). A violation, or a document that is not strict JSON (NaN, numpy
types), fails the test that produced it through ``pytest.fail``, which an
``except Exception`` in the code under test does not swallow, with the schema
errors in the message.
"""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest
from cells import R1_SEED_Q, R1_START

import planner.results
import planner.results.document
from planner.results.schema import result_schema
from robots import load_robot, pose_from_xyz_rpy


@pytest.fixture(scope="session")
def r1_arm():
    """The Table I arm with its 100 mm tool at Example 1's R1 base (turned about x by pi)."""
    return load_robot("six_axis_arm_tool", base=pose_from_xyz_rpy([0, 0, 0], [np.pi, 0, 0]))


@pytest.fixture(scope="session")
def r1_start_q(r1_arm):
    """R1's start configuration of Example 1 [rad]."""
    res = r1_arm.ik(R1_START, seed=R1_SEED_Q, restarts=0)
    if not res.success:
        pytest.fail(f"IK of Example 1's R1 start failed: {res}")
    return res.q


@pytest.fixture(scope="session", autouse=True)
def _results_match_the_schema():
    """Validate every document :func:`result_json` returns, for the whole session."""
    produce = planner.results.document.result_json
    validator = jsonschema.Draft202012Validator(result_schema())

    def checked_result_json(result):
        doc = produce(result)
        errors = sorted(validator.iter_errors(doc),
                        key=lambda e: [str(p) for p in e.absolute_path])
        if errors:
            pytest.fail("the result document violates planner/results/schema.json:\n"
                        + "\n".join(f"  {e.json_path}: {e.message[:300]}" for e in errors[:10]))
        try:  # what a strict JSON parser reads back: no NaN/inf, JSON types only
            json.dumps(doc, allow_nan=False)
        except (TypeError, ValueError) as exc:
            pytest.fail(f"the result document is not strict JSON: {exc}")
        return doc

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(planner.results.document, "result_json", checked_result_json)
        mp.setattr(planner.results, "result_json", checked_result_json)
        yield
