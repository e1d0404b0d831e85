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
    ct = conflict_times(problem)
    side = first_side(problem, order_first)
    if problem.n_conflicts == 0:
        return sp.csr_matrix((0, problem.n_segments)), np.zeros(0)
    # Select per row the side's matrix: stack both and pick rows.
    c = np.arange(problem.n_conflicts)
    exit_first = sp.vstack([ct.exit[0], ct.exit[1]]).tocsr()[c + side * problem.n_conflicts]
    entry_second = sp.vstack([ct.entry[0], ct.entry[1]]).tocsr()[
        c + (1 - side) * problem.n_conflicts
    ]
    a = (exit_first - entry_second).tocsr()
    b = ct.release[c, 1 - side] - ct.release[c, side] - problem.clearance_time_s - margin_s
    return a, b


def bounds(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of x = 1/v: ``1/v_max ≤ x ≤ 1/v_min``."""
    return 1.0 / problem.v_max_mps, 1.0 / problem.v_min_mps


def objective_vector(problem: Problem) -> np.ndarray:
    """``c`` with ``c @ x`` = mean travel time (release times are constants and dropped)."""
    return problem.length_m / problem.n_vehicles


def mean_travel_time(problem: Problem, x: np.ndarray) -> float:
    return float(objective_vector(problem) @ x)
