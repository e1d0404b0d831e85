"""The spline smoother's fast paths give the same results as the plain ones.

* the QP on the reduced unknowns (the knots that carry rows, the rest eliminated) has the
  optimum of the QP on all unknowns;
* the pruned exact figures (``spline_choice.extreme``) equal the per-piece exact ranges
  everywhere;
* a Bernstein coefficient shared by two sub-intervals is one row;
* Clarabel without iterative refinement is retried with it when not "Solved";
* the paper's figures, computed only where needed, are the paper's exact figures.
"""

from __future__ import annotations

import numpy as np
import pytest

import traffic_opt as to
from traffic_opt import Problem, Schedule, Vehicle
from traffic_opt.polynomials import bernstein_matrix, piece_range
from traffic_opt.smoothing import spline, spline_choice, spline_qp
from traffic_opt.smoothing.paper import PaperSmoother
from traffic_opt.smoothing.spline import SplineSmoother
from traffic_opt.smoothing.spline_qp import FleetQP, FleetSolution

from .clocks import slow_solves
from .test_smoothers import make_schedule


def _schedule(seed, n_vehicles=4, n_segments=14, wait_share=0.2, **limits):
    """``make_schedule`` of test_smoothers with this file's larger defaults."""
    return make_schedule(seed, n_vehicles, n_segments, wait_share, **limits)


def _crossing():
    from traffic_opt.synthetic import crossing_lanes

    p = crossing_lanes(4, a_max_mps2=1.0, j_max_mps3=2.0, seed=1)
    return to.solve(p, "lp", kinematic=True)


def _short():
    # a vehicle with no rows (all its unknowns eliminated, none coupled to a row) next to
    # one with rows; and one with a single fixed piece (no unknowns at all)
    vs = [Vehicle("a", [1.0, 1.0], [0.05] * 2, [1.5] * 2),
          Vehicle("b", [0.5, 0.5], [0.02] * 2, [1.5] * 2, release_time_s=1.0),
          Vehicle("c", [0.8], [0.05], [1.5])]
    return Schedule(Problem(tuple(vs)), "optimal", speed_mps=np.array([0.8, 0.8, 1.0, 0.03, 0.6]))


CASES = {
    "short": _short,
    "free": lambda: _schedule(0),
    "a_max": lambda: _schedule(1, a_max_mps2=0.6),
    "a_j_max": lambda: _schedule(2, a_max_mps2=0.8, j_max_mps3=1.5),
    "impossible": lambda: _schedule(3, n_vehicles=2, a_max_mps2=0.01, j_max_mps3=0.01),
    "crossing": _crossing,
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_reduced_qp_has_the_full_qps_optimum(case, monkeypatch):
    s = CASES[case]()
    fast = SplineSmoother().smooth(s)
    calls = []
    original = FleetQP.reduce

    def no_reduction(self, pieces):
        calls.append(original(self, pieces) is not None)
        return None

    monkeypatch.setattr(FleetQP, "reduce", no_reduction)
    full = SplineSmoother().smooth(s)
    # the reduction applied, and was bypassed (with every piece under rows there is nothing
    # to eliminate: the plain QP is solved)
    assert any(calls) != (case == "impossible")
    for a, b in zip(fast.info, full.info):
        assert (a.source, a.status) == (b.source, b.status)
        assert a.jerk_cost == pytest.approx(b.jerk_cost, rel=1e-5)
        assert a.min_speed_mps >= -1e-9
        for key in ("a_excess_mps2", "j_excess_mps3"):
            x, y = getattr(a, key), getattr(b, key)
            assert (np.isnan(x) and np.isnan(y)) or x == pytest.approx(y, rel=1e-4, abs=1e-7)


@pytest.mark.parametrize("der", [1, 2, 3])
@pytest.mark.parametrize("absolute", [False, True])
def test_pruned_extremes_equal_the_exact_ranges(der, absolute):
    rng = np.random.default_rng(der + 3 * absolute)
    counts = rng.integers(1, 40, 25)
    offsets = np.concatenate(([0], np.cumsum(counts)))
    c = rng.normal(size=(offsets[-1], 6)) * rng.choice([1e-3, 1.0, 1e3], (offsets[-1], 1))
    c[::7, 3:] = 0.0  # low-degree pieces
    c[5] = c[4]  # repeated extremes
    h = rng.uniform(1e-3, 3.0, offsets[-1])
    lo, hi = piece_range(c, h, der)
    want = (np.maximum.reduceat(np.maximum(np.abs(lo), np.abs(hi)), offsets[:-1]) if absolute
            else np.minimum.reduceat(lo, offsets[:-1]))
    got = spline_choice.extreme(c, h, der, offsets, absolute)
    np.testing.assert_array_equal(got, want)
    c[offsets[3]] = np.nan  # a nan propagates to its vehicle, as before
    got = spline_choice.extreme(c, h, der, offsets, absolute)
    assert np.isnan(got[3]) and np.isfinite(np.delete(got, 3)).all()


@pytest.mark.parametrize("der", [1, 2, 3])
@pytest.mark.parametrize("m", [2, 4, 8, 32])
def test_shared_sub_interval_ends_are_one_value(der, m):
    B = bernstein_matrix(der, m)
    w = 6 - der
    np.testing.assert_allclose(B[w::w], B[w - 1 : -1 : w], rtol=0, atol=1e-13)


def test_clarabel_is_retried_with_refinement_unless_solved(monkeypatch):
    import clarabel
    import scipy.sparse as sps

    real = clarabel.DefaultSolver
    seen = []

    class Flaky:
        def __init__(self, P, q, A, b, cones, settings):
            seen.append(settings.iterative_refinement_enable)  # off first, then on
            self.inner = real(P, q, A, b, cones, settings)

        def solve(self):
            sol = self.inner.solve()
            if len(seen) == 1:  # the first attempt "fails"
                class Fake:
                    status = clarabel.SolverStatus.InsufficientProgress
                    x = sol.x
                return Fake()
            return sol

    monkeypatch.setattr(clarabel, "DefaultSolver", Flaky)
    P = sps.csc_matrix(np.diag([2.0, 2.0]))
    A = sps.csc_matrix(np.array([[1.0, 1.0]]))
    x = spline_qp.solve_qp(P, np.array([-2.0, -2.0]), A, np.array([1.0]), "clarabel")
    assert seen == [False, True]
    np.testing.assert_allclose(x, [0.5, 0.5], atol=1e-8)


def test_paper_figures_where_the_paper_is_returned(monkeypatch):
    s = _schedule(5, a_max_mps2=0.7, j_max_mps3=1.0)
    # every QP fails (the fleet's and each vehicle's alone)
    monkeypatch.setattr(spline, "optimise", lambda *a, **k: FleetSolution(None, None, 1, False))
    res = SplineSmoother().smooth(s)
    paper = PaperSmoother().trajectories(s)
    for t, tp, info, veh in zip(res.trajectories, paper, res.info, s.problem.vehicles):
        assert (info.source, info.status) == ("paper", "qp_failed")
        np.testing.assert_array_equal(t.coeffs, tp.coeffs)
        assert info.min_speed_mps == tp.range(1)[0]
        assert info.peak_abs_a_mps2 == tp.peak_abs(2)
        assert info.peak_abs_j_mps3 == tp.peak_abs(3)
        assert info.a_excess_mps2 == max(0.0, tp.peak_abs(2) - veh.a_max_mps2)
        assert info.jerk_cost == pytest.approx(tp.jerk_cost(), rel=1e-12)


def test_osqp_still_served():
    s = _schedule(6)
    res = SplineSmoother(solver="osqp").smooth(s)
    assert len(res.trajectories) == len(s.problem.vehicles)
    for info in res.info:
        assert info.min_speed_mps >= -1e-9 and info.jerk_cost <= info.paper_jerk_cost * (1 + 1e-12)


def test_time_limit_stops_the_rounds_and_the_plan_stays_safe(monkeypatch):
    """With a budget the rounds stop once it is spent (a fake clock that every QP solve
    advances by 50 ms), and every vehicle gets the better of its last round's trajectory
    and the paper's: the plan still passes every safety check, and the vehicles are marked
    ``time_limit``. Without the budget the same schedule takes more rounds."""
    sched = CASES["impossible"]()
    slow_solves(monkeypatch, 0.05)
    free = SplineSmoother().smooth(sched)
    rounds = {i.rounds for i in free.info}  # one fleet QP served every vehicle
    assert not free.timed_out and len(rounds) == 1 and rounds.pop() > 2
    capped = SplineSmoother(time_limit_s=0.06)
    plan = to.smooth(sched, capped)
    assert plan.smoother_timed_out
    info = plan.smoother_info
    assert min(i.rounds for i in info) < min(i.rounds for i in free.info)  # cut short
    assert {i.status for i in info} <= {"time_limit", "paper_better", "negative_speed"}
    assert plan.report.ok  # safe: v ≥ 0, continuity, kept times, zones
    assert plan.status == "limits_exceeded"
    with pytest.raises(ValueError, match="time_limit_s"):
        SplineSmoother(time_limit_s=0).trajectories(sched)
