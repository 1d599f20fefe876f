"""The JSON Schema (draft 2020-12) of summary.json, the contract of ``tolsynth solve``:
keys are only ever added, never renamed (every object allows additional properties).

:func:`summary_schema` returns it as a dict; :func:`validate_summary` checks a summary
against it (needs the ``jsonschema`` package, a test dependency).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from importlib import resources
from typing import Any

__all__ = ["summary_schema", "validate_summary", "SCHEMA_FILE"]

#: File name of the schema inside this package.
SCHEMA_FILE = "summary.schema.json"


def summary_schema() -> dict[str, Any]:
    """The JSON Schema of summary.json.

    Returns
    -------
    dict
        The draft 2020-12 schema, a fresh copy on every call.
    """
    return json.loads(resources.files(__name__).joinpath(SCHEMA_FILE).read_text("utf-8"))


def validate_summary(summary: Mapping[str, Any]) -> None:
    """Raise ``jsonschema.ValidationError`` when ``summary`` (a parsed summary.json) breaks
    the contract; needs ``jsonschema`` (``pip install tolsynth[test]``)."""
    _validator().validate(json.loads(json.dumps(summary)))


@functools.lru_cache(maxsize=1)
def _validator() -> Any:
    """The checked draft 2020-12 validator of :func:`summary_schema` (built once)."""
    import jsonschema

    schema = summary_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)
