"""The ``zone_spline`` smoother: which boundary times it keeps, its position rows, its
passage times, and its plans (kept zone times, retimed speeds within their bounds, limits).

Expected values are derived by hand in each test, or checked by an independent method
(numpy's own polynomial evaluation on a dense grid, scipy's root finder).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import traffic_opt as to
from traffic_opt import Conflict, Problem, Schedule, Vehicle
from traffic_opt.smoothing.zone_spline import (
    BEFORE,
    FREE,
    KEPT,
    PASSED,
    ZoneSplineSmoother,
    boundary_codes,
    knot_rows,
    passage_times,
    stretch_labels,
)


def _two(n=5, conflict=((1, 2), (2, 3)), **kw) -> Problem:
    """Two vehicles of ``n`` unit segments (v in [0.1, 1]) and one zone."""
    vs = tuple(Vehicle(vid, np.ones(n), np.full(n, 0.1), np.ones(n), **kw) for vid in ("a", "b"))
    return Problem(vs, (Conflict(("a", "b"), conflict),))


def test_codes_keep_the_path_ends_and_the_zone_boundaries():
    # a occupies the zone from the entry of segment 1 to the exit of segment 2 (boundary
    # 3), b from boundary 2 to boundary 4; the path ends are boundaries 0 and 5
    a, b = boundary_codes(_two())
    assert a.tolist() == [KEPT, KEPT, FREE, KEPT, FREE, KEPT]
    assert b.tolist() == [KEPT, FREE, KEPT, FREE, KEPT, KEPT]
    # as bounds: at or before the entry (BEFORE), at or past the exit (PASSED)
    a, b = boundary_codes(_two(), zones_exact=False)
    assert a.tolist() == [KEPT, BEFORE, FREE, PASSED, FREE, KEPT]
    assert b.tolist() == [KEPT, FREE, BEFORE, FREE, PASSED, KEPT]


def test_codes_of_segments_at_their_speed_bounds():
    # a: segment 3 at v_max = 1 (entry 3 PASSED, exit 4 BEFORE), segment 0 at v_min = 0.1
    # (entry 0 BEFORE, exit 1 PASSED); with the zone's codes: boundary 1 is BEFORE (entry)
    # and PASSED (v_min exit), so KEPT; boundary 3 PASSED twice (zone exit and v_max entry)
    speed = np.array([0.1, 0.5, 0.5, 1.0, 0.5] + [0.5] * 5)
    a, b = boundary_codes(_two(), speed, zones_exact=False)
    assert a.tolist() == [KEPT, KEPT, FREE, PASSED, BEFORE, KEPT]
    assert b.tolist() == [KEPT, FREE, BEFORE, FREE, PASSED, KEPT]
    assert (PASSED | BEFORE) == KEPT


def test_stretch_labels_and_knot_rows():
    p = _two()
    codes = (
        np.array([KEPT, PASSED, BEFORE, KEPT, FREE, KEPT]),
        np.array([KEPT, FREE, KEPT, FREE, KEPT, KEPT]),
    )
    # stretches: a [0, 3) and [3, 5); b [0, 2), [2, 4), [4, 5); labels are flat indices
    assert stretch_labels(p, codes).tolist() == [0, 0, 0, 3, 3, 5, 5, 7, 7, 9]
    # pieces: segment 1 of a in two pieces (a three-phase segment), the others in one
    segment = np.array([0, 1, 1, 2, 3, 4])
    rows = knot_rows(p, codes, np.array([0]), segment)
    (s_ge, pk_ge, pos_ge), (s_le, pk_le, pos_le) = rows
    # PASSED at boundary 1: s ≥ 1 m on the piece that starts there (the first of segment 1)
    assert (s_ge, pk_ge.tolist(), pos_ge.tolist()) == (-1.0, [1], [1.0])
    # BEFORE at boundary 2: s ≤ 2 m on the piece that ends there (the last of segment 1)
    assert (s_le, pk_le.tolist(), pos_le.tolist()) == (1.0, [2], [2.0])


def test_passage_times_by_hand_and_against_brentq():
    # s = t³ on [0, 1], then 1 + 3 (t − 1) on [1, 2]: s = 1/8 at t = 1/2, s = 2.5 at 1.5
    knots = np.array([0.0, 1.0, 2.0])
    coeffs = np.array([[0.0, 0, 0, 1, 0, 0], [1.0, 3, 0, 0, 0, 0]])
    t = passage_times(knots, coeffs, np.array([0.125, 2.5, 1.0]))
    np.testing.assert_allclose(t, [0.5, 1.5, 1.0], rtol=0, atol=1e-14)
    # a random nondecreasing quintic (v = a squared quartic ≥ 0) against scipy
    rng = np.random.default_rng(3)
    q = rng.normal(size=3)
    v = np.polynomial.polynomial.polymul(q, q)  # ascending, degree 4, ≥ 0
    c = np.concatenate(([0.2], v / np.arange(1, 6)))
    S = np.polynomial.polynomial.polyval(np.array([0.1, 0.5, 0.9]), c)
    t = passage_times(np.array([0.0, 1.0]), c[None, :], S)
    ref = [
        brentq(lambda x, s=s: np.polynomial.polynomial.polyval(x, c) - s, 0, 1, xtol=1e-15)
        for s in S
    ]
    np.testing.assert_allclose(t, ref, atol=1e-12)


def _graded(a_max=1.0, j_max=2.0) -> Problem:
    vmax = np.array([0.4, 0.7, 1.0, 1.2] + [1.5] * 12 + [1.2, 1.0, 0.7, 0.4])
    n = vmax.size
    vs = tuple(
        Vehicle(vid, np.ones(n), np.full(n, 0.05), vmax, a_max_mps2=a_max, j_max_mps3=j_max)
        for vid in ("a", "b")
    )
    return Problem(vs, (Conflict(("a", "b"), ((8, 10), (8, 10))),))


@pytest.fixture(scope="module")
def graded_plan():
    p = _graded()
    s = to.solve(p, "lp", ordering="heuristic", ratio_share=1.0)
    return s, to.smooth(s, "zone_spline")


def _s_at(traj, t):
    """Position by numpy's own polynomial evaluation (independent of the package's)."""
    k = np.clip(np.searchsorted(traj.knots_s, t, side="right") - 1, 0, len(traj.coeffs) - 1)
    c = np.asarray(traj.coeffs)[k]
    dt = t - np.asarray(traj.knots_s)[k]
    return np.array([np.polynomial.polynomial.polyval(x, ci) for x, ci in zip(dt, c)])


def test_plan_keeps_the_zone_times_and_the_travel_time(graded_plan):
    s, pl = graded_plan
    p = s.problem
    assert pl.smoother == "zone_spline" and pl.report.ok
    assert pl.schedule is not s  # retimed: some boundaries moved
    t_in, t_new = s.times_s, pl.schedule.times_s
    for i, veh in enumerate(p.vehicles):
        sl = slice(p.time_offsets[i], p.time_offsets[i + 1])
        kept = [0, 8, 11, veh.n_segments]  # the path ends and the zone's entry and exit
        np.testing.assert_allclose(t_new[sl][kept], t_in[sl][kept], rtol=0, atol=1e-9)
        # the trajectory is at every boundary of the retimed schedule at its time
        tr = pl.trajectories[i]
        np.testing.assert_allclose(_s_at(tr, t_new[sl]), veh.segment_start_m, atol=1e-7)
    assert abs(pl.schedule.mean_travel_time_s - s.mean_travel_time_s) < 1e-9
    # retimed speeds within their bounds (the verifier checks them too, on its own)
    v = pl.schedule.speed_mps
    assert np.all(v >= p.v_min_mps) and np.all(v <= p.v_max_mps * (1 + 1e-12))
    assert np.any(np.abs(v - s.speed_mps) > 1e-6)


def test_plan_within_the_limits_by_dense_sampling():
    # the LP's ratio rows at the whole a_max on four crossing lanes: the plain spline of
    # that schedule exceeds the limits, the zone_spline does not (checked on a dense grid
    # by numpy, not by the package's root finding)
    from traffic_opt.synthetic import crossing_lanes

    p = crossing_lanes(4, a_max_mps2=1.0, j_max_mps3=2.0, seed=2)
    s = to.solve(p, "lp", ordering="heuristic", ratio_share=1.0)
    assert to.smooth(s, "spline").status == "limits_exceeded"
    pl = to.smooth(s, "zone_spline")
    assert pl.status == "optimal" and pl.report.ok
    for tr, veh in zip(pl.trajectories, p.vehicles):
        t = np.linspace(tr.knots_s[0], tr.knots_s[-1], 20001)
        k = np.clip(np.searchsorted(tr.knots_s, t, side="right") - 1, 0, len(tr.coeffs) - 1)
        c, dt = np.asarray(tr.coeffs)[k], t - np.asarray(tr.knots_s)[k]
        pows = dt[:, None] ** np.arange(4)
        acc = (c[:, 2:] * np.array([2, 6, 12, 20]) * pows).sum(axis=1)
        jerk = (c[:, 3:] * np.array([6, 24, 60]) * pows[:, :3]).sum(axis=1)
        vel = (c[:, 1:] * np.arange(1, 6) * np.c_[pows, dt**4]).sum(axis=1)
        assert np.abs(acc).max() <= veh.a_max_mps2 * (1 + 1e-6)
        assert np.abs(jerk).max() <= veh.j_max_mps3 * (1 + 1e-6)
        assert vel.min() >= -1e-9


def test_zone_bounds_keep_occupancies_within_the_schedules():
    p = _graded()
    s = to.solve(p, "lp", ordering="heuristic", ratio_share=1.0)
    pl = to.smooth(s, "zone_spline", zones_exact=False)
    assert pl.report.ok
    t_in, t_new = s.times_s, pl.schedule.times_s
    for i in range(2):
        o = p.time_offsets[i]
        assert t_new[o + 8] >= t_in[o + 8] - 1e-9  # enters no sooner than planned
        assert t_new[o + 11] <= t_in[o + 11] + 1e-9  # leaves no later


def test_without_zones_or_limits_it_is_the_spline():
    # a schedule without room to retime (one segment per vehicle) comes back unchanged
    vs = (Vehicle("a", [2.0], [0.1], [1.0]),)
    s = Schedule(Problem(vs), "optimal", speed_mps=np.array([0.5]))
    res = ZoneSplineSmoother().smooth(s)
    assert res.schedule is None
    ref = to.smooth(s, "spline").trajectories[0]
    np.testing.assert_allclose(res.trajectories[0].coeffs, ref.coeffs, atol=1e-9)


@st.composite
def _limited_crossings(draw):
    from traffic_opt.synthetic import crossing_lanes

    n = draw(st.integers(2, 5))
    return crossing_lanes(
        n,
        n_segments=draw(st.integers(14, 22)),
        v_min_mps=draw(st.floats(0.02, 0.2)),
        release_spread_s=draw(st.floats(0.0, 6.0)),
        a_max_mps2=draw(st.sampled_from([0.5, 1.0])),
        j_max_mps3=draw(st.sampled_from([1.0, 2.0])),
        seed=draw(st.integers(0, 10_000)),
    )


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_limited_crossings(), st.booleans())
def test_every_plan_is_verified_and_keeps_its_kept_times(p, zones_exact):
    s = to.solve(p, "lp", ordering="heuristic", ratio_share=1.0, ends_share=1.0)
    pl = to.smooth(s, "zone_spline", zones_exact=zones_exact)  # raises if unsafe
    assert pl.report.ok
    codes = boundary_codes(p, s.speed_mps, zones_exact=zones_exact)
    t_in, t_new = s.times_s, pl.schedule.times_s
    for i, code in enumerate(codes):
        sl = slice(p.time_offsets[i], p.time_offsets[i + 1])
        a, b = t_in[sl], t_new[sl]
        retimed = not np.array_equal(a, b)
        if retimed:  # KEPT exactly, PASSED no later, BEFORE no sooner
            np.testing.assert_allclose(b[code == KEPT], a[code == KEPT], rtol=0, atol=1e-9)
            assert np.all(b[code == PASSED] <= a[code == PASSED] + 1e-9)
            assert np.all(b[code == BEFORE] >= a[code == BEFORE] - 1e-9)
    assert abs(pl.schedule.mean_travel_time_s - s.mean_travel_time_s) < 1e-9


def test_rest_nodes_stay_at_rest():
    # a stop-and-turn between the two segments: KEPT, at rest at its time
    p = Problem(
        (
            Vehicle(
                "a",
                [3.0, 3.0, 3.0],
                [0.05] * 3,
                [1.5] * 3,
                stop_boundaries=[2],
                a_max_mps2=1.0,
                j_max_mps3=2.0,
            ),
        )
    )
    assert boundary_codes(p)[0].tolist() == [KEPT, FREE, KEPT, KEPT]
    s = to.solve(p, "lp", ratio_share=1.0, ends_share=1.0)
    pl = to.smooth(s, "zone_spline")
    assert pl.report.ok and pl.status == "optimal"
    tr, tau = pl.trajectories[0], pl.schedule.times_s
    np.testing.assert_allclose(tau[[0, 2, 3]], s.times_s[[0, 2, 3]], atol=1e-9)
    k = int(np.searchsorted(tr.knots_s, tau[2]))  # the knot at the rest node
    c = np.asarray(tr.coeffs)
    assert abs(c[k, 1]) < 1e-9  # v = 0 at the start of the piece after the rest node


def test_the_time_budget_stops_the_rounds_and_the_plan_stays_safe(monkeypatch):
    """A fake clock that every QP solve advances by 50 ms: with a 60 ms budget the rounds
    stop, and the plan still passes every safety check (kept times, zones, v ≥ 0)."""
    from traffic_opt.smoothing import zone_spline

    from .clocks import slow_solves
    from .test_smoothers import make_schedule

    # limits no schedule meets: many rounds (as in test_spline)
    s = make_schedule(3, 2, 14, 0.2, a_max_mps2=0.01, j_max_mps3=0.01)
    slow_solves(monkeypatch, 0.05, zone_spline)
    assert not to.smooth(s, "zone_spline").smoother_timed_out
    pl = to.smooth(s, "zone_spline", time_limit_s=0.06)
    assert pl.smoother_timed_out and pl.report.ok
    assert pl.status == "limits_exceeded"
    assert "time_limit" in {i.status for i in pl.smoother_info}


def test_smooth_refuses_a_schedule_of_another_problem():
    # a smoother whose retimed schedule belongs to another problem is a bug: never a plan
    from traffic_opt.smoothing import Smoother, SmootherResult

    p, q = _graded(), _graded()
    s = to.solve(p, "lp", ordering="heuristic")
    other = to.solve(q, "lp", ordering="heuristic")

    class Wrong(Smoother):
        name = "wrong"

        def smooth(self, schedule):
            res = to.smooth(schedule, "spline")
            return SmootherResult(res.trajectories, schedule=other)

    with pytest.raises(to.SolverError, match="another problem"):
        to.smooth(s, Wrong())
