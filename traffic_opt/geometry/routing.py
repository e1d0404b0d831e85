"""Routes on a roadmap (shortest lane paths, networkx) and their segmentation.

A :class:`Route` is a sequence of lanes from a start place to a goal place. A
:class:`SegmentedPath` cuts it into segments of about ``segment_length`` (equal lengths
between two kinks) and gives each segment its speed bounds: ``v_max = min(v_max_vehicle,
sqrt(a_lat_max / max|κ|), v_max_lane)`` over the segment (exact on clothoids, since κ is
linear on every piece; sampled on drawn curves, see :mod:`.curves`), so turning segments
are slower and a lane's own speed limit holds on every segment that overlaps it.

Kinks. Where the route's heading jumps by more than ``kink_tolerance_rad`` (two lanes
meeting at an angle, a polyline's vertex) the vehicle has to stop and turn. Every kink is a
segment boundary and a *rest node* (:attr:`SegmentedPath.stop_boundaries`, which become the
problem's :attr:`Vehicle.stop_boundaries <traffic_opt.problem.Vehicle.stop_boundaries>`):
the vehicle's speed is 0 there, which Step 2 and the verifier hold exactly
(:attr:`SegmentedPath.kinks_m` lists where).
It also carries the path as a polyline in arc length for the problem's geometry block.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Collection
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from ..errors import ProblemError
from .curves import KINK_TOLERANCE_RAD, heading_jump
from .roadmap import Roadmap

__all__ = [
    "Route",
    "SegmentedPath",
    "concatenated_ranges",
    "route_graph",
    "segment_route",
    "shortest_route",
]


@dataclass(frozen=True, eq=False)
class Route:
    """A lane path: ``lanes[j]`` (roadmap lane indices) starts at arc length ``lane_start_m[j]``.

    ``nodes`` are the node ids visited, ``len(lanes) + 1`` of them.
    """

    start: str
    goal: str
    nodes: tuple[str, ...]
    lanes: np.ndarray
    lane_start_m: np.ndarray

    @property
    def length_m(self) -> float:
        return float(self.lane_start_m[-1])

    @property
    def start_node(self) -> str:
        return self.nodes[0]

    @property
    def goal_node(self) -> str:
        return self.nodes[-1]

    @classmethod
    def from_lanes(cls, roadmap: Roadmap, lanes, start: str | None = None,
                   goal: str | None = None) -> Route:
        """A route from a list of consecutive lane indices (or lane ids)."""
        idx = np.array([roadmap.lane_index[ln] if isinstance(ln, str) else int(ln)
                        for ln in lanes], dtype=int)
        if idx.size == 0:
            raise ProblemError("a route needs at least one lane")
        ends = roadmap.lane_ends[idx]
        if np.any(ends[1:, 0] != ends[:-1, 1]):
            j = int(np.flatnonzero(ends[1:, 0] != ends[:-1, 1])[0])
            raise ProblemError(
                f"lane {roadmap.lanes[idx[j + 1]].id!r} does not start where lane "
                f"{roadmap.lanes[idx[j]].id!r} ends", f"lanes[{j + 1}]"
            )
        nodes = (roadmap.nodes[ends[0, 0]].id, *(roadmap.nodes[e].id for e in ends[:, 1]))
        offsets = np.concatenate(([0.0], np.cumsum(roadmap.lane_length_m[idx])))
        idx.setflags(write=False)
        offsets.setflags(write=False)
        return cls(start or nodes[0], goal or nodes[-1], nodes, idx, offsets)


def route_graph(roadmap: Roadmap) -> nx.DiGraph:
    """The routing graph of a roadmap (cached): node ids, one edge per lane.

    Every location ``L`` also gets a virtual source ``("from", L)`` and sink ``("to", L)``
    joined to its nodes at zero cost, so a route may start and end at any of its nodes.
    Of parallel lanes between the same two nodes, the shorter one is kept.
    """
    return roadmap.cached("graph", lambda: _build_graph(roadmap))


def _build_graph(roadmap: Roadmap) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(n.id for n in roadmap.nodes)
    for k, lane in enumerate(roadmap.lanes):
        old = g.get_edge_data(lane.start, lane.end)
        if old is None or old["weight"] > lane.length_m:
            g.add_edge(lane.start, lane.end, weight=lane.length_m, lane=k)
    for name, nids in roadmap.locations.items():
        for nid in nids:
            g.add_edge(("from", name), nid, weight=0.0, lane=-1)
            g.add_edge(nid, ("to", name), weight=0.0, lane=-1)
    return g


def shortest_route(
    roadmap: Roadmap,
    start: str,
    goal: str,
    *,
    avoid_lanes: Collection[int] | None = None,
) -> Route:
    """The shortest lane path from ``start`` to ``goal`` (location names or node ids).

    Parameters
    ----------
    avoid_lanes
        Lane indices the route must not use (e.g. lanes passing other vehicles' goals).

    Raises
    ------
    ProblemError
        If a place is unknown, start and goal coincide, or the goal cannot be reached.
    """
    g = route_graph(roadmap)
    src = _endpoint(roadmap, start, "from", "start")
    dst = _endpoint(roadmap, goal, "to", "goal")
    if set(roadmap.resolve(start)) & set(roadmap.resolve(goal)):
        raise ProblemError(f"start and goal are the same place ({start!r}, {goal!r})", "goal")
    if avoid_lanes:
        blocked = avoid_lanes

        def weight(u, v, d):
            return None if d["lane"] in blocked else d["weight"]
    else:
        weight = "weight"
    try:
        path = nx.shortest_path(g, src, dst, weight=weight)
    except nx.NetworkXNoPath:
        extra = " without the avoided lanes" if avoid_lanes else ""
        raise ProblemError(
            f"goal {goal!r} cannot be reached from {start!r} along the lanes{extra}", "goal"
        ) from None
    lanes = [g.edges[u, v]["lane"] for u, v in itertools.pairwise(path)]
    return Route.from_lanes(roadmap, [k for k in lanes if k >= 0], start, goal)


def _endpoint(roadmap: Roadmap, place: str, kind: str, what: str):
    if place in roadmap.locations:
        return (kind, place)
    if place in roadmap.node_index:
        return place
    raise ProblemError(f"unknown location or node {place!r}", what)


# --------------------------------------------------------------------------------------------
# Segmentation
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SegmentedPath:
    """A route cut into segments, with speed bounds and a polyline in arc length.

    Attributes
    ----------
    bounds_m
        Segment boundaries in arc length, shape ``(n+1,)``, from 0 to the route length.
    length_m, v_min_mps, v_max_mps, max_curvature_1pm
        Per segment, shape ``(n,)``.
    s_m, x_m, y_m
        The path as a polyline: arc length (exactly ``bounds_m[-1]`` at the end) and points.
    kinks_m
        Arc lengths of the kinks (heading jumps) along the path.
    stop_boundaries
        Index into ``bounds_m`` of every kink strictly inside the path: the rest nodes.
    """

    route: Route
    bounds_m: np.ndarray
    length_m: np.ndarray
    v_min_mps: np.ndarray
    v_max_mps: np.ndarray
    max_curvature_1pm: np.ndarray
    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    kinks_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stop_boundaries: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    @property
    def n_segments(self) -> int:
        return int(self.length_m.size)

    @property
    def path_length_m(self) -> float:
        return float(self.bounds_m[-1])

    def __repr__(self) -> str:
        # one line (the dataclass default printed the route and nine arrays: kB)
        return (f"SegmentedPath({self.route.start!r} → {self.route.goal!r}, "
                f"{self.n_segments} segments, {self.path_length_m:.1f} m)")


def segment_route(
    roadmap: Roadmap,
    route: Route,
    *,
    segment_length_m: float = 1.0,
    v_max_mps: float = 1.5,
    v_min_mps: float = 0.02,
    a_lat_max_mps2: float = 0.5,
    geometry_tolerance_m: float = 1e-3,
    kink_tolerance_rad: float = KINK_TOLERANCE_RAD,
) -> SegmentedPath:
    """Cut ``route`` into segments of about ``segment_length_m`` with curvature speed limits.

    Lane speed limits cap the segments overlapping the lane. Every kink (heading jump above
    ``kink_tolerance_rad``) inside the path is a segment boundary and a rest node
    (``stop_boundaries``); the stretch between two kinks is cut into
    ``max(1, round(length / segment_length_m))`` equal segments.

    Raises
    ------
    ProblemError
        For a non-positive parameter (naming it) or when ``v_min`` exceeds a segment's
        curvature speed limit.
    """
    for name, value in (("segment_length_m", segment_length_m), ("v_max_mps", v_max_mps),
                        ("v_min_mps", v_min_mps), ("a_lat_max_mps2", a_lat_max_mps2),
                        ("geometry_tolerance_m", geometry_tolerance_m),
                        ("kink_tolerance_rad", kink_tolerance_rad)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ProblemError(f"must be finite and > 0, got {value!r}", name)
    total = route.length_m
    kinks = route_kinks(roadmap, route, kink_tolerance_rad)
    # Rest nodes: the kinks inside the path (one where two lie within 1e-6 m).
    cuts = np.unique(np.concatenate(([0.0], kinks[(kinks > 1e-6) & (kinks < total - 1e-6)],
                                     [total])))
    cuts = cuts[np.concatenate(([True], np.diff(cuts) > 1e-6))]
    cuts[-1] = total
    per = np.maximum(1, np.round(np.diff(cuts) / segment_length_m)).astype(int)
    bounds = np.concatenate([np.linspace(a, b, m + 1)[:-1]
                             for a, b, m in zip(cuts[:-1], cuts[1:], per)] + [[total]])
    stops = np.cumsum(per)[:-1]
    n = bounds.size - 1
    lengths = np.diff(bounds)

    # Exact max |κ| per segment: κ is linear on each clothoid piece, so on the overlap of a
    # piece and a segment it peaks at one of the overlap's two ends.
    pt = roadmap.pieces
    rows, owner = pt.rows(route.lanes)
    off = route.lane_start_m[owner]
    s0, s1, k0, dk = off + pt.s0_m[rows], off + pt.s1_m[rows], pt.k0[rows], pt.dk[rows]
    keep = s1 > s0
    s0, s1, k0, dk = s0[keep], s1[keep], k0[keep], dk[keep]
    v_lane = pt.v_max_mps[rows][keep]
    first = np.clip(np.searchsorted(bounds, s0, side="right") - 1, 0, n - 1)
    last = np.clip(np.searchsorted(bounds, s1, side="left") - 1, 0, n - 1)
    counts = last - first + 1
    piece = np.repeat(np.arange(s0.size), counts)
    seg = first[piece] + concatenated_ranges(counts)
    lo = np.maximum(bounds[seg], s0[piece]) - s0[piece]
    hi = np.minimum(bounds[seg + 1], s1[piece]) - s0[piece]
    kap = np.maximum(np.abs(k0[piece] + dk[piece] * lo), np.abs(k0[piece] + dk[piece] * hi))
    kmax = np.zeros(n)
    np.maximum.at(kmax, seg, kap)
    vcap = np.full(n, float(v_max_mps))
    np.minimum.at(vcap, seg, v_lane[piece])
    with np.errstate(divide="ignore"):
        vmax = np.minimum(vcap, np.sqrt(a_lat_max_mps2 / kmax))
    if np.any(vmax < v_min_mps):
        k = int(np.flatnonzero(vmax < v_min_mps)[0])
        raise ProblemError(
            f"v_min {v_min_mps} m/s exceeds the curvature speed limit {vmax[k]:.4g} m/s of "
            f"segment {k} (|κ| = {kmax[k]:.4g} 1/m)", "v_min_mps"
        )
    vmin = np.full(n, float(v_min_mps))

    # Polyline: per-lane polylines joined end to end (a lane's first point is the previous
    # lane's last one, so it is dropped).
    poly = roadmap.polylines(geometry_tolerance_m)
    rows, owner = poly.rows(route.lanes)
    first_row = np.ones(rows.size, dtype=bool)
    first_row[1:] = owner[1:] != owner[:-1]
    keep = ~first_row
    keep[0] = True
    rows, owner = rows[keep], owner[keep]
    s_all = route.lane_start_m[owner] + poly.s_m[rows]
    xy = poly.xy_m[rows]
    s_all[-1] = bounds[-1]
    ok = np.concatenate(([True], np.diff(s_all) > 0))  # drop zero-length steps, if any
    s_all, xy = s_all[ok], xy[ok]
    arrays = [bounds, lengths, vmin, vmax, kmax, s_all, xy[:, 0].copy(), xy[:, 1].copy(), kinks,
              stops]
    for arr in arrays:
        arr.setflags(write=False)
    return SegmentedPath(route, *arrays)


def route_kinks(roadmap: Roadmap, route: Route, tolerance_rad: float) -> np.ndarray:
    """Arc lengths along ``route`` where its heading jumps by more than ``tolerance_rad``:
    joints between its lanes, and kinks inside them."""
    lanes = route.lanes
    jump = heading_jump(roadmap.lane_end_heading_rad[lanes[:-1]],
                        roadmap.lane_start_heading_rad[lanes[1:]])
    parts = [route.lane_start_m[1:-1][jump > tolerance_rad]]
    parts += [route.lane_start_m[j] + roadmap.lanes[k].kinks_s for j, k in enumerate(lanes)]
    return np.sort(np.concatenate(parts))


def concatenated_ranges(counts: np.ndarray) -> np.ndarray:
    """``concatenate([arange(c) for c in counts])``, vectorised.

    Parameters
    ----------
    counts
        Non-negative ints, shape ``(n,)``.

    Returns
    -------
    numpy.ndarray
        ``0, 1, …, counts[0]-1, 0, 1, …, counts[1]-1, …`` (ints, ``counts.sum()`` of them).
    """
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=int)
    starts = np.cumsum(counts) - counts
    return np.arange(total) - np.repeat(starts, counts)
