"""Blocks (openTCS's "one vehicle at a time in a set of lanes") as one zone each.

A block is a place: every vehicle whose route uses one of its lanes occupies it over the
segments that overlap those lanes, and no two vehicles may be inside at once. So a block is
ONE conflict zone with k occupancies (:class:`~traffic_opt.problem.Conflict`), instead of a
two-vehicle zone for every pair of vehicles and every pair of its lanes. A vehicle that
enters the block twice (its route leaves it and comes back) has two occupancies; ranges that
touch (consecutive lanes of the block) are one.

:func:`~traffic_opt.geometry.find_conflicts` writes these zones for ``follow_zones="place"``
(the scenarios' and the receding-horizon TMS's); with ``"pair"`` the block's lane pairs
stay proximity boxes (:attr:`LaneProximity.box_block
<traffic_opt.geometry.conflicts.LaneProximity.box_block>`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..errors import InfeasibleError
from ..problem import Conflict
from .roadmap import Roadmap

__all__ = ["block_conflicts"]


def block_conflicts(
    roadmap: Roadmap,
    ids: Sequence[str],
    occ_vehicle: np.ndarray,
    occ_lane: np.ndarray,
    occ_offset_m: np.ndarray,
    seg_range: Callable,
) -> tuple[Conflict, ...]:
    """One zone per block that at least two vehicles use, in the roadmap's block order.

    Parameters
    ----------
    ids
        The vehicle ids.
    occ_vehicle, occ_lane, occ_offset_m
        Every (vehicle, lane) of the routes and the lane's start along the vehicle's path.
    seg_range
        ``seg_range(v, lo, hi) -> (first, last)``: the inclusive segment range of vehicles
        ``v`` over arc lengths ``[lo, hi]`` (vectorised), as
        :func:`~traffic_opt.geometry.find_conflicts` maps its boxes.

    Raises
    ------
    InfeasibleError
        If two vehicles both start inside one block (neither could leave it first).
    """
    length = roadmap.lane_length_m
    out = []
    for name, lane_ids in roadmap.blocks.items():
        lanes = np.array([roadmap.lane_index[x] for x in lane_ids], dtype=int)
        o = np.flatnonzero(np.isin(occ_lane, lanes))
        if np.unique(occ_vehicle[o]).size < 2:
            continue
        v = occ_vehicle[o]
        first, last = seg_range(v, occ_offset_m[o], occ_offset_m[o] + length[occ_lane[o]])
        order = np.lexsort((first, v))
        v, first, last = v[order], first[order], last[order]
        # runs per vehicle: a range that starts within (or right after) the previous one joins
        reach = last.copy()
        new = np.ones(v.size, dtype=bool)
        for r in range(1, v.size):
            if v[r] == v[r - 1] and first[r] <= reach[r - 1] + 1:
                new[r] = False
                reach[r] = max(reach[r - 1], last[r])
        starts = np.flatnonzero(new)
        ends = np.append(starts[1:], v.size) - 1
        rv, rf, rl = v[starts], first[starts], reach[ends]
        inside = np.unique(rv[rf == 0])
        if inside.size > 1:
            a, b = ids[inside[0]], ids[inside[1]]
            raise InfeasibleError(
                f"vehicles {a!r} and {b!r} both start inside block {name!r}: neither can "
                "leave it first",
                vehicles=(a, b),
            )
        out.append(
            Conflict(tuple(ids[k] for k in rv.tolist()), tuple(zip(rf.tolist(), rl.tolist())))
        )
    return tuple(out)
