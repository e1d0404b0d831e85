"""Linear kinematic rows on x = 1/v: sufficient (and necessary) conditions for drivability.

The Step-1 models are linear in the inverse speeds x (see :mod:`formulations.timing`). A
vehicle that carries an acceleration limit gets rows ``A x ≤ b`` here that keep the
piecewise-constant schedule smoothable within that limit (issue 6): consecutive speeds
within a ratio, no deep one-segment dips, acceleration from the start state and braking to
rest at the path ends. The start and end times come from
:func:`traffic_opt.kinematics.min_travel_time`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from traffic_opt.errors import ProblemError
from traffic_opt.kinematics import min_travel_time, rest_to_rest_time
from traffic_opt.problem import Problem

from .timing import bounds

__all__ = [
    "KINEMATIC_PARTS",
    "MIN_JERK_ACCEL_SHARE",
    "MIN_JERK_JERK_SHARE",
    "NOTCH_ROWS",
    "kinematic_constraints",
    "necessary_kinematic_constraints",
    "notch_ratio",
    "ramp_times",
    "rigid_boundaries",
    "speed_ratio",
    "zone_entry_mask",
]

# Min-jerk profiles need more peak acceleration than bang-bang ones for the same manoeuvre:
# rest to rest over a distance D in time T, min-jerk peaks at 10/sqrt(3)·D/T² ≈ 5.77 D/T²,
# constant-acceleration halves at 4 D/T². Planning with this share of a_max leaves that room.
MIN_JERK_ACCEL_SHARE = 4.0 / (10.0 / np.sqrt(3.0))


def speed_ratio(a_max_mps2: float, v_max_mps: np.ndarray, length_m: np.ndarray,
                share: float = MIN_JERK_ACCEL_SHARE) -> np.ndarray:
    """Largest admissible ratio ρ between the speeds of two consecutive segments.

    Changing speed from v to v/ρ (or back) over a distance ℓ needs an acceleration of at
    least |v² − v²/ρ²| / (2ℓ) ≤ v_max² (1 − 1/ρ²) / (2ℓ). Keeping that below a = share·a_max
    gives ρ = 1 / sqrt(1 − 2 a ℓ / v_max²), and no limit (∞) when 2 a ℓ ≥ v_max², i.e. when a
    full stop fits within ℓ. ℓ is the shorter of the two segments (the change is spread over
    about one segment length around their common boundary). ``share`` is the min-jerk share
    by default (what ``spline``, which keeps every segment time, needs); ``zone_spline``
    lets the boundaries between zones float and stays within a_max with ``share = 1``.
    """
    a = share * a_max_mps2
    q = 1.0 - 2.0 * a * length_m / v_max_mps**2
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(q > 0, 1.0 / np.sqrt(q), np.inf)


# Likewise for jerk: rest to rest over D in time T, min-jerk starts with |j| = 60 D/T³, the
# time-optimal jerk-limited (bang-bang jerk) profile needs 32 D/T³.
MIN_JERK_JERK_SHARE = 32.0 / 60.0

# Add the one-segment dip rows of :func:`notch_ratio` (issue 6: without them the kinematic
# LP needs the lexicographic stage 2 to stay within a_max after the spline).
NOTCH_ROWS = True


def notch_ratio(a_max_mps2: float, v_max_mps: np.ndarray, length_m: np.ndarray) -> np.ndarray:
    """Largest admissible depth r = x_k / x̄ of a one-segment speed dip ("notch").

    The ratio rows of :func:`speed_ratio` bound each boundary alone, so they allow
    v → v/ρ → v within one segment: the vehicle must then slow down *and* speed up around a
    single segment, and with every τ_k kept the spline needs far more than a_max there
    (measured on the warehouse scenarios: 1.5 → 0.93 → 1.5 m/s over 1 m, peak 1.4 m/s²).
    Derivation: against cruising at v, a dip of depth r = x_k·v over a segment of length ℓ
    loses ΔT = ℓ x_k (1 − 1/r); the position deviation D = v ΔT must build up within the
    segment's duration T = ℓ x_k (the knots pin it to 0 at the entry and to −D at the exit),
    which needs at least 4 D / T² = 4 v² (r − 1) / (ℓ r²) (bang-bang). That is not monotone in
    r (deep, long waits are easy again), so the convex, linear side is kept: r ≤ r₁, the
    smaller root of c r² − r + 1 = 0 with c = a ℓ / (4 v²), a = a_max (no min-jerk share: the
    spline spreads part of the dip into the neighbouring segments, measured peak 1.4 against
    2.1 predicted at r = 1.61). ∞ when c ≥ 1/4 (no real root: any dip fits).
    """
    c = a_max_mps2 * length_m / (4.0 * v_max_mps**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(c < 0.25, (1.0 - np.sqrt(np.maximum(1.0 - 4.0 * c, 0.0))) / (2.0 * c),
                        np.inf)


def zone_entry_mask(problem: Problem) -> np.ndarray:
    """Per flat segment k, whether a zone occupancy starts or ends at its entry, or it is
    the first segment of its path: the boundaries whose times the ``zone_spline``
    smoother keeps (besides the path ends and the rest nodes)."""
    mask = np.zeros(problem.n_segments + 1, dtype=bool)
    # All occupancies at once (a loop over the zones took 1.2 s at 300 jam AGVs).
    off = problem.offsets[problem.occupancy_vehicle]
    seg = problem.occupancy_segments
    mask[off + seg[:, 0]] = True
    mask[off + seg[:, 1] + 1] = True
    return mask[:-1] | np.isin(np.arange(problem.n_segments), problem.offsets[:-1])


def rigid_boundaries(problem: Problem) -> np.ndarray:
    """Per flat segment k, whether its entry is a *rigid* boundary: a zone boundary
    (:func:`zone_entry_mask`) next to another boundary whose time ``zone_spline`` keeps
    (a zone boundary or a path end one segment away). A speed change there cannot be
    spread over the neighbouring segments."""
    z = zone_entry_mask(problem)
    same = problem.segment_vehicle[1:] == problem.segment_vehicle[:-1]
    prev = np.r_[True, z[:-1] | ~same]  # (a path start has no ratio row)
    nxt = np.r_[z[1:] | ~same, True]  # the last segment's exit is the path end
    return z & (prev | nxt)


def _shares(problem: Problem, value, name: str) -> np.ndarray:
    """One share of a_max per vehicle from a number or a sequence, each in (0, 1]."""
    try:
        out = np.broadcast_to(np.asarray(value, dtype=float), (problem.n_vehicles,))
    except (TypeError, ValueError):
        raise ProblemError(f"expected a number or one per vehicle "
                           f"({problem.n_vehicles}), got {value!r}", name) from None
    if not np.all((out > 0) & (out <= 1)):
        raise ProblemError(f"expected shares of a_max in (0, 1], got {value!r}", name)
    return out


def _vehicle_array(problem: Problem, name: str, default: float | None = None) -> np.ndarray:
    """One attribute per vehicle as floats, NaN where it is ``None`` (and no default)."""
    fill = np.nan if default is None else float(default)
    return np.fromiter(
        (fill if (x := getattr(v, name)) is None else x for v in problem.vehicles),
        dtype=float, count=problem.n_vehicles,
    )


@dataclass(frozen=True)
class _Rows:
    """Rows of ``A x ≤ b`` under construction: COO triplets plus, per row, the sort key
    (vehicle, block, index) that puts every vehicle's rows together, block by block."""

    row: np.ndarray
    col: np.ndarray
    val: np.ndarray
    rhs: np.ndarray
    key: tuple[np.ndarray, np.ndarray, np.ndarray]


def _assemble(problem: Problem, parts: list[_Rows]) -> tuple[sp.csr_matrix, np.ndarray]:
    sizes = [p.rhs.size for p in parts]
    first = np.concatenate(([0], np.cumsum(sizes)))
    row = np.concatenate([p.row + f for p, f in zip(parts, first)] + [np.zeros(0, int)])
    col = np.concatenate([p.col for p in parts] + [np.zeros(0, int)])
    val = np.concatenate([p.val for p in parts] + [np.zeros(0)])
    rhs = np.concatenate([p.rhs for p in parts] + [np.zeros(0)])
    keys = [np.concatenate([p.key[i] for p in parts] + [np.zeros(0, int)]) for i in range(3)]
    order = np.lexsort((keys[2], keys[1], keys[0]))
    new_row = np.empty(order.size, dtype=int)
    new_row[order] = np.arange(order.size)
    a = sp.csr_matrix((val, (new_row[row], col)), shape=(rhs.size, problem.n_segments))
    return a, rhs[order]


def _range_rows(problem: Problem, flat_first: np.ndarray, count: np.ndarray, rhs, key) -> _Rows:
    """Rows ``−Σ ℓ_j x_j ≤ rhs`` over ``count[r]`` segments from flat index ``flat_first[r]``."""
    row = np.repeat(np.arange(count.size), count)
    col = np.repeat(flat_first - np.concatenate(([0], np.cumsum(count)[:-1])), count)
    col = col + np.arange(row.size)
    return _Rows(row, col, -problem.length_m[col], np.asarray(rhs, dtype=float), key)


def _legs(problem: Problem):
    """Per flat segment k, the stretch between rest nodes that holds it (the path ends and
    the vehicles' rest nodes, :attr:`~traffic_opt.problem.Vehicle.stop_boundaries`): the
    flat index of its first segment and the flat index one past its last."""
    first, stop = np.empty(problem.n_segments, dtype=int), np.empty(problem.n_segments, dtype=int)
    for i, v in enumerate(problem.vehicles):
        a, n = int(problem.offsets[i]), v.n_segments
        cuts = np.concatenate(([0], v.stop_boundaries, [n]))
        leg = np.searchsorted(cuts, np.arange(n), side="right") - 1
        first[a : a + n] = a + cuts[leg]
        stop[a : a + n] = a + cuts[leg + 1]
    return first, stop


def _stretch_sums(problem: Problem, values: np.ndarray, first: np.ndarray, stop: np.ndarray):
    """Per flat segment k, ``Σ values[first[k] : k + 1]`` and ``Σ values[k : stop[k]]``:
    per-vehicle cumulative sums from both path ends, so that a path without rest nodes
    gets the very sums (bit for bit) of a plain ``cumsum``."""
    veh = problem.segment_vehicle
    slot = np.arange(problem.n_segments) + veh  # time-layout index of each segment entry
    fwd = np.zeros(problem.n_segments + problem.n_vehicles)  # Σ before each entry
    bwd = np.zeros_like(fwd)  # Σ from each entry to the path end
    for i in range(problem.n_vehicles):
        a, b = problem.offsets[i], problem.offsets[i + 1]
        fwd[a + i + 1 : b + i + 1] = np.cumsum(values[a:b])
        bwd[a + i : b + i] = np.cumsum(values[a:b][::-1])[::-1]
    return fwd[slot + 1] - fwd[first + veh], bwd[slot] - bwd[stop + veh]


def _ramp(problem: Problem, a_mps2: np.ndarray, j_mps3: np.ndarray):
    """Per flat segment k: whether its vehicle has a finite ``a_mps2``, the first segment
    and the end of its stretch between rest nodes (:func:`_legs`), the least time from the
    start of the stretch to the end of k and from the entry of k to the stretch's end at
    rest, and the same at free flow (see :func:`_end_rows`). A stretch that starts at the
    path start starts from ``(v0, a0)``, one after a rest node from rest."""
    veh = problem.segment_vehicle
    off = problem.offsets
    free = problem.length_m / problem.v_max_mps
    first, stop = _legs(problem)
    starts = np.concatenate([v.segment_start_m for v in problem.vehicles])
    s_at = starts[np.arange(problem.n_segments) + veh]  # arc length at each segment entry
    end_m = s_at + problem.length_m
    origin_m = starts[first + veh]
    goal_m = starts[stop + veh]
    free_start, free_end = _stretch_sums(problem, free, first, stop)
    has = np.isfinite(a_mps2)[veh]
    a = np.where(has, a_mps2[veh], 1.0)
    j = j_mps3[veh]
    at_path_start = first == off[veh]
    a0 = np.where(at_path_start, _vehicle_array(problem, "a0_mps2")[veh], 0.0)
    v0 = np.where(at_path_start, _vehicle_array(problem, "v0_mps")[veh], 0.0)
    t_start = min_travel_time(end_m - origin_m, v0, a, j, np.nan_to_num(a0))
    t_end = min_travel_time(goal_m - s_at, 0.0, a, j)
    return has, first, stop, t_start, t_end, free_start, free_end


def _end_rows(problem: Problem, a_mps2: np.ndarray, j_mps3: np.ndarray) -> list[_Rows]:
    """Start and end rows of every vehicle with a finite acceleration limit ``a_mps2[i]``
    (and jerk limit ``j_mps3[i]``, NaN for none), on every stretch between rest nodes."""
    veh = problem.segment_vehicle
    off = problem.offsets
    local = np.arange(problem.n_segments) - off[veh]
    has, first, stop, t_start, t_end, free_start, free_end = _ramp(problem, a_mps2, j_mps3)
    # Start: Σ_{first≤j≤k} ℓ_j x_j ≥ t_min(S_{k+1} − S_first); only rows that bind beyond
    # v_max.
    k = np.flatnonzero(has & (t_start > free_start + 1e-12))
    start = _range_rows(problem, first[k], k - first[k] + 1, -t_start[k],
                        (veh[k], np.full(k.size, 3), local[k]))
    # End: Σ_{k≤j<stop} ℓ_j x_j ≥ t_min(S_stop − S_k) from rest (time reversal of a stop).
    k = np.flatnonzero(has & (t_end > free_end + 1e-12))
    end = _range_rows(problem, k, stop[k] - k, -t_end[k],
                      (veh[k], np.full(k.size, 4), local[k]))
    return [start, end, _stretch_rows(problem, a_mps2, j_mps3, has, first, stop)]


def _stretch_rows(problem: Problem, a_mps2, j_mps3, has, first, stop) -> _Rows:
    """Rest to rest over a stretch of length D next to a rest node: accelerating and
    braking both, it takes at least :func:`~traffic_opt.kinematics.rest_to_rest_time`,
    more than either the start or the end rows say (a one-segment stretch
    between two rest nodes has no ratio rows either). Only on the stretches of vehicles with
    rest nodes (whole paths keep their rows as they were), and not on a first stretch
    that starts moving (v0 or a0 ≠ 0)."""
    veh = problem.segment_vehicle
    off = problem.offsets
    n_stops = np.array([v.stop_boundaries.size for v in problem.vehicles])
    moving = np.array([v.v0_mps != 0 or v.a0_mps2 != 0 for v in problem.vehicles])
    k = np.flatnonzero(has & (first == np.arange(problem.n_segments)))  # stretch heads
    k = k[(n_stops[veh[k]] > 0) & ~((k == off[veh[k]]) & moving[veh[k]])]
    starts = np.concatenate([v.segment_start_m for v in problem.vehicles])
    d = starts[stop[k] + veh[k]] - starts[k + veh[k]]
    t = rest_to_rest_time(d, a_mps2[veh[k]], j_mps3[veh[k]])
    free = problem.length_m / problem.v_max_mps
    cum = np.concatenate(([0.0], np.cumsum(free)))
    keep = t > cum[stop[k]] - cum[k] + 1e-12
    k, t = k[keep], t[keep]
    local = k - off[veh[k]]
    return _range_rows(problem, k, stop[k] - k, -t, (veh[k], np.full(k.size, 5), local))


def ramp_times(problem: Problem, a_max_default_mps2: float | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """The start and end rows of :func:`kinematic_constraints` as times, per flat segment.

    ``(t_start, t_end)``, shape ``(N̄,)`` each: the rows say that the vehicle reaches the end
    of segment k no sooner than ``t_start[k]`` after its release, and that from the entry
    of segment k the goal is at least ``t_end[k]`` away; ``-inf`` where the vehicle has no
    limit or where the row is left out (it binds nowhere beyond v_max, or no speeds within
    the bounds satisfy it). Both are differences of segment entry times: the fixed-order
    LP's relaxation in :mod:`formulations.order_search` keeps them exactly. On a path with
    rest nodes the rows start (end) at the last rest node before (the next one after) k,
    not at the release (the arrival): read from the release they are weaker, so the
    relaxation stays a lower bound.
    """
    a_max = _vehicle_array(problem, "a_max_mps2", a_max_default_mps2)
    j_max = _vehicle_array(problem, "j_max_mps3")
    has, first, stop, t_start, t_end, free_start, free_end = _ramp(
        problem, MIN_JERK_ACCEL_SHARE * a_max, MIN_JERK_JERK_SHARE * j_max)
    slow_start, slow_end = _stretch_sums(problem, problem.length_m / problem.v_min_mps,
                                         first, stop)

    def rows(t, free, slow_sum):
        # as kinematic_constraints: a row that binds nowhere, or that no point within the
        # bounds satisfies, is not there
        keep = has & (t > free + 1e-12) & (t <= slow_sum + 1e-12 * np.maximum(1.0, t))
        return np.where(keep, t, -np.inf)

    return rows(t_start, free_start, slow_start), rows(t_end, free_end, slow_end)


KINEMATIC_PARTS = ("ratio", "notch", "ends")  # the row families of kinematic_constraints


def kinematic_constraints(
    problem: Problem, a_max_default_mps2: float | None = None,
    parts: tuple[str, ...] = KINEMATIC_PARTS, ratio_share=MIN_JERK_ACCEL_SHARE,
    rigid_share=None, ends_share=MIN_JERK_ACCEL_SHARE,
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Linear sufficient-for-drivability rows ``A x ≤ b`` (issue 6), per vehicle with a_max.

    * Consecutive inverse speeds within the ratio ρ of :func:`speed_ratio`:
      x_k − ρ x_{k+1} ≤ 0 and x_{k+1} − ρ x_k ≤ 0.
    * No one-segment dip deeper than the ratio r₁ of :func:`notch_ratio` below the mean of
      its neighbours: 2 x_k − r₁ (x_{k−1} + x_{k+1}) ≤ 0.
    * Accelerating from (v0, a0) at the path start: the time to reach the end of segment k is
      at least the time to cover that distance with acceleration ``share·a_max``, raised from
      a0 at the jerk share of ``j_max`` where the vehicle has one (a moving vehicle in the
      TMS cannot reach its speed cap at once: without the ramp, most plans from a disturbed
      state that broke j_max did so in their first second).
    * Braking to rest at the path end: likewise for the distance from the entry of segment k
      to the goal.
    * Rest nodes (:attr:`~traffic_opt.problem.Vehicle.stop_boundaries`) cut the path into
      stretches from rest to rest: the start and end rows hold on every stretch (from rest
      after a node, to rest before one), a stretch takes at least the rest-to-rest time of
      its length, and no ratio or dip row spans a node.

    Vehicles without ``a_max_mps2`` use ``a_max_default_mps2``; if that is ``None`` too they
    get no rows. ``ratio_share`` is the share of a_max the ratio rows allow, one for all
    or one per vehicle (see :func:`speed_ratio`; the start and end rows keep the min-jerk
    shares); ``rigid_share`` (likewise; ``None``: ``ratio_share``) replaces it at the
    :func:`rigid_boundaries`; ``ends_share`` (likewise) is the start and end rows' share of
    a_max (their jerk share stays the min-jerk one). ``parts`` picks
    the families (``"ratio"``, ``"notch"``, ``"ends"``: the
    start and end rows); all by default, fewer only to measure what each costs
    (``python -m benchmarks.drivability --decompose``). The rows come vehicle by vehicle,
    in the order of this list; the construction is vectorised over all segments of all
    vehicles.

    A row that no speeds within the bounds can satisfy is left out: the bounds then force
    the change themselves. That happens at a stop in mid-path, e.g. a TMS dwell (5 cm at
    ≤ 0.01 m/s between segments with v_min = 0.02 m/s), where the ratio rows would make the
    LP infeasible whatever the crossing order. The approach to such a stop is then shaped
    by the speed bounds alone (the TMS caps them towards every dwell).
    """
    unknown = set(parts) - set(KINEMATIC_PARTS)
    if unknown:
        raise ValueError(f"parts: expected some of {KINEMATIC_PARTS}, got {sorted(unknown)}")
    a_max = _vehicle_array(problem, "a_max_mps2", a_max_default_mps2)
    j_max = _vehicle_array(problem, "j_max_mps3")
    share = _shares(problem, ratio_share, "ratio_share")
    rigid = share if rigid_share is None else _shares(problem, rigid_share, "rigid_share")
    veh, ell, vmax = problem.segment_vehicle, problem.length_m, problem.v_max_mps
    local = np.arange(problem.n_segments) - problem.offsets[veh]
    rows = []
    # A rest node is no speed change to spread over its two segments: the vehicle stops
    # there, which the start and end rows of the stretches on either side shape.
    rest = np.zeros(problem.n_segments + 1, dtype=bool)
    rest[problem.stop_segments] = True  # rest[k]: a rest node between segments k − 1 and k
    # ratio rows on every boundary (k, k+1) of a vehicle with a limit
    k = np.flatnonzero((veh[1:] == veh[:-1]) & np.isfinite(a_max[veh[:-1]]) & ~rest[1:-1])
    rho = speed_ratio(a_max[veh[k]], np.maximum(vmax[k], vmax[k + 1]),
                      np.minimum(ell[k], ell[k + 1]),
                      np.where(rigid_boundaries(problem)[k + 1], rigid[veh[k]], share[veh[k]]))
    keep = np.isfinite(rho) & ("ratio" in parts)
    k, rho = k[keep], rho[keep]
    m = k.size
    for block, (p, q) in enumerate(((k, k + 1), (k + 1, k))):  # x_p − ρ x_q ≤ 0
        rr = np.arange(m)
        rows.append(_Rows(np.concatenate((rr, rr)), np.concatenate((p, q)),
                          np.concatenate((np.ones(m), -rho)), np.zeros(m),
                          (veh[k], np.full(m, block), local[k])))
    if NOTCH_ROWS and "notch" in parts:
        # 2 x_k − r₁ (x_{k−1} + x_{k+1}) ≤ 0: a dip deeper than r₁ below the mean of its
        # neighbours is not allowed; monotone ramps (x_{k±1} = x_k ρ^{±1}) are never cut,
        # since (ρ + 1/ρ)/2 ≥ 1 ≤ r₁
        k = np.flatnonzero((veh[2:] == veh[:-2]) & np.isfinite(a_max[veh[:-2]])
                           & ~rest[1:-2] & ~rest[2:-1]) + 1
        vm = np.maximum(np.maximum(vmax[k - 1], vmax[k]), vmax[k + 1])
        r1 = notch_ratio(a_max[veh[k]], vm, ell[k])
        keep = np.isfinite(r1)
        k, r1 = k[keep], r1[keep]
        rr = np.arange(k.size)
        rows.append(_Rows(np.concatenate((rr, rr, rr)), np.concatenate((k, k - 1, k + 1)),
                          np.concatenate((np.full(k.size, 2.0), -r1, -r1)), np.zeros(k.size),
                          (veh[k], np.full(k.size, 2), local[k])))
    if "ends" in parts:
        ends = _shares(problem, ends_share, "ends_share")
        rows += _end_rows(problem, ends * a_max, MIN_JERK_JERK_SHARE * j_max)
    a, b = _assemble(problem, rows)
    lo, hi = bounds(problem)
    least = a.maximum(0) @ lo + a.minimum(0) @ hi  # min of each row over the bounds
    keep = least <= b + 1e-12 * np.maximum(1.0, np.abs(b))
    return (a, b) if keep.all() else (a[keep], b[keep])


def necessary_kinematic_constraints(
    problem: Problem, a_max_default_mps2: float | None = None
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Rows ``A x ≤ b`` that *every* drivable plan satisfies: a relaxation, for lower bounds.

    A trajectory with ``|a| ≤ a_max`` (and ``|j| ≤ j_max``, the acceleration rising from
    ``max(a0, 0)``) that starts at ``v0`` needs at least the time of full acceleration to
    reach any distance, and at least the time of a full stop to cover the rest of its path
    to the goal at rest. These are the start and end rows of :func:`kinematic_constraints`
    with the whole limits instead of the min-jerk shares, and without the ratio and notch
    rows (which are sufficient conditions, not necessary ones). Added to the one-stage LP
    with a fixed crossing order, they give a lower bound on the mean travel time of *any*
    plan with that order whose smoothed trajectories keep within the limits
    (``benchmarks.drivability``).
    """
    a_max = _vehicle_array(problem, "a_max_mps2", a_max_default_mps2)
    return _assemble(problem, _end_rows(problem, a_max, _vehicle_array(problem, "j_max_mps3")))
