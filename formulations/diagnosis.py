"""Why a fixed-order LP is infeasible: an irreducible infeasible set (IIS) of conflicts.

Deletion filtering (Chinneck): start from every conflict constraint of the order; drop one
at a time and keep it dropped if the rest is still infeasible. What remains is infeasible,
but becomes feasible when any single one of its conflicts is removed. Speed bounds are
always kept, so the set reads "these crossings, in this order, cannot all be honoured within
the vehicles' speed limits".
"""

from __future__ import annotations

import numpy as np

from traffic_opt.errors import InfeasibleError
from traffic_opt.problem import Problem
from traffic_opt.schedule import Status

from . import backends
from .backends import LinearProgram
from .timing import bounds, order_constraints

__all__ = ["conflict_iis", "infeasibility_error"]


def _feasible(a, b, lo, hi, keep: np.ndarray, backend: str) -> bool:
    rows = np.flatnonzero(keep)
    prog = LinearProgram(
        c=np.zeros(lo.size),
        a=a[rows],
        row_lo=np.full(rows.size, -np.inf),
        row_hi=b[rows],
        lo=lo,
        hi=hi,
    )
    res = backends.solve(prog, backend)
    if res.status == Status.INFEASIBLE:
        return False
    if res.status == Status.OPTIMAL:
        return True
    raise InfeasibleError(f"could not decide feasibility while diagnosing: {res.message}")


def conflict_iis(problem: Problem, order_first: np.ndarray, backend: str = "direct") -> list[int]:
    """Indices of a minimal set of pairwise conflicts whose ordered constraints are
    infeasible (one row per pair, so that the set names the crossings themselves).

    Returns an empty list when the LP for this order is feasible.
    """
    a, b = order_constraints(problem, order_first)
    lo, hi = bounds(problem)
    keep = np.ones(problem.n_conflicts, dtype=bool)
    if _feasible(a, b, lo, hi, keep, backend):
        return []
    for c in range(problem.n_conflicts):
        keep[c] = False
        if _feasible(a, b, lo, hi, keep, backend):
            keep[c] = True
    return np.flatnonzero(keep).tolist()


def infeasibility_error(problem: Problem, order_first: np.ndarray, iis: list[int]):
    """An :class:`InfeasibleError` that lists the IIS as crossings in words."""
    ids = problem.vehicle_ids
    parts = []
    vehicles = []
    for c in iis:
        a, b = problem.conflict_vehicles[c]
        first = int(order_first[c])
        second = int(b if first == a else a)
        parts.append(f"zone {problem.pair_zone[c]}: {ids[first]!r} before {ids[second]!r}")
        vehicles += [ids[first], ids[second]]
    return InfeasibleError(
        "no schedule honours these crossings within the speed limits (a minimal infeasible "
        "set of conflicts): " + "; ".join(parts),
        vehicles=list(dict.fromkeys(vehicles)),
        conflicts=iis,
    )
