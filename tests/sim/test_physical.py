"""Physical vehicles in the closed loop: hand cases, the ideal execution, the monitor."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tests.sim.traces import crossing_itineraries, zone_occupancy
from traffic_opt.sim import Disturbance, Disturbances, SimConfig, Simulation
from traffic_opt.tms import TMS, zone_table

A_MAX, J_MAX, A_BRAKE = 1.0, 2.0, 2.5


@pytest.fixture(scope="module")
def crossing():
    """Two vehicles whose routes cross once (as in test_simulation)."""
    return crossing_itineraries()


def _run(rm, its, tms, *, ideal=False, disturbances=None, record=0.1):
    return Simulation.from_itineraries(
        rm,
        its,
        tms=tms,
        disturbances=disturbances,
        config=SimConfig(ideal=ideal, trace=True, record_every_s=record),
    ).run()


def _positions(result):
    return result.positions_frame()


def test_a_speed_step_from_rest_is_ramped_within_the_limits(crossing):
    """The ``none`` smoother starts a vehicle at its first segment's speed v1 at once (read
    from the first plan). The fastest ramp within the limits is jerk +j_max to a_max, hold,
    −j_max to 0: T_r = v1/a_max + a_max/j_max when v1 ≥ a_max²/j_max (else 2·sqrt(v1/j_max),
    a triangle). It is point-symmetric about its middle, so it covers v1·T_r/2 and leaves the
    vehicle T_r/2 behind its plan: once at speed, the lag is T_r/2 (TMS period 5 s, so that no
    tick resets the clock before; the controller switches at 0.1 s steps: 0.02 s tolerance)."""
    rm, its = crossing
    one = {"A": its["A"]}
    first = Simulation.from_itineraries(
        rm, one, tms=TMS(rm, smoother="none", period_s=5.0), config=SimConfig(t_max_s=0.05)
    )
    first.run()
    plan = first.tms.active.plan.trajectories[0]
    v1, change = float(plan(0.05, 1)), float(plan.knots_s[1])  # v1 until plan time `change`
    assert np.allclose(plan(np.linspace(0.01, change - 0.01, 20), 1), v1)
    ramp = v1 / A_MAX + A_MAX / J_MAX if v1 >= A_MAX**2 / J_MAX else 2 * np.sqrt(v1 / J_MAX)
    r = _run(rm, one, TMS(rm, smoother="none", period_s=5.0))
    pos = _positions(r)
    pos = pos[pos.vehicle == "A"]
    # at speed from T_r until its clock reaches `change`, T_r/2 later in real time
    at_speed = pos[(pos.t >= ramp + 0.15) & (pos.t <= change + ramp / 2 - 0.15)]
    assert len(at_speed) > 5
    np.testing.assert_allclose(at_speed.v, v1, atol=1e-3)
    np.testing.assert_allclose(at_speed.lag_s, ramp / 2, atol=0.02)
    assert pos.a.abs().max() <= A_MAX + 1e-9 and pos.j.abs().max() <= J_MAX + 1e-9
    assert r.completed and r.a_over_share == 0.0
    # the ideal execution drives the step itself: v1 at the first step already
    ideal = _run(rm, one, TMS(rm, smoother="none", period_s=5.0), ideal=True)
    ipos = _positions(ideal)
    assert ipos[np.isclose(ipos.t, 0.1)].v.iloc[0] == pytest.approx(v1, abs=1e-6)  # rounded
    assert ideal.max_lag_s <= 1e-9
    assert r.mission_time_s > ideal.mission_time_s


def test_plans_within_the_limits_are_driven_as_by_the_ideal_vehicles(crossing):
    """The drivable TMS on one vehicle: every tick's plan is within the limits, so the
    physical vehicle is where the ideal one is, to 1e-9 m, at every step, with lag 0."""
    rm, its = crossing
    one = {"A": its["A"]}
    phys = _run(rm, one, TMS.drivable(rm))
    ideal = _run(rm, one, TMS.drivable(rm), ideal=True)
    assert phys.completed and ideal.completed
    assert phys.within_limits_ticks == sum(r.n_vehicles > 0 for r in phys.ticks) > 5
    a = np.array([s for _, _, s in phys.trace])
    b = np.array([s for _, _, s in ideal.trace])
    assert a.shape == b.shape
    np.testing.assert_allclose(a, b, atol=1e-9, rtol=0)
    assert phys.max_lag_s <= 1e-9 and phys.mission_time_s == ideal.mission_time_s


def test_a_braking_case_is_driven_early_and_the_hold_keeps_the_crossing_free(crossing):
    """B stops for 6 s in the crossing (a disturbance, braking at up to a_brake); the default
    TMS's plans ask A for more than a_max to stop before the zone. A brakes within a_max,
    never gets ahead of a plan, enters only after B has left, and the monitor, from the
    positions alone, finds no collision."""
    rm, its = crossing
    zones = zone_table([its["A"], its["B"]], rm, TMS(rm).proximity)
    stop = Disturbances((Disturbance("B", 5.0, 6.0, 0.0),))
    r = _run(rm, its, TMS(rm), disturbances=stop)
    assert r.completed and not r.monitor.collisions
    occ = zone_occupancy(r, its, zones[0])
    assert occ["B"][1] < occ["A"][0]
    assert r.planned_peak_a_mps2 > A_MAX  # the plans ask for more than the vehicles can do
    pos = _positions(r)
    a_pos = pos[pos.vehicle == "A"]
    assert a_pos.a.abs().max() <= A_MAX + 1e-9  # A is never disturbed: within a_max
    assert pos.a.abs().max() <= A_BRAKE + 1e-9 and pos.j.abs().max() <= J_MAX + 1e-9
    assert r.max_lag_s > 0


@st.composite
def disturbance_sets(draw):
    events = []
    for _ in range(draw(st.integers(1, 3))):
        events.append(
            Disturbance(
                draw(st.sampled_from(["A", "B"])),
                draw(st.floats(0, 20)),
                draw(st.floats(0.5, 8)),
                draw(st.sampled_from([0.0, 0.3, 0.6])),
                draw(st.floats(0.3, 1.5)),
            )
        )
    return Disturbances(tuple(events))


@st.composite
def sudden_stops(draw):
    """B, which crosses first undisturbed (inside 6.5–9.4 s), stops dead (rate 0 within
    0.1–1 s) somewhere around its crossing, while A approaches with little slack."""
    return Disturbances(
        (
            Disturbance(
                "B",
                draw(st.floats(5.5, 9.5)),
                draw(st.floats(1.0, 10.0)),
                0.0,
                draw(st.floats(0.1, 1.0)),
            ),
        )
    )


def check_run(rm, its, dist, smoother, zone=None):
    r = _run(rm, its, TMS(rm, smoother=smoother), disturbances=dist)
    assert r.completed
    assert not r.monitor.collisions
    if zone is not None:  # exclusive occupancy, from positions alone
        occ = zone_occupancy(r, its, zone)
        first, second = sorted(occ.values())
        assert first[1] < second[0]
    pos = _positions(r)
    assert pos.a.abs().max() <= A_BRAKE + 1e-9
    assert pos.j.abs().max() <= J_MAX + 1e-9
    assert (pos.lag_s >= 0).all()
    trace = {}
    for _t, v, s in r.trace:
        trace.setdefault(v, []).append(s)
    for s in trace.values():
        s = np.array(s)
        s = s[np.isfinite(s)]
        assert np.all(np.diff(s) >= -1e-9)
    # |a| over a_max only in an emergency stop (a disturbance) or right after one
    assert r.a_over_share <= 0.2


@settings(max_examples=2, deadline=None)
@given(disturbance_sets(), st.sampled_from(["paper", "none"]))
# on main at 124ddcc B stood for ever 2e-7 m before its end at 6e-8 m/s (an incomplete run)
@example(Disturbances((Disturbance("B", 0.0, 2.583984375, 0.3, 1.3125),)), "paper")
def test_properties_over_random_disturbances(crossing, dist, smoother):
    rm, its = crossing
    check_run(rm, its, dist, smoother)


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(disturbance_sets(), st.sampled_from(["paper", "none"]))
def test_properties_over_many_random_disturbances(crossing, dist, smoother):
    rm, its = crossing
    check_run(rm, its, dist, smoother)


@pytest.fixture(scope="module")
def crossing_zone(crossing):
    rm, its = crossing
    return zone_table([its["A"], its["B"]], rm, TMS(rm).proximity)[0]


@settings(max_examples=2, deadline=None)
@given(sudden_stops(), st.sampled_from(["paper", "none"]))
def test_properties_over_sudden_stops_of_the_first_vehicle(crossing, crossing_zone, dist,
                                                          smoother):
    rm, its = crossing
    check_run(rm, its, dist, smoother, crossing_zone)


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(sudden_stops(), st.sampled_from(["paper", "none"]))
def test_properties_over_many_sudden_stops_of_the_first_vehicle(crossing, crossing_zone, dist,
                                                               smoother):
    rm, its = crossing
    check_run(rm, its, dist, smoother, crossing_zone)
