"""Helpers of the simulation tests: the crossing they share, and reading a run's trace."""

from __future__ import annotations

from traffic_opt.geometry import build_warehouse, segment_route, shortest_route
from traffic_opt.tms import Itinerary


def crossing_itineraries():
    """A 6-aisle warehouse and two itineraries whose routes cross once: ``"A"`` from gate g0
    to a4.2, ``"B"`` from g1 to a1.3 (B is planned first, A enters about 1 s after it)."""
    rm = build_warehouse(n_aisles=6, n_gates=4).roadmap

    def seg(a, b):
        return Itinerary((segment_route(rm, shortest_route(rm, a, b)),))

    return rm, {"A": seg("g0", "a4.2"), "B": seg("g1", "a1.3")}


def zone_occupancy(result, its, zone):
    """Per vehicle ("A", "B"), the first and last time its arc position lies in the segment
    range of ``zone`` (a zone-table row ``(a, b, fa, la, fb, lb)``), from ``result.trace``."""
    ranges = {"A": (zone[2], zone[3]), "B": (zone[4], zone[5])}
    out = {}
    for t, v, s in result.trace:
        f, last = ranges[v]
        b = its[v].bounds_m
        if s == s and b[f] <= s < b[last + 1]:
            out.setdefault(v, []).append(t)
    return {v: (min(x), max(x)) for v, x in out.items()}
