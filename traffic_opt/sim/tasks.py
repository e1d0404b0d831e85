"""Pallet-moving tasks, the mission layout (loading gates, home docks) and the task assigner.

Layout. Tasks run between *loading gates* and storage locations (the paper's §V-1: pallets
moved around the warehouse). Every vehicle has a *home dock*: a gate of its own, where it
starts and to which it returns when it has nothing to do. Docks are dead-end spurs off the
south corridor, so a parked vehicle blocks no one (the only places a vehicle may stay for
good; every itinerary ends at its vehicle's home). :func:`mission_layout` builds a warehouse
with ``n_loading_gates + n_homes`` gates and splits them.

Assignment. :class:`NearestIdleAssigner` is the simple high-level planner: tasks in order of
release, each to the idle vehicle nearest (by lane distance) to its pickup. Any object with
the same ``assign(pending, idle, t_s)`` method can replace it: the TMS does not depend on it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np

from ..errors import ProblemError
from ..geometry.routing import Route, route_graph, segment_route, shortest_route
from ..geometry.warehouse import Warehouse, build_warehouse
from ..tms import Itinerary

__all__ = ["IdleVehicle", "MissionLayout", "NearestIdleAssigner", "Task", "make_tasks",
           "mission_layout", "task_itinerary"]


@dataclass(frozen=True)
class Task:
    """Move one pallet from ``pickup`` to ``drop`` (location names), released at ``release_s``."""

    id: str
    pickup: str
    drop: str
    release_s: float = 0.0
    load_s: float = 5.0
    unload_s: float = 5.0


@dataclass(frozen=True, eq=False)
class MissionLayout:
    """A warehouse with its loading gates and the home docks of the vehicles."""

    warehouse: Warehouse
    loading_gates: tuple[str, ...]
    homes: tuple[str, ...]

    @property
    def roadmap(self):
        return self.warehouse.roadmap


def mission_layout(n_homes: int = 10, *, n_aisles: int = 10, n_loading_gates: int = 4,
                   **warehouse_params) -> MissionLayout:
    """A warehouse with ``n_loading_gates`` loading gates and ``n_homes`` home docks.

    Loading gates are spread evenly among all gates; homes are the others, the ones nearest
    the middle of the wall first (vehicle ``k`` gets ``homes[k]``).
    """
    if n_homes < 1 or n_loading_gates < 1:
        raise ProblemError("need at least one home and one loading gate", "n_homes")
    n = n_homes + n_loading_gates
    w = build_warehouse(n_aisles=n_aisles, n_gates=n, **warehouse_params)
    load_idx = set(np.round(np.linspace(0, n - 1, n_loading_gates + 2)[1:-1]).astype(int)
                   .tolist())
    while len(load_idx) < n_loading_gates:  # tiny counts: fill from the left
        load_idx.add(min(set(range(n)) - load_idx))
    gates = w.gates
    loading = tuple(gates[k] for k in sorted(load_idx))
    others = [k for k in range(n) if k not in load_idx]
    others.sort(key=lambda k: abs(k - (n - 1) / 2))
    return MissionLayout(w, loading, tuple(gates[k] for k in others))


def make_tasks(layout: MissionLayout, n_pallets: int = 10, seed: int = 0, *,
               load_s: float = 5.0, unload_s: float = 5.0, inbound_share: float = 0.5,
               release_spread_s: float = 0.0) -> tuple[Task, ...]:
    """``n_pallets`` seeded tasks: inbound (gate → storage) or outbound (storage → gate).

    Storage locations are distinct across tasks; gates are drawn among the loading gates.
    ``release_spread_s`` spreads the release times uniformly (0: all at once).
    """
    storage = layout.warehouse.storage
    if n_pallets > len(storage):
        raise ProblemError(f"only {len(storage)} storage locations", "n_pallets")
    rng = np.random.default_rng(seed)
    slots = rng.choice(len(storage), n_pallets, replace=False)
    gates = rng.choice(len(layout.loading_gates), n_pallets)
    inbound = rng.random(n_pallets) < inbound_share
    rel = np.sort(rng.uniform(0, release_spread_s, n_pallets)) if release_spread_s else \
        np.zeros(n_pallets)
    out = []
    for k in range(n_pallets):
        s, g = storage[int(slots[k])], layout.loading_gates[int(gates[k])]
        pick, drop = (g, s) if inbound[k] else (s, g)
        out.append(Task(f"p{k}", pick, drop, float(rel[k]), load_s, unload_s))
    return tuple(out)


@dataclass(frozen=True)
class IdleVehicle:
    """An assignable vehicle: where its next route would start, and how far away that is."""

    id: str
    place: str  # a location name or node id
    extra_m: float = 0.0  # distance still to drive to reach ``place``


class NearestIdleAssigner:
    """Tasks in release order, each to the idle vehicle nearest its pickup by lane distance.

    Parameters
    ----------
    roadmap
        The map (distances are shortest lane paths, networkx Dijkstra on the routing graph).
    """

    def __init__(self, roadmap):
        self.roadmap = getattr(roadmap, "roadmap", roadmap)
        self._cache: dict = {}

    def distances(self, place: str) -> dict:
        if place not in self._cache:
            g = route_graph(self.roadmap)
            src = ("from", place) if place in self.roadmap.locations else place
            self._cache[place] = nx.single_source_dijkstra_path_length(g, src)
        return self._cache[place]

    def assign(self, pending: Sequence[Task], idle: Sequence[IdleVehicle], t_s: float
               ) -> list[tuple[str, str]]:
        """Pairs ``(task id, vehicle id)`` for as many released tasks as there are idle vehicles."""
        free = list(idle)
        out = []
        for task in sorted(pending, key=lambda k: (k.release_s, k.id)):
            if not free or task.release_s > t_s:
                continue
            best = min(free, key=lambda v: (v.extra_m + self.distances(v.place).get(
                ("to", task.pickup), np.inf), v.id))
            free.remove(best)
            out.append((task.id, best.id))
        return out


def _location_of(roadmap, node: str) -> str | None:
    for name, nodes in roadmap.locations.items():
        if node in nodes:
            return name
    return None


def task_itinerary(roadmap, task: Task, home: str, *, start: str | None = None,
                   lane: int | None = None, s_in_lane_m: float = 0.0,
                   segment_options: dict | None = None, turn_s: float = 1.0
                   ) -> tuple[Itinerary, int, int]:
    """The itinerary ``start → pickup (load) → drop (unload) → home``.

    Parameters
    ----------
    start
        Where the vehicle stands (a location), or ``None`` with ``lane``:
    lane, s_in_lane_m
        The lane a moving vehicle is on and its position along it: the first leg then
        starts with that lane. If the route on from the lane's end turns round at a location
        (another node of it), a stop of ``turn_s`` is inserted there.

    Returns
    -------
    (Itinerary, int, int)
        The itinerary and the indices of its pickup and drop dwells.
    """
    rm = getattr(roadmap, "roadmap", roadmap)
    opts = segment_options or {}
    seg = lambda route: segment_route(rm, route, **opts)  # noqa: E731
    legs, dwells = [], []
    if lane is None:
        legs.append(seg(shortest_route(rm, start, task.pickup)))
    else:
        end = rm.nodes[int(rm.lane_ends[lane, 1])].id
        place = _location_of(rm, end)
        if place == task.pickup:
            legs.append(seg(Route.from_lanes(rm, [lane])))
        else:
            r = shortest_route(rm, place or end, task.pickup)
            if r.nodes[0] == end:
                legs.append(seg(Route.from_lanes(rm, [lane, *r.lanes.tolist()])))
            else:  # turn round at the location first
                legs += [seg(Route.from_lanes(rm, [lane])), seg(r)]
                dwells.append(turn_s)
    pick = len(dwells)
    dwells.append(task.load_s)
    legs.append(seg(shortest_route(rm, task.pickup, task.drop)))
    drop = len(dwells)
    dwells.append(task.unload_s)
    legs.append(seg(shortest_route(rm, task.drop, home)))
    return Itinerary(tuple(legs), tuple(dwells), start_m=float(s_in_lane_m)), pick, drop


def home_itinerary(roadmap, home: str, *, lane: int, s_in_lane_m: float,
                   segment_options: dict | None = None, turn_s: float = 1.0) -> Itinerary:
    """From the middle of ``lane`` to ``home`` (unused by the default simulation)."""
    rm = getattr(roadmap, "roadmap", roadmap)
    opts = segment_options or {}
    end = rm.nodes[int(rm.lane_ends[lane, 1])].id
    place = _location_of(rm, end)
    if place == home:
        return Itinerary((segment_route(rm, Route.from_lanes(rm, [lane]), **opts),),
                         start_m=s_in_lane_m)
    r = shortest_route(rm, place or end, home)
    if r.nodes[0] == end:
        return Itinerary((segment_route(rm, Route.from_lanes(rm, [lane, *r.lanes.tolist()]),
                                        **opts),), start_m=s_in_lane_m)
    return Itinerary((segment_route(rm, Route.from_lanes(rm, [lane]), **opts),
                      segment_route(rm, r, **opts)), (turn_s,), start_m=s_in_lane_m)
