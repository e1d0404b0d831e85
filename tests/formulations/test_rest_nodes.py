"""Rest nodes in Step 1: one vehicle, two segments of 2 m, at rest at the boundary between
them. With ``a_max``/``j_max`` each segment is a trip from rest to rest, whose shortest time
is derived here by stepping a time-optimal jerk profile exactly (phase by phase) and
bisecting on its duration, independently of :mod:`traffic_opt.kinematics`."""

import math

import numpy as np
import pytest

import traffic_opt as to
from formulations.kinematic_rows import MIN_JERK_ACCEL_SHARE, MIN_JERK_JERK_SHARE
from traffic_opt.problem import Problem, Vehicle

L_M, A_MAX, J_MAX, V_MAX = 2.0, 1.0, 2.0, 3.0


def _profile_distance(a, j, u):
    """Distance and final (v, a) of the symmetric rest-to-rest profile: jerk +j for a/j,
    0 for u (holding a), −j for a/j, then its mirror image (braking)."""
    t1 = a / j
    s = v = acc = 0.0
    for jerk, dt in ((j, t1), (0, u), (-j, t1), (-j, t1), (0, u), (j, t1)):
        s += v * dt + acc * dt**2 / 2 + jerk * dt**3 / 6
        v += acc * dt + jerk * dt**2 / 2
        acc += jerk * dt
    return s, v, acc


def _rest_to_rest_by_hand(distance, a, j):
    lo, hi = 0.0, 100.0
    assert _profile_distance(a, j, 0.0)[0] < distance  # a is reached: u > 0
    for _ in range(200):
        u = (lo + hi) / 2
        lo, hi = (u, hi) if _profile_distance(a, j, u)[0] < distance else (lo, u)
    _, v, acc = _profile_distance(a, j, lo)
    assert abs(v) < 1e-9 and abs(acc) < 1e-9  # it does end at rest
    return 4 * a / j + 2 * lo


def _problem(**limits):
    return Problem(
        (Vehicle("agv", [L_M, L_M], [0.05, 0.05], [V_MAX, V_MAX], stop_boundaries=[1], **limits),)
    )


def test_minimum_time_through_a_rest_node_is_twice_the_rest_to_rest_time():
    a = MIN_JERK_ACCEL_SHARE * A_MAX  # the planning shares of the limits (min-jerk room)
    j = MIN_JERK_JERK_SHARE * J_MAX
    t_seg = _rest_to_rest_by_hand(L_M, a, j)
    assert t_seg > L_M / V_MAX  # the stop, not v_max, decides
    problem = _problem(a_max_mps2=A_MAX, j_max_mps3=J_MAX)
    plan = to.plan(problem)  # lp with kinematic rows, spline
    tau = plan.schedule.vehicle_times(0)
    np.testing.assert_allclose(np.diff(tau), [t_seg, t_seg], rtol=1e-6)
    report = to.verify(problem, plan)
    assert report.ok and report.limits_ok, report.violations
    tr = plan.trajectories[0]
    assert abs(float(tr(tau[1], 1))) < 1e-9 and abs(float(tr(tau[1], 2))) < 1e-9


def test_without_limits_step_one_is_unchanged_and_every_smoother_stops():
    """No a_max: the LP drives both segments at v_max (4 m at 3 m/s), as without the rest
    node; Step 2 still stops at τ_1 = 2/3 s."""
    problem = _problem()
    for smoother in ("paper", "spline", "none"):
        plan = to.plan(problem, smoother=smoother)
        tau = plan.schedule.vehicle_times(0)
        np.testing.assert_allclose(tau, [0.0, L_M / V_MAX, 2 * L_M / V_MAX], rtol=1e-9)
        assert to.verify(problem, plan).ok
        tr = plan.trajectories[0]
        for t in (tau[1] - 1e-12, tau[1]):
            assert abs(float(tr(t, 1))) < 1e-7, smoother


@pytest.mark.parametrize("a_max", [0.5, 2.0])
def test_rest_to_rest_time_matches_the_stepped_profile(a_max):
    """The closed form used by the kinematic rows against the bisection above, in both
    regimes (a_max reached, and 2 a³/j² > D: jerk phases only, D = j T³ / 32)."""
    from traffic_opt.kinematics import rest_to_rest_time

    j = 1.0
    if 2 * a_max**3 / j**2 < L_M:
        expected = _rest_to_rest_by_hand(L_M, a_max, j)
    else:
        expected = math.cbrt(32 * L_M / j)
        # four jerk phases of T/4 cover D with the peak acceleration j T / 4 below a_max
        t4 = expected / 4
        assert _profile_distance(j * t4, j, 0.0)[0] == pytest.approx(L_M, rel=1e-12)
    assert rest_to_rest_time(L_M, a_max, j) == pytest.approx(expected, rel=1e-9)
    assert rest_to_rest_time(L_M, a_max) == pytest.approx(2 * math.sqrt(L_M / a_max))
