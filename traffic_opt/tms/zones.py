"""Conflict zones between itineraries, in the itineraries' global segment numbering."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ..errors import InfeasibleError
from ..geometry.conflicts import LaneProximity, find_conflicts
from ..geometry.roadmap import Roadmap
from .itinerary import Itinerary

__all__ = ["zone_table"]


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
