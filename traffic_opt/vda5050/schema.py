"""The VDA 5050 2.1.0 JSON schemas, vendored, and their validators.

The schemas in ``schemas/`` are the official ones of VDA 5050 2.1.0 (tag 2.1.0 of
github.com/VDA5050/VDA5050, MIT licence, © 2024 VDA, ``schemas/LICENSE.txt``), unchanged. They
set no ``additionalProperties: false``, so a misspelt key passes them silently: the *strict*
variant (:func:`strict_schema`), built here from the official text, closes every object that
lists its properties. Messages are checked against both in the tests; the package checks
every message it sends and receives against the official one.
"""

from __future__ import annotations

import copy
import json
from functools import cache
from importlib import resources
from typing import Any

import jsonschema

from ..errors import ProblemError

__all__ = ["TOPICS", "VERSION", "schema", "strict_schema", "validate", "validator"]

VERSION = "2.1.0"
# The topics whose schema is vendored (factsheet is not used by the master control).
TOPICS = ("order", "state", "connection", "instantActions", "visualization")


@cache
def schema(topic: str) -> dict:
    """The official 2.1.0 schema of ``topic`` (a fresh copy is not made: do not modify it)."""
    if topic not in TOPICS:
        raise ProblemError(f"unknown VDA 5050 topic {topic!r}, expected one of {TOPICS}", "topic")
    text = (
        resources.files(__package__)
        .joinpath("schemas", f"{topic}.schema")
        .read_text(encoding="utf-8")
    )
    return json.loads(text)


def _close(node: Any) -> None:
    if isinstance(node, dict):
        if "properties" in node and "additionalProperties" not in node:
            node["additionalProperties"] = False
        for value in node.values():
            _close(value)
    elif isinstance(node, list):
        for value in node:
            _close(value)


@cache
def strict_schema(topic: str) -> dict:
    """The official schema with ``additionalProperties: false`` on every object that lists
    its ``properties`` (an unknown or misspelt key is then an error)."""
    out = copy.deepcopy(schema(topic))
    _close(out)
    return out


@cache
def validator(topic: str, *, strict: bool = False) -> jsonschema.protocols.Validator:
    """A draft 2020-12 validator of ``topic`` (``strict``: of :func:`strict_schema`)."""
    s = strict_schema(topic) if strict else schema(topic)
    cls = jsonschema.validators.validator_for(s)
    cls.check_schema(s)
    return cls(s, format_checker=cls.FORMAT_CHECKER)


def validate(message: Any, topic: str, *, strict: bool = False) -> None:
    """Check one message; raises :class:`~traffic_opt.errors.ProblemError` naming the field.

    The error's path is the JSON path in the message, e.g. ``edges[3].maxSpeed``.
    """
    err = jsonschema.exceptions.best_match(validator(topic, strict=strict).iter_errors(message))
    if err is None:
        return
    path = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in err.absolute_path)
    where = f"{topic}{path}"
    raise ProblemError(f"not a valid VDA 5050 {VERSION} {topic} message: {err.message}", where)
