"""The conflict zones of the plan in force, tick by tick, for the animation.

A tick's plan holds its zones in the tick problem's own arc length, which starts at every
vehicle's position at that tick. :func:`tick_zones` turns them into global arc-length ranges
on the vehicles' itineraries, so that they stay meaningful after the tick: a few numbers per
zone and references to the itineraries (shared across ticks), not the tick's problem.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["TickZones", "tick_zones"]


@dataclass(frozen=True, eq=False)
class TickZones:
    """The conflict zones of the plan a successful tick put in force.

    Attributes
    ----------
    t_s
        Time of the tick; the plan is in force from then until the next successful tick.
    ids
        Vehicle ids of the plan.
    itineraries
        The vehicles' itineraries, in the order of ``ids``.
    vehicles
        ``(Z, 2)`` indices into ``ids``: the two vehicles of each zone.
    s_m
        ``(Z, 2, 2)`` global arc-length range ``[s0, s1]`` of each zone on the itinerary of
        each of its two vehicles.
    """

    t_s: float
    ids: tuple[str, ...] = ()
    itineraries: tuple = ()
    vehicles: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))
    s_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))

    @property
    def n_zones(self) -> int:
        return int(self.vehicles.shape[0])

    def pairs(self) -> list[tuple[str, str]]:
        """The two vehicle ids of every zone."""
        return [(self.ids[a], self.ids[b]) for a, b in self.vehicles.tolist()]

    def polylines(self) -> list[np.ndarray]:
        """Every zone's part of each of its two vehicles' paths, in the plane: ``2 Z``
        arrays ``(n, 2)``, zone after zone (the first vehicle's part, then the second's)."""
        out = []
        for z in range(self.n_zones):
            for side in (0, 1):
                it = self.itineraries[int(self.vehicles[z, side])]
                s0, s1 = self.s_m[z, side]
                ps = it.polyline[0]
                inner = ps[(ps > s0) & (ps < s1)]
                out.append(it.point(np.concatenate(([s0], inner, [s1]))))
        return out

    def __repr__(self) -> str:
        return f"TickZones(t = {self.t_s:g} s, {self.n_zones} zones, {len(self.ids)} vehicles)"


def tick_zones(t_s: float, active) -> TickZones:
    """The zones of ``active`` (a :class:`~traffic_opt.tms.ActivePlan`, or ``None`` when no
    vehicle is planned) put in force at ``t_s``."""
    if active is None:
        return TickZones(float(t_s))
    problem = active.plan.problem
    veh = np.asarray(problem.conflict_vehicles, dtype=int).reshape(-1, 2)
    seg = np.asarray(problem.conflict_segments, dtype=int).reshape(-1, 2, 2)
    # every vehicle's n + 1 segment starts, in the problem's flat time layout (vectorised
    # over the pairwise conflicts: k-zones expand to many pairs)
    starts = np.concatenate([v.segment_start_m for v in problem.vehicles])
    tof = problem.time_offsets[veh]
    s0 = np.asarray(active.s0_m)[veh]
    s = np.stack([s0 + starts[tof + seg[:, :, 0]], s0 + starts[tof + seg[:, :, 1] + 1]],
                 axis=-1)
    return TickZones(float(t_s), tuple(active.ids), tuple(active.itineraries), veh, s)
