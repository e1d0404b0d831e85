"""The TMS of the master control: the receding-horizon TMS with a clearance time.

The release of a gate waits for a state, and the update for the broker: a vehicle that goes
second should not need its update the instant the first one leaves the zone. The clearance
time of the tick's problem (``clearance_time_s`` between one vehicle leaving a zone and the
next entering it) is that allowance; :class:`~traffic_opt.tms.TMS` plans with none, so
:class:`ClearanceTMS` sets it on every tick's problem before planning it (see docs/vda5050.md
for the default, 2 s, and what it costs).
"""

from __future__ import annotations

import dataclasses
import math

from ..errors import ProblemError
from ..plans import Plan
from ..problem import Problem
from ..tms import TMS
from ..tms.horizon import Horizon

__all__ = ["CLEARANCE_S", "ClearanceTMS"]

CLEARANCE_S = 2.0


class ClearanceTMS(TMS):
    """A :class:`~traffic_opt.tms.TMS` whose ticks plan with ``clearance_time_s``.

    Parameters
    ----------
    roadmap, **options
        As for :class:`~traffic_opt.tms.TMS`.
    clearance_time_s
        Minimum time between one vehicle leaving a zone and the next entering it.
    """

    def __init__(self, roadmap, *, clearance_time_s: float = CLEARANCE_S, **options):
        super().__init__(roadmap, **options)
        if not (
            isinstance(clearance_time_s, (int, float))
            and math.isfinite(clearance_time_s)
            and clearance_time_s >= 0
        ):
            raise ProblemError(
                f"must be finite and >= 0, got {clearance_time_s!r}", "clearance_time_s"
            )
        self.clearance_time_s = float(clearance_time_s)

    def plan(self, horizon: Horizon) -> Plan:
        p = horizon.problem
        if p.clearance_time_s != self.clearance_time_s:
            p = Problem(p.vehicles, p.conflicts, self.clearance_time_s, p.geometry)
            horizon = dataclasses.replace(horizon, problem=p)
        return super().plan(horizon)
