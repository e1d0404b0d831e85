"""The spline's deterministic work limit (``SplineSmoother(work_limit=...)``, issue 21): the
rounds stop when the solves' iterations × QP size reach it, whatever the clock says."""

from __future__ import annotations

import numpy as np
import pytest

import traffic_opt as to
from traffic_opt.smoothing import spline
from traffic_opt.smoothing.spline import SplineSmoother
from traffic_opt.smoothing.spline_budget import QPBudget

from .clocks import slow_solves
from .test_smoothers import make_schedule


def _impossible():
    """Two vehicles whose limits (0.01 m/s², 0.01 m/s³) no trajectory meets: the rounds
    chase the excess, so a budget can cut them (test_spline's ``impossible`` case)."""
    return make_schedule(3, 2, 14, 0.2, a_max_mps2=0.01, j_max_mps3=0.01)


def test_budget_arithmetic_by_hand():
    """A budget of 100 units: a QP of size 30 may take floor(100/30) = 3 iterations; after
    2 of them 100 − 60 = 40 units are left, enough for 1 more; after that 10 are left, too
    few for one iteration of size 30 (0) but the budget is not yet spent; a charge past the
    limit spends it, and so does a solve that stopped at the iterations it was allowed."""
    b = QPBudget(work=100)
    assert b.iterations(30) == 3 and not b.exhausted and b.seconds() is None
    b.charge(2, 30)
    assert b.left == 40 and b.iterations(30) == 1
    b.charge(1, 30)
    assert b.left == 10 and b.iterations(30) == 0 and not b.exhausted
    b.charge(1, 30)
    assert b.exhausted and b.spent_work == 120
    capped = QPBudget(work=100)
    capped.charge(3, 30, capped=True)  # stopped at the 3 iterations it was allowed
    assert capped.exhausted and capped.spent_work == 90
    free = QPBudget()
    assert free.iterations(10**9) is None and not free.exhausted


def _spent(monkeypatch, smoother, sched):
    """Smooth and return (plan, work spent): the budget object is caught on creation."""
    made = []

    class Catch(QPBudget):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            made.append(self)

    monkeypatch.setattr(spline, "QPBudget", Catch)
    plan = to.smooth(sched, smoother)
    return plan, made[-1].spent_work


def test_work_limit_cuts_the_rounds_the_same_way_under_any_clock(monkeypatch):
    """Half the work the free rounds spend cuts them short (fewer rounds, status
    ``work_limit``), the plan stays safe, the work spent stays within the limit, and a
    clock that every solve advances by 10 s (a very slow machine) gives exactly the same
    trajectories: the limit does not look at the clock."""
    sched = _impossible()
    free, work = _spent(monkeypatch, SplineSmoother(), sched)
    assert work > 0 and not free.smoother_timed_out
    limit = 0.5 * work
    cut, spent = _spent(monkeypatch, SplineSmoother(work_limit=limit), sched)
    assert cut.smoother_timed_out and spent <= limit
    assert min(i.rounds for i in cut.smoother_info) < min(i.rounds for i in free.smoother_info)
    assert {i.status for i in cut.smoother_info} <= {"work_limit", "paper_better", "negative_speed"}
    assert cut.report.ok  # v ≥ 0, continuity, kept times: safe

    clock = slow_solves(monkeypatch, 10.0)
    again, spent_again = _spent(monkeypatch, SplineSmoother(work_limit=limit), sched)
    assert clock[0] >= 10.0 and spent_again == spent
    for a, b in zip(cut.trajectories, again.trajectories):
        np.testing.assert_array_equal(a.coeffs, b.coeffs)


def test_work_limit_is_checked():
    sched = _impossible()
    for bad in (0, -1.0, float("inf"), True, "1e6"):
        with pytest.raises(ValueError, match="work_limit"):
            SplineSmoother(work_limit=bad).trajectories(sched)
