"""The time maps every Step-1 formulation shares: zone times, order rows, bounds, objective.

With x = 1/v (inverse speeds, flat over all segments of all vehicles), every time the
problem talks about is affine in x: the entry time of vehicle i into its segment k is

    τ_i[k] = r_i + Σ_{j<k} ℓ_ij x_ij.

This module builds those maps as sparse matrices, vectorised over conflicts, and reads a
crossing order back off a point x. It needs numpy and scipy only (no solver).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from traffic_opt.problem import Problem

__all__ = [
    "SAFETY_MARGIN_S",
    "ConflictTimes",
    "Gaps",
    "bounds",
    "conflict_times",
    "first_side",
    "forced_side",
    "gaps",
    "mean_travel_time",
    "objective_vector",
    "order_constraints",
    "order_from_x",
    "prefix_matrix",
]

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
    problem: Problem, order_first: np.ndarray, margin_s: float = SAFETY_MARGIN_S,
    pairs: np.ndarray | None = None,
) -> tuple[sp.csr_matrix, np.ndarray]:
    """``A x ≤ b``: in every conflict the first vehicle leaves before the second enters.

    exit_first + clearance + margin ≤ entry_second, one row per pairwise conflict, or per
    pairwise conflict of ``pairs`` (indices, in that order) when given: e.g. the consecutive
    links of :func:`traffic_opt.precedence.zone_sequences`, which imply the others.
    """
    side = first_side(problem, order_first)
    c = np.arange(problem.n_conflicts) if pairs is None else np.asarray(pairs, dtype=int)
    C = c.size
    if C == 0:
        return sp.csr_matrix((0, problem.n_segments)), np.zeros(0)
    side = side[c]
    # Row r is +ℓ on the first vehicle's segments before its exit and −ℓ on the second's
    # before its entry: both prefixes written straight into one CSR matrix (no stacking and
    # row selection, which dominated the build on thousands of zones).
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
    """Mean travel time ``c @ x`` of inverse speeds ``x`` (see :func:`objective_vector`)."""
    return float(objective_vector(problem) @ x)


@dataclass(frozen=True)
class Gaps:
    """``gap_a = ga @ x + ka``, ``gap_b = gb @ x + kb`` as scipy matrices (for numeric read-out)."""

    ga: sp.csr_matrix
    ka: np.ndarray
    gb: sp.csr_matrix
    kb: np.ndarray


def gaps(problem: Problem) -> Gaps:
    """The two signed zone gaps of every conflict as affine maps of x (clearance included)."""
    ct = conflict_times(problem)
    clr = problem.clearance_time_s
    rel = ct.release
    if problem.n_conflicts == 0:
        empty = sp.csr_matrix((0, problem.n_segments))
        return Gaps(empty, np.zeros(0), empty, np.zeros(0))
    return Gaps(
        (ct.entry[1] - ct.exit[0]).tocsr(), rel[:, 1] - rel[:, 0] - clr,
        (ct.entry[0] - ct.exit[1]).tocsr(), rel[:, 0] - rel[:, 1] - clr,
    )


def forced_side(problem: Problem) -> np.ndarray:
    """Per conflict: 0/1 if that side starts inside the zone (it must go first), else −1."""
    seg = problem.conflict_segments
    inside = seg[:, :, 0] == 0
    return np.where(inside[:, 0], 0, np.where(inside[:, 1], 1, -1)).astype(int)


def order_from_x(problem: Problem, x: np.ndarray, g: Gaps | None = None) -> np.ndarray:
    """The crossing order a point x implies: the side with the larger gap goes first.

    This is the verifier's reading (``gap_a >= gap_b`` → a first); a vehicle that starts
    inside a zone is first regardless (the solve forces it anyway).
    """
    if problem.n_conflicts == 0:
        return np.zeros(0, dtype=int)
    g = g or gaps(problem)
    side = np.where(g.ga @ x + g.ka >= g.gb @ x + g.kb, 0, 1)
    forced = forced_side(problem)
    side = np.where(forced >= 0, forced, side)
    veh = problem.conflict_vehicles
    return veh[np.arange(problem.n_conflicts), side]
