"""Brute force over crossing orders, the reference of the order tests."""

from __future__ import annotations

import itertools

import numpy as np


def best_over_orders(problem, *, kinematic: bool = True) -> float:
    """The least mean travel time of ``order_lp`` over all 2^C crossing orders (``inf`` if
    none is feasible), each solved by the direct HiGHS backend."""
    from formulations import backends
    from formulations.lp import order_lp

    veh = problem.conflict_vehicles
    rows = np.arange(problem.n_conflicts)
    best = np.inf
    for bits in itertools.product((0, 1), repeat=problem.n_conflicts):
        prog = order_lp(problem, veh[rows, np.array(bits)], kinematic=kinematic)
        res = backends.solve(prog, "direct")
        if res.x is not None and res.status.value == "optimal":
            best = min(best, float(prog.c @ res.x))
    return best
