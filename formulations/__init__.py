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

from traffic_opt.registry import Registry

from .base import Formulation

__all__ = ["Formulation", "available", "create", "get", "register"]

_registry = Registry(
    "formulation",
    Formulation,
    {
        "lp": "formulations.lp:LP",
        "qp": "formulations.qp:QP",
        "nlp": "formulations.nlp:NLP",
        "milp": "formulations.milp:MILP",
    },
)
_REGISTRY = _registry.entries  # the one place that knows the names

get = _registry.get
create = _registry.create
available = _registry.available
register = _registry.register
