"""Step-2 smoothers behind one interface, found by name through one registry.

>>> from traffic_opt import smoothing
>>> smoothing.available()
['none', 'paper', 'spline']
>>> paper = smoothing.get("paper")()

``paper`` chains FixFix / three-phase quintics segment by segment (paper §IV); ``spline``
chooses the boundary velocities and accelerations jointly (a QP, beyond the paper); ``none``
is the raw piecewise-linear ``s(t)`` of the Step-1 speeds. Entries are imported lazily.
"""

from __future__ import annotations

import importlib

from .base import Smoother

__all__ = ["Smoother", "available", "get", "register"]

# name -> "module:Class" (lazy) or a Smoother subclass (registered at run time)
_REGISTRY: dict[str, str | type[Smoother]] = {
    "paper": "traffic_opt.smoothing.paper:PaperSmoother",
    "spline": "traffic_opt.smoothing.spline:SplineSmoother",
    "none": "traffic_opt.smoothing.linear:NoSmoother",
}


def available() -> list[str]:
    """Names of the smoothers whose modules can be imported, sorted."""
    names = []
    for name in sorted(_REGISTRY):
        try:
            get(name)
        except (ImportError, KeyError):
            continue
        names.append(name)
    return names


def get(name: str) -> type[Smoother]:
    """The smoother class registered under ``name``.

    Raises
    ------
    KeyError
        If no smoother has that name (the message lists the known ones).
    """
    try:
        entry = _REGISTRY[name]
    except KeyError:
        raise KeyError(
            f"unknown smoother {name!r}; known: {', '.join(sorted(_REGISTRY))}"
        ) from None
    if isinstance(entry, str):
        module, cls = entry.split(":")
        entry = getattr(importlib.import_module(module), cls)
        _REGISTRY[name] = entry
    return entry


def register(name: str, cls: type[Smoother] | str, *, overwrite: bool = False) -> None:
    """Add a smoother to the registry.

    Parameters
    ----------
    name
        The name users pass as ``smoother=``.
    cls
        A :class:`Smoother` subclass, or a lazy ``"module:Class"`` string.
    overwrite
        Replace an existing entry of that name instead of raising ``ValueError``.
    """
    if not isinstance(name, str) or not name:
        raise ValueError("a smoother name must be a non-empty string")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"a smoother named {name!r} is already registered")
    if not isinstance(cls, str) and not (isinstance(cls, type) and issubclass(cls, Smoother)):
        raise TypeError("register() takes a Smoother subclass or a 'module:Class' string")
    _REGISTRY[name] = cls
