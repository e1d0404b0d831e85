"""Scenarios: vehicles with start and goal places on a roadmap, turned into a :class:`Problem`.

``Scenario(roadmap, vehicles=[(id, start, goal), ...], ...).to_problem()`` routes every
vehicle (shortest lane path; by default avoiding the lanes that pass other vehicles' goals,
so that the task set stays well formed where it can), cuts the routes into segments with
curvature speed limits, finds the conflict zones and fills the problem's ``geometry`` block.

Factories: :func:`warehouse_jam` (the paper's stress test: one vehicle per aisle, 30 by
default), :func:`random_tasks` and :func:`make_scenario`, the single entry point of the CLI.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property

import numpy as np

from ..errors import InfeasibleError, ProblemError
from ..problem import Geometry, PathGeometry, Problem, Vehicle
from .conflicts import LaneProximity, find_conflicts, lane_proximity
from .roadmap import Roadmap
from .routing import Route, SegmentedPath, segment_route, shortest_route
from .warehouse import Warehouse, WarehouseParams, build_warehouse

__all__ = ["KINDS", "START_CHECK_M", "Scenario", "make_scenario", "random_tasks",
           "warehouse_jam"]

KINDS = ("jam", "random")
# random_tasks checks a new vehicle's zones against the kept vehicles that start this close
# (two starts in one zone are at most a zone's extent apart: corridor tiles of 4 m, aisle
# zones up to about 17 m on the 300-aisle warehouse; the final check catches the rest).
START_CHECK_M = 40.0


@dataclass(frozen=True, eq=False)
class Scenario:
    """Vehicles with tasks on a roadmap, and the vehicle and discretisation parameters.

    Parameters
    ----------
    roadmap
        The map (a :class:`Warehouse` is accepted too; its roadmap is used).
    vehicles
        ``(id, start, goal)`` per vehicle; start and goal are location names or node ids.
    footprint_radius_m, margin_m
        Vehicles are discs of this radius; zones keep ``2 r + margin`` between centres.
    segment_length_m
        Target segment length (segments of one path all have the same length).
    v_max_mps, v_min_mps, a_lat_max_mps2
        Speed bounds; on a segment ``v_max = min(v_max_mps, sqrt(a_lat_max / max|κ|))``.
    a_max_mps2, j_max_mps3
        Drivability limits written to every vehicle (``None``: none).
    clearance_time_s
        The problem's clearance time between zone occupancies.
    release_times_s
        One release time per vehicle (default: all 0).
    avoid_goals
        Route every vehicle around lanes passing other vehicles' goals when possible.
    resolution_m
        Lane sampling step of the conflict detection (its conservatism is about 2 h).
    geometry_tolerance_m
        Max distance of the geometry polyline from the clothoids.
    follow_tile_m
        Length of the zones that tile a stretch two vehicles share in the same direction (so
        one may follow the other); ``None``: the whole stretch is one zone, as in the paper.
    follow_zones
        ``"place"`` (default): a tile is a piece of one lane and one zone shared by every
        vehicle that drives it (k occupancies); ``"pair"``: a two-vehicle zone per tile of
        every pair's shared stretch (the zone count grows with the pairs).
    """

    roadmap: Roadmap
    vehicles: tuple[tuple[str, str, str], ...]
    footprint_radius_m: float = 0.6
    margin_m: float = 0.1
    segment_length_m: float = 1.0
    v_max_mps: float = 1.5
    v_min_mps: float = 0.02
    a_lat_max_mps2: float = 0.5
    a_max_mps2: float | None = 1.0
    j_max_mps3: float | None = 2.0
    clearance_time_s: float = 0.0
    release_times_s: tuple[float, ...] | None = None
    avoid_goals: bool = True
    resolution_m: float = 0.1
    geometry_tolerance_m: float = 1e-3
    follow_tile_m: float | None = 4.0
    follow_zones: str = "place"
    warehouse: Warehouse | None = field(default=None, repr=False)

    def __post_init__(self):
        if isinstance(self.roadmap, Warehouse):
            object.__setattr__(self, "warehouse", self.roadmap)
            object.__setattr__(self, "roadmap", self.roadmap.roadmap)
        if not isinstance(self.roadmap, Roadmap):
            raise ProblemError(f"expected a Roadmap, got {type(self.roadmap).__name__}",
                               "roadmap")
        for name in ("footprint_radius_m", "segment_length_m", "v_max_mps", "v_min_mps",
                     "a_lat_max_mps2", "resolution_m", "geometry_tolerance_m"):
            _positive(getattr(self, name), name)
        for name in ("margin_m", "clearance_time_s"):
            _positive(getattr(self, name), name, allow_zero=True)
        for name in ("a_max_mps2", "j_max_mps3", "follow_tile_m"):
            if getattr(self, name) is not None:
                _positive(getattr(self, name), name)
        if self.follow_zones not in ("place", "pair"):
            raise ProblemError(f"expected 'place' or 'pair', got {self.follow_zones!r}",
                               "follow_zones")
        if self.v_min_mps > self.v_max_mps:
            raise ProblemError(f"exceeds v_max_mps ({self.v_max_mps})", "v_min_mps")
        vehicles = tuple(tuple(v) for v in self.vehicles)
        if not vehicles:
            raise ProblemError("a scenario needs at least one vehicle", "vehicles")
        seen: dict[str, int] = {}
        for i, v in enumerate(vehicles):
            if len(v) != 3:
                raise ProblemError("expected (id, start, goal)", f"vehicles[{i}]")
            vid, start, goal = v
            if not isinstance(vid, str) or not vid:
                raise ProblemError("must be a non-empty string", f"vehicles[{i}].id")
            if vid in seen:
                raise ProblemError(f"duplicate vehicle id {vid!r} (also vehicles[{seen[vid]}])",
                                   f"vehicles[{i}].id")
            seen[vid] = i
            for key, place in (("start", start), ("goal", goal)):
                try:
                    self.roadmap.resolve(place)
                except (KeyError, TypeError):
                    raise ProblemError(f"unknown location or node {place!r}",
                                       f"vehicles[{i}].{key}") from None
        object.__setattr__(self, "vehicles", vehicles)
        if self.release_times_s is not None:
            rel = tuple(float(t) for t in self.release_times_s)
            if len(rel) != len(vehicles):
                raise ProblemError(f"expected {len(vehicles)} release times, got {len(rel)}",
                                   "release_times_s")
            for i, t in enumerate(rel):
                if not math.isfinite(t):
                    raise ProblemError(f"must be finite, got {t}", f"release_times_s[{i}]")
            object.__setattr__(self, "release_times_s", rel)

    # ---- derived ---------------------------------------------------------------------------

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(v[0] for v in self.vehicles)

    @property
    def clearance_m(self) -> float:
        """Minimum distance between two vehicles' centres: ``2 r + margin``."""
        return 2 * self.footprint_radius_m + self.margin_m

    @property
    def proximity(self) -> LaneProximity:
        return lane_proximity(self.roadmap, self.clearance_m, self.resolution_m)

    @cached_property
    def routes(self) -> tuple[Route, ...]:
        """Every vehicle's route (errors name the vehicle's ``vehicles[i].goal``)."""
        rm = self.roadmap
        blocked_by: list[np.ndarray] = []
        count = np.zeros(len(rm.lanes), dtype=int)
        if self.avoid_goals and len(self.vehicles) > 1:
            prox = self.proximity
            for _, _, goal in self.vehicles:
                near = np.unique(np.concatenate(
                    [prox.lanes_near_node(rm.node_index[n]) for n in rm.resolve(goal)]))
                blocked_by.append(near)
                count[near] += 1
        routes = []
        for i, (_, start, goal) in enumerate(self.vehicles):
            avoid = None
            if blocked_by:
                mine = count.copy()
                mine[blocked_by[i]] -= 1
                avoid = set(np.flatnonzero(mine > 0).tolist())
            try:
                try:
                    route = shortest_route(rm, start, goal, avoid_lanes=avoid)
                except ProblemError:
                    if not avoid:
                        raise
                    route = shortest_route(rm, start, goal)  # the goal check will decide
            except ProblemError as exc:
                raise ProblemError(exc.reason, f"vehicles[{i}].{exc.path or 'goal'}") from None
            routes.append(route)
        return tuple(routes)

    @cached_property
    def paths(self) -> tuple[SegmentedPath, ...]:
        return tuple(
            segment_route(
                self.roadmap, r,
                segment_length_m=self.segment_length_m, v_max_mps=self.v_max_mps,
                v_min_mps=self.v_min_mps, a_lat_max_mps2=self.a_lat_max_mps2,
                geometry_tolerance_m=self.geometry_tolerance_m,
            )
            for r in self.routes
        )

    def conflicts(self):
        """The conflict zones (see :func:`~traffic_opt.geometry.conflicts.find_conflicts`)."""
        return find_conflicts(self.paths, self.ids, self.proximity, self.roadmap,
                              follow_tile_m=self.follow_tile_m, follow_zones=self.follow_zones)

    def to_problem(self) -> Problem:
        """The scheduling problem, with its ``geometry`` block.

        Raises
        ------
        ProblemError
            For an unreachable goal (naming the vehicle).
        InfeasibleError
            If the task set is not well formed (a goal on another vehicle's path, two
            vehicles starting in the same zone).
        """
        return self.assemble(self.conflicts())

    def assemble(self, conflicts) -> Problem:
        """The problem from the (cached) paths and the given conflict zones."""
        paths = self.paths
        rel = self.release_times_s or (0.0,) * len(paths)
        vehicles = tuple(
            Vehicle(vid, p.length_m, p.v_min_mps, p.v_max_mps, release_time_s=t,
                    a_max_mps2=self.a_max_mps2, j_max_mps3=self.j_max_mps3,
                    stop_boundaries=p.stop_boundaries)
            for vid, p, t in zip(self.ids, paths, rel)
        )
        geometry = Geometry(
            self.footprint_radius_m,
            {vid: PathGeometry(p.s_m, p.x_m, p.y_m) for vid, p in zip(self.ids, paths)},
        )
        return Problem(vehicles, conflicts, self.clearance_time_s, geometry)

    def __repr__(self) -> str:
        return f"Scenario({len(self.vehicles)} vehicles on {self.roadmap!r})"


def _positive(value, name: str, *, allow_zero: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ProblemError(f"expected a number, got {value!r}", name)
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise ProblemError(f"must be finite and {'>=' if allow_zero else '>'} 0, got {value}",
                           name)


# --------------------------------------------------------------------------------------------
# Factories
# --------------------------------------------------------------------------------------------

_WAREHOUSE_KEYS = {f.name for f in fields(WarehouseParams)}
_SCENARIO_KEYS = {f.name for f in fields(Scenario)} - {"roadmap", "vehicles", "warehouse"}


def _split(params: dict, extra: Sequence[str] = ()) -> tuple[dict, dict, dict]:
    wh, sc, ex = {}, {}, {}
    for key, value in params.items():
        if key in _WAREHOUSE_KEYS:
            wh[key] = value
        elif key in _SCENARIO_KEYS:
            sc[key] = value
        elif key in extra:
            ex[key] = value
        else:
            raise ProblemError(
                "unknown scenario parameter (expected a warehouse parameter "
                f"{sorted(_WAREHOUSE_KEYS)}, a scenario parameter {sorted(_SCENARIO_KEYS)}"
                + (f" or one of {sorted(extra)}" if extra else "") + ")",
                key,
            )
    return wh, sc, ex


def _count(n_agvs, name: str = "n_agvs") -> int:
    if isinstance(n_agvs, bool) or not isinstance(n_agvs, (int, np.integer)) or n_agvs < 1:
        raise ProblemError(f"expected an integer >= 1, got {n_agvs!r}", name)
    return int(n_agvs)


def warehouse_jam(n_agvs: int = 30, *, shift: int | None = None, group: int | None = None,
                  **params) -> Scenario:
    """The paper's stress scenario: one vehicle per aisle, each to a distinct endpoint.

    Vehicle ``i`` starts at slot 1 of its aisle and goes to slot 0 (the south slot) of the
    aisle ``shift`` places on (``σ(i) = i + shift mod n``; default ``n // 2``, half the fleet
    away). Since every aisle's slot 0 is some vehicle's goal, no vehicle may leave its aisle
    south or drive south through another aisle to its end: all leave north, merge into and
    share the north corridor (half eastbound, half westbound, crossing at the aisle ends),
    and drive south into their goal aisle, head-on against that aisle's own vehicle, which
    starts inside that zone and therefore goes first. No goal lies on another path (paths
    do pass other vehicles' starts, which the zones express).

    With ``group = G`` the fleet is cut into consecutive groups of ``G`` vehicles and the
    shift applies within each group (default ``shift = G // 2``): ``warehouse_jam(300,
    group=30)`` is ten copies of the paper's jam side by side on a 300-aisle warehouse (their
    paths stay within their own 30 aisles, so the copies do not share zones).

    ``params`` are warehouse parameters (``n_aisles`` defaults to ``max(30, n_agvs)``) and
    scenario parameters.
    """
    n = _count(n_agvs)
    g = n if group is None else _count(group, "group")
    if n % g:
        raise ProblemError(f"must divide n_agvs = {n}, got {g}", "group")
    if shift is None:
        shift = g // 2
    if isinstance(shift, bool) or not isinstance(shift, (int, np.integer)) or \
            not (g == 1 or 0 < shift % g):
        raise ProblemError(f"expected an integer that is not a multiple of the group size "
                           f"{g}, got {shift!r}", "shift")
    wh, sc, _ = _split(params)
    wh.setdefault("n_aisles", max(30, n))
    wh.setdefault("end_connectors", True)
    w = build_warehouse(**wh)
    p = w.params
    if n > p.n_aisles:
        raise ProblemError(f"{n} vehicles need at least as many aisles (n_aisles = "
                           f"{p.n_aisles})", "n_agvs")
    if p.locations_per_aisle < 2:
        raise ProblemError("the jam needs at least 2 locations per aisle", "locations_per_aisle")
    if not p.end_connectors:
        raise ProblemError("the jam needs the end connectors", "end_connectors")
    aisles = np.round(np.linspace(0, p.n_aisles - 1, n)).astype(int) if n > 1 else np.array([0])
    vehicles = [
        (f"agv{i}", w.slot(int(aisles[i]), 1),
         w.slot(int(aisles[i - i % g + (i % g + shift) % g]), 0))
        for i in range(n)
    ]
    if g == 1:  # a lone vehicle per group drives to the other slot of its own aisle
        vehicles = [(f"agv{i}", w.slot(int(a), 1), w.slot(int(a), 0))
                    for i, a in enumerate(aisles)]
    return Scenario(w, tuple(vehicles), **sc)


def random_tasks(n_agvs: int, seed: int = 0, *, max_attempts: int | None = None,
                 roadmap: Roadmap | None = None, **params) -> Scenario:
    """Random tasks between distinct storage locations and gates (of ``roadmap``, if given:
    between its locations, e.g. an imported layout's stations; its nodes if it has none).

    Tasks are drawn one by one and kept when their endpoints are distinct from (and farther
    than two clearances from) the kept ones, a route exists that avoids the kept goals, the
    new goal lies on no kept path, and the conflict detection accepts the new vehicle with
    the kept ones whose starts lie within :data:`START_CHECK_M` of its start (it would
    otherwise start inside a zone with one of them; only these few paths are checked, so a
    draw costs the same at 300 vehicles as at 30). A final check of the whole set drops
    any vehicle the conflict detection still rejects and draws again (rare: the whole set
    routes each vehicle around all goals, not only the earlier ones).

    Raises
    ------
    ProblemError
        Naming ``n_agvs`` when that many tasks cannot be placed.
    """
    n = _count(n_agvs)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ProblemError(f"expected an integer, got {seed!r}", "seed")
    wh, sc, _ = _split(params)
    if roadmap is None:
        w = build_warehouse(**wh)
        pool = list(w.storage) + list(w.gates)
    else:
        if isinstance(roadmap, Warehouse):
            roadmap = roadmap.roadmap
        if not isinstance(roadmap, Roadmap):
            raise ProblemError(f"expected a Roadmap, got {type(roadmap).__name__}", "roadmap")
        if wh:
            raise ProblemError("warehouse parameters do not apply to a given roadmap",
                               sorted(wh)[0])
        w = roadmap
        pool = list(roadmap.locations) or [n.id for n in roadmap.nodes]
        if len(pool) < 2:
            raise ProblemError("a roadmap with fewer than two places has no tasks", "roadmap")
    proto = Scenario(w, (("probe", pool[0], pool[-1]),), **sc)
    rm, prox, clear = proto.roadmap, proto.proximity, proto.clearance_m
    xy = np.array([rm.position(q) for q in pool])
    near = [np.unique(np.concatenate([prox.lanes_near_node(rm.node_index[m])
                                      for m in rm.resolve(q)])) for q in pool]
    rng = np.random.default_rng(int(seed))
    attempts = max_attempts if max_attempts is not None else 200 * n + 1000
    kept: list[tuple[int, int, Route]] = []
    goal_count = np.zeros(len(rm.lanes), dtype=int)
    on_paths = np.zeros(len(rm.lanes), dtype=bool)
    used = np.zeros(len(pool), dtype=bool)

    def rebuild():
        goal_count[:] = 0
        on_paths[:] = False
        used[:] = False
        for s, g, r in kept:
            goal_count[near[g]] += 1
            on_paths[r.lanes] = True
            used[[s, g]] = True

    seg = {k: getattr(proto, k) for k in ("segment_length_m", "v_max_mps", "v_min_mps",
                                           "a_lat_max_mps2", "geometry_tolerance_m")}
    zones = {"follow_tile_m": proto.follow_tile_m, "follow_zones": proto.follow_zones}
    kept_paths: list[SegmentedPath] = []

    def starts_clear(s: int, route: Route) -> tuple[bool, SegmentedPath]:
        """Whether the new vehicle shares no start zone with a nearby kept one (and isn't
        parked on its path, or it on the new one's): the zones of those few paths only."""
        path = segment_route(rm, route, **seg)
        close = [k for k, (ks, _, _) in enumerate(kept)
                 if np.hypot(*(xy[ks] - xy[s])) < START_CHECK_M]
        if not close:
            return True, path
        ids = tuple(f"k{k}" for k in close) + ("new",)
        try:
            find_conflicts(tuple(kept_paths[k] for k in close) + (path,), ids, prox, rm,
                           **zones)
        except InfeasibleError as exc:
            return "new" not in exc.vehicles, path  # kept pairs: the final check decides
        return True, path

    for _ in range(attempts):
        if len(kept) == n:
            scenario = Scenario(w, tuple((f"agv{k}", pool[s], pool[g])
                                         for k, (s, g, _) in enumerate(kept)), **sc)
            try:
                scenario.to_problem()
                return scenario
            except InfeasibleError as exc:
                drop = max(int(v[3:]) for v in exc.vehicles)
                kept.pop(drop)
                kept_paths.pop(drop)
                rebuild()
                continue
        s, g = (int(v) for v in rng.choice(len(pool), 2, replace=False))
        if used[s] or used[g]:
            continue
        taken = np.flatnonzero(used)
        if taken.size and np.min(np.hypot(*(xy[taken][:, None, :] - xy[[s, g]][None]).T)) \
                < 2 * clear:
            continue
        if np.any(on_paths[near[g]]):
            continue
        avoid = set(np.flatnonzero(goal_count > 0).tolist())
        try:
            route = shortest_route(rm, pool[s], pool[g], avoid_lanes=avoid)
        except ProblemError:
            continue
        ok, path = starts_clear(s, route)
        if not ok:
            continue
        kept.append((s, g, route))
        kept_paths.append(path)
        goal_count[near[g]] += 1
        on_paths[route.lanes] = True
        used[[s, g]] = True
    raise ProblemError(f"could not place {n} well-formed random tasks in {attempts} draws "
                       f"(placed {len(kept)}); use fewer vehicles or a larger warehouse",
                       "n_agvs")


def make_scenario(kind: str, n_agvs: int, seed: int = 0, **params) -> Scenario:
    """The one factory behind ``python -m traffic_opt scenario``.

    Parameters
    ----------
    kind
        ``"jam"`` (:func:`warehouse_jam`; ``seed`` is unused) or ``"random"``
        (:func:`random_tasks`).
    n_agvs
        Number of vehicles.
    params
        Warehouse parameters (:class:`WarehouseParams`) and scenario parameters
        (:class:`Scenario`), e.g. ``n_aisles=40, footprint_radius_m=0.5``; for
        ``"random"``, ``roadmap=`` draws the tasks between that roadmap's locations (an
        imported layout) instead of a warehouse's.

    Raises
    ------
    ProblemError
        Naming the bad parameter (``kind``, ``n_agvs``, ``seed`` or a keyword).
    """
    if kind == "jam":
        if "roadmap" in params:
            raise ProblemError("the jam builds its own warehouse; draw tasks on a given "
                               "roadmap with kind 'random'", "roadmap")
        _count(n_agvs)
        return warehouse_jam(n_agvs, **params)
    if kind == "random":
        return random_tasks(n_agvs, seed, **params)
    raise ProblemError(f"unknown scenario kind {kind!r}, expected one of {KINDS}", "kind")
