"""Conflict zones from footprints swept along the vehicles' paths.

Two segments (of two vehicles) conflict when a point of one comes closer than the clearance
``2 r + margin`` to a point of the other. A zone is a maximal run of conflicting segments of
each vehicle (paper §II, Fig. 1–2): for a pair (a, b), the segments of a that conflict with
any segment of b form runs, so do b's; a zone pairs an a-run with a b-run that conflict with
each other, as inclusive ranges (:class:`traffic_opt.Conflict`). A pair can have several
zones (two crossings, a crossing and a shared corridor, …).

How it scales. Paths are sequences of roadmap lanes, so the geometry is done once per map:
:class:`LaneProximity` samples every lane (spacing ``h``), finds with a KD-tree (scipy
``cKDTree``) every pair of samples closer than ``clearance + h``, and stores, per pair of
lanes, boxes ``[a0, a1] × [b0, b1]`` in the lanes' own arc lengths that contain every pair of
points closer than the clearance. A scenario then only joins its vehicles' lane sequences
with those boxes, maps the boxes to segment ranges (``searchsorted``) and takes 1-D runs, all
vectorised. The test never misses a conflict; it may flag a segment pair whose points are
up to about ``2 h`` farther apart than the clearance (``h = resolution_m``, 0.1 m).

Blocks. Two lanes of one roadmap block (openTCS's "one vehicle at a time" sets) get a box
covering both lanes whole, however far apart they are (flagged in ``box_block``). With
``follow_zones="pair"`` the segments of two vehicles on them form a zone like any
other; with ``"place"`` (the scenarios, the TMS) those boxes are left out and every block is
one zone of all the vehicles that use it (:mod:`.blocks`).

Endpoints. A vehicle whose start lies on another's path is already in their zone: the zone
starts at its segment 0 and it goes first. If both vehicles of a zone start in it, or a
vehicle's goal lies on another's path (it would block it forever; condition 3 of the
paper's Theorem 1), :func:`find_conflicts` raises :class:`~traffic_opt.errors.InfeasibleError`
naming both. A goal near only the *start* of another path is allowed: that vehicle leaves
before the other arrives.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, fields
from itertools import chain, repeat

import numpy as np
from scipy.sparse import coo_matrix
from scipy.spatial import cKDTree

from ..errors import InfeasibleError, ProblemError
from ..problem import Conflict
from .blocks import block_conflicts
from .places import lane_tiles, pair_tiles, place_conflicts, shared_stretches
from .roadmap import Roadmap
from .routing import SegmentedPath, concatenated_ranges

__all__ = ["LaneProximity", "find_conflicts", "lane_proximity", "unchecked_conflict"]


@dataclass(frozen=True, eq=False)
class LaneProximity:
    """Which parts of which lanes (and nodes) come within ``clearance_m`` of each other.

    Boxes are sorted by lane ``a``; lane ``k``'s boxes are ``box_ptr[k]:box_ptr[k+1]``. Box
    ``j`` says: points of lane ``box_a[j]`` with arc length in ``[a0[j], a1[j]]`` may come
    within the clearance of points of lane ``box_b[j]`` in ``[b0[j], b1[j]]``, and every
    such pair of points lies in some box. Node boxes (``node_ptr``, ``node_lane``,
    ``node_s0``, ``node_s1``) say the same for a node's position and the lanes.
    ``band_m[k]`` bounds ``|s − s'|`` for two points of lane ``k`` closer than the clearance
    (about the clearance on a straight lane, more on a curve).
    """

    clearance_m: float
    resolution_m: float
    box_ptr: np.ndarray
    box_a: np.ndarray
    box_b: np.ndarray
    a0: np.ndarray
    a1: np.ndarray
    b0: np.ndarray
    b1: np.ndarray
    node_ptr: np.ndarray
    node_lane: np.ndarray
    node_s0: np.ndarray
    node_s1: np.ndarray
    band_m: np.ndarray
    box_block: np.ndarray | None = None  # per box: it comes from a block, not from geometry


    @property
    def n_boxes(self) -> int:
        return int(self.box_a.size)

    def lanes_near_node(self, node: int) -> np.ndarray:
        """Indices of the lanes that pass within the clearance of a node's position."""
        return np.unique(self.node_lane[self.node_ptr[node]:self.node_ptr[node + 1]])


def lane_proximity(roadmap: Roadmap, clearance_m: float, resolution_m: float = 0.1
                   ) -> LaneProximity:
    """The proximity table of a roadmap for a clearance (cached on the roadmap).

    Parameters
    ----------
    clearance_m
        Sum of the two footprint radii plus the margin.
    resolution_m
        Lane sampling step ``h``. Every point of a lane is within ``h/2`` (in arc length,
        hence in distance) of a sample, so two points closer than the clearance have
        samples closer than ``clearance + h``: that is the KD-tree radius.
    """
    for name, value in (("clearance_m", clearance_m), ("resolution_m", resolution_m)):
        if not (math.isfinite(value) and value > 0):
            raise ProblemError(f"must be finite and > 0, got {value}", name)
    key = ("proximity", float(clearance_m), float(resolution_m))
    return roadmap.cached(
        key, lambda: _build_proximity(roadmap, float(clearance_m), float(resolution_m)))


def _build_proximity(roadmap: Roadmap, clearance: float, h: float) -> LaneProximity:
    smp = roadmap.lane_samples(h)
    n_lanes = len(roadmap.lanes)
    half = smp.step_m / 2  # per lane
    length = roadmap.lane_length_m
    tree = cKDTree(smp.xy_m)
    radius = clearance + float(smp.step_m.max())
    ij = tree.query_pairs(radius, output_type="ndarray")
    n = smp.s_m.size
    # Both orders plus every sample with itself, as a CSR matrix: rows come out sorted by
    # sample i and, after sort_indices, columns j by sample, hence by lane (O(nnz), no sort
    # of the millions of pairs).
    rows = np.concatenate([ij[:, 0], ij[:, 1], np.arange(n)])
    cols = np.concatenate([ij[:, 1], ij[:, 0], np.arange(n)])
    m = coo_matrix((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n, n)).tocsr()
    m.sort_indices()
    i = np.repeat(np.arange(n), np.diff(m.indptr))
    j = m.indices
    lb = smp.lane[j]
    # Per (sample i, lane b): the first and last near sample of lane b.
    new = np.ones(i.size, dtype=bool)
    new[1:] = (i[1:] != i[:-1]) | (lb[1:] != lb[:-1])
    g0 = np.flatnonzero(new)
    g1 = np.concatenate((g0[1:], [i.size])) - 1
    gi, gb, jlo, jhi = i[g0], lb[g0], j[g0], j[g1]
    ga = smp.lane[gi]
    order = np.lexsort((gi, gb, ga))
    gi, gb, ga, jlo, jhi = gi[order], gb[order], ga[order], jlo[order], jhi[order]
    # A new box wherever the lane pair changes or the run of lane-a samples has a gap.
    new = np.ones(gi.size, dtype=bool)
    new[1:] = (ga[1:] != ga[:-1]) | (gb[1:] != gb[:-1]) | (gi[1:] - gi[:-1] > 1)
    start = np.flatnonzero(new)
    end = np.concatenate((start[1:], [gi.size])) - 1
    box_a, box_b = ga[start], gb[start]
    s = smp.s_m
    a0 = np.maximum(s[gi[start]] - half[box_a], 0.0)
    a1 = np.minimum(s[gi[end]] + half[box_a], length[box_a])
    b0 = np.maximum(np.minimum.reduceat(s[jlo], start) - half[box_b], 0.0)
    b1 = np.minimum(np.maximum.reduceat(s[jhi], start) + half[box_b], length[box_b])
    self_pair = ga == gb
    band = np.zeros(n_lanes)
    np.maximum.at(band, ga[self_pair], np.maximum(s[jhi[self_pair]] - s[gi[self_pair]],
                                                  s[gi[self_pair]] - s[jlo[self_pair]]))
    band += 2 * half  # sampling: each of the two points is within h/2 of its sample
    from_block = np.zeros(box_a.size, dtype=bool)
    if roadmap.blocks:  # a block's lanes conflict whole, however far apart they are
        pa, pb = _block_pairs(roadmap)
        box_a, box_b = np.concatenate([box_a, pa]), np.concatenate([box_b, pb])
        a0, b0 = np.concatenate([a0, np.zeros(pa.size)]), np.concatenate([b0, np.zeros(pa.size)])
        a1, b1 = np.concatenate([a1, length[pa]]), np.concatenate([b1, length[pb]])
        from_block = np.concatenate([from_block, np.ones(pa.size, dtype=bool)])
        order = np.lexsort((a0, box_b, box_a))
        box_a, box_b, a0, a1, b0, b1, from_block = (
            x[order] for x in (box_a, box_b, a0, a1, b0, b1, from_block))
    box_ptr = np.searchsorted(box_a, np.arange(n_lanes + 1))

    # Nodes: samples within clearance + h/2 of each node's position.
    hits = tree.query_ball_point(roadmap.node_xy, clearance + float(half.max()))
    counts = np.array([len(x) for x in hits])
    node = np.repeat(np.arange(len(roadmap.nodes)), counts)
    samp = np.concatenate([np.asarray(x, dtype=int) for x in hits]) if counts.sum() else \
        np.zeros(0, dtype=int)
    order = np.lexsort((samp, node))
    node, samp = node[order], samp[order]
    lane = smp.lane[samp]
    new = np.ones(samp.size, dtype=bool)
    new[1:] = (node[1:] != node[:-1]) | (lane[1:] != lane[:-1]) | (samp[1:] - samp[:-1] > 1)
    start = np.flatnonzero(new)
    end = np.concatenate((start[1:], [samp.size])) - 1
    node_lane = lane[start]
    node_s0 = np.maximum(s[samp[start]] - half[node_lane], 0.0)
    node_s1 = np.minimum(s[samp[end]] + half[node_lane], length[node_lane])
    node_ptr = np.searchsorted(node[start], np.arange(len(roadmap.nodes) + 1))
    arrays = (box_ptr, box_a, box_b, a0, a1, b0, b1, node_ptr, node_lane, node_s0, node_s1,
              band, from_block)
    for arr in arrays:
        arr.setflags(write=False)
    return LaneProximity(clearance, h, *arrays)


def _block_pairs(roadmap: Roadmap) -> tuple[np.ndarray, np.ndarray]:
    """Every ordered pair of distinct lanes that share a block (openTCS blocks)."""
    pairs = set()
    for lids in roadmap.blocks.values():
        ks = [roadmap.lane_index[x] for x in lids]
        pairs.update((a, b) for a in ks for b in ks if a != b)
    arr = np.array(sorted(pairs), dtype=int).reshape(-1, 2)
    return arr[:, 0], arr[:, 1]


# --------------------------------------------------------------------------------------------
# Zones of a set of paths
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LaneOccurrences:
    """Every (vehicle, lane) of the routes, with the lane's start along the vehicle's path."""

    vehicle: np.ndarray
    lane: np.ndarray
    offset_m: np.ndarray
    by_lane: np.ndarray  # occurrence indices sorted by lane, then (stable) by vehicle
    lane_ptr: np.ndarray  # CSR into by_lane
    lane_vehicle: np.ndarray  # ``lane * n_vehicles + vehicle`` along by_lane (sorted)

    @classmethod
    def of(cls, paths: Sequence[SegmentedPath], n_lanes: int) -> LaneOccurrences:
        lanes = [p.route.lanes for p in paths]
        vehicle = np.repeat(np.arange(len(paths)), [len(x) for x in lanes])
        lane = np.concatenate(lanes).astype(np.int64, copy=False)
        offset = np.concatenate([p.route.lane_start_m[:-1] for p in paths])
        by_lane = np.argsort(lane, kind="stable")
        lane_ptr = np.searchsorted(lane[by_lane], np.arange(n_lanes + 1))
        lane_vehicle = lane[by_lane] * len(paths) + vehicle[by_lane]
        return cls(vehicle, lane, offset, by_lane, lane_ptr, lane_vehicle)


def find_conflicts(
    paths: Sequence[SegmentedPath],
    ids: Sequence[str],
    proximity: LaneProximity,
    roadmap: Roadmap,
    *,
    follow_tile_m: float | None = 4.0,
    follow_zones: str = "place",
) -> tuple[Conflict, ...]:
    """The conflict zones between every pair of ``paths`` (vehicle ``ids`` in order).

    Zones come sorted by vehicle pair (in the order of ``ids``) and then by segment.

    Parameters
    ----------
    follow_tile_m
        Where two vehicles drive the same lanes in the same direction, cut their shared
        stretch into zones of this length along the first vehicle's path, so that they may
        follow each other at about ``follow_tile_m + clearance`` (plus segment rounding).
        ``None`` makes the whole stretch one zone (the paper's maximal run): correct, but a
        vehicle must then wait until the other has left the whole stretch.
    follow_zones
        ``"place"`` (default): each tile is a piece of one lane and ONE zone whose
        occupancies are all the vehicles that drive the lane (:mod:`.places`); ``"pair"``:
        one two-vehicle zone per tile of every pair's shared stretch.

    Raises
    ------
    InfeasibleError
        If a vehicle's goal lies on another vehicle's path (beyond that vehicle's start), or
        two vehicles both start inside the same zone.
    """
    nv = len(paths)
    if nv < 2:
        return ()
    occ = LaneOccurrences.of(paths, len(roadmap.lanes))
    _check_goals(paths, ids, proximity, roadmap, occ)

    if follow_zones not in ("place", "pair"):
        raise ProblemError(f"expected 'place' or 'pair', got {follow_zones!r}", "follow_zones")

    # Join: occurrence × its lane's boxes × the other vehicles' occurrences of the box's lane.
    oi, box, oj, same = join_occurrences(occ, proximity, nv)
    # Blocks, per place: one k-vehicle zone each (.blocks), not their lane pairs' boxes.
    per_block = (follow_zones == "place" and bool(roadmap.blocks)
                 and proximity.box_block is not None)
    if per_block:
        geometric = ~proximity.box_block[box]
        oi, box, oj, same = oi[geometric], box[geometric], oj[geometric], same[geometric]
    va, vb = occ.vehicle[oi], occ.vehicle[oj]

    # Boxes → inclusive segment ranges on both vehicles (one global sorted array of bounds).
    lengths = np.array([p.path_length_m for p in paths])
    nseg = np.array([p.n_segments for p in paths])
    shift = np.concatenate(([0.0], np.cumsum(lengths + 1.0)))[:-1]
    first_bound = np.concatenate(([0], np.cumsum(nseg + 1)))[:-1]
    gbounds = np.concatenate([p.bounds_m + sh for p, sh in zip(paths, shift)])

    def seg_range(v, lo, hi):  # lo, hi: arc lengths along vehicle v's path
        k0 = np.searchsorted(gbounds, shift[v] + lo, side="right") - 1 - first_bound[v]
        k1 = np.searchsorted(gbounds, shift[v] + hi, side="left") - 1 - first_bound[v]
        top = nseg[v] - 1
        k0 = np.clip(k0, 0, top)
        k1 = np.clip(k1, 0, top)
        return k0, np.maximum(k1, k0)

    pair = va * nv + vb
    off_a, off_b = occ.offset_m[oi], occ.offset_m[oj]
    sa0 = off_a + proximity.a0[box]
    sa1 = off_a + proximity.a1[box]
    sb0 = off_b + proximity.b0[box]
    sb1 = off_b + proximity.b1[box]
    zones = []
    place = None
    blocks = block_conflicts(roadmap, ids, occ.vehicle, occ.lane, occ.offset_m, seg_range) \
        if per_block else ()
    if oi.size == 0:
        return blocks
    if follow_tile_m is not None:
        # Same-direction sharing: both drive the same lanes, B's arc length = A's + δ. Its
        # near points form a band |s_b − s_a − δ| < w, cut into tiles (zones) of
        # follow_tile_m so that the vehicles may follow each other.
        st, lane_w = shared_stretches(pair[same], off_a[same], off_b[same],
                                      occ.lane[oi[same]], proximity, roadmap)
        keep = ~absorbed_by_stretches(pair, sa0, sa1, sb0, sb1, st, proximity.resolution_m)
        pair, va, vb = pair[keep], va[keep], vb[keep]
        sa0, sa1, sb0, sb1 = sa0[keep], sa1[keep], sb0[keep], sb1[keep]
        if follow_zones == "place" and st is not None:
            tz, tv, tlo, thi = lane_tiles(occ, lane_w, roadmap.lane_length_m, follow_tile_m,
                                          proximity.resolution_m)
            place = (tz, tv, *seg_range(tv, tlo, thi))
        elif st is not None:
            tp, t_a0, t_a1, t_b0, t_b1 = pair_tiles(st, follow_tile_m)
            ta0, ta1 = seg_range(tp // nv, t_a0, t_a1)
            tb0, tb1 = seg_range(tp % nv, t_b0, t_b1)
            zones.append(np.stack([tp, ta0, ta1, tb0, tb1], axis=1))
    if pair.size:
        ka0, ka1 = seg_range(va, sa0, sa1)
        kb0, kb1 = seg_range(vb, sb0, sb1)
        big = int(nseg.max()) + 2
        run_a, ext_a = _runs(pair, ka0, ka1, big)
        run_b, ext_b = _runs(pair, kb0, kb1, big)
        link = np.unique(run_a * (run_b.max() + 1) + run_b)
        za, zb = link // (run_b.max() + 1), link % (run_b.max() + 1)
        zones.append(np.stack([ext_a[0][za], ext_a[1][za], ext_a[2][za],
                               ext_b[1][zb], ext_b[2][zb]], axis=1))
    shared = (() if place is None else place_conflicts(*place, ids)) + blocks
    if not zones:
        return shared
    # Distinct zones sorted by pair, a-range, b-range.
    z = unique_rows(np.concatenate(zones).astype(np.int64), (nv * nv,) + (int(nseg.max()),) * 4)
    zpair, a_first, a_last, b_first, b_last = z.T
    both = np.flatnonzero((a_first == 0) & (b_first == 0))
    if both.size:
        k = both[0]
        p = int(zpair[k])
        a, b = ids[p // nv], ids[p % nv]
        raise InfeasibleError(
            f"vehicles {a!r} and {b!r} both start inside the same conflict zone (segments "
            f"{a_first[k]}-{a_last[k]} of {a!r}, {b_first[k]}-{b_last[k]} of {b!r}): "
            "neither can leave it first",
            vehicles=(a, b),
        )
    return conflicts_of_rows(z, ids, nv) + shared


def join_occurrences(occ: LaneOccurrences, proximity: LaneProximity, nv: int):
    """Rows ``(oi, box, oj, same)``: occurrence ``oi`` × a box of its lane × occurrence ``oj``
    of the box's other lane by a later vehicle; ``same``: the box pairs a lane with itself.

    Each unordered pair of vehicles comes once, as (earlier, later): lane-a boxes cover every
    near pair of points. Rows come ordered by ``oi``, box, then ``oj``.
    """
    oi, box = expand_ranges(proximity.box_ptr[occ.lane], np.diff(proximity.box_ptr)[occ.lane])
    lb = proximity.box_b[box]
    same = occ.lane[oi] == lb
    # by_lane lists a lane's occurrences by vehicle, so the later vehicles' ones are a suffix
    # of the lane's list, found by one searchsorted: no rows for the other half of the
    # pairs are built only to be dropped.
    first = np.searchsorted(occ.lane_vehicle, lb * nv + occ.vehicle[oi], side="right")
    row, k = expand_ranges(first, occ.lane_ptr[lb + 1] - first)
    return oi[row], box[row], occ.by_lane[k], same[row]


def expand_ranges(start: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(row, index)``: every index of ``start[r] : start[r] + count[r]`` with its ``r``.

    Row-major, as ``concatenate([arange(s, s + c) for s, c in zip(start, count)])``.
    """
    row = np.repeat(np.arange(count.size), count)
    # index = position in the output − (start of row r's block) + start[r]
    index = np.arange(row.size) + np.repeat(start - (np.cumsum(count) - count), count)
    return row, index


def unique_rows(z: np.ndarray, radix: Sequence[int]) -> np.ndarray:
    """``np.unique(z, axis=0)`` for rows of non-negative ints below ``radix`` (per column).

    ``np.unique(axis=0)`` sorts a structured view, about ten times slower than an argsort
    of one mixed-radix int64 key; that key is used when it cannot overflow.
    """
    if z.shape[0] == 0 or math.prod(int(r) + 1 for r in radix) >= 2**63:
        return np.unique(z, axis=0)
    key = z[:, 0]
    for c, r in enumerate(radix[1:], start=1):
        key = key * (int(r) + 1) + z[:, c]
    order = np.argsort(key)
    key = key[order]
    new = np.ones(key.size, dtype=bool)
    new[1:] = key[1:] != key[:-1]
    return z[order[new]]


_FAST_CONFLICTS = tuple(f.name for f in fields(Conflict)) == ("vehicles", "segments")


def unchecked_conflict(vehicles: tuple[str, str], segments) -> Conflict:
    """One :class:`Conflict` from normalised fields, without re-validating them.

    ``vehicles`` is a pair of id strings, ``segments`` a pair of ``(first, last)`` int pairs
    (what ``Conflict.__post_init__`` would make of them); the caller guarantees it. For code
    that builds many zones per period (the TMS's rebuild).
    """
    if not _FAST_CONFLICTS:  # pragma: no cover - Conflict changed shape: use its constructor
        return Conflict(vehicles, segments)
    c = object.__new__(Conflict)
    object.__setattr__(c, "vehicles", vehicles)
    object.__setattr__(c, "segments", segments)
    return c


def unchecked_conflicts(vehicles: Sequence, segments: Sequence) -> list[Conflict]:
    """:class:`Conflict` objects from normalised ``vehicles`` and ``segments`` fields.

    Thousands of zones: skip ``Conflict.__post_init__``'s re-normalisation, whose result the
    fields already are, and set the two fields of all objects with C-level ``map`` loops (as
    the frozen dataclass's own ``__init__`` does, through ``object.__setattr__``).
    """
    if not _FAST_CONFLICTS:  # pragma: no cover - Conflict changed shape: use its constructor
        return list(map(Conflict, vehicles, segments))
    out = list(map(object.__new__, repeat(Conflict, len(vehicles))))
    setattr_ = object.__setattr__
    deque(map(setattr_, out, repeat("vehicles"), vehicles), maxlen=0)
    deque(map(setattr_, out, repeat("segments"), segments), maxlen=0)
    return out


def conflicts_of_rows(z: np.ndarray, ids: Sequence[str], nv: int) -> tuple[Conflict, ...]:
    """The zones ``(pair, first_a, last_a, first_b, last_b)`` (sorted by pair) as Conflicts.

    The zones of a pair share one ``vehicles`` tuple; the rest is built by ``zip``.
    """
    pair = z[:, 0]
    start = np.flatnonzero(np.concatenate(([True], pair[1:] != pair[:-1])))
    count = np.diff(np.append(start, pair.size))
    names = [(ids[p // nv], ids[p % nv]) for p in pair[start].tolist()]
    vehicles = list(chain.from_iterable(map(repeat, names, count.tolist())))
    fa, la, fb, lb = z[:, 1:].T.tolist()
    segments = list(zip(zip(fa, la), zip(fb, lb)))
    return tuple(unchecked_conflicts(vehicles, segments))


def absorbed_by_stretches(pair, sa0, sa1, sb0, sb1, st, h):
    """Rows (boxes between two lanes) lying on a shared stretch of their pair: the tiles of
    the stretch cover their near points, so the run machinery skips them.

    Parameters
    ----------
    pair, sa0, sa1, sb0, sb1
        Per row: the vehicle pair key and the box in the two vehicles' arc lengths.
    st
        The stretches ``(pair, δ, S0, S1, w)``, sorted by pair, or ``None`` for none.
    h
        The proximity resolution (m), a tolerance on the box bounds.

    Returns
    -------
    numpy.ndarray
        A boolean mask of the absorbed rows.
    """
    if st is None:
        return np.zeros(pair.size, dtype=bool)
    sp, delta, s0, s1, w = st  # sorted by pair
    eps = 1e-6 + h
    # Per stretch, the bounds a row's box must lie within (computed once per stretch), as
    # rows of one array: a row's six bounds are one contiguous gather, not six.
    bounds = np.stack((s0 - eps, s1 + eps, s0 + delta - eps, s1 + delta + eps, delta + w,
                       delta - w), axis=1)
    first = np.flatnonzero(np.concatenate(([True], sp[1:] != sp[:-1])))
    n_of = np.diff(np.append(first, sp.size))
    pos = np.minimum(np.searchsorted(sp[first], pair), first.size - 1)
    k = first[pos]  # the pair's first stretch
    n = np.where(sp[k] == pair, n_of[pos], 0)  # and how many it has

    def on(k, sa0, sa1, sb0, sb1):
        a0, a1, b0, b1, dmax, dmin = bounds[k].T
        return ((sa0 >= a0) & (sa1 <= a1) & (sb0 >= b0) & (sb1 <= b1)
                & (sb0 - sa1 <= dmax) & (sb1 - sa0 >= dmin))

    out = (n > 0) & on(k, sa0, sa1, sb0, sb1)
    # Pairs with several stretches (rare): try the next ones on the rows not yet absorbed.
    rest = np.flatnonzero((n > 1) & ~out)
    j = 1
    while rest.size:
        out[rest] = on(k[rest] + j, sa0[rest], sa1[rest], sb0[rest], sb1[rest])
        j += 1
        rest = rest[(n[rest] > j) & ~out[rest]]
    return out


def _runs(pair, k0, k1, big):
    """Maximal runs of the union of ranges ``[k0, k1]`` per pair (touching ranges join).

    Returns the run of every range and the runs' ``(pair, first, last)``.
    """
    lo = pair.astype(np.int64) * big + k0
    hi = pair.astype(np.int64) * big + k1
    order = np.argsort(lo, kind="stable")
    lo_s, hi_s = lo[order], hi[order]
    reach = np.maximum.accumulate(hi_s)
    new = np.ones(lo_s.size, dtype=bool)
    new[1:] = lo_s[1:] > reach[:-1] + 1  # pair * big keeps different pairs apart
    run_sorted = np.cumsum(new) - 1
    run = np.empty_like(run_sorted)
    run[order] = run_sorted
    starts = np.flatnonzero(new)
    first = lo_s[starts]
    last = np.maximum.reduceat(hi_s, starts)
    p = first // big
    return run, (p, first - p * big, last - p * big)


def _check_goals(paths, ids, proximity, roadmap, occ) -> None:
    """Raise if a goal lies on another vehicle's path other than at that path's start."""
    node_of = roadmap.node_index
    goals = np.array([node_of[p.route.goal_node] for p in paths])
    cnt = np.diff(proximity.node_ptr)[goals]
    owner = np.repeat(np.arange(len(paths)), cnt)
    nb = proximity.node_ptr[goals][owner] + concatenated_ranges(cnt)
    lane = proximity.node_lane[nb]
    c2 = np.diff(occ.lane_ptr)[lane]
    row = np.repeat(np.arange(nb.size), c2)
    o = occ.by_lane[occ.lane_ptr[lane][row] + concatenated_ranges(c2)]
    owner, nb = owner[row], nb[row]
    other = occ.vehicle[o]
    keep = other != owner
    if not np.any(keep):
        return
    owner, other, nb, o = owner[keep], other[keep], nb[keep], o[keep]
    s0 = occ.offset_m[o] + proximity.node_s0[nb]
    s1 = occ.offset_m[o] + proximity.node_s1[nb]
    order = np.lexsort((s0, other, owner))
    groups: dict[tuple[int, int], list[tuple[float, float]]] = {}
    for g, v, lo, hi in zip(owner[order].tolist(), other[order].tolist(),
                            s0[order].tolist(), s1[order].tolist()):
        groups.setdefault((g, v), []).append((lo, hi))
    tol = 1e-9
    for (g, v), spans in groups.items():
        reach = 0.0
        for lo, hi in spans:  # sorted by start: a prefix of the path iff no gaps from 0
            if lo > reach + tol:
                raise InfeasibleError(
                    f"the goal of vehicle {ids[g]!r} ({paths[g].route.goal!r}) lies on the path "
                    f"of vehicle {ids[v]!r} (at about {lo:.1f} m along it): parked there, "
                    f"{ids[g]!r} would block {ids[v]!r} forever",
                    vehicles=(ids[g], ids[v]),
                )
            reach = max(reach, hi)
