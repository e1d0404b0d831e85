"""Schedule-level checks: speed bounds, segment times, zone occupancies, stored times.

The segment times are recomputed from the speeds alone (:func:`vehicle_times`), never taken
from solver output or from :meth:`~traffic_opt.Problem.entry_times`.
"""

from __future__ import annotations

import numpy as np

from ..problem import Problem
from .report import REL_TOL, TIME_TOL_S, Violation

__all__ = ["check_schedule", "check_stored_times", "check_zones", "vehicle_times"]


def vehicle_times(problem: Problem, speed: np.ndarray) -> list[np.ndarray]:
    """Per vehicle, its segment entry times and arrival time, from the speeds alone."""
    # Recomputed vehicle by vehicle with a plain cumulative sum, on purpose independent of
    # Problem.entry_times used by the formulations.
    out = []
    for i, v in enumerate(problem.vehicles):
        seg = speed[problem.offsets[i] : problem.offsets[i + 1]]
        out.append(v.release_time_s + np.concatenate(([0.0], np.cumsum(v.length_m / seg))))
    return out


def check_schedule(problem, speed, out, checks, figures):
    """Speed bounds; the :func:`vehicle_times`, or ``None`` if the speeds are malformed.

    Like every check here: appends its name to ``checks``, its findings to ``out`` (a list
    of :class:`~.report.Violation`) and its measured figures to the dict ``figures``.
    """
    checks.append("speed_bounds")
    speed = np.asarray(speed, dtype=float)
    if speed.shape != (problem.n_segments,) or not np.all(np.isfinite(speed)):
        out.append(Violation("format", "speeds must be finite, one per segment"))
        return None
    ids = problem.vehicle_ids
    lo = problem.v_min_mps * (1 - REL_TOL)
    hi = problem.v_max_mps * (1 + REL_TOL)
    for k in np.flatnonzero((speed < lo) | (speed > hi)):
        i = int(problem.segment_vehicle[k])
        seg = int(k - problem.offsets[i])
        out.append(
            Violation(
                "speed_bound",
                f"vehicle {ids[i]!r} segment {seg}: speed {speed[k]:.6g} m/s outside "
                f"[{problem.v_min_mps[k]:.6g}, {problem.v_max_mps[k]:.6g}]",
                vehicle=ids[i],
                segment=seg,
                value=float(speed[k]),
            )
        )
    return vehicle_times(problem, speed)


def check_zones(problem, times, order_first, out, checks, figures):
    """Zone occupancies (clearance time, vehicles inside at the start) and the stated order.

    ``times`` are the :func:`vehicle_times`; ``order_first`` the schedule's first vehicle
    per pairwise conflict (``None``: not checked). A two-vehicle zone is checked as a pair,
    vectorised over all such zones; a zone of ``k ≥ 3`` occupancies by its intervals sorted
    by entry time, in ``O(k log k)``: an occupancy is separated from every earlier one of
    another vehicle iff it enters at least the clearance time after the latest exit among
    them (the latest two exits of distinct vehicles are kept, because a vehicle never
    excludes itself). Violations name the zone (``Violation.conflict``: its index in
    ``problem.conflicts``).
    """
    checks.append("zones")
    ct = problem.clearance_time_s
    if problem.n_conflicts == 0:
        figures["min_zone_gap_s"] = float("inf")
        return
    # Indices are derived here from the occupancies' own data.
    flat = np.concatenate(times)
    start = np.concatenate(([0], np.cumsum([t.size for t in times])))
    occ_veh = problem.occupancy_vehicle
    occ_seg = problem.occupancy_segments
    base = start[occ_veh]
    entry = flat[base + occ_seg[:, 0]]
    exit_ = flat[base + occ_seg[:, 1] + 1]
    size = np.diff(problem.zone_offsets)
    pair_occ = problem.pair_occupancies
    pair_zone = problem.pair_zone
    two = size[pair_zone] == 2
    gaps = [_pair_zones(problem, entry, exit_, pair_occ[two], out)]
    for z in np.flatnonzero(size > 2):
        gaps.append(_sorted_zone(problem, int(z), entry, exit_, out))
    figures["min_zone_gap_s"] = float(min(gaps)) - ct
    if order_first is not None:
        _check_stated_order(problem, entry, exit_, np.asarray(order_first, dtype=int), out)


def _pair_zones(problem, entry, exit_, occ, out) -> float:
    """Two-vehicle zones (``occ``: their occupancy pairs), vectorised; the smallest gap."""
    if occ.size == 0:
        return float("inf")
    ids = problem.vehicle_ids
    ct = problem.clearance_time_s
    zone = problem.occupancy_zone[occ[:, 0]]
    veh = problem.occupancy_vehicle[occ]
    en, ex = entry[occ], exit_[occ]  # (P, 2)
    a_first_gap = en[:, 1] - ex[:, 0]
    b_first_gap = en[:, 0] - ex[:, 1]
    gap = np.maximum(a_first_gap, b_first_gap)
    actual_first = np.where(a_first_gap >= b_first_gap, veh[:, 0], veh[:, 1])
    overlap = gap < ct - TIME_TOL_S
    for p in np.flatnonzero(overlap):
        ia, ib = veh[p]
        out.append(
            Violation(
                "overlap",
                f"zone {zone[p]}: {ids[ia]!r} occupies [{en[p, 0]:.6f}, {ex[p, 0]:.6f}] s and "
                f"{ids[ib]!r} [{en[p, 1]:.6f}, {ex[p, 1]:.6f}] s; they overlap or are "
                f"closer than the clearance time {ct} s (gap {gap[p]:.3g} s)",
                conflict=int(zone[p]),
                value=float(gap[p]),
                limit=ct,
            )
        )
    inside = problem.occupancy_segments[occ][:, :, 0] == 0
    for p in np.flatnonzero(~overlap & inside.all(axis=1)):
        out.append(
            Violation(
                "overlap", f"zone {zone[p]}: both vehicles start inside it", conflict=int(zone[p])
            )
        )
    one_inside = ~overlap & (inside.sum(axis=1) == 1)
    inside_vehicle = np.where(inside[:, 0], veh[:, 0], veh[:, 1])
    for p in np.flatnonzero(one_inside & (actual_first != inside_vehicle)):
        out.append(
            Violation(
                "order",
                f"zone {zone[p]}: {ids[inside_vehicle[p]]!r} starts inside the zone but "
                "crosses second",
                vehicle=ids[inside_vehicle[p]],
                conflict=int(zone[p]),
            )
        )
    return float(gap.min())


def _sorted_zone(problem, z: int, entry, exit_, out) -> float:
    """One zone of ``k ≥ 3`` occupancies by sorted intervals; its smallest gap between
    occupancies of different vehicles (exact when no two overlap)."""
    ids = problem.vehicle_ids
    ct = problem.clearance_time_s
    lo, hi = problem.zone_offsets[z], problem.zone_offsets[z + 1]
    en, ex = entry[lo:hi], exit_[lo:hi]
    veh = problem.occupancy_vehicle[lo:hi]
    inside = problem.occupancy_segments[lo:hi, 0] == 0
    order = np.lexsort((ex, en))
    # The loop reads Python floats (numpy scalar indexing cost 4x more on 8,000 zones).
    en_l, ex_l, veh_l = en.tolist(), ex.tolist(), veh.tolist()
    # (latest exit, its vehicle) and the latest exit of another vehicle than that one.
    best_t, best_v, other_t = -np.inf, -1, -np.inf
    best_j = other_j = -1
    min_gap = np.inf
    overlapping = False
    for j in order.tolist():
        v = veh_l[j]
        prev_t, prev_j = (other_t, other_j) if v == best_v else (best_t, best_j)
        if prev_j >= 0:
            gap = en_l[j] - prev_t
            if gap < min_gap:
                min_gap = gap
            if gap < ct - TIME_TOL_S and not overlapping:
                overlapping = True
                pv = veh_l[prev_j]
                out.append(
                    Violation(
                        "overlap",
                        f"zone {z}: {ids[pv]!r} occupies [{en[prev_j]:.6f}, "
                        f"{ex[prev_j]:.6f}] s and {ids[v]!r} [{en[j]:.6f}, {ex[j]:.6f}] s; "
                        f"they overlap or are closer than the clearance time {ct} s "
                        f"(gap {gap:.3g} s)",
                        conflict=z,
                        value=float(gap),
                        limit=ct,
                    )
                )
        if ex_l[j] > best_t:
            if v != best_v:
                other_t, other_j = best_t, best_j
            best_t, best_v, best_j = ex_l[j], v, j
        elif v != best_v and ex_l[j] > other_t:
            other_t, other_j = ex_l[j], j
    starters = sorted(set(veh[inside].tolist()))
    if len(starters) > 1 and not overlapping:
        names = " and ".join(repr(ids[i]) for i in starters)
        out.append(
            Violation("overlap", f"zone {z}: vehicles {names} both start inside it", conflict=z)
        )
    elif len(starters) == 1 and not overlapping:
        i = starters[0]
        first_in = en[inside & (veh == i)].min()
        if np.any((veh != i) & (en < first_in)):
            out.append(
                Violation(
                    "order",
                    f"zone {z}: {ids[i]!r} starts inside the zone but crosses second",
                    vehicle=ids[i],
                    conflict=z,
                )
            )
    return float(min_gap)


def _check_stated_order(problem, entry, exit_, stated, out) -> None:
    """The stated first vehicle of every pairwise conflict against the times (zones without
    an overlap: those with one are reported already)."""
    ids = problem.vehicle_ids
    occ = problem.pair_occupancies
    veh = problem.conflict_vehicles
    en, ex = entry[occ], exit_[occ]
    a_first_gap = en[:, 1] - ex[:, 0]
    b_first_gap = en[:, 0] - ex[:, 1]
    actual_first = np.where(a_first_gap >= b_first_gap, veh[:, 0], veh[:, 1])
    bad_zone = {v.conflict for v in out if v.kind == "overlap"}
    reported = set()
    for p in np.flatnonzero(stated != actual_first):
        z = int(problem.pair_zone[p])
        if z in bad_zone or z in reported:
            continue
        reported.add(z)
        out.append(
            Violation(
                "order",
                f"zone {z}: the stated order has {ids[stated[p]]!r} first, "
                f"but the times have {ids[actual_first[p]]!r} first",
                conflict=z,
            )
        )


def check_stored_times(problem, times, stored, out, checks):
    """The times a plan file states (``stored``, per vehicle) against the :func:`vehicle_times`."""
    checks.append("stored_times")
    ids = problem.vehicle_ids
    for i, (t, s) in enumerate(zip(times, stored)):
        s = np.asarray(s, dtype=float)
        if s.shape != t.shape or not np.all(
            np.abs(s - t) <= TIME_TOL_S + REL_TOL * np.abs(t) + 1e-9
        ):
            out.append(
                Violation(
                    "times",
                    f"vehicle {ids[i]!r}: the stored times do not follow from the speeds",
                    vehicle=ids[i],
                )
            )
