"""What the TMS reads (vehicle states), keeps (the active plan) and reports (tick records)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..plans import Plan
from .itinerary import Itinerary, readonly
from .zones import crossing_sequences

__all__ = ["ActivePlan", "TickRecord", "VehicleState"]


@dataclass(frozen=True)
class VehicleState:
    """What the TMS needs to know of one vehicle at a tick.

    Parameters
    ----------
    id
        Vehicle id.
    itinerary
        Its remaining route (the same object from tick to tick while it does not change).
    s_m, v_mps, a_mps2
        Global arc position along the itinerary, speed and acceleration now.
    dwell_left_s
        Inside a dwell's creep segment: the dwell time still to spend (``None``: all of it).
    """

    id: str
    itinerary: Itinerary
    s_m: float
    v_mps: float = 0.0
    a_mps2: float = 0.0
    dwell_left_s: float | None = None


@dataclass(frozen=True)
class TickRecord:
    """Outcome and timing of one tick (all times wall-clock seconds); ``n_over_limits``:
    the vehicles whose plan exceeds their a_max or j_max (0 for a failed tick)."""

    t_s: float
    ok: bool
    n_vehicles: int
    n_conflicts: int
    zones_s: float
    build_s: float
    solve_s: float
    smooth_s: float
    total_s: float
    status: str = ""
    message: str = ""
    n_over_limits: int = 0


@dataclass(frozen=True, eq=False)
class ActivePlan:
    """A verified plan and what is needed to execute it on the itineraries.

    Attributes
    ----------
    plan
        The verified :class:`~traffic_opt.plans.Plan` (vehicle ``i`` is ``ids[i]``).
    t0_s
        The tick time it starts at.
    ids, itineraries, s0_m
        Per vehicle: id, itinerary, and the global arc length where the plan's ``s = 0`` is.
    precedence
        Zone sequencing of the plan, rows ``(first, second)`` (vehicle indices) with
        ``exit_first_s`` and ``entry_second_s`` (plan time), one per two consecutive
        occupancies of different vehicles in a zone's crossing sequence (the others follow
        by transitivity): what the vehicles' local controllers keep when reality lags
        behind the plan.
    order
        ``{zone key: occupancy identities (vehicle id, global first segment) in crossing
        order}`` (:func:`~traffic_opt.tms.zones.crossing_sequences`): the held order and
        the next tick's "forced twice" rule.
    """

    plan: Plan
    t0_s: float
    ids: tuple[str, ...]
    itineraries: tuple[Itinerary, ...]
    s0_m: np.ndarray
    precedence: np.ndarray
    exit_first_s: np.ndarray
    entry_second_s: np.ndarray
    order: dict = field(default_factory=dict)

    def index(self, vehicle_id: str) -> int:
        return self.ids.index(vehicle_id)

    def first_of(self, vehicle_a: str, first_a: int, vehicle_b: str, first_b: int
                 ) -> str | None:
        """Which of two vehicles the plan sends first into a zone that starts at global
        segment ``first_a`` of ``vehicle_a``'s itinerary and ``first_b`` of ``vehicle_b``'s:
        the one with the earlier planned entry (one already past its entry: that one).
        ``None`` if the plan does not know both. For callers that name zones by pairs (the
        VDA 5050 master's locks), whose zones need not be the plan's places: a verified
        plan enters every place of two vehicles in their crossing order."""
        if vehicle_a not in self.ids or vehicle_b not in self.ids:
            return None
        sched = self.plan.schedule
        entry = []
        for vid, g in ((vehicle_a, first_a), (vehicle_b, first_b)):
            i = self.ids.index(vid)
            k = int(g) - (self.itineraries[i].n_segments - sched.problem.vehicles[i].n_segments)
            entry.append(-np.inf if k <= 0 else float(sched.vehicle_times(i)[k]))
        return vehicle_a if entry[0] <= entry[1] else vehicle_b

    def position_m(self, i: int, tau_s) -> np.ndarray:
        """Global arc length of vehicle ``i`` at plan time(s) ``tau_s``."""
        return self.s0_m[i] + self.plan.trajectories[i](tau_s)

    @classmethod
    def of(cls, result: Plan, t_s: float, states: Sequence[VehicleState], keys: Sequence,
           s_now) -> ActivePlan:
        """The active plan of a tick at ``t_s``: ``result`` planned for ``states``, whose
        zones are named ``keys`` across ticks (see :class:`~traffic_opt.tms.horizon.Horizon`)
        and whose plan starts at the global arc lengths ``s_now``."""
        sched = result.schedule
        problem = sched.problem
        ids = problem.vehicle_ids
        order, links = crossing_sequences(problem, sched.times_s, keys)
        times = np.asarray(sched.times_s)[problem.occupancy_time_indices()] \
            if problem.n_zones else np.zeros((0, 2))
        veh = problem.occupancy_vehicle
        rows = np.stack([veh[links[:, 0]], veh[links[:, 1]]], axis=1).reshape(-1, 2)
        exit_first, entry_second = times[links[:, 0], 1], times[links[:, 1], 0]
        return cls(
            result, t_s, ids, tuple(st.itinerary for st in states),
            readonly(np.asarray(s_now, dtype=float)), readonly(rows), readonly(exit_first),
            readonly(entry_second), order)
