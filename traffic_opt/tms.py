"""The receding-horizon traffic management system (TMS): re-plan every period from the state.

Use::

    tms = TMS(warehouse.roadmap, formulation="lp", smoother="paper", period_s=1.0)
    for t in ticks:
        result = tms.tick(t, states)          # states: VehicleState per moving vehicle
        plan = tms.active                     # the plan to execute until the next tick

A vehicle's remaining route is an :class:`Itinerary`: one or more legs (routes cut into
segments, :class:`~traffic_opt.geometry.SegmentedPath`) joined by *dwells* (a pallet is loaded
or unloaded). A dwell is one short *creep segment* (``dwell_length_m``, 5 cm by default) whose
speed bound ``v_max = length / dwell`` makes the vehicle spend at least the dwell time there:
the Problem semantics then cover a stop in mid-path without any new concept, and a vehicle
dwelling in another's way simply occupies that conflict zone.

The tick (:meth:`TMS.tick`)
---------------------------
1. Conflict zones between the itineraries are computed once per set of itineraries (by
   :func:`~traffic_opt.geometry.find_conflicts` on every leg, mapped onto the itineraries'
   global segment numbering; a zone touching a leg end is extended over the dwell there) and
   cached, so that zones do not shift from tick to tick.
2. The problem is rebuilt from the vehicles' current arc positions: the current segment becomes
   a partial first segment, zones a vehicle has passed are dropped, and a vehicle inside a zone
   gets the zone range ``[0, last]``: the Problem semantics make it go first. (If two vehicles
   are both inside one zone, which only a brand-new itinerary can cause, the one that went
   first in the previous plan, else the one closer to leaving, keeps precedence and the other's
   range starts at its next segment; a zone that is only the other's current segment is
   dropped.)
3. Speed bounds get acceleration caps (``a_plan_mps2``): from the current speed at the start,
   to rest before every dwell and at the end, from rest after every dwell, so that Step 1 does
   not ask for the impossible.
4. Step 1 (``formulation``), Step 2 (``smoother``, from the current ``(v, a)`` through
   ``Vehicle.v0_mps/a0_mps2``) and the verifier run through :func:`traffic_opt.plan`.

Crossing orders are tried in turn, each only if the one before gives an infeasible LP:
first-come-first-served per encounter (:func:`fcfs_order`, the default ``order_rule``), then
the previous plan's order on the zones it knew (FCFS on new ones), then the precedence-graph
heuristic, then the exact MILP within half a period. With ``lp`` the tick then fails fast;
other formulations get a last free run (``qp``/``nlp`` choose their own order).

Drivable plans in the loop (``continuation=True``, with ``formulation_options={"kinematic":
True}`` and the ``spline`` smoother): the previous plan's *continuation* (its remaining segment
entry times) is kept feasible and preferred for every vehicle that is on its plan. Bounds are
widened to contain it, the kinematic rows it violates are relaxed to it, the partial first
segment keeps its time, and an L1 tie-break pulls the LP's many equally fast optima towards
it. Without this, the rows on the partial first segment contradict the plan being driven
(infeasible orders), and a re-timed short remainder needs a huge jerk.

If the tick fails (``InfeasibleError``/``SolverError``), the TMS keeps the previous verified
plan (:attr:`TMS.active` is unchanged) and records the failure in :attr:`TMS.records`; the
caller keeps executing it (vehicles that the old plan does not know keep their old itinerary).

Timing of every tick (zones, build, Step 1, Step 2 with verification, total) is recorded.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import InfeasibleError, ProblemError, SolverError
from .geometry.conflicts import LaneProximity, _conflict, find_conflicts, lane_proximity
from .geometry.roadmap import Roadmap
from .geometry.routing import SegmentedPath
from .plan import Plan
from .precedence import heuristic_order
from .problem import Geometry, PathGeometry, Problem, Vehicle

__all__ = ["TMS", "ActivePlan", "Itinerary", "TickRecord", "VehicleState", "fcfs_order",
           "zone_table"]

_EPS_M = 1e-9
# With ``continuation``: a partial first segment the vehicle leaves within this time (at its
# current speed) is merged into the next one (see ``TMS._build``).
_MERGE_S = 1e-2


# --------------------------------------------------------------------------------------------
# Itineraries
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Itinerary:
    """A vehicle's route: legs joined by dwells, with one global arc length ``s``.

    Parameters
    ----------
    legs
        The legs, each a :class:`~traffic_opt.geometry.SegmentedPath` (whole lanes).
    dwell_s
        Minimum stop at the end of every leg but the last (``len(legs) - 1`` entries).
    dwell_length_m
        Length of the creep segment that models a dwell.
    a_plan_mps2
        Acceleration used for the static speed caps (to rest before a dwell and at the end,
        from rest after a dwell); keep it below the vehicles' ``a_max`` (quintics overshoot).
    start_m
        Arc length of the itinerary's start position along its first leg (a vehicle
        re-tasked mid-lane starts part-way along the lane it is on).

    Notes
    -----
    Global arc length: leg 0 on ``[0, L0]``, dwell 0 on ``[L0, L0 + d]``, leg 1 on
    ``[L0 + d, L0 + d + L1]``, and so on. Segments are numbered the same way.
    """

    legs: tuple[SegmentedPath, ...]
    dwell_s: tuple[float, ...] = ()
    dwell_length_m: float = 0.05
    a_plan_mps2: float = 0.5
    start_m: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "legs", tuple(self.legs))
        object.__setattr__(self, "dwell_s", tuple(float(d) for d in self.dwell_s))
        if not self.legs:
            raise ProblemError("an itinerary needs at least one leg", "legs")
        if len(self.dwell_s) != len(self.legs) - 1:
            raise ProblemError(f"expected {len(self.legs) - 1} dwell times, got "
                               f"{len(self.dwell_s)}", "dwell_s")
        if any(not (math.isfinite(d) and d > 0) for d in self.dwell_s):
            raise ProblemError("dwell times must be finite and > 0", "dwell_s")
        if not 0 <= self.start_m < self.legs[0].path_length_m:
            raise ProblemError("must lie on the first leg", "start_m")

    # ---- layout ----------------------------------------------------------------------------

    @cached_property
    def leg_start_m(self) -> np.ndarray:
        """Global arc length where every leg starts, and the end, shape ``(L+1,)``."""
        lengths = np.array([leg.path_length_m for leg in self.legs])
        gaps = np.append(np.full(len(self.legs) - 1, self.dwell_length_m), 0.0)
        return _ro(np.concatenate(([0.0], np.cumsum(lengths + gaps))))

    @cached_property
    def dwell_start_m(self) -> np.ndarray:
        """Global arc length where every dwell starts, shape ``(L-1,)``."""
        return _ro(self.leg_start_m[1:-1] - self.dwell_length_m)

    @cached_property
    def leg_first_segment(self) -> np.ndarray:
        """Global index of every leg's first segment, and the total, shape ``(L+1,)``."""
        n = np.array([leg.n_segments for leg in self.legs])
        first = np.concatenate(([0], np.cumsum(n + 1)))  # each leg but the last: + a dwell
        first[-1] -= 1
        return _ro(first)

    @property
    def length_m(self) -> float:
        return float(self.leg_start_m[-1])

    @cached_property
    def _layout(self):
        bounds, vmin, vmax, dwell = [], [], [], []
        for j, leg in enumerate(self.legs):
            off = self.leg_start_m[j]
            bounds.append(leg.bounds_m[:-1] + off)
            vmin.append(leg.v_min_mps)
            vmax.append(leg.v_max_mps)
            dwell.append(np.full(leg.n_segments, -1))
            if j < len(self.dwell_s):
                bounds.append([self.dwell_start_m[j]])
                v = self.dwell_length_m / self.dwell_s[j]
                vmax.append([v])
                vmin.append([v * 1e-2])  # a vehicle may wait at a dwell up to 100 times longer
                dwell.append([j])
        bounds.append([self.length_m])
        b = np.concatenate(bounds)
        vmin, vmax, dwell = np.concatenate(vmin), np.concatenate(vmax), np.concatenate(dwell)
        vmax = np.where(dwell >= 0, vmax, np.minimum(vmax, self._static_caps(b, dwell)))
        vmin = np.minimum(vmin, vmax)
        return _ro(b), _ro(vmin), _ro(vmax), _ro(dwell)

    def _static_caps(self, b: np.ndarray, dwell: np.ndarray) -> np.ndarray:
        # The exact mean speed over [d0, d1] of a vehicle accelerating at a from rest at
        # d = 0 is (√(2 a d0) + √(2 a d1)) / 2: Step-1 speeds above it cannot be driven.
        a = self.a_plan_mps2
        stops = np.concatenate((self.dwell_start_m, [self.length_m]))  # to rest before these
        goes = self.leg_start_m[1:-1]  # from rest after these
        s0, s1 = b[:-1], b[1:]
        k = np.searchsorted(stops, s1 - _EPS_M, side="left")
        ahead = stops[np.minimum(k, stops.size - 1)]
        cap = 0.5 * (np.sqrt(2 * a * np.maximum(ahead - s0, 0)) +
                     np.sqrt(2 * a * np.maximum(ahead - s1, 0)))
        if goes.size:
            j = np.searchsorted(goes, s0 + _EPS_M, side="right") - 1
            back = np.where(j >= 0, goes[np.maximum(j, 0)], -np.inf)
            fwd = 0.5 * (np.sqrt(2 * a * np.maximum(s0 - back, 0)) +
                         np.sqrt(2 * a * np.maximum(s1 - back, 0)))
            cap = np.minimum(cap, np.where(j >= 0, fwd, np.inf))
        return np.where(dwell >= 0, np.inf, cap)

    @property
    def bounds_m(self) -> np.ndarray:
        """Global segment boundaries, shape ``(n+1,)``."""
        return self._layout[0]

    @property
    def v_min_mps(self) -> np.ndarray:
        return self._layout[1]

    @property
    def v_max_mps(self) -> np.ndarray:
        """Speed bounds with the static acceleration caps."""
        return self._layout[2]

    @property
    def segment_dwell(self) -> np.ndarray:
        """Dwell index of every segment (``-1`` for a driving segment)."""
        return self._layout[3]

    @property
    def n_segments(self) -> int:
        return int(self.segment_dwell.size)

    @cached_property
    def polyline(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, x, y)`` of the whole itinerary (a dwell stands still over its creep)."""
        s, x, y = [], [], []
        for j, leg in enumerate(self.legs):
            s.append(leg.s_m + self.leg_start_m[j])
            x.append(leg.x_m)
            y.append(leg.y_m)
        return _ro(np.concatenate(s)), _ro(np.concatenate(x)), _ro(np.concatenate(y))

    def point(self, s) -> np.ndarray:
        """Position(s) at global arc length(s) ``s``, shape ``(..., 2)``."""
        ps, px, py = self.polyline
        s = np.asarray(s, dtype=float)
        return np.stack([np.interp(s, ps, px), np.interp(s, ps, py)], axis=-1)

    def segment_at(self, s: float) -> int:
        """Index of the segment containing arc length ``s`` (its start inclusive)."""
        k = int(np.searchsorted(self.bounds_m, s, side="right") - 1)
        return min(max(k, 0), self.n_segments - 1)

    def locate(self, s: float) -> tuple[int, int, float]:
        """``(leg, lane position in the leg's route, arc length along that lane)`` at ``s``.

        A position in a dwell belongs to the end of the leg before it.
        """
        j = int(np.clip(np.searchsorted(self.leg_start_m, s, side="right") - 1, 0,
                        len(self.legs) - 1))
        leg = self.legs[j]
        u = min(s - self.leg_start_m[j], leg.path_length_m)
        starts = leg.route.lane_start_m
        m = int(np.clip(np.searchsorted(starts, u, side="right") - 1, 0, len(leg.route.lanes) - 1))
        return j, m, float(u - starts[m])

    def __repr__(self) -> str:
        return (f"Itinerary({len(self.legs)} legs, {self.length_m:.1f} m, "
                f"{self.n_segments} segments, dwells {list(self.dwell_s)} s)")


def _inside(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Per conflict: which vehicle is inside the zone now (range from segment 0), ``(C, 2)``,
    and whether exactly one is (that one must go first)."""
    inside = problem.conflict_segments[:, :, 0] == 0
    return inside, inside.any(axis=1) & ~inside.all(axis=1)


def fcfs_order(problem: Problem) -> np.ndarray:
    """First-come-first-served crossing order, per *encounter* of two vehicles.

    Zones of one pair whose segment ranges overlap or touch on both vehicles form one
    encounter (e.g. the tiles of a shared stretch, or a zone and its dwell-extended
    neighbour); ordering them separately could contradict itself. In each encounter the
    vehicle with the earlier free-flow entry goes first, unless the other is inside one of
    its zones (range from segment 0), which then goes first.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    C = problem.n_conflicts
    if C == 0:
        return np.empty(0, dtype=int)
    veh = problem.conflict_vehicles
    seg = problem.conflict_segments
    entry = problem.free_flow_times()[problem.conflict_time_indices()[:, :, 0]]
    inside, forced = _inside(problem)
    # Encounters: connected components of "same pair, ranges touching on both vehicles",
    # with every within-pair candidate couple generated at once (zones sorted by pair).
    pair = veh[:, 0] * problem.n_vehicles + veh[:, 1]
    order = np.argsort(pair, kind="stable")
    ps = pair[order]
    start = np.flatnonzero(np.r_[True, ps[1:] != ps[:-1]])
    size = np.diff(np.r_[start, C])
    grp_start = np.repeat(start, size)  # per sorted zone: its group's first position
    grp_size = np.repeat(size, size)
    n_cand = grp_size - (np.arange(C) - grp_start) - 1  # later members of the same group
    i = np.repeat(np.arange(C), n_cand)
    j = i + 1 + (np.arange(i.size) - np.repeat(np.cumsum(n_cand) - n_cand, n_cand))
    zi, zj = order[i], order[j]
    sa, sb = seg[:, 0], seg[:, 1]
    touch = ((sa[zi, 0] <= sa[zj, 1] + 1) & (sa[zj, 0] <= sa[zi, 1] + 1)
             & (sb[zi, 0] <= sb[zj, 1] + 1) & (sb[zj, 0] <= sb[zi, 1] + 1))
    graph = coo_matrix((np.ones(int(touch.sum())), (zi[touch], zj[touch])), shape=(C, C))
    _, root = connected_components(graph, directed=False)
    key = np.where(inside, -np.inf, entry)  # (C, 2)
    best = np.full((int(root.max()) + 1, 2), np.inf)
    np.minimum.at(best, root, key)
    win = np.argmin(best[root], axis=1)  # 0: the pair's first vehicle
    win = np.where(forced, np.argmax(inside, axis=1), win)
    return veh[np.arange(C), win]


_LP_DIRECT = {"backend", "kinematic", "a_max_mps2", "time_limit_s"}


def _order_schedule(problem: Problem, order: np.ndarray, options: dict, **reference):
    """The ``lp`` formulation's schedule for a fixed order, or ``None`` if infeasible.

    The same model as ``formulations.get("lp")`` (``order_lp``), solved once, without the
    infeasibility diagnosis that the formulation runs (seconds on large problems). The
    schedule is verified with the plan by :func:`traffic_opt.smooth`. ``reference`` are
    ``order_lp``'s ``reference``, ``fixed`` and ``reference_weight`` (see :class:`TMS`,
    ``continuation``).
    """
    import time as _time

    from formulations import backends
    from formulations.lp import order_lp

    from .schedule import Schedule, Status

    backend = options.get("backend") or "direct"
    t0 = _time.perf_counter()
    prog = order_lp(problem, order, kinematic=bool(options.get("kinematic", True)),
                    a_max_mps2=options.get("a_max_mps2"), **reference)
    t1 = _time.perf_counter()
    res = backends.solve(prog, backend, time_limit_s=options.get("time_limit_s"))
    if res.status != Status.OPTIMAL or res.x is None:
        return None
    n = problem.n_segments  # a reference appends auxiliary variables after x
    x = np.clip(res.x[:n], prog.lo[:n], prog.hi[:n])
    return Schedule(problem, Status.OPTIMAL, speed_mps=1.0 / x, order_first=order,
                    objective=float(prog.c[:n] @ x), formulation="lp", backend=backend,
                    build_time_s=(t1 - t0) + res.build_time_s, solve_time_s=res.solve_time_s,
                    n_variables=prog.n_variables, n_constraints=prog.n_constraints)


def _order_feasible(problem: Problem, order: np.ndarray) -> bool:
    """A cheap LP feasibility test of a crossing order (no infeasibility diagnosis)."""
    from formulations import backends
    from formulations.lp import order_lp

    from .schedule import Status

    res = backends.solve(order_lp(problem, order), "direct")
    return res.status == Status.OPTIMAL


def _ro(a) -> np.ndarray:
    a = np.asarray(a)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------------------------
# Zones between itineraries
# --------------------------------------------------------------------------------------------


def _without_goal_check(prox: LaneProximity, n_nodes: int) -> LaneProximity:
    """The proximity table with no node boxes: :func:`find_conflicts` then skips its goal check.

    A leg's goal here is a dwell, not a parking place: the vehicle leaves it again, and the
    dwell segment is part of the zones (see :func:`zone_table`). Only the final goals must
    stay off other paths, which the caller ensures (vehicles park at their own docks).
    """
    empty_i = np.zeros(0, dtype=int)
    empty_f = np.zeros(0)
    return dataclasses.replace(prox, node_ptr=np.zeros(n_nodes + 1, dtype=int),
                               node_lane=empty_i, node_s0=empty_f, node_s1=empty_f)


def zone_table(itineraries: Sequence[Itinerary], roadmap: Roadmap, proximity: LaneProximity,
               *, follow_tile_m: float | None = 4.0) -> np.ndarray:
    """Conflict zones between itineraries, in their global segment numbering.

    Returns
    -------
    ndarray, shape ``(Z, 6)``
        Rows ``(a, b, first_a, last_a, first_b, last_b)``, ``a < b`` itinerary indices,
        inclusive global segment ranges. A zone that reaches a leg's end (start) on one side
        is extended over the dwell after (before) it: the vehicle stands there.
    """
    prox = _without_goal_check(proximity, len(roadmap.nodes))
    paths, owner, leg_of = [], [], []
    for i, it in enumerate(itineraries):
        for j, leg in enumerate(it.legs):
            paths.append(leg)
            owner.append(i)
            leg_of.append(j)
    owner_a, leg_a = np.array(owner, dtype=int), np.array(leg_of, dtype=int)
    if len(set(owner)) < 2:
        return np.zeros((0, 6), dtype=int)
    ids = [str(k) for k in range(len(paths))]
    try:
        zones = [(int(c.vehicles[0]), int(c.vehicles[1]), *c.segments[0], *c.segments[1])
                 for c in find_conflicts(paths, ids, prox, roadmap, follow_tile_m=follow_tile_m)]
    except InfeasibleError:
        zones = _pairwise(paths, owner, prox, roadmap, follow_tile_m)
    if not zones:
        return np.zeros((0, 6), dtype=int)
    z = np.array(zones, dtype=int)
    pa, pb = z[:, 0], z[:, 1]
    keep = owner_a[pa] != owner_a[pb]  # legs of one vehicle never meet in time
    z, pa, pb = z[keep], pa[keep], pb[keep]
    cols = []
    for p, (f, l) in ((pa, (2, 3)), (pb, (4, 5))):
        first_seg = np.array([itineraries[owner[k]].leg_first_segment[leg_of[k]]
                              for k in p.tolist()], dtype=int)
        n_legs = np.array([len(itineraries[owner[k]].legs) for k in p.tolist()], dtype=int)
        n_seg = np.array([paths[k].n_segments for k in p.tolist()], dtype=int)
        lo, hi = z[:, f] + first_seg, z[:, l] + first_seg
        lo = np.where((z[:, f] == 0) & (leg_a[p] > 0), lo - 1, lo)  # dwell before the leg
        hi = np.where((z[:, l] == n_seg - 1) & (leg_a[p] < n_legs - 1), hi + 1, hi)  # after
        cols.append((owner_a[p], lo, hi))
    (ia, fa, la), (ib, fb, lb) = cols
    swap = ia > ib
    out = np.stack([np.where(swap, ib, ia), np.where(swap, ia, ib),
                    np.where(swap, fb, fa), np.where(swap, lb, la),
                    np.where(swap, fa, fb), np.where(swap, la, lb)], axis=1)
    return np.unique(out, axis=0)


def _pairwise(paths, owner, prox, roadmap, follow_tile_m) -> list[tuple]:
    """Zones leg pair by leg pair, when the joint call refused (two legs start in one zone).

    Such a pair gets one conservative zone: both legs whole.
    """
    out = []
    n = len(paths)
    for p in range(n):
        for q in range(p + 1, n):
            if owner[p] == owner[q]:
                continue
            try:
                found = find_conflicts([paths[p], paths[q]], ("0", "1"), prox, roadmap,
                                       follow_tile_m=follow_tile_m)
            except InfeasibleError:
                out.append((p, q, 0, paths[p].n_segments - 1, 0, paths[q].n_segments - 1))
                continue
            out += [(p, q, *c.segments[0], *c.segments[1]) for c in found]
    return out


# --------------------------------------------------------------------------------------------
# State, records, the active plan
# --------------------------------------------------------------------------------------------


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
    """Outcome and timing of one tick (all times wall-clock seconds)."""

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


@dataclass(frozen=True, eq=False)
class ActivePlan:
    """A verified plan and what is needed to execute it on the itineraries.

    Attributes
    ----------
    plan
        The verified :class:`~traffic_opt.plan.Plan` (vehicle ``i`` is ``ids[i]``).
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


# --------------------------------------------------------------------------------------------
# The TMS
# --------------------------------------------------------------------------------------------


class TMS:
    """Receding-horizon traffic manager: call :meth:`tick` once per period.

    Parameters
    ----------
    roadmap
        The map the itineraries run on (a Warehouse is accepted).
    formulation, smoother
        Step-1 formulation and Step-2 smoother (names or instances), with their options.
        The default is the paper's pair, ``lp`` + ``paper``; by name, ``lp`` runs here
        without its kinematic rows unless ``formulation_options`` sets ``kinematic`` (the
        rows need ``continuation``: see :meth:`drivable`).
    period_s
        The re-planning period (the paper: 1 s). The TMS does not keep time itself; the
        caller calls :meth:`tick` every ``period_s`` (see :meth:`due`).
    footprint_radius_m, margin_m, resolution_m, follow_tile_m
        Zone detection (as in :class:`~traffic_opt.geometry.Scenario`).
    a_max_mps2, j_max_mps3
        Drivability limits written to the vehicles (reported by the verifier).
    a_plan_mps2
        Acceleration of the dynamic speed cap from the current speed.
    max_wait_s
        The first (partial) segment's ``v_min`` is lowered to ``length / max_wait_s``: a
        vehicle stopped just before a zone must be able to keep waiting there.
    order_rule
        ``"fcfs"`` (default): every zone is crossed first-come-first-served by free-flow
        entry time (a vehicle inside goes first), imposed on fixed-order formulations, with
        the formulation's own order as the fallback when that is infeasible. ``"heuristic"``:
        the formulation's own order, e.g. the paper's vehicle-level precedence graph for
        ``lp``, which over long multi-leg itineraries lets one early encounter decide every
        later one between the same two vehicles.
    plane_check
        Give the problems their geometry block, so that the verifier also checks footprint
        distances in the plane (in continuous time; the dearest part of a tick at 30 AGVs).
        The zone checks, which are what makes a plan safe, always run.
    coordinate
        ``False`` drops every conflict zone (and the plane check): each vehicle is planned
        alone. Only for tests and demonstrations of the safety monitor.
    continuation, continuation_weight, commit_s
        Keep the previous plan's *continuation* (its remaining segment entry times) feasible
        and preferred, for every vehicle that is on its plan (position and speed as
        planned; a delayed vehicle is planned afresh). Opt-in; meant for
        ``formulation_options={"kinematic": True}`` with the ``spline`` smoother, whose
        plans then stay within ``a_max``/``j_max`` tick after tick. Per such vehicle: the
        speed bounds (dynamic cap included) are widened to contain the continuation's
        speeds; the ``lp`` kinematic rows it violates are relaxed to it (it is being
        driven, and was verified); the current, partial segment, and every segment the
        continuation enters before ``t + commit_s``, keep the continuation's time (a short
        remainder cannot absorb any change of its time within the jerk limit); and the
        objective gets ``continuation_weight`` times the L1 distance to the continuation
        (a tie-break: the LP's many equally fast ways to spread a wait otherwise make the
        schedule jump from tick to tick). Only the ``lp`` formulation (direct path) uses
        the reference; the continuation is then always feasible for the held crossing
        order, up to the solvers' tolerances.
    """

    def __init__(self, roadmap, *, formulation="lp", smoother="paper",
                 formulation_options: dict | None = None, smoother_options: dict | None = None,
                 period_s: float = 1.0, footprint_radius_m: float = 0.6, margin_m: float = 0.1,
                 resolution_m: float = 0.1, follow_tile_m: float | None = 4.0,
                 a_max_mps2: float | None = 1.0, j_max_mps3: float | None = 2.0,
                 a_plan_mps2: float = 0.5, order_rule: str = "fcfs", max_wait_s: float = 600.0,
                 plane_check: bool = True, coordinate: bool = True,
                 continuation: bool = False, continuation_weight: float = 1e-3,
                 commit_s: float = 0.0):
        rm = getattr(roadmap, "roadmap", roadmap)
        if not isinstance(rm, Roadmap):
            raise ProblemError(f"expected a Roadmap, got {type(roadmap).__name__}", "roadmap")
        if not (math.isfinite(period_s) and period_s > 0):
            raise ProblemError(f"must be finite and > 0, got {period_s}", "period_s")
        self.roadmap = rm
        self.formulation = formulation
        self.smoother = smoother
        self.formulation_options = dict(formulation_options or {})
        self.smoother_options = dict(smoother_options or {})
        self.period_s = float(period_s)
        self.footprint_radius_m = float(footprint_radius_m)
        self.follow_tile_m = follow_tile_m
        self.proximity = lane_proximity(rm, 2 * footprint_radius_m + margin_m, resolution_m)
        self.a_max_mps2, self.j_max_mps3 = a_max_mps2, j_max_mps3
        self.a_plan_mps2 = float(a_plan_mps2)
        self.max_wait_s = float(max_wait_s)
        self.coordinate = bool(coordinate)
        self.plane_check = bool(plane_check)
        if order_rule not in ("fcfs", "heuristic"):
            raise ProblemError(f"expected 'fcfs' or 'heuristic', got {order_rule!r}",
                               "order_rule")
        self.order_rule = order_rule
        if not (math.isfinite(continuation_weight) and continuation_weight >= 0):
            raise ProblemError(f"must be finite and >= 0, got {continuation_weight}",
                               "continuation_weight")
        if not (math.isfinite(commit_s) and commit_s >= 0):
            raise ProblemError(f"must be finite and >= 0, got {commit_s}", "commit_s")
        self.continuation = bool(continuation)
        self.continuation_weight = float(continuation_weight)
        self.commit_s = float(commit_s)
        self.active: ActivePlan | None = None
        self.records: list[TickRecord] = []
        self._zone_key: tuple = ()
        self._zones = np.zeros((0, 6), dtype=int)
        self._last_tick_s = -math.inf

    # ---- public ----------------------------------------------------------------------------

    @classmethod
    def drivable(cls, roadmap, *, smoother_options: dict | None = None, **options) -> TMS:
        """The TMS whose plans stay within ``a_max``/``j_max`` tick after tick: ``lp`` with
        the kinematic rows, the ``spline`` smoother and ``continuation=True``. The spline
        gets a quarter of the period as its budget (``time_limit_s``, unless
        ``smoother_options`` sets one): from a disturbed state whose limits cannot be met
        its QP otherwise took up to 14 s in one tick. The budget is per smoothing call; a
        tick that tries another crossing order (or the retry from a = 0) smooths again.
        Other parameters as for :class:`TMS` (not ``formulation``, ``smoother``,
        ``formulation_options``, ``continuation``)."""
        tms = cls(roadmap, formulation="lp", smoother="spline",
                  formulation_options={"kinematic": True}, continuation=True,
                  smoother_options=smoother_options, **options)
        tms.smoother_options.setdefault("time_limit_s", 0.25 * tms.period_s)
        return tms

    def due(self, t_s: float) -> bool:
        """True when a period has passed since the last tick."""
        return t_s >= self._last_tick_s + self.period_s - 1e-9

    @property
    def tick_times_s(self) -> np.ndarray:
        """Wall-clock time of every recorded tick."""
        return np.array([r.total_s for r in self.records])

    def tick(self, t_s: float, states: Sequence[VehicleState]) -> TickRecord:
        """Re-plan from the current states; on success :attr:`active` is the new plan.

        Vehicles at the end of their itinerary are left out. On failure (infeasible, solver
        error, or a plan that fails verification) the previous plan stays active and the
        failure is recorded; nothing is raised.
        """
        t_start = time.perf_counter()
        self._last_tick_s = t_s
        states = [st for st in states if st.s_m < st.itinerary.length_m - 1e-6]
        if not states:
            self.active = None
            rec = TickRecord(t_s, True, 0, 0, 0.0, 0.0, 0.0, 0.0,
                             time.perf_counter() - t_start, "idle")
            self.records.append(rec)
            return rec
        t0 = time.perf_counter()
        zones = self._zones_for(states)
        t1 = time.perf_counter()
        try:
            problem, conflicts_key, s_now, reference = self._build(t_s, states, zones)
        except (ProblemError, InfeasibleError) as exc:
            return self._fail(t_s, states, t_start, t1 - t0, time.perf_counter() - t1, 0.0, exc)
        t2 = time.perf_counter()
        try:
            result = self._plan(problem, conflicts_key, reference)
        except (InfeasibleError, SolverError, ProblemError) as exc:
            return self._fail(t_s, states, t_start, t1 - t0, t2 - t1,
                              time.perf_counter() - t2, exc, problem)
        t3 = time.perf_counter()
        self.active = self._activate(t_s, states, problem, result, conflicts_key, s_now)
        sched = result.schedule
        step1 = sched.heuristic_time_s + sched.build_time_s + sched.solve_time_s
        cut = "; the smoother stopped at its time limit" \
            if result.extra.get("smoother_timed_out") else ""
        rec = TickRecord(t_s, True, problem.n_vehicles, problem.n_conflicts, t1 - t0, t2 - t1,
                         (t3 - t2) - result.smooth_time_s, result.smooth_time_s,
                         time.perf_counter() - t_start, result.status,
                         f"step 1 solver {1e3 * step1:.2f} ms{cut}")
        self.records.append(rec)
        return rec

    # ---- internals -------------------------------------------------------------------------

    def _fail(self, t_s, states, t_start, zones_s, build_s, solve_s, exc, problem=None):
        n_c = problem.n_conflicts if problem is not None else 0
        rec = TickRecord(t_s, False, len(states), n_c, zones_s, build_s, solve_s, 0.0,
                         time.perf_counter() - t_start, "failed",
                         f"{type(exc).__name__}: {exc}; keeping the previous plan")
        self.records.append(rec)
        return rec

    def _zones_for(self, states) -> np.ndarray:
        key = tuple((st.id, id(st.itinerary)) for st in states)
        if key != self._zone_key:
            its = [st.itinerary for st in states]
            self._zones = (zone_table(its, self.roadmap, self.proximity,
                                      follow_tile_m=self.follow_tile_m)
                           if self.coordinate else np.zeros((0, 6), dtype=int))
            self._zone_key = key
            self._zone_its = its  # keep the objects alive: the key holds their ids
        return self._zones

    def _build(self, t_s, states, zones):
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
                  and b[k0 + 1] - s < _MERGE_S * max(float(st.v_mps), 0.0)):
                # A remainder the vehicle leaves within _MERGE_S: a first piece that short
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
            reach = np.sqrt(v0 * v0 + 2 * self.a_plan_mps2 * run)
            cap = 0.5 * (reach[:-1] + reach[1:])
            drive = d < 0
            vmax = np.where(drive, np.minimum(vmax, np.maximum(cap, vmin)), vmax)
            a0 = float(st.a_mps2)
            if v0 < 1e-3 and a0 < 0:  # at rest a vehicle cannot be braking
                a0 = 0.0
            vehicles.append(Vehicle(st.id, lengths, vmin, vmax, release_time_s=t_s, v0_mps=v0,
                                    a0_mps2=a0, a_max_mps2=self.a_max_mps2,
                                    j_max_mps3=self.j_max_mps3))
            ps, px, py = it.polyline
            j = int(np.searchsorted(ps, s, side="right"))
            p_now = it.point(s)
            sg = np.concatenate(([0.0], ps[j:] - s))
            sg[-1] = run[-1]
            paths[st.id] = PathGeometry(_ro(sg), _ro(np.concatenate(([p_now[0]], px[j:]))),
                                        _ro(np.concatenate(([p_now[1]], py[j:]))))
            rem.append(s)
        conflicts, key = self._map_zones(ids, states, zones, k0s, np.array(rem))
        geometry = Geometry(self.footprint_radius_m, paths) \
            if self.coordinate and self.plane_check else None
        refs = self._continuation(t_s, states, vehicles, np.array(rem)) \
            if self.continuation else None
        if refs is not None:
            vehicles = [v if r is None else dataclasses.replace(
                v, v_min_mps=np.minimum(v.v_min_mps, 1.0 / r[0]),
                v_max_mps=np.maximum(v.v_max_mps, 1.0 / r[0])) for v, r in zip(vehicles, refs)]
        problem = Problem(tuple(vehicles), tuple(conflicts), 0.0, geometry)
        reference = None
        if refs is not None and any(r is not None for r in refs):
            x_ref = np.concatenate([np.full(v.n_segments, np.nan) if r is None else r[0]
                                    for v, r in zip(vehicles, refs)])
            fixed = np.concatenate([np.zeros(v.n_segments, dtype=bool) if r is None else r[1]
                                    for v, r in zip(vehicles, refs)])
            reference = (x_ref, fixed)
        return problem, key, np.array(rem), reference

    def _continuation(self, t_s, states, vehicles, s_now):
        """Per vehicle, ``(x̂, fixed)`` of the active plan's continuation, or ``None``.

        ``x̂`` are the inverse speeds that keep the active plan's segment entry times on the
        new segments (the partial first one from ``t_s``), ``fixed`` marks the segments the
        plan enters before ``t_s + commit_s`` (the first one always). ``None`` for a vehicle
        that the plan does not know (or under another itinerary), that is off its plan
        (delayed: position or speed not the plan's), or whose continuation leaves the
        bounds of a dwell segment (a dwell is never shortened).
        """
        act = self.active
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
        return _ro(x), _ro(fixed)

    def _map_zones(self, ids, states, zones, k0s, s_now):
        if zones.size == 0:
            return [], []
        a, b, fa, la, fb, lb = zones.T
        ka, kb = k0s[a], k0s[b]
        keep = (la >= ka) & (lb >= kb)  # zones a vehicle has passed are dropped
        a, b, fa, la, fb, lb, ka, kb = (x[keep] for x in (a, b, fa, la, fb, lb, ka, kb))
        ina, inb = fa <= ka, fb <= kb
        nfa, nla = np.maximum(fa - ka, 0), la - ka
        nfb, nlb = np.maximum(fb - kb, 0), lb - kb
        both = np.flatnonzero(ina & inb)
        drop = np.zeros(a.size, dtype=bool)
        if both.size:
            prev = self.active.order if self.active is not None else {}
            for r in both.tolist():
                ia, ib = int(a[r]), int(b[r])
                key = (ids[ia], ids[ib], id(states[ia].itinerary), id(states[ib].itinerary),
                       int(fa[r]), int(fb[r]))
                first = prev.get(key)
                if first is None:  # the one closer to leaving the zone keeps precedence
                    left_a = states[ia].itinerary.bounds_m[la[r] + 1] - s_now[ia]
                    left_b = states[ib].itinerary.bounds_m[lb[r] + 1] - s_now[ib]
                    first = ids[ia] if left_a <= left_b else ids[ib]
                if first == ids[ia]:
                    drop[r], nfb[r] = nlb[r] < 1, 1
                else:
                    drop[r], nfa[r] = nla[r] < 1, 1
        keep = ~drop
        rows = zip(a[keep].tolist(), b[keep].tolist(), nfa[keep].tolist(), nla[keep].tolist(),
                   nfb[keep].tolist(), nlb[keep].tolist(), fa[keep].tolist(), fb[keep].tolist())
        its = [id(st.itinerary) for st in states]
        conflicts, keys = [], []
        for ia, ib, f0, l0, f1, l1, ga, gb in rows:
            conflicts.append(_conflict((ids[ia], ids[ib]), ((f0, l0), (f1, l1))))
            keys.append((ids[ia], ids[ib], its[ia], its[ib], ga, gb))
        return conflicts, keys

    def _plan(self, problem: Problem, keys: Sequence = (), reference=None) -> Plan:
        """Plan ``problem``; ``keys`` name its zones across ticks (see :meth:`_held_order`),
        ``reference`` is ``(x̂, fixed)`` of the continuation (see :meth:`_continuation`)."""
        try:
            return self._plan_once(problem, keys, reference)
        except SolverError:
            if not any(v.a0_mps2 for v in problem.vehicles):
                raise
            # A disturbance can leave (v, a) that the smoother cannot leave with v ≥ 0 (e.g.
            # braking hard at low speed): retry from a = 0 (the speed stays continuous).
            calm = Problem(tuple(dataclasses.replace(v, a0_mps2=0.0) for v in problem.vehicles),
                           problem.conflicts, problem.clearance_time_s, problem.geometry)
            out = self._plan_once(calm, keys, reference)
            return out.with_(extra={**out.extra, "a0_reset": True})

    def _plan_once(self, problem: Problem, keys: Sequence = (), reference=None) -> Plan:
        from .api import plan, smooth

        fopts = self._formulation_options()
        kw = {"formulation_options": fopts, "smoother_options": self.smoother_options}
        direct = self.formulation == "lp" and set(fopts) <= _LP_DIRECT
        ref = {} if reference is None else {"reference": reference[0], "fixed": reference[1],
                                            "reference_weight": self.continuation_weight}
        # Candidate orders, checked by a cheap LP first: an infeasible order would cost the
        # formulation's infeasibility diagnosis (seconds on large problems). Without conflicts
        # there is only the empty order, tried here when the direct LP has a reference (it
        # reaches no other path).
        if problem.n_conflicts:
            orders = self._candidate_orders(problem, keys)
        else:
            orders = [np.empty(0, dtype=int)] if direct and ref else []
        for order in orders:
            if direct:  # one LP solve serves as feasibility test and as Step 1
                schedule = _order_schedule(problem, order, fopts, **ref)
                if schedule is None:
                    continue
                try:
                    return smooth(schedule, self.smoother, **self.smoother_options)
                except SolverError:
                    continue
            if _order_feasible(problem, order):
                try:
                    return plan(problem, self.formulation, self.smoother, order=order,
                                fallback=False, **kw)
                except (InfeasibleError, SolverError):
                    continue
        if problem.n_conflicts:
            # Neither rule gives a feasible order (e.g. a precedence cycle after a new
            # assignment): let the exact MILP look for one within part of the period.
            from .api import solve

            why = "it found none within its time limit"
            try:
                exact = solve(problem, "milp", fallback=False,
                              time_limit_s=max(0.5 * self.period_s, 0.05),
                              kinematic=bool(fopts.get("kinematic", False)))
            except InfeasibleError:
                exact, why = None, "it proves that none exists"
            except SolverError as exc:
                exact, why = None, f"it failed ({exc})"
            if exact is not None and exact.ok:
                try:
                    return smooth(exact, self.smoother, **self.smoother_options)
                except SolverError:
                    why = "its schedule could not be smoothed"
            if self.formulation == "lp":
                # lp would only retry the heuristic's order, and its infeasibility diagnosis
                # (an IIS by deletion) costs seconds: fail fast, the previous plan stays.
                raise InfeasibleError(
                    "neither FCFS nor the precedence heuristic gives a feasible crossing "
                    f"order, and the MILP was asked for one: {why}",
                    vehicles=problem.vehicle_ids)
        return plan(problem, self.formulation, self.smoother, **kw)

    def _formulation_options(self) -> dict:
        """The formulation's options, with the TMS's default for ``lp`` and ``milp``: no
        kinematic rows unless asked for (without the continuation they fail in the loop: on
        the 30-AGV jam almost every tick ended ``limits_exceeded``, with a 248 ms median;
        see :meth:`drivable`)."""
        if self.formulation in ("lp", "milp") and "kinematic" not in self.formulation_options:
            return {**self.formulation_options, "kinematic": False}
        return self.formulation_options

    def _candidate_orders(self, problem: Problem, keys: Sequence):
        """Crossing orders to try, best guess first; each built only when the one before
        it failed (the heuristic costs milliseconds on thousands of zones)."""
        fcfs = fcfs_order(problem) if self.order_rule == "fcfs" else None
        if fcfs is not None:
            yield fcfs
        held = self._held_order(problem, keys, fcfs)
        if held is not None:
            yield held
        try:
            yield heuristic_order(problem)
        except InfeasibleError:
            return

    def _held_order(self, problem: Problem, keys: Sequence,
                    base: np.ndarray | None) -> np.ndarray | None:
        """The previous plan's order on the zones it knew, ``base`` (FCFS) on new ones.

        After a new assignment FCFS can contradict itself across the encounters of a long
        itinerary; the previous plan's order was feasible and the vehicles have been
        executing it, so holding it is the natural receding-horizon guess. A vehicle
        inside a zone still goes first. ``keys`` are the zones' identities across ticks (one
        per conflict, from :meth:`_build`). ``None`` when there is nothing to hold.
        """
        if self.active is None or not self.active.order or not keys:
            return None
        if base is None:
            base = fcfs_order(problem)
        ids = problem.vehicle_ids
        index = {v: i for i, v in enumerate(ids)}
        prev = self.active.order
        held = np.array([index.get(prev.get(k), -1) for k in keys], dtype=int)
        veh = problem.conflict_vehicles
        ok = (held >= 0) & ((held == veh[:, 0]) | (held == veh[:, 1]))
        ok &= ~_inside(problem)[1]  # the forced order stays
        if not ok.any():
            return None
        out = base.copy()
        out[ok] = held[ok]
        return None if np.array_equal(out, base) else out

    def _activate(self, t_s, states, problem, result, keys, s_now) -> ActivePlan:
        sched = result.schedule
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
        return ActivePlan(
            result, t_s, ids, tuple(st.itinerary for st in states),
            _ro(np.asarray(s_now, dtype=float)), _ro(rows), _ro(exit_first),
            _ro(entry_second), order)
