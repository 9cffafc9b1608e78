"""The published JSON Schema (draft 2020-12) of the ``planner.result/1`` result file.

The schema ships in the package as ``planner/results/schema.json``; ``ssvplan
schema`` prints it. Any JSON Schema validator can check a result file with it,
for example with the ``jsonschema`` package::

    import json, jsonschema
    from planner.results.schema import result_schema
    jsonschema.validate(json.load(open("result-lpa.json")), result_schema())

The library itself does not depend on a validator: its reader checks what it
uses with :func:`planner.results.document.check_result`.
"""

from __future__ import annotations

import copy
import json
from functools import cache
from importlib.resources import files

from planner.results.model import RESULT_FORMAT

__all__ = ["SCHEMA_ID", "result_schema"]

#: The schema's ``$id``.
SCHEMA_ID = f"urn:ssvplan:schema:{RESULT_FORMAT}"


@cache
def _load() -> dict:
    text = files("planner.results").joinpath("schema.json").read_text(encoding="utf-8")
    return json.loads(text)


def result_schema() -> dict:
    """The JSON Schema of ``planner.result/1`` documents (a fresh copy of the shipped file)."""
    return copy.deepcopy(_load())
