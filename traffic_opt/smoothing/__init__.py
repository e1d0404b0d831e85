"""Step-2 smoothers behind one interface, found by name through one registry.

>>> from traffic_opt import smoothing
>>> smoothing.available()
['none', 'paper', 'spline', 'zone_spline']
>>> paper = smoothing.get("paper")()

``paper`` chains FixFix / three-phase quintics segment by segment (paper §IV); ``spline``
chooses the boundary velocities and accelerations jointly (a QP, beyond the paper); ``none``
is the raw piecewise-linear ``s(t)`` of the Step-1 speeds; ``zone_spline`` is ``spline``
keeping only the zone-boundary times (it retimes the other boundaries: the result's
``schedule``). Entries are imported lazily.

``smoother.smooth(schedule)`` returns a :class:`SmootherResult` (the trajectories, the
smoother's info, whether it timed out, whether the trajectories are continuous);
``smoother.trajectories(schedule)`` the trajectories alone.
"""

from __future__ import annotations

from ..registry import Registry
from .base import Smoother, SmootherResult

__all__ = [
    "Smoother",
    "SmootherResult",
    "available",
    "create",
    "get",
    "register",
    "registered",
    "unregister",
]

_registry = Registry(
    "smoother",
    Smoother,
    {  # the one place that knows the names
        "paper": "traffic_opt.smoothing.paper:PaperSmoother",
        "spline": "traffic_opt.smoothing.spline:SplineSmoother",
        "none": "traffic_opt.smoothing.linear:NoSmoother",
        "zone_spline": "traffic_opt.smoothing.zone_spline:ZoneSplineSmoother",
    },
)

get = _registry.get
create = _registry.create
available = _registry.available
register = _registry.register
unregister = _registry.unregister
registered = _registry.registered
