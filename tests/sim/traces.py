"""Helpers of the simulation tests that read a run's position trace."""

from __future__ import annotations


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
