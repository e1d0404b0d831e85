"""The problem of one tick, rebuilt from the vehicles' states, and the continuation.

The rebuild (:meth:`HorizonBuilder.build`): the current segment becomes a partial first
segment; the zones are places with k occupancies (:func:`~traffic_opt.tms.zones.place_table`,
cached per set of itineraries) mapped onto the tick, vectorised over the occupancies:
occupancies a vehicle has passed are dropped (and zones left with one vehicle), a vehicle
inside a zone gets the range ``[0, last]`` (it goes first), and so does a vehicle
*committed* to a zone (it can no longer stop before the zone's entry: its
:func:`~traffic_opt.kinematics.stopping_distance` at ``brake_mps2`` and ``j_max`` from its
physical speed and acceleration exceeds the distance to :data:`GATE_MARGIN_M` before the
entry; two or more such vehicles in one zone are ordered by the previous plan's sequence
of the zone, else the one closer to leaving goes first), the rest nodes
ahead are carried over (:func:`carried_stops`), speed bounds get the acceleration caps from
the current speed.
With ``continuation`` the active plan's remaining segment entry times become the problem's
:class:`formulations.Reference`, for every vehicle that is on its plan (see :class:`TMS
<traffic_opt.tms.TMS>`, ``continuation``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from formulations import Reference

from ..geometry.conflicts import unchecked_conflicts
from ..kinematics import mean_reachable_speed, stopping_distance
from ..problem import Geometry, PathGeometry, Problem, Vehicle
from .itinerary import Itinerary, readonly
from .state import ActivePlan, VehicleState
from .zones import PlaceTable, ZoneKeys, table_of_rows, zone_key

__all__ = ["GATE_MARGIN_M", "MERGE_S", "Horizon", "HorizonBuilder", "carried_stops",
           "gate_clearance_s", "zone_key"]

# With ``continuation``: a partial first segment the vehicle leaves within this time (at its
# current speed) is merged into the next one (see ``HorizonBuilder.build``).
MERGE_S = 1e-2

# A vehicle that goes second waits this far before the zone's entry (the simulation's gates,
# :meth:`traffic_opt.sim.PhysicalVehicle.set_gates`): at the entry itself it would count as
# inside. The commit rule measures the distance to the same point.
GATE_MARGIN_M = 1e-3


@dataclass(frozen=True, eq=False)
class Horizon:
    """The problem of one tick and what is needed to plan and execute it.

    Attributes
    ----------
    problem
        The problem from the tick time on (vehicle ``i`` is the ``i``-th moving state).
    keys
        One identity per zone (conflict) that is stable across ticks
        (:func:`~traffic_opt.tms.zones.place_key`: its occupancies' vehicles, itineraries by
        content and first segments in the itineraries' global numbering), a
        :class:`~traffic_opt.tms.zones.ZoneKeys` whose ``occupancies`` name every
        occupancy ``(vehicle id, global first segment)``. The crossing order of the previous
        plan, a sequence per zone, is looked up by them (:meth:`OrderCascade.held_order
        <traffic_opt.tms.ordering.OrderCascade.held_order>`).
    s_now_m
        Per vehicle the global arc length where the problem's ``s = 0`` is.
    reference
        The active plan's continuation (``continuation=True``), or ``None``.
    """

    problem: Problem
    keys: tuple
    s_now_m: np.ndarray
    reference: Reference | None = None


def carried_stops(itinerary: Itinerary, k0: int, n: int) -> np.ndarray:
    """The rest nodes of a problem whose segment 0 is (what is left of) the itinerary's
    segment ``k0`` and which has ``n`` segments: the global boundary ``g`` (the entry of
    segment ``g``) is the local boundary ``g − k0``. A rest node the vehicle has passed, or
    is standing at (``g ≤ k0``: the vehicle starts from its measured state), is dropped."""
    local = itinerary.stop_boundaries - int(k0)
    return local[(local >= 1) & (local <= n - 1)]


def gate_clearance_s(v_mps: float, brake_mps2: float, j_max_mps3: float | None) -> float:
    """The least zone clearance a second vehicle at ``v_mps`` (no acceleration) needs to
    drive its plan through its gate: its jerk-limited stop at ``brake_mps2`` takes it
    ``d = stopping_distance(v, 0)`` further, so while the first vehicle's plan has not left
    the zone (the gate is closed) it must be at least ``d`` before the gate, which at ``v``
    is ``d / v`` seconds before its planned entry. By hand, at 1.5 m/s, 1 m/s² and 2 m/s³:
    ``d = v²/2A + vA/2j = 1.125 + 0.375 = 1.5 m``, so 1.0 s. 0 for a vehicle at rest."""
    if v_mps <= 0:
        return 0.0
    return float(stopping_distance(v_mps, 0.0, brake_mps2, j_max_mps3)) / v_mps


@dataclass(frozen=True)
class HorizonBuilder:
    """Rebuilds the problem from the vehicle states at every tick (the TMS's parameters).

    Parameters
    ----------
    a_plan_mps2
        Acceleration of the dynamic speed cap from the current speed.
    a_max_mps2, j_max_mps3
        Drivability limits written to the vehicles.
    max_wait_s
        The first (partial) segment's ``v_min`` is at most ``length / max_wait_s``.
    footprint_radius_m
        Footprint radius of the problems' geometry block.
    plane_check
        Give the problems their geometry block (the verifier's plane check).
    continuation, continuation_weight, commit_s
        The previous plan's continuation as the reference, its tie-break weight, and how far
        ahead its entry times are fixed.
    clearance_time_s
        The problems' ``clearance_time_s``: the least time between one vehicle leaving a
        zone and the next entering it.
    gate_clearance
        Raise the problems' clearance to :func:`gate_clearance_s` at the fastest segment
        speed of the tick's vehicles (and the commit rule's braking): a plan whose second
        vehicle follows the first into a zone sooner would ask it to pass its closed gate,
        so a physical vehicle brakes, falls off its plan and is planned afresh, often over
        its limits (see :class:`~traffic_opt.tms.TMS`, ``clearance_time_s="auto"``).
    brake_mps2
        Deceleration of the commit rule (see the module notes): a vehicle whose jerk-limited
        stop at ``brake_mps2`` (and ``j_max_mps3``) from its state ends beyond the point
        :data:`GATE_MARGIN_M` before a zone's entry goes first there. ``None`` (default):
        ``a_max_mps2``, the braking the simulation's gates keep in reserve (a vehicle whose
        gates brake harder is then judged conservatively). Without either the rule is off
        (vehicles that stop at once).
    """

    a_plan_mps2: float = 0.5
    a_max_mps2: float | None = 1.0
    j_max_mps3: float | None = 2.0
    max_wait_s: float = 600.0
    footprint_radius_m: float = 0.6
    plane_check: bool = True
    continuation: bool = False
    continuation_weight: float = 1e-3
    commit_s: float = 0.0
    clearance_time_s: float = 0.0
    brake_mps2: float | None = None
    gate_clearance: bool = False

    def build(self, t_s: float, states: Sequence[VehicleState], zones,
              active: ActivePlan | None = None) -> Horizon:
        """The problem from ``t_s`` on for ``states``, with the zones of their itineraries
        (a :class:`~traffic_opt.tms.zones.PlaceTable` in the order of ``states``, or the
        pairwise rows of :func:`~traffic_opt.tms.zone_table`) and the plan being executed."""
        ids = [st.id for st in states]
        vehicles, paths, k0s, rem = [], {}, np.empty(len(states), dtype=int), []
        for i, st in enumerate(states):
            it = st.itinerary
            b = it.bounds_m
            s = float(np.clip(st.s_m, 0.0, it.length_m))
            k0 = it.segment_at(s)
            if b[k0 + 1] - s < 1e-6 and k0 + 1 < it.n_segments:  # at a boundary: next one
                k0 += 1
                s = max(s, b[k0])
            elif (self.continuation and k0 + 1 < it.n_segments
                  and b[k0 + 1] - s < MERGE_S * max(float(st.v_mps), 0.0)):
                # A remainder the vehicle leaves within MERGE_S: a first piece that short
                # gets a huge jerk from rounding alone (1e-6 m at 1.5 m/s: ~1e5 m/s³), so
                # it joins the next segment (s stays: no jump of the position).
                k0 += 1
            k0s[i] = k0
            lengths = np.diff(np.concatenate(([s], b[k0 + 1:])))
            vmin = it.v_min_mps[k0:].copy()
            vmax = it.v_max_mps[k0:].copy()
            d = it.segment_dwell[k0:]
            if d[0] < 0:  # a vehicle may have to stand and wait where it is
                vmin[0] = min(vmin[0], lengths[0] / self.max_wait_s)
            else:  # inside a dwell: what is left of it
                left = it.dwell_s[d[0]] if st.dwell_left_s is None else st.dwell_left_s
                vmax[0] = lengths[0] / left if left > 1e-6 else 0.3
                vmax[0] = min(vmax[0], 0.3)
                vmin[0] = min(vmin[0], vmax[0])
            # Dynamic cap: the speed reachable from the current one (mean over each segment).
            v0 = max(float(st.v_mps), 0.0)
            run = np.concatenate(([0.0], np.cumsum(lengths)))
            cap = mean_reachable_speed(v0, self.a_plan_mps2, run[:-1], run[1:])
            drive = d < 0
            vmax = np.where(drive, np.minimum(vmax, np.maximum(cap, vmin)), vmax)
            a0 = float(st.a_mps2)
            if v0 < 1e-3 and a0 < 0:  # at rest a vehicle cannot be braking
                a0 = 0.0
            vehicles.append(Vehicle(st.id, lengths, vmin, vmax, release_time_s=t_s, v0_mps=v0,
                                    a0_mps2=a0, a_max_mps2=self.a_max_mps2,
                                    j_max_mps3=self.j_max_mps3,
                                    stop_boundaries=carried_stops(it, k0, lengths.size)))
            ps, px, py = it.polyline
            j = int(np.searchsorted(ps, s, side="right"))
            p_now = it.point(s)
            sg = np.concatenate(([0.0], ps[j:] - s))
            sg[-1] = run[-1]
            paths[st.id] = PathGeometry(readonly(sg),
                                        readonly(np.concatenate(([p_now[0]], px[j:]))),
                                        readonly(np.concatenate(([p_now[1]], py[j:]))))
            rem.append(s)
        if not isinstance(zones, PlaceTable):  # pairwise rows (zone_table)
            zones = table_of_rows(zones, [st.itinerary for st in states], ids)
        conflicts, key = self._map_zones(ids, states, zones, k0s, np.array(rem), active)
        geometry = Geometry(self.footprint_radius_m, paths) if self.plane_check else None
        refs = self._continuation(t_s, states, vehicles, np.array(rem), active) \
            if self.continuation else None
        if refs is not None:
            # fmin/fmax: a segment without a reference (NaN) keeps its bounds
            vehicles = [v if r is None else dataclasses.replace(
                v, v_min_mps=np.fmin(v.v_min_mps, 1.0 / r[0]),
                v_max_mps=np.fmax(v.v_max_mps, 1.0 / r[0])) for v, r in zip(vehicles, refs)]
        problem = Problem(tuple(vehicles), tuple(conflicts), self._clearance(vehicles),
                          geometry)
        reference = None
        if refs is not None and any(r is not None for r in refs):
            x_ref = np.concatenate([np.full(v.n_segments, np.nan) if r is None else r[0]
                                    for v, r in zip(vehicles, refs)])
            fixed = np.concatenate([np.zeros(v.n_segments, dtype=bool) if r is None else r[1]
                                    for v, r in zip(vehicles, refs)])
            reference = Reference(x_ref, fixed, self.continuation_weight)
        return Horizon(problem, key, readonly(np.array(rem)), reference)

    def _clearance(self, vehicles) -> float:
        """The problem's clearance: ``clearance_time_s``, raised to the gate clearance at
        the fastest finite segment speed bound with ``gate_clearance``."""
        brake = self.a_max_mps2 if self.brake_mps2 is None else self.brake_mps2
        if not self.gate_clearance or brake is None or not vehicles:
            return self.clearance_time_s
        top = max(float(np.max(v.v_max_mps, initial=0.0, where=np.isfinite(v.v_max_mps)))
                  for v in vehicles)
        return max(self.clearance_time_s, gate_clearance_s(top, brake, self.j_max_mps3))

    def _continuation(self, t_s, states, vehicles, s_now, act):
        """Per vehicle, ``(x̂, fixed)`` of the active plan's continuation, or ``None``.

        ``x̂`` are the inverse speeds that keep the active plan's segment entry times on the
        new segments (the partial first one from ``t_s``), ``fixed`` marks the segments the
        plan enters before ``t_s + commit_s`` (the first one always). ``None`` for a vehicle
        that the plan does not know (or under another itinerary), that is off its plan
        (delayed: position or speed not the plan's), or whose continuation leaves the
        bounds of a dwell segment (a dwell is never shortened).
        """
        if act is None:
            return None
        index = {v: j for j, v in enumerate(act.ids)}
        out = []
        for st, v in zip(states, vehicles):
            j = index.get(st.id)
            r = None
            if j is not None and act.itineraries[j] is st.itinerary:
                r = self._vehicle_continuation(act, j, t_s, st, v, s_now[len(out)])
            out.append(r)
        return out

    def _vehicle_continuation(self, act, j, t_s, st, v, s):
        tr = act.plan.trajectories[j]
        if not tr.t_start - 1e-9 <= t_s <= tr.t_end:
            return None
        if abs(float(act.position_m(j, t_s)) - st.s_m) > 1e-6 or \
                abs(float(tr(t_s, 1)) - st.v_mps) > 1e-6:
            return None  # off its plan (delayed): plan it afresh
        old = act.plan.schedule.problem.vehicles[j]
        t_old = act.plan.schedule.vehicle_times(j)
        b_old = act.s0_m[j] + old.segment_start_m
        b_new = s + v.segment_start_m[1:]
        m = np.searchsorted(b_old, b_new - 1e-7)
        if np.any(m >= b_old.size) or np.any(np.abs(b_old[np.minimum(m, b_old.size - 1)]
                                                    - b_new) > 1e-6):
            return None
        tau = np.concatenate(([t_s], t_old[m]))
        dt = np.diff(tau)
        if np.any(dt <= 0):
            return None
        x = dt / v.length_m
        it = st.itinerary
        k0 = it.n_segments - v.n_segments
        dwell = it.segment_dwell[k0:] >= 0
        speed = 1.0 / x
        if np.any(dwell & ((speed > v.v_max_mps * (1 + 1e-9)) |
                           (speed < v.v_min_mps * (1 - 1e-9)))):
            return None
        fixed = tau[:-1] < t_s + self.commit_s + 1e-12
        fixed[0] = True
        if act.plan.report is not None and any(
                w.vehicle == st.id for w in act.plan.report.limit_violations):
            # a plan over this vehicle's limits is not carried on beyond what is being
            # driven: its later segments are planned afresh with the full rows (else the
            # continuation keeps its excess tick after tick, for up to 30 ticks)
            x = np.where(fixed, x, np.nan)
        return readonly(x), readonly(fixed)

    def _map_zones(self, ids, states, table: PlaceTable, k0s, s_now, active):
        """The tick problem's zones from the place table (vectorised over occupancies).

        An occupancy the vehicle has passed is dropped, and so is a zone left with one
        vehicle. A vehicle's first occupancy left in a zone that it is inside or committed
        to is *forced*: range ``[0, last]``, it goes first. Two or more forced in one zone
        (see the module notes): the one first in the previous plan's sequence, else the one
        closest to leaving, goes first; the others keep their own entry (committed, not
        inside) or start at their next segment (inside), and are dropped if nothing is left.
        """
        if table.n_zones == 0:
            return [], ZoneKeys()
        v, f, la = table.vehicle, table.first, table.last
        k = k0s[v]
        alive = la >= k
        zone = table.zone
        o = np.flatnonzero(alive)
        v, zone, f, la, k = v[o], zone[o], f[o], la[o], k[o]
        nf, nl = f - k, la - k
        # the first occupancy left of each (zone, vehicle): occupancies are sorted by both
        lead = np.r_[True, (zone[1:] != zone[:-1]) | (v[1:] != v[:-1])]
        forced = lead & ((nf <= 0) | self._committed(states, s_now, v, table.entry_m[o]))
        nf = np.where(forced, 0, nf)
        count = np.bincount(zone[forced], minlength=table.n_zones)
        keep = np.ones(o.size, dtype=bool)
        for z in np.flatnonzero(count > 1).tolist():
            rows = np.flatnonzero(forced & (zone == z))
            prev = active.order.get(table.keys[z]) if active is not None else None
            where = {occ: r for r, occ in enumerate(prev or ())}
            rank = [where.get(table.occupancy_ids[o[r]], len(where)) for r in rows.tolist()]
            left = table.exit_m[o[rows]] - s_now[v[rows]]  # the one closer to leaving
            win = rows[np.lexsort((left, rank))[0]]
            for r in rows.tolist():
                if r != win:
                    nf[r] = max(int(f[r] - k[r]), 1)
                    keep[r] = nl[r] >= nf[r]
        # zones left with two vehicles or more
        o, v, zone, nf, nl = o[keep], v[keep], zone[keep], nf[keep], nl[keep]
        if o.size == 0:
            return [], ZoneKeys()
        start = np.flatnonzero(np.r_[True, zone[1:] != zone[:-1]])
        many = np.minimum.reduceat(v, start) != np.maximum.reduceat(v, start)
        sel = np.repeat(many, np.diff(np.r_[start, zone.size]))
        o, v, zone, nf, nl = o[sel], v[sel], zone[sel], nf[sel], nl[sel]
        if o.size == 0:
            return [], ZoneKeys()
        start = np.flatnonzero(np.r_[True, zone[1:] != zone[:-1]])
        bounds = np.r_[start, zone.size].tolist()
        names = [ids[x] for x in v.tolist()]
        ranges = list(zip(nf.tolist(), nl.tolist()))
        spans = list(pairwise(bounds))
        conflicts = unchecked_conflicts([tuple(names[i:j]) for i, j in spans],
                                        [tuple(ranges[i:j]) for i, j in spans])
        occ_ids = table.occupancy_ids
        keys = ZoneKeys((table.keys[z] for z in zone[start].tolist()),
                        (occ_ids[x] for x in o.tolist()), table, readonly(o))
        return conflicts, keys

    def _committed(self, states, s_now, v, entry_m):
        """Per occupancy (vehicle ``v``, entry at global arc length ``entry_m``), is the
        vehicle committed: unable to stop before the point :data:`GATE_MARGIN_M` before the
        entry? (1e-9 m on the safe side of the vehicles' own test.)"""
        brake = self.a_max_mps2 if self.brake_mps2 is None else self.brake_mps2
        if brake is None:
            return np.zeros(v.size, dtype=bool)
        speed = np.array([max(float(st.v_mps), 0.0) for st in states])
        acc = np.array([float(st.a_mps2) for st in states])
        stop = stopping_distance(speed, acc, brake, self.j_max_mps3)
        return stop[v] > entry_m - s_now[v] - GATE_MARGIN_M - 1e-9
