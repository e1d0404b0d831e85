"""Step-1 formulations behind one interface, found by name through one registry.

>>> import formulations
>>> formulations.available()
['lp', 'milp', 'nlp', 'qp']
>>> lp = formulations.get("lp")(backend="direct")

The registry is the only place that knows the names. Entries are imported lazily, so
``import formulations`` stays cheap and a missing optional solver only fails when used.
Third-party formulations join with :func:`register`.
"""

from __future__ import annotations

import importlib

from .base import Formulation

__all__ = ["Formulation", "available", "get", "register"]

# name -> "module:Class" (lazy) or a Formulation subclass (registered at run time)
_REGISTRY: dict[str, str | type[Formulation]] = {
    "lp": "formulations.lp:LP",
    "qp": "formulations.qp:QP",
    "nlp": "formulations.nlp:NLP",
    "milp": "formulations.milp:MILP",
}


def available() -> list[str]:
    """Names of the formulations whose modules can be imported, sorted."""
    names = []
    for name in sorted(_REGISTRY):
        try:
            get(name)
        except (ImportError, KeyError):
            continue
        names.append(name)
    return names


def get(name: str) -> type[Formulation]:
    """The formulation class registered under ``name``.

    Raises
    ------
    KeyError
        If no formulation has that name (the message lists the known ones).
    """
    try:
        entry = _REGISTRY[name]
    except KeyError:
        raise KeyError(
            f"unknown formulation {name!r}; known: {', '.join(sorted(_REGISTRY))}"
        ) from None
    if isinstance(entry, str):
        module, cls = entry.split(":")
        entry = getattr(importlib.import_module(module), cls)
        _REGISTRY[name] = entry
    return entry


def register(name: str, cls: type[Formulation] | str, *, overwrite: bool = False) -> None:
    """Add a formulation to the registry.

    Parameters
    ----------
    name
        The name users pass as ``formulation=``.
    cls
        A :class:`Formulation` subclass, or a lazy ``"module:Class"`` string.
    overwrite
        Replace an existing entry of that name instead of raising ``ValueError``.
    """
    if not isinstance(name, str) or not name:
        raise ValueError("a formulation name must be a non-empty string")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"a formulation named {name!r} is already registered")
    if not isinstance(cls, str) and not (isinstance(cls, type) and issubclass(cls, Formulation)):
        raise TypeError("register() takes a Formulation subclass or a 'module:Class' string")
    _REGISTRY[name] = cls
