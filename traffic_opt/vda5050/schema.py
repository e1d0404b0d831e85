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

__all__ = ["TOPICS", "VERSION", "light_schema", "schema", "strict_schema", "validate", "validator"]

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


# Arrays whose items the master control does not read; :func:`light_schema` checks only that
# they are arrays of objects.
_LIGHT = ("nodeStates", "edgeStates", "actionStates", "loads", "information", "maps")


@cache
def light_schema(topic: str) -> dict:
    """The official schema with the items of the long arrays the master control does not read
    (``nodeStates``, ``edgeStates``, ``actionStates``, ``loads``, ``information``, ``maps``)
    checked only as objects: everything else as the official one, at a fraction of the cost
    (a state of a 140-node order: 17 ms with the official schema, see docs/vda5050.md)."""
    out = copy.deepcopy(schema(topic))
    for name in _LIGHT:
        prop = out.get("properties", {}).get(name)
        if isinstance(prop, dict) and prop.get("type") == "array":
            prop["items"] = {"type": "object"}
    return out


@cache
def validator(
    topic: str, *, strict: bool = False, light: bool = False
) -> jsonschema.protocols.Validator:
    """A draft 2020-12 validator of ``topic`` (``strict``: of :func:`strict_schema`;
    ``light``: of :func:`light_schema`)."""
    if strict and light:
        raise ProblemError("a validator is strict or light, not both", "light")
    s = strict_schema(topic) if strict else light_schema(topic) if light else schema(topic)
    cls = jsonschema.validators.validator_for(s)
    cls.check_schema(s)
    return cls(s, format_checker=cls.FORMAT_CHECKER)


def validate(message: Any, topic: str, *, strict: bool = False, light: bool = False) -> None:
    """Check one message; raises :class:`~traffic_opt.errors.ProblemError` naming the field.

    The error's path is the JSON path in the message, e.g. ``edges[3].maxSpeed``.
    """
    v = validator(topic, strict=strict, light=light)
    if v.is_valid(message):
        return
    err = jsonschema.exceptions.best_match(v.iter_errors(message))
    if err is None:
        return
    path = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in err.absolute_path)
    where = f"{topic}{path}"
    raise ProblemError(f"not a valid VDA 5050 {VERSION} {topic} message: {err.message}", where)
