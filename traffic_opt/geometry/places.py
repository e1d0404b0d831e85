"""Same-direction sharing: the stretches two vehicles share, and zones per place on them.

Two vehicles that drive the same lanes (the same lane index, so the same direction) share a
*stretch*: consecutive lanes at one offset ``δ`` between their arc lengths, on which their
near points form a band ``|s_b − s_a − δ| ≤ w`` (``w``: the widest proximity band of the
stretch's lanes). :func:`shared_stretches` finds them per pair of vehicles.

Two ways to turn them into zones:

* per pair (:func:`pair_tiles`): each pair's stretch is cut into tiles of ``follow_tile_m``
  along the first vehicle's path, one two-vehicle zone per tile. The zone count grows with
  the pairs of vehicles times the tiles: ~113,000 zones for 100 jam AGVs.
* per place (:func:`lane_tiles`, the default of :func:`~traffic_opt.geometry.find_conflicts`):
  every shared lane is cut into tiles of about ``follow_tile_m`` in its own arc length, and
  each tile is ONE zone whose occupancies are every vehicle that drives that lane: its
  segments covering the tile widened by ``e = w/2 + h`` on both sides. The zone count grows
  with the lanes, the occupancies with (vehicle, lane) pairs.

Why a place tile covers every near pair of a stretch. Let A be at ``s_a``, B at ``s_b``
with ``|s_b − δ − s_a| ≤ w``. Their midpoint ``m = (s_a + s_b − δ) / 2`` (in A's arc length)
lies on a lane ``L`` of the stretch, in some tile ``[t0, t1]`` of it. B's arc length on
``L`` is A's plus ``δ``, and both ``|s_a − m|`` and ``|s_b − δ − m|`` are at most ``w/2``,
so both lie in their occupancy of that tile (the ``h`` absorbs the stretch bounds'
tolerance). Hence every pair the per-pair tiles exclude is excluded by some place tile. The
extent of an occupancy, ``T + w + 2h``, is about that of the per-pair tiles (``T`` for the
first vehicle, ``T + 2w`` for the second), so followers keep about the same spacing.
"""

from __future__ import annotations

import numpy as np

from ..errors import InfeasibleError
from ..problem import Conflict
from .routing import concatenated_ranges

__all__ = ["lane_tiles", "pair_tiles", "place_conflicts", "shared_stretches"]


def shared_stretches(pair, off_a, off_b, lane, proximity, roadmap):
    """Shared same-direction stretches ``(pair, δ, S0, S1, w)`` with ``S`` in A's arc length,
    and the widest ``w`` of any stretch through each lane, shape ``(n_lanes,)``.

    The inputs are the join rows whose box pairs a lane with itself: two vehicles that drive
    the same lane at offsets ``o_a``, ``o_b`` have ``δ = o_b − o_a``; consecutive shared
    lanes with the same δ join into one stretch. Stretches come sorted by pair. Returns
    ``(None, None)`` when no lane is shared.
    """
    if pair.size == 0:
        return None, None
    p = pair
    delta = off_b - off_a
    s0 = off_a
    s1 = s0 + roadmap.lane_length_m[lane]
    # One row per (pair, lane) — boxes repeat them — then group by (pair, δ) and contiguity.
    key = np.round(delta, 6)
    order = _group_order(p, delta, s0)
    if order is None:
        order = np.lexsort((s0, key, p))
    p, key, delta, s0, s1, lane = (x[order] for x in (p, key, delta, s0, s1, lane))
    new = np.ones(p.size, dtype=bool)
    new[1:] = (p[1:] != p[:-1]) | (key[1:] != key[:-1])
    # Within a (pair, δ) group a gap between lanes starts a new stretch (running max of the
    # lane ends per group: offsetting by the group index keeps groups apart).
    grp = np.cumsum(new)
    big = float(s1.max() + 1.0)
    reach = np.maximum.accumulate(s1 + grp * big) - grp * big
    new[1:] |= s0[1:] > reach[:-1] + 1e-6
    starts = np.flatnonzero(new)
    w = np.maximum.reduceat(proximity.band_m[lane], starts)
    lane_w = np.zeros(len(roadmap.lanes))
    np.maximum.at(lane_w, lane, w[np.cumsum(new) - 1])
    st = (p[starts], delta[starts], s0[starts], np.maximum.reduceat(s1, starts), w)
    return st, lane_w


def _group_order(p, delta, s0):
    """``np.lexsort((s0, round(δ, 6), p))`` by one stable sort of an integer key when the
    rows already come by increasing ``s0`` within every (pair, δ) (the join lists a
    vehicle's occurrences along its route): 4 times faster on the 4.4 million rows of 300
    jam AGVs. ``None`` when the key does not fit or the rows are not so ordered."""
    micro = np.rint(delta * 1e6)  # round(δ, 6) is micro / 1e6: the same groups and order
    span = float(np.abs(micro).max(initial=0.0)) + 1.0
    if span >= 2.0**35 or int(p.max(initial=0)) >= 2**26:
        return None
    key = p.astype(np.int64) * 2**36 + (micro.astype(np.int64) + 2**35)
    order = np.argsort(key, kind="stable")
    k, s = key[order], s0[order]
    if np.any((k[1:] == k[:-1]) & (s[1:] < s[:-1])):
        return None
    return order


def pair_tiles(st, tile_m):
    """Per-pair zones along each stretch: A in ``[S0 + kT, S0 + (k+1)T]``, B in the same
    shifted by δ and widened by ``w``; ``(pair, a0, a1, b0, b1)`` or ``None``."""
    if st is None:
        return None
    sp, delta, s0, s1, w = st
    n = np.maximum(1, np.ceil((s1 - s0) / tile_m - 1e-9)).astype(int)
    r = np.repeat(np.arange(sp.size), n)
    k = concatenated_ranges(n)
    a0 = s0[r] + k * tile_m
    a1 = np.minimum(a0 + tile_m, s1[r])
    b0 = np.maximum(a0 + delta[r] - w[r], s0[r] + delta[r])
    b1 = np.minimum(a1 + delta[r] + w[r], s1[r] + delta[r])
    return sp[r], a0, a1, b0, b1


def lane_tiles(occ, lane_w, lane_length_m, tile_m, h):
    """Zones per place: every shared lane cut into ``ceil(ℓ / T)`` equal tiles, each with an
    occupancy per occurrence of the lane on a route.

    Parameters
    ----------
    occ
        The routes' lane occurrences (:class:`~traffic_opt.geometry.conflicts.LaneOccurrences`).
    lane_w
        Per lane, the widest band of a stretch through it (0: not shared, no tiles).
    lane_length_m, tile_m, h
        Lane lengths, the target tile length and the proximity resolution.

    Returns
    -------
    tuple of numpy.ndarray
        ``(zone, vehicle, lo, hi)`` per occupancy: the zone's index (tiles numbered lane by
        lane), the vehicle and the occupied arc lengths along its path, sorted by zone and
        then by vehicle.
    """
    lanes = np.flatnonzero(lane_w > 0)
    length = lane_length_m[lanes]
    n = np.maximum(1, np.ceil(length / tile_m - 1e-9)).astype(int)
    tile_first = np.concatenate(([0], np.cumsum(n)))[:-1]
    count = np.diff(occ.lane_ptr)[lanes]  # occurrences of each shared lane (>= 2 vehicles)
    # occurrence × tile of its lane
    row, pos = _expand(occ.lane_ptr[lanes], count)
    o = occ.by_lane[pos]
    t_count = n[row]
    r2, k = _expand(np.zeros(row.size, dtype=int), t_count)
    o, li = o[r2], row[r2]
    step = length[li] / n[li]
    ext = lane_w[lanes][li] / 2 + h + 1e-6
    lo = occ.offset_m[o] + k * step - ext
    hi = occ.offset_m[o] + (k + 1) * step + ext
    zone = tile_first[li] + k
    veh = occ.vehicle[o]
    order = np.lexsort((lo, veh, zone))
    return zone[order], veh[order], lo[order], hi[order]


def _expand(start, count):
    row = np.repeat(np.arange(count.size), count)
    return row, np.repeat(start, count) + concatenated_ranges(count)


def place_conflicts(zone, veh, k0, k1, ids) -> tuple[Conflict, ...]:
    """The place tiles as :class:`Conflict` objects with k occupancies.

    Rows ``(zone, vehicle, first, last)`` sorted by zone, vehicle and start (as
    :func:`lane_tiles` returns them, the arc lengths mapped to inclusive segment ranges).
    Overlapping or touching ranges of one vehicle in one tile (a route that comes back within
    the tile's reach) are merged into one occupancy; a tile left with one vehicle is dropped.

    Raises
    ------
    InfeasibleError
        If two vehicles both start inside one tile (neither can leave it first).
    """
    if zone.size == 0:
        return ()
    nv = len(ids)
    gid = zone.astype(np.int64) * max(nv, 1) + veh
    big = int(k1.max()) + 2
    grp = np.cumsum(np.r_[True, gid[1:] != gid[:-1]])
    reach = np.maximum.accumulate(k1 + grp * big) - grp * big
    new = np.r_[True, (gid[1:] != gid[:-1]) | (k0[1:] > reach[:-1] + 1)]
    s = np.flatnonzero(new)
    zone, veh, first, last = zone[s], veh[s], k0[s], np.maximum.reduceat(k1, s)
    start = np.flatnonzero(np.r_[True, zone[1:] != zone[:-1]])
    vmin = np.minimum.reduceat(veh, start)
    vmax = np.maximum.reduceat(veh, start)
    inside = np.add.reduceat((first == 0).astype(int), start)
    bad = np.flatnonzero(inside > 1)
    if bad.size:
        rows = np.flatnonzero((zone == zone[start[bad[0]]]) & (first == 0))[:2]
        a, b = (ids[int(v)] for v in veh[rows])
        raise InfeasibleError(
            f"vehicles {a!r} and {b!r} both start inside the same conflict zone (a lane "
            f"tile both drive, segments {first[rows[0]]}-{last[rows[0]]} of {a!r}, "
            f"{first[rows[1]]}-{last[rows[1]]} of {b!r}): neither can leave it first",
            vehicles=(a, b),
        )
    ends = np.r_[start[1:], zone.size]
    names = [ids[v] for v in veh.tolist()]
    ranges = list(zip(first.tolist(), last.tolist()))
    return tuple(
        Conflict(tuple(names[i:j]), tuple(ranges[i:j]))
        for i, j, lo, hi in zip(start.tolist(), ends.tolist(), vmin.tolist(), vmax.tolist())
        if lo != hi
    )
