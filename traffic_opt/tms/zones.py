"""Conflict zones between itineraries, in the itineraries' global segment numbering.

Two tables: :func:`place_table` (what the TMS plans with) holds zones per place, each with k
occupancies (:func:`~traffic_opt.geometry.find_conflicts` with ``follow_zones="place"``: a
lane tile that many vehicles drive is ONE zone), so its size grows with the (vehicle, zone)
occupancies, not with pairs of vehicles; :func:`zone_table` holds the pairwise zones rows
``(a, b, first_a, last_a, first_b, last_b)`` (the VDA 5050 master's locks).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InfeasibleError
from ..geometry.conflicts import LaneProximity, find_conflicts
from ..geometry.roadmap import Roadmap
from .itinerary import Itinerary, readonly

__all__ = ["PlaceTable", "Sequences", "ZoneKeys", "crossing_sequences", "occupancy_ids",
           "place_key", "place_table", "sequence_ranks", "table_of_rows", "zone_key",
           "zone_table"]


def zone_key(vehicle_a: str, vehicle_b: str, itinerary_a: Itinerary, itinerary_b: Itinerary,
             first_a: int, first_b: int) -> tuple:
    """A zone's identity across ticks (see :attr:`Horizon.keys`): the two vehicles, their
    itineraries by :attr:`~traffic_opt.tms.Itinerary.key`, and the zone's first segment on
    each, in the itineraries' global numbering."""
    return (vehicle_a, vehicle_b, itinerary_a.key, itinerary_b.key, int(first_a), int(first_b))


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


def _legs(itineraries: Sequence[Itinerary]) -> tuple[list, list, list]:
    """Every leg of every itinerary, in order: the legs, their itinerary, their index in it."""
    paths, owner, leg_of = [], [], []
    for i, it in enumerate(itineraries):
        for j, leg in enumerate(it.legs):
            paths.append(leg)
            owner.append(i)
            leg_of.append(j)
    return paths, owner, leg_of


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
    paths, owner, leg_of = _legs(itineraries)
    owner_a, leg_a = np.array(owner, dtype=int), np.array(leg_of, dtype=int)
    if len(set(owner)) < 2:
        return np.zeros((0, 6), dtype=int)
    ids = [str(k) for k in range(len(paths))]
    try:
        zones = [(int(c.vehicles[0]), int(c.vehicles[1]), *c.segments[0], *c.segments[1])
                 for c in find_conflicts(paths, ids, prox, roadmap, follow_tile_m=follow_tile_m,
                                         follow_zones="pair")]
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
                                       follow_tile_m=follow_tile_m, follow_zones="pair")
            except InfeasibleError:
                out.append((p, q, 0, paths[p].n_segments - 1, 0, paths[q].n_segments - 1))
                continue
            out += [(p, q, *c.segments[0], *c.segments[1]) for c in found]
    return out


@dataclass(frozen=True, eq=False)
class PlaceTable:
    """Zones per place between itineraries, as flat occupancy arrays (global numbering).

    Zone ``z``'s occupancies are ``zone_ptr[z]:zone_ptr[z + 1]``, sorted by itinerary and
    then by first segment; a zone has at least two itineraries, and one itinerary's
    occupancies of a zone neither overlap nor touch (they are merged).

    Attributes
    ----------
    zone_ptr
        ``(Z + 1,)`` start of every zone's occupancies.
    vehicle, first, last
        ``(O,)`` itinerary index and inclusive global segment range of every occupancy (a
        range that reaches a leg's end or start is extended over the dwell there).
    entry_m, exit_m
        ``(O,)`` global arc length of the occupancy's entry and exit (the commit rule's
        distances).
    keys
        ``(Z,)`` the zones' identities across ticks (:func:`place_key`).
    occupancy_ids
        ``(O,)`` ``(vehicle id, first)``: an occupancy's identity within its zone.
    """

    zone_ptr: np.ndarray
    vehicle: np.ndarray
    first: np.ndarray
    last: np.ndarray
    entry_m: np.ndarray
    exit_m: np.ndarray
    keys: tuple
    occupancy_ids: tuple

    @property
    def n_zones(self) -> int:
        return int(self.zone_ptr.size - 1)

    @property
    def n_occupancies(self) -> int:
        return int(self.vehicle.size)

    @property
    def zone(self) -> np.ndarray:
        """``(O,)`` the zone of every occupancy."""
        return np.repeat(np.arange(self.n_zones), np.diff(self.zone_ptr))


class ZoneKeys(tuple):
    """The keys of a tick problem's zones (one per conflict, a tuple), with
    :attr:`occupancies`: the identity ``(vehicle id, global first segment)`` of every
    occupancy, in the problem's occupancy order (``Problem.occupancy_*``). Together they
    name a crossing order across ticks: ``{zone key: occupancy identities in crossing
    order}`` (:attr:`ActivePlan.order <traffic_opt.tms.ActivePlan.order>`).

    With ``table`` and ``table_index`` (the :class:`PlaceTable` the zones come from and every
    occupancy's index in it) the identities are the table's, read on demand, and a crossing
    order of the same table is read back by array indexing (:func:`sequence_ranks`) instead
    of one lookup per occupancy."""

    table: PlaceTable | None = None
    table_index: np.ndarray | None = None

    def __new__(cls, keys=(), occupancies=(), table=None, table_index=None):
        out = super().__new__(cls, keys)
        out._occupancies = tuple(occupancies) if table is None else None
        out.table, out.table_index = table, table_index
        return out

    @property
    def occupancies(self) -> tuple:
        if self._occupancies is None:
            ids = self.table.occupancy_ids
            self._occupancies = tuple(ids[i] for i in self.table_index.tolist())
        return self._occupancies

    def __getnewargs__(self):
        occ = self.occupancies if self.table is None else ()
        return (tuple(self), occ, self.table, self.table_index)


class Sequences(Mapping):
    """A crossing order, ``{zone key: occupancy identities in crossing order}`` (a read-only
    mapping whose values are built on demand), and the same order as ranks over a
    :class:`PlaceTable`'s occupancies (``table_rank``, −1 where the order has none) when its
    zones came from ``table``.

    Parameters
    ----------
    keys
        The zones' keys.
    names
        ``names(indices)``: the identities of the problem's occupancies ``indices``.
    seq, offsets
        The problem's occupancy indices zone by zone in crossing order, and every zone's
        start in them (``Problem.zone_offsets``).
    """

    def __init__(self, keys, names, seq, offsets, table=None, table_rank=None):
        self._keys, self._names = tuple(keys), names
        self._seq, self._off = np.asarray(seq), np.asarray(offsets)
        self.table, self.table_rank = table, table_rank
        self._where: dict | None = None

    def zone(self, key) -> int:
        """The index of the zone named ``key`` in the problem (``KeyError`` if none)."""
        if self._where is None:
            self._where = {k: z for z, k in enumerate(self._keys)}
        return self._where[key]

    def __getitem__(self, key):
        z = self.zone(key)
        return tuple(self._names(self._seq[self._off[z]:self._off[z + 1]]))

    def __iter__(self):
        return iter(dict.fromkeys(self._keys))

    def __len__(self):
        return len(dict.fromkeys(self._keys))

    def __repr__(self) -> str:
        return f"Sequences({len(self)} zones)"

    def __reduce__(self):  # a plain mapping's worth: the names need not pickle
        return (_sequences_of, (dict(self.items()), self.table, self.table_rank))


def _sequences_of(order: dict, table, table_rank) -> Sequences:
    keys = list(order)
    flat = [o for k in keys for o in order[k]]
    off = np.cumsum([0] + [len(order[k]) for k in keys])
    return Sequences(keys, lambda idx: [flat[i] for i in np.asarray(idx).tolist()],
                     np.arange(len(flat)), off, table, table_rank)


def place_key(ids: Sequence[str], itineraries: Sequence[Itinerary], vehicle, first) -> tuple:
    """A place zone's identity across ticks: ``("place", ((vehicle id, itinerary key,
    first), ...))`` over its occupancies in table order. The same itineraries give the same
    keys (a new assignment renames the zones its vehicle occupies)."""
    return ("place", tuple((ids[v], itineraries[v].key, f) for v, f in zip(vehicle, first)))


def place_table(itineraries: Sequence[Itinerary], roadmap: Roadmap, proximity: LaneProximity,
                ids: Sequence[str] | None = None, *, follow_tile_m: float | None = 4.0
                ) -> PlaceTable:
    """Zones per place between ``itineraries`` (vehicle ``ids``, default ``"0", "1", ...``).

    :func:`~traffic_opt.geometry.find_conflicts` with ``follow_zones="place"`` on every leg,
    each occupancy mapped onto its itinerary's global numbering (extended over the dwell
    before and after a leg, as in :func:`zone_table`), the occupancies of one itinerary in
    one zone merged where they overlap or touch. If the joint call refuses (two legs start
    in one zone), the pairwise zones of :func:`zone_table` are the table (each a two-vehicle
    zone): correct, only larger.
    """
    ids = [str(k) for k in range(len(itineraries))] if ids is None else list(ids)
    prox = _without_goal_check(proximity, len(roadmap.nodes))
    paths, owner, leg_of = _legs(itineraries)
    if len(set(owner)) < 2:
        return _table([], [], [], [], itineraries, ids)
    try:
        found = find_conflicts(paths, [str(k) for k in range(len(paths))], prox, roadmap,
                               follow_tile_m=follow_tile_m, follow_zones="place")
    except InfeasibleError:
        z = zone_table(itineraries, roadmap, proximity, follow_tile_m=follow_tile_m)
        return table_of_rows(z, itineraries, ids)
    sizes = [len(c.vehicles) for c in found]
    zone = np.repeat(np.arange(len(found)), sizes)
    leg = np.fromiter((int(v) for c in found for v in c.vehicles), dtype=int, count=zone.size)
    seg = np.array([r for c in found for r in c.segments], dtype=int).reshape(-1, 2)
    owner_a, legno = np.array(owner, dtype=int), np.array(leg_of, dtype=int)
    veh = owner_a[leg]
    first_seg = np.array([itineraries[owner[k]].leg_first_segment[leg_of[k]]
                          for k in range(len(paths))], dtype=int)[leg]
    n_legs = np.array([len(it.legs) for it in itineraries], dtype=int)[veh]
    n_seg = np.array([p.n_segments for p in paths], dtype=int)[leg]
    lo, hi = seg[:, 0] + first_seg, seg[:, 1] + first_seg
    lo = np.where((seg[:, 0] == 0) & (legno[leg] > 0), lo - 1, lo)  # the dwell before
    hi = np.where((seg[:, 1] == n_seg - 1) & (legno[leg] < n_legs - 1), hi + 1, hi)  # after
    return _table(zone, veh, lo, hi, itineraries, ids)


def table_of_rows(rows: np.ndarray, itineraries: Sequence[Itinerary],
                  ids: Sequence[str] | None = None) -> PlaceTable:
    """The pairwise zones ``rows`` of :func:`zone_table` as a :class:`PlaceTable` of
    two-vehicle zones (in their order)."""
    ids = [str(k) for k in range(len(itineraries))] if ids is None else list(ids)
    z = np.asarray(rows, dtype=int).reshape(-1, 6)
    zone = np.repeat(np.arange(len(z)), 2)
    return _table(zone, z[:, [0, 1]].ravel(), z[:, [2, 4]].ravel(), z[:, [3, 5]].ravel(),
                  itineraries, ids)


def _table(zone, veh, lo, hi, itineraries, ids) -> PlaceTable:
    """The table from occupancy rows: one itinerary's overlapping or touching ranges in one
    zone merged, zones of one itinerary dropped, zones renumbered."""
    zone, veh = np.asarray(zone, dtype=np.int64), np.asarray(veh, dtype=int)
    lo, hi = np.asarray(lo, dtype=int), np.asarray(hi, dtype=int)
    if zone.size:
        o = np.lexsort((lo, veh, zone))
        zone, veh, lo, hi = zone[o], veh[o], lo[o], hi[o]
        gid = zone * max(len(itineraries), 1) + veh
        grp = np.cumsum(np.r_[True, gid[1:] != gid[:-1]])
        big = int(hi.max()) + 2
        reach = np.maximum.accumulate(hi + grp * big) - grp * big
        s = np.flatnonzero(np.r_[True, (gid[1:] != gid[:-1]) | (lo[1:] > reach[:-1] + 1)])
        zone, veh, lo, hi = zone[s], veh[s], lo[s], np.maximum.reduceat(hi, s)
        start = np.flatnonzero(np.r_[True, zone[1:] != zone[:-1]])
        many = np.minimum.reduceat(veh, start) != np.maximum.reduceat(veh, start)
        keep = np.repeat(many, np.diff(np.r_[start, zone.size]))
        zone, veh, lo, hi = zone[keep], veh[keep], lo[keep], hi[keep]
    new = np.r_[True, zone[1:] != zone[:-1]] if zone.size else np.zeros(0, dtype=bool)
    ptr = np.r_[np.flatnonzero(new), zone.size].astype(int)
    entry = np.array([itineraries[v].bounds_m[f] for v, f in zip(veh.tolist(), lo.tolist())])
    exit_ = np.array([itineraries[v].bounds_m[f + 1] for v, f in zip(veh.tolist(),
                                                                      hi.tolist())])
    vl, fl = veh.tolist(), lo.tolist()
    keys = tuple(place_key(ids, itineraries, vl[i:j], fl[i:j])
                 for i, j in zip(ptr[:-1].tolist(), ptr[1:].tolist()))
    occ_ids = tuple(zip((ids[v] for v in vl), fl))
    arrays = [readonly(x) for x in (ptr, veh, lo, hi, entry.astype(float),
                                    exit_.astype(float))]
    return PlaceTable(*arrays, keys, occ_ids)


def crossing_sequences(problem, times_s: np.ndarray, keys) -> tuple[dict, np.ndarray]:
    """The crossing order of a schedule's zones, and its consecutive rows.

    Every zone's occupancies sorted by entry time (then exit) in ``times_s`` (flat, the
    problem's layout): a verified plan keeps every two occupancies of different vehicles
    apart, so this is the zone's sequence, in ``O(k log k)`` per zone.

    Returns
    -------
    order
        ``{zone key: occupancy identities in crossing order}`` (``keys`` a
        :class:`ZoneKeys`; plain keys name the occupancies ``(vehicle id, local first)``).
    links
        ``(L, 2)`` occupancy indices ``(first, second)`` of the consecutive occupancies of
        different vehicles in every sequence: the rows the others follow from by
        transitivity (a vehicle's own occupancies of a zone follow its path).
    """
    if problem.n_zones == 0:
        return {}, np.zeros((0, 2), dtype=int)
    veh, zone = problem.occupancy_vehicle, problem.occupancy_zone
    t = np.asarray(times_s)[problem.occupancy_time_indices()]
    seq = np.lexsort((t[:, 1], t[:, 0], zone))
    a, b = seq[:-1], seq[1:]
    link = (zone[a] == zone[b]) & (veh[a] != veh[b])
    table, index = getattr(keys, "table", None), getattr(keys, "table_index", None)
    rank = None
    if table is not None and index is not None and len(index) == veh.size:
        rank = np.full(table.n_occupancies, -1, dtype=int)
        rank[np.asarray(index)[seq]] = np.arange(veh.size) - problem.zone_offsets[zone[seq]]
        ids, index = table.occupancy_ids, np.asarray(index)

        def names(idx):
            return [ids[i] for i in index[idx].tolist()]
    else:
        table, occ = None, occupancy_ids(problem, keys)

        def names(idx):
            return [occ[i] for i in np.asarray(idx).tolist()]
    order = Sequences(keys, names, readonly(seq), problem.zone_offsets, table,
                      None if rank is None else readonly(rank))
    return order, np.stack([a[link], b[link]], axis=1)


def occupancy_ids(problem, keys) -> tuple:
    """The identities of ``problem``'s occupancies: ``keys.occupancies`` (a
    :class:`ZoneKeys`), else ``(vehicle id, first segment)`` in the problem's numbering."""
    occ = getattr(keys, "occupancies", ())
    if len(occ) == problem.n_occupancies:
        return occ
    ids = problem.vehicle_ids
    return tuple(zip((ids[v] for v in problem.occupancy_vehicle.tolist()),
                     problem.occupancy_segments[:, 0].tolist()))


def sequence_ranks(problem, keys, previous: dict | None) -> np.ndarray:
    """Per occupancy of ``problem``, its place in ``previous``'s sequence of its zone
    (``{zone key: occupancy identities}``, :func:`crossing_sequences`), or −1 where the
    previous order has no such zone or occupancy."""
    rank = np.full(problem.n_occupancies, -1, dtype=int)
    if not previous or not keys:
        return rank
    table = getattr(keys, "table", None)
    if table is not None and getattr(previous, "table", None) is table:
        return previous.table_rank[keys.table_index]  # the same table: by its indices
    occ = occupancy_ids(problem, keys)
    off = problem.zone_offsets.tolist()
    for z, key in enumerate(keys):
        seq = previous.get(key)
        if seq is None:
            continue
        where = {o: r for r, o in enumerate(seq)}
        for o in range(off[z], off[z + 1]):
            rank[o] = where.get(occ[o], -1)
    return rank
