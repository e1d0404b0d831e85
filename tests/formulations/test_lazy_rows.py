"""Lazy rows of the ``direct`` backend (``LinearProgram.lazy_rows``, issue 17).

The backend leaves the marked rows out, then adds those a solution violates (and their
neighbours) until none is. The optimum must be that of the same program with every row
passed at once (``lazy_rows=None``), and the solution must satisfy every lazy row.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from formulations import backends
from formulations.backends import LinearProgram, highs_direct
from formulations.lp import order_lp
from tests.kzones import random_zone_problem
from traffic_opt.precedence import heuristic_order
from traffic_opt.schedule import Status


def _program(rows, rhs, lazy, lo=0.0, hi=10.0):
    a = sp.csr_matrix(np.asarray(rows, dtype=float))
    n = a.shape[1]
    return LinearProgram(
        c=np.ones(n),
        a=a,
        row_lo=np.full(len(rhs), -np.inf),
        row_hi=np.asarray(rhs, dtype=float),
        lo=np.full(n, lo),
        hi=np.full(n, hi),
        lazy_rows=np.asarray(lazy, dtype=bool),
    )


def test_hand_solved_lp_with_lazy_rows():
    """min x1 + x2 with x1 ≥ 1 and x1 + x2 ≥ 3 (both lazy), 0 ≤ x ≤ 10: without the rows
    the optimum is 0 at x = 0, which violates both; with them it is 3 (x1 ≥ 1, x1 + x2 = 3)."""
    prog = _program([[-1, 0], [-1, -1]], [-1, -3], [True, True])
    res = backends.solve(prog, "direct")
    assert res.status == Status.OPTIMAL
    assert res.objective == pytest.approx(3.0)
    assert res.x[0] >= 1 - 1e-9 and res.x.sum() >= 3 - 1e-9
    assert res.extra["lazy_rounds"] == 2 and res.extra["lazy_rows_added"] == 2


def test_lazy_rows_that_make_the_lp_infeasible():
    """x1 ≤ 1 (eager) and x1 ≥ 2 (lazy): infeasible, which the second round finds."""
    prog = _program([[1, 0], [-1, 0]], [1, -2], [False, True])
    assert backends.solve(prog, "direct").status == Status.INFEASIBLE


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("neighbours", [0, 10])
def test_lazy_kinematic_rows_have_the_optimum_of_all_rows(seed, neighbours, monkeypatch):
    """The fixed-order LP in checkpoint form marks its kinematic rows lazy: the same optimum
    (1e-9 relative) as the program with all rows passed, and every kinematic row holds;
    with no neighbours added, only violated rows join, over several rounds."""
    monkeypatch.setattr(highs_direct, "LAZY_NEIGHBOURS", neighbours)
    p = random_zone_problem(seed, n_vehicles=6, n_segments=24, n_zones=6, k_range=(3, 6))
    order = heuristic_order(p)
    prog = order_lp(p, order, kinematic=True, a_max_mps2=1.0, checkpoints=True)
    assert prog.lazy_rows is not None and prog.lazy_rows.any()
    full = dataclasses.replace(prog, lazy_rows=None)
    r_lazy, r_full = backends.solve(prog, "direct"), backends.solve(full, "direct")
    assert r_lazy.status == r_full.status
    if r_full.status != Status.OPTIMAL:
        return
    assert r_lazy.objective == pytest.approx(r_full.objective, rel=1e-9)
    rows = prog.a[prog.lazy_rows]
    assert np.all(rows @ r_lazy.x <= prog.row_hi[prog.lazy_rows] + 1e-7)
    assert r_lazy.extra["lazy_rows_added"] <= r_lazy.extra["lazy_rows"]
    if neighbours == 0:
        assert r_lazy.extra["lazy_rows_added"] < r_lazy.extra["lazy_rows"]


@pytest.mark.parametrize("seed", range(8))
def test_lazy_hint_from_the_relaxation(seed, monkeypatch):
    """The order search's least solution as ``x`` (``Relaxation.inverse_speeds``): its mean
    travel time Σ ℓ x / N is the evaluation's value, it lies within the speed bounds, and as
    ``lazy_hint`` it makes the kinematic rows it violates eager, with the optimum of all
    rows unchanged."""
    from formulations import lp as lp_module
    from formulations.order_search import Relaxation
    from formulations.timing import first_side

    monkeypatch.setattr(lp_module, "LAZY_HINT_MIN_ROWS", 0)
    p = random_zone_problem(seed, n_vehicles=6, n_segments=24, n_zones=6, k_range=(3, 6))
    order = heuristic_order(p)
    relax = Relaxation(p, kinematic=True, a_max_mps2=1.0)
    ev = relax.evaluate(first_side(p, order))
    if ev is None:
        return
    x = relax.inverse_speeds(ev)
    assert float(p.length_m @ x) / p.n_vehicles == pytest.approx(ev.objective_s, rel=1e-12)
    assert np.all(x >= 1 / p.v_max_mps - 1e-9) and np.all(x <= 1 / p.v_min_mps + 1e-9)
    plain = order_lp(p, order, kinematic=True, a_max_mps2=1.0, checkpoints=True)
    hinted = order_lp(p, order, kinematic=True, a_max_mps2=1.0, checkpoints=True, lazy_hint=x)
    k = plain.lazy_rows
    violated = plain.a[k] @ np.concatenate((x, np.zeros(plain.n_variables - x.size)))
    if np.any(violated > plain.row_hi[k] + 1e-9):
        assert hinted.lazy_rows is None or hinted.lazy_rows.sum() < k.sum()
    full = dataclasses.replace(plain, lazy_rows=None)
    r_hint, r_full = backends.solve(hinted, "direct"), backends.solve(full, "direct")
    assert r_hint.status == r_full.status
    if r_full.status == Status.OPTIMAL:
        assert r_hint.objective == pytest.approx(r_full.objective, rel=1e-9)
