"""Synthetic problems on straight crossing lanes, with their plane geometry.

Half of the vehicles drive east on horizontal lanes, the other half north on vertical lanes.
Where an eastbound and a northbound path cross, the segments within ``zone_half_width_m`` of
the crossing point form a conflict zone: two points at distances d1, d2 from the crossing are
``sqrt(d1² + d2²)`` apart, so footprints of radius r can only touch when both are within
``2 r + margin``. These problems are the benchmark and property-test workload of Step 1 and
need no map; warehouse scenarios come from :mod:`traffic_opt.geometry`.
"""

from __future__ import annotations

import numpy as np

from .errors import ProblemError
from .problem import Conflict, Geometry, PathGeometry, Problem, Vehicle

__all__ = ["crossing_lanes"]


def crossing_lanes(
    n_vehicles: int = 4,
    *,
    n_segments: int = 20,
    segment_length_m: float = 1.0,
    lane_spacing_m: float = 3.0,
    v_min_mps: float = 0.05,
    v_max_mps: float = 1.5,
    footprint_radius_m: float = 0.6,
    margin_m: float = 0.1,
    release_spread_s: float = 0.0,
    a_max_mps2: float | None = None,
    j_max_mps3: float | None = None,
    seed: int | None = 0,
) -> Problem:
    """A grid of crossing one-way lanes.

    Parameters
    ----------
    n_vehicles
        Number of vehicles (≥ 1); ``ceil(n/2)`` drive east, the rest north.
    n_segments, segment_length_m
        Every path has this many segments of this length.
    lane_spacing_m
        Distance between neighbouring parallel lanes.
    v_min_mps, v_max_mps
        Speed bounds of every segment.
    footprint_radius_m, margin_m
        Footprint radius and extra safety margin used to cut the zones.
    release_spread_s
        Release times drawn uniformly from ``[0, release_spread_s]``.
    a_max_mps2, j_max_mps3
        Optional drivability limits given to every vehicle.
    seed
        Seed of the random offsets (``None``: fresh randomness).

    Returns
    -------
    Problem
        With a ``geometry`` block (straight polylines).
    """
    for name, value, ok in (
        ("n_vehicles", n_vehicles, isinstance(n_vehicles, int) and n_vehicles >= 1),
        ("n_segments", n_segments, isinstance(n_segments, int) and n_segments >= 1),
        ("segment_length_m", segment_length_m, segment_length_m > 0),
        ("lane_spacing_m", lane_spacing_m, lane_spacing_m > 0),
        ("v_min_mps", v_min_mps, 0 < v_min_mps <= v_max_mps),
        ("footprint_radius_m", footprint_radius_m, footprint_radius_m > 0),
        ("release_spread_s", release_spread_s, release_spread_s >= 0),
    ):
        if not ok:
            raise ProblemError(f"invalid value {value!r}", name)
    rng = np.random.default_rng(seed)
    n_east = (n_vehicles + 1) // 2
    n_north = n_vehicles - n_east
    path_len = n_segments * segment_length_m
    w = 2 * footprint_radius_m + margin_m
    lanes = lane_spacing_m * np.arange(max(n_east, n_north))
    # Every path spans the whole grid with room to spare at both ends, so no path starts or
    # ends inside a zone (Theorem 1's well-formedness) and every east/north pair crosses.
    end_room = w + segment_length_m
    slack = path_len - lanes[-1] - 2 * end_room
    if slack < 0:
        raise ProblemError(
            f"paths of {path_len:g} m are too short for {lanes.size} lanes {lane_spacing_m:g} m "
            f"apart; use at least {int(np.ceil((lanes[-1] + 2 * end_room) / segment_length_m))}"
            " segments",
            "n_segments",
        )
    starts = end_room + rng.uniform(0, slack, size=n_vehicles)
    rel = rng.uniform(0, release_spread_s, size=n_vehicles)

    vehicles, paths = [], {}
    s = np.linspace(0.0, path_len, 2)
    for i in range(n_vehicles):
        vid = f"agv{i + 1}"
        east = i < n_east
        lane = lanes[i if east else i - n_east]
        pos = -starts[i] + s  # coordinate along the direction of travel
        x, y = (pos, np.full(2, lane)) if east else (np.full(2, lane), pos)
        paths[vid] = PathGeometry(s.copy(), x, y)
        vehicles.append(
            Vehicle(
                vid,
                length_m=np.full(n_segments, segment_length_m),
                v_min_mps=np.full(n_segments, v_min_mps),
                v_max_mps=np.full(n_segments, v_max_mps),
                release_time_s=float(rel[i]),
                a_max_mps2=a_max_mps2,
                j_max_mps3=j_max_mps3,
            )
        )
    conflicts = []
    for i in range(n_east):
        for j in range(n_east, n_vehicles):
            # Eastbound i (y = lanes[i]) meets northbound j (x = lanes[j - n_east]).
            s_i = lanes[j - n_east] + starts[i]
            s_j = lanes[i] + starts[j]
            ri = _zone_range(s_i, w, segment_length_m, n_segments)
            rj = _zone_range(s_j, w, segment_length_m, n_segments)
            if ri is not None and rj is not None:
                conflicts.append(Conflict((f"agv{i + 1}", f"agv{j + 1}"), (ri, rj)))
    return Problem(
        tuple(vehicles),
        tuple(conflicts),
        geometry=Geometry(footprint_radius_m, paths),
    )


def _zone_range(s_cross: float, w: float, seg_len: float, n: int):
    """Inclusive range of segments overlapping the open interval (s_cross − w, s_cross + w)."""
    lo, hi = s_cross - w, s_cross + w
    if hi <= 0 or lo >= n * seg_len:
        return None
    first = max(int(np.floor(lo / seg_len)), 0)
    last = min(int(np.ceil(hi / seg_len)) - 1, n - 1)
    return (first, last)
