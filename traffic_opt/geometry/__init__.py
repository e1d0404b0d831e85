"""Geometry: roadmaps, a parametric warehouse, routing, conflict zones, scenarios, and
imported layouts (openTCS plant models, VDA LIF).

The pipeline (docs/architecture.md) up to the :class:`~traffic_opt.Problem`::

    Roadmap (nodes, clothoid or drawn lanes) ─► Route ─► SegmentedPath ─► conflict zones ─► Problem

Typical use::

    from traffic_opt.geometry import make_scenario
    problem = make_scenario("jam", 30).to_problem()

    demo = Roadmap.from_opentcs(shipped_layout("Demo-01.xml"))
    problem = make_scenario("random", 4, roadmap=demo).to_problem()

:func:`~traffic_opt.geometry.distance.min_footprint_distance` checks a plan in the plane.
"""

from .conflicts import LaneProximity, find_conflicts, lane_proximity
from .curves import CurveLane
from .distance import FootprintDistance, min_footprint_distance
from .imports import ImportReport, LayoutWarning, shipped_layout
from .roadmap import MAP_FORMAT, Lane, Node, Roadmap, load_roadmap, roadmap_from_spec
from .routing import Route, SegmentedPath, route_graph, segment_route, shortest_route
from .scenario import KINDS, Scenario, make_scenario, random_tasks, warehouse_jam
from .warehouse import Warehouse, WarehouseParams, build_warehouse

__all__ = [
    "KINDS",
    "MAP_FORMAT",
    "CurveLane",
    "FootprintDistance",
    "ImportReport",
    "Lane",
    "LaneProximity",
    "LayoutWarning",
    "Node",
    "Roadmap",
    "Route",
    "Scenario",
    "SegmentedPath",
    "Warehouse",
    "WarehouseParams",
    "build_warehouse",
    "find_conflicts",
    "lane_proximity",
    "load_roadmap",
    "make_scenario",
    "min_footprint_distance",
    "random_tasks",
    "roadmap_from_spec",
    "route_graph",
    "segment_route",
    "shipped_layout",
    "shortest_route",
    "warehouse_jam",
]
