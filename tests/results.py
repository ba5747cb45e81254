"""Reading a command's ``--json`` in a test: parsed, checked against its schema in docs/schemas,
and read back into its result class (so every output the tests see is a valid result)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema
from hapnet.cli.schemas import result_classes

from hapnet.results import from_json, schema_file, to_json

SCHEMAS = Path(__file__).resolve().parents[1] / "docs" / "schemas"
_CLASSES = {cls.SCHEMA: cls for cls in result_classes()}


def check_result(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` if it is a valid result: its schema validates it, and its class reads it back
    to the same object."""
    name = data.get("schema")
    assert isinstance(name, str) and name in _CLASSES, f"no result schema {name!r}"
    schema = json.loads((SCHEMAS / schema_file(name)).read_text(encoding="utf-8"))
    jsonschema.validate(data, schema, format_checker=jsonschema.FormatChecker())
    assert json.loads(json.dumps(to_json(from_json(_CLASSES[name], data)))) == data
    return data


def load_result(text: str) -> dict[str, Any]:
    """A command's ``--json`` output, checked (:func:`check_result`)."""
    data = json.loads(text)
    assert isinstance(data, dict)
    return check_result(data)


def summary_path(summary: dict[str, Any], direction: str) -> dict[str, Any]:
    """The path of a daemon's summary that goes ``direction`` (``rx`` or ``tx``) on its side."""
    for name in ("command", "reflection"):
        path: dict[str, Any] = summary[name]
        if path["direction"] == direction:
            return path
    raise AssertionError(f"no {direction} path in {sorted(summary)}")


def assert_sessions_follow_stalls(
    operator: dict[str, Any] | None = None, teleoperator: dict[str, Any] | None = None
) -> None:
    """The run had one session, unless a busy machine stalled a side past the watchdog's
    silence: then the operator opened a new one (``hapnet.session``), and its watchdog counted
    each such silence; a teleoperator takes only sessions an operator opened. So
    ``1 ≤ teleoperator's ≤ operator's ≤ 1 + operator's watchdog trips`` (each side's bound
    alone when only one summary is given). ``tests/core/test_endpoint.py`` holds the rule as a
    property of the pure pair."""
    if operator is not None:
        sessions, trips = operator["session"]["sessions"], operator["watchdog_trips"]
        assert 1 <= sessions <= 1 + trips, (operator["session"], trips)
    if teleoperator is not None:
        sessions = teleoperator["session"]["sessions"]
        bound = (
            1 + teleoperator["watchdog_trips"]
            if operator is None
            else operator["session"]["sessions"]
        )
        assert 1 <= sessions <= bound, (teleoperator["session"], bound)
