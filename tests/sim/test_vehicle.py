"""The physical vehicle: hand cases derived below, and properties over random plans."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from traffic_opt.errors import ProblemError
from traffic_opt.sim.vehicle import PhysicalVehicle, VehicleLimits, stop_profile
from traffic_opt.trajectory import Trajectory

A_MAX, J_MAX, DT = 1.0, 2.0, 0.1


def steps_plan(speeds, durations) -> Trajectory:
    """A plan of constant speeds (the ``none`` smoother's kind): speed steps at the knots."""
    knots = np.concatenate([[0.0], np.cumsum(durations)])
    s0 = np.concatenate([[0.0], np.cumsum(np.multiply(speeds, durations))])[:-1]
    coeffs = np.zeros((len(speeds), 6))
    coeffs[:, 0], coeffs[:, 1] = s0, speeds
    return Trajectory(knots, coeffs)


def min_jerk_plan(distance_m, duration_s, t0_s=0.0) -> Trajectory:
    """Rest to rest, ``s = D (10x³ − 15x⁴ + 6x⁵)``, ``x = t/T``: peak |a| = 10/√3 D/T²
    (at x = 1/2 ± √3/6), peak |j| = 60 D/T³ (at x = 0 and 1)."""
    T = duration_s
    c = distance_m * np.array([0, 0, 0, 10 / T**3, -15 / T**4, 6 / T**5])
    return Trajectory(np.array([t0_s, t0_s + T]), c[None, :])


def drive(veh: PhysicalVehicle, n: int, **kw):
    rows = []
    for _ in range(n):
        veh.step(DT, **kw)
        rows.append(
            (veh.t_s, veh.s_m, veh.v_mps, veh.a_mps2, veh.tau_s, veh.peak_a_mps2, veh.peak_j_mps3)
        )
    return np.array(rows)


def test_speed_step_from_rest_is_ramped_and_the_lag_is_half_the_ramp_time():
    """Plan: 1.5 m/s from rest at once. The fastest jerk-limited ramp (j_max to a_max, hold,
    −j_max to 0) takes T_r = v/a_max + a_max/j_max = 1.5 + 0.5 = 2 s and covers v T_r / 2
    (it is point-symmetric about its middle), so once at speed the vehicle is v T_r/2 behind,
    a lag of T_r / 2 = 1.0 s, and it keeps that lag at the plan's speed."""
    veh = PhysicalVehicle(VehicleLimits(A_MAX, J_MAX))
    veh.set_plan(steps_plan([1.5], [30.0]), s0_m=0.0)
    r = drive(veh, 100)
    t, s, v, a, tau = r[:, :5].T
    ramp = 1.5 / A_MAX + A_MAX / J_MAX
    assert np.abs(a).max() <= A_MAX + 1e-12
    assert np.abs(np.diff(np.r_[0.0, a])).max() <= J_MAX * DT + 1e-12
    at_speed = t >= ramp + 1e-9
    np.testing.assert_allclose(v[at_speed], 1.5, atol=1e-9)
    np.testing.assert_allclose((t - tau)[at_speed], ramp / 2, atol=1e-6)
    np.testing.assert_allclose(s, 1.5 * tau, atol=1e-9)  # on the plan's curve


def test_a_plan_ending_at_rest_with_a_speed_step_is_stopped_at_its_end():
    """1.5 m/s for 10 s, then the plan stands at 15 m: the vehicle must brake before it and
    stop exactly there (a braking ramp of T_r = 2 s like the start adds another T_r / 2)."""
    veh = PhysicalVehicle()
    veh.set_plan(steps_plan([1.5], [10.0]), s0_m=0.0)
    r = drive(veh, 200)
    t, s, v, a, _tau = r[:, :5].T
    assert s.max() <= 15.0 + 1e-9 and s[-1] == pytest.approx(15.0, abs=1e-9)
    assert v[-1] == 0.0 and a[-1] == 0.0
    assert np.abs(a).max() <= A_MAX + 1e-12
    assert np.all(np.diff(s) >= 0)
    arrival = t[np.argmax(s >= 15.0 - 1e-9)]
    assert arrival == pytest.approx(10.0 + 2.0, abs=DT + 1e-9)


def test_a_plan_within_the_limits_is_driven_exactly():
    """D = 10 m in T = 12 s: peak a = 5.77·10/144 = 0.40 m/s², peak j = 600/1728 = 0.35 m/s³."""
    plan = min_jerk_plan(10.0, 12.0)
    veh = PhysicalVehicle(s_m=3.0)
    veh.set_plan(plan, s0_m=3.0)
    r = drive(veh, 150)
    t, s = r[:, 0], r[:, 1]
    np.testing.assert_allclose(s, 3.0 + plan(t), atol=1e-12)
    np.testing.assert_allclose(r[:, 4], t, atol=1e-12)  # no lag


def test_a_plan_over_the_limits_brakes_early_and_lags():
    """D = 10 m in T = 4 s asks for 3.6 m/s²: the vehicle lags, but stays within the limits,
    behind the plan, and stops at 10 m. The least time at these limits is bounded below by the
    bang-bang double-integrator time 2·sqrt(D/a_max) = 6.3 s."""
    plan = min_jerk_plan(10.0, 4.0)
    veh = PhysicalVehicle()
    veh.set_plan(plan, s0_m=0.0)
    r = drive(veh, 150)
    t, s, _v, a, _tau = r[:, :5].T
    assert np.abs(a).max() <= A_MAX + 1e-12
    assert np.all(s <= plan(t) + 1e-9)
    assert s[-1] == pytest.approx(10.0, abs=1e-6)
    arrival = t[np.argmax(s >= 10.0 - 1e-6)]
    assert arrival >= 2 * np.sqrt(10.0 / A_MAX)


def test_a_new_plan_keeps_the_physical_state():
    veh = PhysicalVehicle()
    veh.set_plan(steps_plan([1.5], [30.0]), s0_m=0.0)
    drive(veh, 12)
    s, v, a = veh.s_m, veh.v_mps, veh.a_mps2
    assert 0 < v < 1.5
    plan = steps_plan([1.0], [30.0])
    with pytest.raises(ProblemError, match="s0_m"):
        veh.set_plan(plan, s0_m=0.0, tau_s=veh.t_s)
    veh.set_plan(plan, s0_m=s - float(plan(veh.t_s)), tau_s=veh.t_s)
    assert (veh.s_m, veh.v_mps, veh.a_mps2, veh.lag_s) == (s, v, a, 0.0)
    r = drive(veh, 40)
    assert np.abs(np.diff(np.r_[a, r[:, 3]])).max() <= J_MAX * DT + 1e-12
    np.testing.assert_allclose(r[-10:, 2], 1.0, atol=1e-9)


def test_stop_profile_by_hand():
    """From 1 m/s, a = 0 (a_max 1, j_max 2): a falls to −1 in 0.5 s (Δv −0.25), holds 0.5 s
    (Δv −0.5), rises in 0.5 s (Δv −0.25): stop after 1.5 s, at 1·1.5 − 0.75 = 0.75 m
    (v(t) is point-symmetric about the middle of the hold, at 0.5 m/s)."""
    s, v, _a, T = stop_profile(np.array([1.0]), np.array([0.0]), 1.0, 2.0, np.array([1.5, 9]))
    assert T[0] == pytest.approx(1.5)
    np.testing.assert_allclose(s[0], [0.75, 0.75])
    np.testing.assert_allclose(v[0], [0.0, 0.0], atol=1e-12)


def test_an_outside_demand_slows_the_clock_and_emergency_allows_a_brake():
    """The clock is asked to stand still (a stop); at 1.5 m/s the vehicle stops on it with
    a_brake = 2.5 m/s² in an emergency, within a_max otherwise."""
    for emergency, limit in ((False, A_MAX), (True, 2.5)):
        veh = PhysicalVehicle()
        veh.set_plan(steps_plan([1.5], [60.0]), s0_m=0.0)
        drive(veh, 40)
        rows = []
        for _ in range(40):
            veh.step(DT, tau_target_s=veh.tau_s, emergency=emergency)
            rows.append((veh.v_mps, veh.a_mps2))
        v, a = np.array(rows).T
        assert np.abs(a).max() <= limit + 1e-12
        assert v[-1] == 0.0
        assert emergency == (np.abs(a).max() > A_MAX + 1e-9)


@st.composite
def plans(draw):
    """Random plans: constant-speed runs (with waits at speed 0) or rest-to-rest moves."""
    n = draw(st.integers(1, 5))
    if draw(st.booleans()):
        speeds = draw(
            st.lists(st.sampled_from([0.0, 0.3, 0.8, 1.2, 1.5, 2.0]), min_size=n, max_size=n)
        )
        durations = draw(st.lists(st.floats(0.2, 6.0), min_size=n, max_size=n))
        return steps_plan(speeds, durations)
    knots, coeffs, s = [0.0], [], 0.0
    for _ in range(n):
        d, T = draw(st.floats(0.0, 8.0)), draw(st.floats(0.5, 10.0))
        c = d * np.array([0, 0, 0, 10 / T**3, -15 / T**4, 6 / T**5])
        c[0] = s
        coeffs.append(c)
        knots.append(knots[-1] + T)
        s += d
    return Trajectory(np.array(knots), np.array(coeffs))


DEMANDS = st.lists(st.tuples(st.floats(0, 20), st.floats(0.2, 4), st.floats(0, 1)), max_size=3)


@settings(max_examples=3, deadline=None)
@given(plans(), DEMANDS)
def test_properties_over_random_plans_and_demands(plan, demands):
    """Driven |a| ≤ a_max (a_brake in an emergency), |Δa| ≤ j_max dt, s non-decreasing, never
    ahead of the plan, on its curve, lag ≥ 0, and at the plan's end at last."""
    check_properties(plan, demands)


@pytest.mark.slow
@settings(max_examples=100, deadline=None)
@given(plans(), DEMANDS)
def test_properties_over_many_random_plans_and_demands(plan, demands):
    check_properties(plan, demands)


def check_properties(plan, demands):
    veh = PhysicalVehicle()
    veh.set_plan(plan, s0_m=0.0)
    prev_a, prev_s = 0.0, 0.0
    n = int((plan.t_end + 40) / DT)
    for _ in range(n):
        t = veh.t_s
        rate = min([f for (t0, d, f) in demands if t0 <= t < t0 + d], default=1.0)
        emergency = rate < 1.0
        veh.step(DT, tau_target_s=veh.tau_s + rate * DT if emergency else None, emergency=emergency)
        limit = 2.5 if emergency or abs(prev_a) > A_MAX else A_MAX
        assert abs(veh.a_mps2) <= limit + 1e-9
        assert veh.peak_a_mps2 <= limit + 1e-9
        assert abs(veh.a_mps2 - prev_a) <= J_MAX * DT + 1e-9
        assert veh.s_m >= prev_s - 1e-12
        assert veh.lag_s >= -1e-12
        assert veh.s_m <= float(plan(veh.t_s)) + 1e-6
        assert veh.s_m == pytest.approx(float(plan(veh.tau_s)), abs=1e-6)
        prev_a, prev_s = veh.a_mps2, veh.s_m
    assert veh.s_m == pytest.approx(plan.s_end_m, abs=1e-6)


def test_limits_and_config_are_checked():
    from traffic_opt.sim import SimConfig

    with pytest.raises(ProblemError, match="a_brake_mps2"):
        VehicleLimits(1.0, 2.0, 0.5)
    with pytest.raises(ProblemError, match="j_max_mps3"):
        VehicleLimits(1.0, float("nan"))
    with pytest.raises(ProblemError, match="vehicle"):
        SimConfig(vehicle=1.0)
    with pytest.raises(ProblemError, match="plan"):
        PhysicalVehicle().step(0.1)
