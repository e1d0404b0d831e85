"""What the TMS reads (vehicle states), keeps (the active plan) and reports (tick records)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..plans import Plan
from .itinerary import Itinerary, readonly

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
        ``exit_first_s`` and ``entry_second_s`` (plan time): what the vehicles' local
        controllers keep when reality lags behind the plan.
    order
        ``{zone key: first vehicle id}`` for the next tick's "both inside" rule.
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
        if problem.n_conflicts:
            times = sched.times_s[problem.conflict_time_indices()]  # (C, 2, 2): entry, exit
            veh = problem.conflict_vehicles
            a_first = (times[:, 1, 0] - times[:, 0, 1]) >= (times[:, 0, 0] - times[:, 1, 1])
            j = np.where(a_first, 0, 1)
            r = np.arange(veh.shape[0])
            rows = np.stack([veh[r, j], veh[r, 1 - j]], axis=1)
            exit_first, entry_second = times[r, j, 1], times[r, 1 - j, 0]
            order = dict(zip(keys, (ids[i] for i in rows[:, 0].tolist())))
        else:
            rows, exit_first, entry_second, order = np.zeros((0, 2), dtype=int), \
                np.zeros(0), np.zeros(0), {}
        return cls(
            result, t_s, ids, tuple(st.itinerary for st in states),
            readonly(np.asarray(s_now, dtype=float)), readonly(rows), readonly(exit_first),
            readonly(entry_second), order)
