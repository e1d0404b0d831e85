"""The linear algebra every Step-1 formulation shares.

With x = 1/v (inverse speeds, flat over all segments of all vehicles), every time the
problem talks about is affine in x: the entry time of vehicle i into its segment k is

    τ_i[k] = r_i + Σ_{j<k} ℓ_ij x_ij.

This module builds those maps as sparse matrices, vectorised over conflicts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from traffic_opt.problem import Problem

# Solvers accept a constraint up to their feasibility tolerance (~1e-7). Asking for this much
# extra separation makes their answers exactly feasible for the verifier (tolerance 1e-9).
SAFETY_MARGIN_S = 1e-6


def prefix_matrix(problem: Problem, vehicle: np.ndarray, count: np.ndarray) -> sp.csr_matrix:
    """Rows ``r`` of ``Σ_{k < count[r]} ℓ_k x_k`` over the segments of ``vehicle[r]``.

    Returns a ``(R, N̄)`` CSR matrix; ``M @ x + r[vehicle]`` is the entry time of segment
    ``count[r]`` (or the arrival when ``count`` is the number of segments).
    """
    vehicle = np.asarray(vehicle, dtype=int)
    count = np.asarray(count, dtype=int)
    indptr = np.concatenate(([0], np.cumsum(count)))
    within = np.arange(indptr[-1]) - np.repeat(indptr[:-1], count)
    cols = np.repeat(problem.offsets[vehicle], count) + within
    return sp.csr_matrix(
        (problem.length_m[cols], cols, indptr), shape=(vehicle.size, problem.n_segments)
    )


@dataclass(frozen=True)
class ConflictTimes:
    """Entry and exit times of both vehicles of every conflict, as affine maps of x.

    ``entry[j] @ x + release[:, j]`` is vehicle j's entry into conflict c's zone (row c),
    ``exit[j] @ x + release[:, j]`` its exit, for j in {0, 1} (the order in ``Conflict``).
    """

    entry: tuple[sp.csr_matrix, sp.csr_matrix]
    exit: tuple[sp.csr_matrix, sp.csr_matrix]
    release: np.ndarray  # (C, 2)


def conflict_times(problem: Problem) -> ConflictTimes:
    """Build :class:`ConflictTimes` for all conflicts of ``problem``."""
    veh = problem.conflict_vehicles
    seg = problem.conflict_segments
    entry = tuple(prefix_matrix(problem, veh[:, j], seg[:, j, 0]) for j in (0, 1))
    exit_ = tuple(prefix_matrix(problem, veh[:, j], seg[:, j, 1] + 1) for j in (0, 1))
    return ConflictTimes(entry, exit_, problem.release_time_s[veh].reshape(-1, 2))


def first_side(problem: Problem, order_first: np.ndarray) -> np.ndarray:
    """For every conflict, 0 if its first-named vehicle goes first, else 1."""
    order_first = np.asarray(order_first, dtype=int)
    veh = problem.conflict_vehicles
    side = np.where(veh[:, 0] == order_first, 0, 1)
    if np.any(veh[np.arange(len(side)), side] != order_first):
        raise ValueError("order_first names a vehicle that is not in the conflict")
    return side


def order_constraints(
    problem: Problem, order_first: np.ndarray, margin_s: float = SAFETY_MARGIN_S
) -> tuple[sp.csr_matrix, np.ndarray]:
    """``A x ≤ b``: in every conflict the first vehicle leaves before the second enters.

    exit_first + clearance + margin ≤ entry_second, one row per conflict.
    """
    side = first_side(problem, order_first)
    C = problem.n_conflicts
    if C == 0:
        return sp.csr_matrix((0, problem.n_segments)), np.zeros(0)
    # Row c is +ℓ on the first vehicle's segments before its exit and −ℓ on the second's
    # before its entry: both prefixes written straight into one CSR matrix (no stacking and
    # row selection, which dominated the build on thousands of zones).
    c = np.arange(C)
    veh = problem.conflict_vehicles
    seg = problem.conflict_segments
    vf, vs = veh[c, side], veh[c, 1 - side]
    n_f, n_s = seg[c, side, 1] + 1, seg[c, 1 - side, 0]
    count = n_f + n_s
    indptr = np.concatenate(([0], np.cumsum(count)))
    within = np.arange(indptr[-1]) - np.repeat(indptr[:-1], count)
    first_part = within < np.repeat(n_f, count)
    base = np.where(first_part, np.repeat(problem.offsets[vf], count),
                    np.repeat(problem.offsets[vs] - n_f, count))
    cols = base + within
    vals = np.where(first_part, 1.0, -1.0) * problem.length_m[cols]
    a = sp.csr_matrix((vals, cols, indptr), shape=(C, problem.n_segments))
    rel = problem.release_time_s
    b = rel[vs] - rel[vf] - problem.clearance_time_s - margin_s
    return a, b


def bounds(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of x = 1/v: ``1/v_max ≤ x ≤ 1/v_min``."""
    return 1.0 / problem.v_max_mps, 1.0 / problem.v_min_mps


def objective_vector(problem: Problem) -> np.ndarray:
    """``c`` with ``c @ x`` = mean travel time (release times are constants and dropped)."""
    return problem.length_m / problem.n_vehicles


def mean_travel_time(problem: Problem, x: np.ndarray) -> float:
    return float(objective_vector(problem) @ x)


# Min-jerk profiles need more peak acceleration than bang-bang ones for the same manoeuvre:
# rest to rest over a distance D in time T, min-jerk peaks at 10/sqrt(3)·D/T² ≈ 5.77 D/T²,
# constant-acceleration halves at 4 D/T². Planning with this share of a_max leaves that room.
MIN_JERK_ACCEL_SHARE = 4.0 / (10.0 / np.sqrt(3.0))


def speed_ratio(a_max_mps2: float, v_max_mps: np.ndarray, length_m: np.ndarray) -> np.ndarray:
    """Largest admissible ratio ρ between the speeds of two consecutive segments.

    Changing speed from v to v/ρ (or back) over a distance ℓ needs an acceleration of at
    least |v² − v²/ρ²| / (2ℓ) ≤ v_max² (1 − 1/ρ²) / (2ℓ). Keeping that below a = share·a_max
    gives ρ = 1 / sqrt(1 − 2 a ℓ / v_max²), and no limit (∞) when 2 a ℓ ≥ v_max², i.e. when a
    full stop fits within ℓ. ℓ is the shorter of the two segments (the change is spread over
    about one segment length around their common boundary).
    """
    a = MIN_JERK_ACCEL_SHARE * a_max_mps2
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


def _min_travel_time(
    distance_m: np.ndarray, v0_mps: float, a_mps2: float, j_mps3: float | None = None
) -> np.ndarray:
    """Shortest time to cover ``distance_m`` from speed v0 with acceleration at most a.

    With a jerk limit ``j`` and a start from rest (v0 = 0, a0 = 0) the acceleration can only
    grow as ``j t`` up to ``a``: s(t) = j t³/6 for t ≤ a/j, then a t²/2 − a² t/(2j) + a³/(6j²);
    the time is the inverse of that (v_max is enforced separately by the bounds on x).
    """
    d = np.asarray(distance_m, dtype=float)
    t_acc = (np.sqrt(v0_mps**2 + 2.0 * a_mps2 * d) - v0_mps) / a_mps2
    if j_mps3 is None or v0_mps != 0.0:
        return t_acc
    a, j = a_mps2, j_mps3
    t1 = a / j
    s1 = j * t1**3 / 6.0
    c = a**3 / (6.0 * j**2) - d
    t_late = (a**2 / (2.0 * j) + np.sqrt(np.maximum(a**4 / (4.0 * j**2) - 2.0 * a * c, 0.0))) / a
    t_jerk = np.where(d <= s1, np.cbrt(6.0 * d / j), t_late)
    return np.maximum(t_acc, t_jerk)


def kinematic_constraints(
    problem: Problem, a_max_default_mps2: float | None = None
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Linear sufficient-for-drivability rows ``A x ≤ b`` (issue 6), per vehicle with a_max.

    * Consecutive inverse speeds within the ratio ρ of :func:`speed_ratio`:
      x_k − ρ x_{k+1} ≤ 0 and x_{k+1} − ρ x_k ≤ 0.
    * No one-segment dip deeper than the ratio r₁ of :func:`notch_ratio` below the mean of
      its neighbours: 2 x_k − r₁ (x_{k−1} + x_{k+1}) ≤ 0.
    * Accelerating from (v0) at the path start: the time to reach the end of segment k is at
      least the time to cover that distance with acceleration ``share·a_max``.
    * Braking to rest at the path end: likewise for the distance from the entry of segment k
      to the goal.

    Vehicles without ``a_max_mps2`` use ``a_max_default_mps2``; if that is ``None`` too they
    get no rows.
    """
    rows, cols, vals, rhs = [], [], [], []
    r = 0
    for i, v in enumerate(problem.vehicles):
        a_max = v.a_max_mps2 if v.a_max_mps2 is not None else a_max_default_mps2
        if a_max is None:
            continue
        off = int(problem.offsets[i])
        n = v.n_segments
        rho = speed_ratio(a_max, np.maximum(v.v_max_mps[:-1], v.v_max_mps[1:]),
                          np.minimum(v.length_m[:-1], v.length_m[1:]))
        k = np.flatnonzero(np.isfinite(rho))
        m = 2 * k.size
        p = np.concatenate((k, k + 1)) + off  # x_p − ρ x_q ≤ 0, both directions
        q = np.concatenate((k + 1, k)) + off
        rr = r + np.arange(m)
        rows += np.concatenate((rr, rr)).tolist()
        cols += np.concatenate((p, q)).tolist()
        vals += np.concatenate((np.ones(m), -np.tile(rho[k], 2))).tolist()
        rhs += [0.0] * m
        r += m
        if NOTCH_ROWS and n >= 3:
            # 2 x_k − r₁ (x_{k−1} + x_{k+1}) ≤ 0: a dip deeper than r₁ below the mean of its
            # neighbours is not allowed; monotone ramps (x_{k±1} = x_k ρ^{±1}) are never cut,
            # since (ρ + 1/ρ)/2 ≥ 1 ≤ r₁
            vm = np.maximum(np.maximum(v.v_max_mps[:-2], v.v_max_mps[1:-1]), v.v_max_mps[2:])
            r1 = notch_ratio(a_max, vm, v.length_m[1:-1])
            k = np.flatnonzero(np.isfinite(r1)) + 1
            rr = r + np.arange(k.size)
            rows += np.concatenate((rr, rr, rr)).tolist()
            cols += (np.concatenate((k, k - 1, k + 1)) + off).tolist()
            vals += np.concatenate((np.full(k.size, 2.0), -r1[k - 1], -r1[k - 1])).tolist()
            rhs += [0.0] * k.size
            r += k.size
        jm = getattr(v, "j_max_mps3", None)
        r = _end_rows(v, off, MIN_JERK_ACCEL_SHARE * a_max,
                      None if jm is None else MIN_JERK_JERK_SHARE * jm, r, rows, cols, vals, rhs)
    a_mat = sp.csr_matrix((vals, (rows, cols)), shape=(r, problem.n_segments))
    return a_mat, np.array(rhs, dtype=float)


def _end_rows(v, off, a, jerk, r, rows, cols, vals, rhs) -> int:
    """Append the start and end rows of one vehicle (acceleration ``a``, jerk ``jerk``);
    returns the next row number."""
    n = v.n_segments
    s = v.segment_start_m
    # Start: Σ_{j≤k} ℓ_j x_j ≥ t_min(S_{k+1}); only rows that bind beyond v_max.
    t_start = _min_travel_time(s[1:], v.v0_mps, a, jerk if v.a0_mps2 == 0.0 else None)
    free_start = np.cumsum(v.length_m / v.v_max_mps)
    for k in np.flatnonzero(t_start > free_start + 1e-12):
        rows += [r] * (k + 1)
        cols += list(range(off, off + k + 1))
        vals += list(-v.length_m[: k + 1])
        rhs.append(-float(t_start[k]))
        r += 1
    # End: Σ_{j≥k} ℓ_j x_j ≥ t_min(S_n − S_k) from rest (time reversal of a stop).
    t_end = _min_travel_time(s[-1] - s[:-1], 0.0, a, jerk)
    free_end = np.cumsum((v.length_m / v.v_max_mps)[::-1])[::-1]
    for k in np.flatnonzero(t_end > free_end + 1e-12):
        rows += [r] * (n - k)
        cols += list(range(off + k, off + n))
        vals += list(-v.length_m[k:])
        rhs.append(-float(t_end[k]))
        r += 1
    return r


def necessary_kinematic_constraints(
    problem: Problem, a_max_default_mps2: float | None = None
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Rows ``A x ≤ b`` that *every* drivable plan satisfies: a relaxation, for lower bounds.

    A trajectory with ``|a| ≤ a_max`` (and ``|j| ≤ j_max`` from a start at rest with zero
    acceleration) that starts at ``v0`` needs at least the time of full acceleration to
    reach any distance, and at least the time of a full stop to cover the rest of its path
    to the goal at rest. These are the start and end rows of :func:`kinematic_constraints`
    with the whole limits instead of the min-jerk shares, and without the ratio and notch
    rows (which are sufficient conditions, not necessary ones). Added to the one-stage LP
    with a fixed crossing order, they give a lower bound on the mean travel time of *any*
    plan with that order whose smoothed trajectories keep within the limits
    (``benchmarks.drivability``).
    """
    rows, cols, vals, rhs = [], [], [], []
    r = 0
    for i, v in enumerate(problem.vehicles):
        a_max = v.a_max_mps2 if v.a_max_mps2 is not None else a_max_default_mps2
        if a_max is None:
            continue
        r = _end_rows(v, int(problem.offsets[i]), a_max, getattr(v, "j_max_mps3", None), r,
                      rows, cols, vals, rhs)
    a_mat = sp.csr_matrix((vals, (rows, cols)), shape=(r, problem.n_segments))
    return a_mat, np.array(rhs, dtype=float)
